//! `group`: tables over all subjects, run after every subject (a [`GroupStage`]).
//!
//! Inputs: each subject's derived/<subject>/cycles/stats.parquet (its `all` row), and when every
//! subject has them, derived/<subject>/envelopes/summary.parquet and
//! derived/<subject>/validate/validation.parquet. It waits (does not run) while some subject has
//! no cycle statistics. Outputs in derived/group/:
//!
//! * `cycle_stats.{parquet,csv,md}`: [`crate::cycles::stats::group_cycle_stats`] (per cycle metric
//!   the mean ± SD over the subjects' means, beside the paper's values);
//! * `table1.{parquet,csv,md}`: [`crate::kinetics::envelopes::group_table1`] (per joint the mean ±
//!   SD over subjects of the mean cycle minimum and maximum torque, beside the paper's Table 1).
//!   Written only when every subject has envelopes;
//! * `validation.{parquet,csv,md}`: [`crate::validation::group_validation_table`]. Written only
//!   when every subject has a validation table.
//!
//! Caveats (also in table1.md): the paper does not state its sign conventions, so compare range
//! widths rather than signs (propel's positive directions are in [`crate::anthro::arm_urdf`]; the
//! left arm is the mirror image, the same sign meaning); and its shoulder elevation and rotation
//! ranges (−143…83, −66…78 N·m) far exceed its own ±25 N·m simulation limit, so they are
//! reported, not used as targets.

use super::outputs::group::{
    STAGE, cycle_stats, cycle_stats_csv, cycle_stats_md, table1, table1_csv, table1_md, validation, validation_csv,
    validation_md,
};
use super::outputs::{cycles, envelopes, validate};
use super::{GroupCtx, GroupStage, Inputs, Outputs, Plan, Readiness, StageError};
use crate::cycles::stats::group_cycle_stats;
use crate::kinetics::envelopes::{group_table1, table1_markdown};
use crate::tables::Table;
use crate::validation::{group_validation_markdown, group_validation_table};
use serde_json::json;
use std::path::PathBuf;

pub struct GroupTables;

/// Bump when the group tables change.
const VERSION: u32 = 1;

/// (subject, path) of one per-subject output of every subject.
fn per_subject(ctx: &GroupCtx, f: fn(&super::StageCtx) -> PathBuf) -> Vec<(String, PathBuf)> {
    ctx.cfg.subjects.iter().map(|s| (s.id.clone(), f(&ctx.subject(s)))).collect()
}

/// The subjects' inputs: cycle statistics, and the envelope summaries and validation tables when
/// every subject has them.
struct Sources {
    stats: Vec<(String, PathBuf)>,
    envelopes: Option<Vec<(String, PathBuf)>>,
    validation: Option<Vec<(String, PathBuf)>>,
}

fn sources(ctx: &GroupCtx) -> Sources {
    let all = |v: Vec<(String, PathBuf)>| v.iter().all(|(_, p)| p.exists()).then_some(v);
    Sources {
        stats: per_subject(ctx, cycles::stats),
        envelopes: all(per_subject(ctx, envelopes::summary)),
        validation: all(per_subject(ctx, validate::table)),
    }
}

fn read(inputs: &Inputs, list: &[(String, PathBuf)]) -> Result<Vec<(String, Table)>, StageError> {
    list.iter().map(|(s, p)| Ok((s.clone(), Table::read_parquet(&inputs.path(p.clone())?)?))).collect()
}

impl GroupStage for GroupTables {
    fn name(&self) -> &'static str {
        STAGE
    }
    fn version(&self) -> u32 {
        VERSION
    }
    fn upstream(&self) -> &'static [&'static str] {
        &[envelopes::STAGE]
    }
    fn plan(&self, ctx: &GroupCtx) -> Result<Readiness, StageError> {
        let src = sources(ctx);
        if let Some((s, _)) = src.stats.iter().find(|(_, p)| !p.exists()) {
            return Ok(Readiness::Waiting(format!("subject {s} has no cycle statistics yet")));
        }
        let mut inputs: Vec<PathBuf> = src.stats.iter().map(|(_, p)| p.clone()).collect();
        inputs.extend(src.envelopes.iter().flatten().map(|(_, p)| p.clone()));
        inputs.extend(src.validation.iter().flatten().map(|(_, p)| p.clone()));
        let ids: Vec<&str> = ctx.cfg.subjects.iter().map(|s| s.id.as_str()).collect();
        let mut config = json!({"subjects": ids, "table1": src.envelopes.is_some()});
        // Only when present, so the fingerprint of a group without validation tables is unchanged.
        if src.validation.is_some() {
            config["validation"] = json!(true);
        }
        Ok(Readiness::Ready(Plan { inputs, config }))
    }
    fn run(&self, ctx: &GroupCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        let src = sources(ctx);
        let n = ctx.cfg.subjects.len();
        let cs = group_cycle_stats(&read(inputs, &src.stats)?)?;
        out.write_table(cycle_stats(ctx), &cs)?;
        out.write_bytes(cycle_stats_csv(ctx), cs.to_csv().as_bytes())?;
        out.write_bytes(cycle_stats_md(ctx), cs.to_markdown(3).as_bytes())?;
        let (ct, pp) = (
            (cs.cell("metric", "cycle_time_s", "mean"), cs.cell("metric", "cycle_time_s", "sd")),
            (cs.cell("metric", "push_percent", "mean"), cs.cell("metric", "push_percent", "sd")),
        );
        let mut summary = format!("group of {n}: cycle {:.3} ± {:.3} s, push {:.1} ± {:.1} %", ct.0, ct.1, pp.0, pp.1);
        match &src.envelopes {
            Some(env) => {
                let t1 = group_table1(&read(inputs, env)?)?;
                out.write_table(table1(ctx), &t1)?;
                out.write_bytes(table1_csv(ctx), t1.to_csv().as_bytes())?;
                out.write_bytes(table1_md(ctx), table1_markdown(&t1, n).as_bytes())?;
                summary.push_str(&format!("; table1 with {} joints", t1.n_rows()));
            }
            None => summary.push_str("; table1 not written (some subjects have no envelopes)"),
        }
        if let Some(val) = &src.validation {
            let vt = group_validation_table(&read(inputs, val)?)?;
            out.write_table(validation(ctx), &vt)?;
            out.write_bytes(validation_csv(ctx), vt.to_csv().as_bytes())?;
            out.write_bytes(validation_md(ctx), group_validation_markdown(&vt, n).as_bytes())?;
            summary.push_str(&format!("; validation with {} metrics", vt.n_rows()));
        }
        Ok(summary)
    }
}
