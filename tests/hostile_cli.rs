//! Hostile input to the `stance` commands: refused with an error that names the file and
//! the line or item, exit code 1 (never a panic's 101), and no NaN or null printed.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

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
    let dir = std::env::temp_dir().join(format!("stance-hostile-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Expects exit code 1 and an error containing every one of `says`; returns stderr.
fn refused(o: &Output, says: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for s in says {
        assert!(err.contains(s), "says '{s}': {err}");
    }
    assert!(
        !stdout(o).contains("NaN") && !stdout(o).contains("null"),
        "{}",
        stdout(o)
    );
    err
}

/// The reference model with `from` (once) replaced by `to`.
fn reference_with(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(reference()).unwrap();
    assert_eq!(text.matches(from).count(), 1, "'{from}' must occur once");
    text.replace(from, to)
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn zero_segment_model_no_longer_panics_dynamics() {
    let dir = temp_dir("zero");
    let model = write(
        &dir,
        "zero.yaml",
        "name: zero\ngravity: [0, 0, -9.81]\nsegments: []\njoints: []\n",
    );
    let state = write(&dir, "state.json", r#"{"q": [], "u": [], "tau": []}"#);
    let at = format!("{model}:3: segments: the model has no segments");
    refused(&stance(&["check", &model]), &[&at]);
    refused(&stance(&["dynamics", &model, "--state", &state]), &[&at]);
    // A model with segments but no coordinates (one welded block): empty arrays, exit 0.
    let welded = write(
        &dir,
        "welded.yaml",
        "name: welded\ngravity: [0, 0, -9.81]\nsegments:\n  - {name: block, mass: 1.0, inertia: {xx: 0.01, yy: 0.01, zz: 0.01}}\njoints:\n  - {name: weld, parent: ground, child: block}\n",
    );
    let o = stance(&["dynamics", &welded, "--state", &state]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["mass_matrix"], serde_json::json!([]));
    assert_eq!(
        v["reaction_loads"][0]["force_N"][2],
        serde_json::json!(9.81)
    );
}

#[test]
fn deeply_nested_model_no_longer_hangs_check() {
    let dir = temp_dir("deep");
    let depth = 200_000;
    let model = write(
        &dir,
        "deep.yaml",
        &format!("segments: {}{}\n", "[".repeat(depth), "]".repeat(depth)),
    );
    let start = Instant::now();
    let o = stance(&["check", &model]);
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    refused(
        &o,
        &[&format!("{model}:1: "), "nested deeper than 64 levels"],
    );
}

#[test]
fn huge_model_numbers_no_longer_give_nan_accelerations() {
    let dir = temp_dir("huge");
    let cases = [
        (
            reference_with("mass: 3.03 ", "mass: 1e308 "),
            "name: tibia",
            "segment 'tibia': mass 1e308 kg is outside the physical range",
        ),
        (
            reference_with("    mass: 0.96            # Table 1\n", "    mass: 0.0\n")
                .replace("    inertia: {xx: 0.0047, yy: 0.0012, zz: 0.0051}\n", ""),
            "name: foot",
            "segment 'foot': this segment and all it carries are massless",
        ),
        (
            reference_with(
                "moment_arms: {hip_flexion: 0.03}",
                "moment_arms: {hip_flexion: 1e308}",
            ),
            "name: iliopsoas",
            "muscle 'iliopsoas': moment arm on 'hip_flexion' 1e308 m is outside the physical range",
        ),
    ];
    let state = write(&dir, "state.json", "{}");
    for (k, (text, item_line, says)) in cases.iter().enumerate() {
        let model = write(&dir, &format!("m{k}.yaml"), text);
        let at = format!("{model}:{}: ", line_of(text, item_line));
        refused(&stance(&["check", &model]), &[&at, says]);
        refused(
            &stance(&["dynamics", &model, "--state", &state]),
            &[&at, says],
        );
    }
}

#[test]
fn huge_speeds_in_a_state_no_longer_give_null_accelerations() {
    let dir = temp_dir("speeds");
    let state = write(&dir, "fast.json", r#"{"u": {"knee_extension": 1e308}}"#);
    refused(
        &stance(&["dynamics", &reference(), "--state", &state]),
        &[&format!(
            "{state}: 'u' 'knee_extension' is 1e308 rad/s, outside the range"
        )],
    );
}

#[test]
fn singular_mass_matrix_no_longer_prints_nan() {
    // Valid numbers, but the only mass sits on the hinge axis at this state: the
    // hinge's coordinate has no inertia and the accelerations would be NaN.
    let dir = temp_dir("singular");
    let model = write(
        &dir,
        "onaxis.yaml",
        "name: onaxis\ngravity: [0, 0, -9.81]\nsegments:\n  - {name: arm, mass: 0.0}\njoints:\n  - name: hinge\n    parent: ground\n    child: arm\n    axes:\n      - {coordinate: q, type: revolute, axis: [1, 0, 0], positive: \"arm turns\"}\nwobbling_masses:\n  - {name: lump, host: arm, mass: 1.0, position: [0, 0, 0], stiffness: [10, 10, 10], damping: [1, 1, 1]}\n",
    );
    let state = write(&dir, "state.json", "{}");
    refused(
        &stance(&["dynamics", &model, "--state", &state]),
        &[
            &format!("{state}: "),
            "accelerations[q] = NaN",
            "not finite",
        ],
    );
}

#[test]
fn negative_contact_and_length_values_no_longer_pass_check() {
    let dir = temp_dir("negative");
    let cases = [
        (
            "stiffness: 2500.0",
            "stiffness: -2500.0",
            "- segment: foot",
            "contact group on 'foot': stiffness -2500 N/m is negative",
        ),
        (
            "damping: 500.0             #",
            "damping: -500.0             #",
            "- segment: foot",
            "contact group on 'foot': damping -500 N s/m^2 is negative",
        ),
        (
            "friction_damping: 700.0",
            "friction_damping: -700.0",
            "- segment: foot",
            "contact group on 'foot': friction_damping -700 N s/m is negative",
        ),
        (
            "length: 0.3526",
            "length: -0.3526",
            "name: tibia",
            "segment 'tibia': length -0.3526 m is negative",
        ),
    ];
    for (k, (from, to, item_line, says)) in cases.iter().enumerate() {
        let text = reference_with(from, to);
        let model = write(&dir, &format!("m{k}.yaml"), &text);
        let at = format!("{model}:{}: ", line_of(&text, item_line));
        refused(&stance(&["check", &model]), &[&at, says]);
    }
}

#[test]
fn duplicate_frame_name_no_longer_passes_check() {
    let dir = temp_dir("frames");
    let text =
        std::fs::read_to_string(reference()).unwrap() + "  - name: knee_load\n    segment: femur\n";
    let model = write(&dir, "frames.yaml", &text);
    let line = text.lines().count() - 1;
    refused(
        &stance(&["check", &model]),
        &[&format!(
            "{model}:{line}: frame 'knee_load': two frames have this name"
        )],
    );
}

#[test]
fn scale_names_the_flag_not_the_output_file() {
    let dir = temp_dir("scale");
    let out = dir.join("out.yaml");
    let out = out.to_str().unwrap();
    let o = stance(&[
        "scale",
        &reference(),
        "--mass=-70",
        "--height",
        "1.8",
        "-o",
        out,
    ]);
    let err = refused(
        &o,
        &["--mass -70: the subject's body mass must be a number > 0 and <= 10000 kg"],
    );
    assert!(!err.contains("out.yaml"), "{err}");
    let o = stance(&[
        "scale",
        &reference(),
        "--mass",
        "70",
        "--height",
        "0",
        "-o",
        out,
    ]);
    let err = refused(
        &o,
        &["--height 0: the subject's body height must be a number > 0 and <= 100 m"],
    );
    assert!(!err.contains("out.yaml"), "{err}");
    // The subject of the model file itself is checked on load, at its line.
    let text = reference_with("mass_kg: 70.0", "mass_kg: -70.0");
    let model = write(&dir, "negative_subject.yaml", &text);
    let o = stance(&[
        "scale", &model, "--mass", "70", "--height", "1.8", "-o", out,
    ]);
    let err = refused(
        &o,
        &[&format!(
            "{model}:{}: subject: subject mass -70 kg is negative",
            line_of(&text, "subject:")
        )],
    );
    assert!(!err.contains("out.yaml"), "{err}");
    assert!(!Path::new(out).exists());
}

#[test]
fn duplicate_key_in_a_state_is_no_longer_silently_dropped() {
    let dir = temp_dir("dup");
    let state = write(
        &dir,
        "dup.json",
        "{\n  \"q\": {\"knee_extension\": -0.5},\n  \"u\": {\"knee_extension\": 1.0,\n        \"knee_extension\": 2.0}\n}\n",
    );
    refused(
        &stance(&["dynamics", &reference(), "--state", &state]),
        &[&format!("{state}:4: duplicate key 'knee_extension'")],
    );
    let state = write(&dir, "dup_top.json", "{\"q\": [], \"q\": []}");
    refused(
        &stance(&["dynamics", &reference(), "--state", &state]),
        &[&format!("{state}:1: duplicate key 'q'")],
    );
}
