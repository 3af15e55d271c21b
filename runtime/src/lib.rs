//! Runtime: the trait through which everything sees a model's dynamics, and the generic
//! (run-time, Featherstone) implementation of it.

pub mod alloc_count;
pub mod config;
pub mod contact;
pub mod dynamics;
pub mod generic;
pub mod integrate;
mod linalg;
pub mod muscle;
pub mod rhs;
pub mod rosenbrock;
pub mod simulate;
pub mod stiff;
pub mod wobbling;

pub use dynamics::{AxisKind, CoordinateInfo, Dynamics, Loads};
pub use generic::GenericDynamics;
pub use integrate::{IntegrationError, Integrator, Stats, Tolerances};
