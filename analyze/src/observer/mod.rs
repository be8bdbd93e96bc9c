//! One observer's detector bank: what vehicle `i` runs on the broadcasts it
//! receives, for every vehicle `j` it hears (section III).
//!
//! The same code runs on board in the simulator and offline in the replay, so
//! that a replay under the same parameters reproduces every on-board
//! decision. Per pair `(i, j)`:
//!
//! 1. when `j`'s broadcast `k` arrives, the residual against the prediction
//!    from broadcast `k-1` (eq:prediction_residual), with the actual time
//!    between the two broadcasts as the period;
//! 2. CUSIGN (pro:CUSIGN) and the MRE (eq:MRE_algorithm) per element and sign,
//!    checked against the bounds of Corollary cor:CUSIGN_bounds;
//! 3. for a vehicle in `R_i`, the hidden velocity residual and its
//!    sign-switch rate (eq:velocity_residual to eq:Signature_detect), and the
//!    object estimate (eq:object_estimate);
//! 4. the prediction (eq:neighbor_predict) from broadcast `k-1`, made when
//!    broadcast `k` arrives: `j`'s control from its broadcast neighbour set,
//!    the positions of those neighbours in the broadcasts `j`'s control used
//!    (the setup's timing rule, [`crate::Timing`]: the same step in the paper, the
//!    latest before on robots that tick at their own phases, a step late
//!    with latency), `j`'s broadcast obstacles and the goal.
//!
//! The verdict of each pair is the state machine of docs/model.md, *The
//! verdict state machine*:
//! `trusted -> suspect` (an alarm rate left its bounds), `suspect -> hidden`
//! (signature recognised, with motion the hidden model explains:
//! [`crate::motion`]), `suspect -> compromised` (no signature at the end of
//! the window), `hidden | compromised -> trusted` (consistent again for
//! `detector.recovery` samples; never from `compromised` with
//! `detector.no_way_back`, the default), `hidden -> suspect` (still
//! inconsistent long after a task would have ended).
//!
//! The bank is here; what it decides is in `verdict`, where its outputs go
//! in `sink`, and the state it keeps per pair in `pair`.

mod pair;
mod sink;
#[cfg(test)]
mod tests;
mod verdict;

use std::sync::Arc;

pub use sink::{NoResidual, ObserverSink, PairSample};
pub use verdict::{Evidence, Transition, Verdict, ELEMENTS};

use crate::detect::cusign::Cusign;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::position;
use crate::model::springs::primary_control;
use crate::model::timing::{History, Lookup, Timing};
use crate::model::{State, Vec2};
use crate::motion::Motion;
use crate::prefetch;
use crate::setup::DetectorSetup;
use pair::{fresh_cusign, Pair, Pending};

/// A robot, by its index in the recording's robot table.
pub type RobotId = u16;

/// A broadcast as the detectors see it (eq:spoofed_information): the
/// sender's state estimate, obstacles and neighbour set, stamped with the
/// time the estimate is valid (s, on the log's clock).
#[derive(Debug, Default, PartialEq)]
pub struct Packet {
    /// The vehicle that sent it.
    pub sender: RobotId,
    /// When its estimate is valid, s on the log's clock.
    pub stamp: f64,
    /// Its state estimate `[px, py, vx, vy]`.
    pub state: State,
    /// The obstacles it sensed (`O_j`).
    pub obstacles: Vec<Vec2>,
    /// Its control neighbour set `S_j`.
    pub neighbors: Vec<RobotId>,
    /// Its control cannot be predicted: a teammate the log holds but could
    /// not place may have been in its range (the odometry profile, a robot
    /// whose frame the transform tree does not reach).
    pub control_unknown: bool,
}

/// `clone_from` reuses the lists' buffers (the derived one would allocate
/// them anew): copies of packets are taken per message.
impl Clone for Packet {
    fn clone(&self) -> Self {
        Packet {
            sender: self.sender,
            stamp: self.stamp,
            state: self.state,
            obstacles: self.obstacles.clone(),
            neighbors: self.neighbors.clone(),
            control_unknown: self.control_unknown,
        }
    }

    fn clone_from(&mut self, source: &Self) {
        self.sender = source.sender;
        self.stamp = source.stamp;
        self.state = source.state;
        self.obstacles.clone_from(&source.obstacles);
        self.neighbors.clone_from(&source.neighbors);
        self.control_unknown = source.control_unknown;
    }
}

/// Vehicle `i`'s detectors over every vehicle it hears.
#[derive(Clone, Debug)]
pub struct Observer {
    me: RobotId,
    setup: Arc<DetectorSetup>,
    /// What `i` heard of each sender (and of itself), by stamp.
    heard: Vec<History>,
    pairs: Vec<Option<Pair>>,
    neighbor_positions: Vec<Vec2>,
    /// Emit a [`PairSample`] per residual (for series); off on board.
    pub record_samples: bool,
    /// Change verdicts. Off, the detectors run and residuals are emitted but
    /// no pair leaves trusted (a probe of the log's timing rule).
    pub decide: bool,
    /// Neighbour look-ups made, and those that found a broadcast stamped at
    /// the very stamp of the vehicle predicted (coinciding stamps).
    lookups: (u64, u64),
    /// The timing rules its residuals are also formed under, beside the
    /// setup's ([`Observer::also_under`]).
    beside: Vec<Beside>,
}

/// The residuals of one more timing rule, formed beside the setup's rule's
/// in a probe ([`Observer::also_under`]): what differs between the replays
/// of two rules when neither decides anything, the broadcasts being the
/// same.
#[derive(Clone, Debug)]
struct Beside {
    rule: Timing,
    /// Per sender, CUSIGN per element under `rule`, as a replay under it
    /// alone holds it: none before the pair's first residual under the rule
    /// and after the pair restarts.
    cusign: Vec<Option<[Cusign; 4]>>,
    /// Neighbour look-ups under `rule`, as [`Observer::lookups`].
    lookups: (u64, u64),
}

impl Observer {
    /// The detector bank of vehicle `me` under `setup`, hearing no one yet.
    pub fn new(me: RobotId, setup: Arc<DetectorSetup>) -> Self {
        Observer {
            me,
            setup,
            heard: Vec::new(),
            pairs: Vec::new(),
            neighbor_positions: Vec::new(),
            record_samples: false,
            decide: true,
            lookups: (0, 0),
            beside: Vec::new(),
        }
    }

    /// Also forms every residual under each of `rules`, beside the setup's
    /// rule: each one's samples go to [`ObserverSink::sample_beside`] with
    /// its index in `rules`, the same residuals and CUSIGN alarms as an
    /// observer under that rule alone would emit. For a probe that scores
    /// several rules in one replay ([`crate::TimingProbe`]): only with
    /// `decide` off, where the residuals change nothing else, and only
    /// where the rule does not change the broadcasts themselves (the
    /// received profile: the odometry profile's are built by the rule).
    pub fn also_under(&mut self, rules: &[Timing]) {
        self.beside = rules
            .iter()
            .map(|&rule| Beside {
                rule,
                cusign: Vec::new(),
                lookups: (0, 0),
            })
            .collect();
    }

    /// [`Observer::lookups`] under the `k`-th rule of
    /// [`Observer::also_under`].
    pub fn lookups_beside(&self, k: usize) -> Option<(u64, u64)> {
        self.beside.get(k).map(|b| b.lookups)
    }

    /// The observing vehicle.
    pub fn id(&self) -> RobotId {
        self.me
    }

    /// The numbers its detectors run on.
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
        Self::slot(&mut self.heard, self.me).push(packet.stamp, position(&packet.state));
    }

    /// Neighbour look-ups made so far, and how many of them found a
    /// broadcast stamped at the predicted vehicle's own stamp: none means the
    /// log's robots do not tick together.
    pub fn lookups(&self) -> (u64, u64) {
        self.lookups
    }

    /// Advances the observer's clock to `now` (s): a suspect whose
    /// broadcasts stopped more than `detector.restart_gap` ago is dropped
    /// ([`Evidence::LostContact`]), unless `detector.no_way_back` holds: then
    /// it stays suspect until its broadcasts resume and the signature window
    /// decides. Call it once per step.
    pub fn tick(&mut self, now: f64, sink: &mut impl ObserverSink) {
        let d = &self.setup.mission.detector;
        if d.no_way_back || !self.decide {
            return;
        }
        for (j, pair) in self.pairs.iter_mut().enumerate() {
            let Some(pair) = pair.as_mut() else { continue };
            let Some(last) = pair.last_stamp else {
                continue;
            };
            if pair.verdict == Verdict::Suspect && now - last > d.restart_gap {
                let ev = Evidence::LostContact {
                    silent_s: now - last,
                };
                transition(sink, pair, now, self.me, j as RobotId, Verdict::Trusted, ev);
            }
        }
    }

    /// Asks for the state [`Observer::receive_judged_on`] of a broadcast
    /// from `sender` naming `neighbors` will read ([`crate::prefetch`]):
    /// the pair, the sender's history and the neighbours' (in `inputs` when
    /// given, as there). `near`: the pair's lines are loaded by now (asked
    /// for some records before), so the pending broadcast's neighbour list
    /// they point to is asked for instead.
    pub(crate) fn prefetch(
        &self,
        sender: RobotId,
        neighbors: &[RobotId],
        inputs: Option<&[History]>,
        near: bool,
    ) {
        if near {
            let pending = self.pairs.get(sender as usize).and_then(|p| p.as_ref());
            if let Some(n) = pending.and_then(|p| p.pending.neighbors.first()) {
                prefetch::first_line_of(n);
            }
            return;
        }
        // The slot, not what it holds: reading it here would wait for it.
        if let Some(slot) = self.pairs.get(sender as usize) {
            prefetch::lines_of(slot);
        }
        if let Some(history) = self.heard.get(sender as usize) {
            prefetch::lines_of(history);
        }
        let judged_on = inputs.unwrap_or(&self.heard);
        for &h in neighbors {
            if let Some(history) = judged_on.get(h as usize) {
                prefetch::lines_of(history);
            }
        }
    }

    /// Feeds one received broadcast.
    pub fn receive(&mut self, packet: &Packet, sink: &mut impl ObserverSink) {
        self.receive_judged_on(packet, sink, None);
    }

    /// Feeds one received broadcast, its sender's control predicted from
    /// `inputs` when given: what the sender itself received of each
    /// teammate, by sender (and not what this observer heard of them). The
    /// forensic view of a recording that holds every robot's received
    /// copies: a robot deceived on one of its links moved on what it was
    /// told, and is consistent with it.
    pub fn receive_judged_on(
        &mut self,
        packet: &Packet,
        sink: &mut impl ObserverSink,
        inputs: Option<&[History]>,
    ) {
        let j = packet.sender;
        if j == self.me {
            self.own(packet);
            return;
        }
        // Borrowed field by field: a clone of the shared `Arc` would be two
        // atomic operations per broadcast on a line both banks' threads use.
        let Observer {
            me,
            setup,
            heard,
            pairs,
            neighbor_positions,
            record_samples,
            decide,
            lookups,
            beside,
        } = self;
        let (me, decide, record_samples) = (*me, *decide, *record_samples);
        let setup: &DetectorSetup = setup;
        let pair = Self::slot(pairs, j).get_or_insert_with(|| Pair::new(setup));
        let finite = packet.state.iter().all(|x| x.is_finite());

        if let Some(last) = pair.last_stamp {
            if packet.stamp <= last {
                sink.no_residual(me, j, NoResidual::StaleStamp);
                return;
            }
            let gap = packet.stamp - last;
            if gap > setup.mission.detector.restart_gap {
                let suspect = pair.verdict == Verdict::Suspect;
                if suspect && decide && !setup.mission.detector.no_way_back {
                    let ev = Evidence::LostContact { silent_s: gap };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Trusted, ev);
                }
                pair.restart(setup);
                for b in beside.iter_mut() {
                    if let Some(c) = b.cusign.get_mut(j as usize) {
                        *c = None;
                    }
                }
                // What it was suspected of may be over (a task ended while out
                // of range): the suspicion stands, to be settled by new evidence.
                pair.reexamine = suspect && setup.mission.detector.no_way_back;
            }
        }
        pair.last_stamp = Some(packet.stamp);

        if !finite {
            sink.no_residual(me, j, NoResidual::NonFinite);
            pair.pending.valid = false;
            pair.prev_speed = None;
            if pair.verdict == Verdict::Trusted && decide {
                suspected(
                    sink,
                    pair,
                    (packet.stamp, me, j),
                    Evidence::NonFinite,
                    setup,
                );
            }
            // A non-finite position is no neighbour position: a control
            // that used this broadcast cannot be predicted.
            return;
        }

        // The residual of this broadcast against the prediction from the
        // previous one (eq:neighbor_predict, eq:prediction_residual). The
        // previous broadcast's control is computed now: the teammate
        // broadcasts it used (same step, or earlier) have all arrived.
        let mut residual = None;
        let mut alarms = ([false; 4], [false; 4]);
        if pair.pending.unknown {
            sink.no_residual(me, j, NoResidual::TeammateUnplaced);
        } else if pair.pending.valid {
            let p = &pair.pending;
            let dt = packet.stamp - p.stamp;
            if dt > 1.5 * setup.dynamics.dt {
                sink.no_residual(me, j, NoResidual::MissedBroadcast);
            } else {
                let judged_on = inputs.unwrap_or(heard);
                let (now, rule) = (packet.stamp, setup.timing);
                match primary_control_of(
                    setup,
                    rule,
                    judged_on,
                    neighbor_positions,
                    lookups,
                    p,
                    now,
                ) {
                    Err(why) => sink.no_residual(me, j, why),
                    Ok(control) => {
                        let r = packet.state - predict(setup, p, dt, &control);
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
                }
                for (k, b) in beside.iter_mut().enumerate() {
                    let positions = &mut *neighbor_positions;
                    let Ok(control) = primary_control_of(
                        setup,
                        b.rule,
                        judged_on,
                        positions,
                        &mut b.lookups,
                        p,
                        now,
                    ) else {
                        continue;
                    };
                    let r = packet.state - predict(setup, p, dt, &control);
                    let cusign =
                        (Self::slot(&mut b.cusign, j)).get_or_insert_with(|| fresh_cusign(setup));
                    let alarms = std::array::from_fn(|q| {
                        let alarm = cusign[q].update(r[q]);
                        alarm.plus || alarm.minus
                    });
                    if record_samples {
                        sink.sample_beside(k, (me, j), &[r[0], r[1], r[2], r[3]], alarms);
                    }
                }
            }
        }

        // The hidden velocity residual and the object estimate, for a vehicle
        // in R_i (eq:velocity_residual, eq:object_estimate).
        let velocity = Vec2::new(packet.state[2], packet.state[3]);
        let speed = velocity.norm();
        let watching = pair.verdict != Verdict::Trusted && !pair.reexamine;
        let mut object = None;
        if watching {
            if let Some(prev) = pair.prev_speed {
                let r = speed - setup.profile.next_speed(prev);
                pair.switch.update(r);
                if pair.verdict == Verdict::Suspect {
                    pair.motion.push((position(&packet.state), speed));
                }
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
                pair.out_of_bounds(setup)
            } else {
                None
            };
            pair.consistent = if out.is_none() {
                pair.consistent.saturating_add(1)
            } else {
                0
            };
            match pair.verdict {
                _ if !decide => {}
                Verdict::Trusted => {
                    if let Some(evidence) = out {
                        suspected(sink, pair, (packet.stamp, me, j), evidence, setup);
                    }
                }
                Verdict::Hidden
                    if out.is_some()
                        && pair
                            .hidden_since
                            .is_some_and(|t| packet.stamp - t > task_overdue_s(setup)) =>
                {
                    let hidden_s = packet.stamp - pair.hidden_since.unwrap_or(packet.stamp);
                    let evidence = Evidence::TaskOverdue { hidden_s };
                    suspected(sink, pair, (packet.stamp, me, j), evidence, setup);
                }
                Verdict::Hidden | Verdict::Compromised => {
                    let may_return =
                        pair.verdict == Verdict::Hidden || !setup.mission.detector.no_way_back;
                    if may_return && pair.consistent >= setup.mission.detector.recovery {
                        cleared(sink, pair, packet.stamp, me, j);
                    }
                }
                Verdict::Suspect if pair.reexamine => {
                    if out.is_some() {
                        pair.reexamine = false;
                        pair.start_signature_watch(setup);
                    } else if pair.consistent as f64
                        >= (setup.mission.detector.recovery as f64).max(setup.mission.detector.ell)
                    {
                        // The restarted MRE began at E[A]: inside its bounds
                        // means something only once it has had a
                        // pseudo-window to move.
                        pair.reexamine = false;
                        cleared(sink, pair, packet.stamp, me, j);
                    }
                }
                Verdict::Suspect => {}
            }
        }
        if pair.verdict == Verdict::Suspect && !pair.reexamine && pair.switch.samples() > 0 {
            pair.window += 1;
            if pair.window >= setup.mission.signature.window {
                let b = setup.switch_bounds;
                let rate = pair.switch.rate();
                let motion = Motion::of(&setup.profile, setup.motion_limits(), &pair.motion);
                if !decide {
                } else if b.contains(rate) && motion.explained() {
                    let object = (pair.object_weight > 0.0).then(|| {
                        let e = pair.object_sum / pair.object_weight;
                        [e[0], e[1]]
                    });
                    let ev = Evidence::Signature {
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                        object,
                        motion,
                    };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Hidden, ev);
                } else {
                    let ev = Evidence::NoSignature {
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                        motion,
                    };
                    transition(sink, pair, packet.stamp, me, j, Verdict::Compromised, ev);
                }
            }
        }

        if let Some(r) = residual.filter(|_| record_samples) {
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

        pair.pending.set(packet);
        Self::slot(heard, j).push(packet.stamp, position(&packet.state));
    }
}

/// `u_ij(k)` of eq:neighbor_predict for the pending broadcast `p`: the
/// primary control (eq:spring_force) from its neighbour set, the positions
/// of those neighbours in the broadcasts its control used (by the timing
/// `rule`), its obstacles and the goal, as of `now` (the stamp of the
/// broadcast that arrived). Why not, when one of them was not heard, or the
/// log does not hold the one its control used ([`History::select_known`]).
fn primary_control_of(
    setup: &DetectorSetup,
    rule: Timing,
    heard: &[History],
    positions: &mut Vec<Vec2>,
    lookups: &mut (u64, u64),
    p: &Pending,
    now: f64,
) -> Result<Vec2, NoResidual> {
    let dt = setup.dynamics.dt;
    let window = rule.window(p.stamp, dt);
    let eps = dt * 1e-3;
    positions.clear();
    for &h in &p.neighbors {
        let lookup = heard.get(h as usize).map_or(Lookup::Unheard, |history| {
            history.select_known(window, dt, now)
        });
        let (stamp, position) = match lookup {
            Lookup::Found(stamp, position) => (stamp, position),
            Lookup::Unheard => return Err(NoResidual::NeighborsUnheard),
            Lookup::Missing => return Err(NoResidual::NeighborRecordMissing),
        };
        lookups.0 += 1;
        lookups.1 += ((stamp - p.stamp).abs() <= eps) as u64;
        positions.push(position);
    }
    Ok(primary_control(
        &setup.mission.model,
        Vec2::new(p.state[0], p.state[1]),
        Vec2::new(p.state[2], p.state[3]),
        positions.iter().copied(),
        p.obstacles.iter().copied(),
    ))
}

/// The state eq:neighbor_predict predicts from the pending broadcast `p`
/// with `control`, `dt` s later (the model's own step at its period).
fn predict(setup: &DetectorSetup, p: &Pending, dt: f64, control: &Vec2) -> State {
    if (dt - setup.dynamics.dt).abs() < 1e-9 {
        setup.dynamics.step(&p.state, control)
    } else {
        DoubleIntegrator::new(dt).step(&p.state, control)
    }
}

/// How long a vehicle may be hidden with its alarm rates outside their
/// bounds before it is watched again, s: its task (`hidden.task_duration`),
/// the MRE's memory to forget it once it is back on the primary model
/// (three pseudo-windows, eq:MRE_algorithm), and a signature window.
pub(crate) fn task_overdue_s(setup: &DetectorSetup) -> f64 {
    let m = &setup.mission;
    let dt = setup.dynamics.dt;
    m.hidden.task_duration + 3.0 * m.detector.ell * dt + m.signature.window as f64 * dt
}

/// Suspect, with `evidence`: its signature window starts.
fn suspected(
    sink: &mut impl ObserverSink,
    pair: &mut Pair,
    (stamp, observer, subject): (f64, RobotId, RobotId),
    evidence: Evidence,
    setup: &DetectorSetup,
) {
    transition(
        sink,
        pair,
        stamp,
        observer,
        subject,
        Verdict::Suspect,
        evidence,
    );
    pair.start_signature_watch(setup);
}

/// Trusted again: consistent for as long as it takes.
fn cleared(
    sink: &mut impl ObserverSink,
    pair: &mut Pair,
    stamp: f64,
    observer: RobotId,
    subject: RobotId,
) {
    let samples = pair.consistent;
    let evidence = Evidence::Consistent { samples };
    transition(
        sink,
        pair,
        stamp,
        observer,
        subject,
        Verdict::Trusted,
        evidence,
    );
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
    pair.hidden_since = (to == Verdict::Hidden).then_some(stamp);
    sink.transition(&t);
}
