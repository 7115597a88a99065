//! Virtual wheelchair fitting: for every chair setting of the `[tune]` grid (lever length × gear
//! ratio × pivot position × seat height: the cartesian product of the lists; an empty list keeps
//! the subject's value; the subject's own chair is always added when the grid lacks it) the
//! controller is re-optimised for that chair, `replicates` times with independent seeds, and the
//! settings are compared with the current chair by the optimizer's objective (the criterion I,
//! energy per distance in J/m by default, plus the scenario's speed and periodicity terms).
//!
//! **Equal budgets.** Every setting, the current chair included, gets the same searches: one per
//! replicate and start kind (`init`: around the hand-tuned set rebuilt for that chair, and/or
//! uniform in the gene bounds), each of the same evaluations (the GA's `population + generations ×
//! (population − elites)`, its stop rule off; CMA-ES that many as its budget). No setting inherits another's optimum. A replicate's result is the best
//! of its starts.
//!
//! **Replicates and the verdict** ([`Sweep::recommend`]). Per setting the table holds the mean, SD
//! and best of the objective and of I over the replicates. The candidate is the setting of lowest
//! mean objective among the settings valid in every replicate; it is recommended only when Welch's
//! interval of its difference to the current chair ([`crate::stats::welch_interval`]) lies below
//! zero, at the `confidence` level Bonferroni-adjusted for the number of settings compared with
//! the current chair (the candidate is the best of several noisy means: without the adjustment a
//! sweep of equal chairs would name one by chance). Otherwise the verdict is "no setting is better
//! than the current chair at this budget".
//!
//! **Seeds.** Run (setting i, replicate r, start k) uses [`run_seed`](tune.seed, i, r, k), so the
//! sweep is reproducible whatever the thread count; all runs go to rayon at once.

use super::config::{Init, OptimizeConfig};
use super::genome::Genome;
use super::problem::{Evaluation, ObjectiveConfig};
use super::setup::{Setup, run_search, start_points};
use super::{Algorithm, OptimError, Search};
use crate::settings::SettingError;
use crate::sim::plant::PlantParams;
use crate::stats::{DiffInterval, mean_sd, welch_interval};
use crate::tables::Table;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The `[tune]` section of pipeline.toml.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TuneConfig {
    /// Lever lengths (pivot to handle), m; empty = the subject's `handle_distance_m`.
    pub lever_length_m: Vec<f64>,
    /// Gear ratios G (wheel rate / lever rate); empty = the plant's.
    pub gear_ratio: Vec<f64>,
    /// Forward shift of both lever pivots (the axle/handle position), m; empty = `[0]`.
    pub pivot_dx_m: Vec<f64>,
    /// Upward shift of both lever pivots, m; empty = `[0]`.
    pub pivot_dy_m: Vec<f64>,
    /// Raise of the seat, m; empty = `[0]`. The body rises with the seat while the chair frame
    /// (axle, lever pivots) stays: in the body's frame, both pivots move down by the same amount.
    pub seat_dy_m: Vec<f64>,
    /// An explicit list of settings instead of the grid (`[[tune.settings]]` tables with any of
    /// the grid's keys; a missing key keeps the subject's value). Not together with the grid lists.
    pub settings: Vec<SettingSpec>,
    /// Search per run (default "ga").
    pub algorithm: Algorithm,
    /// Independent searches per setting and start kind (default 3; at least 2 for an interval).
    pub replicates: usize,
    /// Start kinds, one search each per replicate: `"hand_tuned"` (around the hand-tuned set
    /// rebuilt for the setting, spread by the scenario's `init_spread`), `"random"` or both
    /// (default ["hand_tuned"]).
    #[serde(deserialize_with = "super::config::one_or_many")]
    pub init: Vec<Init>,
    /// Individuals per generation; 0 = the scenario's `[optimize.ga] population` (default 0).
    pub population: usize,
    /// Generations per search after the initial one (default 30).
    pub generations: usize,
    /// Confidence level of the interval against the current chair, before the Bonferroni
    /// adjustment (default 0.95).
    pub confidence: f64,
    /// Base seed of every run (default 1).
    pub seed: u64,
    /// The optimize scenario the settings are compared under (its plant, objective, limits,
    /// horizon, start and genes) (default "measured": the experiment's conditions; one of
    /// `[optimize] scenarios`).
    pub scenario: String,
}

impl Default for TuneConfig {
    fn default() -> Self {
        TuneConfig {
            lever_length_m: Vec::new(),
            gear_ratio: Vec::new(),
            pivot_dx_m: Vec::new(),
            pivot_dy_m: Vec::new(),
            seat_dy_m: Vec::new(),
            settings: Vec::new(),
            algorithm: Algorithm::Ga,
            replicates: 3,
            init: vec![Init::HandTuned],
            population: 0,
            generations: 30,
            confidence: 0.95,
            seed: 1,
            scenario: "measured".into(),
        }
    }
}

/// The grid's dimensions: key, label for figures and tables (unit in brackets), value of a setting.
pub const DIMENSIONS: [(&str, &str); 5] = [
    ("lever_length_m", "lever length (m)"),
    ("gear_ratio", "gear ratio G"),
    ("pivot_dx_m", "pivot forward shift (m)"),
    ("pivot_dy_m", "pivot upward shift (m)"),
    ("seat_dy_m", "seat raise (m)"),
];

/// Allowed range per dimension (same order as [`DIMENSIONS`]).
const RANGES: [(f64, f64); 5] = [(0.1, 1.0), (0.05, 20.0), (-0.3, 0.3), (-0.3, 0.3), (-0.3, 0.3)];

impl TuneConfig {
    /// Checks the section; the error names the key (`tune.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let check = |k: &str, v: &[f64], (lo, hi): (f64, f64)| {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= lo && **x <= hi)) {
                return Err(SettingError::new(format!("tune.{k}"), format!("{x} must be within {lo}..{hi}")));
            }
            Ok(())
        };
        let grid = self.grid_lists();
        for (((k, _), v), r) in DIMENSIONS.iter().zip(&grid).zip(RANGES) {
            check(k, v, r)?;
        }
        for (i, e) in self.settings.iter().enumerate() {
            for (((k, _), v), r) in DIMENSIONS.iter().zip(e.values()).zip(RANGES) {
                check(&format!("settings[{i}].{k}"), &v.map(|x| vec![x]).unwrap_or_default(), r)?;
            }
        }
        if !self.settings.is_empty() && grid.iter().any(|v| !v.is_empty()) {
            return Err(SettingError::new(
                "tune.settings",
                "give either the grid lists (lever_length_m, gear_ratio, pivot_dx_m, pivot_dy_m, seat_dy_m) or \
                 [[tune.settings]], not both",
            ));
        }
        if !(2..=1000).contains(&self.replicates) {
            return Err(SettingError::new(
                "tune.replicates",
                format!("{} must be within 2..1000 (an interval needs two replicates)", self.replicates),
            ));
        }
        if self.init.is_empty() {
            return Err(SettingError::new("tune.init", "must name at least one of \"hand_tuned\", \"random\""));
        }
        if self.population == 1 || self.population > 100_000 {
            return Err(SettingError::new("tune.population", "must be 0 (the scenario's) or within 2..100000"));
        }
        if self.generations > 100_000 {
            return Err(SettingError::new("tune.generations", "must be <= 100000"));
        }
        if !(self.confidence > 0.5 && self.confidence < 1.0) {
            return Err(SettingError::new("tune.confidence", format!("{} must be within 0.5..1", self.confidence)));
        }
        Ok(())
    }

    fn grid_lists(&self) -> [&Vec<f64>; 5] {
        [&self.lever_length_m, &self.gear_ratio, &self.pivot_dx_m, &self.pivot_dy_m, &self.seat_dy_m]
    }

    /// Individuals per generation under `o` (the scenario's optimize settings).
    pub fn population_under(&self, o: &OptimizeConfig) -> usize {
        if self.population > 0 { self.population } else { o.ga.population }
    }
}

/// One entry of `[[tune.settings]]`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SettingSpec {
    pub lever_length_m: Option<f64>,
    pub gear_ratio: Option<f64>,
    pub pivot_dx_m: Option<f64>,
    pub pivot_dy_m: Option<f64>,
    pub seat_dy_m: Option<f64>,
}

impl SettingSpec {
    fn values(&self) -> [Option<f64>; 5] {
        [self.lever_length_m, self.gear_ratio, self.pivot_dx_m, self.pivot_dy_m, self.seat_dy_m]
    }
}

/// One chair setting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setting {
    pub lever_length_m: f64,
    pub gear_ratio: f64,
    pub pivot_dx_m: f64,
    pub pivot_dy_m: f64,
    pub seat_dy_m: f64,
}

impl Setting {
    /// The setting's value per dimension, in [`DIMENSIONS`] order.
    pub fn values(&self) -> [f64; 5] {
        [self.lever_length_m, self.gear_ratio, self.pivot_dx_m, self.pivot_dy_m, self.seat_dy_m]
    }

    fn from_values(v: [f64; 5]) -> Setting {
        Setting { lever_length_m: v[0], gear_ratio: v[1], pivot_dx_m: v[2], pivot_dy_m: v[3], seat_dy_m: v[4] }
    }

    /// The plant's own setting.
    pub fn current(plant: &PlantParams) -> Setting {
        Setting::from_values([plant.lever_length_m, plant.gear_ratio, 0.0, 0.0, 0.0])
    }
}

/// True for the plant's own setting.
pub fn is_current(s: &Setting, plant: &PlantParams) -> bool {
    (s.lever_length_m - plant.lever_length_m).abs() < 1e-9
        && (s.gear_ratio - plant.gear_ratio).abs() < 1e-12
        && s.pivot_dx_m == 0.0
        && s.pivot_dy_m == 0.0
        && s.seat_dy_m == 0.0
}

/// The settings of `cfg` around a plant: the explicit list, else the grid (lever length slowest,
/// then gear ratio, pivot dx, pivot dy, seat); then the plant's own setting when it is not among
/// them. Returns the settings and the index of the current chair.
pub fn settings(cfg: &TuneConfig, plant: &PlantParams) -> (Vec<Setting>, usize) {
    let mut out = listed_settings(cfg, plant);
    let current = match out.iter().position(|s| is_current(s, plant)) {
        Some(i) => i,
        None => {
            out.push(Setting::current(plant));
            out.len() - 1
        }
    };
    (out, current)
}

fn listed_settings(cfg: &TuneConfig, plant: &PlantParams) -> Vec<Setting> {
    let own = Setting::current(plant).values();
    if !cfg.settings.is_empty() {
        return cfg
            .settings
            .iter()
            .map(|e| {
                let v = e.values();
                Setting::from_values(std::array::from_fn(|d| v[d].unwrap_or(own[d])))
            })
            .collect();
    }
    let lists: Vec<Vec<f64>> =
        cfg.grid_lists().iter().zip(own).map(|(v, d)| if v.is_empty() { vec![d] } else { v.to_vec() }).collect();
    let mut out = vec![[0.0; 5]];
    for (d, list) in lists.iter().enumerate() {
        out = out
            .into_iter()
            .flat_map(|p| {
                list.iter().map(move |&x| {
                    let mut q = p;
                    q[d] = x;
                    q
                })
            })
            .collect();
    }
    out.into_iter().map(Setting::from_values).collect()
}

/// The plant of a setting: the levers made uniform rods of the new length (when it differs from
/// the plant's), the gear ratio, both pivots shifted by (dx, dy − seat raise).
pub fn apply(plant: &PlantParams, s: &Setting) -> PlantParams {
    let mut p = plant.clone();
    if (s.lever_length_m - plant.lever_length_m).abs() > 1e-12 {
        crate::sim::chair::set_rod_levers(&mut p, s.lever_length_m);
    }
    p.gear_ratio = s.gear_ratio;
    for pv in p.pivot_m.iter_mut() {
        pv[0] += s.pivot_dx_m;
        pv[1] += s.pivot_dy_m - s.seat_dy_m;
    }
    p
}

/// The seed of run (setting, replicate, start) of a sweep seeded with `base`: splitmix64 over the
/// four numbers, so every run has its own stream and none depends on the thread that ran it.
pub fn run_seed(base: u64, setting: usize, replicate: usize, start: usize) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    [setting as u64, replicate as u64, start as u64].iter().fold(mix(base), |h, v| mix(h ^ mix(*v)))
}

/// The sweep's budget, known before it runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Budget {
    pub settings: usize,
    pub replicates: usize,
    /// Start kinds per replicate.
    pub starts: usize,
    pub population: usize,
    pub generations: usize,
    /// Evaluations of one search: the GA's population + generations × (population − elites)
    /// (elites are not re-evaluated); CMA-ES gets the same number as its budget (it may overrun by
    /// less than one population).
    pub evaluations_per_search: usize,
    /// settings × replicates × starts searches.
    pub searches: usize,
    pub total_evaluations: usize,
    /// Simulated time of all evaluations, s (evaluations × horizon).
    pub simulated_s: f64,
}

impl Budget {
    /// The budget of sweeping `n_settings` settings with `t` under `o`.
    pub fn of(t: &TuneConfig, o: &OptimizeConfig, n_settings: usize) -> Budget {
        let population = t.population_under(o);
        let per = population + t.generations * (population - o.ga.elites.min(population));
        let searches = n_settings * t.replicates * t.init.len();
        Budget {
            settings: n_settings,
            replicates: t.replicates,
            starts: t.init.len(),
            population,
            generations: t.generations,
            evaluations_per_search: per,
            searches,
            total_evaluations: searches * per,
            simulated_s: (searches * per) as f64 * o.horizon_s,
        }
    }

    /// One line for the terminal.
    pub fn describe(&self) -> String {
        format!(
            "{} settings x {} replicates x {} starts = {} searches of {} evaluations (population {}, {} \
             generations): {} evaluations, {:.0} s simulated",
            self.settings,
            self.replicates,
            self.starts,
            self.searches,
            self.evaluations_per_search,
            self.population,
            self.generations,
            self.total_evaluations,
            self.simulated_s
        )
    }
}

/// One search of the sweep.
pub struct Run {
    pub setting: usize,
    pub replicate: usize,
    pub start: Init,
    pub seed: u64,
    pub search: Search,
    /// The evaluation of the search's best parameters.
    pub best: Evaluation,
}

/// A finished sweep.
pub struct Sweep {
    pub settings: Vec<Setting>,
    /// Index of the subject's current chair in `settings`.
    pub current: usize,
    pub budget: Budget,
    /// Every search, setting slowest, then replicate, then start.
    pub runs: Vec<Run>,
}

/// How a chair's plant is made from the subject's and a setting ([`apply`]; tests plant other
/// dependencies).
pub type PlantOf<'a> = &'a (dyn Fn(&PlantParams, &Setting) -> PlantParams + Sync);

/// Re-optimises every setting of `t`, every replicate and start kind (all in parallel) around
/// `base` (the subject's set-up under the scenario `o`, its torque `limits` per joint, N·m), the
/// chair of each setting made by `plant_of` (normally [`apply`]).
pub fn sweep(
    t: &TuneConfig,
    o: &OptimizeConfig,
    base: &Setup,
    limits: &[[f64; 2]],
    plant_of: PlantOf,
) -> Result<Sweep, OptimError> {
    t.validate()?;
    let genome = Genome::new(&base.model, &o.genes)?;
    let (grid, current) = settings(t, &base.plant);
    let budget = Budget::of(t, o, grid.len());
    let setups: Vec<Setup> = grid
        .par_iter()
        .map(|s| {
            Setup::new(
                base.model.clone(),
                plant_of(&base.plant, s),
                o.start_lever_rad,
                o.start_wheel_rate_rad_s,
                limits,
            )
        })
        .collect::<Result<_, _>>()?;
    let ga = crate::optim::ga::GaConfig {
        population: budget.population,
        generations: t.generations,
        stop_window: 0,
        ..o.ga.clone()
    };
    let cm = crate::optim::cmaes::CmaesConfig { max_evaluations: budget.evaluations_per_search, ..o.cmaes.clone() };
    let mut ocfg = o.clone();
    ocfg.ga = ga.clone();
    let tasks: Vec<(usize, usize, usize)> = (0..grid.len())
        .flat_map(|i| (0..t.replicates).flat_map(move |r| (0..t.init.len()).map(move |k| (i, r, k))))
        .collect();
    let runs = tasks
        .par_iter()
        .map(|&(i, r, k)| {
            let st = &setups[i];
            let problem = st.problem(genome.clone(), o);
            let seed = run_seed(t.seed, i, r, k);
            let start = start_points(&ocfg, t.init[k], &genome, &[genome.encode(&st.hand_tuned)], seed);
            let search = Search::new(t.algorithm, seed, ga.clone(), cm.clone(), start);
            let out = run_search(&problem, search, |_| Ok::<(), OptimError>(()))?;
            Ok(Run { setting: i, replicate: r, start: t.init[k], seed, search: out.search, best: out.best })
        })
        .collect::<Result<Vec<Run>, OptimError>>()?;
    Ok(Sweep { settings: grid, current, budget, runs })
}

/// Mean, SD and best (lowest) over replicates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub mean: f64,
    pub sd: f64,
    pub best: f64,
}

impl Spread {
    fn of(v: &[f64]) -> Spread {
        let (mean, sd) = mean_sd(v);
        Spread { mean, sd, best: v.iter().copied().filter(|x| x.is_finite()).fold(f64::NAN, f64::min) }
    }
}

/// One replicate of one setting: the best of its starts.
pub struct Replicate<'s> {
    pub run: &'s Run,
    /// Evaluations of all its starts.
    pub evaluations: usize,
}

/// One setting over its replicates.
#[derive(Debug, Clone, Serialize)]
pub struct SettingSummary {
    pub setting: Setting,
    pub current: bool,
    /// Replicates whose best motion propels the chair through the required cycles.
    pub valid_replicates: usize,
    pub replicates: usize,
    /// The objective minimised (I plus the scenario's terms), in the cost's unit.
    pub objective: Spread,
    /// The criterion I (the cost over distance, without the terms), in the cost's unit.
    pub criterion: Spread,
    /// Means over replicates of the best motions' other costs.
    pub positive_work_per_m: f64,
    pub torque_squared_per_m: f64,
    pub peak_torque_ratio: f64,
    pub cycle_time_s: f64,
    pub push_fraction: f64,
    pub lever_range_rad: f64,
    pub mean_wheel_rate_rad_s: f64,
    pub distance_m: f64,
    /// Evaluations spent on the setting (all replicates and starts).
    pub evaluations: usize,
    /// Objective and I of this setting minus the current chair's, Welch interval at the adjusted
    /// level (None for the current chair or when either is not valid in every replicate).
    pub objective_vs_current: Option<DiffInterval>,
    pub criterion_vs_current: Option<DiffInterval>,
}

impl SettingSummary {
    pub fn valid(&self) -> bool {
        self.valid_replicates == self.replicates
    }
}

/// The verdict of a sweep.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Verdict {
    /// `setting` has the lowest mean objective and its interval against the current chair lies
    /// below zero.
    Better { setting: usize },
    /// No setting is shown better than the current chair: the current chair has the lowest mean,
    /// or the best one's interval includes zero. `best` is the setting of lowest mean.
    NoBetter { best: usize },
    /// The current chair does not propel the chair in every replicate; `setting` is the valid
    /// setting of lowest mean.
    CurrentInvalid { setting: usize },
    /// No setting is valid in every replicate.
    NoneValid,
}

impl Verdict {
    /// The recommended setting (None: keep the current chair, or nothing works).
    pub fn recommended(&self) -> Option<usize> {
        match self {
            Verdict::Better { setting } | Verdict::CurrentInvalid { setting } => Some(*setting),
            _ => None,
        }
    }

    /// The verdict as a sentence.
    pub fn sentence(&self, settings: &[Setting]) -> String {
        let name = |i: usize| describe_setting(&settings[i]);
        match self {
            Verdict::Better { setting } => format!("recommended: {}", name(*setting)),
            Verdict::NoBetter { .. } => "no setting is better than the current chair at this budget".into(),
            Verdict::CurrentInvalid { setting } => {
                format!(
                    "the current chair does not propel the chair in every replicate; recommended: {}",
                    name(*setting)
                )
            }
            Verdict::NoneValid => "no setting propels the chair in every replicate".into(),
        }
    }
}

/// "lever 0.380 m, G 1.36, pivot +0/+0 mm, seat +0 mm".
pub fn describe_setting(s: &Setting) -> String {
    format!(
        "lever {:.3} m, G {:.2}, pivot {:+.0}/{:+.0} mm, seat {:+.0} mm",
        s.lever_length_m,
        s.gear_ratio,
        1e3 * s.pivot_dx_m,
        1e3 * s.pivot_dy_m,
        1e3 * s.seat_dy_m
    )
}

/// The recommendation with its evidence.
#[derive(Debug, Clone, Serialize)]
pub struct Recommendation {
    pub verdict: Verdict,
    /// Confidence before and after the Bonferroni adjustment, and the number of comparisons.
    pub confidence: f64,
    pub adjusted_confidence: f64,
    pub comparisons: usize,
    pub summaries: Vec<SettingSummary>,
}

impl Sweep {
    /// The replicates of setting `i` (best of its starts, by objective).
    pub fn replicates(&self, i: usize) -> Vec<Replicate<'_>> {
        let mut out: Vec<Replicate> = Vec::new();
        for run in self.runs.iter().filter(|r| r.setting == i) {
            let n = run.search.evaluations();
            match out.iter_mut().find(|x| x.run.replicate == run.replicate) {
                Some(x) => {
                    x.evaluations += n;
                    if run.search.best_f < x.run.search.best_f {
                        x.run = run;
                    }
                }
                None => out.push(Replicate { run, evaluations: n }),
            }
        }
        out
    }

    /// Per-setting summaries and the verdict ([`Verdict`]; see the module docs): a replicate is
    /// valid when its best motion meets the objective's `requirements` ([`Evaluation::valid`]: the
    /// distance and the cycles, no guard in its fitness); `confidence` is the level before the
    /// adjustment.
    pub fn recommend(&self, requirements: &ObjectiveConfig, confidence: f64) -> Recommendation {
        let reps: Vec<Vec<Replicate>> = (0..self.settings.len()).map(|i| self.replicates(i)).collect();
        let values = |i: usize, f: &dyn Fn(&Replicate) -> f64| reps[i].iter().map(f).collect::<Vec<f64>>();
        let objective = |i: usize| values(i, &|r| r.run.search.best_f);
        let criterion = |i: usize| values(i, &|r| r.run.best.criterion);
        let mean = |i: usize, f: &dyn Fn(&Evaluation) -> f64| mean_sd(&values(i, &|r| f(&r.run.best))).0;
        let valid: Vec<usize> = (0..self.settings.len())
            .map(|i| reps[i].iter().filter(|r| r.run.best.valid(requirements)).count())
            .collect();
        let all_valid = |i: usize| valid[i] == reps[i].len() && !reps[i].is_empty();
        let c = self.current;
        let comparisons = (0..self.settings.len()).filter(|&i| i != c && all_valid(i)).count().max(1);
        let adjusted = 1.0 - (1.0 - confidence) / comparisons as f64;
        let summaries: Vec<SettingSummary> = (0..self.settings.len())
            .map(|i| {
                let vs = |f: &dyn Fn(usize) -> Vec<f64>| {
                    (i != c && all_valid(i) && all_valid(c)).then(|| welch_interval(&f(i), &f(c), adjusted)).flatten()
                };
                SettingSummary {
                    setting: self.settings[i],
                    current: i == c,
                    valid_replicates: valid[i],
                    replicates: reps[i].len(),
                    objective: Spread::of(&objective(i)),
                    criterion: Spread::of(&criterion(i)),
                    positive_work_per_m: mean(i, &|e| e.work_positive_j / e.distance_m),
                    torque_squared_per_m: mean(i, &|e| e.torque_squared / e.distance_m),
                    peak_torque_ratio: mean(i, &|e| e.peak_torque_ratio),
                    cycle_time_s: mean(i, &|e| e.cycle_time_s),
                    push_fraction: mean(i, &|e| e.push_fraction),
                    lever_range_rad: mean(i, &|e| e.lever_max_rad - e.lever_min_rad),
                    mean_wheel_rate_rad_s: mean(i, &|e| e.mean_wheel_rate_rad_s),
                    distance_m: mean(i, &|e| e.distance_m),
                    evaluations: reps[i].iter().map(|r| r.evaluations).sum(),
                    objective_vs_current: vs(&objective),
                    criterion_vs_current: vs(&criterion),
                }
            })
            .collect();
        let best = (0..self.settings.len())
            .filter(|&i| all_valid(i))
            .min_by(|&a, &b| summaries[a].objective.mean.total_cmp(&summaries[b].objective.mean).then(a.cmp(&b)));
        let verdict = match best {
            None => Verdict::NoneValid,
            Some(b) if !all_valid(c) => Verdict::CurrentInvalid { setting: b },
            Some(b) if b == c => Verdict::NoBetter { best: b },
            Some(b) => match &summaries[b].objective_vs_current {
                Some(d) if d.hi < 0.0 => Verdict::Better { setting: b },
                _ => Verdict::NoBetter { best: b },
            },
        };
        Recommendation { verdict, confidence, adjusted_confidence: adjusted, comparisons, summaries }
    }
}

/// The settings table: one row per setting (see the tune stage's docs for the columns).
pub fn settings_table(rec: &Recommendation) -> Table {
    let s = &rec.summaries;
    let mut t = Table::new("wheelchair settings");
    let f = |g: &dyn Fn(&SettingSummary) -> f64| s.iter().map(g).collect::<Vec<f64>>();
    let int = |g: &dyn Fn(&SettingSummary) -> i64| s.iter().map(g).collect::<Vec<i64>>();
    let nan = f64::NAN;
    // Columns of equal length by construction: adding them cannot fail.
    let _ = t.add_int("setting", (0..s.len() as i64).collect());
    for (d, (key, _)) in DIMENSIONS.iter().enumerate() {
        let _ = t.add_float(key, f(&|r| r.setting.values()[d]));
    }
    let _ = t.add_int("current", int(&|r| i64::from(r.current)));
    let _ = t.add_int("replicates", int(&|r| r.replicates as i64));
    let _ = t.add_int("valid_replicates", int(&|r| r.valid_replicates as i64));
    let _ = t.add_int("valid", int(&|r| i64::from(r.valid())));
    for (name, g) in [
        ("objective", &(|r: &SettingSummary| r.objective) as &dyn Fn(&SettingSummary) -> Spread),
        ("criterion", &|r: &SettingSummary| r.criterion),
    ] {
        let _ = t.add_float(&format!("{name}_mean"), f(&|r| g(r).mean));
        let _ = t.add_float(&format!("{name}_sd"), f(&|r| g(r).sd));
        let _ = t.add_float(&format!("{name}_best"), f(&|r| g(r).best));
    }
    for (name, g) in [
        (
            "objective",
            &(|r: &SettingSummary| r.objective_vs_current) as &dyn Fn(&SettingSummary) -> Option<DiffInterval>,
        ),
        ("criterion", &|r: &SettingSummary| r.criterion_vs_current),
    ] {
        let _ = t.add_float(&format!("{name}_diff"), f(&|r| g(r).map_or(nan, |d| d.diff)));
        let _ = t.add_float(&format!("{name}_diff_lo"), f(&|r| g(r).map_or(nan, |d| d.lo)));
        let _ = t.add_float(&format!("{name}_diff_hi"), f(&|r| g(r).map_or(nan, |d| d.hi)));
    }
    let _ = t.add_float("positive_work_j_per_m", f(&|r| r.positive_work_per_m));
    let _ = t.add_float("torque_squared_per_m", f(&|r| r.torque_squared_per_m));
    let _ = t.add_float("peak_torque_ratio", f(&|r| r.peak_torque_ratio));
    let _ = t.add_float("cycle_time_s", f(&|r| r.cycle_time_s));
    let _ = t.add_float("push_fraction", f(&|r| r.push_fraction));
    let _ = t.add_float("lever_range_rad", f(&|r| r.lever_range_rad));
    let _ = t.add_float("mean_wheel_rate_rad_s", f(&|r| r.mean_wheel_rate_rad_s));
    let _ = t.add_float("distance_m", f(&|r| r.distance_m));
    let _ = t.add_int("evaluations", int(&|r| r.evaluations as i64));
    let rec_i = rec.verdict.recommended();
    let _ = t.add_int("recommended", (0..s.len()).map(|i| i64::from(Some(i) == rec_i)).collect());
    t
}

/// The replicates table: one row per search (setting, replicate, start, seed, evaluations, the
/// objective and I of its best, and whether it is its replicate's best).
pub fn runs_table(sweep: &Sweep) -> Table {
    let mut t = Table::new("tuning searches");
    let r = &sweep.runs;
    // Each setting's replicates once; a run is chosen when it is its replicate's best.
    let best: Vec<*const Run> =
        (0..sweep.settings.len()).flat_map(|i| sweep.replicates(i).into_iter().map(|p| p.run as *const Run)).collect();
    let chosen: Vec<bool> = r.iter().map(|x| best.contains(&(x as *const Run))).collect();
    let _ = t.add_int("setting", r.iter().map(|x| x.setting as i64).collect());
    let _ = t.add_int("replicate", r.iter().map(|x| x.replicate as i64).collect());
    let _ = t.add_text("start", r.iter().map(|x| x.start.name().to_string()).collect());
    // Seeds are u64; the table keeps their decimal text so none is cut.
    let _ = t.add_text("seed", r.iter().map(|x| x.seed.to_string()).collect());
    let _ = t.add_int("evaluations", r.iter().map(|x| x.search.evaluations() as i64).collect());
    let _ = t.add_float("objective", r.iter().map(|x| x.search.best_f).collect());
    let _ = t.add_float("criterion", r.iter().map(|x| x.best.criterion).collect());
    let _ = t.add_float("peak_torque_ratio", r.iter().map(|x| x.best.peak_torque_ratio).collect());
    let _ = t.add_float("cycle_time_s", r.iter().map(|x| x.best.cycle_time_s).collect());
    let _ = t.add_int("replicate_best", chosen.iter().map(|c| i64::from(*c)).collect());
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_and_list_give_the_settings_in_order_and_apply_to_the_plant() {
        let plant = PlantParams { lever_length_m: 0.38, gear_ratio: 1.0, ..Default::default() };
        let cfg = TuneConfig { lever_length_m: vec![0.3, 0.4], gear_ratio: vec![1.0, 1.5], ..Default::default() };
        let (g, cur) = settings(&cfg, &plant);
        let got: Vec<(f64, f64)> = g.iter().map(|s| (s.lever_length_m, s.gear_ratio)).collect();
        // The grid, then the subject's own chair (0.38 m, G 1), which the grid lacks.
        assert_eq!(got, vec![(0.3, 1.0), (0.3, 1.5), (0.4, 1.0), (0.4, 1.5), (0.38, 1.0)]);
        assert_eq!(cur, 4);
        let with = TuneConfig { lever_length_m: vec![0.38, 0.4], ..Default::default() };
        assert_eq!(
            settings(&with, &plant),
            (vec![Setting::current(&plant), Setting { lever_length_m: 0.4, ..Setting::current(&plant) }], 0),
            "the current chair is in the grid already"
        );
        assert_eq!(settings(&TuneConfig::default(), &plant).0.len(), 1, "empty grid = the subject's chair");
        let seat = TuneConfig { seat_dy_m: vec![-0.02, 0.0, 0.02], pivot_dx_m: vec![0.0, 0.05], ..Default::default() };
        let (g, cur) = settings(&seat, &plant);
        assert_eq!(g.len(), 6);
        assert_eq!((g[1].pivot_dx_m, g[1].seat_dy_m), (0.0, 0.0), "seat varies fastest");
        assert_eq!(cur, 1);
        let list = TuneConfig {
            settings: vec![
                SettingSpec { gear_ratio: Some(2.0), ..Default::default() },
                SettingSpec {
                    lever_length_m: Some(0.45),
                    pivot_dy_m: Some(0.02),
                    seat_dy_m: Some(0.05),
                    ..Default::default()
                },
            ],
            ..Default::default()
        };
        let (l, cur) = settings(&list, &plant);
        assert_eq!((l[0].lever_length_m, l[0].gear_ratio), (0.38, 2.0));
        assert_eq!((l[1].lever_length_m, l[1].pivot_dy_m), (0.45, 0.02));
        assert_eq!(cur, 2, "the current chair is added after the list");
        let p = apply(&plant, &l[1]);
        assert_eq!(p.lever_com_m, 0.225);
        assert!((p.lever_inertia_kgm2 - p.lever_mass_kg * 0.45f64.powi(2) / 3.0).abs() < 1e-15, "uniform rod m L²/3");
        // Pivots up 20 mm, seat up 50 mm: relative to the body the pivots are 30 mm lower.
        assert!((p.pivot_m[0][1] - (plant.pivot_m[0][1] - 0.03)).abs() < 1e-15);
        assert!((p.pivot_m[1][1] - (plant.pivot_m[1][1] - 0.03)).abs() < 1e-15);
        // The current setting leaves the plant as it is (a lever that is not a uniform rod stays).
        let odd = PlantParams { lever_inertia_kgm2: 0.123, ..plant.clone() };
        assert_eq!(apply(&odd, &Setting::current(&odd)), odd);
        assert!(TuneConfig { lever_length_m: vec![0.3], ..list.clone() }.validate().is_err());
        assert!(TuneConfig { lever_length_m: vec![2.0], ..Default::default() }.validate().is_err());
        assert!(TuneConfig { replicates: 1, ..Default::default() }.validate().is_err());
        let seeds: std::collections::BTreeSet<u64> =
            (0..4).flat_map(|i| (0..3).flat_map(move |r| (0..2).map(move |k| run_seed(1, i, r, k)))).collect();
        assert_eq!(seeds.len(), 24, "every run has its own seed");
    }

    /// The verdict from given replicate results (searches not run: each run's best fitness is
    /// set): a clear improvement is recommended, the same improvement with a large spread is not,
    /// the current chair's own best mean is "no better", invalid replicates exclude a setting.
    #[test]
    fn the_verdict_follows_the_interval_against_the_current_chair() {
        let s =
            |l: f64| Setting { lever_length_m: l, gear_ratio: 1.0, pivot_dx_m: 0.0, pivot_dy_m: 0.0, seat_dy_m: 0.0 };
        let eval = Evaluation {
            fitness: 0.0,
            criterion: 0.0,
            distance_m: 1.0,
            work_abs_j: 1.0,
            work_positive_j: 1.0,
            torque_squared: 1.0,
            cycles: 2,
            lever_min_rad: -0.5,
            lever_max_rad: 0.1,
            cycle_time_s: 0.9,
            push_fraction: 0.47,
            mean_wheel_rate_rad_s: 2.0,
            peak_torque_ratio: 0.8,
            peak_torque_joint: Some(3),
            diverged: false,
        };
        let sweep = |values: &[[f64; 3]]| Sweep {
            settings: (0..values.len()).map(|i| s(0.3 + 0.05 * i as f64)).collect(),
            current: 0,
            budget: Budget::of(&TuneConfig::default(), &OptimizeConfig::default(), values.len()),
            runs: values
                .iter()
                .enumerate()
                .flat_map(|(i, v)| {
                    v.iter().enumerate().map(move |(r, f)| {
                        let mut search = Search::new(
                            Algorithm::Ga,
                            run_seed(1, i, r, 0),
                            Default::default(),
                            Default::default(),
                            Vec::new(),
                        );
                        search.best_f = *f;
                        Run {
                            setting: i,
                            replicate: r,
                            start: Init::HandTuned,
                            seed: 0,
                            search,
                            best: Evaluation { criterion: *f, fitness: *f, ..eval },
                        }
                    })
                })
                .collect(),
        };
        let penalty = &ObjectiveConfig::default();
        // Setting 1 is 10 % better with a spread of 1 %; setting 2 worse.
        let r = sweep(&[[100.0, 101.0, 99.0], [90.0, 91.0, 89.0], [120.0, 121.0, 119.0]]).recommend(penalty, 0.95);
        assert_eq!(r.verdict, Verdict::Better { setting: 1 });
        assert_eq!(r.comparisons, 2);
        assert!((r.adjusted_confidence - 0.975).abs() < 1e-15);
        let d = r.summaries[1].objective_vs_current.unwrap();
        // Welch with equal SDs 1 and n = 3: se = √(2/3), df = 4, t(0.9875, 4) = 3.4954 (scipy).
        assert!((d.diff + 10.0).abs() < 1e-12 && (d.df - 4.0).abs() < 1e-12, "{d:?}");
        assert!((d.t - 3.495_405_932_516_441_7).abs() < 1e-9, "{d:?}");
        assert_eq!(r.summaries[1].objective.best, 89.0);
        assert!((r.summaries[1].objective.sd - 1.0).abs() < 1e-12);
        // The same means with a spread of 10: the interval holds zero.
        let r = sweep(&[[100.0, 110.0, 90.0], [90.0, 100.0, 80.0], [120.0, 121.0, 119.0]]).recommend(penalty, 0.95);
        assert_eq!(r.verdict, Verdict::NoBetter { best: 1 });
        // The current chair best: no better setting.
        let r = sweep(&[[80.0, 81.0, 79.0], [90.0, 91.0, 89.0]]).recommend(penalty, 0.95);
        assert_eq!(r.verdict, Verdict::NoBetter { best: 0 });
        // A setting with one failed replicate is not a candidate.
        let r = sweep(&[[100.0, 101.0, 99.0], [90.0, 2e5, 89.0], [95.0, 96.0, 94.0]]).recommend(penalty, 0.95);
        assert_eq!(r.summaries[1].valid_replicates, 2);
        assert_eq!(r.verdict, Verdict::Better { setting: 2 });
        let r = sweep(&[[2e5, 101.0, 99.0], [90.0, 91.0, 89.0]]).recommend(penalty, 0.95);
        assert_eq!(r.verdict, Verdict::CurrentInvalid { setting: 1 });
        let r = sweep(&[[2e5, 101.0, 99.0], [2e5, 91.0, 89.0]]).recommend(penalty, 0.95);
        assert_eq!(r.verdict, Verdict::NoneValid);
        let t = settings_table(&sweep(&[[100.0, 101.0, 99.0], [90.0, 91.0, 89.0]]).recommend(penalty, 0.95));
        assert_eq!(t.n_rows(), 2);
    }

    /// A planted optimum. The chair's response to lever length is replaced by a known term: the
    /// rolling resistance grows by `k` per squared grid step away from L* = 0.295 m (two steps
    /// below the subject's 0.375 m), so the true ranking is known. The sweep must recommend L*
    /// or a neighbour with an interval below zero; with k = 0 every setting is the same chair and
    /// any difference is search noise: the verdict must be "no setting is better".
    #[test]
    fn a_planted_optimum_is_found_and_equal_chairs_give_no_recommendation() {
        use crate::sim::chair::sample_seating;
        let (model, plant) = sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut o = OptimizeConfig { horizon_s: 0.5, ..Default::default() };
        o.ga.population = 8;
        let n = model.nq();
        let limits = vec![[-25.0, 25.0]; n];
        let base = Setup::new(model, plant, o.start_lever_rad, 0.0, &limits).unwrap();
        let t = TuneConfig {
            lever_length_m: vec![0.295, 0.335, 0.375, 0.415],
            replicates: 3,
            generations: 6,
            ..Default::default()
        };
        let (l_star, step) = (0.295, 0.04);
        let run = |k: f64| {
            let planted = move |p: &PlantParams, s: &Setting| {
                let mut q = p.clone();
                q.rolling_coeff += k * ((s.lever_length_m - l_star) / step).powi(2);
                q
            };
            let sw = sweep(&t, &o, &base, &limits, &planted).unwrap();
            let rec = sw.recommend(&o.objective, 0.95);
            (sw, rec)
        };
        let (sw, rec) = run(0.05);
        assert_eq!(sw.current, 2);
        let means: Vec<(f64, f64)> = rec.summaries.iter().map(|s| (s.objective.mean, s.objective.sd)).collect();
        let Verdict::Better { setting } = rec.verdict else { panic!("{:?}: {means:?}", rec.verdict) };
        assert!((sw.settings[setting].lever_length_m - l_star).abs() <= step + 1e-9, "{setting}: {means:?}");
        // Equal budgets: every setting spent the same evaluations, all planned.
        let evals: Vec<usize> = rec.summaries.iter().map(|s| s.evaluations).collect();
        assert!(evals.iter().all(|e| *e == 3 * (8 + 6 * (8 - 2))), "{evals:?}");
        assert_eq!(evals.iter().sum::<usize>(), sw.budget.total_evaluations);
        let (_, rec0) = run(0.0);
        let means0: Vec<(f64, f64)> = rec0.summaries.iter().map(|s| (s.objective.mean, s.objective.sd)).collect();
        assert!(matches!(rec0.verdict, Verdict::NoBetter { .. }), "{:?}: {means0:?}", rec0.verdict);
        eprintln!("planted: {means:?} -> {:?}; equal chairs: {means0:?} -> {:?}", rec.verdict, rec0.verdict);
    }
}
