//! The optimizer's genes: the controller parameters of the paper's section III.C (τ1, τ2, δ, k, c,
//! p per phase and joint) and, optionally, the two phase-switch angles, mapped to and from the unit
//! hypercube [0, 1]^d the search algorithms work in.
//!
//! Each gene has bounds [lo, hi] and a scale: `linear` (x = lo + u (hi − lo)) or `log`
//! (x = lo (hi/lo)^u, both bounds of one sign: a log-uniform magnitude). τ1, τ2 and δ are positive
//! and log-scaled; k and c are negative feedback gains (stiffness, damping: the hand-tuned set
//! has k = −60 for the shoulder but −3 for the wrist), log-scaled in magnitude by default; p is
//! linear (it takes both signs). Bounds are the same for every joint and phase.
//!
//! With `mirror_arms` (default) one set of genes serves a joint of both arms: a joint named
//! `<base>_l` takes the genes of `<base>_r` (the two-arm model's left arm is the right arm's mirror
//! image, so equal angles are mirror-image postures); otherwise every joint has its own genes.
//! Gene order: push phase [slot 0: τ1, τ2, δ, k, c, p; slot 1: ...], then recovery phase, then the
//! switch angles (push_at, recovery_at) when optimised. Units: s, 1, 1/rad (N·m/rad with gain 1),
//! s/rad, 1, rad.

use super::OptimError;
use crate::model::Model;
use crate::settings::SettingError;
use crate::sim::controller::{ControllerParams, PhaseParams, PhaseSwitch};
use serde::{Deserialize, Serialize};

/// Scale of one gene's range.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    Linear,
    Log,
}

/// Bounds and scale of one kind of gene.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GeneRange {
    pub lo: f64,
    pub hi: f64,
    pub scale: Scale,
}

impl GeneRange {
    const fn new(lo: f64, hi: f64, scale: Scale) -> Self {
        GeneRange { lo, hi, scale }
    }

    /// Unit coordinate `u` (clamped to [0, 1]) to the parameter value.
    pub fn decode(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self.scale {
            Scale::Linear => self.lo + u * (self.hi - self.lo),
            Scale::Log => self.lo * (self.hi / self.lo).powf(u),
        }
    }

    /// Parameter value to its unit coordinate, clamped to [0, 1] (values outside the bounds go to
    /// the nearer bound).
    pub fn encode(&self, x: f64) -> f64 {
        let u = match self.scale {
            Scale::Linear => (x - self.lo) / (self.hi - self.lo),
            Scale::Log => {
                let r = x / self.lo;
                if r > 0.0 { r.ln() / (self.hi / self.lo).ln() } else { 0.0 }
            }
        };
        if u.is_finite() { u.clamp(0.0, 1.0) } else { 0.0 }
    }

    /// Checks the range under the pipeline.toml key `key`.
    fn validate(&self, key: &str) -> Result<(), SettingError> {
        if !(self.lo.is_finite() && self.hi.is_finite() && self.lo < self.hi) {
            return Err(SettingError::new(
                key,
                format!("lo = {} and hi = {} must be finite with lo < hi", self.lo, self.hi),
            ));
        }
        if self.scale == Scale::Log && self.lo * self.hi <= 0.0 {
            return Err(SettingError::new(
                key,
                format!("a log scale needs lo and hi of one sign, not zero ({}, {})", self.lo, self.hi),
            ));
        }
        Ok(())
    }
}

/// The `[optimize.genes]` section: bounds of every kind of gene.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GeneConfig {
    /// τ1 and τ2, s (default 0.005 .. 0.5, log).
    pub tau_s: GeneRange,
    /// δ, mutual inhibition (default 0.05 .. 5, log).
    pub delta: GeneRange,
    /// k, proportional feedback, 1/rad (N·m/rad with gain 1; default −300 .. −0.1, log magnitude).
    pub k: GeneRange,
    /// c, derivative feedback, s/rad (default −20 .. −0.005, log magnitude).
    pub c: GeneRange,
    /// p, stationary signal (default −300 .. 300, linear).
    pub p: GeneRange,
    /// Optimise the phase-switch lever angles too (default true).
    pub optimize_switch: bool,
    /// Lever angle where the push starts, rad (default −1.2 .. 0, linear; propel's convention,
    /// positive = handle forward). Wide enough for the paper's Fig. 5 motion, −5°…55° in its
    /// convention (positive = backward: [`crate::paper::paper_lever_deg`]), i.e. θ from −0.96 to
    /// +0.09 rad, and for the sample's measured ±16°.
    pub push_at_rad: GeneRange,
    /// Lever angle where the recovery starts, rad (default −0.6 .. 0.9, linear).
    pub recovery_at_rad: GeneRange,
    /// One gene set for both arms (default true; see the module docs).
    pub mirror_arms: bool,
}

impl Default for GeneConfig {
    fn default() -> Self {
        GeneConfig {
            tau_s: GeneRange::new(0.005, 0.5, Scale::Log),
            delta: GeneRange::new(0.05, 5.0, Scale::Log),
            k: GeneRange::new(-300.0, -0.1, Scale::Log),
            c: GeneRange::new(-20.0, -0.005, Scale::Log),
            p: GeneRange::new(-300.0, 300.0, Scale::Linear),
            optimize_switch: true,
            push_at_rad: GeneRange::new(-1.2, 0.0, Scale::Linear),
            recovery_at_rad: GeneRange::new(-0.6, 0.9, Scale::Linear),
            mirror_arms: true,
        }
    }
}

impl GeneConfig {
    /// Checks the `[optimize.genes]` section; the error's key is the full pipeline.toml key
    /// (`optimize.genes.<kind>`).
    pub fn validate(&self) -> Result<(), SettingError> {
        for (k, r) in [
            ("tau_s", self.tau_s),
            ("delta", self.delta),
            ("k", self.k),
            ("c", self.c),
            ("p", self.p),
            ("push_at_rad", self.push_at_rad),
            ("recovery_at_rad", self.recovery_at_rad),
        ] {
            r.validate(&format!("optimize.genes.{k}"))?;
        }
        if self.tau_s.lo <= 0.0 {
            return Err(SettingError::new("optimize.genes.tau_s", format!("lo = {} must be > 0 s", self.tau_s.lo)));
        }
        if self.delta.lo < 0.0 {
            return Err(SettingError::new("optimize.genes.delta", format!("lo = {} must be >= 0", self.delta.lo)));
        }
        Ok(())
    }
}

/// Per-joint parameter kinds, in gene order.
const KINDS: [&str; 6] = ["tau1_s", "tau2_s", "delta", "k", "c", "p"];

/// The map between unit vectors and controller parameters for one model.
#[derive(Debug, Clone)]
pub struct Genome {
    cfg: GeneConfig,
    /// Gene slot of every joint (model q order).
    slot_of_joint: Vec<usize>,
    /// Name of every slot (the joint it was made for).
    slots: Vec<String>,
}

impl Genome {
    /// The genome of `model`'s joints under the bounds `cfg` (errors when `cfg` does not validate).
    pub fn new(model: &Model, cfg: &GeneConfig) -> Result<Self, OptimError> {
        cfg.validate()?;
        let names: Vec<&str> = model.joints().iter().map(|j| j.name.as_str()).collect();
        let mut slots: Vec<String> = Vec::new();
        let mut slot_of_joint = Vec::with_capacity(names.len());
        for name in &names {
            let key = match name.strip_suffix("_l") {
                Some(base) if cfg.mirror_arms && names.contains(&format!("{base}_r").as_str()) => format!("{base}_r"),
                _ => name.to_string(),
            };
            let s = match slots.iter().position(|s| *s == key) {
                Some(s) => s,
                None => {
                    slots.push(key);
                    slots.len() - 1
                }
            };
            slot_of_joint.push(s);
        }
        Ok(Genome { cfg: cfg.clone(), slot_of_joint, slots })
    }

    /// Number of genes d.
    pub fn len(&self) -> usize {
        2 * KINDS.len() * self.slots.len() + if self.cfg.optimize_switch { 2 } else { 0 }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn range(&self, kind: usize) -> GeneRange {
        match kind {
            0 | 1 => self.cfg.tau_s,
            2 => self.cfg.delta,
            3 => self.cfg.k,
            4 => self.cfg.c,
            _ => self.cfg.p,
        }
    }

    fn index(&self, phase: usize, slot: usize, kind: usize) -> usize {
        (phase * self.slots.len() + slot) * KINDS.len() + kind
    }

    /// Gene names: `push.<joint>.<kind>`, `recovery.<joint>.<kind>`, `switch.push_at_rad`,
    /// `switch.recovery_at_rad`.
    pub fn names(&self) -> Vec<String> {
        let mut v = Vec::with_capacity(self.len());
        for ph in ["push", "recovery"] {
            for s in &self.slots {
                for k in KINDS {
                    v.push(format!("{ph}.{s}.{k}"));
                }
            }
        }
        if self.cfg.optimize_switch {
            v.push("switch.push_at_rad".into());
            v.push("switch.recovery_at_rad".into());
        }
        v
    }

    /// Parameter values (SI) of a unit vector, in [`Genome::names`] order.
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        let per_phase = self.slots.len() * KINDS.len();
        u.iter()
            .enumerate()
            .map(|(i, &x)| {
                if i < 2 * per_phase {
                    self.range(i % KINDS.len()).decode(x)
                } else if i == 2 * per_phase {
                    self.cfg.push_at_rad.decode(x)
                } else {
                    self.cfg.recovery_at_rad.decode(x)
                }
            })
            .collect()
    }

    /// The controller of unit vector `u`: `base` (gain, limits, gravity feedback, start phase and,
    /// when the switch is not optimised, the switch rule) with the genes' parameters. Oscillators
    /// take the paper's form (β = 0, s = 0).
    pub fn decode(&self, u: &[f64], base: &ControllerParams) -> ControllerParams {
        let mut out = base.clone();
        for (ph, params) in [&mut out.push, &mut out.recovery].into_iter().enumerate() {
            self.decode_phase(u, ph, params);
        }
        if self.cfg.optimize_switch {
            let per = 2 * self.slots.len() * KINDS.len();
            let a = self.cfg.push_at_rad.decode(u.get(per).copied().unwrap_or(0.5));
            let b = self.cfg.recovery_at_rad.decode(u.get(per + 1).copied().unwrap_or(0.5));
            // Keep the hysteresis valid: the recovery threshold at least 0.02 rad past the push one.
            let b = b.max(a + 0.02);
            out.switch = match base.switch {
                PhaseSwitch::Clutch { .. } => PhaseSwitch::Clutch { push_at_rad: a },
                PhaseSwitch::LeverAngle { .. } => PhaseSwitch::LeverAngle { push_at_rad: a, recovery_at_rad: b },
            };
        }
        out
    }

    fn decode_phase(&self, u: &[f64], phase: usize, p: &mut PhaseParams) {
        let g = |slot: usize, kind: usize| {
            let i = self.index(phase, slot, kind);
            self.range(kind).decode(u.get(i).copied().unwrap_or(0.5))
        };
        for (j, &s) in self.slot_of_joint.iter().enumerate() {
            if let Some(o) = p.oscillators.get_mut(j) {
                *o = crate::sim::matsuoka::OscillatorParams::paper_form(g(s, 0), g(s, 1), g(s, 2));
            }
            p.k[j] = g(s, 3);
            p.c[j] = g(s, 4);
            p.p[j] = g(s, 5);
        }
    }

    /// The unit vector nearest to `params` (each gene clamped into its bounds; with mirrored arms the
    /// right arm's values are taken).
    pub fn encode(&self, params: &ControllerParams) -> Vec<f64> {
        let mut u = vec![0.5; self.len()];
        for (ph, p) in [&params.push, &params.recovery].into_iter().enumerate() {
            for s in 0..self.slots.len() {
                let Some(j) = self.slot_of_joint.iter().position(|&x| x == s) else { continue };
                let Some(o) = p.oscillators.get(j) else { continue };
                let vals = [o.tau1_s, o.tau2_s, o.delta, p.k[j], p.c[j], p.p[j]];
                for (kind, v) in vals.into_iter().enumerate() {
                    u[self.index(ph, s, kind)] = self.range(kind).encode(v);
                }
            }
        }
        if self.cfg.optimize_switch {
            let per = 2 * self.slots.len() * KINDS.len();
            let (a, b) = match params.switch {
                PhaseSwitch::LeverAngle { push_at_rad, recovery_at_rad } => (push_at_rad, recovery_at_rad),
                PhaseSwitch::Clutch { push_at_rad } => (push_at_rad, 0.0),
            };
            u[per] = self.cfg.push_at_rad.encode(a);
            u[per + 1] = self.cfg.recovery_at_rad.encode(b);
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_and_linear_ranges_map_the_unit_interval_onto_their_bounds() {
        let r = GeneRange::new(0.01, 1.0, Scale::Log);
        assert!((r.decode(0.0) - 0.01).abs() < 1e-15 && (r.decode(1.0) - 1.0).abs() < 1e-12);
        assert!((r.decode(0.5) - 0.1).abs() < 1e-12, "geometric midpoint");
        let n = GeneRange::new(-300.0, -0.3, Scale::Log);
        assert!((n.decode(0.5) + 300f64.sqrt() * 0.3f64.sqrt()).abs() < 1e-9);
        assert!((n.encode(-3.0) - (10f64.ln() / 1000f64.ln()) * 2.0).abs() < 1e-12, "|−3| is 1/3 of the way");
        let l = GeneRange::new(-2.0, 6.0, Scale::Linear);
        assert_eq!(l.decode(0.25), 0.0);
        assert_eq!(l.encode(10.0), 1.0);
        assert_eq!(l.encode(-10.0), 0.0);
        assert!(GeneRange::new(-1.0, 1.0, Scale::Log).validate("x").is_err());
    }

    #[test]
    fn mirrored_genome_shares_genes_between_arms_and_round_trips() {
        let (model, params) = crate::sim::chair::sample_seating(1.71, 57.6, 0.375).unwrap();
        let mut plant = crate::sim::plant::Plant::new(&model, params).unwrap();
        let (cp, _) = crate::sim::run::hand_tuned(&mut plant, &model).unwrap();
        let g = Genome::new(&model, &GeneConfig::default()).unwrap();
        assert_eq!(model.nq(), 14);
        assert_eq!(g.len(), 2 * 6 * 7 + 2);
        let names = g.names();
        assert_eq!(names[0], "push.shoulder_elv_plane_r.tau1_s");
        let u = g.encode(&cp);
        let back = g.decode(&u, &cp);
        for j in 0..14 {
            let r = model.joints()[j].name.replace("_l", "_r");
            let jr = model.joint_index(&r).unwrap();
            // The left arm takes the right arm's genes.
            assert_eq!(back.push.k[j], back.push.k[jr]);
            assert!((back.push.k[jr] - cp.push.k[jr]).abs() < 1e-9 * cp.push.k[jr].abs());
            assert!((back.recovery.p[jr] - cp.recovery.p[jr]).abs() < 1e-9);
            assert!((back.push.oscillators[j].tau1_s - 0.01).abs() < 1e-12);
        }
        // The hand-tuned set is mirror-symmetric already: encoding loses nothing on the left arm.
        for j in 0..14 {
            assert!((back.push.p[j] - cp.push.p[j]).abs() < 1e-6, "{} {} {}", j, back.push.p[j], cp.push.p[j]);
        }
        let gi = Genome::new(&model, &GeneConfig { mirror_arms: false, optimize_switch: false, ..Default::default() })
            .unwrap();
        assert_eq!(gi.len(), 2 * 6 * 14);
    }
}
