//! Adaptive explicit Runge-Kutta integration: Dormand-Prince 5(4) with embedded error control.
//!
//! [`Integrator`] advances `y' = f(t, y)` from `t0` to `t1` with the method of Dormand
//! and Prince (1980) in the form of Hairer, Nørsett & Wanner (1993, Solving ODEs I,
//! II.4 and the code DOPRI5): fifth-order steps, a fourth-order embedded estimate of the
//! local error, first-same-as-last (six new right-hand-side calls per step) and a PI
//! step-size controller with Lund stabilisation.
//!
//! Error control: per component the scale is `abs + rel * max(|y_i|, |y_new_i|)`, and a
//! step is accepted when the root mean square of the error estimate over those scales
//! is at most 1 (the local error per step, not per unit step: global errors come out
//! roughly proportional to the tolerance).
//!
//! Outputs are produced by landing steps exactly on the output times, so every output
//! is a fully accurate state at exactly the requested time, not an interpolant.
//!
//! [`Integrator::integrate`] does not touch the heap: all stage buffers are allocated by
//! [`Integrator::new`], and failures are plain values ([`IntegrationError`]).

use std::fmt;

/// Error control and step limits for [`Integrator::integrate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance per component.
    pub rel: f64,
    /// Absolute tolerance per component, in the state's units.
    pub abs: f64,
    /// First step size; zero (or negative) picks one from the derivative at `t0`
    /// (Hairer's starting-step rule, one extra right-hand-side call).
    pub h_init: f64,
    /// The controller may not ask for a step shorter than this: it is
    /// [`IntegrationError::StepSizeUnderflow`]. Steps shortened to land on an output
    /// time or on `t1` are exempt. Steps that no longer change `t` in floating point
    /// always underflow, whatever `h_min` is.
    pub h_min: f64,
    /// Longest step.
    pub h_max: f64,
    /// Most step attempts (accepted and rejected) in one call.
    pub max_steps: usize,
}

impl Tolerances {
    /// The given tolerances with automatic first step, no minimum or maximum step and
    /// a million steps at most.
    pub fn new(rel: f64, abs: f64) -> Tolerances {
        Tolerances {
            rel,
            abs,
            h_init: 0.0,
            h_min: 0.0,
            h_max: f64::INFINITY,
            max_steps: 1_000_000,
        }
    }
}

impl Default for Tolerances {
    /// `rel` 1e-6, `abs` 1e-9, see [`Tolerances::new`].
    fn default() -> Tolerances {
        Tolerances::new(1e-6, 1e-9)
    }
}

/// Work done by one call of [`Integrator::integrate`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected step attempts.
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub rhs_calls: usize,
}

/// Why an integration stopped before `t1`. `y` then holds the last accepted state,
/// at time `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IntegrationError {
    /// Component `index` of the state or its derivative is NaN or infinite at the
    /// accepted time `t`, and shorter steps did not help.
    NonFinite { t: f64, index: usize },
    /// The controller needed a step `h` below `h_min` (or below the resolution of `t`)
    /// to meet the tolerance at `t`: a singularity, or a problem too stiff for an
    /// explicit method.
    StepSizeUnderflow { t: f64, h: f64 },
    /// `steps` step attempts were made without reaching `t1`; the last accepted time is `t`.
    StepLimit { t: f64, steps: usize },
}

impl fmt::Display for IntegrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            IntegrationError::NonFinite { t, index } => write!(
                f,
                "integration failed at t = {t}: state component {index} (or its derivative) \
                 is not finite, even with shorter steps"
            ),
            IntegrationError::StepSizeUnderflow { t, h } => write!(
                f,
                "integration failed at t = {t}: the step size fell to {h:e} to meet the \
                 tolerance (singularity or stiff problem)"
            ),
            IntegrationError::StepLimit { t, steps } => write!(
                f,
                "integration stopped at t = {t}: the step limit of {steps} steps was reached"
            ),
        }
    }
}

impl std::error::Error for IntegrationError {}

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
/// Shrink factor after a step that produced non-finite numbers.
const FAC_NON_FINITE: f64 = 0.25;
/// A step within this factor of the next output time is stretched to land on it
/// (safe: the error of the stretched step is what gets estimated).
const LAND_STRETCH: f64 = 1.01;

/// DOPRI5's controller: error exponents for the embedded order 4.
const DOPRI5_CONTROL: Control = Control {
    accept_exponent: 0.2 - 0.75 * BETA,
    reject_exponent: 0.2 - 0.75 * BETA,
    beta: BETA,
    safety: SAFETY,
    fac_min: FAC_MIN,
    fac_max: FAC_MAX,
};

/// Constants of a PI step-size controller with Lund stabilisation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Control {
    /// Exponent of the error after an accepted step (1/(q+1) - 0.75 beta for embedded order q).
    pub accept_exponent: f64,
    /// Exponent of the error after a rejected step.
    pub reject_exponent: f64,
    /// Exponent of the previous accepted error.
    pub beta: f64,
    pub safety: f64,
    /// Largest shrink and growth of the step per attempt.
    pub fac_min: f64,
    pub fac_max: f64,
}

/// The step-size and output-landing logic that both integrators share: which time to land
/// on next, how long the next attempt is, and the next step after an accepted or rejected
/// attempt.
pub(crate) struct StepControl<'a> {
    control: Control,
    tol: &'a Tolerances,
    t0: f64,
    t1: f64,
    out_every: Option<f64>,
    /// Index of the next output time on the grid.
    next_output: usize,
    err_old: f64,
    last_rejected: bool,
    last_non_finite: Option<usize>,
    attempts: usize,
}

impl<'a> StepControl<'a> {
    pub(crate) fn new(
        control: Control,
        tol: &'a Tolerances,
        t0: f64,
        t1: f64,
        out_every: Option<f64>,
    ) -> StepControl<'a> {
        StepControl {
            control,
            tol,
            t0,
            t1,
            out_every,
            next_output: 1,
            err_old: 1e-4,
            last_rejected: false,
            last_non_finite: None,
            attempts: 0,
        }
    }

    /// The time to land on next: an output time or t1.
    pub(crate) fn target(&self) -> f64 {
        match self.out_every {
            Some(dt) => {
                let grid = self.t0 + self.next_output as f64 * dt;
                if grid < self.t1 - 1e-9 * dt {
                    grid
                } else {
                    self.t1
                }
            }
            None => self.t1,
        }
    }

    /// The target has been reached: move on to the next output time.
    pub(crate) fn target_reached(&mut self) {
        self.next_output += 1;
    }

    /// Counts an attempt from `t` with step size `h` towards `target`: (step length, the
    /// time it ends at, whether it lands on the target), or the step limit error. A
    /// landing step ends exactly at the target.
    pub(crate) fn attempt(
        &mut self,
        t: f64,
        h: f64,
        target: f64,
    ) -> Result<(f64, f64, bool), IntegrationError> {
        if self.attempts >= self.tol.max_steps {
            return Err(IntegrationError::StepLimit {
                t,
                steps: self.attempts,
            });
        }
        self.attempts += 1;
        // (The second test catches steps below the resolution of t.)
        let landing = t + LAND_STRETCH * h >= target || t + h >= target;
        Ok(if landing {
            (target - t, target, true)
        } else {
            (h, t + h, false)
        })
    }

    /// The step after an accepted attempt of length `step` (planned `h`) with error `err`.
    pub(crate) fn accepted(&mut self, err: f64, step: f64, h: f64, landing: bool) -> f64 {
        let c = &self.control;
        let fac = (err.powf(c.accept_exponent) / self.err_old.powf(c.beta) / c.safety)
            .clamp(1.0 / c.fac_max, 1.0 / c.fac_min);
        let mut h_new = step / fac;
        if self.last_rejected {
            h_new = h_new.min(step);
        }
        // A step shortened to land on a target says little about the step the solution
        // allows: keep the longer of the two.
        if landing && step < h {
            h_new = h_new.max(h);
        }
        self.err_old = err.max(1e-4);
        self.last_rejected = false;
        self.last_non_finite = None;
        h_new.min(self.tol.h_max)
    }

    /// The step after a rejected attempt of length `step` from `t` with error `err`
    /// (infinite, with the index, when the attempt produced non-finite numbers), or the
    /// failure when the step would underflow.
    pub(crate) fn rejected(
        &mut self,
        t: f64,
        err: f64,
        non_finite: Option<usize>,
        step: f64,
    ) -> Result<f64, IntegrationError> {
        let c = &self.control;
        self.last_rejected = true;
        let h_new = if non_finite.is_some() || !err.is_finite() {
            self.last_non_finite = non_finite.or(self.last_non_finite);
            step * FAC_NON_FINITE
        } else {
            step / (err.powf(c.reject_exponent) / c.safety).min(1.0 / c.fac_min)
        };
        if h_new < self.tol.h_min || t + h_new == t || h_new < f64::MIN_POSITIVE {
            return Err(match self.last_non_finite {
                Some(index) => IntegrationError::NonFinite { t, index },
                None => IntegrationError::StepSizeUnderflow { t, h: h_new },
            });
        }
        Ok(h_new)
    }
}

/// Dormand-Prince 5(4) integrator for states of one length, with its stage buffers.
#[derive(Debug, Clone)]
pub struct Integrator {
    n: usize,
    k: [Vec<f64>; 7],
    stage: Vec<f64>,
    y_new: Vec<f64>,
}

/// Root mean square of `v_i / (abs + rel * max(|a_i|, |b_i|))`.
pub(crate) fn error_norm(
    v: impl Iterator<Item = f64>,
    a: &[f64],
    b: &[f64],
    tol: &Tolerances,
) -> f64 {
    let mut sum = 0.0;
    for ((v, a), b) in v.zip(a).zip(b) {
        let sc = tol.abs + tol.rel * a.abs().max(b.abs());
        sum += (v / sc) * (v / sc);
    }
    (sum / a.len().max(1) as f64).sqrt()
}

/// The misuse panics that both integrators document.
pub(crate) fn check_arguments(
    n: usize,
    y: &[f64],
    t0: f64,
    t1: f64,
    tol: &Tolerances,
    out_every: Option<f64>,
) {
    assert_eq!(y.len(), n, "state length differs from the integrator's");
    assert!(
        t0.is_finite() && t1.is_finite() && t1 >= t0,
        "need t0 <= t1"
    );
    assert!(
        tol.rel >= 0.0 && tol.abs >= 0.0 && tol.rel + tol.abs > 0.0,
        "tolerances must be non-negative and not both zero"
    );
    assert!(tol.h_min >= 0.0 && tol.h_max > 0.0 && tol.h_min <= tol.h_max);
    if let Some(dt) = out_every {
        assert!(dt.is_finite() && dt > 0.0, "out_every must be positive");
    }
}

pub(crate) fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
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
        mut rhs: F,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        tol: &Tolerances,
        out_every: Option<f64>,
        mut on_output: O,
    ) -> Result<Stats, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        O: FnMut(f64, &[f64]),
    {
        check_arguments(self.n, y, t0, t1, tol, out_every);
        let mut stats = Stats::default();
        if let Some(index) = first_non_finite(y) {
            return Err(IntegrationError::NonFinite { t: t0, index });
        }
        on_output(t0, y);
        if t1 == t0 {
            return Ok(stats);
        }

        let Integrator {
            k, stage, y_new, ..
        } = self;
        let [k1, k2, k3, k4, k5, k6, k7] = k;
        rhs(t0, y, k1);
        stats.rhs_calls += 1;
        if let Some(index) = first_non_finite(k1) {
            return Err(IntegrationError::NonFinite { t: t0, index });
        }

        let mut h = if tol.h_init > 0.0 {
            tol.h_init
        } else {
            stats.rhs_calls += 1;
            initial_step(&mut rhs, t0, y, k1, stage, k2, tol, t1 - t0, 0.2)
        }
        .clamp(tol.h_min, tol.h_max);

        let mut t = t0;
        let mut control = StepControl::new(DOPRI5_CONTROL, tol, t0, t1, out_every);
        while t < t1 {
            let target = control.target();
            while t < target {
                let (step, t_new, landing) = control.attempt(t, h, target)?;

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
                    stage[i] =
                        y[i] + step * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
                }
                rhs(t + C5 * step, stage, k5);
                for i in 0..stage.len() {
                    stage[i] = y[i]
                        + step
                            * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
                }
                rhs(t_new, stage, k6);
                for i in 0..y_new.len() {
                    y_new[i] = y[i]
                        + step * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
                }
                rhs(t_new, y_new, k7);
                stats.rhs_calls += 6;

                let non_finite = first_non_finite(y_new).or_else(|| first_non_finite(k7));
                let err = if non_finite.is_some() {
                    f64::INFINITY
                } else {
                    let e = (0..y.len()).map(|i| {
                        step * (E1 * k1[i]
                            + E3 * k3[i]
                            + E4 * k4[i]
                            + E5 * k5[i]
                            + E6 * k6[i]
                            + E7 * k7[i])
                    });
                    error_norm(e, y, y_new, tol)
                };

                if err <= 1.0 {
                    h = control.accepted(err, step, h, landing);
                    t = t_new;
                    y.copy_from_slice(y_new);
                    std::mem::swap(k1, k7);
                    stats.steps += 1;
                    if out_every.is_none() || landing {
                        on_output(t, y);
                    }
                } else {
                    stats.rejected += 1;
                    h = control.rejected(t, err, non_finite, step)?;
                }
            }
            control.target_reached();
        }
        Ok(stats)
    }
}

/// Hairer's starting step: one explicit Euler probe of length `h0 = 0.01 |y| / |f|`,
/// then the step whose estimated local error from the change in `f` meets the
/// tolerance; `exponent` is 1/5 for the fifth-order pair, 1/3 for a third-order method.
/// `f0` = rhs(t0, y); `probe` and `f1` are scratch.
#[allow(clippy::too_many_arguments)]
pub(crate) fn initial_step<F: FnMut(f64, &[f64], &mut [f64])>(
    rhs: &mut F,
    t0: f64,
    y: &[f64],
    f0: &[f64],
    probe: &mut [f64],
    f1: &mut [f64],
    tol: &Tolerances,
    span: f64,
    exponent: f64,
) -> f64 {
    let d0 = error_norm(y.iter().copied(), y, y, tol);
    let d1 = error_norm(f0.iter().copied(), y, y, tol);
    let h0 = if d0 < 1e-10 || d1 < 1e-10 {
        1e-6
    } else {
        0.01 * d0 / d1
    }
    .min(span)
    .min(tol.h_max);
    for i in 0..y.len() {
        probe[i] = y[i] + h0 * f0[i];
    }
    rhs(t0 + h0, probe, f1);
    let d2 = error_norm((0..y.len()).map(|i| f1[i] - f0[i]), y, y, tol) / h0;
    let big = d1.max(d2);
    let h1 = if !big.is_finite() {
        h0
    } else if big <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / big).powf(exponent)
    };
    (100.0 * h0).min(h1).min(span)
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
