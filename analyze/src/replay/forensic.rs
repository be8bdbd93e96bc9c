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
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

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

/// Items handed to the thread at a time.
const BATCH: usize = 2048;

/// The forensic bank, run where the replay runs or on a thread of its own:
/// the same items in the same order either way, so the same result.
pub(super) enum Bank {
    Inline(Box<Forensic>),
    Threaded(Threaded),
}

/// The bank on its own thread, fed in batches; emptied batches come back
/// to be filled again.
pub(super) struct Threaded {
    batch: Vec<Item>,
    len: usize,
    to_bank: Option<SyncSender<(Vec<Item>, usize)>>,
    back: Receiver<Vec<Item>>,
    bank: Option<JoinHandle<Forensic>>,
}

impl Bank {
    /// The bank of [`Forensic::new`], on a thread of its own when
    /// `threaded` and the system gives one (else where the replay runs).
    pub(super) fn new(setup: Arc<DetectorSetup>, origin_ns: i64, threaded: bool) -> Self {
        if !threaded {
            return Bank::Inline(Box::new(Forensic::new(setup, origin_ns)));
        }
        let (to_bank, batches) = sync_channel::<(Vec<Item>, usize)>(2);
        // Four batches in all go round (one filled, two waiting, one being
        // fed), so that their items' lists are allocated once, and freed
        // at the end by the thread that allocated them.
        let (give_back, back) = sync_channel::<Vec<Item>>(3);
        for _ in 0..3 {
            let _ = give_back.try_send(Vec::new());
        }
        let theirs = Arc::clone(&setup);
        let spawned = std::thread::Builder::new()
            .name("meshwatch-forensic".into())
            .spawn(move || {
                let mut f = Forensic::new(theirs, origin_ns);
                for (items, len) in batches {
                    for item in &items[..len] {
                        f.feed(item);
                    }
                    // Given back: there is always room (four batches go
                    // round, three fit), and never waiting keeps finishing
                    // from waiting on both sides (the replay may be gone).
                    let _ = give_back.try_send(items);
                }
                f
            });
        let Ok(bank) = spawned else {
            return Bank::Inline(Box::new(Forensic::new(setup, origin_ns)));
        };
        Bank::Threaded(Threaded {
            batch: Vec::new(),
            len: 0,
            to_bank: Some(to_bank),
            back,
            bank: Some(bank),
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
            Bank::Threaded(t) => t.item(|i| {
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
            Bank::Threaded(t) => t.item(|i| {
                i.kind = Kind::Own;
                i.packet.clone_from(packet);
                i.stamp_ns = stamp_ns;
            }),
        }
    }

    pub(super) fn tick(&mut self, id: RobotId, now: f64) {
        match self {
            Bank::Inline(f) => f.tick(id, now),
            Bank::Threaded(t) => t.item(|i| {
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
            Bank::Threaded(mut t) => {
                t.flush();
                drop(t.to_bank.take());
                let f = t
                    .bank
                    .take()
                    .expect("joined once")
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                f.finish()
            }
        }
    }
}

impl Threaded {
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

    /// Hands the batch to the bank, and takes an emptied one back to fill,
    /// waiting for it while the others are in flight (a new one when the
    /// bank's thread is gone).
    fn flush(&mut self) {
        if self.len == 0 {
            return;
        }
        let next = self.back.recv().unwrap_or_default();
        let full = std::mem::replace(&mut self.batch, next);
        let sent = self.to_bank.as_ref().map(|tx| tx.send((full, self.len)));
        self.len = 0;
        if let Some(Err(_)) = sent {
            // The bank's thread is gone: it panicked. Joining says why.
            if let Some(bank) = self.bank.take() {
                if let Err(panic) = bank.join() {
                    std::panic::resume_unwind(panic);
                }
            }
        }
    }
}

impl Forensic {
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
