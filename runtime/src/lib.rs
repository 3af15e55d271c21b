//! Runtime: the trait through which everything sees a model's dynamics, and the generic
//! (run-time, Featherstone) implementation of it.

pub mod alloc_count;
pub mod config;
pub mod contact;
pub mod dynamics;
pub mod generic;
pub mod integrate;
pub mod jacobian;
mod kinematics;
mod linalg;
pub mod muscle;
pub mod rhs;
pub mod simulate;
pub mod wobbling;

pub use dynamics::{AxisKind, CoordinateInfo, Dynamics, Loads};
pub use generic::GenericDynamics;
pub use integrate::dopri5::Integrator;
pub use integrate::{IntegrationError, Stats, Tolerances};

// old path, kept until the stance crate imports the new one
pub use integrate::rosenbrock;
// old path, kept until the stance crate imports the new one
pub use jacobian as stiff;
