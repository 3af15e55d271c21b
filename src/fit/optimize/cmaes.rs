//! CMA-ES (Hansen, "The CMA evolution strategy: a tutorial") with IPOP restarts, resumable
//! bit for bit.

use super::*;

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
    pub(super) settings: Settings,
    pub(super) config: CmaesConfig,
    /// Lambda, resolved.
    pub(super) lambda: usize,
    /// Mean in the normalised space.
    #[serde(with = "exact::vec")]
    pub(super) mean: Vec<f64>,
    #[serde(with = "exact")]
    pub(super) sigma: f64,
    /// C, its eigenvectors B and the square roots D of its eigenvalues; matrices column-major.
    #[serde(with = "exact::vec")]
    pub(super) c: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub(super) b: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub(super) d: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub(super) ps: Vec<f64>,
    #[serde(with = "exact::vec")]
    pub(super) pc: Vec<f64>,
    pub(super) generation: u64,
    pub(super) evaluations: u64,
    #[serde(with = "exact::vec")]
    pub(super) best_x: Vec<f64>,
    #[serde(with = "exact")]
    pub(super) best_f: f64,
    /// The best value of the last generation.
    #[serde(with = "exact")]
    pub(super) last_f: f64,
    pub(super) stall: StallWatch,
    pub(super) stop: Option<StopReason>,
    /// Restarts made so far, and the generation the current run began at.
    #[serde(default)]
    pub(super) restarts_done: u32,
    #[serde(default)]
    pub(super) run_start: u64,
}

/// Hansen's default strategy parameters.
struct Strategy {
    pub(super) mu: usize,
    pub(super) weights: Vec<f64>,
    pub(super) mueff: f64,
    pub(super) cs: f64,
    pub(super) ds: f64,
    pub(super) cc: f64,
    pub(super) c1: f64,
    pub(super) cmu: f64,
    /// E||N(0, I)||.
    pub(super) chi_n: f64,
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
    pub(super) fn restart_if_due(&mut self) {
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

        let mut rng = Stream::new(self.settings.seed, STREAM_GENERATION, self.generation);
        let mut ys = Vec::with_capacity(self.lambda);
        let mut batch = Vec::with_capacity(self.lambda + 1);
        for _ in 0..self.lambda {
            let z = DVector::from_vec(rng.normals(n));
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
            config: Algorithm::Cmaes(self.config.clone()),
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
