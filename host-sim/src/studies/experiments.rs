//! The experiments of the paper's Section VII in the paper's protocol: the
//! tables of the committed library (baked and calibrated on the lab crane)
//! replayed open loop on the lab crane, each experiment writing an MCAP
//! log, SVG figures and a markdown summary:
//! - circle open loop over several revolutions, deviation per revolution,
//!   and the same motion without the start-from-rest re-planning (Fig. 6);
//! - parabola open loop, joints against the plan (Fig. 7a);
//! - Monte Carlo of initial-configuration offsets and the envelope of the
//!   resulting trajectories (Fig. 7b), in parallel (rayon) with a progress
//!   bar;
//! - pressure-based estimation along the parabola with sensor noise
//!   (Figs. 5 and 8); the held-out evaluation of the estimators is in
//!   [`crate::studies::estimation`].

use crane_core::State;
use std::fmt::Write as _;

use crane_motions::plan::Plan;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::build::bake::{BakeSettings, EstimatorChoice};
use crate::error::SimError;
use crate::replays::mcap_log::write_mcap;
use crate::replays::replay::{metrics, replay, Metrics, ReplayLog, Scenario};
use crate::sim::cranes::SimCrane;
use crate::sim::sim_sessions::bake;
use crate::studies::plots::{joint_panels, line_chart, Series, BLACK_, BLUE, GREY, RED};
pub use crate::studies::study::{per_revolution, Context, Report};

fn metrics_row(label: &str, m: &Metrics, final_state: &str) -> String {
    format!(
        "| {label} | {final_state} | {:.1} | {:.1} | {:.1} | {:.4} / {:.4} / {:.4} |",
        1e3 * m.tip_max_m,
        1e3 * m.tip_rms_m,
        1e3 * m.tip_final_m,
        m.joint_max[1],
        m.joint_max[2],
        m.joint_max[3]
    )
}

const METRICS_HEADER: &str = "| run | end state | tip max [mm] | tip RMS [mm] | tip at end [mm] | max \\|q − q_nom\\| q2 / q3 [rad] / q4 [m] |\n|---|---|---|---|---|---|";

fn tip_xz(log: &ReplayLog, nominal: bool) -> Vec<(f64, f64)> {
    log.ticks
        .iter()
        .filter_map(|t| if nominal { t.tip_nominal } else { Some(t.tip) }.map(|p| (p[0], p[2])))
        .collect()
}

fn tip_deviation(log: &ReplayLog) -> Vec<(f64, f64)> {
    log.ticks
        .iter()
        .filter_map(|t| t.tip_off_plan().map(|d| (t.t, 1e3 * d)))
        .collect()
}

fn last_event(log: &ReplayLog) -> String {
    log.events.last().map_or_else(
        || "no events".into(),
        |e| format!("t = {:.2} s: {}", e.t, e.message),
    )
}

/// Circle, open loop, with and without the re-planning from rest (Fig. 6).
pub fn circle(ctx: &Context) -> Result<Report, SimError> {
    let table = ctx.table("circle")?;
    let plan = ctx.plan("circle")?;
    let log = ctx.replay(&table, [0.0; 4], ctx.seed)?;
    write_mcap(&log, &ctx.file("circle.mcap"))?;
    let (log_nr, plan_nr) = circle_not_replanned(ctx)?;
    write_mcap(&log_nr, &ctx.file("circle-no-replan.mcap"))?;
    circle_figures(ctx, &log, &log_nr)?;
    let (m, m_nr) = (metrics(&log), metrics(&log_nr));
    let revs = per_revolution(&log, &plan);
    let revs_nr = per_revolution(&log_nr, &plan_nr);
    let md = circle_markdown(
        (&log, &m, &revs),
        (&log_nr, &m_nr, &revs_nr),
        plan.cycle_time_s,
        table.len(),
    );
    let per_rev = |r: &[(f64, f64)]| {
        r.iter()
            .map(|x| format!("{:.1}", 1e3 * x.0))
            .collect::<Vec<_>>()
            .join(", ")
    };
    Ok(Report {
        markdown: md,
        lines: vec![
            format!(
                "circle: cycle {:.3} s; open-loop tip deviation max {:.1} mm, per revolution [{}] mm; end {}",
                plan.cycle_time_s.unwrap_or(f64::NAN),
                1e3 * m.tip_max_m,
                per_rev(&revs),
                log.final_state
            ),
            format!(
                "circle without re-planning: tip deviation max {:.1} mm, per revolution [{}] mm; end {} ({})",
                1e3 * m_nr.tip_max_m,
                per_rev(&revs_nr),
                log_nr.final_state,
                last_event(&log_nr)
            ),
        ],
    })
}

/// The circle recorded on the lab crane without the re-planning from rest
/// (the paper's Bezier estimator: a calibration from rest is meaningless
/// for a motion that starts at speed), replayed: its log and its plan.
fn circle_not_replanned(ctx: &Context) -> Result<(ReplayLog, Plan), SimError> {
    let mut no_rest_spec = ctx.spec("circle")?;
    no_rest_spec.motion.start_from_rest = false;
    // the jerk-limited profile is rest to rest by construction: the motion
    // at speed is the time-optimal one with free ends
    no_rest_spec.profile.method = crane_motions::spec::ProfileMethod::Toppra;
    let settings = BakeSettings {
        start_moving: true,
        estimator: EstimatorChoice::PaperBezier,
        ..ctx.settings
    };
    let no_rest = bake(&no_rest_spec, &ctx.nominal, &ctx.lab, &settings, [0; 16])?;
    let log = ctx.replay(&no_rest.table, [0.0; 4], ctx.seed)?;
    Ok((log, no_rest.plan))
}

/// Fig. 6's figures: the tip in the x-z plane and its deviation from the
/// plan, re-planned (`log`) and not (`log_nr`).
fn circle_figures(ctx: &Context, log: &ReplayLog, log_nr: &ReplayLog) -> Result<(), SimError> {
    line_chart(
        &ctx.file("circle-xz.svg"),
        "Circle in open loop (x-z plane): plan vs replay (cf. paper Fig. 6)",
        "x [m]",
        "z [m]",
        &[
            Series {
                label: "planned".into(),
                color: RED,
                points: tip_xz(log, true),
                dashed: true,
            },
            Series {
                label: "open loop, re-planned from rest".into(),
                color: BLUE,
                points: tip_xz(log, false),
                dashed: false,
            },
            Series {
                label: "open loop, not re-planned".into(),
                color: GREY,
                points: tip_xz(log_nr, false),
                dashed: false,
            },
        ],
    )?;
    line_chart(
        &ctx.file("circle-deviation.svg"),
        "Circle: boom-tip deviation from the plan",
        "t [s]",
        "deviation [mm]",
        &[
            Series {
                label: "re-planned from rest".into(),
                color: BLUE,
                points: tip_deviation(log),
                dashed: false,
            },
            Series {
                label: "not re-planned".into(),
                color: GREY,
                points: tip_deviation(log_nr),
                dashed: false,
            },
        ],
    )?;
    Ok(())
}

/// The circle's section of the summary: both replays' metrics, the
/// not-re-planned one's stop, the deviation per revolution, the cycle time
/// and the table.
fn circle_markdown(
    (log, m, revs): (&ReplayLog, &Metrics, &[(f64, f64)]),
    (log_nr, m_nr, revs_nr): (&ReplayLog, &Metrics, &[(f64, f64)]),
    cycle_time_s: Option<f64>,
    table_len: usize,
) -> String {
    let mut md = String::from("## Circle, open loop (Fig. 6)\n\n");
    let _ = writeln!(md, "{METRICS_HEADER}");
    let _ = writeln!(
        md,
        "{}",
        metrics_row("re-planned from rest", m, log.final_state.name())
    );
    let _ = writeln!(
        md,
        "{}",
        metrics_row("not re-planned", m_nr, log_nr.final_state.name())
    );
    let _ = writeln!(md, "\nWithout re-planning the recorded signal starts at speed while the crane starts at rest: {}.", last_event(log_nr));
    let _ = writeln!(md, "\nTip deviation per revolution [mm] (max / RMS):\n\n| revolution | re-planned | not re-planned |\n|---|---|---|");
    for (k, (a, b)) in revs.iter().zip(revs_nr).enumerate() {
        let _ = writeln!(
            md,
            "| {} | {:.1} / {:.1} | {:.1} / {:.1} |",
            k + 1,
            1e3 * a.0,
            1e3 * a.1,
            1e3 * b.0,
            1e3 * b.1
        );
    }
    let _ = writeln!(
        md,
        "\nCycle time {:.3} s per revolution; table {} bytes (`motions/library/circle.bin`, fingerprint {}).\n\nFigures: `circle-xz.svg`, `circle-deviation.svg`; logs: `circle.mcap`, `circle-no-replan.mcap`.\n",
        cycle_time_s.unwrap_or(f64::NAN),
        table_len,
        log.fingerprint
    );
    md
}

fn joint_series(
    log: &ReplayLog,
    label: &str,
    color: plotters::style::RGBColor,
    pick: impl Fn(&crate::replays::replay::Tick) -> Option<[f64; 4]>,
    dashed: bool,
) -> [Series; 4] {
    std::array::from_fn(|j| Series {
        label: label.to_string(),
        color,
        points: log
            .ticks
            .iter()
            .filter_map(|t| pick(t).map(|q| (t.t, q[j])))
            .collect(),
        dashed,
    })
}

/// Parabola, open loop (Fig. 7a), and the estimation along it (Figs. 5, 8).
pub fn parabola(ctx: &Context) -> Result<Report, SimError> {
    let table = ctx.table("parabola")?;
    let plan = ctx.plan("parabola")?;
    let log = ctx.replay(&table, [0.0; 4], ctx.seed)?;
    write_mcap(&log, &ctx.file("parabola.mcap"))?;
    let m = metrics(&log);
    let [a, b, c, d] = joint_series(&log, "planned", RED, |t| t.q_nominal, true);
    let [e, f, g, h] = joint_series(&log, "open loop", BLUE, |t| t.sample.map(|_| t.q), false);
    joint_panels(
        &ctx.file("parabola-joints.svg"),
        "Parabola in open loop: joints vs plan (cf. paper Fig. 7a)",
        "t [s]",
        [vec![a, e], vec![b, f], vec![c, g], vec![d, h]],
    )?;
    // estimation (the same replay: sensor noise on)
    let [a, b, c, d] = joint_series(&log, "true", BLUE, |t| t.sample.map(|_| t.q), false);
    let [e, f, g, h] = joint_series(&log, "estimated from ΔP", BLACK_, |t| t.estimate, false);
    let [i, j, k, l] = joint_series(&log, "planned", RED, |t| t.q_nominal, true);
    joint_panels(
        &ctx.file("parabola-estimation.svg"),
        "Parabola: joint positions estimated from differential pressure (cf. paper Figs. 5, 8)",
        "t [s]",
        [vec![i, a, e], vec![j, b, f], vec![k, c, g], vec![l, d, h]],
    )?;
    let mut md = String::from("## Parabola, open loop (Fig. 7a)\n\n");
    let _ = writeln!(md, "{METRICS_HEADER}");
    let _ = writeln!(
        md,
        "{}",
        metrics_row("lab crane", &m, log.final_state.name())
    );
    let _ = writeln!(
        md,
        "\nDuration {:.3} s; table {} bytes. Figures: `parabola-joints.svg`; log `parabola.mcap`.\n",
        plan.trajectory.duration(),
        table.len()
    );
    let _ = writeln!(
        md,
        "## Pressure-based estimation along the parabola (Figs. 5, 8)\n\nThis replay, sensor noise on: the calibrated pressure map (table `parabola`) against the table's nominal positions as the estimate.\n\n| joint | estimate RMS | estimate max | nominal-positions RMS | nominal-positions max |\n|---|---|---|---|---|"
    );
    for jn in 0..4 {
        let _ = writeln!(
            md,
            "| q{} | {:.4} | {:.4} | {:.4} | {:.4} |",
            jn + 1,
            m.estimate_rms[jn],
            m.estimate_max[jn],
            m.joint_rms[jn],
            m.joint_max[jn]
        );
    }
    let _ = writeln!(
        md,
        "\n(rad for q1–q3, m for q4; q1, the slew, is not observed: its estimate is the nominal). Figure: `parabola-estimation.svg`. Held-out figures: the estimation section below.\n"
    );
    let report = Report {
        markdown: md,
        lines: vec![
            format!(
                "parabola: duration {:.3} s; open-loop tip deviation max {:.1} mm, RMS {:.1} mm; end {}",
                plan.trajectory.duration(),
                1e3 * m.tip_max_m,
                1e3 * m.tip_rms_m,
                log.final_state
            ),
            format!(
                "parabola estimation, this replay: RMS q2 {:.4} q3 {:.4} rad, q4 {:.4} m (nominal positions: {:.4} / {:.4} / {:.4})",
                m.estimate_rms[1], m.estimate_rms[2], m.estimate_rms[3], m.joint_rms[1], m.joint_rms[2], m.joint_rms[3]
            ),
        ],
    };
    Ok(report)
}

/// The reference integration step of the accuracy comparison \[s\]:
/// 0.25 ms, a quarter of the 1 ms fixed step the simulator was validated at.
pub const REFERENCE_DT: f64 = 2.5e-4;

/// How far a replay at one integration step lands from the same replay at
/// [`REFERENCE_DT`]: the largest differences over the ticks both ran.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepAccuracy {
    /// Largest boom-tip distance \[m\].
    pub tip_m: f64,
    /// Largest |Δq| per joint [rad, rad, rad, m].
    pub joints: [f64; 4],
    /// Ticks compared.
    pub ticks: usize,
}

/// `table` replayed open loop on `crane` at step `dt` and at
/// [`REFERENCE_DT`] from its nominal start (the same sensor noise), compared
/// tick by tick.
pub fn step_accuracy(table: &[u8], crane: &SimCrane, dt: f64) -> Result<StepAccuracy, SimError> {
    let run = |step: f64| {
        let plant = crane.plant.clone().with_step(step);
        let mut sensors = crane.sensors(crate::replays::golden::GOLDEN_SEED);
        replay(table, &plant, &mut sensors, [0.0; 4], &Scenario::NOMINAL)
    };
    let (a, b) = (run(dt)?, run(REFERENCE_DT)?);
    let mut d = StepAccuracy {
        tip_m: 0.0,
        joints: [0.0; 4],
        ticks: 0,
    };
    for (x, y) in a.ticks.iter().zip(&b.ticks) {
        let tip = x
            .tip
            .iter()
            .zip(&y.tip)
            .map(|(p, q)| (p - q).powi(2))
            .sum::<f64>()
            .sqrt();
        d.tip_m = d.tip_m.max(tip);
        for (m, (p, q)) in d.joints.iter_mut().zip(x.q.iter().zip(&y.q)) {
            *m = m.max((p - q).abs());
        }
        d.ticks += 1;
    }
    Ok(d)
}

/// The Monte Carlo's running summary: the envelope of the joints per
/// table sample, the finished runs, and the run with the largest tip
/// deviation (its log, for the MCAP).
struct Envelope {
    lo: Vec<[f64; 4]>,
    hi: Vec<[f64; 4]>,
    finished: usize,
    worst: Option<(f64, ReplayLog)>,
}

impl Envelope {
    fn new(samples: usize) -> Envelope {
        Envelope {
            lo: vec![[f64::INFINITY; 4]; samples],
            hi: vec![[f64::NEG_INFINITY; 4]; samples],
            finished: 0,
            worst: None,
        }
    }

    /// Folds one run in.
    fn add(mut self, log: ReplayLog) -> Envelope {
        if log.final_state == State::Finished {
            self.finished += 1;
        }
        for t in &log.ticks {
            let Some(i) = t.sample else { continue };
            if let (Some(lo), Some(hi)) = (self.lo.get_mut(i as usize), self.hi.get_mut(i as usize))
            {
                for j in 0..4 {
                    lo[j] = lo[j].min(t.q[j]);
                    hi[j] = hi[j].max(t.q[j]);
                }
            }
        }
        let tip = metrics(&log).tip_max_m;
        if self.worst.as_ref().is_none_or(|(w, _)| tip > *w) {
            self.worst = Some((tip, log));
        }
        self
    }

    /// Two summaries of disjoint runs as one.
    fn merge(mut self, other: Envelope) -> Envelope {
        for (a, b) in self.lo.iter_mut().zip(&other.lo) {
            for j in 0..4 {
                a[j] = a[j].min(b[j]);
            }
        }
        for (a, b) in self.hi.iter_mut().zip(&other.hi) {
            for j in 0..4 {
                a[j] = a[j].max(b[j]);
            }
        }
        self.finished += other.finished;
        if let Some((tip, log)) = other.worst {
            if self.worst.as_ref().is_none_or(|(w, _)| tip > *w) {
                self.worst = Some((tip, log));
            }
        }
        self
    }
}

/// The Monte Carlo's runs, in parallel: each run starts from a seeded
/// offset (uniform in ±`ctx.monte_carlo_offset` on every moving joint; the
/// slew only if the plan moves it) and is folded into the envelope as it
/// ends, and only the worst run's log is kept, so memory does not grow
/// with the number of runs. Returns the envelope and the wall time [s].
fn offset_runs(ctx: &Context, table: &[u8], plan: &Plan) -> Result<(Envelope, f64), SimError> {
    let n = ctx.monte_carlo_runs;
    let bar = if ctx.progress {
        ProgressBar::with_draw_target(Some(n as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "monte carlo {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let samples = plan.trajectory.q.len();
    let slew_still = plan
        .trajectory
        .q
        .iter()
        .all(|q| q[0] == plan.trajectory.q[0][0]);
    let envelope = (0..n)
        .into_par_iter()
        .map(|run| {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + run as u64);
            let offset: [f64; 4] = std::array::from_fn(|j| {
                if j == 0 && slew_still {
                    0.0
                } else {
                    rng.gen_range(-ctx.monte_carlo_offset..=ctx.monte_carlo_offset)
                }
            });
            let log = ctx.replay(table, offset, 5000 + run as u64);
            bar.inc(1);
            log
        })
        .try_fold(
            || Envelope::new(samples),
            |acc, log| log.map(|l| acc.add(l)),
        )
        .try_reduce(|| Envelope::new(samples), |a, b| Ok(a.merge(b)))?;
    bar.finish_and_clear();
    Ok((envelope, started.elapsed().as_secs_f64()))
}

/// The envelope's widest spread over the run and its spread at the end,
/// per joint.
fn envelope_widths(lo: &[[f64; 4]], hi: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
    let widest = std::array::from_fn(|j| {
        lo.iter()
            .zip(hi)
            .filter(|(a, _)| a[j].is_finite())
            .map(|(a, b)| b[j] - a[j])
            .fold(0.0, f64::max)
    });
    let at_end = std::array::from_fn(|j| {
        lo.iter()
            .zip(hi)
            .rev()
            .find(|(a, _)| a[j].is_finite())
            .map_or(f64::NAN, |(a, b)| b[j] - a[j])
    });
    (widest, at_end)
}

/// Fig. 7b: the planned joints and the envelope of the runs, per joint.
fn envelope_figure(
    ctx: &Context,
    plan: &Plan,
    lo: &[[f64; 4]],
    hi: &[[f64; 4]],
) -> Result<(), SimError> {
    let dt = plan.trajectory.dt;
    let band = |j: usize, v: &[[f64; 4]]| -> Vec<(f64, f64)> {
        v.iter()
            .enumerate()
            .filter(|(_, q)| q[j].is_finite())
            .map(|(i, q)| (i as f64 * dt, q[j]))
            .collect()
    };
    let panels: [Vec<Series>; 4] = std::array::from_fn(|j| {
        vec![
            Series {
                label: "planned".into(),
                color: RED,
                points: plan
                    .trajectory
                    .q
                    .iter()
                    .enumerate()
                    .map(|(i, q)| (i as f64 * dt, q[j]))
                    .collect(),
                dashed: true,
            },
            Series {
                label: "envelope (min)".into(),
                color: BLUE,
                points: band(j, lo),
                dashed: false,
            },
            Series {
                label: "envelope (max)".into(),
                color: BLUE,
                points: band(j, hi),
                dashed: false,
            },
        ]
    });
    joint_panels(
        &ctx.file("monte-carlo-envelope.svg"),
        &format!("Parabola: {} open-loop runs from offset starts (±{} rad/m), envelope (cf. paper Fig. 7b)", ctx.monte_carlo_runs, ctx.monte_carlo_offset),
        "t [s]",
        panels,
    )
}

/// Monte Carlo of initial offsets on a baked motion (Fig. 7b): the runs,
/// the worst run's MCAP log, the envelope figure and the report.
pub fn monte_carlo(ctx: &Context, table: &[u8], plan: &Plan) -> Result<Report, SimError> {
    let n = ctx.monte_carlo_runs;
    let (envelope, elapsed) = offset_runs(ctx, table, plan)?;
    let Envelope {
        lo,
        hi,
        finished,
        worst,
    } = envelope;
    if let Some((_, log)) = &worst {
        write_mcap(log, &ctx.file("monte-carlo-worst.mcap"))?;
    }
    envelope_figure(ctx, plan, &lo, &hi)?;
    let (width, final_width) = envelope_widths(&lo, &hi);
    let mut md = format!(
        "## Monte Carlo of initial offsets (Fig. 7b)\n\n{n} runs, offsets uniform in ±{} rad (m) on every moving joint, seeded; {finished} finished, {} aborted by the supervisor (the runs' throughput depends on the machine: the demo's console and `crane-sim bench` report it).\n\n| joint | widest envelope | envelope at the end |\n|---|---|---|\n",
        ctx.monte_carlo_offset,
        n - finished,
    );
    for j in 0..4 {
        let _ = writeln!(
            md,
            "| q{} | {:.4} | {:.4} |",
            j + 1,
            width[j],
            final_width[j]
        );
    }
    let _ = writeln!(
        md,
        "\nFigure: `monte-carlo-envelope.svg`; worst run's log: `monte-carlo-worst.mcap`.\n"
    );
    Ok(Report {
        markdown: md,
        lines: vec![format!(
            "monte carlo: {n} runs ({finished} finished), {:.1} runs/s; envelope width at the end q2 {:.4} q3 {:.4} rad q4 {:.4} m (start ±{})",
            n as f64 / elapsed,
            final_width[1],
            final_width[2],
            final_width[3],
            ctx.monte_carlo_offset
        )],
    })
}

/// The library's tables replayed from their nominal start on the lab crane
/// and on the context's fleet cranes: what a
/// table recorded and calibrated on one crane does on another.
pub fn fleet(ctx: &Context) -> Result<Report, SimError> {
    let mut md = String::from("## The same tables on the fleet

Each table of the library replayed from its nominal start (2 s armed at rest, then start) on the lab crane it was recorded on and on five fleet cranes (`--crane fleet:SEED`, spread in `host-sim/src/sim/cranes.rs`).\n\n| motion | crane | end state | fault | tip max [mm] | tip at end [mm] | end-stop contact |\n|---|---|---|---|---|---|---|\n");
    let mut lines = Vec::new();
    for motion in ["circle", "parabola"] {
        let table = ctx.table(motion)?;
        let mut refused = 0;
        for on in std::iter::once(&ctx.lab).chain(&ctx.fleet) {
            let label = &on.label;
            let mut sensors = on.sensors(ctx.seed);
            let log = replay(
                &table,
                &on.plant,
                &mut sensors,
                [0.0; 4],
                &Scenario::NOMINAL,
            )?;
            let m = metrics(&log);
            refused += usize::from(log.fault.as_deref() == Some("StartOutOfTolerance"));
            let _ = writeln!(
                md,
                "| {motion} | {label} | {} | {} | {:.1} | {:.1} | {} |",
                log.final_state,
                log.fault.as_deref().unwrap_or("–"),
                1e3 * m.tip_max_m,
                1e3 * m.tip_final_m,
                if log.joint_limit_contact { "yes" } else { "no" }
            );
        }
        lines.push(format!(
            "fleet: {motion} table refused at start on {refused} of {} fleet cranes",
            ctx.fleet.len()
        ));
    }
    md.push_str("\nA fleet crane's payload and transducer offsets change its static pressures; the rest map of a table calibrated on the lab crane reads them as a pose offset and the start check refuses the start. Tables are per crane: bake (record and calibrate) on each machine, `crane-sim bake SPEC --crane fleet:SEED`.\n\n");
    Ok(Report {
        markdown: md,
        lines,
    })
}

/// Runs every experiment and writes `summary.md`.
pub fn run_all(ctx: &Context) -> Result<Vec<String>, SimError> {
    crate::error::create_dir(&ctx.out)?;
    let circle = circle(ctx)?;
    let parabola = parabola(ctx)?;
    let mc = monte_carlo(ctx, &ctx.table("parabola")?, &ctx.plan("parabola")?)?;
    let estimation = crate::studies::estimation::report(ctx)?;
    let fleet = fleet(ctx)?;
    let trim = crate::studies::trim_study::report(ctx)?;
    let profiles = crate::studies::profile_study::report(ctx)?;
    let mut md = String::from(
        "# crane-sim demo: summary\n\n\
         Written by the main job, `cargo run --release -p crane-sim -- demo`, as \
         `out/summary.md` (the figures and logs it names are beside it in `out/`); \
         `docs/results.md` is this file, and CI checks that the two match.\n\n",
    );
    let _ = writeln!(
        md,
        "Protocol of the paper: every table was recorded and calibrated on the lab crane (`host-sim/params/lab-crane.toml`: payload {:.0} kg, direction-asymmetric valve edges, overlap, null offset and hysteresis per valve, transducer offsets, sensor noise {:.0} kPa) and is replayed open loop on it; fleet cranes are seeded variations of it.\n",
        ctx.lab.params.payload_kg,
        ctx.lab.params.sensors.noise_pa / 1e3
    );
    let mut lines = Vec::new();
    for r in [circle, parabola, profiles, mc, fleet, trim, estimation] {
        md.push_str(&r.markdown);
        lines.extend(r.lines);
    }
    crane_motions::output::write_atomically(&ctx.file("summary.md"), md.as_bytes())
        .map_err(SimError::from)?;
    Ok(lines)
}
