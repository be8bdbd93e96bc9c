//! Every fleet convention of the simulator (issue 12), with and without a
//! lossy radio, written as MCAP and analysed the way `meshwatch analyze`
//! does with `model.timing = auto`: the timing rule is found from the log by
//! [`TimingProbe`], then the log is replayed under it.
//!
//! The run is paper_sim_n10's first 60 s without its object (so that no
//! honest vehicle goes on a task): drift attacks on robot4 from 15 s and on
//! robot8 from 20 s. Each case checks that
//! - the probe decided, and on the convention's rule (or its twin, which
//!   picks the same broadcasts on such a log: see `probe::choose`);
//! - every honest observer that heard an attacked robot for 20 s of its
//!   attack holds it isolated (suspect or compromised) at the end, and the
//!   first isolation came within 10 s of the attack;
//! - no honest robot left trusted in an honest observer's view (an attacked
//!   observer sees its teammates through its own falsified broadcasts: its
//!   view is left out);
//! - the replay reproduces every on-board status (fidelity).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::Timing;
use meshwatch_analyze::TopicRole;
use meshwatch_analyze::Verdict;
use meshwatch_analyze::{
    Analysis, LogEvent, OwnedEvent, Profile, Replay, ReplayOptions, RobotTable,
};
use meshwatch_analyze::{TimingFit, TimingProbe};
use meshwatch_ingest::{Format, Message, OpenOptions};
use meshwatch_sim::write_log;
use meshwatch_sim::{Convention, Phases, Scenario};
use meshwatch_sim::{Run, SimOptions};

fn event<'a>(role: Option<&'a TopicRole>, message: &'a Message) -> Option<LogEvent<'a>> {
    Some(match (role, message) {
        (Some(TopicRole::Received(x)), Message::Broadcast(m)) => {
            LogEvent::Received { robot: x, msg: m }
        }
        (Some(TopicRole::Odometry(x)), Message::Odometry(m)) => {
            LogEvent::Odometry { robot: x, msg: m }
        }
        (Some(TopicRole::GroundTruth(x)), Message::Pose(m)) => {
            LogEvent::GroundTruth { robot: x, msg: m }
        }
        (Some(TopicRole::Status(x)), Message::Status(m)) => LogEvent::Status { robot: x, msg: m },
        _ => return None,
    })
}

/// Feeds every record of `log` to `push` until it returns false.
fn each_event(log: &Path, mut push: impl FnMut(u64, LogEvent<'_>) -> bool) {
    let mut reader = meshwatch_ingest::open_many(&[log], &OpenOptions::default()).unwrap();
    let mut roles: BTreeMap<String, Option<TopicRole>> = BTreeMap::new();
    for rec in &mut reader {
        let rec = rec.unwrap();
        let role = roles
            .entry(rec.topic.to_string())
            .or_insert_with(|| TopicRole::classify(&rec.topic));
        if let Some(ev) = event(role.as_ref(), &rec.message) {
            if !push(rec.log_time_ns, ev) {
                break;
            }
        }
    }
}

/// What a log shows, analysed.
struct Analysed {
    fit: TimingFit,
    analysis: Analysis,
    /// Per (receiver, sender), the broadcasts received by log time, s from
    /// the first message.
    heard: BTreeMap<(String, String), Vec<f64>>,
}

/// The log analysed as `meshwatch analyze` does, with `model.timing = auto`.
fn analyse(log: &Path) -> Analysed {
    let reader = meshwatch_ingest::open_many(&[log], &OpenOptions::default()).unwrap();
    let embedded = reader
        .metadata()
        .get("meshwatch")
        .and_then(|m| m.get("mission"))
        .cloned();
    let mission = Mission::layered(embedded.as_deref(), None, &[]).unwrap();
    assert!(
        mission.model.timing.rule().is_none(),
        "the log's mission leaves the timing to be found"
    );
    let names: Vec<String> = reader
        .topics()
        .iter()
        .filter_map(|t| TopicRole::classify(&t.topic))
        .map(|r| r.robot().to_string())
        .collect();
    drop(reader);
    let mut setup = DetectorSetup::new(&mission);
    let robots = RobotTable::new(&names);
    // The simulator stamps on the log's clock (a log time is its stamp plus
    // a latency of a few ms): no clock to map, and no transform.
    let options = ReplayOptions::default();
    let mut probe: Option<TimingProbe> = None;
    each_event(log, |t, ev| {
        probe
            .get_or_insert_with(|| {
                // A replay per rule: the rules formed apart, as the
                // reference the one that forms them together must equal.
                TimingProbe::new(
                    &setup,
                    Profile::Received,
                    &robots,
                    t,
                    &options,
                    (&Timing::ALL, Timing::ALL.len()),
                )
            })
            .push(ev, t)
    });
    let (fit, spread) = probe.expect("a log with messages").finish();
    // The same opening in batches, its rules formed in two replays on two
    // threads (`analyze`'s default on two cores: every rule but the first
    // formed beside another's, `ReplayOptions::also_under`) and each
    // received broadcast's names resolved once for all of them: the same
    // fit and spread as a replay per rule, one record at a time.
    let mut owned = Vec::new();
    each_event(log, |t, ev| {
        let robot: Arc<str> = match ev {
            LogEvent::Received { robot, .. }
            | LogEvent::Odometry { robot, .. }
            | LogEvent::GroundTruth { robot, .. }
            | LogEvent::Status { robot, .. } => robot.into(),
            LogEvent::Transforms { namespace, .. } => namespace.into(),
        };
        owned.push((OwnedEvent::from_event(&ev, &robot), t));
        true
    });
    let events: Vec<(LogEvent<'_>, u64)> = owned
        .iter()
        .filter_map(|(e, t)| Some((e.event()?, *t)))
        .collect();
    let mut batched = TimingProbe::new(
        &setup,
        Profile::Received,
        &robots,
        events[0].1,
        &options,
        (&Timing::ALL, 2),
    );
    for chunk in events.chunks(777) {
        if !batched.push_all(chunk, true) {
            break;
        }
    }
    let (batched_fit, batched_spread) = batched.finish();
    assert_eq!(
        batched_fit,
        fit,
        "{}: the threaded probe's fit",
        log.display()
    );
    assert_eq!(
        batched_spread,
        spread,
        "{}: the threaded probe's spread",
        log.display()
    );
    setup.timing = fit.chosen;
    let setup = Arc::new(setup);
    let mut replay: Option<Replay> = None;
    let mut heard: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut first = None;
    each_event(log, |t, ev| {
        let t0 = *first.get_or_insert(t);
        if let LogEvent::Received { robot, msg } = ev {
            heard
                .entry((robot.to_string(), msg.sender.clone()))
                .or_default()
                .push((t - t0) as f64 / 1e9);
        }
        replay
            .get_or_insert_with(|| {
                Replay::new(
                    Arc::clone(&setup),
                    Profile::Received,
                    robots.clone(),
                    t,
                    ReplayOptions::default(),
                )
            })
            .push_at(ev, t);
        true
    });
    Analysed {
        fit,
        analysis: replay.expect("a log with messages").finish(),
        heard,
    }
}

/// paper_sim_n10's first 60 s, without its object.
fn scenario() -> Scenario {
    let mut s = Scenario::load("paper_sim_n10").unwrap();
    s.objects.clear();
    s.meta.duration = 60.0;
    s
}

fn temp_log(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "meshwatch-sim-conventions-{}-{tag}.mcap",
        std::process::id()
    ))
}

/// The rule `chosen` picks the same broadcasts as `expected` on this log.
fn equivalent(expected: Timing, chosen: Timing, fit: &TimingFit, loss: f64) -> bool {
    if expected == chosen {
        return true;
    }
    let pair = |a, b| (expected, chosen) == (a, b) || (expected, chosen) == (b, a);
    if fit.coinciding_stamps {
        // Without losses the latest broadcast before is the one a step before.
        loss == 0.0 && pair(Timing::LatestBefore, Timing::OneStepLate)
    } else {
        // No two stamps coincide: the same step is the latest before.
        pair(Timing::SameStep, Timing::LatestBefore)
    }
}

/// One case: simulate, write, analyse, check. Returns a line for the table.
fn check(tag: &str, options: SimOptions) -> String {
    let scenario = scenario();
    let log = temp_log(tag);
    let (run, _) = write_log(&scenario, &options, &log, Format::Mcap).unwrap();
    let Analysed {
        fit,
        analysis,
        heard,
    } = analyse(&log);
    std::fs::remove_file(&log).ok();
    let expected = run.scenario.fleet.rule();
    let loss = run.scenario.meta.packet_loss;
    let line = summary(tag, &run, &fit, &analysis);
    eprintln!("{line}");

    assert!(fit.decided, "{tag}: the probe did not decide: {fit:?}");
    assert!(
        equivalent(expected, fit.chosen, &fit, loss),
        "{tag}: the probe chose {:?} for a fleet that follows {:?}: {fit:?}",
        fit.chosen,
        expected
    );

    let id = |name: &str| analysis.robots.get(name).expect("a robot of the run");
    let attacked: BTreeSet<u16> = run.truth.attacks.iter().map(|a| id(&a.robot)).collect();
    for a in &run.truth.attacks {
        let j = id(&a.robot);
        // The honest robots that heard it for 20 s of its attack.
        let watchers: Vec<u16> = heard
            .iter()
            .filter(|((_, sender), _)| *sender == a.robot)
            .filter(|(_, times)| {
                times.iter().filter(|&&t| t >= a.start_s).count() as f64 * run.mission.model.dt
                    >= 20.0
            })
            .map(|((receiver, _), _)| id(receiver))
            .filter(|i| !attacked.contains(i))
            .collect();
        assert!(watchers.len() >= 3, "{tag}: {} was hardly heard", a.robot);
        for i in &watchers {
            let v = analysis.final_verdicts.get(&(*i, j));
            assert!(
                v.is_some_and(|v| v.isolated()),
                "{tag}: {} ends with {} {v:?}",
                analysis.robots.name(*i),
                a.robot
            );
        }
        let first = analysis
            .transitions
            .iter()
            .filter(|t| t.subject == j && t.to.isolated() && t.stamp >= a.start_s)
            .map(|t| t.stamp)
            .fold(f64::INFINITY, f64::min);
        assert!(
            first - a.start_s <= 10.0,
            "{tag}: {} isolated {:.1} s after its attack",
            a.robot,
            first - a.start_s
        );
    }
    let false_isolations: Vec<String> = analysis
        .transitions
        .iter()
        .filter(|t| {
            t.from == Verdict::Trusted
                && !attacked.contains(&t.subject)
                && !attacked.contains(&t.observer)
        })
        .map(|t| {
            format!(
                "{} -> {} {:?} at {:.1} s",
                analysis.robots.name(t.observer),
                analysis.robots.name(t.subject),
                t.to,
                t.stamp
            )
        })
        .collect();
    assert!(
        false_isolations.is_empty(),
        "{tag}: honest robots left trusted: {false_isolations:?}"
    );
    assert!(analysis.status_compared > 0, "{tag}: no status compared");
    assert!(
        analysis.disagreements.is_empty(),
        "{tag}: {} of {} on-board statuses not reproduced, first {:?}",
        analysis.disagreements.len(),
        analysis.status_compared,
        analysis.disagreements.first()
    );
    line
}

/// A line of the table: the rule found, the detection delays, the false
/// isolations (counted over every observer, attacked ones too), fidelity.
fn summary(tag: &str, run: &Run, fit: &TimingFit, analysis: &Analysis) -> String {
    let id = |name: &str| analysis.robots.get(name).expect("a robot of the run");
    let attacked: BTreeSet<u16> = run.truth.attacks.iter().map(|a| id(&a.robot)).collect();
    let delays: Vec<String> = run
        .truth
        .attacks
        .iter()
        .map(|a| {
            let j = id(&a.robot);
            let first = analysis
                .transitions
                .iter()
                .filter(|t| t.subject == j && t.to.isolated() && t.stamp >= a.start_s)
                .map(|t| t.stamp)
                .fold(f64::INFINITY, f64::min);
            format!("{} {:.1} s", a.robot, first - a.start_s)
        })
        .collect();
    let honest_view = analysis
        .transitions
        .iter()
        .filter(|t| t.from == Verdict::Trusted && !attacked.contains(&t.subject))
        .filter(|t| !attacked.contains(&t.observer))
        .count();
    let attacked_view = analysis
        .transitions
        .iter()
        .filter(|t| t.from == Verdict::Trusted && !attacked.contains(&t.subject))
        .filter(|t| attacked.contains(&t.observer))
        .count();
    let best = fit
        .candidates
        .iter()
        .map(|c| format!("{}={:.2}", c.rule.as_str(), c.sign_imbalance))
        .collect::<Vec<_>>()
        .join(" ");
    format!(
        "| {tag} | {} | {} ({}) | {} | {} honest view, {} attacked observers' view | {}/{} |",
        run.scenario.fleet.rule().as_str(),
        fit.chosen.as_str(),
        best,
        delays.join(", "),
        honest_view,
        attacked_view,
        analysis.disagreements.len(),
        analysis.status_compared
    )
}

fn options(timing: Convention, loss: f64) -> SimOptions {
    SimOptions {
        timing: Some(timing),
        packet_loss: Some(loss),
        ..SimOptions::default()
    }
}

#[test]
fn sync() {
    check("sync", options(Convention::Sync, 0.0));
}

#[test]
fn sync_lossy() {
    check("sync_lossy", options(Convention::Sync, 0.05));
}

#[test]
fn async_spread() {
    check("async_spread", options(Convention::Async, 0.0));
}

#[test]
fn async_spread_lossy() {
    check("async_spread_lossy", options(Convention::Async, 0.05));
}

/// Random phases, every tick jittered by up to 10 ms.
fn random_jitter(loss: f64) -> SimOptions {
    SimOptions {
        phases: Some(Phases::Random),
        jitter_ms: Some(10.0),
        ..options(Convention::Async, loss)
    }
}

#[test]
fn async_random_jitter() {
    check("async_random_jitter", random_jitter(0.0));
}

#[test]
fn async_random_jitter_lossy() {
    check("async_random_jitter_lossy", random_jitter(0.05));
}

#[test]
fn latency_one_step() {
    check("latency_1", options(Convention::Latency, 0.0));
}

#[test]
fn latency_one_step_lossy() {
    check("latency_1_lossy", options(Convention::Latency, 0.05));
}

#[test]
fn latency_three_steps() {
    let o = SimOptions {
        latency_steps: Some(3),
        ..options(Convention::Latency, 0.0)
    };
    check("latency_3", o);
}

#[test]
fn latency_three_steps_lossy() {
    let o = SimOptions {
        latency_steps: Some(3),
        ..options(Convention::Latency, 0.05)
    };
    check("latency_3_lossy", o);
}
