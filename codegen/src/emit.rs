//! Rust emitter: turns the symbolic formulation of one model into a formatted module
//! with flattened functions, each headed by its operation count, and an info table.

use crate::derivative;
use crate::expr::{self, count, node, schedule, Expr, Input, Node, OpCount};
use crate::formulation::{self as f, Values};
use proc_macro2::{Ident, Literal, Span, TokenStream};
use quote::{format_ident, quote};
use stance_model::{AxisKind, Model};
use std::collections::HashMap;

/// Which numbers become literals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Masses, inertias and lengths folded into the code as literals.
    Folded,
    /// Masses, inertias and lengths read from a parameter slice at run time.
    Param,
}

/// One emitted function's name and operation count.
#[derive(Debug, Clone)]
pub struct FunctionReport {
    pub variant: Variant,
    pub name: &'static str,
    pub ops: OpCount,
}

/// The generated source of one model and what each function costs.
pub struct Generated {
    pub source: String,
    pub report: Vec<FunctionReport>,
}

/// Module name (snake case) and type name (CamelCase) for a model name.
pub fn names(model: &Model) -> (String, String) {
    let snake: String = model
        .name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    let snake = if snake.starts_with(|c: char| c.is_ascii_digit()) {
        format!("m_{snake}")
    } else {
        snake
    };
    let camel = snake
        .split('_')
        .filter(|s| !s.is_empty())
        .map(|s| s[..1].to_uppercase() + &s[1..])
        .collect();
    (snake, camel)
}

fn input_tokens(i: Input) -> TokenStream {
    let (name, k) = match i {
        Input::Q(k) => ("q", k),
        Input::U(k) => ("u", k),
        Input::Tau(k) => ("tau", k),
        Input::Qdd(k) => ("qdd", k),
        Input::Wrench(k) => ("w", k),
        Input::Param(k) => ("p", k),
    };
    let name = Ident::new(name, Span::call_site());
    let k = Literal::usize_unsuffixed(k as usize);
    quote!(#name[#k])
}

fn literal(v: f64) -> TokenStream {
    let lit = Literal::f64_unsuffixed(v.abs());
    if v.is_sign_negative() && v != 0.0 {
        quote!((-#lit))
    } else {
        quote!(#lit)
    }
}

/// Straight-line body computing `outputs`: one `let` per operation, then the stores.
struct Body {
    tokens: TokenStream,
    names: HashMap<Expr, TokenStream>,
    /// Every operation of the outputs, the sines and cosines of coordinates included.
    ops: OpCount,
    /// How many of `ops.trig` are sines and cosines of coordinates, read from the table
    /// of `trig` instead of computed in the body.
    table: usize,
    /// More of the `_with_trig` function's documentation, after the count.
    note: Option<String>,
}

impl Body {
    fn new(outputs: &[Expr]) -> Body {
        Body::of(&schedule(outputs), HashMap::new())
    }

    /// The body computing the nodes `order` (each after its operands), reading the
    /// values in `names` (computed elsewhere) by those names.
    fn of(order: &[Expr], mut names: HashMap<Expr, TokenStream>) -> Body {
        let ops = count(order);
        // Sines and cosines of the coordinates are read from the `trig` table, not computed.
        let table = order
            .iter()
            .filter(|&&e| matches!(node(e), Node::Sin(a) | Node::Cos(a) if matches!(node(a), Node::Input(Input::Q(_)))))
            .count();
        let mut tokens = TokenStream::new();
        for (k, &e) in order.iter().enumerate() {
            let n = node(e);
            let ident = match n {
                Node::Sin(a) | Node::Cos(a) if matches!(node(a), Node::Input(Input::Q(_))) => {
                    let Node::Input(Input::Q(j)) = node(a) else {
                        unreachable!()
                    };
                    format_ident!(
                        "{}_q{}",
                        if matches!(n, Node::Sin(_)) {
                            "sin"
                        } else {
                            "cos"
                        },
                        j
                    )
                }
                _ => format_ident!("t{}", k),
            };
            let r = |x: Expr| operand(x, &names);
            let value = match n {
                Node::Add(a, b) => {
                    let (a, b) = (r(a), r(b));
                    quote!(#a + #b)
                }
                Node::Sub(a, b) => {
                    let (a, b) = (r(a), r(b));
                    quote!(#a - #b)
                }
                Node::Mul(a, b) => {
                    let (a, b) = (r(a), r(b));
                    quote!(#a * #b)
                }
                Node::Div(a, b) => {
                    let (a, b) = (r(a), r(b));
                    quote!(#a / #b)
                }
                Node::Neg(a) => {
                    let a = r(a);
                    quote!(-#a)
                }
                Node::Sin(a) | Node::Cos(a) if matches!(node(a), Node::Input(Input::Q(_))) => {
                    let Node::Input(Input::Q(j)) = node(a) else {
                        unreachable!()
                    };
                    let k = Literal::usize_unsuffixed(
                        2 * j as usize + usize::from(matches!(n, Node::Cos(_))),
                    );
                    quote!(t[#k])
                }
                Node::Sin(a) => {
                    let a = r(a);
                    quote!(#a.sin())
                }
                Node::Cos(a) => {
                    let a = r(a);
                    quote!(#a.cos())
                }
                Node::Const(_) | Node::Input(_) => unreachable!("leaves are not scheduled"),
            };
            tokens.extend(quote!(let #ident = #value;));
            names.insert(e, quote!(#ident));
        }
        Body {
            tokens,
            names,
            ops,
            table,
            note: None,
        }
    }

    fn value(&self, e: Expr) -> TokenStream {
        operand(e, &self.names)
    }

    fn store_at(&mut self, target: &str, k: usize, e: Expr) {
        let t = Ident::new(target, Span::call_site());
        let v = self.value(e);
        let k = Literal::usize_unsuffixed(k);
        self.tokens.extend(quote!(#t[#k] = #v;));
    }

    fn stores(&mut self, target: &str, values: &[Expr]) {
        let t = Ident::new(target, Span::call_site());
        for (k, &e) in values.iter().enumerate() {
            let v = self.value(e);
            let k = Literal::usize_unsuffixed(k);
            self.tokens.extend(quote!(#t[#k] = #v;));
        }
    }
}

fn operand(e: Expr, names: &HashMap<Expr, TokenStream>) -> TokenStream {
    match node(e) {
        Node::Const(b) => literal(f64::from_bits(b)),
        Node::Input(i) => input_tokens(i),
        _ => names[&e].clone(),
    }
}

/// One store of a split function: `target[index] = value`.
type Store = (&'static str, usize, Expr);

/// A function whose graph is too large to compile quickly as one body, split: `main`
/// computes what more than one part needs (and its own stores), keeps the values that the
/// parts read in an array `s`, and calls one function per part for the rest. Every node
/// is still computed once: a node that two parts need belongs to `main`.
struct Split {
    main: Body,
    /// (label, what it computes, body) per part that computes anything of its own.
    parts: Vec<(String, String, Body)>,
    /// Length of `s`.
    shared: usize,
    /// Operations of `main` and every part together: those of the whole graph.
    total: OpCount,
    table: usize,
}

/// Nodes needed by `main` and by more than one part stay in `main`; each part gets the
/// nodes only it needs. `parts`: (label, what it computes, stores). `keep`: values that
/// `main` needs after the parts ran (it names them).
fn split(main: &[Store], keep: &[Expr], parts: Vec<(String, String, Vec<Store>)>) -> Split {
    let main: Vec<Store> = main
        .iter()
        .copied()
        .chain(keep.iter().map(|&e| ("", 0, e)))
        .collect();
    let all: Vec<Expr> = main
        .iter()
        .chain(parts.iter().flat_map(|(_, _, p)| p.iter()))
        .map(|s| s.2)
        .collect();
    let order = schedule(&all);
    // Owner of every scheduled node: the part (1-based) that alone needs it, or 0.
    let mut owner: HashMap<Expr, usize> = HashMap::new();
    let groups = std::iter::once(main.to_vec()).chain(parts.iter().map(|(_, _, p)| p.clone()));
    for (g, stores) in groups.enumerate() {
        let outs: Vec<Expr> = stores.iter().map(|s| s.2).collect();
        for e in schedule(&outs) {
            owner
                .entry(e)
                .and_modify(|o| {
                    if *o != g {
                        *o = 0
                    }
                })
                .or_insert(g);
        }
    }
    let main_order: Vec<Expr> = order.iter().copied().filter(|e| owner[e] == 0).collect();
    let mut body = Body::of(&main_order, HashMap::new());
    for &(target, k, e) in main.iter().filter(|s| !s.0.is_empty()) {
        body.store_at(target, k, e);
    }
    // The values of `main` that a part reads, numbered in `s` as first read.
    let mut index: HashMap<Expr, usize> = HashMap::new();
    let mut bodies = vec![];
    let mut total = body.ops;
    let mut table = body.table;
    for (g, (label, what, stores)) in parts.into_iter().enumerate() {
        let own: Vec<Expr> = order
            .iter()
            .copied()
            .filter(|e| owner[e] == g + 1)
            .collect();
        let reads: Vec<Expr> = own
            .iter()
            .flat_map(|&e| expr::operands(node(e)).into_iter().flatten())
            .chain(stores.iter().map(|s| s.2))
            .filter(|x| owner.get(x) == Some(&0))
            .collect();
        let mut names = HashMap::new();
        for x in reads {
            let next = index.len();
            let k = Literal::usize_unsuffixed(*index.entry(x).or_insert(next));
            names.insert(x, quote!(s[#k]));
        }
        if own.is_empty() {
            // Nothing of its own to compute: `main` stores it.
            for (target, k, e) in stores {
                body.store_at(target, k, e);
            }
            continue;
        }
        let mut part = Body::of(&own, names);
        for (target, k, e) in stores {
            part.store_at(target, k, e);
        }
        total = total + part.ops;
        table += part.table;
        bodies.push((label, what, part));
    }
    let mut kept: Vec<(usize, Expr)> = index.iter().map(|(&e, &k)| (k, e)).collect();
    kept.sort();
    let shared = kept.len();
    for (k, e) in kept {
        let v = body.value(e);
        let k = Literal::usize_unsuffixed(k);
        body.tokens.extend(quote!(s[#k] = #v;));
    }
    Split {
        main: body,
        parts: bodies,
        shared,
        total,
        table,
    }
}

/// The strict ancestors of coordinate `k` in the tree of coordinates, nearest first.
fn ancestors(parents: &[Option<usize>], k: usize) -> impl Iterator<Item = usize> + '_ {
    std::iter::successors(parents[k], move |&i| parents[i])
}

/// The LTDL solve of `forward_dynamics_derivatives` on the rows of its two n x n outputs
/// at once (2 n right-hand sides): a call of `rows_solve` with the factors, whose steps
/// are loops over a row that the compiler vectorises. As loops instead of one scalar solve
/// per column it is a few statements instead of about 11,000 (for the reference model),
/// so that the crate compiles in reasonable time; it gives up skipping the entries known
/// to be zero. Reads the factors from `main`'s names.
fn rows_solve(main: &Body, sys: &derivative::System) -> (TokenStream, OpCount, &'static str) {
    let n = sys.parents.len();
    let pairs = ltdl_pairs(&sys.parents);
    let l = pairs.iter().map(|&(k, i)| main.value(sys.l[k * n + i]));
    let d = sys.scaling().into_iter().map(|e| main.value(e));
    let tokens = quote! {
        rows_solve(dqdd_dq, dqdd_du, &[#(#l),*], &[#(#d),*]);
    };
    // Each row step: 2 n multiplications and subtractions, twice per factor entry (back
    // and forward substitution); each scaling 2 n multiplications.
    let rows = 2 * pairs.len();
    let ops = OpCount {
        add: rows * 2 * n,
        mul: rows * 2 * n + n * 2 * n,
        ..OpCount::default()
    };
    (tokens, ops, "`rows_solve` solves the 2 NQ columns in place")
}

/// The tree's nonzeros of L below the diagonal, (k, i) with i a strict ancestor of k,
/// by k ascending.
fn ltdl_pairs(parents: &[Option<usize>]) -> Vec<(usize, usize)> {
    (0..parents.len())
        .flat_map(|k| ancestors(parents, k).map(move |i| (k, i)))
        .collect()
}

fn inputs(kind: fn(u32) -> Input, n: usize) -> Vec<Expr> {
    (0..n as u32).map(|k| Expr::input(kind(k))).collect()
}

/// Symbolic inputs of one model.
struct Symbols {
    q: Vec<Expr>,
    u: Vec<Expr>,
    tau: Vec<Expr>,
    qdd: Vec<Expr>,
    w: Vec<Expr>,
}

impl Symbols {
    fn new(model: &Model) -> Symbols {
        let n = model.nq();
        Symbols {
            q: inputs(Input::Q, n),
            u: inputs(Input::U, n),
            tau: inputs(Input::Tau, n),
            qdd: inputs(Input::Qdd, n),
            w: inputs(Input::Wrench, 6 * model.segments.len()),
        }
    }
}

/// A function's signature pieces in one place, for the folded and param flavours.
struct Signature {
    name: &'static str,
    doc: &'static str,
    args: TokenStream,
    /// The argument names, to forward them.
    call: TokenStream,
}

/// `name_with_trig` (the body, reading the coordinates' sines and cosines from `t`) and
/// `name` (which computes that table with `trig`, costing `trig_ops`, first).
fn function(
    variant: Variant,
    sig: &Signature,
    body: Body,
    ret: TokenStream,
    trig_ops: OpCount,
    report: &mut Vec<FunctionReport>,
) -> TokenStream {
    let name = Ident::new(sig.name, Span::call_site());
    let doc = sig.doc;
    let ops = if body.table > 0 {
        format!(
            " Operation count: {}; the {} sines and cosines of coordinates among them are read from `t` ([`trig`] computes them).",
            body.ops, body.table
        )
    } else {
        format!(" Operation count: {}.", body.ops)
    };
    let mut wrapper_ops = body.ops;
    wrapper_ops.trig = wrapper_ops.trig - body.table + trig_ops.trig;
    let wrapper_ops = format!(" Operation count: {wrapper_ops}, [`trig`] included.");
    report.push(FunctionReport {
        variant,
        name: sig.name,
        ops: body.ops,
    });
    let param = match variant {
        Variant::Folded => quote!(),
        Variant::Param => quote!(p: &[f64; NPARAM],),
    };
    let args = &sig.args;
    let tokens = body.tokens;
    let with_trig = format_ident!("{}_with_trig", sig.name);
    let call = &sig.call;
    let param_call = match variant {
        Variant::Folded => quote!(),
        Variant::Param => quote!(p,),
    };
    let wrapper_doc =
        format!(" [`{with_trig}`] with the sines and cosines computed from `q` first.");
    let note = body.note.map(|n| quote!(#[doc = ""] #[doc = #n]));
    quote! {
        #[doc = #doc]
        #[doc = ""]
        #[doc = " `t`: sines and cosines of `q` from [`trig`]."]
        #[doc = #ops]
        #note
        #[allow(unused_variables)]
        #[inline(never)]
        pub fn #with_trig(#param t: &[f64; 2 * NQ], #args) #ret { #tokens }

        #[doc = #doc]
        #[doc = ""]
        #[doc = #wrapper_doc]
        #[doc = #wrapper_ops]
        pub fn #name(#param #args) #ret {
            let mut t = [0.0; 2 * NQ];
            trig(q, &mut t);
            #with_trig(#param_call &t, #call)
        }
    }
}

fn total_minus(a: OpCount, b: OpCount) -> OpCount {
    OpCount {
        add: a.add - b.add,
        mul: a.mul - b.mul,
        div: a.div - b.div,
        neg: a.neg - b.neg,
        trig: a.trig - b.trig,
    }
}

/// [`function`] for a [`Split`] graph: the `_with_trig` body is `main`'s, followed by a
/// call of each part (`name_part_LABEL`, private, taking `s` after `t`); the counts in the
/// docs and the report are those of the whole.
/// `after`: statements of `main` after the parts, costing `after_ops` (`what` says what
/// they do, for the docs); they may read the values of `keep` of [`split`].
fn split_function(
    variant: Variant,
    sig: &Signature,
    split: Split,
    after: (TokenStream, OpCount, &str),
    trig_ops: OpCount,
    report: &mut Vec<FunctionReport>,
) -> TokenStream {
    let Split {
        mut main,
        parts,
        shared,
        total,
        table,
    } = split;
    let (param, param_call) = match variant {
        Variant::Folded => (quote!(), quote!()),
        Variant::Param => (quote!(p: &[f64; NPARAM],), quote!(p,)),
    };
    let (args, call) = (&sig.args, &sig.call);
    let ns = Literal::usize_unsuffixed(shared);
    let main_ops = main.ops;
    let with_trig = format_ident!("{}_with_trig", sig.name);
    let mut items = TokenStream::new();
    let mut calls = TokenStream::new();
    let mut labels = vec![];
    for (label, what, part) in parts {
        let name = format_ident!("{}_part_{}", sig.name, label);
        let doc = format!(
            " Part {label} of [`{with_trig}`]: {what}, reading the values that it shares with the other parts from `s`. Operation count: {}.",
            part.ops
        );
        let tokens = part.tokens;
        items.extend(quote! {
            #[doc = #doc]
            #[allow(unused_variables)]
            #[inline(never)]
            fn #name(#param t: &[f64; 2 * NQ], s: &[f64; #ns], #args) { #tokens }
        });
        calls.extend(quote!(#name(#param_call t, &s, #call);));
        labels.push(label);
    }
    let tokens = main.tokens;
    let (after, after_ops, what) = after;
    main.tokens = quote! {
        let mut s = [0.0f64; #ns];
        #tokens
        #calls
        #after
    };
    main.ops = total + after_ops;
    main.table = table;
    main.note = Some(format!(
        " Split so that it compiles in reasonable time: this body computes {main_ops} of the operations (those that more than one part needs) and keeps {shared} values in `s`; the parts {} compute {}; then {what} ({after_ops}).",
        labels.join(", "),
        total_minus(total, main_ops),
    ));
    let mut tokens = function(variant, sig, main, quote!(), trig_ops, report);
    tokens.extend(items);
    tokens
}

fn functions(model: &Model, variant: Variant, report: &mut Vec<FunctionReport>) -> TokenStream {
    expr::reset();
    let s = Symbols::new(model);
    let vals = match variant {
        Variant::Folded => Values::<Expr>::folded(model),
        Variant::Param => Values::<Expr>::parametric(model),
    };
    let trig_ops = trig_count(model);
    let mut out = TokenStream::new();
    let mut emit = |sig: Signature,
                    outputs: Vec<(&str, Vec<Expr>)>,
                    ret: Option<(Expr, Expr)>,
                    out: &mut TokenStream| {
        let mut all: Vec<Expr> = outputs
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .collect();
        all.extend(ret.iter().flat_map(|&(a, b)| [a, b]));
        let mut body = Body::new(&all);
        for (target, values) in &outputs {
            body.stores(target, values);
        }
        let ret_ty = match ret {
            Some((a, b)) => {
                let (a, b) = (body.value(a), body.value(b));
                body.tokens.extend(quote!((#a, #b)));
                quote!(-> (f64, f64))
            }
            None => quote!(),
        };
        out.extend(function(variant, &sig, body, ret_ty, trig_ops, report));
    };
    let tf = f::transforms(model, &vals, &s.q);
    emit(
        Signature {
            name: "mass_matrix",
            doc: " Mass matrix M(q), NQ x NQ row-major.",
            args: quote!(q: &[f64; NQ], m: &mut [f64; NQ * NQ]),
            call: quote!(q, m),
        },
        vec![("m", f::mass_matrix(model, &vals, &tf))],
        None,
        &mut out,
    );
    let bias = f::inverse_dynamics(model, &vals, &tf, &s.u, None, None).tau;
    emit(
        Signature {
            name: "bias",
            doc: " Coriolis, centrifugal and gravity forces: M qdd + bias = tau + Q_ext.",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], bias: &mut [f64; NQ]),
            call: quote!(q, u, bias),
        },
        vec![("bias", bias)],
        None,
        &mut out,
    );
    let qdd = f::forward_dynamics(model, &vals, &s.q, &s.u, &s.tau, &s.w);
    emit(
        Signature {
            name: "forward_dynamics",
            doc: " Accelerations from generalized forces `tau` and segment wrenches `w` (6 per segment: force, moment about the origin, segment frame).",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], tau: &[f64; NQ], w: &[f64; 6 * NSEGMENT], qdd: &mut [f64; NQ]),
            call: quote!(q, u, tau, w, qdd),
        },
        vec![("qdd", qdd)],
        None,
        &mut out,
    );
    let loads = f::reaction_loads(model, &vals, &s.q, &s.u, &s.qdd, &s.w);
    emit(
        Signature {
            name: "reaction_loads",
            doc: " Per segment: force then moment its joint transmits from the parent, segment frame at the joint centre.",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], qdd: &[f64; NQ], w: &[f64; 6 * NSEGMENT], loads: &mut [f64; 6 * NSEGMENT]),
            call: quote!(q, u, qdd, w, loads),
        },
        vec![("loads", loads)],
        None,
        &mut out,
    );
    let poses = f::segment_poses(model, &vals, &s.q);
    emit(
        Signature {
            name: "segment_poses",
            doc: " Per segment: world-from-segment rotation (row-major 9) then origin (3).",
            args: quote!(q: &[f64; NQ], poses: &mut [f64; 12 * NSEGMENT]),
            call: quote!(q, poses),
        },
        vec![("poses", poses)],
        None,
        &mut out,
    );
    let (pos, vel) = f::contact_points(model, &vals, &s.q, &s.u);
    emit(
        Signature {
            name: "contact_points",
            doc: " World position and velocity of every contact point (3 each).",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], pos: &mut [f64; 3 * NCONTACT], vel: &mut [f64; 3 * NCONTACT]),
            call: quote!(q, u, pos, vel),
        },
        vec![("pos", pos), ("vel", vel)],
        None,
        &mut out,
    );
    let (pos, vel) = f::contact_points(model, &vals, &s.q, &s.u);
    let poses = f::segment_poses(model, &vals, &s.q);
    emit(
        Signature {
            name: "contact_kinematics",
            doc: " `contact_points` and `segment_poses` in one pass: they share the segment transforms.",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], pos: &mut [f64; 3 * NCONTACT], vel: &mut [f64; 3 * NCONTACT], poses: &mut [f64; 12 * NSEGMENT]),
            call: quote!(q, u, pos, vel, poses),
        },
        vec![("pos", pos), ("vel", vel), ("poses", poses)],
        None,
        &mut out,
    );
    let (t, v) = f::energy(model, &vals, &s.q, &s.u);
    emit(
        Signature {
            name: "energy",
            doc: " (kinetic, potential) energy, J.",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ]),
            call: quote!(q, u),
        },
        vec![],
        Some((t, v)),
        &mut out,
    );
    let sys = derivative::system(model, &vals, &s.q, &s.u, &s.tau, &s.w);
    // One part per coordinate j: columns j of both right-hand sides, written into the
    // outputs, which the rows solve then turns into the derivatives in place.
    let n = model.nq();
    let main: Vec<Store> = sys
        .qdd
        .iter()
        .enumerate()
        .map(|(i, &e)| ("qdd", i, e))
        .collect();
    let parts = (0..n)
        .map(|j| {
            let stores = (0..n)
                .flat_map(|i| {
                    [
                        ("dqdd_dq", i * n + j, sys.rhs_q[i * n + j]),
                        ("dqdd_du", i * n + j, sys.rhs_u[i * n + j]),
                    ]
                })
                .collect();
            let label = format!("{j}");
            let what = format!(
                "columns {j} (coordinate `{}`) of the right-hand sides",
                model.coordinates[j].name
            );
            (label, what, stores)
        })
        .collect();
    // The factors, for the rows solve after the parts.
    let mut keep = sys.scaling();
    keep.extend(
        ltdl_pairs(&sys.parents)
            .into_iter()
            .map(|(k, i)| sys.l[k * n + i]),
    );
    let split = split(&main, &keep, parts);
    let solve = rows_solve(&split.main, &sys);
    out.extend(split_function(
        variant,
        &Signature {
            name: "forward_dynamics_derivatives",
            doc: " `forward_dynamics` and its derivatives with respect to `q` and `u`, `tau` and `w` held: `dqdd_dq[i * NQ + j]` = d qdd_i / d q_j, `dqdd_du[i * NQ + j]` = d qdd_i / d u_j. Formulation: `M d(qdd)/dx = -d(ID)/dx` at fixed qdd (inverse dynamics, Carpentier & Mansard 2018), solved with the LTDL factors of the forward dynamics; see `stance_codegen::derivative`.",
            args: quote!(q: &[f64; NQ], u: &[f64; NQ], tau: &[f64; NQ], w: &[f64; 6 * NSEGMENT], qdd: &mut [f64; NQ], dqdd_dq: &mut [f64; NQ * NQ], dqdd_du: &mut [f64; NQ * NQ]),
            call: quote!(q, u, tau, w, qdd, dqdd_dq, dqdd_du),
        },
        split,
        solve,
        trig_ops,
        report,
    ));
    expr::reset();
    out
}

fn info_table(model: &Model) -> TokenStream {
    let rows = model.coordinates.iter().enumerate().map(|(i, c)| {
        let name = &c.name;
        let joint = &model.joints[c.joint].name;
        let axis_index = c.axis_index;
        let kind = match c.kind {
            AxisKind::Revolute => quote!(stance_runtime::AxisKind::Revolute),
            AxisKind::Prismatic => quote!(stance_runtime::AxisKind::Prismatic),
        };
        let [x, y, z] = [c.axis[0], c.axis[1], c.axis[2]].map(literal);
        let positive = &c.positive;
        quote!(stance_runtime::CoordinateInfo { index: #i, name: #name, joint: #joint, axis_index: #axis_index, kind: #kind, axis: [#x, #y, #z], positive: #positive })
    });
    quote!(pub const COORDINATES: [stance_runtime::CoordinateInfo; NQ] = [#(#rows),*];)
}

/// `impl stance_runtime::Dynamics for #ty` from the functions of `module`: an invocation of
/// the runtime's `impl_generated_dynamics!`, which states the trait's shape next to the
/// trait. `parameters`: the field of `#ty` that the functions take first, if any.
fn dynamics_impl(ty: &str, module: &str, parameters: Option<&str>) -> TokenStream {
    let ty = Ident::new(ty, Span::call_site());
    let module = Ident::new(module, Span::call_site());
    let parameters = parameters.map(|p| {
        let p = Ident::new(p, Span::call_site());
        quote!(parameters: #p,)
    });
    quote! {
        stance_runtime::impl_generated_dynamics!(#ty, functions: #module, #parameters sizes: SIZES, workspace: TrigCache);
    }
}

/// The cost of `trig`: a sine and a cosine per revolute coordinate.
fn trig_count(model: &Model) -> OpCount {
    OpCount {
        trig: 2 * revolute(model).len(),
        ..OpCount::default()
    }
}

/// The revolute coordinates, whose sines and cosines `trig` computes.
fn revolute(model: &Model) -> Vec<usize> {
    model
        .coordinates
        .iter()
        .enumerate()
        .filter(|(_, c)| c.kind == AxisKind::Revolute)
        .map(|(i, _)| i)
        .collect()
}

/// `trig(q, t)`: sine and cosine of every revolute coordinate, and the per-thread cache
/// that lets the functions of one state share them.
fn trig_table(model: &Model) -> TokenStream {
    let revolute = revolute(model);
    let nrev = revolute.len();
    let ops = format!(
        " Operation count: {}: one `sin_cos` per revolute coordinate.",
        trig_count(model)
    );
    let stores = revolute.iter().map(|&j| {
        let (s, c) = (2 * j, 2 * j + 1);
        quote!(let (s, c) = q[#j].sin_cos(); t[#s] = s; t[#c] = c;)
    });
    quote! {
        /// The revolute coordinates, whose sines and cosines the functions use.
        pub const REVOLUTE: [usize; #nrev] = [#(#revolute),*];
        /// `t[2 j]`, `t[2 j + 1]`: sine and cosine of coordinate j (zero for prismatic ones).
        #[doc = ""]
        #[doc = #ops]
        pub fn trig(q: &[f64; NQ], t: &mut [f64; 2 * NQ]) {
            #(#stores)*
        }
        /// The [`trig`] table of the last state seen, so that the several functions one
        /// right-hand side calls at one state compute the sines and cosines once.
        #[derive(Debug, Clone)]
        pub struct TrigCache { q: [f64; NQ], t: [f64; 2 * NQ], valid: bool }
        impl Default for TrigCache {
            fn default() -> TrigCache { TrigCache { q: [0.0; NQ], t: [0.0; 2 * NQ], valid: false } }
        }
        impl TrigCache {
            /// The table for `q`, recomputed only when an angle differs (bitwise) from the
            /// last call's.
            pub fn of(&mut self, q: &[f64; NQ]) -> &[f64; 2 * NQ] {
                let same = self.valid && REVOLUTE.iter().all(|&j| q[j].to_bits() == self.q[j].to_bits());
                if !same {
                    trig(q, &mut self.t);
                    self.q = *q;
                    self.valid = true;
                }
                &self.t
            }
        }
    }
}

/// `rows_solve`: the LTDL solve of `forward_dynamics_derivatives` on all its columns.
///
/// The columns are solved in groups of 4 (the last one padded): a group's entries of all
/// NQ rows are loaded into registers, the solve runs on them as straight-line code over the
/// tree's pairs (the same operations for every lane, which the compiler turns into vector
/// instructions), and they are stored back: about 3 instructions per pair and group, where
/// a row at a time loads and stores every entry for every pair.
fn rows_helpers(model: &Model) -> TokenStream {
    let n = model.nq();
    let pairs = ltdl_pairs(&model.dof_parents());
    let nnz = pairs.len();
    let pair_tokens = pairs.iter().map(|&(k, i)| quote!((#k, #i)));
    let doc = format!(
        " Solves L^T D L X = B in place for the 2 NQ columns of `a` and `b` (n x n row-major each), from the factors of [`LTDL_PAIRS`] and the scaling `d` (D^-1, or -D^-1 to solve for -X). Operation count: {} mul, {} add/sub.",
        2 * nnz * 2 * n + n * 2 * n,
        2 * nnz * 2 * n
    );
    // L^T back-substitution, tips to root (row k is final when its pairs are used), the
    // scaling, then L forward substitution, root to tips.
    let back = pairs
        .iter()
        .enumerate()
        .rev()
        .map(|(p, &(k, i))| quote!(lanes_sub(&mut x, #i, #k, l[#p]);));
    let forward = pairs
        .iter()
        .enumerate()
        .map(|(p, &(k, i))| quote!(lanes_sub(&mut x, #k, #i, l[#p]);));
    quote! {
        /// (k, i): the entries L[k][i] of the LTDL factors of the mass matrix that the tree
        /// makes nonzero (i an ancestor of k), by k ascending.
        pub const LTDL_PAIRS: [(usize, usize); #nnz] = [#(#pair_tokens),*];
        #[doc = #doc]
        #[doc = ""]
        #[doc = " With AVX2 where the processor has it (4 lanes in one register instead of SSE2's two): the same operations without fused multiply-adds, so the same results bit for bit."]
        #[inline(never)]
        #[allow(unused_variables)]
        fn rows_solve(a: &mut [f64; NQ * NQ], b: &mut [f64; NQ * NQ], l: &[f64; #nnz], d: &[f64; NQ]) {
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the processor has AVX2, checked just above.
                    return unsafe { rows_solve_avx2(a, b, l, d) };
                }
            }
            rows_solve_body(a, b, l, d)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(unused_variables)]
        unsafe fn rows_solve_avx2(a: &mut [f64; NQ * NQ], b: &mut [f64; NQ * NQ], l: &[f64; #nnz], d: &[f64; NQ]) {
            rows_solve_body(a, b, l, d)
        }
        /// Both matrices, 4 columns at a time; one copy of the solve, so that it compiles
        /// once per instruction set.
        #[inline(always)]
        #[allow(unused_variables)]
        fn rows_solve_body(a: &mut [f64; NQ * NQ], b: &mut [f64; NQ * NQ], l: &[f64; #nnz], d: &[f64; NQ]) {
            let groups = NQ.div_ceil(4);
            for g in 0..2 * groups {
                let (m, c0) = if g < groups { (&mut *a, 4 * g) } else { (&mut *b, 4 * (g - groups)) };
                let w = (NQ - c0).min(4);
                // Columns c0..c0 + w of every row, padded with zeros to 4 lanes.
                let mut x = [[0.0f64; 4]; NQ];
                for (i, row) in x.iter_mut().enumerate() {
                    row[..w].copy_from_slice(&m[i * NQ + c0..i * NQ + c0 + w]);
                }
                #(#back)*
                for (row, &d) in x.iter_mut().zip(d) {
                    for v in row {
                        *v *= d;
                    }
                }
                #(#forward)*
                for (i, row) in x.iter().enumerate() {
                    m[i * NQ + c0..i * NQ + c0 + w].copy_from_slice(&row[..w]);
                }
            }
        }
        /// Lanes of row `to` less `f` times those of row `from`.
        #[inline(always)]
        #[allow(dead_code)]
        fn lanes_sub(x: &mut [[f64; 4]; NQ], to: usize, from: usize, f: f64) {
            let src = x[from];
            for (v, s) in x[to].iter_mut().zip(src) {
                *v -= f * s;
            }
        }
    }
}

/// Generates the module for one model: sizes, info table, folded and param functions,
/// and the two types that implement `stance_runtime::Dynamics`.
pub fn generate(model: &Model) -> Generated {
    let (snake, camel) = names(model);
    let module = Ident::new(&snake, Span::call_site());
    let alias = Ident::new(&camel, Span::call_site());
    let sizes = model.sizes();
    let (nq, nseg, nlink, nmus, ncon, nfr) = (
        sizes.nq,
        sizes.nsegment,
        sizes.nlink,
        sizes.nmuscle,
        sizes.ncontact,
        sizes.nframe,
    );
    let nparam = model.parameter_count();
    let mut report = vec![];
    let folded = functions(model, Variant::Folded, &mut report);
    let param = functions(model, Variant::Param, &mut report);
    let table = info_table(model);
    let trig = trig_table(model);
    let rows = rows_helpers(model);
    let folded_parameters = model.parameters().into_iter().map(literal);
    let segment_names = model.segments.iter().map(|s| s.name.as_str());
    let contact_names = model.contact_points.iter().map(|c| c.name.as_str());
    let name = &model.name;
    let folded_impl = dynamics_impl("Folded", "folded", None);
    let param_impl = dynamics_impl("Param", "param", Some("p"));
    let tokens = quote! {
        #[allow(clippy::all, clippy::pedantic, clippy::nursery, unused_parens)]
        pub mod #module {
            /// Model name in its file.
            pub const NAME: &str = #name;
            /// Generalized coordinates (= speeds).
            pub const NQ: usize = #nq;
            /// Segments, skeletal then wobbling.
            pub const NSEGMENT: usize = #nseg;
            /// Single-axis links of the kinematic tree.
            pub const NLINK: usize = #nlink;
            /// Muscles.
            pub const NMUSCLE: usize = #nmus;
            /// Contact points.
            pub const NCONTACT: usize = #ncon;
            /// Named output frames.
            pub const NFRAME: usize = #nfr;
            /// Entries of the parameter vector of the `Param` variant (`Model::parameters`).
            pub const NPARAM: usize = #nparam;
            /// The parameters folded into `Folded`: the model file's at generation.
            pub const FOLDED_PARAMETERS: [f64; NPARAM] = [#(#folded_parameters),*];
            pub const SIZES: stance_model::Sizes = stance_model::Sizes { nq: NQ, nsegment: NSEGMENT, nlink: NLINK, nmuscle: NMUSCLE, ncontact: NCONTACT, nframe: NFRAME };
            /// Segment names, in segment order.
            pub const SEGMENTS: [&str; NSEGMENT] = [#(#segment_names),*];
            /// Contact point names, in contact order.
            pub const CONTACTS: [&str; NCONTACT] = [#(#contact_names),*];
            /// Every state index with its joint, axis and sign.
            #table
            #trig
            #rows

            /// Masses, inertias and lengths folded in as literals.
            pub mod folded {
                use super::*;
                #folded
            }
            /// Masses, inertias and lengths read from `p` (layout of `Model::parameters`).
            pub mod param {
                use super::*;
                #param
            }

            /// The model with its numbers folded into the code.
            #[derive(Debug, Clone, Copy, Default)]
            pub struct Folded;
            #folded_impl

            /// The same tree with masses, inertias and lengths as run-time parameters.
            #[derive(Debug, Clone)]
            pub struct Param { p: Box<[f64; NPARAM]> }
            impl Param {
                /// Takes the numbers of `model`, which must have this model's tree.
                pub fn new(model: &stance_model::Model) -> Result<Param, String> {
                    let same = model.nq() == NQ
                        && model.segments.len() == NSEGMENT
                        && model.contact_points.len() == NCONTACT
                        && model.coordinates.iter().zip(COORDINATES.iter()).all(|(a, b)| a.name == b.name);
                    if !same {
                        return Err(format!("model '{}' does not have the tree of generated model '{}' (coordinates, segments and contact points must match)", model.name, NAME));
                    }
                    let p: Vec<f64> = model.parameters();
                    let p: Box<[f64; NPARAM]> = p.into_boxed_slice().try_into().map_err(|_| "parameter count differs".to_string())?;
                    Ok(Param { p })
                }
                pub fn parameters(&self) -> &[f64; NPARAM] { &self.p }
            }
            #param_impl
        }
        pub use #module::Folded as #alias;
    };
    let file: syn::File = syn::parse2(tokens).expect("the generator emits valid Rust");
    let header = header(model, &report);
    Generated {
        source: format!("{header}{}", prettyplease::unparse(&file)),
        report,
    }
}

fn header(model: &Model, report: &[FunctionReport]) -> String {
    let mut h = format!("// Generated by stance-codegen from model '{}' ({}). Do not edit: edit the model file and rebuild.\n", model.name, model.source);
    h.push_str("//\n// State index | coordinate | joint | axis | positive means\n");
    for (i, c) in model.coordinates.iter().enumerate() {
        h.push_str(&format!(
            "// {:>3} | {} | {} | {:?} [{:.4}, {:.4}, {:.4}] | {}\n",
            i,
            c.name,
            model.joints[c.joint].name,
            c.kind,
            c.axis[0],
            c.axis[1],
            c.axis[2],
            c.positive
        ));
    }
    h.push_str("//\n// Operation counts (sines and cosines of coordinates included: trig computes them once per state):\n");
    h.push_str(&format!("//   trig: {}\n", trig_count(model)));
    for r in report {
        h.push_str(&format!("//   {:?}::{}: {}\n", r.variant, r.name, r.ops));
    }
    h.push_str("//   (forward_dynamics_derivatives: its count includes the dense solve of rows_solve, which runs as vector instructions)\n");
    h.push('\n');
    h
}
