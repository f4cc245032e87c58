//! Plain data of the non-skeletal parts of an `.osim` model (markers, contact geometry, force
//! elements, constraints), kept as read so that the force-element code can build on them.
//! SI units, OpenSim names verbatim.

use super::{BodyId, CoordId, Function};
use spatial::Vec3;

/// A marker (OpenSim `Marker`): a station on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    pub name: String,
    pub body: BodyId,
    pub location: Vec3<f64>,
    pub fixed: bool,
}

/// The shape of a contact geometry.
#[derive(Clone, Debug, PartialEq)]
pub enum ContactShape {
    /// `ContactSphere` with its radius (m).
    Sphere { radius: f64 },
    /// `ContactHalfSpace`: the half-space x > 0 of its frame (its outward normal is −x).
    HalfSpace,
}

/// A contact geometry (`ContactSphere`, `ContactHalfSpace`) on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactGeometry {
    pub name: String,
    pub body: BodyId,
    pub location: Vec3<f64>,
    /// Body-fixed X-Y-Z Euler angles (rad) of the geometry frame in the body.
    pub orientation: Vec3<f64>,
    pub shape: ContactShape,
}

/// A path point of a geometry path.
// Built once per model and read by reference: the variants' size difference is harmless.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum PathPoint {
    /// `PathPoint`: fixed station.
    Fixed {
        name: String,
        body: BodyId,
        location: Vec3<f64>,
    },
    /// `ConditionalPathPoint`: active while `range[0] <= q <= range[1]`.
    Conditional {
        name: String,
        body: BodyId,
        location: Vec3<f64>,
        coordinate: CoordId,
        range: [f64; 2],
    },
    /// `MovingPathPoint`: each component a function of a coordinate (a missing function keeps
    /// the component at `location`'s value).
    Moving {
        name: String,
        body: BodyId,
        location: Vec3<f64>,
        x: Option<(CoordId, Function)>,
        y: Option<(CoordId, Function)>,
        z: Option<(CoordId, Function)>,
    },
}

/// A `PathWrap` entry: the wrap object it names and its settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PathWrap {
    pub wrap_object: String,
    /// `"hybrid"`, `"midpoint"`, `"axial"` as in the file.
    pub method: String,
    /// `range` of path-point indices (1-based, −1 = none), as in the file.
    pub range: [i32; 2],
}

/// The shape of a wrap object and its parameters (m).
#[derive(Clone, Debug, PartialEq)]
pub enum WrapShape {
    Cylinder {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    Ellipsoid {
        dimensions: Vec3<f64>,
    },
    Torus {
        inner_radius: f64,
        outer_radius: f64,
    },
}

/// A wrap object (`WrapCylinder`, `WrapSphere`, `WrapEllipsoid`, `WrapTorus`) on a body.
#[derive(Clone, Debug, PartialEq)]
pub struct WrapObject {
    pub name: String,
    pub body: BodyId,
    pub translation: Vec3<f64>,
    /// Body-fixed X-Y-Z Euler angles (rad).
    pub xyz_body_rotation: Vec3<f64>,
    /// `quadrant` as in the file (`all`, `+x`, `-y`, …).
    pub quadrant: String,
    pub active: bool,
    pub shape: WrapShape,
}

/// A muscle's parameters and raw path (any OpenSim muscle type).
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleSpec {
    pub name: String,
    /// OpenSim type (`Thelen2003Muscle`, `Millard2012EquilibriumMuscle`, …).
    pub type_name: String,
    pub max_isometric_force: f64,
    pub optimal_fiber_length: f64,
    pub tendon_slack_length: f64,
    pub pennation_angle_at_optimal: f64,
    /// In optimal fibre lengths per second.
    pub max_contraction_velocity: f64,
    pub path_points: Vec<PathPoint>,
    pub path_wraps: Vec<PathWrap>,
    pub applies_force: bool,
}

/// A `CoordinateActuator`.
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateActuatorSpec {
    pub name: String,
    pub coordinate: CoordId,
    pub optimal_force: f64,
    pub min_control: f64,
    pub max_control: f64,
}

/// A `SmoothSphereHalfSpaceForce` (Moco's smooth Hunt–Crossley contact).
#[derive(Clone, Debug, PartialEq)]
pub struct SmoothSphereHalfSpaceForceSpec {
    pub name: String,
    pub sphere: String,
    pub half_space: String,
    pub stiffness: f64,
    pub dissipation: f64,
    pub static_friction: f64,
    pub dynamic_friction: f64,
    pub viscous_friction: f64,
    pub transition_velocity: f64,
    pub constant_contact_force: f64,
    pub hertz_smoothing: f64,
    pub hunt_crossley_smoothing: f64,
}

/// A `HuntCrossleyForce` (OpenSim's non-smooth elastic foundation contact).
#[derive(Clone, Debug, PartialEq)]
pub struct HuntCrossleyForceSpec {
    pub name: String,
    pub geometry: Vec<String>,
    pub stiffness: f64,
    pub dissipation: f64,
    pub static_friction: f64,
    pub dynamic_friction: f64,
    pub viscous_friction: f64,
    pub transition_velocity: f64,
}

/// A force element of the model's `ForceSet`.
#[derive(Clone, Debug, PartialEq)]
pub enum ForceElement {
    Muscle(MuscleSpec),
    CoordinateActuator(CoordinateActuatorSpec),
    SmoothSphereHalfSpace(SmoothSphereHalfSpaceForceSpec),
    HuntCrossley(HuntCrossleyForceSpec),
}

impl ForceElement {
    pub fn name(&self) -> &str {
        match self {
            ForceElement::Muscle(m) => &m.name,
            ForceElement::CoordinateActuator(a) => &a.name,
            ForceElement::SmoothSphereHalfSpace(c) => &c.name,
            ForceElement::HuntCrossley(c) => &c.name,
        }
    }
    pub fn type_name(&self) -> &str {
        match self {
            ForceElement::Muscle(m) => &m.type_name,
            ForceElement::CoordinateActuator(_) => "CoordinateActuator",
            ForceElement::SmoothSphereHalfSpace(_) => "SmoothSphereHalfSpaceForce",
            ForceElement::HuntCrossley(_) => "HuntCrossleyForce",
        }
    }
}

/// A kinematic constraint (read and reported; not enforced by the rigid-body algorithms).
#[derive(Clone, Debug, PartialEq)]
pub enum Constraint {
    /// `CoordinateCouplerConstraint`: `dependent = f(independent)`.
    CoordinateCoupler {
        name: String,
        independent: Vec<CoordId>,
        dependent: CoordId,
        function: Function,
        enabled: bool,
    },
}

/// An element the reader met but does not model.
#[derive(Clone, Debug, PartialEq)]
pub struct UnsupportedElement {
    pub name: String,
    pub type_name: String,
    /// Where it sat (`ForceSet`, `ConstraintSet`, …).
    pub set: String,
    /// What it acts on, as the file names it (`on `knee_angle_r` outside [-120, 0]`,
    /// `between `femur_r` and `tibia_r``), for reports; empty when the file names nothing.
    pub detail: String,
}
