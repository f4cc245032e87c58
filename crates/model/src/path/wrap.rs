//! Wrapping of one straight path segment over a wrap object, ported from OpenSim 4.6
//! (`WrapCylinder.cpp`, `WrapSphere.cpp`, `WrapEllipsoid.cpp`, `WrapTorus.cpp`, `WrapMath.cpp`;
//! P. Loan's SIMM algorithms) so that lengths agree with `GeometryPath::getLength`.
//!
//! Every function works in the wrap object's frame (cylinder and torus axes along z) and is
//! generic over [`Scalar`]: branches (which tangent point, which side, whether the segment
//! touches) are taken on the real parts, so on each smooth piece the dual parts are the exact
//! derivatives of the computed length. The iterative parts keep OpenSim's iterations (the
//! ellipsoid's tangent-point solver, the cylinder's tangent adjustment when a path has several
//! wraps); the torus' closest point on its centre circle, which OpenSim finds with MINPACK's
//! `lmdif` to a 1e-4 tolerance, is solved here to machine precision by damped Newton steps.

use super::PathError;
use crate::multibody::WrapShape;
use spatial::{Mat3, Scalar, Vec3};
use std::f64::consts::PI;

/// The side of a wrap object a path may wrap over (`quadrant`: `all`, `+x`, `-y`, …).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quadrant {
    All,
    /// Only where coordinate `axis` (0 = x) of the wrap frame has the sign `sign` (±1).
    Half {
        axis: usize,
        sign: i32,
    },
}

impl Quadrant {
    /// Parse OpenSim's spellings (`WrapObject::extendFinalizeFromProperties`); `Unassigned`
    /// (the property's default) means all quadrants.
    pub fn parse(text: &str) -> Option<Self> {
        let t = text.trim();
        let half = |axis, sign| Some(Quadrant::Half { axis, sign });
        match t {
            "all" | "ALL" | "All" | "Unassigned" | "" => Some(Quadrant::All),
            "-x" | "-X" => half(0, -1),
            "x" | "+x" | "X" | "+X" => half(0, 1),
            "-y" | "-Y" => half(1, -1),
            "y" | "+y" | "Y" | "+Y" => half(1, 1),
            "-z" | "-Z" => half(2, -1),
            "z" | "+z" | "Z" | "+Z" => half(2, 1),
            _ => None,
        }
    }
}

/// `PathWrap` method for ellipsoids (how the wrapping plane is chosen).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapMethod {
    Hybrid,
    Midpoint,
    Axial,
}

impl WrapMethod {
    pub fn parse(text: &str) -> Option<Self> {
        match text.trim() {
            "hybrid" | "Hybrid" | "HYBRID" | "Unassigned" | "" => Some(WrapMethod::Hybrid),
            "midpoint" | "Midpoint" | "MIDPOINT" => Some(WrapMethod::Midpoint),
            "axial" | "Axial" | "AXIAL" => Some(WrapMethod::Axial),
            _ => None,
        }
    }
}

/// OpenSim's `WrapObject::WrapAction`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapAction {
    /// The segment misses the object.
    NoWrap,
    /// An end point is inside the object.
    InsideRadius,
    /// Wrapped, but another segment may wrap with a smaller length change.
    Wrapped,
    /// The segment crosses the object: this wrap must be used.
    Mandatory,
}

/// Tangent points (wrap frame) and the length on the surface between them.
#[derive(Clone, Copy, Debug)]
pub struct WrapContact<T> {
    pub r1: Vec3<T>,
    pub r2: Vec3<T>,
    pub length: T,
}

/// The result of wrapping one segment: the action, and the contact when the object wrapped.
pub type WrapOutcome<T> = (WrapAction, Option<WrapContact<T>>);

/// Checks the shape's parameters as OpenSim does when it finalises the object.
pub fn validate_shape(shape: &WrapShape) -> Result<(), String> {
    match *shape {
        WrapShape::Cylinder { radius, length } => {
            if !(radius >= 0.0 && length >= 0.0) {
                return Err(format!(
                    "radius {radius} and length {length} must be non-negative"
                ));
            }
        }
        WrapShape::Sphere { radius } => {
            if radius.is_nan() || radius < 0.0 {
                return Err(format!("radius {radius} must be non-negative"));
            }
        }
        WrapShape::Ellipsoid { dimensions } => {
            if !(dimensions.x > 0.0 && dimensions.y > 0.0 && dimensions.z > 0.0) {
                return Err(format!(
                    "dimensions ({}, {}, {}) must be positive",
                    dimensions.x, dimensions.y, dimensions.z
                ));
            }
        }
        WrapShape::Torus {
            inner_radius,
            outer_radius,
        } => {
            if !(inner_radius >= 0.0 && outer_radius > inner_radius) {
                return Err(format!(
                    "needs 0 <= inner_radius ({inner_radius}) < outer_radius ({outer_radius})"
                ));
            }
        }
    }
    Ok(())
}

/// Wrap the segment `p1`–`p2` (wrap frame) over `shape`. `several_wraps` is OpenSim's
/// `!singleWrap`: with more than one `PathWrap` on the path the cylinder refines its tangent
/// points by sliding them along the axis.
pub fn wrap_line<T: Scalar>(
    shape: &WrapShape,
    quadrant: Quadrant,
    method: WrapMethod,
    several_wraps: bool,
    p1: Vec3<T>,
    p2: Vec3<T>,
) -> WrapOutcome<T> {
    match *shape {
        WrapShape::Cylinder { radius, length } => {
            cylinder(p1, p2, radius, length, quadrant, several_wraps)
        }
        WrapShape::Sphere { radius } => sphere(p1, p2, radius, quadrant),
        WrapShape::Ellipsoid { dimensions } => ellipsoid(p1, p2, dimensions, quadrant, method),
        WrapShape::Torus {
            inner_radius,
            outer_radius,
        } => torus(p1, p2, inner_radius, outer_radius, quadrant, several_wraps),
    }
}

// ---------------------------------------------------------------------------------------------
// WrapMath helpers
// ---------------------------------------------------------------------------------------------

/// SIMM's `DSIGN`: +1 for x ≥ 0 (and −1 for NaN, as the C comparison gives).
#[inline]
fn dsign(x: f64) -> i32 {
    if x >= 0.0 {
        1
    } else {
        -1
    }
}

#[inline]
fn vconst<T: Scalar>(x: f64, y: f64, z: f64) -> Vec3<T> {
    Vec3::new(T::from_f64(x), T::from_f64(y), T::from_f64(z))
}

fn nan_vec<T: Scalar>() -> Vec3<T> {
    vconst(f64::NAN, f64::NAN, f64::NAN)
}

/// Unit vector and magnitude; a zero vector stays zero (`WrapMath::NormalizeOrZero`).
#[inline]
fn normalize_or_zero<T: Scalar>(v: Vec3<T>) -> (Vec3<T>, T) {
    let mag = v.norm();
    if mag.re() > f64::MIN_POSITIVE {
        (v * (T::one() / mag), mag)
    } else {
        (Vec3::zero(), mag)
    }
}

#[inline]
fn unit<T: Scalar>(v: Vec3<T>) -> Vec3<T> {
    normalize_or_zero(v).0
}

/// `acos` of a cosine computed from unit vectors, clamped against rounding past ±1.
#[inline]
fn acos_clamped<T: Scalar>(c: T) -> T {
    if c.re() >= 1.0 {
        T::zero()
    } else if c.re() <= -1.0 {
        T::from_f64(PI)
    } else {
        c.acos()
    }
}

#[inline]
fn dist2<T: Scalar>(a: &Vec3<T>, b: &Vec3<T>) -> T {
    (*b - *a).norm_squared()
}

/// `WrapMath::GetClosestPointOnLineToPoint`: closest point to `pt` on the line through
/// `line_pt` along `line` (not necessarily unit), and its parameter in units of `line`.
fn closest_point_on_line<T: Scalar>(pt: Vec3<T>, line_pt: Vec3<T>, line: Vec3<T>) -> (Vec3<T>, T) {
    let (v1, mag) = normalize_or_zero(pt - line_pt);
    let (v2, mag2) = normalize_or_zero(line);
    let t = v1.dot(&v2) * mag;
    (line_pt + v2 * t, t / mag2)
}

fn det3<T: Scalar>(m: &[[T; 3]; 3]) -> T {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// `WrapMath::IntersectLines`: closest points of the lines p1p2 and p3p4 and their parameters
/// (`None` when parallel).
fn intersect_lines<T: Scalar>(
    p1: Vec3<T>,
    p2: Vec3<T>,
    p3: Vec3<T>,
    p4: Vec3<T>,
) -> Option<(Vec3<T>, T, Vec3<T>, T)> {
    let (vec1, mag1) = normalize_or_zero(p2 - p1);
    let (vec2, mag2) = normalize_or_zero(p4 - p3);
    let cross = vec1.cross(&vec2);
    let denom = cross.norm_squared();
    if denom.re().abs() <= ROUNDOFF_ERROR {
        return None;
    }
    let d = p3 - p1;
    let mut mat = [
        [d.x, d.y, d.z],
        [vec1.x, vec1.y, vec1.z],
        [cross.x, cross.y, cross.z],
    ];
    let t = det3(&mat) / denom;
    let p_int2 = p3 + vec2 * t;
    mat[1] = [vec2.x, vec2.y, vec2.z];
    let s = det3(&mat) / denom;
    let p_int1 = p1 + vec1 * s;
    Some((p_int1, s / mag1, p_int2, t / mag2))
}

/// SIMM's `ROUNDOFF_ERROR` of `EQUAL_WITHIN_ERROR`.
const ROUNDOFF_ERROR: f64 = 2e-13;
/// `WrapMath`'s `LINE_EPSILON`.
const LINE_EPSILON: f64 = 1e-5;

/// `WrapMath::IntersectLineSegPlane`: the plane is `plane·x + d = 0`.
fn intersect_segment_plane<T: Scalar>(
    pt1: Vec3<T>,
    pt2: Vec3<T>,
    plane: Vec3<T>,
    d: T,
) -> Option<Vec3<T>> {
    let vec = pt2 - pt1;
    let dot = vec.dot(&plane);
    if dot.re().abs() < LINE_EPSILON {
        return None;
    }
    let t = (-d - plane.dot(&pt1)) / dot;
    if t.re() < -LINE_EPSILON || t.re() > 1.0 + LINE_EPSILON {
        return None;
    }
    Some(pt1 + vec * t)
}

// ---------------------------------------------------------------------------------------------
// WrapCylinder
// ---------------------------------------------------------------------------------------------

/// `WrapCylinder`'s tangency tolerance when sliding tangent points (0.1°).
const TANGENCY_THRESHOLD: f64 = 0.1 * PI / 180.0;
/// `WrapCylinder`'s `MAX_ITERATIONS` of the tangent-point adjustment.
const CYLINDER_MAX_ITERATIONS: usize = 100;
/// Length of the surface segments OpenSim samples the spiral with (m).
const CYLINDER_SEGMENT: f64 = 0.002;

/// The two tangent-point candidates from `p` in the plane through `p` perpendicular to the
/// axis, and the distance of `p` from the axis.
fn cylinder_candidates<T: Scalar>(
    p: Vec3<T>,
    on_axis: Vec3<T>,
    radius: f64,
) -> (Vec3<T>, Vec3<T>, T) {
    let dn = vconst::<T>(0.0, 0.0, 1.0);
    let (vv, dist_axis) = normalize_or_zero(p - on_axis);
    let sin_theta = T::from_f64(radius) / dist_axis;
    let d = sin_theta * radius;
    let pp = on_axis + vv * d;
    let h = (T::from_f64(radius * radius) - d * d).sqrt();
    let uu = dn.cross(&vv);
    (pp + uu * h, pp - uu * h, dist_axis)
}

fn cylinder<T: Scalar>(
    p1: Vec3<T>,
    p2: Vec3<T>,
    radius: f64,
    length: f64,
    quadrant: Quadrant,
    adjust_tangents: bool,
) -> WrapOutcome<T> {
    let r_sq = radius * radius;
    let dn = vconst::<T>(0.0, 0.0, 1.0);
    if (p1.x * p1.x + p1.y * p1.y).re() < r_sq || (p2.x * p2.x + p2.y * p2.y).re() < r_sq {
        return (WrapAction::InsideRadius, None);
    }
    let half = length / 2.0;
    let (near12, t12, near00) =
        match intersect_lines(p1, p2, vconst(0.0, 0.0, -half), vconst(0.0, 0.0, half)) {
            Some((a, s, b, _)) => (a, s.re(), b),
            None => (nan_vec(), f64::NAN, nan_vec()),
        };
    let crosses = dist2(&near12, &near00).re() < r_sq && t12 > 0.0 && t12 < 1.0;
    let mut action = WrapAction::Wrapped;
    if quadrant == Quadrant::All {
        if crosses {
            action = WrapAction::Mandatory;
        } else {
            return (WrapAction::NoWrap, None);
        }
    }
    let p11 = Vec3::new(T::zero(), T::zero(), p1.z);
    let p22 = Vec3::new(T::zero(), T::zero(), p2.z);
    let (r1a, r1b, p11_dist) = cylinder_candidates(p1, p11, radius);
    let (r2a, r2b, p22_dist) = cylinder_candidates(p2, p22, radius);

    let (mut r1, mut r2, far_side_wrap, long_wrap);
    match quadrant {
        Quadrant::Half { axis, sign } => {
            let s = |v: &Vec3<T>| dsign(v[axis].re());
            if s(&p1) == sign || s(&p2) == sign {
                if crosses {
                    action = WrapAction::Mandatory;
                } else if s(&p1) != s(&p2) && s(&near12) != sign {
                    action = WrapAction::Wrapped;
                } else {
                    return (WrapAction::NoWrap, None);
                }
            }
            let (r1am, r1bm, r2am, r2bm) = (r1a - p11, r1b - p11, r2a - p22, r2b - p22);
            let alpha = acos_clamped(r1am.dot(&r2bm) / (r1am.norm() * r2bm.norm()));
            let beta = acos_clamped(r1bm.dot(&r2am) / (r1bm.norm() * r2am.norm()));
            let ab = alpha.re() > beta.re();
            let on = |v: &Vec3<T>| s(v) == sign;
            let (a1, a2, far) = if on(&r1a) && on(&r1b) {
                if on(&r2a) {
                    (r1b, r2a, !ab)
                } else {
                    (r1a, r2b, ab)
                }
            } else if on(&r1a) {
                (r1a, r2b, ab)
            } else if on(&r1b) || on(&r2a) {
                (r1b, r2a, !ab)
            } else if on(&r2b) {
                (r1a, r2b, ab)
            } else if ab {
                (r1a, r2b, true)
            } else {
                (r1b, r2a, true)
            };
            r1 = a1;
            r2 = a2;
            far_side_wrap = far;
            let sum_musc = (r1 - p1) + (r2 - p2);
            let sum_r = (r1 - p11) + (r2 - p22);
            long_wrap = sum_r.dot(&sum_musc).re() < 0.0;
        }
        Quadrant::All => {
            let (r1am, r1bm, r2am, r2bm) = (
                unit(r1a - p11),
                unit(r1b - p11),
                unit(r2a - p22),
                unit(r2b - p22),
            );
            let dot1 = r1am.dot(&r2am).re();
            let dot2 = r1am.dot(&r2bm).re();
            let dot3 = r1bm.dot(&r2am).re();
            let dot4 = r1bm.dot(&r2bm).re();
            let (a1, a2) = if dot1 > dot2 && dot1 > dot3 && dot1 > dot4 {
                (r1a, r2a)
            } else if dot2 > dot3 && dot2 > dot4 {
                (r1a, r2b)
            } else if dot3 > dot4 {
                (r1b, r2a)
            } else {
                (r1b, r2b)
            };
            r1 = a1;
            r2 = a2;
            far_side_wrap = false;
            long_wrap = false;
        }
    }

    // The apex: where the plane through p1, p2 and the axis point nearest the muscle line's
    // "midpoint" meets the cylinder, on the near or far side.
    let t = p11_dist / (p11_dist + p22_dist);
    let mpt = p1 + (p2 - p1) * t;
    let axispt = Vec3::new(T::zero(), T::zero(), mpt.z);
    let l1 = unit(p1 - axispt);
    let l2 = unit(p2 - axispt);
    let plane_normal = unit(l1.cross(&l2));
    let vert1 = unit(dn.cross(&plane_normal));
    let vert2 = unit(plane_normal.cross(&dn));
    let apex1 = axispt + vert1.scale_f64(radius);
    let apex2 = axispt + vert2.scale_f64(radius);
    let first_nearer = dist2(&mpt, &apex1).re() < dist2(&mpt, &apex2).re();
    let apex = if first_nearer != far_side_wrap {
        apex1
    } else {
        apex2
    };
    // Slide r1/r2 along their lines of tangency to the plane through p1, p2 and the apex.
    let uu = unit(p1 - apex);
    let vv = unit(p2 - apex);
    let plane_normal = unit(uu.cross(&vv));
    let d = -p1.dot(&plane_normal);
    let (r1s, r1e) = (r1 - dn.scale_f64(10.0), r1 + dn.scale_f64(10.0));
    let (r2s, r2e) = (r2 - dn.scale_f64(10.0), r2 + dn.scale_f64(10.0));
    if let Some(r1p) = intersect_segment_plane(r1s, r1e, plane_normal, d) {
        let (c, _) = closest_point_on_line(r1p, p11, p22);
        if dist2(&c, &p22).re() < dist2(&p11, &p22).re() {
            r1 = r1p;
        }
    }
    if let Some(r2p) = intersect_segment_plane(r2s, r2e, plane_normal, d) {
        let (c, _) = closest_point_on_line(r2p, p22, p11);
        if dist2(&c, &p11).re() < dist2(&p22, &p11).re() {
            r2 = r2p;
        }
    }
    let outside = |z: f64| !(-half..=half).contains(&z);
    if outside(r1.z.re()) && outside(r2.z.re()) {
        return (WrapAction::NoWrap, None);
    }
    let length = cylinder_spiral(p1, p2, &mut r1, &mut r2, radius, long_wrap, adjust_tangents);
    (action, Some(WrapContact { r1, r2, length }))
}

/// `WrapCylinder::_make_spiral_path` as in OpenSim 4.6: the helix from r1 to r2, r1 turned
/// about the axis by the signed angle θ = atan2((u × v)·z, u·v) between the radial vectors (the
/// far-side wrap turns 2π − θ the other way, so with θ < 0 it winds 2π + |θ|, a full turn more
/// than the 2π − |θ| of releases before 4.6: `tests/wrap.rs`, reversed cylinder) while rising
/// the signed axial distance; its length by Pythagoras on the unrolled cylinder. With several
/// wraps on the path, r1/r2 slide axially for tangency within 0.1°. OpenSim 4.6 samples the
/// helix through a closure that reads r1 as it is when called, so the point near r2 is taken
/// after r1 has been slid in the same iteration; earlier releases took both from the helix
/// before sliding, which converges to other tangent points (`tests/wrap.rs` and
/// `osim/tests/opensim_models_paths.rs` hold the 4.6 answers).
fn cylinder_spiral<T: Scalar>(
    p1: Vec3<T>,
    p2: Vec3<T>,
    r1: &mut Vec3<T>,
    r2: &mut Vec3<T>,
    radius: f64,
    long_wrap: bool,
    adjust_tangents: bool,
) -> T {
    let sense = if long_wrap { -1.0 } else { 1.0 };
    let dn = vconst::<T>(0.0, 0.0, 1.0);
    let mut iterations = 0;
    loop {
        let axial = r2.z - r1.z;
        let (uu, vv) = (
            Vec3::new(r1.x, r1.y, T::zero()),
            Vec3::new(r2.x, r2.y, T::zero()),
        );
        let mut theta = uu.cross(&vv).z.atan2(uu.dot(&vv));
        if long_wrap {
            theta = T::from_f64(2.0 * PI) - theta;
        }
        let x = theta * radius;
        let length = (x * x + axial * axial).sqrt();
        if !adjust_tangents {
            return length;
        }
        let segments = ((length.re() / CYLINDER_SEGMENT) as usize).max(1);
        if segments < 2 || iterations >= CYLINDER_MAX_ITERATIONS {
            return length;
        }
        let spiral_point = |from: &Vec3<T>, t: f64| {
            Mat3::rot_z(theta * (sense * t)).mul_vec(from) + dn * (axial * t)
        };
        let t = 1.0 / segments as f64;
        let w1 = spiral_point(r1, t);
        let adjusted1 = adjust_tangent_point(p1, r1, w1);
        let w2 = spiral_point(r1, 1.0 - t);
        let adjusted2 = adjust_tangent_point(p2, r2, w2);
        if !(adjusted1 || adjusted2) {
            return length;
        }
        iterations += 1;
    }
}

/// `WrapCylinder::_adjust_tangent_point`: slide `r1` along the axis direction until the line
/// from `pt1` meets the spiral's first segment within the tangency threshold.
fn adjust_tangent_point<T: Scalar>(pt1: Vec3<T>, r1: &mut Vec3<T>, w1: Vec3<T>) -> bool {
    let dn = vconst::<T>(0.0, 0.0, 1.0);
    let pr = unit(*r1 - pt1);
    let rw = unit(w1 - *r1);
    let alpha = acos_clamped(pr.z);
    let omega = acos_clamped(rw.z);
    if (alpha - omega).re().abs() <= TANGENCY_THRESHOLD {
        return false;
    }
    let (p1a, _) = closest_point_on_line(pt1, *r1, dn);
    let (w1a, _) = closest_point_on_line(w1, *r1, dn);
    match intersect_lines(pt1, w1, p1a, w1a) {
        Some((_, _, hit, _)) => {
            *r1 = *r1 + (hit - *r1).scale_f64(1.5);
            true
        }
        None => false,
    }
}

// ---------------------------------------------------------------------------------------------
// WrapSphere
// ---------------------------------------------------------------------------------------------

/// Tangent-point candidates from `p` in the plane with normal `n` through the centre.
fn sphere_candidates<T: Scalar>(p: Vec3<T>, n: Vec3<T>, radius: f64) -> (Vec3<T>, Vec3<T>) {
    let y = unit(-p);
    let z = n.cross(&y);
    let pm = p.norm();
    let a = (T::from_f64(radius) / pm).asin();
    let (s, c) = a.sin_cos();
    let reach = pm * c;
    (p + (y * c - z * s) * reach, p + (y * c + z * s) * reach)
}

fn sphere<T: Scalar>(p1: Vec3<T>, p2: Vec3<T>, radius: f64, quadrant: Quadrant) -> WrapOutcome<T> {
    if p1.norm().re() < radius || p2.norm().re() < radius {
        return (WrapAction::InsideRadius, None);
    }
    // The segment must cross the sphere: both roots of |p2 + l (p1 − p2)| = R inside (0, 1).
    let ri = p1 - p2;
    let mp = -p2;
    let a = ri.dot(&ri).re();
    let b = -2.0 * mp.dot(&ri).re();
    let c = mp.dot(&mp).re() - radius * radius;
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return (WrapAction::NoWrap, None);
    }
    let l1 = (-b + disc.sqrt()) / (2.0 * a);
    let l2 = (-b - disc.sqrt()) / (2.0 * a);
    if !(0.0 < l1 && l1 < 1.0 && 0.0 < l2 && l2 < 1.0) || l1 < l2 {
        return (WrapAction::NoWrap, None);
    }
    let p1p2 = unit(p1 - p2);
    let np2 = unit(p2);
    let hp2 = p1p2.cross(&np2);
    if hp2.norm().re() < 1e-5 {
        // OpenSim reuses the previous call's tangent points here (a line through the centre);
        // a state-free path cannot, so the segment is left unwrapped.
        return (WrapAction::NoWrap, None);
    }
    let n = unit(hp2);
    let (r1a, r1b) = sphere_candidates(p1, n, radius);
    let (r2a, r2b) = sphere_candidates(p2, n, radius);
    let (r1am, r1bm, r2am, r2bm) = (unit(r1a), unit(r1b), unit(r2a), unit(r2b));
    let j1 = r1am.dot(&r2am).re();
    let j2 = r1am.dot(&r2bm).re();
    let j3 = r1bm.dot(&r2am).re();
    let j4 = r1bm.dot(&r2bm).re();
    let (mut r1, mut r2) = if j1 > j2 && j1 > j3 && j1 > j4 {
        (r1a, r2a)
    } else if j2 > j3 && j2 > j4 {
        (r1a, r2b)
    } else if j3 > j4 {
        (r1b, r2a)
    } else {
        (r1b, r2b)
    };
    let mut action = WrapAction::Wrapped;
    let mut far_side_wrap = false;
    if let Quadrant::Half { axis, sign } = quadrant {
        let s = |v: &Vec3<T>| dsign(v[axis].re());
        if s(&p1) == sign || s(&p2) == sign {
            let (mm, tt) = closest_point_on_line(Vec3::zero(), p1, p1p2);
            let tt = -tt.re();
            if mm.norm_squared().re() < radius * radius && tt > 0.0 && tt < 1.0 {
                action = WrapAction::Mandatory;
            } else if s(&p1) != s(&p2) && s(&mm) != sign {
                action = WrapAction::Wrapped;
            } else {
                return (WrapAction::NoWrap, None);
            }
        }
        if s(&p1) != sign || s(&p2) != sign {
            let mut wrapaxis = Vec3::<f64>::zero();
            wrapaxis[axis] = sign as f64;
            let sum_musc = unit(-p1 - p2);
            let (r11, r22);
            (r1, r11) = if r1am.dot(&sum_musc).re() > r1bm.dot(&sum_musc).re() {
                (r1a, r1b)
            } else {
                (r1b, r1a)
            };
            (r2, r22) = if r2am.dot(&sum_musc).re() > r2bm.dot(&sum_musc).re() {
                (r2a, r2b)
            } else {
                (r2b, r2a)
            };
            let sum_musc = unit((r1 - p1) + (r2 - p2));
            if sum_musc.re().dot(&wrapaxis) < 0.0 {
                r1 = r11;
                r2 = r22;
            }
            let sum_musc = (r1 - p1) + (r2 - p2);
            let sum_r = r1 + r2;
            far_side_wrap = sum_r.dot(&sum_musc).re() < 0.0;
        }
    }
    let mut angle = acos_clamped(unit(r1).dot(&unit(r2)));
    if far_side_wrap {
        // OpenSim 4.6 negates the far-side arc (`angle = -(2π − angle)`), so its length
        // enters the path with a minus sign; kept to agree with it.
        angle = -(T::from_f64(2.0 * PI) - angle);
    }
    (
        action,
        Some(WrapContact {
            r1,
            r2,
            length: angle * radius,
        }),
    )
}

// ---------------------------------------------------------------------------------------------
// WrapEllipsoid
// ---------------------------------------------------------------------------------------------

const ELLIPSOID_TINY: f64 = 1e-8;
/// Below this |cos| of the most parallel axis the plane comes 100 % from the fan.
const MU_BLEND_MIN: f64 = 0.7073;
/// Above this the plane comes 100 % from Frans' technique.
const MU_BLEND_MAX: f64 = 0.9;
const NUM_FAN_SAMPLES: usize = 300;
const SV_BOUNDARY_BLEND: f64 = 0.3;
/// Surface sampling of the wrapped arc (m, before normalisation).
const ELLIPSOID_SEGMENT: f64 = 0.001;
const ELLIPSOID_MAX_SEGMENTS: usize = 499;

/// `WrapEllipsoid::closestPointToEllipse` (Eberly, Graphics Gems IV).
fn closest_point_to_ellipse<T: Scalar>(a: f64, b: f64, u: T, v: T) -> (T, T) {
    let (a2, b2) = (a * a, b * b);
    let a2u2 = u * u * a2;
    let b2v2 = v * v * b2;
    let near_x = u.re().abs() <= ROUNDOFF_ERROR;
    let near_y = v.re().abs() <= ROUNDOFF_ERROR;
    if near_x && near_y {
        return if a < b {
            (T::from_f64(if u.re() < 0.0 { -a } else { a }), v)
        } else {
            (u, T::from_f64(if v.re() < 0.0 { -b } else { b }))
        };
    }
    if near_x {
        if a >= b || v.re().abs() >= b - a2 / b {
            return (u, T::from_f64(if v.re() >= 0.0 { b } else { -b }));
        }
        let y = v * (b2 / (b2 - a2));
        let ydb = y / b;
        return ((T::one() - ydb * ydb).abs().sqrt() * a, y);
    }
    if near_y {
        if b >= a || u.re().abs() >= a - b2 / a {
            return (T::from_f64(if u.re() >= 0.0 { a } else { -a }), v);
        }
        let x = u * (a2 / (a2 - b2));
        let xda = x / a;
        return (x, (T::one() - xda * xda).abs().sqrt() * b);
    }
    let mut t = if (u / a).sq().re() + (v / b).sq().re() < 1.0 {
        T::zero()
    } else {
        (u * u + v * v).sqrt() * a.max(b)
    };
    let (mut p, mut q) = (t + a2, t + b2);
    for _ in 0..64 {
        p = t + a2;
        q = t + b2;
        let (p2, q2) = (p * p, q * q);
        let f = p2 * q2 - a2u2 * q2 - b2v2 * p2;
        if f.re().abs() < 1e-9 {
            break;
        }
        let fp = (p * q * (p + q) - a2u2 * q - b2v2 * p) * 2.0;
        t -= f / fp;
    }
    (u * a2 / p, v * b2 / q)
}

/// `WrapEllipsoid::findClosestPoint`: the point of the ellipsoid with semi-axes `a` nearest to
/// `p`, written into `out` (left unchanged when the iteration fails, as in OpenSim). Points
/// near a coordinate plane use the 2-D ellipse case, `special` forces one.
fn closest_point_on_ellipsoid<T: Scalar>(
    a: [f64; 3],
    dims: [f64; 3],
    p: Vec3<T>,
    special: Option<usize>,
    out: &mut Vec3<T>,
) {
    let mut special = special;
    if special.is_none() {
        let mut min_sum = f64::INFINITY;
        for i in 0..3 {
            if p[i].re().abs() <= ROUNDOFF_ERROR {
                let sum: f64 = (0..3).filter(|&j| j != i).map(|j| dims[j]).sum();
                if min_sum > sum {
                    special = Some(i);
                    min_sum = sum;
                }
            }
        }
    }
    match special {
        Some(0) => {
            let (y, z) = closest_point_to_ellipse(a[1], a[2], p.y, p.z);
            *out = Vec3::new(p.x, y, z);
        }
        Some(1) => {
            let (z, x) = closest_point_to_ellipse(a[2], a[0], p.z, p.x);
            *out = Vec3::new(x, p.y, z);
        }
        Some(_) => {
            let (x, y) = closest_point_to_ellipse(a[0], a[1], p.x, p.y);
            *out = Vec3::new(x, y, p.z);
        }
        None => {
            let (a2, b2, c2) = (a[0] * a[0], a[1] * a[1], a[2] * a[2]);
            let a2u2 = p.x * p.x * a2;
            let b2v2 = p.y * p.y * b2;
            let c2w2 = p.z * p.z * c2;
            let inside =
                (p.x / a[0]).sq().re() + (p.y / a[1]).sq().re() + (p.z / a[2]).sq().re() < 1.0;
            let mut t = if inside {
                T::zero()
            } else {
                p.norm() * a[0].max(a[1]).max(a[2])
            };
            for _ in 0..64 {
                let (pp, q, r) = (t + a2, t + b2, t + c2);
                let (p2, q2, r2) = (pp * pp, q * q, r * r);
                let f = p2 * q2 * r2 - a2u2 * q2 * r2 - b2v2 * p2 * r2 - c2w2 * p2 * q2;
                if f.re().abs() < 1e-9 {
                    *out = Vec3::new(p.x * a2 / pp, p.y * b2 / q, p.z * c2 / r);
                    return;
                }
                let (pq, pr, qr) = (pp * q, pp * r, q * r);
                let pqr = pp * q * r;
                let fp = (pqr * (qr + pr + pq)
                    - a2u2 * qr * (q + r)
                    - b2v2 * pr * (pp + r)
                    - c2w2 * pq * (pp + q))
                    * 2.0;
                t -= f / fp;
            }
        }
    }
}

/// Inverse of a 4×4 matrix by Gauss–Jordan elimination with partial pivoting (`Mtx::Invert`).
fn invert4<T: Scalar>(m: &[[T; 4]; 4]) -> [[T; 4]; 4] {
    let mut a = *m;
    let mut inv = [[T::zero(); 4]; 4];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = T::one();
    }
    for col in 0..4 {
        let pivot = (col..4)
            .max_by(|&i, &j| a[i][col].re().abs().total_cmp(&a[j][col].re().abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let d = T::one() / a[col][col];
        for k in 0..4 {
            a[col][k] *= d;
            inv[col][k] *= d;
        }
        for r in 0..4 {
            if r != col {
                let f = a[r][col];
                for k in 0..4 {
                    let (ack, ick) = (a[col][k], inv[col][k]);
                    a[r][k] -= f * ack;
                    inv[r][k] -= f * ick;
                }
            }
        }
    }
    inv
}

/// `WrapEllipsoid::calcTangentPoint`: move `r1` (started at c1) within the plane
/// `vs·x + vs4 = 0` until it is on the ellipsoid and its tangent plane contains `p1`
/// (OpenSim's damped Gauss–Newton on 4 residuals, unknowns r1 and the tangent-plane offset).
fn ellipsoid_tangent_point<T: Scalar>(
    p1e: T,
    r1: &mut Vec3<T>,
    p1: Vec3<T>,
    a: [f64; 3],
    vs: Vec3<T>,
    vs4: T,
) {
    if p1e.re().abs() < 1e-4 {
        *r1 = p1;
        return;
    }
    let a2 = [a[0] * a[0], a[1] * a[1], a[2] * a[2]];
    let normal = |r: &Vec3<T>| {
        Vec3::new(
            r.x * (2.0 / a2[0]),
            r.y * (2.0 / a2[1]),
            r.z * (2.0 / a2[2]),
        )
    };
    let residuals = |r: &Vec3<T>, d1: T| {
        let nr = normal(r);
        [
            vs.dot(r) + vs4,
            (r.x / a[0]).sq() + (r.y / a[1]).sq() + (r.z / a[2]).sq() - 1.0,
            nr.dot(r) + d1,
            nr.dot(&p1) + d1,
        ]
    };
    let ssq_of = |e: &[T; 4]| e.iter().map(|x| x.re() * x.re()).sum::<f64>();
    let mut d1 = -normal(r1).dot(r1);
    let mut ee = residuals(r1, d1);
    let mut ssqo = ssq_of(&ee);
    let mut ssq = ssqo;
    let mut alpha = 0.01;
    let mut nit = 0;
    while ssq > ELLIPSOID_TINY && nit < 50 {
        nit += 1;
        let mut dedth = [[T::zero(); 4]; 4];
        for i in 0..3 {
            dedth[i][0] = vs[i];
            dedth[i][1] = r1[i] * (2.0 / a2[i]);
            dedth[i][2] = r1[i] * (4.0 / a2[i]);
            dedth[i][3] = p1[i] * (2.0 / a2[i]);
        }
        dedth[3][2] = T::one();
        dedth[3][3] = T::one();
        let p1r1 = unit(p1 - *r1);
        let p1m = unit(p1);
        let pcos = p1r1.dot(&p1m);
        let dd = if pcos.re() > 0.1 {
            T::one() - pcos.powi(100)
        } else {
            T::one()
        };
        let mut v = [T::zero(); 4];
        for i in 0..4 {
            for j in 0..4 {
                v[i] -= dedth[i][j] * ee[j];
            }
        }
        let mut dedth2 = [[T::zero(); 4]; 4];
        for (i, row) in dedth2.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..4).map(|k| dedth[i][k] * dedth[j][k]).sum();
            }
        }
        let diag = [dedth2[0][0], dedth2[1][1], dedth2[2][2], dedth2[3][3]];
        let mut vt = [T::zero(); 4];
        let mut nit2 = 0;
        while ssq >= ssqo && nit2 < 1000 {
            for i in 0..4 {
                dedth2[i][i] = diag[i] * (1.0 + alpha);
            }
            let inv = invert4(&dedth2);
            for i in 0..4 {
                vt[i] = T::zero();
                for j in 0..4 {
                    vt[i] += dd * inv[i][j] * v[j] / 16.0;
                }
            }
            for i in 0..3 {
                r1[i] += vt[i];
            }
            d1 += vt[3];
            ee = residuals(r1, d1);
            ssqo = ssq;
            ssq = ssq_of(&ee);
            alpha *= 4.0;
            nit2 += 1;
        }
        alpha /= 8.0;
        let mut fakt = 0.5;
        nit2 = 0;
        while ssq <= ssqo && nit2 < 1000 {
            fakt *= 2.0;
            for i in 0..3 {
                r1[i] += vt[i] * fakt;
            }
            d1 += vt[3] * fakt;
            ee = residuals(r1, d1);
            ssqo = ssq;
            ssq = ssq_of(&ee);
            nit2 += 1;
        }
        for i in 0..3 {
            r1[i] -= vt[i] * fakt;
        }
        d1 -= vt[3] * fakt;
        ee = residuals(r1, d1);
        ssq = ssq_of(&ee);
        ssqo = ssq;
    }
}

/// Result of [`ellipsoid_arc`]: length and the first and last interior surface points.
struct EllipsoidArc<T> {
    length: T,
    interior: Option<(Vec3<T>, Vec3<T>)>,
}

/// `WrapEllipsoid::CalcDistanceOnEllipsoid`: the polyline on the ellipsoid in the wrapping
/// plane from r1 to r2, 1 mm segments (at most 499), normalised units.
fn ellipsoid_arc<T: Scalar>(
    r1: Vec3<T>,
    r2: Vec3<T>,
    a: [f64; 3],
    vs: Vec3<T>,
    vs4: T,
    far_side_wrap: bool,
    factor: f64,
) -> EllipsoidArc<T> {
    let len = (r1 - r2).norm() / factor;
    if len.re() < ELLIPSOID_SEGMENT {
        return EllipsoidArc {
            length: len * factor,
            interior: None,
        };
    }
    let segments = ((len.re() / ELLIPSOID_SEGMENT) as usize).min(ELLIPSOID_MAX_SEGMENTS);
    let imax = (1..3).fold(0, |m, i| {
        if vs[i].re().abs() > vs[m].re().abs() {
            i
        } else {
            m
        }
    });
    let mu = -vs4 / vs[imax];
    let mut a0 = Vec3::zero();
    a0[imax] = mu;
    let ar1 = unit(r1 - a0);
    let ar2 = unit(r2 - a0);
    let phi0 = acos_clamped(ar1.dot(&ar2));
    let dphi = if far_side_wrap {
        -(T::from_f64(2.0 * PI) - phi0) / segments as f64
    } else {
        phi0 / segments as f64
    };
    let vsz = unit(ar1.cross(&ar2));
    let vsy = vsz.cross(&ar1);
    let f2 = Vec3::new(a0.x / a[0], a0.y / a[1], a0.z / a[2]);
    let cc = f2.dot(&f2) - 1.0;
    let mut length = T::zero();
    let mut previous = r1;
    let mut first = None;
    for i in 0..segments - 1 {
        let (s, c) = (dphi * (i + 1) as f64).sin_cos();
        let r = ar1 * c + vsy * s;
        let f1 = Vec3::new(r.x / a[0], r.y / a[1], r.z / a[2]);
        let aa = f1.dot(&f1);
        let bb = f1.dot(&f2) * 2.0;
        let mu3 = (-bb + (bb * bb - aa * cc * 4.0).sqrt()) / (aa * 2.0);
        let point = a0 + r * mu3;
        first.get_or_insert(point);
        length += (point - previous).norm();
        previous = point;
    }
    length += (r2 - previous).norm();
    EllipsoidArc {
        length,
        interior: first.map(|f| (f, previous)),
    }
}

fn ellipsoid<T: Scalar>(
    p1: Vec3<T>,
    p2: Vec3<T>,
    dimensions: Vec3<f64>,
    quadrant: Quadrant,
    method: WrapMethod,
) -> WrapOutcome<T> {
    let dims = [dimensions.x, dimensions.y, dimensions.z];
    // Normalise so that the dimensions are near 1 (OpenSim's `factor`).
    let factor = 3.0 / (dims[0] + dims[1] + dims[2]);
    let p1 = p1 * T::from_f64(factor);
    let p2 = p2 * T::from_f64(factor);
    let a = [dims[0] * factor, dims[1] * factor, dims[2] * factor];
    let ell = |p: &Vec3<T>| (p.x / a[0]).sq() + (p.y / a[1]).sq() + (p.z / a[2]).sq() - 1.0;
    let p1e = ell(&p1);
    let p2e = ell(&p2);
    if p1e.re() < -1e-4 || p2e.re() < -1e-4 {
        return (WrapAction::InsideRadius, None);
    }
    let p1p2 = p1 - p2;
    let ppm = unit(p1).dot(&unit(p2)).re() - 1.0;
    if ppm.abs() < 1e-4 {
        return (WrapAction::NoWrap, None);
    }
    let f1 = Vec3::new(p1p2.x / a[0], p1p2.y / a[1], p1p2.z / a[2]);
    let f2 = Vec3::new(p2.x / a[0], p2.y / a[1], p2.z / a[2]);
    let aa = f1.dot(&f1);
    let bb = f1.dot(&f2) * 2.0;
    let cc = f2.dot(&f2) - 1.0;
    let disc = bb * bb - aa * cc * 4.0;
    if disc.re() < 0.0 {
        return (WrapAction::NoWrap, None);
    }
    let l1 = (-bb + disc.sqrt()) / (aa * 2.0);
    let l2 = (-bb - disc.sqrt()) / (aa * 2.0);
    let inside01 = |l: f64| 0.0 < l && l < 1.0;
    if !inside01(l1.re()) || !inside01(l2.re()) {
        return (WrapAction::NoWrap, None);
    }
    // Intersections of the muscle line with the ellipsoid.
    let mut r1 = p2 + p1p2 * l1;
    let mut r2 = p2 + p1p2 * l2;
    let r1r2 = r2 - r1;

    // ==== the wrapping plane: through p1, p2 and a surface point c1 ====
    let mu_dir = unit(p1p2);
    let mut mu = [mu_dir.x.abs(), mu_dir.y.abs(), mu_dir.z.abs()];
    let mut t = [T::zero(); 3];
    let mut t_sv = [Vec3::zero(); 3];
    let mut t_c1 = [Vec3::zero(); 3];
    for i in 0..3 {
        t[i] = -r1[i] / r1r2[i];
        t_sv[i] = r1 + r1r2 * t[i];
        let sv = t_sv[i];
        closest_point_on_ellipsoid(a, dims, sv, Some(i), &mut t_c1[i]);
    }
    let best = (1..3).fold(0, |b, i| if mu[i].re() > mu[b].re() { i } else { b });
    let mut c1 = Vec3::zero();
    let mut fan_weight: Option<T> = None;
    if method == WrapMethod::Midpoint {
        let sv = r1 + (r2 - r1).scale_f64(0.5);
        closest_point_on_ellipsoid(a, dims, sv, None, &mut c1);
    } else {
        if method == WrapMethod::Hybrid && mu[best].re() > MU_BLEND_MIN {
            // Fade out Frans' solution when its sv leaves the r1–r2 segment.
            let tb = t[best].re();
            let s = if !(0.0..=1.0).contains(&tb) {
                T::zero()
            } else if tb < SV_BOUNDARY_BLEND {
                t[best] / SV_BOUNDARY_BLEND
            } else if tb > 1.0 - SV_BOUNDARY_BLEND {
                (T::one() - t[best]) / SV_BOUNDARY_BLEND
            } else {
                T::one()
            };
            if s.re() < 1.0 {
                mu[best] = s * (mu[best] - MU_BLEND_MIN) + MU_BLEND_MIN;
            }
        }
        if method == WrapMethod::Axial || mu[best].re() > MU_BLEND_MIN {
            c1 = t_c1[best];
        }
        if method == WrapMethod::Hybrid && mu[best].re() < MU_BLEND_MAX {
            // The fan: average the directions from points of r1–r2 to their nearest surface
            // points.
            let mut v_sum = Vec3::zero();
            let mut c = Vec3::zero();
            for i in 1..NUM_FAN_SAMPLES - 1 {
                let tt = i as f64 / NUM_FAN_SAMPLES as f64;
                let s = r1 + r1r2.scale_f64(tt);
                closest_point_on_ellipsoid(a, dims, s, None, &mut c);
                v_sum += unit(c - s);
            }
            let mid = r1 + r1r2.scale_f64(0.5);
            let fan_c1 = mid + unit(v_sum);
            if mu[best].re() <= MU_BLEND_MIN {
                closest_point_on_ellipsoid(a, dims, fan_c1, None, &mut c1);
                fan_weight = Some(T::one());
            } else {
                let tt = (mu[best] - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN);
                let one_minus = T::one() - tt;
                let mut fan_surface = t_c1[1];
                closest_point_on_ellipsoid(a, dims, fan_c1, None, &mut fan_surface);
                let blend = c1 * tt + fan_surface * one_minus;
                closest_point_on_ellipsoid(a, dims, blend, None, &mut c1);
                fan_weight = Some(one_minus);
            }
        }
    }
    // Start the tangent-point search at c1 so the path stays on c1's side.
    let use_c1 = method != WrapMethod::Axial || (t[best].re() > 0.0 && t[best].re() < 1.0);
    if use_c1 {
        r1 = c1;
        r2 = c1;
    }
    if let Quadrant::Half { axis, sign } = quadrant {
        if dsign(c1[axis].re()) != sign {
            let orig = c1[axis];
            c1[axis] = -c1[axis];
            r1 = c1;
            r2 = c1;
            let mut w = fan_weight.unwrap_or_else(|| {
                T::one() - (mu[best] - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN)
            });
            if w.re() > 1.0 {
                w = T::one();
            }
            if w.re() > 0.0 {
                let bisection = (orig + c1[axis]) * 0.5;
                c1[axis] = c1[axis] + w * (bisection - c1[axis]);
                let tc1 = c1;
                closest_point_on_ellipsoid(a, dims, tc1, None, &mut c1);
            }
        }
    }
    let p1c1 = p1 - c1;
    let vs = unit(p1p2.cross(&p1c1));
    let vs4 = -vs.dot(&c1);
    ellipsoid_tangent_point(p1e, &mut r1, p1, a, vs, vs4);
    ellipsoid_tangent_point(p2e, &mut r2, p2, a, vs, vs4);
    let mut far_side_wrap = false;
    let mut arc = ellipsoid_arc(r1, r2, a, vs, vs4, far_side_wrap, factor);
    if quadrant != Quadrant::All {
        if let Some((w1, w2)) = arc.interior {
            // A wrong-way wrap: the first or last surface segment turns back towards its end
            // point; OpenSim then wraps the far way round.
            let wrong = unit(p1 - r1).dot(&unit(w1 - r1)).re() > 0.0
                || unit(p2 - r2).dot(&unit(w2 - r2)).re() > 0.0;
            if wrong {
                far_side_wrap = true;
                arc = ellipsoid_arc(r1, r2, a, vs, vs4, far_side_wrap, factor);
            }
        }
    }
    let inv = T::from_f64(1.0 / factor);
    (
        WrapAction::Mandatory,
        Some(WrapContact {
            r1: r1 * inv,
            r2: r2 * inv,
            length: arc.length * inv,
        }),
    )
}

// ---------------------------------------------------------------------------------------------
// WrapTorus
// ---------------------------------------------------------------------------------------------

/// `WrapTorus`'s `CYL_LENGTH`: the local cylinder is effectively infinite.
const TORUS_CYLINDER_LENGTH: f64 = 10000.0;

/// Residual of `WrapTorus::calcCircleResids` (the derivative of the squared distance from
/// the point `p1 + u n` to the circle of radius `r` in z = 0) and its u-derivative.
fn circle_residual<T: Scalar>(p1: Vec3<T>, n: Vec3<T>, r: f64, u: T) -> (T, T) {
    let c2 = p1.dot(&n) * 2.0;
    let c3 = p1.x * n.x + p1.y * n.y;
    let c4 = n.x * n.x + n.y * n.y;
    let c5 = p1.x * p1.x + p1.y * p1.y;
    let s2 = u * u * c4 + c3 * u * 2.0 + c5;
    let s = s2.sqrt();
    let g = c4 * u * 2.0 + c3 * 2.0;
    let res = c2 + u * 2.0 - g * r / s;
    let dres = T::from_f64(2.0) - (c4 * 2.0 * r) / s + g * r * (c4 * u + c3) / (s2 * s);
    (res, dres)
}

/// The stationary point along the line from `p1` towards `p2` (distance u from p1) of the
/// distance to the centre circle, started at u = 0 as OpenSim's `lmdif` call is: damped
/// Newton steps with lmdif's initial step bound (0.2 in its scaled norm), then one Newton
/// step on the duals (implicit-function derivative).
fn circle_closest_parameter<T: Scalar>(p1: Vec3<T>, n: Vec3<T>, r: f64) -> T {
    let p1r = p1.re();
    let nr = n.re();
    let (_, j0) = circle_residual(p1r, nr, r, 0.0);
    let mut bound = 0.2 / j0.abs().max(f64::MIN_POSITIVE);
    let mut u = 0.0;
    for _ in 0..200 {
        let (f, df) = circle_residual(p1r, nr, r, u);
        if f == 0.0 || df == 0.0 || !df.is_finite() {
            break;
        }
        let mut step = -f / df;
        if step.abs() > bound {
            step = step.signum() * bound;
        }
        let (f_new, _) = circle_residual(p1r, nr, r, u + step);
        if f_new.abs() < f.abs() {
            u += step;
            bound *= 2.0;
        } else {
            bound *= 0.25;
        }
        if step.abs() <= 1e-15 * (1.0 + u.abs()) {
            break;
        }
    }
    let (f, df) = circle_residual(p1, n, r, T::from_f64(u));
    T::from_f64(u) - f / df.re()
}

fn torus<T: Scalar>(
    p1: Vec3<T>,
    p2: Vec3<T>,
    inner_radius: f64,
    outer_radius: f64,
    quadrant: Quadrant,
    several_wraps: bool,
) -> WrapOutcome<T> {
    // `WrapTorus::findClosestPoint`: closest approach of the line to the centre circle,
    // searched from each end, then the better (or the allowed) one.
    let circle_distance = |x: &Vec3<T>| {
        (x.norm_squared().re() + outer_radius * outer_radius
            - 2.0 * outer_radius * (x.x * x.x + x.y * x.y).re().sqrt())
        .sqrt()
    };
    let n12 = unit(p2 - p1);
    let a1 = p1 + n12 * circle_closest_parameter(p1, n12, outer_radius);
    let a2 = p2 - n12 * circle_closest_parameter(p2, -n12, outer_radius);
    let d1 = circle_distance(&a1);
    let d2 = circle_distance(&a2);
    let use_first = match quadrant {
        Quadrant::All => d1 < d2,
        Quadrant::Half { axis, sign } => {
            let on1 = dsign(a1[axis].re()) == sign;
            let on2 = dsign(a2[axis].re()) == sign;
            match (on1, on2) {
                (true, true) => d1 < d2,
                (true, false) => true,
                (false, true) => false,
                (false, false) => return (WrapAction::NoWrap, None),
            }
        }
    };
    let a = if use_first { a1 } else { a2 };
    let mag = (a.x * a.x + a.y * a.y).sqrt();
    let centre = Vec3::new(
        a.x * outer_radius / mag,
        a.y * outer_radius / mag,
        T::zero(),
    );
    // A cylinder of the tube radius at that circle point, its x axis towards the torus centre
    // and its axis tangent to the circle; wrapping on its +x side.
    let x_axis = unit(-centre);
    let y_axis = vconst::<T>(0.0, 0.0, -1.0);
    let z_axis = x_axis.cross(&y_axis);
    let cyl_from_torus = Mat3::from_rows([
        [x_axis.x, x_axis.y, x_axis.z],
        [y_axis.x, y_axis.y, y_axis.z],
        [z_axis.x, z_axis.y, z_axis.z],
    ]);
    let to_cyl = |p: Vec3<T>| cyl_from_torus.mul_vec(&(p - centre));
    let (_, contact) = cylinder(
        to_cyl(p1),
        to_cyl(p2),
        inner_radius,
        TORUS_CYLINDER_LENGTH,
        Quadrant::Half { axis: 0, sign: 1 },
        several_wraps,
    );
    let to_torus = |p: Vec3<T>| cyl_from_torus.tr_mul_vec(&p) + centre;
    // OpenSim reports `wrapped` whatever the cylinder found; without a contact the caller
    // keeps the straight segment.
    (
        WrapAction::Wrapped,
        contact.map(|c| WrapContact {
            r1: to_torus(c.r1),
            r2: to_torus(c.r2),
            length: c.length,
        }),
    )
}

/// Parse and check one `PathWrap` of a muscle (its object's quadrant and shape, its method).
pub(crate) fn check_settings(
    muscle: &str,
    wrap: &str,
    quadrant: &str,
    method: &str,
    shape: &WrapShape,
) -> Result<(Quadrant, WrapMethod), PathError> {
    let bad = |what: String| PathError::BadWrap {
        muscle: muscle.to_string(),
        wrap: wrap.to_string(),
        what,
    };
    let q =
        Quadrant::parse(quadrant).ok_or_else(|| bad(format!("unknown quadrant `{quadrant}`")))?;
    let m = WrapMethod::parse(method).ok_or_else(|| bad(format!("unknown method `{method}`")))?;
    validate_shape(shape).map_err(bad)?;
    Ok((q, m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use spatial::Dual;

    /// A planar wrap over a cylinder about z is the exact tangent–arc–tangent path:
    /// √(d1² − R²) + R·θ + √(d2² − R²), θ the arc between the tangent points (1e-12 m).
    #[test]
    fn planar_cylinder_wrap_is_tangent_arc_tangent() {
        let r = 0.03;
        let p1 = Vec3::new(0.05, 0.12, 0.0);
        let p2 = Vec3::new(-0.02, -0.1, 0.0);
        let (action, c) = cylinder(p1, p2, r, 0.5, Quadrant::All, false);
        assert_eq!(action, WrapAction::Mandatory);
        let c = c.unwrap();
        let (d1, d2) = (p1.norm(), p2.norm());
        let phi = (p1.dot(&p2) / (d1 * d2)).acos();
        let arc = r * (phi - (r / d1).acos() - (r / d2).acos());
        let exact = (d1 * d1 - r * r).sqrt() + (d2 * d2 - r * r).sqrt() + arc;
        let total = (p1 - c.r1).norm() + c.length + (c.r2 - p2).norm();
        assert!((total - exact).abs() < 1e-12, "{total} vs {exact}");
        let on_surface = |p: Vec3<f64>| (p.x.hypot(p.y) - r).abs() < 1e-12;
        assert!(on_surface(c.r1) && on_surface(c.r2));
    }

    /// A great-circle wrap over a sphere: tangent lengths √(d² − R²) and arc R·θ (1e-12 m).
    #[test]
    fn sphere_wrap_is_a_great_circle() {
        let r = 0.03;
        let p1 = Vec3::new(0.05, 0.1, 0.01);
        let p2 = Vec3::new(-0.01, -0.1, -0.02);
        let (action, c) = sphere(p1, p2, r, Quadrant::All);
        assert_eq!(action, WrapAction::Wrapped);
        let c = c.unwrap();
        let (d1, d2) = (p1.norm(), p2.norm());
        let phi = (p1.dot(&p2) / (d1 * d2)).acos();
        let arc = r * (phi - (r / d1).acos() - (r / d2).acos());
        let exact = (d1 * d1 - r * r).sqrt() + (d2 * d2 - r * r).sqrt() + arc;
        let total = (p1 - c.r1).norm() + c.length + (c.r2 - p2).norm();
        assert!((total - exact).abs() < 1e-12, "{total} vs {exact}");
    }

    /// An ellipsoid with equal semi-axes is a sphere: OpenSim's numerical ellipsoid path (any
    /// method) must then give the great-circle length, within its 1 mm polyline sampling and
    /// 1e-8 residual tolerance (2e-5 m here).
    #[test]
    fn round_ellipsoid_matches_sphere() {
        let r = 0.03;
        let p1 = Vec3::new(0.05, 0.1, 0.01);
        let p2 = Vec3::new(-0.01, -0.1, -0.02);
        let (_, s) = sphere(p1, p2, r, Quadrant::All);
        let s = s.unwrap();
        let sphere_total = (p1 - s.r1).norm() + s.length + (s.r2 - p2).norm();
        for method in [WrapMethod::Hybrid, WrapMethod::Midpoint, WrapMethod::Axial] {
            let (action, c) = ellipsoid(p1, p2, Vec3::new(r, r, r), Quadrant::All, method);
            assert_eq!(action, WrapAction::Mandatory);
            let c = c.unwrap();
            let total = (p1 - c.r1).norm() + c.length + (c.r2 - p2).norm();
            assert!(
                (total - sphere_total).abs() < 2e-5,
                "{method:?}: {total} vs {sphere_total}"
            );
        }
    }

    /// Duals through each shape equal central differences of the f64 path length with respect
    /// to the end point p1 (h = 1e-7, tolerance 1e-6: away from switching points the length is
    /// smooth; the ellipsoid's iterations stop at a 1e-8 residual).
    #[test]
    fn dual_derivatives_match_finite_differences() {
        let shapes = [
            (
                WrapShape::Cylinder {
                    radius: 0.03,
                    length: 0.5,
                },
                Quadrant::All,
            ),
            (
                WrapShape::Cylinder {
                    radius: 0.03,
                    length: 0.5,
                },
                Quadrant::Half { axis: 0, sign: 1 },
            ),
            (WrapShape::Sphere { radius: 0.03 }, Quadrant::All),
            (
                WrapShape::Ellipsoid {
                    dimensions: Vec3::new(0.03, 0.045, 0.04),
                },
                Quadrant::All,
            ),
            (
                WrapShape::Torus {
                    inner_radius: 0.01,
                    outer_radius: 0.04,
                },
                Quadrant::All,
            ),
        ];
        let p1 = Vec3::new(0.05, 0.1, 0.012);
        let p2 = Vec3::new(-0.02, -0.1, -0.02);
        for (shape, quadrant) in &shapes {
            let (q1, q2) = match shape {
                // Through the ring, close to its tube.
                WrapShape::Torus { .. } => {
                    (Vec3::new(0.03, 0.004, 0.1), Vec3::new(0.034, -0.002, -0.1))
                }
                _ => (p1, p2),
            };
            let total = |p: Vec3<f64>| {
                let (_, c) = wrap_line(shape, *quadrant, WrapMethod::Hybrid, false, p, q2);
                let c = c.expect("wraps");
                (p - c.r1).norm() + c.length + (c.r2 - q2).norm()
            };
            let pd = Vec3::new(
                Dual::<3>::variable(q1.x, 0),
                Dual::variable(q1.y, 1),
                Dual::variable(q1.z, 2),
            );
            let (_, c) = wrap_line(
                shape,
                *quadrant,
                WrapMethod::Hybrid,
                false,
                pd,
                Vec3::from_f64(q2),
            );
            let c = c.unwrap();
            let l = (pd - c.r1).norm() + c.length + (c.r2 - Vec3::from_f64(q2)).norm();
            assert!((l.re - total(q1)).abs() < 1e-14);
            let h = 1e-7;
            for k in 0..3 {
                let (mut a, mut b) = (q1, q1);
                a[k] += h;
                b[k] -= h;
                let fd = (total(a) - total(b)) / (2.0 * h);
                assert!(
                    (l.eps[k] - fd).abs() < 1e-6,
                    "{shape:?} {k}: {} vs {fd}",
                    l.eps[k]
                );
            }
        }
    }
}
