//! The exit codes of every command.

/// Everything was read and used.
pub(crate) const OK: u8 = 0;
/// A failure: bad arguments, an unreadable file, a failed write.
pub(crate) const FAILURE: u8 = 1;
/// The analysis ran, but some input could not be used (see the report's
/// `messages.skipped`).
pub(crate) const INCOMPLETE: u8 = 2;
/// The analysis ran, with doubts: the model did not fit some robot from
/// the start (see the report's `model_fit`), so what its observers decided
/// of it is not an accusation. It outranks `INCOMPLETE`.
pub(crate) const DOUBTS: u8 = 3;
/// The analysis ran, but no observer judged any teammate: one robot only,
/// or nothing a residual could be computed from (the summary says which).
/// The report and drawing are written. It outranks the others.
pub(crate) const NOTHING_JUDGED: u8 = 4;
/// `check`: some expectation does not hold (the failure code, as test
/// runners use it; an input error exits with it too, and says so).
pub(crate) const UNMET: u8 = FAILURE;
/// `diff`: the reports differ (the code `verify` gives a report that is
/// not reproduced).
pub(crate) const CHANGED: u8 = INCOMPLETE;
