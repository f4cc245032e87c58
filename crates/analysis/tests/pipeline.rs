//! The whole measured-data pipeline against OpenSim: sprintsim's IK of the gait10dof walk, then
//! sprintsim's ID of that motion (6 Hz low-pass, the shipped GRF), compared with OpenSim's own
//! ID output shipped with the trial (made from OpenSim's IK with the same filter).
//!
//! Tolerance (issue 4): 2 N·m (or N) RMS per coordinate over the trial. The two IK solutions
//! differ by ≤ 0.011° RMS (tests/ik.rs) and OpenSim's IK motion has exact 1/60 s times where
//! ours keeps the marker file's 1 ms-rounded ones, so the two ID inputs are not identical.

use analysis::ik::{run_ik, IkRun};
use analysis::inverse_dynamics::{
    run_inverse_dynamics_files, InverseDynamicsSettings, KinematicsSource,
};
use osim::setup::{read_tool_setup, ToolSetup};
use osim::table::read_table;
use std::path::{Path, PathBuf};

fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(p)
}

#[test]
fn our_ik_then_our_id_matches_opensims_id_within_2_nm_rms() {
    let folder = "gait10dof18musc_walking";
    let ToolSetup::InverseKinematics(setup) =
        read_tool_setup(&data(&format!("{folder}/walk_Setup_IK.xml"))).unwrap()
    else {
        panic!("not an IK setup")
    };
    let dir = std::env::temp_dir().join(format!("sprintsim-pipeline-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let motion = dir.join("walk_ik.mot");
    // The setup's relative paths assume another folder layout (README): give the files here.
    let run = IkRun::from_setup(
        &setup,
        Some(data(&format!("{folder}/subject01.osim"))),
        Some(data(&format!("{folder}/subject01_walk.trc"))),
        Some(motion.clone()),
    )
    .unwrap();
    run_ik(&run, &mut |_, _| {}).unwrap();
    let id_out = dir.join("walk_id.sto");
    let result = run_inverse_dynamics_files(
        &data(&format!("{folder}/subject01.osim")),
        &KinematicsSource::Coordinates {
            path: &motion,
            lowpass_hz: Some(6.0),
        },
        Some(&data(&format!("{folder}/subject01_walk_grf.xml"))),
        &InverseDynamicsSettings::default(),
        &id_out,
    )
    .unwrap();
    let reference =
        read_table(&data(&format!("{folder}/subject01_walk_ID_reference.sto"))).unwrap();
    // Output times stay inside the motion's span, to within one sample (OpenSim's nearest-row
    // rule), never in the padding.
    let (first, last) = (result.time[0], *result.time.last().unwrap());
    assert!(
        first > -0.017 && last < 2.5 + 0.017,
        "output spans [{first}, {last}]"
    );
    for (j, label) in reference.column_labels.iter().enumerate() {
        let k = result
            .labels
            .iter()
            .position(|l| l == label)
            .unwrap_or_else(|| panic!("no column {label}"));
        let ours: Vec<f64> = result.generalized_forces.iter().map(|r| r[k]).collect();
        let (mut sq, mut n) = (0.0, 0);
        for (r, &t) in reference.time.iter().enumerate() {
            if t < first || t > last {
                continue;
            }
            let i = result
                .time
                .partition_point(|&x| x < t)
                .clamp(1, result.time.len() - 1);
            let (t0, t1) = (result.time[i - 1], result.time[i]);
            let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
            let v = ours[i - 1] * (1.0 - w) + ours[i] * w;
            sq += (v - reference.data[r][j]).powi(2);
            n += 1;
        }
        assert!(n > 140, "only {n} reference rows inside our output span");
        let rms = (sq / n as f64).sqrt();
        eprintln!("{label:28} RMS {rms:.3}");
        assert!(rms < 2.0, "{label}: RMS {rms:.3} vs OpenSim's ID");
    }
    std::fs::remove_dir_all(&dir).ok();
}
