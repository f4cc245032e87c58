//! Reverse-mode differentiation on a per-thread tape, over forward-mode duals: exact
//! Hessian–matrix products of any function written over [`Scalar`].
//!
//! A [`Rev`] carries a value of type `Dual<TAPE_LANES>` and the index of the tape node that
//! produced it. Every elementary operation records its local partial derivatives, themselves
//! duals, on the current thread's tape. A reverse sweep ([`adjoints`]) from weighted outputs
//! then yields, at each input node, the gradient of the weighted sum `L = Σ wₒ fₒ` in the real
//! parts and `∇²L · S` in the dual lanes, where `S` is the seed matrix placed in the inputs'
//! dual lanes ("forward-over-reverse", Griewank and Walther, *Evaluating Derivatives*, 2nd ed.,
//! ch. 5). The cost of one sweep is a small multiple of one dual evaluation, independent of the
//! number of inputs; a dense `n × n` Hessian takes `n / TAPE_LANES` sweeps, where nested forward
//! mode takes `n² / TAPE_LANES`.
//!
//! Constants (values made by [`Scalar::from_f64`]) are not recorded, and `x ± c` shares `x`'s
//! node (its partial is 1), so the tape holds only the operations that depend on an input.
//! Control flow follows the real parts, so the tape is exact where the function is smooth.
//!
//! ```
//! use spatial::tape::{self, Rev, TAPE_LANES};
//! use spatial::{Dual, Scalar};
//! // f(x, y) = x² y: ∇²f = [[2y, 2x], [2x, 0]].
//! tape::clear();
//! let x = tape::input(Dual::variable(3.0, 0));
//! let y = tape::input(Dual::variable(2.0, 1));
//! let f = x * x * y;
//! let mut adj = Vec::new();
//! tape::adjoints(&[(f, 1.0)], &mut adj);
//! let (gx, gy) = (adj[x.node() as usize], adj[y.node() as usize]);
//! assert_eq!((gx.re, gy.re), (12.0, 9.0)); // the gradient (2xy, x²)
//! assert_eq!((gx.eps[0], gx.eps[1], gy.eps[0], gy.eps[1]), (4.0, 6.0, 6.0, 0.0));
//! # let _ = TAPE_LANES;
//! ```

use crate::scalar::{Dual, Scalar};
use std::cell::RefCell;
use std::fmt;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// Seed directions carried by every tape value (columns of `S` per sweep).
pub const TAPE_LANES: usize = 16;
type D = Dual<TAPE_LANES>;

/// No node: the value is a constant.
const NONE: u32 = u32::MAX;

/// One recorded operation: up to two parents, and per parent its partial derivative, either a
/// constant (`dual == NONE`: the partial is `constant`) or a dual in the tape's pool. Most
/// operations of spatial algebra are sums and scalings, whose partials are constants, so the
/// node stays 32 bytes and the reverse sweep scales by a real number there.
#[derive(Clone, Copy)]
struct Node {
    parent: [u32; 2],
    dual: [u32; 2],
    constant: [f64; 2],
}

/// The operations recorded on one thread and the pool of their dual partials.
#[derive(Default)]
struct Tape {
    nodes: Vec<Node>,
    pool: Vec<D>,
}

thread_local! {
    static TAPE: RefCell<Tape> = RefCell::new(Tape::default());
}

/// A partial derivative as recorded: a constant or a dual.
#[derive(Clone, Copy)]
enum Partial {
    Constant(f64),
    Dual(D),
}

impl Partial {
    #[inline(always)]
    fn of(d: D) -> Self {
        if d.eps.iter().all(|&e| e == 0.0) {
            Partial::Constant(d.re)
        } else {
            Partial::Dual(d)
        }
    }
}

#[inline(always)]
fn record(a: u32, da: Partial, b: u32, db: Partial) -> u32 {
    TAPE.with(|t| {
        let mut t = t.borrow_mut();
        let mut node = Node {
            parent: [a, b],
            dual: [NONE; 2],
            constant: [0.0; 2],
        };
        for (k, p) in [da, db].into_iter().enumerate() {
            match p {
                Partial::Constant(c) => node.constant[k] = c,
                Partial::Dual(d) => {
                    node.dual[k] = t.pool.len() as u32;
                    t.pool.push(d);
                }
            }
        }
        let n = t.nodes.len() as u32;
        t.nodes.push(node);
        n
    })
}

/// Empties this thread's tape (keeping its memory).
pub fn clear() {
    TAPE.with(|t| {
        let mut t = t.borrow_mut();
        t.nodes.clear();
        t.pool.clear();
    });
}

/// Nodes on this thread's tape.
pub fn len() -> usize {
    TAPE.with(|t| t.borrow().nodes.len())
}

/// A new independent input with value and seed lanes `v`.
pub fn input(v: D) -> Rev {
    Rev {
        v,
        node: record(NONE, ZERO, NONE, ZERO),
    }
}

/// The reverse sweep from `Σ w · output`: `adj[node]` (resized to the tape, zeroed first) is
/// ∂L/∂node in its real part and the lanes' directional derivatives of it. Constant outputs
/// contribute nothing.
pub fn adjoints(outputs: &[(Rev, f64)], adj: &mut Vec<D>) {
    TAPE.with(|t| {
        let t = t.borrow();
        let n = t.nodes.len();
        adj.clear();
        adj.resize(n, D::constant(0.0));
        for &(o, w) in outputs {
            if o.node != NONE {
                adj[o.node as usize].re += w;
            }
        }
        for k in (0..n).rev() {
            let g = adj[k];
            if g.re == 0.0 && g.eps.iter().all(|&e| e == 0.0) {
                continue;
            }
            let node = &t.nodes[k];
            for s in 0..2 {
                let p = node.parent[s];
                if p == NONE {
                    continue;
                }
                let a = &mut adj[p as usize];
                if node.dual[s] == NONE {
                    let c = node.constant[s];
                    a.re += c * g.re;
                    for (e, ge) in a.eps.iter_mut().zip(&g.eps) {
                        *e += c * ge;
                    }
                } else {
                    *a += t.pool[node.dual[s] as usize] * g;
                }
            }
        }
    });
}

/// A value on the tape: a dual number and the node that produced it.
#[derive(Clone, Copy)]
pub struct Rev {
    v: D,
    node: u32,
}

impl Rev {
    /// The tape node of this value (`u32::MAX` for a constant).
    pub fn node(&self) -> u32 {
        self.node
    }
    /// The value and its forward lanes.
    pub fn value(&self) -> D {
        self.v
    }
    #[inline(always)]
    fn constant(v: D) -> Self {
        Self { v, node: NONE }
    }
    /// `f(self)` with value `v` and partial `d`.
    #[inline(always)]
    fn unary(self, v: D, d: D) -> Self {
        self.unary_partial(v, Partial::of(d))
    }
    #[inline(always)]
    fn unary_partial(self, v: D, d: Partial) -> Self {
        if self.node == NONE {
            Self::constant(v)
        } else {
            Self {
                v,
                node: record(self.node, d, NONE, ZERO),
            }
        }
    }
    /// `f(self, o)` with value `v` and partials `da`, `db`.
    #[inline(always)]
    fn binary(self, o: Self, v: D, da: D, db: D) -> Self {
        match (self.node == NONE, o.node == NONE) {
            (true, true) => Self::constant(v),
            (false, true) => self.unary(v, da),
            (true, false) => o.unary(v, db),
            (false, false) => Self {
                v,
                node: record(self.node, Partial::of(da), o.node, Partial::of(db)),
            },
        }
    }
}

impl Default for Rev {
    fn default() -> Self {
        Self::constant(D::constant(0.0))
    }
}

impl fmt::Debug for Rev {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Rev({} @ {})", self.v.re, self.node)
    }
}

impl PartialEq for Rev {
    fn eq(&self, o: &Self) -> bool {
        self.v == o.v
    }
}

const ONE: D = D::constant(1.0);
const ZERO: Partial = Partial::Constant(0.0);

impl Add for Rev {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let v = self.v + o.v;
        match (self.node == NONE, o.node == NONE) {
            (true, true) => Self::constant(v),
            // x + c has x's partial 1: it can share x's node.
            (false, true) => Self { v, node: self.node },
            (true, false) => Self { v, node: o.node },
            (false, false) => Self {
                v,
                node: record(
                    self.node,
                    Partial::Constant(1.0),
                    o.node,
                    Partial::Constant(1.0),
                ),
            },
        }
    }
}

impl Sub for Rev {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let v = self.v - o.v;
        if o.node == NONE {
            Self { v, node: self.node }
        } else {
            self.binary(o, v, ONE, D::constant(-1.0))
        }
    }
}

impl Mul for Rev {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.binary(o, self.v * o.v, o.v, self.v)
    }
}

impl Div for Rev {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = ONE / o.v;
        let v = self.v * inv;
        self.binary(o, v, inv, -(v * inv))
    }
}

impl Neg for Rev {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.unary_partial(-self.v, Partial::Constant(-1.0))
    }
}

impl Add<f64> for Rev {
    type Output = Self;
    #[inline(always)]
    fn add(self, c: f64) -> Self {
        Self {
            v: self.v + c,
            node: self.node,
        }
    }
}

impl Sub<f64> for Rev {
    type Output = Self;
    #[inline(always)]
    fn sub(self, c: f64) -> Self {
        Self {
            v: self.v - c,
            node: self.node,
        }
    }
}

impl Mul<f64> for Rev {
    type Output = Self;
    #[inline(always)]
    fn mul(self, c: f64) -> Self {
        self.unary_partial(self.v * c, Partial::Constant(c))
    }
}

impl Div<f64> for Rev {
    type Output = Self;
    #[inline(always)]
    fn div(self, c: f64) -> Self {
        self.unary_partial(self.v / c, Partial::Constant(1.0 / c))
    }
}

macro_rules! assign_ops {
    ($($tr:ident $m:ident $op:ident;)*) => {$(
        impl $tr for Rev {
            #[inline(always)]
            fn $m(&mut self, o: Self) { *self = self.$op(o); }
        }
        impl $tr<f64> for Rev {
            #[inline(always)]
            fn $m(&mut self, o: f64) { *self = self.$op(o); }
        }
    )*};
}
assign_ops! {
    AddAssign add_assign add;
    SubAssign sub_assign sub;
    MulAssign mul_assign mul;
    DivAssign div_assign div;
}

impl Sum for Rev {
    fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
        iter.fold(Self::default(), |a, b| a + b)
    }
}

impl Scalar for Rev {
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        Self::constant(D::constant(v))
    }
    #[inline(always)]
    fn re(&self) -> f64 {
        self.v.re
    }
    #[inline(always)]
    fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.unary(s, c)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.unary(c, -s)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.unary(s, c), self.unary(c, -s))
    }
    #[inline(always)]
    fn tan(self) -> Self {
        let t = self.v.tan();
        self.unary(t, t * t + 1.0)
    }
    #[inline(always)]
    fn asin(self) -> Self {
        let d = ONE / (ONE - self.v * self.v).sqrt();
        self.unary(self.v.asin(), d)
    }
    #[inline(always)]
    fn acos(self) -> Self {
        let d = -(ONE / (ONE - self.v * self.v).sqrt());
        self.unary(self.v.acos(), d)
    }
    #[inline(always)]
    fn atan(self) -> Self {
        let d = ONE / (self.v * self.v + 1.0);
        self.unary(self.v.atan(), d)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // ∂/∂y = x / (x² + y²), ∂/∂x = −y / (x² + y²)
        let inv = ONE / (x.v * x.v + self.v * self.v);
        self.binary(x, self.v.atan2(x.v), x.v * inv, -(self.v * inv))
    }
    #[inline(always)]
    fn exp(self) -> Self {
        let e = self.v.exp();
        self.unary(e, e)
    }
    #[inline(always)]
    fn ln(self) -> Self {
        self.unary(self.v.ln(), ONE / self.v)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.unary(s, D::constant(0.5) / s)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        let t = self.v.tanh();
        self.unary(t, ONE - t * t)
    }
    #[inline(always)]
    fn powi(self, n: i32) -> Self {
        if n == 0 {
            return Self::from_f64(1.0);
        }
        let p = self.v.powi(n - 1);
        self.unary(p * self.v, p * n as f64)
    }
    #[inline(always)]
    fn powf(self, p: f64) -> Self {
        let q = self.v.powf(p - 1.0);
        self.unary(q * self.v, q * p)
    }
    #[inline(always)]
    fn is_finite(&self) -> bool {
        self.v.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A function using every elementary operation, with inputs in its smooth domain.
    fn f<T: Scalar>(z: &[T]) -> T {
        let (x, y, w) = (z[0], z[1], z[2]);
        let (s, c) = (x * 0.3).sin_cos();
        let a = (x * y).sin() + (y - 2.0).cos() * w + (x / (y + 3.0)).tan();
        let b = (w * 0.2).asin() + (x * 0.1).acos() * y + (y * w).atan();
        let d = y.atan2(x + 2.0) * (w * 0.5).exp() + (x * x + 1.0).ln() * w;
        let e = (y * y + w).sqrt() + (x - w).tanh() * y + x.powi(3) * w + (y + 1.5).powf(2.5);
        let g = -(s * c) / (w + 4.0) + (x - 1.0).abs() * w * 2.0 + y / (x + 4.0) * 3.0;
        a + b + d * e + g + x.sq()
    }

    #[test]
    fn hessian_of_every_operation_matches_central_differences_of_the_gradient() {
        let z0 = [0.7, 1.3, -0.4];
        let grad = |z: &[f64]| -> [f64; 3] {
            let zd: Vec<Dual<3>> = (0..3).map(|i| Dual::variable(z[i], i)).collect();
            f(&zd).eps
        };
        clear();
        let z: Vec<Rev> = (0..3).map(|i| input(Dual::variable(z0[i], i))).collect();
        let out = f(&z);
        let mut adj = Vec::new();
        adjoints(&[(out, 2.0)], &mut adj);
        let g0 = grad(&z0);
        for i in 0..3 {
            let a = adj[z[i].node() as usize];
            assert!((a.re - 2.0 * g0[i]).abs() < 1e-12 * (1.0 + g0[i].abs()));
            for j in 0..3 {
                let h = 1e-5;
                let mut zp = z0;
                let mut zm = z0;
                zp[j] += h;
                zm[j] -= h;
                let fd = 2.0 * (grad(&zp)[i] - grad(&zm)[i]) / (2.0 * h);
                let err = (a.eps[j] - fd).abs() / (1.0 + fd.abs());
                assert!(err < 1e-7, "H[{i}][{j}] = {} against {fd}", a.eps[j]);
            }
        }
        // Constants and x + c are not recorded.
        let before = len();
        let c = Rev::from_f64(2.0) * 3.0 + 1.0;
        let shifted = z[0] + 5.0;
        assert_eq!(
            (len(), c.node(), shifted.node()),
            (before, NONE, z[0].node())
        );
    }
}
