//! Standard output that a closed pipe does not turn into a panic: `print!`
//! panics when the reader went away (`meshwatch info LOG | head -1`). Here
//! a closed pipe ends the printing quietly and the command keeps its exit
//! code; any other failure to write (a full disk) is an error that says so.

use std::io::Write;

use anyhow::{Context, Result};

/// Writes `text` to standard output.
pub(crate) fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.context("writing to standard output"),
    }
}

/// `print!` through [`print`]: evaluates to its `Result`.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::out::print(&format!($($arg)*))
    };
}

/// `println!` through [`print`]: evaluates to its `Result`.
macro_rules! sayln {
    ($($arg:tt)*) => {
        $crate::out::print(&format!("{}\n", format_args!($($arg)*)))
    };
}

pub(crate) use {say, sayln};
