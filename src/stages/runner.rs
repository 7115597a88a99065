//! The stage runner. A stage's fingerprint is blake3(version, config JSON, input content hashes),
//! kept with the hashes of the outputs it wrote in the manifest of its folder
//! (`derived/<subject>/manifest.json`, or `derived/group/manifest.json` for the group stages).
//! `pipeline run` redoes only stages whose fingerprint or outputs changed (like make/DVC);
//! `pipeline status` explains why a stage is stale.
//!
//! Outputs go through [`Outputs`]: each is written to a temporary file and all are renamed into
//! place only after the stage succeeded; the manifest is saved last. A killed run therefore
//! leaves either the old state (stale, re-run next time) or the new one, never a partial file
//! that looks fresh. A failed stage removes its old outputs, so nothing downstream reads a result
//! that no longer matches its inputs.
//!
//! Stage timing for benchmarks (`pipeline bench run`): when the environment variable
//! [`STAGE_TIMES_ENV`] (`PROPEL_STAGE_TIMES`) names a file, every stage that is executed (not
//! skipped as fresh) appends one line `<subject or "group">\t<stage>\t<seconds>\n` to it: the wall
//! time of evaluating and running the stage, committing its outputs and saving the manifest,
//! less the stages nested in it on the same thread. (A rayon worker waiting inside a stage's
//! parallel loop steals queued work, which can be another subject's whole run: without the
//! subtraction, that subject's stages would be counted twice, once in the stage it ran inside.)
//! The file is opened in append mode and each line is one `write_all`, so subjects running in
//! parallel do not interleave within a line. Nothing else changes: the durations are never written
//! to manifests or outputs.

use super::manifest::{FileRecord, Hasher, Manifest, RunStatus, StageRecord, config_diff, fingerprint};
use super::{
    GroupCtx, GroupStage, Inputs, Outputs, Plan, Readiness, Stage, StageCtx, StageError, all_stages, group_stages,
};
use crate::config::{Config, Subject};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The environment variable naming the stage-times file (see the module docs).
pub use crate::settings::STAGE_TIMES_ENV;

thread_local! {
    /// Per active [`StageTimer`] of this thread (innermost last): the inclusive seconds of the
    /// stages that ran nested in it.
    static NESTED: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Wall time of one stage on this thread, less the stages nested in it (see the module docs).
struct StageTimer {
    started: Instant,
}

impl StageTimer {
    fn start() -> StageTimer {
        NESTED.with(|n| n.borrow_mut().push(0.0));
        StageTimer { started: Instant::now() }
    }

    /// Seconds since the start, without the stages nested in this one so far.
    fn self_seconds(&self) -> f64 {
        let nested = NESTED.with(|n| n.borrow().last().copied().unwrap_or(0.0));
        (self.started.elapsed().as_secs_f64() - nested).max(0.0)
    }
}

impl Drop for StageTimer {
    /// Ends the stage: its inclusive time counts as nested in the enclosing stage, if any.
    fn drop(&mut self) {
        let inclusive = self.started.elapsed().as_secs_f64();
        NESTED.with(|n| {
            let mut n = n.borrow_mut();
            n.pop();
            if let Some(outer) = n.last_mut() {
                *outer += inclusive;
            }
        });
    }
}

/// Appends `scope\tstage\tseconds` to the [`STAGE_TIMES_ENV`] file, when set.
fn record_stage_time(scope: &str, stage: &str, seconds: f64) {
    use std::io::Write;
    let Some(path) = std::env::var_os(STAGE_TIMES_ENV) else { return };
    let line = format!("{scope}\t{stage}\t{seconds:.6}\n");
    let written = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| f.write_all(line.as_bytes()));
    if let Err(e) = written {
        eprintln!("error: {STAGE_TIMES_ENV}={}: {e}", Path::new(&path).display());
    }
}

/// Freshness of one stage.
#[derive(Debug, Clone, PartialEq)]
pub enum Freshness {
    Fresh,
    Stale(Vec<String>),
    Failed(String),
    NeverRun,
    /// A group stage whose subject outputs are not all there yet.
    Waiting(String),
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
            Freshness::Waiting(why) => format!("waiting: {why}"),
        }
    }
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
    /// A group stage that cannot run yet (why).
    Waiting(String),
}

/// Options of one `run`.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Only these stages (plus their upstream); empty = all.
    pub stages: Vec<String>,
    pub force: bool,
}

/// One stage bound to its scope (a subject or the group): what evaluation and execution need.
trait Step {
    fn name(&self) -> &'static str;
    /// The subject id, or "group".
    fn scope(&self) -> &str;
    fn version(&self) -> u32;
    fn plan(&self) -> Result<Readiness, StageError>;
    fn run(&self, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError>;
    fn resume_files(&self) -> Vec<PathBuf>;
    /// Where the manifest lives.
    fn dir(&self) -> &Path;
}

struct SubjectStep<'a> {
    stage: &'a dyn Stage,
    ctx: &'a StageCtx<'a>,
}

impl Step for SubjectStep<'_> {
    fn name(&self) -> &'static str {
        self.stage.name()
    }
    fn scope(&self) -> &str {
        &self.ctx.subject.id
    }
    fn version(&self) -> u32 {
        self.stage.version()
    }
    fn plan(&self) -> Result<Readiness, StageError> {
        self.stage.plan(self.ctx).map(Readiness::Ready)
    }
    fn run(&self, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        self.stage.run(self.ctx, inputs, out)
    }
    fn resume_files(&self) -> Vec<PathBuf> {
        self.stage.resume_files(self.ctx)
    }
    fn dir(&self) -> &Path {
        &self.ctx.dir
    }
}

struct GroupStep<'a> {
    stage: &'a dyn GroupStage,
    ctx: &'a GroupCtx<'a>,
}

impl Step for GroupStep<'_> {
    fn name(&self) -> &'static str {
        self.stage.name()
    }
    fn scope(&self) -> &str {
        "group"
    }
    fn version(&self) -> u32 {
        self.stage.version()
    }
    fn plan(&self) -> Result<Readiness, StageError> {
        self.stage.plan(self.ctx)
    }
    fn run(&self, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
        self.stage.run(self.ctx, inputs, out)
    }
    fn resume_files(&self) -> Vec<PathBuf> {
        Vec::new()
    }
    fn dir(&self) -> &Path {
        &self.ctx.dir
    }
}

fn rel(cfg: &Config, p: &Path) -> String {
    p.strip_prefix(&cfg.root).unwrap_or(p).to_string_lossy().replace('\\', "/")
}

/// An input of a plan that cannot be hashed now.
#[derive(Debug, thiserror::Error)]
enum InputProblem {
    #[error("input {0} does not exist")]
    Missing(String),
    #[error("input {key}: {source}")]
    Unreadable { key: String, source: std::io::Error },
}

/// Current input records of a plan; every input that is missing or unreadable is reported.
fn input_records(
    cfg: &Config,
    plan: &Plan,
    hasher: &mut Hasher,
) -> Result<BTreeMap<String, FileRecord>, Vec<InputProblem>> {
    let mut out = BTreeMap::new();
    let mut problems = Vec::new();
    for p in &plan.inputs {
        let key = rel(cfg, p);
        match hasher.record(&key, p) {
            Ok(Some(r)) => {
                out.insert(key, r);
            }
            Ok(None) => problems.push(InputProblem::Missing(key)),
            Err(source) => problems.push(InputProblem::Unreadable { key, source }),
        }
    }
    if problems.is_empty() { Ok(out) } else { Err(problems) }
}

/// The problems as lines.
fn lines(problems: &[InputProblem]) -> Vec<String> {
    problems.iter().map(ToString::to_string).collect()
}

/// A stage's plan with the records of its inputs as they are now.
type Planned = (Plan, BTreeMap<String, FileRecord>);

/// Compares a stage against its manifest record.
fn evaluate(
    step: &dyn Step,
    cfg: &Config,
    record: Option<&StageRecord>,
    hasher: &mut Hasher,
) -> (Freshness, Option<Planned>) {
    let plan = match step.plan() {
        Ok(Readiness::Ready(p)) => p,
        Ok(Readiness::Waiting(why)) => return (Freshness::Waiting(why), None),
        Err(e) => return (Freshness::Failed(format!("cannot plan: {e}")), None),
    };
    let inputs = match input_records(cfg, &plan, hasher) {
        Ok(i) => i,
        Err(m) => {
            let f = if record.is_some() { Freshness::Stale(lines(&m)) } else { Freshness::NeverRun };
            return (f, Some((plan, BTreeMap::new())));
        }
    };
    let Some(rec) = record else { return (Freshness::NeverRun, Some((plan, inputs))) };
    let mut why = Vec::new();
    if rec.version != step.version() {
        why.push(format!("stage version {} -> {}", rec.version, step.version()));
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
        match hasher.record(k, &cfg.root.join(k)) {
            Ok(Some(r)) if r.hash == old.hash => {}
            Ok(Some(_)) => why.push(format!("output {k} was modified")),
            _ => why.push(format!("output {k} is missing")),
        }
    }
    let f = if why.is_empty() { Freshness::Fresh } else { Freshness::Stale(why) };
    (f, Some((plan, inputs)))
}

/// Evaluates and, when stale (or forced), runs one stage; the manifest is updated.
fn run_step(step: &dyn Step, cfg: &Config, force: bool, manifest: &mut Manifest, hasher: &mut Hasher) -> Action {
    let timer = StageTimer::start();
    let (fresh, planned) = evaluate(step, cfg, manifest.stages.get(step.name()), hasher);
    if let Freshness::Waiting(why) = fresh {
        return Action::Waiting(why);
    }
    if !fresh.needs_run() && !force {
        // A killed forced re-run may have left resume state behind; the stage is fresh.
        for f in step.resume_files() {
            std::fs::remove_file(f).ok();
        }
        return Action::Skipped;
    }
    let action = match planned {
        None => Action::Failed(fresh.describe()),
        Some((plan, _)) => {
            let action = execute(step, cfg, plan, manifest, hasher);
            record_stage_time(step.scope(), step.name(), timer.self_seconds());
            action
        }
    };
    if !matches!(action, Action::Failed(_)) {
        for f in step.resume_files() {
            std::fs::remove_file(f).ok();
        }
    }
    action
}

fn execute(step: &dyn Step, cfg: &Config, plan: Plan, manifest: &mut Manifest, hasher: &mut Hasher) -> Action {
    // Hash the inputs as they are before the run; a missing input fails the stage.
    let inputs = match input_records(cfg, &plan, hasher) {
        Ok(i) => i,
        Err(m) => return fail(step, cfg, &plan, BTreeMap::new(), manifest, lines(&m).join("; ")),
    };
    let mut outs = Outputs::default();
    let result = step.run(&Inputs::new(&plan), &mut outs);
    let summary = match result {
        Err(e) => {
            outs.discard();
            return fail(step, cfg, &plan, inputs, manifest, e.to_string());
        }
        Ok(s) => s,
    };
    // Outputs of an earlier run that this run did not write are removed, so no stale file
    // remains that looks like part of the fresh result.
    let old: Vec<String> =
        manifest.stages.get(step.name()).map(|r| r.outputs.keys().cloned().collect()).unwrap_or_default();
    let written = match outs.commit() {
        Ok(w) => w,
        Err(e) => return fail(step, cfg, &plan, inputs, manifest, format!("cannot move outputs into place: {e}")),
    };
    let mut outputs = BTreeMap::new();
    for p in &written {
        let key = rel(cfg, p);
        match hasher.record(&key, p) {
            Ok(Some(r)) => {
                outputs.insert(key, r);
            }
            _ => return fail(step, cfg, &plan, inputs, manifest, format!("output {key} vanished")),
        }
    }
    for k in old {
        if !outputs.contains_key(&k) {
            std::fs::remove_file(cfg.root.join(&k)).ok();
        }
    }
    let rec = StageRecord {
        status: RunStatus::Ok,
        version: step.version(),
        fingerprint: fingerprint(step.version(), &plan.config, &inputs),
        config: plan.config,
        inputs,
        outputs,
        error: None,
        summary: Some(summary.clone()),
    };
    manifest.stages.insert(step.name().to_string(), rec);
    if let Err(e) = manifest.save(step.dir()) {
        return Action::Failed(format!("cannot save manifest: {e}"));
    }
    Action::Ran(summary)
}

fn fail(
    step: &dyn Step,
    cfg: &Config,
    plan: &Plan,
    inputs: BTreeMap<String, FileRecord>,
    manifest: &mut Manifest,
    error: String,
) -> Action {
    // A failed stage keeps no outputs: remove the earlier run's files too, so nothing
    // downstream can read a result that no longer matches the inputs.
    if let Some(old) = manifest.stages.get(step.name()) {
        for k in old.outputs.keys() {
            std::fs::remove_file(cfg.root.join(k)).ok();
        }
    }
    let rec = StageRecord {
        status: RunStatus::Failed,
        version: step.version(),
        fingerprint: fingerprint(step.version(), &plan.config, &inputs),
        config: plan.config.clone(),
        inputs,
        outputs: BTreeMap::new(),
        error: Some(error.clone()),
        summary: None,
    };
    manifest.stages.insert(step.name().to_string(), rec);
    manifest.save(step.dir()).ok();
    Action::Failed(error)
}

/// The selected stage names: `only` (subject or group stage names) plus everything upstream of
/// them; every stage when `only` is empty.
fn selection(only: &[String]) -> BTreeSet<String> {
    let subject = all_stages();
    let group = group_stages();
    if only.is_empty() {
        return subject.iter().map(|s| s.name()).chain(group.iter().map(|s| s.name())).map(String::from).collect();
    }
    let mut want: BTreeSet<String> = only.iter().cloned().collect();
    for g in group.iter().rev() {
        if want.contains(g.name()) {
            want.extend(g.upstream().iter().map(|u| u.to_string()));
        }
    }
    for s in subject.iter().rev() {
        if want.contains(s.name()) {
            want.extend(s.upstream().iter().map(|u| u.to_string()));
        }
    }
    // A group stage runs with its upstream: a run that includes every stage it reads includes it.
    for g in &group {
        if g.upstream().iter().all(|u| want.contains(*u)) {
            want.insert(g.name().to_string());
        }
    }
    want
}

/// Runs the stale stages of one subject, in order. A failed stage blocks its downstream.
pub fn run_subject(cfg: &Config, subject: &Subject, opts: &RunOptions, on_stage: &dyn Fn(&str)) -> Vec<StageOutcome> {
    let ctx = StageCtx::new(cfg, subject);
    crate::atomic::sweep_temporaries(&ctx.dir);
    crate::atomic::sweep_temporaries(&super::outputs::report::dir(&ctx));
    let mut manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let sel = selection(&opts.stages);
    let mut outcomes = Vec::new();
    let mut broken: Vec<&'static str> = Vec::new();
    for stage in all_stages().iter().filter(|s| sel.contains(s.name())) {
        on_stage(stage.name());
        if let Some(b) = stage.upstream().iter().find(|u| broken.contains(u)) {
            broken.push(stage.name());
            outcomes.push(StageOutcome { stage: stage.name(), action: Action::BlockedBy(b) });
            continue;
        }
        let step = SubjectStep { stage: stage.as_ref(), ctx: &ctx };
        let action = run_step(&step, cfg, opts.force, &mut manifest, &mut hasher);
        if matches!(action, Action::Failed(_)) {
            broken.push(stage.name());
        }
        outcomes.push(StageOutcome { stage: stage.name(), action });
    }
    outcomes
}

/// Runs one subject stage alone (when stale, or always with `force`), updating the subject's
/// manifest: for tests and tools that drive a single stage. Nothing upstream is run.
pub fn run_one(stage: &dyn Stage, ctx: &StageCtx, force: bool) -> Action {
    let mut manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    run_step(&SubjectStep { stage, ctx }, ctx.cfg, force, &mut manifest, &mut hasher)
}

/// Freshness of one subject stage against its manifest record (its upstream not considered).
pub fn freshness(stage: &dyn Stage, ctx: &StageCtx) -> Freshness {
    let manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    evaluate(&SubjectStep { stage, ctx }, ctx.cfg, manifest.stages.get(stage.name()), &mut hasher).0
}

/// Runs the selected group stages after the subjects. `subjects_ok` is false when a subject stage
/// failed in this run: the group stages are then blocked (they would read a partial set).
pub fn run_group(cfg: &Config, opts: &RunOptions, subjects_ok: bool) -> Vec<StageOutcome> {
    if cfg.subjects.is_empty() {
        return Vec::new();
    }
    let ctx = GroupCtx::new(cfg);
    crate::atomic::sweep_temporaries(&ctx.dir);
    let report_dir = super::outputs::group_report::dir(cfg);
    crate::atomic::sweep_temporaries(&report_dir);
    crate::atomic::sweep_temporaries(&report_dir.join("figures"));
    let mut manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let sel = selection(&opts.stages);
    let mut outcomes = Vec::new();
    let mut not_done: Vec<&'static str> = Vec::new();
    for stage in group_stages().iter().filter(|s| sel.contains(s.name())) {
        let action = if !subjects_ok {
            Action::BlockedBy("a subject stage")
        } else if let Some(b) = stage.upstream().iter().find(|u| not_done.contains(u)) {
            Action::BlockedBy(b)
        } else {
            run_step(&GroupStep { stage: stage.as_ref(), ctx: &ctx }, cfg, opts.force, &mut manifest, &mut hasher)
        };
        if matches!(action, Action::Failed(_) | Action::BlockedBy(_) | Action::Waiting(_)) {
            not_done.push(stage.name());
        }
        outcomes.push(StageOutcome { stage: stage.name(), action });
    }
    outcomes
}

/// Freshness of every stage of one subject, without running anything. A stage whose
/// upstream is not fresh is reported stale for that reason.
pub fn status_subject(cfg: &Config, subject: &Subject) -> Vec<(&'static str, Freshness)> {
    let ctx = StageCtx::new(cfg, subject);
    let manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let mut out: Vec<(&'static str, Freshness)> = Vec::new();
    for stage in all_stages() {
        let step = SubjectStep { stage: stage.as_ref(), ctx: &ctx };
        let (f, _) = evaluate(&step, cfg, manifest.stages.get(stage.name()), &mut hasher);
        out.push((stage.name(), upstream_fresh(f, stage.upstream(), &out)));
    }
    out
}

/// Freshness of the group stages. `subjects` are the subjects' statuses: a group stage is stale
/// when a subject stage it reads is not fresh.
pub fn status_group(cfg: &Config, subjects: &[Vec<(&'static str, Freshness)>]) -> Vec<(&'static str, Freshness)> {
    let ctx = GroupCtx::new(cfg);
    let manifest = Manifest::load(&ctx.dir);
    let mut hasher = Hasher::new(manifest.known_records());
    let mut out: Vec<(&'static str, Freshness)> = Vec::new();
    for stage in group_stages() {
        let step = GroupStep { stage: stage.as_ref(), ctx: &ctx };
        let (mut f, _) = evaluate(&step, cfg, manifest.stages.get(stage.name()), &mut hasher);
        if f == Freshness::Fresh {
            let mut why: Vec<String> = Vec::new();
            for u in stage.upstream() {
                if subjects.iter().flatten().any(|(n, sf)| n == u && sf.needs_run()) {
                    why.push(format!("upstream {u} of a subject is not fresh"));
                }
            }
            if !why.is_empty() {
                f = Freshness::Stale(why);
            }
        }
        f = upstream_fresh(f, stage.upstream(), &out);
        out.push((stage.name(), f));
    }
    out
}

/// `f`, or stale when one of `upstream` is listed in `done` as needing a run.
fn upstream_fresh(f: Freshness, upstream: &[&str], done: &[(&'static str, Freshness)]) -> Freshness {
    if f != Freshness::Fresh {
        return f;
    }
    let up: Vec<String> = upstream
        .iter()
        .filter(|u| done.iter().any(|(n, uf)| n == *u && uf.needs_run()))
        .map(|u| format!("upstream {u} is not fresh"))
        .collect();
    if up.is_empty() { Freshness::Fresh } else { Freshness::Stale(up) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stage that declares `declared` and reads `read`.
    struct Reader {
        declared: PathBuf,
        read: PathBuf,
    }

    impl Stage for Reader {
        fn name(&self) -> &'static str {
            "reader"
        }
        fn version(&self) -> u32 {
            1
        }
        fn upstream(&self) -> &'static [&'static str] {
            &[]
        }
        fn plan(&self, _: &StageCtx) -> Result<Plan, StageError> {
            Ok(Plan { inputs: vec![self.declared.clone()], config: serde_json::json!({}) })
        }
        fn run(&self, ctx: &StageCtx, inputs: &Inputs, out: &mut Outputs) -> Result<String, StageError> {
            let p = inputs.path(self.read.clone())?;
            let bytes = std::fs::read(&p).map_err(|e| StageError::io(&p, e))?;
            out.write_bytes(ctx.dir.join("reader/out.bin"), &bytes)?;
            Ok("read".into())
        }
    }

    /// Reading a file the plan did not declare fails the stage (the fingerprint would not cover
    /// it) and leaves no output; reading the declared one succeeds and is then fresh.
    #[test]
    fn a_stage_reads_only_what_it_declared() {
        let dir = std::env::temp_dir().join(format!("propel-runner-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let text =
            "[[subject]]\nid = \"S1\"\nsex = \"male\"\nheight_m = 1.7\nmass_kg = 60.0\nhandle_distance_m = 0.4\n";
        let cfg = Config::from_str_at(text, &dir.join("pipeline.toml"), &dir).unwrap();
        let ctx = StageCtx::new(&cfg, &cfg.subjects[0]);
        let (a, b) = (dir.join("a.txt"), dir.join("b.txt"));
        std::fs::write(&a, "a").unwrap();
        std::fs::write(&b, "b").unwrap();
        let sneaky = Reader { declared: a.clone(), read: b.clone() };
        let Action::Failed(e) = run_one(&sneaky, &ctx, false) else { panic!("undeclared read ran") };
        assert!(e.contains("b.txt") && e.contains("not a declared input"), "{e}");
        assert!(!ctx.dir.join("reader/out.bin").exists());
        let honest = Reader { declared: a.clone(), read: a };
        assert_eq!(run_one(&honest, &ctx, false), Action::Ran("read".into()));
        assert_eq!(freshness(&honest, &ctx), Freshness::Fresh);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A stage timed inside another on the same thread (as when a rayon worker steals another
    /// subject's run) is not counted in the outer one's time.
    #[test]
    fn nested_stage_time_is_not_counted_twice() {
        let outer = StageTimer::start();
        let inner = StageTimer::start();
        std::thread::sleep(std::time::Duration::from_millis(30));
        drop(inner);
        // The inner stage's 30 ms or more are not the outer one's.
        let outer_self = outer.self_seconds();
        assert!(outer_self + 0.03 <= outer.started.elapsed().as_secs_f64(), "{outer_self}");
        drop(outer);
        NESTED.with(|n| assert!(n.borrow().is_empty()));
    }

    /// The group stages join a run that includes everything they read: `group` after
    /// `envelopes`, `group_report` after `report`; naming one selects its upstream.
    #[test]
    fn group_stages_are_selected_with_their_upstream() {
        let sel = |s: &[&str]| selection(&s.iter().map(|x| x.to_string()).collect::<Vec<_>>());
        let all = sel(&[]);
        assert!(all.contains("group") && all.contains("group_report") && all.contains("ingest"));
        let cycles = sel(&["cycles"]);
        assert!(cycles.contains("preprocess") && !cycles.contains("group"));
        let env = sel(&["envelopes"]);
        assert!(env.contains("group") && !env.contains("group_report") && !env.contains("optimize"));
        let report = sel(&["report"]);
        assert!(report.contains("group") && report.contains("group_report") && report.contains("tune"));
        let named = sel(&["group_report"]);
        assert!(named.contains("report") && named.contains("group") && named.contains("ingest"));
    }
}
