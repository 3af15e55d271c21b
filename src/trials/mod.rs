//! Measured trials: OpenSim/CSV tables, column mappings, and the fitting target built from them.

pub mod table;
pub mod target;

pub use table::Table;
pub use target::{
    read_dataset, read_trials, DatasetFile, Mapping, Target, Trial, MEASURED, SAMPLES,
};
