//! The one time-series table of the workspace ([`Table`]: a time column and named data columns)
//! and its text formats: OpenSim `.sto`/`.mot` (all three header generations) and CSV, read and
//! written here. `osim::table` re-exports this crate; `ocp`'s solutions are tables of this type.
//!
//! Header generations read here:
//! - OpenSim 4.x: `[name]`, `version=1`, `nRows=`, `nColumns=`, `inDegrees=`, free text, `endheader`;
//! - OpenSim 3.x / SIMM: `name X`, `datacolumns N`, `datarows N`, `range a b`, `endheader`;
//! - CSV: one header row of labels, comma separated, no metadata.
//!
//! `nColumns`/`datacolumns` count the time column, as OpenSim writes them, and must match the
//! labels. `nRows`/`datarows` is only a hint, as in OpenSim's `Storage` (which reads to the end of
//! the file): Hamner's `subject02_running_grf.mot` declares 901 rows and holds 601.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A time series: one time column plus named data columns, stored row-major.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Table {
    /// The table name (first header line of a `.sto`, `name` of a SIMM `.mot`).
    pub name: String,
    /// Column labels, excluding `time`.
    pub column_labels: Vec<String>,
    /// Time of each row, non-decreasing (real files repeat a time where collocation mesh
    /// intervals meet, e.g. the authors' `twoSteps_IK_BSplines_*` tables).
    pub time: Vec<f64>,
    /// Rows; `data[r][c]` belongs to `column_labels[c]` at `time[r]`.
    pub data: Vec<Vec<f64>>,
    /// The header's `inDegrees` flag, if present.
    pub in_degrees: Option<bool>,
    /// Other header entries in file order: `key=value` pairs, and free-text lines with an empty key.
    pub metadata: Vec<(String, String)>,
}

/// Options of [`read_table_with`].
#[derive(Debug, Clone, Default)]
pub struct TableReadSettings {
    /// Accept `NaN`/`inf` data values (OpenSim writes `NaN` for missing data); time must still be
    /// finite. Off by default so that a gap in data meant to be complete is an error.
    pub allow_non_finite: bool,
}

/// Errors reading or writing tables. Lines and columns are 1-based; column 1 is `time`.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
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
    #[error("`{path}`: unknown table extension (expected .sto, .mot or .csv)")]
    UnknownExtension { path: PathBuf },
    #[error("`{path}`: no `endheader` line")]
    MissingEndheader { path: PathBuf },
    #[error("`{path}` line {line}: no column labels after the header")]
    MissingLabels { path: PathBuf, line: usize },
    #[error("`{path}` line {line}: first column is `{label}`, expected `time`")]
    NoTimeColumn {
        path: PathBuf,
        line: usize,
        label: String,
    },
    #[error("`{path}` line {line}: empty column label in column {column}")]
    EmptyLabel {
        path: PathBuf,
        line: usize,
        column: usize,
    },
    #[error(
        "`{path}` line {line}: duplicate column label `{label}` (columns {first} and {second})"
    )]
    DuplicateLabel {
        path: PathBuf,
        line: usize,
        label: String,
        first: usize,
        second: usize,
    },
    #[error(
        "`{path}` line {line}, column {column} (`{label}`): cannot parse `{text}` as a number"
    )]
    BadValue {
        path: PathBuf,
        line: usize,
        column: usize,
        label: String,
        text: String,
    },
    #[error("`{path}` line {line}, column {column} (`{label}`): non-finite value `{text}`")]
    NonFinite {
        path: PathBuf,
        line: usize,
        column: usize,
        label: String,
        text: String,
    },
    #[error("`{path}` line {line}: {found} values, expected {expected} (one per column label)")]
    RaggedRow {
        path: PathBuf,
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("`{path}` line {line}: time {time} decreases (previous row {previous})")]
    TimeNotIncreasing {
        path: PathBuf,
        line: usize,
        time: f64,
        previous: f64,
    },
    #[error("`{path}` line {line}: header `{key}` has bad value `{value}`")]
    BadHeader {
        path: PathBuf,
        line: usize,
        key: String,
        value: String,
    },
    #[error("`{path}`: header says {key} = {declared} but the file has {found}")]
    CountMismatch {
        path: PathBuf,
        key: String,
        declared: usize,
        found: usize,
    },
    #[error("table `{name}`: {what}")]
    Inconsistent { name: String, what: String },
}

impl Table {
    /// An empty table with the given labels.
    pub fn new(name: impl Into<String>, column_labels: Vec<String>) -> Self {
        Table {
            name: name.into(),
            column_labels,
            ..Table::default()
        }
    }

    /// Number of rows (time samples).
    pub fn n_rows(&self) -> usize {
        self.time.len()
    }

    /// Number of data columns (time excluded).
    pub fn n_columns(&self) -> usize {
        self.column_labels.len()
    }

    /// Index of a column by exact label.
    pub fn column_index(&self, label: &str) -> Option<usize> {
        self.column_labels.iter().position(|l| l == label)
    }

    /// A copy of a column by exact label.
    pub fn column(&self, label: &str) -> Option<Vec<f64>> {
        let c = self.column_index(label)?;
        Some(self.column_at(c))
    }

    /// A copy of column `c`. Panics if `c` is out of range (programmer error).
    #[track_caller]
    pub fn column_at(&self, c: usize) -> Vec<f64> {
        assert!(c < self.n_columns(), "column {c} out of range");
        self.data.iter().map(|row| row[c]).collect()
    }

    /// Appends a row; fails if its length does not match the labels or time decreases.
    pub fn push_row(&mut self, time: f64, row: Vec<f64>) -> Result<(), TableError> {
        if row.len() != self.n_columns() {
            return Err(self.inconsistent(format!(
                "row at time {time} has {} values, expected {}",
                row.len(),
                self.n_columns()
            )));
        }
        if let Some(&last) = self.time.last() {
            if time.is_nan() || time < last {
                return Err(self.inconsistent(format!("time {time} decreases (previous {last})")));
            }
        }
        self.time.push(time);
        self.data.push(row);
        Ok(())
    }

    /// Multiplies column `c` by `factor` (e.g. `PI/180` for a rotational coordinate in degrees).
    #[track_caller]
    pub fn scale_column(&mut self, c: usize, factor: f64) {
        assert!(c < self.n_columns(), "column {c} out of range");
        for row in &mut self.data {
            row[c] *= factor;
        }
    }

    /// Value of a metadata key (first match).
    pub fn metadata_value(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Linear interpolation of column `c` at time `t`, clamped to the end rows.
    /// Returns `None` for an empty table.
    pub fn interpolate_linear(&self, c: usize, t: f64) -> Option<f64> {
        let n = self.n_rows();
        if n == 0 || c >= self.n_columns() {
            return None;
        }
        if n == 1 || t <= self.time[0] {
            return Some(self.data[0][c]);
        }
        if t >= self.time[n - 1] {
            return Some(self.data[n - 1][c]);
        }
        let k = self.time.partition_point(|&ti| ti <= t).clamp(1, n - 1);
        let (t0, t1) = (self.time[k - 1], self.time[k]);
        let s = (t - t0) / (t1 - t0);
        Some(self.data[k - 1][c] * (1.0 - s) + self.data[k][c] * s)
    }

    /// Checks row lengths, labels and time ordering (for tables built in code before writing).
    pub fn validate(&self) -> Result<(), TableError> {
        if self.time.len() != self.data.len() {
            return Err(self.inconsistent(format!(
                "{} times but {} rows",
                self.time.len(),
                self.data.len()
            )));
        }
        for (r, row) in self.data.iter().enumerate() {
            if row.len() != self.n_columns() {
                return Err(self.inconsistent(format!(
                    "row {} has {} values, expected {}",
                    r + 1,
                    row.len(),
                    self.n_columns()
                )));
            }
        }
        for w in self.time.windows(2) {
            if w[1].is_nan() || w[1] < w[0] {
                return Err(
                    self.inconsistent(format!("time {} decreases (previous {})", w[1], w[0]))
                );
            }
        }
        for (i, l) in self.column_labels.iter().enumerate() {
            if l.is_empty() || l.chars().any(|c| c == '\t' || c == '\n' || c == '\r') {
                return Err(self.inconsistent(format!(
                    "label {} (`{l}`) is empty or holds a tab or newline",
                    i + 1
                )));
            }
            if let Some(j) = self.column_labels[..i].iter().position(|m| m == l) {
                return Err(self.inconsistent(format!(
                    "duplicate label `{l}` (columns {} and {})",
                    j + 2,
                    i + 2
                )));
            }
        }
        Ok(())
    }

    fn inconsistent(&self, what: String) -> TableError {
        TableError::Inconsistent {
            name: self.name.clone(),
            what,
        }
    }
}

/// Decodes a text table: UTF-8 when valid (a leading byte-order mark dropped), otherwise
/// Latin-1, where every byte is the code point of the same value (motion-capture software
/// writes Latin-1 headers, e.g. `°` or `µ` in units): total and lossless, so no byte is
/// rejected or replaced, and the ASCII digits of the numeric data decode unchanged.
pub fn decode_utf8_or_latin1(bytes: Vec<u8>) -> String {
    match String::from_utf8(bytes) {
        Ok(mut s) => {
            if s.starts_with('\u{feff}') {
                s.drain(..'\u{feff}'.len_utf8());
            }
            s
        }
        Err(e) => e.into_bytes().iter().map(|&b| char::from(b)).collect(),
    }
}

/// Reads a `.sto`, `.mot` or `.csv` table (format by extension), rejecting non-finite values.
pub fn read_table(path: &Path) -> Result<Table, TableError> {
    read_table_with(path, &TableReadSettings::default())
}

/// Reads a table with explicit settings. The text is UTF-8, or Latin-1 when it is not valid
/// UTF-8 (see [`decode_utf8_or_latin1`]); the extension is checked before the file is read.
pub fn read_table_with(path: &Path, settings: &TableReadSettings) -> Result<Table, TableError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let parse = match ext.as_deref() {
        Some("sto") | Some("mot") => parse_sto,
        Some("csv") => parse_csv,
        _ => {
            return Err(TableError::UnknownExtension {
                path: path.to_path_buf(),
            })
        }
    };
    let bytes = std::fs::read(path).map_err(|source| TableError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&decode_utf8_or_latin1(bytes), path, settings)
}

/// Parses the text of a `.sto`/`.mot` file; `path` is used in messages only.
pub fn parse_sto(
    text: &str,
    path: &Path,
    settings: &TableReadSettings,
) -> Result<Table, TableError> {
    let lines: Vec<&str> = text.lines().collect();
    let end = lines
        .iter()
        .position(|l| l.trim().eq_ignore_ascii_case("endheader"))
        .ok_or_else(|| TableError::MissingEndheader {
            path: path.to_path_buf(),
        })?;
    let mut table = Table::default();
    let mut declared_columns: Option<usize> = None;
    for (i, raw) in lines[..end].iter().enumerate() {
        let line = raw.trim();
        let lineno = i + 1;
        let bad = |key: &str, value: &str| TableError::BadHeader {
            path: path.to_path_buf(),
            line: lineno,
            key: key.to_string(),
            value: value.to_string(),
        };
        if let Some((key, value)) = line.split_once('=') {
            let (key, value) = (key.trim(), value.trim());
            match key {
                "nRows" => {
                    value.parse::<usize>().map_err(|_| bad(key, value))?;
                }
                "version" => {}
                "nColumns" => declared_columns = Some(value.parse().map_err(|_| bad(key, value))?),
                "inDegrees" => {
                    table.in_degrees = Some(match value.to_ascii_lowercase().as_str() {
                        "yes" | "true" => true,
                        "no" | "false" => false,
                        _ => return Err(bad(key, value)),
                    })
                }
                _ => table.metadata.push((key.to_string(), value.to_string())),
            }
            continue;
        }
        let mut words = line.split_whitespace();
        let first = words.next().unwrap_or("");
        let rest = line[first.len()..].trim();
        match first {
            "name" if i == 0 || table.name.is_empty() => table.name = rest.to_string(),
            "datarows" => {
                rest.parse::<usize>().map_err(|_| bad(first, rest))?;
            }
            "datacolumns" => declared_columns = Some(rest.parse().map_err(|_| bad(first, rest))?),
            "range" => table.metadata.push(("range".to_string(), rest.to_string())),
            _ if i == 0 => table.name = line.to_string(),
            "" => {}
            _ => table.metadata.push((String::new(), line.to_string())),
        }
    }
    let body: Vec<(usize, &str)> = lines
        .iter()
        .enumerate()
        .skip(end + 1)
        .map(|(i, l)| (i + 1, *l))
        .filter(|(_, l)| !l.trim().is_empty())
        .collect();
    let Some(&(label_line, label_text)) = body.first() else {
        return Err(TableError::MissingLabels {
            path: path.to_path_buf(),
            line: end + 2,
        });
    };
    let labels = split_labels(label_text, None);
    let rows = &body[1..];
    fill_table(&mut table, labels, label_line, rows, None, path, settings)?;
    if let Some(n) = declared_columns {
        if n != table.n_columns() + 1 {
            return Err(TableError::CountMismatch {
                path: path.to_path_buf(),
                key: "nColumns".into(),
                declared: n,
                found: table.n_columns() + 1,
            });
        }
    }
    Ok(table)
}

/// Parses the text of a CSV table (header row of labels, first column time).
pub fn parse_csv(
    text: &str,
    path: &Path,
    settings: &TableReadSettings,
) -> Result<Table, TableError> {
    let body: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty())
        .collect();
    let Some(&(label_line, label_text)) = body.first() else {
        return Err(TableError::MissingLabels {
            path: path.to_path_buf(),
            line: 1,
        });
    };
    let labels = split_labels(label_text, Some(','));
    let mut table = Table {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        ..Table::default()
    };
    fill_table(
        &mut table,
        labels,
        label_line,
        &body[1..],
        Some(','),
        path,
        settings,
    )?;
    Ok(table)
}

/// Splits a label line: on `delim`, else on tabs if present (labels may hold spaces), else on
/// whitespace. Trailing empty cells (trailing tabs) are dropped.
fn split_labels(line: &str, delim: Option<char>) -> Vec<String> {
    let d = delim.or(if line.contains('\t') {
        Some('\t')
    } else {
        None
    });
    let mut labels: Vec<String> = match d {
        Some(d) => line.split(d).map(|s| s.trim().to_string()).collect(),
        None => line.split_whitespace().map(str::to_string).collect(),
    };
    while labels.last().is_some_and(|l| l.is_empty()) {
        labels.pop();
    }
    labels
}

fn split_values(line: &str, delim: Option<char>) -> Vec<&str> {
    match delim {
        Some(d) => {
            let mut v: Vec<&str> = line.split(d).map(str::trim).collect();
            while v.len() > 1 && v.last().is_some_and(|s| s.is_empty()) {
                v.pop();
            }
            v
        }
        None => line.split_whitespace().collect(),
    }
}

fn fill_table(
    table: &mut Table,
    labels: Vec<String>,
    label_line: usize,
    rows: &[(usize, &str)],
    delim: Option<char>,
    path: &Path,
    settings: &TableReadSettings,
) -> Result<(), TableError> {
    let p = || path.to_path_buf();
    let Some(first) = labels.first() else {
        return Err(TableError::MissingLabels {
            path: p(),
            line: label_line,
        });
    };
    if !first.eq_ignore_ascii_case("time") {
        return Err(TableError::NoTimeColumn {
            path: p(),
            line: label_line,
            label: first.clone(),
        });
    }
    for (i, l) in labels.iter().enumerate() {
        if l.is_empty() {
            return Err(TableError::EmptyLabel {
                path: p(),
                line: label_line,
                column: i + 1,
            });
        }
        if let Some(j) = labels[..i].iter().position(|m| m == l) {
            return Err(TableError::DuplicateLabel {
                path: p(),
                line: label_line,
                label: l.clone(),
                first: j + 1,
                second: i + 1,
            });
        }
    }
    table.column_labels = labels[1..].to_vec();
    table.time.reserve(rows.len());
    table.data.reserve(rows.len());
    for &(line, text) in rows {
        let cells = split_values(text, delim);
        if cells.len() != labels.len() {
            return Err(TableError::RaggedRow {
                path: p(),
                line,
                found: cells.len(),
                expected: labels.len(),
            });
        }
        let mut row = Vec::with_capacity(labels.len() - 1);
        let mut t = 0.0;
        for (c, cell) in cells.iter().enumerate() {
            let v: f64 = cell.parse().map_err(|_| TableError::BadValue {
                path: p(),
                line,
                column: c + 1,
                label: labels[c].clone(),
                text: cell.to_string(),
            })?;
            if !v.is_finite() && (c == 0 || !settings.allow_non_finite) {
                return Err(TableError::NonFinite {
                    path: p(),
                    line,
                    column: c + 1,
                    label: labels[c].clone(),
                    text: cell.to_string(),
                });
            }
            if c == 0 {
                t = v;
            } else {
                row.push(v);
            }
        }
        if let Some(&previous) = table.time.last() {
            if t < previous {
                return Err(TableError::TimeNotIncreasing {
                    path: p(),
                    line,
                    time: t,
                    previous,
                });
            }
        }
        table.time.push(t);
        table.data.push(row);
    }
    Ok(())
}

/// Formats a table as OpenSim `.sto` text: the name line, `version=1`, `nRows`, `nColumns`
/// (time included), `inDegrees` when set, the other header entries, `endheader`, then the
/// tab-separated labels and rows, every number in the shortest text that reads back to the
/// same bits. The workspace's one `.sto` formatter ([`write_sto`] writes it to a file).
pub fn format_sto(table: &Table) -> Result<String, TableError> {
    table.validate()?;
    let mut s = String::new();
    let name = if table.name.is_empty() {
        "table"
    } else {
        table.name.as_str()
    };
    // `write!` into a String cannot fail.
    let _ = writeln!(s, "{name}");
    let _ = writeln!(s, "version=1");
    let _ = writeln!(s, "nRows={}", table.n_rows());
    let _ = writeln!(s, "nColumns={}", table.n_columns() + 1);
    if let Some(d) = table.in_degrees {
        let _ = writeln!(s, "inDegrees={}", if d { "yes" } else { "no" });
    }
    for (k, v) in &table.metadata {
        if matches!(
            k.as_str(),
            "version" | "nRows" | "nColumns" | "inDegrees" | "range"
        ) {
            continue;
        }
        if k.is_empty() {
            if !v.contains('=') && !v.trim().eq_ignore_ascii_case("endheader") {
                let _ = writeln!(s, "{v}");
            }
        } else {
            let _ = writeln!(s, "{k}={v}");
        }
    }
    let _ = writeln!(s, "endheader");
    s.push_str("time");
    for l in &table.column_labels {
        s.push('\t');
        s.push_str(l);
    }
    s.push('\n');
    write_rows(&mut s, table, '\t');
    Ok(s)
}

/// Formats a table as CSV (`time,label,...` then rows).
pub fn format_csv(table: &Table) -> Result<String, TableError> {
    table.validate()?;
    if let Some(l) = table.column_labels.iter().find(|l| l.contains(',')) {
        return Err(table.inconsistent(format!("label `{l}` holds a comma")));
    }
    let mut s = String::from("time");
    for l in &table.column_labels {
        s.push(',');
        s.push_str(l);
    }
    s.push('\n');
    write_rows(&mut s, table, ',');
    Ok(s)
}

fn write_rows(s: &mut String, table: &Table, sep: char) {
    for (&t, row) in table.time.iter().zip(&table.data) {
        write_number(s, t);
        for &v in row {
            s.push(sep);
            write_number(s, v);
        }
        s.push('\n');
    }
}

/// Writes `v` in the fewest digits that parse back to the same bits (Rust's shortest
/// round-trip formatting): positional for zero and magnitudes in [1e-5, 1e16), with an exponent
/// otherwise (`1e-300`, not 300 zeros). `NaN`, `inf` and `-inf` as Rust writes them, which
/// this crate's reader and OpenSim's (`std::stod`) both read.
fn write_number(s: &mut String, v: f64) {
    let a = v.abs();
    // `write!` into a String cannot fail.
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        let _ = write!(s, "{v}");
    } else {
        let _ = write!(s, "{v:e}");
    }
}

/// Writes a `.sto`/`.mot` file atomically.
pub fn write_sto(path: &Path, table: &Table) -> Result<(), TableError> {
    let text = format_sto(table)?;
    atomic_file::write(path, text.as_bytes()).map_err(|source| TableError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a CSV file atomically.
pub fn write_csv(path: &Path, table: &Table) -> Result<(), TableError> {
    let text = format_csv(table)?;
    atomic_file::write(path, text.as_bytes()).map_err(|source| TableError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> PathBuf {
        PathBuf::from("mem.sto")
    }

    #[test]
    fn old_and_new_headers_parse_alike() {
        let new = "Coords\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nUnits are S.I.\nendheader\ntime\ta\tb\n0\t1\t2\n0.5\t3\t4\n";
        let old = "name Coords\ndatacolumns 3\ndatarows 2\nrange 0 0.5\nendheader\n   time   a   b\n 0  1 2\n 0.5 3 4\n";
        let s = TableReadSettings::default();
        let a = parse_sto(new, &p(), &s).unwrap();
        let b = parse_sto(old, &p(), &s).unwrap();
        assert_eq!(a.name, "Coords");
        assert_eq!(b.name, "Coords");
        assert_eq!(a.in_degrees, Some(true));
        assert_eq!(b.in_degrees, None);
        assert_eq!(a.time, b.time);
        assert_eq!(a.data, b.data);
        assert_eq!(a.column("b"), Some(vec![2.0, 4.0]));
        assert_eq!(
            a.metadata,
            vec![(String::new(), "Units are S.I.".to_string())]
        );
    }

    #[test]
    fn errors_name_line_and_column() {
        let s = TableReadSettings::default();
        let e = parse_sto("x\nendheader\ntime\ta\n0\t1\n1\tabc\n", &p(), &s).unwrap_err();
        assert!(
            matches!(e, TableError::BadValue { line: 5, column: 2, ref label, .. } if label == "a"),
            "{e}"
        );
        let e = parse_sto("x\nendheader\ntime\ta\n0\tNaN\n", &p(), &s).unwrap_err();
        assert!(
            matches!(
                e,
                TableError::NonFinite {
                    line: 4,
                    column: 2,
                    ..
                }
            ),
            "{e}"
        );
        let nan_ok = TableReadSettings {
            allow_non_finite: true,
        };
        let t = parse_sto("x\nendheader\ntime\ta\n0\tNaN\n", &p(), &nan_ok).unwrap();
        assert!(t.data[0][0].is_nan());
        let e = parse_sto("x\nendheader\ntime\ta\tb\n0\t1\n", &p(), &s).unwrap_err();
        assert!(
            matches!(
                e,
                TableError::RaggedRow {
                    line: 4,
                    found: 2,
                    expected: 3,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_sto("x\nversion=1\ntime\ta\n0\t1\n", &p(), &s).unwrap_err();
        assert!(matches!(e, TableError::MissingEndheader { .. }), "{e}");
        let e = parse_sto("x\nendheader\ntime\ta\ta\n0\t1\t2\n", &p(), &s).unwrap_err();
        assert!(
            matches!(
                e,
                TableError::DuplicateLabel {
                    line: 3,
                    first: 2,
                    second: 3,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_sto("x\nendheader\ntime\ta\n1\t1\n0.5\t2\n", &p(), &s).unwrap_err();
        assert!(
            matches!(e, TableError::TimeNotIncreasing { line: 5, .. }),
            "{e}"
        );
        let e = parse_sto("x\nnColumns=3\nendheader\ntime\ta\n0\t1\n", &p(), &s).unwrap_err();
        assert!(
            matches!(
                e,
                TableError::CountMismatch {
                    declared: 3,
                    found: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = parse_csv("t,a\n0,1\n", Path::new("m.csv"), &s).unwrap_err();
        assert!(matches!(e, TableError::NoTimeColumn { line: 1, .. }), "{e}");
    }

    #[test]
    fn round_trip_sto_and_csv_is_exact() {
        let mut t = Table::new(
            "rt",
            vec!["hip_flexion_r".into(), "/jointset/x/y/value".into()],
        );
        t.in_degrees = Some(false);
        t.metadata.push(("DataRate".into(), "100".into()));
        for i in 0..5 {
            let ti = i as f64 * 0.01 + 1e-9;
            t.push_row(ti, vec![(ti * 7.1).sin() / 3.0, -1.0e-17 * i as f64])
                .unwrap();
        }
        let s = TableReadSettings::default();
        let back = parse_sto(&format_sto(&t).unwrap(), &p(), &s).unwrap();
        assert_eq!(
            back, t,
            "shortest round-trip formatting must restore every bit"
        );
        let back = parse_csv(&format_csv(&t).unwrap(), Path::new("rt.csv"), &s).unwrap();
        assert_eq!(back.data, t.data);
        assert_eq!(back.time, t.time);
    }

    /// Bits of every time and value of `t`, for comparisons that tell `-0.0` from `0.0`.
    fn bits(t: &Table) -> (Vec<u64>, Vec<Vec<u64>>) {
        (
            t.time.iter().map(|v| v.to_bits()).collect(),
            t.data
                .iter()
                .map(|r| r.iter().map(|v| v.to_bits()).collect())
                .collect(),
        )
    }

    /// Through the files: the written header is OpenSim's, and every f64, from subnormal to
    /// `f64::MAX`, reads back bit for bit from `.sto` and CSV.
    #[test]
    fn files_round_trip_every_bit_under_opensims_header() {
        let mut t = Table::new("rt", vec!["a".into(), "b".into(), "c".into(), "d".into()]);
        t.in_degrees = Some(false);
        let rows = [
            (1e-300, [0.1 + 0.2, 1e-300, -123456.789, -0.0]),
            (0.1 + 0.2, [5e-324, f64::MAX, f64::MIN_POSITIVE, 1.0 / 3.0]),
            (1.0 / 3.0, [1e16, 9.999999999999998e15, 1e-5, 9.99999e-6]),
            (123456.789, [-2.5e-8, std::f64::consts::PI, -1e308, 0.0]),
        ];
        for (time, row) in rows {
            t.push_row(time, row.to_vec()).unwrap();
        }
        let dir = std::env::temp_dir().join(format!("table_round_trip_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (sto, csv) = (dir.join("rt.sto"), dir.join("rt.csv"));
        write_sto(&sto, &t).unwrap();
        write_csv(&csv, &t).unwrap();
        let text = std::fs::read_to_string(&sto).unwrap();
        let back_sto = read_table(&sto).unwrap();
        let back_csv = read_table(&csv).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let header: Vec<&str> = text.lines().take(7).collect();
        assert_eq!(
            header,
            [
                "rt",
                "version=1",
                "nRows=4",
                "nColumns=5",
                "inDegrees=no",
                "endheader",
                "time\ta\tb\tc\td"
            ]
        );
        assert!(text.contains("\t1e-300\t"), "{text}");
        assert_eq!(bits(&back_sto), bits(&t));
        assert_eq!(bits(&back_csv), bits(&t));
        assert_eq!(back_sto.column_labels, t.column_labels);
        assert_eq!(back_sto.in_degrees, Some(false));
    }

    #[test]
    fn interpolation_is_exact_for_linear_data() {
        let mut t = Table::new("lin", vec!["y".into()]);
        for i in 0..4 {
            let ti = i as f64 * 0.3;
            t.push_row(ti, vec![2.0 * ti - 1.0]).unwrap();
        }
        for &x in &[0.0, 0.1, 0.45, 0.9] {
            let y = t.interpolate_linear(0, x).unwrap();
            assert!((y - (2.0 * x - 1.0)).abs() < 1e-14);
        }
        assert_eq!(
            t.interpolate_linear(0, 5.0),
            Some(t.data[3][0]),
            "clamped past the end"
        );
    }
}
