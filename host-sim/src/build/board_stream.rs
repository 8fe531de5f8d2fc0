//! The commissioning board's stream, decoded on the host: each tick's
//! record as the firmware logs it over defmt (`crane_firmware::log::record`:
//! `commissioning record ROW PHASE KIT×4 PRESSURE×8 OIL COMMAND×4`, and
//! before a session's first tracking record `commissioning zero Q8×8`,
//! the key-on zeroing's averages), read
//! from the raw defmt frames with `defmt-decoder` against the firmware's
//! ELF, then turned into a tracking session ([`tracking_log`]) that
//! `recording::write_tracking` writes as the simulator's are written
//! (`crane-sim recording import`).

use crane_core::commissioning::{TrackingPlan, REST_TICKS};
use crane_core::ValveCommand;
use defmt_decoder::{DecodeError, Table};

use crate::build::commissioning::kit_positions;
use crate::build::sessions::{TrackingLog, TrackingTick};
use crate::error::SimError;

/// The record line's prefix.
const RECORD: &str = "commissioning record ";
/// The key-on zero line's prefix.
const ZERO: &str = "commissioning zero ";

use crane_core::commissioning::phase::{FINISHED, RESTING, STOPPED, TRACKING};

/// One commissioning tick as the board streamed it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamRecord {
    /// The plan row played (or the next one).
    pub row: u32,
    /// The session's phase code: 0 waiting, 1 tracking, 2 finished, 3
    /// stopped, 4 zeroing, 5 resting.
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
    /// The key-on zero lines (every channel's vented average, 1/256
    /// counts), each with the number of records before it.
    pub zeros: Vec<(usize, [u32; 8])>,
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

/// The numbers of a zero line after its prefix.
fn parse_zero(text: &str) -> Option<[u32; 8]> {
    let words: Vec<u32> = text
        .split(' ')
        .map(|w| w.parse().ok())
        .collect::<Option<_>>()?;
    words.try_into().ok()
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
                let frame_no = out.records.len() + out.zeros.len() + out.other_lines;
                let unparsed = |what: &str| {
                    SimError::Invalid(format!(
                        "stream frame {frame_no}: a {what} line that does not parse: {text:?}"
                    ))
                };
                if let Some(rest) = text.strip_prefix(RECORD) {
                    out.records
                        .push(parse_record(rest).ok_or_else(|| unparsed("record"))?);
                } else if let Some(rest) = text.strip_prefix(ZERO) {
                    let zero = parse_zero(rest).ok_or_else(|| unparsed("zero"))?;
                    out.zeros.push((out.records.len(), zero));
                } else {
                    out.other_lines += 1;
                }
            }
            Err(DecodeError::UnexpectedEof) => break,
            Err(DecodeError::Malformed) => {
                return Err(SimError::Invalid(format!(
                    "stream: a malformed defmt frame after {} frames (another firmware's ELF, or bytes lost)",
                    out.records.len() + out.zeros.len() + out.other_lines
                )))
            }
        }
    }
    Ok(out)
}

/// The tracking session the `stream` is, for `plan`: the key-on zero sent
/// with the session's first record, its rest ticks (phase 5,
/// `REST_TICKS` of them), its tracking ticks' kit counts and the positions
/// they read, the pressure counts and the commands; refused with one line
/// if the session did not rest, track every row in order and finish, or
/// its zero is not there.
pub fn tracking_log(stream: &Decoded, plan: &TrackingPlan<'_>) -> Result<TrackingLog, SimError> {
    let records = &stream.records;
    let invalid = |why: String| Err(SimError::Invalid(format!("stream: {why}")));
    let Some(first) = records
        .iter()
        .position(|r| r.phase == RESTING || r.phase == TRACKING)
    else {
        return invalid(format!(
            "cut short after 0 of {} rows (no session started: {} records)",
            plan.rows(),
            records.len()
        ));
    };
    let Some(&(_, key_on_zero_q8)) = stream.zeros.iter().find(|(at, _)| *at == first) else {
        return invalid(format!(
            "no key-on zero line with the session's first record (record {first}): capture from before start"
        ));
    };
    let rest: Vec<&StreamRecord> = records.iter().filter(|r| r.phase == RESTING).collect();
    let tracked: Vec<&StreamRecord> = records.iter().filter(|r| r.phase == TRACKING).collect();
    for (k, r) in tracked.iter().enumerate() {
        if r.row as usize != k {
            return invalid(format!(
                "tracking record {k} is of row {} (rows dropped or repeated)",
                r.row
            ));
        }
    }
    match records
        .iter()
        .find(|r| r.phase == FINISHED || r.phase == STOPPED)
    {
        Some(r) if r.phase == FINISHED => {}
        Some(r) => {
            return invalid(format!(
                "the session stopped at row {} of {}",
                r.row,
                plan.rows()
            ))
        }
        None => {
            return invalid(format!(
                "cut short after {} of {} rows (no finished record)",
                tracked.len(),
                plan.rows()
            ))
        }
    }
    if rest.len() != usize::from(REST_TICKS) {
        return invalid(format!(
            "{} rest records, a session rests {REST_TICKS} ticks before it tracks",
            rest.len()
        ));
    }
    if tracked.len() != plan.rows() as usize {
        return invalid(format!(
            "{} rows tracked, the plan has {}",
            tracked.len(),
            plan.rows()
        ));
    }
    let tick = |r: &&StreamRecord| TrackingTick {
        q: kit_positions(plan.kit(), &r.kit),
        kit_counts: r.kit,
        counts: r.pressures,
        command: r.commands.map(|c| ValveCommand::from_raw(c).to_f64()),
    };
    Ok(TrackingLog {
        period_s: f64::from(plan.period_us()) * 1e-6,
        key_on_zero_q8,
        rest: rest.iter().map(tick).collect(),
        ticks: tracked.iter().map(tick).collect(),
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
        assert_eq!(
            parse_zero("104960 1 2 3 4 5 6 4294967295"),
            Some([104960, 1, 2, 3, 4, 5, 6, u32::MAX])
        );
        assert_eq!(parse_zero("1 2 3 4 5 6 7"), None);
        assert_eq!(parse_zero("1 2 3 4 5 6 7 -8"), None);
    }
}
