//! Byte order and number formats: the processor types (Intel, DEC, MIPS) and how
//! they store 16-bit words and floats (DEC: VAX F-floats), the storage of the data
//! (int16 or float32), fixed-width text, and [`Src`], the bytes that the header and
//! parameter parsing read through.

use std::cell::Cell;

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
    pub(super) fn describe(self) -> &'static str {
        match self {
            Processor::Intel => "Intel (84, little-endian IEEE)",
            Processor::Dec => "DEC (85, VAX floats)",
            Processor::Mips => "MIPS/SGI (86, big-endian IEEE)",
        }
    }
    pub(super) fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        }
    }
    pub(super) fn i16(self, b: [u8; 2]) -> i16 {
        match self {
            Processor::Mips => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        }
    }
    pub(super) fn f32(self, b: [u8; 4]) -> f32 {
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
    pub(super) fn word_bytes(self) -> usize {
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
/// that [`C3dStream`](super::C3dStream), which holds only a prefix, can load more and parse again until
/// no read falls outside its prefix; the result is then the one the whole file gives.
/// With the whole file in memory it is a plain slice.
pub(super) struct Src<'a> {
    bytes: &'a [u8],
    /// Length of the whole file (>= `bytes.len()`).
    pub(super) len: usize,
    /// Largest end offset asked for past `bytes` (0 when none).
    want: Cell<usize>,
}

impl<'a> Src<'a> {
    pub(super) fn whole(bytes: &'a [u8]) -> Self {
        Src { bytes, len: bytes.len(), want: Cell::new(0) }
    }
    pub(super) fn prefix(bytes: &'a [u8], len: usize) -> Self {
        Src { bytes, len: len.max(bytes.len()), want: Cell::new(0) }
    }
    /// Bytes `start..end`, or None when they are not all held.
    pub(super) fn get(&self, start: usize, end: usize) -> Option<&'a [u8]> {
        if end > self.bytes.len() {
            self.want.set(self.want.get().max(end));
        }
        self.bytes.get(start..end)
    }
    pub(super) fn byte(&self, at: usize) -> Option<u8> {
        self.get(at, at.checked_add(1)?)?.first().copied()
    }
    /// Copies `N` bytes at `at`, or None when they are not all held.
    pub(super) fn rd<const N: usize>(&self, at: usize) -> Option<[u8; N]> {
        let s = self.get(at, at.checked_add(N)?)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Some(a)
    }
    /// Whether a read fell past the prefix while more of the file exists: parse again
    /// with at least `want_len()` bytes.
    pub(super) fn short(&self) -> bool {
        self.want.get() > self.bytes.len() && self.bytes.len() < self.len
    }
    /// Prefix length to load next: what was asked for, at least twice what is held, at most the file.
    pub(super) fn want_len(&self) -> usize {
        self.want.get().max(self.bytes.len().saturating_mul(2)).min(self.len)
    }
}

/// Fixed-width text: trailing blanks and NULs removed, bytes read as Latin-1.
pub(super) fn clean_text(b: &[u8]) -> String {
    let end = b.iter().rposition(|&c| c != b' ' && c != 0).map_or(0, |i| i + 1);
    b[..end].iter().map(|&c| char::from(c)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
