//! The musculoskeletal model of a problem: the multibody model and every force element the
//! dynamics constraints sum (Table 1 of the 2022 paper: τ in eq. 1.5 is "the moments generated
//! by the MTUs, upper-limb and reserve actuators, and springs attached to the MTP DOFs"), with
//! their coordinates resolved to indices once.

use crate::contact::FootContact;
use crate::path_muscle::PathMuscle;
use crate::MskError;
use model::elements::{AirDrag, CoordinateActuator, RotationalSpring};
use model::multibody::{center_of_mass, forward_kinematics_position, Data};
use model::muscle::{DeGrooteMuscle, DeGrooteSettings};
use model::path::polynomial::MusclePolynomial;
use model::Model;
use spatial::{Scalar, Vec3};

/// A De Groote muscle with its polynomial muscle–tendon geometry.
#[derive(Clone, Debug)]
pub struct MuscleActuator {
    pub muscle: DeGrooteMuscle,
    pub geometry: MusclePolynomial,
    /// Model coordinate index of each of the polynomial's coordinates (its moment arms' order).
    pub coordinates: Vec<usize>,
}

/// Air drag at a point fixed in a body (the 2022 paper: the CoM expressed in the pelvis frame).
#[derive(Clone, Debug)]
pub struct BodyDrag {
    pub drag: AirDrag,
    pub body: model::BodyId,
    pub point_in_body: [f64; 3],
}

/// How the skeletal dynamics (eq. 1.5) enter the problem.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DynamicsForm {
    /// The 2022 paper's (Table 1): accelerations u_v̇ are controls, v̇ = u_v̇, and the
    /// inverse-dynamics residual M(q) u_v̇ + c(q, v) − Ext − τ = 0 is a path constraint at
    /// every interval start (one recursive Newton–Euler pass, no factorisation).
    #[default]
    Implicit,
    /// The 2018 abstract's: v̇ = M(q)⁻¹ (τ + Ext − c(q, v)) by the articulated-body algorithm
    /// inside the dynamics; no acceleration controls and no skeletal rows. Torque-driven models
    /// only (the muscles' states have no explicit form here).
    Explicit,
}

/// The model and its force elements (see the module doc).
#[derive(Clone, Debug)]
pub struct MskModel {
    pub multibody: Model,
    pub dynamics: DynamicsForm,
    pub muscle_settings: DeGrooteSettings,
    pub muscles: Vec<MuscleActuator>,
    /// Rigid-tendon muscles on geometry paths with explicit activation (Moco's examples).
    pub path_muscles: Vec<PathMuscle>,
    pub actuators: Vec<CoordinateActuator>,
    /// Model coordinate index of each actuator.
    pub actuator_coordinates: Vec<usize>,
    pub springs: Vec<RotationalSpring>,
    pub spring_coordinates: Vec<usize>,
    pub contact: Option<FootContact>,
    pub drag: Option<BodyDrag>,
}

fn coordinate(model: &Model, name: &str) -> Result<usize, MskError> {
    model
        .coordinate_id(name)
        .map(|c| c.0)
        .ok_or_else(|| MskError::UnknownCoordinate(name.to_string()))
}

impl MskModel {
    /// A model with no force elements yet.
    pub fn new(multibody: Model, muscle_settings: DeGrooteSettings) -> Self {
        Self {
            multibody,
            dynamics: DynamicsForm::Implicit,
            muscle_settings,
            muscles: Vec::new(),
            path_muscles: Vec::new(),
            actuators: Vec::new(),
            actuator_coordinates: Vec::new(),
            springs: Vec::new(),
            spring_coordinates: Vec::new(),
            contact: None,
            drag: None,
        }
    }

    pub fn nq(&self) -> usize {
        self.multibody.nq()
    }

    /// Adds a muscle with its fitted geometry (names must match).
    pub fn add_muscle(
        &mut self,
        muscle: DeGrooteMuscle,
        geometry: MusclePolynomial,
    ) -> Result<(), MskError> {
        if muscle.name != geometry.muscle {
            return Err(MskError::Muscle {
                muscle: muscle.name.clone(),
                message: format!("paired with the polynomial of `{}`", geometry.muscle),
            });
        }
        let coordinates = geometry
            .coordinates
            .iter()
            .map(|c| coordinate(&self.multibody, c))
            .collect::<Result<_, _>>()?;
        self.muscles.push(MuscleActuator {
            muscle,
            geometry,
            coordinates,
        });
        Ok(())
    }

    /// Adds a rigid-tendon muscle on its geometry path (names must be unique among them).
    pub fn add_path_muscle(&mut self, muscle: PathMuscle) -> Result<(), MskError> {
        if self
            .path_muscles
            .iter()
            .any(|m| m.muscle.name == muscle.muscle.name)
        {
            return Err(MskError::Muscle {
                muscle: muscle.muscle.name,
                message: "added twice".into(),
            });
        }
        self.path_muscles.push(muscle);
        Ok(())
    }

    pub fn add_actuator(&mut self, actuator: CoordinateActuator) -> Result<(), MskError> {
        if self.actuators.iter().any(|a| a.name == actuator.name) {
            return Err(MskError::Actuator {
                actuator: actuator.name,
                message: "added twice".into(),
            });
        }
        let c = coordinate(&self.multibody, &actuator.coordinate)?;
        self.actuator_coordinates.push(c);
        self.actuators.push(actuator);
        Ok(())
    }

    pub fn add_spring(&mut self, spring: RotationalSpring) -> Result<(), MskError> {
        let c = coordinate(&self.multibody, &spring.coordinate)?;
        self.spring_coordinates.push(c);
        self.springs.push(spring);
        Ok(())
    }

    /// Air drag at the whole-body CoM of pose `q`, fixed in `body` from then on (the 2022
    /// paper's "CoM expressed in the local reference frame of the pelvis segment").
    pub fn set_drag_at_com(&mut self, drag: AirDrag, body: model::BodyId, q: &[f64]) {
        let model = &self.multibody;
        let mut data = Data::<f64>::new(model);
        forward_kinematics_position(model, &mut data, q);
        let com = center_of_mass(model, &data);
        let local = data.world_from_body[body.0].inverse_apply_point(&com);
        self.drag = Some(BodyDrag {
            drag,
            body,
            point_in_body: local.to_array(),
        });
    }

    /// Σ F_max over the muscles (the effort term's denominator, eq. 3).
    pub fn total_max_isometric_force(&self) -> f64 {
        self.muscles
            .iter()
            .map(|m| m.muscle.max_isometric_force)
            .sum()
    }

    /// Muscle–tendon length, lengthening speed and moment arms (into `arms`, the polynomial's
    /// coordinate order) of muscle `m` at (q, q̇).
    #[inline]
    pub fn muscle_geometry<T: Scalar>(&self, m: usize, q: &[T], v: &[T], arms: &mut [T]) -> (T, T) {
        let mu = &self.muscles[m];
        let length = mu.geometry.eval(q, arms);
        let mut speed = T::zero();
        for (k, &c) in mu.coordinates.iter().enumerate() {
            speed -= arms[k] * v[c];
        }
        (length, speed)
    }

    /// The generalised forces of every force element but the ground (τ of eq. 1.5): muscles
    /// from their tendon forces F̃T F_max along the moment arms, coordinate actuators from their
    /// controls, springs from (q, q̇). `arms` is scratch of at least the longest moment-arm list.
    pub fn actuator_forces<T: Scalar>(
        &self,
        q: &[T],
        v: &[T],
        tendon_force: &[T],
        controls: &[T],
        arms: &mut [T],
        tau: &mut [T],
    ) {
        for t in tau.iter_mut() {
            *t = T::zero();
        }
        for (m, mu) in self.muscles.iter().enumerate() {
            let n = mu.coordinates.len();
            mu.geometry.eval(q, &mut arms[..n]);
            let force = tendon_force[m] * mu.muscle.max_isometric_force;
            for (k, &c) in mu.coordinates.iter().enumerate() {
                tau[c] += force * arms[k];
            }
        }
        for (a, (act, &c)) in self
            .actuators
            .iter()
            .zip(&self.actuator_coordinates)
            .enumerate()
        {
            tau[c] += act.generalized_force(controls[a]);
        }
        for (s, &c) in self.springs.iter().zip(&self.spring_coordinates) {
            tau[c] += s.generalized_force(q[c], v[c]);
        }
    }

    /// The longest moment-arm list (scratch size for [`MskModel::actuator_forces`]).
    pub fn max_spanned(&self) -> usize {
        self.muscles
            .iter()
            .map(|m| m.coordinates.len())
            .max()
            .unwrap_or(0)
    }

    /// The coordinates some muscle, actuator or spring acts on (the others, e.g. the pelvis's,
    /// are moved by external forces only).
    pub fn actuated(&self) -> Vec<bool> {
        let mut a = vec![false; self.nq()];
        for m in &self.muscles {
            for &c in &m.coordinates {
                a[c] = true;
            }
        }
        for &c in self
            .actuator_coordinates
            .iter()
            .chain(&self.spring_coordinates)
        {
            a[c] = true;
        }
        a
    }

    /// Drag force and its point in ground after a kinematics pass.
    pub fn drag_wrench<T: Scalar>(
        &self,
        data: &Data<T>,
    ) -> Option<(model::BodyId, Vec3<T>, Vec3<T>)> {
        let d = self.drag.as_ref()?;
        let p = Vec3::from_f64(Vec3::from_array(d.point_in_body));
        let point = model::multibody::station_position(data, d.body, &p);
        let velocity = model::multibody::station_velocity(data, d.body, &p);
        Some((d.body, d.drag.force(velocity), point))
    }
}
