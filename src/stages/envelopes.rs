//! `envelopes`: per-joint torque ranges over the propulsion cycles (the paper's Table 1), by
//! [`crate::kinetics::envelopes`].
//!
//! Inputs per propulsion trial with joint torques (a marker file, so `ik` and `id` ran on it): the joint torques derived/<subject>/id/<trial>.parquet (every
//! scalar channel `tau.<joint>`, N·m, on the trial's time base) and the cycles
//! derived/<subject>/cycles/<trial>.cycles.parquet (`index`, `push_onset_s`, `end_s`).
//!
//! Outputs in derived/<subject>/envelopes/: `envelopes.parquet` + `.csv` (one row per trial,
//! cycle and joint: `trial, cycle, joint, push_onset_s, end_s, tau_min_nm, tau_max_nm`) and
//! `summary.parquet` + `.csv` + `.md` (one row per joint: `joint, n_cycles, mean_tau_min_nm,
//! sd_tau_min_nm, mean_tau_max_nm, sd_tau_max_nm`).
//!
//! Propulsion trials without markers (SmartWheel-only, lever-force-only) have no torques: they are
//! left out, named in the summary and in the tables' metadata (`left_out`). A subject with no
//! trial with torques gets empty tables; the optimizer then uses the fixed limits and says so.
//!
//! The torque limits the optimizer reads from these outputs (`[envelopes] limits`) are computed
//! by the optimize stage ([`crate::kinetics::envelopes::torque_limits`]).

use super::outputs::{cycles, envelopes::*, id};
use super::{Inputs, Outputs, Plan, Stage, StageCtx, StageError};
use crate::kinetics::envelopes::{cycle_envelopes, cycle_windows, envelopes_table, summary_table};
use crate::tables::Table;
use serde_json::json;

pub struct EnvelopesStage;

impl Stage for EnvelopesStage {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        1
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[id::STAGE, cycles::STAGE]
    }
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError> {
        let mut inputs = Vec::new();
        let mut trials = Vec::new();
        for t in ctx.subject.marker_trials() {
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
        let left_out: Vec<&str> =
            ctx.subject.propulsion_trials().filter(|t| t.markers.is_none()).map(|t| t.name.as_str()).collect();
        for t in ctx.subject.marker_trials() {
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
        let left_note = if left_out.is_empty() {
            String::new()
        } else {
            format!("{} (no markers, so no torques)", left_out.join(", "))
        };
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
        let mut msg = match ctx.subject.marker_trials().count() {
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
