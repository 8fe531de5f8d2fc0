//! The fields of a table's positioning of the booms onto its start
//! (`[control] positioning = true`, `crane_core::positioning`), chosen by
//! the bake from the nominal model's valve inverse at the start pose.
//!
//! - The booms move along a minimum-jerk velocity pulse
//!   (`crane_core::positioning`) of at least
//!   [`PositioningSettings::min_move_s`], peaking at no more than
//!   [`PositioningSettings::speed_rad_s`]: the commands are the valve
//!   inverse's for that velocity and at the spool overlap's edge at the
//!   table's initial configuration, one per direction (the overlap and
//!   the cylinder's two areas make them differ).
//! - Only a start whose booms the rest estimate reads so far off that
//!   they put the tip more than [`PositioningSettings::tip_threshold_m`]
//!   from the plan is positioned (the tip's displacement in the booms'
//!   plane per rad of each boom, from the crane's kinematics at the start
//!   pose); a joint within [`PositioningSettings::tolerance_rad`] of its
//!   start is not moved.
//! - After a move every valve is neutral for
//!   [`PositioningSettings::settle_s`], the rest average taking its second
//!   half, and the start check runs again, up to
//!   [`PositioningSettings::passes`] times.

use crane_core::{JointPos, PositioningParams, ValveCommand};
use crane_motions::crane::Crane;
use crane_motions::trajectory::Trajectory;
use serde::Serialize;

use crate::build::trim_design::{ValveInverse, TRIMMED_JOINTS};

/// Joints positioned: the booms, as the trim's (the slew and the telescope
/// are not observed at rest).
pub const POSITIONED_JOINTS: u8 = TRIMMED_JOINTS;

/// The bake's choices for a positioning (documented on each field).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PositioningSettings {
    /// The booms' speed while positioned \[rad/s\]: 0.02. A ±0.02 start is
    /// moved in 1 s; at the booms' valve gains above the overlap
    /// (0.25–0.58 rad/s per unit command) the command is 0.03–0.08 of full
    /// scale beyond the overlap, so the boom mode (4.5–5 Hz) is hardly
    /// excited when the valve closes.
    pub speed_rad_s: f64,
    /// The booms' part of the start's tip offset beyond which a start is
    /// positioned \[m\]: 0.08. Measured on pile-to-bunk's working-day draws
    /// (`--example start_tip_split`): a start whose booms' part is at most
    /// 0.08 m is at most 0.112 m off as a whole (the slew's part added),
    /// and pile-to-bunk's runs go at most 25 mm further from the plan than
    /// they start (those that passed 0.15 m started 129–154 mm off), so
    /// none passes 0.15 m; 220 of 1,000 starts are positioned. A positioned
    /// start is only as far from its plan as the rest estimate's own error
    /// (3–5 mrad), which is then what the nominal-positions baseline
    /// measures: positioning every start (a threshold of 0) took
    /// pile-to-bunk's worst payload decile to 0.57 / 0.55 of a baseline
    /// that small.
    pub tip_threshold_m: f64,
    /// The shortest move \[s\]: 1.0. The pulse's spectrum is down by its
    /// main lobe's end at 2/T = 2 Hz and falls as 1/f³ beyond it, so the
    /// booms' 4.5–5 Hz mode is not rung up when the valve closes. Measured
    /// on pile-to-bunk's 1,000 working-day draws with a 1 s settle: a
    /// constant-speed move (0.5–1 s) left the chambers swinging ±0.5 MPa
    /// at rest and the rest estimate after it 10–24 mrad off, and 49
    /// finished; this pulse, 717. A ±0.02 deviation needs (15/8)·0.02/0.02
    /// = 1.9 s at the speed.
    pub min_move_s: f64,
    /// Deviation left unmoved \[rad\]: 0.003, the rest estimate's own error
    /// on pile-to-bunk's booms (0.0028 / 0.0036 rad RMS over the working
    /// day's draws, `--example start_positioning_study`): a smaller move
    /// acts on that error.
    pub tolerance_rad: f64,
    /// Rest after a move before the start check runs again \[s\]: 3.0.
    /// A move leaves the booms' chambers relaxing toward their rest for
    /// seconds (the oil's stiffness at the low chamber's pressure against
    /// the seals' friction), which the pressure-residual rule reads as a
    /// crane unlike every healthy start: measured on pile-to-bunk's first
    /// 400 working-day draws, positioned, finished / stopped by
    /// `PressureResidual`: 0.5 s 166 / 223, 1 s 295 / 102, 1.5 s 380 / 20,
    /// 2 s 390 / 10, 2.5 s 396 / 4, 3 s 400 / 0 (and 400 / 0 with the
    /// booms' chambers put at rest by hand after 1 s: the relaxation is
    /// the whole cause). The rest average takes its second half, 1.5 s.
    pub settle_s: f64,
    /// Passes at most: 2. The second corrects a crane whose valve gain is
    /// off the nominal model's; within the firmware's 3.
    pub passes: u8,
}

impl Default for PositioningSettings {
    fn default() -> Self {
        PositioningSettings {
            speed_rad_s: 0.02,
            tip_threshold_m: 0.08,
            min_move_s: 1.0,
            tolerance_rad: 0.003,
            settle_s: 3.0,
            passes: 2,
        }
    }
}

/// A positioning as the bake chose it: the commands in SI (unit command,
/// per joint: toward larger q, toward smaller q) and its table fields.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PositioningDesign {
    /// The commands \[unit command\]; 0 for a joint not positioned.
    pub command: [[f64; 2]; 4],
    /// The table fields.
    #[serde(skip)]
    pub params: PositioningParams,
}

/// The positioning of `traj`'s start on a crane like `model` with the
/// kinematics `kinematics`, within the
/// table's start tolerance `start_tolerance` (a tolerance at least that
/// wide positions nothing).
pub fn design(
    model: &dyn ValveInverse,
    kinematics: &Crane,
    traj: &Trajectory,
    start_tolerance: &[JointPos; 4],
    settings: &PositioningSettings,
) -> PositioningDesign {
    let full = f64::from(ValveCommand::FULL_SCALE);
    let q0 = traj.q.first().copied().unwrap_or([0.0; 4]);
    let mut out = PositioningDesign {
        command: [[0.0; 2]; 4],
        params: PositioningParams {
            passes: settings.passes,
            settle_ticks: (settings.settle_s / traj.dt).round().clamp(2.0, 65535.0) as u16,
            min_move_ticks: (settings.min_move_s / traj.dt).round().clamp(2.0, 65535.0) as u16,
            tip_threshold: JointPos::from_f64(settings.tip_threshold_m)
                .raw()
                .clamp(1, i32::MAX) as u32,
            ..PositioningParams::default()
        },
    };
    let tolerance = JointPos::from_f64(settings.tolerance_rad);
    let per_rad = (1.0 / (settings.speed_rad_s * traj.dt))
        .round()
        .clamp(1.0, 65535.0) as u16;
    for j in (0..4).filter(|j| POSITIONED_JOINTS & (1 << j) != 0) {
        if tolerance.raw() >= start_tolerance[j].raw() {
            continue;
        }
        let up = model.command_for_velocity(j, q0[j], settings.speed_rad_s);
        let down = model.command_for_velocity(j, q0[j], -settings.speed_rad_s);
        // just above the overlap: the inverse's command for a creep
        let edge_speed = 1e-6 * settings.speed_rad_s;
        let edge = [
            model.command_for_velocity(j, q0[j], edge_speed),
            model.command_for_velocity(j, q0[j], -edge_speed),
        ];
        out.command[j] = [up, down];
        out.params.tolerance[j] = tolerance.raw().clamp(1, 65535) as u16;
        out.params.ticks_per_rad[j] = per_rad;
        let raw = |u: f64| (u * full).round().clamp(-full, full) as i16;
        out.params.command[j] = [up, down].map(raw);
        out.params.edge[j] = edge.map(raw);
        out.params.tip_per_rad[j] =
            tip_per_rad(kinematics, q0, j).map(|g| JointPos::from_f64(g).raw());
    }
    if out.params.tolerance.iter().all(|t| *t == 0) {
        out.params = PositioningParams::default();
    }
    out
}

/// The tip's displacement per rad of joint `j` at `q0` in the booms' plane
/// (outward from the slew axis, up) \[m per rad\]: the kinematics' position
/// Jacobian's column, projected.
fn tip_per_rad(kinematics: &Crane, q0: [f64; 4], j: usize) -> [f64; 2] {
    let d = kinematics.jacobian(&q0).column(j).into_owned();
    let tip = kinematics.forward(&q0);
    let reach = tip[0].hypot(tip[1]);
    let (c, s) = if reach > 0.0 {
        (tip[0] / reach, tip[1] / reach)
    } else {
        (1.0, 0.0)
    };
    [d[0] * c + d[1] * s, d[2]]
}
