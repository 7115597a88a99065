//! The parameter section: group records (negative ids) and parameter records
//! (positive ids) followed through their next-record offsets, the typed values of
//! a parameter (char, byte, int16, float), and lookups by group and name
//! (including the `LABELS`, `LABELS2`, ... series).

use super::BLOCK;
use super::bytes::{Processor, Src, clean_text};
use crate::readers::ReadError;

/// Typed parameter data, in file order (first dimension varies fastest).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValues {
    /// Type -1: characters (raw bytes).
    Char(Vec<u8>),
    /// Type 1: bytes (read as signed).
    Byte(Vec<i8>),
    /// Type 2: 16-bit integers (read as signed; see [`Parameter::u16_values`]).
    Int(Vec<i16>),
    /// Type 4: 32-bit floats.
    Float(Vec<f32>),
}

/// One parameter of a group.
#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    /// Upper-case name.
    pub name: String,
    pub description: String,
    pub locked: bool,
    /// Dimensions (empty for a scalar).
    pub dims: Vec<usize>,
    pub values: ParamValues,
}

impl Parameter {
    /// Number of elements (product of the dimensions; characters for char data).
    pub fn len(&self) -> usize {
        match &self.values {
            ParamValues::Char(v) => v.len(),
            ParamValues::Byte(v) => v.len(),
            ParamValues::Int(v) => v.len(),
            ParamValues::Float(v) => v.len(),
        }
    }
    /// No elements (e.g. dimensions [6, 0]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Numeric values as f64 (int16 signed, bytes signed); empty for char data.
    pub fn f64_values(&self) -> Vec<f64> {
        match &self.values {
            ParamValues::Char(_) => Vec::new(),
            ParamValues::Byte(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ParamValues::Int(v) => v.iter().map(|&x| f64::from(x)).collect(),
            ParamValues::Float(v) => v.iter().map(|&x| f64::from(x)).collect(),
        }
    }
    /// Numeric values as unsigned 16-bit counts (int16 reinterpreted, bytes
    /// unsigned, floats rounded and clamped); empty for char data.
    pub fn u16_values(&self) -> Vec<u16> {
        match &self.values {
            ParamValues::Char(_) => Vec::new(),
            ParamValues::Byte(v) => v.iter().map(|&x| u16::from(x as u8)).collect(),
            ParamValues::Int(v) => v.iter().map(|&x| x as u16).collect(),
            ParamValues::Float(v) => {
                v.iter().map(|&x| if x.is_finite() { x.round().clamp(0.0, 65535.0) as u16 } else { 0 }).collect()
            }
        }
    }
    /// First numeric value as f64.
    pub fn first_f64(&self) -> Option<f64> {
        match &self.values {
            ParamValues::Char(_) => None,
            ParamValues::Byte(v) => v.first().map(|&x| f64::from(x)),
            ParamValues::Int(v) => v.first().map(|&x| f64::from(x)),
            ParamValues::Float(v) => v.first().map(|&x| f64::from(x)),
        }
    }
    /// First numeric value as an unsigned count (see [`Parameter::u16_values`]).
    pub fn first_u16(&self) -> Option<u16> {
        self.u16_values().first().copied()
    }
    /// Char data as fixed-width strings: the first dimension is the width, the
    /// product of the others the count (1-D or scalar: one string). Trailing
    /// blanks and NULs are removed. Empty for numeric data.
    pub fn strings(&self) -> Vec<String> {
        let ParamValues::Char(v) = &self.values else {
            return Vec::new();
        };
        let width = self.dims.first().copied().unwrap_or(v.len());
        if width == 0 {
            // Zero-width strings (e.g. DESCRIPTIONS [0, n]): n empty strings. The
            // count is not backed by data, so it is capped at 65535 (header limit).
            let count = self.dims.iter().skip(1).try_fold(1usize, |a, &d| a.checked_mul(d)).unwrap_or(usize::MAX);
            return vec![String::new(); count.min(usize::from(u16::MAX))];
        }
        v.chunks(width).map(clean_text).collect()
    }
    /// First string of char data.
    pub fn first_string(&self) -> Option<String> {
        self.strings().into_iter().next()
    }
}

/// A parameter group.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Group id (1-127; the file stores it negated on the group record).
    pub id: u8,
    /// Upper-case name; empty for parameters whose group record is missing.
    pub name: String,
    pub description: String,
    pub locked: bool,
    pub params: Vec<Parameter>,
}

impl Group {
    /// Parameter by name (case-insensitive).
    pub fn param(&self, name: &str) -> Option<&Parameter> {
        self.params.iter().find(|p| p.name.eq_ignore_ascii_case(name))
    }
}

/// Parses the parameter section starting at byte `pstart` (its 4-byte header first).
pub(super) fn parse_parameters(
    src: &Src,
    processor: Processor,
    pstart: usize,
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<Vec<Group>, ReadError> {
    let len = src.len;
    let nblocks = usize::from(src.byte(pstart + 2).unwrap_or(0));
    let section_end = pstart.saturating_add(nblocks * BLOCK).min(len);
    let mut groups: Vec<Group> = Vec::new();
    let mut pending: Vec<(u8, Parameter)> = Vec::new();
    let mut p = pstart + 4;
    // Every pass moves `p` forward by at least 4 bytes, so this bound is never reached
    // on a well-formed section; it only makes termination evident.
    let max_records = section_end.saturating_sub(p) / 4 + 1;
    for _ in 0..max_records {
        if p + 2 > section_end {
            break;
        }
        // Both bytes lie within the section (and the file); None only past a prefix.
        let (Some(b0), Some(b1)) = (src.byte(p), src.byte(p + 1)) else {
            break;
        };
        let name_len_raw = b0 as i8;
        let gid = b1 as i8;
        if name_len_raw == 0 || gid == 0 {
            break; // end of the parameter section
        }
        let at = |o: usize| format!("byte {}", o + 1);
        let locked = name_len_raw < 0;
        let name_len = usize::from(name_len_raw.unsigned_abs());
        let name_at = p + 2;
        let Some(name_bytes) = src.get(name_at, name_at + name_len) else {
            return Err(ReadError::new(file, at(p), "parameter record name runs past the end of the file"));
        };
        // Names are A-Z, 0-9 and _ by the standard; some writers use lower case and
        // blanks (Qualisys: "Uncropped Measurement Length"). Control or non-ASCII
        // bytes mean the section is corrupted (or misaligned).
        if !name_bytes.iter().all(|&c| (0x20..=0x7e).contains(&c)) {
            return Err(ReadError::new(
                file,
                at(name_at),
                "corrupted parameter section: record name has control or non-ASCII bytes",
            ));
        }
        let name: String = name_bytes.iter().map(|&c| char::from(c).to_ascii_uppercase()).collect();
        let off_at = name_at + name_len;
        let Some(off_b) = src.rd::<2>(off_at) else {
            return Err(ReadError::new(
                file,
                at(off_at),
                format!("record {name}: offset runs past the end of the file"),
            ));
        };
        let offset = processor.i16(off_b);
        let next = if offset == 0 {
            None
        } else {
            let n = off_at as i64 + i64::from(offset);
            if n < (off_at + 2) as i64 {
                return Err(ReadError::new(
                    file,
                    at(off_at),
                    format!("corrupted parameter section: record {name} has offset {offset}, pointing backwards"),
                ));
            }
            Some(n as usize)
        };
        // The record body may not run past the next record (or the file).
        let body_end = next.map_or(len, |n| n.min(len));
        let body = off_at + 2;
        if gid < 0 {
            let id = gid.unsigned_abs();
            let description = read_description(src, body, body_end, &name, warnings);
            if let Some(g) = groups.iter_mut().find(|g| g.id == id) {
                if g.name.is_empty() {
                    g.name = name.clone();
                    g.description = description;
                    g.locked = locked;
                } else {
                    warnings.push(format!("group id {id} defined twice ({} and {name}); kept {}", g.name, g.name));
                }
            } else {
                groups.push(Group { id, name: name.clone(), description, locked, params: Vec::new() });
            }
        } else {
            let gid = gid.unsigned_abs();
            if let Some(param) = read_parameter(src, processor, body, body_end, next, &name, locked, file, warnings)? {
                pending.push((gid, param));
            }
        }
        let Some(n) = next else {
            break; // offset 0: last record
        };
        if n >= len {
            if n > len {
                warnings.push(format!("record {name}: offset to next record points past the end of the file"));
            }
            break;
        }
        p = n;
    }
    // Attach parameters to their groups.
    let mut seen: std::collections::HashSet<(u8, String)> = std::collections::HashSet::with_capacity(pending.len());
    for (gid, param) in pending {
        let idx = match groups.iter().position(|g| g.id == gid) {
            Some(i) => i,
            None => {
                warnings.push(format!("parameter {} belongs to group id {gid}, which has no group record", param.name));
                groups.push(Group {
                    id: gid,
                    name: String::new(),
                    description: String::new(),
                    locked: false,
                    params: Vec::new(),
                });
                groups.len() - 1
            }
        };
        let g = &mut groups[idx];
        if !seen.insert((g.id, param.name.clone())) {
            warnings.push(format!("parameter {}:{} defined twice; kept the first", g.name, param.name));
        } else {
            g.params.push(param);
        }
    }
    // Merge groups that share a name (seen in Vicon Nexus files).
    let mut merged: Vec<Group> = Vec::new();
    for g in groups {
        match merged.iter_mut().find(|m| !g.name.is_empty() && m.name == g.name) {
            Some(m) => {
                warnings.push(format!("group {} defined twice; parameters merged", g.name));
                let have: std::collections::HashSet<String> = m.params.iter().map(|q| q.name.clone()).collect();
                m.params.extend(g.params.into_iter().filter(|p| !have.contains(&p.name)));
            }
            None => merged.push(g),
        }
    }
    Ok(merged)
}

/// Reads a description-length byte and the description at `at`, within `end`.
fn read_description(src: &Src, at: usize, end: usize, name: &str, warnings: &mut Vec<String>) -> String {
    if at >= end {
        warnings.push(format!("record {name}: description-length byte missing"));
        return String::new();
    }
    // `at` < `end` <= the file length: None only past a prefix.
    let Some(n) = src.byte(at) else {
        return String::new();
    };
    let n = usize::from(n);
    let stop = (at + 1 + n).min(end);
    if at + 1 + n > end {
        warnings.push(format!("record {name}: description runs past the record; truncated"));
    }
    src.get(at + 1, stop).map(clean_text).unwrap_or_default()
}

#[allow(clippy::too_many_arguments)]
fn read_parameter(
    src: &Src,
    processor: Processor,
    body: usize,
    body_end: usize,
    next: Option<usize>,
    name: &str,
    locked: bool,
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<Option<Parameter>, ReadError> {
    let at = |o: usize| format!("byte {}", o + 1);
    let (Some(ty), Some(ndims)) = (src.byte(body), src.byte(body + 1)) else {
        return Err(ReadError::new(file, at(body), format!("parameter {name}: record ends before its data type")));
    };
    let ty = ty as i8;
    let ndims = usize::from(ndims);
    let dims_at = body + 2;
    let Some(dims_b) = src.get(dims_at, dims_at + ndims) else {
        return Err(ReadError::new(
            file,
            at(dims_at),
            format!("parameter {name}: dimensions run past the end of the file"),
        ));
    };
    let dims: Vec<usize> = dims_b.iter().map(|&d| usize::from(d)).collect();
    let elem = match ty {
        -1 | 1 => 1usize,
        2 => 2,
        4 => 4,
        _ => {
            warnings.push(format!("parameter {name}: unknown data type {ty}; skipped"));
            return Ok(None);
        }
    };
    // At most 255^7 elements: use checked arithmetic.
    let count = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let data_len = count.and_then(|c| c.checked_mul(elem));
    let data_at = dims_at + ndims;
    let data_end = data_len.and_then(|l| data_at.checked_add(l));
    let too_big = || {
        ReadError::new(
            file,
            at(data_at),
            format!("parameter {name}: dimensions {dims:?} need more data than the file holds"),
        )
    };
    let Some(data_end) = data_end.filter(|&e| e <= src.len) else {
        return Err(too_big());
    };
    if let Some(n) = next
        && data_end > n
    {
        return Err(ReadError::new(
            file,
            at(data_at),
            format!("parameter {name}: data ({dims:?} x {elem} bytes) run past the next record at byte {}", n + 1),
        ));
    }
    // Within the file (checked above): None only past a prefix.
    let Some(data) = src.get(data_at, data_end) else {
        return Err(too_big());
    };
    let values = match ty {
        -1 => ParamValues::Char(data.to_vec()),
        1 => ParamValues::Byte(data.iter().map(|&b| b as i8).collect()),
        2 => ParamValues::Int(data.chunks_exact(2).map(|c| processor.i16([c[0], c[1]])).collect()),
        _ => ParamValues::Float(data.chunks_exact(4).map(|c| processor.f32([c[0], c[1], c[2], c[3]])).collect()),
    };
    let description = read_description(src, data_end, body_end, name, warnings);
    Ok(Some(Parameter { name: name.to_string(), description, locked, dims, values }))
}

/// Strings of `G:BASE`, `G:BASE2`, `G:BASE3`, ... concatenated.
pub(super) fn string_series(groups: &[Group], group: &str, base: &str) -> Option<Vec<String>> {
    let g = groups.iter().find(|g| !g.name.is_empty() && g.name.eq_ignore_ascii_case(group))?;
    let mut out = g.param(base)?.strings();
    for k in 2..=255 {
        match g.param(&format!("{base}{k}")) {
            Some(p) => out.extend(p.strings()),
            None => break,
        }
    }
    Some(out)
}

/// Parameter `name` of the (named) group `group`, both case-insensitive.
pub(super) fn find_param<'a>(groups: &'a [Group], group: &str, name: &str) -> Option<&'a Parameter> {
    groups.iter().find(|g| !g.name.is_empty() && g.name.eq_ignore_ascii_case(group))?.param(name)
}

/// Numeric `G:BASE`, `G:BASE2`, ... concatenated.
pub(super) fn f64_series(groups: &[Group], group: &str, base: &str) -> Option<Vec<f64>> {
    let g = groups.iter().find(|g| !g.name.is_empty() && g.name.eq_ignore_ascii_case(group))?;
    let mut out = g.param(base)?.f64_values();
    for k in 2..=255 {
        match g.param(&format!("{base}{k}")) {
            Some(p) => out.extend(p.f64_values()),
            None => break,
        }
    }
    Some(out)
}

/// Two 16-bit words (low, high) as one 32-bit number.
pub(super) fn two_words(p: &Parameter) -> Option<u32> {
    let w = p.u16_values();
    match w.as_slice() {
        [lo, hi, ..] => Some(u32::from(*lo) + (u32::from(*hi) << 16)),
        [lo] => Some(u32::from(*lo)),
        [] => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::c3d::parse;
    use crate::readers::c3d::tests::{Builder, int_file};

    #[test]
    fn malformed_parameter_sections_error_or_recover() {
        let base = int_file(Processor::Intel);
        // Offset pointing backwards in the first record (group POINT at byte 516).
        let mut f = base.clone();
        f[516 + 2 + 5..516 + 2 + 5 + 2].copy_from_slice(&(-4i16).to_le_bytes());
        let e = parse(&f, "b.c3d").unwrap_err();
        assert!(e.message.contains("backwards"), "{e}");
        // Control bytes in a name.
        let mut f = base.clone();
        f[516 + 3] = 0x01;
        assert!(parse(&f, "n.c3d").unwrap_err().message.contains("name"));
        // Parameter declaring more data than the file holds.
        let mut b = Builder::new(Processor::Intel);
        b.group(1, "POINT");
        b.raw(1, "BIG", 4, &[255, 255], &[]);
        assert!(parse(&b.file(0, 0, 1, 0, -1.0, 0, 10.0, &[]), "x.c3d").is_err());
        // Missing description-length byte (record ends with its data): recovered.
        let mut b = Builder::new(Processor::Intel);
        b.group(1, "POINT");
        b.recs.extend([4, 1]);
        b.recs.extend(b"RATE");
        b.recs.extend(8i16.to_le_bytes()); // 2 + 1 + 1 + 4: no description byte
        b.recs.extend([4, 0]);
        b.recs.extend(25.0f32.to_le_bytes());
        b.int(1, "USED", &[0], &[]);
        let c = parse(&b.file(0, 0, 1, 0, -1.0, 0, 10.0, &[]), "m.c3d").unwrap();
        assert_eq!(c.point_rate, 25.0);
        assert_eq!(c.param("POINT:USED").and_then(Parameter::first_u16), Some(0));
        assert!(c.warnings.iter().any(|w| w.contains("description-length")));
    }
}
