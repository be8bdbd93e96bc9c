//! The replay engine: every robot's received broadcasts, in log order,
//! through its own [`Observer`] (section III), rebuilt offline.
//!
//! It consumes the decoded records of a log as a stream ([`LogEvent`]) and
//! keeps only what the outputs need: the detectors' state, and (on request)
//! the series a viewer draws. Two input profiles:
//!
//! - **received**: `/<r>/received` topics exist. Observer `r` runs on exactly
//!   the broadcasts `r` received, its own broadcasts taken from `/<r>/odom`.
//! - **odometry**: only `nav_msgs/Odometry` per robot. Every robot within
//!   `delta_c` hears every odometry message as a broadcast; the sender's
//!   neighbour set comes from the Gabriel rule on the latest broadcast
//!   positions, its obstacles from the mission's map.
//!
//! Stamps are seconds from the log's first message.
//!
//! The engine is here; [`LogEvent`] and [`Profile`] are in `event`, the
//! name table in `robots`, what the replay hands out in `output`, and what
//! the observers emit is gathered by `collector`.

mod collector;
mod event;
mod forensic;
mod guard;
mod output;
mod robots;

use std::sync::Arc;

pub use event::{LogEvent, OwnedEvent, Profile};
pub use output::{
    Analysis, Disagreement, ForensicAnalysis, MessageUse, ObjectEstimate, PairSeries, Placement,
    RobotTracks, Track, WindowStats,
};
pub(crate) use robots::natural_cmp;
pub use robots::{ResolvedBroadcast, RobotTable};

use crate::clock::ClockMap;
use crate::fit::{OpeningStats, OPENING};
use crate::frames::{FrameTree, Planar, Unplaced};
use crate::lane::Lane;
use crate::model::timing::{History, Timing};
use crate::model::{State, Vec2};
use crate::neighbor_fit::NeighborFit;
use crate::observer::{Evidence, Observer, Packet, RobotId, Transition};
use crate::schema::{Broadcast, Odometry, Status, Time};
use crate::setup::DetectorSetup;
use crate::unused::Unused;
use crate::witness::Witness;
use collector::Collector;
use forensic::Bank;
use guard::ClockGuard;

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
    /// Run the detectors without deciding anything (no pair leaves
    /// trusted): a probe of the log's timing rule ([`crate::TimingProbe`]).
    pub probe: bool,
    /// Each robot's clock on the log's time base ([`ClockMap`]); by
    /// default every stamp is on the log's clock.
    pub clocks: ClockMap,
    /// The log has `/tf` or `/tf_static` topics: odometry that comes before
    /// the first transform is not placed (counted), rather than taken as
    /// logged (`frames`).
    pub transforms: bool,
    /// In the received profile, also the forensic view
    /// ([`ForensicAnalysis`]): a second bank of observers that predicts each
    /// robot's control from its own received copies, and the copies of
    /// every broadcast compared across receivers. Not in a probe.
    pub forensic: bool,
    /// Run the forensic view on this lane, beside the replay (the same
    /// result: it is fed the same broadcasts in the same order).
    pub lane: Option<Lane>,
    /// In a probe of the received profile, the timing rules the observers
    /// also form every residual under, beside the setup's
    /// ([`Observer::also_under`]): each rule's openings are then those of
    /// a probe under it alone ([`Replay::openings_under`]), for the cost of
    /// its residuals instead of a replay. Ignored elsewhere.
    pub also_under: Vec<Timing>,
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
    /// Odometry profile: each robot's latest broadcast positions, by stamp.
    histories: Vec<History>,
    /// Odometry profile: each robot's inferred neighbour sets.
    fits: Vec<NeighborFit>,
    /// Robots whose `/<r>/odom` has been seen.
    has_odometry: Vec<bool>,
    /// What each robot's stamps need to be on the log's time base, ns.
    clock_offset: Vec<i64>,
    /// Stamps that left their robot's clock, set aside ([`Replay::push_at`]).
    guard: ClockGuard,
    /// Each robot's odom origin (mission `[robots.<r>] odom_origin`), by id.
    odom_origin: Vec<Option<[f64; 3]>>,
    /// The log's transform tree, as read so far.
    frames: FrameTree,
    /// How each robot's odometry was placed, by id.
    placements: Vec<Option<Placement>>,
    /// The stamp of each robot's latest odometry that could not be placed,
    /// s (`-inf`: none).
    unplaced_at: Vec<f64>,
    obstacles: Vec<Vec2>,
    packet: Packet,
    messages: MessageUse,
    status_compared: u64,
    disagreements: Vec<Disagreement>,
    /// The broadcasts compared with the true poses (motion capture).
    witness: Witness,
    /// What happened, beside what the robots saw (received profile).
    forensic: Option<Bank>,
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
        let frames = FrameTree::new(&setup.mission.map.world_frame, options.transforms);
        let forensic = (options.forensic && !options.probe && profile == Profile::Received)
            .then(|| Bank::new(Arc::clone(&setup), start_ns as i64, options.lane.as_ref()));
        let mut options = options;
        if !options.probe || profile != Profile::Received {
            options.also_under.clear();
        }
        let mut r = Replay {
            collector: Collector {
                record_series: options.series,
                bounds: Some((setup.bounds_plus, setup.bounds_minus)),
                window: options.window,
                settle: (3.0 * setup.mission.detector.ell) as u64,
                opening_cap: if options.probe { 4 * OPENING } else { OPENING },
                beside: options
                    .also_under
                    .iter()
                    .map(|_| Default::default())
                    .collect(),
                ..Collector::default()
            },
            forensic,
            setup,
            options,
            robots: RobotTable::default(),
            profile,
            start_ns,
            end_s: 0.0,
            observers: Vec::new(),
            tracks: Vec::new(),
            last_track_stamp: Vec::new(),
            histories: Vec::new(),
            fits: Vec::new(),
            has_odometry: Vec::new(),
            clock_offset: Vec::new(),
            guard: ClockGuard::default(),
            odom_origin: Vec::new(),
            frames,
            placements: Vec::new(),
            unplaced_at: Vec::new(),
            obstacles,
            packet: Packet::default(),
            messages: MessageUse::default(),
            status_compared: 0,
            disagreements: Vec::new(),
            witness: Witness::default(),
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
            o.decide = !self.options.probe;
            o.also_under(&self.options.also_under);
            self.observers.push(o);
            self.tracks.push(RobotTracks::default());
            self.last_track_stamp.push(f64::NEG_INFINITY);
            self.histories.push(History::default());
            self.fits.push(NeighborFit::default());
            self.has_odometry.push(false);
            let owner = self.robots.name(self.clock_offset.len() as RobotId);
            let offset = self.options.clocks.offset_ns(owner);
            self.clock_offset.push(offset);
            let name = self.robots.name(self.odom_origin.len() as RobotId);
            let origin = self
                .setup
                .mission
                .robots
                .get(name)
                .and_then(|r| r.odom_origin);
            self.odom_origin.push(origin);
            self.placements.push(None);
            self.unplaced_at.push(f64::NEG_INFINITY);
        }
        id
    }

    /// A stamp on `owner`'s clock, in seconds from the log's first message.
    fn seconds(&self, owner: RobotId, t: Time) -> f64 {
        let offset = self.clock_offset.get(owner as usize).copied().unwrap_or(0);
        (t.as_nanos().saturating_add(offset) - self.start_ns as i64) as f64 / 1e9
    }

    /// Feeds one record logged at `log_time_ns`: as [`Replay::push`], but a
    /// record whose header stamp left its robot's clock (more than 10 s from
    /// what the log times allow since the robot's previous stamp) is set
    /// aside and counted instead, so that one wild stamp cannot stretch the
    /// log's time axis. A true pose is held to its robot's clock too: its
    /// stamp is put on the log's time base with that robot's offset (a
    /// simulator stamps both on one clock), and one at the largest `int32`
    /// second would stretch the axis as much.
    pub fn push_at(&mut self, event: LogEvent<'_>, log_time_ns: u64) {
        let clock = match event {
            LogEvent::GroundTruth { robot, msg } => Some((robot, msg.header.stamp)),
            _ => event.clock(),
        };
        if let Some((owner, stamp)) = clock.filter(|(o, _)| !o.is_empty()) {
            let id = self.robot(owner);
            if !self.on_clock(id, stamp, log_time_ns) {
                return;
            }
        }
        self.push(event);
    }

    /// Whether `owner`'s stamp, logged at `log_time_ns`, is on its clock
    /// ([`ClockGuard`]); a stamp that left it is counted.
    fn on_clock(&mut self, owner: RobotId, stamp: Time, log_time_ns: u64) -> bool {
        let offset = self.clock_offset[owner as usize];
        let mapped = stamp.as_nanos().saturating_add(offset);
        self.guard
            .accept(owner, mapped, stamp.as_nanos(), log_time_ns)
    }

    /// [`Replay::push_at`] of a received broadcast (a
    /// [`LogEvent::Received`]) whose names were resolved where it was read,
    /// in the table this replay was made with: the same, without looking a
    /// name up.
    pub fn push_received_at(
        &mut self,
        names: &ResolvedBroadcast,
        msg: &Broadcast,
        log_time_ns: u64,
    ) {
        let sender = names.sender;
        if !self.on_clock(sender, msg.header.stamp, log_time_ns) || !self.takes_received() {
            return;
        }
        let mut packet = std::mem::take(&mut self.packet);
        packet.neighbors.clear();
        packet.neighbors.extend_from_slice(&names.neighbors);
        self.deliver(names.receiver, sender, packet, msg);
    }

    /// Asks for the state a received broadcast's replay will read, some
    /// records before it comes (a cache hint, `analyze/src/prefetch.rs`):
    /// `near` for one a few records ahead, whose first lines were asked for
    /// before, else one further ahead. A hint only: nothing changes. Asked
    /// for on large teams only, whose state the caches do not hold.
    pub fn prefetch(&self, names: &ResolvedBroadcast, near: bool) {
        if !crate::prefetch::pays(self.observers.len()) {
            return;
        }
        if let Some(o) = self.observers.get(names.receiver as usize) {
            o.prefetch(names.sender, &names.neighbors, None, near);
        }
        self.collector
            .pairs
            .prefetch((names.receiver, names.sender), near);
    }

    /// Feeds one record, its stamp taken as it is.
    pub fn push(&mut self, event: LogEvent<'_>) {
        match event {
            LogEvent::Received { robot, msg } => self.received(robot, msg),
            LogEvent::Odometry { robot, msg } => self.odometry(robot, msg),
            LogEvent::GroundTruth { robot, msg } => {
                let id = self.robot(robot);
                let t = self.seconds(id, msg.header.stamp);
                let p = msg.pose.position;
                let p = match self
                    .frames
                    .place(robot, &msg.header.frame_id, msg.header.stamp)
                {
                    Ok(None) => [p[0], p[1]],
                    Ok(Some(to_world)) => to_world.apply([p[0], p[1]]),
                    Err(unplaced) => {
                        self.messages.skip(unreachable(robot, unplaced));
                        return;
                    }
                };
                self.end_s = self.end_s.max(t);
                self.witness.truth(id, t, p);
                if self.options.trails {
                    self.tracks[id as usize]
                        .truth
                        .push(t, &State::new(p[0], p[1], 0.0, 0.0));
                }
                self.messages.used += 1;
            }
            LogEvent::Status { robot, msg } => self.status(robot, msg),
            LogEvent::Transforms {
                namespace,
                is_static,
                msg,
            } => {
                // Its good transforms count; a message with a bad one is
                // counted under that reason, not as used.
                if self.frames.add(namespace, is_static, msg) > 0 {
                    self.messages.skip(Unused::BadTransform);
                } else {
                    self.messages.used += 1;
                }
            }
        }
    }

    /// A message the caller could not turn into a [`LogEvent`] (a schema
    /// topic carrying another type): counted under `reason`.
    pub fn skip(&mut self, reason: Unused) {
        self.messages.skip(reason);
    }

    /// Whether this profile replays received copies; if not, the copy is
    /// counted.
    fn takes_received(&mut self) -> bool {
        if self.profile == Profile::Odometry {
            self.messages.skip(Unused::ReceivedInOdometryProfile);
            return false;
        }
        true
    }

    fn received(&mut self, robot: &str, msg: &Broadcast) {
        if !self.takes_received() {
            return;
        }
        if let Some(why) = set_aside(robot, msg) {
            self.messages.skip(why);
            return;
        }
        let receiver = self.robot(robot);
        let sender = self.robot(&msg.sender);
        let mut packet = std::mem::take(&mut self.packet);
        packet.neighbors.clear();
        for n in &msg.neighbors {
            let id = self.robot(n);
            packet.neighbors.push(id);
        }
        self.deliver(receiver, sender, packet, msg);
    }

    /// `receiver`'s copy of `sender`'s broadcast `msg`, whose neighbours
    /// `packet` holds, through the banks.
    fn deliver(&mut self, receiver: RobotId, sender: RobotId, mut packet: Packet, msg: &Broadcast) {
        let t = self.seconds(sender, msg.header.stamp);
        self.end_s = self.end_s.max(t);
        packet.sender = sender;
        packet.stamp = t;
        packet.control_unknown = false;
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
        self.witness
            .broadcast(sender, t, [msg.position[0], msg.position[1]]);
        if self.options.trails && t > self.last_track_stamp[sender as usize] {
            self.last_track_stamp[sender as usize] = t;
            let tr = &mut self.tracks[sender as usize];
            tr.broadcast.push(t, &packet.state);
            tr.neighbors.push(packet.neighbors.clone());
        }
        self.observers[receiver as usize].receive(&packet, &mut self.collector);
        // A robot whose own odometry is not in the log is known to itself by
        // what its teammates received from it: the broadcast their controls
        // used (the first copy of each stamp).
        if !self.has_odometry[sender as usize] {
            self.observers[sender as usize].own(&packet);
        }
        if let Some(f) = self.forensic.as_mut() {
            let offset = self.clock_offset[sender as usize];
            f.received(receiver, &packet, msg.header.stamp.as_nanos(), offset);
            if !self.has_odometry[sender as usize] {
                f.own(&packet, None);
            }
        }
        self.packet = packet;
        self.messages.used += 1;
    }

    /// World-frame state of an odometry message: the pose through the
    /// robot's odom origin (mission `[robots.<r>] odom_origin`) or else up
    /// the log's transform tree from its `header.frame_id` at its stamp
    /// (`frames`), the REP 105 body twist rotated by the world heading.
    /// None when the tree does not tie its frame to the world frame.
    fn world_state(
        &mut self,
        robot: RobotId,
        name: &str,
        msg: &Odometry,
    ) -> Result<State, Unplaced> {
        let p = msg.pose.position;
        let (by, to_world) = match self.odom_origin[robot as usize] {
            Some([x, y, yaw]) => ("odom_origin", Planar { x, y, yaw }),
            None => {
                match self
                    .frames
                    .place_odometry(name, &msg.header.frame_id, msg.header.stamp)?
                {
                    None => ("as_logged", Planar::default()),
                    Some(to_world) => ("tf", to_world),
                }
            }
        };
        let placement = self.placements[robot as usize].get_or_insert_with(|| Placement {
            by,
            chain: Vec::new(),
            messages: 0,
        });
        if placement.by != by || (by == "tf" && placement.chain.is_empty()) {
            // The chain is the report's: found when the placement starts.
            placement.by = by;
            placement.chain = if by == "tf" {
                self.frames.chain(name, &msg.header.frame_id)
            } else {
                Vec::new()
            };
        }
        placement.messages += 1;
        let [x, y] = to_world.apply([p[0], p[1]]);
        let heading = msg.pose.yaw() + to_world.yaw;
        let [bx, by, _] = msg.twist_linear;
        let (s, c) = heading.sin_cos();
        Ok(State::new(x, y, c * bx - s * by, s * bx + c * by))
    }

    fn odometry(&mut self, robot: &str, msg: &Odometry) {
        let id = self.robot(robot);
        let state = match self.world_state(id, robot, msg) {
            Ok(state) => state,
            Err(unplaced) => {
                self.messages.skip(unreachable(robot, unplaced));
                self.unplaced_at[id as usize] = self.seconds(id, msg.header.stamp);
                return;
            }
        };
        self.has_odometry[id as usize] = true;
        let t = self.seconds(id, msg.header.stamp);
        self.end_s = self.end_s.max(t);
        if !state.iter().all(|v| v.is_finite()) && self.profile == Profile::Received {
            self.messages.skip(Unused::NonFiniteOdometry);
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
                if let Some(f) = self.forensic.as_mut() {
                    f.tick(id, t);
                    f.own(&packet, Some(msg.header.stamp.as_nanos()));
                }
                self.packet = packet;
            }
            Profile::Odometry => self.odometry_broadcast(id, t, state),
        }
        self.messages.used += 1;
    }

    /// The odometry profile: the broadcast `j` would have sent, heard by
    /// every robot within `delta_c`. Its teammates' positions are those its
    /// control used by the timing rule; its neighbour set is inferred from its
    /// motion ([`NeighborFit`]): the Gabriel rule over every teammate in
    /// range, with or without each one some observer placed outside trusted,
    /// whichever fits.
    fn odometry_broadcast(&mut self, j: RobotId, t: f64, state: State) {
        let model = &self.setup.mission.model;
        let dt = self.setup.dynamics.dt;
        let me = Vec2::new(state[0], state[1]);
        self.witness.broadcast(j, t, [state[0], state[1]]);
        let sigma_v = self.setup.kalman.residual_std()[2];
        self.fits[j as usize].observe(t, &state, sigma_v, 1.5 * dt);
        let window = self.setup.timing.window(t, dt);
        let mut in_range: Vec<(RobotId, Vec2)> = Vec::new();
        for (h, history) in self.histories.iter().enumerate() {
            if h == j as usize {
                continue;
            }
            if let Some((_, ph)) = history.select(window) {
                if (ph - me).norm() <= model.delta_c {
                    in_range.push((h as RobotId, ph));
                }
            }
        }
        let outside: Vec<RobotId> = in_range
            .iter()
            .map(|(h, _)| *h)
            .filter(|&h| {
                self.collector
                    .not_trusted
                    .get(h as usize)
                    .is_some_and(|n| *n > 0)
            })
            .collect();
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
        let neighbors =
            self.fits[j as usize].propose(t, &state, &in_range, &outside, model, &packet.obstacles);
        packet.neighbors.clear();
        packet.neighbors.extend(neighbors);
        // A teammate the log holds but could not place may have been in
        // range: which springs the control felt is unknown.
        packet.control_unknown = self
            .unplaced_at
            .iter()
            .enumerate()
            .any(|(h, &u)| h != j as usize && (t - u).abs() <= 1.5 * dt);
        if self.options.trails {
            let tr = &mut self.tracks[j as usize];
            tr.broadcast.push(t, &state);
            tr.neighbors.push(packet.neighbors.clone());
        }
        self.observers[j as usize].own(&packet);
        for &(i, _) in &in_range {
            self.observers[i as usize].receive(&packet, &mut self.collector);
        }
        self.histories[j as usize].push(t, me);
        self.packet = packet;
    }

    fn status(&mut self, robot: &str, msg: &Status) {
        let id = self.robot(robot);
        let t = self.seconds(id, msg.header.stamp);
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

    /// The pairs whose samples those are.
    pub fn buffered_pairs(&self) -> usize {
        self.collector.series.len()
    }

    /// Takes the detector series recorded so far, each pair's in time order,
    /// so that a caller can draw a long log in pieces instead of holding all
    /// of it: the pieces of one pair, concatenated, are its whole series.
    /// What is not taken ends up in [`Analysis::series`].
    pub fn take_series(&mut self) -> Vec<PairSeries> {
        let c = &mut self.collector;
        c.buffered = 0;
        for (pair, p) in c.series.iter() {
            *c.piece_len.entry(pair) = p.t_s.len();
        }
        std::mem::take(&mut c.series).into_values()
    }

    /// Residuals formed so far, over every pair.
    pub fn residuals(&self) -> u64 {
        self.collector.residuals
    }

    /// The residual statistics of every pair's opening so far.
    pub fn openings(&self) -> impl Iterator<Item = &OpeningStats> + '_ {
        self.collector.pairs.values().map(|c| &c.opening)
    }

    /// [`Replay::openings`] under `rule`: the setup's, or one of
    /// [`ReplayOptions::also_under`] (none for another).
    pub fn openings_under(
        &self,
        rule: Timing,
    ) -> Option<Box<dyn Iterator<Item = &OpeningStats> + '_>> {
        if rule == self.setup.timing {
            return Some(Box::new(self.openings()));
        }
        let k = self.options.also_under.iter().position(|&r| r == rule)?;
        Some(Box::new(self.collector.beside[k].values()))
    }

    /// [`Replay::lookups`] under `rule`: the setup's, or one of
    /// [`ReplayOptions::also_under`] (none for another).
    pub fn lookups_under(&self, rule: Timing) -> Option<(u64, u64)> {
        if rule == self.setup.timing {
            return Some(self.lookups());
        }
        let k = self.options.also_under.iter().position(|&r| r == rule)?;
        Some(self.total_lookups(|o| o.lookups_beside(k).unwrap_or_default()))
    }

    /// Neighbour look-ups so far, and those at coinciding stamps.
    pub fn lookups(&self) -> (u64, u64) {
        self.total_lookups(Observer::lookups)
    }

    /// The look-ups `of` each observer gives, summed over them.
    fn total_lookups(&self, of: impl Fn(&Observer) -> (u64, u64)) -> (u64, u64) {
        self.observers.iter().fold((0, 0), |(a, b), o| {
            let (x, y) = of(o);
            (a + x, b + y)
        })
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
    pub fn finish(mut self) -> Analysis {
        let witnessed = std::mem::take(&mut self.witness);
        let witnessed = witnessed
            .has_truth()
            .then(|| witnessed.finish(|id| self.robots.name(id).to_string()));
        let final_verdicts = self.collector.final_verdicts(&self.observers);
        let pairs = &self.collector.pairs;
        let monitored = self.collector.monitored();
        let openings = pairs.iter().map(|(k, c)| (k, c.opening.clone())).collect();
        let lookups = self.lookups();
        let outside_bounds = self.collector.outside_bounds();
        let forensic = self.forensic.take().map(|f| {
            let parts = f.finish();
            let c = &parts.collector;
            ForensicAnalysis {
                final_verdicts: c.final_verdicts(&parts.observers),
                monitored: c.monitored(),
                outside_bounds: c.outside_bounds(),
                no_residual: c.no_residual.clone(),
                transitions: parts.collector.transitions,
                links: parts.links,
                inputs_from_observer: parts.from_observer,
            }
        });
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
        let mut messages = self.messages;
        for (reason, n) in self.guard.unused(&self.robots) {
            messages.count(reason, n);
        }
        Analysis {
            robots: self.robots,
            profile: self.profile,
            start_ns: self.start_ns,
            end_s: self.end_s,
            transitions: self.collector.transitions,
            object_estimates,
            series: self.collector.series.into_values(),
            tracks: self.tracks,
            final_verdicts,
            monitored,
            outside_bounds,
            window_stats: self.collector.window.map(|_| self.collector.stats.clone()),
            status_compared: self.status_compared,
            disagreements: self.disagreements,
            messages,
            no_residual: self.collector.no_residual,
            neighbor_spans: self.fits.iter().map(|f| f.spans().to_vec()).collect(),
            openings,
            lookups,
            clocks: self.options.clocks,
            world_frame: self
                .placements
                .iter()
                .flatten()
                .any(|p| p.by == "tf")
                .then(|| self.frames.world_frame())
                .flatten(),
            placements: self.placements,
            witnessed,
            forensic,
        }
    }
}

/// A message whose frame the tree does not place, counted under its reason.
fn unreachable(robot: &str, unplaced: Unplaced) -> Unused {
    Unused::FrameUnreachable {
        robot: robot.into(),
        frame: unplaced.frame,
        missing: unplaced.missing,
    }
}

/// Why `robot`'s copy of `msg` is set aside, if it is: it names another
/// receiver, or no sender other than `robot`.
pub(super) fn set_aside(robot: &str, msg: &Broadcast) -> Option<Unused> {
    aside(
        robot.as_bytes(),
        msg.sender.as_bytes(),
        msg.receiver.as_bytes(),
    )
}

/// [`set_aside`] of the names' bytes, as a payload holds them.
fn aside(robot: &[u8], sender: &[u8], receiver: &[u8]) -> Option<Unused> {
    if !receiver.is_empty() && receiver != robot {
        return Some(Unused::ReceiverMismatch);
    }
    if sender.is_empty() || sender == robot {
        return Some(Unused::NoSender);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{Header, PoseStamped};
    use std::collections::BTreeMap;

    fn broadcast(sender: &str, receiver: &str, ns: i64) -> Broadcast {
        Broadcast {
            header: Header {
                stamp: Time::from_nanos(ns),
                frame_id: "world".into(),
            },
            sender: sender.into(),
            receiver: receiver.into(),
            position: [1.0, 2.0, 0.0],
            ..Broadcast::default()
        }
    }

    fn replay(profile: Profile) -> Replay {
        let setup = Arc::new(DetectorSetup::new(&crate::mission::Mission::default()));
        Replay::new(
            setup,
            profile,
            RobotTable::new(&["r1", "r2"]),
            0,
            ReplayOptions::default(),
        )
    }

    #[test]
    fn the_forensic_view_says_whose_received_copies_the_log_lacks() {
        // r1 and r2 receive each other and r3; r3's /received is not in
        // the log: its control is predicted from the observers' copies, and
        // the forensic view says so. Threaded or not, the same.
        for threaded in [false, true] {
            let setup = Arc::new(DetectorSetup::new(&crate::mission::Mission::default()));
            let options = ReplayOptions {
                forensic: true,
                lane: threaded.then(|| Lane::spawn("test-forensic").expect("a thread")),
                ..ReplayOptions::default()
            };
            let robots = RobotTable::new(&["r1", "r2", "r3"]);
            let mut r = Replay::new(setup, Profile::Received, robots, 0, options);
            for k in 1..=20i64 {
                let ns = k * 100_000_000;
                for (receiver, sender) in [("r1", "r2"), ("r1", "r3"), ("r2", "r1"), ("r2", "r3")] {
                    let msg = broadcast(sender, receiver, ns);
                    r.push(LogEvent::Received {
                        robot: receiver,
                        msg: &msg,
                    });
                }
            }
            let a = r.finish();
            let f = a
                .forensic
                .expect("the received profile has a forensic view");
            let names: Vec<&str> = f
                .inputs_from_observer
                .iter()
                .map(|&id| a.robots.name(id))
                .collect();
            assert_eq!(names, ["r3"], "threaded: {threaded}");
            // Two copies of each of r3's broadcasts, and they agree.
            assert_eq!(f.links.compared, 20, "threaded: {threaded}");
            assert!(f.links.links.is_empty());
        }
    }

    #[test]
    fn broadcasts_the_replay_cannot_attribute_are_counted_by_why() {
        let mut r = replay(Profile::Received);
        // On r2's topic: r1's broadcast to r2 (used), one addressed to r1, one
        // without a sender, one from r2 itself.
        for msg in [
            broadcast("r1", "r2", 100_000_000),
            broadcast("r1", "r1", 200_000_000),
            broadcast("", "r2", 300_000_000),
            broadcast("r2", "r2", 400_000_000),
        ] {
            r.push(LogEvent::Received {
                robot: "r2",
                msg: &msg,
            });
        }
        let a = r.finish();
        assert_eq!(a.messages.used, 1);
        assert_eq!(
            a.messages.skipped,
            BTreeMap::from([(Unused::ReceiverMismatch, 1), (Unused::NoSender, 2)])
        );
        assert!(!a.messages.is_complete());
    }

    #[test]
    fn the_odometry_profile_leaves_received_broadcasts_out() {
        let mut r = replay(Profile::Odometry);
        r.push(LogEvent::Received {
            robot: "r2",
            msg: &broadcast("r1", "r2", 100_000_000),
        });
        let a = r.finish();
        assert_eq!(
            a.messages.skipped,
            BTreeMap::from([(Unused::ReceivedInOdometryProfile, 1)])
        );
        assert_eq!(a.end_s, 0.0, "a skipped broadcast moves no clock");
    }

    #[test]
    fn a_true_pose_stamped_off_its_robots_clock_is_set_aside_and_moves_no_clock() {
        let mut r = replay(Profile::Received);
        let pose = |ns: i64| PoseStamped {
            header: Header {
                stamp: Time::from_nanos(ns),
                frame_id: "world".into(),
            },
            ..PoseStamped::default()
        };
        r.push_at(
            LogEvent::GroundTruth {
                robot: "r1",
                msg: &pose(1_000_000_000),
            },
            1_000_000_000,
        );
        // At the largest int32 second, a second of log time later.
        r.push_at(
            LogEvent::GroundTruth {
                robot: "r1",
                msg: &pose(i64::from(i32::MAX) * 1_000_000_000),
            },
            2_000_000_000,
        );
        let a = r.finish();
        assert_eq!(a.messages.used, 1);
        assert_eq!(a.end_s, 1.0, "the wild stamp does not stretch the axis");
        assert!(
            a.messages
                .skipped
                .keys()
                .any(|u| matches!(u, Unused::StampOffClock { robot, .. } if &**robot == "r1")),
            "{:?}",
            a.messages.skipped
        );
    }
}
