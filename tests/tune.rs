//! `meshwatch tune` and `meshwatch calibrate` on the sample logs.

mod common;

use common::{meshwatch, run_ok, scratch};
use serde_json::Value;

#[test]
fn a_3_by_3_sweep_over_the_three_sample_logs_writes_one_row_per_setting() {
    let dir = scratch("tune_sweep");
    let csv = dir.join("sweep.csv");
    let samples = concat!(env!("CARGO_MANIFEST_DIR"), "/sample_logs");
    run_ok(
        meshwatch()
            .arg("tune")
            .args(
                [
                    "paper_sim_n10.mcap",
                    "turtlebot_exp_n5.mcap",
                    "nominal_n10.mcap",
                ]
                .map(|f| format!("{samples}/{f}")),
            )
            .args([
                "--grid",
                "detector.tau=2,3,4",
                "--grid",
                "detector.ell=50..150:50",
                "--quiet",
                "--out",
            ])
            .arg(&csv),
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for column in [
        "detector.ell",
        "detector.tau",
        "detected",
        "missed",
        "false_isolations",
        "false_isolations_per_pair_hour",
        "median_detection_delay_s",
        "worst_detection_delay_s",
        "time_outside_bounds",
        "signature_delay_s",
        "object_error_m",
        "pareto",
    ] {
        assert!(header.contains(&column), "no column {column} in {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 9, "{text}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut settings: Vec<(String, String)> = rows
        .iter()
        .map(|r| {
            (
                r[col("detector.tau")].to_string(),
                r[col("detector.ell")].to_string(),
            )
        })
        .collect();
    settings.sort();
    settings.dedup();
    assert_eq!(settings.len(), 9, "every setting once");
    for r in &rows {
        assert_eq!(r[col("logs")], "3");
        assert_eq!(
            r[col("attacked")],
            "3",
            "robot4 and robot8, and robot4 of the experiment"
        );
        assert!(r[col("pareto")] == "true" || r[col("pareto")] == "false");
    }
    assert!(rows.iter().any(|r| r[col("pareto")] == "true"));
}

#[test]
fn calibrate_on_nominal_n10_agrees_with_the_markov_chain() {
    let dir = scratch("calibrate");
    let log = dir.join("nominal_600.mcap");
    run_ok(
        meshwatch()
            .args([
                "simulate",
                "nominal_n10",
                "--seed",
                "1",
                "--duration",
                "600",
                "--quiet",
                "--out",
            ])
            .arg(&log),
    );
    let out = dir.join("calibration.json");
    let printed = run_ok(
        meshwatch()
            .arg("calibrate")
            .arg(&log)
            .args(["--from", "30"])
            .arg("--out")
            .arg(&out),
    );
    let c: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    for key in ["pooled", "pooled+", "pooled-"] {
        let r = &c["alarm_rates"][key];
        let (rate, expected) = (r["rate"].as_f64().unwrap(), r["expected"].as_f64().unwrap());
        assert!(
            (rate / expected - 1.0).abs() < 0.05,
            "{key}: alarm rate {rate} vs chain {expected}"
        );
        let (theta, chain) = (
            r["theta"].as_f64().unwrap(),
            r["expected_theta"].as_f64().unwrap(),
        );
        assert!(
            (theta / chain - 1.0).abs() < 0.10,
            "{key}: theta {theta} vs chain {chain}"
        );
    }
    let text = String::from_utf8_lossy(&printed.stdout);
    assert!(text.contains("[detector]\ntheta = "), "{text}");
}
