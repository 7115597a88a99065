//! The time base of a TRC file: `(Frame# - 1) / DataRate`, checked against the
//! `Time` column, which wins (rate from its median step) when it contradicts
//! `DataRate`; frame gaps become NaN samples (time policy in the `trc` module docs).

use super::Trc;

/// The uniform time base chosen for a TRC file.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeBase {
    /// Sample rate in Hz.
    pub rate_hz: f64,
    /// Time of sample 0 in s.
    pub start_s: f64,
    /// Number of samples (rows, plus frames missing between them when filled).
    pub len: usize,
    /// Sample index of every data row.
    pub index: Vec<usize>,
    /// The decision, for provenance and facts.
    pub policy: String,
    /// What the frame numbers looked like.
    pub frames_note: String,
    /// Largest |Time column − grid time| in s (0 when there is no Time column).
    pub max_time_dev_s: f64,
}

/// Rounds a rate that is within 1e-9 (relative) of an integer.
fn tidy_rate(r: f64) -> f64 {
    let k = r.round();
    if k > 0.0 && (r - k).abs() <= 1e-9 * r { k } else { r }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// Chooses the time base of a TRC file: `(Frame# - 1) / DataRate` unless the `Time`
/// column contradicts `DataRate` (see the time policy in the [`trc`](super) module
/// docs). Rates in Hz, times in s.
pub fn time_base(trc: &Trc) -> TimeBase {
    let r = trc.data_rate;
    let n = trc.frames.len();
    let Some(&f0) = trc.frames.first() else {
        return TimeBase {
            rate_hz: r,
            start_s: 0.0,
            len: 0,
            index: Vec::new(),
            policy: format!("no data rows; rate = DataRate {r} Hz"),
            frames_note: "no data rows".into(),
            max_time_dev_s: 0.0,
        };
    };
    let f_last = trc.frames.last().copied().unwrap_or(f0);
    let mut consecutive = true;
    let mut increasing = true;
    for w in trc.frames.windows(2) {
        let d = i128::from(w[1]) - i128::from(w[0]);
        consecutive &= d == 1;
        increasing &= d >= 1;
    }
    let span = i128::from(f_last) - i128::from(f0) + 1;
    let row_order: Vec<usize> = (0..n).collect();
    let (index, len, frames_note) = if consecutive {
        (row_order.clone(), n, format!("Frame# {f0}..{f_last}, consecutive"))
    } else if increasing && span <= 2 * n as i128 + 16 {
        let idx = trc.frames.iter().map(|&f| (i128::from(f) - i128::from(f0)) as usize).collect();
        let span = span as usize;
        (idx, span, format!("Frame# {f0}..{f_last} with gaps: {} missing frames filled with NaN", span - n))
    } else {
        (
            row_order.clone(),
            n,
            format!("Frame# {f0}..{f_last} not consecutive and increasing; rows taken in file order"),
        )
    };
    let grid = |ix: usize| (f0 as f64 - 1.0 + ix as f64) / r;
    let mut offset: Option<f64> = None;
    let mut max_dev: f64 = 0.0;
    for (t, &ix) in trc.times_file.iter().zip(&index) {
        if !t.is_finite() {
            continue;
        }
        let dev = t - grid(ix);
        match offset {
            None => offset = Some(dev),
            Some(o) => max_dev = max_dev.max((dev - o).abs()),
        }
    }
    let half = 0.5 / r;
    if max_dev <= half + 1e-9 {
        let off = offset.unwrap_or(0.0);
        let (start_s, policy) = if off.abs() <= half {
            (grid(0), format!("t = (Frame# - 1) / DataRate ({r} Hz); the Time column agrees within {max_dev:.3e} s"))
        } else {
            (
                grid(0) + off,
                format!(
                    "rate = DataRate {r} Hz from the frame numbers; the Time column is offset by {off:.6} s from \
                     (Frame# - 1) / DataRate, so the file's first time {:.6} s is kept",
                    grid(0) + off
                ),
            )
        };
        return TimeBase { rate_hz: r, start_s, len, index, policy, frames_note, max_time_dev_s: max_dev };
    }
    // The Time column disagrees with DataRate: take the rate from its median step.
    let steps: Vec<f64> =
        trc.times_file.windows(2).map(|w| w[1] - w[0]).filter(|d| d.is_finite() && *d > 0.0).collect();
    let first_finite = trc.times_file.iter().enumerate().find(|(_, t)| t.is_finite());
    match (median(steps), first_finite) {
        (Some(dt), Some((i0, &t0))) => {
            let rate = tidy_rate(1.0 / dt);
            let start_s = t0 - i0 as f64 / rate;
            let dev = trc
                .times_file
                .iter()
                .enumerate()
                .filter(|(_, t)| t.is_finite())
                .map(|(i, t)| (t - (start_s + i as f64 / rate)).abs())
                .fold(0.0, f64::max);
            TimeBase {
                rate_hz: rate,
                start_s,
                len: n,
                index: row_order,
                policy: format!(
                    "the Time column disagrees with DataRate {r} Hz (off by up to {max_dev:.4} s); rate = 1 / median \
                     Time step = {rate} Hz, start = first Time {t0} s, rows in file order; largest deviation of \
                     the Time column from that grid {dev:.4} s"
                ),
                frames_note,
                max_time_dev_s: dev,
            }
        }
        _ => TimeBase {
            rate_hz: r,
            start_s: grid(0),
            len,
            index,
            policy: format!(
                "the Time column disagrees with DataRate {r} Hz but has no usable step; t = (Frame# - 1) / DataRate"
            ),
            frames_note,
            max_time_dev_s: max_dev,
        },
    }
}
