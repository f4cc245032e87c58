//! The optimal control problem of the 2018 abstract: states q, q̇ of every coordinate, one ideal
//! torque per coordinate (pelvis residuals included), the contact-sphere centres and the common
//! stiffness and dissipation as static parameters, tracking of q, q̇ and GRF plus squared
//! torques.
//!
//! **Dynamics form.** *Implicit* (default of the example study): q̈ is a control and the
//! inverse-dynamics residual M(q) q̈ + c(q, q̇) − Jᵀ F_contact − τ = 0 is a path constraint at
//! every node (one recursive Newton–Euler pass per evaluation, no factorisation), with the
//! trivial dynamics ẋ = (q̇, q̈). *Explicit* (the abstract's): ẋ = (q̇, M⁻¹(τ + Jᵀ F − c)),
//! which needs the mass matrix and its Cholesky factor inside every dual-number pass, so its
//! derivatives cost several times more.
//!
//! **GRF as controls.** Each foot's resultant force is a control bounded by ±`grf_max_n` and tied
//! to the contact model by a path constraint (F_foot(q, q̇, p) − u_GRF = 0), so the GRF tracking
//! term depends on three variables only and the per-node Jacobian keeps its sparsity.
//!
//! **Objective** (time-averaged, each term a separate integral so that the per-node Jacobian has
//! no dense rows):
//! J = 1/T ∫ [ w_q/n Σᵢ ((qᵢ − q̂ᵢ)/rᵢ)² + w_v/n Σᵢ ((q̇ᵢ − q̂̇ᵢ)/ṙᵢ)²
//!           + w_F/(3 n_feet) Σ_c a_c ((F_c − F̂_c)/BW)² + w_τ/n Σᵢ (τᵢ/τ_maxᵢ)² ] dt,
//! with rᵢ, ṙᵢ the data ranges over the window (floored at 0.01 and 0.1; ṙᵢ replaced by one
//! common scale per motion type where the study gives `weights.speed_error_scale`), a_c the
//! study's factor of the component's axis (`weights.grf_axis_factors`), BW the body weight,
//! τ_max the torque or force bound (2022 paper's normalisation of tracking terms by data range).

use super::experiment::{is_rotational, Experiment, MIN_POSITION_RANGE, MIN_SPEED_RANGE};
use crate::residuals::ResidualScale;
use crate::study::{DynamicsForm, Foot, ResidualMode, Study};
use model::contact::{
    smooth_sphere_half_space_force, HalfSpace, SmoothContactParameters, SphereKinematics,
};
use model::multibody::{
    forward_dynamics, forward_kinematics, rnea, station_position, station_velocity, Data,
    ExternalWrench,
};
use ocp::{Bounds, FinalTime, Guess, OcpFunctions, OcpProblem, Point};
use spatial::{Scalar, Vec3};

/// Which contact parameters are design variables.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeContact {
    pub positions: bool,
    pub stiffness: bool,
    pub dissipation: bool,
}

/// The tracking problem's functions ([`OcpFunctions`]) over an [`Experiment`].
pub struct TrackingFunctions<'e> {
    pub exp: &'e Experiment,
    pub form: DynamicsForm,
    pub free: FreeContact,
    id: ocp::WorkspaceId,
    nq: usize,
    n_feet: usize,
    /// Per coordinate: 1/rᵢ, 1/ṙᵢ, 1/τ_maxᵢ.
    inv_q_range: Vec<f64>,
    inv_qdot_range: Vec<f64>,
    inv_tau_max: Vec<f64>,
    /// Weights with their 1/(T n) factors; `None` drops the term.
    w_q: Option<f64>,
    w_v: Option<f64>,
    w_f: Option<f64>,
    /// Per GRF axis (x fore–aft, y vertical, z medio-lateral): the study's `grf_axis_factors`.
    grf_axis_factors: [f64; 3],
    w_tau: Option<f64>,
    /// `[residuals] mode = "penalised"`: the weight with its 1/(T n) factor, and each pelvis
    /// coordinate with 1/threshold.
    w_residual: Option<f64>,
    inv_residual_threshold: Vec<(usize, f64)>,
    /// What the Hicks thresholds scale with (also the report's verdict).
    pub residual_scale: ResidualScale,
    /// Bounds of each coordinate's actuator (the pelvis's set by the residual mode).
    pub tau_bounds: Vec<Bounds>,
    /// Index of the first parameter of each free group.
    p_positions: usize,
    p_stiffness: usize,
    p_dissipation: usize,
}

/// Per-thread evaluation workspace (Data and the contact wrenches), one per scalar type.
struct Workspace<T> {
    data: Data<T>,
    ext: Vec<ExternalWrench<T>>,
    foot: Vec<Vec3<T>>,
}

/// Output rows of the integrand, in order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integral {
    Coordinate(usize),
    Speed(usize),
    Grf {
        foot: usize,
        axis: usize,
    },
    Torque(usize),
    /// The penalty of a pelvis residual (`penalised` mode), by coordinate.
    Residual(usize),
}

impl<'e> TrackingFunctions<'e> {
    pub fn new(exp: &'e Experiment, study: &Study) -> Self {
        let nq = exp.nq();
        let floor = |lo: &[f64], hi: &[f64], min: f64| -> Vec<f64> {
            lo.iter()
                .zip(hi)
                .map(|(a, b)| 1.0 / (b - a).max(min))
                .collect()
        };
        let b = &study.bounds;
        let inv_tau_max = (0..nq)
            .map(|i| {
                1.0 / if is_rotational(&exp.model, i) {
                    b.torque_max_nm
                } else {
                    b.force_max_n
                }
            })
            .collect();
        let duration = exp.window.1 - exp.window.0;
        let n_feet = exp.feet.len();
        let w = &study.weights;
        let per = |weight: f64, n: usize| (weight > 0.0).then(|| weight / (duration * n as f64));
        let free = FreeContact {
            positions: study.contact.free.positions,
            stiffness: study.contact.free.stiffness,
            dissipation: study.contact.free.dissipation,
        };
        let ns = exp.contact.spheres.len();
        let p_stiffness = if free.positions { 3 * ns } else { 0 };
        let pelvis = exp.pelvis_coordinates();
        let scale = exp.residual_scale();
        let r = &study.residuals;
        let hicks = |i: usize| {
            if is_rotational(&exp.model, i) {
                (scale.moment_threshold_nm(), r.moment_max_nm)
            } else {
                (scale.force_threshold_n(), r.force_max_n)
            }
        };
        let tau_bounds = (0..nq)
            .map(|i| {
                let joint = if is_rotational(&exp.model, i) {
                    b.torque_max_nm
                } else {
                    b.force_max_n
                };
                if !pelvis.contains(&i) {
                    return Bounds::new(-joint, joint);
                }
                match r.mode {
                    ResidualMode::Free => Bounds::new(-joint, joint),
                    ResidualMode::Penalised => {
                        let (threshold, bound) = hicks(i);
                        let m = bound.unwrap_or(threshold);
                        Bounds::new(-m, m)
                    }
                    ResidualMode::None => Bounds::fixed(0.0),
                }
            })
            .collect();
        let (w_residual, inv_residual_threshold) = match r.mode {
            ResidualMode::Penalised => (
                per(r.weight, pelvis.len()),
                pelvis.iter().map(|&i| (i, 1.0 / hicks(i).0)).collect(),
            ),
            _ => (None, Vec::new()),
        };
        let p_dissipation = p_stiffness + usize::from(free.stiffness);
        TrackingFunctions {
            exp,
            form: study.transcription.dynamics,
            free,
            id: ocp::WorkspaceId::new(),
            nq,
            n_feet,
            inv_q_range: floor(&exp.q_min, &exp.q_max, MIN_POSITION_RANGE),
            inv_qdot_range: match w.speed_error_scale {
                Some([rotational, translational]) => (0..nq)
                    .map(|i| {
                        1.0 / if is_rotational(&exp.model, i) {
                            rotational
                        } else {
                            translational
                        }
                    })
                    .collect(),
                None => floor(&exp.qdot_min, &exp.qdot_max, MIN_SPEED_RANGE),
            },
            inv_tau_max,
            w_q: per(w.kinematics, nq),
            w_v: per(w.velocities, nq),
            w_f: if n_feet > 0 {
                per(w.grf, 3 * n_feet)
            } else {
                None
            },
            grf_axis_factors: w.grf_axis_factors,
            w_tau: per(w.torques, nq),
            w_residual,
            inv_residual_threshold,
            residual_scale: scale,
            tau_bounds,
            p_positions: 0,
            p_stiffness,
            p_dissipation,
        }
    }

    /// The integrand rows, in the order of [`OcpProblem::integrals`].
    pub fn integrals(&self) -> Vec<Integral> {
        let mut v = Vec::new();
        if self.w_q.is_some() {
            v.extend((0..self.nq).map(Integral::Coordinate));
        }
        if self.w_v.is_some() {
            v.extend((0..self.nq).map(Integral::Speed));
        }
        if self.w_f.is_some() {
            for foot in 0..self.n_feet {
                v.extend((0..3).map(|axis| Integral::Grf { foot, axis }));
            }
        }
        if self.w_tau.is_some() {
            v.extend((0..self.nq).map(Integral::Torque));
        }
        if self.w_residual.is_some() {
            v.extend(
                self.inv_residual_threshold
                    .iter()
                    .map(|&(i, _)| Integral::Residual(i)),
            );
        }
        v
    }

    fn implicit(&self) -> bool {
        self.form == DynamicsForm::Implicit
    }

    /// Offset of the GRF controls.
    fn grf_control(&self) -> usize {
        if self.implicit() {
            2 * self.nq
        } else {
            self.nq
        }
    }

    /// Contact parameters with the free ones read from `p`.
    pub fn contact_parameters<T: Scalar>(&self, p: &[T]) -> SmoothContactParameters<T> {
        let mut c = self.exp.contact.parameters.cast::<T>();
        if self.free.stiffness {
            c.stiffness = p[self.p_stiffness];
        }
        if self.free.dissipation {
            c.dissipation = p[self.p_dissipation];
        }
        c
    }

    /// Centre of sphere `s` in its body frame.
    pub fn sphere_location<T: Scalar>(&self, s: usize, p: &[T]) -> Vec3<T> {
        if self.free.positions {
            let k = self.p_positions + 3 * s;
            Vec3::new(p[k], p[k + 1], p[k + 2])
        } else {
            Vec3::from_f64(Vec3::from_array(self.exp.contact.spheres[s].location))
        }
    }

    fn with_workspace<T: Scalar, R>(&self, f: impl FnOnce(&mut Workspace<T>) -> R) -> R {
        ocp::with_thread_workspace(
            self.id,
            || {
                let model = &self.exp.model;
                let ns = self.exp.contact.spheres.len();
                Workspace::<T> {
                    data: Data::new(model),
                    ext: Vec::with_capacity(ns),
                    foot: vec![Vec3::zero(); self.n_feet],
                }
            },
            f,
        )
    }

    /// Sphere wrenches into `ws.ext` and each foot's resultant force into `ws.foot`, after a
    /// kinematics pass at (q, q̇).
    fn contact<T: Scalar>(&self, ws: &mut Workspace<T>, q: &[T], qdot: &[T], p: &[T]) {
        let model = &self.exp.model;
        forward_kinematics(model, &mut ws.data, q, qdot);
        let params = self.contact_parameters(p);
        let floor = HalfSpace::floor_y(T::from_f64(self.exp.contact.floor_height_m));
        ws.ext.clear();
        for f in ws.foot.iter_mut() {
            *f = Vec3::zero();
        }
        for (s, sphere) in self.exp.contact.spheres.iter().enumerate() {
            let loc = self.sphere_location(s, p);
            let kin = SphereKinematics {
                centre_in_world: station_position(&ws.data, sphere.body, &loc),
                centre_velocity_in_world: station_velocity(&ws.data, sphere.body, &loc),
                angular_velocity_in_world: ws.data.angular_velocity[sphere.body.0],
                radius: T::from_f64(sphere.radius),
            };
            let force = smooth_sphere_half_space_force(&params, &kin, &floor);
            let foot = self
                .exp
                .feet
                .iter()
                .position(|f| *f == sphere.foot)
                .expect("feet lists every sphere's foot");
            ws.foot[foot] += force.force_in_world;
            ws.ext.push(ExternalWrench {
                body: sphere.body,
                force_in_world: force.force_in_world,
                point_in_world: force.point_in_world,
                torque_in_world: Vec3::zero(),
            });
        }
    }

    /// Per-foot forces at (q, q̇, p), f64 (for reports and guesses).
    pub fn foot_forces(&self, q: &[f64], qdot: &[f64], p: &[f64]) -> Vec<[f64; 3]> {
        self.with_workspace::<f64, _>(|ws| {
            self.contact(ws, q, qdot, p);
            ws.foot.iter().map(|f| f.to_array()).collect()
        })
    }

    /// Per-sphere wrenches at (q, q̇, p), f64: (force, point) in ground.
    pub fn sphere_forces(&self, q: &[f64], qdot: &[f64], p: &[f64]) -> Vec<([f64; 3], [f64; 3])> {
        self.with_workspace::<f64, _>(|ws| {
            self.contact(ws, q, qdot, p);
            ws.ext
                .iter()
                .map(|e| (e.force_in_world.to_array(), e.point_in_world.to_array()))
                .collect()
        })
    }

    /// Inverse-dynamics torques τ = M q̈ + c − Jᵀ F_contact at (q, q̇, q̈, p), f64.
    pub fn inverse_dynamics(&self, q: &[f64], qdot: &[f64], qddot: &[f64], p: &[f64]) -> Vec<f64> {
        self.with_workspace::<f64, _>(|ws| {
            self.contact(ws, q, qdot, p);
            let ext = std::mem::take(&mut ws.ext);
            let tau = rnea(&self.exp.model, &mut ws.data, q, qdot, qddot, &ext).to_vec();
            ws.ext = ext;
            tau
        })
    }
}

impl OcpFunctions for TrackingFunctions<'_> {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nq = self.nq;
        let (q, qdot) = (&pt.x[..nq], &pt.x[nq..2 * nq]);
        out[..nq].copy_from_slice(qdot);
        if self.implicit() {
            out[nq..2 * nq].copy_from_slice(&pt.u[nq..2 * nq]);
            return;
        }
        self.with_workspace::<T, _>(|ws| {
            self.contact(ws, q, qdot, pt.p);
            let ext = std::mem::take(&mut ws.ext);
            match forward_dynamics(&self.exp.model, &mut ws.data, q, qdot, &pt.u[..nq], &ext) {
                Ok(qddot) => out[nq..2 * nq].copy_from_slice(qddot),
                Err(_) => {
                    for o in &mut out[nq..2 * nq] {
                        *o = T::from_f64(f64::NAN);
                    }
                }
            }
            ws.ext = ext;
        });
    }

    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nq = self.nq;
        let (q, qdot) = (&pt.x[..nq], &pt.x[nq..2 * nq]);
        let g = self.grf_control();
        self.with_workspace::<T, _>(|ws| {
            self.contact(ws, q, qdot, pt.p);
            let mut row = 0;
            if self.implicit() {
                let ext = std::mem::take(&mut ws.ext);
                let qddot = &pt.u[nq..2 * nq];
                let tau = rnea(&self.exp.model, &mut ws.data, q, qdot, qddot, &ext);
                for i in 0..nq {
                    out[i] = tau[i] - pt.u[i];
                }
                ws.ext = ext;
                row = nq;
            }
            for (f, force) in ws.foot.iter().enumerate() {
                let force = force.to_array();
                for axis in 0..3 {
                    out[row + 3 * f + axis] = force[axis] - pt.u[g + 3 * f + axis];
                }
            }
        });
    }

    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nq = self.nq;
        let target = self.exp.targets_at(pt.t.re());
        let g = self.grf_control();
        let bw = 1.0 / self.exp.body_weight_n;
        let mut o = 0;
        if let Some(w) = self.w_q {
            for (i, inv_range) in self.inv_q_range.iter().enumerate() {
                let e = (pt.x[i] - target[i]) * *inv_range;
                out[o] = e * e * w;
                o += 1;
            }
        }
        if let Some(w) = self.w_v {
            for i in 0..nq {
                let e = (pt.x[nq + i] - target[nq + i]) * self.inv_qdot_range[i];
                out[o] = e * e * w;
                o += 1;
            }
        }
        if let Some(w) = self.w_f {
            for f in 0..self.n_feet {
                for axis in 0..3 {
                    let e = (pt.u[g + 3 * f + axis] - target[3 * nq + 3 * f + axis]) * bw;
                    out[o] = e * e * (w * self.grf_axis_factors[axis]);
                    o += 1;
                }
            }
        }
        if let Some(w) = self.w_tau {
            for i in 0..nq {
                let e = pt.u[i] * self.inv_tau_max[i];
                out[o] = e * e * w;
                o += 1;
            }
        }
        if let Some(w) = self.w_residual {
            for &(i, inv_threshold) in &self.inv_residual_threshold {
                let e = pt.u[i] * inv_threshold;
                out[o] = e * e * w;
                o += 1;
            }
        }
    }
}

/// Name of the torque control of coordinate `i` (OpenSim's inverse-dynamics labels).
pub fn torque_label(exp: &Experiment, i: usize) -> String {
    let c = &exp.model.coordinates[i].name;
    if is_rotational(&exp.model, i) {
        format!("{c}_moment")
    } else {
        format!("{c}_force")
    }
}

/// Name of the GRF control of a foot's component.
pub fn grf_label(foot: Foot, axis: usize) -> String {
    format!("grf{}_{}", foot.suffix(), ["x", "y", "z"][axis])
}

/// Names of the static parameters, in order.
pub fn parameter_names(exp: &Experiment, free: FreeContact) -> Vec<String> {
    let mut v = Vec::new();
    if free.positions {
        for s in &exp.contact.spheres {
            for axis in ["x", "y", "z"] {
                v.push(format!("{}_{axis}", s.name));
            }
        }
    }
    if free.stiffness {
        v.push("stiffness".into());
    }
    if free.dissipation {
        v.push("dissipation".into());
    }
    v
}

/// The initial parameter vector (the experiment's initial contact values).
pub fn initial_parameters(exp: &Experiment, free: FreeContact) -> Vec<f64> {
    let mut v = Vec::new();
    if free.positions {
        for s in &exp.contact.spheres {
            v.extend_from_slice(&s.location);
        }
    }
    if free.stiffness {
        v.push(exp.contact.parameters.stiffness);
    }
    if free.dissipation {
        v.push(exp.contact.parameters.dissipation);
    }
    v
}

/// The problem (bounds from the data, study bound rules) and its guess: the data (GRF controls
/// the measured forces), torques by inverse dynamics with the initial contact model at the
/// data, clamped inside their bounds.
pub fn build_problem(f: &TrackingFunctions<'_>, study: &Study) -> (OcpProblem, Guess) {
    let exp = f.exp;
    let nq = exp.nq();
    let (t0, t1) = exp.window;
    let mut p = OcpProblem::new(t0, FinalTime::Fixed(t1));
    let margin = study.bounds.state_margin;
    let widen = |lo: f64, hi: f64, min: f64, m: f64| {
        let r = (hi - lo).max(min);
        Bounds::new(lo - m * r, hi + m * r)
    };
    let names: Vec<&str> = exp
        .model
        .coordinates
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    for (i, name) in names.iter().enumerate() {
        let b = widen(exp.q_min[i], exp.q_max[i], MIN_POSITION_RANGE, margin);
        p.add_state(name, b, Bounds::FREE, Bounds::FREE);
    }
    for (i, name) in names.iter().enumerate() {
        let b = widen(exp.qdot_min[i], exp.qdot_max[i], MIN_SPEED_RANGE, margin);
        p.add_state(&format!("{name}_u"), b, Bounds::FREE, Bounds::FREE);
    }
    let tau_bounds = &f.tau_bounds;
    for (i, b) in tau_bounds.iter().enumerate() {
        p.add_control(&torque_label(exp, i), *b);
    }
    if f.implicit() {
        for (i, name) in names.iter().enumerate() {
            // q̈ within its data range widened by one range (at least 1 rad/s² or m/s²).
            let b = widen(exp.qddot_min[i], exp.qddot_max[i], 1.0, 1.0);
            p.add_control(&format!("{name}_accel"), b);
        }
    }
    let grf_bounds = Bounds::new(-study.bounds.grf_max_n, study.bounds.grf_max_n);
    for &foot in &exp.feet {
        for axis in 0..3 {
            p.add_control(&grf_label(foot, axis), grf_bounds);
        }
    }
    let pnames = parameter_names(exp, f.free);
    let p0 = initial_parameters(exp, f.free);
    let c = &study.contact.free;
    let mut k = 0;
    if f.free.positions {
        for s in &exp.contact.spheres {
            for axis in 0..3 {
                let h = c.position_box_m[axis];
                p.add_parameter(
                    &pnames[k],
                    Bounds::new(s.location[axis] - h, s.location[axis] + h),
                );
                k += 1;
            }
        }
    }
    if f.free.stiffness {
        p.add_parameter(
            &pnames[k],
            Bounds::new(c.stiffness_bounds[0], c.stiffness_bounds[1]),
        );
        k += 1;
    }
    if f.free.dissipation {
        p.add_parameter(
            &pnames[k],
            Bounds::new(c.dissipation_bounds[0], c.dissipation_bounds[1]),
        );
    }
    if f.implicit() {
        for name in &names {
            p.add_path_constraint(&format!("inverse_dynamics_{name}"), Bounds::fixed(0.0));
        }
    }
    for &foot in &exp.feet {
        for axis in 0..3 {
            p.add_path_constraint(
                &format!("contact_{}", grf_label(foot, axis)),
                Bounds::fixed(0.0),
            );
        }
    }
    for integral in f.integrals() {
        let name = match integral {
            Integral::Coordinate(i) => format!("track_{}", names[i]),
            Integral::Speed(i) => format!("track_{}_u", names[i]),
            Integral::Grf { foot, axis } => format!("track_{}", grf_label(exp.feet[foot], axis)),
            Integral::Torque(i) => format!("effort_{}", torque_label(exp, i)),
            Integral::Residual(i) => format!("residual_{}", torque_label(exp, i)),
        };
        p.add_integral(&name);
    }

    let mut guess = Guess {
        time: exp.target_times.clone(),
        ..Default::default()
    };
    let clamp = |v: f64, b: &Bounds| v.clamp(b.lower, b.upper);
    let torques: Vec<Vec<f64>> = exp
        .targets
        .iter()
        .map(|row| {
            let (q, qd, qdd) = (&row[..nq], &row[nq..2 * nq], &row[2 * nq..3 * nq]);
            f.inverse_dynamics(q, qd, qdd, &p0)
        })
        .collect();
    for i in 0..nq {
        let col = |k: usize| exp.targets.iter().map(|r| r[k]).collect::<Vec<f64>>();
        guess.columns.insert(names[i].to_string(), col(i));
        guess.columns.insert(format!("{}_u", names[i]), col(nq + i));
        if f.implicit() {
            guess
                .columns
                .insert(format!("{}_accel", names[i]), col(2 * nq + i));
        }
        guess.columns.insert(
            torque_label(exp, i),
            torques
                .iter()
                .map(|tau| clamp(tau[i], &tau_bounds[i]))
                .collect(),
        );
    }
    for (fi, &foot) in exp.feet.iter().enumerate() {
        for axis in 0..3 {
            guess.columns.insert(
                grf_label(foot, axis),
                exp.targets
                    .iter()
                    .map(|row| clamp(row[3 * nq + 3 * fi + axis], &grf_bounds))
                    .collect(),
            );
        }
    }
    for (n, v) in pnames.iter().zip(&p0) {
        guess.parameters.insert(n.clone(), *v);
    }
    (p, guess)
}
