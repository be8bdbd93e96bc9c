//! The helpers every integration test shares, in both test binaries
//! (`tests/it`, the binary's, and `ingest/tests/it`, which includes this file
//! by path): scratch space, the `meshwatch` binary, and the Python peers the
//! boundary tests check against.

#![allow(dead_code)] // each binary uses part of it

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository's root (where `Cargo.lock` is), whichever package's tests
/// run.
pub(crate) fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .find(|dir| dir.join("Cargo.lock").is_file())
        .expect("the package sits in the repository")
        .to_path_buf()
}

/// Where this package's tests write: its own directory under the target's.
fn scratch_root() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(env!("CARGO_PKG_NAME"))
}

/// A fresh, empty scratch directory for one test.
pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = scratch_root().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("the target dir is writable");
    dir
}

/// A fresh scratch path for one test, with nothing there yet (for a test
/// that creates a file or a bag directory itself).
pub(crate) fn scratch_path(name: &str) -> PathBuf {
    let root = scratch_root();
    std::fs::create_dir_all(&root).expect("the target dir is writable");
    let path = root.join(name);
    if path.is_dir() {
        std::fs::remove_dir_all(&path).expect("scratch is ours to clear");
    } else if path.exists() {
        std::fs::remove_file(&path).expect("scratch is ours to clear");
    }
    path
}

/// The file's SHA-256 as coreutils' `sha256sum` computes it: a hasher that
/// shares nothing with the product's.
pub(crate) fn sha256sum(path: &Path) -> String {
    let out = std::process::Command::new("sha256sum")
        .arg(path)
        .output()
        .expect("sha256sum runs");
    assert!(out.status.success());
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .next()
        .expect("a hash")
        .to_string()
}

/// The `meshwatch` binary under test (the root package's tests only).
pub(crate) fn meshwatch() -> Command {
    // Cargo sets it for the root package's tests only; ingest's never call this.
    let Some(binary) = option_env!("CARGO_BIN_EXE_meshwatch") else {
        panic!("only the meshwatch package's tests run the binary");
    };
    Command::new(binary)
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

/// The Python of the virtual environment `scripts/pyenv.sh` makes
/// (`MESHWATCH_PYTHON` to use another), or `None` when
/// `MESHWATCH_SKIP_PYTHON=1` asks to skip the cross-checks. A missing
/// environment is a failure, not a skip: CI makes it first.
pub(crate) fn python() -> Option<PathBuf> {
    if std::env::var("MESHWATCH_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("MESHWATCH_SKIP_PYTHON=1: skipping the Python peer check");
        return None;
    }
    let python = match std::env::var_os("MESHWATCH_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => repo_root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python peer at {}: run scripts/pyenv.sh (or set MESHWATCH_PYTHON, \
         or MESHWATCH_SKIP_PYTHON=1 to skip this check)",
        python.display()
    );
    Some(python)
}

/// Runs `python script args...` (the script's path from the repository's
/// root), panicking with its stderr when it fails, and parses its stdout as
/// JSON, floats exactly ([`parse_json_exact`]).
pub(crate) fn run_python_json(
    python: &Path,
    script: &str,
    args: &[&std::ffi::OsStr],
) -> serde_json::Value {
    let script = repo_root().join(script);
    let out = Command::new(python)
        .arg(&script)
        .args(args)
        .output()
        .expect("run the Python peer");
    assert!(
        out.status.success(),
        "{} failed ({}):\n{}",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    parse_json_exact(&String::from_utf8_lossy(&out.stdout))
}

/// Parses JSON with every float read exactly (`str::parse::<f64>`, which
/// rounds correctly), where `serde_json` without its `float_roundtrip`
/// feature may be an ulp off. The peers print the shortest text that
/// round-trips; a test that compares it with the values meshwatch decoded
/// needs the same `f64` back. (Enabling `float_roundtrip` for the tests
/// alone would build `serde_json`, and the Rerun crates above it, a second
/// time: docs/decisions.md.)
pub(crate) fn parse_json_exact(text: &str) -> serde_json::Value {
    const FLOAT: &str = "~exact-f64~";
    let mut marked = String::with_capacity(text.len() + text.len() / 4);
    let mut chars = text.char_indices().peekable();
    let mut in_string = false;
    while let Some((i, c)) = chars.next() {
        if in_string {
            marked.push(c);
            match c {
                '\\' => {
                    if let Some((_, e)) = chars.next() {
                        marked.push(e);
                    }
                }
                '"' => in_string = false,
                _ => {}
            }
            continue;
        }
        if c == '"' {
            in_string = true;
            marked.push(c);
            continue;
        }
        if c == '-' || c.is_ascii_digit() {
            let mut end = i + c.len_utf8();
            while let Some(&(j, d)) = chars.peek() {
                if d.is_ascii_digit() || matches!(d, '.' | 'e' | 'E' | '+' | '-') {
                    end = j + d.len_utf8();
                    chars.next();
                } else {
                    break;
                }
            }
            let number = &text[i..end];
            if number.contains(['.', 'e', 'E']) {
                marked.push('"');
                marked.push_str(FLOAT);
                marked.push_str(number);
                marked.push('"');
            } else {
                marked.push_str(number);
            }
            continue;
        }
        marked.push(c);
    }
    fn restore(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::String(s) => {
                if let Some(number) = s.strip_prefix(FLOAT) {
                    let x: f64 = number.parse().expect("a JSON number parses as f64");
                    *v = serde_json::Number::from_f64(x)
                        .map_or(serde_json::Value::Null, serde_json::Value::Number);
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(restore),
            serde_json::Value::Object(o) => o.values_mut().for_each(restore),
            _ => {}
        }
    }
    let mut value = serde_json::from_str(&marked).expect("the peer prints JSON");
    restore(&mut value);
    value
}
