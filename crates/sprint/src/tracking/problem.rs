//! The optimal control problem of the 2018 abstract, as a configuration of the musculoskeletal
//! problem layer ([`msk`]): states q, q̇ of every coordinate, one ideal torque per coordinate
//! (pelvis residuals included), the contact-sphere centres and the common stiffness and
//! dissipation as static parameters, tracking of q, q̇ and GRF plus squared torques.
//!
//! **Dynamics form.** *Implicit* (default of the example study): q̈ is a control and the
//! inverse-dynamics residual M(q) q̈ + c(q, q̇) − Jᵀ F_contact − τ = 0 is a path constraint at
//! every node (one recursive Newton–Euler pass per evaluation, no factorisation), with the
//! trivial dynamics ẋ = (q̇, q̈). *Explicit* (the abstract's): ẋ = (q̇, M⁻¹(τ + Jᵀ F − c)),
//! which needs the mass matrix and its Cholesky factor inside every dual-number pass, so its
//! derivatives cost several times more ([`msk::DynamicsForm`]).
//!
//! **GRF as controls.** Each foot's resultant force is a control bounded by ±`grf_max_n` and tied
//! to the contact model by a path constraint (F_foot(q, q̇, p) − u_GRF = 0), so the GRF tracking
//! term depends on three variables only and the per-node Jacobian keeps its sparsity
//! ([`msk::GrfControls::PerFoot`], `[contact] grf_controls = "foot"`). With `"sphere"` each
//! sphere's force is a control, applied in the dynamics and tied to that sphere's contact model
//! (the 2022 paper's formulation, [`msk::GrfControls::PerSphere`]); the tracking term then
//! tracks each foot's sum.
//!
//! **Objective** (time-averaged, each term a separate integral so that the per-node Jacobian has
//! no dense rows):
//! J = 1/T ∫ [ w_q/n Σᵢ ((qᵢ − q̂ᵢ)/rᵢ)² + w_v/n Σᵢ ((q̇ᵢ − q̂̇ᵢ)/ṙᵢ)²
//!           + w_F/(3 n_feet) Σ_c a_c ((F_c − F̂_c)/BW)² + w_τ/n Σᵢ (τᵢ/τ_maxᵢ)² ] dt,
//! with rᵢ, ṙᵢ the data ranges over the window (floored at 0.01 and 0.1; ṙᵢ replaced by one
//! common scale per motion type where the study gives `weights.speed_error_scale`), a_c the
//! study's factor of the component's axis (`weights.grf_axis_factors`), BW the body weight,
//! τ_max the torque or force bound (2022 paper's normalisation of tracking terms by data range).
//! `[residuals] mode = "penalised"` adds w_r/6 Σ_pelvis (τᵢ/thresholdᵢ)² (Hicks et al.).

use super::experiment::{is_rotational, Experiment, MIN_POSITION_RANGE, MIN_SPEED_RANGE};
use super::TrackingError;
use crate::residuals::ResidualScale;
use crate::study::{widened, BoundsRule, DynamicsForm, Foot, ResidualMode, Study};
use model::elements::{ActuatorRole, CoordinateActuator};
use model::muscle::DeGrooteSettings;
use msk::goals::{
    control_minimisation, coordinate_tracking, grf_tracking, selected_control_minimisation,
    speed_tracking, TrackedCoordinate, TrackedGrf,
};
use msk::{BoundsRules, FootContact, FreeContact, GrfControls, MskModel, MskProblem, Reference};
use ocp::{Bounds, FinalTime, Guess, OcpProblem};
use std::collections::BTreeMap;

/// The stance problem: the experiment it tracks and its [`MskProblem`].
pub struct TrackingProblem<'e> {
    pub exp: &'e Experiment,
    pub msk: MskProblem,
    /// What the Hicks thresholds scale with (also the report's verdict).
    pub residual_scale: ResidualScale,
}

/// Name of the torque control of coordinate `i` (OpenSim's inverse-dynamics labels).
pub fn torque_label(exp: &Experiment, i: usize) -> String {
    exp.model.coordinates[i].generalized_force_label()
}

/// Name of the GRF control of a foot's component (`grf_r_x`: the layer's `grf_<foot>_<axis>`).
pub fn grf_label(foot: Foot, axis: usize) -> String {
    format!("grf{}_{}", foot.suffix(), ["x", "y", "z"][axis])
}

/// Reference column of each target of [`Experiment::targets`]: q, q̇, q̈ by coordinate name,
/// then each foot's GRF by its control's name.
fn reference(exp: &Experiment) -> Result<Reference, msk::MskError> {
    let nq = exp.nq();
    let mut r = Reference::new(exp.target_times.clone())?;
    let col = |k: usize| exp.targets.iter().map(|row| row[k]).collect::<Vec<f64>>();
    for (i, c) in exp.model.coordinates.iter().enumerate() {
        r.add_column(&c.name, &col(i))?;
        r.add_column(&format!("{}_u", c.name), &col(nq + i))?;
        r.add_column(&format!("{}_accel", c.name), &col(2 * nq + i))?;
    }
    for (f, &foot) in exp.feet.iter().enumerate() {
        for axis in 0..3 {
            r.add_column(&grf_label(foot, axis), &col(3 * nq + 3 * f + axis))?;
        }
    }
    Ok(r)
}

impl<'e> TrackingProblem<'e> {
    pub fn new(exp: &'e Experiment, study: &Study) -> Result<Self, TrackingError> {
        Self::build(exp, study).map_err(|e| TrackingError::Model {
            path: exp.model_path.clone(),
            message: e.to_string(),
        })
    }

    fn build(exp: &'e Experiment, study: &Study) -> Result<Self, msk::MskError> {
        let nq = exp.nq();
        let b = &study.bounds;
        let joint_max = |i: usize| {
            if is_rotational(&exp.model, i) {
                b.torque_max_nm
            } else {
                b.force_max_n
            }
        };
        let pelvis = exp.pelvis_coordinates();
        let residual_scale = exp.residual_scale();
        let r = &study.residuals;
        let hicks = |i: usize| {
            if is_rotational(&exp.model, i) {
                (residual_scale.moment_threshold_nm(), r.moment_max_nm)
            } else {
                (residual_scale.force_threshold_n(), r.force_max_n)
            }
        };

        let mut model = MskModel::new(exp.model.clone(), DeGrooteSettings::default());
        model.dynamics = match study.transcription.dynamics {
            DynamicsForm::Implicit => msk::DynamicsForm::Implicit,
            DynamicsForm::Explicit => msk::DynamicsForm::Explicit,
        };
        let bad_actuator = |name: &str, e: model::elements::ElementError| msk::MskError::Actuator {
            actuator: name.to_string(),
            message: e.to_string(),
        };
        for (i, c) in exp.model.coordinates.iter().enumerate() {
            let max = match (pelvis.contains(&i), r.mode) {
                (false, _) | (true, ResidualMode::Free) => joint_max(i),
                (true, ResidualMode::Penalised) => {
                    let (threshold, bound) = hicks(i);
                    bound.unwrap_or(threshold)
                }
                (true, ResidualMode::None) => 0.0,
            };
            let role = if pelvis.contains(&i) {
                ActuatorRole::Reserve
            } else {
                ActuatorRole::Joint
            };
            let name = torque_label(exp, i);
            let actuator = CoordinateActuator::new(&name, &c.name, 1.0, -max, max, role)
                .map_err(|e| bad_actuator(&name, e))?;
            model.add_actuator(actuator)?;
        }
        let free = &study.contact.free;
        model.contact = Some(exp.contact.foot_contact(
            &exp.feet,
            study.contact.grf_controls.into(),
            FreeContact {
                position_box_m: free.positions.then_some(free.position_box_m),
                stiffness: free.stiffness.then_some(free.stiffness_bounds),
                dissipation: free.dissipation.then_some(free.dissipation_bounds),
            },
        ));

        // Bounds: states within their data range widened by the study's margin, q̈ by one range
        // (at least 1 rad/s² or m/s²), every GRF component within ±grf_max_n.
        let widen = |lo: f64, hi: f64, min: f64, m: f64| widened(lo, hi, m, BoundsRule::Range, min);
        let margin = b.state_margin;
        let mut rules = BoundsRules::default();
        for (i, c) in exp.model.coordinates.iter().enumerate() {
            let n = &c.name;
            rules.set(
                n,
                widen(exp.q_min[i], exp.q_max[i], MIN_POSITION_RANGE, margin),
            );
            rules.set(
                &format!("{n}_u"),
                widen(exp.qdot_min[i], exp.qdot_max[i], MIN_SPEED_RANGE, margin),
            );
            rules.set(
                &format!("{n}_accel"),
                widen(exp.qddot_min[i], exp.qddot_max[i], 1.0, 1.0),
            );
        }
        rules.set_pattern("grf_*", Bounds::new(-b.grf_max_n, b.grf_max_n));
        let (t0, t1) = exp.window;
        let mut msk = MskProblem::new(model, reference(exp)?, t0, FinalTime::Fixed(t1), &rules)?;

        let duration = t1 - t0;
        let w = &study.weights;
        let per = |weight: f64, n: usize| weight / (duration * n as f64);
        // q and q̇ of every coordinate, each normalised by its data range (speeds by the
        // study's common scale where it gives one).
        let speed_scale = |i: usize| match w.speed_error_scale {
            Some([rotational, _]) if is_rotational(&exp.model, i) => rotational,
            Some([_, translational]) => translational,
            None => (exp.qdot_max[i] - exp.qdot_min[i]).max(MIN_SPEED_RANGE),
        };
        let layout = msk.layout.clone();
        for (goal, weight, suffix) in [
            ("coordinates", w.kinematics, ""),
            ("speeds", w.velocities, "_u"),
        ] {
            let tracked: Vec<TrackedCoordinate> = exp
                .model
                .coordinates
                .iter()
                .enumerate()
                .map(|(i, c)| TrackedCoordinate {
                    coordinate: i,
                    name: format!("{}{suffix}", c.name),
                    column: format!("{}{suffix}", c.name),
                    normalisation: if suffix.is_empty() {
                        (exp.q_max[i] - exp.q_min[i]).max(MIN_POSITION_RANGE)
                    } else {
                        speed_scale(i)
                    },
                })
                .collect();
            let build = if suffix.is_empty() {
                coordinate_tracking
            } else {
                speed_tracking
            };
            let goal = build(goal, per(weight, nq), &layout, &msk.reference, &tracked)?;
            msk.add_goal(goal)?;
        }
        if !exp.feet.is_empty() {
            let tracked: Vec<TrackedGrf> = exp
                .feet
                .iter()
                .enumerate()
                .flat_map(|(f, &foot)| {
                    (0..3).map(move |axis| TrackedGrf {
                        foot: f,
                        axis,
                        name: grf_label(foot, axis),
                        column: grf_label(foot, axis),
                        normalisation: exp.body_weight_n,
                        weight: w.grf_axis_factors[axis],
                    })
                })
                .collect();
            let goal = grf_tracking(
                "grf",
                per(w.grf, 3 * exp.feet.len()),
                &msk.reference,
                &tracked,
            )?;
            msk.add_goal(goal)?;
        }
        let names: Vec<String> = (0..nq).map(|i| torque_label(exp, i)).collect();
        let maxima: Vec<f64> = (0..nq).map(joint_max).collect();
        let goal = control_minimisation(
            "torques",
            per(w.torques, nq),
            layout.actuators,
            &names,
            &maxima,
        )?;
        msk.add_goal(goal)?;
        if r.mode == ResidualMode::Penalised {
            let residuals: Vec<(usize, String, f64)> = pelvis
                .iter()
                .map(|&i| (layout.actuators.at(i), names[i].clone(), hicks(i).0))
                .collect();
            let goal =
                selected_control_minimisation("residuals", per(r.weight, pelvis.len()), &residuals);
            msk.add_goal(goal)?;
        }
        Ok(Self {
            exp,
            msk,
            residual_scale,
        })
    }

    /// The contact model (its free parameters' initial values).
    pub fn contact(&self) -> &FootContact {
        self.msk
            .model
            .contact
            .as_ref()
            .expect("the stance problem always has its contact")
    }

    /// The [`OcpProblem`] and its guess: the data (GRF controls the measured forces per foot, or
    /// per sphere the initial contact model's forces at the data), torques by inverse dynamics
    /// with the initial contact model at the data, clamped inside their bounds.
    pub fn ocp_and_guess(&self) -> Result<(OcpProblem, Guess), TrackingError> {
        let exp = self.exp;
        let nq = exp.nq();
        let problem = self.msk.ocp().map_err(TrackingError::Problem)?;
        let p0 = self.msk.initial_parameters();
        let torques: Vec<Vec<f64>> = exp
            .targets
            .iter()
            .map(|row| {
                let (q, qd, qdd) = (&row[..nq], &row[nq..2 * nq], &row[2 * nq..3 * nq]);
                self.msk.inverse_dynamics(q, qd, qdd, p0)
            })
            .collect();
        let reference = &self.msk.reference;
        let mut columns: Vec<(String, Vec<f64>)> = Vec::new();
        for (i, c) in exp.model.coordinates.iter().enumerate() {
            for name in [c.name.clone(), format!("{}_u", c.name)] {
                let k = reference
                    .column(&name)
                    .expect("every coordinate has columns");
                columns.push((name, reference.values(k)));
            }
            if self.msk.layout.acceleration.len > 0 {
                let name = format!("{}_accel", c.name);
                let k = reference
                    .column(&name)
                    .expect("every coordinate has columns");
                columns.push((name, reference.values(k)));
            }
            columns.push((torque_label(exp, i), torques.iter().map(|t| t[i]).collect()));
        }
        match self.contact().grf_controls {
            GrfControls::PerFoot => {
                for &foot in &exp.feet {
                    for axis in 0..3 {
                        let name = grf_label(foot, axis);
                        let k = reference.column(&name).expect("every foot has columns");
                        columns.push((name, reference.values(k)));
                    }
                }
            }
            GrfControls::PerSphere => {
                let l = &self.msk.layout;
                let mut sphere_columns: BTreeMap<String, Vec<f64>> = BTreeMap::new();
                for row in &exp.targets {
                    let mut x = vec![0.0; l.n_states];
                    l.q.of_mut(&mut x).copy_from_slice(&row[..nq]);
                    l.v.of_mut(&mut x).copy_from_slice(&row[nq..2 * nq]);
                    let forces = self.msk.sphere_forces(&x, p0);
                    for (sphere, (force, _)) in self.contact().spheres.iter().zip(forces) {
                        for (axis, value) in ["x", "y", "z"].iter().zip(force) {
                            sphere_columns
                                .entry(format!("grf_{}_{axis}", sphere.name))
                                .or_default()
                                .push(value);
                        }
                    }
                }
                columns.extend(sphere_columns);
            }
            // The stance always has GRF controls (`[contact] grf_controls`).
            GrfControls::None => {}
        }
        let guess = self.msk.guess(exp.target_times.clone(), columns);
        Ok((problem, guess))
    }
}
