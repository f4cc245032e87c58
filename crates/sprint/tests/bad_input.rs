//! The tracking study rejects bad input before solving, with errors naming the place: the
//! 2018 stance example (`examples/haralabidis2022_stance.toml`, on the shared sprint trial)
//! with one input changed.

use sprint::study::Study;
use sprint::tracking::{Experiment, TrackingError};
use std::path::{Path, PathBuf};

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/haralabidis2022_stance.toml")
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sprint_bad_input_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The study's IK result without the column of `knee_angle_l` (and `nColumns` one less): the
/// error names the coordinate and the file.
#[test]
fn motion_lacking_a_model_coordinate_names_it_and_the_file() {
    let mut study = Study::load(&example()).unwrap();
    let ik = study.motion.ik.clone().unwrap();
    let text = std::fs::read_to_string(&ik).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let labels = lines.iter().position(|l| l.starts_with("time\t")).unwrap();
    let k = lines[labels]
        .split('\t')
        .position(|c| c.trim() == "knee_angle_l")
        .unwrap();
    for line in &mut lines[..labels] {
        if let Some(n) = line.strip_prefix("nColumns=") {
            *line = format!("nColumns={}", n.trim().parse::<usize>().unwrap() - 1);
        }
    }
    for line in &mut lines[labels..] {
        let mut fields: Vec<&str> = line.split('\t').collect();
        fields.remove(k);
        *line = fields.join("\t");
    }
    let dir = temp_dir("motion");
    let mot = dir.join("no_left_knee_ik.mot");
    std::fs::write(&mot, lines.join("\n") + "\n").unwrap();
    study.motion.ik = Some(mot.clone());
    let e = Experiment::load(&study).unwrap_err();
    assert!(
        matches!(&e, TrackingError::Input { file, .. } if *file == mot),
        "{e:?}"
    );
    let m = e.to_string();
    assert!(
        m.contains(&mot.display().to_string()) && m.contains("coordinate `knee_angle_l`"),
        "{m}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `contact.spheres` naming a sphere the model lacks: the error names the sphere, the study
/// file and the model.
#[test]
fn study_naming_a_sphere_the_model_lacks_names_it_the_study_and_the_model() {
    let mut study = Study::load(&example()).unwrap();
    study.contact.spheres[2] = "right_9".into();
    let e = Experiment::load(&study).unwrap_err();
    assert!(matches!(&e, TrackingError::Model { .. }), "{e:?}");
    let m = e.to_string();
    assert!(
        m.contains("`right_9`")
            && m.contains(&study.source.display().to_string())
            && m.contains(&study.model.path.display().to_string()),
        "{m}"
    );
}
