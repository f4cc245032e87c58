//! Decoding of input text files.
//!
//! Motion-capture software writes Latin-1 (ISO-8859-1) headers, e.g. `°` or `µ` in units and
//! descriptions of `.trc`, `.sto` and `.mot` files. Tables are therefore read as UTF-8 when the
//! bytes are valid UTF-8 and otherwise as Latin-1, where every byte is the code point of the
//! same value: total and lossless, so no byte is rejected or replaced, and the ASCII digits of
//! the numeric data decode unchanged. (Windows-1252 differs from Latin-1 only in 0x80–0x9F,
//! where Latin-1 gives C1 control characters: still lossless, the text of such a byte is merely
//! not the glyph the exporter meant.) A leading UTF-8 byte-order mark is dropped.
//!
//! XML is held to its declaration: it must be UTF-8 unless it declares ISO-8859-1, as OpenSim's
//! XML parser requires; a byte that is not UTF-8 is an [`InvalidUtf8`] error naming its line,
//! column and byte offset.

use std::path::{Path, PathBuf};

/// A byte that is not UTF-8 in a file that must be UTF-8. Line and column are 1-based, the
/// column counted in bytes from the start of the line; the offset is 0-based from the start of
/// the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{path}` line {line}, column {column} (byte offset {offset}): byte 0x{byte:02X} is not \
     UTF-8, and the XML declares {declared} (save the file as UTF-8, or declare \
     encoding=\"ISO-8859-1\" if it is Latin-1)"
)]
pub struct InvalidUtf8 {
    pub path: PathBuf,
    pub line: usize,
    pub column: usize,
    pub offset: usize,
    pub byte: u8,
    /// The declared encoding as written, or `no encoding (so UTF-8)`.
    pub declared: String,
}

const BOM: &[u8] = b"\xEF\xBB\xBF";

/// Decodes a text table (`table::decode_utf8_or_latin1`, the one decoder of tables, `.trc`
/// files and XML): UTF-8 when valid, otherwise Latin-1 (see the module doc).
pub use ::table::decode_utf8_or_latin1;

/// Decodes an XML file: UTF-8 (a leading byte-order mark dropped), or Latin-1 when the XML
/// declaration says `ISO-8859-1` (or `latin1`); any other file with a byte that is not UTF-8
/// is an error naming the first such byte.
pub fn decode_xml(bytes: Vec<u8>, path: &Path) -> Result<String, InvalidUtf8> {
    let declared = declared_encoding(&bytes);
    match String::from_utf8(bytes) {
        Ok(s) => Ok(decode_utf8_or_latin1(s.into_bytes())),
        Err(e) => {
            let is_latin1 = declared.as_deref().is_some_and(|d| {
                matches!(
                    d.to_ascii_lowercase().as_str(),
                    "iso-8859-1" | "iso8859-1" | "iso_8859-1" | "latin1" | "latin-1" | "l1"
                )
            });
            if is_latin1 {
                return Ok(decode_utf8_or_latin1(e.into_bytes()));
            }
            let offset = e.utf8_error().valid_up_to();
            let bytes = e.into_bytes();
            let before = &bytes[..offset];
            let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
            let line_start = before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            Err(InvalidUtf8 {
                path: path.to_path_buf(),
                line,
                column: offset - line_start + 1,
                offset,
                byte: bytes[offset],
                declared: match declared {
                    Some(d) => format!("encoding=\"{d}\""),
                    None => "no encoding (so UTF-8)".to_string(),
                },
            })
        }
    }
}

/// The `encoding` of an XML declaration (`<?xml version="1.0" encoding="…"?>`) at the start of
/// the file, if any.
fn declared_encoding(bytes: &[u8]) -> Option<String> {
    let b = bytes.strip_prefix(BOM).unwrap_or(bytes);
    let b = b.strip_prefix(b"<?xml")?;
    let end = b.windows(2).position(|w| w == b"?>")?;
    let decl = &b[..end];
    let at = decl.windows(8).position(|w| w == b"encoding")?;
    let rest = &decl[at + 8..];
    let rest = rest
        .trim_ascii_start()
        .strip_prefix(b"=")?
        .trim_ascii_start();
    let quote = *rest.first()?;
    if quote != b'"' && quote != b'\'' {
        return None;
    }
    let value = &rest[1..];
    let close = value.iter().position(|&c| c == quote)?;
    Some(String::from_utf8_lossy(&value[..close]).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin1_bytes_are_their_code_points() {
        let bytes = b"Units \xB0 and \xB5m, 1.5\t-2e-3\n".to_vec();
        assert_eq!(
            decode_utf8_or_latin1(bytes),
            "Units \u{b0} and \u{b5}m, 1.5\t-2e-3\n"
        );
        let utf8 = "Units ° and µm".as_bytes().to_vec();
        assert_eq!(decode_utf8_or_latin1(utf8), "Units ° and µm");
        assert_eq!(decode_utf8_or_latin1(b"\xEF\xBB\xBFtime".to_vec()), "time");
        let all: Vec<u8> = (0..=255).collect();
        let s = decode_utf8_or_latin1(all.clone());
        assert_eq!(
            s.chars().map(|c| c as u32).collect::<Vec<_>>(),
            all.iter().map(|&b| b as u32).collect::<Vec<_>>(),
            "lossless: byte b is U+00bb"
        );
    }

    #[test]
    fn xml_must_be_utf8_unless_it_declares_latin1() {
        let p = Path::new("m.osim");
        let latin1 = b"<?xml version=\"1.0\" encoding='ISO-8859-1'?>\n<a>\xB0</a>".to_vec();
        assert_eq!(
            decode_xml(latin1, p).unwrap(),
            "<?xml version=\"1.0\" encoding='ISO-8859-1'?>\n<a>\u{b0}</a>"
        );
        let bad =
            b"<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<a>\n  <b>5 \xB0</b>\n</a>".to_vec();
        let e = decode_xml(bad, p).unwrap_err();
        assert_eq!((e.line, e.column, e.offset, e.byte), (3, 8, 51, 0xB0));
        assert!(e.to_string().contains("encoding=\"UTF-8\""), "{e}");
        let e = decode_xml(b"<a>\xFF</a>".to_vec(), p).unwrap_err();
        assert_eq!((e.line, e.column, e.offset), (1, 4, 3));
        assert!(e.to_string().contains("no encoding"), "{e}");
    }
}
