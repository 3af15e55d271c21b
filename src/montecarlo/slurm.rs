//! A Slurm batch script for a Monte Carlo run: a job array of shards, then the merge.

use crate::fit::fitted_parameters;
use crate::montecarlo::run::{check_options, MonteCarloOptions};
use std::path::{Path, PathBuf};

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
pub fn slurm_script(opts: &MonteCarloOptions, shards: u64, cpus: usize) -> crate::Result<String> {
    script_text(opts, shards, cpus).map_err(crate::Error::Config)
}

fn script_text(opts: &MonteCarloOptions, shards: u64, cpus: usize) -> Result<String, String> {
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
    if opts.allow_unphysical {
        extra.push_str(" --allow-unphysical");
    }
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
