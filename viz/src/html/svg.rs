//! Inline SVG plots: a frame with axes and ticks, polylines, bound lines,
//! event marks, rectangles and labels, in pixel coordinates computed here
//! (no script, no stylesheet beyond the page's own CSS classes). Series are
//! decimated before they are drawn ([`decimate`]), so that a plot's size
//! does not grow with the log's length.

use std::fmt::Write as _;

/// Escapes `s` for HTML text and attribute values.
pub(super) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `(t, v)` of a series, at most about `max` points: the minimum and the
/// maximum of each run of consecutive samples (so that a crossing of a
/// bound is never smoothed away), in time order. A non-finite value breaks
/// the line: it is kept as one NaN between the runs it separates.
pub(super) fn decimate(t_s: &[f64], v: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = t_s.len().min(v.len());
    let per = n.div_ceil((max / 2).max(1)).max(1);
    let mut out = Vec::with_capacity(n.min(max + 16));
    let mut k = 0;
    while k < n {
        if !v[k].is_finite() {
            if out.last().is_some_and(|&(_, y): &(f64, f64)| y.is_finite()) {
                out.push((t_s[k], f64::NAN));
            }
            k += 1;
            continue;
        }
        let end = (k + per).min(n);
        let run_end = (k..end).find(|&i| !v[i].is_finite()).unwrap_or(end);
        let (mut lo, mut hi) = (k, k);
        for i in k..run_end {
            if v[i] < v[lo] {
                lo = i;
            }
            if v[i] > v[hi] {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push((t_s[a], v[a]));
        if b != a {
            out.push((t_s[b], v[b]));
        }
        k = run_end;
    }
    out
}

/// `points` with a break (a NaN) wherever consecutive points are more than
/// `gap_s` apart: where a pair's broadcasts stopped, the line stops.
pub(super) fn break_gaps(points: Vec<(f64, f64)>, gap_s: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(points.len());
    for p in points {
        if let Some(&(t, _)) = out.last() {
            if p.0 - t > gap_s {
                out.push((t, f64::NAN));
            }
        }
        out.push(p);
    }
    out
}

/// Every `k`-th point of a path (and its last), at most about `max`.
pub(super) fn thin(x: &[f64], y: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = x.len().min(y.len());
    if n == 0 {
        return Vec::new();
    }
    let per = n.div_ceil(max.max(1)).max(1);
    let mut out: Vec<(f64, f64)> = (0..n).step_by(per).map(|k| (x[k], y[k])).collect();
    if !(n - 1).is_multiple_of(per) {
        out.push((x[n - 1], y[n - 1]));
    }
    out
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

/// A plot of `[x0, x1] x [y0, y1]` in a `w` by `h` pixel frame.
pub(super) struct Plot {
    w: f64,
    h: f64,
    x: (f64, f64),
    y: (f64, f64),
    /// Left, right, top, bottom margins, px.
    margin: [f64; 4],
    body: String,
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
            body: String::new(),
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
        let mut s = String::new();
        for v in ticks(self.x.0, self.x.1, 8) {
            let x = self.px(v);
            let _ = write!(
                s,
                r#"<line class="grid" x1="{x:.1}" y1="{t:.1}" x2="{x:.1}" y2="{:.1}"/><text class="tick" x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                self.h - b,
                self.h - b + 13.0,
                tick_label(v, self.x.1 - self.x.0)
            );
        }
        if y_ticks {
            for v in ticks(self.y.0, self.y.1, 4) {
                let y = self.py(v);
                let _ = write!(
                    s,
                    r#"<line class="grid" x1="{l:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}"/><text class="tick" x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
                    self.w - r,
                    l - 4.0,
                    y + 3.5,
                    tick_label(v, self.y.1 - self.y.0)
                );
            }
        }
        let _ = write!(
            s,
            r#"<rect class="frame" x="{l:.1}" y="{t:.1}" width="{:.1}" height="{:.1}"/>"#,
            self.w - l - r,
            self.h - t - b
        );
        if !x_label.is_empty() {
            let _ = write!(
                s,
                r#"<text class="tick" x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
                self.w - r,
                self.h - 2.0,
                esc(x_label)
            );
        }
        self.body.insert_str(0, &s);
    }

    /// A line through `points` (data coordinates), broken at NaN.
    pub(super) fn polyline(&mut self, points: &[(f64, f64)], class: &str, color: &str) {
        let mut d = String::new();
        let mut pen_up = true;
        for &(x, y) in points {
            if !(x.is_finite() && y.is_finite()) {
                pen_up = true;
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1} {:.1}",
                if pen_up { "M" } else { "L" },
                self.px(x),
                self.py(y)
            );
            pen_up = false;
        }
        if d.is_empty() {
            return;
        }
        let _ = write!(
            self.body,
            r#"<path class="{class}" stroke="{color}" d="{d}"/>"#
        );
    }

    /// A horizontal line at `y` across the plot, labelled at its right end.
    pub(super) fn hline(&mut self, y: f64, class: &str, label: &str) {
        let [l, r, _, _] = self.margin;
        let py = self.py(y);
        let _ = write!(
            self.body,
            r#"<line class="{class}" x1="{l:.1}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}"><title>{}</title></line>"#,
            self.w - r,
            esc(label)
        );
    }

    /// A vertical mark at `x`, labelled at its top.
    pub(super) fn vline(&mut self, x: f64, class: &str, label: &str) {
        let [_, _, t, b] = self.margin;
        let px = self.px(x);
        let _ = write!(
            self.body,
            r#"<line class="{class}" x1="{px:.1}" y1="{t:.1}" x2="{px:.1}" y2="{:.1}"/><text class="mark" x="{:.1}" y="{:.1}">{}</text>"#,
            self.h - b,
            px + 3.0,
            t + 10.0,
            esc(label)
        );
    }

    /// A rectangle from `(x0, y0)` to `(x1, y1)` (data coordinates), with a
    /// hover title.
    pub(super) fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, color: &str, title: &str) {
        let (a, b) = (self.px(x0), self.px(x1));
        let (c, d) = (self.py(y1), self.py(y0));
        let _ = write!(
            self.body,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}"><title>{}</title></rect>"#,
            a.min(b),
            c.min(d),
            (b - a).abs().max(0.5),
            (d - c).abs().max(0.5),
            esc(title)
        );
    }

    /// A marker of `shape` (`circle`, `square`, `diamond`, `cross`) of
    /// radius `r` px at `(x, y)`, with a hover title.
    pub(super) fn marker(&mut self, x: f64, y: f64, shape: &str, r: f64, color: &str, title: &str) {
        let (px, py) = (self.px(x), self.py(y));
        let t = format!("<title>{}</title>", esc(title));
        let _ = match shape {
            "square" => write!(
                self.body,
                r#"<rect class="obstacle" x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}">{t}</rect>"#,
                px - r,
                py - r,
                2.0 * r,
                2.0 * r
            ),
            "diamond" => write!(
                self.body,
                r#"<path class="marker" fill="{color}" d="M{:.1} {py:.1}L{px:.1} {:.1}L{:.1} {py:.1}L{px:.1} {:.1}Z">{t}</path>"#,
                px - r,
                py - r,
                px + r,
                py + r
            ),
            "cross" => write!(
                self.body,
                r#"<path class="cross" stroke="{color}" d="M{:.1} {:.1}L{:.1} {:.1}M{:.1} {:.1}L{:.1} {:.1}">{t}</path>"#,
                px - r,
                py - r,
                px + r,
                py + r,
                px - r,
                py + r,
                px + r,
                py - r
            ),
            _ => write!(
                self.body,
                r#"<circle class="marker" cx="{px:.1}" cy="{py:.1}" r="{r:.1}" fill="{color}">{t}</circle>"#
            ),
        };
    }

    /// A label at `(x, y)` (data coordinates), offset by `(dx, dy)` px.
    pub(super) fn label(&mut self, x: f64, y: f64, dx: f64, dy: f64, class: &str, text: &str) {
        let _ = write!(
            self.body,
            r#"<text class="{class}" x="{:.1}" y="{:.1}">{}</text>"#,
            self.px(x) + dx,
            self.py(y) + dy,
            esc(text)
        );
    }

    /// A label at pixel `(x, y)`.
    pub(super) fn label_px(&mut self, x: f64, y: f64, anchor: &str, class: &str, text: &str) {
        let _ = write!(
            self.body,
            r#"<text class="{class}" x="{x:.1}" y="{y:.1}" text-anchor="{anchor}">{}</text>"#,
            esc(text)
        );
    }

    /// The SVG element, described by `aria` for a screen reader.
    pub(super) fn finish(self, aria: &str) -> String {
        format!(
            r#"<svg class="plot" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" role="img" aria-label="{}">{}</svg>"#,
            esc(aria),
            self.body,
            w = self.w,
            h = self.h
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_extremes_and_bounds_the_points() {
        let t: Vec<f64> = (0..100_000).map(|k| k as f64 * 0.1).collect();
        let mut v: Vec<f64> = t.iter().map(|x| (x * 0.01).sin()).collect();
        v[54_321] = 5.0;
        let d = decimate(&t, &v, 2000);
        assert!(d.len() <= 2002, "{}", d.len());
        assert!(d.iter().any(|&(_, y)| y == 5.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
    }

    #[test]
    fn a_gap_in_a_series_stays_a_gap() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let v = [1.0, 2.0, f64::NAN, 3.0, 4.0];
        let d = decimate(&t, &v, 100);
        assert_eq!(d.len(), 5);
        assert!(d[2].1.is_nan());
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            ticks(0.0, 120.0, 6),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0]
        );
    }
}
