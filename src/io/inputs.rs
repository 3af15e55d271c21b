//! The input files of `stance simulate`: a heel-strike state and the controls, both YAML.
//!
//! Heel-strike file (`data/sidestep/heelstrike.yaml` is the bundled example):
//!
//! ```yaml
//! coordinates_deg_m:        # every skeletal coordinate: angles in deg, translations in m
//!   hip_flexion: 40.0
//!   ...
//! speeds_deg_m_per_s:       # every skeletal coordinate: deg/s and m/s
//!   hip_flexion: -150.0
//!   ...
//! ```
//!
//! Wobbling-mass coordinates may be named and are ignored: the simulator starts every
//! wobbling mass at rest at zero spring force. The vertical root translation is given but
//! reset so that the lowest contact point touches the floor.
//!
//! Controls file (`data/sidestep/controls.yaml`):
//!
//! ```yaml
//! node_times_ms: [0, 50, 100, 150, 200]
//! stimulation:              # every control group: 5 values in 0..1
//!   vasti: [0.3, 0.4, 0.4, 0.3, 0.2]
//!   ...
//! wobbling:                 # optional per wobbling mass; missing ones keep the model's values
//!   pelvis_wobble:
//!     stiffness_N_per_m: [40000, 40000, 40000]   # along the host's x, y, z
//!     damping_N_s_per_m: [800, 800, 800]
//! ```
//!
//! Every error names the file, the line where one is known, what is wrong and what to do.

use serde::Deserialize;
use stance_model::{AxisKind, Model};
use stance_runtime::config::{Controls, RunConfig, NODE_TIMES};
use std::collections::BTreeMap;
use std::path::Path;

/// Heel-strike coordinates and speeds in the model's state order, SI units (rad, m,
/// rad/s, m/s). Wobbling entries are zero.
#[derive(Debug, Clone, PartialEq)]
pub struct HeelStrike {
    pub q: Vec<f64>,
    pub u: Vec<f64>,
}

/// Stimulations (per group, at the node times) and wobbling-mass spring values of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlsFile {
    pub controls: Controls,
    /// Per wobbling mass (the model's order): stiffness (N/m) and damping (N s/m) per axis.
    pub wobbling: Vec<([f64; 3], [f64; 3])>,
}

impl ControlsFile {
    /// A 200 ms run with outputs every 1 ms (see [`RunConfig::new`]) with these controls.
    pub fn run_config(&self, model: &Model) -> RunConfig {
        let mut cfg = RunConfig::new(model, 0.0);
        cfg.controls = self.controls.clone();
        cfg.wobbling = self.wobbling.clone();
        cfg
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HeelStrikeYaml {
    coordinates_deg_m: BTreeMap<String, f64>,
    speeds_deg_m_per_s: BTreeMap<String, f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControlsYaml {
    node_times_ms: Vec<f64>,
    stimulation: BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    wobbling: BTreeMap<String, WobblingYaml>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct WobblingYaml {
    stiffness_N_per_m: Vec<f64>,
    damping_N_s_per_m: Vec<f64>,
}

fn read(path: &Path) -> Result<(String, String), String> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| {
        format!("{file}: cannot read: {e} (give an existing file, or leave the option out for the bundled default)")
    })?;
    Ok((file, text))
}

fn parse<T: for<'de> Deserialize<'de>>(file: &str, text: &str, what: &str) -> Result<T, String> {
    serde_yaml::from_str(text).map_err(|e| {
        let line = e
            .location()
            .map(|l| format!(":{}", l.line()))
            .unwrap_or_default();
        format!("{file}{line}: not a valid {what}: {e}")
    })
}

/// Whether `line` defines the YAML mapping key `key` (plain or double-quoted).
fn defines(line: &str, key: &str) -> bool {
    let t = line.trim_start();
    let t = t.strip_prefix("- ").unwrap_or(t);
    let rest = t
        .strip_prefix('"')
        .and_then(|r| r.strip_prefix(key)?.strip_prefix('"'))
        .or_else(|| t.strip_prefix(key));
    matches!(rest, Some(r) if r.trim_start().starts_with(':'))
}

/// `file:line` of the line that defines the last of `keys`, each key searched from the
/// line of the one before (a path into the document), or just `file` if not found.
fn at(file: &str, text: &str, keys: &[&str]) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let mut from = 0;
    for key in keys {
        match (from..lines.len()).find(|&i| defines(lines[i], key)) {
            Some(i) => from = i,
            None => return file.to_string(),
        }
    }
    format!("{file}:{}", from + 1)
}

fn is_wobbling(model: &Model, c: usize) -> bool {
    model.wobbling.iter().any(|w| w.coordinates.contains(&c))
}

/// The skeletal coordinates (every coordinate that is not a wobbling-mass translation).
fn skeletal(model: &Model) -> Vec<usize> {
    (0..model.nq())
        .filter(|&c| !is_wobbling(model, c))
        .collect()
}

fn vector(
    model: &Model,
    file: &str,
    text: &str,
    key: &str,
    values: &BTreeMap<String, f64>,
) -> Result<Vec<f64>, String> {
    let mut out = vec![0.0; model.nq()];
    for (name, &x) in values {
        let c = model
            .coordinates
            .iter()
            .position(|c| &c.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = skeletal(model)
                    .into_iter()
                    .map(|c| model.coordinates[c].name.as_str())
                    .collect();
                format!(
                    "{}: '{key}' names the coordinate '{name}', which model '{}' does not have; use one of: {}",
                    at(file, text, &[key, name]),
                    model.name,
                    names.join(", ")
                )
            })?;
        if !x.is_finite() {
            return Err(format!(
                "{}: '{key}.{name}' is {x}; give a finite number",
                at(file, text, &[key, name])
            ));
        }
        if is_wobbling(model, c) {
            continue;
        }
        out[c] = match model.coordinates[c].kind {
            AxisKind::Revolute => x.to_radians(),
            AxisKind::Prismatic => x,
        };
    }
    let missing: Vec<&str> = skeletal(model)
        .into_iter()
        .filter(|&c| !values.contains_key(&model.coordinates[c].name))
        .map(|c| model.coordinates[c].name.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "{}: '{key}' lacks {}; give every skeletal coordinate a value (0 if unsure)",
            at(file, text, &[key]),
            missing.join(", ")
        ));
    }
    Ok(out)
}

/// Reads a heel-strike file for `model`: degrees and m (per second) in, SI out.
pub fn read_heelstrike(path: &Path, model: &Model) -> crate::Result<HeelStrike> {
    heelstrike_text(path, model).map_err(crate::Error::Input)
}

/// [`read_heelstrike`] with the message as text.
fn heelstrike_text(path: &Path, model: &Model) -> Result<HeelStrike, String> {
    let (file, text) = read(path)?;
    let y: HeelStrikeYaml = parse(
        &file,
        &text,
        "heel-strike file (expected the keys coordinates_deg_m and speeds_deg_m_per_s)",
    )?;
    Ok(HeelStrike {
        q: vector(
            model,
            &file,
            &text,
            "coordinates_deg_m",
            &y.coordinates_deg_m,
        )?,
        u: vector(
            model,
            &file,
            &text,
            "speeds_deg_m_per_s",
            &y.speeds_deg_m_per_s,
        )?,
    })
}

fn three(file: &str, text: &str, mass: &str, key: &str, v: &[f64]) -> Result<[f64; 3], String> {
    let what = format!("wobbling mass '{mass}'");
    let here = at(file, text, &["wobbling", mass, key]);
    let a: [f64; 3] = v.try_into().map_err(|_| {
        format!(
            "{}: {what} '{key}' has {} values; give 3 (along the host segment's x, y, z)",
            here,
            v.len()
        )
    })?;
    if let Some(x) = a.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(format!(
            "{}: {what} '{key}' holds {x}; give finite values >= 0",
            here
        ));
    }
    Ok(a)
}

/// Reads a controls file for `model`.
pub fn read_controls(path: &Path, model: &Model) -> crate::Result<ControlsFile> {
    controls_text(path, model).map_err(crate::Error::Input)
}

/// [`read_controls`] with the message as text.
fn controls_text(path: &Path, model: &Model) -> Result<ControlsFile, String> {
    let (file, text) = read(path)?;
    let y: ControlsYaml = parse(
        &file,
        &text,
        "controls file (expected the keys node_times_ms, stimulation and optionally wobbling)",
    )?;
    let expected: Vec<f64> = NODE_TIMES.iter().map(|t| t * 1000.0).collect();
    let nodes = expected
        .iter()
        .map(|t| format!("{t}"))
        .collect::<Vec<_>>()
        .join(", ");
    if y.node_times_ms.len() != expected.len()
        || y.node_times_ms
            .iter()
            .zip(&expected)
            .any(|(a, b)| (a - b).abs() > 1e-9)
    {
        return Err(format!(
            "{}: node_times_ms is {:?}; the simulator's stimulation nodes are fixed: write [{nodes}]",
            at(&file, &text, &["node_times_ms"]),
            y.node_times_ms
        ));
    }
    let mut values = vec![None; model.groups.len()];
    for (name, v) in &y.stimulation {
        let g = model.groups.iter().position(|g| g == name).ok_or_else(|| {
            format!(
                "{}: unknown control group '{name}'; use one of the groups of model '{}': {}",
                at(&file, &text, &["stimulation", name]),
                model.name,
                model.groups.join(", ")
            )
        })?;
        let v: [f64; 5] = v.as_slice().try_into().map_err(|_| {
            format!(
                "{}: control group '{name}' has {} stimulation values; give 5, at {nodes} ms",
                at(&file, &text, &["stimulation", name]),
                v.len()
            )
        })?;
        for (x, t) in v.iter().zip(&expected) {
            if !(0.0..=1.0).contains(x) {
                return Err(format!(
                    "{}: control group '{name}' has stimulation {x} at {t} ms; a stimulation is a fraction of maximal (0 = none, 1 = maximal): give a value in 0..1",
                    at(&file, &text, &["stimulation", name])
                ));
            }
        }
        values[g] = Some(v);
    }
    let missing: Vec<&str> = model
        .groups
        .iter()
        .zip(&values)
        .filter(|(_, v)| v.is_none())
        .map(|(g, _)| g.as_str())
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "{}: 'stimulation' lacks the control groups {}; give each 5 values in 0..1",
            at(&file, &text, &["stimulation"]),
            missing.join(", ")
        ));
    }
    let mut wobbling: Vec<([f64; 3], [f64; 3])> = model
        .wobbling
        .iter()
        .map(|w| (w.stiffness, w.damping))
        .collect();
    for (name, w) in &y.wobbling {
        let i = model
            .wobbling
            .iter()
            .position(|m| &model.segments[m.segment].name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = model
                    .wobbling
                    .iter()
                    .map(|m| model.segments[m.segment].name.as_str())
                    .collect();
                format!(
                    "{}: unknown wobbling mass '{name}'; use one of the wobbling masses of model '{}': {}",
                    at(&file, &text, &["wobbling", name]),
                    model.name,
                    names.join(", ")
                )
            })?;
        wobbling[i] = (
            three(
                &file,
                &text,
                name,
                "stiffness_N_per_m",
                &w.stiffness_N_per_m,
            )?,
            three(
                &file,
                &text,
                name,
                "damping_N_s_per_m",
                &w.damping_N_s_per_m,
            )?,
        );
    }
    Ok(ControlsFile {
        controls: Controls {
            values: values.into_iter().flatten().collect(),
        },
        wobbling,
    })
}
