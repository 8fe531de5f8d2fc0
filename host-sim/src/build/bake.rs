//! Baking a motion as the paper did (Sections V and VI), as one closed
//! stage: plan; track the plan in closed loop on the crane the table is for
//! (default: the lab crane) on the commissioning kit's position sensors
//! (the commissioning plan: the nominal model's valve inverse of the
//! planned velocity plus PI on the position error, the booms damped on
//! their high-passed ΔP, `crate::build::commissioning`),
//! and record the commands it applied (the nominal input signals); replay
//! the recorded table open loop from seeded perturbed starts on the same
//! crane, with position-sensor truth, and calibrate the pressure estimator on those runs;
//! gate on the tracking and the fit error; stamp the provenance fingerprint;
//! encode the `crane-core` table. Deterministic: the same inputs give the
//! same bytes.

use crane_core::encode::{encode, EstimatorSpec, OilSpec, SegmentSpec, TableSpec, WindowSpec};
use crane_core::mirror::{window_count, DpFilter, MAX_DOMAIN_PA};
use crane_core::table::FINGERPRINT_LEN;
use crane_core::{
    Celsius, ControlMode, JointPos, MotionTable, Pascal, SafetyLimits, SensorCalibration,
    ValveCommand,
};
use crane_motions::plan::Plan;
use crane_motions::spec::{ControlChoice, MotionSpec};
use crane_motions::telescope::bernstein;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::build::calibrate::{
    band_run, fit_map, rows_of, MapFitReport, BAND_RUNS, MAP_ACTUATOR_BITS, OBSERVED_JOINTS,
    OBSERVED_JOINTS_ANY_LOAD, OPEN_LOOP_CORNER, TRIM_CORNER,
};
use crate::build::commissioning::{commissioning_plan, one_pole_alpha_q16, Kit, TrackingGains};
use crate::build::load_points::{fit_rest_load, load_spec, LoadFit, Loads};
use crate::build::oil_points;
use crate::build::positioning_design::{self, PositioningDesign, PositioningSettings};
use crate::build::provisional::{unsupervised_open, without_supervision};
use crate::build::sessions::{
    seeded_start, CraneDescription, RunConditions, RunRequest, SessionKind, Sessions, TrackRequest,
    TrackingLog, DEFAULT_DT, DEFAULT_START_TICK, SENSOR_CALIBRATION,
};
use crate::build::sessions::{JOINT_LABELS, JOINT_UNITS};
use crate::build::trim_design::{self, TrimDesign, TrimSettings, ValveInverse};
use crate::error::SimError;

/// Which estimator the table carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum EstimatorChoice {
    /// The calibrated multi-pressure map (default).
    PressureMap,
    /// The paper's single-ΔP Bezier segments (eq. 15), fitted on the
    /// tracking run, for reproducing Figs. 5 and 8.
    PaperBezier,
}

/// Settings of a bake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeSettings {
    /// Largest integration step of the plant \[s\]; see `Plant::advance`.
    pub dt: f64,
    /// Position gain of the tracking controller [1/s]: commanded velocity =
    /// planned velocity + gain × position error (the commissioning kit) + integral gain
    /// × its integral.
    pub position_gain: f64,
    /// Integral gain of the tracking controller [1/s²]: removes what the
    /// nominal valve inverse gets wrong on the real crane (null offset,
    /// overlap, edge gains) within about 1/gain s.
    pub integral_gain: f64,
    /// Pressure-feedback damping of the tracking controller per joint
    /// [valve full scale per MPa of high-passed ΔP]: the command less this
    /// times ΔP's part above [`Self::damping_cutoff_hz`]
    /// (`crane_core::commissioning`). 0.025 on both booms, none on the
    /// slew (no gravity load, no pressure-visible bounce) and the telescope.
    /// Without it the cranes with the softest oil (bulk modulus ×0.81–0.89
    /// of the lab's: a lower, less damped boom mode) track the circle's
    /// outer boom up to 0.033 rad off, beyond the 0.02 gate, and no higher
    /// PI gain helps. Chosen on the lab crane and fleet:1–6 (`--example
    /// tracking_damping`): every boom gain from 0.0125 to 0.05 brought
    /// each of their circles within the gate (largest error / gate, worst
    /// crane: 1.31 undamped; 0.93, 0.91, 0.98 at 0.0125, 0.025, 0.05), 0.1
    /// made every circle worse (1.67); 0.025 is the middle of that range,
    /// a factor of two from either end. Held out, fleet:7–20: circles
    /// beyond the gate 7 of 14 undamped, 1 of 14 at 0.025 (fleet:19, whose
    /// outer boom's valve cannot deliver the plan's velocity: 1.24–1.28 of
    /// the gate at every gain, [`valve_authority`]). At 0.025 a 1 MPa
    /// pressure transient moves the spool by 2.5% of its stroke.
    pub damping_per_mpa: [f64; 4],
    /// Cut-off of the damping's low-pass \[Hz\]: 1 Hz, a fifth of the
    /// 4.5–5 Hz boom mode the damping works on, as the ΔP filter's first
    /// stage; the load's ΔP changes along a motion over seconds, below it,
    /// and are not fed back.
    pub damping_cutoff_hz: f64,
    /// Nominal positions and nominal ΔP are stored every this many samples.
    pub nominal_stride: u16,
    /// The estimator.
    pub estimator: EstimatorChoice,
    /// Bezier order of the paper's estimator polynomials.
    pub bezier_order: usize,
    /// Cut-off of the first stage of the controller's ΔP low-pass filter
    /// while moving \[Hz\]: 1 Hz, a fifth of the 4.5–5 Hz boom mode the
    /// acceleration steps excite (attenuated about 5×).
    pub filter_cutoff_hz: f64,
    /// Cut-off of the second stage \[Hz\]: 0.3 Hz. The deviations from the
    /// plan that the map estimates evolve over seconds, so a slower stage
    /// costs little lag and averages the sensor noise further; measured on
    /// held-out parabola runs (calibration split 10/10), the second stage
    /// took the RMS error from 0.0056 / 0.0059 / 0.0154 to 0.0030 / 0.0036
    /// / 0.0094 (q2 / q3 / q4), with 0.5 Hz 0.0032 / 0.0041 / 0.0094 and
    /// 0.2 Hz 0.0029 / 0.0031 / 0.0098.
    pub filter2_cutoff_hz: f64,
    /// Length of a pressure-map window \[s\]: 0.1 s. The map between
    /// pressure and position deviation changes as the crane moves along its
    /// path, so shorter windows fit it better as long as each keeps enough
    /// rows (20 runs × 10 ticks for 4 parameters per joint). Measured on
    /// the held-out lab runs (RMS q2 / q3 / q4, circle; parabola): 0.25 s
    /// 0.0028 / 0.0038 / 0.0055, 0.0015 / 0.0027 / 0.0055; 0.15 s 0.0025 /
    /// 0.0036 / 0.0047, 0.0015 / 0.0026 / 0.0046; 0.1 s 0.0022 / 0.0034 /
    /// 0.0043, 0.0015 / 0.0026 / 0.0044. Costs 1,120 bytes per second of
    /// motion.
    pub window_s: f64,
    /// Calibration runs from perturbed starts (the paper's lab runs): 80.
    /// Measured on pile-to-bunk, whose q2 deviation limit sits at the
    /// firmware's 0.06 rad bound: with the key-on zeroing's run-to-run
    /// error (1.6 kPa of ΔP) in every run, 20 runs asked for 0.090 rad, 40
    /// for 0.062, 80 for 0.060 (`crane-sim bake … --calibration-runs N`);
    /// on a real crane 80 runs of a 10 s motion are about 15 minutes of
    /// commissioning.
    pub calibration_runs: usize,
    /// Largest start offset of a calibration run, per joint [rad, m]:
    /// ±0.02, the spread of starts the estimator is judged on (a wider
    /// spread fits the moving windows to motions the crane does not make
    /// from good starts: measured on held-out circle runs, ±0.03 gave RMS
    /// 0.0030 / 0.0052 / 0.0061 against 0.0028 / 0.0038 / 0.0055).
    pub calibration_offset: f64,
    /// Static calibration poses for the rest window: the crane set at rest
    /// at seeded offsets and its pressures recorded, without moving (cheap
    /// on a real lab crane: no motion, 2 s each).
    pub rest_poses: usize,
    /// Largest offset of a static pose, per joint [rad, m]: ±0.06, so that
    /// the rest map measures offsets up to the start tolerance (0.05) inside
    /// its calibrated domain, where the start check decides.
    pub rest_pose_offset: f64,
    /// Seed of the calibration runs (held-out evaluations use other seeds).
    pub calibration_seed: u64,
    /// A start this far off on any joint must be accepted [rad, m]: 0.01
    /// (the product's start-check requirement).
    pub start_accept: f64,
    /// A start this far off on one observed joint must be refused [rad,
    /// m]: 0.05 (the product's start-check requirement).
    pub start_refuse: f64,
    /// Seeded sensor-noise draws of each start-check measurement (every
    /// observed joint at ±`start_accept` and ±`start_refuse`, at rest):
    /// 10, the ones the start tolerance is set from (`start_check`).
    pub start_check_seeds: usize,
    /// Seed of the start-check measurement (apart from the calibration,
    /// the validation and the demo's held-out runs).
    pub start_check_seed: u64,
    /// Start tolerance of the joints the pressures do not observe (the
    /// slew, whose start the slew reference switch checks) \[rad\]: not
    /// judged; 0.03, inside the firmware's bound.
    pub unobserved_start_tolerance: f64,
    /// Half-width of the slew reference switch's window around the
    /// motion's start angle \[rad\]: 0.035. The simulated cranes carry an
    /// inductive proximity switch on the slew housing and a target plate
    /// at each library motion's start angle, made within ±0.035 rad (±2°,
    /// ±0.17 m of arc at the 4.8 m reach): wider than the ±0.02 starts a
    /// healthy crane is placed within, narrower than the 0.05 rad a start
    /// must be refused at (the firmware allows below 0.05).
    pub slew_reference_window: f64,
    /// Half-width of the telescope reference switch's window \[m\]: an
    /// inductive proximity switch on the outer boom and a target strip on
    /// the telescope at each library motion's start extension, made within
    /// ±0.03 m: 10 mm wider than the ±0.02 starts a healthy crane is placed
    /// within and 10 mm narrower than the 0.04 m a start must be refused at
    /// (a switching point repeats to about 1 mm), below the firmware's
    /// 0.05 m.
    pub telescope_reference_window: f64,
    /// Floor of the supervisor's deviation limit [rad or m]: 0.01 (45 mm
    /// at the tip at full reach, below which a limit would judge the
    /// estimator's noise).
    pub min_deviation_limit: f64,
    /// Ticks the deviation may exceed its limit before an abort: 10 (0.1 s
    /// at 10 ms), the time the two-stage ΔP filter needs to settle on a
    /// step (1 Hz and 0.3 Hz stages: the first one's time constant is
    /// 0.16 s) is covered by the margin, not by waiting.
    pub deviation_ticks: u16,
    /// Validation replays whose healthy deviations set the deviation limits
    /// (seeded apart from the calibration and from the demo's held-out
    /// runs).
    pub validation_runs: usize,
    /// Seed of the validation replays.
    pub validation_seed: u64,
    /// Further validation replays (after the first `validation_runs`, the
    /// same seeding) the pressure-residual model is fitted on
    /// (`residual_fit.rs`): 80, as many as the map is fitted on; the first
    /// `validation_runs` set its limit.
    pub residual_runs: usize,
    /// k of the deviation-limit rule (FORMAT.md): limit = the largest
    /// |estimate − nominal| of the validation runs + k·σ, σ the RMS of
    /// their estimate error. 4: the held-out maxima are 3–4.2 σ (demo).
    pub deviation_sigmas: f64,
    /// k of the deviation-growth rule (FORMAT.md): limit = the largest
    /// change of (estimate − nominal) since the start over the validation
    /// runs + k·σ, σ as above. 4, as the deviation rule: the validation
    /// runs play at the crane's own oil, and over 20-70 °C healthy runs
    /// grow further (the working day's 5,000 runs per motion: k = 2 stopped
    /// 6 of them, k = 3 one, k = 4 none; the campaign's runs not ok, all
    /// weak valves: 4, 5 and 6 of 1,092).
    pub growth_sigmas: f64,
    /// Margin of the allowed ΔP range beyond the nominal motion's \[Pa\].
    pub dp_margin_pa: f64,
    /// Start the plant moving at the planned initial velocity (to record a
    /// motion that was not re-planned to start from rest).
    pub start_moving: bool,
    /// Gate: largest tracking error per joint of the recording run
    /// [rad, rad, rad, m]. 0.02 rad at the booms is about 0.1 m at the tip
    /// at full reach; a table recorded further from its plan is not the
    /// plan's table. The slew gets 0.05 rad (it carries no gravity load and
    /// its tracking error is not what the pressures can see). The telescope
    /// gets 0.04 m: at 99% of its Table II velocity (TOPP-RA plans) a valve
    /// edge a few percent weaker than the catalogue one cannot keep up at
    /// full speed (measured 0.034 m on the lab crane's circle); the product
    /// plans keep velocity headroom (`margins.velocity_fraction`).
    pub tracking_gate: [f64; 4],
    /// Gate: largest RMS calibration residual of an observed joint
    /// [rad or m]: 0.01. An estimator that misses its own training data by
    /// more is unfit for the deviation and start checks (their limits are a
    /// few times it). The held-out targets (RMS 0.005, max 0.02) are
    /// tighter; `crane-sim demo` reports them, the bake does not gate on
    /// them.
    pub fit_gate_rms: f64,
    /// Gate: largest calibration residual of an observed joint: 0.05, a
    /// quarter of the ±0.2 rad a table's deviation limit may reach.
    pub fit_gate_max: f64,
    /// How the trim of a spec with `[control] mode = "trim"` is chosen.
    pub trim: TrimSettings,
    /// How the positioning of a spec with `[control] positioning = true`
    /// is chosen.
    pub positioning: PositioningSettings,
    /// Load points a table is recorded at, evenly over the recording
    /// crane's envelope (FORMAT.md, "Load points"): 9, 18.5 kg apart on the
    /// lab crane. Measured on the lab crane: the open-loop tip deviation of
    /// a feed-forward blended halfway between two recordings 74 kg apart is
    /// 11–54 mm on the library's motions (a table recorded at that very
    /// mass: 12–39 mm; the lighter point's table alone: 35–389 mm; example
    /// `feed_forward_blend`); with 3
    /// points pile-to-bunk's validation runs set a q2 deviation limit of
    /// 0.061 rad, beyond the firmware's 0.06, with 5 points 0.060; the
    /// 10-revolution circle at the lab's 112 kg grows from 18 to 32 mm per
    /// revolution open loop with 5 points, 19 to 27 mm with 9, and the
    /// trimmed circle finishes 15 / 17 of 20 offset starts (`crane-sim
    /// trim-study`). Each point costs 8 bytes per sample and 16 per
    /// nominal row.
    pub load_points: usize,
    /// Static poses the rest estimate of the tip mass is fitted on, at
    /// seeded tip masses over the load points and starts within
    /// ±`calibration_offset`.
    pub load_fit_poses: usize,
    /// Seed of those poses.
    pub load_fit_seed: u64,
    /// Seed of the tracking sessions' transducer noise (load point k's is
    /// this plus k).
    pub tracking_seed: u64,
    /// Seed of the commissioning's key-on zeroing: one power-up for every
    /// tracking session, as the board zeroes once and streams that zero
    /// with each session (an own zero per session, about 1.6 kPa of ΔP
    /// error each, independent across the load points, raised pile-to-bunk's
    /// q2 deviation limit by 0.0006–0.0015 rad on three tracking seeds).
    pub key_on_seed: u64,
    /// Whether the calibration, start-check and validation runs of a table
    /// of several load points draw their oil temperature over the crane's
    /// envelope too (`load_points.rs` has the measurements); without (the
    /// default, and the library's), they run at the oil's reference
    /// temperature: the bands the map learns over the whole range are wide
    /// enough to let faulty valves run on (`crane-sim bake --oil-envelope`).
    pub oil_conditions: bool,
    /// Whether a table of several load points, on a crane that states its
    /// oil and envelope, gets oil points (`oil_points.rs`): its nominal ΔP
    /// offset at five oil temperatures over the envelope, blended by the
    /// temperature the controller reads at rest.
    pub oil_points: bool,
}

impl Default for BakeSettings {
    fn default() -> Self {
        BakeSettings {
            dt: DEFAULT_DT,
            position_gain: 5.0,
            integral_gain: 6.0,
            damping_per_mpa: [0.0, 0.025, 0.025, 0.0],
            damping_cutoff_hz: 1.0,
            nominal_stride: 5,
            estimator: EstimatorChoice::PressureMap,
            bezier_order: 5,
            filter_cutoff_hz: 1.0,
            filter2_cutoff_hz: 0.3,
            window_s: 0.1,
            calibration_runs: 80,
            calibration_offset: 0.02,
            rest_poses: 20,
            rest_pose_offset: 0.06,
            calibration_seed: 0xCA11_B000,
            start_accept: 0.01,
            start_refuse: 0.05,
            start_check_seeds: 20,
            start_check_seed: 0x57A7_C000,
            unobserved_start_tolerance: 0.03,
            slew_reference_window: 0.035,
            telescope_reference_window: 0.03,
            min_deviation_limit: 0.01,
            deviation_ticks: 10,
            validation_runs: 40,
            validation_seed: 0x5A11_D000,
            residual_runs: 80,
            deviation_sigmas: 4.0,
            growth_sigmas: 4.0,
            dp_margin_pa: 3.0e6,
            start_moving: false,
            tracking_gate: [0.05, 0.02, 0.02, 0.04],
            fit_gate_rms: 0.01,
            fit_gate_max: 0.05,
            trim: TrimSettings::default(),
            positioning: PositioningSettings::default(),
            load_points: 9,
            load_fit_poses: 60,
            load_fit_seed: 0x10AD_F000,
            tracking_seed: 0x74AC_C000,
            key_on_seed: 0x2E80_0000,
            oil_conditions: false,
            oil_points: true,
        }
    }
}

impl BakeSettings {
    /// The tracking controller's gains and damping, stopping only at the
    /// format's widest following error
    /// (`commissioning::WIDEST_FOLLOWING_ERROR`).
    pub fn tracking_gains(&self) -> TrackingGains {
        TrackingGains {
            damping_per_mpa: self.damping_per_mpa,
            damping_cutoff_hz: self.damping_cutoff_hz,
            ..TrackingGains::of(self.position_gain, self.integral_gain)
        }
    }

    /// Samples per pressure-map window at a table period of `period_us`
    /// (at least 1).
    pub fn window_samples(&self, period_us: u32) -> u16 {
        ((self.window_s * 1e6 / f64::from(period_us.max(1))).round())
            .clamp(1.0, f64::from(u16::MAX)) as u16
    }

    /// The filter weights α·2¹⁶ of the two stages for a table period
    /// `period_s` (`commissioning::one_pole_alpha_q16`).
    pub fn filter_alphas_q16(&self, period_s: f64) -> (u16, u16) {
        (
            one_pole_alpha_q16(self.filter_cutoff_hz, period_s),
            one_pole_alpha_q16(self.filter2_cutoff_hz, period_s),
        )
    }
}

/// Estimator fit quality.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    /// The estimator kind.
    pub estimator: EstimatorChoice,
    /// Bezier segments: (first sample, end sample, actuator); empty for the
    /// map.
    pub segments: Vec<(u32, u32, u8)>,
    /// Pressure-map calibration (absent for the Bezier kind).
    pub map: Option<MapFitReport>,
    /// RMS fit error per joint [rad, rad, rad, m] (map: over the
    /// calibration runs; Bezier: over the tracking run).
    pub rms: [f64; 4],
    /// Largest fit error per joint.
    pub max: [f64; 4],
}

/// A baked motion.
#[derive(Debug, Clone)]
pub struct Baked {
    /// The plan it came from.
    pub plan: Plan,
    /// The closed-loop tracking session on the crane (the load point
    /// nearest the crane's own tip mass).
    pub recording: TrackingLog,
    /// The estimator fit.
    pub fit: FitReport,
    /// Largest tracking error of the closed loop per joint.
    pub tracking_max: [f64; 4],
    /// The table's provenance fingerprint.
    pub fingerprint: [u8; FINGERPRINT_LEN],
    /// The encoded table.
    pub table: Vec<u8>,
    /// What set the start tolerance (pressure map from rest; `None` for the
    /// paper's estimator and motions recorded at speed).
    pub start_check: Option<StartCheck>,
    /// The trim the bake chose (control mode trim).
    pub trim: Option<TrimDesign>,
    /// The positioning the bake chose (`[control] positioning`).
    pub positioning: Option<PositioningDesign>,
    /// The load points \[kg\].
    pub load_points: Vec<f64>,
    /// The rest estimate of the tip mass (tables of more than one load
    /// point).
    pub load_fit: Option<LoadFit>,
}

/// Paper Bezier kind: a ΔP reversal smaller than this (or 2% of the ΔP's
/// span, the larger) does not split a monotonic window [Pa]: 50 kPa, about
/// the noise of one ΔP (two transducers of 20 kPa RMS each, peaks).
const MIN_REVERSAL_PA: f64 = 5e4;
/// Paper Bezier kind: a segment's ΔP span is widened to at least this
/// [Pa]: 2 kPa, so that a window where the ΔP barely moves still maps to a
/// finite parameter (the format needs ΔP_low < ΔP_high).
const MIN_SEGMENT_SPAN_PA: f64 = 2e3;
/// Paper Bezier kind: an actuator whose ΔP spans less than this over the
/// motion is not tried as the parameter [Pa]: 0.3 MPa, fifteen times one
/// transducer's noise; below it the parameter is mostly noise.
const MIN_PARAMETER_SPAN_PA: f64 = 3e5;
/// Paper Bezier kind: control points are held to ±60 rad/m, inside the
/// format's ±64 (`JointPos::TABLE_LIMIT`) with room for rounding.
const COEFFICIENT_LIMIT: f64 = 60.0;

/// Revision of the bake's algorithm, part of every fingerprint: bump it
/// whenever a change to the bake (not to its inputs) changes the tables it
/// writes, so that two different tables never carry the same fingerprint.
/// 1: pressure map with the start-deviation prior; 2: deviation limits
/// from validation replays (FORMAT.md's rule), a fixed start tolerance;
/// 3: the controller's ΔP from the count difference (one rounding instead
/// of two), which the recorded nominal ΔP and the calibration go through;
/// 4: the slew reference switch's window in the header; 5: table format
/// 3 (windows store the observed joints' rows and the map actuators'
/// columns only); 6: start tolerances from measured start estimates
/// (`start_check`); 7: the plant integrated with the step the physics
/// allows (the 10 ms tick halved for stiffness and events, the rigid body
/// held over a tick) instead of fixed 1 ms steps; 8: the plant's bias
/// torques evaluated once per step; 9: table format 4 (the control mode,
/// and for a trim spec the trim with its prior-free, refitted map); 10:
/// the trim's correction smoothed (its validation replays change); 11:
/// table format 5, recorded at load points over the crane's envelope with
/// the rest estimate of the tip mass, every calibration, start-check and
/// validation run at a seeded tip mass and oil temperature; 12: table
/// format 6, with oil points measured on the finished table
/// (`oil_points.rs`); 13: every run's transducers zeroed at key-on
/// (`crane_core::zeroing`), 80 calibration runs; 14: the tracking played
/// as a commissioning plan by `crane_core::commissioning` (fixed point) on
/// the commissioning kit's counts, every session's positions as the kit
/// reads them; 15: the tracking sessions' pressures as the crane's
/// transducers read them (counts, less the session's key-on zeroing), as a
/// board records them; 16: every run's rest estimate of the tip mass taken
/// against the rest row plus the oil offset at the temperature read
/// (`crane_core::Controller`), so calibration, start-check and validation
/// runs at other temperatures no longer read the oil as a mass; 17: table
/// format 10, the pressure-residual rule fitted on further validation
/// runs (`residual_fit.rs`); 18: the residual limit from a log-normal fit
/// of the limit runs' maxima at 10⁻⁴ false-stop odds (was twice their
/// largest); 19: the band's margin 40 kPa beyond the calibration range's
/// quarter (was 20); 20: the accepted tip-mass range widened by the rest
/// estimate's error on the residual rule's validation plays.
/// 21: table format 11, the residual limit a plane over the tip mass and
/// the oil temperature (`residual_fit::limit`); 22: a trim table's map
/// with the start-deviation prior, refitted `TRIM_REFITS` = 3 times
/// (without it, once, where those refits diverge); 23: table format 12,
/// the booms' oil drift measured with the telescope's (`oil_points.rs`);
/// 24: table format 13, the force-equivalent ΔP (`area_ratios`), and
/// every seeded play starting at a rest level drawn from its seed
/// (`plant::REST_PRELOAD_RANGE_PA`); 25: table format 14, the booms'
/// positioning onto the start of a spec that asks for it
/// (`positioning_design.rs`).
pub const BAKE_REVISION: u32 = 25;

/// How many times a trim table's oil points are measured, each pass with
/// the previous pass's offsets and drift in the table
/// (`oil_points::measure`: the trim acts on the estimate, so the motion
/// it makes at another temperature depends on them): 5. The booms' drift
/// makes the estimate see the oil's departure, so the trim corrects it
/// and the next pass measures a smaller one. The lab crane's trimmed
/// parabola, the working day's 1,000 held-out runs (`crane-sim
/// working-day`), q2 / q3 estimate RMS after 1, 2, 3, 4, 5 and 8 passes:
/// 0.0060 / 0.0025 (4 runs stopped, `PressureOffBand`), 0.0043 / 0.0017,
/// 0.0021 / 0.0013 (1 stopped), 0.0015 / 0.0012, 0.0014 / 0.0012 and
/// 0.0014 / 0.0012; before the booms' drift, two passes left 28 of 100
/// healthy runs at the heavy, cold corner stopped, three 6.
pub const TRIM_OIL_PASSES: usize = 5;

/// The load points of a bake on `crane` and the tracking sessions it asks
/// for at each, [`TRACKING_REPEATS`] per point in load-point order: the
/// tip mass of the point hung (the crane as it is with one load point),
/// their seeds.
pub fn tracking_requests(
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
) -> (Loads, Vec<TrackRequest>) {
    // the paper's estimator and a motion recorded at speed have one load
    // point: neither has the pressure map that separates a load at rest
    let one = settings.estimator == EstimatorChoice::PaperBezier || settings.start_moving;
    let loads = Loads::of(
        crane,
        if one { 1 } else { settings.load_points },
        settings.oil_conditions,
    );
    let requests = loads
        .points
        .iter()
        .enumerate()
        .flat_map(|(load_point, &kg)| {
            let conditions = if loads.varies() {
                RunConditions::Under {
                    tip_mass_kg: kg,
                    oil_c: None,
                }
            } else {
                RunConditions::AsIs
            };
            (0..TRACKING_REPEATS)
                .map(move |repeat| track_request(settings, load_point, repeat, conditions))
        })
        .collect();
    (loads, requests)
}

/// Tracking sessions per load point: the technician tracks each test
/// weight 4 times in a row (reset, the crane back to the start, start), and
/// the nominal ΔP is the sessions' mean, which takes each transducer's
/// noise down by 2. Measured on pile-to-bunk, the library's tightest q2
/// deviation limit (the firmware's bound is 0.06 rad), over the default
/// and three other calibration seeds (0x1000_0000, 0x2000_0000,
/// 0x3000_0000): one session 0.0615 / 0.0628 / 0.0601 / 0.0583 rad, four
/// 0.0580 / 0.0598 / 0.0567 / 0.0596; the tables of revision 14, recorded
/// with the chambers' exact pressures, 0.0594 / 0.0623 / 0.0581 / 0.0584.
pub const TRACKING_REPEATS: usize = 4;

/// The tracking session a build asks for: `repeat` at `load_point` under
/// `conditions` (a board's import names the same request).
pub fn track_request(
    settings: &BakeSettings,
    load_point: usize,
    repeat: usize,
    conditions: RunConditions,
) -> TrackRequest {
    let session = load_point * TRACKING_REPEATS + repeat;
    TrackRequest {
        load_point,
        repeat,
        seed: settings.tracking_seed.wrapping_add(session as u64),
        conditions,
    }
}

/// The commissioning plan a bake's tracking sessions play (and a board's
/// commissioning mode): `traj` with `nominal`'s valve inverse, a kit
/// spanning the crane's joint limits, the settings' tracking gains and
/// damping, stopping at twice the tracking gate.
pub fn tracking_plan(
    traj: &crane_motions::trajectory::Trajectory,
    nominal: &dyn ValveInverse,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Vec<u8>, SimError> {
    let kit = Kit::spanning(&crane.kinematics.limits);
    let gains = settings
        .tracking_gains()
        .stopping_at_twice(&settings.tracking_gate);
    commissioning_plan(traj, nominal, &kit, &gains, fingerprint)
}

/// Refits of a trim table's pressure map on runs played with the trim on
/// the map fitted before ([`bake_plan`]). The first map is fitted on runs
/// played open loop; its start-deviation prior predicts how a run drifts
/// open loop from where it started, which is what the trim changes, so a
/// trim read from that map pushes the crane by its own prediction. Each
/// refit fits the prior (and the ΔP terms) on runs the trim played with
/// the map before, so the prior learns how a trimmed run moves from its
/// start; the refits converge. Measured on the trimmed parabola over the
/// lab crane's working day (`crane-sim working-day --library DIR`, 1,000
/// held-out runs, payload, oil and zeros drawn; estimate RMS q2 / q3 and
/// the worst payload decile's ratio to the nominal-positions baseline):
///
/// | map | refits | q2 / q3 RMS [rad] | worst decile / baseline |
/// |---|---|---|---|
/// | no prior | 1 | 0.0039 / 0.0042 | 0.66 / 0.78 |
/// | no prior | 2 | 0.0027 / 0.0035 | 0.52 / 0.63 |
/// | no prior | 3, 5 | 0.0020 / 0.0034 | 0.34–0.36 / 0.61–0.62 |
/// | prior | 1 | 0.0065 / 0.0052 | 0.95 / 0.82 |
/// | prior | 3 | 0.0017 / 0.0028 | 0.28 / 0.52 |
/// | prior | 5, 8 | 0.0015 / 0.0028 | 0.26 / 0.53 |
///
/// With the prior and 3 refits the trimmed parabola's estimate is within
/// 0.0002 rad of the open-loop parabola's (0.0015 / 0.0028); 5 and 8
/// change nothing that matters. Each refit is one more set of calibration
/// runs on the crane (80 plays of the motion, the commissioning's cost),
/// and the library's bake takes 7.4 s instead of 7.2 on this 2-core
/// machine: 3 is kept.
///
/// The refits can diverge: on the 10-revolution circle (`crane-sim
/// trim-study`) the calibration runs' inner boom left the plan by 0.011
/// rad RMS open loop, then 0.025, 0.074 and 0.067 on the prior maps' trim, and
/// the bake was refused (healthy runs 0.26 rad off after 8 refits). So a
/// refit whose runs leave the plan further than the open-loop runs ends
/// the prior's refits (`trim_fit`), and the map is fitted without the
/// prior instead, [`TRIM_REFITS_PRIOR_FREE`] times. So is a prior map the
/// firmware would refuse as too insensitive to the pressures at the
/// table's own start tolerance (judged after the start check, in
/// [`bake_with`]): on
/// fleet:12 (planned at 0.85 of its velocities) the prior carried so much
/// of the estimate that a window's ΔP gains fell below the sensitivity
/// floor (`window.gain`), and its trimmed parabola now bakes prior-free
/// (0.0044 / 0.0043 rad over its working day, as before the prior).
const TRIM_REFITS: usize = 3;

/// Refits of a trim table's map without the prior, where the prior's
/// diverged: 1, as the trim's tables were baked before the prior. On the
/// 10-revolution circle 1 bakes (its figures in docs/figures.md); 3 asked
/// a 0.0667 rad deviation limit, above the firmware's 0.06.
const TRIM_REFITS_PRIOR_FREE: usize = 1;

/// Which map a trim table's refits fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TrimMap {
    /// With the start-deviation prior, [`TRIM_REFITS`] times.
    Prior,
    /// Without it, [`TRIM_REFITS_PRIOR_FREE`] times.
    PriorFree,
}

/// The provenance fingerprint: the first 16 bytes of the SHA-256 of the
/// bake's inputs, each in its parsed form (`Debug` text, so that comments
/// and formatting of the files do not change it): [`BAKE_REVISION`], the
/// planner's [`crane_motions::PLANNER_REVISION`], the
/// spec with its crane file, the nominal plant file, the recording crane's
/// plant file and the bake settings. Where the spec file lies is not an input (the same spec
/// from another checkout gives the same table).
pub fn fingerprint(
    spec: &MotionSpec,
    nominal: &crate::params::PlantParams,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
) -> [u8; FINGERPRINT_LEN] {
    let content = MotionSpec {
        origin: String::new(),
        ..spec.clone()
    };
    let mut h = Sha256::new();
    for part in [
        format!("bake revision {BAKE_REVISION}"),
        format!("planner revision {}", crane_motions::PLANNER_REVISION),
        format!("{content:?}"),
        format!("{nominal:?}"),
        format!("{:?}", crane.params),
        format!("{settings:?}"),
    ] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part.as_bytes());
    }
    let digest = h.finalize();
    let mut out = [0u8; FINGERPRINT_LEN];
    out.copy_from_slice(&digest[..FINGERPRINT_LEN]);
    out
}

/// Shortest time a joint's valve must sit at full scale before a tracking
/// refusal is put down to the valve's authority \[s\]: 0.2, twice the
/// 4.5–5 Hz boom mode's half period, so that a bounce through full scale
/// does not count.
pub const AUTHORITY_MIN_S: f64 = 0.2;

/// A command this close to full scale is the valve fully open: 0.995
/// (the tracker's damping term moves a saturated command by a few
/// thousandths).
pub const FULL_SCALE_COMMAND: f64 = 0.995;

/// What a tracking session says of joint `j`'s valve when the plan asked
/// for more than it delivers: how long its command sat at full scale and
/// how fast the joint moved there against the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveAuthority {
    /// Time at full scale \[s\].
    pub at_full_scale_s: f64,
    /// Mean |velocity| the kit read over those ticks [rad/s, m/s].
    pub achieved: f64,
    /// Mean |planned velocity| over the same ticks [rad/s, m/s].
    pub planned: f64,
    /// A velocity fraction the spec could be planned at instead: its own
    /// times achieved / planned, less 0.02, rounded down to 0.05.
    pub suggested_fraction: f64,
}

impl ValveAuthority {
    /// The refusal's hint, from "; " on.
    fn describe(&self, j: usize) -> String {
        format!(
            "; its valve was at full scale for {:.2} s, moving it at {:.3} of the planned {:.3} {}/s: the crane's valve cannot deliver the plan's velocity (plan it slower: `--velocity-fraction {:.2}`, or `[margins] velocity_fraction` in the spec)",
            self.at_full_scale_s,
            self.achieved,
            self.planned,
            JOINT_UNITS[j],
            self.suggested_fraction
        )
    }
}

/// Joint `j`'s valve authority in the session `log` of `traj` planned at
/// `velocity_fraction`, if its valve sat at full scale, in the direction
/// the plan moved it, for [`AUTHORITY_MIN_S`] or longer while the joint
/// moved slower than planned.
pub fn valve_authority(
    log: &TrackingLog,
    traj: &crane_motions::trajectory::Trajectory,
    j: usize,
    velocity_fraction: f64,
) -> Option<ValveAuthority> {
    let dt = log.period_s;
    let (mut n, mut achieved, mut planned) = (0usize, 0.0, 0.0);
    for (k, pair) in log.ticks.windows(2).enumerate() {
        let (Some(u), Some(qd)) = (
            pair[0].command.get(j),
            traj.qd.get(k).and_then(|v| v.get(j)),
        ) else {
            continue;
        };
        if u.abs() >= FULL_SCALE_COMMAND && u.signum() == qd.signum() {
            n += 1;
            achieved += ((pair[1].q[j] - pair[0].q[j]) / dt).abs();
            planned += qd.abs();
        }
    }
    let at_full_scale_s = n as f64 * dt;
    if at_full_scale_s < AUTHORITY_MIN_S || achieved >= planned {
        return None;
    }
    let ratio = achieved / planned;
    Some(ValveAuthority {
        at_full_scale_s,
        achieved: achieved / n as f64,
        planned: planned / n as f64,
        suggested_fraction: ((velocity_fraction * ratio - 0.02) * 20.0).floor() / 20.0,
    })
}

/// Turning points of x (indices where a monotonic run ends), ignoring
/// reversals smaller than `hysteresis`.
fn monotonic_runs(x: &[f64], hysteresis: f64) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = 0;
    let mut extreme = 0;
    let mut direction = 0i8;
    for i in 1..x.len() {
        match direction {
            0 => {
                if (x[i] - x[start]).abs() > hysteresis {
                    direction = if x[i] > x[start] { 1 } else { -1 };
                    extreme = i;
                }
            }
            d => {
                let beyond = if d > 0 {
                    x[i] >= x[extreme]
                } else {
                    x[i] <= x[extreme]
                };
                if beyond {
                    extreme = i;
                } else if (x[i] - x[extreme]).abs() > hysteresis {
                    runs.push((start, extreme + 1));
                    start = extreme + 1;
                    extreme = i;
                    direction = -d;
                }
            }
        }
    }
    runs.push((start, x.len()));
    runs.retain(|(a, b)| b > a);
    runs
}

/// Least-squares Bezier fit of y(s) of order n (tiny ridge for conditioning).
fn fit_bezier(s: &[f64], y: &[f64], n: usize) -> Vec<f64> {
    let rows = s.len();
    let a = DMatrix::from_fn(rows, n + 1, |r, c| bernstein(n, s[r])[c]);
    let ata = a.transpose() * &a;
    let ridge = 1e-9 * ata.trace().max(1e-12);
    let lhs = ata + DMatrix::identity(n + 1, n + 1) * ridge;
    let rhs = a.transpose() * DVector::from_column_slice(y);
    match lhs.cholesky() {
        Some(c) => c.solve(&rhs).iter().copied().collect(),
        None => vec![y.iter().sum::<f64>() / rows as f64; n + 1],
    }
}

/// Monotonic windows of actuator `j`'s ΔP (reversals under 2% of its span
/// ignored), at most [`crane_core::table::MAX_SEGMENTS`].
fn windows(dp: &[[f64; 4]], j: usize) -> (Vec<(usize, usize)>, f64) {
    let x: Vec<f64> = dp.iter().map(|d| d[j]).collect();
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let span = hi - lo;
    let mut runs = monotonic_runs(&x, (0.02 * span).max(MIN_REVERSAL_PA));
    while runs.len() > crane_core::table::MAX_SEGMENTS {
        // merge the shortest window into its neighbour
        let k = runs
            .iter()
            .enumerate()
            .min_by_key(|(_, (a, b))| b - a)
            .map_or(0, |(k, _)| k);
        if k + 1 < runs.len() {
            runs[k + 1].0 = runs[k].0;
        } else if k > 0 {
            runs[k - 1].1 = runs[k].1;
        }
        runs.remove(k);
    }
    (runs, span)
}

/// Fits every joint over `runs` of actuator `actuator`'s ΔP.
fn fit_windows(
    rec: &TrackingLog,
    dp: &[[f64; 4]],
    actuator: usize,
    runs: &[(usize, usize)],
    order: usize,
) -> (Vec<SegmentSpec>, FitReport) {
    let n = rec.ticks.len();
    let mut segments = Vec::new();
    let mut sq = [0.0; 4];
    let mut max = [0.0f64; 4];
    let mut report_segments = Vec::new();
    for &(a, b) in runs {
        let x: Vec<f64> = dp[a..b].iter().map(|d| d[actuator]).collect();
        let (mut lo, mut hi) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            });
        if hi - lo < MIN_SEGMENT_SPAN_PA {
            lo -= MIN_SEGMENT_SPAN_PA / 2.0;
            hi += MIN_SEGMENT_SPAN_PA / 2.0;
        }
        let (lo_pa, hi_pa) = (lo.floor() as i32, hi.ceil() as i32);
        let s: Vec<f64> = x
            .iter()
            .map(|v| (v - f64::from(lo_pa)) / f64::from(hi_pa - lo_pa))
            .collect();
        let k = order.min(b - a - 1);
        let mut control_points: [Vec<JointPos>; 4] = Default::default();
        for (j, cp) in control_points.iter_mut().enumerate() {
            let y: Vec<f64> = rec.ticks[a..b].iter().map(|st| st.q[j]).collect();
            let coeffs: Vec<f64> = fit_bezier(&s, &y, k)
                .iter()
                .map(|c| c.clamp(-COEFFICIENT_LIMIT, COEFFICIENT_LIMIT))
                .collect();
            for (si, yi) in s.iter().zip(&y) {
                let e: f64 = bernstein(k, *si)
                    .iter()
                    .zip(&coeffs)
                    .map(|(bv, c)| bv * c)
                    .sum::<f64>()
                    - yi;
                sq[j] += e * e;
                max[j] = max[j].max(e.abs());
            }
            *cp = coeffs.iter().map(|c| JointPos::from_f64(*c)).collect();
        }
        segments.push(SegmentSpec {
            start: a as u32,
            end: b as u32,
            actuator: actuator as u8,
            dp_low: Pascal::from_raw(lo_pa),
            dp_high: Pascal::from_raw(hi_pa),
            control_points,
        });
        report_segments.push((a as u32, b as u32, actuator as u8));
    }
    let rms = sq.map(|v| (v / n as f64).sqrt());
    (
        segments,
        FitReport {
            estimator: EstimatorChoice::PaperBezier,
            segments: report_segments,
            map: None,
            rms,
            max,
        },
    )
}

/// Chooses the differential pressure and its monotonic windows, and fits
/// every joint's Bezier polynomial in it by least squares: every actuator
/// whose ΔP varies by at least 0.3 MPa is tried, split into its monotonic
/// windows, and the one with the smallest fit error (largest error per joint
/// relative to the joint's motion range, summed) is kept.
pub fn fit_estimator(
    rec: &TrackingLog,
    dp: &[[Pascal; 4]],
    order: usize,
) -> (Vec<SegmentSpec>, FitReport) {
    let dp: Vec<[f64; 4]> = dp.iter().map(|d| d.map(|p| f64::from(p.raw()))).collect();
    let range: [f64; 4] = std::array::from_fn(|j| {
        let (lo, hi) = rec
            .ticks
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
                (a.min(s.q[j]), b.max(s.q[j]))
            });
        (hi - lo).max(1e-3)
    });
    let mut best: Option<(f64, (Vec<SegmentSpec>, FitReport))> = None;
    for j in 0..4 {
        let (runs, span) = windows(&dp, j);
        if span < MIN_PARAMETER_SPAN_PA {
            continue;
        }
        let fit = fit_windows(rec, &dp, j, &runs, order);
        let score: f64 = (0..4).map(|k| fit.1.max[k] / range[k]).sum();
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, fit));
        }
    }
    match best {
        Some((_, fit)) => fit,
        None => fit_windows(rec, &dp, 1, &[(0, rec.ticks.len())], order),
    }
}

/// The nominal filtered ΔP of a recording's ΔP `dp` at every sample, with
/// the controller's own fixed-point filter: the rest average of the
/// session's `rest` ticks and sample 0's static pressures at sample 0 (the
/// start tick, as a run armed at rest), the moving stages after.
fn nominal_filtered_dp(
    rest: &[[Pascal; 4]],
    dp: &[[Pascal; 4]],
    alphas: (u16, u16),
) -> Vec<[Pascal; 4]> {
    let mut filter = DpFilter::new();
    let clamp =
        |d: &[Pascal; 4]| d.map(|p| Pascal::from_raw(p.raw().clamp(-MAX_DOMAIN_PA, MAX_DOMAIN_PA)));
    for d in rest {
        filter.update_rest(&clamp(d));
    }
    dp.iter()
        .enumerate()
        .map(|(k, d)| {
            if k == 0 {
                filter.update_rest(&clamp(d));
            } else {
                filter.update_moving(&clamp(d), alphas.0, alphas.1);
            }
            filter.output()
        })
        .collect()
}

/// A load point's tracking sessions as the table is built from them: the
/// first session (its commands are the feed-forward, its positions the
/// report's), and the mean over the sessions of the ΔP as the controller
/// sees it, at rest and at every tick.
#[derive(Debug, Clone, Default)]
struct LoadPointTracking {
    first: TrackingLog,
    rest_dp: Vec<[Pascal; 4]>,
    dp: Vec<[Pascal; 4]>,
}

/// The sessions of a bake (`TRACKING_REPEATS` per load point, in order)
/// merged per load point; refused if a point's sessions differ in length.
fn load_point_trackings(
    sessions: Vec<TrackingLog>,
    area_ratio_q15: &[u16; 4],
) -> Result<Vec<LoadPointTracking>, SimError> {
    let mean = |series: Vec<Vec<[Pascal; 4]>>| -> Option<Vec<[Pascal; 4]>> {
        let n = series.first()?.len();
        if series.iter().any(|s| s.len() != n) {
            return None;
        }
        Some(
            (0..n)
                .map(|k| {
                    std::array::from_fn(|j| {
                        let sum: f64 = series.iter().map(|s| f64::from(s[k][j].raw())).sum();
                        Pascal::from_raw((sum / series.len() as f64).round() as i32)
                    })
                })
                .collect(),
        )
    };
    let mut points = Vec::new();
    let mut sessions = sessions.into_iter().peekable();
    while sessions.peek().is_some() {
        let repeats: Vec<TrackingLog> = sessions.by_ref().take(TRACKING_REPEATS).collect();
        let uneven = || {
            SimError::Invalid(format!(
                "load point {}: its tracking sessions differ in length",
                points.len()
            ))
        };
        type DpOf = fn(&TrackingLog, &SensorCalibration, &[u16; 4]) -> Vec<[Pascal; 4]>;
        let mean_of = |dp_of: DpOf| {
            mean(
                repeats
                    .iter()
                    .map(|r| dp_of(r, &SENSOR_CALIBRATION, area_ratio_q15))
                    .collect(),
            )
            .ok_or_else(uneven)
        };
        let rest_dp = mean_of(TrackingLog::rest_differential_pressures)?;
        let dp = mean_of(TrackingLog::differential_pressures)?;
        let first = repeats.into_iter().next().unwrap_or_default();
        points.push(LoadPointTracking { first, rest_dp, dp });
    }
    Ok(points)
}

/// The area ratios κ = A_B/A_A the table forms its ΔP with, Q15
/// (FORMAT.md "The force-equivalent ΔP"): the crane's actuators' for the
/// pressure map, whose rest estimates of the pose and the tip mass must
/// not read the level the chambers were left at by the move before the
/// start (at the same load, the paper's P_A − P_B moves by (1 − κ) times
/// the rod side's level: with the lab crane's library, a 1.5 or 2.5 MPa
/// rest level instead of the 2.0 it was fitted at refused every start);
/// the paper's P_A − P_B (κ = 1) for its Bezier estimator, as it is
/// written.
fn area_ratios(crane: &CraneDescription<'_>, settings: &BakeSettings) -> [u16; 4] {
    if settings.estimator == EstimatorChoice::PaperBezier {
        return crane_core::PLAIN_DP;
    }
    std::array::from_fn(|j| {
        crane
            .params
            .actuators
            .get(j)
            .map_or(crane_core::AREA_RATIO_ONE, |a| {
                let q15 = (a.area_ratio() * f64::from(crane_core::AREA_RATIO_ONE)).round();
                q15.clamp(1.0, f64::from(crane_core::AREA_RATIO_ONE)) as u16
            })
    })
}

/// Everything of the table but the estimator (which the calibration fills
/// in) and the limits that depend on the fit.
fn table_spec(
    plan: &Plan,
    recs: &[LoadPointTracking],
    loads: &Loads,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> TableSpec {
    let traj = &plan.trajectory;
    let rec = &recs[0];
    let stride = settings.nominal_stride.max(1);
    let period_s = traj.dt;
    let alphas = settings.filter_alphas_q16(period_s);
    let nominal: Vec<[JointPos; 4]> = traj
        .q
        .iter()
        .step_by(usize::from(stride))
        .map(|q| q.map(JointPos::from_f64))
        .collect();
    let nominal_dp_of = |rec: &LoadPointTracking| -> Vec<[Pascal; 4]> {
        nominal_filtered_dp(&rec.rest_dp, &rec.dp, alphas)
            .into_iter()
            .step_by(usize::from(stride))
            .collect()
    };
    let commands_of = |rec: &LoadPointTracking| -> Vec<[ValveCommand; 4]> {
        rec.first
            .ticks
            .iter()
            .map(|t| t.command.map(ValveCommand::from_f64))
            .collect()
    };
    let nominal_dp = nominal_dp_of(rec);
    let further = recs[1..]
        .iter()
        .map(|r| crane_core::encode::LoadPointRows {
            valve_commands: commands_of(r),
            nominal_dp: nominal_dp_of(r),
        })
        .collect();
    // the allowed ΔP covers every load point's recording
    let mut dp_lo = [f64::INFINITY; 4];
    let mut dp_hi = [f64::NEG_INFINITY; 4];
    for d in recs.iter().flat_map(|r| &r.dp) {
        for (j, p) in d.iter().enumerate() {
            let p = f64::from(p.raw());
            dp_lo[j] = dp_lo[j].min(p);
            dp_hi[j] = dp_hi[j].max(p);
        }
    }
    let relief = crane.params.supply.relief_pa;
    let dp_allowed = std::array::from_fn(|j| {
        (
            Pascal::from_raw((dp_lo[j] - settings.dp_margin_pa).max(-relief).floor() as i32),
            Pascal::from_raw((dp_hi[j] + settings.dp_margin_pa).min(relief).ceil() as i32),
        )
    });
    TableSpec {
        name: table_name(&plan.spec.name),
        table_period_us: (period_s * 1e6).round() as u32,
        valve_commands: commands_of(rec),
        nominal_stride: stride,
        nominal,
        nominal_dp,
        initial: traj.q[0].map(JointPos::from_f64),
        start_tolerance: [JointPos::from_f64(settings.unobserved_start_tolerance); 4],
        max_deviation: [JointPos::from_f64(settings.min_deviation_limit); 4],
        max_deviation_growth: [JointPos::from_raw(0); 4],
        deviation_ticks: settings.deviation_ticks,
        dp_allowed,
        sensor: SENSOR_CALIBRATION,
        area_ratio_q15: crane_core::PLAIN_DP,
        positioning: crane_core::PositioningParams::default(),
        estimator: EstimatorSpec::PaperBezier(Vec::new()),
        observed_joints: if loads.varies() {
            OBSERVED_JOINTS_ANY_LOAD
        } else {
            OBSERVED_JOINTS
        },
        filter_alpha_q16: alphas.0,
        filter2_alpha_q16: alphas.1,
        fingerprint,
        slew_reference_window: JointPos::from_f64(settings.slew_reference_window),
        telescope_reference_window: JointPos::from_f64(settings.telescope_reference_window),
        band_mass: crane_core::Kilograms::from_raw(0),
        residual: crane_core::encode::ResidualSpec::default(),
        control: ControlMode::OpenLoop,
        load: load_spec(loads, further),
        oil: OilSpec::single(Celsius::from_f64(crane.params.oil_temperature())),
    }
}

/// The motion name cut to the table's 32 bytes at a character boundary.
pub fn table_name(name: &str) -> String {
    let mut end = name.len().min(crane_core::table::NAME_LEN);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    name[..end].to_string()
}

fn encode_spec(spec: &TableSpec) -> Result<Vec<u8>, SimError> {
    Ok(encode(spec)?)
}

/// The pressure map calibrated on `crane` from `settings.calibration_runs`
/// replays of the table `spec` from seeded perturbed starts, plus
/// `settings.rest_poses` static poses for the rest window. The runs play
/// the table in its control mode with the map `played` (one fitted
/// before) or, with `None`, an empty map, under which a trim table's
/// correction is zero: so a trim table's map can be refitted on the runs
/// of the trim that reads it. `prior`: the moving windows take the start
/// deviation as regressors too (`calibrate::fit_map`). Also returns the
/// band's scale mass M₀ [kg] (`calibrate::band_mass`; 0: not scaled).
fn calibrate(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
    played: Option<&[WindowSpec]>,
    prior: bool,
) -> Result<(Vec<WindowSpec>, MapFitReport, f64), SimError> {
    let samples = spec.valve_commands.len() as u32;
    let window_samples = settings.window_samples(spec.table_period_us);
    let windows = window_count(samples, window_samples) as usize;
    let mut provisional = spec.clone();
    provisional.estimator = EstimatorSpec::PressureMap {
        window_samples,
        map_actuators: MAP_ACTUATOR_BITS,
        windows: played.map_or_else(
            || vec![WindowSpec::default(); windows],
            <[WindowSpec]>::to_vec,
        ),
    };
    // the calibration runs must not be cut short by the supervisor, nor a
    // run the map was not fitted on have its inputs clamped
    let bytes = encode_spec(&unsupervised_open(provisional))?;
    let table = MotionTable::parse(&bytes).map_err(SimError::ProvisionalTable)?;
    // runs 0 … N−1 move from starts within ±calibration_offset; the static
    // poses after them sit at rest within ±rest_pose_offset
    let total = settings.calibration_runs + settings.rest_poses;
    let logs: Vec<Result<Vec<crate::build::calibrate::Row>, SimError>> = (0..total)
        .into_par_iter()
        .map(|run| {
            let seed = settings.calibration_seed.wrapping_add(run as u64);
            let moving = run < settings.calibration_runs;
            let d = if moving {
                settings.calibration_offset
            } else {
                settings.rest_pose_offset
            };
            // the runs the bands are taken from at the ends of the
            // envelope's tip masses and of the booms' start box
            let (start, conditions) = if run < BAND_RUNS {
                let corner = match spec.control {
                    ControlMode::OpenLoop => OPEN_LOOP_CORNER,
                    ControlMode::Trim(_) => TRIM_CORNER,
                };
                let (start, fraction) = band_run(run, seed, d, corner);
                (start, loads.conditions_at(crane, seed, fraction))
            } else {
                (seeded_start(seed, d), loads.conditions_for(crane, seed))
            };
            let log = sessions.play(
                &bytes,
                &RunRequest {
                    kind: SessionKind::Calibration,
                    index: run,
                    seed,
                    start,
                    rest_only: !moving,
                    conditions,
                },
            )?;
            Ok(rows_of(&table, &log.ticks, DEFAULT_START_TICK, crane, run))
        })
        .collect();
    let mut rows = Vec::new();
    for r in logs {
        rows.extend(r?);
    }
    let (mut specs, report) = fit_map(
        &rows,
        windows,
        settings.calibration_runs,
        total,
        prior,
        loads.varies(),
        spec.observed_joints,
    );
    if specs.is_empty() {
        specs.push(WindowSpec::default());
    }
    // the band's width scaled with the tip mass, open-loop tables only: a
    // trim table's at the same headroom stopped 2 more of 4,000 held-out
    // healthy working-day runs (and a nominal campaign run at 72 kg),
    // for a valve stuck at +0.3 on fleet crane 1 at 36 kg stopped 0.16 m
    // off the plan instead of 0.35
    let band_mass = if loads.varies() && spec.control == ControlMode::OpenLoop {
        let first = loads.points.first().copied().unwrap_or(0.0);
        let heaviest = loads.points.last().copied().unwrap_or(0.0);
        crate::build::calibrate::band_mass(
            &rows,
            &specs,
            settings.calibration_runs,
            first,
            heaviest,
        )
    } else {
        0.0
    };
    Ok((specs, report, band_mass))
}

/// Tracks, calibrates, gates and encodes an existing plan with the
/// sessions `sessions` serves (the simulator's, or recordings of them):
/// everything the bake learns of the crane comes from them; `crane` is
/// its description (label, joint limits and end stops, relief pressure,
/// envelope), `nominal` the nominal model's valve inverse a trim's gains
/// are designed on.
pub fn bake_with(
    plan: Plan,
    sessions: &dyn Sessions,
    nominal: &dyn ValveInverse,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
    fingerprint: [u8; FINGERPRINT_LEN],
) -> Result<Baked, SimError> {
    let traj = &plan.trajectory;
    let name = plan.spec.name.clone();
    if plan.spec.control == ControlChoice::Trim
        && settings.estimator == EstimatorChoice::PaperBezier
    {
        return Err(SimError::Invalid(format!(
            "bake of {name}: control mode trim needs the pressure-map estimator (the paper's Bezier estimator misses healthy runs by up to 0.3 rad, and a trim would act on that)"
        )));
    }
    if plan.spec.positioning && settings.estimator == EstimatorChoice::PaperBezier {
        return Err(SimError::Invalid(format!(
            "bake of {name}: positioning needs the pressure-map estimator (it moves the booms by the rest estimate, which the paper's Bezier estimator misses by up to 0.3 rad)"
        )));
    }
    let (loads, requests) = tracking_requests(crane, settings);
    let commissioning = tracking_plan(traj, nominal, crane, settings, fingerprint)?;
    let (sessions_recorded, tracking_max) =
        track_every_session(&plan, &commissioning, &requests, sessions, crane, settings)?;
    let area_ratio_q15 = area_ratios(crane, settings);
    let points = load_point_trackings(sessions_recorded, &area_ratio_q15)?;
    let mut spec = table_spec(&plan, &points, &loads, crane, settings, fingerprint);
    spec.area_ratio_q15 = area_ratio_q15;
    // the trim is part of the table its calibration, start check and
    // validation replays play
    let trim = (plan.spec.control == ControlChoice::Trim).then(|| {
        let design = trim_design::design(nominal, traj, &settings.trim);
        spec.control = ControlMode::Trim(design.params);
        design
    });
    // the tip mass at rest, before the calibration runs play the table at
    // the mass it estimates
    let mut load_fit = fit_rest_load(
        &mut spec,
        sessions,
        crane,
        &loads,
        settings.load_fit_poses,
        settings.calibration_offset,
        settings.load_fit_seed,
    )?;
    // the estimator fitted and gated, then the supervision measured on it
    let fit_and_supervise = |spec: &mut TableSpec, trim_map: Option<TrimMap>| {
        let fit = fit_estimator_of(spec, &points, sessions, crane, &loads, settings, trim_map)?;
        gate_fit(&fit, spec, settings, &name, crane)?;
        let start_check = supervise(spec, sessions, crane, &loads, settings, &name)?;
        Ok::<_, SimError>((fit, start_check))
    };
    let (mut fit, mut start_check) =
        fit_and_supervise(&mut spec, trim.is_some().then_some(TrimMap::Prior))?;
    // a trim table whose prior carries so much of the estimate that a
    // window's ΔP gains fall below the firmware's sensitivity floor at the
    // table's own start tolerance: fitted again without the prior (see
    // `TRIM_REFITS`)
    if trim.is_some() && fit.map.as_ref().is_some_and(|m| m.prior) && window_insensitive(&spec)? {
        (fit, start_check) = fit_and_supervise(&mut spec, Some(TrimMap::PriorFree))?;
    }
    // the oil points, measured on the finished table (`oil_points.rs`)
    if let Some(points) =
        oil_points::oil_points(crane).filter(|_| loads.varies() && settings.oil_points)
    {
        // a trim table `TRIM_OIL_PASSES` times
        let passes = if trim.is_some() { TRIM_OIL_PASSES } else { 1 };
        spec.oil = oil_points::measure(
            &spec,
            sessions,
            &loads,
            &points,
            settings.calibration_offset,
            passes,
        )?;
    }
    // the pressure-residual rule, on the table its oil points finished;
    // its plays' rest estimates of the tip mass widen the accepted range
    let (residual, rest_errors_kg) = residual_rule(&spec, sessions, crane, &loads, settings)?;
    spec.residual = residual;
    if let Some(fit) = load_fit.as_mut() {
        crate::build::load_points::widen_range(&mut spec.load, fit, &loads, &rest_errors_kg);
    }
    // the positioning on the finished table only: the bake's sessions
    // play from their drawn starts, which is what each fit needs to see
    let positioning = plan.spec.positioning.then(|| {
        let design = positioning_design::design(
            nominal,
            crane.kinematics,
            traj,
            &spec.start_tolerance,
            &settings.positioning,
        );
        spec.positioning = design.params;
        design
    });
    let table = encode_for_firmware(&spec, &name, crane)?;
    let recording = own_recording(points, &loads, crane);
    Ok(Baked {
        positioning,
        plan,
        recording,
        fit,
        tracking_max,
        fingerprint,
        table,
        start_check,
        trim,
        load_points: loads.points.clone(),
        load_fit,
    })
}

/// Every tracking session of `requests` (the commissioning plan at each
/// load point, each repeat), in order, and the largest tracking error per
/// joint over them [rad, m], refused above the tracking gate (but for a
/// motion recorded at speed).
fn track_every_session(
    plan: &Plan,
    commissioning: &[u8],
    requests: &[TrackRequest],
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    settings: &BakeSettings,
) -> Result<(Vec<TrackingLog>, [f64; 4]), SimError> {
    let (traj, name) = (&plan.trajectory, &plan.spec.name);
    let sessions_recorded: Vec<TrackingLog> = requests
        .par_iter()
        .map(|request| {
            sessions.track(commissioning, request).map_err(|e| {
                SimError::Invalid(format!(
                    "bake of {name} on crane {}: load point {} (session {}): {e}",
                    crane.label, request.load_point, request.repeat
                ))
            })
        })
        // the first load point's error in order, whichever thread met one first
        .collect::<Vec<_>>()
        .into_iter()
        .collect::<Result<_, _>>()?;
    // the gate holds at every session; the report gives the worst, and a
    // refusal names the session it was met in
    let mut tracking_max = [0.0f64; 4];
    let mut worst_session = [0usize; 4];
    for (k, rec) in sessions_recorded.iter().enumerate() {
        for (s, q) in rec.ticks.iter().zip(&traj.q) {
            for j in 0..4 {
                let e = (s.q[j] - q[j]).abs();
                if e > tracking_max[j] {
                    tracking_max[j] = e;
                    worst_session[j] = k;
                }
            }
        }
    }
    if !settings.start_moving {
        for j in 0..4 {
            if tracking_max[j] > settings.tracking_gate[j] {
                let at = requests.get(worst_session[j]).map_or(String::new(), |r| {
                    let mass = match r.conditions {
                        RunConditions::Under { tip_mass_kg, .. } => {
                            format!(", {tip_mass_kg:.0} kg")
                        }
                        RunConditions::AsIs => String::new(),
                    };
                    format!(" (load point {}{mass}, session {})", r.load_point, r.repeat)
                });
                let hint = sessions_recorded
                    .get(worst_session[j])
                    .and_then(|log| {
                        valve_authority(log, traj, j, plan.spec.profile.velocity_fraction)
                    })
                    .map_or(String::new(), |a| a.describe(j));
                return Err(SimError::Invalid(format!(
                    "bake of {name} on crane {}: tracking error of {} is {:.4} {}{at}, above the {} {} gate{hint}",
                    crane.label, JOINT_LABELS[j], tracking_max[j], JOINT_UNITS[j], settings.tracking_gate[j], JOINT_UNITS[j]
                )));
            }
        }
    }
    Ok((sessions_recorded, tracking_max))
}

/// Fits `spec`'s estimator: the paper's Bezier segments on the first load
/// point's mean ΔP, or the pressure map on calibration runs (a trim table's
/// refitted `TRIM_REFITS` times, see there).
fn fit_estimator_of(
    spec: &mut TableSpec,
    points: &[LoadPointTracking],
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
    trim_map: Option<TrimMap>,
) -> Result<FitReport, SimError> {
    Ok(match settings.estimator {
        EstimatorChoice::PaperBezier => {
            let first = points
                .first()
                .ok_or_else(|| SimError::Invalid("bake: no load point tracked".into()))?;
            let (segments, fit) = fit_estimator(&first.first, &first.dp, settings.bezier_order);
            spec.estimator = EstimatorSpec::PaperBezier(segments);
            fit
        }
        EstimatorChoice::PressureMap => {
            // a trim table: the first calibration runs play it with an
            // empty map (no correction: open loop), then the map is
            // refitted on runs played with the trim on the map before, so
            // that it is fitted on the motions the trimmed crane makes
            // (see `TRIM_REFITS`)
            let (windows, report, band_mass) = match trim_map {
                None => calibrate(spec, sessions, crane, loads, settings, None, true)?,
                Some(kind) => {
                    // the prior's refits first, if asked; where they
                    // diverge, the map without the prior
                    let with_prior = if kind == TrimMap::Prior {
                        trim_fit(spec, sessions, crane, loads, settings, TrimMap::Prior)?
                    } else {
                        None
                    };
                    match with_prior {
                        Some(fit) => fit,
                        None => {
                            trim_fit(spec, sessions, crane, loads, settings, TrimMap::PriorFree)?
                                .ok_or_else(|| {
                                    SimError::Invalid(format!(
                                        "bake of {}: its trim's pressure map, refitted on trimmed \
                                     runs without the start-deviation prior, left the plan \
                                     further than open loop",
                                        spec.name
                                    ))
                                })?
                        }
                    }
                }
            };
            spec.band_mass = crane_core::Kilograms::from_f64(band_mass);
            let window_samples = settings.window_samples(spec.table_period_us);
            spec.estimator = EstimatorSpec::PressureMap {
                window_samples,
                map_actuators: MAP_ACTUATOR_BITS,
                windows,
            };
            FitReport {
                estimator: EstimatorChoice::PressureMap,
                segments: Vec::new(),
                rms: report.rms,
                max: report.max,
                map: Some(report),
            }
        }
    })
}

/// A trim table's map of `kind`: fitted on runs played open loop (an empty
/// map), then refitted, each time on runs the trim played with the map
/// before. `None` when a refit's runs left the plan further than the
/// open-loop runs did (RMS of q − q_nom over the trimmed booms: the trim
/// then pushes the crane by its own map's prediction, and the refits
/// diverge).
fn trim_fit(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
    kind: TrimMap,
) -> Result<Option<(Vec<WindowSpec>, MapFitReport, f64)>, SimError> {
    let (prior, refits) = match kind {
        TrimMap::Prior => (true, TRIM_REFITS),
        TrimMap::PriorFree => (false, TRIM_REFITS_PRIOR_FREE),
    };
    let first = calibrate(spec, sessions, crane, loads, settings, None, prior)?;
    let booms = |r: &MapFitReport| r.moving_deviation_rms[1].hypot(r.moving_deviation_rms[2]);
    let open_loop = booms(&first.1);
    let mut fit = first;
    for _ in 0..refits {
        fit = calibrate(spec, sessions, crane, loads, settings, Some(&fit.0), prior)?;
        if booms(&fit.1) > open_loop {
            return Ok(None);
        }
    }
    fit.1.trim_refits = refits;
    Ok(Some(fit))
}

/// Sets `spec`'s supervision from measurements on the crane: the start
/// tolerance from the start check (the firmware's bound where nothing is
/// measured) and the deviation limits from the validation replays; returns
/// what the start check found.
fn supervise(
    spec: &mut TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
    name: &str,
) -> Result<Option<StartCheck>, SimError> {
    let start_check =
        if settings.estimator == EstimatorChoice::PressureMap && !settings.start_moving {
            let check = start_check(spec, sessions, crane, loads, settings)?;
            spec.start_tolerance = check.tolerance.map(JointPos::from_f64);
            Some(check)
        } else {
            spec.start_tolerance = [JointPos::from_f64(settings.unobserved_start_tolerance); 4];
            None
        };
    // a motion recorded at speed cannot start from rest (no healthy run to
    // measure), and the paper's Bezier estimator misses healthy runs by up
    // to 0.3 rad (it is kept to reproduce the paper's figures, not to
    // supervise): both get the firmware's bounds
    let validation = if settings.start_moving || settings.estimator == EstimatorChoice::PaperBezier
    {
        None
    } else {
        Some(validate(spec, sessions, crane, loads, settings)?)
    };
    spec.max_deviation = deviation_limits(validation.as_ref(), settings, name, crane)?;
    spec.max_deviation_growth = growth_limits(validation.as_ref(), settings, spec.observed_joints);
    Ok(start_check)
}

/// Refuses a pressure map whose fit error on an observed joint is above
/// the fit gate (but for a motion recorded at speed).
fn gate_fit(
    fit: &FitReport,
    spec: &TableSpec,
    settings: &BakeSettings,
    name: &str,
    crane: &CraneDescription<'_>,
) -> Result<(), SimError> {
    if settings.estimator != EstimatorChoice::PressureMap || settings.start_moving {
        return Ok(());
    }
    for j in (0..4).filter(|j| spec.observed_joints & (1 << j) != 0) {
        let (rms, max) = (fit.rms[j], fit.max[j]);
        if rms > settings.fit_gate_rms || max > settings.fit_gate_max {
            return Err(SimError::Invalid(format!(
                "bake of {name} on crane {}: estimator fit error of {} is RMS {rms:.4} / max {max:.4} {}, above the {} / {} gate",
                crane.label, JOINT_LABELS[j], JOINT_UNITS[j], settings.fit_gate_rms, settings.fit_gate_max
            )));
        }
    }
    Ok(())
}

/// Whether `spec`'s pressure map has a window the firmware would refuse as
/// too insensitive to the pressures at the table's start tolerance
/// (`SafetyLimits::window_insensitive`, the `window.gain` check).
fn window_insensitive(spec: &TableSpec) -> Result<bool, SimError> {
    let bytes = encode_spec(spec)?;
    let table = crate::build::sessions::parse_table(&bytes)?;
    Ok(SafetyLimits::FIRMWARE.window_insensitive(&table))
}

/// The finished table's bytes, refused if the firmware would refuse it at
/// boot (a field loosening its safety limits).
fn encode_for_firmware(
    spec: &TableSpec,
    name: &str,
    crane: &CraneDescription<'_>,
) -> Result<Vec<u8>, SimError> {
    let table = encode_spec(spec)?;
    let parsed = crate::build::sessions::parse_table(&table)?;
    if let Some(field) =
        SafetyLimits::FIRMWARE.loosened_by(&parsed, parsed.header().table_period_us)
    {
        return Err(SimError::Invalid(format!(
            "bake of {name} on crane {}: table field {field} loosens the firmware's safety limits (core/FORMAT.md): the board would refuse the table",
            crane.label
        )));
    }
    Ok(table)
}

/// The recording a bake reports: the first tracking session of the load
/// point nearest the crane's own tip mass.
fn own_recording(
    points: Vec<LoadPointTracking>,
    loads: &Loads,
    crane: &CraneDescription<'_>,
) -> TrackingLog {
    let own = loads
        .points
        .iter()
        .enumerate()
        .min_by(|a, b| {
            (a.1 - crane.params.payload_kg)
                .abs()
                .total_cmp(&(b.1 - crane.params.payload_kg).abs())
        })
        .map_or(0, |(i, _)| i);
    points
        .into_iter()
        .nth(own)
        .map(|p| p.first)
        .unwrap_or_default()
}

/// What the start-check measurement found, per joint [rad, m] (the
/// observed joints; the others get `unobserved_start_tolerance`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StartCheck {
    /// Largest |start estimate − initial| of joint j over the starts that
    /// must be accepted: every observed joint in turn ±`start_accept` off,
    /// and healthy placements within ±`calibration_offset` on every joint
    /// (the nominal runs' starts).
    pub accept_max: [f64; 4],
    /// Smallest |start estimate − initial| of joint j over the starts that
    /// must be refused (joint j ±`start_refuse` off).
    pub refuse_min: [f64; 4],
    /// The tolerance set: midway between the two, within the firmware's
    /// bound.
    pub tolerance: [f64; 4],
    /// Joints whose accepted and refused starts overlap (accept_max ≥
    /// refuse_min): the pressures at rest cannot tell a start
    /// `start_accept` off from one `start_refuse` off there, and the
    /// midway tolerance errs both ways.
    pub overlap: u8,
}

/// The start tolerance from measured start estimates (FORMAT.md, "The
/// start tolerance rule"): the fitted table replayed at rest (no start)
/// from starts ±`start_accept` off on each observed joint and ±`start_refuse`
/// off on each, `start_check_seeds` sensor-noise draws each, and from
/// 2·`start_check_seeds` healthy placements within ±`calibration_offset`
/// on every joint; per observed
/// joint the tolerance is midway between the largest estimate deviation an
/// accepted start showed and the smallest a refused start showed, capped
/// below the firmware's bound.
fn start_check(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
) -> Result<StartCheck, SimError> {
    let bytes = encode_spec(&without_supervision(spec.clone()))?;
    let initial = spec.initial.map(|q| q.to_f64());
    let observed: Vec<usize> = (0..4)
        .filter(|j| spec.observed_joints & (1 << j) != 0)
        .collect();
    let cases = start_cases(&observed, settings);
    let estimates: Vec<Result<(&StartCase, [f64; 4]), SimError>> = cases
        .par_iter()
        .enumerate()
        .map(|(index, case)| {
            let request = RunRequest {
                kind: SessionKind::StartCheck,
                index,
                seed: case.seed,
                start: case.start,
                rest_only: true,
                conditions: loads.conditions_for(crane, case.seed),
            };
            Ok((case, estimate_at_rest(&bytes, sessions, &request)?))
        })
        .collect::<Vec<_>>();
    let estimates = crate::error::in_order(estimates);
    let mut check = StartCheck {
        accept_max: [0.0; 4],
        refuse_min: [f64::INFINITY; 4],
        tolerance: [settings.unobserved_start_tolerance; 4],
        overlap: 0,
    };
    for (case, est) in estimates? {
        if case.refused {
            for &j in observed.iter().filter(|&&j| case.start[j] != 0.0) {
                check.refuse_min[j] = check.refuse_min[j].min((est[j] - initial[j]).abs());
            }
        } else {
            for &k in &observed {
                check.accept_max[k] = check.accept_max[k].max((est[k] - initial[k]).abs());
            }
        }
    }
    // the firmware refuses a tolerance of 0.05 or more: one unit below it
    let cap = SafetyLimits::FIRMWARE.max_start_tolerance;
    for &j in &observed {
        let (accept, refuse) = (check.accept_max[j], check.refuse_min[j]);
        if accept >= refuse {
            check.overlap |= 1 << j;
        }
        check.tolerance[j] = (0.5 * (accept + refuse)).min(cap[j].to_f64());
    }
    Ok(check)
}

/// What the validation replays measured, per joint [rad, m].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Validation {
    /// Largest |estimate − nominal| over the running ticks: the deviation a
    /// healthy crane shows the supervisor.
    pub healthy_max: [f64; 4],
    /// RMS of estimate − true over the same ticks.
    pub estimate_rms: [f64; 4],
    /// Largest change of (estimate − nominal) since the first running tick:
    /// what a healthy crane's deviation grows by along the motion.
    pub healthy_growth: [f64; 4],
}

/// Replays `spec` (its estimator fitted, supervision provisional) open loop
/// on `crane` from `validation_runs` seeded starts within
/// ±`calibration_offset`, with the supervision off, and measures what a
/// healthy run shows.
fn validate(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
) -> Result<Validation, SimError> {
    // no start tolerance either: the measured one is already in `spec`, and
    // a healthy start it refuses must still count here
    let bytes = encode_spec(&without_supervision(spec.clone()))?;
    let logs = validation_plays(
        &bytes,
        sessions,
        crane,
        loads,
        settings,
        0..settings.validation_runs,
    )?;
    let mut v = Validation {
        healthy_max: [0.0; 4],
        estimate_rms: [0.0; 4],
        healthy_growth: [0.0; 4],
    };
    let mut sq = [0.0; 4];
    let mut n = 0usize;
    for log in logs.iter().take(settings.validation_runs) {
        let mut at_start = None;
        for t in &log.ticks {
            let (Some(est), Some(qn)) = (t.estimate, t.q_nominal) else {
                continue;
            };
            n += 1;
            let deviation: [f64; 4] = std::array::from_fn(|j| est[j] - qn[j]);
            // growth from the first running tick's deviation, as the
            // controller judges it (from the start check's estimate)
            let start = if t.state == crane_core::State::Running {
                *at_start.get_or_insert(deviation)
            } else {
                deviation
            };
            for j in 0..4 {
                v.healthy_max[j] = v.healthy_max[j].max(deviation[j].abs());
                v.healthy_growth[j] = v.healthy_growth[j].max((deviation[j] - start[j]).abs());
                sq[j] += (est[j] - t.q[j]).powi(2);
            }
        }
    }
    if n > 0 {
        v.estimate_rms = sq.map(|s| (s / n as f64).sqrt());
    }
    Ok(v)
}

/// The validation plays `runs` of `bytes` (seeded starts within
/// ±`calibration_offset`, seeded conditions), in order.
fn validation_plays(
    bytes: &[u8],
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
    runs: std::ops::Range<usize>,
) -> Result<Vec<crate::build::sessions::SessionLog>, SimError> {
    validation_plays_under(bytes, sessions, settings, runs, |_, seed| {
        loads.conditions_for(crane, seed)
    })
}

/// The sensor-noise seed of validation play `run`.
fn validation_seed(settings: &BakeSettings, run: usize) -> u64 {
    settings.validation_seed.wrapping_add(run as u64)
}

/// [`validation_plays`] with each run's conditions from
/// `conditions(run, seed)` (`seed`: [`validation_seed`]).
fn validation_plays_under(
    bytes: &[u8],
    sessions: &dyn Sessions,
    settings: &BakeSettings,
    runs: std::ops::Range<usize>,
    conditions: impl Fn(usize, u64) -> RunConditions + Sync,
) -> Result<Vec<crate::build::sessions::SessionLog>, SimError> {
    let d = settings.calibration_offset;
    let logs: Vec<Result<_, SimError>> = runs
        .into_par_iter()
        .map(|run| {
            let seed = validation_seed(settings, run);
            sessions.play(
                bytes,
                &RunRequest {
                    kind: SessionKind::Validation,
                    index: run,
                    seed,
                    start: seeded_start(seed, d),
                    rest_only: false,
                    conditions: conditions(run, seed),
                },
            )
        })
        .collect();
    crate::error::in_order(logs)
}

/// Runs of the pressure-residual rule's limit and fit set that play at
/// the envelope's corners: the first 16 of each (4 at each of the
/// lightest and heaviest load point × the coldest and hottest oil), the
/// rest at drawn conditions. Drawn conditions reach the corners rarely,
/// and a model fitted and a limit taken on drawn runs alone stopped every
/// healthy circle run at the campaign's envelope corners.
const RESIDUAL_CORNER_RUNS: usize = 16;

/// Seed of the residual sets' oil temperatures (apart from the load draw's).
const RESIDUAL_OIL_SEED: u64 = 0x0E5D_0A11;

/// The conditions of run `k` of a residual set (seeded `seed`): a corner
/// of the envelope for the first [`RESIDUAL_CORNER_RUNS`], else a tip mass
/// drawn over the load points and an oil temperature over the envelope
/// (whatever the other validation runs do: a table of several oil points
/// reads the oil, so the model must see it; one that does not plays at
/// the crane's own oil, as it is used). A crane without an envelope, or a
/// table of one load point, plays as the other validation runs.
fn residual_conditions(
    loads: &Loads,
    crane: &CraneDescription<'_>,
    reads_oil: bool,
    k: usize,
    seed: u64,
) -> RunConditions {
    let (Some(e), true) = (crane.params.envelope, loads.varies()) else {
        return loads.conditions_for(crane, seed);
    };
    let (lo, hi) = loads.span();
    let [cold, hot] = e.oil_temperature_c;
    let corner = k < RESIDUAL_CORNER_RUNS;
    let oil_c = reads_oil.then(|| {
        if corner {
            if (k / 2).is_multiple_of(2) {
                cold
            } else {
                hot
            }
        } else {
            ChaCha8Rng::seed_from_u64(seed ^ RESIDUAL_OIL_SEED).gen_range(cold..=hot)
        }
    });
    RunConditions::Under {
        tip_mass_kg: match (corner, k % 2) {
            (true, 0) => lo,
            (true, _) => hi,
            _ => loads.draw(crane, seed),
        },
        oil_c,
    }
}

/// The pressure-residual rule of the finished `spec` (oil points and all;
/// `residual_fit.rs`), from validation plays after the first
/// `validation_runs`: the next `validation_runs` set its limit, the
/// `residual_runs` after them its model. A Bezier table, or a bake without
/// validation, has none. Also returns the rest estimate's error of the
/// tip mass (estimated − played) of each of those plays that ran \[kg\]:
/// plays across the envelope on the finished table.
fn residual_rule(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    settings: &BakeSettings,
) -> Result<(crane_core::encode::ResidualSpec, Vec<f64>), SimError> {
    use crate::build::residual_fit;
    if !matches!(spec.estimator, EstimatorSpec::PressureMap { .. })
        || settings.start_moving
        || settings.residual_runs == 0
    {
        return Ok((crane_core::encode::ResidualSpec::default(), Vec::new()));
    }
    let played = without_supervision(spec.clone());
    let bytes = encode_spec(&played)?;
    let first = settings.validation_runs;
    let checked = settings.validation_runs;
    let runs = first..first + checked + settings.residual_runs;
    let conditions_of = |run: usize, seed: u64| {
        let k = run - first;
        let k = if k < checked { k } else { k - checked };
        residual_conditions(loads, crane, spec.oil.points.len() >= 2, k, seed)
    };
    let logs = validation_plays_under(&bytes, sessions, settings, runs.clone(), conditions_of)?;
    let played_conditions: Vec<RunConditions> = runs
        .map(|run| conditions_of(run, validation_seed(settings, run)))
        .collect();
    let table = crate::build::sessions::parse_table(&bytes)?;
    let inputs: Vec<residual_fit::RunInputs> = logs
        .iter()
        .map(|l| residual_fit::map_inputs(&table, &l.ticks))
        .collect();
    let (check_runs, fit_runs) = inputs.split_at(checked.min(inputs.len()));
    let windows = residual_fit::fit(&table, fit_runs);
    let mut with_model = played.clone();
    with_model.residual.windows = windows.clone();
    let model_bytes = encode_spec(&with_model)?;
    let model = crate::build::sessions::parse_table(&model_bytes)?;
    let maxima = residual_fit::run_maxima_q16(&model, check_runs);
    let conditions: Vec<[i32; 2]> = check_runs.iter().map(|r| r.conditions).collect();
    let (limit_q8, limit_slopes) = residual_fit::limit(
        &maxima,
        &conditions,
        crane_core::residual::condition_spans(model.header()),
    );
    let rest_errors_kg = logs
        .iter()
        .zip(&played_conditions)
        .filter_map(|(l, c)| {
            let RunConditions::Under { tip_mass_kg, .. } = c else {
                return None;
            };
            let start = l
                .ticks
                .iter()
                .find(|t| t.state == crane_core::State::Running)?;
            Some(start.load.to_f64() - tip_mass_kg)
        })
        .collect();
    Ok((
        crane_core::encode::ResidualSpec {
            limit_q8,
            limit_slopes,
            windows,
        },
        rest_errors_kg,
    ))
}

/// The deviation limits of the rule in FORMAT.md: per joint the healthy
/// maximum plus `deviation_sigmas`·σ, at least `min_deviation_limit`. A
/// limit the firmware's [`SafetyLimits::FIRMWARE`] would refuse fails the
/// bake: the motion drifts too far open loop to be supervised. Without
/// validation (a motion recorded at speed, the paper's estimator) every
/// limit is the firmware's.
fn deviation_limits(
    validation: Option<&Validation>,
    settings: &BakeSettings,
    name: &str,
    crane: &CraneDescription<'_>,
) -> Result<[JointPos; 4], SimError> {
    let bound = SafetyLimits::FIRMWARE.max_deviation;
    let Some(v) = validation else {
        return Ok(bound);
    };
    let mut limits = [JointPos::from_raw(0); 4];
    for j in 0..4 {
        let limit = (v.healthy_max[j] + settings.deviation_sigmas * v.estimate_rms[j])
            .max(settings.min_deviation_limit);
        let raw = JointPos::from_f64(limit);
        if raw.raw() > bound[j].raw() {
            return Err(SimError::Invalid(format!(
                "bake of {name} on crane {}: the deviation limit of {} would be {limit:.4} {} (healthy runs deviate up to {:.4}), above the firmware's {:.4}: the motion drifts too far open loop to be supervised",
                crane.label, JOINT_LABELS[j], JOINT_UNITS[j], v.healthy_max[j], bound[j].to_f64()
            )));
        }
        limits[j] = raw;
    }
    Ok(limits)
}

/// The deviation-growth limits of the rule in FORMAT.md: for each joint
/// the estimator observes (`observed` bits; never the slew) the healthy
/// growth plus `deviation_sigmas`·σ, at least `min_deviation_limit`; 0 (not
/// judged) for the others and without validation.
fn growth_limits(
    validation: Option<&Validation>,
    settings: &BakeSettings,
    observed: u8,
) -> [JointPos; 4] {
    let Some(v) = validation else {
        return [JointPos::from_raw(0); 4];
    };
    std::array::from_fn(|j| {
        if j == 0 || observed & (1 << j) == 0 {
            return JointPos::from_raw(0);
        }
        let limit = (v.healthy_growth[j] + settings.growth_sigmas * v.estimate_rms[j])
            .max(settings.min_deviation_limit);
        // the format's largest, just under 1 rad or m
        JointPos::from_raw(JointPos::from_f64(limit).raw().min(i32::from(u16::MAX)))
    })
}

/// One start the start-check measurement replays at rest.
#[derive(Debug, Clone, Copy)]
struct StartCase {
    /// Offset from the initial configuration [rad, m].
    start: [f64; 4],
    /// Whether the start check must refuse it.
    refused: bool,
    /// Sensor-noise seed.
    seed: u64,
}

/// The start-check cases: every observed joint ±`start_accept` and
/// ±`start_refuse` off in turn, and healthy placements within
/// ±`calibration_offset` on every joint, `start_check_seeds` (twice as many
/// placements) each, seeded from `start_check_seed`.
fn start_cases(observed: &[usize], settings: &BakeSettings) -> Vec<StartCase> {
    let offsets = [
        (settings.start_accept, false),
        (-settings.start_accept, false),
        (settings.start_refuse, true),
        (-settings.start_refuse, true),
    ];
    let single = observed
        .iter()
        .flat_map(|&j| offsets.map(|(offset, refused)| (j, offset, refused)))
        .flat_map(|(j, offset, refused)| {
            (0..settings.start_check_seeds).map(move |_| {
                let mut start = [0.0; 4];
                start[j] = offset;
                (start, refused)
            })
        });
    let placements = (0..2 * settings.start_check_seeds).map(|n| {
        let seed = settings.start_check_seed ^ 0x9_0000 ^ n as u64;
        (seeded_start(seed, settings.calibration_offset), false)
    });
    single
        .chain(placements)
        .enumerate()
        .map(|(k, (start, refused))| StartCase {
            start,
            refused,
            seed: settings.start_check_seed.wrapping_add(k as u64),
        })
        .collect()
}

/// The estimate the start check would judge: `table` (supervision off)
/// with the crane at rest at the request's start, on the last armed tick.
fn estimate_at_rest(
    table: &[u8],
    sessions: &dyn Sessions,
    request: &RunRequest,
) -> Result<[f64; 4], SimError> {
    let log = sessions.play(table, request)?;
    log.ticks
        .get(DEFAULT_START_TICK.saturating_sub(1))
        .and_then(|t| t.estimate)
        .ok_or_else(|| SimError::Invalid("start check: no estimate at rest".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 100-tick session of joint 1 planned at 0.2 rad/s, its command
    /// `u(k)` and the kit reading it at `v(k)` rad/s.
    fn session(
        u: impl Fn(usize) -> f64,
        v: impl Fn(usize) -> f64,
    ) -> (TrackingLog, crane_motions::trajectory::Trajectory) {
        let n = 100;
        let dt = 0.01;
        let mut q = 0.0;
        let ticks = (0..n)
            .map(|k| {
                let t = crate::build::sessions::TrackingTick {
                    q: [0.0, q, 0.0, 0.0],
                    kit_counts: [0; 4],
                    counts: [0; 8],
                    command: [0.0, u(k), 0.0, 0.0],
                };
                q += v(k) * dt;
                t
            })
            .collect();
        let traj = crane_motions::trajectory::Trajectory {
            dt,
            t: (0..n).map(|k| k as f64 * dt).collect(),
            theta: vec![0.0; n],
            theta_dot: vec![0.0; n],
            theta_ddot: vec![0.0; n],
            q: vec![[0.0; 4]; n],
            qd: vec![[0.0, 0.2, 0.0, 0.0]; n],
            qdd: vec![[0.0; 4]; n],
            qddd: vec![[0.0; 4]; n],
            tip: vec![[0.0; 3]; n],
        };
        let log = TrackingLog {
            period_s: dt,
            ticks,
            ..Default::default()
        };
        (log, traj)
    }

    #[test]
    fn a_valve_held_at_full_scale_below_the_planned_speed_is_named_with_a_slower_fraction() {
        // 60 ticks (0.6 s) at full scale moving 0.18 of the planned 0.2
        // rad/s: ratio 0.9, fraction 0.9 × 0.9 − 0.02 = 0.79 → 0.75
        let (log, traj) = session(
            |k| if (20..80).contains(&k) { 1.0 } else { 0.6 },
            |k| if (20..80).contains(&k) { 0.18 } else { 0.2 },
        );
        let a = valve_authority(&log, &traj, 1, 0.9).unwrap();
        assert!((a.at_full_scale_s - 0.6).abs() < 1e-9, "{a:?}");
        assert!((a.achieved - 0.18).abs() < 1e-9 && (a.planned - 0.2).abs() < 1e-12);
        assert!((a.suggested_fraction - 0.75).abs() < 1e-12, "{a:?}");
        assert!(a.describe(1).contains("--velocity-fraction 0.75"));
        // the other joints never saturate
        assert_eq!(valve_authority(&log, &traj, 2, 0.9), None);
    }

    #[test]
    fn a_bounce_through_full_scale_or_a_valve_that_keeps_up_is_not_put_down_to_authority() {
        // 10 ticks (0.1 s) at full scale: a bounce, below 0.2 s
        let (log, traj) = session(|k| if (20..30).contains(&k) { 1.0 } else { 0.5 }, |_| 0.15);
        assert_eq!(valve_authority(&log, &traj, 1, 0.9), None);
        // at full scale for 0.6 s, at the planned speed
        let (log, traj) = session(|k| if (20..80).contains(&k) { 1.0 } else { 0.5 }, |_| 0.2);
        assert_eq!(valve_authority(&log, &traj, 1, 0.9), None);
        // at full scale against the plan's direction (braking)
        let (log, traj) = session(|k| if (20..80).contains(&k) { -1.0 } else { 0.5 }, |_| 0.1);
        assert_eq!(valve_authority(&log, &traj, 1, 0.9), None);
    }

    #[test]
    fn monotonic_runs_split_at_reversals_and_ignore_small_wiggles() {
        let x = [0.0, 1.0, 2.0, 1.99, 3.0, 2.0, 1.0, 0.0, 0.5, 1.0];
        assert_eq!(monotonic_runs(&x, 0.1), vec![(0, 5), (5, 8), (8, 10)]);
        assert_eq!(monotonic_runs(&[1.0, 1.0, 1.0], 0.1), vec![(0, 3)]);
    }

    #[test]
    fn bezier_fit_reproduces_a_cubic() {
        let s: Vec<f64> = (0..50).map(|i| i as f64 / 49.0).collect();
        let y: Vec<f64> = s.iter().map(|v| 0.3 - v + 2.0 * v * v * v).collect();
        let c = fit_bezier(&s, &y, 3);
        for (si, yi) in s.iter().zip(&y) {
            let e: f64 = bernstein(3, *si)
                .iter()
                .zip(&c)
                .map(|(b, c)| b * c)
                .sum::<f64>()
                - yi;
            assert!(e.abs() < 1e-6, "{e}");
        }
    }
}
