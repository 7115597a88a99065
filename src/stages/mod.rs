//! The stage runner. A stage declares its inputs (files), its config section and its
//! code version; their hash is its fingerprint, kept in the subject's manifest with
//! the outputs it wrote. `pipeline run` redoes only stages whose fingerprint or
//! outputs changed (like make/DVC); `pipeline status` explains why a stage is stale.
//!
//! Outputs go through [`Outputs`]: each is written to a temporary file and all are
//! renamed into place only after the stage succeeded; the manifest is saved last.
//! A killed run therefore leaves either the old state (stale, re-run next time) or the
//! new one, never a partial file that looks fresh.

pub mod cycles;
pub mod envelopes;
pub mod group;
pub mod group_report;
pub mod id;
pub mod ik;
pub mod ingest;
pub mod manifest;
pub mod model;
pub mod optimize;
pub mod preprocess;
pub mod report;
pub mod tune;
pub mod validate;

use crate::config::{Config, Subject};
use manifest::{FileRecord, Hasher, Manifest, RunStatus, StageRecord, config_diff, fingerprint};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Everything a stage of one subject needs.
pub struct StageCtx<'a> {
    pub cfg: &'a Config,
    pub subject: &'a Subject,
    /// derived/<subject>
    pub dir: PathBuf,
}

impl StageCtx<'_> {
    /// Path of a stage output: derived/<subject>/<stage>/<file>.
    pub fn out_path(&self, stage: &str, file: &str) -> PathBuf {
        self.dir.join(stage).join(file)
    }
}

/// What a stage reads: files and its config section.
pub struct Plan {
    pub inputs: Vec<PathBuf>,
    pub config: serde_json::Value,
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct StageError(pub String);

impl StageError {
    pub fn new(msg: impl Into<String>) -> Self {
        StageError(msg.into())
    }
}

/// Collects a stage's outputs as temporary files; the runner commits them.
#[derive(Default)]
pub struct Outputs {
    pending: Vec<(PathBuf, PathBuf)>,
}

impl Outputs {
    /// Writes one output through `f`, which gets the temporary path to write to.
    pub fn write(
        &mut self,
        target: PathBuf,
        f: impl FnOnce(&Path) -> Result<(), StageError>,
    ) -> Result<(), StageError> {
        if let Some(d) = target.parent() {
            std::fs::create_dir_all(d).map_err(|e| StageError::new(format!("{}: {e}", d.display())))?;
        }
        let tmp = crate::atomic::temp_path(&target);
        if let Err(e) = f(&tmp) {
            std::fs::remove_file(&tmp).ok();
            return Err(e);
        }
        self.pending.push((tmp, target));
        Ok(())
    }

    /// Registers an output and returns the temporary path to write it to (for stages
    /// that write several outputs in one pass). It is committed or discarded with the rest.
    pub fn reserve(&mut self, target: PathBuf) -> Result<PathBuf, StageError> {
        if let Some(d) = target.parent() {
            std::fs::create_dir_all(d).map_err(|e| StageError::new(format!("{}: {e}", d.display())))?;
        }
        let tmp = crate::atomic::temp_path(&target);
        self.pending.push((tmp.clone(), target));
        Ok(tmp)
    }

    pub fn write_bytes(&mut self, target: PathBuf, bytes: &[u8]) -> Result<(), StageError> {
        self.write(target, |tmp| {
            std::fs::write(tmp, bytes).map_err(|e| StageError::new(format!("{}: {e}", tmp.display())))
        })
    }

    pub fn write_timeseries(&mut self, target: PathBuf, ts: &crate::series::TimeSeries) -> Result<(), StageError> {
        self.write(target, |tmp| {
            crate::parquet_io::write_timeseries(ts, tmp).map_err(|e| StageError::new(e.to_string()))
        })
    }

    fn discard(self) {
        for (tmp, _) in self.pending {
            std::fs::remove_file(tmp).ok();
        }
    }

    fn commit(self) -> std::io::Result<Vec<PathBuf>> {
        let mut done = Vec::new();
        for (tmp, target) in self.pending {
            crate::atomic::commit(&tmp, &target)?;
            done.push(target);
        }
        Ok(done)
    }
}

/// One step of the pipeline.
pub trait Stage: Sync {
    fn name(&self) -> &'static str;
    /// Bump when the stage's code changes its outputs.
    fn version(&self) -> u32;
    /// Stages whose outputs this one reads.
    fn upstream(&self) -> &'static [&'static str];
    /// Declared inputs and config section for this subject.
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError>;
    /// Runs the stage; returns a one-line summary.
    fn run(&self, ctx: &StageCtx, out: &mut Outputs) -> Result<String, StageError>;
    /// Files the stage keeps across killed runs to resume from (e.g. the optimizer's checkpoints).
    /// They are not outputs: the runner removes them once the stage is fresh (skipped or done).
    fn resume_files(&self, _ctx: &StageCtx) -> Vec<PathBuf> {
        Vec::new()
    }
}

/// All stages, in pipeline order.
pub fn all_stages() -> Vec<Box<dyn Stage>> {
    vec![
        Box::new(ingest::Ingest),
        Box::new(preprocess::Preprocess),
        Box::new(model::ModelStage),
        Box::new(ik::IkStage),
        Box::new(id::IdStage),
        Box::new(cycles::CyclesStage),
        Box::new(envelopes::EnvelopesStage),
        Box::new(optimize::OptimizeStage),
        Box::new(validate::ValidateStage),
        Box::new(tune::TuneStage),
        Box::new(report::ReportStage),
    ]
}

pub fn stage_names() -> Vec<&'static str> {
    all_stages().iter().map(|s| s.name()).collect()
}

/// Freshness of one stage of one subject.
#[derive(Debug, Clone, PartialEq)]
pub enum Freshness {
    Fresh,
    Stale(Vec<String>),
    Failed(String),
    NeverRun,
}

impl Freshness {
    pub fn needs_run(&self) -> bool {
        !matches!(self, Freshness::Fresh)
    }
    pub fn describe(&self) -> String {
        match self {
            Freshness::Fresh => "fresh".into(),
            Freshness::Stale(why) => format!("stale: {}", why.join("; ")),
            Freshness::Failed(e) => format!("failed: {e}"),
            Freshness::NeverRun => "never run".into(),
        }
    }
}

fn rel(cfg: &Config, p: &Path) -> String {
    p.strip_prefix(&cfg.root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// Current input records of a plan. Missing inputs are reported by name.
fn input_records(cfg: &Config, plan: &Plan, hasher: &mut Hasher) -> Result<BTreeMap<String, FileRecord>, Vec<String>> {
    let mut out = BTreeMap::new();
    let mut missing = Vec::new();
    for p in &plan.inputs {
        let key = rel(cfg, p);
        match hasher.record(&key, p) {
            Ok(Some(r)) => {
                out.insert(key, r);
            }
            Ok(None) => missing.push(format!("input {key} does not exist")),
            Err(e) => missing.push(format!("input {key}: {e}")),
        }
    }
    if missing.is_empty() { Ok(out) } else { Err(missing) }
}

/// A stage's plan with the records of its inputs as they are now.
type Planned = (Plan, BTreeMap<String, FileRecord>);

/// Compares a stage against its manifest record.
fn evaluate(
    stage: &dyn Stage,
    ctx: &StageCtx,
    record: Option<&StageRecord>,
    hasher: &mut Hasher,
) -> (Freshness, Option<Planned>) {
    let plan = match stage.plan(ctx) {
        Ok(p) => p,
        Err(e) => return (Freshness::Failed(format!("cannot plan: {e}")), None),
    };
    let inputs = match input_records(ctx.cfg, &plan, hasher) {
        Ok(i) => i,
        Err(m) => {
            let f = if record.is_some() { Freshness::Stale(m) } else { Freshness::NeverRun };
            return (f, Some((plan, BTreeMap::new())));
        }
    };
    let Some(rec) = record else { return (Freshness::NeverRun, Some((plan, inputs))) };
    let mut why = Vec::new();
    if rec.version != stage.version() {
        why.push(format!("stage version {} -> {}", rec.version, stage.version()));
    }
    for d in config_diff(&rec.config, &plan.config) {
        why.push(format!("config {d}"));
    }
    for (k, v) in &inputs {
        match rec.inputs.get(k) {
            None => why.push(format!("new input {k}")),
            Some(old) if old.hash != v.hash => why.push(format!("input {k} changed")),
            _ => {}
        }
    }
    for k in rec.inputs.keys() {
        if !inputs.contains_key(k) {
            why.push(format!("input {k} no longer used"));
        }
    }
    if rec.status == RunStatus::Failed {
        let e = rec.error.clone().unwrap_or_default();
        return (if why.is_empty() { Freshness::Failed(e) } else { Freshness::Stale(why) }, Some((plan, inputs)));
    }
    for (k, old) in &rec.outputs {
        match hasher.record(k, &ctx.cfg.root.join(k)) {
            Ok(Some(r)) if r.hash == old.hash => {}
            Ok(Some(_)) => why.push(format!("output {k} was modified")),
            _ => why.push(format!("output {k} is missing")),
        }
    }
    let f = if why.is_empty() { Freshness::Fresh } else { Freshness::Stale(why) };
    (f, Some((plan, inputs)))
}

/// Result of running (or skipping) one stage.
#[derive(Debug, Clone)]
pub struct StageOutcome {
    pub stage: &'static str,
    pub action: Action,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Skipped,
    Ran(String),
    Failed(String),
    BlockedBy(&'static str),
}

/// Options of one `run`.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Only these stages (plus their stale upstream); empty = all.
    pub stages: Vec<String>,
    pub force: bool,
}

/// Stages selected by `only` plus everything upstream of them, in pipeline order.
fn selected(stages: &[Box<dyn Stage>], only: &[String]) -> Vec<bool> {
    if only.is_empty() {
        return vec![true; stages.len()];
    }
    let mut want: std::collections::BTreeSet<String> = only.iter().cloned().collect();
    let mut sel = vec![false; stages.len()];
    for (i, s) in stages.iter().enumerate().rev() {
        if want.contains(s.name()) {
            sel[i] = true;
            want.extend(s.upstream().iter().map(|u| u.to_string()));
        }
    }
    sel
}

/// Runs the stale stages of one subject, in order. A failed stage blocks its downstream.
pub fn run_subject(cfg: &Config, subject: &Subject, opts: &RunOptions, on_stage: &dyn Fn(&str)) -> Vec<StageOutcome> {
    let dir = cfg.derived_dir().join(&subject.id);
    crate::atomic::sweep_temporaries(&dir);
    crate::atomic::sweep_temporaries(&cfg.reports_dir().join(&subject.id));
    let ctx = StageCtx { cfg, subject, dir: dir.clone() };
    let mut manifest = Manifest::load(&dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let stages = all_stages();
    let sel = selected(&stages, &opts.stages);
    let mut outcomes = Vec::new();
    let mut broken: Vec<&'static str> = Vec::new();
    for (stage, sel) in stages.iter().zip(sel) {
        if !sel {
            continue;
        }
        on_stage(stage.name());
        if let Some(b) = stage.upstream().iter().find(|u| broken.contains(u)) {
            broken.push(stage.name());
            outcomes.push(StageOutcome { stage: stage.name(), action: Action::BlockedBy(b) });
            continue;
        }
        let (fresh, planned) = evaluate(stage.as_ref(), &ctx, manifest.stages.get(stage.name()), &mut hasher);
        if !fresh.needs_run() && !opts.force {
            // A killed forced re-run may have left resume state behind; the stage is fresh.
            for f in stage.resume_files(&ctx) {
                std::fs::remove_file(f).ok();
            }
            outcomes.push(StageOutcome { stage: stage.name(), action: Action::Skipped });
            continue;
        }
        let action = match planned {
            None => Action::Failed(fresh.describe()),
            Some((plan, _)) => execute(stage.as_ref(), &ctx, plan, &mut manifest, &mut hasher),
        };
        if matches!(action, Action::Failed(_)) {
            broken.push(stage.name());
        } else {
            for f in stage.resume_files(&ctx) {
                std::fs::remove_file(f).ok();
            }
        }
        outcomes.push(StageOutcome { stage: stage.name(), action });
    }
    outcomes
}

fn execute(stage: &dyn Stage, ctx: &StageCtx, plan: Plan, manifest: &mut Manifest, hasher: &mut Hasher) -> Action {
    let cfg = ctx.cfg;
    // Hash the inputs as they are before the run; a missing input fails the stage.
    let inputs = match input_records(cfg, &plan, hasher) {
        Ok(i) => i,
        Err(m) => return fail(stage, ctx, &plan, BTreeMap::new(), manifest, m.join("; ")),
    };
    let mut outs = Outputs::default();
    let result = stage.run(ctx, &mut outs);
    match result {
        Err(e) => {
            outs.discard();
            fail(stage, ctx, &plan, inputs, manifest, e.0)
        }
        Ok(summary) => {
            // Outputs of an earlier run that this run did not write are removed, so no
            // stale file remains that looks like part of the fresh result.
            let old: Vec<String> =
                manifest.stages.get(stage.name()).map(|r| r.outputs.keys().cloned().collect()).unwrap_or_default();
            let written = match outs.commit() {
                Ok(w) => w,
                Err(e) => {
                    return fail(stage, ctx, &plan, inputs, manifest, format!("cannot move outputs into place: {e}"));
                }
            };
            let mut outputs = BTreeMap::new();
            for p in &written {
                let key = rel(cfg, p);
                match hasher.record(&key, p) {
                    Ok(Some(r)) => {
                        outputs.insert(key, r);
                    }
                    _ => return fail(stage, ctx, &plan, inputs, manifest, format!("output {key} vanished")),
                }
            }
            for k in old {
                if !outputs.contains_key(&k) {
                    std::fs::remove_file(cfg.root.join(&k)).ok();
                }
            }
            let rec = StageRecord {
                status: RunStatus::Ok,
                version: stage.version(),
                fingerprint: fingerprint(stage.version(), &plan.config, &inputs),
                config: plan.config,
                inputs,
                outputs,
                error: None,
                summary: Some(summary.clone()),
            };
            manifest.stages.insert(stage.name().to_string(), rec);
            if let Err(e) = manifest.save(&ctx.dir) {
                return Action::Failed(format!("cannot save manifest: {e}"));
            }
            Action::Ran(summary)
        }
    }
}

fn fail(
    stage: &dyn Stage,
    ctx: &StageCtx,
    plan: &Plan,
    inputs: BTreeMap<String, FileRecord>,
    manifest: &mut Manifest,
    error: String,
) -> Action {
    // A failed stage keeps no outputs: remove the earlier run's files too, so nothing
    // downstream can read a result that no longer matches the inputs.
    if let Some(old) = manifest.stages.get(stage.name()) {
        for k in old.outputs.keys() {
            std::fs::remove_file(ctx.cfg.root.join(k)).ok();
        }
    }
    let rec = StageRecord {
        status: RunStatus::Failed,
        version: stage.version(),
        fingerprint: fingerprint(stage.version(), &plan.config, &inputs),
        config: plan.config.clone(),
        inputs,
        outputs: BTreeMap::new(),
        error: Some(error.clone()),
        summary: None,
    };
    manifest.stages.insert(stage.name().to_string(), rec);
    manifest.save(&ctx.dir).ok();
    Action::Failed(error)
}

/// Freshness of every stage of one subject, without running anything. A stage whose
/// upstream is not fresh is reported stale for that reason.
pub fn status_subject(cfg: &Config, subject: &Subject) -> Vec<(&'static str, Freshness)> {
    let dir = cfg.derived_dir().join(&subject.id);
    let ctx = StageCtx { cfg, subject, dir: dir.clone() };
    let manifest = Manifest::load(&dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let mut out: Vec<(&'static str, Freshness)> = Vec::new();
    for stage in all_stages() {
        let (mut f, _) = evaluate(stage.as_ref(), &ctx, manifest.stages.get(stage.name()), &mut hasher);
        if f == Freshness::Fresh {
            let up: Vec<String> = stage
                .upstream()
                .iter()
                .filter(|u| out.iter().any(|(n, uf)| n == *u && uf.needs_run()))
                .map(|u| format!("upstream {u} is not fresh"))
                .collect();
            if !up.is_empty() {
                f = Freshness::Stale(up);
            }
        }
        out.push((stage.name(), f));
    }
    out
}
