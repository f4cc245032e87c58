//! OpenSim's one-variable functions (`OpenSim/Common/*Function.cpp`, `SimmSpline.cpp`,
//! `NaturalCubicSpline.cpp`): value, first and second derivative, generic over the scalar.
//!
//! Coefficients are computed once in f64 at load; evaluation picks the interval from the value
//! part of `x`, so the dual parts carry the exact local polynomial derivative.

use spatial::Scalar;

/// A cubic spline in OpenSim's storage: on interval `i`, with `dx = x − x[i]`,
/// `y = y[i] + dx·(b[i] + dx·(c[i] + dx·d[i]))`; outside `[x[0], x[n−1]]` it continues linearly
/// with the end slope (as `SimmSpline::calcValue` and `NaturalCubicSpline::calcValue` do).
#[derive(Clone, Debug, PartialEq)]
pub struct CubicSpline {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

/// Smallest interval width (SimmSpline's `TINY_NUMBER`), guarding repeated knots.
const TINY_NUMBER: f64 = 1.0e-7;

/// Why a function's data is unusable.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FunctionError {
    #[error("x and y have different lengths ({nx} and {ny})")]
    LengthMismatch { nx: usize, ny: usize },
    #[error("needs at least {min} points, has {n}")]
    TooFewPoints { n: usize, min: usize },
    #[error("x values are not strictly increasing at index {index}")]
    NotIncreasing { index: usize },
    #[error("non-finite coefficient or point")]
    NonFinite,
    #[error("dimension {dimension} is outside 1..={MAX_POLYNOMIAL_DIMENSION}")]
    Dimension { dimension: usize },
    #[error("dimension {dimension} and order {order} need {expected} coefficients, has {n}")]
    CoefficientCount {
        dimension: usize,
        order: usize,
        expected: usize,
        n: usize,
    },
}

fn check_points(x: &[f64], y: &[f64], min: usize) -> Result<(), FunctionError> {
    if x.len() != y.len() {
        return Err(FunctionError::LengthMismatch {
            nx: x.len(),
            ny: y.len(),
        });
    }
    if x.len() < min {
        return Err(FunctionError::TooFewPoints { n: x.len(), min });
    }
    if x.iter().chain(y).any(|v| !v.is_finite()) {
        return Err(FunctionError::NonFinite);
    }
    if let Some(i) = x.windows(2).position(|w| w[1] <= w[0]) {
        return Err(FunctionError::NotIncreasing { index: i + 1 });
    }
    Ok(())
}

impl CubicSpline {
    /// OpenSim's `SimmSpline` (the Forsythe–Malcolm–Moler `spline` routine): the end conditions
    /// match the third derivative at each end to that of the cubic through the four end points.
    pub fn simm(x: Vec<f64>, y: Vec<f64>) -> Result<Self, FunctionError> {
        check_points(&x, &y, 2)?;
        let n = x.len();
        let (mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        if n == 2 {
            let t = (x[1] - x[0]).max(TINY_NUMBER);
            b[0] = (y[1] - y[0]) / t;
            b[1] = b[0];
            return Ok(Self { x, y, b, c, d });
        }
        let nm1 = n - 1;
        let nm2 = n - 2;
        d[0] = (x[1] - x[0]).max(TINY_NUMBER);
        c[1] = (y[1] - y[0]) / d[0];
        for i in 1..nm1 {
            d[i] = (x[i + 1] - x[i]).max(TINY_NUMBER);
            b[i] = 2.0 * (d[i - 1] + d[i]);
            c[i + 1] = (y[i + 1] - y[i]) / d[i];
            c[i] = c[i + 1] - c[i];
        }
        b[0] = -d[0];
        b[nm1] = -d[nm2];
        c[0] = 0.0;
        c[nm1] = 0.0;
        if n > 3 {
            let d31 = (x[3] - x[1]).max(TINY_NUMBER);
            let d20 = (x[2] - x[0]).max(TINY_NUMBER);
            let d1 = (x[nm1] - x[n - 3]).max(TINY_NUMBER);
            let d2 = (x[nm2] - x[n - 4]).max(TINY_NUMBER);
            let d30 = (x[3] - x[0]).max(TINY_NUMBER);
            let d3 = (x[nm1] - x[n - 4]).max(TINY_NUMBER);
            c[0] = c[2] / d31 - c[1] / d20;
            c[nm1] = c[nm2] / d1 - c[n - 3] / d2;
            c[0] = c[0] * d[0] * d[0] / d30;
            c[nm1] = -c[nm1] * d[nm2] * d[nm2] / d3;
        }
        for i in 1..n {
            let t = d[i - 1] / b[i - 1];
            b[i] -= t * d[i - 1];
            c[i] -= t * c[i - 1];
        }
        c[nm1] /= b[nm1];
        for j in 0..nm1 {
            let i = nm2 - j;
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i];
        }
        b[nm1] = (y[nm1] - y[nm2]) / d[nm2] + d[nm2] * (c[nm2] + 2.0 * c[nm1]);
        for i in 0..nm1 {
            b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i]);
            d[i] = (c[i + 1] - c[i]) / d[i];
            c[i] *= 3.0;
        }
        c[nm1] *= 3.0;
        d[nm1] = d[nm2];
        Ok(Self { x, y, b, c, d })
    }

    /// OpenSim's `NaturalCubicSpline`: zero second derivative at both ends.
    pub fn natural(x: Vec<f64>, y: Vec<f64>) -> Result<Self, FunctionError> {
        check_points(&x, &y, 2)?;
        let n = x.len();
        let (mut b, mut c, mut d) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        // Second derivatives m (m[0] = m[n-1] = 0) from the tridiagonal system (Thomas algorithm).
        let mut m = vec![0.0; n];
        if n > 2 {
            let k = n - 2;
            let mut diag = vec![0.0; k];
            let mut rhs = vec![0.0; k];
            for i in 0..k {
                diag[i] = 2.0 * (h[i] + h[i + 1]);
                rhs[i] = 6.0 * ((y[i + 2] - y[i + 1]) / h[i + 1] - (y[i + 1] - y[i]) / h[i]);
            }
            for i in 1..k {
                let w = h[i] / diag[i - 1];
                diag[i] -= w * h[i];
                rhs[i] -= w * rhs[i - 1];
            }
            m[k] = rhs[k - 1] / diag[k - 1];
            for i in (0..k - 1).rev() {
                m[i + 1] = (rhs[i] - h[i + 1] * m[i + 2]) / diag[i];
            }
        }
        for i in 0..n - 1 {
            b[i] = (y[i + 1] - y[i]) / h[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0;
            c[i] = m[i] / 2.0;
            d[i] = (m[i + 1] - m[i]) / (6.0 * h[i]);
        }
        let l = n - 2;
        b[n - 1] = b[l] + h[l] * (2.0 * c[l] + 3.0 * h[l] * d[l]);
        Ok(Self { x, y, b, c, d })
    }

    fn eval<T: Scalar>(&self, x: T) -> (T, T, T) {
        let n = self.x.len();
        let xr = x.re();
        if xr < self.x[0] {
            let dx = x - self.x[0];
            return (
                dx * self.b[0] + self.y[0],
                T::from_f64(self.b[0]),
                T::zero(),
            );
        }
        if xr > self.x[n - 1] {
            let dx = x - self.x[n - 1];
            return (
                dx * self.b[n - 1] + self.y[n - 1],
                T::from_f64(self.b[n - 1]),
                T::zero(),
            );
        }
        // Interval i with x[i] <= x <= x[i+1]; the last knot itself uses its own coefficients.
        let i = match self.x.partition_point(|&k| k <= xr) {
            0 => 0,
            p => (p - 1).min(n - 1),
        };
        let dx = x - self.x[i];
        let (b, c, d) = (self.b[i], self.c[i], self.d[i]);
        let value = dx * (dx * (dx * d + c) + b) + self.y[i];
        let d1 = dx * (dx * (3.0 * d) + 2.0 * c) + b;
        let d2 = dx * (6.0 * d) + 2.0 * c;
        (value, d1, d2)
    }
}

/// A function of one coordinate, as in an OpenSim `TransformAxis` or `MovingPathPoint`.
#[derive(Clone, Debug, PartialEq)]
pub enum Function {
    /// `Constant`: `value`.
    Constant(f64),
    /// `LinearFunction` with `coefficients = [slope, intercept]`.
    Linear { slope: f64, intercept: f64 },
    /// `PolynomialFunction`, coefficients from the highest order to the constant term.
    Polynomial(Vec<f64>),
    /// `SimmSpline`.
    SimmSpline(CubicSpline),
    /// `NaturalCubicSpline`.
    NaturalCubicSpline(CubicSpline),
    /// `PiecewiseLinearFunction`: linear interpolation, end slopes outside the range.
    PiecewiseLinear { x: Vec<f64>, y: Vec<f64> },
    /// `MultiplierFunction`: `scale · f(x)`.
    Multiplier { scale: f64, function: Box<Function> },
}

impl Function {
    /// `(f(x), f'(x), f''(x))`.
    pub fn eval<T: Scalar>(&self, x: T) -> (T, T, T) {
        match self {
            Function::Constant(v) => (T::from_f64(*v), T::zero(), T::zero()),
            Function::Linear { slope, intercept } => {
                (x * *slope + *intercept, T::from_f64(*slope), T::zero())
            }
            Function::Polynomial(c) => {
                // Horner's scheme carried for value and both derivatives.
                let (mut p, mut dp, mut ddp) = (T::zero(), T::zero(), T::zero());
                for &a in c {
                    ddp = ddp * x + dp * 2.0;
                    dp = dp * x + p;
                    p = p * x + a;
                }
                (p, dp, ddp)
            }
            Function::SimmSpline(s) | Function::NaturalCubicSpline(s) => s.eval(x),
            Function::PiecewiseLinear { x: xs, y: ys } => {
                let n = xs.len();
                let xr = x.re();
                let i = if n < 2 {
                    return (
                        T::from_f64(ys.first().copied().unwrap_or(0.0)),
                        T::zero(),
                        T::zero(),
                    );
                } else if xr <= xs[0] {
                    0
                } else if xr >= xs[n - 1] {
                    n - 2
                } else {
                    xs.partition_point(|&k| k <= xr) - 1
                };
                let slope = (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]);
                ((x - xs[i]) * slope + ys[i], T::from_f64(slope), T::zero())
            }
            Function::Multiplier { scale, function } => {
                let (v, d1, d2) = function.eval(x);
                (v * *scale, d1 * *scale, d2 * *scale)
            }
        }
    }

    /// `true` for `LinearFunction` with slope 1 and intercept 0 (possibly scaled by 1): the
    /// coordinate then is the displacement itself (OpenSim's test for a non-coupled coordinate).
    pub fn is_identity(&self) -> bool {
        match self {
            Function::Linear { slope, intercept } => *slope == 1.0 && *intercept == 0.0,
            Function::Multiplier { scale, function } => *scale == 1.0 && function.is_identity(),
            _ => false,
        }
    }

    /// OpenSim's element name of the function.
    pub fn type_name(&self) -> &'static str {
        match self {
            Function::Constant(_) => "Constant",
            Function::Linear { .. } => "LinearFunction",
            Function::Polynomial(_) => "PolynomialFunction",
            Function::SimmSpline(_) => "SimmSpline",
            Function::NaturalCubicSpline(_) => "NaturalCubicSpline",
            Function::PiecewiseLinear { .. } => "PiecewiseLinearFunction",
            Function::Multiplier { .. } => "MultiplierFunction",
        }
    }

    /// A piecewise-linear function after checking its points.
    pub fn piecewise_linear(x: Vec<f64>, y: Vec<f64>) -> Result<Self, FunctionError> {
        check_points(&x, &y, 1)?;
        Ok(Function::PiecewiseLinear { x, y })
    }
}

/// The most variables of a [`MultivariatePolynomial`]: a joint has at most six coordinates.
pub const MAX_POLYNOMIAL_DIMENSION: usize = 6;

/// OpenSim's `MultivariatePolynomialFunction` (`OpenSim/Common/MultivariatePolynomialFunction.cpp`):
/// f(x) = Σ_m c_m Π_j x_j^(e_mj) over every monomial of total degree ≤ `order`, the coefficients
/// in OpenSim's order (its `generateCombinations`: the first variable's exponent in the
/// outermost loop, so 1, y, y², x, xy, x² for dimension 2 and order 2).
///
/// Exact second derivatives are given here; OpenSim 4.6's `SimTK::Function` for it returns the
/// first derivative whatever the derivative order asked (`getMaxDerivativeOrder() == 1`).
#[derive(Clone, Debug, PartialEq)]
pub struct MultivariatePolynomial {
    pub dimension: usize,
    pub order: usize,
    pub coefficients: Vec<f64>,
    /// Exponents of each monomial, one row per coefficient.
    exponents: Vec<[u32; MAX_POLYNOMIAL_DIMENSION]>,
}

impl MultivariatePolynomial {
    pub fn new(
        dimension: usize,
        order: usize,
        coefficients: Vec<f64>,
    ) -> Result<Self, FunctionError> {
        if !(1..=MAX_POLYNOMIAL_DIMENSION).contains(&dimension) {
            return Err(FunctionError::Dimension { dimension });
        }
        let mut exponents = Vec::new();
        let mut current = [0u32; MAX_POLYNOMIAL_DIMENSION];
        combinations(&mut current, 0, 0, dimension, order as u32, &mut exponents);
        if exponents.len() != coefficients.len() {
            return Err(FunctionError::CoefficientCount {
                dimension,
                order,
                expected: exponents.len(),
                n: coefficients.len(),
            });
        }
        if coefficients.iter().any(|c| !c.is_finite()) {
            return Err(FunctionError::NonFinite);
        }
        Ok(Self {
            dimension,
            order,
            coefficients,
            exponents,
        })
    }

    /// Σ_m c_m ∂^d(monomial m) for the derivative orders `d` of each variable.
    fn derivative<T: Scalar>(&self, x: &[T], d: &[u32; MAX_POLYNOMIAL_DIMENSION]) -> T {
        let mut sum = T::zero();
        'monomials: for (c, e) in self.coefficients.iter().zip(&self.exponents) {
            let mut term = T::from_f64(*c);
            for j in 0..self.dimension {
                if d[j] > e[j] {
                    continue 'monomials;
                }
                for k in 0..d[j] {
                    term *= f64::from(e[j] - k);
                }
                for _ in 0..e[j] - d[j] {
                    term *= x[j];
                }
            }
            sum += term;
        }
        sum
    }

    /// f(x) and its gradient (the first `dimension` entries) at `x` (dim `dimension`).
    pub fn value_gradient<T: Scalar>(&self, x: &[T]) -> (T, [T; MAX_POLYNOMIAL_DIMENSION]) {
        let mut d = [0u32; MAX_POLYNOMIAL_DIMENSION];
        let value = self.derivative(x, &d);
        let mut gradient = [T::zero(); MAX_POLYNOMIAL_DIMENSION];
        for (k, g) in gradient.iter_mut().enumerate().take(self.dimension) {
            d[k] = 1;
            *g = self.derivative(x, &d);
            d[k] = 0;
        }
        (value, gradient)
    }

    /// The second derivative along `v`, vᵀ ∇²f(x) v (`x`, `v` of dim `dimension`).
    pub fn second_derivative_along<T: Scalar>(&self, x: &[T], v: &[T]) -> T {
        let mut sum = T::zero();
        for k in 0..self.dimension {
            for l in 0..self.dimension {
                let mut d = [0u32; MAX_POLYNOMIAL_DIMENSION];
                d[k] += 1;
                d[l] += 1;
                sum += self.derivative(x, &d) * v[k] * v[l];
            }
        }
        sum
    }
}

/// Every exponent combination of total degree ≤ `order`, in OpenSim's order.
fn combinations(
    current: &mut [u32; MAX_POLYNOMIAL_DIMENSION],
    level: usize,
    sum: u32,
    dimension: usize,
    order: u32,
    out: &mut Vec<[u32; MAX_POLYNOMIAL_DIMENSION]>,
) {
    if level == dimension {
        out.push(*current);
        return;
    }
    for i in 0..=order - sum {
        current[level] = i;
        combinations(current, level + 1, sum + i, dimension, order, out);
    }
    current[level] = 0;
}

#[cfg(test)]
// Knot values are copied from the models' files (−0.523599 is a knot, not π/6).
#[allow(clippy::approx_constant)]
mod tests {
    use super::*;
    use spatial::Dual;

    /// OpenSim 4.6's MultivariatePolynomialFunction (dimension 2, order 2, coefficients
    /// 0.01, 0.2, −0.1, 0.05, 0.03, −0.02) evaluated by `calcValue` at five points (printed by
    /// the Python API: 0.01, 0.04, 0.11, 0.17, 0.03 at (0,0), (1,0), (0,1), (1,1), (2,0)), so
    /// the coefficient order is OpenSim's; for it and a three-variable cubic the gradient along
    /// a direction equals a central difference of the value (step 1e-5: truncation ~1e-9,
    /// tolerance 1e-7) and the second derivative along it a second difference (step 1e-4,
    /// exact for a cubic up to round-off ~1e-8: tolerance 1e-6).
    #[test]
    fn multivariate_polynomial_matches_opensim_order_and_differences() {
        let p =
            MultivariatePolynomial::new(2, 2, vec![0.01, 0.2, -0.1, 0.05, 0.03, -0.02]).unwrap();
        for (x, want) in [
            ([0.0, 0.0], 0.01),
            ([1.0, 0.0], 0.04),
            ([0.0, 1.0], 0.11),
            ([1.0, 1.0], 0.17),
            ([2.0, 0.0], 0.03),
        ] {
            assert!((p.value_gradient(&x).0 - want).abs() < 1e-15, "{x:?}");
        }
        let coefficients: Vec<f64> = (0..20).map(|i| ((i as f64) * 0.37).sin()).collect();
        let cubic = MultivariatePolynomial::new(3, 3, coefficients).unwrap();
        let h = 1e-4;
        for poly in [&p, &cubic] {
            let n = poly.dimension;
            let x: Vec<f64> = (0..n).map(|i| 0.3 - 0.4 * i as f64).collect();
            let v: Vec<f64> = (0..n).map(|i| 0.7 + 0.5 * i as f64).collect();
            let f = |t: f64| {
                let xt: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a + t * b).collect();
                poly.value_gradient(&xt).0
            };
            let (_, g) = poly.value_gradient(&x);
            let slope: f64 = g.iter().zip(&v).map(|(a, b)| a * b).sum();
            let hs = 1e-5;
            assert!((slope - (f(hs) - f(-hs)) / (2.0 * hs)).abs() < 1e-7);
            let curvature = (f(h) - 2.0 * f(0.0) + f(-h)) / (h * h);
            assert!((poly.second_derivative_along(&x, &v) - curvature).abs() < 1e-6);
            // Duals carry the same first derivative.
            let xd: Vec<Dual<1>> = x
                .iter()
                .zip(&v)
                .map(|(a, b)| Dual { re: *a, eps: [*b] })
                .collect();
            assert!((poly.value_gradient(&xd).0.eps[0] - slope).abs() < 1e-12);
        }
        assert!(matches!(
            MultivariatePolynomial::new(2, 2, vec![0.0; 5]),
            Err(FunctionError::CoefficientCount { expected: 6, .. })
        ));
    }

    /// The Hamner/gait2392 knee's `translation2` SimmSpline (metres of the knee angle).
    fn knee_spline() -> CubicSpline {
        CubicSpline::simm(
            vec![
                -2.0944, -1.22173, -0.523599, -0.349066, -0.174533, 0.159149, 2.0944,
            ],
            vec![
                -0.4226, -0.4082, -0.399, -0.3976, -0.3966, -0.395264, -0.396,
            ],
        )
        .unwrap()
    }

    /// A cubic spline interpolates its knots, and its first two derivatives (closed form and
    /// dual) equal central differences of its value (step 1e-5: error ~1e-9 relative).
    #[test]
    fn splines_interpolate_and_differentiate_consistently() {
        let xs = vec![
            -2.0944, -1.22173, -0.523599, -0.349066, -0.174533, 0.159149, 2.0944,
        ];
        let ys = vec![
            -0.4226, -0.4082, -0.399, -0.3976, -0.3966, -0.395264, -0.396,
        ];
        for f in [
            Function::SimmSpline(knee_spline()),
            Function::NaturalCubicSpline(CubicSpline::natural(xs.clone(), ys.clone()).unwrap()),
            Function::Polynomial(vec![0.3, -1.0, 2.0, 0.5]),
        ] {
            if !matches!(f, Function::Polynomial(_)) {
                for (x, y) in xs.iter().zip(&ys) {
                    assert!(
                        (f.eval(*x).0 - y).abs() < 1e-12,
                        "{} at knot {x}",
                        f.type_name()
                    );
                }
            }
            for &x in &[-2.5, -1.9, -0.6, -0.2, 0.0, 0.15, 1.0, 2.2] {
                let h = 1e-5;
                let (v, d1, d2) = f.eval(x);
                let fd1 = (f.eval(x + h).0 - f.eval(x - h).0) / (2.0 * h);
                let fd2 = (f.eval(x + h).1 - f.eval(x - h).1) / (2.0 * h);
                assert!((d1 - fd1).abs() < 1e-7, "{} d1 at {x}", f.type_name());
                assert!((d2 - fd2).abs() < 1e-5, "{} d2 at {x}", f.type_name());
                let dual = f.eval(Dual::<1>::variable(x, 0));
                assert!((dual.0.re - v).abs() < 1e-15 && (dual.0.eps[0] - d1).abs() < 1e-12);
            }
        }
    }

    /// The natural spline has zero curvature at both end knots (its defining end condition).
    #[test]
    fn natural_spline_has_free_ends() {
        let s = CubicSpline::natural(vec![0.0, 1.0, 2.5, 3.0], vec![0.0, 2.0, -1.0, 0.5]).unwrap();
        assert!(s.eval(0.0).2.abs() < 1e-12);
        assert!(s.eval(3.0 - 1e-12).2.abs() < 1e-9);
    }

    #[test]
    fn bad_spline_data_is_rejected() {
        assert_eq!(
            CubicSpline::simm(vec![0.0, 1.0, 1.0], vec![0.0, 1.0, 2.0]),
            Err(FunctionError::NotIncreasing { index: 2 })
        );
        assert!(matches!(
            CubicSpline::simm(vec![0.0], vec![0.0]),
            Err(FunctionError::TooFewPoints { .. })
        ));
    }
}
