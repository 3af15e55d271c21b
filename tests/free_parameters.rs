//! Freed model parameters (`stance fit --free`) and the strength law (`stance scale
//! --strength-table`): each checked against an independent route to the same model.

use stance::bundled;
use stance::io::{read_controls, read_heelstrike};
use stance::simulation::scenario::{Free, Layout, Scenario};
use stance_generated::mclean2003::Folded;
use stance_model::scale::{apply_strength_table, strengthen, StrengthTable};
use stance_model::Model;
use stance_runtime::simulate::Trajectory;

fn reference() -> Model {
    stance::load_model(&bundled::model()).unwrap()
}

/// The bundled sidestep simulated from parameters `x` of `layout` on `model`.
fn simulate(model: &Model, layout: Layout, x: &[f64]) -> Trajectory {
    let controls = read_controls(&bundled::sidestep_controls(), model).unwrap();
    let hs = read_heelstrike(&bundled::sidestep_heelstrike(), model).unwrap();
    let mut scenario = Scenario::new(model, &Folded, controls.run_config(model));
    scenario.layout = layout;
    let mut out = Trajectory::default();
    scenario
        .simulate(&mut scenario.simulator(), x, &hs.q, &hs.u, &mut out)
        .unwrap();
    out
}

/// The bundled controls as parameters of `layout`, freed factors set by `factors`.
fn parameters(model: &Model, layout: &Layout, factors: &[f64]) -> Vec<f64> {
    let controls = read_controls(&bundled::sidestep_controls(), model).unwrap();
    let mut x = layout.extract(&controls.run_config(model));
    let n = layout.paper_len();
    x[n..].copy_from_slice(factors);
    x
}

/// A strength factor s on every group simulates exactly what a model file whose Fmax were
/// multiplied by s simulates (`stance scale --strength s`): the same numbers, bit for bit.
#[test]
fn freed_strength_equals_a_strengthened_model_file() {
    let model = reference();
    let layout = Layout::with_free(&model, &[Free::Strength]);
    let x = parameters(&model, &layout, &vec![1.3; model.groups.len()]);
    let freed = simulate(&model, layout, &x);
    let mut file = model.file.clone();
    strengthen(&mut file, "test", 1.3).unwrap();
    let text = serde_yaml::to_string(&file).unwrap();
    let stronger = Model::from_yaml(&text, "strengthened").unwrap();
    let paper = Layout::new(&stronger);
    let direct = simulate(
        &stronger,
        paper.clone(),
        &parameters(&stronger, &paper, &[]),
    );
    assert_eq!(freed.grf, direct.grf);
    assert_eq!(freed.q, direct.q);
}

/// Each group's factor acts on that group's muscles only: doubling the plantar flexors
/// changes the run, and the model the layout builds has exactly their Fmax doubled.
#[test]
fn a_strength_factor_acts_on_its_own_group_only() {
    let model = reference();
    let layout = Layout::with_free(&model, &[Free::Strength, Free::Sole]);
    let g = model
        .groups
        .iter()
        .position(|g| g == "plantar_flexors")
        .unwrap();
    let mut factors = vec![1.0; model.groups.len() + 2];
    factors[g] = 2.0;
    let x = parameters(&model, &layout, &factors);
    let m = layout.model_with(&model, &x).unwrap();
    for (a, b) in m.muscles.iter().zip(&model.muscles) {
        let expected = if a.group == g { 2.0 * b.fmax } else { b.fmax };
        assert_eq!(a.fmax, expected, "{}", a.name);
    }
    assert_eq!(m.contacts[0].stiffness, model.contacts[0].stiffness);
    let ones = parameters(&model, &layout, &vec![1.0; model.groups.len() + 2]);
    let base = simulate(&model, layout.clone(), &ones);
    let paper = Layout::new(&model);
    let unfreed = simulate(&model, paper.clone(), &parameters(&model, &paper, &[]));
    assert_eq!(
        base.grf, unfreed.grf,
        "factors of 1 must be the model file's run"
    );
    let stronger = simulate(&model, layout.clone(), &x);
    assert_ne!(stronger.grf, base.grf);
    assert_eq!(layout.len(), layout.names(&model).len());
    assert_eq!(layout.len(), layout.bounds().0.len());
    assert_eq!(layout.len(), 61 + model.groups.len() + 2);
}

/// A softer sole (stiffness x 0.5) lowers the vertical force in the first 20 ms after heel
/// strike, when the sole's compression alone sets it, and the built model's k and b are
/// the factors times the file's.
#[test]
fn a_softer_sole_lowers_the_early_vertical_force() {
    let model = reference();
    let layout = Layout::with_free(&model, &[Free::Sole]);
    let x = parameters(&model, &layout, &[0.5, 2.0]);
    let m = layout.model_with(&model, &x).unwrap();
    assert_eq!(m.contacts[0].stiffness, 0.5 * model.contacts[0].stiffness);
    assert_eq!(m.contacts[0].damping, 2.0 * model.contacts[0].damping);
    let soft = simulate(
        &model,
        layout.clone(),
        &parameters(&model, &layout, &[0.5, 1.0]),
    );
    let base = simulate(
        &model,
        layout.clone(),
        &parameters(&model, &layout, &[1.0, 1.0]),
    );
    let early = |t: &Trajectory| (1..=20).map(|s| t.grf[3 * s + 2]).sum::<f64>();
    assert!(
        early(&soft) < early(&base),
        "{} vs {}",
        early(&soft),
        early(&base)
    );
}

#[test]
fn free_families_parse_and_unknown_ones_are_named() {
    assert_eq!(
        Free::parse_list("sole, strength,sole").unwrap(),
        vec![Free::Strength, Free::Sole]
    );
    assert!(Free::parse_list("").unwrap().is_empty());
    let e = Free::parse_list("strength,soles").unwrap_err();
    assert!(
        e.contains("'soles'") && e.contains("strength and/or sole"),
        "{e}"
    );
}

fn bundled_table() -> (StrengthTable, String) {
    let path = bundled::root().join("model/strength/rajagopal2016.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    (
        StrengthTable::from_yaml(&text, "rajagopal2016.yaml").unwrap(),
        text,
    )
}

/// At the table's own subject the law gives the table's Fmax; at twice the mass and the
/// same height the volume regression's ratio (47.05 x 2 m h + 1289.6) / (47.05 m h +
/// 1289.6), computed here from the published numbers, not from the code.
#[test]
fn strength_law_reproduces_its_table_and_the_volume_regression() {
    let (table, _) = bundled_table();
    let (m0, h0) = (75.337, 1.70);
    let mut file = reference().file.clone();
    apply_strength_table(&mut file, &table, "t", m0, h0).unwrap();
    let vl = file
        .muscles
        .iter()
        .find(|m| m.name == "vastus_lateralis")
        .unwrap();
    assert!((vl.fmax - 5148.767).abs() < 1e-9, "{}", vl.fmax);
    let expected = (47.05 * 2.0 * m0 * h0 + 1289.6) / (47.05 * m0 * h0 + 1289.6);
    apply_strength_table(&mut file, &table, "t", 2.0 * m0, h0).unwrap();
    let vl = file
        .muscles
        .iter()
        .find(|m| m.name == "vastus_lateralis")
        .unwrap();
    assert!((vl.fmax / 5148.767 - expected).abs() < 1e-12);
    // Taller at the same volume: shorter fibres relative to height give less force.
    assert!(table.factor(m0, 1.1 * h0) < table.factor(m0 * 1.1, h0));
}

/// Regression: a table that misses a muscle of the model, or names one it does not have,
/// is refused naming the muscle, not applied in part.
#[test]
fn strength_table_must_match_the_model_muscles() {
    let (_, text) = bundled_table();
    let mut file = reference().file.clone();
    let missing = text.replace("  soleus: 6194.843\n", "");
    let t = StrengthTable::from_yaml(&missing, "t.yaml").unwrap();
    let e = apply_strength_table(&mut file, &t, "t.yaml", 70.0, 1.7).unwrap_err();
    assert!(e.to_string().contains("'soleus'"), "{e}");
    let extra = text.replace(
        "  soleus: 6194.843\n",
        "  soleus: 6194.843\n  popliteus: 300\n",
    );
    let t = StrengthTable::from_yaml(&extra, "t.yaml").unwrap();
    let e = apply_strength_table(&mut file, &t, "t.yaml", 70.0, 1.7).unwrap_err();
    assert!(e.to_string().contains("popliteus"), "{e}");
    let bad = text.replace("soleus: 6194.843", "soleus: -1");
    let e = StrengthTable::from_yaml(&bad, "t.yaml").unwrap_err();
    assert!(e.to_string().contains("soleus"), "{e}");
}
