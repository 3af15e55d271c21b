//! Generic (Featherstone) dynamics against closed forms, energy and each other.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use stance_model::{Model, Motion};
use stance_runtime::generic::GenericWorkspace;
use stance_runtime::{Dynamics, GenericDynamics};

/// A branching tree that reaches what the shipped models do not: joint orientations,
/// oblique axes, a prismatic axis after a revolute one, a fixed joint, products of
/// inertia, a wobbling mass on a rotated host and gravity off the z axis.
const TWISTED: &str = r#"
name: twisted
gravity: [0.3, -1.2, -9.7]
segments:
  - {name: base, mass: 3.0, com: [0.02, -0.03, 0.1], inertia: {xx: 0.05, yy: 0.06, zz: 0.04, xy: 0.002, xz: -0.001, yz: 0.003}}
  - {name: arm, mass: 1.2, com: [0.1, 0.02, -0.2], inertia: {xx: 0.02, yy: 0.025, zz: 0.01, xy: 0.001}}
  - {name: bracket, mass: 0.4, com: [0.0, 0.05, 0.0], inertia: {xx: 0.001, yy: 0.001, zz: 0.001}}
  - {name: slider, mass: 0.8, com: [0.03, 0.0, -0.05], inertia: {xx: 0.004, yy: 0.005, zz: 0.003, yz: 0.0005}}
  - {name: leg, mass: 2.0, com: [0.0, -0.1, -0.25], inertia: {xx: 0.03, yy: 0.03, zz: 0.008}}
joints:
  - name: root
    parent: ground
    child: base
    origin: [0.1, -0.2, 1.0]
    orientation_deg: [10, -20, 30]
    axes:
      - {coordinate: root_x, type: prismatic, axis: [1, 0, 0], positive: "slide"}
      - {coordinate: root_spin, type: revolute, axis: [0.2, 0.3, 1.0], positive: "spin"}
      - {coordinate: root_s, type: prismatic, axis: [0, 0.6, 0.8], positive: "slide"}
  - name: shoulder
    parent: base
    child: arm
    origin: [0.15, 0.0, 0.2]
    orientation_deg: [0, 45, 0]
    axes:
      - {coordinate: shoulder_a, type: revolute, axis: [1, 0, 0], positive: "a"}
      - {coordinate: shoulder_b, type: revolute, axis: [0, 1, 1], positive: "b"}
  - {name: weld, parent: arm, child: bracket, origin: [0.05, 0.1, -0.3], orientation_deg: [90, 0, 15]}
  - name: rail
    parent: bracket
    child: slider
    origin: [0.0, 0.02, 0.0]
    orientation_deg: [0, 0, -60]
    axes: [{coordinate: rail, type: prismatic, axis: [1, 1, 0], positive: "out"}]
  - name: hip
    parent: base
    child: leg
    origin: [-0.1, 0.05, -0.05]
    orientation_deg: [-15, 5, 0]
    axes: [{coordinate: hip, type: revolute, axis: [0, 1, 0], positive: "swing"}]
wobbling_masses:
  - {name: lump, host: leg, mass: 0.7, position: [0.0, 0.0, -0.2], stiffness: [100, 100, 100], damping: [1, 1, 1]}
contacts:
  - segment: slider
    stiffness: 1000.0
    damping: 10.0
    friction_damping: 10.0
    friction_f0: 10.0
    points:
      - {name: tip, position: [0.1, -0.05, -0.1]}
      - {name: heel, position: [-0.1, 0.02, 0.0]}
"#;

fn load(name: &str) -> Model {
    if name == "twisted" {
        return Model::from_yaml(TWISTED, "twisted").expect("the twisted model is valid");
    }
    let path = format!("{}/../model/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
    Model::load(&path).unwrap_or_else(|e| panic!("{path}: {e:?}"))
}

/// The models that the general (not closed-form) tests run on.
const GENERAL: [&str; 2] = ["mclean2003", "twisted"];

/// A model's dynamics with a workspace and allocating wrappers, for terse tests.
struct Eval {
    dynamics: GenericDynamics,
    ws: GenericWorkspace,
    n: usize,
    nseg: usize,
}

impl Eval {
    fn new(name: &str) -> Eval {
        let dynamics = GenericDynamics::new(load(name));
        let ws = dynamics.workspace();
        let sizes = dynamics.sizes();
        Eval {
            dynamics,
            ws,
            n: sizes.nq,
            nseg: sizes.nsegment,
        }
    }

    fn model(&self) -> &Model {
        self.dynamics.model()
    }

    fn mass_matrix(&mut self, q: &[f64]) -> DMatrix<f64> {
        let mut m = vec![0.0; self.n * self.n];
        self.dynamics.mass_matrix(&mut self.ws, q, &mut m);
        DMatrix::from_row_slice(self.n, self.n, &m)
    }

    fn bias(&mut self, q: &[f64], u: &[f64]) -> DVector<f64> {
        let mut b = vec![0.0; self.n];
        self.dynamics.bias(&mut self.ws, q, u, &mut b);
        DVector::from_vec(b)
    }

    fn forward(&mut self, q: &[f64], u: &[f64], tau: &[f64], wrenches: &[f64]) -> DVector<f64> {
        let mut qdd = vec![0.0; self.n];
        self.dynamics
            .forward_dynamics(&mut self.ws, q, u, tau, wrenches, &mut qdd);
        DVector::from_vec(qdd)
    }

    fn loads(&mut self, q: &[f64], u: &[f64], qdd: &[f64], wrenches: &[f64]) -> Vec<f64> {
        let mut loads = vec![0.0; 6 * self.nseg];
        self.dynamics
            .reaction_loads(&mut self.ws, q, u, qdd, wrenches, &mut loads);
        loads
    }

    /// (world-from-segment rotation, origin) of segment `s`.
    fn pose(&mut self, q: &[f64], s: usize) -> (Matrix3<f64>, Vector3<f64>) {
        let mut poses = vec![0.0; 12 * self.nseg];
        self.dynamics.segment_poses(&mut self.ws, q, &mut poses);
        let p = &poses[12 * s..12 * s + 12];
        (
            Matrix3::from_row_slice(&p[..9]),
            Vector3::new(p[9], p[10], p[11]),
        )
    }

    fn contacts(&mut self, q: &[f64], u: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let nc = 3 * self.model().contact_points.len();
        let (mut pos, mut vel) = (vec![0.0; nc], vec![0.0; nc]);
        self.dynamics
            .contact_points(&mut self.ws, q, u, &mut pos, &mut vel);
        (pos, vel)
    }

    fn energy(&mut self, q: &[f64], u: &[f64]) -> (f64, f64) {
        self.dynamics.energy(&mut self.ws, q, u)
    }
}

fn random_vec(rng: &mut StdRng, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.gen_range(-scale..scale)).collect()
}

/// A random state: q, u, tau, wrenches.
fn random_state(rng: &mut StdRng, e: &Eval) -> [Vec<f64>; 4] {
    [
        random_vec(rng, e.n, 1.0),
        random_vec(rng, e.n, 2.0),
        random_vec(rng, e.n, 50.0),
        random_vec(rng, 6 * e.nseg, 20.0),
    ]
}

fn assert_close(got: &DVector<f64>, want: &DVector<f64>, rel: f64, what: &str) {
    let err = (got - want).norm();
    let scale = want.norm().max(1.0);
    assert!(
        err <= rel * scale,
        "{what}: error {err:e} > {rel:e} * {scale:e}\n got {got}\nwant {want}"
    );
}

fn plus(a: &[f64], b: &[f64], h: f64) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + h * y).collect()
}

fn unit(n: usize, k: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[k] = 1.0;
    e
}

#[test]
fn is_send_and_sync() {
    fn check<T: Send + Sync>() {}
    fn check_send<T: Send>() {}
    check::<GenericDynamics>();
    check_send::<GenericWorkspace>();
}

#[test]
fn sizes_are_the_models() {
    let e = Eval::new("mclean2003");
    assert_eq!(e.dynamics.sizes(), e.model().sizes());
    assert_eq!(e.n, 18);
}

#[test]
fn aba_agrees_with_mass_matrix_solve() {
    for name in GENERAL {
        aba_agrees_with_mass_matrix_solve_on(name);
    }
}

fn aba_agrees_with_mass_matrix_solve_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(1);
    let no_wrenches = vec![0.0; 6 * e.nseg];
    for _ in 0..20 {
        let [q, u, tau, _] = random_state(&mut rng, &e);
        let m = e.mass_matrix(&q);
        let rhs = DVector::from_column_slice(&tau) - e.bias(&q, &u);
        let want = m.lu().solve(&rhs).expect("M is invertible");
        let got = e.forward(&q, &u, &tau, &no_wrenches);
        assert_close(&got, &want, 1e-9, "ABA vs M \\ (tau - bias)");
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    for name in GENERAL {
        mass_matrix_is_symmetric_positive_definite_on(name);
    }
}

fn mass_matrix_is_symmetric_positive_definite_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(2);
    for _ in 0..10 {
        let [q, ..] = random_state(&mut rng, &e);
        let m = e.mass_matrix(&q);
        assert!((&m - m.transpose()).norm() < 1e-12 * m.norm());
        assert!(m.cholesky().is_some(), "M is not positive definite");
    }
}

#[test]
fn kinetic_energy_is_half_u_m_u() {
    for name in GENERAL {
        kinetic_energy_is_half_u_m_u_on(name);
    }
}

fn kinetic_energy_is_half_u_m_u_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..10 {
        let [q, u, ..] = random_state(&mut rng, &e);
        let m = e.mass_matrix(&q);
        let uv = DVector::from_column_slice(&u);
        let want = 0.5 * uv.dot(&(&m * &uv));
        let (kinetic, _) = e.energy(&q, &u);
        assert!(
            (kinetic - want).abs() <= 1e-10 * want,
            "{kinetic} vs {want}"
        );
    }
}

#[test]
fn gravity_bias_is_the_potential_gradient() {
    for name in GENERAL {
        gravity_bias_is_the_potential_gradient_on(name);
    }
}

fn gravity_bias_is_the_potential_gradient_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(4);
    let zero = vec![0.0; e.n];
    let h = 1e-6;
    for _ in 0..5 {
        let [q, ..] = random_state(&mut rng, &e);
        let gravity = e.bias(&q, &zero);
        let gradient = DVector::from_fn(e.n, |k, _| {
            let dk = unit(e.n, k);
            let (_, vp) = e.energy(&plus(&q, &dk, h), &zero);
            let (_, vm) = e.energy(&plus(&q, &dk, -h), &zero);
            (vp - vm) / (2.0 * h)
        });
        assert_close(&gravity, &gradient, 1e-7, "G vs dV/dq");
    }
}

/// d(T + V)/dt = u . tau along the motion: checks the velocity terms of the bias, which
/// the potential-gradient test does not reach.
#[test]
fn power_balance_holds_along_the_motion() {
    for name in GENERAL {
        power_balance_holds_along_the_motion_on(name);
    }
}

fn power_balance_holds_along_the_motion_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(5);
    let no_wrenches = vec![0.0; 6 * e.nseg];
    let h = 1e-6;
    for _ in 0..10 {
        let [q, u, tau, _] = random_state(&mut rng, &e);
        let qdd = e.forward(&q, &u, &tau, &no_wrenches);
        let total = |e: &mut Eval, s: f64| {
            let (t, v) = e.energy(&plus(&q, &u, s * h), &plus(&u, qdd.as_slice(), s * h));
            t + v
        };
        let rate = (total(&mut e, 1.0) - total(&mut e, -1.0)) / (2.0 * h);
        let power: f64 = u.iter().zip(&tau).map(|(a, b)| a * b).sum();
        assert!(
            (rate - power).abs() <= 1e-5 * power.abs().max(1.0),
            "dE/dt {rate} vs power {power}"
        );
    }
}

/// The generalized force of each segment's wrench by virtual work on finite-difference
/// segment velocities: Q_k = f . v_origin + n . omega per unit u_k, in segment axes.
fn wrench_generalized_forces(e: &mut Eval, q: &[f64], wrenches: &[f64]) -> DVector<f64> {
    let h = 1e-6;
    DVector::from_fn(e.n, |k, _| {
        let dk = unit(e.n, k);
        let mut total = 0.0;
        for s in 0..e.nseg {
            let (r, _) = e.pose(q, s);
            let (rp, pp) = e.pose(&plus(q, &dk, h), s);
            let (rm, pm) = e.pose(&plus(q, &dk, -h), s);
            let vel = r.transpose() * (pp - pm) / (2.0 * h);
            let spin = r.transpose() * (rp - rm) / (2.0 * h);
            let omega = Vector3::new(spin[(2, 1)], spin[(0, 2)], spin[(1, 0)]);
            let w = &wrenches[6 * s..6 * s + 6];
            total += Vector3::new(w[0], w[1], w[2]).dot(&vel);
            total += Vector3::new(w[3], w[4], w[5]).dot(&omega);
        }
        total
    })
}

#[test]
fn wrenches_enter_as_virtual_work() {
    for name in GENERAL {
        wrenches_enter_as_virtual_work_on(name);
    }
}

fn wrenches_enter_as_virtual_work_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(6);
    for _ in 0..5 {
        let [q, u, tau, w] = random_state(&mut rng, &e);
        let q_ext = wrench_generalized_forces(&mut e, &q, &w);
        let m = e.mass_matrix(&q);
        let rhs = DVector::from_column_slice(&tau) - e.bias(&q, &u) + q_ext;
        let want = m.lu().solve(&rhs).expect("M is invertible");
        let got = e.forward(&q, &u, &tau, &w);
        assert_close(
            &got,
            &want,
            1e-6,
            "ABA with wrenches vs M \\ (tau - bias + J^T w)",
        );
    }
}

#[test]
fn wrenches_that_cancel_gravity_leave_the_model_at_rest() {
    for name in GENERAL {
        wrenches_that_cancel_gravity_leave_the_model_at_rest_on(name);
    }
}

fn wrenches_that_cancel_gravity_leave_the_model_at_rest_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(7);
    let [q, ..] = random_state(&mut rng, &e);
    let zero = vec![0.0; e.n];
    let mut w = vec![0.0; 6 * e.nseg];
    let gravity = e.model().gravity;
    for s in 0..e.nseg {
        let seg = &e.model().segments[s];
        let (com, mass) = (seg.com, seg.mass);
        let (r, _) = e.pose(&q, s);
        let force = r.transpose() * (-mass * gravity);
        let moment = com.cross(&force);
        w[6 * s..6 * s + 3].copy_from_slice(force.as_slice());
        w[6 * s + 3..6 * s + 6].copy_from_slice(moment.as_slice());
    }
    let qdd = e.forward(&q, &zero, &zero, &w);
    assert!(qdd.norm() < 1e-9, "qdd = {qdd}");
}

#[test]
fn hinge_matches_closed_form() {
    let mut e = Eval::new("hinge");
    let seg = e.model().segments[0].clone();
    let (m, c) = (seg.mass, seg.com);
    let about_axis = seg.inertia + m * (c.norm_squared() * Matrix3::identity() - c * c.transpose());
    let inertia = about_axis[(0, 0)];
    let g = 9.81;
    let no_wrenches = vec![0.0; 6];
    for &q in &[0.0, 0.4, -1.3, 2.9] {
        let mm = e.mass_matrix(&[q]);
        assert!(
            (mm[(0, 0)] - inertia).abs() < 1e-12,
            "{} vs {inertia}",
            mm[(0, 0)]
        );
        // V = m g z_com, z_com = 1 + c_y sin q + c_z cos q.
        let torque = m * g * (c.y * q.cos() - c.z * q.sin());
        let b = e.bias(&[q], &[1.7]);
        assert!((b[0] - torque).abs() < 1e-12, "{} vs {torque}", b[0]);
        let (_, v) = e.energy(&[q], &[0.0]);
        let z = 1.0 + c.y * q.sin() + c.z * q.cos();
        assert!((v - m * g * z).abs() < 1e-12);
        let qdd = e.forward(&[q], &[1.7], &[3.0], &no_wrenches);
        assert!((qdd[0] - (3.0 - torque) / inertia).abs() < 1e-12);
    }
}

#[test]
fn hinge_pose_is_rotation_about_x_at_the_joint() {
    let mut e = Eval::new("hinge");
    let q = 0.7;
    let (r, p) = e.pose(&[q], 0);
    let want = Rotation3::from_axis_angle(&Vector3::x_axis(), q).into_inner();
    assert!((r - want).norm() < 1e-15);
    assert!((p - Vector3::new(0.0, 0.2, 1.0)).norm() < 1e-15);
}

#[test]
fn double_pendulum_matches_textbook() {
    let mut e = Eval::new("double_pendulum");
    let (m1, c1, i1) = (1.7, 0.31, 0.061);
    let (m2, c2, i2) = (0.9, 0.23, 0.027);
    let (l1, g) = (0.8, 9.81);
    let (q1, q2, u1, u2) = (0.6, -1.1, 1.3, -0.8);
    let mm = e.mass_matrix(&[q1, q2]);
    let m11 = i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * q2.cos());
    let m12 = i2 + m2 * (c2 * c2 + l1 * c2 * q2.cos());
    let m22 = i2 + m2 * c2 * c2;
    let want = DMatrix::from_row_slice(2, 2, &[m11, m12, m12, m22]);
    assert!((&mm - &want).norm() < 1e-12, "M = {mm}, want {want}");
    let h = m2 * l1 * c2 * q2.sin();
    let s12 = (q1 + q2).sin();
    let bias = DVector::from_vec(vec![
        -h * (2.0 * u1 * u2 + u2 * u2) + (m1 * c1 + m2 * l1) * g * q1.sin() + m2 * c2 * g * s12,
        h * u1 * u1 + m2 * c2 * g * s12,
    ]);
    assert_close(&e.bias(&[q1, q2], &[u1, u2]), &bias, 1e-12, "bias");
    let (_, elbow) = e.pose(&[q1, q2], 1);
    let want = Vector3::new(0.0, l1 * q1.sin(), -l1 * q1.cos());
    assert!((elbow - want).norm() < 1e-15, "positive q swings toward +y");
}

#[test]
fn prismatic_pelvis_coordinates_translate_in_world_axes() {
    let mut e = Eval::new("mclean2003");
    let pelvis = e.model().segment_index("pelvis").unwrap();
    let mut q = vec![0.0; e.n];
    for (name, value) in [("pelvis_tx", 0.1), ("pelvis_ty", -0.2), ("pelvis_tz", 0.9)] {
        q[e.model().coordinate_index(name).unwrap()] = value;
    }
    let (r, p) = e.pose(&q, pelvis);
    assert!((r - Matrix3::identity()).norm() < 1e-15);
    assert!((p - Vector3::new(0.1, -0.2, 0.9)).norm() < 1e-15);
}

#[test]
fn poses_are_rigid_and_contacts_follow_them() {
    for name in GENERAL {
        poses_are_rigid_and_contacts_follow_them_on(name);
    }
}

fn poses_are_rigid_and_contacts_follow_them_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(8);
    let h = 1e-6;
    for _ in 0..5 {
        let [q, u, ..] = random_state(&mut rng, &e);
        for s in 0..e.nseg {
            let (r, _) = e.pose(&q, s);
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
        }
        let (pos, vel) = e.contacts(&q, &u);
        let (ahead, _) = e.contacts(&plus(&q, &u, h), &u);
        let (behind, _) = e.contacts(&plus(&q, &u, -h), &u);
        for (c, point) in e.model().contact_points.clone().iter().enumerate() {
            let (r, p) = e.pose(&q, point.segment);
            let world = p + r * point.position;
            let got = Vector3::from_column_slice(&pos[3 * c..3 * c + 3]);
            assert!((got - world).norm() < 1e-14);
            let fd = Vector3::from_fn(|i, _| (ahead[3 * c + i] - behind[3 * c + i]) / (2.0 * h));
            let v = Vector3::from_column_slice(&vel[3 * c..3 * c + 3]);
            assert!((v - fd).norm() < 1e-7 * fd.norm().max(1.0), "{v} vs {fd}");
        }
    }
}

#[test]
fn still_model_hangs_its_weight_on_the_root_joint() {
    for name in GENERAL {
        still_model_hangs_its_weight_on_the_root_joint_on(name);
    }
}

fn still_model_hangs_its_weight_on_the_root_joint_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(9);
    let [q, ..] = random_state(&mut rng, &e);
    let zero = vec![0.0; e.n];
    let no_wrenches = vec![0.0; 6 * e.nseg];
    let tau = e.bias(&q, &zero);
    let qdd = e.forward(&q, &zero, tau.as_slice(), &no_wrenches);
    assert!(qdd.norm() < 1e-9, "tau = bias holds the model still");
    let loads = e.loads(&q, &zero, qdd.as_slice(), &no_wrenches);
    // The pelvis (or the twisted model's base) is segment 0, the only one on ground.
    let root = 0;
    assert!(e
        .model()
        .segments
        .iter()
        .skip(1)
        .all(|s| s.parent.is_some()));
    let (r, origin) = e.pose(&q, root);
    let l = &loads[6 * root..6 * root + 6];
    let force = r * Vector3::new(l[0], l[1], l[2]);
    let moment = r * Vector3::new(l[3], l[4], l[5]);
    let gravity = e.model().gravity;
    let weight = -e.model().total_mass() * gravity;
    assert!(
        (force - weight).norm() < 1e-9 * weight.norm(),
        "{force} vs {weight}"
    );
    let mut want_moment = Vector3::zeros();
    for s in 0..e.nseg {
        let seg = e.model().segments[s].clone();
        let (rs, ps) = e.pose(&q, s);
        want_moment -= (ps + rs * seg.com - origin).cross(&(seg.mass * gravity));
    }
    assert!((moment - want_moment).norm() < 1e-9 * want_moment.norm().max(1.0));
}

/// Rotation k-from-`last` and `last`'s origin in k coordinates, walking the links.
fn placement_between(
    model: &Model,
    q: &[f64],
    k: usize,
    last: usize,
) -> (Matrix3<f64>, Vector3<f64>) {
    assert!(
        model.ancestors(last).any(|l| l == k),
        "k is an ancestor of last"
    );
    let (mut rot, mut pos) = (Matrix3::identity(), Vector3::zeros());
    for link in model.ancestors(last).take_while(|&l| l != k) {
        let l = &model.links[link];
        let qi = l.dof.map_or(0.0, |d| q[d]);
        let (r, p) = match l.motion {
            Motion::Revolute(a) => (
                l.rotation
                    * Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(a), qi)
                        .into_inner(),
                l.translation,
            ),
            Motion::Prismatic(a) => (l.rotation, l.translation + l.rotation * a * qi),
            Motion::Fixed => (l.rotation, l.translation),
        };
        // Compose parent-from-link onto link-from-last.
        pos = p + r * pos;
        rot = r * rot;
    }
    (rot, pos)
}

/// Every coordinate's share of its joint's reaction load equals the tau that produced
/// the motion: the loads include the driving components.
#[test]
fn reaction_loads_carry_the_joint_torques() {
    for name in GENERAL {
        reaction_loads_carry_the_joint_torques_on(name);
    }
}

fn reaction_loads_carry_the_joint_torques_on(name: &str) {
    let mut e = Eval::new(name);
    let mut rng = StdRng::seed_from_u64(10);
    for _ in 0..5 {
        let [q, u, tau, w] = random_state(&mut rng, &e);
        let qdd = e.forward(&q, &u, &tau, &w);
        let loads = e.loads(&q, &u, qdd.as_slice(), &w);
        let model = e.model().clone();
        for (k, coord) in model.coordinates.iter().enumerate() {
            let seg = coord.joint;
            let last = model.segments[seg].link;
            let (r, p) = placement_between(&model, &q, coord.link, last);
            let l = &loads[6 * seg..6 * seg + 6];
            let force = r * Vector3::new(l[0], l[1], l[2]);
            let moment = r * Vector3::new(l[3], l[4], l[5]) + p.cross(&force);
            let share = match model.links[coord.link].motion {
                Motion::Revolute(a) => a.dot(&moment),
                Motion::Prismatic(a) => a.dot(&force),
                Motion::Fixed => unreachable!("coordinates drive moving links"),
            };
            assert!(
                (share - tau[k]).abs() < 1e-9 * tau[k].abs().max(1.0),
                "{}: {share} vs tau {}",
                coord.name,
                tau[k]
            );
        }
    }
}

#[test]
fn joint_orientation_comes_before_the_axes_and_each_axis_acts_in_the_frame_before_it() {
    let yaml = r#"
name: turned
gravity: [0.0, 0.0, -9.81]
segments:
  - {name: body, mass: 1.0, inertia: {xx: 0.01, yy: 0.01, zz: 0.01}}
joints:
  - name: turned
    parent: ground
    child: body
    origin: [0.1, 0.2, 0.3]
    orientation_deg: [0, 0, 90]
    axes:
      - {coordinate: roll, type: revolute, axis: [1, 0, 0], positive: "roll"}
      - {coordinate: slide, type: prismatic, axis: [0, 0, 1], positive: "slide"}
"#;
    let dynamics = GenericDynamics::new(Model::from_yaml(yaml, "turned").expect("valid"));
    let mut ws = dynamics.workspace();
    let (roll, slide) = (0.4, 0.25);
    let mut poses = [0.0; 12];
    dynamics.segment_poses(&mut ws, &[roll, slide], &mut poses);
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    let rot = turn * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    let origin = Vector3::new(0.1, 0.2, 0.3) + rot * Vector3::new(0.0, 0.0, slide);
    let got_rot = Matrix3::from_row_slice(&poses[..9]);
    assert!((got_rot - rot.into_inner()).norm() < 1e-15, "{got_rot}");
    assert!((Vector3::from_column_slice(&poses[9..]) - origin).norm() < 1e-15);
}
