//! Golden-vector records: the tick-by-tick inputs and outputs of
//! [`Controller::step`](crate::Controller::step) as fixed-size
//! little-endian byte records, so that a replay recorded on the host can be
//! played on the microcontroller (or under QEMU) and the outputs compared
//! bit for bit.
//!
//! A vector is two files:
//!
//! - the input file: a [`VectorHeader`] ([`HEADER_LEN`] bytes) followed by
//!   `ticks` input records of [`INPUT_LEN`] bytes;
//! - an output file: `ticks` output records of [`OUTPUT_LEN`] bytes, no
//!   header (written by the host as the expected outputs, and by the
//!   firmware as its actual outputs).
//!
//! Input record: the eight raw sensor readings as `u16` counts (channel 2i =
//! chamber A of actuator i, 2i + 1 = chamber B), the oil temperature
//! transmitter's `u16` counts, then one byte of operator
//! bits (bit 0 enable, 1 start, 2 stop, 3 reset, 4 slew reference switch
//! made; the other bits must be 0).
//!
//! Output record: the four valve commands as `i16` (Q15), the state (`u8`,
//! [`state_code`]), the table sample (`u32`), the estimate (`u8` present, `u8`
//! flags: bits 0–3 out of the fitted domain per joint, bits 4–7 not observed
//! per joint; four `i32` Q16.16 joints; all zero when absent) and the fault
//! (`u8` kind, [`fault_code`]; `u8` channel/actuator/joint; `u32` counts, ΔP
//! bits or deviation; all zero when absent).
//!
//! A commissioning vector (a tracking session of
//! [`commissioning`](crate::commissioning)) has the same header, then input
//! records of [`COMMISSIONING_INPUT_LEN`] bytes (the kit's four `u16` counts,
//! then an input record as above) and output records of
//! [`COMMISSIONING_OUTPUT_LEN`] bytes: the plan row (`u32`), the session's
//! phase code (`u8`: 0 waiting, 1 tracking, 2 finished, 3 stopped, 4 zeroing) and the
//! four valve commands as `i16`.

use crate::controller::{Fault, OperatorInputs, State, Status, StepOutput};
use crate::estimator::Estimate;
use crate::fixed::{JointPos, Pascal, ValveCommand};
use crate::sensor::{SensorReadings, PRESSURE_CHANNELS};
use crate::table::{padded_name, read_i16, read_i32, read_u16, read_u32, read_u8};
use crate::JOINT_COUNT;

/// Magic bytes at the start of an input file.
pub const MAGIC: [u8; 4] = *b"CGV2";
/// Length of the motion name field (as in the table header).
pub use crate::table::NAME_LEN;
/// Byte offsets of every field of the three records: the one description of
/// the layout, from which the encoders, the decoders and the lengths follow.
pub mod offset {
    /// The input file's header.
    pub mod header {
        /// [`MAGIC`](super::super::MAGIC), 4 bytes.
        pub const MAGIC: usize = 0;
        /// The motion name, NUL-padded, [`NAME_LEN`](super::super::NAME_LEN) bytes.
        pub const NAME: usize = 4;
        /// The controller period \[µs\], `u32`.
        pub const PERIOD_US: usize = 36;
        /// The number of input records, `u32`.
        pub const TICKS: usize = 40;
        /// The header's length.
        pub const END: usize = 44;
    }
    /// An input record.
    pub mod input {
        /// The eight sensor readings, `u16` counts each.
        pub const COUNTS: usize = 0;
        /// The oil temperature transmitter's counts, `u16`.
        pub const OIL_COUNTS: usize = 16;
        /// The operator bits, `u8`.
        pub const OPERATOR: usize = 18;
        /// The record's length.
        pub const END: usize = 19;
    }
    /// An output record.
    pub mod output {
        /// The four valve commands, `i16` each.
        pub const VALVES: usize = 0;
        /// The state code, `u8`.
        pub const STATE: usize = 8;
        /// The table sample, `u32`.
        pub const SAMPLE: usize = 9;
        /// 1 if an estimate follows, `u8`.
        pub const ESTIMATE_PRESENT: usize = 13;
        /// The estimate's flags, `u8` (out of domain, not observed).
        pub const ESTIMATE_FLAGS: usize = 14;
        /// The four joints, `i32` Q16.16 each.
        pub const ESTIMATE_JOINTS: usize = 15;
        /// The fault kind, `u8`.
        pub const FAULT_KIND: usize = 31;
        /// The fault's channel, actuator or joint, `u8`.
        pub const FAULT_INDEX: usize = 32;
        /// The fault's value, `u32`.
        pub const FAULT_VALUE: usize = 33;
        /// The record's length.
        pub const END: usize = 37;
    }
}

/// Bytes of the input file header.
pub const HEADER_LEN: usize = offset::header::END;
/// Bytes of one input record.
pub const INPUT_LEN: usize = offset::input::END;
/// Bytes of one output record.
pub const OUTPUT_LEN: usize = offset::output::END;

const OPERATOR_BITS: u8 = 0b11_1111;

/// A record could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum VectorError {
    /// The input file does not start with [`MAGIC`].
    BadMagic,
    /// The record or header is shorter than its fixed length.
    Truncated,
    /// The motion name is not NUL-padded UTF-8.
    BadName,
    /// The operator byte has bits set above bit 5.
    BadOperatorBits {
        /// The byte.
        bits: u8,
    },
    /// An output record holds a state or fault code that does not exist.
    BadCode {
        /// The code.
        code: u8,
    },
}

impl core::error::Error for VectorError {}

impl core::fmt::Display for VectorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            VectorError::BadMagic => write!(f, "not a golden-vector input file (bad magic)"),
            VectorError::Truncated => write!(f, "record shorter than its fixed length"),
            VectorError::BadName => write!(f, "motion name is not NUL-padded UTF-8"),
            VectorError::BadOperatorBits { bits } => {
                write!(f, "operator byte {bits:#04x} has bits set above bit 5")
            }
            VectorError::BadCode { code } => write!(f, "unknown state or fault code {code}"),
        }
    }
}

/// Header of an input file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VectorHeader {
    /// Motion name, NUL-padded (the table's name).
    pub name: [u8; NAME_LEN],
    /// Controller period \[µs\].
    pub period_us: u32,
    /// Number of input records that follow.
    pub ticks: u32,
}

impl VectorHeader {
    /// The motion name without its NUL padding.
    pub fn name(&self) -> Result<&str, VectorError> {
        padded_name(&self.name).ok_or(VectorError::BadName)
    }

    /// A header for `name`, cut to at most [`NAME_LEN`] bytes at a
    /// character boundary (so that the stored name is valid UTF-8 and
    /// decodes, as a table's name does).
    pub fn new(name: &str, period_us: u32, ticks: u32) -> VectorHeader {
        let mut field = [0u8; NAME_LEN];
        let end = (0..=name.len().min(NAME_LEN))
            .rev()
            .find(|&i| name.is_char_boundary(i))
            .unwrap_or(0);
        let kept = name.as_bytes().get(..end).unwrap_or(&[]);
        for (slot, b) in field.iter_mut().zip(kept) {
            *slot = *b;
        }
        VectorHeader {
            name: field,
            period_us,
            ticks,
        }
    }

    /// The header's bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        use offset::header as at;
        let mut out = [0u8; HEADER_LEN];
        put(&mut out, at::MAGIC, &MAGIC);
        put(&mut out, at::NAME, &self.name);
        put(&mut out, at::PERIOD_US, &self.period_us.to_le_bytes());
        put(&mut out, at::TICKS, &self.ticks.to_le_bytes());
        out
    }

    /// Decodes a header from the first [`HEADER_LEN`] bytes of `bytes`.
    pub fn decode(bytes: &[u8]) -> Result<VectorHeader, VectorError> {
        use offset::header as at;
        let magic = bytes
            .get(at::MAGIC..at::MAGIC.saturating_add(MAGIC.len()))
            .ok_or(VectorError::Truncated)?;
        if magic != MAGIC {
            return Err(VectorError::BadMagic);
        }
        let name: [u8; NAME_LEN] = bytes
            .get(at::NAME..at::NAME.saturating_add(NAME_LEN))
            .and_then(|s| s.try_into().ok())
            .ok_or(VectorError::Truncated)?;
        let header = VectorHeader {
            name,
            period_us: read_u32(bytes, at::PERIOD_US).ok_or(VectorError::Truncated)?,
            ticks: read_u32(bytes, at::TICKS).ok_or(VectorError::Truncated)?,
        };
        header.name()?;
        Ok(header)
    }
}

/// Writes `data` into `buf` at `at` (every record is sized by its
/// [`offset`] module to fit its fields; a field past the end is dropped).
fn put(buf: &mut [u8], at: usize, data: &[u8]) {
    if let Some(dst) = buf.get_mut(at..at.saturating_add(data.len())) {
        dst.copy_from_slice(data);
    }
}

/// The input record of one tick.
pub fn encode_input(readings: &SensorReadings, inputs: OperatorInputs) -> [u8; INPUT_LEN] {
    use offset::input as at;
    let mut out = [0u8; INPUT_LEN];
    for (c, k) in readings.counts.iter().zip((at::COUNTS..).step_by(2)) {
        put(&mut out, k, &c.to_le_bytes());
    }
    put(&mut out, at::OIL_COUNTS, &readings.oil_counts.to_le_bytes());
    put(&mut out, at::OPERATOR, &[operator_bits(inputs)]);
    out
}

/// The operator byte of an input record: bit 0 enable, 1 start, 2 stop,
/// 3 reset, 4 slew reference switch made, 5 telescope reference switch
/// made.
pub fn operator_bits(inputs: OperatorInputs) -> u8 {
    u8::from(inputs.enable)
        | u8::from(inputs.start) << 1
        | u8::from(inputs.stop) << 2
        | u8::from(inputs.reset) << 3
        | u8::from(inputs.slew_reference) << 4
        | u8::from(inputs.telescope_reference) << 5
}

/// Decodes an input record.
pub fn decode_input(bytes: &[u8]) -> Result<(SensorReadings, OperatorInputs), VectorError> {
    use offset::input as at;
    let mut counts = [0u16; PRESSURE_CHANNELS];
    for (slot, k) in counts.iter_mut().zip((at::COUNTS..).step_by(2)) {
        *slot = read_u16(bytes, k).ok_or(VectorError::Truncated)?;
    }
    let oil_counts = read_u16(bytes, at::OIL_COUNTS).ok_or(VectorError::Truncated)?;
    let bits = read_u8(bytes, at::OPERATOR).ok_or(VectorError::Truncated)?;
    if bits & !OPERATOR_BITS != 0 {
        return Err(VectorError::BadOperatorBits { bits });
    }
    let inputs = OperatorInputs {
        enable: bits & 1 != 0,
        start: bits & 2 != 0,
        stop: bits & 4 != 0,
        reset: bits & 8 != 0,
        slew_reference: bits & 16 != 0,
        telescope_reference: bits & 32 != 0,
    };
    Ok((SensorReadings { counts, oil_counts }, inputs))
}

/// Code of a state in an output record.
pub fn state_code(state: State) -> u8 {
    match state {
        State::Idle => 0,
        State::Armed => 1,
        State::Running => 2,
        State::Finished => 3,
        State::Aborted => 4,
        State::Positioning => 5,
    }
}

/// The state of a [`state_code`].
pub fn state_from_code(code: u8) -> Result<State, VectorError> {
    Ok(match code {
        0 => State::Idle,
        1 => State::Armed,
        2 => State::Running,
        3 => State::Finished,
        4 => State::Aborted,
        5 => State::Positioning,
        _ => return Err(VectorError::BadCode { code }),
    })
}

/// Kind code (1 … 24), index and value of a fault in an output record.
pub fn fault_code(fault: Fault) -> (u8, u8, u32) {
    match fault {
        Fault::SensorOutOfRange { channel, counts } => (1, channel, u32::from(counts)),
        Fault::PressureOutOfRange { actuator, dp } => {
            (2, actuator, u32::from_le_bytes(dp.0.to_le_bytes()))
        }
        Fault::DeviationExceeded { joint, deviation } => (3, joint, deviation),
        Fault::StartOutOfTolerance { joint, deviation } => (4, joint, deviation),
        Fault::OperatorStop => (5, 0, 0),
        Fault::DeadManReleased => (6, 0, 0),
        Fault::DeadlineMissed => (7, 0, 0),
        Fault::OutputFailed => (8, 0, 0),
        Fault::SensorStuck { channel } => (9, channel, 0),
        Fault::SensorJump { channel, counts } => (10, channel, u32::from(counts)),
        Fault::PressureOffBand { actuator } => (11, actuator, 0),
        Fault::SlewNotAtReference => (12, 0, 0),
        Fault::SlewReferenceMismatch { made } => (13, u8::from(made), 0),
        Fault::TrimSaturated { joint } => (14, joint, 0),
        Fault::PayloadOutOfRange { estimated } => {
            (15, 0, u32::from_le_bytes(estimated.raw().to_le_bytes()))
        }
        Fault::OilSensorOutOfRange { counts } => (16, 0, u32::from(counts)),
        Fault::OilTemperatureOutOfRange { measured } => {
            (17, 0, u32::from_le_bytes(measured.raw().to_le_bytes()))
        }
        Fault::NotZeroed => (18, 0, 0),
        Fault::ZeroOutOfRange { channel, counts } => (19, channel, u32::from(counts)),
        Fault::KitFollowingError { joint, deviation } => (20, joint, deviation),
        Fault::KitSensorOutOfRange { channel, counts } => (21, channel, u32::from(counts)),
        Fault::TelescopeNotAtReference => (22, 0, 0),
        Fault::DeviationGrew { joint, growth } => (23, joint, growth),
        Fault::PressureResidual { residual } => (24, 0, residual),
    }
}

/// The fault of a [`fault_code`] (kind 0: none).
pub fn fault_from_code(kind: u8, index: u8, value: u32) -> Result<Option<Fault>, VectorError> {
    Ok(Some(match kind {
        0 => return Ok(None),
        1 => Fault::SensorOutOfRange {
            channel: index,
            counts: u16::try_from(value).map_err(|_| VectorError::BadCode { code: kind })?,
        },
        2 => Fault::PressureOutOfRange {
            actuator: index,
            dp: Pascal(i32::from_le_bytes(value.to_le_bytes())),
        },
        3 => Fault::DeviationExceeded {
            joint: index,
            deviation: value,
        },
        4 => Fault::StartOutOfTolerance {
            joint: index,
            deviation: value,
        },
        5 => Fault::OperatorStop,
        6 => Fault::DeadManReleased,
        7 => Fault::DeadlineMissed,
        8 => Fault::OutputFailed,
        9 => Fault::SensorStuck { channel: index },
        10 => Fault::SensorJump {
            channel: index,
            counts: u16::try_from(value).map_err(|_| VectorError::BadCode { code: kind })?,
        },
        11 => Fault::PressureOffBand { actuator: index },
        12 => Fault::SlewNotAtReference,
        13 if index <= 1 => Fault::SlewReferenceMismatch { made: index == 1 },
        14 => Fault::TrimSaturated { joint: index },
        15 => Fault::PayloadOutOfRange {
            estimated: crate::fixed::Kilograms::from_raw(i32::from_le_bytes(value.to_le_bytes())),
        },
        16 => Fault::OilSensorOutOfRange {
            counts: u16::try_from(value).map_err(|_| VectorError::BadCode { code: kind })?,
        },
        18 => Fault::NotZeroed,
        19 => Fault::ZeroOutOfRange {
            channel: index,
            counts: u16::try_from(value).map_err(|_| VectorError::BadCode { code: kind })?,
        },
        20 => Fault::KitFollowingError {
            joint: index,
            deviation: value,
        },
        21 => Fault::KitSensorOutOfRange {
            channel: index,
            counts: u16::try_from(value).map_err(|_| VectorError::BadCode { code: kind })?,
        },
        22 => Fault::TelescopeNotAtReference,
        23 => Fault::DeviationGrew {
            joint: index,
            growth: value,
        },
        24 => Fault::PressureResidual { residual: value },
        17 => Fault::OilTemperatureOutOfRange {
            measured: crate::fixed::Celsius::from_raw(i32::from_le_bytes(value.to_le_bytes())),
        },
        code => return Err(VectorError::BadCode { code }),
    }))
}

/// The output record of one tick.
pub fn encode_output(output: &StepOutput) -> [u8; OUTPUT_LEN] {
    use offset::output as at;
    let mut out = [0u8; OUTPUT_LEN];
    for (v, k) in output.valves.iter().zip((at::VALVES..).step_by(2)) {
        put(&mut out, k, &v.raw().to_le_bytes());
    }
    let status = &output.status;
    put(&mut out, at::STATE, &[state_code(status.state)]);
    put(&mut out, at::SAMPLE, &status.sample.to_le_bytes());
    // an absent estimate leaves its fields zero
    if let Some(e) = status.estimate {
        put(&mut out, at::ESTIMATE_PRESENT, &[1]);
        let flags = (e.out_of_domain & 0x0f) | (e.unobserved << 4);
        put(&mut out, at::ESTIMATE_FLAGS, &[flags]);
        for (j, k) in e.joints.iter().zip((at::ESTIMATE_JOINTS..).step_by(4)) {
            put(&mut out, k, &j.0.to_le_bytes());
        }
    }
    let (kind, index, value) = status.fault.map_or((0, 0, 0), fault_code);
    put(&mut out, at::FAULT_KIND, &[kind]);
    put(&mut out, at::FAULT_INDEX, &[index]);
    put(&mut out, at::FAULT_VALUE, &value.to_le_bytes());
    out
}

/// Decodes an output record.
pub fn decode_output(bytes: &[u8]) -> Result<StepOutput, VectorError> {
    use offset::output as at;
    let t = VectorError::Truncated;
    let mut valves = [ValveCommand::NEUTRAL; JOINT_COUNT];
    for (slot, k) in valves.iter_mut().zip((at::VALVES..).step_by(2)) {
        *slot = ValveCommand::from_raw(read_i16(bytes, k).ok_or(t)?);
    }
    let state = state_from_code(read_u8(bytes, at::STATE).ok_or(t)?)?;
    let sample = read_u32(bytes, at::SAMPLE).ok_or(t)?;
    let estimate = match read_u8(bytes, at::ESTIMATE_PRESENT).ok_or(t)? {
        0 => None,
        1 => {
            let mut joints = [JointPos(0); JOINT_COUNT];
            for (slot, k) in joints.iter_mut().zip((at::ESTIMATE_JOINTS..).step_by(4)) {
                *slot = JointPos(read_i32(bytes, k).ok_or(t)?);
            }
            let flags = read_u8(bytes, at::ESTIMATE_FLAGS).ok_or(t)?;
            Some(Estimate {
                joints,
                out_of_domain: flags & 0x0f,
                unobserved: flags >> 4,
            })
        }
        code => return Err(VectorError::BadCode { code }),
    };
    let fault = fault_from_code(
        read_u8(bytes, at::FAULT_KIND).ok_or(t)?,
        read_u8(bytes, at::FAULT_INDEX).ok_or(t)?,
        read_u32(bytes, at::FAULT_VALUE).ok_or(t)?,
    )?;
    Ok(StepOutput {
        valves,
        status: Status {
            state,
            sample,
            estimate,
            fault,
        },
    })
}

/// Bytes of a commissioning input record: the kit's counts, then an input
/// record.
pub const COMMISSIONING_INPUT_LEN: usize = 2 * JOINT_COUNT + INPUT_LEN;

/// Bytes of a commissioning output record: row, phase code, commands.
pub const COMMISSIONING_OUTPUT_LEN: usize = 4 + 1 + 2 * JOINT_COUNT;

/// The commissioning input record of one tick.
pub fn encode_commissioning_input(
    kit: &[u16; JOINT_COUNT],
    readings: &SensorReadings,
    inputs: OperatorInputs,
) -> [u8; COMMISSIONING_INPUT_LEN] {
    let mut out = [0u8; COMMISSIONING_INPUT_LEN];
    for (c, k) in kit.iter().zip((0..).step_by(2)) {
        put(&mut out, k, &c.to_le_bytes());
    }
    put(&mut out, 2 * JOINT_COUNT, &encode_input(readings, inputs));
    out
}

/// Decodes a commissioning input record.
pub fn decode_commissioning_input(
    bytes: &[u8],
) -> Result<([u16; JOINT_COUNT], SensorReadings, OperatorInputs), VectorError> {
    let mut kit = [0u16; JOINT_COUNT];
    for (slot, k) in kit.iter_mut().zip((0..).step_by(2)) {
        *slot = read_u16(bytes, k).ok_or(VectorError::Truncated)?;
    }
    let (readings, inputs) =
        decode_input(bytes.get(2 * JOINT_COUNT..).ok_or(VectorError::Truncated)?)?;
    Ok((kit, readings, inputs))
}

/// The commissioning output record of one tick.
pub fn encode_commissioning_output(
    row: u32,
    phase: u8,
    commands: &[ValveCommand; JOINT_COUNT],
) -> [u8; COMMISSIONING_OUTPUT_LEN] {
    let mut out = [0u8; COMMISSIONING_OUTPUT_LEN];
    put(&mut out, 0, &row.to_le_bytes());
    put(&mut out, 4, &[phase]);
    for (c, k) in commands.iter().zip((5..).step_by(2)) {
        put(&mut out, k, &c.raw().to_le_bytes());
    }
    out
}

/// Decodes a commissioning output record: row, phase code, commands.
pub fn decode_commissioning_output(
    bytes: &[u8],
) -> Result<(u32, u8, [ValveCommand; JOINT_COUNT]), VectorError> {
    let row = read_u32(bytes, 0).ok_or(VectorError::Truncated)?;
    let phase = read_u8(bytes, 4).ok_or(VectorError::Truncated)?;
    let mut commands = [ValveCommand::NEUTRAL; JOINT_COUNT];
    for (slot, k) in commands.iter_mut().zip((5..).step_by(2)) {
        *slot = ValveCommand::from_raw(read_i16(bytes, k).ok_or(VectorError::Truncated)?);
    }
    Ok((row, phase, commands))
}
