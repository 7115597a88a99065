//! The cycles of one recorded trial ([`trial_cycles`]), by one of three rules chosen by the
//! trial's interface and what its series holds:
//!
//! * **lever** trials: [`super::lever`] on `lever_angle` (rad) and the tangential force `force.y`
//!   (N, lever sensor frame): a push is the lever moving forward under load (the clutch drives),
//!   from its rearmost to its foremost angle. `[cycles.lever]`.
//! * **handrim** trials with SmartWheel kinetics (`force`, `moment` in the hub frame,
//!   `wheel_angle`): the signal is `|F|` (N) or the propulsive moment `Mz·sign` (N·m; the sign by
//!   wheel side, `mz_sign_right`/`mz_sign_left`), detected with [`super::detect_cycles`] (Kinetics
//!   Toolkit semantics), on forces already zeroed by preprocess
//!   ([`crate::preprocess::wheel_offsets`]). The tangential force is `Mz·sign / handrim_radius_m`. `[cycles.handrim]`.
//! * **handrim** trials with markers only: the hand–rim contact rule [`super::kinematic`] on the
//!   hand and axle markers of the force side (default right). `[cycles.kinematic]`.
//!
//! Cycles touching a trial edge (no following push, or a push at the first sample, or a push
//! whose rearmost/foremost point lies outside the data) and cycles with a NaN sample of the rule's
//! signals anywhere from push onset to end are dropped and counted (`dropped_edge`,
//! `dropped_gap`). Per kept cycle the statistics of [`super::stats`], and the rule's signals
//! time-normalised ([`super::stats::curves_table`]).

use super::stats::{self, CycleSignals, CycleStats, StatsGroup};
use super::{Cycle, contact_trace, detect_cycles, handrim_contacts, lever::lever_cycles};
use super::{CyclesConfig, CyclesError, HandrimSignal};
use crate::series::TimeSeries;
use crate::tables::Table;
use crate::types::{Interface, Side};
use serde_json::json;

/// The cycles of one trial and what was dropped.
#[derive(Debug, Clone)]
pub struct TrialCycles {
    pub trial: String,
    /// "lever", "handrim_kinetic" or "handrim_kinematic".
    pub rule: &'static str,
    /// Statistics of the kept cycles, `index` 0.. in time order.
    pub cycles: Vec<CycleStats>,
    pub dropped_edge: usize,
    pub dropped_gap: usize,
    /// Time-normalised curves of the rule's signals.
    pub curves: Table,
    /// What was done (offset fits, ...).
    pub notes: Vec<String>,
}

/// Whether every sample of every signal from the one at or before `t0_s` to the one at or after
/// `t1_s` (s) is finite (and inside the data).
fn span_finite(signals: &[&[f64]], rate_hz: f64, start_s: f64, t0_s: f64, t1_s: f64) -> bool {
    let u0 = ((t0_s - start_s) * rate_hz + 1e-9).floor();
    let u1 = ((t1_s - start_s) * rate_hz - 1e-9).ceil();
    if !(u0.is_finite() && u1.is_finite()) || u0 < 0.0 || u1 < u0 {
        return false;
    }
    let (a, b) = (u0 as usize, u1 as usize);
    signals.iter().all(|s| s.get(a..=b).is_some_and(|w| w.iter().all(|v| v.is_finite())))
}

/// Keeps the complete cycles of `found`, counting the dropped ones.
struct Kept {
    cycles: Vec<(usize, Cycle)>,
    edge: usize,
    gap: usize,
}

fn keep(found: &[Cycle], gap_signals: &[&[f64]], rate_hz: f64, start_s: f64) -> Kept {
    let mut k = Kept { cycles: Vec::new(), edge: 0, gap: 0 };
    for c in found {
        let Some(end) = c.end_s else {
            k.edge += 1;
            continue;
        };
        if c.push_start_s <= start_s + 0.5 / rate_hz {
            k.edge += 1;
            continue;
        }
        if !span_finite(gap_signals, rate_hz, start_s, c.push_start_s, end) {
            k.gap += 1;
            continue;
        }
        k.cycles.push((k.cycles.len(), *c));
    }
    k
}

/// The channels [`trial_cycles`] reads (those a trial has): the lever and SmartWheel signals and
/// the hand and axle markers of `side`.
pub fn channels_used(side: Side, cfg: &CyclesConfig) -> [&str; 6] {
    let (hand, axle) = cfg.kinematic.markers(side);
    ["lever_angle", "force", "moment", "wheel_angle", hand, axle]
}

/// Finds and measures the cycles of one propulsion trial `name` (its preprocessed series `ts`,
/// at least the channels of [`channels_used`]) by the rule of its `interface`; `side` is the
/// force side (the SmartWheel's wheel, the marker rule's hand). Errors name the missing channel.
pub fn trial_cycles(
    ts: &TimeSeries,
    name: &str,
    interface: Interface,
    side: Side,
    cfg: &CyclesConfig,
) -> Result<TrialCycles, CyclesError> {
    let kc = &cfg.kinematic;
    let (hand, axle) = kc.markers(side);
    let (rate, start) = (ts.rate_hz, ts.start_s);
    let missing = |what: &str| CyclesError::NoChannel(what.to_string());
    let mut notes = Vec::new();
    let n_pts = cfg.curve_points;
    let finish = |rule: &'static str,
                  kept: Kept,
                  extra_edge: usize,
                  extra_gap: usize,
                  sig: CycleSignals,
                  curves: &[(&str, &[f64])],
                  notes: Vec<String>|
     -> Result<TrialCycles, CyclesError> {
        let cycles: Vec<CycleStats> = kept.cycles.iter().filter_map(|(i, c)| stats::cycle_stats(*i, c, &sig)).collect();
        let curves = stats::curves_table(&format!("{name} cycle curves"), &kept.cycles, curves, rate, start, n_pts)?;
        Ok(TrialCycles {
            trial: name.to_string(),
            rule,
            cycles,
            dropped_edge: kept.edge + extra_edge,
            dropped_gap: kept.gap + extra_gap,
            curves,
            notes,
        })
    };
    match interface {
        Interface::Lever => {
            let angle = ts.scalar("lever_angle").map(<[f64]>::to_vec).ok_or_else(|| missing("`lever_angle`"))?;
            let force = ts.point("force").map(<[[f64; 3]]>::to_vec).ok_or_else(|| missing("`force`"))?;
            let ft: Vec<f64> = force.iter().map(|f| f[1]).collect();
            let fmag: Vec<f64> = force.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect();
            let mz: Option<Vec<f64>> =
                ts.point("moment").map(<[[f64; 3]]>::to_vec).map(|m| m.iter().map(|v| v[2]).collect());
            let found = lever_cycles(&angle, &ft, rate, start, &cfg.lever);
            let kept = keep(&found.cycles, &[&angle, &fmag], rate, start);
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: Some(&angle),
                tangential_n: Some(&ft),
                total_force_n: Some(&fmag),
                moment_nm: mz.as_deref(),
            };
            let mut curves: Vec<(&str, &[f64])> =
                vec![("lever_angle_rad", &angle), ("tangential_force_n", &ft), ("total_force_n", &fmag)];
            if let Some(m) = &mz {
                curves.push(("moment_nm", m));
            }
            finish("lever", kept, found.dropped_edge, found.dropped_gap, sig, &curves, notes)
        }
        Interface::Handrim if ts.channel("moment").is_some() => {
            let hc = &cfg.handrim;
            let force = ts.point("force").map(<[[f64; 3]]>::to_vec).ok_or_else(|| missing("`force`"))?;
            let moment = ts.point("moment").map(<[[f64; 3]]>::to_vec).ok_or_else(|| missing("`moment`"))?;
            let theta = ts.scalar("wheel_angle").map(<[f64]>::to_vec);
            let sign = hc.mz_sign(side);
            let signal = |f: &[[f64; 3]], m: &[[f64; 3]]| -> Vec<f64> {
                match hc.signal {
                    HandrimSignal::TotalForce => {
                        f.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).collect()
                    }
                    HandrimSignal::Mz => m.iter().map(|v| sign * v[2]).collect(),
                }
            };
            let rule = hc.rule;
            let sig_v = signal(&force, &moment);
            let found = detect_cycles(&sig_v, rate, start, &rule);
            let kept = keep(&found, &[&sig_v], rate, start);
            let mprop: Vec<f64> = moment.iter().map(|v| sign * v[2]).collect();
            let ft: Vec<f64> = mprop.iter().map(|m| m / hc.handrim_radius_m).collect();
            let fmag: Vec<f64> = force.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect();
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: theta.as_deref(),
                tangential_n: Some(&ft),
                total_force_n: Some(&fmag),
                moment_nm: Some(&mprop),
            };
            let curves: Vec<(&str, &[f64])> =
                vec![("total_force_n", &fmag), ("moment_nm", &mprop), ("tangential_force_n", &ft)];
            finish("handrim_kinetic", kept, 0, 0, sig, &curves, notes)
        }
        Interface::Handrim => {
            let h =
                ts.point(hand).map(<[[f64; 3]]>::to_vec).ok_or_else(|| missing(&format!("hand marker `{hand}`")))?;
            let a =
                ts.point(axle).map(<[[f64; 3]]>::to_vec).ok_or_else(|| missing(&format!("axle marker `{axle}`")))?;
            let rule = kc.rule;
            let found = handrim_contacts(&h, &a, rate, start, &rule);
            let comps: Vec<Vec<f64>> = (0..2)
                .flat_map(|k| [h.iter().map(|p| p[k]).collect::<Vec<f64>>(), a.iter().map(|p| p[k]).collect()])
                .collect();
            let refs: Vec<&[f64]> = comps.iter().map(|v| v.as_slice()).collect();
            let kept = keep(&found, &refs, rate, start);
            let tr = contact_trace(&h, &a, rate, &rule);
            let sig = CycleSignals {
                rate_hz: rate,
                start_s: start,
                angle_rad: None,
                tangential_n: None,
                total_force_n: None,
                moment_nm: None,
            };
            let curves: Vec<(&str, &[f64])> = vec![
                ("hand_radius_m", &tr.radius_m),
                ("hand_speed_rad_s", &tr.hand_rad_s),
                ("wheel_speed_rad_s", &tr.wheel_rad_s),
            ];
            notes.push(format!("marker-only contact rule on {hand} and {axle}"));
            finish("handrim_kinematic", kept, 0, 0, sig, &curves, notes)
        }
    }
}

/// The per-cycle table of one trial, with its subject, trial and rule in the metadata.
pub fn trial_table(subject: &str, tc: &TrialCycles) -> Result<Table, CyclesError> {
    let mut t = stats::cycles_table(&format!("{subject} {} cycles", tc.trial), &tc.cycles)?;
    t.meta.insert("subject".into(), subject.into());
    t.meta.insert("trial".into(), tc.trial.clone());
    t.meta.insert("rule".into(), tc.rule.into());
    t.meta.insert("dropped_edge".into(), tc.dropped_edge.to_string());
    t.meta.insert("dropped_gap".into(), tc.dropped_gap.to_string());
    t.meta.insert("notes".into(), json!(tc.notes).to_string());
    Ok(t)
}

/// The subject's statistics table: one row per trial and one `all` row over every trial's cycles.
pub fn subject_stats(subject: &str, trials: &[TrialCycles]) -> Result<Table, CyclesError> {
    let all: Vec<CycleStats> = trials.iter().flat_map(|t| t.cycles.iter().copied()).collect();
    let mut groups: Vec<StatsGroup> = trials
        .iter()
        .map(|t| StatsGroup {
            label: t.trial.clone(),
            cycles: &t.cycles,
            dropped_edge: t.dropped_edge,
            dropped_gap: t.dropped_gap,
        })
        .collect();
    groups.push(StatsGroup {
        label: "all".into(),
        cycles: &all,
        dropped_edge: trials.iter().map(|t| t.dropped_edge).sum(),
        dropped_gap: trials.iter().map(|t| t.dropped_gap).sum(),
    });
    let mut t = stats::stats_table(&format!("{subject} cycle statistics"), &groups)?;
    t.meta.insert("subject".into(), subject.into());
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::{ReadOptions, read_path};
    use std::path::{Path, PathBuf};

    fn shared(rel: &str) -> Option<PathBuf> {
        let p = PathBuf::from(format!("{}/../shared/data/{rel}", env!("CARGO_MANIFEST_DIR")));
        if p.exists() {
            Some(p)
        } else {
            eprintln!("skipped: {} not found", p.display());
            None
        }
    }

    /// A recording's stream, as the stage would read it back from its preprocess output.
    fn stream(src: &Path, stream: &str) -> TimeSeries {
        let rec = read_path(src, &ReadOptions::default()).expect("read");
        rec.stream(stream).expect("stream").clone()
    }

    /// fei-nta trial 2, right SmartWheel, |Mz| rule of the data notes: push onsets 0.88, 1.93,
    /// 2.93, 3.87, 4.88 s.
    #[test]
    fn smartwheel_mz_rule() {
        let Some(src) = shared("fei-nta-propulsion/day2/trial-02/SW2-02.csv") else { return };
        let ts = stream(&src, "kinetics");
        let cfg = CyclesConfig {
            handrim: super::super::HandrimConfig {
                signal: HandrimSignal::Mz,
                rule: super::super::CycleRule {
                    push_threshold: 2.0,
                    recovery_threshold: 1.0,
                    min_push_s: 0.1,
                    min_recovery_s: 0.2,
                    min_push_peak: Some(5.0),
                    ..super::super::CycleRule::KTK_TUTORIAL
                },
                ..Default::default()
            },
            ..CyclesConfig::default()
        };
        let tc = trial_cycles(&ts, "t", Interface::Handrim, Side::Right, &cfg).unwrap();
        eprintln!("{:?} {:?}", tc.notes, tc.cycles.iter().map(|c| c.push_onset_s).collect::<Vec<_>>());
        assert_eq!(tc.rule, "handrim_kinetic");
        let want = [0.88, 1.93, 2.93, 3.87, 4.88];
        assert!(tc.cycles.len() >= want.len(), "{:?}", tc.cycles);
        for (c, w) in tc.cycles.iter().zip(want) {
            assert!((c.push_onset_s - w).abs() <= 0.03, "{c:?}");
            // Propulsive moment positive on the right wheel after the sign correction.
            assert!(c.peak_moment_nm > 5.0 && c.push_angle_rad > 0.0, "{c:?}");
            assert!((c.cadence_cpm - 60.0 / c.cycle_time_s).abs() < 1e-9);
        }
        assert_eq!(tc.curves.n_rows(), tc.cycles.len() * 101);
    }

    /// fei-nta trial 2 markers only (R3M, RW): contact onsets 2.53, 3.53, 4.59, 5.57, 6.53 s.
    #[test]
    fn marker_only_handrim_rule() {
        let Some(src) = shared("fei-nta-propulsion/day2/trial-02/wc2.trc") else { return };
        let ts = stream(&src, "markers");
        let tc = trial_cycles(&ts, "t", Interface::Handrim, Side::Right, &CyclesConfig::default()).unwrap();
        eprintln!("{:?} edge {} gap {}", tc.cycles, tc.dropped_edge, tc.dropped_gap);
        assert_eq!(tc.rule, "handrim_kinematic");
        let want = [2.53, 3.53, 4.59, 5.57, 6.53];
        assert!(!tc.cycles.is_empty());
        for c in &tc.cycles {
            assert!(want.iter().any(|w| (c.push_onset_s - w).abs() <= 0.1), "{c:?}");
            assert!(c.peak_total_force_n.is_nan());
        }
        assert_eq!(tc.curves.n_rows(), tc.cycles.len() * 101);
        // Wrong marker names: an error naming the channel.
        let mut cfg = CyclesConfig::default();
        cfg.kinematic.hand_marker_right = "NOPE".into();
        let e = trial_cycles(&ts, "t", Interface::Handrim, Side::Right, &cfg).unwrap_err();
        assert!(e.to_string().contains("NOPE"), "{e}");
        // A lever trial on this file lacks its channels.
        let e = trial_cycles(&ts, "t", Interface::Lever, Side::Right, &cfg).unwrap_err();
        assert!(e.to_string().contains("lever_angle"), "{e}");
    }
}
