//! One module per group of `stance` subcommands.

pub mod bench;
pub mod check;
pub mod dynamics_cmd;
pub mod fit_cmd;
pub mod montecarlo_cmd;
pub mod output;
pub mod scale_cmd;
pub mod simfiles;
pub mod simulate_cmd;
pub mod synth_cmd;
pub mod validate_cmd;
