//! Solutions: tables over time in physical units ([`Table`], the workspace's one table type,
//! from the `table` crate, whose `write_sto` writes them as OpenSim storage files, version 1) and
//! the JSON summary. Files are written atomically (`atomic_file`).

use crate::nlp::{NlpResult, SolveStatus};
use crate::problem::{ControlId, DynamicsForm, OcpFunctions, ParameterId, StateId};
use crate::transcription::{EvalTiming, RowGroup, RowViolation, Transcribed};
use crate::OcpError;
use serde::Serialize;
use std::path::{Path, PathBuf};
pub use table::Table;

/// Writes `contents` to `path` atomically ([`atomic_file::write`]), the error naming the file.
fn write_file(path: &Path, contents: &[u8]) -> Result<(), OcpError> {
    atomic_file::write(path, contents).map_err(|source| OcpError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The solution of an optimal control problem, in physical units.
#[derive(Clone, Debug, Serialize)]
pub struct Solution {
    pub status: SolveStatus,
    /// `true` unless the solver converged: the tables then hold the best iterate seen (lowest
    /// constraint violation, then objective), not an optimum.
    pub partial: bool,
    pub iterations: usize,
    pub objective: f64,
    /// (name, value) of each integral then each endpoint term, unweighted sums of the objective.
    pub objective_terms: Vec<(String, f64)>,
    pub final_time: f64,
    /// States at the state nodes.
    pub states: Table,
    /// Controls: at the nodes (trapezoidal) or at interval starts, constant until the next row
    /// (Radau).
    pub controls: Table,
    /// ẋ variables at the collocation points (implicit problems).
    pub state_derivatives: Option<Table>,
    pub parameters: Vec<(String, f64)>,
    /// Multipliers of the defects (at interval starts for trapezoidal, at collocation points for
    /// Radau), of implicit residuals and of path constraints, in physical units (L = J + λᵀg).
    pub defect_multipliers: Table,
    pub residual_multipliers: Option<Table>,
    pub path_multipliers: Option<Table>,
    pub boundary_multipliers: Vec<(String, f64)>,
    pub timing: SolveTiming,
    /// A description of the last non-finite evaluation, if any happened during the solve.
    pub non_finite: Option<String>,
    /// The most violated constraint rows of the returned point, largest (scaled) first.
    pub largest_violations: Vec<RowViolation>,
    /// The iteration from which the exact Hessian was used after a limited-memory phase
    /// (`None`: one Hessian form throughout).
    pub exact_hessian_from: Option<usize>,
}

/// Where the time went, seconds.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct SolveTiming {
    pub total_s: f64,
    /// Value evaluations (f, g).
    pub function_s: f64,
    /// Derivative evaluations (∇f, Jacobian; these include the values at the same point).
    pub derivative_s: f64,
    /// Exact Hessian evaluations (zero with the limited-memory Hessian).
    pub hessian_s: f64,
    /// Everything else: IPOPT's own work (linear algebra, line search, L-BFGS).
    pub solver_s: f64,
    pub function_evaluations: usize,
    pub derivative_evaluations: usize,
    pub hessian_evaluations: usize,
}

impl SolveTiming {
    pub fn from_eval(eval: EvalTiming, total_s: f64) -> Self {
        Self {
            total_s,
            function_s: eval.function_s,
            derivative_s: eval.derivative_s,
            hessian_s: eval.hessian_s,
            solver_s: (total_s - eval.function_s - eval.derivative_s - eval.hessian_s).max(0.0),
            function_evaluations: eval.function_evaluations,
            derivative_evaluations: eval.derivative_evaluations,
            hessian_evaluations: eval.hessian_evaluations,
        }
    }
}

/// How many of the most violated rows a [`Solution`] names.
const LARGEST_VIOLATIONS: usize = 10;

impl Solution {
    /// Builds the solution tables from the solver's result (the best iterate when not converged).
    pub(crate) fn from_result<F: OcpFunctions>(
        tr: &mut Transcribed<'_, F>,
        result: &NlpResult,
        total_s: f64,
    ) -> Solution {
        let converged = result.status.is_converged();
        let x_scaled: Vec<f64> = match (converged, tr.best_iterate()) {
            (false, Some(best)) => best.to_vec(),
            _ => result.x.clone(),
        };
        let timing = SolveTiming::from_eval(tr.timing(), total_s);
        let terms = tr.objective_terms(&x_scaled);
        let largest_violations = tr.largest_violations(&x_scaled, LARGEST_VIOLATIONS);
        let x = tr.physical(&x_scaled);
        let lambda = tr.physical_multipliers(&result.lambda);
        let problem = tr.problem().clone();
        let lay = tr.layout();
        let t0 = problem.initial_time;
        let tf = match lay.tf_var {
            Some(j) => x[j as usize],
            None => match problem.final_time {
                crate::FinalTime::Fixed(tf) => tf,
                crate::FinalTime::Free { guess, .. } => guess,
            },
        };
        let at = |tau: f64| t0 + tau * (tf - t0);
        let nx = problem.states.len();
        let nu = problem.controls.len();
        let state_names: Vec<String> = problem.states.iter().map(|s| s.name.clone()).collect();
        let states = Table {
            column_labels: state_names.clone(),
            time: lay.node_tau.iter().map(|&t| at(t)).collect(),
            data: lay
                .x_node
                .iter()
                .map(|&j| x[j as usize..j as usize + nx].to_vec())
                .collect(),
            ..Table::default()
        };
        let controls = Table {
            column_labels: problem.controls.iter().map(|c| c.name.clone()).collect(),
            time: lay.control_tau.iter().map(|&t| at(t)).collect(),
            data: lay
                .u_at
                .iter()
                .map(|&j| x[j as usize..j as usize + nu].to_vec())
                .collect(),
            ..Table::default()
        };
        let implicit_states: Vec<usize> = match &problem.dynamics {
            DynamicsForm::Implicit { explicit, .. } => {
                (0..nx).filter(|s| !explicit.contains(s)).collect()
            }
            DynamicsForm::Explicit => vec![],
        };
        let nxd = implicit_states.len();
        let state_derivatives = (nxd > 0).then(|| Table {
            column_labels: implicit_states
                .iter()
                .map(|&s| crate::Guess::derivative_column(&state_names[s]))
                .collect(),
            time: lay.dyn_tau.iter().map(|&t| at(t)).collect(),
            data: lay
                .xd_at
                .iter()
                .map(|&j| x[j as usize..j as usize + nxd].to_vec())
                .collect(),
            ..Table::default()
        });
        let parameters = problem
            .parameters
            .iter()
            .enumerate()
            .map(|(k, p)| (p.name.clone(), x[lay.p_start as usize + k]))
            .collect();
        let mut defect = vec![vec![0.0; nx]; lay.defect_tau.len()];
        let (nres, res_names) = match &problem.dynamics {
            DynamicsForm::Implicit { residuals, .. } => (
                residuals.len(),
                residuals.iter().map(|r| r.name.clone()).collect(),
            ),
            DynamicsForm::Explicit => (0, vec![]),
        };
        let mut residual = vec![vec![0.0; nres]; lay.dyn_tau.len()];
        let mut path = vec![
            vec![0.0; problem.path.len()];
            if lay.path_tau.is_empty() {
                lay.dyn_tau.len()
            } else {
                lay.path_tau.len()
            }
        ];
        let mut boundary = vec![0.0; problem.boundary.len()];
        for (r, &l) in lambda.iter().enumerate() {
            match lay.row_group(r) {
                RowGroup::Defect { state, at } => defect[at][state] = l,
                RowGroup::Residual { residual: k, point } => residual[point][k] = l,
                RowGroup::Path { constraint, point } => path[point][constraint] = l,
                RowGroup::Boundary(b) => boundary[b] = l,
            }
        }
        let path_time: Vec<f64> = if lay.path_tau.is_empty() {
            lay.dyn_tau.clone()
        } else {
            lay.path_tau.clone()
        };
        let mut objective_terms: Vec<(String, f64)> = problem
            .integrals
            .iter()
            .chain(&problem.endpoint_terms)
            .cloned()
            .zip(terms.clone().unwrap_or_default())
            .collect();
        if terms.is_none() {
            objective_terms.clear();
        }
        let objective = terms.map(|t| t.iter().sum()).unwrap_or(f64::NAN);
        Solution {
            status: result.status,
            partial: !converged,
            iterations: result.iterations,
            objective,
            objective_terms,
            final_time: tf,
            states,
            controls,
            state_derivatives,
            parameters,
            defect_multipliers: Table {
                column_labels: state_names
                    .iter()
                    .map(|n| format!("lambda_defect_{n}"))
                    .collect(),
                time: lay.defect_tau.iter().map(|&t| at(t)).collect(),
                data: defect,
                ..Table::default()
            },
            residual_multipliers: (nres > 0).then(|| Table {
                column_labels: res_names
                    .iter()
                    .map(|n: &String| format!("lambda_{n}"))
                    .collect(),
                time: lay.dyn_tau.iter().map(|&t| at(t)).collect(),
                data: residual,
                ..Table::default()
            }),
            path_multipliers: (!problem.path.is_empty()).then(|| Table {
                column_labels: problem
                    .path
                    .iter()
                    .map(|c| format!("lambda_{}", c.name))
                    .collect(),
                time: path_time.iter().map(|&t| at(t)).collect(),
                data: path,
                ..Table::default()
            }),
            boundary_multipliers: problem
                .boundary
                .iter()
                .map(|b| b.name.clone())
                .zip(boundary)
                .collect(),
            timing,
            non_finite: tr.last_non_finite.clone(),
            largest_violations,
            exact_hessian_from: None,
        }
    }

    /// The state's column over [`Self::states`]' times (`id` from the solved problem).
    pub fn state(&self, id: StateId) -> Vec<f64> {
        self.states.data.iter().map(|r| r[id.index()]).collect()
    }

    /// The control's column over [`Self::controls`]' times (`id` from the solved problem).
    pub fn control(&self, id: ControlId) -> Vec<f64> {
        self.controls.data.iter().map(|r| r[id.index()]).collect()
    }

    /// The parameter's value (`id` from the solved problem).
    pub fn parameter(&self, id: ParameterId) -> f64 {
        self.parameters[id.index()].1
    }

    /// The most violated constraint rows of the returned point by name, largest (scaled) first.
    pub fn constraint_violation(&self) -> &[RowViolation] {
        &self.largest_violations
    }

    /// The JSON summary: status, partial flag, iterations, objective and its terms, final time,
    /// parameters, boundary multipliers, timing, the most violated rows.
    pub fn summary_json(&self) -> String {
        #[derive(Serialize)]
        struct Summary<'a> {
            status: SolveStatus,
            partial: bool,
            iterations: usize,
            objective: f64,
            objective_terms: &'a [(String, f64)],
            final_time: f64,
            parameters: &'a [(String, f64)],
            boundary_multipliers: &'a [(String, f64)],
            timing: SolveTiming,
            non_finite: &'a Option<String>,
            largest_violations: &'a [RowViolation],
            exact_hessian_from: Option<usize>,
        }
        let s = Summary {
            status: self.status,
            partial: self.partial,
            iterations: self.iterations,
            objective: self.objective,
            objective_terms: &self.objective_terms,
            final_time: self.final_time,
            parameters: &self.parameters,
            boundary_multipliers: &self.boundary_multipliers,
            timing: self.timing,
            non_finite: &self.non_finite,
            largest_violations: &self.largest_violations,
            exact_hessian_from: self.exact_hessian_from,
        };
        serde_json::to_string_pretty(&s).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// Writes `<prefix>_states.sto`, `_controls.sto`, `_parameters.sto`, the multiplier tables
    /// (`_multipliers_defects.sto`, `_multipliers_residuals.sto`, `_multipliers_path.sto` as
    /// applicable), `_state_derivatives.sto` (implicit) and `_summary.json` into `dir`; returns
    /// the paths. Partial solutions say so in each table's name line and in the summary.
    pub fn write(&self, dir: &Path, prefix: &str) -> Result<Vec<PathBuf>, OcpError> {
        std::fs::create_dir_all(dir).map_err(|source| OcpError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let tag = if self.partial {
            " (partial: not converged)"
        } else {
            ""
        };
        let params = Table {
            column_labels: self.parameters.iter().map(|(n, _)| n.clone()).collect(),
            time: vec![self.states.time.first().copied().unwrap_or(0.0)],
            data: vec![self.parameters.iter().map(|(_, v)| *v).collect()],
            ..Table::default()
        };
        let mut tables: Vec<(&str, &Table)> = vec![
            ("states", &self.states),
            ("controls", &self.controls),
            ("parameters", &params),
            ("multipliers_defects", &self.defect_multipliers),
        ];
        if let Some(t) = &self.state_derivatives {
            tables.push(("state_derivatives", t));
        }
        if let Some(t) = &self.residual_multipliers {
            tables.push(("multipliers_residuals", t));
        }
        if let Some(t) = &self.path_multipliers {
            tables.push(("multipliers_path", t));
        }
        let mut paths = Vec::new();
        for (name, table) in tables {
            let path = dir.join(format!("{prefix}_{name}.sto"));
            let named = Table {
                name: format!("{prefix}_{name}{tag}"),
                in_degrees: Some(false),
                ..table.clone()
            };
            table::write_sto(&path, &named)?;
            paths.push(path);
        }
        let path = dir.join(format!("{prefix}_summary.json"));
        write_file(&path, self.summary_json().as_bytes())?;
        paths.push(path);
        Ok(paths)
    }
}
