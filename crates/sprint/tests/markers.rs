//! Marker-based motion input of the tracking study (`motion.markers` + `motion.ik_setup`).

use sprint::anthropometry::{sprinter_model, Anthropometry, MarkerSpec};
use sprint::demo::{demo_study, DEMO_GRF, DEMO_MOTION};
use sprint::tracking::Experiment;
use std::path::PathBuf;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sprint_markers_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(dir.join("data")).unwrap();
    dir
}

/// `motion.markers` + `motion.ik_setup` give the same tracked motion as the coordinates the
/// markers were made from. The generated sprinter gets three markers on every body; they are
/// placed by forward kinematics at every frame of the demo's stance, written as a `.trc` and
/// solved by the study's IK from the model's default pose (set to the first frame, as a user
/// sets a model's default pose near the trial). The targets then equal the source's to 1e-4
/// rad (m for translations): the markers are exact, so only IK's accuracy (1e-5) and the
/// printed digits remain.
#[test]
fn markers_with_an_ik_setup_give_the_motion_they_were_made_from() {
    use model::multibody::{forward_kinematics_position, station_position, Data};
    use osim::trc::{write_trc, LengthUnit, MarkerTable};
    let dir = temp_dir("ik");
    std::fs::write(dir.join("data/demo_stance_grf.mot"), DEMO_GRF).unwrap();
    let motion_path = dir.join("data/demo_stance_ik.mot");
    std::fs::write(&motion_path, DEMO_MOTION).unwrap();
    let base = demo_study(&dir);

    let mut spec = sprinter_model(&Anthropometry::default());
    for b in spec.bodies.clone() {
        for (k, offset) in [[0.06, 0.0, 0.0], [0.0, 0.06, 0.0], [0.0, 0.0, 0.06]]
            .iter()
            .enumerate()
        {
            spec.markers.push(MarkerSpec {
                name: format!("{}_m{k}", b.name),
                body: b.name.clone(),
                location_in_body: [
                    b.com_in_body[0] + offset[0],
                    b.com_in_body[1] + offset[1],
                    b.com_in_body[2] + offset[2],
                ],
            });
        }
    }
    let first_model = osim::model_reader::parse_model(&spec.to_osim_xml(), &base.model.path)
        .expect("generated model");
    let motion = analysis::ik::read_coordinates_si(&first_model, &motion_path).unwrap();
    for joint in &mut spec.joints {
        for c in &mut joint.coordinates {
            if let Some(col) = motion.column_labels.iter().position(|l| *l == c.name) {
                c.default_value = motion.data[0][col];
            }
        }
    }
    let xml = spec.to_osim_xml();
    std::fs::write(&base.model.path, &xml).unwrap();
    let model = osim::model_reader::parse_model(&xml, &base.model.path).unwrap();
    let columns: Vec<usize> = model
        .coordinates
        .iter()
        .map(|c| {
            motion
                .column_labels
                .iter()
                .position(|l| *l == c.name)
                .unwrap()
        })
        .collect();

    let names: Vec<String> = model.markers.iter().map(|m| m.name.clone()).collect();
    assert!(names.len() >= 3 * spec.bodies.len());
    let mut trc = MarkerTable::new(names.clone(), LengthUnit::Metres, 500.0);
    let mut data = Data::new(&model);
    for (k, (t, row)) in motion.time.iter().zip(&motion.data).enumerate() {
        let q: Vec<f64> = columns.iter().map(|&c| row[c]).collect();
        forward_kinematics_position(&model, &mut data, &q);
        trc.frame_numbers.push(k as i64 + 1);
        trc.time.push(*t);
        trc.positions.push(
            model
                .markers
                .iter()
                .map(|m| station_position(&data, m.body, &m.location).to_array())
                .collect(),
        );
    }
    trc.orig_num_frames = trc.time.len();
    let trc_path = dir.join("data/demo_markers.trc");
    write_trc(&trc_path, &trc).unwrap();
    let tasks: String = names
        .iter()
        .map(|n| {
            format!(
                "<IKMarkerTask name=\"{n}\"><apply>true</apply><weight>1</weight></IKMarkerTask>"
            )
        })
        .collect();
    let setup = dir.join("data/setup_ik.xml");
    std::fs::write(
        &setup,
        format!(
            "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\
             <InverseKinematicsTool><accuracy>1e-05</accuracy><IKTaskSet><objects>{tasks}\
             </objects></IKTaskSet></InverseKinematicsTool></OpenSimDocument>\n"
        ),
    )
    .unwrap();

    let from_coordinates = Experiment::load(&base).unwrap();
    let mut study = base.clone();
    study.motion.ik = None;
    study.motion.markers = Some(trc_path);
    study.motion.ik_setup = Some(setup.clone());
    let from_markers = Experiment::load(&study).unwrap();
    assert_eq!(from_coordinates.target_times, from_markers.target_times);
    let nq = from_coordinates.nq();
    let (mut worst, mut at) = (0.0, 0);
    for (a, b) in from_coordinates.targets.iter().zip(&from_markers.targets) {
        for i in 0..nq {
            if (a[i] - b[i]).abs() > worst {
                (worst, at) = ((a[i] - b[i]).abs(), i);
            }
        }
    }
    assert!(
        worst < 1e-4,
        "IK motion differs from the source by {worst} at {}",
        model.coordinates[at].name
    );

    // A setup that is not an InverseKinematicsTool is named in the error.
    std::fs::write(
        &setup,
        "<OpenSimDocument Version=\"40000\"><InverseDynamicsTool/></OpenSimDocument>",
    )
    .unwrap();
    let msg = Experiment::load(&study).unwrap_err().to_string();
    assert!(msg.contains("setup_ik.xml"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
}
