//! The bake's oil points (FORMAT.md, "Oil points"): the oil temperatures a
//! table serves, and the nominal-ΔP offset rows measured at each.
//!
//! The pressure map, its bands and the supervision limits are fitted at
//! the oil's reference temperature, as before. Then the finished table is
//! replayed open loop (supervision and bands off, so that every run plays
//! to its end) at the middle load point from `OIL_RUNS` seeded starts
//! within ±`calibration_offset`, once at each oil point and once at the
//! reference temperature with the same seeds (same starts, same sensor
//! noise); a point's offset row is the mean over the runs of the filtered
//! ΔP at that temperature minus at the reference, at every nominal row.
//! That is what a technician's commissioning does on a real crane: the
//! same motion recorded from cold and again warm.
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
//! The temperature does not change how the tip mass or the pose shows at
//! rest (no flow, no viscous friction), so the offsets are measured at one
//! load point and added at every load; the rest window's offset (row 0) is
//! the leakage the hotter oil adds over the armed rest, and the controller
//! judges the tip mass's rest estimate against it too (FORMAT.md, "Load
//! points"). Measured against
//! the alternatives (`crane-sim working-day --runs 1000 --vary
//! payload,oil,zeros`, circle / parabola / parabola-trim / pile-to-bunk
//! finished): one set at the middle load point (146 kg) 982 / 995 / 931 /
//! 796; at 72 kg 977 / 995 / 926 / 809; at 220 kg 969 / 989 / 869 / 491;
//! the runs' masses drawn over the envelope 981 / 995 / 939 / 811; two
//! sets, at the lightest and the heaviest point, blended by the estimated
//! mass (a second load anchor in the format, tried and taken out) 982 /
//! 993 / 917 / 747. The circle's remaining stops are at the rated load
//! whatever the oil: at 220 kg a start 0.02 off on every joint leaves the
//! inner boom's band at 20, 40 and 70 °C alike (the calibration runs'
//! masses rarely reach the envelope's end).

use rayon::prelude::*;

use crane_core::encode::{OilSpec, TableSpec};
use crane_core::mirror::MAX_DOMAIN_PA;
use crane_core::{Celsius, OilSensorCalibration, Pascal, State};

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

/// The oil points of `spec` measured on `crane` (see the module doc), from
/// runs at `loads`' middle point from starts within ±`offset`. A trim
/// table is measured twice, the second time with the first pass's offsets
/// in the table: its trim acts on the estimate, so the motion it makes at
/// another temperature depends on the offsets.
pub fn measure(
    spec: &TableSpec,
    sessions: &dyn Sessions,
    loads: &Loads,
    points: &[f64],
    offset: f64,
    passes: usize,
) -> Result<OilSpec, SimError> {
    let mut oil = OilSpec {
        points: points.iter().map(|t| Celsius::from_f64(*t)).collect(),
        offsets: vec![vec![[Pascal::from_raw(0); 4]; spec.nominal_dp.len()]; points.len()],
        range: (
            Celsius::from_f64(points.first().copied().unwrap_or(0.0) - OIL_RANGE_MARGIN_C),
            Celsius::from_f64(points.last().copied().unwrap_or(0.0) + OIL_RANGE_MARGIN_C),
        ),
        sensor: OilSensorCalibration::REFERENCE,
    };
    for _ in 0..passes.max(1) {
        let mut played = crate::build::provisional::unsupervised_open(spec.clone());
        played.oil = oil.clone();
        let bytes = crane_core::encode::encode(&played)?;
        let stride = u32::from(spec.nominal_stride.max(1));
        let rows = spec.nominal_dp.len();
        let kg = loads
            .points
            .get(loads.points.len() / 2)
            .copied()
            .unwrap_or(0.0);
        // the reference (set 0) and every oil point, every play asked
        // before any error is returned (a commissioning stage lists them all)
        let temperatures: Vec<Option<f64>> = std::iter::once(None)
            .chain(points.iter().copied().map(Some))
            .collect();
        let sets: Vec<_> = temperatures
            .par_iter()
            .enumerate()
            .map(|(set, t)| mean_rows(&bytes, sessions, set, kg, *t, offset, stride, rows))
            .collect::<Vec<_>>();
        let mut sets = crate::error::in_order(sets)?.into_iter();
        let reference = sets.next().unwrap_or_default();
        let measured: Vec<_> = sets.collect();
        oil.offsets = measured
            .iter()
            .map(|at_t| {
                at_t.iter()
                    .zip(&reference)
                    .map(|(a, r)| match (a, r) {
                        // a row a run at either temperature did not reach
                        // (none: every run plays to its end) keeps 0
                        (Some(a), Some(r)) => std::array::from_fn(|j| {
                            Pascal::from_raw(
                                (a[j] - r[j])
                                    .round()
                                    .clamp(-f64::from(MAX_DOMAIN_PA), f64::from(MAX_DOMAIN_PA))
                                    as i32,
                            )
                        }),
                        _ => [Pascal::from_raw(0); 4],
                    })
                    .collect()
            })
            .collect();
    }
    Ok(oil)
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
) -> Result<Vec<Option<[f64; 4]>>, SimError> {
    let mut sum = vec![[0.0f64; 4]; rows];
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
        for tick in log.ticks.iter().filter(|t| t.state == State::Running) {
            let Some(sample) = tick.sample.filter(|s| s % stride == 0) else {
                continue;
            };
            let row = (sample / stride) as usize;
            if let (Some(s), Some(k)) = (sum.get_mut(row), n.get_mut(row)) {
                for (acc, v) in s.iter_mut().zip(tick.filtered_dp) {
                    *acc += f64::from(v);
                }
                *k += 1;
            }
        }
    }
    Ok(sum
        .into_iter()
        .zip(n)
        .map(|(s, k)| (k > 0).then(|| s.map(|v| v / f64::from(k))))
        .collect())
}
