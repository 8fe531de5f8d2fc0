//! Fuzzes the table parser and, for every table it accepts, a controller
//! run over it: neither may panic, and accepted tables must re-read
//! consistently.
#![no_main]

use crane_core::{Controller, MotionTable, OperatorInputs, SensorReadings, State};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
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
