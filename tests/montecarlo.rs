//! `stance montecarlo` and `stance merge` end to end: results independent of threads,
//! shards and interruptions; the sampler's statistics; the unperturbed run; failures.

use stance::fit::Problem;
use stance::io::read_controls;
use stance::montecarlo::table::{parse_row, split_fields, Row};
use stance::montecarlo::Sampler;
use stance::simulation::Layout;
use stance::trials::{read_dataset, Target};
use stance_model::Model;
use stance_runtime::config::RunConfig;
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::Dynamics;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// Samples of the shared runs: a few chunks' worth with `--chunk 4`.
const N: u64 = 32;
const SEED: u64 = 11;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("stance-mc-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.parent().unwrap()).unwrap();
    d
}

fn model() -> Model {
    Model::load(Path::new(ROOT).join("model/mclean2003.yaml")).unwrap()
}

fn dataset() -> PathBuf {
    Path::new(ROOT).join("data/synthetic_sidestep/dataset.yaml")
}

/// The parameters of the bundled controls (the SYNTHETIC data's truth), `Layout` order.
fn parameters(model: &Model) -> Vec<f64> {
    let cfg = read_controls(&Path::new(ROOT).join("data/sidestep/controls.yaml"), model)
        .unwrap()
        .run_config(model);
    Layout::new(model).extract(&cfg)
}

/// A tiny fit.json holding those parameters.
fn fit_json() -> &'static Path {
    static FIT: OnceLock<PathBuf> = OnceLock::new();
    FIT.get_or_init(|| {
        let d = dir("fit");
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("fit.json");
        let x = parameters(&model());
        std::fs::write(&p, serde_json::json!({ "parameters": x }).to_string()).unwrap();
        p
    })
}

fn montecarlo(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stance"));
    c.arg("montecarlo")
        .arg("--fit")
        .arg(fit_json())
        .arg("--dataset")
        .arg(dataset())
        .arg("--out")
        .arg(out)
        .args(["--quiet", "--seed", &SEED.to_string()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn ok(o: Output) -> Output {
    assert!(
        o.status.success(),
        "stance failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn fails(o: Output) -> String {
    assert!(!o.status.success(), "stance should have failed");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The two files are byte-identical (else: the first line that differs).
fn assert_same(a: &Path, b: &Path) {
    let (x, y) = (read(a), read(b));
    if x != y {
        let (x, y) = (String::from_utf8_lossy(&x), String::from_utf8_lossy(&y));
        let line = x.lines().zip(y.lines()).position(|(p, q)| p != q);
        panic!(
            "{} and {} differ ({} and {} bytes); first at line {:?}:\n{:?}\n{:?}",
            a.display(),
            b.display(),
            x.len(),
            y.len(),
            line.map(|l| l + 1),
            line.and_then(|l| x.lines().nth(l)),
            line.and_then(|l| y.lines().nth(l)),
        );
    }
}

fn rows(out: &Path) -> Vec<Row> {
    let text = String::from_utf8(read(&out.join("samples.csv"))).unwrap();
    let mut lines = text.lines();
    let columns = split_fields(lines.next().unwrap()).len();
    lines.map(|l| parse_row(l, columns).unwrap()).collect()
}

/// The uninterrupted single run on 2 threads every other run is compared with.
fn reference() -> &'static Path {
    static REF: OnceLock<PathBuf> = OnceLock::new();
    REF.get_or_init(|| {
        let out = dir("reference");
        ok(montecarlo(&out, &["--n", &N.to_string(), "--threads", "2"])
            .output()
            .unwrap());
        out
    })
}

#[test]
fn one_thread_and_two_threads_write_identical_files() {
    let out = dir("one_thread");
    ok(montecarlo(&out, &["--n", &N.to_string(), "--threads", "1"])
        .output()
        .unwrap());
    let r = reference();
    assert_same(&out.join("samples.csv"), &r.join("samples.csv"));
    assert_same(&out.join("run.json"), &r.join("run.json"));
    let rows = rows(r);
    assert_eq!(rows.len() as u64, N);
    assert!(rows.iter().enumerate().all(|(i, r)| r.index == i as u64));
    // The perturbations make the samples differ.
    let peaks: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.peaks)
        .map(|p| p[0].value)
        .collect();
    assert!(peaks.len() as u64 > N / 2);
    assert!(peaks.windows(2).any(|w| w[0] != w[1]));
    for f in ["summary.md", "percentiles.csv", "histograms.png"] {
        assert!(r.join(f).exists(), "{f} missing");
    }
    let summary = String::from_utf8(read(&r.join("summary.md"))).unwrap();
    assert!(summary.contains("SYNTHETIC"));
    assert!(summary.contains(&format!("| seed | {SEED} |")));
}

#[test]
fn four_shards_merge_into_the_single_run() {
    let base = dir("shards");
    let shard_dirs: Vec<PathBuf> = (1..=4).map(|k| base.join(format!("shard-{k}"))).collect();
    for (k, d) in shard_dirs.iter().enumerate() {
        let shard = format!("{}/4", k + 1);
        ok(montecarlo(
            d,
            &["--n", &N.to_string(), "--threads", "1", "--shard", &shard],
        )
        .output()
        .unwrap());
        let r = rows(d);
        assert_eq!(r.len() as u64, N / 4);
        assert!(r.iter().all(|r| r.index % 4 == k as u64));
    }
    let merged = base.join("merged");
    let merge = |out: &Path, dirs: &[PathBuf]| {
        Command::new(env!("CARGO_BIN_EXE_stance"))
            .arg("merge")
            .arg(out)
            .args(dirs)
            .output()
            .unwrap()
    };
    // Any order of the folders.
    let mut shuffled = shard_dirs.clone();
    shuffled.reverse();
    ok(merge(&merged, &shuffled));
    let r = reference();
    assert_same(&merged.join("samples.csv"), &r.join("samples.csv"));
    assert_same(&merged.join("run.json"), &r.join("run.json"));
    assert!(merged.join("summary.md").exists() && merged.join("histograms.png").exists());

    // A missing shard, a repeated shard, an incomplete shard, a shard of another run.
    let e = fails(merge(&base.join("m2"), &shard_dirs[..3]));
    assert!(e.contains("missing: 4/4"), "{e}");
    let e = fails(merge(
        &base.join("m3"),
        &[shard_dirs[0].clone(), shard_dirs[0].clone()],
    ));
    assert!(e.contains("both shard 1/4"), "{e}");
    let cut = base.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::copy(shard_dirs[3].join("run.json"), cut.join("run.json")).unwrap();
    let text = String::from_utf8(read(&shard_dirs[3].join("samples.csv"))).unwrap();
    let keep: Vec<&str> = text.split_inclusive('\n').collect();
    std::fs::write(cut.join("samples.csv"), keep[..keep.len() - 1].concat()).unwrap();
    let mut dirs = shard_dirs[..3].to_vec();
    dirs.push(cut);
    let e = fails(merge(&base.join("m4"), &dirs));
    assert!(e.contains("incomplete"), "{e}");
    let other = base.join("other-scale");
    ok(montecarlo(
        &other,
        &["--n", &N.to_string(), "--shard", "4/4", "--sd-scale", "0.9"],
    )
    .output()
    .unwrap());
    let mut dirs = shard_dirs[..3].to_vec();
    dirs.push(other);
    let e = fails(merge(&base.join("m5"), &dirs));
    assert!(
        e.contains("different runs") && e.contains("sd_scale"),
        "{e}"
    );
}

fn complete_rows(csv: &Path) -> usize {
    std::fs::read(csv)
        .map(|b| b.iter().filter(|&&c| c == b'\n').count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_file() {
    let out = dir("killed");
    let csv = out.join("samples.csv");
    let args = ["--n", &N.to_string(), "--threads", "1", "--chunk", "4"];
    let mut child = montecarlo(&out, &args).spawn().unwrap();
    let start = Instant::now();
    while complete_rows(&csv) < 8 && start.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let done = complete_rows(&csv);
    assert!(done >= 8, "no rows written before the kill");
    assert!(
        (done as u64) < N,
        "the run finished before it was killed; the test proves nothing"
    );
    // As if killed in the middle of writing a row.
    let mut bytes = read(&csv);
    bytes.extend_from_slice(format!("{done},ok,,,12.5").as_bytes());
    std::fs::write(&csv, bytes).unwrap();

    // Without --resume the rows are not overwritten; with another configuration the
    // run does not resume.
    let e = fails(montecarlo(&out, &args).output().unwrap());
    assert!(e.contains("--resume"), "{e}");
    let e = fails(
        montecarlo(
            &out,
            &["--n", &N.to_string(), "--sd-scale", "0.5", "--resume"],
        )
        .output()
        .unwrap(),
    );
    assert!(e.contains("sd_scale"), "{e}");

    let o = ok(montecarlo(&out, &[&args[..], &["--resume"]].concat())
        .output()
        .unwrap());
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(
        printed.contains(&format!("resuming after {done} samples")),
        "{printed}"
    );
    assert_same(&csv, &reference().join("samples.csv"));
}

/// Mean heel-strike state of the trials, as the fit computes it.
fn sampler() -> (Model, Sampler, Vec<stance::trials::Trial>) {
    let model = model();
    let (_, _, trials) = read_dataset(&model, &dataset()).unwrap();
    let n = trials.len() as f64;
    let mean = |u: bool| -> Vec<f64> {
        (0..model.nq())
            .map(|i| {
                trials
                    .iter()
                    .map(|t| if u { t.u0[i] } else { t.q0[i] })
                    .sum::<f64>()
                    / n
            })
            .collect()
    };
    let s = Sampler::new(&model, &mean(false), &mean(true), &trials).unwrap();
    (model, s, trials)
}

#[test]
fn drawn_perturbations_have_the_between_trial_sd() {
    let (model, s, trials) = sampler();
    // Perturbed: the 9 angles and the 12 skeletal speeds; not the wobbling masses nor
    // the pelvis translations' positions.
    let name = |c: usize| model.coordinates[c].name.as_str();
    let angles: Vec<&str> = s
        .vars
        .iter()
        .filter(|v| !v.speed)
        .map(|v| name(v.coordinate))
        .collect();
    let speeds: Vec<&str> = s
        .vars
        .iter()
        .filter(|v| v.speed)
        .map(|v| name(v.coordinate))
        .collect();
    assert_eq!(angles.len(), 9, "{angles:?}");
    assert_eq!(speeds.len(), 12, "{speeds:?}");
    assert!(!angles
        .iter()
        .any(|a| a.starts_with("pelvis_t") && a.len() == 9));
    assert!(!angles.iter().chain(&speeds).any(|a| a.contains("wobble")));
    // The SD is the trials' sample SD.
    for v in &s.vars {
        let x: Vec<f64> = trials
            .iter()
            .map(|t| {
                if v.speed {
                    t.u0[v.coordinate]
                } else {
                    t.q0[v.coordinate]
                }
            })
            .collect();
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let sd = (x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
        assert!((v.sd - sd).abs() <= 1e-12 * sd.max(1e-12), "{}", v.name);
        assert!(v.sd > 0.0, "{} does not vary", v.name);
    }
    let draws = 20_000u64;
    let scale = 0.5;
    let k = s.vars.len();
    let (mut sum, mut sq) = (vec![0.0; k], vec![0.0; k]);
    let mut cross = 0.0;
    let mut delta = vec![];
    for i in 0..draws {
        s.draw(99, i, scale, &mut delta);
        for j in 0..k {
            let z = delta[j] / (s.vars[j].sd * scale);
            sum[j] += z;
            sq[j] += z * z;
        }
        cross += delta[0] * delta[1] / (s.vars[0].sd * s.vars[1].sd * scale * scale);
    }
    let n = draws as f64;
    for j in 0..k {
        let mean = sum[j] / n;
        let sd = ((sq[j] - n * mean * mean) / (n - 1.0)).sqrt();
        // 4.5 standard errors: mean 1/sqrt(n), SD 1/sqrt(2n).
        assert!(
            mean.abs() < 4.5 / n.sqrt(),
            "{}: mean {mean}",
            s.vars[j].name
        );
        assert!(
            (sd - 1.0).abs() < 4.5 / (2.0 * n).sqrt(),
            "{}: SD {sd}",
            s.vars[j].name
        );
    }
    assert!((cross / n).abs() < 4.5 / n.sqrt(), "correlated draws");

    // A sample's draw depends on (seed, index) only; the state is the mean plus it.
    let mut a = vec![];
    let mut b = vec![];
    s.draw(99, 1234, 1.0, &mut a);
    s.draw(99, 7, 1.0, &mut b);
    s.draw(99, 1234, 1.0, &mut b);
    assert_eq!(a, b);
    s.draw(100, 1234, 1.0, &mut b);
    assert_ne!(a, b);
    let (mut q, mut u) = (vec![], vec![]);
    s.state(&a, &mut q, &mut u);
    for (c, coord) in model.coordinates.iter().enumerate() {
        let dq = s.vars.iter().position(|v| !v.speed && v.coordinate == c);
        let du = s.vars.iter().position(|v| v.speed && v.coordinate == c);
        assert_eq!(q[c], s.q0[c] + dq.map_or(0.0, |j| a[j]), "{}", coord.name);
        assert_eq!(u[c], s.u0[c] + du.map_or(0.0, |j| a[j]), "{}", coord.name);
    }
    s.draw(99, 5, 0.0, &mut a);
    assert!(a.iter().all(|d| d.to_bits() == 0), "zero scale gives +0");
}

/// The knee-load peaks of the fitted simulation from the mean state.
fn direct_peaks<D: Dynamics>(model: &Model, d: &D) -> [f64; 6] {
    let (_, _, trials) = read_dataset(model, &dataset()).unwrap();
    let target = Target::new(trials).unwrap();
    let problem = Problem::new(model, d, &target, RunConfig::new(model, 0.0));
    let mut sim = Simulator::new(model, d);
    let mut traj = Trajectory::default();
    problem
        .scenario
        .simulate(
            &mut sim,
            &parameters(model),
            &problem.q0,
            &problem.u0,
            &mut traj,
        )
        .unwrap();
    let p = stance::simulation::study_peaks(&traj).unwrap();
    [
        p[0].value,
        p[0].time_ms,
        p[1].value,
        p[1].time_ms,
        p[2].value,
        p[2].time_ms,
    ]
}

#[test]
fn zero_sd_scale_reproduces_the_fitted_simulation() {
    let out = dir("zero");
    ok(montecarlo(&out, &["--n", "8", "--sd-scale", "0"])
        .output()
        .unwrap());
    let model = model();
    let want = direct_peaks(&model, &stance_generated::Engine::for_model(&model));
    let text = String::from_utf8(read(&out.join("samples.csv"))).unwrap();
    for line in text.lines().skip(1) {
        let f = split_fields(line);
        assert_eq!(f[1], "ok", "{line}");
        let got: Vec<f64> = f[4..10].iter().map(|x| x.parse().unwrap()).collect();
        for (g, w) in got.iter().zip(&want).step_by(2) {
            assert_eq!(g, w, "peak of {line}");
        }
        for (g, w) in got.iter().zip(&want).skip(1).step_by(2) {
            assert!((g - w).abs() < 1e-3, "time of {line}");
        }
        assert!(f[10..].iter().all(|d| d == "0"), "{line}");
    }
    // With the fitted (true) controls the peaks are the bundled run's kind of loads.
    assert!(want[0] > 0.0 && want[4] > 0.0);
}

#[test]
fn failed_samples_are_recorded_and_the_run_completes() {
    let out = dir("fail");
    let o = ok(montecarlo(
        &out,
        &["--n", "8", "--fail-sample", "2", "--fail-sample", "5"],
    )
    .output()
    .unwrap());
    let r = rows(&out);
    assert_eq!(r.len(), 8);
    for row in &r {
        let forced = row.index == 2 || row.index == 5;
        assert_eq!(row.peaks.is_none(), forced, "{row:?}");
        if forced {
            assert!(row.failure_kind.starts_with("Integration."), "{row:?}");
            assert!(!row.reason.is_empty());
        }
    }
    let summary = String::from_utf8(read(&out.join("summary.md"))).unwrap();
    assert!(summary.contains("6 simulated, 2 failed"), "{summary}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("failed: Integration."));

    // Every sample failing (absurd perturbations) still completes with a report.
    let out = dir("fail_all");
    ok(montecarlo(&out, &["--n", "8", "--sd-scale", "1e6"])
        .output()
        .unwrap());
    let r = rows(&out);
    assert_eq!(r.len(), 8);
    assert!(r.iter().all(|r| r.peaks.is_none() && !r.reason.is_empty()));
    let summary = String::from_utf8(read(&out.join("summary.md"))).unwrap();
    assert!(summary.contains("0 simulated, 8 failed"), "{summary}");
}

#[test]
fn slurm_script_runs_the_shards_then_the_merge() {
    let out = dir("slurm");
    let o = ok(montecarlo(
        &out,
        &["--n", "1000", "--slurm-script", "10", "--threads", "4"],
    )
    .output()
    .unwrap());
    let script = String::from_utf8(o.stdout).unwrap();
    for want in [
        "#!/bin/bash",
        "#SBATCH --cpus-per-task=4",
        "SHARDS=10",
        "--array=1-\"$SHARDS\"",
        "--dependency=afterok:",
        "--shard \"$K/$SHARDS\"",
        "--resume",
        "--n 1000 --seed 11",
        " merge \"$OUT\"",
    ] {
        assert!(script.contains(want), "missing {want:?} in\n{script}");
    }
    assert!(
        !out.join("samples.csv").exists(),
        "the script mode runs nothing"
    );
    if let Ok(o) = Command::new("bash")
        .arg("-n")
        .arg("/dev/stdin")
        .stdin(Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write;
            c.stdin.take().unwrap().write_all(script.as_bytes())?;
            c.wait_with_output()
        })
    {
        assert!(o.status.success(), "bash -n rejects the script");
    }
}
