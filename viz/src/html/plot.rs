//! The plot model the page's pictures share: a frame with axes and ticks,
//! lines, bounds, event marks, rectangles, markers and labels, laid out in
//! pixels once. `svg` writes it as inline SVG for the page, `png` draws it
//! into a PNG file; neither lays anything out again.

/// How a line is drawn (the page's CSS class of the same name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Stroke {
    /// A faint grid line at a tick.
    Grid,
    /// A detector series (alarm rate, switch rate).
    Series,
    /// A robot's trail on the map.
    Trail,
    /// A robot's true path, dashed.
    Truth,
    /// A bound (`Omega-`, `Omega+`, `Psi-`, `Psi+`), dashed.
    Bound,
    /// An expected value (`E[A]`, `E[H]`), dotted.
    Expected,
    /// The moment of an event.
    Event,
    /// From a marker to its name, placed away from it.
    Leader,
}

/// Text and outlines, unless a style says otherwise.
pub(super) const INK: &str = "#1f2328";
/// The plot's frame: colour, width (px).
pub(super) const FRAME: (&str, f64) = ("#8c959f", 1.0);
/// The outline of a circle or a diamond: colour, width (px).
pub(super) const OUTLINE: (&str, f64) = (INK, 0.6);
/// A cross's width, px.
pub(super) const CROSS_WIDTH: f64 = 2.5;

/// How a stroke is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct StrokeStyle {
    /// Its colour; none: the item's own (a series', a trail's).
    pub(super) color: Option<&'static str>,
    /// Its width, px.
    pub(super) width: f64,
    /// Dashes: drawn, then not, px; none: solid.
    pub(super) dashes: Option<(f64, f64)>,
}

impl Stroke {
    /// Every stroke, for the page's stylesheet.
    pub(super) const ALL: [Stroke; 8] = [
        Stroke::Grid,
        Stroke::Series,
        Stroke::Trail,
        Stroke::Truth,
        Stroke::Bound,
        Stroke::Expected,
        Stroke::Event,
        Stroke::Leader,
    ];

    /// The page's CSS class.
    pub(super) fn class(self) -> &'static str {
        match self {
            Stroke::Grid => "grid",
            Stroke::Series => "series",
            Stroke::Trail => "trail",
            Stroke::Truth => "truth",
            Stroke::Bound => "bound",
            Stroke::Expected => "expected",
            Stroke::Event => "event",
            Stroke::Leader => "leader",
        }
    }

    /// How it is drawn: the page's CSS and the PNG's lines both come from
    /// here.
    pub(super) fn style(self) -> StrokeStyle {
        let (color, width, dashes) = match self {
            Stroke::Grid => (Some("#eaeef2"), 1.0, None),
            Stroke::Series => (None, 1.3, None),
            Stroke::Trail => (None, 2.0, None),
            Stroke::Truth => (Some("#8c959f"), 1.0, Some((3.0, 3.0))),
            Stroke::Bound => (Some("#e61e1e"), 1.2, Some((5.0, 3.0))),
            Stroke::Expected => (Some("#969696"), 1.0, Some((2.0, 3.0))),
            Stroke::Event => (Some("#cf222e"), 1.2, None),
            Stroke::Leader => (Some("#57606a"), 0.8, None),
        };
        StrokeStyle {
            color,
            width,
            dashes,
        }
    }

    /// Its colour, where it has its own.
    pub(super) fn color(self) -> &'static str {
        self.style().color.unwrap_or(INK)
    }
}

/// How a text is set (the page's CSS class of the same name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Text {
    /// A tick value or an axis's name.
    Tick,
    /// An event's time.
    Mark,
    /// A lane's name.
    Lane,
    /// A name on the map.
    Label,
}

/// How a text is set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct TextLook {
    /// Size, px.
    pub(super) size: f64,
    pub(super) color: &'static str,
    pub(super) bold: bool,
    /// On a white halo: it is written over lines.
    pub(super) halo: bool,
}

impl Text {
    /// Every text style, for the page's stylesheet.
    pub(super) const ALL: [Text; 4] = [Text::Tick, Text::Mark, Text::Lane, Text::Label];

    /// The page's CSS class.
    pub(super) fn class(self) -> &'static str {
        match self {
            Text::Tick => "tick",
            Text::Mark => "mark",
            Text::Lane => "lane",
            Text::Label => "label",
        }
    }

    /// How it is set: the page's CSS and the PNG's texts both come from
    /// here.
    pub(super) fn look(self) -> TextLook {
        let (size, color, bold, halo) = match self {
            Text::Tick => (10.0, "#57606a", false, false),
            Text::Mark => (10.0, "#cf222e", false, true),
            Text::Lane => (11.0, INK, false, false),
            Text::Label => (11.0, INK, true, false),
        };
        TextLook {
            size,
            color,
            bold,
            halo,
        }
    }
}

/// Where a text is anchored, horizontally.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Anchor {
    Start,
    Middle,
    End,
}

/// A marker's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Shape {
    Circle,
    /// An obstacle.
    Square,
    Diamond,
    Cross,
}

/// One thing drawn, in pixels from the picture's top left.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Item {
    /// A straight line, with a hover title.
    Line {
        from: (f64, f64),
        to: (f64, f64),
        stroke: Stroke,
        title: Option<String>,
    },
    /// A line through points, in runs (it breaks between them), in `color`.
    Path {
        runs: Vec<Vec<(f64, f64)>>,
        stroke: Stroke,
        color: &'static str,
    },
    /// The plot's frame.
    Frame { x: f64, y: f64, w: f64, h: f64 },
    /// A filled rectangle, with a hover title.
    Rect {
        x: f64,
        y: f64,
        w: f64,
        h: f64,
        fill: &'static str,
        title: String,
    },
    /// A marker of radius `r`, with a hover title.
    Marker {
        at: (f64, f64),
        shape: Shape,
        r: f64,
        color: &'static str,
        title: String,
    },
    /// A text whose baseline is at `at.1`.
    Label {
        at: (f64, f64),
        anchor: Anchor,
        style: Text,
        text: String,
    },
}

/// A plot of `[x0, x1] x [y0, y1]` in a `w` by `h` pixel frame.
#[derive(Clone, Debug)]
pub(super) struct Plot {
    pub(super) w: f64,
    pub(super) h: f64,
    x: (f64, f64),
    y: (f64, f64),
    /// Left, right, top, bottom margins, px.
    margin: [f64; 4],
    /// The axes, drawn first.
    pub(super) axes: Vec<Item>,
    /// Everything else, in the order it was added.
    pub(super) items: Vec<Item>,
}

impl Plot {
    /// A plot with room for tick labels.
    pub(super) fn new(w: f64, h: f64, x: (f64, f64), y: (f64, f64)) -> Plot {
        let widen = |(a, b): (f64, f64)| {
            if b > a {
                (a, b)
            } else {
                (a - 0.5, a + 0.5)
            }
        };
        Plot {
            w,
            h,
            x: widen(x),
            y: widen(y),
            margin: [46.0, 10.0, 10.0, 26.0],
            axes: Vec::new(),
            items: Vec::new(),
        }
    }

    /// Another left margin (for lane labels), px.
    pub(super) fn left_margin(mut self, px: f64) -> Plot {
        self.margin[0] = px;
        self
    }

    /// The pixel column of `x`.
    pub(super) fn px(&self, x: f64) -> f64 {
        let [l, r, _, _] = self.margin;
        l + (x - self.x.0) / (self.x.1 - self.x.0) * (self.w - l - r)
    }

    /// The pixel row of `y` (y up).
    pub(super) fn py(&self, y: f64) -> f64 {
        let [_, _, t, b] = self.margin;
        self.h - b - (y - self.y.0) / (self.y.1 - self.y.0) * (self.h - t - b)
    }

    /// Ticks and labels on both axes, with faint grid lines.
    pub(super) fn axes(&mut self, x_label: &str, y_ticks: bool) {
        let [l, r, t, b] = self.margin;
        let mut axes = Vec::new();
        for v in ticks(self.x.0, self.x.1, 8) {
            let x = self.px(v);
            axes.push(Item::Line {
                from: (x, t),
                to: (x, self.h - b),
                stroke: Stroke::Grid,
                title: None,
            });
            axes.push(Item::Label {
                at: (x, self.h - b + 13.0),
                anchor: Anchor::Middle,
                style: Text::Tick,
                text: tick_label(v, self.x.1 - self.x.0),
            });
        }
        if y_ticks {
            for v in ticks(self.y.0, self.y.1, 4) {
                let y = self.py(v);
                axes.push(Item::Line {
                    from: (l, y),
                    to: (self.w - r, y),
                    stroke: Stroke::Grid,
                    title: None,
                });
                axes.push(Item::Label {
                    at: (l - 4.0, y + 3.5),
                    anchor: Anchor::End,
                    style: Text::Tick,
                    text: tick_label(v, self.y.1 - self.y.0),
                });
            }
        }
        axes.push(Item::Frame {
            x: l,
            y: t,
            w: self.w - l - r,
            h: self.h - t - b,
        });
        if !x_label.is_empty() {
            axes.push(Item::Label {
                at: (self.w - r, self.h - 2.0),
                anchor: Anchor::End,
                style: Text::Tick,
                text: x_label.to_string(),
            });
        }
        self.axes = axes;
    }

    /// A line through `points` (data coordinates), broken at a non-finite
    /// point.
    pub(super) fn polyline(&mut self, points: &[(f64, f64)], stroke: Stroke, color: &'static str) {
        let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut pen_up = true;
        for &(x, y) in points {
            if !(x.is_finite() && y.is_finite()) {
                pen_up = true;
                continue;
            }
            if pen_up {
                runs.push(Vec::new());
            }
            runs.last_mut()
                .expect("a run begun above")
                .push((self.px(x), self.py(y)));
            pen_up = false;
        }
        if runs.is_empty() {
            return;
        }
        self.items.push(Item::Path {
            runs,
            stroke,
            color,
        });
    }

    /// A horizontal line at `y` across the plot, with a hover title.
    pub(super) fn hline(&mut self, y: f64, stroke: Stroke, title: &str) {
        let [l, r, _, _] = self.margin;
        let py = self.py(y);
        self.items.push(Item::Line {
            from: (l, py),
            to: (self.w - r, py),
            stroke,
            title: Some(title.to_string()),
        });
    }

    /// A vertical mark at `x`, labelled at its top.
    pub(super) fn vline(&mut self, x: f64, stroke: Stroke, label: &str) {
        let [_, _, t, b] = self.margin;
        let px = self.px(x);
        self.items.push(Item::Line {
            from: (px, t),
            to: (px, self.h - b),
            stroke,
            title: None,
        });
        self.items.push(Item::Label {
            at: (px + 3.0, t + 10.0),
            anchor: Anchor::Start,
            style: Text::Mark,
            text: label.to_string(),
        });
    }

    /// A rectangle from `(x0, y0)` to `(x1, y1)` (data coordinates), with a
    /// hover title.
    pub(super) fn rect(
        &mut self,
        (x0, y0): (f64, f64),
        (x1, y1): (f64, f64),
        fill: &'static str,
        title: &str,
    ) {
        let (a, b) = (self.px(x0), self.px(x1));
        let (c, d) = (self.py(y1), self.py(y0));
        self.items.push(Item::Rect {
            x: a.min(b),
            y: c.min(d),
            w: (b - a).abs().max(0.5),
            h: (d - c).abs().max(0.5),
            fill,
            title: title.to_string(),
        });
    }

    /// A marker of `shape` of radius `r` px at `(x, y)`, with a hover title.
    pub(super) fn marker(
        &mut self,
        (x, y): (f64, f64),
        shape: Shape,
        r: f64,
        color: &'static str,
        title: &str,
    ) {
        self.items.push(Item::Marker {
            at: (self.px(x), self.py(y)),
            shape,
            r,
            color,
            title: title.to_string(),
        });
    }

    /// A label at `(x, y)` (data coordinates), offset by `(dx, dy)` px.
    pub(super) fn label(
        &mut self,
        (x, y): (f64, f64),
        (dx, dy): (f64, f64),
        style: Text,
        text: &str,
    ) {
        self.items.push(Item::Label {
            at: (self.px(x) + dx, self.py(y) + dy),
            anchor: Anchor::Start,
            style,
            text: text.to_string(),
        });
    }

    /// A line from `(x, y)` (data coordinates) to pixel `to`.
    pub(super) fn leader(&mut self, (x, y): (f64, f64), to: (f64, f64)) {
        self.items.push(Item::Line {
            from: (self.px(x), self.py(y)),
            to,
            stroke: Stroke::Leader,
            title: None,
        });
    }

    /// A label at pixel `(x, y)`.
    pub(super) fn label_px(&mut self, at: (f64, f64), anchor: Anchor, style: Text, text: &str) {
        self.items.push(Item::Label {
            at,
            anchor,
            style,
            text: text.to_string(),
        });
    }

    /// Everything drawn, the axes first.
    pub(super) fn all(&self) -> impl Iterator<Item = &Item> + '_ {
        self.axes.iter().chain(&self.items)
    }
}

/// Round tick values covering `[lo, hi]`, about `n` of them.
pub(super) fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !lo.is_finite() || !hi.is_finite() || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    (0..)
        .map(|k| first + k as f64 * step)
        .take_while(|v| *v <= hi + step * 1e-9)
        .take(50)
        .collect()
}

fn tick_label(v: f64, span: f64) -> String {
    if span >= 20.0 || v == v.round() && span >= 2.0 {
        format!("{v:.0}")
    } else if span >= 0.5 {
        format!("{v:.1}")
    } else if span >= 0.05 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 120.0, 6),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0]
        );
    }

    #[test]
    fn a_line_breaks_where_a_point_is_not_finite() {
        let mut p = Plot::new(100.0, 100.0, (0.0, 10.0), (0.0, 10.0));
        p.polyline(
            &[(0.0, 1.0), (1.0, 2.0), (2.0, f64::NAN), (3.0, 3.0)],
            Stroke::Series,
            "#000000",
        );
        let Some(Item::Path { runs, .. }) = p.items.first() else {
            panic!("a path: {:?}", p.items)
        };
        assert_eq!(runs.iter().map(Vec::len).collect::<Vec<_>>(), [2, 1]);
    }
}
