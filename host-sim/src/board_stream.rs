//! The commissioning board's stream, decoded on the host: each tick's
//! record as the firmware logs it over defmt (`crane_firmware::log::record`:
//! `commissioning record ROW PHASE KIT×4 PRESSURE×8 OIL COMMAND×4`), read
//! from the raw defmt frames with `defmt-decoder` against the firmware's
//! ELF, then turned into a tracking session ([`tracking_log`]) that
//! `recording::write_tracking` writes as the simulator's are written
//! (`crane-sim recording import`).

use crane_core::commissioning::TrackingPlan;
use crane_core::{SensorCalibration, ValveCommand};
use defmt_decoder::{DecodeError, Table};

use crate::commissioning::kit_positions;
use crate::error::SimError;
use crate::sessions::{TrackingLog, TrackingTick};

/// The record line's prefix.
const RECORD: &str = "commissioning record ";

/// One commissioning tick as the board streamed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamRecord {
    /// The plan row played (or the next one).
    pub row: u32,
    /// The session's phase code: 0 waiting, 1 tracking, 2 finished, 3
    /// stopped.
    pub phase: u8,
    /// The kit's counts.
    pub kit: [u16; 4],
    /// The pressure channels' counts.
    pub pressures: [u16; 8],
    /// The oil transmitter's counts.
    pub oil: u16,
    /// The valve commands (raw Q15).
    pub commands: [i16; 4],
}

/// What a stream held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// The commissioning records, in order.
    pub records: Vec<StreamRecord>,
    /// The other log lines (boot, phase changes, costs).
    pub other_lines: usize,
}

/// The numbers of a record line after its prefix.
fn parse_record(text: &str) -> Option<StreamRecord> {
    let words: Vec<&str> = text.split(' ').collect();
    if words.len() != 19 {
        return None;
    }
    let u = |i: usize| words.get(i)?.parse::<u16>().ok();
    let i = |k: usize| words.get(k)?.parse::<i16>().ok();
    Some(StreamRecord {
        row: words.first()?.parse().ok()?,
        phase: words.get(1)?.parse().ok()?,
        kit: [u(2)?, u(3)?, u(4)?, u(5)?],
        pressures: [u(6)?, u(7)?, u(8)?, u(9)?, u(10)?, u(11)?, u(12)?, u(13)?],
        oil: u(14)?,
        commands: [i(15)?, i(16)?, i(17)?, i(18)?],
    })
}

/// Decodes the raw defmt `stream` with the defmt table of the firmware
/// `elf` that sent it.
pub fn decode(stream: &[u8], elf: &[u8]) -> Result<Decoded, SimError> {
    let table = Table::parse(elf)
        .map_err(|e| SimError::Invalid(format!("firmware ELF: {e}")))?
        .ok_or_else(|| {
            SimError::Invalid("firmware ELF: no defmt table (built without defmt?)".into())
        })?;
    let mut decoder = table.new_stream_decoder();
    decoder.received(stream);
    let mut out = Decoded::default();
    loop {
        match decoder.decode() {
            Ok(frame) => {
                let text = frame.display_message().to_string();
                match text.strip_prefix(RECORD) {
                    Some(rest) => out.records.push(parse_record(rest).ok_or_else(|| {
                        SimError::Invalid(format!(
                            "stream frame {}: a record line that does not parse: {text:?}",
                            out.records.len() + out.other_lines
                        ))
                    })?),
                    None => out.other_lines += 1,
                }
            }
            Err(DecodeError::UnexpectedEof) => break,
            Err(DecodeError::Malformed) => {
                return Err(SimError::Invalid(format!(
                    "stream: a malformed defmt frame after {} frames (another firmware's ELF, or bytes lost)",
                    out.records.len() + out.other_lines
                )))
            }
        }
    }
    Ok(out)
}

/// The tracking session the stream's `records` are, for `plan`: the
/// tracking ticks' kit counts and the positions they read, the pressures
/// through `calibration` and the commands; refused with one line if the
/// session did not track every row in order and finish.
pub fn tracking_log(
    records: &[StreamRecord],
    plan: &TrackingPlan<'_>,
    calibration: &SensorCalibration,
) -> Result<TrackingLog, SimError> {
    let tracked: Vec<&StreamRecord> = records.iter().filter(|r| r.phase == 1).collect();
    for (k, r) in tracked.iter().enumerate() {
        if r.row as usize != k {
            return Err(SimError::Invalid(format!(
                "stream: tracking record {k} is of row {} (rows dropped or repeated)",
                r.row
            )));
        }
    }
    match records.iter().find(|r| r.phase >= 2) {
        Some(r) if r.phase == 2 => {}
        Some(r) => {
            return Err(SimError::Invalid(format!(
                "stream: the session stopped at row {} of {}",
                r.row,
                plan.rows()
            )))
        }
        None => {
            return Err(SimError::Invalid(format!(
                "stream: cut short after {} of {} rows (no finished record)",
                tracked.len(),
                plan.rows()
            )))
        }
    }
    if tracked.len() != plan.rows() as usize {
        return Err(SimError::Invalid(format!(
            "stream: {} rows tracked, the plan has {}",
            tracked.len(),
            plan.rows()
        )));
    }
    Ok(TrackingLog {
        period_s: f64::from(plan.period_us()) * 1e-6,
        ticks: tracked
            .iter()
            .map(|r| TrackingTick {
                q: kit_positions(plan.kit(), &r.kit),
                kit_counts: r.kit,
                pressures: r
                    .pressures
                    .map(|c| f64::from(calibration.to_pascal(c).raw())),
                command: r.commands.map(|c| ValveCommand::from_raw(c).to_f64()),
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_line_parses_and_a_short_one_does_not() {
        let r = parse_record("7 1 1 2 3 4 10 11 12 13 14 15 16 17 900 -5 6 -32767 32767").unwrap();
        assert_eq!(r.row, 7);
        assert_eq!(r.kit, [1, 2, 3, 4]);
        assert_eq!(r.pressures, [10, 11, 12, 13, 14, 15, 16, 17]);
        assert_eq!((r.oil, r.commands), (900, [-5, 6, -32767, 32767]));
        assert_eq!(parse_record("7 1 1 2 3"), None);
        assert_eq!(
            parse_record("7 1 1 2 3 4 10 11 12 13 14 15 16 17 900 -5 6 -32767 x"),
            None
        );
    }
}
