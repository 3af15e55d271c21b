//! Measured trials: OpenSim/CSV tables, column mappings, and the fitting target built from them.

pub mod filter;
pub mod table;
pub mod target;

pub use filter::SpeedFilter;
pub use table::Table;
pub use target::{
    read_dataset, read_dataset_with, read_trials, read_trials_with, DatasetFile, Mapping, Target,
    Trial, MEASURED, SAMPLES,
};
