//! Inverse dynamics tool (OpenSim's `InverseDynamicsTool` with explicit kinematics).
//!
//! At each kinematics row, τ = M(q) u̇ + c(q, u) − g(q) − Σ Jᵀ f_ext by [`rnea`]: gravity and
//! the external loads only. External loads follow OpenSim's `ExternalForce`: the force acts at
//! the point (centre of pressure) on `applied_to_body`, the torque is added; force and torque are
//! expressed in `force_expressed_in_body`, the point in `point_expressed_in_body` (ground or a
//! body), and a missing point means the body origin.
//!
//! `forces_to_exclude` semantics: the model's own force elements (muscles, actuators, contact)
//! never enter this computation, so the default `Muscles` and `All` both leave only gravity and
//! the external loads. Elements that OpenSim would have kept because the list does not name them
//! (e.g. `HuntCrossleyForce` contact, which OpenSim 4.6 does not exclude with `Muscles`, and the
//! force elements the reader lists as unsupported, e.g. `CoordinateLimitForce`) are returned in
//! [`InverseDynamicsResult::not_applied`] so the caller can report them.
//!
//! Constraints: `CoordinateCouplerConstraint`s are ignored, as OpenSim's tool ignores them;
//! every coordinate gets a column, coupled ones included.
//!
//! Output columns are in OpenSim's order (multibody tree order) and names:
//! `<coordinate>_moment` for coordinates whose motion type is Rotational, `<coordinate>_force`
//! for Translational and Coupled ones (OpenSim's `InverseDynamicsTool`; see
//! [`model::multibody::MotionType`]).

use model::multibody::{
    forward_kinematics_position, rnea, BodyId, Data, ExternalWrench, ForceElement, Model,
};
use osim::external_loads::{read_external_loads, ExternalLoads, ExternalLoadsError};
use osim::model_reader::{read_model, ModelError};
use osim::table::{read_table, write_sto, Table, TableError};
use spatial::Vec3;
use std::path::Path;

/// Errors of the inverse dynamics tool; each names the file, column, row or force concerned.
#[derive(Debug, thiserror::Error)]
pub enum InverseDynamicsError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    ExternalLoads(#[from] ExternalLoadsError),
    #[error(
        "kinematics `{table}`: no column `{column}` for coordinate `{coordinate}` of the model"
    )]
    MissingColumn {
        table: String,
        column: String,
        coordinate: String,
    },
    #[error("kinematics `{table}`: column `{column}` names coordinate `{coordinate}`, which the model lacks")]
    UnknownCoordinate {
        table: String,
        column: String,
        coordinate: String,
    },
    #[error("coordinates `{table}`: no column for coordinate `{coordinate}` of the model (named `{coordinate}` or `/jointset/<joint>/{coordinate}/value`)")]
    MissingCoordinate { table: String, coordinate: String },
    #[error("kinematics `{table}`: column `{column}` is neither `time` nor `q_`/`u_`/`udot_<coordinate>`")]
    UnknownColumn { table: String, column: String },
    #[error("kinematics `{table}`: value {value} in column `{column}` at row {row} (time {time}) is not finite")]
    NonFinite {
        table: String,
        column: String,
        row: usize,
        time: f64,
        value: f64,
    },
    #[error("external force `{force}`: body `{body}` does not exist in the model")]
    UnknownBody { force: String, body: String },
    #[error("time range [{t0}, {t1}] selects no kinematics row (rows span {first} to {last})")]
    EmptyTimeRange {
        t0: f64,
        t1: f64,
        first: f64,
        last: f64,
    },
    #[error("coordinates `{table}`: {source}")]
    Signal {
        table: String,
        #[source]
        source: signal::SignalError,
    },
    #[error("coordinates `{table}` has no `inDegrees` header: say whether angles are degrees")]
    UnknownAngleUnit { table: String },
    #[error("setup `{setup}`: {what}")]
    Setup { setup: String, what: String },
    #[error("external loads at time {time}: force `{force}` is not finite")]
    NonFiniteLoad { force: String, time: f64 },
}

/// Explicit kinematics: q, u, u̇ per row, in the model's coordinate order (SI units).
#[derive(Clone, Debug, PartialEq)]
pub struct Kinematics {
    pub time: Vec<f64>,
    pub q: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
    pub udot: Vec<Vec<f64>>,
}

impl Kinematics {
    /// From a table with columns `q_<coord>`, `u_<coord>`, `udot_<coord>` for every model
    /// coordinate (the `id_kinematics_*.csv` format; radians, metres). A column for a coordinate
    /// the model lacks, an unknown column, or a non-finite value is an error.
    pub fn from_table(model: &Model, table: &Table) -> Result<Self, InverseDynamicsError> {
        let n = model.nq();
        let mut cols = vec![[usize::MAX; 3]; n];
        for (k, label) in table.column_labels.iter().enumerate() {
            let (kind, name) = if let Some(c) = label.strip_prefix("udot_") {
                (2, c)
            } else if let Some(c) = label.strip_prefix("u_") {
                (1, c)
            } else if let Some(c) = label.strip_prefix("q_") {
                (0, c)
            } else {
                return Err(InverseDynamicsError::UnknownColumn {
                    table: table.name.clone(),
                    column: label.clone(),
                });
            };
            let Some(id) = model.coordinate_id(name) else {
                return Err(InverseDynamicsError::UnknownCoordinate {
                    table: table.name.clone(),
                    column: label.clone(),
                    coordinate: name.to_string(),
                });
            };
            cols[id.0][kind] = k;
        }
        for (i, c) in model.coordinates.iter().enumerate() {
            for (kind, prefix) in ["q_", "u_", "udot_"].iter().enumerate() {
                if cols[i][kind] == usize::MAX {
                    return Err(InverseDynamicsError::MissingColumn {
                        table: table.name.clone(),
                        column: format!("{prefix}{}", c.name),
                        coordinate: c.name.clone(),
                    });
                }
            }
        }
        let rows = table.n_rows();
        let mut out = Kinematics {
            time: table.time.clone(),
            q: Vec::with_capacity(rows),
            u: Vec::with_capacity(rows),
            udot: Vec::with_capacity(rows),
        };
        for (r, row) in table.data.iter().enumerate() {
            for &k in cols.iter().flatten() {
                if !row[k].is_finite() {
                    return Err(InverseDynamicsError::NonFinite {
                        table: table.name.clone(),
                        column: table.column_labels[k].clone(),
                        row: r + 1,
                        time: table.time[r],
                        value: row[k],
                    });
                }
            }
            out.q.push(cols.iter().map(|c| row[c[0]]).collect());
            out.u.push(cols.iter().map(|c| row[c[1]]).collect());
            out.udot.push(cols.iter().map(|c| row[c[2]]).collect());
        }
        Ok(out)
    }
}

impl Kinematics {
    /// From a coordinates motion (`.mot`/`.sto` with one column per coordinate, named as the
    /// coordinate or `/jointset/<joint>/<coordinate>/value`) processed as OpenSim's
    /// `InverseDynamicsTool` does ([`signal::id_tool_kinematics`]: pad, optional low-pass IIR at
    /// `lowpass_hz`, degrees → radians for rotational coordinates when `inDegrees=yes`,
    /// interpolating quintic GCV splines whose derivatives give u and u̇), evaluated at the
    /// processed times inside `time_range` (default: the motion's span). A column the model
    /// lacks and a model coordinate the file lacks are errors ([`InverseDynamicsError::MissingCoordinate`];
    /// OpenSim's tool warns and holds such a coordinate at its default value, which hides a
    /// motion made for another model).
    pub fn from_coordinates(
        model: &Model,
        table: &Table,
        lowpass_hz: Option<f64>,
        time_range: Option<(f64, f64)>,
    ) -> Result<Self, InverseDynamicsError> {
        let in_degrees =
            table
                .in_degrees
                .ok_or_else(|| InverseDynamicsError::UnknownAngleUnit {
                    table: table.name.clone(),
                })?;
        let mut ids = Vec::with_capacity(table.n_columns());
        for label in &table.column_labels {
            let name = label
                .strip_suffix("/value")
                .map(|p| p.rsplit('/').next().unwrap_or(p))
                .unwrap_or(label);
            let id = model.coordinate_id(name).ok_or_else(|| {
                InverseDynamicsError::UnknownCoordinate {
                    table: table.name.clone(),
                    column: label.clone(),
                    coordinate: name.to_string(),
                }
            })?;
            ids.push(id);
        }
        let mut in_file = vec![false; model.nq()];
        for id in &ids {
            in_file[id.0] = true;
        }
        if let Some(i) = in_file.iter().position(|present| !present) {
            return Err(InverseDynamicsError::MissingCoordinate {
                table: table.name.clone(),
                coordinate: model.coordinates[i].name.clone(),
            });
        }
        let columns: Vec<Vec<f64>> = (0..table.n_columns()).map(|c| table.column_at(c)).collect();
        let scale: Vec<f64> = ids
            .iter()
            .map(|id| {
                if in_degrees && model.coordinates[id.0].motion_type.is_rotational() {
                    std::f64::consts::PI / 180.0
                } else {
                    1.0
                }
            })
            .collect();
        let splines = signal::id_tool_kinematics(&table.time, &columns, &scale, lowpass_hz)
            .map_err(|source| InverseDynamicsError::Signal {
                table: table.name.clone(),
                source,
            })?;
        // Without a time range OpenSim solves over the motion's own span, never the padding.
        let span = (
            table.time.first().copied().unwrap_or(0.0),
            table.time.last().copied().unwrap_or(0.0),
        );
        let (t0, t1) = time_range.unwrap_or(span);
        let time = splines.output_times(t0, t1);
        let mut out = Kinematics {
            q: vec![model.default_q(); time.len()],
            u: vec![vec![0.0; model.nv()]; time.len()],
            udot: vec![vec![0.0; model.nv()]; time.len()],
            time,
        };
        for (r, &t) in out.time.iter().enumerate() {
            for (j, id) in ids.iter().enumerate() {
                out.q[r][id.0] = splines.q(j, t);
                out.u[r][id.0] = splines.u(j, t);
                out.udot[r][id.0] = splines.udot(j, t);
            }
        }
        Ok(out)
    }
}

/// Where the tool's kinematics come from (`--kinematics` or `--coordinates`).
#[derive(Clone, Debug, PartialEq)]
pub enum KinematicsSource<'a> {
    /// Explicit q, u, u̇ (`id_kinematics_*.csv` format), evaluated at each row.
    Explicit(&'a Path),
    /// A coordinates motion, splined and differentiated as OpenSim does.
    Coordinates {
        path: &'a Path,
        lowpass_hz: Option<f64>,
    },
}

/// Settings of the tool (OpenSim's `time_range` and `forces_to_exclude`).
#[derive(Clone, Debug, PartialEq)]
pub struct InverseDynamicsSettings {
    /// Only rows with `t0 <= time <= t1`; `None` for all rows.
    pub time_range: Option<(f64, f64)>,
    /// Force names or groups (`Muscles`, `Actuators`, `All`) excluded (default `Muscles`).
    pub forces_to_exclude: Vec<String>,
}

impl Default for InverseDynamicsSettings {
    fn default() -> Self {
        Self {
            time_range: None,
            forces_to_exclude: vec!["Muscles".into()],
        }
    }
}

/// Generalized forces per row, columns in OpenSim's order and names.
#[derive(Clone, Debug, PartialEq)]
pub struct InverseDynamicsResult {
    pub time: Vec<f64>,
    /// `<coordinate>_moment` / `<coordinate>_force`.
    pub labels: Vec<String>,
    /// `generalized_forces[row][column]` (N·m or N).
    pub generalized_forces: Vec<Vec<f64>>,
    /// Model force elements that OpenSim would have applied (not named by
    /// `forces_to_exclude`) but that this tool does not: `(name, type)`.
    pub not_applied: Vec<(String, String)>,
}

impl InverseDynamicsResult {
    /// As an OpenSim `.sto` table (`inDegrees=no`).
    pub fn to_table(&self) -> Result<Table, TableError> {
        let mut t = Table::new("Inverse Dynamics Generalized Forces", self.labels.clone());
        t.in_degrees = Some(false);
        for (time, row) in self.time.iter().zip(&self.generalized_forces) {
            t.push_row(*time, row.clone())?;
        }
        Ok(t)
    }
}

/// An external force resolved against the model.
struct BoundLoad<'a> {
    name: &'a str,
    force: &'a osim::external_loads::ExternalForce,
    body: BodyId,
    /// `None` = ground.
    force_frame: Option<BodyId>,
    point_frame: Option<BodyId>,
}

fn frame(model: &Model, force: &str, name: &str) -> Result<Option<BodyId>, InverseDynamicsError> {
    if name.is_empty() || name == "ground" {
        return Ok(None);
    }
    model
        .body_id(name)
        .map(Some)
        .ok_or_else(|| InverseDynamicsError::UnknownBody {
            force: force.to_string(),
            body: name.to_string(),
        })
}

/// Runs inverse dynamics on explicit kinematics with optional external loads.
pub fn inverse_dynamics(
    model: &Model,
    kinematics: &Kinematics,
    loads: Option<&ExternalLoads>,
    settings: &InverseDynamicsSettings,
) -> Result<InverseDynamicsResult, InverseDynamicsError> {
    let excluded = |name: &str, group: &str| {
        settings
            .forces_to_exclude
            .iter()
            .any(|e| e == "All" || e == name || e.eq_ignore_ascii_case(group))
    };
    let not_applied = model
        .forces
        .iter()
        .filter(|f| {
            let group = match f {
                ForceElement::Muscle(_) => "Muscles",
                ForceElement::CoordinateActuator(_) => "Actuators",
                _ => "",
            };
            !excluded(f.name(), group)
        })
        .map(|f| (f.name().to_string(), f.type_name().to_string()))
        // Force elements the reader lists but does not model (`CoordinateLimitForce`, bushings,
        // ligaments, …): OpenSim's tool applies them too unless excluded by name or `All`.
        .chain(
            model
                .unsupported
                .iter()
                .filter(|u| u.set == "ForceSet" || u.set == "components")
                .filter(|u| !excluded(&u.name, ""))
                .map(|u| (u.name.clone(), u.type_name.clone())),
        )
        .collect();

    if let Some(l) = loads {
        // Names the loads file, the line of the force and the model's bodies.
        l.check_bodies(model)?;
    }
    let mut bound = Vec::new();
    for f in loads.map(|l| l.forces.as_slice()).unwrap_or(&[]) {
        if !f.spec.enabled {
            continue;
        }
        let name = f.spec.name.as_str();
        let body = frame(model, name, &f.spec.applied_to_body)?.ok_or_else(|| {
            InverseDynamicsError::UnknownBody {
                force: name.to_string(),
                body: "ground (a load on ground does nothing)".into(),
            }
        })?;
        bound.push(BoundLoad {
            name,
            force: f,
            body,
            force_frame: frame(model, name, &f.spec.force_expressed_in_body)?,
            point_frame: frame(model, name, &f.spec.point_expressed_in_body)?,
        });
    }

    let rows: Vec<usize> = (0..kinematics.time.len())
        .filter(|&r| {
            settings
                .time_range
                .is_none_or(|(t0, t1)| kinematics.time[r] >= t0 && kinematics.time[r] <= t1)
        })
        .collect();
    if rows.is_empty() {
        let (t0, t1) = settings.time_range.unwrap_or((f64::NAN, f64::NAN));
        return Err(InverseDynamicsError::EmptyTimeRange {
            t0,
            t1,
            first: kinematics.time.first().copied().unwrap_or(f64::NAN),
            last: kinematics.time.last().copied().unwrap_or(f64::NAN),
        });
    }

    let order = model.coordinates_in_tree_order();
    let labels = order
        .iter()
        .map(|c| model.coordinates[c.0].generalized_force_label())
        .collect();
    let mut data = Data::<f64>::new(model);
    let mut ext: Vec<ExternalWrench<f64>> = Vec::with_capacity(bound.len());
    let mut result = InverseDynamicsResult {
        time: Vec::with_capacity(rows.len()),
        labels,
        generalized_forces: Vec::with_capacity(rows.len()),
        not_applied,
    };
    let needs_poses = bound.iter().any(|b| {
        b.force_frame.is_some() || b.point_frame.is_some() || b.force.point_columns.is_none()
    });
    for r in rows {
        let t = kinematics.time[r];
        let (q, u, udot) = (&kinematics.q[r], &kinematics.u[r], &kinematics.udot[r]);
        if needs_poses {
            forward_kinematics_position(model, &mut data, q);
        }
        ext.clear();
        for b in &bound {
            let s = b.force.evaluate(t);
            let v = |a: Option<[f64; 3]>| a.map(|a| Vec3::new(a[0], a[1], a[2]));
            let to_ground = |frame: Option<BodyId>, x: Vec3<f64>| match frame {
                Some(f) => data.world_from_body[f.0].apply_vector(&x),
                None => x,
            };
            let force = v(s.force)
                .map(|f| to_ground(b.force_frame, f))
                .unwrap_or_else(Vec3::zero);
            let torque = v(s.torque)
                .map(|m| to_ground(b.force_frame, m))
                .unwrap_or_else(Vec3::zero);
            let point = match v(s.point) {
                Some(p) => match b.point_frame {
                    Some(f) => data.world_from_body[f.0].apply_point(&p),
                    None => p,
                },
                None => data.world_from_body[b.body.0].translation,
            };
            if ![force, torque, point]
                .iter()
                .all(|x| x.x.is_finite() && x.y.is_finite() && x.z.is_finite())
            {
                return Err(InverseDynamicsError::NonFiniteLoad {
                    force: b.name.to_string(),
                    time: t,
                });
            }
            ext.push(ExternalWrench {
                body: b.body,
                force_in_world: force,
                point_in_world: point,
                torque_in_world: torque,
            });
        }
        let tau = rnea(model, &mut data, q, u, udot, &ext);
        result.time.push(t);
        result
            .generalized_forces
            .push(order.iter().map(|c| tau[c.0]).collect());
    }
    Ok(result)
}

/// What `sprintsim id --model M (--kinematics K.csv | --coordinates C.mot [--lowpass-hz F])
/// [--external-loads L.xml] [--exclude-forces LIST] [--time-range T0 T1] --output OUT.sto`
/// runs: reads the files, runs [`inverse_dynamics`], writes the `.sto` atomically, and returns
/// the result.
pub fn run_inverse_dynamics_files(
    model_path: &Path,
    source: &KinematicsSource,
    external_loads_path: Option<&Path>,
    settings: &InverseDynamicsSettings,
    output: &Path,
) -> Result<InverseDynamicsResult, InverseDynamicsError> {
    let model = read_model(model_path)?;
    // The tables' errors name them by their `name`: make that the file read.
    let read_table = |path: &Path| {
        read_table(path).map(|mut t| {
            t.name = path.display().to_string();
            t
        })
    };
    // The coordinates path selects its output times itself (OpenSim's `findIndex` rule, which
    // may start just before t0), so the time range is not applied twice.
    let (kinematics, settings) = match source {
        KinematicsSource::Explicit(path) => (
            Kinematics::from_table(&model, &read_table(path)?)?,
            settings.clone(),
        ),
        KinematicsSource::Coordinates { path, lowpass_hz } => (
            Kinematics::from_coordinates(
                &model,
                &read_table(path)?,
                *lowpass_hz,
                settings.time_range,
            )?,
            InverseDynamicsSettings {
                time_range: None,
                ..settings.clone()
            },
        ),
    };
    let loads = external_loads_path.map(read_external_loads).transpose()?;
    let result = inverse_dynamics(&model, &kinematics, loads.as_ref(), &settings)?;
    write_sto(output, &result.to_table()?)?;
    Ok(result)
}

/// What `sprintsim run-tool Setup_ID.xml` runs for an `InverseDynamicsTool` setup (read by
/// [`osim::setup::read_tool_setup`], paths already relative to the setup file): model,
/// `coordinates_file` with `lowpass_cutoff_frequency_for_coordinates`, `external_loads_file`,
/// `time_range`, `forces_to_exclude`. Writes `results_directory/output_gen_force_file`, or
/// `output` when given, and returns the result and the path written.
pub fn run_inverse_dynamics_setup(
    setup: &osim::setup::InverseDynamicsSetup,
    output: Option<&Path>,
) -> Result<(InverseDynamicsResult, std::path::PathBuf), InverseDynamicsError> {
    let missing = |what: &str| InverseDynamicsError::Setup {
        setup: setup.output_gen_force_file.clone(),
        what: format!("no <{what}>"),
    };
    let model = setup
        .model_file
        .as_deref()
        .ok_or_else(|| missing("model_file"))?;
    let coordinates = setup
        .coordinates_file
        .as_deref()
        .ok_or_else(|| missing("coordinates_file"))?;
    let settings = InverseDynamicsSettings {
        time_range: setup.time_range,
        forces_to_exclude: if setup.forces_to_exclude.is_empty() {
            InverseDynamicsSettings::default().forces_to_exclude
        } else {
            setup.forces_to_exclude.clone()
        },
    };
    let out = output
        .map(Path::to_path_buf)
        .unwrap_or_else(|| setup.results_directory.join(&setup.output_gen_force_file));
    let source = KinematicsSource::Coordinates {
        path: coordinates,
        lowpass_hz: setup.lowpass_cutoff_hz,
    };
    let result = run_inverse_dynamics_files(
        model,
        &source,
        setup.external_loads_file.as_deref(),
        &settings,
        &out,
    )?;
    Ok((result, out))
}
