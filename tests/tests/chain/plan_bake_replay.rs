//! Whole chain in the paper's protocol: plan → record on the lab crane with
//! encoders and calibrate the estimator on seeded perturbed runs → replay
//! the table open loop through crane-core on the lab crane. Checks against
//! independent facts: a replay on the recording crane from the recording
//! start reproduces the recording; the pressure map beats the trivial
//! estimate (the table's nominal positions) on runs the calibration never
//! saw; the estimate at rest measures a start offset; baking is
//! deterministic; the MCAP log is complete and readable.

use crane_core::State;
use crane_motions::crane::Crane;
use crane_motions::spec::MotionSpec;
use crane_sim::build::bake::{BakeSettings, Baked, EstimatorChoice};
use crane_sim::params::PlantParams;
use crane_sim::replays::mcap_log::{count_messages, write_mcap, TOPICS};
use crane_sim::replays::replay::{metrics, replay, ReplayLog, Scenario};
use crane_sim::sim::cranes::{self, SimCrane};
use crane_sim::sim::plant::Plant;
use crane_sim::sim::sim_sessions::bake;
use crane_sim::studies::estimation::{held_out, start_error};
use crane_sim::studies::experiments::per_revolution;
use crane_tests::spec;

struct Setup {
    nominal: Plant,
    lab: SimCrane,
}

fn setup() -> Setup {
    let params = PlantParams::default_lab();
    let crane = Crane::umea_lab();
    Setup {
        nominal: Plant::new(&params, &crane),
        lab: cranes::build("lab", &params, &crane).unwrap(),
    }
}

fn baked(s: &Setup, name: &str, settings: &BakeSettings) -> Baked {
    let spec = MotionSpec::from_file(&spec(name)).unwrap();
    bake(&spec, &s.nominal, &s.lab, settings, [0; 16]).unwrap()
}

fn replay_on(crane: &SimCrane, table: &[u8], noise_seed: u64) -> ReplayLog {
    let mut sensors = crane.sensors(noise_seed);
    replay(
        table,
        &crane.plant,
        &mut sensors,
        [0.0; 4],
        &Scenario::NOMINAL,
    )
    .unwrap()
}

/// `table` with its deviation-growth limits zeroed (that rule off) and its
/// CRC fixed: what the other rules do alone.
fn without_growth_rule(table: &[u8]) -> Vec<u8> {
    let mut t = table.to_vec();
    t[crane_core::table::offset::MAX_DEVIATION_GROWTH..][..6].fill(0);
    crane_core::encode::fix_crc(&mut t);
    t
}

/// `table` with the pressure-residual rule off (its limit zeroed; the
/// CRC redone, the signature trailer not: the replays take bare tables).
fn without_residual_rule(table: &[u8]) -> Vec<u8> {
    let mut t = table.to_vec();
    t[crane_core::table::offset::RESIDUAL_LIMIT..][..2].fill(0);
    crane_core::encode::fix_crc(&mut t);
    t
}

/// The replay ticks at 10%, 40% and 75% of `b`'s motion, with the share:
/// when the sensor-fault tests inject their fault.
fn fault_ticks(b: &Baked) -> [(f64, usize); 3] {
    let samples = b.plan.trajectory.t.len();
    [0.1, 0.4, 0.75].map(|share| {
        (
            share,
            Scenario::NOMINAL.start_at + (share * samples as f64) as usize,
        )
    })
}

/// `table` replayed on the lab crane from its nominal start with one
/// sensor fault from `from_tick` on.
fn with_sensor_fault(
    s: &Setup,
    table: &[u8],
    channel: usize,
    from_tick: usize,
    kind: crane_sim::replays::replay::SensorFaultKind,
    seed: u64,
) -> ReplayLog {
    let scenario = Scenario {
        sensor_faults: vec![crane_sim::replays::replay::SensorFault {
            channel,
            from_tick,
            kind,
        }],
        ..Scenario::NOMINAL
    };
    let mut sensors = s.lab.sensors(seed);
    replay(table, &s.lab.plant, &mut sensors, [0.0; 4], &scenario).unwrap()
}

/// `table` replayed on the lab crane from its nominal start with `valve`
/// faulty from the start.
fn with_valve_fault(
    s: &Setup,
    table: &[u8],
    valve: usize,
    kind: crane_sim::replays::replay::ValveFaultKind,
    seed: u64,
) -> ReplayLog {
    let scenario = Scenario {
        valve_faults: vec![crane_sim::replays::replay::ValveFault {
            valve,
            from_tick: Scenario::NOMINAL.start_at,
            kind,
        }],
        ..Scenario::NOMINAL
    };
    let mut sensors = s.lab.sensors(seed);
    replay(table, &s.lab.plant, &mut sensors, [0.0; 4], &scenario).unwrap()
}

#[test]
fn baking_twice_gives_identical_bytes() {
    let s = setup();
    let a = baked(&s, "parabola", &BakeSettings::default());
    let b = baked(&s, "parabola", &BakeSettings::default());
    assert_eq!(a.table, b.table);
}

#[test]
fn parabola_replay_reproduces_the_recording_and_the_map_beats_the_baseline() {
    let s = setup();
    let baked = baked(&s, "parabola", &BakeSettings::default());
    // on the crane it was recorded on, from the recording's start, the
    // open-loop replay follows the closed-loop recording: the joints stay
    // within the recording's own tracking error of the plan (+ 3 mrad of
    // sensor-noise-free ADC and spool-quantization effects)
    let log = replay_on(&s.lab, &baked.table, 11);
    assert_eq!(log.final_state, State::Finished, "{:?}", log.events);
    let m = metrics(&log);
    for j in 1..4 {
        assert!(
            m.joint_max[j] <= baked.tracking_max[j] + 3e-3,
            "joint {j}: {} vs {}",
            m.joint_max[j],
            baked.tracking_max[j]
        );
    }
    // held-out runs (seeds the calibration never used): the estimate is at
    // least twice as close to the crane as the nominal positions on every
    // observed joint, and the slew, which neither the pressures nor a
    // switch's edges measure, is reported at its nominal position
    let a = held_out(&baked.table, &s.lab, 8, 0.02).unwrap();
    let observed = crane_core::MotionTable::parse(&baked.table)
        .unwrap()
        .header()
        .observed_joints;
    assert_eq!(observed & 0b0110, 0b0110, "the booms are observed");
    // (the telescope, not observed by the pressures of a table of several
    // load points, is measured by its reference switch's edges,
    // core/FORMAT.md "The telescope reference switch", and must beat its
    // baseline as the booms do)
    for j in 0..4 {
        if observed & (1 << j) != 0 || j == 3 {
            assert!(
                a.estimate_rms[j] <= 0.5 * a.baseline_rms[j],
                "joint {j}: estimate {} vs nominal {}",
                a.estimate_rms[j],
                a.baseline_rms[j]
            );
        } else {
            // the controller's Q16 interpolation of the nominal rows
            // against the host's f64 one: within one Q16 step
            assert!((a.estimate_rms[j] - a.baseline_rms[j]).abs() < 2f64.powi(-16));
        }
    }
    // MCAP complete and readable
    let dir = std::env::temp_dir().join(format!("crane-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("parabola.mcap");
    write_mcap(&log, &path).unwrap();
    let counts = count_messages(&path).unwrap();
    for topic in TOPICS {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "{topic} empty: {counts:?}"
        );
    }
    assert_eq!(counts["/joints/true"], log.ticks.len());
    assert_eq!(counts["/events"], log.events.len());
}

#[test]
fn the_estimate_at_rest_measures_a_start_offset() {
    let s = setup();
    let baked = baked(&s, "parabola", &BakeSettings::default());
    // 0.05 rad on the inner boom is 2.5 times the calibration's ±0.02 … 0.03
    // starts; the rest map still measures it: the nominal positions would
    // be 0.05 off
    let e = start_error(&baked.table, &s.lab, 1, 0.05).unwrap();
    assert!(e[1] < 0.01, "{e:?}");
    let e = start_error(&baked.table, &s.lab, 2, -0.05).unwrap();
    assert!(e[2] < 0.01, "{e:?}");
}

#[test]
fn the_paper_estimator_is_selectable() {
    let s = setup();
    let settings = BakeSettings {
        estimator: EstimatorChoice::PaperBezier,
        ..BakeSettings::default()
    };
    let baked = baked(&s, "parabola", &settings);
    let t = crane_core::MotionTable::parse(&baked.table).unwrap();
    assert_eq!(
        t.header().estimator,
        crane_core::table::EstimatorKind::PaperBezier
    );
    assert!(!t.segments().is_empty());
    let log = replay_on(&s.lab, &baked.table, 5);
    assert!(log.ticks.iter().any(|t| t.estimate.is_some()));
}

#[test]
fn circle_drift_stays_bounded_and_the_unreplanned_motion_diverges() {
    let s = setup();
    let b = baked(&s, "circle", &BakeSettings::default());
    let log = replay_on(&s.lab, &b.table, 7);
    assert_eq!(log.final_state, State::Finished, "{:?}", log.events);
    let revs = per_revolution(&log, &b.plan);
    assert_eq!(revs.len(), 3);
    // bounded: no revolution above 150 mm, and the last revolution is not
    // an exponential blow-up of the first
    for (max, _) in &revs {
        assert!(*max < 0.15, "{revs:?}");
    }
    assert!(revs[2].0 < 3.0 * revs[0].0, "{revs:?}");

    let mut no_rest = MotionSpec::from_file(&spec("circle")).unwrap();
    no_rest.motion.start_from_rest = false;
    // at speed from the first sample: time-optimal with free ends (the
    // jerk-limited profile is rest to rest)
    no_rest.profile.method = crane_motions::spec::ProfileMethod::Toppra;
    let settings = BakeSettings {
        start_moving: true,
        estimator: EstimatorChoice::PaperBezier,
        ..BakeSettings::default()
    };
    let b_nr = bake(&no_rest, &s.nominal, &s.lab, &settings, [0; 16]).unwrap();
    let log_nr = replay_on(&s.lab, &b_nr.table, 7);
    // the recorded signal assumes a moving crane; from rest the start check
    // refuses it or the supervisor sees the motion leave the plan within the
    // first revolution
    assert_eq!(log_nr.final_state, State::Aborted, "{:?}", log_nr.events);
    let abort = log_nr.abort_t_s.unwrap() - 2.0; // after 2 s armed at rest
    assert!(abort < b.plan.cycle_time_s.unwrap(), "{abort}");
}

/// A dead valve: the parabola's outer-boom valve dies at start; the
/// supervision (the expected-ΔP band, before the deviation limit can)
/// aborts within 1.5 s of motion, long before the table's end, and a
/// healthy run of the same table is not stopped.
#[test]
fn a_dead_valve_is_caught_within_a_second_and_a_half() {
    let s = setup();
    let b = baked(&s, "parabola", &BakeSettings::default());
    let log = with_valve_fault(
        &s,
        &b.table,
        2,
        crane_sim::replays::replay::ValveFaultKind::Dead,
        3,
    );
    assert_eq!(log.final_state, State::Aborted, "{:?}", log.events);
    let after_start = log.abort_t_s.unwrap() - 2.0;
    assert!(after_start < 1.5, "{after_start}");
    let ok = replay_on(&s.lab, &b.table, 3);
    assert_eq!(ok.final_state, State::Finished, "{:?}", ok.events);
}

/// The deviation-growth rule (FORMAT.md): the parabola's outer-boom valve
/// weak from the start (its spool following 85% of the command, as in the
/// campaign). The boom falls behind, its deviation from the plan grows
/// past the bake's growth limit and the run is stopped (`DeviationGrew`)
/// with the tip within the 0.15 m a stop must keep. Without the growth
/// rule (the table's growth limits zeroed) only the band and the
/// deviation limit are left: they stop the same run later and farther off
/// the plan (0.16 m in the campaign before the rule existed). The
/// pressure-residual rule, which stops this run earlier, is turned off to
/// judge the growth rule alone.
#[test]
fn a_weak_valve_is_caught_by_the_deviation_growth() {
    let s = setup();
    let mut b = baked(&s, "parabola", &BakeSettings::default());
    b.table = without_residual_rule(&b.table);
    let weak = |table: &[u8]| {
        with_valve_fault(
            &s,
            table,
            2,
            crane_sim::replays::replay::ValveFaultKind::Weak { gain: 0.85 },
            3,
        )
    };
    let log = weak(&b.table);
    assert_eq!(
        log.fault.as_deref(),
        Some("DeviationGrew"),
        "{:?}",
        log.events
    );
    let tip = metrics(&log).tip_max_m;
    assert!(tip <= 0.15, "tip {tip:.3} m off");
    let late = weak(&without_growth_rule(&b.table));
    assert_ne!(late.fault.as_deref(), Some("DeviationGrew"));
    assert!(
        late.abort_t_s.is_none_or(|t| t > log.abort_t_s.unwrap()),
        "{:?}",
        late.events
    );
    assert!(metrics(&late).tip_max_m > tip);
}

/// The expected-ΔP bands cover a heavy crane whose booms start near a
/// corner of the ±0.02 start box: the circle at the rated 220 kg in 70 °C
/// oil, from the starts of the campaign's nominal runs 58, 67, 72 and 73
/// at that corner of the envelope (q2 +0.016 … +0.020 with the telescope
/// +0.017 … +0.020 out), finishes every time. With band runs drawn within
/// the box alone, all four left the outer boom's band (`PressureOffBand`);
/// the bake now puts four band runs at the booms' corners at the heaviest
/// load point (`calibrate::band_run`).
#[test]
fn a_heavy_crane_started_at_the_booms_corner_stays_in_its_band() {
    use crane_sim::sim::conditions::Conditions;
    let s = setup();
    let b = baked(&s, "circle", &BakeSettings::default());
    let params = PlantParams::default_lab();
    let hot_and_heavy = Conditions {
        payload_kg: Some(220.0),
        oil_temperature_c: Some(70.0),
        ..Conditions::default()
    };
    let plant = s.lab.under(&hot_and_heavy, &params, "").unwrap().plant;
    for run in [58u64, 67, 72, 73] {
        let seed = 0xCF_0000 + run;
        let start = crane_sim::build::sessions::seeded_start(seed, 0.02);
        let mut sensors = s.lab.sensors(seed);
        let log = replay(&b.table, &plant, &mut sensors, start, &Scenario::NOMINAL).unwrap();
        assert_eq!(
            log.final_state,
            State::Finished,
            "run {run}: {:?}",
            log.events
        );
    }
}

/// The expected-ΔP band narrowed at a light tip mass (core/FORMAT.md
/// "Supervision: the expected-ΔP band", offset 188): the lab crane's
/// pile-to-bunk at its empty grapple (72 kg) and 20 °C, the outer-boom
/// valve dead from the start, six sensor-noise seeds. With the band
/// scaled `PressureOffBand` stops it 0.13–0.15 m off the plan; with the
/// table's band mass zeroed (the band as measured over every load) the
/// band does not see it and `DeviationExceeded` stops it 0.26 m off on
/// every seed (measured on three seeds, 2026-12-25). Each seed is stopped
/// earlier by more than 10 mm. (The pressure-residual rule, which stops
/// it first, is turned off in both to judge the band. Fleet crane 1's
/// pile-to-bunk at 36 kg was this test's case until the bake's plays
/// started at drawn chamber levels; there both bands now stop it alike.)
#[test]
fn a_light_crane_with_a_dead_valve_is_stopped_earlier_by_the_narrowed_band() {
    use crane_sim::replays::replay::{ValveFault, ValveFaultKind};
    use crane_sim::sim::conditions::Conditions;
    let s = setup();
    let params = PlantParams::default_lab();
    let b = baked(&s, "pile-to-bunk", &BakeSettings::default());
    let table = crane_core::MotionTable::parse(&b.table).unwrap();
    assert!(table.header().band_mass.to_f64() > 0.0);
    let empty = Conditions {
        payload_kg: Some(72.0),
        oil_temperature_c: Some(20.0),
        ..Conditions::default()
    };
    let plant = s.lab.under(&empty, &params, "").unwrap().plant;
    let dead = Scenario {
        valve_faults: vec![ValveFault {
            valve: 2,
            from_tick: Scenario::NOMINAL.start_at,
            kind: ValveFaultKind::Dead,
        }],
        ..Scenario::NOMINAL
    };
    let tip_at_stop = |bytes: &[u8], seed: u64| {
        let mut sensors = s.lab.sensors(seed);
        let log = replay(bytes, &plant, &mut sensors, [0.0; 4], &dead).unwrap();
        assert_eq!(log.final_state, State::Aborted, "{:?}", log.events);
        metrics(&log).tip_max_m
    };
    // the pressure-residual rule off in both: it stops the dead valve
    // earlier than either band (0.012 m)
    let narrowed_table = without_residual_rule(&b.table);
    let mut unscaled = narrowed_table.clone();
    unscaled[crane_core::table::offset::BAND_MASS..][..4].fill(0);
    crane_core::encode::fix_crc(&mut unscaled);
    for seed in 0xDEAD_0000..0xDEAD_0006u64 {
        let (narrowed, whole) = (
            tip_at_stop(&narrowed_table, seed),
            tip_at_stop(&unscaled, seed),
        );
        assert!(
            narrowed + 0.01 < whole,
            "seed {seed:#x}: narrowed band {narrowed:.3} m, whole band {whole:.3} m"
        );
    }
}

/// A freshly baked trimmed parabola on the working day's draws whose
/// healthy runs left the band before its corner runs were at half the
/// start box (`calibrate::TRIM_CORNER`): runs 403, 639 and 827 (178, 212
/// and 201 kg, both booms 0.011–0.018 off with the same sign,
/// `PressureOffBand` on the outer boom) now finish.
#[test]
fn a_heavy_trimmed_crane_started_near_the_booms_corner_stays_in_its_band() {
    use crane_sim::studies::working_day::{draw, run_one, Vary};
    let s = setup();
    let b = baked(&s, "parabola-trim", &BakeSettings::default());
    let params = PlantParams::default_lab();
    let envelope = s.lab.params.envelope.unwrap();
    for run in [403u64, 639, 827] {
        let d = draw(&s.lab, &envelope, Vary::ALL, run);
        assert!(d.payload_kg > 170.0, "run {run}: {d:?}");
        let outcome = run_one(&b.table, &s.lab, &params, &d, &[]).unwrap();
        assert_eq!(outcome.state, "finished", "run {run}: {outcome:?}");
    }
}

/// The oil drift a fresh pile-to-bunk table stores (core/FORMAT.md "Oil
/// points") is what the crane does, on held-out runs (seeds the bake never
/// used, 110 kg, a load between its anchors) at 20, 40 and 70 °C, at every
/// row: the telescope's mean deviation from its plan, each run's start
/// offset taken out, within 1.5 mm of the table's, where it reaches 5 mm or
/// more at 20 and 70 °C; the booms' mean deviation less the same runs' at
/// the 40 °C reference within 1.5 mrad, where the inner boom's reaches
/// 5 mrad or more at 70 °C. And the controller uses it: the estimate of
/// every observed joint on those runs is within the 0.005 RMS;
/// with the drift zeroed in the table, the 70 °C runs' telescope and inner
/// boom estimates are not.
#[test]
fn the_oil_drift_in_the_table_is_the_cranes() {
    use crane_sim::sim::conditions::Conditions;
    let s = setup();
    let b = baked(&s, "pile-to-bunk", &BakeSettings::default());
    let table = crane_core::MotionTable::parse(&b.table).unwrap();
    let stride = u32::from(table.header().nominal_stride);
    let params = PlantParams::default_lab();
    let seeds = [0xD81F_0001u64, 0xD81F_0002, 0xD81F_0003, 0xD81F_0004];
    // per row the mean deviation of q2, q3 (from the plan) and q4 (less
    // its start offset); the estimate RMS of q2, q3, q4
    let runs_at = |oil: f64, bytes: &[u8]| {
        let c = Conditions {
            payload_kg: Some(110.0),
            oil_temperature_c: Some(oil),
            ..Conditions::default()
        };
        let plant = s.lab.under(&c, &params, "").unwrap().plant;
        let mut deviation = std::collections::BTreeMap::<u32, ([f64; 3], u32)>::new();
        let (mut squared, mut ticks) = ([0.0; 3], 0usize);
        for seed in seeds {
            let start = crane_sim::build::sessions::seeded_start(seed, 0.02);
            let mut sensors = s.lab.sensors(seed);
            let log = replay(bytes, &plant, &mut sensors, start, &Scenario::NOMINAL).unwrap();
            assert_eq!(log.final_state, State::Finished, "{oil}: {:?}", log.events);
            let mut start_offset = None;
            for t in &log.ticks {
                let (Some(n), Some(e), Some(k)) = (t.q_nominal, t.estimate, t.sample) else {
                    continue;
                };
                let start_offset = *start_offset.get_or_insert(t.q[3] - n[3]);
                for (j, sq) in squared.iter_mut().enumerate() {
                    *sq += (e[j + 1] - t.q[j + 1]).powi(2);
                }
                ticks += 1;
                if k % stride == 0 {
                    let d = deviation.entry(k / stride).or_default();
                    d.0[0] += t.q[1] - n[1];
                    d.0[1] += t.q[2] - n[2];
                    d.0[2] += t.q[3] - n[3] - start_offset;
                    d.1 += 1;
                }
            }
        }
        let mean = deviation
            .into_iter()
            .map(|(row, (sum, n))| (row, sum.map(|v| v / f64::from(n))))
            .collect::<std::collections::BTreeMap<_, _>>();
        (mean, squared.map(|v| (v / ticks as f64).sqrt()))
    };
    let points = table.header().oil.points;
    let (reference, _) = runs_at(40.0, &b.table);
    for (point, oil) in [(0u8, 20.0), (2, 40.0), (4, 70.0)] {
        assert!((points[usize::from(point)].to_f64() - oil).abs() < 1e-6);
        let (at_oil, rms) = runs_at(oil, &b.table);
        let mut largest = [0.0f64; 3];
        for (row, d) in &at_oil {
            let stored = table.oil_drift_at(point, *row).map(|v| v.to_f64());
            let crane = [d[0] - reference[row][0], d[1] - reference[row][1], d[2]];
            for j in 0..3 {
                largest[j] = largest[j].max(stored[j].abs());
                assert!(
                    (crane[j] - stored[j]).abs() < 1.5e-3,
                    "{oil} °C row {row} q{}: the crane drifts {:.4}, the table says {:.4}",
                    j + 2,
                    crane[j],
                    stored[j]
                );
            }
        }
        assert!(
            oil == 40.0 || largest[2] >= 5e-3,
            "{oil} °C: the telescope's drift is only {:.4} m",
            largest[2]
        );
        assert!(
            oil != 70.0 || largest[0] >= 5e-3,
            "{oil} °C: the inner boom's drift is only {:.4} rad",
            largest[0]
        );
        assert!(
            rms.iter().all(|r| *r <= 5e-3),
            "{oil} °C: estimate RMS q2 / q3 / q4 {rms:.4?}"
        );
    }
    let mut zeroed = b.table.clone();
    // five oil points' rows of 3 × 2 bytes
    let drift_bytes = 5
        * 6
        * crane_core::table::oil_row_count(
            usize::try_from(table_rows(&table)).unwrap(),
            usize::from(table.header().oil.row_stride),
        );
    // the drift rows come last before the windows' residual models and
    // the CRC
    let residual = table.residual_bytes(0).len() * usize::from(table.header().estimator_count);
    let end = zeroed.len() - 4 - residual;
    zeroed[end - drift_bytes..end].fill(0);
    crane_core::encode::fix_crc(&mut zeroed);
    let (_, without) = runs_at(70.0, &zeroed);
    assert!(
        without[0] > 5e-3 && without[2] > 5e-3,
        "without the drift: estimate RMS q2 / q3 / q4 {without:.4?}"
    );
}

/// Nominal rows of `table`.
fn table_rows(table: &crane_core::MotionTable<'_>) -> u32 {
    (table.header().sample_count - 1) / u32::from(table.header().nominal_stride) + 1
}

/// The start check on a freshly baked parabola (the bake's start tolerance
/// and rest map): a crane at rest 0.05 or 0.1 rad off on q2 or q3 is
/// refused at start, one 0.01 off starts and finishes (the start-check
/// requirement). The slew, which the pressures cannot see at rest, the
/// same through the slew reference switch (made within 0.035 rad of the
/// start angle): 0.05 and 0.1 off refused with `SlewNotAtReference`, 0.01
/// off accepted. The telescope, which the pressures of a table of several
/// load points cannot place at rest (core/FORMAT.md, "Load points"), the
/// same through the telescope reference switch (made within 0.03 m of the
/// start extension): 0.04, 0.05 and 0.1 off refused with
/// `TelescopeNotAtReference`, 0.01 and 0.02 off accepted and finished.
#[test]
fn the_start_check_refuses_five_centimetres_and_accepts_one() {
    let s = setup();
    for motion in ["parabola", "pile-to-bunk"] {
        start_check_on(&s, motion);
    }
}

fn start_check_on(s: &Setup, motion: &str) {
    let b = baked(s, motion, &BakeSettings::default());
    let observed = crane_core::MotionTable::parse(&b.table)
        .unwrap()
        .header()
        .observed_joints;
    for joint in (0..4).filter(|&j| j == 0 || j == 3 || observed & (1 << j) != 0) {
        // the slew and the telescope by their reference switches (the
        // telescope's window, 0.03 m, also refuses 0.04 and accepts 0.02)
        let (refusal, refused_from, extra) = match joint {
            0 => ("SlewNotAtReference", 0.05, &[][..]),
            3 => (
                "TelescopeNotAtReference",
                0.04,
                &[-0.04, -0.02, 0.02, 0.04][..],
            ),
            _ => ("StartOutOfTolerance", 0.05, &[][..]),
        };
        for &offset in [-0.1, -0.05, -0.01, 0.01, 0.05, 0.1].iter().chain(extra) {
            let mut start = [0.0; 4];
            start[joint] = offset;
            let mut sensors = s.lab.sensors(21);
            let log = replay(
                &b.table,
                &s.lab.plant,
                &mut sensors,
                start,
                &Scenario::NOMINAL,
            )
            .unwrap();
            if f64::abs(offset) >= refused_from {
                assert_eq!(
                    log.fault.as_deref(),
                    Some(refusal),
                    "{motion} q{} {offset}: {:?}",
                    joint + 1,
                    log.events
                );
            } else {
                assert_eq!(
                    log.final_state,
                    State::Finished,
                    "{motion} q{} {offset}: {:?}",
                    joint + 1,
                    log.events
                );
            }
        }
    }
}

/// Every valve dead or stuck from the start, on the circle, the parabola
/// and pile-to-bunk (the slew's valve too, which pile-to-bunk uses): the
/// supervisor aborts with the tip at most 0.15 m off the plan and no joint
/// in its end-stop margin while the motion runs, or the run finishes within
/// 0.15 m (the product's bound). The deviation limits come from
/// the bake's validation replays (FORMAT.md's rule).
#[test]
fn valve_faults_abort_before_the_tip_is_far_off_or_an_end_stop() {
    let s = setup();
    for motion in ["parabola", "circle", "pile-to-bunk"] {
        let b = baked(&s, motion, &BakeSettings::default());
        let first = if motion == "pile-to-bunk" { 0 } else { 1 };
        for valve in first..4 {
            for kind in [
                crane_sim::replays::replay::ValveFaultKind::Dead,
                crane_sim::replays::replay::ValveFaultKind::Stuck { value: 0.3 },
                crane_sim::replays::replay::ValveFaultKind::Stuck { value: -0.3 },
            ] {
                let log = with_valve_fault(&s, &b.table, valve, kind, 5);
                let m = metrics(&log);
                let what = format!("{motion} valve {valve} {kind:?}: {:?}", log.fault);
                assert!(m.tip_max_m <= 0.15, "{what}: tip {:.3} m off", m.tip_max_m);
                assert!(!log.joint_limit_contact_running, "{what}: end-stop contact");
                assert!(
                    log.final_state == State::Aborted || log.final_state == State::Finished,
                    "{what}"
                );
            }
        }
    }
}

/// A transducer that freezes at its reading, on every channel, at 10%, 40%
/// and 75% of the motion: the controller aborts within 0.5 s (the
/// product's target), before the estimate's drift would
/// (`DeviationExceeded` alone takes 1.9–3.0 s), with `SensorStuck` or, on
/// a channel whose frozen pressure leaves a healthy crane's course first,
/// `PressureResidual`; with the residual rule off, every one with
/// `SensorStuck` within 0.5 s. The parabola holds the slew still: its
/// channels 0 and 1 are caught only by the frozen-reading limit
/// (`SafetyLimits::max_frozen_ticks`; without it they are never caught, or
/// after 2.6 s by the band).
#[test]
fn a_stuck_transducer_is_caught_within_half_a_second() {
    let s = setup();
    let b = baked(&s, "parabola", &BakeSettings::default());
    let period = b.plan.trajectory.dt;
    let residual_off = without_residual_rule(&b.table);
    for channel in 0..8 {
        for (share, from_tick) in fault_ticks(&b) {
            for (table, faults) in [
                (&b.table, &["SensorStuck", "PressureResidual"][..]),
                (&residual_off, &["SensorStuck"][..]),
            ] {
                let log = with_sensor_fault(
                    &s,
                    table,
                    channel,
                    from_tick,
                    crane_sim::replays::replay::SensorFaultKind::Stuck { value_pa: None },
                    9,
                );
                let what = format!("channel {channel} at {share}: {:?}", log.events);
                assert!(
                    log.fault.as_deref().is_some_and(|f| faults.contains(&f)),
                    "{what}"
                );
                let latency = log.abort_t_s.unwrap() - from_tick as f64 * period;
                assert!(latency <= 0.5, "{what}: {latency:.2} s");
            }
        }
    }
}

/// The pressure-residual rule (FORMAT.md "Supervision: the pressure
/// residual"): a weak valve from the start, on the trimmed parabola's
/// outer boom (its spool following 85% of the command) and on
/// pile-to-bunk's outer boom (80%), which the other rules stop only 0.29
/// and 0.18 m off the plan (seeds 5–7 alike). The rule stops each with
/// the tip within the product's 0.15 m; with its limit zeroed the same
/// runs pass 0.15 m. (The circle's outer boom at 85%, this test's case
/// until the bake's plays started at drawn chamber levels, is now stopped
/// by the deviation-growth rule at 0.09–0.11 m without it.)
#[test]
fn a_weak_valve_is_caught_by_the_pressure_residual() {
    let s = setup();
    for (motion, valve, gain) in [("parabola-trim", 2, 0.85), ("pile-to-bunk", 2, 0.8)] {
        let b = baked(&s, motion, &BakeSettings::default());
        let weak = crane_sim::replays::replay::ValveFaultKind::Weak { gain };
        let log = with_valve_fault(&s, &b.table, valve, weak, 5);
        let what = format!("{motion} valve {valve}: {:?}", log.events);
        assert_eq!(log.fault.as_deref(), Some("PressureResidual"), "{what}");
        let tip = metrics(&log).tip_max_m;
        assert!(tip <= 0.15, "{what}: tip {tip:.3} m off");
        let log = with_valve_fault(&s, &without_residual_rule(&b.table), valve, weak, 5);
        let tip = metrics(&log).tip_max_m;
        assert!(
            tip > 0.15,
            "{motion} without the rule: {tip:.3} m, {:?}",
            log.fault
        );
    }
}

/// The expected-ΔP band rule: the circle's inner-boom valve dies at start;
/// the inner boom's ΔP leaves the band its calibration runs showed in that
/// window, and `PressureOffBand` aborts within 1 s of motion with the tip
/// within 0.15 m of the plan. (The deviation-growth and pressure-residual
/// rules, which stop this run a little earlier, are turned off to judge the
/// band alone.)
#[test]
fn a_dead_valve_is_caught_by_the_expected_pressure_band() {
    let s = setup();
    let b = baked(&s, "circle", &BakeSettings::default());
    let log = with_valve_fault(
        &s,
        &without_residual_rule(&without_growth_rule(&b.table)),
        1,
        crane_sim::replays::replay::ValveFaultKind::Dead,
        3,
    );
    assert_eq!(
        log.fault.as_deref(),
        Some("PressureOffBand"),
        "{:?}",
        log.events
    );
    let after_start = log.abort_t_s.unwrap() - 2.0;
    assert!(after_start < 1.0, "{after_start}");
    assert!(metrics(&log).tip_max_m <= 0.15);
}

/// The band rule on the slew, which no joint estimate uses: a slew
/// transducer drifting by 1 MPa/s from 10%, 40% or 75% of the parabola
/// (which holds the slew still) is caught by `PressureOffBand` within 1.0 s
/// (the product's drift target; the ΔP range alone takes about 3 s or never
/// fires).
#[test]
fn a_drifting_slew_transducer_is_caught_within_a_second() {
    let s = setup();
    let b = baked(&s, "parabola", &BakeSettings::default());
    let period = b.plan.trajectory.dt;
    for channel in 0..2 {
        for (share, from_tick) in fault_ticks(&b) {
            let log = with_sensor_fault(
                &s,
                &b.table,
                channel,
                from_tick,
                crane_sim::replays::replay::SensorFaultKind::Drift { rate_pa_per_s: 1e6 },
                13,
            );
            let what = format!("channel {channel} at {share}: {:?}", log.events);
            assert_eq!(log.fault.as_deref(), Some("PressureOffBand"), "{what}");
            let latency = log.abort_t_s.unwrap() - from_tick as f64 * period;
            assert!(latency <= 1.0, "{what}: {latency:.2} s");
        }
    }
}

/// The rate-of-change rule: a one-tick +5 MPa spike on any of the eight
/// channels, at 10%, 40% or 75% of the parabola, aborts on the spike's own
/// tick (the product's target for in-range spikes). The ΔP range
/// catches some of them (a chamber whose ΔP sits near its range's edge);
/// the rest, at least one per actuator here, only the reading-step limit
/// catches: before it, 14 of the campaign's 48 parabola and circle spikes
/// ran to the end and 2 were caught late.
#[test]
fn an_in_range_spike_aborts_on_its_tick() {
    let s = setup();
    let b = baked(&s, "parabola", &BakeSettings::default());
    let period = b.plan.trajectory.dt;
    let mut by_step_rule = 0;
    for channel in 0..8 {
        for (share, from_tick) in fault_ticks(&b) {
            let log = with_sensor_fault(
                &s,
                &b.table,
                channel,
                from_tick,
                crane_sim::replays::replay::SensorFaultKind::Spike { value_pa: 5e6 },
                17,
            );
            let what = format!("channel {channel} at {share}: {:?}", log.events);
            assert!(
                matches!(
                    log.fault.as_deref(),
                    Some("SensorJump" | "PressureOutOfRange")
                ),
                "{what}"
            );
            let tick = (log.abort_t_s.unwrap() / period).round() as usize;
            assert_eq!(tick, from_tick, "{what}");
            by_step_rule += usize::from(log.fault.as_deref() == Some("SensorJump"));
        }
    }
    assert!(by_step_rule >= 4, "{by_step_rule}");
}

/// The slew reference switch on pile-to-bunk, the library's slewing motion:
/// a healthy run finishes (the switch opens as the slew leaves its start
/// angle); a switch stuck made from the start (or a slew that does not
/// leave) aborts with `SlewReferenceMismatch { made: true }` once the
/// nominal slew is twice the window away, before the slew has turned
/// 0.15 rad; without the rule the run goes to the end.
#[test]
fn a_slew_reference_switch_stuck_made_aborts_a_slewing_motion() {
    let s = setup();
    let b = baked(&s, "pile-to-bunk", &BakeSettings::default());
    let healthy = replay_on(&s.lab, &b.table, 4);
    assert_eq!(healthy.final_state, State::Finished, "{:?}", healthy.events);
    let scenario = Scenario {
        slew_switch_stuck: Some((0, true)),
        ..Scenario::NOMINAL
    };
    let mut sensors = s.lab.sensors(4);
    let log = replay(&b.table, &s.lab.plant, &mut sensors, [0.0; 4], &scenario).unwrap();
    assert_eq!(
        log.fault.as_deref(),
        Some("SlewReferenceMismatch"),
        "{:?}",
        log.events
    );
    let q1_start = log.ticks[0].q[0];
    let turned = log
        .ticks
        .iter()
        .map(|t| (t.q[0] - q1_start).abs())
        .fold(0.0, f64::max);
    assert!(turned < 0.15, "{turned}");
}

/// `table` (signed or bare) with its pressure-residual limit flattened:
/// the plane's slopes zeroed and its base raised to the plane's largest
/// value over the envelope (the one limit that would cover every corner,
/// as format 10 held), the CRC redone.
fn with_flat_residual_limit(table: &[u8]) -> Vec<u8> {
    let h = *crane_core::MotionTable::parse(table).unwrap().header();
    let [a, b] = h.residual_limit_slopes.map(|s| f64::from(s) / 128.0);
    let widest = [0.0, a, b, a + b].into_iter().fold(0.0f64, f64::max);
    let base = (f64::from(h.residual_limit_q8) * (1.0 + widest)).ceil() as u16;
    let mut t = table.to_vec();
    t[crane_core::table::offset::RESIDUAL_LIMIT..][..2].copy_from_slice(&base.to_le_bytes());
    t[crane_core::table::offset::RESIDUAL_LIMIT_SLOPES..][..2].fill(0);
    crane_core::encode::fix_crc(&mut t);
    t
}

/// The residual limit's plane over the conditions (FORMAT.md "Supervision:
/// the pressure residual"): the campaign's trimmed parabola at the lab
/// envelope's light, hot corner (72 kg, 70 °C) with the inner boom's spool
/// following 70% of the command from mid-motion (the campaign's seed and
/// the next two). The committed table's limit there, lower than at the
/// heavy, cold corner, stops it with the tip within 0.15 m (0.053–0.061
/// m, measured 2026-12-25); one limit covering every corner stops it at
/// least 50 mm later (0.136–0.154 m: until the bake's plays started at
/// drawn chamber levels, past 0.15 m on the campaign's seed).
#[test]
fn the_residual_limit_follows_the_conditions() {
    let s = setup();
    let library = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../motions/library");
    let table = crane_sim::build::library::table(&library, "parabola-trim").unwrap();
    let samples = crane_core::MotionTable::parse(&table)
        .unwrap()
        .header()
        .sample_count as usize;
    let corner = crane_sim::sim::conditions::Conditions {
        payload_kg: Some(72.0),
        oil_temperature_c: Some(70.0),
        ..Default::default()
    };
    let plant = s
        .lab
        .under(&corner, &PlantParams::default_lab(), "")
        .unwrap()
        .plant;
    let scenario = Scenario {
        valve_faults: vec![crane_sim::replays::replay::ValveFault {
            valve: 1,
            from_tick: Scenario::NOMINAL.start_at + samples / 2,
            kind: crane_sim::replays::replay::ValveFaultKind::Weak { gain: 0.7 },
        }],
        ..Scenario::NOMINAL
    };
    // the campaign's seed of that case (`studies/campaign.rs`: valve 1's
    // fourth case) and the next two
    let flat_table = with_flat_residual_limit(&table);
    for seed in 0xCB_0000 + 13..0xCB_0000 + 16 {
        let play = |t: &[u8]| {
            let mut sensors = s.lab.sensors(seed);
            replay(t, &plant, &mut sensors, [0.0; 4], &scenario).unwrap()
        };
        let log = play(&table);
        assert_eq!(
            log.fault.as_deref(),
            Some("PressureResidual"),
            "{:?}",
            log.events
        );
        let tip = metrics(&log).tip_max_m;
        assert!(tip <= 0.15, "seed {seed:#x}, with the plane: {tip:.3} m");
        let flat = play(&flat_table);
        let flat_tip = metrics(&flat).tip_max_m;
        assert!(
            flat_tip >= tip + 0.05,
            "seed {seed:#x}: one limit {flat_tip:.3} m, the plane {tip:.3} m, {:?}",
            flat.fault
        );
    }
}

/// A start after a move (core/FORMAT.md "The force-equivalent ΔP"): a
/// fresh parabola, the crane at rest at its start 0.01 off on the booms
/// with its lower chambers at 0.05, 1, 2 and 3 MPa (what a move leaves:
/// `plant::REST_PRELOAD_RANGE_PA`), the same sensor noise. The pressures
/// the chambers hold the same load at do not change the force, so the
/// rest estimates must not change either: every run starts and finishes,
/// and the rest estimate of q2 and q3 agrees within 1.5 mrad and the tip
/// mass within 1.5 kg across the levels (two counts of the transducers,
/// 15 kPa, through the rest map). The same table reading the paper's
/// P_A − P_B (its area ratios set to 1) reads the levels as a mass: its
/// tip-mass estimates spread by more than ten times that (measured: 0.07
/// kg and 0.3 mrad with the ratios, 191 kg without).
#[test]
fn a_start_after_a_move_reads_the_same_crane_at_any_chamber_level() {
    /// A run's rest estimate of q2 and q3 at the start press (NaN if
    /// refused), its tip mass, and whether it finished.
    #[derive(Debug)]
    struct AtRest {
        booms: [f64; 2],
        kg: f64,
        finished: bool,
    }
    let s = setup();
    let b = baked(&s, "parabola", &BakeSettings::default());
    let levels = [0.05e6, 1e6, 2e6, 3e6];
    let start = [0.0, 0.01, -0.01, 0.0];
    let runs = |table: &[u8]| -> Vec<AtRest> {
        levels
            .iter()
            .map(|level| {
                let mut sensors = s.lab.sensors(0x5EA7_0001);
                let scenario = Scenario {
                    rest_preload_pa: Some(*level),
                    ..Scenario::NOMINAL
                };
                let log = replay(table, &s.lab.plant, &mut sensors, start, &scenario).unwrap();
                let at = log
                    .ticks
                    .get(Scenario::NOMINAL.start_at)
                    .or(log.ticks.last())
                    .unwrap();
                let e = at.estimate.unwrap_or([f64::NAN; 4]);
                AtRest {
                    booms: [e[1], e[2]],
                    kg: at.load.to_f64(),
                    finished: log.final_state == State::Finished,
                }
            })
            .collect()
    };
    let spread = |r: &[AtRest]| {
        let range = |f: &dyn Fn(&AtRest) -> f64| {
            let v: Vec<f64> = r.iter().map(f).collect();
            v.iter().copied().fold(f64::MIN, f64::max) - v.iter().copied().fold(f64::MAX, f64::min)
        };
        (
            range(&|x| x.booms[0]).max(range(&|x| x.booms[1])),
            range(&|x| x.kg),
        )
    };
    let with = runs(&b.table);
    assert!(with.iter().all(|r| r.finished), "{with:?}");
    let (pose, mass) = spread(&with);
    assert!(
        pose < 1.5e-3 && mass < 1.5,
        "pose {pose:.4} rad, mass {mass:.2} kg"
    );
    // the paper's ΔP: the area ratios at offset 320 set to 1 (2^15)
    let mut plain = b.table.clone();
    for j in 0..4 {
        plain[320 + 2 * j..322 + 2 * j].copy_from_slice(&32768u16.to_le_bytes());
    }
    crane_core::encode::fix_crc(&mut plain);
    let plain = runs(&plain);
    let (_, mass) = spread(&plain);
    assert!(mass > 15.0, "mass {mass:.2} kg: {plain:?}");
}
