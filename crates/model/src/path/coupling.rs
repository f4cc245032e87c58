//! Moment arms along the model's `CoordinateCouplerConstraint`s, as OpenSim's
//! `Muscle::computeMomentArm` reports them.
//!
//! OpenSim's `MomentArmSolver` (opensim-core `Simulation/MomentArmSolver.cpp`) does not return
//! −∂l/∂q_c with the other coordinates held. It lights up a unit speed of q_c, projects the
//! speeds onto the velocity constraints (`System::projectU`, least squares), divides by the
//! projected speed of q_c, and returns that coupling vector C dotted with the generalized forces
//! of a unit tension: r_c = Σ_j C_j (−∂l/∂q_j). With a coupler `q_d = f(q_i)` the moment arm
//! about the knee angle q_i of a muscle on the patella (whose joint moves with q_d) is therefore
//! f′(q_i)·(−∂l/∂q_d), not 0; about q_d it is (−∂l/∂q_i)/f′ + (−∂l/∂q_d).
//!
//! When every coupled group has one independent coordinate (all OpenSim models distributed
//! with 4.6), the constraints' null space restricted to a group is one direction (1, f′, …),
//! so C is that direction scaled to C_c = 1 whatever weights the projection uses; with several
//! independents per group the unit-weight projection below is Simbody's only if its mobility
//! weights are equal. Locked coordinates do not enter: their speed is zero in any motion, and
//! no distributed model couples one.

use super::PathError;
use crate::multibody::{CoordId, Model};
use spatial::Scalar;

/// OpenSim's coupling vector for `coordinate` at `q` (dim `nq`): the speeds of all coordinates
/// when q_c moves at unit speed and the enabled couplers' velocity constraints
/// `u_d − f′(q_i) u_i = 0` hold (least-squares projection of the unit speed, then scaled so that
/// entry `coordinate` is 1). Without couplers it is the unit vector. A coordinate the couplers
/// pin (a dependent whose f′ is 0) gets non-finite entries, as OpenSim's division by its speed.
pub fn coupling_vector<T: Scalar>(
    model: &Model,
    q: &[T],
    coordinate: CoordId,
) -> Result<Vec<T>, PathError> {
    let n = model.nq();
    // Rows of the velocity-constraint matrix G, sparse: (dependent, independent, f′).
    let mut rows: Vec<(usize, usize, T)> = Vec::new();
    for coupler in model.couplers() {
        let c = coupler.map_err(|(name, count)| PathError::Coupler {
            constraint: name.to_string(),
            what: format!("{count} independent coordinates; only one is supported"),
        })?;
        rows.push((
            c.dependent.0,
            c.independent.0,
            c.function.eval(q[c.independent.0]).1,
        ));
    }
    let mut u = vec![T::zero(); n];
    u[coordinate.0] = T::one();
    if rows.is_empty() {
        return Ok(u);
    }
    // u = e − Gᵀ y with (G Gᵀ) y = G e: the closest speeds to e that satisfy G u = 0.
    let m = rows.len();
    let g_row = |k: usize| {
        let (d, i, slope) = rows[k];
        let mut r = vec![T::zero(); n];
        r[d] += T::one();
        r[i] -= slope;
        r
    };
    let g: Vec<Vec<T>> = (0..m).map(g_row).collect();
    let dot = |a: &[T], b: &[T]| a.iter().zip(b).map(|(&x, &y)| x * y).sum::<T>();
    let mut a: Vec<Vec<T>> = (0..m)
        .map(|k| (0..m).map(|l| dot(&g[k], &g[l])).collect())
        .collect();
    let mut y: Vec<T> = (0..m).map(|k| dot(&g[k], &u)).collect();
    solve_in_place(&mut a, &mut y);
    for (k, gk) in g.iter().enumerate() {
        for (uj, &gkj) in u.iter_mut().zip(gk) {
            *uj -= gkj * y[k];
        }
    }
    let uc = u[coordinate.0];
    Ok(u.into_iter().map(|x| x / uc).collect())
}

/// Solves `a x = b` (symmetric positive semi-definite `a`, small) by Gaussian elimination with
/// partial pivoting; `b` becomes x. A zero pivot (dependent rows of G: two couplers stating the
/// same constraint) leaves that component 0, the least-squares answer of a consistent system.
fn solve_in_place<T: Scalar>(a: &mut [Vec<T>], b: &mut [T]) {
    let m = b.len();
    for k in 0..m {
        let p = (k..m)
            .max_by(|&i, &j| a[i][k].re().abs().total_cmp(&a[j][k].re().abs()))
            .unwrap_or(k);
        a.swap(k, p);
        b.swap(k, p);
        if a[k][k].re().abs() < 1e-14 {
            continue;
        }
        let (top, below) = a.split_at_mut(k + 1);
        let pivot = &top[k];
        for (i, row) in below.iter_mut().enumerate() {
            let f = row[k] / pivot[k];
            for (x, &y) in row[k..].iter_mut().zip(&pivot[k..]) {
                *x -= f * y;
            }
            let bk = b[k];
            b[k + 1 + i] -= f * bk;
        }
    }
    for k in (0..m).rev() {
        if a[k][k].re().abs() < 1e-14 {
            b[k] = T::zero();
            continue;
        }
        let s = (k + 1..m).map(|j| a[k][j] * b[j]).sum::<T>();
        b[k] = (b[k] - s) / a[k][k];
    }
}

/// A path's moment arm about `coordinate` as OpenSim's `computeMomentArm` gives it: the
/// coupling vector dotted with r = −∂l/∂q over the path's spanned coordinates
/// (`moment_arm[k]` for `path.coordinates[k]`, as in [`super::PathGeometry`]).
pub fn coupled_moment_arm<T: Scalar>(
    path: &super::MusclePath,
    moment_arm: &[T],
    coupling: &[T],
) -> T {
    path.coordinates
        .iter()
        .zip(moment_arm)
        .map(|(c, &r)| coupling[c.0] * r)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::multibody::{test_models::mixed_tree, Constraint, Function};

    /// A chain `q1 = 2 q0` and `q2 = q1²`: about q0 the speeds follow the chain (1, 2, 2·2q1);
    /// about the dependent q1 they are that direction scaled to 1 at q1 (OpenSim's division by
    /// the projected speed); an uncoupled coordinate keeps its unit vector; a disabled coupler
    /// does nothing.
    #[test]
    fn coupling_follows_chained_couplers() {
        let mut model = mixed_tree();
        assert!(model.nq() >= 4);
        let coupler = |name: &str, ind: usize, dep: usize, function: Function| {
            Constraint::CoordinateCoupler {
                name: name.into(),
                independent: vec![CoordId(ind)],
                dependent: CoordId(dep),
                function,
                enabled: true,
            }
        };
        model.constraints = vec![
            coupler(
                "a",
                0,
                1,
                Function::Linear {
                    slope: 2.0,
                    intercept: 0.0,
                },
            ),
            coupler("b", 1, 2, Function::Polynomial(vec![1.0, 0.0, 0.0])),
        ];
        let mut q = vec![0.0; model.nq()];
        q[1] = 0.3;
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        let c0 = coupling_vector(&model, &q, CoordId(0)).unwrap();
        let mut want = vec![0.0; model.nq()];
        want[..3].copy_from_slice(&[1.0, 2.0, 1.2]);
        assert!(close(&c0, &want), "{c0:?}");
        let c1 = coupling_vector(&model, &q, CoordId(1)).unwrap();
        let scaled: Vec<f64> = want.iter().map(|x| x / 2.0).collect();
        assert!(close(&c1, &scaled), "{c1:?}");
        let c3 = coupling_vector(&model, &q, CoordId(3)).unwrap();
        let mut unit = vec![0.0; model.nq()];
        unit[3] = 1.0;
        assert!(close(&c3, &unit), "{c3:?}");
        for c in model.constraints.iter_mut() {
            let Constraint::CoordinateCoupler { enabled, .. } = c;
            *enabled = false;
        }
        let c0 = coupling_vector(&model, &q, CoordId(0)).unwrap();
        unit[3] = 0.0;
        unit[0] = 1.0;
        assert!(close(&c0, &unit), "{c0:?}");
    }
}
