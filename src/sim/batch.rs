//! Lane batches: [`LANES`] independent simulations of one plant (same model, same plant
//! parameters, each its own controller and state) stepped in lockstep, so the arithmetic that
//! dominates a step (forward kinematics with velocities, the articulated-body algorithm with
//! the grip wrenches, the controller's gravity torques g(q)) runs across SIMD lanes in
//! structure-of-arrays form ([`crate::real::F64x4`]). This is how the optimiser evaluates the
//! individuals of one generation ([`crate::optim::problem::Problem::evaluate_batch`]).
//!
//! # Bit for bit the scalar loop
//!
//! Each lane computes exactly what [`super::run::run_steps`] computes for its simulation alone:
//! the lane algorithms are the same generic code as the scalar ones ([`crate::real::Real`]:
//! per-lane IEEE operations, the same sine/cosine), and everything with data-dependent branches
//! (the grip springs' rotational part, the passive joint limits, the clutch/ratchet
//! complementarity problem, the phase rule, the oscillators, the torque clipping, the
//! divergence checks, the observers) runs per lane through the very functions the scalar
//! plant, controller and loop call ([`Plant::grip_load`], [`Plant::add_limit_torques`],
//! [`Plant::finish_step`], [`Controller::step_with_gravity`], `check_state`). A lane that
//! diverges is reported to its observer as the scalar loop reports it and stops being
//! observed; its arithmetic continues on a copy of its start state (so no NaN runs through
//! the lanes) until the batch ends. Nothing is allocated per step.

use super::SimError;
use super::clutch::PreparedClutch;
use super::controller::{Controller, LeverSense};
use super::plant::{Plant, PlantState, StepInfo, frame_origin, frame_rotation};
use super::run::{StepObserver, check_state};
use crate::dynamics::{self, Data, ExternalWrench, Motion};
use crate::real::{F64x4, LANES, lane_m3, lane_v3};
use nalgebra::{SimdValue, Vector3};

/// Gathers lane `l`'s value of every joint of `lanes` into `out`.
#[inline]
fn extract(lanes: &[F64x4], l: usize, out: &mut [f64]) {
    for (o, v) in out.iter_mut().zip(lanes) {
        *o = v.0[l];
    }
}

/// The plant of a lane batch: the scalar plant (parameters, pivots, limits, clutch: its
/// per-lane pieces) and lane workspaces for the arm dynamics.
pub struct PlantBatch<'m> {
    plant: Plant<'m>,
    clutch: PreparedClutch,
    data: Data<F64x4>,
    q: Vec<F64x4>,
    qd: Vec<F64x4>,
    tau: Vec<F64x4>,
    fext: [ExternalWrench<F64x4>; 2],
    /// One lane's torques (scratch).
    tau_lane: Vec<f64>,
}

impl<'m> PlantBatch<'m> {
    /// A batch of `plant`'s simulations (the plant is moved in; its parameters hold for every lane).
    pub fn new(plant: Plant<'m>) -> Self {
        let model = plant.model();
        let n = model.nq();
        let grip = plant.grip_frames();
        let zero = Vector3::zeros();
        let wrench = |frame| ExternalWrench { frame, point: zero, force: zero, moment: zero };
        PlantBatch {
            data: Data::new(model),
            q: vec![F64x4::splat(0.0); n],
            qd: vec![F64x4::splat(0.0); n],
            tau: vec![F64x4::splat(0.0); n],
            fext: [wrench(grip[0]), wrench(grip[1])],
            tau_lane: vec![0.0; n],
            clutch: PreparedClutch::new(plant.clutch_system()),
            plant,
        }
    }

    /// The scalar plant (parameters, limits; for the divergence checks).
    pub fn plant(&self) -> &Plant<'m> {
        &self.plant
    }

    /// The forward kinematics with velocities of every lane's state (placements, world
    /// placements, body velocities), which the controller's gravity torques
    /// ([`PlantBatch::gravity`]) and the next [`PlantBatch::step`] use. States must have nq
    /// entries (the batch's owner checks this once).
    pub fn kinematics(&mut self, states: &[PlantState; LANES]) {
        let n = self.plant.model().nq();
        for i in 0..n {
            for (l, st) in states.iter().enumerate() {
                self.q[i].0[l] = st.q[i];
                self.qd[i].0[l] = st.qd[i];
            }
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.kinematics_avx2() };
        }
        self.kinematics_lanes()
    }

    #[inline(always)]
    fn kinematics_lanes(&mut self) {
        // Lengths are right by construction (the checks of forward_kinematics_velocity).
        let model = self.plant.model();
        dynamics::kinematics::placements(model, &mut self.data, &self.q);
        dynamics::kinematics::velocities(model, &mut self.data, &self.qd);
    }

    /// [`PlantBatch::kinematics_lanes`] compiled for AVX2 (one instruction per 4 lanes; no FMA,
    /// so the same numbers as the baseline build).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn kinematics_avx2(&mut self) {
        self.kinematics_lanes()
    }

    /// g(q) of every lane (N·m), from the placements of the last [`PlantBatch::kinematics`]:
    /// lane `l` is [`crate::dynamics::gravity_torques`] of that lane's q.
    pub fn gravity(&mut self) -> &[F64x4] {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            unsafe { self.gravity_avx2() };
            return &self.data.g;
        }
        self.gravity_lanes();
        &self.data.g
    }

    #[inline(always)]
    fn gravity_lanes(&mut self) {
        dynamics::rnea::gravity_after_kinematics(self.plant.model(), &mut self.data);
    }

    /// [`PlantBatch::gravity_lanes`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn gravity_avx2(&mut self) {
        self.gravity_lanes()
    }

    /// Advances every lane's state by one step with that lane's torques (`tau[l]`, N·m, model
    /// order), after [`PlantBatch::kinematics`] of these states: lane `l` ends exactly where
    /// [`Plant::step`] would take `states[l]` with `tau[l]`, and `infos[l]` is what it would
    /// return.
    pub fn step(&mut self, states: &mut [PlantState; LANES], tau: [&[f64]; LANES], infos: &mut [StepInfo; LANES]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.step_avx2(states, tau, infos) };
        }
        self.step_lanes(states, tau, infos)
    }

    /// [`PlantBatch::step`] compiled for AVX2 (one instruction per 4 lanes; no FMA, so the same
    /// numbers as the baseline build).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn step_avx2(&mut self, states: &mut [PlantState; LANES], tau: [&[f64]; LANES], infos: &mut [StepInfo; LANES]) {
        self.step_lanes(states, tau, infos)
    }

    #[inline(always)]
    fn step_lanes(&mut self, states: &mut [PlantState; LANES], tau: [&[f64]; LANES], infos: &mut [StepInfo; LANES]) {
        let model = self.plant.model();
        let grip = self.plant.grip_frames();
        let mut lever_torque = [[0.0; 2]; LANES];
        for s in 0..2 {
            let pg = frame_origin(model, &self.data, grip[s]);
            let r = frame_rotation(model, &self.data, grip[s]);
            let vel = dynamics::frame_velocity_world(model, &self.data, grip[s], &Vector3::zeros())
                .unwrap_or(Motion { lin: Vector3::zeros(), ang: Vector3::zeros() });
            for l in 0..LANES {
                let v = Motion { lin: lane_v3(&vel.lin, l), ang: lane_v3(&vel.ang, l) };
                let (f, m, t) =
                    self.plant.grip_load(s, &states[l], &lane_v3(&pg, l), &v, &lane_m3(&r, l), &mut infos[l]);
                for c in 0..3 {
                    self.fext[s].force[c].0[l] = f[c];
                    self.fext[s].moment[c].0[l] = m[c];
                }
                lever_torque[l][s] = t;
            }
        }
        for l in 0..LANES {
            self.tau_lane.copy_from_slice(tau[l]);
            self.plant.add_limit_torques(&states[l].q, &states[l].qd, &mut self.tau_lane, &mut infos[l]);
            for (t, v) in self.tau.iter_mut().zip(&self.tau_lane) {
                t.0[l] = *v;
            }
        }
        let qdd = dynamics::aba::aba_after_kinematics(model, &mut self.data, &self.qd, &self.tau, &self.fext);
        let dt = self.plant.params().dt_s;
        for (l, st) in states.iter_mut().enumerate() {
            for (v, a) in st.qd.iter_mut().zip(qdd) {
                *v += dt * a.0[l];
            }
            self.plant.finish_step(st, lever_torque[l], &mut infos[l], |lf, wf| self.clutch.solve(lf, wf));
        }
    }
}

/// The controllers of a lane batch: one scalar controller per lane (phase rule, oscillators,
/// clipping), fed the gravity torques the plant batch computes for all lanes at once.
pub struct ControllerBatch<'m> {
    lanes: [Controller<'m>; LANES],
    g: Vec<f64>,
}

impl<'m> ControllerBatch<'m> {
    /// A batch of the given controllers (all of the same model).
    pub fn new(lanes: [Controller<'m>; LANES]) -> Self {
        let n = lanes[0].model().nq();
        ControllerBatch { g: vec![0.0; n], lanes }
    }

    /// Lane `l`'s controller.
    pub fn lane(&self, l: usize) -> &Controller<'m> {
        &self.lanes[l]
    }

    /// One control step of every lane: what [`Controller::step`] does for `states[l]` and
    /// `sense[l]`, the gravity torques from `plant` (after its [`PlantBatch::kinematics`] of
    /// these states).
    pub fn step(&mut self, plant: &mut PlantBatch, states: &[PlantState; LANES], sense: &[LeverSense; LANES], dt: f64) {
        let gravity = if self.lanes.iter().any(Controller::uses_gravity) { Some(plant.gravity()) } else { None };
        for (l, c) in self.lanes.iter_mut().enumerate() {
            if let Some(g) = gravity {
                extract(g, l, &mut self.g);
            }
            c.step_with_gravity(&states[l].q, &states[l].qd, &sense[l], dt, &self.g);
        }
    }
}

/// [`super::run::run_steps`] for a lane batch: lane `l` runs `steps` steps from `states[l]`
/// with controller `l` and is shown to `observers[l]` exactly as the scalar loop shows its one
/// simulation. Returns per lane Ok or the divergence ([`SimError::Diverged`]) that ended it
/// (the observer saw [`StepObserver::diverged`]); a diverged lane's state is meaningless
/// afterwards. `start` is the state a diverged lane continues from (any valid state).
pub fn run_steps_batch<O: StepObserver>(
    plant: &mut PlantBatch,
    controller: &mut ControllerBatch,
    states: &mut [PlantState; LANES],
    start: &PlantState,
    steps: usize,
    observers: &mut [O; LANES],
) -> [Result<(), SimError>; LANES] {
    let dt = plant.plant().params().dt_s;
    let every = plant.plant().params().control_every();
    let control_dt = every as f64 * dt;
    let mut out: [Result<(), SimError>; LANES] = std::array::from_fn(|_| Ok(()));
    let mut alive = [true; LANES];
    let mut engaged = [[false; 2]; LANES];
    let mut infos = [StepInfo::nan(); LANES];
    for k in 0..=steps {
        plant.kinematics(states);
        if k % every == 0 {
            let sense = std::array::from_fn(|l| LeverSense { angle: states[l].lever_angle, engaged: engaged[l] });
            controller.step(plant, states, &sense, control_dt);
        }
        for l in 0..LANES {
            if alive[l] {
                let c = controller.lane(l);
                observers[l].control(k, &states[l], c.torques(), c.phase());
            }
        }
        if k == steps {
            for l in 0..LANES {
                if alive[l] {
                    let c = controller.lane(l);
                    observers[l].stepped(k, &states[l], c.torques(), c.phase(), None);
                }
            }
            break;
        }
        let t_before: [f64; LANES] = std::array::from_fn(|l| states[l].t);
        let tau = std::array::from_fn(|l| controller.lane(l).torques());
        plant.step(states, tau, &mut infos);
        for l in 0..LANES {
            if !alive[l] {
                continue;
            }
            engaged[l] = infos[l].clutch_engaged;
            if let Some((t_s, cause)) = check_state(plant.plant(), &states[l], &infos[l], t_before[l]) {
                observers[l].diverged(k, &infos[l]);
                out[l] = Err(SimError::Diverged { t_s, cause });
                alive[l] = false;
                states[l].clone_from(start);
                continue;
            }
            let c = controller.lane(l);
            observers[l].stepped(k, &states[l], c.torques(), c.phase(), Some(&infos[l]));
        }
        if !alive.iter().any(|a| *a) {
            break;
        }
    }
    out
}
