//! Recovery on the bundled SYNTHETIC data (issue 4): from a generic start, the fit reaches
//! J < 9600 and its knee-load peaks are within 15% of the truth's. Long: run with
//! `cargo test --release --test fit_recovery -- --ignored --nocapture`
//! (STANCE_RECOVERY_EVALS sets the simulation budget, default 20000; STANCE_RECOVERY_SEED;
//! STANCE_RECOVERY_METHOD anneal (default) or cmaes).

use stance::cli::fit_cmd::generic_start;
use stance::cli::simfiles::read_controls;
use stance::fit::cost::{Layout, Problem};
use stance::fit::optimize::{
    AnnealConfig, CmaesConfig, Method, Minimizer, Objective, Optimizer, Settings,
};
use stance::trials::{read_dataset, Target};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::simulate::{RunConfig, Simulator, Trajectory};
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Peak anterior drawer, valgus and internal rotation (layout of Trajectory::knee).
fn peaks(t: &Trajectory) -> [f64; 3] {
    let col = |k: usize, sign: f64| {
        (0..t.len())
            .map(|s| sign * t.knee[6 * s + k])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    [col(1, 1.0), col(4, -1.0), col(5, 1.0)]
}

struct Costs<'p, 'a>(&'p Problem<'a, Folded>);

impl Objective for Costs<'_, '_> {
    fn evaluate(&self, batch: &[Vec<f64>], out: &mut [f64]) {
        use rayon::prelude::*;
        let p = self.0;
        let v: Vec<f64> = batch
            .par_iter()
            .map_init(
                || (Simulator::new(p.model, p.dynamics), Trajectory::default()),
                |(s, t), x| p.cost(s, x, t),
            )
            .collect();
        out.copy_from_slice(&v);
    }
}

#[test]
#[ignore = "a full fit: minutes in release"]
fn fit_recovers_the_synthetic_truth() {
    let evals: u64 = std::env::var("STANCE_RECOVERY_EVALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000);
    let seed: u64 = std::env::var("STANCE_RECOVERY_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let model = Model::load(Path::new(ROOT).join("model/mclean2003.yaml")).unwrap();
    let (_, _, trials) = read_dataset(
        &model,
        &Path::new(ROOT).join("data/synthetic_sidestep/dataset.yaml"),
    )
    .unwrap();
    let target = Target::new(trials).unwrap();
    let problem = Problem::new(&model, &Folded, &target, RunConfig::new(&model, 0.0));
    let layout = Layout::new(&model);
    let truth = layout.extract(
        &read_controls(&Path::new(ROOT).join("data/sidestep/controls.yaml"), &model)
            .unwrap()
            .run_config(&model),
    );
    let (lo, hi) = layout.bounds();
    let mut settings = Settings::new(lo, hi, generic_start(&layout), seed);
    settings.stop.max_evaluations = evals;
    settings.stop.stall_evaluations = 3_000;
    let method = match std::env::var("STANCE_RECOVERY_METHOD").as_deref() {
        Ok("cmaes") => Method::Cmaes(CmaesConfig::default()),
        Ok("anneal") | Err(_) => Method::Anneal(AnnealConfig::quick()),
        Ok(other) => panic!("STANCE_RECOVERY_METHOD {other}: use anneal or cmaes"),
    };
    let name = format!("{method:?}")
        .split('(')
        .next()
        .unwrap_or("")
        .to_string();
    let mut opt = Optimizer::new(settings, method).unwrap();
    let start = std::time::Instant::now();
    let outcome = opt.run(&Costs(&problem), None, |_| {}).unwrap();
    let seconds = start.elapsed().as_secs_f64();
    let mut sim = Simulator::new(&model, &Folded);
    let (mut fit_t, mut truth_t) = (Trajectory::default(), Trajectory::default());
    problem
        .simulate(
            &mut sim,
            &outcome.best_x,
            &problem.q0,
            &problem.u0,
            &mut fit_t,
        )
        .unwrap();
    problem
        .simulate(&mut sim, &truth, &problem.q0, &problem.u0, &mut truth_t)
        .unwrap();
    let truth_j = problem.cost(&mut sim, &truth, &mut Trajectory::default());
    let (pf, pt) = (peaks(&fit_t), peaks(&truth_t));
    println!("{name} seed {seed}: J = {:.1} after {} simulations in {seconds:.0} s ({:.0}/s); truth J = {truth_j:.1}", outcome.best_f, outcome.evaluations, outcome.evaluations as f64 / seconds);
    println!("peaks fit  [anterior N, valgus N m, internal N m] = {pf:.1?}\npeaks truth                                    = {pt:.1?}");
    assert!(outcome.best_f < 9600.0, "J = {}", outcome.best_f);
    for k in 0..3 {
        assert!(
            (pf[k] - pt[k]).abs() <= 0.15 * pt[k].abs(),
            "peak {k}: fit {} vs truth {}",
            pf[k],
            pt[k]
        );
    }
}
