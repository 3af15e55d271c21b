//! Knee-load peaks of a simulated stance: the extremes of any knee-load column with their
//! times, and the three peaks that the Monte Carlo study and the validation report.

use stance_runtime::simulate::Trajectory;

/// Knee-load columns of `Trajectory::knee`: anterior drawer force (+anterior), the
/// varus moment (+varus, so valgus is its negative) and the internal rotation moment.
pub const KNEE_DRAWER: usize = 1;
pub const KNEE_VARUS: usize = 4;
pub const KNEE_INTERNAL: usize = 5;

/// A knee-load extreme: value (N or N m) and its time after heel strike (ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    pub value: f64,
    pub time_ms: f64,
}

/// Maximum and minimum of knee-load column `k` (layout of `Trajectory::knee`); the first
/// sample wins a tie.
pub fn knee_peaks(traj: &Trajectory, k: usize) -> (Peak, Peak) {
    let mut max = Peak {
        value: f64::NEG_INFINITY,
        time_ms: 0.0,
    };
    let mut min = Peak {
        value: f64::INFINITY,
        time_ms: 0.0,
    };
    for s in 0..traj.len() {
        let v = traj.knee[6 * s + k];
        let t = traj.time[s] * 1e3;
        if v > max.value {
            max = Peak {
                value: v,
                time_ms: t,
            };
        }
        if v < min.value {
            min = Peak {
                value: v,
                time_ms: t,
            };
        }
    }
    (max, min)
}

/// Peak anterior drawer force (max of knee y force), peak valgus moment (max of minus
/// the varus moment) and peak internal rotation moment (max of knee z moment) with their
/// times; `None` when the trajectory has no knee loads or a peak is not finite.
pub fn study_peaks(traj: &Trajectory) -> Option<[Peak; 3]> {
    if traj.is_empty() || traj.knee.len() != 6 * traj.len() {
        return None;
    }
    let (drawer, _) = knee_peaks(traj, KNEE_DRAWER);
    let (_, varus_min) = knee_peaks(traj, KNEE_VARUS);
    let (internal, _) = knee_peaks(traj, KNEE_INTERNAL);
    let p = [
        drawer,
        Peak {
            value: -varus_min.value,
            time_ms: varus_min.time_ms,
        },
        internal,
    ];
    p.iter().all(|x| x.value.is_finite()).then_some(p)
}
