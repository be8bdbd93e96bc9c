//! `analyze --png DIR`: the page's pictures alone, as PNG files drawn from
//! the same plot models as its SVG ([`Figure`]), at twice their size on the
//! page, with `plotters`' bitmap backend and the embedded font
//! (`sweep_plots`' `Typeset`). Each file has the figure's caption above it
//! (the log's name first, so that a picture alone says what it is) and its
//! legend below.
//!
//! - `map.png`: the map;
//! - `timeline.png`: the verdict timeline (when some verdict changed);
//! - `alarm_<observer>_<subject>.png`: each accusation's alarm rate
//!   (`_2`, `_3`, ... for a pair's later accusations);
//! - `switch_<observer>_<subject>.png`: each recognised signature's switch
//!   rate.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use meshwatch_ingest::AtomicFile;

use super::figures::{self, Figure, Swatch};
use super::plot::{Anchor, Item, Plot, Shape, Stroke, CROSS_WIDTH, FRAME, INK, OUTLINE};
use super::HtmlInput;
use crate::sweep_plots::{measure, Typeset};
use crate::VizError;

/// Pixels of the PNG per pixel of the page.
const SCALE: f64 = 2.0;
/// A page's CSS pixel of font size in `plotters`' text size (ascent to
/// descent of the embedded font).
const FONT_HEIGHT: f64 = 1.16;
/// The family name text styles carry; `Typeset` sets every text in DejaVu
/// Sans whatever it says.
const FONT: &str = "sans-serif";
/// The caption's and the legend's text, page px.
const CAPTION_PX: f64 = 13.0;
const LEGEND_PX: f64 = 12.0;
/// Room around the picture, PNG px.
const PAD: f64 = 16.0;

/// Writes the page's pictures of `input` into `dir` (made if missing), each
/// through a temporary file renamed when complete; a figure without a
/// series kept has no file. Returns their paths, in the page's order.
pub fn write_pngs(input: &HtmlInput<'_>, dir: &Path) -> Result<Vec<PathBuf>, VizError> {
    std::fs::create_dir_all(dir).map_err(|source| VizError::Io {
        what: format!("creating {}", dir.display()),
        source,
    })?;
    let mut all = vec![figures::map(input)];
    all.extend(figures::timeline(input).map(|(f, _)| f));
    all.extend(figures::alarm_rates(input));
    all.extend(figures::switch_rates(input));
    let mut names: Vec<String> = Vec::new();
    let mut written = Vec::new();
    for f in &all {
        let Some(plot) = &f.plot else { continue };
        let name = unique(&mut names, &file_stem(&f.name));
        let dest = dir.join(format!("{name}.png"));
        let title = format!("{}: {}", input.name, f.caption);
        let file = AtomicFile::new(&dest);
        draw(plot, &title, f, file.path()).map_err(|e| VizError::Io {
            what: format!("drawing {}", dest.display()),
            source: std::io::Error::other(e),
        })?;
        file.commit()?;
        written.push(dest);
    }
    Ok(written)
}

/// `name` with every character a file name had better not hold (a
/// robot's name comes from the log) made a `-`.
fn file_stem(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// `stem`, or `stem_2`, `stem_3`, ... when taken; noted as taken.
fn unique(taken: &mut Vec<String>, stem: &str) -> String {
    let name = (1..)
        .map(|k| {
            if k == 1 {
                stem.to_string()
            } else {
                format!("{stem}_{k}")
            }
        })
        .find(|n| !taken.contains(n))
        .expect("some suffix is free");
    taken.push(name.clone());
    name
}

/// `#rrggbb` as a colour (black for anything else: the colours are the
/// code's own).
fn color(hex: &str) -> RGBColor {
    let h = hex.trim_start_matches('#');
    let byte = |k: usize| {
        h.get(k..k + 2)
            .and_then(|b| u8::from_str_radix(b, 16).ok())
            .unwrap_or(0)
    };
    if h.len() == 6 {
        RGBColor(byte(0), byte(2), byte(4))
    } else {
        BLACK
    }
}

/// A text size of the page's `px` in `plotters`' units at [`SCALE`].
fn text_size(px: f64) -> f64 {
    px * SCALE * FONT_HEIGHT
}

/// `text` in lines no wider than `width` at `size`, broken at spaces.
fn wrap(text: &str, size: f64, width: f64) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if !line.is_empty() && measure(size, &candidate).0 > width {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        } else {
            line = candidate;
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// The legend's entries placed in rows no wider than `width`: each one's
/// top-left corner, from the legend's top.
fn legend_layout(legend: &[(Swatch, String)], width: f64) -> (Vec<(f64, f64)>, f64) {
    let size = text_size(LEGEND_PX);
    let row_h = size * 1.4;
    let (mut x, mut y) = (PAD, 0.0);
    let mut at = Vec::with_capacity(legend.len());
    for (_, name) in legend {
        let w = 34.0 + measure(size, name).0 + 28.0;
        if x > PAD && x + w > width - PAD {
            (x, y) = (PAD, y + row_h);
        }
        at.push((x, y));
        x += w;
    }
    let height = if legend.is_empty() { 0.0 } else { y + row_h };
    (at, height)
}

fn draw(plot: &Plot, title: &str, f: &Figure, path: &Path) -> Result<(), String> {
    let width = plot.w * SCALE;
    let caption_size = text_size(CAPTION_PX);
    let line_h = caption_size * 1.3;
    let lines = wrap(title, caption_size, width - 2.0 * PAD);
    let top = PAD + lines.len() as f64 * line_h + PAD / 2.0;
    let (legend_at, legend_h) = legend_layout(&f.legend, width);
    let legend_top = top + plot.h * SCALE + PAD / 2.0;
    let height = legend_top + legend_h + PAD / 2.0;
    let size = (width.ceil() as u32, height.ceil() as u32);
    let root = Typeset::new(BitMapBackend::new(path, size)).into_drawing_area();
    root.fill(&WHITE).map_err(text)?;
    let ink = color(INK);
    for (k, line) in lines.iter().enumerate() {
        let at = (PAD, PAD + k as f64 * line_h);
        root.draw(&Text::new(
            line.clone(),
            px(at),
            (FONT, caption_size).into_font().color(&ink),
        ))
        .map_err(text)?;
    }
    let canvas = Canvas { root: &root, top };
    for item in plot.all() {
        canvas.item(item)?;
    }
    let size = text_size(LEGEND_PX);
    for ((swatch, name), (x, y)) in f.legend.iter().zip(legend_at) {
        let y = legend_top + y;
        let mid = y + size * 0.55;
        match *swatch {
            Swatch::Fill(c) => {
                root.draw(&Rectangle::new(
                    [px((x, mid - 9.0)), px((x + 24.0, mid + 9.0))],
                    color(c).filled(),
                ))
                .map_err(text)?;
            }
            Swatch::Line(stroke, c) => {
                let run = [(x, mid), (x + 26.0, mid)];
                line(&root, &run, stroke, c)?;
            }
        }
        root.draw(&Text::new(
            name.clone(),
            px((x + 34.0, y)),
            (FONT, size).into_font().color(&ink),
        ))
        .map_err(text)?;
    }
    root.present().map_err(text)
}

fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// A width of the page's `px` in whole PNG pixels, at least one.
fn width(px: f64) -> u32 {
    ((px * SCALE).round() as u32).max(1)
}

/// A PNG pixel position.
fn px((x, y): (f64, f64)) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

type Area<'a> = DrawingArea<Typeset<'a>, plotters::coord::Shift>;

/// Where a plot is drawn: below the caption, at [`SCALE`].
struct Canvas<'r, 'a> {
    root: &'r Area<'a>,
    top: f64,
}

impl Canvas<'_, '_> {
    /// A page pixel as a PNG pixel position (unrounded).
    fn at(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (x * SCALE, self.top + y * SCALE)
    }

    fn item(&self, item: &Item) -> Result<(), String> {
        let root = self.root;
        match item {
            Item::Line {
                from, to, stroke, ..
            } => line(
                root,
                &[self.at(*from), self.at(*to)],
                *stroke,
                stroke.color(),
            )?,
            Item::Path {
                runs,
                stroke,
                color,
            } => {
                for run in runs {
                    let run: Vec<(f64, f64)> = run.iter().map(|&p| self.at(p)).collect();
                    line(root, &run, *stroke, color)?;
                }
            }
            Item::Frame { x, y, w, h } => {
                let (a, b) = (self.at((*x, *y)), self.at((x + w, y + h)));
                root.draw(&Rectangle::new(
                    [px(a), px(b)],
                    color(FRAME.0).stroke_width(width(FRAME.1)),
                ))
                .map_err(text)?;
            }
            Item::Rect {
                x, y, w, h, fill, ..
            } => {
                let (a, b) = (self.at((*x, *y)), self.at((x + w, y + h)));
                root.draw(&Rectangle::new([px(a), px(b)], color(fill).filled()))
                    .map_err(text)?;
            }
            Item::Marker {
                at,
                shape,
                r,
                color: c,
                ..
            } => {
                let (cx, cy) = self.at(*at);
                let r = r * SCALE;
                let fill = color(c);
                let outline = color(OUTLINE.0).stroke_width(width(OUTLINE.1));
                match shape {
                    Shape::Square => {
                        root.draw(&Rectangle::new(
                            [px((cx - r, cy - r)), px((cx + r, cy + r))],
                            fill.filled(),
                        ))
                        .map_err(text)?;
                    }
                    Shape::Circle => {
                        let r = r.round() as i32;
                        root.draw(&Circle::new(px((cx, cy)), r, fill.filled()))
                            .map_err(text)?;
                        root.draw(&Circle::new(px((cx, cy)), r, outline))
                            .map_err(text)?;
                    }
                    Shape::Diamond => {
                        let d = vec![
                            px((cx - r, cy)),
                            px((cx, cy - r)),
                            px((cx + r, cy)),
                            px((cx, cy + r)),
                        ];
                        root.draw(&Polygon::new(d.clone(), fill.filled()))
                            .map_err(text)?;
                        let mut closed = d;
                        closed.push(closed[0]);
                        root.draw(&PathElement::new(closed, outline))
                            .map_err(text)?;
                    }
                    Shape::Cross => {
                        let w = width(CROSS_WIDTH);
                        for (a, b) in [
                            ((cx - r, cy - r), (cx + r, cy + r)),
                            ((cx - r, cy + r), (cx + r, cy - r)),
                        ] {
                            root.draw(&PathElement::new(vec![px(a), px(b)], fill.stroke_width(w)))
                                .map_err(text)?;
                        }
                    }
                }
            }
            Item::Label {
                at,
                anchor,
                style,
                text: t,
            } => {
                // The embedded font has no bold: a name on the map is set regular.
                let look = style.look();
                let size = text_size(look.size);
                let (x, baseline) = self.at(*at);
                let (width, ascent) = measure(size, t);
                let h = match anchor {
                    Anchor::Start => HPos::Left,
                    Anchor::Middle => HPos::Center,
                    Anchor::End => HPos::Right,
                };
                if look.halo {
                    let left = match anchor {
                        Anchor::Start => x,
                        Anchor::Middle => x - width / 2.0,
                        Anchor::End => x - width,
                    };
                    root.draw(&Rectangle::new(
                        [
                            px((left - 2.0, baseline - ascent - 1.0)),
                            px((left + width + 2.0, baseline + size - ascent)),
                        ],
                        WHITE.filled(),
                    ))
                    .map_err(text)?;
                }
                root.draw(&Text::new(
                    t.clone(),
                    px((x, baseline - ascent)),
                    (FONT, size)
                        .into_font()
                        .color(&color(look.color))
                        .pos(Pos::new(h, VPos::Top)),
                ))
                .map_err(text)?;
            }
        }
        Ok(())
    }
}

/// A line through `run` (PNG px) as `stroke` draws it in `c`: its width at
/// [`SCALE`], dashed where the stroke is.
fn line(root: &Area<'_>, run: &[(f64, f64)], stroke: Stroke, c: &str) -> Result<(), String> {
    let look = stroke.style();
    let style = color(c).stroke_width(width(look.width));
    let pieces = match look.dashes {
        None => vec![run.to_vec()],
        Some((on, off)) => dashed(run, on * SCALE, off * SCALE),
    };
    let width_px = width(look.width) as i32;
    for piece in pieces {
        let mut points: Vec<(i32, i32)> = piece.into_iter().map(px).collect();
        points.dedup();
        if points.len() < 2 {
            continue;
        }
        if width_px <= 2 || points.len() == 2 {
            root.draw(&PathElement::new(points, style)).map_err(text)?;
            continue;
        }
        // A wide line through many points: each segment on its own and a
        // round join at each corner (plotters' mitred joins of a noisy
        // trail stick out as spikes).
        for w in points.windows(2) {
            root.draw(&PathElement::new(vec![w[0], w[1]], style))
                .map_err(text)?;
        }
        for &p in &points[1..points.len() - 1] {
            root.draw(&Circle::new(p, width_px / 2, style.filled()))
                .map_err(text)?;
        }
    }
    Ok(())
}

/// The dashes of a line through `run`: `on` px drawn, `off` px not, the
/// pattern carried round its corners.
fn dashed(run: &[(f64, f64)], on: f64, off: f64) -> Vec<Vec<(f64, f64)>> {
    let period = on + off;
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut pos = 0.0;
    let mut current: Vec<(f64, f64)> = Vec::new();
    for w in run.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut done = 0.0;
        while done < len {
            let drawing = pos < on;
            let left_in_phase = if drawing { on - pos } else { period - pos };
            let step = left_in_phase.min(len - done);
            let at = |d: f64| (a.0 + (b.0 - a.0) * d / len, a.1 + (b.1 - a.1) * d / len);
            if drawing {
                if current.is_empty() {
                    current.push(at(done));
                }
                current.push(at(done + step));
            } else if !current.is_empty() {
                out.push(std::mem::take(&mut current));
            }
            done += step;
            pos = (pos + step) % period;
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_name_makes_a_file_name_and_a_repeat_is_numbered() {
        assert_eq!(file_stem("alarm_robot1_robot4"), "alarm_robot1_robot4");
        assert_eq!(file_stem("alarm_team/a b_x"), "alarm_team-a-b_x");
        let mut taken = Vec::new();
        assert_eq!(unique(&mut taken, "alarm_a_b"), "alarm_a_b");
        assert_eq!(unique(&mut taken, "alarm_a_b"), "alarm_a_b_2");
        assert_eq!(unique(&mut taken, "alarm_a_b"), "alarm_a_b_3");
    }

    #[test]
    fn dashes_alternate_along_the_line_and_turn_its_corners() {
        let d = dashed(&[(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)], 4.0, 2.0);
        let lens: Vec<f64> = d
            .iter()
            .map(|p| {
                p.windows(2)
                    .map(|w| ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt())
                    .sum()
            })
            .collect();
        assert_eq!(d.len(), 4, "{d:?}");
        assert!(
            lens.iter().all(|l| (l - 4.0).abs() < 1e-9 || *l < 4.0),
            "{lens:?}"
        );
        // The second dash, from 6 to 10 along x: a straight run.
        assert_eq!(d[1], vec![(6.0, 0.0), (10.0, 0.0)]);
        // The third turns the corner: from (10, 2) down to (10, 6).
        assert_eq!(d[2].first(), Some(&(10.0, 2.0)));
    }

    #[test]
    fn a_caption_wraps_at_spaces_within_its_width() {
        let size = text_size(CAPTION_PX);
        let lines = wrap(&"word ".repeat(60), size, 500.0);
        assert!(lines.len() > 3, "{lines:?}");
        assert!(lines.iter().all(|l| measure(size, l).0 <= 500.0));
    }
}
