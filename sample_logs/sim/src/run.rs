//! The simulator: the paper's multi-vehicle run (section IV-A), each vehicle
//! with its Kalman filter, its broadcasts, and the detector core on board.
//!
//! How the vehicles tick and which of their teammates' broadcasts a control
//! uses is the scenario's `[fleet]` convention ([`Convention`]):
//!
//! - **sync** (the paper, eq:neighbor_set and eq:neighbor_predict; default):
//!   at step `k` every vehicle has its estimate `x_hat_i(k)`; every broadcast
//!   of step `k` is delivered (within `delta_c`, subject to loss and the
//!   man-in-the-middle); then each vehicle computes its neighbour set
//!   `S_i(k)` and its control `u_i(k)` from its own estimate and the step-`k`
//!   broadcasts it holds. Its broadcast is `(x_hat_i(k), obstacles, S_i(k))`
//!   stamped `t_k`, and that is what its teammates' detectors are fed.
//! - **latency** (`latency_steps = L`): the same stamps, but the control at
//!   step `k` uses the broadcasts of step `k - L`.
//! - **async**: vehicle `i` ticks at `k dt + phi_i` (plus jitter); at its
//!   tick it updates its filter over the time since its last tick, computes
//!   `S_i` and `u_i` from each teammate's latest broadcast stamped before its
//!   tick, and broadcasts, stamped with its tick. A broadcast reaches the
//!   others [`Timings::transmit_ns`] after its stamp (a tenth of a
//!   millisecond at 10 Hz).
//!
//! With every convention a vehicle keeps the latest broadcast it received
//! from each teammate, as a ROS node with a latest-message cache does: when a
//! broadcast is lost (`packet_loss`) its control uses the one before, while it
//! is at most `fleet.max_age` old. The vehicles a vehicle does not trust
//! (`R_i`) are left out of its neighbour set; `R_i` is what its detectors
//! hold when it computes its control (under sync and latency: after the
//! broadcasts of the step before; the step's own broadcasts are fed to the
//! detectors once every control of the step is computed, since they carry
//! the neighbour sets). The true state moves with `u_i` plus process noise,
//! and the Kalman filter corrects the estimate with a noisy position
//! measurement. On a task, a vehicle uses the hidden model
//! (eq:signature_spring_force) instead of the primary one (eq:spring_force).
//!
//! The on-board detectors use the convention's timing rule
//! ([`FleetSpec::rule`]); the mission embedded in the log keeps the
//! scenario's `model.timing` (default `auto`), so a replay has to find it.
//!
//! Deterministic for a given scenario and seed.
//!
//! This module is the run's interface and its set-up: the options, what a
//! [`Recorder`] is handed, the run prepared from the scenario, and
//! [`simulate`]. One vehicle (its cache, control, detectors and physics),
//! the world the vehicles share and the man-in-the-middle on their
//! broadcasts are [`vehicle`]'s; how the vehicles tick under each
//! convention, stepped or on an event queue, is [`schedule`]'s.

mod schedule;
mod vehicle;

use std::sync::Arc;

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::Mode;
use meshwatch_analyze::NoiseSampler;
use meshwatch_analyze::{AttackWindow, GroundTruth, ObjectTruth};
use meshwatch_analyze::{Autonomy, Observer, Packet, RobotId, Transition};
use meshwatch_analyze::{State, Vec2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scenario::{Convention, FleetSpec, Phases};
use crate::scenario::{Scenario, ScenarioError};

use schedule::{run_async, run_stepped};
use vehicle::{Cache, Vehicle, World};

/// Overrides of `meshwatch simulate`.
#[derive(Clone, Debug, Default)]
pub struct SimOptions {
    /// The noise seed (default: the scenario's).
    pub seed: Option<u64>,
    /// The simulated duration, s (default: the scenario's).
    pub duration: Option<f64>,
    /// The number of robots: the scenario's first N, or more on a grid.
    pub robots: Option<usize>,
    /// Broadcast and control rate, Hz (sets `model.dt`).
    pub rate: Option<f64>,
    /// `fleet.timing`.
    pub timing: Option<Convention>,
    /// `fleet.latency_steps`.
    pub latency_steps: Option<u32>,
    /// `fleet.phases`.
    pub phases: Option<Phases>,
    /// `fleet.jitter_ms`.
    pub jitter_ms: Option<f64>,
    /// `scenario.packet_loss`.
    pub packet_loss: Option<f64>,
}

impl SimOptions {
    /// The scenario with these options applied, checked.
    pub fn apply(&self, scenario: &Scenario) -> Result<Scenario, ScenarioError> {
        let mut scenario = scenario.clone();
        if let Some(n) = self.robots {
            scenario.resize(n);
        }
        if let Some(d) = self.duration {
            scenario.meta.duration = d;
        }
        if let Some(rate) = self.rate {
            scenario.mission.model.dt = 1.0 / rate;
        }
        if let Some(t) = self.timing {
            scenario.fleet.timing = t;
        }
        if let Some(l) = self.latency_steps {
            scenario.fleet.latency_steps = l;
        }
        if let Some(p) = self.phases {
            scenario.fleet.phases = p;
        }
        if let Some(j) = self.jitter_ms {
            scenario.fleet.jitter_ms = j;
        }
        if let Some(l) = self.packet_loss {
            scenario.meta.packet_loss = l;
        }
        scenario.check()?;
        Ok(scenario)
    }
}

/// One vehicle's state at one tick, as the simulator hands it to a recorder.
#[derive(Clone, Debug)]
pub struct VehicleStep<'a> {
    /// The vehicle.
    pub id: RobotId,
    /// The stamp of this state (its odometry and its broadcast), ns from
    /// the run's start.
    pub stamp_ns: u64,
    /// Its true state.
    pub truth: &'a State,
    /// Its Kalman estimate (what it broadcasts, before any attack).
    pub estimate: &'a State,
    /// Its control mode.
    pub mode: Mode,
    /// Its compromised set `R_i`.
    pub compromised: &'a [RobotId],
}

/// Where a run goes: a log writer, or a test that inspects it in memory.
///
/// Each call stands for records at log times of its own ([`Timings`]): a
/// vehicle's odometry and truth at its stamp, its status
/// [`Timings::status_ns`] later, a received broadcast
/// [`Timings::receive_ns`] after its stamp. Within a step the calls may come
/// out of that order (under sync and latency a step's broadcasts are handed
/// over before its vehicles); [`Recorder::advance`] says when every record
/// before a time has been handed over. The on-board detectors ran in log-time
/// order, which is what a replay of the log reproduces.
pub trait Recorder {
    /// Why recording failed.
    type Error;
    /// Called once before the first step.
    fn begin(&mut self, run: &Run) -> Result<(), Self::Error>;
    /// `receiver` received `packet`, sent at its sender's step `step`
    /// (stamped `packet.stamp`).
    fn received(
        &mut self,
        run: &Run,
        step: u64,
        receiver: RobotId,
        packet: &Packet,
    ) -> Result<(), Self::Error>;
    /// The state of vehicles after their decisions of step `step`: every
    /// vehicle under sync and latency, the one that ticked under async.
    fn vehicles(
        &mut self,
        run: &Run,
        step: u64,
        vehicles: &[VehicleStep<'_>],
    ) -> Result<(), Self::Error>;
    /// An on-board detector transition (for traces; logs carry the status topics).
    fn transition(&mut self, _run: &Run, _t: &Transition) {}
    /// Nothing recorded from now on is logged before `now_ns` (ns from the
    /// run's start): what a recorder holds back to write in log-time order
    /// can go out.
    fn advance(&mut self, _run: &Run, _now_ns: u64) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Log-time offsets of a run, ns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timings {
    /// A received broadcast is logged this long after its stamp.
    pub receive_ns: u64,
    /// A vehicle's status follows its stamp by this much.
    pub status_ns: u64,
    /// Async: the delay after which a broadcast reaches the others (and is
    /// logged as received): between 0.9 and 1.2 thousandths of a period,
    /// where a tick time, rounded to [`Timings::grid_ns`], never falls. A
    /// control at `t` uses what arrived by `t`, which is what the timing rule
    /// `latest_before` takes (stamps more than a thousandth of a period
    /// before `t`), with no tie.
    pub transmit_ns: u64,
    /// Async: tick times are rounded to this grid (0.3 thousandths of a
    /// period).
    pub grid_ns: u64,
}

/// Sync and latency: received broadcasts are logged 2 ms after their stamp,
/// statuses 5 ms after.
const STEP_RECEIVE_NS: u64 = 2_000_000;
const STEP_STATUS_NS: u64 = 5_000_000;

impl Timings {
    fn new(fleet: &FleetSpec, dt_ns: u64) -> Self {
        let eps = (dt_ns / 1000).max(10);
        let grid = (3 * eps / 10).max(3);
        let transmit = 3 * grid + grid / 6;
        match fleet.timing {
            Convention::Async => Timings {
                receive_ns: transmit,
                status_ns: (grid / 30).max(1),
                transmit_ns: transmit,
                grid_ns: grid,
            },
            Convention::Sync | Convention::Latency => Timings {
                receive_ns: STEP_RECEIVE_NS.min(dt_ns / 8),
                status_ns: STEP_STATUS_NS.min(dt_ns / 4),
                transmit_ns: 0,
                grid_ns: 1,
            },
        }
    }
}

/// What a recorder needs to know of the run.
#[derive(Clone, Debug)]
pub struct Run {
    /// The scenario with the options applied.
    pub scenario: Scenario,
    /// The mission as the log embeds it (with odom origins filled in).
    pub mission: Mission,
    /// The robots' names, by id.
    pub names: Vec<String>,
    /// The noise seed in force.
    pub seed: u64,
    /// Period in ns (exact, so that stamps are exact).
    pub dt_ns: u64,
    /// Log clock of step 0, ns since the Unix epoch.
    pub start_ns: u64,
    /// Steps (ticks of each vehicle).
    pub steps: u64,
    /// What really happened: attacks, objects, discoveries.
    pub truth: GroundTruth,
    /// The log-time offsets of its records.
    pub timings: Timings,
    /// Each vehicle's tick phase, ns (0 but under async).
    pub phases_ns: Vec<u64>,
}

impl Run {
    /// Seconds from the first message at step `k` (sync and latency),
    /// computed the way a replay computes it from the stamps in the log.
    pub fn stamp_s(&self, k: u64) -> f64 {
        seconds(k * self.dt_ns)
    }
}

/// Seconds from ns since the run's start, the way a replay computes a stamp.
fn seconds(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// Prepares a run: applies the options, fills in the ground truth.
///
/// # Panics
/// When the options make the scenario invalid (check with
/// [`SimOptions::apply`]).
pub fn prepare(scenario: &Scenario, options: &SimOptions) -> Run {
    let scenario = match options.apply(scenario) {
        Ok(s) => s,
        Err(e) => panic!("invalid simulation options: {e}"),
    };
    let seed = options.seed.unwrap_or(scenario.meta.seed);
    let names = scenario.robot_names();
    let mut mission = scenario.mission.clone();
    // The simulator knows its noise: the log states it, "auto" or not.
    mission.noise = mission.noise.with_levels(mission.noise.levels_or_default());
    if scenario.meta.odometry == "turtlebot" {
        for r in &scenario.robots {
            let name = r.name.clone().expect("names are filled in by parse");
            mission.robots.entry(name).or_default().odom_origin =
                Some([r.start[0], r.start[1], r.yaw]);
        }
    }
    let dt_ns = (mission.model.dt * 1e9).round() as u64;
    let steps = (scenario.meta.duration / mission.model.dt).round() as u64;
    let objects = scenario
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| ObjectTruth {
            name: o.name.clone().unwrap_or_else(|| format!("object{}", i + 1)),
            position: o.position,
        })
        .collect();
    let attacks = scenario
        .attacks
        .iter()
        .map(|a| AttackWindow {
            robot: a.robot.clone(),
            kind: a.kind.clone(),
            start_s: a.start,
            end_s: a.end,
            receivers: a.receivers.clone(),
        })
        .collect();
    let timings = Timings::new(&scenario.fleet, dt_ns);
    let phases_ns = phases(&scenario.fleet, names.len(), dt_ns, timings.grid_ns, seed);
    Run {
        start_ns: (scenario.meta.start_time * 1e9).round() as u64,
        truth: GroundTruth {
            robots: names.clone(),
            attacks,
            objects,
            discoveries: Vec::new(),
            tasks: Vec::new(),
        },
        scenario,
        mission,
        names,
        seed,
        dt_ns,
        steps,
        timings,
        phases_ns,
    }
}

/// Each vehicle's tick phase, ns, on the tick grid: 0 but under async.
fn phases(fleet: &FleetSpec, n: usize, dt_ns: u64, grid: u64, seed: u64) -> Vec<u64> {
    if fleet.timing != Convention::Async {
        return vec![0; n];
    }
    let raw: Vec<u64> = match fleet.phases {
        Phases::Spread => (0..n as u64).map(|i| i * dt_ns / n as u64).collect(),
        Phases::Random => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0070_6861_7365);
            let raw: Vec<u64> = (0..n).map(|_| rng.gen_range(0..dt_ns)).collect();
            let min = raw.iter().copied().min().unwrap_or(0);
            raw.into_iter().map(|p| p - min).collect()
        }
    };
    raw.into_iter().map(|p| round_to(p, grid)).collect()
}

fn round_to(x: u64, grid: u64) -> u64 {
    (x + grid / 2) / grid * grid
}

/// Runs the simulation into `recorder`. Returns the run, with the
/// discoveries filled into its ground truth.
///
/// # Panics
/// When the options make the scenario invalid (see [`prepare`]).
pub fn simulate<R: Recorder>(
    scenario: &Scenario,
    options: &SimOptions,
    recorder: &mut R,
) -> Result<Run, R::Error> {
    let mut run = prepare(scenario, options);
    let mission = run.mission.clone();
    let mut setup = DetectorSetup::new(&mission);
    // The vehicles' detectors know their own fleet's convention; the
    // mission in the log keeps the scenario's `model.timing`.
    setup.timing = run.scenario.fleet.rule();
    let setup = Arc::new(setup);
    let model = &mission.model;
    let mut world = World {
        setup: &setup,
        mission: &mission,
        attacks: run
            .scenario
            .attacks
            .iter()
            .map(|a| (id_of(&run.names, &a.robot), a.clone()))
            .collect(),
        objects: run
            .truth
            .objects
            .iter()
            .map(|o| (o.name.clone(), Vec2::new(o.position[0], o.position[1])))
            .collect(),
        obstacles: mission
            .map
            .obstacles
            .iter()
            .map(|o| Vec2::new(o[0], o[1]))
            .collect(),
        noise: NoiseSampler::new(
            mission.noise.process_model,
            mission.noise.levels_or_default(),
        ),
        loss: run.scenario.meta.packet_loss,
        candidates: Vec::new(),
        witnesses: Vec::new(),
        neighbor_positions: Vec::new(),
        transitions: Vec::new(),
    };
    let vehicles: Vec<Vehicle> = run
        .scenario
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let x = State::new(r.start[0], r.start[1], 0.0, 0.0);
            let mut v = Vehicle {
                truth: x,
                estimate: x,
                observer: Observer::new(i as RobotId, Arc::clone(&setup)),
                autonomy: Autonomy::new(mission.hidden.clone(), model.delta_r),
                cache: Cache::default(),
                control: Vec2::zeros(),
                sensed: Vec::new(),
                compromised: Vec::new(),
                last_ns: 0,
                task: None,
            };
            v.sense_obstacles(&world.obstacles, model.delta_r);
            v
        })
        .collect();

    recorder.begin(&run)?;
    match run.scenario.fleet.timing {
        Convention::Sync | Convention::Latency => {
            run_stepped(&mut run, &mut world, vehicles, recorder)?
        }
        Convention::Async => run_async(&mut run, &mut world, vehicles, recorder)?,
    }
    let end = run.steps * run.dt_ns + run.dt_ns;
    recorder.advance(&run, end)?;
    Ok(run)
}

fn id_of(names: &[String], name: &str) -> RobotId {
    names
        .iter()
        .position(|n| n == name)
        .expect("scenario checked attack robots") as RobotId
}
