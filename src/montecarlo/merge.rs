//! Joining the shard folders of one Monte Carlo run into the results a single run gives.

use crate::io::write_atomic;
use crate::monitor::Monitor;
use crate::montecarlo::report::{summary_lines, write_report};
use crate::montecarlo::table::{
    check_sequence, differences, read_contents, Manifest, RUN_JSON, SAMPLES_CSV,
};
use crate::montecarlo::Shard;
use std::path::{Path, PathBuf};

/// Joins the shard folders of one run into `out` (the `samples.csv` a single run gives,
/// its `run.json` and the report); returns the path of the report.
pub fn merge(out: &Path, shard_dirs: &[PathBuf], monitor: &dyn Monitor) -> crate::Result<PathBuf> {
    merge_shards(out, shard_dirs, monitor).map_err(crate::Error::Config)
}

fn merge_shards(
    out: &Path,
    shard_dirs: &[PathBuf],
    monitor: &dyn Monitor,
) -> Result<PathBuf, String> {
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
    let mut text = head;
    for i in 0..n {
        text.push_str(&all_rows[(i % of) as usize][(i / of) as usize]);
    }
    write_atomic(&csv, text)?;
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
    monitor.note(&format!(
        "merged {of} shards, {n} samples, into {}",
        csv.display()
    ));
    let summary = write_report(out, &merged, None)?;
    for line in summary_lines(&summary, out) {
        monitor.note(&line);
    }
    Ok(out.join("summary.md"))
}
