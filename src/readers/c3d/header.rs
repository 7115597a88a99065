//! The 512-byte header: parameter and data block pointers, point and analog counts,
//! frame range, scale, rate and the header event block, read in the byte order and
//! float format of the processor named in the parameter section.

use super::bytes::{Processor, Src, clean_text};
use super::{BLOCK, C3D_KEY, KEY_12345};
use crate::readers::ReadError;

/// Maximum number of header events.
const MAX_HEADER_EVENTS: usize = 18;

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
    /// Byte 4 of the parameter section as stored: 84 Intel, 85 DEC, 86 MIPS; any
    /// other value is read as Intel (see [`parse_header`]).
    pub processor_byte: u8,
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
/// An unknown processor byte (0, or anything but 84/85/86) is read as Intel, as
/// ezc3d and BTK do; [`C3dHeader::processor_byte`] keeps the stored value and
/// [`parse`](super::parse) records a warning.
///
/// Errors: file shorter than 512 bytes, key byte not 0x50, parameter block
/// pointer 0 or 1 or past the end of the file.
pub fn parse_header(bytes: &[u8], file: &str) -> Result<(C3dHeader, Processor), ReadError> {
    header_from(&Src::whole(bytes), file)
}

pub(super) fn header_from(src: &Src, file: &str) -> Result<(C3dHeader, Processor), ReadError> {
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
    let processor_byte = pb[3];
    let processor = Processor::from_byte(processor_byte).unwrap_or(Processor::Intel);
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
        processor_byte,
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
