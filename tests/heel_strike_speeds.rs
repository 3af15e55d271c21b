//! A data set's `heel_strike_speeds: central | spline`: the not-a-knot cubic spline's
//! derivative at the exact heel-strike time against closed forms, through the import, and
//! on Hamner & Delp's subject01 against `analysis/REPORT.md` section 4's own spline.

use stance::trials::{read_dataset, CubicSpline, HeelStrikeSpeeds, Mapping, Trial};
use stance_model::Model;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> Model {
    Model::load(root().join("model/mclean2003.yaml")).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stance-hs-speeds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A cubic with a large third derivative (as the knee's at contact), and its derivative.
fn cubic(t: f64) -> f64 {
    let x = t - 0.52;
    0.3 - 2.0 * x + 40.0 * x * x - 900.0 * x * x * x
}

fn dcubic(t: f64) -> f64 {
    let x = t - 0.52;
    -2.0 + 80.0 * x - 2700.0 * x * x
}

/// (q(t + h) - q(t - h)) / 2h with q linearly interpolated between the samples: the
/// `central` rule.
fn central(spline_t: &[f64], y: &[f64], t: f64, h: f64) -> f64 {
    let lin = |at: f64| stance::io::table::interpolate(spline_t, y, at);
    (lin(t + h) - lin(t - h)) / (2.0 * h)
}

#[test]
fn the_spline_derivative_of_a_cubic_is_exact_where_central_differences_are_not() {
    // 100 Hz, and a grid with uneven steps: not-a-knot reproduces any cubic.
    let even: Vec<f64> = (0..30).map(|i| 0.40 + 0.01 * i as f64).collect();
    let uneven: Vec<f64> = (0..30)
        .map(|i| 0.40 + 0.01 * i as f64 + 0.003 * (i as f64 * 1.7).sin())
        .collect();
    for t in [even, uneven] {
        let y: Vec<f64> = t.iter().map(|&x| cubic(x)).collect();
        let s = CubicSpline::new(&t, &y).unwrap();
        for k in 0..=400 {
            let at = t[0] + (t[29] - t[0]) * k as f64 / 400.0;
            let exact = dcubic(at);
            assert!(
                (s.derivative(at) - exact).abs() < 1e-9 * exact.abs().max(1.0),
                "at {at}: {} vs {exact}",
                s.derivative(at)
            );
        }
    }
    let t: Vec<f64> = (0..30).map(|i| 0.40 + 0.01 * i as f64).collect();
    let y: Vec<f64> = t.iter().map(|&x| cubic(x)).collect();
    // Central differences over the 10 ms step miss the cubic by h^2 q''' / 6 at the
    // samples (0.09 here), and by more between them (linear interpolation).
    let at = 0.514;
    assert!((central(&t, &y, at, 0.01) - dcubic(at)).abs() > 0.05);
}

#[test]
fn the_spline_derivative_of_a_sine_matches_the_closed_form_and_converges() {
    let w = 2.0 * PI * 5.0;
    let mut worst = vec![];
    for hz in [100.0, 200.0, 400.0] {
        let h = 1.0 / hz;
        let n = (2.0 * hz) as usize + 1;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * h).collect();
        let y: Vec<f64> = t.iter().map(|&x| (w * x).sin()).collect();
        let s = CubicSpline::new(&t, &y).unwrap();
        // At the samples far from the ends (the end conditions fade by 2 - sqrt 3 per
        // sample) the spline's slope of e^(i w t) is w times 3 sin(wh) / (wh (2 + cos wh)),
        // 1 - (wh)^4 / 180 + ...: exact from the C2 equations m(i-1) + 4 m(i) + m(i+1) =
        // 3 (y(i+1) - y(i-1)) / h.
        let gain = 3.0 * (w * h).sin() / (w * h * (2.0 + (w * h).cos()));
        for (i, &x) in t.iter().enumerate().take(n - 40).skip(40) {
            let want = gain * w * (w * x).cos();
            assert!(
                (s.derivative(x) - want).abs() < 1e-9 * w,
                "{hz} Hz, sample {i}: {} vs {want}",
                s.derivative(x)
            );
        }
        // Between the samples the derivative errs by O(h^3), ends included.
        let e = (0..=2000)
            .map(|k| {
                let x = 2.0 * k as f64 / 2000.0;
                (s.derivative(x) - w * (w * x).cos()).abs()
            })
            .fold(0.0, f64::max);
        worst.push(e);
    }
    assert!(worst[0] < 0.01 * w, "100 Hz: off by {} of {w}", worst[0]);
    for k in 0..2 {
        let ratio = worst[k] / worst[k + 1];
        assert!(
            (6.5..17.0).contains(&ratio),
            "halving h divided the error by {ratio} ({worst:?})"
        );
    }
    // Central differences err by the factor sin(wh)/(wh): (wh)^2 / 6 = 1.6 % at 100 Hz.
    let t: Vec<f64> = (0..201).map(|i| i as f64 * 0.01).collect();
    let y: Vec<f64> = t.iter().map(|&x| (w * x).sin()).collect();
    let cd = central(&t, &y, 1.0, 0.01);
    assert!((cd - w * (w * 0.01f64).sin() / (w * 0.01) * (w * 1.0).cos()).abs() < 1e-9);
}

#[test]
fn a_spline_needs_increasing_times_and_two_samples() {
    assert!(CubicSpline::new(&[0.0], &[1.0]).is_err());
    assert!(CubicSpline::new(&[0.0, 0.01, 0.01, 0.03], &[1.0; 4]).is_err());
    // Two and three samples: the line and the parabola.
    let s = CubicSpline::new(&[0.0, 0.01], &[1.0, 1.5]).unwrap();
    assert!((s.derivative(0.003) - 50.0).abs() < 1e-9);
    let p = |x: f64| 2.0 + 3.0 * x - 40.0 * x * x;
    let s = CubicSpline::new(&[0.0, 0.01, 0.03], &[p(0.0), p(0.01), p(0.03)]).unwrap();
    assert!((s.derivative(0.02) - (3.0 - 80.0 * 0.02)).abs() < 1e-9);
}

/// Kinematics for the right-foot OpenSim mapping: every column a cubic of its own (radians
/// and metres), at `hz` from `t0`, `n` rows.
const COLUMNS: [&str; 12] = [
    "pelvis_tilt",
    "pelvis_list",
    "pelvis_rotation",
    "pelvis_tx",
    "pelvis_ty",
    "pelvis_tz",
    "hip_flexion_r",
    "hip_adduction_r",
    "hip_rotation_r",
    "knee_angle_r",
    "ankle_angle_r",
    "subtalar_angle_r",
];

fn q(k: usize, t: f64) -> f64 {
    (1.0 + 0.1 * k as f64) * cubic(t + 0.003 * k as f64)
}

fn dq(k: usize, t: f64) -> f64 {
    (1.0 + 0.1 * k as f64) * dcubic(t + 0.003 * k as f64)
}

fn files(dir: &Path, t0: f64, onset: f64, extra: &str) -> PathBuf {
    let mut kin = format!(
        "Coordinates\nversion=1\nnRows=60\nnColumns=13\ninDegrees=no\nendheader\ntime\t{}\n",
        COLUMNS.join("\t")
    );
    for i in 0..60 {
        let t: f64 = format!("{:.9}", t0 + i as f64 * 0.01).parse().unwrap();
        kin.push_str(&format!("{t:.9}"));
        for k in 0..COLUMNS.len() {
            kin.push_str(&format!("\t{:.17e}", q(k, t)));
        }
        kin.push('\n');
    }
    std::fs::write(dir.join("ik.mot"), kin).unwrap();
    // The force starts 50 ms before the kinematics, so that a heel strike on their first
    // frame is in the GRF file.
    let mut grf = "grf\ndatacolumns 4\ndatarows 551\nendheader\ntime\tR_ground_force_vx\tR_ground_force_vy\tR_ground_force_vz\n".to_string();
    for i in 0..=550 {
        let t = t0 - 0.05 + i as f64 * 0.001;
        let on = t - onset;
        let fz = if (-1e-9..0.26).contains(&on) {
            10.5 + 1800.0 * (PI * on / 0.26).sin()
        } else {
            0.0
        };
        grf.push_str(&format!(
            "{t:.9}\t{:.4}\t{fz:.4}\t{:.4}\n",
            0.1 * fz,
            0.02 * fz
        ));
    }
    std::fs::write(dir.join("grf.mot"), grf).unwrap();
    let text = format!(
        "description: small test data set\nmapping: {}\n{extra}\ntrials:\n  - {{kinematics: ik.mot, grf: grf.mot}}\n",
        root().join("data/mappings/opensim_right.yaml").display()
    );
    std::fs::write(dir.join("dataset.yaml"), text).unwrap();
    dir.join("dataset.yaml")
}

fn mapped(model: &Model) -> Vec<(usize, usize)> {
    let m = Mapping::read(&root().join("data/mappings/opensim_right.yaml")).unwrap();
    m.coordinates
        .iter()
        .map(|(name, c)| {
            (
                model.coordinate_index(name).unwrap(),
                COLUMNS.iter().position(|n| *n == c.column).unwrap(),
            )
        })
        .collect()
}

fn one_trial(path: &Path) -> (stance::trials::DatasetFile, Trial) {
    let (ds, _, mut trials) = read_dataset(&model(), path).unwrap();
    assert_eq!(trials.len(), 1, "{:#?}", ds.import_notes);
    (ds, trials.remove(0))
}

#[test]
fn spline_speeds_through_the_import_are_exact_on_cubics_and_central_stays_the_default() {
    let m = model();
    let dir = temp("import");
    // On the 1 kHz GRF grid, 4 ms after an IK frame.
    let onset = 0.514;
    let default = one_trial(&files(&dir, 0.40, onset, ""));
    let central = one_trial(&files(&dir, 0.40, onset, "heel_strike_speeds: central"));
    let spline = one_trial(&files(&dir, 0.40, onset, "heel_strike_speeds: spline"));
    assert_eq!(default.0.heel_strike_speeds, HeelStrikeSpeeds::Central);
    assert_eq!(spline.0.heel_strike_speeds, HeelStrikeSpeeds::Spline);
    let hs = spline.1.heel_strike;
    assert!((hs - onset).abs() < 1e-9, "heel strike {hs}");
    assert_eq!(default.1.u0, central.1.u0);
    assert_eq!(default.0.import_notes, central.0.import_notes);
    // Only the speeds change: coordinates and target curves are the data's.
    assert_eq!(spline.1.q0, central.1.q0);
    for (a, b) in spline
        .1
        .values
        .iter()
        .flatten()
        .zip(central.1.values.iter().flatten())
    {
        assert!(a == b || (a.is_nan() && b.is_nan()));
    }
    for (i, k) in mapped(&m) {
        let exact = dq(k, hs);
        let (s, c) = (spline.1.u0[i], central.1.u0[i]);
        assert!(
            (s - exact).abs() < 1e-9 * exact.abs().max(1.0),
            "{}: spline {s}, exact {exact}",
            COLUMNS[k]
        );
        assert!(
            (c - exact).abs() > 0.05,
            "{}: central {c} should miss the cubic's {exact}",
            COLUMNS[k]
        );
    }
    assert!(
        spline
            .0
            .import_notes
            .iter()
            .any(|n| n.starts_with("heel-strike speeds: spline")),
        "{:#?}",
        spline.0.import_notes
    );
    assert!(!central
        .0
        .import_notes
        .iter()
        .any(|n| n.contains("heel-strike speeds")));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_heel_strike_at_or_before_the_second_frame_is_noted_as_unreliable() {
    for (onset, noted) in [(0.400, true), (0.406, true), (0.410, true), (0.411, false)] {
        let dir = temp("edge");
        let (ds, _) = one_trial(&files(&dir, 0.40, onset, "heel_strike_speeds: spline"));
        let note = ds.import_notes.iter().any(|n| {
            n.contains("at or before the second frame") && n.contains(&format!("{onset:.3} s"))
        });
        assert_eq!(note, noted, "onset {onset}: {:#?}", ds.import_notes);
        let (ds, _) = one_trial(&files(&dir, 0.40, onset, ""));
        assert!(!ds.import_notes.iter().any(|n| n.contains("second frame")));
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn an_unknown_rule_is_refused_naming_the_file_and_key() {
    let dir = temp("unknown");
    for v in ["cubic", "Spline", "natural"] {
        let path = files(&dir, 0.40, 0.514, &format!("heel_strike_speeds: {v}"));
        let e = match read_dataset(&model(), &path) {
            Ok(_) => panic!("heel_strike_speeds: {v} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(
            e.starts_with(&format!("{}: heel_strike_speeds: ", path.display())),
            "{e}"
        );
        assert!(
            e.contains(&format!(
                "'{v}' is not a heel-strike speed rule: give central"
            )) && e.contains("or spline"),
            "{e}"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Subject01's pooled data set with `heel_strike_speeds` set to `rule`, paths made absolute.
fn subject01(rule: &str) -> Option<Vec<Trial>> {
    let data = root().join("../shared/data/hamner2013_running/subject01/grf.mot");
    if !data.exists() {
        eprintln!("shared data not present; skipping");
        return None;
    }
    let dir = root().join("data/hamner2013");
    let text = std::fs::read_to_string(dir.join("dataset_both_feet.yaml")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("heel_strike_speeds:") {
            continue;
        }
        let line = line
            .replace(
                "../../../shared",
                &format!("{}/../shared", root().display()),
            )
            .replace(
                "mapping: mapping",
                &format!("mapping: {}/mapping", dir.display()),
            );
        out.push_str(&line);
        out.push('\n');
    }
    out.push_str(&format!("heel_strike_speeds: {rule}\n"));
    let path = temp(&format!("s01-{rule}")).join("dataset.yaml");
    std::fs::write(&path, out).unwrap();
    Some(read_dataset(&model(), &path).unwrap().2)
}

/// `analysis/q4_results.json`'s scipy `CubicSpline` derivative at the 1 kHz onset
/// (`spline_t0`: deg/s, pelvis_vy m/s) of subject01, by (side, onset, variable).
fn report_splines() -> Vec<(String, f64, String, f64)> {
    let text = std::fs::read_to_string(root().join("data/hamner2013/analysis/q4_results.json"))
        .unwrap()
        .replace("NaN", "null");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .filter(|r| r["subject"] == "subject01")
        .map(|r| {
            (
                r["side"].as_str().unwrap().to_string(),
                r["onset"].as_f64().unwrap(),
                r["var"].as_str().unwrap().to_string(),
                r["spline_t0"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn subject01_spline_speeds_equal_the_reports_scipy_spline() {
    let (Some(spline), Some(central)) = (subject01("spline"), subject01("central")) else {
        return;
    };
    let m = model();
    let idx = |n: &str| m.coordinate_index(n).unwrap();
    let vars = [
        ("knee", idx("knee_extension"), 180.0 / PI),
        ("ankle", idx("ankle_dorsiflexion"), 180.0 / PI),
        ("hip_flex", idx("hip_flexion"), 180.0 / PI),
        ("pelvis_vy", idx("pelvis_tz"), 1.0),
    ];
    let report = report_splines();
    assert_eq!(spline.len(), 6);
    let mut compared = 0;
    eprintln!("subject01 heel-strike speeds, spline - central (deg/s; pelvis vertical m/s):");
    for (s, c) in spline.iter().zip(&central) {
        let side = if s.label.contains("left") { "L" } else { "R" };
        let mut line = format!("  {side} {:.3} s:", s.heel_strike);
        for (name, i, scale) in vars {
            let want = report
                .iter()
                .find(|r| r.0 == side && (r.1 - s.heel_strike).abs() < 1e-6 && r.2 == name)
                .map(|r| r.3)
                .unwrap_or_else(|| panic!("{side} {} {name} not in the report", s.heel_strike));
            let got = s.u0[i] * scale;
            assert!(
                (got - want).abs() < 1e-6 * want.abs().max(1.0),
                "{side} {:.3} s {name}: {got} vs the report's {want}",
                s.heel_strike
            );
            compared += 1;
            line.push_str(&format!(
                "  {name} {:.3} -> {:.3} ({:+.3})",
                c.u0[i] * scale,
                got,
                got - c.u0[i] * scale
            ));
        }
        eprintln!("{line}");
    }
    assert_eq!(compared, 24);
}
