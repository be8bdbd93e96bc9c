//! Scripted runs for the tests of the verdict state machine (rust-analyzer's
//! style: data in, expectation out). A few lines of broadcasts, each with
//! the signs its residuals must have, are fed to [`Observer`]s directly and,
//! as log records, to a [`Replay`]; [`check`] asserts that both make exactly
//! the expected transitions.
//!
//! A script has one line per run of events (`#` starts a comment):
//!
//! ```text
//! set detector.recovery=5    a mission override (before the first event)
//! j>i ++-- x12               12 broadcasts of j that i receives, one period
//!                            apart, the residual of each element (px py vx
//!                            vy) of the sign given: with several patterns
//!                            (`++++,----`) the broadcasts cycle through them
//! j>i,h +-+- x3              broadcasts that i and h both receive
//! j>i nan                    a broadcast with a NaN position
//! i tick x5                  5 periods of i's own odometry (its clock)
//! wait 1.5                   1.5 s of silence
//! ```
//!
//! Each event comes one period (`model.dt`) after the one before; `wait`
//! adds to that. A sender's broadcast is its previous one carried forward by
//! the prediction an observer makes of it (eq:neighbor_predict: it has no
//! neighbours and no obstacles, so its control is the goal spring and the
//! damping), plus 1 mm (or mm/s) with the sign asked for, so the residual an
//! observer forms (eq:prediction_residual) has exactly that sign.
//!
//! An expected transition is one line, `STAMP OBSERVER SUBJECT FROM->TO WHY`
//! (`2.3 i j trusted->suspect alarm_rate px+`), the stamp to 0.1 s, `WHY` the
//! evidence: `alarm_rate` with the element and sign, `non_finite`,
//! `signature`, `no_signature`, `consistent` or `lost_contact`.

use std::fmt::Write;
use std::sync::Arc;

use crate::mission::Mission;
use crate::model::dynamics::DoubleIntegrator;
use crate::model::springs::primary_control;
use crate::model::{State, Vec2};
use crate::observer::{Evidence, Observer, Packet, RobotId, Transition};
use crate::replay::{Analysis, LogEvent, Profile, Replay, ReplayOptions, RobotTable};
use crate::schema::{Broadcast, Header, Odometry, Pose, Time};
use crate::setup::DetectorSetup;

/// A small mission, so that scripts stay short: `ell = 10` moves the alarm
/// rates within tens of samples, the paper's bounds at `alpha = 0.05` are
/// crossed by a run of like signs (`A+ -> 1/3`) and not by alternating ones
/// (no alarms: `A -> 0`, above the lower bound, which is 0), and the
/// signature is decided after 5 samples. The switch rate's variance is
/// huge, so its bounds hold every `H_hat`: a suspect shows the signature.
pub(crate) const MISSION: &str = "
    set detector.tau=3
    set detector.ell=10
    set detector.bounds=paper
    set detector.alpha=0.05
    set detector.recovery=5
    set signature.ell=10
    set signature.window=5
    set signature.switch_rate=0.5
    set signature.switch_variance=1.0
";

/// Added after [`MISSION`] (a later `set` wins): bounds on the switch rate
/// so narrow that no `H_hat` is inside them at the end of the window, so a
/// suspect ends compromised.
pub(crate) const NO_SIGNATURE: &str = "set signature.switch_variance=1e-12";

/// The size of a scripted residual, m or m/s: far above rounding, far below
/// anything that would move the mesh.
const NUDGE: f64 = 1e-3;

/// Runs `script` through observers and through a replay, and asserts that
/// both make the transitions `expect` lists.
#[track_caller]
pub(crate) fn check(script: &str, expect: &str) {
    let run = Run::parse(script);
    let expect = normalise(expect);
    let direct = render(&run.robots, &run.through_observers());
    assert_eq!(direct, expect, "the observers' transitions:\n{direct}");
    let replayed = render(&run.robots, &run.through_replay());
    assert_eq!(replayed, expect, "the replay's transitions:\n{replayed}");
}

/// The replay's analysis of `script`, and the setup it ran under: for the
/// tests of what is made of an analysis (the report).
pub(crate) fn replayed(script: &str) -> (Analysis, Arc<DetectorSetup>) {
    let run = Run::parse(script);
    (run.replay().finish(), run.setup)
}

/// One scripted event, in log order.
#[derive(Clone, Debug)]
enum Event {
    /// `sender`'s broadcast, as each of `receivers` gets it.
    Broadcast {
        ns: i64,
        sender: String,
        receivers: Vec<String>,
        state: State,
    },
    /// `robot`'s own odometry: its clock, and its own broadcast.
    Tick {
        ns: i64,
        robot: String,
        state: State,
    },
}

/// A parsed script: the mission, the robots and the events.
struct Run {
    setup: Arc<DetectorSetup>,
    robots: RobotTable,
    events: Vec<Event>,
}

impl Run {
    fn parse(script: &str) -> Run {
        let lines: Vec<&str> = script
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .collect();
        let mut mission = Mission::default();
        for l in &lines {
            if let Some(assignment) = l.strip_prefix("set ") {
                mission
                    .set(assignment.trim())
                    .unwrap_or_else(|e| panic!("script line `{l}`: {e}"));
            }
        }
        let setup = Arc::new(DetectorSetup::new(&mission));
        let dt_ns = (mission.model.dt * 1e9).round() as i64;
        let mut names: Vec<String> = Vec::new();
        let mut senders: Vec<(String, State, f64)> = Vec::new();
        let mut events = Vec::new();
        let mut ns = 0i64;
        for l in lines.iter().filter(|l| !l.starts_with("set ")) {
            let words: Vec<&str> = l.split_whitespace().collect();
            let times = match words.last().and_then(|w| w.strip_prefix('x')) {
                Some(n) => n
                    .parse::<usize>()
                    .unwrap_or_else(|_| panic!("script line `{l}`: xN is a count")),
                None => 1,
            };
            match words.as_slice() {
                ["wait", seconds] => {
                    let s: f64 = seconds
                        .parse()
                        .unwrap_or_else(|_| panic!("script line `{l}`: wait SECONDS"));
                    ns += (s * 1e9).round() as i64;
                }
                [robot, "tick", ..] => {
                    add_name(&mut names, robot);
                    for _ in 0..times {
                        ns += dt_ns;
                        events.push(Event::Tick {
                            ns,
                            robot: robot.to_string(),
                            state: State::new(0.0, 5.0, 0.0, 0.0),
                        });
                    }
                }
                [route, what, ..] => {
                    let (sender, receivers) = route
                        .split_once('>')
                        .unwrap_or_else(|| panic!("script line `{l}`: SENDER>RECEIVER[,...]"));
                    add_name(&mut names, sender);
                    let receivers: Vec<String> = receivers.split(',').map(String::from).collect();
                    for r in &receivers {
                        add_name(&mut names, r);
                    }
                    let patterns: Vec<&str> = what.split(',').collect();
                    for k in 0..times {
                        ns += dt_ns;
                        let stamp = ns as f64 / 1e9;
                        let state = match senders.iter_mut().find(|s| s.0 == *sender) {
                            Some((_, last, last_stamp)) => {
                                let state = next_state(
                                    &setup,
                                    last,
                                    stamp - *last_stamp,
                                    patterns[k % patterns.len()],
                                    l,
                                );
                                if state.iter().all(|v| v.is_finite()) {
                                    (*last, *last_stamp) = (state, stamp);
                                }
                                state
                            }
                            None => {
                                let x = 3.0 * senders.len() as f64;
                                let state = State::new(x, 0.0, 0.2, 0.0);
                                senders.push((sender.to_string(), state, stamp));
                                state
                            }
                        };
                        events.push(Event::Broadcast {
                            ns,
                            sender: sender.to_string(),
                            receivers: receivers.clone(),
                            state,
                        });
                    }
                }
                _ => panic!("script line `{l}` is not an event"),
            }
        }
        Run {
            setup,
            robots: RobotTable::new(&names),
            events,
        }
    }

    fn id(&self, name: &str) -> RobotId {
        self.robots
            .get(name)
            .expect("every scripted robot is in the table")
    }

    /// The events fed to one [`Observer`] per robot.
    fn through_observers(&self) -> Vec<Transition> {
        let mut observers: Vec<Observer> = (0..self.robots.len())
            .map(|i| Observer::new(i as RobotId, Arc::clone(&self.setup)))
            .collect();
        let mut transitions: Vec<Transition> = Vec::new();
        for e in &self.events {
            match e {
                Event::Broadcast {
                    ns,
                    sender,
                    receivers,
                    state,
                } => {
                    let packet = Packet {
                        sender: self.id(sender),
                        stamp: *ns as f64 / 1e9,
                        state: *state,
                        ..Packet::default()
                    };
                    for r in receivers {
                        observers[self.id(r) as usize].receive(&packet, &mut transitions);
                    }
                }
                Event::Tick { ns, robot, state } => {
                    let id = self.id(robot);
                    let stamp = *ns as f64 / 1e9;
                    observers[id as usize].tick(stamp, &mut transitions);
                    observers[id as usize].own(&Packet {
                        sender: id,
                        stamp,
                        state: *state,
                        ..Packet::default()
                    });
                }
            }
        }
        transitions
    }

    /// The transitions of [`Run::replay`].
    fn through_replay(&self) -> Vec<Transition> {
        self.replay().finish().transitions
    }

    /// The same events as log records (`/<r>/received`, `/<r>/odom`),
    /// through a [`Replay`] of the received profile.
    fn replay(&self) -> Replay {
        let mut replay = Replay::new(
            Arc::clone(&self.setup),
            Profile::Received,
            self.robots.clone(),
            0,
            ReplayOptions::default(),
        );
        for e in &self.events {
            match e {
                Event::Broadcast {
                    ns,
                    sender,
                    receivers,
                    state,
                } => {
                    for r in receivers {
                        let msg = Broadcast {
                            header: header(*ns),
                            sender: sender.clone(),
                            receiver: r.clone(),
                            position: [state[0], state[1], 0.0],
                            velocity: [state[2], state[3], 0.0],
                            obstacles: Vec::new(),
                            neighbors: Vec::new(),
                        };
                        replay.push(LogEvent::Received {
                            robot: r,
                            msg: &msg,
                        });
                    }
                }
                Event::Tick { ns, robot, state } => {
                    let msg = Odometry {
                        header: header(*ns),
                        pose: Pose::planar(state[0], state[1], 0.0),
                        twist_linear: [state[2], state[3], 0.0],
                        ..Odometry::default()
                    };
                    replay.push(LogEvent::Odometry { robot, msg: &msg });
                }
            }
        }
        replay
    }
}

fn add_name(names: &mut Vec<String>, name: &str) {
    if !names.iter().any(|n| n == name) {
        names.push(name.to_string());
    }
}

fn header(ns: i64) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: "world".into(),
    }
}

/// `last` carried forward `dt` s as an observer predicts it, nudged by the
/// signs of `pattern` (`+`, `-` per element), or NaN for `nan`.
fn next_state(setup: &DetectorSetup, last: &State, dt: f64, pattern: &str, line: &str) -> State {
    let u = primary_control(
        &setup.mission.model,
        Vec2::new(last[0], last[1]),
        Vec2::new(last[2], last[3]),
        std::iter::empty(),
        std::iter::empty(),
    );
    // The same branch as the observer's, so that the prediction is the
    // observer's to the bit.
    let predicted = if (dt - setup.dynamics.dt).abs() < 1e-9 {
        setup.dynamics.step(last, &u)
    } else {
        DoubleIntegrator::new(dt).step(last, &u)
    };
    if pattern == "nan" {
        return State::new(f64::NAN, predicted[1], predicted[2], predicted[3]);
    }
    let signs: Vec<f64> = pattern
        .chars()
        .map(|c| match c {
            '+' => 1.0,
            '-' => -1.0,
            _ => panic!("script line `{line}`: a pattern is four of + and -, or nan"),
        })
        .collect();
    assert_eq!(
        signs.len(),
        4,
        "script line `{line}`: one sign per element px py vx vy"
    );
    predicted + State::new(signs[0], signs[1], signs[2], signs[3]) * NUDGE
}

/// Transitions as the expectation writes them.
fn render(robots: &RobotTable, transitions: &[Transition]) -> String {
    let mut out = String::new();
    for t in transitions {
        let why = match &t.evidence {
            Evidence::AlarmRate { element, sign, .. } => format!("alarm_rate {element}{sign}"),
            Evidence::NonFinite => "non_finite".into(),
            Evidence::Signature { .. } => "signature".into(),
            Evidence::NoSignature { .. } => "no_signature".into(),
            Evidence::Consistent { .. } => "consistent".into(),
            Evidence::LostContact { .. } => "lost_contact".into(),
            Evidence::TaskOverdue { .. } => "task_overdue".into(),
        };
        let _ = writeln!(
            out,
            "{:.1} {} {} {}->{} {why}",
            t.stamp,
            robots.name(t.observer),
            robots.name(t.subject),
            t.from.as_str(),
            t.to.as_str()
        );
    }
    out
}

fn normalise(expect: &str) -> String {
    expect
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|l| !l.is_empty())
        .map(|l| l + "\n")
        .collect()
}
