//! OpenSim `ExternalLoads` XML (3.x and 4.x spellings) and evaluation of each `ExternalForce` at
//! any time, interpolated as OpenSim 4.6 does.
//!
//! OpenSim's `ExternalForce::extendConnectToModel` builds, per component, a `Constant` for one
//! row, a `PiecewiseLinearFunction` for two or three rows, and otherwise
//! `GCVSpline(degree 3, …)` with zero error variance: the natural cubic interpolating spline
//! (verified against OpenSim 4.6 to 2e-13 N by `tests/reference/external_force_interpolation.py`).
//! Outside the data range the natural spline continues linearly with its end slope.

use crate::table::{read_table, Table, TableError};
use crate::text::{decode_xml, InvalidUtf8};
use model::multibody::Model;
use std::path::{Path, PathBuf};

/// One `<ExternalForce>` as written in the XML (names verbatim, trimmed).
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalForceSpec {
    pub name: String,
    pub applied_to_body: String,
    pub force_expressed_in_body: String,
    pub point_expressed_in_body: String,
    /// Column prefix of the three force components (empty: no force).
    pub force_identifier: String,
    /// Column prefix of the point of application (empty: body origin).
    pub point_identifier: String,
    /// Column prefix of the torque (empty: no torque).
    pub torque_identifier: String,
    pub data_source_name: Option<String>,
    /// `false` when `isDisabled` is true (3.x) or `appliesForce` is false (4.x).
    pub enabled: bool,
}

/// The force, point and torque of one external force at a time (in the frames the spec names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalForceSample {
    pub force: Option<[f64; 3]>,
    pub point: Option<[f64; 3]>,
    pub torque: Option<[f64; 3]>,
}

/// An ExternalForce bound to its data columns.
#[derive(Debug, Clone)]
pub struct ExternalForce {
    pub spec: ExternalForceSpec,
    /// Data column indices (into `ExternalLoads::data`) of force, point and torque components.
    pub force_columns: Option<[usize; 3]>,
    pub point_columns: Option<[usize; 3]>,
    pub torque_columns: Option<[usize; 3]>,
    /// 1-based line of the `<ExternalForce>` element in the XML (`None` when bound in code).
    pub xml_line: Option<usize>,
    force: Option<[Interpolant; 3]>,
    point: Option<[Interpolant; 3]>,
    torque: Option<[Interpolant; 3]>,
}

/// A loaded `ExternalLoads` file with its data table.
#[derive(Debug, Clone)]
pub struct ExternalLoads {
    pub name: String,
    /// The XML file read.
    pub source: PathBuf,
    /// `datafile`, resolved relative to the XML.
    pub datafile: PathBuf,
    /// `external_loads_model_kinematics_file`, resolved, if given and non-empty.
    pub model_kinematics_file: Option<PathBuf>,
    /// `lowpass_cutoff_frequency_for_load_kinematics`, if given and positive (−1 means none).
    pub lowpass_cutoff_hz: Option<f64>,
    pub data: Table,
    pub forces: Vec<ExternalForce>,
}

#[derive(Debug, thiserror::Error)]
pub enum ExternalLoadsError {
    #[error("failed to read `{path}`: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Encoding(#[from] InvalidUtf8),
    #[error("`{path}`: XML error: {source}")]
    Xml {
        path: PathBuf,
        source: roxmltree::Error,
    },
    #[error("`{path}`: no <ExternalLoads> element")]
    NoExternalLoads { path: PathBuf },
    #[error("`{path}`: <ExternalLoads> has no <datafile> (the data file must be named)")]
    NoDatafile { path: PathBuf },
    #[error("`{path}`: ExternalForce `{force}`: {what}")]
    Force {
        path: PathBuf,
        force: String,
        what: String,
    },
    #[error("`{path}`: element <{element}> has bad value `{value}`")]
    BadValue {
        path: PathBuf,
        element: String,
        value: String,
    },
    #[error(transparent)]
    UnknownBody(Box<UnknownBody>),
    #[error("`{path}`: data file: {source}")]
    Data {
        path: PathBuf,
        #[source]
        source: TableError,
    },
}

/// An external force names a body that the model lacks (see [`ExternalLoads::check_bodies`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{path}` line {line}: ExternalForce `{force}`: <{element}> `{body}` is not a body of model \
     `{model}` (bodies: {available})"
)]
pub struct UnknownBody {
    pub path: PathBuf,
    /// Line of the `<ExternalForce>` element (0 for a force bound in code).
    pub line: usize,
    pub force: String,
    /// `applied_to_body`, `force_expressed_in_body` or `point_expressed_in_body`.
    pub element: &'static str,
    pub body: String,
    pub model: String,
    /// The model's body names, comma separated.
    pub available: String,
}

fn child_text<'a>(node: roxmltree::Node<'a, 'a>, name: &str) -> Option<&'a str> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
        .map(|c| c.text().unwrap_or("").trim())
}

/// Reads an ExternalLoads XML, loads its data file and binds each force to its columns.
pub fn read_external_loads(path: &Path) -> Result<ExternalLoads, ExternalLoadsError> {
    let p = || path.to_path_buf();
    let bytes =
        std::fs::read(path).map_err(|source| ExternalLoadsError::Read { path: p(), source })?;
    let text = decode_xml(bytes, path)?;
    let doc = roxmltree::Document::parse(&text)
        .map_err(|source| ExternalLoadsError::Xml { path: p(), source })?;
    let loads = doc
        .descendants()
        .find(|n| n.is_element() && n.tag_name().name() == "ExternalLoads")
        .ok_or_else(|| ExternalLoadsError::NoExternalLoads { path: p() })?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let datafile = child_text(loads, "datafile")
        .filter(|s| !s.is_empty() && *s != "Unassigned")
        .ok_or_else(|| ExternalLoadsError::NoDatafile { path: p() })?;
    let datafile = dir.join(datafile);
    let model_kinematics_file = child_text(loads, "external_loads_model_kinematics_file")
        .filter(|s| !s.is_empty() && *s != "Unassigned")
        .map(|s| dir.join(s));
    let lowpass_cutoff_hz = match child_text(loads, "lowpass_cutoff_frequency_for_load_kinematics")
    {
        Some(v) if !v.is_empty() => {
            let f: f64 = v.parse().map_err(|_| ExternalLoadsError::BadValue {
                path: p(),
                element: "lowpass_cutoff_frequency_for_load_kinematics".into(),
                value: v.to_string(),
            })?;
            (f > 0.0).then_some(f)
        }
        _ => None,
    };
    let data =
        read_table(&datafile).map_err(|source| ExternalLoadsError::Data { path: p(), source })?;

    let objects = loads
        .children()
        .find(|c| c.is_element() && c.tag_name().name() == "objects");
    let mut forces = Vec::new();
    for node in objects
        .into_iter()
        .flat_map(|o| o.children())
        .filter(|c| c.is_element() && c.tag_name().name() == "ExternalForce")
    {
        let get = |n: &str| child_text(node, n).unwrap_or("").to_string();
        let flag = |n: &str| child_text(node, n).map(|v| v.eq_ignore_ascii_case("true"));
        let enabled = !flag("isDisabled").unwrap_or(false) && flag("appliesForce").unwrap_or(true);
        let ground_default = |s: String| {
            if s.is_empty() {
                "ground".to_string()
            } else {
                s
            }
        };
        let spec = ExternalForceSpec {
            name: node.attribute("name").unwrap_or("").to_string(),
            applied_to_body: get("applied_to_body"),
            force_expressed_in_body: ground_default(get("force_expressed_in_body")),
            point_expressed_in_body: ground_default(get("point_expressed_in_body")),
            force_identifier: get("force_identifier"),
            point_identifier: get("point_identifier"),
            torque_identifier: get("torque_identifier"),
            data_source_name: child_text(node, "data_source_name")
                .filter(|s| !s.is_empty() && *s != "Unassigned")
                .map(str::to_string),
            enabled,
        };
        let mut force = bind(spec, &data, path)?;
        force.xml_line = Some(doc.text_pos_at(node.range().start).row as usize);
        forces.push(force);
    }
    Ok(ExternalLoads {
        name: loads.attribute("name").unwrap_or("").to_string(),
        source: p(),
        datafile,
        model_kinematics_file,
        lowpass_cutoff_hz,
        data,
        forces,
    })
}

/// Binds a spec to the table's columns, following OpenSim's `Storage::getDataForIdentifier`:
/// the columns whose labels start with the identifier, exactly three of them, in file order.
pub fn bind(
    spec: ExternalForceSpec,
    data: &Table,
    path: &Path,
) -> Result<ExternalForce, ExternalLoadsError> {
    let err = |what: String| ExternalLoadsError::Force {
        path: path.to_path_buf(),
        force: spec.name.clone(),
        what,
    };
    if spec.applied_to_body.is_empty() {
        return Err(err("no applied_to_body".into()));
    }
    if data.n_rows() == 0 {
        return Err(err(format!("data table `{}` has no rows", data.name)));
    }
    if let Some(w) = data.time.windows(2).find(|w| w[1] <= w[0]) {
        return Err(err(format!(
            "data table `{}` repeats time {} (interpolation needs increasing times)",
            data.name, w[1]
        )));
    }
    let find = |kind: &str, id: &str| -> Result<Option<[usize; 3]>, ExternalLoadsError> {
        if id.is_empty() {
            return Ok(None);
        }
        let cols: Vec<usize> = (0..data.n_columns())
            .filter(|&c| data.column_labels[c].starts_with(id))
            .collect();
        match cols.as_slice() {
            &[a, b, c] => Ok(Some([a, b, c])),
            _ => Err(err(format!(
                "{kind}_identifier `{id}` matches {} columns of `{}` ({}), expected exactly 3",
                cols.len(),
                data.name,
                cols.iter()
                    .map(|&c| data.column_labels[c].as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))),
        }
    };
    let force_columns = find("force", &spec.force_identifier)?;
    let point_columns = find("point", &spec.point_identifier)?;
    let torque_columns = find("torque", &spec.torque_identifier)?;
    if force_columns.is_none() && torque_columns.is_none() {
        return Err(err("applies neither a force nor a torque".into()));
    }
    if force_columns.is_none() && point_columns.is_some() {
        return Err(err("specifies a point but no force".into()));
    }
    let make = |cols: Option<[usize; 3]>| {
        cols.map(|c| c.map(|k| Interpolant::new(&data.time, &data.column_at(k))))
    };
    Ok(ExternalForce {
        force: make(force_columns),
        point: make(point_columns),
        torque: make(torque_columns),
        spec,
        force_columns,
        point_columns,
        torque_columns,
        xml_line: None,
    })
}

impl ExternalForce {
    /// Force, point and torque at time `t`, interpolated as OpenSim does (see module doc).
    pub fn evaluate(&self, t: f64) -> ExternalForceSample {
        let ev = |f: &Option<[Interpolant; 3]>| {
            f.as_ref()
                .map(|c| [c[0].value(t), c[1].value(t), c[2].value(t)])
        };
        ExternalForceSample {
            force: ev(&self.force),
            point: ev(&self.point),
            torque: ev(&self.torque),
        }
    }
}

impl ExternalLoads {
    /// The external force by name.
    pub fn force(&self, name: &str) -> Option<&ExternalForce> {
        self.forces.iter().find(|f| f.spec.name == name)
    }

    /// Checks that every enabled force names bodies of `model`: `applied_to_body`,
    /// `force_expressed_in_body` and `point_expressed_in_body` (`ground` is `bodies[0]`), as
    /// OpenSim's `ExternalForce::extendConnectToModel` does. The error names the XML file, the
    /// line of the `<ExternalForce>`, the element and the model's bodies.
    pub fn check_bodies(&self, model: &Model) -> Result<(), ExternalLoadsError> {
        for f in self.forces.iter().filter(|f| f.spec.enabled) {
            for (element, body) in [
                ("applied_to_body", &f.spec.applied_to_body),
                ("force_expressed_in_body", &f.spec.force_expressed_in_body),
                ("point_expressed_in_body", &f.spec.point_expressed_in_body),
            ] {
                if model.body_id(body).is_none() {
                    return Err(ExternalLoadsError::UnknownBody(Box::new(UnknownBody {
                        path: self.source.clone(),
                        line: f.xml_line.unwrap_or(0),
                        force: f.spec.name.clone(),
                        element,
                        body: body.clone(),
                        model: model.name.clone(),
                        available: model
                            .bodies
                            .iter()
                            .map(|b| b.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })));
                }
            }
        }
        Ok(())
    }
}

/// One data column as a function of time: constant (1 row), piecewise linear (2–3 rows) or the
/// natural cubic interpolating spline (≥ 4 rows), as `ExternalForce` builds them.
#[derive(Debug, Clone)]
struct Interpolant {
    t: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots (natural spline); empty for the linear/constant cases.
    m: Vec<f64>,
}

impl Interpolant {
    fn new(t: &[f64], y: &[f64]) -> Self {
        let n = t.len();
        let mut m = Vec::new();
        if n >= 4 {
            // Tridiagonal system for the knot second derivatives, m_0 = m_{n-1} = 0.
            m = vec![0.0; n];
            let mut c = vec![0.0; n];
            let mut d = vec![0.0; n];
            for i in 1..n - 1 {
                let h0 = t[i] - t[i - 1];
                let h1 = t[i + 1] - t[i];
                let a = h0 / 6.0;
                let b = (h0 + h1) / 3.0;
                let cc = h1 / 6.0;
                let r = (y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0;
                let denom = b - a * c[i - 1];
                c[i] = cc / denom;
                d[i] = (r - a * d[i - 1]) / denom;
            }
            for i in (1..n - 1).rev() {
                m[i] = d[i] - c[i] * m[i + 1];
            }
        }
        Interpolant {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    fn value(&self, x: f64) -> f64 {
        let (t, y) = (&self.t, &self.y);
        let n = t.len();
        if n == 1 {
            return y[0];
        }
        let k = t.partition_point(|&ti| ti <= x).clamp(1, n - 1);
        let (i0, i1) = (k - 1, k);
        let h = t[i1] - t[i0];
        if self.m.is_empty() {
            return y[i0] + (y[i1] - y[i0]) * (x - t[i0]) / h;
        }
        if x < t[0] || x > t[n - 1] {
            // Linear continuation with the end slope (the natural spline's zero curvature).
            let (e, slope) = if x < t[0] {
                (
                    0,
                    (y[1] - y[0]) / h - h * (2.0 * self.m[0] + self.m[1]) / 6.0,
                )
            } else {
                (
                    n - 1,
                    (y[n - 1] - y[n - 2]) / h + h * (self.m[n - 2] + 2.0 * self.m[n - 1]) / 6.0,
                )
            };
            return y[e] + slope * (x - t[e]);
        }
        let a = (t[i1] - x) / h;
        let b = (x - t[i0]) / h;
        a * y[i0]
            + b * y[i1]
            + ((a * a * a - a) * self.m[i0] + (b * b * b - b) * self.m[i1]) * h * h / 6.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_reproduces_cubics_with_zero_end_curvature_and_interpolates() {
        let t = [0.0, 0.2, 0.35, 0.5, 0.8, 1.0];
        let y: Vec<f64> = t.iter().map(|&x| 3.0 * x - 2.0).collect();
        let s = Interpolant::new(&t, &y);
        for &x in &[-0.5, 0.1, 0.42, 0.99, 1.7] {
            assert!(
                (s.value(x) - (3.0 * x - 2.0)).abs() < 1e-12,
                "a line is reproduced everywhere"
            );
        }
        let y: Vec<f64> = t.iter().map(|&x| (5.0 * x).sin()).collect();
        let s = Interpolant::new(&t, &y);
        for (ti, yi) in t.iter().zip(&y) {
            assert!((s.value(*ti) - yi).abs() < 1e-14, "interpolates the knots");
        }
        let lin = Interpolant::new(&t[..3], &y[..3]);
        let mid = 0.5 * (t[1] + t[2]);
        assert!(
            (lin.value(mid) - 0.5 * (y[1] + y[2])).abs() < 1e-15,
            "3 rows: linear"
        );
    }
}
