//! The detectors of every pair, as series (section III): the CUSIGN alarm
//! rates against their bounds (Corollary cor:CUSIGN_bounds), the test
//! variables against `tau`, the residuals, the sign-switch rate against
//! `[Psi-, Psi+]` (eq:Signature_detect), and two state lanes per pair: its
//! verdict, and whether every alarm rate is inside its bounds. Everything is
//! sent in bulk with `send_columns`, a piece of the log at a time
//! ([`piece`], with what is kept between pieces in a [`PairCarry`]), so a
//! long log is drawn without holding its series; [`finish`] adds what
//! needs the whole span.

use meshwatch_analyze::AlarmBounds;
use std::collections::BTreeMap;

use meshwatch_analyze::{PairSeries, RobotTable};
use meshwatch_analyze::{RobotId, Transition, Verdict, ELEMENTS};
use rerun::{Clear, Scalars, SeriesLines, SeriesPoints, StateChange, StateConfiguration};

use crate::palette;
use crate::{Ctx, Out, VizError};

/// Dots of a bound line, one per this many seconds.
const BOUND_DOT_S: f64 = 2.0;

pub(crate) fn pair_path(robots: &RobotTable, observer: RobotId, subject: RobotId) -> String {
    format!(
        "detectors/{}/{}",
        robots.name(observer),
        robots.name(subject)
    )
}

/// What the drawing keeps of one pair between the pieces of its series.
#[derive(Clone, Debug, Default)]
pub(crate) struct PairCarry {
    /// Stamps of the pair's first and latest samples.
    span: Option<(f64, f64)>,
    /// Runs of the sign-switch detector closed so far, and the one open.
    runs: Vec<(f64, f64)>,
    open_run: Option<(f64, f64)>,
    /// Whether every alarm rate was inside its bounds at the latest sample.
    inside: Option<bool>,
}

impl PairCarry {
    /// Stamp of the pair's first sample, once one was sent.
    pub(crate) fn first_sample(&self) -> Option<f64> {
        self.span.map(|(t0, _)| t0)
    }
}

/// Every pair's carry.
pub(crate) type Carry = BTreeMap<(RobotId, RobotId), PairCarry>;

/// Sends a piece of one pair's series: the samples after every piece sent
/// before for that pair. `carry` is what was kept of those, and becomes what
/// is kept with this piece.
pub(crate) fn piece(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    carry: &mut PairCarry,
    s: &PairSeries,
    residuals: bool,
) -> Result<(), VizError> {
    if s.t_s.is_empty() {
        return Ok(());
    }
    if carry.span.is_none() {
        styles(out, ctx, s.observer, s.subject, residuals)?;
    }
    pair(out, ctx, carry, s, residuals)?;
    let n = s.t_s.len();
    carry.span = Some((carry.span.map_or(s.t_s[0], |(t0, _)| t0), s.t_s[n - 1]));
    Ok(())
}

/// Once every piece is sent: the bounds over each pair's span, and each
/// pair's verdict lane (also for pairs whose verdict changed without a
/// recorded series).
pub(crate) fn finish(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    carry: &Carry,
    transitions: &[Transition],
) -> Result<(), VizError> {
    for (&(i, j), c) in carry {
        let Some(span) = c.span else { continue };
        pair_bounds(out, ctx, i, j, c, span)?;
    }
    let mut lanes: Vec<(RobotId, RobotId)> = carry.keys().copied().collect();
    lanes.extend(transitions.iter().map(|t| (t.observer, t.subject)));
    lanes.sort_unstable();
    lanes.dedup();
    for (i, j) in lanes {
        let start = carry.get(&(i, j)).and_then(|c| c.span).map(|(t0, _)| t0);
        verdict_lane(out, ctx, transitions, i, j, start)?;
    }
    Ok(())
}

/// One row of `width` values per sample, flattened.
fn rows<const W: usize>(n: usize, value: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    (0..n)
        .flat_map(|k| (0..W).map(move |c| (k, c)))
        .map(|(k, c)| value(k, c))
        .collect()
}

fn scalars(
    out: &mut Out<'_>,
    path: &str,
    t_s: &[f64],
    width: usize,
    values: Vec<f64>,
) -> Result<(), VizError> {
    out.columns(
        path,
        t_s,
        Scalars::new(values).columns(std::iter::repeat_n(width, t_s.len()))?,
    )
}

/// Breaks the lines of the series at `path` at `t_s` (a flat Clear: the
/// plot draws a discontinuity there).
fn breaks(out: &mut Out<'_>, path: &str, t_s: &[f64]) -> Result<(), VizError> {
    out.columns(
        path,
        t_s,
        Clear::update_fields()
            .with_many_is_recursive(std::iter::repeat_n(false, t_s.len()))
            .columns_of_unit_batches()?,
    )
}

/// At most this many dots per bound line and span.
const MAX_BOUND_DOTS: usize = 20_000;

/// The dots of constant lines at `levels` over `[t0, t1]`.
fn bound_lines(
    out: &mut Out<'_>,
    path: &str,
    names: &[&str],
    levels: &[f64],
    colors: &[rerun::Color],
    spans: &[(f64, f64)],
) -> Result<(), VizError> {
    out.fixed(
        path,
        &SeriesPoints::new()
            .with_names(names.iter().copied())
            .with_colors(colors.iter().copied())
            .with_markers(std::iter::repeat_n(
                rerun::components::MarkerShape::Circle,
                names.len(),
            ))
            .with_marker_sizes(std::iter::repeat_n(1.2, names.len())),
    )?;
    let mut t_s = Vec::new();
    for &(t0, t1) in spans {
        // One dot every BOUND_DOT_S, spaced out over a span so long that
        // more would be a cost without a view (a log of days).
        let step = BOUND_DOT_S.max((t1 - t0) / MAX_BOUND_DOTS as f64);
        let dots = ((t1 - t0) / step).floor().clamp(0.0, MAX_BOUND_DOTS as f64) as usize;
        t_s.extend((0..=dots).map(|k| t0 + k as f64 * step));
        if t1 > t0 + dots as f64 * step + 1e-9 {
            t_s.push(t1);
        }
    }
    let values = t_s.iter().flat_map(|_| levels.iter().copied()).collect();
    scalars(out, path, &t_s, levels.len(), values)
}

fn bounds_levels(b: &AlarmBounds) -> [f64; 3] {
    [b.lower, b.expected, b.upper]
}

/// The names, colours and widths of a pair's series (static), sent with
/// its first piece.
fn styles(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    observer: RobotId,
    subject: RobotId,
    residuals: bool,
) -> Result<(), VizError> {
    let base = pair_path(ctx.robots, observer, subject);
    let element_colors: Vec<rerun::Color> = [true, false]
        .iter()
        .flat_map(|&plus| (0..4).map(move |q| palette::element(q, plus)))
        .collect();
    for (leaf, signs, width) in [
        ("alarm_rate", ["A+", "A-"], 1.5),
        ("test_variable", ["S+", "S-"], 1.0),
    ] {
        let names: Vec<String> = signs
            .iter()
            .flat_map(|sign| ELEMENTS.iter().map(move |e| format!("{sign} {e}")))
            .collect();
        out.fixed(
            &format!("{base}/{leaf}"),
            &SeriesLines::new()
                .with_names(names.iter().map(String::as_str))
                .with_colors(element_colors.iter().copied())
                .with_widths(std::iter::repeat_n(width, 8)),
        )?;
    }
    if residuals {
        out.fixed(
            &format!("{base}/residual"),
            &SeriesLines::new()
                .with_names(ELEMENTS.iter().map(|e| format!("r {e}")))
                .with_colors((0..4).map(|q| palette::element(q, true)))
                .with_widths(std::iter::repeat_n(1.0, 4)),
        )?;
    }
    out.fixed(
        &format!("{base}/consistency"),
        &state_config(
            &["inside bounds", "outside bounds"],
            &[palette::verdict(Verdict::Trusted), palette::BOUND],
        ),
    )
}

/// One piece of the series: alarm rates, test variables, residuals, the
/// switch rate and the consistency lane.
fn pair(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    carry: &mut PairCarry,
    s: &PairSeries,
    residuals: bool,
) -> Result<(), VizError> {
    let n = s.t_s.len();
    let setup = ctx.setup;
    let base = pair_path(ctx.robots, s.observer, s.subject);
    // Where the pair's broadcasts stopped for longer than the restart gap,
    // the lines break instead of bridging the silence (also across pieces).
    let gap = setup
        .mission
        .detector
        .restart_gap
        .max(3.0 * setup.mission.model.dt);
    let mut silences = Vec::new();
    let mut before = carry.span.map(|(_, t1)| t1);
    for &t in &s.t_s {
        if let Some(t0) = before.filter(|&t0| t - t0 > gap) {
            silences.push(t0 + setup.mission.model.dt / 4.0);
        }
        before = Some(t);
    }

    // A_hat+ and A_hat- per element.
    let path = format!("{base}/alarm_rate");
    let values = rows::<8>(n, |k, c| {
        if c < 4 {
            s.a_plus[c][k]
        } else {
            s.a_minus[c - 4][k]
        }
    });
    scalars(out, &path, &s.t_s, 8, values)?;
    breaks(out, &path, &silences)?;

    // S+ and S- per element, against tau.
    let path = format!("{base}/test_variable");
    let values = rows::<8>(n, |k, c| {
        f64::from(if c < 4 {
            s.s_plus[c][k]
        } else {
            s.s_minus[c - 4][k]
        })
    });
    scalars(out, &path, &s.t_s, 8, values)?;
    breaks(out, &path, &silences)?;

    if residuals {
        // The residuals r_ij (eq:prediction_residual).
        let path = format!("{base}/residual");
        let values = rows::<4>(n, |k, c| s.residual[c][k]);
        scalars(out, &path, &s.t_s, 4, values)?;
        breaks(out, &path, &silences)?;
    }

    switch_rate(out, ctx, &base, carry, s)?;
    consistency_lane(out, ctx, &base, carry, s)
}

/// The bound lines over a pair's span, and over its switch-rate runs.
fn pair_bounds(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    observer: RobotId,
    subject: RobotId,
    c: &PairCarry,
    span: (f64, f64),
) -> Result<(), VizError> {
    let setup = ctx.setup;
    let base = pair_path(ctx.robots, observer, subject);
    let path = format!("{base}/alarm_rate/bounds");
    let (bp, bm) = (&setup.bounds_plus, &setup.bounds_minus);
    // Corollary 2's Omega only when they are its bounds; by default they are
    // the budget's quantiles of the exact MRE distribution.
    let [lo, hi] = if setup.bounds_source == "paper" {
        ["Ω-", "Ω+"]
    } else {
        ["budget lower quantile", "budget upper quantile"]
    };
    if bp == bm {
        bound_lines(
            out,
            &path,
            &[lo, "E[A]", hi],
            &bounds_levels(bp),
            &[palette::BOUND, palette::EXPECTED, palette::BOUND],
            &[span],
        )?;
    } else {
        let levels: Vec<f64> = bounds_levels(bp)
            .into_iter()
            .chain(bounds_levels(bm))
            .collect();
        bound_lines(
            out,
            &path,
            &[
                &format!("{lo} (A+)"),
                "E[A+]",
                &format!("{hi} (A+)"),
                &format!("{lo} (A-)"),
                "E[A-]",
                &format!("{hi} (A-)"),
            ],
            &levels,
            &[
                palette::BOUND,
                palette::EXPECTED,
                palette::BOUND,
                palette::BOUND,
                palette::EXPECTED,
                palette::BOUND,
            ],
            &[span],
        )?;
    }
    let tau = f64::from(setup.mission.detector.tau);
    bound_lines(
        out,
        &format!("{base}/test_variable/threshold"),
        &["-τ", "τ"],
        &[-tau, tau],
        &[palette::BOUND, palette::BOUND],
        &[span],
    )?;
    let runs: Vec<(f64, f64)> = c.runs.iter().copied().chain(c.open_run).collect();
    if runs.is_empty() {
        return Ok(());
    }
    bound_lines(
        out,
        &format!("{base}/switch_rate/bounds"),
        &["Ψ-", "E[H]", "Ψ+"],
        &bounds_levels(&setup.switch_bounds),
        &[palette::BOUND, palette::EXPECTED, palette::BOUND],
        &runs,
    )
}

/// `H_hat` while the sign-switch detector runs, with a break (a Clear)
/// where a run ends; the runs are kept for their bounds.
fn switch_rate(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    base: &str,
    carry: &mut PairCarry,
    s: &PairSeries,
) -> Result<(), VizError> {
    let path = format!("{base}/switch_rate");
    let ran_before = carry.open_run.is_some() || !carry.runs.is_empty();
    if !ran_before && s.switch_rate.iter().any(|h| h.is_finite()) {
        out.fixed(
            &path,
            &SeriesLines::new()
                .with_names([format!("H {}", ctx.robots.name(s.subject))])
                .with_colors([palette::robot(s.subject)])
                .with_widths([2.0]),
        )?;
    }
    let mut t_s = Vec::new();
    let mut values = Vec::new();
    let mut ends = Vec::new();
    for (&t, &h) in s.t_s.iter().zip(&s.switch_rate) {
        match (h.is_finite(), carry.open_run) {
            (true, run) => {
                carry.open_run = Some((run.map_or(t, |(t0, _)| t0), t));
                t_s.push(t);
                values.push(h);
            }
            (false, Some(run)) => {
                carry.runs.push(run);
                carry.open_run = None;
                ends.push(t);
            }
            (false, None) => {}
        }
    }
    scalars(out, &path, &t_s, 1, values)?;
    breaks(out, &path, &ends)
}

fn state_config(values: &[&str], colors: &[rerun::Color]) -> StateConfiguration {
    StateConfiguration::new()
        .with_values(values.iter().copied())
        .with_labels(values.iter().copied())
        .with_colors(colors.iter().copied())
}

/// Whether every `A_hat+` and `A_hat-` is inside its bounds, as a lane: a
/// state change wherever that changes.
fn consistency_lane(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    base: &str,
    carry: &mut PairCarry,
    s: &PairSeries,
) -> Result<(), VizError> {
    let (bp, bm) = (&ctx.setup.bounds_plus, &ctx.setup.bounds_minus);
    let inside =
        |k: usize| (0..4).all(|q| bp.contains(s.a_plus[q][k]) && bm.contains(s.a_minus[q][k]));
    let mut t_s = Vec::new();
    let mut states = Vec::new();
    for k in 0..s.t_s.len() {
        let now = inside(k);
        if carry.inside != Some(now) {
            t_s.push(s.t_s[k]);
            states.push(if now {
                "inside bounds"
            } else {
                "outside bounds"
            });
            carry.inside = Some(now);
        }
    }
    out.columns(
        &format!("{base}/consistency"),
        &t_s,
        StateChange::update_fields()
            .with_state(states)
            .columns_of_unit_batches()?,
    )
}

/// The pair's verdict over time: trusted from its first residual, then
/// each transition.
fn verdict_lane(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    transitions: &[Transition],
    observer: RobotId,
    subject: RobotId,
    start: Option<f64>,
) -> Result<(), VizError> {
    let mut t_s = Vec::new();
    let mut states = Vec::new();
    if let Some(t0) = start {
        t_s.push(t0);
        states.push(Verdict::Trusted.as_str());
    }
    for t in transitions
        .iter()
        .filter(|t| (t.observer, t.subject) == (observer, subject))
    {
        if start.is_some_and(|t0| t.stamp < t0) {
            continue;
        }
        t_s.push(t.stamp);
        states.push(t.to.as_str());
    }
    let path = format!("{}/verdict", pair_path(ctx.robots, observer, subject));
    let values: Vec<&str> = palette::VERDICTS.iter().map(|v| v.as_str()).collect();
    let colors: Vec<rerun::Color> = palette::VERDICTS
        .iter()
        .map(|&v| palette::verdict(v))
        .collect();
    out.fixed(&path, &state_config(&values, &colors))?;
    out.columns(
        &path,
        &t_s,
        StateChange::update_fields()
            .with_state(states)
            .columns_of_unit_batches()?,
    )
}
