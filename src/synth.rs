//! A SYNTHETIC sidestep data set made by stance itself, in the formats of
//! real data (OpenSim IK and GRF `.mot`), with the truth kept beside it.
//!
//! Each trial simulates the reference model from the bundled heel-strike state with
//! trial-to-trial Gaussian perturbations of the initial state, under the bundled (true)
//! controls, then adds measurement noise. The files start 20 ms before contact (ballistic
//! flight, zero force) so that heel strike is found in them as in real data.

use crate::bundled;
use crate::io::{read_controls, read_heelstrike, write_atomic};
use crate::rng::SampleRng;
use crate::trials::Mapping;
use stance_generated::mclean2003::Folded;
use stance_model::{AxisKind, Model};
use stance_runtime::simulate::{Simulator, Trajectory};
use std::fmt::Write as _;
use std::path::Path;

/// Trial-to-trial SDs of the heel-strike state and the measurement noise.
#[derive(Debug, Clone, Copy)]
pub struct Variability {
    /// deg, every skeletal angle.
    pub angle_deg: f64,
    /// deg/s, every skeletal angular speed.
    pub angular_speed_deg_s: f64,
    /// m/s, the pelvis translation speeds.
    pub linear_speed_m_s: f64,
    /// Measurement noise: deg on angles, m on translations, N on forces.
    pub noise_angle_deg: f64,
    pub noise_length_m: f64,
    pub noise_force_n: f64,
}

impl Variability {
    /// A one-line YAML mapping of the fields, units in the names.
    pub fn yaml(&self) -> String {
        format!(
            "{{angle_deg: {}, angular_speed_deg_s: {}, linear_speed_m_s: {}, noise_angle_deg: {}, noise_length_m: {}, noise_force_n: {}}}",
            self.angle_deg,
            self.angular_speed_deg_s,
            self.linear_speed_m_s,
            self.noise_angle_deg,
            self.noise_length_m,
            self.noise_force_n
        )
    }
}

pub const VARIABILITY: Variability = Variability {
    angle_deg: 2.0,
    angular_speed_deg_s: 20.0,
    linear_speed_m_s: 0.10,
    noise_angle_deg: 0.3,
    noise_length_m: 0.001,
    noise_force_n: 5.0,
};

/// Samples per second of the written force files.
const RATE_HZ: f64 = 1000.0;
/// Samples per second of the written kinematics, as motion capture gives them (and as the
/// real data's IK): finite-difference speeds over 10 ms keep marker noise from swamping them.
const IK_RATE_HZ: f64 = 100.0;
/// Flight written before contact, s.
const LEAD_S: f64 = 0.020;
/// Time of contact in the files, s.
const CONTACT_T: f64 = 0.5;
/// Simulated stance, s: more than 200 ms so that 200 ms follow the detected heel strike.
const SIMULATED_S: f64 = 0.23;

/// A normal deviate of SD `sd`.
fn gaussian(rng: &mut SampleRng, sd: f64) -> f64 {
    sd * rng.normal()
}

/// Writes `trials` synthetic trials, their truth, a data-set file and a README into `out`.
pub fn run(out: &Path, trials: usize, seed: u64) -> crate::Result<()> {
    if trials < 2 {
        return Err(crate::Error::Config(
            "--trials must be at least 2 (the fit needs a between-trial SD)".into(),
        ));
    }
    let model = Model::load(bundled::model())?;
    let heel = read_heelstrike(&bundled::sidestep_heelstrike(), &model)?;
    let controls = read_controls(&bundled::sidestep_controls(), &model)?;
    let mapping = Mapping::read(&bundled::root().join("data/mappings/opensim_right.yaml"))?;
    let mut cfg = controls.run_config(&model);
    cfg.duration = SIMULATED_S;
    std::fs::create_dir_all(out).map_err(|e| crate::Error::io(out, "cannot create", e))?;
    let v = VARIABILITY;
    let mut sim = Simulator::new(&model, &Folded);
    let mut traj = Trajectory::default();
    let mut truth = format!("# SYNTHETIC data made by `stance synth --seed {seed} --trials {trials}`: the truth behind it.\n# Controls and wobbling values: data/sidestep/controls.yaml (copied below).\nseed: {seed}\nvariability: {}\ntrials:\n", v.yaml());
    let mut dataset = format!("# SYNTHETIC sidestep data set made by stance (not measured). See README.md.\ndescription: SYNTHETIC 45-degree sidestep, right support foot, {trials} trials made by stance synth (seed {seed})\nsynthetic: true\nmapping: ../mappings/opensim_right.yaml\ntrials:\n");
    for k in 0..trials {
        // One stream per trial, from (seed, trial index) alone: stance's own generator, so
        // that the data set reproduces whatever the version of rand.
        let mut rng = SampleRng::for_sample(seed, k as u64);
        let (mut q0, mut u0) = (heel.q.clone(), heel.u.clone());
        for (i, c) in model.coordinates.iter().enumerate() {
            if model.wobbling.iter().any(|w| w.coordinates.contains(&i)) {
                continue;
            }
            match c.kind {
                AxisKind::Revolute => {
                    q0[i] += gaussian(&mut rng, v.angle_deg.to_radians());
                    u0[i] += gaussian(&mut rng, v.angular_speed_deg_s.to_radians());
                }
                AxisKind::Prismatic => u0[i] += gaussian(&mut rng, v.linear_speed_m_s),
            }
        }
        sim.run(&cfg, &q0, &u0, &mut traj)
            .and_then(|()| crate::simulation::check_penetration(&model, &traj, false))
            .map_err(|e| format!("synthetic trial {}: {e}", k + 1))?;
        let start = sim.state()[..model.nq()].to_vec();
        let name = format!("trial{:02}", k + 1);
        let (ik, grf) = trial_files(&model, &mapping, &traj, &start, &u0, &mut rng, &name, seed);
        write_atomic(&out.join(format!("{name}_ik.mot")), &ik)?;
        write_atomic(&out.join(format!("{name}_grf.mot")), &grf)?;
        let deg = |x: &[f64]| {
            x.iter()
                .zip(&model.coordinates)
                .map(|(v, c)| {
                    if c.kind == AxisKind::Revolute {
                        v.to_degrees()
                    } else {
                        *v
                    }
                })
                .map(|v| format!("{v:.6}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(
            truth,
            "  - name: {name}\n    q0_deg_m: [{}]\n    u0_deg_m_per_s: [{}]",
            deg(&start),
            deg(&u0)
        );
        let _ = writeln!(
            dataset,
            "  - {{kinematics: {name}_ik.mot, grf: {name}_grf.mot}}"
        );
    }
    truth.push_str(&format!(
        "coordinates: [{}]\ncontrols_file: |\n",
        model
            .coordinates
            .iter()
            .map(|c| c.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let controls_path = bundled::sidestep_controls();
    let controls_text = std::fs::read_to_string(&controls_path)
        .map_err(|e| crate::Error::io(&controls_path, "cannot read", e))?;
    for line in controls_text.lines() {
        let _ = writeln!(truth, "  {line}");
    }
    write_atomic(&out.join("truth.yaml"), &truth)?;
    write_atomic(&out.join("dataset.yaml"), &dataset)?;
    write_atomic(&out.join("README.md"), readme(trials, seed))?;
    Ok(())
}

/// OpenSim IK and GRF `.mot` texts of one simulated trial, with noise.
#[allow(clippy::too_many_arguments)]
fn trial_files(
    model: &Model,
    mapping: &Mapping,
    traj: &Trajectory,
    q_start: &[f64],
    u0: &[f64],
    rng: &mut SampleRng,
    name: &str,
    seed: u64,
) -> (String, String) {
    let nq = model.nq();
    let v = VARIABILITY;
    let kin_cols: Vec<(usize, &str, f64, bool)> = mapping
        .coordinates
        .iter()
        .filter_map(|(coord, c)| {
            let i = model.coordinate_index(coord)?;
            Some((
                i,
                c.column.as_str(),
                c.sign,
                model.coordinates[i].kind == AxisKind::Revolute,
            ))
        })
        .collect();
    let lead = (LEAD_S * RATE_HZ).round() as usize;
    let rows = lead + traj.len();
    let ik_every = (RATE_HZ / IK_RATE_HZ).round() as usize;
    let ik_rows = (0..rows).filter(|r| r % ik_every == 0).count();
    let header = |kind: &str, ncol: usize, degrees: bool, rows: usize| {
        format!(
            "{name} {kind} SYNTHETIC (made by stance synth, seed {seed}; not measured)\nversion=1\nnRows={rows}\nnColumns={ncol}\ninDegrees={}\nSYNTHETIC data: simulated by the stance reference model with added noise.\nendheader\n",
            if degrees { "yes" } else { "no" }
        )
    };
    let mut ik = header("inverse kinematics", kin_cols.len() + 1, true, ik_rows);
    ik.push_str("time");
    for (_, col, _, _) in &kin_cols {
        ik.push('\t');
        ik.push_str(col);
    }
    ik.push('\n');
    let grf_axes: Vec<(&str, f64, usize)> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, a)| (mapping.grf[*a].column.as_str(), mapping.grf[*a].sign, k))
        .collect();
    let mut grf = header("ground reaction force", 1 + grf_axes.len(), false, rows);
    grf.push_str("time");
    for (col, _, _) in &grf_axes {
        grf.push('\t');
        grf.push_str(col);
    }
    grf.push('\n');
    for r in 0..rows {
        let t_sim = (r as f64 - lead as f64) / RATE_HZ;
        let _ = write!(grf, "{:.4}", CONTACT_T + t_sim);
        let sample = r.checked_sub(lead);
        let ik_row = r % ik_every == 0;
        if ik_row {
            let _ = write!(ik, "{:.4}", CONTACT_T + t_sim);
        }
        for &(i, _, sign, angle) in kin_cols.iter().filter(|_| ik_row) {
            let q = match sample {
                Some(s) => traj.q[nq * s + i],
                None => q_start[i] + u0[i] * t_sim,
            };
            let (value, noise) = if angle {
                (q.to_degrees(), v.noise_angle_deg)
            } else {
                (q, v.noise_length_m)
            };
            let _ = write!(ik, "\t{:.6}", sign * value + gaussian(rng, noise));
        }
        let fz_true = sample.map_or(0.0, |s| traj.grf[3 * s + 2]);
        for &(_, sign, k) in &grf_axes {
            // A force plate reads zero below its threshold, as in the real data.
            let f = match sample {
                Some(s) if fz_true >= 10.0 => traj.grf[3 * s + k] + gaussian(rng, v.noise_force_n),
                _ => 0.0,
            };
            let _ = write!(grf, "\t{:.4}", sign * f);
        }
        if ik_row {
            ik.push('\n');
        }
        grf.push('\n');
    }
    (ik, grf)
}

fn readme(trials: usize, seed: u64) -> String {
    format!(
        "# SYNTHETIC sidestep data (made by stance, not measured)\n\n\
         No public 45-degree sidestep data set with ground reaction forces is available to us, so\n\
         this one was made by `stance synth --seed {seed} --trials {trials}`: the reference model\n\
         (model/mclean2003.yaml) simulated for 230 ms from the bundled heel-strike state\n\
         (data/sidestep/heelstrike.yaml) with trial-to-trial Gaussian perturbations (SD {} deg on\n\
         every skeletal angle, {} deg/s on angular speeds, {} m/s on pelvis speeds), under the\n\
         bundled controls (data/sidestep/controls.yaml: the truth the fit should recover), then\n\
         measurement noise (SD {} deg, {} m, {} N) added. Files are OpenSim `.mot` (kinematics at\n\
         100 Hz, forces at 1000 Hz, like the real running data) in\n\
         OpenSim's frame (X forward, Y up, Z right), mapped by data/mappings/opensim_right.yaml;\n\
         each starts 20 ms before contact. `truth.yaml` holds the seed, the variability, each\n\
         trial's true initial state and the true controls. Every report made from these files\n\
         says SYNTHETIC.\n\n\
         `dataset.yaml` may set `speed_filter_hz: 12` (Hz, optional) to low-pass the kinematics with a\n\
         zero-lag Butterworth (2nd order, forward and backward, cutoff corrected as Winter 2009 does)\n\
         before the central differences that give each trial's heel-strike speeds; coordinates and the\n\
         fitted curves are never filtered. Left out (as here), the speeds are differences of the data as\n\
         read, as in the paper; `stance fit`, `validate` and `montecarlo --speed-filter-hz HZ` override it.\n",
        VARIABILITY.angle_deg,
        VARIABILITY.angular_speed_deg_s,
        VARIABILITY.linear_speed_m_s,
        VARIABILITY.noise_angle_deg,
        VARIABILITY.noise_length_m,
        VARIABILITY.noise_force_n
    )
}
