//! The real running data of Hamner & Delp (2013), subject01, imported through the
//! OpenSim mapping: stance phases, signs, locked coordinates.

use stance::io::Table;
use stance::trials::{read_trials, Mapping, Target, MEASURED};
use stance_model::Model;
use std::path::PathBuf;

fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/hamner2013_running/subject01")
        .join(rel)
}

fn import() -> Option<(Model, Target)> {
    let grf_path = shared("grf.mot");
    if !grf_path.exists() {
        eprintln!("shared data not present; skipping");
        return None;
    }
    let model = Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap();
    let mapping = Mapping::read(&PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/mappings/opensim_right.yaml"
    )))
    .unwrap();
    let kin = Table::read(&shared("run500_ik.mot")).unwrap();
    let grf = Table::read(&grf_path).unwrap();
    let trials = read_trials(&model, &kin, &grf, &mapping).unwrap();
    Some((model, Target::new(trials).unwrap()))
}

#[test]
fn hamner_right_stances_are_the_three_the_readme_lists() {
    let Some((_, target)) = import() else { return };
    let hs: Vec<f64> = target.trials.iter().map(|t| t.heel_strike).collect();
    assert_eq!(hs.len(), 3, "{hs:?}");
    for (h, expect) in hs.iter().zip([0.550, 1.144, 1.778]) {
        assert!((h - expect).abs() < 1e-9, "{h} vs {expect}");
    }
}

#[test]
fn hamner_signs_follow_the_model_conventions() {
    let Some((model, target)) = import() else {
        return;
    };
    let j = |n: &str| MEASURED.iter().position(|m| *m == n).unwrap();
    let knee = &target.mean[j("knee_extension")];
    // Knee flexes in early stance: extension angle negative and falling.
    assert!(
        knee[0] < 0.0 && knee[80] < knee[0],
        "knee {} -> {}",
        knee[0],
        knee[80]
    );
    // Vertical GRF positive with a peak of about 2.7 body weights (README: 1957.5 N max).
    let fz = &target.mean[j("grf_z")];
    let peak = fz.iter().cloned().fold(0.0, f64::max);
    assert!(peak > 1500.0 && peak < 2000.0, "{peak}");
    // Braking then propulsion along the model's +y (forward).
    let fy = &target.mean[j("grf_y")];
    assert!(fy[20] < 0.0 && fy[180] > 0.0, "fy {} {}", fy[20], fy[180]);
    // Hip flexed at heel strike.
    let hip = target.trials[0].q0[model.coordinate_index("hip_flexion").unwrap()];
    assert!(hip > 0.3, "{hip}");
}

#[test]
fn hamner_locked_subtalar_is_reported_and_left_out() {
    let Some((_, target)) = import() else { return };
    let sub = MEASURED
        .iter()
        .position(|m| *m == "subtalar_inversion")
        .unwrap();
    assert!(!target.variables.contains(&sub));
    let (_, why) = target
        .excluded
        .iter()
        .find(|(j, _)| *j == sub)
        .expect("reported");
    assert!(why.contains("does not vary"), "{why}");
    assert_eq!(target.variables.len(), 11);
    assert_eq!(target.validity_limit(), 4.0 * 11.0 * 200.0);
}

#[test]
fn hamner_data_set_locks_the_subtalar_that_its_ik_locked() {
    let Some((model, _)) = import() else { return };
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/hamner2013/dataset.yaml"
    ));
    let (ds, _, trials) = stance::trials::read_dataset(&model, &path).unwrap();
    assert_eq!(trials.len(), 3);
    let subtalar = model.coordinate_index("subtalar_inversion").unwrap();
    assert_eq!(ds.locked, vec![subtalar]);
    assert_eq!(ds.run_config(&model).locked, vec![subtalar]);
}

/// Regression: pooling both feet brought the locked subtalar into the cost (each foot's IK
/// locked it at its own constant, so pooled it varies a little), raising the variables to
/// 12 and the limit to 9,600. A data set's `lock:` coordinates are now left out of the cost.
#[test]
fn locked_coordinates_stay_out_of_the_cost_when_feet_are_pooled() {
    if !shared("grf.mot").exists() {
        assert!(std::env::var_os("CI").is_none(), "CI needs ../shared/data");
        eprintln!("shared data not present; skipping");
        return;
    }
    let model = Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap();
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/hamner2013/dataset_both_feet.yaml"
    ));
    let (ds, _, trials) = stance::trials::read_dataset(&model, &path).unwrap();
    assert_eq!(trials.len(), 6, "3 right and 3 left stances");
    let subtalar = MEASURED
        .iter()
        .position(|m| *m == "subtalar_inversion")
        .unwrap();
    let mut target = Target::new(trials).unwrap();
    assert!(target.variables.contains(&subtalar), "pooled, it varies");
    target.leave_out_locked(&model, &ds.locked);
    assert!(!target.variables.contains(&subtalar));
    assert!(target
        .excluded
        .iter()
        .any(|(j, why)| *j == subtalar && why.contains("lock")));
    assert_eq!(
        target.validity_limit(),
        4.0 * 200.0 * target.variables.len() as f64
    );
}
