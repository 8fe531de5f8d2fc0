//! The pressure-feedback trim on the simulated lab crane, against the same
//! motion open loop: no limit cycle at the boom mode (the ΔP ripple above
//! 2 Hz with the trim is no larger than without, within the trimmed runs'
//! own seed-to-seed spread, which resolves a 1% increase); a start offset
//! pulled in; and the saturation rule stopping a trim that oscillates
//! sooner, and nearer the plan, than the other rules do without it; the
//! trim's estimate as good as the same motion's open loop; and that the
//! rest pressures could tell a heavier load from a pose offset.

use crane_core::{ControlMode, MotionTable};
use crane_motions::crane::Crane;
use crane_sim::params::PlantParams;
use crane_sim::replays::replay::{replay, Scenario};
use crane_sim::sim::cranes::{self, SimCrane};
use crane_sim::studies::profile_study::replay_ripple as ripple;

/// A committed library table, its signature verified.
fn library(name: &str) -> Vec<u8> {
    crane_sim::build::signing::read_table(std::path::Path::new(&format!(
        "{}/../motions/library/{name}.bin",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap()
}

fn lab() -> SimCrane {
    cranes::build("lab", &PlantParams::default_lab(), &Crane::umea_lab()).unwrap()
}

/// Sensor-noise seeds of the ripple comparison.
const SEEDS: u64 = 10;

/// The ripple above 2 Hz of the inner and the outer boom per seed [Pa],
/// over the running ticks, and the faults of the runs that did not finish.
fn ripples(table: &[u8], crane: &SimCrane) -> (Vec<[f64; 2]>, Vec<String>) {
    let mut faults = Vec::new();
    let r = (1..=SEEDS)
        .map(|seed| {
            let mut sensors = crane.sensors(seed);
            let log = replay(
                table,
                &crane.plant,
                &mut sensors,
                [0.0; 4],
                &Scenario::NOMINAL,
            )
            .unwrap();
            faults.extend(log.fault.clone());
            let r = ripple(&log);
            [r[1], r[2]]
        })
        .collect();
    (r, faults)
}

/// Mean and standard error of the mean.
fn mean_and_error(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Whether the trimmed runs' ripple exceeds the open-loop ripple by more
/// than the two sets' seed-to-seed spread explains: the difference of the
/// means less twice its standard error above zero. Open loop the valves see
/// the sensors only through the tip mass estimated at rest (which load
/// points the feed-forward blends), so its ripple varies a little from seed
/// to seed; trimmed, the sensor noise reaches the valves through every
/// tick's estimate.
fn larger_than_open_loop(trimmed: &[[f64; 2]], open: &[[f64; 2]]) -> bool {
    (0..2).any(|a| {
        let (mean_t, se_t) = mean_and_error(&trimmed.iter().map(|r| r[a]).collect::<Vec<_>>());
        let (mean_o, se_o) = mean_and_error(&open.iter().map(|r| r[a]).collect::<Vec<_>>());
        mean_t - mean_o > 2.0 * (se_t * se_t + se_o * se_o).sqrt()
    })
}

// header offsets of the trim gains (4 × i32), authorities (4 × u16) and
// saturation ticks (u16): the format's own
use crane_core::table::offset::{TRIM_AUTHORITY, TRIM_GAIN, TRIM_SATURATION_TICKS};

/// `table` with every trim gain multiplied by `factor` and its authority
/// at the firmware's bound (CRC fixed).
fn stiffer(table: &[u8], factor: i32) -> Vec<u8> {
    let mut bytes = table.to_vec();
    for j in 0..4 {
        let at = TRIM_GAIN + 4 * j;
        let g = i32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
        bytes[at..at + 4].copy_from_slice(&(g * factor).to_le_bytes());
        let a = TRIM_AUTHORITY + 2 * j;
        let bound = crane_core::SafetyLimits::FIRMWARE.max_trim_authority;
        if g != 0 {
            bytes[a..a + 2].copy_from_slice(&bound.to_le_bytes());
        }
    }
    crane_core::encode::fix_crc(&mut bytes);
    bytes
}

#[test]
fn the_trim_adds_no_ripple_at_the_boom_mode() {
    let crane = lab();
    let trim_table = library("parabola-trim");
    let header = *MotionTable::parse(&trim_table).unwrap().header();
    assert!(matches!(header.control, ControlMode::Trim(_)));
    let (open, faults) = ripples(&library("parabola"), &crane);
    assert!(faults.is_empty(), "{faults:?}");
    let (trimmed, faults) = ripples(&trim_table, &crane);
    assert!(faults.is_empty(), "{faults:?}");
    assert!(
        !larger_than_open_loop(&trimmed, &open),
        "trim {trimmed:?} against open loop {open:?}"
    );
    // the comparison resolves a 1% increase: the same runs with 1% more
    // ripple would fail it
    let more: Vec<[f64; 2]> = trimmed.iter().map(|r| r.map(|v| 1.01 * v)).collect();
    assert!(larger_than_open_loop(&more, &open), "{more:?}");
}

/// `table` with its trim saturation allowed for `ticks` ticks (CRC fixed).
fn with_saturation_ticks(table: &[u8], ticks: u16) -> Vec<u8> {
    let mut bytes = table.to_vec();
    bytes[TRIM_SATURATION_TICKS..TRIM_SATURATION_TICKS + 2].copy_from_slice(&ticks.to_le_bytes());
    crane_core::encode::fix_crc(&mut bytes);
    bytes
}

/// A trim that oscillates: forty times the bake's gain (a 20 rad/s
/// crossover, far inside the lag of the estimate's 0.3 Hz filter and of
/// the smoother; at twenty times, with the tables zeroed at key-on, three
/// of the five seeds swung too little to saturate before the band stopped
/// them 0.07–0.11 m off), authority at the firmware's bound. Its correction swings
/// between its bounds, and the saturation rule stops the run; without the
/// rule (saturation allowed for 65,535 ticks) the expected-ΔP band stops
/// it later and further from the plan, or nothing does. Five sensor-noise
/// seeds. The pressure-residual rule, which stops these runs before
/// either, is turned off (its limit zeroed) to judge the saturation rule.
#[test]
fn the_saturation_rule_stops_an_oscillating_trim_sooner() {
    let crane = lab();
    let mut oscillating = stiffer(&library("parabola-trim"), 40);
    oscillating[crane_core::table::offset::RESIDUAL_LIMIT..][..2].fill(0);
    crane_core::encode::fix_crc(&mut oscillating);
    let without_rule = with_saturation_ticks(&oscillating, u16::MAX);
    let run = |table: &[u8], seed: u64| {
        let mut sensors = crane.sensors(seed);
        let log = crane_sim::replays::replay::replay_within(
            table,
            &crane.plant,
            &mut sensors,
            [0.0; 4],
            &Scenario::NOMINAL,
            &crane_core::SafetyLimits::UNBOUNDED,
        )
        .unwrap();
        assert!(!log.joint_limit_contact_running, "seed {seed}");
        let tip = crane_sim::replays::replay::metrics(&log).tip_max_m;
        // a run not stopped ends at its last tick
        let end = log.abort_t_s.unwrap_or(log.ticks.last().unwrap().t);
        (log.fault, end, tip)
    };
    let mut caught = 0;
    for seed in 1..=5 {
        let (fault, t, tip) = run(&oscillating, seed);
        let (fault_without, t_without, tip_without) = run(&without_rule, seed);
        // without the rule the band stops it later, or nothing does (the
        // library's parabola-trim is calibrated over the oil's temperature
        // range, whose bands are wider: seed 2 finished 0.17 m off)
        assert!(
            matches!(fault_without.as_deref(), Some("PressureOffBand") | None),
            "seed {seed}: {fault_without:?}"
        );
        assert!(t <= t_without && tip <= tip_without, "seed {seed}");
        if fault.as_deref() == Some("TrimSaturated") {
            caught += 1;
            assert!(t < t_without - 0.3, "seed {seed}: {t} against {t_without}");
        }
    }
    assert!(caught >= 4, "{caught} of 5");
}

/// The inner boom resting 0.02 rad off its start: open loop keeps most of
/// the offset through the motion, the trim pulls it in (the deviation in
/// the last second is at most half the open loop's).
#[test]
fn the_trim_pulls_a_start_offset_in() {
    let crane = lab();
    let last_second = |table: &[u8]| {
        let mut sensors = crane.sensors(3);
        let log = replay(
            table,
            &crane.plant,
            &mut sensors,
            [0.0, 0.02, 0.0, 0.0],
            &Scenario::NOMINAL,
        )
        .unwrap();
        assert_eq!(log.final_state, crane_core::State::Finished);
        let running: Vec<_> = log.ticks.iter().filter(|t| t.sample.is_some()).collect();
        running[running.len() - 100..]
            .iter()
            .map(|t| (t.q[1] - t.q_nominal.unwrap()[1]).abs())
            .fold(0.0, f64::max)
    };
    let (open, trim) = (
        last_second(&library("parabola")),
        last_second(&library("parabola-trim")),
    );
    assert!(open > 0.01, "open loop keeps the offset: {open}");
    assert!(trim < 0.5 * open, "trim {trim} against open loop {open}");
}

/// The trimmed parabola's estimate, on the working day's held-out draws
/// (tip mass, oil, zeros and starts across the envelope), is as good as
/// the open-loop parabola's on the same draws: the two read the same
/// pressures through a map of the same form, and the bake refits the trim
/// table's map, its start-deviation prior included, on runs its own trim
/// played. The bound is 1.25 × (a quarter above the open loop's, about
/// twice the 100-run RMS spread). Measured over the working day's 1,000
/// runs, a map without the prior is 1.3–2.6 times worse on q2 (3 refits
/// or 1), one whose prior still predicts the open-loop drift the trim
/// removes 4.3 times (`TRIM_REFITS` in bake.rs); the library's table
/// before the prior failed this test (0.0038 against 0.0015).
#[test]
fn the_trim_estimates_as_well_as_open_loop() {
    use crane_sim::studies::working_day::{summarize, working_day, Vary};
    let crane = lab();
    let nominal = PlantParams::default_lab();
    let envelope = crane.params.envelope.unwrap();
    let rms = |name: &str| {
        let runs = working_day(&library(name), &crane, &nominal, 100, Vary::ALL).unwrap();
        summarize(name, &runs, &envelope).estimate_rms
    };
    let (open, trim) = (rms("parabola"), rms("parabola-trim"));
    for j in [1, 2] {
        assert!(
            trim[j] <= 1.25 * open[j],
            "q{}: trim {:.4} against open loop {:.4}",
            j + 1,
            trim[j],
            open[j]
        );
    }
}

/// Why a heavier load is refused and what would let the trim carry it:
/// the library's rest maps are calibrated at the recorded payload, so
/// 50 kg more reads as a pose offset (the trim study's `StartOutOfTolerance`).
/// The pressures themselves separate the two: a linear map from the three
/// rest ΔPs (booms and telescope), fitted on 80 static poses within ±0.02
/// on q2–q4 with the payload varied by up to ±60 kg, recovers the booms'
/// offsets on 40 other poses within 0.005 rad RMS — four of which fit
/// between the 0.01 a start must be accepted at and the 0.05 it must be
/// refused at — and the load within 5 kg. The telescope is left out: its
/// extension barely changes the pressures, with or without a load.
#[test]
fn the_rest_pressures_separate_a_load_from_the_booms_pose() {
    use crane_sim::replays::replay::{replay_within, seeded_start};
    use crane_sim::sim::plant::Plant;
    use nalgebra::{DMatrix, DVector};
    let lab = lab();
    let nominal = PlantParams::default_lab();
    let bytes = library("circle");
    let table = MotionTable::parse(&bytes).unwrap();
    let (nominal_dp, initial) = (table.nominal_dp_row(0), table.header().initial);
    // per pose: regressors (1, x1, x2, x3 in MPa) and targets (q2, q3 offsets, load)
    let poses: Vec<([f64; 4], [f64; 3])> = (0..120u64)
        .map(|k| {
            let seed = 0x10AD_0000 + k;
            let mut offset = seeded_start(seed, 0.02);
            offset[0] = 0.0;
            let load = seeded_start(seed ^ 0xFFFF, 60.0)[0];
            let mut params = lab.params.clone();
            params.payload_kg += load;
            let plant =
                Plant::build(&params, &lab.plant.chain.crane, &nominal).with_step(lab.plant.step_s);
            let mut sensors = lab.sensors(seed);
            let at_rest = Scenario {
                end_at: Some(Scenario::NOMINAL.start_at),
                ..Scenario::NOMINAL
            };
            let log = replay_within(
                &bytes,
                &plant,
                &mut sensors,
                offset,
                &at_rest,
                &crane_core::SafetyLimits::UNBOUNDED,
            )
            .unwrap();
            let t = log.ticks.last().unwrap();
            let x = |a: usize| f64::from(t.filtered_dp[a] - nominal_dp[a].raw()) / 1e6;
            let q = |j: usize| t.q[j] - initial[j].to_f64();
            ([1.0, x(1), x(2), x(3)], [q(1), q(2), load])
        })
        .collect();
    let (fit, held_out) = poses.split_at(80);
    let a = DMatrix::from_fn(fit.len(), 4, |i, c| fit[i].0[c]);
    let rms: Vec<f64> = (0..3)
        .map(|j| {
            let b = DVector::from_fn(fit.len(), |i, _| fit[i].1[j]);
            let w = a.clone().svd(true, true).solve(&b, 1e-12).unwrap();
            let sq: f64 = held_out
                .iter()
                .map(|(x, y)| ((0..4).map(|c| w[c] * x[c]).sum::<f64>() - y[j]).powi(2))
                .sum();
            (sq / held_out.len() as f64).sqrt()
        })
        .collect();
    eprintln!(
        "held-out RMS: q2 {:.4} rad, q3 {:.4} rad, load {:.1} kg",
        rms[0], rms[1], rms[2]
    );
    assert!(rms[0] < 0.005 && rms[1] < 0.005, "{rms:?}");
    assert!(rms[2] < 5.0, "{rms:?}");
}
