//! Recursive Newton-Euler and composite-rigid-body formulation over the kinematic tree,
//! in 3-vectors and link-local frames, generic over the scalar so that one text serves
//! symbolic generation ([`Expr`]) and direct numeric checks (`f64`).

use crate::expr::{Expr, Input};
use nalgebra::Vector3;
use stance_model::{Model, Motion, SegmentKind};
use std::ops::{Add, Div, Mul, Neg, Sub};

/// What the formulation needs of a number.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn c(v: f64) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
}

impl Scalar for f64 {
    fn c(v: f64) -> f64 {
        v
    }
    fn sin(self) -> f64 {
        f64::sin(self)
    }
    fn cos(self) -> f64 {
        f64::cos(self)
    }
}

impl Scalar for Expr {
    fn c(v: f64) -> Expr {
        Expr::constant(v)
    }
    fn sin(self) -> Expr {
        Expr::sin(self)
    }
    fn cos(self) -> Expr {
        Expr::cos(self)
    }
}

pub type V3<S> = [S; 3];
/// Row-major 3x3.
pub type M3<S> = [[S; 3]; 3];

fn zero<S: Scalar>() -> V3<S> {
    [S::c(0.0); 3]
}
fn add<S: Scalar>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub<S: Scalar>(a: V3<S>, b: V3<S>) -> V3<S> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale<S: Scalar>(k: S, a: V3<S>) -> V3<S> {
    [k * a[0], k * a[1], k * a[2]]
}
fn dot<S: Scalar>(a: V3<S>, b: V3<S>) -> S {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross<S: Scalar>(a: V3<S>, b: V3<S>) -> V3<S> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn mv<S: Scalar>(m: &M3<S>, v: V3<S>) -> V3<S> {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}
/// m^T v
fn mtv<S: Scalar>(m: &M3<S>, v: V3<S>) -> V3<S> {
    let col = |j: usize| [m[0][j], m[1][j], m[2][j]];
    [dot(col(0), v), dot(col(1), v), dot(col(2), v)]
}
fn mm<S: Scalar>(a: &M3<S>, b: &M3<S>) -> M3<S> {
    let col = |j: usize| [b[0][j], b[1][j], b[2][j]];
    std::array::from_fn(|i| std::array::from_fn(|j| dot(a[i], col(j))))
}
fn constant_m3<S: Scalar>(m: &nalgebra::Matrix3<f64>) -> M3<S> {
    std::array::from_fn(|i| std::array::from_fn(|j| S::c(m[(i, j)])))
}
fn constant_v3<S: Scalar>(v: &Vector3<f64>) -> V3<S> {
    [S::c(v[0]), S::c(v[1]), S::c(v[2])]
}

/// Symmetric 3x3 stored as xx, yy, zz, xy, xz, yz.
pub type Sym3<S> = [S; 6];

fn sym_mv<S: Scalar>(s: &Sym3<S>, v: V3<S>) -> V3<S> {
    [
        s[0] * v[0] + s[3] * v[1] + s[4] * v[2],
        s[3] * v[0] + s[1] * v[1] + s[5] * v[2],
        s[4] * v[0] + s[5] * v[1] + s[2] * v[2],
    ]
}
fn sym_full<S: Scalar>(s: &Sym3<S>) -> M3<S> {
    [[s[0], s[3], s[4]], [s[3], s[1], s[5]], [s[4], s[5], s[2]]]
}
/// R S R^T, computing only the upper triangle.
fn sym_rotate<S: Scalar>(r: &M3<S>, s: &Sym3<S>) -> Sym3<S> {
    let a = mm(r, &sym_full(s));
    let e = |i: usize, j: usize| dot(a[i], r[j]);
    [e(0, 0), e(1, 1), e(2, 2), e(0, 1), e(0, 2), e(1, 2)]
}
/// -[a]x[b]x - [b]x[a]x, symmetric: (a.b) 2 I - a b^T - b a^T ... written out.
fn sym_cross_pair<S: Scalar>(a: V3<S>, b: V3<S>) -> Sym3<S> {
    let ab = dot(a, b);
    let two = S::c(2.0);
    [
        two * (ab - a[0] * b[0]),
        two * (ab - a[1] * b[1]),
        two * (ab - a[2] * b[2]),
        -(a[0] * b[1] + a[1] * b[0]),
        -(a[0] * b[2] + a[2] * b[0]),
        -(a[1] * b[2] + a[2] * b[1]),
    ]
}
/// -m [p]x[p]x = m (|p|^2 I - p p^T)
fn sym_point<S: Scalar>(m: S, p: V3<S>) -> Sym3<S> {
    let pp = dot(p, p);
    [
        m * (pp - p[0] * p[0]),
        m * (pp - p[1] * p[1]),
        m * (pp - p[2] * p[2]),
        -(m * (p[0] * p[1])),
        -(m * (p[0] * p[2])),
        -(m * (p[1] * p[2])),
    ]
}
fn sym_add<S: Scalar>(a: &Sym3<S>, b: &Sym3<S>) -> Sym3<S> {
    std::array::from_fn(|k| a[k] + b[k])
}

/// The model's numbers as scalars: literals (folded) or parameter inputs.
pub struct Values<S> {
    /// Per link, translation from its parent link (the joint origin on a joint's first link).
    pub translation: Vec<V3<S>>,
    pub mass: Vec<S>,
    pub com: Vec<V3<S>>,
    pub inertia: Vec<Sym3<S>>,
    pub contact: Vec<V3<S>>,
}

impl<S: Scalar> Values<S> {
    /// Every number a literal.
    pub fn folded(model: &Model) -> Values<S> {
        Values {
            translation: model
                .links
                .iter()
                .map(|l| constant_v3(&l.translation))
                .collect(),
            mass: model.segments.iter().map(|s| S::c(s.mass)).collect(),
            com: model.segments.iter().map(|s| constant_v3(&s.com)).collect(),
            inertia: model
                .segments
                .iter()
                .map(|s| {
                    let i = &s.inertia;
                    [
                        i[(0, 0)],
                        i[(1, 1)],
                        i[(2, 2)],
                        i[(0, 1)],
                        i[(0, 2)],
                        i[(1, 2)],
                    ]
                    .map(S::c)
                })
                .collect(),
            contact: model
                .contact_points
                .iter()
                .map(|c| constant_v3(&c.position))
                .collect(),
        }
    }
}

impl Values<Expr> {
    /// Masses, COMs, inertias, joint origins and contact points read from `p` at run
    /// time, in the layout of [`Model::parameters`]. Structural zeros stay literal: a
    /// wobbling mass has no COM offset or inertia, and a segment massless in this model
    /// stays massless.
    pub fn parametric(model: &Model) -> Values<Expr> {
        let (seg, joint, contact) = model.parameter_offsets();
        let p = |k: usize| Expr::input(Input::Param(k as u32));
        let mut v = Values::<Expr>::folded(model);
        for (s, segment) in model.segments.iter().enumerate() {
            let base = seg + 10 * s;
            if segment.mass == 0.0 {
                continue;
            }
            v.mass[s] = p(base);
            if segment.kind == SegmentKind::Skeletal {
                v.com[s] = std::array::from_fn(|k| p(base + 1 + k));
                v.inertia[s] = std::array::from_fn(|k| p(base + 4 + k));
            }
        }
        for (j, jt) in model.joints.iter().enumerate() {
            v.translation[jt.links[0]] = std::array::from_fn(|k| p(joint + 3 * j + k));
        }
        for c in 0..model.contact_points.len() {
            v.contact[c] = std::array::from_fn(|k| p(contact + 3 * c + k));
        }
        v
    }
}

/// Parent-from-link rotation and translation of every link at `q`.
pub struct Transforms<S> {
    pub rotation: Vec<M3<S>>,
    pub translation: Vec<V3<S>>,
}

fn axis_rotation<S: Scalar>(axis: &Vector3<f64>, angle: S) -> M3<S> {
    let (s, c) = (angle.sin(), angle.cos());
    let (o, l) = (S::c(0.0), S::c(1.0));
    // Elementary rotations written out, so that their 0/1 entries fold exactly.
    for (k, sign) in [
        (0, 1.0),
        (1, 1.0),
        (2, 1.0),
        (0, -1.0),
        (1, -1.0),
        (2, -1.0),
    ] {
        let mut e = Vector3::zeros();
        e[k] = sign;
        if (axis - e).norm() < 1e-15 {
            let s = if sign > 0.0 { s } else { -s };
            return match k {
                0 => [[l, o, o], [o, c, -s], [o, s, c]],
                1 => [[c, o, s], [o, l, o], [-s, o, c]],
                _ => [[c, -s, o], [s, c, o], [o, o, l]],
            };
        }
    }
    let a = constant_v3::<S>(axis);
    let t = l - c;
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let sk = match (i, j) {
                (0, 1) => -a[2] * s,
                (0, 2) => a[1] * s,
                (1, 0) => a[2] * s,
                (1, 2) => -a[0] * s,
                (2, 0) => -a[1] * s,
                (2, 1) => a[0] * s,
                _ => o,
            };
            let diag = if i == j { c } else { o };
            diag + sk + t * (a[i] * a[j])
        })
    })
}

pub fn transforms<S: Scalar>(model: &Model, vals: &Values<S>, q: &[S]) -> Transforms<S> {
    let mut rotation = vec![];
    let mut translation = vec![];
    for (i, link) in model.links.iter().enumerate() {
        let e = constant_m3::<S>(&link.rotation);
        let t = vals.translation[i];
        let (r, p) = match link.motion {
            Motion::Revolute(a) => (mm(&e, &axis_rotation(&a, q[link.dof.expect("dof")])), t),
            Motion::Prismatic(a) => (
                e,
                add(t, scale(q[link.dof.expect("dof")], mv(&e, constant_v3(&a)))),
            ),
            Motion::Fixed => (e, t),
        };
        rotation.push(r);
        translation.push(p);
    }
    Transforms {
        rotation,
        translation,
    }
}

/// World-from-link rotation and world origin of every link.
pub fn world_poses<S: Scalar>(model: &Model, tf: &Transforms<S>) -> Vec<(M3<S>, V3<S>)> {
    let mut out: Vec<(M3<S>, V3<S>)> = Vec::with_capacity(model.links.len());
    for (i, link) in model.links.iter().enumerate() {
        let pose = match link.parent {
            None => (tf.rotation[i], tf.translation[i]),
            Some(p) => {
                let (rp, op) = out[p];
                (
                    mm(&rp, &tf.rotation[i]),
                    add(op, mv(&rp, tf.translation[i])),
                )
            }
        };
        out.push(pose);
    }
    out
}

/// Angular velocity and origin velocity of every link, in the link's own frame.
pub fn velocities<S: Scalar>(model: &Model, tf: &Transforms<S>, u: &[S]) -> Vec<(V3<S>, V3<S>)> {
    let mut out: Vec<(V3<S>, V3<S>)> = Vec::with_capacity(model.links.len());
    for (i, link) in model.links.iter().enumerate() {
        let (wp, vp) = link.parent.map(|p| out[p]).unwrap_or((zero(), zero()));
        let r = &tf.rotation[i];
        let mut w = mtv(r, wp);
        let mut v = mtv(r, add(vp, cross(wp, tf.translation[i])));
        match link.motion {
            Motion::Revolute(a) => w = add(w, scale(u[link.dof.expect("dof")], constant_v3(&a))),
            Motion::Prismatic(a) => v = add(v, scale(u[link.dof.expect("dof")], constant_v3(&a))),
            Motion::Fixed => {}
        }
        out.push((w, v));
    }
    out
}

fn dof_component<S: Scalar>(motion: Motion, f: V3<S>, n: V3<S>) -> S {
    match motion {
        Motion::Revolute(a) => dot(constant_v3(&a), n),
        Motion::Prismatic(a) => dot(constant_v3(&a), f),
        Motion::Fixed => S::c(0.0),
    }
}

/// Results of inverse dynamics: generalized forces and the load (force, moment about
/// the link origin, link frame) transmitted into every link from its parent.
pub struct InverseDynamics<S> {
    pub tau: Vec<S>,
    pub link_loads: Vec<(V3<S>, V3<S>)>,
}

/// Recursive Newton-Euler: the generalized forces that produce `qdd` (zero if None)
/// under gravity and the segment `wrenches` (6 per segment, segment frame).
pub fn inverse_dynamics<S: Scalar>(
    model: &Model,
    vals: &Values<S>,
    tf: &Transforms<S>,
    u: &[S],
    qdd: Option<&[S]>,
    wrenches: Option<&[S]>,
) -> InverseDynamics<S> {
    let n = model.links.len();
    let g = constant_v3::<S>(&model.gravity);
    // (angular velocity, angular acceleration, origin acceleration), link frame.
    let mut acc: Vec<(V3<S>, V3<S>, V3<S>)> = Vec::with_capacity(n);
    let mut loads: Vec<(V3<S>, V3<S>)> = Vec::with_capacity(n);
    for (i, link) in model.links.iter().enumerate() {
        // Gravity enters as an upward acceleration of the ground.
        let (wp, alp, ap) =
            link.parent
                .map(|p| acc[p])
                .unwrap_or((zero(), zero(), scale(S::c(-1.0), g)));
        let (r, p) = (&tf.rotation[i], tf.translation[i]);
        let mut w = mtv(r, wp);
        let mut al = mtv(r, alp);
        let mut a = mtv(r, add(add(ap, cross(alp, p)), cross(wp, cross(wp, p))));
        let qdd_here = link.dof.and_then(|d| qdd.map(|k| k[d]));
        match link.motion {
            Motion::Revolute(ax) => {
                let e = constant_v3(&ax);
                let ud = u[link.dof.expect("dof")];
                al = add(al, cross(w, scale(ud, e)));
                if let Some(qdd) = qdd_here {
                    al = add(al, scale(qdd, e));
                }
                w = add(w, scale(ud, e));
            }
            Motion::Prismatic(ax) => {
                let e = constant_v3(&ax);
                let ud = u[link.dof.expect("dof")];
                a = add(a, scale(S::c(2.0), cross(w, scale(ud, e))));
                if let Some(qdd) = qdd_here {
                    a = add(a, scale(qdd, e));
                }
            }
            Motion::Fixed => {}
        }
        acc.push((w, al, a));
        loads.push(body_load(model, vals, i, (w, al, a), wrenches));
    }
    let mut tau = vec![S::c(0.0); model.nq()];
    for i in (0..n).rev() {
        let link = &model.links[i];
        let (f, m) = loads[i];
        if let Some(d) = link.dof {
            tau[d] = dof_component(link.motion, f, m);
        }
        if let Some(p) = link.parent {
            let rf = mv(&tf.rotation[i], f);
            let rm = add(mv(&tf.rotation[i], m), cross(tf.translation[i], rf));
            loads[p] = (add(loads[p].0, rf), add(loads[p].1, rm));
        }
    }
    InverseDynamics {
        tau,
        link_loads: loads,
    }
}

/// Inertial force and moment (about the origin) of a link's own segment, less its
/// external wrench.
fn body_load<S: Scalar>(
    model: &Model,
    vals: &Values<S>,
    link: usize,
    (w, al, a): (V3<S>, V3<S>, V3<S>),
    wrenches: Option<&[S]>,
) -> (V3<S>, V3<S>) {
    let Some(s) = model.links[link].segment else {
        return (zero(), zero());
    };
    let (m, c, inertia) = (vals.mass[s], vals.com[s], &vals.inertia[s]);
    let ac = add(add(a, cross(al, c)), cross(w, cross(w, c)));
    let f = scale(m, ac);
    let iw = sym_mv(inertia, w);
    let mut n = add(add(sym_mv(inertia, al), cross(w, iw)), cross(c, f));
    let mut f = f;
    if let Some(wr) = wrenches {
        let k = 6 * s;
        f = sub(f, [wr[k], wr[k + 1], wr[k + 2]]);
        n = sub(n, [wr[k + 3], wr[k + 4], wr[k + 5]]);
    }
    (f, n)
}

/// Composite-rigid-body mass matrix, row-major n x n (both triangles filled).
pub fn mass_matrix<S: Scalar>(model: &Model, vals: &Values<S>, tf: &Transforms<S>) -> Vec<S> {
    let nq = model.nq();
    let nl = model.links.len();
    // (mass, first moment m c, inertia about the link origin), link frame.
    let mut comp: Vec<(S, V3<S>, Sym3<S>)> = (0..nl)
        .map(|i| match model.links[i].segment {
            None => (S::c(0.0), zero(), [S::c(0.0); 6]),
            Some(s) => {
                let (m, c) = (vals.mass[s], vals.com[s]);
                (m, scale(m, c), sym_add(&vals.inertia[s], &sym_point(m, c)))
            }
        })
        .collect();
    for i in (0..nl).rev() {
        let Some(p) = model.links[i].parent else {
            continue;
        };
        let (r, t) = (&tf.rotation[i], tf.translation[i]);
        let (m, h, io) = comp[i];
        let rh = mv(r, h);
        let shifted = sym_add(
            &sym_add(&sym_rotate(r, &io), &sym_cross_pair(t, rh)),
            &sym_point(m, t),
        );
        let (pm, ph, pio) = comp[p];
        comp[p] = (
            pm + m,
            add(ph, add(rh, scale(m, t))),
            sym_add(&pio, &shifted),
        );
    }
    let mut out = vec![S::c(0.0); nq * nq];
    for (i, link) in model.links.iter().enumerate() {
        let Some(di) = link.dof else { continue };
        let (m, h, io) = comp[i];
        let (mut f, mut n) = match link.motion {
            Motion::Revolute(a) => (cross(constant_v3(&a), h), sym_mv(&io, constant_v3(&a))),
            Motion::Prismatic(a) => (scale(m, constant_v3(&a)), cross(h, constant_v3(&a))),
            Motion::Fixed => unreachable!("a link with a dof moves"),
        };
        out[di * nq + di] = dof_component(link.motion, f, n);
        let mut j = i;
        while let Some(p) = model.links[j].parent {
            f = mv(&tf.rotation[j], f);
            n = add(mv(&tf.rotation[j], n), cross(tf.translation[j], f));
            j = p;
            if let Some(dj) = model.links[j].dof {
                let v = dof_component(model.links[j].motion, f, n);
                out[dj * nq + di] = v;
                out[di * nq + dj] = v;
            }
        }
    }
    out
}

/// Factorises M = L^T D L in place using the tree sparsity of M (Featherstone's LTDL):
/// `parents[k] < k` is the parent coordinate of coordinate k. Afterwards the strict
/// lower triangle of `m` holds L (unit diagonal implied) on the tree's nonzeros; returns
/// D^-1.
pub fn ltdl_factor<S: Scalar>(m: &mut [S], parents: &[Option<usize>]) -> Vec<S> {
    let n = parents.len();
    let mut inv_d = vec![S::c(0.0); n];
    for k in (0..n).rev() {
        inv_d[k] = S::c(1.0) / m[k * n + k];
        let mut i = parents[k];
        while let Some(ii) = i {
            let a = m[k * n + ii] * inv_d[k];
            let mut j = Some(ii);
            while let Some(jj) = j {
                m[ii * n + jj] = m[ii * n + jj] - a * m[k * n + jj];
                j = parents[jj];
            }
            m[k * n + ii] = a;
            i = parents[ii];
        }
    }
    inv_d
}

/// Solves L^T D L x = b in place with the factors of [`ltdl_factor`]: back-substitute
/// L^T, scale by D^-1, forward-substitute L.
pub fn ltdl_solve<S: Scalar>(l: &[S], inv_d: &[S], parents: &[Option<usize>], b: &mut [S]) {
    let n = parents.len();
    for k in (0..n).rev() {
        let mut i = parents[k];
        while let Some(ii) = i {
            b[ii] = b[ii] - l[k * n + ii] * b[k];
            i = parents[ii];
        }
    }
    for k in 0..n {
        b[k] = b[k] * inv_d[k];
    }
    for k in 0..n {
        let mut i = parents[k];
        while let Some(ii) = i {
            b[k] = b[k] - l[k * n + ii] * b[ii];
            i = parents[ii];
        }
    }
}

/// Solves M x = b in place using the tree sparsity of M: [`ltdl_factor`] then
/// [`ltdl_solve`].
pub fn solve_ltdl<S: Scalar>(m: &mut [S], parents: &[Option<usize>], b: &mut [S]) {
    let inv_d = ltdl_factor(m, parents);
    ltdl_solve(m, &inv_d, parents, b);
}

/// Accelerations from generalized forces and segment wrenches.
pub fn forward_dynamics<S: Scalar>(
    model: &Model,
    vals: &Values<S>,
    q: &[S],
    u: &[S],
    tau: &[S],
    wrenches: &[S],
) -> Vec<S> {
    let tf = transforms(model, vals, q);
    let mut m = mass_matrix(model, vals, &tf);
    let id = inverse_dynamics(model, vals, &tf, u, None, Some(wrenches));
    let mut rhs: Vec<S> = tau.iter().zip(&id.tau).map(|(&t, &c)| t - c).collect();
    solve_ltdl(&mut m, &model.dof_parents(), &mut rhs);
    rhs
}

/// Per segment: force then moment transmitted by its joint, segment frame.
pub fn reaction_loads<S: Scalar>(
    model: &Model,
    vals: &Values<S>,
    q: &[S],
    u: &[S],
    qdd: &[S],
    wrenches: &[S],
) -> Vec<S> {
    let tf = transforms(model, vals, q);
    let id = inverse_dynamics(model, vals, &tf, u, Some(qdd), Some(wrenches));
    model
        .segments
        .iter()
        .flat_map(|s| {
            let (f, n) = id.link_loads[s.link];
            [f[0], f[1], f[2], n[0], n[1], n[2]]
        })
        .collect()
}

/// Per segment: world-from-segment rotation (row-major) then origin.
pub fn segment_poses<S: Scalar>(model: &Model, vals: &Values<S>, q: &[S]) -> Vec<S> {
    let tf = transforms(model, vals, q);
    let poses = world_poses(model, &tf);
    model
        .segments
        .iter()
        .flat_map(|s| {
            let (r, p) = poses[s.link];
            [
                r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
                p[0], p[1], p[2],
            ]
        })
        .collect()
}

/// World positions then world velocities of the contact points (3 each).
pub fn contact_points<S: Scalar>(
    model: &Model,
    vals: &Values<S>,
    q: &[S],
    u: &[S],
) -> (Vec<S>, Vec<S>) {
    let tf = transforms(model, vals, q);
    let poses = world_poses(model, &tf);
    let vel = velocities(model, &tf, u);
    let mut pos_out = vec![];
    let mut vel_out = vec![];
    for (c, point) in model.contact_points.iter().enumerate() {
        let link = model.segments[point.segment].link;
        let (r, o) = poses[link];
        let (w, v) = vel[link];
        let rp = vals.contact[c];
        pos_out.extend(add(o, mv(&r, rp)));
        vel_out.extend(mv(&r, add(v, cross(w, rp))));
    }
    (pos_out, vel_out)
}

/// Kinetic and potential energy.
pub fn energy<S: Scalar>(model: &Model, vals: &Values<S>, q: &[S], u: &[S]) -> (S, S) {
    let tf = transforms(model, vals, q);
    let poses = world_poses(model, &tf);
    let vel = velocities(model, &tf, u);
    let g = constant_v3::<S>(&model.gravity);
    let mut kinetic = S::c(0.0);
    let mut potential = S::c(0.0);
    for (s, seg) in model.segments.iter().enumerate() {
        let (w, v) = vel[seg.link];
        let (r, o) = poses[seg.link];
        let (m, c) = (vals.mass[s], vals.com[s]);
        let vc = add(v, cross(w, c));
        let half = S::c(0.5);
        kinetic = kinetic + half * (m * dot(vc, vc) + dot(w, sym_mv(&vals.inertia[s], w)));
        potential = potential - m * dot(g, add(o, mv(&r, c)));
    }
    (kinetic, potential)
}
