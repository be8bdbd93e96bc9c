//! The streaming analysis: open the recordings, read their opening (clocks
//! and timing rule), replay every record through the detectors as it is
//! read, hand the detector series to a drawing and to an HTML page piece by
//! piece, and report.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use meshwatch_analyze::{
    Analysis, DetectorSetup, GroundTruth, InputDigest, Lane, MessageUse, PairSeries, Profile,
    Provenance, Replay, ReplayOptions, Report, ReportInput, ResolvedBroadcast, RobotId, RobotTable,
    RobotTracks, TopicRole, Track,
};
use meshwatch_ingest::{is_unnamespaced_schema_topic, suggested_robot_name, LogReader, LogSource};
use meshwatch_viz::{DrawInput, DrawStats, Drawing, PageSeries};

use crate::load::{
    classify, open_log, opening_of_files, reader_losses, time_origin, Classified, Decoding, Roles,
};
use crate::mission::MissionOptions;

/// What to analyse, and how.
#[derive(Clone, Debug, Default)]
pub struct AnalyzeOptions {
    /// Recordings: .mcap files, rosbag2 directories or .db3 files, merged by
    /// log time when several; a `NAME=PATH` source reads PATH's
    /// un-namespaced schema topics as robot NAME's.
    pub logs: Vec<LogSource>,
    /// Directories of .msg files for types a recording carries no
    /// definition of.
    pub msg_paths: Vec<PathBuf>,
    /// The mission and profile.
    pub mission: MissionOptions,
    /// Keep every pair's whole detector series ([`Outcome::take_series`])
    /// and every robot's tracks ([`Outcome::take_tracks`]), also the
    /// pieces a drawing was sent.
    pub keep_series: bool,
    /// Threads to use: 1 keeps the analysis on one. With 2 the reader
    /// (decompression, decoding, hashing) and the forensic view's
    /// observers share a lane beside the replay, and the opening's timing
    /// probe forms half of its rules' residuals beside it; with 3 or more
    /// the reader and the forensic view have a lane each. 0 (the default)
    /// takes as many as the machine has cores, up to 3. The result is the
    /// same.
    pub jobs: usize,
}

impl AnalyzeOptions {
    /// The threads to use: [`AnalyzeOptions::jobs`], or the cores.
    fn threads(&self) -> usize {
        match self.jobs {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
    }

    /// Whether the forensic bank and the probe's follower get threads.
    fn threaded(&self) -> bool {
        self.threads() > 1
    }

    /// Where the work beside the replay runs. On two cores the reader and
    /// the forensic bank share one lane: two busy threads, where a thread
    /// for each would have three take turns on two cores and the replay,
    /// the longest of them, wait its turn (BENCHMARKS.md, *Threads*).
    /// From three, a lane each.
    fn lanes(&self) -> Lanes {
        match self.threads() {
            0 | 1 => Lanes::default(),
            2 => {
                let work = Lane::spawn("meshwatch-work");
                Lanes {
                    read: work.clone(),
                    forensic: work,
                }
            }
            _ => Lanes {
                read: Lane::spawn("meshwatch-read"),
                forensic: Lane::spawn("meshwatch-forensic"),
            },
        }
    }
}

/// The lanes of the reader (decompression, CRCs, decoding, hashing) and
/// of the forensic bank; `None` runs it on the replay's thread (also when
/// the system gives no thread).
#[derive(Default)]
struct Lanes {
    read: Option<Lane>,
    forensic: Option<Lane>,
}

/// Told how far the replay has come.
pub trait Progress {
    /// The replay starts; `total`: the messages the recordings declare,
    /// when they do.
    fn start(&mut self, total: Option<u64>) {
        let _ = total;
    }
    /// `read` messages have been read (called every 4096).
    fn read(&mut self, read: u64) {
        let _ = read;
    }
    /// The replay is over.
    fn finish(&mut self) {}
}

/// No progress shown.
impl Progress for () {}

/// A finished analysis with everything around it.
pub struct Outcome {
    /// What the replay found.
    pub analysis: Analysis,
    /// The report of it.
    pub report: Report,
    /// The detectors' numbers it ran with.
    pub setup: Arc<DetectorSetup>,
    /// The ground truth the recordings embed.
    pub truth: Option<GroundTruth>,
    /// Some input could not be used.
    pub incomplete: bool,
    /// With [`AnalyzeOptions::keep_series`]: the pieces of series sent to
    /// the drawing (the rest is in the analysis).
    drawn: Vec<PairSeries>,
    /// With [`AnalyzeOptions::keep_series`]: the tracks sent to the
    /// drawing, by robot id (the rest is in the analysis).
    drawn_tracks: Vec<RobotTracks>,
}

impl Outcome {
    /// With [`AnalyzeOptions::keep_series`]: every pair's whole series, by
    /// observer then subject id (the pieces a drawing got, then what the
    /// analysis kept). Take it after [`finish_drawing`], which draws what
    /// the analysis kept.
    pub fn take_series(&mut self) -> Vec<PairSeries> {
        let mut whole: BTreeMap<(RobotId, RobotId), PairSeries> = BTreeMap::new();
        let pieces = std::mem::take(&mut self.drawn)
            .into_iter()
            .chain(std::mem::take(&mut self.analysis.series));
        for piece in pieces {
            let key = (piece.observer, piece.subject);
            match whole.get_mut(&key) {
                None => {
                    whole.insert(key, piece);
                }
                Some(w) => append(w, piece),
            }
        }
        whole.into_values().collect()
    }

    /// With [`AnalyzeOptions::keep_series`]: every robot's whole tracks, by
    /// robot id (the pieces a drawing got, then what the analysis kept).
    /// Take them after [`finish_drawing`], which draws what the analysis
    /// kept.
    pub fn take_tracks(&mut self) -> Vec<RobotTracks> {
        let mut whole = std::mem::take(&mut self.drawn_tracks);
        for (id, rest) in std::mem::take(&mut self.analysis.tracks)
            .into_iter()
            .enumerate()
        {
            match whole.get_mut(id) {
                Some(w) => append_tracks(w, rest),
                None => whole.push(rest),
            }
        }
        whole
    }
}

/// `piece`, the next piece of one robot's tracks, appended to `whole`.
fn append_tracks(whole: &mut RobotTracks, piece: RobotTracks) {
    fn track(whole: &mut Track, piece: Track) {
        whole.t_s.extend(piece.t_s);
        whole.x.extend(piece.x);
        whole.y.extend(piece.y);
        whole.vx.extend(piece.vx);
        whole.vy.extend(piece.vy);
    }
    track(&mut whole.broadcast, piece.broadcast);
    track(&mut whole.estimate, piece.estimate);
    track(&mut whole.truth, piece.truth);
    whole.neighbors.extend(piece.neighbors);
}

/// `piece`, the next piece of `whole`'s pair, appended to it.
fn append(whole: &mut PairSeries, piece: PairSeries) {
    whole.t_s.extend(piece.t_s);
    for q in 0..4 {
        whole.a_plus[q].extend(&piece.a_plus[q]);
        whole.a_minus[q].extend(&piece.a_minus[q]);
        whole.s_plus[q].extend(&piece.s_plus[q]);
        whole.s_minus[q].extend(&piece.s_minus[q]);
        whole.residual[q].extend(&piece.residual[q]);
    }
    whole.switch_rate.extend(piece.switch_rate);
    whole.verdict.extend(piece.verdict);
}

/// Detector samples a streamed drawing takes from the replay at a time
/// (about 150 bytes each while held). `MESHWATCH_DRAW_PIECE` sets another
/// (the tests draw a short log in many pieces).
const DRAW_PIECE: usize = 1 << 17;

/// The same for an HTML page without a drawing: the page decimates each
/// piece as it comes, so a smaller one only holds less (33 MB at the peak
/// for the 15-minute benchmark log, against 67 MB with [`DRAW_PIECE`], in
/// the same time).
const PAGE_PIECE: usize = 1 << 14;

/// With a drawing, a piece holds at least this many samples per pair that
/// has some, up to [`DRAW_PIECE_MAX`]: the `.rrd` file sink keeps a footer
/// row per chunk written until the file is finished (about 700 bytes
/// each), and a chunk is one pair's line over one piece. A 100-robot log
/// (some 2 000 pairs in range at a time) in pieces of 2^17 samples, 65 a
/// pair, made that index most of a 3 GB peak over 600 s (BENCHMARKS.md).
const DRAW_PER_PAIR: usize = 256;

/// At most this many samples a piece (about 150 MB held), however many
/// pairs.
const DRAW_PIECE_MAX: usize = 1 << 20;

/// The samples a piece holds: `MESHWATCH_DRAW_PIECE` when set, else
/// `default`, or more with a drawing of many pairs ([`DRAW_PER_PAIR`]).
struct PieceSize {
    fixed: Option<usize>,
    default: usize,
    per_pair: usize,
}

impl PieceSize {
    fn new(default: usize, per_pair: usize) -> Self {
        let fixed = std::env::var("MESHWATCH_DRAW_PIECE")
            .ok()
            .and_then(|v| v.parse().ok())
            .filter(|&n| n > 0);
        PieceSize {
            fixed,
            default,
            per_pair,
        }
    }

    /// For a piece whose samples came from `pairs` pairs.
    fn samples(&self, pairs: usize) -> usize {
        let scaled = self.per_pair.saturating_mul(pairs).min(DRAW_PIECE_MAX);
        self.fixed.unwrap_or_else(|| self.default.max(scaled))
    }
}

/// Reads, replays and reports; with a `drawing`, the detector series are
/// sent to it as the replay makes them ([`finish_drawing`] is the
/// caller's, after this).
pub fn analyze(
    options: &AnalyzeOptions,
    drawing: Option<&mut Drawing>,
    progress: &mut dyn Progress,
) -> Result<Outcome> {
    analyze_inner(options, drawing, None, progress)
}

/// [`analyze`], keeping what an HTML page and its PNG files draw in `page`
/// as the replay streams it (each line decimated as it comes in, so that
/// memory does not grow with the log's length): every piece of series and
/// tracks a drawing gets, or that is taken from the replay for the page
/// alone, and at the end what the analysis kept.
pub fn analyze_with_page(
    options: &AnalyzeOptions,
    drawing: Option<&mut Drawing>,
    page: &mut PageSeries,
    progress: &mut dyn Progress,
) -> Result<Outcome> {
    analyze_inner(options, drawing, Some(page), progress)
}

fn analyze_inner(
    options: &AnalyzeOptions,
    drawing: Option<&mut Drawing>,
    mut page: Option<&mut PageSeries>,
    progress: &mut dyn Progress,
) -> Result<Outcome> {
    let logs = &options.logs;
    let streamed = drawing.is_some() || page.is_some();
    let lanes = options.lanes();
    let replay_options = ReplayOptions {
        series: streamed || options.keep_series,
        trails: streamed || options.keep_series,
        forensic: true,
        lane: lanes.forensic.clone(),
        ..Default::default()
    };
    let decoding = Decoding {
        msg_paths: options.msg_paths.clone(),
        mappings: options.mission.mappings()?,
    };
    let (reader, info) = open_log(logs, &decoding)?;
    let hint = unnamespaced_hint(logs, &reader);
    let unmapped = unmapped_state_hint(logs, &reader);
    if let Some(d) = drawing.as_deref() {
        d.check_observer(&info.robots)?;
    }
    let profile = options.mission.profile(&info)?;
    // What the replay must know first: the robots' clocks, and the timing
    // rule when the mission leaves it to the log; the detectors' bounds are
    // resolved meanwhile.
    let mission = options.mission.mission(&info, &[])?;
    let (mut setup, opening) = opening_of_files(
        logs,
        &decoding,
        &mission,
        profile,
        &info,
        (options.threaded(), lanes.read.as_ref()),
    )?;
    opening.apply(&mut setup);
    let setup = Arc::new(setup);
    progress.start(info.declared);
    let opening_start = opening.start_ns;
    let replay_options = ReplayOptions {
        clocks: opening.clocks,
        transforms: info.has_transforms,
        ..replay_options
    };
    let run = replay(
        reader,
        Stream {
            setup: setup.clone(),
            profile,
            robots: RobotTable::new(&info.robots),
            options: replay_options,
            keep: options.keep_series,
            start_ns: opening_start,
            read_lane: lanes.read,
        },
        progress,
        Takers {
            drawing,
            page: page.as_deref_mut(),
        },
    )?;
    progress.finish();
    let Replayed {
        analysis,
        read,
        mut unread,
        reader,
        drawn,
        drawn_tracks,
        log_span_s,
    } = run;
    reader_losses(&reader, &mut unread);
    if let Some(page) = page {
        page.add_series(&setup, &analysis.series);
        page.add_tracks(&analysis.tracks);
    }
    let mut report = Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: logs.iter().map(LogSource::to_string).collect(),
            read,
            unread: &unread,
            truth: info.truth.as_ref(),
            timing_fit: opening.timing.as_ref(),
            noise_fit: opening.noise.as_ref(),
        },
    );
    if analysis.robots.is_empty() {
        // No robot's stamp was read: the log's own span is its duration.
        report.duration_s = log_span_s;
    }
    report.hints.extend(hint);
    report.hints.extend(unmapped);
    report.provenance = Some(provenance(&reader, &setup, options));
    let incomplete = !(unread.is_complete() && analysis.messages.is_complete());
    Ok(Outcome {
        analysis,
        report,
        setup,
        truth: info.truth,
        incomplete,
        drawn,
        drawn_tracks,
    })
}

/// Where the report came from: every input's size and SHA-256 (hashed by
/// the reader as it read), the build, and the mission as applied.
fn provenance(reader: &LogReader, setup: &DetectorSetup, options: &AnalyzeOptions) -> Provenance {
    Provenance {
        version: crate::VERSION.to_string(),
        commit: crate::COMMIT.map(str::to_string),
        inputs: reader
            .inputs()
            .into_iter()
            .map(|i| InputDigest {
                path: i.path.display().to_string(),
                role: i.role,
                bytes: i.bytes,
                sha256: i.sha256,
                error: i.error,
            })
            .collect(),
        mission: setup.mission.to_toml_string(),
        profile_asked: options.mission.profile.clone(),
        msg_paths: options
            .msg_paths
            .iter()
            .map(|p| p.display().to_string())
            .collect(),
    }
}

/// What to do when a recording has the log schema's topics without a robot
/// namespace (a robot that recorded itself, given as a plain path): the
/// `NAME=PATH` form.
fn unnamespaced_hint(logs: &[LogSource], reader: &LogReader) -> Option<String> {
    let bare: Vec<&str> = reader
        .topics()
        .iter()
        .map(|t| t.topic.as_str())
        .filter(|t| is_unnamespaced_schema_topic(t))
        .collect();
    let example = logs.iter().find(|l| l.robot.is_none())?;
    (!bare.is_empty()).then(|| {
        format!(
            "{} has no robot namespace, so no robot's topics were read from it; give the \
             recording as NAME=PATH (e.g. {}={}) to read them as robot NAME's",
            bare.join(", "),
            suggested_robot_name(&example.path),
            example.path.display()
        )
    })
}

/// What to do when topics of types outside the log schema hold a robot's
/// state (a team's own broadcast type) and nothing reads them: the starter
/// mapping `meshwatch info` prints.
fn unmapped_state_hint(logs: &[LogSource], reader: &LogReader) -> Option<String> {
    let mut types: Vec<&str> = Vec::new();
    let mut count = 0;
    for t in reader
        .topics()
        .iter()
        .filter(|t| t.starter_mapping.is_some())
    {
        count += 1;
        if !types.contains(&t.type_name.as_str()) {
            types.push(&t.type_name);
        }
    }
    (count > 0).then(|| {
        format!(
            "{count} topic{} of {} hold{} a robot's state but nothing reads {}: `meshwatch info {}` prints a [[topics]] mapping to paste into the mission (--mission)",
            if count == 1 { "" } else { "s" },
            types.join(", "),
            if count == 1 { "s" } else { "" },
            if count == 1 { "it" } else { "them" },
            logs.iter().map(LogSource::to_string).collect::<Vec<_>>().join(" ")
        )
    })
}

/// The name a drawing of `logs` is given: the log's file name (the first,
/// when several were merged).
pub fn recording_name(logs: &[LogSource]) -> String {
    let file_name = |l: &LogSource| {
        l.path.file_name().map_or_else(
            || l.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    };
    match logs.len() {
        0 => "meshwatch".to_string(),
        1 => file_name(&logs[0]),
        n => format!("{} (+{} more)", file_name(&logs[0]), n - 1),
    }
}

/// Finishes a drawing the replay streamed its series into: what each sink
/// got.
pub fn finish_drawing(outcome: &Outcome, drawing: Drawing) -> Result<Vec<DrawStats>> {
    let name = drawing.name().to_string();
    let what = drawing.describe();
    let input = DrawInput {
        analysis: &outcome.analysis,
        report: &outcome.report,
        setup: &outcome.setup,
        truth: outcome.truth.as_ref(),
        name: &name,
    };
    drawing
        .finish(&input)
        .with_context(|| format!("drawing to {what}"))
}

/// What the streaming replay is run with.
struct Stream {
    setup: Arc<DetectorSetup>,
    profile: Profile,
    robots: RobotTable,
    options: ReplayOptions,
    /// Keep the pieces sent to the drawing.
    keep: bool,
    /// The earliest log time the opening saw, ns.
    start_ns: Option<u64>,
    /// Where the reader runs, when not on the replay's thread.
    read_lane: Option<Lane>,
}

struct Replayed {
    analysis: Analysis,
    read: u64,
    unread: MessageUse,
    reader: LogReader,
    drawn: Vec<PairSeries>,
    drawn_tracks: Vec<RobotTracks>,
    /// From the first log time to the last, s.
    log_span_s: f64,
}

/// A record, its received broadcast's names resolved where it was read
/// (when they were), and the resolved names of the records
/// [`PREFETCH_NEAR`] and [`PREFETCH_FAR`] after it in its batch, for the
/// replay to ask for their state ahead ([`Replay::prefetch`]).
struct Item<'a> {
    record: &'a meshwatch_ingest::Record,
    names: Option<&'a ResolvedBroadcast>,
    near: Option<&'a ResolvedBroadcast>,
    far: Option<&'a ResolvedBroadcast>,
}

/// How many records ahead the replay asks for a received broadcast's
/// buffers and counts ([`PREFETCH_NEAR`]), and before that for its pair and
/// histories: far enough for memory to answer (some 100 ns, where a
/// record's replay takes 0.4 to 1.6 us), near enough that the lines are
/// still in the cache.
const PREFETCH_NEAR: usize = 4;
const PREFETCH_FAR: usize = 8;

/// Calls `f` on every record of `reader`, in order, reading into one
/// [`Record`](meshwatch_ingest::Record) so that its buffers are reused;
/// with a `lane`, the reader runs there, and resolves the received
/// broadcasts' names in `robots` ([`read_on`]).
fn for_each_record(
    mut reader: LogReader,
    lane: Option<&Lane>,
    robots: &RobotTable,
    mut f: impl FnMut(Item<'_>) -> Result<()>,
) -> Result<LogReader> {
    if let Some(lane) = lane {
        return read_on(lane, reader, robots, &mut f);
    }
    let mut record = meshwatch_ingest::Record::default();
    while let Some(item) = reader.next_into(&mut record) {
        item?;
        f(Item {
            record: &record,
            names: None,
            near: None,
            far: None,
        })?;
    }
    Ok(reader)
}

/// Records a reading lane hands over at a time.
const AHEAD_BATCH: usize = 512;

/// The received broadcasts' names of a batch that the reader did not read
/// as ids (a mapping's, a ROS 1 bag's), resolved on the reading lane, where
/// the records are in its cache, in the table the replay is made with: the
/// replay's thread then looks up no name.
struct Resolver {
    table: Arc<RobotTable>,
    roles: Roles,
}

/// A batch's resolved names: per record, whether they were, and the ids.
type Resolved = Vec<(bool, ResolvedBroadcast)>;

impl Resolver {
    fn resolve(&mut self, records: &[meshwatch_ingest::Record], out: &mut Resolved) {
        out.resize_with(records.len(), Default::default);
        for (r, (ok, names)) in records.iter().zip(out.iter_mut()) {
            // Read as ids already: the record holds them.
            if r.resolved_names().is_some() {
                *ok = false;
                continue;
            }
            *ok = match (self.roles.of(&r.topic), &r.message) {
                (Some(TopicRole::Received(robot)), meshwatch_ingest::Message::Broadcast(m)) => {
                    names.resolve(&self.table, robot, m)
                }
                _ => false,
            };
        }
    }
}

/// [`for_each_record`] with the reader on `lane`, in batches that go back
/// to be refilled ([`crate::load::batches_on`]).
fn read_on(
    lane: &Lane,
    mut reader: LogReader,
    robots: &RobotTable,
    f: &mut impl FnMut(Item<'_>) -> Result<()>,
) -> Result<LogReader> {
    // The typed channels' received copies are decoded with their names as
    // ids; the resolver resolves the others' (a mapping's, a ROS 1 bag's).
    let table = Arc::new(robots.clone());
    reader.resolve_names_in(Some(Arc::clone(&table)));
    let mut resolver = Resolver {
        table,
        roles: Roles::default(),
    };
    let prepare = move |records: &[meshwatch_ingest::Record], out: &mut Resolved| {
        resolver.resolve(records, out)
    };
    let (mut reader, end) =
        crate::load::batches_on(lane, reader, AHEAD_BATCH, prepare, |records, resolved| {
            let names = |k: usize| {
                let read = records.get(k).and_then(|r| r.resolved_names());
                read.or_else(|| resolved.get(k).and_then(|(ok, n)| ok.then_some(n)))
            };
            for (k, record) in records.iter().enumerate() {
                f(Item {
                    record,
                    names: names(k),
                    near: names(k + PREFETCH_NEAR),
                    far: names(k + PREFETCH_FAR),
                })?;
            }
            Ok(true)
        })?;
    reader.resolve_names_in(None);
    match end {
        Some(e) => Err(e.into()),
        None => Ok(reader),
    }
}

/// Who takes the series and tracks from the replay as it goes.
struct Takers<'a> {
    drawing: Option<&'a mut Drawing>,
    page: Option<&'a mut PageSeries>,
}

fn replay(
    reader: LogReader,
    stream: Stream,
    progress: &mut dyn Progress,
    takers: Takers<'_>,
) -> Result<Replayed> {
    let Takers {
        mut drawing,
        mut page,
    } = takers;
    let Stream {
        setup,
        profile,
        robots,
        options,
        keep,
        start_ns,
        read_lane,
    } = stream;
    let piece = if drawing.is_some() {
        PieceSize::new(DRAW_PIECE, DRAW_PER_PAIR)
    } else {
        PieceSize::new(PAGE_PIECE, 0)
    };
    // A map piece is drawn at least every this many seconds of log, even
    // when few detector samples come in (the tracks are held until then).
    const MAP_PIECE_S: f64 = 300.0;
    // The map is drawn up to this far behind the latest stamp, so that
    // every broadcast, true pose and transition before the cut is in.
    let margin = setup.mission.detector.restart_gap.max(2.0);
    let mut map_cut = 0.0f64;
    let mut replay: Option<Replay> = None;
    let mut unread = MessageUse::default();
    let mut read = 0u64;
    let mut roles = Roles::default();
    let mut drawn = Vec::new();
    let mut drawn_tracks: Vec<RobotTracks> = Vec::new();
    let mut log_times: Option<(u64, u64)> = None;
    let reader = for_each_record(reader, read_lane.as_ref(), &robots, |item| {
        let Item {
            record,
            names: resolved,
            near,
            far,
        } = item;
        read += 1;
        let t = record.log_time_ns;
        log_times = Some(log_times.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        if read.is_multiple_of(4096) {
            progress.read(read);
        }
        let replay = replay.get_or_insert_with(|| {
            Replay::new(
                setup.clone(),
                profile,
                robots.clone(),
                time_origin(start_ns, record.log_time_ns),
                options.clone(),
            )
        });
        if let Some(names) = far {
            replay.prefetch(names, false);
        }
        if let Some(names) = near {
            replay.prefetch(names, true);
        }
        match (resolved, &record.message) {
            (Some(names), meshwatch_ingest::Message::Broadcast(msg)) => {
                replay.push_received_at(names, msg, record.log_time_ns)
            }
            _ => match classify(roles.of(&record.topic), &record.topic, &record.message) {
                Classified::Event(e) => replay.push_at(e, record.log_time_ns),
                Classified::Ignored(reason) => {
                    unread.skip(reason);
                    return Ok(());
                }
                Classified::Unusable(reason) => {
                    replay.skip(reason);
                    return Ok(());
                }
            },
        }
        if drawing.is_some() || page.is_some() {
            let map_due = options.trails && replay.latest_s() - margin - map_cut >= MAP_PIECE_S;
            if replay.buffered_samples() >= piece.samples(replay.buffered_pairs()) || map_due {
                let pieces = replay.take_series();
                if let Some(d) = drawing.as_deref_mut() {
                    d.series(&setup, replay.robots(), replay.start_ns(), &pieces)
                        .with_context(|| format!("drawing to {}", d.describe()))?;
                }
                if let Some(p) = page.as_deref_mut() {
                    p.add_series(&setup, &pieces);
                }
                if keep {
                    drawn.extend(pieces);
                }
                // The map up to the margin behind, after the series (a pair
                // counts in the robots' colours from its first sample).
                let cut = replay.latest_s() - margin;
                if options.trails && cut > map_cut {
                    map_cut = cut;
                    let tracks = replay.take_tracks(cut);
                    if let Some(d) = drawing.as_deref_mut() {
                        d.map(
                            &setup,
                            replay.robots(),
                            replay.start_ns(),
                            replay.transitions(),
                            &tracks,
                            cut,
                        )
                        .with_context(|| format!("drawing to {}", d.describe()))?;
                    }
                    if let Some(p) = page.as_deref_mut() {
                        p.add_tracks(&tracks);
                    }
                    if keep {
                        for (id, piece) in tracks.into_iter().enumerate() {
                            match drawn_tracks.get_mut(id) {
                                Some(w) => append_tracks(w, piece),
                                None => drawn_tracks.push(piece),
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    })?;
    let replay = replay.unwrap_or_else(|| Replay::new(setup, profile, robots, 0, options));
    Ok(Replayed {
        analysis: replay.finish(),
        read,
        unread,
        reader,
        drawn,
        drawn_tracks,
        log_span_s: log_times.map_or(0.0, |(first, last)| last.saturating_sub(first) as f64 / 1e9),
    })
}
