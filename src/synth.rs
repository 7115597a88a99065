//! The generated sample dataset that ships in raw/ (and the benchmark's long trial).
//!
//! Interim sample (the model issue replaces the kinematics with closed-chain IK of the
//! 7-DOF arm model and adds ground truth): per subject one static trial and one lever
//! propulsion trial. Lever angle: cycles of 0.9 s (3 % SD) with the push taking 47.4 %
//! (1 % SD) of each cycle, a half-cosine sweep from -15° to +35°; both hands on the
//! handles, elbows from planar two-link inverse kinematics; 31 markers (thorax 4,
//! acromia, upper-arm and forearm clusters, epicondyles, styloids, metacarpals, one
//! lever marker) as C3D at 120 Hz in mm with 0.5 mm noise, 2 mm soft-tissue wobble
//! on the clusters and occlusion gaps; the lever sensor CSV at 100 Hz (forces in the
//! sensor frame with noise and offset, lever angle in degrees, a sync pulse), whose
//! clock starts 0.25 s after the marker clock; a C3D event "sync" at the pulse.
//! Everything is drawn from one ChaCha8 RNG seeded by `seed`, recorded in the files.

use crate::readers::c3d::{C3dEvent, C3dWriteSpec, write_c3d};
use crate::readers::lever_force::{LeverForce, write_csv};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct SampleOptions {
    pub seed: u64,
    pub subjects: usize,
    pub duration_s: f64,
    pub marker_rate_hz: f64,
    pub force_rate_hz: f64,
}

impl SampleOptions {
    /// The shipped sample: 2 subjects, 10 s trials.
    pub fn shipped() -> Self {
        SampleOptions { seed: 20261214, subjects: 2, duration_s: 10.0, marker_rate_hz: 120.0, force_rate_hz: 100.0 }
    }
    /// For tests: 2 subjects, 4 s trials.
    pub fn small() -> Self {
        SampleOptions { duration_s: 4.0, ..Self::shipped() }
    }
}

/// Marker clock = lever-sensor clock + this offset (s).
pub const SYNC_OFFSET_S: f64 = 0.25;
/// Sync pulse rises at this lever-sensor time (s).
pub const SYNC_FORCE_TIME_S: f64 = 1.0;

/// A subject drawn from the paper's group (height 171.0 ± 6.7 cm, mass 57.6 ± 4.3 kg,
/// axle-to-handle 37.5 ± 2.3 cm; all male).
#[derive(Debug, Clone)]
pub struct SynthSubject {
    pub id: String,
    pub height_m: f64,
    pub mass_kg: f64,
    pub handle_distance_m: f64,
}

fn draw_subject(rng: &mut ChaCha8Rng, i: usize) -> SynthSubject {
    let n: Normal<f64> = Normal::new(0.0, 1.0).expect("unit normal");
    let h = 1.710 + 0.067 * n.sample(rng);
    let m = 57.6 + 4.3 * n.sample(rng);
    let d = 0.375 + 0.023 * n.sample(rng);
    SynthSubject {
        id: format!("S{:02}", i + 1),
        height_m: (h * 1000.0).round() / 1000.0,
        mass_kg: (m * 10.0).round() / 10.0,
        handle_distance_m: (d * 1000.0).round() / 1000.0,
    }
}

/// Lever angle (rad) over time: per-cycle period and push fraction, half-cosine sweeps.
struct LeverProgram {
    /// (start time, period, push fraction) of each cycle.
    cycles: Vec<(f64, f64, f64)>,
    min: f64,
    max: f64,
}

impl LeverProgram {
    fn new(rng: &mut ChaCha8Rng, duration: f64) -> Self {
        let n = Normal::new(0.0, 1.0).expect("unit normal");
        let mut cycles = Vec::new();
        let mut t = -0.3;
        while t < duration + 1.0 {
            let period = 0.9 * (1.0 + 0.03 * n.sample(rng));
            let push = 0.474 + 0.01 * n.sample(rng);
            cycles.push((t, period, push));
            t += period;
        }
        LeverProgram { cycles, min: (-15f64).to_radians(), max: 35f64.to_radians() }
    }
    /// (angle, pushing?) at time t.
    fn at(&self, t: f64) -> (f64, bool) {
        let i = self.cycles.partition_point(|c| c.0 <= t).saturating_sub(1);
        let (t0, p, f) = self.cycles[i];
        let s = ((t - t0) / p).clamp(0.0, 1.0);
        let span = self.max - self.min;
        if s < f {
            (self.min + span * 0.5 * (1.0 - (PI * s / f).cos()), true)
        } else {
            (self.max - span * 0.5 * (1.0 - (PI * (s - f) / (1.0 - f)).cos()), false)
        }
    }
}

/// Marker names of the interim 31-marker set, in file order.
pub fn marker_names() -> Vec<String> {
    let mut v: Vec<String> = ["IJ", "PX", "C7", "T8"].iter().map(|s| s.to_string()).collect();
    for side in ["R", "L"] {
        for m in ["AC", "UA1", "UA2", "UA3", "LE", "ME", "FA1", "FA2", "FA3", "RS", "US", "M2", "M5"] {
            v.push(format!("{side}{m}"));
        }
    }
    v.push("RLEVER".into());
    v
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])]
}

/// Marker positions (m, ISB) of one subject at time t, given the lever angle.
fn pose(sub: &SynthSubject, theta: f64, t: f64, static_pose: bool) -> Vec<[f64; 3]> {
    let axle_y = 0.30;
    let l_up = 0.172 * sub.height_m; // acromion to elbow
    let l_fore = 0.157 * sub.height_m; // elbow to wrist
    let l_hand = 0.06;
    let mut out = Vec::with_capacity(31);
    let sway = 0.005 * (2.0 * PI * t / 0.9).sin();
    let thorax = [-0.40 + sway, 0.95, 0.0];
    out.push(add(thorax, [0.06, 0.0, 0.0])); // IJ
    out.push(add(thorax, [0.10, -0.17, 0.0])); // PX
    out.push(add(thorax, [-0.08, 0.05, 0.0])); // C7
    out.push(add(thorax, [-0.11, -0.15, 0.0])); // T8
    for side in [1.0, -1.0] {
        let z = 0.19 * side;
        let shoulder = add(thorax, [0.0, 0.0, z]);
        let hand = if static_pose {
            add(shoulder, [0.0, -(l_up + l_fore + l_hand), 0.02 * side])
        } else {
            [sub.handle_distance_m * theta.sin(), axle_y + sub.handle_distance_m * theta.cos(), 0.24 * side]
        };
        let wrist = add(hand, [-l_hand * 0.7, 0.0, -0.01 * side]);
        // Planar two-link IK in the plane through shoulder and wrist, elbow behind/below.
        let d = [wrist[0] - shoulder[0], wrist[1] - shoulder[1], wrist[2] - shoulder[2]];
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().min(l_up + l_fore - 1e-6);
        let a = (l_up * l_up - l_fore * l_fore + r * r) / (2.0 * r);
        let h = (l_up * l_up - a * a).max(0.0).sqrt();
        let u = [d[0] / r, d[1] / r, d[2] / r];
        // perpendicular in the sagittal plane pointing backward-down
        let mut perp = [u[1], -u[0], 0.0];
        let pn = (perp[0] * perp[0] + perp[1] * perp[1]).sqrt().max(1e-9);
        perp = [perp[0] / pn, perp[1] / pn, 0.0];
        if perp[0] > 0.0 {
            perp = [-perp[0], -perp[1], 0.0];
        }
        let swivel = 0.03 * side * (1.0 + 0.3 * theta.sin());
        let elbow = [
            shoulder[0] + a * u[0] + h * perp[0],
            shoulder[1] + a * u[1] + h * perp[1],
            shoulder[2] + a * u[2] + swivel,
        ];
        let wob = |k: f64| 0.002 * (2.0 * PI * 3.0 * t + k).sin();
        out.push(add(shoulder, [0.0, 0.03, 0.0])); // AC
        for (k, s) in [0.35, 0.5, 0.65].iter().enumerate() {
            let p = lerp(shoulder, elbow, *s);
            out.push(add(p, [0.02 * (k as f64 - 1.0) + wob(k as f64), 0.0, 0.045 * side + wob(1.0 + k as f64)]));
        }
        out.push(add(elbow, [0.0, 0.0, 0.04 * side])); // LE
        out.push(add(elbow, [0.0, 0.0, -0.04 * side])); // ME
        for (k, s) in [0.35, 0.5, 0.65].iter().enumerate() {
            let p = lerp(elbow, wrist, *s);
            out.push(add(p, [0.0, 0.02 * (k as f64 - 1.0) + wob(5.0 + k as f64), 0.04 * side]));
        }
        out.push(add(wrist, [0.0, 0.01, 0.03 * side])); // RS
        out.push(add(wrist, [0.0, -0.01, -0.03 * side])); // US
        out.push(add(hand, [0.01, 0.01, -0.02 * side])); // M2
        out.push(add(hand, [0.01, -0.01, 0.03 * side])); // M5
    }
    let lever =
        [(sub.handle_distance_m - 0.05) * theta.sin(), axle_y + (sub.handle_distance_m - 0.05) * theta.cos(), 0.27];
    out.push(lever);
    out
}

/// Marker trajectories (mm, NaN gaps) of one trial.
fn trial_markers(
    rng: &mut ChaCha8Rng,
    sub: &SynthSubject,
    prog: &LeverProgram,
    n: usize,
    rate: f64,
    static_pose: bool,
) -> Vec<Vec<[f64; 3]>> {
    let noise = Normal::new(0.0, 0.5).expect("noise sd");
    let names = marker_names();
    let mut m: Vec<Vec<[f64; 3]>> = vec![Vec::with_capacity(n); names.len()];
    for i in 0..n {
        let t = i as f64 / rate;
        let (theta, _) = if static_pose { (0.0, false) } else { prog.at(t) };
        for (k, p) in pose(sub, theta, t, static_pose).into_iter().enumerate() {
            m[k].push([p[0] * 1e3 + noise.sample(rng), p[1] * 1e3 + noise.sample(rng), p[2] * 1e3 + noise.sample(rng)]);
        }
    }
    if !static_pose {
        // Occlusions: on average one gap per marker per 3 s, 2..40 frames long.
        for mk in m.iter_mut() {
            let gaps = (n as f64 / rate / 3.0).round() as usize;
            for _ in 0..gaps {
                let len = rng.random_range(2..40usize);
                let s = rng.random_range(0..n.saturating_sub(len).max(1));
                for p in mk.iter_mut().skip(s).take(len) {
                    *p = [f64::NAN; 3];
                }
            }
        }
    }
    m
}

/// Lever sensor recording (SI) in the sensor's clock.
fn trial_forces(rng: &mut ChaCha8Rng, prog: &LeverProgram, duration: f64, rate: f64) -> LeverForce {
    let noise = Normal::new(0.0, 0.5).expect("noise sd");
    let n = ((duration - SYNC_OFFSET_S) * rate).floor() as usize;
    let offset = [2.0, -1.5, 0.8];
    let mut lf = LeverForce { has_lever_angle: true, ..LeverForce::default() };
    for i in 0..n {
        let tf = i as f64 / rate;
        let tm = tf + SYNC_OFFSET_S;
        let (theta, push) = prog.at(tm);
        // Push: tangential load rising and falling with the sweep; recovery: light pull.
        let i0 = prog.cycles.partition_point(|c| c.0 <= tm).saturating_sub(1);
        let (t0, p, f) = prog.cycles[i0];
        let s = ((tm - t0) / p).clamp(0.0, 1.0);
        let ft = if push { 60.0 * (PI * s / f).sin() } else { -6.0 * (PI * (s - f) / (1.0 - f)).sin() };
        let fr = if push { 10.0 * (PI * s / f).sin() } else { 2.0 };
        lf.time.push(tf);
        lf.force.push([
            fr + offset[0] + noise.sample(rng),
            ft + offset[1] + noise.sample(rng),
            3.0 * (2.0 * PI * s).sin() + offset[2] + noise.sample(rng),
        ]);
        lf.moment.push([
            0.02 * ft + 0.05 * noise.sample(rng),
            0.01 * fr + 0.05 * noise.sample(rng),
            0.5 * (PI * s).sin() + 0.05 * noise.sample(rng),
        ]);
        lf.lever_angle.push(theta);
        let sync = if (SYNC_FORCE_TIME_S..SYNC_FORCE_TIME_S + 0.2).contains(&tf) { 5.0 } else { 0.0 };
        lf.sync.get_or_insert_with(Vec::new).push(sync);
    }
    lf
}

fn io_err(p: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", p.display())
}

/// Writes raw/<subject>/{static.c3d, propulsion.c3d, propulsion_lever.csv} and
/// pipeline.toml under `root`.
pub fn write_sample(root: &Path, opts: &SampleOptions) -> Result<(), String> {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut toml = format!(
        "# propel project: the generated sample (pipeline synth --seed {seed}).\n\
         # Paths are relative to this file. Units are SI (m, s, Hz, kg) unless a key says otherwise.\n\
         # Every key, its unit and default: src/config.rs.\n\n\
         [project]\nname = \"propel sample\"\nderived_dir = \"derived\"   # stage outputs\nreports_dir = \"reports\"\n\n\
         [ingest]\n\
         axes = \"auto\"              # source axes of marker files: auto (what the file says, else ISB), isb, z_up\n\
         smartwheel_rate_hz = 240.0   # SmartWheel files do not state their rate\n\n\
         [preprocess]\n\
         max_gap_s = 0.1              # longest gap filled by interpolation; longer gaps stay NaN\n\
         gap_fill = \"cubic\"         # cubic | linear | none\n\
         filter_order = 2             # Butterworth order per pass (applied forward and backward)\n\
         cutoff_method = \"fixed\"    # fixed | residual (Winter's residual analysis)\n\
         marker_cutoff_hz = 6.0       # -3 dB point of the zero-lag filter (two-pass corrected); 0 = none\n\
         force_cutoff_hz = 10.0\n\
         angle_cutoff_hz = 10.0\n\
         residual_fc_min_hz = 1.0     # search range of the residual analysis\n\
         residual_fc_max_hz = 20.0\n\
         resample_hz = 0.0            # common output rate; 0 = the trial's marker rate\n",
        seed = opts.seed
    );
    for i in 0..opts.subjects {
        let sub = draw_subject(&mut rng, i);
        let dir = root.join("raw").join(&sub.id);
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let prog = LeverProgram::new(&mut rng, opts.duration_s);
        let n = (opts.duration_s * opts.marker_rate_hz).round() as usize;
        let names = marker_names();
        for (file, static_pose, frames) in
            [("static.c3d", true, (2.0 * opts.marker_rate_hz) as usize), ("propulsion.c3d", false, n)]
        {
            let pts = trial_markers(&mut rng, &sub, &prog, frames, opts.marker_rate_hz, static_pose);
            let mut spec = C3dWriteSpec::new(names.clone(), opts.marker_rate_hz, frames);
            if !static_pose {
                spec.events.push(C3dEvent {
                    context: Some("General".into()),
                    label: "sync".into(),
                    time_s: SYNC_FORCE_TIME_S + SYNC_OFFSET_S,
                });
            }
            let path = dir.join(file);
            let bytes = write_c3d(&spec, &pts, &[]).map_err(|e| io_err(&path, e))?;
            crate::atomic::write_bytes(&path, &bytes).map_err(|e| io_err(&path, e))?;
        }
        let mut lf = trial_forces(&mut rng, &prog, opts.duration_s, opts.force_rate_hz);
        lf.meta.push(("sensor".into(), "Nitta IFS-67M25T50-140-ANA (simulated)".into()));
        lf.meta.push(("rate_hz".into(), format!("{}", opts.force_rate_hz)));
        lf.meta.push(("side".into(), "right".into()));
        lf.meta.push(("generator".into(), format!("propel synth seed {}", opts.seed)));
        let path = dir.join("propulsion_lever.csv");
        let mut buf = Vec::new();
        write_csv(&lf, &mut buf).map_err(|e| io_err(&path, e))?;
        crate::atomic::write_bytes(&path, &buf).map_err(|e| io_err(&path, e))?;
        toml.push_str(&format!(
            "\n[[subject]]\nid = \"{id}\"\nsex = \"male\"\nheight_m = {h}\nmass_kg = {m}\nhandle_distance_m = {d}\n\n\
             \x20 [[subject.trial]]\n  name = \"static\"\n  kind = \"static\"\n  interface = \"lever\"\n  markers = \"raw/{id}/static.c3d\"\n\n\
             \x20 [[subject.trial]]\n  name = \"propulsion\"\n  kind = \"propulsion\"\n  interface = \"lever\"\n  markers = \"raw/{id}/propulsion.c3d\"\n  \
             forces = \"raw/{id}/propulsion_lever.csv\"\n  force_side = \"right\"\n  sync_event = \"sync\"\n",
            id = sub.id,
            h = sub.height_m,
            m = sub.mass_kg,
            d = sub.handle_distance_m
        ));
    }
    let path = root.join("pipeline.toml");
    crate::atomic::write_bytes(&path, toml.as_bytes()).map_err(|e| io_err(&path, e))?;
    Ok(())
}
