//! The bake's oil points (FORMAT.md, "Oil points"): the oil temperatures a
//! table serves, and the nominal-ΔP offset rows measured at each, at each
//! of its load anchors, with the telescope's drift from its plan (one row
//! set per point, the anchors' runs pooled).
//!
//! The pressure map, its bands and the supervision limits are fitted at
//! the oil's reference temperature, as before. Then the finished table is
//! replayed open loop (supervision and bands off, so that every run plays
//! to its end) at each load anchor (the lightest, the middle and the
//! heaviest load point, [`load_anchors`]) from `OIL_RUNS` seeded starts
//! within ±`calibration_offset`, once at each oil point and once at the
//! reference temperature with the same seeds (same starts, same sensor
//! noise); a point's offset row is the mean over the runs of the filtered
//! ΔP at that temperature minus at the reference, over the nominal rows
//! the offset row stands for ([`OIL_ROW_STRIDE`]). The controller blends
//! the anchors by the tip mass it estimated at rest, as it blends the
//! load points' rows. That is what a technician's commissioning does on a
//! real crane: the same motion recorded from cold and again warm, with the
//! grapple empty, half loaded and at the rated load.
//!
//! Measured on the lab crane with the rows of one temperature (the library's
//! parabola and circle, nominal ΔP shifted to one temperature, `crane-sim
//! working-day --vary payload` at a fixed 20 or 70 °C, 100 runs): with
//! the rows recorded at 40 °C every run aborted (`PressureOffBand`,
//! `DeviationExceeded`; boom estimates 0.009–0.014 RMS, the baseline's
//! 0.010–0.012); with the offsets, 100 / 100 (parabola) and 100 / 98
//! (circle) finished, boom estimates 0.002–0.005 RMS. Offsets taken from
//! closed-loop tracking runs instead miss the telescope by 120 kPa within
//! 0.8 s of the hot parabola: the open-loop motion is what the controller
//! plays, so it is what the offsets are measured on.
//!
//! Why three anchors: the oil's effect on the ΔP a motion takes depends on
//! the load. With one set of offsets measured at the middle load point,
//! the campaign's healthy runs at the envelope's corners (`crane-sim
//! campaign --envelope`, 100 a motion) finished 13 and 0 of 100 on
//! pile-to-bunk at 220 kg and 20 / 70 °C, the circle 93 and 61; one set
//! measured at 220 kg instead finished 86 and 81 there but 0–3 of 100 at
//! 72 and 146 kg. Three anchors blended by load: 85 / 76 at 220 kg (most
//! of the rest refused at start, pile-to-bunk's start check), 88–96 at 72
//! and 146 kg; the circle 94–100 at every corner. The working day with
//! the tip mass, the oil and the zeros drawn together (`crane-sim
//! working-day`, 1,000 runs) stopped 3, not 9, circles and 13, not 47,
//! pile-to-bunk runs once running. A trim table is measured
//! `bake::TRIM_OIL_PASSES` = 5 times (each pass with the previous pass's
//! offsets and drift in the table, see [`measure`]; the figures there).
//!
//! At rest the temperature moves the ΔP only through the leakage over the
//! armed rest (row 0's offset), and the controller judges the tip mass's
//! rest estimate against the first load point's rest row with the
//! lightest anchor's offset (FORMAT.md, "Load points").

use rayon::prelude::*;

use crane_core::encode::{OilSpec, TableSpec};
use crane_core::mirror::MAX_DOMAIN_PA;
use crane_core::{Celsius, JointPos, OilSensorCalibration, Pascal, State};
use crane_core::{MAX_OIL_DRIFT, OIL_DRIFT_JOINTS};

use crate::build::load_points::Loads;
use crate::build::sessions::{
    seeded_start, CraneDescription, RunConditions, RunRequest, SessionKind, Sessions,
};
use crate::error::SimError;

/// Open-loop runs per oil point (and as many at the reference): 8, as many
/// as a commissioning technician can make in a few minutes per
/// temperature; the offsets' run-to-run spread (start offsets, noise) is
/// averaged down by √8.
pub const OIL_RUNS: u64 = 8;

/// Seed of the first of those runs, disjoint from the calibration
/// (`0xCA11_B000`+), start-check, validation and load-fit seeds.
pub const OIL_SEED: u64 = 0x0E11_0000;

/// How far beyond the outer oil points a start is accepted [°C]: 1 K, the
/// reference transmitter's accuracy; beyond it the offsets are
/// extrapolated flat, which no measurement backs.
pub const OIL_RANGE_MARGIN_C: f64 = 1.0;

/// The oil points of a crane whose plant file states its oil and its
/// envelope: the envelope's coldest and hottest temperatures, the oil's
/// reference temperature and the midpoints between (5 points: the viscous
/// friction goes as the square root of a viscosity that falls tenfold from
/// 20 to 70 °C, and piecewise-linear over 5 points follows it within 4%);
/// 5 evenly over the range if the reference lies outside it. `None`: the
/// table does not read the temperature.
pub fn oil_points(crane: &CraneDescription<'_>) -> Option<Vec<f64>> {
    let oil = crane.params.oil?;
    let [cold, hot] = crane.params.envelope?.oil_temperature_c;
    let reference = oil.reference_temperature_c;
    // (the plant file's envelope check orders them; NaN cannot get here)
    if cold.partial_cmp(&hot) != Some(std::cmp::Ordering::Less) {
        return None;
    }
    Some(if cold < reference && reference < hot {
        vec![
            cold,
            (cold + reference) / 2.0,
            reference,
            (reference + hot) / 2.0,
            hot,
        ]
    } else {
        (0..5)
            .map(|k| cold + (hot - cold) * k as f64 / 4.0)
            .collect()
    })
}

/// Nominal rows per offset row: at least 2. The offsets follow the motion
/// slowly (the oil changes the friction and the leakage, not the plan),
/// and three load anchors at one row each would not fit the circle's
/// table within the 224 KiB a selection checks (about 256 KB; 219 KB at 2
/// before the telescope drift rows and the pressure-residual models, with
/// which the circle's needs 3: `measure` takes the finest that fits).
/// Each offset row is the mean of the nominal rows it stands for.
pub const OIL_ROW_STRIDE: u8 = 2;

/// The coarsest offset row stride `measure` goes to for a table to fit:
/// 8 (the offsets then move every 8 nominal rows; a table that needs more
/// is refused by the library build's size check).
pub const MAX_OIL_ROW_STRIDE: u8 = 8;

/// The load anchors of `loads`' load points the offsets are measured at:
/// the lightest, the middle and the heaviest for an odd count of three or
/// more (the working day's running stops sat at the heavy loads and the
/// oil's ends with offsets of the middle load alone, and offsets of the
/// heaviest alone fit the heavy corner and miss the light one), the two
/// ends for an even count, the one point of a table of one.
pub fn load_anchors(loads: &Loads) -> Vec<f64> {
    let k = loads.points.len();
    let picks: &[usize] = match k {
        0 => &[],
        1 => &[0],
        _ if k % 2 == 1 => &[0, k / 2, k - 1],
        _ => &[0, k - 1],
    };
    picks
        .iter()
        .filter_map(|&i| loads.points.get(i).copied())
        .collect()
}

/// The oil points of `spec` measured on `crane` (see the module doc), from
/// runs at each of `loads`' load anchors ([`load_anchors`]) from starts
/// within ±`offset`, `passes` times (a trim table
/// `bake::TRIM_OIL_PASSES`: each pass with the previous pass's offsets and
/// drift in the table, since its trim acts on the estimate, so the motion
/// it makes at another temperature depends on them).
pub fn measure(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    loads: &Loads,
    points: &[f64],
    offset: f64,
    passes: usize,
) -> Result<OilSpec, SimError> {
    let anchors = load_anchors(loads);
    let rows = spec.nominal_dp.len();
    let zero_oil = |row_stride: u8| {
        let oil_rows = crane_core::table::oil_row_count(rows, usize::from(row_stride));
        OilSpec {
            points: points.iter().map(|t| Celsius::from_f64(*t)).collect(),
            load_anchors: u8::try_from(anchors.len()).unwrap_or(1),
            row_stride,
            offsets: vec![
                vec![vec![[Pascal::from_raw(0); 4]; oil_rows]; points.len()];
                anchors.len()
            ],
            drift: vec![vec![[JointPos::from_raw(0); OIL_DRIFT_JOINTS]; oil_rows]; points.len()],
            range: (
                Celsius::from_f64(points.first().copied().unwrap_or(0.0) - OIL_RANGE_MARGIN_C),
                Celsius::from_f64(points.last().copied().unwrap_or(0.0) + OIL_RANGE_MARGIN_C),
            ),
            sensor: OilSensorCalibration::REFERENCE,
        }
    };
    // the finest stride from OIL_ROW_STRIDE on at which the signed table
    // fits the 224 KiB a selection checks (the circle's needs 3 with the
    // pressure-residual models)
    let fits = |row_stride: u8| {
        let mut trial = spec.clone();
        trial.oil = zero_oil(row_stride);
        crane_core::encode::encode(&trial).is_ok_and(|b| {
            b.len() + crane_core::signature::TRAILER_LEN <= crane_core::image::MAX_TABLE_BYTES
        })
    };
    let row_stride = (OIL_ROW_STRIDE..=MAX_OIL_ROW_STRIDE)
        .find(|s| fits(*s))
        .unwrap_or(MAX_OIL_ROW_STRIDE);
    let mut oil = zero_oil(row_stride);
    for _ in 0..passes.max(1) {
        let mut played = crate::build::provisional::unsupervised_open(spec.clone());
        played.oil = oil.clone();
        let bytes = crane_core::encode::encode(&played)?;
        let stride = u32::from(spec.nominal_stride.max(1));
        // per anchor the reference (set 0) and every oil point, every play
        // asked before any error is returned (a commissioning stage lists
        // them all)
        let temperatures: Vec<Option<f64>> = std::iter::once(None)
            .chain(points.iter().copied().map(Some))
            .collect();
        let plays: Vec<(usize, f64, Option<f64>)> = anchors
            .iter()
            .enumerate()
            .flat_map(|(a, kg)| {
                let base = a * temperatures.len();
                temperatures
                    .iter()
                    .enumerate()
                    .map(move |(set, t)| (base + set, *kg, *t))
            })
            .collect();
        let sets: Vec<_> = plays
            .par_iter()
            .map(|(set, kg, t)| mean_rows(&bytes, sessions, *set, *kg, *t, offset, stride, rows))
            .collect::<Vec<_>>();
        let sets = crate::error::in_order(sets)?;
        oil.offsets = sets
            .chunks(temperatures.len())
            .map(|at_anchor| {
                let (reference, measured) = at_anchor.split_first()?;
                Some(
                    measured
                        .iter()
                        .map(|at_t| offset_rows(&dp_of(at_t), &dp_of(reference), row_stride))
                        .collect(),
                )
            })
            .collect::<Option<_>>()
            .unwrap_or_default();
        oil.drift = drift_rows(&sets, temperatures.len(), row_stride);
    }
    Ok(oil)
}

/// The mean filtered ΔP [Pa], booms' deviation from their nominal [rad]
/// and telescope deviation from its nominal extension less the run's start
/// offset [m] at one nominal row, over the runs that reached it.
#[derive(Debug, Clone, Copy)]
struct RowMean {
    dp: [f64; 4],
    booms: [f64; 2],
    telescope: f64,
}

/// One nominal row's means in a set of runs (`None`: no run reached it).
type RowSet = Option<RowMean>;

/// The filtered-ΔP column of a set's row means.
fn dp_of(rows: &[Option<RowMean>]) -> Vec<Option<[f64; 4]>> {
    rows.iter().map(|r| r.map(|r| r.dp)).collect()
}

/// The drift rows of every oil point (FORMAT.md "Oil points"): per offset
/// row, the mean over the load anchors and the `stride` nominal rows it
/// stands for, of
///
/// - the booms' deviation from their nominal at the point less at the
///   reference (the same starts): how far the oil moves the booms from the
///   motion the map was fitted on. The offsets take the ΔP of that out
///   with the friction's, so without it the map reads the crane at the
///   reference's motion: on the lab crane's library at 146 kg and 20 or
///   70 °C, with the drift rows zeroed, the booms' estimate was biased
///   1.0–6.4 mrad RMS, about their departure (1.0–5.8), and with them
///   0.4–2.2 (`cargo run --release -p crane-sim --example oil_drift`);
/// - the telescope's deviation from its plan at the point, each run's
///   start offset taken out: the open-loop motion's own departure from
///   the plan (the feed-forward does not carry the telescope exactly: on
///   fleet crane 1's circle, baked on it, 2 mm on average) and the oil's
///   (the lab crane's pile-to-bunk runs 8 mm ahead of its 40 °C motion at
///   20 °C and 11 mm behind at 70 °C), neither of which the pressures see.
///
/// Neither depends much on the load (the telescope's the same within 0.3
/// mm at 72, 146 and 220 kg; the booms' within 0.5 mrad RMS on the
/// parabolas and pile-to-bunk, 1–2 on the circle's outer boom), so the
/// anchors' runs are pooled. `sets` holds the anchors' sets, `per_anchor`
/// each: the reference, then every point. Each value is held to the
/// format's ±[`MAX_OIL_DRIFT`].
fn drift_rows(
    sets: &[Vec<Option<RowMean>>],
    per_anchor: usize,
    stride: u8,
) -> Vec<Vec<[JointPos; OIL_DRIFT_JOINTS]>> {
    let points = per_anchor.saturating_sub(1);
    (1..=points)
        .map(|point| {
            // each anchor's (reference, point) row means
            let pairs: Vec<(&[RowSet], &[RowSet])> = sets
                .chunks(per_anchor)
                .filter_map(|at_anchor| {
                    Some((
                        at_anchor.first()?.as_slice(),
                        at_anchor.get(point)?.as_slice(),
                    ))
                })
                .collect();
            let rows = pairs.first().map_or(0, |(_, d)| d.len());
            let stride = usize::from(stride.max(1));
            (0..rows.div_ceil(stride))
                .map(|row| {
                    let nominal_rows = row * stride..(row * stride + stride).min(rows);
                    let mut sum = [0.0f64; OIL_DRIFT_JOINTS];
                    let mut n = [0usize; OIL_DRIFT_JOINTS];
                    for (reference, at_t) in &pairs {
                        for r in nominal_rows.clone() {
                            let (Some(Some(t)), reference) = (at_t.get(r), reference.get(r)) else {
                                continue;
                            };
                            if let Some(Some(reference)) = reference {
                                for k in 0..2 {
                                    sum[k] += t.booms[k] - reference.booms[k];
                                    n[k] += 1;
                                }
                            }
                            sum[2] += t.telescope;
                            n[2] += 1;
                        }
                    }
                    let limit = MAX_OIL_DRIFT.to_f64();
                    std::array::from_fn(|k| {
                        let mean = if n[k] == 0 { 0.0 } else { sum[k] / n[k] as f64 };
                        JointPos::from_f64(mean.clamp(-limit, limit))
                    })
                })
                .collect()
        })
        .collect()
}

/// The offset rows of one oil point: per offset row, the mean over the
/// `stride` nominal rows it stands for of the filtered ΔP at the point
/// (`at_t`) less at the reference (rows a run at either temperature did
/// not reach, none when every run plays to its end, count for nothing; an
/// offset row with none keeps 0), held to the format's ±2²⁶ Pa.
fn offset_rows(
    at_t: &[Option<[f64; 4]>],
    reference: &[Option<[f64; 4]>],
    stride: u8,
) -> Vec<[Pascal; 4]> {
    let differences: Vec<Option<[f64; 4]>> = at_t
        .iter()
        .zip(reference)
        .map(|(a, r)| match (a, r) {
            (Some(a), Some(r)) => Some(std::array::from_fn(|j| a[j] - r[j])),
            _ => None,
        })
        .collect();
    differences
        .chunks(usize::from(stride.max(1)))
        .map(|rows| {
            let reached: Vec<&[f64; 4]> = rows.iter().flatten().collect();
            if reached.is_empty() {
                return [Pascal::from_raw(0); 4];
            }
            std::array::from_fn(|j| {
                let mean = reached.iter().map(|d| d[j]).sum::<f64>() / reached.len() as f64;
                let limit = f64::from(MAX_DOMAIN_PA);
                Pascal::from_raw(mean.round().clamp(-limit, limit) as i32)
            })
        })
        .collect()
}

/// The filtered ΔP at every nominal row (running ticks whose sample is a
/// multiple of `stride`), averaged over the [`OIL_RUNS`] runs of the table
/// `bytes` at tip mass `kg` and oil temperature `oil_c` (None: the
/// reference); `set` numbers the temperature (0: the reference) in the
/// sessions' indices.
#[allow(clippy::too_many_arguments)]
fn mean_rows(
    bytes: &[u8],
    sessions: &dyn Sessions,
    set: usize,
    kg: f64,
    oil_c: Option<f64>,
    offset: f64,
    stride: u32,
    rows: usize,
) -> Result<Vec<Option<RowMean>>, SimError> {
    let mut sum = vec![[0.0f64; 4]; rows];
    let mut booms = vec![[0.0f64; 2]; rows];
    let mut telescope = vec![0.0f64; rows];
    let mut n = vec![0u32; rows];
    // every run asked before the first error is returned
    let logs: Vec<Result<_, SimError>> = (0..OIL_RUNS)
        .map(|run| {
            let seed = OIL_SEED.wrapping_add(run);
            sessions.play(
                bytes,
                &RunRequest {
                    kind: SessionKind::OilPoint,
                    index: set * OIL_RUNS as usize + run as usize,
                    seed,
                    start: seeded_start(seed, offset),
                    rest_only: false,
                    conditions: RunConditions::Under {
                        tip_mass_kg: kg,
                        oil_c,
                    },
                },
            )
        })
        .collect();
    for log in logs {
        let log = log?;
        // the telescope's deviation at the run's first running tick: its
        // start offset, which the reference switch's edge measures
        let mut start_offset = None;
        for tick in log.ticks.iter().filter(|t| t.state == State::Running) {
            let Some(nominal) = tick.q_nominal else {
                continue;
            };
            let start_offset = *start_offset.get_or_insert(tick.q[3] - nominal[3]);
            let Some(sample) = tick.sample.filter(|s| s % stride == 0) else {
                continue;
            };
            let row = (sample / stride) as usize;
            if let (Some(s), Some(b), Some(q4), Some(k)) = (
                sum.get_mut(row),
                booms.get_mut(row),
                telescope.get_mut(row),
                n.get_mut(row),
            ) {
                for (acc, v) in s.iter_mut().zip(tick.filtered_dp) {
                    *acc += f64::from(v);
                }
                b[0] += tick.q[1] - nominal[1];
                b[1] += tick.q[2] - nominal[2];
                *q4 += tick.q[3] - nominal[3] - start_offset;
                *k += 1;
            }
        }
    }
    Ok(sum
        .into_iter()
        .zip(booms)
        .zip(telescope)
        .zip(n)
        .map(|(((s, b), q4), k)| {
            (k > 0).then(|| RowMean {
                dp: s.map(|v| v / f64::from(k)),
                booms: b.map(|v| v / f64::from(k)),
                telescope: q4 / f64::from(k),
            })
        })
        .collect())
}
