//! Forward-mode differentiation over the expression DAG, input substitution, and the
//! derivatives of the forward dynamics built from them.
//!
//! Tangents are ordinary nodes of the same graph, built with its folding operators: a
//! zero tangent folds its products and sums away, shared subexpressions of tangents
//! exist once, and the derivative of sin/cos of a coordinate is the cos/sin of that
//! coordinate, a node that the trig table already holds.

use crate::expr::{node, schedule, Expr, Input, Node};
use crate::formulation::{self as f, Values};
use stance_model::Model;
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

/// The forward dynamics and the linear systems whose solutions are their derivatives
/// with respect to the coordinates and the speeds, `tau` and the wrenches held.
///
/// Formulation (Carpentier & Mansard 2018): the accelerations satisfy
/// `ID(q, u, qdd, w) = tau`, with ID the recursive Newton-Euler inverse dynamics, so
/// `M d(qdd)/dx = -d(ID)/dx` at fixed qdd, and the columns are solved with the tree-sparse
/// LTDL factors of M that the forward dynamics computes anyway. This is far cheaper than
/// differentiating the forward-dynamics graph itself, which carries the derivative of M
/// and of its factorisation through every column: for the reference model (nq = 18) that
/// is 44,394 operations against 25,071 this way, both with scalar solves
/// (`derivatives_of_the_reference_model_cost_less_through_inverse_dynamics` checks it),
/// since RNEA's tangents only touch the links below and above the moved coordinate. (The
/// emitted code solves the columns with a dense vectorised solve instead, `rows_solve` of
/// the emitter, which counts more operations but runs faster and compiles far faster.)
pub struct System {
    /// Accelerations, n.
    pub qdd: Vec<Expr>,
    /// `d(ID)/dq` and `d(ID)/du` at fixed qdd (then evaluated at `qdd`), n x n row-major:
    /// minus the right-hand sides, column j for coordinate or speed j. The sign goes into
    /// the solve's scaling by -D^-1, which costs n negations instead of 2 n^2.
    pub rhs_q: Vec<Expr>,
    pub rhs_u: Vec<Expr>,
    /// The LTDL factors of M ([`f::ltdl_factor`]): L in the strict lower triangle of this
    /// n x n row-major matrix on the tree's nonzeros, and D^-1.
    pub l: Vec<Expr>,
    pub inv_d: Vec<Expr>,
    /// Parent coordinate of each coordinate ([`Model::dof_parents`]).
    pub parents: Vec<Option<usize>>,
}

pub fn system(
    model: &Model,
    vals: &Values<Expr>,
    q: &[Expr],
    u: &[Expr],
    tau: &[Expr],
    wrenches: &[Expr],
) -> System {
    let n = model.nq();
    let parents = model.dof_parents();
    let tf = f::transforms(model, vals, q);
    // The forward dynamics, with its factors kept for the derivative columns.
    let mut l = f::mass_matrix(model, vals, &tf);
    let inv_d = f::ltdl_factor(&mut l, &parents);
    let bias = f::inverse_dynamics(model, vals, &tf, u, None, Some(wrenches)).tau;
    let mut qdd: Vec<Expr> = tau.iter().zip(&bias).map(|(&t, &c)| t - c).collect();
    f::ltdl_solve(&l, &inv_d, &parents, &mut qdd);
    // Inverse dynamics at symbolic accelerations, differentiated with them held, then
    // evaluated at the accelerations just computed.
    let held: Vec<Expr> = (0..n as u32).map(|k| Expr::input(Input::Qdd(k))).collect();
    let id = f::inverse_dynamics(model, vals, &tf, u, Some(&held), Some(wrenches)).tau;
    let at_qdd = |i: Input| match i {
        Input::Qdd(k) => Some(qdd[k as usize]),
        _ => None,
    };
    let mut rhs_q = vec![Expr::constant(0.0); n * n];
    let mut rhs_u = vec![Expr::constant(0.0); n * n];
    for j in 0..n {
        for (out, wrt) in [
            (&mut rhs_q, Input::Q(j as u32)),
            (&mut rhs_u, Input::U(j as u32)),
        ] {
            let column = substitute(&tangent(&id, wrt), &at_qdd);
            for (i, v) in column.into_iter().enumerate() {
                out[i * n + j] = v;
            }
        }
    }
    System {
        qdd,
        rhs_q,
        rhs_u,
        l,
        inv_d,
        parents,
    }
}

impl System {
    /// -D^-1: the scaling of the solve, which also applies the sign of the right-hand
    /// sides.
    pub fn scaling(&self) -> Vec<Expr> {
        self.inv_d.iter().map(|&d| -d).collect()
    }

    /// (d qdd / dq, d qdd / du), n x n row-major, solved symbolically column by column.
    pub fn solved(&self) -> (Vec<Expr>, Vec<Expr>) {
        let n = self.parents.len();
        let scaling = self.scaling();
        let solve = |rhs: &[Expr]| {
            let mut out = vec![Expr::constant(0.0); n * n];
            for j in 0..n {
                let mut x: Vec<Expr> = (0..n).map(|i| rhs[i * n + j]).collect();
                f::ltdl_solve(&self.l, &scaling, &self.parents, &mut x);
                for (i, v) in x.into_iter().enumerate() {
                    out[i * n + j] = v;
                }
            }
            out
        };
        (solve(&self.rhs_q), solve(&self.rhs_u))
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

#[cfg(test)]
mod model_tests {
    use super::*;
    use crate::expr::{count, eval_all, reset};

    fn load(name: &str) -> Model {
        Model::load(format!(
            "{}/../model/{name}.yaml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    fn symbols(kind: fn(u32) -> Input, n: usize) -> Vec<Expr> {
        (0..n as u32).map(|i| Expr::input(kind(i))).collect()
    }

    /// Symbolic inputs q, u, tau, w of `model`.
    fn inputs(model: &Model) -> [Vec<Expr>; 4] {
        let n = model.nq();
        [
            symbols(Input::Q, n),
            symbols(Input::U, n),
            symbols(Input::Tau, n),
            symbols(Input::Wrench, 6 * model.segments.len()),
        ]
    }

    /// A state with every input nonzero.
    fn state(i: Input) -> f64 {
        match i {
            Input::Q(k) => 0.4 * ((k as f64 + 1.0) * 1.3).sin(),
            Input::U(k) => 2.0 * ((k as f64 + 1.0) * 0.7).cos(),
            Input::Tau(k) => 20.0 * ((k as f64 + 1.0) * 2.1).sin(),
            Input::Wrench(k) => 30.0 * ((k as f64 + 1.0) * 0.9).cos(),
            Input::Qdd(_) | Input::Param(_) => unreachable!("not an input of the forward dynamics"),
        }
    }

    #[test]
    fn derivatives_of_the_reference_model_cost_less_through_inverse_dynamics() {
        let model = load("mclean2003");
        reset();
        let vals = Values::<Expr>::folded(&model);
        let [q, u, tau, w] = inputs(&model);
        let sys = system(&model, &vals, &q, &u, &tau, &w);
        let (dq, du) = sys.solved();
        let through_id = count(&schedule(&[sys.qdd.clone(), dq, du].concat()));
        let fd = f::forward_dynamics(&model, &vals, &q, &u, &tau, &w);
        let mut direct = fd.clone();
        for j in 0..model.nq() as u32 {
            direct.extend(tangent(&fd, Input::Q(j)));
            direct.extend(tangent(&fd, Input::U(j)));
        }
        let direct = count(&schedule(&direct));
        assert!(through_id.total() < direct.total());
        // The counts that the doc of `System` quotes.
        assert_eq!((through_id.total(), direct.total()), (25_071, 44_394));
    }

    /// The symbolic solution of the system against central differences of the numeric
    /// (f64) forward dynamics of the same formulation.
    #[test]
    fn solved_system_matches_central_differences_of_the_numeric_forward_dynamics() {
        for name in ["hinge", "double_pendulum", "mclean2003"] {
            let model = load(name);
            let n = model.nq();
            reset();
            let vals = Values::<Expr>::folded(&model);
            let [q, u, tau, w] = inputs(&model);
            let sys = system(&model, &vals, &q, &u, &tau, &w);
            let (dq, du) = sys.solved();
            let exact = eval_all(&[sys.qdd.clone(), dq, du].concat(), &state);
            let numeric_vals = Values::<f64>::folded(&model);
            let x = |kind: fn(u32) -> Input, len: usize| -> Vec<f64> {
                (0..len as u32).map(|k| state(kind(k))).collect()
            };
            let (q0, u0, tau0, w0) = (
                x(Input::Q, n),
                x(Input::U, n),
                x(Input::Tau, n),
                x(Input::Wrench, 6 * model.segments.len()),
            );
            let fd =
                |q: &[f64], u: &[f64]| f::forward_dynamics(&model, &numeric_vals, q, u, &tau0, &w0);
            let qdd = fd(&q0, &u0);
            let h = 1e-6;
            let mut numeric = qdd.clone();
            for speeds in [false, true] {
                let mut column = vec![vec![0.0; n]; n];
                for (j, c) in column.iter_mut().enumerate() {
                    let shifted = |s: f64| {
                        let (mut q, mut u) = (q0.clone(), u0.clone());
                        if speeds {
                            u[j] += s
                        } else {
                            q[j] += s
                        }
                        fd(&q, &u)
                    };
                    let (p, m) = (shifted(h), shifted(-h));
                    *c = p.iter().zip(&m).map(|(a, b)| (a - b) / (2.0 * h)).collect();
                }
                numeric.extend((0..n * n).map(|k| column[k % n][k / n]));
            }
            let scale = numeric.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (k, (a, b)) in exact.iter().zip(&numeric).enumerate() {
                assert!(
                    (a - b).abs() < 1e-6 * scale,
                    "{name}: entry {k}: {a} against {b}"
                );
            }
        }
    }
}
