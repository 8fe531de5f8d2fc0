//! Open loop against the pressure-feedback trim on the same runs: the
//! library's circle spec played for 10 revolutions, baked twice on the lab
//! crane (`[control] mode = "open_loop"` and `"trim"`), each table replayed
//! from its nominal start on the lab crane, on the lab crane with 50 kg
//! more payload than it was recorded with, and on the fleet cranes; the
//! heavier crane's and each fleet crane's own pair of tables (baked on it,
//! the product's protocol) replayed on it; and the lab tables from seeded
//! offset starts. Per run: the end state and fault, the tip deviation per
//! revolution, the ΔP ripple above 2 Hz (a limit cycle of the trim at the
//! boom mode would raise it), and whether a joint touched an end stop while
//! the table played.

use std::fmt::Write as _;

use crane_motions::spec::{ControlChoice, MotionSpec};
use rayon::prelude::*;
use serde::Serialize;

use crate::build::bake::{BakeSettings, Baked};
use crate::build::trim_design::TrimDesign;
use crate::error::SimError;
use crate::replays::replay::{metrics, replay, seeded_start, Scenario};
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;
use crate::sim::sim_sessions::bake;
use crate::studies::study::{per_revolution, Context, Report};

/// Revolutions of the study's circle: 10, long enough for a drift that
/// grows by a millimetre a revolution to show against one that does not.
pub const REVOLUTIONS: usize = 10;

/// Payload added to the lab crane for the heavy runs \[kg\]: 50, about half
/// the lab crane's recorded 112 kg (it carries that plus this).
pub const EXTRA_PAYLOAD_KG: f64 = 50.0;

/// One replay of the study.
#[derive(Debug, Clone, Serialize)]
pub struct TrimRun {
    /// The crane it ran on.
    pub crane: String,
    /// `open_loop` or `trim`.
    pub mode: &'static str,
    /// End state.
    pub final_state: String,
    /// The fault, if the run was refused or aborted.
    pub fault: Option<String>,
    /// When it aborted [s from the replay's start].
    pub abort_t_s: Option<f64>,
    /// Largest tip deviation from the plan per revolution \[m\] (revolutions
    /// the run did not reach are absent).
    pub revolution_max_m: Vec<f64>,
    /// Largest tip deviation of the run \[m\].
    pub tip_max_m: f64,
    /// Largest |q − q_nom| per joint after the first revolution [rad, m]
    /// (the start offset pulled in or not).
    pub joint_max_after_first: [f64; 4],
    /// RMS of the true p_A − p_B above ~2 Hz per actuator over the running
    /// ticks \[Pa\] ([`crate::studies::profile_study::replay_ripple`]).
    pub ripple_pa: [f64; 4],
    /// A joint went beyond its end stop while the table played.
    pub end_stop: bool,
}

/// The study's tables and runs.
#[derive(Debug, Clone, Serialize)]
pub struct TrimStudy {
    /// The trim the bake chose for the trim table.
    pub trim: Option<TrimDesign>,
    /// Every run from the nominal start, open loop and trim per crane.
    pub runs: Vec<TrimRun>,
    /// The lab crane's runs from seeded offset starts, per mode.
    pub offsets: Vec<OffsetSummary>,
}

/// Runs from seeded starts within ±[`OFFSET`] on every joint, per mode.
pub const OFFSET_RUNS: usize = 20;
/// Largest start offset of those runs [rad, m]: 0.02, the healthy spread.
pub const OFFSET: f64 = 0.02;
/// Seeds of those runs (apart from the bake's and the estimation study's).
pub const OFFSET_SEED: u64 = 0x7819_0000;

/// What the offset-start runs of one mode showed.
#[derive(Debug, Clone, Serialize)]
pub struct OffsetSummary {
    /// `open_loop` or `trim`.
    pub mode: &'static str,
    /// Runs that finished.
    pub finished: usize,
    /// Faults of the others, by name.
    pub faults: Vec<String>,
    /// Largest tip deviation per revolution over the runs \[m\].
    pub revolution_max_m: Vec<f64>,
    /// Mean over the runs of the per-revolution maximum \[m\].
    pub revolution_mean_m: Vec<f64>,
    /// Runs that touched an end stop while playing.
    pub end_stops: usize,
    /// Largest |q − q_nom| per joint after the first revolution over the
    /// runs [rad, m].
    pub joint_max_after_first: [f64; 4],
}

impl OffsetSummary {
    fn of(mode: &'static str, runs: &[TrimRun]) -> OffsetSummary {
        let revs = runs
            .iter()
            .map(|r| r.revolution_max_m.len())
            .max()
            .unwrap_or(0);
        let mut max = vec![0.0f64; revs];
        let mut sum = vec![(0.0f64, 0usize); revs];
        for r in runs {
            for (i, m) in r.revolution_max_m.iter().enumerate() {
                max[i] = max[i].max(*m);
                sum[i].0 += m;
                sum[i].1 += 1;
            }
        }
        OffsetSummary {
            mode,
            finished: runs.iter().filter(|r| r.final_state == "finished").count(),
            faults: runs.iter().filter_map(|r| r.fault.clone()).collect(),
            revolution_max_m: max,
            revolution_mean_m: sum.iter().map(|(s, n)| s / (*n).max(1) as f64).collect(),
            end_stops: runs.iter().filter(|r| r.end_stop).count(),
            joint_max_after_first: std::array::from_fn(|j| {
                runs.iter()
                    .map(|r| r.joint_max_after_first[j])
                    .fold(0.0, f64::max)
            }),
        }
    }
}

/// The circle spec for `revolutions` revolutions in `mode`.
fn circle_spec(
    ctx: &Context,
    revolutions: usize,
    mode: ControlChoice,
) -> Result<MotionSpec, SimError> {
    let mut spec = ctx.spec("circle")?;
    spec.motion.revolutions = revolutions;
    spec.control = mode;
    spec.name = match mode {
        ControlChoice::OpenLoop => format!("circle-{revolutions}rev"),
        ControlChoice::Trim => format!("circle-{revolutions}rev-trim"),
    };
    Ok(spec)
}

/// The lab crane with `extra_kg` more payload.
fn heavier(ctx: &Context, extra_kg: f64) -> SimCrane {
    let mut params = ctx.lab.params.clone();
    params.payload_kg += extra_kg;
    SimCrane {
        label: format!("lab +{extra_kg:.0} kg"),
        plant: Plant::build(&params, &ctx.lab.plant.chain.crane, &ctx.params)
            .with_step(ctx.lab.plant.step_s),
        params,
    }
}

fn run(
    baked: &Baked,
    mode: &'static str,
    on: &SimCrane,
    offset: [f64; 4],
    seed: u64,
) -> Result<TrimRun, SimError> {
    let mut sensors = on.sensors(seed);
    let log = replay(
        &baked.table,
        &on.plant,
        &mut sensors,
        offset,
        &Scenario::NOMINAL,
    )?;
    let reached = log
        .ticks
        .iter()
        .filter_map(|t| t.sample)
        .max()
        .and_then(|i| baked.plan.trajectory.theta.get(i as usize).copied());
    let (t0, t1) = baked.plan.spec.path.domain();
    let revolutions = reached.map_or(0, |theta| {
        ((theta - t0) / (t1 - t0)).ceil().max(0.0) as usize
    });
    let mut revolution_max_m: Vec<f64> = per_revolution(&log, &baked.plan)
        .into_iter()
        .map(|(max, _)| max)
        .collect();
    revolution_max_m.truncate(revolutions);
    let (t0, span) = (t0, t1 - t0);
    let mut joint_max_after_first = [0.0f64; 4];
    for t in &log.ticks {
        let (Some(i), Some(qn)) = (t.sample, t.q_nominal) else {
            continue;
        };
        let after_first = baked
            .plan
            .trajectory
            .theta
            .get(i as usize)
            .is_some_and(|theta| theta - t0 >= span);
        if after_first {
            for j in 0..4 {
                joint_max_after_first[j] = joint_max_after_first[j].max((t.q[j] - qn[j]).abs());
            }
        }
    }
    Ok(TrimRun {
        crane: on.label.clone(),
        mode,
        final_state: log.final_state.name().to_string(),
        fault: log.fault.clone(),
        abort_t_s: log.abort_t_s,
        revolution_max_m,
        tip_max_m: metrics(&log).tip_max_m,
        joint_max_after_first,
        ripple_pa: crate::studies::profile_study::replay_ripple(&log),
        end_stop: log.joint_limit_contact_running,
    })
}

/// Bakes both tables and replays them on every crane of the study.
pub fn study(ctx: &Context, revolutions: usize) -> Result<TrimStudy, SimError> {
    let tables = bake_pair(ctx, revolutions, &ctx.lab)?;
    let heavy = heavier(ctx, EXTRA_PAYLOAD_KG);
    let cranes: Vec<&SimCrane> = std::iter::once(&ctx.lab)
        .chain(std::iter::once(&heavy))
        .chain(&ctx.fleet)
        .collect();
    let jobs: Vec<(&SimCrane, &(&'static str, Baked))> = cranes
        .iter()
        .flat_map(|c| tables.iter().map(move |t| (*c, t)))
        .collect();
    let runs = jobs
        .par_iter()
        .map(|(on, (mode, baked))| run(baked, mode, on, [0.0; 4], ctx.seed))
        .collect::<Vec<_>>();
    let runs = crate::error::in_order(runs)?;
    let offsets = tables
        .iter()
        .map(|(mode, baked)| {
            let runs = (0..OFFSET_RUNS)
                .into_par_iter()
                .map(|k| {
                    let seed = OFFSET_SEED + k as u64;
                    run(baked, mode, &ctx.lab, seeded_start(seed, OFFSET), seed)
                })
                .collect::<Vec<_>>();
            let runs = crate::error::in_order(runs)?;
            Ok(OffsetSummary::of(mode, &runs))
        })
        .collect::<Result<Vec<_>, SimError>>()?;
    // the heavier load and each fleet crane with its own tables (recorded
    // and calibrated on it): a bake the crane's gates refuse is reported,
    // not an error of the study
    let own = cranes[1..]
        .par_iter()
        .map(|on| {
            let label = format!("{} (own table)", on.label);
            match bake_pair(ctx, revolutions, on) {
                Ok(pair) => pair
                    .iter()
                    .map(|(mode, baked)| {
                        let mut r = run(baked, mode, on, [0.0; 4], ctx.seed)?;
                        r.crane.clone_from(&label);
                        Ok(r)
                    })
                    .collect::<Result<Vec<_>, SimError>>(),
                Err(SimError::Invalid(reason)) => Ok(vec![TrimRun::refused(label, reason)]),
                Err(e) => Err(e),
            }
        })
        .collect::<Vec<_>>();
    let own = crate::error::in_order(own)?;
    Ok(TrimStudy {
        trim: tables.iter().find_map(|(_, b)| b.trim),
        runs: runs.into_iter().chain(own.into_iter().flatten()).collect(),
        offsets,
    })
}

/// The study's circle baked on `on` in both control modes.
fn bake_pair(
    ctx: &Context,
    revolutions: usize,
    on: &SimCrane,
) -> Result<Vec<(&'static str, Baked)>, SimError> {
    [
        ("open_loop", ControlChoice::OpenLoop),
        ("trim", ControlChoice::Trim),
    ]
    .into_par_iter()
    .map(|(name, mode)| {
        let spec = circle_spec(ctx, revolutions, mode)?;
        // every replay of the study is at the crane's own oil temperature
        // (the oil points' reference): its tables need no oil points, which
        // are a quarter to a half of a bake's plays
        let settings = BakeSettings {
            oil_points: false,
            ..ctx.settings
        };
        Ok((name, bake(&spec, &ctx.nominal, on, &settings, [0; 16])?))
    })
    // the first mode's error in order, whichever thread met one first
    // (the study's report quotes it)
    .collect::<Vec<_>>()
    .into_iter()
    .collect()
}

impl TrimRun {
    /// A crane whose bake refused the study's tables, with the reason.
    fn refused(crane: String, reason: String) -> TrimRun {
        TrimRun {
            crane,
            mode: "bake refused",
            final_state: "–".into(),
            fault: Some(reason),
            abort_t_s: None,
            revolution_max_m: Vec::new(),
            tip_max_m: 0.0,
            joint_max_after_first: [0.0; 4],
            ripple_pa: [0.0; 4],
            end_stop: false,
        }
    }
}

fn millimetres(v: &[f64]) -> String {
    if v.is_empty() {
        return "–".into();
    }
    v.iter()
        .map(|m| format!("{:.0}", 1e3 * m))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The study's bound on a trimmed run from its nominal start: every
/// revolution within `each_m`, and the last at most 1.2 times the second
/// (bounded, not drifting). `None` for a run that did not reach two
/// revolutions.
pub fn bounded(r: &TrimRun, each_m: f64) -> Option<bool> {
    let revs = &r.revolution_max_m;
    let (second, last) = (revs.get(1)?, revs.last()?);
    Some(revs.iter().all(|m| *m <= each_m) && *last <= 1.2 * second)
}

/// Every revolution within this on the lab crane \[m\]: 40 mm, twice the
/// open-loop circle's 20 mm per revolution on its own crane.
pub const LAB_BOUND_M: f64 = 0.040;
/// Every revolution within this on another crane or load \[m\]: 60 mm.
pub const OTHER_BOUND_M: f64 = 0.060;

fn verdict(r: &TrimRun) -> &'static str {
    let each = if r.crane == "lab" {
        LAB_BOUND_M
    } else {
        OTHER_BOUND_M
    };
    match (bounded(r, each), r.end_stop) {
        _ if r.mode == "bake refused" => "–",
        (_, true) => "end stop",
        (Some(true), _) => "yes",
        (Some(false), _) => "no",
        (None, _) if r.fault.is_some() => "stopped before an end stop",
        (None, _) => "–",
    }
}

/// The study as a summary section.
pub fn report(ctx: &Context) -> Result<Report, SimError> {
    let s = study(ctx, REVOLUTIONS)?;
    let mut md = format!(
        "## Open loop and the pressure-feedback trim: the circle over {REVOLUTIONS} revolutions\n\n\
         The library's circle spec for {REVOLUTIONS} revolutions, baked twice on the lab crane (`[control] mode = \"open_loop\"` and `\"trim\"`), each table replayed from its nominal start on the lab crane, on the lab crane with {EXTRA_PAYLOAD_KG:.0} kg more payload than it was recorded with, and on the fleet cranes; the heavier crane's and each fleet crane's own pair of tables (baked on it, the product's protocol) on it; and the lab tables from {OFFSET_RUNS} seeded starts within ±{OFFSET} on every joint (`crane-sim demo`, or `crane-sim trim-study`; `host-sim/src/studies/trim_study.rs`).\n\n"
    );
    if let Some(t) = &s.trim {
        let _ = writeln!(
            md,
            "Trim chosen by the bake (`host-sim/src/build/trim_design.rs`, the booms only): largest valve gain along the motion G = {:.3} / {:.3} rad/s per unit command (q2 / q3), gain K = 0.5 rad/s / G = {:.2} / {:.2} per rad, authority {:.3} / {:.3} of full scale (the correction of a 0.03 rad error), saturation {} ticks.\n",
            t.valve_gain[1], t.valve_gain[2], t.gain[1], t.gain[2], t.authority[1], t.authority[2], t.params.saturation_ticks
        );
    }
    let _ = writeln!(
        md,
        "Bounded: every revolution within {:.0} mm on the lab crane ({:.0} mm on another crane or load) and revolution {REVOLUTIONS} at most 1.2 × revolution 2. ΔP ripple: RMS of the true p_A − p_B above ~2 Hz over the run (a limit cycle of the trim would raise it).\n",
        1e3 * LAB_BOUND_M,
        1e3 * OTHER_BOUND_M
    );
    md.push_str("| crane | mode | end state | fault | tip max per revolution [mm] | bounded | ΔP ripple q2 / q3 [MPa] | end stop |\n|---|---|---|---|---|---|---|---|\n");
    for r in &s.runs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {:.3} / {:.3} | {} |",
            r.crane,
            r.mode,
            r.final_state,
            r.fault.as_deref().unwrap_or("–"),
            millimetres(&r.revolution_max_m),
            verdict(r),
            r.ripple_pa[1] / 1e6,
            r.ripple_pa[2] / 1e6,
            if r.end_stop { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        md,
        "\nFrom {OFFSET_RUNS} seeded starts within ±{OFFSET} on every joint (lab crane, seeds `{OFFSET_SEED:#x}`+, apart from the bake's):\n\n| mode | finished | tip max per revolution over the runs [mm] | mean of the runs' per-revolution max [mm] | after revolution 1: max \\|q − q_nom\\| q1 / q2 / q3 [rad], q4 [m] |\n|---|---|---|---|---|"
    );
    for o in &s.offsets {
        let _ = writeln!(
            md,
            "| {} | {} of {OFFSET_RUNS} | {} | {} | {:.4} / {:.4} / {:.4} / {:.4} |",
            o.mode,
            o.finished,
            millimetres(&o.revolution_max_m),
            millimetres(&o.revolution_mean_m),
            o.joint_max_after_first[0],
            o.joint_max_after_first[1],
            o.joint_max_after_first[2],
            o.joint_max_after_first[3]
        );
    }
    md.push_str("\nThe trim corrects the booms (q2, q3): a start offset there is pulled in within the first revolution, where open loop carries it through the motion. The slew is not observed (no gravity load about its axis) and the telescope barely (its own ΔP does not change with its extension), so their start offsets stay, and with them most of the tip's deviation from offset starts. From the nominal start on the crane it was recorded on, open loop already repeats the recording and the trim has little to correct. The tables are recorded at load points over the crane's envelope (core/FORMAT.md, \"Load points\"): the controller estimates the tip mass at rest and blends the feed-forward of the two points around it, so the lab tables carry 50 kg more along the plan in both modes; between load points the blend is not the crane's own recording, and the drift grows by about a millimetre a revolution (the rule's growth half fails). On another crane a table is refused at start (`StartOutOfTolerance`) or stopped by the expected-ΔP band, before any end stop: tables are per crane (its valves, frictions and transducer zeros are not in the load points).\n\n");
    Ok(Report {
        markdown: md,
        lines: lines(&s),
    })
}

/// The console lines: the lab runs, the offset starts, and how the other
/// cranes and the heavier load ended.
pub fn lines(s: &TrimStudy) -> Vec<String> {
    let mut out: Vec<String> = s
        .runs
        .iter()
        .filter(|r| r.crane == "lab")
        .map(|r| {
            format!(
                "trim study, lab {}: {}, per revolution {} mm (bounded: {}), ΔP ripple >2 Hz q2 / q3 {:.3} / {:.3} MPa",
                r.mode,
                r.final_state,
                millimetres(&r.revolution_max_m),
                verdict(r),
                r.ripple_pa[1] / 1e6,
                r.ripple_pa[2] / 1e6
            )
        })
        .collect();
    out.extend(s.offsets.iter().map(|o| {
        format!(
            "trim study, lab from {OFFSET_RUNS} ±{OFFSET} starts, {}: {} finished, max |q − q_nom| after revolution 1 q2 / q3 {:.4} / {:.4} rad",
            o.mode, o.finished, o.joint_max_after_first[1], o.joint_max_after_first[2]
        )
    }));
    for mode in ["open_loop", "trim"] {
        let others: Vec<&TrimRun> = s
            .runs
            .iter()
            .filter(|r| r.crane != "lab" && r.mode == mode)
            .collect();
        let finished = others
            .iter()
            .filter(|r| r.final_state == "finished")
            .count();
        let bounded = others.iter().filter(|r| verdict(r) == "yes").count();
        let end_stops = others.iter().filter(|r| r.end_stop).count();
        out.push(format!(
            "trim study, other cranes and loads, {mode}: {} runs, {finished} finished ({bounded} bounded), {} stopped, {end_stops} at an end stop",
            others.len(),
            others.len() - finished
        ));
    }
    out
}
