//! The one time-series carrier passed between stages (Kinetics Toolkit's
//! `TimeSeries` in shape): a uniform time base, named channels (3-D points or
//! scalars) with NaN for missing samples, events, units, frame and provenance.
//!
//! This module has no I/O; `parquet_io` stores it.

use std::collections::BTreeMap;

/// The frame every reader converts to (ISB: X forward, Y up, Z right).
pub const ISB_FRAME: &str = "ISB (X forward, Y up, Z right)";

/// Samples of one channel. Missing samples are NaN (all three coordinates for points).
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    /// 3-D points, one `[x, y, z]` per sample.
    Point(Vec<[f64; 3]>),
    /// One scalar per sample.
    Scalar(Vec<f64>),
}

impl Samples {
    pub fn len(&self) -> usize {
        match self {
            Samples::Point(v) => v.len(),
            Samples::Scalar(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether sample `i` is present (all coordinates finite).
    pub fn present(&self, i: usize) -> bool {
        match self {
            Samples::Point(v) => v[i].iter().all(|c| c.is_finite()),
            Samples::Scalar(v) => v[i].is_finite(),
        }
    }
}

/// What a channel measures; decides e.g. the filter cutoff in `preprocess`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ChannelKind {
    Marker,
    Force,
    Moment,
    Angle,
    AngularVelocity,
    Velocity,
    Analog,
    Other,
}

impl ChannelKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ChannelKind::Marker => "marker",
            ChannelKind::Force => "force",
            ChannelKind::Moment => "moment",
            ChannelKind::Angle => "angle",
            ChannelKind::AngularVelocity => "angular_velocity",
            ChannelKind::Velocity => "velocity",
            ChannelKind::Analog => "analog",
            ChannelKind::Other => "other",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "marker" => ChannelKind::Marker,
            "force" => ChannelKind::Force,
            "moment" => ChannelKind::Moment,
            "angle" => ChannelKind::Angle,
            "angular_velocity" => ChannelKind::AngularVelocity,
            "velocity" => ChannelKind::Velocity,
            "analog" => ChannelKind::Analog,
            "other" => ChannelKind::Other,
            _ => return None,
        })
    }
}

/// One named channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub name: String,
    pub kind: ChannelKind,
    /// SI unit after conversion ("m", "N", "N·m", "rad", "V", ...).
    pub unit: String,
    /// Unit in the source file, before conversion (for `inspect` and provenance).
    pub source_unit: String,
    pub samples: Samples,
}

impl Channel {
    pub fn point(name: impl Into<String>, kind: ChannelKind, unit: &str, source_unit: &str, v: Vec<[f64; 3]>) -> Self {
        Channel {
            name: name.into(),
            kind,
            unit: unit.into(),
            source_unit: source_unit.into(),
            samples: Samples::Point(v),
        }
    }
    pub fn scalar(name: impl Into<String>, kind: ChannelKind, unit: &str, source_unit: &str, v: Vec<f64>) -> Self {
        Channel {
            name: name.into(),
            kind,
            unit: unit.into(),
            source_unit: source_unit.into(),
            samples: Samples::Scalar(v),
        }
    }
    /// Number of missing samples.
    pub fn n_missing(&self) -> usize {
        (0..self.samples.len()).filter(|&i| !self.samples.present(i)).count()
    }
    /// Runs of missing samples as (first index, length).
    pub fn gaps(&self) -> Vec<(usize, usize)> {
        let n = self.samples.len();
        let mut out = Vec::new();
        let mut i = 0;
        while i < n {
            if !self.samples.present(i) {
                let s = i;
                while i < n && !self.samples.present(i) {
                    i += 1;
                }
                out.push((s, i - s));
            } else {
                i += 1;
            }
        }
        out
    }
}

/// A named instant (push onset, sync pulse, heel strike...).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub name: String,
    pub time_s: f64,
}

/// Uniformly sampled multichannel series.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeries {
    /// Stream name within a recording: "markers", "analog", "kinetics", "lever", ...
    pub name: String,
    /// Sample rate in Hz.
    pub rate_hz: f64,
    /// Time of the first sample in s.
    pub start_s: f64,
    /// Number of samples (every channel has this length).
    pub len: usize,
    pub channels: Vec<Channel>,
    pub events: Vec<Event>,
    /// Frame of the point and vector channels (normally [`ISB_FRAME`]).
    pub frame: String,
    /// What was done to the data, in order: source file, unit and axis conversions, filters.
    pub provenance: Vec<String>,
    /// Free-form facts (source format details) kept with the data.
    pub meta: BTreeMap<String, String>,
}

impl TimeSeries {
    pub fn new(name: impl Into<String>, rate_hz: f64, start_s: f64, len: usize) -> Self {
        TimeSeries {
            name: name.into(),
            rate_hz,
            start_s,
            len,
            channels: Vec::new(),
            events: Vec::new(),
            frame: ISB_FRAME.to_string(),
            provenance: Vec::new(),
            meta: BTreeMap::new(),
        }
    }
    /// Time of sample `i` in s.
    pub fn time(&self, i: usize) -> f64 {
        self.start_s + i as f64 / self.rate_hz
    }
    pub fn times(&self) -> Vec<f64> {
        (0..self.len).map(|i| self.time(i)).collect()
    }
    pub fn duration_s(&self) -> f64 {
        if self.len == 0 { 0.0 } else { (self.len - 1) as f64 / self.rate_hz }
    }
    pub fn channel(&self, name: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.name == name)
    }
    pub fn channel_mut(&mut self, name: &str) -> Option<&mut Channel> {
        self.channels.iter_mut().find(|c| c.name == name)
    }
    /// The samples of scalar channel `name` (None when there is none, or it is 3-D).
    pub fn scalar(&self, name: &str) -> Option<&[f64]> {
        match &self.channel(name)?.samples {
            Samples::Scalar(v) => Some(v),
            Samples::Point(_) => None,
        }
    }
    /// The samples of 3-D channel `name` (None when there is none, or it is scalar).
    pub fn point(&self, name: &str) -> Option<&[[f64; 3]]> {
        match &self.channel(name)?.samples {
            Samples::Point(v) => Some(v),
            Samples::Scalar(_) => None,
        }
    }
    /// Adds a channel; its length must equal `self.len`.
    pub fn push(&mut self, ch: Channel) {
        debug_assert_eq!(ch.samples.len(), self.len, "channel {} length", ch.name);
        self.channels.push(ch);
    }
}

/// A signed axis permutation taking source coordinates to ISB coordinates:
/// `isb[k] = sign[k] * src[axis[k]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    pub axis: [usize; 3],
    pub sign: [f64; 3],
}

impl AxisMap {
    pub const IDENTITY: AxisMap = AxisMap { axis: [0, 1, 2], sign: [1.0, 1.0, 1.0] };

    /// Builds the map from the source axes pointing forward and up
    /// (e.g. `('X', '+'), ('Z', '+')` for a Z-up lab). Right = forward × up.
    /// Returns None if the two axes coincide.
    pub fn from_forward_up(forward: (usize, f64), up: (usize, f64)) -> Option<AxisMap> {
        if forward.0 == up.0 || forward.0 > 2 || up.0 > 2 {
            return None;
        }
        let mut f = [0.0; 3];
        f[forward.0] = forward.1;
        let mut u = [0.0; 3];
        u[up.0] = up.1;
        let r = [f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]];
        let ri = (0..3).find(|&i| r[i] != 0.0)?;
        Some(AxisMap { axis: [forward.0, up.0, ri], sign: [forward.1, up.1, r[ri]] })
    }
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        [self.sign[0] * p[self.axis[0]], self.sign[1] * p[self.axis[1]], self.sign[2] * p[self.axis[2]]]
    }
    pub fn is_identity(&self) -> bool {
        *self == Self::IDENTITY
    }
    /// Human-readable, e.g. "X_isb = +X_src, Y_isb = +Z_src, Z_isb = -Y_src".
    pub fn describe(&self) -> String {
        let n = ['X', 'Y', 'Z'];
        (0..3)
            .map(|k| format!("{}_isb = {}{}_src", n[k], if self.sign[k] > 0.0 { '+' } else { '-' }, n[self.axis[k]]))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The marker name a channel label stands for: the label, or its part after the last `:`
/// (`S01:RAC` -> `RAC`).
pub fn marker_label(label: &str) -> &str {
    label.rsplit(':').next().unwrap_or(label).trim()
}

/// A file as read: its format, facts about the source, and one or more streams
/// (a C3D gives "markers" and "analog"; a SmartWheel CSV gives "kinetics").
#[derive(Debug, Clone)]
pub struct Recording {
    pub format: String,
    pub source: String,
    /// Ordered facts for `pipeline inspect` (rates, counts, units, frame decision...).
    pub facts: Vec<(String, String)>,
    pub streams: Vec<TimeSeries>,
}

impl Recording {
    pub fn stream(&self, name: &str) -> Option<&TimeSeries> {
        self.streams.iter().find(|s| s.name == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn z_up_lab_to_isb_is_a_proper_rotation() {
        // Z-up lab, X forward: Y_src points left, so Z_isb (right) = -Y_src.
        let m = AxisMap::from_forward_up((0, 1.0), (2, 1.0)).unwrap();
        assert_eq!(m.apply([1.0, 2.0, 3.0]), [1.0, 3.0, -2.0]);
        assert_eq!(AxisMap::from_forward_up((0, 1.0), (1, 1.0)).unwrap(), AxisMap::IDENTITY);
        assert!(AxisMap::from_forward_up((1, 1.0), (1, -1.0)).is_none());
    }

    #[test]
    fn gaps_are_runs_of_nan() {
        let c = Channel::scalar("a", ChannelKind::Other, "", "", vec![1.0, f64::NAN, f64::NAN, 2.0, f64::NAN]);
        assert_eq!(c.gaps(), vec![(1, 2), (4, 1)]);
        assert_eq!(c.n_missing(), 3);
    }
}
