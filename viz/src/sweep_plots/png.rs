//! `meshwatch tune --png DIR`: the plots of [`super`] as PNG
//! files for a report, drawn with `plotters`' bitmap backend. Text is set in
//! DejaVu Sans, embedded (`assets/`), by [`typeset`], so nothing depends on
//! the machine's fonts.
//!
//! - `tradeoff.png`: median detection delay against false isolations per
//!   pair-hour, one labelled point per setting, the Pareto front joined.
//! - `alarm_rates.png`: one panel per setting shown (see
//!   [`super`] for which), the histogram of nominal pairs' alarm
//!   rates against the bounds.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use meshwatch_analyze::Row;
use meshwatch_ingest::AtomicFile;

use super::{
    colours, columns, front, label, panels, rate_text, scoring_note, short_keys, Delay, Mark,
    Panel, Ranges, Sweep,
};
use crate::VizError;

pub(super) mod typeset;
use typeset::Typeset;

/// Size of `tradeoff.png`, px.
pub const TRADEOFF_SIZE: (u32, u32) = (1400, 900);
/// Size of one panel of `alarm_rates.png`, px; the file is a grid of them
/// under a title band of [`TITLE_H`].
pub(crate) const PANEL_SIZE: (u32, u32) = (620, 420);
pub(crate) const TITLE_H: u32 = 70;

/// The family name text styles carry; [`typeset`] sets every text in
/// DejaVu Sans whatever it says.
const FONT: &str = "sans-serif";

/// The size of `alarm_rates.png` for `n` panels.
pub fn alarm_rates_size(n: usize) -> (u32, u32) {
    let cols = columns(n) as u32;
    let rows = n.max(1).div_ceil(cols as usize) as u32;
    (cols * PANEL_SIZE.0, TITLE_H + rows * PANEL_SIZE.1)
}

fn rgb([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

/// A plotting error, with the file it was for.
fn failed(path: &Path) -> impl Fn(String) -> VizError + '_ {
    move |e| VizError::Io {
        what: format!("drawing {}", path.display()),
        source: std::io::Error::other(e),
    }
}

/// Writes `tradeoff.png` and `alarm_rates.png` into `dir` (made if
/// missing), each through a temporary file renamed when complete. Returns
/// their paths.
pub fn sweep_pngs(sweep: &Sweep<'_>, dir: &Path) -> Result<Vec<PathBuf>, VizError> {
    std::fs::create_dir_all(dir).map_err(|source| VizError::Io {
        what: format!("creating {}", dir.display()),
        source,
    })?;
    let mut written = Vec::new();
    for (name, draw) in [
        (
            "tradeoff.png",
            tradeoff as fn(&Sweep<'_>, &Path) -> Result<(), String>,
        ),
        ("alarm_rates.png", alarm_rates),
    ] {
        let dest = dir.join(name);
        let file = AtomicFile::new(&dest);
        draw(sweep, file.path()).map_err(failed(&dest))?;
        file.commit()?;
        written.push(dest);
    }
    Ok(written)
}

fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn tradeoff(sweep: &Sweep<'_>, path: &Path) -> Result<(), String> {
    // A setting with no scored log has no point to place.
    let scored: Vec<Row> = sweep
        .rows
        .iter()
        .filter(|r| r.scored_logs > 0)
        .cloned()
        .collect();
    let rows = &scored[..];
    let root = Typeset::new(BitMapBackend::new(path, TRADEOFF_SIZE)).into_drawing_area();
    root.fill(&WHITE).map_err(text)?;
    let r = Ranges::of(rows);
    let n_logs = sweep.rows.first().map_or(0, |r| r.logs);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            match scoring_note(sweep.rows) {
                None => format!(
                    "Detection delay against false isolations: {} settings over {n_logs} logs",
                    sweep.rows.len()
                ),
                Some(note) => format!("{} settings: {note}", sweep.rows.len()),
            },
            (
                FONT,
                if scoring_note(sweep.rows).is_some() {
                    20
                } else {
                    30
                },
            ),
        )
        .margin(24)
        .x_label_area_size(70)
        .y_label_area_size(90)
        .build_cartesian_2d(r.x.0..r.x.1, r.y.0..r.y.1)
        .map_err(text)?;
    let any_missed = rows
        .iter()
        .any(|row| Delay::of(row.median_detection_delay_s) == Delay::Missed);
    let finite_top = r.finite_top;
    chart
        .configure_mesh()
        .x_desc("false isolations per pair-hour (honest pairs)")
        .y_desc("median detection delay, s")
        .axis_desc_style((FONT, 24))
        .label_style((FONT, 18))
        .light_line_style(RGBColor(238, 238, 238))
        .y_label_formatter(&|v| {
            if *v > finite_top {
                String::new()
            } else {
                format!("{v:.1}")
            }
        })
        .draw()
        .map_err(text)?;
    let style = |c: [u8; 3]| rgb(c);
    if any_missed {
        chart
            .draw_series(DashedLineSeries::new(
                [(r.x.0, r.missed_y), (r.x.1, r.missed_y)],
                6,
                6,
                style(colours::AXIS).stroke_width(1),
            ))
            .map_err(text)?;
        chart
            .draw_series([Text::new(
                "median missed (more than half the attacks undetected)",
                (r.x.0 + (r.x.1 - r.x.0) * 0.01, r.y.1),
                (FONT, 16).into_font().color(&BLACK),
            )])
            .map_err(text)?;
    }
    if let Some(b) = r.budget {
        chart
            .draw_series(DashedLineSeries::new(
                [(b, r.y.0), (b, r.y.1)],
                8,
                6,
                style(colours::BOUND).stroke_width(2),
            ))
            .map_err(text)?
            .label(format!(
                "promised {} false isolations per pair-hour",
                rate_text(b)
            ))
            .legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 24, y)], rgb(colours::BOUND).stroke_width(2))
            });
    }
    // Whiskers: from the median to the worst delay.
    chart
        .draw_series(rows.iter().filter_map(|row| {
            let (x, y) = r.point(row);
            let w = row.worst_detection_delay_s.filter(|w| w.is_finite())?;
            (Delay::of(row.median_detection_delay_s) != Delay::Missed && w > y).then(|| {
                PathElement::new([(x, y), (x, w)], RGBColor(190, 190, 200).stroke_width(2))
            })
        }))
        .map_err(text)?
        .label("up to the worst detection delay")
        .legend(|(x, y)| {
            PathElement::new(
                [(x + 12, y - 8), (x + 12, y + 8)],
                RGBColor(190, 190, 200).stroke_width(2),
            )
        });
    let f = front(rows);
    chart
        .draw_series(LineSeries::new(
            f.iter().map(|&i| r.point(&rows[i])),
            rgb(colours::FRONT).stroke_width(3),
        ))
        .map_err(text)?
        .label("Pareto front, in order of false isolations")
        .legend(|(x, y)| {
            PathElement::new([(x, y), (x + 24, y)], rgb(colours::FRONT).stroke_width(3))
        });
    chart
        .draw_series(
            rows.iter()
                .filter(|row| sweep.defaults.contains(&row.setting))
                .map(|row| Circle::new(r.point(row), 14, rgb(colours::DEFAULTS).stroke_width(3))),
        )
        .map_err(text)?
        .label("the mission's defaults")
        .legend(|(x, y)| Circle::new((x + 12, y), 7, rgb(colours::DEFAULTS).stroke_width(2)));
    chart
        .draw_series(
            rows.iter()
                .filter(|row| !row.pareto)
                .map(|row| Circle::new(r.point(row), 6, rgb(colours::DOMINATED).filled())),
        )
        .map_err(text)?
        .label("dominated setting")
        .legend(|(x, y)| Circle::new((x + 12, y), 6, rgb(colours::DOMINATED).filled()));
    chart
        .draw_series(
            f.iter()
                .map(|&i| Circle::new(r.point(&rows[i]), 8, rgb(colours::FRONT).filled())),
        )
        .map_err(text)?
        .label("setting on the front")
        .legend(|(x, y)| Circle::new((x + 12, y), 8, rgb(colours::FRONT).filled()));
    // Labels to the right of their points, each moved up or down to the
    // nearest place where it overprints no other (settings often lie a
    // tenth of a second apart), joined to its point when moved.
    let keys = short_keys(rows);
    let font = (FONT, 16).into_font().color(&RGBColor(40, 40, 40));
    let mut order: Vec<(i32, i32, String)> = rows
        .iter()
        .map(|row| {
            let (px, py) = chart.backend_coord(&r.point(row));
            (px, py, label(&keys, &row.setting))
        })
        .collect();
    order.sort_by_key(|(px, py, _)| (*py, *px));
    let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
    for (px, py, l) in order {
        let (w, h) = root.estimate_text_size(&l, &font).map_err(text)?;
        let (w, h) = (w as i32, h as i32);
        // Left of the point where the right would run off the plot.
        let right_edge = chart.backend_coord(&(r.x.1, r.y.0)).0;
        let x = if px + 12 + w > right_edge {
            px - 12 - w
        } else {
            px + 12
        };
        let free = |y: i32| {
            !placed.iter().any(|&(x0, y0, x1, y1)| {
                x < x1 + 2 && x + w + 2 > x0 && y < y1 + 1 && y + h + 1 > y0
            })
        };
        let centre = py - h / 2;
        let y = (0..40)
            .map(|k| centre + if k % 2 == 0 { 1 } else { -1 } * ((k + 1) / 2) * (h / 2 + 1))
            .find(|&y| free(y))
            .unwrap_or(centre);
        if (y - centre).abs() > h / 2 {
            let end = if x > px { x - 2 } else { x + w + 2 };
            root.draw(&PathElement::new(
                [(px, py), (end, y + h / 2)],
                RGBColor(170, 170, 170),
            ))
            .map_err(text)?;
        }
        root.draw(&Text::new(l, (x, y), font.clone()))
            .map_err(text)?;
        placed.push((x, y, x + w, y + h));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 18))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(text)?;
    root.present().map_err(text)
}

fn alarm_rates(sweep: &Sweep<'_>, path: &Path) -> Result<(), String> {
    let panels = panels(sweep);
    let root =
        Typeset::new(BitMapBackend::new(path, alarm_rates_size(panels.len()))).into_drawing_area();
    root.fill(&WHITE).map_err(text)?;
    let shown = if panels.len() == sweep.rates.len() {
        "every setting".to_string()
    } else {
        format!(
            "the Pareto front and the defaults, {} of {}",
            panels.len(),
            sweep.rates.len()
        )
    };
    let (title, body) = root.split_vertically(TITLE_H);
    title
        .draw(&Text::new(
            format!("Alarm rates of nominal pairs against their bounds ({shown})"),
            (20, 12),
            (FONT, 28).into_font().color(&BLACK),
        ))
        .map_err(text)?;
    title
        .draw(&Text::new(
            "windowed alarm rates Â (eq. MRE) of pairs with neither robot attacked, each pair's first 3ℓ samples left out; red: Ω-, Ω+; grey: E[A]",
            (20, 46),
            (FONT, 16).into_font().color(&RGBColor(70, 70, 70)),
        ))
        .map_err(text)?;
    if panels.is_empty() {
        return root.present().map_err(text);
    }
    let cols = columns(panels.len());
    let grid = body.split_evenly((panels.len().div_ceil(cols), cols));
    for (area, p) in grid.iter().zip(&panels) {
        panel(area, p).map_err(text)?;
    }
    root.present().map_err(text)
}

fn panel(area: &DrawingArea<Typeset<'_>, Shift>, p: &Panel<'_>) -> Result<(), String> {
    let b = &p.bars;
    let top = (b.peak() * 1.15).max(1.0);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FONT, 20))
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(62)
        .build_cartesian_2d(b.range.0..b.range.1, 0.0..top)
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("alarm rate Â (alarms per sample)")
        .y_desc("% of samples")
        .axis_desc_style((FONT, 16))
        .label_style((FONT, 14))
        .x_labels(6)
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
        .map_err(text)?;
    let overlaid = b.series.len() > 1;
    for (s, (name, shares)) in b.series.iter().enumerate() {
        let c = rgb(colours::RATES[s % 2]);
        let fill = if overlaid {
            c.mix(0.55).filled()
        } else {
            c.filled()
        };
        chart
            .draw_series(
                shares
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| **v > 0.0)
                    .map(|(k, v)| {
                        let x = b.x0 + k as f64 * b.width;
                        Rectangle::new([(x, 0.0), (x + b.width, *v)], fill)
                    }),
            )
            .map_err(text)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], fill));
    }
    for (v, m) in &b.marks {
        let (c, w) = match m {
            Mark::Expected => (rgb(colours::EXPECTED), 1),
            _ => (rgb(colours::BOUND), 2),
        };
        chart
            .draw_series(DashedLineSeries::new(
                [(*v, 0.0), (*v, top)],
                6,
                4,
                c.stroke_width(w),
            ))
            .map_err(text)?;
        // Every mark's value to the right of its line, at heights of their
        // own, so that bounds near 0 or near E[A] stay legible.
        let y = match m {
            Mark::Expected => top * 0.985,
            Mark::Lower => top * 0.91,
            Mark::Upper => top * 0.91,
        };
        chart
            .draw_series([EmptyElement::at((*v, y))
                + Text::new(
                    format!("{} {v:.4}", m.text()),
                    (4, 0),
                    (FONT, 14)
                        .into_font()
                        .color(&c)
                        .pos(Pos::new(HPos::Left, VPos::Top)),
                )])
            .map_err(text)?;
    }
    let note = if b.samples == 0 {
        "no nominal samples".to_string()
    } else {
        format!(
            "{:.2}% outside · {} pairs · {} samples",
            100.0 * b.outside,
            p.rates.pairs,
            p.rates.samples
        )
    };
    chart
        .draw_series([Text::new(
            note,
            (b.range.1 - (b.range.1 - b.range.0) * 0.01, top * 0.78),
            (FONT, 14)
                .into_font()
                .color(&RGBColor(60, 60, 60))
                .pos(Pos::new(HPos::Right, VPos::Top)),
        )])
        .map_err(text)?;
    if overlaid {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .draw()
            .map_err(text)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_at_most_three_wide() {
        assert_eq!(alarm_rates_size(1), (PANEL_SIZE.0, TITLE_H + PANEL_SIZE.1));
        assert_eq!(
            alarm_rates_size(4),
            (2 * PANEL_SIZE.0, TITLE_H + 2 * PANEL_SIZE.1)
        );
        assert_eq!(
            alarm_rates_size(9),
            (3 * PANEL_SIZE.0, TITLE_H + 3 * PANEL_SIZE.1)
        );
        assert_eq!(
            alarm_rates_size(10),
            (3 * PANEL_SIZE.0, TITLE_H + 4 * PANEL_SIZE.1)
        );
    }
}
