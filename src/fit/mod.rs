//! Fitting a model's controls to measured trials: the problem (the paper's cost J), bounded
//! minimisers for expensive objectives (annealing, CMA-ES, checkpoints), a least-squares
//! refinement (Levenberg-Marquardt on J's residuals), and the fit run.

pub mod optimize;
pub mod problem;
pub mod refine;
pub mod run;

pub use problem::{generic_start, Problem};
pub use run::{
    fitted_parameters, run, FitOptions, DEFAULT_MAX_EVALUATIONS, DEFAULT_RESTARTS, DEFAULT_STALL,
};
