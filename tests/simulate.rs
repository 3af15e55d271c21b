//! `stance simulate`: the bundled sidestep run is physical, the command writes readable
//! OpenSim files and plots, and bad input files give clear errors.

use stance::bundled;
use stance::io::{read_controls, read_heelstrike};
use stance::simulation::{body_weight, load_inputs, simulate};
use stance_model::Model;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn stance(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(args)
        .output()
        .expect("stance runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stance-simulate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn model() -> Model {
    Model::load(bundled::model()).unwrap()
}

#[test]
fn bundled_sidestep_is_physical() {
    let (model, heel, cfg) = load_inputs(
        &bundled::model(),
        &bundled::sidestep_controls(),
        &bundled::sidestep_heelstrike(),
    )
    .unwrap();
    let o = simulate(&model, &heel, &cfg).unwrap();
    let t = &o.traj;
    assert_eq!(o.engine, stance::simulation::EngineKind::Folded);
    assert_eq!(t.len(), 201, "a sample every 1 ms over 0..200 ms");

    // No NaN anywhere.
    for (name, v) in [
        ("q", &t.q),
        ("u", &t.u),
        ("grf", &t.grf),
        ("knee", &t.knee),
        ("activation", &t.activation),
        ("muscle_force", &t.muscle_force),
        ("contact_force", &t.contact_force),
    ] {
        assert!(!v.is_empty(), "{name} is empty");
        assert!(
            v.iter().all(|x| x.is_finite()),
            "{name} has a non-finite value"
        );
    }

    // Vertical GRF peak between 1.5 and 4 body weights (70 kg * 9.81).
    let bw = body_weight(&model);
    assert!((bw - 70.0 * 9.81).abs() < 1e-9, "body weight {bw}");
    let fz: Vec<f64> = t.grf.chunks(3).map(|f| f[2]).collect();
    let (k_peak, peak) = fz
        .iter()
        .copied()
        .enumerate()
        .fold((0, f64::MIN), |b, (i, x)| if x > b.1 { (i, x) } else { b });
    assert!(
        (1.5..=4.0).contains(&(peak / bw)),
        "vertical GRF peak {:.2} BW at {} ms",
        peak / bw,
        k_peak
    );

    // No contact point deeper than 3 cm below the floor.
    let deepest = o
        .lowest_contact_z
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert!(deepest > -0.03, "deepest contact {:.1} mm", -deepest * 1e3);

    // Knee flexion rises during stance: knee_extension (+ extension) falls from about
    // -20 deg at contact to -45..-60 deg, not before 80 ms, and falls all the way there.
    let c = model.coordinate_index("knee_extension").unwrap();
    let nq = model.nq();
    let knee: Vec<f64> = t.q.chunks(nq).map(|q| q[c].to_degrees()).collect();
    assert!(
        (knee[0] + 20.0).abs() < 1.0,
        "knee at contact {:.1}",
        knee[0]
    );
    let (k_min, most) = knee
        .iter()
        .copied()
        .enumerate()
        .fold((0, f64::MAX), |b, (i, x)| if x < b.1 { (i, x) } else { b });
    assert!(
        (-62.0..=-43.0).contains(&most),
        "most flexed knee {most:.1} deg at {k_min} ms"
    );
    assert!(k_min >= 80, "most flexed at {k_min} ms");
    for k in (10..=k_min).step_by(10) {
        assert!(
            knee[k] < knee[k - 10] + 0.5,
            "knee extends between {} and {k} ms: {:.1} -> {:.1} deg",
            k - 10,
            knee[k - 10],
            knee[k]
        );
    }

    // The ground pushes towards the cut: the model's x points to the subject's right and
    // the cut is to the left, so the medio-lateral GRF is negative.
    let fx: Vec<f64> = t.grf.chunks(3).map(|f| f[0]).collect();
    let impulse: f64 = fx.iter().sum::<f64>() * 1e-3;
    let most_left = fx.iter().copied().fold(f64::INFINITY, f64::min);
    let most_right = fx.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(impulse < -10.0, "medio-lateral impulse {impulse:.1} N s");
    assert!(
        most_left < -0.2 * bw,
        "largest force to the left {most_left:.0} N"
    );
    assert!(
        most_right < 0.1 * bw,
        "largest force to the right {most_right:.0} N"
    );
}

/// OpenSim storage file: header fields, column labels and rows.
struct Storage {
    name: String,
    fields: Vec<(String, String)>,
    labels: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Storage {
    fn field(&self, key: &str) -> &str {
        &self
            .fields
            .iter()
            .find(|(k, _)| k == key)
            .unwrap_or_else(|| panic!("{}: no header field {key}", self.name))
            .1
    }
}

fn read_storage(path: &Path) -> Storage {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let name = lines.next().unwrap().to_string();
    let mut fields = vec![];
    for line in lines.by_ref() {
        if line.trim() == "endheader" {
            break;
        }
        if let Some((k, v)) = line.split_once('=') {
            fields.push((k.trim().to_string(), v.trim().to_string()));
        }
    }
    let labels: Vec<String> = lines
        .next()
        .unwrap()
        .split('\t')
        .map(str::to_string)
        .collect();
    let rows = lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split('\t')
                .map(|x| x.parse::<f64>().unwrap_or_else(|_| panic!("{path:?}: {x}")))
                .collect()
        })
        .collect();
    Storage {
        name,
        fields,
        labels,
        rows,
    }
}

fn check_storage(path: &Path, in_degrees: &str) -> Storage {
    let s = read_storage(path);
    assert_eq!(s.field("version"), "1", "{path:?}");
    assert_eq!(s.field("inDegrees"), in_degrees, "{path:?}");
    let n_rows: usize = s.field("nRows").parse().unwrap();
    let n_columns: usize = s.field("nColumns").parse().unwrap();
    assert_eq!(n_rows, s.rows.len(), "{path:?}: nRows");
    assert_eq!(n_columns, s.labels.len(), "{path:?}: nColumns");
    assert_eq!(s.labels[0], "time", "{path:?}");
    for r in &s.rows {
        assert_eq!(r.len(), n_columns, "{path:?}: row length");
        assert!(r.iter().all(|x| x.is_finite()), "{path:?}");
    }
    s
}

#[test]
fn cli_writes_opensim_files_csv_and_plots() {
    let dir = temp_dir("ok");
    let out = dir.join("results");
    let o = stance(&["simulate", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    for s in [
        "vertical GRF peak",
        "BW",
        "knee_extension",
        "anterior drawer",
        "steps",
    ] {
        assert!(stdout.contains(s), "summary lacks '{s}':\n{stdout}");
    }

    let coords = check_storage(&out.join("coordinates.mot"), "yes");
    assert_eq!(coords.name, "coordinates");
    assert_eq!(coords.rows.len(), 201);
    let knee = coords
        .labels
        .iter()
        .position(|l| l == "knee_extension")
        .unwrap();
    assert!(
        (coords.rows[0][knee] + 20.0).abs() < 1.0,
        "knee in degrees at heel strike: {}",
        coords.rows[0][knee]
    );
    assert!((coords.rows[200][0] - 0.2).abs() < 1e-9);

    let grf = check_storage(&out.join("grf.mot"), "no");
    for l in [
        "ground_force_vx",
        "ground_force_vy",
        "ground_force_vz",
        "ground_force_px",
        "ground_force_py",
        "ground_force_pz",
        "ground_torque_x",
        "ground_torque_y",
        "ground_torque_z",
    ] {
        assert!(grf.labels.iter().any(|x| x == l), "grf.mot lacks {l}");
    }
    let vz = grf
        .labels
        .iter()
        .position(|l| l == "ground_force_vz")
        .unwrap();
    let px = grf
        .labels
        .iter()
        .position(|l| l == "ground_force_px")
        .unwrap();
    assert!(grf.rows.iter().any(|r| r[vz] > 1000.0));
    assert!(grf.rows.iter().all(|r| r[vz] > 10.0 || r[px] == 0.0));

    let loads = check_storage(&out.join("knee_and_muscles.sto"), "no");
    assert!(loads.labels.iter().any(|l| l == "knee_anterior_drawer"));
    assert!(loads.labels.iter().any(|l| l == "soleus_force"));

    let csv = std::fs::read_to_string(out.join("knee_and_muscles.csv")).unwrap();
    assert!(csv.starts_with("time_s,"), "{}", &csv[..80]);
    assert!(csv.contains("knee_anterior_drawer_N (+anterior)"));
    assert_eq!(csv.lines().count(), 202);
    let csv = std::fs::read_to_string(out.join("coordinates.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains("knee_extension_deg"));

    for png in ["angles.png", "grf.png", "knee_loads.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(
            bytes.starts_with(&[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]),
            "{png} is not a PNG"
        );
        assert!(bytes.len() > 10_000, "{png} is nearly empty");
    }
    // Atomic writes leave no temporary files behind.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "left over: {name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bundled controls with one line replaced.
fn controls_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(bundled::sidestep_controls()).unwrap();
    assert!(text.contains(from), "{from}");
    let path = dir.join("controls.yaml");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    path
}

fn assert_fails(args: &[&str], out: &Path, needles: &[&str]) {
    let o = stance(args);
    assert!(!o.status.success(), "succeeded: {}", text(&o.stdout));
    let err = text(&o.stderr);
    for n in needles {
        assert!(err.contains(n), "error lacks '{n}':\n{err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "outputs were written for a failed run");
}

#[test]
fn cli_rejects_an_unknown_group_and_a_stimulation_above_one() {
    let dir = temp_dir("bad");
    let out = dir.join("results");
    let bad = controls_with(&dir, "  vasti:", "  quadriceps:");
    let file = bad.to_str().unwrap();
    assert_fails(
        &[
            "simulate",
            "--controls",
            file,
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
        &[file, "unknown control group 'quadriceps'", "vasti"],
    );

    let text = std::fs::read_to_string(bundled::sidestep_controls()).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("hamstrings:"))
        .unwrap();
    let bad = controls_with(
        &dir,
        line,
        "  hamstrings:         [0.30, 1.7, 0.30, 0.30, 0.30]",
    );
    let file = bad.to_str().unwrap();
    let lineno = text.lines().position(|l| l == line).unwrap() + 1;
    assert_fails(
        &[
            "simulate",
            "--controls",
            file,
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
        &[
            &format!("{file}:{lineno}"),
            "'hamstrings'",
            "1.7 at 50 ms",
            "0..1",
        ],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn input_errors_name_the_file_the_line_and_the_fix() {
    let model = model();
    let dir = temp_dir("errors");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let controls = std::fs::read_to_string(bundled::sidestep_controls()).unwrap();
    let heel = std::fs::read_to_string(bundled::sidestep_heelstrike()).unwrap();

    let p = write(
        "nan.yaml",
        &controls.replacen("[0.46, 0.45", "[.nan, 0.45", 1),
    );
    let e = read_controls(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("nan.yaml:") && e.contains("NaN") && e.contains("'vasti'"),
        "{e}"
    );

    let p = write(
        "missing.yaml",
        &controls
            .lines()
            .filter(|l| !l.trim_start().starts_with("peroneals:"))
            .collect::<Vec<_>>()
            .join("\n"),
    );
    let e = read_controls(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("missing.yaml") && e.contains("lacks the control groups peroneals"),
        "{e}"
    );

    let p = write(
        "four.yaml",
        &controls.replacen("[0.46, 0.45, ", "[0.45, ", 1),
    );
    let e = read_controls(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("has 4 stimulation values; give 5"), "{e}");

    let p = write(
        "typo.yaml",
        &controls.replacen("stimulation:", "stimulations:", 1),
    );
    let e = read_controls(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("typo.yaml:") && e.contains("stimulations"),
        "{e}"
    );

    let p = write(
        "wob.yaml",
        &controls.replacen(
            "wobbling:\n  pelvis_wobble:",
            "wobbling:\n  trunk_wobble:",
            1,
        ),
    );
    let e = read_controls(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("unknown wobbling mass 'trunk_wobble'") && e.contains("pelvis_wobble"),
        "{e}"
    );

    let p = write(
        "coord.yaml",
        &heel.replacen("  knee_extension: -20.0", "  knee_flexion: 20.0", 1),
    );
    let e = read_heelstrike(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("coord.yaml:") && e.contains("'knee_flexion'") && e.contains("knee_extension"),
        "{e}"
    );

    let p = write("broken.yaml", "coordinates_deg_m: [1, 2\n");
    let e = read_heelstrike(&p, &model).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("broken.yaml:"), "{e}");

    let e = read_heelstrike(&dir.join("absent.yaml"), &model).unwrap_err();

    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");

    let e = e.to_string();
    assert!(
        e.contains("absent.yaml") && e.contains("cannot read"),
        "{e}"
    );

    // The bundled files read back in SI units.
    let h = read_heelstrike(&bundled::sidestep_heelstrike(), &model).unwrap();
    let knee = model.coordinate_index("knee_extension").unwrap();
    assert!((h.q[knee] - (-20.0f64).to_radians()).abs() < 1e-12);
    let c = read_controls(&bundled::sidestep_controls(), &model).unwrap();
    assert_eq!(c.controls.values.len(), model.groups.len());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Regression: when one output of `stance simulate` could not be written, the other nine
/// stayed in the folder. Now the set is written into a temporary folder first and nothing
/// is moved into place unless all of it could be written.
#[test]
fn simulate_writes_no_half_result_set() {
    let out = temp_dir("half-set");
    std::fs::create_dir_all(out.join("grf.csv")).unwrap();
    let o = stance(&["simulate", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success(), "{}", text(&o.stdout));
    let err = text(&o.stderr);
    assert!(
        err.contains("grf.csv") && err.contains("nothing was written"),
        "{err}"
    );
    let left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["grf.csv"], "the folder holds only what was there");

    // An earlier complete set is replaced whole.
    std::fs::remove_dir(out.join("grf.csv")).unwrap();
    let o = stance(&["simulate", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 10, "{names:?}");
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "no temporary left: {names:?}"
    );
}
