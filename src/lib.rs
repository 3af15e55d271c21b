//! The stance package: command-line commands as a library, so tests and benchmarks share them.

pub mod cli;
