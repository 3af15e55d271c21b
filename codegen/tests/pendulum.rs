//! The formulation of a one-link pendulum, built symbolically and evaluated through the
//! expression graph, against its closed form; folded and runtime-parameter values alike.

use stance_codegen::expr::{self, eval, Expr, Input};
use stance_codegen::formulation::{self as f, Values};
use stance_model::Model;

const G: f64 = 9.81;

/// A rigid body on a hinge about x, its centre of mass off the axis in y and z (and along
/// it in x, which must not matter).
const PENDULUM: &str = r#"
name: pendulum
gravity: [0.0, 0.0, -9.81]
segments:
  - {name: bob, mass: 1.7, com: [0.05, 0.12, -0.45], inertia: {xx: 0.031, yy: 0.029, zz: 0.004, xy: 0.001, xz: -0.002, yz: 0.003}}
joints:
  - name: hinge
    parent: ground
    child: bob
    origin: [0.0, 0.0, 1.2]
    axes: [{coordinate: swing, type: revolute, axis: [1, 0, 0], positive: "the bob swings forward (+y)"}]
"#;

fn pendulum() -> Model {
    Model::from_yaml(PENDULUM, "pendulum (test)").unwrap()
}

/// (M, bias) of the pendulum at `q`: M = I_xx + m (c_y^2 + c_z^2); with the potential
/// V = m g z_com, z_com = c_y sin q + c_z cos q, the bias is dV/dq (no Coriolis terms on
/// one axis).
fn closed_form(model: &Model, q: f64) -> (f64, f64) {
    let s = &model.segments[0];
    let (m, c) = (s.mass, s.com);
    let mass = s.inertia[(0, 0)] + m * (c[1] * c[1] + c[2] * c[2]);
    let bias = m * G * (c[1] * q.cos() - c[2] * q.sin());
    (mass, bias)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

/// Mass matrix, bias and acceleration (tau = 0) of the symbolic formulation at (q, u).
fn evaluate(model: &Model, vals: &Values<Expr>, q: f64, u: f64) -> (f64, f64, f64) {
    let (qs, us) = (Expr::input(Input::Q(0)), Expr::input(Input::U(0)));
    let tf = f::transforms(model, vals, &[qs]);
    let m = f::mass_matrix(model, vals, &tf);
    let bias = f::inverse_dynamics(model, vals, &tf, &[us], None, None).tau;
    let zero = Expr::constant(0.0);
    let qdd = f::forward_dynamics(model, vals, &[qs], &[us], &[zero], &[zero; 6]);
    assert_eq!((m.len(), bias.len(), qdd.len()), (1, 1, 1));
    let p = model.parameters();
    let input = |i: Input| match i {
        Input::Q(0) => q,
        Input::U(0) => u,
        Input::Param(k) => p[k as usize],
        other => panic!("the pendulum reads no {other:?}"),
    };
    (
        eval(m[0], &input),
        eval(bias[0], &input),
        eval(qdd[0], &input),
    )
}

#[test]
fn mass_matrix_bias_and_accelerations_match_the_closed_form() {
    let model = pendulum();
    for variant in ["folded", "parametric"] {
        expr::reset();
        let vals = match variant {
            "folded" => Values::<Expr>::folded(&model),
            _ => Values::<Expr>::parametric(&model),
        };
        for (q, u) in [
            (-2.0, 0.3),
            (-0.3, -1.1),
            (0.0, 0.0),
            (0.8, 2.5),
            (2.7, -4.0),
        ] {
            let (m, b, qdd) = evaluate(&model, &vals, q, u);
            let (m0, b0) = closed_form(&model, q);
            assert!(close(m, m0), "{variant} M at q = {q}: {m} vs {m0}");
            assert!(close(b, b0), "{variant} bias at q = {q}: {b} vs {b0}");
            assert!(
                close(qdd, -b0 / m0),
                "{variant} qdd at q = {q}: {qdd} vs {}",
                -b0 / m0
            );
        }
    }
}

/// The folded values leave no parameter input in the graph; the parametric ones read the
/// mass, so that another mass gives the closed form of the other pendulum.
#[test]
fn parametric_values_follow_the_parameters() {
    let model = pendulum();
    expr::reset();
    let vals = Values::<Expr>::parametric(&model);
    let mut heavier = model.clone();
    heavier.segments[0].mass *= 2.0;
    let (m, b, _) = evaluate(&heavier, &vals, 0.6, 0.0);
    let (m0, b0) = closed_form(&heavier, 0.6);
    assert!(close(m, m0) && close(b, b0), "{m} vs {m0}, {b} vs {b0}");
    let (m1, _) = closed_form(&model, 0.6);
    assert!(!close(m, m1), "the parametric mass matrix ignored the mass");
}
