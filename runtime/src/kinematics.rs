//! Chain kinematics: where a link sits in its parent at `q`, and its world pose from its
//! parent's. Shared by the generic dynamics and the structured Jacobian.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use stance_model::{Link, Motion};

/// `q[dof]` (or any per-coordinate value) for a link; zero for a fixed link.
#[inline]
pub(crate) fn dof_value(link: &Link, values: &[f64]) -> f64 {
    link.dof.map_or(0.0, |d| values[d])
}

/// Parent-from-link rotation and the link origin in parent coordinates at `q`: the
/// link's fixed translation and rotation, then the rotation about (revolute) or the
/// translation along (prismatic) its axis by its coordinate.
#[inline]
pub(crate) fn link_placement(link: &Link, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
    let qi = dof_value(link, q);
    match link.motion {
        Motion::Revolute(axis) => {
            let turn = Rotation3::from_axis_angle(&Unit::new_normalize(axis), qi);
            (link.rotation * turn.matrix(), link.translation)
        }
        Motion::Prismatic(axis) => (link.rotation, link.translation + link.rotation * axis * qi),
        Motion::Fixed => (link.rotation, link.translation),
    }
}

/// World rotation and origin of a link placed at (`rel`, `origin`) ([`link_placement`])
/// in a parent whose world rotation and origin are `parent_rot`, `parent_pos`.
#[inline]
pub(crate) fn world_pose(
    parent_rot: &Matrix3<f64>,
    parent_pos: &Vector3<f64>,
    rel: &Matrix3<f64>,
    origin: &Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>) {
    (parent_rot * rel, parent_pos + parent_rot * origin)
}

/// Per contact group of `model`: the links from the root to its segment's link.
pub(crate) fn contact_chains(model: &stance_model::Model) -> Vec<Vec<usize>> {
    model
        .contacts
        .iter()
        .map(|g| {
            let mut chain: Vec<usize> = model.ancestors(model.segments[g.segment].link).collect();
            chain.reverse();
            chain
        })
        .collect()
}

/// World rotation and origin of every link of `chain` (root first) at `q`, into the first
/// `chain.len()` entries of `rot` and `pos`.
pub(crate) fn chain_poses(
    links: &[Link],
    chain: &[usize],
    q: &[f64],
    rot: &mut [Matrix3<f64>],
    pos: &mut [Vector3<f64>],
) {
    for (n, &l) in chain.iter().enumerate() {
        let (rel, origin) = link_placement(&links[l], q);
        let (r, p) = if n == 0 {
            (rel, origin)
        } else {
            world_pose(&rot[n - 1], &pos[n - 1], &rel, &origin)
        };
        rot[n] = r;
        pos[n] = p;
    }
}
