//! Resampling onto any time grid: linear interpolation and not-a-knot cubic splines (MATLAB
//! `interp1(..., 'spline')`).

use crate::bspline::BSpline;
use crate::error::{check_finite, check_increasing, check_len, Result, SignalError};

/// Relative slack on the data range for grid times (grids computed by accumulation overshoot
/// the last sample by a few ulps).
const RANGE_SLACK: f64 = 1e-9;

fn check_grid(t: &[f64], grid: &[f64]) -> Result<()> {
    check_finite(grid)?;
    let (a, b) = (t[0], t[t.len() - 1]);
    let slack = RANGE_SLACK * (b - a).abs().max(1.0);
    if let Some(&g) = grid.iter().find(|&&g| g < a - slack || g > b + slack) {
        return Err(SignalError::OutsideRange {
            t: g,
            start: a,
            end: b,
        });
    }
    Ok(())
}

/// Linear interpolation of `(t, y)` at the times `grid` (all inside `[t₀, t_{n−1}]`).
pub fn resample_linear(t: &[f64], y: &[f64], grid: &[f64]) -> Result<Vec<f64>> {
    check_len("resampled values", t.len(), y.len())?;
    crate::error::check_count("linear resampling", 2, t.len())?;
    check_increasing(t)?;
    check_finite(y)?;
    check_grid(t, grid)?;
    Ok(grid
        .iter()
        .map(|&g| {
            let i = t.partition_point(|&v| v <= g).clamp(1, t.len() - 1);
            let (t0, t1) = (t[i - 1], t[i]);
            let a = (g - t0) / (t1 - t0);
            y[i - 1] + a * (y[i] - y[i - 1])
        })
        .collect())
}

/// Not-a-knot cubic spline interpolation of `(t, y)` at the times `grid`.
pub fn resample_spline(t: &[f64], y: &[f64], grid: &[f64]) -> Result<Vec<f64>> {
    let s = BSpline::interpolate(t, y, 3)?;
    check_grid(t, grid)?;
    Ok(grid.iter().map(|&g| s.value(g)).collect())
}

/// The uniform grid `t₀ + k·dt`, `k = 0, 1, …`, up to and including `t₁` (within 1e-9 dt).
pub fn uniform_grid(t0: f64, t1: f64, dt: f64) -> Result<Vec<f64>> {
    if !(dt > 0.0 && dt.is_finite() && t1 >= t0) {
        return Err(SignalError::InvalidParameter {
            name: "grid step (s)",
            value: dt,
            reason: "must be positive, with t1 ≥ t0",
        });
    }
    let n = ((t1 - t0) / dt + 1e-9).floor() as usize + 1;
    Ok((0..n).map(|k| t0 + k as f64 * dt).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_is_exact_on_lines_and_spline_on_cubics() {
        let t: Vec<f64> = (0..20)
            .map(|i| 0.1 * i as f64 + 0.01 * (i % 2) as f64)
            .collect();
        let line: Vec<f64> = t.iter().map(|&x| 3.0 - x).collect();
        let cubic: Vec<f64> = t.iter().map(|&x| x * x * x - x).collect();
        let g = uniform_grid(0.0, 1.9, 0.05).unwrap();
        assert_eq!(g.len(), 39);
        let l = resample_linear(&t, &line, &g).unwrap();
        let c = resample_spline(&t, &cubic, &g).unwrap();
        for (k, x) in g.iter().enumerate() {
            assert!((l[k] - (3.0 - x)).abs() < 1e-12);
            assert!((c[k] - (x * x * x - x)).abs() < 1e-10);
        }
        assert!(matches!(
            resample_linear(&t, &line, &[2.5]),
            Err(SignalError::OutsideRange { .. })
        ));
    }
}
