//! The collocation scheme: the mesh, the coefficients, and the constraint rows and objective
//! terms they give.
//!
//! Trapezoidal (2018 abstract): defects x_{k+1} − x_k − (h_k/2)(F_k + F_{k+1}) = 0 for each
//! interval, path constraints and implicit residuals at every node, integrals by the trapezoid
//! rule. Flipped Radau of degree d (2022 paper, eq. 1.1–1.10): defects
//! Σ_m D_jm x_m − h_i F_j = 0 and implicit residuals at the collocation points, path
//! constraints at interval starts (not at the final time, as in the paper), integrals by the
//! Radau weights. h_i = Δτ_i (t_f − t₀): the terms multiplied by F or an integrand carry the
//! duration.

use super::layout::{Dims, KindIds, Layout, RowCat, DYNAMIC_KIND};
use super::{OcpSettings, Transcription};
use crate::collocation::Collocation;
use crate::problem::{Bounds, DynamicsForm, OcpProblem};

/// The mesh and the scheme's coefficients.
pub(super) struct Scheme {
    /// Mesh in normalised time: N + 1 increasing values from 0 to 1.
    pub(super) mesh: Vec<f64>,
    /// Flipped Radau's nodes, differentiation matrix and weights; `None`: trapezoidal.
    pub(super) radau: Option<Collocation>,
}

/// `rows[r] += coef · x[var]`.
#[derive(Clone, Copy, Debug)]
pub(super) struct LinTerm {
    pub(super) row: u32,
    pub(super) var: u32,
    pub(super) coef: f64,
}

/// `rows[r] += coef · (t_f − t₀)^{duration} · output(kind, point, out)`.
#[derive(Clone, Copy, Debug)]
pub(super) struct OutTerm {
    pub(super) row: u32,
    pub(super) kind: u16,
    pub(super) duration: bool,
    pub(super) point: u32,
    pub(super) out: u32,
    pub(super) coef: f64,
}

/// The constraint rows (what each is, its bounds) and the terms that sum to the rows and, in
/// row m (one past the last constraint), to the objective.
#[derive(Default)]
pub(super) struct Rows {
    pub(super) rows: Vec<RowCat>,
    pub(super) gl: Vec<f64>,
    pub(super) gu: Vec<f64>,
    pub(super) lins: Vec<LinTerm>,
    pub(super) outs: Vec<OutTerm>,
    /// Per output term, the objective term it feeds (`usize::MAX`: a constraint).
    pub(super) objective_term: Vec<usize>,
}

impl Scheme {
    /// The settings' mesh (uniform if none is given) and scheme.
    pub(super) fn new(settings: &OcpSettings) -> Self {
        let n_int = settings.intervals;
        let mesh: Vec<f64> = match &settings.mesh {
            Some(m) => m.clone(),
            None => (0..=n_int).map(|i| i as f64 / n_int as f64).collect(),
        };
        let radau = match settings.transcription {
            Transcription::Trapezoidal => None,
            Transcription::Radau { degree } => Some(Collocation::flipped_radau(degree)),
        };
        Self { mesh, radau }
    }

    /// The scheme's rows and terms, in the order of the points (per point: residuals, path
    /// constraints, defects as the scheme orders them), then the boundary constraints, then
    /// the objective's integrals and endpoint terms.
    pub(super) fn constraint_rows(
        &self,
        problem: &OcpProblem,
        dims: &Dims,
        layout: &Layout,
        kinds: KindIds,
    ) -> Rows {
        let mut b = RowBuilder {
            problem,
            dims,
            x_node: &layout.x_node,
            residual_bounds: match &problem.dynamics {
                DynamicsForm::Implicit { residuals, .. } => {
                    residuals.iter().map(|r| r.bounds).collect()
                }
                DynamicsForm::Explicit => vec![],
            },
            kinds,
            rows: Rows::default(),
            integrands: Vec::new(),
        };
        match &self.radau {
            None => b.trapezoidal(&self.mesh),
            Some(c) => b.radau(&self.mesh, c),
        }
        b.boundary();
        b.objective();
        b.rows
    }
}

/// Collects the rows and terms while the scheme walks the mesh.
struct RowBuilder<'a> {
    problem: &'a OcpProblem,
    dims: &'a Dims,
    x_node: &'a [u32],
    residual_bounds: Vec<Bounds>,
    kinds: KindIds,
    rows: Rows,
    /// Integrand terms (row assigned once the number of constraint rows is known) with the
    /// index of their integral.
    integrands: Vec<(OutTerm, usize)>,
}

impl RowBuilder<'_> {
    fn row(&mut self, cat: RowCat, b: Bounds) -> u32 {
        self.rows.rows.push(cat);
        self.rows.gl.push(b.lower);
        self.rows.gu.push(b.upper);
        (self.rows.rows.len() - 1) as u32
    }

    /// A constraint output term (not an objective term).
    fn out(&mut self, t: OutTerm) {
        self.rows.outs.push(t);
        self.rows.objective_term.push(usize::MAX);
    }

    /// Offset of the integrands among a dynamic point's outputs (after F and the residuals).
    fn integrand_offset(&self) -> u32 {
        let d = self.dims;
        (d.nx + if d.implicit { d.nres } else { 0 }) as u32
    }

    /// The implicit residual rows of dynamic point `di`.
    fn residuals(&mut self, di: usize) {
        if !self.dims.implicit {
            return;
        }
        let res_off = self.dims.nx as u32;
        for r in 0..self.residual_bounds.len() {
            let row = self.row(
                RowCat::Residual {
                    residual: r as u32,
                    point: di as u32,
                },
                self.residual_bounds[r],
            );
            self.out(OutTerm {
                row,
                kind: DYNAMIC_KIND,
                duration: false,
                point: di as u32,
                out: res_off + r as u32,
                coef: 1.0,
            });
        }
    }

    /// The path constraint rows at `point` of `kind`, read from its outputs from `first_out`.
    fn path(&mut self, kind: u16, point: usize, first_out: u32) {
        for c in 0..self.dims.nc {
            let row = self.row(
                RowCat::Path {
                    constraint: c as u32,
                    point: point as u32,
                },
                self.problem.path[c].bounds,
            );
            self.out(OutTerm {
                row,
                kind,
                duration: false,
                point: point as u32,
                out: first_out + c as u32,
                coef: 1.0,
            });
        }
    }

    /// Each integrand at dynamic point `point` with quadrature weight `coef` (times the
    /// duration).
    fn integrands(&mut self, point: usize, coef: f64) {
        let first = self.integrand_offset();
        for l in 0..self.dims.nl {
            let t = OutTerm {
                row: 0,
                kind: DYNAMIC_KIND,
                duration: true,
                point: point as u32,
                out: first + l as u32,
                coef,
            };
            self.integrands.push((t, l));
        }
    }

    /// Trapezoidal: per node its residuals, path rows and integrands (weight half the two
    /// adjacent intervals), and but for the last node the defects of the interval it starts.
    fn trapezoidal(&mut self, mesh: &[f64]) {
        let n_int = mesh.len() - 1;
        let dyn_path_off = self.integrand_offset() + self.dims.nl as u32;
        for k in 0..=n_int {
            self.residuals(k);
            self.path(DYNAMIC_KIND, k, dyn_path_off);
            let before = if k > 0 { mesh[k] - mesh[k - 1] } else { 0.0 };
            let after = if k < n_int {
                mesh[k + 1] - mesh[k]
            } else {
                0.0
            };
            self.integrands(k, 0.5 * (before + after));
            if k < n_int {
                for s in 0..self.dims.nx {
                    let row = self.row(
                        RowCat::Defect {
                            state: s as u32,
                            at: k as u32,
                        },
                        Bounds::fixed(0.0),
                    );
                    self.rows.lins.push(LinTerm {
                        row,
                        var: self.x_node[k + 1] + s as u32,
                        coef: 1.0,
                    });
                    self.rows.lins.push(LinTerm {
                        row,
                        var: self.x_node[k] + s as u32,
                        coef: -1.0,
                    });
                    for pt in [k, k + 1] {
                        self.out(OutTerm {
                            row,
                            kind: DYNAMIC_KIND,
                            duration: true,
                            point: pt as u32,
                            out: s as u32,
                            coef: -0.5 * after,
                        });
                    }
                }
            }
        }
    }

    /// Flipped Radau: per interval the path rows at its start, then per collocation point the
    /// defects (the differentiation matrix's row over the interval's d + 1 state nodes), the
    /// residuals and the integrands (weight h_i times the Radau weight).
    fn radau(&mut self, mesh: &[f64], c: &Collocation) {
        let n_int = mesh.len() - 1;
        let deg = c.nodes.len() - 1;
        for i in 0..n_int {
            let h = mesh[i + 1] - mesh[i];
            if let Some(pk) = self.kinds.path {
                self.path(pk, i, 0);
            }
            for j in 1..=deg {
                let di = i * deg + j - 1;
                for s in 0..self.dims.nx {
                    let row = self.row(
                        RowCat::Defect {
                            state: s as u32,
                            at: di as u32,
                        },
                        Bounds::fixed(0.0),
                    );
                    for m in 0..=deg {
                        self.rows.lins.push(LinTerm {
                            row,
                            var: self.x_node[i * deg + m] + s as u32,
                            coef: c.diff[j - 1][m],
                        });
                    }
                    self.out(OutTerm {
                        row,
                        kind: DYNAMIC_KIND,
                        duration: true,
                        point: di as u32,
                        out: s as u32,
                        coef: -h,
                    });
                }
                self.residuals(di);
                self.integrands(di, h * c.weights[j - 1]);
            }
        }
    }

    /// The boundary constraint rows, from the endpoints' outputs after the Mayer terms.
    fn boundary(&mut self) {
        let (nm, ends) = (self.dims.nm, self.kinds.endpoints);
        for b in 0..self.dims.nb {
            let row = self.row(RowCat::Boundary(b as u32), self.problem.boundary[b].bounds);
            self.out(OutTerm {
                row,
                kind: ends,
                duration: false,
                point: 0,
                out: (nm + b) as u32,
                coef: 1.0,
            });
        }
    }

    /// The objective in row m: the integrands' terms, then the endpoint (Mayer) terms.
    fn objective(&mut self) {
        let m = self.rows.rows.len() as u32;
        for (mut t, l) in std::mem::take(&mut self.integrands) {
            t.row = m;
            self.rows.outs.push(t);
            self.rows.objective_term.push(l);
        }
        for k in 0..self.dims.nm {
            self.rows.outs.push(OutTerm {
                row: m,
                kind: self.kinds.endpoints,
                duration: false,
                point: 0,
                out: k as u32,
                coef: 1.0,
            });
            self.rows.objective_term.push(self.dims.nl + k);
        }
    }
}
