//! The text of a TRC file as lines and cells: line ends (LF, CRLF, CR), the UTF-8
//! byte-order mark, tab- or whitespace-separated cells, and numeric cells classified
//! as blank, NaN token, number or unparseable. The MOT reader shares these.

use std::borrow::Cow;

/// Splits text into lines without their line ends. Returns the lines and the
/// line-end style ("LF", "CRLF", "CR", "mixed" or "none"). A UTF-8 BOM is
/// dropped; invalid UTF-8 is replaced. A final line end does not start a line.
pub(crate) fn split_lines(bytes: &[u8]) -> (Vec<Cow<'_, str>>, &'static str) {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let has_lf = bytes.contains(&b'\n');
    let sep = if has_lf { b'\n' } else { b'\r' };
    let mut lines = Vec::new();
    let (mut n_crlf, mut n_lf, mut n_cr) = (0usize, 0usize, 0usize);
    let mut pieces = bytes.split(|&b| b == sep).peekable();
    while let Some(piece) = pieces.next() {
        let last = pieces.peek().is_none();
        if last && piece.is_empty() {
            break;
        }
        let mut line = piece;
        if !last {
            if !has_lf {
                n_cr += 1;
            } else if let Some(stripped) = line.strip_suffix(b"\r") {
                n_crlf += 1;
                line = stripped;
            } else {
                n_lf += 1;
            }
        } else if let Some(stripped) = line.strip_suffix(b"\r") {
            line = stripped;
        }
        lines.push(String::from_utf8_lossy(line));
    }
    let style = match (n_lf > 0, n_crlf > 0, n_cr > 0) {
        (true, false, false) => "LF",
        (false, true, false) => "CRLF",
        (false, false, true) => "CR",
        (false, false, false) => "none",
        _ => "mixed",
    };
    (lines, style)
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Delim {
    Tab,
    Whitespace,
}

pub(super) fn cells(line: &str, d: Delim) -> Vec<&str> {
    match d {
        Delim::Tab => line.split('\t').collect(),
        Delim::Whitespace => line.split_whitespace().collect(),
    }
}

/// One numeric cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Tok {
    Blank,
    Nan,
    Num(f64),
    Bad,
}

/// Classifies a cell: blank, a NaN token (any case; also `nan(...)`, `1.#QNAN`,
/// `1.#IND`), a finite number, or something else.
pub(crate) fn classify(cell: &str) -> Tok {
    let t = cell.trim();
    if t.is_empty() {
        return Tok::Blank;
    }
    // Rust's parser takes "nan"/"inf"/"infinity" in any case, with a sign.
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => return Tok::Num(v),
        Ok(v) if v.is_nan() => return Tok::Nan,
        Ok(_) => return Tok::Bad,
        Err(_) => {}
    }
    let unsigned = t.strip_prefix(['+', '-']).unwrap_or(t);
    let lower = unsigned.to_ascii_lowercase();
    if (lower.starts_with("nan(") && lower.ends_with(')'))
        || lower.contains(".#qnan")
        || lower.contains(".#ind")
        || lower.contains(".#snan")
    {
        Tok::Nan
    } else {
        Tok::Bad
    }
}
