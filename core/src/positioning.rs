//! Positioning the booms onto the table's start before it plays
//! (FORMAT.md "Positioning"): a start the start check accepts whose booms
//! the rest estimate reads so far from the table's initial configuration
//! that they put the tip more than the table's threshold off (the tip's
//! displacement in the booms' plane, linearized at the start pose) is
//! first moved onto it. Only such starts: a positioned start is as far
//! from its plan as the rest estimate's own error, so positioning every
//! start would leave nothing for the estimate to find along the motion.
//!
//! One pass moves each positioned joint j by its deviation d_j = q̂_j −
//! q_j(0) back toward the start along a minimum-jerk velocity pulse,
//!
//! v(t) = v_peak · 16·x²·(1 − x)², x = t / T, ∫v dt = (8/15)·v_peak·T,
//!
//! whose spectrum falls off fast enough above 2/T that the booms' mode
//! (4.5–5 Hz) is not left ringing when the valve closes (a constant-speed
//! move is: the chambers then swing by ±0.5 MPa at rest for seconds, and
//! the rest estimate with them). T is the table's shortest move or, for a
//! deviation that would need more than the table's positioning speed v_ref
//! in it, the time at v_ref; so v_peak = (15/8)·|d|/T ≤ v_ref. The command
//! at fraction s = v/v_ref of the positioning speed is the edge of the
//! spool's overlap plus s times the way from there to the table's command
//! at v_ref (the valve is linear above the overlap), one pair per
//! direction. Every valve is neutral for the table's settle ticks after
//! the move, the rest average restarting halfway through them, and the
//! start check runs again on that average; another pass follows while the
//! tip is still beyond the threshold, up to the table's passes; then the
//! table plays from the next tick (or the start check's fault aborts). A
//! positioning table plays from the tick after the start check that found
//! no move to make, the start press's included: the check and the first
//! running tick together would not fit the firmware's tick budget. A joint within its
//! tolerance is not moved.
//!
//! Only the booms are positioned: the slew and the telescope are not
//! observed at rest (their reference switches place them). Integer
//! arithmetic only.

use crate::fixed::ValveCommand;
use crate::JOINT_COUNT;

/// The positioning's table fields (FORMAT.md, header offsets 328–419).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PositioningParams {
    /// Passes (move, settle, check) at most before the start; 0: the table
    /// does not position (every other field is 0).
    pub passes: u8,
    /// Ticks at rest after a pass's move before the start check runs again
    /// (≥ 2; the rest average takes the second half).
    pub settle_ticks: u16,
    /// The shortest move T_min \[ticks\] (≥ 2).
    pub min_move_ticks: u16,
    /// Per joint: the largest |q̂ − q(0)| left without a move \[Q16 raw\];
    /// 0 for a joint not positioned.
    pub tolerance: [u16; JOINT_COUNT],
    /// Per joint: 1 / (v_ref × period) \[ticks per rad\]; 0 for a joint not
    /// positioned.
    pub ticks_per_rad: [u16; JOINT_COUNT],
    /// Per joint: the valve command that moves it toward larger q, then
    /// toward smaller q, at v_ref \[raw valve counts\].
    pub command: [[i16; 2]; JOINT_COUNT],
    /// Per joint: the command at the edge of the spool's overlap in each
    /// direction (the same signs as `command`, no larger) \[raw valve
    /// counts\].
    pub edge: [[i16; 2]; JOINT_COUNT],
    /// The booms' part of the start's tip offset beyond which a start is
    /// positioned \[Q16 m\] (≥ 1 in a positioning table).
    pub tip_threshold: u32,
    /// Per joint: the tip's displacement in the booms' plane (outward,
    /// up) per rad of the joint at the start pose \[Q16 m per rad\]; 0 for a
    /// joint not positioned.
    pub tip_per_rad: [[i32; 2]; JOINT_COUNT],
}

impl PositioningParams {
    /// Whether joint `j` is positioned.
    pub fn positions(&self, j: usize) -> bool {
        self.passes > 0
            && self.tolerance.get(j).is_some_and(|t| *t > 0)
            && self.ticks_per_rad.get(j).is_some_and(|t| *t > 0)
    }

    /// Whether a start whose booms deviate from the initial configuration
    /// by `deviation` (estimate − initial, Q16 raw, per joint) needs a
    /// move: the tip displacement the positioned joints' deviations give
    /// beyond the threshold.
    #[inline(never)]
    pub fn needs_move(&self, deviation: &[i32; JOINT_COUNT]) -> bool {
        if self.passes == 0 {
            return false;
        }
        // Σ per_rad·d: each product within 2^62 (|d| < 2^31, |per_rad| <
        // 2^31), four of them within i64 after the shift
        let mut tip = [0i64; 2];
        for (j, (d, per_rad)) in deviation.iter().zip(self.tip_per_rad).enumerate() {
            if !self.positions(j) {
                continue;
            }
            for (t, g) in tip.iter_mut().zip(per_rad) {
                *t = t.saturating_add(i64::from(*d).saturating_mul(i64::from(g)) >> 16);
            }
        }
        // |tip| in Q16 m, squared in Q32 (held within 2^31 m: far beyond
        // any crane)
        let [r, z] = tip.map(|t| t.clamp(-(1 << 31), 1 << 31));
        let squared = r.saturating_mul(r).saturating_add(z.saturating_mul(z));
        let threshold = i64::from(self.tip_threshold);
        squared > threshold.saturating_mul(threshold)
    }

    /// One pass's move for the deviation `deviation` (Q16 raw, per joint),
    /// each joint's move at most `max_ticks` long.
    #[inline(never)]
    pub fn pass(&self, deviation: &[i32; JOINT_COUNT], max_ticks: u16) -> Pass {
        let mut out = Pass::default();
        for (j, (((ticks, scale), (edge, full)), d)) in out
            .ticks
            .iter_mut()
            .zip(out.scale_q16.iter_mut())
            .zip(out.edge.iter_mut().zip(out.full.iter_mut()))
            .zip(deviation)
            .enumerate()
        {
            let (Some(per_rad), Some(commands), Some(edges)) = (
                self.ticks_per_rad.get(j),
                self.command.get(j),
                self.edge.get(j),
            ) else {
                continue;
            };
            let within = self
                .tolerance
                .get(j)
                .is_none_or(|t| d.unsigned_abs() <= u32::from(*t));
            if !self.positions(j) || within {
                continue;
            }
            // the move at v_ref would take |d|·per_rad/2^16 ticks of a
            // constant speed; the pulse's mean speed is 8/15 of its peak:
            // (15/8)·|d|·per_rad ticks·2^16 (|d| < 2^31, per_rad < 2^16:
            // within u64)
            let at_ref = u64::from(d.unsigned_abs())
                .saturating_mul(u64::from(*per_rad))
                .saturating_mul(15)
                / 8;
            let n = u64::from(self.min_move_ticks)
                .max(at_ref.saturating_add(0xFFFF) >> 16)
                .min(u64::from(max_ticks))
                .max(1);
            *ticks = u16::try_from(n).unwrap_or(u16::MAX);
            // s = v_peak / v_ref = at_ref / (n·2^16), at most 1 (a move cut
            // short by max_ticks goes at v_ref)
            *scale =
                u32::try_from(at_ref.checked_div(n).unwrap_or(0).min(1 << 16)).unwrap_or(1 << 16);
            // above the start (d > 0) the joint moves toward smaller q
            let k = usize::from(*d > 0);
            *edge = edges.get(k).copied().unwrap_or(0);
            *full = commands.get(k).copied().unwrap_or(0);
        }
        out
    }
}

/// One pass's move per joint: its length, its peak speed as a fraction of
/// v_ref, and the commands at the overlap's edge and at v_ref.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Pass {
    /// Ticks joint j's valve is open (0: not moved).
    pub ticks: [u16; JOINT_COUNT],
    /// v_peak / v_ref, Q16 (≤ 2¹⁶).
    pub scale_q16: [u32; JOINT_COUNT],
    /// The command at the overlap's edge in the move's direction \[raw\].
    pub edge: [i16; JOINT_COUNT],
    /// The command at v_ref in the move's direction \[raw\].
    pub full: [i16; JOINT_COUNT],
}

impl Pass {
    /// The longest move of the pass \[ticks\].
    pub fn move_ticks(&self) -> u16 {
        self.ticks.iter().copied().max().unwrap_or(0)
    }

    /// The valve commands of the pass's tick `k` (0-based): the pulse's
    /// 16·x²·(1 − x)² at the tick's middle, x = (k + ½)/n.
    pub fn valves(&self, k: u16) -> [ValveCommand; JOINT_COUNT] {
        let mut out = [ValveCommand::NEUTRAL; JOINT_COUNT];
        for (j, slot) in out.iter_mut().enumerate() {
            let (Some(&n), Some(&s), Some(&edge), Some(&full)) = (
                self.ticks.get(j),
                self.scale_q16.get(j),
                self.edge.get(j),
                self.full.get(j),
            ) else {
                continue;
            };
            if k >= n {
                continue;
            }
            // x and 1 − x in Q16 (n ≥ 1, k < n: x < 1)
            let x = (u64::from(k).saturating_mul(2).saturating_add(1) << 15)
                .checked_div(u64::from(n))
                .unwrap_or(0);
            let rest = (1u64 << 16).saturating_sub(x);
            // 16·x²·(1 − x)² ≤ 1, Q16: (x·rest)² / 2^48 · 16
            let xr = x.saturating_mul(rest); // ≤ 2^30
            let pulse = xr.saturating_mul(xr) >> 44; // Q16
            let fraction = pulse.saturating_mul(u64::from(s)) >> 16; // Q16, ≤ 2^16
                                                                     // both commands within ±32767: the difference within ±65534
            let span = i64::from(full).saturating_sub(i64::from(edge));
            let fraction = i64::try_from(fraction).unwrap_or(0);
            let raw = i64::from(edge).saturating_add(span.saturating_mul(fraction) >> 16);
            *slot = ValveCommand::from_raw(i16::try_from(raw).unwrap_or(0));
        }
        out
    }
}

/// Where a positioning stands: the passes made (the current one
/// included), its move, the tick within it (0 on the tick the pass
/// begins), the table's settle, and whether the start check has passed
/// and the table plays from the next tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Progress {
    pub pass: u8,
    pub moves: Pass,
    pub tick: u16,
    /// The table's settle ticks.
    pub settle_ticks: u16,
    pub starting: bool,
}

impl Progress {
    /// The valve commands of the current tick.
    #[inline(never)]
    pub fn valves(&self) -> [ValveCommand; JOINT_COUNT] {
        self.moves.valves(self.tick)
    }

    /// Whether the ΔP filter sees the crane moving: during the move and the
    /// first half of the settle after it (the rest average takes the
    /// second half).
    pub fn moving(&self) -> bool {
        !self.starting
            && self.tick
                < self
                    .moves
                    .move_ticks()
                    .saturating_add(self.settle_ticks / 2)
    }

    /// Whether the pass's move and settle are over.
    pub fn settled(&self) -> bool {
        self.tick >= self.moves.move_ticks().saturating_add(self.settle_ticks)
    }
}
