//! The Monte Carlo's percentiles under two integration methods: the samples of
//! `stance montecarlo` on the bundled synthetic data (the bundled controls as the fit,
//! seed 1), simulated once with the Rosenbrock method on the exact Jacobian and once
//! with ROS34PW2 on the structured one (the default until issue 12), each at its own
//! tolerances. Issue 12's check: the 5th, 50th, 95th and 99th percentiles of the three
//! peak knee loads agree within 0.2 %.
//!
//! `cargo test --release --test montecarlo_methods -- --ignored --nocapture` runs 10,000
//! samples (`MC_SAMPLES` to change) on every core; the normal suite runs 100.

use stance::fit::Problem;
use stance::io::read_controls;
use stance::montecarlo::report::{percentile, LOADS, PERCENTILES};
use stance::montecarlo::table::SampleOutcome;
use stance::montecarlo::{Sampler, Study};
use stance::simulation::Layout;
use stance::trials::{read_dataset, Target};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::config::Method;
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Per load, the sorted peak values of samples 0..n (failed samples left out), and
/// the number of failed samples.
fn peaks(method: Method, n: u64) -> ([Vec<f64>; 3], usize) {
    let root = Path::new(ROOT);
    let model = Model::load(root.join("model/mclean2003.yaml")).unwrap();
    let (dataset, _, trials) =
        read_dataset(&model, &root.join("data/synthetic_sidestep/dataset.yaml")).unwrap();
    let target = Target::new(trials).unwrap();
    let controls = read_controls(&root.join("data/sidestep/controls.yaml"), &model)
        .unwrap()
        .run_config(&model);
    let x = Layout::new(&model).extract(&controls);
    let mut cfg = dataset.run_config(&model);
    cfg.method = method;
    cfg.tolerances = method.tolerances();
    let problem = Problem::new(&model, &Folded, &target, cfg);
    let sampler = Sampler::new(&model, &problem.q0, &problem.u0, &target.trials).unwrap();
    let study = Study {
        scenario: &problem.scenario,
        sampler: &sampler,
        parameters: &x,
        seed: 1,
        sd_scale: 1.0,
        fail_samples: &[],
    };
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get()) as u64;
    let results: Vec<_> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|k| {
                let study = &study;
                s.spawn(move || {
                    let mut w = study.worker();
                    (k..n)
                        .step_by(threads as usize)
                        .map(|i| study.sample(&mut w, i).outcome)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect()
    });
    let mut values: [Vec<f64>; 3] = Default::default();
    let mut failed = 0;
    for r in results {
        match r {
            SampleOutcome::Ok(p) => {
                for (v, peak) in values.iter_mut().zip(p) {
                    v.push(peak.value);
                }
            }
            SampleOutcome::Failed { .. } => failed += 1,
        }
    }
    for v in &mut values {
        v.sort_by(f64::total_cmp);
    }
    (values, failed)
}

/// The largest relative difference between the two methods' percentiles.
fn compare(n: u64) -> f64 {
    let (exact, failed_exact) = peaks(Method::Rosenbrock, n);
    let (structured, failed_structured) = peaks(Method::RosenbrockW, n);
    assert_eq!(failed_exact, failed_structured, "failed samples differ");
    let mut worst = 0.0f64;
    for (k, load) in LOADS.iter().enumerate() {
        for p in PERCENTILES {
            let (a, b) = (percentile(&exact[k], p), percentile(&structured[k], p));
            let d = (a - b).abs() / b.abs();
            println!(
                "{:34} P{p:<4} exact Jacobian {a:10.3}  structured {b:10.3}  {:.2e}",
                load.title, d
            );
            worst = worst.max(d);
        }
    }
    println!("{n} samples, {failed_exact} failed; worst relative difference {worst:.2e}");
    worst
}

#[test]
fn percentiles_agree_between_methods_on_100_samples() {
    assert!(compare(100) < 2e-3);
}

#[test]
#[ignore = "10,000 samples twice: minutes in release"]
fn percentiles_agree_between_methods_on_10000_samples() {
    let n = std::env::var("MC_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    assert!(compare(n) < 2e-3);
}
