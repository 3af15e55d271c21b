//! Simulated annealing (Goffe, Ferrier & Rogers 1994, after Corana et al. 1987), resumable
//! bit for bit.

use super::*;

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
    pub(super) settings: Settings,
    pub(super) config: AnnealConfig,
    /// NT, resolved.
    pub(super) nt: usize,
    pub(super) started: bool,
    #[serde(with = "exact::vec")]
    pub(super) x: Vec<f64>,
    #[serde(with = "exact")]
    pub(super) f: f64,
    #[serde(with = "exact::vec")]
    pub(super) best_x: Vec<f64>,
    #[serde(with = "exact")]
    pub(super) best_f: f64,
    /// Step lengths.
    #[serde(with = "exact::vec")]
    pub(super) v: Vec<f64>,
    #[serde(with = "exact")]
    pub(super) t0: f64,
    #[serde(with = "exact")]
    pub(super) t: f64,
    /// Moves decided so far.
    pub(super) moves: u64,
    /// Accepted moves of each parameter in the current adjustment period.
    pub(super) accepted: Vec<u64>,
    pub(super) adjustments: u64,
    #[serde(with = "exact::opt")]
    pub(super) last_ratio: Option<f64>,
    pub(super) evaluations: u64,
    pub(super) stall: StallWatch,
    pub(super) stop: Option<StopReason>,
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
            let mut rng = Stream::new(self.settings.seed, STREAM_TEMPERATURE, i as u64);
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
        let mut rng = Stream::new(self.settings.seed, STREAM_MOVE, k);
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
            config: Algorithm::Anneal(self.config.clone()),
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
