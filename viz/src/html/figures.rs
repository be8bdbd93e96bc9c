//! The page's pictures as plot models ([`Figure`]): the map, the verdict
//! timeline, each accusation's alarm rate and each recognised signature's
//! switch rate, from the report and the series kept ([`PageSeries`]). The
//! page writes them as SVG, `--png` as PNG files: the same figures.

use std::collections::BTreeMap;

use meshwatch_analyze::{EventReport, Evidence, RobotId, RobotVerdict, Verdict, ELEMENTS};

use super::keep::Points;
use super::plot::{Anchor, Plot, Shape, Stroke, Text};
use super::HtmlInput;

/// One picture: its plot, what it shows, its legend.
#[derive(Clone, Debug)]
pub(super) struct Figure {
    /// Its name as a file (`map`, `timeline`, `alarm_robot3_robot4`, ...),
    /// without the extension.
    pub(super) name: String,
    /// The picture; none when no series was kept for it.
    pub(super) plot: Option<Plot>,
    /// What it shows, in a sentence: the page's caption, the PNG's title.
    pub(super) caption: String,
    /// Its legend.
    pub(super) legend: Vec<(Swatch, String)>,
    /// Points of lines drawn.
    pub(super) points: usize,
}

/// A legend entry's sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Swatch {
    /// A filled square of a colour.
    Fill(&'static str),
    /// A short line, drawn as `stroke` in a colour.
    Line(Stroke, &'static str),
}

impl Swatch {
    pub(super) fn color(self) -> &'static str {
        match self {
            Swatch::Fill(c) | Swatch::Line(_, c) => c,
        }
    }
}

/// A pair's verdict's colour (the viewer's).
pub(super) fn verdict_color(v: Verdict) -> &'static str {
    match v {
        Verdict::Trusted => "#2ea043",
        Verdict::Suspect => "#ffb000",
        Verdict::Hidden => "#2878ff",
        Verdict::Compromised => "#dc2626",
    }
}

/// A robot's final verdict's colour.
pub(super) fn robot_color(v: RobotVerdict) -> &'static str {
    match v {
        RobotVerdict::Trusted => verdict_color(Verdict::Trusted),
        RobotVerdict::Suspect => verdict_color(Verdict::Suspect),
        RobotVerdict::Hidden => verdict_color(Verdict::Hidden),
        RobotVerdict::Compromised => verdict_color(Verdict::Compromised),
        RobotVerdict::ModelMisfit => "#8250df",
        RobotVerdict::Unobserved => "#8c959f",
        RobotVerdict::LinksTampered => "#bc4c00",
    }
}

/// A trusted lane of the timeline: paler than the others.
const TRUSTED_LANE: &str = "#cdebd3";
const TRUTH: &str = "#8c959f";
const OBSTACLE: &str = "#6e7781";
const GOAL: &str = "#e61e1e";
const OBJECT: &str = "#ff8c00";
const ESTIMATE: &str = "#ffd700";
const ALARM_RATE: &str = "#0969da";
const SWITCH_RATE: &str = "#8250df";

const ROBOT_VERDICTS: [RobotVerdict; 7] = [
    RobotVerdict::Trusted,
    RobotVerdict::Suspect,
    RobotVerdict::Hidden,
    RobotVerdict::Compromised,
    RobotVerdict::LinksTampered,
    RobotVerdict::ModelMisfit,
    RobotVerdict::Unobserved,
];

const VERDICTS: [Verdict; 4] = [
    Verdict::Trusted,
    Verdict::Suspect,
    Verdict::Hidden,
    Verdict::Compromised,
];

/// The names the bounds of the alarm rates go by: the paper's, or the
/// budget's quantiles.
pub(super) fn bound_names(input: &HtmlInput<'_>) -> [&'static str; 2] {
    if input.setup.bounds_source == "paper" {
        ["Ω−", "Ω+"]
    } else {
        [
            "lower bound (budget quantile)",
            "upper bound (budget quantile)",
        ]
    }
}

/// The map: each robot's trail (its broadcasts as received) coloured by
/// its final verdict over its true path, the obstacles, the goal, the true
/// objects and every object estimate.
pub(super) fn map(input: &HtmlInput<'_>) -> Figure {
    let r = input.report;
    let kept = input.kept;
    let mission = &input.setup.mission;
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    let mut add = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            xs.push(x);
            ys.push(y);
        }
    };
    let robots = kept.robots().min(input.robots.len());
    let trails: Vec<(&str, Points, Points)> = (0..robots as RobotId)
        .map(|id| {
            let (own, truth) = kept.trails(id);
            (input.robots.name(id), own, truth)
        })
        .collect();
    for (_, own, truth) in &trails {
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
        p.marker(
            (o[0], o[1]),
            Shape::Square,
            0.3 * scale,
            OBSTACLE,
            "obstacle",
        );
    }
    let mut points = 0;
    // Names are placed after the lines, each where it overprints no name
    // placed before it: the goal's and the objects' first, then the robots'.
    let mut names: Vec<((f64, f64), String)> = Vec::new();
    for (name, own, truth) in &trails {
        let verdict = r
            .robots
            .get(*name)
            .map_or(RobotVerdict::Unobserved, |v| v.verdict);
        p.polyline(truth, Stroke::Truth, TRUTH);
        p.polyline(own, Stroke::Trail, robot_color(verdict));
        points += own.len() + truth.len();
        if let Some(&at) = own
            .iter()
            .rev()
            .find(|(x, y)| x.is_finite() && y.is_finite())
        {
            p.marker(
                at,
                Shape::Circle,
                4.5,
                robot_color(verdict),
                &format!("{name}: {}", verdict.as_str()),
            );
            names.push((at, name.to_string()));
        }
    }
    let [gx, gy] = mission.model.goal;
    p.marker((gx, gy), Shape::Cross, 7.0, GOAL, "goal");
    let mut placed = Labels::default();
    placed.place(&mut p, (gx, gy), 9.0, "goal");
    for o in input.truth.into_iter().flat_map(|t| &t.objects) {
        let at = (o.position[0], o.position[1]);
        let name = format!("{} (true)", o.name);
        p.marker(at, Shape::Circle, 7.0, OBJECT, &name);
        placed.place(&mut p, at, 9.0, &name);
    }
    // Top to bottom, so that a crowd of robots fans out downwards.
    names.sort_by(|a, b| b.0 .1.total_cmp(&a.0 .1));
    for (at, name) in &names {
        placed.place(&mut p, *at, 6.0, name);
    }
    for e in &r.object_estimates {
        p.marker(
            (e.x, e.y),
            Shape::Diamond,
            4.0,
            ESTIMATE,
            &format!(
                "{}'s estimate from {}'s signature at {:.1} s: ({:.2}, {:.2})",
                e.observer, e.source, e.t_s, e.x, e.y
            ),
        );
    }
    let mut legend: Vec<(Swatch, String)> = ROBOT_VERDICTS
        .iter()
        .filter(|v| r.robots.values().any(|rr| rr.verdict == **v))
        .map(|&v| {
            (
                Swatch::Line(Stroke::Trail, robot_color(v)),
                format!("trail: {}", v.as_str()),
            )
        })
        .collect();
    legend.push((
        Swatch::Line(Stroke::Truth, TRUTH),
        "true path (dashed)".into(),
    ));
    legend.push((Swatch::Fill(OBSTACLE), "obstacle".into()));
    legend.push((Swatch::Fill(GOAL), "goal".into()));
    if input.truth.is_some_and(|t| !t.objects.is_empty()) {
        legend.push((Swatch::Fill(OBJECT), "object (true)".into()));
    }
    if !r.object_estimates.is_empty() {
        legend.push((
            Swatch::Fill(ESTIMATE),
            format!("object estimates ({})", r.object_estimates.len()),
        ));
    }
    Figure {
        name: "map".into(),
        plot: Some(p),
        caption: "map: each robot's trail coloured by its final verdict".into(),
        legend,
        points,
    }
}

/// The names placed on the map so far, as pixel boxes.
#[derive(Default)]
struct Labels {
    boxes: Vec<[f64; 4]>,
}

impl Labels {
    /// Places `text` (set as [`Text::Label`]) beside the marker at `at`,
    /// `gap` px from its centre: to the right, else below, above, to the
    /// left, else further down, in the first place where it overprints no
    /// name placed before and stays in the frame; where there is none, to
    /// the right.
    fn place(&mut self, p: &mut Plot, at: (f64, f64), gap: f64, text: &str) {
        let size = Text::Label.look().size;
        // Bold sans-serif: about 0.62 em a character.
        let (w, h) = (0.62 * size * text.chars().count() as f64, size);
        let (cx, cy) = (p.px(at.0), p.py(at.1));
        // Baseline offsets from the marker's centre.
        let candidates = [
            (gap, h * 0.35),
            (gap, h + gap * 0.5),
            (gap, -gap * 0.6),
            (-gap - w, h * 0.35),
            (gap, 2.0 * h + gap * 0.5),
            (-gap - w, h + gap * 0.5),
            (-gap - w, -gap * 0.6),
            (gap, 3.0 * h + gap * 0.5),
        ];
        let fits = |&(dx, dy): &(f64, f64)| {
            let b = [cx + dx, cy + dy - h, cx + dx + w, cy + dy + 2.0];
            let inside = b[0] >= 0.0 && b[2] <= p.w && b[1] >= 0.0 && b[3] <= p.h;
            let free = self
                .boxes
                .iter()
                .all(|o| b[2] <= o[0] || b[0] >= o[2] || b[3] <= o[1] || b[1] >= o[3]);
            inside && free
        };
        let k = candidates.iter().position(fits).unwrap_or(0);
        let (dx, dy) = candidates[k];
        let b = [cx + dx, cy + dy - h, cx + dx + w, cy + dy + 2.0];
        self.boxes.push(b);
        if k > 0 {
            // Away from its marker: a line to the nearest point of the name.
            let to = (cx.clamp(b[0], b[2]), cy.clamp(b[1] + 2.0, b[3] - 2.0));
            p.leader(at, to);
        }
        p.label(at, (dx, dy), Text::Label, text);
    }
}

/// Every pair with a verdict change: its verdict over time, one lane each,
/// by subject then observer, and how many lanes; none when no verdict
/// changed.
pub(super) fn timeline(input: &HtmlInput<'_>) -> Option<(Figure, usize)> {
    let r = input.report;
    let mut pairs: BTreeMap<(RobotId, RobotId, &str, &str), Vec<&EventReport>> = BTreeMap::new();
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
    if pairs.is_empty() {
        return None;
    }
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
                p.rect(
                    (from, lo),
                    (to, hi),
                    lane_color(verdict),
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
        p.label_px(
            (144.0, y),
            Anchor::End,
            Text::Lane,
            &format!("{observer} → {subject}"),
        );
    }
    let figure = Figure {
        name: "timeline".into(),
        plot: Some(p),
        caption: format!(
            "verdict timeline of the {} pairs (observer → subject) whose verdict changed",
            pairs.len()
        ),
        legend: VERDICTS
            .iter()
            .map(|&v| (Swatch::Fill(lane_color(v)), v.as_str().to_string()))
            .collect(),
        points: 0,
    };
    Some((figure, pairs.len()))
}

fn lane_color(v: Verdict) -> &'static str {
    if v == Verdict::Trusted {
        TRUSTED_LANE
    } else {
        verdict_color(v)
    }
}

/// Per accusation (a move out of trusted on an alarm rate), the alarm rate
/// that crossed against its bounds, the event marked.
pub(super) fn alarm_rates(input: &HtmlInput<'_>) -> Vec<Figure> {
    let setup = input.setup;
    let [lo_name, hi_name] = bound_names(input);
    let mut out = Vec::new();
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
        let q = ELEMENTS.iter().position(|x| x == element).unwrap_or(0);
        let plus = *sign == "+";
        let bounds = if plus {
            &setup.bounds_plus
        } else {
            &setup.bounds_minus
        };
        let sign = if plus { "+" } else { "−" };
        let caption = format!(
            "{} → {}: Â{sign} {element} = {rate:.4} left [{:.4}, {:.4}] at {:.1} s; {}",
            e.observer,
            e.subject,
            bounds.lower,
            bounds.upper,
            e.t_s,
            e.kind.as_str()
        );
        let series = pair_of(input, e).and_then(|pair| input.kept.alarm_rate(pair, plus, q));
        let mut points = 0;
        let plot = series.filter(|s| !s.is_empty()).map(|s| {
            points = s.len();
            let names = [lo_name, "E[A]", hi_name];
            small_plot(
                &s,
                span(&s),
                (bounds.lower, bounds.expected, bounds.upper),
                names,
                ALARM_RATE,
                e.t_s,
            )
        });
        let bounds_name = if input.setup.bounds_source == "paper" {
            format!("{lo_name}, {hi_name}")
        } else {
            "bounds (budget quantiles)".into()
        };
        out.push(Figure {
            name: format!("alarm_{}_{}", e.observer, e.subject),
            plot,
            caption,
            legend: small_legend(
                ALARM_RATE,
                format!("Â{sign} {element}"),
                bounds_name,
                "E[A]",
                e.kind.as_str(),
            ),
            points,
        });
    }
    out
}

/// Per recognised signature, the switch rate against `Psi-`, `Psi+`.
pub(super) fn switch_rates(input: &HtmlInput<'_>) -> Vec<Figure> {
    let bounds = &input.setup.switch_bounds;
    let mut out = Vec::new();
    for e in &input.report.events {
        let Evidence::Signature { rate, .. } = &e.evidence else {
            continue;
        };
        let caption = format!(
            "{} recognised {}'s signature at {:.1} s: Ĥ = {rate:.3} in Ψ [{:.3}, {:.3}]",
            e.observer, e.subject, e.t_s, bounds.lower, bounds.upper
        );
        let series = pair_of(input, e)
            .and_then(|pair| input.kept.switch_rate(pair))
            .unwrap_or_default();
        let finite: Points = series
            .iter()
            .copied()
            .filter(|(_, v)| v.is_finite())
            .collect();
        let mut points = 0;
        let plot = (!finite.is_empty()).then(|| {
            let (t0, t1) = span(&finite);
            let pad = 0.1 * (t1 - t0).max(1.0);
            let (t0, t1) = (t0 - pad, t1.max(e.t_s) + pad);
            let visible: Points = series
                .iter()
                .copied()
                .filter(|&(t, _)| t >= t0 && t <= t1)
                .collect();
            points = visible.len();
            let b = (bounds.lower, bounds.expected, bounds.upper);
            small_plot(
                &visible,
                (t0, t1),
                b,
                ["Ψ−", "E[H]", "Ψ+"],
                SWITCH_RATE,
                e.t_s,
            )
        });
        out.push(Figure {
            name: format!("switch_{}_{}", e.observer, e.subject),
            plot,
            caption,
            legend: small_legend(
                SWITCH_RATE,
                "Ĥ".into(),
                "Ψ−, Ψ+".into(),
                "E[H]",
                "recognised",
            ),
            points,
        });
    }
    out
}

/// A small plot of `line` (in `color`) over `t` against its bounds `(lower,
/// expected, upper)`, named `names` in the same order, the event at
/// `event_s` marked.
fn small_plot(
    line: &[(f64, f64)],
    t: (f64, f64),
    (lower, expected, upper): (f64, f64, f64),
    [lo_name, expected_name, hi_name]: [&str; 3],
    color: &'static str,
    event_s: f64,
) -> Plot {
    let (y0, y1) = value_range(line);
    let y = (y0.min(lower).min(0.0), y1.max(upper) * 1.08);
    let mut p = Plot::new(380.0, 170.0, t, y);
    p.axes("mission time (s)", true);
    p.hline(lower, Stroke::Bound, lo_name);
    p.hline(upper, Stroke::Bound, hi_name);
    p.hline(expected, Stroke::Expected, expected_name);
    p.polyline(line, Stroke::Series, color);
    p.vline(event_s, Stroke::Event, &format!("{event_s:.1} s"));
    p
}

/// A small plot's legend: its line, its bounds, what is expected, the event.
fn small_legend(
    color: &'static str,
    line: String,
    bounds: String,
    expected: &str,
    event: &str,
) -> Vec<(Swatch, String)> {
    vec![
        (Swatch::Line(Stroke::Series, color), line),
        (Swatch::Line(Stroke::Bound, Stroke::Bound.color()), bounds),
        (
            Swatch::Line(Stroke::Expected, Stroke::Expected.color()),
            expected.to_string(),
        ),
        (
            Swatch::Line(Stroke::Event, Stroke::Event.color()),
            event.to_string(),
        ),
    ]
}

/// The ids of an event's pair, when both robots are known.
fn pair_of(input: &HtmlInput<'_>, e: &EventReport) -> Option<(RobotId, RobotId)> {
    Some((
        input.robots.get(&e.observer)?,
        input.robots.get(&e.subject)?,
    ))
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
