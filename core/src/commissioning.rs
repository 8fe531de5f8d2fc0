//! Commissioning: the commissioning kit's position sensors and the
//! tracking controller a plan is recorded with (the paper's Section V: the
//! nominal valve signals recorded while the crane tracks the plan in closed
//! loop with position sensors).
//!
//! A [`TrackingPlan`] (format in `core/FORMAT.md`, "Commissioning plan") is
//! the plan as the tracker plays it: per tick the planned positions, the
//! planned velocities (taken a valve lag ahead) and each cylinder's moment
//! arm at the planned position; per joint the nominal valve inverse's
//! overlap and opening per cylinder speed and the following-error limit;
//! per kit channel its count-to-position map and plausible count range.
//! [`Tracker::step`] is feed-forward plus PI in integer arithmetic, less a
//! pressure-feedback damping term on the joint's high-passed ΔP,
//!
//! ```text
//! e = q_ref − q_kit,   I = clamp(I + e·T, ±I_max),   v = v_ref + Kp·e + Ki·I
//!                      (I held while the last command was at full scale
//!                      and e would push it further: anti-windup)
//! w = arm·v,           u = sign(w)·(overlap + min(|w|·per_speed, 1)·(1 − overlap))
//! L = L + α·(ΔP − L),  u = clamp(u − D·(ΔP − L), ±1)
//! ```
//!
//! so the board and the simulator's recording compute the same command
//! bits from the same kit counts and pressure readings. The damping is
//! what lets a crane with soft oil (a low bulk modulus: a low, lightly
//! damped hydraulic resonance) track the plan within the bake's gate: the
//! oscillation of the load shows in ΔP first, and a command that opposes
//! its fast part damps it (the standard pressure feedback of hydraulic
//! cranes) while the low-pass keeps the load's static ΔP out of it. It
//! stops (returns a [`TrackingFault`], the caller sets every valve
//! neutral) on a kit reading outside its plausible range, a damped joint's
//! pressure reading outside the transducer's valid range, or a following
//! error beyond the joint's limit.

use crate::fixed::{JointPos, ValveCommand};
use crate::sensor::{SensorCalibration, SensorReadings};
use crate::table::{read_i16, read_i32, read_u16, read_u32, CRC32, FINGERPRINT_LEN};
use crate::JOINT_COUNT;

/// The commissioning plan's first four bytes.
pub const PLAN_MAGIC: [u8; 4] = *b"CRCP";
/// The commissioning plan format version this crate reads and writes.
pub const PLAN_VERSION: u16 = 2;
/// Bytes before the first row.
pub const PLAN_HEADER_LEN: usize = 176;
/// Bytes of one row: planned positions, planned velocities, moment arms.
pub const PLAN_ROW_LEN: usize = 3 * 4 * JOINT_COUNT;
/// Most rows a plan may hold: 60,000 ticks, 10 minutes at 100 Hz (2.9 MB:
/// a plan is streamed from the host or the library region, never copied).
pub const MAX_PLAN_ROWS: u32 = 60_000;
/// The kit's full-scale count: 16 conversions of a 12-bit ADC summed
/// (0 … 16 × 4095) — the board oversamples each kit channel 16 times a
/// tick.
pub const KIT_FULL_SCALE: u16 = 16 * 4095;

/// Ticks a session holds the crane at rest at the plan's start, valves
/// neutral, before it tracks: 200, 2 s at 100 Hz, the time a run is armed
/// at rest before start (the replays' armed time), over which the
/// controller takes its rest average of the static pressures. The builder
/// takes the same average of these ticks as the nominal ΔP's start: from
/// the first tracking tick alone (one reading, 28 kPa of noise on a ΔP)
/// every library motion's q2 deviation limit rose by 6–30% (circle 0.032
/// → 0.042 rad), pile-to-bunk's beyond the firmware's 0.06.
pub const REST_TICKS: u16 = 200;

/// The phase codes of a commissioning session's record, as the board
/// streams it (`crane_firmware::commissioning::Phase::code`) and as a
/// golden vector's output record and the host's stream decoder read it.
pub mod phase {
    /// Waiting for the operator's start (or for the key-on zeroing to end).
    pub const WAITING: u8 = 0;
    /// Tracking the plan.
    pub const TRACKING: u8 = 1;
    /// Every row tracked.
    pub const FINISHED: u8 = 2;
    /// Stopped by a commissioning safety rule, the operator or a failed read.
    pub const STOPPED: u8 = 3;
    /// Key-on zeroing at power-up.
    pub const ZEROING: u8 = 4;
    /// At rest at the plan's start before tracking (`REST_TICKS`).
    pub const RESTING: u8 = 5;
}

/// Fractional bits of a velocity (rad/s or m/s) in the plan: Q15.16.
pub const VELOCITY_FRAC_BITS: u32 = 16;
/// Fractional bits of a gain (1/s, 1/s²), of the integral limit (rad·s or
/// m·s) and of the following-error limit: Q15.16.
pub const GAIN_FRAC_BITS: u32 = 16;
/// Fractional bits of a moment arm (m of cylinder per rad or m of joint)
/// and of an opening per cylinder speed (1 per m/s): Q7.24.
pub const ARM_FRAC_BITS: u32 = 24;
/// Fractional bits of a kit channel's position per count: Q0.32 of a rad
/// or m (at most 0.5 per count).
pub const PER_COUNT_FRAC_BITS: u32 = 32;
/// Fractional bits of the damping's low-pass coefficient α per tick and
/// of a joint's damping gain D (valve full scale per MPa): Q0.16, so both
/// are a u16 below 1.
pub const DAMPING_FRAC_BITS: u32 = 16;
/// Pascal per MPa, the unit of the damping gain's denominator.
const PA_PER_MPA: i64 = 1_000_000;

/// Bounds a plan's values must keep, so that no product in the tick can
/// overflow and no plan can ask the crane for more than a commissioning
/// run needs (the firmware may tighten them).
pub mod bounds {
    /// Largest planned velocity magnitude [rad/s, m/s]: 4, twice the
    /// fastest joint limit of the cranes served (slew 1 rad/s).
    pub const VELOCITY: i32 = 4 << super::VELOCITY_FRAC_BITS;
    /// Largest position gain [1/s]: 50, ten times the bake's 5 1/s.
    pub const POSITION_GAIN: i32 = 50 << super::GAIN_FRAC_BITS;
    /// Largest integral gain [1/s²]: 100, about seventeen times the bake's
    /// 6 1/s².
    pub const INTEGRAL_GAIN: i32 = 100 << super::GAIN_FRAC_BITS;
    /// Largest integral limit [rad·s, m·s]: 2.
    pub const INTEGRAL_LIMIT: i32 = 2 << super::GAIN_FRAC_BITS;
    /// Largest following-error limit [rad, m]: 0.5.
    pub const FOLLOWING_ERROR: i32 = 1 << (super::GAIN_FRAC_BITS - 1);
    /// Largest moment-arm magnitude [m per rad or m]: 4 (the cranes' arms
    /// are 0.05–0.5 m/rad; a telescope's is 1).
    pub const ARM: i32 = 4 << super::ARM_FRAC_BITS;
    /// Largest opening per cylinder speed [1 per m/s]: 100 (a full opening
    /// at 10 mm/s).
    pub const PER_SPEED: i32 = 100 << super::ARM_FRAC_BITS;
    /// Largest valve overlap: half the spool stroke, as a raw command.
    pub const OVERLAP: i16 = crate::fixed::ValveCommand::FULL_SCALE / 2;
}

/// Why a commissioning plan is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlanError {
    /// Fewer bytes than the header and its row count need, or more.
    Length {
        /// Bytes the header's row count needs.
        expected: usize,
        /// Bytes given.
        actual: usize,
    },
    /// The first four bytes are not `CRCP`.
    BadMagic,
    /// A version this crate does not read.
    UnsupportedVersion {
        /// The version found.
        found: u16,
    },
    /// The stored CRC-32 does not match the content.
    CrcMismatch,
    /// The period is not 1 … 1,000,000 µs.
    Period,
    /// Fewer than 2 rows or more than [`MAX_PLAN_ROWS`].
    RowCount {
        /// The count found.
        found: u32,
    },
    /// A reserved field is not zero.
    Reserved,
    /// A value outside its bound ([`bounds`]), named by its field.
    OutOfBounds {
        /// Which field.
        field: &'static str,
        /// The joint or kit channel (0 for a header value).
        joint: u8,
    },
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PlanError::Length { expected, actual } => {
                write!(
                    f,
                    "commissioning plan of {actual} bytes, its header needs {expected}"
                )
            }
            PlanError::BadMagic => write!(f, "not a commissioning plan (magic is not CRCP)"),
            PlanError::UnsupportedVersion { found } => {
                write!(
                    f,
                    "commissioning plan version {found}, this build reads {PLAN_VERSION}"
                )
            }
            PlanError::CrcMismatch => write!(f, "commissioning plan CRC-32 does not match"),
            PlanError::Period => write!(f, "commissioning plan period not in 1 ... 1000000 us"),
            PlanError::RowCount { found } => {
                write!(
                    f,
                    "commissioning plan of {found} rows, not 2 ... {MAX_PLAN_ROWS}"
                )
            }
            PlanError::Reserved => write!(f, "commissioning plan reserved field not zero"),
            PlanError::OutOfBounds { field, joint } => {
                write!(
                    f,
                    "commissioning plan {field} of joint {joint} out of bounds"
                )
            }
        }
    }
}

impl core::error::Error for PlanError {}

/// One kit channel: position = origin + counts × per_count, plausible
/// while counts lie within [min, max] (a broken wire reads 0, a short
/// full scale: the range excludes both).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct KitChannel {
    /// Lowest plausible count.
    pub min_counts: u16,
    /// Highest plausible count.
    pub max_counts: u16,
    /// The position 0 counts would read, Q15.16 [rad, m].
    pub origin: i32,
    /// Position per count, Q0.32 of a rad or m, signed (a sensor mounted
    /// the other way round counts down).
    pub per_count: i32,
}

impl KitChannel {
    /// The position `counts` read, if plausible.
    pub fn position(&self, counts: u16) -> Option<JointPos> {
        if counts < self.min_counts || counts > self.max_counts {
            return None;
        }
        let q = i64::from(self.origin).saturating_add(round_shift(
            i64::from(counts).saturating_mul(i64::from(self.per_count)),
            PER_COUNT_FRAC_BITS - JointPos::FRAC_BITS,
        ));
        i32::try_from(q).ok().map(JointPos::from_raw)
    }
}

/// The nominal valve inverse of one joint, its pressure-feedback damping
/// and its following-error limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct JointTracking {
    /// The spool overlap the inverse jumps over, as a raw command (≥ 0).
    pub overlap: i16,
    /// Damping gain D, Q0.16 [valve full scale per MPa of high-passed
    /// ΔP]: 0 leaves the joint undamped (and its pressures unread).
    pub damping: u16,
    /// Opening per cylinder speed extending and retracting, Q7.24 [1 per
    /// m/s]: the side's meter-in area over its full-opening flow.
    pub per_speed: [i32; 2],
    /// Largest |planned − kit position| before the session stops, Q15.16
    /// [rad, m].
    pub following_error: i32,
}

/// One tick of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanRow {
    /// Planned positions.
    pub q: [JointPos; JOINT_COUNT],
    /// Planned velocities a valve lag ahead, Q15.16 [rad/s, m/s].
    pub v: [i32; JOINT_COUNT],
    /// Cylinder moment arms at the planned positions, Q7.24 [m per rad or
    /// m].
    pub arm: [i32; JOINT_COUNT],
}

/// A validated commissioning plan over its bytes (zero-copy).
#[derive(Debug, Clone, Copy)]
pub struct TrackingPlan<'a> {
    bytes: &'a [u8],
    rows: u32,
    period_us: u32,
    position_gain: i32,
    integral_gain: i32,
    integral_limit: i32,
    damping_low_pass: u16,
    joints: [JointTracking; JOINT_COUNT],
    kit: [KitChannel; JOINT_COUNT],
    fingerprint: [u8; FINGERPRINT_LEN],
}

/// The length of the plan at the start of `bytes` (header, rows, CRC), as
/// its header states it, if the header is there and states a row count the
/// format allows: where a signature trailer after it starts.
pub fn plan_len(bytes: &[u8]) -> Option<usize> {
    if bytes.get(..4) != Some(&PLAN_MAGIC[..]) {
        return None;
    }
    let rows = read_u32(bytes, at::ROWS).filter(|r| (2..=MAX_PLAN_ROWS).contains(r))?;
    usize::try_from(rows)
        .ok()?
        .checked_mul(PLAN_ROW_LEN)?
        .checked_add(PLAN_HEADER_LEN + 4)
}

/// Where the library image of a commissioning-play region starts
/// (`core/FORMAT.md`, "Commissioning region"): the first 4-byte boundary
/// after the signed plan at the region's start (the plan's
/// [`plan_len`], then its signature trailer), if the region starts with a
/// plan. A region holding the plan alone is a tracking commissioning; with
/// a library image there, the board plays the image's table open loop.
pub fn play_image_offset(region: &[u8]) -> Option<usize> {
    let signed = plan_len(region)?.checked_add(crate::signature::TRAILER_LEN)?;
    signed.checked_add(3).map(|n| n & !3)
}

/// Offsets of the header's fields.
mod at {
    pub const VERSION: usize = 4;
    pub const RESERVED: usize = 6;
    pub const PERIOD: usize = 8;
    pub const ROWS: usize = 12;
    pub const FINGERPRINT: usize = 16;
    pub const POSITION_GAIN: usize = 32;
    pub const INTEGRAL_GAIN: usize = 36;
    pub const INTEGRAL_LIMIT: usize = 40;
    pub const DAMPING_LOW_PASS: usize = 44;
    /// Reserved, 46 … 64.
    pub const RESERVED_2: usize = 46;
    pub const JOINTS: usize = 64;
    pub const JOINT_LEN: usize = 16;
    pub const KIT: usize = 128;
    pub const KIT_LEN: usize = 12;
}

impl<'a> TrackingPlan<'a> {
    /// Validates `bytes` as a commissioning plan: magic, version, length,
    /// CRC, reserved fields zero, every value within [`bounds`].
    pub fn parse(bytes: &'a [u8]) -> Result<TrackingPlan<'a>, PlanError> {
        let short = PlanError::Length {
            expected: PLAN_HEADER_LEN.saturating_add(4),
            actual: bytes.len(),
        };
        let rows = check_frame(bytes)?;
        let i32_at = |a| read_i32(bytes, a).ok_or(short);
        let period_us = read_u32(bytes, at::PERIOD).ok_or(short)?;
        if !(1..=1_000_000).contains(&period_us) {
            return Err(PlanError::Period);
        }
        let position_gain = within(
            "position gain",
            0,
            i32_at(at::POSITION_GAIN)?,
            0,
            bounds::POSITION_GAIN,
        )?;
        let integral_gain = within(
            "integral gain",
            0,
            i32_at(at::INTEGRAL_GAIN)?,
            0,
            bounds::INTEGRAL_GAIN,
        )?;
        let integral_limit = within(
            "integral limit",
            0,
            i32_at(at::INTEGRAL_LIMIT)?,
            0,
            bounds::INTEGRAL_LIMIT,
        )?;
        let damping_low_pass = read_u16(bytes, at::DAMPING_LOW_PASS).ok_or(short)?;
        let mut joints = [JointTracking {
            overlap: 0,
            damping: 0,
            per_speed: [0; 2],
            following_error: 0,
        }; JOINT_COUNT];
        let mut kit = [KitChannel {
            origin: 0,
            min_counts: 0,
            max_counts: 0,
            per_count: 0,
        }; JOINT_COUNT];
        for (j, (joint, channel)) in joints.iter_mut().zip(kit.iter_mut()).enumerate() {
            *joint = parse_joint(bytes, j)?;
            *channel = parse_kit_channel(bytes, j)?;
        }
        let fingerprint: [u8; FINGERPRINT_LEN] = bytes
            .get(at::FINGERPRINT..at::FINGERPRINT + FINGERPRINT_LEN)
            .and_then(|f| f.try_into().ok())
            .ok_or(short)?;
        let plan = TrackingPlan {
            bytes,
            rows,
            period_us,
            position_gain,
            integral_gain,
            integral_limit,
            damping_low_pass,
            joints,
            kit,
            fingerprint,
        };
        plan.check_rows()?;
        Ok(plan)
    }

    /// Every row's planned position, velocity and moment arm within
    /// [`bounds`].
    fn check_rows(&self) -> Result<(), PlanError> {
        let short = PlanError::Length {
            expected: PLAN_HEADER_LEN.saturating_add(4),
            actual: self.bytes.len(),
        };
        for r in 0..self.rows {
            let row = self.row(r).ok_or(short)?;
            for j in 0..JOINT_COUNT {
                let n = u8::try_from(j).unwrap_or(0);
                let (q, v, arm) = (
                    row.q.get(j).map_or(0, |q| q.raw()),
                    row.v.get(j).copied().unwrap_or(0),
                    row.arm.get(j).copied().unwrap_or(0),
                );
                within(
                    "planned position",
                    n,
                    q,
                    -JointPos::TABLE_LIMIT,
                    JointPos::TABLE_LIMIT,
                )?;
                within(
                    "planned velocity",
                    n,
                    v,
                    -bounds::VELOCITY,
                    bounds::VELOCITY,
                )?;
                within("moment arm", n, arm, -bounds::ARM, bounds::ARM)?;
            }
        }
        Ok(())
    }

    /// Ticks in the plan.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// The tick period \[µs\].
    pub fn period_us(&self) -> u32 {
        self.period_us
    }

    /// The fingerprint of the plan it was made from.
    pub fn fingerprint(&self) -> [u8; FINGERPRINT_LEN] {
        self.fingerprint
    }

    /// The position gain, Q15.16 [1/s].
    pub fn position_gain(&self) -> i32 {
        self.position_gain
    }

    /// The integral gain, Q15.16 [1/s²].
    pub fn integral_gain(&self) -> i32 {
        self.integral_gain
    }

    /// The damping's low-pass coefficient per tick α, Q0.16.
    pub fn damping_low_pass(&self) -> u16 {
        self.damping_low_pass
    }

    /// The kit's channels, one per joint.
    pub fn kit(&self) -> &[KitChannel; JOINT_COUNT] {
        &self.kit
    }

    /// Each joint's valve inverse, damping and following-error limit.
    pub fn joints(&self) -> &[JointTracking; JOINT_COUNT] {
        &self.joints
    }

    /// Row `r`, if the plan has it.
    pub fn row(&self, r: u32) -> Option<PlanRow> {
        let base = usize::try_from(r)
            .ok()?
            .checked_mul(PLAN_ROW_LEN)?
            .checked_add(PLAN_HEADER_LEN)?;
        let bytes = self.bytes.get(base..base.checked_add(PLAN_ROW_LEN)?)?;
        let mut words = bytes
            .chunks_exact(4)
            .map(|w| w.try_into().map(i32::from_le_bytes).unwrap_or(0));
        let mut row = PlanRow {
            q: [JointPos::from_raw(0); JOINT_COUNT],
            v: [0; JOINT_COUNT],
            arm: [0; JOINT_COUNT],
        };
        for q in &mut row.q {
            *q = JointPos::from_raw(words.next()?);
        }
        for w in row.v.iter_mut().chain(row.arm.iter_mut()) {
            *w = words.next()?;
        }
        Some(row)
    }
}

/// `v` if within `lo ..= hi`, or field `field` of joint `joint` out of
/// bounds.
fn within(field: &'static str, joint: u8, v: i32, lo: i32, hi: i32) -> Result<i32, PlanError> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(PlanError::OutOfBounds { field, joint })
    }
}

/// A plan's frame: length, magic, version, row count, length for the
/// rows, CRC and reserved fields; the row count.
fn check_frame(bytes: &[u8]) -> Result<u32, PlanError> {
    let short = PlanError::Length {
        expected: PLAN_HEADER_LEN.saturating_add(4),
        actual: bytes.len(),
    };
    if bytes.len() < PLAN_HEADER_LEN.saturating_add(4) {
        return Err(short);
    }
    if bytes.get(..4) != Some(&PLAN_MAGIC[..]) {
        return Err(PlanError::BadMagic);
    }
    let version = read_u16(bytes, at::VERSION).ok_or(short)?;
    if version != PLAN_VERSION {
        return Err(PlanError::UnsupportedVersion { found: version });
    }
    let rows = read_u32(bytes, at::ROWS).ok_or(short)?;
    if !(2..=MAX_PLAN_ROWS).contains(&rows) {
        return Err(PlanError::RowCount { found: rows });
    }
    let expected = usize::try_from(rows)
        .unwrap_or(usize::MAX)
        .saturating_mul(PLAN_ROW_LEN)
        .saturating_add(PLAN_HEADER_LEN + 4);
    if bytes.len() != expected {
        return Err(PlanError::Length {
            expected,
            actual: bytes.len(),
        });
    }
    let crc_at = expected.saturating_sub(4);
    let stored = read_u32(bytes, crc_at).ok_or(short)?;
    if CRC32.checksum(bytes.get(..crc_at).unwrap_or(&[])) != stored {
        return Err(PlanError::CrcMismatch);
    }
    let reserved_zero = read_u16(bytes, at::RESERVED) == Some(0)
        && bytes
            .get(at::RESERVED_2..at::JOINTS)
            .is_some_and(|r| r.iter().all(|b| *b == 0));
    if !reserved_zero {
        return Err(PlanError::Reserved);
    }
    Ok(rows)
}

/// Joint `j`'s tracking fields (valve overlap, damping gain, opening per
/// speed each way, following-error limit), each within [`bounds`].
fn parse_joint(bytes: &[u8], j: usize) -> Result<JointTracking, PlanError> {
    let short = PlanError::Length {
        expected: PLAN_HEADER_LEN.saturating_add(4),
        actual: bytes.len(),
    };
    let n = u8::try_from(j).unwrap_or(0);
    let i32_at = |a| read_i32(bytes, a).ok_or(short);
    let base = at::JOINTS.saturating_add(j.saturating_mul(at::JOINT_LEN));
    let overlap = read_i16(bytes, base).ok_or(short)?;
    if !(0..=bounds::OVERLAP).contains(&overlap) {
        return Err(PlanError::OutOfBounds {
            field: "overlap",
            joint: n,
        });
    }
    let damping = read_u16(bytes, base.saturating_add(2)).ok_or(short)?;
    let speed = |k: usize| i32_at(base.saturating_add(4).saturating_add(k.saturating_mul(4)));
    Ok(JointTracking {
        overlap,
        damping,
        per_speed: [
            within("opening per speed", n, speed(0)?, 0, bounds::PER_SPEED)?,
            within("opening per speed", n, speed(1)?, 0, bounds::PER_SPEED)?,
        ],
        following_error: within(
            "following-error limit",
            n,
            i32_at(base.saturating_add(12))?,
            1,
            bounds::FOLLOWING_ERROR,
        )?,
    })
}

/// Kit channel `j`: its plausible counts and its count-to-position map,
/// whose whole span must lie within a table's position range.
fn parse_kit_channel(bytes: &[u8], j: usize) -> Result<KitChannel, PlanError> {
    let short = PlanError::Length {
        expected: PLAN_HEADER_LEN.saturating_add(4),
        actual: bytes.len(),
    };
    let base = at::KIT.saturating_add(j.saturating_mul(at::KIT_LEN));
    let u16_at = |a: usize| read_u16(bytes, base.saturating_add(a)).ok_or(short);
    let i32_at = |a: usize| read_i32(bytes, base.saturating_add(a)).ok_or(short);
    let channel = KitChannel {
        min_counts: u16_at(0)?,
        max_counts: u16_at(2)?,
        origin: i32_at(4)?,
        per_count: i32_at(8)?,
    };
    let reach = i64::from(channel.origin).saturating_add(
        i64::from(KIT_FULL_SCALE).saturating_mul(i64::from(channel.per_count)) >> 16,
    );
    let limit = i64::from(JointPos::TABLE_LIMIT);
    if channel.min_counts > channel.max_counts
        || channel.max_counts > KIT_FULL_SCALE
        || channel.per_count == 0
        || !(limit.saturating_neg()..=limit).contains(&i64::from(channel.origin))
        || !(limit.saturating_neg()..=limit).contains(&reach)
    {
        return Err(PlanError::OutOfBounds {
            field: "kit channel",
            joint: u8::try_from(j).unwrap_or(0),
        });
    }
    Ok(channel)
}

/// Why the tracker stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TrackingFault {
    /// A kit channel read outside its plausible range (a broken or shorted
    /// wire, a sensor off its mount's travel).
    KitSensorOutOfRange {
        /// The channel (joint).
        channel: u8,
        /// Its counts.
        counts: u16,
    },
    /// A pressure channel of a damped joint read outside the transducer's
    /// valid range (`SensorCalibration::REFERENCE`: an open or shorted
    /// wire): its damping term would be made of it.
    PressureSensorOutOfRange {
        /// The pressure channel (2·joint for chamber A, 2·joint + 1 for B).
        channel: u8,
        /// Its counts.
        counts: u16,
    },
    /// A joint further from the plan than its following-error limit.
    FollowingError {
        /// The joint.
        joint: u8,
        /// Planned − kit position, Q15.16 [rad, m].
        error: i32,
    },
    /// The plan has no row at this tick: the session is over.
    Finished,
}

/// The tracking controller's state: each joint's error integral, its
/// ΔP's low-pass and whether its last command was at full scale.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tracker {
    /// Σ error × period, Q15.16 × µs.
    integral: [i64; JOINT_COUNT],
    /// The low-pass L of each joint's ΔP, Q16 Pa (set to the first
    /// tick's ΔP, so the damping starts at zero).
    low_pass: [i64; JOINT_COUNT],
    /// Where each joint's last command held its valve: +1 at +full scale,
    /// −1 at −full scale, 0 within (the anti-windup's state).
    saturated: [i8; JOINT_COUNT],
    /// The next row to play.
    tick: u32,
}

impl Tracker {
    /// A tracker at the plan's first row, integrals zero.
    pub fn new() -> Tracker {
        Tracker::default()
    }

    /// The next row to play.
    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// The kit positions `counts` read, every channel checked.
    pub fn kit_positions(
        plan: &TrackingPlan<'_>,
        counts: &[u16; JOINT_COUNT],
    ) -> Result<[JointPos; JOINT_COUNT], TrackingFault> {
        let mut q = [JointPos::from_raw(0); JOINT_COUNT];
        for (j, (channel, c)) in plan.kit.iter().zip(counts).enumerate() {
            let fault = TrackingFault::KitSensorOutOfRange {
                channel: u8::try_from(j).unwrap_or(0),
                counts: *c,
            };
            *q.get_mut(j).ok_or(fault)? = channel.position(*c).ok_or(fault)?;
        }
        Ok(q)
    }

    /// Each damped joint's ΔP from `pressures` (0 for an undamped one),
    /// both its channels checked against the reference transducer's valid
    /// range.
    fn damped_pressures(
        plan: &TrackingPlan<'_>,
        pressures: &SensorReadings,
    ) -> Result<[i64; JOINT_COUNT], TrackingFault> {
        let calibration = SensorCalibration::REFERENCE;
        // the paper's ΔP: its high-frequency part is what the damping
        // acts on, and the chambers' level does not move it
        let dp = calibration.differential_pressures(pressures, &crate::sensor::PLAIN_DP);
        let mut out = [0i64; JOINT_COUNT];
        let channels = pressures.counts.chunks_exact(2).zip((0u8..).step_by(2));
        for (((out, joint), dp), (pair, first)) in
            out.iter_mut().zip(&plan.joints).zip(dp).zip(channels)
        {
            if joint.damping == 0 {
                continue;
            }
            for (c, ch) in pair.iter().zip(first..) {
                if *c < calibration.valid_min_counts || *c > calibration.valid_max_counts {
                    return Err(TrackingFault::PressureSensorOutOfRange {
                        channel: ch,
                        counts: *c,
                    });
                }
            }
            *out = i64::from(dp.raw());
        }
        Ok(out)
    }

    /// The damping term of joint `j` (raw command) for its ΔP `dp` [Pa],
    /// the low-pass advanced by one tick (set to `dp` on the first).
    fn damping(&mut self, plan: &TrackingPlan<'_>, j: usize, dp: i64) -> i64 {
        let gain = plan.joints.get(j).map_or(0, |joint| joint.damping);
        let Some(low_pass) = self.low_pass.get_mut(j) else {
            return 0;
        };
        if gain == 0 {
            return 0;
        }
        let x = dp.saturating_mul(1 << DAMPING_FRAC_BITS);
        *low_pass = if self.tick == 0 {
            x
        } else {
            low_pass.saturating_add(round_shift(
                x.saturating_sub(*low_pass)
                    .saturating_mul(i64::from(plan.damping_low_pass)),
                DAMPING_FRAC_BITS,
            ))
        };
        let high_pass = dp.saturating_sub(round_shift(*low_pass, DAMPING_FRAC_BITS));
        // Pa × (full scale/MPa, Q16) × raw full scale / (2¹⁶ · 10⁶ Pa/MPa)
        const DENOMINATOR: i64 = PA_PER_MPA << DAMPING_FRAC_BITS;
        const HALF: i64 = DENOMINATOR >> 1;
        let product = high_pass
            .saturating_mul(i64::from(gain))
            .saturating_mul(i64::from(ValveCommand::FULL_SCALE));
        // rounded to nearest, halves away from zero
        let half = if product < 0 {
            HALF.saturating_neg()
        } else {
            HALF
        };
        product
            .saturating_add(half)
            .checked_div(DENOMINATOR)
            .unwrap_or(0)
    }

    /// One tick: the valve commands that track the plan's next row from
    /// the kit's `counts` and the chamber `pressures` (read only for a
    /// damped joint), or why the session stops (every valve to neutral:
    /// the caller's job, whatever the fault).
    pub fn step(
        &mut self,
        plan: &TrackingPlan<'_>,
        counts: &[u16; JOINT_COUNT],
        pressures: &SensorReadings,
    ) -> Result<[ValveCommand; JOINT_COUNT], TrackingFault> {
        let row = plan.row(self.tick).ok_or(TrackingFault::Finished)?;
        let q = Tracker::kit_positions(plan, counts)?;
        let dp = Tracker::damped_pressures(plan, pressures)?;
        let limit = i64::from(plan.integral_limit).saturating_mul(1_000_000);
        let mut out = [ValveCommand::NEUTRAL; JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            let joint = plan.joints.get(j).copied().ok_or(TrackingFault::Finished)?;
            let (q_ref, q_kit) = (
                row.q.get(j).map_or(0, |p| p.raw()),
                q.get(j).map_or(0, |p| p.raw()),
            );
            let e = i64::from(q_ref).saturating_sub(i64::from(q_kit));
            if e.unsigned_abs() > u64::from(joint.following_error.unsigned_abs()) {
                return Err(TrackingFault::FollowingError {
                    joint: u8::try_from(j).unwrap_or(0),
                    error: i32::try_from(e).unwrap_or(i32::MAX),
                });
            }
            let arm = i64::from(row.arm.get(j).copied().unwrap_or(0));
            // anti-windup: while the last command held the valve at full
            // scale, an error that would push it further is not integrated
            let pushes = e.signum().saturating_mul(arm.signum());
            let held = i64::from(self.saturated.get(j).copied().unwrap_or(0));
            let integral = self.integral.get_mut(j).ok_or(TrackingFault::Finished)?;
            if held == 0 || held != pushes {
                *integral = integral
                    .saturating_add(e.saturating_mul(i64::from(plan.period_us)))
                    .max(limit.saturating_neg())
                    .min(limit);
            }
            let v = i64::from(row.v.get(j).copied().unwrap_or(0))
                .saturating_add(round_shift(
                    e.saturating_mul(i64::from(plan.position_gain)),
                    GAIN_FRAC_BITS,
                ))
                .saturating_add(round_shift(
                    integral
                        .saturating_mul(i64::from(plan.integral_gain))
                        .checked_div(1_000_000)
                        .unwrap_or(0),
                    GAIN_FRAC_BITS,
                ));
            // Q7.24 × Q15.16 → Q24 m/s
            let w = round_shift(arm.saturating_mul(v), VELOCITY_FRAC_BITS);
            let damping = self.damping(plan, j, dp.get(j).copied().unwrap_or(0));
            let u = damped(inverse(&joint, w), damping);
            *self.saturated.get_mut(j).ok_or(TrackingFault::Finished)? = match u.raw() {
                ValveCommand::FULL_SCALE => 1,
                raw if raw == ValveCommand::FULL_SCALE.saturating_neg() => -1,
                _ => 0,
            };
            *out.get_mut(j).ok_or(TrackingFault::Finished)? = u;
        }
        self.tick = self.tick.saturating_add(1);
        Ok(out)
    }
}

/// The nominal valve inverse: the command whose meter-in opening moves the
/// cylinder at `w` (Q24 m/s, the sign saying which side). The opening is
/// kept in Q24 (a product saturating far beyond full opening still
/// clamps to 1).
fn inverse(joint: &JointTracking, w: i64) -> ValveCommand {
    if w == 0 {
        return ValveCommand::NEUTRAL;
    }
    let [extending, retracting] = joint.per_speed;
    let per_speed = if w > 0 { extending } else { retracting };
    let one = 1i64 << ARM_FRAC_BITS;
    let opening = round_shift(
        w.saturating_abs().saturating_mul(i64::from(per_speed)),
        ARM_FRAC_BITS,
    )
    .min(one);
    let overlap = i64::from(joint.overlap);
    let full = i64::from(ValveCommand::FULL_SCALE);
    let u = overlap.saturating_add(round_shift(
        opening.saturating_mul(full.saturating_sub(overlap)),
        ARM_FRAC_BITS,
    ));
    let u = i16::try_from(u.min(full)).unwrap_or(ValveCommand::FULL_SCALE);
    ValveCommand::from_raw(if w > 0 { u } else { u.saturating_neg() })
}

/// `command` less the raw `damping`, clamped to the valve's full scale.
fn damped(command: ValveCommand, damping: i64) -> ValveCommand {
    if damping == 0 {
        return command;
    }
    let full = i64::from(ValveCommand::FULL_SCALE);
    let u = i64::from(command.raw())
        .saturating_sub(damping)
        .clamp(full.saturating_neg(), full);
    ValveCommand::from_raw(i16::try_from(u).unwrap_or(0))
}

/// `x / 2^bits` rounded to nearest, halves up (toward +∞).
fn round_shift(x: i64, bits: u32) -> i64 {
    let half = 1i64.checked_shl(bits.saturating_sub(1)).unwrap_or(0);
    x.saturating_add(half).checked_shr(bits).unwrap_or(0)
}

/// The commissioning plan's encoder (the host's side).
#[cfg(feature = "alloc")]
pub mod encode {
    extern crate alloc;
    use super::*;
    use alloc::vec::Vec;

    /// What a commissioning plan is made of, in its fixed-point units.
    #[derive(Debug, Clone, PartialEq)]
    pub struct PlanSpec {
        /// Tick period \[µs\].
        pub period_us: u32,
        /// The fingerprint of the plan it is made from.
        pub fingerprint: [u8; FINGERPRINT_LEN],
        /// Position gain, Q15.16 [1/s].
        pub position_gain: i32,
        /// Integral gain, Q15.16 [1/s²].
        pub integral_gain: i32,
        /// Integral limit, Q15.16 [rad·s, m·s].
        pub integral_limit: i32,
        /// The damping's low-pass coefficient per tick α, Q0.16.
        pub damping_low_pass: u16,
        /// Each joint's valve inverse, damping and following-error limit.
        pub joints: [JointTracking; JOINT_COUNT],
        /// The kit's channels.
        pub kit: [KitChannel; JOINT_COUNT],
        /// One row per tick.
        pub rows: Vec<PlanRow>,
    }

    /// A commissioning-play region: the signed plan `signed_plan`, zero
    /// padding to [`play_image_offset`], then the library `image` of the
    /// tables to play.
    pub fn play_region(signed_plan: &[u8], image: &[u8]) -> Vec<u8> {
        let mut region = signed_plan.to_vec();
        let at = play_image_offset(signed_plan).unwrap_or(signed_plan.len());
        region.resize(at.max(signed_plan.len()), 0);
        region.extend_from_slice(image);
        region
    }

    /// The plan's bytes, checked by [`TrackingPlan::parse`] before they
    /// are returned.
    pub fn encode(spec: &PlanSpec) -> Result<Vec<u8>, PlanError> {
        let mut b = Vec::with_capacity(
            spec.rows
                .len()
                .saturating_mul(PLAN_ROW_LEN)
                .saturating_add(PLAN_HEADER_LEN + 4),
        );
        b.extend_from_slice(&PLAN_MAGIC);
        b.extend_from_slice(&PLAN_VERSION.to_le_bytes());
        b.extend_from_slice(&0u16.to_le_bytes());
        b.extend_from_slice(&spec.period_us.to_le_bytes());
        let rows = u32::try_from(spec.rows.len()).unwrap_or(u32::MAX);
        b.extend_from_slice(&rows.to_le_bytes());
        b.extend_from_slice(&spec.fingerprint);
        for g in [spec.position_gain, spec.integral_gain, spec.integral_limit] {
            b.extend_from_slice(&g.to_le_bytes());
        }
        b.extend_from_slice(&spec.damping_low_pass.to_le_bytes());
        b.resize(at::JOINTS, 0);
        for j in &spec.joints {
            b.extend_from_slice(&j.overlap.to_le_bytes());
            b.extend_from_slice(&j.damping.to_le_bytes());
            for s in j.per_speed {
                b.extend_from_slice(&s.to_le_bytes());
            }
            b.extend_from_slice(&j.following_error.to_le_bytes());
        }
        for k in &spec.kit {
            b.extend_from_slice(&k.min_counts.to_le_bytes());
            b.extend_from_slice(&k.max_counts.to_le_bytes());
            b.extend_from_slice(&k.origin.to_le_bytes());
            b.extend_from_slice(&k.per_count.to_le_bytes());
        }
        for r in &spec.rows {
            for w in r.q.iter().map(|q| q.raw()).chain(r.v).chain(r.arm) {
                b.extend_from_slice(&w.to_le_bytes());
            }
        }
        let crc = CRC32.checksum(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        TrackingPlan::parse(&b)?;
        Ok(b)
    }
}
