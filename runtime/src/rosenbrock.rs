//! Adaptive linearly implicit integration: the Rosenbrock-W method ROS34PW2.
//!
//! ROS34PW2 (Rang & Angermann 2005, BIT 45:761-787) has four stages, order 3 with an
//! embedded order-2 solution, is L-stable and stiffly accurate, and is a W-method: its
//! order holds for *any* matrix `J` in the stage equations, not only for the exact
//! Jacobian. `J` only decides stability, so a cheap structured approximation that
//! captures the stiff terms is enough. In the standard form, with `f` the right-hand side,
//!
//! ```text
//! (I - h gamma J) k_i = h f(t + c_i h, y + sum_{j<i} alpha_ij k_j) + h J sum_{j<i} gamma_ij k_j
//! y1 = y + sum_i b_i k_i,   yhat = y + sum_i bhat_i k_i,   c_i = sum_j alpha_ij.
//! ```
//!
//! (The time derivative of `f` is approximated by zero, which the W-method's order also
//! allows: it is the autonomous form with the `t` column of `J` set to zero.)
//!
//! The integrator runs the transformed form (Hairer & Wanner, Solving ODEs II, IV.7),
//! which needs no products of `J` with vectors: with `Gamma` the lower-triangular matrix
//! of the `gamma_ij` (`gamma` on the diagonal), `u_i = sum_j Gamma_ij k_j`,
//! `A = alpha Gamma^-1`, `C = diag(1/gamma) - Gamma^-1`, `m = b^T Gamma^-1` and
//! `mhat = bhat^T Gamma^-1`, the stages are
//!
//! ```text
//! (1/(h gamma) I - J) u_i = f(t + c_i h, y + sum_{j<i} A_ij u_j) + sum_{j<i} (C_ij / h) u_j
//! y1 = y + sum_i m_i u_i.
//! ```
//!
//! The caller provides the linear solves through [`WSolver`]: `prepare` once per step
//! attempt at the step's start state and step size, then `solve` once per stage.
//!
//! Error control, step-size limits, output-time landing, [`Stats`] and
//! [`IntegrationError`] are those of [`crate::integrate`] (same [`Tolerances`]); the
//! controller exponents are for the embedded order 2 (local error estimate O(h^3)).
//! Right-hand-side calls per step: three stages plus `f` at the accepted new state (the
//! first stage of the next step), so four per accepted step and three per rejected one.
//! [`Rosenbrock::integrate`] does not touch the heap.

use crate::integrate::{IntegrationError, Stats, Tolerances};

/// Linear solves with the W-matrix `1/(h gamma) I - J` for the caller's approximation
/// `J` of the Jacobian of the right-hand side.
pub trait WSolver {
    /// Prepares solves with `1/h_gamma I - J(t, y)` (`h_gamma` = step size times gamma).
    /// Called once per step attempt, at the attempt's start state.
    fn prepare(&mut self, t: f64, y: &[f64], h_gamma: f64);
    /// Overwrites `rhs` (the right-hand side r) with the solution x of
    /// `(1/h_gamma I - J) x = r` for the last prepared matrix.
    fn solve(&mut self, rhs: &mut [f64]);
}

/// `J = 0`: the W-matrix is `1/h_gamma I` and the method is explicit (for tests and for
/// non-stiff problems).
#[derive(Debug, Clone, Copy, Default)]
pub struct ZeroJacobian {
    h_gamma: f64,
}

impl WSolver for ZeroJacobian {
    fn prepare(&mut self, _t: f64, _y: &[f64], h_gamma: f64) {
        self.h_gamma = h_gamma;
    }
    fn solve(&mut self, rhs: &mut [f64]) {
        for r in rhs {
            *r *= self.h_gamma;
        }
    }
}

/// Number of stages.
pub const STAGES: usize = 4;

/// A 4-stage Rosenbrock(-W) method in the standard form (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tableau {
    /// Diagonal gamma_ii.
    pub gamma: f64,
    /// alpha_ij, strictly lower triangular.
    pub alpha: [[f64; STAGES]; STAGES],
    /// gamma_ij for j < i (the diagonal is `gamma`).
    pub gamma_lower: [[f64; STAGES]; STAGES],
    /// Weights of the solution.
    pub b: [f64; STAGES],
    /// Weights of the embedded solution.
    pub bhat: [f64; STAGES],
}

/// ROS34PW2 of Rang & Angermann (2005), table 4 (also PETSc's TSROSWRA34PW2).
pub const ROS34PW2: Tableau = Tableau {
    gamma: 0.435866521508459,
    alpha: [
        [0.0, 0.0, 0.0, 0.0],
        [0.87173304301691801, 0.0, 0.0, 0.0],
        [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ],
    gamma_lower: [
        [0.0, 0.0, 0.0, 0.0],
        [-0.87173304301691801, 0.0, 0.0, 0.0],
        [-0.90338057013044082, 0.054180672388095326, 0.0, 0.0],
        [
            0.24212380706095346,
            -1.2232505839045147,
            0.54526025533510214,
            0.0,
        ],
    ],
    b: [
        0.24212380706095346,
        -1.2232505839045147,
        1.5452602553351020,
        0.435866521508459,
    ],
    bhat: [
        0.37810903145819369,
        -0.096042292212423178,
        0.5,
        0.2179332607542295,
    ],
};

/// Coefficients of the transformed form (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transformed {
    pub gamma: f64,
    /// `alpha Gamma^-1`, strictly lower triangular.
    pub a: [[f64; STAGES]; STAGES],
    /// `diag(1/gamma) - Gamma^-1`, strictly lower triangular.
    pub c: [[f64; STAGES]; STAGES],
    /// `b^T Gamma^-1`.
    pub m: [f64; STAGES],
    /// `m - bhat^T Gamma^-1`: the error estimate is `sum_i e_i u_i`.
    pub e: [f64; STAGES],
    /// Stage times c_i = sum_j alpha_ij (fractions of the step).
    pub nodes: [f64; STAGES],
}

impl Tableau {
    /// `Gamma` with the diagonal.
    pub fn gamma_matrix(&self) -> [[f64; STAGES]; STAGES] {
        let mut g = self.gamma_lower;
        for (i, row) in g.iter_mut().enumerate() {
            row[i] = self.gamma;
            for x in &mut row[i + 1..] {
                *x = 0.0;
            }
        }
        g
    }

    /// The coefficients of the transformed form.
    pub fn transformed(&self) -> Transformed {
        let g = self.gamma_matrix();
        // Inverse of the lower-triangular Gamma by forward substitution, column by column.
        let mut inv = [[0.0; STAGES]; STAGES];
        for col in 0..STAGES {
            for i in col..STAGES {
                let mut s = if i == col { 1.0 } else { 0.0 };
                for k in col..i {
                    s -= g[i][k] * inv[k][col];
                }
                inv[i][col] = s / g[i][i];
            }
        }
        let mut a = [[0.0; STAGES]; STAGES];
        let mut c = [[0.0; STAGES]; STAGES];
        let mut m = [0.0; STAGES];
        let mut mhat = [0.0; STAGES];
        let mut nodes = [0.0; STAGES];
        for i in 0..STAGES {
            for j in 0..STAGES {
                a[i][j] = (0..STAGES).map(|k| self.alpha[i][k] * inv[k][j]).sum();
                if j < i {
                    c[i][j] = -inv[i][j];
                }
                m[i] += self.b[j] * inv[j][i];
                mhat[i] += self.bhat[j] * inv[j][i];
            }
            nodes[i] = self.alpha[i].iter().sum();
        }
        Transformed {
            gamma: self.gamma,
            a,
            c,
            m,
            e: std::array::from_fn(|i| m[i] - mhat[i]),
            nodes,
        }
    }
}

// Step-size controller. The error estimate is O(h^3) (embedded order 2).
const SAFETY: f64 = 0.9;
/// Largest shrink (1/5) and growth (6x) of the step per attempt (RODAS's defaults).
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 6.0;
/// 1 / (embedded order + 1).
const EXPONENT: f64 = 1.0 / 3.0;
/// PI (Lund) stabilisation exponent, scaled from DOPRI5's 0.04 at exponent 1/5.
const BETA: f64 = 0.04 * 5.0 / 3.0;
const FAC_NON_FINITE: f64 = 0.25;
const LAND_STRETCH: f64 = 1.01;

/// ROS34PW2 integrator for states of one length, with its stage buffers.
#[derive(Debug, Clone)]
pub struct Rosenbrock {
    n: usize,
    table: Transformed,
    /// f at the current accepted state.
    f0: Vec<f64>,
    f_new: Vec<f64>,
    u: [Vec<f64>; STAGES],
    stage: Vec<f64>,
    y_new: Vec<f64>,
    prepares: usize,
}

/// Root mean square of `v_i / (abs + rel * max(|a_i|, |b_i|))`.
fn error_norm(v: impl Iterator<Item = f64>, a: &[f64], b: &[f64], tol: &Tolerances) -> f64 {
    let mut sum = 0.0;
    for ((v, a), b) in v.zip(a).zip(b) {
        let sc = tol.abs + tol.rel * a.abs().max(b.abs());
        sum += (v / sc) * (v / sc);
    }
    (sum / a.len().max(1) as f64).sqrt()
}

fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

impl Rosenbrock {
    /// A ROS34PW2 integrator for states of length `n`.
    pub fn new(n: usize) -> Rosenbrock {
        Rosenbrock::with_tableau(n, &ROS34PW2)
    }

    /// An integrator with another 4-stage tableau (for tests).
    pub fn with_tableau(n: usize, tableau: &Tableau) -> Rosenbrock {
        Rosenbrock {
            n,
            table: tableau.transformed(),
            f0: vec![0.0; n],
            f_new: vec![0.0; n],
            u: std::array::from_fn(|_| vec![0.0; n]),
            stage: vec![0.0; n],
            y_new: vec![0.0; n],
            prepares: 0,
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

    /// [`WSolver::prepare`] calls of the last [`Rosenbrock::integrate`] (one per step
    /// attempt).
    pub fn prepares(&self) -> usize {
        self.prepares
    }

    /// One step attempt of length `step` from (t, y) with f0 = f(t, y): fills `y_new`
    /// and returns the error norm (infinite when the new state is not finite).
    #[allow(clippy::too_many_arguments)]
    fn attempt<F, W>(
        &mut self,
        rhs: &mut F,
        solver: &mut W,
        t: f64,
        step: f64,
        t_new: f64,
        y: &[f64],
        tol: &Tolerances,
    ) -> (f64, Option<usize>)
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        W: WSolver,
    {
        let Rosenbrock {
            table,
            f0,
            u,
            stage,
            y_new,
            prepares,
            ..
        } = self;
        let tb = &*table;
        solver.prepare(t, y, step * tb.gamma);
        *prepares += 1;
        let inv_h = 1.0 / step;
        for i in 0..STAGES {
            let (done, rest) = u.split_at_mut(i);
            let ui = &mut rest[0];
            if i == 0 {
                ui.copy_from_slice(f0);
            } else {
                for (k, s) in stage.iter_mut().enumerate() {
                    let mut v = y[k];
                    for (j, uj) in done.iter().enumerate() {
                        v += tb.a[i][j] * uj[k];
                    }
                    *s = v;
                }
                let ti = if i == STAGES - 1 && tb.nodes[i] == 1.0 {
                    t_new
                } else {
                    t + tb.nodes[i] * step
                };
                rhs(ti, stage, ui);
                for (k, r) in ui.iter_mut().enumerate() {
                    let mut v = *r;
                    for (j, uj) in done.iter().enumerate() {
                        v += tb.c[i][j] * inv_h * uj[k];
                    }
                    *r = v;
                }
            }
            solver.solve(ui);
        }
        for (k, yn) in y_new.iter_mut().enumerate() {
            let mut v = y[k];
            for (j, uj) in u.iter().enumerate() {
                v += tb.m[j] * uj[k];
            }
            *yn = v;
        }
        if let Some(index) = first_non_finite(y_new) {
            return (f64::INFINITY, Some(index));
        }
        let e = (0..y.len()).map(|k| {
            let mut v = 0.0;
            for (j, uj) in u.iter().enumerate() {
                v += tb.e[j] * uj[k];
            }
            v
        });
        (error_norm(e, y, y_new, tol), None)
    }

    /// Integrates `y' = rhs(t, y)` (rhs writes the derivative into its third argument)
    /// from `t0` to exactly `t1`, updating `y` in place, with the W-matrix solves of
    /// `solver`. Outputs, failures and panics are as for
    /// [`crate::integrate::Integrator::integrate`].
    #[allow(clippy::too_many_arguments)]
    pub fn integrate<F, W, O>(
        &mut self,
        mut rhs: F,
        solver: &mut W,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        tol: &Tolerances,
        out_every: Option<f64>,
        mut on_output: O,
    ) -> Result<Stats, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        W: WSolver,
        O: FnMut(f64, &[f64]),
    {
        assert_eq!(
            y.len(),
            self.n,
            "state length differs from the integrator's"
        );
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
        self.prepares = 0;
        let mut stats = Stats::default();
        if let Some(index) = first_non_finite(y) {
            return Err(IntegrationError::NonFinite { t: t0, index });
        }
        on_output(t0, y);
        if t1 == t0 {
            return Ok(stats);
        }

        rhs(t0, y, &mut self.f0);
        stats.rhs_calls += 1;
        if let Some(index) = first_non_finite(&self.f0) {
            return Err(IntegrationError::NonFinite { t: t0, index });
        }

        let mut h = if tol.h_init > 0.0 {
            tol.h_init
        } else {
            stats.rhs_calls += 1;
            let Rosenbrock {
                f0, stage, f_new, ..
            } = self;
            initial_step(&mut rhs, t0, y, f0, stage, f_new, tol, t1 - t0)
        }
        .clamp(tol.h_min, tol.h_max);

        let mut t = t0;
        let mut next_output = 1usize;
        let mut err_old = 1e-4f64;
        let mut last_rejected = false;
        let mut attempts = 0usize;
        let mut last_non_finite: Option<usize> = None;

        while t < t1 {
            let target = match out_every {
                Some(dt) => {
                    let grid = t0 + next_output as f64 * dt;
                    if grid < t1 - 1e-9 * dt {
                        grid
                    } else {
                        t1
                    }
                }
                None => t1,
            };
            while t < target {
                if attempts >= tol.max_steps {
                    return Err(IntegrationError::StepLimit { t, steps: attempts });
                }
                attempts += 1;
                let landing = t + LAND_STRETCH * h >= target || t + h >= target;
                let step = if landing { target - t } else { h };
                let t_new = if landing { target } else { t + step };

                let (mut err, mut non_finite) =
                    self.attempt(&mut rhs, solver, t, step, t_new, y, tol);
                stats.rhs_calls += STAGES - 1;
                if err <= 1.0 {
                    // The derivative at the new state is the next step's first stage.
                    rhs(t_new, &self.y_new, &mut self.f_new);
                    stats.rhs_calls += 1;
                    if let Some(index) = first_non_finite(&self.f_new) {
                        err = f64::INFINITY;
                        non_finite = Some(index);
                    }
                }

                if err <= 1.0 {
                    let fac = (err.powf(EXPONENT - 0.75 * BETA) / err_old.powf(BETA) / SAFETY)
                        .clamp(1.0 / FAC_MAX, 1.0 / FAC_MIN);
                    let mut h_new = step / fac;
                    if last_rejected {
                        h_new = h_new.min(step);
                    }
                    if landing && step < h {
                        h_new = h_new.max(h);
                    }
                    err_old = err.max(1e-4);
                    last_rejected = false;
                    last_non_finite = None;
                    h = h_new.min(tol.h_max);
                    t = t_new;
                    y.copy_from_slice(&self.y_new);
                    std::mem::swap(&mut self.f0, &mut self.f_new);
                    stats.steps += 1;
                    if out_every.is_none() || landing {
                        on_output(t, y);
                    }
                } else {
                    stats.rejected += 1;
                    last_rejected = true;
                    let h_new = if non_finite.is_some() || !err.is_finite() {
                        last_non_finite = non_finite.or(last_non_finite);
                        step * FAC_NON_FINITE
                    } else {
                        step / (err.powf(EXPONENT) / SAFETY).min(1.0 / FAC_MIN)
                    };
                    if h_new < tol.h_min || t + h_new == t || h_new < f64::MIN_POSITIVE {
                        return Err(match last_non_finite {
                            Some(index) => IntegrationError::NonFinite { t, index },
                            None => IntegrationError::StepSizeUnderflow { t, h: h_new },
                        });
                    }
                    h = h_new;
                }
            }
            next_output += 1;
        }
        Ok(stats)
    }
}

/// Hairer's starting step for a third-order method (see `integrate.rs`): an explicit
/// Euler probe of length `h0 = 0.01 |y| / |f|`, then the step whose local error estimated
/// from the change in `f` meets the tolerance.
#[allow(clippy::too_many_arguments)]
fn initial_step<F: FnMut(f64, &[f64], &mut [f64])>(
    rhs: &mut F,
    t0: f64,
    y: &[f64],
    f0: &[f64],
    probe: &mut [f64],
    f1: &mut [f64],
    tol: &Tolerances,
    span: f64,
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
        (0.01 / big).powf(1.0 / 3.0)
    };
    (100.0 * h0).min(h1).min(span)
}
