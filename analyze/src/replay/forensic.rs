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
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};

use super::collector::Collector;
use crate::lane::{GiveBack, Lane};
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
    /// The bank of `setup`, its stamps in seconds from `origin_ns`.
    pub(super) fn new(setup: Arc<DetectorSetup>, origin_ns: i64) -> Self {
        let collector = Collector {
            bounds: Some((setup.bounds_plus, setup.bounds_minus)),
            settle: (3.0 * setup.mission.detector.ell) as u64,
            ..Collector::default()
        };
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
/// that changed them apart; obstacles to the micrometre (a copy rounded on
/// its way is not a changed one).
fn rest_of(packet: &Packet) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    packet.neighbors.hash(&mut h);
    for o in &packet.obstacles {
        ((o[0] * 1e6).round() as i64).hash(&mut h);
        ((o[1] * 1e6).round() as i64).hash(&mut h);
    }
    h.finish()
}

/// What the forensic bank is fed, in the order the replay met it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum Kind {
    /// A received copy ([`Forensic::received`]).
    #[default]
    Received,
    /// A robot's own broadcast ([`Forensic::own`]).
    Own,
    /// A robot's clock advanced ([`Forensic::tick`]).
    Tick,
}

/// One thing fed, its packet kept between batches so that copying a
/// broadcast into it reuses its lists.
#[derive(Clone, Debug, Default)]
struct Item {
    kind: Kind,
    receiver: RobotId,
    packet: Packet,
    stamp_ns: Option<i64>,
    offset_ns: i64,
    now: f64,
}

/// Items handed to the lane at a time.
const BATCH: usize = 2048;

/// How many items ahead a received copy's state is asked for.
const AHEAD: usize = 6;

/// Batches beside the one being filled: up to this many are on the lane.
const SPARE: usize = 3;

/// The forensic bank, run where the replay runs or on a [`Lane`]: the same
/// items in the same order either way, so the same result.
pub(super) enum Bank {
    Inline(Box<Forensic>),
    OnLane(OnLane),
}

/// The bank on a lane, fed in batches; emptied batches come back to be
/// filled again.
pub(super) struct OnLane {
    lane: Lane,
    forensic: Arc<Mutex<Forensic>>,
    batch: Vec<Item>,
    len: usize,
    /// Emptied batches back from the lane: [`SPARE`] less those on it.
    spare: Vec<Vec<Item>>,
    give_back: Sender<Vec<Item>>,
    back: Receiver<Vec<Item>>,
}

impl Bank {
    /// The bank of [`Forensic::new`], on `lane` when given (else where the
    /// replay runs).
    pub(super) fn new(setup: Arc<DetectorSetup>, origin_ns: i64, lane: Option<&Lane>) -> Self {
        let forensic = Forensic::new(setup, origin_ns);
        let Some(lane) = lane else {
            return Bank::Inline(Box::new(forensic));
        };
        // Up to four batches go round (one filled, up to three on the
        // lane), so that their items' lists are allocated once.
        let (give_back, back) = channel::<Vec<Item>>();
        Bank::OnLane(OnLane {
            lane: lane.clone(),
            forensic: Arc::new(Mutex::new(forensic)),
            batch: Vec::new(),
            len: 0,
            spare: vec![Vec::new(); SPARE],
            give_back,
            back,
        })
    }

    pub(super) fn received(
        &mut self,
        receiver: RobotId,
        packet: &Packet,
        stamp_ns: i64,
        offset_ns: i64,
    ) {
        match self {
            Bank::Inline(f) => f.received(receiver, packet, stamp_ns, offset_ns),
            Bank::OnLane(t) => t.item(|i| {
                i.kind = Kind::Received;
                i.receiver = receiver;
                i.packet.clone_from(packet);
                i.stamp_ns = Some(stamp_ns);
                i.offset_ns = offset_ns;
            }),
        }
    }

    pub(super) fn own(&mut self, packet: &Packet, stamp_ns: Option<i64>) {
        match self {
            Bank::Inline(f) => f.own(packet, stamp_ns),
            Bank::OnLane(t) => t.item(|i| {
                i.kind = Kind::Own;
                i.packet.clone_from(packet);
                i.stamp_ns = stamp_ns;
            }),
        }
    }

    pub(super) fn tick(&mut self, id: RobotId, now: f64) {
        match self {
            Bank::Inline(f) => f.tick(id, now),
            Bank::OnLane(t) => t.item(|i| {
                i.kind = Kind::Tick;
                i.receiver = id;
                i.now = now;
            }),
        }
    }

    /// Everything fed so far, through the bank.
    pub(super) fn finish(self) -> ForensicParts {
        match self {
            Bank::Inline(f) => f.finish(),
            Bank::OnLane(mut t) => {
                t.flush();
                t.lane.wait();
                t.lane.resume_panic();
                let OnLane { forensic, .. } = t;
                // Every job that held it has run and dropped it.
                let f = Arc::try_unwrap(forensic)
                    .unwrap_or_else(|_| unreachable!("the lane has run every job"));
                f.into_inner().unwrap_or_else(|e| e.into_inner()).finish()
            }
        }
    }
}

impl OnLane {
    /// The next item of the batch, filled by `fill`; a full batch goes.
    fn item(&mut self, fill: impl FnOnce(&mut Item)) {
        if self.len == self.batch.len() {
            self.batch.push(Item::default());
        }
        fill(&mut self.batch[self.len]);
        self.len += 1;
        if self.len == BATCH {
            self.flush();
        }
    }

    /// Feeds the batch, where there is time for it: here when the lane
    /// has work queued and none of the bank's (the replay is ahead of the
    /// lane, and would only wait for it), else on the lane after the
    /// bank's batches there. Either way in the order fed, so the same
    /// result. Every job gives its batch back, even one that panics
    /// (`finish` raises it).
    fn flush(&mut self) {
        if self.len == 0 {
            return;
        }
        let len = std::mem::take(&mut self.len);
        self.spare.extend(self.back.try_iter());
        if self.spare.len() == SPARE && self.lane.queued() >= 1 {
            if let Ok(mut f) = self.forensic.lock() {
                f.feed_all(&self.batch[..len]);
            }
            return;
        }
        if self.spare.is_empty() {
            // All are on the lane: wait for the first.
            self.spare.extend(self.back.recv());
        }
        let next = self.spare.pop().unwrap_or_default();
        let items = std::mem::replace(&mut self.batch, next);
        let forensic = Arc::clone(&self.forensic);
        let mut items = GiveBack::new(items, self.give_back.clone());
        self.lane.run(move || {
            // Poisoned by a panic before: given back unfed.
            if let Ok(mut f) = forensic.lock() {
                f.feed_all(&items.get_mut()[..len]);
            }
        });
    }
}

impl Forensic {
    /// [`Forensic::feed`] of each item in turn, each received copy's state
    /// asked for some items before it is replayed on a large team
    /// ([`crate::prefetch`]).
    fn feed_all(&mut self, items: &[Item]) {
        let ahead = crate::prefetch::pays(self.observers.len());
        for (k, item) in items.iter().enumerate() {
            if let Some(ahead) = items.get(k + AHEAD).filter(|_| ahead) {
                if ahead.kind == Kind::Received {
                    self.prefetch(ahead.receiver, &ahead.packet);
                }
            }
            self.feed(item);
        }
    }

    /// Asks for what [`Forensic::received`] of `packet` by `receiver` will
    /// read: the pair, and the histories its control is judged on.
    fn prefetch(&self, receiver: RobotId, packet: &Packet) {
        let sender = packet.sender as usize;
        let inputs = if self.receives.get(sender) == Some(&true) {
            self.inputs.get(sender).map(|v| &v[..])
        } else {
            None
        };
        if let Some(o) = self.observers.get(receiver as usize) {
            o.prefetch(packet.sender, &packet.neighbors, inputs, false);
        }
        self.collector
            .pairs
            .prefetch((receiver, packet.sender), false);
    }

    fn feed(&mut self, item: &Item) {
        match item.kind {
            Kind::Received => self.received(
                item.receiver,
                &item.packet,
                item.stamp_ns.unwrap_or(0),
                item.offset_ns,
            ),
            Kind::Own => self.own(&item.packet, item.stamp_ns),
            Kind::Tick => self.tick(item.receiver, item.now),
        }
    }
}
