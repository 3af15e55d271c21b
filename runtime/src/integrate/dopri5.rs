//! Adaptive explicit Runge-Kutta integration: Dormand-Prince 5(4) with embedded error control.
//!
//! [`Integrator`] advances `y' = f(t, y)` from `t0` to `t1` with the method of Dormand
//! and Prince (1980) in the form of Hairer, Nørsett & Wanner (1993, Solving ODEs I,
//! II.4 and the code DOPRI5): fifth-order steps, a fourth-order embedded estimate of the
//! local error, first-same-as-last (six new right-hand-side calls per step) and a PI
//! step-size controller with Lund stabilisation. Error control, output landing and the
//! step loop are those of [`crate::integrate`].
//!
//! [`Integrator::integrate`] does not touch the heap: all stage buffers are allocated by
//! [`Integrator::new`], and failures are plain values ([`IntegrationError`]).

use super::{
    drive, error_norm, first_non_finite, Control, IntegrationError, Scheme, Stats, Tolerances,
};

// Dormand-Prince 5(4) coefficients (Hairer, Nørsett & Wanner, table II.5.2).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
// Fifth-order weights (= the last stage's row, which is what makes FSAL work).
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Fifth minus fourth-order weights: the local error estimate.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

// Step-size controller (DOPRI5's defaults).
const SAFETY: f64 = 0.9;
/// Largest shrink (1/5) and growth (10x) of the step per attempt.
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 10.0;
/// Lund stabilisation exponent of the PI controller.
const BETA: f64 = 0.04;

/// DOPRI5's controller: error exponents for the embedded order 4.
const DOPRI5_CONTROL: Control = Control {
    accept_exponent: 0.2 - 0.75 * BETA,
    reject_exponent: 0.2 - 0.75 * BETA,
    beta: BETA,
    safety: SAFETY,
    fac_min: FAC_MIN,
    fac_max: FAC_MAX,
};

/// Dormand-Prince 5(4) integrator for states of one length, with its stage buffers.
#[derive(Debug, Clone)]
pub struct Integrator {
    n: usize,
    k: [Vec<f64>; 7],
    stage: Vec<f64>,
    y_new: Vec<f64>,
}

impl Integrator {
    /// An integrator for states of length `n`.
    pub fn new(n: usize) -> Integrator {
        Integrator {
            n,
            k: std::array::from_fn(|_| vec![0.0; n]),
            stage: vec![0.0; n],
            y_new: vec![0.0; n],
        }
    }

    /// The state length this integrator was made for.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the state is empty.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Integrates `y' = rhs(t, y)` (rhs writes the derivative into its third argument)
    /// from `t0` to exactly `t1`, updating `y` in place.
    ///
    /// `on_output(t, y)` is called at `t0`, then, with `out_every = Some(dt)`, at every
    /// `t0 + k dt` inside (t0, t1) (computed as `t0 + k as f64 * dt`, so bit-exact) and
    /// at `t1`; a grid time within 1e-9 dt of `t1` is taken as `t1`. With `None` it is
    /// called after every accepted step (the last at `t1`).
    ///
    /// On failure `y` holds the last accepted state, at the time reported in the error.
    ///
    /// # Panics
    /// On misuse only: `y.len()` other than [`Integrator::len`], `t1 < t0`, a
    /// non-positive or non-finite `out_every` or tolerance, or `h_min > h_max`.
    #[allow(clippy::too_many_arguments)]
    pub fn integrate<F, O>(
        &mut self,
        rhs: F,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        tol: &Tolerances,
        out_every: Option<f64>,
        on_output: O,
    ) -> Result<Stats, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        O: FnMut(f64, &[f64]),
    {
        drive(self, rhs, t0, t1, y, tol, out_every, on_output)
    }
}

impl Scheme for Integrator {
    const CONTROL: Control = DOPRI5_CONTROL;
    const START_EXPONENT: f64 = 0.2;

    fn len(&self) -> usize {
        self.n
    }

    fn start(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        let [k1, k2, ..] = &mut self.k;
        (k1, &mut self.stage, k2)
    }

    fn attempt<F: FnMut(f64, &[f64], &mut [f64])>(
        &mut self,
        rhs: &mut F,
        t: f64,
        step: f64,
        t_new: f64,
        y: &[f64],
        tol: &Tolerances,
        stats: &mut Stats,
    ) -> (f64, Option<usize>) {
        let Integrator {
            k, stage, y_new, ..
        } = self;
        let [k1, k2, k3, k4, k5, k6, k7] = k;
        for i in 0..stage.len() {
            stage[i] = y[i] + step * A21 * k1[i];
        }
        rhs(t + C2 * step, stage, k2);
        for i in 0..stage.len() {
            stage[i] = y[i] + step * (A31 * k1[i] + A32 * k2[i]);
        }
        rhs(t + C3 * step, stage, k3);
        for i in 0..stage.len() {
            stage[i] = y[i] + step * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        rhs(t + C4 * step, stage, k4);
        for i in 0..stage.len() {
            stage[i] = y[i] + step * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        rhs(t + C5 * step, stage, k5);
        for i in 0..stage.len() {
            stage[i] =
                y[i] + step * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        rhs(t_new, stage, k6);
        for i in 0..y_new.len() {
            y_new[i] =
                y[i] + step * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        }
        rhs(t_new, y_new, k7);
        stats.rhs_calls += 6;

        let non_finite = first_non_finite(y_new).or_else(|| first_non_finite(k7));
        let err = if non_finite.is_some() {
            f64::INFINITY
        } else {
            let e = (0..y.len()).map(|i| {
                step * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
            });
            error_norm(e, y, y_new, tol)
        };
        (err, non_finite)
    }

    fn accept(&mut self, y: &mut [f64]) {
        y.copy_from_slice(&self.y_new);
        let [k1, .., k7] = &mut self.k;
        std::mem::swap(k1, k7);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::allocations;

    fn tight() -> Tolerances {
        Tolerances::new(1e-12, 1e-14)
    }

    /// y = (x, v), x'' = -w^2 x.
    fn oscillator(w: f64) -> impl FnMut(f64, &[f64], &mut [f64]) {
        move |_, y, d| {
            d[0] = y[1];
            d[1] = -w * w * y[0];
        }
    }

    /// Max error over (0, 10] of the oscillator x(0) = 1, v(0) = 0 against cos(w t).
    fn oscillator_error(tol: &Tolerances) -> (f64, Stats) {
        let w = 2.0;
        let mut y = [1.0, 0.0];
        let mut worst = 0.0f64;
        let stats = Integrator::new(2)
            .integrate(oscillator(w), 0.0, 10.0, &mut y, tol, Some(0.5), |t, y| {
                let e = (y[0] - (w * t).cos()).abs() + (y[1] + w * (w * t).sin()).abs();
                worst = worst.max(e);
            })
            .unwrap();
        (worst, stats)
    }

    #[test]
    fn exponential_decay_matches_closed_form() {
        let lambda = [-1.0, -3.0, -0.2];
        let mut y = [1.0, 2.0, -0.5];
        let y0 = y;
        let mut integ = Integrator::new(3);
        let rhs = |_: f64, y: &[f64], d: &mut [f64]| {
            for i in 0..3 {
                d[i] = lambda[i] * y[i];
            }
        };
        let stats = integ
            .integrate(rhs, 0.0, 2.5, &mut y, &tight(), None, |_, _| {})
            .unwrap();
        for i in 0..3 {
            let exact = y0[i] * (lambda[i] * 2.5).exp();
            assert!((y[i] - exact).abs() < 1e-10, "{i}: {} vs {exact}", y[i]);
        }
        assert_eq!(stats.rhs_calls, 2 + 6 * (stats.steps + stats.rejected));
    }

    #[test]
    fn harmonic_oscillator_matches_closed_form() {
        let (err, stats) = oscillator_error(&tight());
        assert!(err < 1e-9, "error {err:e}");
        assert!(stats.steps > 0);
    }

    #[test]
    fn global_error_is_proportional_to_the_tolerance() {
        let tol = |rel: f64| Tolerances::new(rel, rel * 1e-2);
        let (e6, s6) = oscillator_error(&tol(1e-6));
        let (e9, s9) = oscillator_error(&tol(1e-9));
        let ratio = e6 / e9;
        assert!((1e2..1e4).contains(&ratio), "errors {e6:e} {e9:e}");
        // Fifth order: 1000x the accuracy for about 1000^(1/5) = 4x the steps.
        let steps = s9.steps as f64 / s6.steps as f64;
        assert!(
            (2.5..6.5).contains(&steps),
            "steps {} {}",
            s6.steps,
            s9.steps
        );
    }

    #[test]
    fn fixed_steps_converge_at_fifth_order() {
        // With a tolerance that accepts everything the step stays at h_max.
        let fixed = |h: f64| Tolerances {
            h_init: h,
            h_max: h,
            ..Tolerances::new(1e300, 1e300)
        };
        let (e1, s1) = oscillator_error(&fixed(0.1));
        let (e2, _) = oscillator_error(&fixed(0.05));
        assert_eq!(s1.rejected, 0);
        let order = (e1 / e2).log2();
        assert!((4.7..5.3).contains(&order), "observed order {order}");
    }

    #[test]
    fn outputs_land_exactly_on_the_grid_and_on_t1() {
        let mut times = vec![];
        let mut y = [1.0, 0.0];
        let tol = Tolerances {
            h_init: 0.037,
            ..Tolerances::new(1e-8, 1e-10)
        };
        Integrator::new(2)
            .integrate(
                oscillator(3.0),
                0.0,
                1.0,
                &mut y,
                &tol,
                Some(0.01),
                |t, _| times.push(t),
            )
            .unwrap();
        assert_eq!(times.len(), 101);
        for (k, &t) in times.iter().enumerate() {
            assert_eq!(t, k as f64 * 0.01, "output {k}");
        }
        assert_eq!(*times.last().unwrap(), 1.0);
        // Off-grid end: the grid inside, then t1.
        times.clear();
        Integrator::new(2)
            .integrate(
                oscillator(3.0),
                0.5,
                0.725,
                &mut y,
                &tol,
                Some(0.1),
                |t, _| times.push(t),
            )
            .unwrap();
        assert_eq!(times, [0.5, 0.6, 0.7, 0.725]);
    }

    #[test]
    fn every_step_output_is_monotone_and_ends_at_t1() {
        let mut times = vec![];
        let mut y = [1.0, 0.0];
        let stats = Integrator::new(2)
            .integrate(
                oscillator(3.0),
                0.0,
                2.0,
                &mut y,
                &Tolerances::default(),
                None,
                |t, _| times.push(t),
            )
            .unwrap();
        assert_eq!(times.len(), stats.steps + 1);
        assert!(times.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(*times.last().unwrap(), 2.0);
    }

    #[test]
    fn blow_up_is_a_typed_error() {
        // y' = y^2, y(0) = 1: y = 1 / (1 - t) leaves every bound at t = 1.
        let mut y = [1.0];
        let mut last = 0.0;
        let result = Integrator::new(1).integrate(
            |_, y, d| d[0] = y[0] * y[0],
            0.0,
            2.0,
            &mut y,
            &Tolerances::default(),
            None,
            |t, _| last = t,
        );
        let err = result.unwrap_err();
        let t = match err {
            IntegrationError::NonFinite { t, .. }
            | IntegrationError::StepSizeUnderflow { t, .. }
            | IntegrationError::StepLimit { t, .. } => t,
        };
        // The numerical solution blows up within about the tolerance of t = 1.
        assert!((0.99..1.01).contains(&t), "{err}");
        assert_eq!(t, last, "y is the last accepted state");
        assert!(y[0] > 1e3 && y[0].is_finite());
        assert!(err.to_string().contains(&format!("t = {t}")), "{err}");
    }

    #[test]
    fn nan_rhs_is_reported_as_non_finite_with_its_index() {
        let mut y = [1.0, 1.0];
        let err = Integrator::new(2)
            .integrate(
                |t, _, d| {
                    d[0] = 1.0;
                    d[1] = if t > 0.5 { f64::NAN } else { 0.0 };
                },
                0.0,
                1.0,
                &mut y,
                &Tolerances::default(),
                None,
                |_, _| {},
            )
            .unwrap_err();
        match err {
            IntegrationError::NonFinite { t, index } => {
                assert_eq!(index, 1);
                assert!(t <= 0.5 && t > 0.49, "{err}");
            }
            other => panic!("expected NonFinite, got {other}"),
        }
    }

    #[test]
    fn step_limit_is_a_typed_error() {
        let tol = Tolerances {
            max_steps: 10,
            ..tight()
        };
        let mut y = [1.0, 0.0];
        let err = Integrator::new(2)
            .integrate(oscillator(2.0), 0.0, 10.0, &mut y, &tol, None, |_, _| {})
            .unwrap_err();
        assert!(
            matches!(err, IntegrationError::StepLimit { steps: 10, t } if t > 0.0),
            "{err}"
        );
    }

    #[test]
    fn integrate_does_not_allocate() {
        let mut integ = Integrator::new(2);
        let mut y = [1.0, 0.0];
        let mut outputs = 0;
        let before = allocations();
        let result = integ.integrate(
            oscillator(2.0),
            0.0,
            3.0,
            &mut y,
            &Tolerances::default(),
            Some(0.1),
            |_, _| outputs += 1,
        );
        let count = allocations() - before;
        assert!(result.is_ok());
        assert_eq!(count, 0, "integrate allocated {count} times");
        assert_eq!(outputs, 31);
        // The counter works.
        let before = allocations();
        drop(std::hint::black_box(vec![1u8; 64]));
        assert!(allocations() > before);
    }

    #[test]
    #[should_panic(expected = "state length")]
    fn wrong_state_length_panics() {
        let mut y = [1.0];
        let _ = Integrator::new(2).integrate(
            oscillator(1.0),
            0.0,
            1.0,
            &mut y,
            &Tolerances::default(),
            None,
            |_, _| {},
        );
    }
}
