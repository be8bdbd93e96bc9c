//! Opening a recording and turning its records into replay events: shared
//! by the streaming analysis ([`analyze`](crate::analyze)) and the sweep
//! (decoded once with [`load`], replayed many times); and what a replay
//! must know of a log before it starts ([`Opening`]): each robot's clock,
//! the timing rule when the mission says `auto`, and the noise levels.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::{
    Analysis, ClockMap, ClockProbe, DetectorSetup, LogEvent, LostCount, MessageUse, NoiseFit,
    OwnedEvent, Profile, Replay, ReplayOptions, RobotTable, Timing, TimingFit, TimingProbe, Unused,
};
use meshwatch_analyze::{GiveBack, GroundTruth, Lane};
use meshwatch_analyze::{Mission, TopicMapping, TopicRole};
use meshwatch_ingest::{KnownType, LogReader, LogSource, Message, OpenOptions, ReadError};

/// What a recording says about itself before its messages are read.
pub struct LogInfo {
    /// The recordings' names, joined by ` + ` when several were merged.
    pub path: String,
    /// The mission the log embeds (metadata `meshwatch/mission`).
    pub embedded_mission: Option<String>,
    /// The ground truth the log embeds, when it does.
    pub truth: Option<GroundTruth>,
    /// Robots named by the schema topics, each once, in the order their
    /// first topic appears.
    pub robots: Vec<String>,
    /// The log has `/<r>/received` topics.
    pub has_received: bool,
    /// The log has `/tf` or `/tf_static` topics (global or namespaced).
    pub has_transforms: bool,
    /// Messages the recording declares, when it says.
    pub declared: Option<u64>,
}

impl LogInfo {
    /// The profile to replay: as asked, or received when the log allows.
    pub fn profile(&self, asked: Option<&str>) -> Result<Profile> {
        Ok(match asked {
            Some("received") => Profile::Received,
            Some("odometry") => Profile::Odometry,
            Some(other) => anyhow::bail!("--profile {other}: expected received or odometry"),
            None if self.has_received => Profile::Received,
            None => Profile::Odometry,
        })
    }
}

/// How a recording's messages are decoded: a user's `.msg` directories
/// (`--msg-path`) and the mission's `[[topics]]` mappings of a team's own
/// types.
#[derive(Clone, Debug, Default)]
pub struct Decoding {
    /// Directories of `.msg` files for types a recording carries no
    /// definition of.
    pub msg_paths: Vec<PathBuf>,
    /// The mission's `[[topics]]`.
    pub mappings: Vec<TopicMapping>,
}

impl Decoding {
    /// The reader's options, hashing the inputs or not.
    pub fn open_options(&self, hash_inputs: bool) -> OpenOptions {
        OpenOptions {
            msg_paths: self.msg_paths.clone(),
            mappings: self.mappings.clone(),
            hash_inputs,
            ..OpenOptions::default()
        }
    }
}

/// Opens recordings (merged by log time when several) and reads what they
/// say about themselves. The reader's errors name the file they concern.
/// Every input is hashed as it is read (the report's provenance).
pub fn open_log(sources: &[LogSource], decoding: &Decoding) -> Result<(LogReader, LogInfo)> {
    open_hashed(sources, decoding, true)
}

/// [`open_log`], hashing the inputs or not: the short passes of the opening
/// need no hash, the main pass makes it.
fn open_hashed(
    sources: &[LogSource],
    decoding: &Decoding,
    hash_inputs: bool,
) -> Result<(LogReader, LogInfo)> {
    let options = decoding.open_options(hash_inputs);
    let names: Vec<String> = sources.iter().map(LogSource::to_string).collect();
    let reader = meshwatch_ingest::open_many(sources, &options)?;
    let path = names.join(" + ");
    let meta = reader.metadata().get("meshwatch");
    let embedded_mission = meta.and_then(|m| m.get("mission")).cloned();
    // The complete ground truth is written last; a log cut before it still
    // has the part known before the run. Both are checked when present.
    let mut truth = None;
    for record in ["meshwatch", "meshwatch_run"] {
        if let Some(text) = reader
            .metadata()
            .get(record)
            .and_then(|m| m.get("ground_truth"))
        {
            let parsed = GroundTruth::from_json(text).with_context(|| {
                format!("{path}: metadata {record}/ground_truth is not valid ground truth")
            })?;
            truth = Some(parsed);
        }
    }
    // A recording cut before its summary declares no topics: find them by
    // reading it once (the damaged-file path only).
    // A mapping that does not fit the type it reads fails here, naming the
    // topic, the type and the path, before anything is replayed.
    if let Some(why) = reader
        .topics()
        .iter()
        .filter_map(|t| t.undecodable.as_deref())
        .find(|why| why.starts_with("mapping topics["))
    {
        anyhow::bail!("{path}: {why}");
    }
    // A mapped topic is read as the schema topic its mapping names.
    let mut topic_names: Vec<String> = reader
        .topics()
        .iter()
        .map(|t| {
            t.mapped
                .as_ref()
                .map_or(&t.topic, |(_, as_topic)| as_topic)
                .clone()
        })
        .collect();
    if topic_names.is_empty() {
        let scan_options = OpenOptions {
            hash_inputs: false,
            ..options.clone()
        };
        let mut scan = meshwatch_ingest::open_many(sources, &scan_options)?;
        let mut seen = std::collections::BTreeSet::new();
        for record in &mut scan {
            let record = record?;
            if seen.insert(record.topic.clone()) {
                topic_names.push(record.topic.to_string());
            }
        }
    }
    let roles: Vec<TopicRole> = topic_names
        .iter()
        .filter_map(|t| TopicRole::classify(t))
        .collect();
    let has_transforms = roles.iter().any(|r| !r.names_a_robot());
    let roles: Vec<TopicRole> = roles.into_iter().filter(TopicRole::names_a_robot).collect();
    let mut robots: Vec<String> = Vec::new();
    for r in &roles {
        if !robots.iter().any(|n| n == r.robot()) {
            robots.push(r.robot().to_string());
        }
    }
    let info = LogInfo {
        path,
        embedded_mission,
        truth,
        robots,
        has_received: roles.iter().any(|r| matches!(r, TopicRole::Received(_))),
        has_transforms,
        declared: reader.topics().iter().map(|t| t.message_count).sum(),
    };
    Ok((reader, info))
}

/// What one record is to the replay.
pub enum Classified<'a> {
    /// A replay event.
    Event(LogEvent<'a>),
    /// Outside the log schema (e.g. `/tf`): counted, not a problem.
    Ignored(Unused),
    /// On a schema topic but unusable: counted, and the run is incomplete.
    Unusable(Unused),
}

/// Maps a record of `topic` (whose role is `role`) to a replay event; what
/// is not one is counted by its type and topic.
pub fn classify<'a>(
    role: &'a Option<TopicRole>,
    topic: &Arc<str>,
    message: &'a Message,
) -> Classified<'a> {
    match (role, message) {
        (Some(TopicRole::Received(r)), Message::Broadcast(m)) => {
            Classified::Event(LogEvent::Received { robot: r, msg: m })
        }
        (Some(TopicRole::Odometry(r)), Message::Odometry(m)) => {
            Classified::Event(LogEvent::Odometry { robot: r, msg: m })
        }
        (Some(TopicRole::GroundTruth(r)), Message::Pose(m)) => {
            Classified::Event(LogEvent::GroundTruth { robot: r, msg: m })
        }
        (Some(TopicRole::Status(r)), Message::Status(m)) => {
            Classified::Event(LogEvent::Status { robot: r, msg: m })
        }
        (
            Some(TopicRole::Transforms {
                namespace,
                is_static,
            }),
            Message::Transforms(m),
        ) => Classified::Event(LogEvent::Transforms {
            namespace,
            is_static: *is_static,
            msg: m,
        }),
        (Some(role), m) => Classified::Unusable(Unused::WrongType {
            type_name: type_name(m),
            topic: topic.clone(),
            expected: KnownType::of_role(role).type_name(),
        }),
        (None, m) => Classified::Ignored(Unused::OutsideSchema {
            type_name: type_name(m),
            topic: topic.clone(),
        }),
    }
}

/// The message's type, shared with the record when the reader gave it one.
fn type_name(m: &Message) -> Arc<str> {
    match m {
        Message::Other { type_name } | Message::Value { type_name, .. } => type_name.clone(),
        m => m.type_name().into(),
    }
}

/// Reader-side losses: messages the reader could not decode (by type,
/// topic and file, with the first one's log time and error, which names its
/// field), messages lost to damage (a cut, a bad chunk, a missing bag
/// piece); and the reader's warnings, counted 0 (they lost nothing, but make
/// the run incomplete unless they concern only topics outside the log
/// schema).
pub fn reader_losses(reader: &LogReader, into: &mut MessageUse) {
    for s in reader.skipped() {
        let reason = Unused::Undecodable {
            type_name: s.type_name,
            topic: s.topic,
            file: s.file.display().to_string(),
            reason: s.reason,
            first_log_time_ns: s.first_log_time_ns,
            first_error: s.first_error,
        };
        into.count(reason, s.count);
    }
    for w in reader.warnings() {
        let file = w.file.display().to_string();
        let reason = match w.topic {
            Some(topic) if TopicRole::classify(&topic).is_none() => Unused::OutsideSchemaWarning {
                topic,
                file,
                message: w.message,
            },
            topic => Unused::Warning {
                topic,
                file,
                message: w.message,
            },
        };
        into.count(reason, 0);
    }
    for l in reader.losses() {
        let count = match (l.messages, l.at_least) {
            (Some(_), false) => LostCount::Exact,
            (Some(_), true) => LostCount::AtLeast,
            (None, _) => LostCount::Unknown { bytes: l.bytes },
        };
        let reason = Unused::Lost {
            file: l.file.display().to_string(),
            reason: l.reason,
            count,
        };
        into.count(reason, l.messages.unwrap_or(0));
    }
}

/// A recording decoded once, kept in memory.
pub struct Loaded {
    /// What the recording says about itself.
    pub info: LogInfo,
    /// The log time of its first message, ns.
    pub start_ns: u64,
    /// Its records as replay events (unusable ones kept, to be counted).
    pub events: Vec<OwnedEvent>,
    /// The log time of each event, ns.
    pub log_times: Vec<u64>,
    /// Messages read.
    pub read: u64,
    /// Ignored and undecodable messages, by reason.
    pub unread: MessageUse,
}

impl Loaded {
    /// Replays the decoded events under `setup` (its clocks set in
    /// `options`), each with its log time.
    pub fn replay(
        &self,
        setup: Arc<DetectorSetup>,
        profile: Profile,
        options: ReplayOptions,
    ) -> Analysis {
        let options = ReplayOptions {
            transforms: self.info.has_transforms,
            ..options
        };
        let mut replay = Replay::new(
            setup,
            profile,
            RobotTable::new(&self.info.robots),
            self.start_ns,
            options,
        );
        for (e, &t) in self.events.iter().zip(&self.log_times) {
            e.replay_into(&mut replay, t);
        }
        replay.finish()
    }
}

/// Decodes a whole recording into memory.
pub fn load(source: &LogSource, decoding: &Decoding) -> Result<Loaded> {
    let (mut reader, info) = open_log(std::slice::from_ref(source), decoding)?;
    let mut events = Vec::new();
    let mut log_times = Vec::new();
    let mut unread = MessageUse::default();
    let mut read = 0u64;
    let mut start_ns = None;
    let mut roles: std::collections::BTreeMap<Arc<str>, (Option<TopicRole>, Arc<str>)> =
        Default::default();
    for record in &mut reader {
        let record = record?;
        read += 1;
        // The earliest log time, not the first read: a recording without a
        // summary may hold its chunks out of order.
        start_ns = Some(start_ns.map_or(record.log_time_ns, |s: u64| s.min(record.log_time_ns)));
        let (role, robot) = roles.entry(record.topic.clone()).or_insert_with(|| {
            let role = TopicRole::classify(&record.topic);
            let robot: Arc<str> = role.as_ref().map_or("", |r| r.robot()).into();
            (role, robot)
        });
        match classify(role, &record.topic, &record.message) {
            Classified::Event(e) => events.push(OwnedEvent::from_event(&e, robot)),
            Classified::Ignored(reason) => {
                unread.skip(reason);
                continue;
            }
            Classified::Unusable(reason) => events.push(OwnedEvent::Unusable { reason }),
        }
        log_times.push(record.log_time_ns);
    }
    reader_losses(&reader, &mut unread);
    Ok(Loaded {
        info,
        start_ns: start_ns.unwrap_or(0),
        events,
        log_times,
        read,
        unread,
    })
}

/// What a replay must know of a log before it starts: each robot's clock on
/// the log's time base; the timing rule found in its opening when the
/// mission leaves it to the log (`model.timing = "auto"`); and the noise
/// levels, measured from the opening's residuals and weighed against the
/// stated ones (docs/model.md, *Noise levels*).
pub struct Opening {
    /// Each robot's clock on the log's time base.
    pub clocks: ClockMap,
    /// The timing rule found, when the mission leaves it to the log.
    pub timing: Option<TimingFit>,
    /// The noise levels stated, measured and used.
    pub noise: Option<NoiseFit>,
    /// The earliest log time the opening read, ns: the replay's time origin
    /// when it comes before the first record (a recording without a summary
    /// whose chunks are out of order).
    pub start_ns: Option<u64>,
}

/// The replay's time origin when the first record read is logged at
/// `first_log_time_ns`: the earlier of it and the earliest log time the
/// opening saw (`Opening::start_ns`).
pub(crate) fn time_origin(opening_start_ns: Option<u64>, first_log_time_ns: u64) -> u64 {
    opening_start_ns.map_or(first_log_time_ns, |s| s.min(first_log_time_ns))
}

impl Opening {
    /// `setup` with the noise levels and the timing rule found.
    pub fn apply(&self, setup: &mut DetectorSetup) {
        if let Some(noise) = &self.noise {
            with_noise(setup, noise);
        }
        if let Some(fit) = &self.timing {
            setup.timing = fit.chosen;
        }
    }
}

/// `setup` resolved again with the noise levels `noise` uses, when they are
/// not the ones it has (the calibrations by simulation depend on them).
fn with_noise(setup: &mut DetectorSetup, noise: &NoiseFit) {
    let used = noise.used.as_array();
    if used != setup.noise {
        let timing = setup.timing;
        *setup = DetectorSetup::with_noise(&setup.mission, used);
        setup.timing = timing;
    }
}

/// Schema messages the clock probe reads at least, if the log has them.
const CLOCK_MESSAGES: usize = 2000;

/// The rules a probe tries: the mission's, or all of them for `auto`.
fn candidate_rules(setup: &DetectorSetup) -> Vec<Timing> {
    match setup.mission.model.timing.rule() {
        Some(rule) => vec![rule],
        None => Timing::ALL.to_vec(),
    }
}

/// The opening found by replaying it under the candidate rules, in up to
/// `replays` replays ([`TimingProbe::new`]), with `replay_opening` (a
/// probe in, the probe fed out), twice when the noise
/// measured is far from the noise the first probe ran under: the odometry
/// profile's neighbour sets are inferred against the velocity spread.
fn probe_opening(
    setup: &DetectorSetup,
    profile: Profile,
    robots: &RobotTable,
    (start_ns, replays): (u64, usize),
    log: &ReplayOptions,
    mut replay_opening: impl FnMut(TimingProbe) -> Result<TimingProbe>,
) -> Result<(Option<TimingFit>, NoiseFit)> {
    let rules = candidate_rules(setup);
    let auto = setup.mission.model.timing.rule().is_none();
    let mut probed = setup.clone();
    let mut result = None;
    for _ in 0..2 {
        let probe = TimingProbe::new(&probed, profile, robots, start_ns, log, (&rules, replays));
        let (fit, spread) = replay_opening(probe)?.finish();
        let noise = NoiseFit::resolve(&setup.mission, spread);
        let far = {
            let theory = |levels: [f64; 2]| {
                meshwatch_analyze::theory_spread(
                    probed.dynamics.dt,
                    probed.mission.noise.process_model,
                    levels,
                )
            };
            let (a, b) = (theory(probed.noise), theory(noise.used.as_array()));
            !meshwatch_analyze::spreads_agree([a[0] / b[0], a[1] / b[1]])
        };
        result = Some((auto.then_some(fit), noise.clone()));
        if !far {
            break;
        }
        // A probe decides nothing: no bounds needed.
        let timing = probed.timing;
        probed = DetectorSetup::unbounded(&setup.mission, noise.used.as_array());
        probed.timing = timing;
    }
    Ok(result.expect("probed at least once"))
}

/// The opening of recordings read from their files: one short pass for the
/// clocks, one (or two) for the timing rule and the noise (each stops as
/// soon as it knows). With `threaded`, the timing rules are formed in two
/// replays on two threads ([`TimingProbe::push_all`]), else in one; with a
/// `lane` the records are read there; the opening found is the same. The
/// detectors' set-up under `mission` is given back with the opening, which
/// has not been applied to it. Its alarm-rate bounds, from the exact law of
/// the MRE (tens of milliseconds, and no log needed: most of the set-up),
/// are computed beside both passes when `threaded`: the probe, which
/// decides nothing, runs without them ([`DetectorSetup::unbounded`]).
pub fn opening_of_files(
    sources: &[LogSource],
    decoding: &Decoding,
    mission: &Mission,
    profile: Profile,
    info: &LogInfo,
    (threaded, lane): (bool, Option<&Lane>),
) -> Result<(DetectorSetup, Opening)> {
    let clock_pass = || -> Result<(ClockMap, Option<u64>)> {
        let mut probe = ClockProbe::default();
        let mut start_ns = None;
        // A short pass: read here, where a lane would read batches ahead
        // for nothing.
        each_event(sources, decoding, |log_time_ns, event| {
            start_ns = Some(start_ns.map_or(log_time_ns, |s: u64| s.min(log_time_ns)));
            Ok(match event.clock() {
                Some((owner, stamp)) => {
                    probe.push(owner, stamp.as_nanos(), log_time_ns, CLOCK_MESSAGES)
                }
                None => true,
            })
        })?;
        Ok((probe.finish(), start_ns))
    };
    let law = || meshwatch_analyze::mre_distribution(&mission.detector);
    std::thread::scope(|s| {
        let beside = threaded.then(|| {
            (std::thread::Builder::new().name("meshwatch-setup".into()))
                .spawn_scoped(s, law)
                .ok()
        });
        let (clocks, start_ns) = clock_pass()?;
        let mut setup = DetectorSetup::unbounded(mission, mission.noise.levels_or_default());
        let robots = RobotTable::new(&info.robots);
        let log = ReplayOptions {
            clocks: clocks.clone(),
            transforms: info.has_transforms,
            ..ReplayOptions::default()
        };
        let (timing, noise) = match start_ns {
            Some(start) => {
                let replays = if threaded { 2 } else { 1 };
                probe_opening(&setup, profile, &robots, (start, replays), &log, |mut p| {
                    each_batch(sources, decoding, lane, |events| {
                        Ok(p.push_all(events, threaded))
                    })?;
                    Ok(p)
                })?
            }
            None => (None, NoiseFit::resolve(&setup.mission, None)),
        };
        // One thread, or none to be had: computed now.
        let distribution = match beside.flatten() {
            Some(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
            None => law(),
        };
        setup.bound(&distribution);
        let opening = Opening {
            clocks,
            timing,
            noise: Some(noise),
            start_ns,
        };
        Ok((setup, opening))
    })
}

/// The opening of a recording decoded into memory.
pub fn opening_in_memory(log: &Loaded, setup: &DetectorSetup, profile: Profile) -> Opening {
    let mut probe = ClockProbe::default();
    for (e, &t) in log.events.iter().zip(&log.log_times) {
        if let Some((owner, stamp)) = e.event().as_ref().and_then(|e| e.clock()) {
            if !probe.push(owner, stamp.as_nanos(), t, CLOCK_MESSAGES) {
                break;
            }
        }
    }
    let clocks = probe.finish();
    let robots = RobotTable::new(&log.info.robots);
    let options = ReplayOptions {
        clocks: clocks.clone(),
        transforms: log.info.has_transforms,
        ..ReplayOptions::default()
    };
    let (timing, noise) = probe_opening(
        setup,
        profile,
        &robots,
        (log.start_ns, 1),
        &options,
        |mut p| {
            for (e, &t) in log.events.iter().zip(&log.log_times) {
                if let Some(e) = e.event() {
                    if !p.push(e, t) {
                        break;
                    }
                }
            }
            Ok(p)
        },
    )
    .expect("an in-memory opening cannot fail");
    Opening {
        clocks,
        timing,
        noise: Some(noise),
        start_ns: Some(log.start_ns),
    }
}

/// The role of each topic, found once per topic. A reader hands out one
/// `Arc` per channel, so its address finds the role without a string
/// compare; the `Arc`s are kept so that no address is reused.
#[derive(Default)]
pub(crate) struct Roles {
    index: meshwatch_ingest::IdMap<usize, usize>,
    roles: Vec<(Arc<str>, Option<TopicRole>)>,
}

impl Roles {
    pub(crate) fn of(&mut self, topic: &Arc<str>) -> &Option<TopicRole> {
        let key = Arc::as_ptr(topic) as *const u8 as usize;
        let i = *self.index.entry(key).or_insert_with(|| {
            self.roles.push((topic.clone(), TopicRole::classify(topic)));
            self.roles.len() - 1
        });
        &self.roles[i].1
    }

    /// The role of `topic`, if [`Roles::of`] has found it.
    pub(crate) fn get(&self, topic: &Arc<str>) -> Option<&Option<TopicRole>> {
        let key = Arc::as_ptr(topic) as *const u8 as usize;
        self.index.get(&key).map(|&i| &self.roles[i].1)
    }
}

/// Records of the opening read at a time, for [`each_batch`].
const OPENING_BATCH: usize = 4096;

/// Calls `f` on the replay events of the recordings' records with their
/// log times, in order, [`OPENING_BATCH`] records at a time, until it
/// returns false; read on `lane` when given.
fn each_batch(
    sources: &[LogSource],
    decoding: &Decoding,
    lane: Option<&Lane>,
    mut f: impl FnMut(&[(LogEvent<'_>, u64)]) -> Result<bool>,
) -> Result<()> {
    let (mut reader, _) = open_hashed(sources, decoding, false)?;
    let mut roles = Roles::default();
    let mut step = |records: &[meshwatch_ingest::Record]| {
        for r in records {
            roles.of(&r.topic);
        }
        let events: Vec<(LogEvent<'_>, u64)> = records
            .iter()
            .filter_map(|r| {
                let role = roles.get(&r.topic)?;
                match classify(role, &r.topic, &r.message) {
                    Classified::Event(e) => Some((e, r.log_time_ns)),
                    _ => None,
                }
            })
            .collect();
        f(&events)
    };
    // The main pass reports what cannot be read; the opening only needs
    // what comes before.
    if let Some(lane) = lane {
        batches_on(
            lane,
            reader,
            OPENING_BATCH,
            |_, _: &mut ()| {},
            |r, _| step(r),
        )?;
        return Ok(());
    }
    let mut records: Vec<meshwatch_ingest::Record> = Vec::new();
    records.resize_with(OPENING_BATCH, Default::default);
    loop {
        let (len, end) = fill_batch(&mut reader, &mut records);
        if !step(&records[..len])? || end.is_some() {
            return Ok(());
        }
    }
}

/// Calls `f` on the log time and replay event of each record of the
/// recordings, in order, until it returns false.
fn each_event(
    sources: &[LogSource],
    decoding: &Decoding,
    mut f: impl FnMut(u64, LogEvent<'_>) -> Result<bool>,
) -> Result<()> {
    each_batch(sources, decoding, None, |events| {
        for &(event, t) in events {
            if !f(t, event)? {
                return Ok(false);
            }
        }
        Ok(true)
    })
}

/// Reads the next records of `reader` into `records`, reusing them: how
/// many were filled, and whether the reader ended after them (`Some(Ok)`
/// at its end, `Some(Err)` on an error); `None` when the batch is full.
pub(crate) fn fill_batch(
    reader: &mut LogReader,
    records: &mut [meshwatch_ingest::Record],
) -> (usize, Option<Result<(), ReadError>>) {
    for (len, record) in records.iter_mut().enumerate() {
        match reader.next_into(record) {
            Some(Ok(())) => {}
            None => return (len, Some(Ok(()))),
            Some(Err(e)) => return (len, Some(Err(e))),
        }
    }
    (records.len(), None)
}

/// Batches in flight between a reading lane and its consumer.
const BATCHES_ON_LANE: usize = 3;

/// One batch of records read on a lane, with what `prepare` made of them
/// there: the first `len` are filled; `end` says the reader ended after
/// them, and how. `filled` is false for a batch its job gave back unread
/// (it panicked).
#[derive(Default)]
struct LaneBatch<X> {
    records: Vec<meshwatch_ingest::Record>,
    prepared: X,
    len: usize,
    end: Option<Result<(), ReadError>>,
    filled: bool,
}

/// Calls `f` on the records of `reader` in batches of `size`, in order,
/// until it returns false, the records read on `lane` (decompression,
/// CRCs, decoding, hashing) and `prepare`d there, while `f` runs here. The
/// batches go back to be refilled, so that no record is copied or
/// allocated per message. Gives the reader back, with the error it ended
/// on, if it did.
pub(crate) fn batches_on<X, P, F>(
    lane: &Lane,
    reader: LogReader,
    size: usize,
    prepare: P,
    mut f: F,
) -> Result<(LogReader, Option<ReadError>)>
where
    X: Default + Send + 'static,
    P: FnMut(&[meshwatch_ingest::Record], &mut X) + Send + 'static,
    F: FnMut(&[meshwatch_ingest::Record], &X) -> Result<bool>,
{
    use std::sync::mpsc::channel;
    // The reader, whether it has ended, and `prepare`, as the jobs share them.
    let shared = Arc::new(std::sync::Mutex::new((reader, false, prepare)));
    let (full_tx, full_rx) = channel::<LaneBatch<X>>();
    let fill = |batch: LaneBatch<X>| {
        let shared = Arc::clone(&shared);
        let mut batch = GiveBack::new(batch, full_tx.clone());
        lane.run(move || {
            // Poisoned by a panic before: given back unfilled.
            let Ok(mut guard) = shared.lock() else { return };
            let (reader, ended, prepare) = &mut *guard;
            let b = batch.get_mut();
            (b.len, b.end) = if *ended {
                (0, Some(Ok(())))
            } else {
                fill_batch(reader, &mut b.records)
            };
            *ended |= b.end.is_some();
            prepare(&b.records[..b.len], &mut b.prepared);
            b.filled = true;
        });
    };
    for _ in 0..BATCHES_ON_LANE {
        let records = (0..size).map(|_| Default::default()).collect();
        fill(LaneBatch {
            records,
            ..LaneBatch::default()
        });
    }
    let mut outcome = Ok(None);
    while let Ok(mut batch) = full_rx.recv() {
        if !batch.filled {
            lane.resume_panic();
            outcome = Err(anyhow::anyhow!("the reading thread stopped"));
            break;
        }
        match f(&batch.records[..batch.len], &batch.prepared) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                outcome = Err(e);
                break;
            }
        }
        if let Some(end) = batch.end.take() {
            outcome = Ok(end.err());
            break;
        }
        fill(batch);
    }
    // The jobs still in flight hold the reader: once they have run, it is
    // this thread's again.
    lane.wait();
    lane.resume_panic();
    let reader = Arc::try_unwrap(shared)
        .unwrap_or_else(|_| unreachable!("the lane has run every reading job"))
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .0;
    outcome.map(|end| (reader, end))
}
