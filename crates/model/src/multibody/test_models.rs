//! Small models built in code for the unit tests: every joint kind, spline-coupled
//! translations, non-orthogonal axes and offset frames, so that each term of the algorithms
//! is exercised.

// Knot values are copied from the models' files (1.0472 is a knot, not π/3).
#![allow(clippy::approx_constant)]

use super::*;
use spatial::{Mat3, Transform, Vec3};

fn v(x: f64, y: f64, z: f64) -> Vec3<f64> {
    Vec3::new(x, y, z)
}

fn axis(a: Vec3<f64>, c: Option<usize>, function: Function) -> TransformAxis {
    TransformAxis {
        axis: a.normalize(),
        coordinate: c.map(CoordId),
        multivariate: None,
        function,
    }
}

/// An axis driven by a quadratic of two coordinates (OpenSim's MultivariatePolynomialFunction).
fn multi_coordinate(a: Vec3<f64>, c: &[usize]) -> TransformAxis {
    TransformAxis {
        axis: a.normalize(),
        coordinate: None,
        function: Function::Constant(0.0),
        multivariate: Some(MultiCoordinateFunction {
            coordinates: c.iter().map(|&k| CoordId(k)).collect(),
            polynomial: MultivariatePolynomial::new(2, 2, vec![0.01, 0.2, -0.1, 0.05, 0.03, -0.02])
                .unwrap(),
        }),
    }
}

fn linear(slope: f64) -> Function {
    Function::Linear {
        slope,
        intercept: 0.0,
    }
}

struct Builder {
    model: Model,
}

impl Builder {
    fn new() -> Self {
        Self {
            model: Model::with_ground("test", v(0.0, -9.80665, 0.0)),
        }
    }

    /// Adds a body and its joint; `ncoord` new coordinates, returned as global indices.
    fn add(
        &mut self,
        name: &str,
        parent: usize,
        ncoord: usize,
        mass: f64,
        kind: impl FnOnce(&[usize]) -> JointKind,
    ) -> usize {
        let b = self.model.bodies.len();
        let j = self.model.joints.len();
        let first = self.model.coordinates.len();
        let cs: Vec<usize> = (first..first + ncoord).collect();
        for &c in &cs {
            self.model.coordinates.push(Coordinate {
                name: format!("{name}_q{}", c - first),
                motion_type: MotionType::Rotational,
                default_value: 0.0,
                default_speed_value: 0.0,
                range: [-3.0, 3.0],
                clamped: false,
                locked: false,
                joint: JointId(j),
            });
        }
        let k = b as f64;
        self.model.bodies.push(Body {
            name: name.into(),
            mass,
            mass_center: v(0.02 * k, -0.15, 0.01 * k),
            inertia: Mat3::symmetric(0.05 + 0.01 * k, 0.03, 0.04, 0.002, -0.001, 0.003),
            joint: Some(JointId(j)),
        });
        self.model.joints.push(Joint {
            name: format!("{name}_joint"),
            type_name: "test".into(),
            parent: BodyId(parent),
            child: BodyId(b),
            parent_from_joint: Transform::new(
                Mat3::from_body_fixed_xyz(0.1, -0.2, 0.3),
                v(0.05, -0.3, 0.02 * k),
            ),
            child_from_joint: Transform::new(
                Mat3::from_body_fixed_xyz(-0.05, 0.15, 0.1),
                v(0.01, 0.02, -0.03),
            ),
            reversed: false,
            kind: kind(&cs),
            coordinates: cs.iter().map(|&c| CoordId(c)).collect(),
        });
        b
    }
}

fn knee_spline(scale: f64) -> Function {
    Function::Multiplier {
        scale,
        function: Box::new(Function::SimmSpline(
            CubicSpline::simm(
                vec![
                    -2.0944, -1.74533, -1.39626, -1.0472, -0.698132, -0.349066, -0.174533,
                    0.197344, 0.337395, 0.490178, 1.52146, 2.0944,
                ],
                vec![
                    -0.0032, 0.00179, 0.00411, 0.0041, 0.00212, -0.001, -0.0031, -0.005227,
                    -0.005435, -0.005574, -0.005435, -0.00525,
                ],
            )
            .unwrap(),
        )),
    }
}

/// A 6-DOF CustomJoint root (OpenSim pelvis order: rotations z, x, y; translations x, y, z)
/// with a spline knee, a ball, a universal, a weld, a free joint, an ellipsoid and two reversed
/// joints (a CustomJoint and a ball): 6 + 3 + 1 + 3 + 2 + 0 + 6 + 3 + 2 + 3 = 29 coordinates.
pub(crate) fn mixed_tree() -> Model {
    let mut b = Builder::new();
    let root = b.add("pelvis", 0, 6, 11.0, |c| {
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(0.0, 0.0, 1.0), Some(c[0]), linear(1.0)),
                axis(v(1.0, 0.0, 0.0), Some(c[1]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[2]), linear(1.0)),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), Some(c[3]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[4]), linear(1.0)),
                axis(v(0.0, 0.0, 1.0), Some(c[5]), linear(1.0)),
            ],
        })
    });
    let thigh = b.add("femur", root, 3, 8.0, |_| JointKind::Ball);
    let shank = b.add("tibia", thigh, 1, 3.5, |c| {
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(0.0, 0.0, 1.0), Some(c[0]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), None, Function::Constant(0.0)),
                axis(v(1.0, 0.0, 0.0), None, Function::Constant(0.0)),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), Some(c[0]), knee_spline(1.14)),
                axis(
                    v(0.0, 1.0, 0.0),
                    Some(c[0]),
                    Function::Polynomial(vec![0.01, -0.02, -0.4]),
                ),
                axis(v(0.0, 0.0, 1.0), None, Function::Constant(0.0)),
            ],
        })
    });
    // Non-orthogonal axes and coupled coordinates, as in the Hamner ankle/subtalar/arm joints.
    let foot = b.add("calcn", shank, 3, 1.2, |c| {
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(-0.105, -0.174, 0.979), Some(c[0]), linear(1.0)),
                axis(v(0.781, 0.605, -0.153), Some(c[1]), linear(-0.7)),
                axis(
                    v(0.3, 0.2, 0.9),
                    Some(c[0]),
                    Function::Polynomial(vec![0.2, 0.1, 0.0]),
                ),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), Some(c[2]), linear(1.0)),
                multi_coordinate(v(0.0, 1.0, 0.0), &[c[0], c[2]]),
                axis(
                    v(0.0, 0.0, 1.0),
                    Some(c[1]),
                    Function::piecewise_linear(vec![-1.0, 0.0, 1.0], vec![0.0, 0.01, -0.01])
                        .unwrap(),
                ),
            ],
        })
    });
    let toes = b.add("toes", foot, 2, 0.3, |c| {
        // UniversalJoint: x then the new y.
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(1.0, 0.0, 0.0), Some(c[0]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[1]), linear(1.0)),
                axis(v(0.0, 0.0, 1.0), None, Function::Constant(0.0)),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), None, Function::Constant(0.0)),
                axis(v(0.0, 1.0, 0.0), None, Function::Constant(0.0)),
                axis(v(0.0, 0.0, 1.0), None, Function::Constant(0.0)),
            ],
        })
    });
    b.add("marker_plate", toes, 0, 0.1, |_| JointKind::Weld);
    let ball = b.add("ball", 0, 6, 2.0, |_| JointKind::Free);
    let ellipsoid = b.add("ellipsoid_link", ball, 3, 1.1, |_| JointKind::Ellipsoid {
        radii: v(0.12, 0.08, 0.2),
    });
    // Reversed joints (the mobilizer runs from the joint's child frame to its parent frame):
    // a CustomJoint with a spline-coupled translation and a Ball.
    b.add("reversed_link", ellipsoid, 2, 0.7, |c| {
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(0.2, 0.1, 1.0), Some(c[0]), linear(1.0)),
                axis(v(1.0, 0.0, 0.0), Some(c[1]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), None, Function::Constant(0.3)),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), Some(c[0]), knee_spline(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[1]), linear(0.1)),
                multi_coordinate(v(0.0, 0.0, 1.0), &[c[1], c[0]]),
            ],
        })
    });
    b.add("reversed_ball", thigh, 3, 0.6, |_| JointKind::Ball);
    let mut m = b.model;
    for name in ["reversed_link_joint", "reversed_ball_joint"] {
        let j = m.joint_id(name).unwrap();
        m.joints[j.0].reversed = true;
    }
    m.validate().unwrap();
    m
}

/// One body on a 6-DOF CustomJoint to ground, y up: free fall.
pub(crate) fn single_free_body() -> Model {
    let mut b = Builder::new();
    b.add("block", 0, 6, 5.0, |c| {
        JointKind::Spatial(SpatialTransform {
            rotations: [
                axis(v(0.0, 0.0, 1.0), Some(c[0]), linear(1.0)),
                axis(v(1.0, 0.0, 0.0), Some(c[1]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[2]), linear(1.0)),
            ],
            translations: [
                axis(v(1.0, 0.0, 0.0), Some(c[3]), linear(1.0)),
                axis(v(0.0, 1.0, 0.0), Some(c[4]), linear(1.0)),
                axis(v(0.0, 0.0, 1.0), Some(c[5]), linear(1.0)),
            ],
        })
    });
    let mut m = b.model;
    // Joint frames at the origins so that q[4] is the block origin's height.
    m.joints[0].parent_from_joint = Transform::identity();
    m.joints[0].child_from_joint = Transform::identity();
    m
}
