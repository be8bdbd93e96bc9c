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
//! The verdict of each pair is the state machine of docs/model.md, *The
//! verdict state machine*:
//! `trusted -> suspect` (an alarm rate left its bounds), `suspect -> hidden`
//! (signature recognised), `suspect -> compromised` (no signature at the end
//! of the window), `hidden | compromised -> trusted` (consistent again for
//! `detector.recovery` samples; never from `compromised` with
//! `detector.no_way_back`).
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

use crate::model::dynamics::DoubleIntegrator;
use crate::model::springs::primary_control;
use crate::model::{State, Vec2};
use crate::setup::DetectorSetup;
use pair::{Heard, Pair, Pending};

/// A robot, by its index in the recording's robot table.
pub type RobotId = u16;

/// A broadcast as the detectors see it (eq:spoofed_information): the
/// sender's state estimate, obstacles and neighbour set, stamped with the
/// time the estimate is valid (s, on the log's clock).
#[derive(Clone, Debug, Default, PartialEq)]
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
    /// The detector bank of vehicle `me` under `setup`, hearing no one yet.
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
                sink.no_residual(me, j, NoResidual::StaleStamp);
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
            sink.no_residual(me, j, NoResidual::NonFinite);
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
            sink.no_residual(me, j, NoResidual::MissedBroadcast);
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
            sink.no_residual(me, j, NoResidual::NeighborsUnheard);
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
