//! Kinematic targets from measured coordinates, checked against the two references we have:
//!
//! 1. OpenSim 4.6's inverse-dynamics pipeline (pad by half, `lowpassIIR` 6 Hz, degrees →
//!    radians, `GCVSplineSet(5)`, value and 1st/2nd derivatives): the q, u, u̇ it used are in
//!    `gait2392_walking/id_kinematics_opensim46.csv`.
//! 2. The 2022 paper's tracking targets, `haralabidis2022_sprint/twoSteps_IK_BSplines_*`:
//!    the authors' splined kinematics of `study2_p02_s_01_lowIK_modROI.mot` on their
//!    collocation grid (100 and 150 mesh intervals, Radau points).

use osim::table::{read_table, Table};
use signal::{id_tool_kinematics, BSpline, Butterworth, Padding};
use std::path::PathBuf;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/"
    ))
    .join(rel)
}

fn load(rel: &str) -> Table {
    let p = data(rel);
    read_table(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The translational coordinates of both models; every other column is rotational.
fn is_translation(name: &str) -> bool {
    matches!(name, "pelvis_tx" | "pelvis_ty" | "pelvis_tz")
}

fn columns(t: &Table) -> Vec<Vec<f64>> {
    (0..t.n_columns()).map(|c| t.column_at(c)).collect()
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (s / n.max(1) as f64).sqrt()
}

/// OpenSim's ID coordinate processing reproduced on the gait2392 trial, at the 73 times the
/// tool reported. Measured: q within 5e-10 rad (m), u and u̇ within 1e-9 of each column's RMS,
/// which is the CSV's 10 significant digits; asserted with a factor of 4 margin. Both sides run
/// the same arithmetic: the GCVSPL port follows the Fortran operation by operation, and the
/// padding, resampling grid (accumulated steps of the smallest time step) and filter follow
/// OpenSim's `Storage`.
#[test]
fn opensim_id_pipeline_reproduces_the_id_tool_kinematics() {
    let ik = load("gait2392_walking/subject01_walk1_ik.mot");
    let reference = load("gait2392_walking/id_kinematics_opensim46.csv");
    let in_degrees = ik.in_degrees.unwrap_or(false);
    let scale: Vec<f64> = ik
        .column_labels
        .iter()
        .map(|c| {
            if in_degrees && !is_translation(c) {
                std::f64::consts::PI / 180.0
            } else {
                1.0
            }
        })
        .collect();
    let kin = id_tool_kinematics(&ik.time, &columns(&ik), &scale, Some(6.0)).unwrap();
    let times = &reference.time;
    assert_eq!(times.len(), 73);
    // The tool's output times are the processed storage's times in [0.4, 1.6] s.
    let own_times = kin.output_times(0.4, 1.6);
    assert_eq!(own_times.len(), times.len());
    for (a, b) in own_times.iter().zip(times) {
        assert!((a - b).abs() < 1e-7, "output time {a} vs {b}");
    }
    println!("coordinate           max|dq|      max|du|/rms(u)  max|dudot|/rms(udot)");
    let mut worst = [0.0f64; 3];
    for (j, name) in ik.column_labels.iter().enumerate() {
        let col = |prefix: &str| {
            reference
                .column(&format!("{prefix}_{name}"))
                .unwrap_or_else(|| panic!("reference lacks {prefix}_{name}"))
        };
        let (q, u, udot) = (col("q"), col("u"), col("udot"));
        let mut e = [0.0f64; 3];
        for (i, &t) in times.iter().enumerate() {
            e[0] = e[0].max((kin.q(j, t) - q[i]).abs());
            e[1] = e[1].max((kin.u(j, t) - u[i]).abs());
            e[2] = e[2].max((kin.udot(j, t) - udot[i]).abs());
        }
        let su = rms(u.iter().copied()).max(1e-12);
        let sa = rms(udot.iter().copied()).max(1e-12);
        let rel = [e[0], e[1] / su, e[2] / sa];
        println!(
            "{name:20} {:.3e}    {:.3e}       {:.3e}",
            rel[0], rel[1], rel[2]
        );
        for k in 0..3 {
            worst[k] = worst[k].max(rel[k]);
        }
    }
    println!(
        "worst: q {:.3e}, u {:.3e} rel, udot {:.3e} rel",
        worst[0], worst[1], worst[2]
    );
    assert!(worst[0] < 2e-9, "q: {:e}", worst[0]);
    assert!(worst[1] < 4e-9, "u: {:e}", worst[1]);
    assert!(worst[2] < 4e-9, "udot: {:e}", worst[2]);
}

/// Samples of odd reflection added by Challis's `paddon` (records longer than 20 samples).
const PADDON: usize = 20;

/// Per-coordinate RMS over a grid, in the file's units (degrees or metres).
struct Rms {
    q: f64,
    qdot: f64,
    qddot: f64,
    qdot_scale: f64,
    qddot_scale: f64,
}

/// Our targets for the 2022 paper from its IK, against the authors' splined targets.
///
/// How they were made, as far as the data tell: the authors' code (`processIKoutput` in
/// `nicos1993/SprintingSimulations`) pads with `paddon` (J. H. Challis 1997: 20 samples of odd
/// reflection), runs `butter(2, 20 Hz)` with MATLAB `filtfilt` (4th order overall, −6 dB at
/// 20 Hz), removes the padding and evaluates MATLAB's not-a-knot cubic `spline` and its analytic
/// derivatives on the Radau grid. Of the variants tried (raw vs filtered, filter orders 1–4,
/// cut-offs 10–30 Hz, padding kinds and lengths, ROI vs whole trial, least-squares B-splines
/// with 4–80 uniform pieces of degree 2–5, shifted or flipped Radau points), that pipeline on
/// the ROI file is closest: median position RMS 0.017° (100 intervals) and
/// 0.010° (150), against 0.21° for a spline through the unfiltered IK. It is not exact: the
/// authors' 100- and 150-interval files themselves differ by up to 0.13° at common times, so
/// their fit depended on the mesh in a way their files do not record.
///
/// The files hold positions only, and those positions are rough on the grid scale (no cubic
/// with knots at the 4 ms IK samples fits them better than 0.04–0.06°; interpolating them
/// point to point gives accelerations dominated by that roughness). The reference velocities
/// and accelerations are therefore the analytic derivatives of the least-squares cubic with
/// knots at the IK sample times through their 301 or 451 distinct positions: their curve at
/// the data's resolution.
///
/// Measured (RMS over the grid, per coordinate; 100 / 150 intervals): positions 0.006–0.092° /
/// 0.002–0.085° (median 0.018° / 0.011°; translations ≤ 0.02 mm), velocities 0.2–6.4 % /
/// 0.1–6.1 % of the coordinate's RMS velocity, accelerations 2–16 % / 1–13 % of its RMS
/// acceleration; `subtalar_angle_l` is the worst in all three. Asserted per coordinate with a
/// margin: position ≤ 0.12° (0.05 mm), velocity ≤ 8 %, acceleration ≤ 20 %.
#[test]
fn bspline_targets_match_the_authors_splined_kinematics() {
    let ik = load("haralabidis2022_sprint/study2_p02_s_01_lowIK_modROI.mot");
    let fs = 1.0 / signal::uniform_step(&ik.time).unwrap();
    assert!((fs - 250.0).abs() < 1e-3, "sampling rate {fs}");
    let sos = Butterworth::papers_kinematics_filter(fs).sos().unwrap();
    let n = ik.time.len();
    let ours: Vec<BSpline> = columns(&ik)
        .iter()
        .map(|c| {
            // Challis's `paddon` (20 samples, odd reflection), MATLAB `filtfilt`, `paddoff`.
            let padded = signal::odd_extension(c, PADDON).unwrap();
            let f = signal::filtfilt_sos(&sos, &padded, Padding::Matlab).unwrap();
            BSpline::interpolate(&ik.time, &f[PADDON..PADDON + n], 3).unwrap()
        })
        .collect();
    for mesh in [100, 150] {
        let theirs = load(&format!(
            "haralabidis2022_sprint/twoSteps_IK_BSplines_{mesh}_meshInts_study2_p02_s_01_lowIK_modROI.mot"
        ));
        assert_eq!(theirs.column_labels, ik.column_labels);
        assert_eq!(theirs.time.len(), 4 * mesh + 1);
        // Distinct grid times (mesh points appear twice, closing and opening an interval).
        let mut keep = vec![0usize];
        for r in 1..theirs.time.len() {
            if theirs.time[r] > theirs.time[*keep.last().unwrap()] {
                keep.push(r);
            }
        }
        let grid: Vec<f64> = keep.iter().map(|&r| theirs.time[r]).collect();
        // Cubic with knots at the IK sample times: their curve at the data's resolution.
        let mut knots = vec![ik.time[0]; 4];
        knots.extend_from_slice(&ik.time[1..n - 1]);
        knots.extend([ik.time[n - 1]; 4]);
        println!(
            "\n{mesh} mesh intervals ({} distinct times): RMS differences",
            grid.len()
        );
        println!("coordinate          q [deg|m]    qdot [/s]   (rel)     qddot [/s²]  (rel)");
        let mut q_rms = Vec::new();
        for (j, name) in ik.column_labels.iter().enumerate() {
            let their_q: Vec<f64> = keep.iter().map(|&r| theirs.data[r][j]).collect();
            let their_spline =
                BSpline::least_squares(&grid, &their_q, None, 3, knots.clone(), 0.0).unwrap();
            let [tq, tv, ta] = their_spline.evaluate_with_derivatives(&grid);
            let [q, v, a] = ours[j].evaluate_with_derivatives(&grid);
            let diff = |x: &[f64], y: &[f64]| rms(x.iter().zip(y).map(|(a, b)| a - b));
            let r = Rms {
                q: diff(&q, &tq),
                qdot: diff(&v, &tv),
                qddot: diff(&a, &ta),
                qdot_scale: rms(tv.iter().copied()).max(1e-9),
                qddot_scale: rms(ta.iter().copied()).max(1e-9),
            };
            println!(
                "{name:18} {:10.5}  {:10.4} ({:5.3})  {:10.2}  ({:5.3})",
                r.q,
                r.qdot,
                r.qdot / r.qdot_scale,
                r.qddot,
                r.qddot / r.qddot_scale
            );
            let q_tol = if is_translation(name) { 5e-5 } else { 0.12 };
            assert!(r.q <= q_tol, "{mesh}: {name} position RMS {}", r.q);
            assert!(
                r.qdot <= 0.08 * r.qdot_scale,
                "{mesh}: {name} velocity RMS {} of {}",
                r.qdot,
                r.qdot_scale
            );
            assert!(
                r.qddot <= 0.20 * r.qddot_scale,
                "{mesh}: {name} acceleration RMS {} of {}",
                r.qddot,
                r.qddot_scale
            );
            if !is_translation(name) {
                q_rms.push(r.q);
            }
        }
        q_rms.sort_by(f64::total_cmp);
        println!(
            "median rotational position RMS: {:.4} deg",
            q_rms[q_rms.len() / 2]
        );
    }
}
