//! Signal conditioning of a recorded trial, channel by channel: short gaps filled (cubic spline
//! or linear), longer gaps left NaN, a zero-lag Butterworth low-pass per signal kind (or with the
//! cutoff chosen by Winter's residual analysis), and resampling to the trial's one time base
//! ([`ChannelConditioner`]); and the force-to-marker clock offset from the config or a sync event
//! present in both files ([`sync_offset`]). Before that, on the raw samples: SmartWheel dynamic
//! offsets removed ([`wheel_offsets`], Kinetics Toolkit's method) and marker label swaps checked
//! over the subject's trials and optionally fixed ([`labels`]). The `preprocess` stage streams a
//! trial's files through these in chunks (src/stages/preprocess.rs).
//!
//! Order per channel: gap fill -> filter (each finite run separately) -> resample (cubic).
//! Filtering before resampling also serves as the anti-alias filter.

pub mod labels;
pub mod wheel_offsets;

use crate::series::{Channel, ChannelKind, Event, Samples};
use crate::settings::SettingError;
use crate::signal::{butterworth, gapfill, resample, residual};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
pub use wheel_offsets::{WheelOffsets, WheelOffsetsError, WheelOffsetsMethod};

/// What can go wrong conditioning a trial.
#[derive(Debug, thiserror::Error)]
pub enum PreprocessError {
    #[error("sync event {event:?} not found in the {file} file")]
    SyncEventMissing { event: String, file: &'static str },
    #[error("channel {channel}: {source}")]
    Filter { channel: String, source: butterworth::FilterError },
    #[error(transparent)]
    Setting(#[from] SettingError),
    #[error(transparent)]
    WheelOffsets(#[from] WheelOffsetsError),
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum GapFillMethod {
    Cubic,
    Linear,
    None,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CutoffMethod {
    /// Cutoffs from this section.
    Fixed,
    /// Winter's residual analysis per channel, within [residual_fc_min_hz, residual_fc_max_hz].
    Residual,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PreprocessConfig {
    /// Longest gap filled by interpolation, in s; longer gaps stay NaN.
    pub max_gap_s: f64,
    pub gap_fill: GapFillMethod,
    /// Butterworth order of one pass (even); applied forward and backward (zero lag).
    pub filter_order: usize,
    /// Cutoff method; `fixed` uses the `*_cutoff_hz` keys below.
    pub cutoff_method: CutoffMethod,
    /// -3 dB cutoff of the zero-lag filter for markers, in Hz (0 = no filter).
    pub marker_cutoff_hz: f64,
    /// Cutoff for forces and moments, in Hz (0 = no filter).
    pub force_cutoff_hz: f64,
    /// Cutoff for angles (lever, wheel), in Hz (0 = no filter).
    pub angle_cutoff_hz: f64,
    pub residual_fc_min_hz: f64,
    pub residual_fc_max_hz: f64,
    /// Common output rate in Hz; 0 = the marker rate of each trial.
    pub resample_hz: f64,
    /// SmartWheel dynamic offsets (`a sin θ + b cos θ + c` per force and moment component,
    /// [`wheel_offsets`]), removed from the raw samples of streams with `wheel_angle`, `force`
    /// and `moment` (lever trials untouched): `auto` (default: the trial's `offsets_from`
    /// recording when it has one, else Kinetics Toolkit's recovery selection on the trial),
    /// `baseline` (only `offsets_from`; an error without it) or `none`.
    pub wheel_offsets: WheelOffsetsMethod,
    /// Range (max − min) of Mz the automatic selection shrinks the recovery samples to, N·m
    /// (Kinetics Toolkit's 2.24).
    pub wheel_offsets_mz_range_nm: f64,
    /// Marker groups whose labels are checked for swaps ([`labels`]), by segment name, e.g.
    /// `humerus_l = ["LAS", "LPS", "LAI", "LPI", "LLE", "LME"]` (3 to 8 labels; include the
    /// segment's bony landmarks: a plate alone is near-symmetric). Default none (no check).
    pub segment_markers: BTreeMap<String, Vec<String>>,
    /// Relabel the channels of suspected swaps in the output (default false: report only).
    pub fix_label_swaps: bool,
    /// Least improvement of the RMS inter-marker distance misfit a relabelling must bring (and
    /// at most half the misfit must remain) to count as a swap, mm (default 3).
    pub label_swap_min_mm: f64,
    /// Shortest swap that begins mid-trial, s (default 0.2).
    pub label_swap_min_s: f64,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig {
            max_gap_s: 0.1,
            gap_fill: GapFillMethod::Cubic,
            filter_order: 2,
            cutoff_method: CutoffMethod::Fixed,
            marker_cutoff_hz: 6.0,
            force_cutoff_hz: 10.0,
            angle_cutoff_hz: 10.0,
            residual_fc_min_hz: 1.0,
            residual_fc_max_hz: 20.0,
            resample_hz: 0.0,
            wheel_offsets: WheelOffsetsMethod::Auto,
            wheel_offsets_mz_range_nm: wheel_offsets::KTK_MZ_RANGE_NM,
            segment_markers: BTreeMap::new(),
            fix_label_swaps: false,
            label_swap_min_mm: 3.0,
            label_swap_min_s: 0.2,
        }
    }
}

impl PreprocessConfig {
    /// Checks the section; errors name the key (`preprocess.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        if self.filter_order == 0 || !self.filter_order.is_multiple_of(2) {
            return Err(SettingError::new("preprocess.filter_order", "must be even and >= 2"));
        }
        for (name, v) in [
            ("max_gap_s", self.max_gap_s),
            ("marker_cutoff_hz", self.marker_cutoff_hz),
            ("force_cutoff_hz", self.force_cutoff_hz),
            ("angle_cutoff_hz", self.angle_cutoff_hz),
            ("resample_hz", self.resample_hz),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(SettingError::new(format!("preprocess.{name}"), format!("{v} must be >= 0")));
            }
        }
        crate::settings::check_range(
            "preprocess.wheel_offsets_mz_range_nm",
            self.wheel_offsets_mz_range_nm,
            1e-3,
            1e3,
            "N·m",
        )?;
        crate::settings::check_range("preprocess.label_swap_min_mm", self.label_swap_min_mm, 0.1, 1e3, "mm")?;
        crate::settings::check_range("preprocess.label_swap_min_s", self.label_swap_min_s, 0.0, 60.0, "s")?;
        for (group, labels) in &self.segment_markers {
            let key = format!("preprocess.segment_markers.{group}");
            if !(3..=labels::MAX_GROUP).contains(&labels.len()) {
                return Err(SettingError::new(
                    key,
                    format!("{} labels: a group needs 3 to {}", labels.len(), labels::MAX_GROUP),
                ));
            }
            let mut seen = std::collections::BTreeSet::new();
            if let Some(l) = labels.iter().find(|l| l.is_empty() || !seen.insert(l.as_str())) {
                return Err(SettingError::new(key, format!("label {l:?} empty or listed twice")));
            }
        }
        Ok(())
    }

    /// The fixed cutoff of a signal kind, Hz (0 = not filtered).
    pub fn cutoff_for(&self, kind: ChannelKind) -> f64 {
        match kind {
            ChannelKind::Marker => self.marker_cutoff_hz,
            ChannelKind::Force | ChannelKind::Moment => self.force_cutoff_hz,
            ChannelKind::Angle | ChannelKind::AngularVelocity | ChannelKind::Velocity => self.angle_cutoff_hz,
            ChannelKind::Analog | ChannelKind::Other => 0.0,
        }
    }

    /// One line describing the processing, for the provenance.
    pub fn describe(&self, rate_hz: f64, t0_s: f64) -> String {
        format!(
            "gap fill {:?} up to {} s; zero-lag Butterworth order {} x2 passes (cutoff = -3 dB of the pair) {}; resampled (cubic) to {} Hz from t = {} s",
            self.gap_fill,
            self.max_gap_s,
            self.filter_order,
            match self.cutoff_method {
                CutoffMethod::Fixed => format!(
                    "markers {} Hz, forces {} Hz, angles {} Hz",
                    self.marker_cutoff_hz, self.force_cutoff_hz, self.angle_cutoff_hz
                ),
                CutoffMethod::Residual => format!(
                    "cutoffs by Winter's residual analysis in {}..{} Hz",
                    self.residual_fc_min_hz, self.residual_fc_max_hz
                ),
            },
            rate_hz,
            t0_s
        )
    }
}

/// Whether an event called `name` is the sync event `wanted`: the same name, or the
/// name after a C3D context ("General sync" matches "sync"), ignoring case.
pub fn event_matches(name: &str, wanted: &str) -> bool {
    let n = name.trim().to_ascii_lowercase();
    let w = wanted.trim().to_ascii_lowercase();
    n == w || n.ends_with(&format!(" {w}"))
}

/// The offset o (s) with force time + o = marker time, and how it was found: `offset_s` when
/// given, else the time difference of the event `event` in the marker and the force events, else 0
/// (the clocks taken as equal).
pub fn sync_offset(
    offset_s: Option<f64>,
    event: Option<&str>,
    marker_events: Option<&[Event]>,
    force_events: Option<&[Event]>,
) -> Result<(f64, String), PreprocessError> {
    if let Some(o) = offset_s {
        return Ok((o, format!("sync offset {o} s from the config")));
    }
    if let Some(ev) = event {
        let find = |events: Option<&[Event]>, file: &'static str| {
            events
                .and_then(|es| es.iter().find(|e| event_matches(&e.name, ev)).map(|e| e.time_s))
                .ok_or_else(|| PreprocessError::SyncEventMissing { event: ev.to_string(), file })
        };
        let tm = find(marker_events, "marker")?;
        let tf = find(force_events, "force")?;
        return Ok((
            tm - tf,
            format!("sync event {ev:?}: marker time {tm} s, force time {tf} s, offset {} s", tm - tf),
        ));
    }
    Ok((0.0, "no sync given: force and marker clocks taken as equal".into()))
}

/// Per-channel state kept across the chunks of a trial: the cutoff (decided once, on the first
/// chunk) and the counts for the report.
#[derive(Debug, Clone)]
pub struct ChannelConditioner {
    pub cutoff_hz: f64,
    /// Samples filled by interpolation.
    pub filled: usize,
    /// Output samples left missing (NaN).
    pub left_missing: usize,
}

impl ChannelConditioner {
    /// The conditioner of `ch` sampled at `rate` Hz: the fixed cutoff of its kind, or (cutoff
    /// method `residual`) the largest cutoff residual analysis finds on the longest finite run of
    /// each component.
    pub fn new(ch: &Channel, rate: f64, pp: &PreprocessConfig) -> ChannelConditioner {
        ChannelConditioner { cutoff_hz: choose_cutoff(ch, rate, pp), filled: 0, left_missing: 0 }
    }

    /// Gap fill, filter and resample `ch` (sampled at `rate_in` Hz from `start_in` s) onto
    /// `n_out` samples at `rate_out` Hz from `start_out` s.
    #[allow(clippy::too_many_arguments)]
    pub fn condition(
        &mut self,
        ch: &Channel,
        rate_in: f64,
        start_in: f64,
        pp: &PreprocessConfig,
        rate_out: f64,
        start_out: f64,
        n_out: usize,
    ) -> Result<Samples, PreprocessError> {
        let max_gap = (pp.max_gap_s * rate_in).round() as usize;
        let method = match pp.gap_fill {
            GapFillMethod::Cubic => Some(gapfill::GapFill::CubicSpline),
            GapFillMethod::Linear => Some(gapfill::GapFill::Linear),
            GapFillMethod::None => None,
        };
        let cutoff = self.cutoff_hz;
        let filt = |x: &[f64]| -> Result<Vec<f64>, PreprocessError> {
            if cutoff <= 0.0 || cutoff >= 0.5 * rate_in {
                return Ok(x.to_vec());
            }
            butterworth::filtfilt_nan_segments(x, cutoff, rate_in, pp.filter_order, 0)
                .map_err(|source| PreprocessError::Filter { channel: ch.name.clone(), source })
        };
        let interp = resample::Interp::Cubic;
        match &ch.samples {
            Samples::Scalar(v) => {
                let mut x = v.clone();
                let before = x.iter().filter(|v| !v.is_finite()).count();
                if let Some(m) = method {
                    gapfill::fill_gaps(&mut x, max_gap, m);
                }
                let after = x.iter().filter(|v| !v.is_finite()).count();
                self.filled += before - after;
                let y = filt(&x)?;
                let r = resample::resample_uniform(&y, rate_in, start_in, rate_out, start_out, n_out, interp);
                self.left_missing += r.iter().filter(|v| !v.is_finite()).count();
                Ok(Samples::Scalar(r))
            }
            Samples::Point(p) => {
                let mut q = p.clone();
                let miss = |q: &[[f64; 3]]| q.iter().filter(|s| !s.iter().all(|c| c.is_finite())).count();
                let before = miss(&q);
                if let Some(m) = method {
                    gapfill::fill_gaps_points(&mut q, max_gap, m);
                }
                self.filled += before - miss(&q);
                let mut outc: Vec<Vec<f64>> = Vec::with_capacity(3);
                for k in 0..3 {
                    let x: Vec<f64> =
                        q.iter().map(|s| if s.iter().all(|c| c.is_finite()) { s[k] } else { f64::NAN }).collect();
                    let y = filt(&x)?;
                    outc.push(resample::resample_uniform(&y, rate_in, start_in, rate_out, start_out, n_out, interp));
                }
                let r: Vec<[f64; 3]> = (0..n_out).map(|i| [outc[0][i], outc[1][i], outc[2][i]]).collect();
                self.left_missing += miss(&r);
                Ok(Samples::Point(r))
            }
        }
    }
}

/// The cutoff of a channel: fixed by kind, or by residual analysis on its first finite run.
fn choose_cutoff(ch: &Channel, rate: f64, pp: &PreprocessConfig) -> f64 {
    let fixed = pp.cutoff_for(ch.kind);
    if fixed <= 0.0 || pp.cutoff_method == CutoffMethod::Fixed {
        return fixed;
    }
    let series: Vec<Vec<f64>> = match &ch.samples {
        Samples::Scalar(v) => vec![v.clone()],
        Samples::Point(p) => (0..3).map(|k| p.iter().map(|q| q[k]).collect()).collect(),
    };
    let mut best: f64 = 0.0;
    for s in series {
        // longest finite run
        let (mut bs, mut bl, mut i) = (0, 0, 0);
        while i < s.len() {
            if s[i].is_finite() {
                let st = i;
                while i < s.len() && s[i].is_finite() {
                    i += 1;
                }
                if i - st > bl {
                    bs = st;
                    bl = i - st;
                }
            } else {
                i += 1;
            }
        }
        let fmax = pp.residual_fc_max_hz.min(0.45 * rate);
        if let Ok(r) = residual::residual_analysis(&s[bs..bs + bl], rate, pp.residual_fc_min_hz, fmax, 0.5)
            && let Some(fc) = r.cutoff_hz
        {
            best = best.max(fc);
        }
    }
    if best > 0.0 { best } else { fixed }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_offset_from_config_event_or_none() {
        let ev = |n: &str, t: f64| Event { name: n.into(), time_s: t };
        let (m, f) = (vec![ev("General sync", 2.25)], vec![ev("sync", 1.0)]);
        assert_eq!(sync_offset(Some(0.5), Some("sync"), Some(&m), Some(&f)).unwrap().0, 0.5);
        assert_eq!(sync_offset(None, Some("sync"), Some(&m), Some(&f)).unwrap().0, 1.25);
        assert_eq!(sync_offset(None, None, None, None).unwrap().0, 0.0);
        let e = sync_offset(None, Some("sync"), Some(&m), None).unwrap_err();
        assert!(e.to_string().contains("not found in the force file"), "{e}");
        assert!(event_matches("General SYNC", "sync") && !event_matches("async", "sync"));
    }

    #[test]
    fn filter_order_must_be_even() {
        let e = PreprocessConfig { filter_order: 3, ..PreprocessConfig::default() }.validate().unwrap_err();
        assert_eq!(e.key, "preprocess.filter_order");
        assert!(PreprocessConfig::default().validate().is_ok());
        let c: PreprocessConfig = toml::from_str(
            "wheel_offsets = \"baseline\"\nfix_label_swaps = true\n[segment_markers]\nhumerus_l = [\"LAS\", \"LPS\", \"LLE\"]\n",
        )
        .unwrap();
        assert_eq!(c.wheel_offsets, WheelOffsetsMethod::Baseline);
        assert!(c.validate().is_ok() && c.fix_label_swaps);
        let bad: PreprocessConfig =
            toml::from_str("[segment_markers]\nhumerus_l = [\"LAS\", \"LAS\", \"LLE\"]\n").unwrap();
        assert_eq!(bad.validate().unwrap_err().key, "preprocess.segment_markers.humerus_l");
        let bad: PreprocessConfig = toml::from_str("[segment_markers]\nx = [\"A\", \"B\"]\n").unwrap();
        assert!(bad.validate().is_err());
        let bad = PreprocessConfig { wheel_offsets_mz_range_nm: 0.0, ..PreprocessConfig::default() };
        assert_eq!(bad.validate().unwrap_err().key, "preprocess.wheel_offsets_mz_range_nm");
        assert!(toml::from_str::<PreprocessConfig>("wheel_offsets = \"maybe\"\n").is_err());
    }
}
