//! Does the model fit the log? The residual statistics of each pair's
//! opening, compared with what the paper's model promises of an honest
//! vehicle (docs/model.md, *Prediction and residual*): zero-mean residuals
//! with the Kalman theory's spread (eq:update_residual_distribution), fair
//! and independent signs (eq:binomial_probs), and so CUSIGN alarm rates at
//! `E[A]` (lem:CUSIGN_exp_AR).
//!
//! CUSIGN's false-isolation promise rests on the signs and on `E[A]` alone,
//! so they decide a misfit: a wrong damping, gain, `dt`, timing rule or
//! neighbour set biases the signs. The spread is a finding (`noise`): noise
//! levels stated in another convention change it and nothing CUSIGN
//! promises.
//!
//! A pair's opening is its residuals before its first verdict change, at
//! most [`OPENING`] of them. A model that does not fit a robot from the start
//! (a wrong `dt`, gains, noise or timing rule) shows there, before anything
//! could have been attacked; an attack that starts later does not.

use serde::Serialize;

use crate::observer::ELEMENTS;

/// Residuals of a pair's opening that are kept: 30 s at 10 Hz.
pub(crate) const OPENING: usize = 300;
/// Fewer residuals than this say nothing.
pub(crate) const MIN_SAMPLES: u64 = 30;
/// An alarm count off `E[A]` is a misfit only when chance gives a count as
/// far off less often than this (Poisson, with the alarms of half an
/// opening as the mean).
const ALARM_CHANCE: f64 = 1e-3;

/// `P(K >= k)` for a Poisson `K` of mean `lambda`.
fn poisson_at_least(k: f64, lambda: f64) -> f64 {
    if k <= 0.0 {
        return 1.0;
    }
    (1.0 - poisson_at_most(k - 1.0, lambda)).max(0.0)
}

/// `P(K <= k)` for a Poisson `K` of mean `lambda`, summed in logs (no
/// underflow of `e^-lambda` for the means an opening has).
fn poisson_at_most(k: f64, lambda: f64) -> f64 {
    if k < 0.0 {
        return 0.0;
    }
    if lambda <= 0.0 {
        return 1.0;
    }
    let mut log_term = -lambda;
    let mut total = log_term.exp();
    for i in 1..=(k as u64) {
        log_term += lambda.ln() - (i as f64).ln();
        total += log_term.exp();
    }
    total.min(1.0)
}

/// The opening is kept in blocks of this many residuals: the first block is
/// the pair's first seconds, before nearly any attack can have begun.
pub(crate) const BLOCK: usize = 50;

/// The residual statistics of one pair's opening.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OpeningStats {
    /// Residuals in the opening.
    pub n: u64,
    /// Positive residuals per element.
    pub positive: [u64; 4],
    /// Sign changes between consecutive nonzero residuals.
    pub switches: [u64; 4],
    /// Sum of the residuals per element.
    pub sum: [f64; 4],
    /// Sum of their squares per element.
    pub sum_sq: [f64; 4],
    /// CUSIGN alarms (both signs).
    pub alarms: [u64; 4],
    last_sign: [i8; 4],
    /// `|r|` of the four elements of each residual, for a spread that a few
    /// wild residuals (a filter still converging) do not move. A residual's
    /// four side by side, and the block's counts together, so that adding
    /// one writes two lines besides the pair's own: a probe of a hundred
    /// robots adds to thousands of pairs' openings, which no cache holds.
    abs: Vec<[f64; 4]>,
    /// Each block of [`BLOCK`] residuals' counts.
    blocks: Vec<Block>,
}

/// One block's counts per element.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Block {
    /// Positive residuals.
    positive: [u16; 4],
    /// Sign switches.
    switches: [u16; 4],
    /// CUSIGN alarms.
    alarms: [u16; 4],
}

impl OpeningStats {
    /// Adds a residual, with whether CUSIGN alarmed (either sign) on each
    /// element, up to `cap` of them; false once the opening is full.
    pub fn add(&mut self, residual: &[f64; 4], alarms: [bool; 4], cap: usize) -> bool {
        if self.n as usize >= cap {
            return false;
        }
        if self.n == 0 {
            // A hundred robots have ten thousand pairs in each bank: grown
            // by doubling, the spreads would hold 512 of the 300 an opening
            // keeps (BENCHMARKS.md, *Memory*).
            self.abs.reserve_exact(cap.min(OPENING));
        }
        if (self.n as usize).is_multiple_of(BLOCK) {
            self.blocks.push(Block::default());
        }
        self.n += 1;
        let block = self.blocks.last_mut().expect("pushed above");
        for q in 0..4 {
            let r = residual[q];
            let sign = (r > 0.0) as i8 - (r < 0.0) as i8;
            self.positive[q] += (sign > 0) as u64;
            block.positive[q] += (sign > 0) as u16;
            if sign != 0 {
                let switched = self.last_sign[q] == -sign;
                self.switches[q] += switched as u64;
                block.switches[q] += switched as u16;
                self.last_sign[q] = sign;
            }
            self.sum[q] += r;
            self.sum_sq[q] += r * r;
            let alarm = alarms[q];
            self.alarms[q] += alarm as u64;
            block.alarms[q] += alarm as u16;
        }
        self.abs.push(residual.map(f64::abs));
        true
    }

    /// `(2 positive - n)^2 / n` of element `q`: the squared z-score of the
    /// sign imbalance, about 1 for fair signs.
    pub fn sign_z2(&self, q: usize) -> f64 {
        let n = self.n as f64;
        let d = 2.0 * self.positive[q] as f64 - n;
        d * d / n.max(1.0)
    }

    /// The squared z-score of element `q`'s sign imbalance over block `b`,
    /// when that block is complete.
    pub fn block_sign_z2(&self, b: usize, q: usize) -> Option<f64> {
        let complete = (self.n as usize) >= (b + 1) * BLOCK;
        let positive = self.blocks.get(b).filter(|_| complete)?.positive[q] as f64;
        let n = BLOCK as f64;
        Some((2.0 * positive - n).powi(2) / n)
    }

    /// The share of residuals of element `q` that `count` (one of a
    /// block's counts) counted over the blocks `from..to` (the last
    /// possibly incomplete), with the number of residuals.
    fn block_share(
        &self,
        count: fn(&Block) -> &[u16; 4],
        (from, to): (usize, usize),
        q: usize,
    ) -> (f64, f64) {
        let blocks = &self.blocks[from..to];
        let counted: u64 = blocks.iter().map(|b| count(b)[q] as u64).sum();
        let n = ((to * BLOCK).min(self.n as usize) - from * BLOCK) as f64;
        (counted as f64 / n.max(1.0), n)
    }

    /// The share of positive residuals of element `q` over the blocks
    /// `from..to`, with its count.
    fn share(&self, from: usize, to: usize, q: usize) -> (f64, f64) {
        self.block_share(|b| &b.positive, (from, to), q)
    }

    /// The share of sign switches of element `q` over the blocks `from..to`.
    fn switch_share(&self, from: usize, to: usize, q: usize) -> (f64, f64) {
        self.block_share(|b| &b.switches, (from, to), q)
    }

    /// CUSIGN alarms per residual of element `q` over the blocks `from..to`.
    fn alarm_share(&self, from: usize, to: usize, q: usize) -> (f64, f64) {
        self.block_share(|b| &b.alarms, (from, to), q)
    }

    /// The median `|r|` of element `q` over `0.6745`: the standard deviation
    /// of a normal residual, robust to outliers.
    pub fn robust_sd(&self, q: usize) -> f64 {
        median_over_normal(self.abs.iter().map(|a| a[q]).collect())
    }

    /// The mean of element `q`.
    pub fn mean(&self, q: usize) -> f64 {
        self.sum[q] / (self.n as f64).max(1.0)
    }
}

/// The median of `abs` (absolute residuals) over `0.6745`: the standard
/// deviation of a normal residual, robust to outliers; NaN for none.
pub(crate) fn robust_sd(abs: &[f64]) -> f64 {
    median_over_normal(abs.to_vec())
}

/// [`robust_sd`] of the values `v`, reordered.
fn median_over_normal(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    v[mid] / 0.674_489_75
}

/// One element's fit over a pair's opening.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ElementFit {
    /// The residual element, one of `px`, `py`, `vx`, `vy`.
    pub element: &'static str,
    /// Share of positive residuals (fair: 0.5).
    pub positive_share: f64,
    /// Share of consecutive residuals whose signs differ (independent: 0.5).
    pub switch_share: f64,
    /// Mean over the model's standard deviation.
    pub mean_over_sd: f64,
    /// Robust spread over the model's standard deviation (the Kalman
    /// theory, eq:update_residual_distribution).
    pub spread_ratio: f64,
    /// CUSIGN alarms per sample over `E[A+] + E[A-]`.
    pub alarm_ratio: f64,
}

/// Why the model does not fit a pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Misfit {
    /// Residual signs far from fair: the prediction is biased (a wrong
    /// timing rule, gains, `dt` or neighbour sets).
    BiasedSigns {
        /// The element.
        element: &'static str,
        /// Its share of positive residuals.
        positive_share: f64,
    },
    /// Consecutive signs far from independent (a filter other than the
    /// model's, or noise of another kind).
    DependentSigns {
        /// The element.
        element: &'static str,
        /// Its share of sign switches.
        switch_share: f64,
    },
    /// CUSIGN alarms far from `E[A+] + E[A-]` per sample (lem:CUSIGN_exp_AR):
    /// what the bounds are centred on does not hold.
    AlarmRate {
        /// The element.
        element: &'static str,
        /// Alarms per sample over `E[A+] + E[A-]`.
        alarm_ratio: f64,
    },
}

impl Misfit {
    /// The kind, as in the report's `kind`.
    pub fn kind(&self) -> &'static str {
        match self {
            Misfit::BiasedSigns { .. } => "biased_signs",
            Misfit::DependentSigns { .. } => "dependent_signs",
            Misfit::AlarmRate { .. } => "alarm_rate",
        }
    }
}

/// A pair's fit: its numbers, and what is wrong, if anything.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairFit {
    /// Residuals of the opening.
    pub samples: u64,
    /// The numbers of each element.
    pub elements: Vec<ElementFit>,
    /// What does not fit; empty when the model fits.
    pub misfits: Vec<Misfit>,
}

/// Compares a pair's opening with the model. `sd` is the Kalman theory's
/// standard deviation per element, `expected_alarms` `E[A+] + E[A-]`.
/// None when the opening is too short to say.
///
/// A sign share is a misfit only when both halves of the opening lean the
/// same way, each by `max(3.5 * 0.5 / sqrt(n), 0.15)`: a model that does not
/// fit does so from the start, while an attack that begins during the
/// opening biases only its later part. An opening shorter than two blocks is
/// judged whole. So is an alarm rate, when both halves
/// are outside `[E[A] / 2, 2 E[A]]` on the same side. The spread is not
/// judged here: it is reported (`spread_ratio`) against `sd`.
pub(crate) fn assess(stats: &OpeningStats, sd: [f64; 4], expected_alarms: f64) -> Option<PairFit> {
    if stats.n < MIN_SAMPLES {
        return None;
    }
    let n = stats.n as f64;
    let blocks = stats.blocks.len();
    let half = blocks.div_ceil(2);
    // Halves of at least a block each; a shorter opening is judged whole
    // (a trailing block of one residual would excuse any lean).
    let halves_apart = stats.n as usize >= 2 * BLOCK;
    let tolerance = |n: f64| (3.5 * 0.5 / n.sqrt()).max(0.15);
    let leans = |(share, n): (f64, f64)| {
        let d = share - 0.5;
        if d.abs() > tolerance(n) {
            d.signum()
        } else {
            0.0
        }
    };
    let mut elements = Vec::with_capacity(4);
    let mut misfits = Vec::new();
    for (q, &element) in ELEMENTS.iter().enumerate() {
        let positive_share = stats.positive[q] as f64 / n;
        let switch_share = stats.switches[q] as f64 / (n - 1.0).max(1.0);
        let spread_ratio = stats.robust_sd(q) / sd[q];
        let halves = |f: &dyn Fn(usize, usize) -> (f64, f64), whole: f64| {
            if halves_apart {
                (leans(f(0, half)), leans(f(half, blocks)))
            } else {
                let w = leans((whole, n));
                (w, w)
            }
        };
        let (first, second) = halves(&|a, b| stats.share(a, b, q), positive_share);
        if first != 0.0 && first == second {
            misfits.push(Misfit::BiasedSigns {
                element,
                positive_share,
            });
        }
        let (first, second) = halves(&|a, b| stats.switch_share(a, b, q), switch_share);
        if first != 0.0 && first == second {
            misfits.push(Misfit::DependentSigns {
                element,
                switch_share,
            });
        }
        let alarm_ratio = stats.alarms[q] as f64 / n / expected_alarms;
        // Off by more than a factor of two, and by more than chance allows
        // a count of that size: at a large tau, E[A] is small and half an
        // opening expects about one alarm, so two would be "twice E[A]".
        let off = |(rate, n): (f64, f64)| {
            let ratio = rate / expected_alarms;
            let (k, lambda) = ((rate * n).round(), expected_alarms * n);
            if ratio > 2.0 && poisson_at_least(k, lambda) < ALARM_CHANCE {
                1.0
            } else if ratio < 0.5 && poisson_at_most(k, lambda) < ALARM_CHANCE {
                -1.0
            } else {
                0.0
            }
        };
        let (first, second) = if halves_apart {
            (
                off(stats.alarm_share(0, half, q)),
                off(stats.alarm_share(half, blocks, q)),
            )
        } else {
            let w = off((alarm_ratio * expected_alarms, n));
            (w, w)
        };
        if first != 0.0 && first == second && n >= 100.0 {
            misfits.push(Misfit::AlarmRate {
                element,
                alarm_ratio,
            });
        }
        elements.push(ElementFit {
            element,
            positive_share,
            switch_share,
            mean_over_sd: stats.mean(q) / sd[q],
            spread_ratio,
            alarm_ratio,
        });
    }
    Some(PairFit {
        samples: stats.n,
        elements,
        misfits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_tails_are_the_sums_of_their_terms() {
        let e = (-1.0f64).exp();
        assert!((poisson_at_most(0.0, 1.0) - e).abs() < 1e-12);
        assert!((poisson_at_most(1.0, 1.0) - 2.0 * e).abs() < 1e-12);
        assert!((poisson_at_least(0.0, 3.0) - 1.0).abs() < 1e-12);
        assert!((poisson_at_least(1.0, 1.0) - (1.0 - e)).abs() < 1e-12);
        // Large means do not underflow: the median of a mean of 200.
        let half = poisson_at_most(200.0, 200.0);
        assert!(half > 0.5 && half < 0.54, "{half}");
    }

    #[test]
    fn two_alarms_where_one_is_expected_are_chance_not_a_misfit() {
        // Half an opening at tau = 8 (E[A] = 1/72) over 56 residuals
        // expects 0.78 alarms: two are "2.6 x E[A]" but happen 18 % of the
        // time. Twenty-six where 12.5 are expected (tau = 3) do not.
        let lambda = 56.0 / 72.0;
        assert!(poisson_at_least(2.0, lambda) > 0.1);
        assert!(poisson_at_least(26.0, 12.5) < ALARM_CHANCE);
    }
}
