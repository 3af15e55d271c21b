//! Bad measured data gives a clear error naming the file and what is wrong.

use stance::io::Table;
use stance::trials::{read_trials, Mapping};
use stance_model::Model;
use std::path::Path;

fn model() -> Model {
    Model::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/model/mclean2003.yaml"
    ))
    .unwrap()
}

fn mapping() -> Mapping {
    Mapping::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("data/mappings/opensim_right.yaml"))
        .unwrap()
}

const KIN_COLS: [&str; 12] = [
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

/// Kinematics over 0..0.4 s at 100 Hz and a GRF with one stance from `on` to `off` s.
fn tables(cols: &[&str], on: f64, off: f64) -> (Table, Table) {
    let mut kin = format!("k\ninDegrees=no\nendheader\ntime\t{}\n", cols.join("\t"));
    for i in 0..=40 {
        let t = i as f64 * 0.01;
        kin.push_str(&format!("{t}"));
        for (k, _) in cols.iter().enumerate() {
            kin.push_str(&format!("\t{}", 0.01 * k as f64 * t));
        }
        kin.push('\n');
    }
    let mut grf =
        "g\nendheader\ntime\tR_ground_force_vx\tR_ground_force_vy\tR_ground_force_vz\n".to_string();
    for i in 0..=400 {
        let t = i as f64 * 0.001;
        let fz = if t >= on && t < off { 700.0 } else { 0.0 };
        grf.push_str(&format!("{t}\t0\t{fz}\t0\n"));
    }
    (
        Table::parse(&kin, "ik.mot").unwrap(),
        Table::parse(&grf, "grf.mot").unwrap(),
    )
}

#[test]
fn a_good_synthetic_pair_imports() {
    let (k, g) = tables(&KIN_COLS, 0.05, 0.30);
    let t = read_trials(&model(), &k, &g, &mapping()).unwrap();
    assert_eq!(t.len(), 1);
    assert!((t[0].heel_strike - 0.05).abs() < 1e-9);
}

#[test]
fn missing_column_names_the_file_and_column() {
    let (k, g) = tables(&KIN_COLS[..11], 0.05, 0.30);
    let e = read_trials(&model(), &k, &g, &mapping()).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("ik.mot") && e.contains("subtalar_angle_r"),
        "{e}"
    );
}

#[test]
fn unknown_coordinate_in_the_mapping_is_named() {
    let (k, g) = tables(&KIN_COLS, 0.05, 0.30);
    let mut m = mapping();
    let c = m.coordinates.remove("knee_extension").unwrap();
    m.coordinates.insert("knee_flexion".into(), c);
    let e = read_trials(&model(), &k, &g, &m).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("'knee_flexion' is not a coordinate"), "{e}");
}

#[test]
fn stance_shorter_than_200_ms_is_an_error() {
    let (k, g) = tables(&KIN_COLS, 0.05, 0.20);
    let e = read_trials(&model(), &k, &g, &mapping()).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.contains("lasts 150 ms") && e.contains("needs 200 ms"),
        "{e}"
    );
}

#[test]
fn no_heel_strike_is_an_error() {
    let (k, g) = tables(&KIN_COLS, 1.0, 2.0);
    let e = read_trials(&model(), &k, &g, &mapping()).unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(e.contains("no heel strike"), "{e}");
}

#[test]
fn non_increasing_time_and_nan_are_errors_with_lines() {
    let e = Table::parse("x\nendheader\ntime\ta\n0\t1\n0.1\t2\n0.1\t3\n", "ik.mot").unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.starts_with("ik.mot:6:") && e.contains("does not increase"),
        "{e}"
    );
    let e = Table::parse("x\nendheader\ntime\ta\n0\t1\n0.1\tnan\n", "ik.mot").unwrap_err();
    assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
    let e = e.to_string();
    assert!(
        e.starts_with("ik.mot:5:") && e.contains("column 'a'"),
        "{e}"
    );
}

#[test]
fn a_bounce_shorter_than_20_ms_stays_in_its_stance() {
    let time: Vec<f64> = (0..=400).map(|i| i as f64 * 0.001).collect();
    let fz: Vec<f64> = time
        .iter()
        .map(|&t| {
            if (0.05..0.06).contains(&t) || (0.065..0.3).contains(&t) {
                700.0
            } else {
                0.0
            }
        })
        .collect();
    let phases = stance::trials::target::stance_phases(&time, &fz);
    assert_eq!(phases.len(), 1, "{phases:?}");
    assert!(
        (time[phases[0].0] - 0.05).abs() < 1e-9 && (time[phases[0].1] - 0.3).abs() < 1e-9,
        "{phases:?}"
    );
}

#[test]
fn a_lock_on_an_unknown_coordinate_names_the_file_and_the_name() {
    let dir = std::env::temp_dir().join(format!("stance-lock-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("dataset.yaml");
    std::fs::write(
        &path,
        "description: d\nmapping: m.yaml\ntrials: []\nlock: [subtalar_inversoin]\n",
    )
    .unwrap();
    let err = stance::trials::read_dataset(&model(), &path).unwrap_err();
    assert!(matches!(err, stance::Error::Input(_)), "{err:?}");
    let err = err.to_string();
    assert!(
        err.contains("dataset.yaml") && err.contains("subtalar_inversoin"),
        "{err}"
    );
    assert!(
        err.contains("subtalar_inversion"),
        "lists the coordinates: {err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// Regression: an OpenSim file whose header lacks `endheader` was read as CSV and reported
/// as "the first column must be 'time'"; now the error says what is missing.
#[test]
fn missing_endheader_is_named() {
    let text = "run500\nversion=1\nnRows=2\nnColumns=2\ninDegrees=yes\ntime\tknee\n0\t1\n0.01\t2\n";
    for file in ["ik.mot", "ik.txt"] {
        let e = Table::parse(text, file).unwrap_err();
        assert!(matches!(e, stance::Error::Input(_)), "{e:?}");
        let e = e.to_string();
        assert!(
            e.starts_with(file) && e.contains("no 'endheader' line"),
            "{e}"
        );
    }
    // A CSV file is still read as one.
    let t = Table::parse("time,knee\n0,1\n0.01,2\n", "ik.csv").unwrap();
    assert_eq!(t.names, ["time", "knee"]);
}
