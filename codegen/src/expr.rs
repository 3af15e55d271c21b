//! Hash-consed expression DAG with constant folding and algebraic identities.
//!
//! Every node lives in one thread-local graph; an [`Expr`] is a copyable handle to it.
//! Building the same operation twice returns the same handle, so shared subexpressions
//! (and sin/cos of each angle) exist once. Folding happens as nodes are built.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// A handle to a node of the current thread's graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Expr(pub u32);

/// Run-time inputs of generated functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Input {
    /// Generalized coordinate.
    Q(u32),
    /// Generalized speed.
    U(u32),
    /// Generalized force.
    Tau(u32),
    /// Generalized acceleration.
    Qdd(u32),
    /// Segment wrench component (6 per segment).
    Wrench(u32),
    /// Model parameter (runtime-parameter variant).
    Param(u32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Node {
    /// f64 bits, so that the node can be hashed.
    Const(u64),
    Input(Input),
    Add(Expr, Expr),
    Sub(Expr, Expr),
    Mul(Expr, Expr),
    Div(Expr, Expr),
    Neg(Expr),
    Sin(Expr),
    Cos(Expr),
}

#[derive(Default)]
struct Graph {
    nodes: Vec<Node>,
    index: HashMap<Node, Expr>,
}

thread_local! {
    static GRAPH: RefCell<Graph> = RefCell::new(Graph::default());
}

/// Empties the current thread's graph; old handles become invalid.
pub fn reset() {
    GRAPH.with(|g| *g.borrow_mut() = Graph::default());
}

pub fn node(e: Expr) -> Node {
    GRAPH.with(|g| g.borrow().nodes[e.0 as usize])
}

fn intern(n: Node) -> Expr {
    let n = match n {
        Node::Const(bits) if f64::from_bits(bits) == 0.0 => Node::Const(0f64.to_bits()),
        other => other,
    };
    GRAPH.with(|g| {
        let mut g = g.borrow_mut();
        if let Some(&e) = g.index.get(&n) {
            return e;
        }
        let e = Expr(g.nodes.len() as u32);
        g.nodes.push(n);
        g.index.insert(n, e);
        e
    })
}

impl Expr {
    pub fn constant(v: f64) -> Expr {
        intern(Node::Const(v.to_bits()))
    }

    pub fn input(i: Input) -> Expr {
        intern(Node::Input(i))
    }

    pub fn as_const(self) -> Option<f64> {
        match node(self) {
            Node::Const(b) => Some(f64::from_bits(b)),
            _ => None,
        }
    }

    fn is(self, v: f64) -> bool {
        self.as_const() == Some(v)
    }

    fn negated(self) -> Option<Expr> {
        match node(self) {
            Node::Neg(a) => Some(a),
            _ => None,
        }
    }

    pub fn sin(self) -> Expr {
        match self.as_const() {
            Some(c) => Expr::constant(c.sin()),
            None => match self.negated() {
                Some(a) => -a.sin(),
                None => intern(Node::Sin(self)),
            },
        }
    }

    pub fn cos(self) -> Expr {
        match self.as_const() {
            Some(c) => Expr::constant(c.cos()),
            None => match self.negated() {
                Some(a) => a.cos(),
                None => intern(Node::Cos(self)),
            },
        }
    }
}

fn ordered(a: Expr, b: Expr) -> (Expr, Expr) {
    // Constants first, then by handle, so that commuted operands hash alike.
    match (a.as_const().is_some(), b.as_const().is_some()) {
        (false, true) => (b, a),
        (true, false) => (a, b),
        _ if a <= b => (a, b),
        _ => (b, a),
    }
}

impl Add for Expr {
    type Output = Expr;
    fn add(self, b: Expr) -> Expr {
        if let (Some(x), Some(y)) = (self.as_const(), b.as_const()) {
            return Expr::constant(x + y);
        }
        if self.is(0.0) {
            return b;
        }
        if b.is(0.0) {
            return self;
        }
        if let Some(nb) = b.negated() {
            return self - nb;
        }
        if let Some(na) = self.negated() {
            return b - na;
        }
        let (x, y) = ordered(self, b);
        intern(Node::Add(x, y))
    }
}

impl Sub for Expr {
    type Output = Expr;
    fn sub(self, b: Expr) -> Expr {
        if let (Some(x), Some(y)) = (self.as_const(), b.as_const()) {
            return Expr::constant(x - y);
        }
        if b.is(0.0) {
            return self;
        }
        if self.is(0.0) {
            return -b;
        }
        if self == b {
            return Expr::constant(0.0);
        }
        if let Some(nb) = b.negated() {
            return self + nb;
        }
        if let Some(na) = self.negated() {
            return -(na + b);
        }
        intern(Node::Sub(self, b))
    }
}

impl Mul for Expr {
    type Output = Expr;
    fn mul(self, b: Expr) -> Expr {
        if let (Some(x), Some(y)) = (self.as_const(), b.as_const()) {
            return Expr::constant(x * y);
        }
        if self.is(0.0) || b.is(0.0) {
            return Expr::constant(0.0);
        }
        if self.is(1.0) {
            return b;
        }
        if b.is(1.0) {
            return self;
        }
        if self.is(-1.0) {
            return -b;
        }
        if b.is(-1.0) {
            return -self;
        }
        match (self.negated(), b.negated()) {
            (Some(x), Some(y)) => return x * y,
            (Some(x), None) => return -(x * b),
            (None, Some(y)) => return -(self * y),
            _ => {}
        }
        if let (Some(c), true) = (self.as_const(), b.as_const().is_none()) {
            if c < 0.0 {
                return -(Expr::constant(-c) * b);
            }
        }
        if let (Some(c), true) = (b.as_const(), self.as_const().is_none()) {
            if c < 0.0 {
                return -(Expr::constant(-c) * self);
            }
        }
        let (x, y) = ordered(self, b);
        intern(Node::Mul(x, y))
    }
}

impl Div for Expr {
    type Output = Expr;
    fn div(self, b: Expr) -> Expr {
        if let (Some(x), Some(y)) = (self.as_const(), b.as_const()) {
            return Expr::constant(x / y);
        }
        if self.is(0.0) {
            return Expr::constant(0.0);
        }
        if b.is(1.0) {
            return self;
        }
        if self == b {
            return Expr::constant(1.0);
        }
        intern(Node::Div(self, b))
    }
}

impl Neg for Expr {
    type Output = Expr;
    fn neg(self) -> Expr {
        if let Some(c) = self.as_const() {
            return Expr::constant(-c);
        }
        match node(self) {
            Node::Neg(a) => a,
            Node::Sub(a, b) => intern(Node::Sub(b, a)),
            _ => intern(Node::Neg(self)),
        }
    }
}

/// Operation counts of an emitted function, as SD/FAST reported them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OpCount {
    pub add: usize,
    pub mul: usize,
    pub div: usize,
    pub neg: usize,
    pub trig: usize,
}

impl OpCount {
    pub fn total(&self) -> usize {
        self.add + self.mul + self.div + self.neg + self.trig
    }
}

impl Add for OpCount {
    type Output = OpCount;
    fn add(self, b: OpCount) -> OpCount {
        OpCount {
            add: self.add + b.add,
            mul: self.mul + b.mul,
            div: self.div + b.div,
            neg: self.neg + b.neg,
            trig: self.trig + b.trig,
        }
    }
}

impl std::fmt::Display for OpCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} add/sub, {} mul, {} div, {} neg, {} sin/cos ({} in all)",
            self.add,
            self.mul,
            self.div,
            self.neg,
            self.trig,
            self.total()
        )
    }
}

/// The non-leaf nodes reachable from `outputs`, each after its operands.
pub fn schedule(outputs: &[Expr]) -> Vec<Expr> {
    GRAPH.with(|g| {
        let g = g.borrow();
        let mut seen = vec![false; g.nodes.len()];
        let mut order = vec![];
        let mut stack: Vec<(Expr, bool)> = outputs.iter().rev().map(|&e| (e, false)).collect();
        while let Some((e, expanded)) = stack.pop() {
            let i = e.0 as usize;
            if expanded {
                order.push(e);
                continue;
            }
            if seen[i] {
                continue;
            }
            seen[i] = true;
            let n = g.nodes[i];
            if matches!(n, Node::Const(_) | Node::Input(_)) {
                continue;
            }
            stack.push((e, true));
            for a in operands(n).into_iter().rev().flatten() {
                if !seen[a.0 as usize] {
                    stack.push((a, false));
                }
            }
        }
        order
    })
}

pub fn operands(n: Node) -> [Option<Expr>; 2] {
    match n {
        Node::Add(a, b) | Node::Sub(a, b) | Node::Mul(a, b) | Node::Div(a, b) => [Some(a), Some(b)],
        Node::Neg(a) | Node::Sin(a) | Node::Cos(a) => [Some(a), None],
        Node::Const(_) | Node::Input(_) => [None, None],
    }
}

pub fn count(order: &[Expr]) -> OpCount {
    let mut c = OpCount::default();
    for &e in order {
        match node(e) {
            Node::Add(..) | Node::Sub(..) => c.add += 1,
            Node::Mul(..) => c.mul += 1,
            Node::Div(..) => c.div += 1,
            Node::Neg(_) => c.neg += 1,
            Node::Sin(_) | Node::Cos(_) => c.trig += 1,
            _ => {}
        }
    }
    c
}

/// Evaluates an expression numerically (for tests of the graph itself).
pub fn eval(e: Expr, input: &dyn Fn(Input) -> f64) -> f64 {
    eval_all(&[e], input)[0]
}

/// Evaluates several expressions in one pass over their graph.
pub fn eval_all(outputs: &[Expr], input: &dyn Fn(Input) -> f64) -> Vec<f64> {
    let order = schedule(outputs);
    let mut values: HashMap<Expr, f64> = HashMap::new();
    let get = |x: Expr, values: &HashMap<Expr, f64>| match node(x) {
        Node::Const(b) => f64::from_bits(b),
        Node::Input(i) => input(i),
        _ => values[&x],
    };
    for &x in &order {
        let v = match node(x) {
            Node::Add(a, b) => get(a, &values) + get(b, &values),
            Node::Sub(a, b) => get(a, &values) - get(b, &values),
            Node::Mul(a, b) => get(a, &values) * get(b, &values),
            Node::Div(a, b) => get(a, &values) / get(b, &values),
            Node::Neg(a) => -get(a, &values),
            Node::Sin(a) => get(a, &values).sin(),
            Node::Cos(a) => get(a, &values).cos(),
            Node::Const(_) | Node::Input(_) => unreachable!("leaves are not scheduled"),
        };
        values.insert(x, v);
    }
    outputs.iter().map(|&e| get(e, &values)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(i: u32) -> Expr {
        Expr::input(Input::Q(i))
    }

    #[test]
    fn identities_fold() {
        reset();
        let x = q(0);
        let zero = Expr::constant(0.0);
        let one = Expr::constant(1.0);
        assert_eq!(x + zero, x);
        assert_eq!(x * one, x);
        assert_eq!(x * zero, zero);
        assert_eq!(x - x, zero);
        assert_eq!(-(-x), x);
        assert_eq!(x * Expr::constant(-1.0), -x);
        assert_eq!(
            (Expr::constant(2.0) * Expr::constant(3.0)).as_const(),
            Some(6.0)
        );
    }

    #[test]
    fn shared_subexpressions_are_one_node() {
        reset();
        let (a, b) = (q(0), q(1));
        assert_eq!(a * b, b * a);
        assert_eq!(a + b, b + a);
        assert_eq!(a.sin(), q(0).sin());
        let order = schedule(&[a.sin() * b, a.sin() + b]);
        assert_eq!(count(&order).trig, 1);
    }

    #[test]
    fn folded_graph_evaluates_like_f64() {
        reset();
        let (a, b) = (q(0), q(1));
        let e = (a.sin() * b - (-a).cos() / (b + Expr::constant(2.0))) * Expr::constant(-3.0);
        let v = eval(e, &|i| match i {
            Input::Q(0) => 0.7,
            _ => -1.3,
        });
        let (x, y) = (0.7f64, -1.3f64);
        let expect = (x.sin() * y - (-x).cos() / (y + 2.0)) * -3.0;
        assert!((v - expect).abs() < 1e-15);
    }
}
