//! The analysis as one self-contained HTML page (`analyze --html FILE`):
//! inline SVG and CSS, no script, no font, nothing fetched, so that a
//! reviewer opens it offline from a CI artifact.
//!
//! It draws the [`Report`] and the detector series and tracks the replay
//! kept (the same ones the `.rrd` is drawn from); it recomputes nothing.
//! Every series is decimated to at most [`MAX_POINTS`] points per line
//! (the extremes of each run of samples are kept, so a crossing shows), so
//! the page's size is bounded by the number of pictures, not by the log's
//! length.

mod svg;
mod tables;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use meshwatch_analyze::{
    DetectorSetup, EventReport, Evidence, GroundTruth, PairSeries, Report, RobotId, RobotTable,
    RobotTracks, RobotVerdict, Track, Verdict, ELEMENTS,
};

use crate::VizError;
use svg::{break_gaps, decimate, esc, thin, Plot};

/// The most points one line of a picture has.
pub const MAX_POINTS: usize = 2000;

/// The most points one line of a small picture (an alarm rate, a switch
/// rate) has: they are a few hundred pixels wide.
const SMALL_POINTS: usize = 300;

/// The most points a trail of the map has (it is some 700 pixels wide).
const MAP_POINTS: usize = 600;

/// What the page shows.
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
    /// Every pair's whole detector series (`Outcome::take_series`).
    pub series: &'a [PairSeries],
    /// Every robot's tracks, by robot id (empty: the map has no trails).
    pub tracks: &'a [RobotTracks],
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
         <title>meshwatch: {}</title><style>{CSS}</style></head><body>",
        esc(input.name)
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

/// Points of a line, in data coordinates.
type Path2 = Vec<(f64, f64)>;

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
.grid{stroke:#eaeef2;stroke-width:1}.frame{fill:none;stroke:#8c959f;stroke-width:1}\
.tick{font-size:10px;fill:#57606a}.mark{font-size:10px;fill:#cf222e}\
.lane{font-size:11px;fill:#1f2328}.label{font-size:11px;fill:#1f2328;font-weight:600}\
.series{fill:none;stroke-width:1.3}.trail{fill:none;stroke-width:2;stroke-linejoin:round}\
.truth{fill:none;stroke:#8c959f;stroke-width:1;stroke-dasharray:3 3}\
.bound{stroke:#e61e1e;stroke-width:1.2;stroke-dasharray:5 3}.expected{stroke:#969696;stroke-width:1;stroke-dasharray:2 3}\
.event{stroke:#cf222e;stroke-width:1.2}.marker{stroke:#1f2328;stroke-width:.6}.cross{stroke-width:2.5}\
.obstacle{stroke:none}\
.plots{display:flex;flex-wrap:wrap;gap:10px}\
figure{margin:0;border:1px solid #d0d7de;padding:4px}figcaption{font-size:12px;max-width:380px}\
.legend span{display:inline-block;margin-right:12px;font-size:12px}\
.legend i{display:inline-block;width:12px;height:12px;margin-right:4px;vertical-align:-2px}\
table{border-collapse:collapse;font-size:12px;margin:2px 0}\
th,td{border:1px solid #d0d7de;padding:2px 6px;text-align:left;vertical-align:top}\
th{background:#f6f8fa;font-weight:600}\
footer{padding:12px 24px;color:#57606a;font-size:12px;border-top:1px solid #d0d7de}";

/// A pair's verdict's colour (the viewer's).
fn verdict_color(v: Verdict) -> &'static str {
    match v {
        Verdict::Trusted => "#2ea043",
        Verdict::Suspect => "#ffb000",
        Verdict::Hidden => "#2878ff",
        Verdict::Compromised => "#dc2626",
    }
}

/// A robot's final verdict's colour.
fn robot_color(v: RobotVerdict) -> &'static str {
    match v {
        RobotVerdict::Trusted => verdict_color(Verdict::Trusted),
        RobotVerdict::Suspect => verdict_color(Verdict::Suspect),
        RobotVerdict::Hidden => verdict_color(Verdict::Hidden),
        RobotVerdict::Compromised => verdict_color(Verdict::Compromised),
        RobotVerdict::ModelMisfit => "#8250df",
        RobotVerdict::Unobserved => "#8c959f",
    }
}

const ROBOT_VERDICTS: [RobotVerdict; 6] = [
    RobotVerdict::Trusted,
    RobotVerdict::Suspect,
    RobotVerdict::Hidden,
    RobotVerdict::Compromised,
    RobotVerdict::ModelMisfit,
    RobotVerdict::Unobserved,
];

const VERDICTS: [Verdict; 4] = [
    Verdict::Trusted,
    Verdict::Suspect,
    Verdict::Hidden,
    Verdict::Compromised,
];

fn legend(items: impl IntoIterator<Item = (&'static str, String)>) -> String {
    let mut s = String::from(r#"<p class="legend">"#);
    for (color, name) in items {
        let _ = write!(
            s,
            r#"<span><i style="background:{color}"></i>{}</span>"#,
            esc(&name)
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

    /// The map: each robot's trail (its broadcasts as received) coloured
    /// by its final verdict over its true path, the obstacles, the goal,
    /// the true objects and every object estimate.
    fn map(&mut self, input: &HtmlInput<'_>) -> String {
        let r = input.report;
        let mission = &input.setup.mission;
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        let mut add = |x: f64, y: f64| {
            if x.is_finite() && y.is_finite() {
                xs.push(x);
                ys.push(y);
            }
        };
        let paths: Vec<(&str, &Track, &Track)> = input
            .tracks
            .iter()
            .enumerate()
            .filter(|(id, _)| *id < input.robots.len())
            .map(|(id, t)| {
                let own = if t.broadcast.is_empty() {
                    &t.estimate
                } else {
                    &t.broadcast
                };
                (input.robots.name(id as RobotId), own, &t.truth)
            })
            .collect();
        let thinned: Vec<(&str, Path2, Path2)> = paths
            .iter()
            .map(|(name, own, truth)| {
                (
                    *name,
                    thin(&own.x, &own.y, MAP_POINTS),
                    thin(&truth.x, &truth.y, MAP_POINTS),
                )
            })
            .collect();
        for (_, own, truth) in &thinned {
            for &(x, y) in own.iter().chain(truth) {
                add(x, y);
            }
        }
        for o in &mission.map.obstacles {
            add(o[0], o[1]);
        }
        add(mission.model.goal[0], mission.model.goal[1]);
        for o in input.truth.into_iter().flat_map(|t| &t.objects) {
            add(o.position[0], o.position[1]);
        }
        for e in &r.object_estimates {
            add(e.x, e.y);
        }
        let range = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        };
        let ((mut x0, mut x1), (mut y0, mut y1)) = (range(&xs), range(&ys));
        if ![x0, x1, y0, y1].iter().all(|v| v.is_finite()) {
            (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
        }
        let pad = 0.05 * (x1 - x0).max(y1 - y0).max(2.0);
        (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
        // Equal scales on both axes, in a frame between 360 and 820 px high.
        let (w, l, rm, t, b) = (760.0, 46.0, 10.0, 10.0, 26.0);
        let inner_w = w - l - rm;
        let scale = inner_w / (x1 - x0);
        let mut inner_h = (y1 - y0) * scale;
        if inner_h < 360.0 - t - b {
            inner_h = 360.0 - t - b;
            let grow = inner_h / scale - (y1 - y0);
            (y0, y1) = (y0 - grow / 2.0, y1 + grow / 2.0);
        } else if inner_h > 820.0 - t - b {
            inner_h = 820.0 - t - b;
            let s = inner_h / (y1 - y0);
            let grow = inner_w / s - (x1 - x0);
            (x0, x1) = (x0 - grow / 2.0, x1 + grow / 2.0);
        }
        let scale = inner_w / (x1 - x0);
        let mut p = Plot::new(w, inner_h + t + b, (x0, x1), (y0, y1));
        p.axes("x, y (m)", true);
        for o in &mission.map.obstacles {
            p.marker(o[0], o[1], "square", 0.3 * scale, "#6e7781", "obstacle");
        }
        for (name, own, truth) in &thinned {
            let verdict = r
                .robots
                .get(*name)
                .map_or(RobotVerdict::Unobserved, |v| v.verdict);
            p.polyline(truth, "truth", "#8c959f");
            p.polyline(own, "trail", robot_color(verdict));
            self.points += own.len() + truth.len();
            if let Some(&(x, y)) = own.last() {
                p.marker(
                    x,
                    y,
                    "circle",
                    4.5,
                    robot_color(verdict),
                    &format!("{name}: {}", verdict.as_str()),
                );
                p.label(x, y, 6.0, -5.0, "label", name);
            }
        }
        let [gx, gy] = mission.model.goal;
        p.marker(gx, gy, "cross", 7.0, "#e61e1e", "goal");
        p.label(gx, gy, 9.0, 4.0, "label", "goal");
        for o in input.truth.into_iter().flat_map(|t| &t.objects) {
            let [ox, oy] = o.position;
            p.marker(
                ox,
                oy,
                "circle",
                7.0,
                "#ff8c00",
                &format!("{} (true)", o.name),
            );
            p.label(ox, oy, 9.0, 14.0, "label", &format!("{} (true)", o.name));
        }
        for e in &r.object_estimates {
            p.marker(
                e.x,
                e.y,
                "diamond",
                4.0,
                "#ffd700",
                &format!(
                    "{}'s estimate from {}'s signature at {:.1} s: ({:.2}, {:.2})",
                    e.observer, e.source, e.t_s, e.x, e.y
                ),
            );
        }
        let mut s = String::from(r#"<section id="map"><h2>Map</h2>"#);
        if input.tracks.is_empty() {
            s.push_str(r#"<p class="note">No tracks were kept: the map has no trails.</p>"#);
        }
        s.push_str(&p.finish("map: each robot's trail coloured by its final verdict"));
        let mut items: Vec<(&'static str, String)> = ROBOT_VERDICTS
            .iter()
            .filter(|v| r.robots.values().any(|rr| rr.verdict == **v))
            .map(|&v| (robot_color(v), format!("trail: {}", v.as_str())))
            .collect();
        items.push(("#8c959f", "true path (dashed)".into()));
        items.push(("#6e7781", "obstacle".into()));
        items.push(("#e61e1e", "goal".into()));
        if input.truth.is_some_and(|t| !t.objects.is_empty()) {
            items.push(("#ff8c00", "object (true)".into()));
        }
        if !r.object_estimates.is_empty() {
            items.push((
                "#ffd700",
                format!("object estimates ({})", r.object_estimates.len()),
            ));
        }
        s.push_str(&legend(items));
        s.push_str("</section>");
        s
    }

    /// Every pair with a verdict change: its verdict over time, one lane
    /// each, by subject then observer.
    fn timeline(&mut self, input: &HtmlInput<'_>) -> String {
        let r = input.report;
        let mut pairs: BTreeMap<(RobotId, RobotId, &str, &str), Vec<&EventReport>> =
            BTreeMap::new();
        for e in &r.events {
            let id = |n: &str| input.robots.get(n).unwrap_or(RobotId::MAX);
            pairs
                .entry((
                    id(&e.subject),
                    id(&e.observer),
                    e.subject.as_str(),
                    e.observer.as_str(),
                ))
                .or_default()
                .push(e);
        }
        let mut s = String::from(r#"<section id="timeline"><h2>Verdict timeline</h2>"#);
        if pairs.is_empty() {
            s.push_str(
                r#"<p class="note">No observer changed its verdict of any robot.</p></section>"#,
            );
            return s;
        }
        let _ = write!(
            s,
            r#"<p class="note">{} pairs (observer → subject) whose verdict changed, grouped by subject; hover a bar for its span.</p>"#,
            pairs.len()
        );
        let n = pairs.len() as f64;
        let end = r.duration_s.max(1e-3);
        let lane_px = 15.0;
        let mut p = Plot::new(1100.0, n * lane_px + 36.0, (0.0, end), (0.0, n)).left_margin(150.0);
        p.axes("mission time (s)", false);
        for (k, ((_, _, subject, observer), events)) in pairs.iter().enumerate() {
            let top = n - k as f64;
            let (lo, hi) = (top - 0.85, top - 0.1);
            let mut events = events.clone();
            events.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
            let mut from = 0.0;
            let mut verdict = events.first().map_or(Verdict::Trusted, |e| e.from);
            for e in events.iter().map(Some).chain([None]) {
                let to = e.map_or(end, |e| e.t_s);
                if to > from {
                    let color = if verdict == Verdict::Trusted {
                        "#cdebd3"
                    } else {
                        verdict_color(verdict)
                    };
                    p.rect(
                        from,
                        lo,
                        to,
                        hi,
                        color,
                        &format!(
                            "{observer} → {subject}: {} from {from:.1} s to {to:.1} s",
                            verdict.as_str()
                        ),
                    );
                }
                if let Some(e) = e {
                    from = e.t_s;
                    verdict = e.kind;
                }
            }
            let y = p.py(hi) + lane_px * 0.62;
            p.label_px(144.0, y, "end", "lane", &format!("{observer} → {subject}"));
        }
        s.push_str(&p.finish("verdict timeline of every accused pair"));
        s.push_str(&legend(VERDICTS.iter().map(|&v| {
            (
                if v == Verdict::Trusted {
                    "#cdebd3"
                } else {
                    verdict_color(v)
                },
                v.as_str().to_string(),
            )
        })));
        s.push_str("</section>");
        s
    }

    /// Per accusation (a move out of trusted on an alarm rate), the alarm
    /// rate that crossed against its bounds, the event marked.
    fn alarm_rates(&mut self, input: &HtmlInput<'_>) -> String {
        let setup = input.setup;
        let by_pair = series_by_pair(input);
        let gap_s = setup.mission.detector.restart_gap;
        let mut s =
            String::from(r#"<section id="alarm-rates"><h2>Alarm rates of the accusations</h2>"#);
        let [lo_name, hi_name] = if setup.bounds_source == "paper" {
            ["Ω−", "Ω+"]
        } else {
            [
                "lower bound (budget quantile)",
                "upper bound (budget quantile)",
            ]
        };
        let _ = write!(
            s,
            r#"<p class="note">Each accusation's alarm rate (Â+ or Â− of the element that crossed), the {lo_name} and {hi_name} dashed in red, E[A] dotted, the event in red.</p><div class="plots">"#
        );
        let mut count = 0;
        for e in &input.report.events {
            let Evidence::AlarmRate {
                element,
                sign,
                rate,
                ..
            } = &e.evidence
            else {
                continue;
            };
            if e.from != Verdict::Trusted {
                continue;
            }
            count += 1;
            let q = ELEMENTS.iter().position(|x| x == element).unwrap_or(0);
            let plus = *sign == "+";
            let bounds = if plus {
                &setup.bounds_plus
            } else {
                &setup.bounds_minus
            };
            let caption = format!(
                "{} → {}: Â{} {element} = {rate:.4} left [{:.4}, {:.4}] at {:.1} s; {}",
                e.observer,
                e.subject,
                if plus { "+" } else { "−" },
                bounds.lower,
                bounds.upper,
                e.t_s,
                e.kind.as_str()
            );
            let series = by_pair
                .get(&(e.observer.as_str(), e.subject.as_str()))
                .map(|ps| {
                    let v = if plus { &ps.a_plus[q] } else { &ps.a_minus[q] };
                    break_gaps(decimate(&ps.t_s, v, SMALL_POINTS), gap_s)
                });
            let mut figure = String::from("<figure>");
            match series {
                Some(points) if !points.is_empty() => {
                    let (t0, t1) = span(&points);
                    let (mut y0, mut y1) = value_range(&points);
                    y0 = y0.min(bounds.lower).min(0.0);
                    y1 = y1.max(bounds.upper) * 1.08;
                    let mut p = Plot::new(380.0, 170.0, (t0, t1), (y0, y1));
                    p.axes("s", true);
                    p.hline(bounds.lower, "bound", lo_name);
                    p.hline(bounds.upper, "bound", hi_name);
                    p.hline(bounds.expected, "expected", "E[A]");
                    p.polyline(&points, "series", "#0969da");
                    p.vline(e.t_s, "event", &format!("{:.1} s", e.t_s));
                    self.points += points.len();
                    figure.push_str(&p.finish(&caption));
                }
                _ => figure.push_str(r#"<p class="note">No series kept for this pair.</p>"#),
            }
            let _ = write!(
                figure,
                "<figcaption>{}</figcaption></figure>",
                esc(&caption)
            );
            s.push_str(&figure);
        }
        if count == 0 {
            s.push_str(r#"<p class="note">No accusation: no alarm rate left its bounds.</p>"#);
        }
        s.push_str("</div></section>");
        s
    }

    /// Per recognised signature, the switch rate against `Psi-`, `Psi+`.
    fn switch_rates(&mut self, input: &HtmlInput<'_>) -> String {
        let bounds = &input.setup.switch_bounds;
        let by_pair = series_by_pair(input);
        let gap_s = input.setup.mission.detector.restart_gap;
        let mut s = String::from(
            r#"<section id="switch-rates"><h2>Switch rates of the recognised signatures</h2><p class="note">The sign-switch rate Ĥ while the detector ran, Ψ− and Ψ+ dashed in red, E[H] dotted, the recognition in red.</p><div class="plots">"#,
        );
        let mut count = 0;
        for e in &input.report.events {
            let Evidence::Signature { rate, .. } = &e.evidence else {
                continue;
            };
            count += 1;
            let caption = format!(
                "{} recognised {}'s signature at {:.1} s: Ĥ = {rate:.3} in Ψ [{:.3}, {:.3}]",
                e.observer, e.subject, e.t_s, bounds.lower, bounds.upper
            );
            let points = by_pair
                .get(&(e.observer.as_str(), e.subject.as_str()))
                .map(|ps| break_gaps(decimate(&ps.t_s, &ps.switch_rate, SMALL_POINTS), gap_s))
                .unwrap_or_default();
            let finite: Vec<(f64, f64)> = points
                .iter()
                .copied()
                .filter(|(_, v)| v.is_finite())
                .collect();
            let mut figure = String::from("<figure>");
            if finite.is_empty() {
                figure.push_str(r#"<p class="note">No switch rate kept for this pair.</p>"#);
            } else {
                let (t0, t1) = span(&finite);
                let pad = 0.1 * (t1 - t0).max(1.0);
                let (t0, t1) = (t0 - pad, t1.max(e.t_s) + pad);
                let (mut y0, mut y1) = value_range(&finite);
                y0 = y0.min(bounds.lower).min(0.0);
                y1 = y1.max(bounds.upper) * 1.08;
                let visible: Vec<(f64, f64)> = points
                    .iter()
                    .copied()
                    .filter(|&(t, _)| t >= t0 && t <= t1)
                    .collect();
                let mut p = Plot::new(380.0, 170.0, (t0, t1), (y0, y1));
                p.axes("s", true);
                p.hline(bounds.lower, "bound", "Ψ−");
                p.hline(bounds.upper, "bound", "Ψ+");
                p.hline(bounds.expected, "expected", "E[H]");
                p.polyline(&visible, "series", "#8250df");
                p.vline(e.t_s, "event", &format!("{:.1} s", e.t_s));
                self.points += visible.len();
                figure.push_str(&p.finish(&caption));
            }
            let _ = write!(
                figure,
                "<figcaption>{}</figcaption></figure>",
                esc(&caption)
            );
            s.push_str(&figure);
        }
        if count == 0 {
            s.push_str(r#"<p class="note">No signature was recognised.</p>"#);
        }
        s.push_str("</div></section>");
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

fn series_by_pair<'a>(input: &HtmlInput<'a>) -> BTreeMap<(&'a str, &'a str), &'a PairSeries> {
    let n = input.robots.len() as RobotId;
    input
        .series
        .iter()
        .filter(|s| s.observer < n && s.subject < n)
        .map(|s| {
            (
                (input.robots.name(s.observer), input.robots.name(s.subject)),
                s,
            )
        })
        .collect()
}

fn span(points: &[(f64, f64)]) -> (f64, f64) {
    let first = points.first().map_or(0.0, |p| p.0);
    let last = points.last().map_or(1.0, |p| p.0);
    (first, last)
}

fn value_range(points: &[(f64, f64)]) -> (f64, f64) {
    points
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}
