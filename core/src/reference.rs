//! The telescope reference switch: what its edges say about the telescope's
//! extension, which the pressures cannot tell (FORMAT.md, "The telescope
//! reference switch").
//!
//! The switch is made while the extension is within the table's window w
//! of the start extension q4(0). The start requires it made, so a run
//! starts within ±w. Each time it changes state while running, the
//! telescope is at one of the window's ends, q4(0) ± w, and the side is
//! the nominal's (a healthy telescope is within w of its plan). The
//! difference to the nominal there is the telescope's offset from its
//! plan, which the estimate carries from then on: q̂4 = nominal + offset.
//! Before the first edge the telescope's estimate is its nominal position,
//! flagged not observed, as without a switch. "Nominal" is the plan's
//! extension plus the drift the table measured at the run's oil
//! temperature (FORMAT.md "Oil points").

use crate::estimator::Estimate;
use crate::{JointPos, JOINT_COUNT};

/// The telescope's joint index.
const TELESCOPE: usize = 3;

/// The table's window and start extension, the switch's state of the last
/// running tick and the offset its last edge measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct TelescopeReference {
    /// The table's half-window (Q16 m; 0: no switch).
    window: JointPos,
    /// The start extension q4(0) (Q16 m).
    initial: JointPos,
    /// The switch as the last tick read it.
    made: bool,
    /// The nominal extension of the last tick (Q16 m).
    last_nominal: JointPos,
    /// True − nominal extension at the last edge (Q16 m); `None` before
    /// the first.
    offset: Option<i32>,
}

impl TelescopeReference {
    /// At a start on a table of half-window `window` (0: no switch) and
    /// start extension `initial`: the switch made (the start check required
    /// it), the telescope at its start extension, no offset measured yet.
    pub(crate) fn started(window: JointPos, initial: JointPos) -> Self {
        Self {
            window,
            initial,
            made: true,
            last_nominal: initial,
            offset: None,
        }
    }

    /// One running tick: the switch reads `made` while the nominal
    /// extension is `nominal`. On an edge, the telescope crossed
    /// `initial ± window` between the last tick and this one, where the
    /// nominal was (on average) midway between the two ticks' nominals; the
    /// side is the one that midpoint is on. A table without a window
    /// measures nothing.
    pub(crate) fn update(&mut self, nominal: JointPos, made: bool) {
        if self.window.0 > 0 && made != self.made {
            // i32 operands in i64: the sums cannot wrap
            let midpoint = i64::from(self.last_nominal.0).wrapping_add(i64::from(nominal.0)) / 2;
            let (initial, window) = (i64::from(self.initial.0), i64::from(self.window.0));
            let edge = if midpoint >= initial {
                initial.wrapping_add(window)
            } else {
                initial.wrapping_sub(window)
            };
            self.offset = i32::try_from(edge.wrapping_sub(midpoint)).ok();
        }
        self.made = made;
        self.last_nominal = nominal;
    }

    /// The estimate with the telescope at its nominal position plus the
    /// measured offset, and observed, once an edge measured one; before
    /// that at its nominal position, not observed. `nominal` is the
    /// telescope's at the run's oil temperature (the controller's
    /// `expected_at_oil`).
    pub(crate) fn apply(
        &self,
        mut estimate: Estimate,
        nominal: &[JointPos; JOINT_COUNT],
    ) -> Estimate {
        if let (Some(q), Some(n)) = (estimate.joints.get_mut(TELESCOPE), nominal.get(TELESCOPE)) {
            match self.offset {
                Some(offset) => {
                    *q = JointPos(n.0.saturating_add(offset));
                    estimate.unobserved &= !(1 << TELESCOPE);
                }
                None if estimate.unobserved & (1 << TELESCOPE) != 0 => *q = *n,
                None => {}
            }
        }
        estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: JointPos = JointPos(1966); // 0.03 m
    const Q0: JointPos = JointPos(65536); // 1 m

    fn estimate() -> Estimate {
        Estimate {
            joints: [JointPos(0); JOINT_COUNT],
            out_of_domain: 0,
            unobserved: 1 << TELESCOPE,
        }
    }

    #[test]
    fn an_edge_outward_measures_the_offset_at_the_window_end() {
        // the telescope 0.01 m ahead of its plan: it leaves the window at
        // q0 + w while the nominal is at q0 + w - 0.01
        let lead = 655;
        let mut r = TelescopeReference::started(W, Q0);
        r.update(JointPos(Q0.0 + W.0 - lead - 10), true);
        r.update(JointPos(Q0.0 + W.0 - lead + 10), false);
        let e = r.apply(
            estimate(),
            &[JointPos(0), JointPos(0), JointPos(0), JointPos(70_000)],
        );
        assert_eq!(e.joints[TELESCOPE], JointPos(70_000 + lead));
        assert_eq!(e.unobserved, 0);
    }

    #[test]
    fn an_edge_inward_below_the_start_takes_the_lower_end() {
        // retracting: the switch opens below q0 - w with the telescope
        // 0.005 m behind (above) its plan, then made again on the way back
        let lag = 328;
        let mut r = TelescopeReference::started(W, Q0);
        r.update(JointPos(Q0.0 - W.0 - lag), false);
        let nominal = [JointPos(0); JOINT_COUNT];
        let e = r.apply(estimate(), &nominal);
        // midpoint of q0 and q0 - w - lag
        let midpoint = (2 * Q0.0 - W.0 - lag) / 2;
        assert_eq!(e.joints[TELESCOPE], JointPos(Q0.0 - W.0 - midpoint));
        r.update(JointPos(Q0.0 - W.0 - lag), false);
        r.update(JointPos(Q0.0 - W.0 - lag + 2), true);
        let e = r.apply(estimate(), &nominal);
        assert_eq!(e.joints[TELESCOPE], JointPos(lag - 1));
    }

    /// Without an edge (none yet, or no window) an unobserved telescope's
    /// estimate is the nominal it is given (the oil's), still not
    /// observed, and an observed one (a table whose estimator observes the
    /// telescope) keeps the estimator's.
    #[test]
    fn without_an_edge_the_telescope_is_its_nominal_or_the_estimators() {
        let at_nominal = Estimate {
            joints: [JointPos(0), JointPos(0), JointPos(0), JointPos(5)],
            ..estimate()
        };
        let observed = Estimate {
            unobserved: 0,
            ..estimate()
        };
        let mut r = TelescopeReference::started(W, Q0);
        r.update(JointPos(Q0.0 + 100), true);
        assert_eq!(r.apply(estimate(), &[JointPos(5); JOINT_COUNT]), at_nominal);
        assert_eq!(r.apply(observed, &[JointPos(5); JOINT_COUNT]), observed);
        let mut r = TelescopeReference::started(JointPos(0), Q0);
        r.update(JointPos(Q0.0 + 5000), false);
        assert_eq!(r.apply(estimate(), &[JointPos(5); JOINT_COUNT]), at_nominal);
        assert_eq!(r.apply(observed, &[JointPos(5); JOINT_COUNT]), observed);
    }

    #[test]
    fn extreme_positions_do_not_overflow() {
        let mut r = TelescopeReference::started(JointPos(i32::MAX), JointPos(i32::MAX));
        r.last_nominal = JointPos(i32::MIN);
        r.update(JointPos(i32::MAX), false);
        // midpoint 0 (i64), below the start: the edge at MAX - MAX = 0
        let e = r.apply(estimate(), &[JointPos(i32::MAX); JOINT_COUNT]);
        assert_eq!(e.joints[TELESCOPE], JointPos(i32::MAX));
        let mut r = TelescopeReference::started(JointPos(i32::MAX), JointPos(i32::MAX));
        r.last_nominal = JointPos(i32::MIN);
        r.update(JointPos(i32::MIN), false);
        // midpoint MIN, the edge at 0: an offset of 2^31, beyond i32, is
        // not believed (the telescope stays at its nominal, not observed)
        assert_eq!(r.apply(estimate(), &[JointPos(0); JOINT_COUNT]), estimate());
    }
}
