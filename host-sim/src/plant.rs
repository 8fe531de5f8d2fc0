//! The simulated crane: rigid-body chain plus hydraulics, integrated by
//! fixed-step RK4 (default step 1 ms). Every stage evaluates the
//! hydraulics and the bias torques; the mass matrix is factorized once per
//! step. State: joint positions and velocities, chamber pressures, spool
//! positions and the valve-electronics state (backlash of each command).
//!
//! Valve quirks of a real crane act on the command before the spool lag:
//! hysteresis as a backlash (play) band, the spool target moves only when
//! the command leaves the band around it, then a null offset is added.

use serde::Serialize;

use crane_motions::crane::Crane;

use crate::error::SimError;
use crate::hydraulics::{Hydraulics, SizingReport};
use crate::params::PlantParams;
use crate::rigid_body::Chain;

/// Default integration step [s].
pub const DEFAULT_DT: f64 = 1e-3;

/// Pressure of each cylinder's lower chamber when the crane comes to rest
/// [Pa]: 2 MPa, above the valves' 1 MPa minimum back pressure
/// (`valves.min_back_pressure_pa`), so that no chamber starts near
/// cavitation. The bake's recordings and every replay start from it: a
/// table replayed from another preload starts from other static pressures
/// than it was recorded and calibrated with.
pub const REST_PRELOAD_PA: f64 = 2e6;

/// Speed scale of the tanh-smoothed Coulomb friction [m/s or rad/s]: below
/// it friction acts like a strong viscous damper. 1 cm/s keeps that damper
/// within RK4’s stability region at the 1 ms step.
const STICTION_SPEED: f64 = 1e-2;

/// Pressure floor (cavitation) [Pa].
const MIN_PRESSURE: f64 = 1e4;

/// The plant state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlantState {
    /// Simulated time [s].
    pub t: f64,
    /// Joint positions [rad, rad, rad, m].
    pub q: [f64; 4],
    /// Joint velocities.
    pub qd: [f64; 4],
    /// Chamber A pressures [Pa].
    pub pa: [f64; 4],
    /// Chamber B pressures [Pa].
    pub pb: [f64; 4],
    /// Spool positions (−1 … 1).
    pub spool: [f64; 4],
    /// Spool targets after the hysteresis band (−1 … 1), held between
    /// controller ticks.
    pub valve_target: [f64; 4],
}

/// Time derivative of a state (t component unused).
type Derivative = PlantState;

impl PlantState {
    fn plus(&self, d: &Derivative, h: f64) -> PlantState {
        let add = |a: &[f64; 4], b: &[f64; 4]| std::array::from_fn(|i| a[i] + h * b[i]);
        PlantState {
            t: self.t + h,
            q: add(&self.q, &d.q),
            qd: add(&self.qd, &d.qd),
            pa: add(&self.pa, &d.pa),
            pb: add(&self.pb, &d.pb),
            spool: add(&self.spool, &d.spool),
            valve_target: self.valve_target,
        }
    }

    fn is_finite(&self) -> bool {
        [self.q, self.qd, self.pa, self.pb, self.spool]
            .iter()
            .flatten()
            .all(|v| v.is_finite())
    }

    /// ΔP = p_A − p_B per actuator [Pa].
    pub fn differential_pressures(&self) -> [f64; 4] {
        std::array::from_fn(|j| self.pa[j] - self.pb[j])
    }
}

/// A simulated crane.
#[derive(Debug, Clone)]
pub struct Plant {
    /// Rigid-body model.
    pub chain: Chain,
    /// Hydraulics.
    pub hydraulics: Hydraulics,
    /// How the valves were sized.
    pub sizing: SizingReport,
    /// Null offset of each spool, fraction of stroke.
    pub null_offset: [f64; 4],
    /// Hysteresis band of each valve, fraction of stroke.
    pub hysteresis: [f64; 4],
    /// Integration step of the replays on this plant [s]: [`DEFAULT_DT`]
    /// unless set ([`Plant::with_step`], the CLIs' `--dt`).
    pub step_s: f64,
    spool_time_constant: f64,
}

impl Plant {
    /// A plant from parameters, with valves sized for the crane's Table II
    /// velocity limits on these same parameters.
    pub fn new(params: &PlantParams, crane: &Crane) -> Plant {
        Plant::build(params, crane, params)
    }

    /// A plant with the dynamics of `params` whose valves are the ones sized
    /// for `sizing` (the catalogue valve chosen on the nominal model: every
    /// crane of a fleet carries the same valve part), then altered by
    /// `params`' quirks: per-edge flow gains, overlap, null offset,
    /// hysteresis.
    pub fn build(params: &PlantParams, crane: &Crane, sizing: &PlantParams) -> Plant {
        let sizing_chain = sizing.chain(crane);
        let (mut hydraulics, report) = Hydraulics::new(
            sizing,
            &sizing_chain,
            crane.limits.qd_max,
            crane.limits.qd_min,
        );
        let (dynamics, _) = Hydraulics::new(
            params,
            &params.chain(crane),
            crane.limits.qd_max,
            crane.limits.qd_min,
        );
        let quirks = params.valve_quirks();
        for (j, (act, own)) in hydraulics
            .actuators
            .iter_mut()
            .zip(dynamics.actuators)
            .enumerate()
        {
            let valve = act.valve;
            *act = own;
            for d in 0..2 {
                act.valve.meter_in[d] = valve.meter_in[d] * quirks.meter_in_gain[j][d];
                act.valve.meter_out[d] = valve.meter_out[d] * quirks.meter_out_gain[j][d];
            }
            act.overlap = quirks.overlap[j];
        }
        hydraulics.params = params.clone();
        Plant {
            chain: params.chain(crane),
            hydraulics,
            sizing: report,
            null_offset: quirks.null_offset,
            hysteresis: quirks.hysteresis,
            step_s: DEFAULT_DT,
            spool_time_constant: 1.0 / (2.0 * std::f64::consts::PI * params.valves.bandwidth_hz),
        }
    }

    /// The same plant integrated at `step_s` in replays.
    pub fn with_step(mut self, step_s: f64) -> Plant {
        self.step_s = step_s;
        self
    }

    /// The crane at rest at `q`, valves closed, chamber pressures holding
    /// gravity with the lower chamber at `preload` Pa ([`REST_PRELOAD_PA`]
    /// in the bake's recordings and in every replay: both must start from
    /// the same state).
    pub fn at_rest(&self, q: [f64; 4], preload: f64) -> PlantState {
        let gravity = self.chain.gravity_torques(&q);
        let mut pa = [0.0; 4];
        let mut pb = [0.0; 4];
        for j in 0..4 {
            let act = &self.hydraulics.actuators[j];
            let (_, arm) = act.geometry.at(q[j]);
            let force = gravity[j] / arm;
            let a_side = (force + preload * act.area_b) / act.area_a;
            if a_side >= preload {
                pa[j] = a_side;
                pb[j] = preload;
            } else {
                pa[j] = preload;
                pb[j] = (preload * act.area_a - force) / act.area_b;
            }
        }
        PlantState {
            t: 0.0,
            q,
            qd: [0.0; 4],
            pa,
            pb,
            spool: self.null_offset,
            valve_target: [0.0; 4],
        }
    }

    /// Cylinder force of actuator `j` (hydraulic − friction + end stop) and
    /// its moment arm.
    fn actuator_force(&self, j: usize, s: &PlantState) -> (f64, f64, f64) {
        let act = &self.hydraulics.actuators[j];
        let stops = &self.hydraulics.params.end_stops;
        let (pos, arm) = act.geometry.at(s.q[j]);
        let speed = arm * s.qd[j];
        let friction =
            act.friction_coulomb * (speed / STICTION_SPEED).tanh() + act.friction_viscous * speed;
        let stop = if pos < 0.0 {
            -stops.stiffness * pos - stops.damping * speed.min(0.0)
        } else if pos > act.stroke {
            -stops.stiffness * (pos - act.stroke) - stops.damping * speed.max(0.0)
        } else {
            0.0
        };
        let force = s.pa[j] * act.area_a - s.pb[j] * act.area_b - friction + stop;
        (force, arm, pos)
    }

    /// The state derivative under valve commands `u` (−1 … 1).
    pub fn derivative(&self, s: &PlantState, u: &[f64; 4]) -> Option<Derivative> {
        let mass = self.chain.factorized_mass(&s.q)?;
        Some(self.derivative_with(&mass, s, u))
    }

    /// The state derivative with a given factorized mass matrix.
    fn derivative_with(
        &self,
        mass: &nalgebra::Cholesky<f64, nalgebra::Const<4>>,
        s: &PlantState,
        u: &[f64; 4],
    ) -> Derivative {
        let beta = self.hydraulics.params.fluid.bulk_modulus_pa;
        let mut tau = [0.0; 4];
        let mut d = PlantState {
            t: 1.0,
            q: s.qd,
            qd: [0.0; 4],
            pa: [0.0; 4],
            pb: [0.0; 4],
            spool: [0.0; 4],
            valve_target: [0.0; 4],
        };
        for j in 0..4 {
            let act = &self.hydraulics.actuators[j];
            let (force, arm, pos) = self.actuator_force(j, s);
            tau[j] = arm * force;
            let speed = arm * s.qd[j];
            let (qa, qb) = self
                .hydraulics
                .chamber_flows(j, s.spool[j], s.pa[j], s.pb[j]);
            let inside = pos.clamp(0.0, act.stroke);
            let va = act.dead_volume + act.area_a * inside;
            let vb = act.dead_volume + act.area_b * (act.stroke - inside);
            d.pa[j] = beta / va * (qa - act.area_a * speed);
            d.pb[j] = beta / vb * (qb + act.area_b * speed);
            if s.pa[j] <= MIN_PRESSURE && d.pa[j] < 0.0 {
                d.pa[j] = 0.0;
            }
            if s.pb[j] <= MIN_PRESSURE && d.pb[j] < 0.0 {
                d.pb[j] = 0.0;
            }
            d.spool[j] = (u[j].clamp(-1.0, 1.0) - s.spool[j]) / self.spool_time_constant;
        }
        d.qd = self.chain.forward_with(mass, &s.q, &s.qd, &tau);
        d
    }

    /// One RK4 step of `dt` seconds under constant commands `u`.
    pub fn step(&self, s: &mut PlantState, u: &[f64; 4], dt: f64) -> Result<(), SimError> {
        let unstable = SimError::Unstable { t: s.t, dt };
        // M(q) is factorized once per step, at its midpoint estimate q + q̇·dt/2,
        // and held for the four stages (q changes by < 1 mrad in a step);
        // the bias torques and the hydraulics are evaluated at every stage.
        let mid: [f64; 4] = std::array::from_fn(|i| s.q[i] + 0.5 * dt * s.qd[i]);
        let Some(mass) = self.chain.factorized_mass(&mid) else {
            return Err(unstable);
        };
        let k1 = self.derivative_with(&mass, s, u);
        let k2 = self.derivative_with(&mass, &s.plus(&k1, dt / 2.0), u);
        let k3 = self.derivative_with(&mass, &s.plus(&k2, dt / 2.0), u);
        let k4 = self.derivative_with(&mass, &s.plus(&k3, dt), u);
        let t = s.t;
        let mut next = s
            .plus(&k1, dt / 6.0)
            .plus(&k2, dt / 3.0)
            .plus(&k3, dt / 3.0)
            .plus(&k4, dt / 6.0);
        next.t = t + dt;
        for j in 0..4 {
            next.pa[j] = next.pa[j].max(MIN_PRESSURE);
            next.pb[j] = next.pb[j].max(MIN_PRESSURE);
        }
        // a pressure beyond 10× the relief setting means the step diverged
        let limit = 10.0 * self.hydraulics.params.supply.relief_pa;
        if !next.is_finite() || next.pa.iter().chain(&next.pb).any(|p| *p > limit) {
            return Err(unstable);
        }
        *s = next;
        Ok(())
    }

    /// Advances `duration` seconds (a whole number of `dt` steps, rounded)
    /// under constant commands (zero-order hold).
    pub fn advance(
        &self,
        s: &mut PlantState,
        u: &[f64; 4],
        duration: f64,
        dt: f64,
    ) -> Result<(), SimError> {
        let steps = (duration / dt).round().max(1.0) as usize;
        let h = duration / steps as f64;
        let spool_input = self.valve_input(s, u);
        for _ in 0..steps {
            self.step(s, &spool_input, h)?;
        }
        Ok(())
    }

    /// The spool target a command tick produces: the command moves the
    /// backlash output only by what leaves the hysteresis band
    /// (`s.valve_target` is updated), then the null offset is added.
    pub fn valve_input(&self, s: &mut PlantState, u: &[f64; 4]) -> [f64; 4] {
        std::array::from_fn(|j| {
            let half = 0.5 * self.hysteresis[j];
            let c = u[j].clamp(-1.0, 1.0);
            let y = &mut s.valve_target[j];
            if c > *y + half {
                *y = c - half;
            } else if c < *y - half {
                *y = c + half;
            }
            (*y + self.null_offset[j]).clamp(-1.0, 1.0)
        })
    }
}
