//! Measured trials: data-set files, column mappings, and the fitting target built from them.

pub mod filter;
pub mod target;

pub use filter::{
    grf_filter_text, speed_filter_flag, speed_filter_text, Before, CubicSpline, GrfFilter,
    SpeedFilter,
};
pub use target::{
    find_stances, import_trials, read_dataset, read_dataset_with, read_trials, read_trials_with,
    DatasetFile, HeelStrikeSpeeds, Import, Mapping, Pick, StanceRecord, Target, Trial,
    HEEL_STRIKE_N, MEASURED, MIN_STANCE_S, SAMPLES,
};
