//! Foot-ground contact: viscoelastic vertical elements with viscous-band Coulomb friction.
//!
//! Model defaults (`model/mclean2003.yaml`, equations-notes (h)). The paper gives
//! friction only in its scalar x form, F_x = -clip(b_f v_x, -mu F_z, +mu F_z) (eq. 5), and
//! writes mu = 1 - exp(-F_z / F0) without saying which F_z. The model file chooses
//! `friction_mode: per_axis`, the literal reading of eq. 5 applied to x and y separately
//! (in diagonal sliding the resultant can reach sqrt(2) mu F_z). It is the only reading
//! that adds nothing to the printed equation. The isotropic `vector` form is kept as a
//! switch. It also chooses `mu_load: total`, where mu comes from the group's total vertical
//! force at the current state (two passes per evaluation). The paper says mu "saturates
//! quickly to a value of 1.0". That fits only the total. With k = 2500 N/m, body weight
//! spread over 25-35 elements gives each element 25-60 N, so a per-element mu would stay
//! at 0.3-0.65 through stance. The total passes 300 N within a few ms of touchdown and
//! mu > 0.99 from then on. `element` remains a switch.
//!
//! Conventions. Floor z = 0, world z up, SI units (m, m/s, N, N m). Per element, the
//! deformation is d = max(0, -z) and the compression rate is dd/dt = -v_z. The vertical
//! force is F_z = k d + b d dd/dt, clamped at F_z >= 0 and zero when d = 0. Friction acts on
//! the horizontal velocity (v_x, v_y) of the attachment point and is limited by mu F_z.
//! Point positions, velocities and forces are model-wide arrays: 3 per contact point, in
//! the world frame, indexed by [`stance_model::Model::contact_points`]. A force is the
//! one the ground exerts on the segment. Segment wrenches follow [`crate::Dynamics`]: a
//! force (3) then a moment about the segment origin (3), both in the segment frame.
//! Nothing here allocates. NaN inputs give NaN forces and never panic, so the integrator
//! sees the failure.

use stance_model::{ContactGroup, FrictionMode, MuLoad};

/// What one group's evaluation produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSummary {
    /// Sum of the group's element forces, world frame, N.
    pub force: [f64; 3],
    /// Elements with d > 0.
    pub in_contact: usize,
    /// mu of the group's total vertical force, 1 - exp(-sum F_z / F0). [`MuLoad::Total`]
    /// uses this value for every element. Under [`MuLoad::Element`] it is for reference only.
    pub mu_total: f64,
}

/// Centre of pressure on the floor plane and the free moment of a set of contact forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentreOfPressure {
    /// Total force, world frame, N.
    pub force: [f64; 3],
    /// Point on z = 0, world frame, m. The force applied there, plus the free moment,
    /// gives the same moment as the element forces applied at their actual (penetrated)
    /// points.
    pub point: [f64; 3],
    /// Vertical free moment about `point`, N m (positive counter-clockwise seen from above).
    pub free_moment: f64,
}

/// Vertical force of one element, in N, at height `z` (m) with vertical velocity `vz` (m/s).
/// `stiffness` is in N/m and `damping` in N s/m^2.
#[inline]
pub fn vertical_force(stiffness: f64, damping: f64, z: f64, vz: f64) -> f64 {
    // Written so that a NaN z or vz gives NaN instead of being clamped away.
    let d = if z >= 0.0 { 0.0 } else { -z };
    if d == 0.0 {
        return 0.0;
    }
    let f = stiffness * d + damping * d * (-vz);
    if f < 0.0 {
        0.0
    } else {
        f
    }
}

/// The damping of [`vertical_force`], -dF_z/dv_z (N s/m): `damping` d while the force
/// is positive, 0 where it is zero (no contact, or clamped at 0 while rebounding).
#[inline]
pub fn vertical_force_damping(stiffness: f64, damping: f64, z: f64, vz: f64) -> f64 {
    if vertical_force(stiffness, damping, z, vz) > 0.0 {
        damping * (-z)
    } else {
        0.0
    }
}

/// Friction coefficient mu = 1 - exp(-load / f0) for a vertical `load` in N. It is 0 for
/// load <= 0, and 1 for any positive load when f0 <= 0.
#[inline]
pub fn friction_coefficient(load: f64, f0: f64) -> f64 {
    if load <= 0.0 {
        0.0
    } else if f0 <= 0.0 {
        1.0
    } else {
        -(-load / f0).exp_m1()
    }
}

/// The friction coefficient of one element of `group` under its [`MuLoad`]: the
/// group's `mu_total` (see [`ContactSummary::mu_total`]) for [`MuLoad::Total`], that of
/// the element's own vertical force `fz` (N) for [`MuLoad::Element`].
#[inline]
pub fn element_friction_coefficient(group: &ContactGroup, mu_total: f64, fz: f64) -> f64 {
    match group.mu_load {
        MuLoad::Total => mu_total,
        MuLoad::Element => friction_coefficient(fz, group.friction_f0),
    }
}

/// Horizontal friction force (N) for horizontal velocity (`vx`, `vy`) (m/s). The force is
/// viscous, -b_f v, inside the band and saturates at `limit` = mu F_z. [`FrictionMode::PerAxis`]
/// applies that limit to each axis separately. [`FrictionMode::Vector`] applies it to the
/// magnitude, with the saturated force opposing v.
#[inline]
pub fn friction_force(
    mode: FrictionMode,
    friction_damping: f64,
    limit: f64,
    vx: f64,
    vy: f64,
) -> [f64; 2] {
    match mode {
        FrictionMode::PerAxis => [
            -clip(friction_damping * vx, limit),
            -clip(friction_damping * vy, limit),
        ],
        FrictionMode::Vector => {
            let speed = vx.hypot(vy);
            if friction_damping * speed <= limit {
                [-friction_damping * vx, -friction_damping * vy]
            } else {
                let s = limit / speed;
                [-s * vx, -s * vy]
            }
        }
    }
}

/// The damping of [`friction_force`] per horizontal axis, (-dF_x/dv_x, -dF_y/dv_y)
/// (N s/m): `friction_damping` on an axis whose force is viscous (in the band,
/// b_f |v| <= `limit` with `limit` > 0), 0 where it saturates. [`FrictionMode::PerAxis`]
/// tests each axis's speed, [`FrictionMode::Vector`] the horizontal speed for both.
/// That is the exact derivative for per-axis friction and for vector friction in the
/// band; for saturated vector friction it leaves out the turning of the force with the
/// velocity's direction, -limit / |v| (I - v v^T / |v|^2), which is not stiff.
#[inline]
pub fn friction_force_damping(
    mode: FrictionMode,
    friction_damping: f64,
    limit: f64,
    vx: f64,
    vy: f64,
) -> [f64; 2] {
    let bf = friction_damping;
    let band = |v: f64| limit > 0.0 && bf * v.abs() <= limit;
    match mode {
        FrictionMode::PerAxis => [
            if band(vx) { bf } else { 0.0 },
            if band(vy) { bf } else { 0.0 },
        ],
        FrictionMode::Vector => {
            if band(vx.hypot(vy)) {
                [bf, bf]
            } else {
                [0.0, 0.0]
            }
        }
    }
}

/// clip(x, -limit, +limit) that passes NaN through. (`f64::clamp` panics on NaN bounds.)
#[inline]
fn clip(x: f64, limit: f64) -> f64 {
    if x > limit {
        limit
    } else if x < -limit {
        -limit
    } else {
        x
    }
}

/// Ground forces on the elements of `group`. `pos` and `vel` are the model-wide world
/// positions (m) and velocities (m/s) of every contact point, 3 per point. The world force
/// (N) on each of the group's points is written to `forces` (same layout). Other entries
/// are left alone. Under [`MuLoad::Total`] the first pass sums the vertical forces and the
/// second pass adds friction with mu of that total.
pub fn contact_forces(
    group: &ContactGroup,
    pos: &[f64],
    vel: &[f64],
    forces: &mut [f64],
) -> ContactSummary {
    let mut total_z = 0.0;
    let mut in_contact = 0;
    for &i in &group.points {
        let fz = vertical_force(
            group.stiffness,
            group.damping,
            pos[3 * i + 2],
            vel[3 * i + 2],
        );
        if pos[3 * i + 2] < 0.0 {
            in_contact += 1;
        }
        forces[3 * i + 2] = fz;
        total_z += fz;
    }
    let mu_total = friction_coefficient(total_z, group.friction_f0);
    let mut total_x = 0.0;
    let mut total_y = 0.0;
    for &i in &group.points {
        let fz = forces[3 * i + 2];
        let mu = element_friction_coefficient(group, mu_total, fz);
        let [fx, fy] = friction_force(
            group.friction_mode,
            group.friction_damping,
            mu * fz,
            vel[3 * i],
            vel[3 * i + 1],
        );
        forces[3 * i] = fx;
        forces[3 * i + 1] = fy;
        total_x += fx;
        total_y += fy;
    }
    ContactSummary {
        force: [total_x, total_y, total_z],
        in_contact,
        mu_total,
    }
}

/// Elastic energy stored in the group's elements, sum k d^2 / 2, in J. Add it to the
/// kinetic and potential energy to get a quantity that contact can only decrease.
pub fn elastic_energy(group: &ContactGroup, pos: &[f64]) -> f64 {
    group
        .points
        .iter()
        .map(|&i| {
            let z = pos[3 * i + 2];
            let d = if z >= 0.0 { 0.0 } else { -z };
            0.5 * group.stiffness * d * d
        })
        .sum()
}

/// Adds the wrench of the world forces `forces` (N) applied at the world points `pos` (m)
/// to `wrench` (6 values). `points` selects the contact points to use. `pose` is the
/// segment's 12-value pose from [`crate::Dynamics::segment_poses`]: the world-from-segment
/// rotation R (row-major 9) then the origin o (3). The wrench is (R^T sum f, R^T sum (p - o) x f),
/// that is, force and moment about the segment origin in the segment frame. It is added
/// to what `wrench` already holds.
pub fn accumulate_wrench(
    pose: &[f64],
    pos: &[f64],
    forces: &[f64],
    points: &[usize],
    wrench: &mut [f64],
) {
    let o = [pose[9], pose[10], pose[11]];
    let mut f = [0.0; 3];
    let mut m = [0.0; 3];
    for &i in points {
        let fi = [forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]];
        if fi == [0.0; 3] {
            continue;
        }
        let r = [
            pos[3 * i] - o[0],
            pos[3 * i + 1] - o[1],
            pos[3 * i + 2] - o[2],
        ];
        let c = cross(r, fi);
        for k in 0..3 {
            f[k] += fi[k];
            m[k] += c[k];
        }
    }
    // (R^T v)_j = sum_i R_ij v_i, with R_ij = pose[3 i + j].
    for j in 0..3 {
        let mut fj = 0.0;
        let mut mj = 0.0;
        for k in 0..3 {
            fj += pose[3 * k + j] * f[k];
            mj += pose[3 * k + j] * m[k];
        }
        wrench[j] += fj;
        wrench[3 + j] += mj;
    }
}

/// Evaluates every group and adds its wrench to its segment's entry of `wrenches`
/// (6 per segment, [`crate::Dynamics`] layout). `poses` holds 12 values per segment, as
/// [`crate::Dynamics::segment_poses`] gives them. `pos`, `vel` and `forces` are as in
/// [`contact_forces`]. Returns the total ground force over all groups, world frame, N.
pub fn add_ground_wrenches(
    groups: &[ContactGroup],
    poses: &[f64],
    pos: &[f64],
    vel: &[f64],
    forces: &mut [f64],
    wrenches: &mut [f64],
) -> [f64; 3] {
    let mut total = [0.0; 3];
    for g in groups {
        let s = contact_forces(g, pos, vel, forces);
        for (t, f) in total.iter_mut().zip(s.force) {
            *t += f;
        }
        accumulate_wrench(
            &poses[12 * g.segment..12 * g.segment + 12],
            pos,
            forces,
            &g.points,
            &mut wrenches[6 * g.segment..6 * g.segment + 6],
        );
    }
    total
}

/// Centre of pressure on z = 0 and free moment of the forces on `points` (world frame).
/// Returns `None` when the total vertical force is not positive. Callers that want a
/// threshold, such as 10 N for "in contact", apply it to `force[2]`.
pub fn centre_of_pressure(
    pos: &[f64],
    forces: &[f64],
    points: &[usize],
) -> Option<CentreOfPressure> {
    let mut f = [0.0; 3];
    let mut m = [0.0; 3];
    for &i in points {
        let fi = [forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]];
        let c = cross([pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]], fi);
        for k in 0..3 {
            f[k] += fi[k];
            m[k] += c[k];
        }
    }
    if f[2] <= 0.0 || f[2].is_nan() {
        return None;
    }
    // Moment about the world origin is c x F + (0, 0, T) with c = (cx, cy, 0).
    let cx = -m[1] / f[2];
    let cy = m[0] / f[2];
    let free_moment = m[2] - (cx * f[1] - cy * f[0]);
    Some(CentreOfPressure {
        force: f,
        point: [cx, cy, 0.0],
        free_moment,
    })
}

#[inline]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    const K: f64 = 2500.0;
    const B: f64 = 500.0;
    const BF: f64 = 700.0;
    const F0: f64 = 60.0;
    const G: f64 = 9.81;

    fn group(n: usize, mode: FrictionMode, mu_load: MuLoad) -> ContactGroup {
        ContactGroup {
            segment: 0,
            stiffness: K,
            damping: B,
            friction_damping: BF,
            friction_f0: F0,
            friction_mode: mode,
            mu_load,
            points: (0..n).collect(),
        }
    }

    /// A rigid body that only translates, with contact points at fixed offsets.
    struct Body {
        mass: f64,
        offsets: Vec<[f64; 3]>,
        group: ContactGroup,
    }

    impl Body {
        /// Writes point positions/velocities for body position `x` and velocity `v`.
        fn points(&self, x: &[f64; 3], v: &[f64; 3], pos: &mut [f64], vel: &mut [f64]) {
            for (i, o) in self.offsets.iter().enumerate() {
                for k in 0..3 {
                    pos[3 * i + k] = x[k] + o[k];
                    vel[3 * i + k] = v[k];
                }
            }
        }

        /// State y = (x, v); returns dy/dt.
        fn rhs(&self, y: &[f64; 6], scratch: &mut [Vec<f64>; 3]) -> [f64; 6] {
            let [pos, vel, forces] = scratch;
            let x = [y[0], y[1], y[2]];
            let v = [y[3], y[4], y[5]];
            self.points(&x, &v, pos, vel);
            let s = contact_forces(&self.group, pos, vel, forces);
            [
                v[0],
                v[1],
                v[2],
                s.force[0] / self.mass,
                s.force[1] / self.mass,
                s.force[2] / self.mass - G,
            ]
        }

        fn rk4(&self, y: &[f64; 6], h: f64, scratch: &mut [Vec<f64>; 3]) -> [f64; 6] {
            let add = |a: &[f64; 6], b: &[f64; 6], s: f64| {
                let mut r = *a;
                for k in 0..6 {
                    r[k] += s * b[k];
                }
                r
            };
            let k1 = self.rhs(y, scratch);
            let k2 = self.rhs(&add(y, &k1, h / 2.0), scratch);
            let k3 = self.rhs(&add(y, &k2, h / 2.0), scratch);
            let k4 = self.rhs(&add(y, &k3, h), scratch);
            let mut r = *y;
            for k in 0..6 {
                r[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
            }
            r
        }

        fn energy(&self, y: &[f64; 6], scratch: &mut [Vec<f64>; 3]) -> f64 {
            let [pos, vel, _] = scratch;
            let x = [y[0], y[1], y[2]];
            let v = [y[3], y[4], y[5]];
            self.points(&x, &v, pos, vel);
            0.5 * self.mass * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                + self.mass * G * y[2]
                + elastic_energy(&self.group, pos)
        }

        fn scratch(&self) -> [Vec<f64>; 3] {
            let n = 3 * self.offsets.len();
            [vec![0.0; n], vec![0.0; n], vec![0.0; n]]
        }
    }

    /// (1) A flat plate placed on the floor settles at d = M g / (n k).
    #[test]
    fn contact_plate_settles_to_static_deformation() {
        let n = 35;
        let mass = 70.0;
        let offsets: Vec<[f64; 3]> = (0..n)
            .map(|i| [0.03 * (i % 7) as f64, 0.02 * (i / 7) as f64, 0.0])
            .collect();
        let body = Body {
            mass,
            offsets,
            group: group(n, FrictionMode::PerAxis, MuLoad::Total),
        };
        let mut scratch = body.scratch();
        // Placed touching the floor at rest; the damping is light (zeta ~ 0.03), so this
        // rings for a while before settling.
        let mut y = [0.0; 6];
        let h = 1e-4;
        for _ in 0..(30.0 / h) as usize {
            y = body.rk4(&y, h, &mut scratch);
        }
        let expected = mass * G / (n as f64 * K);
        let d = -y[2];
        assert!(
            ((d - expected) / expected).abs() < 1e-6,
            "d = {d}, expected {expected}"
        );
        assert!(
            y[5].abs() < 1e-6 * expected * 35.0,
            "still moving: {}",
            y[5]
        );
        assert_eq!(y[3], 0.0);
        // Every element then carries M g / n and the vertical total balances gravity.
        let [pos, vel, forces] = &mut scratch;
        body.points(&[y[0], y[1], y[2]], &[y[3], y[4], y[5]], pos, vel);
        let s = contact_forces(&body.group, pos, vel, forces);
        assert_eq!(s.in_contact, n);
        assert!((s.force[2] - mass * G).abs() < 1e-6 * mass * G);
    }

    fn one_point(z: f64, v: [f64; 3], mode: FrictionMode) -> ([f64; 3], f64) {
        let g = group(1, mode, MuLoad::Element);
        let pos = [0.1, -0.2, z];
        let mut forces = [0.0; 3];
        contact_forces(&g, &pos, &v, &mut forces);
        let fz = forces[2];
        (forces, friction_coefficient(fz, F0) * fz)
    }

    /// (2) Sliding friction saturates at mu F_z (magnitude in Vector mode, per axis in
    /// PerAxis mode) opposing the velocity; below the band it is -b_f v.
    #[test]
    fn contact_friction_saturates_and_is_viscous_below() {
        let z = -0.02; // F_z = 50 N at vz = 0
        for mode in [FrictionMode::Vector, FrictionMode::PerAxis] {
            // Sliding fast along a diagonal direction.
            let v = [0.6, -0.8, 0.0];
            let (f, limit) = one_point(z, v, mode);
            assert!((f[2] - K * 0.02).abs() < 1e-12);
            assert!((limit - (1.0 - (-50.0f64 / F0).exp()) * 50.0).abs() < 1e-12);
            match mode {
                FrictionMode::Vector => {
                    let mag = f[0].hypot(f[1]);
                    assert!((mag - limit).abs() < 1e-12 * limit, "{mag} vs {limit}");
                    // Antiparallel to v: f = -|f| v/|v|.
                    assert!((f[0] + limit * 0.6).abs() < 1e-12);
                    assert!((f[1] - limit * 0.8).abs() < 1e-12);
                }
                FrictionMode::PerAxis => {
                    assert_eq!(f[0], -limit);
                    assert_eq!(f[1], limit);
                    let mag = f[0].hypot(f[1]);
                    assert!((mag - 2f64.sqrt() * limit).abs() < 1e-12 * limit);
                }
            }
            // Below the band: viscous.
            let slow = limit / BF * 0.5;
            let v = [slow * 0.6, -slow * 0.8, 0.0];
            let (f, _) = one_point(z, v, mode);
            assert!((f[0] + BF * v[0]).abs() < 1e-12);
            assert!((f[1] + BF * v[1]).abs() < 1e-12);
            // At rest: no friction.
            let (f, _) = one_point(z, [0.0; 3], mode);
            assert_eq!([f[0], f[1]], [0.0, 0.0]);
            // Out of contact: nothing at all, however fast.
            let (f, _) = one_point(0.001, [3.0, 2.0, -1.0], mode);
            assert_eq!(f, [0.0; 3]);
        }
        // PerAxis with x saturated and y inside the band: the axes are independent.
        let (_, limit) = one_point(z, [0.0; 3], FrictionMode::PerAxis);
        let vy = 0.3 * limit / BF;
        let (f, _) = one_point(z, [-1.0, vy, 0.0], FrictionMode::PerAxis);
        assert_eq!(f[0], limit);
        assert!((f[1] + BF * vy).abs() < 1e-12);
        // Vector mode, same velocity: the magnitude is what saturates.
        let (f, _) = one_point(z, [-1.0, vy, 0.0], FrictionMode::Vector);
        assert!((f[0].hypot(f[1]) - limit).abs() < 1e-12 * limit);
        assert!(f[0] > 0.0 && f[1] < 0.0);
    }

    /// Vertical law: k d + b d dd/dt, clamped at zero, zero at d = 0.
    #[test]
    fn contact_vertical_force_law() {
        assert_eq!(vertical_force(K, B, 0.0, -1.0), 0.0);
        assert_eq!(vertical_force(K, B, 0.01, -1.0), 0.0);
        // Compressing at 0.5 m/s, 10 mm deep: 25 + 500 * 0.01 * 0.5 = 27.5 N.
        assert!((vertical_force(K, B, -0.01, -0.5) - 27.5).abs() < 1e-12);
        // Rebounding at 1 m/s: 25 - 5 = 20 N.
        assert!((vertical_force(K, B, -0.01, 1.0) - 20.0).abs() < 1e-12);
        // Rebounding faster than k/b = 5 m/s: clamped.
        assert_eq!(vertical_force(K, B, -0.01, 6.0), 0.0);
        assert!(vertical_force(K, B, f64::NAN, 0.0).is_nan());
        assert!(vertical_force(K, B, -0.01, f64::NAN).is_nan());
        // NaN states propagate through friction without panicking.
        let g = group(1, FrictionMode::PerAxis, MuLoad::Total);
        let mut forces = [0.0; 3];
        contact_forces(
            &g,
            &[0.0, 0.0, -0.01],
            &[f64::NAN, 0.0, f64::NAN],
            &mut forces,
        );
        assert!(forces[2].is_nan() && forces[0].is_nan());
    }

    /// (3a) The damping and friction parts never do positive work: F . v - k d v_z <= 0
    /// (k d v_z is the elastic force's power, the rate at which stored energy is returned).
    #[test]
    fn contact_dissipative_power_is_never_positive() {
        let mut rng = StdRng::seed_from_u64(7);
        let n = 20;
        for mode in [FrictionMode::PerAxis, FrictionMode::Vector] {
            for mu_load in [MuLoad::Total, MuLoad::Element] {
                let g = group(n, mode, mu_load);
                let mut pos = vec![0.0; 3 * n];
                let mut vel = vec![0.0; 3 * n];
                let mut forces = vec![0.0; 3 * n];
                for _ in 0..2000 {
                    for i in 0..n {
                        pos[3 * i] = rng.gen_range(-0.2..0.2);
                        pos[3 * i + 1] = rng.gen_range(-0.2..0.2);
                        pos[3 * i + 2] = rng.gen_range(-0.04..0.01);
                        // Wide range, including rebound faster than k/b = 5 m/s.
                        let scale = if rng.gen_bool(0.5) { 0.05 } else { 8.0 };
                        for k in 0..3 {
                            vel[3 * i + k] = scale * rng.gen_range(-1.0..1.0);
                        }
                    }
                    contact_forces(&g, &pos, &vel, &mut forces);
                    for i in 0..n {
                        let d = (-pos[3 * i + 2]).max(0.0);
                        let vz = vel[3 * i + 2];
                        let vertical = (forces[3 * i + 2] - K * d) * vz;
                        let friction =
                            forces[3 * i] * vel[3 * i] + forces[3 * i + 1] * vel[3 * i + 1];
                        assert!(vertical <= 1e-12, "vertical damping power {vertical}");
                        assert!(friction <= 1e-12, "friction power {friction}");
                        assert!(forces[3 * i + 2] >= 0.0);
                        // Friction never exceeds its bound (per axis or as a vector).
                        let fz = forces[3 * i + 2];
                        let limit = match mu_load {
                            MuLoad::Element => friction_coefficient(fz, F0) * fz,
                            MuLoad::Total => fz,
                        };
                        let lim = limit * (1.0 + 1e-12);
                        match mode {
                            FrictionMode::PerAxis => {
                                assert!(
                                    forces[3 * i].abs() <= lim && forces[3 * i + 1].abs() <= lim
                                )
                            }
                            FrictionMode::Vector => {
                                assert!(forces[3 * i].hypot(forces[3 * i + 1]) <= lim)
                            }
                        }
                    }
                }
            }
        }
    }

    /// (3b) Drop and bounce with sliding: E = KE + PE + sum k d^2 / 2 never increases.
    #[test]
    fn contact_drop_and_bounce_never_gains_energy() {
        for mode in [FrictionMode::PerAxis, FrictionMode::Vector] {
            for mu_load in [MuLoad::Total, MuLoad::Element] {
                // A sole with a rounded heel and toe: elements touch down at different times.
                let offsets: Vec<[f64; 3]> = (0..35)
                    .map(|i| {
                        let x = -0.1 + 0.04 * (i % 7) as f64;
                        let y = -0.04 + 0.02 * (i / 7) as f64;
                        [x, y, 0.3 * (x - 0.02) * (x - 0.02) + 0.1 * y * y]
                    })
                    .collect();
                let body = Body {
                    mass: 10.0,
                    offsets,
                    group: group(35, mode, mu_load),
                };
                let mut scratch = body.scratch();
                // Drop from 5 cm, sliding forward and sideways.
                let mut y = [0.0, 0.0, 0.05, 1.2, -0.7, 0.0];
                let h = 2e-5;
                let mut e = body.energy(&y, &mut scratch);
                let e0 = e;
                let mut max_contact = 0;
                let mut bounced = false;
                let mut was_in = false;
                for step in 0..(1.0 / h) as usize {
                    y = body.rk4(&y, h, &mut scratch);
                    let e_new = body.energy(&y, &mut scratch);
                    // Free flight is exact for RK4 up to rounding. The allowance covers RK4's
                    // error where an element touches down or lifts off (the force is only C0
                    // there). That error was measured at 1.2e-8 J at this step and scales as h^3.
                    // A flipped damping or friction sign breaks it within a few steps of touchdown
                    // (by 2.5e-7 J or more per step).
                    assert!(
                        e_new <= e + 1e-7,
                        "{mode:?} {mu_load:?} step {step}: energy rose {e} -> {e_new}"
                    );
                    e = e_new;
                    let [pos, vel, forces] = &mut scratch;
                    body.points(&[y[0], y[1], y[2]], &[y[3], y[4], y[5]], pos, vel);
                    let s = contact_forces(&body.group, pos, vel, forces);
                    max_contact = max_contact.max(s.in_contact);
                    if was_in && s.in_contact == 0 {
                        bounced = true;
                    }
                    was_in = s.in_contact > 0;
                }
                assert!(max_contact > 5, "the sole never landed properly");
                assert!(
                    bounced,
                    "{mode:?} {mu_load:?}: expected at least one bounce"
                );
                assert!(e < e0 - 0.1, "contact should dissipate: {e0} -> {e}");
                // Friction stopped the sliding.
                assert!(y[3].abs() < 1e-3 && y[4].abs() < 1e-3, "{:?}", &y[3..5]);
            }
        }
    }

    /// (4) mu from the total load saturates (~1 above ~300 N); mu from the element's own
    /// load stays low when the load is spread over many elements.
    #[test]
    fn contact_mu_total_vs_element() {
        let n = 35;
        let mut pos = vec![0.0; 3 * n];
        let vel: Vec<f64> = (0..n).flat_map(|_| [5.0, 0.0, 0.0]).collect();
        let mut forces = vec![0.0; 3 * n];
        // 20 N per element, 700 N total.
        for i in 0..n {
            pos[3 * i + 2] = -20.0 / K;
        }
        let total = contact_forces(
            &group(n, FrictionMode::PerAxis, MuLoad::Total),
            &pos,
            &vel,
            &mut forces,
        );
        assert!((total.force[2] - 700.0).abs() < 1e-9);
        assert!(total.mu_total > 0.9999);
        assert!((forces[0] + total.mu_total * 20.0).abs() < 1e-12);
        assert!((total.force[0] + total.mu_total * 700.0).abs() < 1e-9);
        let element = contact_forces(
            &group(n, FrictionMode::PerAxis, MuLoad::Element),
            &pos,
            &vel,
            &mut forces,
        );
        let mu_e = 1.0 - (-20.0f64 / 60.0).exp(); // 0.283
        assert!((forces[0] + mu_e * 20.0).abs() < 1e-12);
        assert!((element.force[0] + mu_e * 700.0).abs() < 1e-9);
        assert!(element.mu_total == total.mu_total);
        // Just above 300 N in total the group mu exceeds 0.99.
        for i in 0..n {
            pos[3 * i + 2] = if i < 10 { -31.0 / K } else { 0.001 };
        }
        let s = contact_forces(
            &group(n, FrictionMode::Vector, MuLoad::Total),
            &pos,
            &vel,
            &mut forces,
        );
        assert_eq!(s.in_contact, 10);
        assert!(s.mu_total > 0.99 && s.mu_total < 1.0);
        assert!((forces[0] + s.mu_total * 31.0).abs() < 1e-12);
        assert_eq!(forces[3 * 20], 0.0);
        // With one element carrying everything, the two readings agree.
        for i in 0..n {
            pos[3 * i + 2] = if i == 3 { -40.0 / K } else { 0.01 };
        }
        let mut f2 = vec![0.0; 3 * n];
        contact_forces(
            &group(n, FrictionMode::PerAxis, MuLoad::Total),
            &pos,
            &vel,
            &mut forces,
        );
        contact_forces(
            &group(n, FrictionMode::PerAxis, MuLoad::Element),
            &pos,
            &vel,
            &mut f2,
        );
        assert!((forces[9] - f2[9]).abs() < 1e-12);
        assert!((forces[9] + (1.0 - (-40.0f64 / 60.0).exp()) * 40.0).abs() < 1e-12);
        // Only the group's own points are written, and only they enter the total.
        let mut g = group(n, FrictionMode::PerAxis, MuLoad::Total);
        g.points = vec![2, 3];
        let mut f3 = vec![-1.0; 3 * n];
        let s = contact_forces(&g, &pos, &vel, &mut f3);
        assert_eq!(s.in_contact, 1);
        assert!((s.force[2] - 40.0).abs() < 1e-12);
        assert!(f3[..6].iter().chain(&f3[12..]).all(|&x| x == -1.0));
        assert_eq!(&f3[6..9], &[0.0; 3]);
    }

    fn random_rotation(rng: &mut StdRng) -> [f64; 9] {
        let mut q = [0.0f64; 4];
        for c in q.iter_mut() {
            *c = rng.gen_range(-1.0..1.0);
        }
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        let [w, x, y, z] = q.map(|c| c / n);
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ]
    }

    /// (5) The segment wrench equals R^T (sum f, sum (p - o) x f), and it does the same
    /// virtual work as the point forces for any rigid motion of the segment.
    #[test]
    fn contact_wrench_matches_point_forces() {
        let mut rng = StdRng::seed_from_u64(11);
        for _ in 0..200 {
            let r = random_rotation(&mut rng);
            let mut pose = [0.0; 12];
            pose[..9].copy_from_slice(&r);
            for c in &mut pose[9..] {
                *c = rng.gen_range(-1.0..1.0);
            }
            let n = 6;
            let pos: Vec<f64> = (0..3 * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let forces: Vec<f64> = (0..3 * n).map(|_| rng.gen_range(-100.0..100.0)).collect();
            let points = [0, 2, 3, 5];
            let start: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
            let mut w = start;
            accumulate_wrench(&pose, &pos, &forces, &points, &mut w);
            // Direct: world sums, then segment components as dot products with R's columns.
            let mut fw = nalgebra::Vector3::zeros();
            let mut mw = nalgebra::Vector3::zeros();
            let o = nalgebra::Vector3::new(pose[9], pose[10], pose[11]);
            for &i in &points {
                let p = nalgebra::Vector3::new(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
                let f = nalgebra::Vector3::new(forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]);
                fw += f;
                mw += (p - o).cross(&f);
            }
            let rm = nalgebra::Matrix3::from_row_slice(&r);
            let fs = rm.transpose() * fw;
            let ms = rm.transpose() * mw;
            for k in 0..3 {
                assert!((w[k] - start[k] - fs[k]).abs() < 1e-10);
                assert!((w[3 + k] - start[3 + k] - ms[k]).abs() < 1e-10);
            }
            // Virtual power: segment velocity v_o and angular velocity omega, both given in
            // the segment frame. Points move at R (v_o + omega x r_local).
            let vo = nalgebra::Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let om = nalgebra::Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let mut p_points = 0.0;
            for &i in &points {
                let p = nalgebra::Vector3::new(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
                let f = nalgebra::Vector3::new(forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]);
                let local = rm.transpose() * (p - o);
                let v = rm * (vo + om.cross(&local));
                p_points += f.dot(&v);
            }
            let mut p_wrench = 0.0;
            for k in 0..3 {
                p_wrench += (w[k] - start[k]) * vo[k] + (w[3 + k] - start[3 + k]) * om[k];
            }
            assert!((p_points - p_wrench).abs() < 1e-9 * (1.0 + p_points.abs()));
        }
    }

    /// add_ground_wrenches puts each group's wrench on its own segment.
    #[test]
    fn contact_ground_wrenches_per_segment() {
        let mut g0 = group(2, FrictionMode::PerAxis, MuLoad::Total);
        g0.segment = 1;
        let mut g1 = group(0, FrictionMode::Vector, MuLoad::Element);
        g1.segment = 2;
        g1.points = vec![2];
        let mut poses = vec![0.0; 36];
        for s in 0..3 {
            for k in 0..3 {
                poses[12 * s + 4 * k] = 1.0;
            }
        }
        poses[12 + 9..12 + 12].copy_from_slice(&[1.0, 0.0, 0.1]);
        let pos = [1.1, 0.0, -0.01, 0.9, 0.0, -0.01, 5.0, 5.0, -0.02];
        let vel = [0.0; 9];
        let mut forces = [0.0; 9];
        let mut wrenches = vec![0.0; 18];
        let total = add_ground_wrenches(&[g0, g1], &poses, &pos, &vel, &mut forces, &mut wrenches);
        assert!((total[2] - 100.0).abs() < 1e-12);
        assert_eq!(&wrenches[..6], &[0.0; 6]);
        assert!((wrenches[6 + 2] - 50.0).abs() < 1e-12);
        // Symmetric about the segment origin in x: no moment.
        assert!(wrenches[9..12].iter().all(|m| m.abs() < 1e-12));
        assert!((wrenches[12 + 2] - 50.0).abs() < 1e-12);
        assert!((wrenches[12 + 3] - 5.0 * 50.0).abs() < 1e-12);
        assert!((wrenches[12 + 4] + 5.0 * 50.0).abs() < 1e-12);
    }

    /// Central difference of a function of one variable.
    fn central(f: impl Fn(f64) -> f64, x: f64, h: f64) -> f64 {
        (f(x + h) - f(x - h)) / (2.0 * h)
    }

    /// vertical_force_damping is -dF_z/dv_z of vertical_force, by central differences,
    /// in contact, in rebound (clamped at 0) and off the floor.
    #[test]
    fn vertical_force_damping_is_the_derivative() {
        let mut rng = StdRng::seed_from_u64(21);
        let mut kinds = [0usize; 3];
        for _ in 0..2000 {
            let z = rng.gen_range(-0.03..0.01);
            let vz = rng.gen_range(-8.0..8.0);
            let h = 1e-6;
            let f = |v: f64| vertical_force(K, B, z, v);
            // Away from the clamp's kink at k + b (-vz) = 0, where the force is not smooth.
            if (K - B * vz).abs() < 1e3 * B * h {
                continue;
            }
            let fd = -central(f, vz, h);
            let d = vertical_force_damping(K, B, z, vz);
            assert!(
                (d - fd).abs() < 1e-6 * (1.0 + d.abs()),
                "z {z} vz {vz}: {d} vs {fd}"
            );
            kinds[if z >= 0.0 {
                0
            } else if d > 0.0 {
                1
            } else {
                2
            }] += 1;
        }
        assert!(kinds.iter().all(|&n| n > 50), "{kinds:?}");
    }

    /// friction_force_damping is -dF/dv of friction_force, by central differences: per
    /// axis everywhere off the band's edges, and in vector mode inside the band (where
    /// it saturates the derivative's turning term is left out by design).
    #[test]
    fn friction_force_damping_is_the_derivative() {
        let mut rng = StdRng::seed_from_u64(22);
        let mut kinds = [0usize; 3];
        for _ in 0..4000 {
            let limit = if rng.gen_bool(0.1) {
                0.0
            } else {
                rng.gen_range(0.0..60.0)
            };
            let v = [rng.gen_range(-0.15..0.15), rng.gen_range(-0.15..0.15)];
            let h = 1e-7;
            for mode in [FrictionMode::PerAxis, FrictionMode::Vector] {
                let w = friction_force_damping(mode, BF, limit, v[0], v[1]);
                let speed = match mode {
                    FrictionMode::PerAxis => [v[0].abs(), v[1].abs()],
                    FrictionMode::Vector => [v[0].hypot(v[1]); 2],
                };
                for a in 0..2 {
                    if (BF * speed[a] - limit).abs() < 1e3 * BF * h {
                        continue;
                    }
                    let in_band = limit > 0.0 && BF * speed[a] <= limit;
                    assert_eq!(w[a] > 0.0, in_band, "{mode:?} axis {a}");
                    kinds[if in_band {
                        0
                    } else if mode == FrictionMode::PerAxis {
                        1
                    } else {
                        2
                    }] += 1;
                    if mode == FrictionMode::Vector && !in_band {
                        assert_eq!(w[a], 0.0);
                        continue;
                    }
                    for b in 0..2 {
                        let f = |x: f64| {
                            let mut vv = v;
                            vv[b] = x;
                            friction_force(mode, BF, limit, vv[0], vv[1])[a]
                        };
                        let fd = -central(f, v[b], h);
                        let want = if a == b { w[a] } else { 0.0 };
                        assert!(
                            (want - fd).abs() < 1e-5 * BF,
                            "{mode:?} dF{a}/dv{b} at {v:?}, limit {limit}: {want} vs {fd}"
                        );
                    }
                }
            }
        }
        assert!(kinds.iter().all(|&n| n > 100), "{kinds:?}");
    }

    /// element_friction_coefficient is the group's mu under Total and the element's own
    /// under Element.
    #[test]
    fn element_friction_coefficient_follows_mu_load() {
        let total = group(1, FrictionMode::PerAxis, MuLoad::Total);
        let element = group(1, FrictionMode::PerAxis, MuLoad::Element);
        assert_eq!(element_friction_coefficient(&total, 0.7, 20.0), 0.7);
        assert_eq!(
            element_friction_coefficient(&element, 0.7, 20.0),
            friction_coefficient(20.0, F0)
        );
    }

    /// Centre of pressure and free moment reproduce the moment of the element forces.
    #[test]
    fn contact_centre_of_pressure() {
        let mut rng = StdRng::seed_from_u64(3);
        let n = 10;
        let pos: Vec<f64> = (0..n)
            .flat_map(|_| {
                [
                    rng.gen_range(-0.2..0.2),
                    rng.gen_range(-0.1..0.1),
                    rng.gen_range(-0.01..0.0),
                ]
            })
            .collect();
        let forces: Vec<f64> = (0..n)
            .flat_map(|_| {
                [
                    rng.gen_range(-20.0..20.0),
                    rng.gen_range(-20.0..20.0),
                    rng.gen_range(0.0..50.0),
                ]
            })
            .collect();
        let points: Vec<usize> = (0..n).collect();
        let c = centre_of_pressure(&pos, &forces, &points).unwrap();
        let mut m = [0.0; 3];
        for &i in &points {
            let t = cross(
                [pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]],
                [forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]],
            );
            for k in 0..3 {
                m[k] += t[k];
            }
        }
        let mc = cross(c.point, c.force);
        for k in 0..3 {
            let free = if k == 2 { c.free_moment } else { 0.0 };
            assert!((mc[k] + free - m[k]).abs() < 1e-10);
        }
        assert_eq!(c.point[2], 0.0);
        // Pure vertical forces: COP is the load-weighted mean, no free moment.
        let f = [0.0, 0.0, 30.0, 0.0, 0.0, 10.0];
        let p = [0.0, 0.0, -0.01, 0.4, 0.2, -0.01];
        let c = centre_of_pressure(&p, &f, &[0, 1]).unwrap();
        assert!((c.point[0] - 0.1).abs() < 1e-12 && (c.point[1] - 0.05).abs() < 1e-12);
        assert!(c.free_moment.abs() < 1e-12);
        assert!(centre_of_pressure(&p, &[0.0; 6], &[0, 1]).is_none());
    }
}
