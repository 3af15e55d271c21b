//! The optional low-pass filter of the kinematics behind the heel-strike speeds
//! (`speed_filter_hz`, `--speed-filter-hz`) on the bundled SYNTHETIC sidestep.

use stance::io::Table;
use stance::trials::{
    read_dataset, read_dataset_with, read_trials, read_trials_with, Mapping, SpeedFilter, Trial,
};
use stance_model::{AxisKind, Model};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> Model {
    Model::load(root().join("model/mclean2003.yaml")).unwrap()
}

fn dataset() -> PathBuf {
    root().join("data/synthetic_sidestep/dataset.yaml")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("stance-speed-filter-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The bundled data set with `extra` lines added, in a temporary folder (absolute paths).
fn dataset_with(name: &str, extra: &str) -> PathBuf {
    let dir = root().join("data/synthetic_sidestep");
    let text = std::fs::read_to_string(dataset()).unwrap();
    let mut out = format!("{extra}\n");
    for line in text.lines() {
        let line = line
            .replace(
                "../mappings/",
                &format!("{}/data/mappings/", root().display()),
            )
            .replace("kinematics: ", &format!("kinematics: {}/", dir.display()))
            .replace("grf: ", &format!("grf: {}/", dir.display()));
        out.push_str(&line);
        out.push('\n');
    }
    let path = temp_dir(name).join("dataset.yaml");
    std::fs::write(&path, out).unwrap();
    path
}

fn filtered(hz: f64) -> Vec<Trial> {
    let f = SpeedFilter::new(hz, "--speed-filter-hz").unwrap();
    read_dataset_with(&model(), &dataset(), Some(f)).unwrap().2
}

/// Between-trial SD of u0[i].
fn sd(trials: &[Trial], i: usize) -> f64 {
    let n = trials.len() as f64;
    let m = trials.iter().map(|t| t.u0[i]).sum::<f64>() / n;
    (trials.iter().map(|t| (t.u0[i] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

#[test]
fn filtering_changes_only_the_initial_speeds_and_does_not_widen_their_spread() {
    let m = model();
    let (ds, _, raw) = read_dataset(&m, &dataset()).unwrap();
    assert_eq!(
        ds.speed_filter_hz, None,
        "the bundled data set is unfiltered"
    );
    let smooth = filtered(12.0);
    assert_eq!(raw.len(), smooth.len());
    let mut changed = 0.0f64;
    for (a, b) in raw.iter().zip(&smooth) {
        assert_eq!(a.q0, b.q0, "{}: q0 must stay unfiltered", a.label);
        for (x, y) in a.values.iter().flatten().zip(b.values.iter().flatten()) {
            assert!(
                x == y || (x.is_nan() && y.is_nan()),
                "{}: target values changed",
                a.label
            );
        }
        for (x, y) in a.u0.iter().zip(&b.u0) {
            changed = changed.max((x - y).abs());
        }
    }
    assert!(
        changed > 0.05,
        "12 Hz should change the speeds (by {changed} at most)"
    );
    let angular: Vec<usize> = (0..m.nq())
        .filter(|&i| m.coordinates[i].kind == AxisKind::Revolute)
        .filter(|&i| raw.iter().any(|t| t.u0[i] != 0.0))
        .collect();
    assert!(angular.len() >= 9, "{angular:?}");
    // Root sum of squares over the angular speeds of the between-trial SD, and of the
    // error against the synthetic data's true initial speeds.
    let total = |t: &[Trial]| {
        angular
            .iter()
            .map(|&i| sd(t, i).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (before, after) = (total(&raw), total(&smooth));
    assert!(
        after <= before,
        "between-trial SD of the angular speeds grew: {before} -> {after} rad/s"
    );
    let truth = true_speeds();
    let error = |t: &[Trial]| {
        let sq = t.iter().zip(&truth).map(|(t, u)| {
            angular
                .iter()
                .map(|&i| (t.u0[i] - u[i]).powi(2))
                .sum::<f64>()
        });
        (sq.sum::<f64>() / t.len() as f64).sqrt()
    };
    let (before, after) = (error(&raw), error(&smooth));
    assert!(
        after < before,
        "the filtered speeds are further from the truth: {before} -> {after} rad/s"
    );
}

/// Each trial's true initial speeds (model order; rad/s, m/s) from the data set's
/// truth.yaml.
fn true_speeds() -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(root().join("data/synthetic_sidestep/truth.yaml")).unwrap();
    let v: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let m = model();
    let names = v["coordinates"].as_sequence().unwrap();
    let index: Vec<usize> = names
        .iter()
        .map(|n| m.coordinate_index(n.as_str().unwrap()).unwrap())
        .collect();
    let trials = v["trials"].as_sequence().unwrap();
    trials
        .iter()
        .map(|t| {
            let mut u0 = vec![0.0; m.nq()];
            for (x, &i) in t["u0_deg_m_per_s"]
                .as_sequence()
                .unwrap()
                .iter()
                .zip(&index)
            {
                let x = x.as_f64().unwrap();
                u0[i] = match m.coordinates[i].kind {
                    AxisKind::Revolute => x.to_radians(),
                    _ => x,
                };
            }
            u0
        })
        .collect()
}

#[test]
fn the_data_set_key_filters_like_the_flag_and_the_flag_overrides_it() {
    let m = model();
    let path = dataset_with("key", "speed_filter_hz: 12");
    let (ds, _, from_key) = read_dataset(&m, &path).unwrap();
    assert_eq!(ds.speed_filter_hz, Some(12.0));
    let from_flag = filtered(12.0);
    for (a, b) in from_key.iter().zip(&from_flag) {
        assert_eq!(a.u0, b.u0);
    }
    let f = SpeedFilter::new(8.0, "--speed-filter-hz").unwrap();
    let (ds, _, over) = read_dataset_with(&m, &path, Some(f)).unwrap();
    assert_eq!(ds.speed_filter_hz, Some(8.0));
    assert_eq!(over[0].u0, filtered(8.0)[0].u0);
    assert_ne!(over[0].u0, from_key[0].u0);
}

fn key_error(name: &str, value: &str) -> (String, String) {
    let path = dataset_with(name, &format!("speed_filter_hz: {value}"));
    match read_dataset(&model(), &path) {
        Ok(_) => panic!("speed_filter_hz {value} was accepted"),
        Err(e) => (e.to_string(), path.display().to_string()),
    }
}

#[test]
fn a_non_finite_cutoff_is_refused_naming_the_file_and_value() {
    for (yaml, shown) in [(".nan", "NaN"), (".inf", "inf")] {
        let (e, file) = key_error("nonfinite", yaml);
        assert!(
            e.starts_with(&format!(
                "{file}: speed_filter_hz {shown} is not a finite number"
            )),
            "{e}"
        );
        assert!(e.contains("leave it out for no filtering"), "{e}");
    }
}

#[test]
fn a_cutoff_at_or_below_zero_is_refused_naming_the_file_and_value() {
    for v in ["0", "-5"] {
        let (e, file) = key_error("nonpositive", v);
        assert!(
            e.starts_with(&format!("{file}: speed_filter_hz {v} must be above 0 Hz")),
            "{e}"
        );
    }
}

#[test]
fn a_cutoff_at_or_above_nyquist_is_refused_naming_the_file_flag_and_rate() {
    let kin = root().join("data/synthetic_sidestep/trial01_ik.mot");
    for v in ["50", "80"] {
        let (e, file) = key_error("nyquist", v);
        assert_eq!(
            e,
            format!("{file}: speed_filter_hz {v} is at or above the Nyquist frequency 50 Hz of {} (100 Hz); choose a cutoff below it (6-15 Hz is usual for running and cutting)", kin.display())
        );
    }
    let out = temp_dir("cli");
    let o = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["fit", "--quiet", "--speed-filter-hz", "80", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--speed-filter-hz 80 is at or above the Nyquist frequency 50 Hz of")
            && err.contains("trial01_ik.mot (100 Hz)"),
        "{err}"
    );
    assert!(!out.join("fit.json").exists());
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn fit_validate_and_montecarlo_record_the_cutoff_used() {
    let dir = temp_dir("record");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_stance"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let p = |name: &str| dir.join(name).display().to_string();
    run(&[
        "fit",
        "--quiet",
        "--max-evaluations",
        "10",
        "--speed-filter-hz",
        "12",
        "--out",
        &p("fit"),
    ]);
    let fit = p("fit/fit.json");
    assert_eq!(json(Path::new(&fit))["speed_filter_hz"], 12.0);
    let out = run(&[
        "validate",
        "--fit",
        &fit,
        "--speed-filter-hz",
        "12",
        "--out",
        &p("val"),
    ]);
    assert!(!out.contains("note:"), "{out}");
    let report = std::fs::read_to_string(dir.join("val/report.md")).unwrap();
    assert!(
        report.contains("low-pass filter (zero-lag Butterworth): 12 Hz"),
        "{report}"
    );
    let mc = ["montecarlo", "--quiet", "--n", "2", "--fit", &fit, "--out"];
    run(&[&mc[..], &[&p("mc12"), "--speed-filter-hz", "12"]].concat());
    assert_eq!(json(&dir.join("mc12/run.json"))["speed_filter_hz"], 12.0);
    // Without the flag: the bundled data set's value (none), with a note on the fit's.
    let out = run(&[&mc[..], &[&p("mc")]].concat());
    assert!(
        out.contains("was fitted with the initial speeds' low-pass filter 12 Hz, these use none"),
        "{out}"
    );
    assert!(json(&dir.join("mc/run.json"))["speed_filter_hz"].is_null());
}

fn trial01() -> (Table, Table, Mapping) {
    let dir = root().join("data/synthetic_sidestep");
    let kin = Table::read(&dir.join("trial01_ik.mot")).unwrap();
    let grf = Table::read(&dir.join("trial01_grf.mot")).unwrap();
    let mapping = Mapping::read(&root().join("data/mappings/opensim_right.yaml")).unwrap();
    (kin, grf, mapping)
}

#[test]
fn ramps_keep_their_speeds_through_the_filter_up_to_heel_strike_near_the_start() {
    let (mut kin, grf, mapping) = trial01();
    let t = kin.columns[0].clone();
    for (k, col) in kin.columns.iter_mut().enumerate().skip(1) {
        *col = t.iter().map(|t| 3.0 - 40.0 * k as f64 * t).collect();
    }
    let m = model();
    let raw = read_trials(&m, &kin, &grf, &mapping).unwrap();
    let f = SpeedFilter::new(6.0, "--speed-filter-hz").unwrap();
    let smooth = read_trials_with(&m, &kin, &grf, &mapping, Some(&f)).unwrap();
    for (a, b) in raw[0].u0.iter().zip(&smooth[0].u0) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn unevenly_sampled_kinematics_are_refused_when_filtering() {
    let (mut kin, grf, mapping) = trial01();
    kin.columns[0][5] += 0.004;
    let f = SpeedFilter::new(12.0, "--speed-filter-hz").unwrap();
    let e = read_trials_with(&model(), &kin, &grf, &mapping, Some(&f))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("{}: time steps from", kin.file)),
        "{e}"
    );
    assert!(
        e.contains("--speed-filter-hz 12 needs evenly sampled kinematics"),
        "{e}"
    );
    assert!(read_trials(&model(), &kin, &grf, &mapping).is_ok());
}
