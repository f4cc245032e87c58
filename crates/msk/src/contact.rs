//! Foot–ground contact: smooth Hunt–Crossley spheres (the 2022 paper: four on each lower
//! rearfoot, two on each forefoot) against a horizontal floor under each foot, with fixed
//! parameters, summed per foot (H − C_GRF of eq. 1.9).
//!
//! The floor height is a property of each foot, not of the laboratory: force plates are not
//! always level with one another (in the 2022 trial the centres of pressure of the two stance
//! plates lie 12 mm apart in height), and a single plane would press one foot's fixed spheres
//! centimetres deeper than the other's. [`FootContact::fit_floor_heights`] finds, for each
//! foot, the height at which the fixed spheres best reproduce that foot's measured vertical
//! force at the measured kinematics.
//!
//! The contact model may also be calibrated with the motion ([`FreeContact`], the 2018
//! abstract's "spheres optimised with the motion"): the sphere centres, the common stiffness
//! and the common dissipation then are static parameters p of the problem, in that order.

use model::contact::{
    smooth_sphere_half_space_force, HalfSpace, SmoothContactParameters, SphereKinematics,
};
use model::multibody::{
    forward_kinematics, station_position, station_velocity, Data, ExternalWrench,
};
use model::{BodyId, Model};
use ocp::Bounds;
use spatial::{Scalar, Vec3};

/// One contact sphere: OpenSim name, body, centre in the body frame, radius, foot index.
#[derive(Clone, Debug, PartialEq)]
pub struct StudySphere {
    pub name: String,
    pub body: BodyId,
    pub location: [f64; 3],
    pub radius: f64,
    /// Index into [`FootContact::feet`].
    pub foot: usize,
    /// The sphere's own parameters and half-space (each OpenSim `SmoothSphereHalfSpaceForce`
    /// has its own); `None`: the contact's common parameters (free ones included) and the
    /// foot's floor.
    pub own: Option<OwnContact>,
}

/// A sphere's own contact parameters and the half-space it meets (a `ContactHalfSpace` on
/// ground, of any orientation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnContact {
    pub parameters: SmoothContactParameters<f64>,
    pub half_space: HalfSpace<f64>,
}

/// Which ground reaction the skeletal dynamics (eq. 1.5) apply, and so what the GRF controls
/// u_GRF are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GrfControls {
    /// One u_GRF (x, y, z) per sphere, applied in eq. 1.5 at the sphere's contact point
    /// (`Ext(u_GRF, AirDrag)` of eq. 1.5; the authors' code has 18 GRF controls per foot), and
    /// eq. 1.9 per sphere. The stiff contact model then appears in eq. 1.9 alone and the
    /// skeletal dynamics are linear in the controls that carry the ground: a lifted
    /// formulation, on which Newton's method is known to converge faster than on the composed
    /// function.
    #[default]
    PerSphere,
    /// One u_GRF per foot, tied to the contact model by eq. 1.9 and tracked; eq. 1.5 applies the
    /// contact model's sphere forces themselves (u_GRF then only carries the tracking).
    PerFoot,
    /// No GRF controls and no consistency rows: the dynamics apply the contact model's forces,
    /// and a GRF goal reads them at the state (OpenSim Moco's `MocoContactTrackingGoal`).
    None,
}

/// Which contact parameters are static parameters of the problem, with their bounds; `None`
/// keeps a group at its value in [`FootContact`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FreeContact {
    /// Half-widths (m; x, y, z of the body frame) of the box around each sphere's initial centre.
    pub position_box_m: Option<[f64; 3]>,
    /// Bounds of the common stiffness (N/m).
    pub stiffness: Option<[f64; 2]>,
    /// Bounds of the common dissipation (s/m).
    pub dissipation: Option<[f64; 2]>,
}

/// The spheres, the feet they belong to (names, e.g. `r`, `l`), each foot's floor, the
/// parameters and the formulation of the GRF controls.
#[derive(Clone, Debug, PartialEq)]
pub struct FootContact {
    pub feet: Vec<String>,
    pub spheres: Vec<StudySphere>,
    /// Floor plane y = height (normal +y) under each foot of [`FootContact::feet`].
    pub floor_heights_m: Vec<f64>,
    /// The parameters, and the initial values of the free ones.
    pub parameters: SmoothContactParameters<f64>,
    pub grf_controls: GrfControls,
    pub free: FreeContact,
}

/// One measured frame for [`FootContact::fit_floor_heights`]: coordinates, speeds and each
/// foot's measured vertical force (N).
pub struct MeasuredFrame<'a> {
    pub q: &'a [f64],
    pub v: &'a [f64],
    pub vertical_force_n: &'a [f64],
}

/// Each foot's floor height and the RMS vertical-force error at it (N) over the frames.
#[derive(Clone, Debug, PartialEq)]
pub struct FloorFit {
    pub heights_m: Vec<f64>,
    pub rms_vertical_error_n: Vec<f64>,
    /// False for a foot never in stance in the frames: its floor stays at the search's centre
    /// (with no measured load any floor below the foot fits, and none can be chosen).
    pub fitted: Vec<bool>,
}

impl FootContact {
    /// The points that carry a GRF control (x, y, z each): the spheres' names
    /// ([`GrfControls::PerSphere`]) or the feet's, and the foot of each.
    pub fn grf_points(&self) -> Vec<(&str, usize)> {
        match self.grf_controls {
            GrfControls::PerSphere => self
                .spheres
                .iter()
                .map(|s| (s.name.as_str(), s.foot))
                .collect(),
            GrfControls::PerFoot => self
                .feet
                .iter()
                .enumerate()
                .map(|(f, name)| (name.as_str(), f))
                .collect(),
            GrfControls::None => Vec::new(),
        }
    }

    /// Names of the static parameters ([`FreeContact`]): `<sphere>_x`, `_y`, `_z` of every
    /// sphere, `stiffness`, `dissipation`.
    pub fn parameter_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        if self.free.position_box_m.is_some() {
            for s in &self.spheres {
                for axis in ["x", "y", "z"] {
                    names.push(format!("{}_{axis}", s.name));
                }
            }
        }
        if self.free.stiffness.is_some() {
            names.push("stiffness".into());
        }
        if self.free.dissipation.is_some() {
            names.push("dissipation".into());
        }
        names
    }

    /// The static parameters' initial values, in the order of [`FootContact::parameter_names`].
    pub fn initial_parameters(&self) -> Vec<f64> {
        let mut p = Vec::new();
        if self.free.position_box_m.is_some() {
            for s in &self.spheres {
                p.extend_from_slice(&s.location);
            }
        }
        if self.free.stiffness.is_some() {
            p.push(self.parameters.stiffness);
        }
        if self.free.dissipation.is_some() {
            p.push(self.parameters.dissipation);
        }
        p
    }

    /// The static parameters' bounds, in the order of [`FootContact::parameter_names`].
    pub fn parameter_bounds(&self) -> Vec<Bounds> {
        let mut b = Vec::new();
        if let Some(h) = self.free.position_box_m {
            for s in &self.spheres {
                for (centre, half) in s.location.iter().zip(h) {
                    b.push(Bounds::new(centre - half, centre + half));
                }
            }
        }
        for range in [self.free.stiffness, self.free.dissipation]
            .into_iter()
            .flatten()
        {
            b.push(Bounds::new(range[0], range[1]));
        }
        b
    }

    fn stiffness_index(&self) -> usize {
        if self.free.position_box_m.is_some() {
            3 * self.spheres.len()
        } else {
            0
        }
    }

    /// The contact parameters with the free ones read from the static parameters `p`.
    pub fn parameters_at<T: Scalar>(&self, p: &[T]) -> SmoothContactParameters<T> {
        let mut c = self.parameters.cast::<T>();
        let k = self.stiffness_index();
        if self.free.stiffness.is_some() {
            c.stiffness = p[k];
        }
        if self.free.dissipation.is_some() {
            c.dissipation = p[k + usize::from(self.free.stiffness.is_some())];
        }
        c
    }

    /// Centre of sphere `s` in its body frame, read from `p` when the centres are free.
    pub fn sphere_location<T: Scalar>(&self, s: usize, p: &[T]) -> Vec3<T> {
        if self.free.position_box_m.is_some() {
            Vec3::new(p[3 * s], p[3 * s + 1], p[3 * s + 2])
        } else {
            Vec3::from_f64(Vec3::from_array(self.spheres[s].location))
        }
    }

    /// The contact with the free parameters fixed at `p` (for reports of a calibrated model).
    pub fn calibrated(&self, p: &[f64]) -> FootContact {
        let mut c = self.clone();
        c.parameters = self.parameters_at(p);
        for (s, sphere) in c.spheres.iter_mut().enumerate() {
            sphere.location = self.sphere_location(s, p).to_array();
        }
        c.free = FreeContact::default();
        c
    }

    /// Every sphere's wrench appended to `ext` and each foot's resultant force into `feet`,
    /// after a kinematics pass of `data` at (q, q̇), with the free parameters read from `p`.
    pub fn evaluate<T: Scalar>(
        &self,
        data: &Data<T>,
        p: &[T],
        ext: &mut Vec<ExternalWrench<T>>,
        feet: &mut [Vec3<T>],
    ) {
        let params = self.parameters_at(p);
        for f in feet.iter_mut() {
            *f = Vec3::zero();
        }
        for (s, sphere) in self.spheres.iter().enumerate() {
            let kin = self.kinematics(data, sphere, &self.sphere_location(s, p));
            let force = match &sphere.own {
                Some(own) => {
                    let half_space = HalfSpace {
                        point_in_world: Vec3::from_f64(own.half_space.point_in_world),
                        normal_in_world: Vec3::from_f64(own.half_space.normal_in_world),
                    };
                    smooth_sphere_half_space_force(&own.parameters.cast::<T>(), &kin, &half_space)
                }
                None => {
                    let floor = HalfSpace::floor_y(T::from_f64(self.floor_heights_m[sphere.foot]));
                    smooth_sphere_half_space_force(&params, &kin, &floor)
                }
            };
            feet[sphere.foot] += force.force_in_world;
            ext.push(ExternalWrench {
                body: sphere.body,
                force_in_world: force.force_in_world,
                point_in_world: force.point_in_world,
                torque_in_world: Vec3::zero(),
            });
        }
    }

    fn kinematics<T: Scalar>(
        &self,
        data: &Data<T>,
        sphere: &StudySphere,
        location: &Vec3<T>,
    ) -> SphereKinematics<T> {
        SphereKinematics {
            centre_in_world: station_position(data, sphere.body, location),
            centre_velocity_in_world: station_velocity(data, sphere.body, location),
            angular_velocity_in_world: data.angular_velocity[sphere.body.0],
            radius: T::from_f64(sphere.radius),
        }
    }

    /// For each foot, the floor height within `search` (m, [low, high]) that minimises the sum
    /// over `frames` of the squared difference between the spheres' vertical force and the
    /// measured one, with the parameters and sphere centres fixed: a scan at 1 mm, then a
    /// golden-section search to 1 µm around the best grid point. Frames without measured force
    /// count too (a floor that lifts a swinging foot's spheres into contact is penalised). A
    /// foot whose measured force never exceeds `stance_threshold_n` is not fitted.
    pub fn fit_floor_heights(
        &self,
        model: &Model,
        frames: &[MeasuredFrame<'_>],
        search: [f64; 2],
        stance_threshold_n: f64,
    ) -> FloorFit {
        let mut data = Data::new(model);
        let mut kinematics: Vec<Vec<SphereKinematics<f64>>> = Vec::with_capacity(frames.len());
        for frame in frames {
            forward_kinematics(model, &mut data, frame.q, frame.v);
            kinematics.push(
                self.spheres
                    .iter()
                    .map(|s| self.kinematics(&data, s, &Vec3::from_array(s.location)))
                    .collect(),
            );
        }
        let mut fit = FloorFit {
            heights_m: Vec::with_capacity(self.feet.len()),
            rms_vertical_error_n: Vec::with_capacity(self.feet.len()),
            fitted: Vec::with_capacity(self.feet.len()),
        };
        for foot in 0..self.feet.len() {
            let cost = |height: f64| -> f64 {
                let floor = HalfSpace::floor_y(height);
                frames
                    .iter()
                    .zip(&kinematics)
                    .map(|(frame, kin)| {
                        let fy: f64 = self
                            .spheres
                            .iter()
                            .zip(kin)
                            .filter(|(s, _)| s.foot == foot)
                            .map(|(_, k)| {
                                smooth_sphere_half_space_force(&self.parameters, k, &floor)
                                    .force_in_world
                                    .y
                            })
                            .sum();
                        (fy - frame.vertical_force_n[foot]).powi(2)
                    })
                    .sum()
            };
            let loaded = frames
                .iter()
                .any(|f| f.vertical_force_n[foot] > stance_threshold_n);
            if !loaded {
                let centre = 0.5 * (search[0] + search[1]);
                fit.heights_m.push(centre);
                fit.rms_vertical_error_n
                    .push((cost(centre) / frames.len().max(1) as f64).sqrt());
                fit.fitted.push(false);
                continue;
            }
            let steps = ((search[1] - search[0]) / 1e-3).ceil().max(1.0) as usize;
            let grid = |i: usize| search[0] + (search[1] - search[0]) * i as f64 / steps as f64;
            let best = (0..=steps)
                .map(|i| (i, cost(grid(i))))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |(i, _)| i);
            let (mut a, mut b) = (grid(best.saturating_sub(1)), grid((best + 1).min(steps)));
            let ratio = (5f64.sqrt() - 1.0) / 2.0;
            while b - a > 1e-6 {
                let (c, d) = (b - ratio * (b - a), a + ratio * (b - a));
                if cost(c) < cost(d) {
                    b = d;
                } else {
                    a = c;
                }
            }
            let height = 0.5 * (a + b);
            fit.heights_m.push(height);
            fit.rms_vertical_error_n
                .push((cost(height) / frames.len().max(1) as f64).sqrt());
            fit.fitted.push(true);
        }
        fit
    }
}
