//! The table encoder (feature `alloc`): an owned [`TableSpec`] to the bytes
//! of format version 6. The host tools (baking in `crane-sim`, tests) use it;
//! the result is re-parsed before it is returned, so an encoded table is
//! always one [`MotionTable::parse`] accepts.

extern crate alloc;

use alloc::string::String;
use alloc::vec::Vec;

use crate::fixed::{Celsius, JointPos, Kilograms, Pascal, ValveCommand};
use crate::load::MAX_LOAD_POINTS;
use crate::oil::{MAX_OIL_DRIFT, MAX_OIL_POINTS, OIL_DRIFT_JOINTS};
use crate::sensor::{OilSensorCalibration, SensorCalibration, PRESSURE_CHANNELS};
use crate::table::{
    nominal_count, offset, window_count, EstimatorKind, MotionTable, TableError, WindowLayout,
    CRC32, FINGERPRINT_LEN, FORMAT_VERSION, HEADER_LEN, MAGIC, MAX_ORDER, MAX_SEGMENTS,
    MAX_WINDOWS, NAME_LEN,
};
use crate::trim::ControlMode;
use crate::JOINT_COUNT;

/// One estimator segment to encode.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentSpec {
    /// First sample covered.
    pub start: u32,
    /// One past the last sample covered.
    pub end: u32,
    /// Actuator whose ΔP is the parameter.
    pub actuator: u8,
    /// ΔP at parameter 0.
    pub dp_low: Pascal,
    /// ΔP at parameter 1.
    pub dp_high: Pascal,
    /// Bezier control points per joint (all the same length, 1..=9).
    pub control_points: [Vec<JointPos>; JOINT_COUNT],
}

/// One pressure-map window to encode (FORMAT.md, "Pressure map").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WindowSpec {
    /// b_j: deviation of joint j at nominal pressures.
    pub bias: [JointPos; JOINT_COUNT],
    /// K_ja, joint-major, raw: round(K·2⁴⁸) for K in rad/Pa (m/Pa for q4).
    pub gains: [[i32; JOINT_COUNT]; JOINT_COUNT],
    /// Domain of ΔP_f − ΔP_nom per actuator: [low, high] \[Pa\].
    pub domain: [(Pascal, Pascal); JOINT_COUNT],
    /// M_jk, joint-major, raw: round(M·2²⁴), the weight of joint k's start
    /// deviation (measured by the rest window) in joint j's estimate;
    /// all zero in the rest window.
    pub prior: [[i32; JOINT_COUNT]; JOINT_COUNT],
    /// L_ja, joint-major, raw: round(L·2⁴⁸) for L in rad/(Pa·100 kg) (m
    /// for q4): the change of K_ja per 100 kg of estimated tip mass above
    /// the first load point (FORMAT.md, "Load points").
    pub load_gains: [[i32; JOINT_COUNT]; JOINT_COUNT],
    /// c_j, raw: round(c·2²⁴) for c in rad (or m) per 100 kg: the
    /// deviation the tip mass above the first load point shifts joint j's
    /// estimate by.
    pub load_bias: [i32; JOINT_COUNT],
}

/// The estimator of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimatorSpec {
    /// Paper Section VI: Bezier segments in one actuator's raw ΔP.
    PaperBezier(Vec<SegmentSpec>),
    /// Calibrated pressure map on the filtered ΔPs.
    PressureMap {
        /// Samples per window after the rest window (≥ 1).
        window_samples: u16,
        /// Bit a set: the gains use actuator a's ΔP (the table stores gain
        /// columns for these only).
        map_actuators: u8,
        /// The rest window (sample 0) and then one per `window_samples`.
        windows: Vec<WindowSpec>,
    },
}

/// The rows of one further load point.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoadPointRows {
    /// Feed-forward commands per sample (as many as the table's).
    pub valve_commands: Vec<[ValveCommand; JOINT_COUNT]>,
    /// Nominal filtered ΔP at the table's nominal rows \[Pa\].
    pub nominal_dp: Vec<[Pascal; JOINT_COUNT]>,
}

/// The load points of a table and its rest estimate of the tip mass
/// (FORMAT.md, "Load points").
#[derive(Debug, Clone, PartialEq)]
pub struct LoadSpec {
    /// Tip mass of each load point, increasing: the first is the table's
    /// own rows (`TableSpec::valve_commands`, `TableSpec::nominal_dp`).
    pub points: Vec<Kilograms>,
    /// The rows of `points[1..]`, in order.
    pub further: Vec<LoadPointRows>,
    /// Estimated tip masses a start is accepted at.
    pub range: (Kilograms, Kilograms),
    /// Bias of the rest estimate.
    pub rest_bias: Kilograms,
    /// Gains of the rest estimate, raw Q32 kg/Pa, per actuator.
    pub rest_gain: [i32; JOINT_COUNT],
}

impl LoadSpec {
    /// One load point at tip mass `m` whose rest estimate always says `m`
    /// (no gains) and accepts it: a table for one load, with no load check.
    pub fn single(m: Kilograms) -> LoadSpec {
        LoadSpec {
            points: alloc::vec![m],
            further: Vec::new(),
            range: (m, m),
            rest_bias: Kilograms::from_raw(0),
            rest_gain: [0; JOINT_COUNT],
        }
    }
}

impl Default for LoadSpec {
    /// [`LoadSpec::single`] at 0 kg.
    fn default() -> LoadSpec {
        LoadSpec::single(Kilograms::from_raw(0))
    }
}

/// The oil points of a table (FORMAT.md, "Oil points").
#[derive(Debug, Clone, PartialEq)]
pub struct OilSpec {
    /// Temperature of each oil point, increasing.
    pub points: Vec<Celsius>,
    /// Load anchors the offsets are measured at (1 … the load points, A − 1
    /// dividing K − 1: the load points k·(K − 1)/(A − 1)).
    pub load_anchors: u8,
    /// Nominal rows per offset row (≥ 1).
    pub row_stride: u8,
    /// Nominal-ΔP offset rows per load anchor, then per oil point
    /// (`offsets[anchor][point]`, ⌈nominal rows / row_stride⌉ rows each);
    /// empty for one point.
    pub offsets: Vec<Vec<Vec<[Pascal; JOINT_COUNT]>>>,
    /// The motion's drift at each oil point (`drift[point]`, one per
    /// offset row, the booms' and the telescope's: q2, q3, q4 [rad, rad,
    /// m], each within ±[`MAX_OIL_DRIFT`]): the booms' departure from their
    /// motion at the reference temperature (which the offsets absorb, so
    /// the map cannot see it) and the telescope's from its plan, its start
    /// offset taken out (which the pressures never see); empty for one
    /// point (FORMAT.md "Oil points").
    pub drift: Vec<Vec<[JointPos; OIL_DRIFT_JOINTS]>>,
    /// Temperatures a start is accepted at.
    pub range: (Celsius, Celsius),
    /// The oil temperature transmitter.
    pub sensor: OilSensorCalibration,
}

impl OilSpec {
    /// One oil point at temperature `t`: a table that does not read the
    /// oil temperature.
    pub fn single(t: Celsius) -> OilSpec {
        OilSpec {
            points: alloc::vec![t],
            load_anchors: 1,
            row_stride: 1,
            offsets: Vec::new(),
            drift: Vec::new(),
            range: (t, t),
            sensor: OilSensorCalibration::REFERENCE,
        }
    }
}

impl Default for OilSpec {
    /// [`OilSpec::single`] at 40 °C (the VG grades' reference).
    fn default() -> OilSpec {
        OilSpec::single(Celsius::from_raw(40 * Celsius::SCALE))
    }
}

/// The pressure-residual rule of a pressure-map table (FORMAT.md,
/// "Supervision: the pressure residual"): per window, what a healthy crane's
/// map inputs carry of their value at the start, and how to whiten what
/// they do not.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ResidualSpec {
    /// The limit of the smoothed squared residual d̄² at the first load
    /// point and the first oil point, raw = round(d̄²·2⁸); 0: the rule
    /// does not judge.
    pub limit_q8: u16,
    /// Its change over the load points' span and over the oil points'
    /// span, in 1/128ths of it (`residual::LimitPlane`).
    pub limit_slopes: [i8; 2],
    /// One per pressure-map window (the rest window's first); empty: every
    /// window's words are 0.
    pub windows: Vec<ResidualWindow>,
}

/// One window's residual model, indexed by actuator; only the map
/// actuators' rows and columns are stored (the others must be 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ResidualWindow {
    /// G_ab, raw = round(G·2¹⁶): how much of the start's input x_b (at the
    /// first running tick) actuator a's input x_a carries in this window.
    pub carry: [[i32; JOINT_COUNT]; JOINT_COUNT],
    /// c_a \[Pa\]: the mean of x_a a healthy crane shows beyond G·x(0) at
    /// the first load point's tip mass and the first oil point's
    /// temperature.
    pub offset: [Pascal; JOINT_COUNT],
    /// h_a, raw = round(h·2⁸) for h in Pa per kg: how x_a moves with the
    /// tip mass estimated at rest, above the first load point's.
    pub load: [i32; JOINT_COUNT],
    /// k_a, raw = round(k·2¹⁶) for k in Pa per 0.01 °C: how x_a moves with
    /// the oil temperature read at rest, above the first oil point's.
    pub oil: [i32; JOINT_COUNT],
    /// U_ia, raw = round(U·2³²) for U in 1/Pa: the whitening of the
    /// residual r = x − G·x(0) − c, z = U·r (UᵀU the inverse of the healthy
    /// residual's covariance).
    pub whiten: [[i32; JOINT_COUNT]; JOINT_COUNT],
}

impl ResidualWindow {
    /// Whether every coefficient outside the map actuators `columns` (bit
    /// a) is 0.
    fn inside(&self, columns: u8) -> bool {
        let mapped = |a: usize| columns & (1 << a) != 0;
        let matrix = |m: &[[i32; JOINT_COUNT]; JOINT_COUNT]| {
            m.iter().enumerate().all(|(a, row)| {
                row.iter()
                    .enumerate()
                    .all(|(b, v)| *v == 0 || (mapped(a) && mapped(b)))
            })
        };
        let vector =
            |v: &[i32; JOINT_COUNT]| v.iter().enumerate().all(|(a, v)| *v == 0 || mapped(a));
        matrix(&self.carry)
            && matrix(&self.whiten)
            && vector(&self.offset.map(|p| p.0))
            && vector(&self.load)
            && vector(&self.oil)
    }

    /// The window's words for map actuators `columns` (their list, lowest
    /// first): G row-major, c, h, k, U row-major.
    fn to_bytes(self, columns: &[u8]) -> Vec<u8> {
        let entry = |m: &[[i32; JOINT_COUNT]; JOINT_COUNT], a: u8, b: u8| {
            m.get(usize::from(a))
                .and_then(|row| row.get(usize::from(b)))
                .copied()
                .unwrap_or(0)
        };
        let element = |v: &[i32; JOINT_COUNT], a: u8| v.get(usize::from(a)).copied().unwrap_or(0);
        let mut out = Vec::new();
        let mut push = |v: i32| out.extend_from_slice(&v.to_le_bytes());
        for a in columns {
            for b in columns {
                push(entry(&self.carry, *a, *b));
            }
        }
        for v in [self.offset.map(|p| p.0), self.load, self.oil] {
            for a in columns {
                push(element(&v, *a));
            }
        }
        for i in columns {
            for a in columns {
                push(entry(&self.whiten, *i, *a));
            }
        }
        out
    }
}

/// Everything a table holds, owned.
#[derive(Debug, Clone, PartialEq)]
pub struct TableSpec {
    /// Motion name (1..=32 bytes of UTF-8, no NUL).
    pub name: String,
    /// Sample period \[µs\].
    pub table_period_us: u32,
    /// Feed-forward commands per sample.
    pub valve_commands: Vec<[ValveCommand; JOINT_COUNT]>,
    /// Nominal rows are every this many samples.
    pub nominal_stride: u16,
    /// Nominal positions at samples 0, stride, 2·stride, … ≤ last.
    pub nominal: Vec<[JointPos; JOINT_COUNT]>,
    /// Nominal filtered ΔP per actuator at the same rows \[Pa\].
    pub nominal_dp: Vec<[Pascal; JOINT_COUNT]>,
    /// Nominal configuration at sample 0.
    pub initial: [JointPos; JOINT_COUNT],
    /// Start tolerance per joint.
    pub start_tolerance: [JointPos; JOINT_COUNT],
    /// Allowed |estimate − nominal| per joint while running.
    pub max_deviation: [JointPos; JOINT_COUNT],
    /// Allowed change of (estimate − nominal) since the start per joint
    /// while running (0: not judged; the slew's must be 0; each at most
    /// 65535 in Q16, just under 1 rad or m).
    pub max_deviation_growth: [JointPos; JOINT_COUNT],
    /// Ticks the deviation may exceed its limit before an abort.
    pub deviation_ticks: u16,
    /// Allowed ΔP per actuator while running.
    pub dp_allowed: [(Pascal, Pascal); JOINT_COUNT],
    /// Pressure sensor calibration.
    pub sensor: SensorCalibration,
    /// Each actuator's area ratio κ = A_B/A_A, Q15 (1 … 2¹⁵): the table's
    /// ΔP is P_A − κ·P_B (`crate::sensor::PLAIN_DP`: the paper's P_A −
    /// P_B).
    pub area_ratio_q15: [u16; JOINT_COUNT],
    /// The estimator.
    pub estimator: EstimatorSpec,
    /// Bit j: the pressures carry information on joint j.
    pub observed_joints: u8,
    /// ΔP low-pass weight of the first stage, α₁·2¹⁶ (1 … 65535).
    pub filter_alpha_q16: u16,
    /// ΔP low-pass weight of the second stage, α₂·2¹⁶ (1 … 65535).
    pub filter2_alpha_q16: u16,
    /// Provenance fingerprint (first 16 bytes of a SHA-256; zeros: unknown).
    pub fingerprint: [u8; FINGERPRINT_LEN],
    /// Half-width of the slew reference switch's window around q1(0)
    /// (0: the table does not use the switch).
    pub slew_reference_window: JointPos,
    /// Half-width of the telescope reference switch's window around q4(0)
    /// (0: the table does not use the switch).
    pub telescope_reference_window: JointPos,
    /// The booms' equivalent tip mass M₀ the expected-ΔP band's width
    /// scales with (FORMAT.md "Supervision: the expected-ΔP band"); 0: the
    /// band is not scaled.
    pub band_mass: Kilograms,
    /// Open loop, or the pressure-feedback trim with its fields.
    pub control: ControlMode,
    /// The booms' positioning onto the start (`passes` 0: none).
    pub positioning: crate::PositioningParams,
    /// Load points and the rest estimate of the tip mass.
    pub load: LoadSpec,
    /// Oil points and their nominal-ΔP offsets.
    pub oil: OilSpec,
    /// The pressure-residual rule (pressure map only; default: not
    /// judged, no words).
    pub residual: ResidualSpec,
}

impl TableSpec {
    /// The Bezier segments (empty for a pressure map).
    pub fn segments(&self) -> &[SegmentSpec] {
        match &self.estimator {
            EstimatorSpec::PaperBezier(segments) => segments,
            EstimatorSpec::PressureMap { .. } => &[],
        }
    }
}

/// Why a spec could not be encoded.
#[derive(Debug, Clone, PartialEq)]
pub enum EncodeError {
    /// The name is empty, longer than 32 bytes or contains NUL.
    BadName,
    /// `nominal` does not have the row count the sample count and stride imply.
    NominalRows {
        /// Rows needed.
        expected: usize,
        /// Rows given.
        actual: usize,
    },
    /// More than 16 segments.
    TooManySegments,
    /// The pressure map does not have one window per the window count the
    /// sample count implies, or more than [`MAX_WINDOWS`].
    Windows {
        /// Windows needed.
        expected: usize,
        /// Windows given.
        actual: usize,
    },
    /// A pressure-map window has a bias, gain or prior weight that the
    /// table's layout does not store (a joint it does not observe, an
    /// actuator that is not a map actuator): it would be lost.
    WindowOutsideLayout {
        /// Window index.
        window: usize,
    },
    /// A segment's joints have different numbers of control points, or more
    /// than 9 (order 8), or none.
    ControlPoints {
        /// Segment index.
        segment: usize,
    },
    /// Too many samples for the format.
    TooManySamples,
    /// A deviation-growth limit that is negative, above 65535 in Q16, or
    /// set for the slew.
    GrowthLimit,
    /// No load point, more than [`MAX_LOAD_POINTS`], or a further load
    /// point whose rows do not match the table's sample and row counts.
    LoadPoints,
    /// No oil point, more than `MAX_OIL_POINTS` (5), load anchors that are
    /// not evenly among the load points, a row stride of 0, offset rows for
    /// one point, or offset sets that do not match the anchors, the points
    /// and ⌈nominal rows / row stride⌉, or oil drift rows that are not one
    /// set of as many per oil point of a table of several, or a drift
    /// beyond ±`MAX_OIL_DRIFT`.
    OilPoints,
    /// Residual windows that are not one per pressure-map window, given
    /// for a Bezier table, or with a coefficient outside the map actuators.
    Residual,
    /// The encoded table does not validate.
    Invalid(TableError),
}

impl core::error::Error for EncodeError {}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::BadName => write!(f, "motion name must be 1 to {NAME_LEN} bytes without NUL"),
            EncodeError::NominalRows { expected, actual } => {
                write!(f, "{actual} nominal rows given, {expected} needed")
            }
            EncodeError::TooManySegments => write!(f, "more than {MAX_SEGMENTS} estimator segments"),
            EncodeError::Windows { expected, actual } => write!(
                f,
                "{actual} pressure-map windows given, {expected} needed (at most {MAX_WINDOWS})"
            ),
            EncodeError::WindowOutsideLayout { window } => write!(
                f,
                "pressure-map window {window} has a coefficient of a joint the table does not observe or an actuator that is not a map actuator"
            ),
            EncodeError::ControlPoints { segment } => write!(
                f,
                "estimator segment {segment}: every joint needs the same number of control points, 1 to {}",
                MAX_ORDER + 1
            ),
            EncodeError::TooManySamples => write!(f, "too many samples for the table format"),
            EncodeError::GrowthLimit => write!(
                f,
                "a deviation-growth limit must be 0 … 65535 in Q16 (just under 1 rad or m), and 0 for the slew"
            ),
            EncodeError::LoadPoints => write!(
                f,
                "a table needs 1 to {MAX_LOAD_POINTS} load points, each with the table's samples and nominal rows"
            ),
            EncodeError::OilPoints => write!(
                f,
                "a table needs 1 to {MAX_OIL_POINTS} oil points, and for more than one an offset row set per load anchor and point and a drift row set per point (⌈nominal rows / row stride⌉ rows each; the anchors evenly among the load points, the stride at least 1, each drift within ±0.49998 rad or m)"
            ),
            EncodeError::Residual => write!(
                f,
                "residual windows must be one per pressure-map window, with coefficients of the map actuators only (none for a Bezier table)"
            ),
            EncodeError::Invalid(e) => write!(f, "{e}"),
        }
    }
}

fn put(bytes: &mut [u8], at: usize, value: &[u8]) {
    if let Some(dst) = bytes.get_mut(at..at.saturating_add(value.len())) {
        dst.copy_from_slice(value);
    }
}

/// Recomputes and stores the trailing CRC of `bytes` (for tools and tests
/// that edit a table).
pub fn fix_crc(bytes: &mut [u8]) {
    let n = bytes.len().saturating_sub(4);
    let crc = CRC32.checksum(bytes.get(..n).unwrap_or(&[]));
    put(bytes, n, &crc.to_le_bytes());
}

/// Encodes a table.
pub fn encode(spec: &TableSpec) -> Result<Vec<u8>, EncodeError> {
    let name = spec.name.as_bytes();
    if name.is_empty() || name.len() > NAME_LEN || name.contains(&0) {
        return Err(EncodeError::BadName);
    }
    let samples =
        u32::try_from(spec.valve_commands.len()).map_err(|_| EncodeError::TooManySamples)?;
    check_rows(spec, samples)?;
    let growth = &spec.max_deviation_growth;
    if growth.first().is_some_and(|g| g.0 != 0)
        || growth.iter().any(|g| u16::try_from(g.0).is_err())
    {
        return Err(EncodeError::GrowthLimit);
    }
    let estimator = checked_estimator(spec, samples)?;
    check_residual(spec, &estimator)?;
    let mut bytes = alloc::vec![0u8; HEADER_LEN];
    put_identity(&mut bytes, spec, samples, &estimator);
    put_supervision(&mut bytes, spec);
    put_trim(&mut bytes, &spec.control);
    put_load_header(&mut bytes, &spec.load);
    put_oil_header(&mut bytes, &spec.oil);
    put_body(&mut bytes, spec, &estimator);
    bytes.extend_from_slice(&[0; 4]);
    fix_crc(&mut bytes);
    MotionTable::parse(&bytes).map_err(EncodeError::Invalid)?;
    Ok(bytes)
}

/// The estimator's header fields and each Bezier segment's order, checked.
struct EstimatorHeader {
    kind: EstimatorKind,
    count: usize,
    window_samples: u16,
    map_actuators: u8,
    orders: Vec<u8>,
}

/// The nominal rows, the load points' and the oil points' counts, checked
/// against the samples.
fn check_rows(spec: &TableSpec, samples: u32) -> Result<(), EncodeError> {
    let rows = usize::try_from(nominal_count(samples, spec.nominal_stride))
        .map_err(|_| EncodeError::TooManySamples)?;
    if spec.nominal.len() != rows {
        return Err(EncodeError::NominalRows {
            expected: rows,
            actual: spec.nominal.len(),
        });
    }
    if spec.nominal_dp.len() != rows {
        return Err(EncodeError::NominalRows {
            expected: rows,
            actual: spec.nominal_dp.len(),
        });
    }
    let load = &spec.load;
    if load.points.is_empty()
        || load.points.len() > MAX_LOAD_POINTS
        || load.further.len() != load.points.len().saturating_sub(1)
        || load.further.iter().any(|p| {
            p.valve_commands.len() != spec.valve_commands.len() || p.nominal_dp.len() != rows
        })
    {
        return Err(EncodeError::LoadPoints);
    }
    let oil = &spec.oil;
    let (anchors, load_points) = (usize::from(oil.load_anchors), load.points.len());
    let stored_anchors = if oil.points.len() >= 2 { anchors } else { 0 };
    let oil_rows = crate::table::oil_row_count(rows, usize::from(oil.row_stride));
    if oil.points.is_empty()
        || oil.points.len() > MAX_OIL_POINTS
        || !(1..=load_points).contains(&anchors)
        || (anchors > 1
            && load_points
                .saturating_sub(1)
                .checked_rem(anchors.saturating_sub(1))
                != Some(0))
        || oil.row_stride == 0
        || oil.offsets.len() != stored_anchors
        || oil
            .offsets
            .iter()
            .any(|sets| sets.len() != oil.points.len() || sets.iter().any(|o| o.len() != oil_rows))
        || oil.drift.len()
            != if stored_anchors > 0 {
                oil.points.len()
            } else {
                0
            }
        || oil.drift.iter().any(|d| d.len() != oil_rows)
        || oil
            .drift
            .iter()
            .flatten()
            .flatten()
            .any(|v| v.0.unsigned_abs() > MAX_OIL_DRIFT.0.unsigned_abs())
    {
        return Err(EncodeError::OilPoints);
    }
    Ok(())
}

/// The residual windows: none for a Bezier table; for a pressure map none
/// or one per window, each within the map actuators.
fn check_residual(spec: &TableSpec, e: &EstimatorHeader) -> Result<(), EncodeError> {
    let windows = &spec.residual.windows;
    let ok = match e.kind {
        EstimatorKind::PaperBezier => {
            windows.is_empty()
                && spec.residual.limit_q8 == 0
                && spec.residual.limit_slopes == [0, 0]
        }
        EstimatorKind::PressureMap => {
            (windows.is_empty() || windows.len() == e.count)
                && windows.iter().all(|w| w.inside(e.map_actuators))
        }
    };
    if ok {
        Ok(())
    } else {
        Err(EncodeError::Residual)
    }
}

/// The estimator's segments or windows, checked.
fn checked_estimator(spec: &TableSpec, samples: u32) -> Result<EstimatorHeader, EncodeError> {
    let mut orders = Vec::new();
    let (kind, count, window_samples, map_actuators) = match &spec.estimator {
        EstimatorSpec::PaperBezier(segments) => {
            if segments.len() > MAX_SEGMENTS {
                return Err(EncodeError::TooManySegments);
            }
            for (k, seg) in segments.iter().enumerate() {
                let n = seg.control_points[0].len();
                if n == 0 || n > MAX_ORDER + 1 || seg.control_points.iter().any(|c| c.len() != n) {
                    return Err(EncodeError::ControlPoints { segment: k });
                }
                orders.push(
                    u8::try_from(n.saturating_sub(1))
                        .map_err(|_| EncodeError::ControlPoints { segment: k })?,
                );
            }
            (EstimatorKind::PaperBezier, segments.len(), 0u16, 0u8)
        }
        EstimatorSpec::PressureMap {
            window_samples,
            map_actuators,
            windows,
        } => {
            let expected = usize::try_from(window_count(samples, *window_samples))
                .map_err(|_| EncodeError::TooManySamples)?;
            if windows.len() != expected || expected > MAX_WINDOWS || *window_samples == 0 {
                return Err(EncodeError::Windows {
                    expected,
                    actual: windows.len(),
                });
            }
            let layout = WindowLayout::new(spec.observed_joints, *map_actuators);
            if let Some(window) = windows.iter().position(|w| !w.fits(&layout)) {
                return Err(EncodeError::WindowOutsideLayout { window });
            }
            (
                EstimatorKind::PressureMap,
                windows.len(),
                *window_samples,
                *map_actuators,
            )
        }
    };

    Ok(EstimatorHeader {
        kind,
        count,
        window_samples,
        map_actuators,
        orders,
    })
}

/// The header's identity, layout and estimator fields.
fn put_identity(bytes: &mut [u8], spec: &TableSpec, samples: u32, e: &EstimatorHeader) {
    let name = spec.name.as_bytes();
    put(bytes, 0, &MAGIC);
    put(bytes, offset::VERSION, &FORMAT_VERSION.to_le_bytes());
    put(
        bytes,
        offset::HEADER_LEN,
        &u16::try_from(HEADER_LEN).unwrap_or(0).to_le_bytes(),
    );
    put(bytes, offset::NAME, name);
    put(
        bytes,
        offset::TABLE_PERIOD,
        &spec.table_period_us.to_le_bytes(),
    );
    put(bytes, offset::SAMPLE_COUNT, &samples.to_le_bytes());
    put(
        bytes,
        offset::JOINT_COUNT,
        &[4, 4, u8::try_from(PRESSURE_CHANNELS).unwrap_or(0)],
    );
    put(bytes, offset::ESTIMATOR_KIND, &[e.kind.code()]);
    put(
        bytes,
        offset::ESTIMATOR_COUNT,
        &u16::try_from(e.count).unwrap_or(u16::MAX).to_le_bytes(),
    );
    put(
        bytes,
        offset::WINDOW_SAMPLES,
        &e.window_samples.to_le_bytes(),
    );
    put(bytes, offset::OBSERVED_JOINTS, &[spec.observed_joints]);
    put(bytes, offset::MAP_ACTUATORS, &[e.map_actuators]);
    put(
        bytes,
        offset::FILTER_ALPHA,
        &spec.filter_alpha_q16.to_le_bytes(),
    );
    put(
        bytes,
        offset::FILTER2_ALPHA,
        &spec.filter2_alpha_q16.to_le_bytes(),
    );
    put(bytes, offset::FINGERPRINT, &spec.fingerprint);
    put(
        bytes,
        offset::SLEW_REFERENCE_WINDOW,
        &spec.slew_reference_window.0.to_le_bytes(),
    );
    put(
        bytes,
        offset::TELESCOPE_REFERENCE_WINDOW,
        &spec.telescope_reference_window.0.to_le_bytes(),
    );
    put(
        bytes,
        offset::BAND_MASS,
        &spec.band_mass.raw().to_le_bytes(),
    );
    put(
        bytes,
        offset::VALVE_FULL_SCALE,
        &ValveCommand::FULL_SCALE.to_le_bytes(),
    );
    put(bytes, offset::JOINT_FRAC_BITS, &[16]);
    put(bytes, offset::PRESSURE_LSB, &1u32.to_le_bytes());
    put(
        bytes,
        offset::NOMINAL_STRIDE,
        &spec.nominal_stride.to_le_bytes(),
    );
    put(
        bytes,
        offset::DEVIATION_TICKS,
        &spec.deviation_ticks.to_le_bytes(),
    );
}

/// The supervision limits and the transducers' calibration.
fn put_supervision(bytes: &mut [u8], spec: &TableSpec) {
    let joints = |bytes: &mut [u8], at: usize, v: &[JointPos; JOINT_COUNT]| {
        for (j, p) in v.iter().enumerate() {
            put(
                bytes,
                at.saturating_add(4usize.saturating_mul(j)),
                &p.0.to_le_bytes(),
            );
        }
    };
    put(
        bytes,
        offset::RESIDUAL_LIMIT,
        &spec.residual.limit_q8.to_le_bytes(),
    );
    put(
        bytes,
        offset::RESIDUAL_LIMIT_SLOPES,
        &spec.residual.limit_slopes.map(|a| a.to_le_bytes()[0]),
    );
    joints(bytes, offset::INITIAL, &spec.initial);
    joints(bytes, offset::START_TOLERANCE, &spec.start_tolerance);
    joints(bytes, offset::MAX_DEVIATION, &spec.max_deviation);
    for (g, at) in spec
        .max_deviation_growth
        .iter()
        .skip(1)
        .zip((offset::MAX_DEVIATION_GROWTH..).step_by(2))
    {
        // within u16 (checked in `encode`)
        put(bytes, at, &u16::try_from(g.0).unwrap_or(0).to_le_bytes());
    }
    for (j, (lo, hi)) in spec.dp_allowed.iter().enumerate() {
        let at = 4usize.saturating_mul(j);
        put(
            bytes,
            offset::DP_MIN.saturating_add(at),
            &lo.0.to_le_bytes(),
        );
        put(
            bytes,
            offset::DP_MAX.saturating_add(at),
            &hi.0.to_le_bytes(),
        );
    }
    put(
        bytes,
        offset::SENSOR_ZERO,
        &spec.sensor.zero_counts.to_le_bytes(),
    );
    put_positioning(bytes, &spec.positioning);
    for (j, kappa) in spec.area_ratio_q15.iter().enumerate() {
        put(
            bytes,
            offset::AREA_RATIOS.saturating_add(j.saturating_mul(2)),
            &kappa.to_le_bytes(),
        );
    }
    put(
        bytes,
        offset::SENSOR_VALID_MIN,
        &spec.sensor.valid_min_counts.to_le_bytes(),
    );
    put(
        bytes,
        offset::SENSOR_VALID_MAX,
        &spec.sensor.valid_max_counts.to_le_bytes(),
    );
    put(
        bytes,
        offset::SENSOR_PA_PER_COUNT,
        &spec.sensor.pa_per_count_q16.to_le_bytes(),
    );
}

/// The control mode and, for a trim, its gains and bounds.
fn put_trim(bytes: &mut [u8], control: &ControlMode) {
    put(bytes, offset::CONTROL_MODE, &[control.code()]);
    if let Some(trim) = control.trim() {
        for (j, (gain, authority)) in trim.gain.iter().zip(&trim.authority).enumerate() {
            put(
                bytes,
                offset::TRIM_GAIN.saturating_add(4usize.saturating_mul(j)),
                &gain.to_le_bytes(),
            );
            put(
                bytes,
                offset::TRIM_AUTHORITY.saturating_add(2usize.saturating_mul(j)),
                &authority.to_le_bytes(),
            );
        }
        put(
            bytes,
            offset::TRIM_SATURATION_TICKS,
            &trim.saturation_ticks.to_le_bytes(),
        );
    }
}

/// The load points' header fields.
fn put_load_header(bytes: &mut [u8], load: &LoadSpec) {
    put(
        bytes,
        offset::LOAD_POINT_COUNT,
        &[u8::try_from(load.points.len()).unwrap_or(0)],
    );
    for (i, m) in load.points.iter().enumerate() {
        put(
            bytes,
            offset::LOAD_POINTS.saturating_add(4usize.saturating_mul(i)),
            &m.raw().to_le_bytes(),
        );
    }
    put(
        bytes,
        offset::LOAD_RANGE_LOW,
        &load.range.0.raw().to_le_bytes(),
    );
    put(
        bytes,
        offset::LOAD_RANGE_HIGH,
        &load.range.1.raw().to_le_bytes(),
    );
    put(
        bytes,
        offset::REST_LOAD_BIAS,
        &load.rest_bias.raw().to_le_bytes(),
    );
    for (a, g) in load.rest_gain.iter().enumerate() {
        put(
            bytes,
            offset::REST_LOAD_GAIN.saturating_add(4usize.saturating_mul(a)),
            &g.to_le_bytes(),
        );
    }
}

/// The oil points' header fields.
fn put_oil_header(bytes: &mut [u8], oil: &OilSpec) {
    put(
        bytes,
        offset::OIL_POINT_COUNT,
        &[u8::try_from(oil.points.len()).unwrap_or(0)],
    );
    put(bytes, offset::OIL_LOAD_ANCHORS, &[oil.load_anchors]);
    put(bytes, offset::OIL_ROW_STRIDE, &[oil.row_stride]);
    for (i, t) in oil.points.iter().enumerate() {
        put(
            bytes,
            offset::OIL_POINTS.saturating_add(2usize.saturating_mul(i)),
            &celsius_i16(*t).to_le_bytes(),
        );
    }
    put(
        bytes,
        offset::OIL_RANGE_LOW,
        &celsius_i16(oil.range.0).to_le_bytes(),
    );
    put(
        bytes,
        offset::OIL_RANGE_HIGH,
        &celsius_i16(oil.range.1).to_le_bytes(),
    );
    put(
        bytes,
        offset::OIL_SENSOR_ZERO,
        &oil.sensor.zero_counts.to_le_bytes(),
    );
    put(
        bytes,
        offset::OIL_SENSOR_VALID_MIN,
        &oil.sensor.valid_min_counts.to_le_bytes(),
    );
    put(
        bytes,
        offset::OIL_SENSOR_VALID_MAX,
        &oil.sensor.valid_max_counts.to_le_bytes(),
    );
    put(
        bytes,
        offset::OIL_SENSOR_PER_COUNT,
        &oil.sensor.centi_per_count_q16.to_le_bytes(),
    );
}

/// Everything after the header but the CRC: valve commands, nominal rows,
/// the estimator, the further load points, the oil offsets and the
/// telescope's oil drift.
fn put_body(bytes: &mut Vec<u8>, spec: &TableSpec, e: &EstimatorHeader) {
    let (load, oil) = (&spec.load, &spec.oil);
    encode_commands(bytes, &spec.valve_commands);
    for row in &spec.nominal {
        for v in row {
            bytes.extend_from_slice(&v.0.to_le_bytes());
        }
    }
    for row in &spec.nominal_dp {
        for v in row {
            bytes.extend_from_slice(&v.0.to_le_bytes());
        }
    }
    match &spec.estimator {
        EstimatorSpec::PaperBezier(segments) => encode_segments(bytes, segments, &e.orders),
        EstimatorSpec::PressureMap { windows, .. } => {
            let layout = WindowLayout::new(spec.observed_joints, e.map_actuators);
            for w in windows {
                bytes.extend_from_slice(&w.to_bytes(&layout));
            }
        }
    }
    for point in &load.further {
        encode_commands(bytes, &point.valve_commands);
        for row in &point.nominal_dp {
            for v in row {
                bytes.extend_from_slice(&v.0.to_le_bytes());
            }
        }
    }
    for rows in oil.offsets.iter().flatten() {
        for row in rows {
            for v in row {
                bytes.extend_from_slice(&v.0.to_le_bytes());
            }
        }
    }
    for v in oil.drift.iter().flatten().flatten() {
        // (checked within ±MAX_OIL_DRIFT, an i16)
        let raw = i16::try_from(v.0).unwrap_or(0);
        bytes.extend_from_slice(&raw.to_le_bytes());
    }
    if let EstimatorSpec::PressureMap { windows, .. } = &spec.estimator {
        let columns = WindowLayout::new(spec.observed_joints, e.map_actuators);
        let columns = columns.column_actuators();
        let none = ResidualWindow::default();
        for k in 0..windows.len() {
            let w = spec.residual.windows.get(k).unwrap_or(&none);
            bytes.extend_from_slice(&w.to_bytes(columns));
        }
    }
}

/// A temperature as the table's i16 (saturated: the parser refuses one
/// beyond its bounds).
fn celsius_i16(t: Celsius) -> i16 {
    i16::try_from(t.raw()).unwrap_or(if t.raw() < 0 { i16::MIN } else { i16::MAX })
}

/// Appends valve command rows.
fn encode_commands(bytes: &mut Vec<u8>, rows: &[[ValveCommand; JOINT_COUNT]]) {
    for row in rows {
        for v in row {
            bytes.extend_from_slice(&v.raw().to_le_bytes());
        }
    }
}

/// Appends the Bezier segments (kind 1) in the order of FORMAT.md.
fn encode_segments(bytes: &mut Vec<u8>, segments: &[SegmentSpec], orders: &[u8]) {
    for (seg, order) in segments.iter().zip(orders) {
        bytes.extend_from_slice(&seg.start.to_le_bytes());
        bytes.extend_from_slice(&seg.end.to_le_bytes());
        bytes.extend_from_slice(&[seg.actuator, *order, 0, 0]);
        bytes.extend_from_slice(&seg.dp_low.0.to_le_bytes());
        bytes.extend_from_slice(&seg.dp_high.0.to_le_bytes());
        for joint in &seg.control_points {
            for p in joint {
                bytes.extend_from_slice(&p.0.to_le_bytes());
            }
        }
    }
}

impl WindowSpec {
    /// The window's bytes in `layout` (what [`MotionTable::window_bytes`]
    /// returns and [`estimate_map`](crate::estimator::estimate_map) reads):
    /// biases, gains row-major, domain lows, domain highs, prior weights
    /// row-major, rows and columns as [`WindowLayout`] says. Entries the
    /// layout does not store are left out ([`Self::fits`] says whether they
    /// are all zero).
    pub fn to_bytes(&self, layout: &WindowLayout) -> Vec<u8> {
        // the entries of `values` whose bit is set in `mask`
        fn stored<T: Copy>(values: &[T; JOINT_COUNT], mask: u8) -> impl Iterator<Item = T> + '_ {
            values
                .iter()
                .zip([1u8, 2, 4, 8])
                .filter(move |(_, bit)| mask & bit != 0)
                .map(|(v, _)| *v)
        }
        let mut words: Vec<i32> = stored(&self.bias, layout.joints()).map(|b| b.0).collect();
        for row in stored(&self.gains, layout.joints()) {
            words.extend(stored(&row, layout.actuators()));
        }
        words.extend(self.domain.iter().map(|(lo, _)| lo.0));
        words.extend(self.domain.iter().map(|(_, hi)| hi.0));
        for row in stored(&self.prior, layout.joints()) {
            words.extend(stored(&row, layout.joints()));
        }
        for row in stored(&self.load_gains, layout.joints()) {
            words.extend(stored(&row, layout.actuators()));
        }
        words.extend(stored(&self.load_bias, layout.joints()));
        words.into_iter().flat_map(i32::to_le_bytes).collect()
    }

    /// Whether every bias, gain, prior weight, load gain and load bias
    /// `layout` does not store is zero.
    pub fn fits(&self, layout: &WindowLayout) -> bool {
        let bits = [1u8, 2, 4, 8];
        (0..JOINT_COUNT).zip(bits).all(|(j, row)| {
            let row_stored = layout.joints() & row != 0;
            let at = |m: &[[i32; JOINT_COUNT]; JOINT_COUNT], k: usize| {
                m.get(j).and_then(|r| r.get(k)).copied().unwrap_or(0)
            };
            (row_stored
                || (self.bias.get(j).map_or(0, |b| b.0) == 0 && self.load_bias.get(j) == Some(&0)))
                && (0..JOINT_COUNT).zip(bits).all(|(k, column)| {
                    let gain_stored = row_stored && layout.actuators() & column != 0;
                    (gain_stored || (at(&self.gains, k) == 0 && at(&self.load_gains, k) == 0))
                        && (row_stored && layout.joints() & column != 0 || at(&self.prior, k) == 0)
                })
        })
    }
}

/// The positioning fields (FORMAT.md, offsets 328–419).
fn put_positioning(bytes: &mut [u8], p: &crate::PositioningParams) {
    put(bytes, offset::POSITIONING_PASSES, &[p.passes, 0]);
    put(
        bytes,
        offset::POSITIONING_TIP_THRESHOLD,
        &p.tip_threshold.to_le_bytes(),
    );
    for (j, per_rad) in p.tip_per_rad.iter().enumerate() {
        for (k, g) in per_rad.iter().enumerate() {
            put(
                bytes,
                offset::POSITIONING_TIP_PER_RAD
                    .saturating_add(j.saturating_mul(8))
                    .saturating_add(k.saturating_mul(4)),
                &g.to_le_bytes(),
            );
        }
    }
    put(
        bytes,
        offset::POSITIONING_SETTLE_TICKS,
        &p.settle_ticks.to_le_bytes(),
    );
    put(
        bytes,
        offset::POSITIONING_MIN_MOVE_TICKS,
        &p.min_move_ticks.to_le_bytes(),
    );
    for j in 0..JOINT_COUNT {
        let at = |base: usize, size: usize| base.saturating_add(j.saturating_mul(size));
        let tol = p.tolerance.get(j).copied().unwrap_or(0);
        let per_rad = p.ticks_per_rad.get(j).copied().unwrap_or(0);
        put(
            bytes,
            at(offset::POSITIONING_TOLERANCE, 2),
            &tol.to_le_bytes(),
        );
        put(
            bytes,
            at(offset::POSITIONING_TICKS_PER_RAD, 2),
            &per_rad.to_le_bytes(),
        );
        for (base, pairs) in [
            (offset::POSITIONING_COMMAND, &p.command),
            (offset::POSITIONING_EDGE, &p.edge),
        ] {
            for (k, c) in pairs.get(j).copied().unwrap_or([0; 2]).iter().enumerate() {
                put(
                    bytes,
                    at(base, 4).saturating_add(k.saturating_mul(2)),
                    &c.to_le_bytes(),
                );
            }
        }
    }
}
