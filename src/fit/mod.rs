//! Fitting model parameters: bounded minimisers for expensive objectives.

pub mod cost;
pub mod optimize;
