//! Forward-mode differentiation over the expression DAG and input substitution.
//!
//! Tangents are ordinary nodes of the same graph, built with its folding operators: a
//! zero tangent folds its products and sums away, shared subexpressions of tangents
//! exist once, and the derivative of sin/cos of a coordinate is the cos/sin of that
//! coordinate, a node that the trig table already holds.

use crate::expr::{node, schedule, Expr, Input, Node};
use std::collections::HashMap;

/// d(outputs)/d(wrt): the tangent of every output when input `wrt` moves at unit rate
/// and every other input is held.
pub fn tangent(outputs: &[Expr], wrt: Input) -> Vec<Expr> {
    let zero = Expr::constant(0.0);
    let one = Expr::constant(1.0);
    let leaf = |e: Expr| match node(e) {
        Node::Input(i) if i == wrt => one,
        _ => zero,
    };
    // Tangents of the scheduled (non-leaf) nodes; leaves are looked up by `leaf`.
    let mut d: HashMap<Expr, Expr> = HashMap::new();
    for e in schedule(outputs) {
        let t = |x: Expr, d: &HashMap<Expr, Expr>| d.get(&x).copied().unwrap_or_else(|| leaf(x));
        let de = match node(e) {
            Node::Add(a, b) => t(a, &d) + t(b, &d),
            Node::Sub(a, b) => t(a, &d) - t(b, &d),
            Node::Mul(a, b) => t(a, &d) * b + a * t(b, &d),
            // d(a/b) = (da - (a/b) db) / b: reuses the quotient itself.
            Node::Div(a, b) => (t(a, &d) - e * t(b, &d)) / b,
            Node::Neg(a) => -t(a, &d),
            Node::Sin(a) => a.cos() * t(a, &d),
            Node::Cos(a) => -(a.sin() * t(a, &d)),
            Node::Const(_) | Node::Input(_) => unreachable!("leaves are not scheduled"),
        };
        d.insert(e, de);
    }
    outputs
        .iter()
        .map(|&e| d.get(&e).copied().unwrap_or_else(|| leaf(e)))
        .collect()
}

/// `outputs` with every input `i` for which `by(i)` is Some replaced by that expression,
/// rebuilt through the folding operators (so that a substituted constant folds on).
/// Nodes that depend on no replaced input keep their handles.
pub fn substitute(outputs: &[Expr], by: &dyn Fn(Input) -> Option<Expr>) -> Vec<Expr> {
    let mut new: HashMap<Expr, Expr> = HashMap::new();
    let get = |x: Expr, new: &HashMap<Expr, Expr>| match node(x) {
        Node::Input(i) => by(i).unwrap_or(x),
        Node::Const(_) => x,
        _ => new[&x],
    };
    for e in schedule(outputs) {
        let n = node(e);
        let r = |x: Expr| get(x, &new);
        let rebuilt = match n {
            Node::Add(a, b) => rebuild2(e, a, b, r(a), r(b), |x, y| x + y),
            Node::Sub(a, b) => rebuild2(e, a, b, r(a), r(b), |x, y| x - y),
            Node::Mul(a, b) => rebuild2(e, a, b, r(a), r(b), |x, y| x * y),
            Node::Div(a, b) => rebuild2(e, a, b, r(a), r(b), |x, y| x / y),
            Node::Neg(a) => rebuild1(e, a, r(a), |x| -x),
            Node::Sin(a) => rebuild1(e, a, r(a), Expr::sin),
            Node::Cos(a) => rebuild1(e, a, r(a), Expr::cos),
            Node::Const(_) | Node::Input(_) => unreachable!("leaves are not scheduled"),
        };
        new.insert(e, rebuilt);
    }
    outputs.iter().map(|&e| get(e, &new)).collect()
}

fn rebuild1(e: Expr, a: Expr, na: Expr, op: impl Fn(Expr) -> Expr) -> Expr {
    if na == a {
        e
    } else {
        op(na)
    }
}

fn rebuild2(
    e: Expr,
    a: Expr,
    b: Expr,
    na: Expr,
    nb: Expr,
    op: impl Fn(Expr, Expr) -> Expr,
) -> Expr {
    if na == a && nb == b {
        e
    } else {
        op(na, nb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::expr::{count, eval, reset};

    fn q(i: u32) -> Expr {
        Expr::input(Input::Q(i))
    }

    /// Central difference of `eval(e)` in input `wrt` at `at`.
    fn numeric(e: Expr, at: &dyn Fn(Input) -> f64, wrt: Input) -> f64 {
        let h = 1e-6;
        let shifted = |s: f64| eval(e, &|i| if i == wrt { at(i) + s } else { at(i) });
        (shifted(h) - shifted(-h)) / (2.0 * h)
    }

    fn point(i: Input) -> f64 {
        match i {
            Input::Q(k) => 0.3 + 0.4 * k as f64,
            Input::U(k) => -0.7 + 0.25 * k as f64,
            _ => 1.1,
        }
    }

    #[test]
    fn tangents_match_central_differences_of_eval() {
        reset();
        let (a, b) = (q(0), q(1));
        let u = Expr::input(Input::U(0));
        let two = Expr::constant(2.0);
        let exprs = [
            a * b - b.sin() * a.cos(),
            (a + two) / (b * b + u),
            -(a * u).cos() / (two - b.sin()),
            (a - b) * (a - b) * u,
            a.sin() * a.sin() + a.cos() * a.cos(),
        ];
        for wrt in [Input::Q(0), Input::Q(1), Input::U(0)] {
            let d = tangent(&exprs, wrt);
            for (&e, &de) in exprs.iter().zip(&d) {
                let (exact, fd) = (eval(de, &point), numeric(e, &point, wrt));
                assert!(
                    (exact - fd).abs() < 1e-8 * (1.0 + fd.abs()),
                    "{wrt:?}: {exact} against {fd}"
                );
            }
        }
    }

    #[test]
    fn zero_tangents_fold_and_trig_derivatives_reuse_the_table() {
        reset();
        let (a, b) = (q(0), q(1));
        let e = a.sin() * Expr::constant(3.0) + b;
        // Nothing depends on a speed: the tangent is the literal zero.
        assert_eq!(tangent(&[e], Input::U(0))[0].as_const(), Some(0.0));
        assert_eq!(tangent(&[e], Input::Q(1))[0].as_const(), Some(1.0));
        // d/dq0 (3 sin q0 + q1) = 3 cos q0: one multiplication, and a cos of a coordinate.
        let d = tangent(&[e], Input::Q(0))[0];
        assert_eq!(d, Expr::constant(3.0) * a.cos());
        let c = count(&schedule(&[d]));
        assert_eq!((c.mul, c.add, c.trig), (1, 0, 1));
    }

    #[test]
    fn substitution_rebuilds_only_what_depends_on_the_input() {
        reset();
        let (a, b) = (q(0), q(1));
        let x = Expr::input(Input::Qdd(0));
        let kept = a.sin() * b;
        let e = kept + x * a;
        let s = substitute(&[e, kept], &|i| {
            (i == Input::Qdd(0)).then(|| Expr::constant(0.0))
        });
        // x = 0 folds the product away and leaves the untouched node as it was.
        assert_eq!(s, vec![kept, kept]);
        let s = substitute(&[e], &|i| (i == Input::Qdd(0)).then_some(b))[0];
        assert!((eval(s, &point) - eval(kept + b * a, &point)).abs() < 1e-15);
    }
}
