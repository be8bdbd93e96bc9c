//! Every robot's clock on the log's time base.
//!
//! A header stamp is on the clock of the robot that made the message; a log
//! time on the recorder's. They agree to a transport latency on a fleet that
//! stamps in wall-clock time, but a Gazebo or Nav2 run stamps in simulation
//! time (`use_sim_time`): stamps of 928 s beside log times of 1.78e9 s. The
//! detectors need each robot's stamps as they are (their differences are the
//! robots' own periods, and robots on one clock must stay aligned to the
//! nanosecond for the timing rule), and the outputs need them on the log's
//! time base. So the offset `log time - stamp` is measured per robot over the
//! log's opening; robots whose offsets agree within [`SAME_CLOCK_NS`] share
//! one clock, and one offset (their median) maps all of them; a clock whose
//! offset is below [`MAPPED_ABOVE_NS`] is the log's own (a latency, not
//! another time base) and is left as it is.

use std::collections::BTreeMap;

use serde::Serialize;

/// Offsets closer than this are one clock, ns.
pub(crate) const SAME_CLOCK_NS: i64 = 1_000_000_000;
/// An offset below this is a latency: the stamps are on the log's clock, ns.
pub(crate) const MAPPED_ABOVE_NS: i64 = 10_000_000_000;
/// Offsets measured per robot before its clock is known.
const SAMPLES: usize = 50;
/// Messages after which the opening is measured, whatever is missing.
const MAX_MESSAGES: usize = 200_000;

/// How one robot's stamps are put on the log's time base.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClockOffset {
    /// Added to its stamps, ns (0: already on the log's clock).
    pub offset_ns: i64,
    /// The median of `log time - stamp` measured for this robot, ns.
    pub measured_ns: i64,
    /// `log` (its stamps are on the log's clock) or `mapped` (another time
    /// base, e.g. simulation time, moved onto the log's).
    pub clock: &'static str,
    /// Robots sharing its clock (and its offset), itself included.
    pub shared_with: usize,
}

/// The clock of every robot measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ClockMap {
    /// Per robot, its clock.
    pub robots: BTreeMap<String, ClockOffset>,
}

impl ClockMap {
    /// The offset to add to `robot`'s stamps, ns.
    pub fn offset_ns(&self, robot: &str) -> i64 {
        self.robots.get(robot).map_or(0, |c| c.offset_ns)
    }

    /// Whether any clock was moved.
    pub fn maps_any(&self) -> bool {
        self.robots.values().any(|c| c.offset_ns != 0)
    }
}

/// Measures the robots' clocks over a log's opening.
#[derive(Clone, Debug, Default)]
pub struct ClockProbe {
    offsets: BTreeMap<String, Vec<i64>>,
    seen: usize,
}

impl ClockProbe {
    /// A message stamped `stamp_ns` on `robot`'s clock, logged at
    /// `log_time_ns`. False when every robot seen has enough samples and
    /// `min_messages` were seen: the opening is measured.
    pub fn push(
        &mut self,
        robot: &str,
        stamp_ns: i64,
        log_time_ns: u64,
        min_messages: usize,
    ) -> bool {
        let v = self.offsets.entry(robot.to_string()).or_default();
        if v.len() < SAMPLES {
            v.push((log_time_ns as i64).saturating_sub(stamp_ns));
        }
        self.seen += 1;
        // A robot with a handful of messages must not make the opening the
        // whole log.
        if self.seen >= MAX_MESSAGES {
            return false;
        }
        self.seen < min_messages || self.offsets.values().any(|v| v.len() < SAMPLES)
    }

    /// The clocks.
    pub fn finish(self) -> ClockMap {
        let mut measured: Vec<(String, i64)> = self
            .offsets
            .into_iter()
            .map(|(r, mut v)| {
                v.sort_unstable();
                // When at least half the samples agree with the log's clock,
                // it is the robot's: a tie with stamps off it (at 0 from
                // half-way through a short opening) must not map the
                // robot's good stamps away.
                let on_log: Vec<i64> = v
                    .iter()
                    .copied()
                    .filter(|o| o.abs() <= MAPPED_ABOVE_NS)
                    .collect();
                if 2 * on_log.len() >= v.len() && !on_log.is_empty() {
                    (r, on_log[on_log.len() / 2])
                } else {
                    (r, v[v.len() / 2])
                }
            })
            .collect();
        measured.sort_by_key(|(_, o)| *o);
        // Robots whose offsets chain within SAME_CLOCK_NS share a clock.
        let mut robots = BTreeMap::new();
        let mut i = 0;
        while i < measured.len() {
            let mut j = i + 1;
            while j < measured.len() && measured[j].1 - measured[j - 1].1 <= SAME_CLOCK_NS {
                j += 1;
            }
            let group = &measured[i..j];
            let median = group[group.len() / 2].1;
            let mapped = median.abs() > MAPPED_ABOVE_NS;
            for (r, m) in group {
                robots.insert(
                    r.clone(),
                    ClockOffset {
                        offset_ns: if mapped { median } else { 0 },
                        measured_ns: *m,
                        clock: if mapped { "mapped" } else { "log" },
                        shared_with: group.len(),
                    },
                );
            }
            i = j;
        }
        ClockMap { robots }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WALL: u64 = 1_780_000_000_000_000_000;

    #[test]
    fn wall_clock_stamps_with_a_latency_are_left_as_they_are() {
        let mut p = ClockProbe::default();
        for k in 0..100 {
            let stamp = (WALL + k * 100_000_000) as i64;
            p.push("robot1", stamp, WALL + k * 100_000_000 + 3_000_000, 0);
        }
        let m = p.finish();
        assert_eq!(m.offset_ns("robot1"), 0);
        assert_eq!(m.robots["robot1"].measured_ns, 3_000_000);
        assert!(!m.maps_any());
    }

    #[test]
    fn robots_on_simulation_time_share_one_offset() {
        let mut p = ClockProbe::default();
        for k in 0..100u64 {
            let sim = 928_000_000_000 + k as i64 * 100_000_000;
            // Each robot's messages arrive with their own small latency.
            p.push(
                "tb1",
                sim,
                (sim as u64) + (WALL - 928_000_000_000) + 2_000_000,
                0,
            );
            p.push(
                "tb2",
                sim,
                (sim as u64) + (WALL - 928_000_000_000) + 7_000_000,
                0,
            );
        }
        let m = p.finish();
        assert_eq!(
            m.offset_ns("tb1"),
            m.offset_ns("tb2"),
            "one clock, one offset"
        );
        assert!(m.maps_any());
        assert_eq!(m.robots["tb1"].shared_with, 2);
        let mapped = 928_000_000_000 + m.offset_ns("tb1");
        assert!((mapped - WALL as i64).abs() < 10_000_000);
    }

    #[test]
    fn half_the_stamps_at_zero_leave_the_robot_on_the_logs_clock() {
        let mut p = ClockProbe::default();
        for k in 0..SAMPLES as u64 {
            let log = WALL + k * 100_000_000;
            let stamp = if k < SAMPLES as u64 / 2 {
                log - 2_000_000
            } else {
                0
            };
            p.push("robot1", stamp as i64, log, 0);
        }
        let m = p.finish();
        assert_eq!(m.robots["robot1"].clock, "log");
        assert_eq!(m.offset_ns("robot1"), 0);
        assert_eq!(m.robots["robot1"].measured_ns, 2_000_000);
    }

    #[test]
    fn the_probe_wants_more_until_every_robot_has_its_samples() {
        let mut p = ClockProbe::default();
        assert!(p.push("a", 0, 0, 0));
        for k in 0..SAMPLES {
            p.push("b", k as i64, k as u64, 0);
        }
        assert!(p.push("b", 0, 0, 0), "a has one sample only");
    }
}
