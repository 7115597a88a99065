//! C3D reader (and a small writer), written from the C3D User Guide (c3d.org).
//!
//! A C3D file is a sequence of 512-byte blocks: a header block, a parameter
//! section (groups and parameters describing the data) and a data section with
//! one record per 3-D frame (points, then analog samples).
//!
//! What is handled:
//! - Header: parameter block pointer (byte 1), key 0x50 (byte 2), point count,
//!   analog words per frame, first/last frame, maximum interpolation gap, scale
//!   (negative = float storage), data start block, analog samples per frame,
//!   frame rate, and the header event block (label range key 12345, event count,
//!   18 times, display flags, 4-character labels).
//! - Processor types from the parameter section: 84 Intel (little-endian IEEE),
//!   85 DEC (little-endian words, VAX F-floats: 16-bit words swapped, exponent
//!   bias two higher, i.e. IEEE value / 4) and 86 MIPS/SGI (big-endian IEEE), in
//!   the header, the parameters and the data.
//! - Parameters: groups (negative ids) and parameters (positive ids), locked flag,
//!   names, next-record offsets, data types -1 char, 1 byte, 2 int16, 4 float,
//!   dimensions and descriptions. Records are followed through their offsets
//!   only; a record starting past the declared parameter block count is not read
//!   (the count is part of the section header). Tolerated with a warning: a
//!   missing description-length byte, descriptions running past the record,
//!   unknown data types (record skipped), parameters of undefined groups,
//!   duplicate group names (merged) and offsets past the end of the file (the
//!   section ends there). Refused with a [`ReadError`]: offsets pointing
//!   backwards, names with non-printable bytes (a corrupted section), data
//!   running past the next record or the end of the file. The loop is bounded by
//!   the section size and always moves forward.
//! - Points: int16 (scaled by |POINT:SCALE|) or float32 storage; 4th word:
//!   residual = low byte x |scale|, camera mask = high byte (for float storage
//!   the 4th word is a float holding that 16-bit value); a negative 4th word marks
//!   an invalid sample, and NaN coordinates with a residual >= 0 are invalid too.
//!   Invalid samples have NaN coordinates.
//! - Analog: int16 (unsigned when ANALOG:FORMAT = UNSIGNED) or float32; value =
//!   (raw - OFFSET) x SCALE x GEN_SCALE, OFFSET read as uint16 when the format is
//!   unsigned or when it does not fit the signed ANALOG:BITS range (default 12
//!   bits; BTK's rule). OFFSET stored as float is accepted.
//! - Fallbacks: POINT:USED -> header word 2; POINT:SCALE -> header scale;
//!   POINT:RATE -> header rate; ANALOG:USED -> header word 3 / word 10; ANALOG:RATE
//!   -> samples per frame x point rate; POINT:DATA_START = 0 -> header word 9; a
//!   file without parameters is read from the header alone.
//! - Frames: the header first/last frame as stored; when the header is saturated
//!   (last frame 65535, or last < first) the count comes from, in this order,
//!   TRIAL:ACTUAL_START_FIELD/ACTUAL_END_FIELD (two 16-bit words each),
//!   POINT:LONG_FRAMES (float), a float POINT:FRAMES, or the 16-bit POINT:FRAMES.
//!   Only the frames actually present in the file are read (`frames_stored`, which
//!   can be fewer than declared), so allocations are bounded by the input size.
//! - Time: frame 1 is t = 0 (C3D event times use the same origin), so the first
//!   stored frame is at (first frame - 1) / rate.
//! - Labels: POINT:LABELS (+ LABELS2, LABELS3, ... for more than 255 points),
//!   ANALOG:LABELS (+2, ...), DESCRIPTIONS and UNITS likewise; fixed-width strings
//!   with trailing blanks and NULs removed, leading and inner blanks kept.
//! - EVENT group (LABELS, CONTEXTS, TIMES as 2 x N minutes/seconds, USED), header
//!   events, and the FORCE_PLATFORM parameters (USED, TYPE, CHANNEL, ORIGIN,
//!   CORNERS, CAL_MATRIX presence).
//!
//! [`to_recording`] converts to SI (m) and the ISB frame and records what it did.
//! [`C3dStream`] reads a file from disk (or any `Read + Seek`) block by block with the
//! same header/parameter parsing, frame decoding and conversion as [`parse`] and
//! [`to_recording`], so memory is bounded by the block size, not the file size.
//! [`C3dWriter`] writes Intel/float C3D files (streaming, frame by frame): parameter
//! section at block 2, POINT/ANALOG/EVENT/TRIAL/FORCE_PLATFORM/MANUFACTURER groups,
//! invalid points as zeros with a 4th word of -1. Trials longer than 65535 frames
//! get header last frame 65535, POINT:FRAMES 0xFFFF, POINT:LONG_FRAMES and the
//! TRIAL start/end pair (ezc3d 1.7.2 and python-c3d 0.6.0 read such files whole).

use crate::readers::ReadError;
use crate::series::{AxisMap, Channel, ChannelKind, Event, ISB_FRAME, Recording, Samples, TimeSeries};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};

const BLOCK: usize = 512;
/// Header key (byte 2 of the file and of the parameter section).
const C3D_KEY: u8 = 0x50;
/// Key value of header words 148 and 150.
const KEY_12345: u16 = 12345;
/// Maximum number of header events.
const MAX_HEADER_EVENTS: usize = 18;

// ---------------------------------------------------------------------------
// Basic types
// ---------------------------------------------------------------------------

/// Processor type of the file (byte 4 of the parameter section).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// 84: little-endian, IEEE floats.
    Intel,
    /// 85: little-endian 16-bit words, VAX F-floats.
    Dec,
    /// 86: big-endian, IEEE floats (SGI/MIPS).
    Mips,
}

impl Processor {
    /// From the processor byte of the parameter section (84, 85, 86).
    pub fn from_byte(b: u8) -> Option<Self> {
        match b {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }
    /// The processor byte (84, 85, 86).
    pub fn byte(self) -> u8 {
        match self {
            Processor::Intel => 84,
            Processor::Dec => 85,
            Processor::Mips => 86,
        }
    }
    /// "intel", "dec" or "mips".
    pub fn as_str(self) -> &'static str {
        match self {
            Processor::Intel => "intel",
            Processor::Dec => "dec",
            Processor::Mips => "mips",
        }
    }
    fn describe(self) -> &'static str {
        match self {
            Processor::Intel => "Intel (84, little-endian IEEE)",
            Processor::Dec => "DEC (85, VAX floats)",
            Processor::Mips => "MIPS/SGI (86, big-endian IEEE)",
        }
    }
    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        }
    }
    fn i16(self, b: [u8; 2]) -> i16 {
        match self {
            Processor::Mips => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        }
    }
    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => dec_to_f32(b),
        }
    }
}

/// Converts a DEC (VAX F-floating) value, as its 4 bytes appear in the file, to
/// an IEEE float. The first 16-bit word (little-endian) holds the sign, the
/// 8-bit exponent (bias 128, hidden bit at 0.1) and the high fraction bits; the
/// second word the low fraction bits. The value equals the IEEE number with the
/// same bit layout divided by 4. Exponent 0 is zero (or, with the sign set, the
/// VAX reserved operand, returned as NaN).
pub fn dec_to_f32(b: [u8; 4]) -> f32 {
    let hi = u32::from(u16::from_le_bytes([b[0], b[1]]));
    let lo = u32::from(u16::from_le_bytes([b[2], b[3]]));
    let bits = (hi << 16) | lo;
    let negative = bits >> 31 == 1;
    let exp = ((bits >> 23) & 0xff) as i32;
    let frac = bits & 0x7f_ffff;
    if exp == 0 {
        return if negative { f32::NAN } else { 0.0 };
    }
    let v = (1.0 + f64::from(frac) / 8_388_608.0) * 2f64.powi(exp - 129);
    (if negative { -v } else { v }) as f32
}

/// Storage of the point (and analog) data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Storage {
    /// 16-bit integers, points scaled by |POINT:SCALE|.
    Int,
    /// 32-bit floats (POINT:SCALE negative).
    Float,
}

impl Storage {
    /// "int" or "float".
    pub fn as_str(self) -> &'static str {
        match self {
            Storage::Int => "int",
            Storage::Float => "float",
        }
    }
    fn word_bytes(self) -> usize {
        match self {
            Storage::Int => 2,
            Storage::Float => 4,
        }
    }
}

/// The bytes of a file, or of a prefix of it, with the length of the whole file.
///
/// Header and parameter parsing read through this. Reading past the bytes held fails
/// (as reading past the end of the file does) and the end asked for is remembered, so
/// that [`C3dStream`], which holds only a prefix, can load more and parse again until
/// no read falls outside its prefix; the result is then the one the whole file gives.
/// With the whole file in memory it is a plain slice.
struct Src<'a> {
    bytes: &'a [u8],
    /// Length of the whole file (>= `bytes.len()`).
    len: usize,
    /// Largest end offset asked for past `bytes` (0 when none).
    want: Cell<usize>,
}

impl<'a> Src<'a> {
    fn whole(bytes: &'a [u8]) -> Self {
        Src { bytes, len: bytes.len(), want: Cell::new(0) }
    }
    fn prefix(bytes: &'a [u8], len: usize) -> Self {
        Src { bytes, len: len.max(bytes.len()), want: Cell::new(0) }
    }
    /// Bytes `start..end`, or None when they are not all held.
    fn get(&self, start: usize, end: usize) -> Option<&'a [u8]> {
        if end > self.bytes.len() {
            self.want.set(self.want.get().max(end));
        }
        self.bytes.get(start..end)
    }
    fn byte(&self, at: usize) -> Option<u8> {
        self.get(at, at.checked_add(1)?)?.first().copied()
    }
    /// Copies `N` bytes at `at`, or None when they are not all held.
    fn rd<const N: usize>(&self, at: usize) -> Option<[u8; N]> {
        let s = self.get(at, at.checked_add(N)?)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Some(a)
    }
    /// Whether a read fell past the prefix while more of the file exists: parse again
    /// with at least `want_len()` bytes.
    fn short(&self) -> bool {
        self.want.get() > self.bytes.len() && self.bytes.len() < self.len
    }
    /// Prefix length to load next: what was asked for, at least twice what is held, at most the file.
    fn want_len(&self) -> usize {
        self.want.get().max(self.bytes.len().saturating_mul(2)).min(self.len)
    }
}

/// Fixed-width text: trailing blanks and NULs removed, bytes read as Latin-1.
fn clean_text(b: &[u8]) -> String {
    let end = b.iter().rposition(|&c| c != b' ' && c != 0).map_or(0, |i| i + 1);
    b[..end].iter().map(|&c| char::from(c)).collect()
}

// ---------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------

/// One event of the header event block (times in s from the first frame of the trial).
#[derive(Debug, Clone, PartialEq)]
pub struct HeaderEvent {
    /// Up to 4 characters, trailing blanks/NULs removed.
    pub label: String,
    /// Time in s.
    pub time_s: f64,
    /// Display flag byte (1 = displayed).
    pub display: u8,
}

/// The 512-byte header, decoded with the processor's byte order and float format.
#[derive(Debug, Clone, PartialEq)]
pub struct C3dHeader {
    /// Word 1, low byte: block number (1-based) of the parameter section.
    pub parameter_block: u8,
    /// Word 1, high byte: 0x50 in a C3D file.
    pub magic: u8,
    /// Word 2: number of 3-D points.
    pub point_count: u16,
    /// Word 3: analog samples per 3-D frame, all channels (channels x samples per frame).
    pub analog_words_per_frame: u16,
    /// Word 4: first frame number.
    pub first_frame: u16,
    /// Word 5: last frame number.
    pub last_frame: u16,
    /// Word 6: maximum interpolation gap, in frames.
    pub max_interpolation_gap: u16,
    /// Words 7-8: point scale (negative = float storage).
    pub scale: f32,
    /// Word 9: block number (1-based) of the data section.
    pub data_start_block: u16,
    /// Word 10: analog samples per 3-D frame and channel.
    pub analog_samples_per_frame: u16,
    /// Words 11-12: 3-D frame rate in Hz.
    pub frame_rate: f32,
    /// Word 148 = 12345: a label/range section exists.
    pub label_range_key: bool,
    /// Word 149: block of the label/range section.
    pub label_range_block: u16,
    /// Word 150 = 12345: 4-character event labels are used.
    pub event_label_key: bool,
    /// Word 151: number of header events (0-18).
    pub event_count: u16,
    /// The header events (at most 18).
    pub events: Vec<HeaderEvent>,
}

/// Reads the header and the processor type (which decides how the header words are read).
/// Rates in Hz, event times in s, frame numbers and counts as stored.
///
/// Errors: file shorter than 512 bytes, key byte not 0x50, parameter block
/// pointer 0 or 1 or past the end of the file, unknown processor byte.
pub fn parse_header(bytes: &[u8], file: &str) -> Result<(C3dHeader, Processor), ReadError> {
    header_from(&Src::whole(bytes), file)
}

fn header_from(src: &Src, file: &str) -> Result<(C3dHeader, Processor), ReadError> {
    let block = src.get(0, BLOCK).filter(|_| src.len >= BLOCK);
    let Some(&[parameter_block, magic, ..]) = block else {
        return Err(ReadError::new(
            file,
            "byte 0",
            format!("file is {} bytes; a C3D file starts with a 512-byte header", src.len),
        ));
    };
    if magic != C3D_KEY {
        return Err(ReadError::new(file, "byte 2", format!("expected the C3D key 0x50, found 0x{magic:02x}")));
    }
    if parameter_block < 2 {
        return Err(ReadError::new(
            file,
            "byte 1",
            format!("parameter block pointer is {parameter_block}; expected a block number >= 2"),
        ));
    }
    let pstart = (usize::from(parameter_block) - 1) * BLOCK;
    let Some(pb) = src.rd::<4>(pstart) else {
        return Err(ReadError::new(
            file,
            format!("byte {}", pstart + 1),
            format!("parameter section (block {parameter_block}) starts past the end of the file ({} bytes)", src.len),
        ));
    };
    let Some(processor) = Processor::from_byte(pb[3]) else {
        return Err(ReadError::new(
            file,
            format!("byte {}", pstart + 4),
            format!("unknown processor type {}; expected 84 (Intel), 85 (DEC) or 86 (MIPS)", pb[3]),
        ));
    };
    let word = |w: usize| -> u16 { src.rd::<2>((w - 1) * 2).map_or(0, |b| processor.u16(b)) };
    let float = |w: usize| -> f32 { src.rd::<4>((w - 1) * 2).map_or(f32::NAN, |b| processor.f32(b)) };
    let event_count = word(151);
    let n_events = usize::from(event_count).min(MAX_HEADER_EVENTS);
    let mut events = Vec::with_capacity(n_events);
    for i in 0..n_events {
        let time_s = f64::from(float(153 + 2 * i));
        let display = src.byte(376 + i).unwrap_or(0);
        let label = src.get(396 + 4 * i, 400 + 4 * i).map(clean_text).unwrap_or_default();
        events.push(HeaderEvent { label, time_s, display });
    }
    let header = C3dHeader {
        parameter_block,
        magic,
        point_count: word(2),
        analog_words_per_frame: word(3),
        first_frame: word(4),
        last_frame: word(5),
        max_interpolation_gap: word(6),
        scale: float(7),
        data_start_block: word(9),
        analog_samples_per_frame: word(10),
        frame_rate: float(11),
        label_range_key: word(148) == KEY_12345,
        label_range_block: word(149),
        event_label_key: word(150) == KEY_12345,
        event_count,
        events,
    };
    Ok((header, processor))
}

// ---------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------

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
fn parse_parameters(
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

// ---------------------------------------------------------------------------
// The parsed file
// ---------------------------------------------------------------------------

/// One point's samples over the stored frames, in source units and axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointTrack {
    /// x, y, z per frame (source units); NaN when the sample is invalid.
    pub xyz: Vec<[f64; 3]>,
    /// Residual per frame (source units): low byte of the 4th word x |POINT:SCALE|;
    /// -1 when the 4th word is negative (invalid sample).
    pub residual: Vec<f32>,
    /// Camera mask per frame (high byte of the 4th word, bits 0-6); 0 when invalid.
    pub cameras: Vec<u8>,
}

impl PointTrack {
    /// Whether frame `i` holds a valid sample (4th word >= 0 and finite coordinates).
    pub fn valid(&self, i: usize) -> bool {
        let r_ok = self.residual.get(i).is_some_and(|&r| r >= 0.0);
        r_ok && self.xyz.get(i).is_some_and(|p| p.iter().all(|c| c.is_finite()))
    }
}

/// An event of the EVENT group.
#[derive(Debug, Clone, PartialEq)]
pub struct C3dEvent {
    /// EVENT:LABELS entry ("" when missing).
    pub label: String,
    /// EVENT:CONTEXTS entry (None when the parameter is missing).
    pub context: Option<String>,
    /// Time in s (60 x minutes + seconds from EVENT:TIMES), from the first frame of the trial.
    pub time_s: f64,
}

/// FORCE_PLATFORM group parameters (raw, as stored).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForcePlatformInfo {
    /// FORCE_PLATFORM:USED (0 when missing).
    pub used: usize,
    /// FORCE_PLATFORM:TYPE, one per plate.
    pub types: Vec<i32>,
    /// FORCE_PLATFORM:CHANNEL dimensions (e.g. [6, plates]).
    pub channel_dims: Vec<usize>,
    /// FORCE_PLATFORM:CHANNEL, 1-based analog channel numbers, plate after plate.
    pub channel: Vec<i32>,
    /// FORCE_PLATFORM:ORIGIN (3 per plate), source units.
    pub origin: Vec<f64>,
    /// FORCE_PLATFORM:CORNERS (12 per plate), source units.
    pub corners: Vec<f64>,
    /// FORCE_PLATFORM:CAL_MATRIX is present (any size).
    pub has_cal_matrix: bool,
}

/// A parsed C3D file: header, parameters and data in source units and axes.
#[derive(Debug, Clone, PartialEq)]
pub struct C3d {
    pub header: C3dHeader,
    pub processor: Processor,
    pub storage: Storage,
    /// POINT:SCALE (header scale when missing); negative = float storage.
    pub point_scale: f64,
    /// Parameter groups in file order.
    pub groups: Vec<Group>,
    /// One label per point when POINT:LABELS is present (may be shorter than `points`).
    pub point_labels: Vec<String>,
    pub point_descriptions: Vec<String>,
    /// Point rate in Hz (POINT:RATE, or the header rate).
    pub point_rate: f64,
    /// POINT:UNITS (first entry), None when missing.
    pub point_units: Option<String>,
    /// First frame number used for timing (header word 4, or TRIAL:ACTUAL_START_FIELD
    /// when the header frame range is saturated).
    pub first_frame: u32,
    /// Last frame number (header word 5, or from the parameters when saturated).
    pub last_frame: u32,
    /// Frames the header/parameters declare.
    pub frames_declared: usize,
    /// Frames actually present in the file and read.
    pub frames_stored: usize,
    /// Byte offset of the data section.
    pub data_start: usize,
    /// One track per point.
    pub points: Vec<PointTrack>,
    pub analog_labels: Vec<String>,
    pub analog_descriptions: Vec<String>,
    /// ANALOG:UNITS entries, as stored.
    pub analog_units: Vec<String>,
    /// Analog rate in Hz.
    pub analog_rate: f64,
    /// Analog samples per 3-D frame and channel (0 without analog channels).
    pub analog_samples_per_frame: usize,
    /// ANALOG:GEN_SCALE (None when missing; 1 is used then).
    pub analog_gen_scale: Option<f64>,
    /// Per-channel SCALE and OFFSET as applied.
    pub analog_scale: Vec<f64>,
    pub analog_offset: Vec<f64>,
    /// ANALOG:BITS (12 when missing).
    pub analog_bits: u16,
    /// ANALOG:FORMAT = UNSIGNED.
    pub analog_unsigned: bool,
    /// Scaled analog samples, one vector per channel (frames_stored x samples per frame).
    pub analog: Vec<Vec<f64>>,
    /// EVENT group events (empty when the group is missing or empty).
    pub events: Vec<C3dEvent>,
    /// Whether an EVENT group exists.
    pub has_event_group: bool,
    pub force_platforms: Option<ForcePlatformInfo>,
    /// Irregularities that were tolerated.
    pub warnings: Vec<String>,
}

impl C3d {
    /// Group by name (case-insensitive).
    pub fn group(&self, name: &str) -> Option<&Group> {
        self.groups.iter().find(|g| !g.name.is_empty() && g.name.eq_ignore_ascii_case(name))
    }
    /// Parameter by "GROUP:PARAM" (or "GROUP.PARAM").
    pub fn param(&self, key: &str) -> Option<&Parameter> {
        let (g, p) = key.split_once(':').or_else(|| key.split_once('.'))?;
        self.group(g)?.param(p)
    }
    /// Names of the (named) parameter groups, sorted.
    pub fn group_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self.groups.iter().filter(|g| !g.name.is_empty()).map(|g| g.name.clone()).collect();
        v.sort();
        v.dedup();
        v
    }
    /// Number of points (POINT:USED, or header word 2).
    pub fn point_count(&self) -> usize {
        self.points.len()
    }
    /// Number of analog channels (ANALOG:USED, or header word 3 / word 10).
    pub fn analog_count(&self) -> usize {
        self.analog.len()
    }
    /// Analog samples per channel (frames stored x samples per frame).
    pub fn analog_samples_per_channel(&self) -> usize {
        self.analog.first().map_or(0, Vec::len)
    }
}

/// Strings of `G:BASE`, `G:BASE2`, `G:BASE3`, ... concatenated.
fn string_series(groups: &[Group], group: &str, base: &str) -> Option<Vec<String>> {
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

fn find_param<'a>(groups: &'a [Group], group: &str, name: &str) -> Option<&'a Parameter> {
    groups.iter().find(|g| !g.name.is_empty() && g.name.eq_ignore_ascii_case(group))?.param(name)
}

/// Numeric `G:BASE`, `G:BASE2`, ... concatenated.
fn f64_series(groups: &[Group], group: &str, base: &str) -> Option<Vec<f64>> {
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
fn two_words(p: &Parameter) -> Option<u32> {
    let w = p.u16_values();
    match w.as_slice() {
        [lo, hi, ..] => Some(u32::from(*lo) + (u32::from(*hi) << 16)),
        [lo] => Some(u32::from(*lo)),
        [] => None,
    }
}

/// Parses a C3D file held in memory. Coordinates and residuals stay in the source
/// units and axes (see [`C3d::point_units`]), rates are in Hz, analog values are
/// scaled to ANALOG:UNITS. Errors name the byte, header word or parameter.
pub fn parse(bytes: &[u8], file: &str) -> Result<C3d, ReadError> {
    let (mut c3d, layout) = parse_meta(&Src::whole(bytes), file)?;
    let n = c3d.frames_stored;
    for t in &mut c3d.points {
        t.xyz.reserve_exact(n);
        t.residual.reserve_exact(n);
        t.cameras.reserve_exact(n);
    }
    let n_samples = n.saturating_mul(c3d.analog_samples_per_frame);
    for a in &mut c3d.analog {
        a.reserve_exact(n_samples);
    }
    // frames_stored x frame size fits the file (see parse_meta).
    let data = n
        .checked_mul(layout.frame_size)
        .and_then(|l| c3d.data_start.checked_add(l))
        .and_then(|end| bytes.get(c3d.data_start..end))
        .unwrap_or(&[]);
    layout.decode_frames(data, &mut c3d.points, &mut c3d.analog);
    Ok(c3d)
}

/// How one frame record is laid out and decoded (shared by [`parse`] and [`C3dStream`]).
#[derive(Debug, Clone)]
struct FrameLayout {
    processor: Processor,
    storage: Storage,
    /// |POINT:SCALE|.
    scale_abs: f64,
    /// Bytes of the point words of a frame.
    point_bytes: usize,
    /// Bytes of a frame (points, then analog).
    frame_size: usize,
    n_analog: usize,
    analog_unsigned: bool,
    analog_offset: Vec<f64>,
    analog_scale: Vec<f64>,
    /// ANALOG:GEN_SCALE as applied (1 when missing or not finite).
    gen_used: f64,
}

impl FrameLayout {
    /// Decodes whole frames from `data` (a multiple of the frame size; a partial frame
    /// at the end is ignored), appending one sample per frame to each point track and
    /// the frame's analog samples to the channels.
    fn decode_frames(&self, data: &[u8], points: &mut [PointTrack], analog: &mut [Vec<f64>]) {
        if self.frame_size == 0 {
            return;
        }
        for frame in data.chunks_exact(self.frame_size) {
            self.decode_frame(frame, points, analog);
        }
    }

    fn decode_frame(&self, frame: &[u8], points: &mut [PointTrack], analog: &mut [Vec<f64>]) {
        let (storage, processor) = (self.storage, self.processor);
        let w = storage.word_bytes();
        let Some((pdata, adata)) = frame.split_at_checked(self.point_bytes) else {
            return;
        };
        for (track, word) in points.iter_mut().zip(pdata.chunks_exact(4 * w)) {
            decode_point(track, word, storage, processor, self.scale_abs);
        }
        for (k, word) in adata.chunks_exact(w).enumerate() {
            let ch = k % self.n_analog.max(1);
            let raw = match storage {
                Storage::Float => f64::from(processor.f32([word[0], word[1], word[2], word[3]])),
                Storage::Int if self.analog_unsigned => f64::from(processor.u16([word[0], word[1]])),
                Storage::Int => f64::from(processor.i16([word[0], word[1]])),
            };
            if let (Some(v), Some(o), Some(s)) =
                (analog.get_mut(ch), self.analog_offset.get(ch), self.analog_scale.get(ch))
            {
                v.push((raw - o) * s * self.gen_used);
            }
        }
    }
}

/// Header, parameters and everything derived from them: the [`C3d`] with one empty
/// track per point and one empty vector per analog channel, and the frame layout.
/// The data section is not read (only its size, from the file length).
fn parse_meta(src: &Src, file: &str) -> Result<(C3d, FrameLayout), ReadError> {
    let (header, processor) = header_from(src, file)?;
    let mut warnings = Vec::new();
    let pstart = (usize::from(header.parameter_block) - 1) * BLOCK;
    let groups = parse_parameters(src, processor, pstart, file, &mut warnings)?;
    let gp = |g: &str, p: &str| find_param(&groups, g, p);

    // --- points: count, scale, storage, rate, units
    let n_points = match gp("POINT", "USED").and_then(Parameter::first_u16) {
        Some(n) => {
            if n != header.point_count {
                warnings.push(format!("POINT:USED = {n} but header word 2 = {}; using POINT:USED", header.point_count));
            }
            usize::from(n)
        }
        None => usize::from(header.point_count),
    };
    let point_scale = match gp("POINT", "SCALE").and_then(Parameter::first_f64) {
        Some(s) => s,
        None => f64::from(header.scale),
    };
    if !point_scale.is_finite() {
        return Err(ReadError::new(file, "parameter POINT:SCALE", format!("point scale is {point_scale}")));
    }
    let storage = if point_scale < 0.0 { Storage::Float } else { Storage::Int };
    let scale_abs = point_scale.abs();
    let point_rate = match gp("POINT", "RATE").and_then(Parameter::first_f64) {
        Some(r) if r.is_finite() && r > 0.0 => r,
        other => {
            if other.is_some() {
                warnings.push(format!("POINT:RATE = {other:?} is not a rate; using the header rate"));
            }
            f64::from(header.frame_rate)
        }
    };
    let point_units = gp("POINT", "UNITS").and_then(Parameter::first_string).filter(|s| !s.trim().is_empty());
    let mut point_labels = string_series(&groups, "POINT", "LABELS").unwrap_or_default();
    point_labels.truncate(n_points);
    let mut point_descriptions = string_series(&groups, "POINT", "DESCRIPTIONS").unwrap_or_default();
    point_descriptions.truncate(n_points);

    // --- analog layout
    let analog_rate_param = gp("ANALOG", "RATE").and_then(Parameter::first_f64).filter(|r| r.is_finite());
    let header_spf = usize::from(header.analog_samples_per_frame);
    let ratio_spf = match analog_rate_param {
        Some(ar) if ar > 0.0 && point_rate > 0.0 => Some((ar / point_rate).round() as usize),
        Some(_) => Some(0),
        None => None,
    };
    let spf = match (ratio_spf, header_spf) {
        (Some(r), h) => {
            if h != 0 && r != h {
                warnings.push(format!(
                    "ANALOG:RATE / POINT:RATE = {r} but header word 10 = {h}; using the parameter ratio"
                ));
            }
            r
        }
        (None, h) => h,
    };
    let n_analog = match gp("ANALOG", "USED").and_then(Parameter::first_u16) {
        Some(n) => usize::from(n),
        None => {
            if gp("ANALOG", "USED").is_some() {
                warnings.push("ANALOG:USED is empty; channel count from the header".into());
            }
            usize::from(header.analog_words_per_frame).checked_div(spf).unwrap_or(0)
        }
    };
    let spf = if n_analog == 0 { 0 } else { spf };
    let analog_words = n_analog.saturating_mul(spf);
    if n_analog > 0 && analog_words != usize::from(header.analog_words_per_frame) {
        warnings.push(format!(
            "analog channels x samples per frame = {analog_words} but header word 3 = {}",
            header.analog_words_per_frame
        ));
    }
    let analog_rate = match analog_rate_param {
        Some(r) if r > 0.0 => r,
        _ if n_analog > 0 => spf as f64 * point_rate,
        Some(r) => r,
        None => 0.0,
    };

    // --- frames
    let hf = u32::from(header.first_frame);
    let hl = u32::from(header.last_frame);
    let saturated = header.last_frame == u16::MAX || hl < hf;
    let (first_frame, last_frame, frames_declared) = if saturated {
        // In order of exactness: the 32-bit TRIAL pair, POINT:LONG_FRAMES, a float
        // POINT:FRAMES, the larger of the 16-bit POINT:FRAMES and the header range.
        let start = gp("TRIAL", "ACTUAL_START_FIELD").and_then(two_words).unwrap_or(hf);
        let trial = gp("TRIAL", "ACTUAL_END_FIELD")
            .and_then(two_words)
            .filter(|&end| end >= start)
            .map(|end| u64::from(end - start) + 1);
        let float_count = |p: Option<&Parameter>| {
            p.filter(|p| matches!(p.values, ParamValues::Float(_)))
                .and_then(Parameter::first_f64)
                .filter(|v| v.is_finite() && *v >= 0.0)
                .map(|v| v as u64)
        };
        let long_frames = float_count(gp("POINT", "LONG_FRAMES"));
        let float_frames = float_count(gp("POINT", "FRAMES"));
        let short = gp("POINT", "FRAMES")
            .filter(|p| !matches!(p.values, ParamValues::Float(_)))
            .and_then(Parameter::first_u16)
            .map(u64::from)
            .max(if hl >= hf { Some(u64::from(hl - hf) + 1) } else { None });
        let n = trial.or(long_frames).or(float_frames).or(short).unwrap_or(0);
        let n_usize = usize::try_from(n).unwrap_or(usize::MAX);
        let last = u64::from(start).saturating_add(n).saturating_sub(1);
        (start, u32::try_from(last).unwrap_or(u32::MAX), n_usize)
    } else {
        (hf, hl, (hl - hf) as usize + 1)
    };

    // --- data section
    let ds_param = gp("POINT", "DATA_START").and_then(Parameter::first_u16).filter(|&b| b > 0);
    let valid_block = |b: u16| b > u16::from(header.parameter_block) && (usize::from(b) - 1) * BLOCK <= src.len;
    let data_block = match ds_param {
        Some(b) if valid_block(b) => {
            if b != header.data_start_block {
                warnings.push(format!(
                    "POINT:DATA_START = {b} but header word 9 = {}; using POINT:DATA_START",
                    header.data_start_block
                ));
            }
            Some(b)
        }
        _ => {
            if let Some(b) = ds_param {
                warnings.push(format!("POINT:DATA_START = {b} is not a usable block; using header word 9"));
            } else if gp("POINT", "DATA_START").is_some() {
                warnings.push("POINT:DATA_START is 0; using header word 9".into());
            }
            Some(header.data_start_block).filter(|&b| valid_block(b))
        }
    };
    let w = storage.word_bytes();
    let point_bytes = n_points.checked_mul(4 * w);
    let analog_bytes = analog_words.checked_mul(w);
    let frame_size = point_bytes.zip(analog_bytes).and_then(|(a, b)| a.checked_add(b));
    let Some(frame_size) = frame_size else {
        return Err(ReadError::new(
            file,
            "parameter ANALOG:RATE",
            format!("{n_analog} analog channels x {spf} samples per frame give an impossible frame size"),
        ));
    };
    let point_bytes = n_points * 4 * w;
    let (data_start, frames_stored) = match data_block {
        Some(b) => {
            let off = (usize::from(b) - 1) * BLOCK;
            let avail = src.len - off;
            // Without point or analog words a frame takes no bytes: the count is then
            // capped by the input size so that nothing downstream sizes on a bare header value.
            let n = avail.checked_div(frame_size).map_or(frames_declared.min(src.len), |k| frames_declared.min(k));
            (off, n)
        }
        None => {
            if frame_size > 0 && frames_declared > 0 {
                return Err(ReadError::new(
                    file,
                    "header word 9",
                    format!(
                        "data start block {} (POINT:DATA_START {:?}) is not after the parameter block {} or lies past the end of the file",
                        header.data_start_block, ds_param, header.parameter_block
                    ),
                ));
            }
            (src.len, 0)
        }
    };
    if frames_stored < frames_declared {
        warnings.push(format!("{frames_declared} frames declared, {frames_stored} present in the file"));
    }
    if frames_stored > 0 && !(point_rate.is_finite() && point_rate > 0.0) {
        return Err(ReadError::new(
            file,
            "parameter POINT:RATE",
            format!("no usable point rate (POINT:RATE and header word 11 give {point_rate})"),
        ));
    }

    // --- analog scaling
    let analog_gen_scale = gp("ANALOG", "GEN_SCALE").and_then(Parameter::first_f64);
    let gen_used = analog_gen_scale.filter(|g| g.is_finite()).unwrap_or(1.0);
    let analog_bits =
        gp("ANALOG", "BITS").and_then(Parameter::first_u16).filter(|&b| (1..=16).contains(&b)).unwrap_or(12);
    let analog_unsigned = gp("ANALOG", "FORMAT")
        .and_then(Parameter::first_string)
        .is_some_and(|s| s.trim().eq_ignore_ascii_case("UNSIGNED"));
    let scales = f64_series(&groups, "ANALOG", "SCALE").unwrap_or_default();
    let analog_scale: Vec<f64> = (0..n_analog).map(|i| scales.get(i).copied().unwrap_or(1.0)).collect();
    let signed_min = -(1i32 << (analog_bits - 1));
    let offset_is_int = gp("ANALOG", "OFFSET").is_some_and(|p| matches!(p.values, ParamValues::Int(_)));
    let offsets = f64_series(&groups, "ANALOG", "OFFSET").unwrap_or_default();
    let analog_offset: Vec<f64> = (0..n_analog)
        .map(|i| {
            let o = offsets.get(i).copied().unwrap_or(0.0);
            if offset_is_int && o < 0.0 && (analog_unsigned || (o as i32) < signed_min) { o + 65536.0 } else { o }
        })
        .collect();
    let mut analog_labels = string_series(&groups, "ANALOG", "LABELS").unwrap_or_default();
    analog_labels.truncate(n_analog);
    let mut analog_descriptions = string_series(&groups, "ANALOG", "DESCRIPTIONS").unwrap_or_default();
    analog_descriptions.truncate(n_analog);
    let mut analog_units = string_series(&groups, "ANALOG", "UNITS").unwrap_or_default();
    analog_units.truncate(n_analog);

    let points: Vec<PointTrack> = (0..n_points).map(|_| PointTrack::default()).collect();
    let analog: Vec<Vec<f64>> = (0..n_analog).map(|_| Vec::new()).collect();
    let layout = FrameLayout {
        processor,
        storage,
        scale_abs,
        point_bytes,
        frame_size,
        n_analog,
        analog_unsigned,
        analog_offset: analog_offset.clone(),
        analog_scale: analog_scale.clone(),
        gen_used,
    };

    // --- events
    let has_event_group = groups.iter().any(|g| g.name == "EVENT");
    let events = if has_event_group { read_events(&groups, &mut warnings) } else { Vec::new() };

    // --- force platforms
    let force_platforms = groups.iter().find(|g| g.name == "FORCE_PLATFORM").map(|g| {
        let ints = |n: &str| g.param(n).map(|p| p.f64_values().iter().map(|&v| v as i32).collect()).unwrap_or_default();
        let floats = |n: &str| g.param(n).map(Parameter::f64_values).unwrap_or_default();
        ForcePlatformInfo {
            used: g.param("USED").and_then(Parameter::first_u16).map_or(0, usize::from),
            types: ints("TYPE"),
            channel_dims: g.param("CHANNEL").map(|p| p.dims.clone()).unwrap_or_default(),
            channel: ints("CHANNEL"),
            origin: floats("ORIGIN"),
            corners: floats("CORNERS"),
            has_cal_matrix: g.param("CAL_MATRIX").is_some(),
        }
    });

    let c3d = C3d {
        header,
        processor,
        storage,
        point_scale,
        groups,
        point_labels,
        point_descriptions,
        point_rate,
        point_units,
        first_frame,
        last_frame,
        frames_declared,
        frames_stored,
        data_start,
        points,
        analog_labels,
        analog_descriptions,
        analog_units,
        analog_rate,
        analog_samples_per_frame: spf,
        analog_gen_scale,
        analog_scale,
        analog_offset,
        analog_bits,
        analog_unsigned,
        analog,
        events,
        has_event_group,
        force_platforms,
        warnings,
    };
    Ok((c3d, layout))
}

/// Decodes one point sample (4 words) and appends it to `track`.
fn decode_point(track: &mut PointTrack, word: &[u8], storage: Storage, processor: Processor, scale_abs: f64) {
    let (xyz, fourth): ([f64; 3], Option<i32>) = match storage {
        Storage::Int => {
            let v = |k: usize| processor.i16([word[2 * k], word[2 * k + 1]]);
            (
                [f64::from(v(0)) * scale_abs, f64::from(v(1)) * scale_abs, f64::from(v(2)) * scale_abs],
                Some(i32::from(v(3))),
            )
        }
        Storage::Float => {
            let v = |k: usize| processor.f32([word[4 * k], word[4 * k + 1], word[4 * k + 2], word[4 * k + 3]]);
            let f4 = v(3);
            // The 4th word is a float holding the 16-bit residual/camera word.
            let fourth = if f4.is_nan() { None } else { Some(f4.trunc().clamp(-65536.0, 65536.0) as i32) };
            ([f64::from(v(0)), f64::from(v(1)), f64::from(v(2))], fourth)
        }
    };
    match fourth {
        Some(w4) if w4 >= 0 => {
            let finite = xyz.iter().all(|c| c.is_finite());
            track.xyz.push(if finite { xyz } else { [f64::NAN; 3] });
            track.residual.push((f64::from(w4 & 0xff) * scale_abs) as f32);
            track.cameras.push(((w4 >> 8) & 0x7f) as u8);
        }
        _ => {
            track.xyz.push([f64::NAN; 3]);
            track.residual.push(-1.0);
            track.cameras.push(0);
        }
    }
}

/// EVENT:LABELS/CONTEXTS/TIMES/USED.
fn read_events(groups: &[Group], warnings: &mut Vec<String>) -> Vec<C3dEvent> {
    let labels = string_series(groups, "EVENT", "LABELS").unwrap_or_default();
    let contexts = string_series(groups, "EVENT", "CONTEXTS");
    let times_p = find_param(groups, "EVENT", "TIMES");
    let flat = times_p.map(Parameter::f64_values).unwrap_or_default();
    // TIMES is 2 x N (minutes, seconds). A 1-D array of 2N values is read the same way.
    let paired = match times_p.map(|p| p.dims.as_slice()) {
        Some([2, ..]) => true,
        Some([n]) => n % 2 == 0,
        _ => false,
    };
    let times: Vec<f64> = if paired {
        flat.chunks_exact(2).map(|c| 60.0 * c[0] + c[1]).collect()
    } else {
        if !flat.is_empty() {
            warnings.push("EVENT:TIMES is not 2 x N; values read as seconds".into());
        }
        flat
    };
    let used = find_param(groups, "EVENT", "USED").and_then(Parameter::first_u16).map(usize::from);
    let n = used.unwrap_or(times.len().max(labels.len()));
    if n > times.len() {
        warnings.push(format!("EVENT:USED = {n} but EVENT:TIMES holds {} times", times.len()));
    }
    (0..n.min(times.len()))
        .map(|i| C3dEvent {
            label: labels.get(i).cloned().unwrap_or_default(),
            context: contexts.as_ref().map(|c| c.get(i).cloned().unwrap_or_default()),
            time_s: times[i],
        })
        .collect()
}

// ---------------------------------------------------------------------------
// Conversion to a Recording
// ---------------------------------------------------------------------------

/// Factor from a length unit to m, or None when unknown.
fn unit_to_m(unit: &str) -> Option<f64> {
    match unit.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Some(0.001),
        "cm" | "centimeter" | "centimeters" => Some(0.01),
        "dm" => Some(0.1),
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        _ => None,
    }
}

/// "+X", "-z", "Y" -> (axis index, sign).
fn parse_screen_axis(s: &str) -> Option<(usize, f64)> {
    let s = s.trim();
    let (sign, rest) = match s.as_bytes().first()? {
        b'+' => (1.0, &s[1..]),
        b'-' => (-1.0, &s[1..]),
        _ => (1.0, s),
    };
    let axis = match rest.trim().to_ascii_uppercase().as_str() {
        "X" => 0,
        "Y" => 1,
        "Z" => 2,
        _ => return None,
    };
    Some((axis, sign))
}

/// Unique, non-empty channel names (missing labels become `<prefix><n>`, repeats get `_2`, `_3`, ...).
fn unique_names(labels: &[String], n: usize, prefix: &str) -> (Vec<String>, usize) {
    let mut out: Vec<String> = Vec::with_capacity(n);
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::with_capacity(n);
    let mut next_suffix: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let mut renamed = 0;
    for i in 0..n {
        let base = labels.get(i).map(|s| s.trim()).filter(|s| !s.is_empty());
        let mut name = match base {
            Some(s) => s.to_string(),
            None => {
                renamed += 1;
                format!("{prefix}{}", i + 1)
            }
        };
        if seen.contains(&name) {
            // Next free suffix for this base name; the counter keeps this linear.
            let k = next_suffix.entry(name.clone()).or_insert(2);
            while seen.contains(&format!("{name}_{k}")) {
                *k += 1;
            }
            name = format!("{name}_{k}");
            *k += 1;
            renamed += 1;
        }
        seen.insert(name.clone());
        out.push(name);
    }
    (out, renamed)
}

/// Converts a parsed file to a [`Recording`]: stream "markers" (points in m, ISB
/// frame, NaN when invalid, rate = point rate, start = (first frame - 1) / rate)
/// with the events, and stream "analog" (values in ANALOG:UNITS) when the file has
/// analog channels. `axes` overrides the axis decision (otherwise POINT:X_SCREEN =
/// forward and POINT:Y_SCREEN = up; without them the data are assumed ISB-like).
pub fn to_recording(c3d: &C3d, file: &str, axes: Option<AxisMap>) -> Recording {
    into_recording(c3d.clone(), file, axes)
}

/// As [`to_recording`], consuming the parsed file (no copy of the samples).
pub fn into_recording(mut c3d: C3d, file: &str, axes: Option<AxisMap>) -> Recording {
    let conv = point_conversion(&c3d, axes);
    let n = c3d.frames_stored;
    let mut n_invalid = 0usize;
    let mut xyz = Vec::with_capacity(c3d.points.len());
    for track in &mut c3d.points {
        let (mut v, k) = convert_track(std::mem::take(track), &conv);
        v.truncate(n);
        n_invalid += k;
        xyz.push(v);
    }
    let analog_len = c3d.analog.first().map_or(0, Vec::len);
    let mut rec = recording_shell(&c3d, file, &conv, n_invalid, analog_len);
    put_samples(&mut rec.streams, xyz, std::mem::take(&mut c3d.analog));
    rec
}

/// How point coordinates are converted to m and the ISB frame, with the notes that say so.
#[derive(Debug, Clone)]
struct PointConversion {
    factor: f64,
    unit_note: String,
    /// POINT:UNITS, or "mm" when missing.
    source_unit: String,
    map: AxisMap,
    axis_note: String,
}

/// The unit factor (POINT:UNITS) and the axis map (`axes`, else POINT:X_SCREEN/Y_SCREEN).
fn point_conversion(c3d: &C3d, axes: Option<AxisMap>) -> PointConversion {
    // Units.
    let (factor, unit_note) = match c3d.point_units.as_deref() {
        Some(u) => match unit_to_m(u) {
            Some(f) => (f, format!("units: POINT:UNITS '{u}' -> m (x {f})")),
            None => (0.001, format!("units: POINT:UNITS '{u}' not recognised; assumed mm -> m (x 0.001)")),
        },
        None => (0.001, "units: POINT:UNITS missing; assumed mm -> m (x 0.001)".to_string()),
    };
    let source_unit = c3d.point_units.clone().unwrap_or_else(|| "mm".to_string());

    // Axes.
    let xs = c3d.param("POINT:X_SCREEN").and_then(Parameter::first_string);
    let ys = c3d.param("POINT:Y_SCREEN").and_then(Parameter::first_string);
    let (map, axis_note) = match axes {
        Some(m) => (m, format!("axes: given by the caller: {}", m.describe())),
        None => {
            let derived = match (&xs, &ys) {
                (Some(x), Some(y)) => {
                    parse_screen_axis(x).zip(parse_screen_axis(y)).and_then(|(f, u)| AxisMap::from_forward_up(f, u))
                }
                _ => None,
            };
            match derived {
                Some(m) => (
                    m,
                    format!(
                        "axes: from POINT:X_SCREEN '{}' (forward) and POINT:Y_SCREEN '{}' (up): {}",
                        xs.as_deref().unwrap_or(""),
                        ys.as_deref().unwrap_or(""),
                        m.describe()
                    ),
                ),
                None => {
                    let why = match (&xs, &ys) {
                        (Some(x), Some(y)) => format!("POINT:X_SCREEN '{x}' / Y_SCREEN '{y}' not usable"),
                        _ => "no POINT:X_SCREEN/Y_SCREEN".to_string(),
                    };
                    (
                        AxisMap::IDENTITY,
                        format!(
                            "axes: assumed already ISB-like (X forward, Y up) ({why}): {}",
                            AxisMap::IDENTITY.describe()
                        ),
                    )
                }
            }
        }
    };

    PointConversion { factor, unit_note, source_unit, map, axis_note }
}

/// Whether a decoded point sample is valid: 4th word >= 0 and finite coordinates.
fn sample_valid(residual: Option<&f32>, p: &[f64; 3]) -> bool {
    residual.is_some_and(|&r| r >= 0.0) && p.iter().all(|c| c.is_finite())
}

/// One track's samples in m and the ISB frame, NaN where invalid, and the number of invalid samples.
fn convert_track(track: PointTrack, conv: &PointConversion) -> (Vec<[f64; 3]>, usize) {
    let (factor, map) = (conv.factor, conv.map);
    let mut n_invalid = 0usize;
    let mut xyz = track.xyz;
    for (i, p) in xyz.iter_mut().enumerate() {
        if sample_valid(track.residual.get(i), p) {
            *p = map.apply([p[0] * factor, p[1] * factor, p[2] * factor]);
        } else {
            n_invalid += 1;
            *p = [f64::NAN; 3];
        }
    }
    (xyz, n_invalid)
}

/// Moves converted samples into the channels of `streams` ("markers", then "analog"
/// when present); analog channels are padded with NaN to the stream length.
fn put_samples(streams: &mut [TimeSeries], xyz: Vec<Vec<[f64; 3]>>, analog: Vec<Vec<f64>>) {
    if let Some(m) = streams.first_mut() {
        for (ch, v) in m.channels.iter_mut().zip(xyz) {
            ch.samples = Samples::Point(v);
        }
    }
    if let Some(a) = streams.get_mut(1) {
        let len = a.len;
        for (ch, mut v) in a.channels.iter_mut().zip(analog) {
            v.resize(len, f64::NAN);
            ch.samples = Samples::Scalar(v);
        }
    }
}

/// The [`Recording`] of `c3d` without samples: facts, provenance, events, meta and the
/// channels (names, kinds, units) with empty samples; "markers" has `frames_stored`
/// samples and "analog" `analog_len`. `n_invalid` is the number of invalid point samples.
fn recording_shell(c3d: &C3d, file: &str, conv: &PointConversion, n_invalid: usize, analog_len: usize) -> Recording {
    let rate = c3d.point_rate;
    let start_s = if rate > 0.0 { f64::from(c3d.first_frame.max(1) - 1) / rate } else { 0.0 };
    let n = c3d.frames_stored;
    let PointConversion { factor, unit_note, source_unit, map, axis_note } = conv.clone();
    let n_points = c3d.points.len();
    let n_analog = c3d.analog.len();
    let mut facts: Vec<(String, String)> = Vec::new();
    let mut fact = |k: &str, v: String| facts.push((k.to_string(), v));
    fact("format", "C3D".into());
    fact("processor", c3d.processor.describe().into());
    fact("storage", format!("{} (POINT:SCALE {})", c3d.storage.as_str(), c3d.point_scale));
    fact("point count", n_points.to_string());
    fact("point rate", format!("{rate} Hz"));
    fact("frames stored", n.to_string());
    fact("frames declared", c3d.frames_declared.to_string());
    fact("first frame (header)", c3d.header.first_frame.to_string());
    fact("last frame (header)", c3d.header.last_frame.to_string());
    fact("source units", format!("{} ({unit_note})", c3d.point_units.as_deref().unwrap_or("missing")));
    fact("frame decision", axis_note.clone());
    fact("analog channels", n_analog.to_string());
    fact("analog rate", format!("{} Hz", c3d.analog_rate));
    fact("analog samples per frame", c3d.analog_samples_per_frame.to_string());
    let (events, event_source) = if !c3d.events.is_empty() {
        let ev: Vec<Event> = c3d
            .events
            .iter()
            .map(|e| Event {
                name: format!("{} {}", e.context.as_deref().unwrap_or(""), e.label).trim().to_string(),
                time_s: e.time_s,
            })
            .collect();
        (ev, "EVENT group")
    } else {
        let ev: Vec<Event> =
            c3d.header.events.iter().map(|e| Event { name: e.label.trim().to_string(), time_s: e.time_s }).collect();
        (ev, "header event block")
    };
    fact("events", format!("{} ({event_source})", events.len()));
    let fp = match &c3d.force_platforms {
        Some(f) => {
            format!("{} (types {:?}, CAL_MATRIX {})", f.used, f.types, if f.has_cal_matrix { "yes" } else { "no" })
        }
        None => "none (no FORCE_PLATFORM group)".into(),
    };
    fact("force platforms", fp);
    fact("parameter groups", c3d.group_names().join(", "));
    if !c3d.warnings.is_empty() {
        fact("warnings", c3d.warnings.join("; "));
    }

    let (names, renamed) = unique_names(&c3d.point_labels, n_points, "Point");
    let source_line = format!(
        "read {file}: C3D, {}, {} storage, {n_points} points, {n} frames at {rate} Hz (header frames {}-{})",
        c3d.processor.describe(),
        c3d.storage.as_str(),
        c3d.header.first_frame,
        c3d.header.last_frame
    );
    let mut markers = TimeSeries::new("markers", rate, start_s, n);
    markers.frame = ISB_FRAME.to_string();
    markers.provenance.push(source_line.clone());
    markers.provenance.push(unit_note);
    markers.provenance.push(axis_note);
    // Channels are added without samples (TimeSeries::push checks lengths).
    for name in names {
        markers.channels.push(Channel::point(name, ChannelKind::Marker, "m", &source_unit, Vec::new()));
    }
    markers.provenance.push(format!(
        "invalid samples (4th word < 0 or non-finite coordinates) set to NaN: {n_invalid} of {}",
        n_points * n
    ));
    if renamed > 0 {
        markers.provenance.push(format!("{renamed} point labels missing or duplicated; renamed"));
    }
    markers.provenance.push(format!("events from the {event_source}: {}", events.len()));
    markers.events = events;
    markers.meta.insert("source_format".into(), "C3D".into());
    markers.meta.insert("processor".into(), c3d.processor.as_str().into());
    markers.meta.insert("storage".into(), c3d.storage.as_str().into());
    markers.meta.insert("source_units".into(), source_unit.clone());
    markers.meta.insert("unit_factor".into(), factor.to_string());
    markers.meta.insert("axis_map".into(), map.describe());
    markers.meta.insert("first_frame".into(), c3d.first_frame.to_string());
    let mut meta_extra: BTreeMap<String, String> = BTreeMap::new();
    for (i, d) in c3d.point_descriptions.iter().enumerate() {
        if !d.is_empty() {
            meta_extra
                .insert(format!("description:{}", markers.channels.get(i).map_or("", |c| c.name.as_str())), d.clone());
        }
    }
    markers.meta.extend(meta_extra);

    let mut streams = vec![markers];
    if n_analog > 0 {
        let mut analog = TimeSeries::new("analog", c3d.analog_rate, start_s, analog_len);
        analog.provenance.push(source_line);
        analog.provenance.push(format!(
            "analog: {n_analog} channels at {} Hz ({} per frame), value = (raw - OFFSET) x SCALE x GEN_SCALE ({}), units as in ANALOG:UNITS",
            c3d.analog_rate,
            c3d.analog_samples_per_frame,
            c3d.analog_gen_scale.unwrap_or(1.0)
        ));
        let (anames, arenamed) = unique_names(&c3d.analog_labels, n_analog, "Analog");
        if arenamed > 0 {
            analog.provenance.push(format!("{arenamed} analog labels missing or duplicated; renamed"));
        }
        for (i, name) in anames.into_iter().enumerate() {
            let unit = c3d.analog_units.get(i).map(|u| u.trim().to_string()).unwrap_or_default();
            analog.channels.push(Channel::scalar(name, ChannelKind::Analog, &unit, &unit, Vec::new()));
        }
        analog.meta.insert("source_format".into(), "C3D".into());
        streams.push(analog);
    }
    Recording { format: "C3D".into(), source: file.to_string(), facts, streams }
}

/// Parses a C3D file and converts it (see [`parse`] and [`to_recording`]); points in m, ISB frame.
pub fn read(bytes: &[u8], file: &str, axes: Option<AxisMap>) -> Result<Recording, ReadError> {
    Ok(into_recording(parse(bytes, file)?, file, axes))
}

// ---------------------------------------------------------------------------
// Streaming reader
// ---------------------------------------------------------------------------

/// A seekable byte source for [`C3dStream`] (any `Read + Seek + Send`: a file, a cursor).
pub trait ReadSeek: Read + Seek + Send {}

impl<T: Read + Seek + Send + ?Sized> ReadSeek for T {}

/// Bytes of the file loaded first to parse the header and parameters; more is loaded
/// when the parameter records reach further.
const INITIAL_PREFIX: usize = 16 * 1024;
/// Largest read of frame data at once, in bytes (at least one frame is read).
const READ_CHUNK: usize = 1 << 20;

/// The stream layout of the blocks for one axis choice: the channels of the
/// [`recording_header`](C3dStream::recording_header) streams, without samples.
struct BlockTemplate {
    axes: Option<AxisMap>,
    conv: PointConversion,
    streams: Vec<TimeSeries>,
}

/// Reads a C3D file from disk block by block: the header and parameter section first,
/// then frames on demand, so memory is bounded by the block size, not the file size.
///
/// The header, parameters and the samples it gives are exactly those of [`parse`] /
/// [`read`] (the same parsing and decoding code). Opening also reads the data section
/// once, without keeping it, to count the invalid point samples that the recording's
/// provenance reports. A file cut inside a frame ends at the last complete frame.
pub struct C3dStream {
    reader: BufReader<Box<dyn ReadSeek>>,
    file: String,
    /// Everything [`parse`] gives, with empty point tracks and analog channels.
    meta: C3d,
    layout: FrameLayout,
    /// Index (0-based, among the stored frames) of the next frame to decode.
    next_frame: usize,
    /// Invalid point samples in the whole file.
    n_invalid: usize,
    /// Raw frame bytes of the current read.
    buf: Vec<u8>,
    template: Option<BlockTemplate>,
}

impl C3dStream {
    /// Opens a C3D file: reads the header and parameter section (see [`parse`]) and
    /// scans the data once (see [`C3dStream`]). Errors name the file and the byte,
    /// header word, parameter or frame.
    pub fn open(path: &std::path::Path) -> Result<C3dStream, ReadError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path).map_err(|e| ReadError::new(&file, "", format!("cannot open: {e}")))?;
        let len = f.metadata().map_err(|e| ReadError::new(&file, "", format!("cannot read its size: {e}")))?.len();
        C3dStream::from_reader(Box::new(f), &file, len)
    }

    /// As [`C3dStream::open`], over any seekable source holding `file_len` bytes (named
    /// `file` in errors). Reading starts at byte 0 whatever the source's position.
    pub fn from_reader(r: Box<dyn ReadSeek>, file: &str, file_len: u64) -> Result<C3dStream, ReadError> {
        let len = usize::try_from(file_len)
            .map_err(|_| ReadError::new(file, "", format!("file of {file_len} bytes is too large to address")))?;
        let mut reader = BufReader::new(r);
        seek_to(&mut reader, 0, file, "byte 1")?;
        // Parse the header and parameters from a prefix of the file, loading more while
        // a read falls past it (see Src): the result is that of the whole file.
        let mut prefix: Vec<u8> = Vec::new();
        let mut want = len.min(INITIAL_PREFIX);
        let (meta, layout) = loop {
            load_prefix(&mut reader, &mut prefix, want, file)?;
            let src = Src::prefix(&prefix, len);
            let res = parse_meta(&src, file);
            if src.short() {
                want = src.want_len();
                continue;
            }
            break res?;
        };
        drop(prefix);
        let mut s = C3dStream {
            reader,
            file: file.to_string(),
            meta,
            layout,
            next_frame: 0,
            n_invalid: 0,
            buf: Vec::new(),
            template: None,
        };
        s.n_invalid = s.count_invalid()?;
        Ok(s)
    }

    /// The metadata: everything [`parse`] gives (header, parameters, counts, rates in Hz,
    /// analog scaling, events, warnings), with one empty track per point and one empty
    /// vector per analog channel; `frames_stored` = the frames that fit in the file.
    pub fn meta(&self) -> &C3d {
        &self.meta
    }

    /// Frames not yet returned by [`C3dStream::next_block`].
    pub fn frames_left(&self) -> usize {
        self.meta.frames_stored - self.next_frame
    }

    /// What [`to_recording`] returns for the whole file (facts, provenance, events, meta,
    /// frame, channel names/kinds/units; points in m, ISB frame) with every channel's
    /// samples empty and each stream's `len` = its total sample count.
    pub fn recording_header(&self, axes: Option<AxisMap>) -> Recording {
        let conv = point_conversion(&self.meta, axes);
        recording_shell(&self.meta, &self.file, &conv, self.n_invalid, self.analog_len(self.meta.frames_stored))
    }

    /// Decodes the next `max_frames` frames (fewer at the end; 0 is read as 1) and returns
    /// them converted exactly as [`to_recording`] converts: stream "markers" (m, ISB frame
    /// or `axes`, NaN for invalid samples) and, when the file has analog channels,
    /// "analog" (ANALOG:UNITS), each with `start_s` = time in s of the block's first
    /// sample and `len` = the samples in the block. The streams carry rate, frame and
    /// channel names/kinds/units; events, provenance and meta are left empty (they are
    /// in [`C3dStream::recording_header`]). Returns Ok(None) after the last stored frame.
    /// Errors (a read failing) name the file, frame and byte.
    pub fn next_block(
        &mut self,
        max_frames: usize,
        axes: Option<AxisMap>,
    ) -> Result<Option<Vec<TimeSeries>>, ReadError> {
        let left = self.frames_left();
        if left == 0 {
            return Ok(None);
        }
        let n = max_frames.max(1).min(left);
        if self.template.as_ref().is_none_or(|t| t.axes != axes) {
            let conv = point_conversion(&self.meta, axes);
            let mut streams = recording_shell(&self.meta, &self.file, &conv, 0, 0).streams;
            for s in &mut streams {
                s.events.clear();
                s.provenance.clear();
                s.meta.clear();
            }
            self.template = Some(BlockTemplate { axes, conv, streams });
        }
        let mut points: Vec<PointTrack> = (0..self.meta.points.len())
            .map(|_| PointTrack {
                xyz: Vec::with_capacity(n),
                residual: Vec::with_capacity(n),
                cameras: Vec::with_capacity(n),
            })
            .collect();
        let analog_len = self.analog_len(n);
        let mut analog: Vec<Vec<f64>> = (0..self.meta.analog.len()).map(|_| Vec::with_capacity(analog_len)).collect();
        let first = self.next_frame;
        self.read_frames(first, n, |layout, data| layout.decode_frames(data, &mut points, &mut analog))?;
        self.next_frame += n;

        let Some(t) = self.template.as_ref() else {
            return Ok(None); // set above
        };
        let xyz: Vec<Vec<[f64; 3]>> = points.into_iter().map(|p| convert_track(p, &t.conv).0).collect();
        let mut streams = t.streams.clone();
        for s in &mut streams {
            let (i0, len) = if s.name == "analog" { (self.analog_len(first), analog_len) } else { (first, n) };
            s.start_s = if i0 == 0 { s.start_s } else { s.time(i0) };
            s.len = len;
        }
        put_samples(&mut streams, xyz, analog);
        Ok(Some(streams))
    }

    /// Analog samples per channel in `frames` frames.
    fn analog_len(&self, frames: usize) -> usize {
        if self.meta.analog.is_empty() { 0 } else { frames.saturating_mul(self.meta.analog_samples_per_frame) }
    }

    /// Reads stored frames `first..first + count` in chunks of at most READ_CHUNK bytes,
    /// handing each chunk (whole frames) to `f`.
    fn read_frames(
        &mut self,
        first: usize,
        count: usize,
        mut f: impl FnMut(&FrameLayout, &[u8]),
    ) -> Result<(), ReadError> {
        let fs = self.layout.frame_size;
        if fs == 0 || count == 0 {
            return Ok(());
        }
        // Stored frames fit the file, so these offsets do too.
        let pos = self.meta.data_start + first * fs;
        let first_no = u64::from(self.meta.first_frame) + first as u64;
        seek_to(&mut self.reader, pos as u64, &self.file, &format!("frame {first_no} (byte {})", pos + 1))?;
        let per_read = (READ_CHUNK / fs).max(1);
        let mut done = 0;
        while done < count {
            let k = per_read.min(count - done);
            self.buf.resize(k * fs, 0);
            if let Err(e) = self.reader.read_exact(&mut self.buf) {
                let at = pos + done * fs;
                return Err(ReadError::new(
                    &self.file,
                    format!("frame {} (byte {})", first_no + done as u64, at + 1),
                    format!("cannot read {k} frames of {fs} bytes: {e}"),
                ));
            }
            f(&self.layout, &self.buf);
            done += k;
        }
        Ok(())
    }

    /// Number of invalid point samples in the stored frames (one pass over the data).
    fn count_invalid(&mut self) -> Result<usize, ReadError> {
        let n_points = self.meta.points.len();
        if n_points == 0 {
            return Ok(0);
        }
        let mut tracks: Vec<PointTrack> = vec![PointTrack::default(); n_points];
        let mut n_invalid = 0usize;
        self.read_frames(0, self.meta.frames_stored, |layout, data| {
            layout.decode_frames(data, &mut tracks, &mut []);
            for t in &mut tracks {
                n_invalid += t.xyz.iter().enumerate().filter(|&(i, p)| !sample_valid(t.residual.get(i), p)).count();
                t.xyz.clear();
                t.residual.clear();
                t.cameras.clear();
            }
        })?;
        Ok(n_invalid)
    }
}

fn seek_to(r: &mut BufReader<Box<dyn ReadSeek>>, pos: u64, file: &str, at: &str) -> Result<(), ReadError> {
    r.seek(SeekFrom::Start(pos)).map(|_| ()).map_err(|e| ReadError::new(file, at, format!("cannot seek: {e}")))
}

/// Extends `prefix` (the file's first bytes, read in order) to `want` bytes.
fn load_prefix(
    r: &mut BufReader<Box<dyn ReadSeek>>,
    prefix: &mut Vec<u8>,
    want: usize,
    file: &str,
) -> Result<(), ReadError> {
    let have = prefix.len();
    if want <= have {
        return Ok(());
    }
    let got = r.by_ref().take((want - have) as u64).read_to_end(prefix);
    match got {
        Ok(_) if prefix.len() == want => Ok(()),
        Ok(_) => Err(ReadError::new(
            file,
            format!("byte {}", prefix.len() + 1),
            format!("file ends at byte {} but its length was given as more", prefix.len()),
        )),
        Err(e) => Err(ReadError::new(file, format!("byte {}", prefix.len() + 1), format!("cannot read: {e}"))),
    }
}

// ---------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------

/// What to write: an Intel, float-storage C3D file with points (and optionally
/// analog channels and EVENT-group events).
#[derive(Debug, Clone, PartialEq)]
pub struct C3dWriteSpec {
    pub point_labels: Vec<String>,
    /// One per point, or empty.
    pub point_descriptions: Vec<String>,
    /// POINT:UNITS, e.g. "mm" or "m" (the coordinates are written as given).
    pub point_units: String,
    /// Point rate in Hz.
    pub point_rate: f64,
    /// Number of frames that will be written.
    pub n_frames: usize,
    /// Number of the first frame (1 normally).
    pub first_frame: u32,
    /// POINT:X_SCREEN / Y_SCREEN, e.g. "+X" and "+Y" for an ISB-like (Y up) lab.
    pub x_screen: String,
    pub y_screen: String,
    pub analog_labels: Vec<String>,
    /// One per analog channel, or empty.
    pub analog_units: Vec<String>,
    /// Analog samples per point frame (ignored without analog channels).
    pub analog_samples_per_frame: usize,
    /// EVENT group events (context, label, time in s from frame 1).
    pub events: Vec<C3dEvent>,
}

impl C3dWriteSpec {
    /// Points only, mm, ISB-like screen axes (+X forward, +Y up), first frame 1.
    pub fn new(point_labels: Vec<String>, point_rate: f64, n_frames: usize) -> Self {
        C3dWriteSpec {
            point_labels,
            point_descriptions: Vec::new(),
            point_units: "mm".into(),
            point_rate,
            n_frames,
            first_frame: 1,
            x_screen: "+X".into(),
            y_screen: "+Y".into(),
            analog_labels: Vec::new(),
            analog_units: Vec::new(),
            analog_samples_per_frame: 1,
            events: Vec::new(),
        }
    }
}

enum WValue {
    Chars(Vec<String>),
    Str(String),
    Int(Vec<i16>, Vec<usize>),
    Float(Vec<f32>, Vec<usize>),
}

struct WParam {
    group: u8,
    name: String,
    description: String,
    value: WValue,
}

fn ascii(s: &str) -> Vec<u8> {
    s.chars().map(|c| if c.is_ascii() && !c.is_ascii_control() { c as u8 } else { b'_' }).collect()
}

/// Encodes one parameter record (Intel byte order). `offset` points to the next record.
fn encode_param(p: &WParam) -> Result<Vec<u8>, String> {
    let name = ascii(&p.name.to_ascii_uppercase());
    if name.is_empty() || name.len() > 127 {
        return Err(format!("parameter name '{}' must be 1-127 characters", p.name));
    }
    let (ty, dims, data): (i8, Vec<usize>, Vec<u8>) = match &p.value {
        WValue::Str(s) => {
            let b = ascii(s);
            (-1, vec![b.len()], b)
        }
        WValue::Chars(v) => {
            let width = v.iter().map(|s| ascii(s).len()).max().unwrap_or(0).max(1);
            let mut data = Vec::with_capacity(width * v.len());
            for s in v {
                let mut b = ascii(s);
                b.resize(width, b' ');
                data.extend(b);
            }
            (-1, vec![width, v.len()], data)
        }
        WValue::Int(v, dims) => (2, dims.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        WValue::Float(v, dims) => (4, dims.clone(), v.iter().flat_map(|x| x.to_le_bytes()).collect()),
    };
    if dims.len() > 7 || dims.iter().any(|&d| d > 255) {
        return Err(format!("parameter {}: dimensions {dims:?} exceed the C3D limits (7 dims of <= 255)", p.name));
    }
    let desc = ascii(&p.description);
    let desc = &desc[..desc.len().min(255)];
    let offset = 2 + 1 + 1 + dims.len() + data.len() + 1 + desc.len();
    let offset =
        i16::try_from(offset).map_err(|_| format!("parameter {}: record of {offset} bytes is too long", p.name))?;
    let mut out = Vec::with_capacity(name.len() + 4 + usize::try_from(offset).unwrap_or(0));
    out.push(name.len() as u8);
    out.push(p.group);
    out.extend(&name);
    out.extend(offset.to_le_bytes());
    out.push(ty as u8);
    out.push(dims.len() as u8);
    out.extend(dims.iter().map(|&d| d as u8));
    out.extend(data);
    out.push(desc.len() as u8);
    out.extend(desc);
    Ok(out)
}

fn encode_group(id: u8, name: &str, description: &str) -> Vec<u8> {
    let name = ascii(name);
    let desc = ascii(description);
    let desc = &desc[..desc.len().min(255)];
    let mut out = vec![name.len() as u8, (-(id as i8)) as u8];
    out.extend(&name);
    out.extend(((3 + desc.len()) as i16).to_le_bytes());
    out.push(desc.len() as u8);
    out.extend(desc);
    out
}

/// Splits a label list into chunks of 255 for LABELS, LABELS2, ...
fn chunked_strings(group: u8, base: &str, description: &str, v: &[String], out: &mut Vec<WParam>) {
    if v.is_empty() {
        out.push(WParam {
            group,
            name: base.into(),
            description: description.into(),
            value: WValue::Chars(Vec::new()),
        });
        return;
    }
    for (k, chunk) in v.chunks(255).enumerate() {
        let name = if k == 0 { base.to_string() } else { format!("{base}{}", k + 1) };
        out.push(WParam { group, name, description: description.into(), value: WValue::Chars(chunk.to_vec()) });
    }
}

/// Streaming C3D writer (Intel, float storage). Write the frames with
/// [`C3dWriter::write_frame`], then call [`C3dWriter::finish`].
pub struct C3dWriter<W: Write> {
    out: W,
    n_points: usize,
    n_analog: usize,
    spf: usize,
    n_frames: usize,
    written: usize,
    data_bytes: u64,
    buf: Vec<u8>,
}

impl<W: Write> C3dWriter<W> {
    /// Writes the header and the parameter section (rates in Hz; coordinates are later
    /// written in `spec.point_units`). Errors name the limit that the spec exceeds.
    pub fn new(mut out: W, spec: &C3dWriteSpec) -> Result<Self, String> {
        let n_points = spec.point_labels.len();
        let n_analog = spec.analog_labels.len();
        let spf = if n_analog > 0 { spec.analog_samples_per_frame } else { 0 };
        if !(spec.point_rate.is_finite() && spec.point_rate > 0.0) {
            return Err(format!("point rate {} must be a positive number of Hz", spec.point_rate));
        }
        if n_points > u16::MAX as usize {
            return Err(format!("{n_points} points; at most 65535 fit the header"));
        }
        if n_analog > 255 {
            return Err(format!("{n_analog} analog channels; this writer supports at most 255"));
        }
        if n_analog > 0 && spf == 0 {
            return Err("analog channels need at least 1 sample per frame".into());
        }
        let analog_words = n_analog * spf;
        if analog_words > u16::MAX as usize || spf > u16::MAX as usize {
            return Err(format!("{n_analog} channels x {spf} samples per frame do not fit header word 3"));
        }
        if spec.events.len() > 255 {
            return Err(format!("{} events; at most 255 fit EVENT:LABELS", spec.events.len()));
        }
        let first = spec.first_frame;
        if first == 0 || first > u32::from(u16::MAX) {
            return Err(format!("first frame {first} must be 1-65535"));
        }
        let last = u64::from(first) + spec.n_frames as u64 - 1;
        if last > u64::from(u32::MAX) {
            return Err(format!("{} frames do not fit 32-bit frame numbers", spec.n_frames));
        }
        let last = last as u32;
        let header_last = last.min(u32::from(u16::MAX)) as u16;
        let rate = spec.point_rate as f32;
        let analog_rate = if n_analog > 0 { spec.point_rate * spf as f64 } else { spec.point_rate } as f32;
        let words = |v: u32| -> Vec<i16> { vec![(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16] };

        // Parameters (DATA_START is patched once the section size is known).
        let mut params: Vec<WParam> = Vec::new();
        let mut p = |group: u8, name: &str, description: &str, value: WValue| {
            params.push(WParam { group, name: name.into(), description: description.into(), value })
        };
        p(1, "USED", "Number of 3-D points", WValue::Int(vec![n_points as u16 as i16], vec![]));
        p(1, "SCALE", "Negative: float storage", WValue::Float(vec![-1.0], vec![]));
        p(1, "RATE", "3-D frame rate in Hz", WValue::Float(vec![rate], vec![]));
        p(1, "DATA_START", "First block of the 3-D data", WValue::Int(vec![0], vec![]));
        // POINT:FRAMES is a 16-bit count (0xFFFF when longer, as ezc3d writes it); longer
        // trials also get POINT:LONG_FRAMES (float) and the TRIAL start/end pair below.
        let frames16 = spec.n_frames.min(u16::MAX as usize) as u16 as i16;
        p(1, "FRAMES", "Number of 3-D frames (65535 = see POINT:LONG_FRAMES)", WValue::Int(vec![frames16], vec![]));
        if spec.n_frames > u16::MAX as usize {
            p(1, "LONG_FRAMES", "Number of 3-D frames", WValue::Float(vec![spec.n_frames as f32], vec![]));
        }
        p(1, "UNITS", "Units of the 3-D data", WValue::Str(spec.point_units.clone()));
        p(1, "X_SCREEN", "Screen X axis", WValue::Str(spec.x_screen.clone()));
        p(1, "Y_SCREEN", "Screen Y axis", WValue::Str(spec.y_screen.clone()));
        let mut point_params = Vec::new();
        chunked_strings(1, "LABELS", "Point labels", &spec.point_labels, &mut point_params);
        let descs: Vec<String> =
            (0..n_points).map(|i| spec.point_descriptions.get(i).cloned().unwrap_or_default()).collect();
        chunked_strings(1, "DESCRIPTIONS", "Point descriptions", &descs, &mut point_params);
        p(2, "USED", "Number of analog channels", WValue::Int(vec![n_analog as i16], vec![]));
        p(2, "RATE", "Analog sample rate in Hz", WValue::Float(vec![analog_rate], vec![]));
        p(2, "GEN_SCALE", "General analog scale", WValue::Float(vec![1.0], vec![]));
        p(2, "SCALE", "Per-channel analog scale", WValue::Float(vec![1.0; n_analog], vec![n_analog]));
        p(2, "OFFSET", "Per-channel analog offset", WValue::Int(vec![0; n_analog], vec![n_analog]));
        p(2, "FORMAT", "Integer format (unused with float storage)", WValue::Str("SIGNED".into()));
        p(2, "BITS", "ADC resolution", WValue::Int(vec![16], vec![]));
        let units: Vec<String> = (0..n_analog).map(|i| spec.analog_units.get(i).cloned().unwrap_or_default()).collect();
        p(2, "LABELS", "Analog labels", WValue::Chars(spec.analog_labels.clone()));
        p(2, "DESCRIPTIONS", "Analog descriptions", WValue::Chars(vec![String::new(); n_analog]));
        p(2, "UNITS", "Analog units", WValue::Chars(units));
        let ne = spec.events.len();
        p(3, "USED", "Number of events", WValue::Int(vec![ne as i16], vec![]));
        p(3, "LABELS", "Event labels", WValue::Chars(spec.events.iter().map(|e| e.label.clone()).collect()));
        p(
            3,
            "CONTEXTS",
            "Event contexts",
            WValue::Chars(spec.events.iter().map(|e| e.context.clone().unwrap_or_default()).collect()),
        );
        let mut times = Vec::with_capacity(2 * ne);
        for e in &spec.events {
            let t = if e.time_s.is_finite() { e.time_s } else { 0.0 };
            let minutes = (t / 60.0).floor();
            times.push(minutes as f32);
            times.push((t - 60.0 * minutes) as f32);
        }
        p(3, "TIMES", "Event times (minutes, seconds)", WValue::Float(times, vec![2, ne]));
        p(4, "ACTUAL_START_FIELD", "First frame (low, high word)", WValue::Int(words(first), vec![2]));
        p(4, "ACTUAL_END_FIELD", "Last frame (low, high word)", WValue::Int(words(last), vec![2]));
        p(5, "USED", "Number of force platforms", WValue::Int(vec![0], vec![]));
        p(6, "SOFTWARE", "Writing software", WValue::Str("propel".into()));
        params.extend(point_params);

        let groups: [(u8, &str, &str); 6] = [
            (1, "POINT", "3-D point parameters"),
            (2, "ANALOG", "Analog data parameters"),
            (3, "EVENT", "Events"),
            (4, "TRIAL", "Trial frame range"),
            (5, "FORCE_PLATFORM", "Force platform parameters"),
            (6, "MANUFACTURER", "Writing software"),
        ];
        // Section size: 4-byte header, records, 2-byte terminator.
        let mut body: Vec<u8> = Vec::new();
        for (id, name, desc) in groups {
            body.extend(encode_group(id, name, desc));
        }
        let mut data_start_at = None;
        for prm in &params {
            let rec = encode_param(prm)?;
            if prm.group == 1 && prm.name == "DATA_START" {
                // name len, id, name, offset (2), type, ndims -> data
                data_start_at = Some(body.len() + 2 + prm.name.len() + 2 + 2);
            }
            body.extend(rec);
        }
        body.extend([0u8, 0u8]);
        let section = 4 + body.len();
        let nblocks = section.div_ceil(BLOCK);
        if nblocks > 255 {
            return Err(format!("parameter section of {section} bytes exceeds 255 blocks"));
        }
        let data_block = 2 + nblocks;
        if data_block > i16::MAX as usize {
            return Err("data start block does not fit".into());
        }
        if let Some(at) = data_start_at {
            body[at..at + 2].copy_from_slice(&(data_block as i16).to_le_bytes());
        }

        // Header.
        let mut h = vec![0u8; BLOCK];
        let put16 = |h: &mut Vec<u8>, word: usize, v: u16| {
            h[(word - 1) * 2..(word - 1) * 2 + 2].copy_from_slice(&v.to_le_bytes())
        };
        let putf = |h: &mut Vec<u8>, word: usize, v: f32| {
            h[(word - 1) * 2..(word - 1) * 2 + 4].copy_from_slice(&v.to_le_bytes())
        };
        h[0] = 2;
        h[1] = C3D_KEY;
        put16(&mut h, 2, n_points as u16);
        put16(&mut h, 3, analog_words as u16);
        put16(&mut h, 4, first as u16);
        put16(&mut h, 5, header_last);
        put16(&mut h, 6, 0);
        putf(&mut h, 7, -1.0);
        put16(&mut h, 9, data_block as u16);
        // Without analog channels: 1 sample per frame and ANALOG:RATE = POINT:RATE, so
        // that word 10 = ANALOG:RATE / POINT:RATE holds (python-c3d checks this).
        put16(&mut h, 10, spf.max(1) as u16);
        putf(&mut h, 11, rate);
        put16(&mut h, 150, KEY_12345);
        put16(&mut h, 151, 0);

        let mut section_bytes = Vec::with_capacity(nblocks * BLOCK);
        section_bytes.extend([1u8, C3D_KEY, nblocks as u8, Processor::Intel.byte()]);
        section_bytes.extend(body);
        section_bytes.resize(nblocks * BLOCK, 0);
        out.write_all(&h).map_err(|e| e.to_string())?;
        out.write_all(&section_bytes).map_err(|e| e.to_string())?;
        Ok(C3dWriter {
            out,
            n_points,
            n_analog,
            spf,
            n_frames: spec.n_frames,
            written: 0,
            data_bytes: 0,
            buf: Vec::with_capacity((n_points * 4 + analog_words) * 4),
        })
    }

    /// Writes one frame: `points` (one per point, source units; any non-finite
    /// coordinate marks the sample invalid: written as zeros with residual -1) and
    /// `analog` (samples per frame x channels values, sub-sample after sub-sample,
    /// channels in order).
    pub fn write_frame(&mut self, points: &[[f64; 3]], analog: &[f64]) -> Result<(), String> {
        if points.len() != self.n_points {
            return Err(format!("frame {}: {} points given, {} expected", self.written, points.len(), self.n_points));
        }
        if analog.len() != self.n_analog * self.spf {
            return Err(format!(
                "frame {}: {} analog values given, {} expected",
                self.written,
                analog.len(),
                self.n_analog * self.spf
            ));
        }
        if self.written >= self.n_frames {
            return Err(format!("more than the {} frames announced", self.n_frames));
        }
        self.buf.clear();
        for p in points {
            let q = [p[0] as f32, p[1] as f32, p[2] as f32];
            if q.iter().all(|c| c.is_finite()) {
                for c in q {
                    self.buf.extend(c.to_le_bytes());
                }
                self.buf.extend(0f32.to_le_bytes());
            } else {
                self.buf.extend([0u8; 12]);
                self.buf.extend((-1f32).to_le_bytes());
            }
        }
        for &a in analog {
            self.buf.extend((a as f32).to_le_bytes());
        }
        self.out.write_all(&self.buf).map_err(|e| e.to_string())?;
        self.written += 1;
        self.data_bytes += self.buf.len() as u64;
        Ok(())
    }

    /// Checks that all frames were written, pads the data to whole blocks and
    /// returns the output.
    pub fn finish(mut self) -> Result<W, String> {
        if self.written != self.n_frames {
            return Err(format!("{} frames written, {} announced", self.written, self.n_frames));
        }
        let rem = (self.data_bytes % BLOCK as u64) as usize;
        if rem != 0 {
            self.out.write_all(&vec![0u8; BLOCK - rem]).map_err(|e| e.to_string())?;
        }
        self.out.flush().map_err(|e| e.to_string())?;
        Ok(self.out)
    }
}

/// Writes a whole file in memory. `points` holds one vector per point (n_frames
/// samples, source units, non-finite = invalid); `analog` one vector per channel
/// (n_frames x samples per frame values).
pub fn write_c3d(spec: &C3dWriteSpec, points: &[Vec<[f64; 3]>], analog: &[Vec<f64>]) -> Result<Vec<u8>, String> {
    if points.len() != spec.point_labels.len() || points.iter().any(|p| p.len() != spec.n_frames) {
        return Err(format!("points must be {} vectors of {} frames", spec.point_labels.len(), spec.n_frames));
    }
    let spf = if spec.analog_labels.is_empty() { 0 } else { spec.analog_samples_per_frame };
    if analog.len() != spec.analog_labels.len() || analog.iter().any(|a| a.len() != spec.n_frames * spf) {
        return Err(format!("analog must be {} vectors of {} samples", spec.analog_labels.len(), spec.n_frames * spf));
    }
    let mut w = C3dWriter::new(Vec::new(), spec)?;
    let mut frame_points = vec![[0.0; 3]; points.len()];
    let mut frame_analog = vec![0.0; analog.len() * spf];
    for f in 0..spec.n_frames {
        for (dst, src) in frame_points.iter_mut().zip(points) {
            *dst = src[f];
        }
        for s in 0..spf {
            for (c, ch) in analog.iter().enumerate() {
                frame_analog[s * analog.len() + c] = ch[f * spf + s];
            }
        }
        w.write_frame(&frame_points, &frame_analog)?;
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    // ---- a small hand-written C3D builder (test only) ----

    fn e16(p: Processor, v: i16) -> [u8; 2] {
        match p {
            Processor::Mips => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    /// IEEE -> VAX F bytes: VAX value = IEEE bit pattern / 4 (checked independently in
    /// `dec_floats_decode_from_their_bit_layout`), words swapped.
    fn e32(p: Processor, v: f32) -> [u8; 4] {
        match p {
            Processor::Intel => v.to_le_bytes(),
            Processor::Mips => v.to_be_bytes(),
            Processor::Dec => {
                if v == 0.0 {
                    return [0; 4];
                }
                let bits = (v * 4.0).to_bits();
                let hi = ((bits >> 16) as u16).to_le_bytes();
                let lo = (bits as u16).to_le_bytes();
                [hi[0], hi[1], lo[0], lo[1]]
            }
        }
    }

    struct Builder {
        p: Processor,
        recs: Vec<u8>,
    }

    impl Builder {
        fn new(p: Processor) -> Self {
            Builder { p, recs: Vec::new() }
        }
        fn group(&mut self, id: u8, name: &str) {
            self.recs.push(name.len() as u8);
            self.recs.push((-(id as i8)) as u8);
            self.recs.extend(name.as_bytes());
            self.recs.extend(e16(self.p, 3));
            self.recs.push(0);
        }
        fn raw(&mut self, gid: u8, name: &str, ty: i8, dims: &[u8], data: &[u8]) {
            self.recs.push(name.len() as u8);
            self.recs.push(gid);
            self.recs.extend(name.as_bytes());
            let off = 2 + 1 + 1 + dims.len() + data.len() + 1;
            self.recs.extend(e16(self.p, off as i16));
            self.recs.push(ty as u8);
            self.recs.push(dims.len() as u8);
            self.recs.extend(dims);
            self.recs.extend(data);
            self.recs.push(0);
        }
        fn int(&mut self, gid: u8, name: &str, v: &[i16], dims: &[u8]) {
            let d: Vec<u8> = v.iter().flat_map(|&x| e16(self.p, x)).collect();
            self.raw(gid, name, 2, dims, &d);
        }
        fn float(&mut self, gid: u8, name: &str, v: &[f32], dims: &[u8]) {
            let d: Vec<u8> = v.iter().flat_map(|&x| e32(self.p, x)).collect();
            self.raw(gid, name, 4, dims, &d);
        }
        fn chars(&mut self, gid: u8, name: &str, v: &[&str], width: u8) {
            let mut d = Vec::new();
            for s in v {
                let mut b = s.as_bytes().to_vec();
                b.resize(usize::from(width), b' ');
                d.extend(b);
            }
            self.raw(gid, name, -1, &[width, v.len() as u8], &d);
        }
        fn text(&mut self, gid: u8, name: &str, s: &str) {
            self.raw(gid, name, -1, &[s.len() as u8], s.as_bytes());
        }
        /// Header (parameter block 2) + parameter section + data.
        #[allow(clippy::too_many_arguments)]
        fn file(
            self,
            points: u16,
            aw: u16,
            first: u16,
            last: u16,
            scale: f32,
            spf: u16,
            rate: f32,
            data: &[u8],
        ) -> Vec<u8> {
            let p = self.p;
            let mut sec = vec![1u8, 0x50, 0, p.byte()];
            sec.extend(&self.recs);
            sec.extend([0, 0]);
            let nblocks = sec.len().div_ceil(512);
            sec[2] = nblocks as u8;
            sec.resize(nblocks * 512, 0);
            let ds = 2 + nblocks as u16;
            let mut h = vec![0u8; 512];
            h[0] = 2;
            h[1] = 0x50;
            let mut w = |word: usize, b: &[u8]| h[(word - 1) * 2..(word - 1) * 2 + b.len()].copy_from_slice(b);
            w(2, &e16(p, points as i16));
            w(3, &e16(p, aw as i16));
            w(4, &e16(p, first as i16));
            w(5, &e16(p, last as i16));
            w(7, &e32(p, scale));
            w(9, &e16(p, ds as i16));
            w(10, &e16(p, spf as i16));
            w(11, &e32(p, rate));
            let mut out = h;
            out.extend(sec);
            out.extend(data);
            out
        }
    }

    /// 2 points x 3 frames, int storage (scale 0.5), 1 analog channel at 2 samples
    /// per frame (offset 2048, scale 0.01, gen scale 2), in processor format `p`.
    fn int_file(p: Processor) -> Vec<u8> {
        let mut b = Builder::new(p);
        b.group(1, "POINT");
        b.group(2, "ANALOG");
        b.int(1, "USED", &[2], &[]);
        b.float(1, "SCALE", &[0.5], &[]);
        b.float(1, "RATE", &[50.0], &[]);
        b.int(1, "DATA_START", &[3], &[]);
        b.int(1, "FRAMES", &[3], &[]);
        b.chars(1, "LABELS", &[" L1", "R 2"], 4);
        b.text(1, "UNITS", "mm");
        b.text(1, "X_SCREEN", "+X");
        b.text(1, "Y_SCREEN", "+Z");
        b.int(2, "USED", &[1], &[]);
        b.float(2, "RATE", &[100.0], &[]);
        b.float(2, "GEN_SCALE", &[2.0], &[]);
        b.float(2, "SCALE", &[0.01], &[1]);
        b.int(2, "OFFSET", &[2048], &[1]);
        b.chars(2, "LABELS", &["EMG"], 4);
        b.chars(2, "UNITS", &["V"], 2);
        let mut data = Vec::new();
        for f in 0..3i16 {
            // point 1: (10f, 20, -30) raw, 4th word 0x0305 (cameras 3, residual 5)
            for v in [10 * f, 20, -30, 0x0305] {
                data.extend(e16(p, v));
            }
            // point 2: invalid in frame 1 (4th word -1)
            let w4 = if f == 1 { -1 } else { 2 };
            for v in [100, 200, 300, w4] {
                data.extend(e16(p, v));
            }
            for s in 0..2i16 {
                data.extend(e16(p, 2048 + 100 * f + s));
            }
        }
        data.resize(512, 0);
        b.file(2, 2, 1, 3, 0.5, 2, 50.0, &data)
    }

    #[test]
    fn dec_floats_decode_from_their_bit_layout() {
        // VAX F: word 0 = sign | exponent (bias 128) << 7 | fraction high bits; value 0.1f x 2^(e-128).
        // 1.0 = 0.1b x 2^1 -> exponent 129 -> word 0x4080.
        assert_eq!(dec_to_f32([0x80, 0x40, 0, 0]), 1.0);
        // -2.5 = -0.101b x 2^2 -> exponent 130, fraction bit 0.01 -> 0x8000 | 0x4100 | 0x0020.
        assert_eq!(dec_to_f32([0x20, 0xC1, 0, 0]), -2.5);
        // 0.75 = 0.11b x 2^0 -> exponent 128, fraction bits 0.1 (bit 22) -> 0x4000 | 0x0040.
        assert_eq!(dec_to_f32([0x40, 0x40, 0, 0]), 0.75);
        assert_eq!(dec_to_f32([0, 0, 0, 0]), 0.0);
        // low word carries the low fraction bits: 1 + 2^-23 (exponent 129).
        assert_eq!(dec_to_f32([0x80, 0x40, 1, 0]), 1.0 + f32::EPSILON);
    }

    #[test]
    fn int_file_values_in_all_three_processor_formats() {
        for p in [Processor::Intel, Processor::Dec, Processor::Mips] {
            let c = parse(&int_file(p), "t.c3d").unwrap();
            assert_eq!(c.processor, p);
            assert_eq!(c.storage, Storage::Int);
            assert_eq!(c.point_labels, vec![" L1".to_string(), "R 2".to_string()]);
            assert_eq!(c.frames_stored, 3);
            assert_eq!(c.point_rate, 50.0);
            let t = &c.points[0];
            assert_eq!(t.xyz[2], [10.0, 10.0, -15.0]); // (20, 20, -30) x 0.5
            assert_eq!(t.residual[2], 2.5); // low byte 5 x 0.5
            assert_eq!(t.cameras[2], 3);
            assert!(t.valid(2));
            let t2 = &c.points[1];
            assert!(!t2.valid(1) && t2.xyz[1][0].is_nan() && t2.residual[1] == -1.0);
            assert_eq!(t2.residual[0], 1.0);
            // analog: (2048 + 100 f + s - 2048) x 0.01 x 2
            assert_eq!(c.analog_samples_per_frame, 2);
            assert_eq!(c.analog_rate, 100.0);
            let a = &c.analog[0];
            assert_eq!(a.len(), 6);
            for (i, v) in a.iter().enumerate() {
                let (f, s) = (i / 2, i % 2);
                let want = (100 * f + s) as f64 * 0.01f32 as f64 * 2.0;
                assert!((v - want).abs() < 1e-9, "{p:?} sample {i}: {v} vs {want}");
            }
            assert_eq!(c.analog_units, vec!["V".to_string()]);
            assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        }
    }

    #[test]
    fn float_storage_residual_word_and_nan_coordinates() {
        let p = Processor::Intel;
        let mut b = Builder::new(p);
        b.group(1, "POINT");
        b.int(1, "USED", &[3], &[]);
        b.float(1, "SCALE", &[-0.25], &[]);
        b.float(1, "RATE", &[100.0], &[]);
        let mut data = Vec::new();
        // valid, 4th word 0x0208 as a float (cameras 2, residual 8 x 0.25 = 2)
        for v in [1.5f32, -2.0, 3.25, 520.0] {
            data.extend(v.to_le_bytes());
        }
        // NaN coordinates with residual >= 0: invalid
        for v in [f32::NAN, 0.0, 0.0, 4.0] {
            data.extend(v.to_le_bytes());
        }
        // 4th word negative: invalid
        for v in [1.0f32, 1.0, 1.0, -1.0] {
            data.extend(v.to_le_bytes());
        }
        data.resize(512, 0);
        let c = parse(&b.file(3, 0, 1, 1, -0.25, 0, 100.0, &data), "f.c3d").unwrap();
        assert_eq!(c.storage, Storage::Float);
        assert_eq!(c.points[0].xyz[0], [1.5, -2.0, 3.25]);
        assert_eq!(c.points[0].residual[0], 2.0);
        assert_eq!(c.points[0].cameras[0], 2);
        assert!(!c.points[1].valid(0) && c.points[1].residual[0] == 1.0);
        assert!(!c.points[2].valid(0) && c.points[2].residual[0] == -1.0);
    }

    #[test]
    fn analog_offset_rules_follow_format_and_bits() {
        let build = |format: Option<&str>, bits: Option<i16>| {
            let mut b = Builder::new(Processor::Intel);
            b.group(1, "POINT");
            b.group(2, "ANALOG");
            b.int(1, "USED", &[0], &[]);
            b.float(1, "RATE", &[10.0], &[]);
            b.int(2, "USED", &[2], &[]);
            b.float(2, "RATE", &[10.0], &[]);
            b.int(2, "OFFSET", &[-32768, -100], &[2]);
            if let Some(f) = format {
                b.text(2, "FORMAT", f);
            }
            if let Some(bits) = bits {
                b.int(2, "BITS", &[bits], &[]);
            }
            let mut data = Vec::new();
            data.extend(0i16.to_le_bytes());
            data.extend((-1i16).to_le_bytes()); // 65535 when unsigned
            data.resize(512, 0);
            parse(&b.file(0, 2, 1, 1, 1.0, 1, 10.0, &data), "a.c3d").unwrap()
        };
        // Default 12 bits: -32768 does not fit the signed range -> 32768; -100 fits -> -100.
        let c = build(None, None);
        assert_eq!(c.analog_offset, vec![32768.0, -100.0]);
        assert_eq!(c.analog[0][0], -32768.0);
        assert_eq!(c.analog[1][0], -1.0 + 100.0);
        // 16 bits signed: both offsets fit.
        let c = build(Some("SIGNED"), Some(16));
        assert_eq!(c.analog_offset, vec![-32768.0, -100.0]);
        // UNSIGNED: offsets and samples as uint16.
        let c = build(Some("UNSIGNED"), Some(16));
        assert_eq!(c.analog_offset, vec![32768.0, 65436.0]);
        assert_eq!(c.analog[1][0], 65535.0 - 65436.0);
    }

    #[test]
    fn header_only_file_and_data_start_fallbacks() {
        // No parameters at all: counts, rate, scale from the header.
        let mut data = Vec::new();
        for v in [1.0f32, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, -1.0] {
            data.extend(v.to_le_bytes());
        }
        data.resize(512, 0);
        let c = parse(&Builder::new(Processor::Intel).file(1, 0, 1, 2, -1.0, 0, 30.0, &data), "h.c3d").unwrap();
        assert!(c.groups.is_empty());
        assert_eq!((c.point_count(), c.frames_stored, c.point_rate), (1, 2, 30.0));
        assert_eq!(c.points[0].xyz[0], [1.0, 2.0, 3.0]);
        assert!(!c.points[0].valid(1));
        assert_eq!(c.point_units, None);

        // POINT:DATA_START = 0 -> header word 9; header promises 5 frames, 2 stored.
        let mut b = Builder::new(Processor::Intel);
        b.group(1, "POINT");
        b.int(1, "DATA_START", &[0], &[]);
        b.int(1, "USED", &[1], &[]);
        let mut f = b.file(1, 0, 1, 5, -1.0, 0, 30.0, &[]);
        for v in [1.0f32, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 0.0] {
            f.extend(v.to_le_bytes());
        }
        let c = parse(&f, "d.c3d").unwrap();
        assert_eq!((c.frames_declared, c.frames_stored), (5, 2));
        assert_eq!(c.points[0].xyz[1], [4.0, 5.0, 6.0]);
        assert!(c.warnings.iter().any(|w| w.contains("DATA_START")));
    }

    #[test]
    fn labels2_and_events_are_read() {
        let mut b = Builder::new(Processor::Intel);
        b.group(1, "POINT");
        b.group(3, "EVENT");
        b.int(1, "USED", &[257], &[]);
        let names: Vec<String> = (0..257).map(|i| format!("P{i}")).collect();
        let first: Vec<&str> = names[..255].iter().map(String::as_str).collect();
        let rest: Vec<&str> = names[255..].iter().map(String::as_str).collect();
        b.chars(1, "LABELS", &first, 4);
        b.chars(1, "LABELS2", &rest, 4);
        b.int(3, "USED", &[2], &[]);
        b.chars(3, "LABELS", &["Foot Strike", "Foot Off"], 12);
        b.chars(3, "CONTEXTS", &["Left", "Right"], 6);
        b.float(3, "TIMES", &[0.0, 1.5, 1.0, 2.25], &[2, 2]);
        let c = parse(&b.file(257, 0, 1, 0, -1.0, 0, 100.0, &[]), "e.c3d").unwrap();
        assert_eq!(c.point_labels.len(), 257);
        assert_eq!(c.point_labels[256], "P256");
        assert_eq!(c.events.len(), 2);
        assert_eq!(c.events[1].time_s, 62.25);
        assert_eq!(c.events[0].context.as_deref(), Some("Left"));
        let r = to_recording(&c, "e.c3d", None);
        let ev = &r.stream("markers").unwrap().events;
        assert_eq!(ev[0].name, "Left Foot Strike");
        assert_eq!(ev[1].name, "Right Foot Off");
    }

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

    /// Deterministic xorshift for the mutation test.
    fn next(s: &mut u64) -> u64 {
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        *s
    }

    #[test]
    fn truncated_and_mutated_inputs_never_panic() {
        let base = int_file(Processor::Dec);
        for n in 0..base.len() {
            let _ = parse(&base[..n], "t.c3d");
        }
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..3000 {
            let mut f = base.clone();
            for _ in 0..1 + next(&mut s) % 4 {
                let i = (next(&mut s) % f.len() as u64) as usize;
                f[i] = next(&mut s) as u8;
            }
            if let Ok(c) = parse(&f, "m.c3d") {
                let _ = to_recording(&c, "m.c3d", None);
            }
        }
    }

    #[test]
    fn recording_converts_units_axes_and_time() {
        let c = parse(&int_file(Processor::Intel), "t.c3d").unwrap();
        let r = to_recording(&c, "t.c3d", None);
        let m = r.stream("markers").unwrap();
        assert_eq!((m.rate_hz, m.start_s, m.len), (50.0, 0.0, 3));
        // X_SCREEN +X (forward), Y_SCREEN +Z (up): ISB = (X, Z, -Y); mm -> m.
        let p = match &m.channel("L1").unwrap().samples {
            crate::series::Samples::Point(v) => v[2],
            _ => unreachable!(),
        };
        assert_eq!(p, [0.010, -0.015, -0.010]);
        assert_eq!(m.channel("L1").unwrap().unit, "m");
        assert_eq!(m.channel("R 2").unwrap().n_missing(), 1);
        assert!(m.provenance.iter().any(|l| l.contains("X_isb = +X_src, Y_isb = +Z_src, Z_isb = -Y_src")));
        let a = r.stream("analog").unwrap();
        assert_eq!((a.rate_hz, a.len), (100.0, 6));
        assert_eq!(a.channels[0].unit, "V");
        // Caller-supplied axes win; absent screen axes are "assumed".
        let r2 = to_recording(&c, "t.c3d", Some(AxisMap::IDENTITY));
        assert!(r2.streams[0].provenance.iter().any(|l| l.contains("given by the caller")));
    }

    #[test]
    fn channel_names_are_unique_and_linear_time() {
        let labels = vec!["A".to_string(), String::new(), "A".into(), "A_2".into(), "A".into()];
        let (n, renamed) = unique_names(&labels, 6, "Point");
        assert_eq!(n, ["A", "Point2", "A_2", "A_2_2", "A_3", "Point6"]);
        assert_eq!(renamed, 5);
        let many = vec!["*".to_string(); 65535];
        let t = std::time::Instant::now();
        let (n, _) = unique_names(&many, 65535, "P");
        assert_eq!(n[65534], "*_65535");
        assert!(t.elapsed().as_secs() < 5);
    }

    #[test]
    fn writer_output_reads_back() {
        let mut spec = C3dWriteSpec::new(vec!["A".into(), "B b".into()], 240.0, 5);
        spec.point_units = "m".into();
        spec.first_frame = 11;
        spec.analog_labels = vec!["Fx".into()];
        spec.analog_units = vec!["N".into()];
        spec.analog_samples_per_frame = 4;
        spec.events = vec![C3dEvent { label: "Push".into(), context: Some("Right".into()), time_s: 61.5 }];
        let pts: Vec<Vec<[f64; 3]>> = vec![
            (0..5).map(|i| [i as f64, 0.5, -0.25]).collect(),
            (0..5).map(|i| if i == 2 { [f64::NAN; 3] } else { [0.0, 1.0, i as f64] }).collect(),
        ];
        let an = vec![(0..20).map(|i| i as f64 * 0.5).collect::<Vec<f64>>()];
        let bytes = write_c3d(&spec, &pts, &an).unwrap();
        // Layout facts straight from the bytes.
        assert_eq!((bytes[0], bytes[1], bytes[512 + 1], bytes[512 + 3]), (2, 0x50, 0x50, 84));
        assert_eq!(bytes.len() % 512, 0);
        let c = parse(&bytes, "w.c3d").unwrap();
        assert!(c.warnings.is_empty(), "{:?}", c.warnings);
        assert_eq!(c.header.first_frame, 11);
        assert_eq!(c.header.last_frame, 15);
        assert_eq!(c.point_labels, vec!["A".to_string(), "B b".to_string()]);
        assert_eq!(c.point_units.as_deref(), Some("m"));
        assert_eq!(c.frames_stored, 5);
        assert_eq!(c.points[0].xyz[3], [3.0, 0.5, -0.25]);
        assert!(!c.points[1].valid(2) && c.points[1].residual[2] == -1.0);
        assert_eq!(c.analog[0][7], 3.5);
        assert_eq!(c.analog_rate, 960.0);
        assert_eq!(c.events[0].time_s, 61.5);
        let r = read(&bytes, "w.c3d", None).unwrap();
        let m = r.stream("markers").unwrap();
        assert!((m.start_s - 10.0 / 240.0).abs() < 1e-12);
        assert_eq!(m.events[0].name, "Right Push");
        assert!(m.provenance.iter().any(|l| l.contains("X_isb = +X_src, Y_isb = +Y_src")));
    }

    #[test]
    fn long_files_keep_all_frames() {
        let n = 70_000;
        let spec = C3dWriteSpec::new(vec!["M".into()], 240.0, n);
        let mut w = C3dWriter::new(Vec::new(), &spec).unwrap();
        for i in 0..n {
            w.write_frame(&[[i as f64, 0.0, 0.0]], &[]).unwrap();
        }
        let bytes = w.finish().unwrap();
        let c = parse(&bytes, "long.c3d").unwrap();
        assert_eq!(c.header.last_frame, 65535);
        assert_eq!(c.frames_stored, n);
        assert_eq!(c.last_frame, n as u32);
        assert_eq!(c.points[0].xyz[n - 1][0], (n - 1) as f64);
    }

    #[test]
    fn kineticstoolkit_racing_file() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/kineticstoolkit/kinematics_racing_full.c3d");
        let Ok(bytes) = std::fs::read(path) else {
            eprintln!("skipped: {path} not present");
            return;
        };
        let c = parse(&bytes, path).unwrap();
        // Facts from the data set's README.
        assert_eq!((c.processor, c.storage), (Processor::Intel, Storage::Float));
        assert_eq!(c.header.parameter_block, 2);
        assert_eq!(c.point_count(), 46);
        assert!((c.point_rate - 69.9926).abs() < 1e-3);
        assert_eq!((c.frames_stored, c.header.first_frame, c.header.last_frame), (700, 1, 700));
        assert_eq!(c.point_units.as_deref(), Some("m"));
        assert_eq!(c.analog_count(), 0);
        assert!(c.group("EZC3D").is_some());
        let idx = |n: &str| c.point_labels.iter().position(|l| l == n).unwrap();
        assert_eq!(c.point_labels[0], "Probe1");
        assert!((0..700).all(|i| !c.points[idx("Probe1")].valid(i)));
        assert!((0..700).all(|i| c.points[idx("AcromionR")].valid(i)));
        let front = c.points[idx("WheelchairFront")].xyz[0][0];
        let rear = c.points[idx("WheelchairRearR")].xyz[0][0];
        assert!((front - 0.26).abs() < 0.05 && (rear + 0.93).abs() < 0.05, "{front} {rear}");
        let (a, e) = (&c.points[idx("AcromionR")], &c.points[idx("LateralEpicondyleR")]);
        let mut d: Vec<f64> = (0..700)
            .filter(|&i| a.valid(i) && e.valid(i))
            .map(|i| (0..3).map(|k| (a.xyz[i][k] - e.xyz[i][k]).powi(2)).sum::<f64>().sqrt())
            .collect();
        d.sort_by(f64::total_cmp);
        assert!((d[d.len() / 2] - 0.253).abs() < 0.003, "median {}", d[d.len() / 2]);
        let r = to_recording(&c, path, None);
        let m = r.stream("markers").unwrap();
        assert!(m.provenance.iter().any(|l| l.contains("x 1")));
        assert!((m.duration_s() - 699.0 / c.point_rate).abs() < 1e-9);
    }

    // ---- streaming reader ----

    fn stream_of(bytes: &[u8], name: &str) -> Result<C3dStream, ReadError> {
        C3dStream::from_reader(Box::new(std::io::Cursor::new(bytes.to_vec())), name, bytes.len() as u64)
    }

    /// Bit patterns of every sample, per stream and channel (NaN == NaN).
    fn sample_bits(streams: &[TimeSeries]) -> Vec<Vec<Vec<u64>>> {
        streams
            .iter()
            .map(|s| {
                s.channels
                    .iter()
                    .map(|c| match &c.samples {
                        Samples::Point(v) => v.iter().flatten().map(|x| x.to_bits()).collect(),
                        Samples::Scalar(v) => v.iter().map(|x| x.to_bits()).collect(),
                    })
                    .collect()
            })
            .collect()
    }

    fn without_samples(r: &Recording) -> Recording {
        let mut r = r.clone();
        for s in &mut r.streams {
            for c in &mut s.channels {
                c.samples = match c.samples {
                    Samples::Point(_) => Samples::Point(Vec::new()),
                    Samples::Scalar(_) => Samples::Scalar(Vec::new()),
                };
            }
        }
        r
    }

    /// Streams `bytes` with blocks of 1, 7 and 1000 frames and checks the result against
    /// `read`: header = recording without samples, blocks = its samples, bit for bit.
    fn check_stream_matches_read(bytes: &[u8], name: &str, axes: Option<AxisMap>) {
        let want = read(bytes, name, axes).unwrap();
        let parsed = parse(bytes, name).unwrap();
        let want_bits = sample_bits(&want.streams);
        let header = stream_of(bytes, name).unwrap().recording_header(axes);
        assert_eq!(format!("{:?}", without_samples(&want)), format!("{header:?}"), "{name}: header");
        for bs in [1, 7, 1000] {
            let mut s = stream_of(bytes, name).unwrap();
            let mut meta = parsed.clone();
            meta.points.iter_mut().for_each(|t| *t = PointTrack::default());
            meta.analog.iter_mut().for_each(Vec::clear);
            assert_eq!(format!("{:?}", s.meta()), format!("{meta:?}"), "{name}: meta");
            let mut got: Vec<Vec<Vec<u64>>> = want_bits.iter().map(|s| vec![Vec::new(); s.len()]).collect();
            let mut at = vec![0usize; want.streams.len()];
            let mut blocks = 0;
            while let Some(block) = s.next_block(bs, axes).unwrap() {
                blocks += 1;
                assert_eq!(block.len(), want.streams.len(), "{name}: streams");
                for (k, (b, w)) in block.iter().zip(&want.streams).enumerate() {
                    assert_eq!((&b.name, b.rate_hz.to_bits(), &b.frame), (&w.name, w.rate_hz.to_bits(), &w.frame));
                    let t0 = if at[k] == 0 { w.start_s } else { w.time(at[k]) };
                    assert_eq!(b.start_s.to_bits(), t0.to_bits(), "{name}: {} start at {}", b.name, at[k]);
                    assert!(b.events.is_empty() && b.provenance.is_empty() && b.meta.is_empty());
                    assert_eq!(b.channels.len(), w.channels.len());
                    for (bc, wc) in b.channels.iter().zip(&w.channels) {
                        assert_eq!(
                            (&bc.name, bc.kind, &bc.unit, &bc.source_unit),
                            (&wc.name, wc.kind, &wc.unit, &wc.source_unit)
                        );
                        assert_eq!(bc.samples.len(), b.len);
                    }
                    at[k] += b.len;
                }
                for (g, b) in got.iter_mut().zip(sample_bits(&block)) {
                    for (gc, bc) in g.iter_mut().zip(b) {
                        gc.extend(bc);
                    }
                }
            }
            assert_eq!(blocks, parsed.frames_stored.div_ceil(bs), "{name}: blocks of {bs}");
            assert!(s.next_block(bs, axes).unwrap().is_none());
            assert_eq!(at, want.streams.iter().map(|w| w.len).collect::<Vec<_>>(), "{name}: lengths");
            assert!(got == want_bits, "{name}: samples with blocks of {bs}");
        }
    }

    fn shared_path(rel: &str) -> String {
        format!("{}/../shared/{rel}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn stream_matches_read_on_the_conformance_corpus() {
        let root = shared_path("conformance/files");
        let mut stack = vec![std::path::PathBuf::from(&root)];
        let mut checked = 0;
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            for e in entries.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                    continue;
                }
                if !p.extension().is_some_and(|x| x.eq_ignore_ascii_case("c3d")) {
                    continue;
                }
                let bytes = std::fs::read(&p).unwrap();
                let name = p.display().to_string();
                match parse(&bytes, &name) {
                    Ok(_) => {
                        check_stream_matches_read(&bytes, &name, None);
                        checked += 1;
                    }
                    // The stream refuses what parse refuses, with the same error.
                    Err(e) => assert_eq!(stream_of(&bytes, &name).err(), Some(e), "{name}"),
                }
            }
        }
        if std::path::Path::new(&root).is_dir() {
            assert!(checked > 0, "no readable C3D files under {root}");
        } else {
            eprintln!("skipped: {root} not present");
        }
    }

    #[test]
    fn stream_matches_read_on_the_racing_file() {
        let path = shared_path("data/kineticstoolkit/kinematics_racing_full.c3d");
        let Ok(bytes) = std::fs::read(&path) else {
            eprintln!("skipped: {path} not present");
            return;
        };
        check_stream_matches_read(&bytes, &path, None);
        let z_up = AxisMap::from_forward_up((0, 1.0), (2, 1.0));
        check_stream_matches_read(&bytes, &path, z_up);
        // From disk too.
        let mut s = C3dStream::open(std::path::Path::new(&path)).unwrap();
        assert_eq!((s.meta().frames_stored, s.meta().point_count()), (700, 46));
        let b = s.next_block(700, None).unwrap().unwrap();
        assert_eq!(sample_bits(&b), sample_bits(&read(&bytes, &path, None).unwrap().streams));
    }

    #[test]
    fn stream_matches_read_on_written_files() {
        // Longer than 65535 frames: header last frame 65535, TRIAL start/end fields.
        let n = 70_000;
        let mut spec = C3dWriteSpec::new(vec!["A".into(), "B".into(), "C".into()], 240.0, n);
        spec.first_frame = 5;
        let mut w = C3dWriter::new(Vec::new(), &spec).unwrap();
        for i in 0..n {
            let b = if i % 97 == 3 { [f64::NAN; 3] } else { [1.0, -(i as f64), 0.5] };
            w.write_frame(&[[i as f64 * 0.25, 2.0, -3.0], b, [0.0, 0.0, i as f64]], &[]).unwrap();
        }
        let long = w.finish().unwrap();
        let c = parse(&long, "long.c3d").unwrap();
        assert_eq!((c.header.last_frame, c.frames_stored, c.first_frame), (65535, n, 5));
        check_stream_matches_read(&long, "long.c3d", None);
        let mut s = stream_of(&long, "long.c3d").unwrap();
        let prov = &s.recording_header(None).streams[0].provenance;
        // Frames 3, 100, ... of point B are invalid: ceil((70000 - 3) / 97).
        let n_bad = (n - 3).div_ceil(97);
        assert!(prov.iter().any(|l| l.ends_with(&format!("set to NaN: {n_bad} of {}", 3 * n))), "{prov:?}");
        // The last frame, in m (mm written) and ISB (+X, +Y screen axes: identity).
        let mut last = None;
        while let Some(b) = s.next_block(32_768, None).unwrap() {
            last = Some(b);
        }
        let last = last.unwrap();
        let m = &last[0];
        assert_eq!((m.len, m.start_s), (n - 2 * 32_768, (4 + 2 * 32_768) as f64 / 240.0));
        let Samples::Point(c_pts) = &m.channels[2].samples else { unreachable!() };
        assert_eq!(c_pts[m.len - 1], [0.0, 0.0, (n - 1) as f64 * 0.001]);

        // Analog channels (4 samples per frame) and events; cut inside the last frame.
        let mut spec = C3dWriteSpec::new(vec!["M1".into(), "M2".into()], 240.0, 600);
        spec.analog_labels = vec!["Fx".into(), "Fy".into(), "Fz".into()];
        spec.analog_units = vec!["N".into(), "N".into(), "N".into()];
        spec.analog_samples_per_frame = 4;
        spec.events = vec![C3dEvent { label: "Push".into(), context: Some("Right".into()), time_s: 1.25 }];
        let pts: Vec<Vec<[f64; 3]>> = (0..2)
            .map(|k| {
                (0..600).map(|i| if (i + k) % 50 == 0 { [f64::NAN; 3] } else { [i as f64, k as f64, 1.0] }).collect()
            })
            .collect();
        let an: Vec<Vec<f64>> = (0..3).map(|c| (0..2400).map(|i| (i * (c + 1)) as f64 * 0.5).collect()).collect();
        let with_analog = write_c3d(&spec, &pts, &an).unwrap();
        check_stream_matches_read(&with_analog, "analog.c3d", None);
        let c = parse(&with_analog, "analog.c3d").unwrap();
        let cut = &with_analog[..c.data_start + 599 * (2 * 16 + 12 * 4) + 10];
        assert_eq!(parse(cut, "cut.c3d").unwrap().frames_stored, 599);
        check_stream_matches_read(cut, "cut.c3d", None);

        // A parameter section larger than the first read (long labels, 2 000 points).
        let labels: Vec<String> = (0..2000).map(|i| format!("a_rather_long_marker_label_{i:04}")).collect();
        let spec = C3dWriteSpec::new(labels, 100.0, 3);
        let pts = vec![vec![[1.0, 2.0, 3.0]; 3]; 2000];
        let big = write_c3d(&spec, &pts, &[]).unwrap();
        assert!(parse(&big, "big.c3d").unwrap().data_start > 4 * INITIAL_PREFIX);
        check_stream_matches_read(&big, "big.c3d", None);
    }

    #[test]
    fn stream_blocks_have_known_values_and_times() {
        // int_file: 50 Hz, 2 points x 3 frames, 1 analog channel at 2 samples per frame.
        let f = int_file(Processor::Mips);
        let mut s = stream_of(&f, "t.c3d").unwrap();
        assert_eq!((s.meta().frames_stored, s.meta().point_count(), s.meta().analog_count()), (3, 2, 1));
        assert_eq!(s.meta().points[0].xyz.len() + s.meta().analog[0].len(), 0);
        let h = s.recording_header(None);
        assert_eq!((h.streams[0].len, h.streams[1].len), (3, 6));
        assert!(h.streams.iter().all(|t| t.channels.iter().all(|c| c.samples.is_empty())));
        let b1 = s.next_block(2, None).unwrap().unwrap();
        let b2 = s.next_block(2, None).unwrap().unwrap();
        assert!(s.next_block(2, None).unwrap().is_none());
        assert_eq!((b1[0].len, b1[1].len, b2[0].len, b2[1].len), (2, 4, 1, 2));
        assert_eq!((b2[0].start_s, b2[1].start_s), (2.0 / 50.0, 4.0 / 100.0));
        // Frame 3 of L1: raw (20, 20, -30) x 0.5 mm, +X forward / +Z up -> ISB (X, Z, -Y), m.
        let Samples::Point(l1) = &b2[0].channels[0].samples else { unreachable!() };
        assert_eq!(l1[0], [0.010, -0.015, -0.010]);
        // Point 2 is invalid in frame 2.
        let Samples::Point(r2) = &b1[0].channels[1].samples else { unreachable!() };
        assert!(r2[1][0].is_nan() && r2[0][0].is_finite());
        // Analog sample (f, s) = (100 f + s) x 0.01 x 2.
        let Samples::Scalar(a) = &b2[1].channels[0].samples else { unreachable!() };
        assert!((a[1] - 201.0 * 0.01f32 as f64 * 2.0).abs() < 1e-9, "{a:?}");
        // max_frames 0 is read as 1.
        let mut s = stream_of(&f, "t.c3d").unwrap();
        assert_eq!(s.next_block(0, None).unwrap().unwrap()[0].len, 1);
        assert_eq!(s.frames_left(), 2);
    }

    #[test]
    fn stream_errors_name_the_file_and_place() {
        let mut spec = C3dWriteSpec::new(vec!["M".into()], 100.0, 3000);
        spec.point_units = "m".into();
        let f = write_c3d(&spec, &[vec![[0.0; 3]; 3000]], &[]).unwrap();
        let ds = parse(&f, "e.c3d").unwrap().data_start;
        // The source holds fewer bytes than the length given: the data scan fails at a frame
        // (past the first read of the file).
        let short = &f[..ds + 2000 * 16 + 3];
        assert!(short.len() > INITIAL_PREFIX);
        let r = C3dStream::from_reader(Box::new(std::io::Cursor::new(short.to_vec())), "e.c3d", f.len() as u64);
        let e = r.err().unwrap();
        assert_eq!(e.file, "e.c3d");
        assert!(e.at.starts_with("frame ") && e.at.contains("(byte ") && e.message.contains("cannot read"), "{e}");
        // ... or inside the parameter section: a byte.
        let r = C3dStream::from_reader(Box::new(std::io::Cursor::new(f[..600].to_vec())), "e.c3d", f.len() as u64);
        let e = r.err().unwrap();
        assert!(e.at.starts_with("byte ") && e.message.contains("file ends"), "{e}");
        // Not a C3D file.
        let e = stream_of(&[0u8; 600], "z.c3d").err().unwrap();
        assert_eq!((e.file.as_str(), e.at.as_str()), ("z.c3d", "byte 2"));
        let e = C3dStream::open(std::path::Path::new("/nonexistent/x.c3d")).err().unwrap();
        assert_eq!(e.file, "/nonexistent/x.c3d");
    }

    #[test]
    fn stream_agrees_with_parse_on_mutated_inputs() {
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        for base in [int_file(Processor::Intel), int_file(Processor::Dec)] {
            for n in (0..base.len()).step_by(7) {
                let f = &base[..n];
                match parse(f, "t.c3d") {
                    Ok(_) => check_stream_matches_read(f, "t.c3d", None),
                    Err(e) => assert_eq!(stream_of(f, "t.c3d").err(), Some(e)),
                }
            }
            for _ in 0..1500 {
                let mut f = base.clone();
                for _ in 0..1 + next(&mut s) % 4 {
                    let i = (next(&mut s) % f.len() as u64) as usize;
                    f[i] = next(&mut s) as u8;
                }
                match parse(&f, "m.c3d") {
                    Ok(c) if c.frames_stored <= 10_000 => check_stream_matches_read(&f, "m.c3d", None),
                    Ok(_) => {}
                    Err(e) => assert_eq!(stream_of(&f, "m.c3d").err(), Some(e)),
                }
            }
        }
    }
}
