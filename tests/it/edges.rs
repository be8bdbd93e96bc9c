//! What the CLI does at the edges of its input and output: a reader that
//! closes the pipe early, a segment with nothing to calibrate, a log of one
//! robot.

use std::io::Read;
use std::process::Stdio;

use crate::common::{meshwatch, run_ok, scratch};

fn sample(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sample_logs")
        .join(name)
}

#[test]
fn a_closed_pipe_ends_the_printing_without_a_panic() {
    for args in [
        vec!["info", "--json"],
        vec!["analyze"],
        vec!["tune", "--grid", "detector.tau=2,3,4"],
    ] {
        let mut child = meshwatch()
            .args(&args)
            .arg(sample("paper_sim_n10.mcap"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("runs");
        // Read one byte, then close the pipe, as `| head -c1` does.
        let mut stdout = child.stdout.take().expect("piped");
        let mut first = [0u8; 1];
        let _ = stdout.read(&mut first);
        drop(stdout);
        let mut err = String::new();
        child
            .stderr
            .take()
            .expect("piped")
            .read_to_string(&mut err)
            .unwrap();
        let status = child.wait().unwrap();
        assert!(
            !err.contains("panicked") && status.code() != Some(101),
            "{args:?}: {status:?}\n{err}"
        );
        assert!(status.code().is_some(), "{args:?}: killed: {status:?}");
    }
}

#[test]
fn a_segment_with_nothing_to_calibrate_is_an_error_that_says_why() {
    // The first 3 ell = 300 samples of each pair settle, so 0-20 s of a
    // 10 Hz log has none.
    let out = meshwatch()
        .arg("calibrate")
        .arg(sample("paper_sim_n10.mcap"))
        .args(["--to", "20"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nothing to calibrate"), "{err}");
    assert!(err.contains("settle"), "{err}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("NaN"));
}

#[test]
fn one_robot_is_analysed_and_the_run_says_no_pair_was_judged() {
    let dir = scratch("edges_one_robot");
    let log = dir.join("one.mcap");
    run_ok(
        meshwatch()
            .args([
                "simulate",
                "nominal_n10",
                "--robots",
                "1",
                "--duration",
                "20",
            ])
            .args(["--seed", "1", "--quiet", "--out"])
            .arg(&log),
    );
    let report = dir.join("r.json");
    let rrd = dir.join("r.rrd");
    let out = meshwatch()
        .arg("analyze")
        .arg(&log)
        .arg("--report")
        .arg(&report)
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(4), "{text}");
    assert!(
        text.contains("no pair judged: robot1 is the only robot"),
        "{text}"
    );
    assert!(std::fs::metadata(&rrd).unwrap().len() > 0);
    let calibrate = meshwatch().arg("calibrate").arg(&log).output().unwrap();
    assert_eq!(calibrate.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&calibrate.stderr).contains("needs a teammate"));
}
