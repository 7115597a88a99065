//! The streaming writer: Intel, float-storage C3D files written frame by frame
//! (header, parameter section at block 2 with the POINT, ANALOG, EVENT, TRIAL,
//! FORCE_PLATFORM and MANUFACTURER groups, then the data), and [`write_c3d`] for a
//! whole file in memory. Errors are [`C3dWriteError`]s.

use super::bytes::Processor;
use super::metadata::C3dEvent;
use super::{BLOCK, C3D_KEY, KEY_12345};
use std::io::Write;

/// Why a C3D file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum C3dWriteError {
    /// The spec asks for more than the C3D format (or this writer) holds: the message
    /// names the value and the limit (e.g. "70000 points; at most 65535 fit the header").
    #[error("{0}")]
    Spec(String),
    /// A frame given to [`C3dWriter::write_frame`] has the wrong number of points or
    /// analog values (`frame` is 0-based: the number of frames written before it).
    #[error("frame {frame}: {given} {what} given, {expected} expected")]
    FrameShape { frame: usize, what: &'static str, given: usize, expected: usize },
    /// [`C3dWriter::write_frame`] called after the announced number of frames.
    #[error("more than the {announced} frames announced")]
    TooManyFrames { announced: usize },
    /// [`C3dWriter::finish`] called before all announced frames were written.
    #[error("{written} frames written, {announced} announced")]
    MissingFrames { written: usize, announced: usize },
    /// The sample vectors given to [`write_c3d`] do not match the spec.
    #[error("{what} must be {vectors} vectors of {len} {unit}")]
    DataShape { what: &'static str, vectors: usize, len: usize, unit: &'static str },
    /// The output failed while writing `part` ("the header", "frame 12", ...).
    #[error("cannot write {part}: {source}")]
    Io {
        part: String,
        #[source]
        source: std::io::Error,
    },
}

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
fn encode_param(p: &WParam) -> Result<Vec<u8>, C3dWriteError> {
    let name = ascii(&p.name.to_ascii_uppercase());
    if name.is_empty() || name.len() > 127 {
        return Err(C3dWriteError::Spec(format!("parameter name '{}' must be 1-127 characters", p.name)));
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
        return Err(C3dWriteError::Spec(format!(
            "parameter {}: dimensions {dims:?} exceed the C3D limits (7 dims of <= 255)",
            p.name
        )));
    }
    let desc = ascii(&p.description);
    let desc = &desc[..desc.len().min(255)];
    let offset = 2 + 1 + 1 + dims.len() + data.len() + 1 + desc.len();
    let offset = i16::try_from(offset)
        .map_err(|_| C3dWriteError::Spec(format!("parameter {}: record of {offset} bytes is too long", p.name)))?;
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
    pub fn new(mut out: W, spec: &C3dWriteSpec) -> Result<Self, C3dWriteError> {
        let n_points = spec.point_labels.len();
        let n_analog = spec.analog_labels.len();
        let spf = if n_analog > 0 { spec.analog_samples_per_frame } else { 0 };
        if !(spec.point_rate.is_finite() && spec.point_rate > 0.0) {
            return Err(C3dWriteError::Spec(format!("point rate {} must be a positive number of Hz", spec.point_rate)));
        }
        if n_points > u16::MAX as usize {
            return Err(C3dWriteError::Spec(format!("{n_points} points; at most 65535 fit the header")));
        }
        if n_analog > 255 {
            return Err(C3dWriteError::Spec(format!("{n_analog} analog channels; this writer supports at most 255")));
        }
        if n_analog > 0 && spf == 0 {
            return Err(C3dWriteError::Spec("analog channels need at least 1 sample per frame".into()));
        }
        let analog_words = n_analog * spf;
        if analog_words > u16::MAX as usize || spf > u16::MAX as usize {
            return Err(C3dWriteError::Spec(format!(
                "{n_analog} channels x {spf} samples per frame do not fit header word 3"
            )));
        }
        if spec.events.len() > 255 {
            return Err(C3dWriteError::Spec(format!("{} events; at most 255 fit EVENT:LABELS", spec.events.len())));
        }
        let first = spec.first_frame;
        if first == 0 || first > u32::from(u16::MAX) {
            return Err(C3dWriteError::Spec(format!("first frame {first} must be 1-65535")));
        }
        let last = u64::from(first) + spec.n_frames as u64 - 1;
        if last > u64::from(u32::MAX) {
            return Err(C3dWriteError::Spec(format!("{} frames do not fit 32-bit frame numbers", spec.n_frames)));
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
            return Err(C3dWriteError::Spec(format!("parameter section of {section} bytes exceeds 255 blocks")));
        }
        let data_block = 2 + nblocks;
        if data_block > i16::MAX as usize {
            return Err(C3dWriteError::Spec("data start block does not fit".into()));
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
        out.write_all(&h).map_err(|source| C3dWriteError::Io { part: "the header".into(), source })?;
        out.write_all(&section_bytes)
            .map_err(|source| C3dWriteError::Io { part: "the parameter section".into(), source })?;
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
    pub fn write_frame(&mut self, points: &[[f64; 3]], analog: &[f64]) -> Result<(), C3dWriteError> {
        if points.len() != self.n_points {
            return Err(C3dWriteError::FrameShape {
                frame: self.written,
                what: "points",
                given: points.len(),
                expected: self.n_points,
            });
        }
        if analog.len() != self.n_analog * self.spf {
            return Err(C3dWriteError::FrameShape {
                frame: self.written,
                what: "analog values",
                given: analog.len(),
                expected: self.n_analog * self.spf,
            });
        }
        if self.written >= self.n_frames {
            return Err(C3dWriteError::TooManyFrames { announced: self.n_frames });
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
        self.out
            .write_all(&self.buf)
            .map_err(|source| C3dWriteError::Io { part: format!("frame {}", self.written), source })?;
        self.written += 1;
        self.data_bytes += self.buf.len() as u64;
        Ok(())
    }

    /// Checks that all frames were written, pads the data to whole blocks and
    /// returns the output.
    pub fn finish(mut self) -> Result<W, C3dWriteError> {
        if self.written != self.n_frames {
            return Err(C3dWriteError::MissingFrames { written: self.written, announced: self.n_frames });
        }
        let rem = (self.data_bytes % BLOCK as u64) as usize;
        if rem != 0 {
            self.out
                .write_all(&vec![0u8; BLOCK - rem])
                .map_err(|source| C3dWriteError::Io { part: "the padding of the last block".into(), source })?;
        }
        self.out.flush().map_err(|source| C3dWriteError::Io { part: "the end of the file (flush)".into(), source })?;
        Ok(self.out)
    }
}

/// Writes a whole file in memory. `points` holds one vector per point (n_frames
/// samples, source units, non-finite = invalid); `analog` one vector per channel
/// (n_frames x samples per frame values).
pub fn write_c3d(spec: &C3dWriteSpec, points: &[Vec<[f64; 3]>], analog: &[Vec<f64>]) -> Result<Vec<u8>, C3dWriteError> {
    if points.len() != spec.point_labels.len() || points.iter().any(|p| p.len() != spec.n_frames) {
        return Err(C3dWriteError::DataShape {
            what: "points",
            vectors: spec.point_labels.len(),
            len: spec.n_frames,
            unit: "frames",
        });
    }
    let spf = if spec.analog_labels.is_empty() { 0 } else { spec.analog_samples_per_frame };
    if analog.len() != spec.analog_labels.len() || analog.iter().any(|a| a.len() != spec.n_frames * spf) {
        return Err(C3dWriteError::DataShape {
            what: "analog",
            vectors: spec.analog_labels.len(),
            len: spec.n_frames * spf,
            unit: "samples",
        });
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
    use crate::readers::c3d::{parse, read};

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
}
