use crate::{Force, Mat3, Motion, Scalar, Vec3};

/// A rigid transform `b_from_a`: `p_in_b = rotation · p_in_a + translation`.
///
/// `translation` is the origin of frame a expressed in frame b; `rotation`'s columns are a's
/// axes expressed in b.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Transform<T> {
    pub rotation: Mat3<T>,
    pub translation: Vec3<T>,
}

impl<T: Scalar> Transform<T> {
    pub fn new(rotation: Mat3<T>, translation: Vec3<T>) -> Self {
        Self {
            rotation,
            translation,
        }
    }
    pub fn identity() -> Self {
        Self::new(Mat3::identity(), Vec3::zero())
    }
    pub fn from_f64(t: &Transform<f64>) -> Self {
        Self::new(Mat3::from_f64(&t.rotation), Vec3::from_f64(t.translation))
    }
    pub fn re(&self) -> Transform<f64> {
        Transform::new(self.rotation.re(), self.translation.re())
    }
    /// `c_from_a = self(c_from_b) ∘ b_from_a`.
    #[inline(always)]
    pub fn compose(&self, b_from_a: &Self) -> Self {
        Self::new(
            self.rotation.mul_mat(&b_from_a.rotation),
            self.rotation.mul_vec(&b_from_a.translation) + self.translation,
        )
    }
    /// `self ∘ b_from_a` for a constant `b_from_a` (a fixed offset frame).
    #[inline(always)]
    pub fn compose_f64(&self, b_from_a: &Transform<f64>) -> Self {
        Self::new(
            self.rotation.mul_mat_f64(&b_from_a.rotation),
            self.rotation.mul_vec_f64(&b_from_a.translation) + self.translation,
        )
    }
    /// A constant point of frame a, expressed in b.
    #[inline(always)]
    pub fn apply_point_f64(&self, p_in_a: &Vec3<f64>) -> Vec3<T> {
        self.rotation.mul_vec_f64(p_in_a) + self.translation
    }
    /// `a_from_b` for `self = b_from_a`.
    #[inline(always)]
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.transpose();
        Self::new(rt, -rt.mul_vec(&self.translation))
    }
    /// A point of frame a, expressed in b.
    #[inline(always)]
    pub fn apply_point(&self, p_in_a: &Vec3<T>) -> Vec3<T> {
        self.rotation.mul_vec(p_in_a) + self.translation
    }
    /// A free vector (direction) of frame a, expressed in b.
    #[inline(always)]
    pub fn apply_vector(&self, v_in_a: &Vec3<T>) -> Vec3<T> {
        self.rotation.mul_vec(v_in_a)
    }
    /// A point of frame b, expressed in a (`self⁻¹ · p`).
    #[inline(always)]
    pub fn inverse_apply_point(&self, p_in_b: &Vec3<T>) -> Vec3<T> {
        self.rotation.tr_mul_vec(&(*p_in_b - self.translation))
    }
    /// A spatial motion given in frame a (about a's origin), expressed in b (about b's origin).
    #[inline(always)]
    pub fn act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let w = self.rotation.mul_vec(&m.angular);
        let v = self.rotation.mul_vec(&m.linear) + self.translation.cross(&w);
        Motion::new(w, v)
    }
    /// A spatial motion given in frame b, expressed in a (the inverse action).
    #[inline(always)]
    pub fn inv_act_motion(&self, m: &Motion<T>) -> Motion<T> {
        let w = self.rotation.tr_mul_vec(&m.angular);
        let v = self
            .rotation
            .tr_mul_vec(&(m.linear - self.translation.cross(&m.angular)));
        Motion::new(w, v)
    }
    /// A spatial force given in frame a (moment about a's origin), expressed in b.
    #[inline(always)]
    pub fn act_force(&self, f: &Force<T>) -> Force<T> {
        let lin = self.rotation.mul_vec(&f.linear);
        let ang = self.rotation.mul_vec(&f.angular) + self.translation.cross(&lin);
        Force::new(ang, lin)
    }
    /// A spatial force given in frame b, expressed in a (the inverse action).
    #[inline(always)]
    pub fn inv_act_force(&self, f: &Force<T>) -> Force<T> {
        let lin = self.rotation.tr_mul_vec(&f.linear);
        let ang = self
            .rotation
            .tr_mul_vec(&(f.angular - self.translation.cross(&f.linear)));
        Force::new(ang, lin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Power is frame-invariant: f·m is the same in every frame (a defining identity of the
    /// motion/force duality).
    #[test]
    fn power_is_invariant_and_inverse_undoes() {
        let x = Transform::new(
            Mat3::<f64>::from_body_fixed_xyz(0.2, -0.4, 1.1),
            Vec3::new(0.3, -1.2, 0.5),
        );
        let m = Motion::new(Vec3::new(0.1, 2.0, -0.3), Vec3::new(1.5, 0.2, 0.7));
        let f = Force::new(Vec3::new(-0.4, 0.9, 2.2), Vec3::new(3.0, -1.0, 0.25));
        let p0 = f.dot(&m);
        let p1 = x.act_force(&f).dot(&x.act_motion(&m));
        assert!((p0 - p1).abs() < 1e-12);
        let back = x.inv_act_motion(&x.act_motion(&m));
        assert!(
            (back.angular - m.angular).norm() < 1e-14 && (back.linear - m.linear).norm() < 1e-14
        );
        let backf = x.inv_act_force(&x.act_force(&f));
        assert!((backf.angular - f.angular).norm() < 1e-14);
        let p = Vec3::new(0.7, 0.1, -0.2);
        let q = x.inverse().apply_point(&x.apply_point(&p));
        assert!((q - p).norm() < 1e-14);
        assert!((x.inverse_apply_point(&x.apply_point(&p)) - p).norm() < 1e-14);
        let y = Transform::new(
            Mat3::<f64>::from_body_fixed_xyz(-0.3, 0.5, 0.2),
            Vec3::new(0.1, 0.0, 2.0),
        );
        let a = x.compose(&y);
        let b = x.compose_f64(&y);
        assert!(
            (a.translation - b.translation).norm() < 1e-15
                && (x.apply_point_f64(&p) - x.apply_point(&p)).norm() < 1e-15
        );
    }
}
