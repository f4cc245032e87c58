//! Scaling (internal). Each variable is x = c + r·x̃ with c, r the midpoint and half-range of
//! its bounds (1 when unbounded), so bounded variables live in [−1, 1], or c = 0 and r the
//! user's scale where one is given (a scale of 1 leaves the variable unscaled). Defect rows
//! are divided by their state's r (Betts: the defect is then in the scaled state's units);
//! other rows and the objective are scaled down so their largest gradient at the initial guess
//! is at most 100 (IPOPT's `nlp_scaling_max_gradient`).

use super::layout::{RowCat, VariableValues};
use super::{EvalTiming, Transcribed};
use crate::problem::{Bounds, OcpFunctions};
use crate::OcpError;

/// Largest scaled gradient allowed after row/objective scaling (IPOPT's default
/// `nlp_scaling_max_gradient`).
const MAX_SCALED_GRADIENT: f64 = 100.0;

/// A variable's scaling centre and range from its phase bounds and the user's scale.
pub(super) fn centre_and_range(phase: &Bounds, user: Option<f64>) -> (f64, f64) {
    if let Some(r) = user {
        (0.0, r)
    } else if phase.is_finite() && phase.upper > phase.lower {
        (
            0.5 * (phase.lower + phase.upper),
            0.5 * (phase.upper - phase.lower),
        )
    } else if phase.is_finite() {
        (phase.lower, 1.0)
    } else {
        (0.0, 1.0)
    }
}

impl<F: OcpFunctions> Transcribed<'_, F> {
    /// Physical variables from scaled `x` into the evaluation point.
    pub(super) fn set_physical(&mut self, x: &[f64]) {
        for j in 0..x.len() {
            self.x_phys[j] = self.center[j] + self.range[j] * x[j];
        }
    }

    /// The variable bounds and the starting point in scaled units (x̃ = (x − c)/r).
    pub(super) fn scale_bounds_and_start(&mut self, values: &VariableValues) {
        let n = self.layout.vars.len();
        let VariableValues { xl, xu, x0, .. } = values;
        self.xl = (0..n)
            .map(|j| (xl[j] - self.center[j]) / self.range[j])
            .collect();
        self.xu = (0..n)
            .map(|j| (xu[j] - self.center[j]) / self.range[j])
            .collect();
        self.x0_scaled = (0..n)
            .map(|j| (x0[j] - self.center[j]) / self.range[j])
            .collect();
    }

    /// Row and objective scale factors from the Jacobian at the initial guess; a non-finite
    /// value there is an error naming the point and output.
    pub(super) fn compute_scaling(&mut self) -> Result<(), OcpError> {
        let x0 = self.x0_scaled.clone();
        self.set_physical(&x0);
        if !self.evaluate_points(true) {
            return Err(OcpError::NonFinite {
                what: self.last_non_finite.clone().unwrap_or_default(),
                context: "at the initial guess".into(),
            });
        }
        self.assemble_rows();
        self.assemble_jacobian();
        let m = self.layout.rows.len();
        let n = self.layout.vars.len();
        let nnz = self.jac_rows.len();
        let mut row_max = vec![0.0f64; m];
        for k in 0..nnz {
            let (r, c) = (self.jac_rows[k] as usize, self.jac_cols[k] as usize);
            row_max[r] = row_max[r].max((self.jac_all[k] * self.range[c]).abs());
        }
        for r in 0..m {
            self.row_scale[r] = match self.layout.rows[r] {
                RowCat::Defect { state, .. } => {
                    let j = self.layout.x_node[0] as usize + state as usize;
                    1.0 / self.range[j]
                }
                _ if self.settings.scale_constraints && row_max[r] > MAX_SCALED_GRADIENT => {
                    MAX_SCALED_GRADIENT / row_max[r]
                }
                _ => 1.0,
            };
        }
        let gmax = (0..n)
            .map(|j| (self.jac_all[nnz + j] * self.range[j]).abs())
            .fold(0.0, f64::max);
        self.objective_scale = if self.settings.scale_objective && gmax > MAX_SCALED_GRADIENT {
            MAX_SCALED_GRADIENT / gmax
        } else {
            1.0
        };
        self.jac_factor = (0..nnz)
            .map(|k| {
                self.row_scale[self.jac_rows[k] as usize] * self.range[self.jac_cols[k] as usize]
            })
            .collect();
        self.gl = (0..m).map(|r| self.gl[r] * self.row_scale[r]).collect();
        self.gu = (0..m).map(|r| self.gu[r] * self.row_scale[r]).collect();
        self.best = None;
        self.cached_x.clear();
        self.values_ok = None;
        self.jac_ok = None;
        self.timing = EvalTiming::default();
        Ok(())
    }
}
