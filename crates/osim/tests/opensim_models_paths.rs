//! Muscle–tendon lengths and moment arms of the five models distributed with OpenSim
//! (`../shared/data/opensim_models/`) against OpenSim 4.6, at the poses of
//! `tests/reference/opensim_models_paths.py`: seeded random poses inside the coordinate ranges
//! with coupled coordinates on their constraints, and poses 0.5e-5 and 2e-5 outside
//! conditional path points' ranges (active only through OpenSim's 1e-5 widening, and not).
//!
//! Two moment arms are compared. Ours, r_c = −∂l/∂q_c with every other coordinate held (exact
//! duals), against central differences of OpenSim's own `getLength` moving only q_c; and
//! OpenSim's `computeMomentArm`, which moves the coordinates along the coupler constraints
//! (`MomentArmSolver`'s coupling vector), against ours dotted with our coupling vector
//! ([`coupling_vector`], [`coupled_moment_arm`]). A vastus on the patella has r = 0 about
//! `knee_angle_r` with the others held, but OpenSim reports f′·r about it through the
//! patellofemoral coupler; `knee_angle_r_beta` is reported the same way in reverse.
//!
//! Left out of the comparison, and counted: (1) pose × muscle pairs where OpenSim 4.6's own
//! length is wrong. `PathWrapPoint::setLocation` updates the wrap point's local location but
//! leaves the ground position cached by `Point`, so on a path over two wrap objects that both
//! engage (`RajagopalLaiUhlrich2023`'s gastrocnemii, at flexed knees), the second pass wraps
//! from, and adds the straight segments of, tangent points of the first pass: its length is
//! then 2–8 mm from the length of the path it reports. The script records, per such pose and
//! muscle, the largest distance between a wrap point's cached and recomputed ground position;
//! wherever that is 0 the gastrocnemii match to round-off. (2) `computeMomentArm` where OpenSim
//! contradicts its own length: it applies the unit tension with the tangent points frozen on
//! the wrap body, which is −dl/dq only where the wrapped path is a shortest path, and
//! `WrapCylinder`'s helices are not (the cylinder test in `model/tests/wrap.rs` shows the same
//! on a purpose-built model). There, our −∂l/∂q is checked against OpenSim's length.

use model::multibody::{forward_kinematics_position, Data, Model, PathPoint};
use model::path::coupling::{coupled_moment_arm, coupling_vector};
use model::path::{
    geometry_over_frames, muscle_tendon_length, MusclePaths, PathOptions,
    CONDITIONAL_RANGE_TOLERANCE,
};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/opensim_models")
}

/// One muscle's columns in the reference: its length's, OpenSim's stale-cache distance (paths
/// with several wrap objects), and per crossed coordinate the columns of `computeMomentArm`
/// and of −∂l/∂q by central differences.
struct MuscleColumns {
    name: String,
    length: usize,
    stale: Option<usize>,
    coordinates: Vec<(String, usize, usize)>,
}

struct Reference {
    model: Model,
    muscles: Vec<MuscleColumns>,
    /// `kind` of each pose: 0 random, 1 a conditional point active only by the widening, 2 just
    /// inactive.
    kind: Vec<u8>,
    q: Vec<Vec<f64>>,
    rows: Vec<Vec<f64>>,
}

impl Reference {
    fn load(stem: &str) -> Self {
        let model = osim::model_reader::read_model(&data_dir().join(format!("{stem}.osim")))
            .unwrap_or_else(|e| panic!("{stem}: {e}"));
        let file = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(format!("tests/reference/opensim_models_paths/{stem}.csv"));
        let text = std::fs::read_to_string(&file).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        let mut q_columns = vec![usize::MAX; model.nq()];
        let mut muscles: Vec<MuscleColumns> = Vec::new();
        for (j, h) in header.iter().enumerate() {
            if let Some(c) = h.strip_prefix("q:") {
                let id = model
                    .coordinate_id(c)
                    .unwrap_or_else(|| panic!("{stem}: no coordinate {c}"));
                q_columns[id.0] = j;
            } else if let Some(m) = h.strip_suffix("_length") {
                muscles.push(MuscleColumns {
                    name: m.to_string(),
                    length: j,
                    stale: None,
                    coordinates: vec![],
                });
            } else if let Some(last) = muscles.last_mut() {
                if *h == format!("{}_opensim_stale", last.name) {
                    last.stale = Some(j);
                } else if let Some(c) = h.strip_prefix(&format!("{}_moment_arm_", last.name)) {
                    last.coordinates.push((c.to_string(), j, j + 1));
                }
            }
        }
        assert!(q_columns.iter().all(|&j| j != usize::MAX), "{stem}: q");
        let q = rows
            .iter()
            .map(|r| q_columns.iter().map(|&j| r[j]).collect())
            .collect();
        Self {
            model,
            muscles,
            kind: rows.iter().map(|r| r[1] as u8).collect(),
            q,
            rows,
        }
    }
}

/// Largest differences over all muscles and poses (m), and counts.
#[derive(Debug, Default)]
struct Errors {
    length: f64,
    /// Ours −∂l/∂q against OpenSim's length differenced, moving only that coordinate.
    moment_arm_fd: f64,
    /// Ours along the couplers against `computeMomentArm` on paths that do not wrap at that
    /// pose, divided by the tolerance's scale (see [`ma_scale`]).
    moment_arm: f64,
    /// The same on wrapped paths (not divided): OpenSim's frozen tangent points.
    moment_arm_wrapped: f64,
    /// On wrapped paths, |`computeMomentArm` − OpenSim's −dl/dq along the couplers|.
    opensim_frozen: f64,
    /// On wrapped paths, ours along the couplers against OpenSim's −dl/dq along the couplers.
    moment_arm_fd_along: f64,
    /// Largest |r| of ours about a spanned coordinate OpenSim's sweep never saw the muscle cross.
    uncrossed: f64,
    /// Pose × muscle pairs compared.
    compared: usize,
    /// Pose × muscle pairs whose path wraps.
    wrapped: usize,
    /// Pose × muscle × coordinate triples where `computeMomentArm` differs from −∂l/∂q with the
    /// others held by over 1e-6 m (the couplers at work).
    coupled: usize,
    /// Pose × muscle pairs where OpenSim's wrap points' ground cache was stale, by muscle.
    opensim_stale: Vec<(String, usize)>,
    /// Conditional path points active, inactive, and active only through the 1e-5 widening
    /// (pose × point).
    conditional: [usize; 3],
}

fn bump(list: &mut Vec<(String, usize)>, name: &str) {
    match list.iter_mut().find(|(n, _)| n == name) {
        Some((_, k)) => *k += 1,
        None => list.push((name.to_string(), 1)),
    }
}

/// Scale of the `computeMomentArm` tolerance: 1 + ‖C‖²∞ for the coupling vector C. OpenSim
/// solves for C with `projectU` (tolerance 1e-10) and divides by the projected speed of the
/// coordinate, which for a dependent coordinate whose f′ is small is f′²/(1 + f′²) ≈ 1/‖C‖²∞:
/// its answer about such a coordinate carries that amplified error (measured on `leg39`'s
/// `tib_tx_r` and the jumper's `pat_tx_l`, ‖C‖∞ ≈ 3e4 and 1e7, where right-side muscles get
/// 1e-6 m about a left-side coordinate they do not cross).
fn ma_scale(coupling: &[f64]) -> f64 {
    let c = coupling.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    1.0 + c * c
}

fn compare(stem: &str) -> Errors {
    let r = Reference::load(stem);
    let names: Vec<String> = r.muscles.iter().map(|m| m.name.clone()).collect();
    let paths = MusclePaths::new(&r.model, Some(&names), &PathOptions::default())
        .unwrap_or_else(|e| panic!("{stem}: {e}"));
    let qdot = vec![vec![0.0; r.model.nq()]; r.q.len()];
    let geometry = geometry_over_frames(&r.model, &paths, &r.q, &qdot);
    let mut e = Errors::default();
    let mut data = Data::<f64>::new(&r.model);
    for (k, row) in r.rows.iter().enumerate() {
        let q = &r.q[k];
        let g = &geometry[k];
        forward_kinematics_position(&r.model, &mut data, q);
        let couplings: Vec<Vec<f64>> = (0..r.model.nq())
            .map(|c| coupling_vector(&r.model, q, model::CoordId(c)).unwrap())
            .collect();
        for (m, (path, cols)) in paths.paths.iter().zip(&r.muscles).enumerate() {
            for p in &path.points {
                if let PathPoint::Conditional {
                    coordinate, range, ..
                } = p
                {
                    let v = q[coordinate.0];
                    let tol = CONDITIONAL_RANGE_TOLERANCE;
                    if v < range[0] - tol || v > range[1] + tol {
                        e.conditional[1] += 1;
                    } else {
                        e.conditional[0] += 1;
                        if r.kind[k] == 1 && (v < range[0] || v > range[1]) {
                            e.conditional[2] += 1;
                        }
                    }
                }
            }
            if cols.stale.is_some_and(|j| row[j] > 0.0) {
                bump(&mut e.opensim_stale, &path.name);
                continue;
            }
            e.compared += 1;
            e.length = e.length.max((g.length[m] - row[cols.length]).abs());
            let ours = |id: model::CoordId| {
                path.coordinates
                    .iter()
                    .position(|&p| p == id)
                    .map_or(0.0, |i| g.moment_arm[m][i])
            };
            let mut straight = path.clone();
            straight.wraps.clear();
            let wraps = g.length[m] > muscle_tendon_length(&straight, &data, q) + 1e-9;
            if wraps {
                e.wrapped += 1;
            }
            for (c, ma_col, fd_col) in &cols.coordinates {
                let id = r.model.coordinate_id(c).unwrap();
                e.moment_arm_fd = e.moment_arm_fd.max((ours(id) - row[*fd_col]).abs());
                let coupling = &couplings[id.0];
                let ma = row[*ma_col];
                if (ma - row[*fd_col]).abs() > 1e-6 {
                    e.coupled += 1;
                }
                let along = coupled_moment_arm(path, &g.moment_arm[m], coupling);
                if wraps {
                    // −dl/dq of OpenSim's own length along the couplers.
                    let fd_along: f64 = cols
                        .coordinates
                        .iter()
                        .map(|(n, _, f)| coupling[r.model.coordinate_id(n).unwrap().0] * row[*f])
                        .sum();
                    e.moment_arm_wrapped = e.moment_arm_wrapped.max((along - ma).abs());
                    e.opensim_frozen = e.opensim_frozen.max((fd_along - ma).abs());
                    e.moment_arm_fd_along = e.moment_arm_fd_along.max((along - fd_along).abs());
                } else {
                    e.moment_arm = e.moment_arm.max((along - ma).abs() / ma_scale(coupling));
                }
            }
            for (i, c) in path.coordinates.iter().enumerate() {
                let name = &r.model.coordinates[c.0].name;
                if !cols.coordinates.iter().any(|(n, _, _)| n == name) {
                    e.uncrossed = e.uncrossed.max(g.moment_arm[m][i].abs());
                }
            }
        }
    }
    println!("{stem}: {e:?}");
    e
}

/// Tolerances, a few times what was measured (see the report of each model in the test output):
/// lengths 1e-11 m (measured ≤ 5e-13 m: the same formulas in double precision, the CSV's 12
/// digits); −∂l/∂q against OpenSim's central differences 2e-9 m (h = 1e-6: truncation and
/// round-off of the differenced lengths, measured ≤ 4e-10 m); `computeMomentArm` 1e-10 m times
/// [`ma_scale`] (measured ≤ 5e-12 m where C is well conditioned); our moment arm about a
/// spanned coordinate OpenSim never saw the muscle cross below 1e-9 m (it stored those above).
/// On paths wrapped at a pose, ours along the couplers against OpenSim's −dl/dq along them
/// 2e-9 m (the differences' accuracy), and against `computeMomentArm` 3e-3 m: its frozen
/// tangent points on `WrapCylinder` helices depart from its own length's derivative by up to
/// 1.4 mm on Rajagopal's adductors and gluteus maximus (measured), so only a gross error fails.
#[test]
fn paths_match_opensim() {
    let mut report = Vec::new();
    for stem in [
        "RajagopalLaiUhlrich2023",
        "wrist",
        "SoccerKickingModel",
        "leg39",
        "DynamicJumperModel",
    ] {
        let e = compare(stem);
        assert!(e.length < 1e-11, "{stem}: length off by {} m", e.length);
        assert!(
            e.moment_arm_fd < 2e-9,
            "{stem}: −∂l/∂q off by {} m",
            e.moment_arm_fd
        );
        assert!(
            e.moment_arm < 1e-10,
            "{stem}: moment arm along the couplers off by {} m (scaled)",
            e.moment_arm
        );
        assert!(e.uncrossed < 1e-9, "{stem}: {e:?}");
        assert!(
            e.moment_arm_fd_along < 2e-9,
            "{stem}: along the couplers on wrapped paths off by {} m from OpenSim's −dl/dq",
            e.moment_arm_fd_along
        );
        assert!(
            e.moment_arm_wrapped < 3e-3,
            "{stem}: computeMomentArm on wrapped paths off by {} m",
            e.moment_arm_wrapped
        );
        report.push((stem, e));
    }
    let by = |stem: &str| &report.iter().find(|(s, _)| *s == stem).unwrap().1;
    // Wrapping is exercised: Rajagopal's paths wrap at some poses and not at others.
    let raj = by("RajagopalLaiUhlrich2023");
    assert!(raj.wrapped > 0 && raj.wrapped < raj.compared, "{raj:?}");
    // OpenSim's stale wrap points appear only on the two gastrocnemii (two wrap cylinders
    // each), and not at every pose: elsewhere they are compared.
    for (name, k) in &raj.opensim_stale {
        assert!(name == "gaslat_r" || name == "gasmed_r", "{raj:?}");
        assert!(*k < 10, "{raj:?}");
    }
    // The couplers matter (patellofemoral and knee couplers, the wrist's carpal couplers), and
    // conditional points switch, including through the widening alone.
    for stem in [
        "RajagopalLaiUhlrich2023",
        "wrist",
        "leg39",
        "DynamicJumperModel",
    ] {
        assert!(by(stem).coupled > 0, "{stem}: {:?}", by(stem));
    }
    for stem in ["wrist", "SoccerKickingModel", "leg39", "DynamicJumperModel"] {
        let c = by(stem).conditional;
        assert!(c.iter().all(|&k| k > 0), "{stem}: {c:?}");
    }
}

/// `model info` states, one line each, what follows from every element read but not
/// simulated: the five models' muscle types, HuntCrossleyForces and CoordinateLimitForces.
#[test]
fn model_info_states_what_is_not_simulated() {
    let info = |stem: &str| {
        let model = osim::model_reader::read_model(&data_dir().join(format!("{stem}.osim")))
            .unwrap_or_else(|e| panic!("{stem}: {e}"));
        let text = osim::model_reader::format_model_info(&model);
        let lines = osim::model_reader::not_simulated(&model);
        assert!(
            text.contains(&format!(
                "read but not simulated, and what follows ({}):",
                lines.len()
            )),
            "{text}"
        );
        for l in &lines {
            assert!(text.contains(l.as_str()), "{stem}: {l}");
        }
        lines
    };
    let has = |lines: &[String], start: &str, rest: &str| {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(start) && l.contains(rest)),
            "no `{start}…{rest}` in {lines:#?}"
        );
    };
    let muscles = "are used; muscle-driven studies simulate them as De Groote 2016 muscles";
    let raj = info("RajagopalLaiUhlrich2023");
    has(&raj, "Millard2012EquilibriumMuscle (80 muscles)", muscles);
    assert_eq!(raj.len(), 1, "{raj:#?}");
    has(
        &info("wrist"),
        "Schutte1993Muscle_Deprecated (25 muscles)",
        muscles,
    );
    has(&info("leg39"), "Thelen2003Muscle (9 muscles)", muscles);
    let limit = "not applied; its limit torque (stiffness and damping past the limits) is \
                 missing from inverse dynamics and simulations, while OpenSim's ID tool applies it";
    let contact = "not simulated; studies put the papers' smooth sphere-plane contact";
    let soccer = info("SoccerKickingModel");
    has(&soccer, "Thelen2003Muscle (9 muscles)", muscles);
    has(
        &soccer,
        "CoordinateLimitForce `knee_stop_r` on `knee_angle_r` outside [-120, 0] deg:",
        limit,
    );
    has(
        &soccer,
        "CoordinateLimitForce `ankle_stop_r` on `ankle_angle_r` outside [-45, 38] deg:",
        limit,
    );
    for c in [
        "foot_ground",
        "foot_ball",
        "ball_ground",
        "ball_net",
        "goalie_ball",
    ] {
        has(&soccer, &format!("HuntCrossleyForce `{c}` on ["), contact);
    }
    assert_eq!(soccer.len(), 8, "{soccer:#?}");
    let jumper = info("DynamicJumperModel");
    has(&jumper, "Thelen2003Muscle (54 muscles)", muscles);
    for (name, c) in [
        ("LumbarExtensionLimit", "lumbar_extension"),
        ("KneeLimit_r", "knee_angle_r"),
        ("KneeLimit_l", "knee_angle_l"),
    ] {
        has(
            &jumper,
            &format!("CoordinateLimitForce `{name}` on `{c}` outside"),
            limit,
        );
    }
    has(&jumper, "HuntCrossleyForce `foot_r` on [platform", contact);
    has(&jumper, "HuntCrossleyForce `foot_l` on [platform", contact);
    assert_eq!(jumper.len(), 6, "{jumper:#?}");
}

/// The other kinds an OpenSim user's model may hold, edited into a shipped model: a bushing
/// (its frames named), an expression-based coordinate force, a path actuator, a weld
/// constraint, a probe and a controller each get their own consequence.
#[test]
fn model_info_states_consequences_of_other_kinds() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    let text =
        std::fs::read_to_string(data.join("gait10dof18musc_walking/subject01.osim")).unwrap();
    let forces = r#"<ForceSet name="forceset">
			<objects>
				<BushingForce name="knee_bushing">
					<socket_frame1>/bodyset/femur_r</socket_frame1>
					<socket_frame2>/bodyset/tibia_r</socket_frame2>
				</BushingForce>
				<ExpressionBasedCoordinateForce name="hip_spring">
					<coordinate>hip_flexion_r</coordinate>
					<expression>-10*q</expression>
				</ExpressionBasedCoordinateForce>
				<PathActuator name="pull"><optimal_force>1</optimal_force></PathActuator>"#;
    let constraints = r#"<ConstraintSet name="constraintset">
			<objects>
				<WeldConstraint name="weld" />
			</objects>"#;
    let controllers = r#"<ControllerSet name="controllerset">
			<objects>
				<PrescribedController name="ctrl" />
			</objects>"#;
    let edited = text
        .replacen("<ForceSet name=\"forceset\">\n\t\t\t<objects>", forces, 1)
        .replacen(
            "<ConstraintSet name=\"constraintset\">\n\t\t\t<objects />",
            constraints,
            1,
        )
        .replacen(
            "<ControllerSet name=\"controllerset\">\n\t\t\t<objects />",
            controllers,
            1,
        );
    let model = osim::model_reader::parse_model(&edited, Path::new("edited.osim")).unwrap();
    let lines = osim::model_reader::not_simulated(&model);
    let has = |start: &str, rest: &str| {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(start) && l.contains(rest)),
            "no `{start}…{rest}` in {lines:#?}"
        );
    };
    has(
        "BushingForce `knee_bushing` between `femur_r` and `tibia_r`:",
        "its force and torque between the two frames is missing from inverse dynamics",
    );
    has(
        "ExpressionBasedCoordinateForce `hip_spring` on `hip_flexion_r`:",
        "its generalized force is missing from inverse dynamics",
    );
    has(
        "PathActuator `pull`:",
        "not available; studies cannot control it",
    );
    has("WeldConstraint `weld`:", "not enforced; inverse kinematics");
    has(
        "PrescribedController `ctrl`:",
        "not run; its controls are not applied",
    );
}
