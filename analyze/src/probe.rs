//! Which timing rule a log follows, found from the residuals of its opening
//! (docs/model.md, *Prediction and residual*).
//!
//! The opening of the log is replayed once per candidate rule
//! ([`Timing::ALL`]), detectors running but deciding nothing. Under the rule
//! the robots really followed, the residuals are the Kalman filter's
//! innovations (eq:update_residual_distribution), so their signs are fair
//! (eq:binomial_probs); under a wrong one the prediction misses what the
//! neighbours' springs did in between, and the signs lean one way while the
//! mesh moves. The statistic is the median, over pairs and elements, of the
//! squared z-score of the sign imbalance: about 0.45 for fair signs whatever
//! the noise, and robust to the few pairs an early attack may bias.

use std::sync::Arc;

use serde::Serialize;

use crate::clock::ClockMap;
use crate::fit::MIN_SAMPLES;
use crate::model::timing::Timing;
use crate::replay::{LogEvent, Profile, Replay, ReplayOptions, RobotTable};
use crate::setup::DetectorSetup;

/// The opening replayed: this long from the first stamp, s...
const WINDOW_S: f64 = 30.0;
/// ...or longer, up to [`MAX_WINDOW_S`], until this many residuals.
const MIN_RESIDUALS: u64 = 2000;
const MAX_WINDOW_S: f64 = 120.0;
/// A median squared z-score below this is fair signs: rules that all stay
/// below it cannot be told apart (the mesh hardly moved).
const FAIR: f64 = 1.0;

/// How well one rule fits the opening.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RuleFit {
    /// The rule.
    pub rule: Timing,
    /// Residuals of pairs with enough of them.
    pub residuals: u64,
    /// Median over pairs and elements of `(2 positive - n)^2 / n`, over the
    /// block of each pair's residuals that decided (its first
    /// fifty, unless the mesh hardly moved then).
    pub sign_imbalance: f64,
    /// Share of positive residuals per element, pooled over pairs.
    pub positive_share: [f64; 4],
}

/// The timing rule found in a log.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimingFit {
    /// The rule used.
    pub chosen: Timing,
    /// False when no rule fitted better than another (all fair, or none).
    pub decided: bool,
    /// Whether any two robots' stamps coincided: when none did, the same
    /// step is the latest broadcast before.
    pub coinciding_stamps: bool,
    /// The opening replayed, s from the log's first message.
    pub window_s: [f64; 2],
    /// Every rule's fit.
    pub candidates: Vec<RuleFit>,
}

/// The opening of a log replayed under every rule.
pub struct TimingProbe {
    replays: Vec<(Timing, Replay)>,
    first: Option<f64>,
    last: f64,
    /// Stamp at which the fit was last checked, s.
    checked: f64,
    settled: bool,
}

impl TimingProbe {
    /// A probe of a log whose first message was logged at `start_ns`.
    pub fn new(
        setup: &DetectorSetup,
        profile: Profile,
        robots: &RobotTable,
        start_ns: u64,
        clocks: &ClockMap,
    ) -> Self {
        let options = ReplayOptions {
            probe: true,
            clocks: clocks.clone(),
            ..ReplayOptions::default()
        };
        let replays = Timing::ALL
            .into_iter()
            .map(|rule| {
                let mut s = setup.clone();
                s.timing = rule;
                let replay = Replay::new(
                    Arc::new(s),
                    profile,
                    robots.clone(),
                    start_ns,
                    options.clone(),
                );
                (rule, replay)
            })
            .collect();
        TimingProbe {
            replays,
            first: None,
            last: 0.0,
            checked: 0.0,
            settled: false,
        }
    }

    /// Feeds one record of the opening, logged at `log_time_ns`; false once the opening is complete
    /// (the record is then not used): 30 s and 2000 residuals,
    /// longer while the rules cannot be told apart, up to 120 s.
    pub fn push(&mut self, event: LogEvent<'_>, log_time_ns: u64) -> bool {
        if self.settled {
            return false;
        }
        let now = self.replays[0].1.latest_s();
        if let Some(f) = self.first {
            let span = now - f;
            if span > MAX_WINDOW_S {
                self.settled = true;
                return false;
            }
            if span > WINDOW_S
                && self.replays[0].1.residuals() >= MIN_RESIDUALS
                && now - self.checked >= 1.0
            {
                self.checked = now;
                if self.fit().decided {
                    self.settled = true;
                    return false;
                }
            }
        }
        for (_, r) in &mut self.replays {
            r.push_at(event, log_time_ns);
        }
        let now = self.replays[0].1.latest_s();
        if self.first.is_none() && self.replays[0].1.residuals() > 0 {
            self.first = Some(now);
        }
        self.last = now;
        true
    }

    /// The rule that fits best, with every rule's numbers.
    pub fn finish(self) -> TimingFit {
        self.fit()
    }

    fn fit(&self) -> TimingFit {
        let coinciding = self
            .replays
            .iter()
            .find(|(r, _)| *r == Timing::SameStep)
            .is_some_and(|(_, replay)| {
                let (all, coincident) = replay.lookups();
                2 * coincident > all
            });
        // The first block decides when the mesh moved in it; a later one
        // when it did not.
        let blocks = self
            .replays
            .iter()
            .flat_map(|(_, r)| r.openings())
            .map(|s| s.n as usize / crate::fit::BLOCK)
            .max()
            .unwrap_or(0)
            .max(1);
        let mut candidates = Vec::new();
        let mut chosen = Timing::SameStep;
        let mut decided = false;
        for block in 0..blocks {
            let fits: Vec<RuleFit> = self
                .replays
                .iter()
                .map(|(rule, replay)| rule_fit(*rule, replay, block))
                .collect();
            let (rule, settled) = choose(&fits, coinciding);
            if block == 0 || settled {
                candidates = fits;
                chosen = rule;
                decided = settled;
            }
            if settled {
                break;
            }
        }
        TimingFit {
            chosen,
            decided,
            coinciding_stamps: coinciding,
            window_s: [self.first.unwrap_or(0.0), self.last],
            candidates,
        }
    }
}

/// A rule's fit over block `block` of every pair's residuals
/// ([`crate::fit::BLOCK`] of them): the pairs' first seconds for block 0,
/// before nearly any attack or task can have begun.
fn rule_fit(rule: Timing, replay: &Replay, block: usize) -> RuleFit {
    let mut z2 = Vec::new();
    let (mut n, mut positive) = (0u64, [0u64; 4]);
    for stats in replay.openings() {
        for q in 0..4 {
            if let Some(z) = stats.block_sign_z2(block, q) {
                z2.push(z);
            }
        }
        if stats.n >= MIN_SAMPLES {
            n += stats.n;
            for (q, p) in positive.iter_mut().enumerate() {
                *p += stats.positive[q];
            }
        }
    }
    z2.sort_by(|a, b| a.total_cmp(b));
    RuleFit {
        rule,
        residuals: n,
        sign_imbalance: z2.get(z2.len() / 2).copied().unwrap_or(f64::NAN),
        positive_share: positive.map(|p| p as f64 / (n as f64).max(1.0)),
    }
}

/// The rule to use, and whether the opening decided it. Two rules pick the
/// same broadcasts on most logs: with coinciding stamps the latest broadcast
/// before is the one of the step before, and without them the same step is
/// the latest before. Such a pair that both fit counts as one rule, named
/// for what the stamps show.
fn choose(candidates: &[RuleFit], coinciding: bool) -> (Timing, bool) {
    let finite = || candidates.iter().filter(|c| c.sign_imbalance.is_finite());
    let Some(best) = finite().min_by(|a, b| a.sign_imbalance.total_cmp(&b.sign_imbalance)) else {
        return (Timing::SameStep, false);
    };
    let (twin, name) = if coinciding {
        (
            (Timing::LatestBefore, Timing::OneStepLate),
            Timing::OneStepLate,
        )
    } else {
        (
            (Timing::SameStep, Timing::LatestBefore),
            Timing::LatestBefore,
        )
    };
    let is_twin = |r: Timing| r == twin.0 || r == twin.1;
    let one_rule = |a: Timing, b: Timing| a == b || (is_twin(a) && is_twin(b));
    let fair: Vec<Timing> = finite()
        .filter(|c| c.sign_imbalance <= FAIR)
        .map(|c| c.rule)
        .collect();
    let decided = !fair.is_empty() && fair.iter().all(|&r| one_rule(r, best.rule));
    // A twin that fits is named for what the stamps show, decided or not, so
    // that the replay picks what an on-board detector of that convention
    // picks.
    let twin_fits = fair.iter().filter(|r| is_twin(**r)).count() == 2;
    let chosen = if is_twin(best.rule) && (twin_fits || decided && fair.len() > 1) {
        name
    } else {
        best.rule
    };
    (chosen, decided)
}
