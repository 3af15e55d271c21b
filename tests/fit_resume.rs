//! A fit killed part-way and resumed from its checkpoint ends exactly where an
//! uninterrupted fit ends (the command line end to end).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn fit(out: &Path, resume: bool) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stance"));
    c.args([
        "fit",
        "--max-evaluations",
        "160",
        "--checkpoint-every",
        "40",
        "--seed",
        "7",
        "--quiet",
        "--out",
    ])
    .arg(out);
    if resume {
        c.arg("--resume");
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn best(out: &Path) -> (String, String) {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    (v["cost_J"].to_string(), v["parameters"].to_string())
}

fn checkpoint_evaluations(out: &Path) -> u64 {
    let Ok(text) = std::fs::read_to_string(out.join("checkpoint.json")) else {
        return 0;
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return 0;
    };
    // The state records its evaluation count under some key; find the first that says so.
    fn find(v: &serde_json::Value) -> Option<u64> {
        match v {
            serde_json::Value::Object(m) => m
                .get("evaluations")
                .and_then(|e| e.as_u64())
                .or_else(|| m.values().find_map(find)),
            _ => None,
        }
    }
    find(&v).unwrap_or(0)
}

#[test]
fn fit_killed_and_resumed_ends_where_an_uninterrupted_fit_ends() {
    let base = std::env::temp_dir().join(format!("stance-resume-{}", std::process::id()));
    let (whole, parts): (PathBuf, PathBuf) = (base.join("whole"), base.join("parts"));
    let o = fit(&whole, false).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut child = fit(&parts, false).spawn().unwrap();
    let start = Instant::now();
    while checkpoint_evaluations(&parts) < 40 && start.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    let _ = child.wait();
    assert!(
        checkpoint_evaluations(&parts) >= 40,
        "no checkpoint written"
    );
    let o = fit(&parts, true).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(best(&whole), best(&parts));
}

/// Resuming under other optimizer options or other inputs would continue a different
/// search: both are refused with what differs. A larger budget is allowed, and continues
/// the fit exactly as a fit given that budget from the start.
#[test]
fn resume_refuses_other_options_or_inputs() {
    let out = std::env::temp_dir().join(format!("stance-resume-other-{}", std::process::id()));
    let whole = out.with_extension("whole");
    let run = |dir: &Path, budget: &str, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_stance"));
        c.args([
            "fit",
            "--max-evaluations",
            budget,
            "--checkpoint-every",
            "20",
            "--quiet",
        ])
        .arg("--out")
        .arg(dir)
        .args(extra);
        c.output().unwrap()
    };
    let ok = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr))
    };
    ok(run(&out, "40", &[]));
    for (extra, says) in [
        (vec!["--resume", "--seed", "8"], "other fit options"),
        (vec!["--resume", "--stall", "500"], "other fit options"),
        (vec!["--resume", "--speed-filter-hz", "12"], "other inputs"),
    ] {
        let o = run(&out, "40", &extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{extra:?} was accepted");
        assert!(
            err.contains(says) && err.contains("--resume"),
            "{extra:?}: {err}"
        );
    }
    ok(run(&out, "40", &["--resume"]));
    ok(run(&out, "80", &["--resume"]));

    // An edited model file is another problem, even under the same path.
    let edited = out.with_extension("model");
    std::fs::create_dir_all(&edited).unwrap();
    let model = edited.join("model.yaml");
    let reference = concat!(env!("CARGO_MANIFEST_DIR"), "/model/mclean2003.yaml");
    std::fs::copy(reference, &model).unwrap();
    let m = model.to_str().unwrap();
    ok(run(&edited.join("fit"), "40", &["--model", m]));
    let text = std::fs::read_to_string(&model).unwrap();
    std::fs::write(&model, text + "# edited\n").unwrap();
    let o = run(&edited.join("fit"), "40", &["--model", m, "--resume"]);
    assert!(!o.status.success(), "an edited model was accepted");
    assert!(String::from_utf8_lossy(&o.stderr).contains("other inputs"));
    let _ = std::fs::remove_dir_all(edited);
    ok(run(&whole, "80", &[]));
    assert_eq!(best(&out), best(&whole));
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(whole);
}

fn fit_with(out: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["fit", "--quiet", "--checkpoint-every", "20", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// Regression: `fit --max-evaluations 0` exited 0 and wrote `cost_J: null`.
#[test]
fn fit_with_no_budget_is_refused() {
    let out = std::env::temp_dir().join(format!("stance-fit-zero-{}", std::process::id()));
    let o = fit_with(&out, &["--max-evaluations", "0"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--max-evaluations 0"), "{err}");
    assert!(!out.join("fit.json").exists());
    // A budget below one CMA-ES generation ran no simulation and wrote a fit of J = inf.
    let o = fit_with(&out, &["--max-evaluations", "5", "--method", "cmaes"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("smaller than one batch"), "{err}");
    assert!(!out.join("fit.json").exists());
    let _ = std::fs::remove_dir_all(out);
}

/// Regression: `fit --resume` before the first checkpoint failed, where montecarlo starts
/// afresh; now both start afresh and say so.
#[test]
fn fit_resume_without_a_checkpoint_starts_afresh() {
    let out = std::env::temp_dir().join(format!("stance-fit-fresh-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = fit_with(&out, &["--max-evaluations", "20", "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to resume"));
    assert!(out.join("fit.json").exists());
    let _ = std::fs::remove_dir_all(out);
}

/// Regression: two fits on one --out overwrote each other silently; now the second is
/// refused while the first runs.
#[test]
fn two_fits_cannot_share_a_folder() {
    let out = std::env::temp_dir().join(format!("stance-fit-twice-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut first = Command::new(env!("CARGO_BIN_EXE_stance"))
        .args(["fit", "--quiet", "--max-evaluations", "100000", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first fit holds its folder.
    let start = Instant::now();
    while !out.join("fit_problem.json").exists() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    let second = fit_with(&out, &["--max-evaluations", "20"]);
    let _ = first.kill();
    let _ = first.wait();
    assert!(!second.status.success(), "the second fit ran");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains("another process") && err.contains("--out"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(out);
}

/// Regression: a data set whose values make every simulation fail (here angles in degrees
/// under `inDegrees=no`) ended with "J = 1000000000000.0" and `valid: false`, never saying
/// that every simulation failed or why.
#[test]
fn a_fit_whose_every_simulation_fails_says_so() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("stance-fit-allfail-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let data = root.join("data/synthetic_sidestep");
    let mut yaml = format!(
        "description: every angle read as radians\nmapping: {}\ntrials:\n",
        root.join("data/mappings/opensim_right.yaml").display()
    );
    for k in 1..=3 {
        let ik = std::fs::read_to_string(data.join(format!("trial{k:02}_ik.mot"))).unwrap();
        let name = format!("trial{k:02}");
        std::fs::write(
            dir.join(format!("{name}_ik.mot")),
            ik.replace("inDegrees=yes", "inDegrees=no"),
        )
        .unwrap();
        std::fs::copy(
            data.join(format!("{name}_grf.mot")),
            dir.join(format!("{name}_grf.mot")),
        )
        .unwrap();
        yaml.push_str(&format!(
            "  - {{kinematics: {name}_ik.mot, grf: {name}_grf.mot}}\n"
        ));
    }
    std::fs::write(dir.join("dataset.yaml"), yaml).unwrap();
    let out = dir.join("fit");
    let dataset = dir.join("dataset.yaml");
    let o = fit_with(
        &out,
        &[
            "--max-evaluations",
            "16",
            "--dataset",
            dataset.to_str().unwrap(),
        ],
    );
    assert!(
        !o.status.success(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("every one of the") && err.contains("simulations failed"),
        "{err}"
    );
    assert!(!out.join("fit.json").exists());
    let _ = std::fs::remove_dir_all(dir);
}
