//! Commissioning plays on QEMU (`commissioning-plays IN OUT`): the library
//! region holds a signed commissioning plan and, after it, a library image
//! of one table (`crane_core::commissioning::play_image_offset`); IN is a
//! batch of play vectors, one per play, each a vector header and its
//! commissioning input records (`crane_core::vector`: the kit's counts,
//! the transducers' and the panel's) from the key-on zeroing on. Each play
//! is one power-up of the board: a fresh `crane_firmware::play::Play` with
//! the table's controller as `play::enter` made it at boot (the signature
//! checks run once, as on the board). Each tick's output record goes to
//! OUT, and its play record to the defmt stream that `crane-sim recording
//! import-plays` decodes; the PWM duties and the power line are checked
//! against the output, and the tick's cost is logged.

use core::cell::Cell;

use crane_core::vector::{self, VectorHeader, COMMISSIONING_INPUT_LEN, HEADER_LEN, OUTPUT_LEN};
use crane_core::State;
use crane_firmware::commissioning::Separate;
use crane_firmware::library::{region, TRUSTED_KEYS};
use crane_firmware::play::{self, Play};
use semihosting::fs::File;
use semihosting::io::{Read, Write};

use super::{
    c_path, check_valve_outputs, commanded, elapsed, instructions, now, recorded_valves,
    start_clock, vector_panel, Cost, Failure,
};
use crate::vector_io::{VectorAdc, VectorInputs, VectorKit};

/// Reads a play's vector header, or `None` at the end of the batch.
fn next_header(input: &mut File) -> Result<Option<VectorHeader>, Failure> {
    let mut header = [0u8; HEADER_LEN];
    let mut got = 0;
    while got < HEADER_LEN {
        let rest = header.get_mut(got..).ok_or(Failure::Usage)?;
        let n = input.read(rest)?;
        if n == 0 {
            break;
        }
        got += n;
    }
    match got {
        0 => Ok(None),
        HEADER_LEN => Ok(Some(VectorHeader::decode(&header)?)),
        _ => Err(Failure::Vector(vector::VectorError::Truncated)),
    }
}

/// Every play of the batch IN on the table of the region's image, outputs
/// to OUT.
#[inline(never)]
pub fn plays_run(input_arg: &str, output_arg: &str) -> Result<(), Failure> {
    let (plan, controller) = play::enter(region(), TRUSTED_KEYS, true, 0).map_err(Failure::Play)?;
    let (mut in_buf, mut out_buf) = ([0u8; 256], [0u8; 256]);
    let mut input = File::open(c_path(input_arg, &mut in_buf)?)?;
    let mut output = File::create(c_path(output_arg, &mut out_buf)?)?;
    defmt::info!(
        "commissioning plays: table {=str} of plan fingerprint {=[u8]:02x}, {=u32} us",
        controller.table().name(),
        plan.fingerprint(),
        controller.period_us()
    );
    let calib = start_clock();
    let (mut running, mut all) = (Cost::default(), Cost::default());
    let mut plays = 0u32;
    let mut record = [0u8; COMMISSIONING_INPUT_LEN];
    while let Some(header) = next_header(&mut input)? {
        if header.period_us != controller.period_us() {
            return Err(Failure::CommissioningPeriod {
                plan_us: controller.period_us(),
                vector_us: header.period_us,
            });
        }
        let inputs = VectorInputs::default();
        let kit = Cell::new([0u16; 4]);
        let duties = [Cell::new(0u16), Cell::new(0), Cell::new(0), Cell::new(0)];
        let power = Cell::new(true);
        // a power-up: zeroing, then the table from its first tick
        let mut board = Play::new(
            plan,
            controller.clone(),
            Separate {
                kit: VectorKit(&kit),
                adc: VectorAdc(&inputs),
            },
            vector_panel(&inputs),
            recorded_valves(&duties, &power)?,
        );
        for tick in 0..header.ticks {
            input.read_exact(&mut record)?;
            inputs.load_commissioning(&kit, &record)?;
            let t0 = now();
            let r = board.tick();
            let cost = elapsed(t0);
            crane_firmware::log::play_record(&r);
            all.add(cost);
            if r.output.status.state == State::Running {
                running.add(cost);
            }
            check_valve_outputs(tick, &duties, &power, commanded(&r.output))?;
            let out: [u8; OUTPUT_LEN] = vector::encode_output(&r.output);
            output.write_all(&out)?;
        }
        plays += 1;
    }
    defmt::info!(
        "commissioning plays: {=u32} plays, {=u32} ticks",
        plays,
        all.ticks
    );
    defmt::info!(
        "play tick cost: Play::tick {=u64} instructions mean, {=u64} max over {=u32} running ticks; {=u64} max over all {=u32} ticks",
        instructions(running.mean(), calib),
        instructions(running.max, calib),
        running.ticks,
        instructions(all.max, calib),
        all.ticks
    );
    Ok(())
}
