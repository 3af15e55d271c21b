//! The quirks of real measured files, each in a small file that has it: stances the
//! kinematics do not cover, picked stances, pooled file pairs and feet, other sampling
//! rates, GRF zeroed below the threshold with a blip, stale header row counts, files cut
//! mid-row; and the four real Hamner & Delp (2013) subjects.
//!
//! Small files are made by the generator below into a temporary folder (or are the hand-made
//! fixtures in tests/data/import/).

use stance::io::Table;
use stance::trials::{read_dataset, read_trials, Mapping, MIN_STANCE_S};

// The 40 ms blip of the blip test is under the minimum stance duration.
const _: () = assert!(MIN_STANCE_S > 0.041);
use stance_model::Model;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn model() -> Model {
    Model::load(root().join("model/mclean2003.yaml")).unwrap()
}

fn fixture(name: &str) -> PathBuf {
    root().join("tests/data/import").join(name)
}

/// A fresh temporary folder for one test.
fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("stance-quirks-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const PELVIS: [&str; 6] = [
    "pelvis_tilt",
    "pelvis_list",
    "pelvis_rotation",
    "pelvis_tx",
    "pelvis_ty",
    "pelvis_tz",
];
const LEG: [&str; 6] = [
    "hip_flexion",
    "hip_adduction",
    "hip_rotation",
    "knee_angle",
    "ankle_angle",
    "subtalar_angle",
];

/// Column `k` of the generated kinematics at time t: a quadratic (so that a central
/// difference gives its exact derivative), radians or metres.
fn q(k: usize, t: f64) -> f64 {
    0.05 * k as f64 - 0.2 + (0.3 + 0.01 * k as f64) * t - 0.1 * t * t
}

fn dq(k: usize, t: f64) -> f64 {
    0.3 + 0.01 * k as f64 - 0.2 * t
}

/// Every column name of the generated kinematics (pelvis, right leg, left leg).
fn kin_names() -> Vec<String> {
    let mut v: Vec<String> = PELVIS.iter().map(|s| s.to_string()).collect();
    for side in ["r", "l"] {
        v.extend(LEG.iter().map(|s| format!("{s}_{side}")));
    }
    v
}

/// OpenSim IK text at `hz` from t0 to t1 (inclusive, rows at t0 + i/hz).
fn kin_text(hz: f64, t0: f64, t1: f64) -> String {
    let names = kin_names();
    let n = ((t1 - t0) * hz).round() as usize + 1;
    let mut s = format!(
        "Coordinates\nversion=1\nnRows={n}\nnColumns={}\ninDegrees=no\nendheader\ntime\t{}\n",
        names.len() + 1,
        names.join("\t")
    );
    for i in 0..n {
        let t = t0 + i as f64 / hz;
        s.push_str(&format!("{t:.9}"));
        for k in 0..names.len() {
            s.push_str(&format!("\t{:.12}", q(k, t)));
        }
        s.push('\n');
    }
    s
}

/// Vertical force of one foot at t: a half sine of 1,800 N over each (on, off), blips of
/// 10.4 N over each (on, off) in `blips`, and exactly 0 below 10 N (as the real files are).
fn fz(t: f64, stances: &[(f64, f64)], blips: &[(f64, f64)]) -> f64 {
    let mut f = 0.0;
    for &(on, off) in stances {
        if t >= on - 1e-12 && t < off {
            f = 1800.0 * (std::f64::consts::PI * (t - on) / (off - on)).sin() + 10.5;
        }
    }
    for &(on, off) in blips {
        if t >= on - 1e-12 && t < off {
            f = 10.4;
        }
    }
    if f < 10.0 {
        0.0
    } else {
        f
    }
}

/// OpenSim GRF text at `hz` from t0 to t1 with right and left vertical forces; the
/// horizontal forces are fixed fractions of the vertical ones.
fn grf_text(
    hz: f64,
    t0: f64,
    t1: f64,
    right: &[(f64, f64)],
    left: &[(f64, f64)],
    blips: &[(f64, f64)],
) -> String {
    let n = ((t1 - t0) * hz).round() as usize + 1;
    let mut s = format!("grf\ndatacolumns 7\ndatarows {n}\nendheader\ntime\tR_ground_force_vx\tR_ground_force_vy\tR_ground_force_vz\tL_ground_force_vx\tL_ground_force_vy\tL_ground_force_vz\n");
    for i in 0..n {
        let t = t0 + i as f64 / hz;
        let (r, l) = (fz(t, right, blips), fz(t, left, &[]));
        s.push_str(&format!(
            "{t:.9}\t{:.4}\t{r:.4}\t{:.4}\t{:.4}\t{l:.4}\t{:.4}\n",
            0.1 * r,
            0.02 * r,
            -0.1 * l,
            -0.03 * l
        ));
    }
    s
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A data set in `dir` over the given `trials:` items (YAML flow maps), right mapping.
fn dataset(dir: &Path, items: &[String]) -> PathBuf {
    let right = root().join("data/mappings/opensim_right.yaml");
    let mut s = format!(
        "description: small test data set\nmapping: {}\ntrials:\n",
        right.display()
    );
    for it in items {
        s.push_str(&format!("  - {it}\n"));
    }
    write(dir, "dataset.yaml", &s)
}

fn has(notes: &[String], parts: &[&str]) -> bool {
    notes.iter().any(|n| parts.iter().all(|p| n.contains(p)))
}

#[test]
fn a_stance_before_the_first_ik_frame_is_skipped_with_a_note() {
    let dir = temp("before");
    // As subject08: the first stance starts 7 ms before the first IK frame.
    write(&dir, "ik.mot", &kin_text(100.0, 0.39, 1.30));
    write(
        &dir,
        "grf.mot",
        &grf_text(
            1000.0,
            0.382,
            1.30,
            &[(0.383, 0.601), (0.993, 1.212)],
            &[],
            &[],
        ),
    );
    let ds = dataset(&dir, &["{kinematics: ik.mot, grf: grf.mot}".into()]);
    let (file, _, trials) = read_dataset(&model(), &ds).unwrap();
    assert_eq!(trials.len(), 1);
    assert!((trials[0].heel_strike - 0.993).abs() < 1e-9);
    let notes = &file.import_notes;
    assert!(
        has(
            notes,
            &[
                "stance #1 at 0.383 s skipped",
                "does not cover the stance at 0.383 s",
                "7.0 ms before the first kinematics frame"
            ]
        ),
        "{notes:#?}"
    );
    assert!(
        has(
            notes,
            &["2 stance(s) found", "used #2 at 0.993 s", "skipped #1"]
        ),
        "{notes:#?}"
    );
    assert_eq!(file.stances.len(), 2);
    assert!(file.stances[0].skipped.is_some() && file.stances[1].skipped.is_none());
    // The same through read_trials: skipped, not refused.
    let kin = Table::read(&dir.join("ik.mot")).unwrap();
    let grf = Table::read(&dir.join("grf.mot")).unwrap();
    let right = Mapping::read(&root().join("data/mappings/opensim_right.yaml")).unwrap();
    assert_eq!(read_trials(&model(), &kin, &grf, &right).unwrap().len(), 1);

    // Kinematics that end less than 200 ms after the last onset, and a GRF file cut
    // during a stance: skipped too, each with why.
    write(&dir, "ik_short.mot", &kin_text(100.0, 0.39, 1.10));
    write(
        &dir,
        "grf_cut.mot",
        &grf_text(
            1000.0,
            0.382,
            1.10,
            &[(0.400, 0.640), (0.993, 1.212)],
            &[],
            &[],
        ),
    );
    let ds = dataset(
        &dir,
        &[
            "{kinematics: ik_short.mot, grf: grf.mot}".into(),
            "{kinematics: ik_short.mot, grf: grf_cut.mot}".into(),
        ],
    );
    let (file, _, trials) = read_dataset(&model(), &ds).unwrap();
    assert_eq!(trials.len(), 1, "{:#?}", file.import_notes);
    assert!((trials[0].heel_strike - 0.400).abs() < 1e-9);
    let notes = &file.import_notes;
    assert!(
        has(
            notes,
            &[
                "grf.mot: stance #2 at 0.993 s skipped",
                "the kinematics end 107.0 ms after heel strike"
            ]
        ),
        "{notes:#?}"
    );
    assert!(
        has(
            notes,
            &[
                "grf_cut.mot: stance #2 at 0.993 s skipped",
                "the file ends 107 ms after heel strike, during the stance"
            ]
        ),
        "{notes:#?}"
    );

    // No usable stance at all: an error naming the file and why each was skipped.
    let ds = dataset(
        &dir,
        &["{kinematics: ik_short.mot, grf: grf.mot, stances: [1, 2]}".into()],
    );
    let e = read_dataset(&model(), &ds).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("no usable stance")
            && e.contains("grf.mot: no usable stance: #1 at 0.383 s:")
            && e.contains("7.0 ms before the first kinematics frame")
            && e.contains("#2 at 0.993 s:")
            && e.contains("107.0 ms after heel strike"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn stances_are_picked_by_index_and_by_window() {
    let dir = temp("pick");
    write(&dir, "ik.mot", &kin_text(100.0, 0.0, 2.0));
    let stances = [(0.10, 0.35), (0.70, 0.95), (1.30, 1.55)];
    write(
        &dir,
        "grf.mot",
        &grf_text(1000.0, 0.0, 2.0, &stances, &[], &[]),
    );
    let onsets = |items: &[&str]| -> (Vec<f64>, Vec<String>) {
        let items: Vec<String> = items.iter().map(|s| s.to_string()).collect();
        let (file, _, trials) = read_dataset(&model(), &dataset(&dir, &items)).unwrap();
        (
            trials.iter().map(|t| t.heel_strike).collect(),
            file.import_notes,
        )
    };
    let close = |a: &[f64], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
    };
    let (all, _) = onsets(&["{kinematics: ik.mot, grf: grf.mot}"]);
    assert!(close(&all, &[0.10, 0.70, 1.30]), "{all:?}");
    let (by_index, notes) = onsets(&["{kinematics: ik.mot, grf: grf.mot, stances: [1, 3]}"]);
    assert!(close(&by_index, &[0.10, 1.30]), "{by_index:?}");
    assert!(
        has(
            &notes,
            &[
                "picked: stances: [1, 3]",
                "used #1 at 0.100 s, #3 at 1.300 s",
                "not picked #2 at 0.700 s"
            ]
        ),
        "{notes:#?}"
    );
    let (by_window, notes) = onsets(&["{kinematics: ik.mot, grf: grf.mot, window_s: [0.5, 1.0]}"]);
    assert!(close(&by_window, &[0.70]), "{by_window:?}");
    assert!(has(&notes, &["picked: window_s: [0.5, 1]"]), "{notes:#?}");
    let (both, _) =
        onsets(&["{kinematics: ik.mot, grf: grf.mot, stances: [2, 3], window_s: [1.0, 2.0]}"]);
    assert!(close(&both, &[1.30]), "{both:?}");
    // The same pair twice with different picks: each stance once, in the order listed.
    let (two, _) = onsets(&[
        "{kinematics: ik.mot, grf: grf.mot, stances: [3]}",
        "{kinematics: ik.mot, grf: grf.mot, stances: [1]}",
    ]);
    assert!(close(&two, &[1.30, 0.10]), "{two:?}");

    // Picks that cannot be: errors naming the data set, the item and what is wrong.
    for (item, expect) in [
        (
            "{kinematics: ik.mot, grf: grf.mot, stances: [4]}",
            "stances: 4 is not a stance of the file: it has 3",
        ),
        (
            "{kinematics: ik.mot, grf: grf.mot, stances: [0]}",
            "stances are numbered from 1",
        ),
        (
            "{kinematics: ik.mot, grf: grf.mot, stances: []}",
            "stances: [] picks nothing",
        ),
        (
            "{kinematics: ik.mot, grf: grf.mot, window_s: [1.0, 0.5]}",
            "window_s: [1, 0.5] must be",
        ),
        (
            "{kinematics: ik.mot, grf: grf.mot, window_s: [1.6, 2.0]}",
            "no usable stance",
        ),
        (
            "{kinematics: ik.mot, grf: grf.mot, stance: [1]}",
            "unknown field `stance`",
        ),
    ] {
        let e = read_dataset(&model(), &dataset(&dir, &[item.into()])).unwrap_err();
        assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
        let e = e.to_string();
        assert!(
            e.contains("dataset.yaml") && e.contains(expect),
            "{item}: {e}"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn two_file_pairs_and_a_left_foot_mapping_pool() {
    let dir = temp("pool");
    write(&dir, "a_ik.mot", &kin_text(100.0, 0.0, 1.6));
    write(
        &dir,
        "a_grf.mot",
        &grf_text(
            1000.0,
            0.0,
            1.6,
            &[(0.10, 0.35), (0.70, 0.95)],
            &[(0.40, 0.65), (1.00, 1.25)],
            &[],
        ),
    );
    write(&dir, "b_ik.mot", &kin_text(100.0, 0.0, 1.0));
    write(
        &dir,
        "b_grf.mot",
        &grf_text(1000.0, 0.0, 1.0, &[(0.20, 0.45)], &[], &[]),
    );
    let left = root().join("data/mappings/opensim_left.yaml");
    let ds = dataset(
        &dir,
        &[
            "{kinematics: a_ik.mot, grf: a_grf.mot}".into(),
            format!(
                "{{kinematics: a_ik.mot, grf: a_grf.mot, mapping: {}}}",
                left.display()
            ),
            "{kinematics: b_ik.mot, grf: b_grf.mot}".into(),
        ],
    );
    let (file, mapping, trials) = read_dataset(&model(), &ds).unwrap();
    assert_eq!(mapping.name, "opensim_right", "the data set's own mapping");
    let hs: Vec<f64> = trials.iter().map(|t| t.heel_strike).collect();
    let expect = [0.10, 0.70, 0.40, 1.00, 0.20];
    assert_eq!(hs.len(), 5, "{hs:?}");
    for (h, e) in hs.iter().zip(expect) {
        assert!((h - e).abs() < 1e-9, "{hs:?}");
    }
    assert!(
        trials[2].label.ends_with("@ 0.400 s (opensim_left)"),
        "{}",
        trials[2].label
    );
    assert!(!trials[0].label.contains("opensim"), "{}", trials[0].label);
    assert!(
        has(
            &file.import_notes,
            &[
                "a_grf.mot",
                "mapping 'opensim_left', left foot",
                "used #1 at 0.400 s, #2 at 1.000 s"
            ]
        ),
        "{:#?}",
        file.import_notes
    );
    // The left trials read the left columns: knee from knee_angle_l, vertical force from
    // L_ground_force_vy, medio-lateral force mirrored (model x = -OpenSim Z).
    let m = model();
    let names = kin_names();
    let col = |n: &str| names.iter().position(|c| c == n).unwrap();
    let knee = m.coordinate_index("knee_extension").unwrap();
    let t = &trials[2];
    assert!((t.q0[knee] - q(col("knee_angle_l"), 0.40)).abs() < 1e-9);
    assert!((trials[0].q0[knee] - q(col("knee_angle_r"), 0.10)).abs() < 1e-9);
    let z = stance::trials::MEASURED
        .iter()
        .position(|v| *v == "grf_z")
        .unwrap();
    let x = stance::trials::MEASURED
        .iter()
        .position(|v| *v == "grf_x")
        .unwrap();
    let at = 0.40 + 0.1;
    let f = fz(at, &[(0.40, 0.65)], &[]);
    assert!(
        (t.values[z][99] - f).abs() < 1e-3,
        "{} vs {f}",
        t.values[z][99]
    );
    assert!(
        (t.values[x][99] - 0.03 * f).abs() < 1e-3,
        "{}",
        t.values[x][99]
    );
    // And they pool into one target with a between-trial SD over five stances.
    let target = stance::trials::Target::new(trials).unwrap();
    assert_eq!(target.trials.len(), 5);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn ik_at_120_hz_with_grf_at_960_hz_and_other_rates() {
    let m = model();
    let right = Mapping::read(&root().join("data/mappings/opensim_right.yaml")).unwrap();
    let hip = m.coordinate_index("hip_flexion").unwrap();
    let names = kin_names();
    let k_hip = names.iter().position(|c| c == "hip_flexion_r").unwrap();
    for (ik_hz, grf_hz) in [
        (120.0, 960.0),
        (100.0, 1000.0),
        (200.0, 2000.0),
        (120.0, 1000.0),
    ] {
        let kin = Table::parse(&kin_text(ik_hz, 0.0, 1.0), "ik.mot").unwrap();
        let grf = Table::parse(
            &grf_text(
                grf_hz,
                0.0,
                1.0,
                &[(0.1003, 0.36), (0.5517, 0.81)],
                &[],
                &[],
            ),
            "grf.mot",
        )
        .unwrap();
        let trials = read_trials(&m, &kin, &grf, &right).unwrap();
        assert_eq!(trials.len(), 2, "{ik_hz}/{grf_hz}");
        for (t, on) in trials.iter().zip([0.1003, 0.5517]) {
            // Heel strike is the first GRF sample at or after the onset, whatever the rate.
            let first = (on * grf_hz - 1e-6).ceil() / grf_hz;
            assert!(
                (t.heel_strike - first).abs() < 1e-7,
                "{ik_hz}/{grf_hz}: {} vs {first}",
                t.heel_strike
            );
            // Coordinates interpolated at heel strike (linear between frames of a
            // quadratic: within (dt/2)^2 * 0.1), speeds a central difference over the
            // IK's own step (exact for a quadratic).
            let dt = 1.0 / ik_hz;
            let hs = t.heel_strike;
            assert!(
                (t.q0[hip] - q(k_hip, hs)).abs() < 0.1 * dt * dt,
                "{ik_hz}: {}",
                t.q0[hip]
            );
            assert!(
                (t.u0[hip] - dq(k_hip, hs)).abs() < 1e-6,
                "{ik_hz}: {} vs {}",
                t.u0[hip],
                dq(k_hip, hs)
            );
        }
    }
}

#[test]
fn zeroed_sub_threshold_grf_with_a_blip_shorter_than_the_minimum_is_not_a_stance() {
    let dir = temp("blip");
    write(&dir, "ik.mot", &kin_text(100.0, 0.0, 1.2));
    // As subject10: zeros below 10 N, a 10-sample blip at 10.4 N 32 ms before a stance,
    // and a 40 ms one (still under the minimum) on its own.
    write(
        &dir,
        "grf.mot",
        &grf_text(
            1000.0,
            0.0,
            1.2,
            &[(0.10, 0.35), (0.742, 0.99)],
            &[],
            &[(0.700, 0.710), (0.50, 0.54)],
        ),
    );
    let grf = Table::read(&dir.join("grf.mot")).unwrap();
    let fzs = grf.column("R_ground_force_vy").unwrap();
    assert!(
        fzs.iter().all(|&f| f == 0.0 || f > 10.0),
        "zeroed below 10 N"
    );
    let found = stance::trials::find_stances(grf.time(), fzs);
    assert_eq!(found.stances.len(), 2, "{found:?}");
    assert_eq!(found.blips.len(), 2, "{found:?}");
    let ds = dataset(
        &dir,
        &["{kinematics: ik.mot, grf: grf.mot, stances: [2]}".into()],
    );
    let (file, _, trials) = read_dataset(&model(), &ds).unwrap();
    // Stance 2 is the one at 0.742 s: blips are not counted.
    assert_eq!(trials.len(), 1);
    assert!((trials[0].heel_strike - 0.742).abs() < 1e-9);
    let notes = &file.import_notes;
    assert!(
        has(notes, &["grf.mot: 0.700 s: 10 sample(s) over 10 N (10 ms, peak 10.40 N): a blip shorter than 50 ms, not a stance"]),
        "{notes:#?}"
    );
    assert!(
        has(notes, &["0.500 s: 40 sample(s)", "(40 ms,", "a blip"]),
        "{notes:#?}"
    );
    // Threshold and minimum duration are recorded.
    assert!(
        has(
            notes,
            &[
                "stance detection",
                "above 10 N",
                "sooner than 50 ms after onset is a blip"
            ]
        ),
        "{notes:#?}"
    );
    // A file of blips only: no heel strike, and says so.
    write(
        &dir,
        "grf_blips.mot",
        &grf_text(1000.0, 0.0, 1.2, &[], &[], &[(0.700, 0.710)]),
    );
    let ds = dataset(&dir, &["{kinematics: ik.mot, grf: grf_blips.mot}".into()]);
    let e = read_dataset(&model(), &ds).unwrap_err().to_string();
    assert!(
        e.contains("grf_blips.mot: no heel strike") && e.contains("1 blip(s)"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_stale_header_row_count_is_accepted_with_a_note() {
    let grf = fixture("stale_header_grf.mot");
    let t = Table::read(&grf).unwrap();
    assert_eq!(t.rows(), 51);
    assert_eq!(t.notes.len(), 1, "{:?}", t.notes);
    assert!(
        t.notes[0].contains(
            "stale_header_grf.mot: the header says datarows 3921, but the file holds 51 data rows"
        ),
        "{}",
        t.notes[0]
    );
    let dir = temp("stale");
    let ds = dataset(
        &dir,
        &[format!(
            "{{kinematics: {}, grf: {}}}",
            fixture("ik_100hz.mot").display(),
            grf.display()
        )],
    );
    let (file, _, trials) = read_dataset(&model(), &ds).unwrap();
    assert_eq!(trials.len(), 1);
    assert!((trials[0].heel_strike - 0.05).abs() < 1e-9);
    assert!(
        has(
            &file.import_notes,
            &[
                "datarows 3921",
                "51 data rows",
                "the header's count ignored"
            ]
        ),
        "{:#?}",
        file.import_notes
    );
    // The matching IK header gives no note.
    assert!(Table::read(&fixture("ik_100hz.mot"))
        .unwrap()
        .notes
        .is_empty());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_file_cut_mid_row_is_refused_naming_file_and_line() {
    let cut = fixture("cut_mid_row_grf.mot");
    let e = Table::read(&cut).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("cut_mid_row_grf.mot:11: 2 values, but 4 columns are named, in the last row: the file is cut mid-row"),
        "{e}"
    );
    let dir = temp("cut");
    let ds = dataset(
        &dir,
        &[format!(
            "{{kinematics: {}, grf: {}}}",
            fixture("ik_100hz.mot").display(),
            cut.display()
        )],
    );
    let e = read_dataset(&model(), &ds).unwrap_err().to_string();
    assert!(
        e.contains("cut_mid_row_grf.mot:11:") && e.contains("cut mid-row"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// The real files: skipped with a reason outside CI when absent; a failure when `CI` is set.
fn hamner() -> Option<PathBuf> {
    let dir = root().join("../shared/data/hamner2013_running");
    if dir.join("subject01/grf.mot").exists() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI is set but the real data are not at {}",
        dir.display()
    );
    eprintln!(
        "skipping: the Hamner & Delp (2013) files are not at {}",
        dir.display()
    );
    None
}

#[test]
fn the_four_real_subjects_import_with_at_least_two_right_stances() {
    let Some(_) = hamner() else { return };
    let m = model();
    let data = root().join("data/hamner2013");
    // (data set, right-foot stances used, right stances skipped, left-foot stances used)
    for (file, right, skipped, left) in [
        ("dataset_both_feet.yaml", 3, 0, 3),
        ("subject04_both_feet.yaml", 2, 1, 3),
        ("subject08_both_feet.yaml", 2, 1, 3),
        ("subject10_both_feet.yaml", 3, 1, 4),
    ] {
        let (ds, _, trials) = read_dataset(&m, &data.join(file)).unwrap();
        let notes = ds.import_notes.join("\n");
        let is_left = |r: &&stance::trials::StanceRecord| r.mapping.contains("left");
        let used = |l: bool| {
            ds.stances
                .iter()
                .filter(|r| is_left(r) == l && r.picked && r.skipped.is_none())
                .count()
        };
        assert_eq!(used(false), right, "{file}: right\n{notes}");
        assert_eq!(used(true), left, "{file}: left\n{notes}");
        let right_skipped = ds
            .stances
            .iter()
            .filter(|r| !is_left(r) && r.skipped.is_some())
            .count();
        assert_eq!(right_skipped, skipped, "{file}\n{notes}");
        assert_eq!(trials.len(), right + left);
        stance::trials::Target::new(trials).unwrap();
    }
    // subject08's full-rate grf.mot (stale datarows 5151) is accepted; its first stance
    // starts 7 ms before the first IK frame and is skipped with a note.
    let (ds, _, _) = read_dataset(&m, &data.join("subject08_both_feet.yaml")).unwrap();
    let notes = &ds.import_notes;
    let stale = notes
        .iter()
        .filter(|n| n.contains("subject08/grf.mot: the header says datarows 5151"))
        .count();
    assert_eq!(
        stale, 1,
        "noted once though two pairs read the file: {notes:#?}"
    );
    assert!(
        has(
            notes,
            &[
                "subject08/grf.mot: stance #1 at 0.383 s skipped",
                "7.0 ms before the first kinematics frame"
            ]
        ),
        "{notes:#?}"
    );
    // subject10's blip is noted, not a stance.
    let (ds, _, _) = read_dataset(&m, &data.join("subject10_both_feet.yaml")).unwrap();
    assert!(
        has(
            &ds.import_notes,
            &[
                "subject10/grf.mot: 3.798 s: 10 sample(s) over 10 N",
                "a blip"
            ]
        ),
        "{:#?}",
        ds.import_notes
    );
}

#[test]
fn the_documented_hamner_data_set_keeps_its_three_trials() {
    let Some(_) = hamner() else { return };
    let m = model();
    let (ds, _, trials) = read_dataset(&m, &root().join("data/hamner2013/dataset.yaml")).unwrap();
    let hs: Vec<f64> = trials.iter().map(|t| t.heel_strike).collect();
    assert_eq!(hs.len(), 3);
    for (h, e) in hs.iter().zip([0.550, 1.144, 1.778]) {
        assert!((h - e).abs() < 1e-9, "{hs:?}");
    }
    assert!(
        has(
            &ds.import_notes,
            &["grf.mot: the header says datarows 3921, but the file holds 1854 data rows"]
        ),
        "{:#?}",
        ds.import_notes
    );
}

/// Collects the notes a run prints.
#[derive(Default)]
struct Collect(std::sync::Mutex<Vec<String>>);

impl stance::monitor::Monitor for Collect {
    fn note(&self, line: &str) {
        self.0.lock().unwrap().push(line.to_string());
    }
}

#[test]
fn a_fit_prints_and_records_the_import_notes() {
    let dir = temp("fit");
    let syn = root().join("data/synthetic_sidestep");
    let items: Vec<String> = (1..=3)
        .map(|i| {
            format!(
                "{{kinematics: {0}/trial0{i}_ik.mot, grf: {0}/trial0{i}_grf.mot, stances: [1], window_s: [0.0, 1.0]}}",
                syn.display()
            )
        })
        .collect();
    let ds = dataset(&dir, &items);
    let opts = stance::fit::FitOptions {
        method: "cmaes".into(),
        max_evaluations: 40,
        checkpoint_every: 1000,
        ..stance::fit::FitOptions::new(root().join("model/mclean2003.yaml"), ds, dir.join("fit"))
    };
    let monitor = Collect::default();
    let fit_json = stance::fit::run(&opts, &monitor).unwrap();
    let printed = monitor.0.lock().unwrap().clone();
    assert!(
        has(
            &printed,
            &["  import: stance detection", "above 10 N", "50 ms"]
        ),
        "{printed:#?}"
    );
    assert!(
        has(
            &printed,
            &[
                "  import: ",
                "trial02_grf.mot",
                "picked: stances: [1], window_s: [0, 1]",
                "used #1"
            ]
        ),
        "{printed:#?}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fit_json).unwrap()).unwrap();
    let notes: Vec<String> = v["import_notes"]
        .as_array()
        .expect("fit.json has import_notes")
        .iter()
        .map(|n| n.as_str().unwrap().to_string())
        .collect();
    assert_eq!(notes.len(), 4, "{notes:#?}");
    assert!(notes[0].starts_with("stance detection"), "{notes:#?}");
    let _ = std::fs::remove_dir_all(dir);
}
