//! The sweep drawn for the Rerun viewer (`tune --rrd`). The trade-off is a
//! 2D view, whose scene has no axes of its own: the plot is drawn into a box
//! of [`BOX_W`] x [`BOX_H`] scene units with its axes, ticks and titles as
//! lines and labels. The distributions are bar charts, whose view has
//! numeric axes: the histogram in percent of the samples per bar, and each
//! bound a thin bar taller than the histogram. The first view puts the
//! trade-off and this key across the top and the distributions in two rows
//! below.
//!
//!
//! | path | archetype | what |
//! |---|---|---|
//! | `tradeoff/axes` | LineStrips2D + Points2D (static) | axes, ticks, tick values, axis titles |
//! | `tradeoff/axes/margin` | Points2D (static) | two invisible points that keep labels in the view |
//! | `tradeoff/settings` | Points2D (static) | one point per setting; Pareto front orange, others grey |
//! | `tradeoff/labels` | Points2D (static) | the settings' values, one label per place |
//! | `tradeoff/front` | LineStrips2D (static) | the Pareto front, in order of false isolations |
//! | `tradeoff/worst` | LineStrips2D (static) | from the median to the worst detection delay |
//! | `tradeoff/defaults` | Ellipses2D (static) | a ring around the mission's defaults |
//! | `tradeoff/budget` | LineStrips2D + Points2D (static) | the promised false-isolation rate, when every setting has the same |
//! | `alarm_rates/<k>/nominal_pairs` | BarChart (static) | % of nominal pairs' alarm rates per bar (`nominal_pairs_plus`, `_minus` when the signs' bounds differ) |
//! | `alarm_rates/<k>/bounds` | BarChart (static) | `Omega-` and `Omega+` |
//! | `alarm_rates/<k>/expected` | BarChart (static) | `E[A]` |
//! | `table` | TextDocument (static) | every row of the sweep |
//! | `legend` | TextDocument (static) | how to read the plots |

use std::path::Path;

use meshwatch_analyze::Row;
use meshwatch_ingest::AtomicFile;

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    BarChartView, Blueprint, BlueprintActivation, BlueprintPanel, Grid, Horizontal, SelectionPanel,
    Spatial2DView, Tabs, TextDocumentView, TimePanel,
};
use rerun::datatypes::Rgba32;
use rerun::{
    BarChart, Color, LineStrips2D, Points2D, Radius, RecordingStream, RecordingStreamBuilder,
    RecordingStreamError, TextDocument,
};

use super::{
    colours, columns, front, label, panels, rate_text, scoring_note, short_keys, tick_text, ticks,
    Delay, Mark, Panel, Ranges, Sweep,
};
use crate::VizError;

/// What [`draw_sweep`] wrote.
#[derive(Clone, Debug)]
pub struct SweepStats {
    /// Points in the trade-off (one per setting).
    pub settings: usize,
    /// Alarm-rate distributions drawn.
    pub distributions: usize,
    /// Entity paths written.
    pub entities: Vec<String>,
    /// Size of the `.rrd`.
    pub bytes: u64,
}

/// The trade-off's plot box, scene units.
pub(crate) const BOX_W: f32 = 160.0;
pub(crate) const BOX_H: f32 = 100.0;

const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color(Rgba32(u32::from_be_bytes([r, g, b, 255])))
}

fn colour([r, g, b]: [u8; 3]) -> Color {
    rgb(r, g, b)
}

/// Writes the sweep to the `.rrd` file `dest` (through a temporary file
/// beside it, renamed when complete).
pub fn draw_sweep(sweep: &Sweep<'_>, dest: &Path) -> Result<SweepStats, VizError> {
    let file = AtomicFile::new(dest);
    let (settings, distributions, entities) = write_rrd(sweep, file.path(), dest)?;
    Ok(SweepStats {
        settings,
        distributions,
        entities,
        bytes: file.commit()?,
    })
}

fn write_rrd(
    sweep: &Sweep<'_>,
    tmp: &Path,
    dest: &Path,
) -> Result<(usize, usize, Vec<String>), VizError> {
    let rec = RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_name(sweep.name)
        .enabled(true)
        .save(tmp)
        .map_err(|e| match e {
            RecordingStreamError::FileSink(source) => VizError::Io {
                what: format!("writing {}", dest.display()),
                source: std::io::Error::other(source.to_string()),
            },
            e => e.into(),
        })?;
    let mut out = Statics {
        rec: &rec,
        entities: Vec::new(),
    };
    let panels = panels(sweep);
    tradeoff(&mut out, sweep)?;
    for (k, p) in panels.iter().enumerate() {
        distribution(&mut out, k, p)?;
    }
    out.log("table", &TextDocument::from_markdown(table(sweep)))?;
    out.log(
        "legend",
        &TextDocument::from_markdown(legend(sweep, &panels)),
    )?;
    layout(sweep, &panels).send(&rec, BlueprintActivation::default())?;
    rec.flush_blocking().map_err(|e| VizError::Flush {
        sink: dest.display().to_string(),
        message: e.to_string(),
    })?;
    let entities = out.entities;
    // Dropping the last handle closes the file sink: it writes its footer.
    drop(rec);
    Ok((sweep.rows.len(), panels.len(), entities))
}

/// The application id of sweep recordings: apart from the analyses', so
/// that the viewer keeps a blueprint for each.
pub(crate) const APPLICATION_ID: &str = "meshwatch_tune";

/// Static entities logged, in order.
struct Statics<'a> {
    rec: &'a RecordingStream,
    entities: Vec<String>,
}

impl Statics<'_> {
    fn log(&mut self, path: &str, what: &impl rerun::AsComponents) -> Result<(), VizError> {
        self.rec.log_static(path, what)?;
        if !self.entities.iter().any(|e| e == path) {
            self.entities.push(path.to_string());
        }
        Ok(())
    }
}

/// Data to a plot's scene, a box of [`BOX_W`] x [`BOX_H`]: x right, y up
/// (the 2D view's y is down).
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn at(&self, x: f64, y: f64) -> [f32; 2] {
        let (x0, x1) = self.x;
        let (y0, y1) = self.y;
        [
            ((x - x0) / (x1 - x0)) as f32 * BOX_W,
            -((y - y0) / (y1 - y0)) as f32 * BOX_H,
        ]
    }
}

/// Tick length, scene units.
const TICK: f32 = 1.5;

/// The axes of `frame` at `path`: lines, ticks, tick values and titles,
/// the y axis's above it, centred at `y_title_x`; `extra_y` are further
/// labelled ticks on the y axis (a "missed" row). An invisible point on
/// each side keeps labels that stick out of the box inside the view, which
/// fits its scene to what is drawn, not to the labels.
fn axes(
    out: &mut Statics<'_>,
    path: &str,
    frame: &Frame,
    (xt, yt): (&[f64], &[f64]),
    (x_title, y_title, y_title_x): (&str, &str, f32),
    extra_y: &[(f64, &str)],
) -> Result<(), VizError> {
    let (x0, x1) = frame.x;
    let (y0, y1) = frame.y;
    let mut strips: Vec<Vec<[f32; 2]>> = vec![
        vec![frame.at(x0, y0), frame.at(x1, y0)],
        vec![frame.at(x0, y0), frame.at(x0, y1)],
    ];
    let mut at: Vec<[f32; 2]> = Vec::new();
    let mut text: Vec<String> = Vec::new();
    for &v in xt {
        let [x, y] = frame.at(v, y0);
        strips.push(vec![[x, y], [x, y + TICK]]);
        at.push([x, y + 3.0 * TICK]);
        text.push(tick_text(v, xt));
    }
    let ys = yt
        .iter()
        .map(|&v| (v, tick_text(v, yt)))
        .chain(extra_y.iter().map(|(v, t)| (*v, t.to_string())));
    for (v, t) in ys {
        let [x, y] = frame.at(x0, v);
        strips.push(vec![[x - TICK, y], [x, y]]);
        at.push([x - 6.0 * TICK, y]);
        text.push(t);
    }
    at.push([BOX_W / 2.0, 10.0 * TICK]);
    text.push(x_title.to_string());
    at.push([y_title_x, -BOX_H - 5.0 * TICK]);
    text.push(y_title.to_string());
    let axis = colour(colours::AXIS);
    out.log(
        &format!("{path}/margin"),
        &Points2D::new([[-0.1 * BOX_W, -BOX_H / 2.0], [1.15 * BOX_W, -BOX_H / 2.0]])
            .with_radii([Radius::new_ui_points(0.0)])
            .with_colors([Color(Rgba32(0))]),
    )?;
    out.log(
        path,
        &LineStrips2D::new(strips)
            .with_colors([axis])
            .with_radii([Radius::new_ui_points(0.75)]),
    )?;
    out.log(
        path,
        &Points2D::new(at)
            .with_radii([Radius::new_ui_points(0.0)])
            .with_colors([axis])
            .with_labels(text)
            .with_show_labels(true),
    )
}

/// Labels with their places: settings drawn at one place share one label.
fn merged_labels(places: &[[f32; 2]], labels: &[String]) -> (Vec<[f32; 2]>, Vec<String>) {
    let mut out: Vec<([f32; 2], String)> = Vec::new();
    for (p, l) in places.iter().zip(labels) {
        match out
            .iter_mut()
            .find(|(q, _)| (q[0] - p[0]).abs() < 0.5 && (q[1] - p[1]).abs() < 0.5)
        {
            Some((_, text)) => {
                text.push_str(" / ");
                text.push_str(l);
            }
            None => out.push((*p, l.clone())),
        }
    }
    out.into_iter().unzip()
}

fn tradeoff(out: &mut Statics<'_>, sweep: &Sweep<'_>) -> Result<(), VizError> {
    // A setting with no scored log has no point to place.
    let scored: Vec<Row> = sweep
        .rows
        .iter()
        .filter(|r| r.scored_logs > 0)
        .cloned()
        .collect();
    let rows = &scored[..];
    let r = Ranges::of(rows);
    let frame = Frame { x: r.x, y: r.y };
    let thin = Radius::new_ui_points(0.75);
    let missed = rows
        .iter()
        .any(|row| Delay::of(row.median_detection_delay_s) == Delay::Missed);
    let extra: Vec<(f64, &str)> = if missed {
        vec![(r.missed_y, "missed")]
    } else {
        Vec::new()
    };
    axes(
        out,
        "tradeoff/axes",
        &frame,
        (&ticks(r.x.0, r.x.1, 6), &ticks(r.y.0, r.finite_top, 6)),
        (
            "false isolations per pair-hour (honest pairs) →",
            "↑ median detection delay, s (first isolation after the attack's onset)",
            0.3 * BOX_W,
        ),
        &extra,
    )?;
    if let Some(b) = r.budget {
        out.log(
            "tradeoff/budget",
            &LineStrips2D::new([vec![frame.at(b, r.y.0), frame.at(b, r.y.1)]])
                .with_colors([colour(colours::BOUND)])
                .with_radii([thin]),
        )?;
        out.log(
            "tradeoff/budget",
            &Points2D::new([frame.at(b, r.y.1)])
                .with_radii([Radius::new_ui_points(0.0)])
                .with_colors([colour(colours::BOUND)])
                .with_labels([format!("promised: {} per pair-hour", rate_text(b))])
                .with_show_labels(true),
        )?;
    }
    let place = |row: &Row| {
        let (x, y) = r.point(row);
        frame.at(x, y)
    };

    // Whiskers to the worst delay.
    let whiskers: Vec<Vec<[f32; 2]>> = rows
        .iter()
        .filter_map(|row| {
            let (x, y) = r.point(row);
            let w = row.worst_detection_delay_s.filter(|w| w.is_finite())?;
            (Delay::of(row.median_detection_delay_s) != Delay::Missed && w > y)
                .then(|| vec![frame.at(x, y), frame.at(x, w)])
        })
        .collect();
    if !whiskers.is_empty() {
        out.log(
            "tradeoff/worst",
            &LineStrips2D::new(whiskers)
                .with_colors([rgb(190, 190, 200)])
                .with_radii([thin])
                .with_draw_order(10.0),
        )?;
    }

    // The front, joined in order of false isolations.
    let f = front(rows);
    if f.len() > 1 {
        out.log(
            "tradeoff/front",
            &LineStrips2D::new([f.iter().map(|&i| place(&rows[i])).collect::<Vec<_>>()])
                .with_colors([colour(colours::FRONT)])
                .with_radii([Radius::new_ui_points(1.5)])
                .with_draw_order(20.0),
        )?;
    }

    // The defaults, ringed.
    let defaults: Vec<[f32; 2]> = rows
        .iter()
        .filter(|row| sweep.defaults.contains(&row.setting))
        .map(place)
        .collect();
    if !defaults.is_empty() {
        out.log(
            "tradeoff/defaults",
            &rerun::Ellipses2D::from_centers_and_half_sizes(
                defaults.iter().copied(),
                std::iter::repeat_n([3.0, 3.0], defaults.len()),
            )
            .with_colors([colour(colours::DEFAULTS)])
            .with_line_radii([Radius::new_ui_points(1.5)])
            .with_draw_order(25.0),
        )?;
    }

    let positions: Vec<[f32; 2]> = rows.iter().map(place).collect();
    let colors: Vec<Color> = rows
        .iter()
        .map(|row| {
            colour(if row.pareto {
                colours::FRONT
            } else {
                colours::DOMINATED
            })
        })
        .collect();
    let radii: Vec<Radius> = rows
        .iter()
        .map(|row| Radius::new_ui_points(if row.pareto { 5.5 } else { 4.5 }))
        .collect();
    out.log(
        "tradeoff/settings",
        &Points2D::new(positions.iter().copied())
            .with_colors(colors)
            .with_radii(radii)
            .with_draw_order(30.0),
    )?;
    // The values alone, in the order the view's title gives the keys: the
    // viewer places labels itself, and short ones overprint less.
    let labels: Vec<String> = rows
        .iter()
        .map(|row| row.setting.values().cloned().collect::<Vec<_>>().join(", "))
        .collect();
    let (at, text) = merged_labels(&positions, &labels);
    out.log(
        "tradeoff/labels",
        &Points2D::new(at)
            .with_radii([Radius::new_ui_points(0.0)])
            .with_colors([rgb(200, 200, 200)])
            .with_labels(text)
            .with_show_labels(true)
            .with_draw_order(40.0),
    )
}

fn distribution(out: &mut Statics<'_>, k: usize, p: &Panel<'_>) -> Result<(), VizError> {
    let b = &p.bars;
    let base = format!("alarm_rates/{k}");
    let centres: Vec<f64> = (0..b.series.first().map_or(0, |s| s.1.len()))
        .map(|i| b.x0 + (i as f64 + 0.5) * b.width)
        .collect();
    for (s, (_, shares)) in b.series.iter().enumerate() {
        let path = if b.series.len() == 1 {
            format!("{base}/nominal_pairs")
        } else {
            format!(
                "{base}/nominal_pairs_{}",
                if s == 0 { "plus" } else { "minus" }
            )
        };
        out.log(
            &path,
            &BarChart::new(shares.clone())
                .with_abscissa(centres.clone())
                .with_widths(std::iter::repeat_n(b.width as f32, shares.len()))
                .with_color(colour(colours::RATES[s % 2])),
        )?;
    }
    // A bound is a bar a sliver wide, taller than the histogram so that the
    // view's legend (top right) leaves the histogram's peak in sight.
    let top = (b.peak() * 1.6).max(1.0);
    let sliver = ((b.range.1 - b.range.0) * 0.006) as f32;
    for (leaf, wanted, c) in [
        (
            "bounds",
            [Mark::Lower, Mark::Upper].as_slice(),
            colours::BOUND,
        ),
        ("expected", [Mark::Expected].as_slice(), colours::EXPECTED),
    ] {
        let xs: Vec<f64> = b
            .marks
            .iter()
            .filter(|(_, m)| wanted.contains(m))
            .map(|(v, _)| *v)
            .collect();
        if xs.is_empty() {
            continue;
        }
        out.log(
            &format!("{base}/{leaf}"),
            &BarChart::new(vec![top; xs.len()])
                .with_abscissa(xs.clone())
                .with_widths(std::iter::repeat_n(sliver, xs.len()))
                .with_color(colour(c)),
        )?;
    }
    Ok(())
}

/// The title of a distribution's view: the setting first (a narrow view
/// cuts the end), then the bounds and the share outside them.
fn panel_title(p: &Panel<'_>) -> String {
    let marks: Vec<String> = [Mark::Lower, Mark::Upper]
        .iter()
        .filter_map(|m| p.bars.marks.iter().find(|(_, o)| o == m))
        .map(|(v, m)| format!("{} {v:.4}", m.text()))
        .collect();
    format!(
        "{}: {}, {:.2}% outside · y % of samples, x alarm rate",
        p.title,
        marks.join(" "),
        100.0 * p.bars.outside
    )
}

/// Columns of the first view's grid of `n` distributions, under the
/// trade-off: two rows, at most five columns.
fn first_view_columns(n: usize) -> u32 {
    n.div_ceil(2).clamp(1, 5) as u32
}

fn layout(sweep: &Sweep<'_>, panels: &[Panel<'_>]) -> Blueprint {
    let n_logs = sweep.rows.first().map_or(0, |r| r.logs);
    let keys = short_keys(sweep.rows);
    let tradeoff = Spatial2DView::new(format!(
        "Trade-off, {} settings x {n_logs} logs: delay against false isolations (points labelled {})",
        sweep.rows.len(),
        keys.values().cloned().collect::<Vec<_>>().join(", ")
    ))
    .with_origin("/tradeoff");
    let views = |panels: &[Panel<'_>]| -> Vec<rerun::blueprint::ContainerLike> {
        panels
            .iter()
            .enumerate()
            .map(|(k, p)| {
                BarChartView::new(panel_title(p))
                    .with_origin(format!("/alarm_rates/{k}"))
                    .into()
            })
            .collect()
    };
    let grid = Grid::new(views(panels))
        .with_name("Alarm rates of nominal pairs against their bounds")
        .with_grid_columns(first_view_columns(panels.len()));
    let documents = Tabs::new([
        TextDocumentView::new("How to read this")
            .with_origin("/legend")
            .into(),
        TextDocumentView::new("Every setting")
            .with_origin("/table")
            .into(),
    ]);
    let top = Horizontal::new([tradeoff.into(), documents.into()]).with_column_shares([0.64, 0.36]);
    let overview = rerun::blueprint::Vertical::new([top.into(), grid.into()])
        .with_name("Sweep")
        .with_row_shares([0.52, 0.48]);
    let full = Grid::new(views(panels))
        .with_name("Alarm rates, larger")
        .with_grid_columns(columns(panels.len()) as u32);
    Blueprint::new(Tabs::new([overview.into(), full.into()]))
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
        .with_time_panel(TimePanel::new().with_state(PanelState::Hidden))
}

/// Every row as a markdown table, front first as the CLI sorts them.
fn table(sweep: &Sweep<'_>) -> String {
    let keys = short_keys(sweep.rows);
    let opt = |v: Option<f64>| match v {
        Some(v) if v.is_finite() => format!("{v:.1}"),
        Some(_) => "missed".into(),
        None => "-".into(),
    };
    let mut o = String::from(
        "| setting | front | detected | missed | false isol. | per pair-hour | median delay, s | worst, s | outside bounds | signature, s | object error, m |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in sweep.rows {
        let default = if sweep.defaults.contains(&r.setting) {
            " (defaults)"
        } else {
            ""
        };
        o.push_str(&format!(
            "| {}{default} | {} | {}/{} | {} | {} | {:.3} | {} | {} | {:.4}% | {} | {} |\n",
            label(&keys, &r.setting),
            if r.pareto { "yes" } else { "" },
            r.detected,
            r.attacked,
            r.missed,
            r.false_isolations,
            r.false_isolations_per_pair_hour,
            opt(r.median_detection_delay_s),
            opt(r.worst_detection_delay_s),
            100.0 * r.time_outside_bounds,
            opt(r.signature_delay_s),
            opt(r.object_error_m),
        ));
    }
    o
}

fn legend(sweep: &Sweep<'_>, panels: &[Panel<'_>]) -> String {
    let shown = if panels.len() == sweep.rates.len() {
        "every setting".to_string()
    } else {
        format!(
            "{} of {} settings: the Pareto front's and the defaults'",
            panels.len(),
            sweep.rates.len()
        )
    };
    let note =
        scoring_note(sweep.rows).map_or(String::new(), |n| format!("**Not scored**: {n}.\n\n"));
    format!(
        "\
## {name}

{note}**Trade-off** (top left): one point per setting, labelled by its values in the order the view's \
title names the keys (settings at one place share a label). x: false isolations (an honest robot \
moved out of trusted by a teammate that is not attacked) per pair-hour of honest pairs; y: the median over attacked robots and logs of the \
first isolation after the attack's onset, s. **Orange**, joined: the Pareto front (no other setting \
is at least as good on both and better on one). **Grey**: dominated. **Blue ring**: the mission's \
defaults. **Thin grey line** above a point: up to the worst detection delay. **Red line**: the \
false-isolation rate the bounds promise. A setting whose median attack was missed sits on the row \
*missed*.

**Alarm rates** (below, {shown}): the empirical distribution of the windowed alarm rates `A_hat` \
(eq:MRE_algorithm) of nominal pairs (neither robot attacked), each pair's first `3 ell` samples left \
out; y: percent of the samples per bar, x: the alarm rate. **Red bars**: the bounds `Omega-`, \
`Omega+`; **grey**: `E[A]`. A view's title gives the setting, the bounds and the share of the \
rates outside them. The tab *Alarm rates, larger* has the same views, larger.
",
        name = sweep.name
    )
}
