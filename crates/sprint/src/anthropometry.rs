//! A sprinter model generated from anthropometry, written as an OpenSim 4 `.osim` file.
//!
//! **Inertial parameters** are de Leva (1996, *J Biomech* 29:1223–1230), **Table 4, male
//! values** (the adjusted Zatsiorsky–Seluyanov parameters): segment mass as % of body mass,
//! centre-of-mass position as % of the segment length from its origin landmark, and radii of
//! gyration (% of segment length) about the sagittal (antero-posterior, OpenSim x), transverse
//! (medio-lateral, z) and longitudinal (y) axes. Segment lengths are de Leva's longitudinal
//! lengths for his male reference subject (stature 1.741 m) scaled by `height / 1.741`.
//!
//! **Layout** is the 37-coordinate, 20-body model of Hamner et al. (2010) used by both papers
//! (2022 paper, Fig. 2): bodies, joint names, coordinate names, joint axes and the coordinate
//! ranges of the authors' sprint model (`sprinter_hamner37dof_contact.osim`: knee flexion to
//! 145°, as in the 2018 abstract). Every coordinate is unlocked (the papers track all 37).
//! Differences from Hamner, chosen for a model that owes nothing to external files:
//! - The knee is a `PinJoint` with a fixed medio-lateral axis at the knee joint centre (Hamner
//!   couples two knee translations to the angle with splines).
//! - de Leva segments map onto bodies as: pelvis = lower trunk (OMPH–MIDH); torso = head +
//!   upper + middle trunk (their combined mass, centre of mass and inertia by the parallel-axis
//!   theorem); femur = thigh; tibia = shank; talus + calcn + toes = foot, split in Hamner's
//!   mass proportions with Hamner's centres of mass and inertias scaled (de Leva has one foot
//!   segment); humerus = upper arm; ulna and radius = half the forearm each; hand = hand.
//! - Geometry off the segment's long axis (joint offsets, markers, contact spheres) is Hamner's
//!   generic geometry scaled per body by `de Leva length / Hamner length` of that body, as
//!   OpenSim's ScaleTool scales a body uniformly.
//! - Principal axes of inertia are the body axes.
//!
//! **Contact** (2022 paper, "Musculoskeletal model"): four `ContactSphere`s on each calcaneus
//! (`right_3`…`right_6`) and two on each toes body (`right_1`, `right_2`), the authors' naming
//! and order, a `ContactHalfSpace` `floor` at y = 0 and one `SmoothSphereHalfSpaceForce` per
//! sphere with the authors' calibrated stiffness and dissipation
//! (`contact_parameters_simultaneous_calibration.json`) and friction coefficients.
//!
//! At the default pose every coordinate is zero except `pelvis_ty`, which stands the model on
//! the floor: the lowest sphere touches y = 0. (Stacked de Leva lengths put the vertex of the
//! default 1.79 m sprinter at about 1.80 m: de Leva's segments are not a partition of stature.)

use crate::output::{write_atomic, WriteError};
use model::multibody::Side;
use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::path::Path;
use thiserror::Error;

/// de Leva's male reference stature (m), Table 4 of de Leva (1996).
pub const DE_LEVA_MALE_STATURE_M: f64 = 1.741;

/// Errors from building or writing a sprinter model.
#[derive(Debug, Error)]
pub enum AnthropometryError {
    #[error("anthropometry: `{field}` = {value} is invalid: {reason}")]
    BadValue {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One de Leva (1996) Table 4 male segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeLevaSegment {
    /// Longitudinal length for the 1.741 m reference male (m).
    pub length_m: f64,
    /// Mass as a fraction of body mass.
    pub mass_fraction: f64,
    /// Centre of mass from the origin landmark, as a fraction of the length.
    pub com_fraction: f64,
    /// Radius of gyration about the sagittal (antero-posterior) axis, fraction of the length.
    pub r_sagittal: f64,
    /// Radius of gyration about the transverse (medio-lateral) axis, fraction of the length.
    pub r_transverse: f64,
    /// Radius of gyration about the longitudinal axis, fraction of the length.
    pub r_longitudinal: f64,
}

const fn seg(len_mm: f64, mass_pct: f64, com_pct: f64, rs: f64, rt: f64, rl: f64) -> DeLevaSegment {
    DeLevaSegment {
        length_m: len_mm / 1000.0,
        mass_fraction: mass_pct / 100.0,
        com_fraction: com_pct / 100.0,
        r_sagittal: rs / 100.0,
        r_transverse: rt / 100.0,
        r_longitudinal: rl / 100.0,
    }
}

/// de Leva (1996) Table 4, male. Origin landmark first: head VERT–CERV.
pub const DE_LEVA_HEAD: DeLevaSegment = seg(242.9, 6.94, 59.76, 36.2, 37.6, 31.2);
/// Upper trunk CERV–XYPH.
pub const DE_LEVA_UPPER_TRUNK: DeLevaSegment = seg(242.1, 15.96, 29.99, 71.6, 45.4, 65.9);
/// Middle trunk XYPH–OMPH.
pub const DE_LEVA_MIDDLE_TRUNK: DeLevaSegment = seg(215.5, 16.33, 45.02, 48.2, 38.3, 46.8);
/// Lower trunk OMPH–MIDH.
pub const DE_LEVA_LOWER_TRUNK: DeLevaSegment = seg(145.7, 11.17, 61.15, 61.5, 55.1, 58.7);
/// Upper arm SJC–EJC.
pub const DE_LEVA_UPPER_ARM: DeLevaSegment = seg(281.7, 2.71, 57.72, 28.5, 26.9, 15.8);
/// Forearm EJC–WJC.
pub const DE_LEVA_FOREARM: DeLevaSegment = seg(268.9, 1.62, 45.74, 27.6, 26.5, 12.1);
/// Hand WJC–MET3.
pub const DE_LEVA_HAND: DeLevaSegment = seg(86.2, 0.61, 79.00, 62.8, 51.3, 40.1);
/// Thigh HJC–KJC.
pub const DE_LEVA_THIGH: DeLevaSegment = seg(422.2, 14.16, 40.95, 32.9, 32.9, 14.9);
/// Shank KJC–LMAL.
pub const DE_LEVA_SHANK: DeLevaSegment = seg(434.0, 4.33, 44.59, 25.5, 24.9, 10.3);
/// Foot HEEL–TTIP.
pub const DE_LEVA_FOOT: DeLevaSegment = seg(258.1, 1.37, 44.15, 25.7, 24.5, 12.4);

/// Parameters of the smooth Hunt–Crossley contact (OpenSim `SmoothSphereHalfSpaceForce`).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactParameters {
    /// Sphere radius (m); the sprint model's spheres have 0.02 m.
    pub sphere_radius_m: f64,
    /// Plane-strain modulus (N/m²), common to all spheres.
    pub stiffness: f64,
    /// Hunt–Crossley dissipation (s/m), common to all spheres.
    pub dissipation: f64,
    pub static_friction: f64,
    pub dynamic_friction: f64,
    pub viscous_friction: f64,
    /// Slip speed of peak static friction (m/s).
    pub transition_velocity: f64,
    /// tanh smoothing of the Hertz force (OpenSim default 300).
    pub hertz_smoothing: f64,
    /// tanh smoothing of the Hunt–Crossley force (OpenSim default 50).
    pub hunt_crossley_smoothing: f64,
}

impl ContactParameters {
    /// The authors' values: stiffness and dissipation of their multi-trial calibration
    /// (`contact_parameters_simultaneous_calibration.json`), friction 0.95 / 0.3 / 0.3 from
    /// their code, radius 0.02 m of their model; transition velocity and smoothing are
    /// OpenSim Moco's example values (not stated by the authors).
    pub fn haralabidis2022() -> Self {
        ContactParameters {
            sphere_radius_m: 0.02,
            stiffness: 1_602_213.464_769_314_5,
            dissipation: 0.072_498_832_401_045_71,
            static_friction: 0.95,
            dynamic_friction: 0.3,
            viscous_friction: 0.3,
            transition_velocity: 0.2,
            hertz_smoothing: 300.0,
            hunt_crossley_smoothing: 50.0,
        }
    }

    /// Checks every value is finite and physically admissible.
    pub fn validate(&self) -> Result<(), AnthropometryError> {
        let positive = [
            ("sphere_radius_m", self.sphere_radius_m),
            ("stiffness", self.stiffness),
            ("transition_velocity", self.transition_velocity),
            ("hertz_smoothing", self.hertz_smoothing),
            ("hunt_crossley_smoothing", self.hunt_crossley_smoothing),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(AnthropometryError::BadValue {
                    field,
                    value,
                    reason: "must be finite and > 0",
                });
            }
        }
        let non_negative = [
            ("dissipation", self.dissipation),
            ("static_friction", self.static_friction),
            ("dynamic_friction", self.dynamic_friction),
            ("viscous_friction", self.viscous_friction),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(AnthropometryError::BadValue {
                    field,
                    value,
                    reason: "must be finite and >= 0",
                });
            }
        }
        Ok(())
    }
}

impl Default for ContactParameters {
    fn default() -> Self {
        Self::haralabidis2022()
    }
}

/// Stature, body mass and contact parameters of the generated sprinter. Always valid:
/// construct with [`Anthropometry::new`] (or `default()`, the 2022 paper's athlete).
#[derive(Clone, Debug, PartialEq)]
pub struct Anthropometry {
    height_m: f64,
    mass_kg: f64,
    contact: ContactParameters,
}

/// Plausible human statures (m): outside this the de Leva proportions are meaningless.
const HEIGHT_RANGE_M: (f64, f64) = (0.5, 2.5);

impl Anthropometry {
    /// The 2022 paper's athlete: 1.79 m, 72.2 kg.
    pub const HARALABIDIS2022_HEIGHT_M: f64 = 1.79;
    pub const HARALABIDIS2022_MASS_KG: f64 = 72.2;

    pub fn new(height_m: f64, mass_kg: f64) -> Result<Self, AnthropometryError> {
        Self::with_contact(height_m, mass_kg, ContactParameters::haralabidis2022())
    }

    pub fn with_contact(
        height_m: f64,
        mass_kg: f64,
        contact: ContactParameters,
    ) -> Result<Self, AnthropometryError> {
        if !(height_m.is_finite() && height_m >= HEIGHT_RANGE_M.0 && height_m <= HEIGHT_RANGE_M.1) {
            return Err(AnthropometryError::BadValue {
                field: "height_m",
                value: height_m,
                reason: "must be between 0.5 and 2.5 m",
            });
        }
        if !(mass_kg.is_finite() && mass_kg > 0.0) {
            return Err(AnthropometryError::BadValue {
                field: "mass_kg",
                value: mass_kg,
                reason: "must be finite and > 0",
            });
        }
        contact.validate()?;
        Ok(Anthropometry {
            height_m,
            mass_kg,
            contact,
        })
    }

    pub fn height_m(&self) -> f64 {
        self.height_m
    }
    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }
    pub fn contact(&self) -> &ContactParameters {
        &self.contact
    }
}

impl Default for Anthropometry {
    fn default() -> Self {
        Anthropometry {
            height_m: Self::HARALABIDIS2022_HEIGHT_M,
            mass_kg: Self::HARALABIDIS2022_MASS_KG,
            contact: ContactParameters::haralabidis2022(),
        }
    }
}

/// A rigid body: mass, centre of mass and inertia about the centre of mass in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct BodySpec {
    pub name: String,
    pub mass_kg: f64,
    pub com_in_body: [f64; 3],
    /// `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` about the centre of mass (kg m²), OpenSim's order.
    pub inertia: [f64; 6],
}

/// Whether a coordinate is an angle or a length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionType {
    Rotational,
    Translational,
}

/// A generalised coordinate (SI units: rad or m).
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateSpec {
    pub name: String,
    pub motion: MotionType,
    pub range: [f64; 2],
    pub default_value: f64,
}

/// One `TransformAxis` of a `CustomJoint`: its axis (in the parent offset frame) and the
/// index of the joint coordinate driving it with slope 1, or `None` for a constant zero.
#[derive(Clone, Debug, PartialEq)]
pub struct TransformAxisSpec {
    pub axis: [f64; 3],
    pub coordinate: Option<usize>,
}

/// A `CustomJoint`'s `SpatialTransform`: rotations 1–3 then translations 1–3.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialTransformSpec {
    pub rotations: [TransformAxisSpec; 3],
    pub translations: [TransformAxisSpec; 3],
}

/// Joint type as written in the `.osim`.
#[derive(Clone, Debug, PartialEq)]
pub enum JointKind {
    /// `CustomJoint`: rotations 1–3 then translations 1–3 (OpenSim's `SpatialTransform`).
    Custom(Box<SpatialTransformSpec>),
    /// `PinJoint`: one rotation about the z axis of the joint frames.
    Pin,
}

/// A joint. The child frame is the child body's origin; the parent frame sits at
/// `location_in_parent`, both with zero orientation, so at zero coordinates the child body's
/// axes are parallel to the parent's.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    pub name: String,
    /// `ground` or a body name.
    pub parent: String,
    pub child: String,
    pub location_in_parent: [f64; 3],
    pub kind: JointKind,
    pub coordinates: Vec<CoordinateSpec>,
}

/// A `ContactSphere` on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereSpec {
    pub name: String,
    pub body: String,
    pub location_in_body: [f64; 3],
    pub radius_m: f64,
}

/// A `Marker` fixed on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSpec {
    pub name: String,
    pub body: String,
    pub location_in_body: [f64; 3],
}

/// The generated model as plain data (what [`SprinterModel::to_osim_xml`] writes).
#[derive(Clone, Debug, PartialEq)]
pub struct SprinterModel {
    pub name: String,
    pub bodies: Vec<BodySpec>,
    /// In tree order: a joint's parent is `ground` or the child of an earlier joint.
    pub joints: Vec<JointSpec>,
    pub spheres: Vec<SphereSpec>,
    pub markers: Vec<MarkerSpec>,
    pub contact: ContactParameters,
    /// Height of the floor plane (m); the `ContactHalfSpace` normal is +y.
    pub floor_height_m: f64,
    pub gravity: [f64; 3],
}

/// Standard gravity (m/s²), as in every OpenSim model; y is up.
const GRAVITY: [f64; 3] = [0.0, -9.80665, 0.0];

// Hamner et al. (2010) generic model geometry (right side, metres, in the frame of the body
// named), from `FullBodyModel_Hamner2010_v2_0.osim`. Scaled per body below.
const HAMNER_HIP_IN_PELVIS: [f64; 3] = [-0.0707, -0.0661, 0.0835];
const HAMNER_BACK_IN_PELVIS: [f64; 3] = [-0.1007, 0.0815, 0.0];
/// Hamner's knee translation at `knee_angle = 0` (its spline: −0.3966 m at −10°, −0.3953 m
/// at +9°).
const HAMNER_THIGH_LENGTH_M: f64 = 0.396;
const HAMNER_SHANK_LENGTH_M: f64 = 0.43;
/// Heel to toe tip of Hamner's foot: heel 0.02 m behind the calcn origin (its `R.Heel`
/// marker), MTP joint 0.1788 m ahead, about 0.05 m of toes (an estimate: the generic model's
/// foot meshes are not distributed with it).
const HAMNER_FOOT_LENGTH_M: f64 = 0.25;
const HAMNER_SUBTALAR_IN_TALUS: [f64; 3] = [-0.04877, -0.04195, 0.00792];
const HAMNER_MTP_IN_CALCN: [f64; 3] = [0.1788, -0.002, 0.00108];
/// Hamner's `C7` marker: the torso's cervicale (CERV), its long axis from the lumbar joint.
const HAMNER_C7_IN_TORSO: [f64; 3] = [-0.07, 0.44, 0.0];
const HAMNER_SHOULDER_IN_TORSO: [f64; 3] = [0.003155, 0.3715, 0.17];
const HAMNER_ELBOW_IN_HUMERUS: [f64; 3] = [0.013144, -0.286273, -0.009595];
const HAMNER_RADIOULNAR_IN_ULNA: [f64; 3] = [-0.006727, -0.013007, 0.026083];
const HAMNER_WRIST_IN_RADIUS: [f64; 3] = [-0.008797, -0.235841, 0.01361];
/// Hamner's `RHNknuckle` marker: the third metacarpal head (MET3).
const HAMNER_MET3_IN_HAND: [f64; 3] = [-0.02193, -0.05913, 0.00021];
/// Hamner's foot bodies: (mass kg, centre of mass, principal inertia about it).
const HAMNER_TALUS: (f64, [f64; 3], [f64; 3]) = (0.1, [0.0, 0.0, 0.0], [0.001, 0.001, 0.001]);
const HAMNER_CALCN: (f64, [f64; 3], [f64; 3]) = (1.25, [0.1, 0.03, 0.0], [0.0014, 0.0039, 0.0041]);
const HAMNER_TOES: (f64, [f64; 3], [f64; 3]) =
    (0.2166, [0.0346, 0.006, -0.0175], [0.0001, 0.0011, 0.001]);

// Oblique joint axes of Hamner's model (right side), rotation1 then the two constant axes.
const ANKLE_AXES: [[f64; 3]; 3] = [
    [-0.10501355, -0.17402245, 0.97912632],
    [0.0, 1.0, 0.0],
    [0.97912632, 0.0, 0.10501355],
];
const SUBTALAR_AXES: [[f64; 3]; 3] = [
    [0.78717961, 0.60474746, -0.12094949],
    [0.0, 1.0, 0.0],
    [-0.12094949, 0.0, -0.78717961],
];
const MTP_AXES: [[f64; 3]; 3] = [
    [-0.5809544, 0.0, 0.81393611],
    [0.0, 1.0, 0.0],
    [0.81393611, 0.0, 0.5809544],
];
const ELBOW_AXES: [[f64; 3]; 3] = [
    [0.22604696, 0.022269, 0.97386183],
    [0.0, 1.0, 0.0],
    [0.97386183, 0.0, -0.22604696],
];
const PRO_SUP_AXES: [[f64; 3]; 3] = [
    [0.05639803, 0.99840646, 0.001952],
    [0.0, 1.0, 0.0],
    [0.001952, 0.0, -0.05639803],
];
/// Flexion (z), adduction (x), internal rotation (y): hip, lumbar, shoulder, wrist.
const ZXY_AXES: [[f64; 3]; 3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

/// Contact-sphere centres (right side) in Hamner's generic calcn / toes frames (x forward,
/// z lateral), scaled with the foot: heel medial and lateral, lateral midfoot (fifth
/// metatarsal base) and first metatarsal head on the calcaneus; hallux and lesser toes on the
/// toes. The centres sit one radius above a sole plane 0.02 m (generic) below the calcn origin.
const REARFOOT_SPHERES_XZ: [(&str, f64, f64); 4] = [
    ("right_3", 0.02, -0.012),
    ("right_4", 0.02, 0.018),
    ("right_5", 0.11, 0.035),
    ("right_6", 0.16, -0.02),
];
const FOREFOOT_SPHERES_XZ: [(&str, f64, f64); 2] =
    [("right_1", 0.045, -0.015), ("right_2", 0.025, 0.03)];
const HAMNER_SOLE_BELOW_CALCN_M: f64 = 0.02;

/// A handful of Hamner's markers (right side, generic frame of the body), scaled with it.
const MARKERS_CENTRAL: [(&str, &str, [f64; 3]); 4] = [
    ("R.ASIS", "pelvis", [0.02, 0.03, 0.128]),
    ("L.ASIS", "pelvis", [0.02, 0.03, -0.128]),
    ("V.Sacral", "pelvis", [-0.16, 0.04, 0.0]),
    ("C7", "torso", [-0.07, 0.44, 0.0]),
];
const MARKERS_SIDED: [(&str, &str, [f64; 3]); 7] = [
    ("Acromium", "torso", [-0.03, 0.42, 0.15]),
    ("Knee.Lat", "femur", [0.0, -0.404, 0.05]),
    ("Ankle.Lat", "tibia", [-0.005, -0.41, 0.053]),
    ("Heel", "calcn", [-0.02, 0.02, 0.0]),
    ("Midfoot.Lat", "calcn", [0.12, 0.02, 0.05]),
    ("Elbow", "humerus", [0.00729, -0.28128, 0.06786]),
    ("Wrist.Lat", "radius", [-0.00316, -0.22312, 0.04988]),
];

/// Coordinate ranges of the authors' sprint model (rad), right side; left is the same. Their
/// file rounds to 8 decimals; these are the exact angles (90°, 120°, 145°, 10°, 70°).
const RANGE_PELVIS_ROT: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2];
const RANGE_HIP: [f64; 2] = [-TWO_THIRDS_PI, TWO_THIRDS_PI];
const RANGE_KNEE: [f64; 2] = [-2.530_727_415_391_778, 0.174_532_925_199_432_95];
const RANGE_HALF_PI: [f64; 2] = [-FRAC_PI_2, FRAC_PI_2];
const RANGE_ARM_FLEX: [f64; 2] = [-2.0, 2.0];
const RANGE_ARM_ADD: [f64; 2] = [-TWO_THIRDS_PI, FRAC_PI_2];
const RANGE_ELBOW: [f64; 2] = [0.0, 2.618];
const RANGE_PRO_SUP: [f64; 2] = [0.0, FRAC_PI_2];
const RANGE_WRIST_FLEX: [f64; 2] = [-1.221_730_476_396_030_6, 1.221_730_476_396_030_6];
const RANGE_WRIST_DEV: [f64; 2] = [-1.0, 1.0];
/// 120° in radians.
const TWO_THIRDS_PI: f64 = 2.094_395_102_393_195_7;

fn scale(v: [f64; 3], f: f64) -> [f64; 3] {
    [v[0] * f, v[1] * f, v[2] * f]
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}
/// Point `fraction` of the way from `a` to `b`.
fn lerp(a: [f64; 3], b: [f64; 3], fraction: f64) -> [f64; 3] {
    add(a, scale(sub(b, a), fraction))
}
/// Reflection through the sagittal plane (right to left) of a point.
fn mirror_point(v: [f64; 3]) -> [f64; 3] {
    [v[0], v[1], -v[2]]
}
/// Reflection of a rotation axis (a pseudovector): `(-x, -y, z)`, as in Hamner's left side.
fn mirror_axis(v: [f64; 3]) -> [f64; 3] {
    [-v[0], -v[1], v[2]]
}

/// Principal inertia about the centre of mass from de Leva radii: sagittal → x, longitudinal
/// → y, transverse → z (for a segment whose long axis is the body's y axis).
fn de_leva_inertia(s: &DeLevaSegment, mass: f64, length: f64) -> [f64; 3] {
    let i = |r: f64| mass * (r * length) * (r * length);
    [i(s.r_sagittal), i(s.r_longitudinal), i(s.r_transverse)]
}

/// Inertia tensor `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` of a point mass at `r` (parallel-axis
/// term `m (|r|² E − r rᵀ)`), added to `acc`.
fn add_parallel_axis(acc: &mut [f64; 6], mass: f64, r: [f64; 3]) {
    let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    acc[0] += mass * (r2 - r[0] * r[0]);
    acc[1] += mass * (r2 - r[1] * r[1]);
    acc[2] += mass * (r2 - r[2] * r[2]);
    acc[3] -= mass * r[0] * r[1];
    acc[4] -= mass * r[0] * r[2];
    acc[5] -= mass * r[1] * r[2];
}

/// Right-side geometry mirrored onto the left across the sagittal (x–y) plane, and the
/// contact-sphere and marker name prefixes of the sprint model (`right_1`, `R.Heel`).
trait Mirror {
    fn point(self, v: [f64; 3]) -> [f64; 3];
    fn axis(self, v: [f64; 3]) -> [f64; 3];
    fn sphere_prefix(self) -> &'static str;
    fn marker_prefix(self) -> &'static str;
}

impl Mirror for Side {
    fn point(self, v: [f64; 3]) -> [f64; 3] {
        match self {
            Side::Right => v,
            Side::Left => mirror_point(v),
        }
    }
    fn axis(self, v: [f64; 3]) -> [f64; 3] {
        match self {
            Side::Right => v,
            Side::Left => mirror_axis(v),
        }
    }
    fn sphere_prefix(self) -> &'static str {
        match self {
            Side::Right => "right_",
            Side::Left => "left_",
        }
    }
    fn marker_prefix(self) -> &'static str {
        match self {
            Side::Right => "R.",
            Side::Left => "L.",
        }
    }
}

fn rotational(name: String, range: [f64; 2]) -> CoordinateSpec {
    CoordinateSpec {
        name,
        motion: MotionType::Rotational,
        range,
        default_value: 0.0,
    }
}

fn constant_translations() -> [TransformAxisSpec; 3] {
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|axis| TransformAxisSpec {
        axis,
        coordinate: None,
    })
}

/// A `CustomJoint` whose `n` first rotation axes are driven by the joint's coordinates.
fn custom_rotations(axes: [[f64; 3]; 3], side: Option<Side>, driven: usize) -> JointKind {
    let axis = |k: usize| side.map_or(axes[k], |s| s.axis(axes[k]));
    JointKind::Custom(Box::new(SpatialTransformSpec {
        rotations: [0, 1, 2].map(|k| TransformAxisSpec {
            axis: axis(k),
            coordinate: (k < driven).then_some(k),
        }),
        translations: constant_translations(),
    }))
}

/// Per-body scale factors and de Leva lengths for one stature.
struct Lengths {
    pelvis: f64,
    thigh: f64,
    shank: f64,
    foot: f64,
    torso: f64,
    upper_arm: f64,
    forearm: f64,
    hand: f64,
}

impl Lengths {
    fn new(height_m: f64) -> Self {
        let s = height_m / DE_LEVA_MALE_STATURE_M;
        Lengths {
            pelvis: DE_LEVA_LOWER_TRUNK.length_m * s,
            thigh: DE_LEVA_THIGH.length_m * s,
            shank: DE_LEVA_SHANK.length_m * s,
            foot: DE_LEVA_FOOT.length_m * s,
            torso: (DE_LEVA_MIDDLE_TRUNK.length_m + DE_LEVA_UPPER_TRUNK.length_m) * s,
            upper_arm: DE_LEVA_UPPER_ARM.length_m * s,
            forearm: DE_LEVA_FOREARM.length_m * s,
            hand: DE_LEVA_HAND.length_m * s,
        }
    }
}

/// Builds the sprinter model description (see the module doc for every modelling choice).
pub fn sprinter_model(params: &Anthropometry) -> SprinterModel {
    let mass = params.mass_kg;
    let s = params.height_m / DE_LEVA_MALE_STATURE_M;
    let len = Lengths::new(params.height_m);

    // Per-body scale of Hamner's generic geometry: de Leva length / Hamner length.
    let midh_hamner = [HAMNER_HIP_IN_PELVIS[0], HAMNER_HIP_IN_PELVIS[1], 0.0];
    let f_pelvis = len.pelvis / norm(sub(HAMNER_BACK_IN_PELVIS, midh_hamner));
    let f_femur = len.thigh / HAMNER_THIGH_LENGTH_M;
    let f_tibia = len.shank / HAMNER_SHANK_LENGTH_M;
    let f_foot = len.foot / HAMNER_FOOT_LENGTH_M;
    let f_torso = len.torso / norm(HAMNER_C7_IN_TORSO);
    let f_humerus = len.upper_arm / norm(HAMNER_ELBOW_IN_HUMERUS);
    let wrist_in_ulna_hamner = add(HAMNER_RADIOULNAR_IN_ULNA, HAMNER_WRIST_IN_RADIUS);
    let f_forearm = len.forearm / norm(wrist_in_ulna_hamner);
    let f_hand = len.hand / norm(HAMNER_MET3_IN_HAND);
    let body_scale = |generic_body: &str| match generic_body {
        "pelvis" => f_pelvis,
        "femur" => f_femur,
        "tibia" => f_tibia,
        "talus" | "calcn" | "toes" => f_foot,
        "torso" => f_torso,
        "humerus" => f_humerus,
        "ulna" | "radius" => f_forearm,
        _ => f_hand,
    };

    let mut bodies = Vec::with_capacity(20);
    let mut joints = Vec::with_capacity(20);

    // Pelvis = de Leva lower trunk, OMPH (lumbar joint) to MIDH (mid-hip).
    let hip_r = scale(HAMNER_HIP_IN_PELVIS, f_pelvis);
    let midh = [hip_r[0], hip_r[1], 0.0];
    let omph = scale(HAMNER_BACK_IN_PELVIS, f_pelvis);
    let lt = &DE_LEVA_LOWER_TRUNK;
    let pelvis_mass = lt.mass_fraction * mass;
    let pi = de_leva_inertia(lt, pelvis_mass, len.pelvis);
    bodies.push(BodySpec {
        name: "pelvis".into(),
        mass_kg: pelvis_mass,
        com_in_body: lerp(omph, midh, lt.com_fraction),
        inertia: [pi[0], pi[1], pi[2], 0.0, 0.0, 0.0],
    });
    let pelvis_coords = vec![
        rotational("pelvis_tilt".into(), RANGE_PELVIS_ROT),
        rotational("pelvis_list".into(), RANGE_PELVIS_ROT),
        rotational("pelvis_rotation".into(), RANGE_PELVIS_ROT),
        CoordinateSpec {
            name: "pelvis_tx".into(),
            motion: MotionType::Translational,
            range: [-5.0, 10.0],
            default_value: 0.0,
        },
        CoordinateSpec {
            name: "pelvis_ty".into(),
            motion: MotionType::Translational,
            range: [-1.0, 2.0],
            default_value: 0.0, // set below, once the feet exist
        },
        CoordinateSpec {
            name: "pelvis_tz".into(),
            motion: MotionType::Translational,
            range: [-3.0, 3.0],
            default_value: 0.0,
        },
    ];
    joints.push(JointSpec {
        name: "ground_pelvis".into(),
        parent: "ground".into(),
        child: "pelvis".into(),
        location_in_parent: [0.0; 3],
        kind: JointKind::Custom(Box::new(SpatialTransformSpec {
            rotations: [0, 1, 2].map(|k| TransformAxisSpec {
                axis: ZXY_AXES[k],
                coordinate: Some(k),
            }),
            translations: [0, 1, 2].map(|k| TransformAxisSpec {
                axis: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]][k],
                coordinate: Some(3 + k),
            }),
        })),
        coordinates: pelvis_coords,
    });

    let mut spheres = Vec::with_capacity(12);
    let (talus_mass_h, calcn_mass_h, toes_mass_h) = (HAMNER_TALUS.0, HAMNER_CALCN.0, HAMNER_TOES.0);
    let foot_mass_hamner = talus_mass_h + calcn_mass_h + toes_mass_h;
    let foot_mass = DE_LEVA_FOOT.mass_fraction * mass;
    let radius = params.contact.sphere_radius_m;

    for side in [Side::Right, Side::Left] {
        let sfx = side.suffix();
        let name = |base: &str| format!("{base}{sfx}");

        // Thigh: HJC (origin) to KJC.
        let knee = [0.0, -len.thigh, 0.0];
        let thigh_mass = DE_LEVA_THIGH.mass_fraction * mass;
        let ti = de_leva_inertia(&DE_LEVA_THIGH, thigh_mass, len.thigh);
        bodies.push(BodySpec {
            name: name("femur"),
            mass_kg: thigh_mass,
            com_in_body: lerp([0.0; 3], knee, DE_LEVA_THIGH.com_fraction),
            inertia: [ti[0], ti[1], ti[2], 0.0, 0.0, 0.0],
        });
        joints.push(JointSpec {
            name: name("hip"),
            parent: "pelvis".into(),
            child: name("femur"),
            location_in_parent: side.point(hip_r),
            kind: custom_rotations(ZXY_AXES, Some(side), 3),
            coordinates: vec![
                rotational(name("hip_flexion"), RANGE_HIP),
                rotational(name("hip_adduction"), RANGE_HIP),
                rotational(name("hip_rotation"), RANGE_HIP),
            ],
        });

        // Shank: KJC (origin) to LMAL (ankle joint).
        let ankle = [0.0, -len.shank, 0.0];
        let shank_mass = DE_LEVA_SHANK.mass_fraction * mass;
        let si = de_leva_inertia(&DE_LEVA_SHANK, shank_mass, len.shank);
        bodies.push(BodySpec {
            name: name("tibia"),
            mass_kg: shank_mass,
            com_in_body: lerp([0.0; 3], ankle, DE_LEVA_SHANK.com_fraction),
            inertia: [si[0], si[1], si[2], 0.0, 0.0, 0.0],
        });
        joints.push(JointSpec {
            name: name("knee"),
            parent: name("femur"),
            child: name("tibia"),
            location_in_parent: knee,
            kind: JointKind::Pin,
            coordinates: vec![rotational(name("knee_angle"), RANGE_KNEE)],
        });

        // Foot: de Leva's foot mass in Hamner's talus/calcn/toes proportions.
        let foot_part = |(m_h, com_h, i_h): (f64, [f64; 3], [f64; 3]), body: String| {
            let m = foot_mass * m_h / foot_mass_hamner;
            let k = m / m_h * f_foot * f_foot;
            BodySpec {
                name: body,
                mass_kg: m,
                com_in_body: side.point(scale(com_h, f_foot)),
                inertia: [i_h[0] * k, i_h[1] * k, i_h[2] * k, 0.0, 0.0, 0.0],
            }
        };
        bodies.push(foot_part(HAMNER_TALUS, name("talus")));
        joints.push(JointSpec {
            name: name("ankle"),
            parent: name("tibia"),
            child: name("talus"),
            location_in_parent: ankle,
            kind: custom_rotations(ANKLE_AXES, Some(side), 1),
            coordinates: vec![rotational(name("ankle_angle"), RANGE_HALF_PI)],
        });
        bodies.push(foot_part(HAMNER_CALCN, name("calcn")));
        joints.push(JointSpec {
            name: name("subtalar"),
            parent: name("talus"),
            child: name("calcn"),
            location_in_parent: side.point(scale(HAMNER_SUBTALAR_IN_TALUS, f_foot)),
            kind: custom_rotations(SUBTALAR_AXES, Some(side), 1),
            coordinates: vec![rotational(name("subtalar_angle"), RANGE_HALF_PI)],
        });
        bodies.push(foot_part(HAMNER_TOES, name("toes")));
        let mtp = side.point(scale(HAMNER_MTP_IN_CALCN, f_foot));
        joints.push(JointSpec {
            name: name("mtp"),
            parent: name("calcn"),
            child: name("toes"),
            location_in_parent: mtp,
            kind: custom_rotations(MTP_AXES, Some(side), 1),
            coordinates: vec![rotational(name("mtp_angle"), RANGE_HALF_PI)],
        });

        // Spheres: centres one radius above the sole plane.
        let sole_y = -HAMNER_SOLE_BELOW_CALCN_M * f_foot;
        for (label, x, z) in FOREFOOT_SPHERES_XZ {
            let in_calcn = [x * f_foot + mtp[0], sole_y + radius, 0.0];
            spheres.push(SphereSpec {
                name: label.replacen("right_", side.sphere_prefix(), 1),
                body: name("toes"),
                location_in_body: [
                    in_calcn[0] - mtp[0],
                    in_calcn[1] - mtp[1],
                    side.point([0.0, 0.0, z * f_foot])[2],
                ],
                radius_m: radius,
            });
        }
        for (label, x, z) in REARFOOT_SPHERES_XZ {
            spheres.push(SphereSpec {
                name: label.replacen("right_", side.sphere_prefix(), 1),
                body: name("calcn"),
                location_in_body: side.point([x * f_foot, sole_y + radius, z * f_foot]),
                radius_m: radius,
            });
        }
    }

    // Torso = head + upper trunk + middle trunk, along OMPH (lumbar joint, origin) → CERV.
    let axis = scale(HAMNER_C7_IN_TORSO, 1.0 / norm(HAMNER_C7_IN_TORSO));
    let (mt, ut, hd) = (&DE_LEVA_MIDDLE_TRUNK, &DE_LEVA_UPPER_TRUNK, &DE_LEVA_HEAD);
    let xyph = scale(axis, mt.length_m * s);
    let cerv = scale(axis, (mt.length_m + ut.length_m) * s);
    let vert = scale(axis, (mt.length_m + ut.length_m + hd.length_m) * s);
    let parts = [
        (mt, lerp(xyph, [0.0; 3], mt.com_fraction)),
        (ut, lerp(cerv, xyph, ut.com_fraction)),
        (hd, lerp(vert, cerv, hd.com_fraction)),
    ];
    let torso_mass: f64 = parts.iter().map(|(p, _)| p.mass_fraction * mass).sum();
    let mut torso_com = [0.0; 3];
    for (p, c) in &parts {
        torso_com = add(torso_com, scale(*c, p.mass_fraction * mass / torso_mass));
    }
    let mut torso_inertia = [0.0; 6];
    for (p, c) in &parts {
        let m = p.mass_fraction * mass;
        let own = de_leva_inertia(p, m, p.length_m * s);
        for k in 0..3 {
            torso_inertia[k] += own[k];
        }
        add_parallel_axis(&mut torso_inertia, m, sub(*c, torso_com));
    }
    bodies.push(BodySpec {
        name: "torso".into(),
        mass_kg: torso_mass,
        com_in_body: torso_com,
        inertia: torso_inertia,
    });
    joints.push(JointSpec {
        name: "back".into(),
        parent: "pelvis".into(),
        child: "torso".into(),
        location_in_parent: omph,
        kind: custom_rotations(ZXY_AXES, None, 3),
        coordinates: vec![
            rotational("lumbar_extension".into(), RANGE_HALF_PI),
            rotational("lumbar_bending".into(), RANGE_HALF_PI),
            rotational("lumbar_rotation".into(), RANGE_HALF_PI),
        ],
    });

    let shoulder_r = scale(HAMNER_SHOULDER_IN_TORSO, f_torso);
    let elbow_r = scale(HAMNER_ELBOW_IN_HUMERUS, f_humerus);
    let radioulnar_r = scale(HAMNER_RADIOULNAR_IN_ULNA, f_forearm);
    let wrist_in_radius_r = scale(HAMNER_WRIST_IN_RADIUS, f_forearm);
    let wrist_in_ulna_r = add(radioulnar_r, wrist_in_radius_r);
    let met3_r = scale(HAMNER_MET3_IN_HAND, f_hand);
    for side in [Side::Right, Side::Left] {
        let sfx = side.suffix();
        let name = |base: &str| format!("{base}{sfx}");

        let ua = &DE_LEVA_UPPER_ARM;
        let m = ua.mass_fraction * mass;
        let i = de_leva_inertia(ua, m, len.upper_arm);
        bodies.push(BodySpec {
            name: name("humerus"),
            mass_kg: m,
            com_in_body: side.point(lerp([0.0; 3], elbow_r, ua.com_fraction)),
            inertia: [i[0], i[1], i[2], 0.0, 0.0, 0.0],
        });
        joints.push(JointSpec {
            name: name("acromial"),
            parent: "torso".into(),
            child: name("humerus"),
            location_in_parent: side.point(shoulder_r),
            kind: custom_rotations(ZXY_AXES, Some(side), 3),
            coordinates: vec![
                rotational(name("arm_flex"), RANGE_ARM_FLEX),
                rotational(name("arm_add"), RANGE_ARM_ADD),
                rotational(name("arm_rot"), RANGE_HALF_PI),
            ],
        });

        // Forearm EJC (ulna origin) to WJC, half its mass and inertia in each bone.
        let fa = &DE_LEVA_FOREARM;
        let half = 0.5 * fa.mass_fraction * mass;
        let fi = de_leva_inertia(fa, 2.0 * half, len.forearm);
        let forearm_com_in_ulna = lerp([0.0; 3], wrist_in_ulna_r, fa.com_fraction);
        let half_inertia = [0.5 * fi[0], 0.5 * fi[1], 0.5 * fi[2], 0.0, 0.0, 0.0];
        bodies.push(BodySpec {
            name: name("ulna"),
            mass_kg: half,
            com_in_body: side.point(forearm_com_in_ulna),
            inertia: half_inertia,
        });
        joints.push(JointSpec {
            name: name("elbow"),
            parent: name("humerus"),
            child: name("ulna"),
            location_in_parent: side.point(elbow_r),
            kind: custom_rotations(ELBOW_AXES, Some(side), 1),
            coordinates: vec![rotational(name("elbow_flex"), RANGE_ELBOW)],
        });
        bodies.push(BodySpec {
            name: name("radius"),
            mass_kg: half,
            com_in_body: side.point(sub(forearm_com_in_ulna, radioulnar_r)),
            inertia: half_inertia,
        });
        joints.push(JointSpec {
            name: name("radioulnar"),
            parent: name("ulna"),
            child: name("radius"),
            location_in_parent: side.point(radioulnar_r),
            kind: custom_rotations(PRO_SUP_AXES, Some(side), 1),
            coordinates: vec![rotational(name("pro_sup"), RANGE_PRO_SUP)],
        });

        let hn = &DE_LEVA_HAND;
        let m = hn.mass_fraction * mass;
        let i = de_leva_inertia(hn, m, len.hand);
        bodies.push(BodySpec {
            name: name("hand"),
            mass_kg: m,
            com_in_body: side.point(lerp([0.0; 3], met3_r, hn.com_fraction)),
            inertia: [i[0], i[1], i[2], 0.0, 0.0, 0.0],
        });
        joints.push(JointSpec {
            name: name("radius_hand"),
            parent: name("radius"),
            child: name("hand"),
            location_in_parent: side.point(wrist_in_radius_r),
            kind: custom_rotations(ZXY_AXES, Some(side), 2),
            coordinates: vec![
                rotational(name("wrist_flex"), RANGE_WRIST_FLEX),
                rotational(name("wrist_dev"), RANGE_WRIST_DEV),
            ],
        });
    }

    let mut markers: Vec<MarkerSpec> = MARKERS_CENTRAL
        .iter()
        .map(|(marker, body, p)| MarkerSpec {
            name: (*marker).into(),
            body: (*body).into(),
            location_in_body: scale(*p, body_scale(body)),
        })
        .collect();
    for side in [Side::Right, Side::Left] {
        for (marker, body, p) in MARKERS_SIDED {
            let body_name = if body == "torso" {
                body.to_string()
            } else {
                format!("{body}{}", side.suffix())
            };
            markers.push(MarkerSpec {
                name: format!("{}{marker}", side.marker_prefix()),
                body: body_name,
                location_in_body: side.point(scale(p, body_scale(body))),
            });
        }
    }

    let mut model = SprinterModel {
        name: "sprinter_generated".into(),
        bodies,
        joints,
        spheres,
        markers,
        contact: params.contact.clone(),
        floor_height_m: 0.0,
        gravity: GRAVITY,
    };
    let lowest = model
        .spheres
        .iter()
        .filter_map(|sp| {
            model
                .origin_at_zero_angles(&sp.body)
                .map(|o| o[1] + sp.location_in_body[1] - sp.radius_m)
        })
        .fold(f64::INFINITY, f64::min);
    if let Some(ty) = model.joints[0].coordinates.get_mut(4) {
        ty.default_value = model.floor_height_m - lowest;
    }
    model
}

impl SprinterModel {
    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass_kg).sum()
    }

    /// The body named, if any.
    pub fn body(&self, name: &str) -> Option<&BodySpec> {
        self.bodies.iter().find(|b| b.name == name)
    }

    /// Origin of `body` in ground with every coordinate zero (pelvis translations included):
    /// all frames are then parallel, so origins are sums of joint locations.
    fn origin_at_zero_angles(&self, body: &str) -> Option<[f64; 3]> {
        let mut origin = [0.0; 3];
        let mut current = body;
        while current != "ground" {
            let joint = self.joints.iter().find(|j| j.child == current)?;
            origin = add(origin, joint.location_in_parent);
            current = &joint.parent;
        }
        Some(origin)
    }

    /// Default value of every coordinate, by name, in joint order.
    pub fn default_coordinates(&self) -> Vec<(&str, f64)> {
        self.joints
            .iter()
            .flat_map(|j| j.coordinates.iter())
            .map(|c| (c.name.as_str(), c.default_value))
            .collect()
    }

    /// Origin of `body` in ground at the default pose (all angles zero, pelvis translations at
    /// their defaults), or `None` for an unknown body.
    pub fn body_origin_at_default_pose(&self, body: &str) -> Option<[f64; 3]> {
        let pelvis = &self.joints[0].coordinates;
        let translation = [
            pelvis[3].default_value,
            pelvis[4].default_value,
            pelvis[5].default_value,
        ];
        self.origin_at_zero_angles(body)
            .map(|o| add(o, translation))
    }

    /// Whole-body centre of mass in ground at the default pose.
    pub fn com_at_default_pose(&self) -> [f64; 3] {
        let total = self.total_mass();
        let mut com = [0.0; 3];
        for b in &self.bodies {
            if let Some(o) = self.body_origin_at_default_pose(&b.name) {
                com = add(com, scale(add(o, b.com_in_body), b.mass_kg / total));
            }
        }
        com
    }

    /// The model as an OpenSim 4 (`Version="40000"`) `.osim` document.
    pub fn to_osim_xml(&self) -> String {
        let mut x = String::with_capacity(64 * 1024);
        let v = |a: [f64; 3]| format!("{} {} {}", a[0], a[1], a[2]);
        x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n");
        x.push_str("<OpenSimDocument Version=\"40000\">\n");
        let _ = writeln!(x, "\t<Model name=\"{}\">", self.name);
        x.push_str("\t\t<credits>Generated by sprintsim (sprint::anthropometry).</credits>\n");
        x.push_str(
            "\t\t<publications>Segment inertial parameters: de Leva P. (1996) Adjustments to \
             Zatsiorsky-Seluyanov's segment inertia parameters. J Biomech 29:1223-1230, Table 4 \
             (male). Joint layout: Hamner S.R., Seth A., Delp S.L. (2010) J Biomech 43:2709. \
             Contact: Haralabidis et al. (2022) Sci Rep.</publications>\n",
        );
        x.push_str("\t\t<length_units>meters</length_units>\n");
        x.push_str("\t\t<force_units>N</force_units>\n");
        let _ = writeln!(x, "\t\t<gravity>{}</gravity>", v(self.gravity));

        x.push_str("\t\t<BodySet name=\"bodyset\">\n\t\t\t<objects>\n");
        for b in &self.bodies {
            let i = b.inertia;
            let _ = write!(
                x,
                "\t\t\t\t<Body name=\"{}\">\n\
                 \t\t\t\t\t<mass>{}</mass>\n\
                 \t\t\t\t\t<mass_center>{}</mass_center>\n\
                 \t\t\t\t\t<inertia>{} {} {} {} {} {}</inertia>\n\
                 \t\t\t\t</Body>\n",
                b.name,
                b.mass_kg,
                v(b.com_in_body),
                i[0],
                i[1],
                i[2],
                i[3],
                i[4],
                i[5]
            );
        }
        x.push_str("\t\t\t</objects>\n\t\t\t<groups />\n\t\t</BodySet>\n");

        x.push_str("\t\t<JointSet name=\"jointset\">\n\t\t\t<objects>\n");
        for j in &self.joints {
            self.write_joint(&mut x, j);
        }
        x.push_str("\t\t\t</objects>\n\t\t\t<groups />\n\t\t</JointSet>\n");

        let c = &self.contact;
        x.push_str("\t\t<ForceSet name=\"forceset\">\n\t\t\t<objects>\n");
        for sp in &self.spheres {
            let _ = write!(
                x,
                "\t\t\t\t<SmoothSphereHalfSpaceForce name=\"contact_{}\">\n\
                 \t\t\t\t\t<socket_sphere>/contactgeometryset/{}</socket_sphere>\n\
                 \t\t\t\t\t<socket_half_space>/contactgeometryset/floor</socket_half_space>\n\
                 \t\t\t\t\t<stiffness>{}</stiffness>\n\
                 \t\t\t\t\t<dissipation>{}</dissipation>\n\
                 \t\t\t\t\t<static_friction>{}</static_friction>\n\
                 \t\t\t\t\t<dynamic_friction>{}</dynamic_friction>\n\
                 \t\t\t\t\t<viscous_friction>{}</viscous_friction>\n\
                 \t\t\t\t\t<transition_velocity>{}</transition_velocity>\n\
                 \t\t\t\t\t<hertz_smoothing>{}</hertz_smoothing>\n\
                 \t\t\t\t\t<hunt_crossley_smoothing>{}</hunt_crossley_smoothing>\n\
                 \t\t\t\t</SmoothSphereHalfSpaceForce>\n",
                sp.name,
                sp.name,
                c.stiffness,
                c.dissipation,
                c.static_friction,
                c.dynamic_friction,
                c.viscous_friction,
                c.transition_velocity,
                c.hertz_smoothing,
                c.hunt_crossley_smoothing
            );
        }
        x.push_str("\t\t\t</objects>\n\t\t\t<groups />\n\t\t</ForceSet>\n");

        x.push_str("\t\t<MarkerSet name=\"markerset\">\n\t\t\t<objects>\n");
        for m in &self.markers {
            let _ = write!(
                x,
                "\t\t\t\t<Marker name=\"{}\">\n\
                 \t\t\t\t\t<socket_parent_frame>/bodyset/{}</socket_parent_frame>\n\
                 \t\t\t\t\t<location>{}</location>\n\
                 \t\t\t\t\t<fixed>false</fixed>\n\
                 \t\t\t\t</Marker>\n",
                m.name,
                m.body,
                v(m.location_in_body)
            );
        }
        x.push_str("\t\t\t</objects>\n\t\t\t<groups />\n\t\t</MarkerSet>\n");

        x.push_str("\t\t<ContactGeometrySet name=\"contactgeometryset\">\n\t\t\t<objects>\n");
        let _ = write!(
            x,
            "\t\t\t\t<ContactHalfSpace name=\"floor\">\n\
             \t\t\t\t\t<socket_frame>/ground</socket_frame>\n\
             \t\t\t\t\t<location>0 {} 0</location>\n\
             \t\t\t\t\t<orientation>0 0 {}</orientation>\n\
             \t\t\t\t</ContactHalfSpace>\n",
            self.floor_height_m,
            -std::f64::consts::FRAC_PI_2
        );
        for sp in &self.spheres {
            let _ = write!(
                x,
                "\t\t\t\t<ContactSphere name=\"{}\">\n\
                 \t\t\t\t\t<socket_frame>/bodyset/{}</socket_frame>\n\
                 \t\t\t\t\t<location>{}</location>\n\
                 \t\t\t\t\t<orientation>0 0 0</orientation>\n\
                 \t\t\t\t\t<radius>{}</radius>\n\
                 \t\t\t\t</ContactSphere>\n",
                sp.name,
                sp.body,
                v(sp.location_in_body),
                sp.radius_m
            );
        }
        x.push_str("\t\t\t</objects>\n\t\t\t<groups />\n\t\t</ContactGeometrySet>\n");
        x.push_str("\t</Model>\n</OpenSimDocument>\n");
        x
    }

    fn write_joint(&self, x: &mut String, j: &JointSpec) {
        let v = |a: [f64; 3]| format!("{} {} {}", a[0], a[1], a[2]);
        let tag = match j.kind {
            JointKind::Custom(_) => "CustomJoint",
            JointKind::Pin => "PinJoint",
        };
        let parent_frame = format!("{}_offset", j.parent);
        let child_frame = format!("{}_offset", j.child);
        let parent_path = if j.parent == "ground" {
            "/ground".to_string()
        } else {
            format!("/bodyset/{}", j.parent)
        };
        let _ = write!(
            x,
            "\t\t\t\t<{tag} name=\"{}\">\n\
             \t\t\t\t\t<socket_parent_frame>{parent_frame}</socket_parent_frame>\n\
             \t\t\t\t\t<socket_child_frame>{child_frame}</socket_child_frame>\n\
             \t\t\t\t\t<coordinates>\n",
            j.name
        );
        for c in &j.coordinates {
            let _ = write!(
                x,
                "\t\t\t\t\t\t<Coordinate name=\"{}\">\n\
                 \t\t\t\t\t\t\t<default_value>{}</default_value>\n\
                 \t\t\t\t\t\t\t<default_speed_value>0</default_speed_value>\n\
                 \t\t\t\t\t\t\t<range>{} {}</range>\n\
                 \t\t\t\t\t\t\t<clamped>true</clamped>\n\
                 \t\t\t\t\t\t\t<locked>false</locked>\n\
                 \t\t\t\t\t\t</Coordinate>\n",
                c.name, c.default_value, c.range[0], c.range[1]
            );
        }
        let _ = write!(
            x,
            "\t\t\t\t\t</coordinates>\n\
             \t\t\t\t\t<frames>\n\
             \t\t\t\t\t\t<PhysicalOffsetFrame name=\"{parent_frame}\">\n\
             \t\t\t\t\t\t\t<socket_parent>{parent_path}</socket_parent>\n\
             \t\t\t\t\t\t\t<translation>{}</translation>\n\
             \t\t\t\t\t\t\t<orientation>0 0 0</orientation>\n\
             \t\t\t\t\t\t</PhysicalOffsetFrame>\n\
             \t\t\t\t\t\t<PhysicalOffsetFrame name=\"{child_frame}\">\n\
             \t\t\t\t\t\t\t<socket_parent>/bodyset/{}</socket_parent>\n\
             \t\t\t\t\t\t\t<translation>0 0 0</translation>\n\
             \t\t\t\t\t\t\t<orientation>0 0 0</orientation>\n\
             \t\t\t\t\t\t</PhysicalOffsetFrame>\n\
             \t\t\t\t\t</frames>\n",
            v(j.location_in_parent),
            j.child
        );
        if let JointKind::Custom(transform) = &j.kind {
            let SpatialTransformSpec {
                rotations,
                translations,
            } = transform.as_ref();
            x.push_str("\t\t\t\t\t<SpatialTransform>\n");
            let names = [
                "rotation1",
                "rotation2",
                "rotation3",
                "translation1",
                "translation2",
                "translation3",
            ];
            for (axis_name, ta) in names.iter().zip(rotations.iter().chain(translations)) {
                let (coordinate, function) = match ta.coordinate.and_then(|k| j.coordinates.get(k))
                {
                    Some(c) => (
                        c.name.as_str(),
                        "<LinearFunction name=\"function\"><coefficients>1 0</coefficients></LinearFunction>",
                    ),
                    None => ("", "<Constant name=\"function\"><value>0</value></Constant>"),
                };
                let _ = write!(
                    x,
                    "\t\t\t\t\t\t<TransformAxis name=\"{axis_name}\">\n\
                     \t\t\t\t\t\t\t<coordinates>{coordinate}</coordinates>\n\
                     \t\t\t\t\t\t\t<axis>{}</axis>\n\
                     \t\t\t\t\t\t\t{function}\n\
                     \t\t\t\t\t\t</TransformAxis>\n",
                    v(ta.axis)
                );
            }
            x.push_str("\t\t\t\t\t</SpatialTransform>\n");
        }
        let _ = writeln!(x, "\t\t\t\t</{tag}>");
    }
}

/// The generated sprinter as `.osim` XML (OpenSim 4 format).
pub fn generate_sprinter(params: &Anthropometry) -> String {
    sprinter_model(params).to_osim_xml()
}

/// Generates the sprinter and writes it to `path` atomically (temporary file + rename).
pub fn write_sprinter(params: &Anthropometry, path: &Path) -> Result<(), AnthropometryError> {
    write_atomic(path, generate_sprinter(params).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn reference_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference")
    }

    /// The committed `.osim` that OpenSim validated must be what the generator writes today;
    /// `SPRINT_BLESS=1` rewrites it (then re-run `validate_generated_model.py`).
    #[test]
    fn committed_reference_model_is_current() {
        let path = reference_dir().join("sprinter_default.osim");
        let xml = generate_sprinter(&Anthropometry::default());
        if std::env::var_os("SPRINT_BLESS").is_some() {
            write_sprinter(&Anthropometry::default(), &path).unwrap();
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == xml,
            "{} is stale: run `SPRINT_BLESS=1 cargo test -p sprint` then \
             `python3 tests/reference/validate_generated_model.py`",
            path.display()
        );
    }

    fn opensim_reference() -> serde_json::Value {
        let path = reference_dir().join("sprinter_default_opensim46.json");
        let text = std::fs::read_to_string(&path).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    fn vec3(v: &serde_json::Value) -> [f64; 3] {
        [0, 1, 2].map(|k| v[k].as_f64().unwrap())
    }

    fn assert_close(what: &str, a: [f64; 3], b: [f64; 3], tol: f64) {
        let d = norm(sub(a, b));
        assert!(
            d <= tol,
            "{what}: {a:?} vs OpenSim {b:?} (|diff| = {d:e} > {tol:e})"
        );
    }

    /// 3x3 rotation as rows.
    type Rot = [[f64; 3]; 3];

    fn mat_mul(a: &Rot, b: &Rot) -> Rot {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    }

    fn mat_vec(a: &Rot, v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
    }

    /// Rodrigues: rotation by `angle` about the unit vector along `axis`.
    fn axis_angle(axis: [f64; 3], angle: f64) -> Rot {
        let n = norm(axis);
        let [x, y, z] = scale(axis, 1.0 / n);
        let (s, c) = angle.sin_cos();
        let t = 1.0 - c;
        [
            [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
            [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
            [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
        ]
    }

    /// Test-only forward kinematics of the generated joint description, with OpenSim's
    /// `CustomJoint` semantics (body-fixed rotations 1, 2, 3, then translations along
    /// parent-frame axes) and `PinJoint` about z. Independent of the osim writer.
    fn forward_kinematics(
        model: &SprinterModel,
        q: &dyn Fn(&str) -> f64,
    ) -> std::collections::HashMap<String, (Rot, [f64; 3])> {
        let identity: Rot = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut poses = std::collections::HashMap::new();
        poses.insert("ground".to_string(), (identity, [0.0; 3]));
        for j in &model.joints {
            let (r_parent, p_parent) = poses[&j.parent];
            let (r_joint, p_joint) = match &j.kind {
                JointKind::Pin => (
                    axis_angle([0.0, 0.0, 1.0], q(&j.coordinates[0].name)),
                    [0.0; 3],
                ),
                JointKind::Custom(transform) => {
                    let SpatialTransformSpec {
                        rotations,
                        translations,
                    } = transform.as_ref();
                    let value = |ta: &TransformAxisSpec| {
                        ta.coordinate.map_or(0.0, |k| q(&j.coordinates[k].name))
                    };
                    let mut r = identity;
                    for ta in rotations {
                        r = mat_mul(&r, &axis_angle(ta.axis, value(ta)));
                    }
                    let mut p = [0.0; 3];
                    for ta in translations {
                        p = add(p, scale(ta.axis, value(ta) / norm(ta.axis)));
                    }
                    (r, p)
                }
            };
            let origin = add(
                p_parent,
                mat_vec(&r_parent, add(j.location_in_parent, p_joint)),
            );
            poses.insert(j.child.clone(), (mat_mul(&r_parent, &r_joint), origin));
        }
        poses
    }

    #[test]
    fn mass_and_layout_match_opensim() {
        let reference = opensim_reference();
        let model = sprinter_model(&Anthropometry::default());
        // Mass: sums of de Leva fractions (they add to 100 %): 1e-9 kg is rounding only.
        let opensim_mass = reference["total_mass"].as_f64().unwrap();
        assert!((model.total_mass() - 72.2).abs() < 1e-9);
        assert!((model.total_mass() - opensim_mass).abs() < 1e-9);
        assert_eq!(reference["num_bodies"].as_u64(), Some(20));
        assert_eq!(model.bodies.len(), 20);
        assert_eq!(model.joints.len(), 20);
        let coords = reference["coordinates"].as_array().unwrap();
        let ours = model.default_coordinates();
        assert_eq!(coords.len(), 37);
        assert_eq!(ours.len(), 37);
        for (c, (name, default)) in coords.iter().zip(&ours) {
            assert_eq!(c["name"].as_str(), Some(*name));
            assert_eq!(c["locked"].as_bool(), Some(false), "{name} locked");
            assert!((c["default_value"].as_f64().unwrap() - default).abs() < 1e-12);
        }
    }

    #[test]
    fn default_pose_matches_opensim() {
        let reference = &opensim_reference()["default_pose"];
        let model = sprinter_model(&Anthropometry::default());
        // 1e-6 m: OpenSim's own double arithmetic and our shortest-round-trip printing agree
        // far better; this is the positional tolerance of the brief.
        assert_close(
            "COM",
            model.com_at_default_pose(),
            vec3(&reference["com"]),
            1e-6,
        );
        for b in &model.bodies {
            let ours = model.body_origin_at_default_pose(&b.name).unwrap();
            let theirs = vec3(&reference["bodies"][&b.name]["origin"]);
            assert_close(&b.name, ours, theirs, 1e-6);
        }
        // Standing on the floor: the lowest sphere just touches y = 0.
        let lowest = reference["sphere_centres"]
            .as_object()
            .unwrap()
            .values()
            .map(|c| vec3(c)[1] - model.contact.sphere_radius_m)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 1e-9, "lowest sphere bottom at {lowest}");
    }

    #[test]
    fn joint_description_matches_opensim_at_a_non_default_pose() {
        let reference = &opensim_reference()["pose"];
        let model = sprinter_model(&Anthropometry::default());
        let q = |name: &str| reference["coordinates"][name].as_f64().unwrap();
        let poses = forward_kinematics(&model, &q);
        for b in &model.bodies {
            let (r, o) = poses[&b.name];
            let theirs = &reference["bodies"][&b.name];
            assert_close(&b.name, o, vec3(&theirs["origin"]), 1e-6);
            for i in 0..3 {
                let row = vec3(&theirs["rotation"][i]);
                assert_close(&format!("{} rotation row {i}", b.name), r[i], row, 1e-9);
            }
        }
        let station = |body: &str, p: [f64; 3]| {
            let (r, o) = poses[body];
            add(o, mat_vec(&r, p))
        };
        for m in &model.markers {
            let theirs = vec3(&reference["markers"][&m.name]);
            assert_close(&m.name, station(&m.body, m.location_in_body), theirs, 1e-6);
        }
        for sp in &model.spheres {
            let theirs = vec3(&reference["sphere_centres"][&sp.name]);
            assert_close(
                &sp.name,
                station(&sp.body, sp.location_in_body),
                theirs,
                1e-6,
            );
        }
        let total = model.total_mass();
        let mut com = [0.0; 3];
        for b in &model.bodies {
            com = add(
                com,
                scale(station(&b.name, b.com_in_body), b.mass_kg / total),
            );
        }
        assert_close("COM", com, vec3(&reference["com"]), 1e-6);
    }

    #[test]
    fn de_leva_fractions_cover_the_whole_body() {
        // Table 4's male mass fractions add to 100.00 %.
        let central = [
            DE_LEVA_HEAD,
            DE_LEVA_UPPER_TRUNK,
            DE_LEVA_MIDDLE_TRUNK,
            DE_LEVA_LOWER_TRUNK,
        ];
        let paired = [
            DE_LEVA_UPPER_ARM,
            DE_LEVA_FOREARM,
            DE_LEVA_HAND,
            DE_LEVA_THIGH,
            DE_LEVA_SHANK,
            DE_LEVA_FOOT,
        ];
        let total: f64 = central.iter().map(|s| s.mass_fraction).sum::<f64>()
            + 2.0 * paired.iter().map(|s| s.mass_fraction).sum::<f64>();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
    }

    #[test]
    fn segments_follow_de_leva_scaled_to_stature_and_mass() {
        let (h, m) = (1.62, 55.0);
        let model = sprinter_model(&Anthropometry::new(h, m).unwrap());
        let s = h / DE_LEVA_MALE_STATURE_M;
        let joint = |name: &str| model.joints.iter().find(|j| j.name == name).unwrap();
        // Joint-centre distances are de Leva lengths × stature ratio (exact up to rounding).
        assert!((norm(joint("knee_r").location_in_parent) - 0.4222 * s).abs() < 1e-12);
        assert!((norm(joint("ankle_l").location_in_parent) - 0.4340 * s).abs() < 1e-12);
        assert!((norm(joint("elbow_r").location_in_parent) - 0.2817 * s).abs() < 1e-12);
        let hip = joint("hip_r").location_in_parent;
        let back = joint("back").location_in_parent;
        assert!((norm(sub(back, [hip[0], hip[1], 0.0])) - 0.1457 * s).abs() < 1e-12);
        // Thigh: 14.16 % of body mass, centre of mass 40.95 % down, I = m (r L)².
        let femur = model.body("femur_r").unwrap();
        let l = 0.4222 * s;
        assert!((femur.mass_kg - 0.1416 * m).abs() < 1e-12);
        assert!((femur.com_in_body[1] + 0.4095 * l).abs() < 1e-12);
        let i_flex = 0.1416 * m * (0.329 * l) * (0.329 * l);
        let i_long = 0.1416 * m * (0.149 * l) * (0.149 * l);
        assert!((femur.inertia[2] - i_flex).abs() < 1e-12 * i_flex.max(1.0));
        assert!((femur.inertia[1] - i_long).abs() < 1e-12 * i_long.max(1.0));
    }

    #[test]
    fn torso_combines_head_and_upper_and_middle_trunk() {
        let m = 80.0;
        let model = sprinter_model(&Anthropometry::new(1.741, m).unwrap());
        let torso = model.body("torso").unwrap();
        let parts = [
            (0.1633, 0.2155 * (1.0 - 0.4502)),
            (0.1596, 0.2155 + 0.2421 * (1.0 - 0.2999)),
            (0.0694, 0.2155 + 0.2421 + 0.2429 * (1.0 - 0.5976)),
        ];
        let mass: f64 = parts.iter().map(|p| p.0 * m).sum();
        let height: f64 = parts.iter().map(|p| p.0 * m * p.1).sum::<f64>() / mass;
        assert!((torso.mass_kg - mass).abs() < 1e-12);
        // Along the OMPH→C7 axis from the lumbar joint (the torso origin).
        assert!((norm(torso.com_in_body) - height).abs() < 1e-12);
        // Inertia about the combined centre: a valid (positive definite, triangle inequality)
        // tensor larger than the sum of the parts' own inertias about their centres.
        let [ixx, iyy, izz, ixy, ixz, iyz] = torso.inertia;
        let det = ixx * (iyy * izz - iyz * iyz) - ixy * (ixy * izz - iyz * ixz)
            + ixz * (ixy * iyz - iyy * ixz);
        assert!(ixx > 0.0 && ixx * iyy - ixy * ixy > 0.0 && det > 0.0);
        assert!(ixx + iyy >= izz && iyy + izz >= ixx && izz + ixx >= iyy);
        let own_izz: f64 = [
            (DE_LEVA_MIDDLE_TRUNK, 0.1633),
            (DE_LEVA_UPPER_TRUNK, 0.1596),
            (DE_LEVA_HEAD, 0.0694),
        ]
        .iter()
        .map(|(seg, f)| f * m * (seg.r_transverse * seg.length_m).powi(2))
        .sum();
        assert!(izz > own_izz);
    }

    #[test]
    fn left_side_mirrors_the_right() {
        let model = sprinter_model(&Anthropometry::default());
        for b in &model.bodies {
            let Some(base) = b.name.strip_suffix("_r") else {
                continue;
            };
            let left = model.body(&format!("{base}_l")).unwrap();
            assert_eq!(left.mass_kg, b.mass_kg);
            assert_eq!(left.com_in_body, mirror_point(b.com_in_body), "{}", b.name);
            assert_eq!(left.inertia, b.inertia);
        }
        let com = model.com_at_default_pose();
        assert!(
            com[2].abs() < 1e-12,
            "symmetric model off the midline: {com:?}"
        );
        assert_eq!(model.spheres.len(), 12);
        for sp in model
            .spheres
            .iter()
            .filter(|s| s.name.starts_with("right_"))
        {
            let left = model
                .spheres
                .iter()
                .find(|l| {
                    Some(l.name.as_str())
                        == sp
                            .name
                            .strip_prefix("right_")
                            .map(|n| format!("left_{n}"))
                            .as_deref()
                })
                .unwrap();
            assert_eq!(left.location_in_body, mirror_point(sp.location_in_body));
        }
    }

    #[test]
    fn bad_anthropometry_is_rejected_naming_the_field() {
        let err = Anthropometry::new(-1.0, 70.0).unwrap_err().to_string();
        assert!(err.contains("height_m"), "{err}");
        let err = Anthropometry::new(1.8, f64::NAN).unwrap_err().to_string();
        assert!(err.contains("mass_kg"), "{err}");
        let contact = ContactParameters {
            stiffness: 0.0,
            ..ContactParameters::default()
        };
        let err = Anthropometry::with_contact(1.8, 70.0, contact)
            .unwrap_err()
            .to_string();
        assert!(err.contains("stiffness"), "{err}");
    }

    #[test]
    fn default_contact_parameters_are_the_authors_calibration() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(
            "../../../shared/data/haralabidis2022_sprint/contact_parameters_simultaneous_calibration.json",
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let c = ContactParameters::default();
        assert_eq!(Some(c.stiffness), json["stiffness"].as_f64());
        assert_eq!(Some(c.dissipation), json["dissipation"].as_f64());
    }
}
