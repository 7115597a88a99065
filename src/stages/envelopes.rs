//! `envelopes`: per-joint torque ranges over the propulsion cycles (the paper's Table 1), by
//! [`crate::kinetics::envelopes`].
//!
//! Inputs per propulsion trial with joint torques under its measured hand load (a marker file, so
//! `ik` and `id` ran on it, and a force file; with `[id] external_load = "none"` every trial with
//! a marker file): the joint torques derived/<subject>/id/<trial>.parquet (every
//! scalar channel `tau.<joint>`, N·m, on the trial's time base) and the cycles
//! derived/<subject>/cycles/<trial>.cycles.parquet (`index`, `push_onset_s`, `end_s`).
//!
//! Outputs in derived/<subject>/envelopes/: `envelopes.parquet` + `.csv` (one row per trial,
//! cycle and joint: `trial, cycle, joint, push_onset_s, end_s, tau_min_nm, tau_max_nm`) and
//! `summary.parquet` + `.csv` + `.md` (one row per joint: `joint, n_cycles, mean_tau_min_nm,
//! sd_tau_min_nm, mean_tau_max_nm, sd_tau_max_nm`).
//!
//! Propulsion trials without markers (SmartWheel-only, lever-force-only) have no torques, and those
//! without a force file only the torques of free arms (no hand load): they are left out, named with
//! the reason in the summary and in the tables' metadata (`left_out`). A subject with no
//! trial with torques gets empty tables; the optimizer then uses the fixed limits and says so.
//!
//! The torque limits the optimizer reads from these outputs (`[envelopes] limits`) are computed
//! by the optimize stage ([`crate::kinetics::envelopes::torque_limits`]).

use super::outputs::{cycles, envelopes::*, id};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::config::Trial;
use crate::kinetics::envelopes::{cycle_envelopes, cycle_windows, envelopes_table, summary_table};
use crate::kinetics::inverse_dynamics::ExternalLoad;
use crate::tables::Table;
use serde_json::json;

pub struct EnvelopesStage;

/// The subject's propulsion trials split into those whose torques enter the envelopes and the
/// others with the reason.
fn split_trials<'a>(ctx: &StageCtx<'a>) -> (Vec<&'a Trial>, Vec<(&'a Trial, &'static str)>) {
    let free_arms = ctx.cfg.id.external_load == ExternalLoad::NoLoad;
    let mut used = Vec::new();
    let mut left = Vec::new();
    for t in ctx.subject.propulsion_trials() {
        match (t.markers.is_some(), t.forces.is_some() || free_arms) {
            (true, true) => used.push(t),
            (false, _) => left.push((t, "no markers, so no torques")),
            (true, false) => left.push((t, "no force file, so only the torques of unloaded arms")),
        }
    }
    (used, left)
}

impl Stage for EnvelopesStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        2
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[id::STAGE, cycles::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = Vec::new();
        let mut trials = Vec::new();
        for t in split_trials(ctx).0 {
            inputs.push(id::torques(ctx, &t.name));
            inputs.push(cycles::cycles(ctx, &t.name));
            trials.push(t.name.clone());
        }
        // The limits keys do not change the envelopes: only the trials are part of the fingerprint.
        Ok(Plan { inputs, config: json!({"trials": trials}) })
    }
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let sid = &ctx.subject.id;
        let mut rows = Vec::new();
        let (used, left_out) = split_trials(ctx);
        for t in &used {
            let tp = inputs.path(id::torques(ctx, &t.name))?;
            let header = crate::parquet_io::read_header(&tp)?;
            let names: Vec<String> =
                header.channels.iter().filter(|c| c.name.starts_with("tau.")).map(|c| c.name.clone()).collect();
            if names.is_empty() {
                return Err(StageError::content(&tp, "no tau.<joint> channels").in_trial(&t.name));
            }
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            let torques = crate::parquet_io::read_channels(&tp, &refs)?;
            let cp = inputs.path(cycles::cycles(ctx, &t.name))?;
            let windows =
                cycle_windows(&Table::read_parquet(&cp)?).map_err(|e| StageError::content(&cp, e.to_string()))?;
            rows.extend(cycle_envelopes(&t.name, &torques, &windows));
        }
        let left_note = left_out.iter().map(|(t, why)| format!("{} ({why})", t.name)).collect::<Vec<_>>().join(", ");
        let mut env = envelopes_table(&format!("{sid} joint torque range per cycle"), &rows)?;
        let mut sum = summary_table(&format!("{sid} joint torque range (mean ± SD over cycles)"), &rows)?;
        for t in [&mut env, &mut sum] {
            t.meta.insert("subject".into(), sid.clone());
            if !left_out.is_empty() {
                t.meta.insert("left_out".into(), left_note.clone());
            }
        }
        out.write_table(envelopes(ctx), &env)?;
        out.write_bytes(envelopes_csv(ctx), env.to_csv().as_bytes())?;
        out.write_table(summary(ctx), &sum)?;
        out.write_bytes(summary_csv(ctx), sum.to_csv().as_bytes())?;
        out.write_bytes(summary_md(ctx), sum.to_markdown(2).as_bytes())?;
        let n_cycles: std::collections::BTreeSet<(String, usize)> =
            rows.iter().map(|r| (r.trial.clone(), r.cycle)).collect();
        let mut msg = match used.len() {
            0 => "no trial with joint torques: empty envelopes (the optimizer falls back to the fixed limits)"
                .to_string(),
            n => format!("{} joints over {} cycles of {n} trials", sum.n_rows(), n_cycles.len()),
        };
        if !left_out.is_empty() {
            msg.push_str(&format!("; left out: {left_note}"));
        }
        Ok(msg)
    }
}
