//! `stance study`: several subjects scaled, fitted and validated with one setting, one
//! table; resumed, the same table; bad study files named.

use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stance-study-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A study of the bundled SYNTHETIC data set as two "subjects" of different size, with a
/// tiny budget, written into `dir`.
fn study_file(dir: &Path, extra: &str) -> PathBuf {
    let text = format!(
        "description: two sizes of the synthetic subject\nmodel: {ROOT}/model/mclean2003.yaml\nstrength_table: {ROOT}/model/strength/rajagopal2016.yaml\nfit: {{method: cmaes, max_evaluations: 40, seed: 3, free: [sole]}}\nsubjects:\n  - {{name: small, mass_kg: 60.0, height_m: 1.65, dataset: {ROOT}/data/synthetic_sidestep/dataset.yaml}}\n  - {{name: large, mass_kg: 85.0, height_m: 1.85, dataset: {ROOT}/data/synthetic_sidestep/dataset.yaml}}\n{extra}"
    );
    let path = dir.join("study.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

fn study(file: &Path, out: &Path, resume: bool) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stance"));
    c.args(["study", "--quiet", "--out"]).arg(out).arg(file);
    if resume {
        c.arg("--resume");
    }
    c.output().unwrap()
}

#[test]
fn a_study_fits_each_subject_and_tabulates_them() {
    let dir = scratch("two");
    let out = dir.join("out");
    let file = study_file(&dir, "");
    let o = study(&file, &out, false);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(
        lines[1].starts_with("small,") && lines[2].starts_with("large,"),
        "{csv}"
    );
    // Each row is its subject's own fit: J in the table equals the validation's J, and the
    // scaled models differ (the law gives the larger subject stronger muscles).
    for name in ["small", "large"] {
        let v: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(name).join("validate/validation.json")).unwrap(),
        )
        .unwrap();
        let row = lines.iter().find(|l| l.starts_with(name)).unwrap();
        let j: f64 = row.split(',').nth(2).unwrap().parse().unwrap();
        assert_eq!(j, v["cost_J"].as_f64().unwrap());
        let fit: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(name).join("fit/fit.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(fit["free"], serde_json::json!(["sole"]));
    }
    let fmax = |name: &str| -> f64 {
        let m = stance::load_model(&out.join(name).join("model.yaml")).unwrap();
        m.muscles.iter().map(|m| m.fmax).sum()
    };
    assert!(fmax("large") > 1.2 * fmax("small"));
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("| small |") && md.contains("Table 3 per subject"),
        "{md}"
    );
    // Resumed, every fit continues from its finished checkpoint: the same table.
    let o = study(&file, &out, true);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(out.join("study.csv")).unwrap(), csv);
    let _ = std::fs::remove_dir_all(dir);
}

/// Regression: two subjects of one name would share (and overwrite) one folder.
#[test]
fn a_study_refuses_duplicate_subject_names_and_unknown_keys() {
    let dir = scratch("bad");
    let file = study_file(&dir, "");
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("name: large", "name: small");
    std::fs::write(&file, text).unwrap();
    let o = study(&file, &dir.join("out"), false);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("subjects[2] 'small'") && err.contains("own folder"),
        "{err}"
    );
    let file = study_file(&dir, "budget: 3\n");
    let o = study(&file, &dir.join("out"), false);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("study.yaml") && err.contains("budget"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
