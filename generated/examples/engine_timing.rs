//! A/B timing of the bundled 200 ms simulation through [`Engine`] against the concrete
//! folded type, alternating in one process:
//!
//!     cargo run --release -p stance-generated --example engine_timing [rounds]
//!
//! The heel-strike state and the stimulation are read from data/sidestep/ by a minimal
//! line parser (the CLI's readers live in the stance package); the wobbling values are the
//! model file's.

use stance_generated::{mclean2003::Folded, Engine};
use stance_model::{AxisKind, Model};
use stance_runtime::config::{Controls, RunConfig};
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::Dynamics;
use std::time::Instant;

/// `key: value` lines under `section:` (values after the colon, comments dropped).
fn section(text: &str, name: &str) -> Vec<(String, String)> {
    let mut inside = false;
    let mut out = vec![];
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("");
        if !line.starts_with(' ') {
            inside = line.trim_end() == format!("{name}:");
            continue;
        }
        if let (true, Some((k, v))) = (inside, line.split_once(':')) {
            out.push((k.trim().to_string(), v.trim().to_string()));
        }
    }
    out
}

fn heel_strike(model: &Model, text: &str, name: &str) -> Vec<f64> {
    let mut v = vec![0.0; model.nq()];
    for (k, x) in section(text, name) {
        let i = model
            .coordinate_index(&k)
            .expect("a coordinate of the model");
        let x: f64 = x.parse().expect("a number");
        v[i] = match model.coordinates[i].kind {
            AxisKind::Revolute => x.to_radians(),
            AxisKind::Prismatic => x,
        };
    }
    v
}

fn time_run<D: Dynamics>(model: &Model, d: &D, cfg: &RunConfig, q: &[f64], u: &[f64]) -> f64 {
    let mut sim = Simulator::new(model, d);
    let mut out = Trajectory::default();
    let start = Instant::now();
    sim.run(cfg, q, u, &mut out)
        .expect("the bundled run succeeds");
    start.elapsed().as_secs_f64() * 1e3
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let rounds: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("rounds: a number"))
        .unwrap_or(30);
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let model = Model::load(format!("{root}/model/mclean2003.yaml")).unwrap();
    let heel = std::fs::read_to_string(format!("{root}/data/sidestep/heelstrike.yaml")).unwrap();
    let (q, u) = (
        heel_strike(&model, &heel, "coordinates_deg_m"),
        heel_strike(&model, &heel, "speeds_deg_m_per_s"),
    );
    let controls = std::fs::read_to_string(format!("{root}/data/sidestep/controls.yaml")).unwrap();
    let stimulation = section(&controls, "stimulation");
    let mut cfg = RunConfig::new(&model, 0.0);
    cfg.controls = Controls {
        values: model
            .groups
            .iter()
            .map(|g| {
                let (_, v) = stimulation
                    .iter()
                    .find(|(k, _)| k == g)
                    .expect("every group");
                let v: Vec<f64> = v
                    .trim_matches(|c| c == '[' || c == ']')
                    .split(',')
                    .map(|x| x.trim().parse().expect("a number"))
                    .collect();
                v.try_into().expect("5 nodes")
            })
            .collect(),
    };
    let engine = Engine::for_model(&model);
    println!("engine: {}", engine.kind());
    let (mut a, mut b) = (vec![], vec![]);
    // One untimed run of each first, then alternate.
    time_run(&model, &Folded, &cfg, &q, &u);
    time_run(&model, &engine, &cfg, &q, &u);
    for _ in 0..rounds {
        a.push(time_run(&model, &Folded, &cfg, &q, &u));
        b.push(time_run(&model, &engine, &cfg, &q, &u));
    }
    let (ma, mb) = (median(a.clone()), median(b.clone()));
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    println!("{rounds} rounds of the 200 ms simulation, alternating:");
    println!("  Folded: median {ma:.2} ms, min {:.2} ms", min(&a));
    println!("  Engine: median {mb:.2} ms, min {:.2} ms", min(&b));
    println!("  Engine/Folded (medians): {:.3}", mb / ma);
}
