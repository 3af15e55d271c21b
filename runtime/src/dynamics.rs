//! The [`Dynamics`] trait: one interface for generated and generic equations of motion.
//!
//! Conventions shared by every implementation (n = nq, s = nsegment, c = ncontact):
//! - `q`, `u`, `tau`, `qdd`: length n, in the model's coordinate order; SI units
//!   (rad, m, rad/s, m/s, N m or N).
//! - Equations of motion: `M(q) qdd + bias(q, u) = tau + Q_ext(q, wrenches)`, where
//!   `bias` holds Coriolis, centrifugal and gravity terms.
//! - `wrenches`: length 6 s. Per segment, an external force (3) and a moment about the
//!   segment's origin (3), both in the segment's own frame.
//! - `loads` (reaction): length 6 s. Per segment, the force (3) then moment (3) that its
//!   joint transmits from the parent onto it, in the segment's frame at the joint centre
//!   (the segment origin). It includes the components that the joint's own coordinates
//!   carry (e.g. the knee's extension moment).
//! - `poses`: length 12 s. Per segment, the world-from-segment rotation (row-major 9)
//!   then the origin's world position (3).
//! - contact point `pos`, `vel`: length 3 c, world frame.

use stance_model::Sizes;

/// Force (3) then moment (3) per segment.
pub type Loads = [f64];

/// Equations of motion of one model. `&self` is never mutated; scratch lives in the
/// workspace so that one model serves every thread.
pub trait Dynamics: Send + Sync {
    /// Preallocated scratch for one thread.
    type Workspace: Send;

    fn sizes(&self) -> Sizes;
    fn workspace(&self) -> Self::Workspace;

    /// `m`: n x n, row-major, symmetric.
    fn mass_matrix(&self, ws: &mut Self::Workspace, q: &[f64], m: &mut [f64]);
    /// `bias`: n. Coriolis, centrifugal and gravity generalized forces.
    fn bias(&self, ws: &mut Self::Workspace, q: &[f64], u: &[f64], bias: &mut [f64]);
    /// `qdd`: n. Accelerations under generalized forces `tau` and segment `wrenches`.
    fn forward_dynamics(
        &self,
        ws: &mut Self::Workspace,
        q: &[f64],
        u: &[f64],
        tau: &[f64],
        wrenches: &[f64],
        qdd: &mut [f64],
    );
    /// `loads`: 6 s. Joint reaction loads for a motion with accelerations `qdd`.
    fn reaction_loads(
        &self,
        ws: &mut Self::Workspace,
        q: &[f64],
        u: &[f64],
        qdd: &[f64],
        wrenches: &[f64],
        loads: &mut [f64],
    );
    /// `poses`: 12 s.
    fn segment_poses(&self, ws: &mut Self::Workspace, q: &[f64], poses: &mut [f64]);
    /// `pos`, `vel`: 3 c. World position and velocity of every contact point.
    fn contact_points(
        &self,
        ws: &mut Self::Workspace,
        q: &[f64],
        u: &[f64],
        pos: &mut [f64],
        vel: &mut [f64],
    );
    /// [`Dynamics::contact_points`] and [`Dynamics::segment_poses`] of one state in one
    /// call (generated code shares their common terms).
    fn contact_kinematics(
        &self,
        ws: &mut Self::Workspace,
        q: &[f64],
        u: &[f64],
        pos: &mut [f64],
        vel: &mut [f64],
        poses: &mut [f64],
    ) {
        self.contact_points(ws, q, u, pos, vel);
        self.segment_poses(ws, q, poses);
    }
    /// (kinetic, potential) energy in J; potential is zero at z = 0 for the model's gravity.
    fn energy(&self, ws: &mut Self::Workspace, q: &[f64], u: &[f64]) -> (f64, f64);
}

pub use stance_model::AxisKind;

/// One row of a generated model's info table: what a state index means.
#[derive(Debug, Clone, Copy)]
pub struct CoordinateInfo {
    pub index: usize,
    pub name: &'static str,
    /// The joint the axis belongs to.
    pub joint: &'static str,
    /// Position of the axis within its joint.
    pub axis_index: usize,
    pub kind: AxisKind,
    /// Unit axis in the link frame.
    pub axis: [f64; 3],
    /// What a positive value means.
    pub positive: &'static str,
}
