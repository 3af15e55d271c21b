//! `stance dynamics`: one state in, mass matrix, bias, accelerations and reaction loads out, as JSON.

use crate::load_model as load;
use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::{json, Map, Value};
use stance_generated::Engine;
use stance_model::{AxisKind, Model};
use stance_runtime::{Dynamics, GenericDynamics};
use std::path::Path;

/// Generalized coordinates, speeds, forces and segment wrenches of one state.
struct State {
    q: Vec<f64>,
    u: Vec<f64>,
    tau: Vec<f64>,
    wrenches: Vec<f64>,
}

/// The largest magnitude of a state's numbers, per kind: generous, but small enough that
/// squares and products of them stay far from overflow.
const MAX_ANGLE_RAD: f64 = 1_000.0;
const MAX_TRANSLATION_M: f64 = 100.0;
const MAX_SPEED: f64 = 10_000.0;
const MAX_FORCE: f64 = 1e7;

/// A JSON value read with every object's keys checked for duplicates (serde_json's
/// `Value` keeps the last of two equal keys without a word).
struct Unique(Value);

impl<'de> Deserialize<'de> for Unique {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(UniqueVisitor).map(Unique)
    }
}

struct UniqueVisitor;

impl<'de> Visitor<'de> for UniqueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.into()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        Unique::deserialize(d).map(|u| u.0)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = vec![];
        while let Some(Unique(v)) = seq.next_element()? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                return Err(de::Error::custom(format!(
                    "duplicate key '{key}' (a key may appear once in an object)"
                )));
            }
            let Unique(v) = map.next_value()?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

/// A vector given either as an array in state order or as an object keyed by name.
/// `limits[i]` is (the largest magnitude, its unit) of entry `i`.
fn vector(
    file: &str,
    key: &str,
    value: Option<&Value>,
    names: &[&str],
    limits: &[(f64, &str)],
) -> Result<Vec<f64>, String> {
    let n = names.len();
    let number = |v: &Value, i: usize, what: &str| -> Result<f64, String> {
        let x = v
            .as_f64()
            .ok_or_else(|| format!("{file}: '{key}' {what} is not a number"))?;
        if !x.is_finite() {
            return Err(format!("{file}: '{key}' {what} is not finite"));
        }
        let (max, unit) = limits[i];
        if x.abs() > max {
            return Err(format!(
                "{file}: '{key}' {what} is {x:e} {unit}, outside the range -{max:e}..={max:e} {unit} a state may have"
            ));
        }
        Ok(x)
    };
    match value {
        None | Some(Value::Null) => Ok(vec![0.0; n]),
        Some(Value::Array(a)) => {
            if a.len() != n {
                return Err(format!(
                    "{file}: '{key}' has {} entries, the model has {n} ({})",
                    a.len(),
                    names.join(", ")
                ));
            }
            a.iter()
                .enumerate()
                .map(|(i, v)| number(v, i, &format!("entry {i} ('{}')", names[i])))
                .collect()
        }
        Some(Value::Object(o)) => {
            let mut out = vec![0.0; n];
            for (name, v) in o {
                let i = names.iter().position(|x| x == name).ok_or_else(|| {
                    format!(
                        "{file}: '{key}' names '{name}', which the model does not have (it has {})",
                        names.join(", ")
                    )
                })?;
                out[i] = number(v, i, &format!("'{name}'"))?;
            }
            Ok(out)
        }
        Some(_) => Err(format!(
            "{file}: '{key}' must be an array or an object of numbers"
        )),
    }
}

fn read_state(path: &Path, model: &Model) -> Result<State, String> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    let Unique(v) = serde_json::from_str(&text).map_err(|e| {
        if e.is_data() {
            format!("{file}:{}: {e}", e.line())
        } else {
            format!("{file}:{}: not valid JSON: {e}", e.line())
        }
    })?;
    let obj = v
        .as_object()
        .ok_or_else(|| format!("{file}: expected an object with q, u, tau"))?;
    for key in obj.keys() {
        if !["q", "u", "tau", "wrenches"].contains(&key.as_str()) {
            return Err(format!(
                "{file}: unknown key '{key}' (expected q, u, tau, wrenches)"
            ));
        }
    }
    let coords: Vec<&str> = model.coordinates.iter().map(|c| c.name.as_str()).collect();
    let angle_or_length = |c: &stance_model::Coordinate| match c.kind {
        AxisKind::Revolute => (MAX_ANGLE_RAD, "rad"),
        AxisKind::Prismatic => (MAX_TRANSLATION_M, "m"),
    };
    let q_limits: Vec<_> = model.coordinates.iter().map(angle_or_length).collect();
    let speed = |c: &stance_model::Coordinate| match c.kind {
        AxisKind::Revolute => (MAX_SPEED, "rad/s"),
        AxisKind::Prismatic => (MAX_SPEED, "m/s"),
    };
    let u_limits: Vec<_> = model.coordinates.iter().map(speed).collect();
    let force = |c: &stance_model::Coordinate| match c.kind {
        AxisKind::Revolute => (MAX_FORCE, "N m"),
        AxisKind::Prismatic => (MAX_FORCE, "N"),
    };
    let tau_limits: Vec<_> = model.coordinates.iter().map(force).collect();
    let mut wrenches = vec![0.0; 6 * model.segments.len()];
    if let Some(w) = obj.get("wrenches") {
        let w = w.as_object().ok_or_else(|| {
            format!("{file}: 'wrenches' must map segment names to [fx, fy, fz, mx, my, mz]")
        })?;
        for (seg, value) in w {
            let s = model.segment_index(seg).ok_or_else(|| {
                format!("{file}: wrench on '{seg}', which is not a segment of the model")
            })?;
            let six = vector(
                &file,
                &format!("wrenches.{seg}"),
                Some(value),
                &["fx", "fy", "fz", "mx", "my", "mz"],
                &[(MAX_FORCE, "N"); 3]
                    .into_iter()
                    .chain([(MAX_FORCE, "N m"); 3])
                    .collect::<Vec<_>>(),
            )?;
            wrenches[6 * s..6 * s + 6].copy_from_slice(&six);
        }
    }
    Ok(State {
        q: vector(&file, "q", obj.get("q"), &coords, &q_limits)?,
        u: vector(&file, "u", obj.get("u"), &coords, &u_limits)?,
        tau: vector(&file, "tau", obj.get("tau"), &coords, &tau_limits)?,
        wrenches,
    })
}

/// The first entry of a result that is not finite, named: `what[name] = NaN`.
fn first_not_finite(what: &str, values: &[f64], name: impl Fn(usize) -> String) -> Option<String> {
    values
        .iter()
        .position(|v| !v.is_finite())
        .map(|i| format!("{what}[{}] = {}", name(i), values[i]))
}

fn evaluate<D: Dynamics>(
    d: &D,
    model: &Model,
    s: &State,
    engine: &str,
    state_file: &str,
) -> Result<Value, String> {
    let n = model.nq();
    let mut ws = d.workspace();
    let mut m = vec![0.0; n * n];
    d.mass_matrix(&mut ws, &s.q, &mut m);
    let mut bias = vec![0.0; n];
    d.bias(&mut ws, &s.q, &s.u, &mut bias);
    let mut qdd = vec![0.0; n];
    d.forward_dynamics(&mut ws, &s.q, &s.u, &s.tau, &s.wrenches, &mut qdd);
    let mut loads = vec![0.0; 6 * model.segments.len()];
    d.reaction_loads(&mut ws, &s.q, &s.u, &qdd, &s.wrenches, &mut loads);
    let (kinetic, potential) = d.energy(&mut ws, &s.q, &s.u);
    // JSON has no NaN or infinity (serde_json writes null): refuse such a result.
    let coord = |i: usize| model.coordinates[i].name.clone();
    let component = ["fx", "fy", "fz", "mx", "my", "mz"];
    let bad = first_not_finite("mass_matrix", &m, |i| {
        format!("{}, {}", coord(i / n.max(1)), coord(i % n.max(1)))
    })
    .or_else(|| first_not_finite("bias", &bias, coord))
    .or_else(|| first_not_finite("accelerations", &qdd, coord))
    .or_else(|| {
        first_not_finite("reaction_loads", &loads, |i| {
            format!("{}.{}", model.joints[i / 6].name, component[i % 6])
        })
    })
    .or_else(|| {
        first_not_finite("energy_J", &[kinetic, potential], |i| {
            ["kinetic", "potential"][i].to_string()
        })
    });
    if let Some(bad) = bad {
        return Err(format!(
            "{state_file}: the dynamics of model '{}' at this state are not finite ({bad}): \
             the state or the model's numbers are beyond what a double can hold, or the mass \
             matrix is singular",
            model.name
        ));
    }
    let reactions: Vec<Value> = model
        .segments
        .iter()
        .enumerate()
        .map(|(i, seg)| json!({"joint": model.joints[i].name, "segment": seg.name, "force_N": &loads[6 * i..6 * i + 3], "moment_Nm": &loads[6 * i + 3..6 * i + 6]}))
        .collect();
    let mut out = Map::new();
    out.insert("model".into(), json!(model.name));
    out.insert("engine".into(), json!(engine));
    out.insert("conventions".into(), json!({
        "equations": "M(q) qdd + bias(q, u) = tau + Q_ext(wrenches)",
        "units": "SI: rad, m, rad/s, m/s, N m, N",
        "reaction_loads": "force and moment that each joint transmits from its parent onto its child segment, in the child segment's frame at the joint centre",
        "wrenches": "per segment: force and moment about the segment origin, in the segment frame"
    }));
    out.insert(
        "coordinates".into(),
        json!(model
            .coordinates
            .iter()
            .map(|c| json!({"name": c.name, "positive": c.positive}))
            .collect::<Vec<_>>()),
    );
    out.insert("q".into(), json!(s.q));
    out.insert("u".into(), json!(s.u));
    out.insert("tau".into(), json!(s.tau));
    // `n.max(1)`: a model with no coordinates has an empty mass matrix.
    out.insert(
        "mass_matrix".into(),
        json!(m.chunks(n.max(1)).collect::<Vec<_>>()),
    );
    out.insert("bias".into(), json!(bias));
    out.insert("accelerations".into(), json!(qdd));
    out.insert("reaction_loads".into(), json!(reactions));
    out.insert(
        "energy_J".into(),
        json!({"kinetic": kinetic, "potential": potential}),
    );
    Ok(Value::Object(out))
}

pub fn run(model_path: &Path, state_path: &Path, engine: &str) -> Result<(), String> {
    let model = load(model_path)?;
    let state = read_state(state_path, &model)?;
    let state_file = state_path.display().to_string();
    let value = match engine {
        "generic" => evaluate(
            &GenericDynamics::new(model.clone()),
            &model,
            &state,
            "generic",
            &state_file,
        )?,
        "generated" => {
            let engine = Engine::for_model(&model);
            if let Some(note) = engine.note() {
                return Err(format!(
                    "{note}: put its file in model/ and rebuild, or use --engine generic"
                ));
            }
            evaluate(&engine, &model, &state, "generated", &state_file)?
        }
        other => {
            return Err(format!(
                "unknown engine '{other}': use generic or generated"
            ))
        }
    };
    println!(
        "{}",
        serde_json::to_string_pretty(&value).expect("JSON values serialise")
    );
    Ok(())
}
