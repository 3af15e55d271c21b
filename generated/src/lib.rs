//! Generated equations of motion for the model files in model/, one module per model.
//!
//! Each module holds the sizes, the info table (`COORDINATES`), the flattened functions
//! in two variants (`folded`: numbers as literals; `param`: masses, inertias and lengths
//! at run time) and the types `Folded` and `Param` that implement
//! `stance_runtime::Dynamics`. Editing a model file and rebuilding regenerates them.
//!
//! [`Engine`] is the one entry point: [`Engine::for_model`] picks, for a model file, the
//! folded code, the runtime-parameter code or the generic dynamics, and the engine itself
//! implements `Dynamics` by dispatching to it.

include!(concat!(env!("OUT_DIR"), "/models.rs"));

use stance_runtime::{Dynamics, GenericDynamics};

/// What an [`Engine`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EngineKind {
    /// Generated code with the numbers of the file it was generated from as literals.
    Folded,
    /// Generated code reading the file's masses, inertias and lengths at run time.
    Param,
    /// The generic (Featherstone) dynamics, evaluated numerically.
    Generic,
}

impl EngineKind {
    /// True for the generated code (folded or runtime-parameter).
    pub fn is_generated(self) -> bool {
        self != EngineKind::Generic
    }
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EngineKind::Folded => "generated (folded)",
            EngineKind::Param => "generated (runtime parameters)",
            EngineKind::Generic => "generic (Featherstone)",
        })
    }
}

impl Engine {
    /// The engine for a model file. The one policy, first match wins:
    ///
    /// 1. [`EngineKind::Folded`]: code was generated for a model of `model.name`, the file
    ///    has its tree, and its parameters (`Model::parameters`: masses, centres of mass,
    ///    inertias, joint origins, contact points) equal, exactly, those the code was
    ///    generated from (`FOLDED_PARAMETERS`): the fastest code.
    /// 2. [`EngineKind::Param`]: code was generated for a model of that name and the file
    ///    has its tree (the same numbers of coordinates, segments and contact points and
    ///    the same coordinate names, as `Param::new` checks): that code with the file's
    ///    parameters, about 1.3x slower than folded.
    /// 3. [`EngineKind::Generic`] otherwise, with a [`note`](Engine::note) saying why: "no
    ///    generated code for a model named '...'" or "the generated code for '...' does not
    ///    fit this file (...)".
    ///
    /// It never fails. Only the parameters and the tree are compared: the gravity, the
    /// joint rotations and the axis directions are those of the file the code was
    /// generated from.
    pub fn for_model(model: &stance_model::Model) -> Engine {
        let note = match generated_engine(model) {
            Some(Ok(engine)) => return engine,
            Some(Err(e)) => format!(
                "the generated code for '{}' does not fit this file ({e})",
                model.name
            ),
            None => format!("no generated code for a model named '{}'", model.name),
        };
        Engine::Generic {
            dynamics: Box::new(GenericDynamics::new(model.clone())),
            note: Some(note),
        }
    }

    /// The generic dynamics of `model`, whatever code was generated (no note).
    pub fn generic(model: &stance_model::Model) -> Engine {
        Engine::Generic {
            dynamics: Box::new(GenericDynamics::new(model.clone())),
            note: None,
        }
    }

    /// Why [`Engine::for_model`] fell back to the generic dynamics, or None when it runs
    /// generated code (or was made by [`Engine::generic`]).
    pub fn note(&self) -> Option<&str> {
        match self {
            Engine::Generic { note, .. } => note.as_deref(),
            _ => None,
        }
    }
}

/// Every method forwards to the variant's dynamics, including the trait's provided
/// `contact_kinematics` (the generated code shares terms in it).
impl Dynamics for Engine {
    type Workspace = EngineWorkspace;

    fn sizes(&self) -> stance_model::Sizes {
        dispatch!(self, |d| d.sizes())
    }
    fn workspace(&self) -> EngineWorkspace {
        self.new_workspace()
    }
    fn mass_matrix(&self, ws: &mut EngineWorkspace, q: &[f64], m: &mut [f64]) {
        dispatch!(self, ws, |d, w| d.mass_matrix(w, q, m))
    }
    fn bias(&self, ws: &mut EngineWorkspace, q: &[f64], u: &[f64], bias: &mut [f64]) {
        dispatch!(self, ws, |d, w| d.bias(w, q, u, bias))
    }
    fn forward_dynamics(
        &self,
        ws: &mut EngineWorkspace,
        q: &[f64],
        u: &[f64],
        tau: &[f64],
        wrenches: &[f64],
        qdd: &mut [f64],
    ) {
        dispatch!(self, ws, |d, w| d
            .forward_dynamics(w, q, u, tau, wrenches, qdd))
    }
    fn forward_dynamics_derivatives(
        &self,
        ws: &mut EngineWorkspace,
        q: &[f64],
        u: &[f64],
        tau: &[f64],
        wrenches: &[f64],
        qdd: &mut [f64],
        dqdd_dq: &mut [f64],
        dqdd_du: &mut [f64],
    ) {
        dispatch!(self, ws, |d, w| d.forward_dynamics_derivatives(
            w, q, u, tau, wrenches, qdd, dqdd_dq, dqdd_du
        ))
    }
    fn reaction_loads(
        &self,
        ws: &mut EngineWorkspace,
        q: &[f64],
        u: &[f64],
        qdd: &[f64],
        wrenches: &[f64],
        loads: &mut [f64],
    ) {
        dispatch!(self, ws, |d, w| d
            .reaction_loads(w, q, u, qdd, wrenches, loads))
    }
    fn segment_poses(&self, ws: &mut EngineWorkspace, q: &[f64], poses: &mut [f64]) {
        dispatch!(self, ws, |d, w| d.segment_poses(w, q, poses))
    }
    fn contact_points(
        &self,
        ws: &mut EngineWorkspace,
        q: &[f64],
        u: &[f64],
        pos: &mut [f64],
        vel: &mut [f64],
    ) {
        dispatch!(self, ws, |d, w| d.contact_points(w, q, u, pos, vel))
    }
    fn contact_kinematics(
        &self,
        ws: &mut EngineWorkspace,
        q: &[f64],
        u: &[f64],
        pos: &mut [f64],
        vel: &mut [f64],
        poses: &mut [f64],
    ) {
        dispatch!(self, ws, |d, w| d
            .contact_kinematics(w, q, u, pos, vel, poses))
    }
    fn energy(&self, ws: &mut EngineWorkspace, q: &[f64], u: &[f64]) -> (f64, f64) {
        dispatch!(self, ws, |d, w| d.energy(w, q, u))
    }
}
