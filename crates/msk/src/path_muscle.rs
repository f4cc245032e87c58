//! A rigid-tendon De Groote muscle on the model's geometry path, with explicit activation
//! dynamics (OpenSim's `DeGrooteFregly2016Muscle` with `ignore_tendon_compliance`, as OpenSim
//! Moco's examples use it): one state (activation a) and one control (excitation e) per muscle,
//! ȧ = f(e, a) in the differential equations, and the tendon force applied along the path.
//!
//! The papers' muscles are [`crate::MuscleActuator`]s instead (compliant tendon, implicit
//! activation, polynomial geometry: eq. 1.3–1.8 of the 2022 paper).

use model::multibody::{Data, ExternalWrench, PathPoint};
use model::muscle::{rigid_tendon_force, smoothed_activation_derivative, DeGrooteMuscle};
use model::path::{active_path_points, add_path_tension, ActivePathPoint};
use spatial::Scalar;

/// The activation dynamics of a [`PathMuscle`] (`DeGrooteFregly2016Muscle`'s properties).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExplicitActivation {
    pub activation_time_constant: f64,
    pub deactivation_time_constant: f64,
    /// `activation_dynamics_smoothing` b of the tanh switch.
    pub smoothing: f64,
    /// Bounds of the excitation and of the activation (`min_control`, `max_control`).
    pub min_control: f64,
    pub max_control: f64,
}

/// A rigid-tendon muscle on a geometry path without wrap objects (see the module doc).
#[derive(Clone, Debug)]
pub struct PathMuscle {
    pub muscle: DeGrooteMuscle,
    pub points: Vec<PathPoint>,
    pub activation: ExplicitActivation,
}

impl PathMuscle {
    /// ȧ at excitation `e` and activation `a`.
    #[inline]
    pub fn activation_derivative<T: Scalar>(&self, e: T, a: T) -> T {
        let d = &self.activation;
        smoothed_activation_derivative(
            e,
            a,
            d.activation_time_constant,
            d.deactivation_time_constant,
            d.smoothing,
        )
    }

    /// Muscle–tendon length and lengthening speed, the active points into `points`, after a
    /// forward-kinematics pass of `data` at (q, q̇).
    #[inline]
    pub fn geometry<T: Scalar>(
        &self,
        data: &Data<T>,
        q: &[T],
        v: &[T],
        points: &mut Vec<ActivePathPoint<T>>,
    ) -> (T, T) {
        active_path_points(&self.points, data, q, v, points)
    }

    /// Tendon force (N) at activation `a` and the path's length and speed.
    #[inline]
    pub fn tendon_force<T: Scalar>(&self, a: T, lmt: T, vmt: T) -> T {
        rigid_tendon_force(&self.muscle, a, lmt, vmt)
    }

    /// The muscle's loads at activation `a`: point forces along the path into `ext`, the moving
    /// points' terms into `tau`; `points` is scratch.
    #[allow(clippy::too_many_arguments)]
    pub fn add_loads<T: Scalar>(
        &self,
        data: &Data<T>,
        q: &[T],
        v: &[T],
        a: T,
        points: &mut Vec<ActivePathPoint<T>>,
        ext: &mut Vec<ExternalWrench<T>>,
        tau: &mut [T],
    ) {
        let (lmt, vmt) = self.geometry(data, q, v, points);
        let force = self.tendon_force(a, lmt, vmt);
        add_path_tension(&self.points, points, data, q, force, ext, tau);
    }
}
