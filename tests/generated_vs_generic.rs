//! The generated equations of motion of the reference model against the generic
//! Featherstone runtime, two independent implementations, at 1,000 random states.

use rand::{rngs::StdRng, Rng, SeedableRng};
use stance_generated::mclean2003::{self, Folded, Param, NCONTACT, NQ, NSEGMENT};
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};

const TOL: f64 = 1e-10;

fn reference() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap()
}

struct State {
    q: Vec<f64>,
    u: Vec<f64>,
    tau: Vec<f64>,
    w: Vec<f64>,
}

fn random_state(rng: &mut StdRng) -> State {
    State {
        q: (0..NQ).map(|_| rng.gen_range(-1.2..1.2)).collect(),
        u: (0..NQ).map(|_| rng.gen_range(-4.0..4.0)).collect(),
        tau: (0..NQ).map(|_| rng.gen_range(-80.0..80.0)).collect(),
        w: (0..6 * NSEGMENT)
            .map(|_| rng.gen_range(-200.0..200.0))
            .collect(),
    }
}

/// Relative to the larger vector's largest entry, so that entries that cancel to
/// near zero are judged on the scale of the quantity.
fn assert_close(what: &str, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let scale = a
        .iter()
        .chain(b)
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(1e-300);
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            x.is_finite() && y.is_finite(),
            "{what}[{k}] not finite: {x} {y}"
        );
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{k}]: {x} vs {y} (scale {scale:e})"
        );
    }
}

/// Every output of two implementations at one state.
fn compare(what: &str, a: &impl Dynamics, b: &impl Dynamics, s: &State) {
    let (mut wa, mut wb) = (a.workspace(), b.workspace());
    let pair = |f: &mut dyn FnMut(&mut [f64], bool), n: usize, name: &str| {
        let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
        f(&mut x, true);
        f(&mut y, false);
        assert_close(&format!("{what} {name}"), &x, &y, TOL);
    };
    pair(
        &mut |o, first| {
            if first {
                a.mass_matrix(&mut wa, &s.q, o)
            } else {
                b.mass_matrix(&mut wb, &s.q, o)
            }
        },
        NQ * NQ,
        "mass matrix",
    );
    pair(
        &mut |o, first| {
            if first {
                a.bias(&mut wa, &s.q, &s.u, o)
            } else {
                b.bias(&mut wb, &s.q, &s.u, o)
            }
        },
        NQ,
        "bias",
    );
    let mut qdd = vec![0.0; NQ];
    pair(
        &mut |o, first| {
            if first {
                a.forward_dynamics(&mut wa, &s.q, &s.u, &s.tau, &s.w, o)
            } else {
                b.forward_dynamics(&mut wb, &s.q, &s.u, &s.tau, &s.w, o)
            };
            qdd.copy_from_slice(o);
        },
        NQ,
        "accelerations",
    );
    pair(
        &mut |o, first| {
            if first {
                a.reaction_loads(&mut wa, &s.q, &s.u, &qdd, &s.w, o)
            } else {
                b.reaction_loads(&mut wb, &s.q, &s.u, &qdd, &s.w, o)
            }
        },
        6 * NSEGMENT,
        "reaction loads",
    );
    pair(
        &mut |o, first| {
            if first {
                a.segment_poses(&mut wa, &s.q, o)
            } else {
                b.segment_poses(&mut wb, &s.q, o)
            }
        },
        12 * NSEGMENT,
        "segment poses",
    );
    pair(
        &mut |o, first| {
            let (p, v) = o.split_at_mut(3 * NCONTACT);
            if first {
                a.contact_points(&mut wa, &s.q, &s.u, p, v)
            } else {
                b.contact_points(&mut wb, &s.q, &s.u, p, v)
            }
        },
        6 * NCONTACT,
        "contact points",
    );
    pair(
        &mut |o, first| {
            let (p, rest) = o.split_at_mut(3 * NCONTACT);
            let (v, poses) = rest.split_at_mut(3 * NCONTACT);
            if first {
                a.contact_kinematics(&mut wa, &s.q, &s.u, p, v, poses)
            } else {
                b.contact_kinematics(&mut wb, &s.q, &s.u, p, v, poses)
            }
        },
        6 * NCONTACT + 12 * NSEGMENT,
        "contact kinematics",
    );
    let (ea, eb) = (a.energy(&mut wa, &s.q, &s.u), b.energy(&mut wb, &s.q, &s.u));
    assert_close(&format!("{what} energy"), &[ea.0, ea.1], &[eb.0, eb.1], TOL);
}

#[test]
fn generated_and_generic_agree_at_1000_random_states() {
    let generic = GenericDynamics::new(reference());
    let mut rng = StdRng::seed_from_u64(2003);
    for _ in 0..1000 {
        compare(
            "folded vs generic",
            &Folded,
            &generic,
            &random_state(&mut rng),
        );
    }
}

#[test]
fn runtime_parameter_variant_equals_folded() {
    let param = Param::new(&reference()).unwrap();
    let mut rng = StdRng::seed_from_u64(7);
    for _ in 0..200 {
        compare("param vs folded", &param, &Folded, &random_state(&mut rng));
    }
}

#[test]
fn runtime_parameters_follow_a_new_subject_without_regeneration() {
    // A heavier, taller subject: scale every mass, length and inertia.
    let base = reference();
    let mut spec = base.file.clone();
    for s in &mut spec.segments {
        s.mass *= 1.2;
        s.com = s.com.map(|c| c * 1.1);
        for v in [&mut s.inertia.xx, &mut s.inertia.yy, &mut s.inertia.zz] {
            *v *= 1.2 * 1.21;
        }
    }
    for j in &mut spec.joints {
        j.origin = j.origin.map(|c| c * 1.1);
    }
    let subject =
        Model::from_yaml(&serde_yaml::to_string(&spec).unwrap(), "scaled subject").unwrap();
    let param = Param::new(&subject).unwrap();
    let generic = GenericDynamics::new(subject);
    let mut rng = StdRng::seed_from_u64(11);
    for _ in 0..100 {
        compare(
            "param (new subject) vs generic",
            &param,
            &generic,
            &random_state(&mut rng),
        );
    }
    let mut wrong = base.clone();
    wrong.coordinates.pop();
    assert!(
        Param::new(&wrong).is_err(),
        "a model with another tree must be refused"
    );
}

#[test]
fn info_table_matches_the_model() {
    let m = reference();
    for (row, c) in mclean2003::COORDINATES.iter().zip(&m.coordinates) {
        assert_eq!(row.name, c.name);
        assert_eq!(row.joint, m.joints[c.joint].name);
        assert_eq!(row.positive, c.positive);
    }
}

/// The generated workspace caches the sines and cosines of the last state: a workspace
/// reused across states (angles changed one at a time, and changed back) must give the
/// results of a fresh one, bit for bit.
#[test]
fn trig_cache_follows_the_state() {
    let d = Folded;
    let mut rng = StdRng::seed_from_u64(5);
    let mut reused = d.workspace();
    let base = random_state(&mut rng);
    let mut q = base.q.clone();
    for step in 0..3 * NQ {
        let j = step % NQ;
        q[j] = if step < NQ { q[j] + 0.1 } else { base.q[j] };
        let (mut a, mut b) = (vec![0.0; NQ], vec![0.0; NQ]);
        d.forward_dynamics(&mut reused, &q, &base.u, &base.tau, &base.w, &mut a);
        d.forward_dynamics(&mut d.workspace(), &q, &base.u, &base.tau, &base.w, &mut b);
        assert_eq!(
            a, b,
            "step {step}: a reused workspace gave other accelerations"
        );
    }
}
