//! The fit: its 61 parameters (stimulation nodes and pelvis wobbling-mass values) and the
//! paper's cost J (Eq. 7) between a simulation and the measured target.

use crate::trials::{Target, MEASURED, SAMPLES};
use stance_model::Model;
use stance_runtime::simulate::{RunConfig, SimulationError, Simulator, Trajectory, NODE_TIMES};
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

/// The simulated values of the measured variables at 1..200 ms, in [`MEASURED`] order.
pub fn simulated_variables(model: &Model, traj: &Trajectory) -> Vec<Vec<f64>> {
    let nq = model.nq();
    let coords: Vec<Option<usize>> = MEASURED.iter().map(|m| model.coordinate_index(m)).collect();
    (0..MEASURED.len())
        .map(|j| {
            (1..=SAMPLES)
                .map(|s| match (j, coords[j]) {
                    (0..=2, _) => traj.grf[3 * s + j],
                    (_, Some(c)) => traj.q[nq * s + c],
                    _ => f64::NAN,
                })
                .collect()
        })
        .collect()
}

/// J = sum over the target's variables j and samples i of ((V_ij - Vhat_ij) / SD_j)^2.
pub fn cost(target: &Target, simulated: &[Vec<f64>]) -> f64 {
    target
        .variables
        .iter()
        .map(|&j| {
            simulated[j]
                .iter()
                .zip(&target.mean[j])
                .map(|(s, m)| ((m - s) / target.sd[j]).powi(2))
                .sum::<f64>()
        })
        .sum()
}

/// RMS (fit or prediction error) / SD per variable: sqrt(mean_i ((V_ij - Vhat_ij)/SD_j)^2).
pub fn rms_over_sd(target: &Target, simulated: &[Vec<f64>], j: usize, samples: usize) -> f64 {
    let s: f64 = (0..samples)
        .map(|i| ((target.mean[j][i] - simulated[j][i]) / target.sd[j]).powi(2))
        .sum();
    (s / samples as f64).sqrt()
}

/// The cost of a failed simulation: larger than any fit, finite so optimizers can rank it.
pub const FAILED_COST: f64 = 1e12;

/// Simulates one parameter vector from the target's mean heel-strike state.
pub struct Problem<'a, D: Dynamics> {
    pub model: &'a Model,
    pub dynamics: &'a D,
    pub target: &'a Target,
    pub layout: Layout,
    /// Base configuration (tolerances, duration) the parameters are written into.
    pub base: RunConfig,
    /// Mean heel-strike coordinates and speeds of the trials.
    pub q0: Vec<f64>,
    pub u0: Vec<f64>,
}

impl<'a, D: Dynamics> Problem<'a, D> {
    pub fn new(
        model: &'a Model,
        dynamics: &'a D,
        target: &'a Target,
        base: RunConfig,
    ) -> Problem<'a, D> {
        let n = target.trials.len() as f64;
        let mean = |f: fn(&crate::trials::Trial) -> &Vec<f64>| -> Vec<f64> {
            (0..model.nq())
                .map(|i| target.trials.iter().map(|t| f(t)[i]).sum::<f64>() / n)
                .collect()
        };
        Problem {
            model,
            dynamics,
            target,
            layout: Layout::new(model),
            base,
            q0: mean(|t| &t.q0),
            u0: mean(|t| &t.u0),
        }
    }

    /// Runs the simulation of `x` from (`q0`, `u0`).
    pub fn simulate(
        &self,
        sim: &mut Simulator<'_, D>,
        x: &[f64],
        q0: &[f64],
        u0: &[f64],
        out: &mut Trajectory,
    ) -> Result<(), SimulationError> {
        let mut cfg = self.base.clone();
        self.layout.apply(x, &mut cfg);
        sim.run(&cfg, q0, u0, out)
    }

    /// J of `x`; [`FAILED_COST`] when the simulation fails.
    pub fn cost(&self, sim: &mut Simulator<'_, D>, x: &[f64], out: &mut Trajectory) -> f64 {
        match self.simulate(sim, x, &self.q0, &self.u0, out) {
            Ok(()) => {
                let j = cost(self.target, &simulated_variables(self.model, out));
                if j.is_finite() {
                    j
                } else {
                    FAILED_COST
                }
            }
            Err(_) => FAILED_COST,
        }
    }
}
