//! The fit's problem: the paper's cost J (Eq. 7) between a simulation of the fitted
//! parameters and the measured target, and the fit's generic start.

pub use crate::simulation::scenario::{
    Free, Layout, Scenario, DAMPING_BOUNDS, SOLE_BOUNDS, SOLE_DAMPING_BOUNDS, STIFFNESS_BOUNDS,
    STRENGTH_BOUNDS,
};
use crate::trials::{Before, GrfFilter, Target, MEASURED, SAMPLES};
use stance_model::Model;
use stance_runtime::config::{RunConfig, NODE_TIMES};
use stance_runtime::simulate::{Simulator, Trajectory};
use stance_runtime::Dynamics;

/// The simulated values of the measured variables at 1..200 ms, in [`MEASURED`] order;
/// with `grf_filter` (the target's, [`Target::grf_filter`]) the three GRF components are
/// low-passed first, over the whole simulation from heel strike (zero force before it,
/// since the foot was in the air), at the simulation's output rate.
pub fn simulated_variables(
    model: &Model,
    traj: &Trajectory,
    grf_filter: Option<&GrfFilter>,
) -> Vec<Vec<f64>> {
    let nq = model.nq();
    let coords: Vec<Option<usize>> = MEASURED.iter().map(|m| model.coordinate_index(m)).collect();
    let filtered: Vec<Vec<f64>> = match grf_filter {
        Some(f) if traj.len() > 1 => {
            let sample_hz = 1.0 / (traj.time[1] - traj.time[0]);
            (0..3)
                .map(|j| {
                    let x: Vec<f64> = (0..traj.len()).map(|s| traj.grf[3 * s + j]).collect();
                    f.apply(&x, sample_hz, Before::Rest)
                })
                .collect()
        }
        _ => vec![],
    };
    (0..MEASURED.len())
        .map(|j| {
            (1..=SAMPLES)
                .map(|s| match (j, coords[j]) {
                    (0..=2, _) if !filtered.is_empty() => filtered[j][s],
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

/// The residuals (V_ij - Vhat_ij) / SD_j of [`cost`], variable-major ([`SAMPLES`] per variable
/// of `target.variables`), so that [`sum_of_squares`] of them is [`cost`] bit for bit.
pub fn residuals(target: &Target, simulated: &[Vec<f64>]) -> Vec<f64> {
    target
        .variables
        .iter()
        .flat_map(|&j| {
            simulated[j]
                .iter()
                .zip(&target.mean[j])
                .map(move |(s, m)| (s - m) / target.sd[j])
        })
        .collect()
}

/// J from [`residuals`]: summed per variable, then over the variables, in [`cost`]'s order
/// (and so with its rounding; (s - m) is -(m - s) exactly).
pub fn sum_of_squares(r: &[f64]) -> f64 {
    r.chunks(SAMPLES)
        .map(|c| c.iter().map(|v| v.powi(2)).sum::<f64>())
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

/// The fit's problem: a scenario, the measured target, and the target's mean heel-strike
/// state from which the fitted simulation starts.
pub struct Problem<'a, D: Dynamics> {
    pub scenario: Scenario<'a, D>,
    pub target: &'a Target,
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
        let (q0, u0) = target.mean_heel_strike(model.nq());
        Problem {
            scenario: Scenario::new(model, dynamics, base),
            target,
            q0,
            u0,
        }
    }

    /// The problem with the model-parameter families `free` fitted too.
    pub fn free(mut self, free: &[Free]) -> Self {
        self.scenario.layout = Layout::with_free(self.scenario.model, free);
        self
    }

    /// J of `x`; [`FAILED_COST`] when the simulation fails.
    pub fn cost(&self, sim: &mut Simulator<'_, D>, x: &[f64], out: &mut Trajectory) -> f64 {
        let s = &self.scenario;
        match s.simulate(sim, x, &self.q0, &self.u0, out) {
            Ok(()) => {
                let j = cost(
                    self.target,
                    &simulated_variables(s.model, out, self.target.grf_filter.as_ref()),
                );
                if j.is_finite() {
                    j
                } else {
                    FAILED_COST
                }
            }
            Err(_) => FAILED_COST,
        }
    }

    /// The [`residuals`] of `x` (J = [`sum_of_squares`] of them, as [`Problem::cost`]), or
    /// why there are none: the simulation failed or gave values that are not finite.
    pub fn residuals(
        &self,
        sim: &mut Simulator<'_, D>,
        x: &[f64],
        out: &mut Trajectory,
    ) -> Result<Vec<f64>, String> {
        let s = &self.scenario;
        s.simulate(sim, x, &self.q0, &self.u0, out)
            .map_err(|e| e.to_string())?;
        let r = residuals(
            self.target,
            &simulated_variables(s.model, out, self.target.grf_filter.as_ref()),
        );
        match r.iter().all(|v| v.is_finite()) {
            true => Ok(r),
            false => Err("the simulation gave values that are not finite".into()),
        }
    }
}

/// A generic start: every stimulation 0.2, wobbling values mid-range (not the truth), freed
/// model parameters at the model file's values.
pub fn generic_start(layout: &Layout) -> Vec<f64> {
    let mut x = vec![0.2; NODE_TIMES.len() * layout.groups];
    for _ in &layout.wobbling {
        x.extend([40_000.0; 3]);
        x.extend([500.0; 3]);
    }
    x.extend(layout.free_start());
    x
}
