//! Generated derivatives of the forward dynamics against central finite differences of
//! the generic dynamics (two trees, 1,000 random states each), folded against
//! runtime-parameter code, and the one-link hinge against its closed form.
//!
//! Norm: per output (qdd, d qdd / dq, d qdd / du), the largest absolute difference over
//! max(1, the largest magnitude of the reference's entries), so that entries which cancel
//! to near zero are judged on the scale of the matrix.

use rand::{rngs::StdRng, Rng, SeedableRng};
use stance_generated::{hinge, mclean2003, mclean2003_knee_rotation, Engine, EngineKind};
use stance_model::{AxisKind, Model};
use stance_runtime::{Dynamics, GenericDynamics};

const STATES: usize = 1000;

fn load(name: &str) -> Model {
    Model::load(format!("{}/model/{name}.yaml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

struct State {
    q: Vec<f64>,
    u: Vec<f64>,
    tau: Vec<f64>,
    w: Vec<f64>,
}

/// Angles within ±1.2 rad, translations (pelvis, wobbling masses) within ±5 cm, speeds
/// within ±4 rad/s or m/s, generalized forces within ±80 N m and wrench components within
/// ±200 N or N m: the ranges of `tests/generated_vs_generic.rs`.
fn random_state(model: &Model, rng: &mut StdRng) -> State {
    let n = model.nq();
    State {
        q: model
            .coordinates
            .iter()
            .map(|c| match c.kind {
                AxisKind::Revolute => rng.gen_range(-1.2..1.2),
                AxisKind::Prismatic => rng.gen_range(-0.05..0.05),
            })
            .collect(),
        u: (0..n).map(|_| rng.gen_range(-4.0..4.0)).collect(),
        tau: (0..n).map(|_| rng.gen_range(-80.0..80.0)).collect(),
        w: (0..6 * model.segments.len())
            .map(|_| rng.gen_range(-200.0..200.0))
            .collect(),
    }
}

/// qdd, d qdd / dq, d qdd / du.
fn derivatives<D: Dynamics>(d: &D, ws: &mut D::Workspace, s: &State) -> [Vec<f64>; 3] {
    let n = s.q.len();
    let (mut qdd, mut dq, mut du) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * n]);
    d.forward_dynamics_derivatives(ws, &s.q, &s.u, &s.tau, &s.w, &mut qdd, &mut dq, &mut du);
    [qdd, dq, du]
}

/// The norm of the module doc: max |a - b| / max(1, max |b|).
fn relative(a: &[f64], reference: &[f64]) -> f64 {
    assert_eq!(a.len(), reference.len());
    let scale = reference.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(reference)
        .map(|(x, y)| {
            assert!(x.is_finite() && y.is_finite(), "not finite: {x} {y}");
            (x - y).abs() / scale
        })
        .fold(0.0, f64::max)
}

/// The largest relative difference of each output of `a` from `b` over `STATES` random
/// states of `model`, after asserting it below `tol` at every state.
fn worst_over_states(
    model: &Model,
    a: &impl Dynamics,
    b: &impl Dynamics,
    tol: f64,
    seed: u64,
) -> [f64; 3] {
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut wa, mut wb) = (a.workspace(), b.workspace());
    let mut worst = [0.0f64; 3];
    for k in 0..STATES {
        let s = random_state(model, &mut rng);
        let (da, db) = (derivatives(a, &mut wa, &s), derivatives(b, &mut wb, &s));
        for (out, name) in ["qdd", "dqdd_dq", "dqdd_du"].iter().enumerate() {
            let e = relative(&da[out], &db[out]);
            assert!(
                e <= tol,
                "{}: state {k}: {name} differs by {e:e}",
                model.name
            );
            worst[out] = worst[out].max(e);
        }
    }
    worst
}

#[test]
fn reference_model_derivatives_match_central_differences_of_the_generic_dynamics() {
    let model = load("mclean2003");
    let generic = GenericDynamics::new(model.clone());
    let worst = worst_over_states(&model, &mclean2003::Folded, &generic, 1e-6, 12);
    println!("mclean2003, folded against generic differences: {worst:?}");
}

#[test]
fn knee_rotation_model_derivatives_match_central_differences_of_the_generic_dynamics() {
    let model = load("mclean2003_knee_rotation");
    assert_eq!(model.nq(), 19);
    let knee = model
        .coordinate_index("knee_rotation")
        .expect("the added axis");
    assert_eq!(
        model.coordinates[knee - 1].name,
        "knee_extension",
        "after the extension axis"
    );
    // The model file runs on code generated for it.
    let engine = Engine::for_model(&model);
    assert_eq!(engine.kind(), EngineKind::Folded, "{:?}", engine.note());
    let generic = GenericDynamics::new(model.clone());
    let worst = worst_over_states(&model, &engine, &generic, 1e-6, 13);
    println!("mclean2003_knee_rotation, folded against generic differences: {worst:?}");
    // Its runtime-parameter code too (it takes the file's numbers).
    let param = mclean2003_knee_rotation::Param::new(&model).unwrap();
    worst_over_states(&model, &param, &engine, 1e-12, 14);
}

#[test]
fn folded_and_runtime_parameter_derivatives_agree() {
    let model = load("mclean2003");
    let param = mclean2003::Param::new(&model).unwrap();
    let worst = worst_over_states(&model, &param, &mclean2003::Folded, 1e-12, 15);
    println!("mclean2003, param against folded: {worst:?}");
    // The runtime-parameter code reads its numbers: with a 5 % heavier femur it differs
    // from the folded code, and matches the generic differences of that model.
    let mut heavier = model.clone();
    heavier.segments[1].mass *= 1.05;
    let param = mclean2003::Param::new(&heavier).unwrap();
    let s = random_state(&model, &mut StdRng::seed_from_u64(17));
    let a = derivatives(&param, &mut param.workspace(), &s);
    let b = derivatives(&mclean2003::Folded, &mut mclean2003::Folded.workspace(), &s);
    assert!(
        relative(&a[1], &b[1]) > 1e-6,
        "a heavier femur changes d qdd / dq"
    );
    let generic = GenericDynamics::new(heavier);
    let c = derivatives(&generic, &mut generic.workspace(), &s);
    for out in 0..3 {
        assert!(relative(&a[out], &c[out]) < 1e-6, "output {out}");
    }
}

/// The hinge (model/hinge.yaml): one body of mass m on an axis along x through its
/// origin, COM c, inertia I_xx about the COM, gravity g down z. Its COM height is
/// o_z + c_y sin q + c_z cos q, so
/// `(I_xx + m (c_y^2 + c_z^2)) qdd = tau + n_x - m g (c_y cos q - c_z sin q)`, with n_x the
/// wrench's moment about the axis (its force acts at the origin, on the axis), and
/// `d qdd / dq = m g (c_y sin q + c_z cos q) / (I_xx + m (c_y^2 + c_z^2))`,
/// `d qdd / du = 0`.
#[test]
fn hinge_derivatives_have_their_closed_form() {
    let model = load("hinge");
    // The file's numbers, which the closed form uses.
    let (m, cy, cz, ixx, g) = (2.5, 0.1, -0.3, 0.04, 9.81);
    let body = &model.segments[0];
    assert_eq!(
        (body.mass, body.com[1], body.com[2], body.inertia[(0, 0)]),
        (m, cy, cz, ixx)
    );
    assert_eq!(model.gravity.z, -g);
    let inertia = ixx + m * (cy * cy + cz * cz);
    let param = hinge::Param::new(&model).unwrap();
    let generic = GenericDynamics::new(model.clone());
    let mut rng = StdRng::seed_from_u64(16);
    for _ in 0..200 {
        let s = random_state(&model, &mut rng);
        let q = s.q[0];
        let qdd = (s.tau[0] + s.w[3] - m * g * (cy * q.cos() - cz * q.sin())) / inertia;
        let dq = m * g * (cy * q.sin() + cz * q.cos()) / inertia;
        let closed = [vec![qdd], vec![dq], vec![0.0]];
        let folded = derivatives(&hinge::Folded, &mut hinge::Folded.workspace(), &s);
        let by_param = derivatives(&param, &mut param.workspace(), &s);
        let by_generic = derivatives(&generic, &mut generic.workspace(), &s);
        for out in 0..3 {
            assert!(
                relative(&folded[out], &closed[out]) < 1e-12,
                "folded {out}: {folded:?} against {closed:?}"
            );
            assert!(
                relative(&by_param[out], &closed[out]) < 1e-12,
                "param {out}: {by_param:?}"
            );
            assert!(
                relative(&by_generic[out], &closed[out]) < 1e-8,
                "generic {out}: {by_generic:?}"
            );
        }
    }
}
