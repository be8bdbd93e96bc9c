//! The three timelines every temporal row carries (see the crate docs).

use rerun::TimeColumn;

/// Converts the replay's stamps (seconds from the log's first message) to
/// the recording's timelines.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Clock {
    start_ns: i64,
    dt: f64,
}

/// The log's own clock, absolute.
pub(crate) const LOG_TIME: &str = "log_time";
/// Seconds from the log's first message, as a duration.
pub(crate) const MISSION_TIME: &str = "mission_time";
/// The replay step at the nominal period.
pub(crate) const STEP: &str = "step";

impl Clock {
    pub(crate) fn new(start_ns: u64, dt: f64) -> Self {
        Clock {
            start_ns: i64::try_from(start_ns).unwrap_or(i64::MAX),
            dt: if dt > 0.0 { dt } else { 0.1 },
        }
    }

    /// Nanoseconds from the log's first message.
    pub(crate) fn offset_ns(t_s: f64) -> i64 {
        (t_s * 1e9).round() as i64
    }

    /// The log time of `t_s`, ns since the epoch.
    pub(crate) fn log_ns(&self, t_s: f64) -> i64 {
        self.start_ns.saturating_add(Self::offset_ns(t_s))
    }

    /// The replay step of `t_s`.
    pub(crate) fn step(&self, t_s: f64) -> i64 {
        (t_s / self.dt).round() as i64
    }

    /// The time columns of rows at `t_s`.
    pub(crate) fn columns(&self, t_s: &[f64]) -> [TimeColumn; 3] {
        [
            TimeColumn::new_timestamp_nanos_since_epoch(
                LOG_TIME,
                t_s.iter().map(|&t| self.log_ns(t)),
            ),
            TimeColumn::new_duration_nanos(MISSION_TIME, t_s.iter().map(|&t| Self::offset_ns(t))),
            TimeColumn::new_sequence(STEP, t_s.iter().map(|&t| self.step(t))),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_time_is_the_start_plus_the_stamp_to_the_nanosecond() {
        let c = Clock::new(1_700_000_000_000_000_000, 0.1);
        assert_eq!(c.log_ns(18.6), 1_700_000_018_600_000_000);
        assert_eq!(c.step(18.6), 186);
        assert_eq!(c.step(0.04), 0);
    }
}
