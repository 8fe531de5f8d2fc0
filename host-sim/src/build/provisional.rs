//! The provisional tables the bake's own sessions play: the table being
//! built with its supervision opened, so that nothing cuts a measurement
//! short — no load refused at start, no deviation or start tolerance that
//! fires, no trim saturation abort, and (for runs whose inputs must not be
//! clamped) every pressure-map window's band at the format's bound.

use crane_core::encode::{EstimatorSpec, TableSpec};
use crane_core::mirror::MAX_DOMAIN_PA;
use crane_core::{ControlMode, JointPos, Kilograms, Pascal};

/// A deviation limit or start tolerance that never fires, for the
/// provisional tables the bake's own replays use [rad, m]: 60, inside the
/// format's ±64.
const NO_LIMIT: f64 = 60.0;

/// `spec` with every tip mass accepted at start: the runs that measure a
/// table must not be refused by its own load check.
pub fn open_range(mut spec: TableSpec) -> TableSpec {
    spec.load.range = (
        Kilograms::from_raw(0),
        Kilograms::from_raw(Kilograms::TABLE_LIMIT),
    );
    spec
}

/// `spec` with its deviation limits and start tolerances at `NO_LIMIT`
/// and its band not narrowed by the tip mass: the provisional table of
/// the bake's own replays (calibration, start check, validation), which
/// the supervisor must not cut short.
pub fn without_supervision(spec: TableSpec) -> TableSpec {
    let mut spec = open_range(spec);
    spec.band_mass = Kilograms::from_raw(0);
    spec.max_deviation = [JointPos::from_f64(NO_LIMIT); 4];
    spec.max_deviation_growth = [JointPos::from_raw(0); 4];
    spec.residual.limit_q8 = 0;
    spec.start_tolerance = [JointPos::from_f64(NO_LIMIT); 4];
    if let ControlMode::Trim(params) = &mut spec.control {
        params.saturation_ticks = u16::MAX;
    }
    spec
}

/// `spec` [`without_supervision`] and with every pressure-map window's
/// band (domain) opened to the format's ±2²⁶ Pa: the table of the bake's
/// replays that must play to their end whatever the pressures show (the
/// calibration runs, whose inputs must not be clamped; the oil points'
/// runs at other temperatures).
pub fn unsupervised_open(spec: TableSpec) -> TableSpec {
    let mut spec = without_supervision(spec);
    if let EstimatorSpec::PressureMap { windows, .. } = &mut spec.estimator {
        for w in windows.iter_mut() {
            w.domain = [(
                Pascal::from_raw(-MAX_DOMAIN_PA),
                Pascal::from_raw(MAX_DOMAIN_PA),
            ); 4];
        }
    }
    spec
}
