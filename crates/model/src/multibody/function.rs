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

#[cfg(test)]
// Knot values are copied from the models' files (−0.523599 is a knot, not π/6).
#[allow(clippy::approx_constant)]
mod tests {
    use super::*;
    use spatial::Dual;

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
