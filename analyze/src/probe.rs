//! Which timing rule a log follows, found from the residuals of its opening
//! (docs/model.md, *Prediction and residual*).
//!
//! The opening of the log is replayed under every candidate rule
//! ([`Timing::ALL`]), detectors running but deciding nothing. The rules
//! change nothing but the residuals there, so one replay forms them under
//! several rules at once ([`ReplayOptions::also_under`]): the opening is
//! replayed once per thread the probe runs on, not once per rule (once per
//! rule in the odometry profile, whose broadcasts the rule builds). Under the rule
//! the robots really followed, the residuals are the Kalman filter's
//! innovations (eq:update_residual_distribution), so their signs are fair
//! (eq:binomial_probs); under a wrong one the prediction misses what the
//! neighbours' springs did in between, and the signs lean one way while the
//! mesh moves. The statistic is the median, over pairs and elements, of the
//! squared z-score of the sign imbalance: about 0.45 for fair signs whatever
//! the noise, and robust to the few pairs an early attack may bias. It is
//! read per block of fifty residuals of each pair; every block that settles
//! a rule votes for it, and the most votes win.
//!
//! The same replays give the residual spread of the opening under the rule
//! chosen, from which the noise levels are measured (`noise`); a mission
//! that fixes the rule is probed under that rule alone, for the spread.

use std::sync::Arc;

use serde::Serialize;

use crate::fit::{OpeningStats, MIN_SAMPLES};
use crate::model::timing::Timing;
use crate::noise::measured_spread;
use crate::replay::{LogEvent, Profile, Replay, ReplayOptions, ResolvedBroadcast, RobotTable};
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
    /// Median over pairs and elements of `(2 positive - n)^2 / n`, over each
    /// pair's whole opening when that decided, or else over the block of
    /// fifty residuals that decided.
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
    /// The replays the rules are formed in; the first one's own rule is the
    /// first rule, whose replay times the opening.
    replays: Vec<Replay>,
    /// Each candidate rule, and the replay it is formed in.
    rules: Vec<(Timing, usize)>,
    /// The table the replays were made with, in which [`push_all`]
    /// resolves each received broadcast's names once for every rule's
    /// replay ([`Replay::push_received_at`]).
    ///
    /// [`push_all`]: TimingProbe::push_all
    table: RobotTable,
    /// Per record of the batch being pushed: whether its names resolved,
    /// and the ids.
    names: Vec<(bool, ResolvedBroadcast)>,
    first: Option<f64>,
    last: f64,
    /// Stamp at which the fit was last checked, s.
    checked: f64,
    settled: bool,
    /// `E[A+] + E[A-]`, for the fit of the openings the spread is measured on.
    expected_alarms: f64,
}

impl TimingProbe {
    /// A probe of a log whose first message was logged at `start_ns`, under
    /// the candidate `rules` (every rule, [`Timing::ALL`], when the mission
    /// leaves it to the log), formed in up to `replays` replays of the
    /// opening (the threads [`push_all`](Self::push_all) may use: two
    /// share the rules between two threads; as many as there are rules
    /// give each its own replay, which is the same fit). Of `log`, the
    /// replay options the log asks for (its clocks, whether it has
    /// transforms) are taken. Panics without a rule.
    pub fn new(
        setup: &DetectorSetup,
        profile: Profile,
        robots: &RobotTable,
        start_ns: u64,
        log: &ReplayOptions,
        (rules, replays): (&[Timing], usize),
    ) -> Self {
        assert!(!rules.is_empty(), "a timing probe needs a rule to try");
        // The odometry profile's broadcasts are built by the rule: one
        // replay each.
        let groups = match profile {
            Profile::Received => replays.clamp(1, rules.len()),
            Profile::Odometry => rules.len(),
        };
        let mut formed_in = Vec::with_capacity(rules.len());
        let replays = (0..groups)
            .map(|g| {
                // Contiguous shares, the larger ones last: the first
                // replay's thread also reads the records and checks the fit.
                let share = |g: usize| g * rules.len() / groups;
                let group = &rules[share(g)..share(g + 1)];
                formed_in.extend(group.iter().map(|&rule| (rule, g)));
                let mut s = setup.clone();
                s.timing = group[0];
                let options = ReplayOptions {
                    probe: true,
                    clocks: log.clocks.clone(),
                    transforms: log.transforms,
                    also_under: group[1..].to_vec(),
                    ..ReplayOptions::default()
                };
                Replay::new(Arc::new(s), profile, robots.clone(), start_ns, options)
            })
            .collect();
        TimingProbe {
            replays,
            rules: formed_in,
            table: robots.clone(),
            names: Vec::new(),
            first: None,
            last: 0.0,
            checked: 0.0,
            settled: false,
            expected_alarms: setup.expected_plus + setup.expected_minus,
        }
    }

    /// Feeds one record of the opening, logged at `log_time_ns`; false once the opening is complete
    /// (the record is then not used): 30 s and 2000 residuals,
    /// longer while the rules cannot be told apart, up to 120 s.
    pub fn push(&mut self, event: LogEvent<'_>, log_time_ns: u64) -> bool {
        if self.complete() {
            return false;
        }
        self.push_one((event, log_time_ns), &(false, ResolvedBroadcast::default()));
        true
    }

    /// One record to every rule's replay, on this thread, by its `names`
    /// when they resolved ([`feed`]).
    fn push_one(&mut self, event: (LogEvent<'_>, u64), names: &(bool, ResolvedBroadcast)) {
        for r in &mut self.replays {
            feed(r, event, names);
        }
        self.pushed();
    }

    /// [`push`](Self::push) of each record in turn, each with its log time;
    /// false once the opening is complete (the records from there on are
    /// not used). With `threaded`, the rules' replays are shared with a
    /// second thread: the first rule's replay runs ahead, and the others
    /// follow up to where it has come, so that the fit is checked where
    /// one record at a time would check it and the result is the same.
    pub fn push_all(&mut self, events: &[(LogEvent<'_>, u64)], threaded: bool) -> bool {
        let mut names = std::mem::take(&mut self.names);
        names.resize_with(events.len(), Default::default);
        for ((event, _), (ok, n)) in events.iter().zip(names.iter_mut()) {
            *ok = match *event {
                LogEvent::Received { robot, msg } => n.resolve(&self.table, robot, msg),
                _ => false,
            };
        }
        let mut at = 0;
        let mut open = true;
        while at < events.len() {
            if self.complete() {
                open = false;
                break;
            }
            if !threaded || self.replays.len() < 2 {
                self.push_one(events[at], &names[at]);
                at += 1;
            } else {
                at += self.segment(&events[at..], &names[at..]);
            }
        }
        self.names = names;
        open
    }

    /// Feeds records to every replay up to the next one before which the
    /// fit is due to be checked (or the opening's longest window passes),
    /// the others' replays on a second thread; how many it fed (at least
    /// one: the first was not due, [`complete`](Self::complete) said so).
    fn segment(
        &mut self,
        events: &[(LogEvent<'_>, u64)],
        names: &[(bool, ResolvedBroadcast)],
    ) -> usize {
        use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
        let (lead, rest) = self.replays.split_first_mut().expect("two replays or more");
        // The lead, and reading the records, are this thread's share: the
        // follower takes the larger half of the others.
        let (mine, theirs) = rest.split_at_mut(rest.len().saturating_sub(1) / 2);
        // The follower holds the lock for its life; when no thread can be
        // had, this one takes it after and follows itself.
        let theirs = std::sync::Mutex::new(theirs);
        let ready = AtomicUsize::new(0);
        let ended = AtomicBool::new(false);
        let follow = || {
            let mut theirs = theirs.lock().unwrap_or_else(|e| e.into_inner());
            let mut done = 0;
            loop {
                let up_to = ready.load(Ordering::Acquire);
                if done < up_to {
                    for r in theirs.iter_mut() {
                        feed_all(r, &events[done..up_to], &names[done..up_to]);
                    }
                    done = up_to;
                } else if ended.load(Ordering::Acquire) {
                    if done == ready.load(Ordering::Acquire) {
                        return;
                    }
                } else {
                    std::thread::yield_now();
                }
            }
        };
        let (first, last, checked) = (&mut self.first, &mut self.last, self.checked);
        std::thread::scope(|scope| {
            let follower = std::thread::Builder::new()
                .name("meshwatch-probe".into())
                .spawn_scoped(scope, follow);
            let mut n = 0;
            while n < events.len() {
                if n > 0 && due(lead, *first, checked) != Due::No {
                    break;
                }
                feed(lead, events[n], &names[n]);
                pushed(lead, first, last);
                n += 1;
                if n % 64 == 0 {
                    ready.store(n, Ordering::Release);
                }
            }
            ready.store(n, Ordering::Release);
            ended.store(true, Ordering::Release);
            // This thread's other replays while the follower catches up:
            // waiting for it first would leave one core idle for as long
            // as these take (a quarter of the opening with five rules).
            for r in mine.iter_mut() {
                feed_all(r, &events[..n], &names[..n]);
            }
            if let Ok(f) = follower {
                if let Err(panic) = f.join() {
                    std::panic::resume_unwind(panic);
                }
            } else {
                // No thread to be had: this one follows.
                let mut theirs = theirs.lock().unwrap_or_else(|e| e.into_inner());
                for r in theirs.iter_mut() {
                    feed_all(r, &events[..n], &names[..n]);
                }
            }
            n
        })
    }

    /// Whether the opening is complete before the next record, the fit
    /// checked when it is due.
    fn complete(&mut self) -> bool {
        if self.settled {
            return true;
        }
        match due(&self.replays[0], self.first, self.checked) {
            Due::No => false,
            Due::Stop => {
                self.settled = true;
                true
            }
            Due::Check => {
                self.checked = self.replays[0].latest_s();
                self.settled = self.fit().decided;
                self.settled
            }
        }
    }

    /// After a record: the opening's window, by the first rule's replay.
    fn pushed(&mut self) {
        pushed(&self.replays[0], &mut self.first, &mut self.last);
    }

    /// The rule that fits best, with every rule's numbers; and the
    /// residual spread of the opening under it, with the pairs it was
    /// measured over ([`crate::measured_spread`]).
    pub fn finish(self) -> (TimingFit, Option<([f64; 2], usize)>) {
        let fit = self.fit();
        let k = (self.rules.iter().position(|(rule, _)| *rule == fit.chosen)).unwrap_or(0);
        let spread = measured_spread(self.openings(k), self.expected_alarms);
        (fit, spread)
    }

    /// The `k`-th rule's opening, pair by pair (none without rules).
    fn openings(&self, k: usize) -> impl Iterator<Item = &OpeningStats> + '_ {
        let replay = |&(rule, g): &(Timing, usize)| self.replays[g].openings_under(rule);
        self.rules.get(k).and_then(replay).into_iter().flatten()
    }

    /// Each rule's fit ([`rule_fit`]) over `block`, in the rules' order.
    fn rule_fits(&self, block: Option<usize>) -> Vec<RuleFit> {
        (self.rules.iter().enumerate())
            .map(|(k, (rule, _))| rule_fit(*rule, self.openings(k), block))
            .collect()
    }

    fn fit(&self) -> TimingFit {
        let coinciding = (self.rules.iter())
            .find(|(r, _)| *r == Timing::SameStep)
            .and_then(|&(rule, g)| self.replays[g].lookups_under(rule))
            .is_some_and(|(all, coincident)| 2 * coincident > all);
        // The first block decides when the mesh moved in it; a later one
        // when it did not.
        let blocks = (0..self.rules.len())
            .flat_map(|k| self.openings(k))
            .map(|s| s.n as usize / crate::fit::BLOCK)
            .max()
            .unwrap_or(0)
            .max(1);
        // The whole opening first: the most residuals, a filter's first
        // seconds diluted, an attack's pairs outvoted by the median.
        let whole = self.rule_fits(None);
        if let (rule, true) = choose(&whole, coinciding) {
            return TimingFit {
                chosen: rule,
                decided: true,
                coinciding_stamps: coinciding,
                window_s: [self.first.unwrap_or(0.0), self.last],
                candidates: whole,
            };
        }
        // Else every block that settles a rule votes for it; the rule with the
        // most votes wins (the earliest block breaks ties), with the fits of
        // the first block that settled it. A filter still converging in the
        // first block can settle it for a rule the later ones overturn.
        let mut votes: Vec<(Timing, usize, Vec<RuleFit>)> = Vec::new();
        let mut first = None;
        for block in 0..blocks {
            let fits = self.rule_fits(Some(block));
            let (rule, settled) = choose(&fits, coinciding);
            if block == 0 {
                first = Some((rule, fits.clone()));
            }
            if settled {
                match votes.iter_mut().find(|(r, _, _)| *r == rule) {
                    Some(v) => v.1 += 1,
                    None => votes.push((rule, 1, fits)),
                }
            }
        }
        let best = votes
            .into_iter()
            .enumerate()
            .max_by(|(i, a), (j, b)| a.1.cmp(&b.1).then(j.cmp(i)))
            .map(|(_, v)| v);
        let (chosen, decided, candidates) = match (best, first) {
            (Some((rule, _, fits)), _) => (rule, true, fits),
            (None, Some((rule, fits))) => (rule, false, fits),
            (None, None) => (Timing::SameStep, false, Vec::new()),
        };
        TimingFit {
            chosen,
            decided,
            coinciding_stamps: coinciding,
            window_s: [self.first.unwrap_or(0.0), self.last],
            candidates,
        }
    }
}

/// One record to `replay`: a received broadcast by its `names` when they
/// resolved ([`Replay::push_received_at`]), else as it is.
fn feed(replay: &mut Replay, (event, t): (LogEvent<'_>, u64), names: &(bool, ResolvedBroadcast)) {
    match (event, names) {
        (LogEvent::Received { msg, .. }, (true, names)) => replay.push_received_at(names, msg, t),
        _ => replay.push_at(event, t),
    }
}

/// [`feed`] of each record in turn.
fn feed_all(
    replay: &mut Replay,
    events: &[(LogEvent<'_>, u64)],
    names: &[(bool, ResolvedBroadcast)],
) {
    for (&event, names) in events.iter().zip(names) {
        feed(replay, event, names);
    }
}

/// What is due before the next record of an opening whose first residual
/// came at `first` and whose fit was last checked at `checked` (s), by the
/// first rule's replay `lead`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Due {
    No,
    /// The fit is checked.
    Check,
    /// The longest window has passed.
    Stop,
}

fn due(lead: &Replay, first: Option<f64>, checked: f64) -> Due {
    let Some(f) = first else {
        return Due::No;
    };
    let now = lead.latest_s();
    let span = now - f;
    if span > MAX_WINDOW_S {
        Due::Stop
    } else if span > WINDOW_S && lead.residuals() >= MIN_RESIDUALS && now - checked >= 1.0 {
        Due::Check
    } else {
        Due::No
    }
}

/// After a record: when the first residual came, and the latest stamp.
fn pushed(lead: &Replay, first: &mut Option<f64>, last: &mut f64) {
    let now = lead.latest_s();
    if first.is_none() && lead.residuals() > 0 {
        *first = Some(now);
    }
    *last = now;
}

/// A rule's fit over block `block` of every pair's residuals
/// ([`crate::fit::BLOCK`] of them: the pairs' first seconds for block 0,
/// before nearly any attack or task can have begun), or over each pair's
/// whole opening (`None`).
fn rule_fit<'a>(
    rule: Timing,
    openings: impl Iterator<Item = &'a OpeningStats>,
    block: Option<usize>,
) -> RuleFit {
    let mut z2 = Vec::new();
    let (mut n, mut positive) = (0u64, [0u64; 4]);
    for stats in openings {
        for q in 0..4 {
            let z = match block {
                Some(b) => stats.block_sign_z2(b, q),
                None => (stats.n >= MIN_SAMPLES).then(|| stats.sign_z2(q)),
            };
            z2.extend(z);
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
