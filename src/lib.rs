//! The stance package: command-line commands and data import as a library, so tests and
//! benchmarks share them.

pub mod cli;
pub mod fit;
pub mod montecarlo;
pub mod trials;
