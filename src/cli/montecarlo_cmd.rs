//! `stance montecarlo` and `stance merge`: the Monte Carlo of knee loads (the paper's
//! Fig. 8) in parallel with a progress bar, streamed to disk so that an interrupted run
//! resumes, split into shards for clusters (with a Slurm job-array script), and merged.
//!
//! A run folder holds `run.json` (the configuration, written at the start), `samples.csv`
//! (one row per sample in index order, appended and synced chunk by chunk) and, once the
//! run is complete, `summary.md`, `percentiles.csv` and `histograms.png`.

use crate::cli::check::load;
use crate::cli::fit_cmd::speed_filter_flag;
use crate::cli::output::write_atomic;
use crate::cli::validate_cmd::{fit_speed_filter_note, fitted_parameters};
use crate::fit::cost::Problem;
use crate::montecarlo::report::{print_summary, write_report, Timing};
use crate::montecarlo::table::{
    check_sequence, differences, format_row, hash_f64, header, read_contents, Manifest,
    PerturbedEntry, ResultsFile, FORMAT, RUN_JSON, SAMPLES_CSV,
};
use crate::montecarlo::{Config, SampleOutcome, Sampler, Shard, Study};
use crate::trials::{read_dataset_with, Target};
use indicatif::{ProgressBar, ProgressStyle};
use stance_model::Model;
use stance_runtime::Dynamics;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// What a Monte Carlo run is asked to do.
#[derive(Debug, Clone)]
pub struct MonteCarloOptions {
    /// Samples of the whole run (all shards).
    pub n: u64,
    /// The fit's `fit.json`.
    pub fit: PathBuf,
    pub dataset: PathBuf,
    pub model: PathBuf,
    pub seed: u64,
    pub shard: Shard,
    pub out: PathBuf,
    /// Continue the run in `out` (starts afresh when there is none).
    pub resume: bool,
    /// Worker threads; all cores when `None`.
    pub threads: Option<usize>,
    /// Factor on every between-trial SD.
    pub sd_scale: f64,
    /// Test hook: samples given absurd initial speeds, so that they fail.
    pub fail_samples: Vec<u64>,
    /// No progress bar or progress lines.
    pub quiet: bool,
    /// Samples per chunk written at once (default [`crate::montecarlo::chunk_size`]);
    /// changes nothing in the results.
    pub chunk: Option<u64>,
    /// `--speed-filter-hz`: overrides the data set's `speed_filter_hz`.
    pub speed_filter_hz: Option<f64>,
}

impl Default for MonteCarloOptions {
    fn default() -> MonteCarloOptions {
        MonteCarloOptions {
            n: 100_000,
            fit: crate::cli::fit_cmd::default_out().join("fit.json"),
            dataset: crate::cli::synth_cmd::default_out().join("dataset.yaml"),
            model: crate::cli::simulate_cmd::default_model(),
            seed: 1,
            shard: Shard::WHOLE,
            out: default_out(),
            resume: false,
            threads: None,
            sd_scale: 1.0,
            fail_samples: vec![],
            quiet: false,
            chunk: None,
            speed_filter_hz: None,
        }
    }
}

/// Default results folder.
pub fn default_out() -> PathBuf {
    PathBuf::from("results/montecarlo")
}

fn check_options(o: &MonteCarloOptions) -> Result<(), String> {
    if o.n == 0 {
        return Err("--n must be at least 1".into());
    }
    if !(o.sd_scale.is_finite() && o.sd_scale >= 0.0) {
        return Err(format!(
            "--sd-scale {} must be a finite number >= 0",
            o.sd_scale
        ));
    }
    if o.threads == Some(0) {
        return Err("--threads must be at least 1".into());
    }
    Ok(())
}

/// Runs (or resumes) a Monte Carlo run; returns the path of its `summary.md`.
pub fn run(opts: &MonteCarloOptions) -> Result<PathBuf, String> {
    check_options(opts)?;
    let model = load(&opts.model)?;
    let x = fitted_parameters(&opts.fit)?;
    struct Go<'a>(&'a MonteCarloOptions, &'a Model, &'a [f64]);
    impl stance_generated::Visitor for Go<'_> {
        type Output = Result<PathBuf, String>;
        fn visit<D: Dynamics>(self, d: &D) -> Self::Output {
            run_with(self.0, self.1, d, self.2)
        }
    }
    if !stance_generated::is_generated(&model.name) {
        println!(
            "note: no generated code for model '{}'; simulating with the generic dynamics",
            model.name
        );
    }
    stance_generated::visit_or_generic(&model, Go(opts, &model, &x))?
}

/// The mean heel-strike state and every perturbed variable's name, mean and SD, hashed.
fn state_hash(s: &Sampler) -> String {
    let mut v = s.q0.clone();
    v.extend(&s.u0);
    for p in &s.vars {
        v.extend([p.coordinate as f64, p.speed as u8 as f64, p.mean, p.sd]);
    }
    hash_f64(&v)
}

/// A note when the fit was made from another data set than the one given.
fn fit_dataset_note(fit: &Path, dataset: &Path) -> Option<String> {
    let text = std::fs::read_to_string(fit).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let theirs = PathBuf::from(v["dataset"].as_str()?);
    let same = match (theirs.canonicalize(), dataset.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => theirs == dataset,
    };
    (!same).then(|| {
        format!(
            "note: {} was fitted to {}, the heel-strike states come from {}",
            fit.display(),
            theirs.display(),
            dataset.display()
        )
    })
}

fn progress_bar(total: u64, done: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} samples  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done);
    bar.reset_eta();
    bar
}

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

fn run_with<D: Dynamics>(
    opts: &MonteCarloOptions,
    model: &Model,
    dynamics: &D,
    x: &[f64],
) -> Result<PathBuf, String> {
    if !model.frames.iter().any(|f| f.name == "knee_load") {
        return Err(format!(
            "model '{}' has no 'knee_load' frame: there are no knee loads to study",
            model.name
        ));
    }
    let filter = speed_filter_flag(opts.speed_filter_hz)?;
    let (dataset, _, trials) = read_dataset_with(model, &opts.dataset, filter)?;
    let target = Target::new(trials)?;
    let problem = Problem::new(model, dynamics, &target, dataset.run_config(model));
    if x.len() != problem.layout.len() {
        return Err(format!(
            "{}: the fit has {} parameters, model '{}' needs {}",
            opts.fit.display(),
            x.len(),
            model.name,
            problem.layout.len()
        ));
    }
    let sampler = Sampler::new(model, &problem.q0, &problem.u0, &target.trials)?;
    let mut fail_samples = opts.fail_samples.clone();
    fail_samples.sort_unstable();
    fail_samples.dedup();
    let manifest = Manifest {
        format: FORMAT.into(),
        config: Config {
            seed: opts.seed,
            n: opts.n,
            shard: opts.shard,
            sd_scale: opts.sd_scale,
            model: model.name.clone(),
            duration_s: problem.base.duration,
            parameters_fnv1a64: hash_f64(x),
            state_fnv1a64: state_hash(&sampler),
            fail_samples: fail_samples.clone(),
        },
        data: if dataset.synthetic {
            "SYNTHETIC"
        } else {
            "measured"
        }
        .into(),
        synthetic: dataset.synthetic,
        dataset: opts.dataset.display().to_string(),
        dataset_description: dataset.description.clone(),
        speed_filter_hz: dataset.speed_filter_hz,
        locked_coordinates: dataset.lock.clone(),
        fit: opts.fit.display().to_string(),
        model_file: opts.model.display().to_string(),
        trials: target.trials.len(),
        parameters: x.to_vec(),
        perturbed: sampler.vars.iter().map(PerturbedEntry::new).collect(),
    };
    let notes = [
        fit_dataset_note(&opts.fit, &opts.dataset),
        fit_speed_filter_note(&opts.fit, dataset.speed_filter_hz),
    ];
    for note in notes.iter().flatten() {
        println!("{note}");
    }

    // The folder: lock the results file, check what is there, then (re)start or resume.
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    let csv = out.join(SAMPLES_CSV);
    let json = out.join(RUN_JSON);
    let mut file = ResultsFile::open(&csv)?;
    let rows_there = file.existing.rows.len();
    if rows_there > 0 && !opts.resume {
        return Err(format!(
            "{} already holds {rows_there} samples: pass --resume to continue that run, or choose another --out",
            csv.display()
        ));
    }
    let resuming = opts.resume && json.exists();
    if resuming {
        let old = Manifest::read(&json)?;
        let diff = differences(&old.config, &manifest.config_as_stored(), false);
        if !diff.is_empty() {
            return Err(format!(
                "cannot resume {}: its run had another configuration ({}); choose another --out or give the same options",
                out.display(),
                diff.join("; ")
            ));
        }
    } else {
        if rows_there > 0 {
            return Err(format!(
                "cannot resume {}: {} is missing, so its configuration cannot be checked",
                csv.display(),
                json.display()
            ));
        }
        write_atomic(&json, &manifest.to_json())?;
    }
    let head = header(&sampler.vars);
    let done = file.prepare(&head, opts.shard, opts.n, resuming, &csv)?;
    let total = opts.shard.count(opts.n);
    let label = if dataset.synthetic {
        "SYNTHETIC data"
    } else {
        "measured data"
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(|e| format!("cannot start the worker threads: {e}"))?;
    let threads = pool.current_num_threads();
    println!(
        "Monte Carlo: {} samples (shard {} of a run of {}), seed {}, SD x {}, from the mean heel-strike state of {} trials of {} ({label}); {} variables perturbed; {} threads; results in {}",
        total,
        opts.shard,
        opts.n,
        opts.seed,
        opts.sd_scale,
        target.trials.len(),
        opts.dataset.display(),
        sampler.vars.len(),
        threads,
        out.display()
    );
    if done > 0 {
        println!("resuming after {done} samples already in {}", csv.display());
    }

    let study = Study {
        problem: &problem,
        sampler: &sampler,
        parameters: x,
        seed: opts.seed,
        sd_scale: opts.sd_scale,
        fail_samples: &fail_samples,
    };
    let bar = progress_bar(total, done, opts.quiet);
    let log_lines = bar.is_hidden() && !opts.quiet;
    let finished = AtomicU64::new(0);
    let mut failed = 0u64;
    let start = Instant::now();
    let mut last_log = Instant::now();
    let mut rows = String::new();
    pool.install(|| {
        study.run(
            opts.shard,
            opts.n,
            done,
            opts.chunk,
            &|| {
                finished.fetch_add(1, Ordering::Relaxed);
                bar.inc(1);
            },
            |chunk| {
                rows.clear();
                for r in chunk {
                    format_row(r, &sampler.vars, &mut rows);
                    if matches!(r.outcome, SampleOutcome::Failed { .. }) {
                        failed += 1;
                    }
                }
                file.append(&rows, chunk.len() as u64, &csv)?;
                bar.set_message(format!("{failed} failed"));
                // Without a terminal (cluster logs): a progress line every 30 s.
                let now_done = file.done;
                if log_lines
                    && (last_log.elapsed() > Duration::from_secs(30) || now_done == total)
                {
                    last_log = Instant::now();
                    let new = finished.load(Ordering::Relaxed) as f64;
                    let rate = new / start.elapsed().as_secs_f64().max(1e-9);
                    eprintln!(
                        "montecarlo: {now_done}/{total} samples, {rate:.2} samples/s, ETA {}, {failed} failed",
                        hms((total - now_done) as f64 / rate.max(1e-9))
                    );
                }
                Ok(())
            },
        )
    })?;
    bar.finish();
    let seconds = start.elapsed().as_secs_f64();
    let new = finished.load(Ordering::Relaxed);
    println!(
        "{new} samples simulated in {seconds:.1} s: {:.2} samples/s on {threads} threads",
        new as f64 / seconds.max(1e-9)
    );
    let stored = Manifest::read(&json)?;
    let summary = write_report(
        out,
        &stored,
        (new > 0).then_some(Timing {
            samples: new,
            seconds,
            threads,
        }),
    )?;
    print_summary(&summary, out);
    Ok(out.join("summary.md"))
}

/// Joins the shard folders of one run into `out` (the `samples.csv` a single run gives,
/// its `run.json` and the report); returns the path of the report.
pub fn merge(out: &Path, shard_dirs: &[PathBuf]) -> Result<PathBuf, String> {
    if shard_dirs.is_empty() {
        return Err("give the shard folders to merge".into());
    }
    let mut shards: Vec<(Manifest, PathBuf)> = vec![];
    for d in shard_dirs {
        shards.push((Manifest::read(&d.join(RUN_JSON))?, d.clone()));
    }
    let first = shards[0].0.config.clone();
    for (m, d) in &shards[1..] {
        let diff = differences(&first, &m.config, true);
        if !diff.is_empty() {
            return Err(format!(
                "{} and {} are shards of different runs: {}",
                shard_dirs[0].display(),
                d.display(),
                diff.join("; ")
            ));
        }
        if m.config.shard.of != first.shard.of {
            return Err(format!(
                "{} is shard {} but {} is shard {}: not the same split",
                d.display(),
                m.config.shard,
                shard_dirs[0].display(),
                first.shard
            ));
        }
    }
    let of = first.shard.of;
    shards.sort_by_key(|(m, _)| m.config.shard.k);
    for w in shards.windows(2) {
        if w[0].0.config.shard.k == w[1].0.config.shard.k {
            return Err(format!(
                "{} and {} are both shard {}",
                w[0].1.display(),
                w[1].1.display(),
                w[0].0.config.shard
            ));
        }
    }
    let missing: Vec<String> = (1..=of)
        .filter(|k| !shards.iter().any(|(m, _)| m.config.shard.k == *k))
        .map(|k| format!("{k}/{of}"))
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "shards missing: {} (give all {of} shard folders)",
            missing.join(", ")
        ));
    }
    let n = first.n;
    let mut head: Option<String> = None;
    let mut all_rows = vec![];
    for (m, d) in &shards {
        let csv = d.join(SAMPLES_CSV);
        let mut f = std::fs::File::open(&csv)
            .map_err(|e| format!("{}: cannot open: {e}", csv.display()))?;
        let c = read_contents(&mut f, &csv)?;
        match &head {
            None => head = Some(c.header.clone()),
            Some(h) if *h != c.header => {
                return Err(format!(
                    "{}: its columns differ from {}'s",
                    csv.display(),
                    shards[0].1.display()
                ))
            }
            _ => {}
        }
        let done = check_sequence(&c.rows, m.config.shard, n, &csv)?;
        let want = m.config.shard.count(n);
        if done != want {
            return Err(format!(
                "{}: shard {} is incomplete ({done} of {want} samples); finish it with `stance montecarlo ... --shard {} --out {} --resume`",
                csv.display(),
                m.config.shard,
                m.config.shard,
                d.display()
            ));
        }
        all_rows.push(c.rows);
    }
    let head = head.unwrap_or_default();
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create: {e}", out.display()))?;
    if let Ok(o) = out.canonicalize() {
        if let Some((_, d)) = shards
            .iter()
            .find(|(_, d)| d.canonicalize().is_ok_and(|d| d == o))
        {
            return Err(format!(
                "{}: the output folder is one of the shards; merge into another folder",
                d.display()
            ));
        }
    }
    let mut merged = shards[0].0.clone();
    merged.config.shard = Shard::WHOLE;
    let json = out.join(RUN_JSON);
    if json.exists() {
        if let Ok(old) = Manifest::read(&json) {
            let diff = differences(&old.config, &merged.config, false);
            if !diff.is_empty() {
                return Err(format!(
                    "{} holds another run ({}); merge into another folder",
                    out.display(),
                    diff.join("; ")
                ));
            }
        }
    }
    // Sample i is row i / N of shard i % N + 1.
    let csv = out.join(SAMPLES_CSV);
    let tmp = out.join(format!(".{SAMPLES_CSV}.{}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        w.write_all(head.as_bytes())?;
        for i in 0..n {
            let rows = &all_rows[(i % of) as usize];
            w.write_all(rows[(i / of) as usize].as_bytes())?;
        }
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: cannot write: {e}", tmp.display())
    })?;
    std::fs::rename(&tmp, &csv)
        .map_err(|e| format!("{}: cannot move the output into place: {e}", csv.display()))?;
    // run.json as a single run writes it: shard 1's file with its shard made 1/1 (the
    // text itself, so that no number goes through a parse and print).
    let first_json = shards[0].1.join(RUN_JSON);
    let text = std::fs::read_to_string(&first_json)
        .map_err(|e| format!("{}: cannot read: {e}", first_json.display()))?;
    let from = format!("\"shard\": \"{}\"", shards[0].0.config.shard);
    let text = if text.matches(&from).count() == 1 {
        text.replace(&from, "\"shard\": \"1/1\"")
    } else {
        merged.to_json()
    };
    write_atomic(&json, &text)?;
    println!("merged {of} shards, {n} samples, into {}", csv.display());
    let summary = write_report(out, &merged, None)?;
    print_summary(&summary, out);
    Ok(out.join("summary.md"))
}

/// A path for a shell script: single-quoted.
fn sh(p: &str) -> String {
    format!("'{}'", p.replace('\'', r"'\''"))
}

fn absolute(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}

/// A Slurm batch script that runs the run of `opts` as a job array of `shards` tasks
/// (shard K into `OUT/shard-K`, `cpus` threads each, resumable) and then merges them
/// into `OUT`. Submit it with `bash SCRIPT`.
pub fn slurm_script(opts: &MonteCarloOptions, shards: u64, cpus: usize) -> Result<String, String> {
    check_options(opts)?;
    if shards == 0 || shards > opts.n {
        return Err(format!(
            "--slurm-script {shards}: give 1 to {} shards (at most one per sample)",
            opts.n
        ));
    }
    for (what, p) in [
        ("--fit", &opts.fit),
        ("--dataset", &opts.dataset),
        ("--model", &opts.model),
    ] {
        if !p.is_file() {
            return Err(format!("{what} {}: no such file", p.display()));
        }
    }
    fitted_parameters(&opts.fit)?;
    let exe =
        std::env::current_exe().map_err(|e| format!("cannot find the stance executable: {e}"))?;
    let a = |p: &Path| sh(&absolute(p).display().to_string());
    let out = a(&opts.out);
    let per = opts.n.div_ceil(shards);
    let mut extra = String::new();
    if let Some(hz) = opts.speed_filter_hz {
        extra.push_str(&format!(" --speed-filter-hz {hz}"));
    }
    for i in &opts.fail_samples {
        extra.push_str(&format!(" --fail-sample {i}"));
    }
    Ok(format!(
        r#"#!/bin/bash
# Monte Carlo of knee loads with stance: {n} samples in {shards} shards of at most {per}
# (shard K runs the samples i with i % {shards} == K - 1), then `stance merge`.
#
# Submit from a login node with:   bash THIS_SCRIPT
# It submits a job array (one task per shard, {cpus} threads each) and a merge job that
# starts when every task has succeeded. Tasks resume where they stopped (--resume), so a
# task that hit its time limit or was requeued is simply resubmitted:
#   sbatch --array=K --output=... THIS_SCRIPT shard     (then: sbatch THIS_SCRIPT merge)
# Set the time limit below from the samples/s a short run reports on your nodes
# (a shard takes about {per} / (samples/s) seconds).
#SBATCH --job-name=stance-mc
#SBATCH --cpus-per-task={cpus}
#SBATCH --time=24:00:00
#SBATCH --requeue
set -euo pipefail

STANCE={exe}
OUT={out}
SHARDS={shards}

case "${{1:-submit}}" in
  submit)
    mkdir -p "$OUT"
    array=$(sbatch --parsable --array=1-"$SHARDS" --output="$OUT/slurm-shard-%A_%a.out" "$0" shard)
    array=${{array%%;*}}
    sbatch --dependency=afterok:"$array" --cpus-per-task=1 --output="$OUT/slurm-merge-%j.out" "$0" merge
    echo "submitted job array $array ($SHARDS shards) and the merge after it; results in $OUT"
    ;;
  shard)
    K=$SLURM_ARRAY_TASK_ID
    exec "$STANCE" montecarlo --n {n} --seed {seed} --sd-scale {sd} \
      --fit {fit} \
      --dataset {dataset} \
      --model {model} \
      --shard "$K/$SHARDS" --out "$OUT/shard-$K" --threads "${{SLURM_CPUS_PER_TASK:-1}}" --resume{extra}
    ;;
  merge)
    dirs=()
    for K in $(seq 1 "$SHARDS"); do dirs+=("$OUT/shard-$K"); done
    exec "$STANCE" merge "$OUT" "${{dirs[@]}}"
    ;;
  *)
    echo "usage: bash $0 [submit|shard|merge]" >&2
    exit 2
    ;;
esac
"#,
        n = opts.n,
        exe = sh(&exe.display().to_string()),
        seed = opts.seed,
        sd = opts.sd_scale,
        fit = a(&opts.fit),
        dataset = a(&opts.dataset),
        model = a(&opts.model),
    ))
}
