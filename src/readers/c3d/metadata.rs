//! Interpreting the parameters: point count, scale, storage, rate, units and labels
//! (POINT), analog channels, rates and scaling (ANALOG), the frame range (header,
//! TRIAL, POINT:LONG_FRAMES / FRAMES), the data start and stored frame count, events
//! (EVENT) and force platforms (FORCE_PLATFORM), with the header fallbacks of the
//! module docs. The result is a [`C3d`] without samples and the [`FrameLayout`] that
//! decodes them.

use super::BLOCK;
use super::bytes::{Processor, Src, Storage};
use super::frames::{FrameLayout, PointTrack};
use super::header::{C3dHeader, header_from};
use super::parameters::{
    Group, ParamValues, Parameter, f64_series, find_param, parse_parameters, string_series, two_words,
};
use crate::readers::ReadError;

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
    /// FORCE_PLATFORM:CAL_MATRIX dimensions as stored (e.g. [6, 6, plates]; empty without it).
    pub cal_matrix_dims: Vec<usize>,
    /// FORCE_PLATFORM:CAL_MATRIX values in storage order (first dimension fastest),
    /// plate after plate: for type-4 plates 36 per plate, the channel-to-load
    /// sensitivities (empty without the parameter).
    pub cal_matrix: Vec<f64>,
}

impl ForcePlatformInfo {
    /// The CAL_MATRIX values of plate `i` (0-based): the `dims[0] x dims[1]` block
    /// of the i-th plate, None when there is no such block.
    pub fn cal_matrix_of(&self, i: usize) -> Option<&[f64]> {
        let per = match self.cal_matrix_dims.as_slice() {
            [r, c, ..] => r.checked_mul(*c)?,
            _ => return None,
        };
        let start = i.checked_mul(per)?;
        self.cal_matrix.get(start..start.checked_add(per)?).filter(|b| !b.is_empty())
    }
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

/// Header, parameters and everything derived from them: the [`C3d`] with one empty
/// track per point and one empty vector per analog channel, and the frame layout.
/// The data section is not read (only its size, from the file length).
///
/// Each step below interprets one part of the parameters; warnings are pushed, and
/// errors returned, in the order of the steps.
pub(super) fn parse_meta(src: &Src, file: &str) -> Result<(C3d, FrameLayout), ReadError> {
    let (header, processor) = header_from(src, file)?;
    let mut warnings = Vec::new();
    if Processor::from_byte(header.processor_byte).is_none() {
        warnings.push(format!(
            "unknown processor type {} (parameter section byte 4; expected 84 Intel, 85 DEC or 86 MIPS); read as Intel",
            header.processor_byte
        ));
    }
    let pstart = (usize::from(header.parameter_block) - 1) * BLOCK;
    let groups = parse_parameters(src, processor, pstart, file, &mut warnings)?;

    let points = point_meta(&groups, &header, file, &mut warnings)?;
    let analog = analog_layout(&groups, &header, points.rate, &mut warnings);
    let frames = frame_range(&groups, &header);
    let (data_block, ds_param) = data_start_block(src, &groups, &header, &mut warnings);
    let (point_bytes, frame_size) = frame_sizes(points.storage, points.n, &analog, file)?;
    let (data_start, frames_stored) =
        stored_frames(src, &header, data_block, ds_param, frame_size, frames.declared, file, &mut warnings)?;
    if frames_stored > 0 && !(points.rate.is_finite() && points.rate > 0.0) {
        return Err(ReadError::new(
            file,
            "parameter POINT:RATE",
            format!("no usable point rate (POINT:RATE and header word 11 give {})", points.rate),
        ));
    }
    let scaling = analog_scaling(&groups, analog.n);
    let analog_labels = series_of(&groups, "ANALOG", "LABELS", analog.n);
    let analog_descriptions = series_of(&groups, "ANALOG", "DESCRIPTIONS", analog.n);
    let analog_units = series_of(&groups, "ANALOG", "UNITS", analog.n);

    let layout = FrameLayout {
        processor,
        storage: points.storage,
        scale_abs: points.scale.abs(),
        point_bytes,
        frame_size,
        n_analog: analog.n,
        analog_unsigned: scaling.unsigned,
        analog_offset: scaling.offset.clone(),
        analog_scale: scaling.scale.clone(),
        gen_used: scaling.gen_used,
    };
    let has_event_group = groups.iter().any(|g| g.name == "EVENT");
    let events = if has_event_group { read_events(&groups, &mut warnings) } else { Vec::new() };
    let force_platforms = force_platform_info(&groups);

    let c3d = C3d {
        header,
        processor,
        storage: points.storage,
        point_scale: points.scale,
        groups,
        point_labels: points.labels,
        point_descriptions: points.descriptions,
        point_rate: points.rate,
        point_units: points.units,
        first_frame: frames.first,
        last_frame: frames.last,
        frames_declared: frames.declared,
        frames_stored,
        data_start,
        points: (0..points.n).map(|_| PointTrack::default()).collect(),
        analog_labels,
        analog_descriptions,
        analog_units,
        analog_rate: analog.rate,
        analog_samples_per_frame: analog.spf,
        analog_gen_scale: scaling.gen_scale,
        analog_scale: scaling.scale,
        analog_offset: scaling.offset,
        analog_bits: scaling.bits,
        analog_unsigned: scaling.unsigned,
        analog: (0..analog.n).map(|_| Vec::new()).collect(),
        events,
        has_event_group,
        force_platforms,
        warnings,
    };
    Ok((c3d, layout))
}

/// Strings of `G:BASE`, `G:BASE2`, ... (empty when missing), at most `n`.
fn series_of(groups: &[Group], group: &str, base: &str, n: usize) -> Vec<String> {
    let mut v = string_series(groups, group, base).unwrap_or_default();
    v.truncate(n);
    v
}

/// The points as the POINT group (or the header) describes them.
struct PointMeta {
    /// POINT:USED, or header word 2.
    n: usize,
    /// POINT:SCALE, or the header scale; negative = float storage.
    scale: f64,
    storage: Storage,
    /// POINT:RATE when it is a rate, else the header rate (Hz).
    rate: f64,
    units: Option<String>,
    labels: Vec<String>,
    descriptions: Vec<String>,
}

/// Point count, scale (and so the storage), rate, units, labels and descriptions.
/// Errors: a scale that is not finite.
fn point_meta(
    groups: &[Group],
    header: &C3dHeader,
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<PointMeta, ReadError> {
    let gp = |g: &str, p: &str| find_param(groups, g, p);
    let n = match gp("POINT", "USED").and_then(Parameter::first_u16) {
        Some(n) => {
            if n != header.point_count {
                warnings.push(format!("POINT:USED = {n} but header word 2 = {}; using POINT:USED", header.point_count));
            }
            usize::from(n)
        }
        None => usize::from(header.point_count),
    };
    let scale = match gp("POINT", "SCALE").and_then(Parameter::first_f64) {
        Some(s) => s,
        None => f64::from(header.scale),
    };
    if !scale.is_finite() {
        return Err(ReadError::new(file, "parameter POINT:SCALE", format!("point scale is {scale}")));
    }
    let storage = if scale < 0.0 { Storage::Float } else { Storage::Int };
    let rate = match gp("POINT", "RATE").and_then(Parameter::first_f64) {
        Some(r) if r.is_finite() && r > 0.0 => r,
        other => {
            if other.is_some() {
                warnings.push(format!("POINT:RATE = {other:?} is not a rate; using the header rate"));
            }
            f64::from(header.frame_rate)
        }
    };
    let units = gp("POINT", "UNITS").and_then(Parameter::first_string).filter(|s| !s.trim().is_empty());
    let labels = series_of(groups, "POINT", "LABELS", n);
    let descriptions = series_of(groups, "POINT", "DESCRIPTIONS", n);
    Ok(PointMeta { n, scale, storage, rate, units, labels, descriptions })
}

/// How many analog channels a frame holds, and how often they are sampled.
struct AnalogLayout {
    /// ANALOG:USED, or header word 3 / samples per frame.
    n: usize,
    /// Samples per 3-D frame and channel (0 without channels).
    spf: usize,
    /// Analog words per frame (channels x samples per frame).
    words: usize,
    /// Analog rate in Hz.
    rate: f64,
}

/// Channel count, samples per frame (ANALOG:RATE / POINT:RATE, else header word 10)
/// and rate (ANALOG:RATE, else samples per frame x point rate).
fn analog_layout(groups: &[Group], header: &C3dHeader, point_rate: f64, warnings: &mut Vec<String>) -> AnalogLayout {
    let gp = |g: &str, p: &str| find_param(groups, g, p);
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
    let n = match gp("ANALOG", "USED").and_then(Parameter::first_u16) {
        Some(n) => usize::from(n),
        None => {
            if gp("ANALOG", "USED").is_some() {
                warnings.push("ANALOG:USED is empty; channel count from the header".into());
            }
            usize::from(header.analog_words_per_frame).checked_div(spf).unwrap_or(0)
        }
    };
    let spf = if n == 0 { 0 } else { spf };
    let words = n.saturating_mul(spf);
    if n > 0 && words != usize::from(header.analog_words_per_frame) {
        warnings.push(format!(
            "analog channels x samples per frame = {words} but header word 3 = {}",
            header.analog_words_per_frame
        ));
    }
    let rate = match analog_rate_param {
        Some(r) if r > 0.0 => r,
        _ if n > 0 => spf as f64 * point_rate,
        Some(r) => r,
        None => 0.0,
    };
    AnalogLayout { n, spf, words, rate }
}

/// First and last frame numbers and the declared frame count.
struct FrameRange {
    first: u32,
    last: u32,
    declared: usize,
}

/// The header frame range; when it is saturated (last frame 65535, or last < first),
/// the count from the parameters (see the module docs).
fn frame_range(groups: &[Group], header: &C3dHeader) -> FrameRange {
    let gp = |g: &str, p: &str| find_param(groups, g, p);
    let hf = u32::from(header.first_frame);
    let hl = u32::from(header.last_frame);
    let saturated = header.last_frame == u16::MAX || hl < hf;
    if !saturated {
        return FrameRange { first: hf, last: hl, declared: (hl - hf) as usize + 1 };
    }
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
    let declared = usize::try_from(n).unwrap_or(usize::MAX);
    let last = u64::from(start).saturating_add(n).saturating_sub(1);
    FrameRange { first: start, last: u32::try_from(last).unwrap_or(u32::MAX), declared }
}

/// The block the data section starts at: POINT:DATA_START when it is a usable block
/// (after the parameter block, within the file), else header word 9 when that is;
/// None when neither is. Also returns POINT:DATA_START as read (when not 0).
fn data_start_block(
    src: &Src,
    groups: &[Group],
    header: &C3dHeader,
    warnings: &mut Vec<String>,
) -> (Option<u16>, Option<u16>) {
    let gp = |g: &str, p: &str| find_param(groups, g, p);
    let ds_param = gp("POINT", "DATA_START").and_then(Parameter::first_u16).filter(|&b| b > 0);
    let valid_block = |b: u16| b > u16::from(header.parameter_block) && (usize::from(b) - 1) * BLOCK <= src.len;
    let block = match ds_param {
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
    (block, ds_param)
}

/// Bytes of the point words of a frame and of the whole frame record.
/// Errors: a frame size that overflows.
fn frame_sizes(
    storage: Storage,
    n_points: usize,
    analog: &AnalogLayout,
    file: &str,
) -> Result<(usize, usize), ReadError> {
    let w = storage.word_bytes();
    let point_bytes = n_points.checked_mul(4 * w);
    let analog_bytes = analog.words.checked_mul(w);
    let frame_size = point_bytes.zip(analog_bytes).and_then(|(a, b)| a.checked_add(b));
    let Some(frame_size) = frame_size else {
        return Err(ReadError::new(
            file,
            "parameter ANALOG:RATE",
            format!("{} analog channels x {} samples per frame give an impossible frame size", analog.n, analog.spf),
        ));
    };
    Ok((n_points * 4 * w, frame_size))
}

/// Byte offset of the data section and the number of whole frames the file holds
/// there (at most the declared count). Errors: frames declared but no usable data
/// start block.
#[allow(clippy::too_many_arguments)]
fn stored_frames(
    src: &Src,
    header: &C3dHeader,
    data_block: Option<u16>,
    ds_param: Option<u16>,
    frame_size: usize,
    frames_declared: usize,
    file: &str,
    warnings: &mut Vec<String>,
) -> Result<(usize, usize), ReadError> {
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
    Ok((data_start, frames_stored))
}

/// How raw analog samples become values: (raw - OFFSET) x SCALE x GEN_SCALE.
struct AnalogScaling {
    /// ANALOG:GEN_SCALE as stored.
    gen_scale: Option<f64>,
    /// GEN_SCALE as applied (1 when missing or not finite).
    gen_used: f64,
    /// ANALOG:BITS (12 when missing or out of 1-16).
    bits: u16,
    /// ANALOG:FORMAT = UNSIGNED.
    unsigned: bool,
    /// Per-channel SCALE (1 when missing).
    scale: Vec<f64>,
    /// Per-channel OFFSET (0 when missing), read as uint16 where the rule says so.
    offset: Vec<f64>,
}

/// GEN_SCALE, BITS, FORMAT and per-channel SCALE and OFFSET of `n_analog` channels.
/// An int16 OFFSET is read as uint16 when the format is unsigned or the value does not
/// fit the signed BITS range (BTK's rule).
fn analog_scaling(groups: &[Group], n_analog: usize) -> AnalogScaling {
    let gp = |g: &str, p: &str| find_param(groups, g, p);
    let gen_scale = gp("ANALOG", "GEN_SCALE").and_then(Parameter::first_f64);
    let gen_used = gen_scale.filter(|g| g.is_finite()).unwrap_or(1.0);
    let bits = gp("ANALOG", "BITS").and_then(Parameter::first_u16).filter(|&b| (1..=16).contains(&b)).unwrap_or(12);
    let unsigned = gp("ANALOG", "FORMAT")
        .and_then(Parameter::first_string)
        .is_some_and(|s| s.trim().eq_ignore_ascii_case("UNSIGNED"));
    let scales = f64_series(groups, "ANALOG", "SCALE").unwrap_or_default();
    let scale: Vec<f64> = (0..n_analog).map(|i| scales.get(i).copied().unwrap_or(1.0)).collect();
    let signed_min = -(1i32 << (bits - 1));
    let offset_is_int = gp("ANALOG", "OFFSET").is_some_and(|p| matches!(p.values, ParamValues::Int(_)));
    let offsets = f64_series(groups, "ANALOG", "OFFSET").unwrap_or_default();
    let offset: Vec<f64> = (0..n_analog)
        .map(|i| {
            let o = offsets.get(i).copied().unwrap_or(0.0);
            if offset_is_int && o < 0.0 && (unsigned || (o as i32) < signed_min) { o + 65536.0 } else { o }
        })
        .collect();
    AnalogScaling { gen_scale, gen_used, bits, unsigned, scale, offset }
}

/// The FORCE_PLATFORM group as stored (None without the group).
fn force_platform_info(groups: &[Group]) -> Option<ForcePlatformInfo> {
    groups.iter().find(|g| g.name == "FORCE_PLATFORM").map(|g| {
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
            cal_matrix_dims: g.param("CAL_MATRIX").map(|p| p.dims.clone()).unwrap_or_default(),
            cal_matrix: floats("CAL_MATRIX"),
        }
    })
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

#[cfg(test)]
mod tests {
    use crate::readers::c3d::tests::Builder;
    use crate::readers::c3d::{Processor, parse};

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
}
