//! Muscle–tendon paths from the model's path data: `PathPoint`, `ConditionalPathPoint` (active
//! while its coordinate is inside its range widened by 1e-5, as OpenSim's `isActive`) and
//! `MovingPathPoint` (location components as
//! functions of coordinates) → muscle–tendon length l, lengthening speed l̇ and moment arms
//! r_c = −∂l/∂q_c, exact via dual numbers.
//!
//! The length is the polyline through the active points, each expressed in ground by forward
//! kinematics (OpenSim `GeometryPath` without wrapping). Wrap objects are not modelled: a path
//! that uses an active one is rejected with an error naming the muscle, or, when the caller asks
//! ([`PathOptions::skip_unsupported`]), listed in [`MusclePaths::unsupported`] and left out.
//! The sprint model of the 2022 paper has no wrap objects.
//!
//! Moment arms equal OpenSim's `computeMomentArm` when no constraint couples coordinates (the
//! sprint model has none); speeds assume u = q̇ (true for every `CustomJoint`).

pub mod polynomial;

use crate::multibody::{
    forward_kinematics_position, station_position, BodyId, CoordId, Data, ForceElement, Model,
    PathPoint,
};
use spatial::{Dual, Scalar, Vec3};
use std::io::Write;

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
        kind: &'static str,
    },
    #[error("muscle `{muscle}`: a path needs at least 2 points, it has {points}")]
    TooFewPoints { muscle: String, points: usize },
    #[error("no muscle named `{0}` in the model")]
    UnknownMuscle(String),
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
    /// The coordinates the length can depend on (sorted): those of the joints between the
    /// path's bodies, and those driving conditional or moving points.
    pub coordinates: Vec<CoordId>,
}

/// The checked paths of a model's muscles.
#[derive(Clone, Debug, PartialEq)]
pub struct MusclePaths {
    pub paths: Vec<MusclePath>,
    pub unsupported: Vec<UnsupportedPath>,
}

fn shape_kind(shape: &crate::multibody::WrapShape) -> &'static str {
    use crate::multibody::WrapShape::*;
    match shape {
        Cylinder { .. } => "WrapCylinder",
        Sphere { .. } => "WrapSphere",
        Ellipsoid { .. } => "WrapEllipsoid",
        Torus { .. } => "WrapTorus",
    }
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
        for w in &spec.path_wraps {
            let obj = model
                .wrap_objects
                .iter()
                .find(|o| o.name == w.wrap_object)
                .ok_or_else(|| PathError::MissingWrapObject {
                    muscle: muscle.clone(),
                    wrap: w.wrap_object.clone(),
                })?;
            if obj.active {
                return Err(PathError::UnsupportedWrap {
                    muscle: muscle.clone(),
                    wrap: obj.name.clone(),
                    kind: shape_kind(&obj.shape),
                });
            }
        }
        // Joints between any two of the path's bodies: the union of their ground chains minus
        // the joints common to all chains.
        let chains: Vec<Vec<usize>> = spec
            .path_points
            .iter()
            .map(|p| chain(model, point_body(p)))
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
            coordinates,
        })
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.paths.iter().position(|p| p.name == name)
    }
}

/// OpenSim's `ConditionalPathPoint::isActive` widens the range by 1e-5 on both sides.
pub const CONDITIONAL_RANGE_TOLERANCE: f64 = 1e-5;

/// Location of a path point in its body, `None` when a conditional point is inactive.
#[inline]
fn point_location<T: Scalar>(p: &PathPoint, q: &[T]) -> Option<(BodyId, Vec3<T>)> {
    match p {
        PathPoint::Fixed { body, location, .. } => Some((*body, Vec3::from_f64(*location))),
        PathPoint::Conditional {
            body,
            location,
            coordinate,
            range,
            ..
        } => {
            let v = q[coordinate.0].re();
            (v >= range[0] - CONDITIONAL_RANGE_TOLERANCE
                && v <= range[1] + CONDITIONAL_RANGE_TOLERANCE)
                .then(|| (*body, Vec3::from_f64(*location)))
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

/// Muscle–tendon length (m): the polyline through the active points, after
/// [`forward_kinematics_position`] has filled `data` for the same `q`.
#[inline]
pub fn muscle_tendon_length<T: Scalar>(path: &MusclePath, data: &Data<T>, q: &[T]) -> T {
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

/// Dual width of [`path_geometry`]: coordinates are seeded 8 at a time.
pub const PATH_DUAL_WIDTH: usize = 8;

/// Workspace of [`path_geometry`] (no allocation per call).
#[derive(Clone, Debug)]
pub struct PathWorkspace {
    data: Data<Dual<PATH_DUAL_WIDTH>>,
    q: Vec<Dual<PATH_DUAL_WIDTH>>,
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
            let l = muscle_tendon_length(path, &ws.data, &ws.q);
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
    let mut ws = PathWorkspace::new(model, paths);
    let mut g = PathGeometry::new(paths);
    let q = model.default_q();
    let qdot = vec![0.1; model.nq()];
    let calls = calls.max(1);
    let start = std::time::Instant::now();
    for _ in 0..calls {
        path_geometry(model, paths, &mut ws, &q, &qdot, &mut g);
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
        model.wrap_objects.push(WrapObject {
            name: "KnThighCyl".into(),
            body: femur,
            translation: Vec3::zero(),
            xyz_body_rotation: Vec3::zero(),
            quadrant: "all".into(),
            active: true,
            shape: WrapShape::Cylinder {
                radius: 0.03,
                length: 0.1,
            },
        });
        if let Some(ForceElement::Muscle(m)) = model.forces.last_mut() {
            m.path_wraps.push(PathWrap {
                wrap_object: "KnThighCyl".into(),
                method: "hybrid".into(),
                range: [-1, -1],
            });
        }
        let e = MusclePaths::new(&model, None, &PathOptions::default()).unwrap_err();
        assert!(
            e.to_string().contains("bifem_r") && e.to_string().contains("WrapCylinder"),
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
