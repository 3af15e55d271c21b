//! Accuracy and cost of the integration methods on the Monte Carlo's own perturbed heel
//! strikes: the bundled sidestep's controls (the synthetic data's truth) and the
//! perturbations `stance montecarlo` draws from the synthetic data set's trials.
//!
//! Criterion (issue 12): the peak vertical GRF and the peaks of |anterior drawer force|,
//! |varus/valgus moment| and |internal/external rotation moment| within 0.1 % of a
//! Dormand-Prince reference at relative 1e-10 for at least 147 of 150 heel strikes, and
//! within 0.5 % for all.
//!
//! `cargo test --release --test integrator_accuracy -- --ignored --nocapture` runs the
//! 150 (`ACCURACY_SAMPLES` to change) and prints the table; the normal suite runs 6.

use stance::fit::Problem;
use stance::io::read_controls;
use stance::montecarlo::Sampler;
use stance::simulation::Layout;
use stance::trials::{read_dataset, Target};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::config::{Method, RunConfig};
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::Tolerances;
use std::path::Path;
use std::time::Instant;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Peak vertical GRF (N) and peaks of |anterior drawer| (N), |varus/valgus| and
/// |internal/external rotation| (N m) at the knee.
fn peaks(out: &Trajectory) -> [f64; 4] {
    let peak = |k: usize| {
        out.knee
            .chunks(6)
            .map(|c| c[k].abs())
            .fold(0.0f64, f64::max)
    };
    [
        out.grf.chunks(3).map(|c| c[2]).fold(0.0f64, f64::max),
        peak(1),
        peak(4),
        peak(5),
    ]
}

fn worst_deviation(p: &[f64; 4], reference: &[f64; 4]) -> f64 {
    (0..4)
        .map(|i| (p[i] - reference[i]).abs() / reference[i].abs())
        .fold(0.0, f64::max)
}

/// The base run configuration and the perturbed heel strikes (q, u) of samples
/// 0..n of seed 1, as `stance montecarlo` draws them.
/// A heel-strike state: coordinates and speeds.
type State = (Vec<f64>, Vec<f64>);

fn cases(model: &Model, n: usize) -> (RunConfig, Vec<State>) {
    let root = Path::new(ROOT);
    let (dataset, _, trials) =
        read_dataset(model, &root.join("data/synthetic_sidestep/dataset.yaml")).unwrap();
    let target = Target::new(trials).unwrap();
    let controls = read_controls(&root.join("data/sidestep/controls.yaml"), model)
        .unwrap()
        .run_config(model);
    let x = Layout::new(model).extract(&controls);
    let problem = Problem::new(model, &Folded, &target, dataset.run_config(model));
    let cfg = problem.scenario.config(&x);
    let sampler = Sampler::new(model, &problem.q0, &problem.u0, &target.trials).unwrap();
    let mut delta = vec![];
    let states = (0..n as u64)
        .map(|i| {
            sampler.draw(1, i, 1.0, &mut delta);
            let (mut q, mut u) = (vec![], vec![]);
            sampler.state(&delta, &mut q, &mut u);
            (q, u)
        })
        .collect();
    (cfg, states)
}

fn with(cfg: &RunConfig, method: Method, tol: Option<(f64, f64)>) -> RunConfig {
    let tolerances = match tol {
        Some((rel, abs)) => Tolerances {
            max_steps: 5_000_000,
            ..Tolerances::new(rel, abs)
        },
        None => method.tolerances(),
    };
    RunConfig {
        method,
        tolerances,
        ..cfg.clone()
    }
}

struct Tally {
    label: String,
    within_01: usize,
    within_05: usize,
    worst: f64,
    steps: usize,
    seconds: f64,
}

fn measure(samples: usize, candidates: &[(Method, Option<(f64, f64)>)]) -> (usize, Vec<Tally>) {
    let model = Model::load(Path::new(ROOT).join("model/mclean2003.yaml")).unwrap();
    let (cfg, states) = cases(&model, samples);
    let d = Folded;
    let mut sim = Simulator::new(&model, &d);
    let mut out = Trajectory::default();
    let reference_cfg = with(&cfg, Method::DormandPrince, Some((1e-10, 1e-12)));
    let references: Vec<Option<[f64; 4]>> = states
        .iter()
        .map(|(q, u)| {
            sim.run(&reference_cfg, q, u, &mut out)
                .ok()
                .map(|_| peaks(&out))
        })
        .collect();
    let usable = references.iter().flatten().count();
    let mut tallies = vec![];
    for &(method, tol) in candidates {
        let c = with(&cfg, method, tol);
        let mut t = Tally {
            label: format!(
                "{method:?} at {:?}",
                tol.unwrap_or((c.tolerances.rel, c.tolerances.abs))
            ),
            within_01: 0,
            within_05: 0,
            worst: 0.0,
            steps: 0,
            seconds: 0.0,
        };
        for ((q, u), reference) in states.iter().zip(&references) {
            let Some(reference) = reference else { continue };
            let start = Instant::now();
            sim.run(&c, q, u, &mut out).unwrap();
            t.seconds += start.elapsed().as_secs_f64();
            t.steps += out.stats.steps;
            let dev = worst_deviation(&peaks(&out), reference);
            t.worst = t.worst.max(dev);
            t.within_01 += (dev <= 1e-3) as usize;
            t.within_05 += (dev <= 5e-3) as usize;
        }
        tallies.push(t);
    }
    (usable, tallies)
}

fn print(usable: usize, tallies: &[Tally]) {
    println!("{usable} heel strikes with a reference");
    for t in tallies {
        println!(
            "{:40} within 0.1 %: {:4}  within 0.5 %: {:4}  worst {:.1e}  steps/run {:6.0}  ms/run {:6.2}",
            t.label,
            t.within_01,
            t.within_05,
            t.worst,
            t.steps as f64 / usable as f64,
            1e3 * t.seconds / usable as f64
        );
    }
}

/// The default method at its tolerances meets the criterion on a few heel strikes.
#[test]
fn default_method_meets_the_peak_criterion() {
    let (usable, tallies) = measure(6, &[(Method::default(), None)]);
    print(usable, &tallies);
    assert!(usable >= 5);
    let t = &tallies[0];
    assert_eq!(t.within_05, usable, "worst {:.2e}", t.worst);
    assert!(
        t.within_01 + 1 >= usable,
        "{} of {usable} within 0.1 %",
        t.within_01
    );
}

/// The measurement behind `Method::tolerances`: 150 heel strikes, every method.
#[test]
#[ignore = "a measurement (minutes in release), not a check"]
fn measure_methods_on_perturbed_heel_strikes() {
    let samples = std::env::var("ACCURACY_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(150);
    let (usable, tallies) = measure(
        samples,
        &[
            (Method::RosenbrockW, None),
            (Method::Rosenbrock, Some((3e-5, 3e-7))),
            (Method::Rosenbrock, Some((1e-4, 1e-6))),
            (Method::Rosenbrock, Some((2e-4, 2e-6))),
            (Method::Rosenbrock, Some((3e-4, 3e-6))),
        ],
    );
    print(usable, &tallies);
}
