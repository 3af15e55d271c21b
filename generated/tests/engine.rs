//! Engine::for_model: which code it picks for a model file, that every choice computes
//! the same dynamics, and the note when it falls back to the generic dynamics.

use stance_generated::{Engine, EngineKind};
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};

fn load(name: &str) -> Model {
    Model::load(format!(
        "{}/../model/{name}.yaml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

/// The bundled model with its first segment 1 % heavier: the same tree, other numbers.
fn heavier() -> Model {
    let mut m = load("mclean2003");
    m.segments[0].mass *= 1.01;
    m
}

/// A few states of the reference model: q, u, tau, wrenches.
fn states(d: &impl Dynamics) -> Vec<[Vec<f64>; 4]> {
    let s = d.sizes();
    let wave = |n: usize, k: usize, a: f64| -> Vec<f64> {
        (0..n)
            .map(|i| a * ((1 + i + 7 * k) as f64 * 0.77).sin())
            .collect()
    };
    (0..4)
        .map(|k| {
            [
                wave(s.nq, k, 0.8),
                wave(s.nq, k + 11, 2.0),
                wave(s.nq, k + 23, 30.0),
                wave(6 * s.nsegment, k + 37, 50.0),
            ]
        })
        .collect()
}

fn accelerations(d: &impl Dynamics, [q, u, tau, w]: &[Vec<f64>; 4]) -> Vec<f64> {
    let mut qdd = vec![0.0; q.len()];
    d.forward_dynamics(&mut d.workspace(), q, u, tau, w, &mut qdd);
    qdd
}

/// Largest difference relative to the larger vector's largest entry.
fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().chain(b).fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn the_bundled_model_file_runs_on_the_folded_code() {
    let e = Engine::for_model(&load("mclean2003"));
    assert!(matches!(e, Engine::Mclean2003Folded(_)), "{:?}", e.kind());
    assert_eq!(e.kind(), EngineKind::Folded);
    assert_eq!(e.note(), None);
    assert_eq!(e.kind().to_string(), "generated (folded)");
}

#[test]
fn other_numbers_run_on_the_runtime_parameter_code() {
    let e = Engine::for_model(&heavier());
    assert!(matches!(e, Engine::Mclean2003Param(_)), "{:?}", e.kind());
    assert_eq!(e.kind(), EngineKind::Param);
    assert_eq!(e.note(), None);
    assert!(e.kind().is_generated());
}

#[test]
fn a_model_of_another_name_runs_on_the_generic_dynamics_with_a_note() {
    let mut m = load("mclean2003");
    m.name = "someone_else".into();
    let e = Engine::for_model(&m);
    assert_eq!(e.kind(), EngineKind::Generic);
    assert!(!e.kind().is_generated());
    assert_eq!(
        e.note(),
        Some("no generated code for a model named 'someone_else'")
    );
    assert_eq!(Engine::generic(&m).note(), None);
}

#[test]
fn a_model_whose_tree_does_not_fit_its_name_falls_back_with_the_reason() {
    let mut m = load("double_pendulum");
    m.name = "hinge".into();
    let e = Engine::for_model(&m);
    assert_eq!(e.kind(), EngineKind::Generic);
    let note = e.note().expect("a note");
    assert!(
        note.starts_with("the generated code for 'hinge' does not fit this file (model 'hinge' does not have the tree of generated model 'hinge'"),
        "{note}"
    );
    // It still computes the file's own dynamics.
    let generic = GenericDynamics::new(m.clone());
    for s in states(&generic) {
        assert_eq!(accelerations(&e, &s), accelerations(&generic, &s));
    }
}

/// Folded, runtime-parameter and generic dynamics of one file agree, through the engine.
#[test]
fn folded_param_and_generic_engines_give_the_same_accelerations() {
    let base = load("mclean2003");
    let folded = Engine::for_model(&base);
    let param = Engine::Mclean2003Param(stance_generated::mclean2003::Param::new(&base).unwrap());
    let mut renamed = base.clone();
    renamed.name = "generic_copy".into();
    let generic = Engine::for_model(&renamed);
    assert_eq!(
        [folded.kind(), param.kind(), generic.kind()],
        [EngineKind::Folded, EngineKind::Param, EngineKind::Generic]
    );
    let other = heavier();
    let (other_param, other_generic) = (Engine::for_model(&other), Engine::generic(&other));
    assert_eq!(other_param.kind(), EngineKind::Param);
    for s in states(&folded) {
        let a = accelerations(&folded, &s);
        assert!(relative_difference(&a, &accelerations(&param, &s)) < 1e-12);
        assert!(relative_difference(&a, &accelerations(&generic, &s)) < 1e-12);
        let (b, c) = (
            accelerations(&other_param, &s),
            accelerations(&other_generic, &s),
        );
        assert!(relative_difference(&b, &c) < 1e-12);
        assert!(
            relative_difference(&a, &b) > 1e-9,
            "a heavier pelvis moves otherwise"
        );
    }
}

/// The engine is the variant's dynamics: bit for bit, in every method.
#[test]
fn the_engine_forwards_every_method_unchanged() {
    use stance_generated::mclean2003::Folded;
    let e = Engine::for_model(&load("mclean2003"));
    assert_eq!(e.sizes(), Folded.sizes());
    let (mut we, mut wf) = (e.workspace(), Folded.workspace());
    let s = Folded.sizes();
    for [q, u, tau, w] in states(&Folded) {
        let mut a = vec![0.0; s.nq * s.nq];
        let mut b = a.clone();
        e.mass_matrix(&mut we, &q, &mut a);
        Folded.mass_matrix(&mut wf, &q, &mut b);
        assert_eq!(a, b);
        let (mut a, mut b) = (vec![0.0; s.nq], vec![0.0; s.nq]);
        e.bias(&mut we, &q, &u, &mut a);
        Folded.bias(&mut wf, &q, &u, &mut b);
        assert_eq!(a, b);
        e.forward_dynamics(&mut we, &q, &u, &tau, &w, &mut a);
        Folded.forward_dynamics(&mut wf, &q, &u, &tau, &w, &mut b);
        assert_eq!(a, b);
        let (mut la, mut lb) = (vec![0.0; 6 * s.nsegment], vec![0.0; 6 * s.nsegment]);
        e.reaction_loads(&mut we, &q, &u, &a, &w, &mut la);
        Folded.reaction_loads(&mut wf, &q, &u, &b, &w, &mut lb);
        assert_eq!(la, lb);
        let (mut pa, mut pb) = (vec![0.0; 12 * s.nsegment], vec![0.0; 12 * s.nsegment]);
        e.segment_poses(&mut we, &q, &mut pa);
        Folded.segment_poses(&mut wf, &q, &mut pb);
        assert_eq!(pa, pb);
        let c = 3 * s.ncontact;
        let (mut xa, mut va, mut xb, mut vb) =
            (vec![0.0; c], vec![0.0; c], vec![0.0; c], vec![0.0; c]);
        e.contact_points(&mut we, &q, &u, &mut xa, &mut va);
        Folded.contact_points(&mut wf, &q, &u, &mut xb, &mut vb);
        assert_eq!((&xa, &va), (&xb, &vb));
        e.contact_kinematics(&mut we, &q, &u, &mut xa, &mut va, &mut pa);
        Folded.contact_kinematics(&mut wf, &q, &u, &mut xb, &mut vb, &mut pb);
        assert_eq!((&xa, &va, &pa), (&xb, &vb, &pb));
        assert_eq!(e.energy(&mut we, &q, &u), Folded.energy(&mut wf, &q, &u));
        let n = s.nq;
        let mut da = [vec![0.0; n], vec![0.0; n * n], vec![0.0; n * n]];
        let mut db = da.clone();
        let [qa, dqa, dua] = &mut da;
        e.forward_dynamics_derivatives(&mut we, &q, &u, &tau, &w, qa, dqa, dua);
        let [qb, dqb, dub] = &mut db;
        Folded.forward_dynamics_derivatives(&mut wf, &q, &u, &tau, &w, qb, dqb, dub);
        assert_eq!(da, db);
    }
}

/// qdd, d qdd / dq, d qdd / du of `d` at one state.
fn derivatives<D: Dynamics>(
    d: &D,
    ws: &mut D::Workspace,
    [q, u, tau, w]: &[Vec<f64>; 4],
) -> [Vec<f64>; 3] {
    let n = q.len();
    let [mut a, mut b, mut c] = [vec![0.0; n], vec![0.0; n * n], vec![0.0; n * n]];
    d.forward_dynamics_derivatives(ws, q, u, tau, w, &mut a, &mut b, &mut c);
    [a, b, c]
}

/// The derivatives through the engine of each kind are that kind's: generated code for
/// both trees that have it (runtime parameters for other numbers), the generic finite
/// differences otherwise.
#[test]
fn the_engine_dispatches_the_derivatives() {
    for (model, kind) in [
        (load("mclean2003"), EngineKind::Folded),
        (load("mclean2003_knee_rotation"), EngineKind::Folded),
        (heavier(), EngineKind::Param),
    ] {
        let e = Engine::for_model(&model);
        assert_eq!(e.kind(), kind, "{}", model.name);
        let generic = GenericDynamics::new(model.clone());
        let mut renamed = model.clone();
        renamed.name = "generic_copy".into();
        let fallback = Engine::for_model(&renamed);
        assert_eq!(fallback.kind(), EngineKind::Generic);
        let (mut we, mut wg, mut wf) = (e.workspace(), generic.workspace(), fallback.workspace());
        for s in states(&e) {
            let by_engine = derivatives(&e, &mut we, &s);
            let by_generic = derivatives(&generic, &mut wg, &s);
            assert_eq!(
                derivatives(&fallback, &mut wf, &s),
                by_generic,
                "{}",
                model.name
            );
            for k in 0..3 {
                assert!(
                    relative_difference(&by_engine[k], &by_generic[k]) < 1e-6,
                    "{}: output {k}",
                    model.name
                );
            }
        }
    }
}

#[test]
#[should_panic(expected = "the workspace of another engine")]
fn a_workspace_of_another_engine_is_refused() {
    let e = Engine::for_model(&load("mclean2003"));
    let other = Engine::for_model(&load("hinge"));
    let mut m = vec![0.0; 1];
    other.mass_matrix(&mut e.workspace(), &[0.0], &mut m);
}
