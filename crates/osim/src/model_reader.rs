//! Reader of OpenSim `.osim` model files, both generations:
//! - 3.x (`Version="30000"`): each `Body` owns its `<Joint>` (`parent_body`,
//!   `location_in_parent`, `orientation_in_parent`, `location`, `orientation`, and the joint's
//!   `CoordinateSet`);
//! - 4.x (`Version="40000"`+): a `JointSet` whose joints name `socket_parent_frame` /
//!   `socket_child_frame`, usually `PhysicalOffsetFrame`s in the joint's `<frames>`.
//!
//! Joints: CustomJoint, PinJoint, WeldJoint, UniversalJoint, BallJoint, FreeJoint, PlanarJoint,
//! SliderJoint, GimbalJoint, EllipsoidJoint (semantics in [`model::multibody`]), forward or
//! reversed (a joint whose child frame is on the body nearer ground, or a `<reverse>` joint of
//! older files); a transform axis may read several coordinates through a
//! `MultivariatePolynomialFunction`. Any other joint type is an error naming the file, line,
//! joint and type. Force elements other than
//! muscles, `CoordinateActuator`, `SmoothSphereHalfSpaceForce` and `HuntCrossleyForce`, and
//! constraints other than `CoordinateCouplerConstraint`, are listed in
//! [`Model::unsupported`], not fatal.

use model::multibody::{
    Body, BodyId, Constraint, ContactGeometry, ContactShape, CoordId, Coordinate,
    CoordinateActuatorSpec, CubicSpline, ForceElement, Function, HuntCrossleyForceSpec, Joint,
    JointId, JointKind, Marker, Model, MotionType, MultiCoordinateFunction, MultivariatePolynomial,
    MuscleSpec, PathPoint, PathWrap, SmoothSphereHalfSpaceForceSpec, SpatialTransform,
    TransformAxis, UnsupportedElement, WrapObject, WrapShape,
};
use roxmltree::{Document, Node};
use spatial::{Mat3, Transform, Vec3};
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors reading a `.osim` file. Lines are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("failed to read `{path}`: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Encoding(#[from] crate::text::InvalidUtf8),
    #[error("`{path}` is not well-formed XML: {message}")]
    Xml { path: PathBuf, message: String },
    #[error("`{path}`, line {line}, <{element}>: {what}")]
    Invalid {
        path: PathBuf,
        line: u32,
        element: String,
        what: String,
    },
    #[error("`{path}`: {source}")]
    Model {
        path: PathBuf,
        source: model::multibody::ModelError,
    },
}

/// Reads an `.osim` model file (UTF-8, or Latin-1 if its XML declaration says ISO-8859-1).
pub fn read_model(path: &Path) -> Result<Model, ModelError> {
    let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_model(&crate::text::decode_xml(bytes, path)?, path)
}

/// Parses `.osim` text; `path` is used in messages only.
pub fn parse_model(text: &str, path: &Path) -> Result<Model, ModelError> {
    // OpenSim 3.x writes element names such as `HuntCrossleyForce::ContactParameters`, which
    // are not namespace-well-formed; `__` keeps every byte position (and so line numbers).
    let text = text.replace("::", "__");
    let doc = Document::parse(&text).map_err(|e| ModelError::Xml {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let r = Reader { doc: &doc, path };
    r.model()
}

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    path: &'a Path,
}

fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
}

fn elements<'a, 'i>(node: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    node.children().filter(|c| c.is_element())
}

/// The element children of `<set><objects>` (a missing set gives none).
fn set_objects<'a, 'i>(node: Option<Node<'a, 'i>>) -> Vec<Node<'a, 'i>> {
    node.and_then(|s| child(s, "objects"))
        .map(|o| elements(o).collect())
        .unwrap_or_default()
}

fn text_of<'a>(node: Node<'a, '_>, name: &str) -> Option<&'a str> {
    child(node, name).map(|c| c.text().unwrap_or("").trim())
}

/// The last component of a component path (`/bodyset/femur_r`, `../femur_r_offset`).
fn last_component(p: &str) -> &str {
    p.trim()
        .trim_end_matches('/')
        .rsplit('/')
        .next()
        .unwrap_or("")
}

/// What an element the reader does not model acts on, from the properties OpenSim's force and
/// constraint elements name it by: its coordinate (with `CoordinateLimitForce`'s limits, in the
/// file's units), or its two frames or bodies. Empty when it names none of these.
fn element_detail(node: Node) -> String {
    let text = |name: &str| text_of(node, name).map(|t| last_component(t).to_string());
    if let Some(c) = text("coordinate").or_else(|| text("socket_coordinate")) {
        return match (text("lower_limit"), text("upper_limit")) {
            (Some(lo), Some(hi)) => format!("on `{c}` outside [{lo}, {hi}]"),
            _ => format!("on `{c}`"),
        };
    }
    let pair = [
        ("socket_frame1", "socket_frame2"),
        ("frame1", "frame2"),
        ("socket_body1", "socket_body2"),
        ("body1", "body2"),
        ("socket_body_1", "socket_body_2"),
        ("body_1", "body_2"),
    ]
    .iter()
    .find_map(|(a, b)| Some((text(a)?, text(b)?)));
    match pair {
        Some((a, b)) => format!("between `{a}` and `{b}`"),
        None => String::new(),
    }
}

const JOINT_TYPES: [&str; 10] = [
    "CustomJoint",
    "PinJoint",
    "WeldJoint",
    "UniversalJoint",
    "BallJoint",
    "FreeJoint",
    "PlanarJoint",
    "SliderJoint",
    "GimbalJoint",
    "EllipsoidJoint",
];
const FUNCTION_TYPES: [&str; 7] = [
    "Constant",
    "LinearFunction",
    "PolynomialFunction",
    "SimmSpline",
    "NaturalCubicSpline",
    "PiecewiseLinearFunction",
    "MultiplierFunction",
];

/// OpenSim's function of several arguments, usable by a multi-coordinate TransformAxis.
const MULTIVARIATE: &str = "MultivariatePolynomialFunction";

/// A joint as read, before ids are resolved.
struct RawJoint<'a, 'i> {
    node: Node<'a, 'i>,
    name: String,
    type_name: String,
    parent_body: String,
    child_body: String,
    parent_from_joint: Transform<f64>,
    child_from_joint: Transform<f64>,
    coords: Vec<Node<'a, 'i>>,
}

impl<'a, 'i> Reader<'a, 'i> {
    fn err<T>(&self, node: Node, what: impl Into<String>) -> Result<T, ModelError> {
        Err(self.invalid(node, what))
    }

    fn invalid(&self, node: Node, what: impl Into<String>) -> ModelError {
        let pos = self.doc.text_pos_at(node.range().start);
        ModelError::Invalid {
            path: self.path.to_path_buf(),
            line: pos.row,
            element: node.tag_name().name().to_string(),
            what: what.into(),
        }
    }

    fn numbers(&self, node: Node) -> Result<Vec<f64>, ModelError> {
        let t = node.text().unwrap_or("");
        t.split_whitespace()
            .map(|w| {
                let v = match w {
                    "inf" | "infinity" | "Inf" => Ok(f64::INFINITY),
                    "-inf" | "-infinity" | "-Inf" => Ok(f64::NEG_INFINITY),
                    _ => w.parse::<f64>(),
                };
                v.map_err(|_| self.invalid(node, format!("`{w}` is not a number")))
            })
            .collect()
    }

    fn fixed<const N: usize>(&self, node: Node) -> Result<[f64; N], ModelError> {
        let v = self.numbers(node)?;
        if v.len() != N {
            return self.err(node, format!("expected {N} numbers, found {}", v.len()));
        }
        if v.iter().any(|x| x.is_nan()) {
            return self.err(node, "NaN value");
        }
        let mut a = [0.0; N];
        a.copy_from_slice(&v);
        Ok(a)
    }

    fn vec3_or(
        &self,
        parent: Node,
        name: &str,
        default: [f64; 3],
    ) -> Result<Vec3<f64>, ModelError> {
        let a = match child(parent, name) {
            Some(n) => self.fixed::<3>(n)?,
            None => default,
        };
        Ok(Vec3::new(a[0], a[1], a[2]))
    }

    fn f64_or(&self, parent: Node, name: &str, default: f64) -> Result<f64, ModelError> {
        match child(parent, name) {
            Some(n) => Ok(self.fixed::<1>(n)?[0]),
            None => Ok(default),
        }
    }

    fn bool_or(&self, parent: Node, name: &str, default: bool) -> Result<bool, ModelError> {
        match child(parent, name) {
            Some(n) => match n.text().unwrap_or("").trim() {
                "true" | "1" => Ok(true),
                "false" | "0" => Ok(false),
                other => self.err(n, format!("`{other}` is not true/false")),
            },
            None => Ok(default),
        }
    }

    fn required<'n>(&self, parent: Node<'n, 'i>, name: &str) -> Result<Node<'n, 'i>, ModelError> {
        child(parent, name).ok_or_else(|| self.invalid(parent, format!("missing <{name}>")))
    }

    fn name_of(node: Node) -> String {
        node.attribute("name").unwrap_or("").to_string()
    }

    fn model(&self) -> Result<Model, ModelError> {
        let root = self.doc.root_element();
        if root.tag_name().name() != "OpenSimDocument" {
            return self.err(root, "root element is not <OpenSimDocument>");
        }
        let version: u32 = root
            .attribute("Version")
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(0);
        let m = child(root, "Model").ok_or_else(|| self.invalid(root, "no <Model> element"))?;
        let gravity = self.vec3_or(m, "gravity", [0.0, -9.80665, 0.0])?;

        // Bodies: ground first.
        let mut bodies = vec![Body {
            name: "ground".into(),
            mass: 0.0,
            mass_center: Vec3::zero(),
            inertia: Mat3::zero(),
            joint: None,
        }];
        let body_nodes = set_objects(child(m, "BodySet"));
        let mut raw_joints: Vec<RawJoint> = Vec::new();
        let mut wrap_nodes = Vec::new();
        for bn in &body_nodes {
            if bn.tag_name().name() != "Body" {
                return self.err(
                    *bn,
                    format!("unsupported body type `{}`", bn.tag_name().name()),
                );
            }
            let name = Self::name_of(*bn);
            for w in set_objects(child(*bn, "WrapObjectSet")) {
                wrap_nodes.push((name.clone(), w));
            }
            if name == "ground" {
                // 3.x: ground is a Body with an empty <Joint>.
                continue;
            }
            let mass = self.f64_or(*bn, "mass", 0.0)?;
            if !(mass.is_finite() && mass >= 0.0) {
                return self.err(
                    *bn,
                    format!("body `{name}`: mass {mass} is not finite and non-negative"),
                );
            }
            let mass_center = self.vec3_or(*bn, "mass_center", [0.0; 3])?;
            let inertia = if let Some(i) = child(*bn, "inertia") {
                let a = self.fixed::<6>(i)?;
                Mat3::symmetric(a[0], a[1], a[2], a[3], a[4], a[5])
            } else {
                let g = |n: &str| self.f64_or(*bn, n, 0.0);
                Mat3::symmetric(
                    g("inertia_xx")?,
                    g("inertia_yy")?,
                    g("inertia_zz")?,
                    g("inertia_xy")?,
                    g("inertia_xz")?,
                    g("inertia_yz")?,
                )
            };
            bodies.push(Body {
                name: name.clone(),
                mass,
                mass_center,
                inertia,
                joint: None,
            });
            if let Some(jw) = child(*bn, "Joint") {
                if let Some(jn) = elements(jw).next() {
                    raw_joints.push(self.joint_3x(jn, &name)?);
                }
            }
        }
        let mut body_index: HashMap<String, usize> = HashMap::new();
        for (i, b) in bodies.iter().enumerate() {
            if body_index.insert(b.name.clone(), i).is_some() {
                let n = body_nodes
                    .iter()
                    .find(|n| Self::name_of(**n) == b.name)
                    .copied()
                    .unwrap_or(m);
                return self.err(n, format!("duplicate body name `{}`", b.name));
            }
        }
        for jn in set_objects(child(m, "JointSet")) {
            raw_joints.push(self.joint_4x(jn, &body_index)?);
        }
        if version >= 40000 && raw_joints.is_empty() && bodies.len() > 1 {
            return self.err(m, "no joints found (no <JointSet>)");
        }

        // Topological order: a joint is placed once one of its bodies is placed, and moves the
        // other. When that is its parent's body the joint is reversed, as OpenSim's multibody
        // graph builds it (a tree admits only one such orientation of every joint).
        let mut placed = vec![false; bodies.len()];
        placed[0] = true;
        let mut order = Vec::with_capacity(raw_joints.len());
        let mut reversed = vec![false; raw_joints.len()];
        let mut used = vec![false; raw_joints.len()];
        for rj in &raw_joints {
            for (n, role) in [(&rj.parent_body, "parent"), (&rj.child_body, "child")] {
                if !body_index.contains_key(n.as_str()) {
                    return self.err(
                        rj.node,
                        format!("joint `{}`: {role} body `{n}` does not exist", rj.name),
                    );
                }
            }
        }
        loop {
            let mut progressed = false;
            for (k, rj) in raw_joints.iter().enumerate() {
                let (p, c) = (body_index[&rj.parent_body], body_index[&rj.child_body]);
                if used[k] || !(placed[p] || placed[c]) {
                    continue;
                }
                if placed[p] && placed[c] {
                    return self.err(rj.node, format!("joint `{}`: bodies `{}` and `{}` are already connected (closed loops are not supported)", rj.name, rj.parent_body, rj.child_body));
                }
                reversed[k] = placed[c];
                placed[p] = true;
                placed[c] = true;
                used[k] = true;
                order.push(k);
                progressed = true;
            }
            if !progressed {
                break;
            }
        }
        if let Some(k) = used.iter().position(|u| !u) {
            let rj = &raw_joints[k];
            return self.err(
                rj.node,
                format!(
                    "joint `{}`: neither `{}` nor `{}` is connected to ground",
                    rj.name, rj.parent_body, rj.child_body
                ),
            );
        }
        if let Some(b) = placed.iter().position(|p| !p) {
            return self.err(m, format!("body `{}` has no joint", bodies[b].name));
        }

        // Coordinates in file order (joint order of the file, then the joint's own order).
        let mut coordinates = Vec::new();
        let mut coord_index: HashMap<String, CoordId> = HashMap::new();
        let mut joint_of_raw = vec![0usize; raw_joints.len()];
        for (ji, &k) in order.iter().enumerate() {
            joint_of_raw[k] = ji;
        }
        for (k, rj) in raw_joints.iter().enumerate() {
            for cn in &rj.coords {
                let name = Self::name_of(*cn);
                let range = match child(*cn, "range") {
                    Some(r) => self.fixed::<2>(r)?,
                    None => [-std::f64::consts::PI, std::f64::consts::PI],
                };
                // Set from the joint below: OpenSim 4.6 derives every coordinate's motion type
                // from its joint and ignores a 3.x file's `motion_type` element.
                let motion_type = MotionType::Rotational;
                let id = CoordId(coordinates.len());
                if coord_index.insert(name.clone(), id).is_some() {
                    return self.err(*cn, format!("duplicate coordinate name `{name}`"));
                }
                coordinates.push(Coordinate {
                    name,
                    motion_type,
                    default_value: self.f64_or(*cn, "default_value", 0.0)?,
                    default_speed_value: self.f64_or(*cn, "default_speed_value", 0.0)?,
                    range,
                    clamped: self.bool_or(*cn, "clamped", false)?,
                    locked: self.bool_or(*cn, "locked", false)?,
                    joint: JointId(joint_of_raw[k]),
                });
            }
        }

        let mut joints = Vec::with_capacity(order.len());
        for (ji, &k) in order.iter().enumerate() {
            let rj = &raw_joints[k];
            let coords: Vec<CoordId> = rj
                .coords
                .iter()
                .map(|c| coord_index[&Self::name_of(*c)])
                .collect();
            let (kind, types) = self.joint_kind(rj, &coords, &coord_index)?;
            for (c, t) in coords.iter().zip(types) {
                coordinates[c.0].motion_type = t;
            }
            let (parent_b, child_b) = (body_index[&rj.parent_body], body_index[&rj.child_body]);
            let joint = if reversed[k] {
                Joint {
                    name: rj.name.clone(),
                    type_name: rj.type_name.clone(),
                    parent: BodyId(child_b),
                    child: BodyId(parent_b),
                    parent_from_joint: rj.child_from_joint,
                    child_from_joint: rj.parent_from_joint,
                    reversed: true,
                    kind,
                    coordinates: coords,
                }
            } else {
                Joint {
                    name: rj.name.clone(),
                    type_name: rj.type_name.clone(),
                    parent: BodyId(parent_b),
                    child: BodyId(child_b),
                    parent_from_joint: rj.parent_from_joint,
                    child_from_joint: rj.child_from_joint,
                    reversed: false,
                    kind,
                    coordinates: coords,
                }
            };
            bodies[joint.child.0].joint = Some(JointId(ji));
            joints.push(joint);
        }

        let body_ref = |node: Node, name: &str| -> Result<BodyId, ModelError> {
            body_index
                .get(last_component(name))
                .map(|&i| BodyId(i))
                .ok_or_else(|| self.invalid(node, format!("body `{name}` does not exist")))
        };
        let coord_ref = |node: Node, name: &str| -> Result<CoordId, ModelError> {
            coord_index
                .get(last_component(name))
                .copied()
                .ok_or_else(|| self.invalid(node, format!("coordinate `{name}` does not exist")))
        };
        // The body a 4.x socket or a 3.x `body` element names.
        let frame_body = |node: Node, socket: &str, legacy: &str| -> Result<BodyId, ModelError> {
            if let Some(s) = text_of(node, socket) {
                return body_ref(node, s);
            }
            match text_of(node, legacy) {
                Some(s) => body_ref(node, s),
                None => self.err(node, format!("missing <{socket}> or <{legacy}>")),
            }
        };

        let mut markers = Vec::new();
        for mn in set_objects(child(m, "MarkerSet")) {
            markers.push(Marker {
                name: Self::name_of(mn),
                body: frame_body(mn, "socket_parent_frame", "body")?,
                location: self.vec3_or(mn, "location", [0.0; 3])?,
                fixed: self.bool_or(mn, "fixed", false)?,
            });
        }

        let mut contact_geometry = Vec::new();
        let mut unsupported = Vec::new();
        for gn in set_objects(child(m, "ContactGeometrySet")) {
            let shape = match gn.tag_name().name() {
                "ContactSphere" => ContactShape::Sphere {
                    radius: self.f64_or(gn, "radius", 0.0)?,
                },
                "ContactHalfSpace" => ContactShape::HalfSpace,
                other => {
                    unsupported.push(UnsupportedElement {
                        name: Self::name_of(gn),
                        type_name: other.into(),
                        set: "ContactGeometrySet".into(),
                        detail: element_detail(gn),
                    });
                    continue;
                }
            };
            let body = if text_of(gn, "socket_frame").is_some() {
                frame_body(gn, "socket_frame", "body_name")?
            } else {
                frame_body(gn, "body_name", "body")?
            };
            contact_geometry.push(ContactGeometry {
                name: Self::name_of(gn),
                body,
                location: self.vec3_or(gn, "location", [0.0; 3])?,
                orientation: self.vec3_or(gn, "orientation", [0.0; 3])?,
                shape,
            });
        }

        let mut wrap_objects = Vec::new();
        for (bname, wn) in wrap_nodes {
            let shape = match wn.tag_name().name() {
                "WrapCylinder" => WrapShape::Cylinder {
                    radius: self.f64_or(wn, "radius", 0.0)?,
                    length: self.f64_or(wn, "length", 0.0)?,
                },
                "WrapSphere" => WrapShape::Sphere {
                    radius: self.f64_or(wn, "radius", 0.0)?,
                },
                "WrapEllipsoid" => WrapShape::Ellipsoid {
                    dimensions: self.vec3_or(wn, "dimensions", [0.0; 3])?,
                },
                "WrapTorus" => WrapShape::Torus {
                    inner_radius: self.f64_or(wn, "inner_radius", 0.0)?,
                    outer_radius: self.f64_or(wn, "outer_radius", 0.0)?,
                },
                other => {
                    unsupported.push(UnsupportedElement {
                        name: Self::name_of(wn),
                        type_name: other.into(),
                        set: format!("WrapObjectSet of `{bname}`"),
                        detail: element_detail(wn),
                    });
                    continue;
                }
            };
            wrap_objects.push(WrapObject {
                name: Self::name_of(wn),
                body: BodyId(body_index[&bname]),
                translation: self.vec3_or(wn, "translation", [0.0; 3])?,
                xyz_body_rotation: self.vec3_or(wn, "xyz_body_rotation", [0.0; 3])?,
                quadrant: text_of(wn, "quadrant").unwrap_or("all").to_string(),
                active: self.bool_or(wn, "active", true)?,
                shape,
            });
        }

        let mut forces = Vec::new();
        // Forces sit in the ForceSet, or (4.x, e.g. Moco's models) directly in <components>.
        let force_nodes = set_objects(child(m, "ForceSet"))
            .into_iter()
            .map(|n| (n, "ForceSet"))
            .chain(
                child(m, "components")
                    .into_iter()
                    .flat_map(elements)
                    .map(|n| (n, "components")),
            );
        for (fnode, set) in force_nodes {
            let type_name = fnode.tag_name().name().to_string();
            let name = Self::name_of(fnode);
            let disabled = self.bool_or(fnode, "isDisabled", false)?
                || !self.bool_or(fnode, "appliesForce", true)?;
            if let Some(gp) = child(fnode, "GeometryPath")
                .filter(|_| child(fnode, "max_isometric_force").is_some())
            {
                let mut path_points = Vec::new();
                for pn in set_objects(child(gp, "PathPointSet")) {
                    let pname = Self::name_of(pn);
                    let body = frame_body(pn, "socket_parent_frame", "body")?;
                    let location = self.vec3_or(pn, "location", [0.0; 3])?;
                    let point = match pn.tag_name().name() {
                        "PathPoint" => PathPoint::Fixed {
                            name: pname,
                            body,
                            location,
                        },
                        "ConditionalPathPoint" => {
                            let c = text_of(pn, "socket_coordinate")
                                .or_else(|| text_of(pn, "coordinate"))
                                .ok_or_else(|| {
                                    self.invalid(pn, "missing <socket_coordinate> or <coordinate>")
                                })?;
                            let range = self.fixed::<2>(self.required(pn, "range")?)?;
                            PathPoint::Conditional {
                                name: pname,
                                body,
                                location,
                                coordinate: coord_ref(pn, c)?,
                                range,
                            }
                        }
                        "MovingPathPoint" => {
                            let comp =
                                |axis: &str| -> Result<Option<(CoordId, Function)>, ModelError> {
                                    let Some(f) = child(pn, &format!("{axis}_location")) else {
                                        return Ok(None);
                                    };
                                    let c = text_of(pn, &format!("socket_{axis}_coordinate"))
                                        .or_else(|| text_of(pn, &format!("{axis}_coordinate")))
                                        .ok_or_else(|| {
                                            self.invalid(
                                                pn,
                                                format!(
                                                    "missing the coordinate of <{axis}_location>"
                                                ),
                                            )
                                        })?;
                                    Ok(Some((coord_ref(pn, c)?, self.function_in(f)?)))
                                };
                            PathPoint::Moving {
                                name: pname,
                                body,
                                location,
                                x: comp("x")?,
                                y: comp("y")?,
                                z: comp("z")?,
                            }
                        }
                        other => {
                            return self.err(pn, format!("unsupported path point type `{other}`"))
                        }
                    };
                    path_points.push(point);
                }
                let mut path_wraps = Vec::new();
                for wn in set_objects(child(gp, "PathWrapSet")) {
                    let range = match child(wn, "range") {
                        Some(r) => {
                            let v = self.fixed::<2>(r)?;
                            [v[0] as i32, v[1] as i32]
                        }
                        None => [-1, -1],
                    };
                    path_wraps.push(PathWrap {
                        wrap_object: text_of(wn, "wrap_object").unwrap_or("").to_string(),
                        method: text_of(wn, "method").unwrap_or("hybrid").to_string(),
                        range,
                    });
                }
                forces.push(ForceElement::Muscle(MuscleSpec {
                    name,
                    type_name,
                    max_isometric_force: self.f64_or(fnode, "max_isometric_force", 0.0)?,
                    optimal_fiber_length: self.f64_or(fnode, "optimal_fiber_length", 0.0)?,
                    tendon_slack_length: self.f64_or(fnode, "tendon_slack_length", 0.0)?,
                    pennation_angle_at_optimal: self.f64_or(
                        fnode,
                        "pennation_angle_at_optimal",
                        0.0,
                    )?,
                    max_contraction_velocity: self.f64_or(
                        fnode,
                        "max_contraction_velocity",
                        10.0,
                    )?,
                    path_points,
                    path_wraps,
                    applies_force: !disabled,
                }));
                continue;
            }
            match type_name.as_str() {
                "CoordinateActuator" => {
                    let c = text_of(fnode, "coordinate")
                        .ok_or_else(|| self.invalid(fnode, "missing <coordinate>"))?;
                    forces.push(ForceElement::CoordinateActuator(CoordinateActuatorSpec {
                        name,
                        coordinate: coord_ref(fnode, c)?,
                        optimal_force: self.f64_or(fnode, "optimal_force", 1.0)?,
                        min_control: self.f64_or(fnode, "min_control", f64::NEG_INFINITY)?,
                        max_control: self.f64_or(fnode, "max_control", f64::INFINITY)?,
                    }));
                }
                "SmoothSphereHalfSpaceForce" => {
                    let g = |n: &str, d: f64| self.f64_or(fnode, n, d);
                    forces.push(ForceElement::SmoothSphereHalfSpace(
                        SmoothSphereHalfSpaceForceSpec {
                            name,
                            sphere: last_component(text_of(fnode, "socket_sphere").unwrap_or(""))
                                .into(),
                            half_space: last_component(
                                text_of(fnode, "socket_half_space").unwrap_or(""),
                            )
                            .into(),
                            stiffness: g("stiffness", 1.0)?,
                            dissipation: g("dissipation", 0.0)?,
                            static_friction: g("static_friction", 0.0)?,
                            dynamic_friction: g("dynamic_friction", 0.0)?,
                            viscous_friction: g("viscous_friction", 0.0)?,
                            transition_velocity: g("transition_velocity", 0.01)?,
                            constant_contact_force: g("constant_contact_force", 1e-5)?,
                            hertz_smoothing: g("hertz_smoothing", 300.0)?,
                            hunt_crossley_smoothing: g("hunt_crossley_smoothing", 50.0)?,
                        },
                    ));
                }
                "HuntCrossleyForce" => {
                    let params =
                        set_objects(child(fnode, "HuntCrossleyForce__ContactParametersSet"));
                    let Some(p) = params.first() else {
                        return self.err(fnode, "no HuntCrossleyForce::ContactParameters");
                    };
                    let g = |n: &str| self.f64_or(*p, n, 0.0);
                    forces.push(ForceElement::HuntCrossley(HuntCrossleyForceSpec {
                        name,
                        geometry: text_of(*p, "geometry")
                            .unwrap_or("")
                            .split_whitespace()
                            .map(String::from)
                            .collect(),
                        stiffness: g("stiffness")?,
                        dissipation: g("dissipation")?,
                        static_friction: g("static_friction")?,
                        dynamic_friction: g("dynamic_friction")?,
                        viscous_friction: g("viscous_friction")?,
                        transition_velocity: self.f64_or(fnode, "transition_velocity", 0.01)?,
                    }));
                }
                _ => {
                    let mut detail = element_detail(fnode);
                    // CoordinateLimitForce's limits are in degrees for a rotational coordinate.
                    let rotational = text_of(fnode, "coordinate")
                        .and_then(|c| coordinates.iter().find(|k: &&Coordinate| k.name == c))
                        .is_some_and(|k| k.motion_type != MotionType::Translational);
                    if type_name == "CoordinateLimitForce" && rotational {
                        detail.push_str(" deg");
                    }
                    unsupported.push(UnsupportedElement {
                        name,
                        type_name,
                        set: set.into(),
                        detail,
                    })
                }
            }
        }

        let mut constraints = Vec::new();
        for cn in set_objects(child(m, "ConstraintSet")) {
            if cn.tag_name().name() != "CoordinateCouplerConstraint" {
                unsupported.push(UnsupportedElement {
                    name: Self::name_of(cn),
                    type_name: cn.tag_name().name().into(),
                    set: "ConstraintSet".into(),
                    detail: element_detail(cn),
                });
                continue;
            }
            let indep = text_of(cn, "independent_coordinate_names").unwrap_or("");
            let dep = text_of(cn, "dependent_coordinate_name")
                .ok_or_else(|| self.invalid(cn, "missing <dependent_coordinate_name>"))?;
            let f = self.required(cn, "coupled_coordinates_function")?;
            let enabled =
                !self.bool_or(cn, "isDisabled", false)? && self.bool_or(cn, "isEnforced", true)?;
            constraints.push(Constraint::CoordinateCoupler {
                name: Self::name_of(cn),
                independent: indep
                    .split_whitespace()
                    .map(|c| coord_ref(cn, c))
                    .collect::<Result<_, _>>()?,
                dependent: coord_ref(cn, dep)?,
                function: self.function_in(f)?,
                enabled,
            });
        }
        for other in ["ProbeSet", "ComponentSet", "ControllerSet"] {
            for n in set_objects(child(m, other)) {
                unsupported.push(UnsupportedElement {
                    name: Self::name_of(n),
                    type_name: n.tag_name().name().into(),
                    set: other.into(),
                    detail: element_detail(n),
                });
            }
        }

        let model = Model {
            name: Self::name_of(m),
            gravity,
            bodies,
            joints,
            coordinates,
            markers,
            contact_geometry,
            wrap_objects,
            forces,
            constraints,
            unsupported,
        };
        model.validate().map_err(|source| ModelError::Model {
            path: self.path.to_path_buf(),
            source,
        })?;
        Ok(model)
    }

    fn check_joint_type(&self, jn: Node) -> Result<(), ModelError> {
        let t = jn.tag_name().name();
        if !JOINT_TYPES.contains(&t) {
            return self.err(
                jn,
                format!(
                    "joint `{}`: unknown joint type `{t}` (supported: {})",
                    Self::name_of(jn),
                    JOINT_TYPES.join(", ")
                ),
            );
        }
        Ok(())
    }

    /// A CustomJoint's coordinates in OpenSim's order: first appearance in the SpatialTransform's
    /// axes, rotation1 to translation3 (`SpatialTransform::getCoordinateNames`, from which
    /// `CustomJoint::constructCoordinates` builds the joint's coordinates and the mobilizer its
    /// q's), whatever the order of the file's list; coordinates no axis names stay last.
    fn order_custom_coordinates(&self, rj: &mut RawJoint) {
        if rj.type_name != "CustomJoint" {
            return;
        }
        let Some(stn) = child(rj.node, "SpatialTransform") else {
            return;
        };
        let mut names: Vec<&str> = Vec::new();
        for ax in elements(stn).filter(|e| e.tag_name().name() == "TransformAxis") {
            for c in text_of(ax, "coordinates").unwrap_or("").split_whitespace() {
                if !names.contains(&c) {
                    names.push(c);
                }
            }
        }
        let rank = |n: &Node| {
            let name = Self::name_of(*n);
            names.iter().position(|c| *c == name).unwrap_or(names.len())
        };
        rj.coords.sort_by_key(rank);
    }

    /// `<reverse>true</reverse>` (3.x, and 4.x files before version 30514): the joint's
    /// transform runs from the named child frame to the parent frame. OpenSim 4.x reads it by
    /// swapping the two frames (`Joint::updateFromXMLNode`), then builds the mobilizer
    /// reversed if the new child is the body nearer ground; so do we.
    fn swap_if_reversed(&self, rj: &mut RawJoint) -> Result<(), ModelError> {
        if self.bool_or(rj.node, "reverse", false)? {
            std::mem::swap(&mut rj.parent_body, &mut rj.child_body);
            std::mem::swap(&mut rj.parent_from_joint, &mut rj.child_from_joint);
        }
        Ok(())
    }

    fn transform(&self, node: Node, loc: &str, ori: &str) -> Result<Transform<f64>, ModelError> {
        let p = self.vec3_or(node, loc, [0.0; 3])?;
        let o = self.vec3_or(node, ori, [0.0; 3])?;
        Ok(Transform::new(Mat3::from_body_fixed_xyz(o.x, o.y, o.z), p))
    }

    /// A 3.x joint nested in its child body.
    fn joint_3x(&self, jn: Node<'a, 'i>, child_body: &str) -> Result<RawJoint<'a, 'i>, ModelError> {
        self.check_joint_type(jn)?;
        let parent =
            text_of(jn, "parent_body").ok_or_else(|| self.invalid(jn, "missing <parent_body>"))?;
        let mut rj = RawJoint {
            node: jn,
            name: Self::name_of(jn),
            type_name: jn.tag_name().name().into(),
            parent_body: parent.to_string(),
            child_body: child_body.to_string(),
            parent_from_joint: self.transform(jn, "location_in_parent", "orientation_in_parent")?,
            child_from_joint: self.transform(jn, "location", "orientation")?,
            coords: set_objects(child(jn, "CoordinateSet")),
        };
        self.swap_if_reversed(&mut rj)?;
        self.order_custom_coordinates(&mut rj);
        Ok(rj)
    }

    /// A 4.x joint of the JointSet; its sockets name offset frames in `<frames>` or bodies.
    fn joint_4x(
        &self,
        jn: Node<'a, 'i>,
        bodies: &HashMap<String, usize>,
    ) -> Result<RawJoint<'a, 'i>, ModelError> {
        self.check_joint_type(jn)?;
        let name = Self::name_of(jn);
        let frames: Vec<Node> = child(jn, "frames")
            .map(|f| elements(f).collect())
            .unwrap_or_default();
        let resolve = |socket: &str| -> Result<(String, Transform<f64>), ModelError> {
            let s = text_of(jn, socket)
                .or_else(|| text_of(jn, &format!("{socket}_connectee_name")))
                .ok_or_else(|| self.invalid(jn, format!("joint `{name}`: missing <{socket}>")))?;
            let target = last_component(s);
            if let Some(f) = frames.iter().find(|f| Self::name_of(**f) == target) {
                if f.tag_name().name() != "PhysicalOffsetFrame" {
                    return self.err(
                        *f,
                        format!("unsupported frame type `{}`", f.tag_name().name()),
                    );
                }
                let parent = text_of(*f, "socket_parent")
                    .or_else(|| text_of(*f, "socket_parent_connectee_name"))
                    .ok_or_else(|| self.invalid(*f, "missing <socket_parent>"))?;
                let body = last_component(parent);
                if !bodies.contains_key(body) {
                    return self.err(
                        *f,
                        format!("frame `{target}`: parent `{parent}` is not a body"),
                    );
                }
                return Ok((
                    body.to_string(),
                    self.transform(*f, "translation", "orientation")?,
                ));
            }
            if bodies.contains_key(target) {
                return Ok((target.to_string(), Transform::identity()));
            }
            self.err(
                jn,
                format!("joint `{name}`: <{socket}> `{s}` names no body or frame of the joint"),
            )
        };
        let (parent_body, parent_from_joint) = resolve("socket_parent_frame")?;
        let (child_body, child_from_joint) = resolve("socket_child_frame")?;
        let mut rj = RawJoint {
            node: jn,
            name: name.clone(),
            type_name: jn.tag_name().name().into(),
            parent_body,
            child_body,
            parent_from_joint,
            child_from_joint,
            coords: child(jn, "coordinates")
                .map(|c| {
                    elements(c)
                        .filter(|e| e.tag_name().name() == "Coordinate")
                        .collect()
                })
                .unwrap_or_default(),
        };
        self.swap_if_reversed(&mut rj)?;
        self.order_custom_coordinates(&mut rj);
        Ok(rj)
    }

    /// The mobilizer of a joint and the motion type of each of its coordinates.
    fn joint_kind(
        &self,
        rj: &RawJoint,
        coords: &[CoordId],
        coord_index: &HashMap<String, CoordId>,
    ) -> Result<(JointKind, Vec<MotionType>), ModelError> {
        use MotionType::{Rotational as R, Translational as T};
        let need = |n: usize| -> Result<(), ModelError> {
            if coords.len() != n {
                return self.err(
                    rj.node,
                    format!(
                        "joint `{}` ({}) needs {n} coordinates, has {}",
                        rj.name,
                        rj.type_name,
                        coords.len()
                    ),
                );
            }
            Ok(())
        };
        let lin = |c: usize| TransformAxis {
            axis: Vec3::zero(),
            multivariate: None,
            coordinate: Some(coords[c]),
            function: Function::Linear {
                slope: 1.0,
                intercept: 0.0,
            },
        };
        let fixed = || TransformAxis {
            axis: Vec3::zero(),
            multivariate: None,
            coordinate: None,
            function: Function::Constant(0.0),
        };
        let with_axis = |mut a: TransformAxis, x: f64, y: f64, z: f64| {
            a.axis = Vec3::new(x, y, z);
            a
        };
        let st = |r: [TransformAxis; 3], t: [TransformAxis; 3]| {
            let [r0, r1, r2] = r;
            let [t0, t1, t2] = t;
            JointKind::Spatial(SpatialTransform {
                rotations: [
                    with_axis(r0.clone(), 1.0, 0.0, 0.0),
                    with_axis(r1, 0.0, 1.0, 0.0),
                    with_axis(r2, 0.0, 0.0, 1.0),
                ],
                translations: [
                    with_axis(t0, 1.0, 0.0, 0.0),
                    with_axis(t1, 0.0, 1.0, 0.0),
                    with_axis(t2, 0.0, 0.0, 1.0),
                ],
            })
        };
        Ok(match rj.type_name.as_str() {
            "WeldJoint" => {
                need(0)?;
                (JointKind::Weld, vec![])
            }
            "BallJoint" => {
                need(3)?;
                (JointKind::Ball, vec![R, R, R])
            }
            "FreeJoint" => {
                need(6)?;
                (JointKind::Free, vec![R, R, R, T, T, T])
            }
            "GimbalJoint" => {
                need(3)?;
                (
                    st([lin(0), lin(1), lin(2)], [fixed(), fixed(), fixed()]),
                    vec![R, R, R],
                )
            }
            "EllipsoidJoint" => {
                need(3)?;
                let radii = self.vec3_or(rj.node, "radii_x_y_z", [f64::NAN; 3])?;
                if !(radii.x.is_finite() && radii.y.is_finite() && radii.z.is_finite()) {
                    return self.err(
                        rj.node,
                        format!(
                            "joint `{}` (EllipsoidJoint): <radii_x_y_z> must be three finite numbers",
                            rj.name
                        ),
                    );
                }
                (JointKind::Ellipsoid { radii }, vec![R, R, R])
            }
            "PinJoint" => {
                need(1)?;
                (
                    st([fixed(), fixed(), lin(0)], [fixed(), fixed(), fixed()]),
                    vec![R],
                )
            }
            "SliderJoint" => {
                need(1)?;
                (
                    st([fixed(), fixed(), fixed()], [lin(0), fixed(), fixed()]),
                    vec![T],
                )
            }
            "UniversalJoint" => {
                need(2)?;
                (
                    st([lin(0), lin(1), fixed()], [fixed(), fixed(), fixed()]),
                    vec![R, R],
                )
            }
            "PlanarJoint" => {
                need(3)?;
                // Rotation about z first; the x/y axis order of the rotation slots is
                // irrelevant for constant zero angles.
                let JointKind::Spatial(mut s) =
                    st([fixed(), fixed(), fixed()], [lin(1), lin(2), fixed()])
                else {
                    unreachable!("st builds a spatial transform")
                };
                s.rotations[0] = TransformAxis {
                    axis: Vec3::new(0.0, 0.0, 1.0),
                    ..lin(0)
                };
                s.rotations[2] = TransformAxis {
                    axis: Vec3::new(1.0, 0.0, 0.0),
                    ..fixed()
                };
                (JointKind::Spatial(s), vec![R, T, T])
            }
            _ => self.custom_joint(rj, coords, coord_index)?,
        })
    }

    fn custom_joint(
        &self,
        rj: &RawJoint,
        coords: &[CoordId],
        coord_index: &HashMap<String, CoordId>,
    ) -> Result<(JointKind, Vec<MotionType>), ModelError> {
        let stn = self.required(rj.node, "SpatialTransform")?;
        let mut axes: Vec<TransformAxis> = Vec::with_capacity(6);
        let mut types: Vec<Option<MotionType>> = vec![None; coords.len()];
        let names = [
            "rotation1",
            "rotation2",
            "rotation3",
            "translation1",
            "translation2",
            "translation3",
        ];
        for (k, an) in names.iter().enumerate() {
            let Some(node) = elements(stn)
                .find(|e| e.tag_name().name() == "TransformAxis" && Self::name_of(*e) == *an)
            else {
                return self.err(
                    stn,
                    format!("joint `{}`: missing TransformAxis `{an}`", rj.name),
                );
            };
            let axis = self.vec3_or(node, "axis", [0.0; 3])?;
            let cnames: Vec<&str> = text_of(node, "coordinates")
                .unwrap_or("")
                .split_whitespace()
                .collect();
            let mut resolved = Vec::with_capacity(cnames.len());
            for c in &cnames {
                let id = *coord_index.get(*c).ok_or_else(|| {
                    self.invalid(node, format!("coordinate `{c}` does not exist"))
                })?;
                let Some(local) = coords.iter().position(|x| *x == id) else {
                    return self.err(node, format!("coordinate `{c}` belongs to another joint"));
                };
                resolved.push((id, local));
            }
            let fnode = elements(node)
                .find(|e| {
                    FUNCTION_TYPES.contains(&e.tag_name().name())
                        || e.tag_name().name() == MULTIVARIATE
                        || e.tag_name().name() == "function"
                })
                .ok_or_else(|| self.invalid(node, "no function"))?;
            let (coordinate, function, multivariate) = if let Some((mn, scale)) =
                self.multivariate_in(fnode)?
            {
                let polynomial =
                    self.multivariate_polynomial(mn, scale, &format!("joint `{}`, {an}", rj.name))?;
                if polynomial.dimension != resolved.len() {
                    return self.err(
                        mn,
                        format!(
                            "joint `{}`: {an}'s {MULTIVARIATE} has dimension {} but the axis \
                             names {} coordinates",
                            rj.name,
                            polynomial.dimension,
                            resolved.len()
                        ),
                    );
                }
                for (_, local) in &resolved {
                    types[*local].get_or_insert(MotionType::Coupled);
                }
                let multivariate = MultiCoordinateFunction {
                    coordinates: resolved.iter().map(|(id, _)| *id).collect(),
                    polynomial,
                };
                (None, Function::Constant(0.0), Some(multivariate))
            } else {
                if resolved.len() > 1 {
                    return self.err(
                        node,
                        format!(
                            "joint `{}`: {an} is a function of {} coordinates, which needs a \
                             {MULTIVARIATE} (OpenSim's function of several arguments), not a `{}`",
                            rj.name,
                            resolved.len(),
                            fnode.tag_name().name()
                        ),
                    );
                }
                let coordinate = resolved.first().copied();
                let function = self.function_in_or_self(fnode)?;
                // OpenSim's rule (`CustomJoint::constructCoordinates`, see `MotionType`): a
                // linear function of slope ±1 makes the axis's kind, overriding earlier axes;
                // any other function makes the coordinate Coupled unless an axis already gave
                // it a kind.
                if let Some((_, local)) = coordinate {
                    let pure =
                        matches!(function, Function::Linear { slope, .. } if slope.abs() == 1.0);
                    if pure {
                        types[local] = Some(if k < 3 {
                            MotionType::Rotational
                        } else {
                            MotionType::Translational
                        });
                    } else if types[local].is_none() {
                        types[local] = Some(MotionType::Coupled);
                    }
                }
                (coordinate, function, None)
            };
            let has_coordinate = coordinate.is_some() || multivariate.is_some();
            let n = axis.norm();
            if has_coordinate && (n.is_nan() || n <= 0.0) {
                return self.err(node, format!("joint `{}`: {an} has a zero axis", rj.name));
            }
            axes.push(TransformAxis {
                axis: if n > 0.0 {
                    axis.scale(1.0 / n)
                } else {
                    Vec3::new(1.0, 0.0, 0.0)
                },
                coordinate: coordinate.map(|(id, _)| id),
                function,
                multivariate,
            });
        }
        let mut it = axes.into_iter();
        let mut next = || it.next().expect("six axes were pushed");
        let spatial = SpatialTransform {
            rotations: [next(), next(), next()],
            translations: [next(), next(), next()],
        };
        let types = types
            .into_iter()
            .map(|t| t.unwrap_or(MotionType::Rotational))
            .collect();
        Ok((JointKind::Spatial(spatial), types))
    }

    /// A `MultivariatePolynomialFunction` element (`dimension`, `order`, `coefficients`).
    /// The `MultivariatePolynomialFunction` a transform axis's function element holds, directly,
    /// in a `<function>` wrapper or inside `MultiplierFunction`s (OpenSim's scaling wraps
    /// translation functions in one), with the product of their scales.
    fn multivariate_in<'n>(
        &self,
        f: Node<'n, 'i>,
    ) -> Result<Option<(Node<'n, 'i>, f64)>, ModelError> {
        match f.tag_name().name() {
            MULTIVARIATE => Ok(Some((f, 1.0))),
            "function" => match elements(f).next() {
                Some(inner) => self.multivariate_in(inner),
                None => Ok(None),
            },
            "MultiplierFunction" => {
                let Some(inner) = child(f, "function").and_then(|w| elements(w).next()) else {
                    return Ok(None);
                };
                let Some((node, scale)) = self.multivariate_in(inner)? else {
                    return Ok(None);
                };
                Ok(Some((node, scale * self.f64_or(f, "scale", 1.0)?)))
            }
            _ => Ok(None),
        }
    }

    /// A `MultivariatePolynomialFunction` element (`dimension`, `order`, `coefficients`), its
    /// coefficients multiplied by `scale`; `context` (joint and axis) starts every message.
    fn multivariate_polynomial(
        &self,
        f: Node,
        scale: f64,
        context: &str,
    ) -> Result<MultivariatePolynomial, ModelError> {
        let count = |name: &str| -> Result<usize, ModelError> {
            let v = self.f64_or(f, name, f64::NAN)?;
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 {
                Ok(v as usize)
            } else {
                self.err(
                    f,
                    format!("{context}: <{name}> must be a non-negative integer"),
                )
            }
        };
        let (dimension, order) = (count("dimension")?, count("order")?);
        let coefficients = self
            .numbers(self.required(f, "coefficients")?)?
            .into_iter()
            .map(|c| c * scale)
            .collect();
        MultivariatePolynomial::new(dimension, order, coefficients)
            .map_err(|e| self.invalid(f, format!("{context}: {e}")))
    }

    /// A function element, or the function inside a `<function>`/`<x_location>` wrapper.
    fn function_in_or_self(&self, node: Node) -> Result<Function, ModelError> {
        if FUNCTION_TYPES.contains(&node.tag_name().name()) {
            self.function(node)
        } else {
            self.function_in(node)
        }
    }

    /// The single function element inside a wrapper element.
    fn function_in(&self, wrapper: Node) -> Result<Function, ModelError> {
        match elements(wrapper).next() {
            Some(f) if f.tag_name().name() == "function" => self.function_in(f),
            Some(f) => self.function(f),
            None => self.err(wrapper, "no function inside"),
        }
    }

    fn function(&self, f: Node) -> Result<Function, ModelError> {
        let xy = |f: Node| -> Result<(Vec<f64>, Vec<f64>), ModelError> {
            Ok((
                self.numbers(self.required(f, "x")?)?,
                self.numbers(self.required(f, "y")?)?,
            ))
        };
        let bad = |e: model::multibody::FunctionError| self.invalid(f, e.to_string());
        Ok(match f.tag_name().name() {
            "Constant" => Function::Constant(self.f64_or(f, "value", 0.0)?),
            "LinearFunction" => {
                let c = self.fixed::<2>(self.required(f, "coefficients")?)?;
                Function::Linear {
                    slope: c[0],
                    intercept: c[1],
                }
            }
            "PolynomialFunction" => {
                Function::Polynomial(self.numbers(self.required(f, "coefficients")?)?)
            }
            "SimmSpline" => {
                let (x, y) = xy(f)?;
                Function::SimmSpline(CubicSpline::simm(x, y).map_err(bad)?)
            }
            "NaturalCubicSpline" => {
                let (x, y) = xy(f)?;
                Function::NaturalCubicSpline(CubicSpline::natural(x, y).map_err(bad)?)
            }
            "PiecewiseLinearFunction" => {
                let (x, y) = xy(f)?;
                Function::piecewise_linear(x, y).map_err(bad)?
            }
            "MultiplierFunction" => {
                let inner = self.required(f, "function")?;
                Function::Multiplier {
                    scale: self.f64_or(f, "scale", 1.0)?,
                    function: Box::new(self.function_in(inner)?),
                }
            }
            other => return self.err(f, format!("unsupported function type `{other}`")),
        })
    }
}

/// The text of `sprintsim model info`: bodies, joints, coordinates (ranges in degrees for
/// rotational ones), markers, contact geometry, muscles, actuators, constraints, unsupported
/// elements, total mass and the whole-body centre of mass at the default pose.
pub fn format_model_info(model: &Model) -> String {
    let mut s = String::new();
    let deg = 180.0 / std::f64::consts::PI;
    let _ = writeln!(s, "model `{}`", model.name);
    let g = model.gravity;
    let _ = writeln!(s, "gravity: {} {} {} m/s^2", g.x, g.y, g.z);
    let _ = writeln!(s, "total mass: {:.6} kg", model.total_mass());
    let mut data = model::multibody::Data::<f64>::new(model);
    model::multibody::forward_kinematics_position(model, &mut data, &model.default_q());
    let c = model::multibody::center_of_mass(model, &data);
    let _ = writeln!(
        s,
        "centre of mass at the default pose (ground): {:.6} {:.6} {:.6} m",
        c.x, c.y, c.z
    );
    let _ = writeln!(s, "\nbodies ({} + ground):", model.bodies.len() - 1);
    for b in model.bodies.iter().skip(1) {
        let mc = b.mass_center;
        let _ = writeln!(
            s,
            "  {:<16} mass {:>9.4} kg  com {:.4} {:.4} {:.4} m",
            b.name, b.mass, mc.x, mc.y, mc.z
        );
    }
    let _ = writeln!(s, "\njoints ({}):", model.joints.len());
    for j in &model.joints {
        let cs: Vec<&str> = j
            .coordinates
            .iter()
            .map(|c| model.coordinates[c.0].name.as_str())
            .collect();
        // The joint's own parent -> child; a reversed one is built the other way in the tree.
        let (inboard, outboard) = (
            &model.bodies[j.parent.0].name,
            &model.bodies[j.child.0].name,
        );
        let (parent, child) = if j.reversed {
            (outboard, inboard)
        } else {
            (inboard, outboard)
        };
        let mut notes = String::new();
        if j.reversed {
            let _ = write!(notes, "  reversed (mobilizes `{outboard}`)");
        }
        match &j.kind {
            JointKind::Ellipsoid { radii } => {
                let _ = write!(notes, "  radii {} {} {} m", radii.x, radii.y, radii.z);
            }
            JointKind::Spatial(st) => {
                let several = st
                    .rotations
                    .iter()
                    .chain(&st.translations)
                    .filter(|a| a.multivariate.is_some())
                    .count();
                if several > 0 {
                    let _ = write!(notes, "  {several} axis(es) of several coordinates");
                }
            }
            _ => {}
        }
        let _ = writeln!(
            s,
            "  {:<16} {:<14} {} -> {}  [{}]{notes}",
            j.name,
            j.type_name,
            parent,
            child,
            cs.join(", ")
        );
    }
    let _ = writeln!(s, "\ncoordinates ({}):", model.coordinates.len());
    for c in &model.coordinates {
        let (scale, unit, kind) = match c.motion_type {
            MotionType::Rotational => (deg, "deg", "rotational"),
            MotionType::Translational => (1.0, "m", "translational"),
            // Not an angle: OpenSim reads and writes its values as they stand.
            MotionType::Coupled => (1.0, "", "coupled"),
        };
        let mut flags = String::new();
        if c.locked {
            flags.push_str(" locked");
        }
        if c.clamped {
            flags.push_str(" clamped");
        }
        let _ = writeln!(
            s,
            "  {:<22} {:<13} range [{:.4}, {:.4}] {unit}  default {:.4} {unit}{flags}",
            c.name,
            kind,
            c.range[0] * scale,
            c.range[1] * scale,
            c.default_value * scale
        );
    }
    let _ = writeln!(s, "\nmarkers ({}):", model.markers.len());
    for m in &model.markers {
        let l = m.location;
        let _ = writeln!(
            s,
            "  {:<12} on {:<12} at {:.4} {:.4} {:.4} m",
            m.name, model.bodies[m.body.0].name, l.x, l.y, l.z
        );
    }
    let _ = writeln!(s, "\ncontact geometry ({}):", model.contact_geometry.len());
    for g in &model.contact_geometry {
        let l = g.location;
        let shape = match g.shape {
            ContactShape::Sphere { radius } => format!("sphere r={radius} m"),
            ContactShape::HalfSpace => "half-space".to_string(),
        };
        let _ = writeln!(
            s,
            "  {:<12} {:<18} on {:<10} at {:.4} {:.4} {:.4} m",
            g.name, shape, model.bodies[g.body.0].name, l.x, l.y, l.z
        );
    }
    let muscles: Vec<&MuscleSpec> = model
        .forces
        .iter()
        .filter_map(|f| {
            if let ForceElement::Muscle(m) = f {
                Some(m)
            } else {
                None
            }
        })
        .collect();
    let _ = writeln!(s, "\nmuscles ({}):", muscles.len());
    for m in &muscles {
        let _ = writeln!(
            s,
            "  {:<14} {:<30} Fmax {:>7.1} N  l_opt {:.4} m  l_ts {:.4} m  alpha {:.1} deg  {} points",
            m.name,
            m.type_name,
            m.max_isometric_force,
            m.optimal_fiber_length,
            m.tendon_slack_length,
            m.pennation_angle_at_optimal * deg,
            m.path_points.len()
        );
    }
    let others: Vec<&ForceElement> = model
        .forces
        .iter()
        .filter(|f| !matches!(f, ForceElement::Muscle(_)))
        .collect();
    let _ = writeln!(s, "\nactuators and other forces ({}):", others.len());
    for f in others {
        let detail = match f {
            ForceElement::CoordinateActuator(a) => format!(
                "on {} optimal force {} (controls {} to {})",
                model.coordinates[a.coordinate.0].name,
                a.optimal_force,
                a.min_control,
                a.max_control
            ),
            ForceElement::SmoothSphereHalfSpace(c) => format!(
                "{} on {}, stiffness {}",
                c.sphere, c.half_space, c.stiffness
            ),
            ForceElement::HuntCrossley(c) => {
                format!("[{}], stiffness {}", c.geometry.join(" "), c.stiffness)
            }
            ForceElement::Muscle(_) => String::new(),
        };
        let _ = writeln!(s, "  {:<18} {:<28} {detail}", f.name(), f.type_name());
    }
    if !model.constraints.is_empty() {
        let _ = writeln!(
            s,
            "\nconstraints ({}), not enforced by inverse dynamics (as in OpenSim's ID tool):",
            model.constraints.len()
        );
        for c in &model.constraints {
            let Constraint::CoordinateCoupler {
                name,
                dependent,
                independent,
                ..
            } = c;
            let ind: Vec<&str> = independent
                .iter()
                .map(|i| model.coordinates[i.0].name.as_str())
                .collect();
            let _ = writeln!(
                s,
                "  {name}: {} = f({})",
                model.coordinates[dependent.0].name,
                ind.join(", ")
            );
        }
    }
    let consequences = not_simulated(model);
    if !consequences.is_empty() {
        let _ = writeln!(
            s,
            "\nread but not simulated, and what follows ({}):",
            consequences.len()
        );
        for line in consequences {
            let _ = writeln!(s, "  {line}");
        }
    }
    s
}

/// One line per element kind the reader reads but sprintsim does not simulate, saying what
/// follows for inverse dynamics and the studies: each muscle type other than De Groote's (one
/// line per type), each `HuntCrossleyForce`, and each element listed in
/// [`Model::unsupported`] (by its set and type). OpenSim's inverse dynamics tool applies every
/// force `forces_to_exclude` does not name (its default names only `Muscles`), so a passive
/// force sprintsim leaves out changes the net moments wherever that force is non-zero.
pub fn not_simulated(model: &Model) -> Vec<String> {
    let mut out = Vec::new();
    let mut types: Vec<(&str, usize)> = Vec::new();
    for f in &model.forces {
        if let ForceElement::Muscle(m) = f {
            match types.iter_mut().find(|(t, _)| *t == m.type_name) {
                Some((_, n)) => *n += 1,
                None => types.push((&m.type_name, 1)),
            }
        }
    }
    for (t, n) in types {
        if t == "DeGrooteFregly2016Muscle" {
            continue;
        }
        out.push(format!(
            "{t} ({n} muscles): paths and max_isometric_force, optimal_fiber_length, \
             tendon_slack_length, pennation_angle_at_optimal, max_contraction_velocity are used; \
             muscle-driven studies simulate them as De Groote 2016 muscles (their curves, the \
             study's tendon stiffness and activation time constants), not with {t}'s own; \
             inverse dynamics never applies muscles"
        ));
    }
    for f in &model.forces {
        if let ForceElement::HuntCrossley(c) = f {
            out.push(format!(
                "HuntCrossleyForce `{}` on [{}]: not simulated; studies put the papers' smooth \
                 sphere-plane contact (SmoothSphereHalfSpaceForce, their own parameters) on the \
                 ContactSpheres they list, never this force's stiffness and dissipation; inverse \
                 dynamics leaves it out (OpenSim's ID tool applies it unless `forces_to_exclude` \
                 names it or `All`); the Moco 2D example refuses it",
                c.name,
                c.geometry.join(" ")
            ));
        }
    }
    for u in &model.unsupported {
        let what = if u.detail.is_empty() {
            format!("{} `{}`", u.type_name, u.name)
        } else {
            format!("{} `{}` {}", u.type_name, u.name, u.detail)
        };
        let consequence = if u.set.starts_with("WrapObjectSet") {
            "not modelled; a muscle path that wraps over it is an error, or is left out with \
             `--skip-unsupported`"
                .to_string()
        } else if u.set == "ContactGeometrySet" {
            "not modelled; no contact force can use it".to_string()
        } else if u.set == "ConstraintSet" {
            "not enforced; inverse kinematics and simulations move the coordinates it would \
             constrain freely (inverse dynamics ignores constraints, as OpenSim's tool does)"
                .to_string()
        } else if u.set == "ProbeSet" {
            "not evaluated; probes only report, no result changes".to_string()
        } else if u.set == "ControllerSet" {
            "not run; its controls are not applied (studies solve for their own)".to_string()
        } else if u.type_name.ends_with("Actuator") {
            "not available; studies cannot control it (inverse dynamics never applies \
             actuators, as OpenSim's tool with `Actuators` excluded)"
                .to_string()
        } else {
            let effect = match u.type_name.as_str() {
                "CoordinateLimitForce" => {
                    "its limit torque (stiffness and damping past the limits)"
                }
                "ExpressionBasedCoordinateForce" | "SpringGeneralizedForce" => {
                    "its generalized force"
                }
                "Ligament" | "Blankevoort1991Ligament" | "PathSpring" => {
                    "its passive tension along its path"
                }
                "BushingForce" | "ExpressionBasedBushingForce" | "FunctionBasedBushingForce" => {
                    "its force and torque between the two frames"
                }
                _ => "its force",
            };
            format!(
                "not applied; {effect} is missing from inverse dynamics and simulations, while \
                 OpenSim's ID tool applies it unless `forces_to_exclude` names it or `All`, so \
                 net moments differ wherever it acts"
            )
        };
        out.push(format!("{what}: {consequence}"));
    }
    out
}
