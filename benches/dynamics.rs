//! Criterion: generated (folded and runtime-parameter) against generic dynamics of the
//! reference model, per call, for mass matrix, forward dynamics and reaction loads.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use stance::cli::bench::inputs;
use stance_generated::mclean2003::{Folded, Param, NQ, NSEGMENT};
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};

fn reference() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .expect("reference model loads")
}

fn bench_one<D: Dynamics>(c: &mut Criterion, label: &str, d: &D) {
    let s = inputs();
    let mut ws = d.workspace();
    let mut m = vec![0.0; NQ * NQ];
    let mut out = vec![0.0; NQ];
    let mut loads = vec![0.0; 6 * NSEGMENT];
    c.bench_with_input(BenchmarkId::new("mass_matrix", label), &s, |b, s| {
        b.iter(|| d.mass_matrix(&mut ws, black_box(&s.q), &mut m))
    });
    c.bench_with_input(BenchmarkId::new("forward_dynamics", label), &s, |b, s| {
        b.iter(|| d.forward_dynamics(&mut ws, black_box(&s.q), &s.u, &s.tau, &s.w, &mut out))
    });
    c.bench_with_input(BenchmarkId::new("reaction_loads", label), &s, |b, s| {
        b.iter(|| d.reaction_loads(&mut ws, black_box(&s.q), &s.u, &s.qdd, &s.w, &mut loads))
    });
}

fn dynamics(c: &mut Criterion) {
    let model = reference();
    for r in stance_codegen::generate(&model).report {
        println!("operation count {:?}::{}: {}", r.variant, r.name, r.ops);
    }
    bench_one(c, "generated_folded", &Folded);
    bench_one(
        c,
        "generated_param",
        &Param::new(&model).expect("same tree"),
    );
    bench_one(c, "generic", &GenericDynamics::new(model));
}

criterion_group!(benches, dynamics);
criterion_main!(benches);
