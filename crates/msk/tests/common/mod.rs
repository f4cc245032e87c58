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
        own: None,
    })
    .collect()
}

/// The tests' pose and speeds: small, different values on every coordinate.
#[allow(dead_code)]
pub fn pose(nq: usize) -> (Vec<f64>, Vec<f64>) {
    let q = (0..nq).map(|i| 0.05 * ((i as f64) * 0.7).sin()).collect();
    let v = (0..nq).map(|i| 0.3 * ((i as f64) * 1.3).cos()).collect();
    (q, v)
}

/// The lowest point (y) of the spheres of `foot` (every sphere for `None`) at pose `q`.
#[allow(dead_code)]
pub fn lowest_sphere_point(
    model: &model::Model,
    spheres: &[StudySphere],
    q: &[f64],
    foot: Option<usize>,
) -> f64 {
    use model::multibody::{forward_kinematics_position, station_position, Data};
    let mut data = Data::<f64>::new(model);
    forward_kinematics_position(model, &mut data, q);
    spheres
        .iter()
        .filter(|s| foot.is_none_or(|f| s.foot == f))
        .map(|s| {
            station_position(&data, s.body, &spatial::Vec3::from_array(s.location)).y - s.radius
        })
        .fold(f64::INFINITY, f64::min)
}

/// Two feet (`r`, `l`) of `spheres` on the given floors, with the 2022 study's calibrated
/// stiffness and dissipation.
#[allow(dead_code)]
pub fn feet(
    spheres: Vec<StudySphere>,
    floor_heights_m: Vec<f64>,
    grf_controls: msk::GrfControls,
    free: msk::FreeContact,
) -> msk::FootContact {
    msk::FootContact {
        feet: vec!["r".into(), "l".into()],
        spheres,
        floor_heights_m,
        parameters: model::contact::SmoothContactParameters::haralabidis2022(1602213.46, 0.0725),
        grf_controls,
        free,
    }
}

/// The problem of `model` over one second with the layer's default bounds.
#[allow(dead_code)]
pub fn one_second(model: msk::MskModel, reference: msk::Reference) -> msk::MskProblem {
    msk::MskProblem::new(
        model,
        reference,
        0.0,
        ocp::FinalTime::Fixed(1.0),
        &msk::BoundsRules::default(),
    )
    .unwrap()
}
