//! Safety limits that belong to the firmware, not to the table.
//!
//! A motion table carries its own supervision settings (deviation limits,
//! debounce, start tolerance, allowed ΔP, sensor valid range). A table with
//! a correct CRC could otherwise switch supervision off: a deviation limit
//! of 64 rad, a debounce of 65,535 ticks, a 1 s period (a 1 s dead-man
//! reaction), full-scale valve steps between samples. [`SafetyLimits`] are
//! bounds compiled into the firmware; a table may only tighten them.
//! [`crate::Controller::new`] refuses a table that would loosen any of
//! them, naming the field ([`crate::ConfigError::LoosensSafetyLimit`]), so
//! the firmware's `build.rs` refuses it at build, the board refuses it on
//! selection, and the simulator's replays refuse it too.

use crate::fixed::{JointPos, Pascal, ValveCommand};
use crate::positioning::PositioningParams;
use crate::table::{MotionTable, TableHeader};
use crate::JOINT_COUNT;

/// Bounds a table's supervision settings must stay within, and the
/// firmware's own plausibility limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SafetyLimits {
    /// Largest deviation limit a table may set, per joint.
    pub max_deviation: [JointPos; JOINT_COUNT],
    /// Largest start tolerance a table may set, per joint.
    pub max_start_tolerance: [JointPos; JOINT_COUNT],
    /// Longest the estimate may stay over its deviation limit before the
    /// abort, as `deviation_ticks` × controller period \[µs\].
    pub max_debounce_us: u32,
    /// Longest table period \[µs\]: every rule, the dead-man included, reacts
    /// within one period.
    pub max_table_period_us: u32,
    /// Largest change of one valve command between consecutive samples, in
    /// raw command units ([`ValveCommand::FULL_SCALE`] = fully open).
    pub max_valve_step_raw: u16,
    /// The allowed ΔP range of every actuator must lie within ±this.
    pub max_abs_dp: Pascal,
    /// A sensor reading below this many counts must be invalid: the table's
    /// `valid_min_counts` may not be lower.
    pub min_sensor_valid_counts: u16,
    /// A sensor reading above this many counts must be invalid: the table's
    /// `valid_max_counts` may not be higher.
    pub max_sensor_valid_counts: u16,
    /// Largest change of one chamber reading between consecutive running
    /// ticks; a larger one aborts ([`crate::Fault::SensorJump`]). No table
    /// field: the firmware's own plausibility rule
    /// (`plausibility`).
    pub max_reading_step: Pascal,
    /// Most running ticks one chamber reading may hold the very same count,
    /// whatever the motion does; longer aborts
    /// ([`crate::Fault::SensorStuck`]). A property of the board's
    /// transducers and ADC (their noise), so no table field: the firmware's
    /// own plausibility rule (`plausibility`). `u16::MAX`: a channel is
    /// only judged while its actuator's nominal ΔP changes.
    pub max_frozen_ticks: u16,
    /// Smallest and largest slew reference window a table may set: the
    /// start needs the switch made, so a window must exist and be narrower
    /// than the start offset that must be refused.
    pub slew_reference_window: (JointPos, JointPos),
    /// Smallest and largest telescope reference window a table may set, as
    /// for the slew: the start needs the switch made.
    pub telescope_reference_window: (JointPos, JointPos),
    /// Largest trim authority a table may set, per joint, in raw command
    /// units ([`ValveCommand::FULL_SCALE`] = fully open).
    pub max_trim_authority: u16,
    /// Longest a trim correction may stay at its authority before the
    /// abort, as `trim_saturation_ticks` × controller period \[µs\].
    pub max_trim_saturation_us: u32,
    /// The counts a table may name as 0 Pa: [low, high].
    pub sensor_zero_counts: (u16, u16),
    /// The transducer scales a table may name, Pa per count × 2¹⁶: [low,
    /// high].
    pub sensor_pa_per_count_q16: (u32, u32),
    /// Lowest cut-off of either ΔP filter stage \[mHz\]: a slower stage
    /// holds the filtered ΔP, and so the band and the estimate, near where
    /// it was while the crane leaves its plan.
    pub min_filter_cutoff_mhz: u32,
    /// Widest expected-ΔP band (a pressure-map window's domain) per
    /// actuator.
    pub max_band_width: Pascal,
    /// Smallest sensitivity of a pressure-map window, per observed joint:
    /// how far its gains can move the estimate across the window's band,
    /// Σ_a |K_ja|·(hi_a − lo_a), as a fraction ×256 of the joint's start
    /// tolerance. A window below it barely sees the pressures (zeroed
    /// gains blind the start check and the deviation rule).
    pub min_window_span_q8: u16,
    /// Largest pressure a vented chamber may read at key-on
    /// ([`crate::zeroing`]); beyond it the zeroing refuses every start,
    /// naming the channel. No table field: the firmware's own rule.
    pub max_zero_offset: Pascal,
    /// Largest |valve command| a table's positioning may set
    /// ([`crate::positioning`]), raw command units.
    pub max_positioning_command: u16,
    /// Most positioning passes a table may set.
    pub max_positioning_passes: u8,
    /// Longest one positioning move may last \[µs\]: the controller cuts
    /// a longer one short (no table field bounds it alone: the move's
    /// length follows from the deviation read).
    pub max_positioning_move_us: u32,
    /// Longest a table's positioning may settle after a move, as
    /// `positioning_settle_ticks` × controller period \[µs\].
    pub max_positioning_settle_us: u32,
}

impl SafetyLimits {
    /// The firmware's limits (the simulator replays with the same ones).
    pub const FIRMWARE: SafetyLimits = SafetyLimits {
        // 0.06 rad at the booms is 0.29 m at the tip at the 4.8 m reach,
        // and 0.06 m of telescope is as much: a crane that far from its
        // plan is not doing the planned motion. It is also below the
        // product specs' 3.5% position margin (64 mrad on q2), so a limit
        // at the bound still aborts before the margin is used up.
        max_deviation: [JointPos(3932); JOINT_COUNT],
        // 0.05 rad/m: a start at least that far from the motion's initial
        // configuration must be refused (the start-check requirement), so
        // no tolerance may reach it.
        max_start_tolerance: [JointPos(3276); JOINT_COUNT],
        // 0.2 s: at the booms' fastest drift seen in faults (a dead valve:
        // ~0.2 rad/s on q3) 0.2 s is 0.04 rad beyond the limit, inside the
        // 64 mrad margin the product leaves.
        max_debounce_us: 200_000,
        // 20 ms: twice the product's 10 ms period.
        max_table_period_us: 20_000,
        // A quarter of full scale per sample: the library's largest step is
        // a few percent (jerk-limited plans, PI tracking); a step of 25% in
        // 10 ms is a pressure shock, and ±1 alternation is a fault.
        max_valve_step_raw: ValveCommand::FULL_SCALE.unsigned_abs() / 4,
        // ±25 MPa: the reference transducer's range (0–25 MPa per chamber).
        max_abs_dp: Pascal(25_000_000),
        // 0.25 V / 4.75 V of the reference 0.5–4.5 V transducer: an open
        // wire (pulled down) or a short to the supply reads beyond them.
        min_sensor_valid_counts: 205,
        max_sensor_valid_counts: 3890,
        // 2.5 MPa per tick. Measured on the lab crane: at most 0.55 MPa
        // (72 counts) in the campaign's 100 nominal runs of each library
        // motion at the 10 ms period (`crane-sim campaign` prints the
        // nominal runs' largest step beside this limit): the
        // jerk-limited tables bound how fast the flows change, and the boom
        // mode's ripple at 4.5–5 Hz moves a few hundred kPa per tick at
        // most. Five times that, and half the 5 MPa in-range spike the
        // supervision must catch on the tick.
        max_reading_step: Pascal(2_500_000),
        // 40 ticks (0.4 s at 10 ms, inside the 0.5 s a stuck channel must
        // be caught in): the reference transducer's 20 kPa of noise is 2.6
        // counts RMS, so a live reading repeats its last count with odds of
        // about 0.15, and 39 times in a row with odds of about 10⁻³². An
        // actuator the motion holds still (the slew in most library
        // motions) holds its chamber pressures too, so only this catches
        // its frozen channel. A board whose transducers have less than
        // about one count of noise needs a longer window (0.5 counts: odds
        // of about 0.6 per repeat, 2·10⁻⁹ per window).
        max_frozen_ticks: 40,
        // (0, 0.05) rad, ends excluded: the slew's position is not
        // observable from pressure at rest (no gravity load about its
        // axis), so the start needs the slew reference switch at the
        // motion's start angle, whose window must be narrower than the
        // 0.05 rad a start must be refused at.
        slew_reference_window: (JointPos(1), JointPos(3276)),
        // (0, 0.05) m, ends excluded: the telescope's extension is not
        // observable from pressure at rest either (1 kg of tip mass gives
        // the rest ΔPs of 8-67 mm of extension: host-sim's example
        // `telescope_at_rest`), so the start needs the telescope reference
        // switch at the motion's start extension, narrower than the 0.05 m
        // a start must be refused at.
        telescope_reference_window: (JointPos(1), JointPos(3276)),
        // 15% of full scale: the trim corrects a drift, it does not drive
        // the motion. At the booms' valve gains above the spool overlap
        // (0.27–0.58 rad/s per unit command on the library's trim table;
        // `crane-sim library` prints them) 15% is 0.04–0.09 rad/s: what a
        // trim acting on a wrong estimate can add until another rule stops
        // the run (a transducer drifting 1 MPa/s is stopped within 0.8 s
        // in the campaign). The bake's own authorities are a third of it
        // or less (0.055 / 0.026 of full scale).
        max_trim_authority: 4915,
        // 1 s: five times the 0.2 s bound on the deviation debounce, so a
        // correction pinned at its authority that long is not a transient
        // (a trim that oscillates, a crane that does not answer it).
        max_trim_saturation_us: 1_000_000,
        // 250 kPa, 1% of the reference transducer's 25 MPa span: twice the
        // ±0.5% zero tolerance of a hydraulic pressure transducer's
        // accuracy class and five times the fleet's ±50 kPa spread, with
        // room for a tank line's back-pressure (10–30 kPa). A vented chamber
        // reading more is a transducer out of its class or a crane not
        // vented.
        max_zero_offset: Pascal(250_000),
        // 0.4 … 0.6 V at the transducer (0.5 V ± 0.1 V, ±2.5% of the 4 V
        // span: five times the ±0.5% zero tolerance of a transducer's
        // accuracy class) through the board's 0.66 divider into its 12-bit
        // 3.3 V ADC: 0.4·0.66/3.3·4095 = 327.6, 0.6 V = 491.4 counts
        sensor_zero_counts: (328, 491),
        // transducers of 10 … 60 MPa over the 3276-count span (0.5–4.5 V):
        // the ranges made for 16–35 MPa mobile hydraulics, with room; ×2¹⁶:
        // 10e6/3276·65536 = 200 048 840, 60e6/3276·65536 = 1 200 293 040
        sensor_pa_per_count_q16: (200_048_840, 1_200_293_040),
        // 0.1 Hz (a 1.6 s time constant): the bake's stages are 1 and
        // 0.3 Hz; a stage at 0.1 Hz shows a ΔP step at 12% of its size
        // after the 0.2 s debounce bound, one at 0.3 Hz at 31%
        min_filter_cutoff_mhz: 100,
        // 50 MPa: the widest ΔP two 25 MPa transducers can show (−25 …
        // +25 MPa); no measured band comes near (the lab library's widest is
        // 1.56 MPa, pile-to-bunk's outer boom), and a tighter physical bound
        // needs a measurement of the narrowest fault a band must see
        max_band_width: Pascal(50_000_000),
        // 1/8 of the start tolerance: an accepted start and a refused one
        // differ by at least the tolerance, so a window whose whole band
        // moves the estimate by an eighth of it reads them nearly alike.
        // The lab library's least sensitive window moves q2 by 0.27 of
        // its tolerance (the trimmed parabola; the median window 0.89–6.62
        // times it; `cargo test -p crane-core --all-features --test
        // safety_bounds -- --nocapture` prints them), so the bound refuses
        // that table's gains shrunk 2.2-fold, the circle's 17-fold, and
        // zeroed gains
        min_window_span_q8: 32,
        // 30% of full scale: twice the trim's bound. At the booms' valve
        // gains above the spool overlap (0.25-0.58 rad/s per unit command,
        // `crane-sim library` prints them) the command the bake's 0.02
        // rad/s positioning speed needs is 0.08-0.12 of full scale with
        // the 0.06 overlap; 30% moves a boom at most 0.17 rad/s, what a
        // running table's feed-forward does every second.
        max_positioning_command: 9830,
        // 3: a pass ends within the estimate's error at rest (a few mrad)
        // of the start unless the valve does not do what it is told; two
        // more are for a crane whose valve gain is off the nominal one.
        max_positioning_passes: 3,
        // 2 s: the largest start tolerance (0.05 rad) at 0.025 rad/s; a
        // move that long at the positioning speed is a start as far off
        // as the start check accepts.
        max_positioning_move_us: 2_000_000,
        // 5 s: the bake settles 3 s, what the booms' chambers take to relax
        // after a move on the lab crane (host-sim's
        // `positioning_design::PositioningSettings::settle_s`), with room
        // for a crane whose oil holds more air; longer and the operator
        // waits on a crane already at rest.
        max_positioning_settle_us: 5_000_000,
    };

    /// No bounds at all: for the host's calibration replays of provisional
    /// tables only (their supervision must not stop the runs that measure
    /// it). Nothing on the board uses it.
    pub const UNBOUNDED: SafetyLimits = SafetyLimits {
        max_deviation: [JointPos(i32::MAX); JOINT_COUNT],
        max_start_tolerance: [JointPos(i32::MAX); JOINT_COUNT],
        max_debounce_us: u32::MAX,
        max_table_period_us: u32::MAX,
        max_valve_step_raw: u16::MAX,
        max_abs_dp: Pascal(i32::MAX),
        min_sensor_valid_counts: 0,
        max_sensor_valid_counts: u16::MAX,
        max_reading_step: Pascal(i32::MAX),
        max_frozen_ticks: u16::MAX,
        slew_reference_window: (JointPos(0), JointPos(i32::MAX)),
        telescope_reference_window: (JointPos(0), JointPos(i32::MAX)),
        max_trim_authority: u16::MAX,
        max_trim_saturation_us: u32::MAX,
        max_zero_offset: Pascal(i32::MAX),
        sensor_zero_counts: (0, u16::MAX),
        sensor_pa_per_count_q16: (1, u32::MAX),
        min_filter_cutoff_mhz: 0,
        max_band_width: Pascal(i32::MAX),
        min_window_span_q8: 0,
        max_positioning_command: u16::MAX,
        max_positioning_passes: u8::MAX,
        max_positioning_move_us: u32::MAX,
        max_positioning_settle_us: u32::MAX,
    };

    /// The longest positioning move at `period_us` \[ticks\]: the controller
    /// cuts a longer one short.
    pub fn max_positioning_move_ticks(&self, period_us: u32) -> u16 {
        u16::try_from(
            self.max_positioning_move_us
                .checked_div(period_us)
                .unwrap_or(0),
        )
        .unwrap_or(u16::MAX)
    }

    /// The first field of `table` (played at `period_us`) that loosens a
    /// limit, by the name FORMAT.md gives it; `None` if every one holds.
    pub fn loosened_by(&self, table: &MotionTable<'_>, period_us: u32) -> Option<&'static str> {
        let h = table.header();
        if let Some(field) = self
            .supervision_loosened(h, period_us)
            .or_else(|| self.sensing_loosened(h))
            .or_else(|| self.positioning_loosened(&table.positioning(), period_us))
        {
            return Some(field);
        }
        if self.band_too_wide(table) {
            return Some("window.domain");
        }
        if self.window_insensitive(table) {
            return Some("window.gain");
        }
        self.valve_step_too_large(table).then_some("valve_command")
    }

    /// The supervision's limits (in ticks of `period_us`): the table period,
    /// the deviation limits and their debounce, the start tolerance, the
    /// slew and telescope reference windows, the trim's authority and
    /// saturation time.
    fn supervision_loosened(&self, h: &TableHeader, period_us: u32) -> Option<&'static str> {
        // first: the debounce and trim bounds are in ticks of this period
        if h.table_period_us > self.max_table_period_us {
            return Some("table_period_us");
        }
        let over = |values: &[JointPos; JOINT_COUNT], bounds: &[JointPos; JOINT_COUNT]| {
            values.iter().zip(bounds).any(|(v, b)| v.0 > b.0)
        };
        if over(&h.max_deviation, &self.max_deviation) {
            return Some("max_deviation");
        }
        if over(&h.start_tolerance, &self.max_start_tolerance) {
            return Some("start_tolerance");
        }
        if u64::from(h.deviation_ticks).saturating_mul(u64::from(period_us))
            > u64::from(self.max_debounce_us)
        {
            return Some("deviation_ticks");
        }
        let outside = |window: JointPos, (narrowest, widest): (JointPos, JointPos)| {
            window.0 < narrowest.0 || window.0 > widest.0
        };
        if outside(h.slew_reference_window, self.slew_reference_window) {
            return Some("slew_reference_window");
        }
        if outside(
            h.telescope_reference_window,
            self.telescope_reference_window,
        ) {
            return Some("telescope_reference_window");
        }
        if let Some(trim) = h.control.trim() {
            if trim.authority.iter().any(|a| *a > self.max_trim_authority) {
                return Some("trim_authority");
            }
            if u64::from(trim.saturation_ticks).saturating_mul(u64::from(period_us))
                > u64::from(self.max_trim_saturation_us)
            {
                return Some("trim_saturation_ticks");
            }
        }
        None
    }

    /// The positioning's limits: its commands, passes and settle.
    fn positioning_loosened(&self, p: &PositioningParams, period_us: u32) -> Option<&'static str> {
        if p.command
            .iter()
            .flatten()
            .any(|c| c.unsigned_abs() > self.max_positioning_command)
        {
            return Some("positioning_command");
        }
        if p.passes > self.max_positioning_passes {
            return Some("positioning_passes");
        }
        if u64::from(p.settle_ticks).saturating_mul(u64::from(period_us))
            > u64::from(self.max_positioning_settle_us)
        {
            return Some("positioning_settle_ticks");
        }
        None
    }

    /// The sensing's limits: the ΔP range, the transducers' valid range,
    /// zero and scale, the ΔP filter's cut-offs.
    fn sensing_loosened(&self, h: &TableHeader) -> Option<&'static str> {
        let bound = self.max_abs_dp.0;
        if h.dp_allowed
            .iter()
            .any(|(lo, hi)| lo.0 < bound.saturating_neg() || hi.0 > bound)
        {
            return Some("dp_allowed");
        }
        if h.sensor.valid_min_counts < self.min_sensor_valid_counts
            || h.sensor.valid_max_counts > self.max_sensor_valid_counts
        {
            return Some("sensor.valid_range");
        }
        let (zero_lo, zero_hi) = self.sensor_zero_counts;
        if !(zero_lo..=zero_hi).contains(&h.sensor.zero_counts) {
            return Some("sensor.zero_counts");
        }
        let (scale_lo, scale_hi) = self.sensor_pa_per_count_q16;
        if !(scale_lo..=scale_hi).contains(&h.sensor.pa_per_count_q16) {
            return Some("sensor.pa_per_count_q16");
        }
        // α ≥ 1 − e^(−2π·f·T) ≈ 2π·f·T (the linear term, a little more: the
        // bound is the stricter for it), ×2¹⁶, T the table period in µs
        let alpha_min = u64::from(self.min_filter_cutoff_mhz)
            .saturating_mul(u64::from(h.table_period_us))
            .saturating_mul(411_775) // 2π · 2¹⁶
            .checked_div(1_000_000_000) // mHz · µs to Hz · s
            .unwrap_or(0);
        if u64::from(h.filter_alpha_q16) < alpha_min {
            return Some("filter_alpha");
        }
        if u64::from(h.filter2_alpha_q16) < alpha_min {
            return Some("filter2_alpha");
        }
        None
    }

    /// Whether any load point's valve commands step between two samples by
    /// more than the firmware allows (each is played at some tip mass).
    fn valve_step_too_large(&self, table: &MotionTable<'_>) -> bool {
        let h = table.header();
        // over the raw bytes: a selection checks a whole table in one tick
        let step = self.max_valve_step_raw;
        for point in 0..h.load.count {
            let rows = table.valve_command_bytes(point);
            // two consecutive samples' 16 bytes at a time (one bounds
            // check, then constant offsets: four i16 a sample)
            let samples = rows.len().checked_div(JOINT_COUNT * 2).unwrap_or(0);
            let jump = (1..samples).any(|k| {
                let at = k.saturating_sub(1).saturating_mul(JOINT_COUNT * 2);
                let Some(pair) = rows
                    .get(at..at.saturating_add(JOINT_COUNT * 4))
                    .and_then(|p| <[u8; JOINT_COUNT * 4]>::try_from(p).ok())
                else {
                    return false;
                };
                let [a0, a1, b0, b1, c0, c1, d0, d1, e0, e1, f0, f1, g0, g1, h0, h1] = pair;
                let before = [[a0, a1], [b0, b1], [c0, c1], [d0, d1]];
                let after = [[e0, e1], [f0, f1], [g0, g1], [h0, h1]];
                before
                    .iter()
                    .zip(&after)
                    .any(|(x, y)| i16::from_le_bytes(*x).abs_diff(i16::from_le_bytes(*y)) > step)
            });
            if jump {
                return true;
            }
        }
        false
    }

    /// Whether any pressure-map window moves an observed joint's estimate
    /// across its band by less than [`Self::min_window_span_q8`] of the
    /// joint's start tolerance (gains raw K·2⁴⁸ rad/Pa, bands in Pa): the
    /// `window.gain` check of [`Self::loosened_by`], on its own for a baker
    /// choosing between maps.
    pub fn window_insensitive(&self, table: &MotionTable<'_>) -> bool {
        let h = table.header();
        if h.estimator != crate::table::EstimatorKind::PressureMap {
            return false;
        }
        let layout = table.window_layout();
        let columns = layout.columns();
        (0..u32::from(h.estimator_count)).any(|w| {
            let bytes = table.window_bytes(w);
            let word = |at: usize| crate::table::read_i32(bytes, at);
            layout.row_joints().iter().enumerate().any(|(row, joint)| {
                // Σ |K|·width in Q48 rad: |K| < 2³¹, width < 2²⁸ Pa, four
                // columns: below 2⁶¹
                let span = layout
                    .column_actuators()
                    .iter()
                    .enumerate()
                    .map(|(column, actuator)| {
                        let a = usize::from(*actuator).saturating_mul(4);
                        let k = word(
                            layout.gains().saturating_add(
                                row.saturating_mul(columns)
                                    .saturating_add(column)
                                    .saturating_mul(4),
                            ),
                        );
                        let lo = word(layout.domain_low().saturating_add(a));
                        let hi = word(layout.domain_high().saturating_add(a));
                        match (k, lo, hi) {
                            (Some(k), Some(lo), Some(hi)) => u64::from(k.unsigned_abs())
                                .saturating_mul(
                                    u64::try_from(i64::from(hi).saturating_sub(i64::from(lo)))
                                        .unwrap_or(0),
                                ),
                            _ => 0,
                        }
                    })
                    .fold(0u64, u64::saturating_add);
                let tolerance = h
                    .start_tolerance
                    .get(usize::from(*joint))
                    .map_or(0, |t| u64::try_from(t.0).unwrap_or(0));
                // tolerance Q16 → Q48 is « 32; the fraction ×256 is » 8
                let floor = tolerance
                    .saturating_mul(u64::from(self.min_window_span_q8))
                    .saturating_mul(1 << 24);
                span < floor
            })
        })
    }

    /// Whether any pressure-map window's domain (band) of any actuator is
    /// wider than [`Self::max_band_width`].
    fn band_too_wide(&self, table: &MotionTable<'_>) -> bool {
        let layout = table.window_layout();
        let (lo_at, hi_at) = (layout.domain_low(), layout.domain_high());
        (0..u32::from(table.header().estimator_count)).any(|w| {
            let bytes = table.window_bytes(w);
            (0..JOINT_COUNT).any(|a| {
                let word = |at: usize| {
                    crate::table::read_i32(bytes, at.saturating_add(a.saturating_mul(4)))
                };
                match (word(lo_at), word(hi_at)) {
                    (Some(lo), Some(hi)) => {
                        i64::from(hi).saturating_sub(i64::from(lo))
                            > i64::from(self.max_band_width.0)
                    }
                    _ => false,
                }
            })
        })
    }
}
