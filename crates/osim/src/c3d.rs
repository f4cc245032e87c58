//! C3D reader: parameters, 3D points, analog channels, force platforms (types 2, 3 and 4) and
//! their conversion to ground reaction force, centre of pressure and free moment.
//!
//! Format (c3d.org, "The C3D File Format User Guide"): 512-byte blocks; block 1 is the header
//! (16-bit words: parameter block, point count, analog values per frame, first/last frame,
//! scale, data start block, analog samples per frame, frame rate); the parameter section starts
//! with the processor type (84 Intel, 85 DEC, 86 MIPS); data frames hold `(x, y, z, residual)` per
//! point then the analog samples, as `i16` (scale > 0) or `f32` (scale < 0).

use crate::table::{Table, TableError};
use crate::trc::{format_trc, LengthUnit, MarkerTable};
use std::path::{Path, PathBuf};

const BLOCK: usize = 512;

/// Options of the force-plate conversion.
#[derive(Debug, Clone, PartialEq)]
pub struct PlateSettings {
    /// Below this vertical force (N) the centre of pressure is undefined (division by `Fz`); the
    /// wrench is then reported at the plate's surface centre with the full moment as torque (an
    /// equivalent wrench, not a free moment). Default 10 N.
    pub cop_min_force_n: f64,
    /// The C3D format does not fix the sign of the force signals. By default the signals, rotated
    /// into lab axes, are taken as the force on the subject, as in Vicon files (the Dorn static
    /// trial gives +746 N upward for a standing subject). Set this for files whose signals are
    /// the action on the plate; the wrench is then negated.
    pub signals_are_action_on_plate: bool,
}

impl Default for PlateSettings {
    fn default() -> Self {
        PlateSettings {
            cop_min_force_n: 10.0,
            signals_are_action_on_plate: false,
        }
    }
}

/// Byte order / float format, from the parameter section's fourth byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// 84: little-endian IEEE.
    Intel,
    /// 85: little-endian integers, VAX F floats.
    Dec,
    /// 86: big-endian IEEE.
    Mips,
}

/// A parameter's values in the stored type. Character parameters become one string per
/// column (trailing blanks trimmed).
#[derive(Debug, Clone, PartialEq)]
pub enum ParameterValue {
    Char(Vec<String>),
    Byte(Vec<u8>),
    Int(Vec<i16>),
    Float(Vec<f32>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub group: String,
    pub name: String,
    pub dimensions: Vec<usize>,
    pub value: ParameterValue,
}

impl Parameter {
    /// Numeric values as `f64` (integers widened; `None` for characters).
    pub fn numbers(&self) -> Option<Vec<f64>> {
        match &self.value {
            ParameterValue::Char(_) => None,
            ParameterValue::Byte(v) => Some(v.iter().map(|&x| x as f64).collect()),
            ParameterValue::Int(v) => Some(v.iter().map(|&x| x as f64).collect()),
            ParameterValue::Float(v) => Some(v.iter().map(|&x| x as f64).collect()),
        }
    }

    pub fn strings(&self) -> Option<&[String]> {
        match &self.value {
            ParameterValue::Char(v) => Some(v),
            _ => None,
        }
    }
}

/// One force platform from the `FORCE_PLATFORM` group (lengths in `POINT:UNITS`).
#[derive(Debug, Clone, PartialEq)]
pub struct ForcePlate {
    /// 1-based plate number (column prefix `N_` in the forces table).
    pub number: usize,
    pub plate_type: i32,
    /// Corners in lab axes, numbered by plate quadrant: +x+y, −x+y, −x−y, +x−y.
    pub corners: [[f64; 3]; 4],
    /// `ORIGIN`: from the plate's measurement origin to the surface centre, plate axes. A positive
    /// z (old AMTI convention, common in Vicon files) is negated, as Visual3D and BTK do.
    pub origin: [f64; 3],
    /// 0-based analog channel of each plate signal (6 for types 2 and 4, 8 for type 3).
    pub channels: Vec<usize>,
    /// Type 4 calibration matrix, row-major (`[F; M] = C · signals`).
    pub cal_matrix: Option<[[f64; 6]; 6]>,
}

/// Ground reaction wrench of one plate, at the analog rate, in lab axes, SI units (N, m, N·m):
/// the force the plate applies to the subject, the centre of pressure on the plate surface, and
/// the free moment about the vertical plate axis (OpenSim's `ground_force_v/p`, `ground_torque`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlateWrench {
    pub number: usize,
    pub time: Vec<f64>,
    pub force: Vec<[f64; 3]>,
    pub cop: Vec<[f64; 3]>,
    pub torque: Vec<[f64; 3]>,
}

/// A C3D file's contents. Points are in `point_units` (as stored); `NaN` marks invalid points.
#[derive(Debug, Clone, PartialEq)]
pub struct C3d {
    /// The file read (named in errors).
    pub source: PathBuf,
    pub processor: Processor,
    pub parameters: Vec<Parameter>,
    pub point_labels: Vec<String>,
    pub point_units: String,
    pub point_rate_hz: f64,
    pub first_frame: usize,
    /// `points[frame][point]`.
    pub points: Vec<Vec<[f64; 3]>>,
    /// `residuals[frame][point]` in point units; negative for an invalid point.
    pub residuals: Vec<Vec<f64>>,
    pub analog_labels: Vec<String>,
    pub analog_units: Vec<String>,
    pub analog_rate_hz: f64,
    /// `analog[sample][channel]`, scaled: `(raw − OFFSET) · SCALE · GEN_SCALE`.
    pub analog: Vec<Vec<f64>>,
    pub force_plates: Vec<ForcePlate>,
}

#[derive(Debug, thiserror::Error)]
pub enum C3dError {
    #[error("failed to read `{path}`: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("failed to write `{path}`: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("`{path}`: not a C3D file (header byte 2 is {found}, expected 80)")]
    NotC3d { path: PathBuf, found: u8 },
    #[error("`{path}`: unknown processor type {found} (expected 84 Intel, 85 DEC or 86 MIPS)")]
    UnknownProcessor { path: PathBuf, found: u8 },
    #[error("`{path}`: truncated: {what} needs bytes up to {needed} but the file has {len}")]
    Truncated {
        path: PathBuf,
        what: String,
        needed: usize,
        len: usize,
    },
    #[error("`{path}`: malformed parameter section at byte {offset}: {what}")]
    BadParameter {
        path: PathBuf,
        offset: usize,
        what: String,
    },
    #[error("`{path}`: parameter {group}:{name} {what}")]
    BadValue {
        path: PathBuf,
        group: String,
        name: String,
        what: String,
    },
    #[error("`{path}`: force plate {plate}: {what}")]
    Plate {
        path: PathBuf,
        plate: usize,
        what: String,
    },
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Trc(#[from] crate::trc::TrcError),
}

/// A lab → OpenSim axes change: rotations about the fixed lab axes, applied in order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LabRotation {
    pub steps: Vec<(Axis, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RotationSpecError {
    #[error("rotation `{item}` (item {index}): expected AXIS:DEGREES, e.g. `z:-90`")]
    MissingColon { item: String, index: usize },
    #[error("rotation `{item}` (item {index}): axis must be x, y or z")]
    BadAxis { item: String, index: usize },
    #[error("rotation `{item}` (item {index}): `{angle}` is not a finite angle in degrees")]
    BadAngle {
        item: String,
        index: usize,
        angle: String,
    },
}

impl LabRotation {
    /// Parses `AXIS:DEG[,AXIS:DEG…]` (e.g. `z:-90,x:-90`); an empty string is the identity.
    pub fn parse(spec: &str) -> Result<Self, RotationSpecError> {
        let mut steps = Vec::new();
        for (i, item) in spec.split(',').map(str::trim).enumerate() {
            if item.is_empty() && spec.trim().is_empty() {
                break;
            }
            let index = i + 1;
            let (axis, angle) = item
                .split_once(':')
                .ok_or(RotationSpecError::MissingColon {
                    item: item.to_string(),
                    index,
                })?;
            let axis = match axis.trim().to_ascii_lowercase().as_str() {
                "x" => Axis::X,
                "y" => Axis::Y,
                "z" => Axis::Z,
                _ => {
                    return Err(RotationSpecError::BadAxis {
                        item: item.to_string(),
                        index,
                    })
                }
            };
            let deg: f64 = angle
                .trim()
                .parse()
                .ok()
                .filter(|d: &f64| d.is_finite())
                .ok_or(RotationSpecError::BadAngle {
                    item: item.to_string(),
                    index,
                    angle: angle.to_string(),
                })?;
            steps.push((axis, deg));
        }
        Ok(LabRotation { steps })
    }

    /// The matrix `R` with `p_opensim = R · p_lab`: `R = R_n ⋯ R_1` (fixed axes, in order).
    /// Multiples of 90° give exact 0/±1 entries so a pure axis permutation loses no digits.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let mut r = IDENTITY;
        for &(axis, deg) in &self.steps {
            let (s, c) = exact_sin_cos(deg);
            let step = match axis {
                Axis::X => [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]],
                Axis::Y => [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
                Axis::Z => [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            };
            r = mat_mul(&step, &r);
        }
        r
    }
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn exact_sin_cos(deg: f64) -> (f64, f64) {
    let q = deg / 90.0;
    if q == q.round() {
        match (q.round() as i64).rem_euclid(4) {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (0.0, -1.0),
            _ => (-1.0, 0.0),
        }
    } else {
        deg.to_radians().sin_cos()
    }
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn mat_vec(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalized(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    (n > 0.0 && n.is_finite()).then(|| a.map(|x| x / n))
}

/// Little reader over the file bytes that knows the processor's number formats.
struct Bytes<'a> {
    b: &'a [u8],
    proc: Processor,
    path: &'a Path,
}

impl Bytes<'_> {
    fn need(&self, end: usize, what: &str) -> Result<(), C3dError> {
        if end > self.b.len() {
            return Err(C3dError::Truncated {
                path: self.path.to_path_buf(),
                what: what.to_string(),
                needed: end,
                len: self.b.len(),
            });
        }
        Ok(())
    }
    fn i16(&self, at: usize) -> i16 {
        let x = [self.b[at], self.b[at + 1]];
        match self.proc {
            Processor::Mips => i16::from_be_bytes(x),
            _ => i16::from_le_bytes(x),
        }
    }
    fn u16(&self, at: usize) -> u16 {
        self.i16(at) as u16
    }
    fn f32(&self, at: usize) -> f32 {
        let x = [self.b[at], self.b[at + 1], self.b[at + 2], self.b[at + 3]];
        match self.proc {
            Processor::Intel => f32::from_le_bytes(x),
            Processor::Mips => f32::from_be_bytes(x),
            // VAX F: 16-bit words swapped, exponent bias 128 with hidden bit at 0.5, i.e. the
            // word-swapped IEEE bit pattern equals 4 × the value.
            Processor::Dec => f32::from_le_bytes([x[2], x[3], x[0], x[1]]) / 4.0,
        }
    }
}

/// Reads a C3D file.
pub fn read_c3d(path: &Path) -> Result<C3d, C3dError> {
    let bytes = std::fs::read(path).map_err(|source| C3dError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_c3d(&bytes, path)
}

/// Parses C3D bytes; `path` is used in messages only.
pub fn parse_c3d(bytes: &[u8], path: &Path) -> Result<C3d, C3dError> {
    let p = || path.to_path_buf();
    let mut r = Bytes {
        b: bytes,
        proc: Processor::Intel,
        path,
    };
    r.need(BLOCK, "the header block")?;
    if bytes[1] != 0x50 {
        return Err(C3dError::NotC3d {
            path: p(),
            found: bytes[1],
        });
    }
    let param_start = (bytes[0] as usize).max(1).saturating_sub(1) * BLOCK;
    r.need(param_start + 4, "the parameter section header")?;
    r.proc = match bytes[param_start + 3] {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Mips,
        found => return Err(C3dError::UnknownProcessor { path: p(), found }),
    };
    let n_param_blocks = bytes[param_start + 2] as usize;
    let param_end = (param_start + n_param_blocks.max(1) * BLOCK).min(bytes.len());
    let parameters = parse_parameters(&r, param_start + 4, param_end)?;

    let n_points = r.u16(2) as usize;
    let analog_per_frame = r.u16(4) as usize;
    let first_frame = r.u16(6) as usize;
    let last_frame = r.u16(8) as usize;
    let scale = r.f32(12) as f64;
    let data_start = (r.u16(16) as usize).max(1);
    let header_rate = r.f32(20) as f64;
    let n_frames = (last_frame + 1).saturating_sub(first_frame.max(1));

    let find = |g: &str, n: &str| {
        parameters
            .iter()
            .find(|q| q.group.eq_ignore_ascii_case(g) && q.name.eq_ignore_ascii_case(n))
    };
    let num = |g: &str, n: &str| find(g, n).and_then(|q| q.numbers());
    let strings = |g: &str, n: &str| -> Vec<String> {
        let mut v: Vec<String> = find(g, n)
            .and_then(|q| q.strings().map(<[String]>::to_vec))
            .unwrap_or_default();
        for k in 2.. {
            match find(g, &format!("{n}{k}")).and_then(|q| q.strings()) {
                Some(more) => v.extend_from_slice(more),
                None => break,
            }
        }
        v
    };

    let point_rate_hz = num("POINT", "RATE")
        .and_then(|v| v.first().copied())
        .filter(|&x| x > 0.0)
        .unwrap_or(header_rate);
    if point_rate_hz.is_nan() || point_rate_hz <= 0.0 {
        return Err(C3dError::BadValue {
            path: p(),
            group: "POINT".into(),
            name: "RATE".into(),
            what: format!("is {point_rate_hz}, not a positive frame rate"),
        });
    }
    let point_scale = num("POINT", "SCALE")
        .and_then(|v| v.first().copied())
        .unwrap_or(scale);
    let is_float = scale < 0.0;
    // Points without a label are named `*N`, as unlabelled trajectories, and so dropped from
    // `.trc` output.
    let mut point_labels = strings("POINT", "LABELS");
    point_labels.truncate(n_points);
    for i in point_labels.len()..n_points {
        point_labels.push(format!("*{}", i + 1));
    }
    let point_units = find("POINT", "UNITS")
        .and_then(|q| q.strings())
        .and_then(|s| s.first().cloned())
        .unwrap_or_else(|| "mm".into());

    let n_analog = if analog_per_frame == 0 {
        0
    } else {
        num("ANALOG", "USED")
            .and_then(|v| v.first().copied())
            .filter(|&x| x >= 1.0)
            .map(|x| x as usize)
            .ok_or_else(|| C3dError::BadValue {
                path: p(),
                group: "ANALOG".into(),
                name: "USED".into(),
                what: format!(
                    "is missing or zero, but the header stores {analog_per_frame} analog values per frame"
                ),
            })?
    };
    let samples_per_frame = if n_analog == 0 {
        0
    } else if (analog_per_frame / n_analog) * n_analog != analog_per_frame {
        return Err(C3dError::BadValue {
            path: p(),
            group: "ANALOG".into(),
            name: "USED".into(),
            what: format!(
                "is {n_analog}, which does not divide the header's {analog_per_frame} analog values per frame"
            ),
        });
    } else {
        analog_per_frame / n_analog
    };
    let analog_rate_hz = num("ANALOG", "RATE")
        .and_then(|v| v.first().copied())
        .filter(|&x| x > 0.0)
        .unwrap_or(point_rate_hz * samples_per_frame as f64);
    let per_channel = |name: &str, default: f64| -> Vec<f64> {
        let mut v = num("ANALOG", name).unwrap_or_default();
        v.resize(n_analog.max(v.len()), default);
        v
    };
    let analog_scale = per_channel("SCALE", 1.0);
    let mut analog_offset = per_channel("OFFSET", 0.0);
    let gen_scale = num("ANALOG", "GEN_SCALE")
        .and_then(|v| v.first().copied())
        .unwrap_or(1.0);
    let unsigned = find("ANALOG", "FORMAT")
        .and_then(|q| q.strings())
        .and_then(|s| s.first())
        .is_some_and(|s| s.eq_ignore_ascii_case("UNSIGNED"));
    if unsigned {
        // Offsets of unsigned data are stored as i16 but mean u16.
        for o in &mut analog_offset {
            if *o < 0.0 {
                *o += 65536.0;
            }
        }
    }
    let mut analog_labels = strings("ANALOG", "LABELS");
    analog_labels.resize(n_analog, String::new());
    let mut analog_units = strings("ANALOG", "UNITS");
    analog_units.resize(n_analog, String::new());

    let word = if is_float { 4 } else { 2 };
    let frame_bytes = (4 * n_points + samples_per_frame * n_analog) * word;
    let data_at = (data_start - 1) * BLOCK;
    r.need(
        data_at + frame_bytes * n_frames,
        &format!("{n_frames} frames of {n_points} points and {analog_per_frame} analog values"),
    )?;
    let value = |at: usize| -> f64 {
        if is_float {
            r.f32(at) as f64
        } else {
            r.i16(at) as f64
        }
    };
    let analog_raw = |at: usize| -> f64 {
        if is_float {
            r.f32(at) as f64
        } else if unsigned {
            r.u16(at) as f64
        } else {
            r.i16(at) as f64
        }
    };
    let abs_scale = point_scale.abs();
    let mut points = Vec::with_capacity(n_frames);
    let mut residuals = Vec::with_capacity(n_frames);
    let mut analog = Vec::with_capacity(n_frames * samples_per_frame);
    for f in 0..n_frames {
        let base = data_at + f * frame_bytes;
        let mut frame = Vec::with_capacity(n_points);
        let mut res = Vec::with_capacity(n_points);
        for k in 0..n_points {
            let at = base + 4 * k * word;
            let xyz = [value(at), value(at + word), value(at + 2 * word)];
            let w = value(at + 3 * word);
            // Fourth word: camera mask (high byte) and residual (low byte); negative = invalid.
            let w16 = w.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16;
            if w16 < 0 {
                frame.push([f64::NAN; 3]);
                res.push(-1.0);
            } else {
                let s = if is_float { 1.0 } else { abs_scale };
                frame.push(xyz.map(|x| x * s));
                res.push((w16 & 0xff) as f64 * abs_scale);
            }
        }
        points.push(frame);
        residuals.push(res);
        let abase = base + 4 * n_points * word;
        for s in 0..samples_per_frame {
            let row: Vec<f64> = (0..n_analog)
                .map(|c| {
                    let raw = analog_raw(abase + (s * n_analog + c) * word);
                    (raw - analog_offset[c]) * analog_scale[c] * gen_scale
                })
                .collect();
            analog.push(row);
        }
    }

    let force_plates = parse_force_plates(&parameters, path)?;
    Ok(C3d {
        source: p(),
        processor: r.proc,
        parameters,
        point_labels,
        point_units,
        point_rate_hz,
        first_frame: first_frame.max(1),
        points,
        residuals,
        analog_labels,
        analog_units,
        analog_rate_hz,
        analog,
        force_plates,
    })
}

fn parse_parameters(r: &Bytes, start: usize, end: usize) -> Result<Vec<Parameter>, C3dError> {
    let bad = |offset: usize, what: &str| C3dError::BadParameter {
        path: r.path.to_path_buf(),
        offset,
        what: what.to_string(),
    };
    let mut groups: Vec<(i8, String)> = Vec::new();
    let mut raw: Vec<(i8, String, Vec<usize>, ParameterValue)> = Vec::new();
    let mut at = start;
    while at + 2 <= end {
        let name_len = (r.b[at] as i8).unsigned_abs() as usize;
        let id = r.b[at + 1] as i8;
        if name_len == 0 || id == 0 {
            break;
        }
        let name_end = at + 2 + name_len;
        if name_end + 2 > end {
            return Err(bad(at, "record runs past the parameter section"));
        }
        let name = String::from_utf8_lossy(&r.b[at + 2..name_end])
            .trim()
            .to_string();
        let next = r.i16(name_end) as isize;
        let body = name_end + 2;
        if id < 0 {
            groups.push((-id, name));
        } else {
            if body + 2 > end {
                return Err(bad(
                    at,
                    &format!("parameter `{name}` header runs past the section"),
                ));
            }
            let kind = r.b[body] as i8;
            let nd = r.b[body + 1] as usize;
            if body + 2 + nd > end {
                return Err(bad(
                    at,
                    &format!("parameter `{name}` dimensions run past the section"),
                ));
            }
            let dims: Vec<usize> = r.b[body + 2..body + 2 + nd]
                .iter()
                .map(|&d| d as usize)
                .collect();
            let count: usize = dims.iter().product();
            let data = body + 2 + nd;
            let size = kind.unsigned_abs() as usize;
            if !matches!(kind, -1 | 1 | 2 | 4) {
                return Err(bad(at, &format!("parameter `{name}` has data type {kind}")));
            }
            if data + size * count > end {
                return Err(bad(
                    at,
                    &format!("parameter `{name}` data runs past the section"),
                ));
            }
            let value = match kind {
                -1 => {
                    let bytes = &r.b[data..data + count];
                    let width = dims.first().copied().unwrap_or(1).max(1);
                    // Character parameters as the text tables: UTF-8, else Latin-1 (Vicon's
                    // `µV` analog units), see `crate::text`.
                    let text = |s: &[u8]| {
                        crate::text::decode_utf8_or_latin1(s.to_vec())
                            .trim_end_matches([' ', '\0'])
                            .trim()
                            .to_string()
                    };
                    if dims.len() <= 1 {
                        ParameterValue::Char(vec![text(bytes)])
                    } else {
                        ParameterValue::Char(bytes.chunks(width).map(text).collect())
                    }
                }
                1 => ParameterValue::Byte(r.b[data..data + count].to_vec()),
                2 => ParameterValue::Int((0..count).map(|i| r.i16(data + 2 * i)).collect()),
                _ => ParameterValue::Float((0..count).map(|i| r.f32(data + 4 * i)).collect()),
            };
            raw.push((id, name, dims, value));
        }
        if next == 0 {
            break;
        }
        let to = name_end as isize + next;
        if to <= at as isize {
            return Err(bad(at, "offset to the next record points backwards"));
        }
        at = to as usize;
    }
    Ok(raw
        .into_iter()
        .map(|(id, name, dimensions, value)| Parameter {
            group: groups
                .iter()
                .find(|(g, _)| *g == id)
                .map(|(_, n)| n.clone())
                .unwrap_or_else(|| format!("GROUP{id}")),
            name,
            dimensions,
            value,
        })
        .collect())
}

/// Plates as described; whether their channels hold data is checked when a wrench is computed,
/// so that a plate without data does not prevent reading the markers.
fn parse_force_plates(parameters: &[Parameter], path: &Path) -> Result<Vec<ForcePlate>, C3dError> {
    let find = |n: &str| {
        parameters.iter().find(|q| {
            q.group.eq_ignore_ascii_case("FORCE_PLATFORM") && q.name.eq_ignore_ascii_case(n)
        })
    };
    let bad = |name: &str, what: String| C3dError::BadValue {
        path: path.to_path_buf(),
        group: "FORCE_PLATFORM".into(),
        name: name.into(),
        what,
    };
    let used = find("USED")
        .and_then(|q| q.numbers())
        .and_then(|v| v.first().copied())
        .unwrap_or(0.0) as usize;
    if used == 0 {
        return Ok(Vec::new());
    }
    let get = |name: &str, per_plate: usize| -> Result<Vec<f64>, C3dError> {
        let v = find(name)
            .and_then(|q| q.numbers())
            .ok_or_else(|| bad(name, "is missing or not numeric".into()))?;
        if v.len() < per_plate * used {
            return Err(bad(
                name,
                format!(
                    "has {} values, need {} for {used} plates",
                    v.len(),
                    per_plate * used
                ),
            ));
        }
        Ok(v)
    };
    let types = get("TYPE", 1)?;
    let corners = get("CORNERS", 12)?;
    let origin = get("ORIGIN", 3)?;
    let channel_param = find("CHANNEL").ok_or_else(|| bad("CHANNEL", "is missing".into()))?;
    let channels = channel_param
        .numbers()
        .ok_or_else(|| bad("CHANNEL", "is not numeric".into()))?;
    let rows = channel_param
        .dimensions
        .first()
        .copied()
        .unwrap_or(6)
        .max(1);
    let cal = find("CAL_MATRIX")
        .and_then(|q| q.numbers())
        .unwrap_or_default();
    let mut plates = Vec::with_capacity(used);
    for k in 0..used {
        let plate_type = types[k] as i32;
        let n_ch = match plate_type {
            2 | 4 => 6,
            3 => 8,
            _ => {
                return Err(C3dError::Plate {
                    path: path.to_path_buf(),
                    plate: k + 1,
                    what: format!("type {plate_type} is not supported (types 2, 3, 4 are)"),
                })
            }
        };
        if rows < n_ch || channels.len() < rows * (k + 1) {
            return Err(bad(
                "CHANNEL",
                format!("does not list {n_ch} channels for plate {}", k + 1),
            ));
        }
        let mut ch = Vec::with_capacity(n_ch);
        for &c in &channels[rows * k..rows * k + n_ch] {
            if c < 1.0 {
                return Err(bad(
                    "CHANNEL",
                    format!(
                        "lists channel {c} for plate {} (channels are 1-based)",
                        k + 1
                    ),
                ));
            }
            ch.push(c as usize - 1);
        }
        let c = &corners[12 * k..12 * k + 12];
        let corner = |i: usize| [c[3 * i], c[3 * i + 1], c[3 * i + 2]];
        let mut o = [origin[3 * k], origin[3 * k + 1], origin[3 * k + 2]];
        if o[2] > 0.0 {
            o = o.map(|x| -x);
        }
        let cal_matrix = if plate_type == 4 {
            if cal.len() < 36 * (k + 1) {
                return Err(bad(
                    "CAL_MATRIX",
                    format!("has no 6×6 matrix for type-4 plate {}", k + 1),
                ));
            }
            // Stored column-major (Fortran order, dimensions 6,6,USED).
            let m = &cal[36 * k..36 * k + 36];
            let mut a = [[0.0; 6]; 6];
            for (i, row) in a.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = m[j * 6 + i];
                }
            }
            Some(a)
        } else {
            None
        };
        plates.push(ForcePlate {
            number: k + 1,
            plate_type,
            corners: [corner(0), corner(1), corner(2), corner(3)],
            origin: o,
            channels: ch,
            cal_matrix,
        });
    }
    Ok(plates)
}

/// Metres per unit of a length or moment-arm unit string (`mm`, `cm`, `m`; `Nmm`, `Nm`).
fn length_scale(units: &str) -> Option<f64> {
    let u = units
        .trim()
        .trim_start_matches('N')
        .trim_start_matches(['.', '*', ' ']);
    LengthUnit::parse(u).map(LengthUnit::metres_per_unit)
}

impl C3d {
    pub fn parameter(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.parameters
            .iter()
            .find(|q| q.group.eq_ignore_ascii_case(group) && q.name.eq_ignore_ascii_case(name))
    }

    pub fn n_frames(&self) -> usize {
        self.points.len()
    }

    /// Time of point frame `i`, seconds from the recording's frame 1.
    pub fn frame_time(&self, i: usize) -> f64 {
        (self.first_frame - 1 + i) as f64 / self.point_rate_hz
    }

    /// Time of analog sample `k`.
    pub fn analog_time(&self, k: usize) -> f64 {
        (self.first_frame - 1) as f64 / self.point_rate_hz + k as f64 / self.analog_rate_hz
    }

    /// Metres per point unit.
    pub fn point_scale_m(&self) -> Result<f64, C3dError> {
        length_scale(&self.point_units).ok_or_else(|| C3dError::BadValue {
            path: self.source.clone(),
            group: "POINT".into(),
            name: "UNITS".into(),
            what: format!("`{}` is not a length unit", self.point_units),
        })
    }

    /// Markers as a `.trc` table in the C3D's units, rotated into OpenSim axes; labels starting
    /// with `*` (unlabelled trajectories) are dropped; invalid points become gaps.
    pub fn marker_table(&self, rotation: &LabRotation) -> Result<MarkerTable, C3dError> {
        let units = LengthUnit::parse(&self.point_units).ok_or_else(|| C3dError::BadValue {
            path: self.source.clone(),
            group: "POINT".into(),
            name: "UNITS".into(),
            what: format!("`{}` is not mm, cm or m", self.point_units),
        })?;
        let keep: Vec<usize> = (0..self.point_labels.len())
            .filter(|&i| !self.point_labels[i].starts_with('*') && !self.point_labels[i].is_empty())
            .collect();
        let r = rotation.matrix();
        let mut t = MarkerTable::new(
            keep.iter().map(|&i| self.point_labels[i].clone()).collect(),
            units,
            self.point_rate_hz,
        );
        t.orig_data_start_frame = self.first_frame as i64;
        t.orig_num_frames = self.n_frames();
        for (f, frame) in self.points.iter().enumerate() {
            t.frame_numbers.push((f + 1) as i64);
            t.time.push(self.frame_time(f));
            t.positions
                .push(keep.iter().map(|&i| mat_vec(&r, &frame[i])).collect());
        }
        Ok(t)
    }

    /// Ground reaction wrench of a plate (index into `force_plates`) in lab axes, SI units.
    ///
    /// Plate axes from the corners (x = c1 − c2, y = c1 − c4, z = x × y); signals give the force
    /// `F` on the plate and moment `M` about its measurement origin (type 4: `C · signals`;
    /// type 3: Kistler's eight-channel sums). The moment is moved to the surface centre `S`
    /// (`M_S = M − ORIGIN × F`), the centre of pressure on the surface is `(−M_Sy/F_z, M_Sx/F_z)`
    /// and the free moment `T_z = M_Sz − (d × F)_z` (the COP does not depend on the signals' sign
    /// convention; force and torque do, see [`PlateSettings`]).
    pub fn plate_wrench(
        &self,
        index: usize,
        settings: &PlateSettings,
    ) -> Result<PlateWrench, C3dError> {
        let cop_min_force_n = settings.cop_min_force_n;
        let sign = if settings.signals_are_action_on_plate {
            -1.0
        } else {
            1.0
        };
        let plate = &self.force_plates[index];
        let err = |what: String| C3dError::Plate {
            path: self.source.clone(),
            plate: plate.number,
            what,
        };
        if self.analog.is_empty() {
            return Err(err("the file has no analog samples".into()));
        }
        let n_analog = self.analog_labels.len();
        if let Some(&c) = plate.channels.iter().find(|&&c| c >= n_analog) {
            return Err(err(format!(
                "channel {} is not among the file's {n_analog} analog channels",
                c + 1
            )));
        }
        let length_m = self.point_scale_m()?;
        let c = &plate.corners;
        let x =
            normalized(sub(&c[0], &c[1])).ok_or_else(|| err("corners 1 and 2 coincide".into()))?;
        let y0 =
            normalized(sub(&c[0], &c[3])).ok_or_else(|| err("corners 1 and 4 coincide".into()))?;
        let z = normalized(cross(&x, &y0)).ok_or_else(|| err("corners are collinear".into()))?;
        let y = cross(&z, &x);
        // Columns are the plate axes in lab coordinates.
        let lab_from_plate = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
        let centre = [0, 1, 2].map(|i| (c[0][i] + c[1][i] + c[2][i] + c[3][i]) / 4.0 * length_m);
        let origin = plate.origin.map(|v| v * length_m);
        let moment_m = match plate.plate_type {
            3 => length_m,
            _ => {
                let u = &self.analog_units[plate.channels[3]];
                length_scale(u).unwrap_or(length_m)
            }
        };
        let n = self.analog.len();
        let mut w = PlateWrench {
            number: plate.number,
            time: Vec::with_capacity(n),
            force: Vec::with_capacity(n),
            cop: Vec::with_capacity(n),
            torque: Vec::with_capacity(n),
        };
        for (k, row) in self.analog.iter().enumerate() {
            let s: Vec<f64> = plate.channels.iter().map(|&ch| row[ch]).collect();
            let (f, m) = match plate.plate_type {
                4 => {
                    let a = plate
                        .cal_matrix
                        .as_ref()
                        .ok_or_else(|| err("no CAL_MATRIX".into()))?;
                    let v: Vec<f64> = (0..6)
                        .map(|i| (0..6).map(|j| a[i][j] * s[j]).sum())
                        .collect();
                    (
                        [v[0], v[1], v[2]],
                        [v[3] * moment_m, v[4] * moment_m, v[5] * moment_m],
                    )
                }
                3 => {
                    // Channels fx12 fx34 fy14 fy23 fz1 fz2 fz3 fz4; ORIGIN x, y are the sensor
                    // offsets a, b (C3D guide, type 3).
                    let (a, b) = (
                        plate.origin[0].abs() * length_m,
                        plate.origin[1].abs() * length_m,
                    );
                    let f = [s[0] + s[1], s[2] + s[3], s[4] + s[5] + s[6] + s[7]];
                    let m = [
                        b * (s[4] + s[5] - s[6] - s[7]),
                        a * (-s[4] + s[5] + s[6] - s[7]),
                        b * (-s[0] + s[1]) + a * (s[2] - s[3]),
                    ];
                    (f, m)
                }
                _ => (
                    [s[0], s[1], s[2]],
                    [s[3] * moment_m, s[4] * moment_m, s[5] * moment_m],
                ),
            };
            let o = if plate.plate_type == 3 {
                [0.0, 0.0, origin[2]]
            } else {
                origin
            };
            let oxf = cross(&o, &f);
            let ms = sub(&m, &oxf);
            let (d, t) = if f[2].abs() >= cop_min_force_n {
                let d = [-ms[1] / f[2], ms[0] / f[2], 0.0];
                let tz = ms[2] - (d[0] * f[1] - d[1] * f[0]);
                (d, [0.0, 0.0, tz])
            } else {
                ([0.0; 3], ms)
            };
            let cop = mat_vec(&lab_from_plate, &d);
            w.time.push(self.analog_time(k));
            w.force.push(mat_vec(&lab_from_plate, &f).map(|v| sign * v));
            w.cop
                .push([centre[0] + cop[0], centre[1] + cop[1], centre[2] + cop[2]]);
            w.torque
                .push(mat_vec(&lab_from_plate, &t).map(|v| sign * v));
        }
        Ok(w)
    }

    /// All plates' wrenches rotated into OpenSim axes as an OpenSim GRF table: columns
    /// `N_ground_force_v{x,y,z}`, `N_ground_force_p{x,y,z}`, `N_ground_torque_{x,y,z}` per plate
    /// `N = 1, 2, …`, in N, m, N·m, at the analog rate.
    pub fn forces_table(
        &self,
        rotation: &LabRotation,
        settings: &PlateSettings,
    ) -> Result<Table, C3dError> {
        let r = rotation.matrix();
        let wrenches: Vec<PlateWrench> = (0..self.force_plates.len())
            .map(|i| self.plate_wrench(i, settings))
            .collect::<Result<_, _>>()?;
        let mut labels = Vec::new();
        for w in &wrenches {
            let n = w.number;
            for q in [
                "ground_force_vx",
                "ground_force_vy",
                "ground_force_vz",
                "ground_force_px",
                "ground_force_py",
                "ground_force_pz",
                "ground_torque_x",
                "ground_torque_y",
                "ground_torque_z",
            ] {
                labels.push(format!("{n}_{q}"));
            }
        }
        let mut t = Table::new("forces", labels);
        t.in_degrees = Some(false);
        for k in 0..self.analog.len() {
            let mut row = Vec::with_capacity(9 * wrenches.len());
            for w in &wrenches {
                row.extend(mat_vec(&r, &w.force[k]));
                row.extend(mat_vec(&r, &w.cop[k]));
                row.extend(mat_vec(&r, &w.torque[k]));
            }
            t.push_row(self.analog_time(k), row)?;
        }
        Ok(t)
    }
}

/// What [`convert_c3d`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertSummary {
    pub n_frames: usize,
    pub n_markers: usize,
    /// Unlabelled (`*`) trajectories dropped.
    pub n_dropped: usize,
    pub n_plates: usize,
    pub n_analog_samples: usize,
}

/// `sprintsim convert TRIAL.c3d --markers OUT.trc [--forces OUT.mot] [--rotate …]`: markers to a
/// `.trc` in the C3D's units, and optionally every plate's GRF/COP/free moment to a `.mot`, both
/// rotated by `rotation` and written atomically.
pub fn convert_c3d(
    input: &Path,
    markers_out: &Path,
    forces_out: Option<&Path>,
    rotation: &LabRotation,
) -> Result<ConvertSummary, C3dError> {
    convert_c3d_with(
        input,
        markers_out,
        forces_out,
        rotation,
        &PlateSettings::default(),
    )
}

/// [`convert_c3d`] with explicit force-plate settings.
pub fn convert_c3d_with(
    input: &Path,
    markers_out: &Path,
    forces_out: Option<&Path>,
    rotation: &LabRotation,
    plate_settings: &PlateSettings,
) -> Result<ConvertSummary, C3dError> {
    let c3d = read_c3d(input)?;
    let markers = c3d.marker_table(rotation)?;
    let forces = match forces_out {
        Some(_) => {
            if c3d.force_plates.is_empty() {
                return Err(C3dError::Plate {
                    path: input.to_path_buf(),
                    plate: 0,
                    what: "forces were requested but FORCE_PLATFORM:USED is 0".into(),
                });
            }
            let mut t = c3d.forces_table(rotation, plate_settings)?;
            t.name = forces_out
                .and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            Some(t)
        }
        None => None,
    };
    let name = markers_out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = format_trc(&markers, &name)?;
    atomic_file::write(markers_out, text.as_bytes()).map_err(|source| C3dError::Write {
        path: markers_out.to_path_buf(),
        source,
    })?;
    if let (Some(path), Some(t)) = (forces_out, &forces) {
        crate::table::write_sto(path, t)?;
    }
    Ok(ConvertSummary {
        n_frames: markers.n_frames(),
        n_markers: markers.n_markers(),
        n_dropped: c3d.point_labels.len() - markers.n_markers(),
        n_plates: if forces.is_some() {
            c3d.force_plates.len()
        } else {
            0
        },
        n_analog_samples: forces.as_ref().map_or(0, |t| t.n_rows()),
    })
}
