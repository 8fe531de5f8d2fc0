//! The simulated crane: rigid-body chain plus hydraulics, integrated by
//! RK4 with the step the physics allows. State: joint positions and
//! velocities, chamber pressures, spool positions and the
//! valve-electronics state (backlash of each command).
//!
//! The integrator ([`Plant::advance`]): every interval of the largest step
//! (`--dt`, default one 10 ms controller tick) is integrated by RK4 steps
//! of that length, halved (up to [`MAX_HALVINGS`] times) wherever the
//! state's stiffest rate ρ (`Plant::step_rates`) would put ρ·h beyond
//! [`STABILITY_BUDGET`], and shortened ahead of the events that need a
//! small step: end-stop contact (the stop's stiffness enters ρ once a joint
//! can reach its stop within the step), relief-valve opening (the relief's
//! flow gain enters ρ once a chamber can reach its setting) and the
//! cavitation floor (a chamber that would fall through it within the step
//! takes shorter ones until it would not). ρ is estimated per joint from the
//! linearized joint: hydraulic stiffness β(A_A²/V_A + A_B²/V_B), friction
//! damping (the smoothed Coulomb term's slope plus the viscous one), the
//! stop's stiffness and damping in contact, and the joint's entry of M⁻¹;
//! per chamber from the relief's flow gain; and the spool lag. Away from
//! these the crane's fastest mode is the boom's hydraulic-mechanical
//! oscillation, |λ| ≈ 190 /s, which the accuracy budget
//! ([`OSCILLATION_BUDGET`]) holds to 5 ms steps; at rest the friction
//! slope (a decay, |λ| up to ≈ 420 /s) needs stability only, which 5 ms
//! steps have.
//!
//! What is evaluated how often: the hydraulics (flows, chamber pressures,
//! friction, end stops, spools) at every stage; the bias torques h(q, q̇)
//! once per step, at its start, and held over its four stages (gravity is
//! constant on the held frames, and the velocity terms, Coriolis and
//! centrifugal, are about 1% of it at Table II speeds and change by a few
//! percent within a 5 ms step); the rigid body (frames, mass matrix and its
//! inverse, the cylinders' geometry) once per interval of the largest
//! step, at its midpoint estimate, held for the steps and halvings inside
//! it (`Held`). The accuracy this costs is measured against fixed
//! 0.25 ms steps (`crane-sim bench`) and against an RK4 that evaluates the
//! whole rigid body at every stage (`host-sim/tests/plant.rs`).
//!
//! Valve quirks of a real crane act on the command before the spool lag:
//! hysteresis as a backlash (play) band, the spool target moves only when
//! the command leaves the band around it, then a null offset is added.

use serde::Serialize;

use crane_motions::crane::Crane;

use crate::error::SimError;
use crate::params::PlantParams;
use crate::sim::hydraulics::{Hydraulics, SizingReport};
use crate::sim::rigid_body::Chain;

pub use crate::build::sessions::DEFAULT_DT;

/// Largest ρ·h an RK4 step may take [-]: RK4 is stable up to 2.78 on the
/// negative real axis and 2.83 on the imaginary axis (and further in
/// between); 2.5 leaves room for the per-joint estimate of ρ missing the
/// joints' coupling.
pub const STABILITY_BUDGET: f64 = 2.5;

/// Largest |λ|·h an RK4 step may take on an oscillatory (complex) mode
/// [-]: RK4's amplification on iy is |R(iy)| = 0.978 at y = 1.25, with a
/// phase 1% short, so the chamber-pressure oscillation of a valve opening
/// (|λ| ≈ 190–250 /s) keeps its amplitude within 2.2% and its phase within
/// 1% per step, while 5 ms steps still cover it (a 10 ms step, |λ|h ≈ 2,
/// is stable but misses the first 0.1 s of that transient by several MPa:
/// `end_stop_contact_agrees_with_the_fine_step`). Decaying (real) modes
/// need stability only.
pub const OSCILLATION_BUDGET: f64 = 1.25;

/// Most halvings of the largest step [-]: 2⁻⁸ of a 10 ms tick is 39 µs,
/// enough for the stiffest event (an end stop: ρ ≈ 1,000 /s, or the relief
/// of a nearly empty chamber: ≈ 3,500 /s).
pub const MAX_HALVINGS: u32 = 8;

/// Pressure of each cylinder's lower chamber when the crane comes to rest
/// \[Pa\]: 2 MPa, above the valves' 1 MPa minimum back pressure
/// (`valves.min_back_pressure_pa`), so that no chamber starts near
/// cavitation. The bake's recordings and every replay start from it: a
/// table replayed from another preload starts from other static pressures
/// than it was recorded and calibrated with.
pub const REST_PRELOAD_PA: f64 = 2e6;

/// The lower chambers' pressures a crane comes to rest at after a move
/// \[Pa\]: 0.05 … 3.0 MPa. A real start follows a move (the last
/// motion, or the operator's joystick), and the move sets the level: half
/// a second after the end of the lab crane's library motions this
/// simulator leaves the cylinders' lower chambers at 0.03–2.89 MPa
/// (`cargo run --release -p crane-sim --example rest_preload`; the lower
/// end taken up to 0.05 MPa, 50 kPa of gauge pressure, as the lowest
/// a chamber holds with its check valves), and [`REST_PRELOAD_PA`] is a
/// crane set down with some back pressure. Every seeded play of a table
/// (the bake's calibration, validation and oil plays, the working day's
/// runs) starts at a level drawn in this range from its seed
/// ([`seeded_rest_preload`]); the commissioning kit's tracking sessions
/// start at [`REST_PRELOAD_PA`].
pub const REST_PRELOAD_RANGE_PA: [f64; 2] = [0.05e6, 3.0e6];

/// The rest level of the play seeded `seed`, uniform in
/// [`REST_PRELOAD_RANGE_PA`] (its own stream of the seed, so the run's
/// start offset and sensor noise do not change with it).
pub fn seeded_rest_preload(seed: u64) -> f64 {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x9E57_10AD);
    let [low, high] = REST_PRELOAD_RANGE_PA;
    rng.gen_range(low..=high)
}

/// Speed scale of the tanh-smoothed Coulomb friction [m/s or rad/s]: below
/// it friction acts like a strong viscous damper, F_c / 1 cm/s, chosen to
/// stay within RK4's stability region at a 1 ms step; the integrator counts
/// its slope in the step it takes (at rest |λ| ≈ 420 /s: 5 ms steps).
const STICTION_SPEED: f64 = 1e-2;

/// tanh(x) from one `exp`, (1 − e^(−2|x|)) / (1 + e^(−2|x|)) with the sign
/// of x, and x − x³/3 + 2x⁵/15 below |x| = 1e-3 (where 1 − e^(−2|x|)
/// cancels): within 1e-13 relative of `f64::tanh` (tested), at about half
/// libm's cost (its `expm1` is what makes it exact to the ulp). The
/// friction term evaluates it at every stage.
pub fn fast_tanh(x: f64) -> f64 {
    if x.abs() < 1e-3 {
        let x2 = x * x;
        return x * (1.0 - x2 / 3.0 + 2.0 * x2 * x2 / 15.0);
    }
    let e = (-2.0 * x.abs()).exp();
    ((1.0 - e) / (1.0 + e)).copysign(x)
}

/// Pressure floor (cavitation) [Pa].
const MIN_PRESSURE: f64 = 1e4;

/// The plant state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlantState {
    /// Simulated time \[s\].
    pub t: f64,
    /// Joint positions [rad, rad, rad, m].
    pub q: [f64; 4],
    /// Joint velocities.
    pub qd: [f64; 4],
    /// Chamber A pressures \[Pa\].
    pub pa: [f64; 4],
    /// Chamber B pressures \[Pa\].
    pub pb: [f64; 4],
    /// Spool positions (−1 … 1).
    pub spool: [f64; 4],
    /// Spool targets after the hysteresis band (−1 … 1), held between
    /// controller ticks.
    pub valve_target: [f64; 4],
}

/// Time derivative of a state (t component unused).
type Derivative = PlantState;

/// The rates that bound a step ([`Plant::step_rates`]).
struct StepRates {
    /// The stiffest rate of the state as it is [1/s].
    now: f64,
    /// Per event (4 end-stop contacts, 8 reliefs): the time until it
    /// starts [s] (0 while on, ∞ if not approached) and its rate [1/s].
    events: [(f64, f64); 12],
    /// Time until the first chamber reaches the cavitation floor [s].
    floor_in: f64,
}

/// What the integrator holds over one interval of the largest step: the
/// rigid-body quantities at the interval's midpoint configuration q_m
/// (frames, M⁻¹) and each actuator's geometry there, which the stages
/// continue to second order: s(q) = s_m + a_m·Δq + ½a′_m·Δq², a(q) = a_m +
/// a′_m·Δq with a the moment arm ds/dq. Over a 10 ms interval q moves by
/// at most ~3 mrad (or mm); the bias torques are evaluated on the held
/// frames at the start of each step.
struct Held {
    q: [f64; 4],
    frames: crate::sim::rigid_body::Frames,
    inverse_mass: nalgebra::Matrix4<f64>,
    /// Per actuator: position, moment arm and the arm's slope at `q`.
    geometry: [(f64, f64, f64); 4],
}

impl Held {
    /// Position and moment arm of actuator `j` at joint value `q`.
    fn geometry(&self, j: usize, q: f64) -> (f64, f64) {
        let (pos, arm, slope) = self.geometry[j];
        let dq = q - self.q[j];
        (pos + dq * (arm + 0.5 * slope * dq), arm + slope * dq)
    }

    /// The diagonal of M⁻¹.
    fn inverse_mass_diagonal(&self) -> [f64; 4] {
        std::array::from_fn(|j| self.inverse_mass[(j, j)])
    }
}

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

    /// self + h·(k1 + 2k2 + 2k3 + k4)/6, in one pass (the RK4 update).
    fn rk4_combination(&self, h: f64, [k1, k2, k3, k4]: [&Derivative; 4]) -> PlantState {
        let combine = |x: &[f64; 4], a: &[f64; 4], b: &[f64; 4], c: &[f64; 4], d: &[f64; 4]| {
            std::array::from_fn(|i| x[i] + h / 6.0 * (a[i] + 2.0 * (b[i] + c[i]) + d[i]))
        };
        PlantState {
            t: self.t + h,
            q: combine(&self.q, &k1.q, &k2.q, &k3.q, &k4.q),
            qd: combine(&self.qd, &k1.qd, &k2.qd, &k3.qd, &k4.qd),
            pa: combine(&self.pa, &k1.pa, &k2.pa, &k3.pa, &k4.pa),
            pb: combine(&self.pb, &k1.pb, &k2.pb, &k3.pb, &k4.pb),
            spool: combine(&self.spool, &k1.spool, &k2.spool, &k3.spool, &k4.spool),
            valve_target: self.valve_target,
        }
    }

    fn is_finite(&self) -> bool {
        [self.q, self.qd, self.pa, self.pb, self.spool]
            .iter()
            .flatten()
            .all(|v| v.is_finite())
    }

    /// ΔP = p_A − p_B per actuator \[Pa\].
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
    /// Integration step of the replays on this plant \[s\]: [`DEFAULT_DT`]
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
        let sizing_chain = Chain::of(sizing, crane);
        let (mut hydraulics, report) = Hydraulics::new(
            sizing,
            &sizing_chain,
            crane.limits.qd_max,
            crane.limits.qd_min,
        );
        let (dynamics, _) = Hydraulics::new(
            params,
            &Chain::of(params, crane),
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
            chain: Chain::of(params, crane),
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

    /// Cylinder force of actuator `j` (hydraulic − friction + end stop) at
    /// cylinder position `pos` with moment arm `arm`.
    fn actuator_force(&self, j: usize, s: &PlantState, pos: f64, arm: f64) -> f64 {
        let act = &self.hydraulics.actuators[j];
        let stops = &self.hydraulics.params.end_stops;
        let speed = arm * s.qd[j];
        let friction =
            act.friction_coulomb * fast_tanh(speed / STICTION_SPEED) + act.friction_viscous * speed;
        let stop = if pos < 0.0 {
            -stops.stiffness * pos - stops.damping * speed.min(0.0)
        } else if pos > act.stroke {
            -stops.stiffness * (pos - act.stroke) - stops.damping * speed.max(0.0)
        } else {
            0.0
        };
        s.pa[j] * act.area_a - s.pb[j] * act.area_b - friction + stop
    }

    /// The held quantities of an interval whose midpoint configuration is
    /// `q` (`None` if M(q) is not positive definite).
    fn held_at(&self, q: [f64; 4]) -> Option<Held> {
        let frames = self.chain.frames(&q);
        // M is symmetric positive definite for any chain of positive masses;
        // a singular or indefinite one (degenerate bodies) shows as a
        // missing inverse or a non-positive diagonal of it
        let inverse_mass = self.chain.mass_matrix(&frames).try_inverse()?;
        if !(0..4).all(|j| inverse_mass[(j, j)] > 0.0 && inverse_mass[(j, j)].is_finite()) {
            return None;
        }
        Some(Held {
            q,
            frames,
            inverse_mass,
            geometry: std::array::from_fn(|j| {
                self.hydraulics.actuators[j].geometry.at_with_slope(q[j])
            }),
        })
    }

    /// The state derivative under spool inputs `u` (−1 … 1), with the
    /// rigid body evaluated at `s` itself.
    pub fn derivative(&self, s: &PlantState, u: &[f64; 4]) -> Option<Derivative> {
        let held = self.held_at(s.q)?;
        let bias = self.chain.rne(&held.frames, &s.qd, &[0.0; 4], true);
        Some(self.derivative_with(&held, &bias, s, u))
    }

    /// The state derivative with the rigid-body quantities of `held`.
    fn derivative_with(
        &self,
        held: &Held,
        bias: &[f64; 4],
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
        let hydraulics = &self.hydraulics;
        // each meter-in edge's demand, and the pump's flow shared by the
        // sections when they ask for more
        let demand: [f64; 4] =
            std::array::from_fn(|j| hydraulics.pump_demand(j, s.spool[j], s.pa[j], s.pb[j]));
        let share = hydraulics.pump_share(demand.iter().sum());
        for j in 0..4 {
            let act = &hydraulics.actuators[j];
            let (pos, arm) = held.geometry(j, s.q[j]);
            tau[j] = arm * self.actuator_force(j, s, pos, arm);
            let speed = arm * s.qd[j];
            let (qa, qb) =
                hydraulics.chamber_flows(j, s.spool[j], s.pa[j], s.pb[j], share * demand[j]);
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
        let qdd =
            held.inverse_mass * (nalgebra::Vector4::from(tau) - nalgebra::Vector4::from(*bias));
        d.qd = [qdd[0], qdd[1], qdd[2], qdd[3]];
        d
    }

    /// One RK4 step of `dt` seconds under constant spool inputs `u`, with
    /// the rigid body held at the step's midpoint estimate (a fixed step:
    /// no stiffness control; [`Plant::advance`] is the integrator).
    pub fn step(&self, s: &mut PlantState, u: &[f64; 4], dt: f64) -> Result<(), SimError> {
        let mid: [f64; 4] = std::array::from_fn(|i| s.q[i] + 0.5 * dt * s.qd[i]);
        let Some(held) = self.held_at(mid) else {
            return Err(SimError::Unstable { t: s.t, dt });
        };
        let bias = self.chain.rne(&held.frames, &s.qd, &[0.0; 4], true);
        let k1 = self.derivative_with(&held, &bias, s, u);
        self.rk4_from(s, &k1, &held, &bias, u, dt)
    }

    /// The RK4 step of `dt` from `s`, whose first stage `k1` is known.
    fn rk4_from(
        &self,
        s: &mut PlantState,
        k1: &Derivative,
        held: &Held,
        bias: &[f64; 4],
        u: &[f64; 4],
        dt: f64,
    ) -> Result<(), SimError> {
        let k2 = self.derivative_with(held, bias, &s.plus(k1, dt / 2.0), u);
        let k3 = self.derivative_with(held, bias, &s.plus(&k2, dt / 2.0), u);
        let k4 = self.derivative_with(held, bias, &s.plus(&k3, dt), u);
        let t = s.t;
        let mut next = s.rk4_combination(dt, [k1, &k2, &k3, &k4]);
        next.t = t + dt;
        for j in 0..4 {
            next.pa[j] = next.pa[j].max(MIN_PRESSURE);
            next.pb[j] = next.pb[j].max(MIN_PRESSURE);
        }
        // a pressure beyond 10× the relief setting means the step diverged
        let limit = 10.0 * self.hydraulics.params.supply.relief_pa;
        if !next.is_finite() || next.pa.iter().chain(&next.pb).any(|p| *p > limit) {
            return Err(SimError::Unstable { t, dt });
        }
        *s = next;
        Ok(())
    }

    /// The rates ρ [1/s] of the state `s` (with derivative `d`): each
    /// joint linearized on its own (λ² + (c/m)λ + k/m = 0 in joint
    /// coordinates, 1/m the joint's entry of M⁻¹; an oscillating joint's |λ|
    /// scaled by [`STABILITY_BUDGET`] / [`OSCILLATION_BUDGET`]) and the
    /// spool lag now, and the events ahead with the time until they start
    /// on the present slopes: a joint's end-stop contact (its stop's
    /// stiffness and damping added), a chamber's relief opening (the
    /// relief's flow gain β·g/V), and the first chamber reaching the
    /// cavitation floor; see the module documentation.
    fn step_rates(&self, s: &PlantState, d: &Derivative, held: &Held) -> StepRates {
        let inverse_mass = held.inverse_mass_diagonal();
        let p = &self.hydraulics.params;
        let beta = p.fluid.bulk_modulus_pa;
        let relief = p.supply.relief_pa;
        // the largest |λ| of λ² + aλ + b = 0, or the accuracy-scaled |λ| of
        // an oscillation
        let root = |a: f64, b: f64| {
            let disc = a * a - 4.0 * b;
            if disc >= 0.0 {
                0.5 * (a + disc.sqrt())
            } else {
                b.sqrt() * STABILITY_BUDGET / OSCILLATION_BUDGET
            }
        };
        // time until a quantity at `gap` from its threshold reaches it at
        // `closing` per second (0 once reached, never if moving away)
        let time_until = |gap: f64, closing: f64| {
            if gap <= 0.0 {
                0.0
            } else if closing > 0.0 {
                gap / closing
            } else {
                f64::INFINITY
            }
        };
        let mut rates = StepRates {
            now: 1.0 / self.spool_time_constant,
            events: [(f64::INFINITY, 0.0); 12],
            floor_in: f64::INFINITY,
        };
        for j in 0..4 {
            let act = &self.hydraulics.actuators[j];
            let (pos, arm) = held.geometry(j, s.q[j]);
            let speed = arm * s.qd[j];
            let slope = 1.0 - fast_tanh(speed / STICTION_SPEED).powi(2);
            let damping = act.friction_viscous + act.friction_coulomb / STICTION_SPEED * slope;
            let inside = pos.clamp(0.0, act.stroke);
            let va = act.dead_volume + act.area_a * inside;
            let vb = act.dead_volume + act.area_b * (act.stroke - inside);
            let stiffness = beta * (act.area_a * act.area_a / va + act.area_b * act.area_b / vb);
            // cylinder force per speed and per displacement, in joint
            // coordinates (× arm²), over the joint's inertia
            let w = inverse_mass[j] * arm * arm;
            rates.now = rates.now.max(root(damping * w, stiffness * w));
            let contact = root(
                (damping + p.end_stops.damping) * w,
                (stiffness + p.end_stops.stiffness) * w,
            );
            let contact_in = time_until(pos, -speed).min(time_until(act.stroke - pos, speed));
            rates.events[j] = (contact_in, contact);
            for (k, (pressure, change, volume)) in [(s.pa[j], d.pa[j], va), (s.pb[j], d.pb[j], vb)]
                .into_iter()
                .enumerate()
            {
                rates.events[4 + 2 * j + k] = (
                    time_until(relief - pressure, change),
                    beta / volume * p.valves.relief_gain_m3_s_pa,
                );
                if pressure > MIN_PRESSURE {
                    rates.floor_in = rates
                        .floor_in
                        .min(time_until(pressure - MIN_PRESSURE, -change));
                }
            }
        }
        rates
    }

    /// The step to take from `s` (derivative `d`): `largest` halved until
    /// ρ·h ≤ [`STABILITY_BUDGET`], with ρ the rate now and that of every
    /// event starting within the step, and no chamber reaches the
    /// cavitation floor within it, at most [`MAX_HALVINGS`] times (a chamber
    /// cavitating within the shortest step ends it on the floor).
    fn step_length(&self, s: &PlantState, d: &Derivative, held: &Held, largest: f64) -> f64 {
        let rates = self.step_rates(s, d, held);
        let mut h = largest;
        for _ in 0..MAX_HALVINGS {
            let rate = rates
                .events
                .iter()
                .filter(|(starts_in, _)| *starts_in <= h)
                .fold(rates.now, |r, (_, event)| r.max(*event));
            if rates.floor_in > h && h * rate <= STABILITY_BUDGET {
                break;
            }
            h *= 0.5;
        }
        h
    }

    /// Advances `duration` seconds under constant commands (zero-order
    /// hold), in intervals of at most `max_dt` (a whole number of them,
    /// rounded), each integrated by RK4 steps of its length or shorter
    /// where the physics needs it (module documentation). The mass matrix
    /// is factorized once per interval, at its midpoint estimate.
    pub fn advance(
        &self,
        s: &mut PlantState,
        u: &[f64; 4],
        duration: f64,
        max_dt: f64,
    ) -> Result<(), SimError> {
        let intervals = (duration / max_dt).round().max(1.0) as usize;
        let interval = duration / intervals as f64;
        let spool_input = self.valve_input(s, u);
        for _ in 0..intervals {
            let mid: [f64; 4] = std::array::from_fn(|i| s.q[i] + 0.5 * interval * s.qd[i]);
            let Some(held) = self.held_at(mid) else {
                return Err(SimError::Unstable {
                    t: s.t,
                    dt: interval,
                });
            };
            let end = s.t + interval;
            let mut left = interval;
            // the last step ends the interval exactly; a remainder under a
            // millionth of the interval is rounding
            while left > 1e-6 * interval {
                let bias = self.chain.rne(&held.frames, &s.qd, &[0.0; 4], true);
                let k1 = self.derivative_with(&held, &bias, s, &spool_input);
                let h = self.step_length(s, &k1, &held, interval).min(left);
                self.rk4_from(s, &k1, &held, &bias, &spool_input, h)?;
                left = end - s.t;
            }
            s.t = end;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_agrees_with_libm() {
        let mut x = 1e-12;
        while x < 40.0 {
            for v in [x, -x] {
                let (a, b) = (fast_tanh(v), v.tanh());
                assert!((a - b).abs() <= 1e-13 * b.abs(), "tanh({v}): {a} vs {b}");
            }
            x *= 1.37;
        }
        assert_eq!(fast_tanh(0.0), 0.0);
        assert_eq!(fast_tanh(1e3), 1.0);
        assert_eq!(fast_tanh(-1e3), -1.0);
    }
}
