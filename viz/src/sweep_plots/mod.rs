//! `meshwatch tune --rrd` and `--png`: a parameter sweep drawn for a
//! reviewer. Two plots: the trade-off (median detection delay against false
//! isolations per pair-hour, one point per setting, the Pareto front
//! joined), and, per setting, the empirical distribution of the alarm rates
//! of nominal pairs against the bounds `Omega-`, `Omega+` (Corollary 2, or
//! the budget bounds) and `E[A]`.
//!
//! This module is the plot model both drawings share, plain data from
//! [`Sweep`]: labels, the front, the axes' ranges and ticks, which
//! distributions to show and their bars. `rrd` draws it for the Rerun
//! viewer, `png` as PNG files.

mod png;
mod rrd;

use std::collections::BTreeMap;

use meshwatch_analyze::AlarmBounds;
use meshwatch_analyze::{RateDistribution, Row, RATE_BINS};

pub use png::{alarm_rates_size, sweep_pngs, TRADEOFF_SIZE};
pub use rrd::{draw_sweep, SweepStats};
// Text set in the embedded font, for the HTML page's pictures as PNG too.
pub(crate) use png::typeset::{measure, Typeset};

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

/// Above this many settings, the distributions shown are those of the
/// Pareto front and of the defaults only.
pub(crate) const MAX_PANELS: usize = 9;
/// And never more than this many.
const MAX_FRONT_PANELS: usize = 12;
/// About this many bars per histogram.
const BARS: usize = 50;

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

/// A rate for a label, to three significant digits: the promise is
/// computed, so `0.009999999999274894` reads `0.01`.
pub(crate) fn rate_text(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (2.0 - v.abs().log10().floor()).clamp(0.0, 12.0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// What the trade-off cannot say when some logs have no ground truth
/// (every setting replays the same logs, so the first row tells), or
/// `None` when every log is scored.
pub(crate) fn scoring_note(rows: &[Row]) -> Option<String> {
    let r = rows.first()?;
    match r.scored_logs {
        s if s == r.logs => None,
        0 => Some(format!(
            "none of the {} logs has ground truth: detection delays and false isolations \
             are not measured and no setting is ranked",
            r.logs
        )),
        s => Some(format!(
            "{s} of the {} logs have ground truth: only they are scored",
            r.logs
        )),
    }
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
    fn rates_read_to_three_significant_digits() {
        assert_eq!(rate_text(0.009999999999274894), "0.01");
        assert_eq!(rate_text(0.0123456), "0.0123");
        assert_eq!(rate_text(2.5), "2.5");
        assert_eq!(rate_text(1234.6), "1235");
        assert_eq!(rate_text(0.0), "0");
    }

    #[test]
    fn the_note_says_how_many_logs_are_scored() {
        let mut r = row(&[("detector.tau", "3")], Some(1.0), 0.0, true);
        r.logs = 3;
        r.scored_logs = 3;
        assert_eq!(scoring_note(&[r.clone()]), None);
        r.scored_logs = 1;
        assert!(scoring_note(&[r.clone()])
            .unwrap()
            .starts_with("1 of the 3 logs"));
        r.scored_logs = 0;
        assert!(scoring_note(&[r]).unwrap().contains("no setting is ranked"));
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
