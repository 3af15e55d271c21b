//! Conservation laws of the reference model under Dormand-Prince integration: energy, momentum and static joint loads.
//!
//! Each law is checked with quantities computed independently of the implementation
//! under test: energy from the implementation's own `energy()`, but momentum from the
//! f64 instantiation of the codegen formulation, and static loads from segment masses
//! and poses alone.

use nalgebra::{Matrix3, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use stance_codegen::formulation::{transforms, velocities, world_poses, Values};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics, Integrator, Stats, Tolerances};

fn reference() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap()
}

/// A moderate random state `[q; u]`: angles and pelvis translations within ±0.5
/// (rad, m), wobbling-mass displacements within ±5 cm, every speed within ±2 (rad/s,
/// m/s).
fn random_state(model: &Model, rng: &mut StdRng) -> Vec<f64> {
    let n = model.nq();
    let wobbling: Vec<usize> = model.wobbling.iter().flat_map(|w| w.coordinates).collect();
    let q = (0..n).map(|i| {
        let range = if wobbling.contains(&i) { 0.05 } else { 0.5 };
        rng.gen_range(-range..range)
    });
    let q: Vec<f64> = q.collect();
    let u = (0..n).map(|_| rng.gen_range(-2.0..2.0));
    let u: Vec<f64> = u.collect();
    [q, u].concat()
}

/// Integrates the free motion (tau = 0, no wrenches) of `dynamics` from the state
/// `y = [q; u]` over `duration` s, reporting the state every `every` s (None: after
/// every step).
fn free_motion<D: Dynamics>(
    dynamics: &D,
    y: &mut [f64],
    duration: f64,
    tol: &Tolerances,
    every: Option<f64>,
    on_output: impl FnMut(f64, &[f64]),
) -> Stats {
    let sizes = dynamics.sizes();
    let n = sizes.nq;
    let (tau, wrenches) = (vec![0.0; n], vec![0.0; 6 * sizes.nsegment]);
    let mut ws = dynamics.workspace();
    let rhs = |_: f64, y: &[f64], dy: &mut [f64]| {
        let (q, u) = y.split_at(n);
        let (dq, du) = dy.split_at_mut(n);
        dq.copy_from_slice(u);
        dynamics.forward_dynamics(&mut ws, q, u, &tau, &wrenches, du);
    };
    Integrator::new(2 * n)
        .integrate(rhs, 0.0, duration, y, tol, every, on_output)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::from(v)
}

fn mat3(m: [[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// Linear momentum and angular momentum about the world origin, world frame, from the
/// codegen formulation in f64 (independent of both runtime implementations).
fn momentum(model: &Model, vals: &Values<f64>, q: &[f64], u: &[f64]) -> [Vector3<f64>; 2] {
    let tf = transforms(model, vals, q);
    let poses = world_poses(model, &tf);
    let vel = velocities(model, &tf, u);
    let (mut linear, mut angular) = (Vector3::zeros(), Vector3::zeros());
    for (s, seg) in model.segments.iter().enumerate() {
        let (rot, origin) = (mat3(poses[seg.link].0), vec3(poses[seg.link].1));
        // Link-frame angular velocity and origin velocity.
        let (w, v) = (vec3(vel[seg.link].0), vec3(vel[seg.link].1));
        let (m, c) = (vals.mass[s], vec3(vals.com[s]));
        let i = vals.inertia[s];
        let inertia = Matrix3::new(i[0], i[3], i[4], i[3], i[1], i[5], i[4], i[5], i[2]);
        let p = m * (rot * (v + w.cross(&c)));
        linear += p;
        // R I R^T w_world = R I w_link.
        angular += (origin + rot * c).cross(&p) + rot * (inertia * w);
    }
    [linear, angular]
}

/// Largest |E(t) - E(0)| over the free motion from `y` (checked after every accepted
/// step) and the energy scale: the largest |T| + |V| seen. E = T + V can be near zero
/// while T and V are large (V is zero at z = 0), so E itself is no scale; |T| + |V| is
/// the size of the numbers whose sum must stay fixed.
fn energy_drift(
    dynamics: &impl Dynamics,
    y: &mut [f64],
    duration: f64,
    tol: &Tolerances,
) -> (f64, f64, Stats) {
    let n = dynamics.sizes().nq;
    let mut ws = dynamics.workspace();
    let (mut first, mut scale, mut drift) = (None, 0.0f64, 0.0f64);
    let stats = free_motion(dynamics, y, duration, tol, None, |_, y| {
        let (kinetic, potential) = dynamics.energy(&mut ws, &y[..n], &y[n..]);
        let total = kinetic + potential;
        let e0 = *first.get_or_insert(total);
        scale = scale.max(kinetic.abs() + potential.abs());
        drift = drift.max((total - e0).abs());
    });
    (drift, scale, stats)
}

#[test]
fn energy_is_conserved_in_free_motion_under_gravity() {
    let model = reference();
    // rel 1e-6 drifts by ~2e-8 of the scale at seed 1: the check does see the integrator.
    let tol = Tolerances::new(1e-12, 1e-12);
    for seed in 1..4 {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut y = random_state(&model, &mut rng);
        let (drift, scale, stats) = energy_drift(&Folded, &mut y, 1.0, &tol);
        eprintln!(
            "energy, seed {seed}: drift {drift:.3e} J of scale {scale:.3e} J (relative {:.3e}); \
             {stats:?}",
            drift / scale
        );
        assert!(
            drift <= 1e-8 * scale,
            "seed {seed}: energy drift {drift:e} J, scale {scale:e} J"
        );
        // Not vacuous: the motion moved energy between T and V.
        assert!(scale > 100.0);
    }
}

#[test]
fn momentum_is_conserved_in_zero_gravity() {
    let mut model = reference();
    model.gravity = Vector3::zeros();
    let vals = Values::<f64>::folded(&model);
    let n = model.nq();
    let dynamics = GenericDynamics::new(model.clone());
    let mut rng = StdRng::seed_from_u64(2);
    let mut y = random_state(&model, &mut rng);
    let [p0, l0] = momentum(&model, &vals, &y[..n], &y[n..]);
    // Not vacuous: the state carries momentum of everyday size.
    assert!(p0.norm() > 1.0 && l0.norm() > 1.0, "p {p0}, L {l0}");
    let tol = Tolerances::new(1e-11, 1e-11);
    let (mut dp, mut dl) = (0.0f64, 0.0f64);
    let stats = free_motion(&dynamics, &mut y, 1.0, &tol, None, |_, y| {
        let [p, l] = momentum(&model, &vals, &y[..n], &y[n..]);
        dp = dp.max((p - p0).norm());
        dl = dl.max((l - l0).norm());
    });
    eprintln!(
        "momentum: |p0| {:.3} kg m/s, drift {dp:.3e} (relative {:.3e}); |L0| {:.3} kg m^2/s, \
         drift {dl:.3e} (relative {:.3e}); {stats:?}",
        p0.norm(),
        dp / p0.norm(),
        l0.norm(),
        dl / l0.norm()
    );
    // Relative to the conserved vector's own size (checked above to be substantial).
    assert!(dp <= 1e-9 * p0.norm(), "linear momentum drift {dp:e}");
    assert!(dl <= 1e-9 * l0.norm(), "angular momentum drift {dl:e}");
}

#[test]
fn momentum_functions_see_the_motion_and_gravity() {
    let model = reference();
    let vals = Values::<f64>::folded(&model);
    let n = model.nq();
    let mass = model.total_mass();
    // A pure pelvis translation moves every mass with it.
    let mut u = vec![0.0; n];
    u[model.coordinate_index("pelvis_ty").unwrap()] = 1.5;
    let [p, _] = momentum(&model, &vals, &vec![0.0; n], &u);
    assert!((p - Vector3::new(0.0, 1.5 * mass, 0.0)).norm() < 1e-12 * mass);
    // Under gravity the same functions see the impulse of the weight: p(t) = p0 + M g t.
    let mut rng = StdRng::seed_from_u64(3);
    let mut y = random_state(&model, &mut rng);
    let [p0, _] = momentum(&model, &vals, &y[..n], &y[n..]);
    let mut worst = 0.0f64;
    free_motion(
        &Folded,
        &mut y,
        0.5,
        &Tolerances::new(1e-11, 1e-11),
        Some(0.05),
        |t, y| {
            let [p, _] = momentum(&model, &vals, &y[..n], &y[n..]);
            worst = worst.max((p - p0 - mass * model.gravity * t).norm());
        },
    );
    assert!(worst < 1e-9 * mass * 9.81, "impulse mismatch {worst:e}");
}

/// Held still (u = 0, tau = bias) in a posture, every joint carries the weight of the
/// segments beyond it: force -m g and moment -(c - o) x m g about the joint centre o,
/// for the subtree mass m and subtree COM c.
/// Returns the worst qdd and the worst force and moment errors relative to their scales.
fn check_static_loads(what: &str, dynamics: &impl Dynamics, model: &Model, q: &[f64]) -> [f64; 3] {
    let (n, ns) = (model.nq(), model.segments.len());
    let mut ws = dynamics.workspace();
    let zero_u = vec![0.0; n];
    let zero_w = vec![0.0; 6 * ns];
    let (mut tau, mut qdd) = (vec![0.0; n], vec![0.0; n]);
    dynamics.bias(&mut ws, q, &zero_u, &mut tau);
    dynamics.forward_dynamics(&mut ws, q, &zero_u, &tau, &zero_w, &mut qdd);
    let worst_qdd = qdd.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // Accelerations are judged against g (per metre of lever for rotations).
    assert!(worst_qdd < 1e-9 * 9.81, "{what}: qdd not zero: {qdd:?}");
    let mut loads = vec![0.0; 6 * ns];
    dynamics.reaction_loads(&mut ws, q, &zero_u, &qdd, &zero_w, &mut loads);
    let mut poses = vec![0.0; 12 * ns];
    dynamics.segment_poses(&mut ws, q, &mut poses);

    let rot = |s: usize| Matrix3::from_row_slice(&poses[12 * s..12 * s + 9]);
    let origin = |s: usize| Vector3::from_column_slice(&poses[12 * s + 9..12 * s + 12]);
    // Subtree mass and first moment (sum m c_world) per segment.
    let mut sub_mass = vec![0.0; ns];
    let mut sub_moment = vec![Vector3::zeros(); ns];
    for (j, seg) in model.segments.iter().enumerate() {
        let com = origin(j) + rot(j) * seg.com;
        let mut a = Some(j);
        while let Some(i) = a {
            sub_mass[i] += seg.mass;
            sub_moment[i] += seg.mass * com;
            a = model.segments[i].parent;
        }
    }
    let g = model.gravity;
    // Scales: the whole weight, and the whole weight on the longest lever in this posture.
    let weight = model.total_mass() * g.norm();
    let lever = (0..ns)
        .filter(|&i| sub_mass[i] > 0.0)
        .map(|i| (sub_moment[i] / sub_mass[i] - origin(i)).norm())
        .fold(0.0f64, f64::max);
    let (mut worst_force, mut worst_moment) = (0.0f64, 0.0f64);
    for (i, seg) in model.segments.iter().enumerate() {
        let force = rot(i) * Vector3::from_column_slice(&loads[6 * i..6 * i + 3]);
        let moment = rot(i) * Vector3::from_column_slice(&loads[6 * i + 3..6 * i + 6]);
        let weight_force = sub_mass[i] * g;
        let expected_force = -weight_force;
        let expected_moment = -(sub_moment[i] - sub_mass[i] * origin(i)).cross(&g);
        let name = &seg.name;
        worst_force = worst_force.max((force - expected_force).norm() / weight);
        worst_moment = worst_moment.max((moment - expected_moment).norm() / (weight * lever));
        assert!(
            (force - expected_force).norm() <= 1e-9 * weight,
            "{what} {name}: force {force} vs {expected_force}"
        );
        assert!(
            (moment - expected_moment).norm() <= 1e-9 * weight * lever,
            "{what} {name}: moment {moment} vs {expected_moment}"
        );
    }
    [worst_qdd, worst_force, worst_moment]
}

#[test]
fn static_reaction_loads_carry_the_weight_beyond_each_joint() {
    let model = reference();
    let generic = GenericDynamics::new(model.clone());
    let mut rng = StdRng::seed_from_u64(4);
    let mut worst = [[0.0f64; 3]; 2];
    for _ in 0..5 {
        let q = random_state(&model, &mut rng)[..model.nq()].to_vec();
        let results = [
            check_static_loads("generated", &Folded, &model, &q),
            check_static_loads("generic", &generic, &model, &q),
        ];
        for (w, r) in worst.iter_mut().zip(results) {
            for k in 0..3 {
                w[k] = w[k].max(r[k]);
            }
        }
    }
    for (what, [qdd, force, moment]) in ["generated", "generic"].iter().zip(worst) {
        eprintln!(
            "static loads, {what}: |qdd| {qdd:.2e}, force error {force:.2e}, \
             moment error {moment:.2e} (relative)"
        );
    }
}
