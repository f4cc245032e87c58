//! Reading a study file (TOML) so that every error names the file, the line, the column and
//! the key: one reader for every kind of study.
//!
//! TOML files are UTF-8 by the TOML specification, so a file that is not (a study edited in a
//! Latin-1 editor) is refused with the line and byte offset of its first invalid byte rather
//! than decoded by guess. Parse and type errors carry toml's span (turned into line and column)
//! and the dotted key path that `serde_path_to_error` tracked while deserialising.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A study file that cannot be read or parsed; each variant names the file.
#[derive(Debug, Error)]
pub enum TomlFileError {
    #[error("cannot read study file `{path}`: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "`{path}`, line {line}: the byte at offset {offset} is not UTF-8 (a TOML file must be \
         UTF-8: save it again as UTF-8)"
    )]
    NotUtf8 {
        path: PathBuf,
        /// 1-based line of the invalid byte.
        line: usize,
        /// 0-based byte offset of the invalid byte in the file.
        offset: usize,
    },
    #[error("`{path}`{}{}: {message}", place(*line, *column), key_part(key))]
    Parse {
        path: PathBuf,
        /// 1-based line and column of the offending text, when toml reports a span.
        line: Option<usize>,
        column: Option<usize>,
        /// Dotted key path (`weights.kinematics`); empty at the top level.
        key: String,
        message: String,
    },
}

fn place(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(", line {l}, column {c}"),
        (Some(l), None) => format!(", line {l}"),
        _ => String::new(),
    }
}

fn key_part(key: &str) -> String {
    if key.is_empty() {
        String::new()
    } else {
        format!(", key `{key}`")
    }
}

/// The file's text, checked to be UTF-8.
pub fn read_text(path: &Path) -> Result<String, TomlFileError> {
    let bytes = std::fs::read(path).map_err(|source| TomlFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..offset]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        TomlFileError::NotUtf8 {
            path: path.to_path_buf(),
            line,
            offset,
        }
    })
}

/// Deserialises `text` (the contents of `path`, which only names the file in messages).
pub fn parse<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, TomlFileError> {
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = key_path(e.path());
        let inner = e.into_inner();
        let (line, column) = match inner.span() {
            Some(span) => {
                let (l, c) = line_column(text, span.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        TomlFileError::Parse {
            path: path.to_path_buf(),
            line,
            column,
            key,
            message: inner.message().trim_end().to_string(),
        }
    })
}

/// Reads and deserialises a TOML file.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, TomlFileError> {
    parse(&read_text(path)?, path)
}

/// `serde_path_to_error` writes the top level as `.`; the studies call it "no key".
fn key_path(path: &serde_path_to_error::Path) -> String {
    let p = path.to_string();
    if p == "." {
        String::new()
    } else {
        p
    }
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = 1 + before.matches('\n').count();
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (line, 1 + before[line_start..].chars().count())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        #[allow(dead_code)]
        kinematics: f64,
    }
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Outer {
        #[allow(dead_code)]
        name: String,
        #[allow(dead_code)]
        weights: Inner,
    }

    fn err(text: &str) -> String {
        parse::<Outer>(text, Path::new("s.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_value_of_the_wrong_type_names_line_column_and_key() {
        let e = err("name = \"x\"\n\n[weights]\nkinematics = \"high\"\n");
        assert!(
            e.starts_with("`s.toml`, line 4, column 14, key `weights.kinematics`: invalid type"),
            "{e}"
        );
    }

    #[test]
    fn an_unknown_key_is_named_with_its_line() {
        let e = err("kind = \"other\"\nname = \"x\"\n[weights]\nkinematics = 1.0\n");
        assert!(e.contains("line 1, column 1"), "{e}");
        assert!(e.contains("unknown field `kind`"), "{e}");
        let e = err("name = \"x\"\n[weights]\nkinematics = 1.0\nkinematic = 2.0\n");
        assert!(e.contains("line 4, column 1"), "{e}");
        assert!(e.contains("key `weights"), "{e}");
        assert!(e.contains("unknown field `kinematic`"), "{e}");
    }

    #[test]
    fn a_missing_key_names_its_table() {
        let e = err("name = \"x\"\n[weights]\n");
        assert!(e.contains("missing field `kinematics`"), "{e}");
        assert!(e.contains("key `weights`"), "{e}");
    }

    #[test]
    fn syntax_errors_keep_their_place() {
        let e = err("name = \"x\"\n[weights\n");
        assert!(e.starts_with("`s.toml`, line 2, column"), "{e}");
    }

    #[test]
    fn a_latin1_byte_is_named_by_line_and_offset() {
        let dir = std::env::temp_dir().join(format!("sprint-toml-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("latin1.toml");
        // `# 20 °C` in Latin-1 on line 2: 0xB0 at byte offset 11 + 5 = 16.
        std::fs::write(&path, b"name = \"x\"\n# 20 \xb0C\n").unwrap();
        let e = read_text(&path).unwrap_err();
        match &e {
            TomlFileError::NotUtf8 { line, offset, .. } => assert_eq!((*line, *offset), (2, 16)),
            other => panic!("{other}"),
        }
        assert!(e.to_string().contains("latin1.toml`, line 2"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
