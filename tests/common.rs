//! Helpers shared by the end-to-end tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `meshwatch` binary under test.
pub(crate) fn meshwatch() -> Command {
    Command::new(env!("CARGO_BIN_EXE_meshwatch"))
}

/// A fresh scratch directory for one test.
pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("the target dir is writable");
    dir
}

/// Runs a command and insists that it succeeded.
pub(crate) fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("the command starts");
    assert!(
        out.status.success(),
        "{:?} failed with {}\nstdout:\n{}\nstderr:\n{}",
        cmd,
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The Python of the virtual environment `scripts/pyenv.sh` makes, or None
/// when `MESHWATCH_SKIP_PYTHON=1` asks to skip the cross-checks. A missing
/// environment is a failure, not a skip: CI makes it first.
pub(crate) fn venv_python() -> Option<PathBuf> {
    if std::env::var("MESHWATCH_SKIP_PYTHON").as_deref() == Ok("1") {
        return None;
    }
    let python = std::env::var_os("MESHWATCH_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    assert!(
        python.exists(),
        "{} does not exist: run scripts/pyenv.sh first (or set MESHWATCH_SKIP_PYTHON=1)",
        python.display()
    );
    Some(python)
}
