//! The detectors of every pair, as series (section III): the CUSIGN alarm
//! rates against their bounds (Corollary cor:CUSIGN_bounds), the test
//! variables against `tau`, the residuals, the sign-switch rate against
//! `[Psi-, Psi+]` (eq:Signature_detect), and two state lanes per pair: its
//! verdict, and whether every alarm rate is inside its bounds. Everything is
//! sent in bulk with `send_columns`.

use meshwatch_analyze::detect::bounds::AlarmBounds;
use meshwatch_analyze::observer::{RobotId, Verdict, ELEMENTS};
use meshwatch_analyze::replay::PairSeries;
use rerun::{Clear, Scalars, SeriesLines, SeriesPoints, StateChange, StateConfiguration};

use crate::palette;
use crate::{DrawInput, Out, VizError};

/// Dots of a bound line, one per this many seconds.
const BOUND_DOT_S: f64 = 2.0;

pub fn pair_path(input: &DrawInput<'_>, observer: RobotId, subject: RobotId) -> String {
    let r = &input.analysis.robots;
    format!("detectors/{}/{}", r.name(observer), r.name(subject))
}

pub fn draw(out: &mut Out<'_>, input: &DrawInput<'_>, residuals: bool) -> Result<(), VizError> {
    let a = input.analysis;
    for s in &a.series {
        pair(out, input, s, residuals)?;
    }
    // Pairs whose verdict changed without a recorded series still get a lane.
    let mut lanes: Vec<(RobotId, RobotId)> =
        a.series.iter().map(|s| (s.observer, s.subject)).collect();
    for t in &a.transitions {
        lanes.push((t.observer, t.subject));
    }
    lanes.sort_unstable();
    lanes.dedup();
    for (i, j) in lanes {
        let start = a
            .series
            .iter()
            .find(|s| (s.observer, s.subject) == (i, j))
            .and_then(|s| s.t_s.first().copied());
        verdict_lane(out, input, i, j, start)?;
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
        let dots = ((t1 - t0) / BOUND_DOT_S).floor().max(0.0) as usize;
        t_s.extend((0..=dots).map(|k| t0 + k as f64 * BOUND_DOT_S));
        if t1 > t0 + dots as f64 * BOUND_DOT_S + 1e-9 {
            t_s.push(t1);
        }
    }
    let values = t_s.iter().flat_map(|_| levels.iter().copied()).collect();
    scalars(out, path, &t_s, levels.len(), values)
}

fn bounds_levels(b: &AlarmBounds) -> [f64; 3] {
    [b.lower, b.expected, b.upper]
}

fn pair(
    out: &mut Out<'_>,
    input: &DrawInput<'_>,
    s: &PairSeries,
    residuals: bool,
) -> Result<(), VizError> {
    let n = s.t_s.len();
    if n == 0 {
        return Ok(());
    }
    let setup = input.setup;
    let base = pair_path(input, s.observer, s.subject);
    let span = [(s.t_s[0], s.t_s[n - 1])];
    // Where the pair's broadcasts stopped for longer than the restart gap,
    // the lines break instead of bridging the silence.
    let gap = setup
        .mission
        .detector
        .restart_gap
        .max(3.0 * setup.mission.model.dt);
    let silences: Vec<f64> = s
        .t_s
        .windows(2)
        .filter(|w| w[1] - w[0] > gap)
        .map(|w| w[0] + setup.mission.model.dt / 4.0)
        .collect();

    // A_hat+ and A_hat- per element.
    let rate_names: Vec<String> = ["A+", "A-"]
        .iter()
        .flat_map(|sign| ELEMENTS.iter().map(move |e| format!("{sign} {e}")))
        .collect();
    let rate_colors: Vec<rerun::Color> = [true, false]
        .iter()
        .flat_map(|&plus| (0..4).map(move |q| palette::element(q, plus)))
        .collect();
    let path = format!("{base}/alarm_rate");
    out.fixed(
        &path,
        &SeriesLines::new()
            .with_names(rate_names.iter().map(String::as_str))
            .with_colors(rate_colors.iter().copied())
            .with_widths(std::iter::repeat_n(1.5, 8)),
    )?;
    let values = rows::<8>(n, |k, c| {
        if c < 4 {
            s.a_plus[c][k]
        } else {
            s.a_minus[c - 4][k]
        }
    });
    scalars(out, &path, &s.t_s, 8, values)?;
    breaks(out, &path, &silences)?;
    let (bp, bm) = (&setup.bounds_plus, &setup.bounds_minus);
    if bp == bm {
        bound_lines(
            out,
            &format!("{path}/bounds"),
            &["Ω-", "E[A]", "Ω+"],
            &bounds_levels(bp),
            &[palette::BOUND, palette::EXPECTED, palette::BOUND],
            &span,
        )?;
    } else {
        let levels: Vec<f64> = bounds_levels(bp)
            .into_iter()
            .chain(bounds_levels(bm))
            .collect();
        bound_lines(
            out,
            &format!("{path}/bounds"),
            &["Ω- (A+)", "E[A+]", "Ω+ (A+)", "Ω- (A-)", "E[A-]", "Ω+ (A-)"],
            &levels,
            &[
                palette::BOUND,
                palette::EXPECTED,
                palette::BOUND,
                palette::BOUND,
                palette::EXPECTED,
                palette::BOUND,
            ],
            &span,
        )?;
    }

    // S+ and S- per element, against tau.
    let path = format!("{base}/test_variable");
    let s_names: Vec<String> = ["S+", "S-"]
        .iter()
        .flat_map(|sign| ELEMENTS.iter().map(move |e| format!("{sign} {e}")))
        .collect();
    out.fixed(
        &path,
        &SeriesLines::new()
            .with_names(s_names.iter().map(String::as_str))
            .with_colors(rate_colors.iter().copied())
            .with_widths(std::iter::repeat_n(1.0, 8)),
    )?;
    let values = rows::<8>(n, |k, c| {
        f64::from(if c < 4 {
            s.s_plus[c][k]
        } else {
            s.s_minus[c - 4][k]
        })
    });
    scalars(out, &path, &s.t_s, 8, values)?;
    breaks(out, &path, &silences)?;
    let tau = f64::from(setup.mission.detector.tau);
    bound_lines(
        out,
        &format!("{path}/threshold"),
        &["-τ", "τ"],
        &[-tau, tau],
        &[palette::BOUND, palette::BOUND],
        &span,
    )?;

    if residuals {
        // The residuals r_ij (eq:prediction_residual).
        let path = format!("{base}/residual");
        out.fixed(
            &path,
            &SeriesLines::new()
                .with_names(ELEMENTS.iter().map(|e| format!("r {e}")))
                .with_colors((0..4).map(|q| palette::element(q, true)))
                .with_widths(std::iter::repeat_n(1.0, 4)),
        )?;
        let values = rows::<4>(n, |k, c| s.residual[c][k]);
        scalars(out, &path, &s.t_s, 4, values)?;
        breaks(out, &path, &silences)?;
    }

    switch_rate(out, input, &base, s)?;
    consistency_lane(out, input, &base, s)
}

/// `H_hat` while the sign-switch detector runs, with a break (a Clear)
/// between runs, and `[Psi-, Psi+]` over the runs.
fn switch_rate(
    out: &mut Out<'_>,
    input: &DrawInput<'_>,
    base: &str,
    s: &PairSeries,
) -> Result<(), VizError> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for (k, h) in s.switch_rate.iter().enumerate() {
        match (h.is_finite(), start) {
            (true, None) => start = Some(k),
            (false, Some(k0)) => {
                runs.push((k0, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(k0) = start {
        runs.push((k0, s.switch_rate.len()));
    }
    if runs.is_empty() {
        return Ok(());
    }
    let path = format!("{base}/switch_rate");
    out.fixed(
        &path,
        &SeriesLines::new()
            .with_names([format!("H {}", input.analysis.robots.name(s.subject))])
            .with_colors([palette::robot(s.subject)])
            .with_widths([2.0]),
    )?;
    let t_s: Vec<f64> = runs
        .iter()
        .flat_map(|&(a, b)| s.t_s[a..b].iter().copied())
        .collect();
    let values: Vec<f64> = runs
        .iter()
        .flat_map(|&(a, b)| s.switch_rate[a..b].iter().copied())
        .collect();
    scalars(out, &path, &t_s, 1, values)?;
    // Where a run ends, the line breaks.
    let ends: Vec<f64> = runs
        .iter()
        .filter(|&&(_, b)| b < s.t_s.len())
        .map(|&(_, b)| s.t_s[b])
        .collect();
    breaks(out, &path, &ends)?;
    let spans: Vec<(f64, f64)> = runs
        .iter()
        .map(|&(a, b)| (s.t_s[a], s.t_s[b - 1]))
        .collect();
    let b = &input.setup.switch_bounds;
    bound_lines(
        out,
        &format!("{path}/bounds"),
        &["Ψ-", "E[H]", "Ψ+"],
        &bounds_levels(b),
        &[palette::BOUND, palette::EXPECTED, palette::BOUND],
        &spans,
    )
}

fn state_config(values: &[&str], colors: &[rerun::Color]) -> StateConfiguration {
    StateConfiguration::new()
        .with_values(values.iter().copied())
        .with_labels(values.iter().copied())
        .with_colors(colors.iter().copied())
}

/// Whether every `A_hat+` and `A_hat-` is inside its bounds, as a lane.
fn consistency_lane(
    out: &mut Out<'_>,
    input: &DrawInput<'_>,
    base: &str,
    s: &PairSeries,
) -> Result<(), VizError> {
    let (bp, bm) = (&input.setup.bounds_plus, &input.setup.bounds_minus);
    let inside =
        |k: usize| (0..4).all(|q| bp.contains(s.a_plus[q][k]) && bm.contains(s.a_minus[q][k]));
    let mut t_s = Vec::new();
    let mut states = Vec::new();
    let mut last = None;
    for k in 0..s.t_s.len() {
        let now = inside(k);
        if last != Some(now) {
            t_s.push(s.t_s[k]);
            states.push(if now {
                "inside bounds"
            } else {
                "outside bounds"
            });
            last = Some(now);
        }
    }
    let path = format!("{base}/consistency");
    out.fixed(
        &path,
        &state_config(
            &["inside bounds", "outside bounds"],
            &[palette::verdict(Verdict::Trusted), palette::BOUND],
        ),
    )?;
    out.columns(
        &path,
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
    input: &DrawInput<'_>,
    observer: RobotId,
    subject: RobotId,
    start: Option<f64>,
) -> Result<(), VizError> {
    let mut t_s = Vec::new();
    let mut states = Vec::new();
    let transitions = input
        .analysis
        .transitions
        .iter()
        .filter(|t| (t.observer, t.subject) == (observer, subject));
    if let Some(t0) = start {
        t_s.push(t0);
        states.push(Verdict::Trusted.as_str());
    }
    for t in transitions {
        if start.is_some_and(|t0| t.stamp < t0) {
            continue;
        }
        t_s.push(t.stamp);
        states.push(t.to.as_str());
    }
    let path = format!("{}/verdict", pair_path(input, observer, subject));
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
