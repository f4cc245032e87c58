use crate::{Scalar, Vec3};
use std::ops::{Add, Mul, Sub};

/// A 3×3 matrix, row-major (`m[row][col]`): rotations and inertia tensors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mat3<T> {
    pub m: [[T; 3]; 3],
}

impl<T: Scalar> Mat3<T> {
    #[inline(always)]
    pub const fn from_rows(m: [[T; 3]; 3]) -> Self {
        Self { m }
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self {
            m: [[T::zero(); 3]; 3],
        }
    }
    #[inline(always)]
    pub fn identity() -> Self {
        let mut r = Self::zero();
        for i in 0..3 {
            r.m[i][i] = T::one();
        }
        r
    }
    /// The constant matrix `a` (derivative parts zero).
    pub fn from_f64(a: &Mat3<f64>) -> Self {
        let mut r = Self::zero();
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] = T::from_f64(a.m[i][j]);
            }
        }
        r
    }
    /// The value part (drops derivatives).
    pub fn re(&self) -> Mat3<f64> {
        let mut r = Mat3::<f64>::zero();
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] = self.m[i][j].re();
            }
        }
        r
    }
    /// A symmetric matrix from its six distinct entries (OpenSim's inertia order:
    /// xx, yy, zz, xy, xz, yz).
    pub fn symmetric(xx: T, yy: T, zz: T, xy: T, xz: T, yz: T) -> Self {
        Self::from_rows([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    }
    pub fn diagonal(d: Vec3<T>) -> Self {
        let mut r = Self::zero();
        r.m[0][0] = d.x;
        r.m[1][1] = d.y;
        r.m[2][2] = d.z;
        r
    }
    #[inline(always)]
    pub fn transpose(&self) -> Self {
        let m = &self.m;
        Self::from_rows([
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ])
    }
    #[inline(always)]
    pub fn mul_vec(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = &self.m;
        Vec3::new(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }
    /// `selfᵀ · v` without forming the transpose.
    #[inline(always)]
    pub fn tr_mul_vec(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = &self.m;
        Vec3::new(
            m[0][0] * v.x + m[1][0] * v.y + m[2][0] * v.z,
            m[0][1] * v.x + m[1][1] * v.y + m[2][1] * v.z,
            m[0][2] * v.x + m[1][2] * v.y + m[2][2] * v.z,
        )
    }
    #[inline(always)]
    pub fn mul_mat(&self, o: &Self) -> Self {
        let mut r = Self::zero();
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] =
                    self.m[i][0] * o.m[0][j] + self.m[i][1] * o.m[1][j] + self.m[i][2] * o.m[2][j];
            }
        }
        r
    }
    pub fn scale(&self, s: T) -> Self {
        let mut r = *self;
        for row in r.m.iter_mut() {
            for e in row.iter_mut() {
                *e *= s;
            }
        }
        r
    }
    pub fn column(&self, j: usize) -> Vec3<T> {
        Vec3::new(self.m[0][j], self.m[1][j], self.m[2][j])
    }
    /// `self · v` for a constant vector `v`: half the dual-number work of [`Mat3::mul_vec`].
    #[inline(always)]
    pub fn mul_vec_f64(&self, v: &Vec3<f64>) -> Vec3<T> {
        let m = &self.m;
        Vec3::new(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }
    /// `self · o` for a constant matrix `o`.
    #[inline(always)]
    pub fn mul_mat_f64(&self, o: &Mat3<f64>) -> Self {
        let mut r = Self::zero();
        for i in 0..3 {
            for j in 0..3 {
                r.m[i][j] =
                    self.m[i][0] * o.m[0][j] + self.m[i][1] * o.m[1][j] + self.m[i][2] * o.m[2][j];
            }
        }
        r
    }
    /// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
    pub fn skew(v: &Vec3<T>) -> Self {
        let z = T::zero();
        Self::from_rows([[z, -v.z, v.y], [v.z, z, -v.x], [-v.y, v.x, z]])
    }
    /// The rotation by `angle` (rad) about the unit `axis` (Rodrigues' formula).
    pub fn from_axis_angle(axis: &Vec3<T>, angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        let t = T::one() - c;
        let (x, y, z) = (axis.x, axis.y, axis.z);
        Self::from_rows([
            [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
        ])
    }
    /// Elementary rotation about x by `angle` (rad).
    pub fn rot_x(angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        let (z, o) = (T::zero(), T::one());
        Self::from_rows([[o, z, z], [z, c, -s], [z, s, c]])
    }
    /// Elementary rotation about y by `angle` (rad).
    pub fn rot_y(angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        let (z, o) = (T::zero(), T::one());
        Self::from_rows([[c, z, s], [z, o, z], [-s, z, c]])
    }
    /// Elementary rotation about z by `angle` (rad).
    pub fn rot_z(angle: T) -> Self {
        let (s, c) = angle.sin_cos();
        let (z, o) = (T::zero(), T::one());
        Self::from_rows([[c, -s, z], [s, c, z], [z, z, o]])
    }
    /// Body-fixed X-Y-Z Euler angles (rad), Simbody's `setRotationToBodyFixedXYZ` — the
    /// convention of OpenSim's `orientation` and `orientation_in_parent` properties:
    /// `R = Rx(a) · Ry(b) · Rz(c)`.
    pub fn from_body_fixed_xyz(a: T, b: T, c: T) -> Self {
        Self::rot_x(a)
            .mul_mat(&Self::rot_y(b))
            .mul_mat(&Self::rot_z(c))
    }
    /// The body-fixed X-Y-Z Euler angles of a rotation (inverse of
    /// [`Mat3::from_body_fixed_xyz`]; `b` in [−π/2, π/2]).
    pub fn to_body_fixed_xyz(&self) -> Vec3<T> {
        let m = &self.m;
        let b = m[0][2].asin();
        let a = (-m[1][2]).atan2(m[2][2]);
        let c = (-m[0][1]).atan2(m[0][0]);
        Vec3::new(a, b, c)
    }
}

impl Mat3<f64> {
    /// A constant matrix times a generic vector (e.g. a body's inertia times a dual ω).
    #[inline(always)]
    pub fn mul_generic<T: Scalar>(&self, v: &Vec3<T>) -> Vec3<T> {
        let m = &self.m;
        Vec3::new(
            v.x * m[0][0] + v.y * m[0][1] + v.z * m[0][2],
            v.x * m[1][0] + v.y * m[1][1] + v.z * m[1][2],
            v.x * m[2][0] + v.y * m[2][1] + v.z * m[2][2],
        )
    }
}

impl<T: Scalar> Add for Mat3<T> {
    type Output = Self;
    fn add(mut self, o: Self) -> Self {
        for i in 0..3 {
            for j in 0..3 {
                self.m[i][j] += o.m[i][j];
            }
        }
        self
    }
}
impl<T: Scalar> Sub for Mat3<T> {
    type Output = Self;
    fn sub(mut self, o: Self) -> Self {
        for i in 0..3 {
            for j in 0..3 {
                self.m[i][j] -= o.m[i][j];
            }
        }
        self
    }
}
impl<T: Scalar> Mul<Vec3<T>> for Mat3<T> {
    type Output = Vec3<T>;
    #[inline(always)]
    fn mul(self, v: Vec3<T>) -> Vec3<T> {
        self.mul_vec(&v)
    }
}
impl<T: Scalar> Mul for Mat3<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.mul_mat(&o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_fixed_xyz_round_trip_and_orthogonality() {
        let (a, b, c) = (0.3, -0.7, 1.9);
        let r = Mat3::<f64>::from_body_fixed_xyz(a, b, c);
        let rrt = r.mul_mat(&r.transpose());
        for i in 0..3 {
            for j in 0..3 {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((rrt.m[i][j] - e).abs() < 1e-14);
            }
        }
        let e = r.to_body_fixed_xyz();
        assert!((e.x - a).abs() < 1e-12 && (e.y - b).abs() < 1e-12 && (e.z - c).abs() < 1e-12);
        let axis = Vec3::new(1.0, 2.0, -0.5).normalize();
        let ra = Mat3::from_axis_angle(&axis, 0.8);
        // The axis is a fixed point of its rotation.
        let v = ra.mul_vec(&axis);
        assert!((v - axis).norm() < 1e-14);
        // The mixed constant/generic products equal the generic ones.
        let d = Mat3::<crate::Dual<1>>::from_f64(&r);
        let w = Vec3::new(0.3, -1.0, 2.0);
        assert!((d.mul_vec_f64(&w).re() - r.mul_vec(&w)).norm() < 1e-15);
        assert!(
            (r.mul_generic(&Vec3::<crate::Dual<1>>::from_f64(w)).re() - r.mul_vec(&w)).norm()
                < 1e-15
        );
        let rr = d.mul_mat_f64(&ra).re() - r.mul_mat(&ra);
        assert!(rr.m.iter().flatten().all(|e| e.abs() < 1e-15));
        let rx = Mat3::from_axis_angle(&Vec3::new(1.0, 0.0, 0.0), 0.4);
        assert!((rx.m[2][1] - Mat3::<f64>::rot_x(0.4).m[2][1]).abs() < 1e-15);
    }
}
