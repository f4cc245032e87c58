//! C3D: the real Dorn static trial against its published `.trc` conversion, physical sanity of
//! its force plates, synthetic files (all processor types, integer and float data, plate
//! types 2, 3 and 4 with a known wrench, bad input), and plate types 2, 3 and 4 against an
//! independent reader (ezc3d, `tests/reference/c3d`).

use osim::c3d::*;
use osim::table::read_table;
use osim::trc::{read_trc, LengthUnit};
use std::path::{Path, PathBuf};

fn dorn() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/dorn2012_static_c3d")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("osim_c3d_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The lab → OpenSim change of the third-party conversion, found from the data: OpenSim
/// (X, Y, Z) = lab (y, z, x), i.e. −90° about lab z, then −90° about lab x.
const DORN_ROTATION: &str = "z:-90,x:-90";

/// Markers after the axis change equal `static.trc`: same labels in order (the two `*`
/// trajectories dropped), same frames, every coordinate within 1e-11 mm. The `.trc` prints 16
/// significant digits of the f32 values, so its rounding is below 1e-12 mm (measured: 9.1e-13
/// mm, 2⁻⁴⁰, an ulp or two of coordinates of metres in millimetres); 1e-11 mm leaves a factor
/// of 10 and catches any wrong axis, sign, scale or frame offset.
#[test]
fn dorn_markers_match_the_published_trc() {
    let c3d = read_c3d(&dorn().join("JA1Static05.c3d")).unwrap();
    assert_eq!(c3d.processor, Processor::Intel);
    assert_eq!(c3d.point_labels.len(), 57);
    let rotation = LabRotation::parse(DORN_ROTATION).unwrap();
    let ours = c3d.marker_table(&rotation).unwrap();
    let theirs = read_trc(&dorn().join("static.trc")).unwrap();
    assert_eq!(ours.marker_names, theirs.marker_names);
    assert_eq!(ours.n_markers(), 55);
    assert_eq!(ours.n_frames(), theirs.n_frames());
    assert_eq!(ours.units, LengthUnit::Millimetres);
    let mut worst = 0.0f64;
    for f in 0..ours.n_frames() {
        assert!((ours.time[f] - theirs.time[f]).abs() < 1e-12);
        for m in 0..ours.n_markers() {
            for k in 0..3 {
                let (a, b) = (ours.positions[f][m][k], theirs.positions[f][m][k]);
                assert_eq!(a.is_nan(), b.is_nan(), "frame {f} marker {m}");
                if a.is_finite() {
                    worst = worst.max((a - b).abs());
                }
            }
        }
    }
    assert!(worst < 1e-11, "worst marker difference {worst} mm");
    // Any other pair of −90° rotations misses by metres: the permutation is determined.
    let wrong = c3d
        .marker_table(&LabRotation::parse("x:-90,z:-90").unwrap())
        .unwrap();
    assert!((wrong.positions[0][0][0] - theirs.positions[0][0][0]).abs() > 100.0);
}

/// The subject stands on plate 4 (the only loaded plate of 8): vertical force upward and near
/// constant (a static trial: within ±3 % of its mean), equal to a plausible body weight
/// (50–120 kg), the centre of pressure inside the plate's corners and inside the bounding box of
/// the feet markers on the floor, and small horizontal force and free moment. Unloaded plates read
/// zero force.
#[test]
fn dorn_force_plates_are_physical() {
    let c3d = read_c3d(&dorn().join("JA1Static05.c3d")).unwrap();
    assert_eq!(c3d.force_plates.len(), 8);
    assert_eq!(c3d.analog_rate_hz, 1500.0);
    assert_eq!(c3d.analog.len(), 6 * c3d.n_frames());
    let s = PlateSettings::default();
    for (i, plate) in c3d.force_plates.iter().enumerate() {
        assert_eq!(plate.plate_type, 2);
        let w = c3d.plate_wrench(i, &s).unwrap();
        let peak = w.force.iter().map(|f| f[2].abs()).fold(0.0, f64::max);
        if plate.number != 4 {
            assert!(peak < 1e-6, "plate {} should be unloaded", plate.number);
            continue;
        }
        let fz: Vec<f64> = w.force.iter().map(|f| f[2]).collect();
        let mean = fz.iter().sum::<f64>() / fz.len() as f64;
        let mass = mean / 9.80665;
        assert!((50.0..120.0).contains(&mass), "body mass {mass} kg");
        assert!(fz.iter().all(|&f| (f - mean).abs() < 0.03 * mean));
        let (xmin, xmax) = (0.0, 0.6);
        let (ymin, ymax) = (-0.901, -0.001);
        let feet: Vec<usize> = [
            "LHEEL", "RHEEL", "LTOE", "RTOE", "LP5MT", "RP5MT", "LP1MT", "RP1MT",
        ]
        .iter()
        .map(|n| c3d.point_labels.iter().position(|l| l == n).unwrap())
        .collect();
        for (k, cop) in w.cop.iter().enumerate() {
            assert!(cop[0] > xmin && cop[0] < xmax && cop[1] > ymin && cop[1] < ymax);
            assert!(cop[2].abs() < 1e-9, "COP on the surface z = 0");
            let frame = &c3d.points[k / 6];
            let xs = feet.iter().map(|&m| frame[m][0] * 1e-3);
            let ys = feet.iter().map(|&m| frame[m][1] * 1e-3);
            let (fx0, fx1) = xs.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
            let (fy0, fy1) = ys.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
            assert!(
                cop[0] > fx0 && cop[0] < fx1 && cop[1] > fy0 && cop[1] < fy1,
                "COP between the feet"
            );
        }
        for (f, t) in w.force.iter().zip(&w.torque) {
            assert!(
                f[0].hypot(f[1]) < 0.05 * f[2],
                "static: horizontal force small"
            );
            assert!(
                t[0] == 0.0 && t[1] == 0.0 && t[2].abs() < 5.0,
                "free moment {t:?}"
            );
        }
    }
}

/// `sprintsim convert` end to end: the written `.trc` reads back equal to `static.trc`, the
/// `.mot` has 9 columns per plate named as OpenSim's GRF files, and after the rotation plate 4's
/// vertical force is OpenSim's +Y.
#[test]
fn convert_writes_markers_and_forces() {
    let out = scratch("convert");
    let trc = out.join("static.trc");
    let mot = out.join("static_forces.mot");
    let rotation = LabRotation::parse(DORN_ROTATION).unwrap();
    let summary =
        convert_c3d(&dorn().join("JA1Static05.c3d"), &trc, Some(&mot), &rotation).unwrap();
    assert_eq!(summary.n_markers, 55);
    assert_eq!(summary.n_dropped, 2);
    assert_eq!(summary.n_plates, 8);
    let back = read_trc(&trc).unwrap();
    let c3d = read_c3d(&dorn().join("JA1Static05.c3d")).unwrap();
    let direct = c3d.marker_table(&rotation).unwrap();
    assert_eq!(back.marker_names, direct.marker_names);
    assert_eq!(
        back.positions, direct.positions,
        "the .trc writer round-trips every bit"
    );
    let forces = read_table(&mot).unwrap();
    assert_eq!(forces.n_columns(), 72);
    assert_eq!(forces.column_labels[0], "1_ground_force_vx");
    assert_eq!(forces.column_labels[8], "1_ground_torque_z");
    let vy = forces.column("4_ground_force_vy").unwrap();
    assert!(vy.iter().all(|&v| v > 600.0 && v < 900.0));
    let py = forces.column("4_ground_force_py").unwrap();
    assert!(
        py.iter().all(|&v| v.abs() < 1e-9),
        "COP on the floor, OpenSim y = 0"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn rotation_specs_parse_with_clear_errors() {
    let r = LabRotation::parse("z:-90, X:-90").unwrap();
    assert_eq!(r.steps, vec![(Axis::Z, -90.0), (Axis::X, -90.0)]);
    assert_eq!(
        r.matrix(),
        [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    );
    assert_eq!(
        LabRotation::parse("").unwrap().matrix(),
        LabRotation::default().matrix()
    );
    let m = LabRotation::parse("y:30").unwrap().matrix();
    assert!((m[0][0] - 3f64.sqrt() / 2.0).abs() < 1e-15 && (m[0][2] - 0.5).abs() < 1e-15);
    assert_eq!(
        LabRotation::parse("z-90").unwrap_err(),
        RotationSpecError::MissingColon {
            item: "z-90".into(),
            index: 1
        }
    );
    assert!(matches!(
        LabRotation::parse("z:-90,w:10"),
        Err(RotationSpecError::BadAxis { index: 2, .. })
    ));
    assert!(matches!(
        LabRotation::parse("x:ninety"),
        Err(RotationSpecError::BadAngle { index: 1, .. })
    ));
    assert!(matches!(
        LabRotation::parse("x:-90,"),
        Err(RotationSpecError::MissingColon { index: 2, .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Synthetic files.

#[derive(Clone, Copy, PartialEq)]
enum Proc {
    Intel,
    Dec,
    Mips,
}

enum Value {
    Int(Vec<i16>),
    Float(Vec<f32>),
    Char(Vec<String>, usize),
}

struct Writer {
    proc: Proc,
    out: Vec<u8>,
}

impl Writer {
    fn i16(&mut self, v: i16) {
        match self.proc {
            Proc::Mips => self.out.extend(v.to_be_bytes()),
            _ => self.out.extend(v.to_le_bytes()),
        }
    }
    fn f32(&mut self, v: f32) {
        match self.proc {
            Proc::Intel => self.out.extend(v.to_le_bytes()),
            Proc::Mips => self.out.extend(v.to_be_bytes()),
            Proc::Dec => {
                let b = (v * 4.0).to_le_bytes();
                self.out.extend([b[2], b[3], b[0], b[1]]);
            }
        }
    }
    fn pad(&mut self) {
        while self.out.len() / 512 * 512 != self.out.len() {
            self.out.push(0);
        }
    }
}

type Plate = (i16, [f32; 12], [f32; 3], Vec<i16>);

struct Synthetic {
    proc: Proc,
    /// Negative: float data; positive: i16 data with this scale.
    scale: f32,
    rate: f32,
    labels: Vec<String>,
    /// `points[frame][point] = (x, y, z, residual word)`.
    points: Vec<Vec<[f32; 4]>>,
    analog_labels: Vec<String>,
    analog_units: Vec<String>,
    samples_per_frame: usize,
    /// `analog[sample][channel]`, raw stored values.
    analog: Vec<Vec<f32>>,
    analog_scale: Vec<f32>,
    analog_offset: Vec<i16>,
    /// Per plate: TYPE, CORNERS, ORIGIN, CHANNEL.
    plates: Vec<Plate>,
    cal: Vec<f32>,
}

impl Synthetic {
    fn bytes(&self) -> Vec<u8> {
        let mut groups: Vec<(&str, Vec<(&str, Value)>)> = vec![
            (
                "POINT",
                vec![
                    ("USED", Value::Int(vec![self.labels.len() as i16])),
                    ("SCALE", Value::Float(vec![self.scale])),
                    ("RATE", Value::Float(vec![self.rate])),
                    ("UNITS", Value::Char(vec!["mm".into()], 2)),
                    ("LABELS", Value::Char(self.labels.clone(), 8)),
                ],
            ),
            (
                "ANALOG",
                vec![
                    ("USED", Value::Int(vec![self.analog_labels.len() as i16])),
                    (
                        "RATE",
                        Value::Float(vec![self.rate * self.samples_per_frame as f32]),
                    ),
                    ("GEN_SCALE", Value::Float(vec![0.5])),
                    ("SCALE", Value::Float(self.analog_scale.clone())),
                    ("OFFSET", Value::Int(self.analog_offset.clone())),
                    ("LABELS", Value::Char(self.analog_labels.clone(), 8)),
                    ("UNITS", Value::Char(self.analog_units.clone(), 4)),
                ],
            ),
        ];
        if !self.plates.is_empty() {
            let n = self.plates.len();
            let mut fp = vec![
                ("USED", Value::Int(vec![n as i16])),
                (
                    "TYPE",
                    Value::Int(self.plates.iter().map(|p| p.0).collect()),
                ),
                (
                    "CORNERS",
                    Value::Float(self.plates.iter().flat_map(|p| p.1).collect()),
                ),
                (
                    "ORIGIN",
                    Value::Float(self.plates.iter().flat_map(|p| p.2).collect()),
                ),
                (
                    "CHANNEL",
                    Value::Int(
                        self.plates
                            .iter()
                            .flat_map(|p| {
                                let mut c = p.3.clone();
                                c.resize(8, 0);
                                c
                            })
                            .collect(),
                    ),
                ),
            ];
            if !self.cal.is_empty() {
                fp.push(("CAL_MATRIX", Value::Float(self.cal.clone())));
            }
            groups.push(("FORCE_PLATFORM", fp));
        }
        let mut w = Writer {
            proc: self.proc,
            out: Vec::new(),
        };
        // Parameter section first (block 2 on), to know the data start.
        let mut p = Writer {
            proc: self.proc,
            out: vec![1, 0x50, 0, 0],
        };
        for (gi, (gname, params)) in groups.iter().enumerate() {
            let id = (gi + 1) as i8;
            p.out.push(gname.len() as u8);
            p.out.push((-id) as u8);
            p.out.extend(gname.as_bytes());
            p.i16(3);
            p.out.push(0);
            for (name, value) in params {
                p.out.push(name.len() as u8);
                p.out.push(id as u8);
                p.out.extend(name.as_bytes());
                let mut body = Writer {
                    proc: self.proc,
                    out: Vec::new(),
                };
                match value {
                    Value::Int(v) => {
                        body.out.push(2);
                        push_dims(&mut body, v.len(), name);
                        v.iter().for_each(|&x| body.i16(x));
                    }
                    Value::Float(v) => {
                        body.out.push(4);
                        push_dims(&mut body, v.len(), name);
                        v.iter().for_each(|&x| body.f32(x));
                    }
                    Value::Char(v, width) => {
                        body.out.push((-1i8) as u8);
                        body.out.extend([2, *width as u8, v.len() as u8]);
                        for s in v {
                            let mut b = s.as_bytes().to_vec();
                            b.resize(*width, b' ');
                            body.out.extend(b);
                        }
                    }
                }
                body.out.push(0);
                p.i16((body.out.len() + 2) as i16);
                p.out.extend(body.out);
            }
        }
        p.out.push(0);
        p.out.push(0);
        p.pad();
        let n_param_blocks = p.out.len() / 512;
        p.out[2] = n_param_blocks as u8;
        p.out[3] = match self.proc {
            Proc::Intel => 84,
            Proc::Dec => 85,
            Proc::Mips => 86,
        };
        let data_start = 2 + n_param_blocks;
        w.out.extend([2, 0x50]);
        w.i16(self.labels.len() as i16);
        w.i16((self.analog_labels.len() * self.samples_per_frame) as i16);
        w.i16(1);
        w.i16(self.points.len() as i16);
        w.i16(0);
        w.f32(self.scale);
        w.i16(data_start as i16);
        w.i16(self.samples_per_frame as i16);
        w.f32(self.rate);
        w.pad();
        w.out.extend(p.out);
        for (f, frame) in self.points.iter().enumerate() {
            for pt in frame {
                for &v in pt {
                    if self.scale < 0.0 {
                        w.f32(v);
                    } else {
                        w.i16(v as i16);
                    }
                }
            }
            for s in 0..self.samples_per_frame {
                for &v in &self.analog[f * self.samples_per_frame + s] {
                    if self.scale < 0.0 {
                        w.f32(v);
                    } else {
                        w.i16(v as i16);
                    }
                }
            }
        }
        w.pad();
        w.out
    }
}

fn push_dims(w: &mut Writer, n: usize, name: &str) {
    if matches!(name, "USED" | "SCALE" | "RATE" | "GEN_SCALE") && n == 1 {
        w.out.push(0);
    } else if name == "CORNERS" {
        w.out.extend([3, 3, 4, (n / 12) as u8]);
    } else if name == "ORIGIN" {
        w.out.extend([2, 3, (n / 3) as u8]);
    } else if name == "CHANNEL" {
        w.out.extend([2, 8, (n / 8) as u8]);
    } else if name == "CAL_MATRIX" {
        w.out.extend([3, 6, 6, (n / 36) as u8]);
    } else {
        w.out.extend([1, n as u8]);
    }
}

fn points_only(proc: Proc, scale: f32) -> Synthetic {
    let labels = vec!["A".to_string(), "B".to_string(), "*3".to_string()];
    let points = (0..4)
        .map(|f| {
            let f = f as f32;
            vec![
                [100.0 + f, -20.5, 3.25, 0x0203 as f32],
                // Frame 2 of B is invalid (residual word −1).
                if f == 2.0 {
                    [0.0, 0.0, 0.0, -1.0]
                } else {
                    [-7.5, 1000.0 - f, 0.5, 1.0]
                },
                [1.0, 2.0, 3.0, 0.0],
            ]
        })
        .collect();
    let raw = |v: f32| if scale > 0.0 { v / scale } else { v };
    let points = if scale > 0.0 {
        let pts: Vec<Vec<[f32; 4]>> = points;
        pts.into_iter()
            .map(|fr| {
                fr.into_iter()
                    .map(|p| [raw(p[0]), raw(p[1]), raw(p[2]), p[3]])
                    .collect()
            })
            .collect()
    } else {
        points
    };
    Synthetic {
        proc,
        scale,
        rate: 100.0,
        labels,
        points,
        analog_labels: vec!["EMG".into()],
        analog_units: vec!["V".into()],
        samples_per_frame: 2,
        analog: (0..8).map(|k| vec![(k as f32) * 10.0 + 100.0]).collect(),
        analog_scale: vec![0.25],
        analog_offset: vec![100],
        plates: vec![],
        cal: vec![],
    }
}

/// Intel, DEC and MIPS files, float and integer, decode to the same points and analog values:
/// points exact (values are representable), invalid points are `NaN`, residuals = low byte ×
/// |scale|, analog = (raw − offset) · scale · gen_scale, and the unlabelled `*3` is dropped.
#[test]
fn all_processors_and_formats_decode_alike() {
    let dir = scratch("procs");
    for proc in [Proc::Intel, Proc::Dec, Proc::Mips] {
        for scale in [-0.25f32, 0.25] {
            let path = dir.join("p.c3d");
            std::fs::write(&path, points_only(proc, scale).bytes()).unwrap();
            let c = read_c3d(&path).unwrap();
            assert_eq!(c.point_labels, vec!["A", "B", "*3"]);
            assert_eq!(c.n_frames(), 4);
            assert_eq!(c.points[1][0], [101.0, -20.5, 3.25]);
            assert_eq!(c.points[3][1], [-7.5, 997.0, 0.5]);
            assert!(c.points[2][1].iter().all(|v| v.is_nan()));
            assert_eq!(c.residuals[0][0], 3.0 * 0.25, "low byte 3 × |scale|");
            assert_eq!(c.analog.len(), 8);
            for (k, row) in c.analog.iter().enumerate() {
                assert_eq!(row[0], (k as f64) * 10.0 * 0.25 * 0.5);
            }
            assert_eq!(c.analog_time(3), 0.015);
            let t = c.marker_table(&LabRotation::default()).unwrap();
            assert_eq!(t.marker_names, vec!["A", "B"]);
            assert!(t.is_missing(2, 1) && !t.is_missing(3, 1));
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A truncated file names what it was reading; a file that is not C3D is named as such.
#[test]
fn truncated_and_foreign_files_are_rejected() {
    let bytes = points_only(Proc::Intel, -1.0).bytes();
    let p = Path::new("t.c3d");
    for cut in [100, 700, bytes.len() - 400] {
        let e = parse_c3d(&bytes[..cut], p).unwrap_err();
        assert!(
            matches!(
                e,
                C3dError::Truncated { .. } | C3dError::BadParameter { .. }
            ),
            "{cut}: {e}"
        );
    }
    let e = parse_c3d(&bytes[..bytes.len() - 400], p).unwrap_err();
    assert!(e.to_string().contains("4 frames"), "{e}");
    let mut bad = bytes.clone();
    bad[1] = 0;
    assert!(matches!(
        parse_c3d(&bad, p),
        Err(C3dError::NotC3d { found: 0, .. })
    ));
    let mut bad = bytes;
    bad[512 + 3] = 99;
    assert!(matches!(
        parse_c3d(&bad, p),
        Err(C3dError::UnknownProcessor { found: 99, .. })
    ));
}

fn mv(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

fn mtv(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// A known ground reaction (force `G` on the subject at COP `P` with free moment `τ`, lab axes)
/// is turned into the signals each plate type would record, written to a file, and recovered:
/// type 2 (6 channels about a sensor origin 40 mm below the surface), type 3 (Kistler 8 channels)
/// and type 4 (6×6 calibration matrix, stored column-major); for type 2 also with ORIGIN's z
/// stored positive. The plates are rotated 90° about
/// the vertical and placed off the lab origin, so axes, corners order and ORIGIN all matter.
/// Tolerances: f32 storage gives ~1e-7 relative error, so force 1e-3 N, COP 1e-6 m, τ 1e-4 N·m.
#[test]
fn plate_types_recover_a_known_wrench() {
    let g = [35.0, -60.0, 800.0];
    let tau = 4.0;
    // Plate: 400 × 600 mm, centre (1000, 500, 0) mm, plate x along lab +y, plate z down.
    let centre = [1000.0, 500.0, 0.0];
    // Columns: plate x = lab +y, plate y = lab +x, plate z = lab −z.
    let lab_from_plate = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
    let corner = |sx: f64, sy: f64| {
        let d = mv(&lab_from_plate, [sx * 200.0, sy * 300.0, 0.0]);
        [centre[0] + d[0], centre[1] + d[1], centre[2] + d[2]]
    };
    let cs = [
        corner(1.0, 1.0),
        corner(-1.0, 1.0),
        corner(-1.0, -1.0),
        corner(1.0, -1.0),
    ];
    let corners: [f32; 12] = std::array::from_fn(|i| cs[i / 3][i % 3] as f32);
    let cop_mm = [1050.0, 420.0, 0.0];
    let depth = 40.0;
    // Sensor origin (lab, mm): below the surface centre; ORIGIN = surface centre from it, plate axes.
    let sensor = [centre[0], centre[1], centre[2] - depth];
    let r = sub(cop_mm, sensor);
    let m_lab = {
        let c = cross(r, g);
        [c[0], c[1], c[2] + tau * 1e3]
    };
    let f_p = mtv(&lab_from_plate, g);
    let m_p = mtv(&lab_from_plate, m_lab);
    let mut cases: Vec<(i16, Vec<f32>, Vec<f32>)> = Vec::new();
    cases.push((
        2,
        [f_p, m_p].concat().iter().map(|&v| v as f32).collect(),
        vec![],
    ));
    // Type 4: C = permutation · diag; signals = C⁻¹ [F; M].
    let perm = [1usize, 0, 2, 4, 3, 5];
    let gain = [2.0, 4.0, 0.5, 10.0, 8.0, 0.25];
    let want = [f_p, m_p].concat();
    let mut signals = vec![0.0f32; 6];
    let mut cal = vec![0.0f32; 36];
    for i in 0..6 {
        // Row i of C has gain[i] at column perm[i]: want[i] = gain[i] · s[perm[i]].
        signals[perm[i]] = (want[i] / gain[i]) as f32;
        cal[perm[i] * 6 + i] = gain[i] as f32;
    }
    cases.push((4, signals, cal));
    // Type 3: a, b sensor offsets; moments about the sensor-plane centre.
    let (a, b) = (150.0, 250.0);
    let (fz, bm, cm) = (f_p[2], m_p[0] / b, m_p[1] / a);
    let t3 = [
        (f_p[0] - m_p[2] / b) / 2.0,
        (f_p[0] + m_p[2] / b) / 2.0,
        f_p[1] / 2.0,
        f_p[1] / 2.0,
        (fz + bm) / 4.0 - cm / 4.0,
        (fz + bm) / 4.0 + cm / 4.0,
        (fz - bm) / 4.0 + cm / 4.0,
        (fz - bm) / 4.0 - cm / 4.0,
    ];
    cases.push((3, t3.iter().map(|&v| v as f32).collect(), vec![]));
    let dir = scratch("plates");
    for (ptype, signals, cal) in cases {
        let n = signals.len();
        let origin = if ptype == 3 {
            [a as f32, b as f32, -depth as f32]
        } else {
            [0.0, 0.0, -depth as f32]
        };
        let units = if ptype == 4 {
            vec!["V".to_string(); n]
        } else {
            (0..n)
                .map(|i| {
                    if ptype == 2 && i >= 3 {
                        "Nmm".to_string()
                    } else {
                        "N".to_string()
                    }
                })
                .collect()
        };
        let mut s = points_only(Proc::Intel, -1.0);
        s.analog_labels = (0..n).map(|i| format!("ch{i}")).collect();
        s.analog_units = units;
        s.analog_scale = vec![2.0; n];
        s.analog_offset = vec![0; n];
        // Stored raw = signal / (scale · gen_scale) = signal.
        s.analog = vec![signals.clone(); 8];
        s.plates = vec![(ptype, corners, origin, (1..=n as i16).collect())];
        s.cal = cal;
        let path = dir.join("plate.c3d");
        std::fs::write(&path, s.bytes()).unwrap();
        let c = read_c3d(&path).unwrap();
        let w = c.plate_wrench(0, &PlateSettings::default()).unwrap();
        let g_lab = w.force[3];
        let cop = w.cop[3];
        for k in 0..3 {
            assert!(
                (g_lab[k] - g[k]).abs() < 1e-3,
                "type {ptype}: force {g_lab:?}"
            );
            assert!(
                (cop[k] - cop_mm[k] * 1e-3).abs() < 1e-6,
                "type {ptype}: COP {cop:?}"
            );
        }
        assert!(w.torque[3][0] == 0.0 && w.torque[3][1] == 0.0);
        assert!(
            (w.torque[3][2] - tau).abs() < 1e-4,
            "type {ptype}: free moment {:?}",
            w.torque[3]
        );
        let flipped = c
            .plate_wrench(
                0,
                &PlateSettings {
                    signals_are_action_on_plate: true,
                    ..PlateSettings::default()
                },
            )
            .unwrap();
        assert_eq!(
            flipped.cop[3], cop,
            "the COP does not depend on the sign convention"
        );
        assert_eq!(flipped.force[3], g_lab.map(|v| -v));
        // Through the OpenSim rotation (z up → y up), vertical becomes +Y.
        let t = c
            .forces_table(
                &LabRotation::parse("x:-90").unwrap(),
                &PlateSettings::default(),
            )
            .unwrap();
        assert!((t.column("1_ground_force_vy").unwrap()[3] - g[2]).abs() < 1e-3);
        assert!((t.column("1_ground_torque_y").unwrap()[3] - tau).abs() < 1e-4);
        if ptype == 2 {
            // ORIGIN stored with a positive z (the old AMTI convention) is the same plate.
            s.plates[0].2[2] = depth as f32;
            std::fs::write(&path, s.bytes()).unwrap();
            let c = read_c3d(&path).unwrap();
            let w = c.plate_wrench(0, &PlateSettings::default()).unwrap();
            assert_eq!(w.cop[3], cop);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// A plate whose channels are not in the file, and forces requested from a file without plates
/// or analog data, are errors naming the plate.
#[test]
fn plates_without_data_are_named() {
    let dir = scratch("nodata");
    let mut s = points_only(Proc::Intel, -1.0);
    let corners = [
        0.0, 0.0, 0.0, -1.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0, -1.0, 0.0,
    ];
    s.plates = vec![(2, corners, [0.0, 0.0, -1.0], vec![1, 2, 3, 4, 5, 6])];
    let path = dir.join("bad.c3d");
    std::fs::write(&path, s.bytes()).unwrap();
    let c = read_c3d(&path).unwrap();
    assert_eq!(
        c.marker_table(&LabRotation::default()).unwrap().n_markers(),
        2,
        "markers still read"
    );
    let e = c.plate_wrench(0, &PlateSettings::default()).unwrap_err();
    assert!(matches!(e, C3dError::Plate { plate: 1, .. }), "{e}");
    assert!(
        e.to_string()
            .contains("not among the file's 1 analog channels"),
        "{e}"
    );
    assert!(e.to_string().contains("bad.c3d"), "{e}");
    let e = convert_c3d(
        &path,
        &dir.join("m.trc"),
        Some(&dir.join("f.mot")),
        &LabRotation::default(),
    )
    .unwrap_err();
    assert!(matches!(e, C3dError::Plate { plate: 1, .. }), "{e}");
    assert!(
        !dir.join("m.trc").exists(),
        "nothing is written when the conversion fails"
    );
    let s = points_only(Proc::Intel, -1.0);
    std::fs::write(&path, s.bytes()).unwrap();
    let e = convert_c3d(
        &path,
        &dir.join("m.trc"),
        Some(&dir.join("f.mot")),
        &LabRotation::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("FORCE_PLATFORM:USED is 0"), "{e}");
    assert!(
        !dir.join("m.trc").exists(),
        "nothing is written when the conversion fails"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// ---------------------------------------------------------------------------------------------
// Against an independent reader.

/// Largest |a − b| over all samples and components.
fn worst(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f64::max)
}

/// The force plates of three C3D files written by ezc3d 1.7.2 (TYPE 2, TYPE 3 Kistler with
/// eight channels listed out of analog order, TYPE 4 with a non-symmetric calibration matrix;
/// plates turned and off the lab origin, ORIGIN with x, y offsets, non-trivial analog scales)
/// read as ezc3d's own force-platform processing reads them: force, centre of pressure, free
/// moment and the moment about the plate's surface centre, at every analog sample
/// (`tests/reference/c3d/make_c3d_reference.py` made the files and ezc3d's values).
///
/// Conventions compared like with like: ezc3d reports lengths in `POINT:UNITS` (mm) and moments
/// in N·mm, ours SI, so its values are scaled by 1e-3; both give the force as the signals rotated
/// into the lab (ours with the default `signals_are_action_on_plate: false`), the centre of
/// pressure on the plate surface in the lab frame, and the free moment as a lab-axes vector
/// (ezc3d's `Tz`). ezc3d's `moment` is the moment about the surface centre (the mean of the
/// corners) in lab axes, which ours does not report: it is rebuilt as (COP − centre) × F + T.
/// Every sample has |Fz| > 260 N, above our 10 N COP threshold (ezc3d has none).
///
/// Tolerances: both readers start from the same f32 values in the file and compute in f64
/// (the agreement measured shows that ezc3d applies SCALE and GEN_SCALE in double too), so they
/// differ only by the rounding of a different order of operations. Measured worst differences
/// over the three files: force 2.3e-13 N (one ulp at 1.1 kN), COP 2.2e-16 m, free moment
/// 7.3e-15 N·m, moment 1.1e-13 N·m; the bounds are about 4× those. Both are IEEE f64 arithmetic
/// on fixed inputs, so the result does not depend on the machine. A transposed calibration
/// matrix, a swapped Kistler channel, a missing ORIGIN transport or a mm/m slip misses by
/// newtons or millimetres (each tried: 43 N, 17.8 N·m, 16 mm).
#[test]
fn force_plates_match_ezc3d() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/c3d");
    let (tol_f, tol_cop, tol_tz, tol_m) = (1e-12, 1e-15, 3e-14, 5e-13);
    for (name, plate_type) in [("type2", 2), ("type3", 3), ("type4", 4)] {
        let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
        let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(reference["plate_type"], plate_type);
        assert_eq!(reference["unit_force"], "N");
        assert_eq!(reference["unit_moment"], "Nmm");
        assert_eq!(reference["unit_position"], "mm");
        let series = |key: &str, scale: f64| -> Vec<[f64; 3]> {
            reference[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| std::array::from_fn(|k| v[k].as_f64().unwrap() * scale))
                .collect()
        };
        let c = read_c3d(&dir.join(format!("{name}.c3d"))).unwrap();
        assert_eq!(c.force_plates.len(), 1);
        let plate = &c.force_plates[0];
        assert_eq!(plate.plate_type, plate_type);
        let w = c.plate_wrench(0, &PlateSettings::default()).unwrap();
        let force = series("force", 1.0);
        assert_eq!(
            w.force.len(),
            force.len(),
            "{name}: one value per analog sample"
        );
        assert_eq!(force.len(), 30);
        let centre: [f64; 3] =
            std::array::from_fn(|k| plate.corners.iter().map(|p| p[k]).sum::<f64>() / 4.0 * 1e-3);
        let moment: Vec<[f64; 3]> = (0..w.force.len())
            .map(|i| {
                let m = cross(sub(w.cop[i], centre), w.force[i]);
                [0, 1, 2].map(|k| m[k] + w.torque[i][k])
            })
            .collect();
        let d_f = worst(&w.force, &force);
        let d_cop = worst(&w.cop, &series("center_of_pressure", 1e-3));
        let d_tz = worst(&w.torque, &series("free_moment", 1e-3));
        let d_m = worst(&moment, &series("moment", 1e-3));
        assert!(d_f < tol_f, "{name}: force differs by {d_f} N");
        assert!(d_cop < tol_cop, "{name}: COP differs by {d_cop} m");
        assert!(d_tz < tol_tz, "{name}: free moment differs by {d_tz} N·m");
        assert!(d_m < tol_m, "{name}: moment differs by {d_m} N·m");
    }
}
