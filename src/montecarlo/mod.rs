//! Monte Carlo of knee loads (McLean, Su & van den Bogert 2003, Fig. 8): many simulations
//! with the fitted controls from perturbed heel-strike states, and the distribution of
//! the peak anterior drawer force, valgus moment and internal rotation moment.
//!
//! Determinism: sample `i` draws its perturbation from a generator seeded by the run
//! seed and `i` only ([`crate::rng::SampleRng::for_sample`]), and every sample is simulated
//! from scratch, so a sample's row does not depend on the thread count, the order in
//! which samples run, or the shards a run is split into. Rows are written in index
//! order, chunk by chunk.

pub mod merge;
pub mod report;
pub mod run;
pub mod sampler;
pub mod slurm;
pub mod table;

pub use merge::merge;
pub use run::{run, MonteCarloOptions};
pub use sampler::{Perturbed, Sampler};
pub use slurm::slurm_script;
pub use table::{differences, Config, Manifest, SampleOutcome, SampleResult, Shard};

pub use crate::simulation::failure_kind;
use crate::simulation::study_peaks;
use crate::simulation::Scenario;
use rayon::prelude::*;
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::Dynamics;
use std::panic::AssertUnwindSafe;

/// Initial speed (rad/s, m/s) given to every perturbed speed of a sample named by the
/// `fail_samples` test hook: absurd, so the simulation fails.
pub const ABSURD_SPEED: f64 = 1e200;

/// Samples per chunk (each chunk is simulated in parallel, then written in index
/// order): at least 256, and 16 per thread.
pub fn chunk_size(threads: usize) -> u64 {
    256.max(16 * threads as u64)
}

/// One worker's simulator and buffers (one per thread).
pub struct Worker<'a, D: Dynamics> {
    sim: Simulator<'a, D>,
    traj: Trajectory,
    q: Vec<f64>,
    u: Vec<f64>,
}

/// A Monte Carlo study: the fitted scenario, its sampler and the run's settings.
pub struct Study<'p, 'a, D: Dynamics> {
    pub scenario: &'p Scenario<'a, D>,
    pub sampler: &'p Sampler,
    /// Fitted parameters, `Layout` order.
    pub parameters: &'p [f64],
    pub seed: u64,
    pub sd_scale: f64,
    /// Test hook: these samples get [`ABSURD_SPEED`] on every perturbed speed.
    pub fail_samples: &'p [u64],
}

impl<'a, D: Dynamics> Study<'_, 'a, D> {
    pub fn worker(&self) -> Worker<'a, D> {
        Worker {
            sim: self.scenario.simulator(),
            traj: Trajectory::default(),
            q: vec![],
            u: vec![],
        }
    }

    /// Draws, simulates and measures sample `index`. A failed simulation (or a panic
    /// inside it) is a failed sample, never an error of the run.
    pub fn sample(&self, w: &mut Worker<'a, D>, index: u64) -> SampleResult {
        let mut delta = vec![];
        self.sampler
            .draw(self.seed, index, self.sd_scale, &mut delta);
        self.sampler.state(&delta, &mut w.q, &mut w.u);
        if self.fail_samples.contains(&index) {
            for v in self.sampler.vars.iter().filter(|v| v.speed) {
                w.u[v.coordinate] = ABSURD_SPEED;
            }
        }
        let run = std::panic::catch_unwind(AssertUnwindSafe(|| {
            self.scenario
                .simulate(&mut w.sim, self.parameters, &w.q, &w.u, &mut w.traj)
        }));
        let outcome = match run {
            Ok(Ok(())) => match study_peaks(&w.traj) {
                Some(p) => SampleOutcome::Ok(p),
                None => SampleOutcome::Failed {
                    kind: "NonFiniteKneeLoad".into(),
                    reason: "the knee loads are missing or not finite".into(),
                },
            },
            Ok(Err(e)) => SampleOutcome::Failed {
                kind: failure_kind(&e),
                reason: e.to_string(),
            },
            Err(payload) => {
                // The simulator may be left inconsistent: start the worker afresh.
                *w = self.worker();
                let text = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic".into());
                SampleOutcome::Failed {
                    kind: "Panic".into(),
                    reason: format!("the simulation panicked: {text}"),
                }
            }
        };
        SampleResult {
            index,
            outcome,
            delta,
        }
    }

    /// Runs the samples `start..` of `shard` of `n` in the current rayon pool, chunk by
    /// chunk (`chunk` samples, default [`chunk_size`]): each chunk in parallel, then
    /// handed to `sink` in index order. The chunk size changes nothing in the results.
    /// `on_sample` is called (from any thread) as each sample finishes.
    pub fn run(
        &self,
        shard: Shard,
        n: u64,
        start: u64,
        chunk: Option<u64>,
        on_sample: &(dyn Fn() + Sync),
        mut sink: impl FnMut(&[SampleResult]) -> Result<(), String>,
    ) -> Result<(), String> {
        let count = shard.count(n);
        let chunk = chunk
            .unwrap_or_else(|| chunk_size(rayon::current_num_threads()))
            .max(1);
        let mut j = start;
        while j < count {
            let end = (j + chunk).min(count);
            let results: Vec<SampleResult> = (j..end)
                .into_par_iter()
                .map_init(
                    || self.worker(),
                    |w, jj| {
                        let r = self.sample(w, shard.index(jj));
                        on_sample();
                        r
                    },
                )
                .collect();
            sink(&results)?;
            j = end;
        }
        Ok(())
    }
}
