//! The published values of the paper propel reproduces (Sasaki et al., *Simulation Model of a
//! Lever-Propelled Wheelchair*; ../shared/seed), in one place: its Table 1 (range of joint
//! torque, mean ± SD over five subjects), its measured cycle (0.9 s, push 47.4 %, recovery
//! 52.5 %), its simulation's joint-torque limits (±25 / ±20 / ±10 N·m) and its simulated lever
//! motion (Fig. 5: −5°…55°, a cycle of about 0.6 s). Values are as printed, in SI units (N·m, s,
//! %, degrees where the paper states degrees).
//!
//! The paper's joint names map to propel's (Holzbaur et al. 2005 / SIMM naming, which the paper's
//! SIMM model uses): Shoulder elevation → `shoulder_elv`, Elevation angle (the plane of
//! elevation, SIMM's `elv_angle`) → `shoulder_elv_plane`, Shoulder rotation → `shoulder_rot`,
//! Elbow flexion → `elbow_flex`, Pronation/Supination → `pro_sup`, Wrist flexion → `wrist_flex`,
//! Wrist deviation → `wrist_dev`. The paper gives one range per joint without saying which arm
//! (its force sensor was on the right lever).

/// One row of the paper's Table 1, N·m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table1Row {
    /// The joint as the paper names it.
    pub paper_joint: &'static str,
    /// propel's joint base name (without `_r` / `_l`).
    pub joint: &'static str,
    pub min_mean_nm: f64,
    pub min_sd_nm: f64,
    pub max_mean_nm: f64,
    pub max_sd_nm: f64,
}

const fn row(paper_joint: &'static str, joint: &'static str, lo: f64, lo_sd: f64, hi: f64, hi_sd: f64) -> Table1Row {
    Table1Row { paper_joint, joint, min_mean_nm: lo, min_sd_nm: lo_sd, max_mean_nm: hi, max_sd_nm: hi_sd }
}

/// The paper's Table 1: "Range of joint torque", mean ± SD over its five subjects, N·m.
pub const TABLE1: [Table1Row; 7] = [
    row("Shoulder elevation", "shoulder_elv", -143.0, 27.0, 83.0, 17.0),
    row("Elevation angle", "shoulder_elv_plane", -6.9, 0.6, 12.1, 3.0),
    row("Shoulder rotation", "shoulder_rot", -66.0, 24.0, 78.0, 21.0),
    row("Elbow flexion", "elbow_flex", -12.6, 1.6, 11.0, 1.8),
    row("Pronation/Supination", "pro_sup", -3.6, 1.3, 5.1, 2.0),
    row("Wrist flexion", "wrist_flex", -2.7, 1.2, 3.9, 0.8),
    row("Wrist deviation", "wrist_dev", -2.5, 0.6, 3.5, 0.9),
];

/// The paper's Table 1 row of a propel joint (`_r` / `_l` suffix optional).
pub fn table1_row(joint: &str) -> Option<&'static Table1Row> {
    let base = joint.strip_suffix("_r").or_else(|| joint.strip_suffix("_l")).unwrap_or(joint);
    TABLE1.iter().find(|r| r.joint == base)
}

/// The paper's measured cycle: mean driving cycle (s), push and recovery shares (%), keyed by
/// propel's cycle-statistics metric names.
pub const CYCLE: [(&str, f64); 3] = [("cycle_time_s", 0.9), ("push_percent", 47.4), ("recovery_percent", 52.5)];

/// The paper's value of a cycle-statistics metric, when it gives one.
pub fn cycle_value(metric: &str) -> Option<f64> {
    CYCLE.iter().find(|p| p.0 == metric).map(|p| p.1)
}

/// The joint group of a joint name (with or without `_r` / `_l`), as the paper's torque limits
/// group them: "shoulder", "elbow" (elbow flexion and forearm pronation/supination) or "wrist".
pub fn joint_group(joint: &str) -> Option<&'static str> {
    let base = joint.strip_suffix("_r").or_else(|| joint.strip_suffix("_l")).unwrap_or(joint);
    match base {
        "shoulder_elv_plane" | "shoulder_elv" | "shoulder_rot" => Some("shoulder"),
        "elbow_flex" | "pro_sup" => Some("elbow"),
        "wrist_flex" | "wrist_dev" => Some("wrist"),
        _ => None,
    }
}

/// The simulation's symmetric joint-torque limits, N·m: shoulder, elbow (and forearm), wrist.
pub const TORQUE_LIMIT_SHOULDER_NM: f64 = 25.0;
pub const TORQUE_LIMIT_ELBOW_NM: f64 = 20.0;
pub const TORQUE_LIMIT_WRIST_NM: f64 = 10.0;

/// The simulated lever motion of the paper's Fig. 5: range in degrees and cycle time in s.
pub const SIM_LEVER_RANGE_DEG: [f64; 2] = [-5.0, 55.0];
pub const SIM_CYCLE_TIME_S: f64 = 0.6;

/// The paper's lever angle of propel's: degrees, **positive = handle tilted backward** (towards
/// the user), from propel's θ in rad, positive = handle forward (src/sim/plant.rs). The paper
/// does not state its sign; it is read from its text and the geometry (docs/lever-sign.md):
/// its Fig. 5 motion, −5°…55°, is "distorted when the lever is tilted backward at more than
/// 40°", so the large angles are backward; and in the paper's seating (upper arm vertical,
/// elbow at 90° holding the upright lever) a handle 55° forward of a 0.375 m lever is beyond the
/// reach of a 1.71 m subject's arm with the trunk fixed, while 55° backward is a comfortable arc.
pub fn paper_lever_deg(theta_rad: f64) -> f64 {
    -theta_rad.to_degrees()
}

/// propel's lever angle (rad, positive = handle forward) of the paper's (degrees, positive =
/// backward): the inverse of [`paper_lever_deg`].
pub fn propel_lever_rad(paper_deg: f64) -> f64 {
    -paper_deg.to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookups_by_propel_names() {
        assert_eq!(table1_row("elbow_flex_l").map(|r| r.paper_joint), Some("Elbow flexion"));
        assert_eq!(table1_row("shoulder_elv").map(|r| r.min_mean_nm), Some(-143.0));
        assert!(table1_row("knee_r").is_none());
        assert_eq!(cycle_value("push_percent"), Some(47.4));
        assert_eq!(joint_group("pro_sup_r"), Some("elbow"));
        assert_eq!(joint_group("knee"), None);
        // Every Table 1 joint has a limit group.
        assert!(TABLE1.iter().all(|r| joint_group(r.joint).is_some()));
    }
}
