//! meshwatch-viz: draws a meshwatch analysis in the Rerun viewer or into an
//! `.rrd` file, so that a reviewer opens one file and sees the mission: the
//! robots moving through the map with their springs, who turned on whom and
//! when, and every alarm rate against its bounds, on one timeline.
//!
//! It only draws. It never decodes a file and never recomputes a detector:
//! everything it shows comes from the [`Analysis`], the [`Report`] and the
//! [`DetectorSetup`] of one replay (the replay must have been run with
//! `ReplayOptions { series: true, trails: true }` for the detector series and
//! the robots' tracks to exist; without them the map and the events are still
//! drawn).
//!
//! [`write_html`] draws the same report and series as one self-contained
//! HTML page instead (inline SVG, no script; module `html`, which uses
//! nothing of the Rerun SDK): [`HtmlInput`], [`HtmlStats`].
//!
//! Main types: [`DrawInput`] (what to draw), [`Sink`] (where: an `.rrd` file,
//! a spawned viewer, a running viewer), [`DrawOptions`] (which observer the
//! first view shows), [`DrawStats`] (what was sent) and [`VizError`].
//!
//! ```no_run
//! # fn demo(input: &meshwatch_viz::DrawInput<'_>) -> Result<(), meshwatch_viz::VizError> {
//! use meshwatch_viz::{draw, DrawOptions, Sink};
//! let options = DrawOptions { observer: Some("robot7".into()), ..DrawOptions::default() };
//! let stats = draw(input, Sink::Rrd("run.rrd".into()), &options)?;
//! println!("{} entities, first view: {}'s alarm rates", stats.entities, stats.observer);
//! # Ok(()) }
//! ```
//!
//! # Timelines
//!
//! Every temporal row carries three timelines:
//! - `log_time`: the log's own clock, absolute (`start_ns + t_s`);
//! - `mission_time`: the same as a duration from the log's first message
//!   (the `t_s` of the JSON report), the one the blueprint shows;
//! - `step`: the replay step, `round(t_s / model.dt)`.
//!
//! Everything temporal is sent with `send_columns`, so the SDK adds no
//! wall-clock timeline of its own; everything else is static. A long log is
//! drawn in pieces as it is replayed ([`Drawing`]): the detector series,
//! and the map up to a time the replay has passed, so that memory does not
//! grow with the log's length; in one piece or many, the rows are the same.
//! Series break (a flat `Clear`) where a pair's broadcasts stopped for
//! longer than `detector.restart_gap`.
//!
//! # The first view
//!
//! The blueprint (module `blueprint`) puts the map across the top, and below
//! it the chosen observer's alarm rates, one plot per robot it turned on,
//! beside its verdict lanes and its events; tabs hold its `S±` and `H`, and
//! every pair's lanes and events.
//!
//! # Entity layout
//!
//! | path | archetype | what |
//! |---|---|---|
//! | `map` | Transform3D (static) | flips y so that the map is drawn y-up |
//! | `map/obstacles` | Boxes2D (static) | the mission's obstacles |
//! | `map/goal` | Points2D + LineStrips2D (static) | the goal, a red cross |
//! | `map/objects/<name>` | Points2D (static) | an object's true position (ground truth) |
//! | `map/robots/<r>` | Points2D | `r`'s broadcast position as received, coloured by its overall verdict (the report's majority rule at each instant) |
//! | `map/robots/<r>/truth` | Points2D | `r`'s true position (ground truth) |
//! | `map/robots/<r>/estimate` | Points2D | `r`'s own estimate (`/<r>/odom`) before its first true pose (throughout, in a log without ground truth) |
//! | `map/robots/<r>/offset` | LineStrips2D | from the true position to the broadcast one |
//! | `map/robots/<r>/velocity` | Arrows2D | broadcast velocity (arrow = 2 s of travel) |
//! | `map/robots/<r>/trail/<g>` | LineStrips2D | the broadcast path so far, coloured by verdict over time, in segments of a minute (`g` = 0000, 0001, ...) |
//! | `map/robots/<r>/truth_trail/<g>` | LineStrips2D | the true path so far (ground truth), likewise |
//! | `map/springs` | LineStrips2D | control-graph edges (eq:control_edges), coloured by stretch |
//! | `map/cut` | LineStrips2D | edges an observer cut (subject in its `R_i`) |
//! | `map/object_estimates/<i>` | Points2D | observer `i`'s object estimate (eq:object_estimate) |
//! | `map/links/<s>_to_<r>` | LineStrips2D | a link found tampered with (the report's forensic view), from its first tampered broadcast: from receiver `r` to where it was told `s` was |
//! | `map/links/<s>_to_<r>/told` | Points2D | where `r` was told `s` was |
//! | `map/ranges/sensing`, `map/ranges/communication` | Ellipses2D | `delta_r`, `delta_c` around each robot (own tab) |
//! | `detectors/<i>/<j>/alarm_rate` | Scalars (8) | `A_hat+` then `A_hat-`, elements px, py, vx, vy |
//! | `detectors/<i>/<j>/alarm_rate/bounds` | Scalars (3) | `Omega-`, `E[A]`, `Omega+` (dotted; 6 when `A+` and `A-` differ) |
//! | `detectors/<i>/<j>/test_variable` | Scalars (8) | `S+` then `S-` per element |
//! | `detectors/<i>/<j>/test_variable/threshold` | Scalars (2) | `-tau`, `tau` (dotted) |
//! | `detectors/<i>/<j>/residual` | Scalars (4) | `r_ij` per element ([`DrawOptions::residuals`]) |
//! | `detectors/<i>/<j>/switch_rate` | Scalars (1) | `H_hat`, while the sign-switch detector runs |
//! | `detectors/<i>/<j>/switch_rate/bounds` | Scalars (3) | `Psi-`, `E[H]`, `Psi+` (dotted) |
//! | `detectors/<i>/<j>/verdict` | StateChange | the pair's verdict over time |
//! | `detectors/<i>/<j>/consistency` | StateChange | whether every alarm rate is inside its bounds |
//! | `events/<i>/<j>` | TextLog | every verdict transition of the pair |
//! | `events/ground_truth` | TextLog | attack windows and discoveries, when the log knows them |
//! | `report` | TextDocument (static) | the report's summary |
//! | `legend` | TextDocument (static) | how to read the drawing |

#![warn(missing_docs)]

mod blueprint;
mod clock;
mod detectors;
mod events;
mod html;
mod legend;
mod map;
mod palette;

mod sink;
mod sweep_plots;
mod verdicts;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::GroundTruth;
use meshwatch_analyze::Report;
use meshwatch_analyze::RobotId;
use meshwatch_analyze::RobotVerdict;
use meshwatch_analyze::Transition;
use meshwatch_analyze::Verdict;
use meshwatch_analyze::{Analysis, PairSeries, RobotTable, RobotTracks};

pub use html::{html_page, write_html, write_pngs, HtmlInput, HtmlStats, PageSeries};
pub use sink::Sink;
pub use sweep_plots::{alarm_rates_size, sweep_pngs, TRADEOFF_SIZE};
pub use sweep_plots::{draw_sweep, Sweep, SweepStats};

/// Everything one drawing shows.
#[derive(Clone, Copy)]
pub struct DrawInput<'a> {
    /// The replay's result.
    pub analysis: &'a Analysis,
    /// The report built from it.
    pub report: &'a Report,
    /// The numbers the detectors ran on.
    pub setup: &'a DetectorSetup,
    /// The log's ground truth, when it has one.
    pub truth: Option<&'a GroundTruth>,
    /// The recording's name in the viewer (e.g. the log's file name).
    pub name: &'a str,
}

/// How to draw.
#[derive(Clone, Debug, Default)]
pub struct DrawOptions {
    /// The observer whose alarm rates the first view shows. Default: the
    /// first observer, neither attacked nor found compromised, to isolate
    /// an attacked robot; without one, the one with the most verdict
    /// transitions (the lowest id on a tie).
    pub observer: Option<String>,
    /// Also draw every pair's residuals `r_ij` (a larger file).
    pub residuals: bool,
    /// Write an `.rrd` without its footer, the manifest of every chunk that
    /// Rerun's file sink holds in memory until the file is finished: the
    /// drawing's memory then stays flat in the log's length (BENCHMARKS.md,
    /// *Memory*), but the viewer cannot read the file at random until
    /// `rerun rrd optimize` adds the manifest. Only for [`Sink::Rrd`].
    pub without_footer: bool,
}

/// What a drawing sent.
#[derive(Clone, Debug)]
pub struct DrawStats {
    /// Where it went, for a message.
    pub sink: String,
    /// The observer the first view shows; empty for a log with no robot
    /// (the first view is then the report).
    pub observer: String,
    /// Entity paths written.
    pub entities: usize,
    /// Temporal rows sent (one row: one entity at one time).
    pub rows: u64,
    /// Size of the `.rrd` file, for [`Sink::Rrd`].
    pub bytes: Option<u64>,
    /// How long drawing took.
    pub elapsed: Duration,
}

/// Why a drawing failed.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error(
        "no Rerun viewer found on PATH (looked for `rerun`); install the matching one with \
         `pip install rerun-sdk==0.36.3`, or write a file with --rrd FILE instead"
    )]
    /// No `rerun` on PATH for `--spawn`.
    ViewerNotFound,
    #[error(
        "the Rerun viewer did not start listening at {url} (no display? its own messages \
         are above; write a file with --rrd FILE and open it with `rerun FILE` where there is one)"
    )]
    /// A spawned viewer did not start listening.
    ViewerDidNotStart {
        /// The viewer's URL.
        url: String,
    },
    /// Nothing listens where `--connect` points.
    #[error("no Rerun viewer is listening at {url} (start one with `rerun`)")]
    NoViewerAt {
        /// The viewer's URL.
        url: String,
    },
    /// `--observer` names no robot of the log.
    #[error("--observer {name}: no such robot in the log (robots: {known})")]
    UnknownObserver {
        /// The name given.
        name: String,
        /// The robots the log has.
        known: String,
    },
    /// A file could not be written.
    #[error("{what}: {source}")]
    Io {
        /// What was being done, and to which file.
        what: String,
        /// What the file system said.
        #[source]
        source: std::io::Error,
    },
    /// The Rerun SDK failed.
    #[error("rerun: {0}")]
    Rerun(#[from] rerun::RecordingStreamError),
    /// The Rerun SDK could not serialise a component.
    #[error("rerun could not serialise a component: {0}")]
    Serialization(#[from] rerun::SerializationError),
    /// The data could not be sent.
    #[error("sending to {sink}: {message}")]
    Flush {
        /// Where the drawing went.
        sink: String,
        /// What went wrong.
        message: String,
    },
    /// The output file could not be put in place.
    #[error(transparent)]
    Output(#[from] meshwatch_ingest::AtomicWriteError),
}

/// Draws `input` into `sink` in one go: [`Drawing`] with every series in
/// the analysis.
///
/// With [`Sink::Rrd`] nothing is displayed and no process is started: the
/// file is written next to its destination under a temporary name and
/// renamed when complete, so a reader never sees half a file. The content is
/// a function of the input: the recording id and the blueprint's ids are
/// derived from it; the SDK adds random chunk and row ids, and wall-clock
/// `log_time`/`log_tick` to the blueprint store's rows.
pub fn draw(
    input: &DrawInput<'_>,
    sink: Sink,
    options: &DrawOptions,
) -> Result<DrawStats, VizError> {
    let drawing = Drawing::new(vec![sink], input.name, options.clone());
    let mut stats = drawing.finish(input)?;
    Ok(stats.remove(0))
}

/// What the pieces of a drawing need of the replay.
pub(crate) struct Ctx<'a> {
    pub setup: &'a DetectorSetup,
    pub robots: &'a RobotTable,
}

/// A drawing in progress, for a log too long to hold its detector series
/// and its robots' tracks: the replay hands over each pair's series a piece
/// at a time ([`Drawing::series`], from `Replay::take_series`), and the
/// map's moving parts up to a time it has passed ([`Drawing::map`], from
/// `Replay::take_tracks`), and they are sent at once; [`Drawing::finish`]
/// draws the rest (the last piece of the map, the map's statics, events,
/// lanes, bounds, the blueprint) from the finished analysis. The recording
/// is the same as [`draw`] of the whole analysis would make, in different
/// chunks.
///
/// The sinks open with the first piece, when the log's start is known; an
/// error (or a drop before `finish`) leaves no file behind.
pub struct Drawing {
    sinks: Vec<Sink>,
    name: String,
    options: DrawOptions,
    started: Instant,
    open: Option<Opened>,
    carry: detectors::Carry,
    map: map::Carry,
    /// Verdicts over time, worked out as far as the map is drawn.
    verdicts: verdicts::Verdicts,
}

struct Opened {
    clock: clock::Clock,
    streams: Vec<(sink::Open, Counts)>,
}

/// What went into one recording.
#[derive(Default)]
pub(crate) struct Counts {
    entities: BTreeSet<String>,
    rows: u64,
}

impl Drawing {
    /// A drawing of the log called `name` into every sink of `sinks`.
    pub fn new(sinks: Vec<Sink>, name: &str, options: DrawOptions) -> Self {
        Drawing {
            sinks,
            name: name.to_string(),
            options,
            started: Instant::now(),
            open: None,
            carry: detectors::Carry::new(),
            map: map::Carry::default(),
            verdicts: verdicts::Verdicts::default(),
        }
    }

    /// The recording's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where it goes, for a message.
    pub fn describe(&self) -> String {
        let sinks: Vec<String> = self.sinks.iter().map(Sink::describe).collect();
        sinks.join(" and ")
    }

    /// Refuses an observer that is not among `robots`, before anything is
    /// replayed or written (`robots` empty: not known yet, nothing checked).
    pub fn check_observer(&self, robots: &[String]) -> Result<(), VizError> {
        match &self.options.observer {
            Some(name) if !robots.is_empty() && !robots.contains(name) => {
                Err(VizError::UnknownObserver {
                    name: name.clone(),
                    known: robots.join(", "),
                })
            }
            _ => Ok(()),
        }
    }

    fn opened(&mut self, robots: &RobotTable, start_ns: u64, dt: f64) -> Result<(), VizError> {
        if self.open.is_some() {
            return Ok(());
        }
        let head = sink::Head {
            name: &self.name,
            start_ns,
            robots: robots.names(),
            footer: !self.options.without_footer,
        };
        let mut streams = Vec::with_capacity(self.sinks.len());
        for s in &self.sinks {
            streams.push((s.open(&head)?, Counts::default()));
        }
        self.open = Some(Opened {
            clock: clock::Clock::new(start_ns, dt),
            streams,
        });
        Ok(())
    }

    /// Waits until every sink has taken in what was sent to it, so that
    /// what waits to be written stays within about a piece: the SDK's file
    /// sink queues up to 1024 chunks, whatever their size, and its writer
    /// (compressing) can fall behind the replay.
    fn catch_up(&self) -> Result<(), VizError> {
        let Some(open) = &self.open else {
            return Ok(());
        };
        for ((stream, _), sink) in open.streams.iter().zip(&self.sinks) {
            stream.rec().flush_blocking().map_err(|e| VizError::Flush {
                sink: sink.describe(),
                message: e.to_string(),
            })?;
        }
        Ok(())
    }

    /// Sends pieces of detector series (each pair's after its pieces sent
    /// before), for a log whose first message was logged at `start_ns`.
    pub fn series(
        &mut self,
        setup: &DetectorSetup,
        robots: &RobotTable,
        start_ns: u64,
        pieces: &[PairSeries],
    ) -> Result<(), VizError> {
        if pieces.is_empty() {
            return Ok(());
        }
        self.catch_up()?;
        self.opened(robots, start_ns, setup.mission.model.dt)?;
        let open = self.open.as_mut().expect("opened above");
        let ctx = Ctx { setup, robots };
        for s in pieces {
            let carry = self.carry.entry((s.observer, s.subject)).or_default();
            let before = carry.clone();
            for (stream, counts) in &mut open.streams {
                *carry = before.clone();
                let mut out = Out {
                    rec: stream.rec(),
                    clock: &open.clock,
                    counts,
                };
                detectors::piece(&mut out, &ctx, carry, s, self.options.residuals)?;
            }
        }
        Ok(())
    }

    /// Draws the map's moving parts (robots, trails, offsets, springs, cut
    /// edges, ranges) at every stamp before `up_to_s`: `tracks` holds the
    /// robots' track points of this piece, by robot id, after those of the
    /// pieces before (`Replay::take_tracks(up_to_s)`), and `transitions` the
    /// replay's transitions so far (`Replay::transitions`), which colour
    /// the map. Send the series up to there first ([`Drawing::series`]):
    /// a pair counts in a robot's overall verdict from its first sample.
    ///
    /// Everything stamped before `up_to_s` must be in: the replay must have
    /// passed it by a margin (`detector.restart_gap`, a few seconds). Drawn
    /// in many pieces, the map is the same as in one.
    pub fn map(
        &mut self,
        setup: &DetectorSetup,
        robots: &RobotTable,
        start_ns: u64,
        transitions: &[Transition],
        tracks: &[RobotTracks],
        up_to_s: f64,
    ) -> Result<(), VizError> {
        self.opened(robots, start_ns, setup.mission.model.dt)?;
        let verdicts = &mut self.verdicts;
        verdicts.update(transitions, first_samples(&self.carry));
        verdicts.settle(robots, up_to_s);
        let open = self.open.as_mut().expect("opened above");
        let ctx = Ctx { setup, robots };
        let before = (open.streams.len() > 1).then(|| self.map.clone());
        for (n, (stream, counts)) in open.streams.iter_mut().enumerate() {
            if let (Some(before), true) = (&before, n > 0) {
                self.map = before.clone();
            }
            let mut out = Out {
                rec: stream.rec(),
                clock: &open.clock,
                counts,
            };
            map::piece(
                &mut out,
                &ctx,
                &mut self.map,
                verdicts,
                tracks,
                up_to_s,
                None,
            )?;
        }
        Ok(())
    }

    /// Draws what is left of `input` (its analysis's series and tracks not
    /// sent yet, and everything else), completes every sink and says what
    /// each got.
    pub fn finish(mut self, input: &DrawInput<'_>) -> Result<Vec<DrawStats>, VizError> {
        let a = input.analysis;
        let observer = choose_observer(input, self.options.observer.as_deref())?;
        self.opened(&a.robots, a.start_ns, input.setup.mission.model.dt)?;
        self.series(input.setup, &a.robots, a.start_ns, &a.series)?;
        let ctx = Ctx {
            setup: input.setup,
            robots: &a.robots,
        };
        let mut verdicts = std::mem::take(&mut self.verdicts);
        // A pair monitored without a series (none recorded) counts from the start.
        let unseen: Vec<_> = a
            .monitored
            .keys()
            .filter(|p| self.carry.get(p).and_then(|c| c.first_sample()).is_none())
            .map(|&p| (p, f64::NEG_INFINITY))
            .collect();
        verdicts.update(&a.transitions, first_samples(&self.carry).chain(unseen));
        verdicts.settle(&a.robots, f64::INFINITY);
        let open = self.open.take().expect("opened above");
        let mut stats = Vec::with_capacity(open.streams.len());
        let streams = open.streams.len();
        for (n, ((stream, mut counts), sink)) in
            open.streams.into_iter().zip(&self.sinks).enumerate()
        {
            let mut out = Out {
                rec: stream.rec(),
                clock: &open.clock,
                counts: &mut counts,
            };
            detectors::finish(&mut out, &ctx, &self.carry, &a.transitions)?;
            let mut map = if n + 1 < streams {
                self.map.clone()
            } else {
                std::mem::take(&mut self.map)
            };
            map::finish(&mut out, &ctx, input, &mut map, &verdicts)?;
            events::draw(&mut out, input)?;
            legend::draw(&mut out, input)?;
            blueprint::send(stream.rec(), input, observer, &stream.id)?;
            let bytes = stream.finish()?;
            stats.push(DrawStats {
                sink: sink.describe(),
                observer: observer.map_or_else(String::new, |o| a.robots.name(o).to_string()),
                entities: counts.entities.len(),
                rows: counts.rows,
                bytes,
                elapsed: self.started.elapsed(),
            });
        }
        Ok(stats)
    }
}

/// Each pair's first sample sent so far.
fn first_samples(carry: &detectors::Carry) -> impl Iterator<Item = ((RobotId, RobotId), f64)> + '_ {
    carry
        .iter()
        .filter_map(|(&pair, c)| c.first_sample().map(|t0| (pair, t0)))
}

/// The observer the first view shows: the one asked for; by default one
/// whose own view tells the story, so never one the analysis found
/// compromised or a model misfit, nor one the ground truth says was
/// attacked (its view is of its true position against honest teammates):
/// of the others, the first to isolate an attacked robot (by the ground
/// truth, or without one a robot that ends compromised), else the one with
/// the most verdict changes; the lowest id on a tie. None when the log has
/// no robot.
fn choose_observer(
    input: &DrawInput<'_>,
    asked: Option<&str>,
) -> Result<Option<RobotId>, VizError> {
    let a = input.analysis;
    if let Some(name) = asked {
        return a
            .robots
            .get(name)
            .map(Some)
            .ok_or_else(|| VizError::UnknownObserver {
                name: name.to_string(),
                known: a.robots.names().join(", "),
            });
    }
    let n = a.robots.len();
    if n == 0 {
        return Ok(None);
    }
    let verdict_of = |r: RobotId| input.report.robots.get(a.robots.name(r)).map(|v| v.verdict);
    let attacked: Vec<bool> = (0..n as RobotId)
        .map(|r| {
            let name = a.robots.name(r);
            input
                .truth
                .is_some_and(|g| g.attacks.iter().any(|w| w.robot == name))
        })
        .collect();
    let discredited = |r: RobotId| {
        attacked[r as usize]
            || matches!(
                verdict_of(r),
                Some(RobotVerdict::Compromised | RobotVerdict::ModelMisfit)
            )
    };
    let eligible: Vec<RobotId> = (0..n as RobotId).filter(|&r| !discredited(r)).collect();
    let candidates: Vec<RobotId> = if eligible.is_empty() {
        (0..n as RobotId).collect()
    } else {
        eligible
    };
    let targets: Vec<bool> = if input.truth.is_some() {
        attacked.clone()
    } else {
        (0..n as RobotId)
            .map(|r| verdict_of(r) == Some(RobotVerdict::Compromised))
            .collect()
    };
    let first_to_isolate = a
        .transitions
        .iter()
        .filter(|t| {
            t.from == Verdict::Trusted
                && t.to.isolated()
                && targets[t.subject as usize]
                && candidates.contains(&t.observer)
        })
        .min_by(|x, y| {
            x.stamp
                .total_cmp(&y.stamp)
                .then(x.observer.cmp(&y.observer))
        });
    if let Some(t) = first_to_isolate {
        return Ok(Some(t.observer));
    }
    let mut counts = vec![0usize; n];
    for t in &a.transitions {
        counts[t.observer as usize] += 1;
    }
    // max_by_key keeps the last maximum; iterate in reverse so the lowest id wins a tie.
    Ok(candidates
        .iter()
        .rev()
        .max_by_key(|&&r| counts[r as usize])
        .copied())
}

/// The recording being written, with counts of what went into it.
pub(crate) struct Out<'a> {
    pub rec: &'a rerun::RecordingStream,
    pub clock: &'a clock::Clock,
    counts: &'a mut Counts,
}

impl Out<'_> {
    /// Sends `columns` for `path` at the stamps `t_s` (seconds from the
    /// log's first message), on all three timelines.
    pub(crate) fn columns(
        &mut self,
        path: &str,
        t_s: &[f64],
        columns: impl IntoIterator<Item = rerun::SerializedComponentColumn>,
    ) -> Result<(), VizError> {
        if t_s.is_empty() {
            return Ok(());
        }
        self.rec
            .send_columns(path, self.clock.columns(t_s), columns)?;
        self.counts.rows += t_s.len() as u64;
        if !self.counts.entities.contains(path) {
            self.counts.entities.insert(path.to_string());
        }
        Ok(())
    }

    /// Logs static data (styling, the map).
    pub(crate) fn fixed(
        &mut self,
        path: &str,
        what: &impl rerun::AsComponents,
    ) -> Result<(), VizError> {
        self.rec.log_static(path, what)?;
        if !self.counts.entities.contains(path) {
            self.counts.entities.insert(path.to_string());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshwatch_analyze::{AttackWindow, Evidence, MessageUse, ReportInput, Transition, Verdict};
    use meshwatch_analyze::{Profile, Replay, ReplayOptions, RobotTable};
    use std::sync::Arc;

    /// `(observer, subject, stamp, to)` per transition, from trusted; a
    /// final verdict per pair as the last transition left it.
    fn analysis(names: &[&str], transitions: &[(RobotId, RobotId, f64, Verdict)]) -> Analysis {
        let setup = Arc::new(DetectorSetup::new(&Default::default()));
        let mut a = Replay::new(
            setup,
            Profile::Received,
            RobotTable::new(names),
            0,
            ReplayOptions::default(),
        )
        .finish();
        a.transitions = transitions
            .iter()
            .map(|&(observer, subject, stamp, to)| Transition {
                stamp,
                observer,
                subject,
                from: Verdict::Trusted,
                to,
                evidence: Evidence::NonFinite,
            })
            .collect();
        for &(observer, subject, _, to) in transitions {
            a.final_verdicts.insert((observer, subject), to);
        }
        a
    }

    fn choose(
        a: &Analysis,
        truth: Option<&GroundTruth>,
        asked: Option<&str>,
    ) -> Result<Option<RobotId>, VizError> {
        let setup = DetectorSetup::new(&Default::default());
        let unread = MessageUse::default();
        let report = Report::build(
            a,
            &setup,
            ReportInput {
                logs: vec![],
                read: 0,
                unread: &unread,
                truth,
                timing_fit: None,
                noise_fit: None,
            },
        );
        let input = DrawInput {
            analysis: a,
            report: &report,
            setup: &setup,
            truth,
            name: "test",
        };
        choose_observer(&input, asked)
    }

    fn attack_on(robot: &str) -> GroundTruth {
        GroundTruth {
            robots: vec![],
            attacks: vec![AttackWindow {
                robot: robot.into(),
                kind: "drift".into(),
                start_s: 0.0,
                end_s: None,
                receivers: Vec::new(),
            }],
            objects: vec![],
            discoveries: vec![],
            tasks: vec![],
        }
    }

    #[test]
    fn without_an_attack_the_default_observer_has_the_most_events_lowest_id_on_a_tie() {
        let s = Verdict::Suspect;
        let a = analysis(
            &["robot1", "robot2", "robot3"],
            &[
                (2, 0, 1.0, s),
                (2, 1, 1.0, s),
                (1, 0, 1.0, s),
                (1, 2, 1.0, s),
            ],
        );
        assert_eq!(choose(&a, None, None).unwrap(), Some(1));
        let a = analysis(
            &["robot1", "robot2", "robot3"],
            &[(2, 0, 1.0, s), (2, 1, 1.0, s), (1, 0, 1.0, s)],
        );
        assert_eq!(choose(&a, None, None).unwrap(), Some(2));
    }

    #[test]
    fn the_default_observer_is_the_first_to_isolate_the_attacked_robot_never_the_attacked_one() {
        // robot4 (id 3) is attacked: it turns on everyone (its own view), the
        // most events. robot3 (id 2) isolates it first; robot1 a little later.
        let (s, c) = (Verdict::Suspect, Verdict::Compromised);
        let names = ["robot1", "robot2", "robot3", "robot4"];
        let t = [
            (3, 0, 5.0, s),
            (3, 1, 5.0, s),
            (3, 2, 5.0, s),
            (2, 3, 11.2, c),
            (0, 3, 11.3, c),
            (1, 3, 11.3, c),
        ];
        let a = analysis(&names, &t);
        let truth = attack_on("robot4");
        assert_eq!(choose(&a, Some(&truth), None).unwrap(), Some(2));
        // Without ground truth, the robot the analysis found compromised is
        // the one to have isolated, and is never the observer itself.
        assert_eq!(choose(&a, None, None).unwrap(), Some(2));
        // Asked for, the attacked robot's view is shown.
        assert_eq!(choose(&a, Some(&truth), Some("robot4")).unwrap(), Some(3));
    }

    #[test]
    fn a_log_without_robots_has_no_observer() {
        let a = analysis(&[], &[]);
        assert_eq!(choose(&a, None, None).unwrap(), None);
    }

    #[test]
    fn an_unknown_observer_names_the_robots_there_are() {
        let a = analysis(&["robot1", "robot2"], &[]);
        let e = choose(&a, None, Some("robot9")).unwrap_err().to_string();
        assert!(e.contains("robot9") && e.contains("robot1, robot2"), "{e}");
    }
}
