//! What the studies simulate: a model with its engine, the base run configuration, and the
//! layout of the fitted parameters (stimulation nodes, wobbling-mass values and any freed
//! model parameters) written into it. The fit, the validation and the Monte Carlo share it.

use serde::{Deserialize, Serialize};
use stance_model::Model;
use stance_runtime::config::{RunConfig, NODE_TIMES};
use stance_runtime::simulate::{SimulationError, Simulator, Trajectory};
use stance_runtime::Dynamics;

/// Physical bounds of the fitted wobbling-mass values: for a ~50 kg mass, 1.6-20 Hz.
pub const STIFFNESS_BOUNDS: (f64, f64) = (5.0e3, 8.0e5);
/// N s/m: damping ratios of about 0.03 to 3 over the stiffness range.
pub const DAMPING_BOUNDS: (f64, f64) = (50.0, 1.0e4);

/// Bounds of a freed strength factor (times the model file's Fmax of every muscle of a
/// control group). Muscle volumes of young adults vary about 2.5-fold at a given body size
/// (Handsfield et al. 2014), and specific tension estimates span 20-60 N/cm^2, so a factor
/// beyond 0.5-2.5 of a scaled model is not a subject but a model error.
pub const STRENGTH_BOUNDS: (f64, f64) = (0.5, 2.5);
/// Bounds of the freed sole stiffness factor (times the model file's contact stiffness k):
/// from a hard court shoe to a soft running midsole, whose heel stiffness ranges over
/// about 4x either way of the reference sole's (about 10 mm of static deformation under
/// body weight).
pub const SOLE_BOUNDS: (f64, f64) = (0.25, 4.0);
/// Bounds of the freed sole damping factor (times the model file's b): down to a nearly
/// elastic foam (running-shoe midsoles return 60-85 % of the impact energy; a first fit
/// of measured running, subject08, pressed against a lower bound of 0.25) and up to 4x.
pub const SOLE_DAMPING_BOUNDS: (f64, f64) = (0.05, 4.0);

/// A family of model-file values that a fit may free beyond the paper's 61 parameters, each
/// fitted as a factor on the model file's value (1 = the file's model).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Free {
    /// One factor per control group on the Fmax of its muscles (force scales with it at
    /// the same activation and fibre state; the contraction dynamics do not change).
    Strength,
    /// Two factors: the contact stiffness k and damping b of every contact group.
    Sole,
}

impl Free {
    pub const ALL: [Free; 2] = [Free::Strength, Free::Sole];

    pub fn name(self) -> &'static str {
        match self {
            Free::Strength => "strength",
            Free::Sole => "sole",
        }
    }

    /// The families of a comma-separated list such as `strength,sole` (each once, in
    /// [`Free::ALL`] order), or what is wrong.
    pub fn parse_list(text: &str) -> Result<Vec<Free>, String> {
        let mut free = vec![];
        for word in text.split(',').map(str::trim).filter(|w| !w.is_empty()) {
            let f = Free::ALL
                .into_iter()
                .find(|f| f.name() == word)
                .ok_or_else(|| {
                    format!("--free {text}: unknown family '{word}': use strength and/or sole, comma-separated")
                })?;
            if !free.contains(&f) {
                free.push(f);
            }
        }
        free.sort_by_key(|f| Free::ALL.iter().position(|a| a == f));
        Ok(free)
    }

    fn len(self, groups: usize) -> usize {
        match self {
            Free::Strength => groups,
            Free::Sole => 2,
        }
    }
}

/// Where each fitted number lives in the parameter vector: per control group its 5
/// stimulation nodes (group-major), then per fitted wobbling mass stiffness x, y, z and
/// damping x, y, z, then the factors of each [`Free`] family in [`Free::ALL`] order.
#[derive(Debug, Clone)]
pub struct Layout {
    pub groups: usize,
    /// Indices into `model.wobbling` of the fitted wobbling masses.
    pub wobbling: Vec<usize>,
    /// Freed model-parameter families (none: the paper's parameters only).
    pub free: Vec<Free>,
}

impl Layout {
    /// The paper's layout: stimulations and wobbling values, no model parameters.
    pub fn new(model: &Model) -> Layout {
        Layout::with_free(model, &[])
    }

    /// The paper's layout plus the factors of `free`.
    pub fn with_free(model: &Model, free: &[Free]) -> Layout {
        Layout {
            groups: model.groups.len(),
            wobbling: model
                .wobbling
                .iter()
                .enumerate()
                .filter(|(_, w)| w.fitted)
                .map(|(i, _)| i)
                .collect(),
            free: free.to_vec(),
        }
    }

    /// Stimulation nodes and wobbling values: 61 for the reference model.
    pub fn paper_len(&self) -> usize {
        NODE_TIMES.len() * self.groups + 6 * self.wobbling.len()
    }

    /// All fitted parameters: [`Layout::paper_len`] plus the freed factors.
    pub fn len(&self) -> usize {
        self.paper_len() + self.free.iter().map(|f| f.len(self.groups)).sum::<usize>()
    }

    /// The start value of every freed factor: the model file's values.
    pub fn free_start(&self) -> Vec<f64> {
        vec![1.0; self.len() - self.paper_len()]
    }

    /// The model of parameters `x`: the model file's with the freed factors applied, or
    /// None when nothing is freed (the model itself is then the one simulated).
    pub fn model_with(&self, model: &Model, x: &[f64]) -> Option<Model> {
        if self.free.is_empty() {
            return None;
        }
        let mut m = model.clone();
        let mut k = self.paper_len();
        for f in &self.free {
            match f {
                Free::Strength => {
                    for mu in &mut m.muscles {
                        mu.fmax *= x[k + mu.group];
                    }
                }
                Free::Sole => {
                    for c in &mut m.contacts {
                        c.stiffness *= x[k];
                        c.damping *= x[k + 1];
                    }
                }
            }
            k += f.len(self.groups);
        }
        Some(m)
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
        for f in &self.free {
            match f {
                Free::Strength => {
                    lo.extend(vec![STRENGTH_BOUNDS.0; self.groups]);
                    hi.extend(vec![STRENGTH_BOUNDS.1; self.groups]);
                }
                Free::Sole => {
                    lo.extend([SOLE_BOUNDS.0, SOLE_DAMPING_BOUNDS.0]);
                    hi.extend([SOLE_BOUNDS.1, SOLE_DAMPING_BOUNDS.1]);
                }
            }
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
        for f in &self.free {
            match f {
                Free::Strength => {
                    names.extend(model.groups.iter().map(|g| format!("strength_{g}_factor")))
                }
                Free::Sole => {
                    names.extend(["sole_stiffness_factor", "sole_damping_factor"].map(String::from))
                }
            }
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

    /// The parameters of a run configuration (inverse of [`Layout::apply`]; freed factors
    /// at 1, the model file's values).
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
        x.extend(self.free_start());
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
    /// `--allow-unphysical`: runs are held to the runtime's hard penetration limit only,
    /// not to [`super::PHYSICAL_PENETRATION_M`].
    pub allow_unphysical: bool,
}

impl<'a, D: Dynamics> Scenario<'a, D> {
    pub fn new(model: &'a Model, dynamics: &'a D, base: RunConfig) -> Scenario<'a, D> {
        Scenario {
            model,
            dynamics,
            layout: Layout::new(model),
            base,
            allow_unphysical: false,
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

    /// Simulates parameters `x` from (`q0`, `u0`) into `out`, held to
    /// [`super::PHYSICAL_PENETRATION_M`] unless [`Scenario::allow_unphysical`]
    /// ([`super::check_penetration`]: the rule of `stance simulate`).
    pub fn simulate(
        &self,
        sim: &mut Simulator<'_, D>,
        x: &[f64],
        q0: &[f64],
        u0: &[f64],
        out: &mut Trajectory,
    ) -> Result<(), SimulationError> {
        match self.layout.model_with(self.model, x) {
            None => sim.run(&self.config(x), q0, u0, out)?,
            // The freed values change muscle and contact laws only, which the simulator
            // reads from its model; the engine's multibody dynamics stay valid.
            Some(model) => {
                Simulator::new(&model, self.dynamics).run(&self.config(x), q0, u0, out)?
            }
        }
        super::check_penetration(self.model, out, self.allow_unphysical)
    }
}
