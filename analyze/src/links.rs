//! The copies of one broadcast compared across its receivers: direct
//! evidence of a man-in-the-middle on some links (eq:spoofed_information
//! with a falsification that depends on the receiver).
//!
//! In the received profile a recording holds every robot's own copies of
//! every broadcast. One broadcast is one sender and one header stamp; its
//! copies should be the same bytes wherever they arrived. When they are
//! not, the copies that differ from the reference were changed on the way:
//! no statistics are needed. The reference is the sender's own estimate
//! (`/<r>/odom`) at that stamp when the log has it and one group of copies
//! matches it; otherwise the strict majority of the copies. With neither
//! (two receivers that disagree and no odometry) the broadcast is disputed:
//! counted, and no link named.
//!
//! A broadcast whose copies all agree says nothing of its links, even when
//! it differs from the sender's odometry: that is an attack on everything
//! the sender broadcasts (or a sender that lies), the detectors' case, not
//! a link's.
//!
//! The comparison streams: a sender's copies are held until the log has
//! moved [`HOLD_S`] past their stamp, so memory is bounded by the team and
//! the rate, not the log's length.

use std::collections::{BTreeMap, VecDeque};

use serde::Serialize;

use crate::model::State;
use crate::observer::RobotId;

/// How long after its stamp a broadcast's copies are still awaited, s. The
/// copies of one broadcast are logged within the radio's latency of each
/// other; a second is far beyond it.
pub(crate) const HOLD_S: f64 = 2.0;

/// Broadcasts held per sender at most (a sender at 20 Hz has 40 within
/// [`HOLD_S`]): a log whose stamps crowd closer than that is compared
/// oldest first as it goes, and neither memory nor the search for a stamp
/// grows with it.
const MAX_HELD: usize = 1024;

/// Two copies are the same broadcast when every element of the state
/// agrees to `SAME + SAME_RELATIVE |x|` (m, m/s): the same bytes agree
/// exactly; a copy that went through another tool's conversion, or through
/// `float32` on one link (a relative error of 6e-8), agrees to that.
const SAME: f64 = 1e-6;
const SAME_RELATIVE: f64 = 1e-7;

/// One receiver's copy of a broadcast.
#[derive(Clone, Debug)]
struct ReceivedCopy {
    receiver: RobotId,
    state: State,
    /// The obstacles and neighbour set, as one value: a copy that changed
    /// either was tampered with as much as one that moved the state.
    rest: u64,
}

impl ReceivedCopy {
    fn same(&self, other: &ReceivedCopy) -> bool {
        self.rest == other.rest && same_state(&self.state, &other.state)
    }
}

fn same_state(a: &State, b: &State) -> bool {
    a.iter()
        .zip(b.iter())
        .all(|(x, y)| (x - y).abs() <= SAME + SAME_RELATIVE * x.abs().max(y.abs()))
}

/// How often a tampered link's [`LinkSample`]s are kept, s: enough to draw
/// it, bounded in the log's length.
const SAMPLE_PERIOD_S: f64 = 0.5;

/// Where a tampered link was, for drawing it: the sender's true broadcast,
/// what the receiver was told instead, and the receiver's own latest
/// broadcast position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkSample {
    /// The broadcast's stamp, s.
    pub t_s: f64,
    /// The reference copy's position.
    pub sender: [f64; 2],
    /// The tampered copy's position.
    pub told: [f64; 2],
    /// The receiver's position as its latest broadcast had it, when known.
    pub receiver: Option<[f64; 2]>,
}

/// A link found tampered with: the copies `receiver` got of `sender`'s
/// broadcasts that differ from the reference.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TamperedLink {
    /// The robot whose broadcasts were changed on the way.
    #[serde(skip)]
    pub sender: RobotId,
    /// The robot that received them changed.
    #[serde(skip)]
    pub receiver: RobotId,
    /// The first tampered broadcast's stamp, s.
    pub first_s: f64,
    /// The last one's, s.
    pub last_s: f64,
    /// Tampered broadcasts.
    pub broadcasts: u64,
    /// The largest distance of a tampered copy's position from the
    /// reference's, m.
    pub max_position_m: f64,
    /// The same for the velocity, m/s.
    pub max_velocity_mps: f64,
    /// Tampered copies whose obstacles or neighbour set differ.
    pub changed_sets: u64,
    /// Broadcasts whose reference was the sender's odometry; the others'
    /// was the majority of the copies.
    pub by_odometry: u64,
    /// Where it was, every half second of its tampered broadcasts.
    #[serde(skip)]
    pub path: Vec<LinkSample>,
}

/// The comparison, as the log streams past.
#[derive(Clone, Debug, Default)]
pub(crate) struct LinkCompare {
    /// Per sender: the copies of its recent broadcasts, by stamp (ns on the
    /// sender's clock).
    held: Vec<VecDeque<(i64, Vec<ReceivedCopy>)>>,
    /// Emptied copy lists, reused: no allocation per broadcast.
    spare: Vec<Vec<ReceivedCopy>>,
    /// Per sender: its own recent estimates, by stamp.
    own: Vec<BTreeMap<i64, State>>,
    links: BTreeMap<(RobotId, RobotId), TamperedLink>,
    /// Broadcasts with two copies or more, compared.
    compared: u64,
    /// Broadcasts whose copies disagree with no reference to tell which.
    disputed: u64,
    /// Stamps are seconds `(ns - origin) / 1e9` in the report.
    origin_ns: i64,
    /// Each sender's clock offset onto the log's, ns.
    offsets: Vec<i64>,
    /// Each robot's latest position as its broadcasts had it (their
    /// reference copy).
    latest: Vec<Option<[f64; 2]>>,
}

/// What the comparison found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LinkFindings {
    /// Every tampered link, by sender then receiver.
    pub links: Vec<TamperedLink>,
    /// Broadcasts that reached two receivers or more, compared.
    pub compared: u64,
    /// Broadcasts whose copies disagree where neither the sender's
    /// odometry nor a majority says which is right.
    pub disputed: u64,
}

impl LinkCompare {
    /// A comparison whose stamps are reported in seconds from `origin_ns`.
    pub(crate) fn new(origin_ns: i64) -> Self {
        LinkCompare {
            origin_ns,
            ..LinkCompare::default()
        }
    }

    fn grow(&mut self, sender: RobotId) {
        let n = sender as usize + 1;
        if self.held.len() < n {
            self.held.resize_with(n, VecDeque::new);
            self.own.resize_with(n, BTreeMap::new);
            self.offsets.resize(n, 0);
            self.latest.resize(n, None);
        }
    }

    /// `receiver`'s copy of `sender`'s broadcast stamped `stamp_ns` (on
    /// the sender's clock, which is `offset_ns` off the log's); `rest`
    /// stands for its obstacles and neighbour set.
    pub(crate) fn copy(
        &mut self,
        sender: RobotId,
        receiver: RobotId,
        stamp_ns: i64,
        offset_ns: i64,
        state: State,
        rest: u64,
    ) {
        self.grow(sender);
        self.offsets[sender as usize] = offset_ns;
        let held = &mut self.held[sender as usize];
        // Stamps arrive nearly in order: look from the newest.
        let at = held.iter().rposition(|(s, _)| *s <= stamp_ns);
        let k = match at {
            Some(k) if held[k].0 == stamp_ns => k,
            _ => {
                let k = at.map_or(0, |k| k + 1);
                held.insert(k, (stamp_ns, self.spare.pop().unwrap_or_default()));
                k
            }
        };
        let copies = &mut held[k].1;
        if copies.iter().any(|c| c.receiver == receiver) {
            return; // a repeated copy (a recorder that wrote it twice)
        }
        copies.push(ReceivedCopy {
            receiver,
            state,
            rest,
        });
        self.settle(sender, stamp_ns.saturating_sub((HOLD_S * 1e9) as i64));
        while self.held[sender as usize].len() > MAX_HELD {
            let oldest = self.held[sender as usize][0].0;
            self.settle(sender, oldest.saturating_add(1));
        }
    }

    /// `sender`'s own estimate at `stamp_ns`: its `/<r>/odom`, the
    /// reference its copies are held to.
    pub(crate) fn own(&mut self, sender: RobotId, stamp_ns: i64, state: State) {
        self.grow(sender);
        let own = &mut self.own[sender as usize];
        own.insert(stamp_ns, state);
        let before = stamp_ns.saturating_sub((2.0 * HOLD_S * 1e9) as i64);
        while own
            .first_key_value()
            .is_some_and(|(&s, _)| s < before || own.len() > 2 * MAX_HELD)
        {
            own.pop_first();
        }
    }

    /// Compares every held broadcast of `sender` stamped before `before_ns`.
    fn settle(&mut self, sender: RobotId, before_ns: i64) {
        while self.held[sender as usize]
            .front()
            .is_some_and(|(s, _)| *s < before_ns)
        {
            let (stamp, mut copies) = self.held[sender as usize]
                .pop_front()
                .expect("looked at above");
            self.judge(sender, stamp, &copies);
            copies.clear();
            self.spare.push(copies);
        }
    }

    fn judge(&mut self, sender: RobotId, stamp_ns: i64, copies: &[ReceivedCopy]) {
        if copies.len() < 2 {
            if let Some(c) = copies.first() {
                self.latest[sender as usize] = Some([c.state[0], c.state[1]]);
            }
            return;
        }
        self.compared += 1;
        if copies[1..].iter().all(|c| c.same(&copies[0])) {
            let c = &copies[0].state;
            self.latest[sender as usize] = Some([c[0], c[1]]);
            return;
        }
        // Group the copies that agree (a handful of receivers: quadratic is
        // fine).
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (k, c) in copies.iter().enumerate() {
            match groups.iter_mut().find(|g| copies[g[0]].same(c)) {
                Some(g) => g.push(k),
                None => groups.push(vec![k]),
            }
        }
        let own = self.own[sender as usize].get(&stamp_ns);
        let by_odometry = own.and_then(|s| {
            groups
                .iter()
                .position(|g| same_state(&copies[g[0]].state, s))
        });
        let reference = by_odometry.or_else(|| {
            let largest = groups.iter().map(Vec::len).max().unwrap_or(0);
            let mut at = (0..groups.len()).filter(|&g| groups[g].len() == largest);
            match (at.next(), at.next()) {
                (Some(g), None) => Some(g),
                _ => None,
            }
        });
        let Some(reference) = reference else {
            self.disputed += 1;
            return;
        };
        let truth = &copies[groups[reference][0]];
        let at = [truth.state[0], truth.state[1]];
        self.latest[sender as usize] = Some(at);
        // As the replay's seconds, in i128: a hostile stamp and offset
        // cannot overflow it.
        let t = (i128::from(stamp_ns) + i128::from(self.offsets[sender as usize])
            - i128::from(self.origin_ns)) as f64
            / 1e9;
        for (g, members) in groups.iter().enumerate() {
            if g == reference {
                continue;
            }
            for &k in members {
                let c = &copies[k];
                let d = c.state - truth.state;
                let link = self
                    .links
                    .entry((sender, c.receiver))
                    .or_insert(TamperedLink {
                        sender,
                        receiver: c.receiver,
                        first_s: t,
                        last_s: t,
                        broadcasts: 0,
                        max_position_m: 0.0,
                        max_velocity_mps: 0.0,
                        changed_sets: 0,
                        by_odometry: 0,
                        path: Vec::new(),
                    });
                link.first_s = link.first_s.min(t);
                link.last_s = link.last_s.max(t);
                link.broadcasts += 1;
                link.max_position_m = link.max_position_m.max(d[0].hypot(d[1]));
                link.max_velocity_mps = link.max_velocity_mps.max(d[2].hypot(d[3]));
                link.changed_sets += (c.rest != truth.rest) as u64;
                link.by_odometry += by_odometry.is_some() as u64;
                if link
                    .path
                    .last()
                    .is_none_or(|p| t - p.t_s >= SAMPLE_PERIOD_S - 1e-9)
                {
                    link.path.push(LinkSample {
                        t_s: t,
                        sender: at,
                        told: [c.state[0], c.state[1]],
                        receiver: self.latest.get(c.receiver as usize).copied().flatten(),
                    });
                }
            }
        }
    }

    /// The links found tampered with so far, the held broadcasts not yet
    /// compared.
    #[cfg(test)]
    fn tampered(&self) -> impl Iterator<Item = &TamperedLink> + '_ {
        self.links.values()
    }

    /// Compares what is still held and hands the findings over.
    pub(crate) fn finish(mut self) -> LinkFindings {
        for sender in 0..self.held.len() {
            self.settle(sender as RobotId, i64::MAX);
        }
        LinkFindings {
            links: self.links.into_values().collect(),
            compared: self.compared,
            disputed: self.disputed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NS: i64 = 1_000_000_000;

    fn state(x: f64) -> State {
        State::new(x, 0.0, 0.1, 0.0)
    }

    /// Robot 0's broadcasts at 10 Hz to receivers 1..=5, those to 1 and 2
    /// moved by `offset` from `from` s on.
    fn run(offset: f64, from: f64, odometry: bool) -> LinkFindings {
        let mut c = LinkCompare::new(0);
        for k in 0..100i64 {
            let stamp = k * NS / 10;
            let t = k as f64 / 10.0;
            if odometry {
                c.own(0, stamp, state(t));
            }
            for r in 1..=5u16 {
                let moved = r <= 2 && t >= from - 1e-9;
                let x = t + if moved { offset } else { 0.0 };
                c.copy(0, r, stamp, 0, state(x), 7);
            }
        }
        c.finish()
    }

    #[test]
    fn copies_that_differ_from_the_majority_name_their_links() {
        let f = run(0.5, 3.0, false);
        assert_eq!(f.compared, 100);
        assert_eq!(f.disputed, 0);
        let links: Vec<(u16, u16)> = f.links.iter().map(|l| (l.sender, l.receiver)).collect();
        assert_eq!(links, [(0, 1), (0, 2)]);
        for l in &f.links {
            assert!((l.first_s - 3.0).abs() < 1e-9, "{l:?}");
            assert!((l.last_s - 9.9).abs() < 1e-9, "{l:?}");
            assert_eq!(l.broadcasts, 70);
            assert!((l.max_position_m - 0.5).abs() < 1e-9);
            assert_eq!(l.max_velocity_mps, 0.0);
            assert_eq!(l.by_odometry, 0);
        }
    }

    #[test]
    fn copies_that_all_agree_name_no_link_even_against_the_senders_odometry() {
        let mut c = LinkCompare::new(0);
        for k in 0..50i64 {
            c.own(0, k * NS / 10, state(0.0));
            for r in 1..=3u16 {
                c.copy(0, r, k * NS / 10, 0, state(1.0), 0);
            }
        }
        let f = c.finish();
        assert!(f.links.is_empty());
        assert_eq!((f.compared, f.disputed), (50, 0));
    }

    #[test]
    fn the_senders_odometry_outvotes_a_tampered_majority() {
        // Four of five links tampered: the majority is wrong, the
        // odometry is not.
        let mut c = LinkCompare::new(0);
        for k in 0..20i64 {
            let stamp = k * NS / 10;
            c.own(0, stamp, state(0.0));
            for r in 1..=5u16 {
                let x = if r == 5 { 0.0 } else { 2.0 };
                c.copy(0, r, stamp, 0, state(x), 0);
            }
        }
        let f = c.finish();
        let receivers: Vec<u16> = f.links.iter().map(|l| l.receiver).collect();
        assert_eq!(receivers, [1, 2, 3, 4]);
        assert!(f.links.iter().all(|l| l.by_odometry == 20));
    }

    #[test]
    fn two_copies_that_disagree_with_no_odometry_are_disputed() {
        let mut c = LinkCompare::new(0);
        c.copy(0, 1, 0, 0, state(0.0), 0);
        c.copy(0, 2, 0, 0, state(1.0), 0);
        let f = c.finish();
        assert!(f.links.is_empty());
        assert_eq!((f.compared, f.disputed), (1, 1));
    }

    #[test]
    fn a_copy_rounded_to_float32_on_its_link_is_the_same_broadcast() {
        let mut c = LinkCompare::new(0);
        let far = State::new(123.456_789_012, -98.765_432_1, 0.123_456_789, 0.0);
        let rounded = far.map(|x| x as f32 as f64);
        c.copy(0, 1, 0, 0, far, 0);
        c.copy(0, 2, 0, 0, rounded, 0);
        c.copy(0, 3, 0, 0, far + State::new(1e-4, 0.0, 0.0, 0.0), 0);
        let f = c.finish();
        let receivers: Vec<u16> = f.links.iter().map(|l| l.receiver).collect();
        assert_eq!(
            receivers,
            [3],
            "the rounded copy agrees; 0.1 mm off does not"
        );
    }

    #[test]
    fn a_changed_neighbour_set_is_tampering_too() {
        let mut c = LinkCompare::new(0);
        for r in 1..=3u16 {
            c.copy(0, r, 0, 0, state(0.0), if r == 3 { 9 } else { 1 });
        }
        let f = c.finish();
        assert_eq!(f.links.len(), 1);
        assert_eq!((f.links[0].receiver, f.links[0].changed_sets), (3, 1));
        assert_eq!(f.links[0].max_position_m, 0.0);
    }

    #[test]
    fn stamps_crowded_closer_than_any_rate_are_held_boundedly() {
        // A hostile log: 5 000 distinct stamps within a millisecond.
        let mut c = LinkCompare::new(0);
        for k in 0..5_000i64 {
            c.own(0, k, state(0.0));
            for r in 1..=3u16 {
                c.copy(0, r, k, 0, state(0.0), 0);
            }
        }
        assert!(c.held[0].len() <= MAX_HELD);
        assert!(c.own[0].len() <= 2 * MAX_HELD);
        let f = c.finish();
        assert_eq!((f.compared, f.disputed), (5_000, 0));
    }

    #[test]
    fn held_copies_are_compared_once_the_log_has_moved_on() {
        let mut c = LinkCompare::new(0);
        c.copy(0, 1, 0, 0, state(0.0), 0);
        c.copy(0, 2, 0, 0, state(1.0), 0);
        c.copy(0, 3, 0, 0, state(0.0), 0);
        assert_eq!(c.tampered().count(), 0, "still held");
        c.copy(0, 1, 3 * NS, 0, state(0.0), 0);
        assert_eq!(c.tampered().count(), 1);
        assert_eq!(c.held[0].len(), 1, "only the new broadcast is held");
    }
}
