//! `meshwatch analyze --html`: the page of paper_sim_n10 has every section
//! with its pictures, fetches nothing, and opens in headless Chromium
//! without a console error (skipped with a note where Chromium is
//! missing); the screenshot is kept under target/tmp.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{meshwatch, run_ok, scratch};

fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/paper_sim_n10.mcap")
}

/// Chromium on PATH (`chromium`, else `chromium-browser`).
fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser"].into_iter().find(|c| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// Every value of `attr="..."` in `html`.
fn attribute_values<'a>(html: &'a str, attr: &str) -> Vec<&'a str> {
    let key = format!("{attr}=\"");
    html.match_indices(&key)
        .filter_map(|(at, k)| {
            let rest = &html[at + k.len()..];
            rest.find('"').map(|end| &rest[..end])
        })
        .collect()
}

#[test]
fn the_html_page_shows_every_section_fetches_nothing_and_opens_in_chromium() {
    let dir = scratch("html");
    let page = dir.join("paper_sim_n10.html");
    let out = run_ok(
        meshwatch()
            .arg("analyze")
            .arg(sample())
            .arg("--html")
            .arg(&page),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("html: "), "{stdout}");
    let html = std::fs::read_to_string(&page).expect("the page was written");
    let bytes = html.len();
    println!("{}: {bytes} bytes", page.display());
    assert!(bytes < 2_000_000, "the page is {bytes} bytes");

    // Every section, each with its picture(s).
    let section = |id: &str| -> &str {
        let start = html
            .find(&format!("<section id=\"{id}\">"))
            .unwrap_or_else(|| panic!("no section {id}"));
        let end = html[start..]
            .find("</section>")
            .map_or(html.len(), |e| start + e);
        &html[start..end]
    };
    for id in ["map", "timeline", "alarm-rates", "switch-rates"] {
        assert!(section(id).contains("<svg"), "section {id} has no picture");
    }
    assert!(section("summary").contains("robot4"));
    assert!(section("summary").contains("compromised"));
    for id in ["model-fit", "clocks", "messages"] {
        assert!(section(id).contains("<table"), "section {id} has no table");
    }
    assert!(section("clocks").contains("robot10"));
    assert!(section("messages").contains("123068"));
    // One alarm-rate picture per accusation on an alarm rate, one
    // switch-rate picture per recognised signature (of the report).
    let report = run_ok(
        meshwatch()
            .arg("analyze")
            .arg(sample())
            .arg("--quiet")
            .arg("--report")
            .arg(dir.join("report.json")),
    );
    assert!(report.status.success());
    let json: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join("report.json")).expect("the report was written"),
    )
    .expect("the report is JSON");
    let events = json["events"].as_array().expect("events");
    let accusations = events
        .iter()
        .filter(|e| e["from"] == "trusted" && e["evidence"]["reason"] == "alarm_rate")
        .count();
    let signatures = events
        .iter()
        .filter(|e| e["evidence"]["reason"] == "signature")
        .count();
    assert!(accusations > 0 && signatures > 0);
    assert_eq!(section("alarm-rates").matches("<svg").count(), accusations);
    assert_eq!(section("switch-rates").matches("<svg").count(), signatures);
    // The trails of the two attacked robots, in the colour of compromised.
    assert!(section("map").contains("stroke=\"#dc2626\""));

    // Drawn from the series and tracks a streamed `.rrd` drawing was sent
    // in pieces, the page is the same.
    let beside = dir.join("with_rrd.html");
    run_ok(
        meshwatch()
            .env("MESHWATCH_DRAW_PIECE", "5000")
            .arg("analyze")
            .arg(sample())
            .arg("--quiet")
            .arg("--rrd")
            .arg(dir.join("with_rrd.rrd"))
            .arg("--html")
            .arg(&beside),
    );
    let with_rrd = std::fs::read_to_string(&beside).expect("the page was written");
    assert!(with_rrd == html, "the page drawn beside an .rrd differs");

    // Self-contained: no script, nothing to fetch.
    assert!(!html.contains("<script"), "the page has a script");
    assert!(!html.contains("url("), "the page's style fetches");
    assert!(!html.contains("@import"), "the page's style imports");
    for attr in ["src", "href", "xlink:href"] {
        for v in attribute_values(&html, attr) {
            assert!(
                !(v.starts_with("http:") || v.starts_with("https:") || v.starts_with("//")),
                "{attr}=\"{v}\" points outside the page"
            );
        }
    }

    let Some(chromium) = chromium() else {
        println!("note: Chromium is missing (apt-get install chromium): the page was not opened");
        return;
    };
    let shot = dir.join("paper_sim_n10.png");
    let profile = dir.join("chromium-profile");
    let url = format!(
        "file://{}",
        page.canonicalize().expect("the page exists").display()
    );
    let common = |cmd: &mut Command| {
        cmd.args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()));
    };
    let mut cmd = Command::new(chromium);
    common(&mut cmd);
    let out = cmd
        .arg("--window-size=1400,1800")
        .arg(format!("--screenshot={}", shot.display()))
        .arg(&url)
        .output()
        .expect("chromium runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "chromium failed: {stderr}");
    for line in stderr.lines() {
        assert!(
            !(line.contains("CONSOLE") || line.contains("Uncaught")),
            "a console message: {line}"
        );
        assert!(
            !line.contains("net::ERR_"),
            "a network request failed: {line}"
        );
    }
    let png = std::fs::read(&shot).expect("the screenshot was written");
    assert!(
        png.len() > 10_000 && png.starts_with(b"\x89PNG"),
        "the screenshot is {} bytes",
        png.len()
    );
    println!("screenshot: {}", shot.display());

    // It rendered: the DOM Chromium built has every section and picture.
    let mut cmd = Command::new(chromium);
    common(&mut cmd);
    let out = cmd
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&out.stdout);
    for id in [
        "summary",
        "map",
        "timeline",
        "alarm-rates",
        "switch-rates",
        "model-fit",
        "clocks",
        "messages",
    ] {
        assert!(dom.contains(&format!("id=\"{id}\"")), "the DOM has no {id}");
    }
    assert_eq!(dom.matches("<svg").count(), html.matches("<svg").count());
}
