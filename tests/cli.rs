//! The `stance` command line end to end: good input, bad input, and its outputs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn stance(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(args)
        .output()
        .expect("stance runs")
}

fn reference() -> String {
    format!("{}/model/mclean2003.yaml", env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stance-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn check_summarises_the_reference_model() {
    let o = stance(&["check", &reference()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("18 DOF"), "{out}");
    assert!(out.contains("total mass 70.000 kg"), "{out}");
    assert!(
        out.contains("knee extension (flexion is negative)"),
        "{out}"
    );
    assert!(out.contains("35 points"), "{out}");
}

#[test]
fn check_of_a_bad_model_names_file_line_and_item_and_fails() {
    let dir = temp_dir("bad");
    let path = dir.join("bad.yaml");
    let text = std::fs::read_to_string(reference())
        .unwrap()
        .replace("    parent: femur\n", "    parent: thigh_bone\n");
    std::fs::write(&path, &text).unwrap();
    let o = stance(&["check", path.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = stderr(&o);
    let line = text.lines().position(|l| l.contains("name: knee")).unwrap() + 1;
    assert!(err.contains(&format!("bad.yaml:{line}:")), "{err}");
    assert!(
        err.contains("joint 'knee'") && err.contains("thigh_bone"),
        "{err}"
    );
}

fn dynamics_json(engine: &str, state: &str) -> serde_json::Value {
    let dir = temp_dir(&format!("dyn-{engine}"));
    let path = dir.join("state.json");
    std::fs::write(&path, state).unwrap();
    let o = stance(&[
        "dynamics",
        &reference(),
        "--state",
        path.to_str().unwrap(),
        "--engine",
        engine,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).expect("dynamics prints JSON")
}

#[test]
fn dynamics_json_is_the_same_from_generated_and_generic_engines() {
    let state = r#"{"q": {"pelvis_tz": 0.95, "hip_flexion": 0.4, "knee_extension": -0.6, "subtalar_inversion": 0.1},
                    "u": {"hip_flexion": 2.0, "knee_extension": -3.0, "pelvis_ty": 4.0},
                    "tau": {"knee_extension": 50.0},
                    "wrenches": {"foot": [0, 0, 700, 0, 10, 0]}}"#;
    let (a, b) = (
        dynamics_json("generated", state),
        dynamics_json("generic", state),
    );
    assert_eq!(a["engine"], "generated");
    for key in ["bias", "accelerations"] {
        let (x, y) = (a[key].as_array().unwrap(), b[key].as_array().unwrap());
        assert_eq!(x.len(), 18);
        for (p, q) in x.iter().zip(y) {
            let (p, q) = (p.as_f64().unwrap(), q.as_f64().unwrap());
            assert!((p - q).abs() <= 1e-9 * (1.0 + p.abs()), "{key}: {p} vs {q}");
        }
    }
    assert_eq!(a["mass_matrix"].as_array().unwrap().len(), 18);
    assert_eq!(a["reaction_loads"][2]["joint"], "knee");
}

#[test]
fn dynamics_rejects_unknown_coordinates_and_non_numbers() {
    let dir = temp_dir("badstate");
    for (name, text, expect) in [
        ("unknown.json", r#"{"q": {"elbow": 1.0}}"#, "'elbow'"),
        ("short.json", r#"{"q": [1, 2, 3]}"#, "has 3 entries"),
        (
            "nan.json",
            r#"{"u": {"hip_flexion": "NaN"}}"#,
            "not a number",
        ),
        ("broken.json", "{\"q\": [1, 2,", "not valid JSON"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let o = stance(&["dynamics", &reference(), "--state", path.to_str().unwrap()]);
        assert!(!o.status.success(), "{name} accepted");
        let err = stderr(&o);
        assert!(err.contains(name) && err.contains(expect), "{name}: {err}");
    }
}

#[test]
fn codegen_writes_readable_rust_with_operation_counts() {
    let dir = temp_dir("codegen");
    let out = dir.join("double_pendulum.rs");
    let model = format!("{}/model/double_pendulum.yaml", env!("CARGO_MANIFEST_DIR"));
    let o = stance(&["codegen", &model, "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("/// Operation count:"));
    assert!(text.contains("pub fn forward_dynamics"));
    assert!(
        text.contains("//   0 | q1 | shoulder |"),
        "info table in the header"
    );
    syn::parse_file(&text).expect("the written code parses as Rust");
}

#[test]
fn export_urdf_writes_a_file_a_urdf_parser_reads() {
    let dir = temp_dir("urdf");
    let out = dir.join("mclean2003.urdf");
    let o = stance(&["export-urdf", &reference(), "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let robot = urdf_rs::read_file(&out).expect("urdf-rs reads the export");
    assert_eq!(robot.joints.len(), 18);
    let o = stance(&["check", out.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "check reads the URDF back: {}",
        stderr(&o)
    );
    assert!(stdout(&o).contains("18 DOF"));
}

#[test]
fn scale_writes_a_valid_model_of_the_new_subject() {
    let dir = temp_dir("scale");
    let out = dir.join("subject01.yaml");
    let o = stance(&[
        "scale",
        &reference(),
        "--mass",
        "72.84",
        "--height",
        "1.768",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = stance_model::Model::load(&out).unwrap();
    assert!((m.total_mass() - 72.84).abs() < 1e-9);
    let o = stance(&[
        "scale",
        &reference(),
        "--mass",
        "-3",
        "--height",
        "1.7",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && stderr(&o).contains("mass"));
}

/// `--population` sizes CMA-ES generations and `--restarts` restarts them: too small or
/// with annealing they are refused before any simulation, and nothing is written.
#[test]
fn fit_refuses_a_population_it_cannot_use() {
    for (args, says) in [
        (vec!["--method", "cmaes", "--population", "2"], "at least 4"),
        (
            vec!["--method", "anneal", "--population", "20"],
            "is for --method cmaes",
        ),
        (
            vec!["--method", "anneal", "--restarts", "2"],
            "--restarts is for --method cmaes",
        ),
    ] {
        let out = temp_dir("fit_population");
        let mut all = vec!["fit", "--max-evaluations", "10", "--quiet", "--out"];
        let out_text = out.display().to_string();
        all.push(&out_text);
        all.extend(args);
        let o = stance(&all);
        assert!(!o.status.success(), "{all:?} succeeded");
        assert!(stderr(&o).contains(says), "{all:?}: {}", stderr(&o));
        assert!(!out.join("fit.json").exists(), "{all:?} wrote a result");
    }
}

/// Regression: the bundled defaults resolved to the build tree's absolute path, so an
/// installed or copied binary read another tree's files. Now they are found at run time:
/// here in $STANCE_HOME, whose heel strike differs from the build tree's.
#[test]
fn bundled_defaults_are_found_at_run_time() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let home = std::env::temp_dir().join(format!("stance-home-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&home);
    for d in ["model", "data/sidestep"] {
        std::fs::create_dir_all(home.join(d)).unwrap();
    }
    for f in [
        "model/mclean2003.yaml",
        "data/sidestep/controls.yaml",
        "data/sidestep/heelstrike.yaml",
    ] {
        std::fs::copy(root.join(f), home.join(f)).unwrap();
    }
    let out = home.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["simulate", "--out"])
        .arg(&out)
        .env("STANCE_HOME", &home)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let want = home.join("data/sidestep/heelstrike.yaml");
    assert!(stdout.contains(&want.display().to_string()), "{stdout}");
    // Without the files there, the error names where they were looked for.
    std::fs::remove_file(home.join("data/sidestep/heelstrike.yaml")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["simulate", "--out"])
        .arg(&out)
        .env("STANCE_HOME", &home)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(&want.display().to_string()));
    let _ = std::fs::remove_dir_all(home);
}
