//! Hydraulic actuation: proportional 4/3 closed-centre valves (spool lag,
//! overlap, pressure-compensated meter-in edge, orifice meter-out edge, port
//! reliefs, internal leakage), chamber pressure dynamics with dead volumes,
//! and the actuators' geometry: a rotary slew actuator, boom cylinders
//! through a triangle linkage (law of cosines, moment arm) and the
//! telescope cylinder.
//!
//! Orifice flow: Q = Cq·A·√(2/ρ)·Δp/(Δp² + Δp_l²)^¼, which is
//! Cq·A·√(2|Δp|/ρ)·sign(Δp) for |Δp| ≫ Δp_l and linear (laminar) near 0.
//! Chambers: ṗ_A = β/V_A·(Q_A − A_A·ṡ), ṗ_B = β/V_B·(Q_B + A_B·ṡ).

use crane_motions::crane::DhLink;
use crane_motions::linkage::CylinderPins;
use serde::Serialize;

use crate::params::{ActuatorParams, PlantParams};
use crate::sim::rigid_body::Chain;

/// Actuator geometry, joint-space to cylinder-space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Geometry {
    /// s = q − q_start, moment arm 1 (slew rotary actuator, telescope).
    Direct {
        /// q at s = 0.
        q_start: f64,
    },
    /// Triangle: L = √(a² + b² − 2ab·cos(φ0 + q)), s = L − L_start.
    Triangle {
        /// Base distance a \[m\].
        base: f64,
        /// Arm distance b \[m\].
        arm: f64,
        /// φ0 \[rad\].
        angle_offset: f64,
        /// L at s = 0 \[m\].
        length_start: f64,
    },
}

impl Geometry {
    /// Cylinder position s [m or rad] and moment arm ds/dq at joint value q.
    pub fn at(&self, q: f64) -> (f64, f64) {
        let (pos, arm, _) = self.at_with_slope(q);
        (pos, arm)
    }

    /// Cylinder position s, moment arm ds/dq and its slope d²s/dq² at q:
    /// for the triangle, d(ab·sin φ / L)/dφ = (ab·cos φ − (ds/dq)²) / L.
    pub fn at_with_slope(&self, q: f64) -> (f64, f64, f64) {
        match *self {
            Geometry::Direct { q_start } => (q - q_start, 1.0, 0.0),
            Geometry::Triangle {
                base,
                arm,
                angle_offset,
                length_start,
            } => {
                let (sin, cos) = (angle_offset + q).sin_cos();
                let len = (base * base + arm * arm - 2.0 * base * arm * cos)
                    .max(1e-12)
                    .sqrt();
                let moment_arm = base * arm * sin / len;
                (
                    len - length_start,
                    moment_arm,
                    (base * arm * cos - moment_arm * moment_arm) / len,
                )
            }
        }
    }
}

/// Orifice areas of one valve section at full opening \[m²\]: index 0 for a
/// positive command (P→A, B→T), 1 for a negative one (P→B, A→T).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ValveAreas {
    /// Meter-in edge.
    pub meter_in: [f64; 2],
    /// Meter-out edge.
    pub meter_out: [f64; 2],
}

/// One actuator with its valve section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Actuator {
    /// Joint-to-cylinder geometry.
    pub geometry: Geometry,
    /// Piston-side area (or displacement per rad) [m² or m³/rad].
    pub area_a: f64,
    /// Rod-side area [m² or m³/rad].
    pub area_b: f64,
    /// Usable stroke [m or rad].
    pub stroke: f64,
    /// Dead volume per chamber \[m³\].
    pub dead_volume: f64,
    /// Coulomb friction [N or N·m].
    pub friction_coulomb: f64,
    /// Viscous friction [N·s/m or N·m·s/rad].
    pub friction_viscous: f64,
    /// Valve orifice areas.
    pub valve: ValveAreas,
    /// Spool overlap (deadband), fraction of full stroke.
    pub overlap: f64,
}

/// Smooth orifice flow [m³/s] through area `area` at pressure drop `dp`.
pub fn orifice_flow(area: f64, dp: f64, cq: f64, density: f64, laminar_dp: f64) -> f64 {
    cq * area * (2.0 / density).sqrt() * dp / (dp * dp + laminar_dp * laminar_dp).sqrt().sqrt()
}

/// The hydraulic system of the crane.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hydraulics {
    /// Actuators, joint order.
    pub actuators: [Actuator; 4],
    /// Parameters (fluid, supply, valves, stops).
    #[serde(skip)]
    pub params: PlantParams,
}

/// Sizing report: the areas chosen and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SizingReport {
    /// Mean moment arm over the middle half of each joint's range.
    pub reference_arm: [f64; 4],
    /// Cylinder force holding gravity at the reference configuration \[N\].
    pub holding_force: [f64; 4],
}

impl Hydraulics {
    /// Builds the actuators from `params` for a crane with joint limits
    /// `q_min`, `q_max`, and sizes the valves so that full opening gives
    /// `rated_pos` / `rated_neg` joint velocities at the reference
    /// configuration (mid-range moment arm, gravity load of `chain`).
    pub fn new(
        params: &PlantParams,
        chain: &Chain,
        rated_pos: [f64; 4],
        rated_neg: [f64; 4],
    ) -> (Hydraulics, SizingReport) {
        let lim = &chain.crane.limits;
        let margin = params.end_stops.margin;
        // (a validated plant file has exactly 4 actuators; a missing one
        // stays a zero-area direct actuator)
        let mut actuators = [Actuator::unsized_from(
            &ActuatorParams::Rotary {
                displacement_m3_rad: 0.0,
                dead_volume_m3: 0.0,
                friction_coulomb: 0.0,
                friction_viscous: 0.0,
            },
            &chain.crane.links[0],
            (0.0, 0.0),
            params.valves.overlap,
        ); 4];
        let entries = params.actuators.iter().zip(&chain.crane.links);
        for (j, (slot, (a, link))) in actuators.iter_mut().zip(entries).enumerate() {
            *slot = Actuator::unsized_from(
                a,
                link,
                (lim.q_min[j] - margin, lim.q_max[j] + margin),
                params.valves.overlap,
            );
        }
        let report = size_valves(&mut actuators, params, chain, rated_pos, rated_neg);
        (
            Hydraulics {
                actuators,
                params: params.clone(),
            },
            report,
        )
    }

    /// The steady-state inverse of the valve: the command (−1 … 1) whose
    /// compensated meter-in flow moves joint `j` at velocity `v` at joint
    /// position `q` (feed-forward of the tracking controller).
    pub fn command_for_velocity(&self, j: usize, q: f64, v: f64) -> f64 {
        let act = &self.actuators[j];
        let (_, arm) = act.geometry.at(q);
        let speed = (v * arm).abs();
        if speed < 1e-9 {
            return 0.0;
        }
        let dir = usize::from(v * arm < 0.0);
        let opening = (speed * self.opening_per_speed(j)[dir]).min(1.0);
        let u = act.overlap + opening * (1.0 - act.overlap);
        if dir == 0 {
            u
        } else {
            -u
        }
    }

    /// The meter-in opening per cylinder speed of actuator `j` extending
    /// and retracting [1 per m/s]: the side's area over the edge's flow at
    /// full opening and the compensator's pressure drop.
    pub fn opening_per_speed(&self, j: usize) -> [f64; 2] {
        let p = &self.params;
        let act = &self.actuators[j];
        let f = &p.fluid;
        std::array::from_fn(|dir| {
            let area = if dir == 0 { act.area_a } else { act.area_b };
            let full = act.valve.meter_in[dir]
                * orifice_flow(
                    1.0,
                    p.supply.compensator_dp_pa,
                    f.discharge_coefficient,
                    f.density_kg_m3,
                    f.laminar_dp_pa,
                );
            area / full
        })
    }

    /// The flow actuator `j`'s meter-in edge draws from the pump [m³/s] at
    /// spool position `x` and chamber pressures `pa`, `pb`, with the pump
    /// giving all it asks (into chamber A for a positive command, B for a
    /// negative one).
    pub fn pump_demand(&self, j: usize, x: f64, pa: f64, pb: f64) -> f64 {
        let p = &self.params;
        let act = &self.actuators[j];
        let (f, s) = (&p.fluid, &p.supply);
        let opening = ((x.abs() - act.overlap) / (1.0 - act.overlap)).clamp(0.0, 1.0);
        if opening <= 0.0 {
            return 0.0;
        }
        let dir = usize::from(x < 0.0);
        let inlet = if dir == 0 { pa } else { pb };
        orifice_flow(
            opening * act.valve.meter_in[dir],
            (s.pressure_pa - inlet).min(s.compensator_dp_pa).max(0.0),
            f.discharge_coefficient,
            f.density_kg_m3,
            f.laminar_dp_pa,
        )
    }

    /// The share of its demand every meter-in edge gets [0 … 1] when the
    /// sections draw `demand` [m³/s] in all: 1 within the pump's flow (or
    /// with no limit), else the pump's flow over the demand, the same for
    /// every section (post-compensated flow sharing: the sections'
    /// compensators all lower their Δp together, so no function stops while
    /// another takes the whole pump, as load-sensing blocks with flow sharing
    /// behave, e.g. Danfoss PVG with PVBZ flow sharing, Rexroth LUDV).
    pub fn pump_share(&self, demand: f64) -> f64 {
        match self.params.supply.pump_flow_m3_s {
            Some(pump) if demand > pump => pump / demand,
            _ => 1.0,
        }
    }

    /// Net flows into chambers A and B of actuator `j` [m³/s] at spool
    /// position `x` (−1 … 1) and chamber pressures `pa`, `pb`, with
    /// `inflow` through the meter-in edge (its [`Self::pump_demand`] times
    /// the [`Self::pump_share`] it gets).
    pub fn chamber_flows(&self, j: usize, x: f64, pa: f64, pb: f64, inflow: f64) -> (f64, f64) {
        let p = &self.params;
        let act = &self.actuators[j];
        let f = &p.fluid;
        let s = &p.supply;
        let flow = |area: f64, dp: f64| {
            orifice_flow(
                area,
                dp,
                f.discharge_coefficient,
                f.density_kg_m3,
                f.laminar_dp_pa,
            )
        };
        let overlap = act.overlap;
        let opening = ((x.abs() - overlap) / (1.0 - overlap)).clamp(0.0, 1.0);
        let (mut qa, mut qb) = (0.0, 0.0);
        if opening > 0.0 {
            let dir = usize::from(x < 0.0);
            let a_out = opening * act.valve.meter_out[dir];
            if dir == 0 {
                qa += inflow;
                qb -= flow(a_out, pb - s.tank_pa);
            } else {
                qb += inflow;
                qa -= flow(a_out, pa - s.tank_pa);
            }
        }
        let leak = p.valves.leakage_m3_s_pa * (pa - pb);
        qa -= leak + p.valves.relief_gain_m3_s_pa * (pa - s.relief_pa).max(0.0);
        qb += leak - p.valves.relief_gain_m3_s_pa * (pb - s.relief_pa).max(0.0);
        (qa, qb)
    }
}

impl Actuator {
    /// The actuator of plant-file entry `a` on `link` over the joint travel
    /// `q0 … q1` (the limits widened by the end stops' margin), its valve
    /// not yet sized (areas 0: [`size_valves`]).
    fn unsized_from(
        a: &ActuatorParams,
        link: &DhLink,
        (q0, q1): (f64, f64),
        overlap: f64,
    ) -> Actuator {
        let area = |d: f64| std::f64::consts::PI * d * d / 4.0;
        let valve = ValveAreas {
            meter_in: [0.0; 2],
            meter_out: [0.0; 2],
        };
        match *a {
            ActuatorParams::Rotary {
                displacement_m3_rad,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
            } => Actuator {
                geometry: Geometry::Direct { q_start: q0 },
                area_a: displacement_m3_rad,
                area_b: displacement_m3_rad,
                stroke: q1 - q0,
                dead_volume: dead_volume_m3,
                friction_coulomb,
                friction_viscous,
                valve,
                overlap,
            },
            ActuatorParams::Boom {
                bore_m,
                rod_m,
                base_pin_m,
                eye_pin_m,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
            } => {
                let pins = CylinderPins {
                    base_m: base_pin_m,
                    eye_m: eye_pin_m,
                };
                let t = pins.triangle(link);
                let (l0, l1) = (t.length(q0), t.length(q1));
                Actuator {
                    geometry: Geometry::Triangle {
                        base: t.base_m,
                        arm: t.arm_m,
                        angle_offset: t.angle_offset_rad,
                        length_start: l0,
                    },
                    area_a: area(bore_m),
                    area_b: area(bore_m) - area(rod_m),
                    stroke: l1 - l0,
                    dead_volume: dead_volume_m3,
                    friction_coulomb,
                    friction_viscous,
                    valve,
                    overlap,
                }
            }
            ActuatorParams::Telescope {
                bore_m,
                rod_m,
                dead_volume_m3,
                friction_coulomb,
                friction_viscous,
            } => Actuator {
                geometry: Geometry::Direct { q_start: q0 },
                area_a: area(bore_m),
                area_b: area(bore_m) - area(rod_m),
                stroke: q1 - q0,
                dead_volume: dead_volume_m3,
                friction_coulomb,
                friction_viscous,
                valve,
                overlap,
            },
        }
    }
}

/// Sizes every actuator's valve so that full opening gives `rated_pos` /
/// `rated_neg` joint velocities at the reference configuration (mid-range
/// moment arm, gravity load of `chain`): each meter-in edge passes the
/// rated flow at the compensator's ΔP, each meter-out edge at the outlet
/// pressure that holds the load (at least the back pressure).
fn size_valves(
    actuators: &mut [Actuator; 4],
    params: &PlantParams,
    chain: &Chain,
    rated_pos: [f64; 4],
    rated_neg: [f64; 4],
) -> SizingReport {
    let lim = &chain.crane.limits;
    let f = &params.fluid;
    let s = &params.supply;
    let unit_flow = |dp: f64| {
        orifice_flow(
            1.0,
            dp,
            f.discharge_coefficient,
            f.density_kg_m3,
            f.laminar_dp_pa,
        )
    };
    let q_ref = params.valves.reference_q;
    let gravity = chain.gravity_torques(&q_ref);
    let back = params.valves.min_back_pressure_pa;
    let mut report = SizingReport {
        reference_arm: [0.0; 4],
        holding_force: [0.0; 4],
    };
    for (j, act) in actuators.iter_mut().enumerate() {
        let (lo, hi) = (lim.q_min[j], lim.q_max[j]);
        let arm_mean = (0..=20)
            .map(|k| {
                act.geometry
                    .at(lo + (hi - lo) * (0.25 + 0.5 * k as f64 / 20.0))
                    .1
            })
            .sum::<f64>()
            / 21.0;
        let arm_ref = act.geometry.at(q_ref[j]).1;
        let holding = gravity[j] / arm_ref;
        report.reference_arm[j] = arm_mean;
        report.holding_force[j] = holding;
        for (dir, rated) in [(0usize, rated_pos[j]), (1usize, rated_neg[j].abs())] {
            let speed = rated * arm_mean;
            let friction = act.friction_coulomb + act.friction_viscous * speed;
            let (in_area, out_area, outlet_dp) = if dir == 0 {
                // p_A·A_A − p_B·A_B = F_g + friction, p_A ≥ back
                let p_b = back.max((back * act.area_a - holding - friction) / act.area_b);
                (act.area_a, act.area_b, p_b - s.tank_pa)
            } else {
                // p_A·A_A − p_B·A_B = F_g − friction, p_B ≥ back
                let p_a = back.max((holding - friction + back * act.area_b) / act.area_a);
                (act.area_b, act.area_a, p_a - s.tank_pa)
            };
            act.valve.meter_in[dir] = in_area * speed / unit_flow(s.compensator_dp_pa);
            act.valve.meter_out[dir] = out_area * speed / unit_flow(outlet_dp.max(back));
        }
    }
    report
}

impl crate::build::trim_design::ValveInverse for Hydraulics {
    fn command_for_velocity(&self, j: usize, q: f64, v: f64) -> f64 {
        Hydraulics::command_for_velocity(self, j, q, v)
    }

    fn moment_arm(&self, j: usize, q: f64) -> f64 {
        self.actuators[j].geometry.at(q).1
    }

    fn inverse_terms(&self, j: usize) -> (f64, [f64; 2]) {
        (self.actuators[j].overlap, self.opening_per_speed(j))
    }

    fn valve_lag_s(&self) -> f64 {
        1.0 / (2.0 * std::f64::consts::PI * self.params.valves.bandwidth_hz)
    }
}
