//! Recovery on the bundled SYNTHETIC data (issue 4): from a generic start, the fit reaches
//! J < 9600 and its knee-load peaks are within 15% of the truth's (mean peaks over the ten
//! trials' true heel strikes, fitted controls against true ones). Long: run with
//! `cargo test --release --test fit_recovery -- --ignored --nocapture`
//! (STANCE_RECOVERY_EVALS sets the simulation budget, default that of `stance fit`; STANCE_RECOVERY_SEED;
//! STANCE_RECOVERY_METHOD anneal (default) or cmaes; STANCE_RECOVERY_RESTARTS for CMA-ES,
//! default that of `stance fit`; STANCE_RECOVERY_FIT=path/to/fit.json judges a finished
//! `stance fit` on the bundled data instead of fitting).

use stance::fit::generic_start;
use stance::fit::optimize::{
    Algorithm, AnnealConfig, CmaesConfig, Minimizer, Objective, Optimizer, Settings,
};
use stance::fit::Problem;
use stance::io::read_controls;
use stance::simulation::Layout;
use stance::trials::{read_dataset, Target};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::simulate::{Simulator, Trajectory};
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

/// Per output sample with a loaded foot (vertical GRF above 50 N): centre of pressure
/// (x, y, m) and free moment (N m), world frame.
fn cop(model: &Model, t: &Trajectory) -> Vec<Option<[f64; 3]>> {
    use stance_runtime::contact::centre_of_pressure;
    use stance_runtime::Dynamics;
    let (nq, nc) = (model.nq(), model.contact_points.len());
    let mut ws = Folded.workspace();
    let (mut pos, mut vel) = (vec![0.0; 3 * nc], vec![0.0; 3 * nc]);
    let points: Vec<usize> = (0..nc).collect();
    (0..t.len())
        .map(|s| {
            let q = &t.q[nq * s..nq * (s + 1)];
            let u = &t.u[nq * s..nq * (s + 1)];
            Folded.contact_points(&mut ws, q, u, &mut pos, &mut vel);
            let f = &t.contact_force[3 * nc * s..3 * nc * (s + 1)];
            centre_of_pressure(&pos, f, &points)
                .filter(|c| c.force[2] > 50.0)
                .map(|c| [c.point[0], c.point[1], c.free_moment])
        })
        .collect()
}

/// Root mean square differences of two trajectories: knee loads (6 columns) and, where
/// both feet are loaded, centre of pressure x, y (mm) and free moment (N m).
fn differences(model: &Model, a: &Trajectory, b: &Trajectory) -> ([f64; 6], [f64; 3]) {
    let n = a.len().min(b.len());
    let knee = std::array::from_fn(|k| {
        ((0..n)
            .map(|s| (a.knee[6 * s + k] - b.knee[6 * s + k]).powi(2))
            .sum::<f64>()
            / n as f64)
            .sqrt()
    });
    let (ca, cb) = (cop(model, a), cop(model, b));
    let pairs: Vec<([f64; 3], [f64; 3])> = ca
        .iter()
        .zip(&cb)
        .filter_map(|(x, y)| Some(((*x)?, (*y)?)))
        .collect();
    let cop = std::array::from_fn(|k| {
        let scale = if k < 2 { 1e3 } else { 1.0 };
        scale
            * (pairs
                .iter()
                .map(|(x, y)| (x[k] - y[k]).powi(2))
                .sum::<f64>()
                / pairs.len().max(1) as f64)
                .sqrt()
    });
    (knee, cop)
}

/// Each synthetic trial's true heel-strike state (model order, rad and m) from truth.yaml.
fn true_initial_states(model: &Model) -> Vec<(Vec<f64>, Vec<f64>)> {
    use stance_model::AxisKind;
    let path = Path::new(ROOT).join("data/synthetic_sidestep/truth.yaml");
    let v: serde_yaml::Value =
        serde_yaml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let index: Vec<usize> = v["coordinates"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|n| model.coordinate_index(n.as_str().unwrap()).unwrap())
        .collect();
    let read = |t: &serde_yaml::Value, key: &str| {
        let mut x = vec![0.0; model.nq()];
        for (value, &i) in t[key].as_sequence().unwrap().iter().zip(&index) {
            let value = value.as_f64().unwrap();
            x[i] = match model.coordinates[i].kind {
                AxisKind::Revolute => value.to_radians(),
                AxisKind::Prismatic => value,
            };
        }
        x
    };
    v["trials"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|t| (read(t, "q0_deg_m"), read(t, "u0_deg_m_per_s")))
        .collect()
}

/// The fit's cost, plus (experiment: STANCE_RECOVERY_COP_SD_MM) a centre-of-pressure term
/// against the truth's COP with that SD.
struct Costs<'p, 'a>(
    &'p Problem<'a, Folded>,
    Option<(f64, Vec<Option<[f64; 3]>>)>,
);

impl Objective for Costs<'_, '_> {
    fn evaluate(&self, batch: &[Vec<f64>], out: &mut [f64]) {
        use rayon::prelude::*;
        let p = self.0;
        let v: Vec<f64> = batch
            .par_iter()
            .map_init(
                || {
                    (
                        Simulator::new(p.scenario.model, p.scenario.dynamics),
                        Trajectory::default(),
                    )
                },
                |(s, t), x| {
                    let j = p.cost(s, x, t);
                    match &self.1 {
                        Some((sd, truth)) if j < 1e11 => {
                            let c = cop(p.scenario.model, t);
                            j + c
                                .iter()
                                .zip(truth)
                                .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
                                .map(|(a, b)| {
                                    ((a[0] - b[0]) / sd).powi(2) + ((a[1] - b[1]) / sd).powi(2)
                                })
                                .sum::<f64>()
                        }
                        _ => j,
                    }
                },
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
        .unwrap_or(stance::fit::DEFAULT_MAX_EVALUATIONS);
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
    settings.stop.stall_evaluations = stance::fit::DEFAULT_STALL;
    let restarts = std::env::var("STANCE_RECOVERY_RESTARTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(stance::fit::DEFAULT_RESTARTS);
    let method = match std::env::var("STANCE_RECOVERY_METHOD").as_deref() {
        Ok("cmaes") => Algorithm::Cmaes(CmaesConfig {
            restarts,
            ..CmaesConfig::default()
        }),
        Ok("anneal") | Err(_) => Algorithm::Anneal(AnnealConfig::quick()),
        Ok(other) => panic!("STANCE_RECOVERY_METHOD {other}: use anneal or cmaes"),
    };
    let name = format!("{method:?}")
        .split('(')
        .next()
        .unwrap_or("")
        .to_string();
    let mut opt = Optimizer::new(settings, method).unwrap();
    let cop_term = std::env::var("STANCE_RECOVERY_COP_SD_MM").ok().map(|v| {
        let mut sim = Simulator::new(&model, &Folded);
        let mut t = Trajectory::default();
        problem
            .scenario
            .simulate(&mut sim, &truth, &problem.q0, &problem.u0, &mut t)
            .unwrap();
        (v.parse::<f64>().unwrap() * 1e-3, cop(&model, &t))
    });
    let start = std::time::Instant::now();
    let outcome = match std::env::var("STANCE_RECOVERY_FIT") {
        Ok(fit) => {
            let best_x = stance::fit::fitted_parameters(Path::new(&fit)).unwrap();
            let mut sim = Simulator::new(&model, &Folded);
            stance::fit::optimize::Outcome {
                best_f: problem.cost(&mut sim, &best_x, &mut Trajectory::default()),
                best_x,
                evaluations: 0,
                ..opt.outcome()
            }
        }
        Err(_) => opt.run(&Costs(&problem, cop_term), None, |_| {}).unwrap(),
    };
    let seconds = start.elapsed().as_secs_f64();
    let mut sim = Simulator::new(&model, &Folded);
    let (mut fit_t, mut truth_t) = (Trajectory::default(), Trajectory::default());
    problem
        .scenario
        .simulate(
            &mut sim,
            &outcome.best_x,
            &problem.q0,
            &problem.u0,
            &mut fit_t,
        )
        .unwrap();
    problem
        .scenario
        .simulate(&mut sim, &truth, &problem.q0, &problem.u0, &mut truth_t)
        .unwrap();
    let truth_j = problem.cost(&mut sim, &truth, &mut Trajectory::default());
    let fit_j = problem.cost(&mut sim, &outcome.best_x, &mut Trajectory::default());
    println!("J of the 12 measured variables alone = {fit_j:.1}");
    let (pf, pt) = (peaks(&fit_t), peaks(&truth_t));
    println!("{name} seed {seed}: J = {:.1} after {} simulations in {seconds:.0} s ({:.0}/s); truth J = {truth_j:.1}", outcome.best_f, outcome.evaluations, outcome.evaluations as f64 / seconds);
    println!("peaks fit  [anterior N, valgus N m, internal N m] = {pf:.1?}\npeaks truth                                    = {pt:.1?}");
    // The truth behind each trial, from its own true heel strike: how much the peaks vary
    // between trials, for scale.
    let states = true_initial_states(&model);
    let mut per_trial = |x: &[f64]| -> ([f64; 3], [f64; 3]) {
        let p: Vec<[f64; 3]> = states
            .iter()
            .map(|(q, u)| {
                let mut t = Trajectory::default();
                problem
                    .scenario
                    .simulate(&mut sim, x, q, u, &mut t)
                    .unwrap();
                peaks(&t)
            })
            .collect();
        let n = p.len() as f64;
        let mean: [f64; 3] = std::array::from_fn(|k| p.iter().map(|p| p[k]).sum::<f64>() / n);
        let sd = std::array::from_fn(|k| {
            (p.iter().map(|p| (p[k] - mean[k]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        });
        (mean, sd)
    };
    let (mean, sd) = per_trial(&truth);
    println!("peaks truth per trial, mean (SD)            = {mean:.1?} ({sd:.1?})");
    // The fitted controls from the same true heel strikes: the ensemble the data came from.
    let (fit_mean, fit_sd) = per_trial(&outcome.best_x);
    println!("peaks fit per trial (true heel strikes), mean (SD) = {fit_mean:.1?} ({fit_sd:.1?})");
    let (knee_rms, cop_rms) = differences(&model, &fit_t, &truth_t);
    println!("RMS fit - truth: knee loads [fx, fy (drawer), fz N; mx, my (varus), mz (internal) N m] = {knee_rms:.1?}");
    println!("RMS fit - truth: centre of pressure x, y (mm), free moment (N m) = {cop_rms:.1?}");
    println!("best x = {:?}", outcome.best_x);
    assert!(fit_j < 9600.0, "J = {fit_j}");
    // Like for like: the data are ten trials from ten heel strikes, so the truth's peaks are
    // the mean of its ten trials' peaks, and the fit's are those of the fitted controls from
    // the same heel strikes. (From the mean heel strike alone the truth's internal-rotation
    // peak, 11.5 N m, lies a standard deviation below its trials' mean of 17.2: the peak of
    // the mean is not the mean of the peaks, and that comparison is printed above.)
    for k in 0..3 {
        assert!(
            (fit_mean[k] - mean[k]).abs() <= 0.15 * mean[k].abs(),
            "peak {k}: fit {} vs truth {} (means over the trials' heel strikes)",
            fit_mean[k],
            mean[k]
        );
    }
}

/// Issue 4: fits with three seeds end within 5 % of each other in J. Runs `stance fit
/// --method cmaes` with its defaults for seeds 1-3 (about 8 min each on 2 cores), or judges
/// finished fits given as STANCE_SEED_FITS=a/fit.json,b/fit.json,c/fit.json.
#[test]
#[ignore = "three full fits: about 25 minutes in release"]
fn three_seeds_end_within_five_percent() {
    let fits: Vec<std::path::PathBuf> = match std::env::var("STANCE_SEED_FITS") {
        Ok(list) => list.split(',').map(Into::into).collect(),
        Err(_) => (1..=3)
            .map(|seed| {
                let out = std::env::temp_dir()
                    .join(format!("stance-seeds-{}-{seed}", std::process::id()));
                let status = std::process::Command::new(env!("CARGO_BIN_EXE_stance"))
                    .args(["fit", "--method", "cmaes", "--quiet", "--seed"])
                    .arg(seed.to_string())
                    .arg("--out")
                    .arg(&out)
                    .status()
                    .unwrap();
                assert!(status.success());
                out.join("fit.json")
            })
            .collect(),
    };
    let js: Vec<f64> = fits
        .iter()
        .map(|f| {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
            println!(
                "{}: J = {}, {} simulations, {:.0} s, stop {}",
                f.display(),
                v["cost_J"],
                v["evaluations"],
                v["seconds_this_run"].as_f64().unwrap_or(0.0),
                v["stop"]
            );
            v["cost_J"].as_f64().unwrap()
        })
        .collect();
    let (lo, hi) = js
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &j| (l.min(j), h.max(j)));
    println!("spread (max - min) / min = {:.1} %", 100.0 * (hi - lo) / lo);
    assert!(hi - lo <= 0.05 * lo, "J of the seeds: {js:?}");
}
