//! The sample's files: the static and propulsion C3Ds (markers with noise, wobble and gaps), the
//! lever-sensor CSV, the ground truth (Parquet + JSON) and the sample's pipeline.toml text (see
//! the module docs of [`super`]).

use super::load::{hand_load, hand_torque};
use super::motion::{LeverProgram, Setup, arm, lever_axes, mirror, solve_motion};
use super::{
    ENGAGE_FROM_U, ENGAGE_TO_U, LEVER_FORCE_OFFSET_N, LEVER_MAX_DEG, LEVER_MIN_DEG, LEVER_MOMENT_OFFSET_NM,
    SENSOR_BELOW_HANDLE_M, STATIC_ELEVATION_DEG, SYNC_FORCE_TIME_S, SYNC_OFFSET_S, SampleOptions, SynthError,
    SynthSubject, V3, WHEEL_SPEED_RAD_S, marker_names,
};
use crate::anthro::arm_urdf;
use crate::dynamics::{self, Data, ExternalWrench};
use crate::model::Model;
use crate::readers::c3d::{C3dEvent, C3dWriteSpec, write_c3d};
use crate::readers::lever_force::{LeverForce, write_csv};
use crate::series::{Channel, ChannelKind, Event, TimeSeries};
use crate::sim::chair::{AXLE_HEIGHT_M, CHAIR_MASS_KG, ROLLING_COEFF, SAMPLE_GEAR_RATIO, SLOPE_DEG, WHEEL_RADIUS_M};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::json;
use std::f64::consts::PI;
use std::path::Path;

/// Quantises to multiples of 2^-bits (exact binary fractions compress well).
pub(super) fn quant(x: f64, bits: i32) -> f64 {
    let k = 2f64.powi(bits);
    (x * k).round() / k
}

pub(super) fn round_to(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

fn io_err(p: &Path, source: std::io::Error) -> SynthError {
    SynthError::Io { path: p.to_path_buf(), source }
}

pub(super) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    crate::atomic::write_bytes(path, bytes).map_err(|e| io_err(path, e))
}

/// Marker positions (mm, noise, wobble, gaps) from model marker positions (m) per frame.
fn finish_markers(
    rng: &mut ChaCha8Rng,
    clean: &[Vec<V3>],
    names: &[String],
    rate: f64,
    gaps: bool,
) -> Vec<Vec<[f64; 3]>> {
    let noise = Normal::new(0.0, 0.5).expect("noise sd");
    let n = clean.len();
    // Per-marker wobble: amplitude (mm), frequency (Hz), phases.
    let wob: Vec<(f64, f64, [f64; 3])> = names
        .iter()
        .map(|nm| {
            let amp = if arm_urdf::is_cluster(nm) { rng.random_range(2.0..4.0) } else { 0.0 };
            let f = rng.random_range(2.0..4.0);
            (
                amp,
                f,
                [rng.random_range(0.0..2.0 * PI), rng.random_range(0.0..2.0 * PI), rng.random_range(0.0..2.0 * PI)],
            )
        })
        .collect();
    let mut m: Vec<Vec<[f64; 3]>> = vec![Vec::with_capacity(n); names.len()];
    for (i, frame) in clean.iter().enumerate() {
        let t = i as f64 / rate;
        for (k, p) in frame.iter().enumerate() {
            let (amp, f, ph) = wob[k];
            let v: [f64; 3] =
                std::array::from_fn(|c| p[c] * 1e3 + amp * (2.0 * PI * f * t + ph[c]).sin() + noise.sample(rng));
            m[k].push(v);
        }
    }
    if gaps {
        for mk in m.iter_mut() {
            let count = (n as f64 / rate / 3.0).round() as usize;
            for _ in 0..count {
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

/// Model marker positions (m) at q, in `marker_names()` order without RLEVER.
fn body_markers(model: &Model, data: &mut Data, q: &[f64], idx: &[usize]) -> Result<Vec<V3>, SynthError> {
    dynamics::kinematics::frames_forward_kinematics(model, data, q)
        .map_err(|source| SynthError::Dynamics { during: "marker positions", source })?;
    Ok(idx.iter().map(|&i| data.marker_world[i]).collect())
}

fn rlever(setup: &Setup, theta: f64) -> V3 {
    setup.pivot_r + lever_axes(theta).0 * (setup.lever_len - SENSOR_BELOW_HANDLE_M) + V3::new(0.0, 0.0, 0.02)
}

/// The `[optimize]` and `[tune]` sections of the sample's pipeline.toml (`paper`: the full
/// budget of the built-in scenarios; else a quick budget for tests, set per scenario).
///
/// The quick budget is the smallest that still gives valid motion in the measured scenario
/// (the one validate compares and tune sweeps): its horizon must hold a complete cycle (the
/// start counts as a push onset, `min_cycles = 1` needs the next before the horizon ends), and
/// the searched gaits cycle in 0.42-0.50 s, so 0.4 s left every tune setting invalid and 0.5 s
/// passes by 0.01 s; 0.6 s. The replay must hold a complete cycle after validate's 0.5 s
/// start-up: 1.0 s gave none (0 simulated cycles, NaN metrics), 1.5 s one; 2.0 s.
pub(super) fn optimize_sections(paper: bool) -> String {
    let (replay, levers, tune_budget) = if paper {
        (
            3.0,
            "[0.33, 0.38, 0.43]",
            "population = 16              # per search (the paper's GA: 30 x 100)\ngenerations = 12\n",
        )
    } else {
        (2.0, "[0.33, 0.43]", "generations = 2\n")
    };
    let scenarios = if paper {
        "# The built-in scenarios as they are (src/optim/scenario.rs has their settings).\n".to_string()
    } else {
        "# A quick budget for tests, per scenario (a scenario's settings take precedence over [optimize]).\n\
         [optimize.scenario.paper]\n\
         horizon_s = 0.4\n\
         init = \"hand_tuned\"\n\
         ga = { population = 8, generations = 3 }\n\n\
         [optimize.scenario.measured]\n\
         horizon_s = 0.6\n\
         init = \"hand_tuned\"\n\
         algorithms = [\"ga\", \"cmaes\"]\n\
         objective = { min_cycles = 1 }\n\
         ga = { population = 8, generations = 3 }\n\n"
            .to_string()
    };
    format!(
        "\n[optimize]\n\
         # Controller search (the paper's section III.C; src/optim/config.rs, src/optim/), once per\n\
         # scenario: `paper` = the conditions of the paper's Fig. 5 (no resistance, 1.0 s horizon, GA of\n\
         # 30, its fixed torque limits), `measured` = the experiment's (6 deg slope, 2 rad/s target wheel\n\
         # speed, 2.0 s horizon, the subject's measured torque envelopes as limits). Outputs in\n\
         # derived/<subject>/optimize/<scenario>/. A scenario's settings take precedence over this section.\n\
         scenarios = [\"paper\", \"measured\"]\n\
         algorithms = [\"ga\"]\n\
         seed = 1\n\
         replay_s = {replay:?}              # the best parameters replayed for validation\n\n\
         {scenarios}\
         [tune]\n\
         # Virtual wheelchair fitting (src/optim/tune.rs): every lever length (m) and the subject's own\n\
         # chair re-optimised `replicates` times with the same budget under the measured scenario; a\n\
         # setting is recommended only when its interval against the current chair is below zero.\n\
         lever_length_m = {levers}\n\
         replicates = 3\n\
         {tune_budget}\n\
         [report]\n\
         # Figures, pages, OpenSim exports and the playback file (src/report/config.rs); changing these\n\
         # reruns only the report.\n\
         png_scale = 3                # PNG pixels per SVG pixel (SVG: 1 px = 0.25 mm); 3 = about 300 dpi\n\
         curve_points = 101           # points of the time-normalised cycle curves (0-100 %)\n\
         band_sd = 1.0                # bands and whiskers: mean +- band_sd x SD\n\
         playback_hz = 25.0           # frames per second of derived/<subject>/playback.mcap; 0 = none\n\
         opensim_exports = true       # reports/<subject>/exports/*.mot (angles, deg) and *.sto (torques)\n"
    )
}

pub(super) fn toml_header(seed: u64) -> String {
    format!(
        "# propel project: the generated sample (pipeline synth --seed {seed}; src/synth/).\n\
         # Paths are relative to this file. Units are SI (m, s, Hz, kg) unless a key says otherwise.\n\
         # Every key, its unit and default: the section's type (src/config.rs says where each lives).\n\n\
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
         resample_hz = 0.0            # common output rate; 0 = the trial's marker rate\n\n\
         [id]\n\
         # Tare record of the lever sensor (its reading unloaded, sensor frame), subtracted before\n\
         # the inverse dynamics.\n\
         sensor_force_offset_n = [{:?}, {:?}, {:?}]\n\
         sensor_moment_offset_nm = [{:?}, {:?}, {:?}]\n\n\
         [simulate.plant]\n\
         # pipeline simulate: the chair (src/sim/plant.rs has every key, its unit and source).\n\
         dt_s = 0.001                 # integration step (the paper's 0.05 s is its output interval)\n\
         gear_ratio = {:?}            # wheel rate / lever rate with a clutch engaged: the sample's chair (src/sim/chair.rs)\n\
         slope_deg = 6.0              # the paper's simulator resistance\n\
         rolling_coeff = 0.01\n\
         wheel_radius_m = 0.3\n",
        LEVER_FORCE_OFFSET_N[0],
        LEVER_FORCE_OFFSET_N[1],
        LEVER_FORCE_OFFSET_N[2],
        LEVER_MOMENT_OFFSET_NM[0],
        LEVER_MOMENT_OFFSET_NM[1],
        LEVER_MOMENT_OFFSET_NM[2],
        SAMPLE_GEAR_RATIO
    )
}

pub(super) fn write_subject(
    rng: &mut ChaCha8Rng,
    dir: &Path,
    sub: &SynthSubject,
    setup: &Setup,
    prog: &LeverProgram,
    opts: &SampleOptions,
    step: usize,
) -> Result<(), SynthError> {
    let model = &setup.model;
    let names = marker_names();
    let idx: Vec<usize> = names[..names.len() - 1]
        .iter()
        .map(|n| model.marker_index(n).ok_or_else(|| SynthError::Missing(format!("marker {n}"))))
        .collect::<Result<_, _>>()?;
    let mut data = Data::new(model);
    let rate = opts.marker_rate_hz;

    // Static trial.
    let mut q_static = vec![0.0; model.nq()];
    for sfx in ["_r", "_l"] {
        let j = model
            .joint_index(&format!("shoulder_elv{sfx}"))
            .ok_or_else(|| SynthError::Missing(format!("joint shoulder_elv{sfx}")))?;
        q_static[j] = STATIC_ELEVATION_DEG.to_radians();
    }
    let n_static = (2.0 * rate).round() as usize;
    let mut frame = body_markers(model, &mut data, &q_static, &idx)?;
    frame.push(rlever(setup, 0.0));
    let clean = vec![frame; n_static];
    let pts = finish_markers(rng, &clean, &names, rate, false);
    let spec = C3dWriteSpec::new(names.clone(), rate, n_static);
    let path = dir.join("static.c3d");
    write_file(&path, &write_c3d(&spec, &pts, &[]).map_err(|source| SynthError::C3d { path: path.clone(), source })?)?;
    let p = &setup.params;
    let static_truth = json!({
        "generator": format!("propel synth seed {}", opts.seed),
        "subject": {"id": sub.id, "sex": "male", "age_y": sub.age_y, "height_m": sub.height_m,
                    "mass_kg": sub.mass_kg, "handle_distance_m": sub.handle_distance_m},
        "posture": {"q_rad": q_static, "joints": arm_urdf::joint_names(),
                    "note": "model reference posture, shoulder_elv = 3 deg"},
        "model": {"upper_arm_length_m": p.upper_arm().length_m, "forearm_length_m": p.forearm().length_m,
                  "hand_length_m": p.hand().length_m, "thorax_position_m": p.thorax_position_m,
                  "shoulder_r_m": p.shoulder_r_m, "shoulder_l_m": p.shoulder_l_m},
        "chair": {"lever_pivot_r_m": [setup.pivot_r.x, setup.pivot_r.y, setup.pivot_r.z],
                  "lever_pivot_l_m": [setup.pivot_r.x, setup.pivot_r.y, -setup.pivot_r.z],
                  "lever_length_m": setup.lever_len, "axle_height_m": AXLE_HEIGHT_M,
                  "wheel_radius_m": WHEEL_RADIUS_M, "gear_ratio": setup.plant.gear_ratio},
    });
    let path = dir.join("static.truth.json");
    write_file(&path, format!("{:#}\n", static_truth).as_bytes())?;

    // Propulsion: IK at the high rate.
    let n = (opts.duration_s * rate).round() as usize;
    let n_ik = (n - 1) * step + 1;
    let motion = solve_motion(setup, prog, opts, n_ik)?;
    let h = 1.0 / opts.ik_rate_hz;
    let v = WHEEL_SPEED_RAD_S * WHEEL_RADIUS_M;
    let arms = [arm(model, "_r", 1.0)?, arm(model, "_l", -1.0)?];
    let nq = model.nq();
    let mut clean = Vec::with_capacity(n);
    let mut q_out = vec![Vec::with_capacity(n); nq];
    let mut tau_out = vec![Vec::with_capacity(n); nq];
    let mut lever = Vec::with_capacity(n);
    let mut wheel = Vec::with_capacity(n);
    let mut grip_f = [Vec::with_capacity(n), Vec::with_capacity(n)];
    let mut grip_m = [Vec::with_capacity(n), Vec::with_capacity(n)];
    for i in 0..n {
        let t = i as f64 / rate;
        let k = i * step + 1;
        let (qm, q0, qp) = (&motion.q[k - 1], &motion.q[k], &motion.q[k + 1]);
        let qd: Vec<f64> = (0..nq).map(|j| (qp[j] - qm[j]) / (2.0 * h)).collect();
        let qdd: Vec<f64> = (0..nq).map(|j| (qp[j] - 2.0 * q0[j] + qm[j]) / (h * h)).collect();
        let theta = prog.angle(t);
        let (lx, ly) = lever_axes(theta);
        let lz = V3::new(0.0, 0.0, -1.0);
        let (f, m) = hand_load(setup, prog, t);
        let fw = lx * f[0] + ly * f[1] + lz * f[2];
        let mw = lx * m[0] + ly * m[1] + lz * m[2];
        let mut wrenches = Vec::with_capacity(2);
        for a in &arms {
            let (fs, ms) = if a.side > 0.0 { (fw, mw) } else { (mirror(fw), V3::new(-mw.x, -mw.y, mw.z)) };
            wrenches.push(ExternalWrench::at_frame(a.grip, -fs, -ms));
            grip_f[if a.side > 0.0 { 0 } else { 1 }].push([quant(fs.x, 16), quant(fs.y, 16), quant(fs.z, 16)]);
            grip_m[if a.side > 0.0 { 0 } else { 1 }].push([quant(ms.x, 16), quant(ms.y, 16), quant(ms.z, 16)]);
        }
        let tau = dynamics::rnea::rnea(model, &mut data, q0, &qd, &qdd, &wrenches)
            .map_err(|source| SynthError::Dynamics { during: "truth torques", source })?;
        for j in 0..nq {
            q_out[j].push(quant(q0[j], 24));
            tau_out[j].push(quant(tau[j], 16));
        }
        lever.push(quant(theta, 24));
        wheel.push(quant(prog.kin(t).wheel_rate, 24));
        let mut frame = body_markers(model, &mut data, q0, &idx)?;
        frame.push(rlever(setup, theta));
        clean.push(frame);
    }
    let pts = finish_markers(rng, &clean, &names, rate, true);
    let mut spec = C3dWriteSpec::new(names.clone(), rate, n);
    spec.events.push(C3dEvent {
        context: Some("General".into()),
        label: "sync".into(),
        time_s: SYNC_FORCE_TIME_S + SYNC_OFFSET_S,
    });
    let path = dir.join("propulsion.c3d");
    write_file(&path, &write_c3d(&spec, &pts, &[]).map_err(|source| SynthError::C3d { path: path.clone(), source })?)?;

    // Lever sensor (right lever), sensor clock.
    let fnoise = Normal::new(0.0, 0.5).expect("noise sd");
    let mnoise = Normal::new(0.0, 0.02).expect("noise sd");
    let (f_off, m_off) = (LEVER_FORCE_OFFSET_N, LEVER_MOMENT_OFFSET_NM);
    let mut lf = LeverForce { has_lever_angle: true, ..LeverForce::default() };
    let nf = ((opts.duration_s - SYNC_OFFSET_S) * opts.force_rate_hz).floor() as usize;
    for i in 0..nf {
        let tf = i as f64 / opts.force_rate_hz;
        let tm = tf + SYNC_OFFSET_S;
        let (f, m) = hand_load(setup, prog, tm);
        // Moment about the sensor origin: the grip force acts SENSOR_BELOW_HANDLE_M along +x.
        let r = V3::new(SENSOR_BELOW_HANDLE_M, 0.0, 0.0);
        let ms = V3::from(m) + r.cross(&V3::from(f));
        lf.time.push(round_to(tf, 1e-6));
        lf.force.push([0, 1, 2].map(|c| round_to(f[c] + f_off[c] + fnoise.sample(rng), 0.01)));
        lf.moment.push([0, 1, 2].map(|c| round_to(ms[c] + m_off[c] + mnoise.sample(rng), 1e-4)));
        lf.lever_angle.push(round_to(prog.angle(tm), 1e-6));
        let sync = if (SYNC_FORCE_TIME_S..SYNC_FORCE_TIME_S + 0.2).contains(&tf) { 5.0 } else { 0.0 };
        lf.sync.get_or_insert_with(Vec::new).push(sync);
    }
    lf.meta.push(("sensor".into(), "Nitta IFS-67M25T50-140-ANA (simulated)".into()));
    lf.meta.push(("rate_hz".into(), format!("{}", opts.force_rate_hz)));
    lf.meta.push(("side".into(), "right".into()));
    lf.meta.push(("frame".into(), "lever sensor frame; origin on the lever axis 0.05 m below the handle".into()));
    lf.meta.push(("generator".into(), format!("propel synth seed {}", opts.seed)));
    let path = dir.join("propulsion_lever.csv");
    let mut buf = Vec::new();
    write_csv(&lf, &mut buf).map_err(|e| io_err(&path, e))?;
    write_file(&path, &buf)?;

    // Ground truth.
    let mut ts = TimeSeries::new("truth", rate, 0.0, n);
    let jn = arm_urdf::joint_names();
    for (j, name) in jn.iter().enumerate() {
        ts.push(Channel::scalar(format!("q.{name}"), ChannelKind::Angle, "rad", "rad", std::mem::take(&mut q_out[j])));
    }
    for (j, name) in jn.iter().enumerate() {
        ts.push(Channel::scalar(
            format!("tau.{name}"),
            ChannelKind::Moment,
            "N·m",
            "N·m",
            std::mem::take(&mut tau_out[j]),
        ));
    }
    ts.push(Channel::scalar("lever_angle", ChannelKind::Angle, "rad", "rad", lever));
    let [gr, gl] = grip_f;
    ts.push(Channel::point("grip_force_r", ChannelKind::Force, "N", "N", gr));
    ts.push(Channel::point("grip_force_l", ChannelKind::Force, "N", "N", gl));
    let [mr, ml] = grip_m;
    ts.push(Channel::point("grip_moment_r", ChannelKind::Moment, "N·m", "N·m", mr));
    ts.push(Channel::point("grip_moment_l", ChannelKind::Moment, "N·m", "N·m", ml));
    ts.push(Channel::scalar("wheel_rate", ChannelKind::AngularVelocity, "rad/s", "rad/s", wheel));
    let end = n.saturating_sub(1) as f64 / rate;
    // Midpoint-rule integral of `f` over [a, b].
    let integral = |a: f64, b: f64, f: &dyn Fn(f64) -> f64| {
        let m = 4000;
        let dt = (b - a) / m as f64;
        (0..m).map(|k| f(a + (k as f64 + 0.5) * dt)).sum::<f64>() * dt
    };
    let r = WHEEL_RADIUS_M;
    let mut cycles = Vec::new();
    for c in &prog.cycles {
        let (t0, p, f) = (c.t0, c.period, c.push_frac);
        let tr = t0 + f * p;
        let (ta, tb) = prog.engagement(c);
        for (name, time_s) in
            [("push_onset", t0), ("clutch_engage", ta), ("clutch_release", tb), ("recovery_onset", tr)]
        {
            if (0.0..=end).contains(&time_s) {
                ts.events.push(Event { name: name.into(), time_s });
            }
        }
        if t0 >= 0.0 && t0 + p <= end {
            let wheel_angle = integral(t0, t0 + p, &|t| prog.kin(t).wheel_rate);
            let clutch = integral(ta, tb, &|t| {
                let k = prog.kin(t);
                2.0 * k.clutch_torque_wheel * k.wheel_rate
            });
            let hand = integral(ta, tb, &|t| hand_torque(setup, prog, t) * prog.kin(t).rate);
            cycles.push(json!({
                "push_onset_s": t0, "recovery_onset_s": tr, "period_s": p, "push_fraction": f,
                "clutch_engaged_s": [ta, tb],
                "clutch_engaged_push_phase": [(ta - t0) / (f * p), (tb - t0) / (f * p)],
                "wheel_rate_at_engagement_rad_s": c.w_lo, "wheel_rate_at_release_rad_s": c.w_hi,
                "mean_wheel_rate_rad_s": wheel_angle / p,
                "clutch_energy_j": clutch,
                "hand_work_engaged_j": hand,
                "resistance_energy_j": setup.f_res * r * wheel_angle,
                "resistance_energy_at_target_j": setup.f_res * v * p,
            }));
        }
    }
    ts.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    ts.provenance.push(format!("propel synth seed {}: closed-chain IK at {} Hz, RNEA", opts.seed, opts.ik_rate_hz));
    let path = dir.join("propulsion.truth.parquet");
    crate::parquet_io::write_timeseries(&ts, &path)?;
    let mean = |key: &str| {
        let v: Vec<f64> = cycles.iter().filter_map(|c| c[key].as_f64()).collect();
        if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
    };
    let q_range: Vec<serde_json::Value> = jn
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let (lo, hi) =
                motion.q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), q| (l.min(q[j]), h.max(q[j])));
            json!({"joint": name, "min": lo.to_degrees(), "max": hi.to_degrees()})
        })
        .collect();
    let peak_ft = (0..n).map(|i| hand_load(setup, prog, i as f64 / rate).0[1]).fold(f64::NEG_INFINITY, f64::max);
    let plant = &setup.plant;
    let truth = json!({
        "generator": format!("propel synth seed {}", opts.seed),
        "subject": sub.id,
        "clock": "marker clock (s); the lever sensor clock = marker clock - 0.25 s",
        "cycles": cycles,
        "mean_period_s": mean("period_s"),
        "mean_push_percent": 100.0 * mean("push_fraction"),
        "mean_wheel_rate_rad_s": mean("mean_wheel_rate_rad_s"),
        "lever_min_deg": LEVER_MIN_DEG, "lever_max_deg": LEVER_MAX_DEG,
        "clutch": {"gear_ratio": plant.gear_ratio, "engaged_push_phase": [ENGAGE_FROM_U, ENGAGE_TO_U],
                   "wheel_rate_at_engagement_rad_s": prog.w_lo,
                   "coasting_deceleration_rad_s2": prog.drive.alpha,
                   "wheel_inertia_kgm2": prog.drive.m_eq,
                   "lever_mass_kg": plant.lever_mass_kg, "lever_com_m": plant.lever_com_m,
                   "lever_inertia_kgm2": plant.lever_inertia_kgm2},
        "load": {"chair_mass_kg": CHAIR_MASS_KG, "total_mass_kg": sub.mass_kg + CHAIR_MASS_KG,
                 "slope_deg": SLOPE_DEG, "rolling_coefficient": ROLLING_COEFF, "wheel_radius_m": WHEEL_RADIUS_M,
                 "wheel_speed_rad_s": WHEEL_SPEED_RAD_S, "resistance_n": setup.f_res,
                 "power_w": setup.f_res * v,
                 "peak_tangential_force_n": peak_ft},
        "ik": {"rate_hz": opts.ik_rate_hz, "max_grip_residual_m": motion.max_residual_m,
               "min_shoulder_elv_rad": motion.min_shoulder_elv,
               "iterations_per_solve": motion.iterations as f64 / (2.0 * motion.q.len() as f64),
               "q_range_deg": q_range},
    });
    let path = dir.join("propulsion.truth.json");
    write_file(&path, format!("{:#}\n", truth).as_bytes())
}
