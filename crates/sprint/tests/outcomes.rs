//! The outcome measures against hand computations on a synthetic trajectory of the 2022 model:
//! the whole body translating with constant acceleration (so the CoM moves with the pelvis), a
//! fixed posture with known hip, knee and lumbar angles, a right stance with a linear
//! anterior–posterior force and a sinusoidal knee moment.

use sprint::outcomes::{FootSeries, Outcomes, Trajectory};
use std::path::Path;

#[test]
fn outcome_measures_equal_hand_computations() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim");
    let model = osim::model_reader::read_model(&path).unwrap();
    let nq = model.nq();
    let id = |n: &str| model.coordinate_id(n).unwrap().0;
    let (tx, ty, hip, knee, lumbar) = (
        id("pelvis_tx"),
        id("pelvis_ty"),
        id("hip_flexion_r"),
        id("knee_angle_r"),
        id("lumbar_extension"),
    );
    let (v0, acc) = (5.0, 2.0);
    let time: Vec<f64> = (0..=40).map(|k| k as f64 * 0.01).collect();
    let mut q = Vec::new();
    let mut v = Vec::new();
    let mut grf_r = Vec::new();
    let mut moments = Vec::new();
    for &t in &time {
        let mut qk = vec![0.0; nq];
        qk[tx] = v0 * t + 0.5 * acc * t * t;
        qk[ty] = 1.0;
        qk[hip] = 0.3;
        qk[knee] = -0.5;
        qk[lumbar] = -0.2;
        let mut vk = vec![0.0; nq];
        vk[tx] = v0 + acc * t;
        q.push(qk);
        v.push(vk);
        let stance = (0.1 - 1e-9..=0.3 + 1e-9).contains(&t);
        grf_r.push(if stance {
            [-300.0 + 3000.0 * (t - 0.1), 1000.0, 0.0]
        } else {
            [0.0; 3]
        });
        let mut m = vec![0.0; nq];
        m[knee] = 100.0 * (2.0 * std::f64::consts::PI * t / 0.4).sin();
        m[hip] = 50.0;
        moments.push(m);
    }
    let grf_l = vec![[0.0; 3]; time.len()];
    let trajectory = Trajectory {
        time: &time,
        q: &q,
        v: &v,
        feet: vec![
            FootSeries {
                name: "r".into(),
                calcaneus: model.body_id("calcn_r").unwrap(),
                grf: &grf_r,
            },
            FootSeries {
                name: "l".into(),
                calcaneus: model.body_id("calcn_l").unwrap(),
                grf: &grf_l,
            },
        ],
        net_moments: &moments,
        stance_threshold_n: 20.0,
    };
    let o = Outcomes::compute(&model, &trajectory).unwrap();
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() < 1e-9 * b.abs().max(1.0),
            "{what}: {a} against {b}"
        )
    };
    let m = model.total_mass();
    let v1 = v0 + acc * 0.4;
    close(o.duration_s, 0.4, "duration");
    close(o.initial_com_velocity_m_s, v0, "initial CoM velocity");
    close(o.terminal_com_velocity_m_s, v1, "terminal CoM velocity");
    close(o.power_w, 0.5 * m * (v1 * v1 - v0 * v0) / 0.4, "power");
    // The stance: 0.1–0.3 s, F_x from −300 to +300 N through zero at 0.2 s.
    let r = &o.impulses["r"];
    close(r.duration_s, 0.2, "stance duration");
    close(r.net_ns, 0.0, "net impulse");
    close(r.propulsive_ns, 15.0, "propulsive impulse");
    close(r.braking_ns, -15.0, "braking impulse");
    assert!(!o.impulses.contains_key("l") && !o.takeoff_angles.contains_key("l"));
    // Touchdown at 0.1 s: the calcaneus translates with the body.
    close(
        o.touchdown["r"].foot_velocity_m_s,
        v0 + acc * 0.1,
        "foot touchdown velocity",
    );
    // Take-off at 0.3 s: thigh = hip flexion (the pelvis level), trunk = lumbar extension.
    let a = &o.takeoff_angles["r"];
    close(a.hip_flexion_deg, 0.3f64.to_degrees(), "hip");
    close(a.knee_angle_deg, (-0.5f64).to_degrees(), "knee");
    close(a.thigh_deg, 0.3f64.to_degrees(), "thigh");
    close(a.trunk_deg, (-0.2f64).to_degrees(), "trunk");
    close(
        a.trunk_thigh_deg,
        180.0 + 0.5f64.to_degrees(),
        "trunk-thigh",
    );
    // Peak moments over the stance: the knee sine spans +100 (0.1 s) to −100 (0.3 s).
    let p = &o.peak_moments;
    close(p["knee_r_extensor_nm"], 100.0, "knee extensor");
    close(p["knee_r_flexor_nm"], 100.0, "knee flexor");
    close(p["hip_r_flexor_nm"], 50.0, "hip flexor");
    close(p["hip_r_extensor_nm"], 0.0, "hip extensor");
    close(p["ankle_r_dorsiflexor_nm"], 0.0, "ankle");
}
