//! One observer's detector bank: what vehicle `i` runs on the broadcasts it
//! receives, for every vehicle `j` it hears (section III).
//!
//! The same code runs on board in the simulator and offline in the replay, so
//! that a replay under the same parameters reproduces every on-board
//! decision. Per pair `(i, j)`:
//!
//! 1. when `j`'s broadcast `k` arrives, the residual against the prediction
//!    made from broadcast `k-1` (eq:prediction_residual), with the actual time
//!    between the two broadcasts as the period;
//! 2. CUSIGN (pro:CUSIGN) and the MRE (eq:MRE_algorithm) per element and sign,
//!    checked against the bounds of Corollary cor:CUSIGN_bounds;
//! 3. for a vehicle in `R_i`, the hidden velocity residual and its
//!    sign-switch rate (eq:velocity_residual to eq:Signature_detect), and the
//!    object estimate (eq:object_estimate);
//! 4. the prediction of `j`'s next state (eq:neighbor_predict) from `j`'s
//!    broadcast neighbour set, the positions of those neighbours in the latest
//!    broadcasts `i` received from them *before* `j`'s (what `j` itself had
//!    when it computed its control), `j`'s broadcast obstacles and the goal.
//!
//! The verdict of each pair is the state machine of DESIGN.md:
//! `trusted -> suspect` (an alarm rate left its bounds), `suspect -> hidden`
//! (signature recognised), `suspect -> compromised` (no signature at the end
//! of the window), `hidden | compromised -> trusted` (consistent again for
//! `detector.recovery` samples; never from `compromised` with
//! `detector.no_way_back`).

use std::sync::Arc;

use serde::Serialize;

use crate::detect::cusign::Cusign;
use crate::detect::mre::Mre;
use crate::detect::sign_switch::SignSwitch;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::springs::primary_control;
use crate::model::{State, Vec2};
use crate::setup::DetectorSetup;

/// A robot, by its index in the recording's robot table.
pub type RobotId = u16;

/// A broadcast as the detectors see it (eq:spoofed_information): the
/// sender's state estimate, obstacles and neighbour set, stamped with the
/// time the estimate is valid (s, on the log's clock).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Packet {
    pub sender: RobotId,
    pub stamp: f64,
    pub state: State,
    pub obstacles: Vec<Vec2>,
    pub neighbors: Vec<RobotId>,
}

/// What observer `i` holds of vehicle `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Trusted,
    Suspect,
    Hidden,
    Compromised,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Trusted => "trusted",
            Verdict::Suspect => "suspect",
            Verdict::Hidden => "hidden",
            Verdict::Compromised => "compromised",
        }
    }

    /// In `R_i`: not used in `i`'s control graph (eq:neighbor_set).
    pub fn isolated(self) -> bool {
        matches!(self, Verdict::Suspect | Verdict::Compromised)
    }
}

/// Names of the residual elements `q`.
pub const ELEMENTS: [&str; 4] = ["px", "py", "vx", "vy"];

/// Why a pair changed verdict.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Evidence {
    /// An alarm rate left `[Omega-, Omega+]`.
    AlarmRate {
        element: &'static str,
        sign: &'static str,
        rate: f64,
        lower: f64,
        upper: f64,
    },
    /// A broadcast carried NaN or infinite values.
    NonFinite,
    /// `H_hat` inside `[Psi-, Psi+]` at the end of the window.
    Signature {
        rate: f64,
        lower: f64,
        upper: f64,
        object: Option<[f64; 2]>,
    },
    /// `H_hat` outside `[Psi-, Psi+]` at the end of the window.
    NoSignature { rate: f64, lower: f64, upper: f64 },
    /// Every alarm rate inside its bounds for this many samples.
    Consistent { samples: u32 },
    /// The pair's broadcasts stopped for longer than `detector.restart_gap`
    /// (out of range, or silent): an undecided suspicion is dropped, and the
    /// detectors restart when broadcasts resume.
    LostContact { silent_s: f64 },
}

/// A verdict transition of one pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// Stamp of the broadcast that caused it, s.
    pub stamp: f64,
    pub observer: RobotId,
    pub subject: RobotId,
    pub from: Verdict,
    pub to: Verdict,
    pub evidence: Evidence,
}

/// The detector state of one pair after one sample, for series.
#[derive(Clone, Debug, PartialEq)]
pub struct PairSample {
    pub stamp: f64,
    pub observer: RobotId,
    pub subject: RobotId,
    pub residual: [f64; 4],
    pub s_plus: [i32; 4],
    pub s_minus: [i32; 4],
    pub a_plus: [f64; 4],
    pub a_minus: [f64; 4],
    /// CUSIGN alarms `zeta+`, `zeta-` of this sample.
    pub alarm_plus: [bool; 4],
    pub alarm_minus: [bool; 4],
    /// `H_hat`, while the pair's sign-switch detector runs.
    pub switch_rate: Option<f64>,
    /// The per-step object estimate, while it is being made.
    pub object: Option<[f64; 2]>,
    pub verdict: Verdict,
}

/// Where an observer's outputs go. Every method has a no-op default.
pub trait ObserverSink {
    fn transition(&mut self, _t: &Transition) {}
    fn sample(&mut self, _s: &PairSample) {}
    /// A broadcast that could not be used, with the reason.
    fn skipped(&mut self, _observer: RobotId, _subject: RobotId, _reason: SkipReason) {}
}

/// Collects transitions only.
impl ObserverSink for Vec<Transition> {
    fn transition(&mut self, t: &Transition) {
        self.push(t.clone());
    }
}

/// Why a broadcast gave no residual.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// Its stamp is not after the previous broadcast's: duplicated or late.
    StaleStamp,
    /// Not every member of its neighbour set had been heard: no prediction.
    NeighborsUnheard,
    /// NaN or infinite values.
    NonFinite,
    /// The previous broadcast was missed (more than 1.5 periods since the
    /// last one heard): the prediction spans a control update `i` cannot
    /// know, so no residual is formed; the next one is.
    MissedBroadcast,
}

#[derive(Clone, Debug)]
struct Pending {
    stamp: f64,
    state: State,
    control: Vec2,
}

#[derive(Clone, Debug)]
struct Pair {
    verdict: Verdict,
    cusign: [Cusign; 4],
    plus: [Mre; 4],
    minus: [Mre; 4],
    samples: u64,
    pending: Option<Pending>,
    last_stamp: Option<f64>,
    prev_speed: Option<f64>,
    switch: SignSwitch,
    window: u32,
    consistent: u32,
    object_sum: Vec2,
    object_weight: f64,
}

impl Pair {
    fn new(setup: &DetectorSetup) -> Self {
        let d = &setup.mission.detector;
        let s = &setup.mission.signature;
        Pair {
            verdict: Verdict::Trusted,
            cusign: std::array::from_fn(|_| Cusign::new(d.tau)),
            plus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_plus)),
            minus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_minus)),
            samples: 0,
            pending: None,
            last_stamp: None,
            prev_speed: None,
            switch: SignSwitch::new(s.ell, setup.switch_rate),
            window: 0,
            consistent: 0,
            object_sum: Vec2::zeros(),
            object_weight: 0.0,
        }
    }

    /// Restarts the detectors (not the verdict) after a gap.
    fn restart(&mut self, setup: &DetectorSetup) {
        let verdict = self.verdict;
        *self = Pair::new(setup);
        self.verdict = verdict;
    }

    fn start_signature_watch(&mut self, setup: &DetectorSetup) {
        self.switch.reset(setup.switch_rate);
        self.window = 0;
        self.object_sum = Vec2::zeros();
        self.object_weight = 0.0;
    }

    /// The first alarm rate outside its bounds, element by element.
    fn out_of_bounds(&self, setup: &DetectorSetup) -> Option<Evidence> {
        for (q, element) in ELEMENTS.iter().enumerate() {
            for (sign, mre, b) in [
                ("+", &self.plus[q], &setup.bounds_plus),
                ("-", &self.minus[q], &setup.bounds_minus),
            ] {
                let rate = mre.value();
                if !b.contains(rate) {
                    return Some(Evidence::AlarmRate {
                        element,
                        sign,
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                    });
                }
            }
        }
        None
    }
}

/// The latest two broadcasts heard from one sender, newest last.
#[derive(Clone, Debug, Default)]
struct Heard {
    slots: [Packet; 2],
    filled: usize,
    newest: usize,
}

impl Heard {
    fn push(&mut self, p: &Packet) {
        if self.filled > 0 && p.stamp <= self.slots[self.newest].stamp {
            return; // out of order or repeated: keep the newer
        }
        let slot = if self.filled == 0 { 0 } else { 1 - self.newest };
        // clone_from reuses the slot's allocations.
        self.slots[slot].clone_from(p);
        self.newest = slot;
        self.filled = (self.filled + 1).min(2);
    }

    /// The newest broadcast stamped strictly before `t`.
    fn before(&self, t: f64) -> Option<&Packet> {
        let newest = &self.slots[self.newest];
        if self.filled >= 1 && newest.stamp < t {
            return Some(newest);
        }
        let older = &self.slots[1 - self.newest];
        (self.filled == 2 && older.stamp < t).then_some(older)
    }
}

/// Vehicle `i`'s detectors over every vehicle it hears.
#[derive(Clone, Debug)]
pub struct Observer {
    me: RobotId,
    setup: Arc<DetectorSetup>,
    heard: Vec<Heard>,
    pairs: Vec<Option<Pair>>,
    neighbor_positions: Vec<Vec2>,
    /// Emit a [`PairSample`] per residual (for series); off on board.
    pub record_samples: bool,
}

impl Observer {
    pub fn new(me: RobotId, setup: Arc<DetectorSetup>) -> Self {
        Observer {
            me,
            setup,
            heard: Vec::new(),
            pairs: Vec::new(),
            neighbor_positions: Vec::new(),
            record_samples: false,
        }
    }

    pub fn id(&self) -> RobotId {
        self.me
    }

    pub fn setup(&self) -> &DetectorSetup {
        &self.setup
    }

    /// The verdict `i` holds of `j`.
    pub fn verdict(&self, j: RobotId) -> Verdict {
        self.pairs
            .get(j as usize)
            .and_then(|p| p.as_ref())
            .map_or(Verdict::Trusted, |p| p.verdict)
    }

    /// Every vehicle with a verdict other than trusted, with it.
    pub fn verdicts(&self) -> impl Iterator<Item = (RobotId, Verdict)> + '_ {
        self.pairs.iter().enumerate().filter_map(|(j, p)| {
            p.as_ref()
                .filter(|p| p.verdict != Verdict::Trusted)
                .map(|p| (j as RobotId, p.verdict))
        })
    }

    /// `R_i`: the vehicles `i` found inconsistent and has not cleared.
    pub fn compromised_set(&self) -> Vec<RobotId> {
        self.verdicts()
            .filter(|(_, v)| v.isolated())
            .map(|(j, _)| j)
            .collect()
    }

    fn slot<T: Default>(v: &mut Vec<T>, j: RobotId) -> &mut T {
        let j = j as usize;
        if v.len() <= j {
            v.resize_with(j + 1, T::default);
        }
        &mut v[j]
    }

    /// Records `i`'s own broadcast as it sent it: `i` is a neighbour of the
    /// vehicles it monitors, and their controls used it.
    pub fn own(&mut self, packet: &Packet) {
        Self::slot(&mut self.heard, self.me).push(packet);
    }

    /// Advances the observer's clock to `now` (s): a suspect whose
    /// broadcasts stopped more than `detector.restart_gap` ago is dropped
    /// ([`Evidence::LostContact`]). Call it once per step.
    pub fn tick(&mut self, now: f64, sink: &mut impl ObserverSink) {
        let gap = self.setup.mission.detector.restart_gap;
        for (j, pair) in self.pairs.iter_mut().enumerate() {
            let Some(pair) = pair.as_mut() else { continue };
            let Some(last) = pair.last_stamp else {
                continue;
            };
            if pair.verdict == Verdict::Suspect && now - last > gap {
                let ev = Evidence::LostContact {
                    silent_s: now - last,
                };
                transition(sink, pair, now, self.me, j as RobotId, Verdict::Trusted, ev);
            }
        }
    }

    /// Feeds one received broadcast.
    pub fn receive(&mut self, packet: &Packet, sink: &mut impl ObserverSink) {
        let j = packet.sender;
        if j == self.me {
            self.own(packet);
            return;
        }
        let setup = Arc::clone(&self.setup);
        let me = self.me;
        if Self::slot(&mut self.pairs, j).is_none() {
            self.pairs[j as usize] = Some(Pair::new(&setup));
        }
        let finite = packet.state.iter().all(|x| x.is_finite());
        let prediction = if finite { self.predict(packet) } else { None };
        let pair = self.pairs[j as usize]
            .as_mut()
            .expect("the pair was created above");

        if let Some(last) = pair.last_stamp {
            if packet.stamp <= last {
                sink.skipped(me, j, SkipReason::StaleStamp);
                return;
            }
            let gap = packet.stamp - last;
            if gap > setup.mission.detector.restart_gap {
                if pair.verdict == Verdict::Suspect {
                    let ev = Evidence::LostContact { silent_s: gap };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Trusted, ev);
                }
                pair.restart(&setup);
            }
        }
        pair.last_stamp = Some(packet.stamp);

        if !finite {
            sink.skipped(me, j, SkipReason::NonFinite);
            pair.pending = None;
            pair.prev_speed = None;
            if pair.verdict == Verdict::Trusted {
                transition(
                    sink,
                    pair,
                    packet.stamp,
                    me,
                    j,
                    Verdict::Suspect,
                    Evidence::NonFinite,
                );
                pair.start_signature_watch(&setup);
            }
            Self::slot(&mut self.heard, j).push(packet);
            return;
        }

        let mut residual = None;
        let mut alarms = ([false; 4], [false; 4]);
        let missed = pair
            .pending
            .as_ref()
            .is_some_and(|p| packet.stamp - p.stamp > 1.5 * setup.dynamics.dt);
        if missed {
            pair.pending = None;
            sink.skipped(me, j, SkipReason::MissedBroadcast);
        }
        if let Some(p) = pair.pending.take() {
            let dt = packet.stamp - p.stamp;
            let predicted = if (dt - setup.dynamics.dt).abs() < 1e-9 {
                setup.dynamics.step(&p.state, &p.control)
            } else {
                DoubleIntegrator::new(dt).step(&p.state, &p.control)
            };
            let r = packet.state - predicted;
            for q in 0..4 {
                let alarm = pair.cusign[q].update(r[q]);
                pair.plus[q].update(alarm.plus);
                pair.minus[q].update(alarm.minus);
                alarms.0[q] = alarm.plus;
                alarms.1[q] = alarm.minus;
            }
            pair.samples += 1;
            residual = Some([r[0], r[1], r[2], r[3]]);
        }

        // The hidden velocity residual and the object estimate, for a vehicle
        // in R_i (eq:velocity_residual, eq:object_estimate).
        let velocity = Vec2::new(packet.state[2], packet.state[3]);
        let speed = velocity.norm();
        let watching = pair.verdict != Verdict::Trusted;
        let mut object = None;
        if watching {
            if let Some(prev) = pair.prev_speed {
                let r = speed - setup.profile.next_speed(prev);
                pair.switch.update(r);
            }
            if speed > 1e-9 {
                let p = Vec2::new(packet.state[0], packet.state[1]);
                let estimate = p + setup.profile.distance(speed) * velocity / speed;
                object = Some([estimate[0], estimate[1]]);
                if pair.verdict == Verdict::Suspect {
                    // Faster samples carry a better direction: weigh by speed^2.
                    let w = speed * speed;
                    pair.object_sum += estimate * w;
                    pair.object_weight += w;
                }
            }
        }
        pair.prev_speed = Some(speed);

        if residual.is_some() {
            let out = if pair.samples > setup.mission.detector.warmup as u64 {
                pair.out_of_bounds(&setup)
            } else {
                None
            };
            pair.consistent = if out.is_none() {
                pair.consistent.saturating_add(1)
            } else {
                0
            };
            match pair.verdict {
                Verdict::Trusted => {
                    if let Some(evidence) = out {
                        transition(sink, pair, packet.stamp, me, j, Verdict::Suspect, evidence);
                        pair.start_signature_watch(&setup);
                    }
                }
                Verdict::Hidden | Verdict::Compromised => {
                    let may_return =
                        pair.verdict == Verdict::Hidden || !setup.mission.detector.no_way_back;
                    if may_return && pair.consistent >= setup.mission.detector.recovery {
                        let samples = pair.consistent;
                        transition(
                            sink,
                            pair,
                            packet.stamp,
                            me,
                            j,
                            Verdict::Trusted,
                            Evidence::Consistent { samples },
                        );
                    }
                }
                Verdict::Suspect => {}
            }
        }
        if pair.verdict == Verdict::Suspect && pair.switch.samples() > 0 {
            pair.window += 1;
            if pair.window >= setup.mission.signature.window {
                let b = setup.switch_bounds;
                let rate = pair.switch.rate();
                if b.contains(rate) {
                    let object = (pair.object_weight > 0.0).then(|| {
                        let e = pair.object_sum / pair.object_weight;
                        [e[0], e[1]]
                    });
                    let ev = Evidence::Signature {
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                        object,
                    };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Hidden, ev);
                } else {
                    let ev = Evidence::NoSignature {
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                    };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Compromised, ev);
                }
            }
        }

        if let Some(r) = residual.filter(|_| self.record_samples) {
            let s = PairSample {
                stamp: packet.stamp,
                observer: me,
                subject: j,
                residual: r,
                s_plus: std::array::from_fn(|q| pair.cusign[q].s_plus()),
                s_minus: std::array::from_fn(|q| pair.cusign[q].s_minus()),
                a_plus: std::array::from_fn(|q| pair.plus[q].value()),
                a_minus: std::array::from_fn(|q| pair.minus[q].value()),
                alarm_plus: alarms.0,
                alarm_minus: alarms.1,
                switch_rate: (pair.verdict != Verdict::Trusted).then(|| pair.switch.rate()),
                object,
                verdict: pair.verdict,
            };
            sink.sample(&s);
        }

        pair.pending = prediction;
        if pair.pending.is_none() {
            sink.skipped(me, j, SkipReason::NeighborsUnheard);
        }
        Self::slot(&mut self.heard, j).push(packet);
    }

    /// eq:neighbor_predict's input for `j`'s next state: `u_ij(k)` from the
    /// broadcast neighbour set, those neighbours' latest earlier broadcasts,
    /// `j`'s obstacles and the goal. None when a neighbour was not heard.
    fn predict(&mut self, packet: &Packet) -> Option<Pending> {
        // A neighbour's position is what `j` had at its previous step; an
        // older broadcast means `i` missed the one `j` used.
        let gap = 1.5 * self.setup.mission.model.dt;
        self.neighbor_positions.clear();
        for &h in &packet.neighbors {
            let heard = self.heard.get(h as usize)?.before(packet.stamp)?;
            if packet.stamp - heard.stamp > gap {
                return None;
            }
            self.neighbor_positions
                .push(Vec2::new(heard.state[0], heard.state[1]));
        }
        let control = primary_control(
            &self.setup.mission.model,
            Vec2::new(packet.state[0], packet.state[1]),
            Vec2::new(packet.state[2], packet.state[3]),
            self.neighbor_positions.iter().copied(),
            packet.obstacles.iter().copied(),
        );
        Some(Pending {
            stamp: packet.stamp,
            state: packet.state,
            control,
        })
    }
}

fn transition(
    sink: &mut impl ObserverSink,
    pair: &mut Pair,
    stamp: f64,
    observer: RobotId,
    subject: RobotId,
    to: Verdict,
    evidence: Evidence,
) {
    let t = Transition {
        stamp,
        observer,
        subject,
        from: pair.verdict,
        to,
        evidence,
    };
    pair.verdict = to;
    pair.consistent = 0;
    sink.transition(&t);
}
