//! The bundled SYNTHETIC sidestep data set: it imports like real data and looks like a sidestep.

use stance::trials::{read_dataset, Target, MEASURED};
use stance_model::Model;
use std::path::Path;

fn target() -> (Model, Target, bool) {
    let model = Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/synthetic_sidestep/dataset.yaml");
    let (ds, _, trials) = read_dataset(&model, &path).unwrap();
    (model, Target::new(trials).unwrap(), ds.synthetic)
}

fn series<'a>(t: &'a Target, name: &str) -> &'a [f64] {
    &t.mean[MEASURED.iter().position(|m| *m == name).unwrap()]
}

#[test]
fn synthetic_data_set_imports_ten_labelled_trials_with_every_variable() {
    let (_, t, synthetic) = target();
    assert!(synthetic, "the data set must say it is synthetic");
    assert_eq!(t.trials.len(), 10);
    assert_eq!(t.variables.len(), 12, "excluded: {:?}", t.excluded);
    assert_eq!(t.validity_limit(), 9600.0);
}

#[test]
fn synthetic_data_looks_like_a_sidestep() {
    let (m, t, _) = target();
    let bw = m.total_mass() * 9.81;
    let knee: Vec<f64> = series(&t, "knee_extension")
        .iter()
        .map(|v| v.to_degrees())
        .collect();
    assert!(
        knee[0] < -15.0 && knee[0] > -32.0,
        "knee at contact {}",
        knee[0]
    );
    let most = knee.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!((-70.0..=-50.0).contains(&most), "most flexed {most}");
    let fz_peak = series(&t, "grf_z").iter().cloned().fold(0.0, f64::max) / bw;
    assert!(
        (1.5..=3.0).contains(&fz_peak),
        "vertical GRF peak {fz_peak} BW"
    );
    let ml_impulse: f64 = series(&t, "grf_x").iter().sum::<f64>() * 1e-3;
    assert!(
        ml_impulse < 0.0,
        "medio-lateral impulse {ml_impulse} N s must push towards the cut (-x, left)"
    );
}

/// Regression: truth.yaml carried the variability as Rust debug text, which no YAML
/// reader accepts. The whole file must parse, with the variability the generator used.
#[test]
fn truth_yaml_is_yaml_with_the_generators_variability() {
    use stance::synth::VARIABILITY;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/synthetic_sidestep/truth.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let v: serde_yaml::Value =
        serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{}: not YAML: {e}", path.display()));
    let written: serde_yaml::Value = serde_yaml::from_str(&VARIABILITY.yaml()).unwrap();
    assert_eq!(v["variability"], written);
    let field = |name: &str| v["variability"][name].as_f64().unwrap();
    assert_eq!(field("angle_deg"), VARIABILITY.angle_deg);
    assert_eq!(
        field("angular_speed_deg_s"),
        VARIABILITY.angular_speed_deg_s
    );
    assert_eq!(field("noise_force_n"), VARIABILITY.noise_force_n);
    assert_eq!(v["trials"].as_sequence().map(Vec::len), Some(10));
}
