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
