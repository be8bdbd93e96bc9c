//! One vehicle of a run: the broadcasts it keeps per teammate, its tick
//! (task and detector clocks, objects and obstacles sensed), its neighbour
//! set and control, its detectors fed, its physics and Kalman filter; the
//! world every vehicle shares; the man-in-the-middle on a broadcast, on
//! every link or on the links to some receivers.

use std::borrow::Cow;
use std::collections::VecDeque;

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::DoubleIntegrator;
use meshwatch_analyze::Mission;
use meshwatch_analyze::NoiseSampler;
use meshwatch_analyze::{gabriel_neighbors, hidden_control, primary_control};
use meshwatch_analyze::{Autonomy, Mode, ModeChange};
use meshwatch_analyze::{Discovery, GroundTruth, TaskTruth};
use meshwatch_analyze::{Observer, Packet, RobotId, Transition, Verdict};
use meshwatch_analyze::{State, Vec2};
use rand_chacha::ChaCha8Rng;

use crate::scenario::AttackSpec;

use super::{Recorder, Run, VehicleStep};

/// Broadcasts a vehicle keeps per teammate: enough for three steps of
/// latency with some lost.
const CACHE_DEPTH: usize = 8;

/// The broadcasts a vehicle received, per teammate (a latest-message cache,
/// a few deep).
#[derive(Clone, Debug, Default)]
pub(super) struct Cache {
    by_sender: Vec<VecDeque<(f64, Vec2)>>,
}

impl Cache {
    pub(super) fn store(&mut self, sender: RobotId, stamp: f64, position: Vec2) {
        let s = sender as usize;
        if self.by_sender.len() <= s {
            self.by_sender.resize_with(s + 1, VecDeque::new);
        }
        let q = &mut self.by_sender[s];
        if q.back().is_some_and(|(t, _)| *t >= stamp) {
            return;
        }
        if q.len() == CACHE_DEPTH {
            q.pop_front();
        }
        q.push_back((stamp, position));
    }

    /// The newest broadcast of `sender` stamped at or before `hi`, if it is
    /// not older than `lo`.
    fn select(&self, sender: usize, lo: f64, hi: f64) -> Option<Vec2> {
        let q = self.by_sender.get(sender)?;
        let (t, p) = q.iter().rev().find(|(t, _)| *t <= hi)?;
        (*t >= lo).then_some(*p)
    }
}

pub(super) struct Vehicle {
    pub(super) truth: State,
    pub(super) estimate: State,
    pub(super) observer: Observer,
    pub(super) autonomy: Autonomy,
    pub(super) cache: Cache,
    pub(super) control: Vec2,
    /// The obstacles it senses at its current estimate.
    pub(super) sensed: Vec<Vec2>,
    pub(super) compromised: Vec<RobotId>,
    /// Async: its last tick, ns from the start.
    pub(super) last_ns: u64,
    /// Its task in progress: an index into the ground truth's tasks.
    pub(super) task: Option<usize>,
}

/// What every vehicle shares: the mission, the noise, the world.
pub(super) struct World<'a> {
    pub(super) setup: &'a DetectorSetup,
    pub(super) mission: &'a Mission,
    pub(super) attacks: Vec<(RobotId, AttackSpec)>,
    pub(super) objects: Vec<(String, Vec2)>,
    pub(super) obstacles: Vec<Vec2>,
    pub(super) noise: NoiseSampler,
    pub(super) loss: f64,
    /// Scratch.
    pub(super) candidates: Vec<(RobotId, Vec2)>,
    pub(super) witnesses: Vec<(RobotId, Vec2)>,
    pub(super) neighbor_positions: Vec<Vec2>,
    pub(super) transitions: Vec<Transition>,
}

pub(super) fn position(x: &State) -> Vec2 {
    Vec2::new(x[0], x[1])
}

impl Vehicle {
    pub(super) fn sense_obstacles(&mut self, obstacles: &[Vec2], delta_r: f64) {
        let me = position(&self.estimate);
        self.sensed.clear();
        self.sensed.extend(
            obstacles
                .iter()
                .copied()
                .filter(|o| (o - me).norm() <= delta_r),
        );
    }

    /// The start of a tick at `t`: the task clock, the detectors' clock, the
    /// objects in sensing range, the obstacles.
    pub(super) fn begin_tick<R: Recorder>(
        &mut self,
        i: usize,
        t: f64,
        run: &mut Run,
        world: &mut World<'_>,
        recorder: &mut R,
    ) {
        let model = &world.mission.model;
        let change = self.autonomy.tick(t);
        self.record_task(i, change, &mut run.truth);
        world.transitions.clear();
        self.observer.tick(t, &mut world.transitions);
        for tr in &world.transitions {
            recorder.transition(run, tr);
        }
        let p_true = position(&self.truth);
        for (name, o) in &world.objects {
            if (p_true - o).norm() <= model.delta_r {
                if let Some(change) = self.autonomy.sense(t, *o) {
                    run.truth.discoveries.push(Discovery {
                        robot: run.names[i].clone(),
                        object: name.clone(),
                        t_s: t,
                    });
                    self.record_task(i, Some(change), &mut run.truth);
                }
            }
        }
        self.sense_obstacles(&world.obstacles, model.delta_r);
    }

    /// The neighbour set `S_i` (eq:neighbor_set) and the control, from the
    /// newest broadcast of each teammate stamped in `[lo, hi]`.
    pub(super) fn decide(
        &mut self,
        i: usize,
        (lo, hi): (f64, f64),
        world: &mut World<'_>,
    ) -> Vec<RobotId> {
        let mission = world.mission;
        let model = &mission.model;
        let me = position(&self.estimate);
        let vel = Vec2::new(self.estimate[2], self.estimate[3]);
        world.candidates.clear();
        world.witnesses.clear();
        for j in 0..self.cache.by_sender.len() {
            if j == i {
                continue;
            }
            let Some(pos) = self.cache.select(j, lo, hi) else {
                continue;
            };
            let id = j as RobotId;
            world.witnesses.push((id, pos));
            if self.observer.verdict(id) == Verdict::Trusted {
                world.candidates.push((id, pos));
            }
        }
        let neighbors = gabriel_neighbors(me, &world.candidates, &world.witnesses);
        world.neighbor_positions.clear();
        for id in &neighbors {
            let (_, p) = world
                .candidates
                .iter()
                .find(|(c, _)| c == id)
                .expect("neighbours are candidates");
            world.neighbor_positions.push(*p);
        }
        self.control = match self.autonomy.mode() {
            Mode::Primary => primary_control(
                model,
                me,
                vel,
                world.neighbor_positions.iter().copied(),
                self.sensed.iter().copied(),
            ),
            Mode::Hidden { target, .. } => hidden_control(&mission.hidden, me, vel, target),
        };
        self.autonomy.set_neighbors(&neighbors);
        neighbors
    }

    /// Its broadcast at `t`, as it sends it.
    pub(super) fn packet(&self, i: usize, t: f64, neighbors: Vec<RobotId>) -> Packet {
        Packet {
            sender: i as RobotId,
            stamp: t,
            state: self.estimate,
            obstacles: self.sensed.clone(),
            neighbors,
            control_unknown: false,
        }
    }

    /// A teammate's broadcast reaches its detectors.
    pub(super) fn receive<R: Recorder>(
        &mut self,
        packet: &Packet,
        run: &mut Run,
        world: &mut World<'_>,
        recorder: &mut R,
    ) {
        world.transitions.clear();
        self.observer.receive(packet, &mut world.transitions);
        let own_pos = position(&self.estimate);
        let i = self.observer.id() as usize;
        for tr in &world.transitions {
            let change = self.autonomy.on_transition(own_pos, tr);
            self.record_task(i, change, &mut run.truth);
            recorder.transition(run, tr);
        }
    }

    /// Opens or closes its task in the ground truth on a change of mode.
    fn record_task(&mut self, i: usize, change: Option<ModeChange>, truth: &mut GroundTruth) {
        let Some(change) = change else { return };
        match change.mode {
            Mode::Hidden { .. } => {
                if let Some(open) = self.task.take() {
                    truth.tasks[open].end_s = Some(change.stamp);
                }
                self.task = Some(truth.tasks.len());
                truth.tasks.push(TaskTruth {
                    robot: truth.robots[i].clone(),
                    start_s: change.stamp,
                    end_s: None,
                });
            }
            Mode::Primary => {
                if let Some(open) = self.task.take() {
                    truth.tasks[open].end_s = Some(change.stamp);
                }
            }
        }
    }

    /// The true state moves with its control and process noise over
    /// `dynamics`' period; the filter predicts over the same period and
    /// corrects with a position measurement.
    pub(super) fn physics(
        &mut self,
        dynamics: &DoubleIntegrator,
        world: &World<'_>,
        rng: &mut ChaCha8Rng,
    ) {
        self.truth = world.noise.step(dynamics, &self.truth, &self.control, rng);
        let y = world.noise.measure(&self.truth, rng);
        self.estimate = world
            .setup
            .kalman
            .correct(&dynamics.step(&self.estimate, &self.control), &y);
    }

    pub(super) fn step(&self, i: usize, stamp_ns: u64) -> VehicleStep<'_> {
        VehicleStep {
            id: i as RobotId,
            stamp_ns,
            truth: &self.truth,
            estimate: &self.estimate,
            mode: self.autonomy.mode(),
            compromised: &self.compromised,
        }
    }
}

impl World<'_> {
    /// The man-in-the-middle on vehicle `i`'s broadcasts, if any, on every
    /// link: the attacks that name no receivers, in scenario order. This is
    /// the copy every receiver gets unless an attack names it
    /// ([`World::link_copy`]).
    pub(super) fn spoof(&self, i: usize, packet: &mut Packet, t: f64, names: &[String]) {
        self.spoof_link(i, None, packet, t, names);
    }

    /// The attacks on vehicle `i`'s broadcasts that falsify the copy
    /// `receiver` gets, in scenario order: those on every link, and those
    /// that name `receiver` (none of those when `receiver` is `None`).
    fn spoof_link(
        &self,
        i: usize,
        receiver: Option<usize>,
        packet: &mut Packet,
        t: f64,
        names: &[String],
    ) {
        for (robot, attack) in &self.attacks {
            if *robot as usize == i
                && (attack.receivers.is_empty()
                    || receiver.is_some_and(|r| attack.receivers.contains(&names[r])))
            {
                spoof(packet, attack, t, names);
            }
        }
    }

    /// Whether an attack on vehicle `i`'s broadcasts falsifies them on some
    /// links only: then each receiver's copy is [`World::link_copy`]'s, and
    /// the sender's honest broadcast has to be kept beside the copy of
    /// [`World::spoof`].
    pub(super) fn per_link(&self, i: usize) -> bool {
        self.attacks
            .iter()
            .any(|(robot, a)| *robot as usize == i && !a.receivers.is_empty())
    }

    /// The copy of vehicle `i`'s broadcast at `t` that the link to
    /// `receiver` carries: `common` (the broadcast as [`World::spoof`]
    /// falsified it for every link) unless an attack names `receiver`; then
    /// `honest` (the broadcast as sent, kept when [`World::per_link`]; `None`
    /// otherwise) falsified by every attack on this link, in scenario order.
    pub(super) fn link_copy<'p>(
        &self,
        i: usize,
        receiver: usize,
        honest: Option<&Packet>,
        common: &'p Packet,
        t: f64,
        names: &[String],
    ) -> Cow<'p, Packet> {
        let Some(honest) = honest else {
            return Cow::Borrowed(common);
        };
        let named = self.attacks.iter().any(|(robot, a)| {
            *robot as usize == i && a.receivers.iter().any(|n| *n == names[receiver])
        });
        if !named {
            return Cow::Borrowed(common);
        }
        let mut copy = honest.clone();
        self.spoof_link(i, Some(receiver), &mut copy, t, names);
        Cow::Owned(copy)
    }
}

/// Applies a man-in-the-middle attack to a broadcast (eq:spoofed_information).
fn spoof(packet: &mut Packet, attack: &AttackSpec, t: f64, names: &[String]) {
    if t < attack.start || attack.end.is_some_and(|e| t >= e) {
        return;
    }
    let elapsed = t - attack.start;
    match attack.kind.as_str() {
        "drift" => {
            // A position ramp matched by a velocity offset: xi(k+1) = A xi(k),
            // so the falsified track is kinematically consistent and only the
            // springs betray it. The ramp stops at `max_offset`.
            let rate = Vec2::new(attack.rate[0], attack.rate[1]);
            let speed = rate.norm();
            let (offset, vel) = if speed * elapsed <= attack.max_offset || speed == 0.0 {
                (rate * elapsed, rate)
            } else {
                (rate * (attack.max_offset / speed), Vec2::zeros())
            };
            packet.state[0] += offset[0];
            packet.state[1] += offset[1];
            packet.state[2] += vel[0];
            packet.state[3] += vel[1];
        }
        "offset" => {
            for q in 0..4 {
                packet.state[q] += attack.offset[q];
            }
        }
        "obstacles" => {
            for o in &mut packet.obstacles {
                o[0] += attack.offset[0];
                o[1] += attack.offset[1];
            }
        }
        "neighbors" => {
            let id = |n: &String| names.iter().position(|m| m == n).map(|i| i as RobotId);
            let remove: Vec<RobotId> = attack.remove.iter().filter_map(id).collect();
            packet.neighbors.retain(|j| !remove.contains(j));
            for j in attack.add.iter().filter_map(id) {
                if !packet.neighbors.contains(&j) {
                    packet.neighbors.push(j);
                }
            }
        }
        _ => {}
    }
}
