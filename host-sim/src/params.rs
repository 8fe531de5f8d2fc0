//! Plant parameters: mass properties, fluid, supply, valves, actuators, end
//! stops and sensors, read from a documented TOML file
//! (`host-sim/params/umea-lab-hydraulics.toml` is the default, compiled in).

use std::path::Path;

use crane_motions::crane::Crane;
use crane_motions::error::FieldError;
use crane_motions::linkage::CylinderPins;
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// The built-in parameter file.
pub const DEFAULT_PARAMS_TOML: &str = include_str!("../params/umea-lab-hydraulics.toml");

/// Mass properties of one link, in its DH frame (the planner's type, which
/// its URDF writer reads from the same plant files).
pub use crane_motions::urdf::LinkInertia;

/// Oil properties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    /// Effective bulk modulus β \[Pa\].
    pub bulk_modulus_pa: f64,
    /// Density ρ [kg/m³].
    pub density_kg_m3: f64,
    /// Orifice discharge coefficient Cq.
    pub discharge_coefficient: f64,
    /// Pressure drop below which orifice flow is laminar \[Pa\].
    pub laminar_dp_pa: f64,
}

/// Supply and tank.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Supply {
    /// Pump pressure \[Pa\].
    pub pressure_pa: f64,
    /// Port relief setting \[Pa\].
    pub relief_pa: f64,
    /// Tank pressure \[Pa\].
    pub tank_pa: f64,
    /// Δp held across each meter-in edge by the section compensators \[Pa\].
    pub compensator_dp_pa: f64,
    /// Largest flow the pump delivers [m³/s] (engine speed × displacement;
    /// what other functions on the same pump leave): absent, it delivers
    /// whatever the valves ask. When the sections ask for more, every
    /// meter-in flow is cut by the same factor (post-compensated flow
    /// sharing, as load-sensing valve blocks with flow sharing do; see
    /// `Hydraulics::pump_share`).
    #[serde(default)]
    pub pump_flow_m3_s: Option<f64>,
}

/// The hydraulic oil's temperature behaviour (see `crate::sim::conditions`):
/// the plant file's bulk modulus, density, viscous frictions and leakage
/// hold at `reference_temperature_c`; another oil temperature changes them
/// by the relations of `crate::sim::conditions::oil_at`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Oil {
    /// Kinematic viscosity at 40 °C [mm²/s] (the ISO VG grade: VG 46 is
    /// 46 mm²/s).
    pub viscosity_40c_mm2_s: f64,
    /// Kinematic viscosity at 100 °C [mm²/s] (the oil's datasheet; with
    /// the 40 °C value it fixes the ASTM D341 line).
    pub viscosity_100c_mm2_s: f64,
    /// Oil temperature at which the file's fluid, friction and leakage
    /// values hold [°C].
    pub reference_temperature_c: f64,
    /// Relative fall of the bulk modulus per kelvin [1/K].
    pub bulk_modulus_per_k: f64,
    /// Cubical thermal expansion coefficient [1/K].
    pub thermal_expansion_per_k: f64,
}

/// The operating envelope the crane is built and its tables are made for:
/// what a working day brings (the load in the grapple, the oil warming
/// up, the transducers' zeros).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Envelope {
    /// Tip mass with the grapple empty (grapple and rotator) \[kg\].
    pub grapple_kg: f64,
    /// Rated payload: the largest tip mass, grapple and load \[kg\]
    /// (`crane-sim envelope` derives it from the library's motions).
    pub rated_payload_kg: f64,
    /// Oil temperatures from a cold start to a hot afternoon [°C].
    pub oil_temperature_c: [f64; 2],
    /// Transducer zeros lie within ± this of their calibration \[Pa\].
    pub transducer_zero_spread_pa: f64,
}

/// Valve parameters common to all sections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Valves {
    /// Spool bandwidth (first-order lag) \[Hz\].
    pub bandwidth_hz: f64,
    /// Overlap as a fraction of full stroke.
    pub overlap: f64,
    /// Outlet pressure the meter-out edges are sized for at rated speed \[Pa\].
    pub min_back_pressure_pa: f64,
    /// Internal leakage A↔B [m³/(s·Pa)].
    pub leakage_m3_s_pa: f64,
    /// Relief flow per Pa above the relief setting [m³/(s·Pa)].
    pub relief_gain_m3_s_pa: f64,
    /// Configuration the valves are sized at [rad, rad, rad, m].
    pub reference_q: [f64; 4],
}

/// One actuator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ActuatorParams {
    /// Rack-and-pinion slew actuator.
    Rotary {
        /// Displacement [m³/rad].
        displacement_m3_rad: f64,
        /// Dead volume per side \[m³\].
        dead_volume_m3: f64,
        /// Coulomb friction [N·m].
        friction_coulomb: f64,
        /// Viscous friction [N·m·s/rad].
        friction_viscous: f64,
    },
    /// Boom cylinder through a triangle linkage.
    Boom {
        /// Bore \[m\].
        bore_m: f64,
        /// Rod diameter \[m\].
        rod_m: f64,
        /// Base pin on the link before the joint, in DH frame j − 1 \[m\]
        /// (`crane_motions::linkage`).
        base_pin_m: [f64; 3],
        /// Eye pin on the link the cylinder turns, in DH frame j \[m\].
        eye_pin_m: [f64; 3],
        /// Dead volume per chamber \[m³\].
        dead_volume_m3: f64,
        /// Coulomb friction \[N\].
        friction_coulomb: f64,
        /// Viscous friction [N·s/m].
        friction_viscous: f64,
    },
    /// Telescope cylinder along the boom.
    Telescope {
        /// Bore \[m\].
        bore_m: f64,
        /// Rod diameter \[m\].
        rod_m: f64,
        /// Dead volume per chamber \[m³\].
        dead_volume_m3: f64,
        /// Coulomb friction \[N\].
        friction_coulomb: f64,
        /// Viscous friction [N·s/m].
        friction_viscous: f64,
    },
}

/// End stops.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndStops {
    /// Stroke beyond each joint limit before the stop [m or rad].
    pub margin: f64,
    /// Stop stiffness [N/m].
    pub stiffness: f64,
    /// Stop damping [N·s/m].
    pub damping: f64,
}

/// Pressure sensors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// Full-scale range \[Pa\].
    pub range_pa: f64,
    /// Noise, one sigma \[Pa\].
    pub noise_pa: f64,
    /// Offset added to every reading \[Pa\].
    pub offset_pa: f64,
}

/// How each valve section of a real crane differs from the catalogue valve
/// the nominal model assumes (`host-sim/params/lab-crane.toml` explains the
/// values). Arrays are in joint order: slew, inner boom, outer boom,
/// telescope. A plant without quirks has ideal, symmetric valves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveQuirks {
    /// Flow-area scale of the meter-in edge, [positive, negative] command.
    pub meter_in_gain: [[f64; 2]; 4],
    /// Flow-area scale of the meter-out edge, [positive, negative] command.
    pub meter_out_gain: [[f64; 2]; 4],
    /// Spool overlap (deadband) per valve, fraction of full stroke
    /// (replaces `valves.overlap`).
    pub overlap: [f64; 4],
    /// Null offset: spool position at zero command, fraction of stroke.
    pub null_offset: [f64; 4],
    /// Hysteresis: width of the backlash band between command and spool
    /// target, fraction of stroke.
    pub hysteresis: [f64; 4],
    /// Offset of each pressure transducer, channels A0 B0 … B3 \[Pa\].
    pub sensor_offset_pa: [f64; 8],
}

impl ValveQuirks {
    /// Ideal valves and sensors with the catalogue overlap `overlap`.
    pub fn ideal(overlap: f64) -> ValveQuirks {
        ValveQuirks {
            meter_in_gain: [[1.0; 2]; 4],
            meter_out_gain: [[1.0; 2]; 4],
            overlap: [overlap; 4],
            null_offset: [0.0; 4],
            hysteresis: [0.0; 4],
            sensor_offset_pa: [0.0; 8],
        }
    }

    fn validate(&self) -> Result<(), FieldError> {
        let check = |field: String, v: f64, lo: f64, hi: f64| range(&field, v, (lo, hi), "");
        for j in 0..4 {
            for d in 0..2 {
                // a section that delivers under a fifth or over 5x its rated
                // flow is a different valve, not a quirk
                check(
                    format!("quirks.meter_in_gain[{j}][{d}]"),
                    self.meter_in_gain[j][d],
                    0.2,
                    5.0,
                )?;
                check(
                    format!("quirks.meter_out_gain[{j}][{d}]"),
                    self.meter_out_gain[j][d],
                    0.2,
                    5.0,
                )?;
            }
            check(format!("quirks.overlap[{j}]"), self.overlap[j], 0.0, 0.49)?;
            check(
                format!("quirks.null_offset[{j}]"),
                self.null_offset[j],
                -0.2,
                0.2,
            )?;
            check(
                format!("quirks.hysteresis[{j}]"),
                self.hysteresis[j],
                0.0,
                0.2,
            )?;
        }
        for (ch, v) in self.sensor_offset_pa.iter().enumerate() {
            check(format!("quirks.sensor_offset_pa[{ch}]"), *v, -2e6, 2e6)?;
        }
        Ok(())
    }
}

impl Oil {
    fn validate(&self) -> Result<(), FieldError> {
        // ISO VG 10 to VG 150 at 40 °C; a mineral oil keeps 5–25% of it at
        // 100 °C (viscosity index about 0–200)
        range(
            "oil.viscosity_40c_mm2_s",
            self.viscosity_40c_mm2_s,
            (5.0, 200.0),
            "mm²/s",
        )?;
        range(
            "oil.viscosity_100c_mm2_s",
            self.viscosity_100c_mm2_s,
            (
                0.05 * self.viscosity_40c_mm2_s,
                0.25 * self.viscosity_40c_mm2_s,
            ),
            "mm²/s (5–25% of the 40 °C value)",
        )?;
        // where a crane's oil runs
        range(
            "oil.reference_temperature_c",
            self.reference_temperature_c,
            (-20.0, 100.0),
            "°C",
        )?;
        // mineral oils lose 0.3–0.8% of their bulk modulus per kelvin
        range(
            "oil.bulk_modulus_per_k",
            self.bulk_modulus_per_k,
            (0.0, 0.02),
            "1/K",
        )?;
        // liquids: 2e-4 (water) to 1.2e-3 /K (light oils)
        range(
            "oil.thermal_expansion_per_k",
            self.thermal_expansion_per_k,
            (0.0, 2e-3),
            "1/K",
        )
    }
}

impl Envelope {
    fn validate(&self) -> Result<(), FieldError> {
        // the plant file's own payload range
        range("envelope.grapple_kg", self.grapple_kg, (0.0, 1000.0), "kg")?;
        range(
            "envelope.rated_payload_kg",
            self.rated_payload_kg,
            (self.grapple_kg, 1000.0),
            "kg (at least the grapple)",
        )?;
        let [cold, hot] = self.oil_temperature_c;
        range("envelope.oil_temperature_c[0]", cold, (-40.0, 100.0), "°C")?;
        range(
            "envelope.oil_temperature_c[1]",
            hot,
            (cold, 100.0),
            "°C (at least the cold end)",
        )?;
        // up to 2 MPa: the plant file's transducer offsets
        range(
            "envelope.transducer_zero_spread_pa",
            self.transducer_zero_spread_pa,
            (0.0, 2e6),
            "Pa",
        )
    }
}

/// Every plant parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Identifier.
    pub name: String,
    /// g [m/s²].
    pub gravity_m_s2: f64,
    /// Point mass at the boom tip \[kg\].
    pub payload_kg: f64,
    /// Link mass properties (4).
    pub links: Vec<LinkInertia>,
    /// Oil.
    pub fluid: Fluid,
    /// Supply.
    pub supply: Supply,
    /// Valves.
    pub valves: Valves,
    /// Actuators (4, joint order).
    pub actuators: Vec<ActuatorParams>,
    /// End stops.
    pub end_stops: EndStops,
    /// Sensors.
    pub sensors: Sensors,
    /// Valve and sensor quirks of a real crane (absent: ideal).
    #[serde(default)]
    pub quirks: Option<ValveQuirks>,
    /// The oil's temperature behaviour (absent: the oil temperature cannot
    /// be changed).
    #[serde(default)]
    pub oil: Option<Oil>,
    /// The operating envelope (absent: not stated).
    #[serde(default)]
    pub envelope: Option<Envelope>,
    /// The oil temperature the plant is at [°C], where a condition set it
    /// (not a plant-file key: absent, the oil's reference temperature).
    #[serde(skip)]
    pub oil_temperature_c: Option<f64>,
}

impl PlantParams {
    /// The oil temperature the plant is at [°C]: the one a condition set,
    /// else the oil's reference temperature (40 °C without an `[oil]`
    /// section: the VG grades' reference).
    pub fn oil_temperature(&self) -> f64 {
        self.oil_temperature_c
            .or(self.oil.map(|o| o.reference_temperature_c))
            .unwrap_or(40.0)
    }

    /// The built-in lab crane parameters.
    pub fn default_lab() -> PlantParams {
        match PlantParams::from_toml_str(DEFAULT_PARAMS_TOML, "<built-in>") {
            Ok(p) => p,
            Err(e) => unreachable!("built-in plant parameters invalid: {e}"),
        }
    }

    /// Reads a parameter file.
    pub fn from_file(path: &Path) -> Result<PlantParams, SimError> {
        let text = crane_motions::input::read_text(path)
            .map_err(crate::error::file_error(path, "cannot read"))?;
        PlantParams::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates parameter text.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<PlantParams, SimError> {
        let p: PlantParams = toml::from_str(text).map_err(|e| SimError::Params {
            origin: origin.into(),
            field: e.span().map_or_else(
                || "toml".into(),
                |s| crane_motions::crane::line_col(text, s.start),
            ),
            reason: e.message().to_string(),
        })?;
        p.validate()
            .map_err(|FieldError { field, reason }| SimError::Params {
                origin: origin.into(),
                field,
                reason,
            })?;
        Ok(p)
    }

    /// Checks every value against the physical range of a crane of this
    /// class (also run on the parameters a scenario's conditions make).
    ///
    /// Every value must lie in the range of a hydraulic crane of this class
    /// (a forestry crane of 5–10 m reach on mobile hydraulics); outside it
    /// the models (orifice flow, chamber stiffness, end stops) and the
    /// integrator's step are not valid, and a value like relief_pa = 1 or
    /// bore_m = 1e-300 would only show up later as an "unstable
    /// integrator". The ranges are wide on purpose: a limit of
    /// plausibility, not a tolerance. Each is checked by
    /// `FieldError::check_range`.
    pub fn validate(&self) -> Result<(), FieldError> {
        if self.links.len() != 4 {
            return Err(FieldError::new(
                "links".into(),
                format!("exactly 4 links needed, got {}", self.links.len()),
            ));
        }
        if self.actuators.len() != 4 {
            return Err(FieldError::new(
                "actuators".into(),
                format!("exactly 4 actuators needed, got {}", self.actuators.len()),
            ));
        }
        // on Earth's surface
        range("gravity_m_s2", self.gravity_m_s2, (9.7, 9.9), "m/s²")?;
        // up to a 1 t log bundle: beyond the class's lifting capacity
        range("payload_kg", self.payload_kg, (0.0, 1000.0), "kg")?;
        for (i, l) in self.links.iter().enumerate() {
            validate_link(l, i)?;
        }
        self.fluid.validate()?;
        self.supply.validate()?;
        self.valves.validate()?;
        for (i, a) in self.actuators.iter().enumerate() {
            a.validate(i)?;
        }
        self.end_stops.validate()?;
        self.validate_linkages(&Crane::umea_lab())?;
        self.sensors.validate()?;
        if let Some(q) = &self.quirks {
            q.validate()?;
        }
        if let Some(oil) = &self.oil {
            oil.validate()?;
        }
        if let Some(e) = &self.envelope {
            e.validate()?;
        }
        Ok(())
    }

    /// Each boom cylinder's pins make a triangle it can drive over its
    /// joint's travel (the limits and the end stops' margin) on `crane`:
    /// the simulator's cranes all have the paper's kinematics
    /// (`Crane::umea_lab`), the frames the links' masses and the pins are
    /// stated in.
    fn validate_linkages(&self, crane: &Crane) -> Result<(), FieldError> {
        let (lim, margin) = (&crane.limits, self.end_stops.margin);
        for (j, (a, link)) in self.actuators.iter().zip(&crane.links).enumerate() {
            if let Some(pins) = a.pins() {
                let travel = (lim.q_min[j] - margin, lim.q_max[j] + margin);
                pins.check(link, travel)
                    .map_err(|reason| FieldError::new(format!("actuators[{j}]"), reason))?;
            }
        }
        Ok(())
    }

    /// The quirks, or ideal valves with the catalogue overlap.
    pub fn valve_quirks(&self) -> ValveQuirks {
        self.quirks
            .unwrap_or_else(|| ValveQuirks::ideal(self.valves.overlap))
    }
}

/// `FieldError::check_range`, the value dropped.
fn range(field: &str, v: f64, bounds: (f64, f64), unit: &str) -> Result<(), FieldError> {
    FieldError::check_range(field, v, bounds, unit).map(|_| ())
}

/// Link `i`'s mass, inertia and centre of mass.
fn validate_link(l: &LinkInertia, i: usize) -> Result<(), FieldError> {
    // a grapple to a crane pillar
    range(
        &format!("links[{i}].mass_kg"),
        l.mass_kg,
        (0.1, 5000.0),
        "kg",
    )?;
    for (k, v) in l.inertia_kgm2.iter().enumerate() {
        range(
            &format!("links[{i}].inertia_kgm2[{k}]"),
            *v,
            (1e-3, 1e5),
            "kg·m²",
        )?;
    }
    for (k, v) in l.com_m.iter().enumerate() {
        // within the link's own 10 m
        range(&format!("links[{i}].com_m[{k}]"), *v, (-10.0, 10.0), "m")?;
    }
    Ok(())
}

impl Fluid {
    fn validate(&self) -> Result<(), FieldError> {
        // entrained air (0.1 GPa) to stiff steel-piped mineral oil (2.5 GPa)
        range(
            "fluid.bulk_modulus_pa",
            self.bulk_modulus_pa,
            (1e8, 2.5e9),
            "Pa",
        )?;
        // hydraulic oils and water glycols
        range(
            "fluid.density_kg_m3",
            self.density_kg_m3,
            (700.0, 1200.0),
            "kg/m³",
        )?;
        // orifice discharge coefficients (sharp-edged: about 0.6–0.7)
        range(
            "fluid.discharge_coefficient",
            self.discharge_coefficient,
            (0.3, 1.0),
            "",
        )?;
        range("fluid.laminar_dp_pa", self.laminar_dp_pa, (1e3, 2e6), "Pa")
    }
}

impl Supply {
    fn validate(&self) -> Result<(), FieldError> {
        // mobile hydraulics: 5–42 MPa pumps and reliefs
        let pressure = (5e6, 42e6);
        range("supply.pressure_pa", self.pressure_pa, pressure, "Pa")?;
        range("supply.relief_pa", self.relief_pa, pressure, "Pa")?;
        range("supply.tank_pa", self.tank_pa, (0.0, 1e6), "Pa")?;
        range(
            "supply.compensator_dp_pa",
            self.compensator_dp_pa,
            (1e5, 5e6),
            "Pa",
        )?;
        if self.compensator_dp_pa >= self.pressure_pa {
            return Err(FieldError::new(
                "supply.compensator_dp_pa".into(),
                "must be below the supply pressure".into(),
            ));
        }
        if let Some(flow) = self.pump_flow_m3_s {
            // 1 L/min (a hand pump) to 1,000 L/min (the largest mobile pumps)
            range(
                "supply.pump_flow_m3_s",
                flow,
                (1.0 / 60_000.0, 1000.0 / 60_000.0),
                "m³/s",
            )?;
        }
        Ok(())
    }
}

impl Valves {
    fn validate(&self) -> Result<(), FieldError> {
        // proportional valves: a few Hz (pilot-operated) to 200 Hz (servo)
        range("valves.bandwidth_hz", self.bandwidth_hz, (1.0, 200.0), "Hz")?;
        if !(0.0..0.5).contains(&self.overlap) {
            return Err(FieldError::new(
                "valves.overlap".into(),
                format!("must be in [0, 0.5), got {}", self.overlap),
            ));
        }
        range(
            "valves.min_back_pressure_pa",
            self.min_back_pressure_pa,
            (1e3, 5e6),
            "Pa",
        )?;
        // up to 0.6 L/min per MPa: a worn spool
        range(
            "valves.leakage_m3_s_pa",
            self.leakage_m3_s_pa,
            (0.0, 1e-11),
            "m³/(s·Pa)",
        )?;
        range(
            "valves.relief_gain_m3_s_pa",
            self.relief_gain_m3_s_pa,
            (1e-12, 1e-7),
            "m³/(s·Pa)",
        )
    }
}

impl ActuatorParams {
    /// The rod side's area over the piston side's, A_B/A_A: 1 for the
    /// rotary slew (equal displacement both ways), 1 − (rod/bore)² for a
    /// cylinder (`validate` keeps the rod inside the bore).
    pub fn area_ratio(&self) -> f64 {
        match *self {
            ActuatorParams::Rotary { .. } => 1.0,
            ActuatorParams::Boom { bore_m, rod_m, .. }
            | ActuatorParams::Telescope { bore_m, rod_m, .. } => 1.0 - (rod_m / bore_m).powi(2),
        }
    }

    /// A boom cylinder's pins (`None` for the other kinds).
    pub fn pins(&self) -> Option<CylinderPins> {
        match *self {
            ActuatorParams::Boom {
                base_pin_m,
                eye_pin_m,
                ..
            } => Some(CylinderPins {
                base_m: base_pin_m,
                eye_m: eye_pin_m,
            }),
            _ => None,
        }
    }

    /// The named sizes and the Coulomb and viscous friction.
    fn sizes(&self) -> (Vec<(&'static str, f64)>, [f64; 2]) {
        match *self {
            ActuatorParams::Rotary {
                displacement_m3_rad,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
            } => (
                vec![
                    ("displacement_m3_rad", displacement_m3_rad),
                    ("dead_volume_m3", dead_volume_m3),
                ],
                [friction_coulomb, friction_viscous],
            ),
            ActuatorParams::Boom {
                bore_m,
                rod_m,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
                ..
            } => (
                vec![
                    ("bore_m", bore_m),
                    ("rod_m", rod_m),
                    ("dead_volume_m3", dead_volume_m3),
                ],
                [friction_coulomb, friction_viscous],
            ),
            ActuatorParams::Telescope {
                bore_m,
                rod_m,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
            } => (
                vec![
                    ("bore_m", bore_m),
                    ("rod_m", rod_m),
                    ("dead_volume_m3", dead_volume_m3),
                ],
                [friction_coulomb, friction_viscous],
            ),
        }
    }

    /// Actuator `i`'s sizes, friction, and rod inside its bore.
    fn validate(&self, i: usize) -> Result<(), FieldError> {
        let (sizes, frictions) = self.sizes();
        for (name, v) in sizes.iter().copied() {
            let (bounds, unit) = match name {
                // cylinders of 10 mm to 0.5 m bore
                "bore_m" | "rod_m" => ((0.01, 0.5), "m"),
                // hoses and end caps: 10 mL to 10 L
                "dead_volume_m3" => ((1e-5, 1e-2), "m³"),
                // slew motors: 1 mL to 10 L per rad
                _ => ((1e-6, 1e-2), "m³/rad"),
            };
            range(&format!("actuators[{i}].{name}"), v, bounds, unit)?;
        }
        range(
            &format!("actuators[{i}].friction_coulomb"),
            frictions[0],
            (0.0, 1e5),
            "N or N·m",
        )?;
        range(
            &format!("actuators[{i}].friction_viscous"),
            frictions[1],
            (0.0, 1e6),
            "N·s/m or N·m·s/rad",
        )?;
        let size = |n: &str| sizes.iter().find(|(name, _)| *name == n).map(|x| x.1);
        if let (Some(bore), Some(rod)) = (size("bore_m"), size("rod_m")) {
            if rod >= bore {
                return Err(FieldError::new(
                    format!("actuators[{i}].rod_m"),
                    format!("must be smaller than the bore {bore}, got {rod}"),
                ));
            }
        }
        Ok(())
    }
}

impl EndStops {
    fn validate(&self) -> Result<(), FieldError> {
        // rubber buffers (1e5) to steel on steel (1e9)
        range(
            "end_stops.stiffness",
            self.stiffness,
            (1e5, 1e9),
            "N/m or N·m/rad",
        )?;
        range("end_stops.damping", self.damping, (0.0, 1e8), "N·s/m")?;
        range("end_stops.margin", self.margin, (0.0, 0.1), "m or rad")
    }
}

impl Sensors {
    fn validate(&self) -> Result<(), FieldError> {
        // transducers of 1 to 100 MPa span
        range("sensors.range_pa", self.range_pa, (1e6, 1e8), "Pa")?;
        range("sensors.noise_pa", self.noise_pa, (0.0, 1e6), "Pa")?;
        range("sensors.offset_pa", self.offset_pa, (-1e6, 1e6), "Pa")
    }
}
