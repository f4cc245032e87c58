//! Small dense linear algebra shared by the model algorithms and the analyses.

use crate::Scalar;

/// Solves `A x = b` in place for a symmetric positive definite `A` (n×n, row-major): `A` is
/// overwritten by its Cholesky factor `L` (lower triangle, `A = L Lᵀ`) and `b` by `x`.
///
/// Returns `Err((index, pivot))` at the first non-positive (or NaN) pivot, leaving `b` unsolved.
#[track_caller]
pub fn cholesky_solve<T: Scalar>(a: &mut [T], n: usize, b: &mut [T]) -> Result<(), (usize, f64)> {
    assert!(
        a.len() >= n * n && b.len() >= n,
        "cholesky_solve: need an n×n matrix and n values"
    );
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.re().is_nan() || d.re() <= 0.0 {
            return Err((j, d.re()));
        }
        let l = d.sqrt();
        a[j * n + j] = l;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / l;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `A x = b` holds for the solution (the defining identity), and an indefinite matrix is
    /// rejected at its first bad pivot.
    #[test]
    fn solves_spd_systems_and_rejects_indefinite_ones() {
        let a0 = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let b0 = [1.0, -2.0, 0.5];
        let (mut a, mut x) = (a0, b0);
        cholesky_solve(&mut a, 3, &mut x).unwrap();
        for i in 0..3 {
            let ax: f64 = (0..3).map(|j| a0[i * 3 + j] * x[j]).sum();
            assert!((ax - b0[i]).abs() < 1e-14);
        }
        let mut bad = [1.0, 2.0, 2.0, 1.0];
        let mut y = [1.0, 1.0];
        assert_eq!(cholesky_solve(&mut bad, 2, &mut y).map_err(|e| e.0), Err(1));
    }
}
