//! The cranes the simulator knows, and how a command line names them:
//!
//! - `nominal`: the planner-side model (`--params`, default
//!   `host-sim/params/umea-lab-hydraulics.toml`), with ideal valves. The
//!   bake's feed-forward inverts it; nothing is recorded on it.
//! - `lab`: the lab crane, `host-sim/params/lab-crane.toml` — the machine
//!   the tables are recorded and calibrated on (the paper's protocol), with
//!   the quirks a real crane has.
//! - `fleet:SEED`: another crane of the same type, a seeded variation of the
//!   lab crane ([`fleet_member`], spread documented there), to show what a
//!   table recorded on one crane does on another.
//! - a path to a plant file: any other crane.
//!
//! Every crane carries the valves sized on the nominal model (the same
//! valve part on every machine), altered by its own quirks.

use std::path::Path;

use crane_motions::crane::Crane;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::SimError;
use crate::params::PlantParams;
use crate::sim::plant::Plant;
use crate::sim::sensors::PressureSensors;

/// The lab crane's plant file, compiled in.
pub const LAB_CRANE_TOML: &str = include_str!("../../params/lab-crane.toml");

/// A simulated crane: its parameters and its plant.
#[derive(Debug, Clone)]
pub struct SimCrane {
    /// How it was named (`lab`, `fleet:7`, a path).
    pub label: String,
    /// Its parameters (quirks included).
    pub params: PlantParams,
    /// Its plant.
    pub plant: Plant,
}

impl SimCrane {
    /// What the table builder may know of it: its label, plant file and
    /// kinematics, not its simulation.
    pub fn description(&self) -> crate::build::sessions::CraneDescription<'_> {
        crate::build::sessions::CraneDescription {
            label: &self.label,
            params: &self.params,
            kinematics: &self.plant.chain.crane,
        }
    }

    /// Its pressure sensors: range and noise from the plant file, offsets
    /// per channel (common offset plus quirks), seeded.
    pub fn sensors(&self, seed: u64) -> PressureSensors {
        let mut s = PressureSensors::new(
            self.params.sensors.range_pa,
            self.params.sensors.noise_pa,
            self.params.sensors.offset_pa,
            seed,
        );
        let quirks = self.params.valve_quirks();
        for (o, q) in s.offsets_pa.iter_mut().zip(quirks.sensor_offset_pa) {
            *o += q;
        }
        s
    }

    /// This crane under other operating `conditions`: its plant file as
    /// [`Conditions::apply`](crate::sim::conditions::Conditions::apply) makes it
    /// (errors name the field under `prefix`), its plant rebuilt with the
    /// valves sized on `sizing` and integrated at the same step.
    pub fn under(
        &self,
        conditions: &crate::sim::conditions::Conditions,
        sizing: &PlantParams,
        prefix: &str,
    ) -> Result<SimCrane, crane_motions::error::FieldError> {
        let params = conditions.apply(&self.params, prefix)?;
        Ok(SimCrane {
            label: self.label.clone(),
            plant: Plant::build(&params, &self.plant.chain.crane, sizing)
                .with_step(self.plant.step_s),
            params,
        })
    }
}

/// The lab crane's parameters.
pub fn lab_params() -> Result<PlantParams, SimError> {
    PlantParams::from_toml_str(LAB_CRANE_TOML, "host-sim/params/lab-crane.toml")
}

/// Builds the crane named `choice` on `crane`'s kinematics, with valves
/// sized on `nominal`.
pub fn build(choice: &str, nominal: &PlantParams, crane: &Crane) -> Result<SimCrane, SimError> {
    let params = match choice {
        "nominal" => nominal.clone(),
        "lab" => lab_params()?,
        _ => match choice.strip_prefix("fleet:") {
            Some(seed) => {
                let seed: u64 = seed.parse().map_err(|_| {
                    SimError::Invalid(format!(
                        "--crane {choice}: the fleet seed must be a whole number, e.g. fleet:3"
                    ))
                })?;
                fleet_member(&lab_params()?, seed)
            }
            None if choice.trim().is_empty() => {
                return Err(SimError::Invalid(
                    "--crane is empty: give lab, nominal, fleet:SEED or a plant file".into(),
                ))
            }
            None => PlantParams::from_file(Path::new(choice))?,
        },
    };
    Ok(SimCrane {
        label: choice.to_string(),
        plant: Plant::build(&params, crane, nominal),
        params,
    })
}

/// The fleet cranes the demo judges the tables on.
pub const FLEET_SEEDS: [u64; 5] = [1, 2, 3, 4, 5];

/// The cranes `fleet:SEED` of `seeds`, with valves sized on `nominal`.
pub fn fleet(
    seeds: &[u64],
    nominal: &PlantParams,
    crane: &Crane,
) -> Result<Vec<SimCrane>, SimError> {
    seeds
        .iter()
        .map(|s| build(&format!("fleet:{s}"), nominal, crane))
        .collect()
}

/// A crane of the fleet: the lab crane's parameters varied by a seeded
/// draw, each uniform in the band given (our assumptions for one crane type
/// in service, stated per parameter):
///
/// | parameter | spread | why |
/// |---|---|---|
/// | payload | lab −40 … +80 kg | grapples, rotators and logs differ |
/// | valve edge gains | lab × 0.93 … 1.07 per edge | production tolerance of a proportional section (±5–7% flow at rated Δp) |
/// | spool overlap | lab ± 0.02 | overlap tolerance and spool wear |
/// | null offset | −0.02 … +0.02 | amplifier zero drift, spring centring |
/// | hysteresis | 0.005 … 0.03 | pilot stage and spool friction, 0.5–3% typical of proportional valves |
/// | Coulomb and viscous friction | lab × 0.7 … 1.5 | seal wear, temperature |
/// | bulk modulus | lab × 0.8 … 1.1 | entrained air, hose lengths |
/// | transducer offsets | lab ± 50 kPa per channel | ±0.2% of the 25 MPa span, the zero tolerance of an industrial transducer |
pub fn fleet_member(lab: &PlantParams, seed: u64) -> PlantParams {
    let mut rng = ChaCha8Rng::seed_from_u64(0xF1EE_7000 ^ seed);
    let mut p = lab.clone();
    p.name = format!("{}-fleet-{seed}", lab.name);
    let payload_change: f64 = rng.gen_range(-40.0..=80.0);
    p.payload_kg = (p.payload_kg + payload_change).max(0.0);
    p.fluid.bulk_modulus_pa *= rng.gen_range(0.8..=1.1);
    let mut q = lab.valve_quirks();
    for j in 0..4 {
        for d in 0..2 {
            q.meter_in_gain[j][d] *= rng.gen_range(0.93..=1.07);
            q.meter_out_gain[j][d] *= rng.gen_range(0.93..=1.07);
        }
        q.overlap[j] = (q.overlap[j] + rng.gen_range(-0.02..=0.02)).clamp(0.0, 0.49);
        q.null_offset[j] = rng.gen_range(-0.02..=0.02);
        q.hysteresis[j] = rng.gen_range(0.005..=0.03);
    }
    for o in q.sensor_offset_pa.iter_mut() {
        *o += rng.gen_range(-50e3..=50e3);
    }
    p.quirks = Some(q);
    // a heavier or lighter grapple: the empty grapple moves with it, the
    // rated tip mass (the booms' and the hydraulics') does not
    if let Some(e) = p.envelope.as_mut() {
        e.grapple_kg = (e.grapple_kg + payload_change).clamp(0.0, e.rated_payload_kg);
    }
    for a in p.actuators.iter_mut() {
        let (c, v) = match a {
            crate::params::ActuatorParams::Rotary {
                friction_coulomb,
                friction_viscous,
                ..
            }
            | crate::params::ActuatorParams::Boom {
                friction_coulomb,
                friction_viscous,
                ..
            }
            | crate::params::ActuatorParams::Telescope {
                friction_coulomb,
                friction_viscous,
                ..
            } => (friction_coulomb, friction_viscous),
        };
        *c *= rng.gen_range(0.7..=1.5);
        *v *= rng.gen_range(0.7..=1.5);
    }
    p
}
