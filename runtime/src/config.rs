//! What a run is asked to do: control nodes and stimulation, integration method and
//! tolerances, wobbling parameters, duration, output interval and locked coordinates.

use crate::integrate::Tolerances;
use crate::wobbling::SpringDamper;
use stance_model::Model;

/// Times (s) of the stimulation nodes of every control group.
pub const NODE_TIMES: [f64; 5] = [0.0, 0.05, 0.10, 0.15, 0.20];

/// Stimulation of each control group, piecewise linear through its values at
/// [`NODE_TIMES`] and held constant outside them.
#[derive(Debug, Clone, PartialEq)]
pub struct Controls {
    /// Per group (the model's `groups` order), the stimulation 0..1 at each node.
    pub values: Vec<[f64; 5]>,
}

impl Controls {
    pub fn constant(groups: usize, value: f64) -> Controls {
        Controls {
            values: vec![[value; 5]; groups],
        }
    }

    pub fn stimulation(&self, group: usize, t: f64) -> f64 {
        let v = &self.values[group];
        let dt = NODE_TIMES[1] - NODE_TIMES[0];
        let s = (t - NODE_TIMES[0]) / dt;
        if s <= 0.0 {
            return v[0];
        }
        let k = s.floor() as usize;
        if k >= v.len() - 1 {
            return v[v.len() - 1];
        }
        let f = s - k as f64;
        v[k] + f * (v[k + 1] - v[k])
    }
}

/// The integration method of a run.
///
/// The foot's friction damping (35 elements x 700 N s/m on a light segment) makes the
/// model stiff: Dormand-Prince is stability-limited (about 2,100 steps and 13,000
/// right-hand sides per 200 ms whatever the tolerance), RosenbrockW treats that
/// stiffness implicitly and is limited by accuracy only. On the bundled sidestep
/// (`tests/stiff_methods.rs`), each at its [`Method::tolerances`]: 5,156 against 14,120
/// right-hand sides, 0.57 of the time; at rel 5e-4, the loosest tolerance that meets
/// the same accuracy criterion on that run alone, 2,209 right-hand sides and 0.25 of
/// the time.
///
/// With the exact Jacobian ([`Method::Rosenbrock`]) the same integrator needs a third of
/// the steps: the structured Jacobian leaves out the muscle-tendon couplings (SEE
/// stiffness between L_CE and the joints) and the position derivatives, and dropping
/// those blocks from an exact Jacobian brings the steps back from 430 to 1,220 on the
/// bundled sidestep.
///
/// [`Method::Rosenbrock`] is the default (see `#[default]` below): code that
/// re-integrates a run with [`crate::integrate::dopri5::Integrator`] and expects the
/// simulator's exact trajectory must set [`Method::DormandPrince`] in its [`RunConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Explicit Dormand-Prince 5(4) ([`crate::integrate::dopri5`]).
    DormandPrince,
    /// Linearly implicit Rosenbrock-W ROS34PW2 ([`crate::integrate::rosenbrock`]) with the
    /// structured approximate Jacobian of [`crate::jacobian`]. The default until the
    /// exact Jacobian: about 2x faster than Dormand-Prince at matched accuracy on the
    /// bundled sidestep.
    RosenbrockW,
    /// ROS34PW2 as a Rosenbrock method: the same integrator with the exact Jacobian of
    /// the right-hand side ([`crate::rhs_jacobian`], on the generated derivatives of the
    /// dynamics), one per [`crate::rhs_jacobian::EXACT_JACOBIAN_REUSE`] steps. The
    /// default: more accurate than [`Method::RosenbrockW`] at the same tolerance (see
    /// [`Method::tolerances`]) with a third of its steps (440 against 1,311 per 200 ms
    /// over the Monte Carlo's heel strikes).
    #[default]
    Rosenbrock,
}

impl Method {
    /// The tolerances [`RunConfig::new`] gives a run with this method (pair them: a
    /// tolerance chosen for one method says little about the other).
    ///
    /// Criterion: the peak vertical GRF and the peak |anterior drawer force|,
    /// |varus/valgus moment| and |internal/external rotation moment| at the knee within
    /// 0.1 % of a Dormand-Prince rel 1e-9 reference, for the bundled sidestep and for 40
    /// random perturbations of its heel strike (angles +-5 deg, angular speeds
    /// +-50 deg/s, pelvis speeds +-0.3 m/s). Dormand-Prince keeps its rel 1e-6, abs 1e-8
    /// (0 of 40 beyond 0.1 %; 3 at 1e-5, 14 at 1e-4). RosenbrockW: rel 3e-5, abs 3e-7
    /// (one Jacobian per step: 0 of 40, worst 5.8e-4; 2 of 40 at 5e-5 and at 1e-4. With
    /// the default one per [`crate::jacobian::JACOBIAN_REUSE`] = 5 steps, 12 % faster: 1 of
    /// 40, heel strike 13's internal-rotation peak at 1.35e-3, a peak that converges
    /// erratically under either setting: 5.8e-4 / 1.35e-3 at rel 3e-5, 7.7e-4 / 1.8e-3
    /// at 1e-5, 8.5e-5 / 2.3e-4 at 3e-6 for reuse 1 / 5). The bundled run alone would
    /// allow rel 5e-4 (6.9e-4 there), but that misses 0.1 % for 23 of the 40 perturbed
    /// heel strikes (up to 1.3 %): in late stance the lightly loaded foot sticks and
    /// slips, and a velocity error that the tolerance allows becomes a large
    /// friction-force error (b_f = 700 N s/m per element).
    ///
    /// Rosenbrock (exact Jacobian): rel 3e-5, abs 3e-7, by issue 12's criterion on the
    /// Monte Carlo's own 150 perturbed heel strikes of the bundled fit
    /// (`tests/integrator_accuracy.rs`, Dormand-Prince rel 1e-10 reference; at least 147
    /// within 0.1 %, all within 0.5 %): 149 and 150 (worst 1.2e-3), 440 steps per run.
    /// Looser fails: rel 5e-5 143 within 0.1 % (373 steps), 1e-4 137 (317), 2e-4 111 and
    /// 6 beyond 0.5 % (282). RosenbrockW at its rel 3e-5 gives 144 and 150 (worst
    /// 3.1e-3) with 1,311 steps on the same heel strikes.
    pub fn tolerances(self) -> Tolerances {
        let (rel, abs) = match self {
            Method::DormandPrince => (1e-6, 1e-8),
            Method::RosenbrockW => (3e-5, 3e-7),
            Method::Rosenbrock => (3e-5, 3e-7),
        };
        Tolerances {
            max_steps: 200_000,
            ..Tolerances::new(rel, abs)
        }
    }
}

/// Everything a run needs besides the model and its heel-strike state.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub controls: Controls,
    /// Per wobbling mass (the model's `wobbling` order): stiffness (N/m) and damping
    /// (N s/m) per host axis. Fitted values of a run replace the model file's.
    pub wobbling: Vec<SpringDamper>,
    /// Simulated time, s.
    pub duration: f64,
    /// Output interval, s.
    pub output_dt: f64,
    pub tolerances: Tolerances,
    pub method: Method,
    /// Coordinates held at their heel-strike value with zero speed (ascending indices),
    /// like OpenSim's locked coordinates: a joint that the data's own model did not
    /// move. The constraint's generalized force is whatever keeps the coordinate still;
    /// it shows in the joint reaction loads.
    pub locked: Vec<usize>,
}

impl RunConfig {
    /// 200 ms, outputs every 1 ms, the model's wobbling values, all groups at `stimulation`,
    /// the default [`Method`] with its [`Method::tolerances`].
    pub fn new(model: &Model, stimulation: f64) -> RunConfig {
        RunConfig {
            controls: Controls::constant(model.groups.len(), stimulation),
            wobbling: model
                .wobbling
                .iter()
                .map(|w| (w.stiffness, w.damping))
                .collect(),
            duration: 0.2,
            output_dt: 0.001,
            tolerances: Method::default().tolerances(),
            method: Method::default(),
            locked: Vec::new(),
        }
    }
}
