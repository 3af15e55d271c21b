//! The Levenberg-Marquardt refinement: closed-form least-squares problems, bounds, thread
//! counts, resume, J = r.r on the bundled model, and `stance fit --refine lm / --method lm`.

use stance::fit::generic_start;
use stance::fit::problem::{sum_of_squares, Problem};
use stance::fit::refine::{parallel, FitResiduals, Lm, LmConfig, LmStop, Residuals};
use stance::simulation::Layout;
use stance::trials::{read_dataset, Target};
use stance_generated::mclean2003::Folded;
use stance_model::Model;
use stance_runtime::simulate::Trajectory;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Rosenbrock's function as residuals (10 (x2 - x1^2), 1 - x1): minimum 0 at (1, 1).
fn rosenbrock(x: &[f64]) -> Result<Vec<f64>, String> {
    Ok(vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]])
}

/// Samples of a exp(-b t) + c at t = 0, 0.25, ..., 5 for (a, b, c) = (2.5, 1.3, 0.5), and
/// the residuals of a model with parameters x against them: minimum 0 at the truth.
fn exponential(x: &[f64]) -> Result<Vec<f64>, String> {
    Ok((0..=20)
        .map(|i| {
            let t = 0.25 * i as f64;
            let y = 2.5 * (-1.3 * t).exp() + 0.5;
            x[0] * (-x[1] * t).exp() + x[2] - y
        })
        .collect())
}

fn config(max_evaluations: u64) -> LmConfig {
    LmConfig {
        // Differences of smooth closed forms: a small step, and no stop for slow falls.
        fd_step: 1e-7,
        rel_tol: 0.0,
        max_evaluations,
        ..LmConfig::default()
    }
}

fn solve(
    f: impl Fn(&[f64]) -> Result<Vec<f64>, String> + Sync,
    lo: &[f64],
    hi: &[f64],
    x0: &[f64],
) -> Lm {
    let mut lm = Lm::new(lo.to_vec(), hi.to_vec(), x0.to_vec(), config(2_000)).unwrap();
    lm.run(&parallel(f), None, |_| {}).unwrap();
    lm
}

#[test]
fn rosenbrock_and_an_exponential_fit_converge_to_their_optimum() {
    let lm = solve(rosenbrock, &[-2.0, -1.0], &[2.0, 3.0], &[-1.2, 1.0]);
    for x in &lm.x {
        assert!((x - 1.0).abs() < 1e-8, "{lm:?}");
    }
    assert!(lm.f < 1e-16 && lm.evaluations < 400, "{lm:?}");
    let lm = solve(
        exponential,
        &[0.0, 0.1, -1.0],
        &[10.0, 5.0, 2.0],
        &[1.0, 3.0, 0.0],
    );
    for (x, truth) in lm.x.iter().zip([2.5, 1.3, 0.5]) {
        assert!((x - truth).abs() < 1e-8, "{lm:?}");
    }
}

#[test]
fn an_optimum_outside_the_box_lands_on_the_bound_and_no_point_leaves_it() {
    // r = x - (2, -3, 0.5, 0.8) + 0.3 x0 x1 (coupled) in [0, 1]^4: the least squares in the
    // box hold x0 at 1 and x1 at 0; then x2 = 0.5 and x3 = 0.8 exactly.
    let seen = Mutex::new(vec![]);
    let f = |x: &[f64]| {
        seen.lock().unwrap().push(x.to_vec());
        Ok(vec![
            x[0] - 2.0 + 0.3 * x[0] * x[1],
            x[1] + 3.0,
            x[2] - 0.5 + 0.1 * x[1],
            x[3] - 0.8,
        ])
    };
    let lm = solve(f, &[0.0; 4], &[1.0; 4], &[0.5; 4]);
    assert_eq!((lm.x[0], lm.x[1]), (1.0, 0.0), "{lm:?}");
    assert!(
        (lm.x[2] - 0.5).abs() < 1e-8 && (lm.x[3] - 0.8).abs() < 1e-8,
        "{lm:?}"
    );
    for p in seen.lock().unwrap().iter() {
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)), "{p:?}");
    }
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn json(lm: &Lm) -> String {
    serde_json::to_string(lm).unwrap()
}

#[test]
fn closed_form_runs_do_not_depend_on_the_thread_count() {
    let run = |threads| {
        pool(threads).install(|| {
            json(&solve(
                exponential,
                &[0.0, 0.1, -1.0],
                &[10.0, 5.0, 2.0],
                &[1.0, 3.0, 0.0],
            ))
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn a_run_interrupted_and_resumed_continues_bit_identically() {
    let dir = std::env::temp_dir().join(format!("stance-refine-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.json");
    let (lo, hi, x0) = ([0.0, 0.1, -1.0], [10.0, 5.0, 2.0], [1.0, 3.0, 0.0]);
    let whole = solve(exponential, &lo, &hi, &x0);
    assert!(whole.iterations > 4, "{whole:?}");
    // Killed after 3 iterations: the checkpoint of the third is what is left.
    let mut lm = Lm::new(lo.to_vec(), hi.to_vec(), x0.to_vec(), config(2_000)).unwrap();
    for _ in 0..3 {
        assert!(lm.step(&parallel(exponential)));
        lm.save(&path).unwrap();
    }
    let mut resumed = Lm::resume(&path).unwrap();
    assert_eq!(json(&resumed), json(&lm));
    resumed.run(&parallel(exponential), None, |_| {}).unwrap();
    assert_eq!(json(&resumed), json(&whole));
    // Stopped by a budget in the middle of an iteration's trials, then given the whole
    // budget: the pending iteration goes on where it was.
    let mut part = Lm::new(lo.to_vec(), hi.to_vec(), x0.to_vec(), config(2_000)).unwrap();
    part.set_max_evaluations(whole.history[2].evaluations - 1);
    part.run(&parallel(exponential), Some(&path), |_| {})
        .unwrap();
    assert_eq!(part.stop, Some(LmStop::MaxEvaluations));
    let mut more = Lm::resume(&path).unwrap();
    more.set_max_evaluations(2_000);
    more.run(&parallel(exponential), None, |_| {}).unwrap();
    assert_eq!(json(&more), json(&whole));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_state_file_is_refused_with_its_name() {
    let dir = std::env::temp_dir().join(format!("stance-refine-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.json");
    std::fs::write(&path, "{\"config\": 1}").unwrap();
    let e = Lm::resume(&path).unwrap_err();
    assert!(
        e.contains("state.json") && e.contains("not a refinement state"),
        "{e}"
    );
    let e = Lm::new(vec![0.0], vec![1.0], vec![2.0], LmConfig::default()).unwrap_err();
    assert!(e.contains("outside its bounds"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

struct Bundled {
    model: Model,
    target: Target,
    base: stance_runtime::config::RunConfig,
}

fn bundled() -> Bundled {
    let model = Model::load(Path::new(ROOT).join("model/mclean2003.yaml")).unwrap();
    let (dataset, _, trials) = read_dataset(
        &model,
        &Path::new(ROOT).join("data/synthetic_sidestep/dataset.yaml"),
    )
    .unwrap();
    let mut target = Target::new(trials).unwrap();
    target.leave_out_locked(&model, &dataset.locked);
    let base = dataset.run_config(&model);
    Bundled {
        model,
        target,
        base,
    }
}

#[test]
fn j_is_the_sum_of_squares_of_the_residuals_on_the_bundled_model() {
    let b = bundled();
    let problem = Problem::new(&b.model, &Folded, &b.target, b.base.clone());
    let x = generic_start(&Layout::new(&b.model));
    let mut sim = problem.scenario.simulator();
    let j = problem.cost(&mut sim, &x, &mut Trajectory::default());
    let r = problem
        .residuals(&mut sim, &x, &mut Trajectory::default())
        .unwrap();
    assert_eq!(r.len(), b.target.variables.len() * 200);
    assert_eq!(sum_of_squares(&r).to_bits(), j.to_bits(), "{j}");
    let plain: f64 = r.iter().map(|v| v * v).sum();
    assert!((plain - j).abs() <= 1e-12 * j, "{plain} {j}");
    let res = FitResiduals { problem: &problem };
    assert_eq!(res.sum_of_squares(&r).to_bits(), j.to_bits());
}

#[test]
fn refining_the_bundled_fit_lowers_j_and_does_not_depend_on_the_thread_count() {
    let b = bundled();
    let problem = Problem::new(&b.model, &Folded, &b.target, b.base.clone());
    let layout = Layout::new(&b.model);
    let (lo, hi) = layout.bounds();
    let run = |threads| {
        let mut lm = Lm::new(
            lo.clone(),
            hi.clone(),
            generic_start(&layout),
            LmConfig {
                max_evaluations: 140,
                ..LmConfig::default()
            },
        )
        .unwrap();
        pool(threads)
            .install(|| lm.run(&FitResiduals { problem: &problem }, None, |_| {}))
            .unwrap();
        lm
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(json(&one), json(&two));
    assert!(one.iterations >= 1 && one.f < one.f0, "{:?}", one.history);
}

fn stance(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .arg("fit")
        .args(args)
        .args(["--quiet", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn fit_json(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap()
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("stance-refine-cli-{}-{name}", std::process::id()))
}

#[test]
fn fit_refines_records_it_and_resumes_it() {
    // CMA-ES 96 simulations (6 generations of 16), then LM with the rest of 200.
    let out = temp("after");
    let o = stance(
        &[
            "--method",
            "cmaes",
            "--max-evaluations",
            "200",
            "--refine",
            "lm",
            "--refine-evaluations",
            "100",
        ],
        &out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = fit_json(&out);
    let r = &v["refinement"];
    assert_eq!(r["cost_before"], v["optimizer"]["best_f"]);
    assert_eq!(r["cost_after"], v["cost_J"]);
    assert!(r["cost_after"].as_f64() < r["cost_before"].as_f64(), "{r}");
    let total = v["evaluations"].as_u64().unwrap();
    assert!(total <= 200, "{v}");
    assert_eq!(
        total,
        v["optimizer"]["evaluations"].as_u64().unwrap() + r["simulations"].as_u64().unwrap()
    );
    // --method lm alone; stopped by its budget, then resumed with more: as one run.
    let (whole, parts) = (temp("whole"), temp("parts"));
    let o = stance(&["--method", "lm", "--max-evaluations", "140"], &whole);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = stance(&["--method", "lm", "--max-evaluations", "70"], &parts);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = stance(
        &["--method", "lm", "--max-evaluations", "140", "--resume"],
        &parts,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (fit_json(&whole), fit_json(&parts));
    assert_eq!(a["cost_J"], b["cost_J"]);
    assert_eq!(a["parameters"], b["parameters"]);
    assert_eq!(a["refinement"]["history"], b["refinement"]["history"]);
    assert!(a["optimizer"].is_null() && a["refinement"]["iterations"].as_u64() >= Some(1));
    // A resumed refinement without --refine is refused.
    let o = stance(
        &["--method", "cmaes", "--max-evaluations", "140", "--resume"],
        &parts,
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--refine lm"), "{e}");
    // Nor is a refinement alone on an interrupted CMA-ES fit.
    let o = stance(
        &["--method", "lm", "--max-evaluations", "300", "--resume"],
        &out,
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("ran an optimizer"), "{e}");
    for d in [out, whole, parts] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn bad_refinement_flags_are_named() {
    let out = temp("flags");
    for (args, says) in [
        (vec!["--refine", "bfgs"], "--refine bfgs"),
        (
            vec!["--method", "lm", "--refine", "lm"],
            "leave out --refine",
        ),
        (vec!["--refine-evaluations", "10"], "without --refine lm"),
        (
            vec!["--refine", "lm", "--max-evaluations", "3000"],
            "--refine-evaluations 3000 is not below --max-evaluations 3000",
        ),
        (vec!["--method", "lm", "--population", "8"], "--population"),
        (
            vec![
                "--method",
                "cmaes",
                "--refine",
                "lm",
                "--max-evaluations",
                "3010",
            ],
            "cmaes's share of --max-evaluations",
        ),
        (
            vec!["--method", "lm", "--max-evaluations", "20"],
            "smaller than one Jacobian",
        ),
    ] {
        let o = stance(&args, &out);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(says), "{args:?}: {e}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The measurement behind `DEFAULT_FD_STEP` (run by hand: `cargo test --release --test refine
/// fd_noise -- --ignored --nocapture`; `STANCE_NOISE_FIT=fit.json` measures at a fit's point
/// instead of the generic start). Along a few parameters it prints the noise of J (ECnoise-like:
/// the RMS of 6th differences of J on a line of 1e-6-spaced points, scaled to one value's noise)
/// and the forward and central difference quotients of J at steps 1e-6 to 1e-2 of the range.
#[test]
#[ignore]
fn fd_noise() {
    let b = bundled();
    let problem = Problem::new(&b.model, &Folded, &b.target, b.base.clone());
    let layout = Layout::new(&b.model);
    let (lo, hi) = layout.bounds();
    let x = match std::env::var("STANCE_NOISE_FIT") {
        Ok(f) => stance::fit::fitted_parameters(Path::new(&f)).unwrap(),
        Err(_) => generic_start(&layout),
    };
    let res = FitResiduals { problem: &problem };
    let cost = |points: &[Vec<f64>]| -> Vec<f64> {
        res.residuals(points)
            .into_iter()
            .map(|r| r.map_or(f64::NAN, |r| sum_of_squares(&r)))
            .collect()
    };
    let n = layout.len();
    for k in [0, 7, 13, 26, 40, 52, n - 6, n - 1] {
        let range = hi[k] - lo[k];
        let at = |t: f64| {
            let mut p = x.clone();
            p[k] = (x[k] + t * range).clamp(lo[k], hi[k]);
            p
        };
        // Centred where both sides fit in the box.
        let c = ((x[k] - lo[k]) / range).clamp(0.02, 0.98);
        let shift = c - (x[k] - lo[k]) / range;
        let line: Vec<Vec<f64>> = (0..=12)
            .map(|i| at(shift + (i as f64 - 6.0) * 1e-6))
            .collect();
        let j = cost(&line);
        let mut d = j.clone();
        for _ in 0..6 {
            d = d.windows(2).map(|w| w[1] - w[0]).collect();
        }
        // 6th differences of pure noise of SD s have SD s sqrt(C(12, 6)) = s sqrt(924).
        let noise = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt() / 924f64.sqrt();
        let j0 = j[6];
        let mut line_text = format!(
            "param {k:2}: J {j0:.4}, noise {noise:.2e} ({:.1e} relative); dJ/dz forward/central at h =",
            noise / j0
        );
        for h in [1e-6, 1e-5, 1e-4, 1e-3, 1e-2] {
            let v = cost(&[at(shift + h), at(shift - h)]);
            let _ = std::fmt::Write::write_fmt(
                &mut line_text,
                format_args!(
                    " {h:.0e}: {:.4e}/{:.4e}",
                    (v[0] - j0) / h,
                    (v[0] - v[1]) / (2.0 * h)
                ),
            );
        }
        println!("{line_text}");
    }
}
