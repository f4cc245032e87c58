//! OpenSim tool setup files: `InverseDynamicsTool` and `InverseKinematicsTool` XML.
//!
//! Paths inside a setup are returned resolved against the setup file's directory (OpenSim
//! resolves them against the working directory of the GUI/`opensim-cmd`, which for the shared
//! pipelines is the setup's folder). Empty or `Unassigned` entries are `None`.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors reading a tool setup file.
#[derive(Debug, Error)]
pub enum SetupError {
    #[error("cannot read setup file `{path}`: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Encoding(#[from] crate::text::InvalidUtf8),
    #[error("`{path}` is not valid XML: {message}")]
    Xml { path: PathBuf, message: String },
    #[error("`{path}`: expected a <{expected}> element, found none")]
    MissingTool { path: PathBuf, expected: String },
    #[error("`{path}` line {line}: <{element}> {message}")]
    BadValue {
        path: PathBuf,
        line: u32,
        element: String,
        message: String,
    },
}

/// An `InverseDynamicsTool` setup (OpenSim 3.x and 4.x spellings).
#[derive(Clone, Debug, PartialEq)]
pub struct InverseDynamicsSetup {
    pub model_file: Option<PathBuf>,
    pub coordinates_file: Option<PathBuf>,
    pub external_loads_file: Option<PathBuf>,
    /// `lowpass_cutoff_frequency_for_coordinates`; negative or absent = no filtering.
    pub lowpass_cutoff_hz: Option<f64>,
    pub time_range: Option<(f64, f64)>,
    /// `forces_to_exclude` entries as written (`Muscles`, `All`, names…).
    pub forces_to_exclude: Vec<String>,
    pub results_directory: PathBuf,
    pub output_gen_force_file: String,
}

/// One IK task: a marker or a coordinate, with its weight.
#[derive(Clone, Debug, PartialEq)]
pub struct IkTask {
    pub name: String,
    pub apply: bool,
    pub weight: f64,
    pub kind: IkTaskKind,
}

#[derive(Clone, Debug, PartialEq)]
pub enum IkTaskKind {
    Marker,
    /// `IKCoordinateTask`: the target value's source.
    Coordinate(CoordinateTarget),
}

/// Source of an `IKCoordinateTask`'s target (`value_type`).
#[derive(Clone, Debug, PartialEq)]
pub enum CoordinateTarget {
    /// The coordinate's default value in the model.
    DefaultValue,
    /// `manual_value` with `value` (the model's units as written: degrees for rotational
    /// coordinates, as OpenSim's GUI writes them).
    ManualValue(f64),
    /// From `coordinate_file`.
    FromFile,
}

/// An `InverseKinematicsTool` setup.
#[derive(Clone, Debug, PartialEq)]
pub struct InverseKinematicsSetup {
    pub model_file: Option<PathBuf>,
    pub marker_file: Option<PathBuf>,
    pub coordinate_file: Option<PathBuf>,
    pub time_range: Option<(f64, f64)>,
    /// `Inf` (constraints enforced strictly) is `f64::INFINITY`.
    pub constraint_weight: f64,
    pub accuracy: f64,
    pub tasks: Vec<IkTask>,
    pub output_motion_file: Option<PathBuf>,
    pub results_directory: PathBuf,
}

/// Which tool a setup file holds.
#[derive(Clone, Debug, PartialEq)]
pub enum ToolSetup {
    InverseDynamics(InverseDynamicsSetup),
    InverseKinematics(InverseKinematicsSetup),
}

struct Doc<'a> {
    path: &'a Path,
    dir: PathBuf,
    text: &'a str,
}

impl Doc<'_> {
    fn line(&self, node: roxmltree::Node) -> u32 {
        let pos = node.range().start;
        self.text[..pos].bytes().filter(|&b| b == b'\n').count() as u32 + 1
    }
    fn child<'a, 'i>(
        &self,
        node: roxmltree::Node<'a, 'i>,
        name: &str,
    ) -> Option<roxmltree::Node<'a, 'i>> {
        node.children()
            .find(|c| c.is_element() && c.tag_name().name() == name)
    }
    fn text_of(&self, node: roxmltree::Node, name: &str) -> Option<String> {
        let t = self.child(node, name)?.text()?.trim().to_string();
        if t.is_empty() || t == "Unassigned" {
            None
        } else {
            Some(t)
        }
    }
    fn path_of(&self, node: roxmltree::Node, name: &str) -> Option<PathBuf> {
        self.text_of(node, name).map(|t| self.dir.join(t))
    }
    fn bad(&self, node: roxmltree::Node, element: &str, message: String) -> SetupError {
        SetupError::BadValue {
            path: self.path.to_path_buf(),
            line: self.line(node),
            element: element.to_string(),
            message,
        }
    }
    fn number(&self, node: roxmltree::Node, name: &str) -> Result<Option<f64>, SetupError> {
        let Some(el) = self.child(node, name) else {
            return Ok(None);
        };
        let Some(t) = el.text().map(str::trim).filter(|t| !t.is_empty()) else {
            return Ok(None);
        };
        parse_number(t)
            .map(Some)
            .ok_or_else(|| self.bad(el, name, format!("`{t}` is not a number")))
    }
    fn time_range(&self, node: roxmltree::Node) -> Result<Option<(f64, f64)>, SetupError> {
        let Some(el) = self.child(node, "time_range") else {
            return Ok(None);
        };
        let t = el.text().unwrap_or("").trim();
        if t.is_empty() {
            return Ok(None);
        }
        let v: Option<Vec<f64>> = t.split_whitespace().map(parse_number).collect();
        match v.as_deref() {
            Some([a, b]) if a <= b => Ok(Some((*a, *b))),
            _ => Err(self.bad(
                el,
                "time_range",
                format!("`{t}` is not two increasing times"),
            )),
        }
    }
}

fn parse_number(t: &str) -> Option<f64> {
    match t {
        "Inf" | "inf" | "Infinity" | "+Inf" => Some(f64::INFINITY),
        "-Inf" | "-inf" | "-Infinity" => Some(f64::NEG_INFINITY),
        _ => t.parse::<f64>().ok(),
    }
}

fn parse_bool(t: &str) -> Option<bool> {
    match t.trim() {
        "true" | "1" => Some(true),
        "false" | "0" => Some(false),
        _ => None,
    }
}

/// Reads a setup file and dispatches on the tool it holds.
pub fn read_tool_setup(path: &Path) -> Result<ToolSetup, SetupError> {
    let bytes = std::fs::read(path).map_err(|source| SetupError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let text = crate::text::decode_xml(bytes, path)?;
    let xml = roxmltree::Document::parse(&text).map_err(|e| SetupError::Xml {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let doc = Doc {
        path,
        dir,
        text: &text,
    };
    let find = |name: &str| {
        xml.descendants()
            .find(|n| n.is_element() && n.tag_name().name() == name)
    };
    if let Some(tool) = find("InverseDynamicsTool") {
        return parse_id(&doc, tool).map(ToolSetup::InverseDynamics);
    }
    if let Some(tool) = find("InverseKinematicsTool") {
        return parse_ik(&doc, tool).map(ToolSetup::InverseKinematics);
    }
    Err(SetupError::MissingTool {
        path: path.to_path_buf(),
        expected: "InverseDynamicsTool or InverseKinematicsTool".into(),
    })
}

fn results_dir(doc: &Doc, tool: roxmltree::Node) -> PathBuf {
    match doc.text_of(tool, "results_directory") {
        Some(d) => doc.dir.join(d),
        None => doc.dir.clone(),
    }
}

fn parse_id(doc: &Doc, tool: roxmltree::Node) -> Result<InverseDynamicsSetup, SetupError> {
    let cutoff = doc.number(tool, "lowpass_cutoff_frequency_for_coordinates")?;
    Ok(InverseDynamicsSetup {
        model_file: doc.path_of(tool, "model_file"),
        coordinates_file: doc.path_of(tool, "coordinates_file"),
        external_loads_file: doc.path_of(tool, "external_loads_file"),
        lowpass_cutoff_hz: cutoff.filter(|&f| f > 0.0),
        time_range: doc.time_range(tool)?,
        forces_to_exclude: doc
            .text_of(tool, "forces_to_exclude")
            .map(|t| t.split_whitespace().map(str::to_string).collect())
            .unwrap_or_default(),
        results_directory: results_dir(doc, tool),
        output_gen_force_file: doc
            .text_of(tool, "output_gen_force_file")
            .unwrap_or_else(|| "inverse_dynamics.sto".into()),
    })
}

fn parse_ik(doc: &Doc, tool: roxmltree::Node) -> Result<InverseKinematicsSetup, SetupError> {
    let mut tasks = Vec::new();
    if let Some(set) = doc.child(tool, "IKTaskSet") {
        for task in set.descendants().filter(|n| n.is_element()) {
            let kind = match task.tag_name().name() {
                "IKMarkerTask" => IkTaskKind::Marker,
                "IKCoordinateTask" => {
                    let value_type = doc
                        .text_of(task, "value_type")
                        .unwrap_or_else(|| "default_value".into());
                    IkTaskKind::Coordinate(match value_type.as_str() {
                        "default_value" => CoordinateTarget::DefaultValue,
                        "manual_value" => {
                            CoordinateTarget::ManualValue(doc.number(task, "value")?.unwrap_or(0.0))
                        }
                        "from_file" => CoordinateTarget::FromFile,
                        other => {
                            return Err(doc.bad(
                                task,
                                "value_type",
                                format!("unknown value type `{other}`"),
                            ))
                        }
                    })
                }
                _ => continue,
            };
            let name = task
                .attribute("name")
                .ok_or_else(|| {
                    doc.bad(task, task.tag_name().name(), "has no name attribute".into())
                })?
                .to_string();
            let apply = match doc.text_of(task, "apply") {
                None => true,
                Some(t) => parse_bool(&t)
                    .ok_or_else(|| doc.bad(task, "apply", format!("`{t}` is not true/false")))?,
            };
            let weight = doc.number(task, "weight")?.unwrap_or(1.0);
            tasks.push(IkTask {
                name,
                apply,
                weight,
                kind,
            });
        }
    }
    Ok(InverseKinematicsSetup {
        model_file: doc.path_of(tool, "model_file"),
        marker_file: doc.path_of(tool, "marker_file"),
        coordinate_file: doc.path_of(tool, "coordinate_file"),
        time_range: doc.time_range(tool)?,
        constraint_weight: doc
            .number(tool, "constraint_weight")?
            .unwrap_or(f64::INFINITY),
        accuracy: doc.number(tool, "accuracy")?.unwrap_or(1e-5),
        tasks,
        output_motion_file: doc.path_of(tool, "output_motion_file"),
        results_directory: results_dir(doc, tool),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(p: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data")
            .join(p)
    }

    #[test]
    fn reads_the_shared_id_setups() {
        let ToolSetup::InverseDynamics(s) = read_tool_setup(&data(
            "gait2392_walking/inverse_dynamics_opensim46_setup.xml",
        ))
        .unwrap() else {
            panic!("not an ID setup")
        };
        assert_eq!(s.time_range, Some((0.4, 1.6)));
        assert_eq!(s.lowpass_cutoff_hz, Some(6.0));
        assert_eq!(s.forces_to_exclude, vec!["Muscles".to_string()]);
        assert!(s.model_file.unwrap().ends_with("subject01_simbody.osim"));
        assert!(s.external_loads_file.unwrap().exists());
        assert_eq!(s.output_gen_force_file, "inverse_dynamics_opensim46.sto");
    }

    #[test]
    fn reads_the_shared_ik_setups() {
        let ToolSetup::InverseKinematics(s) =
            read_tool_setup(&data("gait2392_walking/subject01_Setup_IK.xml")).unwrap()
        else {
            panic!("not an IK setup")
        };
        assert_eq!(s.constraint_weight, 20.0);
        assert_eq!(s.accuracy, 1e-5);
        let sub = s
            .tasks
            .iter()
            .find(|t| t.name == "subtalar_angle_r")
            .unwrap();
        assert_eq!(
            sub.kind,
            IkTaskKind::Coordinate(CoordinateTarget::DefaultValue)
        );
        assert_eq!(sub.weight, 1000.0);
        let ToolSetup::InverseKinematics(h) =
            read_tool_setup(&data("hamner2010_running/Setup_IK.xml")).unwrap()
        else {
            panic!("not an IK setup")
        };
        assert!(h.constraint_weight.is_infinite());
        assert_eq!(
            h.tasks
                .iter()
                .filter(|t| t.kind == IkTaskKind::Marker)
                .count(),
            38
        );
        assert_eq!(h.time_range, Some((0.0, 9.983)));
        assert!(h.coordinate_file.is_none());
    }

    #[test]
    fn bad_setups_are_named() {
        let dir = std::env::temp_dir().join(format!("sprintsim-setup-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bad.xml");
        std::fs::write(
            &f,
            "<OpenSimDocument>\n<InverseDynamicsTool>\n<time_range>1 0</time_range>\n</InverseDynamicsTool></OpenSimDocument>",
        )
        .unwrap();
        let e = read_tool_setup(&f).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("time_range"), "{e}");
        std::fs::write(&f, "<OpenSimDocument><Nothing/></OpenSimDocument>").unwrap();
        assert!(matches!(
            read_tool_setup(&f),
            Err(SetupError::MissingTool { .. })
        ));
        std::fs::write(&f, "<OpenSimDocument><Nothing></OpenSimDocument>").unwrap();
        assert!(matches!(read_tool_setup(&f), Err(SetupError::Xml { .. })));
        assert!(matches!(
            read_tool_setup(&dir.join("missing.xml")),
            Err(SetupError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }
}
