//! Collocation coefficients on the unit interval s ∈ [0, 1].
//!
//! Flipped Legendre–Gauss–Radau of degree d: nodes s₀ = 0 (interval start, not collocated) and
//! s₁ < … < s_d = 1, the roots of P_d(x) − P_{d−1}(x) on [−1, 1] mapped by s = (x + 1)/2 (the
//! scheme of the 2022 paper, eq. 1.1–1.10: the state is a degree-d Lagrange polynomial through
//! the d + 1 nodes, collocated at s₁…s_d, so the end node is shared with the next interval).

/// Legendre P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    if n == 0 {
        return (1.0, 0.0);
    }
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    // P_n' = n (x P_n − P_{n−1}) / (x² − 1), valid off ±1 (only interior roots are sought).
    let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, dp)
}

/// Coefficients of one scheme on [0, 1].
#[derive(Clone, Debug)]
pub struct Collocation {
    /// Nodes s₀ = 0 < s₁ < … < s_d = 1.
    pub nodes: Vec<f64>,
    /// Differentiation matrix D (d × (d+1), row-major): ẋ(s_j)·(interval length in s) ≈
    /// Σ_m D[j−1][m] x_m for j = 1..d.
    pub diff: Vec<Vec<f64>>,
    /// Quadrature weights b_j (j = 1..d), Σ b_j = 1, exact for polynomials of degree 2d − 2.
    pub weights: Vec<f64>,
}

impl Collocation {
    /// Flipped Radau of degree `d ≥ 1`.
    pub fn flipped_radau(d: usize) -> Self {
        assert!(d >= 1, "Radau degree must be at least 1");
        // Interior roots of f(x) = P_d(x) − P_{d−1}(x), Newton with deflation from the
        // Chebyshev–Radau guesses cos(2πk/(2d−1)).
        let mut roots: Vec<f64> = Vec::with_capacity(d);
        for k in 1..d {
            let mut x = (2.0 * std::f64::consts::PI * k as f64 / (2 * d - 1) as f64).cos();
            for _ in 0..100 {
                let (pd, dpd) = legendre(d, x);
                let (pm, dpm) = legendre(d - 1, x);
                let (f, df) = (pd - pm, dpd - dpm);
                // Deflate the root x = 1 and the roots already found.
                let mut corr = 1.0 / (x - 1.0);
                for r in &roots {
                    corr += 1.0 / (x - r);
                }
                let step = f / (df - f * corr);
                x -= step;
                if step.abs() < 1e-15 {
                    break;
                }
            }
            roots.push(x);
        }
        roots.push(1.0);
        roots.sort_by(f64::total_cmp);
        let mut nodes = vec![0.0];
        nodes.extend(roots.iter().map(|x| 0.5 * (x + 1.0)));
        let diff = (1..=d)
            .map(|j| {
                (0..=d)
                    .map(|m| lagrange_derivative(&nodes, m, nodes[j]))
                    .collect()
            })
            .collect();
        let weights = interpolatory_weights(&nodes[1..]);
        Self {
            nodes,
            diff,
            weights,
        }
    }
}

/// d/ds of the Lagrange basis polynomial l_m (through `nodes`) at s.
fn lagrange_derivative(nodes: &[f64], m: usize, s: f64) -> f64 {
    let mut total = 0.0;
    for k in 0..nodes.len() {
        if k == m {
            continue;
        }
        let mut term = 1.0 / (nodes[m] - nodes[k]);
        for (l, &nl) in nodes.iter().enumerate() {
            if l != m && l != k {
                term *= (s - nl) / (nodes[m] - nl);
            }
        }
        total += term;
    }
    total
}

/// Weights w with Σ w_j s_j^k = 1/(k+1), k < n (moment equations, Gaussian elimination).
fn interpolatory_weights(s: &[f64]) -> Vec<f64> {
    let n = s.len();
    let mut a: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let mut row: Vec<f64> = s.iter().map(|x| x.powi(k as i32)).collect();
            row.push(1.0 / (k + 1) as f64);
            row
        })
        .collect();
    for c in 0..n {
        let piv = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        a.swap(c, piv);
        for r in 0..n {
            if r != c {
                let f = a[r][c] / a[c][c];
                for k in c..=n {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
    }
    (0..n).map(|i| a[i][n] / a[i][i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Degree-3 flipped Radau nodes and weights against the closed forms (4 ∓ √6)/10 and
    /// (16 ∓ √6)/36, 1/9, to 1e-14 (round-off of Newton and elimination).
    #[test]
    fn radau3_matches_closed_form() {
        let c = Collocation::flipped_radau(3);
        let r6 = 6f64.sqrt();
        let nodes = [0.0, (4.0 - r6) / 10.0, (4.0 + r6) / 10.0, 1.0];
        let w = [(16.0 - r6) / 36.0, (16.0 + r6) / 36.0, 1.0 / 9.0];
        for (a, b) in c.nodes.iter().zip(nodes) {
            assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        }
        for (a, b) in c.weights.iter().zip(w) {
            assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        }
    }

    /// D differentiates polynomials of degree ≤ d exactly, and the quadrature integrates
    /// degree 2d − 2 exactly (1e-11 allows for conditioning at degree 7).
    #[test]
    fn exactness_of_differentiation_and_quadrature() {
        for d in 1..=7 {
            let c = Collocation::flipped_radau(d);
            for p in 0..=d {
                for j in 1..=d {
                    let dx: f64 = (0..=d)
                        .map(|m| c.diff[j - 1][m] * c.nodes[m].powi(p as i32))
                        .sum();
                    let exact = if p == 0 {
                        0.0
                    } else {
                        p as f64 * c.nodes[j].powi(p as i32 - 1)
                    };
                    assert!((dx - exact).abs() < 1e-11, "d {d} p {p} j {j}");
                }
            }
            for p in 0..=(2 * d - 2) {
                let q: f64 = (0..d)
                    .map(|j| c.weights[j] * c.nodes[j + 1].powi(p as i32))
                    .sum();
                assert!((q - 1.0 / (p + 1) as f64).abs() < 1e-11, "d {d} p {p}");
            }
        }
    }
}
