//! What the studies simulate: a model with its engine, the base run configuration, and the
//! layout of the fitted parameters (stimulation nodes and wobbling-mass values) written
//! into it. The fit, the validation and the Monte Carlo share it.

use stance_model::Model;
use stance_runtime::config::{RunConfig, NODE_TIMES};
use stance_runtime::simulate::{SimulationError, Simulator, Trajectory};
use stance_runtime::Dynamics;

/// Physical bounds of the fitted wobbling-mass values: for a ~50 kg mass, 1.6-20 Hz.
pub const STIFFNESS_BOUNDS: (f64, f64) = (5.0e3, 8.0e5);
/// N s/m: damping ratios of about 0.03 to 3 over the stiffness range.
pub const DAMPING_BOUNDS: (f64, f64) = (50.0, 1.0e4);

/// Where each fitted number lives in the parameter vector: per control group its 5
/// stimulation nodes (group-major), then per fitted wobbling mass stiffness x, y, z and
/// damping x, y, z.
#[derive(Debug, Clone)]
pub struct Layout {
    pub groups: usize,
    /// Indices into `model.wobbling` of the fitted wobbling masses.
    pub wobbling: Vec<usize>,
}

impl Layout {
    pub fn new(model: &Model) -> Layout {
        Layout {
            groups: model.groups.len(),
            wobbling: model
                .wobbling
                .iter()
                .enumerate()
                .filter(|(_, w)| w.fitted)
                .map(|(i, _)| i)
                .collect(),
        }
    }

    /// 61 for the reference model.
    pub fn len(&self) -> usize {
        NODE_TIMES.len() * self.groups + 6 * self.wobbling.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = vec![0.0; NODE_TIMES.len() * self.groups];
        let mut hi = vec![1.0; lo.len()];
        for _ in &self.wobbling {
            lo.extend([STIFFNESS_BOUNDS.0; 3]);
            hi.extend([STIFFNESS_BOUNDS.1; 3]);
            lo.extend([DAMPING_BOUNDS.0; 3]);
            hi.extend([DAMPING_BOUNDS.1; 3]);
        }
        (lo, hi)
    }

    /// Parameter names, for reports and result files.
    pub fn names(&self, model: &Model) -> Vec<String> {
        let mut names = vec![];
        for g in &model.groups {
            names.extend(NODE_TIMES.iter().map(|t| format!("{g}@{:.0}ms", t * 1e3)));
        }
        for &w in &self.wobbling {
            let n = &model.segments[model.wobbling[w].segment].name;
            names.extend(
                ["x", "y", "z"]
                    .iter()
                    .map(|a| format!("{n}_stiffness_{a}_N_per_m")),
            );
            names.extend(
                ["x", "y", "z"]
                    .iter()
                    .map(|a| format!("{n}_damping_{a}_Ns_per_m")),
            );
        }
        names
    }

    /// Writes the parameters into a run configuration.
    pub fn apply(&self, x: &[f64], cfg: &mut RunConfig) {
        let n = NODE_TIMES.len();
        for (g, values) in cfg.controls.values.iter_mut().enumerate().take(self.groups) {
            values.copy_from_slice(&x[n * g..n * g + n]);
        }
        let mut k = n * self.groups;
        for &w in &self.wobbling {
            let (stiffness, damping) = &mut cfg.wobbling[w];
            stiffness.copy_from_slice(&x[k..k + 3]);
            damping.copy_from_slice(&x[k + 3..k + 6]);
            k += 6;
        }
    }

    /// The parameters of a run configuration (inverse of [`Layout::apply`]).
    pub fn extract(&self, cfg: &RunConfig) -> Vec<f64> {
        let mut x: Vec<f64> = cfg
            .controls
            .values
            .iter()
            .take(self.groups)
            .flatten()
            .copied()
            .collect();
        for &w in &self.wobbling {
            x.extend(cfg.wobbling[w].0);
            x.extend(cfg.wobbling[w].1);
        }
        x
    }
}

/// A model with its dynamics and the base configuration (tolerances, duration, locks) that a
/// parameter vector is written into.
pub struct Scenario<'a, D: Dynamics> {
    pub model: &'a Model,
    pub dynamics: &'a D,
    pub layout: Layout,
    /// Base configuration the parameters are written into.
    pub base: RunConfig,
}

impl<'a, D: Dynamics> Scenario<'a, D> {
    pub fn new(model: &'a Model, dynamics: &'a D, base: RunConfig) -> Scenario<'a, D> {
        Scenario {
            model,
            dynamics,
            layout: Layout::new(model),
            base,
        }
    }

    /// A simulator of this model (one per thread).
    pub fn simulator(&self) -> Simulator<'a, D> {
        Simulator::new(self.model, self.dynamics)
    }

    /// The run configuration of parameters `x`.
    pub fn config(&self, x: &[f64]) -> RunConfig {
        let mut cfg = self.base.clone();
        self.layout.apply(x, &mut cfg);
        cfg
    }

    /// Simulates parameters `x` from (`q0`, `u0`) into `out`.
    pub fn simulate(
        &self,
        sim: &mut Simulator<'_, D>,
        x: &[f64],
        q0: &[f64],
        u0: &[f64],
        out: &mut Trajectory,
    ) -> Result<(), SimulationError> {
        sim.run(&self.config(x), q0, u0, out)
    }
}
