//! Symbolic multibody generator: expression DAG, tree formulation and Rust emitter.

pub mod derivative;
pub mod emit;
pub mod expr;
pub mod formulation;

pub use emit::{generate, names, FunctionReport, Generated, Variant};
