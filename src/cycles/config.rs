//! The `[cycles]` section of pipeline.toml: one table per rule. Each table is the rule's own
//! parameter struct ([`LeverRule`], [`CycleRule`], [`KinematicRule`]) flattened in, plus the keys
//! only the trial-level detection needs (which signal, offsets, marker names). Unknown keys are
//! errors: serde's `deny_unknown_fields` does not work with `flatten`, so the tables collect
//! leftover keys and [`CyclesConfig::validate`] rejects them by name.

use super::{CycleRule, KinematicRule, LeverRule};
use crate::settings::{SettingError, check_range};
use crate::types::Side;
use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The `[cycles]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CyclesConfig {
    /// Lever rule (`[cycles.lever]`, [`crate::cycles::lever`]).
    pub lever: LeverRule,
    /// SmartWheel handrim rule (`[cycles.handrim]`).
    pub handrim: HandrimConfig,
    /// Marker-only handrim rule (`[cycles.kinematic]`).
    pub kinematic: KinematicConfig,
    /// Points per time-normalised cycle curve, 0 % and 100 % included (default 101, at most 1001).
    pub curve_points: usize,
}

impl Default for CyclesConfig {
    fn default() -> Self {
        CyclesConfig {
            lever: LeverRule::default(),
            handrim: HandrimConfig::default(),
            kinematic: KinematicConfig::default(),
            curve_points: 101,
        }
    }
}

/// The signal a SmartWheel trial's cycles are detected on.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum HandrimSignal {
    /// `|F|` of the hub force, N.
    TotalForce,
    /// Propulsive moment `Mz · sign`, N·m.
    Mz,
}

/// `[cycles.handrim]`: the detection rule ([`CycleRule`]: thresholds in the unit of `signal`, N
/// for `total_force`, N·m for `mz`; durations in s) and the SmartWheel keys. The rule's defaults
/// are the Kinetics Toolkit tutorial's for |F| ([`CycleRule::KTK_TUTORIAL`]); for `mz` the fei-nta
/// notes use 2 / 1 N·m, min push 0.1 s, peak >= 5 N·m.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct HandrimConfig {
    /// `total_force` (default) or `mz`.
    pub signal: HandrimSignal,
    /// Handrim radius converting the propulsive moment to a tangential force, m (default 0.265).
    pub handrim_radius_m: f64,
    /// Sign making a right wheel's Mz positive when pushing forward (default -1).
    pub mz_sign_right: f64,
    /// Sign making a left wheel's Mz positive when pushing forward (default +1).
    pub mz_sign_left: f64,
    /// `push_threshold`, `recovery_threshold`, `min_push_s`, `min_recovery_s`, `max_push_s`,
    /// `max_recovery_s`, `min_push_peak`, `max_push_peak`.
    #[serde(flatten)]
    pub rule: CycleRule,
    /// Keys of the table that are none of the above (rejected by `validate`).
    #[serde(flatten, skip_serializing)]
    pub unknown: BTreeMap<String, IgnoredAny>,
}

impl Default for HandrimConfig {
    fn default() -> Self {
        HandrimConfig {
            signal: HandrimSignal::TotalForce,
            handrim_radius_m: 0.265,
            mz_sign_right: -1.0,
            mz_sign_left: 1.0,
            rule: CycleRule::KTK_TUTORIAL,
            unknown: BTreeMap::new(),
        }
    }
}

impl HandrimConfig {
    /// The sign making the propulsive moment of the wheel on `side` positive.
    pub fn mz_sign(&self, side: Side) -> f64 {
        match side {
            Side::Right => self.mz_sign_right,
            Side::Left => self.mz_sign_left,
        }
    }
}

/// `[cycles.kinematic]`: marker names and the contact rule of [`crate::cycles::kinematic`]
/// ([`KinematicRule`]: lengths m, speeds rad/s, times s, cutoff Hz); defaults from the fei-nta
/// notes.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct KinematicConfig {
    /// Hand marker (3rd metacarpal head) of the right side (default "R3M").
    pub hand_marker_right: String,
    /// Hand marker of the left side (default "L3M").
    pub hand_marker_left: String,
    /// Wheel-axle marker of the right side (default "RW").
    pub axle_marker_right: String,
    /// Wheel-axle marker of the left side (default "LW").
    pub axle_marker_left: String,
    /// `min_radius_m`, `max_radius_m`, `wheel_radius_m`, `speed_tolerance_rad_s`, `cutoff_hz`,
    /// `max_gap_s`, `min_contact_s`.
    #[serde(flatten)]
    pub rule: KinematicRule,
    /// Keys of the table that are none of the above (rejected by `validate`).
    #[serde(flatten, skip_serializing)]
    pub unknown: BTreeMap<String, IgnoredAny>,
}

impl Default for KinematicConfig {
    fn default() -> Self {
        KinematicConfig {
            hand_marker_right: "R3M".into(),
            hand_marker_left: "L3M".into(),
            axle_marker_right: "RW".into(),
            axle_marker_left: "LW".into(),
            rule: KinematicRule::default(),
            unknown: BTreeMap::new(),
        }
    }
}

impl KinematicConfig {
    /// (hand marker, axle marker) of `side`.
    pub fn markers(&self, side: Side) -> (&str, &str) {
        match side {
            Side::Right => (&self.hand_marker_right, &self.axle_marker_right),
            Side::Left => (&self.hand_marker_left, &self.axle_marker_left),
        }
    }
}

fn check(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), SettingError> {
    check_range(&format!("cycles.{key}"), v, lo, hi, "")
}

fn no_unknown(table: &str, unknown: &BTreeMap<String, IgnoredAny>) -> Result<(), SettingError> {
    match unknown.keys().next() {
        Some(k) if k == "remove_offsets" || k == "offset_margin_s" => Err(SettingError::new(
            format!("cycles.{table}.{k}"),
            "moved: SmartWheel offsets are removed in preprocess (`[preprocess] wheel_offsets`, `wheel_offsets_mz_range_nm`)",
        )),
        Some(k) => Err(SettingError::new(format!("cycles.{table}.{k}"), "unknown key")),
        None => Ok(()),
    }
}

impl CyclesConfig {
    /// Checks the section; the error names the key (`cycles.<table>.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let l = &self.lever;
        check("lever.min_velocity_rad_s", l.min_velocity_rad_s, 1e-9, 100.0)?;
        check("lever.min_force_n", l.min_force_n, -1e4, 1e4)?;
        check("lever.min_push_s", l.min_push_s, 0.0, 60.0)?;
        check("lever.min_recovery_s", l.min_recovery_s, 0.0, 60.0)?;
        let h = &self.handrim;
        no_unknown("handrim", &h.unknown)?;
        let r = &h.rule;
        check("handrim.push_threshold", r.push_threshold, -1e6, 1e6)?;
        check("handrim.recovery_threshold", r.recovery_threshold, -1e6, r.push_threshold)?;
        check("handrim.min_push_s", r.min_push_s, 0.0, 60.0)?;
        check("handrim.min_recovery_s", r.min_recovery_s, 0.0, 60.0)?;
        for (k, v) in [
            ("handrim.max_push_s", r.max_push_s),
            ("handrim.max_recovery_s", r.max_recovery_s),
            ("handrim.min_push_peak", r.min_push_peak),
            ("handrim.max_push_peak", r.max_push_peak),
        ] {
            if let Some(v) = v {
                check(k, v, -1e6, 1e6)?;
            }
        }
        check("handrim.handrim_radius_m", h.handrim_radius_m, 0.05, 1.0)?;
        for (k, v) in [("handrim.mz_sign_right", h.mz_sign_right), ("handrim.mz_sign_left", h.mz_sign_left)] {
            if v != 1.0 && v != -1.0 {
                return Err(SettingError::new(format!("cycles.{k}"), format!("{v} must be 1 or -1")));
            }
        }
        let k = &self.kinematic;
        no_unknown("kinematic", &k.unknown)?;
        for (key, name) in [
            ("hand_marker_right", &k.hand_marker_right),
            ("hand_marker_left", &k.hand_marker_left),
            ("axle_marker_right", &k.axle_marker_right),
            ("axle_marker_left", &k.axle_marker_left),
        ] {
            if name.is_empty() {
                return Err(SettingError::new(format!("cycles.kinematic.{key}"), "must not be empty"));
            }
        }
        let kr = &k.rule;
        check("kinematic.min_radius_m", kr.min_radius_m, 0.0, 2.0)?;
        check("kinematic.max_radius_m", kr.max_radius_m, kr.min_radius_m, 2.0)?;
        check("kinematic.wheel_radius_m", kr.wheel_radius_m, 0.05, 1.0)?;
        check("kinematic.speed_tolerance_rad_s", kr.speed_tolerance_rad_s, 0.0, 1e3)?;
        check("kinematic.cutoff_hz", kr.cutoff_hz, 0.0, 1e4)?;
        check("kinematic.max_gap_s", kr.max_gap_s, 0.0, 60.0)?;
        check("kinematic.min_contact_s", kr.min_contact_s, 0.0, 60.0)?;
        if !(2..=1001).contains(&self.curve_points) {
            return Err(SettingError::new(
                "cycles.curve_points",
                format!("{} must be within 2..1001", self.curve_points),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_validation_names_keys() {
        assert!(CyclesConfig::default().validate().is_ok());
        let mut c = CyclesConfig::default();
        c.lever.min_velocity_rad_s = 0.0;
        assert!(c.validate().unwrap_err().to_string().contains("cycles.lever.min_velocity_rad_s"));
        let mut c = CyclesConfig::default();
        c.handrim.rule.recovery_threshold = 20.0;
        assert!(c.validate().unwrap_err().to_string().contains("cycles.handrim.recovery_threshold"));
        let mut c = CyclesConfig::default();
        c.handrim.mz_sign_left = 0.5;
        assert!(c.validate().unwrap_err().to_string().contains("mz_sign_left"));
        let c: CyclesConfig = toml::from_str("curve_points = 51\n[lever]\nmin_force_n = 20.0\n").unwrap();
        assert_eq!((c.curve_points, c.lever.min_force_n, c.lever.min_push_s), (51, 20.0, 0.1));
        assert!(toml::from_str::<CyclesConfig>("[lever]\nmin_forc_n = 1.0\n").is_err());
    }

    /// The flattened rule keys read like the table's own; the rest of the rule keeps its
    /// defaults; unknown keys are caught by `validate`; the JSON (the stage fingerprint) is flat.
    #[test]
    fn flattened_rule_tables() {
        let c: CyclesConfig = toml::from_str(
            "[handrim]\nsignal = \"mz\"\npush_threshold = 2\nrecovery_threshold = 1\nmin_push_peak = 5.0\n[kinematic]\nmin_radius_m = 0.2\nhand_marker_right = \"RH\"\n",
        )
        .unwrap();
        assert_eq!(c.handrim.signal, HandrimSignal::Mz);
        assert_eq!(c.handrim.rule.push_threshold, 2.0);
        assert_eq!(c.handrim.rule.min_push_peak, Some(5.0));
        assert_eq!(c.handrim.rule.recovery_threshold, 1.0);
        assert_eq!(c.handrim.rule.min_push_s, CycleRule::KTK_TUTORIAL.min_push_s);
        assert_eq!(c.kinematic.rule.min_radius_m, 0.2);
        assert_eq!(c.kinematic.rule.max_radius_m, KinematicRule::default().max_radius_m);
        assert_eq!(c.kinematic.markers(Side::Right), ("RH", "RW"));
        assert!(c.validate().is_ok());
        let bad: CyclesConfig = toml::from_str("[handrim]\npush_treshold = 2.0\n").unwrap();
        let e = bad.validate().unwrap_err();
        assert_eq!(e.key, "cycles.handrim.push_treshold");
        let bad: CyclesConfig = toml::from_str("[handrim]\nremove_offsets = true\n").unwrap();
        assert!(bad.validate().unwrap_err().message.contains("[preprocess] wheel_offsets"));
        let bad: CyclesConfig = toml::from_str("[kinematic]\nmin_radius = 0.2\n").unwrap();
        assert_eq!(bad.validate().unwrap_err().key, "cycles.kinematic.min_radius");
        let j = serde_json::to_value(&c).unwrap();
        assert_eq!(j["handrim"]["push_threshold"], 2.0);
        assert_eq!(j["kinematic"]["min_radius_m"], 0.2);
        assert!(j["handrim"].get("unknown").is_none() && j["handrim"].get("rule").is_none());
        // Round trip through TOML.
        let back: CyclesConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }
}
