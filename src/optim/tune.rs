//! Virtual wheelchair fitting: for every chair setting of the `[tune]` grid (lever length × gear
//! ratio × pivot position: the cartesian product of the lists; an empty list keeps the subject's
//! value) the controller is re-optimised for that chair (the subject's own chair is added unless
//! `include_current = false`), and the settings are compared by the optimizer's criterion (energy
//! per distance, J/m, by default) and the other costs; the setting with the lowest criterion among
//! those that propel the chair through the required cycles is recommended ([`recommend`]).
//!
//! Each setting's search is warm-started from its neighbour, the subject's own chair: the GA's
//! initial population holds the subject's best parameters and the hand-tuned set built for the
//! new chair, the rest spread around the first by `init_spread`. The genes, objective, limits,
//! horizon and GA settings are the `[optimize]` ones, with `generations` from `[tune]`. Settings
//! run in parallel (rayon), each with the seed `seed + index`, so the sweep is reproducible
//! whatever the thread count.

use super::config::{Init, OptimizeConfig};
use super::genome::Genome;
use super::problem::Evaluation;
use super::setup::{Setup, run_search, start_points};
use super::{Algorithm, OptimError, Search};
use crate::settings::SettingError;
use crate::sim::plant::PlantParams;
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
    /// An explicit list of settings instead of the grid (`[[tune.settings]]` tables with any of
    /// `lever_length_m`, `gear_ratio`, `pivot_dx_m`, `pivot_dy_m`; a missing key keeps the
    /// subject's value). Not together with the grid lists.
    pub settings: Vec<SettingSpec>,
    /// Search per setting (default "ga").
    pub algorithm: Algorithm,
    /// GA generations per setting (default 30; the population is `[optimize.ga] population`).
    pub generations: usize,
    /// SD of the warm-started population around the neighbour's best, unit-cube units (default 0.03).
    pub init_spread: f64,
    /// Base seed (default 1); setting i uses seed + i.
    pub seed: u64,
    /// Add the subject's own chair to the settings when it is not among them (default true), so
    /// the recommendation is compared with the current chair re-optimised on the same budget.
    pub include_current: bool,
    /// The optimize scenario the settings are compared under (its plant, objective, limits and
    /// search settings; warm-started from its best) (default "measured": the experiment's
    /// conditions; one of `[optimize] scenarios`).
    pub scenario: String,
}

impl Default for TuneConfig {
    fn default() -> Self {
        TuneConfig {
            lever_length_m: Vec::new(),
            gear_ratio: Vec::new(),
            pivot_dx_m: Vec::new(),
            pivot_dy_m: Vec::new(),
            settings: Vec::new(),
            algorithm: Algorithm::Ga,
            generations: 30,
            init_spread: 0.03,
            seed: 1,
            include_current: true,
            scenario: "measured".into(),
        }
    }
}

impl TuneConfig {
    /// Checks the section; the error names the key (`tune.<key>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        let check = |k: &str, v: &[f64], lo: f64, hi: f64| {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= lo && **x <= hi)) {
                return Err(SettingError::new(format!("tune.{k}"), format!("{x} must be within {lo}..{hi}")));
            }
            Ok(())
        };
        check("lever_length_m", &self.lever_length_m, 0.1, 1.0)?;
        check("gear_ratio", &self.gear_ratio, 0.05, 20.0)?;
        check("pivot_dx_m", &self.pivot_dx_m, -0.3, 0.3)?;
        check("pivot_dy_m", &self.pivot_dy_m, -0.3, 0.3)?;
        for (i, e) in self.settings.iter().enumerate() {
            let opt = |v: Option<f64>| v.map(|x| vec![x]).unwrap_or_default();
            check(&format!("settings[{i}].lever_length_m"), &opt(e.lever_length_m), 0.1, 1.0)?;
            check(&format!("settings[{i}].gear_ratio"), &opt(e.gear_ratio), 0.05, 20.0)?;
            check(&format!("settings[{i}].pivot_dx_m"), &opt(e.pivot_dx_m), -0.3, 0.3)?;
            check(&format!("settings[{i}].pivot_dy_m"), &opt(e.pivot_dy_m), -0.3, 0.3)?;
        }
        let grid = [&self.lever_length_m, &self.gear_ratio, &self.pivot_dx_m, &self.pivot_dy_m];
        if !self.settings.is_empty() && grid.iter().any(|v| !v.is_empty()) {
            return Err(SettingError::new(
                "tune.settings",
                "give either the grid lists (lever_length_m, gear_ratio, pivot_dx_m, pivot_dy_m) or \
                 [[tune.settings]], not both",
            ));
        }
        if self.generations > 100_000 {
            return Err(SettingError::new("tune.generations", "must be <= 100000"));
        }
        if !(self.init_spread.is_finite() && (0.0..=1.0).contains(&self.init_spread)) {
            return Err(SettingError::new("tune.init_spread", format!("{} must be within 0..1", self.init_spread)));
        }
        Ok(())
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
}

/// One chair setting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Setting {
    pub lever_length_m: f64,
    pub gear_ratio: f64,
    pub pivot_dx_m: f64,
    pub pivot_dy_m: f64,
}

/// The settings of `cfg` around a plant: the explicit list, else the grid (lever length slowest,
/// then gear ratio, pivot dx, pivot dy); then, with `include_current`, the plant's own setting
/// when it is not among them.
pub fn settings(cfg: &TuneConfig, plant: &PlantParams) -> Vec<Setting> {
    let mut out = listed_settings(cfg, plant);
    let current = Setting {
        lever_length_m: plant.lever_length_m,
        gear_ratio: plant.gear_ratio,
        pivot_dx_m: 0.0,
        pivot_dy_m: 0.0,
    };
    if cfg.include_current && !out.iter().any(|s| is_current(s, plant)) {
        out.push(current);
    }
    out
}

/// True for the plant's own setting.
pub fn is_current(s: &Setting, plant: &PlantParams) -> bool {
    (s.lever_length_m - plant.lever_length_m).abs() < 1e-9
        && (s.gear_ratio - plant.gear_ratio).abs() < 1e-12
        && s.pivot_dx_m == 0.0
        && s.pivot_dy_m == 0.0
}

fn listed_settings(cfg: &TuneConfig, plant: &PlantParams) -> Vec<Setting> {
    if !cfg.settings.is_empty() {
        return cfg
            .settings
            .iter()
            .map(|e| Setting {
                lever_length_m: e.lever_length_m.unwrap_or(plant.lever_length_m),
                gear_ratio: e.gear_ratio.unwrap_or(plant.gear_ratio),
                pivot_dx_m: e.pivot_dx_m.unwrap_or(0.0),
                pivot_dy_m: e.pivot_dy_m.unwrap_or(0.0),
            })
            .collect();
    }
    let or = |v: &[f64], d: f64| if v.is_empty() { vec![d] } else { v.to_vec() };
    let mut out = Vec::new();
    for &l in &or(&cfg.lever_length_m, plant.lever_length_m) {
        for &g in &or(&cfg.gear_ratio, plant.gear_ratio) {
            for &dx in &or(&cfg.pivot_dx_m, 0.0) {
                for &dy in &or(&cfg.pivot_dy_m, 0.0) {
                    out.push(Setting { lever_length_m: l, gear_ratio: g, pivot_dx_m: dx, pivot_dy_m: dy });
                }
            }
        }
    }
    out
}

/// The plant of a setting: lever length (centre of mass at half, inertia of a uniform rod), gear
/// ratio and pivots shifted.
pub fn apply(plant: &PlantParams, s: &Setting) -> PlantParams {
    let mut p = plant.clone();
    crate::sim::chair::set_rod_levers(&mut p, s.lever_length_m);
    p.gear_ratio = s.gear_ratio;
    for pv in p.pivot_m.iter_mut() {
        pv[0] += s.pivot_dx_m;
        pv[1] += s.pivot_dy_m;
    }
    p
}

/// One setting's result.
pub struct SettingResult {
    pub setting: Setting,
    pub search: Search,
    pub best: Evaluation,
}

/// Re-optimises every setting of `t` (in parallel) around `base` (the subject's set-up, its
/// torque `limits` per joint, N·m), warm-started from `neighbour` (the unit vector of the subject's
/// best parameters); the genes, objective, horizon and GA/CMA-ES settings are `o`'s.
pub fn sweep(
    t: &TuneConfig,
    o: &OptimizeConfig,
    base: &Setup,
    limits: &[[f64; 2]],
    neighbour: &[f64],
) -> Result<Vec<SettingResult>, OptimError> {
    let genome = Genome::new(&base.model, &o.genes)?;
    if neighbour.len() != genome.len() {
        return Err(OptimError::GeneCount { best: neighbour.len(), genes: genome.len() });
    }
    let grid = settings(t, &base.plant);
    grid.par_iter()
        .enumerate()
        .map(|(i, s)| {
            let st = Setup::new(
                base.model.clone(),
                apply(&base.plant, s),
                o.start_lever_rad,
                o.start_wheel_rate_rad_s,
                limits,
            )?;
            let problem = st.problem(genome.clone(), o);
            let seed = t.seed.wrapping_add(i as u64);
            let mut ocfg = o.clone();
            ocfg.init_spread = t.init_spread;
            let seeds = vec![neighbour.to_vec(), genome.encode(&st.hand_tuned)];
            let start = start_points(&ocfg, Init::HandTuned, &genome, &seeds, seed);
            let ga = crate::optim::ga::GaConfig { generations: t.generations, ..o.ga.clone() };
            let cm = crate::optim::cmaes::CmaesConfig {
                max_evaluations: if o.cmaes.max_evaluations > 0 {
                    o.cmaes.max_evaluations
                } else {
                    ga.population * (ga.generations + 1)
                },
                ..o.cmaes.clone()
            };
            let search = Search::new(t.algorithm, seed, ga, cm, start);
            let out = run_search(&problem, search, |_| Ok::<(), OptimError>(()))?;
            Ok(SettingResult { setting: *s, search: out.search, best: out.best })
        })
        .collect()
}

/// Index of the recommended setting: the lowest fitness among valid ones (fitness below the
/// objective's penalty); None when no setting propels the chair.
pub fn recommend(results: &[SettingResult], penalty: f64) -> Option<usize> {
    (0..results.len())
        .filter(|&i| results[i].search.best_f < penalty)
        .min_by(|&a, &b| results[a].search.best_f.total_cmp(&results[b].search.best_f).then(a.cmp(&b)))
}

/// The settings table.
pub fn settings_table(results: &[SettingResult], recommended: Option<usize>, penalty: f64) -> Table {
    let mut t = Table::new("wheelchair settings");
    let f = |g: &dyn Fn(&SettingResult) -> f64| results.iter().map(g).collect::<Vec<f64>>();
    let _ = t.add_int("setting", (0..results.len() as i64).collect());
    let _ = t.add_float("lever_length_m", f(&|r| r.setting.lever_length_m));
    let _ = t.add_float("gear_ratio", f(&|r| r.setting.gear_ratio));
    let _ = t.add_float("pivot_dx_m", f(&|r| r.setting.pivot_dx_m));
    let _ = t.add_float("pivot_dy_m", f(&|r| r.setting.pivot_dy_m));
    let _ = t.add_float("criterion", f(&|r| r.best.criterion));
    let _ = t.add_float("fitness", f(&|r| r.search.best_f));
    let _ = t.add_int("valid", results.iter().map(|r| i64::from(r.search.best_f < penalty)).collect());
    let _ = t.add_float("distance_m", f(&|r| r.best.distance_m));
    let _ = t.add_float("work_abs_j", f(&|r| r.best.work_abs_j));
    let _ = t.add_float("work_positive_j", f(&|r| r.best.work_positive_j));
    let _ = t.add_float("torque_squared", f(&|r| r.best.torque_squared));
    let _ = t.add_int("cycles", results.iter().map(|r| r.best.cycles as i64).collect());
    let _ = t.add_float("lever_min_rad", f(&|r| r.best.lever_min_rad));
    let _ = t.add_float("lever_max_rad", f(&|r| r.best.lever_max_rad));
    let _ = t.add_int("evaluations", results.iter().map(|r| r.search.evaluations() as i64).collect());
    let _ = t.add_int("recommended", (0..results.len()).map(|i| i64::from(Some(i) == recommended)).collect());
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_and_list_give_the_settings_in_order_and_apply_to_the_plant() {
        let plant = PlantParams { lever_length_m: 0.38, gear_ratio: 1.0, ..Default::default() };
        let cfg = TuneConfig { lever_length_m: vec![0.3, 0.4], gear_ratio: vec![1.0, 1.5], ..Default::default() };
        let g = settings(&cfg, &plant);
        let got: Vec<(f64, f64)> = g.iter().map(|s| (s.lever_length_m, s.gear_ratio)).collect();
        // The grid, then the subject's own chair (0.38 m, G 1), which the grid lacks.
        assert_eq!(got, vec![(0.3, 1.0), (0.3, 1.5), (0.4, 1.0), (0.4, 1.5), (0.38, 1.0)]);
        assert_eq!(settings(&TuneConfig { include_current: false, ..cfg.clone() }, &plant).len(), 4);
        let with = TuneConfig { lever_length_m: vec![0.38, 0.4], ..Default::default() };
        assert_eq!(settings(&with, &plant).len(), 2, "the current chair is in the grid already");
        assert_eq!(settings(&TuneConfig::default(), &plant).len(), 1, "empty grid = the subject's chair");
        let list = TuneConfig {
            settings: vec![
                SettingSpec { gear_ratio: Some(2.0), ..Default::default() },
                SettingSpec { lever_length_m: Some(0.45), pivot_dy_m: Some(0.02), ..Default::default() },
            ],
            ..Default::default()
        };
        let l = settings(&TuneConfig { include_current: false, ..list.clone() }, &plant);
        assert_eq!((l[0].lever_length_m, l[0].gear_ratio), (0.38, 2.0));
        assert_eq!((l[1].lever_length_m, l[1].pivot_dy_m), (0.45, 0.02));
        let p = apply(&plant, &l[1]);
        assert_eq!(p.lever_com_m, 0.225);
        assert!((p.lever_inertia_kgm2 - p.lever_mass_kg * 0.45f64.powi(2) / 3.0).abs() < 1e-15, "uniform rod m L²/3");
        assert_eq!(p.pivot_m[0][1], plant.pivot_m[0][1] + 0.02);
        assert_eq!(p.pivot_m[1][1], plant.pivot_m[1][1] + 0.02);
        assert!(TuneConfig { lever_length_m: vec![0.3], ..list.clone() }.validate().is_err());
        assert!(TuneConfig { lever_length_m: vec![2.0], ..Default::default() }.validate().is_err());
    }
}
