//! The bake's load points (FORMAT.md, "Load points"): the tip masses a
//! table is recorded at, spread evenly over the recording crane's
//! operating envelope (empty grapple to rated load); the cranes the
//! calibration, start-check and validation runs play on, each with a
//! seeded tip mass within the envelope and, where the crane states its
//! oil, a seeded oil temperature over the envelope's range (the recordings
//! themselves at the oil's reference temperature); and the rest estimate of
//! the tip mass, fitted on static poses at seeded masses and starts.
//!
//! What drawing the oil temperature buys and costs, measured on the lab
//! crane (`crane-sim bake … --oil-envelope`, then `crane-sim working-day
//! --vary oil`, 200 held-out runs at 20–70 °C, and `crane-sim campaign`):
//! the circle finished 28 and the parabola 43 of 200 with the map fitted at
//! 40 °C, 200 and 200 with the runs drawn over the range; but the bands the
//! map learns over the range are wider, and the campaign's strict verdict
//! found 39 fault runs not ok instead of 26 (a telescope valve stuck at
//! +0.3 stopped 0.25 m off the plan; 13 more weak valves beyond 0.15 m);
//! pile-to-bunk's validation runs asked for a q2 deviation limit of 0.063
//! rad, beyond the firmware's 0.06. So the library is calibrated at the
//! reference temperature, and a temperature input (an oil temperature
//! transducer, tables blended by temperature as they are by tip mass) is
//! the way to serve the range without widening the bands.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crane_core::encode::{LoadSpec, TableSpec};
use crane_core::mirror::REST_GAIN_BITS;
use crane_core::Kilograms;

use crate::build::sessions::{
    seeded_start, CraneDescription, RunConditions, RunRequest, SessionKind, Sessions,
};
use crate::error::SimError;

/// The tip masses of a bake and how its runs draw theirs.
#[derive(Debug, Clone)]
pub struct Loads {
    /// Load points \[kg\], increasing.
    pub points: Vec<f64>,
    /// Whether the runs' oil temperature is drawn too.
    pub oil: bool,
}

/// Seed mixed into a run's seed for its oil temperature.
const OIL_SEED: u64 = 0x0011_7E30;

/// Seed mixed into a run's seed for its tip mass, so that the mass is not
/// correlated with its start offset or its sensor noise.
const LOAD_SEED: u64 = 0x10AD_5EED;

impl Loads {
    /// `count` load points over `crane`'s envelope (one at its own tip
    /// mass without an envelope or for `count` 1); with `oil`, the runs'
    /// oil temperatures drawn over the envelope too (where the crane states
    /// its oil).
    pub fn of(crane: &CraneDescription<'_>, count: usize, oil: bool) -> Loads {
        let points = match crane.params.envelope {
            Some(e) if count > 1 => (0..count)
                .map(|k| {
                    e.grapple_kg
                        + (e.rated_payload_kg - e.grapple_kg) * k as f64 / (count - 1) as f64
                })
                .collect(),
            _ => vec![crane.params.payload_kg],
        };
        // the runs' oil temperature too, where the crane states how its oil
        // changes with it
        let oil = oil
            && points.len() > 1
            && crane.params.oil.is_some()
            && crane.params.envelope.is_some();
        Loads { points, oil }
    }

    /// Whether the table has more than one load point.
    pub fn varies(&self) -> bool {
        self.points.len() > 1
    }

    /// The lightest and the heaviest load point \[kg\].
    pub fn span(&self) -> (f64, f64) {
        (
            self.points.first().copied().unwrap_or(0.0),
            self.points.last().copied().unwrap_or(0.0),
        )
    }

    /// The tip mass of the run seeded `seed`: uniform over the load points'
    /// span (the crane's own for one load point).
    pub fn draw(&self, crane: &CraneDescription<'_>, seed: u64) -> f64 {
        let (lo, hi) = self.span();
        if !self.varies() {
            return crane.params.payload_kg;
        }
        ChaCha8Rng::seed_from_u64(seed ^ LOAD_SEED).gen_range(lo..=hi)
    }

    /// The conditions of a run at `fraction` (0 … 1) of the load points'
    /// span, the oil as [`Loads::conditions_for`] draws it: the calibration
    /// runs the expected-ΔP bands are taken from, so that the bands cover
    /// the envelope's ends, which uniform draws reach rarely (none of 20 in
    /// the top tenth of the span once in eight bakes).
    pub fn conditions_at(
        &self,
        crane: &CraneDescription<'_>,
        seed: u64,
        fraction: f64,
    ) -> RunConditions {
        let (lo, hi) = self.span();
        match self.conditions_for(crane, seed) {
            RunConditions::Under { oil_c, .. } => RunConditions::Under {
                tip_mass_kg: lo + (hi - lo) * fraction.clamp(0.0, 1.0),
                oil_c,
            },
            other => other,
        }
    }

    /// The conditions of the run seeded `seed`: the crane as it is for one
    /// load point, else its tip mass drawn and, with `oil`, its oil
    /// temperature drawn uniformly over the crane's envelope.
    pub fn conditions_for(&self, crane: &CraneDescription<'_>, seed: u64) -> RunConditions {
        if !self.varies() {
            return RunConditions::AsIs;
        }
        let oil_c = match (self.oil, crane.params.envelope) {
            (true, Some(e)) => {
                let [cold, hot] = e.oil_temperature_c;
                Some(ChaCha8Rng::seed_from_u64(seed ^ OIL_SEED).gen_range(cold..=hot))
            }
            _ => None,
        };
        RunConditions::Under {
            tip_mass_kg: self.draw(crane, seed),
            oil_c,
        }
    }
}

/// What the rest estimate of the tip mass was fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoadFit {
    /// Static poses it was fitted on.
    pub poses: usize,
    /// Bias \[kg\] and gains [kg/Pa] per actuator.
    pub bias_kg: f64,
    /// Gains [kg/Pa], per actuator (the slew's 0: it carries no gravity
    /// load).
    pub gain_kg_per_pa: [f64; 4],
    /// RMS and largest |estimate − true| over the poses \[kg\].
    pub rms_kg: f64,
    /// Largest |estimate − true| \[kg\].
    pub max_kg: f64,
    /// The range a start is accepted in \[kg\].
    pub range_kg: (f64, f64),
    /// RMS of the rest estimate's error over the validation plays across
    /// the envelope (oil points and all, [`widen_range`]) \[kg\], and how
    /// many; (0, 0) before them.
    pub validated_rms_kg: (f64, usize),
}

/// How far beyond the load points a start is accepted, in residual
/// standard deviations of the rest estimate: 4 (a healthy start at the
/// envelope's end is refused about once in 30,000 if the residual is
/// Gaussian), at least [`MIN_RANGE_MARGIN_KG`].
pub const RANGE_SIGMAS: f64 = 4.0;

/// Smallest margin of the accepted range beyond the load points \[kg\]: 2 kg,
/// the grapple's own spread (a rotator's hose, mud, a wet log's water).
pub const MIN_RANGE_MARGIN_KG: f64 = 2.0;

/// The rest estimate of the tip mass: `poses` static poses of the table
/// `spec` (its rows encoded, any estimator) at seeded starts within
/// ±`offset` and seeded tip masses, each at rest for the armed time; a
/// least-squares fit of m − m₀ on the rest ΔPs of the booms and the
/// telescope (deviations from load point 0's nominal ΔP at sample 0).
/// Sets `spec.load`'s range, bias and gains; for one load point it leaves
/// the single-load estimate (gains 0).
pub fn fit_rest_load(
    spec: &mut TableSpec,
    sessions: &dyn Sessions,
    crane: &CraneDescription<'_>,
    loads: &Loads,
    poses: usize,
    offset: f64,
    seed: u64,
) -> Result<Option<LoadFit>, SimError> {
    if !loads.varies() {
        return Ok(None);
    }
    let bytes = crane_core::encode::encode(&crate::build::provisional::open_range(spec.clone()))?;
    let nominal0 = spec.nominal_dp.first().copied().unwrap_or_default();
    let m0 = loads.span().0;
    let samples: Vec<Result<([f64; 4], f64), SimError>> = (0..poses)
        .into_par_iter()
        .map(|k| {
            let seed = seed.wrapping_add(k as u64);
            let kg = loads.draw(crane, seed);
            let log = sessions.play(
                &bytes,
                &RunRequest {
                    kind: SessionKind::LoadFit,
                    index: k,
                    seed,
                    start: seeded_start(seed, offset),
                    rest_only: true,
                    conditions: RunConditions::Under {
                        tip_mass_kg: kg,
                        oil_c: None,
                    },
                },
            )?;
            let t = log
                .ticks
                .last()
                .ok_or_else(|| SimError::Invalid("load fit: an empty rest replay".into()))?;
            let x = std::array::from_fn(|a| f64::from(t.filtered_dp[a] - nominal0[a].raw()));
            Ok((x, kg - m0))
        })
        .collect();
    let samples = crate::error::in_order(samples)?;
    // columns: 1, x1, x2, x3 in MPa (conditioning); the slew is left out
    let a = DMatrix::from_fn(samples.len(), 4, |i, c| {
        if c == 0 {
            1.0
        } else {
            samples[i].0[c] * 1e-6
        }
    });
    let b = DVector::from_fn(samples.len(), |i, _| samples[i].1);
    let w = a
        .clone()
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|e| SimError::Invalid(format!("load fit: {e}")))?;
    let residual = &a * &w - &b;
    let n = samples.len().max(1) as f64;
    let rms = (residual.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    let max = residual.iter().fold(0.0f64, |m, r| m.max(r.abs()));
    let gain = [0.0, w[1] * 1e-6, w[2] * 1e-6, w[3] * 1e-6];
    let margin = (RANGE_SIGMAS * rms).max(MIN_RANGE_MARGIN_KG);
    let (lo, hi) = loads.span();
    let range = ((lo - margin).max(0.0), hi + margin);
    let scale = 2f64.powi(REST_GAIN_BITS as i32);
    spec.load.range = (Kilograms::from_f64(range.0), Kilograms::from_f64(range.1));
    spec.load.rest_bias = Kilograms::from_f64(w[0]);
    spec.load.rest_gain =
        gain.map(|g| (g * scale).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32);
    Ok(Some(LoadFit {
        poses,
        bias_kg: w[0],
        gain_kg_per_pa: gain,
        rms_kg: rms,
        max_kg: max,
        range_kg: range,
        validated_rms_kg: (0.0, 0),
    }))
}

/// Widens the accepted tip-mass range of `load` (a table's) to [`RANGE_SIGMAS`] × the RMS
/// of `errors_kg` beyond the load points, if that is wider than it is:
/// the rest estimate's errors (estimated − true tip mass) of validation
/// plays on the finished table, its oil points included, across the
/// envelope's tip masses and oil temperatures. The fit's own residual
/// ([`fit_rest_load`]) is taken at the crane's own oil on poses alone and
/// understates them: fleet crane 1's pile-to-bunk fitted 0.5 kg RMS
/// (margin 2 kg) where its working day showed 0.6 kg RMS and up to 2.1 kg,
/// and the campaign refused one healthy start in 100 at its rated 220 kg
/// and 20 °C (`PayloadOutOfRange`). Returns the range and the RMS; `None`
/// (nothing changed) without errors or a fit.
pub fn widen_range(
    load: &mut LoadSpec,
    fit: &mut LoadFit,
    loads: &Loads,
    errors_kg: &[f64],
) -> Option<((f64, f64), f64)> {
    if errors_kg.is_empty() {
        return None;
    }
    let rms = (errors_kg.iter().map(|e| e * e).sum::<f64>() / errors_kg.len() as f64).sqrt();
    let (lo, hi) = loads.span();
    let margin = (RANGE_SIGMAS * rms).max(fit.range_kg.1 - hi);
    let range = ((lo - margin).max(0.0), hi + margin);
    load.range = (Kilograms::from_f64(range.0), Kilograms::from_f64(range.1));
    fit.range_kg = range;
    fit.validated_rms_kg = (rms, errors_kg.len());
    Some((range, rms))
}

/// The load points of `loads` as the table stores them, with the rows of
/// each point after the first (`further`, from their recordings).
pub fn load_spec(loads: &Loads, further: Vec<crane_core::encode::LoadPointRows>) -> LoadSpec {
    let m0 = Kilograms::from_f64(loads.span().0);
    LoadSpec {
        points: loads
            .points
            .iter()
            .map(|m| Kilograms::from_f64(*m))
            .collect(),
        further,
        ..LoadSpec::single(m0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fit whose range is 2 kg beyond the load points 70 … 220 kg.
    fn fit() -> LoadFit {
        LoadFit {
            poses: 60,
            bias_kg: 0.0,
            gain_kg_per_pa: [0.0; 4],
            rms_kg: 0.4,
            max_kg: 1.0,
            range_kg: (68.0, 222.0),
            validated_rms_kg: (0.0, 0),
        }
    }

    fn loads() -> Loads {
        Loads {
            points: vec![70.0, 145.0, 220.0],
            oil: false,
        }
    }

    #[test]
    fn validation_errors_wider_than_the_fit_widen_the_accepted_range() {
        let (mut load, mut fit) = (LoadSpec::default(), fit());
        // RMS 1 kg: 4 kg beyond the load points
        let widened = widen_range(&mut load, &mut fit, &loads(), &[1.0, -1.0, 1.0, -1.0]);
        assert_eq!(widened, Some(((66.0, 224.0), 1.0)));
        assert_eq!(fit.range_kg, (66.0, 224.0));
        assert_eq!(fit.validated_rms_kg, (1.0, 4));
        assert_eq!(
            load.range,
            (Kilograms::from_f64(66.0), Kilograms::from_f64(224.0))
        );
    }

    #[test]
    fn validation_errors_narrower_than_the_fit_keep_its_range() {
        let (mut load, mut fit) = (LoadSpec::default(), fit());
        // RMS 0.25 kg: 1 kg, less than the fit's 2
        let widened = widen_range(&mut load, &mut fit, &loads(), &[0.25, -0.25]);
        assert_eq!(widened, Some(((68.0, 222.0), 0.25)));
        // no error, nothing changed
        let mut untouched = self::fit();
        assert_eq!(widen_range(&mut load, &mut untouched, &loads(), &[]), None);
        assert_eq!(untouched.range_kg, (68.0, 222.0));
    }
}
