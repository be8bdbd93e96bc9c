//! `meshwatch tune --rrd`: a parameter sweep drawn for a reviewer. Two
//! plots: the trade-off (median detection delay against false isolations per
//! pair-hour, one point per setting, the Pareto front joined), and, per
//! setting, the empirical distribution of the alarm rates of nominal pairs
//! against the bounds `Omega-`, `Omega+` (eq:bounds, Corollary 2; or the
//! budget bounds) and `E[A]`.
//!
//! The trade-off is a 2D view, whose scene has no axes of its own: the plot
//! is drawn into a box of [`BOX_W`] x [`BOX_H`] scene units with its axes,
//! ticks and titles as lines and labels. The distributions are bar charts,
//! whose view has numeric axes: the histogram in percent of the samples per
//! bar, and each bound a thin bar taller than the histogram. The first view
//! puts the trade-off and this key across the top and the distributions in
//! two rows below.
//!
//! The layout helpers (labels, the front, which distributions to show, the
//! bars) are shared with the PNG plots of [`crate::png`].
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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use meshwatch_analyze::AlarmBounds;
use meshwatch_analyze::{RateDistribution, Row, RATE_BINS};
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

use crate::VizError;

/// What a sweep drawing shows: plain data from `meshwatch_analyze::sweep`.
#[derive(Clone, Copy, Debug)]
pub struct Sweep<'a> {
    /// One row per setting, Pareto front marked.
    pub rows: &'a [Row],
    /// The alarm-rate distribution of each setting (matched by setting).
    pub rates: &'a [RateDistribution],
    /// The settings that leave the mission as it is, marked as defaults.
    pub defaults: &'a [BTreeMap<String, String>],
    /// The recording's name.
    pub name: &'a str,
}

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

/// Above this many settings, the distributions shown are those of the
/// Pareto front and of the defaults only.
pub(crate) const MAX_PANELS: usize = 9;
/// And never more than this many.
const MAX_FRONT_PANELS: usize = 12;
/// About this many bars per histogram.
const BARS: usize = 50;

/// The trade-off's plot box, scene units.
pub(crate) const BOX_W: f32 = 160.0;
pub(crate) const BOX_H: f32 = 100.0;

const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color(Rgba32(u32::from_be_bytes([r, g, b, 255])))
}

/// The colours of both drawings, as RGB.
pub(crate) mod colours {
    pub(crate) const FRONT: [u8; 3] = [230, 120, 0];
    pub(crate) const DOMINATED: [u8; 3] = [120, 120, 130];
    pub(crate) const DEFAULTS: [u8; 3] = [30, 110, 230];
    pub(crate) const BOUND: [u8; 3] = [220, 30, 30];
    pub(crate) const EXPECTED: [u8; 3] = [110, 110, 110];
    pub(crate) const RATES: [[u8; 3]; 2] = [[60, 130, 200], [230, 150, 40]];
    pub(crate) const AXIS: [u8; 3] = [150, 150, 150];
}

fn colour([r, g, b]: [u8; 3]) -> Color {
    rgb(r, g, b)
}

/// A detection delay as the trade-off places it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Delay {
    Finite(f64),
    /// More than half the attacks were missed: the median is infinite.
    Missed,
    /// The logs have no attack to detect.
    NoAttack,
}

impl Delay {
    pub(crate) fn of(d: Option<f64>) -> Delay {
        match d {
            Some(d) if d.is_finite() => Delay::Finite(d),
            Some(_) => Delay::Missed,
            None => Delay::NoAttack,
        }
    }
}

/// How each grid key is written in a label: its last part (`tau` for
/// `detector.tau`) unless two keys share it (`detector.ell`,
/// `signature.ell`), then in full.
pub(crate) fn short_keys(rows: &[Row]) -> BTreeMap<String, String> {
    let keys: Vec<&String> = rows
        .first()
        .map_or(Vec::new(), |r| r.setting.keys().collect());
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    keys.iter()
        .map(|k| {
            let l = last(k);
            let shared = keys.iter().filter(|o| last(o) == l).count() > 1;
            ((*k).clone(), if shared { (*k).clone() } else { l })
        })
        .collect()
}

/// `tau=3 ell=100`.
pub(crate) fn label(keys: &BTreeMap<String, String>, setting: &BTreeMap<String, String>) -> String {
    let parts: Vec<String> = setting
        .iter()
        .map(|(k, v)| format!("{}={v}", keys.get(k).map_or(k.as_str(), String::as_str)))
        .collect();
    if parts.is_empty() {
        "(no grid)".to_string()
    } else {
        parts.join(" ")
    }
}

/// The rows on the Pareto front, in order of false isolations, then delay.
pub(crate) fn front(rows: &[Row]) -> Vec<usize> {
    let mut f: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].pareto).collect();
    f.sort_by(|&a, &b| {
        let (ra, rb) = (&rows[a], &rows[b]);
        ra.false_isolations_per_pair_hour
            .total_cmp(&rb.false_isolations_per_pair_hour)
            .then(
                ra.median_detection_delay_s
                    .unwrap_or(0.0)
                    .total_cmp(&rb.median_detection_delay_s.unwrap_or(0.0)),
            )
    });
    f
}

/// "1, 2, 5 times a power of ten" ticks covering `[lo, hi]`, about `n`.
pub(crate) fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !lo.is_finite() || !hi.is_finite() || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let exp = raw.log10().floor() as i32;
    let mag = 10f64.powi(exp);
    let m = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|m| m * mag >= raw)
        .unwrap_or(10.0);
    let step = m * mag;
    // k m / 10^-exp rounds to the nearest of the decimal value, k m 10^exp
    // need not (0.6000000000000001).
    let value = |k: i64| {
        if exp < 0 {
            k as f64 * m / 10f64.powi(-exp)
        } else {
            k as f64 * step
        }
    };
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(value).collect()
}

/// A tick value with as many decimals as its step needs.
pub(crate) fn tick_text(v: f64, ticks: &[f64]) -> String {
    let step = if ticks.len() > 1 {
        (ticks[1] - ticks[0]).abs()
    } else {
        v.abs().max(1.0)
    };
    let decimals = (-step.log10().floor()).clamp(0.0, 6.0) as usize;
    format!("{v:.decimals$}")
}

/// The trade-off's data ranges: x false isolations per pair-hour, y median
/// detection delay, s. `missed_y` is where settings whose median delay is
/// infinite are placed, above the finite ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Ranges {
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub missed_y: f64,
    /// The top of the finite delays' part of the axis.
    pub finite_top: f64,
    /// The promised false-isolation rate, when every setting shares one.
    pub budget: Option<f64>,
}

impl Ranges {
    pub(crate) fn of(rows: &[Row]) -> Ranges {
        // The promise is computed from the bounds in force, so settings that
        // share a budget promise nearly, not exactly, the same.
        let budget = rows.first().map(|r| r.promised_per_pair_hour).filter(|b| {
            *b > 0.0
                && rows
                    .iter()
                    .all(|r| (r.promised_per_pair_hour - b).abs() <= 1e-3 * b.abs())
        });
        let x_max = rows
            .iter()
            .map(|r| r.false_isolations_per_pair_hour)
            .chain(budget)
            .fold(0.0, f64::max);
        let finite: Vec<f64> = rows
            .iter()
            .filter_map(|r| match Delay::of(r.median_detection_delay_s) {
                Delay::Finite(d) => Some(d),
                _ => None,
            })
            .collect();
        let y_max = finite
            .iter()
            .copied()
            .chain(
                rows.iter()
                    .filter_map(|r| r.worst_detection_delay_s.filter(|d| d.is_finite())),
            )
            .fold(0.0, f64::max);
        let y_min = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let no_attack = rows
            .iter()
            .any(|r| Delay::of(r.median_detection_delay_s) == Delay::NoAttack);
        // Delays far from 0 are shown from a little below the smallest, so
        // that settings a tenth of a second apart stay apart.
        let y0 = if !no_attack && y_min.is_finite() && y_min > 0.5 * y_max {
            (y_min - 0.25 * (y_max - y_min).max(0.1 * y_max)).max(0.0)
        } else {
            0.0
        };
        let x1 = if x_max > 0.0 { x_max * 1.15 } else { 1.0 };
        let y1 = if y_max > 0.0 {
            y_max + 0.15 * (y_max - y0)
        } else {
            1.0
        };
        let any_missed = rows
            .iter()
            .any(|r| Delay::of(r.median_detection_delay_s) == Delay::Missed);
        Ranges {
            x: (0.0, x1),
            y: (
                y0,
                if any_missed {
                    y1 + 0.12 * (y1 - y0)
                } else {
                    y1
                },
            ),
            missed_y: y1 + 0.06 * (y1 - y0),
            finite_top: y1,
            budget,
        }
    }

    /// Where a row's point sits, in data units.
    pub(crate) fn point(&self, r: &Row) -> (f64, f64) {
        let y = match Delay::of(r.median_detection_delay_s) {
            Delay::Finite(d) => d,
            Delay::Missed => self.missed_y,
            Delay::NoAttack => 0.0,
        };
        (r.false_isolations_per_pair_hour, y)
    }
}

/// One distribution panel: which setting, and its histogram ready to draw.
pub(crate) struct Panel<'a> {
    pub rates: &'a RateDistribution,
    /// The setting, tagged `Pareto front` and `defaults` where it is.
    pub title: String,
    pub bars: Bars,
}

/// A histogram for display: bars from `x0` of width `width`, per series the
/// percent of its samples in each bar.
pub(crate) struct Bars {
    pub x0: f64,
    pub width: f64,
    /// `("A± (all 8 rates)", shares)`, or `A+` and `A-` apart.
    pub series: Vec<(&'static str, Vec<f64>)>,
    /// The range shown: the data and every bound, with a margin.
    pub range: (f64, f64),
    /// Every distinct bound, with what it is (`Ω-`, `E[A]`, `Ω+`).
    pub marks: Vec<(f64, Mark)>,
    /// Share of the counted rates outside the bounds.
    pub outside: f64,
    pub samples: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Mark {
    Lower,
    Expected,
    Upper,
}

impl Mark {
    pub(crate) fn text(self) -> &'static str {
        match self {
            Mark::Lower => "Ω-",
            Mark::Expected => "E[A]",
            Mark::Upper => "Ω+",
        }
    }
}

impl Bars {
    pub(crate) fn of(d: &RateDistribution) -> Bars {
        let pooled = d.bounds.iter().all(|b| b.plus == b.minus);
        let sets: Vec<&AlarmBounds> = d.bounds.iter().flat_map(|b| [&b.plus, &b.minus]).collect();
        let mut marks: Vec<(f64, Mark)> = Vec::new();
        for b in &sets {
            for m in [
                (b.lower, Mark::Lower),
                (b.expected, Mark::Expected),
                (b.upper, Mark::Upper),
            ] {
                if m.0.is_finite() && !marks.iter().any(|o| (o.0 - m.0).abs() < 1e-12) {
                    marks.push(m);
                }
            }
        }
        let nonzero = |c: &[u64]| {
            (
                c.iter().position(|&n| n > 0),
                c.iter().rposition(|&n| n > 0),
            )
        };
        let bin = 1.0 / RATE_BINS as f64;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in [&d.plus, &d.minus] {
            if let (Some(a), Some(b)) = nonzero(c) {
                lo = lo.min(a as f64 * bin);
                hi = hi.max((b + 1) as f64 * bin);
            }
        }
        for (v, _) in &marks {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        let pad = ((hi - lo) * 0.08).max(2.0 * bin);
        let (lo, hi) = ((lo - pad).max(0.0), (hi + pad).min(1.0));
        let per_bar = (((hi - lo) / bin / BARS as f64).ceil() as usize).max(1);
        let first = ((lo / bin) as usize / per_bar) * per_bar;
        let n_bars = ((hi / bin).ceil() as usize)
            .saturating_sub(first)
            .div_ceil(per_bar);
        let shares = |counts: &[u64]| -> Vec<f64> {
            let total: u64 = counts.iter().sum();
            (0..n_bars)
                .map(|k| {
                    let from = (first + k * per_bar).min(RATE_BINS);
                    let to = (from + per_bar).min(RATE_BINS);
                    let n: u64 = counts[from..to].iter().sum();
                    if total > 0 {
                        100.0 * n as f64 / total as f64
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let series = if pooled {
            let both: Vec<u64> = d.plus.iter().zip(&d.minus).map(|(a, b)| a + b).collect();
            vec![("A± (all 8 rates)", shares(&both))]
        } else {
            vec![
                ("A+ (4 rates)", shares(&d.plus)),
                ("A- (4 rates)", shares(&d.minus)),
            ]
        };
        Bars {
            x0: first as f64 * bin,
            width: per_bar as f64 * bin,
            series,
            range: (lo, hi),
            marks,
            outside: d.share_outside(),
            samples: d.samples,
        }
    }

    /// The tallest bar, percent.
    pub(crate) fn peak(&self) -> f64 {
        self.series
            .iter()
            .flat_map(|(_, s)| s.iter().copied())
            .fold(0.0, f64::max)
    }
}

/// The distributions to show: every setting's when there are at most
/// [`MAX_PANELS`], else those of the Pareto front (at most
/// [`MAX_FRONT_PANELS`], spread along it) and of the defaults; in the order
/// of the rows.
pub(crate) fn panels<'a>(sweep: &Sweep<'a>) -> Vec<Panel<'a>> {
    let keys = short_keys(sweep.rows);
    let row_of = |d: &RateDistribution| sweep.rows.iter().find(|r| r.setting == d.setting);
    let is_default = |d: &RateDistribution| sweep.defaults.contains(&d.setting);
    let chosen: Vec<&RateDistribution> = if sweep.rates.len() <= MAX_PANELS {
        sweep.rates.iter().collect()
    } else {
        let f = front(sweep.rows);
        let keep = f.len().min(MAX_FRONT_PANELS);
        let picked: Vec<&BTreeMap<String, String>> = (0..keep)
            .map(|k| {
                let i = if keep > 1 {
                    k * (f.len() - 1) / (keep - 1)
                } else {
                    0
                };
                &sweep.rows[f[i]].setting
            })
            .collect();
        let mut chosen: Vec<&RateDistribution> = sweep
            .rows
            .iter()
            .filter_map(|r| sweep.rates.iter().find(|d| d.setting == r.setting))
            .filter(|d| picked.contains(&&d.setting) || is_default(d))
            .collect();
        chosen.dedup_by(|a, b| a.setting == b.setting);
        chosen
    };
    chosen
        .into_iter()
        .map(|d| {
            let pareto = row_of(d).is_some_and(|r| r.pareto);
            let default = is_default(d);
            let mut title = label(&keys, &d.setting);
            for (on, tag) in [(pareto, "Pareto front"), (default, "defaults")] {
                if on {
                    title.push_str(&format!(" · {tag}"));
                }
            }
            Panel {
                rates: d,
                title,
                bars: Bars::of(d),
            }
        })
        .collect()
}

/// Columns of a grid of `n` distribution panels.
pub(crate) fn columns(n: usize) -> usize {
    match n {
        0..=1 => 1,
        2..=4 => 2,
        _ => 3,
    }
}

/// Beside the destination, so that the rename stays on one file system; it
/// keeps the destination's extension (the PNG encoder goes by it).
pub(crate) fn temporary_path(dest: &Path) -> PathBuf {
    let stem = dest
        .file_stem()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let ext = dest
        .extension()
        .map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
    dest.with_file_name(format!(".{stem}.{}.tmp{ext}", std::process::id()))
}

/// Moves a finished temporary file into place.
pub(crate) fn put_in_place(tmp: &Path, dest: &Path) -> Result<u64, VizError> {
    let io = |what: String| move |source| VizError::Io { what, source };
    let size = std::fs::metadata(tmp)
        .map_err(io(format!("reading {}", tmp.display())))?
        .len();
    std::fs::rename(tmp, dest).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        io(format!("moving {} to {}", tmp.display(), dest.display()))(e)
    })?;
    Ok(size)
}

/// Writes the sweep to the `.rrd` file `dest` (through a temporary file
/// beside it, renamed when complete).
pub fn draw_sweep(sweep: &Sweep<'_>, dest: &Path) -> Result<SweepStats, VizError> {
    let tmp = temporary_path(dest);
    let result = write_rrd(sweep, &tmp, dest);
    match result {
        Ok((settings, distributions, entities)) => Ok(SweepStats {
            settings,
            distributions,
            entities,
            bytes: put_in_place(&tmp, dest)?,
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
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
    let rows = sweep.rows;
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
                .with_labels([format!("promised: {b} per pair-hour")])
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
    format!(
        "\
## {name}

**Trade-off** (top left): one point per setting, labelled by its values in the order the view's \
title names the keys (settings at one place share a label). x: false isolations (an honest robot \
held compromised) per pair-hour of honest pairs; y: the median over attacked robots and logs of the \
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(setting: &[(&str, &str)], delay: Option<f64>, fi: f64, pareto: bool) -> Row {
        Row {
            setting: setting
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            median_detection_delay_s: delay,
            worst_detection_delay_s: delay.map(|d| d + 1.0),
            false_isolations_per_pair_hour: fi,
            promised_per_pair_hour: 0.01,
            pareto,
            ..Row::default()
        }
    }

    #[test]
    fn keys_are_shortened_unless_two_share_a_last_part() {
        let r = row(
            &[
                ("detector.ell", "80"),
                ("signature.ell", "30"),
                ("detector.tau", "3"),
            ],
            Some(1.0),
            0.0,
            true,
        );
        let keys = short_keys(std::slice::from_ref(&r));
        assert_eq!(
            label(&keys, &r.setting),
            "detector.ell=80 tau=3 signature.ell=30"
        );
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 1.0, 5), [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let t = ticks(0.0, 0.0115, 6);
        assert_eq!(t.len(), 6, "{t:?}");
        assert_eq!(tick_text(t[1], &t), "0.002");
        assert_eq!(tick_text(10.0, &[0.0, 10.0]), "10");
    }

    #[test]
    fn the_front_runs_in_order_of_false_isolations() {
        let rows = [
            row(&[("a.x", "1")], Some(5.0), 0.0, true),
            row(&[("a.x", "2")], Some(2.0), 0.5, true),
            row(&[("a.x", "3")], Some(6.0), 0.6, false),
            row(&[("a.x", "4")], Some(3.0), 0.2, true),
        ];
        assert_eq!(front(&rows), [0, 3, 1]);
        let r = Ranges::of(&rows);
        assert_eq!(r.budget, Some(0.01));
        assert!((r.x.1 - 0.6 * 1.15).abs() < 1e-12);
        assert_eq!(r.y.0, 0.0, "delays from 2 to 7 s are shown from 0");
        assert!((r.y.1 - 7.0 * 1.15).abs() < 1e-12, "worst delays count");
        let close = [
            row(&[("a.x", "1")], Some(3.7), 0.0, true),
            row(&[("a.x", "2")], Some(4.6), 0.0, false),
        ];
        let r = Ranges::of(&close);
        assert!(r.y.0 > 3.0 && r.y.0 < 3.7, "{:?}", r.y);
    }

    #[test]
    fn a_missed_median_sits_above_every_finite_delay() {
        let rows = [
            row(&[("a.x", "1")], Some(f64::INFINITY), 0.0, true),
            row(&[("a.x", "2")], Some(4.0), 0.1, true),
        ];
        let r = Ranges::of(&rows);
        let (_, y) = r.point(&rows[0]);
        assert!(y > 5.0 && y < r.y.1, "{y} in {:?}", r.y);
        assert!(r.y.0 < 4.0);
    }

    #[test]
    fn bars_cover_the_data_and_the_bounds_in_percent() {
        let b = AlarmBounds {
            expected: 0.07,
            lower: 0.0145,
            upper: 0.1742,
        };
        let mut d = RateDistribution::new(&[]);
        d.bounds.push(meshwatch_analyze::RateBounds {
            logs: vec!["a".into()],
            plus: b,
            minus: b,
        });
        d.plus[70] = 30;
        d.minus[60] = 10;
        d.plus[300] = 10;
        let bars = Bars::of(&d);
        assert_eq!(bars.series.len(), 1, "pooled: the signs share their bounds");
        let total: f64 = bars.series[0].1.iter().sum();
        assert!((total - 100.0).abs() < 1e-9, "{total}");
        assert!(
            bars.range.0 < 0.0145 && bars.range.1 > 0.301,
            "{:?}",
            bars.range
        );
        assert!(bars.series[0].1.len() <= BARS + 1);
        assert_eq!(bars.marks.len(), 3);
        assert!((bars.outside - 0.2).abs() < 1e-12);
    }

    #[test]
    fn the_temporary_path_keeps_the_extension() {
        let t = temporary_path(Path::new("/x/tradeoff.png"));
        assert_eq!(t.parent(), Some(Path::new("/x")));
        assert_eq!(t.extension().unwrap(), "png");
        assert!(t
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".tradeoff."));
    }

    #[test]
    fn many_settings_show_the_front_and_the_defaults_only() {
        let rows: Vec<Row> = (0..20)
            .map(|i| {
                let v = i.to_string();
                row(
                    &[("a.x", v.as_str())],
                    Some(20.0 - i as f64),
                    i as f64,
                    i % 4 == 0,
                )
            })
            .collect();
        let rates: Vec<RateDistribution> = rows
            .iter()
            .map(|r| {
                let s: Vec<(String, String)> = r.setting.clone().into_iter().collect();
                RateDistribution::new(&s)
            })
            .collect();
        let defaults = [rows[7].setting.clone()];
        let sweep = Sweep {
            rows: &rows,
            rates: &rates,
            defaults: &defaults,
            name: "t",
        };
        let shown: Vec<String> = panels(&sweep).into_iter().map(|p| p.title).collect();
        assert_eq!(
            shown,
            [
                "x=0 · Pareto front",
                "x=4 · Pareto front",
                "x=7 · defaults",
                "x=8 · Pareto front",
                "x=12 · Pareto front",
                "x=16 · Pareto front",
            ]
        );
        let few = Sweep {
            rates: &rates[..MAX_PANELS],
            ..sweep
        };
        assert_eq!(panels(&few).len(), MAX_PANELS, "all of them");
    }
}
