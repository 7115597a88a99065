//! Marker sets: a TOML sidecar beside the URDF (`model.urdf` → `model.markers.toml`), one
//! `[[marker]]` table per marker:
//!
//! ```toml
//! [[marker]]
//! name = "r_UA1"          # unique
//! link = "r_humerus"      # a URDF link
//! offset = [0.0, -0.045, -0.1]   # m, in the link frame
//! weight = 1.0            # inverse-kinematics weight, >= 0 (default 1)
//! ```
//!
//! Unknown keys are errors (so a typo such as `ofset` is not silently ignored); errors name the
//! file and the line. [`parse_markers`] reads bytes (no I/O), [`write_markers`] writes the same
//! format back, [`crate::model::Model::set_markers`] resolves the links.

use crate::readers::ReadError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One marker as written in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSpec {
    pub name: String,
    /// URDF link the marker is fixed in.
    pub link: String,
    /// Position in the link frame, m.
    pub offset: [f64; 3],
    /// Inverse-kinematics weight (dimensionless, ≥ 0).
    pub weight: f64,
    /// Line of the `[[marker]]` table in the source file (1-based), if read from one.
    pub line: Option<usize>,
}

impl MarkerSpec {
    pub fn new(name: &str, link: &str, offset: [f64; 3]) -> Self {
        MarkerSpec { name: name.into(), link: link.into(), offset, weight: 1.0, line: None }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    marker: Vec<toml::Spanned<RawMarker>>,
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawMarker {
    name: String,
    link: String,
    offset: [f64; 3],
    #[serde(default = "one")]
    weight: f64,
}

#[derive(Serialize)]
struct WriteFile<'a> {
    marker: Vec<&'a RawMarker>,
}

fn one() -> f64 {
    1.0
}

/// The sidecar path of a URDF: same folder, extension `.urdf` replaced by `.markers.toml`.
pub fn sidecar_path(urdf: &Path) -> PathBuf {
    urdf.with_extension("markers.toml")
}

fn line_of(text: &str, byte: usize) -> usize {
    let end = byte.min(text.len());
    text.as_bytes().get(..end).map(|b| b.iter().filter(|&&c| c == b'\n').count()).unwrap_or(0) + 1
}

/// Parses a marker file. Checks: valid UTF-8 and TOML, only the keys above, non-empty unique
/// names, a link name, finite offsets, finite weight ≥ 0. Link names are checked against a
/// model by [`crate::model::Model::set_markers`].
pub fn parse_markers(bytes: &[u8], file: &str) -> Result<Vec<MarkerSpec>, ReadError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| ReadError::new(file, format!("byte {}", e.valid_up_to()), "not valid UTF-8 text"))?;
    let raw: RawFile = toml::from_str(text).map_err(|e| {
        let at = e.span().map(|s| format!("line {}", line_of(text, s.start))).unwrap_or_default();
        ReadError::new(
            file,
            at,
            format!("{} (expected [[marker]] tables with name, link, offset, weight)", e.message()),
        )
    })?;
    let mut out: Vec<MarkerSpec> = Vec::with_capacity(raw.marker.len());
    for sp in raw.marker {
        let line = line_of(text, sp.span().start);
        let at = format!("line {line}");
        let m = sp.into_inner();
        if m.name.trim().is_empty() {
            return Err(ReadError::new(file, at, "marker name must not be empty"));
        }
        if m.link.trim().is_empty() {
            return Err(ReadError::new(file, at, format!("marker '{}': link must not be empty", m.name)));
        }
        if let Some(prev) = out.iter().find(|o| o.name == m.name) {
            let pl = prev.line.unwrap_or(0);
            return Err(ReadError::new(file, at, format!("marker '{}' is defined twice (first at line {pl})", m.name)));
        }
        if !m.offset.iter().all(|v| v.is_finite()) {
            return Err(ReadError::new(file, at, format!("marker '{}': offset must be 3 finite numbers (m)", m.name)));
        }
        if !(m.weight.is_finite() && m.weight >= 0.0) {
            return Err(ReadError::new(file, at, format!("marker '{}': weight must be a finite number >= 0", m.name)));
        }
        out.push(MarkerSpec { name: m.name, link: m.link, offset: m.offset, weight: m.weight, line: Some(line) });
    }
    Ok(out)
}

/// Writes markers in the format [`parse_markers`] reads (values round-trip exactly).
pub fn write_markers(markers: &[MarkerSpec]) -> Result<String, toml::ser::Error> {
    let raw: Vec<RawMarker> = markers
        .iter()
        .map(|m| RawMarker { name: m.name.clone(), link: m.link.clone(), offset: m.offset, weight: m.weight })
        .collect();
    let body = toml::to_string(&WriteFile { marker: raw.iter().collect() })?;
    Ok(format!("# propel marker set: offset in m in the link frame; weight for inverse kinematics\n\n{body}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "# markers\n[[marker]]\nname = \"r_UA1\"\nlink = \"r_humerus\"\noffset = [0.0, -0.045, -0.1]\n\n\
                        [[marker]]\nname = \"r_grip\"\nlink = \"r_hand\"\noffset = [0.0, 0.02, -0.06]\nweight = 0.5\n";

    #[test]
    fn parses_with_default_weight_and_lines() {
        let m = parse_markers(GOOD.as_bytes(), "m.toml").unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[0].name, "r_UA1");
        assert_eq!(m[0].offset, [0.0, -0.045, -0.1]);
        assert_eq!(m[0].weight, 1.0);
        assert_eq!(m[1].weight, 0.5);
        assert_eq!(m[1].link, "r_hand");
        assert!(m[0].line.is_some() && m[1].line > m[0].line);
    }

    #[test]
    fn round_trips() {
        let mut specs = parse_markers(GOOD.as_bytes(), "m.toml").unwrap();
        specs[0].offset[0] = 0.1 + 0.2; // a non-short decimal
        let text = write_markers(&specs).unwrap();
        let back = parse_markers(text.as_bytes(), "w.toml").unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in specs.iter().zip(&back) {
            assert_eq!((&a.name, &a.link, a.offset, a.weight), (&b.name, &b.link, b.offset, b.weight));
        }
    }

    #[test]
    fn errors_name_the_line() {
        let typo = "[[marker]]\nname = \"a\"\nlink = \"l\"\nofset = [0.0, 0.0, 0.0]\n";
        let e = parse_markers(typo.as_bytes(), "m.toml").unwrap_err();
        assert_eq!(e.file, "m.toml");
        assert!(e.at.starts_with("line "), "{e}");
        assert!(e.to_string().contains("ofset"), "{e}");
        let short = "[[marker]]\nname = \"a\"\nlink = \"l\"\noffset = [0.0, 0.0]\n";
        let e = parse_markers(short.as_bytes(), "m.toml").unwrap_err();
        assert!(e.at.starts_with("line "), "{e}");
        let dup = "[[marker]]\nname = \"a\"\nlink = \"l\"\noffset = [0.0, 0.0, 0.0]\n\n[[marker]]\nname = \"a\"\nlink = \"l\"\noffset = [0.0, 0.0, 1.0]\n";
        let e = parse_markers(dup.as_bytes(), "m.toml").unwrap_err();
        assert_eq!(e.at, "line 6");
        assert!(e.message.contains("twice"), "{e}");
        let neg = "[[marker]]\nname = \"a\"\nlink = \"l\"\noffset = [0.0, 0.0, 0.0]\nweight = -1.0\n";
        assert!(parse_markers(neg.as_bytes(), "m.toml").unwrap_err().message.contains("weight"));
        let e = parse_markers(&[0xff, 0xfe], "m.toml").unwrap_err();
        assert_eq!(e.at, "byte 0");
        assert!(parse_markers(b"", "m.toml").unwrap().is_empty());
    }

    #[test]
    fn sidecar_name() {
        assert_eq!(sidecar_path(Path::new("/a/model.urdf")), PathBuf::from("/a/model.markers.toml"));
    }
}
