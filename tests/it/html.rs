//! `meshwatch analyze --html` and `--png`: the page of paper_sim_n10 has
//! every section with its pictures, fetches nothing, and opens in headless
//! Chromium without a console error (skipped with a note where Chromium is
//! missing); the screenshot is kept under target/tmp. `--png` writes one
//! PNG per picture of the page, named after it, which decodes and is a
//! drawing; drawn beside an `.rrd` from series streamed in other pieces,
//! the page and the pictures are the same.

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

/// `analyze` of the sample drawing `rrd` as it replays, in pieces of 5000
/// samples (not the page's), with `args`.
fn analyze_beside_an_rrd(rrd: &Path, args: &[&std::ffi::OsStr]) {
    run_ok(
        meshwatch()
            .env("MESHWATCH_DRAW_PIECE", "5000")
            .arg("analyze")
            .arg(sample())
            .arg("--quiet")
            .arg("--rrd")
            .arg(rrd)
            .args(args),
    );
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
    analyze_beside_an_rrd(
        &dir.join("with_rrd.rrd"),
        &["--html".as_ref(), beside.as_ref()],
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

/// Width, height and colour type from a PNG's header (signature, then
/// IHDR), and the bytes of its image data (IDAT) compressed.
fn png_header(path: &Path) -> (u32, u32, u8, usize) {
    let bytes = std::fs::read(path).expect("the PNG was written");
    assert!(
        bytes.len() > 33 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &bytes[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
    let (mut at, mut idat, mut end) = (8, 0, false);
    while at + 8 <= bytes.len() {
        let len = be(at) as usize;
        match &bytes[at + 4..at + 8] {
            b"IDAT" => idat += len,
            b"IEND" => end = true,
            _ => {}
        }
        at += 12 + len;
    }
    assert!(end && at == bytes.len(), "{}: cut short", path.display());
    (be(16), be(20), bytes[25], idat)
}

#[test]
fn the_pictures_alone_are_one_png_per_figure_named_after_it_and_drawn() {
    let dir = scratch("html-png");
    let pictures = dir.join("pictures");
    let report = dir.join("report.json");
    let out = run_ok(
        meshwatch()
            .arg("analyze")
            .arg(sample())
            .arg("--report")
            .arg(&report)
            .arg("--png")
            .arg(&pictures),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    // One file per picture of the page: the map, the timeline, each
    // accusation's alarm rate, each recognised signature's switch rate.
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).expect("the report")).expect("JSON");
    let mut expected = vec!["map.png".to_string(), "timeline.png".to_string()];
    for e in json["events"].as_array().expect("events") {
        let pair = format!(
            "{}_{}",
            e["observer"].as_str().unwrap(),
            e["subject"].as_str().unwrap()
        );
        let kind = match e["evidence"]["reason"].as_str() {
            Some("alarm_rate") if e["from"] == "trusted" => "alarm",
            Some("signature") => "switch",
            _ => continue,
        };
        let stem = format!("{kind}_{pair}");
        let name = (1..)
            .map(|k| {
                if k == 1 {
                    format!("{stem}.png")
                } else {
                    format!("{stem}_{k}.png")
                }
            })
            .find(|n| !expected.contains(n))
            .unwrap();
        expected.push(name);
    }
    let mut found: Vec<String> = std::fs::read_dir(&pictures)
        .expect("the directory was made")
        .map(|e| {
            e.expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    found.sort();
    let mut sorted = expected.clone();
    sorted.sort();
    assert_eq!(
        found, sorted,
        "no temporary file is left, nothing is missing"
    );
    assert!(
        stdout.contains(&format!(
            "png: {}, {} pictures",
            pictures.display(),
            expected.len()
        )),
        "{stdout}"
    );
    assert!(
        expected.iter().any(|n| n.starts_with("alarm_"))
            && expected.iter().any(|n| n.starts_with("switch_"))
    );

    // PNGs at twice the page's size (the map and the small plots 760 px
    // wide on the page or 380), RGB, whose image data is far from the few
    // hundred bytes a blank canvas compresses to.
    for name in &expected {
        let (w, h, colour_type, idat) = png_header(&pictures.join(name));
        let width = match name.as_str() {
            "map.png" => 1520,
            "timeline.png" => 2200,
            _ => 760,
        };
        assert_eq!(
            (w, colour_type),
            (width, 2),
            "{name}: {w}x{h}, colour type {colour_type}"
        );
        assert!(h > 300 && h < 4000, "{name}: {w}x{h}");
        let raw = w as usize * h as usize * 3;
        assert!(
            idat * 200 > raw,
            "{name}: {idat} bytes of image data for {w}x{h}: blank?"
        );
    }

    // Drawn beside an .rrd and the page, from series streamed in other
    // pieces, the pictures are the same, byte for byte.
    let beside = dir.join("beside");
    let page = dir.join("beside.html");
    analyze_beside_an_rrd(
        &dir.join("beside.rrd"),
        &[
            "--html".as_ref(),
            page.as_ref(),
            "--png".as_ref(),
            beside.as_ref(),
        ],
    );
    for name in &expected {
        let (a, b) = (
            std::fs::read(pictures.join(name)),
            std::fs::read(beside.join(name)),
        );
        assert!(
            a.expect("drawn alone") == b.expect("drawn beside"),
            "{name} differs when drawn beside an .rrd and the page"
        );
    }

    // They decode (Pillow), and are drawings: many colours, not a canvas of
    // one or two.
    let Some(python) = crate::common::python() else {
        return;
    };
    let script = r#"
import json, os, sys
from PIL import Image
out = {}
for name in sorted(os.listdir(sys.argv[1])):
    with Image.open(os.path.join(sys.argv[1], name)) as im:
        im.load()
        out[name] = [im.format, im.size[0], im.size[1], len(im.convert("RGB").getcolors(1 << 24))]
print(json.dumps(out))
"#;
    let out = run_ok(Command::new(python).arg("-c").arg(script).arg(&pictures));
    let decoded: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for name in &expected {
        let d = &decoded[name.as_str()];
        assert_eq!(d[0], "PNG", "{name}: {d}");
        let (w, h, ..) = png_header(&pictures.join(name));
        assert_eq!(
            (d[1].as_u64(), d[2].as_u64()),
            (Some(w.into()), Some(h.into())),
            "{name}"
        );
        assert!(
            d[3].as_u64().unwrap_or(0) > 20,
            "{name}: {d} colours: blank?"
        );
    }
}
