//! Group-level tables across subjects, built after every subject ran: [`run_group`].
//!
//! Inputs: each subject's derived/<subject>/cycles/stats.parquet (its `all` row) and
//! derived/<subject>/envelopes/summary.parquet. Outputs in derived/group/:
//!
//! * `cycle_stats.{parquet,csv,md}`: per cycle metric (the metric name carries the unit, e.g.
//!   `cycle_time_s`) the mean ± SD over the subjects' means, `n_subjects`, the paper's value where
//!   it gives one (cycle ≈ 0.9 s, push 47.4 %, recovery 52.5 %) and one column per subject.
//! * `table1.{parquet,csv,md}`: per joint the mean ± SD over subjects of the subject's mean cycle
//!   minimum and maximum torque (N·m), beside the paper's Table 1 (Sasaki et al.; "Range of joint
//!   torque", mean ± SD over its five subjects). Written only when every subject has envelopes.
//! * `validation.{parquet,csv,md}`: per validation metric (simulated vs measured motion) the
//!   mean ± SD over subjects of the measured and simulated values and of their difference
//!   ([`super::validate::group_validation_table`]). Written only when every subject has
//!   derived/<subject>/validate/validation.parquet.
//!
//! The paper's joint names map to propel's (Holzbaur et al. 2005 / SIMM naming, which the paper's
//! SIMM model uses): Shoulder elevation → `shoulder_elv`, Elevation angle (the plane of
//! elevation, SIMM's `elv_angle`) → `shoulder_elv_plane`, Shoulder rotation → `shoulder_rot`,
//! Elbow flexion → `elbow_flex`, Pronation/Supination → `pro_sup`, Wrist flexion → `wrist_flex`,
//! Wrist deviation → `wrist_dev`. The paper gives one range per joint without saying which arm
//! (its force sensor was on the right lever); its values are shown beside both `_r` and `_l`.
//! Caveats (also written into table1.md): the paper does not state its sign conventions, so
//! compare range widths rather than signs (propel's positive directions are in
//! [`crate::anthro::arm_urdf`]; the left arm is the mirror image, the same sign meaning); and its
//! shoulder elevation and rotation ranges (−143…83, −66…78 N·m) far exceed its own ±25 N·m
//! simulation limit, so they are reported, not used as targets.
//!
//! Cached like a stage: derived/group/manifest.json holds a [`StageRecord`] `group` with the
//! inputs' hashes; a run with unchanged inputs and intact outputs does nothing (unless forced).
//! Outputs are written by temporary file + rename, the manifest last.

use super::StageError;
use super::manifest::{Hasher, Manifest, RunStatus, StageRecord, fingerprint};
use crate::config::Config;
use crate::cycles::stats::{METRICS, SUMMARISED};
use crate::tables::{Table, mean_sd};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Bump when the group tables change.
pub const GROUP_VERSION: u32 = 1;
/// Record name in derived/group/manifest.json.
pub const GROUP_RECORD: &str = "group";

/// One row of the paper's Table 1: (paper joint, propel joint base name, min mean, min SD,
/// max mean, max SD), N·m.
pub type PaperRow = (&'static str, &'static str, f64, f64, f64, f64);

/// The paper's Table 1 (see [`PaperRow`]).
pub const PAPER_TABLE1: [PaperRow; 7] = [
    ("Shoulder elevation", "shoulder_elv", -143.0, 27.0, 83.0, 17.0),
    ("Elevation angle", "shoulder_elv_plane", -6.9, 0.6, 12.1, 3.0),
    ("Shoulder rotation", "shoulder_rot", -66.0, 24.0, 78.0, 21.0),
    ("Elbow flexion", "elbow_flex", -12.6, 1.6, 11.0, 1.8),
    ("Pronation/Supination", "pro_sup", -3.6, 1.3, 5.1, 2.0),
    ("Wrist flexion", "wrist_flex", -2.7, 1.2, 3.9, 0.8),
    ("Wrist deviation", "wrist_dev", -2.5, 0.6, 3.5, 0.9),
];

/// The paper's cycle figures: mean driving cycle (s), push and recovery shares (%).
pub const PAPER_CYCLE: [(&str, f64); 3] = [("cycle_time_s", 0.9), ("push_percent", 47.4), ("recovery_percent", 52.5)];

/// derived/group.
pub fn group_dir(cfg: &Config) -> PathBuf {
    cfg.derived_dir().join("group")
}

fn err(e: impl std::fmt::Display) -> StageError {
    StageError::new(e.to_string())
}

fn rel(cfg: &Config, p: &Path) -> String {
    p.strip_prefix(&cfg.root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// Value of column `c` in the row whose text column `key` equals `k` (NaN when either is missing).
pub(super) fn cell(t: &Table, key: &str, k: &str, c: &str) -> f64 {
    let row = t.texts(key).and_then(|v| v.iter().position(|x| x == k));
    row.and_then(|r| t.floats(c).and_then(|v| v.get(r).copied())).unwrap_or(f64::NAN)
}

/// The paper's Table 1 row of a propel joint (`_r`/`_l` suffix optional).
pub fn paper_row(joint: &str) -> Option<&'static PaperRow> {
    let base = joint.strip_suffix("_r").or_else(|| joint.strip_suffix("_l")).unwrap_or(joint);
    PAPER_TABLE1.iter().find(|r| r.1 == base)
}

/// Group cycle statistics from (subject, stats table) pairs (each a subject's stats.parquet).
pub fn cycle_stats_table(subjects: &[(String, Table)]) -> Result<Table, StageError> {
    let mut per_subject: Vec<Vec<f64>> = Vec::new();
    for (sid, t) in subjects {
        let row = t
            .texts("trial")
            .and_then(|v| v.iter().position(|x| x == "all"))
            .ok_or_else(|| StageError::new(format!("{sid}: cycle statistics have no `all` row")))?;
        per_subject.push(
            METRICS
                .iter()
                .take(SUMMARISED)
                .map(|m| t.floats(&format!("mean_{m}")).and_then(|v| v.get(row).copied()).unwrap_or(f64::NAN))
                .collect(),
        );
    }
    let metrics: Vec<&str> = METRICS.iter().take(SUMMARISED).copied().collect();
    let ms: Vec<(usize, (f64, f64))> = (0..metrics.len())
        .map(|k| {
            let v: Vec<f64> = per_subject.iter().map(|s| s[k]).collect();
            (v.iter().filter(|x| x.is_finite()).count(), mean_sd(&v))
        })
        .collect();
    let mut t = Table::new("Cycle statistics: mean ± SD over subjects' means (units in the metric names)");
    t.add_text("metric", metrics.iter().map(|m| m.to_string()).collect()).map_err(err)?;
    t.add_int("n_subjects", ms.iter().map(|m| m.0 as i64).collect()).map_err(err)?;
    t.add_float("mean", ms.iter().map(|m| m.1.0).collect()).map_err(err)?;
    t.add_float("sd", ms.iter().map(|m| m.1.1).collect()).map_err(err)?;
    t.add_float(
        "paper",
        metrics.iter().map(|m| PAPER_CYCLE.iter().find(|p| p.0 == *m).map_or(f64::NAN, |p| p.1)).collect(),
    )
    .map_err(err)?;
    for ((sid, _), vals) in subjects.iter().zip(&per_subject) {
        t.add_float(sid, vals.clone()).map_err(err)?;
    }
    Ok(t)
}

/// Group torque ranges from (subject, envelope summary) pairs, with the paper's Table 1 beside.
pub fn table1(subjects: &[(String, Table)]) -> Result<Table, StageError> {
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
        let k = PAPER_TABLE1.iter().position(|r| r.1 == base).unwrap_or(PAPER_TABLE1.len());
        (k, j.ends_with("_l"), j.to_string())
    };
    joints.sort_by_key(|j| order(j));
    let value = |t: &Table, j: &str, c: &str| cell(t, "joint", j, c);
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
        let p = paper_row(j);
        for (k, v) in [
            ("paper_mean_tau_min_nm", p.map_or(f64::NAN, |p| p.2)),
            ("paper_sd_tau_min_nm", p.map_or(f64::NAN, |p| p.3)),
            ("paper_mean_tau_max_nm", p.map_or(f64::NAN, |p| p.4)),
            ("paper_sd_tau_max_nm", p.map_or(f64::NAN, |p| p.5)),
        ] {
            cols.entry(k).or_default().push(v);
        }
    }
    let mut t = Table::new("Range of joint torque (N·m): mean ± SD over subjects, beside the paper's Table 1");
    t.add_text("joint", joints.clone()).map_err(err)?;
    t.add_text("paper_joint", joints.iter().map(|j| paper_row(j).map_or(String::new(), |p| p.0.to_string())).collect())
        .map_err(err)?;
    t.add_int("n_subjects", n).map_err(err)?;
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
        t.add_float(k, cols.remove(k).unwrap_or_default()).map_err(err)?;
    }
    Ok(t)
}

/// `m ± s` with `d` decimals (`m` alone without a finite SD, `–` without a finite mean).
pub(super) fn pm(m: f64, s: f64, d: usize) -> String {
    match (m.is_finite(), s.is_finite()) {
        (true, true) => format!("{m:.d$} ± {s:.d$}"),
        (true, false) => format!("{m:.d$}"),
        _ => "–".into(),
    }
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
            pm(at(&e), at(&f), 1),
            pm(at(&g), at(&h), 1),
            pm(at(&a), at(&b), 1),
            pm(at(&c), at(&d), 1),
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

/// A group-level step cached like a stage, in derived/group/manifest.json under `record`: the
/// `sources`' hashes, `version` and `config` make its fingerprint; with the same fingerprint and
/// every recorded output intact (and `force` false) nothing runs and "<record>: fresh" is
/// returned. Otherwise `run` writes the outputs (each by temporary file + rename) and returns
/// them with a summary; the record is saved last.
pub(super) fn cached_step(
    cfg: &Config,
    record: &str,
    version: u32,
    config: serde_json::Value,
    sources: &[PathBuf],
    force: bool,
    run: impl FnOnce() -> Result<(Vec<PathBuf>, String), StageError>,
) -> Result<String, StageError> {
    let dir = group_dir(cfg);
    crate::atomic::sweep_temporaries(&dir);
    let mut manifest = Manifest::load(&dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let mut inputs = BTreeMap::new();
    for p in sources {
        let key = rel(cfg, p);
        let r = hasher.record(&key, p).map_err(|e| err(format!("{key}: {e}")))?;
        let r = r.ok_or_else(|| err(format!("{key} vanished")))?;
        inputs.insert(key, r);
    }
    let fp = fingerprint(version, &config, &inputs);
    if !force
        && let Some(rec) = manifest.stages.get(record)
        && rec.status == RunStatus::Ok
        && rec.fingerprint == fp
        && !rec.outputs.is_empty()
        && rec
            .outputs
            .iter()
            .all(|(k, old)| matches!(hasher.record(k, &cfg.root.join(k)), Ok(Some(r)) if r.hash == old.hash))
    {
        return Ok(format!("{record}: fresh"));
    }
    let (written, summary) = run()?;
    let mut outs = BTreeMap::new();
    for p in &written {
        let key = rel(cfg, p);
        if let Some(r) = hasher.record(&key, p).map_err(|e| err(format!("{key}: {e}")))? {
            outs.insert(key, r);
        }
    }
    manifest.stages.insert(
        record.into(),
        StageRecord {
            status: RunStatus::Ok,
            version,
            fingerprint: fp,
            config,
            inputs,
            outputs: outs,
            error: None,
            summary: Some(summary.clone()),
        },
    );
    manifest.save(&dir).map_err(|e| err(format!("{}: cannot save manifest: {e}", dir.display())))?;
    Ok(summary)
}

/// Builds derived/group/ once every subject has cycle statistics (and, for table1, envelopes).
/// Returns None (nothing written) while some subject lacks derived/<s>/cycles/stats.parquet,
/// else a one-line summary ("group: fresh" when nothing changed and `force` is false). Units: see
/// the module docs (s, %, N, N·m, in the metric/column names).
pub fn run_group(cfg: &Config, force: bool) -> Result<Option<String>, StageError> {
    if cfg.subjects.is_empty() {
        return Ok(None);
    }
    let derived = cfg.derived_dir();
    let stats: Vec<(String, PathBuf)> =
        cfg.subjects.iter().map(|s| (s.id.clone(), derived.join(&s.id).join("cycles").join("stats.parquet"))).collect();
    if stats.iter().any(|(_, p)| !p.exists()) {
        return Ok(None);
    }
    let env: Vec<(String, PathBuf)> = cfg
        .subjects
        .iter()
        .map(|s| (s.id.clone(), derived.join(&s.id).join("envelopes").join("summary.parquet")))
        .collect();
    let with_table1 = env.iter().all(|(_, p)| p.exists());
    let val: Vec<(String, PathBuf)> = cfg
        .subjects
        .iter()
        .map(|s| (s.id.clone(), derived.join(&s.id).join(super::validate::NAME).join("validation.parquet")))
        .collect();
    let with_validation = val.iter().all(|(_, p)| p.exists());
    let dir = group_dir(cfg);
    let mut sources: Vec<PathBuf> = stats.iter().map(|(_, p)| p.clone()).collect();
    if with_table1 {
        sources.extend(env.iter().map(|(_, p)| p.clone()));
    }
    if with_validation {
        sources.extend(val.iter().map(|(_, p)| p.clone()));
    }
    let ids: Vec<&str> = cfg.subjects.iter().map(|s| s.id.as_str()).collect();
    let mut config = json!({"subjects": ids, "table1": with_table1});
    // Only when present, so the fingerprint of a group without validation tables is unchanged.
    if with_validation {
        config["validation"] = json!(true);
    }
    cached_step(cfg, GROUP_RECORD, GROUP_VERSION, config, &sources, force, || {
        build_group(&dir, &ids, &stats, with_table1.then_some(&env[..]), with_validation.then_some(&val[..]))
    })
    .map(Some)
}

/// Writes the group tables (see the module docs); returns the files written and a summary.
fn build_group(
    dir: &Path,
    ids: &[&str],
    stats: &[(String, PathBuf)],
    env: Option<&[(String, PathBuf)]>,
    val: Option<&[(String, PathBuf)]>,
) -> Result<(Vec<PathBuf>, String), StageError> {
    let read = |list: &[(String, PathBuf)]| -> Result<Vec<(String, Table)>, StageError> {
        list.iter().map(|(s, p)| Table::read_parquet(p).map(|t| (s.clone(), t)).map_err(err)).collect()
    };
    let cs = cycle_stats_table(&read(stats)?)?;
    let mut written = cs.write_all(&dir.join("cycle_stats"), Some(3)).map_err(err)?;
    let mut summary = String::new();
    let mean_of = |m: &str| {
        cs.texts("metric")
            .and_then(|v| v.iter().position(|x| x == m))
            .and_then(|i| Some((cs.floats("mean")?.get(i).copied()?, cs.floats("sd")?.get(i).copied()?)))
            .unwrap_or((f64::NAN, f64::NAN))
    };
    let (ct, pp) = (mean_of("cycle_time_s"), mean_of("push_percent"));
    summary.push_str(&format!(
        "group of {}: cycle {:.3} ± {:.3} s, push {:.1} ± {:.1} %",
        ids.len(),
        ct.0,
        ct.1,
        pp.0,
        pp.1
    ));
    if let Some(env) = env {
        let t1 = table1(&read(env)?)?;
        written.extend(t1.write_all(&dir.join("table1"), None).map_err(err)?);
        let md = dir.join("table1.md");
        crate::atomic::write_bytes(&md, table1_markdown(&t1, ids.len()).as_bytes())
            .map_err(|e| err(format!("{}: {e}", md.display())))?;
        written.push(md);
        summary.push_str(&format!("; table1 with {} joints", t1.n_rows()));
    } else {
        summary.push_str("; table1 not written (some subjects have no envelopes)");
        for e in ["parquet", "csv", "md"] {
            std::fs::remove_file(dir.join(format!("table1.{e}"))).ok();
        }
    }
    if let Some(val) = val {
        let vt = super::validate::group_validation_table(&read(val)?)?;
        written.extend(vt.write_all(&dir.join("validation"), None).map_err(err)?);
        let md = dir.join("validation.md");
        crate::atomic::write_bytes(&md, super::validate::group_validation_markdown(&vt, ids.len()).as_bytes())
            .map_err(|e| err(format!("{}: {e}", md.display())))?;
        written.push(md);
        summary.push_str(&format!("; validation with {} metrics", vt.n_rows()));
    } else {
        // No stale group validation table beside fresh subject results.
        for e in ["parquet", "csv", "md"] {
            std::fs::remove_file(dir.join(format!("validation.{e}"))).ok();
        }
    }
    Ok((written, summary))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let t = table1(&subs).unwrap();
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

    #[test]
    fn cycle_stats_over_subject_means() {
        let mk = |ct: f64| {
            let mut t = Table::new("s");
            t.add_text("trial", vec!["p".into(), "all".into()]).unwrap();
            t.add_float("mean_cycle_time_s", vec![99.0, ct]).unwrap();
            t
        };
        let t = cycle_stats_table(&[("A".into(), mk(0.8)), ("B".into(), mk(1.0))]).unwrap();
        assert_eq!(t.texts("metric").unwrap()[0], "cycle_time_s");
        assert!((t.floats("mean").unwrap()[0] - 0.9).abs() < 1e-12);
        assert_eq!(t.floats("paper").unwrap()[0], 0.9);
        assert_eq!(t.floats("A").unwrap()[0], 0.8);
        assert_eq!(t.floats("n_subjects").unwrap()[1], 0.0); // push_time_s absent
    }
}
