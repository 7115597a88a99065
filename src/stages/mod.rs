//! The stages: thin steps that resolve paths, read, call a domain function and write. A stage
//! declares its inputs (files) and its config section in [`Stage::plan`], its code version, and
//! writes only through [`Outputs`] to the paths [`outputs`] declares; the [`runner`] fingerprints
//! the plan, keeps the manifest and commits the outputs (see there).
//!
//! Two kinds: [`Stage`]s run once per subject (derived/<subject>/); [`GroupStage`]s run once over
//! all subjects after them (derived/group/, reports/group/). Both are cached, listed by
//! `pipeline status` and committed the same way.
//!
//! A stage reads what it declared: [`Inputs::path`] hands out a path only when the plan listed it
//! (else [`StageError::Undeclared`]), so the fingerprint covers every file the outputs depend on.

pub mod cycles;
pub mod envelopes;
mod error;
pub mod group;
pub mod group_report;
pub mod id;
pub mod ik;
pub mod ingest;
pub mod manifest;
pub mod model;
pub mod optimize;
pub mod outputs;
pub mod preprocess;
pub mod problem;
pub mod report;
pub mod runner;
pub mod simulate;
pub mod tune;
pub mod validate;

pub use error::{StageError, TrialContext};
pub use runner::{Action, Freshness, RunOptions, StageOutcome, run_group, run_subject, status_group, status_subject};

use crate::config::{Config, Subject};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Everything a stage of one subject needs.
pub struct StageCtx<'a> {
    pub cfg: &'a Config,
    pub subject: &'a Subject,
    /// derived/<subject>
    pub dir: PathBuf,
}

impl<'a> StageCtx<'a> {
    pub fn new(cfg: &'a Config, subject: &'a Subject) -> StageCtx<'a> {
        StageCtx { cfg, subject, dir: cfg.derived_dir().join(&subject.id) }
    }
}

/// Everything a group stage needs.
pub struct GroupCtx<'a> {
    pub cfg: &'a Config,
    /// derived/group (the manifest's folder).
    pub dir: PathBuf,
}

impl<'a> GroupCtx<'a> {
    pub fn new(cfg: &'a Config) -> GroupCtx<'a> {
        GroupCtx { cfg, dir: outputs::group::dir(cfg) }
    }

    /// A subject's stage context (to find that subject's outputs).
    pub fn subject(&self, s: &'a Subject) -> StageCtx<'a> {
        StageCtx::new(self.cfg, s)
    }
}

/// What a stage reads: files and its config section.
pub struct Plan {
    pub inputs: Vec<PathBuf>,
    pub config: serde_json::Value,
}

/// The declared inputs of the running stage.
pub struct Inputs {
    declared: BTreeSet<PathBuf>,
}

impl Inputs {
    pub fn new(plan: &Plan) -> Inputs {
        Inputs { declared: plan.inputs.iter().cloned().collect() }
    }

    /// `p` when the plan declared it, else [`StageError::Undeclared`].
    pub fn path(&self, p: PathBuf) -> Result<PathBuf, StageError> {
        if self.declared.contains(&p) { Ok(p) } else { Err(StageError::Undeclared(p)) }
    }

    /// `p` when the plan declared it (an input the plan takes only when it exists).
    pub fn optional(&self, p: PathBuf) -> Option<PathBuf> {
        self.declared.contains(&p).then_some(p)
    }
}

/// Whether a group stage can run now.
pub enum Readiness {
    Ready(Plan),
    /// Not yet: some subject's outputs are missing (the reason says which).
    Waiting(String),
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
        let tmp = self.reserve(target)?;
        if let Err(e) = f(&tmp) {
            std::fs::remove_file(&tmp).ok();
            self.pending.pop();
            return Err(e);
        }
        Ok(())
    }

    /// Registers an output and returns the temporary path to write it to (for stages
    /// that write several outputs in one pass). It is committed or discarded with the rest.
    pub fn reserve(&mut self, target: PathBuf) -> Result<PathBuf, StageError> {
        if let Some(d) = target.parent() {
            std::fs::create_dir_all(d).map_err(|e| StageError::io(d, e))?;
        }
        let tmp = crate::atomic::temp_path(&target);
        self.pending.push((tmp.clone(), target));
        Ok(tmp)
    }

    pub fn write_bytes(&mut self, target: PathBuf, bytes: &[u8]) -> Result<(), StageError> {
        self.write(target, |tmp| std::fs::write(tmp, bytes).map_err(|e| StageError::io(tmp, e)))
    }

    /// `value` as pretty-printed JSON.
    pub fn write_json(&mut self, target: PathBuf, value: &serde_json::Value) -> Result<(), StageError> {
        let bytes = serde_json::to_vec_pretty(value).map_err(|e| StageError::encode(&target, e))?;
        self.write_bytes(target, &bytes)
    }

    pub fn write_timeseries(&mut self, target: PathBuf, ts: &crate::series::TimeSeries) -> Result<(), StageError> {
        self.write(target, |tmp| Ok(crate::parquet_io::write_timeseries(ts, tmp)?))
    }

    /// `table` as Parquet at `parquet` (with its metadata).
    pub fn write_table(&mut self, parquet: PathBuf, table: &crate::tables::Table) -> Result<(), StageError> {
        self.write(parquet, |tmp| Ok(table.write_parquet(tmp)?))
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

/// One step of the pipeline, run per subject.
pub trait Stage: Sync {
    fn name(&self) -> &'static str;
    /// Bump when the stage's code changes its outputs.
    fn version(&self) -> u32;
    /// Stages whose outputs this one reads.
    fn upstream(&self) -> &'static [&'static str];
    /// Declared inputs and config section for this subject.
    fn plan(&self, ctx: &StageCtx) -> Result<Plan, StageError>;
    /// Runs the stage, reading only `inputs`; returns a one-line summary.
    fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError>;
    /// Files the stage keeps across killed runs to resume from (e.g. the optimizer's checkpoints).
    /// They are not outputs: the runner removes them once the stage is fresh (skipped or done).
    fn resume_files(&self, _ctx: &StageCtx) -> Vec<PathBuf> {
        Vec::new()
    }
}

/// One step over all subjects, run after them.
pub trait GroupStage: Sync {
    fn name(&self) -> &'static str;
    fn version(&self) -> u32;
    /// Subject stages (and earlier group stages) whose outputs it reads. It runs in a
    /// `pipeline run` whose selection includes all of them.
    fn upstream(&self) -> &'static [&'static str];
    /// Declared inputs and config, or why it cannot run yet.
    fn plan(&self, ctx: &GroupCtx) -> Result<Readiness, StageError>;
    fn run(&self, ctx: &GroupCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError>;
}

/// All subject stages, in pipeline order.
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

/// All group stages, in order.
pub fn group_stages() -> Vec<Box<dyn GroupStage>> {
    vec![Box::new(group::GroupTables), Box::new(group_report::GroupReport)]
}

/// Names of every stage: the subject stages, then the group stages.
pub fn stage_names() -> Vec<&'static str> {
    all_stages().iter().map(|s| s.name()).chain(group_stages().iter().map(|s| s.name())).collect()
}
