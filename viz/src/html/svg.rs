//! A [`Plot`] as inline SVG for the page: its items in pixel coordinates,
//! styled by the page's CSS classes (no script, no stylesheet of its own).

use std::fmt::Write as _;

use super::plot::{Anchor, Item, Plot, Shape, Stroke, Text, CROSS_WIDTH, FRAME, OUTLINE};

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

/// The page's stylesheet for its plots: a class per stroke and per text
/// style, as [`Stroke::style`] and [`Text::look`] say, so that the page and
/// the PNG files draw alike.
pub(super) fn css() -> String {
    let mut s = String::new();
    for stroke in Stroke::ALL {
        let style = stroke.style();
        let _ = write!(s, ".{}{{fill:none;", stroke.class());
        if let Some(c) = style.color {
            let _ = write!(s, "stroke:{c};");
        }
        let _ = write!(s, "stroke-width:{};stroke-linejoin:round", style.width);
        if let Some((on, off)) = style.dashes {
            let _ = write!(s, ";stroke-dasharray:{on} {off}");
        }
        s.push('}');
    }
    for text in Text::ALL {
        let look = text.look();
        let _ = write!(
            s,
            ".{}{{font-size:{}px;fill:{}",
            text.class(),
            look.size,
            look.color
        );
        if look.bold {
            s.push_str(";font-weight:600");
        }
        if look.halo {
            s.push_str(";paint-order:stroke;stroke:#fff;stroke-width:3px");
        }
        s.push('}');
    }
    let _ = write!(
        s,
        ".frame{{fill:none;stroke:{};stroke-width:{}}}.marker{{stroke:{};stroke-width:{}}}\
         .cross{{stroke-width:{CROSS_WIDTH}}}.obstacle{{stroke:none}}",
        FRAME.0, FRAME.1, OUTLINE.0, OUTLINE.1
    );
    s
}

/// The SVG element of `plot`, described by `aria` for a screen reader.
pub(super) fn svg(plot: &Plot, aria: &str) -> String {
    let mut body = String::new();
    for item in plot.all() {
        item_svg(&mut body, item);
    }
    format!(
        r#"<svg class="plot" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" role="img" aria-label="{}">{body}</svg>"#,
        esc(aria),
        w = plot.w,
        h = plot.h
    )
}

fn item_svg(s: &mut String, item: &Item) {
    let _ = match item {
        Item::Line {
            from: (x1, y1),
            to: (x2, y2),
            stroke,
            title,
        } => match title {
            None => write!(
                s,
                r#"<line class="{}" x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}"/>"#,
                stroke.class()
            ),
            Some(t) => write!(
                s,
                r#"<line class="{}" x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}"><title>{}</title></line>"#,
                stroke.class(),
                esc(t)
            ),
        },
        Item::Path {
            runs,
            stroke,
            color,
        } => {
            let mut d = String::new();
            for run in runs {
                for (k, (x, y)) in run.iter().enumerate() {
                    let _ = write!(d, "{}{x:.1} {y:.1}", if k == 0 { "M" } else { "L" });
                }
            }
            write!(
                s,
                r#"<path class="{}" stroke="{color}" d="{d}"/>"#,
                stroke.class()
            )
        }
        Item::Frame { x, y, w, h } => write!(
            s,
            r#"<rect class="frame" x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}"/>"#
        ),
        Item::Rect {
            x,
            y,
            w,
            h,
            fill,
            title,
        } => write!(
            s,
            r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{fill}"><title>{}</title></rect>"#,
            esc(title)
        ),
        Item::Marker {
            at: (px, py),
            shape,
            r,
            color,
            title,
        } => {
            let t = format!("<title>{}</title>", esc(title));
            match shape {
                Shape::Square => write!(
                    s,
                    r#"<rect class="obstacle" x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}">{t}</rect>"#,
                    px - r,
                    py - r,
                    2.0 * r,
                    2.0 * r
                ),
                Shape::Diamond => write!(
                    s,
                    r#"<path class="marker" fill="{color}" d="M{:.1} {py:.1}L{px:.1} {:.1}L{:.1} {py:.1}L{px:.1} {:.1}Z">{t}</path>"#,
                    px - r,
                    py - r,
                    px + r,
                    py + r
                ),
                Shape::Cross => write!(
                    s,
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
                Shape::Circle => write!(
                    s,
                    r#"<circle class="marker" cx="{px:.1}" cy="{py:.1}" r="{r:.1}" fill="{color}">{t}</circle>"#
                ),
            }
        }
        Item::Label {
            at: (x, y),
            anchor,
            style,
            text,
        } => {
            let anchor = match anchor {
                Anchor::Start => "",
                Anchor::Middle => r#" text-anchor="middle""#,
                Anchor::End => r#" text-anchor="end""#,
            };
            write!(
                s,
                r#"<text class="{}" x="{x:.1}" y="{y:.1}"{anchor}>{}</text>"#,
                style.class(),
                esc(text)
            )
        }
    };
}

#[cfg(test)]
mod tests {
    use super::super::plot::Stroke;
    use super::*;

    #[test]
    fn a_plot_is_one_svg_element_with_its_lines_and_escaped_titles() {
        let mut p = Plot::new(200.0, 100.0, (0.0, 10.0), (0.0, 1.0));
        p.axes("s", true);
        p.hline(0.5, Stroke::Bound, "Ω+ <upper>");
        p.polyline(&[(0.0, 0.1), (5.0, 0.9)], Stroke::Series, "#0969da");
        let s = svg(&p, "a & b");
        assert!(s.starts_with("<svg class=\"plot\" width=\"200\" height=\"100\""));
        assert!(s.contains("aria-label=\"a &amp; b\""));
        assert!(s.contains("<title>Ω+ &lt;upper&gt;</title>"));
        assert!(s.contains("<path class=\"series\" stroke=\"#0969da\" d=\"M46.0 "));
        assert!(
            s.find("class=\"frame\"") < s.find("class=\"bound\""),
            "axes first"
        );
    }
}
