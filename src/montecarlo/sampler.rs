//! The perturbed heel-strike states of a Monte Carlo study: the mean state of the trials
//! plus Gaussian noise with the trials' between-trial SD.
//!
//! Perturbed: the angle of every skeletal revolute coordinate (the initial segment
//! angles) and the speed of every skeletal coordinate (angular and linear velocities).
//! Not perturbed: wobbling-mass coordinates (each wobbling mass starts at rest at zero
//! spring force) and the positions of prismatic coordinates (the pelvis translations:
//! the vertical one is reset so that the lowest contact point is on the floor, the
//! horizontal ones do not change the motion on a level floor).

use crate::rng::SampleRng;
use crate::trials::Trial;
use stance_model::{AxisKind, Model};

/// One perturbed variable of the heel-strike state.
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbed {
    /// Coordinate index (the model's state order).
    pub coordinate: usize,
    pub name: String,
    /// A speed (u) or a position (q).
    pub speed: bool,
    /// Revolute coordinate: rad inside, degrees in files.
    pub revolute: bool,
    /// Mean over the trials, SI units (rad, m, rad/s, m/s).
    pub mean: f64,
    /// Between-trial SD (n - 1 denominator), SI units.
    pub sd: f64,
}

impl Perturbed {
    /// Factor from SI to the units of files and reports (degrees for angles).
    pub fn display_scale(&self) -> f64 {
        if self.revolute {
            180.0 / std::f64::consts::PI
        } else {
            1.0
        }
    }

    /// Unit of files and reports: deg, deg/s, m or m/s.
    pub fn unit(&self) -> &'static str {
        match (self.revolute, self.speed) {
            (true, false) => "deg",
            (true, true) => "deg_per_s",
            (false, false) => "m",
            (false, true) => "m_per_s",
        }
    }

    /// Column name of the perturbation in `samples.csv`, e.g. `delta_q_hip_flexion_deg`.
    pub fn column(&self) -> String {
        format!(
            "delta_{}_{}_{}",
            if self.speed { "u" } else { "q" },
            self.name,
            self.unit()
        )
    }
}

/// Draws the perturbations of a study and applies them to its mean state.
#[derive(Debug, Clone)]
pub struct Sampler {
    pub vars: Vec<Perturbed>,
    /// Mean heel-strike coordinates and speeds (length nq).
    pub q0: Vec<f64>,
    pub u0: Vec<f64>,
}

impl Sampler {
    /// The perturbed variables of `model` with their SD over `trials` around the mean
    /// state `q0`, `u0` (the mean of the trials: `Problem::q0`, `Problem::u0`).
    pub fn new(model: &Model, q0: &[f64], u0: &[f64], trials: &[Trial]) -> Result<Sampler, String> {
        if trials.len() < 2 {
            return Err(format!(
                "{} trial(s): a between-trial SD needs at least 2",
                trials.len()
            ));
        }
        let n = trials.len() as f64;
        let wobbling: Vec<usize> = model.wobbling.iter().flat_map(|w| w.coordinates).collect();
        let mut vars = vec![];
        for speed in [false, true] {
            for (c, coord) in model.coordinates.iter().enumerate() {
                let revolute = coord.kind == AxisKind::Revolute;
                if wobbling.contains(&c) || (!speed && !revolute) {
                    continue;
                }
                let (mean, value): (f64, fn(&Trial, usize) -> f64) = if speed {
                    (u0[c], |t, c| t.u0[c])
                } else {
                    (q0[c], |t, c| t.q0[c])
                };
                let m = trials.iter().map(|t| value(t, c)).sum::<f64>() / n;
                let var = trials
                    .iter()
                    .map(|t| (value(t, c) - m).powi(2))
                    .sum::<f64>()
                    / (n - 1.0);
                if !(mean.is_finite() && var.is_finite()) {
                    return Err(format!(
                        "the heel-strike {} of '{}' over the {} trials is not a finite number (mean {mean}, SD {}): a data value is out of range; check the data files (units, inDegrees)",
                        if speed { "speed" } else { "angle" },
                        coord.name,
                        trials.len(),
                        var.sqrt()
                    ));
                }
                vars.push(Perturbed {
                    coordinate: c,
                    name: coord.name.clone(),
                    speed,
                    revolute,
                    mean,
                    sd: var.sqrt(),
                });
            }
        }
        Ok(Sampler {
            vars,
            q0: q0.to_vec(),
            u0: u0.to_vec(),
        })
    }

    /// The perturbation of sample `index` (SI units, one per [`Sampler::vars`]): the
    /// variable's SD times `sd_scale` times a standard normal deviate, drawn in
    /// variable order from [`SampleRng::for_sample`]`(seed, index)`.
    pub fn draw(&self, seed: u64, index: u64, sd_scale: f64, delta: &mut Vec<f64>) {
        let mut rng = SampleRng::for_sample(seed, index);
        delta.clear();
        for v in &self.vars {
            let d = v.sd * sd_scale * rng.normal();
            // No negative zeros in the files when the SD (or the scale) is zero.
            delta.push(if d == 0.0 { 0.0 } else { d });
        }
    }

    /// The heel-strike state of a perturbation: the mean state plus `delta`.
    pub fn state(&self, delta: &[f64], q: &mut Vec<f64>, u: &mut Vec<f64>) {
        q.clone_from(&self.q0);
        u.clone_from(&self.u0);
        for (v, d) in self.vars.iter().zip(delta) {
            if v.speed {
                u[v.coordinate] += d;
            } else {
                q[v.coordinate] += d;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: a data value of 1e308 gave an infinite SD, which run.json stored as
    /// `"sd": null` and then could not read back. Now the sampler refuses it, naming the
    /// coordinate.
    #[test]
    fn a_non_finite_sd_is_refused() {
        let model = Model::load(crate::bundled::model()).unwrap();
        let nq = model.nq();
        let trial = |x: f64| Trial {
            label: "t".into(),
            heel_strike: 0.0,
            values: vec![],
            q0: vec![x; nq],
            u0: vec![0.1; nq],
        };
        let trials = [trial(0.1), trial(1e308)];
        let (q0, u0) = (vec![0.5e308; nq], vec![0.1; nq]);
        let e = Sampler::new(&model, &q0, &u0, &trials).unwrap_err();
        assert!(
            e.contains("not a finite number") && e.contains("angle of '"),
            "{e}"
        );
        let fine = [trial(0.1), trial(0.2)];
        let s = Sampler::new(&model, &vec![0.15; nq], &u0, &fine).unwrap();
        assert!(s.vars.iter().all(|v| v.sd.is_finite()));
    }
}
