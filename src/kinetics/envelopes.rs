//! Per-joint torque ranges over the propulsion cycles (the paper's Table 1) and the joint-torque
//! limits the optimizer uses.
//!
//! Per joint and cycle ([`cycle_envelopes`]) the minimum and maximum torque over the samples with
//! push onset <= t <= end (a cycle with a NaN torque sample of that joint gets NaN and is left out
//! of that joint's means); then per joint the mean ± SD (sample SD) over the subject's cycles
//! ([`summary_table`]).
//!
//! Torque limits ([`torque_limits`]): `limits = "fixed"` (default) gives the paper's simulation
//! limits ±25 N·m (shoulder: `shoulder_*`), ±20 N·m (elbow: `elbow_flex`, `pro_sup`), ±10 N·m
//! (wrist: `wrist_*`; [`crate::paper`]), configurable in `[envelopes.fixed_limits_nm]`;
//! `limits = "envelopes"` gives `[mean min − k·SD, mean max + k·SD]` of a measured envelope,
//! `k = envelope_sd_factor`.

use super::KineticsError;
use crate::paper;
use crate::series::{Samples, TimeSeries};
use crate::settings::SettingError;
use crate::tables::{Table, fmt_pm, mean_sd};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Where the optimizer's torque limits come from.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum LimitSource {
    /// The fixed limits of `fixed_limits_nm` (the paper's simulation limits by default).
    #[default]
    Fixed,
    /// The measured envelope widened by `envelope_sd_factor` SDs.
    Envelopes,
}

/// Symmetric torque limits per joint group, N·m (the paper: shoulder ±25, elbow ±20, wrist ±10).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FixedLimits {
    /// `shoulder_elv_plane`, `shoulder_elv`, `shoulder_rot` (default 25 N·m).
    pub shoulder: f64,
    /// `elbow_flex`, `pro_sup` (default 20 N·m).
    pub elbow: f64,
    /// `wrist_flex`, `wrist_dev` (default 10 N·m).
    pub wrist: f64,
}

impl Default for FixedLimits {
    fn default() -> Self {
        FixedLimits {
            shoulder: paper::TORQUE_LIMIT_SHOULDER_NM,
            elbow: paper::TORQUE_LIMIT_ELBOW_NM,
            wrist: paper::TORQUE_LIMIT_WRIST_NM,
        }
    }
}

/// The `[envelopes]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopesConfig {
    /// `fixed` (default) or `envelopes`: the source of [`torque_limits`].
    pub limits: LimitSource,
    /// Limits for `limits = "fixed"`, N·m.
    pub fixed_limits_nm: FixedLimits,
    /// SDs added on both sides of the mean envelope for `limits = "envelopes"` (default 1).
    pub envelope_sd_factor: f64,
}

impl Default for EnvelopesConfig {
    fn default() -> Self {
        EnvelopesConfig { limits: LimitSource::Fixed, fixed_limits_nm: FixedLimits::default(), envelope_sd_factor: 1.0 }
    }
}

impl EnvelopesConfig {
    /// Checks the section; the message names the key (`envelopes.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let f = &self.fixed_limits_nm;
        for (k, v) in [("shoulder", f.shoulder), ("elbow", f.elbow), ("wrist", f.wrist)] {
            if !(v.is_finite() && v > 0.0 && v <= 1e4) {
                return Err(SettingError::new(
                    format!("envelopes.fixed_limits_nm.{k}"),
                    format!("{v} must be within 0..10000 (N·m, > 0)"),
                ));
            }
        }
        let k = self.envelope_sd_factor;
        if !(k.is_finite() && (0.0..=10.0).contains(&k)) {
            return Err(SettingError::new("envelopes.envelope_sd_factor", format!("{k} must be within 0..10")));
        }
        Ok(())
    }
}

/// One cycle's torque range for one joint.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeRow {
    pub trial: String,
    pub cycle: usize,
    /// Joint name without the `tau.` prefix.
    pub joint: String,
    pub push_onset_s: f64,
    pub end_s: f64,
    /// N·m; NaN when a sample in the cycle is NaN.
    pub tau_min_nm: f64,
    pub tau_max_nm: f64,
}

/// A cycle window: (index, push onset s, end s).
pub type CycleWindow = (usize, f64, f64);

/// The cycle windows of a cycles table (`index`, `push_onset_s`, `end_s`: a `<trial>.cycles`
/// table of the cycles stage).
pub fn cycle_windows(t: &Table) -> Result<Vec<CycleWindow>, KineticsError> {
    let col = |n: &'static str| t.floats(n).ok_or(KineticsError::NoColumn(n));
    let (i, a, b) = (col("index")?, col("push_onset_s")?, col("end_s")?);
    Ok(i.iter().zip(a).zip(b).map(|((i, a), b)| (i.max(0.0) as usize, a, b)).collect())
}

/// The `tau.<joint>` scalar channels of a series, as (joint, samples).
pub fn torque_channels(ts: &TimeSeries) -> Vec<(String, &[f64])> {
    ts.channels
        .iter()
        .filter_map(|c| match (&c.samples, c.name.strip_prefix("tau.")) {
            (Samples::Scalar(v), Some(j)) => Some((j.to_string(), v.as_slice())),
            _ => None,
        })
        .collect()
}

/// Per cycle and joint torque ranges of one trial: `torques` holds `tau.<joint>` channels (N·m),
/// `windows` the cycles (index, push onset s, end s) on the same clock.
pub fn cycle_envelopes(trial: &str, torques: &TimeSeries, windows: &[CycleWindow]) -> Vec<EnvelopeRow> {
    let joints = torque_channels(torques);
    let mut out = Vec::new();
    for &(i, t0, t1) in windows {
        for (j, x) in &joints {
            let (lo, hi) = crate::signal::window::range_over(x, torques.rate_hz, torques.start_s, t0, t1);
            out.push(EnvelopeRow {
                trial: trial.to_string(),
                cycle: i,
                joint: j.clone(),
                push_onset_s: t0,
                end_s: t1,
                tau_min_nm: lo,
                tau_max_nm: hi,
            });
        }
    }
    out
}

/// The per-cycle table (`trial, cycle, joint, push_onset_s, end_s, tau_min_nm, tau_max_nm`).
pub fn envelopes_table(title: &str, rows: &[EnvelopeRow]) -> Result<Table, KineticsError> {
    let mut t = Table::new(title);
    t.add_text("trial", rows.iter().map(|r| r.trial.clone()).collect())?;
    t.add_int("cycle", rows.iter().map(|r| r.cycle as i64).collect())?;
    t.add_text("joint", rows.iter().map(|r| r.joint.clone()).collect())?;
    t.add_float("push_onset_s", rows.iter().map(|r| r.push_onset_s).collect())?;
    t.add_float("end_s", rows.iter().map(|r| r.end_s).collect())?;
    t.add_float("tau_min_nm", rows.iter().map(|r| r.tau_min_nm).collect())?;
    t.add_float("tau_max_nm", rows.iter().map(|r| r.tau_max_nm).collect())?;
    Ok(t)
}

/// (cycles with a finite range, (mean, SD) of the minima, (mean, SD) of the maxima), N·m.
type JointStats = (usize, (f64, f64), (f64, f64));

/// Per joint (in first-seen order): `joint, n_cycles` (cycles with a finite range),
/// `mean_tau_min_nm, sd_tau_min_nm, mean_tau_max_nm, sd_tau_max_nm`.
pub fn summary_table(title: &str, rows: &[EnvelopeRow]) -> Result<Table, KineticsError> {
    let mut joints: Vec<&str> = Vec::new();
    for r in rows {
        if !joints.contains(&r.joint.as_str()) {
            joints.push(&r.joint);
        }
    }
    let stats: Vec<JointStats> = joints
        .iter()
        .map(|j| {
            let mine: Vec<&EnvelopeRow> =
                rows.iter().filter(|r| r.joint == *j && r.tau_min_nm.is_finite() && r.tau_max_nm.is_finite()).collect();
            let lo: Vec<f64> = mine.iter().map(|r| r.tau_min_nm).collect();
            let hi: Vec<f64> = mine.iter().map(|r| r.tau_max_nm).collect();
            (mine.len(), mean_sd(&lo), mean_sd(&hi))
        })
        .collect();
    let mut t = Table::new(title);
    t.add_text("joint", joints.iter().map(|j| j.to_string()).collect())?;
    t.add_int("n_cycles", stats.iter().map(|s| s.0 as i64).collect())?;
    t.add_float("mean_tau_min_nm", stats.iter().map(|s| s.1.0).collect())?;
    t.add_float("sd_tau_min_nm", stats.iter().map(|s| s.1.1).collect())?;
    t.add_float("mean_tau_max_nm", stats.iter().map(|s| s.2.0).collect())?;
    t.add_float("sd_tau_max_nm", stats.iter().map(|s| s.2.1).collect())?;
    Ok(t)
}

/// One joint's torque limits, N·m.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueLimit {
    pub joint: String,
    pub min_nm: f64,
    pub max_nm: f64,
    /// "fixed", "envelopes", or "fixed (no envelopes)": `limits = "envelopes"` for a subject
    /// whose envelopes are empty (no trial with joint torques, e.g. SmartWheel-only recordings).
    pub source: &'static str,
}

/// Torque limits (N·m) for `joints` by the section's `limits`: fixed per joint group, or from
/// `envelope` (a table with `joint, mean_tau_min_nm, sd_tau_min_nm, mean_tau_max_nm,
/// sd_tau_max_nm`: a subject's summary.parquet or the group's table1.parquet), widened by
/// `envelope_sd_factor` SDs (a NaN SD counts as 0). An envelope table without rows (a subject with
/// no joint torques) gives the fixed limits, marked "fixed (no envelopes)". Errors name the joint
/// that has no limit.
pub fn torque_limits(
    cfg: &EnvelopesConfig,
    joints: &[&str],
    envelope: Option<&Table>,
) -> Result<Vec<TorqueLimit>, KineticsError> {
    let fixed = |j: &str, source: &'static str| {
        let f = &cfg.fixed_limits_nm;
        let v = match paper::joint_group(j) {
            Some("shoulder") => f.shoulder,
            Some("elbow") => f.elbow,
            Some("wrist") => f.wrist,
            _ => return Err(KineticsError::NoJointGroup(j.to_string())),
        };
        Ok(TorqueLimit { joint: j.to_string(), min_nm: -v, max_nm: v, source })
    };
    joints
        .iter()
        .map(|&j| match cfg.limits {
            LimitSource::Fixed => fixed(j, "fixed"),
            LimitSource::Envelopes if envelope.is_some_and(|t| t.n_rows() == 0) => fixed(j, "fixed (no envelopes)"),
            LimitSource::Envelopes => {
                let t = envelope.ok_or(KineticsError::NoEnvelope)?;
                let names = t.texts("joint").ok_or(KineticsError::NoColumn("joint"))?;
                let row =
                    names.iter().position(|n| n == j).ok_or_else(|| KineticsError::NotInEnvelope(j.to_string()))?;
                let get = |c: &'static str| -> Result<f64, KineticsError> {
                    t.floats(c).and_then(|v| v.get(row).copied()).ok_or(KineticsError::NoColumn(c))
                };
                let k = cfg.envelope_sd_factor;
                let sd = |v: f64| if v.is_finite() { v } else { 0.0 };
                let (lo, hi) = (
                    get("mean_tau_min_nm")? - k * sd(get("sd_tau_min_nm")?),
                    get("mean_tau_max_nm")? + k * sd(get("sd_tau_max_nm")?),
                );
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(KineticsError::NoFiniteRange(j.to_string()));
                }
                Ok(TorqueLimit { joint: j.to_string(), min_nm: lo, max_nm: hi, source: "envelopes" })
            }
        })
        .collect()
}

/// Group torque ranges from (subject, envelope summary) pairs: per joint the mean ± SD over
/// subjects of the subject's mean cycle minimum and maximum torque (N·m), with the paper's Table 1
/// beside ([`crate::paper::TABLE1`]; its values are shown beside both `_r` and `_l`).
pub fn group_table1(subjects: &[(String, Table)]) -> Result<Table, KineticsError> {
    let mut joints: Vec<String> = Vec::new();
    for (_, t) in subjects {
        for j in t.texts("joint").unwrap_or(&[]) {
            if !joints.contains(j) {
                joints.push(j.clone());
            }
        }
    }
    // Paper order first (each joint right then left), then any others.
    let order = |j: &str| {
        let base = j.strip_suffix("_r").or_else(|| j.strip_suffix("_l")).unwrap_or(j);
        let k = paper::TABLE1.iter().position(|r| r.joint == base).unwrap_or(paper::TABLE1.len());
        (k, j.ends_with("_l"), j.to_string())
    };
    joints.sort_by_key(|j| order(j));
    let value = |t: &Table, j: &str, c: &str| t.cell("joint", j, c);
    let mut cols: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let mut n = Vec::new();
    for j in &joints {
        let lo: Vec<f64> = subjects.iter().map(|(_, t)| value(t, j, "mean_tau_min_nm")).collect();
        let hi: Vec<f64> = subjects.iter().map(|(_, t)| value(t, j, "mean_tau_max_nm")).collect();
        n.push(lo.iter().zip(&hi).filter(|(a, b)| a.is_finite() && b.is_finite()).count() as i64);
        let (a, b) = (mean_sd(&lo), mean_sd(&hi));
        for (k, v) in
            [("mean_tau_min_nm", a.0), ("sd_tau_min_nm", a.1), ("mean_tau_max_nm", b.0), ("sd_tau_max_nm", b.1)]
        {
            cols.entry(k).or_default().push(v);
        }
        let p = paper::table1_row(j);
        for (k, v) in [
            ("paper_mean_tau_min_nm", p.map_or(f64::NAN, |p| p.min_mean_nm)),
            ("paper_sd_tau_min_nm", p.map_or(f64::NAN, |p| p.min_sd_nm)),
            ("paper_mean_tau_max_nm", p.map_or(f64::NAN, |p| p.max_mean_nm)),
            ("paper_sd_tau_max_nm", p.map_or(f64::NAN, |p| p.max_sd_nm)),
        ] {
            cols.entry(k).or_default().push(v);
        }
    }
    let mut t = Table::new("Range of joint torque (N·m): mean ± SD over subjects, beside the paper's Table 1");
    t.add_text("joint", joints.clone())?;
    t.add_text(
        "paper_joint",
        joints.iter().map(|j| paper::table1_row(j).map_or(String::new(), |p| p.paper_joint.to_string())).collect(),
    )?;
    t.add_int("n_subjects", n)?;
    for k in [
        "mean_tau_min_nm",
        "sd_tau_min_nm",
        "mean_tau_max_nm",
        "sd_tau_max_nm",
        "paper_mean_tau_min_nm",
        "paper_sd_tau_min_nm",
        "paper_mean_tau_max_nm",
        "paper_sd_tau_max_nm",
    ] {
        t.add_float(k, cols.remove(k).unwrap_or_default())?;
    }
    Ok(t)
}

/// table1.md: the paper's layout ("min ~ max", mean ± SD) for the paper and for propel.
pub fn table1_markdown(t: &Table, n_subjects: usize) -> String {
    let get = |c: &str| t.floats(c).unwrap_or_default();
    let (j, pj) = (t.texts("joint").unwrap_or(&[]), t.texts("paper_joint").unwrap_or(&[]));
    let (a, b, c, d) = (get("mean_tau_min_nm"), get("sd_tau_min_nm"), get("mean_tau_max_nm"), get("sd_tau_max_nm"));
    let (e, f, g, h) = (
        get("paper_mean_tau_min_nm"),
        get("paper_sd_tau_min_nm"),
        get("paper_mean_tau_max_nm"),
        get("paper_sd_tau_max_nm"),
    );
    let mut s = String::from("### Table 1: range of joint torque [N·m], mean ± SD over subjects\n\n");
    s.push_str(&format!(
        "| Joint (paper) | propel joint | paper: min ~ max | propel ({n_subjects} subjects): min ~ max |\n"
    ));
    s.push_str("|---|---|---:|---:|\n");
    for i in 0..t.n_rows() {
        let at = |v: &[f64]| v.get(i).copied().unwrap_or(f64::NAN);
        s.push_str(&format!(
            "| {} | {} | {} ~ {} | {} ~ {} |\n",
            pj.get(i).map_or("", |x| x.as_str()),
            j.get(i).map_or("", |x| x.as_str()),
            fmt_pm(at(&e), at(&f), 1),
            fmt_pm(at(&g), at(&h), 1),
            fmt_pm(at(&a), at(&b), 1),
            fmt_pm(at(&c), at(&d), 1),
        ));
    }
    s.push_str(
        "\nPer subject: the mean over cycles of each cycle's minimum and maximum torque (push onset to the next \
         push onset); then mean ± SD over subjects.\n\n\
         Mapping (Holzbaur et al. 2005 / SIMM names): Shoulder elevation = shoulder_elv, Elevation angle (plane of \
         elevation) = shoulder_elv_plane, Shoulder rotation = shoulder_rot, Elbow flexion = elbow_flex, \
         Pronation/Supination = pro_sup, Wrist flexion = wrist_flex, Wrist deviation = wrist_dev. The paper gives one \
         range per joint without naming the arm; it is shown beside both sides.\n\n\
         Caveats: the paper does not state its sign conventions, so compare range widths rather than signs (propel: \
         positive = plane forward, elevation, internal rotation, flexion, pronation, wrist flexion, radial deviation; \
         left arm mirrored). Its shoulder elevation and rotation ranges exceed its own ±25 N·m simulation limits \
         and typical shoulder strength; they are reported as printed, not used as targets.\n",
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};

    #[test]
    fn ranges_by_hand() {
        // 10 Hz from 0 s: tau.a = sample index, tau.b = -(index); q.x ignored.
        let mut ts = TimeSeries::new("id", 10.0, 0.0, 30);
        let a: Vec<f64> = (0..30).map(|i| i as f64).collect();
        ts.push(Channel::scalar("tau.a_r", ChannelKind::Moment, "N·m", "N·m", a.clone()));
        ts.push(Channel::scalar("tau.b_r", ChannelKind::Moment, "N·m", "N·m", a.iter().map(|v| -v).collect()));
        ts.push(Channel::scalar("q.x", ChannelKind::Angle, "rad", "rad", a.clone()));
        let mut b = a.clone();
        b[15] = f64::NAN;
        ts.push(Channel::scalar("tau.c_r", ChannelKind::Moment, "N·m", "N·m", b));
        let rows = cycle_envelopes("p", &ts, &[(0, 0.25, 1.05), (1, 1.05, 2.0)]);
        assert_eq!(rows.len(), 6);
        // Samples 3..=10 for the first cycle, 11..=20 for the second.
        assert_eq!((rows[0].tau_min_nm, rows[0].tau_max_nm), (3.0, 10.0));
        assert_eq!((rows[1].tau_min_nm, rows[1].tau_max_nm), (-10.0, -3.0));
        assert_eq!((rows[3].tau_min_nm, rows[3].tau_max_nm), (11.0, 20.0));
        assert!(rows[5].tau_min_nm.is_nan());
        let s = summary_table("s", &rows).unwrap();
        assert_eq!(s.texts("joint").unwrap(), &["a_r", "b_r", "c_r"]);
        assert_eq!(s.floats("mean_tau_min_nm").unwrap()[0], 7.0);
        assert_eq!(s.floats("n_cycles").unwrap(), vec![2.0, 2.0, 1.0]);
        let sd = s.floats("sd_tau_max_nm").unwrap()[0];
        assert!((sd - (50.0f64).sqrt()).abs() < 1e-12); // 10 and 20
    }

    #[test]
    fn fixed_and_envelope_limits() {
        let cfg = EnvelopesConfig::default();
        let l = torque_limits(&cfg, &["shoulder_rot_r", "pro_sup_l", "wrist_dev_r"], None).unwrap();
        assert_eq!((l[0].min_nm, l[0].max_nm, l[1].max_nm, l[2].min_nm), (-25.0, 25.0, 20.0, -10.0));
        assert!(torque_limits(&cfg, &["knee_r"], None).is_err());
        let mut t = Table::new("t");
        t.add_text("joint", vec!["elbow_flex_r".into()]).unwrap();
        for (c, v) in
            [("mean_tau_min_nm", -12.6), ("sd_tau_min_nm", 1.6), ("mean_tau_max_nm", 11.0), ("sd_tau_max_nm", f64::NAN)]
        {
            t.add_float(c, vec![v]).unwrap();
        }
        let cfg = EnvelopesConfig { limits: LimitSource::Envelopes, envelope_sd_factor: 2.0, ..Default::default() };
        let l = torque_limits(&cfg, &["elbow_flex_r"], Some(&t)).unwrap();
        assert!((l[0].min_nm + 15.8).abs() < 1e-12 && l[0].max_nm == 11.0);
        assert!(torque_limits(&cfg, &["wrist_dev_r"], Some(&t)).is_err());
        assert!(torque_limits(&cfg, &["elbow_flex_r"], None).is_err());
        // A subject without torques has an empty summary: the paper's limits, marked as such.
        let empty = summary_table("s", &[]).unwrap();
        let l = torque_limits(&cfg, &["elbow_flex_r", "wrist_dev_l"], Some(&empty)).unwrap();
        assert_eq!((l[0].min_nm, l[0].max_nm, l[1].max_nm), (-20.0, 20.0, 10.0));
        assert!(l.iter().all(|x| x.source == "fixed (no envelopes)"));
        assert!(EnvelopesConfig { envelope_sd_factor: -1.0, ..Default::default() }.validate().is_err());
    }

    fn summary(rows: &[(&str, f64, f64)]) -> Table {
        let mut t = Table::new("s");
        t.add_text("joint", rows.iter().map(|r| r.0.to_string()).collect()).unwrap();
        t.add_float("mean_tau_min_nm", rows.iter().map(|r| r.1).collect()).unwrap();
        t.add_float("mean_tau_max_nm", rows.iter().map(|r| r.2).collect()).unwrap();
        t
    }

    #[test]
    fn table1_means_over_subjects_and_paper_values() {
        let subs = vec![
            (
                "S1".to_string(),
                summary(&[("elbow_flex_r", -10.0, 8.0), ("knee", 1.0, 2.0), ("shoulder_elv_l", -3.0, 4.0)]),
            ),
            ("S2".to_string(), summary(&[("elbow_flex_r", -14.0, 12.0), ("shoulder_elv_l", -5.0, 6.0)])),
        ];
        let t = group_table1(&subs).unwrap();
        assert_eq!(t.texts("joint").unwrap(), &["shoulder_elv_l", "elbow_flex_r", "knee"]);
        assert_eq!(t.texts("paper_joint").unwrap(), &["Shoulder elevation", "Elbow flexion", ""]);
        assert_eq!(t.floats("mean_tau_min_nm").unwrap()[1], -12.0);
        assert!((t.floats("sd_tau_min_nm").unwrap()[1] - 8.0f64.sqrt()).abs() < 1e-12);
        assert_eq!(t.floats("n_subjects").unwrap(), vec![2.0, 2.0, 1.0]);
        assert_eq!(t.floats("paper_mean_tau_min_nm").unwrap()[1], -12.6);
        assert_eq!(t.floats("paper_sd_tau_max_nm").unwrap()[0], 17.0);
        assert!(t.floats("paper_mean_tau_max_nm").unwrap()[2].is_nan());
        let md = table1_markdown(&t, 2);
        assert!(
            md.contains("| Elbow flexion | elbow_flex_r | -12.6 ± 1.6 ~ 11.0 ± 1.8 | -12.0 ± 2.8 ~ 10.0 ± 2.8 |"),
            "{md}"
        );
    }
}
