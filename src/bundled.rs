//! The files bundled with stance: the reference model, the plausible sidestep inputs and
//! the SYNTHETIC data set, and the default results folders.

use std::path::{Path, PathBuf};

fn bundled(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// The reference model (McLean, Su & van den Bogert 2003).
pub fn model() -> PathBuf {
    bundled("model/mclean2003.yaml")
}

/// The sidestep controls (a plausible default chosen by stance, not measured).
pub fn sidestep_controls() -> PathBuf {
    bundled("data/sidestep/controls.yaml")
}

/// The sidestep heel-strike state (a plausible default chosen by stance, not measured).
pub fn sidestep_heelstrike() -> PathBuf {
    bundled("data/sidestep/heelstrike.yaml")
}

/// The SYNTHETIC sidestep data set's folder (written by `stance synth`).
pub fn synthetic_dir() -> PathBuf {
    bundled("data/synthetic_sidestep")
}

/// The SYNTHETIC sidestep data-set file.
pub fn synthetic_dataset() -> PathBuf {
    synthetic_dir().join("dataset.yaml")
}

/// Default results folder of a fit.
pub fn fit_out() -> PathBuf {
    PathBuf::from("results/fit")
}

/// Default results folder of a Monte Carlo run.
pub fn montecarlo_out() -> PathBuf {
    PathBuf::from("results/montecarlo")
}
