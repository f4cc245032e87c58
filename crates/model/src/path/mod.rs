//! Muscle–tendon paths from the model's path data: `PathPoint`, `ConditionalPathPoint` (active
//! while its coordinate is inside its range widened by 1e-5, as OpenSim's `isActive`) and
//! `MovingPathPoint` (location components as
//! functions of coordinates) → muscle–tendon length l, lengthening speed l̇ and moment arms
//! r_c = −∂l/∂q_c, exact via dual numbers.
//!
//! The length is the polyline through the active points, each expressed in ground by forward
//! kinematics, with the segments that meet a wrap object (`WrapCylinder`, `WrapSphere`,
//! `WrapEllipsoid`, `WrapTorus`, [`wrap`]) replaced by tangent lines and the arc on the object,
//! chosen as OpenSim's `GeometryPath::applyWrapObjects` does: within each `PathWrap`'s `range`
//! the first segment that crosses the object, else the wrap that lengthens the path least;
//! with several wraps up to 8 passes until the length changes by less than 0.5 mm. A wrap
//! object of a kind the reader does not model is rejected with an error naming the muscle, or,
//! when the caller asks ([`PathOptions::skip_unsupported`]), listed in
//! [`MusclePaths::unsupported`] and left out. The sprint model of the 2022 paper has no wrap
//! objects.
//!
//! Moment arms are −∂l/∂q of this length by dual numbers, exact on each smooth piece of the
//! wrapped path. They equal OpenSim's `computeMomentArm` (tension-1 generalized forces with the
//! tangent points frozen on the wrap body) when the wrapped path is a geodesic (sphere, planar
//! cylinder wraps) and no constraint couples coordinates (with `CoordinateCouplerConstraint`s,
//! [`coupling::coupled_moment_arm`] turns them into OpenSim's); for OpenSim's approximate
//! ellipsoid and helical-cylinder paths they are the derivative of OpenSim's own length instead
//! (see `tests/wrap.rs` for the measured differences). Speeds assume u = q̇.

pub mod coupling;
pub mod polynomial;
pub mod wrap;

use crate::multibody::{
    forward_kinematics_position, station_position, station_velocity, BodyId, CoordId, Data,
    ExternalWrench, ForceElement, Model, PathPoint, WrapShape,
};
use spatial::{Dual, Mat3, Scalar, Transform, Vec3};
use std::io::Write;
use wrap::{Quadrant, WrapAction, WrapContact, WrapMethod};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("muscle `{muscle}`: path point `{point}` references body #{body}, which the model does not have")]
    MissingBody {
        muscle: String,
        point: String,
        body: usize,
    },
    #[error("muscle `{muscle}`: path point `{point}` references coordinate #{coordinate}, which the model does not have")]
    MissingCoordinate {
        muscle: String,
        point: String,
        coordinate: usize,
    },
    #[error("muscle `{muscle}`: wrap object `{wrap}` is not in the model")]
    MissingWrapObject { muscle: String, wrap: String },
    #[error("muscle `{muscle}`: wrapping over `{wrap}` ({kind}) is not supported; pass --skip-unsupported to leave the muscle out")]
    UnsupportedWrap {
        muscle: String,
        wrap: String,
        kind: String,
    },
    #[error("muscle `{muscle}`: wrap `{wrap}`: {what}")]
    BadWrap {
        muscle: String,
        wrap: String,
        what: String,
    },
    #[error("muscle `{muscle}`: a path needs at least 2 points, it has {points}")]
    TooFewPoints { muscle: String, points: usize },
    #[error("no muscle named `{0}` in the model")]
    UnknownMuscle(String),
    #[error("constraint `{constraint}`: {what}")]
    Coupler { constraint: String, what: String },
}

/// Options of [`MusclePaths::new`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathOptions {
    /// List muscles whose paths cannot be modelled in [`MusclePaths::unsupported`] instead of
    /// failing (`--skip-unsupported`).
    pub skip_unsupported: bool,
}

/// A muscle left out, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct UnsupportedPath {
    pub muscle: String,
    pub reason: PathError,
}

/// One muscle's path, checked against the model.
#[derive(Clone, Debug, PartialEq)]
pub struct MusclePath {
    /// OpenSim name (`glut_med1_r`).
    pub name: String,
    pub points: Vec<PathPoint>,
    /// The path's `PathWrap`s in file order.
    pub wraps: Vec<PathWrapSpec>,
    /// The coordinates the length can depend on (sorted): those of the joints between the
    /// path's and its wrap objects' bodies, and those driving conditional or moving points.
    pub coordinates: Vec<CoordId>,
}

/// A `PathWrap` resolved against the model's wrap objects.
#[derive(Clone, Debug, PartialEq)]
pub struct PathWrapSpec {
    /// The wrap object's name.
    pub wrap_object: String,
    /// The body the wrap object is fixed on.
    pub body: BodyId,
    /// The wrap object's frame in its body (`translation`, `xyz_body_rotation`).
    pub body_from_wrap: Transform<f64>,
    pub shape: WrapShape,
    pub quadrant: Quadrant,
    pub method: WrapMethod,
    /// `range` as in the file: 1-based first and last path points the wrap may act between,
    /// values below 1 meaning the path's first / last point.
    pub range: [i32; 2],
    /// The object's `active` flag; inactive objects are skipped as in OpenSim.
    pub active: bool,
}

/// The checked paths of a model's muscles.
#[derive(Clone, Debug, PartialEq)]
pub struct MusclePaths {
    pub paths: Vec<MusclePath>,
    pub unsupported: Vec<UnsupportedPath>,
}

fn point_name(p: &PathPoint) -> &str {
    match p {
        PathPoint::Fixed { name, .. }
        | PathPoint::Conditional { name, .. }
        | PathPoint::Moving { name, .. } => name,
    }
}

fn point_body(p: &PathPoint) -> BodyId {
    match p {
        PathPoint::Fixed { body, .. }
        | PathPoint::Conditional { body, .. }
        | PathPoint::Moving { body, .. } => *body,
    }
}

fn point_coordinates(p: &PathPoint) -> Vec<CoordId> {
    match p {
        PathPoint::Fixed { .. } => vec![],
        PathPoint::Conditional { coordinate, .. } => vec![*coordinate],
        PathPoint::Moving { x, y, z, .. } => [x, y, z]
            .iter()
            .filter_map(|f| f.as_ref().map(|(c, _)| *c))
            .collect(),
    }
}

/// The joints from `body` up to ground.
fn chain(model: &Model, mut body: BodyId) -> Vec<usize> {
    let mut joints = Vec::new();
    while let Some(j) = model.bodies[body.0].joint {
        joints.push(j.0);
        body = model.joints[j.0].parent;
    }
    joints
}

impl MusclePaths {
    /// Check the paths of the model's muscles (all, or the `selection` in its order).
    pub fn new(
        model: &Model,
        selection: Option<&[String]>,
        options: &PathOptions,
    ) -> Result<Self, PathError> {
        let specs: Vec<_> = model
            .forces
            .iter()
            .filter_map(|f| match f {
                ForceElement::Muscle(m) => Some(m),
                _ => None,
            })
            .collect();
        let chosen: Vec<_> = match selection {
            None => specs,
            Some(names) => names
                .iter()
                .map(|n| {
                    specs
                        .iter()
                        .find(|m| &m.name == n)
                        .copied()
                        .ok_or_else(|| PathError::UnknownMuscle(n.clone()))
                })
                .collect::<Result<_, _>>()?,
        };
        let mut out = Self {
            paths: Vec::with_capacity(chosen.len()),
            unsupported: Vec::new(),
        };
        for spec in chosen {
            match Self::check(model, spec) {
                Ok(p) => out.paths.push(p),
                Err(e @ PathError::UnsupportedWrap { .. }) if options.skip_unsupported => {
                    out.unsupported.push(UnsupportedPath {
                        muscle: spec.name.clone(),
                        reason: e,
                    })
                }
                Err(e) => return Err(e),
            }
        }
        Ok(out)
    }

    fn check(model: &Model, spec: &crate::multibody::MuscleSpec) -> Result<MusclePath, PathError> {
        let muscle = &spec.name;
        if spec.path_points.len() < 2 {
            return Err(PathError::TooFewPoints {
                muscle: muscle.clone(),
                points: spec.path_points.len(),
            });
        }
        let mut coordinates = Vec::new();
        for p in &spec.path_points {
            let body = point_body(p);
            if body.0 >= model.bodies.len() {
                return Err(PathError::MissingBody {
                    muscle: muscle.clone(),
                    point: point_name(p).to_string(),
                    body: body.0,
                });
            }
            for c in point_coordinates(p) {
                if c.0 >= model.coordinates.len() {
                    return Err(PathError::MissingCoordinate {
                        muscle: muscle.clone(),
                        point: point_name(p).to_string(),
                        coordinate: c.0,
                    });
                }
                coordinates.push(c);
            }
        }
        let mut wraps = Vec::with_capacity(spec.path_wraps.len());
        for w in &spec.path_wraps {
            let Some(obj) = model.wrap_objects.iter().find(|o| o.name == w.wrap_object) else {
                // The reader lists wrap objects of kinds it does not model as unsupported.
                return Err(
                    match model.unsupported.iter().find(|u| u.name == w.wrap_object) {
                        Some(u) => PathError::UnsupportedWrap {
                            muscle: muscle.clone(),
                            wrap: u.name.clone(),
                            kind: u.type_name.clone(),
                        },
                        None => PathError::MissingWrapObject {
                            muscle: muscle.clone(),
                            wrap: w.wrap_object.clone(),
                        },
                    },
                );
            };
            if obj.body.0 >= model.bodies.len() {
                return Err(PathError::BadWrap {
                    muscle: muscle.clone(),
                    wrap: obj.name.clone(),
                    what: format!("its body #{} is not in the model", obj.body.0),
                });
            }
            let (quadrant, method) =
                wrap::check_settings(muscle, &obj.name, &obj.quadrant, &w.method, &obj.shape)?;
            let points = spec.path_points.len() as i32;
            if w.range.iter().any(|&r| r > points) {
                return Err(PathError::BadWrap {
                    muscle: muscle.clone(),
                    wrap: obj.name.clone(),
                    what: format!(
                        "range [{}, {}] goes past the path's {points} points",
                        w.range[0], w.range[1]
                    ),
                });
            }
            let r = obj.xyz_body_rotation;
            wraps.push(PathWrapSpec {
                wrap_object: obj.name.clone(),
                body: obj.body,
                body_from_wrap: Transform::new(
                    Mat3::from_body_fixed_xyz(r.x, r.y, r.z),
                    obj.translation,
                ),
                shape: obj.shape.clone(),
                quadrant,
                method,
                range: w.range,
                active: obj.active,
            });
        }
        // Joints between any two of the bodies of the path and its active wrap objects: the
        // union of their ground chains minus the joints common to all chains.
        let chains: Vec<Vec<usize>> = spec
            .path_points
            .iter()
            .map(point_body)
            .chain(wraps.iter().filter(|w| w.active).map(|w| w.body))
            .map(|b| chain(model, b))
            .collect();
        let mut joints: Vec<usize> = chains.iter().flatten().copied().collect();
        joints.sort_unstable();
        joints.dedup();
        joints.retain(|j| !chains.iter().all(|c| c.contains(j)));
        for j in joints {
            coordinates.extend(
                model
                    .coordinates
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| c.joint.0 == j)
                    .map(|(i, _)| CoordId(i)),
            );
        }
        coordinates.sort_unstable();
        coordinates.dedup();
        Ok(MusclePath {
            name: muscle.clone(),
            points: spec.path_points.clone(),
            wraps,
            coordinates,
        })
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.paths.iter().position(|p| p.name == name)
    }
}

/// OpenSim's `ConditionalPathPoint::isActive` widens the range by 1e-5 on both sides.
pub const CONDITIONAL_RANGE_TOLERANCE: f64 = 1e-5;

/// Whether a path point is in the current path (`isActive`: conditional points inside their
/// widened range).
#[inline]
fn point_is_active<T: Scalar>(p: &PathPoint, q: &[T]) -> bool {
    match p {
        PathPoint::Conditional {
            coordinate, range, ..
        } => {
            let v = q[coordinate.0].re();
            v >= range[0] - CONDITIONAL_RANGE_TOLERANCE
                && v <= range[1] + CONDITIONAL_RANGE_TOLERANCE
        }
        _ => true,
    }
}

/// Location of a path point in its body, `None` when a conditional point is inactive.
#[inline]
fn point_location<T: Scalar>(p: &PathPoint, q: &[T]) -> Option<(BodyId, Vec3<T>)> {
    match p {
        PathPoint::Fixed { body, location, .. } => Some((*body, Vec3::from_f64(*location))),
        PathPoint::Conditional { body, location, .. } => {
            point_is_active(p, q).then(|| (*body, Vec3::from_f64(*location)))
        }
        PathPoint::Moving {
            body,
            location,
            x,
            y,
            z,
            ..
        } => {
            let comp = |f: &Option<(CoordId, crate::multibody::Function)>, default: f64| match f {
                Some((c, func)) => func.eval(q[c.0]).0,
                None => T::from_f64(default),
            };
            Some((
                *body,
                Vec3::new(
                    comp(x, location.x),
                    comp(y, location.y),
                    comp(z, location.z),
                ),
            ))
        }
    }
}

/// Muscle–tendon length (m) after [`forward_kinematics_position`] has filled `data` for the
/// same `q`: the polyline through the active points, wrapped over the path's wrap objects.
/// Allocates a scratch for wrapped paths; [`path_length`] reuses one.
#[inline]
pub fn muscle_tendon_length<T: Scalar>(path: &MusclePath, data: &Data<T>, q: &[T]) -> T {
    if path.wraps.is_empty() {
        polyline_length(path, data, q)
    } else {
        path_length(path, data, q, &mut PathScratch::default())
    }
}

/// The length of a path without wrap objects: the polyline through its active points.
#[inline]
fn polyline_length<T: Scalar>(path: &MusclePath, data: &Data<T>, q: &[T]) -> T {
    let mut length = T::zero();
    let mut previous: Option<Vec3<T>> = None;
    for p in &path.points {
        if let Some((body, loc)) = point_location(p, q) {
            let here = station_position(data, body, &loc);
            if let Some(prev) = previous {
                length += (here - prev).norm();
            }
            previous = Some(here);
        }
    }
    length
}

/// One active point of a path without wrap objects, in ground: its body, position and
/// velocity (a moving point's sliding on its body included).
#[derive(Clone, Copy, Debug)]
pub struct ActivePathPoint<T> {
    pub body: BodyId,
    pub position: Vec3<T>,
    pub velocity: Vec3<T>,
}

/// The active points of `points` (conditional ones inside their widened range, as
/// [`muscle_tendon_length`]) into `out`, after a forward-kinematics pass of `data` at (q, q̇),
/// and the polyline's length and lengthening speed (m, m/s). Paths with wrap objects are not
/// polylines; use [`path_length`] for them.
pub fn active_path_points<T: Scalar>(
    points: &[PathPoint],
    data: &Data<T>,
    q: &[T],
    qdot: &[T],
    out: &mut Vec<ActivePathPoint<T>>,
) -> (T, T) {
    out.clear();
    for p in points {
        let Some((body, location)) = point_location(p, q) else {
            continue;
        };
        let mut velocity = station_velocity(data, body, &location);
        if let PathPoint::Moving { x, y, z, .. } = p {
            let rate = |f: &Option<(CoordId, crate::multibody::Function)>| match f {
                Some((c, func)) => func.eval(q[c.0]).1 * qdot[c.0],
                None => T::zero(),
            };
            let sliding = Vec3::new(rate(x), rate(y), rate(z));
            velocity += data.world_from_body[body.0].apply_vector(&sliding);
        }
        out.push(ActivePathPoint {
            body,
            position: station_position(data, body, &location),
            velocity,
        });
    }
    let mut length = T::zero();
    let mut speed = T::zero();
    for w in out.windows(2) {
        let d = w[1].position - w[0].position;
        let l = d.norm();
        length += l;
        speed += d.dot(&(w[1].velocity - w[0].velocity)) / l;
    }
    (length, speed)
}

/// The loads of a tension `tension` (N, pulling the points together) along the polyline of
/// [`active_path_points`] (OpenSim's `GeometryPath::addInEquivalentForces`): a point force on
/// each body at each end of every segment, appended to `ext`, and, for each moving point, the
/// part of −tension ∂l/∂q that the point forces miss because the point slides on its body,
/// added to the generalised forces `tau`.
pub fn add_path_tension<T: Scalar>(
    points: &[PathPoint],
    active: &[ActivePathPoint<T>],
    data: &Data<T>,
    q: &[T],
    tension: T,
    ext: &mut Vec<ExternalWrench<T>>,
    tau: &mut [T],
) {
    for w in active.windows(2) {
        let direction = (w[1].position - w[0].position).normalize();
        ext.push(ExternalWrench {
            body: w[0].body,
            force_in_world: direction.scale(tension),
            point_in_world: w[0].position,
            torque_in_world: Vec3::zero(),
        });
        ext.push(ExternalWrench {
            body: w[1].body,
            force_in_world: direction.scale(-tension),
            point_in_world: w[1].position,
            torque_in_world: Vec3::zero(),
        });
    }
    let mut k = 0;
    for p in points {
        if !point_is_active(p, q) {
            continue;
        }
        if let PathPoint::Moving { body, x, y, z, .. } = p {
            let mut dl_dp = Vec3::zero();
            if k > 0 {
                dl_dp += (active[k].position - active[k - 1].position).normalize();
            }
            if k + 1 < active.len() {
                dl_dp -= (active[k + 1].position - active[k].position).normalize();
            }
            let rotation = &data.world_from_body[body.0].rotation;
            for (axis, f) in [x, y, z].into_iter().enumerate() {
                if let Some((c, func)) = f {
                    let slope = func.eval(q[c.0]).1;
                    let column = Vec3::new(
                        rotation.m[0][axis],
                        rotation.m[1][axis],
                        rotation.m[2][axis],
                    );
                    tau[c.0] -= tension * dl_dp.dot(&column) * slope;
                }
            }
        }
        k += 1;
    }
}

/// Which point of the current path a node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum NodeKind {
    /// `path.points[i]`.
    Point(usize),
    /// The first or second tangent point of `path.wraps[wrap]`.
    Wrap { wrap: usize, second: bool },
}

/// A point of the current path, in ground.
#[derive(Clone, Copy, Debug)]
struct Node<T> {
    kind: NodeKind,
    position: Vec3<T>,
    /// On a second tangent point: the length over the object from the first.
    wrap_length: T,
}

/// Scratch of [`path_length`] (OpenSim's `current_path`), reused between calls.
#[derive(Clone, Debug, Default)]
pub struct PathScratch<T> {
    nodes: Vec<Node<T>>,
    order: Vec<usize>,
    result: Vec<WrapAction>,
}

/// Length of the current path (`calcPathLength`): a segment between the two tangent points of
/// one wrap counts its length over the object.
fn current_length<T: Scalar>(nodes: &[Node<T>]) -> T {
    let mut length = T::zero();
    for w in nodes.windows(2) {
        match (w[0].kind, w[1].kind) {
            (
                NodeKind::Wrap { wrap: a, .. },
                NodeKind::Wrap {
                    wrap: b,
                    second: true,
                },
            ) if a == b => length += w[1].wrap_length,
            _ => length += (w[1].position - w[0].position).norm(),
        }
    }
    length
}

fn remove_wrap_points<T>(nodes: &mut Vec<Node<T>>, wrap: usize) {
    if let Some(j) = nodes.iter().position(|n| {
        n.kind
            == NodeKind::Wrap {
                wrap,
                second: false,
            }
    }) {
        nodes.drain(j..j + 2);
    }
}

/// Muscle–tendon length (m) as [`muscle_tendon_length`], with a reusable scratch.
pub fn path_length<T: Scalar>(
    path: &MusclePath,
    data: &Data<T>,
    q: &[T],
    scratch: &mut PathScratch<T>,
) -> T {
    if path.wraps.is_empty() {
        return polyline_length(path, data, q);
    }
    scratch.nodes.clear();
    for (i, p) in path.points.iter().enumerate() {
        if let Some((body, loc)) = point_location(p, q) {
            scratch.nodes.push(Node {
                kind: NodeKind::Point(i),
                position: station_position(data, body, &loc),
                wrap_length: T::zero(),
            });
        }
    }
    apply_wraps(path, data, q, scratch);
    current_length(&scratch.nodes)
}

/// OpenSim's `GeometryPath::applyWrapObjects` on the current path in `scratch`.
fn apply_wraps<T: Scalar>(
    path: &MusclePath,
    data: &Data<T>,
    q: &[T],
    scratch: &mut PathScratch<T>,
) {
    let n = path.wraps.len();
    let points = path.points.len();
    let several = n > 1;
    scratch.order.clear();
    scratch.order.extend(0..n);
    scratch.result.clear();
    scratch.result.resize(n, WrapAction::NoWrap);
    let max_iterations = if n < 2 { 1 } else { 8 };
    let mut last_length = f64::INFINITY;
    for kk in 0..max_iterations {
        for i in 0..n {
            scratch.result[i] = WrapAction::NoWrap;
            let w = scratch.order[i];
            let spec = &path.wraps[w];
            remove_wrap_points(&mut scratch.nodes, w);
            if !spec.active {
                continue;
            }
            let first = if spec.range[0] < 1 {
                0
            } else {
                spec.range[0] as usize - 1
            };
            let last = if spec.range[1] < 1 {
                points - 1
            } else {
                spec.range[1] as usize - 1
            };
            let active = |j: &usize| point_is_active(&path.points[*j], q);
            let (Some(jfwd), Some(jrev)) = (
                (first..=last).find(active),
                (first..=last).rev().find(active),
            ) else {
                return;
            };
            let nodes = &scratch.nodes;
            let (Some(start), Some(end)) = (
                nodes.iter().position(|nd| nd.kind == NodeKind::Point(jfwd)),
                nodes.iter().position(|nd| nd.kind == NodeKind::Point(jrev)),
            ) else {
                return;
            };
            let world_from_wrap =
                data.world_from_body[spec.body.0].compose_f64(&spec.body_from_wrap);
            let mut best: Option<(usize, WrapContact<T>)> = None;
            let mut min_change = f64::INFINITY;
            for pt1 in start..end {
                let (a, b) = (nodes[pt1], nodes[pt1 + 1]);
                if let (NodeKind::Wrap { wrap: wa, .. }, NodeKind::Wrap { wrap: wb, .. }) =
                    (a.kind, b.kind)
                {
                    if wa == wb {
                        continue;
                    }
                }
                let (action, contact) = wrap::wrap_line(
                    &spec.shape,
                    spec.quadrant,
                    spec.method,
                    several,
                    world_from_wrap.inverse_apply_point(&a.position),
                    world_from_wrap.inverse_apply_point(&b.position),
                );
                scratch.result[i] = action;
                let Some(c) = contact else { continue };
                let c = WrapContact {
                    r1: world_from_wrap.apply_point(&c.r1),
                    r2: world_from_wrap.apply_point(&c.r2),
                    length: c.length,
                };
                match action {
                    WrapAction::Mandatory => {
                        best = Some((pt1 + 1, c));
                        break;
                    }
                    WrapAction::Wrapped => {
                        let change =
                            ((a.position - c.r1).norm() + c.length + (c.r2 - b.position).norm()
                                - (b.position - a.position).norm())
                            .re();
                        if change < min_change {
                            best = Some((pt1 + 1, c));
                            min_change = change;
                        }
                    }
                    _ => {}
                }
            }
            if let Some((at, c)) = best {
                let node = |second, position, wrap_length| Node {
                    kind: NodeKind::Wrap { wrap: w, second },
                    position,
                    wrap_length,
                };
                scratch.nodes.insert(at, node(false, c.r1, T::zero()));
                scratch.nodes.insert(at + 1, node(true, c.r2, c.length));
            }
        }
        let length = current_length(&scratch.nodes).re();
        if (length - last_length).abs() < WRAP_LENGTH_TOLERANCE {
            break;
        }
        last_length = length;
        if kk == 0
            && n > 1
            && scratch.result[0] == WrapAction::NoWrap
            && scratch.result[1] == WrapAction::InsideRadius
        {
            // The second object rejected a point inside it: try the first two the other way.
            scratch.order.swap(0, 1);
            remove_wrap_points(&mut scratch.nodes, 0);
        }
    }
}

/// Convergence of OpenSim's passes over several wrap objects (m).
const WRAP_LENGTH_TOLERANCE: f64 = 0.0005;

/// Dual width of [`path_geometry`]: coordinates are seeded 8 at a time.
pub const PATH_DUAL_WIDTH: usize = 8;

/// Workspace of [`path_geometry`] (no allocation per call).
#[derive(Clone, Debug)]
pub struct PathWorkspace {
    data: Data<Dual<PATH_DUAL_WIDTH>>,
    q: Vec<Dual<PATH_DUAL_WIDTH>>,
    scratch: PathScratch<Dual<PATH_DUAL_WIDTH>>,
    /// The coordinates any path spans, in chunks of [`PATH_DUAL_WIDTH`].
    chunks: Vec<Vec<CoordId>>,
    /// For each chunk, the paths that span one of its coordinates.
    chunk_paths: Vec<Vec<usize>>,
}

impl PathWorkspace {
    pub fn new(model: &Model, paths: &MusclePaths) -> Self {
        let mut all: Vec<CoordId> = paths
            .paths
            .iter()
            .flat_map(|p| p.coordinates.iter().copied())
            .collect();
        all.sort_unstable();
        all.dedup();
        let chunks: Vec<Vec<CoordId>> = all.chunks(PATH_DUAL_WIDTH).map(|c| c.to_vec()).collect();
        let chunk_paths = chunks
            .iter()
            .map(|chunk| {
                (0..paths.paths.len())
                    .filter(|&m| paths.paths[m].coordinates.iter().any(|c| chunk.contains(c)))
                    .collect()
            })
            .collect();
        Self {
            data: Data::new(model),
            q: vec![Dual::constant(0.0); model.nq()],
            scratch: PathScratch::default(),
            chunks,
            chunk_paths,
        }
    }
}

/// Lengths, lengthening speeds and moment arms of every path at one state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathGeometry {
    /// l (m), one per path.
    pub length: Vec<f64>,
    /// l̇ = Σ_c ∂l/∂q_c q̇_c (m/s, lengthening positive).
    pub speed: Vec<f64>,
    /// r = −∂l/∂q_c (m or dimensionless for translations), `moment_arm[m][k]` for
    /// `paths[m].coordinates[k]`.
    pub moment_arm: Vec<Vec<f64>>,
}

impl PathGeometry {
    pub fn new(paths: &MusclePaths) -> Self {
        Self {
            length: vec![0.0; paths.paths.len()],
            speed: vec![0.0; paths.paths.len()],
            moment_arm: paths
                .paths
                .iter()
                .map(|p| vec![0.0; p.coordinates.len()])
                .collect(),
        }
    }
}

/// Fill `out` at coordinates `q` and speeds `qdot` (dim `nq`): one forward-kinematics pass per
/// chunk of [`PATH_DUAL_WIDTH`] spanned coordinates, derivatives exact.
pub fn path_geometry(
    model: &Model,
    paths: &MusclePaths,
    ws: &mut PathWorkspace,
    q: &[f64],
    qdot: &[f64],
    out: &mut PathGeometry,
) {
    assert!(
        q.len() == model.nq() && qdot.len() == model.nq(),
        "q and qdot must have length nq"
    );
    for s in out.speed.iter_mut() {
        *s = 0.0;
    }
    if ws.chunks.is_empty() {
        forward_kinematics_position(model, &mut ws.data, &ws.q);
    }
    for (ci, chunk) in ws.chunks.iter().enumerate() {
        for (i, qi) in ws.q.iter_mut().enumerate() {
            *qi = Dual::constant(q[i]);
        }
        for (k, c) in chunk.iter().enumerate() {
            ws.q[c.0] = Dual::variable(q[c.0], k);
        }
        forward_kinematics_position(model, &mut ws.data, &ws.q);
        for &m in &ws.chunk_paths[ci] {
            let path = &paths.paths[m];
            let l = path_length(path, &ws.data, &ws.q, &mut ws.scratch);
            out.length[m] = l.re;
            for (j, c) in path.coordinates.iter().enumerate() {
                if let Some(k) = chunk.iter().position(|x| x == c) {
                    out.moment_arm[m][j] = -l.eps[k];
                    out.speed[m] += l.eps[k] * qdot[c.0];
                }
            }
        }
    }
    // Paths spanning no coordinate (both ends on one body) still need their length.
    for (m, path) in paths.paths.iter().enumerate() {
        if path.coordinates.is_empty() {
            let qd: Vec<Dual<PATH_DUAL_WIDTH>> = q.iter().map(|&v| Dual::constant(v)).collect();
            forward_kinematics_position(model, &mut ws.data, &qd);
            out.length[m] = muscle_tendon_length(path, &ws.data, &qd).re;
        }
    }
}

/// Muscle names and spanned coordinates, in [`PathGeometry`]'s order.
pub type GeometryLayout = Vec<(String, Vec<CoordId>)>;

impl MusclePaths {
    pub fn layout(&self) -> GeometryLayout {
        self.paths
            .iter()
            .map(|p| (p.name.clone(), p.coordinates.clone()))
            .collect()
    }
}

impl polynomial::PolynomialSet {
    pub fn layout(&self) -> GeometryLayout {
        self.muscles
            .iter()
            .map(|p| (p.muscle.clone(), p.coordinate_ids().to_vec()))
            .collect()
    }
}

/// The header of `sprintsim muscles geometry`: `time`, then per muscle `<muscle>_length` and
/// `<muscle>_moment_arm_<coordinate>` for each coordinate it spans.
pub fn geometry_csv_header(model: &Model, layout: &GeometryLayout) -> Vec<String> {
    let mut h = vec!["time".to_string()];
    for (name, coordinates) in layout {
        h.push(format!("{name}_length"));
        for c in coordinates {
            h.push(format!("{name}_moment_arm_{}", model.coordinates[c.0].name));
        }
    }
    h
}

/// Write one CSV row per frame (columns of [`geometry_csv_header`]), for exact paths
/// (`paths.layout()`) or polynomials (`set.layout()`).
pub fn write_geometry_csv<W: Write>(
    model: &Model,
    layout: &GeometryLayout,
    frames: &[(f64, PathGeometry)],
    mut out: W,
) -> std::io::Result<()> {
    writeln!(out, "{}", geometry_csv_header(model, layout).join(","))?;
    for (t, g) in frames {
        write!(out, "{t}")?;
        for m in 0..layout.len() {
            write!(out, ",{:e}", g.length[m])?;
            for r in &g.moment_arm[m] {
                write!(out, ",{r:e}")?;
            }
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Geometry at every frame of a trajectory (`q[i]`, `qdot[i]` of dim `nq`).
pub fn geometry_over_frames(
    model: &Model,
    paths: &MusclePaths,
    q: &[Vec<f64>],
    qdot: &[Vec<f64>],
) -> Vec<PathGeometry> {
    let mut ws = PathWorkspace::new(model, paths);
    q.iter()
        .zip(qdot)
        .map(|(qi, ui)| {
            let mut g = PathGeometry::new(paths);
            path_geometry(model, paths, &mut ws, qi, ui, &mut g);
            g
        })
        .collect()
}

/// Time one exact evaluation of all paths (lengths, speeds, moment arms) at the model's default
/// pose: returns seconds per call averaged over `calls` (for `sprintsim bench`).
pub fn bench_path_geometry(model: &Model, paths: &MusclePaths, calls: usize) -> f64 {
    bench_path_geometry_at(model, paths, &model.default_q(), calls)
}

/// [`bench_path_geometry`] at the pose `q` (dim `nq`), e.g. one where paths wrap.
pub fn bench_path_geometry_at(model: &Model, paths: &MusclePaths, q: &[f64], calls: usize) -> f64 {
    let mut ws = PathWorkspace::new(model, paths);
    let mut g = PathGeometry::new(paths);
    let qdot = vec![0.1; model.nq()];
    let calls = calls.max(1);
    let start = std::time::Instant::now();
    for _ in 0..calls {
        path_geometry(model, paths, &mut ws, q, &qdot, &mut g);
    }
    std::hint::black_box(&g);
    start.elapsed().as_secs_f64() / calls as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multibody::{test_models, MuscleSpec, PathWrap, WrapObject, WrapShape};

    fn muscle(name: &str, points: Vec<PathPoint>) -> ForceElement {
        ForceElement::Muscle(MuscleSpec {
            name: name.into(),
            type_name: "Thelen2003Muscle".into(),
            max_isometric_force: 1000.0,
            optimal_fiber_length: 0.1,
            tendon_slack_length: 0.2,
            pennation_angle_at_optimal: 0.0,
            max_contraction_velocity: 10.0,
            path_points: points,
            path_wraps: vec![],
            applies_force: true,
        })
    }

    fn fixed(name: &str, body: usize, x: f64, y: f64, z: f64) -> PathPoint {
        PathPoint::Fixed {
            name: name.into(),
            body: BodyId(body),
            location: Vec3::new(x, y, z),
        }
    }

    fn model_with_muscles() -> Model {
        let mut m = test_models::mixed_tree();
        let femur = m.body_id("femur").unwrap().0;
        let tibia = m.body_id("tibia").unwrap().0;
        let pelvis = m.body_id("pelvis").unwrap().0;
        let knee = m
            .coordinates
            .iter()
            .position(|c| m.joints[c.joint.0].child.0 == tibia)
            .unwrap();
        m.forces.push(muscle(
            "vas_r",
            vec![
                fixed("o", femur, 0.03, -0.2, 0.01),
                PathPoint::Conditional {
                    name: "via".into(),
                    body: BodyId(femur),
                    location: Vec3::new(0.04, -0.38, 0.0),
                    coordinate: CoordId(knee),
                    range: [-2.0, -0.5],
                },
                PathPoint::Moving {
                    name: "ins".into(),
                    body: BodyId(tibia),
                    location: Vec3::new(0.05, 0.02, 0.0),
                    x: Some((
                        CoordId(knee),
                        crate::multibody::Function::Polynomial(vec![0.01, 0.02, 0.05]),
                    )),
                    y: None,
                    z: None,
                },
            ],
        ));
        m.forces.push(muscle(
            "bifem_r",
            vec![
                fixed("o", pelvis, -0.1, -0.05, 0.07),
                fixed("i", tibia, -0.03, -0.05, 0.02),
            ],
        ));
        m
    }

    /// Moment arms by duals equal −(l(q + h) − l(q − h))/2h (h = 1e-6, tolerance 1e-7 m) and the
    /// speed equals the directional finite difference along q̇; the spanned coordinates are the
    /// hip (ball) and knee for the biarticular path, the knee only for the vastus.
    #[test]
    fn moment_arms_and_speed_match_finite_differences() {
        let model = model_with_muscles();
        let paths = MusclePaths::new(&model, None, &PathOptions::default()).unwrap();
        assert_eq!(paths.paths[0].coordinates.len(), 1);
        assert_eq!(paths.paths[1].coordinates.len(), 4);
        let mut ws = PathWorkspace::new(&model, &paths);
        let mut g = PathGeometry::new(&paths);
        let mut q = model.default_q();
        for (i, v) in q.iter_mut().enumerate() {
            *v += 0.1 * ((i as f64) * 0.7).sin();
        }
        let knee = paths.paths[0].coordinates[0].0;
        let qdot: Vec<f64> = (0..model.nq()).map(|i| ((i as f64) * 1.3).cos()).collect();
        let length = |q: &[f64], m: usize| {
            let mut d = Data::<f64>::new(&model);
            forward_kinematics_position(&model, &mut d, q);
            muscle_tendon_length(&paths.paths[m], &d, q)
        };
        for knee_angle in [-1.2, -0.2] {
            q[knee] = knee_angle;
            path_geometry(&model, &paths, &mut ws, &q, &qdot, &mut g);
            let h = 1e-6;
            for m in 0..2 {
                assert!((g.length[m] - length(&q, m)).abs() < 1e-15);
                for (k, c) in paths.paths[m].coordinates.iter().enumerate() {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[c.0] += h;
                    qm[c.0] -= h;
                    let fd = -(length(&qp, m) - length(&qm, m)) / (2.0 * h);
                    assert!(
                        (g.moment_arm[m][k] - fd).abs() < 1e-7,
                        "{m} {k}: {} vs {fd}",
                        g.moment_arm[m][k]
                    );
                }
                let qp: Vec<f64> = q.iter().zip(&qdot).map(|(a, b)| a + h * b).collect();
                let qm: Vec<f64> = q.iter().zip(&qdot).map(|(a, b)| a - h * b).collect();
                let fd = (length(&qp, m) - length(&qm, m)) / (2.0 * h);
                assert!((g.speed[m] - fd).abs() < 1e-7);
            }
        }
    }

    /// The conditional via point counts only inside its range [−2, −0.5] widened by 1e-5 (as
    /// OpenSim's `isActive`): at −1.2 and −0.5 + 0.5e-5 the path is the 3-point polyline, at
    /// −0.5 + 2e-5 and −0.2 the 2-point one.
    #[test]
    fn conditional_point_switches() {
        let model = model_with_muscles();
        let paths = MusclePaths::new(
            &model,
            Some(&["vas_r".to_string()]),
            &PathOptions::default(),
        )
        .unwrap();
        let knee = paths.paths[0].coordinates[0].0;
        let mut q = model.default_q();
        let mut d = Data::<f64>::new(&model);
        for (angle, segments) in [(-1.2, 2), (-0.5 + 0.5e-5, 2), (-0.5 + 2e-5, 1), (-0.2, 1)] {
            q[knee] = angle;
            forward_kinematics_position(&model, &mut d, &q);
            let pts: Vec<_> = paths.paths[0]
                .points
                .iter()
                .filter_map(|p| point_location(p, &q))
                .map(|(b, l)| station_position(&d, b, &l))
                .collect();
            assert_eq!(pts.len(), segments + 1);
            let poly: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            assert!((muscle_tendon_length(&paths.paths[0], &d, &q) - poly).abs() < 1e-15);
        }
    }

    #[test]
    fn bad_paths_name_the_muscle() {
        let mut model = model_with_muscles();
        assert_eq!(
            MusclePaths::new(&model, Some(&["nope".to_string()]), &PathOptions::default())
                .unwrap_err(),
            PathError::UnknownMuscle("nope".into())
        );
        model.forces.push(muscle(
            "bad_r",
            vec![fixed("o", 1, 0.0, 0.0, 0.0), fixed("i", 99, 0.0, 0.0, 0.0)],
        ));
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(e.to_string().contains("bad_r"), "{e}");
        model.forces.pop();
        let femur = model.body_id("femur").unwrap();
        let cylinder = WrapObject {
            name: "KnThighCyl".into(),
            body: femur,
            translation: Vec3::zero(),
            xyz_body_rotation: Vec3::zero(),
            quadrant: "+q".into(),
            active: true,
            shape: WrapShape::Cylinder {
                radius: 0.03,
                length: 0.1,
            },
        };
        model.wrap_objects.push(cylinder.clone());
        if let Some(ForceElement::Muscle(m)) = model.forces.last_mut() {
            m.path_wraps.push(PathWrap {
                wrap_object: "KnThighCyl".into(),
                method: "hybrid".into(),
                range: [-1, -1],
            });
        }
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("bifem_r") && e.to_string().contains("quadrant `+q`"),
            "{e}"
        );
        model.wrap_objects[0].quadrant = "-y".into();
        model.wrap_objects[0].shape = WrapShape::Cylinder {
            radius: -0.03,
            length: 0.1,
        };
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(e.to_string().contains("radius -0.03"), "{e}");
        model.wrap_objects[0] = WrapObject {
            quadrant: "-y".into(),
            ..cylinder
        };
        let p = MusclePaths::new(&model, None, &PathOptions::default()).unwrap();
        assert_eq!(
            p.paths[1].wraps[0].quadrant,
            Quadrant::Half { axis: 1, sign: -1 }
        );
        if let Some(ForceElement::Muscle(m)) = model.forces.last_mut() {
            m.path_wraps[0].range = [1, 3];
        }
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(e.to_string().contains("range [1, 3]"), "{e}");
        if let Some(ForceElement::Muscle(m)) = model.forces.last_mut() {
            m.path_wraps[0].range = [-1, -1];
        }
        // A kind the reader lists as unsupported.
        model.wrap_objects.clear();
        model
            .unsupported
            .push(crate::multibody::UnsupportedElement {
                name: "KnThighCyl".into(),
                type_name: "WrapDoubleCylinderObst".into(),
                set: "WrapObjectSet of `femur`".into(),
                detail: String::new(),
            });
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("bifem_r") && e.to_string().contains("WrapDoubleCylinderObst"),
            "{e}"
        );
        let p = MusclePaths::new(
            &model,
            None,
            &PathOptions {
                skip_unsupported: true,
            },
        )
        .unwrap();
        assert_eq!(p.paths.len(), 1);
        assert_eq!(p.unsupported[0].muscle, "bifem_r");
        let mut buf = Vec::new();
        let g = geometry_over_frames(&model, &p, &[model.default_q()], &[vec![0.0; model.nq()]]);
        write_geometry_csv(&model, &p.layout(), &[(0.0, g[0].clone())], &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.starts_with("time,vas_r_length,vas_r_moment_arm_"));
    }
}
