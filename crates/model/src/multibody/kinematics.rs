//! Forward kinematics: body poses, velocities and accelerations in ground, and the joint
//! motion subspaces that the dynamics algorithms project onto.
//!
//! All vectors are expressed in ground. Velocities and accelerations of a body are the
//! classical ones of its frame origin (`v = ṗ`, `a = p̈`) plus ω and α = ω̇. The motion
//! subspace column of coordinate c is stored as a spatial motion about the ground origin,
//! `(∂ω/∂u_c, ∂v_O/∂u_c)`, so that `τ_c = S_cᵀ·W` for any wrench W about the ground origin.

use super::{BodyId, JointKind, Model, MultiCoordinateFunction, MAX_POLYNOMIAL_DIMENSION};
use spatial::{Mat3, Motion, Scalar, Transform, Vec3};

/// The per-evaluation workspace of every multibody algorithm (Pinocchio's `Data`).
/// Made once by [`Data::new`], reused for every call; no algorithm allocates.
#[derive(Clone, Debug)]
pub struct Data<T> {
    /// X_GB of every body (index = `BodyId`), filled by the kinematics passes.
    pub world_from_body: Vec<Transform<T>>,
    /// ω of every body in ground.
    pub angular_velocity: Vec<Vec3<T>>,
    /// Velocity of every body's origin in ground.
    pub linear_velocity: Vec<Vec3<T>>,
    /// α = ω̇ of every body in ground.
    pub angular_acceleration: Vec<Vec3<T>>,
    /// Acceleration of every body's origin in ground.
    pub linear_acceleration: Vec<Vec3<T>>,
    /// Joint motion subspace column of each coordinate (index = `CoordId`), about the ground
    /// origin, in ground.
    pub motion_subspace: Vec<Motion<T>>,
    /// Generalized forces (index = `CoordId`), written by [`super::rnea`].
    pub tau: Vec<T>,
    /// Joint-space mass matrix, row-major nv×nv, full (both triangles), by [`super::crba`].
    pub mass_matrix: Vec<T>,
    /// Generalized accelerations, written by [`super::forward_dynamics`].
    pub udot: Vec<T>,
    /// Scratch: net wrench of each subtree about the ground origin (moment, force).
    pub(crate) subtree_moment: Vec<Vec3<T>>,
    pub(crate) subtree_force: Vec<Vec3<T>>,
    /// Scratch: composite inertia (mass, first moment, inertia about ground origin).
    pub(crate) composite_mass: Vec<T>,
    pub(crate) composite_first_moment: Vec<Vec3<T>>,
    pub(crate) composite_inertia: Vec<Mat3<T>>,
    /// Scratch: motion-subspace columns (∂ω, ∂v_M per coordinate) in ground.
    h_angular: Vec<Vec3<T>>,
    h_linear: Vec<Vec3<T>>,
    /// Scratch: zero accelerations for bias evaluations.
    pub(crate) zero_nv: Vec<T>,
    /// Scratch: Cholesky factor of the mass matrix.
    pub(crate) factor: Vec<T>,
    /// Position-level cache per joint for [`super::dynamics`]'s speed-derivative stage:
    /// M's origin in ground, and per transform axis (3 rotations, 3 translations) its
    /// direction in ground (rotations: as moved by the preceding ones) and f′, f″. (For a
    /// reversed joint the directions are in its F frame's axes; the speed stage is then not
    /// used.)
    pub(crate) joint_point: Vec<Vec3<T>>,
    pub(crate) axis_direction: Vec<[Vec3<T>; 6]>,
    pub(crate) axis_d1: Vec<[T; 6]>,
    pub(crate) axis_d2: Vec<[T; 6]>,
    /// Per-joint shortcuts decided once from the model (exact: they skip identities only).
    pub(crate) plans: Vec<JointPlan>,
    /// Model constants
    /// (kept in f64: constant × generic products cost half the dual work).
    parent_from_joint: Vec<Transform<f64>>,
    joint_from_child: Vec<Transform<f64>>,
    pub(crate) body_mass: Vec<f64>,
    pub(crate) body_com: Vec<Vec3<f64>>,
    pub(crate) body_inertia: Vec<Mat3<f64>>,
}

impl<T: Scalar> Data<T> {
    /// A workspace sized for `model`.
    pub fn new(model: &Model) -> Self {
        let nb = model.bodies.len();
        let nv = model.nv();
        let zero3 = Vec3::zero();
        Self {
            world_from_body: vec![Transform::identity(); nb],
            angular_velocity: vec![zero3; nb],
            linear_velocity: vec![zero3; nb],
            angular_acceleration: vec![zero3; nb],
            linear_acceleration: vec![zero3; nb],
            motion_subspace: vec![Motion::zero(); nv],
            tau: vec![T::zero(); nv],
            mass_matrix: vec![T::zero(); nv * nv],
            udot: vec![T::zero(); nv],
            subtree_moment: vec![zero3; nb],
            subtree_force: vec![zero3; nb],
            composite_mass: vec![T::zero(); nb],
            composite_first_moment: vec![zero3; nb],
            composite_inertia: vec![Mat3::zero(); nb],
            h_angular: vec![zero3; nv],
            h_linear: vec![zero3; nv],
            zero_nv: vec![T::zero(); nv],
            factor: vec![T::zero(); nv * nv],
            joint_point: vec![zero3; model.joints.len()],
            axis_direction: vec![[zero3; 6]; model.joints.len()],
            axis_d1: vec![[T::zero(); 6]; model.joints.len()],
            axis_d2: vec![[T::zero(); 6]; model.joints.len()],
            plans: model.joints.iter().map(JointPlan::new).collect(),
            parent_from_joint: model.joints.iter().map(|j| j.parent_from_joint).collect(),
            joint_from_child: model
                .joints
                .iter()
                .map(|j| j.child_from_joint.inverse())
                .collect(),
            body_mass: model.bodies.iter().map(|b| b.mass).collect(),
            body_com: model.bodies.iter().map(|b| b.mass_center).collect(),
            body_inertia: model.bodies.iter().map(|b| b.inertia).collect(),
        }
    }
}

/// How a transform axis is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AxisPlan {
    /// A constant zero displacement: identity, no contribution.
    Skip,
    /// Rotation about the k-th unit axis: elementary rotation, two-column update.
    Elementary(usize),
    General,
}

#[derive(Clone, Debug)]
pub(crate) struct JointPlan {
    pub(crate) rotations: [AxisPlan; 3],
    pub(crate) translations: [AxisPlan; 3],
    parent_offset_rotation_identity: bool,
    child_offset_rotation_identity: bool,
}

impl JointPlan {
    fn new(joint: &super::Joint) -> Self {
        let plan = |ax: &super::TransformAxis, rotation: bool| {
            if ax.coordinate.is_none()
                && ax.multivariate.is_none()
                && ax.function.eval(0.0).0 == 0.0
            {
                return AxisPlan::Skip;
            }
            let a = ax.axis;
            match (a.x, a.y, a.z) {
                (x, y, z) if rotation && x == 1.0 && y == 0.0 && z == 0.0 => {
                    AxisPlan::Elementary(0)
                }
                (x, y, z) if rotation && x == 0.0 && y == 1.0 && z == 0.0 => {
                    AxisPlan::Elementary(1)
                }
                (x, y, z) if rotation && x == 0.0 && y == 0.0 && z == 1.0 => {
                    AxisPlan::Elementary(2)
                }
                _ => AxisPlan::General,
            }
        };
        let (rotations, translations) = match &joint.kind {
            JointKind::Spatial(st) => (
                [0, 1, 2].map(|k| plan(&st.rotations[k], true)),
                [0, 1, 2].map(|k| plan(&st.translations[k], false)),
            ),
            _ => ([AxisPlan::General; 3], [AxisPlan::General; 3]),
        };
        Self {
            rotations,
            translations,
            parent_offset_rotation_identity: joint.parent_from_joint.rotation == Mat3::identity(),
            child_offset_rotation_identity: joint.child_from_joint.rotation == Mat3::identity(),
        }
    }
}

/// `r · R_k(angle)`: only the two columns orthogonal to axis k change.
#[inline(always)]
fn mul_elementary<T: Scalar>(r: &Mat3<T>, k: usize, s: T, c: T) -> Mat3<T> {
    let (i, j) = match k {
        0 => (1, 2),
        1 => (2, 0),
        _ => (0, 1),
    };
    let mut out = *r;
    for row in 0..3 {
        let (a, b) = (r.m[row][i], r.m[row][j]);
        out.m[row][i] = a * c + b * s;
        out.m[row][j] = b * c - a * s;
    }
    out
}

/// Which derivatives a kinematics pass computes.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Level {
    Position,
    Velocity,
    Acceleration,
}

#[track_caller]
fn check_len(name: &str, len: usize, expected: usize) {
    assert!(
        len == expected,
        "{name} has length {len}, the model needs {expected}"
    );
}

/// One forward pass over the joints (parent before child). `u`/`udot` are read only up to
/// `level`. Writes poses, motion subspaces and (by level) velocities and accelerations.
///
/// The mobilizer is evaluated directly in ground: R_GM = R_GF·R(a₁,f₁)·R(a₂,f₂)·R(a₃,f₃) is
/// accumulated from R_GF (an elementary axis costs a two-column update), and every transform
/// axis is carried as its ground direction, so the motion subspace and the velocity-product
/// bias come out in ground without further rotations.
pub(crate) fn kinematics_pass<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    u: &[T],
    udot: &[T],
    level: Level,
) {
    check_len("q", q.len(), model.nq());
    if level >= Level::Velocity {
        check_len("u", u.len(), model.nv());
    }
    if level >= Level::Acceleration {
        check_len("udot", udot.len(), model.nv());
    }
    for (ji, joint) in model.joints.iter().enumerate() {
        let (p, b) = (joint.parent.0, joint.child.0);
        let world_from_parent = data.world_from_body[p];
        let world_from_f = if data.plans[ji].parent_offset_rotation_identity {
            Transform::new(
                world_from_parent.rotation,
                world_from_parent.apply_point_f64(&data.parent_from_joint[ji].translation),
            )
        } else {
            world_from_parent.compose_f64(&data.parent_from_joint[ji])
        };
        // A reversed joint's F frame is on the outboard body, placed only once R_FM is known:
        // its mobilizer is first evaluated in F's own axes, then turned into ground below.
        let rot_gf = if joint.reversed {
            Mat3::identity()
        } else {
            world_from_f.rotation
        };

        // R_GM, p_FM in ground, the subspace columns (h, in ground) and the velocity-product
        // bias (ω̇, p̈ of M relative to F at u̇ = 0, in ground).
        let mut rot_gm = rot_gf;
        let mut p_fm = Vec3::zero();
        let mut bias_w = Vec3::zero();
        let mut bias_v = Vec3::zero();
        for c in &joint.coordinates {
            data.h_angular[c.0] = Vec3::zero();
            data.h_linear[c.0] = Vec3::zero();
        }
        match &joint.kind {
            JointKind::Spatial(st) => {
                // ω of the intermediate frames relative to F (for the ė = ω × e bias terms).
                let mut w_partial = Vec3::zero();
                for (k, (ax, plan)) in st
                    .rotations
                    .iter()
                    .zip(&data.plans[ji].rotations)
                    .enumerate()
                {
                    if *plan == AxisPlan::Skip {
                        continue;
                    }
                    let e = match plan {
                        AxisPlan::Elementary(i) => rot_gm.column(*i),
                        _ => rot_gm.mul_vec_f64(&ax.axis),
                    };
                    let angle = match (&ax.multivariate, ax.coordinate) {
                        (Some(mv), _) => {
                            let velocity = level >= Level::Velocity;
                            let (th, rate, quadratic) =
                                multi_coordinate_axis(mv, e, q, u, velocity, &mut data.h_angular);
                            if velocity {
                                bias_w += w_partial.cross(&e).scale(rate) + e.scale(quadratic);
                                w_partial += e.scale(rate);
                            }
                            th
                        }
                        (None, Some(c)) => {
                            let (th, d1, d2) = ax.function.eval(q[c.0]);
                            data.h_angular[c.0] += e.scale(d1);
                            data.axis_direction[ji][k] = e;
                            data.axis_d1[ji][k] = d1;
                            data.axis_d2[ji][k] = d2;
                            if level >= Level::Velocity {
                                let thdot = d1 * u[c.0];
                                bias_w += w_partial.cross(&e).scale(thdot)
                                    + e.scale(d2 * u[c.0] * u[c.0]);
                                w_partial += e.scale(thdot);
                            }
                            th
                        }
                        (None, None) => ax.function.eval(T::zero()).0,
                    };
                    rot_gm = match plan {
                        AxisPlan::Elementary(i) => {
                            let (sn, cs) = angle.sin_cos();
                            mul_elementary(&rot_gm, *i, sn, cs)
                        }
                        _ => {
                            rot_gm.mul_mat(&Mat3::from_axis_angle(&Vec3::from_f64(ax.axis), angle))
                        }
                    };
                }
                for (k, (ax, plan)) in st
                    .translations
                    .iter()
                    .zip(&data.plans[ji].translations)
                    .enumerate()
                {
                    if *plan == AxisPlan::Skip {
                        continue;
                    }
                    let t = rot_gf.mul_vec_f64(&ax.axis);
                    let disp = match (&ax.multivariate, ax.coordinate) {
                        (Some(mv), _) => {
                            let velocity = level >= Level::Velocity;
                            let (x, _, quadratic) =
                                multi_coordinate_axis(mv, t, q, u, velocity, &mut data.h_linear);
                            if velocity {
                                bias_v += t.scale(quadratic);
                            }
                            x
                        }
                        (None, Some(c)) => {
                            let (x, d1, d2) = ax.function.eval(q[c.0]);
                            data.h_linear[c.0] += t.scale(d1);
                            data.axis_direction[ji][k + 3] = t;
                            data.axis_d1[ji][k + 3] = d1;
                            data.axis_d2[ji][k + 3] = d2;
                            if level >= Level::Velocity {
                                bias_v += t.scale(d2 * u[c.0] * u[c.0]);
                            }
                            x
                        }
                        (None, None) => ax.function.eval(T::zero()).0,
                    };
                    p_fm += t.scale(disp);
                }
            }
            JointKind::Ball | JointKind::Free => {
                let cs = &joint.coordinates;
                rot_gm = rot_gf.mul_mat(&Mat3::from_body_fixed_xyz(
                    q[cs[0].0], q[cs[1].0], q[cs[2].0],
                ));
                for (k, c) in cs.iter().enumerate() {
                    let e = rot_gf.column(k % 3);
                    if k < 3 {
                        data.h_angular[c.0] = e;
                    } else {
                        data.h_linear[c.0] = e;
                        p_fm += e.scale(q[c.0]);
                    }
                }
            }
            JointKind::Ellipsoid { radii } => {
                let cs = &joint.coordinates;
                let rot_fm = Mat3::from_body_fixed_xyz(q[cs[0].0], q[cs[1].0], q[cs[2].0]);
                rot_gm = rot_gf.mul_mat(&rot_fm);
                // p_FM = r ∘ n with n = M's z axis in F; ṗ_FM = r ∘ (ω × n), ω = u in F.
                let on_ellipsoid =
                    |v: Vec3<T>| Vec3::new(v.x * radii.x, v.y * radii.y, v.z * radii.z);
                let n = rot_fm.column(2);
                p_fm = rot_gf.mul_vec(&on_ellipsoid(n));
                let zero = T::zero();
                let e_cross_n = [
                    Vec3::new(zero, -n.z, n.y),
                    Vec3::new(n.z, zero, -n.x),
                    Vec3::new(-n.y, n.x, zero),
                ];
                for (k, c) in cs.iter().enumerate() {
                    data.h_angular[c.0] = rot_gf.column(k);
                    data.h_linear[c.0] = rot_gf.mul_vec(&on_ellipsoid(e_cross_n[k]));
                }
                if level >= Level::Velocity {
                    let w = Vec3::new(u[cs[0].0], u[cs[1].0], u[cs[2].0]);
                    bias_v = rot_gf.mul_vec(&on_ellipsoid(w.cross(&w.cross(&n))));
                }
            }
            JointKind::Weld => {}
        }

        let p_m = if joint.reversed {
            // The mobilizer above gave X_FM(q) in F's axes; the inboard frame is M. Outboard
            // F: R_GF = R_GM R_FMᵀ, origin p_M − p_FM. Relative motion of F in M, from that of
            // M in F (ω, v = ṗ_FM as seen in F, p = p_FM): ω' = −ω; v' = −v + ω × p; and
            // their rates seen in M, ω̇' = −ω̇, v̇' = −v̇ + ω̇ × p + 2 ω × v − ω × (ω × p).
            let rot_fm = rot_gm;
            let rot_gf_out = world_from_f.rotation.mul_mat(&rot_fm.transpose());
            let p = rot_gf_out.mul_vec(&p_fm);
            let (mut w, mut v) = (Vec3::zero(), Vec3::zero());
            for c in &joint.coordinates {
                let hw = rot_gf_out.mul_vec(&data.h_angular[c.0]);
                let hv = rot_gf_out.mul_vec(&data.h_linear[c.0]);
                if level >= Level::Velocity {
                    w += hw.scale(u[c.0]);
                    v += hv.scale(u[c.0]);
                }
                data.h_angular[c.0] = -hw;
                data.h_linear[c.0] = hw.cross(&p) - hv;
            }
            let (bw, bv) = (rot_gf_out.mul_vec(&bias_w), rot_gf_out.mul_vec(&bias_v));
            bias_w = -bw;
            bias_v = bw.cross(&p) - bv + w.cross(&v).scale_f64(2.0) - w.cross(&w.cross(&p));
            rot_gm = rot_gf_out;
            world_from_f.translation - p
        } else {
            world_from_f.translation + p_fm
        };
        let world_from_m = Transform::new(rot_gm, p_m);
        let world_from_b = if data.plans[ji].child_offset_rotation_identity {
            Transform::new(
                rot_gm,
                world_from_m.apply_point_f64(&data.joint_from_child[ji].translation),
            )
        } else {
            world_from_m.compose_f64(&data.joint_from_child[ji])
        };
        data.world_from_body[b] = world_from_b;
        data.joint_point[ji] = p_m;

        let mut w_rel = Vec3::zero();
        let mut v_rel = Vec3::zero();
        let mut wdot_rel = Vec3::zero();
        let mut vdot_rel = Vec3::zero();
        for c in &joint.coordinates {
            let jw = data.h_angular[c.0];
            let jv = data.h_linear[c.0];
            data.motion_subspace[c.0] = Motion::new(jw, jv + p_m.cross(&jw));
            if level >= Level::Velocity {
                w_rel += jw.scale(u[c.0]);
                v_rel += jv.scale(u[c.0]);
            }
            if level >= Level::Acceleration {
                wdot_rel += jw.scale(udot[c.0]);
                vdot_rel += jv.scale(udot[c.0]);
            }
        }
        if level == Level::Position {
            continue;
        }
        let (w_p, v_p) = (data.angular_velocity[p], data.linear_velocity[p]);
        let r_pm = p_m - world_from_parent.translation;
        let r_mb = world_from_b.translation - p_m;
        let w_b = w_p + w_rel;
        let v_m = v_p + w_p.cross(&r_pm) + v_rel;
        data.angular_velocity[b] = w_b;
        data.linear_velocity[b] = v_m + w_b.cross(&r_mb);
        if level == Level::Velocity {
            continue;
        }
        let (al_p, a_p) = (data.angular_acceleration[p], data.linear_acceleration[p]);
        let al_b = al_p + w_p.cross(&w_rel) + wdot_rel + bias_w;
        let a_m = a_p
            + al_p.cross(&r_pm)
            + w_p.cross(&w_p.cross(&r_pm))
            + w_p.cross(&v_rel).scale_f64(2.0)
            + vdot_rel
            + bias_v;
        data.angular_acceleration[b] = al_b;
        data.linear_acceleration[b] = a_m + al_b.cross(&r_mb) + w_b.cross(&w_b.cross(&r_mb));
    }
}

/// A transform axis driven by several coordinates, at `q` (and `u` if `velocity`): returns its
/// displacement f, its rate ḟ = ∇f·u and the velocity-product part of f̈, uᵀ∇²f u, and adds
/// ∂f/∂q_c · `e` to the subspace column `h` of each coordinate c it reads.
fn multi_coordinate_axis<T: Scalar>(
    mv: &MultiCoordinateFunction,
    e: Vec3<T>,
    q: &[T],
    u: &[T],
    velocity: bool,
    h: &mut [Vec3<T>],
) -> (T, T, T) {
    let n = mv.coordinates.len();
    let mut x = [T::zero(); MAX_POLYNOMIAL_DIMENSION];
    for (xi, c) in x.iter_mut().zip(&mv.coordinates) {
        *xi = q[c.0];
    }
    let (value, gradient) = mv.polynomial.value_gradient(&x[..n]);
    for (g, c) in gradient.iter().zip(&mv.coordinates) {
        h[c.0] += e.scale(*g);
    }
    if !velocity {
        return (value, T::zero(), T::zero());
    }
    let mut v = [T::zero(); MAX_POLYNOMIAL_DIMENSION];
    let mut rate = T::zero();
    for ((vi, c), g) in v.iter_mut().zip(&mv.coordinates).zip(&gradient) {
        *vi = u[c.0];
        rate += *g * *vi;
    }
    let quadratic = mv.polynomial.second_derivative_along(&x[..n], &v[..n]);
    (value, rate, quadratic)
}

/// q̇ from u (dims `nq`, `nv`, writes `qdot`): u = q̇ except for Ball/Free/Ellipsoid
/// rotations (reversed or not: u keeps the joint's own definition), where
/// u = ω_FM in F and the body-fixed X-Y-Z angle rates solve
/// ω = ȧ·x̂ + ḃ·Rx(a)ŷ + ċ·Rx(a)Ry(b)ẑ (singular at b = ±π/2, where the rates are not finite).
pub fn qdot_from_u<T: Scalar>(model: &Model, q: &[T], u: &[T], qdot: &mut [T]) {
    check_len("q", q.len(), model.nq());
    check_len("u", u.len(), model.nv());
    check_len("qdot", qdot.len(), model.nq());
    qdot.copy_from_slice(u);
    for joint in &model.joints {
        if matches!(
            joint.kind,
            JointKind::Ball | JointKind::Free | JointKind::Ellipsoid { .. }
        ) {
            let c = &joint.coordinates;
            let (sa, ca) = q[c[0].0].sin_cos();
            let (sb, cb) = q[c[1].0].sin_cos();
            let w = Vec3::new(u[c[0].0], u[c[1].0], u[c[2].0]);
            // Rows of the inverse of [x̂, (0, ca, sa), (sb, −sa·cb, ca·cb)].
            let cdot = (w.z * ca - w.y * sa) / cb;
            let bdot = w.y * ca + w.z * sa;
            let adot = w.x - cdot * sb;
            qdot[c[0].0] = adot;
            qdot[c[1].0] = bdot;
            qdot[c[2].0] = cdot;
        }
    }
}

/// Body poses (`data.world_from_body`) and motion subspaces at `q` (dim `nq`).
pub fn forward_kinematics_position<T: Scalar>(model: &Model, data: &mut Data<T>, q: &[T]) {
    kinematics_pass(model, data, q, &[], &[], Level::Position);
}

/// Poses and velocities at `(q, u)` (dims `nq`, `nv`).
pub fn forward_kinematics<T: Scalar>(model: &Model, data: &mut Data<T>, q: &[T], u: &[T]) {
    kinematics_pass(model, data, q, u, &[], Level::Velocity);
}

/// Poses, velocities and accelerations at `(q, u, u̇)` (dims `nq`, `nv`, `nv`).
pub fn forward_kinematics_acceleration<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    q: &[T],
    u: &[T],
    udot: &[T],
) {
    kinematics_pass(model, data, q, u, udot, Level::Acceleration);
}

/// A station `p_in_body` of `body`, in ground (after a kinematics pass).
pub fn station_position<T: Scalar>(data: &Data<T>, body: BodyId, p_in_body: &Vec3<T>) -> Vec3<T> {
    data.world_from_body[body.0].apply_point(p_in_body)
}

/// The velocity in ground of a station of `body` (after [`forward_kinematics`]).
pub fn station_velocity<T: Scalar>(data: &Data<T>, body: BodyId, p_in_body: &Vec3<T>) -> Vec3<T> {
    let r = data.world_from_body[body.0].apply_vector(p_in_body);
    data.linear_velocity[body.0] + data.angular_velocity[body.0].cross(&r)
}

/// The acceleration in ground of a station of `body` (after
/// [`forward_kinematics_acceleration`]).
pub fn station_acceleration<T: Scalar>(
    data: &Data<T>,
    body: BodyId,
    p_in_body: &Vec3<T>,
) -> Vec3<T> {
    let r = data.world_from_body[body.0].apply_vector(p_in_body);
    let w = data.angular_velocity[body.0];
    data.linear_acceleration[body.0]
        + data.angular_acceleration[body.0].cross(&r)
        + w.cross(&w.cross(&r))
}

/// Whole-model centre of mass in ground (after a kinematics pass); ground if massless.
pub fn center_of_mass<T: Scalar>(model: &Model, data: &Data<T>) -> Vec3<T> {
    let mut sum = Vec3::zero();
    for b in 1..model.bodies.len() {
        let c = data.world_from_body[b].apply_point_f64(&data.body_com[b]);
        sum += c.scale_f64(data.body_mass[b]);
    }
    let m = model.total_mass();
    if m > 0.0 {
        sum.scale_f64(1.0 / m)
    } else {
        sum
    }
}

/// Velocity of the whole-model centre of mass in ground (after [`forward_kinematics`]).
pub fn center_of_mass_velocity<T: Scalar>(model: &Model, data: &Data<T>) -> Vec3<T> {
    let mut sum = Vec3::zero();
    for b in 1..model.bodies.len() {
        let r = data.world_from_body[b]
            .rotation
            .mul_vec_f64(&data.body_com[b]);
        let v = data.linear_velocity[b] + data.angular_velocity[b].cross(&r);
        sum += v.scale_f64(data.body_mass[b]);
    }
    let m = model.total_mass();
    if m > 0.0 {
        sum.scale_f64(1.0 / m)
    } else {
        sum
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_models::mixed_tree;
    use super::*;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    /// Velocities are the time derivatives of positions and accelerations those of velocities
    /// (central differences along the trajectory q + u t + u̇ t²/2; step 1e-5: error ~1e-9,
    /// tolerance 1e-7). This checks the bias terms of every joint kind.
    #[test]
    fn velocities_and_accelerations_are_time_derivatives() {
        let model = mixed_tree();
        let mut rng = StdRng::seed_from_u64(3);
        let n = model.nq();
        let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let u: Vec<f64> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let a: Vec<f64> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let h = 1e-5;
        // Trajectory q(t) = q + q̇ t + q̈ t²/2; u(t) from q̇(t) through the inverse of q̇ = N(q) u.
        let qdot0: Vec<f64> = u.clone();
        let u_of = |qt: &[f64], qdt: &[f64]| -> Vec<f64> {
            // Solve N(q) u = q̇ (linear in u); a second refinement step removes round-off.
            let mut ut = qdt.to_vec();
            for _ in 0..2 {
                let mut qd = vec![0.0; n];
                qdot_from_u(&model, qt, &ut, &mut qd);
                let mut jcol = vec![0.0; n];
                // N(q) column by column, then Gaussian elimination with partial pivoting.
                let mut nmat = vec![vec![0.0; n]; n];
                for k in 0..n {
                    let mut e = vec![0.0; n];
                    e[k] = 1.0;
                    qdot_from_u(&model, qt, &e, &mut jcol);
                    for r in 0..n {
                        nmat[r][k] = jcol[r];
                    }
                }
                let mut rhs: Vec<f64> = (0..n).map(|r| qdt[r] - qd[r]).collect();
                let mut a = nmat;
                for col in 0..n {
                    let piv = (col..n)
                        .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
                        .unwrap();
                    a.swap(col, piv);
                    rhs.swap(col, piv);
                    let pivot_row = a[col].clone();
                    for r in col + 1..n {
                        let f = a[r][col] / pivot_row[col];
                        for (x, p) in a[r][col..].iter_mut().zip(&pivot_row[col..]) {
                            *x -= f * p;
                        }
                        rhs[r] -= f * rhs[col];
                    }
                }
                for col in (0..n).rev() {
                    let mut sum = rhs[col];
                    for k in col + 1..n {
                        sum -= a[col][k] * rhs[k];
                    }
                    rhs[col] = sum / a[col][col];
                }
                for k in 0..n {
                    ut[k] += rhs[k];
                }
            }
            ut
        };
        let at = |t: f64| -> (Vec<f64>, Vec<f64>) {
            let qt: Vec<f64> = (0..n)
                .map(|i| q[i] + qdot0[i] * t + 0.5 * a[i] * t * t)
                .collect();
            let qdt: Vec<f64> = (0..n).map(|i| qdot0[i] + a[i] * t).collect();
            let ut = u_of(&qt, &qdt);
            (qt, ut)
        };
        let (q0, u0) = at(0.0);
        let mut d0 = Data::<f64>::new(&model);
        let mut dp = Data::<f64>::new(&model);
        let mut dm = Data::<f64>::new(&model);
        let (qp, up) = at(h);
        let (qm, um) = at(-h);
        let udot0: Vec<f64> = (0..n).map(|i| (up[i] - um[i]) / (2.0 * h)).collect();
        forward_kinematics_acceleration(&model, &mut d0, &q0, &u0, &udot0);
        forward_kinematics(&model, &mut dp, &qp, &up);
        forward_kinematics(&model, &mut dm, &qm, &um);
        for b in 1..model.bodies.len() {
            let st = Vec3::new(0.1, -0.05, 0.2);
            let v_fd = (station_position(&dp, BodyId(b), &st)
                - station_position(&dm, BodyId(b), &st))
            .scale_f64(0.5 / h);
            assert!(
                (v_fd - station_velocity(&d0, BodyId(b), &st)).norm() < 1e-7,
                "velocity of body {b}"
            );
            let a_fd = (station_velocity(&dp, BodyId(b), &st)
                - station_velocity(&dm, BodyId(b), &st))
            .scale_f64(0.5 / h);
            assert!(
                (a_fd - station_acceleration(&d0, BodyId(b), &st)).norm() < 1e-6,
                "acceleration of body {b}"
            );
            // ω from the rotation's derivative: Ṙ Rᵀ = [ω]×.
            let rp = dp.world_from_body[b].rotation;
            let rm = dm.world_from_body[b].rotation;
            let r0 = d0.world_from_body[b].rotation;
            let rdot = (rp - rm).scale(0.5 / h);
            let w = rdot.mul_mat(&r0.transpose());
            let w_fd = Vec3::new(w.m[2][1], w.m[0][2], w.m[1][0]);
            assert!(
                (w_fd - d0.angular_velocity[b]).norm() < 1e-7,
                "ω of body {b}"
            );
            let al_fd = (dp.angular_velocity[b] - dm.angular_velocity[b]).scale_f64(0.5 / h);
            assert!(
                (al_fd - d0.angular_acceleration[b]).norm() < 1e-6,
                "α of body {b}"
            );
        }
        // Whole-body centre-of-mass velocity is the derivative of its position.
        let c_fd = (center_of_mass(&model, &dp) - center_of_mass(&model, &dm)).scale_f64(0.5 / h);
        assert!((c_fd - center_of_mass_velocity(&model, &d0)).norm() < 1e-7);
    }
}
