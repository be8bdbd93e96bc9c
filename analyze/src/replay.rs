//! The replay engine: every robot's received broadcasts, in log order,
//! through its own [`Observer`] (section III), rebuilt offline.
//!
//! It consumes the decoded records of a log as a stream ([`LogEvent`]) and
//! keeps only what the outputs need: the detectors' state, and (on request)
//! the series a viewer draws. Two input profiles (DESIGN.md):
//!
//! - **received**: `/<r>/received` topics exist. Observer `r` runs on exactly
//!   the broadcasts `r` received, its own broadcasts taken from `/<r>/odom`.
//! - **odometry**: only `nav_msgs/Odometry` per robot. Every robot within
//!   `delta_c` hears every odometry message as a broadcast; the sender's
//!   neighbour set comes from the Gabriel rule on the latest broadcast
//!   positions, its obstacles from the mission's map.
//!
//! Stamps are seconds from the log's first message.

use std::collections::{BTreeMap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::Arc;

use serde::Serialize;

use crate::detect::bounds::AlarmBounds;
use crate::model::gabriel::gabriel_neighbors;
use crate::model::{State, Vec2};
use crate::observer::{
    Evidence, Observer, ObserverSink, Packet, PairSample, RobotId, SkipReason, Transition, Verdict,
};
use crate::schema::{Broadcast, Odometry, PoseStamped, Status, Time};
use crate::setup::DetectorSetup;

/// One decoded record of the log schema, as the replay consumes it.
#[derive(Clone, Copy, Debug)]
pub enum LogEvent<'a> {
    /// A broadcast on `/<robot>/received`.
    Received { robot: &'a str, msg: &'a Broadcast },
    /// `/<robot>/odom`.
    Odometry { robot: &'a str, msg: &'a Odometry },
    /// `/ground_truth/<robot>/pose`.
    GroundTruth {
        robot: &'a str,
        msg: &'a PoseStamped,
    },
    /// `/<robot>/status`.
    Status { robot: &'a str, msg: &'a Status },
}

/// A [`LogEvent`] that owns its message: what a sweep keeps in memory to
/// replay one decoded log under many settings.
// Odometry's covariances make that variant large; a box per message would
// cost more than the space.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum OwnedEvent {
    Received {
        robot: Arc<str>,
        msg: Broadcast,
    },
    Odometry {
        robot: Arc<str>,
        msg: Odometry,
    },
    GroundTruth {
        robot: Arc<str>,
        msg: PoseStamped,
    },
    Status {
        robot: Arc<str>,
        msg: Status,
    },
    /// A message the replay counts as skipped, with the reason.
    Unusable {
        reason: Arc<str>,
    },
}

impl OwnedEvent {
    /// Copies a borrowed event.
    pub fn from_event(e: &LogEvent<'_>, robot: &Arc<str>) -> Self {
        match *e {
            LogEvent::Received { msg, .. } => OwnedEvent::Received {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::Odometry { msg, .. } => OwnedEvent::Odometry {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::GroundTruth { msg, .. } => OwnedEvent::GroundTruth {
                robot: robot.clone(),
                msg: msg.clone(),
            },
            LogEvent::Status { msg, .. } => OwnedEvent::Status {
                robot: robot.clone(),
                msg: msg.clone(),
            },
        }
    }

    /// Feeds the event to a replay.
    pub fn replay_into(&self, replay: &mut Replay) {
        match self {
            OwnedEvent::Received { robot, msg } => replay.push(LogEvent::Received { robot, msg }),
            OwnedEvent::Odometry { robot, msg } => replay.push(LogEvent::Odometry { robot, msg }),
            OwnedEvent::GroundTruth { robot, msg } => {
                replay.push(LogEvent::GroundTruth { robot, msg })
            }
            OwnedEvent::Status { robot, msg } => replay.push(LogEvent::Status { robot, msg }),
            OwnedEvent::Unusable { reason } => replay.skip(reason),
        }
    }
}

/// Which input profile a replay runs (DESIGN.md, "The log schema").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    Received,
    Odometry,
}

impl Profile {
    pub fn as_str(self) -> &'static str {
        match self {
            Profile::Received => "received",
            Profile::Odometry => "odometry",
        }
    }
}

/// What the replay records beyond decisions.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// Keep every pair's detector series (alarm rates, test variables,
    /// switch rate) for drawing.
    pub series: bool,
    /// Keep positions, velocities and neighbour sets over time for drawing.
    pub trails: bool,
    /// Accumulate the empirical statistics of the detectors over residuals
    /// stamped in `[from, to]` s ([`WindowStats`]), for calibration.
    pub window: Option<(f64, f64)>,
}

/// Empirical statistics of the detectors over a time window, pooled over
/// pairs, per element `q` and sign (index `2 q + (0 for +, 1 for -)`). Only
/// samples of pairs that have run for at least `3 ell` samples count, so that
/// the MRE has forgotten its start at `E[A]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct WindowStats {
    pub samples: [u64; 8],
    pub alarms: [u64; 8],
    /// Sum and sum of squares of `A_hat`.
    pub sum: [f64; 8],
    pub sum_sq: [f64; 8],
    /// Residual signs per element, and how often they switched
    /// (eq:Sign_Switch applied to the inter-vehicle residual).
    pub sign_samples: [u64; 4],
    pub sign_switches: [u64; 4],
    pub positive: [u64; 4],
}

/// The names of the robots, by id.
#[derive(Clone, Debug, Default)]
pub struct RobotTable {
    names: Vec<String>,
    /// Every broadcast names its sender, receiver and neighbours: this is
    /// looked up several times per message, so by hash, not by comparing.
    /// Names of up to 15 bytes (every name a fleet has in practice) are
    /// found in `short`; longer ones in `index`.
    short: ShortNames,
    index: HashMap<Box<str>, RobotId, BuildHasherDefault<NameHasher>>,
}

/// An open-addressing table of names of up to 16 bytes, each read as a
/// `u128` and its length ([`ShortNames::key`]): a lookup is a few loads, a
/// multiply and whole-key compares, where a byte-wise hash and `memcmp`
/// cost about a tenth of `analyze --report` (callgrind, BENCHMARKS.md).
#[derive(Clone, Debug, Default)]
struct ShortNames {
    /// Keys, with `lens`; the length is a power of two, at least twice the
    /// entries.
    keys: Vec<u128>,
    /// Each slot's name length, [`ShortNames::EMPTY`] for an empty slot.
    lens: Vec<u8>,
    ids: Vec<RobotId>,
    len: usize,
}

impl ShortNames {
    const EMPTY: u8 = u8::MAX;

    /// The name as two overlapping little-endian words, the first and the
    /// last bytes of it: with the length, that fixes every byte. `None` past
    /// 16 bytes.
    fn key(name: &str) -> Option<(u128, u8)> {
        let b = name.as_bytes();
        let n = b.len();
        let word = |at: usize, w: usize| -> u64 {
            let mut x = 0u64;
            for (k, &byte) in b[at..at + w].iter().enumerate() {
                x |= u64::from(byte) << (8 * k);
            }
            x
        };
        let (lo, hi) = match n {
            0..=3 => (word(0, n), 0),
            4..=7 => {
                let first = u32::from_le_bytes(b[..4].try_into().expect("4 bytes"));
                let last = u32::from_le_bytes(b[n - 4..].try_into().expect("4 bytes"));
                (u64::from(first) | u64::from(last) << 32, 0)
            }
            8..=16 => (
                u64::from_le_bytes(b[..8].try_into().expect("8 bytes")),
                u64::from_le_bytes(b[n - 8..].try_into().expect("8 bytes")),
            ),
            _ => return None,
        };
        Some((u128::from(lo) | u128::from(hi) << 64, n as u8))
    }

    /// The slot of `key`, or of the empty slot where it would go.
    fn slot(&self, (key, len): (u128, u8)) -> usize {
        let mask = self.keys.len() - 1;
        let h = ((key as u64) ^ ((key >> 64) as u64).rotate_left(29) ^ u64::from(len))
            .wrapping_mul(0x9e37_79b9_7f4a_7c15);
        // The top bits: a product's low bits see only the key's low bits.
        let mut i = (h >> (64 - self.keys.len().trailing_zeros())) as usize & mask;
        while self.lens[i] != Self::EMPTY && (self.keys[i] != key || self.lens[i] != len) {
            i = (i + 1) & mask;
        }
        i
    }

    fn get(&self, key: (u128, u8)) -> Option<RobotId> {
        if self.keys.is_empty() {
            return None;
        }
        let i = self.slot(key);
        (self.lens[i] != Self::EMPTY).then(|| self.ids[i])
    }

    fn insert(&mut self, key: (u128, u8), id: RobotId) {
        if 2 * (self.len + 1) > self.keys.len() {
            let old: Vec<((u128, u8), RobotId)> = (0..self.keys.len())
                .filter(|&i| self.lens[i] != Self::EMPTY)
                .map(|i| ((self.keys[i], self.lens[i]), self.ids[i]))
                .collect();
            let size = (2 * (self.len + 1)).next_power_of_two().max(16);
            self.keys = vec![0; size];
            self.lens = vec![Self::EMPTY; size];
            self.ids = vec![0; size];
            for (k, id) in old {
                let i = self.slot(k);
                (self.keys[i], self.lens[i], self.ids[i]) = (k.0, k.1, id);
            }
        }
        let i = self.slot(key);
        if self.lens[i] == Self::EMPTY {
            self.len += 1;
        }
        (self.keys[i], self.lens[i], self.ids[i]) = (key.0, key.1, id);
    }
}

/// FNV-1a: robot names are short, and a table holds a few hundred at most,
/// so a simple hash beats SipHash's set-up (names come from logs, but a
/// log that collides them on purpose only slows its own replay).
pub(crate) struct NameHasher(u64);

impl Default for NameHasher {
    fn default() -> Self {
        NameHasher(0xcbf2_9ce4_8422_2325)
    }
}

impl Hasher for NameHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.0 = h;
    }
}

impl RobotTable {
    /// A table with `names` in natural order (`robot2` before `robot10`).
    pub fn new<S: AsRef<str>>(names: &[S]) -> Self {
        let mut sorted: Vec<String> = names.iter().map(|s| s.as_ref().to_string()).collect();
        sorted.sort_by(|a, b| natural_cmp(a, b));
        sorted.dedup();
        let mut t = RobotTable::default();
        for n in sorted {
            t.id(&n);
        }
        t
    }

    /// The id of `name`, adding it when new.
    pub fn id(&mut self, name: &str) -> RobotId {
        let key = ShortNames::key(name);
        let known = match key {
            Some(k) => self.short.get(k),
            None => self.index.get(name).copied(),
        };
        if let Some(id) = known {
            return id;
        }
        let id = self.names.len() as RobotId;
        self.names.push(name.to_string());
        match key {
            Some(k) => self.short.insert(k, id),
            None => {
                self.index.insert(name.into(), id);
            }
        }
        id
    }

    pub fn get(&self, name: &str) -> Option<RobotId> {
        match ShortNames::key(name) {
            Some(k) => self.short.get(k),
            None => self.index.get(name).copied(),
        }
    }

    pub fn name(&self, id: RobotId) -> &str {
        &self.names[id as usize]
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// Compares names with their digit runs as numbers: `robot2 < robot10`.
pub(crate) fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let key = |s: &str| -> Vec<(String, u64)> {
        let mut out = Vec::new();
        let mut text = String::new();
        let mut chars = s.chars().peekable();
        while let Some(c) = chars.next() {
            if c.is_ascii_digit() {
                let mut n = c.to_digit(10).unwrap_or(0) as u64;
                while let Some(d) = chars.peek().and_then(|d| d.to_digit(10)) {
                    n = n.saturating_mul(10).saturating_add(d as u64);
                    chars.next();
                }
                out.push((std::mem::take(&mut text), n));
            } else {
                text.push(c);
            }
        }
        out.push((text, 0));
        out
    };
    key(a).cmp(&key(b)).then_with(|| a.cmp(b))
}

/// One pair's detector series, columnar.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PairSeries {
    pub observer: RobotId,
    pub subject: RobotId,
    pub t_s: Vec<f64>,
    /// `A_hat+` and `A_hat-` per element `[px, py, vx, vy]`.
    pub a_plus: [Vec<f64>; 4],
    pub a_minus: [Vec<f64>; 4],
    pub s_plus: [Vec<i32>; 4],
    pub s_minus: [Vec<i32>; 4],
    pub residual: [Vec<f64>; 4],
    /// `H_hat`, NaN while the sign-switch detector does not run.
    pub switch_rate: Vec<f64>,
    pub verdict: Vec<Verdict>,
}

impl PairSeries {
    /// An empty series of `observer` watching `subject`, with room for `n`
    /// samples in every column.
    pub fn with_capacity(observer: RobotId, subject: RobotId, n: usize) -> Self {
        let col = || Vec::with_capacity(n);
        PairSeries {
            observer,
            subject,
            t_s: col(),
            a_plus: std::array::from_fn(|_| col()),
            a_minus: std::array::from_fn(|_| col()),
            s_plus: std::array::from_fn(|_| Vec::with_capacity(n)),
            s_minus: std::array::from_fn(|_| Vec::with_capacity(n)),
            residual: std::array::from_fn(|_| col()),
            switch_rate: col(),
            verdict: Vec::with_capacity(n),
        }
    }
}

/// One robot's positions over time, columnar.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Track {
    pub t_s: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
}

impl Track {
    fn push(&mut self, t: f64, s: &State) {
        self.t_s.push(t);
        self.x.push(s[0]);
        self.y.push(s[1]);
        self.vx.push(s[2]);
        self.vy.push(s[3]);
    }

    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// What the log shows of one robot's motion.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RobotTracks {
    /// Its broadcasts as received (after any tampering), one per stamp.
    pub broadcast: Track,
    /// Its broadcast neighbour set at each broadcast stamp.
    pub neighbors: Vec<Vec<RobotId>>,
    /// Its own estimate (`/<r>/odom`), world frame.
    pub estimate: Track,
    /// Its true pose, when the log has it.
    pub truth: Track,
}

/// An object estimate (eq:object_estimate) an observer made from a
/// recognised signature.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectEstimate {
    pub t_s: f64,
    pub observer: RobotId,
    /// The vehicle whose signature it read.
    pub source: RobotId,
    pub x: f64,
    pub y: f64,
}

/// An on-board decision (`/<r>/status`) the replay did not reproduce.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    pub t_s: f64,
    pub robot: RobotId,
    /// `R_i` as the robot logged it.
    pub on_board: Vec<RobotId>,
    /// `R_i` as the replay has it at that time.
    pub replay: Vec<RobotId>,
}

/// Messages given to the replay and what became of them.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MessageUse {
    pub used: u64,
    pub skipped: BTreeMap<String, u64>,
}

impl MessageUse {
    pub fn skip(&mut self, reason: &str) {
        *self.skipped.entry(reason.to_string()).or_default() += 1;
    }
}

/// The result of a replay.
#[derive(Clone, Debug)]
pub struct Analysis {
    pub robots: RobotTable,
    pub profile: Profile,
    /// Log time of the first message, ns since the epoch.
    pub start_ns: u64,
    /// Stamp of the last message, s.
    pub end_s: f64,
    pub transitions: Vec<Transition>,
    pub object_estimates: Vec<ObjectEstimate>,
    pub series: Vec<PairSeries>,
    pub tracks: Vec<RobotTracks>,
    /// The final verdict of every pair that was monitored.
    pub final_verdicts: BTreeMap<(RobotId, RobotId), Verdict>,
    /// Pairs whose detectors produced at least one residual, with the number
    /// of residuals.
    pub monitored: BTreeMap<(RobotId, RobotId), u64>,
    /// Per pair, residual samples with each alarm rate outside its bounds,
    /// indexed `2 q + (0 for A_hat+, 1 for A_hat-)`, `q` over `[px, py, vx, vy]`.
    pub outside_bounds: BTreeMap<(RobotId, RobotId), [u64; 8]>,
    /// With [`ReplayOptions::window`]: the detectors' empirical statistics.
    pub window_stats: Option<WindowStats>,
    pub status_compared: u64,
    pub disagreements: Vec<Disagreement>,
    pub messages: MessageUse,
    /// Broadcasts that gave no residual, by reason (not lost: a broadcast
    /// still updates what the observer heard).
    pub no_residual: BTreeMap<SkipReason, u64>,
}

/// One pair's counts of its samples.
#[derive(Clone, Copy, Default)]
struct PairCounts {
    /// Samples monitored.
    monitored: u64,
    /// Samples with each alarm rate outside its bounds, indexed
    /// `2 q + (0 for +, 1 for -)` (counted when bounds are in force).
    outside: [u64; 8],
    /// The sign of the last nonzero residual per element, in the window.
    last_signs: [i8; 4],
}

/// Everything an observer's detectors emit during a replay.
#[derive(Default)]
struct Collector {
    record_series: bool,
    /// The bounds in force for `A_hat+` and `A_hat-`.
    bounds: Option<(AlarmBounds, AlarmBounds)>,
    /// Per pair, what is counted of its samples (one lookup per sample).
    pairs: BTreeMap<(RobotId, RobotId), PairCounts>,
    window: Option<(f64, f64)>,
    /// Samples before a pair's statistics count.
    settle: u64,
    stats: WindowStats,
    transitions: Vec<Transition>,
    series: BTreeMap<(RobotId, RobotId), PairSeries>,
    /// Per pair, the samples of the piece last taken: the next piece's
    /// columns are allocated that long at once, not grown sample by sample.
    piece_len: BTreeMap<(RobotId, RobotId), usize>,
    /// Samples in `series` since it was last taken.
    buffered: usize,
    no_residual: BTreeMap<SkipReason, u64>,
}

impl ObserverSink for Collector {
    fn transition(&mut self, t: &Transition) {
        self.transitions.push(t.clone());
    }

    fn sample(&mut self, s: &PairSample) {
        let counts = self.pairs.entry((s.observer, s.subject)).or_default();
        counts.monitored += 1;
        let n = counts.monitored;
        if let Some((from, to)) = self.window {
            if s.stamp >= from && s.stamp <= to && n > self.settle {
                let st = &mut self.stats;
                for q in 0..4 {
                    for (k, (a, z)) in [
                        (s.a_plus[q], s.alarm_plus[q]),
                        (s.a_minus[q], s.alarm_minus[q]),
                    ]
                    .into_iter()
                    .enumerate()
                    {
                        let i = 2 * q + k;
                        st.samples[i] += 1;
                        st.alarms[i] += z as u64;
                        st.sum[i] += a;
                        st.sum_sq[i] += a * a;
                    }
                }
                for (q, last) in counts.last_signs.iter_mut().enumerate() {
                    let sign = if s.residual[q] > 0.0 {
                        1
                    } else if s.residual[q] < 0.0 {
                        -1
                    } else {
                        0
                    };
                    if sign != 0 {
                        st.sign_samples[q] += 1;
                        st.positive[q] += (sign > 0) as u64;
                        st.sign_switches[q] += (*last == -sign) as u64;
                        *last = sign;
                    }
                }
            }
        }
        if let Some((plus, minus)) = self.bounds {
            let out = &mut counts.outside;
            for q in 0..4 {
                out[2 * q] += !plus.contains(s.a_plus[q]) as u64;
                out[2 * q + 1] += !minus.contains(s.a_minus[q]) as u64;
            }
        }
        if !self.record_series {
            return;
        }
        let p = self
            .series
            .entry((s.observer, s.subject))
            .or_insert_with(|| {
                let n = self.piece_len.get(&(s.observer, s.subject)).copied();
                PairSeries::with_capacity(s.observer, s.subject, n.unwrap_or(0))
            });
        p.t_s.push(s.stamp);
        self.buffered += 1;
        for q in 0..4 {
            p.a_plus[q].push(s.a_plus[q]);
            p.a_minus[q].push(s.a_minus[q]);
            p.s_plus[q].push(s.s_plus[q]);
            p.s_minus[q].push(s.s_minus[q]);
            p.residual[q].push(s.residual[q]);
        }
        p.switch_rate.push(s.switch_rate.unwrap_or(f64::NAN));
        p.verdict.push(s.verdict);
    }

    fn skipped(&mut self, _observer: RobotId, _subject: RobotId, reason: SkipReason) {
        *self.no_residual.entry(reason).or_default() += 1;
    }
}

/// The replay of one log.
pub struct Replay {
    setup: Arc<DetectorSetup>,
    options: ReplayOptions,
    robots: RobotTable,
    profile: Profile,
    start_ns: u64,
    end_s: f64,
    observers: Vec<Observer>,
    collector: Collector,
    tracks: Vec<RobotTracks>,
    /// Stamp of the last broadcast of each sender kept in its track.
    last_track_stamp: Vec<f64>,
    /// Odometry profile: the last two broadcast positions of each robot,
    /// newest first (a robot's teammates used its previous one when the
    /// current one shares their own stamp).
    latest: Vec<[Option<(f64, Vec2)>; 2]>,
    /// Each robot's odom origin (mission `[robots.<r>] odom_origin`), by id.
    odom_origin: Vec<Option<[f64; 3]>>,
    obstacles: Vec<Vec2>,
    packet: Packet,
    messages: MessageUse,
    status_compared: u64,
    disagreements: Vec<Disagreement>,
}

impl Replay {
    /// A replay of a log whose first message was logged at `start_ns`, with
    /// the robots known in advance (more are added as they appear).
    pub fn new(
        setup: Arc<DetectorSetup>,
        profile: Profile,
        robots: RobotTable,
        start_ns: u64,
        options: ReplayOptions,
    ) -> Self {
        let obstacles = setup
            .mission
            .map
            .obstacles
            .iter()
            .map(|o| Vec2::new(o[0], o[1]))
            .collect();
        let mut r = Replay {
            collector: Collector {
                record_series: options.series,
                bounds: Some((setup.bounds_plus, setup.bounds_minus)),
                window: options.window,
                settle: (3.0 * setup.mission.detector.ell) as u64,
                ..Collector::default()
            },
            setup,
            options,
            robots: RobotTable::default(),
            profile,
            start_ns,
            end_s: 0.0,
            observers: Vec::new(),
            tracks: Vec::new(),
            last_track_stamp: Vec::new(),
            latest: Vec::new(),
            odom_origin: Vec::new(),
            obstacles,
            packet: Packet::default(),
            messages: MessageUse::default(),
            status_compared: 0,
            disagreements: Vec::new(),
        };
        for name in robots.names() {
            r.robot(name);
        }
        r
    }

    fn robot(&mut self, name: &str) -> RobotId {
        let id = self.robots.id(name);
        while self.observers.len() <= id as usize {
            let mut o = Observer::new(self.observers.len() as RobotId, Arc::clone(&self.setup));
            o.record_samples = true;
            self.observers.push(o);
            self.tracks.push(RobotTracks::default());
            self.last_track_stamp.push(f64::NEG_INFINITY);
            self.latest.push([None, None]);
            let name = self.robots.name(self.odom_origin.len() as RobotId);
            let origin = self
                .setup
                .mission
                .robots
                .get(name)
                .and_then(|r| r.odom_origin);
            self.odom_origin.push(origin);
        }
        id
    }

    fn seconds(&self, t: Time) -> f64 {
        (t.as_nanos() - self.start_ns as i64) as f64 / 1e9
    }

    /// Feeds one record.
    pub fn push(&mut self, event: LogEvent<'_>) {
        match event {
            LogEvent::Received { robot, msg } => self.received(robot, msg),
            LogEvent::Odometry { robot, msg } => self.odometry(robot, msg),
            LogEvent::GroundTruth { robot, msg } => {
                let id = self.robot(robot);
                let t = self.seconds(msg.header.stamp);
                self.end_s = self.end_s.max(t);
                if self.options.trails {
                    let p = msg.pose.position;
                    self.tracks[id as usize]
                        .truth
                        .push(t, &State::new(p[0], p[1], 0.0, 0.0));
                }
                self.messages.used += 1;
            }
            LogEvent::Status { robot, msg } => self.status(robot, msg),
        }
    }

    /// A message the caller could not turn into a [`LogEvent`] (undecodable,
    /// or outside the schema): counted under `reason`.
    pub fn skip(&mut self, reason: &str) {
        self.messages.skip(reason);
    }

    fn received(&mut self, robot: &str, msg: &Broadcast) {
        if self.profile == Profile::Odometry {
            self.messages
                .skip("received topic ignored in the odometry profile");
            return;
        }
        if !msg.receiver.is_empty() && msg.receiver != robot {
            self.messages
                .skip("broadcast receiver differs from its topic's robot");
            return;
        }
        if msg.sender.is_empty() || msg.sender == robot {
            self.messages
                .skip("broadcast without a sender, or from its own receiver");
            return;
        }
        let receiver = self.robot(robot);
        let sender = self.robot(&msg.sender);
        let t = self.seconds(msg.header.stamp);
        self.end_s = self.end_s.max(t);
        let mut packet = std::mem::take(&mut self.packet);
        packet.sender = sender;
        packet.stamp = t;
        packet.state = State::new(
            msg.position[0],
            msg.position[1],
            msg.velocity[0],
            msg.velocity[1],
        );
        packet.obstacles.clear();
        packet
            .obstacles
            .extend(msg.obstacles.iter().map(|o| Vec2::new(o[0], o[1])));
        packet.neighbors.clear();
        for n in &msg.neighbors {
            let id = self.robot(n);
            packet.neighbors.push(id);
        }
        if self.options.trails && t > self.last_track_stamp[sender as usize] {
            self.last_track_stamp[sender as usize] = t;
            let tr = &mut self.tracks[sender as usize];
            tr.broadcast.push(t, &packet.state);
            tr.neighbors.push(packet.neighbors.clone());
        }
        self.observers[receiver as usize].receive(&packet, &mut self.collector);
        self.packet = packet;
        self.messages.used += 1;
    }

    /// World-frame state of an odometry message: the pose through the
    /// robot's odom origin (mission `[robots.<r>] odom_origin`), the REP 105
    /// body twist rotated by the yaw.
    fn world_state(&self, robot: RobotId, msg: &Odometry) -> State {
        let p = msg.pose.position;
        let yaw = msg.pose.yaw();
        let (mut x, mut y, mut heading) = (p[0], p[1], yaw);
        if let Some([ox, oy, oyaw]) = self.odom_origin[robot as usize] {
            let (s, c) = oyaw.sin_cos();
            x = ox + c * p[0] - s * p[1];
            y = oy + s * p[0] + c * p[1];
            heading += oyaw;
        }
        let [bx, by, _] = msg.twist_linear;
        let (s, c) = heading.sin_cos();
        State::new(x, y, c * bx - s * by, s * bx + c * by)
    }

    fn odometry(&mut self, robot: &str, msg: &Odometry) {
        let id = self.robot(robot);
        let t = self.seconds(msg.header.stamp);
        self.end_s = self.end_s.max(t);
        let state = self.world_state(id, msg);
        if !state.iter().all(|v| v.is_finite()) && self.profile == Profile::Received {
            self.messages.skip("odometry with NaN or infinite values");
            return;
        }
        if self.options.trails {
            self.tracks[id as usize].estimate.push(t, &state);
        }
        self.observers[id as usize].tick(t, &mut self.collector);
        match self.profile {
            Profile::Received => {
                let mut packet = std::mem::take(&mut self.packet);
                packet.sender = id;
                packet.stamp = t;
                packet.state = state;
                packet.obstacles.clear();
                packet.neighbors.clear();
                self.observers[id as usize].own(&packet);
                self.packet = packet;
            }
            Profile::Odometry => self.odometry_broadcast(id, t, state),
        }
        self.messages.used += 1;
    }

    /// The odometry profile: the broadcast `j` would have sent, heard by
    /// every robot within `delta_c`. `j`'s neighbour set is the Gabriel rule
    /// on the latest broadcast positions; as `j`'s own `R_j` is not in the
    /// log, each observer assumes `j` distrusts whom it distrusts itself
    /// (they heard the same broadcasts).
    fn odometry_broadcast(&mut self, j: RobotId, t: f64, state: State) {
        let model = &self.setup.mission.model;
        let me = Vec2::new(state[0], state[1]);
        let mut in_range: Vec<(RobotId, Vec2)> = Vec::new();
        let fresh = 1.5 * model.dt;
        for (h, latest) in self.latest.iter().enumerate() {
            if h == j as usize {
                continue;
            }
            let before = latest.iter().flatten().find(|(th, _)| *th < t);
            if let Some((th, ph)) = before {
                if t - th <= fresh && (ph - me).norm() <= model.delta_c {
                    in_range.push((h as RobotId, *ph));
                }
            }
        }
        let mut packet = std::mem::take(&mut self.packet);
        packet.sender = j;
        packet.stamp = t;
        packet.state = state;
        packet.obstacles.clear();
        packet.obstacles.extend(
            self.obstacles
                .iter()
                .copied()
                .filter(|o| (o - me).norm() <= model.delta_r),
        );
        packet.neighbors.clear();
        packet
            .neighbors
            .extend(gabriel_neighbors(me, &in_range, &in_range));
        if self.options.trails {
            let tr = &mut self.tracks[j as usize];
            tr.broadcast.push(t, &state);
            tr.neighbors.push(packet.neighbors.clone());
        }
        self.observers[j as usize].own(&packet);
        let mut candidates = Vec::with_capacity(in_range.len());
        for &(i, _) in &in_range {
            let observer = &self.observers[i as usize];
            candidates.clear();
            candidates.extend(
                in_range
                    .iter()
                    .copied()
                    .filter(|&(h, _)| h == i || observer.verdict(h) == Verdict::Trusted),
            );
            packet.neighbors.clear();
            packet
                .neighbors
                .extend(gabriel_neighbors(me, &candidates, &in_range));
            self.observers[i as usize].receive(&packet, &mut self.collector);
        }
        let latest = &mut self.latest[j as usize];
        latest[1] = latest[0];
        latest[0] = Some((t, me));
        self.packet = packet;
    }

    fn status(&mut self, robot: &str, msg: &Status) {
        let id = self.robot(robot);
        let t = self.seconds(msg.header.stamp);
        self.end_s = self.end_s.max(t);
        self.messages.used += 1;
        if self.profile != Profile::Received {
            return;
        }
        let mut on_board: Vec<RobotId> = Vec::with_capacity(msg.compromised.len());
        for n in &msg.compromised {
            let rid = self.robot(n);
            on_board.push(rid);
        }
        on_board.sort_unstable();
        let mut replay = self.observers[id as usize].compromised_set();
        replay.sort_unstable();
        self.status_compared += 1;
        if on_board != replay {
            self.disagreements.push(Disagreement {
                t_s: t,
                robot: id,
                on_board,
                replay,
            });
        }
    }

    /// The robots seen so far.
    pub fn robots(&self) -> &RobotTable {
        &self.robots
    }

    /// Log time of the log's first message, ns since the epoch.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Detector samples recorded ([`ReplayOptions::series`]) since the series
    /// were last taken.
    pub fn buffered_samples(&self) -> usize {
        self.collector.buffered
    }

    /// Takes the detector series recorded so far, each pair's in time order,
    /// so that a caller can draw a long log in pieces instead of holding all
    /// of it: the pieces of one pair, concatenated, are its whole series.
    /// What is not taken ends up in [`Analysis::series`].
    pub fn take_series(&mut self) -> Vec<PairSeries> {
        let c = &mut self.collector;
        c.buffered = 0;
        for (pair, p) in &c.series {
            c.piece_len.insert(*pair, p.t_s.len());
        }
        std::mem::take(&mut c.series).into_values().collect()
    }

    /// Stamp of the latest message so far, s (what [`Analysis::end_s`]
    /// will be if nothing later comes).
    pub fn latest_s(&self) -> f64 {
        self.end_s
    }

    /// The verdict transitions so far, in the order they happened (what
    /// [`Analysis::transitions`] begins with).
    pub fn transitions(&self) -> &[Transition] {
        &self.collector.transitions
    }

    /// Takes every robot's track points ([`ReplayOptions::trails`]) stamped
    /// before `before_s`, by robot id, so that a caller can draw the map of
    /// a long log in pieces: the pieces of one track, concatenated, are the
    /// whole track. What is not taken ends up in [`Analysis::tracks`].
    ///
    /// Each track is appended in log order: a sender's broadcasts in the
    /// received profile only with a stamp after its last one (so in stamp
    /// order); estimates, true poses and the odometry profile's broadcasts
    /// in the order of the log, which is their stamps' order unless the log
    /// has them out of order. So what is taken is each track's longest
    /// prefix stamped before `before_s`: a point out of order stays, with
    /// everything after it, for a later piece.
    pub fn take_tracks(&mut self, before_s: f64) -> Vec<RobotTracks> {
        fn split(track: &mut Track, n: usize) -> Track {
            Track {
                t_s: track.t_s.drain(..n).collect(),
                x: track.x.drain(..n).collect(),
                y: track.y.drain(..n).collect(),
                vx: track.vx.drain(..n).collect(),
                vy: track.vy.drain(..n).collect(),
            }
        }
        let before = |track: &Track| {
            track
                .t_s
                .iter()
                .position(|&t| !matches!(t.partial_cmp(&before_s), Some(std::cmp::Ordering::Less)))
                .unwrap_or(track.len())
        };
        self.tracks
            .iter_mut()
            .map(|tr| {
                let n = before(&tr.broadcast);
                RobotTracks {
                    neighbors: tr.neighbors.drain(..n).collect(),
                    broadcast: split(&mut tr.broadcast, n),
                    estimate: {
                        let n = before(&tr.estimate);
                        split(&mut tr.estimate, n)
                    },
                    truth: {
                        let n = before(&tr.truth);
                        split(&mut tr.truth, n)
                    },
                }
            })
            .collect()
    }

    /// Ends the replay.
    pub fn finish(self) -> Analysis {
        let mut final_verdicts = BTreeMap::new();
        for &(i, j) in self.collector.pairs.keys() {
            final_verdicts.insert((i, j), self.observers[i as usize].verdict(j));
        }
        for t in &self.collector.transitions {
            final_verdicts.insert(
                (t.observer, t.subject),
                self.observers[t.observer as usize].verdict(t.subject),
            );
        }
        let pairs = &self.collector.pairs;
        let monitored = pairs.iter().map(|(&k, c)| (k, c.monitored)).collect();
        let outside_bounds = match self.collector.bounds {
            Some(_) => pairs.iter().map(|(&k, c)| (k, c.outside)).collect(),
            None => BTreeMap::new(),
        };
        let object_estimates = self
            .collector
            .transitions
            .iter()
            .filter_map(|t| match t.evidence {
                Evidence::Signature {
                    object: Some([x, y]),
                    ..
                } => Some(ObjectEstimate {
                    t_s: t.stamp,
                    observer: t.observer,
                    source: t.subject,
                    x,
                    y,
                }),
                _ => None,
            })
            .collect();
        Analysis {
            robots: self.robots,
            profile: self.profile,
            start_ns: self.start_ns,
            end_s: self.end_s,
            transitions: self.collector.transitions,
            object_estimates,
            series: self.collector.series.into_values().collect(),
            tracks: self.tracks,
            final_verdicts,
            monitored,
            outside_bounds,
            window_stats: self.collector.window.map(|_| self.collector.stats.clone()),
            status_compared: self.status_compared,
            disagreements: self.disagreements,
            messages: self.messages,
            no_residual: self.collector.no_residual,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_names_sort_naturally() {
        let t = RobotTable::new(&["robot10", "robot2", "robot1", "tb3_4", "robot2"]);
        assert_eq!(t.names(), ["robot1", "robot2", "robot10", "tb3_4"]);
    }

    #[test]
    fn names_short_and_long_keep_their_ids_as_the_table_grows() {
        let long = "a_robot_name_longer_than_fifteen_bytes";
        let mut names: Vec<String> = (0..500).map(|i| format!("robot{i}")).collect();
        names.extend(
            [
                "",
                "x",
                "abc",
                "abcd",
                "abcdefg",
                "abcdefgh",
                "fifteen_bytes__",
                "sixteen_bytes___",
            ]
            .map(String::from),
        );
        names.extend(["seventeen_bytes__", long].map(String::from));
        names.push(format!("{long}_2"));
        let mut t = RobotTable::default();
        for (i, n) in names.iter().enumerate() {
            assert_eq!(t.id(n), i as RobotId, "{n:?} is new");
        }
        for (i, n) in names.iter().enumerate() {
            assert_eq!(t.id(n), i as RobotId, "{n:?} again");
            assert_eq!(t.get(n), Some(i as RobotId));
            assert_eq!(t.name(i as RobotId), n);
        }
        assert_eq!(t.len(), names.len());
        // A name that differs only in its length (a trailing NUL), or in
        // one byte, is another name.
        for absent in [
            "robot",
            "robot5000",
            "robot1\0",
            "ab",
            "abce",
            "abcdefh",
            "fifteen_bytes_",
            "sixteen_bytes__",
            "sixteen_bytes___x",
        ] {
            assert_eq!(t.get(absent), None, "{absent:?}");
        }
    }
}
