//! The emitted source: valid Rust, every function headed by its operation count, each
//! temporary used and computed once.

use proc_macro2::{TokenStream, TokenTree};
use quote::ToTokens;
use stance_codegen::{generate, Variant};
use stance_model::Model;
use std::collections::{HashMap, HashSet};

fn load(name: &str) -> Model {
    Model::load(format!(
        "{}/../model/{name}.yaml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

fn doc(attrs: &[syn::Attribute]) -> String {
    attrs
        .iter()
        .filter(|a| a.path().is_ident("doc"))
        .filter_map(|a| match &a.meta {
            syn::Meta::NameValue(nv) => match &nv.value {
                syn::Expr::Lit(syn::ExprLit {
                    lit: syn::Lit::Str(s),
                    ..
                }) => Some(s.value()),
                _ => None,
            },
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every free function of the generated model module with its path: `trig`,
/// `folded::...`, `param::...`.
fn functions(source: &str) -> Vec<(String, syn::ItemFn)> {
    fn walk(items: &[syn::Item], prefix: &str, out: &mut Vec<(String, syn::ItemFn)>) {
        for item in items {
            match item {
                syn::Item::Fn(f) => out.push((format!("{prefix}{}", f.sig.ident), f.clone())),
                syn::Item::Mod(m) => {
                    let items = &m.content.as_ref().expect("inline module").1;
                    walk(items, &format!("{prefix}{}::", m.ident), out);
                }
                _ => {}
            }
        }
    }
    let file = syn::parse_file(source).expect("the emitted source parses");
    let mut out = vec![];
    for item in &file.items {
        if let syn::Item::Mod(m) = item {
            walk(&m.content.as_ref().expect("inline module").1, "", &mut out);
        }
    }
    out
}

fn idents(tokens: TokenStream, out: &mut Vec<String>) {
    for t in tokens {
        match t {
            TokenTree::Ident(i) => out.push(i.to_string()),
            TokenTree::Group(g) => idents(g.stream(), out),
            _ => {}
        }
    }
}

#[test]
fn every_function_parses_and_is_headed_by_its_operation_count() {
    for name in ["hinge", "double_pendulum", "mclean2003"] {
        let model = load(name);
        let generated = generate(&model);
        let fns = functions(&generated.source);
        let counts: HashMap<String, String> = generated
            .report
            .iter()
            .map(|r| {
                let module = match r.variant {
                    Variant::Folded => "folded",
                    Variant::Param => "param",
                };
                (format!("{module}::{}_with_trig", r.name), r.ops.to_string())
            })
            .collect();
        assert_eq!(counts.len(), 18, "{name}: 9 functions in 2 variants");
        let mut headed = 0;
        for (path, f) in &fns {
            let d = doc(&f.attrs);
            if path == "trig" || path.starts_with("folded::") || path.starts_with("param::") {
                assert!(
                    d.contains("Operation count: "),
                    "{name}: {path} has no operation count"
                );
                headed += 1;
            }
            if let Some(ops) = counts.get(path) {
                assert!(
                    d.contains(&format!("Operation count: {ops}")),
                    "{name}: {path}: {d}"
                );
            }
        }
        // trig, per variant 9 functions with the table and 9 wrappers computing it, and
        // the parts of the split derivatives, each called by its function.
        let parts: Vec<&String> = fns
            .iter()
            .map(|(p, _)| p)
            .filter(|p| p.contains("forward_dynamics_derivatives_part_"))
            .collect();
        assert!(!parts.is_empty(), "{name}: the derivatives are split");
        assert_eq!(headed, 1 + 2 * 18 + parts.len(), "{name}");
        for part in parts {
            let (module, part_name) = part.split_once("::").expect("in a variant module");
            let caller = &fns
                .iter()
                .find(|(p, _)| *p == format!("{module}::forward_dynamics_derivatives_with_trig"))
                .expect("the split function")
                .1;
            let mut called = vec![];
            idents(caller.block.to_token_stream(), &mut called);
            assert!(
                called.iter().any(|c| c == part_name),
                "{name}: {part} is not called"
            );
        }
        let revolute = model
            .coordinates
            .iter()
            .filter(|c| c.kind == stance_model::AxisKind::Revolute)
            .count();
        let trig = &fns.iter().find(|(p, _)| p == "trig").expect("trig").1;
        assert!(
            doc(&trig.attrs).contains(&format!("{} sin/cos", 2 * revolute)),
            "{name}: {}",
            doc(&trig.attrs)
        );
    }
}

/// Dead code removal and sharing: in every function each temporary is read after it is
/// computed, no two temporaries compute the same thing, and there is one temporary per
/// counted operation.
#[test]
fn no_temporary_is_unused_or_computed_twice() {
    for name in ["hinge", "double_pendulum", "mclean2003"] {
        let generated = generate(&load(name));
        let ops: HashMap<String, usize> = generated
            .report
            .iter()
            .map(|r| {
                let module = if r.variant == Variant::Folded {
                    "folded"
                } else {
                    "param"
                };
                (format!("{module}::{}_with_trig", r.name), r.ops.total())
            })
            .collect();
        // The rows solve of the derivatives is loops, not lets: its count is in its doc.
        let fns = functions(&generated.source);
        let rows_solve = &fns
            .iter()
            .find(|(p, _)| p == "rows_solve")
            .expect("rows_solve")
            .1;
        let rows_doc = doc(&rows_solve.attrs);
        let rows_ops: usize = rows_doc
            .split("Operation count: ")
            .nth(1)
            .expect("a count")
            .split('.')
            .next()
            .unwrap()
            .split(", ")
            .map(|term| term.split(' ').next().unwrap().parse::<usize>().unwrap())
            .sum();
        // Lets per function, the parts of a split function counted with it.
        let mut lets_of: HashMap<String, usize> = HashMap::new();
        let mut checked = 0;
        for (path, f) in fns {
            let owner = match path.split_once("_part_") {
                Some((base, _)) => format!("{base}_with_trig"),
                None if path.ends_with("_with_trig") => path.clone(),
                None => continue,
            };
            // The names read anywhere in the body (a let's own name is not read by it; the
            // order of definitions and reads is the compiler's to check).
            let mut read = HashSet::new();
            for stmt in &f.block.stmts {
                let mut names = vec![];
                match stmt {
                    syn::Stmt::Local(local) => {
                        let init = &local.init.as_ref().expect("initialised").expr;
                        idents(init.to_token_stream(), &mut names)
                    }
                    other => idents(other.to_token_stream(), &mut names),
                }
                read.extend(names);
            }
            let mut lets = 0;
            let mut values = HashSet::new();
            for stmt in &f.block.stmts {
                let syn::Stmt::Local(local) = stmt else {
                    continue;
                };
                let init = &local.init.as_ref().expect("initialised").expr;
                if matches!(**init, syn::Expr::Repeat(_)) {
                    // `let mut s = [0.0; N]`: the values a split function's parts share.
                    continue;
                }
                lets += 1;
                let syn::Pat::Ident(p) = &local.pat else {
                    panic!("{name}: {path}: a let without a name")
                };
                let bound = p.ident.to_string();
                let init = local
                    .init
                    .as_ref()
                    .expect("initialised")
                    .expr
                    .to_token_stream()
                    .to_string();
                assert!(
                    values.insert(init.clone()),
                    "{name}: {path}: {init} computed twice"
                );
                assert!(
                    read.contains(&bound),
                    "{name}: {path}: {bound} = {init} is never read"
                );
            }
            *lets_of.entry(owner).or_default() += lets;
        }
        for (path, lets) in lets_of {
            let solve = if path.ends_with("forward_dynamics_derivatives_with_trig") {
                rows_ops
            } else {
                0
            };
            assert_eq!(
                Some(&(lets + solve)),
                ops.get(&path),
                "{name}: {path}: one let per operation"
            );
            checked += 1;
        }
        assert_eq!(checked, 18, "{name}");
    }
}
