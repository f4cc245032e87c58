//! Inverse dynamics (recursive Newton–Euler), the mass matrix (composite rigid body), forward
//! dynamics (M u̇ = τ − c(q, u), Cholesky), and the Jacobian of inverse dynamics by dual numbers.
//!
//! Wrenches are summed about the ground origin in ground, so a joint's generalized force is the
//! dot product of its motion-subspace column with the subtree's net wrench (Featherstone,
//! *Rigid Body Dynamics Algorithms*, §5.3, in ground coordinates).

use super::kinematics::{kinematics_pass, AxisPlan, Level};
use super::{BodyId, Data, JointKind, Model};
use spatial::{Dual, Mat3, Motion, Scalar, Vec3};

/// An external load on a body: a force through a point given in ground (OpenSim's
/// `ExternalForce` with force and point expressed in ground), plus a free torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExternalWrench<T> {
    pub body: BodyId,
    pub force_in_world: Vec3<T>,
    pub point_in_world: Vec3<T>,
    pub torque_in_world: Vec3<T>,
}

impl<T: Scalar> ExternalWrench<T> {
    /// The same load with scalar type `S` (values only).
    pub fn cast<S: Scalar>(&self) -> ExternalWrench<S> {
        ExternalWrench {
            body: self.body,
            force_in_world: Vec3::from_f64(self.force_in_world.re()),
            point_in_world: Vec3::from_f64(self.point_in_world.re()),
            torque_in_world: Vec3::from_f64(self.torque_in_world.re()),
        }
    }
}

/// Failures of forward dynamics.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    #[error("the mass matrix is not positive definite (pivot {index} of coordinate `{coordinate}` is {pivot:e})")]
    NonPositivePivot {
        index: usize,
        coordinate: String,
        pivot: f64,
    },
}

/// Net wrench about the ground origin that each body needs (inertial and gravity terms minus
/// external loads), written into the subtree accumulators.
fn body_wrenches<T: Scalar>(
    model: &Model,
    data: &mut Data<T>,
    ext: &[ExternalWrench<T>],
    inertial: bool,
) {
    for b in 1..model.bodies.len() {
        let x = data.world_from_body[b];
        let m = data.body_mass[b];
        let r = x.rotation.mul_vec_f64(&data.body_com[b]);
        let c_w = r + x.translation;
        let (w, al) = (data.angular_velocity[b], data.angular_acceleration[b]);
        let mut a_c = -Vec3::from_f64(model.gravity);
        let mut n_c = Vec3::zero();
        if inertial {
            a_c += data.linear_acceleration[b] + al.cross(&r) + w.cross(&w.cross(&r));
            // Euler's equation in the body frame: I α + ω × I ω.
            let wb = x.rotation.tr_mul_vec(&w);
            let alb = x.rotation.tr_mul_vec(&al);
            let i = &data.body_inertia[b];
            n_c = x
                .rotation
                .mul_vec(&(i.mul_generic(&alb) + wb.cross(&i.mul_generic(&wb))));
        }
        let f = a_c.scale_f64(m);
        data.subtree_force[b] = f;
        data.subtree_moment[b] = n_c + c_w.cross(&f);
    }
    data.subtree_force[0] = Vec3::zero();
    data.subtree_moment[0] = Vec3::zero();
    for e in ext {
        let b = e.body.0;
        data.subtree_force[b] -= e.force_in_world;
        data.subtree_moment[b] -= e.point_in_world.cross(&e.force_in_world) + e.torque_in_world;
    }
}

/// Backward pass: τ_c = S_cᵀ W_subtree for every coordinate.
fn project_subtree_wrenches<T: Scalar>(model: &Model, data: &mut Data<T>) {
    for joint in model.joints.iter().rev() {
        let b = joint.child.0;
        let (n, f) = (data.subtree_moment[b], data.subtree_force[b]);
        for c in &joint.coordinates {
            let s = &data.motion_subspace[c.0];
            data.tau[c.0] = s.angular.dot(&n) + s.linear.dot(&f);
        }
        let p = joint.parent.0;
        data.subtree_moment[p] += n;
        data.subtree_force[p] += f;
    }
}

/// Inverse dynamics by recursive Newton–Euler: the generalized forces τ (dim `nv`, into
/// `data.tau`, returned) that produce accelerations `udot` at `(q, u)` under gravity and the
/// external loads `ext`: τ = M(q) u̇ + c(q, u) − g(q) − Jᵀ f_ext.
pub fn rnea<'d, T: Scalar>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &[T],
    u: &[T],
    udot: &[T],
    ext: &[ExternalWrench<T>],
) -> &'d [T] {
    kinematics_pass(model, data, q, u, udot, Level::Acceleration);
    body_wrenches(model, data, ext, true);
    project_subtree_wrenches(model, data);
    &data.tau
}

/// The joint-space mass matrix M(q) by the composite-rigid-body algorithm, into
/// `data.mass_matrix` (row-major, both triangles filled) and returned.
pub fn crba<'d, T: Scalar>(model: &Model, data: &'d mut Data<T>, q: &[T]) -> &'d [T] {
    kinematics_pass(model, data, q, &[], &[], Level::Position);
    crba_from_kinematics(model, data);
    &data.mass_matrix
}

/// CRBA on the poses and motion subspaces already in `data`.
fn crba_from_kinematics<T: Scalar>(model: &Model, data: &mut Data<T>) {
    let nv = model.nv();
    // Spatial inertia of each body about the ground origin: (m, h = m c, I_O).
    for b in 1..model.bodies.len() {
        let x = data.world_from_body[b];
        let m = data.body_mass[b];
        let c = x.apply_point_f64(&data.body_com[b]);
        let i_w = x
            .rotation
            .mul_mat_f64(&data.body_inertia[b])
            .mul_mat(&x.rotation.transpose());
        let cc = c.norm_squared();
        let mut i_o = i_w;
        for r in 0..3 {
            for k in 0..3 {
                let delta = if r == k { cc } else { T::zero() };
                i_o.m[r][k] += (delta - c[r] * c[k]) * m;
            }
        }
        data.composite_mass[b] = T::from_f64(m);
        data.composite_first_moment[b] = c.scale_f64(m);
        data.composite_inertia[b] = i_o;
    }
    for joint in model.joints.iter().rev() {
        let (b, p) = (joint.child.0, joint.parent.0);
        if p != 0 {
            let (m, h, i) = (
                data.composite_mass[b],
                data.composite_first_moment[b],
                data.composite_inertia[b],
            );
            data.composite_mass[p] += m;
            data.composite_first_moment[p] += h;
            data.composite_inertia[p] = data.composite_inertia[p] + i;
        }
    }
    for e in data.mass_matrix.iter_mut() {
        *e = T::zero();
    }
    for joint in model.joints.iter() {
        let b = joint.child.0;
        let (m, h, i) = (
            data.composite_mass[b],
            data.composite_first_moment[b],
            data.composite_inertia[b],
        );
        for ck in &joint.coordinates {
            let s = data.motion_subspace[ck.0];
            // F = I_c S: moment I_O ω + h × v, force m v + ω × h.
            let fa = i.mul_vec(&s.angular) + h.cross(&s.linear);
            let fl = s.linear.scale(m) + s.angular.cross(&h);
            let mut body = b;
            while let Some(jl) = model.bodies[body].joint {
                for cl in &model.joints[jl.0].coordinates {
                    let sl: &Motion<T> = &data.motion_subspace[cl.0];
                    let v = sl.angular.dot(&fa) + sl.linear.dot(&fl);
                    data.mass_matrix[ck.0 * nv + cl.0] = v;
                    data.mass_matrix[cl.0 * nv + ck.0] = v;
                }
                body = model.joints[jl.0].parent.0;
            }
        }
    }
}

/// Forward dynamics: u̇ (dim `nv`, into `data.udot`, returned) from M u̇ = τ − c(q, u) + g(q) +
/// Jᵀ f_ext, with M from [`crba`] and its Cholesky factor.
pub fn forward_dynamics<'d, T: Scalar>(
    model: &Model,
    data: &'d mut Data<T>,
    q: &[T],
    u: &[T],
    tau: &[T],
    ext: &[ExternalWrench<T>],
) -> Result<&'d [T], DynamicsError> {
    let nv = model.nv();
    assert!(
        tau.len() == nv,
        "tau has length {}, the model needs {nv}",
        tau.len()
    );
    // Bias forces with u̇ = 0; the position-level results are shared with CRBA.
    let zero = std::mem::take(&mut data.zero_nv);
    kinematics_pass(model, data, q, u, &zero, Level::Acceleration);
    data.zero_nv = zero;
    body_wrenches(model, data, ext, true);
    project_subtree_wrenches(model, data);
    for ((a, t), bias) in data.udot.iter_mut().zip(tau).zip(&data.tau) {
        *a = *t - *bias;
    }
    crba_from_kinematics(model, data);
    // Cholesky M = L Lᵀ of a copy, then two triangular solves for u̇.
    data.factor.copy_from_slice(&data.mass_matrix);
    spatial::linalg::cholesky_solve(&mut data.factor, nv, &mut data.udot).map_err(
        |(index, pivot)| DynamicsError::NonPositivePivot {
            index,
            coordinate: model.coordinates[index].name.clone(),
            pivot,
        },
    )?;
    Ok(&data.udot)
}

/// Workspace and result of [`inverse_dynamics_jacobian`], with `N` dual directions per pass.
#[derive(Clone, Debug)]
pub struct InverseDynamicsJacobian<const N: usize> {
    dual: Data<Dual<N>>,
    plain: Data<f64>,
    q: Vec<Dual<N>>,
    u: Vec<Dual<N>>,
    udot: Vec<Dual<N>>,
    ext: Vec<ExternalWrench<Dual<N>>>,
    /// τ at the point (dim nv).
    pub tau: Vec<f64>,
    /// ∂τ/∂q, row-major nv×nq.
    pub dtau_dq: Vec<f64>,
    /// ∂τ/∂u, row-major nv×nv.
    pub dtau_du: Vec<f64>,
    /// ∂τ/∂u̇ = M(q), row-major nv×nv (from CRBA: τ is linear in u̇).
    pub dtau_dudot: Vec<f64>,
}

impl<const N: usize> InverseDynamicsJacobian<N> {
    pub fn new(model: &Model) -> Self {
        let (nq, nv) = (model.nq(), model.nv());
        Self {
            dual: Data::new(model),
            plain: Data::new(model),
            q: vec![Dual::constant(0.0); nq],
            u: vec![Dual::constant(0.0); nv],
            udot: vec![Dual::constant(0.0); nv],
            ext: Vec::new(),
            tau: vec![0.0; nv],
            dtau_dq: vec![0.0; nv * nq],
            dtau_du: vec![0.0; nv * nv],
            dtau_dudot: vec![0.0; nv * nv],
        }
    }
}

/// τ(q, u, u̇) and its Jacobians ∂τ/∂q, ∂τ/∂u (forward-mode duals in column chunks of `N`,
/// exact) and ∂τ/∂u̇ = M (CRBA, not differentiated). Results in `jac`'s public fields; the
/// loads `ext` are held fixed in ground. Allocation-free after the first call with a given
/// number of loads.
pub fn inverse_dynamics_jacobian<const N: usize>(
    model: &Model,
    jac: &mut InverseDynamicsJacobian<N>,
    q: &[f64],
    u: &[f64],
    udot: &[f64],
    ext: &[ExternalWrench<f64>],
) {
    let (nq, nv) = (model.nq(), model.nv());
    jac.ext.clear();
    jac.ext.extend(ext.iter().map(|e| e.cast::<Dual<N>>()));
    for (d, &x) in jac.u.iter_mut().zip(u) {
        *d = Dual::constant(x);
    }
    for (d, &x) in jac.udot.iter_mut().zip(udot) {
        *d = Dual::constant(x);
    }
    // Columns of ∂τ/∂q, N at a time.
    for start in (0..nq).step_by(N) {
        seed_chunk(&mut jac.q, q, start);
        let tau = rnea(model, &mut jac.dual, &jac.q, &jac.u, &jac.udot, &jac.ext);
        for (r, t) in tau.iter().enumerate() {
            let row = &mut jac.dtau_dq[r * nq + start..r * nq + (start + N).min(nq)];
            row.copy_from_slice(&t.eps[..row.len()]);
            jac.tau[r] = t.re;
        }
    }
    // ∂τ/∂u̇ = M from CRBA; its f64 position pass also serves the ∂τ/∂u columns below, where
    // only speeds carry derivatives. The speed stage knows the velocity-product terms of
    // forward CustomJoint-like (one coordinate per axis), Ball and Free mobilizers; a model
    // with an Ellipsoid, a reversed joint or a multi-coordinate axis takes the full dual RNEA
    // with constant q instead.
    crba(model, &mut jac.plain, q);
    jac.dtau_dudot.copy_from_slice(&jac.plain.mass_matrix);
    let speed_stage = model.joints.iter().all(|j| {
        !j.reversed
            && match &j.kind {
                JointKind::Spatial(st) => st
                    .rotations
                    .iter()
                    .chain(&st.translations)
                    .all(|ax| ax.multivariate.is_none()),
                JointKind::Ellipsoid { .. } => false,
                _ => true,
            }
    });
    if !speed_stage {
        for (d, &x) in jac.q.iter_mut().zip(q) {
            *d = Dual::constant(x);
        }
    }
    for start in (0..nv).step_by(N) {
        seed_chunk(&mut jac.u, u, start);
        if speed_stage {
            rnea_speed_stage(model, &jac.plain, &mut jac.dual, &jac.u, &jac.udot, ext);
        } else {
            rnea(model, &mut jac.dual, &jac.q, &jac.u, &jac.udot, &jac.ext);
        }
        for (r, t) in jac.dual.tau.iter().enumerate() {
            let row = &mut jac.dtau_du[r * nv + start..r * nv + (start + N).min(nv)];
            row.copy_from_slice(&t.eps[..row.len()]);
        }
    }
}

/// Duals of `x`, with entries `start..start + N` seeded as directions `0..N`.
fn seed_chunk<const N: usize>(d: &mut [Dual<N>], x: &[f64], start: usize) {
    for (i, (di, &xi)) in d.iter_mut().zip(x).enumerate() {
        *di = if (start..start + N).contains(&i) {
            Dual::variable(xi, i - start)
        } else {
            Dual::constant(xi)
        };
    }
}

/// `a × b` for a generic `a` and a constant `b`.
#[inline(always)]
fn cross_tf<T: Scalar>(a: &Vec3<T>, b: &Vec3<f64>) -> Vec3<T> {
    Vec3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

/// `Rᵀ v` for a constant rotation.
#[inline(always)]
fn tr_mul<T: Scalar>(r: &Mat3<f64>, v: &Vec3<T>) -> Vec3<T> {
    r.transpose().mul_generic(v)
}

#[inline(always)]
fn dot_ft<T: Scalar>(a: &Vec3<f64>, b: &Vec3<T>) -> T {
    b.x * a.x + b.y * a.y + b.z * a.z
}

/// RNEA with every position-level quantity taken from `pos` (an f64 kinematics pass at the
/// same q, e.g. by [`crba`]): only speeds, accelerations and wrenches are of type `T`, so a
/// dual seeding of `u` costs about a third of a full dual RNEA. Writes `out.tau`; the same
/// equations as [`rnea`] (the unit tests check both give the same τ and ∂τ/∂u).
fn rnea_speed_stage<T: Scalar>(
    model: &Model,
    pos: &Data<f64>,
    out: &mut Data<T>,
    u: &[T],
    udot: &[T],
    ext: &[ExternalWrench<f64>],
) {
    for (ji, joint) in model.joints.iter().enumerate() {
        let (p, b) = (joint.parent.0, joint.child.0);
        let p_m = pos.joint_point[ji];
        let (mut w_rel, mut v_rel) = (Vec3::zero(), Vec3::zero());
        let (mut wdot_rel, mut vdot_rel) = (Vec3::zero(), Vec3::zero());
        for c in &joint.coordinates {
            let s = &pos.motion_subspace[c.0];
            let jw = s.angular;
            let jv = s.linear - p_m.cross(&jw);
            w_rel += Vec3::from_f64_scaled(&jw, u[c.0]);
            v_rel += Vec3::from_f64_scaled(&jv, u[c.0]);
            wdot_rel += Vec3::from_f64_scaled(&jw, udot[c.0]);
            vdot_rel += Vec3::from_f64_scaled(&jv, udot[c.0]);
        }
        let (mut bias_w, mut bias_v) = (Vec3::zero(), Vec3::zero());
        if let JointKind::Spatial(st) = &joint.kind {
            let plan = &pos.plans[ji];
            let mut w_partial: Vec3<T> = Vec3::zero();
            for k in 0..3 {
                let Some(c) = st.rotations[k].coordinate else {
                    continue;
                };
                if plan.rotations[k] == AxisPlan::Skip {
                    continue;
                }
                let e = &pos.axis_direction[ji][k];
                let thdot = u[c.0] * pos.axis_d1[ji][k];
                bias_w += cross_tf(&w_partial, e).scale(thdot)
                    + Vec3::from_f64_scaled(e, u[c.0] * u[c.0] * pos.axis_d2[ji][k]);
                w_partial += Vec3::from_f64_scaled(e, thdot);
            }
            for k in 0..3 {
                let Some(c) = st.translations[k].coordinate else {
                    continue;
                };
                let e = &pos.axis_direction[ji][k + 3];
                bias_v += Vec3::from_f64_scaled(e, u[c.0] * u[c.0] * pos.axis_d2[ji][k + 3]);
            }
        }
        let r_pm = p_m - pos.world_from_body[p].translation;
        let r_mb = pos.world_from_body[b].translation - p_m;
        let (w_p, v_p) = (out.angular_velocity[p], out.linear_velocity[p]);
        let w_b = w_p + w_rel;
        let v_m = v_p + cross_tf(&w_p, &r_pm) + v_rel;
        out.angular_velocity[b] = w_b;
        out.linear_velocity[b] = v_m + cross_tf(&w_b, &r_mb);
        let (al_p, a_p) = (out.angular_acceleration[p], out.linear_acceleration[p]);
        let al_b = al_p + w_p.cross(&w_rel) + wdot_rel + bias_w;
        let a_m = a_p
            + cross_tf(&al_p, &r_pm)
            + w_p.cross(&cross_tf(&w_p, &r_pm))
            + w_p.cross(&v_rel).scale_f64(2.0)
            + vdot_rel
            + bias_v;
        out.angular_acceleration[b] = al_b;
        out.linear_acceleration[b] =
            a_m + cross_tf(&al_b, &r_mb) + w_b.cross(&cross_tf(&w_b, &r_mb));
    }
    let gravity = Vec3::<T>::from_f64(model.gravity);
    for b in 1..model.bodies.len() {
        let x = &pos.world_from_body[b];
        let r = x.rotation.mul_vec(&pos.body_com[b]);
        let c_w = r + x.translation;
        let (w, al) = (out.angular_velocity[b], out.angular_acceleration[b]);
        let a_c =
            out.linear_acceleration[b] + cross_tf(&al, &r) + w.cross(&cross_tf(&w, &r)) - gravity;
        let wb = tr_mul(&x.rotation, &w);
        let alb = tr_mul(&x.rotation, &al);
        let i = &pos.body_inertia[b];
        let n_c = x
            .rotation
            .mul_generic(&(i.mul_generic(&alb) + wb.cross(&i.mul_generic(&wb))));
        let f = a_c.scale_f64(pos.body_mass[b]);
        out.subtree_force[b] = f;
        out.subtree_moment[b] = n_c - cross_tf(&f, &c_w);
    }
    out.subtree_force[0] = Vec3::zero();
    out.subtree_moment[0] = Vec3::zero();
    for e in ext {
        let b = e.body.0;
        out.subtree_force[b] -= Vec3::from_f64(e.force_in_world);
        out.subtree_moment[b] -=
            Vec3::from_f64(e.point_in_world.cross(&e.force_in_world) + e.torque_in_world);
    }
    for joint in model.joints.iter().rev() {
        let b = joint.child.0;
        let (n, f) = (out.subtree_moment[b], out.subtree_force[b]);
        for c in &joint.coordinates {
            let s = &pos.motion_subspace[c.0];
            out.tau[c.0] = dot_ft(&s.angular, &n) + dot_ft(&s.linear, &f);
        }
        let p = joint.parent.0;
        out.subtree_moment[p] += n;
        out.subtree_force[p] += f;
    }
}

/// Measured times (seconds per call).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchTimes {
    /// Mean over the timed calls.
    pub mean: f64,
    /// Fastest batch mean; batches are short (tens of µs) so that the best one ran without
    /// preemption, which makes it the figure to read on a loaded machine.
    pub best: f64,
    pub calls: usize,
}

/// A deterministic state: every coordinate near its default, speeds and accelerations O(1).
fn bench_state(model: &Model) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = model.nq();
    let q = (0..n)
        .map(|i| model.coordinates[i].default_value + 0.1 * ((i as f64) * 0.7).sin())
        .collect();
    let u = (0..n).map(|i| 0.5 * ((i as f64) * 1.3).cos()).collect();
    let a = (0..n).map(|i| 2.0 * ((i as f64) * 0.4).sin()).collect();
    (q, u, a)
}

fn time_batches(batches: usize, per_batch: usize, mut f: impl FnMut()) -> BenchTimes {
    let mut total = 0.0;
    let mut best = f64::INFINITY;
    for _ in 0..batches {
        let t0 = std::time::Instant::now();
        for _ in 0..per_batch {
            f();
        }
        let dt = t0.elapsed().as_secs_f64() / per_batch as f64;
        total += dt;
        best = best.min(dt);
    }
    BenchTimes {
        mean: total / batches as f64,
        best,
        calls: batches * per_batch,
    }
}

/// Benchmark of f64 [`rnea`] on `model` (for `sprintsim bench`): `calls` timed calls after a
/// warm-up, in batches of 16.
pub fn bench_inverse_dynamics(model: &Model, calls: usize) -> BenchTimes {
    let (q, u, a) = bench_state(model);
    let mut data = Data::<f64>::new(model);
    let per_batch = 16;
    for _ in 0..1000 {
        rnea(model, &mut data, &q, &u, &a, &[]);
    }
    time_batches((calls / per_batch).max(1), per_batch, || {
        let tau = rnea(model, &mut data, std::hint::black_box(&q), &u, &a, &[]);
        std::hint::black_box(tau);
    })
}

/// Benchmark of [`inverse_dynamics_jacobian`] (for `sprintsim bench`): `calls` timed calls,
/// each its own batch. 13-wide duals: three chunks per Jacobian on a 37-coordinate model, the
/// fastest of the widths 4, 8, 10, 13 and 19 measured on the sprinter.
pub fn bench_inverse_dynamics_jacobian(model: &Model, calls: usize) -> BenchTimes {
    let (q, u, a) = bench_state(model);
    let mut jac = InverseDynamicsJacobian::<13>::new(model);
    for _ in 0..10 {
        inverse_dynamics_jacobian(model, &mut jac, &q, &u, &a, &[]);
    }
    time_batches(calls.max(1), 1, || {
        inverse_dynamics_jacobian(model, &mut jac, std::hint::black_box(&q), &u, &a, &[]);
        std::hint::black_box(&jac.dtau_dq);
    })
}

#[cfg(test)]
mod tests {
    use super::super::test_models::{mixed_tree, single_free_body};
    use super::super::{forward_kinematics, forward_kinematics_position, station_velocity};
    use super::*;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    fn random_state(model: &Model, rng: &mut StdRng) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let n = model.nq();
        let mut r = |s: f64| (0..n).map(|_| rng.gen_range(-s..s)).collect::<Vec<_>>();
        (r(1.0), r(2.0), r(3.0))
    }

    fn loads(model: &Model) -> Vec<ExternalWrench<f64>> {
        vec![
            ExternalWrench {
                body: model.body_id("calcn").unwrap(),
                force_in_world: Vec3::new(30.0, 700.0, -12.0),
                point_in_world: Vec3::new(0.3, 0.01, 0.1),
                torque_in_world: Vec3::new(0.0, 2.5, 0.0),
            },
            ExternalWrench {
                body: model.body_id("ball").unwrap(),
                force_in_world: Vec3::new(-5.0, 3.0, 1.0),
                point_in_world: Vec3::new(1.0, 2.0, -0.5),
                torque_in_world: Vec3::new(0.1, 0.0, -0.3),
            },
        ]
    }

    /// Dual Jacobians of RNEA equal central differences (step 1e-6 on f64 RNEA of O(100) N·m
    /// values: truncation ~1e-9, round-off ~1e-8; tolerance 1e-5 absolute + 1e-6 relative).
    #[test]
    fn jacobian_matches_central_differences_and_mass_matrix() {
        let model = mixed_tree();
        let ext = loads(&model);
        let mut rng = StdRng::seed_from_u64(0);
        let mut data = Data::<f64>::new(&model);
        let mut jac = InverseDynamicsJacobian::<4>::new(&model);
        let (nq, nv) = (model.nq(), model.nv());
        for _ in 0..3 {
            let (q, u, a) = random_state(&model, &mut rng);
            inverse_dynamics_jacobian(&model, &mut jac, &q, &u, &a, &ext);
            let tau0 = rnea(&model, &mut data, &q, &u, &a, &ext).to_vec();
            for (r, t0) in tau0.iter().enumerate() {
                assert!((jac.tau[r] - t0).abs() < 1e-10 * (1.0 + t0.abs()));
                // The speed-derivative stage (f64 positions) reproduces τ itself too.
                let speed_stage = jac.dual.tau[r].re;
                assert!((speed_stage - t0).abs() < 1e-10 * (1.0 + t0.abs()));
            }
            let h = 1e-6;
            for (which, x) in [(0, &q), (1, &u), (2, &a)] {
                let n = if which == 0 { nq } else { nv };
                for k in 0..n {
                    let mut xp = x.clone();
                    let mut xm = x.clone();
                    xp[k] += h;
                    xm[k] -= h;
                    let eval = |d: &mut Data<f64>, xx: &Vec<f64>| match which {
                        0 => rnea(&model, d, xx, &u, &a, &ext).to_vec(),
                        1 => rnea(&model, d, &q, xx, &a, &ext).to_vec(),
                        _ => rnea(&model, d, &q, &u, xx, &ext).to_vec(),
                    };
                    let tp = eval(&mut data, &xp);
                    let tm = eval(&mut data, &xm);
                    for r in 0..nv {
                        let fd = (tp[r] - tm[r]) / (2.0 * h);
                        let exact = match which {
                            0 => jac.dtau_dq[r * nq + k],
                            1 => jac.dtau_du[r * nv + k],
                            _ => jac.dtau_dudot[r * nv + k],
                        };
                        assert!(
                            (fd - exact).abs() < 1e-5 + 1e-6 * exact.abs(),
                            "d tau[{r}] / d x{which}[{k}]: dual {exact}, fd {fd}"
                        );
                    }
                }
            }
        }
    }

    /// Forward dynamics inverts inverse dynamics: u̇ = FD(q, u, ID(q, u, u̇)) to 1e-9 (the mass
    /// matrix condition number of this tree is ~1e4, so 1e-12·κ·|u̇| bounds the round-off).
    #[test]
    fn forward_dynamics_inverts_inverse_dynamics() {
        let model = mixed_tree();
        let ext = loads(&model);
        let mut rng = StdRng::seed_from_u64(1);
        let mut data = Data::<f64>::new(&model);
        for _ in 0..5 {
            let (q, u, a) = random_state(&model, &mut rng);
            let tau = rnea(&model, &mut data, &q, &u, &a, &ext).to_vec();
            let udot = forward_dynamics(&model, &mut data, &q, &u, &tau, &ext).unwrap();
            for k in 0..model.nv() {
                assert!(
                    (udot[k] - a[k]).abs() < 1e-9,
                    "coordinate {k}: {} vs {}",
                    udot[k],
                    a[k]
                );
            }
            // The mass matrix is symmetric positive definite: uᵀ M u = 2 × kinetic energy.
            let m = crba(&model, &mut data, &q).to_vec();
            let n = model.nv();
            let utmu: f64 = (0..n)
                .map(|i| (0..n).map(|j| u[i] * m[i * n + j] * u[j]).sum::<f64>())
                .sum();
            forward_kinematics(&model, &mut data, &q, &u);
            let mut ke2 = 0.0;
            for (b, body) in model.bodies.iter().enumerate().skip(1) {
                let vc = station_velocity(&data, BodyId(b), &body.mass_center);
                let r = data.world_from_body[b].rotation;
                let wb = r.tr_mul_vec(&data.angular_velocity[b]);
                ke2 += body.mass * vc.norm_squared() + wb.dot(&body.inertia.mul_vec(&wb));
            }
            assert!(
                (utmu - ke2).abs() < 1e-9 * ke2.abs().max(1.0),
                "uᵀMu {utmu} vs 2T {ke2}"
            );
        }
    }

    /// A free body with no force has the vertical translation accelerating at g (exactly: the
    /// translational axes are ground-fixed), rotations unaccelerated when at rest.
    #[test]
    fn free_fall_accelerates_at_g() {
        let model = single_free_body();
        let mut data = Data::<f64>::new(&model);
        let q = [0.3, -0.2, 1.1, 0.5, 1.0, -0.4];
        let u = [0.0; 6];
        let udot = forward_dynamics(&model, &mut data, &q, &u, &[0.0; 6], &[])
            .unwrap()
            .to_vec();
        for (k, a) in udot.iter().enumerate() {
            let expect = if k == 4 { -9.80665 } else { 0.0 };
            assert!((a - expect).abs() < 1e-12, "udot[{k}] = {a}");
        }
        // And holding it still takes m·g upward on ty and nothing else at zero rotation.
        let tau = rnea(&model, &mut data, &[0.0; 6], &u, &[0.0; 6], &[]).to_vec();
        assert!((tau[4] - 5.0 * 9.80665).abs() < 1e-12);
        forward_kinematics_position(&model, &mut data, &q);
        assert!((data.world_from_body[1].translation.y - 1.0).abs() < 1e-15);
    }

    /// A singular mass matrix (massless leaf body) is reported, not a NaN.
    #[test]
    fn massless_leaf_is_an_error() {
        let mut model = mixed_tree();
        let k = model.body_id("marker_plate").unwrap().0 - 1;
        model.bodies[k].mass = 0.0; // toes
        model.bodies[k].inertia = spatial::Mat3::zero();
        model.bodies[k + 1].mass = 0.0;
        model.bodies[k + 1].inertia = spatial::Mat3::zero();
        let mut data = Data::<f64>::new(&model);
        let n = model.nv();
        let r = forward_dynamics(
            &model,
            &mut data,
            &vec![0.1; n],
            &vec![0.0; n],
            &vec![0.0; n],
            &[],
        );
        assert!(
            matches!(r, Err(DynamicsError::NonPositivePivot { .. })),
            "{r:?}"
        );
    }
}
