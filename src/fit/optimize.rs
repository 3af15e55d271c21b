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
        if self.upper.len() != n || self.x0.len() != n {
            return Err(format!(
                "{} lower bounds, {} upper bounds and {} start values: they must match",
                n,
                self.upper.len(),
                self.x0.len()
            ));
        }
        for i in 0..n {
            let (lo, hi, x) = (self.lower[i], self.upper[i], self.x0[i]);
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
    pub config: Method,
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
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| format!("cannot serialise the optimiser state: {e}"))?;
        crate::io::write_atomic(path, json).map_err(|e| e.to_string())
    }

    /// Reads a state written by [`Minimizer::save`].
    fn resume(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let state: Self = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not an optimiser state: {e}", path.display()))?;
        state
            .validate()
            .map_err(|e| format!("{}: inconsistent optimiser state: {e}", path.display()))?;
        Ok(state)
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
pub enum Method {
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
    pub fn new(settings: Settings, method: Method) -> Result<Self, String> {
        Ok(match method {
            Method::Anneal(config) => Optimizer::Anneal(Anneal::new(settings, config)?),
            Method::Cmaes(config) => Optimizer::Cmaes(Cmaes::new(settings, config)?),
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
// Random numbers

const STREAM_TEMPERATURE: u64 = 1;
const STREAM_MOVE: u64 = 2;
const STREAM_GENERATION: u64 = 3;

fn rng_for(seed: u64, stream: u64, counter: u64) -> Stream {
    Stream::new(seed, stream, counter)
}

/// `n` standard normal numbers (Box-Muller).
fn normals(rng: &mut Stream, n: usize) -> Vec<f64> {
    rng.normals(n)
}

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

// ------------------------------------------------------------------------------------------
// Simulated annealing

/// Settings of [`Anneal`]; the defaults are those of Goffe et al. (1994) and Corana et al.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnnealConfig {
    /// Cycles over all parameters between step-length adjustments (NS).
    pub ns: usize,
    /// Step-length adjustments between temperature reductions (NT); `None`: max(100, 5 n).
    pub nt: Option<usize>,
    /// Temperature reduction factor (RT).
    #[serde(with = "exact")]
    pub rt: f64,
    /// Step-length adjustment strength (C, the same for every parameter).
    #[serde(with = "exact")]
    pub c: f64,
    /// Initial step lengths as a fraction of each parameter's range.
    #[serde(with = "exact")]
    pub initial_step: f64,
    pub temperature: Temperature,
    /// Proposals evaluated together (speculatively; see [`Anneal`]). Independent of the
    /// thread count; the sequence of moves does not depend on it either.
    pub batch: usize,
    /// Stop when the temperature is below this times the initial temperature.
    #[serde(with = "exact")]
    pub min_temperature: f64,
    /// At each temperature reduction continue from the best point found (as Goffe's code).
    pub restart_from_best: bool,
}

impl Default for AnnealConfig {
    fn default() -> Self {
        AnnealConfig {
            ns: 20,
            nt: None,
            rt: 0.85,
            c: 2.0,
            initial_step: 0.25,
            temperature: Temperature::default(),
            batch: 4,
            min_temperature: 1e-10,
            restart_from_best: true,
        }
    }
}

impl AnnealConfig {
    /// Moves at one temperature for `n` parameters: NS * NT * n.
    pub fn moves_per_temperature(&self, n: usize) -> u64 {
        (self.ns * self.nt.unwrap_or((5 * n).max(100)) * n) as u64
    }

    /// A schedule for budgets of 10^4 to 10^5 evaluations. Goffe's defaults spend
    /// NS * NT * n = 20 * 305 * 61 = 372,100 moves at each temperature for 61 parameters;
    /// this preset adjusts the step lengths after 10 cycles and cools after every adjustment
    /// (610 moves, about 1,300 evaluations at batch 4, per temperature for 61 parameters, so
    /// 10^5 evaluations cool by 0.85^77 = 4e-6).
    pub fn quick() -> Self {
        AnnealConfig {
            ns: 10,
            nt: Some(1),
            ..AnnealConfig::default()
        }
    }
}

/// The initial temperature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Temperature {
    Fixed(#[serde(with = "exact")] f64),
    /// `factor` times the root mean square of f(x0 + perturbation) - f(x0) over `samples`
    /// single-parameter moves from x0 with the initial step lengths (cycling through the
    /// parameters). The samples count as evaluations; none of them becomes the current point.
    Auto {
        samples: usize,
        #[serde(with = "exact")]
        factor: f64,
    },
}

impl Default for Temperature {
    fn default() -> Self {
        Temperature::Auto {
            samples: 20,
            factor: 1.0,
        }
    }
}

/// Simulated annealing with per-parameter step lengths (Corana et al. 1987; Goffe, Ferrier &
/// Rogers 1994).
///
/// Move k changes parameter h = k mod n: x_h + r v_h with r uniform in [-1, 1), redrawn
/// uniformly inside the bounds when outside; accepted when f' <= f or with probability
/// exp(-(f' - f) / T). After NS cycles over the parameters each v_h is adjusted from its
/// acceptance ratio (more than 0.6: v *= 1 + c (ratio - 0.6) / 0.4; less than 0.4:
/// v /= 1 + c (0.4 - ratio) / 0.4; at most the range); after NT adjustments T *= rt.
///
/// Moves are evaluated speculatively in batches: the next B proposals are all drawn from the
/// current point, evaluated together, and decided in order; at the first acceptance the rest
/// are discarded (evaluated, counted as evaluations, but not as moves, and not considered for
/// the best point) and the next batch starts with the move after the accepted one. Move k draws
/// its random numbers from a generator seeded by (seed, k), so the sequence of moves is exactly
/// that of the sequential algorithm, whatever B. A batch never crosses an adjustment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Anneal {
    settings: Settings,
    config: AnnealConfig,
    /// NT, resolved.
    nt: usize,
    started: bool,
    #[serde(with = "exact::vec")]
    x: Vec<f64>,
    #[serde(with = "exact")]
    f: f64,
    #[serde(with = "exact::vec")]
    best_x: Vec<f64>,
    #[serde(with = "exact")]
    best_f: f64,
    /// Step lengths.
    #[serde(with = "exact::vec")]
    v: Vec<f64>,
    #[serde(with = "exact")]
    t0: f64,
    #[serde(with = "exact")]
    t: f64,
    /// Moves decided so far.
    moves: u64,
    /// Accepted moves of each parameter in the current adjustment period.
    accepted: Vec<u64>,
    adjustments: u64,
    #[serde(with = "exact::opt")]
    last_ratio: Option<f64>,
    evaluations: u64,
    stall: StallWatch,
    stop: Option<StopReason>,
}

struct Proposal {
    x: Vec<f64>,
    h: usize,
    /// The uniform number of the Metropolis test.
    u: f64,
}

/// x with parameter h moved by r v_h, r uniform in [-1, 1), redrawn inside the bounds if out.
fn perturb(settings: &Settings, x: &[f64], v: &[f64], h: usize, rng: &mut Stream) -> Vec<f64> {
    let (lo, hi) = (settings.lower[h], settings.upper[h]);
    let r = 2.0 * rng.uniform() - 1.0;
    let redraw = rng.uniform();
    let mut xh = x[h] + r * v[h];
    if !(lo..=hi).contains(&xh) {
        xh = (lo + (hi - lo) * redraw).clamp(lo, hi);
    }
    let mut out = x.to_vec();
    out[h] = xh;
    out
}

impl Anneal {
    pub fn new(settings: Settings, config: AnnealConfig) -> Result<Self, String> {
        let n = settings.validate()?;
        let c = &config;
        if c.ns == 0 || c.nt == Some(0) || c.batch == 0 {
            return Err("annealing: ns, nt and batch must be at least 1".into());
        }
        if !(c.rt > 0.0 && c.rt <= 1.0) {
            return Err(format!("annealing: rt = {} must be in (0, 1]", c.rt));
        }
        if !(c.c >= 0.0 && c.c.is_finite()) {
            return Err(format!("annealing: c = {} must be non-negative", c.c));
        }
        if !(c.initial_step > 0.0 && c.initial_step.is_finite()) {
            return Err("annealing: initial_step must be positive".into());
        }
        match c.temperature {
            Temperature::Fixed(t) if !(t >= 0.0 && t.is_finite()) => {
                return Err(format!("annealing: temperature {t} must be non-negative"));
            }
            Temperature::Auto { factor, .. } if !(factor > 0.0 && factor.is_finite()) => {
                return Err("annealing: the temperature factor must be positive".into());
            }
            _ => {}
        }
        let nt = c.nt.unwrap_or((5 * n).max(100));
        let v = (0..n)
            .map(|i| (settings.upper[i] - settings.lower[i]) * c.initial_step)
            .collect();
        Ok(Anneal {
            nt,
            started: false,
            x: settings.x0.clone(),
            f: f64::INFINITY,
            best_x: settings.x0.clone(),
            best_f: f64::INFINITY,
            v,
            t0: 0.0,
            t: 0.0,
            moves: 0,
            accepted: vec![0; n],
            adjustments: 0,
            last_ratio: None,
            evaluations: 0,
            stall: StallWatch::default(),
            stop: None,
            settings,
            config,
        })
    }

    pub fn temperature(&self) -> f64 {
        self.t
    }
    pub fn step_lengths(&self) -> &[f64] {
        &self.v
    }
    /// Moves decided so far (evaluations minus discarded speculative ones and the start).
    pub fn moves(&self) -> u64 {
        self.moves
    }
    pub fn current(&self) -> (&[f64], f64) {
        (&self.x, self.f)
    }

    fn n(&self) -> usize {
        self.x.len()
    }

    /// Evaluates x0 and, for an automatic temperature, the sample moves.
    fn start(&mut self, objective: &dyn Objective) {
        let max = self.settings.stop.max_evaluations;
        if max == 0 {
            self.stop = Some(StopReason::MaxEvaluations);
            return;
        }
        let samples = match self.config.temperature {
            Temperature::Fixed(_) => 0,
            Temperature::Auto { samples, .. } => samples.min((max - 1) as usize),
        };
        let mut batch = vec![self.settings.x0.clone()];
        for i in 0..samples {
            let mut rng = rng_for(self.settings.seed, STREAM_TEMPERATURE, i as u64);
            let h = i % self.n();
            batch.push(perturb(
                &self.settings,
                &self.settings.x0,
                &self.v,
                h,
                &mut rng,
            ));
        }
        let values = evaluate(objective, &batch);
        self.evaluations += batch.len() as u64;
        self.f = values[0];
        for (x, &f) in batch.iter().zip(&values) {
            if f < self.best_f {
                self.best_f = f;
                self.best_x.clone_from(x);
            }
        }
        self.t0 = match self.config.temperature {
            Temperature::Fixed(t) => t,
            Temperature::Auto { factor, .. } => {
                let f0 = values[0];
                let d2: Vec<f64> = values[1..]
                    .iter()
                    .map(|f| (f - f0) * (f - f0))
                    .filter(|d| d.is_finite())
                    .collect();
                let rms = (d2.iter().sum::<f64>() / d2.len().max(1) as f64).sqrt();
                if rms > 0.0 && rms.is_finite() {
                    factor * rms
                } else if f0.is_finite() && f0 != 0.0 {
                    factor * f0.abs()
                } else {
                    factor
                }
            }
        };
        self.t = self.t0;
        self.started = true;
    }

    fn propose(&self, k: u64) -> Proposal {
        let h = (k % self.n() as u64) as usize;
        let mut rng = rng_for(self.settings.seed, STREAM_MOVE, k);
        let x = perturb(&self.settings, &self.x, &self.v, h, &mut rng);
        let u = rng.uniform();
        Proposal { x, h, u }
    }

    /// One speculative batch of moves.
    fn advance(&mut self, objective: &dyn Objective) {
        let period = (self.config.ns * self.n()) as u64;
        let left_in_period = period - self.moves % period;
        let left = self.settings.stop.max_evaluations - self.evaluations;
        let b = (self.config.batch as u64).min(left_in_period);
        // A batch that does not fit the budget is not cut short: the batch grid, and so
        // the moves, stay those of a run with a larger budget (see set_max_evaluations).
        if b > left || b == 0 {
            self.stop = Some(StopReason::MaxEvaluations);
            return;
        }
        let mut proposals: Vec<Proposal> = (0..b).map(|j| self.propose(self.moves + j)).collect();
        let batch: Vec<Vec<f64>> = proposals
            .iter_mut()
            .map(|p| std::mem::take(&mut p.x))
            .collect();
        let values = evaluate(objective, &batch);
        self.evaluations += b;
        for ((proposal, x), fp) in proposals.iter().zip(batch).zip(values) {
            self.moves += 1;
            let accept =
                fp <= self.f || (self.t > 0.0 && proposal.u < (-(fp - self.f) / self.t).exp());
            if accept {
                self.x = x;
                self.f = fp;
                self.accepted[proposal.h] += 1;
                if fp < self.best_f {
                    self.best_f = fp;
                    self.best_x.clone_from(&self.x);
                }
                break;
            }
        }
        if self.moves.is_multiple_of(period) {
            self.adjust();
        }
    }

    /// Goffe's step-length adjustment, and the temperature reduction every NT adjustments.
    fn adjust(&mut self) {
        let ns = self.config.ns as f64;
        let c = self.config.c;
        let mut total = 0;
        for h in 0..self.n() {
            let ratio = self.accepted[h] as f64 / ns;
            if ratio > 0.6 {
                self.v[h] *= 1.0 + c * (ratio - 0.6) / 0.4;
            } else if ratio < 0.4 {
                self.v[h] /= 1.0 + c * (0.4 - ratio) / 0.4;
            }
            self.v[h] = self.v[h].min(self.settings.upper[h] - self.settings.lower[h]);
            total += self.accepted[h];
            self.accepted[h] = 0;
        }
        self.last_ratio = Some(total as f64 / (ns * self.n() as f64));
        self.adjustments += 1;
        if self.adjustments.is_multiple_of(self.nt as u64) {
            self.t *= self.config.rt;
            if self.config.restart_from_best {
                self.x.clone_from(&self.best_x);
                self.f = self.best_f;
            }
        }
    }

    fn check_stop(&mut self) {
        let stop = &self.settings.stop;
        let stalled = self.stall.update(self.evaluations, self.best_f, stop);
        self.stop = if stop.target.is_some_and(|target| self.best_f <= target) {
            Some(StopReason::Target)
        } else if self.t < self.config.min_temperature * self.t0 {
            Some(StopReason::Temperature)
        } else if stalled {
            Some(StopReason::Stalled)
        } else if self.evaluations >= stop.max_evaluations {
            Some(StopReason::MaxEvaluations)
        } else {
            None
        };
    }
}

impl Minimizer for Anneal {
    fn step(&mut self, objective: &dyn Objective) -> bool {
        if self.stop.is_some() {
            return false;
        }
        if self.started {
            self.advance(objective);
        } else {
            self.start(objective);
        }
        if self.stop.is_none() {
            self.check_stop();
        }
        self.stop.is_none()
    }

    fn progress(&self) -> Progress {
        let in_period = self.moves % (self.config.ns * self.n()) as u64;
        let running =
            (in_period > 0).then(|| self.accepted.iter().sum::<u64>() as f64 / in_period as f64);
        Progress {
            evaluations: self.evaluations,
            max_evaluations: self.settings.stop.max_evaluations,
            iteration: self.adjustments,
            best_f: self.best_f,
            current_f: self.f,
            temperature: Some(self.t),
            sigma: None,
            acceptance: self.last_ratio.or(running),
        }
    }

    fn outcome(&self) -> Outcome {
        Outcome {
            best_x: self.best_x.clone(),
            best_f: self.best_f,
            evaluations: self.evaluations,
            stop: self.stop,
            settings: self.settings.clone(),
            config: Method::Anneal(self.config.clone()),
        }
    }

    fn stop_reason(&self) -> Option<StopReason> {
        self.stop
    }

    fn validate(&self) -> Result<(), String> {
        let n = Anneal::new(self.settings.clone(), self.config.clone())?.n();
        let lengths = [
            self.x.len(),
            self.best_x.len(),
            self.v.len(),
            self.accepted.len(),
        ];
        if lengths.iter().any(|&len| len != n) || self.nt == 0 {
            return Err(format!("annealing state vectors do not have {n} entries"));
        }
        Ok(())
    }
}

// ------------------------------------------------------------------------------------------
// CMA-ES

/// Settings of [`Cmaes`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CmaesConfig {
    /// Population size; `None`: 4 + floor(3 ln n).
    pub lambda: Option<usize>,
    /// Initial step size in units of the bounds' ranges.
    #[serde(with = "exact")]
    pub sigma0: f64,
    /// Stop when sigma times the largest standard deviation of C is below this (units of the
    /// ranges).
    #[serde(with = "exact")]
    pub min_sigma: f64,
    /// Stop when the condition number of C exceeds this.
    #[serde(with = "exact")]
    pub max_condition: f64,
    /// Restarts after a run stalls, converges or degenerates (IPOP-CMA-ES, Auger & Hansen
    /// 2005, but from the best point so far): each starts a fresh distribution at the best
    /// point with `sigma0` and twice the previous population, and its stall window
    /// ([`Stopping::stall_evaluations`]) doubles with the population so that it spans as
    /// many generations as the first run's. 0: one run.
    pub restarts: u32,
}

impl Default for CmaesConfig {
    fn default() -> Self {
        CmaesConfig {
            lambda: None,
            sigma0: 0.3,
            min_sigma: 1e-12,
            max_condition: 1e14,
            restarts: 0,
        }
    }
}

/// CMA-ES as in Hansen's tutorial: weighted recombination of the best mu = lambda / 2 with
/// weights ln((lambda + 1) / 2) - ln i, cumulative step-size adaptation, rank-one and rank-mu
/// covariance updates, an eigendecomposition every generation.
///
/// It searches an unbounded space g normalised by the bounds; the evaluated point is
/// x = lower + (upper - lower) * reflect(g), where reflect folds the real line onto [0, 1]
/// by mirroring at 0 and 1 (a periodic triangle wave). Every evaluated point is inside the
/// bounds, the distribution is updated with the unrepaired g, and a minimum on a bound is a
/// fold that the distribution can straddle. The whole population is one batch (the first one
/// also evaluates x0, for the best point only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cmaes {
    settings: Settings,
    config: CmaesConfig,
    /// Lambda, resolved.
    lambda: usize,
    /// Mean in the normalised space.
    #[serde(with = "exact::vec")]
    mean: Vec<f64>,
    #[serde(with = "exact")]
    sigma: f64,
    /// C, its eigenvectors B and the square roots D of its eigenvalues; matrices column-major.
    #[serde(with = "exact::vec")]
    c: Vec<f64>,
    #[serde(with = "exact::vec")]
    b: Vec<f64>,
    #[serde(with = "exact::vec")]
    d: Vec<f64>,
    #[serde(with = "exact::vec")]
    ps: Vec<f64>,
    #[serde(with = "exact::vec")]
    pc: Vec<f64>,
    generation: u64,
    evaluations: u64,
    #[serde(with = "exact::vec")]
    best_x: Vec<f64>,
    #[serde(with = "exact")]
    best_f: f64,
    /// The best value of the last generation.
    #[serde(with = "exact")]
    last_f: f64,
    stall: StallWatch,
    stop: Option<StopReason>,
    /// Restarts made so far, and the generation the current run began at.
    #[serde(default)]
    restarts_done: u32,
    #[serde(default)]
    run_start: u64,
}

/// Hansen's default strategy parameters.
struct Strategy {
    mu: usize,
    weights: Vec<f64>,
    mueff: f64,
    cs: f64,
    ds: f64,
    cc: f64,
    c1: f64,
    cmu: f64,
    /// E||N(0, I)||.
    chi_n: f64,
}

impl Strategy {
    fn new(n: usize, lambda: usize) -> Self {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let ds = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Strategy {
            mu,
            weights,
            mueff,
            cs,
            ds,
            cc,
            c1,
            cmu,
            chi_n,
        }
    }
}

/// Folds the real line onto [0, 1] by mirroring at 0 and 1.
fn reflect(g: f64) -> f64 {
    let t = g.rem_euclid(2.0);
    if t > 1.0 {
        2.0 - t
    } else {
        t
    }
}

impl Cmaes {
    pub fn new(settings: Settings, config: CmaesConfig) -> Result<Self, String> {
        let n = settings.validate()?;
        let lambda = config
            .lambda
            .unwrap_or(4 + (3.0 * (n as f64).ln()).floor() as usize);
        if lambda < 2 {
            return Err("CMA-ES: lambda must be at least 2".into());
        }
        if !(config.sigma0 > 0.0 && config.sigma0.is_finite()) {
            return Err("CMA-ES: sigma0 must be positive".into());
        }
        let mean = (0..n)
            .map(|i| (settings.x0[i] - settings.lower[i]) / (settings.upper[i] - settings.lower[i]))
            .collect();
        let identity = DMatrix::<f64>::identity(n, n).as_slice().to_vec();
        Ok(Cmaes {
            lambda,
            mean,
            sigma: config.sigma0,
            c: identity.clone(),
            b: identity,
            d: vec![1.0; n],
            ps: vec![0.0; n],
            pc: vec![0.0; n],
            generation: 0,
            evaluations: 0,
            best_x: settings.x0.clone(),
            best_f: f64::INFINITY,
            last_f: f64::INFINITY,
            stall: StallWatch::default(),
            stop: None,
            restarts_done: 0,
            run_start: 0,
            settings,
            config,
        })
    }

    /// Restarts made so far (see [`CmaesConfig::restarts`]).
    pub fn restarts_done(&self) -> u32 {
        self.restarts_done
    }

    /// Restarts a run that stalled, converged or degenerated, if a restart is left and its
    /// first generation fits the budget.
    fn restart_if_due(&mut self) {
        let restartable = matches!(
            self.stop,
            Some(StopReason::Degenerate | StopReason::Sigma | StopReason::Stalled)
        );
        if restartable
            && self.restarts_done < self.config.restarts
            && self.evaluations + 2 * self.lambda as u64 <= self.settings.stop.max_evaluations
        {
            self.restart();
            self.stop = None;
        }
    }

    /// A fresh distribution at the best point with sigma0 and twice the population.
    fn restart(&mut self) {
        let n = self.mean.len();
        let (lower, upper) = (&self.settings.lower, &self.settings.upper);
        self.mean = (0..n)
            .map(|i| (self.best_x[i] - lower[i]) / (upper[i] - lower[i]))
            .collect();
        self.sigma = self.config.sigma0;
        let identity = DMatrix::<f64>::identity(n, n).as_slice().to_vec();
        self.c.clone_from(&identity);
        self.b = identity;
        self.d = vec![1.0; n];
        self.ps = vec![0.0; n];
        self.pc = vec![0.0; n];
        self.lambda *= 2;
        self.restarts_done += 1;
        self.run_start = self.generation;
        self.stall = StallWatch::default();
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }
    pub fn lambda(&self) -> usize {
        self.lambda
    }
    /// The mean of the search distribution as a point inside the bounds.
    pub fn mean(&self) -> Vec<f64> {
        self.phenotype(&self.mean)
    }

    fn phenotype(&self, g: &[f64]) -> Vec<f64> {
        let (lower, upper) = (&self.settings.lower, &self.settings.upper);
        g.iter()
            .enumerate()
            .map(|(i, &g)| {
                (lower[i] + (upper[i] - lower[i]) * reflect(g)).clamp(lower[i], upper[i])
            })
            .collect()
    }

    fn batch_len(&self) -> u64 {
        self.lambda as u64 + u64::from(self.generation == 0)
    }

    fn generation(&mut self, objective: &dyn Objective) {
        let n = self.mean.len();
        let s = Strategy::new(n, self.lambda);
        let b = DMatrix::from_column_slice(n, n, &self.b);
        let d = DVector::from_column_slice(&self.d);
        let mean = DVector::from_column_slice(&self.mean);

        let mut rng = rng_for(self.settings.seed, STREAM_GENERATION, self.generation);
        let mut ys = Vec::with_capacity(self.lambda);
        let mut batch = Vec::with_capacity(self.lambda + 1);
        for _ in 0..self.lambda {
            let z = DVector::from_vec(normals(&mut rng, n));
            let y = &b * d.component_mul(&z);
            let g = &mean + self.sigma * &y;
            batch.push(self.phenotype(g.as_slice()));
            ys.push(y);
        }
        if self.generation == 0 {
            batch.push(self.settings.x0.clone());
        }
        let values = evaluate(objective, &batch);
        self.evaluations += batch.len() as u64;
        for (x, &f) in batch.iter().zip(&values) {
            if f < self.best_f {
                self.best_f = f;
                self.best_x.clone_from(x);
            }
        }
        let mut order: Vec<usize> = (0..self.lambda).collect();
        order.sort_by(|&i, &j| values[i].total_cmp(&values[j]));
        self.last_f = values[order[0]];

        // Recombination, step-size path, covariance path (Hansen's tutorial, eqs. 41-47).
        let mut yw = DVector::zeros(n);
        for (w, &k) in s.weights.iter().zip(&order[..s.mu]) {
            yw += *w * &ys[k];
        }
        let mean = mean + self.sigma * &yw;
        let c_inv_sqrt_yw = &b * (b.transpose() * &yw).component_div(&d);
        let ps = (1.0 - s.cs) * DVector::from_column_slice(&self.ps)
            + (s.cs * (2.0 - s.cs) * s.mueff).sqrt() * c_inv_sqrt_yw;
        let ps_norm = ps.norm();
        let decay = 1.0 - (1.0 - s.cs).powf(2.0 * (self.generation - self.run_start + 1) as f64);
        let hsig = ps_norm / decay.sqrt() < (1.4 + 2.0 / (n as f64 + 1.0)) * s.chi_n;
        let hsig = if hsig { 1.0 } else { 0.0 };
        let pc = (1.0 - s.cc) * DVector::from_column_slice(&self.pc)
            + hsig * (s.cc * (2.0 - s.cc) * s.mueff).sqrt() * &yw;
        let delta = (1.0 - hsig) * s.cc * (2.0 - s.cc);
        let mut c = DMatrix::from_column_slice(n, n, &self.c) * (1.0 + s.c1 * delta - s.c1 - s.cmu)
            + s.c1 * &pc * pc.transpose();
        for (w, &k) in s.weights.iter().zip(&order[..s.mu]) {
            c += (s.cmu * w) * &ys[k] * ys[k].transpose();
        }
        c = (&c + c.transpose()) * 0.5;
        self.sigma *= ((s.cs / s.ds) * (ps_norm / s.chi_n - 1.0)).exp();

        let eigen = SymmetricEigen::new(c.clone());
        self.d = eigen
            .eigenvalues
            .iter()
            .map(|&l| l.max(f64::MIN_POSITIVE).sqrt())
            .collect();
        self.b = eigen.eigenvectors.as_slice().to_vec();
        self.c = c.as_slice().to_vec();
        self.mean = mean.as_slice().to_vec();
        self.ps = ps.as_slice().to_vec();
        self.pc = pc.as_slice().to_vec();
        self.generation += 1;
    }

    fn check_stop(&mut self) {
        let stop = &self.settings.stop;
        // A restart's stall window is as many generations as the first run's.
        let window = Stopping {
            stall_evaluations: stop
                .stall_evaluations
                .saturating_mul(1u64 << self.restarts_done.min(63)),
            ..stop.clone()
        };
        let stalled = self.stall.update(self.evaluations, self.best_f, &window);
        let d_max = self.d.iter().cloned().fold(0.0, f64::max);
        let d_min = self.d.iter().cloned().fold(f64::INFINITY, f64::min);
        let finite = self.sigma.is_finite() && self.sigma > 0.0 && d_max.is_finite();
        self.stop = if stop.target.is_some_and(|target| self.best_f <= target) {
            Some(StopReason::Target)
        } else if !finite || (d_max / d_min).powi(2) > self.config.max_condition {
            Some(StopReason::Degenerate)
        } else if self.sigma * d_max < self.config.min_sigma {
            Some(StopReason::Sigma)
        } else if stalled {
            Some(StopReason::Stalled)
        } else if self.evaluations + self.batch_len() > stop.max_evaluations {
            Some(StopReason::MaxEvaluations)
        } else {
            None
        };
        self.restart_if_due();
    }
}

impl Minimizer for Cmaes {
    fn step(&mut self, objective: &dyn Objective) -> bool {
        if self.stop.is_some() {
            return false;
        }
        if self.evaluations + self.batch_len() > self.settings.stop.max_evaluations {
            self.stop = Some(StopReason::MaxEvaluations);
            return false;
        }
        self.generation(objective);
        self.check_stop();
        self.stop.is_none()
    }

    fn progress(&self) -> Progress {
        Progress {
            evaluations: self.evaluations,
            max_evaluations: self.settings.stop.max_evaluations,
            iteration: self.generation,
            best_f: self.best_f,
            current_f: self.last_f,
            temperature: None,
            sigma: Some(self.sigma),
            acceptance: None,
        }
    }

    fn outcome(&self) -> Outcome {
        Outcome {
            best_x: self.best_x.clone(),
            best_f: self.best_f,
            evaluations: self.evaluations,
            stop: self.stop,
            settings: self.settings.clone(),
            config: Method::Cmaes(self.config.clone()),
        }
    }

    fn stop_reason(&self) -> Option<StopReason> {
        self.stop
    }

    fn validate(&self) -> Result<(), String> {
        let n = Cmaes::new(self.settings.clone(), self.config.clone())?
            .mean
            .len();
        let vectors = [&self.mean, &self.d, &self.ps, &self.pc, &self.best_x];
        let matrices = [&self.c, &self.b];
        if vectors.iter().any(|v| v.len() != n)
            || matrices.iter().any(|m| m.len() != n * n)
            || self.lambda < 2
        {
            return Err(format!("CMA-ES state does not match {n} parameters"));
        }
        Ok(())
    }
}

// ------------------------------------------------------------------------------------------
// Exact floating-point serialisation

/// Serde adapters for f64 that survive JSON bit for bit: a number when serde_json reads the
/// number back exactly, otherwise a string in Rust's shortest round-trip form (also for inf
/// and NaN). Reading accepts numbers and such strings.
mod exact {
    use serde::de::{self, Visitor};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Clone, Copy)]
    struct Exact(f64);

    impl Serialize for Exact {
        fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
            let x = self.0;
            if x.is_finite() {
                let back = serde_json::to_string(&x)
                    .ok()
                    .and_then(|text| serde_json::from_str::<f64>(&text).ok());
                if back.map(f64::to_bits) == Some(x.to_bits()) {
                    return serializer.serialize_f64(x);
                }
            }
            serializer.serialize_str(&format!("{x:?}"))
        }
    }

    struct ExactVisitor;

    impl Visitor<'_> for ExactVisitor {
        type Value = f64;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a number, or a string holding a number, inf or NaN")
        }
        fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
            Ok(v)
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
            Ok(v as f64)
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
            Ok(v as f64)
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
            v.trim()
                .parse()
                .map_err(|_| E::custom(format!("{v:?} is not a number")))
        }
    }

    impl<'de> Deserialize<'de> for Exact {
        fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
            deserializer.deserialize_any(ExactVisitor).map(Exact)
        }
    }

    pub fn serialize<S: Serializer>(x: &f64, serializer: S) -> Result<S::Ok, S::Error> {
        Exact(*x).serialize(serializer)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
        Exact::deserialize(deserializer).map(|x| x.0)
    }

    pub mod vec {
        use super::Exact;
        use serde::{Deserialize, Deserializer, Serializer};

        pub fn serialize<S: Serializer>(v: &[f64], serializer: S) -> Result<S::Ok, S::Error> {
            serializer.collect_seq(v.iter().map(|&x| Exact(x)))
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(
            deserializer: D,
        ) -> Result<Vec<f64>, D::Error> {
            Ok(Vec::<Exact>::deserialize(deserializer)?
                .into_iter()
                .map(|x| x.0)
                .collect())
        }
    }

    pub mod opt {
        use super::Exact;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        pub fn serialize<S: Serializer>(x: &Option<f64>, serializer: S) -> Result<S::Ok, S::Error> {
            x.map(Exact).serialize(serializer)
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(
            deserializer: D,
        ) -> Result<Option<f64>, D::Error> {
            Ok(Option::<Exact>::deserialize(deserializer)?.map(|x| x.0))
        }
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
        values
            .extend((0..20_000).map(|_| rng.uniform() * 10f64.powi((rng.next_u64() % 40) as i32 - 20)));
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
            Method::Anneal(AnnealConfig::quick()),
            Method::Cmaes(CmaesConfig::default()),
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
            Method::Anneal(AnnealConfig::quick()),
            Method::Cmaes(CmaesConfig::default()),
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
            ("anneal", Method::Anneal(AnnealConfig::quick())),
            ("cmaes", Method::Cmaes(CmaesConfig::default())),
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
        Optimizer::new(s, Method::Cmaes(c)).unwrap()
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
            Method::Anneal(AnnealConfig::quick()),
            Method::Cmaes(CmaesConfig {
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
            (3_000, Method::Anneal(AnnealConfig::quick())),
            (1_000, Method::Cmaes(CmaesConfig::default())),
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
