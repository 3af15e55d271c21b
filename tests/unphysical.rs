//! Issue 15, "Simulation that is not physical exits 0": a 100 m/s forward heel strike wrote
//! every output and exited 0 while its summary called it "not physical" (46.4 mm deep,
//! past the summary's own 30 mm). The rule now: one penetration limit,
//! `stance::simulation::PHYSICAL_PENETRATION_M` (100 mm), applied by one function
//! (`check_penetration`) in `stance simulate` and in `Scenario::simulate`, through which the
//! fit, validate, study and montecarlo simulate; deeper is the typed failure
//! `SimulationError::Unphysical`, unless `--allow-unphysical` leaves only the runtime's hard
//! limit (500 mm). A run that passes is never called unphysical.
//!
//! The case past the limit is a heel strike falling at 12 m/s (a drop from about 7 m): the
//! heel goes 102 mm deep at 11 ms, 114 mm at most.

use stance::fit::optimize::Objective;
use stance::fit::problem::FAILED_COST;
use stance::fit::run::FitObjective;
use stance::fit::Problem;
use stance::io::{read_controls, read_heelstrike, HeelStrike};
use stance::montecarlo::{SampleOutcome, Sampler, Study};
use stance::simulation::{self, Engine, Layout, PHYSICAL_PENETRATION_M};
use stance::trials::{read_dataset, Target};
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::simulate::{SimulationError, MAX_PENETRATION_M};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// Falling onto the foot at this speed (m/s) sinks the heel past the limit.
const FALLING: f64 = -12.0;
/// Simulated time of the library tests, s: the heel passes 100 mm at 11 ms.
const SHORT: f64 = 0.02;

fn root(p: &str) -> PathBuf {
    Path::new(ROOT).join(p)
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("stance-unphysical-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The bundled heel strike with the speed of one coordinate replaced.
fn heel_strike_file(name: &str, coordinate: &str, speed: f64) -> PathBuf {
    let text = std::fs::read_to_string(root("data/sidestep/heelstrike.yaml")).unwrap();
    let (mut speeds, mut replaced) = (false, 0);
    let text: String = text
        .lines()
        .map(|l| {
            speeds |= l.starts_with("speeds_deg_m_per_s:");
            if speeds && l.starts_with(&format!("  {coordinate}: ")) {
                replaced += 1;
                format!("  {coordinate}: {speed}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert_eq!(
        replaced, 1,
        "{coordinate}'s speed line in the bundled heel strike"
    );
    let p = dir(name).join("heelstrike.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

fn simulate(initial: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .arg("simulate")
        .arg("--initial")
        .arg(initial)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn unphysical_simulation_fails_and_writes_nothing() {
    let initial = heel_strike_file("fails", "pelvis_tz", FALLING);
    let out = initial.parent().unwrap().join("out");
    let o = simulate(&initial, &out, &[]);
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert!(!o.status.success(), "exited 0:\n{stdout}");
    // What happened (time, contact point, depth, limit) and what to do.
    for part in [
        "the run is not physical: at t = ",
        "contact point 'heel_",
        "mm below the floor, deeper than the limit of 100 mm",
        "check the heel-strike speeds and the controls",
        "--allow-unphysical",
        "nothing was written",
    ] {
        assert!(stderr.contains(part), "'{part}' missing from: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    // No output, not even the folder.
    assert!(!out.exists(), "{} was created", out.display());
}

#[test]
fn unphysical_simulation_with_allow_unphysical_succeeds() {
    let initial = heel_strike_file("allowed", "pelvis_tz", FALLING);
    let out = initial.parent().unwrap().join("out");
    let o = simulate(&initial, &out, &["--allow-unphysical"]);
    let stdout = text(&o.stdout);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        stdout.contains("(deeper than the 100 mm of a physical run: kept by --allow-unphysical)"),
        "{stdout}"
    );
    let written = std::fs::read_dir(&out).unwrap().count();
    assert_eq!(written, 10, "the whole result set");
}

/// The issue's own case: whatever the rule makes of it, the exit status and the summary
/// agree (today it is within the limit: 46.4 mm, inside the 33-51 mm that the bundled
/// fit's Monte Carlo samples reach, so it runs and is not called unphysical).
#[test]
fn simulation_that_is_not_physical_exits_0_no_longer() {
    let initial = heel_strike_file("forward", "pelvis_ty", 100.0);
    let out = initial.parent().unwrap().join("out");
    let o = simulate(&initial, &out, &[]);
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    if o.status.success() {
        assert!(!stdout.contains("not physical"), "{stdout}");
        assert!(stdout.contains("deepest contact"), "{stdout}");
    } else {
        assert!(stderr.contains("not physical"), "{stderr}");
        assert!(!out.exists());
    }
}

/// The bundled model, the bundled controls as fit parameters, the falling heel strike, and
/// the SYNTHETIC data set's target and run configuration (as fit and montecarlo read them).
fn falling_problem() -> (Model, Vec<f64>, HeelStrike, Target, RunConfig) {
    let model = Model::load(root("model/mclean2003.yaml")).unwrap();
    let cfg = read_controls(&root("data/sidestep/controls.yaml"), &model)
        .unwrap()
        .run_config(&model);
    let x = Layout::new(&model).extract(&cfg);
    let mut heel = read_heelstrike(&root("data/sidestep/heelstrike.yaml"), &model).unwrap();
    heel.u[model.coordinate_index("pelvis_tz").unwrap()] = FALLING;
    let (ds, _, trials) =
        read_dataset(&model, &root("data/synthetic_sidestep/dataset.yaml")).unwrap();
    let base = ds.run_config(&model);
    (model, x, heel, Target::new(trials).unwrap(), base)
}

#[test]
fn unphysical_rule_is_the_same_through_the_library() {
    let (model, x, heel, target, base) = falling_problem();
    let engine = Engine::for_model(&model);
    // Runs of SHORT from the falling heel strike, as fit, validate and montecarlo build them.
    let problem = |allow: bool| {
        let mut p = Problem::new(&model, &engine, &target, base.clone()).allow_unphysical(allow);
        p.scenario.base.duration = SHORT;
        p.q0.clone_from(&heel.q);
        p.u0.clone_from(&heel.u);
        p
    };

    // `stance simulate`'s call.
    let cfg = problem(false).scenario.config(&x);
    let direct = simulation::simulate_with(&engine, &model, &heel, &cfg, engine.kind(), false)
        .expect_err("the falling heel strike fails");
    match &direct {
        SimulationError::Unphysical {
            t,
            point,
            depth_m,
            limit_m,
        } => {
            assert_eq!(*limit_m, PHYSICAL_PENETRATION_M);
            assert!(*depth_m > PHYSICAL_PENETRATION_M && *depth_m < MAX_PENETRATION_M);
            assert!((0.0..=SHORT).contains(t), "t = {t}");
            assert!(point.starts_with("heel_"), "{point}");
        }
        other => panic!("expected Unphysical, got {other:?}"),
    }
    assert!(
        simulation::simulate_with(&engine, &model, &heel, &cfg, engine.kind(), true).is_ok(),
        "--allow-unphysical keeps the run"
    );

    // The fit's and validate's call fails the same way at the same sample.
    let p = problem(false);
    let s = &p.scenario;
    let mut traj = Default::default();
    let e = s
        .simulate(&mut s.simulator(), &x, &heel.q, &heel.u, &mut traj)
        .unwrap_err();
    assert_eq!(e, direct);

    // In a fit it is a failed simulation like any other: the cost's penalty, and counted
    // by kind with its reason for the fit's report.
    let mut values = [0.0; 2];
    FitObjective { problem: &p }.evaluate(&[x.clone(), x.clone()], &mut values);
    assert_eq!(values, [FAILED_COST; 2]);
    let failures = p.failures();
    assert_eq!((failures.simulations, failures.failed), (2, 2));
    assert_eq!(failures.kinds["Unphysical"].count, 2);
    assert_eq!(failures.kinds["Unphysical"].first, direct.to_string());
    assert!(failures.text().starts_with("2 of the 2 simulations failed"));
    // Allowed, the fit's simulation runs (its J needs the whole 200 ms, not simulated here).
    let allowed = problem(true);
    let s = &allowed.scenario;
    s.simulate(&mut s.simulator(), &x, &heel.q, &heel.u, &mut traj)
        .expect("--allow-unphysical keeps the fit's simulation");

    // In a Monte Carlo it is a failed sample with its kind and reason (SD x 0: the sample
    // is the mean state, here the falling heel strike).
    for (allow, expect_failed) in [(false, true), (true, false)] {
        let p = problem(allow);
        let sampler = Sampler::new(&model, &p.q0, &p.u0, &target.trials).unwrap();
        let study = Study {
            scenario: &p.scenario,
            sampler: &sampler,
            parameters: &x,
            seed: 1,
            sd_scale: 0.0,
            fail_samples: &[],
        };
        match study.sample(&mut study.worker(), 0).outcome {
            SampleOutcome::Failed { kind, reason } if expect_failed => {
                assert_eq!(kind, "Unphysical");
                assert_eq!(reason, direct.to_string());
            }
            SampleOutcome::Ok(_) if !expect_failed => {}
            other => panic!("allow_unphysical {allow}: {other:?}"),
        }
    }
}

#[test]
fn bundled_sidestep_is_within_the_limit() {
    let (model, heel, cfg) = simulation::load_inputs(
        &root("model/mclean2003.yaml"),
        &root("data/sidestep/controls.yaml"),
        &root("data/sidestep/heelstrike.yaml"),
    )
    .unwrap();
    let o = simulation::simulate(&model, &heel, &cfg).unwrap();
    let deepest = o
        .lowest_contact_z
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    // 21 mm: well inside, and the summary gives the depth without a verdict.
    assert!(-deepest < 0.5 * PHYSICAL_PENETRATION_M, "{deepest}");
    let summary = simulation::summary(&model, &o);
    assert!(
        summary.contains("  deepest contact     21.2 mm below the floor\n"),
        "{summary}"
    );
}

/// `stance montecarlo --allow-unphysical` is recorded in run.json (and `false` without it),
/// and a run is not resumed under the other rule.
#[test]
fn montecarlo_records_allow_unphysical_in_run_json() {
    let d = dir("montecarlo");
    let model = Model::load(root("model/mclean2003.yaml")).unwrap();
    let cfg = read_controls(&root("data/sidestep/controls.yaml"), &model)
        .unwrap()
        .run_config(&model);
    let fit = d.join("fit.json");
    let x = Layout::new(&model).extract(&cfg);
    std::fs::write(&fit, serde_json::json!({ "parameters": x }).to_string()).unwrap();
    let run = |out: &Path, extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_stance"))
            .arg("montecarlo")
            .arg("--fit")
            .arg(&fit)
            .arg("--dataset")
            .arg(root("data/synthetic_sidestep/dataset.yaml"))
            .arg("--out")
            .arg(out)
            .args(["--n", "1", "--quiet", "--threads", "1"])
            .args(extra)
            .output()
            .unwrap()
    };
    let recorded = |out: &Path| {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
        v["config"]["allow_unphysical"].as_bool()
    };
    for (name, extra, expect) in [
        ("physical", &[][..], false),
        ("allowed", &["--allow-unphysical"][..], true),
    ] {
        let out = d.join(name);
        let o = run(&out, extra);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert_eq!(recorded(&out), Some(expect), "{name}");
        let stdout = text(&o.stdout);
        assert!(stdout.contains("penetration limit: "), "{stdout}");
    }
    let o = run(&d.join("physical"), &["--allow-unphysical", "--resume"]);
    assert!(!o.status.success());
    let stderr = text(&o.stderr);
    assert!(
        stderr.contains("allow_unphysical: false vs true"),
        "{stderr}"
    );
}
