//! The exit codes of every command.

/// Everything was read and used.
pub(crate) const OK: u8 = 0;
/// A failure: bad arguments, an unreadable file, a failed write.
pub(crate) const FAILURE: u8 = 1;
/// The analysis ran, but some input could not be used (see the report's
/// `messages.skipped`).
pub(crate) const INCOMPLETE: u8 = 2;
