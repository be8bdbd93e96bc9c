//! The forensic view of the received profile: what happened, as the
//! recording shows it, beside what each robot could know on board.
//!
//! On board, observer `i` predicts teammate `j`'s control from `i`'s own
//! copies of `j`'s neighbours (eq:neighbor_predict): if a man-in-the-middle
//! changed what `i` received of `h`, an honest `j` that moved on its own,
//! honest copy of `h` looks inconsistent, and an honest `j` deceived on its
//! link from `h` looks inconsistent to everyone who was not. Offline, the
//! recording holds every robot's own copies (`/<r>/received`), so here
//! `j`'s control is predicted from what `j` received. Where the log has no
//! `/<j>/received`, from the observer's copies, as on board, and the report
//! says so. Beside it, the copies of each broadcast are compared across
//! their receivers ([`LinkCompare`]): the links whose copies differ.

use std::hash::{Hash, Hasher};
use std::sync::Arc;

use super::collector::Collector;
use crate::links::{LinkCompare, LinkFindings};
use crate::model::position;
use crate::model::timing::History;
use crate::observer::{Observer, Packet, RobotId};
use crate::setup::DetectorSetup;

/// The forensic observers, every robot's inputs, and the comparison.
pub(super) struct Forensic {
    setup: Arc<DetectorSetup>,
    observers: Vec<Observer>,
    /// Per robot, what it received of each sender, by stamp: its control's
    /// inputs.
    inputs: Vec<Vec<History>>,
    /// Robots the log holds received copies of (their `/<r>/received`).
    receives: Vec<bool>,
    /// Robots whose control was predicted from an observer's copies: the
    /// log held nothing they received (yet).
    from_observer: Vec<bool>,
    pub(super) collector: Collector,
    links: LinkCompare,
}

/// What the forensic view hands to the analysis.
pub(super) struct ForensicParts {
    pub(super) collector: Collector,
    pub(super) observers: Vec<Observer>,
    pub(super) links: LinkFindings,
    pub(super) from_observer: Vec<RobotId>,
}

impl Forensic {
    pub(super) fn new(setup: Arc<DetectorSetup>, collector: Collector, origin_ns: i64) -> Self {
        Forensic {
            setup,
            observers: Vec::new(),
            inputs: Vec::new(),
            receives: Vec::new(),
            from_observer: Vec::new(),
            collector,
            links: LinkCompare::new(origin_ns),
        }
    }

    fn grow(&mut self, id: RobotId) {
        while self.observers.len() <= id as usize {
            let mut o = Observer::new(self.observers.len() as RobotId, Arc::clone(&self.setup));
            o.record_samples = true;
            self.observers.push(o);
            self.inputs.push(Vec::new());
            self.receives.push(false);
            self.from_observer.push(false);
        }
    }

    /// `receiver`'s copy of a broadcast (`packet`), stamped `stamp_ns` on
    /// the sender's clock, `offset_ns` off the log's.
    pub(super) fn received(
        &mut self,
        receiver: RobotId,
        packet: &Packet,
        stamp_ns: i64,
        offset_ns: i64,
    ) {
        let sender = packet.sender;
        self.grow(receiver.max(sender));
        self.receives[receiver as usize] = true;
        let inputs = if self.receives[sender as usize] {
            Some(&self.inputs[sender as usize][..])
        } else {
            self.from_observer[sender as usize] = true;
            None
        };
        self.observers[receiver as usize].receive_judged_on(packet, &mut self.collector, inputs);
        let mine = &mut self.inputs[receiver as usize];
        if mine.len() <= sender as usize {
            mine.resize_with(sender as usize + 1, History::default);
        }
        mine[sender as usize].push(packet.stamp, position(&packet.state));
        self.links.copy(
            sender,
            receiver,
            stamp_ns,
            offset_ns,
            packet.state,
            rest_of(packet),
        );
    }

    /// `id`'s own broadcast as it sent it (its odometry, or the first copy
    /// of a robot whose odometry the log lacks), stamped as `received`'s.
    pub(super) fn own(&mut self, packet: &Packet, stamp_ns: Option<i64>) {
        self.grow(packet.sender);
        self.observers[packet.sender as usize].own(packet);
        if let Some(stamp_ns) = stamp_ns {
            self.links.own(packet.sender, stamp_ns, packet.state);
        }
    }

    /// Advances `id`'s clock, as the on-board bank's.
    pub(super) fn tick(&mut self, id: RobotId, now: f64) {
        self.grow(id);
        self.observers[id as usize].tick(now, &mut self.collector);
    }

    pub(super) fn finish(self) -> ForensicParts {
        ForensicParts {
            collector: self.collector,
            observers: self.observers,
            links: self.links.finish(),
            // A robot whose copies began a little after its first
            // broadcasts is not one whose copies the log lacks.
            from_observer: (0..self.from_observer.len())
                .filter(|&j| self.from_observer[j] && !self.receives[j])
                .map(|j| j as RobotId)
                .collect(),
        }
    }
}

/// A broadcast's obstacles and neighbour set as one value, to tell copies
/// that changed them apart.
fn rest_of(packet: &Packet) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    packet.neighbors.hash(&mut h);
    for o in &packet.obstacles {
        o[0].to_bits().hash(&mut h);
        o[1].to_bits().hash(&mut h);
    }
    h.finish()
}
