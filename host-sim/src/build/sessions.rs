//! The sessions a bake runs on a crane, and the only way the table builder
//! (`bake`, `calibrate`, `load_points`, `oil_points`) learns anything from
//! one: the closed-loop tracking of the plan at each load point
//! ([`Sessions::track`]), and open-loop plays of a provisional or finished
//! table with position-sensor truth ([`Sessions::play`]: the rest poses of
//! the load fit, the calibration runs and static poses, the start-check
//! placements, the validation runs, the oil-point runs). Each request says
//! what a technician or the simulator must do (start offset, rest only or
//! to the end, tip mass and oil temperature); each answer is what a board
//! with a commissioning kit records ([`TrackingLog`], [`SessionLog`]).
//!
//! `sim_sessions::SimSessions` runs them on the simulated crane;
//! `recording` writes them to files as it serves them and reads them back,
//! so a table can be built from recordings alone. This module and the
//! builder (`bake`, `calibrate`, `load_points`, `oil_points`,
//! `trim_design`) do not reach the simulated plant.

use crane_core::zeroing::dp_offsets;
use crane_core::{Kilograms, Pascal, SensorCalibration, SensorReadings, State};
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::params::PlantParams;
use crane_core::MotionTable;
use crane_motions::crane::Crane;

/// The transducers' calibration every table carries (its header's
/// `sensor`), through which the tracking sessions' counts are read.
pub const SENSOR_CALIBRATION: SensorCalibration = SensorCalibration::REFERENCE;

/// The joints as messages name them.
pub const JOINT_LABELS: [&str; 4] = [
    "q1 (slew)",
    "q2 (inner boom)",
    "q3 (outer boom)",
    "q4 (telescope)",
];
/// The joints' position units.
pub const JOINT_UNITS: [&str; 4] = ["rad", "rad", "rad", "m"];

/// Default largest integration step of the simulator's sessions \[s\]: one
/// controller tick (the library's 100 Hz tables), which the integrator
/// halves where the physics needs a shorter one (`crate::sim::plant`).
pub const DEFAULT_DT: f64 = 1e-2;

/// Ticks the crane sits armed at rest before start in every replay: 2 s at
/// 100 Hz, as an operator arms, checks the crane and presses start. The
/// controller averages the static pressures over this time (its rest
/// average), which is what the start estimate and the start check see. A
/// rest pose ends there.
pub const DEFAULT_START_TICK: usize = 200;

/// Ticks a play records whose state is finished or aborted before it
/// ends: 51 (half a second at 100 Hz of the crane at rest after the end,
/// valves neutral). [`play_len`] says where a play ends.
pub const PLAY_TAIL_TICKS: usize = 51;

/// Ticks a play may run past its start tick and its table's last sample
/// before it is cut: 200, 2 s at 100 Hz (a run that never finishes).
pub const PLAY_OVERRUN_TICKS: usize = 200;

/// The most ticks a play of a table of `samples` samples started at
/// `start_tick` records: `samples + start_tick + PLAY_OVERRUN_TICKS`, or
/// `start_tick` for a rest-only play.
pub fn max_play_ticks(samples: usize, start_tick: usize, rest_only: bool) -> usize {
    let most = samples + start_tick + PLAY_OVERRUN_TICKS;
    if rest_only {
        most.min(start_tick)
    } else {
        most
    }
}

/// How long a play whose tick `k` has ended (finished or aborted) when
/// `ended(k)` is: up to its [`PLAY_TAIL_TICKS`]-th ended tick, that one
/// included, and at most `most` ticks ([`max_play_ticks`]). Every play
/// session is exactly this long, whether the simulator or a board
/// recorded it.
pub fn play_len(most: usize, ended: impl Fn(usize) -> bool) -> usize {
    let mut count = 0;
    for k in 0..most {
        if ended(k) {
            count += 1;
            if count == PLAY_TAIL_TICKS {
                return k + 1;
            }
        }
    }
    most
}

/// What the builder knows of the crane a table is for: its name, its plant
/// file (tip mass, envelope, oil, relief pressure, end stops) and its
/// kinematics (joint limits) — a description, not a simulation.
#[derive(Debug, Clone, Copy)]
pub struct CraneDescription<'a> {
    /// How it is named (`lab`, `fleet:3`, a plant file).
    pub label: &'a str,
    /// Its plant file.
    pub params: &'a PlantParams,
    /// Its kinematics and joint limits.
    pub kinematics: &'a Crane,
}

/// A start offset drawn uniformly within ±`offset` on every joint from
/// `seed` [rad, m]: the starts the builder asks a play to begin from (and
/// the held-out and campaign runs').
pub fn seeded_start(seed: u64, offset: f64) -> [f64; 4] {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    std::array::from_fn(|_| rng.gen_range(-offset..=offset))
}

/// Linear interpolation at `sample` of the table's rows stored every
/// `nominal_stride` samples (`row(r)`: nominal positions or nominal ΔP; the
/// controller interpolates the same rows in fixed point).
pub fn interpolated(
    table: &MotionTable<'_>,
    sample: u32,
    row: impl Fn(u32) -> [f64; 4],
) -> [f64; 4] {
    let stride = u32::from(table.header().nominal_stride);
    let (r, within) = (sample / stride, sample % stride);
    let (a, b) = (row(r), row(r + 1));
    let w = f64::from(within) / f64::from(stride);
    std::array::from_fn(|j| (1.0 - w) * a[j] + w * b[j])
}

/// Parses a motion table given as bytes (not from a file: the error names
/// it "table").
pub fn parse_table(bytes: &[u8]) -> Result<MotionTable<'_>, SimError> {
    MotionTable::parse(bytes).map_err(|e| SimError::Table {
        path: "table".into(),
        message: e.to_string(),
    })
}

/// What a session is for (the recording's file names and headers say it),
/// in the order a bake runs them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SessionKind {
    /// The plan tracked in closed loop at one load point.
    Tracking,
    /// A rest pose at a known tip mass, for the rest estimate of the load.
    LoadFit,
    /// A calibration run (moving) or static pose of the provisional table.
    Calibration,
    /// A placement at rest that the start check's tolerance is measured on.
    StartCheck,
    /// A validation run of the fitted table.
    Validation,
    /// A run at one oil temperature (or the reference) of the finished table.
    OilPoint,
}

impl SessionKind {
    /// The kind as the recordings' file names spell it.
    pub fn name(self) -> &'static str {
        match self {
            SessionKind::Tracking => "tracking",
            SessionKind::LoadFit => "load-fit",
            SessionKind::Calibration => "calibration",
            SessionKind::StartCheck => "start-check",
            SessionKind::Validation => "validation",
            SessionKind::OilPoint => "oil-point",
        }
    }
}

/// The crane's conditions during a session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RunConditions {
    /// The crane as it is (its own tip mass and oil temperature).
    AsIs,
    /// A tip mass \[kg\] and, if given, an oil temperature \[°C\].
    Under {
        /// Tip mass (grapple and load) \[kg\].
        tip_mass_kg: f64,
        /// Oil temperature \[°C\] (`None`: the crane's own).
        oil_c: Option<f64>,
    },
}

/// One open-loop play of a table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunRequest {
    /// What it is for.
    pub kind: SessionKind,
    /// Its index among the plays of its kind of the same table.
    pub index: usize,
    /// The sensors' noise seed (the simulator's; a board records what its
    /// transducers read).
    pub seed: u64,
    /// Start offset from the table's initial configuration [rad, m].
    pub start: [f64; 4],
    /// Whether the play ends at the start tick (a pose at rest) instead of
    /// running the table to its end.
    pub rest_only: bool,
    /// The crane's conditions.
    pub conditions: RunConditions,
}

/// One closed-loop tracking of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackRequest {
    /// The load point's index.
    pub load_point: usize,
    /// Which of the load point's repeated sessions this is (0 …
    /// `bake::TRACKING_REPEATS` − 1: the same test weight tracked again).
    pub repeat: usize,
    /// The sensors' noise seed (the simulator's; a board records what its
    /// transducers read).
    pub seed: u64,
    /// The crane's conditions.
    pub conditions: RunConditions,
}

/// One tick of a tracking session: the state at the start of the tick and
/// the command applied during it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingTick {
    /// Joint positions (the commissioning kit's position sensors) [rad, m].
    pub q: [f64; 4],
    /// The kit's counts those positions were read from.
    pub kit_counts: [u16; 4],
    /// The chamber transducers' raw counts A0, B0, A1, B1, … (as
    /// `Controller::step` reads them).
    pub counts: [u16; 8],
    /// Valve commands (−1 … 1), as the controller will play them.
    pub command: [f64; 4],
}

/// What a tracking session recorded.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingLog {
    /// Tick period \[s\].
    pub period_s: f64,
    /// The key-on zeroing before the session (`crane_core::zeroing`): every
    /// channel's vented average in 1/256 counts.
    pub key_on_zero_q8: [u32; 8],
    /// The ticks at rest at the plan's start before the motion, valves
    /// neutral (`crane_core::commissioning::REST_TICKS`): the nominal ΔP's
    /// rest average.
    pub rest: Vec<TrackingTick>,
    /// One entry per tick of the plan.
    pub ticks: Vec<TrackingTick>,
}

impl TrackingLog {
    /// Each tick's ΔP per actuator as the controller sees it: P_A − κ·P_B
    /// of the counts through `calibration` with the area ratios
    /// `area_ratio_q15`, less the key-on zeroing's (`Controller::step`'s
    /// arithmetic, to the pascal).
    pub fn differential_pressures(
        &self,
        calibration: &SensorCalibration,
        area_ratio_q15: &[u16; 4],
    ) -> Vec<[Pascal; 4]> {
        self.zeroed_dp(&self.ticks, calibration, area_ratio_q15)
    }

    /// [`Self::differential_pressures`] of the rest ticks.
    pub fn rest_differential_pressures(
        &self,
        calibration: &SensorCalibration,
        area_ratio_q15: &[u16; 4],
    ) -> Vec<[Pascal; 4]> {
        self.zeroed_dp(&self.rest, calibration, area_ratio_q15)
    }

    /// The ΔP of `ticks` less the key-on zero's.
    fn zeroed_dp(
        &self,
        ticks: &[TrackingTick],
        calibration: &SensorCalibration,
        area_ratio_q15: &[u16; 4],
    ) -> Vec<[Pascal; 4]> {
        let zero = dp_offsets(calibration, &self.key_on_zero_q8, area_ratio_q15);
        ticks
            .iter()
            .map(|t| {
                let readings = SensorReadings {
                    counts: t.counts,
                    oil_counts: 0,
                };
                let dp = calibration.differential_pressures(&readings, area_ratio_q15);
                std::array::from_fn(|j| Pascal::from_raw(dp[j].raw().saturating_sub(zero[j].raw())))
            })
            .collect()
    }
}

/// One tick of an open-loop play: the controller's status and what the
/// sensors read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionTick {
    /// Controller state after the tick.
    pub state: State,
    /// Table sample (while running).
    pub sample: Option<u32>,
    /// Joint positions (the commissioning kit's position sensors) [rad, m].
    pub q: [f64; 4],
    /// The kit's counts those positions were read from.
    pub kit_counts: [u16; 4],
    /// The table's nominal positions at this sample [rad, m].
    pub q_nominal: Option<[f64; 4]>,
    /// The controller's estimate [rad, m].
    pub estimate: Option<[f64; 4]>,
    /// The controller's filtered ΔP per actuator \[Pa\].
    pub filtered_dp: [i32; 4],
    /// The tip mass the controller estimated at rest.
    pub load: Kilograms,
    /// Raw pressure counts.
    pub counts: [u16; 8],
    /// The oil temperature transmitter's counts.
    pub oil_counts: u16,
    /// Valve commands (−1 … 1).
    pub valves: [f64; 4],
}

/// What an open-loop play recorded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionLog {
    /// One entry per tick, from the first armed tick after the key-on
    /// zeroing.
    pub ticks: Vec<SessionTick>,
}

/// A source of sessions: the simulator, or recordings.
pub trait Sessions: Sync {
    /// Plays the commissioning plan `plan` (`crane_core::commissioning`:
    /// the plan tracked in closed loop on the kit's sensors) under
    /// `request`.
    fn track(&self, plan: &[u8], request: &TrackRequest) -> Result<TrackingLog, SimError>;
    /// Plays `table` (an unsigned encoded table) open loop under `request`.
    fn play(&self, table: &[u8], request: &RunRequest) -> Result<SessionLog, SimError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hand-derived lengths: a play that finishes at tick 10 and stays
    /// finished ends with its 51st finished tick (tick 60, 61 ticks); one
    /// that never ends at its most; a rest-only play at its start tick.
    #[test]
    fn a_play_ends_with_its_51st_ended_tick_or_at_its_most() {
        let most = max_play_ticks(1000, 200, false);
        assert_eq!(most, 1400);
        assert_eq!(play_len(most, |k| k >= 10), 61);
        assert_eq!(play_len(most, |_| false), 1400);
        // finished from tick 1380: only 20 ended ticks before the most
        assert_eq!(play_len(most, |k| k >= 1380), 1400);
        assert_eq!(max_play_ticks(1000, 200, true), 200);
        assert_eq!(play_len(200, |_| false), 200);
    }
}
