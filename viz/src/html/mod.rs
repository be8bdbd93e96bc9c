//! The analysis as one self-contained HTML page (`analyze --html FILE`):
//! inline SVG and CSS, no script, no font, nothing fetched, so that a
//! reviewer opens it offline from a CI artifact; and its pictures alone as
//! PNG files (`analyze --png DIR`).
//!
//! It draws the [`Report`] and the detector series and tracks of the replay
//! (the same ones the `.rrd` is drawn from); it recomputes nothing. The
//! series and tracks are kept as the replay streams them ([`PageSeries`]),
//! each line decimated as it comes in (at most [`keep::MAP_POINTS`] points
//! per trail of the map, about [`keep::SMALL_POINTS`] per line of a small
//! picture; the extremes of each run of samples are kept, so a crossing
//! shows, and so are the breaks), so that neither the page's size nor the
//! memory it takes grows with the log's length.
//!
//! Each picture is one plot model (`figures`, over `plot`: laid out in
//! pixels once), written as SVG (`svg`) for the page and drawn as PNG
//! (`png`) for `--png`.

mod figures;
mod keep;
mod plot;
mod png;
mod svg;
mod tables;

use std::fmt::Write as _;
use std::path::Path;

use meshwatch_analyze::{DetectorSetup, GroundTruth, Report, RobotId, RobotTable, RobotVerdict};

use crate::VizError;
use figures::{robot_color, Figure, Swatch};
use keep::{MAP_POINTS, SMALL_POINTS};
use svg::esc;

pub use keep::PageSeries;
pub use png::write_pngs;

/// What the page and its pictures show.
#[derive(Clone, Copy)]
pub struct HtmlInput<'a> {
    /// The report.
    pub report: &'a Report,
    /// The numbers the detectors ran on (bounds, mission map).
    pub setup: &'a DetectorSetup,
    /// The robots of the log, by id (the ids of the series and tracks).
    pub robots: &'a RobotTable,
    /// The log's ground truth, when it has one.
    pub truth: Option<&'a GroundTruth>,
    /// The detector series and tracks, as the replay streamed them (no
    /// track: the map has no trails).
    pub kept: &'a PageSeries,
    /// The recording's name (the page's title).
    pub name: &'a str,
}

/// What a page holds.
#[derive(Clone, Debug)]
pub struct HtmlStats {
    /// Its size, bytes.
    pub bytes: u64,
    /// Its pictures (SVG elements).
    pub pictures: usize,
    /// Points drawn, over every line.
    pub points: usize,
}

/// Writes the page of `input` to `path` (under a temporary name, renamed
/// when complete).
pub fn write_html(input: &HtmlInput<'_>, path: &Path) -> Result<HtmlStats, VizError> {
    let (page, mut stats) = html_page(input);
    stats.bytes = meshwatch_ingest::write_atomically(path, page.as_bytes())?;
    Ok(stats)
}

/// The page of `input`, and what it holds.
pub fn html_page(input: &HtmlInput<'_>) -> (String, HtmlStats) {
    let mut page = Page::default();
    let body = page.body(input);
    let pictures = body.matches("<svg").count();
    let head = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>meshwatch: {}</title><style>{CSS}{}</style></head><body>",
        esc(input.name),
        svg::css()
    );
    // The footer says the page's size, which includes the footer: settle it.
    let footer_of = |bytes: usize| {
        format!(
            "<footer>{pictures} picture{}, {} points drawn (at most {MAP_POINTS} per trail of the map, \
             {SMALL_POINTS} per line of a small picture); this page: {bytes} bytes ({:.0} KiB), \
             self-contained: no script, no font, nothing fetched.</footer></body></html>\n",
            if pictures == 1 { "" } else { "s" },
            page.points,
            bytes as f64 / 1024.0
        )
    };
    let mut bytes = head.len() + body.len();
    let mut footer = footer_of(bytes);
    for _ in 0..3 {
        bytes = head.len() + body.len() + footer.len();
        footer = footer_of(bytes);
    }
    let html = format!("{head}{body}{footer}");
    let stats = HtmlStats {
        bytes: html.len() as u64,
        pictures,
        points: page.points,
    };
    (html, stats)
}

/// The page being written.
#[derive(Default)]
struct Page {
    points: usize,
}

const CSS: &str = "\
body{font:14px/1.45 system-ui,-apple-system,'Segoe UI',Roboto,Helvetica,Arial,sans-serif;margin:0;color:#1f2328;background:#fff}\
header{background:#0d1117;color:#e6edf3;padding:14px 24px}\
header h1{margin:0;font-size:20px}header p{margin:4px 0 0;color:#9da7b3}\
nav{padding:6px 24px;background:#f6f8fa;border-bottom:1px solid #d0d7de;position:sticky;top:0;z-index:1}\
nav a{margin-right:14px;color:#0969da;text-decoration:none}\
main{padding:0 24px 24px;max-width:1400px}\
section{margin-top:22px}h2{font-size:17px;margin:0 0 8px;border-bottom:1px solid #d0d7de;padding-bottom:4px}\
.note{color:#57606a;margin:4px 0}\
.chips{display:flex;flex-wrap:wrap;gap:6px;margin:12px 0 4px}\
.chip{padding:2px 9px;border-radius:11px;color:#fff;font-weight:600;font-size:13px}\
.top{display:flex;flex-wrap:wrap;gap:18px;align-items:flex-start}\
.top>section{flex:1 1 520px;min-width:0}.top>#map{flex:1.4 1 620px}\
svg.plot{max-width:100%;height:auto}\
pre{background:#f6f8fa;border:1px solid #d0d7de;padding:10px;font-size:12px;overflow:auto;white-space:pre-wrap;margin:0}\
.plots{display:flex;flex-wrap:wrap;gap:10px}\
figure{margin:0;border:1px solid #d0d7de;padding:4px}figcaption{font-size:12px;max-width:380px}\
.legend span{display:inline-block;margin-right:12px;font-size:12px}\
.legend i{display:inline-block;width:12px;height:12px;margin-right:4px;vertical-align:-2px}\
table{border-collapse:collapse;font-size:12px;margin:2px 0}\
th,td{border:1px solid #d0d7de;padding:2px 6px;text-align:left;vertical-align:top}\
th{background:#f6f8fa;font-weight:600}\
footer{padding:12px 24px;color:#57606a;font-size:12px;border-top:1px solid #d0d7de}";

/// A legend: a square of each entry's colour, and its name.
fn legend(items: &[(Swatch, String)]) -> String {
    let mut s = String::from(r#"<p class="legend">"#);
    for (swatch, name) in items {
        let _ = write!(
            s,
            r#"<span><i style="background:{}"></i>{}</span>"#,
            swatch.color(),
            esc(name)
        );
    }
    s.push_str("</p>");
    s
}

impl Page {
    fn body(&mut self, input: &HtmlInput<'_>) -> String {
        let r = input.report;
        let mut s = String::new();
        let _ = write!(
            s,
            "<header><h1>meshwatch: {}</h1><p>{} robots, {:.1} s, {} profile, meshwatch {}</p></header>",
            esc(input.name),
            r.robots.len(),
            r.duration_s,
            esc(r.profile),
            esc(r.meshwatch)
        );
        s.push_str(
            "<nav><a href=\"#summary\">Summary</a><a href=\"#map\">Map</a>\
             <a href=\"#timeline\">Verdict timeline</a><a href=\"#alarm-rates\">Alarm rates</a>\
             <a href=\"#switch-rates\">Switch rates</a><a href=\"#model-fit\">Model fit</a>\
             <a href=\"#clocks\">Clocks</a><a href=\"#messages\">Messages</a></nav><main>",
        );
        s.push_str(&chips(input));
        s.push_str(r#"<div class="top">"#);
        let _ = write!(
            s,
            r#"<section id="summary"><h2>Summary</h2><pre>{}</pre></section>"#,
            esc(&r.summary())
        );
        s.push_str(&self.map(input));
        s.push_str("</div>");
        s.push_str(&self.timeline(input));
        s.push_str(&self.alarm_rates(input));
        s.push_str(&self.switch_rates(input));
        for (id, title, value) in [
            ("model-fit", "Model fit", serde_json::to_value(&r.model_fit)),
            ("clocks", "Clocks", serde_json::to_value(&r.clocks)),
            ("messages", "Messages", serde_json::to_value(&r.messages)),
        ] {
            let table = value.map_or_else(|e| esc(&e.to_string()), |v| tables::table(&v));
            let _ = write!(s, r#"<section id="{id}"><h2>{title}</h2>{table}</section>"#);
        }
        s.push_str("</main>");
        s
    }

    /// The map, with a note when no track was kept.
    fn map(&mut self, input: &HtmlInput<'_>) -> String {
        let f = figures::map(input);
        let mut s = String::from(r#"<section id="map"><h2>Map</h2>"#);
        if !input.kept.has_tracks() {
            s.push_str(r#"<p class="note">No tracks were kept: the map has no trails.</p>"#);
        }
        self.points += f.points;
        if let Some(p) = &f.plot {
            s.push_str(&svg::svg(p, &f.caption));
        }
        s.push_str(&legend(&f.legend));
        s.push_str("</section>");
        s
    }

    /// Every pair with a verdict change: its verdict over time.
    fn timeline(&mut self, input: &HtmlInput<'_>) -> String {
        let mut s = String::from(r#"<section id="timeline"><h2>Verdict timeline</h2>"#);
        let Some((f, lanes)) = figures::timeline(input) else {
            s.push_str(
                r#"<p class="note">No observer changed its verdict of any robot.</p></section>"#,
            );
            return s;
        };
        let _ = write!(
            s,
            r#"<p class="note">{lanes} pairs (observer → subject) whose verdict changed, grouped by subject; hover a bar for its span.</p>"#,
        );
        if let Some(p) = &f.plot {
            s.push_str(&svg::svg(p, "verdict timeline of every accused pair"));
        }
        s.push_str(&legend(&f.legend));
        s.push_str("</section>");
        s
    }

    /// Per accusation, the alarm rate that crossed against its bounds.
    fn alarm_rates(&mut self, input: &HtmlInput<'_>) -> String {
        let [lo_name, hi_name] = figures::bound_names(input);
        let mut s =
            String::from(r#"<section id="alarm-rates"><h2>Alarm rates of the accusations</h2>"#);
        let _ = write!(
            s,
            r#"<p class="note">Each accusation's alarm rate (Â+ or Â− of the element that crossed), the {lo_name} and {hi_name} dashed in red, E[A] dotted, the event in red.</p><div class="plots">"#
        );
        let figures = figures::alarm_rates(input);
        if figures.is_empty() {
            s.push_str(r#"<p class="note">No accusation: no alarm rate left its bounds.</p>"#);
        }
        for f in &figures {
            s.push_str(&self.small(f, "No series kept for this pair."));
        }
        s.push_str("</div></section>");
        s
    }

    /// Per recognised signature, the switch rate against `Psi-`, `Psi+`.
    fn switch_rates(&mut self, input: &HtmlInput<'_>) -> String {
        let mut s = String::from(
            r#"<section id="switch-rates"><h2>Switch rates of the recognised signatures</h2><p class="note">The sign-switch rate Ĥ while the detector ran, Ψ− and Ψ+ dashed in red, E[H] dotted, the recognition in red.</p><div class="plots">"#,
        );
        let figures = figures::switch_rates(input);
        if figures.is_empty() {
            s.push_str(r#"<p class="note">No signature was recognised.</p>"#);
        }
        for f in &figures {
            s.push_str(&self.small(f, "No switch rate kept for this pair."));
        }
        s.push_str("</div></section>");
        s
    }

    /// A small figure with its caption, or `missing` without a plot.
    fn small(&mut self, f: &Figure, missing: &str) -> String {
        let mut s = String::from("<figure>");
        match &f.plot {
            Some(p) => {
                self.points += f.points;
                s.push_str(&svg::svg(p, &f.caption));
            }
            None => {
                let _ = write!(s, r#"<p class="note">{}</p>"#, esc(missing));
            }
        }
        let _ = write!(s, "<figcaption>{}</figcaption></figure>", esc(&f.caption));
        s
    }
}

/// The robots' final verdicts, one chip each, in id order.
fn chips(input: &HtmlInput<'_>) -> String {
    let mut robots: Vec<(&String, RobotVerdict)> = input
        .report
        .robots
        .iter()
        .map(|(n, r)| (n, r.verdict))
        .collect();
    robots.sort_by_key(|(n, _)| (input.robots.get(n).unwrap_or(RobotId::MAX), n.to_string()));
    let mut s = String::from(r#"<div class="chips" id="verdicts">"#);
    for (name, v) in robots {
        let _ = write!(
            s,
            r#"<span class="chip" style="background:{}">{} {}</span>"#,
            robot_color(v),
            esc(name),
            v.as_str()
        );
    }
    s.push_str("</div>");
    s
}
