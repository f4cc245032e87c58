//! Smooth Hunt–Crossley sphere/half-space contact, as OpenSim's `SmoothSphereHalfSpaceForce`
//! (Simbody `SmoothSphereHalfSpaceForceImpl::calcForce`; Serrancolí et al. 2019, Falisse et al.
//! 2019) and the authors' `HuntCrossleyForce_smooth`, which computes the same expressions for a
//! half-space fixed in ground.
//!
//! Normal force: a Hertz term `4/3 k √(R k) (δ² + cf)^¾` with `k = ½ E^⅔`, smoothed by
//! `½ + ½ tanh(bd δ)`, times Hunt–Crossley dissipation `1 + 3/2 c δ̇`, smoothed by
//! `½ + ½ tanh(bv (δ̇ + 2/(3c)))`. Friction: `F_n (min(v_r, 1)(μd + 2(μs − μd)/(1 + v_r²)) + μv v_s)`
//! opposite to the slip velocity, `v_s = √(|v_t|² + cf)`, `v_r = v_s / v_trans`.
//! The force acts at the point midway between the sphere surface and the plane.
//!
//! Stiffness, dissipation, friction and the sphere centre are `T`, so an optimisation can take
//! derivatives with respect to them (the 2018 abstract calibrates them).

use serde::Deserialize;
use spatial::{Scalar, Vec3};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ContactError {
    #[error("failed to read `{path}`: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("`{path}`: {message}")]
    BadFile { path: String, message: String },
}

/// Parameters of one smooth sphere/half-space contact (OpenSim property names).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothContactParameters<T> {
    /// `stiffness` E (N/m²-like; OpenSim's default 1).
    pub stiffness: T,
    /// `dissipation` c (s/m).
    pub dissipation: T,
    pub static_friction: T,
    pub dynamic_friction: T,
    pub viscous_friction: T,
    /// `transition_velocity` (m/s).
    pub transition_velocity: T,
    /// `constant_contact_force` cf: keeps the square roots smooth; gives a tiny force
    /// (~`4/3 k √(Rk) cf^¾ / 2` at zero indentation, vanishing with separation through bd).
    pub constant_contact_force: f64,
    /// `hertz_smoothing` bd (1/m).
    pub hertz_smoothing: f64,
    /// `hunt_crossley_smoothing` bv (s/m).
    pub hunt_crossley_smoothing: f64,
}

impl SmoothContactParameters<f64> {
    /// OpenSim 4.x property defaults (`SmoothSphereHalfSpaceForce::constructProperties`).
    pub fn opensim_default() -> Self {
        Self {
            stiffness: 1.0,
            dissipation: 0.0,
            static_friction: 0.0,
            dynamic_friction: 0.0,
            viscous_friction: 0.0,
            transition_velocity: 0.01,
            constant_contact_force: 1e-5,
            hertz_smoothing: 300.0,
            hunt_crossley_smoothing: 50.0,
        }
    }

    /// The authors' contact model (Haralabidis et al. 2022, after Serrancolí et al. 2019):
    /// friction static 0.95, dynamic 0.3, viscous 0.3; cf = 1e-5, bd = 300, bv = 50 as in
    /// `HuntCrossleyForce_smooth`. Their transition velocity is an input of their external
    /// function whose value is not in the data; 0.2 m/s is Falisse et al.'s (2019) value.
    pub fn haralabidis2022(stiffness: f64, dissipation: f64) -> Self {
        Self {
            stiffness,
            dissipation,
            static_friction: 0.95,
            dynamic_friction: 0.3,
            viscous_friction: 0.3,
            transition_velocity: 0.2,
            ..Self::opensim_default()
        }
    }

    /// The parameters of a `SmoothSphereHalfSpaceForce` read from the model.
    pub fn from_spec(spec: &crate::multibody::SmoothSphereHalfSpaceForceSpec) -> Self {
        Self {
            stiffness: spec.stiffness,
            dissipation: spec.dissipation,
            static_friction: spec.static_friction,
            dynamic_friction: spec.dynamic_friction,
            viscous_friction: spec.viscous_friction,
            transition_velocity: spec.transition_velocity,
            constant_contact_force: spec.constant_contact_force,
            hertz_smoothing: spec.hertz_smoothing,
            hunt_crossley_smoothing: spec.hunt_crossley_smoothing,
        }
    }

    /// The same parameters as constants of another scalar type.
    pub fn cast<T: Scalar>(&self) -> SmoothContactParameters<T> {
        SmoothContactParameters {
            stiffness: T::from_f64(self.stiffness),
            dissipation: T::from_f64(self.dissipation),
            static_friction: T::from_f64(self.static_friction),
            dynamic_friction: T::from_f64(self.dynamic_friction),
            viscous_friction: T::from_f64(self.viscous_friction),
            transition_velocity: T::from_f64(self.transition_velocity),
            constant_contact_force: self.constant_contact_force,
            hertz_smoothing: self.hertz_smoothing,
            hunt_crossley_smoothing: self.hunt_crossley_smoothing,
        }
    }
}

/// A half-space fixed in ground: the plane through `point_in_world` with unit `normal_in_world`
/// pointing out of the solid (up for the floor). OpenSim's `ContactHalfSpace` with orientation
/// `0 0 −π/2` has its solid along +x of its frame, i.e. `normal_in_world = (0, 1, 0)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfSpace<T> {
    pub point_in_world: Vec3<T>,
    pub normal_in_world: Vec3<T>,
}

impl<T: Scalar> HalfSpace<T> {
    /// A `ContactHalfSpace` fixed in ground at `location` with body-fixed X-Y-Z Euler angles
    /// `orientation` (rad): the solid is x > 0 of its frame, so the outward normal is −R x̂
    /// (Simbody's `SmoothSphereHalfSpaceForce` pushes the sphere along it).
    pub fn from_ground_geometry(location: Vec3<f64>, orientation: Vec3<f64>) -> Self {
        let (sa, ca) = orientation.x.sin_cos();
        let (sb, cb) = orientation.y.sin_cos();
        let (sc, cc) = orientation.z.sin_cos();
        // First column of Rx(a)·Ry(b)·Rz(c).
        let x_axis = Vec3::new(cb * cc, sc * ca + sb * cc * sa, sc * sa - sb * cc * ca);
        Self {
            point_in_world: Vec3::from_f64(location),
            normal_in_world: Vec3::from_f64(x_axis.scale_f64(-1.0)),
        }
    }

    /// The floor `y = height` with normal +y (the model's ground frame is Y up).
    pub fn floor_y(height: T) -> Self {
        Self {
            point_in_world: Vec3::new(T::zero(), height, T::zero()),
            normal_in_world: Vec3::new(T::zero(), T::one(), T::zero()),
        }
    }
}

/// The kinematics of one contact sphere, computed by the caller from the body's motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereKinematics<T> {
    pub centre_in_world: Vec3<T>,
    /// Velocity of the centre (m/s, ground frame).
    pub centre_velocity_in_world: Vec3<T>,
    /// Angular velocity of the body carrying the sphere (rad/s, ground frame): the contact
    /// point's velocity is `v_c + ω × (p − c)`, as Simbody evaluates it.
    pub angular_velocity_in_world: Vec3<T>,
    pub radius: T,
}

impl<T: Scalar> SphereKinematics<T> {
    /// A sphere at `centre_in_body` (a `T`, so its location can be an optimisation parameter)
    /// on `body`, from a [`crate::multibody::Data`] filled by `forward_kinematics` (positions and
    /// velocities).
    pub fn from_body(
        data: &crate::multibody::Data<T>,
        body: crate::multibody::BodyId,
        centre_in_body: &Vec3<T>,
        radius: T,
    ) -> Self {
        Self {
            centre_in_world: crate::multibody::station_position(data, body, centre_in_body),
            centre_velocity_in_world: crate::multibody::station_velocity(
                data,
                body,
                centre_in_body,
            ),
            angular_velocity_in_world: data.angular_velocity[body.0],
            radius,
        }
    }
}

/// The force one half-space applies to one sphere.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SphereContactForce<T> {
    /// Force on the sphere (N, ground frame); the half-space receives the opposite.
    pub force_in_world: Vec3<T>,
    /// Where it acts (ground frame): midway between sphere surface and plane.
    pub point_in_world: Vec3<T>,
    /// Indentation δ = R − signed distance of the centre from the plane (m).
    pub indentation: T,
    /// Magnitude of the smoothed normal force (N).
    pub normal_force: T,
}

/// OpenSim's `SmoothSphereHalfSpaceForce` for one sphere on a half-space fixed in ground.
#[inline]
pub fn smooth_sphere_half_space_force<T: Scalar>(
    params: &SmoothContactParameters<T>,
    sphere: &SphereKinematics<T>,
    half_space: &HalfSpace<T>,
) -> SphereContactForce<T> {
    let up = half_space.normal_in_world;
    let radius = sphere.radius;
    let height = (sphere.centre_in_world - half_space.point_in_world).dot(&up);
    let indentation = radius - height;
    // Contact point c − R n + ½ δ n with the normal pointing into the solid (Simbody's sign).
    let point = sphere.centre_in_world - up.scale(radius - indentation * 0.5);
    let v = sphere.centre_velocity_in_world
        + sphere
            .angular_velocity_in_world
            .cross(&(point - sphere.centre_in_world));
    // Normal velocity into the solid is the indentation rate.
    let v_up = v.dot(&up);
    let indentation_rate = -v_up;
    let v_tangent = v - up.scale(v_up);

    let cf = params.constant_contact_force;
    let k = params.stiffness.powf(2.0 / 3.0) * 0.5;
    let hertz = k * (radius * k).sqrt() * (indentation * indentation + cf).powf(0.75) * (4.0 / 3.0);
    let hertz = hertz * ((indentation * params.hertz_smoothing).tanh() * 0.5 + 0.5);
    let c = params.dissipation;
    let hunt_crossley = hertz * (c * indentation_rate * 1.5 + 1.0);
    let normal_force = if c.re() > 0.0 {
        let switch = ((indentation_rate + T::from_f64(2.0 / 3.0) / c)
            * params.hunt_crossley_smoothing)
            .tanh()
            * 0.5
            + 0.5;
        hunt_crossley * switch
    } else {
        // c = 0: 2/(3c) → ∞ and Simbody's tanh factor is exactly 1.
        hunt_crossley
    };
    let slip = (v_tangent.norm_squared() + cf).sqrt();
    let v_rel = slip / params.transition_velocity;
    let capped = if v_rel.re() < 1.0 { v_rel } else { T::one() };
    let mu_s = params.static_friction;
    let mu_d = params.dynamic_friction;
    let friction = normal_force
        * (capped * (mu_d + (mu_s - mu_d) * 2.0 / (v_rel * v_rel + 1.0))
            + params.viscous_friction * slip);
    let force = up.scale(normal_force) - v_tangent.scale(friction / slip);
    SphereContactForce {
        force_in_world: force,
        point_in_world: point,
        indentation,
        normal_force,
    }
}

/// Resultant ground reaction of a set of sphere forces (one foot).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootReaction<T> {
    /// Total force on the foot (N, ground frame).
    pub force_in_world: Vec3<T>,
    /// Total moment about the half-space's reference point (N·m, ground frame).
    pub moment_about_plane_point: Vec3<T>,
    /// Centre of pressure on the plane, `None` when the normal force is below the threshold.
    pub centre_of_pressure_in_world: Option<Vec3<T>>,
    /// Free moment about the plane normal at the centre of pressure (N·m, ground frame).
    pub free_moment_in_world: Option<Vec3<T>>,
}

/// Sum sphere forces into force, centre of pressure and free moment on the plane.
///
/// With M the moment about the plane point p0 and n the normal, the centre of pressure
/// r (with r·n = 0) and free moment τ n solve M = r × F + τ n: r = n × M / (n·F),
/// τ = (M − r × F)·n. The centre of pressure is defined only when n·F ≥ `min_normal_force`.
pub fn foot_reaction<T: Scalar>(
    forces: &[SphereContactForce<T>],
    half_space: &HalfSpace<T>,
    min_normal_force: f64,
) -> FootReaction<T> {
    let p0 = half_space.point_in_world;
    let n = half_space.normal_in_world;
    let mut total = Vec3::zero();
    let mut moment = Vec3::zero();
    for f in forces {
        total += f.force_in_world;
        moment += (f.point_in_world - p0).cross(&f.force_in_world);
    }
    let fn_ = total.dot(&n);
    let (cop, free) = if fn_.re() >= min_normal_force && fn_.re() > 0.0 {
        let r = n.cross(&moment).scale(T::one() / fn_);
        let tau = (moment - r.cross(&total)).dot(&n);
        (Some(p0 + r), Some(n.scale(tau)))
    } else {
        (None, None)
    };
    FootReaction {
        force_in_world: total,
        moment_about_plane_point: moment,
        centre_of_pressure_in_world: cop,
        free_moment_in_world: free,
    }
}

/// The authors' calibrated contact parameters
/// (`contact_parameters_simultaneous_calibration.json`): 6 sphere centres in the frames of
/// their bodies (right foot: `right_1`, `right_2` on `toes_r`, `right_3`…`right_6` on `calcn_r`),
/// then the common stiffness and dissipation.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibratedContactParameters {
    pub sphere_locations_in_body: Vec<Vec3<f64>>,
    pub stiffness: f64,
    pub dissipation: f64,
}

/// The bodies that carry the calibrated spheres of the right foot, in file order.
pub const CALIBRATED_SPHERE_BODIES_RIGHT: [&str; 6] = [
    "toes_r", "toes_r", "calcn_r", "calcn_r", "calcn_r", "calcn_r",
];
/// The contact-sphere names of the right foot in the model, in file order.
pub const CALIBRATED_SPHERE_NAMES_RIGHT: [&str; 6] = [
    "right_1", "right_2", "right_3", "right_4", "right_5", "right_6",
];
/// Number of calibrated spheres per foot (2 forefoot + 4 rearfoot, 2022 paper).
pub const CALIBRATED_SPHERES_PER_FOOT: usize = 6;

impl CalibratedContactParameters {
    /// Read and check the JSON (`values` has 20 entries consistent with `sphere_locations`,
    /// `stiffness` and `dissipation`; all finite, stiffness and dissipation positive). Errors
    /// name the file; for malformed text, a missing key or a number that overflows (`1e999`:
    /// JSON has no NaN or infinity), serde_json's line and column; otherwise the key.
    pub fn read(path: &Path) -> Result<Self, ContactError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ContactError::Io {
            path: p.clone(),
            source,
        })?;
        Self::parse(&text, &p)
    }

    /// Parse the JSON text; `origin` names the source in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ContactError> {
        #[derive(Deserialize)]
        struct File {
            values: Vec<f64>,
            sphere_locations: Vec<[f64; 3]>,
            stiffness: f64,
            dissipation: f64,
        }
        let bad = |message: String| ContactError::BadFile {
            path: origin.to_string(),
            message,
        };
        let f: File = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let n = CALIBRATED_SPHERES_PER_FOOT;
        if f.sphere_locations.len() != n {
            return Err(bad(format!(
                "`sphere_locations` has {} entries, expected {n}",
                f.sphere_locations.len()
            )));
        }
        if f.values.len() != 3 * n + 2 {
            return Err(bad(format!(
                "`values` has {} entries, expected {}",
                f.values.len(),
                3 * n + 2
            )));
        }
        for (i, loc) in f.sphere_locations.iter().enumerate() {
            for (j, x) in loc.iter().enumerate() {
                if !x.is_finite() || *x != f.values[3 * i + j] {
                    return Err(bad(format!(
                        "sphere {} coordinate {j}: `sphere_locations` ({x}) disagrees with `values` ({})",
                        i + 1,
                        f.values[3 * i + j]
                    )));
                }
            }
        }
        for (name, value, index) in [
            ("stiffness", f.stiffness, 3 * n),
            ("dissipation", f.dissipation, 3 * n + 1),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(format!(
                    "`{name}` must be finite and positive, got {value}"
                )));
            }
            if value != f.values[index] {
                return Err(bad(format!("`{name}` disagrees with `values[{index}]`")));
            }
        }
        Ok(Self {
            sphere_locations_in_body: f
                .sphere_locations
                .iter()
                .map(|l| Vec3::new(l[0], l[1], l[2]))
                .collect(),
            stiffness: f.stiffness,
            dissipation: f.dissipation,
        })
    }

    /// Left-foot locations: the right ones mirrored in the sagittal plane (z → −z), as the
    /// authors' external function builds them.
    pub fn sphere_locations_left(&self) -> Vec<Vec3<f64>> {
        self.sphere_locations_in_body
            .iter()
            .map(|l| Vec3::new(l.x, l.y, -l.z))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use spatial::Dual;

    fn at_rest(centre: Vec3<f64>) -> SphereKinematics<f64> {
        SphereKinematics {
            centre_in_world: centre,
            centre_velocity_in_world: Vec3::zero(),
            angular_velocity_in_world: Vec3::zero(),
            radius: 0.02,
        }
    }

    /// A valid file: 6 spheres, `values` = locations, stiffness, dissipation.
    fn calibrated_json() -> String {
        let locations: Vec<[f64; 3]> = (0..6).map(|i| [0.01 * i as f64, -0.01, 0.02]).collect();
        let mut values: Vec<f64> = locations.iter().flatten().copied().collect();
        values.extend([1.6e6, 0.07]);
        format!(
            "{{\n  \"values\": {values:?},\n  \"sphere_locations\": {locations:?},\n  \"stiffness\": 1600000.0,\n  \"dissipation\": 0.07\n}}\n"
        )
    }

    /// Every bad file gives an error naming it and the place: serde_json's line and column for
    /// malformed text, a missing key and an overflowing number; the key for the checks after
    /// parsing; the path for a file that cannot be read.
    #[test]
    fn calibrated_json_errors_are_named() {
        let good = calibrated_json();
        let p = CalibratedContactParameters::parse(&good, "c.json").unwrap();
        assert_eq!(p.sphere_locations_in_body.len(), 6);
        let message = |text: &str| {
            CalibratedContactParameters::parse(text, "c.json")
                .unwrap_err()
                .to_string()
        };
        let cases = [
            // Malformed: the closing brace missing.
            (
                good.trim_end().trim_end_matches('}').to_string(),
                "line 6 column",
            ),
            // A key missing.
            (
                good.replace("\"dissipation\": 0.07", "\"damping\": 0.07"),
                "missing field `dissipation` at line 6",
            ),
            // An overflowing number (JSON has no NaN or infinity).
            (
                good.replace("\"stiffness\": 1600000.0", "\"stiffness\": 1e999"),
                "number out of range at line 4",
            ),
            (
                good.replace("1600000.0,\n", "-1.0,\n"),
                "`stiffness` must be finite and positive",
            ),
            (
                good.replace("\"dissipation\": 0.07", "\"dissipation\": 0.08"),
                "`dissipation` disagrees with `values[19]`",
            ),
            (
                good.replace("[0.0, -0.01, 0.02], ", ""),
                "`sphere_locations` has 5 entries",
            ),
            (
                good.replace("1600000.0, 0.07]", "1600000.0]"),
                "`values` has 19 entries",
            ),
        ];
        for (text, want) in cases {
            let m = message(&text);
            assert!(
                m.starts_with("`c.json`: ") && m.contains(want),
                "{m}\n{text}"
            );
        }
        let missing = std::path::Path::new("/nonexistent/contact.json");
        let e = CalibratedContactParameters::read(missing).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/contact.json"), "{e}");
    }

    /// d force / d (centre, velocity, stiffness, dissipation) by duals equals central
    /// differences (step 1e-7 in m, m/s; relative 1e-5 for the stiffness of ~1e6 N/m).
    #[test]
    fn derivatives_match_finite_differences() {
        let base = SmoothContactParameters::haralabidis2022(1.6e6, 0.07);
        let x0 = [0.01, 0.017, -0.02, 0.3, -0.2, 0.1, 1.6e6, 0.07];
        let eval = |x: [Dual<8>; 8]| {
            let mut p = base.cast::<Dual<8>>();
            p.stiffness = x[6];
            p.dissipation = x[7];
            let s = SphereKinematics {
                centre_in_world: Vec3::new(x[0], x[1], x[2]),
                centre_velocity_in_world: Vec3::new(x[3], x[4], x[5]),
                angular_velocity_in_world: Vec3::new(
                    Dual::constant(1.0),
                    Dual::constant(-2.0),
                    Dual::constant(3.0),
                ),
                radius: Dual::constant(0.02),
            };
            smooth_sphere_half_space_force(&p, &s, &HalfSpace::floor_y(Dual::constant(0.0)))
                .force_in_world
        };
        let xd: [Dual<8>; 8] = std::array::from_fn(|i| Dual::variable(x0[i], i));
        let f = eval(xd);
        for k in 0..8 {
            let h = if k == 6 { 1.0 } else { 1e-7 };
            let mut xp: [Dual<8>; 8] = std::array::from_fn(|i| Dual::constant(x0[i]));
            let mut xm = xp;
            xp[k].re += h;
            xm[k].re -= h;
            let (fp, fm) = (eval(xp), eval(xm));
            for (d, (a, b)) in [f.x, f.y, f.z].iter().zip([
                (fp.x.re, fm.x.re),
                (fp.y.re, fm.y.re),
                (fp.z.re, fm.z.re),
            ]) {
                let fd = (a - b) / (2.0 * h);
                let scale = 1.0 + fd.abs().max(d.re.abs() / if k == 6 { 1e6 } else { 1.0 });
                assert!(
                    (d.eps[k] - fd).abs() < 1e-4 * scale,
                    "direction {k}: {} vs {fd}",
                    d.eps[k]
                );
            }
        }
    }

    /// Above the plane only the smoothing's residue remains: the Hertz switch
    /// ½(1 + tanh(bd δ)) with bd = 300/m is 2.5e-3 at 1 cm clearance (0.28 N with the authors'
    /// stiffness) and 1.5e-8 at 3 cm (< 1e-4 N); the force falls monotonically with clearance.
    #[test]
    fn no_force_without_contact() {
        let p = SmoothContactParameters::haralabidis2022(1.6e6, 0.07);
        let hs = HalfSpace::floor_y(0.0);
        let mut last = f64::INFINITY;
        for clearance in [0.0, 0.005, 0.01, 0.02, 0.03, 0.05] {
            let f = smooth_sphere_half_space_force(
                &p,
                &at_rest(Vec3::new(0.0, 0.02 + clearance, 0.0)),
                &hs,
            );
            let n = f.force_in_world.norm();
            assert!(n < last, "clearance {clearance}: {n} ≥ {last}");
            last = n;
            if clearance >= 0.03 {
                assert!(n < 1e-4, "clearance {clearance}: {n}");
            }
        }
    }

    /// A sphere carrying a load W at rest settles where the smooth normal force equals W.
    /// Newton on the dual derivative finds δ; at that δ the paper's formula written out here,
    /// 4/3 k √(Rk) (δ² + cf)^¾ · ½(1 + tanh(bd δ)) (the Hunt–Crossley factors are 1 at rest),
    /// equals W to 1e-9 relative, and δ is within 0.5 % of the closed-form depth without the
    /// switch, √((W / (4/3 k √(Rk)))^(4/3) − cf) (the switch is 1 − e^(−2 bd δ) ≈ 1 − 2e-3 at
    /// δ ≈ 1 cm; note cf = 1e-5 m² is not negligible against δ² ≈ 1e-4 m²).
    #[test]
    fn static_equilibrium_depth() {
        let (e, r, w) = (1.6e6, 0.02, 120.0);
        let p = SmoothContactParameters::haralabidis2022(e, 0.07).cast::<Dual<1>>();
        let mut delta: f64 = 0.001;
        for _ in 0..50 {
            let s = SphereKinematics {
                centre_in_world: Vec3::new(
                    Dual::constant(0.0),
                    Dual::constant(r) - Dual::variable(delta, 0),
                    Dual::constant(0.0),
                ),
                centre_velocity_in_world: Vec3::zero(),
                angular_velocity_in_world: Vec3::zero(),
                radius: Dual::constant(r),
            };
            let f =
                smooth_sphere_half_space_force(&p, &s, &HalfSpace::floor_y(Dual::constant(0.0)));
            delta -= (f.force_in_world.y.re - w) / f.force_in_world.y.eps[0];
        }
        let k = 0.5 * e.powf(2.0 / 3.0);
        let c = 4.0 / 3.0 * k * (r * k).sqrt();
        let smooth = c * (delta * delta + 1e-5).powf(0.75) * 0.5 * (1.0 + (300.0 * delta).tanh());
        assert!((smooth - w).abs() < 1e-9 * w, "{smooth} vs {w}");
        let hertz = ((w / c).powf(4.0 / 3.0) - 1e-5).sqrt();
        assert!((delta - hertz).abs() < 5e-3 * hertz, "{delta} vs {hertz}");
    }

    /// Sliding fast, friction saturates at μd + μv v_s per unit normal force; at
    /// v_s = v_trans it peaks at μs (+ μv v_s).
    #[test]
    fn friction_saturation() {
        let p = SmoothContactParameters::haralabidis2022(1.6e6, 0.07);
        let hs = HalfSpace::floor_y(0.0);
        for (speed, expected) in [(5.0, 0.3 + 0.3 * 5.0), (0.2, 0.95 + 0.3 * 0.2)] {
            let mut s = at_rest(Vec3::new(0.0, 0.018, 0.0));
            s.centre_velocity_in_world = Vec3::new(speed, 0.0, 0.0);
            let f = smooth_sphere_half_space_force(&p, &s, &hs);
            let ratio = -f.force_in_world.x / f.force_in_world.y;
            // cf = 1e-5 inside the slip speed changes μ by < 1e-3 relative.
            let mu = if speed > 1.0 {
                expected + 2.0 * (0.95 - 0.3) / (1.0 + (speed / 0.2_f64).powi(2))
            } else {
                expected
            };
            assert!(
                (ratio - mu).abs() < 1e-3 * mu,
                "speed {speed}: {ratio} vs {mu}"
            );
            assert!(f.force_in_world.z.abs() < 1e-12);
        }
    }

    /// Mirror symmetry: reflecting the state in z reflects the force; spheres on a flat foot
    /// at rest give a centre of pressure at their centroid and no free moment.
    #[test]
    fn symmetry_and_centre_of_pressure() {
        let p = SmoothContactParameters::haralabidis2022(1.6e6, 0.07);
        let hs = HalfSpace::floor_y(0.0);
        let mut s = at_rest(Vec3::new(0.1, 0.019, 0.05));
        s.centre_velocity_in_world = Vec3::new(0.3, -0.1, 0.2);
        s.angular_velocity_in_world = Vec3::new(1.0, 2.0, -3.0);
        let f = smooth_sphere_half_space_force(&p, &s, &hs);
        let mut m = s;
        m.centre_in_world.z = -m.centre_in_world.z;
        m.centre_velocity_in_world.z = -m.centre_velocity_in_world.z;
        // An axial vector reflects as (−x, −y, z).
        m.angular_velocity_in_world = Vec3::new(-1.0, -2.0, -3.0);
        let g = smooth_sphere_half_space_force(&p, &m, &hs);
        assert!((f.force_in_world.x - g.force_in_world.x).abs() < 1e-9);
        assert!((f.force_in_world.y - g.force_in_world.y).abs() < 1e-9);
        assert!((f.force_in_world.z + g.force_in_world.z).abs() < 1e-9);

        let centres = [(0.0, 0.0), (0.2, 0.0), (0.2, 0.06), (0.0, 0.06)];
        let forces: Vec<_> = centres
            .iter()
            .map(|&(x, z)| {
                smooth_sphere_half_space_force(&p, &at_rest(Vec3::new(x, 0.019, z)), &hs)
            })
            .collect();
        let r = foot_reaction(&forces, &hs, 1.0);
        let cop = r.centre_of_pressure_in_world.unwrap();
        assert!((cop.x - 0.1).abs() < 1e-12 && (cop.z - 0.03).abs() < 1e-12 && cop.y.abs() < 1e-15);
        assert!(r.free_moment_in_world.unwrap().norm() < 1e-9);
        assert!(foot_reaction(&forces[..0], &hs, 1.0)
            .centre_of_pressure_in_world
            .is_none());
    }
}
