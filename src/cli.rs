//! The `pipeline` command line (clap derive). Exit codes: 0 ok, 1 a stage failed,
//! 2 usage or config error.

use crate::config::Config;
use crate::stages::{self, Action, RunOptions};
use clap::{Parser, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::PathBuf;

pub const EXIT_OK: i32 = 0;
pub const EXIT_FAILED: i32 = 1;
pub const EXIT_USAGE: i32 = 2;

#[derive(Parser, Debug)]
#[command(
    name = "pipeline",
    version,
    about = "propel: wheelchair propulsion biomechanics, from recordings to reports",
    long_about = "propel runs staged, cached analyses of wheelchair propulsion recordings.\n\n\
        Every subject in pipeline.toml goes through the stages in order (ingest, preprocess, ...).\n\
        A stage re-runs only when one of its input files, its config section or its code version\n\
        changed; `pipeline status` says which. Outputs go to derived/<subject>/ as Parquet with\n\
        units, frame, rate and provenance in the file metadata."
)]
pub struct Cli {
    /// The project config file; paths in it are relative to its folder.
    #[arg(long, short = 'c', global = true, default_value = "pipeline.toml")]
    pub config: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short = 'q', global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run every stale stage for the chosen subjects (all by default), subjects in parallel.
    Run {
        /// Only this subject (repeatable).
        #[arg(long = "subject", short = 's')]
        subjects: Vec<String>,
        /// Only this stage and the stale stages upstream of it (repeatable).
        #[arg(long = "stage")]
        stages: Vec<String>,
        /// Re-run the selected stages even if fresh.
        #[arg(long)]
        force: bool,
        /// Worker threads (default: all cores).
        #[arg(long, short = 'j')]
        jobs: Option<usize>,
    },
    /// Per subject and stage: fresh, stale (and why), failed, or never run.
    Status {
        #[arg(long = "subject", short = 's')]
        subjects: Vec<String>,
    },
    /// Show what the readers see in a recording (or a derived Parquet file).
    Inspect {
        file: PathBuf,
        /// Source axes: auto (what the file says, else ISB), isb, z_up.
        #[arg(long, default_value = "auto")]
        axes: String,
        /// SmartWheel rate in Hz.
        #[arg(long, default_value_t = 240.0)]
        smartwheel_rate_hz: f64,
    },
    /// Remove derived outputs and reports (all subjects, or the chosen ones).
    Clean {
        #[arg(long = "subject", short = 's')]
        subjects: Vec<String>,
    },
    /// Generate the sample dataset (raw/ and pipeline.toml) into a folder.
    Synth {
        /// Target folder (raw/ and pipeline.toml are written there).
        #[arg(long, default_value = ".")]
        out: PathBuf,
        /// RNG seed (recorded in the files).
        #[arg(long, default_value_t = 20261214)]
        seed: u64,
        /// Number of subjects.
        #[arg(long, default_value_t = 5)]
        subjects: usize,
        /// Propulsion trial length in s.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
    },
    /// Evaluate RNEA, ABA, g(q) and M(q) of a URDF model for rows of states, to check a
    /// model against another library. IN.csv has a header naming q0.. (or joint names),
    /// qd*, and qdd* and/or tau*; an optional `# gravity: gx gy gz` line comes first.
    /// OUT.csv names every column by joint: `rnea.<joint>`, `aba.<joint>`, `gravity.<joint>`,
    /// `m.<row joint>.<col joint>`, joints in the order of IN.csv's q columns.
    Dynamics {
        #[arg(long)]
        urdf: PathBuf,
        #[arg(long)]
        states: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Inverse kinematics of any URDF model on a recording (like OpenSim's IK tool):
    /// LM per frame, warm start, joint limits; writes .mot (degrees) or .csv (rad) and
    /// prints per-marker RMS residuals.
    Ik {
        /// The model (URDF).
        #[arg(long)]
        model: PathBuf,
        /// Marker file (TOML: name, link, offset m, weight); default: the URDF's sidecar.
        #[arg(long)]
        markers: Option<PathBuf>,
        /// Recording: .trc, .c3d or Motive .csv.
        #[arg(long)]
        input: PathBuf,
        /// Output: .mot or .csv.
        #[arg(long)]
        out: PathBuf,
        /// Source axes of the recording: auto (what the file says, else ISB), isb, z_up.
        #[arg(long, default_value = "auto")]
        axes: String,
        /// MODEL=LABEL: the recording's label for a model marker (repeatable).
        #[arg(long = "map")]
        map: Vec<String>,
        /// Fewest markers per arm (chain) for a frame to be solved.
        #[arg(long, default_value_t = 3)]
        min_markers: usize,
        /// IJ,PX,C7,T8: fit in the per-frame ISB thorax frame built from these markers (for a
        /// trunk that moves through the lab; the model's thorax must sit at its origin).
        #[arg(long)]
        thorax: Option<String>,
    },
    /// Simulate one subject's model in the lever chair (plant + Matsuoka controller) and write
    /// the trajectory and metrics to derived/<ID>/simulate/<params stem>.{parquet,summary.json}.
    Simulate {
        #[arg(long)]
        subject: String,
        /// Params TOML: [controller] preset = "hand_tuned" or full parameters, optional [plant]
        /// overrides (see src/sim/job.rs; example: docs/examples/hand_tuned.toml).
        #[arg(long)]
        params: PathBuf,
        /// Simulated seconds (default: the file's, else 5).
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Virtual wheelchair fitting for one subject: runs the tune stage (and whatever it needs)
    /// over the [tune] grid, then prints the settings table and the recommendation.
    Tune {
        #[arg(long)]
        subject: String,
        /// Re-run the tune stage even if fresh.
        #[arg(long)]
        force: bool,
        /// Worker threads (default: all cores).
        #[arg(long, short = 'j')]
        jobs: Option<usize>,
    },
    /// Benchmarks: `ingest` (long-trial scale, memory), `noop` (cached run time), `run` (a full
    /// `pipeline run` of --config's project copied to --dir with empty derived/ and reports/:
    /// wall time, peak RSS, seconds per stage summed over subjects; --repeats runs, the median),
    /// `dynamics` (FK, Jacobians, RNEA, ABA, CRBA on --urdf, anchors' RESULT format) or
    /// `ik` (the anchors' IK workload: --urdf and --ik-csv from ../shared/anchors) or
    /// `measure` (ik + id stages on a generated trial of --minutes, in --dir) or `sim` (one
    /// simulation step: controller + plant, --iters steps) or `optimize` (the paper's GA setting,
    /// 30 x --generations x 1 s at 1 ms; --algorithm ga|cmaes; threads from RAYON_NUM_THREADS).
    Bench {
        #[arg(value_parser = ["ingest", "noop", "run", "dynamics", "ik", "measure", "sim", "optimize"])]
        what: String,
        /// optimize: ga or cmaes.
        #[arg(long, default_value = "ga")]
        algorithm: String,
        /// optimize: GA generations (the budget of both algorithms).
        #[arg(long, default_value_t = 100)]
        generations: usize,
        /// optimize: CMA-ES initial step size (unit-cube units; 0 = the default).
        #[arg(long, default_value_t = 0.0)]
        sigma0: f64,
        /// optimize: CMA-ES with the full covariance (default: sep-CMA-ES, diagonal).
        #[arg(long)]
        full_covariance: bool,
        /// ik: the anchors' `<tag>_markers.csv` (with its .csv.def beside it).
        #[arg(long, default_value = "/tmp/perfanchor/work/arms14_markers.csv")]
        ik_csv: PathBuf,
        /// dynamics: the model.
        #[arg(long, default_value = "../shared/reference/arms14.urdf")]
        urdf: PathBuf,
        /// dynamics: calls per timed repeat.
        #[arg(long, default_value_t = 20000)]
        iters: usize,
        /// ingest, measure: trial length in minutes (measure: whole minutes).
        #[arg(long, default_value_t = 60.0)]
        minutes: f64,
        /// ingest: marker rate in Hz.
        #[arg(long, default_value_t = 240.0)]
        rate_hz: f64,
        /// ingest: number of markers.
        #[arg(long, default_value_t = 60)]
        markers: usize,
        /// ingest, measure, run: work folder (default target/bench-ingest, measure uses
        /// <dir>/measure; run: target/bench-run, its derived/ and reports/ emptied).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// noop: number of timed runs (default 10); run: runs from scratch, the median reported
        /// (default 1).
        #[arg(long)]
        repeats: Option<usize>,
    },
}

/// A usage or config error (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    #[error("--axes {0:?}: expected auto, isb or z_up")]
    Axes(String),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("no subject {id:?} in {} (known: {known})", .config.display())]
    NoSubject { id: String, config: PathBuf, known: String },
}

/// `--axes`: auto (None), isb, z_up.
fn parse_axes(s: &str) -> Result<Option<crate::series::AxisMap>, UsageError> {
    match s {
        "auto" => Ok(None),
        "isb" => Ok(Some(crate::series::AxisMap::IDENTITY)),
        "z_up" => Ok(crate::series::AxisMap::from_forward_up((0, 1.0), (2, 1.0))),
        other => Err(UsageError::Axes(other.to_string())),
    }
}

fn load_config(path: &std::path::Path) -> Result<Config, UsageError> {
    Ok(Config::load(path)?)
}

fn pick_subjects<'a>(cfg: &'a Config, ids: &[String]) -> Result<Vec<&'a crate::config::Subject>, UsageError> {
    if ids.is_empty() {
        return Ok(cfg.subjects.iter().collect());
    }
    ids.iter()
        .map(|id| {
            cfg.subject(id).ok_or_else(|| UsageError::NoSubject {
                id: id.clone(),
                config: cfg.path.clone(),
                known: cfg.subjects.iter().map(|s| s.id.as_str()).collect::<Vec<_>>().join(", "),
            })
        })
        .collect()
}

/// The value, or None after printing the usage/config error.
fn usage_ok<T>(r: Result<T, UsageError>) -> Option<T> {
    r.map_err(|e| eprintln!("error: {e}")).ok()
}

/// Entry point; returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_USAGE } else { EXIT_OK };
            e.print().ok();
            return code;
        }
    };
    run_cli(cli)
}

pub fn run_cli(cli: Cli) -> i32 {
    let code = dispatch(cli);
    if std::env::var_os("PROPEL_REPORT_PEAK_RSS").is_some()
        && let Some(kb) = crate::bench::peak_rss_kb()
    {
        eprintln!("peak_rss_kb={kb}");
    }
    code
}

fn dispatch(cli: Cli) -> i32 {
    let quiet = cli.quiet;
    match cli.command {
        Command::Synth { out, seed, subjects, seconds } => {
            let opts = crate::synth::SampleOptions {
                seed,
                subjects,
                duration_s: seconds,
                ..crate::synth::SampleOptions::shipped()
            };
            match crate::synth::write_sample(&out, &opts) {
                Ok(()) => {
                    if !quiet {
                        println!("wrote {subjects} subjects ({seconds} s trials, seed {seed}) to {}", out.display());
                    }
                    EXIT_OK
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    EXIT_FAILED
                }
            }
        }
        Command::Dynamics { urdf, states, out } => match crate::dynamics_cli::run_dynamics(&urdf, &states, &out) {
            Ok(summary) => {
                if !quiet {
                    println!("{summary}");
                }
                EXIT_OK
            }
            Err(e) => {
                eprintln!("error: {e}");
                EXIT_FAILED
            }
        },
        Command::Ik { model, markers, input, out, axes, map, min_markers, thorax } => {
            let thorax = match thorax.as_deref().map(|t| t.split(',').map(|v| v.trim().to_string()).collect::<Vec<_>>())
            {
                None => None,
                Some(v) if v.len() == 4 && v.iter().all(|n| !n.is_empty()) => Some([0, 1, 2, 3].map(|k| v[k].clone())),
                Some(_) => {
                    eprintln!("error: --thorax expects four marker labels: IJ,PX,C7,T8");
                    return EXIT_USAGE;
                }
            };
            let Some(axes) = usage_ok(parse_axes(&axes)) else { return EXIT_USAGE };
            let mut aliases = std::collections::BTreeMap::new();
            for m in &map {
                let Some((k, v)) = m.split_once('=') else {
                    eprintln!("error: --map {m:?}: expected MODEL=LABEL");
                    return EXIT_USAGE;
                };
                aliases.insert(k.trim().to_string(), v.trim().to_string());
            }
            let job = crate::ik::standalone::IkFileJob {
                urdf: &model,
                markers: markers.as_deref(),
                input: &input,
                out: &out,
                read: crate::readers::ReadOptions { axes, smartwheel_rate_hz: None },
                options: crate::ik::IkOptions { min_markers_per_chain: min_markers.max(1), ..Default::default() },
                aliases,
                thorax,
            };
            match crate::ik::standalone::run_ik_file(&job) {
                Ok(text) => {
                    if !quiet {
                        print!("{text}");
                    }
                    EXIT_OK
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    EXIT_FAILED
                }
            }
        }
        Command::Tune { subject, force, jobs } => {
            let Some(cfg) = usage_ok(load_config(&cli.config)) else { return EXIT_USAGE };
            let Some(subs) = usage_ok(pick_subjects(&cfg, std::slice::from_ref(&subject))) else { return EXIT_USAGE };
            let pool = match rayon::ThreadPoolBuilder::new().num_threads(jobs.unwrap_or(0)).build() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: cannot start worker threads: {e}");
                    return EXIT_USAGE;
                }
            };
            let opts = RunOptions { stages: vec![stages::outputs::tune::STAGE.to_string()], force };
            let code = run_subjects(&cfg, &subs, &opts, quiet, &pool);
            if code != EXIT_OK {
                return code;
            }
            if !quiet && let Some(s) = subs.first() {
                let ctx = stages::StageCtx::new(&cfg, s);
                let md = stages::outputs::tune::settings_md(&ctx);
                match std::fs::read_to_string(&md) {
                    Ok(t) => print!("{t}"),
                    Err(e) => eprintln!("error: {}: {e}", md.display()),
                }
                if let Ok(t) = std::fs::read_to_string(stages::outputs::tune::recommendation(&ctx)) {
                    println!("{t}");
                }
            }
            EXIT_OK
        }
        Command::Simulate { subject, params, seconds } => {
            let Some(cfg) = usage_ok(load_config(&cli.config)) else { return EXIT_USAGE };
            match stages::simulate::run_simulation(&cfg, &subject, &params, seconds) {
                Ok(text) => {
                    if !quiet {
                        println!("{text}");
                    }
                    EXIT_OK
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    EXIT_FAILED
                }
            }
        }
        Command::Bench {
            what,
            algorithm,
            generations,
            sigma0,
            full_covariance,
            ik_csv,
            urdf,
            iters,
            minutes,
            rate_hz,
            markers,
            dir,
            repeats,
        } => {
            let dir = dir.unwrap_or_else(|| {
                PathBuf::from(if what == "run" { "target/bench-run" } else { "target/bench-ingest" })
            });
            let r = match what.as_str() {
                "optimize" => {
                    crate::bench::bench_optimize(&algorithm, generations.min(100_000), sigma0, !full_covariance)
                }
                "ik" => crate::bench::ik::bench_ik(&urdf, &ik_csv),
                "measure" => crate::bench::bench_measure(&dir, minutes),
                "sim" => crate::bench::bench_sim(iters.min(100_000))
                    .and_then(|a| Ok(format!("{a}\n{}", crate::bench::bench_sim_batched(iters.min(100_000))?))),
                "ingest" => crate::bench::bench_ingest(&dir, minutes, rate_hz, markers),
                "dynamics" => crate::bench::dynamics::bench_dynamics(&urdf, iters),
                "run" => crate::bench::bench_run(&cli.config, &dir, repeats.unwrap_or(1)),
                _ => crate::bench::bench_noop(&cli.config, repeats.unwrap_or(10)),
            };
            match r {
                Ok(text) => {
                    println!("{text}");
                    EXIT_OK
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    EXIT_FAILED
                }
            }
        }
        Command::Run { subjects, stages, force, jobs } => {
            let Some(cfg) = usage_ok(load_config(&cli.config)) else { return EXIT_USAGE };
            let known = stages::stage_names();
            if let Some(bad) = stages.iter().find(|s| !known.contains(&s.as_str())) {
                eprintln!("error: unknown stage {bad:?} (stages: {})", known.join(", "));
                return EXIT_USAGE;
            }
            let Some(subs) = usage_ok(pick_subjects(&cfg, &subjects)) else { return EXIT_USAGE };
            let pool = match rayon::ThreadPoolBuilder::new().num_threads(jobs.unwrap_or(0)).build() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: cannot start worker threads: {e}");
                    return EXIT_USAGE;
                }
            };
            let opts = RunOptions { stages, force };
            let code = run_subjects(&cfg, &subs, &opts, quiet, &pool);
            // The group stages over all subjects of the config, after them (blocked when a subject
            // stage failed; waiting while some subject's outputs are missing).
            let group = stages::run_group(&cfg, &opts, code == EXIT_OK);
            let group_code = report_outcomes("group", &group, quiet);
            if code != EXIT_OK { code } else { group_code }
        }
        Command::Status { subjects } => {
            let Some(cfg) = usage_ok(load_config(&cli.config)) else { return EXIT_USAGE };
            let Some(subs) = usage_ok(pick_subjects(&cfg, &subjects)) else { return EXIT_USAGE };
            let rows: Vec<(String, Vec<(&'static str, stages::Freshness)>)> =
                subs.par_iter().map(|s| (s.id.clone(), stages::status_subject(&cfg, s))).collect();
            let group = stages::status_group(&cfg, &rows.iter().map(|r| r.1.clone()).collect::<Vec<_>>());
            let mut any_failed = false;
            for (id, st) in rows.iter().chain(std::iter::once(&("group".to_string(), group))) {
                println!("{id}");
                for (stage, f) in st {
                    any_failed |= matches!(f, stages::Freshness::Failed(_));
                    println!("  {stage:<12} {}", f.describe());
                }
            }
            if any_failed { EXIT_FAILED } else { EXIT_OK }
        }
        Command::Inspect { file, axes, smartwheel_rate_hz } => {
            let Some(axes) = usage_ok(parse_axes(&axes)) else { return EXIT_USAGE };
            let opts = crate::readers::ReadOptions { axes, smartwheel_rate_hz: Some(smartwheel_rate_hz) };
            match crate::inspect::inspect_path(&file, &opts) {
                Ok(text) => {
                    print!("{text}");
                    EXIT_OK
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    EXIT_FAILED
                }
            }
        }
        Command::Clean { subjects } => {
            let Some(cfg) = usage_ok(load_config(&cli.config)) else { return EXIT_USAGE };
            let Some(subs) = usage_ok(pick_subjects(&cfg, &subjects)) else { return EXIT_USAGE };
            for s in subs {
                // The subject's stage outputs and its report (written by the report stage).
                for d in [cfg.derived_dir().join(&s.id), cfg.reports_dir().join(&s.id)] {
                    if d.exists() {
                        if let Err(e) = std::fs::remove_dir_all(&d) {
                            eprintln!("error: cannot remove {}: {e}", d.display());
                            return EXIT_FAILED;
                        }
                        if !quiet {
                            println!("removed {}", d.display());
                        }
                    }
                }
            }
            // The group tables and the group report depend on every subject.
            for g in [stages::outputs::group::dir(&cfg), stages::outputs::group_report::dir(&cfg)] {
                if g.exists() {
                    if let Err(e) = std::fs::remove_dir_all(&g) {
                        eprintln!("error: cannot remove {}: {e}", g.display());
                        return EXIT_FAILED;
                    }
                    if !quiet {
                        println!("removed {}", g.display());
                    }
                }
            }
            EXIT_OK
        }
    }
}

fn run_subjects(
    cfg: &Config,
    subs: &[&crate::config::Subject],
    opts: &RunOptions,
    quiet: bool,
    pool: &rayon::ThreadPool,
) -> i32 {
    let show_bars = !quiet && std::io::stdout().is_terminal();
    let multi = MultiProgress::with_draw_target(if show_bars {
        ProgressDrawTarget::stdout()
    } else {
        ProgressDrawTarget::hidden()
    });
    let n_stages = stages::stage_names().len() as u64;
    let style = ProgressStyle::with_template("{prefix:>8} [{bar:20}] {pos}/{len} {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    let results: Vec<(String, Vec<stages::StageOutcome>)> = pool.install(|| {
        subs.par_iter()
            .map(|s| {
                let bar = multi.add(ProgressBar::new(n_stages));
                bar.set_style(style.clone());
                bar.set_prefix(s.id.clone());
                let on_stage = |name: &str| {
                    bar.set_message(name.to_string());
                    bar.inc(1);
                };
                let out = stages::run_subject(cfg, s, opts, &on_stage);
                bar.finish_and_clear();
                (s.id.clone(), out)
            })
            .collect()
    });
    let mut failed = 0;
    let mut ran = 0;
    for (id, outcomes) in &results {
        let (r, f) = print_outcomes(id, outcomes, quiet);
        ran += r;
        failed += f;
    }
    if !quiet {
        if ran == 0 && failed == 0 {
            println!("everything is fresh ({} subjects)", results.len());
        } else {
            println!("{ran} stages run, {failed} failed, {} subjects", results.len());
        }
    }
    if failed > 0 { EXIT_FAILED } else { EXIT_OK }
}

/// Prints one scope's outcomes (a subject's or the group's); returns (stages run, failed).
fn print_outcomes(scope: &str, outcomes: &[stages::StageOutcome], quiet: bool) -> (usize, usize) {
    let (mut ran, mut failed) = (0, 0);
    for o in outcomes {
        match &o.action {
            Action::Skipped => {}
            Action::Ran(summary) => {
                ran += 1;
                if !quiet {
                    println!("{scope:<8} {:<12} done: {summary}", o.stage);
                }
            }
            Action::Failed(e) => {
                failed += 1;
                eprintln!("{scope:<8} {:<12} FAILED: {e}", o.stage);
            }
            Action::BlockedBy(up) => {
                if !quiet {
                    eprintln!("{scope:<8} {:<12} not run: upstream {up} failed", o.stage);
                }
            }
            Action::Waiting(why) => {
                if !quiet {
                    println!("{scope:<8} {:<12} waiting: {why}", o.stage);
                }
            }
        }
    }
    (ran, failed)
}

/// Prints the group's outcomes: what ran, what was fresh, what failed; the exit code.
fn report_outcomes(scope: &str, outcomes: &[stages::StageOutcome], quiet: bool) -> i32 {
    let (_, failed) = print_outcomes(scope, outcomes, quiet);
    if !quiet {
        for o in outcomes.iter().filter(|o| o.action == Action::Skipped) {
            println!("{scope:<8} {:<12} fresh", o.stage);
        }
    }
    if failed > 0 { EXIT_FAILED } else { EXIT_OK }
}
