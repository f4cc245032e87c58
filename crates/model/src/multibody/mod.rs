//! Multibody model with OpenSim's joint semantics, and its rigid-body algorithms.
//!
//! [`Model`] is the immutable f64 description (bodies, joints, coordinates, and the plain data
//! of markers, contact geometry and force elements read from an `.osim`); [`Data<T>`] is the
//! workspace every algorithm writes, generic over [`spatial::Scalar`].
//!
//! Joint semantics follow Simbody's mobilizers as OpenSim builds them:
//! - a joint connects a frame F fixed on the parent body (`parent_from_joint` = X_PF) to a
//!   frame M fixed on the child (`child_from_joint` = X_BM); the mobilizer gives X_FM(q);
//! - `CustomJoint` (Simbody `MobilizedBody::FunctionBased`): R_FM = R(a₁,f₁)·R(a₂,f₂)·R(a₃,f₃),
//!   each rotation about its axis in the frame left by the previous ones (body-fixed sequence);
//!   p_FM = Σ f_k(q)·t_k with the translation axes fixed in F; generalized speeds u = q̇;
//! - `PinJoint` = rotation about F's z; `SliderJoint` = translation along F's x;
//!   `UniversalJoint` = rotations about x then the new y; `PlanarJoint` = rotation about z,
//!   then translation in F's x–y plane (q = [rz, tx, ty]); all with u = q̇, so they are stored
//!   as the equivalent [`SpatialTransform`];
//! - `BallJoint`: q = body-fixed X-Y-Z Euler angles of R_FM, u = ω_FM expressed in F
//!   (Simbody's Ball mobilizer in Euler-angle mode, as OpenSim uses it; q̇ ≠ u, see
//!   [`qdot_from_u`]); `FreeJoint`: the same rotation plus q = p_FM in F, u = ṗ_FM in F.
//!   Both checked against OpenSim 4.6 (`osim/tests/reference/ball_free.osim`);
//! - `GimbalJoint` (Simbody `MobilizedBody::Gimbal`): the same body-fixed X-Y-Z angles but
//!   u = q̇ (`RigidBodyNodeSpec_Gimbal.h`), so it is stored as the equivalent
//!   [`SpatialTransform`] (rotations about x, the new y, the new z);
//! - `EllipsoidJoint` (Simbody `MobilizedBody::Ellipsoid`, `RigidBodyNodeSpec_Ellipsoid.h`):
//!   R_FM as for the Ball (u = ω_FM in F), and M's origin at p_FM = (r_x n_x, r_y n_y, r_z n_z)
//!   with n = R_FM's z axis in F, so ṗ_FM = r ∘ (ω × n);
//! - `WeldJoint`: X_FM = identity.
//!
//! Reversed joints: OpenSim 4.x builds a joint whose child frame is on the body nearer ground
//! as a reversed mobilizer (`Joint::isReversed`, set by the model's multibody graph; 3.x files
//! say `<reverse>true</reverse>`, which 4.x's `Joint::updateFromXMLNode` turns into swapped
//! parent and child frames). The coordinates keep the joint's parent → child sense, X_FM(q),
//! but the tree runs from the child's body to the parent's: [`Joint::reversed`].
//!
//! Constraints: `CoordinateCouplerConstraint`s are read and reported ([`Model::constraints`])
//! but not enforced by these algorithms, exactly as OpenSim's InverseDynamicsTool ignores them.
//! `locked` and `clamped` are kept as data; the algorithms take q as given. The one place the
//! couplers act is [`Model::default_q`], which, like OpenSim's `initSystem`, starts from the
//! pose that satisfies them.
//!
//! The velocity-product terms are the exact time derivatives of the velocities. OpenSim 4.6
//! departs from them for a `CustomJoint` in which one mobility moves more than the rotation
//! axis of its own index (a coordinate driving two or three rotations, as the walker knee's
//! `knee_angle_r` drives all three): Simbody's `MobilizedBody::FunctionBased` builds the
//! rate of the second and third rotation axes from the angular velocity of the first
//! mobility and of all but the third (`buildHdot` in `Simbody/src/MobilizedBodyImpl.h`), not
//! from the rates of the preceding rotations, which adds θ̇₂θ̇₃ (e₃ × e₂) to the child's angular
//! acceleration. OpenSim's inverse dynamics of such models therefore differs from ours by the
//! generalized forces of that acceleration; `osim`'s `distributed_models_match_opensim`
//! reproduces OpenSim's figures once the term is added, and
//! `simbody_function_based_acceleration_departs_from_the_derivative` shows OpenSim's tibia
//! acceleration departing by it from the derivative of OpenSim's own tibia velocity.
//!
//! Transform axes are used as written (normalised): non-orthogonal axes and an axis without a
//! coordinate at a constant angle or offset are applied as such, which is what OpenSim 4.6
//! does (`SpatialTransform::constructIndependentAxes` only runs when a pre-1.9 file's
//! `TransformAxisSet` is converted, and `CustomJoint` only rejects collinear axes).
//!
//! A transform axis may be a function of several coordinates (a `MultivariatePolynomialFunction`,
//! the one OpenSim function of several arguments): θ̇ = ∇f·u, θ̈ = ∇f·u̇ + uᵀ∇²f u.
//!
//! Velocity-product terms are exact (the unit tests check them against differences of
//! positions). OpenSim 4.6 approximates two of them, so its inverse dynamics differs where they
//! act (README, "OpenSim models"): a coordinate driving several rotation axes of a CustomJoint
//! (Simbody's `FunctionBased` mobilizer masks mobilities, not axes, for the angular velocity
//! of the frames between rotations), and the second derivative of a
//! `MultivariatePolynomialFunction` (OpenSim returns the first).
//!
//! Not supported (the reader says so): other joint types (ScapulothoracicJoint, …), closed
//! kinematic loops.

mod dynamics;
mod function;
mod kinematics;
mod specs;

pub use dynamics::{
    bench_inverse_dynamics, bench_inverse_dynamics_jacobian, crba, forward_dynamics,
    inverse_dynamics_jacobian, rnea, BenchTimes, DynamicsError, ExternalWrench,
    InverseDynamicsJacobian,
};
pub use function::{
    CubicSpline, Function, FunctionError, MultivariatePolynomial, MAX_POLYNOMIAL_DIMENSION,
};
pub use kinematics::{
    center_of_mass, center_of_mass_velocity, forward_kinematics, forward_kinematics_acceleration,
    forward_kinematics_position, qdot_from_u, station_acceleration, station_position,
    station_velocity, Data,
};
pub use specs::*;

use spatial::{Mat3, Transform, Vec3};

/// Index of a body in [`Model::bodies`]; `BodyId(0)` is ground.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct BodyId(pub usize);

/// Index of a joint in [`Model::joints`] (joints are stored parent before child).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct JointId(pub usize);

/// Index of a coordinate in [`Model::coordinates`]; also its index in `q`, `u` and `τ`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CoordId(pub usize);

/// A rigid body (OpenSim `Body`): mass, centre of mass and inertia about the centre of mass,
/// both in the body frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    pub name: String,
    pub mass: f64,
    pub mass_center: Vec3<f64>,
    /// Inertia about the centre of mass, body frame (kg·m²).
    pub inertia: Mat3<f64>,
    /// The joint that moves this body; `None` for ground.
    pub joint: Option<JointId>,
}

/// How a coordinate displaces its joint, as OpenSim's `Coordinate::getMotionType()` reports it.
///
/// Fixed by the joint type for Pin, Slider, Universal, Planar, Ball and Free joints. For a
/// `CustomJoint` OpenSim derives it from the transform axes that name the coordinate
/// (`CustomJoint::constructCoordinates`, OpenSim 4.6): the axes are visited in order (three
/// rotations, then three translations); an axis whose function is a `LinearFunction` of slope
/// ±1 (any intercept) makes the coordinate Rotational (a rotation axis) or Translational (a
/// translation axis), overriding what an earlier axis said; any other function makes it
/// Coupled unless an earlier axis already made it Rotational or Translational. So the walker
/// knee's `knee_angle_r` (rotation1 linear, the others polynomials) is Rotational, while the
/// patellofemoral `knee_angle_r_beta` (every axis a spline or polynomial) is Coupled.
/// 3.x files are read the same way: OpenSim 4.6 derives the type and ignores `motion_type`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionType {
    Rotational,
    Translational,
    /// Driven through functions only (e.g. the patellofemoral coordinates), never as a pure
    /// rotation or translation of an axis.
    Coupled,
}

impl MotionType {
    /// Whether values of the coordinate are angles that tables state in degrees when they say
    /// `inDegrees=yes`. OpenSim converts Rotational coordinates only
    /// (`SimbodyEngine::scaleRotationalDofColumns`): a Coupled coordinate's column is read
    /// and written as it stands, as a Translational one's.
    pub fn is_rotational(self) -> bool {
        self == MotionType::Rotational
    }

    /// The suffix of the coordinate's generalized force in OpenSim's inverse-dynamics output:
    /// `_moment` for a Rotational coordinate, `_force` for Translational and Coupled ones
    /// (`InverseDynamicsTool::run`).
    pub fn generalized_force_suffix(self) -> &'static str {
        if self.is_rotational() {
            "_moment"
        } else {
            "_force"
        }
    }
}

/// A generalized coordinate (OpenSim `Coordinate`). Values in SI (rad or m).
#[derive(Clone, Debug, PartialEq)]
pub struct Coordinate {
    pub name: String,
    pub motion_type: MotionType,
    pub default_value: f64,
    pub default_speed_value: f64,
    pub range: [f64; 2],
    pub clamped: bool,
    pub locked: bool,
    pub joint: JointId,
}

/// An enabled coordinate coupler of one independent coordinate ([`Model::couplers`]):
/// `dependent = function(independent)`.
#[derive(Clone, Copy, Debug)]
pub struct Coupler<'a> {
    pub name: &'a str,
    pub independent: CoordId,
    pub dependent: CoordId,
    pub function: &'a Function,
}

impl Coordinate {
    /// The coordinate's column in OpenSim's inverse-dynamics output (`knee_angle_r_moment`,
    /// `pelvis_tx_force`, `knee_angle_r_beta_force`).
    pub fn generalized_force_label(&self) -> String {
        format!(
            "{}{}",
            self.name,
            self.motion_type.generalized_force_suffix()
        )
    }
}

/// One axis of a [`SpatialTransform`]: a unit `axis` and a function of the joint's coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct TransformAxis {
    pub axis: Vec3<f64>,
    /// The coordinate the function reads; `None` for a constant axis and for a multi-coordinate
    /// one.
    pub coordinate: Option<CoordId>,
    pub function: Function,
    /// A function of several coordinates (OpenSim's TransformAxis `coordinates` list with a
    /// `MultivariatePolynomialFunction`); when set it gives the displacement, not `function`.
    pub multivariate: Option<MultiCoordinateFunction>,
}

/// A transform axis's function of several coordinates, in the function's argument order.
#[derive(Clone, Debug, PartialEq)]
pub struct MultiCoordinateFunction {
    pub coordinates: Vec<CoordId>,
    pub polynomial: MultivariatePolynomial,
}

/// OpenSim's `SpatialTransform`: three rotations, then three translations.
#[derive(Clone, Debug, PartialEq)]
pub struct SpatialTransform {
    pub rotations: [TransformAxis; 3],
    pub translations: [TransformAxis; 3],
}

/// The mobilizer of a joint.
// Joints are built once and read by reference, so the variants' size difference is harmless.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum JointKind {
    /// CustomJoint, and the Pin/Slider/Universal/Planar joints expressed as one (u = q̇).
    Spatial(SpatialTransform),
    /// Body-fixed X-Y-Z Euler angles, u = ω_FM in F.
    Ball,
    /// Ball rotation plus translation in F; q = [rx, ry, rz, tx, ty, tz], u = [ω_FM; v_FM] in F.
    Free,
    /// Ball rotation with M's origin on the ellipsoid of these semi-axes (m, along F's x, y, z)
    /// where M's z axis is the surface normal (Simbody's approximation: p = r ∘ n).
    Ellipsoid { radii: Vec3<f64> },
    /// No mobility.
    Weld,
}

/// A joint (OpenSim `Joint`) between a parent and a child body of the tree.
///
/// `parent` and `child` are the tree's inboard and outboard bodies. For a joint OpenSim builds
/// reversed (`reversed`), they are the joint's child and parent frames' bodies respectively:
/// `parent_from_joint` is then X_BM (the joint's M frame, on the inboard body) and
/// `child_from_joint` X_PF (its F frame, on the outboard body), while the coordinates still
/// give X_FM(q) and u keeps the joint's own definition.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    /// OpenSim's type name (`CustomJoint`, `PinJoint`, …), for reports.
    pub type_name: String,
    /// The inboard body (the joint's parent frame's body unless `reversed`).
    pub parent: BodyId,
    /// The outboard body, the one this joint moves (the joint's child unless `reversed`).
    pub child: BodyId,
    /// The inboard joint frame in the inboard body (X_PF, or X_BM when `reversed`).
    pub parent_from_joint: Transform<f64>,
    /// The outboard joint frame in the outboard body (X_BM, or X_PF when `reversed`).
    pub child_from_joint: Transform<f64>,
    /// The mobilizer runs from the joint's child frame to its parent frame (OpenSim's
    /// `Joint::isReversed`).
    pub reversed: bool,
    pub kind: JointKind,
    /// The joint's coordinates, in the joint's order (Ball/Free: the mobilizer's q order).
    pub coordinates: Vec<CoordId>,
}

/// The whole model description.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    pub name: String,
    /// Gravity in ground (m/s²), as the model file states it.
    pub gravity: Vec3<f64>,
    /// Bodies; `bodies[0]` is ground (mass 0).
    pub bodies: Vec<Body>,
    /// Joints in topological order (every parent body's joint precedes its children's).
    pub joints: Vec<Joint>,
    pub coordinates: Vec<Coordinate>,
    pub markers: Vec<Marker>,
    pub contact_geometry: Vec<ContactGeometry>,
    pub wrap_objects: Vec<WrapObject>,
    pub forces: Vec<ForceElement>,
    pub constraints: Vec<Constraint>,
    /// Elements read but not modelled (name, OpenSim type), listed for the user.
    pub unsupported: Vec<UnsupportedElement>,
}

/// A body side, by OpenSim's `_r`/`_l` name suffix (never a substring search: `rect_fem_r`
/// holds other r's).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    Right,
    Left,
}

impl Side {
    /// The OpenSim name suffix (`_r`, `_l`).
    pub fn suffix(self) -> &'static str {
        match self {
            Side::Right => "_r",
            Side::Left => "_l",
        }
    }
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Right => "right",
            Side::Left => "left",
        })
    }
}

/// A model that fails validation.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("body `{body}`: {what}")]
    Body { body: String, what: String },
    #[error("joint `{joint}`: {what}")]
    Joint { joint: String, what: String },
    #[error("coordinate `{coordinate}`: {what}")]
    Coordinate { coordinate: String, what: String },
}

impl Model {
    /// A model with only ground (mass 0 at the origin) and the given gravity (m/s², in ground),
    /// to which bodies, joints and coordinates are then added (tests, generated models).
    pub fn with_ground(name: &str, gravity: Vec3<f64>) -> Self {
        Model {
            name: name.into(),
            gravity,
            bodies: vec![Body {
                name: "ground".into(),
                mass: 0.0,
                mass_center: Vec3::zero(),
                inertia: Mat3::zero(),
                joint: None,
            }],
            joints: vec![],
            coordinates: vec![],
            markers: vec![],
            contact_geometry: vec![],
            wrap_objects: vec![],
            forces: vec![],
            constraints: vec![],
            unsupported: vec![],
        }
    }

    /// Number of generalized coordinates (length of `q`).
    pub fn nq(&self) -> usize {
        self.coordinates.len()
    }
    /// Number of generalized speeds (length of `u`, `τ`); equals `nq` for every supported joint.
    pub fn nv(&self) -> usize {
        self.coordinates.len()
    }
    pub fn body_id(&self, name: &str) -> Option<BodyId> {
        self.bodies.iter().position(|b| b.name == name).map(BodyId)
    }
    pub fn coordinate_id(&self, name: &str) -> Option<CoordId> {
        self.coordinates
            .iter()
            .position(|c| c.name == name)
            .map(CoordId)
    }
    pub fn joint_id(&self, name: &str) -> Option<JointId> {
        self.joints.iter().position(|j| j.name == name).map(JointId)
    }
    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }
    /// The default pose as OpenSim's `initSystem` makes it: each coordinate's `default_value`,
    /// then every enabled `CoordinateCouplerConstraint` satisfied by setting its dependent
    /// coordinate to the function of its independent one. OpenSim's assembler does the same
    /// at `initSystem` (e.g. leg39's `tib_ty_r`, default 0 in the file, becomes its coupler's
    /// function of `knee_angle_r`), so a model with couplers is not in its file's default
    /// values there. The assembler solves all constraints together by least squares, moving
    /// independent coordinates too, by no more than its accuracy (`assembly_accuracy`, 1e-9 by
    /// default); here they are held exactly. Couplers of several independent coordinates are
    /// not applied.
    /// The couplers are applied in order, as many passes as there are couplers, so that a
    /// chain (a dependent coordinate that is another coupler's independent one) settles.
    pub fn default_q(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self.coordinates.iter().map(|c| c.default_value).collect();
        let couplers: Vec<Coupler<'_>> = self.couplers().filter_map(Result::ok).collect();
        for _ in 0..couplers.len() {
            for c in &couplers {
                q[c.dependent.0] = c.function.eval(q[c.independent.0]).0;
            }
        }
        q
    }

    /// The enabled `CoordinateCouplerConstraint`s in file order, each as `dependent =
    /// function(independent)`; one with several independent coordinates (which OpenSim allows
    /// and no algorithm here handles) comes as `Err` with its name and their number, for the
    /// caller to refuse or skip.
    pub fn couplers(&self) -> impl Iterator<Item = Result<Coupler<'_>, (&str, usize)>> {
        self.constraints.iter().filter_map(|c| {
            let Constraint::CoordinateCoupler {
                name,
                independent,
                dependent,
                function,
                enabled,
            } = c;
            if !enabled {
                return None;
            }
            Some(match independent[..] {
                [independent] => Ok(Coupler {
                    name,
                    independent,
                    dependent: *dependent,
                    function,
                }),
                _ => Err((name.as_str(), independent.len())),
            })
        })
    }

    /// Each coordinate's `default_value` as the file states it (see [`Model::default_q`] for
    /// the pose OpenSim starts from).
    pub fn default_values(&self) -> Vec<f64> {
        self.coordinates.iter().map(|c| c.default_value).collect()
    }
    /// Depth of a body below ground (ground 0).
    pub fn body_depth(&self, body: BodyId) -> usize {
        let mut depth = 0;
        let mut b = body;
        while let Some(j) = self.bodies[b.0].joint {
            depth += 1;
            b = self.joints[j.0].parent;
        }
        depth
    }
    /// Coordinates in OpenSim's multibody-tree order (Simbody's mobilized-body order: by depth
    /// in the tree, then joint order), the column order of OpenSim's inverse-dynamics output.
    pub fn coordinates_in_tree_order(&self) -> Vec<CoordId> {
        let mut joints: Vec<usize> = (0..self.joints.len()).collect();
        joints.sort_by_key(|&j| self.body_depth(self.joints[j].child));
        joints
            .into_iter()
            .flat_map(|j| self.joints[j].coordinates.iter().copied())
            .collect()
    }

    /// Checks the invariants the algorithms rely on: topological joint order, one joint per
    /// non-ground body, coordinate ownership, finite positive-semidefinite mass data.
    pub fn validate(&self) -> Result<(), ModelError> {
        for (i, b) in self.bodies.iter().enumerate().skip(1) {
            if !(b.mass.is_finite() && b.mass >= 0.0) {
                return Err(ModelError::Body {
                    body: b.name.clone(),
                    what: format!("mass {} is not a finite non-negative number", b.mass),
                });
            }
            let Some(j) = b.joint else {
                return Err(ModelError::Body {
                    body: b.name.clone(),
                    what: "no joint connects it to the tree".into(),
                });
            };
            if self.joints.get(j.0).map(|jt| jt.child.0) != Some(i) {
                return Err(ModelError::Body {
                    body: b.name.clone(),
                    what: "its joint does not name it as child".into(),
                });
            }
        }
        for (ji, j) in self.joints.iter().enumerate() {
            if let Some(pj) = self.bodies[j.parent.0].joint {
                if pj.0 >= ji {
                    return Err(ModelError::Joint {
                        joint: j.name.clone(),
                        what: "parent body's joint comes later (not topologically sorted)".into(),
                    });
                }
            }
            let expected = match j.kind {
                JointKind::Ball | JointKind::Ellipsoid { .. } => Some(3),
                JointKind::Free => Some(6),
                JointKind::Weld => Some(0),
                JointKind::Spatial(_) => None,
            };
            if let Some(n) = expected {
                if j.coordinates.len() != n {
                    return Err(ModelError::Joint {
                        joint: j.name.clone(),
                        what: format!(
                            "{} needs {n} coordinates, has {}",
                            j.type_name,
                            j.coordinates.len()
                        ),
                    });
                }
            }
            if let JointKind::Spatial(st) = &j.kind {
                for ax in st.rotations.iter().chain(&st.translations) {
                    let several = ax.multivariate.iter().flat_map(|m| &m.coordinates);
                    for &c in ax.coordinate.iter().chain(several) {
                        if !j.coordinates.contains(&c) {
                            return Err(ModelError::Joint {
                                joint: j.name.clone(),
                                what: format!(
                                    "a transform axis uses coordinate `{}` of another joint",
                                    self.coordinates[c.0].name
                                ),
                            });
                        }
                    }
                }
            }
            for c in &j.coordinates {
                if self.coordinates[c.0].joint.0 != ji {
                    return Err(ModelError::Coordinate {
                        coordinate: self.coordinates[c.0].name.clone(),
                        what: format!("listed by joint `{}` but owned by another", j.name),
                    });
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod test_models;
