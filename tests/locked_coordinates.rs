//! Locked coordinates (`RunConfig::locked`): closed form, invariants and a full run.

use stance::bundled;
use stance::simulation::load_inputs;
use stance_generated::{double_pendulum, mclean2003::Folded};
use stance_model::Model;
use stance_runtime::config::{Method, RunConfig};
use stance_runtime::rhs::Rhs;
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::{Dynamics, GenericDynamics, Integrator, Tolerances};

const G: f64 = 9.81;

fn pendulum() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/double_pendulum.yaml"
    ))
    .unwrap()
}

/// The double pendulum with its elbow locked at `beta` is one rigid body swinging about
/// the shoulder: theta'' = torque / I with I and the gravity torque of both links at
/// their fixed relative pose (angles about +x, zero hanging down).
fn rigid_pendulum_acceleration(model: &Model, theta: f64, beta: f64) -> f64 {
    let (s1, s2) = (&model.segments[0], &model.segments[1]);
    let (c1, c2) = (-s1.com[2], -s2.com[2]);
    let l1 = -model.joints[1].origin[2];
    // Centres of mass in the upper link's frame (y, z).
    let r1 = (0.0, -c1);
    let r2 = (c2 * beta.sin(), -l1 - c2 * beta.cos());
    let inertia = s1.inertia[(0, 0)]
        + s1.mass * (r1.0 * r1.0 + r1.1 * r1.1)
        + s2.inertia[(0, 0)]
        + s2.mass * (r2.0 * r2.0 + r2.1 * r2.1);
    // World height of a point (y, z) of the upper frame is y sin(theta) + z cos(theta);
    // the torque is minus the derivative of the potential energy.
    let torque: f64 = [(s1.mass, r1), (s2.mass, r2)]
        .iter()
        .map(|(m, (y, z))| -m * G * (y * theta.cos() - z * theta.sin()))
        .sum();
    torque / inertia
}

fn locked_rhs<D: Dynamics>(model: &Model, dynamics: &D, y: &[f64], locked: Vec<usize>) -> Vec<f64> {
    let mut rhs = Rhs::new(model, dynamics);
    let cfg = RunConfig {
        locked,
        ..RunConfig::new(model, 0.0)
    };
    let mut dy = vec![0.0; y.len()];
    rhs.eval(&cfg, 0.0, y, &mut dy);
    dy
}

#[test]
fn locked_elbow_swings_as_one_rigid_pendulum() {
    let model = pendulum();
    let generic = GenericDynamics::new(model.clone());
    for (theta, beta, u1) in [
        (0.3, -0.7, 1.1),
        (2.9, 1.4, -0.4),
        (-1.2, 3.0, 3.0),
        (0.0, 0.0, 0.0),
    ] {
        let y = [theta, beta, u1, 0.0];
        let expected = rigid_pendulum_acceleration(&model, theta, beta);
        for dy in [
            locked_rhs(&model, &double_pendulum::Folded, &y, vec![1]),
            locked_rhs(&model, &generic, &y, vec![1]),
        ] {
            assert_eq!(dy[0], u1);
            assert_eq!(dy[1], 0.0, "a locked coordinate does not move");
            assert_eq!(dy[3], 0.0, "nor accelerate");
            assert!(
                (dy[2] - expected).abs() < 1e-12 * (1.0 + expected.abs()),
                "theta'' {} against the rigid pendulum's {expected} at {y:?}",
                dy[2]
            );
        }
        // Unlocked, the elbow does accelerate (the test would not see a lock that did nothing).
        let free = locked_rhs(&model, &generic, &y, vec![]);
        if theta != 0.0 {
            assert!(free[3].abs() > 1e-3);
        }
    }
}

#[test]
fn locked_pendulum_conserves_energy_and_holds_its_angle() {
    let model = pendulum();
    let d = double_pendulum::Folded;
    let mut rhs = Rhs::new(&model, &d);
    let cfg = RunConfig {
        locked: vec![1],
        ..RunConfig::new(&model, 0.0)
    };
    let mut ws = d.workspace();
    let mut y = vec![1.0, 0.8, 0.5, 0.0];
    let energy = |ws: &mut _, y: &[f64]| {
        let (k, p) = d.energy(ws, &y[..2], &y[2..]);
        k + p
    };
    let e0 = energy(&mut ws, &y);
    Integrator::new(4)
        .integrate(
            |t, y, dy| rhs.eval(&cfg, t, y, dy),
            0.0,
            2.0,
            &mut y,
            &Tolerances::new(1e-11, 1e-13),
            None,
            |_, y| assert_eq!((y[1], y[3]), (0.8, 0.0)),
        )
        .unwrap();
    let drift = (energy(&mut ws, &y) - e0).abs() / e0.abs();
    assert!(drift < 1e-8, "relative energy drift {drift:e}");
}

fn run_with_subtalar_locked(method: Method) -> (Vec<f64>, Trajectory, Trajectory) {
    let (model, heel, cfg) = load_inputs(
        &bundled::model(),
        &bundled::sidestep_controls(),
        &bundled::sidestep_heelstrike(),
    )
    .unwrap();
    let k = model.coordinate_index("subtalar_inversion").unwrap();
    let d = Folded;
    let mut sim = Simulator::new(&model, &d);
    let free_cfg = RunConfig {
        method,
        tolerances: method.tolerances(),
        ..cfg
    };
    let locked_cfg = RunConfig {
        locked: vec![k],
        ..free_cfg.clone()
    };
    let (mut free, mut locked) = (Trajectory::default(), Trajectory::default());
    sim.run(&free_cfg, &heel.q, &heel.u, &mut free).unwrap();
    sim.run(&locked_cfg, &heel.q, &heel.u, &mut locked).unwrap();
    let nq = model.nq();
    let held: Vec<f64> = locked
        .q
        .chunks(nq)
        .map(|q| q[k] - heel.q[k])
        .chain(locked.u.chunks(nq).map(|u| u[k]))
        .collect();
    let moved = free
        .q
        .chunks(nq)
        .map(|q| (q[k] - heel.q[k]).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 0.01,
        "the free subtalar moves ({moved} rad), or the test sees nothing"
    );
    (held, free, locked)
}

#[test]
fn locked_subtalar_stays_at_its_heel_strike_angle_with_either_method() {
    for method in [Method::RosenbrockW, Method::DormandPrince] {
        let (held, free, locked) = run_with_subtalar_locked(method);
        let worst = held.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(
            worst < 1e-12,
            "{method:?}: locked subtalar moved by {worst:e}"
        );
        // The foot still lands and carries the body.
        let peak = |t: &Trajectory| t.grf.chunks(3).map(|g| g[2]).fold(0.0, f64::max);
        assert!(peak(&locked) > 1000.0 && peak(&free) > 1000.0);
        assert_eq!(locked.len(), free.len());
    }
}

/// On the full model (many free coordinates, so the compacted free block and its
/// triangle are exercised): the locked accelerations satisfy the free coordinates'
/// equations of motion, (M qdd_locked)_F = (M qdd_free)_F, with qdd_L = 0.
#[test]
fn locked_accelerations_satisfy_the_free_equations_of_motion() {
    let (model, heel, cfg) = load_inputs(
        &bundled::model(),
        &bundled::sidestep_controls(),
        &bundled::sidestep_heelstrike(),
    )
    .unwrap();
    let d = Folded;
    let nq = model.nq();
    let locked: Vec<usize> = ["subtalar_inversion", "hip_adduction"]
        .iter()
        .map(|n| model.coordinate_index(n).unwrap())
        .collect();
    let mut rhs = Rhs::new(&model, &d);
    let mut y = vec![0.0; rhs.state_len()];
    stance_runtime::simulate::initial_state(&mut rhs, &cfg, &heel.q, &heel.u, &mut y).unwrap();
    // Speeds of the locked coordinates are zero in a locked run; give the free ones a push.
    for (k, u) in y[nq..2 * nq].iter_mut().enumerate() {
        if locked.contains(&k) {
            *u = 0.0;
        } else {
            *u += 0.1 * (k as f64 - 8.0);
        }
    }
    let free = locked_rhs(&model, &d, &y, vec![]);
    let held = locked_rhs(&model, &d, &y, locked.clone());
    let mut ws = d.workspace();
    let mut m = vec![0.0; nq * nq];
    d.mass_matrix(&mut ws, &y[..nq], &mut m);
    let force = |qdd: &[f64], i: usize| -> f64 { (0..nq).map(|j| m[i * nq + j] * qdd[j]).sum() };
    for i in 0..nq {
        if locked.contains(&i) {
            assert_eq!(held[nq + i], 0.0);
            continue;
        }
        let (a, b) = (force(&held[nq..2 * nq], i), force(&free[nq..2 * nq], i));
        assert!(
            (a - b).abs() < 1e-9 * (1.0 + b.abs()),
            "row {i}: {a} vs {b}"
        );
    }
    // And the lock changes the free accelerations (the test sees a lock that did nothing).
    let moved = (0..nq).any(|i| !locked.contains(&i) && (held[nq + i] - free[nq + i]).abs() > 1e-3);
    assert!(moved);
}
