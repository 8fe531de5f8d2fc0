//! Whole chain: plan → bake on the nominal plant → open-loop replay through
//! crane-core on the mismatched "real crane", for the default motions, with
//! the thresholds the README reports (with margin); baking is
//! deterministic; the MCAP log is complete and readable.

use crane_motions::crane::Crane;
use crane_motions::spec::MotionSpec;
use crane_sim::bake::{bake, BakeSettings};
use crane_sim::experiments::per_revolution;
use crane_sim::mcap_log::{count_messages, write_mcap, TOPICS};
use crane_sim::params::PlantParams;
use crane_sim::plant::Plant;
use crane_sim::replay::{metrics, real_plant, replay, Mismatch};
use crane_sim::sensors::PressureSensors;
use crane_tests::spec;

fn setup() -> (PlantParams, Plant) {
    let params = PlantParams::default_lab();
    let plant = Plant::new(&params, &Crane::umea_lab());
    (params, plant)
}

fn replay_real(
    params: &PlantParams,
    plant: &Plant,
    table: &[u8],
    m: &Mismatch,
) -> crane_sim::replay::ReplayLog {
    let real = real_plant(params, plant, m);
    let mut sensors = PressureSensors::new(
        params.sensors.range_pa,
        m.sensor_noise_pa,
        m.sensor_offset_pa,
        m.seed,
    );
    replay(table, &real, &mut sensors, m.initial_offset).unwrap()
}

#[test]
fn baking_twice_gives_identical_bytes() {
    let (_, plant) = setup();
    let s = MotionSpec::from_file(&spec("parabola")).unwrap();
    let a = bake(&s, &plant, &BakeSettings::default()).unwrap();
    let b = bake(&s, &plant, &BakeSettings::default()).unwrap();
    assert_eq!(a.table, b.table);
}

#[test]
fn parabola_open_loop_stays_near_the_plan_and_is_estimated() {
    let (params, plant) = setup();
    let baked = bake(
        &MotionSpec::from_file(&spec("parabola")).unwrap(),
        &plant,
        &BakeSettings::default(),
    )
    .unwrap();
    // replay on the nominal crane reproduces the closed-loop recording
    let nominal = replay_real(&params, &plant, &baked.table, &Mismatch::NONE);
    assert_eq!(nominal.final_state, "finished");
    let m = metrics(&nominal);
    for j in 1..4 {
        assert!(
            m.joint_max[j] <= baked.tracking_max[j] + 2e-3,
            "joint {j}: {} vs {}",
            m.joint_max[j],
            baked.tracking_max[j]
        );
    }
    // the real crane: README reports tip max 54 mm, estimation RMS 0.011 /
    // 0.024 rad / 0.035 m
    let real = replay_real(&params, &plant, &baked.table, &Mismatch::REAL_CRANE);
    assert_eq!(real.final_state, "finished", "{:?}", real.events);
    let m = metrics(&real);
    assert!(m.tip_max_m < 0.08, "tip max {}", m.tip_max_m);
    assert!(
        m.estimate_rms[1] < 0.02 && m.estimate_rms[2] < 0.04 && m.estimate_rms[3] < 0.06,
        "{:?}",
        m.estimate_rms
    );
    // MCAP complete and readable
    let dir = std::env::temp_dir().join(format!("crane-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("parabola.mcap");
    write_mcap(&real, &path).unwrap();
    let counts = count_messages(&path).unwrap();
    for topic in TOPICS {
        assert!(
            counts.get(topic).copied().unwrap_or(0) > 0,
            "{topic} empty: {counts:?}"
        );
    }
    assert_eq!(counts["/joints/true"], real.ticks.len());
    assert_eq!(counts["/events"], real.events.len());
}

#[test]
fn circle_drift_stays_bounded_and_the_unreplanned_motion_diverges() {
    let (params, plant) = setup();
    let s = MotionSpec::from_file(&spec("circle")).unwrap();
    let baked = bake(&s, &plant, &BakeSettings::default()).unwrap();
    let log = replay_real(&params, &plant, &baked.table, &Mismatch::REAL_CRANE);
    assert_eq!(log.final_state, "finished", "{:?}", log.events);
    let revs = per_revolution(&log, &baked.plan);
    assert_eq!(revs.len(), 3);
    // README: 60 / 65 / 95 mm; bounded: no revolution above 150 mm, and the
    // last revolution is not an exponential blow-up of the first
    for (max, _) in &revs {
        assert!(*max < 0.15, "{revs:?}");
    }
    assert!(revs[2].0 < 3.0 * revs[0].0, "{revs:?}");

    let mut no_rest = s.clone();
    no_rest.motion.start_from_rest = false;
    let settings = BakeSettings {
        start_moving: true,
        ..BakeSettings::default()
    };
    let baked_nr = bake(&no_rest, &plant, &settings).unwrap();
    let log_nr = replay_real(&params, &plant, &baked_nr.table, &Mismatch::REAL_CRANE);
    // the recorded signal assumes a moving crane; from rest the supervisor
    // sees the motion leave the plan within the first revolution
    assert_eq!(log_nr.final_state, "aborted", "{:?}", log_nr.events);
    let abort = log_nr.events.last().unwrap();
    assert!(abort.t < baked.plan.cycle_time_s.unwrap(), "{abort:?}");
}
