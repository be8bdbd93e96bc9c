//! `meshwatch tune` and `meshwatch calibrate` on the sample logs.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use crate::common::{meshwatch, python, run_ok, scratch};

fn sample_logs() -> Vec<PathBuf> {
    let samples = Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs");
    [
        "paper_sim_n10.mcap",
        "turtlebot_exp_n5.mcap",
        "nominal_n10.mcap",
    ]
    .iter()
    .map(|f| samples.join(f))
    .collect()
}

/// Width and height from a PNG's header (signature, then IHDR).
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 24 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &bytes[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    (be(16), be(20))
}

#[test]
fn a_sweep_draws_its_trade_off_and_alarm_rates_into_an_rrd_and_pngs() {
    let dir = scratch("tune_plots");
    let (csv, rrd, png) = (
        dir.join("sweep.csv"),
        dir.join("sweep.rrd"),
        dir.join("plots"),
    );
    let out = run_ok(
        meshwatch()
            .arg("tune")
            .args(sample_logs())
            .args([
                "--grid",
                "detector.false_isolations_per_hour=0.01,30,300",
                "--grid",
                "detector.ell=60,100",
                "--quiet",
                "--out",
            ])
            .arg(&csv)
            .arg("--rrd")
            .arg(&rrd)
            .arg("--png")
            .arg(&png),
    );
    assert!(out.stdout.is_empty(), "--quiet prints nothing");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .chain(std::fs::read_dir(&png).unwrap())
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");

    // The table the plots must agree with.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    let front = rows.iter().filter(|r| r[col("pareto")] == "true").count();
    assert!(
        front >= 2,
        "the budget trades delay for false isolations:\n{text}"
    );

    // The PNGs: their sizes, whatever Python there is.
    assert_eq!(
        png_size(&png.join("tradeoff.png")),
        meshwatch_viz::TRADEOFF_SIZE
    );
    assert_eq!(
        png_size(&png.join("alarm_rates.png")),
        meshwatch_viz::alarm_rates_size(6),
        "one panel per setting (6 <= MAX_PANELS)"
    );

    let Some(python) = python() else { return };
    let checker = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_tune_rrd.py");
    let out = run_ok(
        Command::new(&python)
            .arg(checker)
            .arg(&rrd)
            .arg("--png")
            .arg(&png),
    );
    let s: Value = serde_json::from_slice(&out.stdout).expect("check_tune_rrd.py prints JSON");
    let r = &s["rrd"];
    assert_eq!(r["recordings"], 1, "{r}");
    assert_eq!(r["blueprints"], 1, "{r}");

    // One point per setting, the front in its own colour and joined.
    let points = r["points"].as_array().unwrap();
    assert_eq!(points.len(), rows.len(), "{r}");
    let colours = r["point_colors"].as_array().unwrap();
    let front_colour = colours[0].clone();
    assert_eq!(
        colours.iter().filter(|c| **c == front_colour).count(),
        front,
        "front points first (as the CLI sorts rows), one colour: {colours:?}"
    );
    assert!(
        colours.iter().any(|c| *c != front_colour),
        "dominated points differ"
    );
    let strip = r["front"][0].as_array().expect("a front line");
    assert_eq!(strip.len(), front);
    let xs: Vec<f64> = strip.iter().map(|p| p[0].as_f64().unwrap()).collect();
    assert!(
        xs.windows(2).all(|w| w[0] <= w[1]),
        "in order of false isolations: {xs:?}"
    );
    // Every setting's values in some label; the defaults (ell=100, budget
    // 0.01, the mission's) ringed.
    let labels = r["labels"].as_array().unwrap();
    let all: String = labels
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect::<Vec<_>>()
        .join(" | ");
    for row in &rows {
        let values = format!(
            "{}, {}",
            row[col("detector.ell")],
            row[col("detector.false_isolations_per_hour")]
        );
        assert!(all.contains(&values), "no label {values} in {all}");
    }
    assert_eq!(r["defaults"], 1, "{r}");
    let axis: Vec<&str> = r["axis_labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect();
    assert!(
        axis.iter()
            .any(|l| l.contains("false isolations per pair-hour")),
        "{axis:?}"
    );
    assert!(
        axis.iter().any(|l| l.contains("median detection delay, s")),
        "{axis:?}"
    );

    // A distribution per setting: percentages summing to 100, bounds around E[A].
    let d = r["distributions"].as_object().unwrap();
    assert_eq!(d.len(), rows.len(), "{r}");
    for (k, h) in d {
        let series = h["series"].as_array().unwrap();
        assert_eq!(
            series.len(),
            1,
            "A+ and A- share their bounds, so one histogram"
        );
        assert!(series[0]["bars"].as_u64().unwrap() >= 10, "{k}: {h}");
        let sum = series[0]["sum"].as_f64().unwrap();
        assert!((sum - 100.0).abs() < 1e-6, "{k}: {sum}%");
        let bounds: Vec<f64> = h["bounds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let expected = h["expected"][0].as_f64().unwrap();
        assert!(
            bounds.len() == 2 && bounds[0] < expected && expected < bounds[1],
            "{k}: {h}"
        );
    }

    // The first view: the trade-off in a 2D view, a bar chart per distribution.
    let views = r["views"].as_array().unwrap();
    let of = |class: &str| {
        views
            .iter()
            .filter(|v| v["class"] == class)
            .collect::<Vec<_>>()
    };
    assert_eq!(of("2D").len(), 1, "{views:?}");
    assert_eq!(of("2D")[0]["origin"], "/tradeoff");
    assert_eq!(
        of("BarChart").len(),
        2 * rows.len(),
        "the overview and the larger tab"
    );
    assert_eq!(of("TextDocument").len(), 2);

    // The PNGs decode, at their sizes, and are drawings (not a blank canvas).
    for (name, size) in [
        ("tradeoff.png", meshwatch_viz::TRADEOFF_SIZE),
        ("alarm_rates.png", meshwatch_viz::alarm_rates_size(6)),
    ] {
        let p = &s["png"][name];
        assert_eq!(p["format"], "PNG");
        assert_eq!(p["size"], serde_json::json!([size.0, size.1]));
        assert!(p["colours"].as_u64().unwrap() > 50, "{name}: {p}");
    }

    let rerun = python.with_file_name("rerun");
    run_ok(Command::new(&rerun).args(["rrd", "verify"]).arg(&rrd));
}

#[test]
fn a_plot_that_cannot_be_written_fails_the_sweep_and_names_the_path() {
    let dir = scratch("tune_plots_unwritable");
    let blocker = dir.join("file");
    std::fs::write(&blocker, b"not a directory").unwrap();
    let out = meshwatch()
        .arg("tune")
        .arg(&sample_logs()[1])
        .args(["--grid", "detector.tau=3", "--quiet", "--png"])
        .arg(blocker.join("plots"))
        .output()
        .expect("meshwatch starts");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("plots"), "{stderr}");
    let out = meshwatch()
        .arg("tune")
        .arg(&sample_logs()[1])
        .args(["--grid", "detector.tau=3", "--quiet", "--rrd"])
        .arg(dir.join("missing").join("x.rrd"))
        .output()
        .expect("meshwatch starts");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("x.rrd"));
}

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
