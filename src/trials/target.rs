//! Measured trials to a fitting target: stance detection, 1 ms resampling, initial states,
//! ensemble mean and between-trial SD of the paper's 12 measured variables.

use super::filter::SpeedFilter;
use crate::io::table::{interpolate, Table};
use serde::Deserialize;
use stance_model::{AxisKind, Model};
use stance_runtime::config::RunConfig;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

/// The paper's 12 measured variables: ground reaction force on the model's axes (N),
/// then 9 coordinates (rad).
pub const MEASURED: [&str; 12] = [
    "grf_x",
    "grf_y",
    "grf_z",
    "pelvis_somersault",
    "pelvis_tilt",
    "pelvis_twist",
    "hip_flexion",
    "hip_adduction",
    "hip_internal_rotation",
    "knee_extension",
    "ankle_dorsiflexion",
    "subtalar_inversion",
];

/// Samples per trial: 1 ms to 200 ms after heel strike.
pub const SAMPLES: usize = 200;
/// s between samples.
pub const SAMPLE_DT: f64 = 0.001;
/// Heel strike: first sample with vertical GRF above this, N.
pub const HEEL_STRIKE_N: f64 = 10.0;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Column {
    pub column: String,
    /// +1 or -1.
    pub sign: f64,
}

/// Which data column is which model variable, with its sign (see data/mappings/).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    pub name: String,
    /// "right" or "left" (documentation; the columns say which).
    pub foot: String,
    /// Model coordinate name to data column.
    pub coordinates: BTreeMap<String, Column>,
    /// Model axis x, y, z to GRF column.
    pub grf: BTreeMap<String, Column>,
    /// Added to the forward (model y) pelvis speed, m/s: a treadmill's belt speed.
    #[serde(default)]
    pub forward_speed: f64,
}

impl Mapping {
    pub fn read(path: &Path) -> Result<Mapping, String> {
        let file = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
        let m: Mapping = serde_yaml::from_str(&text)
            .map_err(|e| format!("{file}:{}: {e}", e.location().map_or(0, |l| l.line())))?;
        for (name, c) in m.coordinates.iter().chain(&m.grf) {
            if c.sign != 1.0 && c.sign != -1.0 {
                return Err(format!(
                    "{file}: '{name}': sign must be 1 or -1, not {}",
                    c.sign
                ));
            }
        }
        for axis in ["x", "y", "z"] {
            if !m.grf.contains_key(axis) {
                return Err(format!(
                    "{file}: grf has no '{axis}' column; give x, y and z"
                ));
            }
        }
        Ok(m)
    }
}

/// One stance phase resampled in model units.
#[derive(Debug, Clone)]
pub struct Trial {
    /// File and heel-strike time, for reports.
    pub label: String,
    /// s, in the data files' time.
    pub heel_strike: f64,
    /// Per measured variable ([`MEASURED`] order), [`SAMPLES`] values; NaN where unmapped.
    pub values: Vec<Vec<f64>>,
    /// Heel-strike coordinates and speeds, model order and units (unmapped ones 0).
    pub q0: Vec<f64>,
    pub u0: Vec<f64>,
}

/// Gaps in the vertical force shorter than this belong to the stance around them (a heel
/// that bounces, or noise around the threshold), s.
pub const STANCE_GAP_S: f64 = 0.020;

/// Stance phases of a vertical-force series: (onset index, end index). Onset is the first
/// sample above the threshold after one at or below it; the end is the first later sample
/// below it that is not followed by force again within [`STANCE_GAP_S`] (or the last sample).
pub fn stance_phases(time: &[f64], fz: &[f64]) -> Vec<(usize, usize)> {
    let mut out = vec![];
    let mut k = 1;
    while k < fz.len() {
        if fz[k] > HEEL_STRIKE_N && fz[k - 1] <= HEEL_STRIKE_N {
            let mut e = k;
            loop {
                let Some(below) = (e..fz.len()).find(|&j| fz[j] < HEEL_STRIKE_N) else {
                    e = fz.len() - 1;
                    break;
                };
                match (below..fz.len())
                    .take_while(|&j| time[j] - time[below] < STANCE_GAP_S)
                    .find(|&j| fz[j] > HEEL_STRIKE_N)
                {
                    Some(again) => e = again,
                    None => {
                        e = below;
                        break;
                    }
                }
            }
            out.push((k, e));
            k = e;
            continue;
        }
        k += 1;
    }
    out
}

fn mapped<'a>(table: &'a Table, c: &Column, what: &str) -> Result<(usize, &'a [f64]), String> {
    let k = table
        .names
        .iter()
        .position(|n| *n == c.column)
        .ok_or_else(|| {
            format!(
                "{}: no column '{}' for {what} (the mapping names it; columns: {})",
                table.file,
                c.column,
                table.names.join(", ")
            )
        })?;
    Ok((k, &table.columns[k]))
}

/// Every complete stance phase of `grf` as a trial, with kinematics from `kin`; initial
/// speeds from the kinematics as read (no filtering).
pub fn read_trials(
    model: &Model,
    kin: &Table,
    grf: &Table,
    mapping: &Mapping,
) -> crate::Result<Vec<Trial>> {
    read_trials_with(model, kin, grf, mapping, None)
}

/// The columns of `coords` ((coordinate, column, scale)) that the initial speeds are
/// differenced from: as read, or low-passed by `filter` (which needs even sampling).
fn speed_columns<'a>(
    kin: &'a Table,
    coords: &[(usize, usize, f64)],
    filter: Option<&SpeedFilter>,
) -> Result<Vec<Cow<'a, [f64]>>, String> {
    let Some(f) = filter else {
        return Ok(coords
            .iter()
            .map(|c| Cow::from(&kin.columns[c.1][..]))
            .collect());
    };
    let t = kin.time();
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    let (lo, hi) = t
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold((f64::MAX, 0.0f64), |(lo, hi), d| (lo.min(d), hi.max(d)));
    if hi - lo > 0.01 * dt {
        return Err(format!(
            "{}: time steps from {lo} to {hi} s; {} {} needs evenly sampled kinematics: resample them, or leave the filter out",
            kin.file, f.source, f.cutoff_hz
        ));
    }
    coords
        .iter()
        .map(|c| {
            f.apply(&kin.columns[c.1], 1.0 / dt, &kin.file)
                .map(Cow::from)
        })
        .collect()
}

/// [`read_trials`] with the kinematics behind the initial speeds (only) low-passed by
/// `speed_filter`; coordinates and target values stay as read.
pub fn read_trials_with(
    model: &Model,
    kin: &Table,
    grf: &Table,
    mapping: &Mapping,
    speed_filter: Option<&SpeedFilter>,
) -> crate::Result<Vec<Trial>> {
    trials_text(model, kin, grf, mapping, speed_filter).map_err(crate::Error::Input)
}

fn trials_text(
    model: &Model,
    kin: &Table,
    grf: &Table,
    mapping: &Mapping,
    speed_filter: Option<&SpeedFilter>,
) -> Result<Vec<Trial>, String> {
    let axis = |a: &str| mapping.grf.get(a).expect("checked on read");
    let (_, fz_raw) = mapped(grf, axis("z"), "grf z")?;
    let fz: Vec<f64> = fz_raw.iter().map(|v| v * axis("z").sign).collect();
    let phases = stance_phases(grf.time(), &fz);
    if phases.is_empty() {
        return Err(format!(
            "{}: no heel strike (vertical GRF never rises above {HEEL_STRIKE_N} N from below it)",
            grf.file
        ));
    }
    let mut coords = vec![];
    for (name, c) in &mapping.coordinates {
        let i = model.coordinate_index(name).ok_or_else(|| {
            format!(
                "mapping '{}': '{name}' is not a coordinate of model '{}'",
                mapping.name, model.name
            )
        })?;
        let (k, _) = mapped(kin, c, name)?;
        let scale = match (model.coordinates[i].kind, kin.in_degrees) {
            (AxisKind::Revolute, Some(true)) => c.sign * std::f64::consts::PI / 180.0,
            _ => c.sign,
        };
        coords.push((i, k, scale));
    }
    let grf_cols: Vec<(usize, f64)> = ["x", "y", "z"]
        .iter()
        .map(|a| mapped(grf, axis(a), a).map(|(k, _)| (k, axis(a).sign)))
        .collect::<Result<_, _>>()?;
    let kin_dt = kin.time()[1] - kin.time()[0];
    let speed_cols = speed_columns(kin, &coords, speed_filter)?;
    let forward = model.coordinate_index("pelvis_ty");
    let mut trials = vec![];
    for (onset, end) in phases {
        let hs = grf.time()[onset];
        let duration = grf.time()[end] - hs;
        if duration < SAMPLES as f64 * SAMPLE_DT - 1e-9 {
            return Err(format!(
                "{}: the stance at t = {hs:.3} s lasts {:.0} ms; the fit needs 200 ms of stance",
                grf.file,
                duration * 1e3
            ));
        }
        let (t0, t1) = (kin.time()[0], kin.time()[kin.rows() - 1]);
        if hs < t0 - 1e-9 || hs + 0.2 > t1 + 1e-9 {
            return Err(format!("{}: kinematics span {t0:.3}-{t1:.3} s does not cover the stance at {hs:.3} s (+200 ms)", kin.file));
        }
        let mut values = vec![vec![f64::NAN; SAMPLES]; MEASURED.len()];
        for (j, &(k, sign)) in grf_cols.iter().enumerate() {
            for (s, v) in values[j].iter_mut().enumerate() {
                *v = sign * grf.interpolate(k, hs + (s + 1) as f64 * SAMPLE_DT);
            }
        }
        let mut q0 = vec![0.0; model.nq()];
        let mut u0 = vec![0.0; model.nq()];
        for (&(i, k, scale), speed_col) in coords.iter().zip(&speed_cols) {
            let at = |t: f64| scale * kin.interpolate(k, t);
            let speed_at = |t: f64| scale * interpolate(kin.time(), speed_col, t);
            q0[i] = at(hs);
            // Central difference over the data's own sample interval, one-sided where
            // heel strike is the first kinematic sample; of the data as read unless a
            // speed filter is given.
            let back = if hs - kin_dt >= t0 - 1e-9 {
                kin_dt
            } else {
                0.0
            };
            u0[i] = (speed_at(hs + kin_dt) - speed_at(hs - back)) / (kin_dt + back);
            if let Some(j) = MEASURED
                .iter()
                .position(|m| *m == model.coordinates[i].name)
            {
                for (s, v) in values[j].iter_mut().enumerate() {
                    *v = at(hs + (s + 1) as f64 * SAMPLE_DT);
                }
            }
        }
        if let Some(f) = forward {
            u0[f] += mapping.forward_speed;
        }
        trials.push(Trial {
            label: format!("{} @ {hs:.3} s", grf.file),
            heel_strike: hs,
            values,
            q0,
            u0,
        });
    }
    Ok(trials)
}

/// Ensemble mean and between-trial SD of the measured variables.
#[derive(Debug, Clone)]
pub struct Target {
    /// Indices into [`MEASURED`] of the variables that enter the cost.
    pub variables: Vec<usize>,
    /// Per measured variable, [`SAMPLES`] values (NaN for unmapped ones).
    pub mean: Vec<Vec<f64>>,
    /// Per measured variable, the between-trial SD per sample.
    pub sd_per_sample: Vec<Vec<f64>>,
    /// Per measured variable, SD_j: the between-trial SD averaged over the samples.
    pub sd: Vec<f64>,
    /// Variables left out of the cost, with the reason.
    pub excluded: Vec<(usize, String)>,
    pub trials: Vec<Trial>,
}

impl Target {
    /// The trials' mean heel-strike coordinates and speeds (`nq` each, model order).
    pub fn mean_heel_strike(&self, nq: usize) -> (Vec<f64>, Vec<f64>) {
        let n = self.trials.len() as f64;
        let mean = |f: fn(&Trial) -> &Vec<f64>| -> Vec<f64> {
            (0..nq)
                .map(|i| self.trials.iter().map(|t| f(t)[i]).sum::<f64>() / n)
                .collect()
        };
        (mean(|t| &t.q0), mean(|t| &t.u0))
    }

    pub fn new(trials: Vec<Trial>) -> crate::Result<Target> {
        Target::from_trials(trials).map_err(crate::Error::Input)
    }

    fn from_trials(trials: Vec<Trial>) -> Result<Target, String> {
        if trials.len() < 2 {
            return Err(format!(
                "{} trial(s): a between-trial SD needs at least 2",
                trials.len()
            ));
        }
        let n = trials.len() as f64;
        let mut mean = vec![vec![0.0; SAMPLES]; MEASURED.len()];
        let mut sd_per_sample = vec![vec![0.0; SAMPLES]; MEASURED.len()];
        let mut sd = vec![0.0; MEASURED.len()];
        let mut variables = vec![];
        let mut excluded = vec![];
        for j in 0..MEASURED.len() {
            for s in 0..SAMPLES {
                let m = trials.iter().map(|t| t.values[j][s]).sum::<f64>() / n;
                let var = trials
                    .iter()
                    .map(|t| (t.values[j][s] - m).powi(2))
                    .sum::<f64>()
                    / (n - 1.0);
                mean[j][s] = m;
                sd_per_sample[j][s] = var.sqrt();
            }
            sd[j] = sd_per_sample[j].iter().sum::<f64>() / SAMPLES as f64;
            let scale = mean[j].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if sd[j].is_nan() {
                excluded.push((j, "not in the data (no mapped column)".into()));
            } else if sd[j] <= 1e-9 * scale.max(1e-12) {
                excluded.push((j, format!("does not vary between trials (SD {:.3e}): a locked coordinate; left out of the cost", sd[j])));
            } else {
                variables.push(j);
            }
        }
        Ok(Target {
            variables,
            mean,
            sd_per_sample,
            sd,
            excluded,
            trials,
        })
    }

    /// The paper's validity limit J < 4 x variables x samples (two SD on average).
    pub fn validity_limit(&self) -> f64 {
        4.0 * (self.variables.len() * SAMPLES) as f64
    }
}

/// A data set file: the mapping and the (kinematics, GRF) file pairs, paths relative to it.
///
/// `speed_filter_hz` (optional, Hz): low-pass the kinematics with a zero-lag Butterworth
/// (2nd order, forward and backward; see [`super::filter::filtfilt`]) before the central
/// differences that give each trial's heel-strike speeds. Coordinates and target values
/// are never filtered. Left out (the default), the speeds are differences of the data as
/// read, as in the paper.
///
/// `lock` (optional): model coordinates that every simulation of this data set holds at
/// the heel-strike value with zero speed ([`RunConfig::locked`]), for joints that the
/// data's own model did not move (OpenSim IK often locks the subtalar joint).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetFile {
    pub description: String,
    /// True for data made by stance itself; every report then says SYNTHETIC.
    #[serde(default)]
    pub synthetic: bool,
    pub mapping: String,
    pub trials: Vec<TrialFiles>,
    /// Low-pass cutoff of the kinematics behind the initial speeds, Hz; None: no filter.
    /// After [`read_dataset_with`], the cutoff used (the override when one was given).
    #[serde(default)]
    pub speed_filter_hz: Option<f64>,
    /// Names of the coordinates to hold locked; after [`read_dataset_with`], in model
    /// order, each once.
    #[serde(default)]
    pub lock: Vec<String>,
    /// `lock` as model coordinate indices, ascending (set by [`read_dataset_with`]).
    #[serde(skip)]
    pub locked: Vec<usize>,
}

impl DatasetFile {
    /// The base run of this data set on `model`: [`RunConfig::new`] with the data set's
    /// locked coordinates.
    pub fn run_config(&self, model: &Model) -> RunConfig {
        RunConfig {
            locked: self.locked.clone(),
            ..RunConfig::new(model, 0.0)
        }
    }

    /// The locked coordinates' names, for reports ("none" when there are none).
    pub fn locked_text(&self) -> String {
        if self.lock.is_empty() {
            "none".into()
        } else {
            self.lock.join(", ")
        }
    }
}

/// Model coordinate indices (ascending) of the names in a data set's `lock` list.
fn resolve_locks(model: &Model, names: &[String], file: &str) -> Result<Vec<usize>, String> {
    let mut locked = vec![];
    for name in names {
        let k = model.coordinate_index(name).ok_or_else(|| {
            let known: Vec<&str> = model.coordinates.iter().map(|c| c.name.as_str()).collect();
            format!(
                "{file}: lock: '{name}' is not a coordinate of model '{}'; use one of: {}",
                model.name,
                known.join(", ")
            )
        })?;
        locked.push(k);
    }
    locked.sort_unstable();
    locked.dedup();
    Ok(locked)
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialFiles {
    pub kinematics: String,
    pub grf: String,
}

/// Reads a data set: every stance of every file pair becomes a trial.
pub fn read_dataset(
    model: &Model,
    path: &Path,
) -> crate::Result<(DatasetFile, Mapping, Vec<Trial>)> {
    read_dataset_with(model, path, None)
}

/// [`read_dataset`] with `speed_filter` (e.g. from a command-line flag) in place of the
/// file's own `speed_filter_hz`; the returned file's `speed_filter_hz` is the cutoff used.
pub fn read_dataset_with(
    model: &Model,
    path: &Path,
    speed_filter: Option<SpeedFilter>,
) -> crate::Result<(DatasetFile, Mapping, Vec<Trial>)> {
    dataset_text(model, path, speed_filter).map_err(crate::Error::Input)
}

fn dataset_text(
    model: &Model,
    path: &Path,
    speed_filter: Option<SpeedFilter>,
) -> Result<(DatasetFile, Mapping, Vec<Trial>), String> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    let mut ds: DatasetFile = serde_yaml::from_str(&text)
        .map_err(|e| format!("{file}:{}: {e}", e.location().map_or(0, |l| l.line())))?;
    let filter = match (speed_filter, ds.speed_filter_hz) {
        (Some(f), _) => Some(f),
        (None, Some(hz)) => Some(SpeedFilter::new(hz, format!("{file}: speed_filter_hz"))?),
        (None, None) => None,
    };
    ds.speed_filter_hz = filter.as_ref().map(|f| f.cutoff_hz);
    ds.locked = resolve_locks(model, &ds.lock, &file)?;
    // One spelling for every record of the run (fit.json, run.json, reports): model order,
    // each name once, so that reordering the file's list changes nothing downstream.
    ds.lock = ds
        .locked
        .iter()
        .map(|&k| model.coordinates[k].name.clone())
        .collect();
    let dir = path.parent().unwrap_or(Path::new("."));
    let mapping = Mapping::read(&dir.join(&ds.mapping))?;
    let mut trials = vec![];
    for pair in &ds.trials {
        let kin = Table::read(&dir.join(&pair.kinematics))?;
        let grf = Table::read(&dir.join(&pair.grf))?;
        trials.extend(read_trials_with(
            model,
            &kin,
            &grf,
            &mapping,
            filter.as_ref(),
        )?);
    }
    Ok((ds, mapping, trials))
}
