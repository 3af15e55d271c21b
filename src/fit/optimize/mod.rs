//! Bounded minimisation of an expensive objective (milliseconds per evaluation, 10^4 to 10^5
//! evaluations): simulated annealing ([`Anneal`]; Goffe, Ferrier & Rogers 1994, after Corana
//! et al. 1987) and CMA-ES ([`Cmaes`]; Hansen, "The CMA evolution strategy: a tutorial"), behind
//! one interface ([`Minimizer`]; [`Optimizer`] picks the method at run time).
//!
//! - The objective is evaluated in batches ([`Objective`]); [`parallel`] spreads a batch over
//!   the rayon thread pool. The optimisers decide the batches, never the thread count, so a seed
//!   gives the same run on any machine.
//! - Every evaluated point lies inside the bounds.
//! - The random numbers of each annealing move and of each CMA-ES generation come from a
//!   generator seeded by (seed, counter) ([`Stream`]). The whole optimiser state is therefore a plain serde
//!   struct: [`Minimizer::save`] it (atomically, as JSON), [`Minimizer::resume`] it, and the run
//!   continues bit-identically to one that was never interrupted. Floating-point numbers that a
//!   JSON number would not carry exactly (serde_json's default float parser is not always
//!   correctly rounded; JSON has no inf or NaN) are stored as strings such as `"0.1234..."` or
//!   `"inf"`, which read back exactly.
//! - An objective value of NaN counts as +inf (a failed simulation is simply bad).

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

pub use crate::rng::Stream;

mod anneal;
mod cmaes;
pub(crate) mod exact;

pub use anneal::{Anneal, AnnealConfig, Temperature};
pub use cmaes::{Cmaes, CmaesConfig};

// ------------------------------------------------------------------------------------------
// Objective

/// An objective evaluated a batch at a time. The value for `batch[i]` goes to `out[i]`
/// (`out.len() == batch.len()`) and must depend on `batch[i]` only, not on the batch or on the
/// order of evaluation; otherwise runs are not reproducible.
pub trait Objective: Sync {
    fn evaluate(&self, batch: &[Vec<f64>], out: &mut [f64]);
}

impl<T: Objective + ?Sized> Objective for &T {
    fn evaluate(&self, batch: &[Vec<f64>], out: &mut [f64]) {
        (**self).evaluate(batch, out)
    }
}

struct Parallel<F>(F);

impl<F: Fn(&[f64]) -> f64 + Sync> Objective for Parallel<F> {
    fn evaluate(&self, batch: &[Vec<f64>], out: &mut [f64]) {
        out.par_iter_mut()
            .zip(batch.par_iter())
            .for_each(|(value, x)| *value = (self.0)(x));
    }
}

/// A batch objective evaluating the points of a batch in parallel on the current rayon pool
/// (work stealing, so uneven evaluation times balance out).
pub fn parallel<F: Fn(&[f64]) -> f64 + Sync>(f: F) -> impl Objective {
    Parallel(f)
}

fn evaluate(objective: &dyn Objective, batch: &[Vec<f64>]) -> Vec<f64> {
    let mut out = vec![f64::NAN; batch.len()];
    objective.evaluate(batch, &mut out);
    out.into_iter()
        .map(|f| if f.is_nan() { f64::INFINITY } else { f })
        .collect()
}

/// Why bounds and a start are refused: lengths that differ or are zero, bounds that are not
/// finite with lower < upper, a start outside them.
pub(crate) fn check_bounds(lower: &[f64], upper: &[f64], x0: &[f64]) -> Result<(), String> {
    let n = lower.len();
    if n == 0 || upper.len() != n || x0.len() != n {
        return Err(format!(
            "{} lower bounds, {} upper bounds and {} start values: they must match and not be empty",
            n,
            upper.len(),
            x0.len()
        ));
    }
    for i in 0..n {
        let (lo, hi, x) = (lower[i], upper[i], x0[i]);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!(
                "parameter {i}: bounds [{lo}, {hi}] must be finite with lower < upper"
            ));
        }
        if !(lo <= x && x <= hi) {
            return Err(format!(
                "parameter {i}: start value {x} outside its bounds [{lo}, {hi}]"
            ));
        }
    }
    Ok(())
}

/// Writes a run state as JSON to `path` atomically (`what` names it in errors).
pub(crate) fn write_state<T: Serialize>(state: &T, path: &Path, what: &str) -> Result<(), String> {
    let json =
        serde_json::to_string_pretty(state).map_err(|e| format!("cannot serialise {what}: {e}"))?;
    crate::io::write_atomic(path, json).map_err(|e| e.to_string())
}

/// Reads a state written by [`write_state`] and checks it with `validate`; errors name the
/// file and `what` it should be, followed by `hint`.
pub(crate) fn read_state<T: DeserializeOwned>(
    path: &Path,
    what: &str,
    hint: &str,
    validate: impl Fn(&T) -> Result<(), String>,
) -> Result<T, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let state: T = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not a {what}: {e}{hint}", path.display()))?;
    validate(&state).map_err(|e| format!("{}: inconsistent {what}: {e}", path.display()))?;
    Ok(state)
}

// ------------------------------------------------------------------------------------------
// Settings shared by both methods

/// The problem and the stopping rules: everything of a run except the method's own settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    #[serde(with = "exact::vec")]
    pub lower: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub upper: Vec<f64>,
    /// Start (annealing) or initial mean (CMA-ES); inside the bounds.
    #[serde(with = "exact::vec")]
    pub x0: Vec<f64>,
    pub seed: u64,
    #[serde(default)]
    pub stop: Stopping,
}

impl Settings {
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, x0: Vec<f64>, seed: u64) -> Self {
        Settings {
            lower,
            upper,
            x0,
            seed,
            stop: Stopping::default(),
        }
    }

    /// The number of parameters, or what is wrong.
    pub fn validate(&self) -> Result<usize, String> {
        let n = self.lower.len();
        if n == 0 {
            return Err("no parameters to optimise".into());
        }
        check_bounds(&self.lower, &self.upper, &self.x0)?;
        let s = &self.stop;
        if !(s.stall_relative >= 0.0 && s.stall_absolute >= 0.0) {
            return Err("stall tolerances must be non-negative".into());
        }
        Ok(n)
    }
}

/// When to stop. A run stops at the first rule that holds (checked after every batch), or
/// when the method's own scale (temperature, step size) has become tiny.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Stopping {
    /// Never evaluate more points than this.
    pub max_evaluations: u64,
    /// Stop when the best value has not fallen by `max(stall_relative * |best|,
    /// stall_absolute)` within the last `stall_evaluations` evaluations (0: never).
    ///
    /// For annealing make the window span about ten temperatures (see
    /// [`AnnealConfig::moves_per_temperature`]; an evaluation is about half a move at batch 4):
    /// while hot, annealing wanders without improving its best point, and a shorter window
    /// stops it there. (Sphere, 10-D, quick preset, seeds 1-6: a window of 1,000 evaluations,
    /// about 5 temperatures, ended at 10.1 to 12.5 for a minimum of 10; 2,000 at 10.02 to 10.10.)
    pub stall_evaluations: u64,
    #[serde(with = "exact")]
    pub stall_relative: f64,
    #[serde(with = "exact")]
    pub stall_absolute: f64,
    /// Stop as soon as the best value is at most this.
    #[serde(with = "exact::opt")]
    pub target: Option<f64>,
}

impl Default for Stopping {
    fn default() -> Self {
        Stopping {
            max_evaluations: 100_000,
            stall_evaluations: 1_000,
            stall_relative: 0.01,
            stall_absolute: 0.0,
            target: None,
        }
    }
}

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The next batch would exceed `max_evaluations`.
    MaxEvaluations,
    /// The best value stopped falling (see [`Stopping`]).
    Stalled,
    /// The best value reached `target`.
    Target,
    /// Annealing: the temperature fell below `min_temperature` times the initial one.
    Temperature,
    /// CMA-ES: the search distribution's largest standard deviation fell below `min_sigma`.
    Sigma,
    /// CMA-ES: the covariance matrix became ill-conditioned or the step size non-finite.
    Degenerate,
}

/// A snapshot for progress displays, passed to the callback of [`Minimizer::run`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Progress {
    pub evaluations: u64,
    pub max_evaluations: u64,
    /// Annealing: step-length adjustments so far; CMA-ES: generations so far.
    pub iteration: u64,
    pub best_f: f64,
    /// Annealing: the value at the current point; CMA-ES: the best of the last generation.
    pub current_f: f64,
    pub temperature: Option<f64>,
    /// CMA-ES step size, in units of the bounds' ranges.
    pub sigma: Option<f64>,
    /// Annealing: the fraction of moves accepted in the last adjustment period (or, before
    /// the first adjustment, so far).
    pub acceptance: Option<f64>,
}

/// The result of a run, with everything needed to repeat it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    #[serde(with = "exact::vec")]
    pub best_x: Vec<f64>,
    #[serde(with = "exact")]
    pub best_f: f64,
    pub evaluations: u64,
    /// `None` while the run has not stopped.
    pub stop: Option<StopReason>,
    /// Bounds, start, seed and stopping rules.
    pub settings: Settings,
    pub config: Algorithm,
}

/// Where and how often [`Minimizer::run`] saves the state.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub path: PathBuf,
    /// Save whenever the evaluation count passes a multiple of this (0: only at the end).
    /// The final state is always saved.
    pub every: u64,
}

// ------------------------------------------------------------------------------------------
// The common interface

/// A bounded minimiser whose complete state is serialisable.
pub trait Minimizer: Serialize + DeserializeOwned {
    /// Evaluates one batch and updates the state. Returns whether the run goes on; once it has
    /// stopped, further calls do nothing and return `false`.
    fn step(&mut self, objective: &dyn Objective) -> bool;
    fn progress(&self) -> Progress;
    fn outcome(&self) -> Outcome;
    fn stop_reason(&self) -> Option<StopReason>;
    /// Checks that a deserialised state is consistent (used by [`Minimizer::resume`]).
    fn validate(&self) -> Result<(), String>;

    fn evaluations(&self) -> u64 {
        self.progress().evaluations
    }

    /// Writes the state as JSON to `path` atomically ([`crate::io::write_atomic`]).
    fn save(&self, path: &Path) -> Result<(), String> {
        write_state(self, path, "the optimiser state")
    }

    /// Reads a state written by [`Minimizer::save`].
    fn resume(path: &Path) -> Result<Self, String> {
        read_state(path, "optimiser state", "", Self::validate)
    }

    /// Steps until the run stops, calling `on_progress` after every batch and saving the state
    /// at the checkpoints and at the end.
    fn run(
        &mut self,
        objective: &dyn Objective,
        checkpoint: Option<&Checkpoint>,
        mut on_progress: impl FnMut(&Progress),
    ) -> Result<Outcome, String> {
        let next_after = |evaluations: u64, every: u64| match every {
            0 => u64::MAX,
            every => (evaluations / every + 1).saturating_mul(every),
        };
        let mut next = checkpoint.map_or(u64::MAX, |c| next_after(self.evaluations(), c.every));
        loop {
            let more = self.step(objective);
            on_progress(&self.progress());
            if let Some(checkpoint) = checkpoint {
                if !more || self.evaluations() >= next {
                    self.save(&checkpoint.path)?;
                    next = next_after(self.evaluations(), checkpoint.every);
                }
            }
            if !more {
                return Ok(self.outcome());
            }
        }
    }
}

/// The method and its settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Algorithm {
    Anneal(AnnealConfig),
    Cmaes(CmaesConfig),
}

/// Either minimiser; a saved state says which it is, so [`Minimizer::resume`] of an
/// `Optimizer` reads either.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Optimizer {
    Anneal(Anneal),
    Cmaes(Cmaes),
}

impl Optimizer {
    pub fn new(settings: Settings, method: Algorithm) -> Result<Self, String> {
        Ok(match method {
            Algorithm::Anneal(config) => Optimizer::Anneal(Anneal::new(settings, config)?),
            Algorithm::Cmaes(config) => Optimizer::Cmaes(Cmaes::new(settings, config)?),
        })
    }

    /// Gives a (resumed) run another simulation budget. A run that had stopped on its old
    /// budget goes on, exactly as a run started with the new budget would have (the budget
    /// only ever decides when to stop).
    pub fn set_max_evaluations(&mut self, max_evaluations: u64) {
        let (settings, stop) = match self {
            Optimizer::Anneal(o) => (&mut o.settings, &mut o.stop),
            Optimizer::Cmaes(o) => (&mut o.settings, &mut o.stop),
        };
        settings.stop.max_evaluations = max_evaluations;
        if *stop == Some(StopReason::MaxEvaluations) {
            *stop = None;
        }
        // A CMA-ES run that stopped because its budget left no room for a restart restarts
        // now, as check_stop would have done with this budget.
        if let Optimizer::Cmaes(c) = self {
            c.restart_if_due();
        }
    }
}

/// Reads a state saved by either method ([`Minimizer::resume`] of [`Optimizer`]).
pub fn resume(path: &Path) -> Result<Optimizer, String> {
    Optimizer::resume(path)
}

impl Minimizer for Optimizer {
    fn step(&mut self, objective: &dyn Objective) -> bool {
        match self {
            Optimizer::Anneal(o) => o.step(objective),
            Optimizer::Cmaes(o) => o.step(objective),
        }
    }
    fn progress(&self) -> Progress {
        match self {
            Optimizer::Anneal(o) => o.progress(),
            Optimizer::Cmaes(o) => o.progress(),
        }
    }
    fn outcome(&self) -> Outcome {
        match self {
            Optimizer::Anneal(o) => o.outcome(),
            Optimizer::Cmaes(o) => o.outcome(),
        }
    }
    fn stop_reason(&self) -> Option<StopReason> {
        match self {
            Optimizer::Anneal(o) => o.stop_reason(),
            Optimizer::Cmaes(o) => o.stop_reason(),
        }
    }
    fn validate(&self) -> Result<(), String> {
        match self {
            Optimizer::Anneal(o) => o.validate(),
            Optimizer::Cmaes(o) => o.validate(),
        }
    }
}

// ------------------------------------------------------------------------------------------
// Random streams: one per annealing move, temperature trial or CMA-ES generation

const STREAM_TEMPERATURE: u64 = 1;
const STREAM_MOVE: u64 = 2;
const STREAM_GENERATION: u64 = 3;

/// When the best value last fell enough (see [`Stopping`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct StallWatch {
    /// (evaluations, best value) at each improvement; only the last one at or before the
    /// start of the window and those after it are kept.
    records: Vec<Record>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Record {
    evaluations: u64,
    #[serde(with = "exact")]
    best: f64,
}

impl StallWatch {
    /// Records the best value after a batch; returns whether the run has stalled.
    fn update(&mut self, evaluations: u64, best: f64, stop: &Stopping) -> bool {
        if self.records.last().is_none_or(|r| best < r.best) {
            self.records.push(Record { evaluations, best });
        }
        if stop.stall_evaluations == 0 {
            return false;
        }
        let Some(start) = evaluations.checked_sub(stop.stall_evaluations) else {
            return false;
        };
        let Some(k) = self.records.iter().rposition(|r| r.evaluations <= start) else {
            return false;
        };
        self.records.drain(..k);
        let then = self.records[0].best;
        let needed = (stop.stall_relative * then.abs()).max(stop.stall_absolute);
        let fallen = then - best >= needed;
        !fallen
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

    fn sphere_centre(n: usize) -> Vec<f64> {
        (0..n).map(|i| 1.5 - 0.37 * i as f64).collect()
    }

    /// A sphere centred at (1.5, 1.13, 0.76, ...), minimum 0.
    fn sphere(x: &[f64]) -> f64 {
        let c = sphere_centre(x.len());
        x.iter().zip(&c).map(|(x, c)| (x - c) * (x - c)).sum()
    }

    /// Minimum 0 at (1, ..., 1); for n >= 4 a local minimum near (-1, 1, ..., 1).
    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    fn settings(n: usize, lo: f64, hi: f64, x0: f64, seed: u64) -> Settings {
        Settings::new(vec![lo; n], vec![hi; n], vec![x0; n], seed)
    }

    fn to_target(target: f64, max_evaluations: u64) -> Stopping {
        Stopping {
            max_evaluations,
            stall_evaluations: 0,
            target: Some(target),
            ..Stopping::default()
        }
    }

    fn run_to_end<M: Minimizer>(mut m: M, f: impl Fn(&[f64]) -> f64 + Sync) -> Outcome {
        m.run(&parallel(f), None, |_| {}).unwrap()
    }

    fn anneal(s: Settings, c: AnnealConfig) -> Anneal {
        Anneal::new(s, c).unwrap()
    }

    fn cmaes(s: Settings) -> Cmaes {
        Cmaes::new(s, CmaesConfig::default()).unwrap()
    }

    fn json<T: Serialize>(t: &T) -> String {
        serde_json::to_string(t).unwrap()
    }

    fn temp_path(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("stance-optimize-{}-{name}", std::process::id()))
    }

    #[test]
    fn exact_floats_survive_json() {
        #[derive(Serialize, Deserialize)]
        struct Wrap(#[serde(with = "exact::vec")] Vec<f64>);
        let mut values = vec![
            0.1 + 0.2,
            1.0 / 3.0,
            5e-324,
            2.225_073_858_507_201_4e-308,
            f64::MAX,
            -0.0,
            1e22,
            1e23,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let mut rng = Stream::new(1, 99, 0);
        values.extend((0..20_000).map(|_| f64::from_bits(rng.next_u64())));
        values.extend(
            (0..20_000).map(|_| rng.uniform() * 10f64.powi((rng.next_u64() % 40) as i32 - 20)),
        );
        let text = json(&Wrap(values.clone()));
        let back: Wrap = serde_json::from_str(&text).unwrap();
        for (a, b) in values.iter().zip(&back.0) {
            assert!(
                a.to_bits() == b.to_bits() || a.is_nan() && b.is_nan(),
                "{a:?} read back as {b:?}"
            );
        }
        // Plain numbers are read too.
        let read: Wrap = serde_json::from_str(r#"[1, -2, 0.5, "inf", "1e-3"]"#).unwrap();
        assert_eq!(read.0, [1.0, -2.0, 0.5, f64::INFINITY, 1e-3]);
    }

    #[test]
    fn stall_watch_compares_with_the_best_one_window_ago() {
        let stop = Stopping {
            stall_evaluations: 100,
            stall_relative: 0.01,
            ..Stopping::default()
        };
        let mut w = StallWatch::default();
        assert!(!w.update(10, 100.0, &stop));
        assert!(!w.update(60, 99.5, &stop));
        assert!(!w.update(109, 99.5, &stop)); // window not yet full
        assert!(w.update(110, 99.5, &stop)); // 100 -> 99.5 is 0.5 %
        let mut w = StallWatch::default();
        w.update(10, 100.0, &stop);
        w.update(60, 98.0, &stop);
        assert!(!w.update(110, 98.0, &stop)); // 100 -> 98: 2 %
        assert!(w.update(160, 97.5, &stop)); // 98 -> 97.5
        assert!(w.records.len() <= 2);
    }

    #[test]
    fn invalid_settings_are_rejected() {
        let bad = [
            Settings::new(vec![0.0], vec![0.0], vec![0.0], 1),
            Settings::new(vec![0.0], vec![1.0], vec![2.0], 1),
            Settings::new(vec![0.0, 0.0], vec![1.0], vec![0.5], 1),
            Settings::new(vec![], vec![], vec![], 1),
        ];
        for s in bad {
            assert!(Anneal::new(s.clone(), AnnealConfig::default()).is_err());
            assert!(Cmaes::new(s, CmaesConfig::default()).is_err());
        }
        let s = settings(2, 0.0, 1.0, 0.5, 1);
        let c = AnnealConfig {
            rt: 1.5,
            ..AnnealConfig::default()
        };
        assert!(Anneal::new(s, c).is_err());
    }

    // Accuracy and cost. Shifted sphere, 10-D, bounds [-5, 5], start 0.

    #[test]
    fn anneal_finds_the_sphere_minimum() {
        let mut s = settings(10, -5.0, 5.0, 0.0, 1);
        s.stop = to_target(1e-6, 60_000);
        let o = run_to_end(anneal(s, AnnealConfig::quick()), sphere);
        println!("anneal sphere-10 to 1e-6: {} evaluations", o.evaluations);
        assert_eq!(o.stop, Some(StopReason::Target), "{o:?}");
        for (x, c) in o.best_x.iter().zip(sphere_centre(10)) {
            assert!((x - c).abs() < 1e-3);
        }
    }

    #[test]
    fn cmaes_finds_the_sphere_minimum() {
        let mut s = settings(10, -5.0, 5.0, 0.0, 1);
        s.stop = to_target(1e-10, 3_000);
        let o = run_to_end(cmaes(s), sphere);
        println!("CMA-ES sphere-10 to 1e-10: {} evaluations", o.evaluations);
        assert_eq!(o.stop, Some(StopReason::Target), "{o:?}");
    }

    // 10-D Rosenbrock, bounds [-5, 10], start 0.

    #[test]
    fn anneal_finds_the_rosenbrock_minimum() {
        let mut s = settings(10, -5.0, 10.0, 0.0, 1);
        s.stop = to_target(1e-2, 300_000);
        let c = AnnealConfig {
            nt: Some(5),
            ..AnnealConfig::default()
        };
        let o = run_to_end(anneal(s, c), rosenbrock);
        println!(
            "anneal Rosenbrock-10 to 1e-2: {} evaluations",
            o.evaluations
        );
        assert_eq!(o.stop, Some(StopReason::Target), "{o:?}");
        assert!(
            o.best_x.iter().all(|x| (x - 1.0).abs() < 0.1),
            "{:?}",
            o.best_x
        );
    }

    #[test]
    fn cmaes_finds_the_rosenbrock_minimum() {
        let mut s = settings(10, -5.0, 10.0, 0.0, 1);
        s.stop = to_target(1e-10, 12_000);
        let o = run_to_end(cmaes(s), rosenbrock);
        println!(
            "CMA-ES Rosenbrock-10 to 1e-10: {} evaluations",
            o.evaluations
        );
        assert_eq!(o.stop, Some(StopReason::Target), "{o:?}");
        assert!(o.best_x.iter().all(|x| (x - 1.0).abs() < 1e-4));
    }

    /// The minimum lies outside the box; every evaluated point must still be inside, the
    /// evaluation count must be exact and within the budget, and the optimum is the corner.
    #[test]
    fn bounds_and_budget_are_never_violated() {
        let n = 6;
        let lower: Vec<f64> = (0..n).map(|i| -5.0 + i as f64).collect();
        let upper: Vec<f64> = (0..n).map(|i| 0.5 + 0.3 * i as f64).collect();
        let centre: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 7.0 } else { -9.0 })
            .collect();
        let corner: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { upper[i] } else { lower[i] })
            .collect();
        let x0: Vec<f64> = (0..n).map(|i| 0.5 * (lower[i] + upper[i])).collect();
        let mut s = Settings::new(lower.clone(), upper.clone(), x0, 3);
        s.stop = Stopping {
            max_evaluations: 6_003,
            stall_evaluations: 0,
            ..Stopping::default()
        };
        let methods = [
            Algorithm::Anneal(AnnealConfig::quick()),
            Algorithm::Cmaes(CmaesConfig::default()),
        ];
        for method in methods {
            let outside = AtomicBool::new(false);
            let count = AtomicU64::new(0);
            let f = |x: &[f64]| {
                count.fetch_add(1, Ordering::Relaxed);
                if (0..n).any(|i| !(lower[i] <= x[i] && x[i] <= upper[i])) {
                    outside.store(true, Ordering::Relaxed);
                }
                x.iter().zip(&centre).map(|(x, c)| (x - c) * (x - c)).sum()
            };
            let o = run_to_end(Optimizer::new(s.clone(), method).unwrap(), f);
            assert!(
                !outside.load(Ordering::Relaxed),
                "{:?}: a point outside the bounds",
                o.config
            );
            assert_eq!(count.load(Ordering::Relaxed), o.evaluations);
            assert!(o.evaluations <= 6_003);
            for (x, c) in o.best_x.iter().zip(&corner) {
                assert!((x - c).abs() < 1e-3, "{:?}: {:?}", o.config, o.best_x);
            }
        }
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let mut s = settings(8, -5.0, 10.0, 0.0, 11);
        s.stop.max_evaluations = 3_000;
        let methods = [
            Algorithm::Anneal(AnnealConfig::quick()),
            Algorithm::Cmaes(CmaesConfig::default()),
        ];
        for method in methods {
            let run = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                    let mut o = Optimizer::new(s.clone(), method.clone()).unwrap();
                    o.run(&parallel(rosenbrock), None, |_| {}).unwrap();
                    o
                })
            };
            let (one, two) = (run(1), run(2));
            assert_eq!(json(&one), json(&two));
            assert_eq!(
                one.outcome().best_f.to_bits(),
                two.outcome().best_f.to_bits()
            );
        }
    }

    /// Interrupt at half, save, read back into a fresh optimiser, continue: the end is
    /// bit-identical to the uninterrupted run.
    #[test]
    fn resuming_a_checkpoint_is_bit_identical() {
        let mut s = settings(6, -5.0, 10.0, 0.0, 5);
        s.stop = Stopping {
            max_evaluations: 4_000,
            stall_evaluations: 0,
            ..Stopping::default()
        };
        let methods = [
            ("anneal", Algorithm::Anneal(AnnealConfig::quick())),
            ("cmaes", Algorithm::Cmaes(CmaesConfig::default())),
        ];
        let objective = parallel(rosenbrock);
        for (name, method) in methods {
            let path_a = temp_path(&format!("{name}-a.json"));
            let path_b = temp_path(&format!("{name}-b.json"));
            // A: uninterrupted, with checkpoints every 500 evaluations.
            let mut a = Optimizer::new(s.clone(), method.clone()).unwrap();
            let mut calls = 0;
            let checkpoint = Checkpoint {
                path: path_a.clone(),
                every: 500,
            };
            let end_a = a
                .run(&objective, Some(&checkpoint), |_| calls += 1)
                .unwrap();
            assert!(calls > 10);
            assert!(end_a.evaluations <= 4_000);
            assert!(end_a.stop.is_some() && end_a.evaluations > 2_000);
            // The final checkpoint holds the final state.
            assert_eq!(json(&resume(&path_a).unwrap()), json(&a));

            // B: to half, saved, dropped, resumed.
            let mut b = Optimizer::new(s.clone(), method).unwrap();
            while b.evaluations() < 2_000 {
                assert!(b.step(&objective));
            }
            b.save(&path_b).unwrap();
            assert!(!crate::io::temp_path(&path_b).exists());
            let half = json(&b);
            drop(b);
            let mut resumed = resume(&path_b).unwrap();
            assert_eq!(json(&resumed), half);
            let end_b = resumed.run(&objective, None, |_| {}).unwrap();

            assert_eq!(end_a.evaluations, end_b.evaluations);
            assert_eq!(end_a.best_f.to_bits(), end_b.best_f.to_bits());
            let bits = |x: &[f64]| x.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&end_a.best_x), bits(&end_b.best_x));
            assert_eq!(json(&a), json(&resumed));
            assert_eq!(end_a, end_b);
            let _ = std::fs::remove_file(path_a);
            let _ = std::fs::remove_file(path_b);
        }
    }

    /// Minimum 0 at the origin, a local minimum near every integer point.
    fn rastrigin(x: &[f64]) -> f64 {
        x.iter()
            .map(|x| x * x - 10.0 * (2.0 * std::f64::consts::PI * x).cos() + 10.0)
            .sum()
    }

    fn restarting(seed: u64, restarts: u32) -> Optimizer {
        let mut s = settings(6, -5.12, 5.12, 3.3, seed);
        s.stop = Stopping {
            max_evaluations: 20_000,
            stall_evaluations: 600,
            ..Stopping::default()
        };
        let c = CmaesConfig {
            restarts,
            ..CmaesConfig::default()
        };
        Optimizer::new(s, Algorithm::Cmaes(c)).unwrap()
    }

    #[test]
    fn restarts_escape_local_minima_and_resume_bit_identically() {
        let objective = parallel(rastrigin);
        for seed in 1..=3 {
            let single = restarting(seed, 0).run(&objective, None, |_| {}).unwrap();
            let mut a = restarting(seed, 6);
            let end_a = a.run(&objective, None, |_| {}).unwrap();
            let Optimizer::Cmaes(c) = &a else {
                unreachable!()
            };
            println!(
                "seed {seed}: one run {:.3} in {}, with restarts {:.3} in {} ({} restarts)",
                single.best_f,
                single.evaluations,
                end_a.best_f,
                end_a.evaluations,
                c.restarts_done()
            );
            assert!(c.restarts_done() > 0);
            assert!(
                end_a.best_f < single.best_f,
                "{} vs {}",
                end_a.best_f,
                single.best_f
            );
            assert!(end_a.evaluations <= 20_000);

            // Interrupted after the first restart and resumed: the same end.
            let path = temp_path(&format!("restart-{seed}.json"));
            let mut b = restarting(seed, 6);
            while matches!(&b, Optimizer::Cmaes(c) if c.restarts_done() == 0) {
                assert!(b.step(&objective));
            }
            b.step(&objective);
            b.save(&path).unwrap();
            drop(b);
            let end_b = resume(&path)
                .unwrap()
                .run(&objective, None, |_| {})
                .unwrap();
            assert_eq!(end_a, end_b);
            let _ = std::fs::remove_file(path);
        }
    }

    /// A finished run given a larger budget goes on exactly as a run given that budget
    /// from the start: annealing keeps its batch grid, CMA-ES makes the restart the old
    /// budget had no room for.
    #[test]
    fn a_larger_budget_continues_as_a_fresh_run_with_it() {
        let objective = parallel(rastrigin);
        let methods = [
            Algorithm::Anneal(AnnealConfig::quick()),
            Algorithm::Cmaes(CmaesConfig {
                restarts: 4,
                ..CmaesConfig::default()
            }),
        ];
        for method in methods {
            // At 3,252 CMA-ES stalls with no room left for its restart.
            for small in [997, 2_345, 3_252, 4_100] {
                let mut s = settings(6, -5.12, 5.12, 3.3, 4);
                s.stop = Stopping {
                    max_evaluations: small,
                    stall_evaluations: 600,
                    ..Stopping::default()
                };
                let mut extended = Optimizer::new(s.clone(), method.clone()).unwrap();
                extended.run(&objective, None, |_| {}).unwrap();
                assert!(extended.evaluations() <= small);
                extended.set_max_evaluations(12_000);
                let end = extended.run(&objective, None, |_| {}).unwrap();
                s.stop.max_evaluations = 12_000;
                let fresh = Optimizer::new(s, method.clone())
                    .unwrap()
                    .run(&objective, None, |_| {})
                    .unwrap();
                assert_eq!(end, fresh, "{method:?} from {small}");
            }
        }
    }

    /// Speculative batches are an execution strategy only: the moves are those of the
    /// sequential algorithm, whatever the batch size.
    #[test]
    fn anneal_moves_do_not_depend_on_the_batch_size() {
        let mut s = settings(5, -5.0, 10.0, 0.0, 2);
        s.stop = Stopping {
            max_evaluations: 1_000_000,
            stall_evaluations: 0,
            ..Stopping::default()
        };
        let states: Vec<Anneal> = [1, 4, 7]
            .iter()
            .map(|&batch| {
                let c = AnnealConfig {
                    batch,
                    ..AnnealConfig::quick()
                };
                let mut a = anneal(s.clone(), c);
                let objective = parallel(rosenbrock);
                // Batches end at adjustments, so every batch size reaches exactly 30 periods.
                while a.moves() < 30 * 10 * 5 {
                    a.step(&objective);
                }
                assert_eq!(a.moves(), 30 * 10 * 5);
                a
            })
            .collect();
        for a in &states[1..] {
            assert_eq!(json(&a.x), json(&states[0].x));
            assert_eq!(a.f.to_bits(), states[0].f.to_bits());
            assert_eq!(json(&a.best_x), json(&states[0].best_x));
            assert_eq!(json(&a.v), json(&states[0].v));
            assert_eq!(a.t.to_bits(), states[0].t.to_bits());
            assert!(a.evaluations > states[0].evaluations);
        }
        println!(
            "moves per evaluation at batch 1, 4, 7: {:?}",
            states
                .iter()
                .map(|a| a.moves as f64 / a.evaluations as f64)
                .collect::<Vec<_>>()
        );
    }

    /// At a fixed temperature, Goffe's rule drives the acceptance ratio into [0.4, 0.6]
    /// from step lengths far too small and far too large.
    #[test]
    fn step_adaptation_keeps_acceptance_near_half() {
        for initial_step in [1e-4, 1.0] {
            let mut s = settings(5, -5.0, 5.0, 0.0, 4);
            s.stop = Stopping {
                max_evaluations: 40_000,
                stall_evaluations: 0,
                ..Stopping::default()
            };
            let c = AnnealConfig {
                temperature: Temperature::Fixed(0.01),
                rt: 1.0,
                restart_from_best: false,
                initial_step,
                ..AnnealConfig::default()
            };
            let mut ratios = Vec::new();
            let mut seen = 0;
            let mut a = anneal(s, c);
            a.run(&parallel(sphere), None, |p| {
                if p.iteration > seen {
                    seen = p.iteration;
                    ratios.push(p.acceptance.unwrap());
                }
            })
            .unwrap();
            assert_eq!(a.temperature(), 0.01);
            let settled = &ratios[15..];
            assert!(settled.len() > 50);
            let mean = settled.iter().sum::<f64>() / settled.len() as f64;
            println!(
                "initial step {initial_step}: first ratios {:?}, settled mean {mean:.3}, range {:.2}..{:.2}",
                &ratios[..3],
                settled.iter().cloned().fold(1.0, f64::min),
                settled.iter().cloned().fold(0.0, f64::max)
            );
            assert!((0.4..=0.6).contains(&mean), "{ratios:?}");
            assert!(
                settled.iter().all(|r| (0.25..=0.75).contains(r)),
                "{ratios:?}"
            );
        }
    }

    /// Stopped by the stall rule (1 % within 1,000 evaluations for CMA-ES; within 3,000,
    /// about 15 temperatures, for annealing: see [`Stopping`]), three seeds end within 5 %.
    #[test]
    fn seeds_end_within_five_percent() {
        let f = |x: &[f64]| 10.0 + sphere(x);
        let methods = [
            (3_000, Algorithm::Anneal(AnnealConfig::quick())),
            (1_000, Algorithm::Cmaes(CmaesConfig::default())),
        ];
        for (window, method) in methods {
            let ends: Vec<Outcome> = (1..=3)
                .map(|seed| {
                    let mut s = settings(10, -5.0, 5.0, 0.0, seed);
                    s.stop.stall_evaluations = window;
                    run_to_end(Optimizer::new(s, method.clone()).unwrap(), f)
                })
                .collect();
            let best: Vec<f64> = ends.iter().map(|o| o.best_f).collect();
            let (lo, hi) = (
                best.iter().cloned().fold(f64::INFINITY, f64::min),
                best.iter().cloned().fold(0.0, f64::max),
            );
            println!(
                "{:?}: ends {best:?} after {:?} evaluations ({:?})",
                method,
                ends.iter().map(|o| o.evaluations).collect::<Vec<_>>(),
                ends.iter().map(|o| o.stop.unwrap()).collect::<Vec<_>>()
            );
            assert!(ends.iter().all(|o| o.stop == Some(StopReason::Stalled)));
            assert!((hi - lo) / lo < 0.05, "{best:?}");
        }
    }
}
