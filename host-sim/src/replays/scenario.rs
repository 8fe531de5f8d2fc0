//! Scenario files for `crane-sim replay --scenario FILE.toml`: what the
//! operator does and what breaks during a replay. Format documented in
//! `host-sim/scenarios/README.md`; every time is in seconds after the
//! operator presses start, every key is checked (unknown keys, non-finite
//! values, channels or valves out of range and times after the motion's end
//! are errors).

use std::path::Path;

use serde::Deserialize;

use crane_motions::crane::Crane;
use crane_motions::error::FieldError;

use crate::error::SimError;
use crate::params::PlantParams;
use crate::replays::replay::{
    PlantChange, Scenario, SensorFault, SensorFaultKind, ValveFault, ValveFaultKind,
};
use crate::sim::conditions::Conditions;
use crate::sim::cranes::SimCrane;
use crate::sim::plant::Plant;

/// A scenario file as written.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Added to the table's initial configuration [rad, rad, rad, m].
    #[serde(default)]
    pub start_offset: Option<[f64; 4]>,
    /// Payload change of the crane \[kg\].
    #[serde(default)]
    pub payload_delta_kg: Option<f64>,
    /// Tip mass, grapple and load \[kg\] (instead of `payload_delta_kg`).
    #[serde(default)]
    pub payload_kg: Option<f64>,
    /// Oil temperature [°C].
    #[serde(default)]
    pub oil_temperature_c: Option<f64>,
    /// Largest pump flow [L/min].
    #[serde(default)]
    pub pump_flow_l_min: Option<f64>,
    /// Internal leakage as a multiple of the plant file's.
    #[serde(default)]
    pub leakage_factor: Option<f64>,
    /// Conditions changed during the run.
    #[serde(default)]
    pub change: Vec<ChangeEntry>,
    /// Seed of the sensor noise.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Sensor faults.
    #[serde(default)]
    pub sensor_fault: Vec<SensorFaultEntry>,
    /// Valve faults.
    #[serde(default)]
    pub valve_fault: Vec<ValveFaultEntry>,
    /// The operator lets go of the dead-man this long after start \[s\].
    #[serde(default)]
    pub dead_man_release_s: Option<f64>,
    /// The operator holds stop from this long after start \[s\].
    #[serde(default)]
    pub stop_s: Option<f64>,
    /// The slew reference switch stuck.
    #[serde(default)]
    pub slew_switch: Option<SwitchEntry>,
    /// The telescope reference switch stuck.
    #[serde(default)]
    pub telescope_switch: Option<SwitchEntry>,
}

/// One `[[change]]`: operating conditions from `at_s` on; a condition it
/// does not name keeps its value.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChangeEntry {
    /// Seconds after start.
    pub at_s: f64,
    /// Tip mass, grapple and load \[kg\].
    #[serde(default)]
    pub payload_kg: Option<f64>,
    /// Oil temperature [°C].
    #[serde(default)]
    pub oil_temperature_c: Option<f64>,
    /// Largest pump flow [L/min].
    #[serde(default)]
    pub pump_flow_l_min: Option<f64>,
    /// Internal leakage as a multiple of the plant file's.
    #[serde(default)]
    pub leakage_factor: Option<f64>,
}

impl ChangeEntry {
    fn conditions(&self) -> Conditions {
        Conditions {
            payload_kg: self.payload_kg,
            oil_temperature_c: self.oil_temperature_c,
            pump_flow_l_min: self.pump_flow_l_min,
            leakage_factor: self.leakage_factor,
        }
    }
}

/// A `[slew_switch]` or `[telescope_switch]` table: a reference switch
/// stuck.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwitchEntry {
    /// made (stuck on) | open (broken wire, dead switch).
    pub stuck: String,
    /// Seconds after start; absent: from the first tick, before start.
    #[serde(default)]
    pub at_s: Option<f64>,
}

/// One `[[sensor_fault]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFaultEntry {
    /// Channel 0 … 7 (2·actuator for chamber A, +1 for B).
    pub channel: usize,
    /// open | short | stuck | drift | spike | offset | gain.
    pub kind: String,
    /// Seconds after start; absent: from the first tick, before start.
    #[serde(default)]
    pub at_s: Option<f64>,
    /// Drift rate [Pa/s] (drift).
    #[serde(default)]
    pub rate_pa_per_s: Option<f64>,
    /// Stuck value, spike height or zero shift \[Pa\] (stuck: optional,
    /// default the reading at `at_s`; spike and offset: required).
    #[serde(default)]
    pub value_pa: Option<f64>,
    /// Factor on the reading (gain: required).
    #[serde(default)]
    pub gain: Option<f64>,
}

/// One `[[valve_fault]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveFaultEntry {
    /// Valve 0 … 3 (slew, inner boom, outer boom, telescope).
    pub valve: usize,
    /// dead | stuck | weak.
    pub kind: String,
    /// Stuck command −1 … 1 (stuck), or the share of the command the
    /// spool follows, 0 … 1 (weak).
    #[serde(default)]
    pub value: Option<f64>,
    /// Seconds after start.
    pub at_s: f64,
}

/// A scenario ready to replay.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// Operator and fault events in ticks.
    pub scenario: Scenario,
    /// Start offset [rad, m].
    pub start_offset: [f64; 4],
    /// Payload change \[kg\].
    pub payload_delta_kg: f64,
    /// Operating conditions from the first tick.
    pub conditions: Conditions,
    /// Operating conditions changed from a tick on, in tick order; each
    /// names only what it changes.
    pub changes: Vec<(usize, Conditions)>,
    /// Sensor-noise seed.
    pub seed: u64,
}

/// Largest transducer zero shift a scenario may name \[Pa\]: the plant
/// file's bound on a transducer's offset.
pub const OFFSET_RANGE_PA: f64 = 2e6;

/// Transducer gain errors a scenario may name: ±50% of the span (beyond,
/// the transducer is broken, which `open`, `short` and `stuck` model).
pub const GAIN_RANGE: (f64, f64) = (0.5, 1.5);

impl Resolved {
    /// Puts the crane `on` under the scenario's conditions: its payload
    /// change or its conditions from the first tick (its plant rebuilt with
    /// valves sized on `nominal`, stepped at `dt`), and each later change
    /// as a plant change of the scenario. Errors name the scenario file
    /// `origin` and the field.
    pub fn put_on(
        &mut self,
        on: &mut SimCrane,
        crane: &Crane,
        nominal: &PlantParams,
        dt: f64,
        origin: &str,
    ) -> Result<(), SimError> {
        let field_error = |FieldError { field, reason }| invalid(origin, &field, reason);
        let base = on.clone();
        if self.payload_delta_kg != 0.0 || !self.conditions.is_empty() {
            let mut p = self
                .conditions
                .apply(&base.params, "")
                .map_err(field_error)?;
            if self.payload_delta_kg != 0.0 {
                p.payload_kg = (p.payload_kg + self.payload_delta_kg).max(0.0);
            }
            on.params = p;
            on.plant = Plant::build(&on.params, crane, nominal).with_step(dt);
        }
        let mut now = self.conditions;
        self.scenario.plant_changes.clear();
        for (i, (tick, change)) in self.changes.iter().enumerate() {
            now = now.then(change);
            let changed = base
                .under(&now, nominal, &format!("change[{i}]."))
                .map_err(field_error)?;
            self.scenario.plant_changes.push(PlantChange {
                from_tick: *tick,
                plant: std::sync::Arc::new(changed.plant),
            });
        }
        Ok(())
    }
}

fn invalid(origin: &str, field: &str, reason: impl std::fmt::Display) -> SimError {
    SimError::Params {
        origin: origin.to_string(),
        field: field.to_string(),
        reason: reason.to_string(),
    }
}

impl ScenarioFile {
    /// Reads a scenario file.
    pub fn from_file(path: &Path) -> Result<ScenarioFile, SimError> {
        let text = crane_motions::input::read_text(path)
            .map_err(crate::error::file_error(path, "cannot read"))?;
        ScenarioFile::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses scenario text.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<ScenarioFile, SimError> {
        toml::from_str(text).map_err(|e| {
            let at = e.span().map_or_else(
                || "toml".into(),
                |s| crane_motions::crane::line_col(text, s.start),
            );
            invalid(origin, &at, e.message())
        })
    }

    /// Checks every value and converts times to ticks for a motion of
    /// `duration_s` played at `period_s`, started after `start_at` ticks.
    pub fn resolve(
        &self,
        origin: &str,
        period_s: f64,
        duration_s: f64,
        default_seed: u64,
    ) -> Result<Resolved, SimError> {
        let r = Resolver {
            origin,
            period_s,
            duration_s,
            start_at: Scenario::NOMINAL.start_at,
        };
        let (start_offset, payload_delta_kg) = self.start_and_payload(&r)?;
        let (conditions, changes) = self.conditions_and_changes(&r)?;
        let mut scenario = Scenario::NOMINAL;
        for (i, f) in self.sensor_fault.iter().enumerate() {
            scenario.sensor_faults.push(f.resolve(&r, i)?);
        }
        for (i, f) in self.valve_fault.iter().enumerate() {
            scenario.valve_faults.push(f.resolve(&r, i)?);
        }
        scenario.release_enable_at = self
            .dead_man_release_s
            .map(|t| r.tick("dead_man_release_s", t))
            .transpose()?;
        scenario.stop_at = self.stop_s.map(|t| r.tick("stop_s", t)).transpose()?;
        if let Some(s) = &self.slew_switch {
            scenario.slew_switch_stuck = Some(s.resolve(&r, "slew_switch")?);
        }
        if let Some(s) = &self.telescope_switch {
            scenario.telescope_switch_stuck = Some(s.resolve(&r, "telescope_switch")?);
        }
        Ok(Resolved {
            scenario,
            start_offset,
            payload_delta_kg,
            conditions,
            changes,
            seed: self.seed.unwrap_or(default_seed),
        })
    }

    /// The start offset and the tip-mass change, checked.
    fn start_and_payload(&self, r: &Resolver<'_>) -> Result<([f64; 4], f64), SimError> {
        let start_offset = self.start_offset.unwrap_or([0.0; 4]);
        for (j, v) in start_offset.iter().enumerate() {
            r.finite(&format!("start_offset[{j}]"), *v)?;
            if v.abs() > 1.0 {
                return Err(invalid(
                    r.origin,
                    &format!("start_offset[{j}]"),
                    format!("{v} is more than 1 rad/m off the table's start"),
                ));
            }
        }
        let payload_delta_kg =
            r.finite("payload_delta_kg", self.payload_delta_kg.unwrap_or(0.0))?;
        // a change within the plant files' own tip-mass range (0 … 1000 kg)
        if payload_delta_kg.abs() > 1000.0 {
            return Err(invalid(
                r.origin,
                "payload_delta_kg",
                format!(
                    "must be in [-1000, 1000] kg (a change of the 0 … 1000 kg tip mass), got {}",
                    crane_motions::error::shown(payload_delta_kg)
                ),
            ));
        }
        if self.payload_delta_kg.is_some() && self.payload_kg.is_some() {
            return Err(invalid(
                r.origin,
                "payload_kg",
                "give payload_kg (the tip mass) or payload_delta_kg (a change of it), not both",
            ));
        }
        Ok((start_offset, payload_delta_kg))
    }

    /// The conditions from the start and the changes in time order,
    /// checked.
    #[allow(clippy::type_complexity)]
    fn conditions_and_changes(
        &self,
        r: &Resolver<'_>,
    ) -> Result<(Conditions, Vec<(usize, Conditions)>), SimError> {
        let field_error = |FieldError { field, reason }| invalid(r.origin, &field, reason);
        let conditions = Conditions {
            payload_kg: self.payload_kg,
            oil_temperature_c: self.oil_temperature_c,
            pump_flow_l_min: self.pump_flow_l_min,
            leakage_factor: self.leakage_factor,
        };
        conditions.validate("").map_err(field_error)?;
        let mut changes = Vec::new();
        for (i, c) in self.change.iter().enumerate() {
            let prefix = format!("change[{i}].");
            let set = c.conditions();
            if set.is_empty() {
                return Err(invalid(
                    r.origin,
                    &format!("change[{i}]"),
                    "names no condition (payload_kg, oil_temperature_c, pump_flow_l_min, leakage_factor)",
                ));
            }
            set.validate(&prefix).map_err(field_error)?;
            changes.push((r.tick(&format!("{prefix}at_s"), c.at_s)?, set));
        }
        // in time order; changes at the same tick apply in file order
        changes.sort_by_key(|(tick, _)| *tick);
        Ok((conditions, changes))
    }
}

/// What resolving a scenario's times and values needs: the file's name,
/// the tick period, the motion's duration and the start tick.
struct Resolver<'a> {
    origin: &'a str,
    period_s: f64,
    duration_s: f64,
    start_at: usize,
}

impl Resolver<'_> {
    /// The tick of time `t` after start, within the motion.
    fn tick(&self, field: &str, t: f64) -> Result<usize, SimError> {
        if !t.is_finite() || t < 0.0 {
            return Err(invalid(
                self.origin,
                field,
                format!("must be a finite time ≥ 0 s, got {t}"),
            ));
        }
        if t > self.duration_s {
            return Err(invalid(
                self.origin,
                field,
                format!(
                    "{t} s is after the motion ends ({:.2} s after start)",
                    self.duration_s
                ),
            ));
        }
        Ok(self.start_at + (t / self.period_s).round() as usize)
    }

    /// `v`, if finite.
    fn finite(&self, field: &str, v: f64) -> Result<f64, SimError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(invalid(
                self.origin,
                field,
                format!("must be finite, got {v}"),
            ))
        }
    }
}

impl SensorFaultEntry {
    /// Sensor fault `i`, checked.
    fn resolve(&self, r: &Resolver<'_>, i: usize) -> Result<SensorFault, SimError> {
        let f = self;
        let field = |k: &str| format!("sensor_fault[{i}].{k}");
        if f.channel >= 8 {
            return Err(invalid(
                r.origin,
                &field("channel"),
                format!("must be 0 … 7, got {}", f.channel),
            ));
        }
        let need = |k: &str, v: Option<f64>| -> Result<f64, SimError> {
            let v = v.ok_or_else(|| {
                invalid(r.origin, &field(k), format!("required for kind {}", f.kind))
            })?;
            r.finite(&field(k), v)
        };
        let kind = match f.kind.as_str() {
            "open" => SensorFaultKind::Open,
            "short" => SensorFaultKind::Short,
            "stuck" => SensorFaultKind::Stuck {
                value_pa: f
                    .value_pa
                    .map(|v| r.finite(&field("value_pa"), v))
                    .transpose()?,
            },
            "drift" => SensorFaultKind::Drift {
                rate_pa_per_s: need("rate_pa_per_s", f.rate_pa_per_s)?,
            },
            "spike" => SensorFaultKind::Spike {
                value_pa: need("value_pa", f.value_pa)?,
            },
            "offset" => {
                let v = need("value_pa", f.value_pa)?;
                if v.abs() > OFFSET_RANGE_PA {
                    return Err(invalid(
                        r.origin,
                        &field("value_pa"),
                        format!("a zero shift must be within ±{OFFSET_RANGE_PA} Pa, got {v}"),
                    ));
                }
                SensorFaultKind::Offset { value_pa: v }
            }
            "gain" => {
                let g = need("gain", f.gain)?;
                FieldError::check_range(&field("gain"), g, GAIN_RANGE, "")
                    .map_err(|e| invalid(r.origin, &e.field, e.reason))?;
                SensorFaultKind::Gain { gain: g }
            }
            other => {
                return Err(invalid(
                    r.origin,
                    &field("kind"),
                    format!(
                        "unknown kind {other:?} (open, short, stuck, drift, spike, offset, gain)"
                    ),
                ))
            }
        };
        if f.kind != "gain" && f.gain.is_some() {
            return Err(invalid(
                r.origin,
                &field("gain"),
                "only kind gain takes a gain",
            ));
        }
        Ok(SensorFault {
            channel: f.channel,
            from_tick: f
                .at_s
                .map(|t| r.tick(&field("at_s"), t))
                .transpose()?
                .unwrap_or(0),
            kind,
        })
    }
}

impl ValveFaultEntry {
    /// Valve fault `i`, checked.
    fn resolve(&self, r: &Resolver<'_>, i: usize) -> Result<ValveFault, SimError> {
        let f = self;
        let field = |k: &str| format!("valve_fault[{i}].{k}");
        if f.valve >= 4 {
            return Err(invalid(
                r.origin,
                &field("valve"),
                format!("must be 0 … 3, got {}", f.valve),
            ));
        }
        // the value a kind needs, within its range (`range` as written
        // in the error)
        let value = |kind: &str, (lo, hi): (f64, f64), range: &str| {
            let v = f.value.ok_or_else(|| {
                invalid(
                    r.origin,
                    &field("value"),
                    format!("required for kind {kind}"),
                )
            })?;
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(invalid(
                    r.origin,
                    &field("value"),
                    format!("must be in {range}, got {v}"),
                ))
            }
        };
        let kind = match f.kind.as_str() {
            "dead" => ValveFaultKind::Dead,
            "stuck" => ValveFaultKind::Stuck {
                value: value("stuck", (-1.0, 1.0), "−1 … 1")?,
            },
            "weak" => ValveFaultKind::Weak {
                gain: value("weak", (0.0, 1.0), "0 … 1")?,
            },
            other => {
                return Err(invalid(
                    r.origin,
                    &field("kind"),
                    format!("unknown kind {other:?} (dead, stuck, weak)"),
                ))
            }
        };
        Ok(ValveFault {
            valve: f.valve,
            from_tick: r.tick(&field("at_s"), f.at_s)?,
            kind,
        })
    }
}

impl SwitchEntry {
    /// The tick the switch sticks from and whether it sticks made; errors
    /// name the fields under `table`.
    fn resolve(&self, r: &Resolver<'_>, table: &str) -> Result<(usize, bool), SimError> {
        let s = self;
        let made = match s.stuck.as_str() {
            "made" => true,
            "open" => false,
            other => {
                return Err(invalid(
                    r.origin,
                    &format!("{table}.stuck"),
                    format!("unknown state {other:?} (made, open)"),
                ))
            }
        };
        let from = s
            .at_s
            .map(|t| r.tick(&format!("{table}.at_s"), t))
            .transpose()?
            .unwrap_or(0);
        Ok((from, made))
    }
}
