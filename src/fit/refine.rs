//! Least-squares refinement of a fit: bounded Levenberg-Marquardt on J's residual vector.
//!
//! J is a sum of squares (variables x 200 samples of (simulated - mean) / SD), so a
//! Gauss-Newton model of it from one Jacobian predicts far better than a sampling search's
//! ranks do. [`Lm`] is Levenberg-Marquardt (Marquardt's diagonal scaling, Nielsen's lambda
//! update) made bounded by projection with an active set:
//!
//! - Parameters are scaled to [0, 1] by their bounds, so the Jacobian and lambda mean the
//!   same for a stimulation (range 1) and a stiffness (range 8e5).
//! - The Jacobian is a batch of forward differences (one simulation per parameter, in
//!   parallel; backwards from an upper bound), of step [`LmConfig::fd_step`] of each range.
//! - A parameter at a bound whose gradient points out of the box is held for the iteration;
//!   the others take the damped Gauss-Newton step, projected onto the box. Why projection,
//!   not a reflective trust region: a fifth to two fifths of the fit's parameters sit at a
//!   bound (11 to 26 of 61 held in the bundled fits, mostly stimulations at 0), and the
//!   reflective method's scaling shrinks the step of every parameter near a bound;
//!   holding the outward-pushed ones and projecting the rest keeps every simulated point
//!   inside the bounds with one linear solve per trial.
//! - A trial step is accepted when it lowers J; otherwise lambda rises and the same
//!   Jacobian is solved again (one simulation per trial).
//! - Deterministic whatever the thread count: a batch's residuals are collected in order and
//!   all arithmetic is sequential. The whole state is a serde struct with exact floats, saved
//!   after every iteration, so a resumed run continues bit for bit.
//!
//! [`refine_fit`] runs it inside `stance fit` (`--refine lm`, `--method lm`).

use crate::fit::optimize::{check_bounds, exact, read_state, write_state};
use crate::fit::problem::{self, Problem};
use crate::monitor::Monitor;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use stance_runtime::simulate::Trajectory;
use stance_runtime::Dynamics;
use std::path::Path;
use std::time::Instant;

// ------------------------------------------------------------------------------------------
// Residuals

/// Residual vectors evaluated a batch at a time: `out[i]` is r(`batch[i]`), or why it cannot
/// be had (a failed simulation). Each must depend on its point only, not on the batch.
pub trait Residuals: Sync {
    fn residuals(&self, batch: &[Vec<f64>]) -> Vec<Result<Vec<f64>, String>>;

    /// The sum of squares of `r`, the cost being minimised (default r.r in order).
    fn sum_of_squares(&self, r: &[f64]) -> f64 {
        r.iter().map(|v| v * v).sum()
    }
}

struct Parallel<F>(F);

impl<F: Fn(&[f64]) -> Result<Vec<f64>, String> + Sync> Residuals for Parallel<F> {
    fn residuals(&self, batch: &[Vec<f64>]) -> Vec<Result<Vec<f64>, String>> {
        batch.par_iter().map(|x| (self.0)(x)).collect()
    }
}

/// Residuals of a function, a batch evaluated in parallel on the current rayon pool.
pub fn parallel<F: Fn(&[f64]) -> Result<Vec<f64>, String> + Sync>(f: F) -> impl Residuals {
    Parallel(f)
}

/// The fit's residuals ([`Problem::residuals`]): one simulator per rayon thread; J is summed
/// as [`Problem::cost`] sums it ([`problem::sum_of_squares`]), bit for bit.
pub struct FitResiduals<'p, 'a, D: Dynamics> {
    pub problem: &'p Problem<'a, D>,
}

impl<D: Dynamics> Residuals for FitResiduals<'_, '_, D> {
    fn residuals(&self, batch: &[Vec<f64>]) -> Vec<Result<Vec<f64>, String>> {
        let p = self.problem;
        let outcomes: Vec<_> = batch
            .par_iter()
            .map_init(
                || (p.scenario.simulator(), Trajectory::default()),
                |(sim, traj), x| p.try_residuals(sim, x, traj),
            )
            .collect();
        p.count(&outcomes);
        outcomes
            .into_iter()
            .map(|o| o.map_err(|f| f.reason))
            .collect()
    }

    fn sum_of_squares(&self, r: &[f64]) -> f64 {
        problem::sum_of_squares(r)
    }
}

// ------------------------------------------------------------------------------------------
// Settings and state

/// Settings of the refinement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LmConfig {
    /// Finite-difference step as a fraction of each parameter's range. The fit's J is only
    /// piecewise smooth (adaptive integration at rel tol 3e-5): see [`DEFAULT_FD_STEP`].
    #[serde(with = "exact")]
    pub fd_step: f64,
    /// Central differences (two simulations per parameter) instead of forward (one).
    pub central: bool,
    /// Initial damping, relative to the diagonal of J^T J (Marquardt's scaling).
    #[serde(with = "exact")]
    pub lambda0: f64,
    /// Stop when accepted steps lower J by less than this fraction of J in `small_falls`
    /// iterations in a row.
    #[serde(with = "exact")]
    pub rel_tol: f64,
    /// One small fall is not enough on the fit: after rejected trials lambda is large and the
    /// step small because the model is poor, and a new Jacobian often goes on (measured on
    /// the Hamner data: see [`DEFAULT_SMALL_FALLS`]).
    pub small_falls: u32,
    /// Rejected trials in one iteration (lambda raised each time) before stopping.
    pub max_trials: u32,
    /// Simulations of the refinement, its start included.
    pub max_evaluations: u64,
}

/// Finite-difference step of `stance fit`'s refinement, in units of each range. Measured on
/// the bundled data (tests/refine.rs, `fd_noise`, eight parameters): J's noise along a line is
/// 0.007-0.03 (1e-6 of J) at the generic start and up to 0.015 (7e-5 of J = 218) at a fitted
/// point, where some parameters are smooth to 1e-13. Difference quotients are noise at steps
/// of 1e-6 and 1e-5 of the range, still off by up to 80 % at 1e-4, and at 1e-3 forward and
/// central agree within about 1-3 % (one damping 7 %); at 1e-2 forward ones are off by the
/// curvature (up to 2x, one with the wrong sign) while central ones hold. So forward at 1e-3.
/// Central differences at 1e-3 (`central`), measured as whole refinements: from the generic
/// start they fell into a better basin (J 151.6 after 2,685 simulations, forward 214.9 after
/// 2,500), but after CMA-ES they were slower per simulation (bundled, from J 355.4: J 180
/// after 745 simulations, forward 504; Hamner subject01, from 7,448.9: 5,596.6 after 1,976,
/// forward 5,497.2 after 1,696), so forward stays the default.
pub const DEFAULT_FD_STEP: f64 = 1e-3;

/// Small falls in a row that end the refinement (see [`LmConfig::small_falls`]). On Hamner
/// subject01 (both feet, after 3,985 CMA-ES simulations at J 7,448.9) one small fall, after
/// four rejected trials, stopped LM at J 5,657.1 after 570 simulations; with two it went on to
/// 5,497.2 after 1,696. On the bundled data LM alone: 218.1 after 1,382, and 214.9 after 2,500.
pub const DEFAULT_SMALL_FALLS: u32 = 2;

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            fd_step: DEFAULT_FD_STEP,
            central: false,
            lambda0: 1e-2,
            rel_tol: 1e-4,
            small_falls: DEFAULT_SMALL_FALLS,
            max_trials: 12,
            max_evaluations: 3_000,
        }
    }
}

/// Why the refinement stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LmStop {
    /// The next batch would exceed the budget.
    MaxEvaluations,
    /// Accepted steps lowered J by less than `rel_tol` of it, `small_falls` times in a row.
    Converged,
    /// No trial of an iteration lowered J (lambda raised `max_trials` times).
    NoProgress,
    /// No parameter can move: every one is held at a bound, or the gradient is zero.
    Stationary,
    /// The start's residuals could not be had (its simulation failed).
    StartFailed,
}

/// One iteration's record, for fit.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    pub evaluations: u64,
    #[serde(with = "exact")]
    pub cost: f64,
    #[serde(with = "exact")]
    pub lambda: f64,
    /// Trials rejected before the accepted one.
    pub rejected: u32,
    /// Parameters held at a bound.
    pub held: usize,
}

/// The complete state of a refinement (see the module's notes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lm {
    pub config: LmConfig,
    #[serde(with = "exact::vec")]
    pub lower: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub upper: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub x0: Vec<f64>,
    /// The current point and its residuals (empty before the first batch).
    #[serde(with = "exact::vec")]
    pub x: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub r: Vec<f64>,
    /// J at `x0` and at `x` (inf before the first batch).
    #[serde(with = "exact")]
    pub f0: f64,
    #[serde(with = "exact")]
    pub f: f64,
    #[serde(with = "exact")]
    pub lambda: f64,
    /// Nielsen's factor on lambda after a rejection (doubles at each one in a row).
    #[serde(with = "exact")]
    pub nu: f64,
    pub evaluations: u64,
    pub iterations: u64,
    /// Finite-difference points whose simulation failed (their column counted as zero).
    pub failed_differences: u64,
    /// Iterations in a row whose fall was below `rel_tol`.
    pub small_falls: u32,
    pub stop: Option<LmStop>,
    pub history: Vec<Iteration>,
    /// The Gauss-Newton model of an iteration that a budget interrupted between trials.
    pub pending: Option<Pending>,
}

/// An iteration's model: J^T J (`a`, row-major) and J^T r (`g`) in scaled parameters, the
/// parameters not held at a bound, and the trials rejected so far.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    #[serde(with = "exact::vec")]
    pub a: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub g: Vec<f64>,
    pub free: Vec<usize>,
    pub rejected: u32,
}

impl Lm {
    pub fn new(
        lower: Vec<f64>,
        upper: Vec<f64>,
        x0: Vec<f64>,
        config: LmConfig,
    ) -> Result<Lm, String> {
        check_bounds(&lower, &upper, &x0)?;
        let c = &config;
        if !(c.fd_step > 0.0 && c.fd_step <= 0.25) {
            return Err(format!(
                "finite-difference step {}: give a fraction of the range in (0, 0.25]",
                c.fd_step
            ));
        }
        if !(c.lambda0 > 0.0 && c.lambda0.is_finite() && c.rel_tol >= 0.0) {
            return Err("lambda0 must be positive and finite, rel_tol non-negative".into());
        }
        Ok(Lm {
            config,
            x: x0.clone(),
            lower,
            upper,
            x0,
            r: vec![],
            f0: f64::INFINITY,
            f: f64::INFINITY,
            lambda: 0.0,
            nu: 2.0,
            evaluations: 0,
            iterations: 0,
            failed_differences: 0,
            small_falls: 0,
            stop: None,
            history: vec![],
            pending: None,
        })
    }

    /// Checks that a read state is consistent.
    pub fn validate(&self) -> Result<(), String> {
        check_bounds(&self.lower, &self.upper, &self.x0)?;
        check_bounds(&self.lower, &self.upper, &self.x)?;
        if self.evaluations > 0 && self.r.is_empty() && self.stop.is_none() {
            return Err("simulations were counted but no residuals are stored".into());
        }
        let n = self.x.len();
        if let Some(p) = &self.pending {
            if p.a.len() != n * n || p.g.len() != n || p.free.iter().any(|&k| k >= n) {
                return Err(format!(
                    "the pending iteration's model is not of {n} parameters"
                ));
            }
        }
        Ok(())
    }

    /// Gives a (resumed) run another budget; a run that stopped on its old one goes on.
    pub fn set_max_evaluations(&mut self, max_evaluations: u64) {
        self.config.max_evaluations = max_evaluations;
        if self.stop == Some(LmStop::MaxEvaluations) {
            self.stop = None;
        }
    }

    fn range(&self, k: usize) -> f64 {
        self.upper[k] - self.lower[k]
    }

    fn fits(&mut self, batch: u64) -> bool {
        if self.evaluations + batch > self.config.max_evaluations {
            self.stop = Some(LmStop::MaxEvaluations);
            return false;
        }
        true
    }

    /// The finite-difference points around `x`: per parameter one (forward, backwards from
    /// the upper bound) or two (central, one-sided at a bound).
    fn difference_points(&self) -> (Vec<Vec<f64>>, Vec<usize>) {
        let (mut points, mut owners) = (vec![], vec![]);
        for k in 0..self.x.len() {
            let h = self.config.fd_step * self.range(k);
            let mut offsets = vec![];
            if self.config.central {
                if self.x[k] + h <= self.upper[k] {
                    offsets.push(h);
                }
                if self.x[k] - h >= self.lower[k] {
                    offsets.push(-h);
                }
            } else if self.x[k] + h <= self.upper[k] {
                offsets.push(h);
            } else {
                offsets.push(-h);
            }
            for d in offsets {
                let mut p = self.x.clone();
                p[k] = (self.x[k] + d).clamp(self.lower[k], self.upper[k]);
                points.push(p);
                owners.push(k);
            }
        }
        (points, owners)
    }

    /// One iteration: a Jacobian, then trial steps until one lowers J. Returns whether the
    /// run goes on.
    pub fn step(&mut self, res: &dyn Residuals) -> bool {
        if self.stop.is_some() {
            return false;
        }
        if self.pending.is_none() {
            match self.jacobian(res) {
                Some(model) => self.pending = Some(model),
                None => return false,
            }
        }
        self.trials(res)
    }

    /// The Gauss-Newton model at `x` from one batch of differences (with the start's own
    /// simulation in the first batch); None when the run stops.
    fn jacobian(&mut self, res: &dyn Residuals) -> Option<Pending> {
        let n = self.x.len();
        let (mut batch, owners) = self.difference_points();
        let start = self.r.is_empty();
        if start {
            batch.insert(0, self.x.clone());
        }
        if !self.fits(batch.len() as u64) {
            return None;
        }
        let mut values = res.residuals(&batch).into_iter();
        self.evaluations += batch.len() as u64;
        let mut points = batch.into_iter();
        if start {
            points.next();
            match values.next() {
                Some(Ok(r)) if r.iter().all(|v| v.is_finite()) => {
                    self.f = res.sum_of_squares(&r);
                    self.f0 = self.f;
                    self.r = r;
                    self.lambda = self.config.lambda0;
                }
                _ => {
                    self.stop = Some(LmStop::StartFailed);
                    return None;
                }
            }
        }
        // Columns d r / d z_k (z: the parameter scaled to [0, 1] by its bounds). A failed
        // difference leaves its column zero: that parameter does not move this iteration.
        let m = self.r.len();
        let mut taken: Vec<Vec<(f64, Vec<f64>)>> = vec![vec![]; n];
        for ((p, v), k) in points.zip(values).zip(owners) {
            match v {
                Ok(r) if r.len() == m && r.iter().all(|v| v.is_finite()) => {
                    taken[k].push(((p[k] - self.x[k]) / self.range(k), r))
                }
                _ => self.failed_differences += 1,
            }
        }
        let columns: Vec<Vec<f64>> = taken
            .iter()
            .map(|t| match t.as_slice() {
                [(dz, r)] => (0..m).map(|i| (r[i] - self.r[i]) / dz).collect(),
                [(da, ra), (db, rb)] => (0..m).map(|i| (ra[i] - rb[i]) / (da - db)).collect(),
                _ => vec![0.0; m],
            })
            .collect();
        let a: Vec<f64> = (0..n * n)
            .map(|ij| dot(&columns[ij / n], &columns[ij % n]))
            .collect();
        let g: Vec<f64> = columns.iter().map(|c| dot(c, &self.r)).collect();
        // Held: at a bound with the descent direction -g pointing out of the box.
        let free: Vec<usize> = (0..n)
            .filter(|&k| {
                let out_low = self.x[k] <= self.lower[k] && g[k] > 0.0;
                let out_high = self.x[k] >= self.upper[k] && g[k] < 0.0;
                !(out_low || out_high)
            })
            .collect();
        if free.iter().all(|&k| g[k] == 0.0) {
            self.stop = Some(LmStop::Stationary);
            return None;
        }
        Some(Pending {
            a,
            g,
            free,
            rejected: 0,
        })
    }

    /// Trial steps from the pending model until one lowers J (the iteration ends) or the run
    /// stops (the model stays pending, so a larger budget continues this very iteration).
    fn trials(&mut self, res: &dyn Residuals) -> bool {
        let Some(model) = self.pending.take() else {
            return true;
        };
        let (n, m) = (self.x.len(), self.r.len());
        let Pending {
            a,
            g,
            free,
            mut rejected,
        } = model;
        let nf = free.len();
        let max_diag = free.iter().map(|&k| a[k * n + k]).fold(0.0, f64::max);
        // A floor keeps parameters without effect (zero columns) from making the system
        // singular; Marquardt's scaling otherwise.
        let diag: Vec<f64> = free
            .iter()
            .map(|&k| a[k * n + k].max(1e-12 * max_diag).max(1e-300))
            .collect();
        loop {
            let keep = |lm: &mut Lm, rejected: u32| {
                lm.pending = Some(Pending {
                    a: a.clone(),
                    g: g.clone(),
                    free: free.clone(),
                    rejected,
                });
            };
            let mut system = DMatrix::from_fn(nf, nf, |i, j| a[free[i] * n + free[j]]);
            for i in 0..nf {
                system[(i, i)] += self.lambda * diag[i];
            }
            let rhs = DVector::from_iterator(nf, free.iter().map(|&k| -g[k]));
            let Some(chol) = system.cholesky() else {
                if !self.reject(&mut rejected) {
                    return false;
                }
                continue;
            };
            let delta = chol.solve(&rhs);
            let mut trial = self.x.clone();
            for (i, &k) in free.iter().enumerate() {
                trial[k] =
                    (self.x[k] + delta[i] * self.range(k)).clamp(self.lower[k], self.upper[k]);
            }
            if trial == self.x {
                self.stop = Some(LmStop::Stationary);
                return false;
            }
            if !self.fits(1) {
                keep(self, rejected);
                return false;
            }
            let value = res.residuals(std::slice::from_ref(&trial)).pop();
            self.evaluations += 1;
            let (r, f) = match value {
                Some(Ok(r)) if r.len() == m => {
                    let f = res.sum_of_squares(&r);
                    (r, if f.is_nan() { f64::INFINITY } else { f })
                }
                _ => (vec![], f64::INFINITY),
            };
            if f < self.f {
                // The projected step's predicted fall |r|^2 - |r + J dz|^2 = -2 g.dz - dz.A dz.
                let dz: Vec<f64> = (0..n)
                    .map(|k| (trial[k] - self.x[k]) / self.range(k))
                    .collect();
                let quad: f64 = (0..n)
                    .map(|i| dz[i] * dot(&a[i * n..(i + 1) * n], &dz))
                    .sum();
                let predicted = -2.0 * dot(&g, &dz) - quad;
                let rho = (self.f - f) / predicted;
                if predicted > 0.0 && rho.is_finite() {
                    self.lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                }
                self.nu = 2.0;
                let fall = (self.f - f) / self.f;
                self.x = trial;
                self.r = r;
                self.f = f;
                self.iterations += 1;
                self.history.push(Iteration {
                    evaluations: self.evaluations,
                    cost: f,
                    lambda: self.lambda,
                    rejected,
                    held: n - nf,
                });
                self.small_falls = match fall < self.config.rel_tol {
                    true => self.small_falls + 1,
                    false => 0,
                };
                if self.small_falls >= self.config.small_falls.max(1) {
                    self.stop = Some(LmStop::Converged);
                    return false;
                }
                return true;
            }
            if !self.reject(&mut rejected) {
                return false;
            }
        }
    }

    /// A rejected trial: lambda up by Nielsen's doubling factor; false once the iteration has
    /// used its trials.
    fn reject(&mut self, rejected: &mut u32) -> bool {
        *rejected += 1;
        self.lambda *= self.nu;
        self.nu *= 2.0;
        if *rejected >= self.config.max_trials || !self.lambda.is_finite() || self.lambda > 1e16 {
            self.stop = Some(LmStop::NoProgress);
            return false;
        }
        true
    }

    /// Writes the state as JSON to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        write_state(self, path, "the refinement state")
    }

    /// Reads a state written by [`Lm::save`].
    pub fn resume(path: &Path) -> Result<Lm, String> {
        read_state(
            path,
            "refinement state",
            "; remove it or leave out --resume",
            Lm::validate,
        )
    }

    /// Iterates until the run stops, calling `on_iteration` after each iteration and saving
    /// the state there (and at the end) when `checkpoint` is given.
    pub fn run(
        &mut self,
        res: &dyn Residuals,
        checkpoint: Option<&Path>,
        mut on_iteration: impl FnMut(&Lm),
    ) -> Result<(), String> {
        loop {
            let more = self.step(res);
            on_iteration(self);
            if let Some(path) = checkpoint {
                self.save(path)?;
            }
            if !more {
                return Ok(());
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| a * b).sum()
}

// ------------------------------------------------------------------------------------------
// Inside `stance fit`

/// The refinement's checkpoint in the fit folder.
pub const CHECKPOINT: &str = "refine_checkpoint.json";

/// Refinement budget of `stance fit --refine lm` unless `--refine-evaluations` says otherwise.
pub const DEFAULT_REFINE_EVALUATIONS: u64 = 3_000;

/// How a fit shares its budget between the optimizer and the refinement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Plan {
    /// `--method lm`: no optimizer, the refinement from the generic start.
    pub alone: bool,
    /// Whether a refinement runs.
    pub refine: bool,
    /// The optimizer's budget (the total less the refinement's own).
    pub optimizer_evaluations: u64,
}

impl Plan {
    /// Checks `--method`, `--refine` and `--refine-evaluations` against `--max-evaluations`
    /// (the total of both phases).
    pub fn new(
        method: &str,
        refine: Option<&str>,
        refine_evaluations: Option<u64>,
        max_evaluations: u64,
    ) -> Result<Plan, String> {
        match refine {
            None | Some("lm") => {}
            Some(other) => {
                return Err(format!(
                    "--refine {other}: unknown refinement; use --refine lm (Levenberg-Marquardt)"
                ))
            }
        }
        if method == "lm" {
            if refine.is_some() {
                return Err("--refine lm with --method lm: the method is already the refinement; leave out --refine".into());
            }
            if refine_evaluations.is_some() {
                return Err("--refine-evaluations is for --refine lm after another method; with --method lm the budget is --max-evaluations".into());
            }
            return Ok(Plan {
                alone: true,
                refine: true,
                optimizer_evaluations: 0,
            });
        }
        let Some(_) = refine else {
            if let Some(n) = refine_evaluations {
                return Err(format!(
                    "--refine-evaluations {n} without --refine lm: add --refine lm, or leave it out"
                ));
            }
            return Ok(Plan {
                alone: false,
                refine: false,
                optimizer_evaluations: max_evaluations,
            });
        };
        let own = refine_evaluations.unwrap_or(DEFAULT_REFINE_EVALUATIONS);
        if own == 0 {
            return Err("--refine-evaluations 0: the refinement needs simulations (at least one Jacobian: parameters + 1)".into());
        }
        if own >= max_evaluations {
            return Err(format!(
                "--refine-evaluations {own} is not below --max-evaluations {max_evaluations}, the total of {method} and the refinement: raise --max-evaluations or lower --refine-evaluations"
            ));
        }
        Ok(Plan {
            alone: false,
            refine: true,
            optimizer_evaluations: max_evaluations - own,
        })
    }
}

/// What the refinement did, for fit.json and the fit's result.
#[derive(Clone, Debug, Serialize)]
pub struct Refinement {
    pub method: &'static str,
    /// The refined point and its J.
    #[serde(skip)]
    pub x: Vec<f64>,
    pub cost_before: f64,
    pub cost_after: f64,
    pub iterations: u64,
    pub simulations: u64,
    /// Simulations of this (resumed) run.
    #[serde(skip)]
    pub simulations_this_run: u64,
    pub failed_differences: u64,
    pub stop: Option<LmStop>,
    pub seconds_this_run: f64,
    pub config: LmConfig,
    pub history: Vec<Iteration>,
}

/// Refines the fit from `x0` with `budget` simulations: resumes `out`/[`CHECKPOINT`] when
/// `resume` and it exists (it must have started from `x0`), else starts afresh (removing an
/// older one); saves it after every iteration; progress through `monitor` counted on from
/// `done_before` simulations of the fit's `total`.
#[allow(clippy::too_many_arguments)]
pub fn refine_fit<D: Dynamics>(
    problem: &Problem<'_, D>,
    x0: &[f64],
    budget: u64,
    out: &Path,
    resume: bool,
    done_before: u64,
    total: u64,
    monitor: &dyn Monitor,
) -> Result<Refinement, String> {
    let path = out.join(CHECKPOINT);
    let (lower, upper) = problem.scenario.layout.bounds();
    let config = LmConfig {
        max_evaluations: budget,
        ..LmConfig::default()
    };
    let fresh = Lm::new(lower, upper, x0.to_vec(), config)?;
    let mut lm = if resume && path.exists() {
        let mut lm = Lm::resume(&path)?;
        lm.set_max_evaluations(budget);
        if lm.x0 != fresh.x0
            || lm.lower != fresh.lower
            || lm.upper != fresh.upper
            || lm.config != fresh.config
        {
            return Err(format!(
                "{}: the interrupted refinement started from another point or with other settings than this fit gives it; leave out --resume to start afresh",
                path.display()
            ));
        }
        monitor.note(&format!(
            "resuming the refinement from {} ({} simulations done, J {:.1})",
            path.display(),
            lm.evaluations,
            lm.f
        ));
        lm
    } else {
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(format!("{}: cannot remove: {e}", path.display()))
            }
            _ => {}
        }
        fresh
    };
    monitor.note(&format!(
        "refining by Levenberg-Marquardt: up to {budget} simulations, {} per Jacobian",
        x0.len()
    ));
    let start = Instant::now();
    let already = lm.evaluations;
    monitor.start(total, done_before + already, "sims");
    lm.run(&FitResiduals { problem }, Some(&path), |lm| {
        let rate = (lm.evaluations - already) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        monitor.progress(
            done_before + lm.evaluations,
            &format!(
                "LM J {:.1}  lambda {:.1e}  {rate:.0} sims/s",
                lm.f, lm.lambda
            ),
        );
    })?;
    monitor.finish();
    if lm.r.is_empty() {
        let why = match lm.evaluations {
            0 => format!("its budget of {budget} simulations is smaller than one Jacobian ({} simulations): give it more", x0.len() + 1),
            _ => {
                let s = &problem.scenario;
                match problem.residuals(&mut s.simulator(), x0, &mut Trajectory::default()) {
                    Err(e) => format!("the start point's simulation fails: {e}"),
                    Ok(_) => "the start point's simulation failed".into(),
                }
            }
        };
        return Err(format!(
            "the Levenberg-Marquardt refinement could not start: {why}"
        ));
    }
    Ok(Refinement {
        method: "lm",
        x: lm.x.clone(),
        cost_before: lm.f0,
        cost_after: lm.f,
        iterations: lm.iterations,
        simulations: lm.evaluations,
        simulations_this_run: lm.evaluations - already,
        failed_differences: lm.failed_differences,
        stop: lm.stop,
        seconds_this_run: start.elapsed().as_secs_f64(),
        config: lm.config.clone(),
        history: lm.history.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(x: &[f64]) -> Result<Vec<f64>, String> {
        // r = A x - b with A = [[1, 2], [3, 4], [5, 6]], b = (1, 2, 4): full rank.
        Ok(vec![
            x[0] + 2.0 * x[1] - 1.0,
            3.0 * x[0] + 4.0 * x[1] - 2.0,
            5.0 * x[0] + 6.0 * x[1] - 4.0,
        ])
    }

    #[test]
    fn plans_share_the_budget_and_name_bad_flags() {
        let p = Plan::new("cmaes", Some("lm"), None, 10_000).unwrap();
        assert_eq!(
            (p.alone, p.refine, p.optimizer_evaluations),
            (false, true, 7_000)
        );
        let p = Plan::new("lm", None, None, 500).unwrap();
        assert!(p.alone && p.refine);
        let p = Plan::new("cmaes", None, None, 500).unwrap();
        assert_eq!((p.refine, p.optimizer_evaluations), (false, 500));
        for (method, refine, own, total, says) in [
            ("cmaes", Some("bfgs"), None, 10_000, "--refine bfgs"),
            ("lm", Some("lm"), None, 10_000, "leave out --refine"),
            (
                "lm",
                None,
                Some(100),
                10_000,
                "--refine-evaluations is for --refine lm",
            ),
            ("cmaes", None, Some(100), 10_000, "without --refine lm"),
            (
                "cmaes",
                Some("lm"),
                Some(0),
                10_000,
                "--refine-evaluations 0",
            ),
            (
                "cmaes",
                Some("lm"),
                Some(10_000),
                10_000,
                "not below --max-evaluations",
            ),
        ] {
            let e = Plan::new(method, refine, own, total).unwrap_err();
            assert!(e.contains(says), "{e}");
        }
    }

    #[test]
    fn a_linear_problem_is_solved_in_one_iteration() {
        // Least squares of A x = b: the normal equations give x = (2/3, 1/12).
        let config = LmConfig {
            lambda0: 1e-12,
            max_evaluations: 100,
            ..LmConfig::default()
        };
        let mut lm = Lm::new(vec![-5.0; 2], vec![5.0; 2], vec![0.0, 0.0], config).unwrap();
        lm.run(&parallel(linear), None, |_| {}).unwrap();
        assert!((lm.x[0] - 2.0 / 3.0).abs() < 1e-9, "{:?}", lm.x);
        assert!((lm.x[1] - 1.0 / 12.0).abs() < 1e-9, "{:?}", lm.x);
        // Forward differences of a linear function are exact (to rounding): the first
        // iteration (3 simulations for the Jacobian and start, one trial) reaches the minimum
        // J = 1/6, later ones only rounding-level falls.
        let first = &lm.history[0];
        assert_eq!(first.evaluations, 4, "{lm:?}");
        assert!((first.cost - 1.0 / 6.0).abs() < 1e-12, "{lm:?}");
    }

    #[test]
    fn failed_points_are_rejected_not_taken() {
        // Residuals fail beyond x = 0.6: the unconstrained optimum x = 1 is never reached,
        // and the run ends below 0.6 with a finite J.
        let f = |x: &[f64]| {
            if x[0] > 0.6 {
                Err("fails".to_string())
            } else {
                Ok(vec![x[0] - 1.0])
            }
        };
        let mut lm = Lm::new(vec![0.0], vec![2.0], vec![0.0], LmConfig::default()).unwrap();
        lm.run(&parallel(f), None, |_| {}).unwrap();
        assert!(lm.x[0] <= 0.6 && lm.f.is_finite() && lm.f < 1.0, "{lm:?}");
    }
}
