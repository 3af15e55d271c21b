//! `stance dynamics`: one state in, mass matrix, bias, accelerations and reaction loads out, as JSON.

use crate::load_model as load;
use serde_json::{json, Map, Value};
use stance_generated::Engine;
use stance_model::Model;
use stance_runtime::{Dynamics, GenericDynamics};
use std::path::Path;

/// Generalized coordinates, speeds, forces and segment wrenches of one state.
struct State {
    q: Vec<f64>,
    u: Vec<f64>,
    tau: Vec<f64>,
    wrenches: Vec<f64>,
}

/// A vector given either as an array in state order or as an object keyed by name.
fn vector(
    file: &str,
    key: &str,
    value: Option<&Value>,
    names: &[&str],
) -> Result<Vec<f64>, String> {
    let n = names.len();
    let number = |v: &Value, what: &str| -> Result<f64, String> {
        let x = v
            .as_f64()
            .ok_or_else(|| format!("{file}: '{key}' {what} is not a number"))?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(format!("{file}: '{key}' {what} is not finite"))
        }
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
                .map(|(i, v)| number(v, &format!("entry {i}")))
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
                out[i] = number(v, &format!("'{name}'"))?;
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
    let v: Value = serde_json::from_str(&text)
        .map_err(|e| format!("{file}:{}: not valid JSON: {e}", e.line()))?;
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
            )?;
            wrenches[6 * s..6 * s + 6].copy_from_slice(&six);
        }
    }
    Ok(State {
        q: vector(&file, "q", obj.get("q"), &coords)?,
        u: vector(&file, "u", obj.get("u"), &coords)?,
        tau: vector(&file, "tau", obj.get("tau"), &coords)?,
        wrenches,
    })
}

fn evaluate<D: Dynamics>(d: &D, model: &Model, s: &State, engine: &str) -> Value {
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
    out.insert("mass_matrix".into(), json!(m.chunks(n).collect::<Vec<_>>()));
    out.insert("bias".into(), json!(bias));
    out.insert("accelerations".into(), json!(qdd));
    out.insert("reaction_loads".into(), json!(reactions));
    out.insert(
        "energy_J".into(),
        json!({"kinetic": kinetic, "potential": potential}),
    );
    Value::Object(out)
}

pub fn run(model_path: &Path, state_path: &Path, engine: &str) -> Result<(), String> {
    let model = load(model_path)?;
    let state = read_state(state_path, &model)?;
    let value = match engine {
        "generic" => evaluate(
            &GenericDynamics::new(model.clone()),
            &model,
            &state,
            "generic",
        ),
        "generated" => {
            let engine = Engine::for_model(&model);
            if let Some(note) = engine.note() {
                return Err(format!(
                    "{note}: put its file in model/ and rebuild, or use --engine generic"
                ));
            }
            evaluate(&engine, &model, &state, "generated")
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
