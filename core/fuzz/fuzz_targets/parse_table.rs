//! Fuzzes the table parser and, for every table it accepts, a controller
//! run over it: neither may panic, and in every state but running the
//! valves stay neutral. The first input byte picks the mode: odd, the rest of the
//! input gets a correct CRC first, so that the semantic checks (field
//! ranges, the firmware's safety limits in `Controller::new`) are fuzzed
//! too instead of stopping at the checksum; even, the rest is parsed as is.
#![no_main]

use crane_core::{Controller, MotionTable, OperatorInputs, SensorReadings, State};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((mode, rest)) = input.split_first() else {
        return;
    };
    let mut owned = rest.to_vec();
    if mode & 1 == 1 {
        crane_core::encode::fix_crc(&mut owned);
    }
    let data = owned.as_slice();
    let Ok(table) = MotionTable::parse(data) else {
        return;
    };
    let samples = table.header().sample_count;
    for k in 0..samples.min(64) {
        let _ = table.valve_commands(k);
        let _ = table.nominal_row(k);
    }
    let Ok(mut c) = Controller::new(table, 10_000.min(table_period(data))) else {
        return;
    };
    let r = SensorReadings { counts: [1000; 8] };
    let enable = OperatorInputs { enable: true, ..OperatorInputs::default() };
    c.step(&r, enable);
    c.step(&r, OperatorInputs { start: true, ..enable });
    for _ in 0..200 {
        let out = c.step(&r, enable);
        if out.status.state != State::Running {
            assert!(out.valves.iter().all(|v| v.raw() == 0));
        }
    }
});

fn table_period(data: &[u8]) -> u32 {
    data.get(40..44)
        .and_then(|b| b.try_into().ok())
        .map(u32::from_le_bytes)
        .unwrap_or(10_000)
}
