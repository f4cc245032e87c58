use crate::{Mat3, Scalar, Vec3};
use std::ops::{Add, AddAssign, Neg, Sub, SubAssign};

/// A spatial motion vector (twist or its rate): angular part first, linear part second.
/// The linear part is the velocity of the point at the expressing frame's origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion<T> {
    pub angular: Vec3<T>,
    pub linear: Vec3<T>,
}

/// A spatial force vector (wrench): moment first (about the expressing frame's origin),
/// force second.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force<T> {
    pub angular: Vec3<T>,
    pub linear: Vec3<T>,
}

impl<T: Scalar> Motion<T> {
    #[inline(always)]
    pub fn new(angular: Vec3<T>, linear: Vec3<T>) -> Self {
        Self { angular, linear }
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self::new(Vec3::zero(), Vec3::zero())
    }
    pub fn scale(&self, s: T) -> Self {
        Self::new(self.angular.scale(s), self.linear.scale(s))
    }
    /// Spatial cross product for motions, `self ×ₘ m` (Featherstone's `crm`).
    #[inline(always)]
    pub fn cross_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion::new(
            self.angular.cross(&m.angular),
            self.angular.cross(&m.linear) + self.linear.cross(&m.angular),
        )
    }
    /// Spatial cross product for forces, `self ×* f` (Featherstone's `crf`).
    #[inline(always)]
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force::new(
            self.angular.cross(&f.angular) + self.linear.cross(&f.linear),
            self.angular.cross(&f.linear),
        )
    }
    pub fn to_array(&self) -> [T; 6] {
        [
            self.angular.x,
            self.angular.y,
            self.angular.z,
            self.linear.x,
            self.linear.y,
            self.linear.z,
        ]
    }
}

impl<T: Scalar> Force<T> {
    #[inline(always)]
    pub fn new(angular: Vec3<T>, linear: Vec3<T>) -> Self {
        Self { angular, linear }
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self::new(Vec3::zero(), Vec3::zero())
    }
    /// The power `f · m`.
    #[inline(always)]
    pub fn dot(&self, m: &Motion<T>) -> T {
        self.angular.dot(&m.angular) + self.linear.dot(&m.linear)
    }
    /// A pure force `f` acting at point `p` (both in the expressing frame), as a wrench about
    /// the frame's origin.
    pub fn from_point_force(p: &Vec3<T>, f: &Vec3<T>) -> Self {
        Self::new(p.cross(f), *f)
    }
}

/// A rigid-body spatial inertia: mass, centre of mass `com` and rotational inertia about the
/// centre of mass, all in the body frame (OpenSim's `mass`, `mass_center`, `inertia`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inertia<T> {
    pub mass: T,
    pub com: Vec3<T>,
    pub inertia_about_com: Mat3<T>,
}

impl<T: Scalar> Inertia<T> {
    /// The momentum `I · v` of a body moving with spatial velocity `v` (body frame).
    #[inline(always)]
    pub fn mul_motion(&self, v: &Motion<T>) -> Force<T> {
        // Linear momentum m (v_o + ω × c); angular about origin: I_c ω + c × h.
        let h = (v.linear + v.angular.cross(&self.com)).scale(self.mass);
        let ang = self.inertia_about_com.mul_vec(&v.angular) + self.com.cross(&h);
        Force::new(ang, h)
    }
}

macro_rules! spatial_ops {
    ($t:ident) => {
        impl<T: Scalar> Add for $t<T> {
            type Output = Self;
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                Self::new(self.angular + o.angular, self.linear + o.linear)
            }
        }
        impl<T: Scalar> Sub for $t<T> {
            type Output = Self;
            #[inline(always)]
            fn sub(self, o: Self) -> Self {
                Self::new(self.angular - o.angular, self.linear - o.linear)
            }
        }
        impl<T: Scalar> Neg for $t<T> {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                Self::new(-self.angular, -self.linear)
            }
        }
        impl<T: Scalar> AddAssign for $t<T> {
            #[inline(always)]
            fn add_assign(&mut self, o: Self) {
                self.angular += o.angular;
                self.linear += o.linear;
            }
        }
        impl<T: Scalar> SubAssign for $t<T> {
            #[inline(always)]
            fn sub_assign(&mut self, o: Self) {
                self.angular -= o.angular;
                self.linear -= o.linear;
            }
        }
    };
}
spatial_ops!(Motion);
spatial_ops!(Force);
