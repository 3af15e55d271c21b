//! Generic dynamics: Featherstone's algorithms run on the model description at run time.
//!
//! This is the reference against which generated code is tested, so it favours plain
//! 6 x 6 spatial algebra over speed. Spatial vectors follow Featherstone (2008, Rigid
//! Body Dynamics Algorithms): motion vectors are `[angular; linear]`, force vectors
//! `[moment; force]`, both in the coordinates of a link frame with moments about its
//! origin. The trait's force-first layout of wrenches and loads is converted only where
//! they enter or leave.
//!
//! A link with a massless subtree (zero articulated inertia along its axis) makes the
//! mass matrix singular; forward dynamics then returns non-finite accelerations.

use crate::dynamics::Dynamics;
use crate::kinematics::{dof_value, link_placement, world_pose};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use stance_model::{Model, Motion, Sizes};

type SVec = Vector6<f64>;
type SMat = Matrix6<f64>;

/// The equations of motion of a [`Model`], evaluated numerically on every call.
#[derive(Debug, Clone)]
pub struct GenericDynamics {
    model: Model,
    /// Per link: spatial inertia about the link origin, in link coordinates.
    inertia: Vec<SMat>,
    /// Per link: motion subspace (zero for a fixed link), constant in link coordinates.
    axis: Vec<SVec>,
}

/// Scratch for one thread; every per-link quantity is indexed like `model.links`.
#[derive(Debug, Clone)]
pub struct GenericWorkspace {
    /// Link-from-parent motion transforms.
    x_up: Vec<SMat>,
    /// World-from-link rotations.
    rot: Vec<Matrix3<f64>>,
    /// Link origins in world coordinates.
    pos: Vec<Vector3<f64>>,
    vel: Vec<SVec>,
    /// Velocity-product acceleration `v x (S qd)`.
    vel_product: Vec<SVec>,
    acc: Vec<SVec>,
    /// Joint forces (RNEA) or articulated bias forces (ABA).
    force: Vec<SVec>,
    external: Vec<SVec>,
    /// Articulated (ABA) or composite (CRBA) inertias.
    inertia: Vec<SMat>,
    /// ABA: `IA S`, `S^T IA S` and `tau - S^T pA` per link.
    u_vec: Vec<SVec>,
    d: Vec<f64>,
    u_scalar: Vec<f64>,
    /// Finite differences: the shifted coordinates or speeds, and the accelerations at
    /// the forward and the backward shift (n each), so that derivatives do not allocate.
    shifted: Vec<f64>,
    qdd_plus: Vec<f64>,
    qdd_minus: Vec<f64>,
}

/// Relative step in the coordinates of the central differences of [`GenericDynamics`]'s
/// `forward_dynamics_derivatives`: about the cube root of f64's epsilon, which balances
/// the truncation error (~ h^2) against the rounding error (~ eps / h), so that both are
/// near 1e-10 of the accelerations' scale.
pub const COORDINATE_STEP: f64 = 6e-6;

/// Relative step in the speeds. The accelerations are quadratic in the speeds, so that
/// a central difference has no truncation error there, and a large step leaves only a
/// small rounding error (~ 1e-13 of the accelerations' scale).
pub const SPEED_STEP: f64 = 1e-3;

impl GenericDynamics {
    pub fn new(model: Model) -> Self {
        let mut inertia = vec![SMat::zeros(); model.links.len()];
        for s in &model.segments {
            inertia[s.link] += rigid_body_inertia(s.mass, &s.com, &s.inertia);
        }
        let axis = model
            .links
            .iter()
            .map(|l| motion_subspace(l.motion))
            .collect();
        GenericDynamics {
            model,
            inertia,
            axis,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Link transforms and world poses for `q`.
    fn update_positions(&self, ws: &mut GenericWorkspace, q: &[f64]) {
        assert_eq!(q.len(), self.model.nq(), "q has the wrong length");
        for (i, link) in self.model.links.iter().enumerate() {
            let (parent_rot, origin) = link_placement(link, q);
            ws.x_up[i] = motion_transform(&parent_rot.transpose(), &origin);
            let (rot, pos) = match link.parent {
                Some(p) => world_pose(&ws.rot[p], &ws.pos[p], &parent_rot, &origin),
                None => (parent_rot, origin),
            };
            ws.rot[i] = rot;
            ws.pos[i] = pos;
        }
    }

    /// Link velocities for `u`; needs [`Self::update_positions`] first.
    fn update_velocities(&self, ws: &mut GenericWorkspace, u: &[f64]) {
        assert_eq!(u.len(), self.model.nq(), "u has the wrong length");
        for (i, link) in self.model.links.iter().enumerate() {
            let joint_vel = self.axis[i] * dof_value(link, u);
            let parent_vel = link.parent.map_or(SVec::zeros(), |p| ws.vel[p]);
            ws.vel[i] = ws.x_up[i] * parent_vel + joint_vel;
            ws.vel_product[i] = cross_motion(&ws.vel[i]) * joint_vel;
        }
    }

    /// Per-link external forces from the trait's per-segment wrenches.
    fn load_wrenches(&self, ws: &mut GenericWorkspace, wrenches: Option<&[f64]>) {
        ws.external.fill(SVec::zeros());
        let Some(w) = wrenches else { return };
        assert_eq!(
            w.len(),
            6 * self.model.segments.len(),
            "wrenches has the wrong length"
        );
        for (s, seg) in self.model.segments.iter().enumerate() {
            ws.external[seg.link] += force_from_trait(&w[6 * s..6 * s + 6]);
        }
    }

    /// Base acceleration that stands in for gravity, in ground coordinates.
    fn gravity_acc(&self) -> SVec {
        let g = self.model.gravity;
        SVec::new(0.0, 0.0, 0.0, -g.x, -g.y, -g.z)
    }

    /// Recursive Newton-Euler: joint forces into `ws.force` for accelerations `qdd`
    /// (zero if None); needs positions, velocities and external forces loaded.
    fn inverse_dynamics(&self, ws: &mut GenericWorkspace, qdd: Option<&[f64]>) {
        let links = &self.model.links;
        for (i, link) in links.iter().enumerate() {
            let joint_acc = qdd.map_or(0.0, |a| dof_value(link, a));
            let parent_acc = link.parent.map_or(self.gravity_acc(), |p| ws.acc[p]);
            ws.acc[i] = ws.x_up[i] * parent_acc + self.axis[i] * joint_acc + ws.vel_product[i];
            let momentum = self.inertia[i] * ws.vel[i];
            ws.force[i] =
                self.inertia[i] * ws.acc[i] + cross_force(&ws.vel[i]) * momentum - ws.external[i];
        }
        for i in (0..links.len()).rev() {
            if let Some(p) = links[i].parent {
                let to_parent = ws.x_up[i].transpose() * ws.force[i];
                ws.force[p] += to_parent;
            }
        }
    }

    /// The generalized force of every coordinate, `S^T f`, from `ws.force`.
    fn project_forces(&self, ws: &GenericWorkspace, out: &mut [f64]) {
        for (i, link) in self.model.links.iter().enumerate() {
            if let Some(d) = link.dof {
                out[d] = self.axis[i].dot(&ws.force[i]);
            }
        }
    }

    /// ABA passes 1 and 2: articulated inertias and bias forces, tip to root.
    fn articulate(&self, ws: &mut GenericWorkspace, tau: &[f64]) {
        let links = &self.model.links;
        for i in 0..links.len() {
            ws.inertia[i] = self.inertia[i];
            let momentum = self.inertia[i] * ws.vel[i];
            ws.force[i] = cross_force(&ws.vel[i]) * momentum - ws.external[i];
        }
        for i in (0..links.len()).rev() {
            let (ia, pa) = self.project_articulated(ws, i, tau);
            if let Some(p) = links[i].parent {
                let x = &ws.x_up[i];
                let ia_parent = x.transpose() * ia * x;
                let pa_parent = x.transpose() * pa;
                ws.inertia[p] += ia_parent;
                ws.force[p] += pa_parent;
            }
        }
    }

    /// The inertia and bias force that link `i`'s subtree passes across its joint.
    fn project_articulated(
        &self,
        ws: &mut GenericWorkspace,
        i: usize,
        tau: &[f64],
    ) -> (SMat, SVec) {
        let (ia, pa) = (ws.inertia[i], ws.force[i]);
        let Some(d) = self.model.links[i].dof else {
            return (ia, pa + ia * ws.vel_product[i]);
        };
        let s = &self.axis[i];
        let u = ia * s;
        let dd = s.dot(&u);
        let uu = tau[d] - s.dot(&pa);
        (ws.u_vec[i], ws.d[i], ws.u_scalar[i]) = (u, dd, uu);
        let ia = ia - u * u.transpose() / dd;
        (ia, pa + ia * ws.vel_product[i] + u * (uu / dd))
    }

    /// ABA pass 3: accelerations, root to tip.
    fn accelerate(&self, ws: &mut GenericWorkspace, qdd: &mut [f64]) {
        for (i, link) in self.model.links.iter().enumerate() {
            let parent_acc = link.parent.map_or(self.gravity_acc(), |p| ws.acc[p]);
            let mut a = ws.x_up[i] * parent_acc + ws.vel_product[i];
            if let Some(d) = link.dof {
                qdd[d] = (ws.u_scalar[i] - ws.u_vec[i].dot(&a)) / ws.d[i];
                a += self.axis[i] * qdd[d];
            }
            ws.acc[i] = a;
        }
    }

    /// CRBA composite inertias into `ws.inertia`, tip to root.
    fn composite_inertias(&self, ws: &mut GenericWorkspace) {
        ws.inertia.copy_from_slice(&self.inertia);
        for i in (0..self.model.links.len()).rev() {
            if let Some(p) = self.model.links[i].parent {
                let x = &ws.x_up[i];
                let ic_parent = x.transpose() * ws.inertia[i] * x;
                ws.inertia[p] += ic_parent;
            }
        }
    }

    /// Column `d` (= row, by symmetry) of the mass matrix: link `i`'s axis against
    /// its own and every ancestor's.
    fn mass_matrix_column(&self, ws: &GenericWorkspace, i: usize, d: usize, m: &mut [f64]) {
        let n = self.model.nq();
        let links = &self.model.links;
        let mut f = ws.inertia[i] * self.axis[i];
        m[d * n + d] = self.axis[i].dot(&f);
        let mut child = i;
        for j in self.model.ancestors(i).skip(1) {
            f = ws.x_up[child].transpose() * f;
            child = j;
            if let Some(dj) = links[j].dof {
                let h = self.axis[j].dot(&f);
                m[d * n + dj] = h;
                m[dj * n + d] = h;
            }
        }
    }

    fn world_point(
        &self,
        ws: &GenericWorkspace,
        link: usize,
        local: &Vector3<f64>,
    ) -> Vector3<f64> {
        ws.pos[link] + ws.rot[link] * local
    }
}

impl Dynamics for GenericDynamics {
    type Workspace = GenericWorkspace;

    fn sizes(&self) -> Sizes {
        self.model.sizes()
    }

    fn workspace(&self) -> GenericWorkspace {
        let n = self.model.links.len();
        GenericWorkspace {
            x_up: vec![SMat::identity(); n],
            rot: vec![Matrix3::identity(); n],
            pos: vec![Vector3::zeros(); n],
            vel: vec![SVec::zeros(); n],
            vel_product: vec![SVec::zeros(); n],
            acc: vec![SVec::zeros(); n],
            force: vec![SVec::zeros(); n],
            external: vec![SVec::zeros(); n],
            inertia: vec![SMat::zeros(); n],
            u_vec: vec![SVec::zeros(); n],
            d: vec![0.0; n],
            u_scalar: vec![0.0; n],
            shifted: vec![0.0; self.model.nq()],
            qdd_plus: vec![0.0; self.model.nq()],
            qdd_minus: vec![0.0; self.model.nq()],
        }
    }

    fn mass_matrix(&self, ws: &mut GenericWorkspace, q: &[f64], m: &mut [f64]) {
        let n = self.model.nq();
        assert_eq!(m.len(), n * n, "mass matrix has the wrong length");
        self.update_positions(ws, q);
        self.composite_inertias(ws);
        m.fill(0.0);
        for (i, link) in self.model.links.iter().enumerate() {
            if let Some(d) = link.dof {
                self.mass_matrix_column(ws, i, d, m);
            }
        }
    }

    fn bias(&self, ws: &mut GenericWorkspace, q: &[f64], u: &[f64], bias: &mut [f64]) {
        assert_eq!(bias.len(), self.model.nq(), "bias has the wrong length");
        self.update_positions(ws, q);
        self.update_velocities(ws, u);
        self.load_wrenches(ws, None);
        self.inverse_dynamics(ws, None);
        self.project_forces(ws, bias);
    }

    fn forward_dynamics(
        &self,
        ws: &mut GenericWorkspace,
        q: &[f64],
        u: &[f64],
        tau: &[f64],
        wrenches: &[f64],
        qdd: &mut [f64],
    ) {
        let n = self.model.nq();
        assert_eq!(tau.len(), n, "tau has the wrong length");
        assert_eq!(qdd.len(), n, "qdd has the wrong length");
        self.update_positions(ws, q);
        self.update_velocities(ws, u);
        self.load_wrenches(ws, Some(wrenches));
        self.articulate(ws, tau);
        self.accelerate(ws, qdd);
    }

    /// Central finite differences of [`Dynamics::forward_dynamics`] (the oracle that the
    /// generated derivatives are tested against): coordinate j is shifted by
    /// `h_j = COORDINATE_STEP * max(1, |q_j|)`, speed j by `SPEED_STEP * max(1, |u_j|)`,
    /// each rounded so that `x_j + h_j` is exact. 4 n + 1 forward-dynamics calls.
    fn forward_dynamics_derivatives(
        &self,
        ws: &mut GenericWorkspace,
        q: &[f64],
        u: &[f64],
        tau: &[f64],
        wrenches: &[f64],
        qdd: &mut [f64],
        dqdd_dq: &mut [f64],
        dqdd_du: &mut [f64],
    ) {
        let n = self.model.nq();
        assert_eq!(q.len(), n, "q has the wrong length");
        assert_eq!(u.len(), n, "u has the wrong length");
        assert_eq!(dqdd_dq.len(), n * n, "dqdd_dq has the wrong length");
        assert_eq!(dqdd_du.len(), n * n, "dqdd_du has the wrong length");
        self.forward_dynamics(ws, q, u, tau, wrenches, qdd);
        // Taken out of the workspace (no allocation) so that the forward dynamics can
        // borrow it while they are read.
        let mut x = std::mem::take(&mut ws.shifted);
        let mut plus = std::mem::take(&mut ws.qdd_plus);
        let mut minus = std::mem::take(&mut ws.qdd_minus);
        for (speeds, out) in [(false, &mut *dqdd_dq), (true, &mut *dqdd_du)] {
            x.copy_from_slice(if speeds { u } else { q });
            let step = if speeds { SPEED_STEP } else { COORDINATE_STEP };
            for j in 0..n {
                let x0 = x[j];
                let h = (x0 + step * x0.abs().max(1.0)) - x0;
                for (shift, acc) in [(h, &mut plus), (-h, &mut minus)] {
                    x[j] = x0 + shift;
                    let (qq, uu) = if speeds { (q, &x[..]) } else { (&x[..], u) };
                    self.forward_dynamics(ws, qq, uu, tau, wrenches, acc);
                }
                x[j] = x0;
                for i in 0..n {
                    out[i * n + j] = (plus[i] - minus[i]) / (2.0 * h);
                }
            }
        }
        (ws.shifted, ws.qdd_plus, ws.qdd_minus) = (x, plus, minus);
    }

    fn reaction_loads(
        &self,
        ws: &mut GenericWorkspace,
        q: &[f64],
        u: &[f64],
        qdd: &[f64],
        wrenches: &[f64],
        loads: &mut [f64],
    ) {
        let segments = &self.model.segments;
        assert_eq!(qdd.len(), self.model.nq(), "qdd has the wrong length");
        assert_eq!(
            loads.len(),
            6 * segments.len(),
            "loads has the wrong length"
        );
        self.update_positions(ws, q);
        self.update_velocities(ws, u);
        self.load_wrenches(ws, Some(wrenches));
        self.inverse_dynamics(ws, Some(qdd));
        for (s, seg) in segments.iter().enumerate() {
            force_to_trait(&ws.force[seg.link], &mut loads[6 * s..6 * s + 6]);
        }
    }

    fn segment_poses(&self, ws: &mut GenericWorkspace, q: &[f64], poses: &mut [f64]) {
        let segments = &self.model.segments;
        assert_eq!(
            poses.len(),
            12 * segments.len(),
            "poses has the wrong length"
        );
        self.update_positions(ws, q);
        for (s, seg) in segments.iter().enumerate() {
            let out = &mut poses[12 * s..12 * s + 12];
            let rot = &ws.rot[seg.link];
            for r in 0..3 {
                for c in 0..3 {
                    out[3 * r + c] = rot[(r, c)];
                }
            }
            out[9..12].copy_from_slice(ws.pos[seg.link].as_slice());
        }
    }

    fn contact_points(
        &self,
        ws: &mut GenericWorkspace,
        q: &[f64],
        u: &[f64],
        pos: &mut [f64],
        vel: &mut [f64],
    ) {
        let points = &self.model.contact_points;
        assert_eq!(pos.len(), 3 * points.len(), "pos has the wrong length");
        assert_eq!(vel.len(), 3 * points.len(), "vel has the wrong length");
        self.update_positions(ws, q);
        self.update_velocities(ws, u);
        for (c, point) in points.iter().enumerate() {
            let link = self.model.segments[point.segment].link;
            let v = &ws.vel[link];
            let omega: Vector3<f64> = v.fixed_rows::<3>(0).into();
            let origin_vel: Vector3<f64> = v.fixed_rows::<3>(3).into();
            let local_vel = origin_vel + omega.cross(&point.position);
            let world = self.world_point(ws, link, &point.position);
            pos[3 * c..3 * c + 3].copy_from_slice(world.as_slice());
            vel[3 * c..3 * c + 3].copy_from_slice((ws.rot[link] * local_vel).as_slice());
        }
    }

    fn energy(&self, ws: &mut GenericWorkspace, q: &[f64], u: &[f64]) -> (f64, f64) {
        self.update_positions(ws, q);
        self.update_velocities(ws, u);
        let kinetic: f64 = (0..self.model.links.len())
            .map(|i| 0.5 * ws.vel[i].dot(&(self.inertia[i] * ws.vel[i])))
            .sum();
        let potential: f64 = self
            .model
            .segments
            .iter()
            .map(|s| {
                -s.mass
                    * self
                        .model
                        .gravity
                        .dot(&self.world_point(ws, s.link, &s.com))
            })
            .sum();
        (kinetic, potential)
    }
}

fn motion_subspace(motion: Motion) -> SVec {
    match motion {
        Motion::Revolute(a) => SVec::new(a.x, a.y, a.z, 0.0, 0.0, 0.0),
        Motion::Prismatic(a) => SVec::new(0.0, 0.0, 0.0, a.x, a.y, a.z),
        Motion::Fixed => SVec::zeros(),
    }
}

/// Motion transform from frame A to frame B: `rot` is B-from-A, `origin` is B's origin
/// in A coordinates. Its transpose carries force vectors from B back to A.
fn motion_transform(rot: &Matrix3<f64>, origin: &Vector3<f64>) -> SMat {
    let mut x = SMat::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(rot);
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(rot);
    x.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(-rot * origin.cross_matrix()));
    x
}

/// The spatial cross product `v x` acting on motion vectors.
fn cross_motion(v: &SVec) -> SMat {
    let w = Vector3::new(v[0], v[1], v[2]).cross_matrix();
    let l = Vector3::new(v[3], v[4], v[5]).cross_matrix();
    let mut x = SMat::zeros();
    x.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
    x.fixed_view_mut::<3, 3>(3, 3).copy_from(&w);
    x.fixed_view_mut::<3, 3>(3, 0).copy_from(&l);
    x
}

/// The spatial cross product `v x*` acting on force vectors.
fn cross_force(v: &SVec) -> SMat {
    -cross_motion(v).transpose()
}

/// Spatial inertia about the frame origin of a body with COM `com` and `inertia` about it.
fn rigid_body_inertia(mass: f64, com: &Vector3<f64>, inertia: &Matrix3<f64>) -> SMat {
    let c = com.cross_matrix();
    let mut x = SMat::zeros();
    x.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(inertia + mass * c * c.transpose()));
    x.fixed_view_mut::<3, 3>(0, 3).copy_from(&(mass * c));
    x.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(mass * c.transpose()));
    x.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(mass * Matrix3::identity()));
    x
}

/// A trait wrench (force, then moment) as a spatial force (moment, then force).
fn force_from_trait(w: &[f64]) -> SVec {
    SVec::new(w[3], w[4], w[5], w[0], w[1], w[2])
}

/// A spatial force written in the trait's layout (force, then moment).
fn force_to_trait(f: &SVec, out: &mut [f64]) {
    out[..3].copy_from_slice(&[f[3], f[4], f[5]]);
    out[3..].copy_from_slice(&[f[0], f[1], f[2]]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn random_ish(k: usize) -> f64 {
        ((k as f64 + 1.0) * 1.618_033_988_7).fract() * 2.0 - 1.0
    }

    fn test_vector(seed: usize) -> SVec {
        SVec::from_fn(|i, _| random_ish(seed * 6 + i))
    }

    #[test]
    fn force_transform_is_the_dual_of_the_motion_transform() {
        let rot = Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
        let x = motion_transform(&rot, &Vector3::new(0.2, -0.5, 0.9));
        let (v, f) = (test_vector(1), test_vector(2));
        // Power is frame invariant: (X v) . (X^-T f) = v . f.
        let f_b = x.try_inverse().unwrap().transpose() * f;
        assert!(((x * v).dot(&f_b) - v.dot(&f)).abs() < 1e-12);
    }

    #[test]
    fn cross_force_is_minus_transpose_so_power_of_gyroscopic_term_vanishes() {
        let v = test_vector(3);
        let inertia = rigid_body_inertia(
            2.0,
            &Vector3::new(0.1, 0.2, -0.3),
            &Matrix3::from_diagonal(&Vector3::new(0.3, 0.4, 0.5)),
        );
        assert!(v.dot(&(cross_force(&v) * inertia * v)).abs() < 1e-12);
    }

    #[test]
    fn rigid_body_inertia_gives_kinetic_energy_of_moving_com() {
        let (m, c) = (3.0, Vector3::new(0.1, -0.2, 0.4));
        let ic = Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.4, 0.03, 0.02, 0.03, 0.5);
        let v = test_vector(4);
        let omega = Vector3::new(v[0], v[1], v[2]);
        let v_com = Vector3::new(v[3], v[4], v[5]) + omega.cross(&c);
        let expected = 0.5 * (m * v_com.norm_squared() + omega.dot(&(ic * omega)));
        let got = 0.5 * v.dot(&(rigid_body_inertia(m, &c, &ic) * v));
        assert!((got - expected).abs() < 1e-12);
    }
}
