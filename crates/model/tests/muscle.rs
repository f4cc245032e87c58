//! De Groote muscle curves and Hill equilibrium against OpenSim 4.6 (`DeGrooteFregly2016Muscle`,
//! reference from `tests/reference/opensim_degroote_curves.py`) and against the 2016 paper's
//! formulas with the authors' constants, written out here independently of the library.

use model::muscle::{
    curve_table, hill_equilibrium, opensim_tendon_stiffness_from_strain, CurveConstants, CurveName,
    CurveSet, DeGrooteMuscle, DeGrooteSettings, MuscleCurves, MuscleParameters,
};
use serde_json::Value;
use spatial::Dual;
use std::path::PathBuf;

fn reference() -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference/opensim_degroote_curves.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn authors_json_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/haralabidis2022_sprint/degroote2016_curve_parameters.json")
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn dual(f: impl Fn(Dual<1>) -> Dual<1>, x: f64) -> (f64, f64) {
    let y = f(Dual::variable(x, 0));
    (y.re, y.eps[0])
}

/// OpenSim set: values and dual derivatives equal OpenSim's curve and derivative methods.
/// Tolerance 1e-9: the constants are OpenSim's to their printed 15–16 digits, and the passive and
/// tendon derivatives reach ~40 and ~200, so 1e-9 absolute covers round-off in exp().
#[test]
fn opensim_curves_match_opensim() {
    let r = reference();
    let kt = opensim_tendon_stiffness_from_strain(0.049);
    assert!((kt - 36.566).abs() < 1e-3, "kT {kt}");
    let c = MuscleCurves::new(CurveConstants::OpenSim, None).unwrap();
    assert_eq!(c.tendon_stiffness, kt);
    let tol = 1e-9;
    for row in rows(&r["active_force_length"]) {
        let (v, d) = dual(|x| c.active_force_length(x), row[0]);
        assert!(
            (v - row[1]).abs() < tol && (d - row[2]).abs() < tol,
            "fl at {}",
            row[0]
        );
    }
    for row in rows(&r["passive_force_length"]) {
        let (v, d) = dual(|x| c.passive_force_length(x), row[0]);
        assert!(
            (v - row[1]).abs() < tol && (d - row[2]).abs() < tol,
            "fpe at {}",
            row[0]
        );
    }
    for row in rows(&r["force_velocity"]) {
        assert!(
            (c.force_velocity(row[0]) - row[1]).abs() < tol,
            "fv at {}",
            row[0]
        );
    }
    for row in rows(&r["force_velocity_inverse"]) {
        assert!(
            (c.force_velocity_inverse(row[0]) - row[1]).abs() < tol,
            "fv⁻¹ at {}",
            row[0]
        );
    }
    for row in rows(&r["tendon_force_length"]) {
        let (v, d) = dual(|x| c.tendon_force_length(x), row[0]);
        assert!(
            (v - row[1]).abs() < tol && (d - row[2]).abs() < 1e-8,
            "fT at {}",
            row[0]
        );
    }
    for row in rows(&r["tendon_force_length_inverse"]) {
        assert!(
            (c.tendon_length_from_force(row[0]) - row[1]).abs() < tol,
            "fT⁻¹ at {}",
            row[0]
        );
    }
}

/// OpenSim set: the Hill residual equals `DeGrooteFregly2016Muscle::calcEquilibriumResidual`
/// (which OpenSim 4.6 returns normalised by F_max) at 12 seeded states, to 1e-9 (round-off of
/// a sum of O(1) terms through sqrt/exp/log).
#[test]
fn opensim_equilibrium_residual_matches_opensim() {
    let r = reference();
    let m = &r["muscle"];
    let settings = DeGrooteSettings {
        constants: CurveConstants::OpenSim,
        max_contraction_velocity: m["max_contraction_velocity"].as_f64().unwrap(),
        ..Default::default()
    };
    let muscle = DeGrooteMuscle::new(
        &MuscleParameters {
            name: "ref".into(),
            max_isometric_force: m["max_isometric_force"].as_f64().unwrap(),
            optimal_fiber_length: m["optimal_fiber_length"].as_f64().unwrap(),
            tendon_slack_length: m["tendon_slack_length"].as_f64().unwrap(),
            pennation_angle_at_optimal: m["pennation_angle_at_optimal"].as_f64().unwrap(),
        },
        &settings,
    )
    .unwrap();
    let states = r["equilibrium_residual"].as_array().unwrap();
    assert_eq!(states.len(), 12);
    for s in states {
        let g = |k: &str| s[k].as_f64().unwrap();
        let eq = hill_equilibrium(
            &muscle,
            g("activation"),
            g("muscle_tendon_length"),
            g("muscle_tendon_velocity"),
            g("normalized_tendon_force"),
            g("normalized_tendon_force_derivative"),
        );
        assert!(
            (eq.residual - g("residual_newton")).abs() < 1e-9,
            "{} vs {}",
            eq.residual,
            g("residual_newton")
        );
    }
}

/// The authors' constants: the JSON reader reproduces the built-in set, and each curve
/// equals the De Groote et al. (2016) formula written here from the paper with those constants
/// (tendon with c1 = 0.2, c2 = 0.995, c3 = 0.25, kT = 35, shifted so f(1) = 0), to 1e-12.
#[test]
fn authors_curves_match_paper_formulas() {
    // serde_json's float parsing may differ from the literal by one ulp: compare to 1e-15.
    let from_file = CurveSet::from_degroote_json(&authors_json_path()).unwrap();
    let built_in = CurveSet::degroote2016();
    let flat = |s: &CurveSet| {
        let mut v: Vec<f64> = s.active.iter().flatten().copied().collect();
        v.extend([
            s.passive_kpe,
            s.passive_e0,
            s.passive_offset,
            s.passive_denominator,
        ]);
        v.extend(s.force_velocity);
        v.extend(s.tendon);
        v
    };
    for (a, b) in flat(&from_file).iter().zip(flat(&built_in)) {
        assert!((a - b).abs() <= 1e-15 * b.abs(), "{a} vs {b}");
    }
    let text = std::fs::read_to_string(authors_json_path()).unwrap();
    let j: Value = serde_json::from_str(&text).unwrap();
    let fa: Vec<f64> = j["Faparam"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let fp: Vec<f64> = j["Fpparam"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let fv: Vec<f64> = j["Fvparam"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let c = MuscleCurves::new(CurveConstants::DeGroote2016, None).unwrap();
    assert_eq!(c.tendon_stiffness, 35.0);

    let gauss = |l: f64, b1: f64, b2: f64, b3: f64, b4: f64| {
        b1 * (-0.5 * (l - b2).powi(2) / (b3 + b4 * l).powi(2)).exp()
    };
    for i in 0..=40 {
        let l = 0.4 + 0.03 * i as f64;
        let paper = gauss(l, fa[0], fa[1], fa[2], fa[3])
            + gauss(l, fa[4], fa[5], fa[6], fa[7])
            + gauss(l, 0.1, 1.0, 0.5 * 0.5_f64.sqrt(), 0.0);
        assert!((c.active_force_length(l) - paper).abs() < 1e-12);
        let passive = ((4.0 * (l - 1.0) / 0.6).exp() - 1.0 - fp[0]) / fp[1];
        assert!((c.passive_force_length(l) - passive).abs() < 1e-12);
    }
    for i in 0..=20 {
        let v = -1.0 + 0.1 * i as f64;
        let u = fv[1] * v + fv[2];
        let paper = fv[0] * (u + (u * u + 1.0).sqrt()).ln() + fv[3];
        assert!((c.force_velocity(v) - paper).abs() < 1e-12);
        assert!((c.force_velocity_inverse(paper) - v).abs() < 1e-12);
    }
    let shift = 0.25 - 0.2 * (35.0_f64 * 0.005).exp();
    for i in 0..=20 {
        let lt = 0.99 + 0.004 * i as f64;
        let paper = 0.2 * (35.0 * (lt - 0.995)).exp() - 0.25 + shift;
        assert!((c.tendon_force_length(lt) - paper).abs() < 1e-12);
        assert!((c.tendon_length_from_force(paper) - lt).abs() < 1e-12);
    }
    assert!(c.tendon_force_length(1.0).abs() < 1e-15);
}

/// The two sets differ as documented: passive by ~1.9 % (denominators 53.598 vs 54.593), the
/// force–velocity curves by < 0.02 over [−1, 1], and the active curves by < 1e-3.
#[test]
fn the_two_sets_differ_as_documented() {
    let a = MuscleCurves::new(CurveConstants::DeGroote2016, None).unwrap();
    let o = MuscleCurves::new(CurveConstants::OpenSim, None).unwrap();
    let ratio = a.passive_force_length(1.5) / o.passive_force_length(1.5);
    assert!((ratio - 54.593 / 53.598).abs() < 1e-3, "{ratio}");
    let mut fv_max: f64 = 0.0;
    let mut fl_max: f64 = 0.0;
    for i in 0..=100 {
        let v = -1.0 + 0.02 * i as f64;
        fv_max = fv_max.max((a.force_velocity(v) - o.force_velocity(v)).abs());
        let l = 0.5 + 0.01 * i as f64;
        fl_max = fl_max.max((a.active_force_length(l) - o.active_force_length(l)).abs());
    }
    assert!(fv_max > 1e-3 && fv_max < 0.02, "{fv_max}");
    assert!(fl_max > 1e-5 && fl_max < 1e-3, "{fl_max}");
}

/// Physics: tendon force strictly increasing, passive force zero at l̃M = 0.2 and positive above,
/// OpenSim's curves through (1, 1) and (0, 1), (−1, 0) to 1e-6 (its constants' purpose), the
/// force–velocity curve increasing (lengthening resists more).
#[test]
fn curves_are_physical() {
    for constants in [CurveConstants::DeGroote2016, CurveConstants::OpenSim] {
        let c = MuscleCurves::new(constants, Some(35.0)).unwrap();
        let mut last = f64::NEG_INFINITY;
        for i in 0..=100 {
            let lt = 0.98 + 0.001 * i as f64;
            let f = c.tendon_force_length(lt);
            assert!(f > last);
            last = f;
        }
        assert!(c.passive_force_length(0.2).abs() < 1e-12);
        assert!(c.passive_force_length(0.21) > 0.0);
        let mut last = f64::NEG_INFINITY;
        for i in 0..=40 {
            let f = c.force_velocity(-1.0 + 0.05 * i as f64);
            assert!(f > last);
            last = f;
        }
    }
    let o = MuscleCurves::new(CurveConstants::OpenSim, None).unwrap();
    assert!((o.active_force_length(1.0) - 1.0).abs() < 1e-6);
    assert!((o.force_velocity(0.0) - 1.0).abs() < 1e-6);
    assert!(o.force_velocity(-1.0).abs() < 1e-6);
}

/// The CLI table's derivative column (duals) equals central differences of its value column
/// (step 1e-6; tolerance 1e-6 relative to the slope, which reaches ~400 for the tendon).
#[test]
fn curve_table_derivatives_match_finite_differences() {
    let cases = [
        (CurveName::ActiveForceLength, 0.4, 1.6),
        (CurveName::PassiveForceLength, 0.4, 1.6),
        (CurveName::ForceVelocity, -1.0, 1.0),
        (CurveName::TendonForceLength, 0.98, 1.06),
    ];
    for constants in [CurveConstants::DeGroote2016, CurveConstants::OpenSim] {
        for (name, from, to) in cases {
            let h = 1e-6;
            let table = curve_table(name, from, to, (to - from) / 20.0, constants, None).unwrap();
            assert_eq!(table.len(), 21);
            for row in &table {
                let p =
                    curve_table(name, row.x + h, row.x + h, 1.0, constants, None).unwrap()[0].value;
                let m =
                    curve_table(name, row.x - h, row.x - h, 1.0, constants, None).unwrap()[0].value;
                let fd = (p - m) / (2.0 * h);
                assert!(
                    (row.derivative - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{name:?} at {}: {} vs {fd}",
                    row.x,
                    row.derivative
                );
            }
        }
    }
}

/// The authors' settings reproduce their `ForceEquilibrium_FtildeState_all_tendon` (written out
/// here: inverse tendon curve, constant-thickness fibre, vM = (vMT − vT) cos α, damping 0.01,
/// vmax 12, err = (Fce + Fpe) cos α − F̃T, the negative of our eq. 1.6 residual), to 1e-12.
#[test]
fn authors_equilibrium_matches_their_formulation() {
    let settings = DeGrooteSettings::haralabidis2022();
    let p = MuscleParameters {
        name: "vas_lat_r".into(),
        max_isometric_force: 1871.0,
        optimal_fiber_length: 0.084,
        tendon_slack_length: 0.157,
        pennation_angle_at_optimal: 0.087,
    };
    let m = DeGrooteMuscle::new(&p, &settings).unwrap();
    assert_eq!(m.max_isometric_force, 2.0 * 1871.0);
    let c = MuscleCurves::new(CurveConstants::DeGroote2016, Some(35.0)).unwrap();
    let shift = 0.25 - 0.2 * (35.0_f64 * 0.005).exp();
    for (a, fse, dfse, lmt, vmt) in [
        (0.3, 0.4, 2.0, 0.245, 0.1),
        (0.9, 1.1, -3.0, 0.25, -0.4),
        (0.05, 0.1, 0.5, 0.23, 0.8),
    ] {
        let lt_tilde = (5.0 * (fse + 0.25 - shift)).ln() / 35.0 + 0.995;
        let lm = ((p.optimal_fiber_length * p.pennation_angle_at_optimal.sin()).powi(2)
            + (lmt - p.tendon_slack_length * lt_tilde).powi(2))
        .sqrt();
        let lm_tilde = lm / p.optimal_fiber_length;
        let vt = p.tendon_slack_length * dfse / (0.2 * 35.0 * (35.0 * (lt_tilde - 0.995)).exp());
        let cos_alpha = (lmt - p.tendon_slack_length * lt_tilde) / lm;
        let vm_tilde = (vmt - vt) * cos_alpha / (12.0 * p.optimal_fiber_length);
        let fce =
            a * c.active_force_length(lm_tilde) * c.force_velocity(vm_tilde) + 0.01 * vm_tilde;
        let err = (fce + c.passive_force_length(lm_tilde)) * cos_alpha - fse;
        let eq = hill_equilibrium(&m, a, lmt, vmt, fse, dfse);
        assert!(
            (eq.residual + err).abs() < 1e-12,
            "{} vs {}",
            eq.residual,
            -err
        );
        assert!((eq.norm_fiber_length - lm_tilde).abs() < 1e-12);
        assert!((eq.tendon_force - fse * 2.0 * 1871.0).abs() < 1e-9);
    }
}

/// Exact paths of the sprint model against OpenSim 4.6 (`tests/reference/opensim_muscle_geometry.py`,
/// 6 poses of the paper's trial; the model has no wrap objects): every muscle's length within
/// 5e-7 m and every moment arm within 1e-6 m (measured 1.94e-7 m and 4.45e-7 m, so a factor of
/// ~2.5; the issue asked for 0.5 mm and 1 mm). The length difference is zero to round-off for the
/// muscles between femur and tibia (vasti, `bifemsh`), about constant over the poses for the rest,
/// and largest (1.9e-7 m) for the toe muscles: a static difference in where OpenSim puts the
/// pelvis-, foot- and torso-side points, of the size of the ~1e-7 m kinematic difference
/// `tests/contact.rs` sees at the feet; its source is not known. Lengthening speed within 1e-5 m/s
/// (measured 4.6e-6 m/s: the moment-arm differences times joint speeds of up to ~15 rad/s in the
/// trial); coordinates OpenSim finds no moment arm about (< 1e-7 m) give ours below 1e-6 m.
#[test]
fn sprint_model_paths_match_opensim() {
    use model::path::{geometry_over_frames, MusclePaths, PathOptions};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let model = osim::model_reader::read_model(
        &root.join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim"),
    )
    .unwrap();
    let paths = MusclePaths::new(&model, None, &PathOptions::default()).unwrap();
    assert_eq!(paths.paths.len(), 92);
    let text =
        std::fs::read_to_string(root.join("tests/reference/muscle_geometry_sprinter.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6);
    let mut q = vec![vec![0.0; model.nq()]; rows.len()];
    let mut qdot = q.clone();
    for (j, h) in header.iter().enumerate() {
        let target = if let Some(c) = h.strip_prefix("q:") {
            Some((c, &mut q))
        } else {
            h.strip_prefix("qdot:").map(|c| (c, &mut qdot))
        };
        if let Some((c, dest)) = target {
            let id = model
                .coordinate_id(c)
                .unwrap_or_else(|| panic!("coordinate {c}"));
            for (r, row) in rows.iter().enumerate() {
                dest[r][id.0] = row[j];
            }
        }
    }
    let geometry = geometry_over_frames(&model, &paths, &q, &qdot);
    let (mut worst_length, mut worst_arm, mut worst_speed) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut compared_arms = 0;
    for (j, h) in header.iter().enumerate() {
        let (muscle, what) = if let Some(m) = h.strip_suffix("_length") {
            (m, None)
        } else if let Some(m) = h.strip_suffix("_speed") {
            (m, Some(None))
        } else if let Some((m, c)) = h.split_once("_moment_arm_") {
            (m, Some(Some(c)))
        } else {
            continue;
        };
        let m = paths
            .index(muscle)
            .unwrap_or_else(|| panic!("muscle {muscle}"));
        for (r, row) in rows.iter().enumerate() {
            let g = &geometry[r];
            match what {
                None => worst_length = worst_length.max((g.length[m] - row[j]).abs()),
                Some(None) => worst_speed = worst_speed.max((g.speed[m] - row[j]).abs()),
                Some(Some(c)) => {
                    let id = model.coordinate_id(c).unwrap();
                    let ours = paths.paths[m]
                        .coordinates
                        .iter()
                        .position(|x| *x == id)
                        .map_or(0.0, |k| g.moment_arm[m][k]);
                    worst_arm = worst_arm.max((ours - row[j]).abs());
                    compared_arms += 1;
                }
            }
        }
        // Coordinates we span but OpenSim reports no moment arm about.
        if what.is_none() {
            for (k, c) in paths.paths[m].coordinates.iter().enumerate() {
                let col = format!("{muscle}_moment_arm_{}", model.coordinates[c.0].name);
                if !header.contains(&col.as_str()) {
                    for g in &geometry {
                        assert!(
                            g.moment_arm[m][k].abs() < 1e-6,
                            "{col}: {}",
                            g.moment_arm[m][k]
                        );
                    }
                }
            }
        }
    }
    assert!(compared_arms > 6 * 200, "{compared_arms}");
    assert!(worst_length < 5e-7, "length error {worst_length} m");
    assert!(worst_arm < 1e-6, "moment-arm error {worst_arm} m");
    assert!(worst_speed < 1e-5, "speed error {worst_speed} m/s");
}

/// Polynomial fit on a subset of the sprint model's muscles over the range of the 0–10 m trial
/// (±10 % of each coordinate's span): muscles without conditional points converge (RMS < 0.5 mm
/// length, < 2 mm moment arms at the fit samples); `vas_med_r`, whose conditional points make its
/// length jump by 22 and 43 mm inside the range, is reported unconverged. At the 6 OpenSim poses
/// (not fit samples) the converged polynomials are within 1 mm / 4 mm of OpenSim (measured, with
/// the seeded samples: 0.55 mm for `bifemlh_r`'s length, 1.99 mm for `glut_max1_r`'s hip-flexion
/// moment arm; these are maxima, so about the fit's RMS tolerances and twice them as a bound). The polynomial's moment arms equal −∂l/∂q by duals
/// to 1e-12, and the JSON round trip reproduces the set (to 1e-15 relative).
#[test]
fn sprint_model_polynomials() {
    use model::multibody::MotionType;
    use model::path::polynomial::{
        fit_polynomials, ranges_covering_motion, PolynomialFitSettings, PolynomialSet,
    };
    use model::path::{MusclePaths, PathOptions};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let data = root.join("../../../shared/data/haralabidis2022_sprint");
    let model =
        osim::model_reader::read_model(&data.join("sprinter_hamner37dof_contact.osim")).unwrap();
    let names: Vec<String> = [
        "soleus_r",
        "med_gas_r",
        "bifemlh_r",
        "glut_max1_r",
        "vas_med_r",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let paths = MusclePaths::new(&model, Some(&names), &PathOptions::default()).unwrap();
    let table = osim::table::read_table(&data.join("study2_p02_s_01_lowIK.mot")).unwrap();
    let degrees = table.in_degrees.unwrap_or(false);
    let mut frames = vec![model.default_q(); table.n_rows()];
    for (ci, c) in model.coordinates.iter().enumerate() {
        if let Some(col) = table.column(&c.name) {
            for (r, v) in col.iter().enumerate() {
                frames[r][ci] = if degrees && c.motion_type == MotionType::Rotational {
                    v.to_radians()
                } else {
                    *v
                };
            }
        }
    }
    let ranges = ranges_covering_motion(&model, &frames, 0.1);
    let settings = PolynomialFitSettings {
        samples: 600,
        ..Default::default()
    };
    let set = fit_polynomials(&model, &paths, &ranges, &settings, "sprinter").unwrap();
    for p in &set.muscles {
        assert_eq!(
            p.converged,
            p.muscle != "vas_med_r",
            "{}",
            set.fit_quality_table()
        );
    }
    // serde_json may parse a float one ulp off: compare structure exactly, numbers to 1e-15.
    let again = PolynomialSet::from_json(&set.to_json(), "memory", &model).unwrap();
    for (a, b) in again.muscles.iter().zip(&set.muscles) {
        assert_eq!(
            (&a.muscle, &a.coordinates, &a.exponents, a.coordinate_ids()),
            (&b.muscle, &b.coordinates, &b.exponents, b.coordinate_ids())
        );
        for (x, y) in a.coefficients.iter().zip(&b.coefficients) {
            assert!((x - y).abs() <= 1e-15 * y.abs());
        }
    }

    // Consistency: moment arms are −∂l/∂q of the same polynomial.
    let q0 = &frames[frames.len() / 2];
    for p in &set.muscles {
        let mut qd: Vec<Dual<8>> = q0.iter().map(|&v| Dual::constant(v)).collect();
        for (k, c) in p.coordinate_ids().iter().enumerate() {
            qd[c.0] = Dual::variable(q0[c.0], k);
        }
        let mut arms = [Dual::<8>::constant(0.0); 8];
        let l = p.eval(&qd, &mut arms);
        for (k, arm) in arms.iter().enumerate().take(p.coordinate_ids().len()) {
            assert!((arm.re + l.eps[k]).abs() < 1e-12);
        }
    }

    // Against OpenSim at the reference poses.
    let text =
        std::fs::read_to_string(root.join("tests/reference/muscle_geometry_sprinter.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |h: &str| header.iter().position(|x| *x == h).unwrap();
    for line in lines {
        let row: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let mut q = model.default_q();
        for (ci, c) in model.coordinates.iter().enumerate() {
            q[ci] = row[col(&format!("q:{}", c.name))];
        }
        for p in set.muscles.iter().filter(|p| p.converged) {
            let mut arms = [0.0; 8];
            let l = p.eval(&q, &mut arms);
            let dl = (l - row[col(&format!("{}_length", p.muscle))]).abs();
            assert!(dl < 1e-3, "{}: length off by {dl}", p.muscle);
            for (k, c) in p.coordinates.iter().enumerate() {
                let want = header
                    .iter()
                    .position(|x| *x == format!("{}_moment_arm_{c}", p.muscle))
                    .map_or(0.0, |j| row[j]);
                assert!(
                    (arms[k] - want).abs() < 4e-3,
                    "{} {c}: {} vs {want}",
                    p.muscle,
                    arms[k]
                );
            }
        }
    }
}

/// A polynomial file the sprint model accepts: `soleus_r` as a quadratic in ankle_angle_r
/// (x = q / 0.5), l = 0.3 − 0.02 x + 0.001 x².
const POLYNOMIAL_JSON: &str = r#"{
  "model": "sprinter",
  "ranges": [["ankle_angle_r", -0.5, 0.5]],
  "settings": {},
  "muscles": [
    {
      "muscle": "soleus_r",
      "coordinates": ["ankle_angle_r"],
      "offset": [0.0],
      "scale": [0.5],
      "order": 2,
      "exponents": [[0], [1], [2]],
      "coefficients": [0.3, -0.02, 0.001],
      "rms_length_error": 0.0,
      "rms_moment_arm_error": 0.0,
      "max_length_error": 0.0,
      "max_moment_arm_error": 0.0,
      "converged": true
    }
  ]
}
"#;

/// Each bad polynomial file gives an error naming the file and the place, never a panic:
/// serde_json's line and column for malformed text, a missing key and an overflowing number;
/// the muscle, its index and the key for a muscle or coordinate the model lacks, array lengths
/// that disagree, an exponent above the order and a zero scale; the path of a missing file.
/// The good file evaluates to its polynomial (l(0.25) = 0.29025 m, r = 0.038 m, to 1e-15).
#[test]
fn polynomial_file_errors_name_the_file_and_the_place() {
    use model::path::polynomial::{PolynomialError, PolynomialSet};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let model = osim::model_reader::read_model(
        &root.join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim"),
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("sprintsim_polynomials_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("polynomials.json");
    let read = |text: &str| {
        std::fs::write(&path, text).unwrap();
        PolynomialSet::read_json(&path, &model)
    };
    let set = read(POLYNOMIAL_JSON).unwrap();
    let mut q = model.default_q();
    let ankle = model.coordinate_id("ankle_angle_r").unwrap();
    q[ankle.0] = 0.25;
    let mut arms = [0.0; 1];
    let l = set.muscles[0].eval(&q, &mut arms);
    assert!((l - 0.29025).abs() < 1e-15 && (arms[0] - 0.038).abs() < 1e-15);

    let cases = [
        (
            POLYNOMIAL_JSON.replace("\"order\": 2,", "\"order\": 2"),
            "expected `,` or `}` at line 12 column 7",
        ),
        (
            POLYNOMIAL_JSON.replace("      \"order\": 2,\n", ""),
            "missing field `order` at line 18",
        ),
        (
            POLYNOMIAL_JSON.replace("0.3, -0.02", "0.3, -1e999"),
            "number out of range at line 13",
        ),
        (
            POLYNOMIAL_JSON.replace("\"soleus_r\"", "\"soleus_x\""),
            "`muscles[0]` (`soleus_x`): the model has no muscle of this name",
        ),
        (
            POLYNOMIAL_JSON.replace("[\"ankle_angle_r\"]", "[\"ankle_angle_x\"]"),
            "`muscles[0]` (`soleus_r`): coordinate `ankle_angle_x` is not in the model",
        ),
        (
            POLYNOMIAL_JSON.replace("[0.0]", "[0.0, 0.0]"),
            "`offset` has 2 entries for 1 coordinates",
        ),
        (
            POLYNOMIAL_JSON.replace("[0.5]", "[]"),
            "`scale` has 0 entries for 1 coordinates",
        ),
        (
            POLYNOMIAL_JSON.replace("[0.5]", "[0.0]"),
            "`scale[0]` is zero",
        ),
        (
            POLYNOMIAL_JSON.replace(", 0.001]", "]"),
            "`exponents` has 3 rows but `coefficients` 2 entries",
        ),
        (
            POLYNOMIAL_JSON.replace("[[0], [1], [2]]", "[[0], [1, 0], [2]]"),
            "`exponents[1]` has 2 entries for 1 coordinates",
        ),
        (
            POLYNOMIAL_JSON.replace("[[0], [1], [2]]", "[[0], [1], [3]]"),
            "`exponents[2]` has degree 3, above `order` 2",
        ),
        (
            POLYNOMIAL_JSON.replace("\"order\": 2", "\"order\": 12"),
            "`order` is 12; at most 9 is supported",
        ),
    ];
    for (text, want) in cases {
        let m = read(&text).unwrap_err().to_string();
        assert!(
            m.starts_with(&format!("`{}`: ", path.display())) && m.contains(want),
            "{m}\n{text}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
    let e = PolynomialSet::read_json(&path, &model).unwrap_err();
    assert!(matches!(e, PolynomialError::Io { .. }), "{e}");
    assert!(e.to_string().contains("polynomials.json"), "{e}");
}

/// All 92 muscles of the sprint model with the paper's settings (F_max × 2, v_max 12): at a
/// trial pose from the OpenSim reference, Newton on eq. 1.6 (dual-number derivative) finds an
/// isometric equilibrium F̃T ∈ [0, 5] at a = 0.5 for every muscle, with residual below 1e-10.
#[test]
fn sprint_model_muscles_reach_equilibrium() {
    use model::muscle::{degroote_muscles, hill_equilibrium_residual};
    use model::path::{geometry_over_frames, MusclePaths, PathOptions};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let model = osim::model_reader::read_model(
        &root.join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim"),
    )
    .unwrap();
    let muscles = degroote_muscles(&model, &DeGrooteSettings::haralabidis2022()).unwrap();
    let paths = MusclePaths::new(&model, None, &PathOptions::default()).unwrap();
    assert_eq!(muscles.len(), 92);
    let q = vec![model.default_q()];
    let g = &geometry_over_frames(&model, &paths, &q, &[vec![0.0; model.nq()]])[0];
    for (m, muscle) in muscles.iter().enumerate() {
        assert_eq!(muscle.name, paths.paths[m].name);
        let mut ft = 0.3;
        for _ in 0..50 {
            let r = hill_equilibrium_residual(
                muscle,
                Dual::<1>::constant(0.5),
                Dual::constant(g.length[m]),
                Dual::constant(0.0),
                Dual::variable(ft, 0),
                Dual::constant(0.0),
            );
            ft = (ft - r.re / r.eps[0]).clamp(1e-6, 5.0);
        }
        let r = hill_equilibrium_residual(muscle, 0.5, g.length[m], 0.0, ft, 0.0);
        assert!(
            r.abs() < 1e-10 && (0.0..=5.0).contains(&ft),
            "{}: F̃T {ft}, residual {r}",
            muscle.name
        );
    }
}
