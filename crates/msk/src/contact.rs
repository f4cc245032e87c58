//! Foot–ground contact: smooth Hunt–Crossley spheres (the 2022 paper: four on each lower
//! rearfoot, two on each forefoot) against a horizontal floor, with fixed parameters, summed
//! per foot (H − C_GRF of eq. 1.9).

use model::contact::{
    smooth_sphere_half_space_force, HalfSpace, SmoothContactParameters, SphereKinematics,
};
use model::multibody::{station_position, station_velocity, Data, ExternalWrench};
use model::BodyId;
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
}

/// The spheres, the feet they belong to (names, e.g. `r`, `l`), the floor and the parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct FootContact {
    pub feet: Vec<String>,
    pub spheres: Vec<StudySphere>,
    /// Floor plane y = height (normal +y).
    pub floor_height_m: f64,
    pub parameters: SmoothContactParameters<f64>,
}

impl FootContact {
    /// Every sphere's wrench appended to `ext` and each foot's resultant force into `feet`,
    /// after a kinematics pass of `data` at (q, q̇).
    pub fn evaluate<T: Scalar>(
        &self,
        data: &Data<T>,
        ext: &mut Vec<ExternalWrench<T>>,
        feet: &mut [Vec3<T>],
    ) {
        let params = self.parameters.cast::<T>();
        let floor = HalfSpace::floor_y(T::from_f64(self.floor_height_m));
        for f in feet.iter_mut() {
            *f = Vec3::zero();
        }
        for sphere in &self.spheres {
            let loc = Vec3::from_f64(Vec3::from_array(sphere.location));
            let kin = SphereKinematics {
                centre_in_world: station_position(data, sphere.body, &loc),
                centre_velocity_in_world: station_velocity(data, sphere.body, &loc),
                angular_velocity_in_world: data.angular_velocity[sphere.body.0],
                radius: T::from_f64(sphere.radius),
            };
            let force = smooth_sphere_half_space_force(&params, &kin, &floor);
            feet[sphere.foot] += force.force_in_world;
            ext.push(ExternalWrench {
                body: sphere.body,
                force_in_world: force.force_in_world,
                point_in_world: force.point_in_world,
                torque_in_world: Vec3::zero(),
            });
        }
    }
}
