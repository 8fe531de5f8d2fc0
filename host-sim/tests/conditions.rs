//! Operating conditions on the simulated crane, checked against
//! independent facts: the oil's viscosity against the ISO VG 46 chart
//! value, continuity of the pump's flow when it is shared, laminar leakage
//! against viscosity, and scenario changes and transducer faults that act
//! from their tick and not before.

use crane_motions::crane::Crane;
use crane_sim::params::{Oil, PlantParams};
use crane_sim::replays::replay::{replay, Scenario, SensorFault, SensorFaultKind};
use crane_sim::replays::scenario::ScenarioFile;
use crane_sim::sim::conditions::{oil_at, viscosity_mm2_s, Conditions};
use crane_sim::sim::cranes::{self, SimCrane};
use crane_sim::sim::plant::{Plant, DEFAULT_DT};

fn lab() -> SimCrane {
    cranes::build("lab", &PlantParams::default_lab(), &Crane::umea_lab()).unwrap()
}

fn lab_oil() -> Oil {
    lab().params.oil.expect("the lab crane states its oil")
}

/// A committed library table, its signature verified.
fn library(name: &str) -> Vec<u8> {
    crane_sim::build::signing::read_table(std::path::Path::new(&format!(
        "{}/../motions/library/{name}.bin",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap()
}

#[test]
fn the_oil_follows_astm_d341_through_its_datasheet_points() {
    let oil = lab_oil();
    // the line passes through the two values it is built from
    assert!((viscosity_mm2_s(&oil, 40.0) - 46.0).abs() < 1e-9);
    assert!((viscosity_mm2_s(&oil, 100.0) - 6.8).abs() < 1e-9);
    // ISO VG 46 with a viscosity index of 100 reads about 135 mm²/s at
    // 20 °C on the ASTM D341 chart (and 15 at 70 °C): within 5%
    let cold = viscosity_mm2_s(&oil, 20.0);
    assert!((cold / 135.0 - 1.0).abs() < 0.05, "{cold}");
    let hot = viscosity_mm2_s(&oil, 70.0);
    assert!((hot / 15.0 - 1.0).abs() < 0.05, "{hot}");
    // at the reference temperature nothing changes
    let f = oil_at(&oil, oil.reference_temperature_c);
    for v in [f.bulk_modulus, f.density, f.viscous_friction, f.leakage] {
        assert!((v - 1.0).abs() < 1e-12, "{f:?}");
    }
    // hot oil is softer, thinner and leaks more; cold the other way
    let (h, c) = (oil_at(&oil, 70.0), oil_at(&oil, 20.0));
    assert!(h.bulk_modulus < 1.0 && h.viscous_friction < 1.0 && h.leakage > 1.0);
    assert!(c.bulk_modulus > 1.0 && c.viscous_friction > 1.0 && c.leakage < 1.0);
    // from 20 to 70 °C the bulk modulus falls by exp(−0.0055·50) = 0.760
    assert!((h.bulk_modulus / c.bulk_modulus - 0.7596).abs() < 1e-3);
}

#[test]
fn conditions_change_the_plant_file_as_stated() {
    let base = lab().params;
    let hot = Conditions {
        oil_temperature_c: Some(70.0),
        ..Conditions::default()
    }
    .apply(&base, "")
    .unwrap();
    let f = oil_at(&lab_oil(), 70.0);
    assert!(
        (hot.fluid.bulk_modulus_pa / base.fluid.bulk_modulus_pa - f.bulk_modulus).abs() < 1e-12
    );
    assert!((hot.valves.leakage_m3_s_pa / base.valves.leakage_m3_s_pa - f.leakage).abs() < 1e-9);
    let worn = Conditions {
        leakage_factor: Some(100.0),
        payload_kg: Some(300.0),
        pump_flow_l_min: Some(60.0),
        ..Conditions::default()
    }
    .apply(&base, "")
    .unwrap();
    assert!((worn.valves.leakage_m3_s_pa / base.valves.leakage_m3_s_pa - 100.0).abs() < 1e-9);
    assert_eq!(worn.payload_kg, 300.0);
    assert_eq!(worn.supply.pump_flow_m3_s, Some(0.001));
    // a crane without an [oil] section refuses a temperature, naming it
    let mut no_oil = base.clone();
    no_oil.oil = None;
    let e = Conditions {
        oil_temperature_c: Some(60.0),
        ..Conditions::default()
    }
    .apply(&no_oil, "change[0].")
    .unwrap_err();
    assert_eq!(e.field, "change[0].oil_temperature_c");
    // leakage beyond what the plant file allows is refused as a whole crane
    let e = Conditions {
        leakage_factor: Some(1000.0),
        ..Conditions::default()
    }
    .apply(&base, "")
    .unwrap_err();
    assert!(e.reason.contains("valves.leakage_m3_s_pa"), "{e:?}");
}

/// The inner boom raised at full command from a mid-range pose: piston
/// speed over 1.2 … 1.7 s, once the start's pressure transient has settled
/// (a starved pump fills the chambers slowly) [m/s], and its piston area
/// [m²].
fn raising_speed(plant: &Plant) -> (f64, f64) {
    let q0 = [0.0, 0.4, -1.2, 0.5];
    let mut s = plant.at_rest(q0, 2e6);
    let act = plant.hydraulics.actuators[1];
    let dir = if act.geometry.at(q0[1]).1 > 0.0 {
        1.0
    } else {
        -1.0
    };
    let cmd = [0.0, dir, 0.0, 0.0];
    plant.advance(&mut s, &cmd, 1.2, DEFAULT_DT).unwrap();
    let start = act.geometry.at(s.q[1]).0;
    plant.advance(&mut s, &cmd, 0.5, DEFAULT_DT).unwrap();
    (
        ((act.geometry.at(s.q[1]).0 - start) / 0.5).abs(),
        act.area_a,
    )
}

#[test]
fn a_limited_pump_delivers_its_flow_and_no_more() {
    let c = lab();
    let (free, area) = raising_speed(&c.plant);
    // an unlimited pump: the boom's cylinder takes its valve's flow
    let free_flow = free * area;
    for fraction in [0.3, 0.6] {
        let pump_l_min = fraction * free_flow * 60_000.0;
        let p = Conditions {
            pump_flow_l_min: Some(pump_l_min),
            ..Conditions::default()
        }
        .apply(&c.params, "")
        .unwrap();
        let plant = Plant::build(&p, &Crane::umea_lab(), &PlantParams::default_lab());
        let (speed, _) = raising_speed(&plant);
        // continuity: the piston side takes what the pump gives (the
        // rod side's leakage and the oil's compression are below 1%)
        let ratio = speed * area * 60_000.0 / pump_l_min;
        assert!(
            (ratio - 1.0).abs() < 0.02,
            "pump {pump_l_min:.1} L/min: ratio {ratio:.4}"
        );
    }
    // a pump above the demand changes nothing
    let p = Conditions {
        pump_flow_l_min: Some(2.0 * free_flow * 60_000.0),
        ..Conditions::default()
    }
    .apply(&c.params, "")
    .unwrap();
    let plant = Plant::build(&p, &Crane::umea_lab(), &PlantParams::default_lab());
    assert!((raising_speed(&plant).0 / free - 1.0).abs() < 1e-9);
}

#[test]
fn a_change_acts_from_its_tick_and_not_before() {
    let c = lab();
    // the pressure-residual rule off (its limit zeroed): it stops the run
    // 0.1–0.2 s after the log drops, and this test is about the plant
    let mut table = library("parabola");
    table[crane_core::table::offset::RESIDUAL_LIMIT..][..2].fill(0);
    crane_core::encode::fix_crc(&mut table);
    let crane = Crane::umea_lab();
    let nominal = PlantParams::default_lab();
    let text = "[[change]]\nat_s = 1.5\npayload_kg = 60.0\noil_temperature_c = 60.0\n";
    let mut resolved = ScenarioFile::from_toml_str(text, "drop.toml")
        .unwrap()
        .resolve("drop.toml", 0.01, 5.0, 7)
        .unwrap();
    let mut on = c.clone();
    resolved
        .put_on(&mut on, &crane, &nominal, DEFAULT_DT, "drop.toml")
        .unwrap();
    // no condition from the start: the plant is the lab crane's
    assert_eq!(on.params, c.params);
    let changed = replay(
        &table,
        &on.plant,
        &mut on.sensors(7),
        [0.0; 4],
        &resolved.scenario,
    )
    .unwrap();
    let plain = replay(
        &table,
        &c.plant,
        &mut c.sensors(7),
        [0.0; 4],
        &Scenario::NOMINAL,
    )
    .unwrap();
    let tick = 200 + 150;
    // the plant of a tick advances the state to the next one
    for k in 0..=tick {
        assert_eq!(
            changed.ticks[k].pressures, plain.ticks[k].pressures,
            "tick {k}"
        );
    }
    let later = &changed.ticks[tick + 5];
    assert_ne!(later.pressures, plain.ticks[tick + 5].pressures);
    // 52 kg less at the tip: the inner boom's lifting chamber pressure falls
    let k = tick + 20;
    let dp = |t: &crane_sim::replays::replay::Tick| t.pressures[2] - t.pressures[3];
    assert!(dp(&changed.ticks[k]).abs() < dp(&plain.ticks[k]).abs());
}

#[test]
fn a_zero_shift_and_a_gain_error_act_on_their_channel_from_their_tick() {
    let c = lab();
    let table = library("parabola");
    let at = 250;
    let run = |kind| {
        let mut s = Scenario::NOMINAL;
        s.sensor_faults.push(SensorFault {
            channel: 4,
            from_tick: at,
            kind,
        });
        replay(&table, &c.plant, &mut c.sensors(3), [0.0; 4], &s).unwrap()
    };
    let plain = replay(
        &table,
        &c.plant,
        &mut c.sensors(3),
        [0.0; 4],
        &Scenario::NOMINAL,
    )
    .unwrap();
    let shifted = run(SensorFaultKind::Offset { value_pa: 50e3 });
    let gained = run(SensorFaultKind::Gain { gain: 1.1 });
    let cal = crane_core::SensorCalibration::REFERENCE;
    let pa = |c: u16| cal.to_pascal(c).raw() as f64;
    // one count is 25 MPa / 3276 = 7.6 kPa: the shift and the gain agree
    // within one count on every tick while the controller has not acted on
    // them (an abort changes the valves, so the cranes part)
    let acting = |log: &crane_sim::replays::replay::ReplayLog| {
        log.ticks
            .iter()
            .position(|t| t.state == crane_core::State::Aborted)
            .unwrap_or(usize::MAX)
    };
    let end = (at + 200).min(acting(&shifted)).min(acting(&gained));
    assert!(
        end > at + 10,
        "the fault was acted on {} ticks in",
        end - at
    );
    for k in 0..end {
        let (p, s, g) = (&plain.ticks[k], &shifted.ticks[k], &gained.ticks[k]);
        for ch in 0..8 {
            if ch != 4 || k < at {
                assert_eq!(s.counts[ch], p.counts[ch], "tick {k} channel {ch}");
                assert_eq!(g.counts[ch], p.counts[ch], "tick {k} channel {ch}");
            }
        }
        if k >= at {
            let step = pa(1) - pa(0);
            assert!(
                (pa(s.counts[4]) - pa(p.counts[4]) - 50e3).abs() <= step,
                "tick {k}"
            );
            assert!(
                (pa(g.counts[4]) - 1.1 * pa(p.counts[4])).abs() <= step,
                "tick {k}"
            );
        }
    }
}
