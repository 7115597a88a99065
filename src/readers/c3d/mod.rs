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
//!   the header, the parameters and the data. Any other processor byte (0 or
//!   unknown) is read as Intel with a warning, the default of ezc3d and BTK.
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
//!   CORNERS, CAL_MATRIX values and dimensions).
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
//!
//! Layout of this module, one concern per file: `bytes` (processor types, byte order,
//! DEC/IEEE floats, fixed-width text), `header`, `parameters` (the parameter section
//! and typed values), `metadata` (interpreting the parameters: counts, scales, rates,
//! labels, units, frame range, data start, events, force platforms), `frames` (decoding
//! the data section), `recording` (conversion to a [`Recording`]), `stream`
//! ([`C3dStream`]) and `writer` ([`C3dWriter`]). This file holds the in-memory entry
//! points [`parse`] and [`read`] and re-exports the public items.

mod bytes;
mod frames;
mod header;
mod metadata;
mod parameters;
mod recording;
mod stream;
mod writer;

#[cfg(test)]
mod tests;

pub use bytes::{Processor, Storage, dec_to_f32};
pub use frames::PointTrack;
pub use header::{C3dHeader, HeaderEvent, parse_header};
pub use metadata::{C3d, C3dEvent, ForcePlatformInfo};
pub use parameters::{Group, ParamValues, Parameter};
pub use recording::{into_recording, to_recording};
pub use stream::{C3dStream, ReadSeek};
pub use writer::{C3dWriteError, C3dWriteSpec, C3dWriter, write_c3d};

use crate::readers::ReadError;
use crate::series::{AxisMap, Recording};
use bytes::Src;
use metadata::parse_meta;

/// Bytes per block: the header, the parameter section and the data start on block boundaries.
const BLOCK: usize = 512;
/// Header key (byte 2 of the file and of the parameter section).
const C3D_KEY: u8 = 0x50;
/// Key value of header words 148 and 150.
const KEY_12345: u16 = 12345;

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

/// Parses a C3D file and converts it (see [`parse`] and [`to_recording`]); points in m, ISB frame.
pub fn read(bytes: &[u8], file: &str, axes: Option<AxisMap>) -> Result<Recording, ReadError> {
    Ok(into_recording(parse(bytes, file)?, file, axes))
}
