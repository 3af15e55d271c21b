//! The command line's side of each subcommand: it calls the library and prints. Argument
//! parsing is in `main.rs`.

pub mod bench;
pub mod check;
pub mod dynamics_cmd;
pub mod progress;
pub mod scale_cmd;
pub mod simulate;
