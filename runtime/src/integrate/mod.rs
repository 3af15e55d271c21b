//! Adaptive integration with embedded error control, and what its two methods share.
//!
//! The methods: [`dopri5`], explicit Dormand-Prince 5(4) ([`dopri5::Integrator`]), and
//! [`rosenbrock`], the linearly implicit Rosenbrock-W method ROS34PW2 ([`rosenbrock::Rosenbrock`]).
//! Shared here: [`Tolerances`], [`Stats`], [`IntegrationError`], the PI step-size
//! controller with output landing (`StepControl`) and the one step loop, `drive`,
//! that runs either method's step attempts.
//!
//! Error control: per component the scale is `abs + rel * max(|y_i|, |y_new_i|)`, and a
//! step is accepted when the root mean square of the error estimate over those scales
//! is at most 1 (the local error per step, not per unit step: global errors come out
//! roughly proportional to the tolerance).
//!
//! Outputs are produced by landing steps exactly on the output times, so every output
//! is a fully accurate state at exactly the requested time, not an interpolant.
//!
//! An integration does not touch the heap: all stage buffers are allocated by the
//! integrator's `new`, and failures are plain values ([`IntegrationError`]).

pub mod dopri5;
pub mod rosenbrock;

use std::fmt;

/// Error control and step limits of an integration ([`dopri5::Integrator::integrate`],
/// [`rosenbrock::Rosenbrock::integrate`]).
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

/// Work done by one integration.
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

/// Shrink factor after a step that produced non-finite numbers.
const FAC_NON_FINITE: f64 = 0.25;
/// A step within this factor of the next output time is stretched to land on it
/// (safe: the error of the stretched step is what gets estimated).
const LAND_STRETCH: f64 = 1.01;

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

/// One method's step attempts, for [`drive`].
pub(crate) trait Scheme {
    /// The step-size controller's constants.
    const CONTROL: Control;
    /// The `exponent` of [`initial_step`].
    const START_EXPONENT: f64;
    /// The state length the method was made for.
    fn len(&self) -> usize;
    /// The buffer for f at the current accepted state, and two scratch buffers for
    /// [`initial_step`].
    fn start(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]);
    /// One attempt of length `step` from (t, y), f(t, y) in the buffer of
    /// [`Scheme::start`], to `t_new`: the new state and whatever the next step needs
    /// from it, every right-hand-side call counted in `stats`. Returns the error norm,
    /// infinite with the index of a component when the attempt produced non-finite
    /// numbers.
    #[allow(clippy::too_many_arguments)]
    fn attempt<F: FnMut(f64, &[f64], &mut [f64])>(
        &mut self,
        rhs: &mut F,
        t: f64,
        step: f64,
        t_new: f64,
        y: &[f64],
        tol: &Tolerances,
        stats: &mut Stats,
    ) -> (f64, Option<usize>);
    /// Makes the last attempt's new state the current one: copies it into `y`.
    fn accept(&mut self, y: &mut [f64]);
}

/// The step loop of both methods: integrates `y' = rhs(t, y)` from `t0` to exactly `t1`
/// with `scheme`'s attempts, landing on the output times, as documented at
/// [`dopri5::Integrator::integrate`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn drive<S, F, O>(
    scheme: &mut S,
    mut rhs: F,
    t0: f64,
    t1: f64,
    y: &mut [f64],
    tol: &Tolerances,
    out_every: Option<f64>,
    mut on_output: O,
) -> Result<Stats, IntegrationError>
where
    S: Scheme,
    F: FnMut(f64, &[f64], &mut [f64]),
    O: FnMut(f64, &[f64]),
{
    check_arguments(scheme.len(), y, t0, t1, tol, out_every);
    let mut stats = Stats::default();
    if let Some(index) = first_non_finite(y) {
        return Err(IntegrationError::NonFinite { t: t0, index });
    }
    on_output(t0, y);
    if t1 == t0 {
        return Ok(stats);
    }

    let (f0, probe, f1) = scheme.start();
    rhs(t0, y, f0);
    stats.rhs_calls += 1;
    if let Some(index) = first_non_finite(f0) {
        return Err(IntegrationError::NonFinite { t: t0, index });
    }

    let mut h = if tol.h_init > 0.0 {
        tol.h_init
    } else {
        stats.rhs_calls += 1;
        initial_step(
            &mut rhs,
            t0,
            y,
            f0,
            probe,
            f1,
            tol,
            t1 - t0,
            S::START_EXPONENT,
        )
    }
    .clamp(tol.h_min, tol.h_max);

    let mut t = t0;
    let mut control = StepControl::new(S::CONTROL, tol, t0, t1, out_every);
    while t < t1 {
        let target = control.target();
        while t < target {
            let (step, t_new, landing) = control.attempt(t, h, target)?;
            let (err, non_finite) = scheme.attempt(&mut rhs, t, step, t_new, y, tol, &mut stats);
            if err <= 1.0 {
                h = control.accepted(err, step, h, landing);
                t = t_new;
                scheme.accept(y);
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
