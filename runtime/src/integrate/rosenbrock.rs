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
//! Error control, step-size limits, output-time landing, the step loop, [`Stats`] and
//! [`IntegrationError`] are those of [`crate::integrate`] (same [`Tolerances`]); the
//! controller exponents are for the embedded order 2 (local error estimate O(h^3)).
//! Right-hand-side calls per step: three stages plus `f` at the accepted new state (the
//! first stage of the next step), so four per accepted step and three per rejected one.
//! [`Rosenbrock::integrate`] does not touch the heap.

use super::{
    drive, error_norm, first_non_finite, Control, IntegrationError, Scheme, Stats, Tolerances,
};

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

/// When a [`WSolver`] evaluates its Jacobian anew: at the first attempt, once every
/// `reuse` accepted states, and for an attempt retried from the same state after a
/// rejection (a Jacobian from an earlier state may be what failed). No allocation after
/// [`JacobianAge::new`].
#[derive(Debug, Clone)]
pub struct JacobianAge {
    valid: bool,
    /// The state the Jacobian was last evaluated at.
    last_t: f64,
    last_y: Vec<f64>,
    /// The state of the last `prepare`.
    prepared_t: f64,
    prepared_y: Vec<f64>,
    /// Accepted states prepared since the evaluation.
    age: usize,
}

impl JacobianAge {
    /// For states of length `n`.
    pub fn new(n: usize) -> JacobianAge {
        JacobianAge {
            valid: false,
            last_t: f64::NAN,
            last_y: vec![0.0; n],
            prepared_t: f64::NAN,
            prepared_y: vec![0.0; n],
            age: 0,
        }
    }

    /// Forgets the Jacobian (a new run).
    pub fn reset(&mut self) {
        self.valid = false;
    }

    /// At a `prepare` from (t, y): whether the Jacobian must be evaluated there (then
    /// call [`JacobianAge::evaluated`]).
    pub fn needs_update(&mut self, t: f64, y: &[f64], reuse: usize) -> bool {
        let current = self.valid && self.last_t == t && self.last_y == y;
        if self.valid && self.prepared_t == t && self.prepared_y == y {
            return !current;
        }
        self.age += 1;
        self.prepared_t = t;
        self.prepared_y.copy_from_slice(y);
        !current && (!self.valid || self.age >= reuse.max(1))
    }

    /// The Jacobian was evaluated at (t, y).
    pub fn evaluated(&mut self, t: f64, y: &[f64]) {
        self.last_t = t;
        self.last_y.copy_from_slice(y);
        self.valid = true;
        self.age = 0;
    }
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

/// ROS34PW2 of Rang & Angermann (2005) (also PETSc's TSROSWRA34PW2), with the digits
/// as published.
#[allow(clippy::excessive_precision)]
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
    #[allow(clippy::needless_range_loop)]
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

// Step-size controller. The error estimate is O(h^3) (embedded order 2). On the bundled
// sidestep, safety factors 0.8-0.95 and BETA 0-0.13 only moved along one accuracy/cost
// curve (e.g. safety 0.8 at rel 1e-3: 2,139 rhs calls for a worst peak deviation of
// 8.9e-4; these defaults at rel 5e-4: 2,209 calls for 6.9e-4).
const SAFETY: f64 = 0.9;
/// Largest shrink (1/5) and growth (6x) of the step per attempt (RODAS's defaults).
const FAC_MIN: f64 = 0.2;
const FAC_MAX: f64 = 6.0;
/// 1 / (embedded order + 1).
const EXPONENT: f64 = 1.0 / 3.0;
/// PI (Lund) stabilisation exponent, scaled from DOPRI5's 0.04 at exponent 1/5.
const BETA: f64 = 0.04 * 5.0 / 3.0;

const ROS34PW2_CONTROL: Control = Control {
    accept_exponent: EXPONENT - 0.75 * BETA,
    reject_exponent: EXPONENT,
    beta: BETA,
    safety: SAFETY,
    fac_min: FAC_MIN,
    fac_max: FAC_MAX,
};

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
    /// [`crate::integrate::dopri5::Integrator::integrate`].
    #[allow(clippy::too_many_arguments)]
    pub fn integrate<F, W, O>(
        &mut self,
        rhs: F,
        solver: &mut W,
        t0: f64,
        t1: f64,
        y: &mut [f64],
        tol: &Tolerances,
        out_every: Option<f64>,
        on_output: O,
    ) -> Result<Stats, IntegrationError>
    where
        F: FnMut(f64, &[f64], &mut [f64]),
        W: WSolver,
        O: FnMut(f64, &[f64]),
    {
        self.prepares = 0;
        drive(
            &mut WithSolver {
                integrator: self,
                solver,
            },
            rhs,
            t0,
            t1,
            y,
            tol,
            out_every,
            on_output,
        )
    }
}

/// A [`Rosenbrock`] integrator with the W-matrix solves of one integration.
struct WithSolver<'a, W: WSolver> {
    integrator: &'a mut Rosenbrock,
    solver: &'a mut W,
}

impl<W: WSolver> Scheme for WithSolver<'_, W> {
    const CONTROL: Control = ROS34PW2_CONTROL;
    const START_EXPONENT: f64 = 1.0 / 3.0;

    fn len(&self) -> usize {
        self.integrator.n
    }

    fn start(&mut self) -> (&mut [f64], &mut [f64], &mut [f64]) {
        let Rosenbrock {
            f0, stage, f_new, ..
        } = &mut *self.integrator;
        (f0, stage, f_new)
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
        let integ = &mut *self.integrator;
        let (mut err, mut non_finite) = integ.attempt(rhs, self.solver, t, step, t_new, y, tol);
        stats.rhs_calls += STAGES - 1;
        if err <= 1.0 {
            // The derivative at the new state is the next step's first stage.
            rhs(t_new, &integ.y_new, &mut integ.f_new);
            stats.rhs_calls += 1;
            if let Some(index) = first_non_finite(&integ.f_new) {
                err = f64::INFINITY;
                non_finite = Some(index);
            }
        }
        (err, non_finite)
    }

    fn accept(&mut self, y: &mut [f64]) {
        let integ = &mut *self.integrator;
        y.copy_from_slice(&integ.y_new);
        std::mem::swap(&mut integ.f0, &mut integ.f_new);
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the tableau notation
mod tests {
    use super::*;
    use crate::integrate::dopri5::Integrator;

    type M4 = [[f64; STAGES]; STAGES];

    fn mat_vec(a: &M4, v: &[f64; STAGES]) -> [f64; STAGES] {
        std::array::from_fn(|i| (0..STAGES).map(|j| a[i][j] * v[j]).sum())
    }

    fn dot(a: &[f64; STAGES], b: &[f64; STAGES]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    /// Residuals of the order conditions for weights `w`: (Rosenbrock conditions with
    /// the exact Jacobian, additional W-method conditions for an arbitrary J), up to
    /// `order`. beta = alpha + Gamma (Gamma with the diagonal); `1` the vector of ones.
    fn residuals(t: &Tableau, w: &[f64; STAGES], order: usize) -> (Vec<f64>, Vec<f64>) {
        let one = [1.0; STAGES];
        let g = t.gamma_matrix();
        let alpha_sum = mat_vec(&t.alpha, &one);
        let g_sum = mat_vec(&g, &one);
        let beta: M4 = std::array::from_fn(|i| std::array::from_fn(|j| t.alpha[i][j] + g[i][j]));
        let beta_sum = mat_vec(&beta, &one);
        let gamma = t.gamma;
        let mut ros = vec![w.iter().sum::<f64>() - 1.0];
        let mut wm = vec![];
        if order >= 2 {
            // y1 = y + h f + h^2 (sum w alpha) f'f + h^2 (sum w Gamma 1) J f + ...
            ros.push(dot(w, &beta_sum) - 0.5);
            wm.push(dot(w, &alpha_sum) - 0.5);
            wm.push(dot(w, &g_sum));
        }
        if order >= 3 {
            let sq: [f64; STAGES] = std::array::from_fn(|i| alpha_sum[i] * alpha_sum[i]);
            ros.push(dot(w, &sq) - 1.0 / 3.0);
            ros.push(dot(w, &mat_vec(&beta, &beta_sum)) - 1.0 / 6.0);
            // Hairer & Wanner's form with beta' (no diagonal): 1/6 - gamma + gamma^2.
            let beta_off: M4 = std::array::from_fn(|i| {
                std::array::from_fn(|j| if j < i { beta[i][j] } else { 0.0 })
            });
            let bo = mat_vec(&beta_off, &one);
            ros.push(dot(w, &mat_vec(&beta_off, &bo)) - (1.0 / 6.0 - gamma + gamma * gamma));
            // Trees f'f'f, f'Jf, Jf'f, JJf with f' and J distinguished.
            wm.push(dot(w, &mat_vec(&t.alpha, &alpha_sum)) - 1.0 / 6.0);
            wm.push(dot(w, &mat_vec(&t.alpha, &g_sum)));
            wm.push(dot(w, &mat_vec(&g, &alpha_sum)));
            wm.push(dot(w, &mat_vec(&g, &g_sum)));
            wm.push(dot(w, &sq) - 1.0 / 3.0);
        }
        (ros, wm)
    }

    #[test]
    fn ros34pw2_order_conditions() {
        let t = ROS34PW2;
        let (ros, w) = residuals(&t, &t.b, 3);
        for (k, r) in ros.iter().chain(&w).enumerate() {
            assert!(r.abs() < 1e-14, "order-3 condition {k}: residual {r:e}");
        }
        let (ros, w) = residuals(&t, &t.bhat, 2);
        for (k, r) in ros.iter().chain(&w).enumerate() {
            assert!(
                r.abs() < 1e-14,
                "embedded order-2 condition {k}: residual {r:e}"
            );
        }
        // The embedded solution is not of order 3 (else the estimate would be useless).
        let (ros, _) = residuals(&t, &t.bhat, 3);
        assert!(ros[2..].iter().any(|r| r.abs() > 1e-3), "{ros:?}");
        // Stiffly accurate: b is the last row of alpha + Gamma.
        for i in 0..3 {
            assert!((t.b[i] - (t.alpha[3][i] + t.gamma_lower[3][i])).abs() < 1e-15);
        }
        assert_eq!(t.b[3], t.gamma);
    }

    /// R(z) = 1 + z b^T (I - z beta)^-1 1 for y' = lambda y with J = lambda.
    fn stability_function(t: &Tableau, z: (f64, f64)) -> (f64, f64) {
        use std::ops::{Add, Mul, Sub};
        #[derive(Clone, Copy)]
        struct C(f64, f64);
        impl Add for C {
            type Output = C;
            fn add(self, o: C) -> C {
                C(self.0 + o.0, self.1 + o.1)
            }
        }
        impl Sub for C {
            type Output = C;
            fn sub(self, o: C) -> C {
                C(self.0 - o.0, self.1 - o.1)
            }
        }
        impl Mul for C {
            type Output = C;
            fn mul(self, o: C) -> C {
                C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
            }
        }
        let div = |a: C, b: C| {
            let d = b.0 * b.0 + b.1 * b.1;
            C((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
        };
        let z = C(z.0, z.1);
        let g = t.gamma_matrix();
        // Stage values k_i (per unit y): (1 - z gamma) k_i = z (1 + sum alpha_ij k_j) + z sum gamma_ij k_j.
        let mut k = [C(0.0, 0.0); STAGES];
        for i in 0..STAGES {
            let mut r = C(1.0, 0.0);
            for j in 0..i {
                r = r + C(t.alpha[i][j] + g[i][j], 0.0) * k[j];
            }
            k[i] = div(z * r, C(1.0, 0.0) - z * C(t.gamma, 0.0));
        }
        let mut y = C(1.0, 0.0);
        for i in 0..STAGES {
            y = y + C(t.b[i], 0.0) * k[i];
        }
        (y.0, y.1)
    }

    #[test]
    fn ros34pw2_is_l_stable() {
        let t = ROS34PW2;
        let abs = |(a, b): (f64, f64)| a.hypot(b);
        // A-stable: |R| <= 1 on the imaginary axis (and so in the left half plane).
        for k in 0..2000 {
            let w = 10f64.powf(-3.0 + 9.0 * k as f64 / 2000.0);
            assert!(
                abs(stability_function(&t, (0.0, w))) <= 1.0 + 1e-12,
                "w = {w}"
            );
        }
        // R(-inf) = 0: strongly damped far out.
        let r = abs(stability_function(&t, (-1e4, 0.0)));
        assert!(r < 1e-3, "|R(-1e4)| = {r}");
        let r8 = abs(stability_function(&t, (-1e8, 0.0)));
        assert!(r8 < 1e-7, "|R(-1e8)| = {r8}");
    }

    /// A solver with a dense Jacobian given by a function (small test problems).
    struct Dense<const N: usize, J: FnMut(f64, &[f64]) -> [[f64; N]; N]> {
        jac: J,
        lu: [[f64; N]; N],
    }

    impl<const N: usize, J: FnMut(f64, &[f64]) -> [[f64; N]; N]> Dense<N, J> {
        fn new(jac: J) -> Self {
            Dense {
                jac,
                lu: [[0.0; N]; N],
            }
        }
    }

    /// Gaussian elimination without pivoting (the W-matrices here are diagonally dominant).
    fn solve_in_place<const N: usize>(a: &[[f64; N]; N], r: &mut [f64]) {
        let mut m = *a;
        for c in 0..N {
            for i in c + 1..N {
                let f = m[i][c] / m[c][c];
                for j in c..N {
                    m[i][j] -= f * m[c][j];
                }
                r[i] -= f * r[c];
            }
        }
        for i in (0..N).rev() {
            let mut s = r[i];
            for j in i + 1..N {
                s -= m[i][j] * r[j];
            }
            r[i] = s / m[i][i];
        }
    }

    impl<const N: usize, J: FnMut(f64, &[f64]) -> [[f64; N]; N]> WSolver for Dense<N, J> {
        fn prepare(&mut self, t: f64, y: &[f64], h_gamma: f64) {
            let j = (self.jac)(t, y);
            for r in 0..N {
                for c in 0..N {
                    self.lu[r][c] = if r == c { 1.0 / h_gamma } else { 0.0 } - j[r][c];
                }
            }
        }
        fn solve(&mut self, rhs: &mut [f64]) {
            solve_in_place(&self.lu, rhs);
        }
    }

    fn fixed(h: f64) -> Tolerances {
        Tolerances {
            h_init: h,
            h_max: h,
            ..Tolerances::new(1e300, 1e300)
        }
    }

    /// Non-autonomous, nonlinear, non-stiff: y0' = y1, y1' = -sin(y0) - 0.1 y1 + 0.5 cos(2 t)
    /// (driven damped pendulum) plus y2' = -y2^2 + t.
    fn pendulum(t: f64, y: &[f64], d: &mut [f64]) {
        d[0] = y[1];
        d[1] = -y[0].sin() - 0.1 * y[1] + 0.5 * (2.0 * t).cos();
        d[2] = -y[2] * y[2] + t;
    }

    fn pendulum_jacobian(_t: f64, y: &[f64]) -> [[f64; 3]; 3] {
        [
            [0.0, 1.0, 0.0],
            [-y[0].cos(), -0.1, 0.0],
            [0.0, 0.0, -2.0 * y[2]],
        ]
    }

    fn pendulum_reference() -> [f64; 3] {
        let mut y = [1.0, 0.0, 0.5];
        Integrator::new(3)
            .integrate(
                pendulum,
                0.0,
                2.0,
                &mut y,
                &Tolerances::new(1e-13, 1e-15),
                None,
                |_, _| {},
            )
            .unwrap();
        y
    }

    fn pendulum_error<W: WSolver>(h: f64, solver: &mut W, exact: &[f64; 3]) -> f64 {
        let mut y = [1.0, 0.0, 0.5];
        let stats = Rosenbrock::new(3)
            .integrate(
                pendulum,
                solver,
                0.0,
                2.0,
                &mut y,
                &fixed(h),
                None,
                |_, _| {},
            )
            .unwrap();
        assert_eq!(stats.rejected, 0);
        assert_eq!(stats.rhs_calls, 1 + 4 * stats.steps);
        (0..3).map(|i| (y[i] - exact[i]).abs()).fold(0.0, f64::max)
    }

    fn observed_order<W: WSolver>(solver: &mut W) -> f64 {
        let exact = pendulum_reference();
        let e1 = pendulum_error(0.02, solver, &exact);
        let e2 = pendulum_error(0.01, solver, &exact);
        let e3 = pendulum_error(0.005, solver, &exact);
        let o1 = (e1 / e2).log2();
        let o2 = (e2 / e3).log2();
        println!("errors {e1:e} {e2:e} {e3:e}: orders {o1:.3} {o2:.3}");
        o2
    }

    #[test]
    fn third_order_with_exact_jacobian() {
        let order = observed_order(&mut Dense::new(pendulum_jacobian));
        assert!((2.85..3.3).contains(&order), "observed order {order}");
    }

    #[test]
    fn third_order_with_zero_jacobian() {
        let order = observed_order(&mut ZeroJacobian::default());
        assert!((2.85..3.3).contains(&order), "observed order {order}");
    }

    #[test]
    fn third_order_with_a_wrong_jacobian() {
        // Any fixed matrix: the W-method keeps its order.
        let wrong = |_: f64, _: &[f64]| [[0.3, -2.0, 0.1], [1.0, -4.0, 0.0], [0.5, 0.2, 1.5]];
        let order = observed_order(&mut Dense::new(wrong));
        assert!((2.85..3.3).contains(&order), "observed order {order}");
    }

    #[test]
    fn embedded_solution_is_second_order() {
        // The error estimate over one step scales as h^3.
        let y0 = [1.0, 0.0, 0.5];
        let estimate = |h: f64| {
            let mut integ = Rosenbrock::new(3);
            let mut solver = Dense::new(pendulum_jacobian);
            pendulum(0.0, &y0, &mut integ.f0);
            let (err, _) = integ.attempt(
                &mut pendulum,
                &mut solver,
                0.0,
                h,
                h,
                &y0,
                &Tolerances::new(0.0, 1.0),
            );
            err
        };
        let order = (estimate(0.02) / estimate(0.01)).log2();
        assert!(
            (2.8..3.2).contains(&order),
            "local error estimate order {order}"
        );
    }

    /// The transformed stages give the standard form's step (J-vector products and all).
    #[test]
    fn transformed_form_matches_standard_form() {
        let t = ROS34PW2;
        let tr = t.transformed();
        // Gamma^-1 Gamma = I through the transformation: A Gamma = alpha, m Gamma = b.
        let g = t.gamma_matrix();
        for i in 0..STAGES {
            for j in 0..STAGES {
                let ag: f64 = (0..STAGES).map(|k| tr.a[i][k] * g[k][j]).sum();
                assert!((ag - t.alpha[i][j]).abs() < 1e-14);
            }
            let mg: f64 = (0..STAGES).map(|k| tr.m[k] * g[k][i]).sum();
            assert!((mg - t.b[i]).abs() < 1e-14);
        }
        for (h, y0) in [(0.1, [1.0, 0.3, 0.5]), (0.37, [-0.4, 2.0, 1.5])] {
            let t0 = 0.25;
            // Standard form with the exact Jacobian, written out.
            let jac = pendulum_jacobian(t0, &y0);
            let mut w = [[0.0; 3]; 3];
            for r in 0..3 {
                for c in 0..3 {
                    w[r][c] = if r == c { 1.0 } else { 0.0 } - h * t.gamma * jac[r][c];
                }
            }
            let mut k = [[0.0; 3]; STAGES];
            for i in 0..STAGES {
                let mut arg = y0;
                let mut gk = [0.0; 3];
                for j in 0..i {
                    for c in 0..3 {
                        arg[c] += t.alpha[i][j] * k[j][c];
                        gk[c] += t.gamma_lower[i][j] * k[j][c];
                    }
                }
                let mut f = [0.0; 3];
                pendulum(t0 + tr.nodes[i] * h, &arg, &mut f);
                let mut r = [0.0; 3];
                for c in 0..3 {
                    r[c] = h * f[c] + h * (0..3).map(|d| jac[c][d] * gk[d]).sum::<f64>();
                }
                solve_in_place(&w, &mut r);
                k[i] = r;
            }
            let mut y1 = y0;
            for (i, ki) in k.iter().enumerate() {
                for c in 0..3 {
                    y1[c] += t.b[i] * ki[c];
                }
            }
            // The integrator, one fixed step.
            let mut y = y0;
            Rosenbrock::new(3)
                .integrate(
                    pendulum,
                    &mut Dense::new(pendulum_jacobian),
                    t0,
                    t0 + h,
                    &mut y,
                    &fixed(h),
                    None,
                    |_, _| {},
                )
                .unwrap();
            for c in 0..3 {
                assert!((y[c] - y1[c]).abs() < 1e-14, "{c}: {} vs {}", y[c], y1[c]);
            }
        }
    }

    /// Prothero-Robinson: y' = lambda (y - cos t) - sin t, y = cos t. With h |lambda| = 1e4
    /// fixed steps stay stable and accurate (stiff accuracy); the adaptive integrator needs
    /// few steps where an explicit method would need |lambda| / 3.3 per unit time.
    #[test]
    fn stiff_linear_problem() {
        let lambda = -1e6;
        let f = move |t: f64, y: &[f64], d: &mut [f64]| d[0] = lambda * (y[0] - t.cos()) - t.sin();
        let jac = move |_: f64, _: &[f64]| [[lambda]];
        let h = 1e4 / -lambda;
        let mut y = [1.0];
        let mut worst = 0.0f64;
        Rosenbrock::new(1)
            .integrate(
                f,
                &mut Dense::new(jac),
                0.0,
                1.0,
                &mut y,
                &fixed(h),
                None,
                |t, y| {
                    worst = worst.max((y[0] - t.cos()).abs());
                },
            )
            .unwrap();
        assert!(worst < 1e-6, "error {worst:e}");
        // A perturbation off the slow manifold is damped within one step (R(-1e4) ~ 1e-4).
        let mut y = [2.0];
        let mut after_one = f64::NAN;
        Rosenbrock::new(1)
            .integrate(
                f,
                &mut Dense::new(jac),
                0.0,
                h,
                &mut y,
                &fixed(h),
                None,
                |t, y| {
                    if t > 0.0 {
                        after_one = (y[0] - t.cos()).abs();
                    }
                },
            )
            .unwrap();
        assert!(after_one < 1e-3, "{after_one:e}");
        // Adaptive, tight tolerance: a handful of steps.
        let mut y = [1.0];
        let stats = Rosenbrock::new(1)
            .integrate(
                f,
                &mut Dense::new(jac),
                0.0,
                1.0,
                &mut y,
                &Tolerances::new(1e-8, 1e-10),
                None,
                |_, _| {},
            )
            .unwrap();
        assert!((y[0] - 1f64.cos()).abs() < 1e-7, "{}", y[0]);
        assert!(stats.steps < 2000, "{stats:?}");
        // With J = 0 the method is explicit and the same problem blows up at this step.
        let mut y = [1.0];
        let r = Rosenbrock::new(1).integrate(
            f,
            &mut ZeroJacobian::default(),
            0.0,
            0.1,
            &mut y,
            &fixed(h),
            None,
            |_, _| {},
        );
        assert!(r.is_err() || !y[0].is_finite() || (y[0] - 0.1f64.cos()).abs() > 1.0);
    }

    #[test]
    fn adaptive_accuracy_follows_the_tolerance() {
        let exact = pendulum_reference();
        let run = |rel: f64| {
            let mut y = [1.0, 0.0, 0.5];
            let stats = Rosenbrock::new(3)
                .integrate(
                    pendulum,
                    &mut Dense::new(pendulum_jacobian),
                    0.0,
                    2.0,
                    &mut y,
                    &Tolerances::new(rel, rel),
                    None,
                    |_, _| {},
                )
                .unwrap();
            let e = (0..3).map(|i| (y[i] - exact[i]).abs()).fold(0.0, f64::max);
            (e, stats)
        };
        let (e5, s5) = run(1e-5);
        let (e8, s8) = run(1e-8);
        assert!(e5 < 1e-3 && e8 < 1e-6, "{e5:e} {e8:e}");
        assert!(e5 / e8 > 30.0, "{e5:e} {e8:e}");
        assert!(s8.steps > s5.steps);
        assert_eq!(s8.rhs_calls, 2 + 4 * s8.steps + 3 * s8.rejected, "{s8:?}");
    }

    #[test]
    fn outputs_land_exactly_on_the_grid() {
        let mut times = vec![];
        let mut y = [1.0, 0.0, 0.5];
        let tol = Tolerances {
            h_init: 0.037,
            ..Tolerances::new(1e-8, 1e-10)
        };
        Rosenbrock::new(3)
            .integrate(
                pendulum,
                &mut ZeroJacobian::default(),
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
        times.clear();
        Rosenbrock::new(3)
            .integrate(
                pendulum,
                &mut ZeroJacobian::default(),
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
    fn failures_are_typed_errors() {
        // y' = y^2 from 1 blows up at t = 1.
        let mut y = [1.0];
        let mut last = 0.0;
        let err = Rosenbrock::new(1)
            .integrate(
                |_, y, d| d[0] = y[0] * y[0],
                &mut Dense::new(|_: f64, y: &[f64]| [[2.0 * y[0]]]),
                0.0,
                2.0,
                &mut y,
                &Tolerances::default(),
                None,
                |t, _| last = t,
            )
            .unwrap_err();
        let t = match err {
            IntegrationError::NonFinite { t, .. }
            | IntegrationError::StepSizeUnderflow { t, .. }
            | IntegrationError::StepLimit { t, .. } => t,
        };
        assert!((0.98..1.02).contains(&t), "{err}");
        assert_eq!(t, last);
        // NaN from the right-hand side.
        let mut y = [1.0, 1.0];
        let err = Rosenbrock::new(2)
            .integrate(
                |t, _, d| {
                    d[0] = 1.0;
                    d[1] = if t > 0.5 { f64::NAN } else { 0.0 };
                },
                &mut ZeroJacobian::default(),
                0.0,
                1.0,
                &mut y,
                &Tolerances::default(),
                None,
                |_, _| {},
            )
            .unwrap_err();
        assert!(
            matches!(err, IntegrationError::NonFinite { index: 1, t } if t <= 0.5 && t > 0.49),
            "{err}"
        );
        // Step limit.
        let mut y = [1.0, 0.0, 0.5];
        let err = Rosenbrock::new(3)
            .integrate(
                pendulum,
                &mut ZeroJacobian::default(),
                0.0,
                10.0,
                &mut y,
                &Tolerances {
                    max_steps: 10,
                    ..Tolerances::new(1e-10, 1e-12)
                },
                None,
                |_, _| {},
            )
            .unwrap_err();
        assert!(
            matches!(err, IntegrationError::StepLimit { steps: 10, .. }),
            "{err}"
        );
    }
}
