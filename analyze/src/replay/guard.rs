//! Header stamps that leave their robot's clock: a stamp at 0 in a log of
//! wall-clock stamps, one at the largest `int32` second, one that goes back
//! by minutes. Such a message is set aside and counted, never replayed: a
//! single one would otherwise stretch the log's time axis over years.
//!
//! A robot's clock may run slower than the log's (a simulation below real
//! time), and not backwards by much: each stamp, on the log's time base
//! ([`crate::ClockMap`]), must lie within [`SLACK_NS`] of the window its
//! previous accepted stamp and the log times between them allow. The first
//! stamp is compared with its own log time, which the clock map has put it
//! near. The bound is per step: a clock that runs steadily faster than the
//! log's by less than the slack a step (a simulation faster than real time
//! recorded on the wall clock) is followed, and its times run past the
//! log's end; telling that from latency needs the clock's rate, which the
//! clock map does not measure (a known limitation).

use std::collections::BTreeMap;

use crate::observer::RobotId;
use crate::replay::RobotTable;
use crate::unused::Unused;

/// How far a stamp may lie outside what the log times allow, ns.
pub(crate) const SLACK_NS: i64 = 10_000_000_000;

/// Stamps set aside for one robot's clock.
#[derive(Clone, Copy, Debug)]
struct OffClock {
    count: u64,
    first_log_time_ns: u64,
    first_stamp_ns: i64,
}

/// Each robot's clock as its accepted stamps have shown it.
#[derive(Clone, Debug, Default)]
pub(crate) struct ClockGuard {
    /// Per robot: its last accepted stamp on the log's time base and that
    /// message's log time, ns.
    last: Vec<Option<(i64, i64)>>,
    off: BTreeMap<RobotId, OffClock>,
}

impl ClockGuard {
    /// Whether a message of `robot`'s clock stamped `mapped_ns` (on the
    /// log's time base) and logged at `log_time_ns` keeps to that clock;
    /// if not, it is tallied. `stamp_ns` is the stamp as the message has it.
    pub(crate) fn accept(
        &mut self,
        robot: RobotId,
        mapped_ns: i64,
        stamp_ns: i64,
        log_time_ns: u64,
    ) -> bool {
        let log = i64::try_from(log_time_ns).unwrap_or(i64::MAX);
        if self.last.len() <= robot as usize {
            self.last.resize(robot as usize + 1, None);
        }
        let (stamp0, log0) = self.last[robot as usize].unwrap_or((log, log));
        let elapsed = log.saturating_sub(log0);
        let low = stamp0
            .saturating_sub(SLACK_NS)
            .saturating_add(elapsed.min(0));
        let high = stamp0
            .saturating_add(SLACK_NS)
            .saturating_add(elapsed.max(0));
        if (low..=high).contains(&mapped_ns) {
            self.last[robot as usize] = Some((mapped_ns, log));
            return true;
        }
        let off = self.off.entry(robot).or_insert(OffClock {
            count: 0,
            first_log_time_ns: log_time_ns,
            first_stamp_ns: stamp_ns,
        });
        off.count += 1;
        false
    }

    /// The tallies, as the report's skip reasons.
    pub(crate) fn unused(&self, robots: &RobotTable) -> Vec<(Unused, u64)> {
        self.off
            .iter()
            .map(|(&r, o)| {
                (
                    Unused::StampOffClock {
                        robot: robots.name(r).into(),
                        first_log_time_ns: o.first_log_time_ns,
                        first_stamp_ns: o.first_stamp_ns,
                    },
                    o.count,
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i64 = 1_000_000_000;
    const WALL: u64 = 1_780_000_000_000_000_000;

    fn feed(guard: &mut ClockGuard, stamps_and_logs: &[(i64, u64)]) -> Vec<bool> {
        stamps_and_logs
            .iter()
            .map(|&(s, l)| guard.accept(0, s, s, l))
            .collect()
    }

    #[test]
    fn a_stamp_that_jumps_away_is_set_aside_and_the_clock_goes_on() {
        let w = WALL as i64;
        let mut g = ClockGuard::default();
        let kept = feed(
            &mut g,
            &[
                (w, WALL),
                (w + S / 10, WALL + 100_000_000),
                (i64::from(i32::MAX) * S, WALL + 200_000_000),
                (0, WALL + 300_000_000),
                (w + 4 * S / 10, WALL + 400_000_000),
            ],
        );
        assert_eq!(kept, [true, true, false, false, true]);
        let mut robots = RobotTable::default();
        robots.id("robot1");
        let unused = g.unused(&robots);
        assert_eq!(unused.len(), 1);
        assert_eq!(unused[0].1, 2);
        assert!(
            unused[0].0.to_string().contains("robot1"),
            "{}",
            unused[0].0
        );
    }

    #[test]
    fn a_clock_slower_than_the_log_and_log_times_out_of_order_are_kept() {
        // Simulation time at half the wall clock's rate, over ten minutes:
        // 300 s behind at the end, never more than the slack from the
        // window the log times allow.
        let w = WALL as i64;
        let mut g = ClockGuard::default();
        let slow: Vec<(i64, u64)> = (0..6000)
            .map(|k| (w + k * S / 20, WALL + k as u64 * 100_000_000))
            .collect();
        assert!(feed(&mut g, &slow).iter().all(|&k| k));
        // Records written out of order: log times and stamps go back together.
        let mut g = ClockGuard::default();
        let shuffled = [
            (w + 3 * S, WALL + 3_000_000_000),
            (w + S, WALL + 1_000_000_000),
            (w + 2 * S, WALL + 2_000_000_000),
        ];
        assert!(feed(&mut g, &shuffled).iter().all(|&k| k));
    }
}
