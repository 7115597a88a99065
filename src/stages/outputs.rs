//! Every stage's outputs, declared once (DVC's `outs`): one module per stage with its name and a
//! function per file it writes. The producing stage writes through these functions and every
//! consumer (a downstream stage's `plan()` and `run()`, the group steps, `pipeline simulate`,
//! the CLI) finds the file through the same function, so a path is spelled in one place.
//!
//! Subject outputs live in `derived/<subject>/<stage>/` ([`StageCtx::dir`]), the subject report
//! in `reports/<subject>/`, the group steps' in `derived/group/` and `reports/group/`.

use super::{GroupCtx, StageCtx};
use crate::config::Config;
use std::path::PathBuf;

fn file(ctx: &StageCtx, stage: &str, name: &str) -> PathBuf {
    ctx.dir.join(stage).join(name)
}

/// `ingest`: the readers' output in SI units and the ISB frame.
pub mod ingest {
    use super::*;
    pub const STAGE: &str = "ingest";
    /// `<trial>.markers.parquet`: marker positions (m).
    pub fn markers(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.markers.parquet"))
    }
    /// `<trial>.analog.parquet`: analog channels of a C3D.
    pub fn analog(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.analog.parquet"))
    }
    /// `<trial>.forces.parquet`: lever or SmartWheel kinetics (N, N·m, rad).
    pub fn forces(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.forces.parquet"))
    }
    /// `<trial>.baseline.parquet`: the trial's `offsets_from` SmartWheel recording (N, N·m, rad).
    pub fn baseline(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.baseline.parquet"))
    }
    /// `<trial>.facts.json`: what the readers saw (rates, frames, labels, conversions).
    pub fn facts(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.facts.json"))
    }
}

/// `preprocess`: one filtered, gap-filled, synchronised series per trial.
pub mod preprocess {
    use super::*;
    pub const STAGE: &str = "preprocess";
    pub fn series(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.parquet"))
    }
    pub fn report(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.report.json"))
    }
}

/// `model`: the subject's two-arm model.
pub mod model {
    use super::*;
    pub const STAGE: &str = "model";
    pub fn urdf(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "model.urdf")
    }
    /// The marker sidecar of the URDF.
    pub fn markers(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "model.markers.toml")
    }
    /// The same model as an OpenSim 4 model file.
    pub fn osim(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "model.osim")
    }
    pub fn report(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "model.report.json")
    }
}

/// `ik`: joint angles per trial.
pub mod ik {
    use super::*;
    pub const STAGE: &str = "ik";
    pub fn angles(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.parquet"))
    }
    pub fn report(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.report.json"))
    }
}

/// `id`: joint torques per trial.
pub mod id {
    use super::*;
    pub const STAGE: &str = "id";
    pub fn torques(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.parquet"))
    }
    pub fn report(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.report.json"))
    }
    /// The filtered joint angles the torques were computed from, OpenSim `.mot` (degrees).
    pub fn kinematics_mot(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.kinematics.mot"))
    }
    /// The hand loads as OpenSim external loads: data file and `ExternalLoads` set.
    pub fn external_loads_mot(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.external_loads.mot"))
    }
    pub fn external_loads_xml(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.external_loads.xml"))
    }
}

/// `cycles`: push/recovery cycles per trial and the subject's statistics.
pub mod cycles {
    use super::*;
    pub const STAGE: &str = "cycles";
    pub fn cycles(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.cycles.parquet"))
    }
    pub fn cycles_csv(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.cycles.csv"))
    }
    pub fn curves(ctx: &StageCtx, trial: &str) -> PathBuf {
        file(ctx, STAGE, &format!("{trial}.curves.parquet"))
    }
    pub fn stats(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "stats.parquet")
    }
    pub fn stats_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "stats.csv")
    }
}

/// `envelopes`: per-cycle torque ranges and their summary.
pub mod envelopes {
    use super::*;
    pub const STAGE: &str = "envelopes";
    pub fn envelopes(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "envelopes.parquet")
    }
    pub fn envelopes_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "envelopes.csv")
    }
    pub fn summary(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "summary.parquet")
    }
    pub fn summary_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "summary.csv")
    }
    pub fn summary_md(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "summary.md")
    }
}

/// `optimize`: the controller search, one folder per scenario: derived/<s>/optimize/<scenario>/.
pub mod optimize {
    use super::*;
    use crate::optim::{Algorithm, Init};
    pub const STAGE: &str = "optimize";
    fn sfile(ctx: &StageCtx, scenario: &str, name: &str) -> PathBuf {
        ctx.dir.join(STAGE).join(scenario).join(name)
    }
    pub fn convergence(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "convergence.parquet")
    }
    pub fn convergence_csv(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "convergence.csv")
    }
    pub fn best(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "best.json")
    }
    /// A `pipeline simulate --params` file of the best controller.
    pub fn best_params(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "best.params.toml")
    }
    pub fn best_motion(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "best_motion.parquet")
    }
    pub fn summary(ctx: &StageCtx, scenario: &str) -> PathBuf {
        sfile(ctx, scenario, "summary.json")
    }
    /// The scenarios run and their key numbers side by side (derived/<s>/optimize/scenarios.json).
    pub fn scenarios(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "scenarios.json")
    }
    /// Resume state of one search (not an output: removed once the stage is fresh).
    pub fn checkpoint(ctx: &StageCtx, scenario: &str, alg: Algorithm, init: Init) -> PathBuf {
        sfile(ctx, scenario, &format!("checkpoint.{}.{}.json", alg.name(), init.name()))
    }
}

/// `validate`: simulated vs measured motion.
pub mod validate {
    use super::*;
    pub const STAGE: &str = "validate";
    pub fn table(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "validation.parquet")
    }
    pub fn table_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "validation.csv")
    }
    pub fn table_md(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "validation.md")
    }
    pub fn curves(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "curves.parquet")
    }
    pub fn summary(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "summary.json")
    }
}

/// `tune`: the chair-setting sweep.
pub mod tune {
    use super::*;
    pub const STAGE: &str = "tune";
    pub fn settings(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "settings.parquet")
    }
    pub fn settings_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "settings.csv")
    }
    pub fn settings_md(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "settings.md")
    }
    pub fn convergence(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "convergence.parquet")
    }
    pub fn convergence_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "convergence.csv")
    }
    pub fn recommendation(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "recommendation.json")
    }
    pub fn runs(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "runs.parquet")
    }
    pub fn runs_csv(ctx: &StageCtx) -> PathBuf {
        file(ctx, STAGE, "runs.csv")
    }
}

/// `report`: the subject's report folder and its playback file.
pub mod report {
    use super::*;
    pub const STAGE: &str = "report";
    /// reports/<subject>/.
    pub fn dir(ctx: &StageCtx) -> PathBuf {
        ctx.cfg.reports_dir().join(&ctx.subject.id)
    }
    /// reports/<subject>/index.html (the group report links to it).
    pub fn index(ctx: &StageCtx) -> PathBuf {
        dir(ctx).join("index.html")
    }
    pub fn markdown(ctx: &StageCtx) -> PathBuf {
        dir(ctx).join("report.md")
    }
    /// reports/<subject>/figures/<stem> (the figure writers add `.svg` / `.png`).
    pub fn figure(ctx: &StageCtx, stem: &str) -> PathBuf {
        dir(ctx).join("figures").join(stem)
    }
    /// reports/<subject>/tables/<name>.
    pub fn table(ctx: &StageCtx, name: &str) -> PathBuf {
        dir(ctx).join("tables").join(name)
    }
    /// reports/<subject>/exports/<name> (OpenSim .mot / .sto).
    pub fn export(ctx: &StageCtx, name: &str) -> PathBuf {
        dir(ctx).join("exports").join(name)
    }
    /// derived/<subject>/playback.mcap.
    pub fn playback(ctx: &StageCtx) -> PathBuf {
        ctx.dir.join("playback.mcap")
    }
}

/// `pipeline simulate` (a command, not a cached stage): derived/<subject>/simulate/.
pub mod simulate {
    use super::*;
    pub const DIR: &str = "simulate";
    pub fn trajectory(ctx: &StageCtx, name: &str) -> PathBuf {
        file(ctx, DIR, &format!("{name}.parquet"))
    }
    pub fn summary(ctx: &StageCtx, name: &str) -> PathBuf {
        file(ctx, DIR, &format!("{name}.summary.json"))
    }
}

/// The `group` step: tables over all subjects in derived/group/.
pub mod group {
    use super::*;
    pub const STAGE: &str = "group";
    /// derived/group (also the group steps' manifest folder).
    pub fn dir(cfg: &Config) -> PathBuf {
        cfg.derived_dir().join("group")
    }
    pub fn cycle_stats(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("cycle_stats.parquet")
    }
    pub fn cycle_stats_csv(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("cycle_stats.csv")
    }
    pub fn cycle_stats_md(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("cycle_stats.md")
    }
    pub fn table1(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("table1.parquet")
    }
    pub fn table1_csv(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("table1.csv")
    }
    pub fn table1_md(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("table1.md")
    }
    pub fn validation(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("validation.parquet")
    }
    pub fn validation_csv(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("validation.csv")
    }
    pub fn validation_md(ctx: &GroupCtx) -> PathBuf {
        ctx.dir.join("validation.md")
    }
}

/// The `group_report` step: reports/group/.
pub mod group_report {
    use super::*;
    pub const STAGE: &str = "group_report";
    /// reports/group.
    pub fn dir(cfg: &Config) -> PathBuf {
        cfg.reports_dir().join("group")
    }
    pub fn figure(ctx: &GroupCtx, stem: &str) -> PathBuf {
        dir(ctx.cfg).join("figures").join(stem)
    }
    pub fn table(ctx: &GroupCtx, name: &str) -> PathBuf {
        dir(ctx.cfg).join("tables").join(name)
    }
    pub fn page(ctx: &GroupCtx, name: &str) -> PathBuf {
        dir(ctx.cfg).join(name)
    }
}
