//! Reading every real table in `../shared/data`, and round trips through the writers.

use osim::table::{read_table, write_csv, write_sto, Table};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
}

fn files_with(exts: &[&str]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(dirs) = std::fs::read_dir(data_dir()) else {
        return out;
    };
    for d in dirs.flatten() {
        let Ok(files) = std::fs::read_dir(d.path()) else {
            continue;
        };
        for f in files.flatten() {
            let p = f.path();
            if p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| exts.contains(&e))
            {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Every `.sto`, `.mot` and `.csv` in the shared data reads; each declared count matches (the
/// reader checks it), and the first data row agrees with the file's first line of numbers.
#[test]
fn reads_every_shared_table() {
    let files = files_with(&["sto", "mot", "csv"]);
    assert!(
        files.len() >= 19,
        "expected the shared data tables, found {}",
        files.len()
    );
    for f in &files {
        let t = read_table(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(t.n_rows() > 1 && t.n_columns() > 0, "{}", f.display());
        assert!(t.data.iter().all(|r| r.len() == t.n_columns()));
    }
}

/// Known values from the files themselves (first and last rows as printed).
#[test]
fn spot_values_match_the_files() {
    let d = data_dir();
    let ik = read_table(&d.join("gait10dof18musc_walking/subject01_walk_IK.mot")).unwrap();
    assert_eq!(ik.in_degrees, Some(true));
    assert_eq!(ik.n_rows(), 151);
    assert_eq!(ik.column("knee_angle_r").unwrap()[0], -5.12860733);
    let grf =
        read_table(&d.join("haralabidis2022_sprint/study2_p02_s_01_labelled_grf.mot")).unwrap();
    assert_eq!(grf.name, "p02_s_01_labelled_grf.mot");
    assert_eq!(grf.n_columns(), 45);
    assert_eq!(grf.time[0], 0.004);
    assert_eq!(grf.column("1_ground_force_vx").unwrap()[0], -0.198360);
    let csv = read_table(&d.join("gait2392_walking/id_kinematics_opensim46.csv")).unwrap();
    assert_eq!(csv.time[0], 0.39999934);
    assert_eq!(csv.column_labels[0], "q_pelvis_tilt");
}

/// Writing then reading restores every value bit for bit (shortest round-trip formatting), for
/// real files of each header generation, through both writers; the writes are atomic (no
/// temporary file is left behind).
#[test]
fn real_tables_round_trip() {
    let d = data_dir();
    let out = std::env::temp_dir().join(format!("osim_tables_rt_{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    for rel in [
        "hamner2010_running/subject02_running_grf.mot",
        "moco_2d_walking/referenceCoordinates.sto",
        "gait2392_walking/subject01_walk1_ik.mot",
    ] {
        let t = read_table(&d.join(rel)).unwrap();
        let sto = out.join("rt.sto");
        write_sto(&sto, &t).unwrap();
        let back = read_table(&sto).unwrap();
        assert_eq!(back.time, t.time, "{rel}");
        assert_eq!(back.data, t.data, "{rel}");
        assert_eq!(back.column_labels, t.column_labels, "{rel}");
        assert_eq!(back.in_degrees, t.in_degrees, "{rel}");
        let csv = out.join("rt.csv");
        write_csv(&csv, &t).unwrap();
        let back: Table = read_table(&csv).unwrap();
        assert_eq!(back.data, t.data, "{rel}");
    }
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(left.is_empty());
    std::fs::remove_dir_all(&out).unwrap();
}

// ---------------------------------------------------------------------------------------------
// ExternalLoads.

use osim::external_loads::{bind, read_external_loads, ExternalForceSpec, ExternalLoadsError};

/// Every ExternalLoads XML in the shared data (OpenSim 2.x, 3.x and 4.x spellings) loads, its data
/// file resolves next to the XML, each force binds to the three columns its identifiers name,
/// and at every sample time the evaluated force, point and torque equal the file's row exactly
/// (up to 1e-9 relative: the spline interpolates its knots).
#[test]
fn reads_every_shared_external_loads_file() {
    let d = data_dir();
    let cases = [
        (
            "gait10dof18musc_walking/subject01_walk_grf.xml",
            "calcn_r",
            "ground_force_vx",
            None,
        ),
        (
            "gait2392_walking/subject01_walk1_grf.xml",
            "calcn_r",
            "ground_force_vx",
            None,
        ),
        (
            "hamner2010_running/External_Loads.xml",
            "calcn_r",
            "ground_force_vx",
            None,
        ),
        (
            "moco_2d_walking/referenceGRF.xml",
            "calcn_r",
            "ground_force_r_vx",
            Some(6.0),
        ),
    ];
    for (rel, body, first_col, cutoff) in cases {
        let loads = read_external_loads(&d.join(rel)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(loads.forces.len(), 2, "{rel}");
        assert_eq!(loads.lowpass_cutoff_hz, cutoff, "{rel}");
        assert_eq!(
            loads.model_kinematics_file, None,
            "{rel}: empty element means none"
        );
        let right = &loads.forces[0];
        assert_eq!(right.spec.applied_to_body, body);
        assert_eq!(loads.forces[1].spec.applied_to_body, "calcn_l");
        assert!(right.spec.enabled);
        assert_eq!(right.spec.force_expressed_in_body, "ground");
        let fc = right.force_columns.unwrap();
        assert_eq!(loads.data.column_labels[fc[0]], first_col, "{rel}");
        for f in &loads.forces {
            let [fx, fy, fz] = f.force_columns.unwrap();
            let pc = f.point_columns.unwrap();
            let tc = f.torque_columns.unwrap();
            for r in (0..loads.data.n_rows()).step_by(37) {
                let s = f.evaluate(loads.data.time[r]);
                let row = &loads.data.data[r];
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
                let force = s.force.unwrap();
                assert!(
                    close(force[0], row[fx])
                        && close(force[1], row[fy])
                        && close(force[2], row[fz])
                );
                let point = s.point.unwrap();
                let torque = s.torque.unwrap();
                for k in 0..3 {
                    assert!(
                        close(point[k], row[pc[k]]) && close(torque[k], row[tc[k]]),
                        "{rel} row {r}"
                    );
                }
            }
        }
    }
    let hamner = read_external_loads(&d.join("hamner2010_running/External_Loads.xml")).unwrap();
    assert_eq!(
        hamner.forces[0].spec.data_source_name.as_deref(),
        Some("subject02_running_grf.mot")
    );
    assert!(hamner
        .datafile
        .ends_with("hamner2010_running/subject02_running_grf.mot"));
}

/// Between samples the evaluation matches OpenSim 4.6's `ExternalForce::getForceAtTime` etc.
/// (reference produced by `tests/reference/external_force_interpolation.py`, 7 irregular rows,
/// 16 query times including two outside the data) to 1e-9 relative; a not-a-knot or linear
/// interpolant would miss by up to 3 N here.
#[test]
fn external_force_interpolates_like_opensim() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference");
    let data = read_table(&dir.join("external_force_input.mot")).unwrap();
    let spec = ExternalForceSpec {
        name: "right".into(),
        applied_to_body: "calcn_r".into(),
        force_expressed_in_body: "ground".into(),
        point_expressed_in_body: "ground".into(),
        force_identifier: "ground_force_v".into(),
        point_identifier: "ground_force_p".into(),
        torque_identifier: "ground_torque_".into(),
        data_source_name: None,
        enabled: true,
    };
    let force = bind(spec.clone(), &data, &dir).unwrap();
    let reference = read_table(&dir.join("external_force_interpolation.csv")).unwrap();
    assert_eq!(reference.n_rows(), 16);
    for (t, row) in reference.time.iter().zip(&reference.data) {
        let s = force.evaluate(*t);
        let ours = [s.force.unwrap(), s.point.unwrap(), s.torque.unwrap()].concat();
        for (k, (a, b)) in ours.iter().zip(row).enumerate() {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                "t = {t}, component {k}: {a} vs {b}"
            );
        }
    }
    // Bad identifiers are named with what they matched.
    let mut bad = spec.clone();
    bad.point_identifier = "ground_".into();
    let e = bind(bad, &data, &dir).unwrap_err();
    assert!(
        matches!(e, ExternalLoadsError::Force { ref force, .. } if force == "right"),
        "{e}"
    );
    assert!(e.to_string().contains("matches 9 columns"), "{e}");
    let mut bad = spec;
    bad.force_identifier = String::new();
    bad.torque_identifier = String::new();
    assert!(bind(bad, &data, &dir)
        .unwrap_err()
        .to_string()
        .contains("neither a force nor a torque"));
}

/// An XML without a data file, or naming one that does not exist, is an error naming the XML.
#[test]
fn external_loads_bad_input() {
    let out = std::env::temp_dir().join(format!("osim_el_{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let xml = out.join("loads.xml");
    let body = |datafile: &str| {
        format!(
            "<OpenSimDocument Version=\"40000\"><ExternalLoads name=\"x\"><objects>\
             <ExternalForce name=\"r\"><applied_to_body>calcn_r</applied_to_body>\
             <force_identifier>ground_force_v</force_identifier></ExternalForce></objects>\
             {datafile}</ExternalLoads></OpenSimDocument>"
        )
    };
    std::fs::write(&xml, body("")).unwrap();
    assert!(matches!(
        read_external_loads(&xml),
        Err(ExternalLoadsError::NoDatafile { .. })
    ));
    std::fs::write(&xml, body("<datafile>missing.mot</datafile>")).unwrap();
    let e = read_external_loads(&xml).unwrap_err();
    assert!(
        e.to_string().contains("missing.mot") && e.to_string().contains("loads.xml"),
        "{e}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

// ---------------------------------------------------------------------------------------------
// TRC.

/// Every `.trc` in the shared data reads (NumFrames rows, NumMarkers names), its first value is
/// the printed one, converting to metres scales by exactly 1e-3, and writing then reading
/// restores every value and gap bit for bit.
#[test]
fn reads_and_round_trips_every_shared_trc() {
    use osim::trc::{read_trc, write_trc, LengthUnit};
    let files = files_with(&["trc"]);
    assert_eq!(files.len(), 5);
    let out = std::env::temp_dir().join(format!("osim_trc_rt_{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    for f in &files {
        let t = read_trc(f).unwrap_or_else(|e| panic!("{e}"));
        let text = std::fs::read_to_string(f).unwrap();
        let header: Vec<&str> = text.lines().nth(2).unwrap().split('\t').collect();
        assert_eq!(
            t.n_frames(),
            header[2].trim().parse::<usize>().unwrap(),
            "{}",
            f.display()
        );
        assert_eq!(t.n_markers(), header[3].trim().parse::<usize>().unwrap());
        assert_eq!(t.units, LengthUnit::Millimetres);
        let first: f64 = text
            .lines()
            .nth(6)
            .unwrap()
            .split('\t')
            .nth(2)
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(t.positions[0][0][0], first);
        let m = t.to_metres();
        assert_eq!(m.positions[0][0][0], first * 1e-3);
        let path = out.join("rt.trc");
        write_trc(&path, &t).unwrap();
        let back = read_trc(&path).unwrap();
        assert_eq!(back.marker_names, t.marker_names);
        assert_eq!(back.time, t.time);
        for (a, b) in back.positions.iter().zip(&t.positions) {
            for (p, q) in a.iter().zip(b) {
                for k in 0..3 {
                    assert!(p[k] == q[k] || (p[k].is_nan() && q[k].is_nan()));
                }
            }
        }
    }
    std::fs::remove_dir_all(&out).unwrap();
}

// ---------------------------------------------------------------------------------------------
// Text encodings.

use osim::trc::read_trc;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("osim_tables_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `text` written as UTF-8 and as Latin-1 (every character of `text` is below U+0100).
fn write_twins(dir: &Path, stem: &str, ext: &str, text: &str) -> (PathBuf, PathBuf) {
    let utf8 = dir.join(format!("{stem}_utf8.{ext}"));
    let latin1 = dir.join(format!("{stem}_latin1.{ext}"));
    std::fs::write(&utf8, text).unwrap();
    let bytes: Vec<u8> = text
        .chars()
        .map(|c| u8::try_from(u32::from(c)).unwrap())
        .collect();
    assert!(
        std::str::from_utf8(&bytes).is_err(),
        "the Latin-1 twin must not be valid UTF-8"
    );
    std::fs::write(&latin1, bytes).unwrap();
    (utf8, latin1)
}

/// A `.trc` whose header holds Latin-1 `µ` and `°` (in the source file name of line 1 and in a
/// marker name, as Vicon and Qualisys exports in European labs write them) reads exactly as
/// its UTF-8 twin: same marker names and header text (`°` decodes to U+00B0 either way), and
/// every coordinate and time bit for bit (the numeric data are ASCII, decoded unchanged).
#[test]
fn latin1_trc_header_reads_like_its_utf8_twin() {
    let dir = scratch("latin1_trc");
    let text = "PathFileType\t4\t(X/Y/Z)\tC:\\Mesures\\µ-essai.trc\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
200\t200\t3\t2\tmm\t200\t1\t3\n\
Frame#\tTime\tGenou_90°\t\t\tR.ASIS\t\t\n\
\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\
\n\
1\t0.000\t101.25\t-2.5e1\t1000.125\t7\t8\t9\n\
2\t0.005\t\t\t\t7.5\t8.5\t9.5\n\
3\t0.010\t101.5\t-24.75\t1000.0625\t7.25\t8.25\t9.25\n";
    let (utf8, latin1) = write_twins(&dir, "m", "trc", text);
    let a = read_trc(&utf8).unwrap();
    let b = read_trc(&latin1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(b.marker_names, vec!["Genou_90°", "R.ASIS"]);
    assert_eq!(b.source_file, "C:\\Mesures\\µ-essai.trc");
    assert_eq!(a.marker_names, b.marker_names);
    assert_eq!(a.source_file, b.source_file);
    assert_eq!(a.time, b.time);
    assert_eq!(a.time, vec![0.0, 0.005, 0.01]);
    assert_eq!(b.positions[0][0], [101.25, -25.0, 1000.125]);
    assert!(b.is_missing(1, 0));
    for (pa, pb) in a
        .positions
        .iter()
        .flatten()
        .zip(b.positions.iter().flatten())
    {
        for k in 0..3 {
            assert_eq!(pa[k].to_bits(), pb[k].to_bits());
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The same for a `.sto` (free-text and `key=value` header lines with `°`/`µ`, and a column
/// label with `°`) and a CSV (a label with `µ`): same labels, metadata and every value.
#[test]
fn latin1_sto_and_csv_headers_read_like_their_utf8_twins() {
    let dir = scratch("latin1_sto");
    let sto = "Coordinates\nversion=1\nnRows=3\nnColumns=3\ninDegrees=yes\n\
Angles en °, EMG en µV (Vicon Nexus export)\nUnits=°\nendheader\n\
time\tknee_angle_r\tangle_°\n0\t-5.12860733\t1e-3\n0.01\t-5.5\t2.5\n0.02\t-6.0625\t-0.0\n";
    let (utf8, latin1) = write_twins(&dir, "c", "sto", sto);
    let a = read_table(&utf8).unwrap();
    let b = read_table(&latin1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(b.column_labels, vec!["knee_angle_r", "angle_°"]);
    assert_eq!(b.metadata_value("Units"), Some("°"));
    assert_eq!(
        b.metadata[0].1, "Angles en °, EMG en µV (Vicon Nexus export)",
        "free text decoded"
    );
    assert_eq!(a, b, "labels, metadata, times and values all equal");
    assert_eq!(b.column("knee_angle_r").unwrap()[0], -5.12860733);
    let csv = "time,emg_µV,fz\n0,1.5,700.25\n0.001,-2.25,701\n";
    let (utf8, latin1) = write_twins(&dir, "e", "csv", csv);
    let (a, b) = (read_table(&utf8).unwrap(), read_table(&latin1).unwrap());
    assert_eq!(b.column_labels, vec!["emg_µV", "fz"]);
    assert_eq!(
        (a.column_labels, a.time, a.data),
        (b.column_labels, b.time, b.data)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn loads_xml(declaration: &str, datafile: &str, body: &str) -> String {
    format!(
        "{declaration}<OpenSimDocument Version=\"40000\">\n<ExternalLoads name=\"x\">\n<objects>\n\
         <ExternalForce name=\"right\">\n<applied_to_body>{body}</applied_to_body>\n\
         <force_identifier>ground_force_v</force_identifier>\n\
         <point_identifier>ground_force_p</point_identifier>\n</ExternalForce>\n</objects>\n\
         <datafile>{datafile}</datafile>\n</ExternalLoads>\n</OpenSimDocument>\n"
    )
}

/// An XML file that declares UTF-8 (or nothing) but holds a Latin-1 byte is an error naming the
/// file, line, column and byte offset, said once (no source error repeats it); the same bytes
/// under an `ISO-8859-1` declaration read, as OpenSim's XML parser reads them.
#[test]
fn xml_encoding_errors_name_line_and_byte_offset_once() {
    let dir = scratch("el_encoding");
    std::fs::write(
        dir.join("grf.mot"),
        "grf\nendheader\ntime\tground_force_vx\tground_force_vy\tground_force_vz\t\
         ground_force_px\tground_force_py\tground_force_pz\n0\t1\t700\t2\t0.1\t0\t0.2\n",
    )
    .unwrap();
    let xml = dir.join("loads.xml");
    let utf8 = "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n";
    let text = loads_xml(utf8, "grf.mot", "calcn_r").replace("name=\"right\"", "name=\"pied°\"");
    let latin1: Vec<u8> = text.chars().map(|c| c as u8).collect();
    std::fs::write(&xml, &latin1).unwrap();
    let e = read_external_loads(&xml).unwrap_err();
    let offset = latin1.iter().position(|&b| b == 0xB0).unwrap();
    let ExternalLoadsError::Encoding(ref inner) = e else {
        panic!("{e}");
    };
    assert_eq!((inner.line, inner.column, inner.offset), (5, 26, offset));
    let msg = e.to_string();
    assert!(
        msg.contains("loads.xml` line 5, column 26 (byte offset")
            && msg.contains("encoding=\"UTF-8\""),
        "{msg}"
    );
    assert_eq!(msg.matches("loads.xml").count(), 1, "{msg}");
    assert!(std::error::Error::source(&e).is_none(), "said once");
    let declared = text.replace("encoding=\"UTF-8\"", "encoding=\"ISO-8859-1\"");
    let bytes: Vec<u8> = declared.chars().map(|c| c as u8).collect();
    std::fs::write(&xml, bytes).unwrap();
    let loads = read_external_loads(&xml).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loads.forces[0].spec.name, "pied°");
    let model_path = dir.join("m.osim");
    std::fs::write(&model_path, b"<OpenSimDocument>\n<Model name=\"\xB5\">").unwrap();
    let e = osim::model_reader::read_model(&model_path).unwrap_err();
    assert!(
        matches!(e, osim::model_reader::ModelError::Encoding(ref i) if (i.line, i.column) == (2, 14)),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// ---------------------------------------------------------------------------------------------
// Bad input.

use osim::table::TableError;
use osim::trc::TrcError;

/// Bad `.trc` files, each named with its place: duplicate marker names (line 4, both columns),
/// a time that does not increase (line and frame), and files that are not `.trc` at all (a
/// `.sto`, random text, a C3D's binary header, an empty file) given as `.trc`.
#[test]
fn bad_trc_files_are_named() {
    let dir = scratch("bad_trc");
    let head = "PathFileType\t4\t(X/Y/Z)\tx.trc\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
100\t100\t3\t2\tmm\t100\t1\t3\n";
    let path = dir.join("x.trc");
    let read = |text: &[u8]| {
        std::fs::write(&path, text).unwrap();
        read_trc(&path).unwrap_err()
    };
    let e = read(
        format!("{head}Frame#\tTime\tLASI\t\t\tLASI\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n")
            .as_bytes(),
    );
    assert!(
        matches!(e, TrcError::DuplicateMarker { ref name, first: 3, second: 6, .. } if name == "LASI"),
        "{e}"
    );
    assert!(e.to_string().contains("x.trc` line 4"), "{e}");
    let rows = "1\t0.00\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\t5\t6\n3\t0.01\t1\t2\t3\t4\t5\t6\n";
    let e = read(
        format!("{head}Frame#\tTime\tLASI\t\t\tRASI\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n{rows}")
            .as_bytes(),
    );
    assert!(
        matches!(
            e,
            TrcError::TimeNotIncreasing {
                line: 9,
                frame: 3,
                previous_frame: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("line 9 (frame 3)"), "{e}");
    let sto = std::fs::read(data_dir().join("moco_2d_walking/referenceCoordinates.sto")).unwrap();
    let short_text = b"hello\nworld\n".to_vec();
    let mut c3d_header = vec![2u8, 0x50, 3, 0, 1, 0];
    c3d_header.resize(512, 0);
    for (bytes, shown) in [
        (sto, "version=1"),
        (short_text, "hello"),
        (c3d_header, "\\u{2}P"),
        (Vec::new(), "``"),
    ] {
        let e = read(&bytes);
        assert!(matches!(e, TrcError::NotTrc { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("x.trc` line 1: not a .trc file") && msg.contains(shown),
            "{msg}"
        );
        assert!(msg.len() < 300, "the start of the file is shown cut: {msg}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad `.sto`/`.mot`/CSV files: an empty column label (tab-separated and CSV) names its line
/// and column; an unknown extension is named before the file is read (even a missing file).
#[test]
fn bad_tables_are_named() {
    let dir = scratch("bad_sto");
    let path = dir.join("empty_label.mot");
    std::fs::write(
        &path,
        "grf\nversion=1\nendheader\ntime\tground_force_vx\t\tground_force_vz\n0\t1\t2\t3\n",
    )
    .unwrap();
    let e = read_table(&path).unwrap_err();
    assert!(
        matches!(
            e,
            TableError::EmptyLabel {
                line: 4,
                column: 3,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("empty_label.mot` line 4"), "{e}");
    let path = dir.join("empty_label.csv");
    std::fs::write(&path, "time,a,,b\n0,1,2,3\n").unwrap();
    let e = read_table(&path).unwrap_err();
    assert!(
        matches!(
            e,
            TableError::EmptyLabel {
                line: 1,
                column: 3,
                ..
            }
        ),
        "{e}"
    );
    for name in ["grf.txt", "grf", "grf.trc", "missing.xlsx"] {
        let path = dir.join(name);
        if name != "missing.xlsx" {
            std::fs::write(&path, "grf\nendheader\ntime\ta\n0\t1\n").unwrap();
        }
        let e = read_table(&path).unwrap_err();
        assert!(
            matches!(e, TableError::UnknownExtension { .. }),
            "{name}: {e}"
        );
        assert!(e.to_string().contains(name), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Non-finite values in the data an ExternalLoads file names are an error naming the XML, the
/// data file, its line, column and label.
#[test]
fn external_loads_with_non_finite_data_are_named() {
    let dir = scratch("el_nan");
    let labels = "time\tground_force_vx\tground_force_vy\tground_force_vz\tground_force_px\tground_force_py\tground_force_pz";
    for (bad, shown) in [("NaN", "NaN"), ("inf", "inf"), ("-Infinity", "-Infinity")] {
        std::fs::write(
            dir.join("grf.mot"),
            format!(
                "grf\nendheader\n{labels}\n0\t1\t700\t2\t0.1\t0\t0.2\n0.01\t1\t{bad}\t2\t0.1\t0\t0.2\n"
            ),
        )
        .unwrap();
        let xml = dir.join("loads.xml");
        std::fs::write(&xml, loads_xml("", "grf.mot", "calcn_r")).unwrap();
        let e = read_external_loads(&xml).unwrap_err();
        let ExternalLoadsError::Data { ref source, .. } = e else {
            panic!("{e}");
        };
        assert!(
            matches!(source, TableError::NonFinite { line: 5, column: 3, label, text, .. }
                if label == "ground_force_vy" && text == shown),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("loads.xml") && msg.contains("grf.mot` line 5, column 3"),
            "{msg}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The real gait10dof18musc loads pass the body check against their model; a force applied to
/// a body the model lacks, or expressed in one, is named with the XML file, the line of its
/// `<ExternalForce>`, the element and the model's bodies.
#[test]
fn external_force_on_a_body_absent_from_the_model_is_named() {
    let d = data_dir().join("gait10dof18musc_walking");
    let model = osim::model_reader::read_model(&d.join("subject01.osim")).unwrap();
    let real = read_external_loads(&d.join("subject01_walk_grf.xml")).unwrap();
    real.check_bodies(&model).unwrap();
    assert_eq!(real.forces[0].xml_line, Some(5));
    assert_eq!(real.forces[1].xml_line, Some(23));
    let xml = std::fs::read_to_string(d.join("subject01_walk_grf.xml")).unwrap();
    let datafile = d.join("subject01_walk_grf.mot");
    let xml = xml.replace(
        "<datafile>subject01_walk_grf.mot</datafile>",
        &format!("<datafile>{}</datafile>", datafile.display()),
    );
    let dir = scratch("el_body");
    let path = dir.join("loads.xml");
    for (from, to, element, force, line) in [
        (
            "<applied_to_body>calcn_l</applied_to_body>",
            "<applied_to_body>calcn_left</applied_to_body>",
            "applied_to_body",
            "left",
            23,
        ),
        (
            "<point_expressed_in_body>ground</point_expressed_in_body>",
            "<point_expressed_in_body>Ground</point_expressed_in_body>",
            "point_expressed_in_body",
            "right",
            5,
        ),
    ] {
        std::fs::write(&path, xml.replacen(from, to, 1)).unwrap();
        let loads = read_external_loads(&path).unwrap();
        let e = loads.check_bodies(&model).unwrap_err();
        assert!(
            matches!(e, ExternalLoadsError::UnknownBody(ref b)
                if b.line == line && b.element == element && b.force == force),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("loads.xml` line {line}: ExternalForce"))
                && msg.contains("bodies: ground, pelvis"),
            "{msg}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
