//! One module per subcommand: its arguments and its wiring of the crates.

pub(crate) mod analyze;
pub(crate) mod calibrate;
pub(crate) mod check;
pub(crate) mod diff;
pub(crate) mod info;
pub(crate) mod simulate;
pub(crate) mod tune;
pub(crate) mod verify;
pub(crate) mod view;
