//! The crane's rated load, derived from the motions it runs: the largest
//! tip mass (grapple and load) at which every actuator holds and moves
//! every planned sample of every library motion with its chamber pressure
//! at least 20% below the port relief and below what the compensated
//! valves need for full flow (`crane-sim envelope`).
//!
//! Per planned sample (q, q̇, q̈) the joint torques are the rigid body's
//! inverse dynamics (recursive Newton–Euler with gravity), affine in the
//! tip mass m: τ(m) = τ(0) + m·(τ(1 kg) − τ(0)), exactly, since the
//! dynamics are linear in each body's mass parameters. The cylinder must
//! give F = τ/arm + friction (Coulomb and viscous, against the motion), so
//! p_A·A_A − p_B·A_B = F. The loaded chamber's pressure is the one with the
//! other chamber at the valves' minimum back pressure
//! (`valves.min_back_pressure_pa`, what the meter-out edges are sized to
//! keep): p_A = (F + p_back·A_B)/A_A for F > 0, p_B = (p_back·A_A − F)/A_B
//! otherwise. It is affine in m on each side of F's sign change, and rises
//! with m wherever the load pulls the way gravity does, so the largest
//! admissible m is found by bisection on "every sample admissible".
//!
//! The supply limit is derived beside it: a compensated meter-in edge keeps
//! its flow only while the loaded chamber stays below the supply pressure
//! less the compensator's Δp; above it the crane slows
//! (`Hydraulics::chamber_flows`). And the rigid body is not the whole
//! crane: the simulated crane tracking each motion in closed loop (the
//! bake's recording run) is rated too ([`largest_tracked_payload`]), and
//! the rated load is the smallest of the three.

use serde::Serialize;

use crane_motions::trajectory::Trajectory;

use crate::params::PlantParams;
use crate::sim::plant::Plant;

/// The pressure margin to the relief a rated load keeps [-]: 20% (the
/// product's requirement; the relief must never open in normal work, and a
/// 20% margin covers dynamic pressure peaks above the rigid-body estimate:
/// the boom mode's ringing at the start of a move).
pub const RELIEF_MARGIN: f64 = 0.2;

/// Tip masses searched \[kg\]: the plant file's payload range.
pub const PAYLOAD_SEARCH_KG: (f64, f64) = (0.0, 1000.0);

/// Bisection resolution of the tip mass \[kg\].
pub const PAYLOAD_RESOLUTION_KG: f64 = 0.05;

/// Where a motion is closest to a pressure limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limiting {
    /// Joint (0 slew … 3 telescope).
    pub joint: usize,
    /// Time in the motion \[s\].
    pub t_s: f64,
    /// Chamber (A or B) whose pressure reaches the limit.
    pub chamber: char,
}

/// The largest tip mass one motion allows under one pressure limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionLimit {
    /// Largest tip mass \[kg\] (the search's upper end if none limits it).
    pub payload_kg: f64,
    /// Where the limit is reached at that mass (none below the search's
    /// upper end).
    pub limiting: Option<Limiting>,
}

/// The loaded chamber's pressure [Pa] and which chamber, for actuator `j`
/// of `plant` giving torque `tau` at joint position `q` and velocity `qd`.
fn loaded_pressure(plant: &Plant, j: usize, q: f64, qd: f64, tau: f64) -> (f64, char) {
    let act = &plant.hydraulics.actuators[j];
    let back = plant.hydraulics.params.valves.min_back_pressure_pa;
    let arm = act.geometry.at(q).1;
    let speed = arm * qd;
    // friction opposes the cylinder's motion: the actuator supplies it too
    let friction = act.friction_coulomb * speed.signum() * f64::from(speed != 0.0)
        + act.friction_viscous * speed;
    let force = tau / arm + friction;
    if force > 0.0 {
        ((force + back * act.area_b) / act.area_a, 'A')
    } else {
        ((back * act.area_a - force) / act.area_b, 'B')
    }
}

/// The first sample of `traj` at which a chamber of the crane with tip mass
/// `payload_kg` exceeds `limit_pa`, if any.
fn first_excess(
    params: &PlantParams,
    plant: &Plant,
    traj: &Trajectory,
    payload_kg: f64,
    limit_pa: f64,
) -> Option<Limiting> {
    let mut p = params.clone();
    p.payload_kg = payload_kg;
    let chain = crate::sim::rigid_body::Chain::of(&p, &plant.chain.crane);
    for (k, q) in traj.q.iter().enumerate() {
        let frames = chain.frames(q);
        let tau = chain.rne(&frames, &traj.qd[k], &traj.qdd[k], true);
        for j in 0..4 {
            let (pressure, chamber) = loaded_pressure(plant, j, q[j], traj.qd[k][j], tau[j]);
            if pressure > limit_pa {
                return Some(Limiting {
                    joint: j,
                    t_s: traj.t[k],
                    chamber,
                });
            }
        }
    }
    None
}

/// The largest tip mass at which no chamber of `plant` (with `params`'
/// dynamics) exceeds `limit_pa` along `traj`.
pub fn largest_payload(
    params: &PlantParams,
    plant: &Plant,
    traj: &Trajectory,
    limit_pa: f64,
) -> MotionLimit {
    let (mut lo, mut hi) = PAYLOAD_SEARCH_KG;
    if first_excess(params, plant, traj, hi, limit_pa).is_none() {
        return MotionLimit {
            payload_kg: hi,
            limiting: None,
        };
    }
    if let Some(at) = first_excess(params, plant, traj, lo, limit_pa) {
        return MotionLimit {
            payload_kg: lo,
            limiting: Some(at),
        };
    }
    while hi - lo > PAYLOAD_RESOLUTION_KG {
        let mid = 0.5 * (lo + hi);
        if first_excess(params, plant, traj, mid, limit_pa).is_some() {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    MotionLimit {
        payload_kg: lo,
        limiting: first_excess(params, plant, traj, hi, limit_pa),
    }
}

/// The pressure limits of the rating \[Pa\]: the relief less its margin, and
/// the supply less the compensator's Δp.
pub fn pressure_limits(params: &PlantParams) -> (f64, f64) {
    (
        (1.0 - RELIEF_MARGIN) * params.supply.relief_pa,
        params.supply.pressure_pa - params.supply.compensator_dp_pa,
    )
}

/// One motion's rating: under the relief margin and under the supply.
#[derive(Debug, Clone, Serialize)]
pub struct MotionRating {
    /// Motion name.
    pub motion: String,
    /// Largest tip mass with 20% margin to the relief.
    pub relief: MotionLimit,
    /// Largest tip mass the compensated valves still drive at full flow.
    pub supply: MotionLimit,
    /// Largest tip mass at which the simulated crane, tracking the motion
    /// in closed loop, keeps 20% margin to the relief (if computed).
    pub tracked: Option<MotionLimit>,
}

/// Rates `plant` (with `params`' dynamics) on each of `motions` by the
/// rigid body's pressures.
pub fn rate(
    params: &PlantParams,
    plant: &Plant,
    motions: &[(String, Trajectory)],
) -> Vec<MotionRating> {
    let (relief, supply) = pressure_limits(params);
    motions
        .iter()
        .map(|(name, traj)| MotionRating {
            motion: name.clone(),
            relief: largest_payload(params, plant, traj, relief),
            supply: largest_payload(params, plant, traj, supply),
            tracked: None,
        })
        .collect()
}

/// Bisection resolution of the tracked rating \[kg\]: each step is one
/// tracking run of the motion.
pub const TRACKED_RESOLUTION_KG: f64 = 1.0;

/// The largest tip mass, at most `upper_kg`, at which the bake's tracking
/// run of `traj` keeps every chamber 20% below the relief (bisection:
/// the peak rises with the load, the way gravity pulls).
pub fn largest_tracked_payload(
    params: &PlantParams,
    nominal: &PlantParams,
    crane: &crane_motions::crane::Crane,
    traj: &Trajectory,
    upper_kg: f64,
) -> Result<MotionLimit, crate::error::SimError> {
    let (relief, _) = pressure_limits(params);
    let admissible = |kg: f64| -> Result<Option<Limiting>, crate::error::SimError> {
        let (peak, at) = tracked_peak(params, nominal, crane, traj, kg)?;
        Ok((peak > relief).then_some(at))
    };
    if admissible(upper_kg)?.is_none() {
        return Ok(MotionLimit {
            payload_kg: upper_kg,
            limiting: None,
        });
    }
    let (mut lo, mut hi) = (PAYLOAD_SEARCH_KG.0, upper_kg);
    if let Some(at) = admissible(lo)? {
        return Ok(MotionLimit {
            payload_kg: lo,
            limiting: Some(at),
        });
    }
    while hi - lo > TRACKED_RESOLUTION_KG {
        let mid = 0.5 * (lo + hi);
        if admissible(mid)?.is_some() {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(MotionLimit {
        payload_kg: lo,
        limiting: admissible(hi)?,
    })
}

/// The rated tip mass of a rating: the smallest mass over the motions and
/// the limits \[kg\]. The supply limit counts: above it the compensated
/// valves lose flow, the crane slows, and no recorded feed-forward carries
/// it along its plan. The tracked limit counts: lowering an overrunning
/// load through a meter-out orifice (the plant has no load-holding valves)
/// lets the rod side cavitate and the load ring against the orifice, with
/// pressure peaks the rigid body does not see.
pub fn rated_payload_kg(ratings: &[MotionRating]) -> f64 {
    ratings
        .iter()
        .flat_map(|r| {
            [
                Some(r.relief.payload_kg),
                Some(r.supply.payload_kg),
                r.tracked.map(|t| t.payload_kg),
            ]
        })
        .flatten()
        .fold(PAYLOAD_SEARCH_KG.1, f64::min)
}

/// The highest chamber pressure of the bake's closed-loop tracking run
/// (`sim_sessions::track`: the nominal model's valve inverse plus PI on the commissioning kit, the booms damped on ΔP)
/// of `traj` on the crane of `params` (kinematics `crane`) with tip mass
/// `payload_kg`, valves sized on `nominal` \[Pa\], and where it is.
pub fn tracked_peak(
    params: &PlantParams,
    nominal: &PlantParams,
    crane: &crane_motions::crane::Crane,
    traj: &Trajectory,
    payload_kg: f64,
) -> Result<(f64, Limiting), crate::error::SimError> {
    let mut p = params.clone();
    p.payload_kg = payload_kg;
    let plant = Plant::build(&p, crane, nominal);
    let model = Plant::new(nominal, crane);
    let rec = crate::sim::sim_sessions::track(
        &model,
        &plant,
        traj,
        &crate::build::bake::BakeSettings::default(),
    )?;
    let mut peak = (
        0.0,
        Limiting {
            joint: 0,
            t_s: 0.0,
            chamber: 'A',
        },
    );
    for (k, s) in rec.states.iter().enumerate() {
        for j in 0..4 {
            for (pressure, chamber) in [(s.pa[j], 'A'), (s.pb[j], 'B')] {
                if pressure > peak.0 {
                    peak = (
                        pressure,
                        Limiting {
                            joint: j,
                            t_s: k as f64 * rec.period_s,
                            chamber,
                        },
                    );
                }
            }
        }
    }
    Ok(peak)
}
