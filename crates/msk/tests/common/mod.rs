//! What the `msk` integration tests share: the 2022 study's model and a small sphere set.

use msk::StudySphere;
use std::path::Path;

/// The 2022 study's model, `sprinter_hamner37dof_contact.osim`, from the shared data.
pub fn sprinter() -> model::Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim");
    osim::model_reader::read_model(&path).unwrap()
}

/// Two spheres per foot (foot 0 right, 1 left): a heel and a forefoot centre, at the calibrated
/// `right_6` and `right_1` and their mirror images, radius 2 cm.
pub fn heel_and_toe_spheres(model: &model::Model) -> Vec<StudySphere> {
    [
        ("calcn_r", [0.12, -0.028245, 0.0], 0),
        ("toes_r", [0.07, -0.03, -0.0286], 0),
        ("calcn_l", [0.12, -0.028245, 0.0], 1),
        ("toes_l", [0.07, -0.03, 0.0286], 1),
    ]
    .iter()
    .map(|(body, location, foot)| StudySphere {
        name: format!("{body}_sphere"),
        body: model.body_id(body).unwrap(),
        location: *location,
        radius: 0.02,
        foot: *foot,
    })
    .collect()
}
