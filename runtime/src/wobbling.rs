//! Wobbling masses: the linear spring and viscous damper per host axis that tie each
//! mass to its host segment, and the damper's derivative for the structured Jacobian.
//!
//! A wobbling mass has three coordinates, its displacement (m) along the host's axes
//! relative to its rest position, and speeds u (m/s). Per axis the spring-damper adds
//! the generalized force `-k q - b u` (N) to the mass's coordinate; `k` (N/m) and `b`
//! (N s/m) per axis are a run's values ([`crate::config::RunConfig::wobbling`]).

use stance_model::Wobbling;

/// Stiffness (N/m) and damping (N s/m) per host axis of one wobbling mass.
pub type SpringDamper = ([f64; 3], [f64; 3]);

/// Adds the spring-damper forces `-k q - b u` of every wobbling mass to `tau` (length
/// nq), with `params` the (k, b) of each mass in `masses` order.
#[inline]
pub fn add_wobbling_forces(
    masses: &[Wobbling],
    params: &[SpringDamper],
    q: &[f64],
    u: &[f64],
    tau: &mut [f64],
) {
    for (w, (k, b)) in masses.iter().zip(params) {
        for axis in 0..3 {
            let c = w.coordinates[axis];
            tau[c] -= k[axis] * q[c] + b[axis] * u[c];
        }
    }
}

/// Adds the damping of [`add_wobbling_forces`], `-d tau / d u` (b on the diagonal of
/// each mass's coordinates), to `damping` (nq x nq, row-major).
#[inline]
pub fn add_wobbling_damping(
    masses: &[Wobbling],
    params: &[SpringDamper],
    nq: usize,
    damping: &mut [f64],
) {
    for (w, (_, b)) in masses.iter().zip(params) {
        for (&c, b) in w.coordinates.iter().zip(b) {
            damping[c * nq + c] += b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The damping is minus the central difference of the forces in u.
    #[test]
    fn damping_is_the_derivative_of_the_forces() {
        let nq = 7;
        let mass = |coordinates| Wobbling {
            segment: 0,
            host: 0,
            stiffness: [0.0; 3],
            damping: [0.0; 3],
            fitted: false,
            coordinates,
        };
        let masses = [mass([1, 3, 5]), mass([2, 4, 6])];
        let params = [
            ([1.0e4, 2.0e4, 3.0e4], [50.0, 60.0, 70.0]),
            ([4.0e4, 5.0e4, 6.0e4], [80.0, 90.0, 100.0]),
        ];
        let q: Vec<f64> = (0..nq).map(|k| 0.01 * k as f64 - 0.02).collect();
        let u: Vec<f64> = (0..nq).map(|k| 0.3 - 0.1 * k as f64).collect();
        let mut damping = vec![0.0; nq * nq];
        add_wobbling_damping(&masses, &params, nq, &mut damping);
        let h = 1e-6;
        for c in 0..nq {
            let (mut up, mut um) = (u.clone(), u.clone());
            up[c] += h;
            um[c] -= h;
            let (mut tp, mut tm) = (vec![0.0; nq], vec![0.0; nq]);
            add_wobbling_forces(&masses, &params, &q, &up, &mut tp);
            add_wobbling_forces(&masses, &params, &q, &um, &mut tm);
            for r in 0..nq {
                let fd = -(tp[r] - tm[r]) / (2.0 * h);
                let d = damping[r * nq + c];
                assert!(
                    (d - fd).abs() < 1e-6 * (1.0 + d.abs()),
                    "({r}, {c}): {d} vs {fd}"
                );
            }
        }
        assert_eq!(damping[nq + 1], 50.0);
        assert_eq!(damping[6 * nq + 6], 100.0);
    }
}
