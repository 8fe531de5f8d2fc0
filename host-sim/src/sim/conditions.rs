//! Operating conditions of a simulated crane: what a working day changes
//! on the machine a table was made on. The load in the grapple (absolute
//! tip mass), the oil temperature, the pump's flow and the valves' and
//! cylinders' internal leakage. A [`Conditions`] applied to a plant file
//! ([`Conditions::apply`]) gives the plant file of the crane under them;
//! the scenario language sets them from the start and changes them
//! mid-run (`host-sim/scenarios/README.md`).
//!
//! The oil temperature acts through the oil's properties ([`oil_at`]), each
//! relation relative to the plant file's reference temperature (the
//! `[oil]` section), so the file's values hold there unchanged:
//!
//! | quantity | relation | source |
//! |---|---|---|
//! | kinematic viscosity ν | ASTM D341 (Walther): log₁₀ log₁₀(ν + 0.7) = A − B·log₁₀ T \[K\], A and B through the oil's 40 °C and 100 °C values | ASTM D341; VG 46 mineral oil: 46 / 6.8 mm²/s (VI ≈ 100) |
//! | bulk modulus β | β(T) = β_ref · exp(−k·(T − T_ref)), k = `oil.bulk_modulus_per_k` | mineral oils lose about 0.5–0.6% of their bulk modulus per kelvin (the manufacturers' β-against-temperature curves, e.g. Danfoss 520L0463); k = 0.0055 /K gives ×0.76 from 20 to 70 °C |
//! | density ρ | ρ(T) = ρ_ref / (1 + α·(T − T_ref)) | cubical expansion of mineral oil, α ≈ 7e-4 /K |
//! | cylinder and slew viscous friction | × (ν/ν_ref)^½ | hydrodynamic film of a lubricated reciprocating seal: film thickness ∝ (μ·v)^½, so the shear force ∝ (μ·v)^½ (Müller & Nau, *Fluid Sealing Technology*); the plant's friction is linear in speed, so its coefficient takes the viscosity's square root |
//! | internal leakage | × ν_ref/ν | laminar flow through the spool and piston clearances (Hagen–Poiseuille in an annular gap) |
//!
//! Not changed by temperature, with the reason: the orifices' turbulent
//! flow Cq·A·√(2Δp/ρ) depends on viscosity only through Cq, which is
//! nearly constant above the transition Reynolds number; the laminar
//! transition pressure of the plant's smooth orifice law
//! (`fluid.laminar_dp_pa`) is a smoothing of the flow's sign change near
//! Δp = 0, not a fitted laminar regime; Coulomb friction is the seals'
//! boundary friction. Entrained air is part of the plant file's effective
//! bulk modulus at its reference temperature.

use serde::Serialize;

use crane_motions::error::FieldError;

use crate::params::{ActuatorParams, Oil, PlantParams};

/// Kinematic viscosity [mm²/s] of `oil` at `temperature_c` by ASTM D341:
/// log₁₀ log₁₀(ν + 0.7) = A − B·log₁₀ T, the line through the oil's 40 °C
/// and 100 °C values (T in kelvin).
pub fn viscosity_mm2_s(oil: &Oil, temperature_c: f64) -> f64 {
    let z = |nu: f64| (nu + 0.7).log10().log10();
    let t = |c: f64| (c + 273.15).log10();
    let (t40, t100) = (t(40.0), t(100.0));
    let b = (z(oil.viscosity_40c_mm2_s) - z(oil.viscosity_100c_mm2_s)) / (t100 - t40);
    let a = z(oil.viscosity_40c_mm2_s) + b * t40;
    10f64.powf(10f64.powf(a - b * t(temperature_c))) - 0.7
}

/// How the oil at `temperature_c` differs from the oil at the plant file's
/// reference temperature: factors on the quantities it changes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OilFactors {
    /// Kinematic viscosity there [mm²/s].
    pub viscosity_mm2_s: f64,
    /// Factor on the bulk modulus.
    pub bulk_modulus: f64,
    /// Factor on the density.
    pub density: f64,
    /// Factor on the viscous friction coefficients.
    pub viscous_friction: f64,
    /// Factor on the internal leakage.
    pub leakage: f64,
}

/// The oil's factors at `temperature_c` against its reference temperature
/// (table in the module documentation).
pub fn oil_at(oil: &Oil, temperature_c: f64) -> OilFactors {
    let nu = viscosity_mm2_s(oil, temperature_c);
    let nu_ref = viscosity_mm2_s(oil, oil.reference_temperature_c);
    let dt = temperature_c - oil.reference_temperature_c;
    OilFactors {
        viscosity_mm2_s: nu,
        bulk_modulus: (-oil.bulk_modulus_per_k * dt).exp(),
        density: 1.0 / (1.0 + oil.thermal_expansion_per_k * dt),
        viscous_friction: (nu / nu_ref).sqrt(),
        leakage: nu_ref / nu,
    }
}

/// Operating conditions: each one set replaces what the plant file says;
/// one not set keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Conditions {
    /// Tip mass: grapple and its load \[kg\] (the plant file's `payload_kg`).
    pub payload_kg: Option<f64>,
    /// Oil temperature [°C] (the plant file's is `oil.reference_temperature_c`).
    pub oil_temperature_c: Option<f64>,
    /// Largest pump flow [L/min] (the plant file's `supply.pump_flow_m3_s`;
    /// absent there: unlimited).
    pub pump_flow_l_min: Option<f64>,
    /// Internal leakage as a multiple of the plant file's (wear: a worn
    /// spool or piston seal leaks tens to hundreds of times more).
    pub leakage_factor: Option<f64>,
}

/// Oil temperatures a condition may name [°C]: a mineral oil's working
/// range, from a cold start in a Nordic winter to the 100 °C beyond which
/// oil coolers and seals are out of their ratings.
pub const OIL_TEMPERATURE_RANGE_C: (f64, f64) = (-30.0, 100.0);

/// Pump flows a condition may name [L/min]: a hand pump to the largest
/// mobile pumps (the plant file's own bound).
pub const PUMP_FLOW_RANGE_L_MIN: (f64, f64) = (1.0, 1000.0);

/// Leakage factors a condition may name: none at all to a thousand times
/// the plant file's (beyond, the plant file's own bound on the leakage
/// coefficient refuses it).
pub const LEAKAGE_FACTOR_RANGE: (f64, f64) = (0.0, 1000.0);

impl Conditions {
    /// These conditions with the ones `later` sets replacing them.
    pub fn then(&self, later: &Conditions) -> Conditions {
        Conditions {
            payload_kg: later.payload_kg.or(self.payload_kg),
            oil_temperature_c: later.oil_temperature_c.or(self.oil_temperature_c),
            pump_flow_l_min: later.pump_flow_l_min.or(self.pump_flow_l_min),
            leakage_factor: later.leakage_factor.or(self.leakage_factor),
        }
    }

    /// Whether no condition is set.
    pub fn is_empty(&self) -> bool {
        *self == Conditions::default()
    }

    /// Checks each value on its own (the field names are the scenario
    /// file's, under `prefix`).
    pub fn validate(&self, prefix: &str) -> Result<(), FieldError> {
        let check = |name: &str, v: Option<f64>, bounds: (f64, f64), unit: &str| match v {
            Some(v) => {
                FieldError::check_range(&format!("{prefix}{name}"), v, bounds, unit).map(|_| ())
            }
            None => Ok(()),
        };
        // the plant file's own payload range
        check("payload_kg", self.payload_kg, (0.0, 1000.0), "kg")?;
        check(
            "oil_temperature_c",
            self.oil_temperature_c,
            OIL_TEMPERATURE_RANGE_C,
            "°C",
        )?;
        check(
            "pump_flow_l_min",
            self.pump_flow_l_min,
            PUMP_FLOW_RANGE_L_MIN,
            "L/min",
        )?;
        check(
            "leakage_factor",
            self.leakage_factor,
            LEAKAGE_FACTOR_RANGE,
            "",
        )
    }

    /// The plant file of the crane `base` under these conditions, checked
    /// like a plant file (errors name the scenario's field under `prefix`).
    pub fn apply(&self, base: &PlantParams, prefix: &str) -> Result<PlantParams, FieldError> {
        self.validate(prefix)?;
        let mut p = base.clone();
        if let Some(m) = self.payload_kg {
            p.payload_kg = m;
        }
        if let Some(t) = self.oil_temperature_c {
            let oil = base.oil.ok_or_else(|| {
                FieldError::new(
                    format!("{prefix}oil_temperature_c"),
                    format!(
                        "plant {} states no [oil] section: its oil temperature cannot be changed",
                        base.name
                    ),
                )
            })?;
            let f = oil_at(&oil, t);
            p.oil_temperature_c = Some(t);
            p.fluid.bulk_modulus_pa *= f.bulk_modulus;
            p.fluid.density_kg_m3 *= f.density;
            p.valves.leakage_m3_s_pa *= f.leakage;
            for a in p.actuators.iter_mut() {
                let viscous = match a {
                    ActuatorParams::Rotary {
                        friction_viscous, ..
                    }
                    | ActuatorParams::Boom {
                        friction_viscous, ..
                    }
                    | ActuatorParams::Telescope {
                        friction_viscous, ..
                    } => friction_viscous,
                };
                *viscous *= f.viscous_friction;
            }
        }
        if let Some(flow) = self.pump_flow_l_min {
            p.supply.pump_flow_m3_s = Some(flow / 60_000.0);
        }
        if let Some(k) = self.leakage_factor {
            p.valves.leakage_m3_s_pa *= k;
        }
        p.validate().map_err(|FieldError { field, reason }| {
            FieldError::new(
                format!("{prefix}conditions"),
                format!("the crane under these conditions is out of range: {field} {reason}"),
            )
        })?;
        Ok(p)
    }
}
