//! `.trc` marker files (OpenSim's `PathFileType 4 (X/Y/Z)` format).
//!
//! Layout: line 1 `PathFileType 4 (X/Y/Z) <file>`; line 2 header keys (`DataRate CameraRate
//! NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames`); line 3 their values;
//! line 4 `Frame# Time <marker> _ _ <marker> …`; line 5 `X1 Y1 Z1 X2 …`; then one row per frame.
//! Missing markers are empty cells or `NaN` and are held here as `NaN`. A row may end early when
//! its last markers are missing (exporters drop trailing empty cells).

use crate::text::decode_utf8_or_latin1;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Length unit of marker coordinates, from the `Units` header entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LengthUnit {
    Millimetres,
    Centimetres,
    Metres,
}

impl LengthUnit {
    /// Parses the spellings found in `.trc` headers (`mm`, `cm`, `m`, any case).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeters" | "millimetres" => Some(Self::Millimetres),
            "cm" | "centimeters" | "centimetres" => Some(Self::Centimetres),
            "m" | "meters" | "metres" => Some(Self::Metres),
            _ => None,
        }
    }

    /// The header spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Millimetres => "mm",
            Self::Centimetres => "cm",
            Self::Metres => "m",
        }
    }

    /// Metres per unit.
    pub fn metres_per_unit(self) -> f64 {
        match self {
            Self::Millimetres => 1e-3,
            Self::Centimetres => 1e-2,
            Self::Metres => 1.0,
        }
    }
}

/// Marker trajectories: `positions[frame][marker]` in `units`, `NaN` where a marker is missing.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerTable {
    /// Marker names as in the file (never renamed).
    pub marker_names: Vec<String>,
    /// `Frame#` column.
    pub frame_numbers: Vec<i64>,
    /// `Time` column, seconds.
    pub time: Vec<f64>,
    pub positions: Vec<Vec<[f64; 3]>>,
    pub units: LengthUnit,
    pub data_rate_hz: f64,
    pub camera_rate_hz: f64,
    pub orig_data_rate_hz: f64,
    pub orig_data_start_frame: i64,
    pub orig_num_frames: usize,
    /// Fourth field of line 1 (the original file name), kept for writing.
    pub source_file: String,
}

/// Errors reading or writing `.trc` files. Lines and columns are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum TrcError {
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
    #[error("`{path}`: file ends at line {line}, inside the header")]
    TruncatedHeader { path: PathBuf, line: usize },
    #[error(
        "`{path}` line 1: not a .trc file: it starts with `{found}`, a .trc with `PathFileType`"
    )]
    NotTrc { path: PathBuf, found: String },
    #[error("`{path}` line 3: header `{key}` is missing or has bad value `{value}`")]
    BadHeader {
        path: PathBuf,
        key: String,
        value: String,
    },
    #[error("`{path}` line 3: unknown units `{units}` (expected mm, cm or m)")]
    UnknownUnits { path: PathBuf, units: String },
    #[error("`{path}` line 4: NumMarkers is {declared} but {found} marker names are listed")]
    MarkerCountMismatch {
        path: PathBuf,
        declared: usize,
        found: usize,
    },
    #[error("`{path}` line 4: duplicate marker name `{name}` (columns {first} and {second})")]
    DuplicateMarker {
        path: PathBuf,
        name: String,
        /// 1-based columns of the two names on line 4 (`Frame#` is column 1).
        first: usize,
        second: usize,
    },
    #[error("`{path}` line {line}: {found} cells, more than the {expected} of Frame#, Time and {markers} markers")]
    TooManyCells {
        path: PathBuf,
        line: usize,
        found: usize,
        expected: usize,
        markers: usize,
    },
    #[error("`{path}` line {line}, column {column}: cannot parse `{text}` as a number")]
    BadValue {
        path: PathBuf,
        line: usize,
        column: usize,
        text: String,
    },
    #[error("`{path}` line {line}: marker `{marker}` has some but not all of X, Y, Z")]
    PartialMarker {
        path: PathBuf,
        line: usize,
        marker: String,
    },
    #[error(
        "`{path}` line {line} (frame {frame}): time {time} does not increase (previous frame \
         {previous_frame} at {previous})"
    )]
    TimeNotIncreasing {
        path: PathBuf,
        line: usize,
        /// `Frame#` of this row and of the one before.
        frame: i64,
        previous_frame: i64,
        time: f64,
        previous: f64,
    },
    #[error("marker `{name}` is not in the marker data (markers: {available})")]
    MissingMarker { name: String, available: String },
    #[error("marker table: {0}")]
    Inconsistent(String),
}

impl MarkerTable {
    /// An empty table (no frames) for the given markers.
    pub fn new(marker_names: Vec<String>, units: LengthUnit, data_rate_hz: f64) -> Self {
        MarkerTable {
            marker_names,
            frame_numbers: Vec::new(),
            time: Vec::new(),
            positions: Vec::new(),
            units,
            data_rate_hz,
            camera_rate_hz: data_rate_hz,
            orig_data_rate_hz: data_rate_hz,
            orig_data_start_frame: 1,
            orig_num_frames: 0,
            source_file: String::new(),
        }
    }

    pub fn n_frames(&self) -> usize {
        self.time.len()
    }

    pub fn n_markers(&self) -> usize {
        self.marker_names.len()
    }

    pub fn marker_index(&self, name: &str) -> Option<usize> {
        self.marker_names.iter().position(|m| m == name)
    }

    /// Indices of the named markers, or an error naming the first one absent.
    pub fn require_markers<S: AsRef<str>>(&self, names: &[S]) -> Result<Vec<usize>, TrcError> {
        names
            .iter()
            .map(|n| {
                self.marker_index(n.as_ref())
                    .ok_or_else(|| TrcError::MissingMarker {
                        name: n.as_ref().to_string(),
                        available: self.marker_names.join(", "),
                    })
            })
            .collect()
    }

    /// The trajectory of one marker (`NaN` where missing).
    pub fn marker(&self, name: &str) -> Option<Vec<[f64; 3]>> {
        let m = self.marker_index(name)?;
        Some(self.positions.iter().map(|f| f[m]).collect())
    }

    /// `true` when marker `m` has no valid position in `frame`.
    pub fn is_missing(&self, frame: usize, m: usize) -> bool {
        self.positions[frame][m].iter().any(|v| !v.is_finite())
    }

    /// Rescales all positions to `units` (e.g. [`LengthUnit::Metres`] before IK).
    pub fn convert_units(&mut self, units: LengthUnit) {
        let f = self.units.metres_per_unit() / units.metres_per_unit();
        if f != 1.0 {
            for frame in &mut self.positions {
                for p in frame.iter_mut() {
                    for v in p.iter_mut() {
                        *v *= f;
                    }
                }
            }
        }
        self.units = units;
    }

    /// A copy in metres (SI inside the computations).
    pub fn to_metres(&self) -> MarkerTable {
        let mut t = self.clone();
        t.convert_units(LengthUnit::Metres);
        t
    }

    /// Checks frame-array lengths and names (for tables built in code before writing).
    pub fn validate(&self) -> Result<(), TrcError> {
        let n = self.time.len();
        if self.frame_numbers.len() != n || self.positions.len() != n {
            return Err(TrcError::Inconsistent(format!(
                "{} times, {} frame numbers, {} position rows",
                n,
                self.frame_numbers.len(),
                self.positions.len()
            )));
        }
        if let Some(f) = self
            .positions
            .iter()
            .position(|r| r.len() != self.n_markers())
        {
            return Err(TrcError::Inconsistent(format!(
                "frame {} has {} markers, expected {}",
                f + 1,
                self.positions[f].len(),
                self.n_markers()
            )));
        }
        for (i, name) in self.marker_names.iter().enumerate() {
            if name.trim().is_empty() || name.contains(['\t', '\n', '\r']) {
                return Err(TrcError::Inconsistent(format!(
                    "marker {} name `{name}` is empty or holds a tab or newline",
                    i + 1
                )));
            }
            if self.marker_names[..i].contains(name) {
                return Err(TrcError::Inconsistent(format!("duplicate marker `{name}`")));
            }
        }
        if let Some(w) = self.time.windows(2).find(|w| w[1].is_nan() || w[1] <= w[0]) {
            return Err(TrcError::Inconsistent(format!(
                "time {} does not increase (previous {})",
                w[1], w[0]
            )));
        }
        Ok(())
    }
}

/// Reads a `.trc` file: UTF-8, or Latin-1 when it is not valid UTF-8 (see [`crate::text`]).
pub fn read_trc(path: &Path) -> Result<MarkerTable, TrcError> {
    let bytes = std::fs::read(path).map_err(|source| TrcError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_trc(&decode_utf8_or_latin1(bytes), path)
}

/// Parses `.trc` text; `path` is used in messages only.
pub fn parse_trc(text: &str, path: &Path) -> Result<MarkerTable, TrcError> {
    let p = || path.to_path_buf();
    let lines: Vec<&str> = text.lines().collect();
    // The file type first, so that another file given as `.trc` is named as such, whatever
    // its length.
    let first: Vec<&str> = lines.first().copied().unwrap_or("").split('\t').collect();
    let word = first[0].split_whitespace().next().unwrap_or("");
    if word != "PathFileType" {
        const SHOWN: usize = 40;
        let line = lines.first().copied().unwrap_or("").trim();
        let mut found: String = line
            .chars()
            .take(SHOWN)
            .flat_map(char::escape_debug)
            .collect();
        if line.chars().count() > SHOWN {
            found.push('…');
        }
        return Err(TrcError::NotTrc { path: p(), found });
    }
    if lines.len() < 5 {
        return Err(TrcError::TruncatedHeader {
            path: p(),
            line: lines.len(),
        });
    }
    let source_file = first.get(3).map(|s| s.trim()).unwrap_or("").to_string();
    let keys: Vec<&str> = lines[1].split('\t').map(str::trim).collect();
    let values: Vec<&str> = lines[2].split('\t').map(str::trim).collect();
    let get = |key: &str| -> Option<&str> {
        keys.iter()
            .position(|k| *k == key)
            .and_then(|i| values.get(i).copied())
    };
    let bad = |key: &str| TrcError::BadHeader {
        path: p(),
        key: key.to_string(),
        value: get(key).unwrap_or("").to_string(),
    };
    let num = |key: &str| -> Result<f64, TrcError> {
        get(key)
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(key))
    };
    let data_rate_hz = num("DataRate")?;
    let camera_rate_hz = num("CameraRate").unwrap_or(data_rate_hz);
    let orig_data_rate_hz = num("OrigDataRate").unwrap_or(data_rate_hz);
    let orig_data_start_frame = num("OrigDataStartFrame").map(|v| v as i64).unwrap_or(1);
    let num_markers = get("NumMarkers")
        .and_then(|v| v.parse::<usize>().ok())
        .ok_or_else(|| bad("NumMarkers"))?;
    let units_text = get("Units").ok_or_else(|| bad("Units"))?;
    let units = LengthUnit::parse(units_text).ok_or_else(|| TrcError::UnknownUnits {
        path: p(),
        units: units_text.to_string(),
    })?;

    let name_cells: Vec<&str> = lines[3].split('\t').map(str::trim).collect();
    // (1-based column, name) of each marker name on line 4.
    let named: Vec<(usize, &str)> = name_cells
        .iter()
        .enumerate()
        .skip(2)
        .filter(|(_, s)| !s.is_empty())
        .map(|(i, s)| (i + 1, *s))
        .collect();
    let marker_names: Vec<String> = named.iter().map(|(_, s)| s.to_string()).collect();
    if marker_names.len() != num_markers {
        return Err(TrcError::MarkerCountMismatch {
            path: p(),
            declared: num_markers,
            found: marker_names.len(),
        });
    }
    for (i, &(column, name)) in named.iter().enumerate() {
        if let Some(&(first, _)) = named[..i].iter().find(|(_, n)| *n == name) {
            return Err(TrcError::DuplicateMarker {
                path: p(),
                name: name.to_string(),
                first,
                second: column,
            });
        }
    }

    let expected = 2 + 3 * num_markers;
    let mut table = MarkerTable::new(marker_names, units, data_rate_hz);
    table.camera_rate_hz = camera_rate_hz;
    table.orig_data_rate_hz = orig_data_rate_hz;
    table.orig_data_start_frame = orig_data_start_frame;
    table.source_file = source_file;
    for (i, raw) in lines.iter().enumerate().skip(5) {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let mut cells: Vec<&str> = raw.split('\t').map(str::trim).collect();
        if !raw.contains('\t') {
            cells = raw.split_whitespace().collect();
        }
        while cells.len() > expected && cells.last().is_some_and(|c| c.is_empty()) {
            cells.pop();
        }
        if cells.len() > expected {
            return Err(TrcError::TooManyCells {
                path: p(),
                line,
                found: cells.len(),
                expected,
                markers: num_markers,
            });
        }
        let parse = |c: usize| -> Result<Option<f64>, TrcError> {
            match cells.get(c).copied().unwrap_or("") {
                "" => Ok(None),
                s => s.parse::<f64>().map(Some).map_err(|_| TrcError::BadValue {
                    path: p(),
                    line,
                    column: c + 1,
                    text: s.to_string(),
                }),
            }
        };
        let bad_value = |c: usize| TrcError::BadValue {
            path: p(),
            line,
            column: c + 1,
            text: cells.get(c).copied().unwrap_or("").to_string(),
        };
        let frame = parse(0)?
            .filter(|v| v.is_finite() && v.fract() == 0.0)
            .ok_or_else(|| bad_value(0))? as i64;
        let time = parse(1)?
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad_value(1))?;
        if let (Some(&previous), Some(&previous_frame)) =
            (table.time.last(), table.frame_numbers.last())
        {
            if time <= previous {
                return Err(TrcError::TimeNotIncreasing {
                    path: p(),
                    line,
                    frame,
                    previous_frame,
                    time,
                    previous,
                });
            }
        }
        let mut row = Vec::with_capacity(num_markers);
        for m in 0..num_markers {
            let c = 2 + 3 * m;
            let xyz = [parse(c)?, parse(c + 1)?, parse(c + 2)?];
            let given = xyz.iter().filter(|v| v.is_some()).count();
            row.push(match given {
                0 => [f64::NAN; 3],
                3 => [
                    xyz[0].unwrap_or(f64::NAN),
                    xyz[1].unwrap_or(f64::NAN),
                    xyz[2].unwrap_or(f64::NAN),
                ],
                _ => {
                    return Err(TrcError::PartialMarker {
                        path: p(),
                        line,
                        marker: table.marker_names[m].clone(),
                    })
                }
            });
        }
        table.frame_numbers.push(frame);
        table.time.push(time);
        table.positions.push(row);
    }
    table.orig_num_frames = get("OrigNumFrames")
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(table.n_frames());
    Ok(table)
}

/// Formats a marker table as `.trc` text; missing markers become empty cells.
pub fn format_trc(table: &MarkerTable, file_name: &str) -> Result<String, TrcError> {
    table.validate()?;
    let mut s = String::new();
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{file_name}");
    let _ = writeln!(
        s,
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
    );
    let _ = writeln!(
        s,
        "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}",
        table.data_rate_hz,
        table.camera_rate_hz,
        table.n_frames(),
        table.n_markers(),
        table.units.as_str(),
        table.orig_data_rate_hz,
        table.orig_data_start_frame,
        table.orig_num_frames
    );
    s.push_str("Frame#\tTime");
    for m in &table.marker_names {
        let _ = write!(s, "\t{m}\t\t");
    }
    s.push_str("\n\t");
    for i in 1..=table.n_markers() {
        let _ = write!(s, "\tX{i}\tY{i}\tZ{i}");
    }
    s.push_str("\n\n");
    for ((frame, time), row) in table
        .frame_numbers
        .iter()
        .zip(&table.time)
        .zip(&table.positions)
    {
        let _ = write!(s, "{frame}\t{time}");
        for p in row {
            if p.iter().all(|v| v.is_finite()) {
                let _ = write!(s, "\t{}\t{}\t{}", p[0], p[1], p[2]);
            } else {
                s.push_str("\t\t\t");
            }
        }
        s.push('\n');
    }
    Ok(s)
}

/// Writes a `.trc` file atomically.
pub fn write_trc(path: &Path, table: &MarkerTable) -> Result<(), TrcError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = format_trc(table, &name)?;
    atomic_file::write(path, text.as_bytes()).map_err(|source| TrcError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "PathFileType\t4\t(X/Y/Z)\tsmall.trc\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
100\t100\t3\t2\tmm\t100\t1\t3\n\
Frame#\tTime\tA\t\t\tB.x\t\t\n\
\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\
\n\
1\t0.00\t1\t2\t3\t4\t5\t6\n\
2\t0.01\t\t\t\t4.5\t5.5\t6.5\n\
3\t0.02\t1.2\t2.2\t3.2\n";

    fn p() -> PathBuf {
        PathBuf::from("small.trc")
    }

    #[test]
    fn gaps_and_short_rows_are_missing_markers() {
        let t = parse_trc(SMALL, &p()).unwrap();
        assert_eq!(t.marker_names, vec!["A", "B.x"]);
        assert_eq!(t.units, LengthUnit::Millimetres);
        assert!(t.is_missing(1, 0), "empty cells are a gap");
        assert!(!t.is_missing(1, 1));
        assert!(
            t.is_missing(2, 1),
            "a row ending early leaves the last marker missing"
        );
        let m = t.to_metres();
        assert_eq!(m.units, LengthUnit::Metres);
        assert!((m.positions[0][1][2] - 0.006).abs() < 1e-15);
    }

    #[test]
    fn round_trip_keeps_gaps_and_values() {
        let t = parse_trc(SMALL, &p()).unwrap();
        let back = parse_trc(&format_trc(&t, "small.trc").unwrap(), &p()).unwrap();
        assert_eq!(back.time, t.time);
        assert_eq!(back.marker_names, t.marker_names);
        for (a, b) in back.positions.iter().zip(&t.positions) {
            for (pa, pb) in a.iter().zip(b) {
                for k in 0..3 {
                    assert!(pa[k] == pb[k] || (pa[k].is_nan() && pb[k].is_nan()));
                }
            }
        }
    }

    #[test]
    fn bad_input_is_named() {
        let e = parse_trc(&SMALL.replace("\tmm\t", "\tinches\t"), &p()).unwrap_err();
        assert!(
            matches!(e, TrcError::UnknownUnits { ref units, .. } if units == "inches"),
            "{e}"
        );
        let e = parse_trc(&SMALL.replace("\t3\t2\tmm", "\t3\t3\tmm"), &p()).unwrap_err();
        assert!(
            matches!(
                e,
                TrcError::MarkerCountMismatch {
                    declared: 3,
                    found: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_trc(&SMALL.replace("4.5\t5.5\t6.5", "4.5\t5.5\t"), &p()).unwrap_err();
        assert!(
            matches!(e, TrcError::PartialMarker { line: 8, ref marker, .. } if marker == "B.x"),
            "{e}"
        );
        let e = parse_trc(&SMALL.replace("1.2\t2.2", "1.2\tx2"), &p()).unwrap_err();
        assert!(
            matches!(
                e,
                TrcError::BadValue {
                    line: 9,
                    column: 4,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_trc(
            &SMALL.replace("1.2\t2.2\t3.2\n", "1.2\t2.2\t3.2\t1\t2\t3\t4\n"),
            &p(),
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                TrcError::TooManyCells {
                    line: 9,
                    found: 9,
                    expected: 8,
                    ..
                }
            ),
            "{e}"
        );
        let t = parse_trc(SMALL, &p()).unwrap();
        let e = t.require_markers(&["A", "C7"]).unwrap_err();
        assert!(
            matches!(e, TrcError::MissingMarker { ref name, .. } if name == "C7"),
            "{e}"
        );
        let e = parse_trc(&SMALL[..120], &p()).unwrap_err();
        assert!(matches!(e, TrcError::TruncatedHeader { .. }), "{e}");
    }
}
