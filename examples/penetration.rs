//! How deep the contact points of a fit's simulations go below the floor: the fitted
//! simulation from the trials' mean heel strike, each trial's prediction from its own heel
//! strike, and N Monte Carlo samples drawn as `stance montecarlo` draws them (seed 1,
//! SD x 1). Measured to choose `stance::simulation::PHYSICAL_PENETRATION_M`.
//!
//!   cargo run --release --example penetration -- MODEL DATASET FIT_JSON [N]

use stance::fit::problem::Problem;
use stance::fit::run::{fitted_free, fitted_parameters};
use stance::montecarlo::Sampler;
use stance::simulation::Engine;
use stance::trials::{read_dataset_with, Target};
use stance_model::Model;
use stance_runtime::simulate::Trajectory;
use stance_runtime::Dynamics;
use std::path::PathBuf;

/// Deepest penetration (m, positive below the floor) of a trajectory, its time and point.
fn deepest<D: Dynamics>(model: &Model, d: &D, traj: &Trajectory) -> (f64, f64, String) {
    let (nq, nc) = (model.nq(), model.contact_points.len());
    let mut ws = d.workspace();
    let (mut pos, mut vel) = (vec![0.0; 3 * nc], vec![0.0; 3 * nc]);
    let mut best = (f64::NEG_INFINITY, 0.0, String::new());
    for k in 0..traj.len() {
        let (q, u) = (&traj.q[nq * k..nq * (k + 1)], &traj.u[nq * k..nq * (k + 1)]);
        d.contact_points(&mut ws, q, u, &mut pos, &mut vel);
        for (i, p) in pos.chunks(3).enumerate() {
            if -p[2] > best.0 {
                best = (-p[2], traj.time[k], model.contact_points[i].name.clone());
            }
        }
    }
    best
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        return Err("usage: penetration MODEL DATASET FIT_JSON [N]".into());
    }
    let (model_path, dataset, fit) = (
        PathBuf::from(&args[0]),
        PathBuf::from(&args[1]),
        PathBuf::from(&args[2]),
    );
    let n: u64 = args
        .get(3)
        .map_or(Ok(0), |s| s.parse())
        .map_err(|e| format!("N: {e}"))?;
    let model = stance::load_model(&model_path).map_err(String::from)?;
    let engine = Engine::for_model(&model);
    let x = fitted_parameters(&fit).map_err(String::from)?;
    let free = fitted_free(&fit).map_err(String::from)?;
    let (ds, _, trials) = read_dataset_with(&model, &dataset, None).map_err(String::from)?;
    let mut target = Target::new(trials)?;
    target.leave_out_locked(&model, &ds.locked);
    target.grf_filter = ds.grf_filter;
    let problem = Problem::new(&model, &engine, &target, ds.run_config(&model)).free(&free);
    let s = &problem.scenario;
    // The model whose contact law the fit freed (the engine's kinematics are the same).
    let mut sim = s.simulator();
    let mut traj = Trajectory::default();
    let mm = s
        .layout
        .model_with(&model, &x)
        .unwrap_or_else(|| model.clone());
    let sole: Vec<String> = mm
        .contacts
        .iter()
        .map(|c| format!("k {:.0} b {:.0}", c.stiffness, c.damping))
        .collect();
    println!(
        "{}: model {} (contacts {})",
        fit.display(),
        model_path.display(),
        sole.join(", ")
    );
    match s.simulate(&mut sim, &x, &problem.q0, &problem.u0, &mut traj) {
        Ok(()) => {
            let (d, t, p) = deepest(&model, &engine, &traj);
            println!(
                "  fitted (mean heel strike): deepest {:.1} mm at {:.0} ms ({p})",
                d * 1e3,
                t * 1e3
            );
        }
        Err(e) => println!("  fitted (mean heel strike): FAILED: {e}"),
    }
    // The fastest heel-strike speeds of the trials: linear (m/s) and angular (deg/s).
    let (mut lin, mut ang) = ((0.0f64, String::new()), (0.0f64, String::new()));
    for tr in &target.trials {
        for (k, (c, v)) in model.coordinates.iter().zip(&tr.u0).enumerate() {
            if model.wobbling.iter().any(|w| w.coordinates.contains(&k)) {
                continue;
            }
            let (best, v) = match c.kind {
                stance_model::AxisKind::Prismatic => (&mut lin, v.abs()),
                _ => (&mut ang, v.abs().to_degrees()),
            };
            if v > best.0 {
                *best = (v, c.name.clone());
            }
        }
    }
    println!(
        "  fastest heel-strike speeds of the trials: {:.2} m/s ({}), {:.0} deg/s ({})",
        lin.0, lin.1, ang.0, ang.1
    );
    let mut worst = (f64::NEG_INFINITY, String::new());
    for tr in &target.trials {
        match s.simulate(&mut sim, &x, &tr.q0, &tr.u0, &mut traj) {
            Ok(()) => {
                let (d, t, p) = deepest(&model, &engine, &traj);
                if d > worst.0 {
                    worst = (d, format!("{} at {:.0} ms ({p})", tr.label, t * 1e3));
                }
            }
            Err(e) => println!("  prediction {}: FAILED: {e}", tr.label),
        }
    }
    println!(
        "  predictions of {} trials: deepest {:.1} mm, {}",
        target.trials.len(),
        worst.0 * 1e3,
        worst.1
    );
    if n == 0 {
        return Ok(());
    }
    let sampler = Sampler::new(&model, &problem.q0, &problem.u0, &target.trials)?;
    use rayon::prelude::*;
    let results: Vec<Result<(f64, f64, String), String>> = (0..n)
        .into_par_iter()
        .map_init(
            || (s.simulator(), Trajectory::default(), vec![], vec![], vec![]),
            |(sim, traj, delta, q, u), i| {
                sampler.draw(1, i, 1.0, delta);
                sampler.state(delta, q, u);
                s.simulate(sim, &x, q, u, traj)
                    .map_err(|e| e.to_string())
                    .map(|()| deepest(&model, &engine, traj))
            },
        )
        .collect();
    let mut depths: Vec<f64> = results.iter().flatten().map(|r| r.0).collect();
    depths.sort_by(f64::total_cmp);
    let failed: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    let q = |p: f64| depths[((depths.len() - 1) as f64 * p).round() as usize] * 1e3;
    let (i_max, max) = results
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().ok().map(|r| (i, r)))
        .max_by(|a, b| a.1 .0.total_cmp(&b.1 .0))
        .ok_or("no sample simulated")?;
    println!(
        "  Monte Carlo {n} samples (seed 1): median {:.1} mm, 99 % {:.1} mm, max {:.1} mm (sample {i_max}, {:.0} ms, {}); deeper than 30/40/46.4/60 mm: {}/{}/{}/{}; failed {}",
        q(0.5),
        q(0.99),
        max.0 * 1e3,
        max.1 * 1e3,
        max.2,
        depths.iter().filter(|d| **d > 0.030).count(),
        depths.iter().filter(|d| **d > 0.040).count(),
        depths.iter().filter(|d| **d > 0.0464).count(),
        depths.iter().filter(|d| **d > 0.060).count(),
        failed.len()
    );
    for f in failed.iter().take(3) {
        println!("    failed: {f}");
    }
    Ok(())
}
