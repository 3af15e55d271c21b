//! Textbook closed forms against the generated code of model files (and the generic
//! runtime), in the manner of RigidBodyDynamics.jl's double-pendulum test.

use stance_generated::{double_pendulum, hinge};
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};

const G: f64 = 9.81;

fn load(name: &str) -> Model {
    Model::load(format!("{}/model/{name}.yaml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Mass matrix, Coriolis and gravity of a planar double pendulum, angles about +x
/// measured from hanging down; q2 relative to the upper link.
fn double_pendulum_closed_form(
    model: &Model,
    q: [f64; 2],
    u: [f64; 2],
) -> ([f64; 4], [f64; 2], [f64; 2]) {
    let (s1, s2) = (&model.segments[0], &model.segments[1]);
    let (m1, m2) = (s1.mass, s2.mass);
    let (c1, c2) = (-s1.com[2], -s2.com[2]);
    let l1 = -model.joints[1].origin[2];
    let (i1, i2) = (s1.inertia[(0, 0)], s2.inertia[(0, 0)]);
    let cos2 = q[1].cos();
    let m11 = i1 + i2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * cos2);
    let m12 = i2 + m2 * (c2 * c2 + l1 * c2 * cos2);
    let m22 = i2 + m2 * c2 * c2;
    let h = m2 * l1 * c2 * q[1].sin();
    let coriolis = [-h * (2.0 * u[0] * u[1] + u[1] * u[1]), h * u[0] * u[0]];
    let gravity = [
        m1 * G * c1 * q[0].sin() + m2 * G * (l1 * q[0].sin() + c2 * (q[0] + q[1]).sin()),
        m2 * G * c2 * (q[0] + q[1]).sin(),
    ];
    ([m11, m12, m12, m22], coriolis, gravity)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn states() -> Vec<([f64; 2], [f64; 2])> {
    vec![
        ([0.3, -0.7], [1.1, -2.3]),
        ([2.9, 1.4], [-0.4, 0.9]),
        ([-1.2, 3.0], [3.0, 0.2]),
        ([0.0, 0.0], [0.0, 0.0]),
    ]
}

#[test]
fn double_pendulum_generated_generic_and_closed_form_agree_to_1e12() {
    let model = load("double_pendulum");
    let generic = GenericDynamics::new(model.clone());
    let mut ws = generic.workspace();
    for (q, u) in states() {
        let (m, cor, grav) = double_pendulum_closed_form(&model, q, u);
        let mut mg = [0.0; 4];
        double_pendulum::folded::mass_matrix(&q, &mut mg);
        let mut mr = [0.0; 4];
        generic.mass_matrix(&mut ws, &q, &mut mr);
        for k in 0..4 {
            assert!(
                close(mg[k], m[k], 1e-12),
                "generated M[{k}] {} vs closed form {}",
                mg[k],
                m[k]
            );
            assert!(
                close(mr[k], m[k], 1e-12),
                "generic M[{k}] {} vs closed form {}",
                mr[k],
                m[k]
            );
        }
        let mut gravity = [0.0; 2];
        double_pendulum::folded::bias(&q, &[0.0; 2], &mut gravity);
        let mut bias = [0.0; 2];
        double_pendulum::folded::bias(&q, &u, &mut bias);
        let mut bias_generic = [0.0; 2];
        generic.bias(&mut ws, &q, &u, &mut bias_generic);
        for k in 0..2 {
            assert!(
                close(gravity[k], grav[k], 1e-12),
                "gravity[{k}] {} vs {}",
                gravity[k],
                grav[k]
            );
            assert!(
                close(bias[k] - gravity[k], cor[k], 1e-12),
                "coriolis[{k}] {} vs {}",
                bias[k] - gravity[k],
                cor[k]
            );
            assert!(
                close(bias_generic[k], cor[k] + grav[k], 1e-12),
                "generic bias[{k}]"
            );
        }
    }
}

#[test]
fn hinge_mass_and_gravity_equal_compound_pendulum_closed_form() {
    let model = load("hinge");
    let s = &model.segments[0];
    let (m, c) = (s.mass, s.com);
    let inertia_about_axis = s.inertia[(0, 0)] + m * (c[1] * c[1] + c[2] * c[2]);
    let generic = GenericDynamics::new(model.clone());
    let mut ws = generic.workspace();
    for q in [-2.0, -0.3, 0.0, 0.8, 2.7] {
        let mut mm = [0.0];
        hinge::folded::mass_matrix(&[q], &mut mm);
        assert!(close(mm[0], inertia_about_axis, 1e-12));
        // V = m g z_com, z_com = c_y sin q + c_z cos q (rotation about +x).
        let torque = m * G * (c[1] * q.cos() - c[2] * q.sin());
        let mut b = [0.0];
        hinge::folded::bias(&[q], &[1.7], &mut b);
        assert!(close(b[0], torque, 1e-12), "{} vs {}", b[0], torque);
        let mut bg = [0.0];
        generic.bias(&mut ws, &[q], &[1.7], &mut bg);
        assert!(close(bg[0], torque, 1e-12));
    }
}
