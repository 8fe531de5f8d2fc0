//! The motion table, format version 13 (byte layout in `core/FORMAT.md`):
//! a validating, zero-copy reader over `&[u8]`. Version 1 to 12 tables are
//! refused with [`TableError::UnsupportedVersion`] (version 1 has no
//! pressure filter, no nominal ΔP and no provenance; version 2 stores every
//! pressure-map window at full size; version 3 has no control mode;
//! version 4 has one load point and no load estimate; version 5 has no oil
//! points; version 6's oil offsets are measured at one load; version 7 has
//! no telescope reference switch; version 8 no telescope oil drift;
//! version 9 no pressure residual; version 10 one residual limit for
//! every condition; version 11 no booms' oil drift; version 12 the
//! paper's ΔP, not the force-equivalent one): re-bake them.
//!
//! [`MotionTable::parse`] checks the structure (magic, version, lengths),
//! the CRC-32 and every value's documented range before it returns, so the
//! accessors afterwards only read data that is known to be in bounds; they
//! still use checked access and return neutral values rather than panic.

use core::fmt;

use crc::{Crc, CRC_32_ISO_HDLC};
use heapless::Vec;

use crate::fixed::{Celsius, JointPos, Kilograms, Pascal, ValveCommand};
use crate::load::{blended, Blend, LoadModel, MAX_LOAD_POINTS};
use crate::oil::{OilModel, MAX_OIL_POINTS, OIL_DRIFT_JOINTS};
use crate::positioning::PositioningParams;
use crate::sensor::{OilSensorCalibration, SensorCalibration, PRESSURE_CHANNELS};
use crate::JOINT_COUNT;

/// First four bytes of every table.
pub const MAGIC: [u8; 4] = *b"CRMT";
/// The format version this crate reads and writes.
pub const FORMAT_VERSION: u16 = 14;
/// Size of the fixed header \[bytes\].
pub const HEADER_LEN: usize = 420;
/// Bytes of the provenance fingerprint in the header.
pub const FINGERPRINT_LEN: usize = 16;
/// Most pressure-map windows a table may hold (rest window included).
pub const MAX_WINDOWS: usize = 1024;
/// Largest |ΔP − ΔP_nominal| a window's domain may span \[Pa\] (2²⁶ Pa ≈ 67 MPa,
/// three times the relief setting; keeps the map's products below 2⁵⁷).
pub const MAX_DOMAIN_PA: i32 = 1 << 26;
/// Joints with pressure information, when every joint is observable.
pub const ALL_JOINTS: u8 = (1 << JOINT_COUNT) - 1;
/// Bytes of the motion name field.
pub const NAME_LEN: usize = 32;
/// Most estimator segments a table may hold.
pub const MAX_SEGMENTS: usize = 16;
/// Highest Bezier order of an estimator polynomial.
pub const MAX_ORDER: usize = 8;
/// Size of a segment's fixed part \[bytes\].
pub const SEGMENT_HEADER_LEN: usize = 20;
/// Size of the trailing CRC \[bytes\].
pub const CRC_LEN: usize = 4;
/// Controller/table periods accepted \[µs\].
pub const PERIOD_RANGE_US: (u32, u32) = (100, 1_000_000);
/// Most samples a table may hold (about 28 h at 100 Hz).
pub const MAX_SAMPLES: u32 = 10_000_000;

/// The CRC of the format: CRC-32/ISO-HDLC (the zlib/PNG CRC-32), one
/// table lookup per byte (the crate's slice-by-16 variant was no faster on
/// the Cortex-M4 under QEMU and leaves a bounds check, a panic path, in
/// the build).
pub(crate) const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Header field offsets [bytes from the table's start]: each constant is
/// the FORMAT.md header row of the field it names, for the encoder, the
/// parser and hosts that read or patch a table (tests, mutation studies)
/// without copying numbers.
#[allow(missing_docs)] // one per FORMAT.md header row, named after its field
pub mod offset {
    pub const VERSION: usize = 4;
    pub const HEADER_LEN: usize = 6;
    pub const NAME: usize = 8;
    pub const TABLE_PERIOD: usize = 40;
    pub const SAMPLE_COUNT: usize = 44;
    pub const JOINT_COUNT: usize = 48;
    pub const VALVE_COUNT: usize = 49;
    pub const CHANNEL_COUNT: usize = 50;
    pub const ESTIMATOR_KIND: usize = 51;
    pub const VALVE_FULL_SCALE: usize = 52;
    pub const JOINT_FRAC_BITS: usize = 54;
    pub const OBSERVED_JOINTS: usize = 55;
    pub const PRESSURE_LSB: usize = 56;
    pub const NOMINAL_STRIDE: usize = 60;
    pub const DEVIATION_TICKS: usize = 62;
    pub const INITIAL: usize = 64;
    pub const START_TOLERANCE: usize = 80;
    pub const MAX_DEVIATION: usize = 96;
    pub const DP_MIN: usize = 112;
    pub const DP_MAX: usize = 128;
    pub const SENSOR_ZERO: usize = 144;
    pub const SENSOR_VALID_MIN: usize = 146;
    pub const SENSOR_VALID_MAX: usize = 148;
    pub const FILTER_ALPHA: usize = 150;
    pub const SENSOR_PA_PER_COUNT: usize = 152;
    pub const ESTIMATOR_COUNT: usize = 156;
    pub const WINDOW_SAMPLES: usize = 158;
    pub const FINGERPRINT: usize = 160;
    pub const FILTER2_ALPHA: usize = 176;
    pub const MAP_ACTUATORS: usize = 178;
    pub const CONTROL_MODE: usize = 179;
    pub const SLEW_REFERENCE_WINDOW: usize = 180;
    pub const TELESCOPE_REFERENCE_WINDOW: usize = 184;
    pub const BAND_MASS: usize = 188;
    pub const TRIM_GAIN: usize = 192;
    pub const TRIM_AUTHORITY: usize = 208;
    pub const TRIM_SATURATION_TICKS: usize = 216;
    pub const MAX_DEVIATION_GROWTH: usize = 218;
    pub const LOAD_POINT_COUNT: usize = 224;
    pub const OIL_ROW_STRIDE: usize = 225;
    pub const RESIDUAL_LIMIT: usize = 226;
    pub const LOAD_POINTS: usize = 228;
    pub const LOAD_RANGE_LOW: usize = 264;
    pub const LOAD_RANGE_HIGH: usize = 268;
    pub const REST_LOAD_BIAS: usize = 272;
    pub const REST_LOAD_GAIN: usize = 276;
    pub const OIL_POINT_COUNT: usize = 292;
    pub const OIL_LOAD_ANCHORS: usize = 293;
    pub const OIL_POINTS: usize = 294;
    pub const OIL_RANGE_LOW: usize = 304;
    pub const OIL_RANGE_HIGH: usize = 306;
    pub const OIL_SENSOR_ZERO: usize = 308;
    pub const OIL_SENSOR_VALID_MIN: usize = 310;
    pub const OIL_SENSOR_VALID_MAX: usize = 312;
    /// The pressure-residual limit's slopes: 2 × i8, per the tip mass and
    /// per the oil temperature over their spans (`residual::LimitPlane`).
    pub const RESIDUAL_LIMIT_SLOPES: usize = 314;
    pub const OIL_SENSOR_PER_COUNT: usize = 316;
    pub const AREA_RATIOS: usize = 320;
    pub const POSITIONING_PASSES: usize = 328;
    pub const POSITIONING_SETTLE_TICKS: usize = 330;
    pub const POSITIONING_MIN_MOVE_TICKS: usize = 332;
    pub const POSITIONING_TOLERANCE: usize = 336;
    pub const POSITIONING_TICKS_PER_RAD: usize = 344;
    pub const POSITIONING_COMMAND: usize = 352;
    pub const POSITIONING_EDGE: usize = 368;
    pub const POSITIONING_TIP_THRESHOLD: usize = 384;
    pub const POSITIONING_TIP_PER_RAD: usize = 388;
}

/// Field offsets inside an estimator segment (estimator kind 1).
pub(crate) mod segment_offset {
    pub const START: usize = 0;
    pub const END: usize = 4;
    pub const ACTUATOR: usize = 8;
    pub const ORDER: usize = 9;
    pub const RESERVED: usize = 10;
    pub const DP_LOW: usize = 12;
    pub const DP_HIGH: usize = 16;
}

/// Where the parts of a pressure-map window (estimator kind 2) lie: the
/// one description of the window layout that the parser, the estimator
/// and the encoder share (FORMAT.md, "Estimator kind 2"). A window stores
/// a row per observed joint (n_j of them, in joint order): its bias, its
/// gains on the map actuators (n_a columns, in actuator order) and its
/// prior weights on the observed joints' start deviations (n_j columns);
/// and the band of every actuator (all four: the supervisor's
/// expected-ΔP band covers actuators no gain uses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WindowLayout {
    joints: u8,
    actuators: u8,
    rows: u8,
    columns: u8,
    /// Joint of each row, then unused entries.
    row_joint: [u8; JOINT_COUNT],
    /// Actuator of each gain column, then unused entries.
    column_actuator: [u8; JOINT_COUNT],
    /// Offsets of the gains, band lows, band highs, prior weights, load
    /// gains, load biases and the window's length [bytes].
    gains_at: u16,
    domain_low_at: u16,
    domain_high_at: u16,
    prior_at: u16,
    load_gains_at: u16,
    load_bias_at: u16,
    len: u16,
}

impl Default for WindowLayout {
    /// No observed joint, no map actuator: the bands only.
    fn default() -> WindowLayout {
        WindowLayout::new(0, 0)
    }
}

impl WindowLayout {
    /// The layout of windows for observed joints `joints` (bit j) and map
    /// actuators `actuators` (bit a); bits above 3 are ignored (the parser
    /// refuses them). Computed once per table, so that the estimator's tick
    /// does no counting.
    pub fn new(joints: u8, actuators: u8) -> WindowLayout {
        let (joints, actuators) = (joints & ALL_JOINTS, actuators & ALL_JOINTS);
        // the set bits of `mask`, lowest first, and how many there are
        let list = |mask: u8| {
            let mut out = [0u8; JOINT_COUNT];
            let mut n = 0u8;
            for (i, slot) in (0u8..4)
                .filter(|i| mask & (1 << i) != 0)
                .zip(out.iter_mut())
            {
                *slot = i;
                n = n.saturating_add(1);
            }
            (out, n)
        };
        let ((row_joint, rows), (column_actuator, columns)) = (list(joints), list(actuators));
        // at most 4 rows and columns: every offset is below 256
        let (r, c) = (u16::from(rows), u16::from(columns));
        let bands = u16::try_from(4 * JOINT_COUNT).unwrap_or(16);
        let gains_at = r.saturating_mul(4);
        let domain_low_at = gains_at.saturating_add(r.saturating_mul(c).saturating_mul(4));
        let domain_high_at = domain_low_at.saturating_add(bands);
        let prior_at = domain_high_at.saturating_add(bands);
        let load_gains_at = prior_at.saturating_add(r.saturating_mul(r).saturating_mul(4));
        let load_bias_at = load_gains_at.saturating_add(r.saturating_mul(c).saturating_mul(4));
        WindowLayout {
            joints,
            actuators,
            rows,
            columns,
            row_joint,
            column_actuator,
            gains_at,
            domain_low_at,
            domain_high_at,
            prior_at,
            load_gains_at,
            load_bias_at,
            len: load_bias_at.saturating_add(r.saturating_mul(4)),
        }
    }

    /// Observed joints (bit j): the rows.
    pub fn joints(&self) -> u8 {
        self.joints
    }

    /// Map actuators (bit a): the gain columns.
    pub fn actuators(&self) -> u8 {
        self.actuators
    }

    /// Rows: observed joints.
    pub fn rows(&self) -> usize {
        usize::from(self.rows)
    }

    /// Gain columns: map actuators.
    pub fn columns(&self) -> usize {
        usize::from(self.columns)
    }

    /// The joint of each row (the first [`Self::rows`] entries).
    pub fn row_joints(&self) -> &[u8] {
        self.row_joint.get(..self.rows()).unwrap_or(&[])
    }

    /// The actuator of each gain column (the first [`Self::columns`]
    /// entries).
    pub fn column_actuators(&self) -> &[u8] {
        self.column_actuator.get(..self.columns()).unwrap_or(&[])
    }

    /// Offset of the biases, one i32 Q16 per row.
    pub const BIAS: usize = 0;

    /// Offset of the gains, rows × columns i32, row-major.
    pub fn gains(&self) -> usize {
        usize::from(self.gains_at)
    }

    /// Offset of the band lows, one i32 \[Pa\] per actuator (all four).
    pub fn domain_low(&self) -> usize {
        usize::from(self.domain_low_at)
    }

    /// Offset of the band highs, one i32 \[Pa\] per actuator (all four).
    pub fn domain_high(&self) -> usize {
        usize::from(self.domain_high_at)
    }

    /// Offset of the prior weights, rows × rows i32, row-major.
    pub fn prior(&self) -> usize {
        usize::from(self.prior_at)
    }

    /// Offset of the load gains, rows × columns i32, row-major (the change
    /// of each gain per [`LOAD_UNIT_KG`](crate::estimator::LOAD_UNIT_KG) of
    /// tip mass above the first load point).
    pub fn load_gains(&self) -> usize {
        usize::from(self.load_gains_at)
    }

    /// Offset of the load biases, one i32 per row.
    pub fn load_bias(&self) -> usize {
        usize::from(self.load_bias_at)
    }

    /// Bytes of one window.
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// Whether a window has no byte (never: the bands are always there).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Which estimator a table carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EstimatorKind {
    /// Paper Section VI: per window of samples, every joint a Bezier
    /// polynomial (eq. 15) of one actuator's raw ΔP.
    PaperBezier,
    /// Calibrated pressure map: per time window, the deviation from the
    /// nominal positions is an affine function of the deviation of every
    /// actuator's low-pass-filtered ΔP from its nominal value.
    PressureMap,
}

impl EstimatorKind {
    /// The header code of the kind.
    pub fn code(self) -> u8 {
        match self {
            EstimatorKind::PaperBezier => 1,
            EstimatorKind::PressureMap => 2,
        }
    }

    /// The kind of a header code.
    pub fn from_code(code: u8) -> Option<EstimatorKind> {
        match code {
            1 => Some(EstimatorKind::PaperBezier),
            2 => Some(EstimatorKind::PressureMap),
            _ => None,
        }
    }
}

/// Why a table was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TableError {
    /// Fewer bytes than the header and the counts it declares need.
    Truncated {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        actual: usize,
    },
    /// The first four bytes are not `CRMT`.
    BadMagic,
    /// A format version this crate does not read.
    UnsupportedVersion {
        /// The version found.
        found: u16,
    },
    /// A length field disagrees with the data: the header length, or extra
    /// bytes after the declared content.
    InconsistentLength {
        /// Which length.
        field: &'static str,
        /// What the format requires.
        expected: usize,
        /// What the table has.
        actual: usize,
    },
    /// The stored CRC-32 does not match the content.
    CrcMismatch {
        /// CRC in the table.
        stored: u32,
        /// CRC of the content.
        computed: u32,
    },
    /// A fixed-point scale this crate does not implement.
    UnsupportedScale {
        /// Which scale field.
        field: &'static str,
    },
    /// A value outside its documented range (FORMAT.md).
    ValueOutOfRange {
        /// Which field.
        field: &'static str,
    },
}

impl core::error::Error for TableError {}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TableError::Truncated { needed, actual } => {
                write!(f, "table truncated: {actual} bytes, {needed} needed")
            }
            TableError::BadMagic => write!(f, "not a motion table (bad magic)"),
            TableError::UnsupportedVersion { found: 1 } => write!(
                f,
                "table format version 1 is no longer read (no ΔP filter, nominal ΔP or provenance): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 2 } => write!(
                f,
                "table format version 2 is no longer read (full-size pressure-map windows): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 3 } => write!(
                f,
                "table format version 3 is no longer read (no control mode): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 4 } => write!(
                f,
                "table format version 4 is no longer read (one load point, no load estimate): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 5 } => write!(
                f,
                "table format version 5 is no longer read (no oil points): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 6 } => write!(
                f,
                "table format version 6 is no longer read (oil offsets of one load): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 7 } => write!(
                f,
                "table format version 7 is no longer read (no telescope reference switch): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 8 } => write!(
                f,
                "table format version 8 is no longer read (no telescope oil drift): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 9 } => write!(
                f,
                "table format version 9 is no longer read (no pressure residual): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 10 } => write!(
                f,
                "table format version 10 is no longer read (one pressure-residual limit for every condition): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 13 } => write!(
                f,
                "table format version 13 is no longer read (no positioning of the booms onto the start): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 12 } => write!(
                f,
                "table format version 12 is no longer read (the paper's ΔP, not the force-equivalent one): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found: 11 } => write!(
                f,
                "table format version 11 is no longer read (no booms' oil drift): re-bake it with `crane-sim bake` (this build reads version {FORMAT_VERSION})"
            ),
            TableError::UnsupportedVersion { found } => {
                write!(
                    f,
                    "unsupported table format version {found} (this build reads {FORMAT_VERSION})"
                )
            }
            TableError::InconsistentLength {
                field,
                expected,
                actual,
            } => {
                write!(
                    f,
                    "inconsistent length: {field} is {actual}, the format requires {expected}"
                )
            }
            TableError::CrcMismatch { stored, computed } => {
                write!(
                    f,
                    "CRC mismatch: stored {stored:#010x}, content has {computed:#010x}"
                )
            }
            TableError::UnsupportedScale { field } => {
                write!(f, "unsupported fixed-point scale: {field}")
            }
            TableError::ValueOutOfRange { field } => write!(f, "value out of range: {field}"),
        }
    }
}

/// One estimator segment: joint positions as Bezier polynomials (eq. 15) of
/// the normalized differential pressure of one actuator, valid for samples
/// [`start`, `end`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Segment {
    /// First sample index covered.
    pub start: u32,
    /// One past the last sample index covered.
    pub end: u32,
    /// Actuator whose ΔP is the parameter (0..4).
    pub actuator: u8,
    /// Bezier order N (N + 1 control points per joint).
    pub order: u8,
    /// ΔP mapped to parameter 0.
    pub dp_low: Pascal,
    /// ΔP mapped to parameter 1.
    pub dp_high: Pascal,
    /// Byte offset of the control points in the table.
    coefficients_at: usize,
    /// ⌊2⁶² / (dp_high − dp_low)⌋, computed once by the parser so that the
    /// estimator's parameter needs no division per tick.
    inv_span: u64,
}

impl Segment {
    /// ⌊2⁶² / (dp_high − dp_low)⌋, as the parser stored it.
    pub fn inv_span(&self) -> u64 {
        self.inv_span
    }
}

/// ⌊2⁶² / (high − low)⌋; 0 unless low < high.
pub(crate) fn inverse_span(low: Pascal, high: Pascal) -> u64 {
    let span = i64::from(high.0).saturating_sub(i64::from(low.0));
    match u64::try_from(span) {
        Ok(span) if span > 0 => (1u64 << 62).checked_div(span).unwrap_or(0),
        _ => 0,
    }
}

/// The scalar header fields, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TableHeader {
    /// Each actuator's area ratio κ = A_B/A_A, Q15 (1 … 2¹⁵): the ΔP every
    /// estimate and rule reads is P_A − κ·P_B
    /// ([`SensorCalibration::differential_pressures`]).
    pub area_ratio_q15: [u16; JOINT_COUNT],
    /// Period between samples \[µs\].
    pub table_period_us: u32,
    /// Samples (≥ 2).
    pub sample_count: u32,
    /// Nominal positions (and nominal ΔP) are stored every this many samples.
    pub nominal_stride: u16,
    /// Ticks the estimate may exceed `max_deviation` before the supervisor
    /// aborts.
    pub deviation_ticks: u16,
    /// Nominal configuration at sample 0.
    pub initial: [JointPos; JOINT_COUNT],
    /// Largest allowed |estimate − initial| per joint when starting.
    pub start_tolerance: [JointPos; JOINT_COUNT],
    /// Largest allowed |estimate − nominal| per joint while running.
    pub max_deviation: [JointPos; JOINT_COUNT],
    /// Largest allowed change of (estimate − nominal) since the start per
    /// joint while running: a valve that does less (or more) than asked
    /// makes it grow along the motion, a start offset does not. 0: not
    /// judged (always for the slew, which the pressures do not observe).
    pub max_deviation_growth: [JointPos; JOINT_COUNT],
    /// Allowed ΔP per actuator while running: [min, max].
    pub dp_allowed: [(Pascal, Pascal); JOINT_COUNT],
    /// Pressure sensor conversion and valid range.
    pub sensor: SensorCalibration,
    /// The estimator the table carries.
    pub estimator: EstimatorKind,
    /// Bit j set: joint j's estimate is a measurement; clear: the pressures
    /// say nothing about it and its "estimate" is the nominal position.
    pub observed_joints: u8,
    /// Weight of a new ΔP reading in the first low-pass stage while moving,
    /// Q16 (α₁·2¹⁶, 1 … 65535; FORMAT.md gives the cut-off).
    pub filter_alpha_q16: u16,
    /// Weight of the second low-pass stage, Q16 (α₂·2¹⁶, 1 … 65535).
    pub filter2_alpha_q16: u16,
    /// Estimator segments (kind 1) or pressure-map windows (kind 2).
    pub estimator_count: u16,
    /// Samples per pressure-map window after the rest window (kind 2; 0 for
    /// kind 1).
    pub window_samples: u16,
    /// Provenance: the first 16 bytes of the SHA-256 of the bake's inputs
    /// (crane file, plant files, spec, bake settings); all zero if unknown.
    pub fingerprint: [u8; FINGERPRINT_LEN],
    /// Half-width of the slew reference switch's window around the
    /// initial slew angle [rad, Q16]: the switch is made while
    /// |q1 − q1(0)| is below it. 0: the table does not use the switch.
    pub slew_reference_window: JointPos,
    /// Half-width of the telescope reference switch's window around the
    /// initial extension [m, Q16]: the switch is made while |q4 − q4(0)|
    /// is below it. 0: the table does not use the switch.
    pub telescope_reference_window: JointPos,
    /// The booms' equivalent tip mass M₀ the expected-ΔP band's width
    /// scales with (`estimator::band_scale_q16`); 0: not scaled.
    pub band_mass: Kilograms,
    /// (Pressure map) the limit of the smoothed squared pressure residual
    /// d̄², ×2⁸, at the first load point and the first oil point
    /// (`residual`); 0: not judged.
    pub residual_limit_q8: u16,
    /// Its change over the load points' span and over the oil points' span,
    /// in 1/128ths of it (`residual::LimitPlane`).
    pub residual_limit_slopes: [i8; 2],
    /// (Pressure map) bit a set: the map's gains use actuator a's ΔP
    /// (0 for kind 1).
    pub map_actuators: u8,
    /// How the valve commands are made: the recorded feed-forward (open
    /// loop) or with the pressure-feedback trim and its fields.
    pub control: ControlMode,
    /// The load points the rows are recorded at and the rest estimate of
    /// the tip mass ([`crate::load`]).
    pub load: LoadModel,
    /// The oil points of the nominal-ΔP offsets and the oil temperature
    /// transmitter (FORMAT.md "Oil points").
    pub oil: OilModel,
}

/// A validated motion table borrowing its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MotionTable<'a> {
    bytes: &'a [u8],
    name: &'a str,
    header: TableHeader,
    segments: Vec<Segment, MAX_SEGMENTS>,
    /// Byte offset of the nominal position rows.
    nominal_at: usize,
    /// Byte offset of the nominal ΔP rows.
    nominal_dp_at: usize,
    /// Index of the last nominal row.
    last_row: u32,
    /// Byte offset of the pressure-map windows (kind 2).
    windows_at: usize,
    window_layout: WindowLayout,
    /// Byte offset of load point 1's rows (valve commands, then nominal
    /// ΔP); each further point follows at `load_stride`.
    load_rows_at: usize,
    /// Bytes of one further load point's rows.
    load_stride: usize,
    /// Byte offset of the nominal-ΔP offset rows of load anchor 0's oil
    /// point 0 (a table of several oil points); each further oil point,
    /// then each further anchor, follows at `oil_stride`.
    oil_rows_at: usize,
    /// Bytes of one anchor's one oil point's offset rows.
    oil_stride: usize,
    /// Byte offset of oil point 0's drift rows (a table of several oil
    /// points); each further point follows at `drift_stride`.
    drift_at: usize,
    /// Bytes of one oil point's drift rows.
    drift_stride: usize,
    /// Byte offset of the pressure-map windows' residual models (one per
    /// window, `residual_stride` bytes each; none for kind 1).
    residual_at: usize,
    /// Bytes of one window's residual model (0 for kind 1).
    residual_stride: usize,
}

/// Oil offset rows of a set for `nominal_rows` nominal rows at `stride`
/// nominal rows each: ⌈R / stride⌉ (nominal row r takes offset row
/// r / stride).
pub fn oil_row_count(nominal_rows: usize, stride: usize) -> usize {
    nominal_rows.div_ceil(stride.max(1))
}

/// Number of pressure-map windows for `samples` samples with `window_samples`
/// samples per window: the rest window (sample 0) plus ⌈(S − 1)/L⌉.
pub fn window_count(samples: u32, window_samples: u16) -> u32 {
    let moving = samples.saturating_sub(1);
    let l = u32::from(window_samples.max(1));
    moving
        .checked_add(l.saturating_sub(1))
        .and_then(|v| v.checked_div(l))
        .unwrap_or(0)
        .saturating_add(1)
}

fn field<const N: usize>(bytes: &[u8], at: usize) -> Option<[u8; N]> {
    let end = at.checked_add(N)?;
    bytes.get(at..end)?.try_into().ok()
}

pub(crate) fn read_u8(bytes: &[u8], at: usize) -> Option<u8> {
    bytes.get(at).copied()
}
pub(crate) fn read_u16(bytes: &[u8], at: usize) -> Option<u16> {
    field(bytes, at).map(u16::from_le_bytes)
}
pub(crate) fn read_i16(bytes: &[u8], at: usize) -> Option<i16> {
    field(bytes, at).map(i16::from_le_bytes)
}
pub(crate) fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    field(bytes, at).map(u32::from_le_bytes)
}
pub(crate) fn read_i32(bytes: &[u8], at: usize) -> Option<i32> {
    field(bytes, at).map(i32::from_le_bytes)
}

/// The text of a NUL-padded name field: the bytes before the first NUL,
/// if they are UTF-8 and only NULs follow (the table's and the golden
/// vectors' name fields).
pub(crate) fn padded_name(field: &[u8]) -> Option<&str> {
    let len = field.iter().position(|b| *b == 0).unwrap_or(field.len());
    let (text, padding) = field.split_at(len);
    if padding.iter().any(|b| *b != 0) {
        return None;
    }
    core::str::from_utf8(text).ok()
}

/// Number of nominal rows for `samples` samples stored every `stride`.
pub(crate) fn nominal_count(samples: u32, stride: u16) -> u32 {
    match samples.checked_sub(1) {
        Some(last) => last
            .checked_div(u32::from(stride.max(1)))
            .unwrap_or(0)
            .saturating_add(1),
        None => 0,
    }
}

/// Bytes of a segment with Bezier order `order`.
pub(crate) fn segment_len(order: u8) -> usize {
    SEGMENT_HEADER_LEN
        .saturating_add((usize::from(order).saturating_add(1)).saturating_mul(JOINT_COUNT * 4))
}

struct Reader<'a> {
    bytes: &'a [u8],
}

impl Reader<'_> {
    fn need(&self, end: usize) -> Result<(), TableError> {
        if end > self.bytes.len() {
            Err(TableError::Truncated {
                needed: end,
                actual: self.bytes.len(),
            })
        } else {
            Ok(())
        }
    }
    fn u8(&self, at: usize) -> Result<u8, TableError> {
        read_u8(self.bytes, at).ok_or(TableError::Truncated {
            needed: at.saturating_add(1),
            actual: self.bytes.len(),
        })
    }
    fn u16(&self, at: usize) -> Result<u16, TableError> {
        read_u16(self.bytes, at).ok_or(TableError::Truncated {
            needed: at.saturating_add(2),
            actual: self.bytes.len(),
        })
    }
    fn u32(&self, at: usize) -> Result<u32, TableError> {
        read_u32(self.bytes, at).ok_or(TableError::Truncated {
            needed: at.saturating_add(4),
            actual: self.bytes.len(),
        })
    }
    fn i32(&self, at: usize) -> Result<i32, TableError> {
        read_i32(self.bytes, at).ok_or(TableError::Truncated {
            needed: at.saturating_add(4),
            actual: self.bytes.len(),
        })
    }
    fn joints(&self, at: usize) -> Result<[JointPos; JOINT_COUNT], TableError> {
        let mut out = [JointPos(0); JOINT_COUNT];
        for (j, slot) in out.iter_mut().enumerate() {
            *slot = JointPos(self.i32(at.saturating_add(j.saturating_mul(4)))?);
        }
        Ok(out)
    }
    fn pascals(&self, at: usize) -> Result<[Pascal; JOINT_COUNT], TableError> {
        let j = self.joints(at)?;
        Ok(j.map(|v| Pascal(v.0)))
    }
}

fn out_of_range(field: &'static str) -> TableError {
    TableError::ValueOutOfRange { field }
}

fn check(ok: bool, field: &'static str) -> Result<(), TableError> {
    if ok {
        Ok(())
    } else {
        Err(out_of_range(field))
    }
}

fn joint_in_table_range(v: JointPos) -> bool {
    v.0.checked_abs()
        .is_some_and(|a| a <= JointPos::TABLE_LIMIT)
}

/// What the header's layout fields say about the table: the estimator, the
/// counts, and where each section starts. Read by [`read_layout`] before
/// any section is touched.
struct Layout {
    estimator: EstimatorKind,
    estimator_count: u16,
    window_samples: u16,
    sample_count: u32,
    nominal_stride: u16,
    observed_joints: u8,
    map_actuators: u8,
    window_layout: WindowLayout,
    /// Samples (valve rows).
    samples: usize,
    /// Nominal rows (every `nominal_stride`-th sample and the last).
    nominal_rows: usize,
    valves_at: usize,
    nominal_at: usize,
    nominal_dp_at: usize,
    estimator_at: usize,
    /// Load points (1 … MAX_LOAD_POINTS).
    load_points: usize,
    /// Oil points (1 … MAX_OIL_POINTS).
    oil_points: usize,
    /// Load anchors of the oil offsets (1 … load_points, evenly among the
    /// load points).
    oil_load_anchors: usize,
    /// Nominal rows per oil offset row (≥ 1).
    oil_row_stride: usize,
}

/// Magic, version, header length and the crane layout counts: a table for
/// another format version or crane layout is refused here. The version is
/// read first, so a table of another version is named as such whatever its
/// length.
fn check_identity(r: &Reader<'_>) -> Result<(), TableError> {
    r.need(offset::VERSION.saturating_add(2))?;
    if r.bytes.get(0..4) != Some(&MAGIC[..]) {
        return Err(TableError::BadMagic);
    }
    let version = r.u16(offset::VERSION)?;
    if version != FORMAT_VERSION {
        return Err(TableError::UnsupportedVersion { found: version });
    }
    r.need(HEADER_LEN.saturating_add(CRC_LEN))?;
    let header_len = usize::from(r.u16(offset::HEADER_LEN)?);
    if header_len != HEADER_LEN {
        return Err(TableError::InconsistentLength {
            field: "header_len",
            expected: HEADER_LEN,
            actual: header_len,
        });
    }
    check(
        usize::from(r.u8(offset::JOINT_COUNT)?) == JOINT_COUNT,
        "joint_count",
    )?;
    check(
        usize::from(r.u8(offset::VALVE_COUNT)?) == JOINT_COUNT,
        "valve_count",
    )?;
    check(
        usize::from(r.u8(offset::CHANNEL_COUNT)?) == PRESSURE_CHANNELS,
        "pressure_channel_count",
    )
}

/// The estimator kind, the counts and the section offsets, each checked
/// against the format's bounds (so no offset overflows on 32 bits).
fn read_layout(r: &Reader<'_>) -> Result<Layout, TableError> {
    let estimator = EstimatorKind::from_code(r.u8(offset::ESTIMATOR_KIND)?)
        .ok_or_else(|| out_of_range("estimator_kind"))?;
    let estimator_count = r.u16(offset::ESTIMATOR_COUNT)?;
    let window_samples = r.u16(offset::WINDOW_SAMPLES)?;
    let sample_count = r.u32(offset::SAMPLE_COUNT)?;
    check((2..=MAX_SAMPLES).contains(&sample_count), "sample_count")?;
    let nominal_stride = r.u16(offset::NOMINAL_STRIDE)?;
    check(nominal_stride >= 1, "nominal_stride")?;
    let observed_joints = r.u8(offset::OBSERVED_JOINTS)?;
    check(observed_joints & !ALL_JOINTS == 0, "observed_joints")?;
    let load_points = usize::from(r.u8(offset::LOAD_POINT_COUNT)?);
    check(
        (1..=MAX_LOAD_POINTS).contains(&load_points),
        "load_point_count",
    )?;
    let oil_points = usize::from(r.u8(offset::OIL_POINT_COUNT)?);
    check(
        (1..=MAX_OIL_POINTS).contains(&oil_points),
        "oil_point_count",
    )?;
    // the anchors are load points k·(K − 1)/(A − 1): A − 1 divides K − 1
    let oil_load_anchors = usize::from(r.u8(offset::OIL_LOAD_ANCHORS)?);
    check(
        (1..=load_points).contains(&oil_load_anchors)
            && (oil_load_anchors == 1
                || load_points
                    .saturating_sub(1)
                    .checked_rem(oil_load_anchors.saturating_sub(1))
                    == Some(0)),
        "oil_load_anchors",
    )?;
    let oil_row_stride = usize::from(r.u8(offset::OIL_ROW_STRIDE)?);
    check(oil_row_stride >= 1, "oil_row_stride")?;
    let map_actuators = r.u8(offset::MAP_ACTUATORS)?;
    check(map_actuators & !ALL_JOINTS == 0, "map_actuators")?;
    match estimator {
        EstimatorKind::PaperBezier => {
            check(
                usize::from(estimator_count) <= MAX_SEGMENTS,
                "estimator_count",
            )?;
            check(window_samples == 0, "window_samples")?;
            check(map_actuators == 0, "map_actuators")?;
        }
        EstimatorKind::PressureMap => {
            check(window_samples >= 1, "window_samples")?;
            check(
                u32::from(estimator_count) == window_count(sample_count, window_samples)
                    && usize::from(estimator_count) <= MAX_WINDOWS,
                "estimator_count",
            )?;
        }
    }
    let samples = usize::try_from(sample_count).map_err(|_| out_of_range("sample_count"))?;
    let valves_at = HEADER_LEN;
    let nominal_at = valves_at.saturating_add(samples.saturating_mul(JOINT_COUNT * 2));
    let nominal_rows = usize::try_from(nominal_count(sample_count, nominal_stride))
        .map_err(|_| out_of_range("nominal_stride"))?;
    let rows_len = nominal_rows.saturating_mul(JOINT_COUNT * 4);
    let nominal_dp_at = nominal_at.saturating_add(rows_len);
    Ok(Layout {
        estimator,
        estimator_count,
        window_samples,
        sample_count,
        nominal_stride,
        observed_joints,
        map_actuators,
        window_layout: WindowLayout::new(observed_joints, map_actuators),
        samples,
        nominal_rows,
        valves_at,
        nominal_at,
        nominal_dp_at,
        estimator_at: nominal_dp_at.saturating_add(rows_len),
        load_points,
        oil_points,
        oil_load_anchors,
        oil_row_stride,
    })
}

impl Layout {
    /// Bytes of one further load point's rows: its valve commands and its
    /// nominal ΔP rows.
    fn load_stride(&self) -> usize {
        self.samples
            .saturating_mul(JOINT_COUNT * 2)
            .saturating_add(self.nominal_rows.saturating_mul(JOINT_COUNT * 4))
    }

    /// Offset row sets the table stores (one per load anchor and oil
    /// point): none for one oil point (the table does not read the
    /// temperature).
    fn stored_oil_sets(&self) -> usize {
        if self.oil_points >= 2 {
            self.oil_points.saturating_mul(self.oil_load_anchors)
        } else {
            0
        }
    }

    /// Offset rows of one set: one per `oil_row_stride` nominal rows,
    /// the first at nominal row 0.
    fn oil_rows(&self) -> usize {
        oil_row_count(self.nominal_rows, self.oil_row_stride)
    }

    /// Bytes of one set's nominal-ΔP offset rows.
    fn oil_stride(&self) -> usize {
        self.oil_rows().saturating_mul(JOINT_COUNT * 4)
    }

    /// Oil drift row sets the table stores: one per oil point, none for
    /// one oil point.
    fn stored_drift_sets(&self) -> usize {
        if self.oil_points >= 2 {
            self.oil_points
        } else {
            0
        }
    }

    /// Bytes of one oil point's drift rows (q2, q3, q4 as i16 per offset
    /// row).
    fn drift_stride(&self) -> usize {
        self.oil_rows().saturating_mul(OIL_DRIFT_JOINTS * 2)
    }

    /// Bytes of one window's residual model: c·(2c + 3) i32 for the c map
    /// actuators (G, c, h, k, U); 0 for the Bezier kind.
    fn residual_stride(&self) -> usize {
        if self.estimator != EstimatorKind::PressureMap {
            return 0;
        }
        let c = self.window_layout.columns();
        c.saturating_mul(c.saturating_mul(2).saturating_add(3))
            .saturating_mul(4)
    }

    /// Bytes of every window's residual model.
    fn residual_len(&self) -> usize {
        self.residual_stride()
            .saturating_mul(usize::from(self.estimator_count))
    }
}

/// The paper-Bezier segment headers into `segments` (none for a pressure
/// map; filled in place, so the 16-segment vector is not copied on the
/// microcontroller's stack), and the offset where the estimator section
/// ends (the CRC's).
fn read_segments(
    r: &Reader<'_>,
    layout: &Layout,
    segments: &mut Vec<Segment, MAX_SEGMENTS>,
) -> Result<usize, TableError> {
    let mut at = layout.estimator_at;
    match layout.estimator {
        EstimatorKind::PaperBezier => {
            for _ in 0..layout.estimator_count {
                r.need(at.saturating_add(SEGMENT_HEADER_LEN))?;
                let field = |f: usize| at.saturating_add(f);
                let order = r.u8(field(segment_offset::ORDER))?;
                check(usize::from(order) <= MAX_ORDER, "segment.order")?;
                let dp_low = Pascal(r.i32(field(segment_offset::DP_LOW))?);
                let dp_high = Pascal(r.i32(field(segment_offset::DP_HIGH))?);
                let seg = Segment {
                    start: r.u32(field(segment_offset::START))?,
                    end: r.u32(field(segment_offset::END))?,
                    actuator: r.u8(field(segment_offset::ACTUATOR))?,
                    order,
                    dp_low,
                    dp_high,
                    coefficients_at: at.saturating_add(SEGMENT_HEADER_LEN),
                    inv_span: inverse_span(dp_low, dp_high),
                };
                check(
                    r.u16(field(segment_offset::RESERVED))? == 0,
                    "segment.reserved",
                )?;
                segments
                    .push(seg)
                    .map_err(|_| out_of_range("estimator_count"))?;
                at = at.saturating_add(segment_len(order));
            }
        }
        EstimatorKind::PressureMap => {
            at = at.saturating_add(
                usize::from(layout.estimator_count).saturating_mul(layout.window_layout.len()),
            );
        }
    }
    Ok(at)
}

/// The table is exactly as long as its layout says, and its CRC (stored at
/// `crc_at`) matches.
fn check_length_and_crc(r: &Reader<'_>, crc_at: usize) -> Result<(), TableError> {
    let total = crc_at.saturating_add(CRC_LEN);
    r.need(total)?;
    if r.bytes.len() != total {
        return Err(TableError::InconsistentLength {
            field: "table size",
            expected: total,
            actual: r.bytes.len(),
        });
    }
    let stored = r.u32(crc_at)?;
    let computed = CRC32.checksum(r.bytes.get(..crc_at).unwrap_or(&[]));
    if stored != computed {
        return Err(TableError::CrcMismatch { stored, computed });
    }
    Ok(())
}

/// The fixed scales (valve full scale, joint fraction bits, pressure LSB)
/// are the ones this controller computes in, and the reserved bytes are 0.
fn check_scales_and_reserved(r: &Reader<'_>) -> Result<(), TableError> {
    if read_i16(r.bytes, offset::VALVE_FULL_SCALE) != Some(ValveCommand::FULL_SCALE) {
        return Err(TableError::UnsupportedScale {
            field: "valve_full_scale",
        });
    }
    if r.u8(offset::JOINT_FRAC_BITS)? != 16 {
        return Err(TableError::UnsupportedScale {
            field: "joint_frac_bits",
        });
    }
    if r.u32(offset::PRESSURE_LSB)? != 1 {
        return Err(TableError::UnsupportedScale {
            field: "pressure_lsb_pa",
        });
    }
    Ok(())
}

/// The deviation-growth limits of joints 1–3 (u16 Q16 each at 218, 220,
/// 222; the slew's is 0).
fn read_growth_limits(r: &Reader<'_>) -> Result<[JointPos; JOINT_COUNT], TableError> {
    let mut limits = [JointPos(0); JOINT_COUNT];
    for (slot, at) in limits
        .iter_mut()
        .skip(1)
        .zip((offset::MAX_DEVIATION_GROWTH..).step_by(2))
    {
        *slot = JointPos(i32::from(r.u16(at)?));
    }
    Ok(limits)
}

/// A reference switch's half-window at `at` (non-negative, within the
/// joints' range; 0: no switch), refused as `field`.
fn reference_window(
    r: &Reader<'_>,
    at: usize,
    field: &'static str,
) -> Result<JointPos, TableError> {
    let window = JointPos(r.i32(at)?);
    check(window.0 >= 0 && joint_in_table_range(window), field)?;
    Ok(window)
}

/// The header's playback, supervision, filter and sensor fields, each
/// checked against its range, and the name.
fn read_header<'a>(r: &Reader<'a>, layout: &Layout) -> Result<(TableHeader, &'a str), TableError> {
    let bytes = r.bytes;
    let slew_reference_window =
        reference_window(r, offset::SLEW_REFERENCE_WINDOW, "slew_reference_window")?;
    let telescope_reference_window = reference_window(
        r,
        offset::TELESCOPE_REFERENCE_WINDOW,
        "telescope_reference_window",
    )?;
    let band_mass = Kilograms::from_raw(r.i32(offset::BAND_MASS)?);
    check(
        (0..=Kilograms::TABLE_LIMIT).contains(&band_mass.raw()),
        "band_mass",
    )?;
    let filter_alpha_q16 = r.u16(offset::FILTER_ALPHA)?;
    check(filter_alpha_q16 >= 1, "filter_alpha")?;
    let filter2_alpha_q16 = r.u16(offset::FILTER2_ALPHA)?;
    check(filter2_alpha_q16 >= 1, "filter2_alpha")?;
    let mut fingerprint = [0u8; FINGERPRINT_LEN];
    if let Some(src) = bytes.get(offset::FINGERPRINT..offset::FINGERPRINT + FINGERPRINT_LEN) {
        fingerprint.copy_from_slice(src);
    }

    // Name: UTF-8, NUL-padded, non-empty.
    let raw_name = bytes
        .get(offset::NAME..offset::NAME.saturating_add(NAME_LEN))
        .unwrap_or(&[]);
    let name = padded_name(raw_name).ok_or_else(|| out_of_range("name"))?;
    check(!name.is_empty(), "name")?;

    let table_period_us = r.u32(offset::TABLE_PERIOD)?;
    check(
        (PERIOD_RANGE_US.0..=PERIOD_RANGE_US.1).contains(&table_period_us),
        "table_period_us",
    )?;
    let initial = r.joints(offset::INITIAL)?;
    let start_tolerance = r.joints(offset::START_TOLERANCE)?;
    let max_deviation = r.joints(offset::MAX_DEVIATION)?;
    check(initial.iter().all(|v| joint_in_table_range(*v)), "initial")?;
    check(
        start_tolerance
            .iter()
            .all(|v| v.0 >= 0 && joint_in_table_range(*v)),
        "start_tolerance",
    )?;
    check(
        max_deviation
            .iter()
            .all(|v| v.0 > 0 && joint_in_table_range(*v)),
        "max_deviation",
    )?;
    let dp_min = r.pascals(offset::DP_MIN)?;
    let dp_max = r.pascals(offset::DP_MAX)?;
    check(dp_min.iter().zip(&dp_max).all(|(a, b)| a < b), "dp_allowed")?;
    let mut dp_allowed = [(Pascal(0), Pascal(0)); JOINT_COUNT];
    for ((slot, lo), hi) in dp_allowed.iter_mut().zip(dp_min).zip(dp_max) {
        *slot = (lo, hi);
    }
    let sensor = SensorCalibration {
        zero_counts: r.u16(offset::SENSOR_ZERO)?,
        pa_per_count_q16: r.u32(offset::SENSOR_PA_PER_COUNT)?,
        valid_min_counts: r.u16(offset::SENSOR_VALID_MIN)?,
        valid_max_counts: r.u16(offset::SENSOR_VALID_MAX)?,
    };
    check(
        sensor.valid_min_counts < sensor.valid_max_counts,
        "sensor.valid_range",
    )?;
    check(sensor.pa_per_count_q16 > 0, "sensor.pa_per_count_q16")?;
    let mut area_ratio_q15 = [0u16; JOINT_COUNT];
    for (j, slot) in area_ratio_q15.iter_mut().enumerate() {
        *slot = r.u16(offset::AREA_RATIOS.saturating_add(j.saturating_mul(2)))?;
    }
    check(
        area_ratio_q15
            .iter()
            .all(|k| (1..=crate::sensor::AREA_RATIO_ONE).contains(k)),
        "area_ratio",
    )?;
    let header = TableHeader {
        area_ratio_q15,
        table_period_us,
        sample_count: layout.sample_count,
        nominal_stride: layout.nominal_stride,
        deviation_ticks: r.u16(offset::DEVIATION_TICKS)?,
        initial,
        start_tolerance,
        max_deviation,
        max_deviation_growth: read_growth_limits(r)?,
        dp_allowed,
        sensor,
        estimator: layout.estimator,
        observed_joints: layout.observed_joints,
        filter_alpha_q16,
        filter2_alpha_q16,
        estimator_count: layout.estimator_count,
        window_samples: layout.window_samples,
        fingerprint,
        slew_reference_window,
        telescope_reference_window,
        band_mass,
        residual_limit_q8: r.u16(offset::RESIDUAL_LIMIT)?,
        residual_limit_slopes: [
            i8::from_le_bytes([r.u8(offset::RESIDUAL_LIMIT_SLOPES)?]),
            i8::from_le_bytes([r.u8(offset::RESIDUAL_LIMIT_SLOPES.saturating_add(1))?]),
        ],
        map_actuators: layout.map_actuators,
        control: read_control(r, layout.observed_joints)?,
        load: read_load(r, layout.load_points)?,
        oil: read_oil(r, layout)?,
    };
    // checked here, read when a start needs it (`MotionTable::positioning`):
    // no running tick carries it
    read_positioning(r, layout.observed_joints, &start_tolerance)?;
    Ok((header, name))
}

/// A table's points of one quantity (load or oil points): the first
/// `count` within bounds and strictly increasing, the rest the default
/// (0).
fn check_points<T: Copy + PartialOrd + Default>(
    points: &[T],
    count: usize,
    in_bounds: impl Fn(T) -> bool,
    count_field: &'static str,
    field: &'static str,
) -> Result<(), TableError> {
    let (used, unused) = points
        .split_at_checked(count)
        .ok_or_else(|| out_of_range(count_field))?;
    check(
        used.iter().all(|p| in_bounds(*p))
            && used.windows(2).all(|w| w.first() < w.get(1))
            && unused.iter().all(|p| *p == T::default()),
        field,
    )
}

/// The load points (increasing, within 0 … 1,000 kg, unused entries 0),
/// the accepted range (ordered, within the same bounds) and the rest
/// estimate's bias (within ±1,000 kg).
fn read_load(r: &Reader<'_>, count: usize) -> Result<LoadModel, TableError> {
    let kg = |at: usize| r.i32(at).map(Kilograms::from_raw);
    let in_bounds = |m: Kilograms| (0..=Kilograms::TABLE_LIMIT).contains(&m.raw());
    let mut points = [Kilograms::default(); MAX_LOAD_POINTS];
    for (i, p) in points.iter_mut().enumerate() {
        *p = kg(offset::LOAD_POINTS.saturating_add(i.saturating_mul(4)))?;
    }
    check_points(&points, count, in_bounds, "load_point_count", "load_points")?;
    let range = (kg(offset::LOAD_RANGE_LOW)?, kg(offset::LOAD_RANGE_HIGH)?);
    check(
        in_bounds(range.0) && in_bounds(range.1) && range.0 <= range.1,
        "load_range",
    )?;
    let rest_bias = kg(offset::REST_LOAD_BIAS)?;
    check(
        rest_bias
            .raw()
            .checked_abs()
            .is_some_and(|a| a <= Kilograms::TABLE_LIMIT),
        "rest_load_bias",
    )?;
    let mut rest_gain = [0i32; JOINT_COUNT];
    for (a, g) in rest_gain.iter_mut().enumerate() {
        *g = r.i32(offset::REST_LOAD_GAIN.saturating_add(a.saturating_mul(4)))?;
    }
    Ok(LoadModel {
        count: u8::try_from(count).unwrap_or(1),
        points,
        range,
        rest_bias,
        rest_gain,
    })
}

/// The oil points (increasing, within the format's −40 … 150 °C, unused
/// entries 0), the accepted range (ordered, within the same bounds) and
/// the transmitter's calibration (an ordered valid range, a scale of at
/// most 2.56 °C per count so that the conversion cannot wrap).
fn read_oil(r: &Reader<'_>, layout: &Layout) -> Result<OilModel, TableError> {
    let count = layout.oil_points;
    let temperature = |at: usize| {
        read_i16(r.bytes, at)
            .map(|v| Celsius::from_raw(i32::from(v)))
            .ok_or(TableError::Truncated {
                needed: at.saturating_add(2),
                actual: r.bytes.len(),
            })
    };
    let in_bounds =
        |t: Celsius| (Celsius::TABLE_LIMITS.0..=Celsius::TABLE_LIMITS.1).contains(&t.raw());
    let mut points = [Celsius::default(); MAX_OIL_POINTS];
    for (i, p) in points.iter_mut().enumerate() {
        *p = temperature(offset::OIL_POINTS.saturating_add(i.saturating_mul(2)))?;
    }
    check_points(&points, count, in_bounds, "oil_point_count", "oil_points")?;
    let range = (
        temperature(offset::OIL_RANGE_LOW)?,
        temperature(offset::OIL_RANGE_HIGH)?,
    );
    check(
        in_bounds(range.0) && in_bounds(range.1) && range.0 <= range.1,
        "oil_range",
    )?;
    let sensor = OilSensorCalibration {
        zero_counts: r.u16(offset::OIL_SENSOR_ZERO)?,
        centi_per_count_q16: r.u32(offset::OIL_SENSOR_PER_COUNT)?,
        valid_min_counts: r.u16(offset::OIL_SENSOR_VALID_MIN)?,
        valid_max_counts: r.u16(offset::OIL_SENSOR_VALID_MAX)?,
    };
    check(
        sensor.valid_min_counts < sensor.valid_max_counts,
        "oil_sensor.valid_range",
    )?;
    check(
        (1..=MAX_OIL_SENSOR_SCALE_Q16).contains(&sensor.centi_per_count_q16),
        "oil_sensor.centi_per_count_q16",
    )?;
    Ok(OilModel {
        count: u8::try_from(count).unwrap_or(1),
        points,
        range,
        sensor,
        load_anchors: u8::try_from(layout.oil_load_anchors).unwrap_or(1),
        row_stride: u8::try_from(layout.oil_row_stride).unwrap_or(1),
    })
}

/// Largest oil transmitter scale a table may name: 2.56 °C per count
/// (256 hundredths × 2¹⁶), a 70-count ADC over the whole −40 … 150 °C; it
/// keeps the conversion's product below 2⁵⁶.
pub const MAX_OIL_SENSOR_SCALE_Q16: u32 = 1 << 24;

/// The control mode and, for the trim, its fields: gains never negative,
/// authorities within full scale, no trim on a joint the pressures do not
/// observe, at least one tick of saturation allowed. An open-loop table's
/// trim fields are all zero.
fn read_control(r: &Reader<'_>, observed_joints: u8) -> Result<ControlMode, TableError> {
    let mut params = TrimParams {
        saturation_ticks: r.u16(offset::TRIM_SATURATION_TICKS)?,
        ..TrimParams::default()
    };
    for (j, (gain, authority)) in params
        .gain
        .iter_mut()
        .zip(params.authority.iter_mut())
        .enumerate()
    {
        *gain = r.i32(offset::TRIM_GAIN.saturating_add(j.saturating_mul(4)))?;
        *authority = r.u16(offset::TRIM_AUTHORITY.saturating_add(j.saturating_mul(2)))?;
        let observed = observed_joints & (1 << j) != 0;
        check(*gain >= 0 && (observed || *gain == 0), "trim_gain")?;
        check(
            *authority <= ValveCommand::FULL_SCALE.unsigned_abs() && (observed || *authority == 0),
            "trim_authority",
        )?;
    }
    match r.u8(offset::CONTROL_MODE)? {
        0 => {
            check(params == TrimParams::default(), "trim")?;
            Ok(ControlMode::OpenLoop)
        }
        1 => {
            check(params.saturation_ticks >= 1, "trim_saturation_ticks")?;
            Ok(ControlMode::Trim(params))
        }
        _ => Err(out_of_range("control_mode")),
    }
}

/// The positioning fields (offsets 328–419): all zero (no positioning),
/// or passes ≥ 1, settle ticks ≥ 2, shortest move ≥ 2 ticks, a tip
/// threshold ≥ 1, and per joint
/// either all zero or an observed joint with a tolerance within its start
/// tolerance, ticks per rad, two commands of opposite signs (toward larger
/// q, toward smaller q) and the overlap's edge of each, of its sign and no
/// larger.
fn read_positioning(
    r: &Reader<'_>,
    observed_joints: u8,
    start_tolerance: &[JointPos; JOINT_COUNT],
) -> Result<PositioningParams, TableError> {
    let mut p = PositioningParams {
        passes: r.u8(offset::POSITIONING_PASSES)?,
        settle_ticks: r.u16(offset::POSITIONING_SETTLE_TICKS)?,
        min_move_ticks: r.u16(offset::POSITIONING_MIN_MOVE_TICKS)?,
        tip_threshold: r.u32(offset::POSITIONING_TIP_THRESHOLD)?,
        ..PositioningParams::default()
    };
    for (j, per_rad) in p.tip_per_rad.iter_mut().enumerate() {
        let at = offset::POSITIONING_TIP_PER_RAD.saturating_add(j.saturating_mul(8));
        *per_rad = [r.i32(at)?, r.i32(at.saturating_add(4))?];
    }
    check(
        r.u8(offset::POSITIONING_PASSES.saturating_add(1))? == 0
            && r.u16(offset::POSITIONING_MIN_MOVE_TICKS.saturating_add(2))? == 0,
        "positioning_reserved",
    )?;
    let pair = |base: usize, j: usize| -> Result<[i16; 2], TableError> {
        let at = base.saturating_add(j.saturating_mul(4));
        Ok([
            i16::from_le_bytes(r.u16(at)?.to_le_bytes()),
            i16::from_le_bytes(r.u16(at.saturating_add(2))?.to_le_bytes()),
        ])
    };
    for (j, ((((tol, per_rad), (command, edge)), start), tip)) in p
        .tolerance
        .iter_mut()
        .zip(p.ticks_per_rad.iter_mut())
        .zip(p.command.iter_mut().zip(p.edge.iter_mut()))
        .zip(start_tolerance)
        .zip(p.tip_per_rad)
        .enumerate()
    {
        *tol = r.u16(offset::POSITIONING_TOLERANCE.saturating_add(j.saturating_mul(2)))?;
        *per_rad = r.u16(offset::POSITIONING_TICKS_PER_RAD.saturating_add(j.saturating_mul(2)))?;
        *command = pair(offset::POSITIONING_COMMAND, j)?;
        *edge = pair(offset::POSITIONING_EDGE, j)?;
        let unused =
            *tol == 0 && *per_rad == 0 && *command == [0; 2] && *edge == [0; 2] && tip == [0; 2];
        let [up, down] = *command;
        let within = |c: i16, e: i16| {
            c != 0
                && c >= -ValveCommand::FULL_SCALE
                && (e == 0 || (e > 0) == (c > 0))
                && e.unsigned_abs() <= c.unsigned_abs()
        };
        let used = observed_joints & (1 << j) != 0
            && *tol > 0
            && i32::from(*tol) <= start.raw()
            && *per_rad > 0
            && (up > 0) != (down > 0)
            && within(up, edge[0])
            && within(down, edge[1]);
        check(unused || (used && p.passes > 0), "positioning")?;
    }
    if p.passes == 0 {
        check(p == PositioningParams::default(), "positioning")?;
    } else {
        check(
            p.settle_ticks >= 2 && p.min_move_ticks >= 2,
            "positioning_ticks",
        )?;
        check(p.tip_threshold >= 1, "positioning_tip_threshold")?;
    }
    Ok(p)
}

/// Byte offsets of load point `point`'s valve commands and nominal-ΔP
/// rows: load point 0's are the table's first sections (`first`), each
/// further point's follow the estimator section (from `load_rows_at`, a
/// `stride` apiece: `samples` valve rows, then the nominal-ΔP rows).
fn point_offsets(
    point: usize,
    first: (usize, usize),
    load_rows_at: usize,
    stride: usize,
    samples: usize,
) -> (usize, usize) {
    if point == 0 {
        return first;
    }
    let valves_at = load_rows_at.saturating_add(stride.saturating_mul(point.saturating_sub(1)));
    (
        valves_at,
        valves_at.saturating_add(samples.saturating_mul(JOINT_COUNT * 2)),
    )
}

/// `n` valve commands from byte `at` all at least −full scale (one bounds
/// check, then 2-byte chunks: a selection checks a whole table in one idle
/// tick, so this runs over up to hundreds of kilobytes).
fn commands_valid(bytes: &[u8], at: usize, n: usize) -> bool {
    at.checked_add(n.saturating_mul(2))
        .and_then(|end| bytes.get(at..end))
        .is_some_and(|b| {
            b.chunks_exact(2).all(|c| {
                <[u8; 2]>::try_from(c)
                    .is_ok_and(|c| i16::from_le_bytes(c) >= -ValveCommand::FULL_SCALE)
            })
        })
}

/// `n` i32 words from byte `at`, every one satisfying `ok`.
fn words_valid(bytes: &[u8], at: usize, n: usize, ok: impl Fn(i32) -> bool) -> bool {
    at.checked_add(n.saturating_mul(4))
        .and_then(|end| bytes.get(at..end))
        .is_some_and(|b| {
            b.chunks_exact(4)
                .all(|c| <[u8; 4]>::try_from(c).is_ok_and(|c| ok(i32::from_le_bytes(c))))
        })
}

fn dp_in_range(dp: i32) -> bool {
    dp.checked_abs().is_some_and(|a| a <= MAX_DOMAIN_PA)
}

/// Every nominal row, and every load point's valve commands and nominal
/// ΔP, within its range.
fn check_rows(r: &Reader<'_>, layout: &Layout, load_rows_at: usize) -> Result<(), TableError> {
    let values = layout.samples.saturating_mul(JOINT_COUNT);
    let words = layout.nominal_rows.saturating_mul(JOINT_COUNT);
    check(
        words_valid(r.bytes, layout.nominal_at, words, |v| {
            joint_in_table_range(JointPos(v))
        }),
        "nominal",
    )?;
    for p in 0..layout.load_points {
        let (valves_at, dp_at) = point_offsets(
            p,
            (layout.valves_at, layout.nominal_dp_at),
            load_rows_at,
            layout.load_stride(),
            layout.samples,
        );
        check(commands_valid(r.bytes, valves_at, values), "valve_command")?;
        check(
            words_valid(r.bytes, dp_at, words, dp_in_range),
            "nominal_dp",
        )?;
    }
    let oil_rows_at = load_rows_at.saturating_add(
        layout
            .load_stride()
            .saturating_mul(layout.load_points.saturating_sub(1)),
    );
    check(
        words_valid(
            r.bytes,
            oil_rows_at,
            layout
                .oil_rows()
                .saturating_mul(JOINT_COUNT)
                .saturating_mul(layout.stored_oil_sets()),
            dp_in_range,
        ),
        "oil_dp_offset",
    )?;
    // (the oil drift rows are i16 Q16: every value is within the table's
    // position range, so there is nothing to check)
    Ok(())
}

/// Bezier segments: ordered, non-overlapping windows inside the motion, a
/// real actuator, a non-empty ΔP domain and control points in range.
fn check_segments(
    r: &Reader<'_>,
    segments: &[Segment],
    sample_count: u32,
) -> Result<(), TableError> {
    let mut previous_end = 0u32;
    for seg in segments {
        check(
            seg.start < seg.end && seg.end <= sample_count,
            "segment.window",
        )?;
        check(seg.start >= previous_end, "segment.window")?;
        check(usize::from(seg.actuator) < JOINT_COUNT, "segment.actuator")?;
        check(seg.dp_low < seg.dp_high, "segment.dp_domain")?;
        let points = (usize::from(seg.order).saturating_add(1)).saturating_mul(JOINT_COUNT);
        for k in 0..points {
            let v = r.i32(seg.coefficients_at.saturating_add(k.saturating_mul(4)))?;
            check(joint_in_table_range(JointPos(v)), "segment.coefficient")?;
        }
        previous_end = seg.end;
    }
    Ok(())
}

/// Pressure-map windows: biases in range, no prior in the rest window (it
/// measures the start deviation, so it cannot assume one), and ordered ΔP
/// domains within the format's bound.
fn check_windows(r: &Reader<'_>, layout: &Layout) -> Result<(), TableError> {
    let wl = &layout.window_layout;
    for w in 0..usize::from(layout.estimator_count) {
        let base = layout
            .estimator_at
            .saturating_add(w.saturating_mul(wl.len()));
        let word =
            |f: usize, k: usize| r.i32(base.saturating_add(f).saturating_add(k.saturating_mul(4)));
        for row in 0..wl.rows() {
            let bias = word(WindowLayout::BIAS, row)?;
            check(joint_in_table_range(JointPos(bias)), "window.bias")?;
        }
        let priors = wl.rows().saturating_mul(wl.rows());
        let prior_zero = (0..priors)
            .map(|k| word(wl.prior(), k))
            .try_fold(true, |zero, m| m.map(|m| zero && m == 0))?;
        check(w != 0 || prior_zero, "window.prior")?;
        for a in 0..JOINT_COUNT {
            let lo = word(wl.domain_low(), a)?;
            let hi = word(wl.domain_high(), a)?;
            check(
                lo <= hi && lo >= -MAX_DOMAIN_PA && hi <= MAX_DOMAIN_PA,
                "window.domain",
            )?;
        }
    }
    Ok(())
}

impl<'a> MotionTable<'a> {
    /// Parses and validates a table. Never panics and never reads outside
    /// `bytes`. The checks run in the order of the steps below, so a table
    /// of another version or crane is named as such before its sizes and
    /// CRC are looked at, and nothing after the CRC is trusted before it.
    pub fn parse(bytes: &'a [u8]) -> Result<MotionTable<'a>, TableError> {
        let r = Reader { bytes };
        check_identity(&r)?;
        let layout = read_layout(&r)?;
        let mut segments = Vec::new();
        let load_rows_at = read_segments(&r, &layout, &mut segments)?;
        let load_stride = layout.load_stride();
        let oil_rows_at = load_rows_at
            .saturating_add(load_stride.saturating_mul(layout.load_points.saturating_sub(1)));
        let drift_at = oil_rows_at
            .saturating_add(layout.oil_stride().saturating_mul(layout.stored_oil_sets()));
        let residual_at = drift_at.saturating_add(
            layout
                .drift_stride()
                .saturating_mul(layout.stored_drift_sets()),
        );
        let crc_at = residual_at.saturating_add(layout.residual_len());
        check_length_and_crc(&r, crc_at)?;
        check_scales_and_reserved(&r)?;
        let (header, name) = read_header(&r, &layout)?;
        check_rows(&r, &layout, load_rows_at)?;
        check_segments(&r, &segments, layout.sample_count)?;
        if layout.estimator == EstimatorKind::PressureMap {
            check_windows(&r, &layout)?;
        }
        Ok(MotionTable {
            bytes,
            name,
            header,
            segments,
            nominal_at: layout.nominal_at,
            nominal_dp_at: layout.nominal_dp_at,
            last_row: u32::try_from(layout.nominal_rows.saturating_sub(1)).unwrap_or(0),
            windows_at: layout.estimator_at,
            window_layout: layout.window_layout,
            load_rows_at,
            load_stride,
            oil_rows_at,
            oil_stride: layout.oil_stride(),
            drift_at,
            drift_stride: layout.drift_stride(),
            residual_at,
            residual_stride: layout.residual_stride(),
        })
    }

    /// The motion name.
    pub fn name(&self) -> &'a str {
        self.name
    }

    /// The decoded header.
    pub fn header(&self) -> &TableHeader {
        &self.header
    }

    /// The booms' positioning onto the start before the table plays
    /// ([`crate::positioning`], FORMAT.md "Positioning"), read from the
    /// table's bytes (checked when it was parsed); `passes` 0: none.
    pub fn positioning(&self) -> PositioningParams {
        read_positioning(
            &Reader { bytes: self.bytes },
            self.header.observed_joints,
            &self.header.start_tolerance,
        )
        .unwrap_or_default()
    }

    /// The positioning's passes alone (0: the table does not position).
    pub fn positioning_passes(&self) -> u8 {
        read_u8(self.bytes, offset::POSITIONING_PASSES).unwrap_or(0)
    }

    /// The estimator segments (estimator kind 1), in sample order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The table's bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Feed-forward commands of `sample` (neutral past the end).
    pub fn valve_commands(&self, sample: u32) -> [ValveCommand; JOINT_COUNT] {
        self.valve_commands_at(0, sample)
    }

    /// Byte offsets of load point `point`'s valve commands and nominal-ΔP
    /// rows; `None` past the table's load points.
    fn load_point_at(&self, point: u8) -> Option<(usize, usize)> {
        (point < self.header.load.count).then(|| {
            point_offsets(
                usize::from(point),
                (HEADER_LEN, self.nominal_dp_at),
                self.load_rows_at,
                self.load_stride,
                usize::try_from(self.header.sample_count).unwrap_or(0),
            )
        })
    }

    /// The raw valve-command bytes of load point `point` (8 a sample:
    /// four little-endian i16; empty past the last load point), for checks
    /// that run over a whole table.
    pub fn valve_command_bytes(&self, point: u8) -> &'a [u8] {
        let Some((at, _)) = self.load_point_at(point) else {
            return &[];
        };
        let len = usize::try_from(self.header.sample_count)
            .unwrap_or(0)
            .saturating_mul(JOINT_COUNT * 2);
        self.bytes.get(at..at.saturating_add(len)).unwrap_or(&[])
    }

    /// Valve commands of load point `point` at `sample` (neutral past the
    /// last sample or the last load point).
    pub fn valve_commands_at(&self, point: u8, sample: u32) -> [ValveCommand; JOINT_COUNT] {
        let mut out = [ValveCommand::NEUTRAL; JOINT_COUNT];
        let Some((at, _)) = self.load_point_at(point) else {
            return out;
        };
        if sample >= self.header.sample_count {
            return out;
        }
        let base = usize::try_from(sample)
            .unwrap_or(usize::MAX)
            .saturating_mul(JOINT_COUNT * 2)
            .saturating_add(at);
        for (v, slot) in out.iter_mut().enumerate() {
            let raw = read_i16(self.bytes, base.saturating_add(v.saturating_mul(2))).unwrap_or(0);
            *slot = ValveCommand::from_raw(raw);
        }
        out
    }

    /// Row `row` (clamped to the last) of the four-i32 rows starting at `at`.
    fn row_at(&self, at: usize, row: u32) -> [i32; JOINT_COUNT] {
        let row = usize::try_from(row.min(self.last_row)).unwrap_or(0);
        let base = at.saturating_add(row.saturating_mul(JOINT_COUNT * 4));
        // the row's 16 bytes with one bounds check, then four words at
        // constant offsets (a loop over `chunks_exact` becomes a memcpy
        // call on the Cortex-M4, three times slower)
        let Some([a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3, d0, d1, d2, d3]) =
            field::<{ JOINT_COUNT * 4 }>(self.bytes, base)
        else {
            return [0; JOINT_COUNT];
        };
        [
            i32::from_le_bytes([a0, a1, a2, a3]),
            i32::from_le_bytes([b0, b1, b2, b3]),
            i32::from_le_bytes([c0, c1, c2, c3]),
            i32::from_le_bytes([d0, d1, d2, d3]),
        ]
    }

    /// Nominal positions at nominal row `row` (sample `row · stride`).
    pub fn nominal_row(&self, row: u32) -> [JointPos; JOINT_COUNT] {
        self.row_at(self.nominal_at, row).map(JointPos)
    }

    /// Nominal low-pass-filtered ΔP per actuator at nominal row `row`
    /// (the first load point's).
    pub fn nominal_dp_row(&self, row: u32) -> [Pascal; JOINT_COUNT] {
        self.row_at(self.nominal_dp_at, row).map(Pascal)
    }

    /// Valve commands at `sample` blended between the load points as
    /// `blend` says ([`crate::load`]).
    pub fn valve_commands_blended(&self, blend: Blend, sample: u32) -> [ValveCommand; JOINT_COUNT] {
        blended(blend, |point| {
            self.valve_commands_at(point, sample)
                .map(|v| i32::from(v.raw()))
        })
        .map(|v| ValveCommand::from_raw(i16::try_from(v).unwrap_or(0)))
    }

    /// Nominal filtered ΔP at nominal row `row` blended between the load
    /// points as `blend` says.
    pub fn nominal_dp_row_blended(&self, blend: Blend, row: u32) -> [Pascal; JOINT_COUNT] {
        blended(blend, |point| {
            self.nominal_dp_row_at(point, row).map(|p| p.0)
        })
        .map(Pascal)
    }

    /// Nominal filtered ΔP of load point `point` at nominal row `row`
    /// (zeros past the last load point).
    pub fn nominal_dp_row_at(&self, point: u8, row: u32) -> [Pascal; JOINT_COUNT] {
        self.load_point_at(point)
            .map_or([Pascal(0); JOINT_COUNT], |(_, at)| {
                self.row_at(at, row).map(Pascal)
            })
    }

    /// Nominal-ΔP offset of load anchor `anchor`'s oil point `point` at
    /// nominal row `row` (its offset row `row / oil_row_stride`; zeros for
    /// a table of one oil point and past the last anchor or point).
    pub fn oil_dp_offset_row_at(&self, anchor: u8, point: u8, row: u32) -> [Pascal; JOINT_COUNT] {
        let oil = &self.header.oil;
        if !oil.reads_temperature() || point >= oil.count || anchor >= oil.load_anchors {
            return [Pascal(0); JOINT_COUNT];
        }
        let set = usize::from(anchor)
            .saturating_mul(usize::from(oil.count))
            .saturating_add(usize::from(point));
        let at = self
            .oil_rows_at
            .saturating_add(self.oil_stride.saturating_mul(set));
        self.row_at(at, self.oil_row(row)).map(Pascal)
    }

    /// The oil offset row (and drift row) nominal row `row`
    /// takes: `row / oil_row_stride`, the last nominal row's past the end.
    fn oil_row(&self, row: u32) -> u32 {
        row.min(self.last_row)
            .checked_div(u32::from(self.header.oil.row_stride))
            .unwrap_or(0)
    }

    /// The motion's drift at oil point `point` and nominal row `row` (its
    /// offset row `row / oil_row_stride`; zeros for a table of one oil
    /// point and past the last point), q2, q3, q4 \[Q16 rad, rad, m\]: how
    /// far the open-loop motion at that oil temperature departs, the
    /// booms from their motion at the reference temperature and the
    /// telescope from its plan, its start offset taken out (FORMAT.md "Oil
    /// points").
    pub fn oil_drift_at(&self, point: u8, row: u32) -> [JointPos; OIL_DRIFT_JOINTS] {
        if !self.header.oil.reads_temperature() {
            return [JointPos(0); OIL_DRIFT_JOINTS];
        }
        let [_, rows @ ..] = self.drift_row(self.drift_row_at(row), point);
        rows.map(JointPos)
    }

    /// The drift at nominal row `row` blended between the oil points as
    /// `points` says, per joint (the slew's 0).
    pub fn oil_drift_blended(&self, points: Blend, row: u32) -> [JointPos; JOINT_COUNT] {
        if !self.header.oil.reads_temperature() {
            return [JointPos(0); JOINT_COUNT];
        }
        let row_at = self.drift_row_at(row);
        blended(points, |point| self.drift_row(row_at, point)).map(JointPos)
    }

    /// Byte offset of oil point 0's drift row for nominal row `row`.
    fn drift_row_at(&self, row: u32) -> usize {
        self.drift_at.saturating_add(
            usize::try_from(self.oil_row(row))
                .unwrap_or(0)
                .saturating_mul(OIL_DRIFT_JOINTS * 2),
        )
    }

    /// Oil point `point`'s drift row at `row_at` (point 0's), per joint
    /// (the slew's 0; zeros past the last point): one read of its three
    /// i16.
    fn drift_row(&self, row_at: usize, point: u8) -> [i32; JOINT_COUNT] {
        if point >= self.header.oil.count {
            return [0; JOINT_COUNT];
        }
        let at = row_at.saturating_add(self.drift_stride.saturating_mul(usize::from(point)));
        match self.bytes.get(at..at.saturating_add(OIL_DRIFT_JOINTS * 2)) {
            Some(&[q2a, q2b, q3a, q3b, q4a, q4b]) => [
                0,
                i32::from(i16::from_le_bytes([q2a, q2b])),
                i32::from(i16::from_le_bytes([q3a, q3b])),
                i32::from(i16::from_le_bytes([q4a, q4b])),
            ],
            _ => [0; JOINT_COUNT],
        }
    }

    /// Nominal-ΔP offset at nominal row `row`, blended between the load
    /// anchors as `anchors` says ([`crate::oil::OilModel::anchor_blend`])
    /// and between the oil points as `points` says.
    pub fn oil_dp_offset_row_blended(
        &self,
        anchors: Blend,
        points: Blend,
        row: u32,
    ) -> [Pascal; JOINT_COUNT] {
        blended(points, |point| {
            blended(anchors, |anchor| {
                self.oil_dp_offset_row_at(anchor, point, row).map(|p| p.0)
            })
        })
        .map(Pascal)
    }

    /// Control point `i` of joint `joint` in `segment` (0 if out of range).
    pub fn control_point(&self, segment: &Segment, joint: usize, i: usize) -> i32 {
        let per_joint = usize::from(segment.order).saturating_add(1);
        if joint >= JOINT_COUNT || i >= per_joint {
            return 0;
        }
        let k = joint.saturating_mul(per_joint).saturating_add(i);
        read_i32(
            self.bytes,
            segment.coefficients_at.saturating_add(k.saturating_mul(4)),
        )
        .unwrap_or(0)
    }

    /// The control points of `segment`, joint after joint, each
    /// `order + 1` little-endian `i32` (empty if out of range, which a
    /// parsed table never is).
    pub fn control_point_bytes(&self, segment: &Segment) -> &'a [u8] {
        let len = usize::from(segment.order)
            .saturating_add(1)
            .saturating_mul(JOINT_COUNT * 4);
        let end = segment.coefficients_at.saturating_add(len);
        self.bytes.get(segment.coefficients_at..end).unwrap_or(&[])
    }

    /// The segment covering `sample`, if any (estimator kind 1).
    pub fn segment_at(&self, sample: u32) -> Option<&Segment> {
        self.segments
            .iter()
            .find(|s| s.start <= sample && sample < s.end)
    }

    /// Index of the pressure-map window covering `sample` (kind 2): 0 for
    /// sample 0 (the rest window), else 1 + ⌊(sample − 1)/L⌋, clamped to
    /// the last window.
    pub fn window_index(&self, sample: u32) -> u32 {
        let last = u32::from(self.header.estimator_count).saturating_sub(1);
        match sample.checked_sub(1) {
            None => 0,
            Some(moving) => moving
                .checked_div(u32::from(self.header.window_samples.max(1)))
                .unwrap_or(0)
                .saturating_add(1)
                .min(last),
        }
    }

    /// The layout of the pressure-map windows (kind 2; observed joints and
    /// map actuators of the header).
    pub fn window_layout(&self) -> &WindowLayout {
        &self.window_layout
    }

    /// The bytes of pressure-map window `index` ([`WindowLayout::len`]
    /// bytes; empty for a kind-1 table or an index past the last window).
    pub fn window_bytes(&self, index: u32) -> &'a [u8] {
        if self.header.estimator != EstimatorKind::PressureMap
            || index >= u32::from(self.header.estimator_count)
        {
            return &[];
        }
        let len = self.window_layout.len();
        let at = self.windows_at.saturating_add(
            usize::try_from(index)
                .unwrap_or(usize::MAX)
                .saturating_mul(len),
        );
        self.bytes.get(at..at.saturating_add(len)).unwrap_or(&[])
    }

    /// Window `index`'s residual model (FORMAT.md "Supervision: the
    /// pressure residual"): c·(2c + 3) little-endian i32 for the c map
    /// actuators; empty for the Bezier kind or past the last window.
    pub fn residual_bytes(&self, index: u32) -> &'a [u8] {
        if self.residual_stride == 0 || index >= u32::from(self.header.estimator_count) {
            return &[];
        }
        let at = self.residual_at.saturating_add(
            usize::try_from(index)
                .unwrap_or(usize::MAX)
                .saturating_mul(self.residual_stride),
        );
        self.bytes
            .get(at..at.saturating_add(self.residual_stride))
            .unwrap_or(&[])
    }

    /// Window `index`'s residual model as the fixed-size array of the
    /// baker's layout (three map actuators, actuators 1–3: 108 bytes), for
    /// the controller's fast path; `None` for any other layout, the Bezier
    /// kind or past the last window.
    pub fn baker_residual_model(&self, index: u32) -> Option<&'a [u8; 108]> {
        if self.residual_stride != 108 || self.window_layout.actuators() != 0b1110 {
            return None;
        }
        <&[u8; 108]>::try_from(self.residual_bytes(index)).ok()
    }

    /// Table size \[bytes\].
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Whether the table is empty (never, once parsed).
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }
}

/// The trim's table fields (FORMAT.md, header offsets 192–217).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TrimParams {
    /// Gain g_j per joint: raw valve counts per rad (m for q4) of
    /// q_nom − q̂; the correction is round(g·e/2¹⁶) for e in Q16. 0: no
    /// trim on that joint. Never negative.
    pub gain: [i32; JOINT_COUNT],
    /// Largest |correction| per joint \[raw valve counts, full scale
    /// 32767\].
    pub authority: [u16; JOINT_COUNT],
    /// Consecutive running ticks a correction may stay at its authority
    /// before the run aborts (≥ 1).
    pub saturation_ticks: u16,
}

impl TrimParams {
    /// The joints with a gain (bit j).
    pub fn trimmed_joints(&self) -> u8 {
        self.gain
            .iter()
            .enumerate()
            .filter(|(_, g)| **g != 0)
            .fold(0, |mask, (j, _)| mask | (1 << j))
    }
}

/// How a table's valve commands are made (header offset 179).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ControlMode {
    /// The paper's open loop: the recorded feed-forward only (code 0).
    #[default]
    OpenLoop,
    /// The feed-forward plus the pressure-feedback trim (code 1).
    Trim(TrimParams),
}

impl ControlMode {
    /// The header code of the mode.
    pub fn code(&self) -> u8 {
        match self {
            ControlMode::OpenLoop => 0,
            ControlMode::Trim(_) => 1,
        }
    }

    /// The trim's fields, if the mode has them.
    pub fn trim(&self) -> Option<&TrimParams> {
        match self {
            ControlMode::OpenLoop => None,
            ControlMode::Trim(p) => Some(p),
        }
    }

    /// The mode's lowercase name, as specs and reports write it.
    pub fn name(&self) -> &'static str {
        match self {
            ControlMode::OpenLoop => "open_loop",
            ControlMode::Trim(_) => "trim",
        }
    }
}
