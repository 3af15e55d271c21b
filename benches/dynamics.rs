//! Criterion: generated (folded and runtime-parameter) against generic dynamics of the
//! reference model, per call, for mass matrix, forward dynamics, reaction loads and the
//! derivatives of the forward dynamics.

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use stance::bench::inputs;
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
    // Generated code against the generic dynamics' central differences.
    let (mut dq, mut du) = (vec![0.0; NQ * NQ], vec![0.0; NQ * NQ]);
    c.bench_with_input(
        BenchmarkId::new("forward_dynamics_derivatives", label),
        &s,
        |b, s| {
            b.iter(|| {
                d.forward_dynamics_derivatives(
                    &mut ws,
                    black_box(&s.q),
                    &s.u,
                    &s.tau,
                    &s.w,
                    &mut out,
                    &mut dq,
                    &mut du,
                )
            })
        },
    );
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

/// The simulation: one right-hand-side evaluation at a loaded mid-stance state, and one
/// whole 200 ms sidestep with the default integrator (and with Dormand-Prince).
fn simulation(c: &mut Criterion) {
    use stance::io::{read_controls, read_heelstrike};
    use stance_runtime::config::Method;
    use stance_runtime::rhs::Rhs;
    use stance_runtime::simulate::{initial_state, Simulator, Trajectory};
    let model = reference();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let heel = read_heelstrike(&root.join("data/sidestep/heelstrike.yaml"), &model)
        .expect("bundled heel strike");
    let cfg = read_controls(&root.join("data/sidestep/controls.yaml"), &model)
        .expect("bundled controls")
        .run_config(&model);
    let mut rhs = Rhs::new(&model, &Folded);
    let mut y = vec![0.0; rhs.state_len()];
    initial_state(&mut rhs, &cfg, &heel.q, &heel.u, &mut y).expect("initial state");
    // Press the foot 8 mm into the floor so that the contact elements are loaded.
    y[model.coordinate_index("pelvis_tz").expect("pelvis_tz")] -= 0.008;
    let mut dy = vec![0.0; y.len()];
    c.bench_function("rhs/sidestep_loaded", |b| {
        b.iter(|| rhs.eval(&cfg, 0.03, black_box(&y), &mut dy))
    });
    let mut out = Trajectory::default();
    for method in [Method::RosenbrockW, Method::DormandPrince] {
        let mut run = cfg.clone();
        run.method = method;
        run.tolerances = method.tolerances();
        let mut sim = Simulator::new(&model, &Folded);
        c.bench_function(&format!("simulation_200ms/{method:?}"), |b| {
            b.iter(|| {
                sim.run(&run, black_box(&heel.q), &heel.u, &mut out)
                    .expect("bundled run")
            })
        });
    }
}

criterion_group!(simulations, simulation);
criterion_main!(benches, simulations);
