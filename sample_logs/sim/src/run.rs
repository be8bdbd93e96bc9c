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

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::rc::Rc;
use std::sync::Arc;

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::DoubleIntegrator;
use meshwatch_analyze::Mission;
use meshwatch_analyze::NoiseSampler;
use meshwatch_analyze::{gabriel_neighbors, hidden_control, primary_control};
use meshwatch_analyze::{AttackWindow, Discovery, GroundTruth, ObjectTruth, TaskTruth};
use meshwatch_analyze::{Autonomy, Mode, ModeChange};
use meshwatch_analyze::{Observer, Packet, RobotId, Transition, Verdict};
use meshwatch_analyze::{State, Vec2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scenario::{AttackSpec, Scenario, ScenarioError};
use crate::scenario::{Convention, FleetSpec, Phases};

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
/// Broadcasts a vehicle keeps per teammate: enough for three steps of
/// latency with some lost.
const CACHE_DEPTH: usize = 8;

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

/// The broadcasts a vehicle received, per teammate (a latest-message cache,
/// a few deep).
#[derive(Clone, Debug, Default)]
struct Cache {
    by_sender: Vec<VecDeque<(f64, Vec2)>>,
}

impl Cache {
    fn store(&mut self, sender: RobotId, stamp: f64, position: Vec2) {
        let s = sender as usize;
        if self.by_sender.len() <= s {
            self.by_sender.resize_with(s + 1, VecDeque::new);
        }
        let q = &mut self.by_sender[s];
        if q.back().is_some_and(|(t, _)| *t >= stamp) {
            return;
        }
        if q.len() == CACHE_DEPTH {
            q.pop_front();
        }
        q.push_back((stamp, position));
    }

    /// The newest broadcast of `sender` stamped at or before `hi`, if it is
    /// not older than `lo`.
    fn select(&self, sender: usize, lo: f64, hi: f64) -> Option<Vec2> {
        let q = self.by_sender.get(sender)?;
        let (t, p) = q.iter().rev().find(|(t, _)| *t <= hi)?;
        (*t >= lo).then_some(*p)
    }
}

struct Vehicle {
    truth: State,
    estimate: State,
    observer: Observer,
    autonomy: Autonomy,
    cache: Cache,
    control: Vec2,
    /// The obstacles it senses at its current estimate.
    sensed: Vec<Vec2>,
    compromised: Vec<RobotId>,
    /// Async: its last tick, ns from the start.
    last_ns: u64,
    /// Its task in progress: an index into the ground truth's tasks.
    task: Option<usize>,
}

/// What every vehicle shares: the mission, the noise, the world.
struct World<'a> {
    setup: &'a DetectorSetup,
    mission: &'a Mission,
    attacks: Vec<(RobotId, AttackSpec)>,
    objects: Vec<(String, Vec2)>,
    obstacles: Vec<Vec2>,
    noise: NoiseSampler,
    loss: f64,
    /// Scratch.
    candidates: Vec<(RobotId, Vec2)>,
    witnesses: Vec<(RobotId, Vec2)>,
    neighbor_positions: Vec<Vec2>,
    transitions: Vec<Transition>,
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

/// Noise streams. Losses and jitter draw from streams of their own, so that
/// a lossless or jitter-free run's noise does not depend on whether they are
/// simulated.
struct Streams {
    noise: ChaCha8Rng,
    radio: ChaCha8Rng,
    clock: ChaCha8Rng,
}

impl Streams {
    fn new(seed: u64) -> Self {
        Streams {
            noise: ChaCha8Rng::seed_from_u64(seed),
            radio: ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0f_1055),
            clock: ChaCha8Rng::seed_from_u64(seed ^ 0x00c1_0c4f_1773),
        }
    }
}

/// Sync and latency: every vehicle ticks at `k dt`.
fn run_stepped<R: Recorder>(
    run: &mut Run,
    world: &mut World<'_>,
    mut vehicles: Vec<Vehicle>,
    recorder: &mut R,
) -> Result<(), R::Error> {
    let n = vehicles.len();
    let mut streams = Streams::new(run.seed);
    let mission = world.mission;
    let model = &mission.model;
    let fleet = run.scenario.fleet.clone();
    let dt = model.dt;
    // The stamps a control at `t` takes its teammates' broadcasts from.
    let lag = match fleet.timing {
        Convention::Latency => fleet.latency_steps as f64 * dt,
        _ => 0.0,
    };
    let mut transmitted: Vec<Packet> = vec![Packet::default(); n];
    let mut deliveries: Vec<(usize, usize)> = Vec::new();

    for k in 0..run.steps {
        let t_ns = k * run.dt_ns;
        let t = run.stamp_s(k);
        recorder.advance(run, t_ns)?;
        // 1. Every vehicle has its estimate of step k.
        for (i, v) in vehicles.iter_mut().enumerate() {
            v.begin_tick(i, t, run, world, recorder);
            transmitted[i] = v.packet(i, t, Vec::new());
            world.spoof(i, &mut transmitted[i], t, &run.names);
        }
        // 2. Every broadcast of step k is delivered, within range, unless lost.
        deliveries.clear();
        for (i, packet) in transmitted.iter().enumerate() {
            let pi = position(&vehicles[i].truth);
            for (r, v) in vehicles.iter_mut().enumerate() {
                if r == i || (pi - position(&v.truth)).norm() > model.delta_c {
                    continue;
                }
                if world.loss > 0.0 && streams.radio.gen::<f64>() < world.loss {
                    continue;
                }
                deliveries.push((i, r));
                v.cache.store(i as RobotId, t, position(&packet.state));
            }
        }
        // 3. Neighbour sets and controls, from the broadcasts of step k - L.
        let hi = t - lag + dt * 1e-3;
        let lo = t - lag - fleet.max_age;
        for (i, v) in vehicles.iter_mut().enumerate() {
            let neighbors = v.decide(i, (lo, hi), world);
            let own = v.packet(i, t, neighbors);
            v.observer.own(&own);
            transmitted[i] = own;
            world.spoof(i, &mut transmitted[i], t, &run.names);
        }
        // 4. The detectors run on what each vehicle received.
        for &(i, r) in &deliveries {
            recorder.received(run, k, r as RobotId, &transmitted[i])?;
            vehicles[r].receive(&transmitted[i], run, world, recorder);
        }
        for v in vehicles.iter_mut() {
            v.compromised = v.observer.compromised_set();
            v.compromised.sort_unstable();
        }
        {
            let steps: Vec<VehicleStep<'_>> = vehicles
                .iter()
                .enumerate()
                .map(|(i, v)| v.step(i, t_ns))
                .collect();
            recorder.vehicles(run, k, &steps)?;
        }
        // 5. Physics and estimation.
        let dynamics = world.setup.dynamics;
        for v in vehicles.iter_mut() {
            v.physics(&dynamics, world, &mut streams.noise);
        }
    }
    Ok(())
}

/// Async: an event is a vehicle's tick or a broadcast's arrival.
#[derive(Debug)]
enum Event {
    Tick {
        vehicle: usize,
        step: u64,
    },
    Arrival {
        receiver: usize,
        step: u64,
        packet: Rc<Packet>,
    },
}

/// An event at a time, ns from the start; `seq` keeps the order of events
/// scheduled for the same time.
#[derive(Debug)]
struct Scheduled {
    t_ns: u64,
    seq: u64,
    event: Event,
}

impl PartialEq for Scheduled {
    fn eq(&self, other: &Self) -> bool {
        (self.t_ns, self.seq) == (other.t_ns, other.seq)
    }
}
impl Eq for Scheduled {}
impl PartialOrd for Scheduled {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Scheduled {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.t_ns, self.seq).cmp(&(other.t_ns, other.seq))
    }
}

/// Async: vehicle `i` ticks at `k dt + phi_i` plus jitter; broadcasts arrive
/// [`Timings::transmit_ns`] after their stamp.
fn run_async<R: Recorder>(
    run: &mut Run,
    world: &mut World<'_>,
    mut vehicles: Vec<Vehicle>,
    recorder: &mut R,
) -> Result<(), R::Error> {
    let mut streams = Streams::new(run.seed);
    let mission = world.mission;
    let model = &mission.model;
    let fleet = run.scenario.fleet.clone();
    let timings = run.timings;
    let jitter_ns = (fleet.jitter_ms * 1e6).round() as i64;
    let mut queue: BinaryHeap<Reverse<Scheduled>> = BinaryHeap::new();
    let mut seq = 0u64;
    let mut schedule = |queue: &mut BinaryHeap<Reverse<Scheduled>>, t_ns: u64, event: Event| {
        seq += 1;
        queue.push(Reverse(Scheduled { t_ns, seq, event }));
    };
    if run.steps > 0 {
        for (i, &phase) in run.phases_ns.iter().enumerate() {
            schedule(
                &mut queue,
                phase,
                Event::Tick {
                    vehicle: i,
                    step: 0,
                },
            );
        }
    }
    while let Some(Reverse(Scheduled { t_ns, event, .. })) = queue.pop() {
        recorder.advance(run, t_ns)?;
        let t = seconds(t_ns);
        match event {
            Event::Arrival {
                receiver,
                step,
                packet,
            } => {
                recorder.received(run, step, receiver as RobotId, &packet)?;
                let v = &mut vehicles[receiver];
                v.cache
                    .store(packet.sender, packet.stamp, position(&packet.state));
                v.receive(&packet, run, world, recorder);
            }
            Event::Tick { vehicle: i, step } => {
                let v = &mut vehicles[i];
                if step > 0 {
                    let tau_ns = t_ns - v.last_ns;
                    let dynamics = if tau_ns == run.dt_ns {
                        world.setup.dynamics
                    } else {
                        DoubleIntegrator::new(seconds(tau_ns))
                    };
                    v.physics(&dynamics, world, &mut streams.noise);
                }
                v.last_ns = t_ns;
                v.begin_tick(i, t, run, world, recorder);
                // What arrived by now: stamped before this tick.
                let neighbors = v.decide(i, (t - fleet.max_age, t), world);
                let own = v.packet(i, t, neighbors);
                v.observer.own(&own);
                let mut sent = own;
                world.spoof(i, &mut sent, t, &run.names);
                let sent = Rc::new(sent);
                let pi = position(&vehicles[i].truth);
                for (r, other) in vehicles.iter().enumerate() {
                    if r == i || (pi - position(&other.truth)).norm() > model.delta_c {
                        continue;
                    }
                    if world.loss > 0.0 && streams.radio.gen::<f64>() < world.loss {
                        continue;
                    }
                    let arrival = Event::Arrival {
                        receiver: r,
                        step,
                        packet: Rc::clone(&sent),
                    };
                    schedule(&mut queue, t_ns + timings.transmit_ns, arrival);
                }
                let v = &mut vehicles[i];
                v.compromised = v.observer.compromised_set();
                v.compromised.sort_unstable();
                recorder.vehicles(run, step, &[v.step(i, t_ns)])?;
                if step + 1 < run.steps {
                    let jitter = if jitter_ns > 0 {
                        streams.clock.gen_range(-jitter_ns..=jitter_ns)
                    } else {
                        0
                    };
                    let nominal = (step + 1) * run.dt_ns + run.phases_ns[i];
                    let next = round_to(nominal.saturating_add_signed(jitter), timings.grid_ns);
                    schedule(
                        &mut queue,
                        next,
                        Event::Tick {
                            vehicle: i,
                            step: step + 1,
                        },
                    );
                }
            }
        }
    }
    Ok(())
}

fn position(x: &State) -> Vec2 {
    Vec2::new(x[0], x[1])
}

impl Vehicle {
    fn sense_obstacles(&mut self, obstacles: &[Vec2], delta_r: f64) {
        let me = position(&self.estimate);
        self.sensed.clear();
        self.sensed.extend(
            obstacles
                .iter()
                .copied()
                .filter(|o| (o - me).norm() <= delta_r),
        );
    }

    /// The start of a tick at `t`: the task clock, the detectors' clock, the
    /// objects in sensing range, the obstacles.
    fn begin_tick<R: Recorder>(
        &mut self,
        i: usize,
        t: f64,
        run: &mut Run,
        world: &mut World<'_>,
        recorder: &mut R,
    ) {
        let model = &world.mission.model;
        let change = self.autonomy.tick(t);
        self.record_task(i, change, &mut run.truth);
        world.transitions.clear();
        self.observer.tick(t, &mut world.transitions);
        for tr in &world.transitions {
            recorder.transition(run, tr);
        }
        let p_true = position(&self.truth);
        for (name, o) in &world.objects {
            if (p_true - o).norm() <= model.delta_r {
                if let Some(change) = self.autonomy.sense(t, *o) {
                    run.truth.discoveries.push(Discovery {
                        robot: run.names[i].clone(),
                        object: name.clone(),
                        t_s: t,
                    });
                    self.record_task(i, Some(change), &mut run.truth);
                }
            }
        }
        self.sense_obstacles(&world.obstacles, model.delta_r);
    }

    /// The neighbour set `S_i` (eq:neighbor_set) and the control, from the
    /// newest broadcast of each teammate stamped in `[lo, hi]`.
    fn decide(&mut self, i: usize, (lo, hi): (f64, f64), world: &mut World<'_>) -> Vec<RobotId> {
        let mission = world.mission;
        let model = &mission.model;
        let me = position(&self.estimate);
        let vel = Vec2::new(self.estimate[2], self.estimate[3]);
        world.candidates.clear();
        world.witnesses.clear();
        for j in 0..self.cache.by_sender.len() {
            if j == i {
                continue;
            }
            let Some(pos) = self.cache.select(j, lo, hi) else {
                continue;
            };
            let id = j as RobotId;
            world.witnesses.push((id, pos));
            if self.observer.verdict(id) == Verdict::Trusted {
                world.candidates.push((id, pos));
            }
        }
        let neighbors = gabriel_neighbors(me, &world.candidates, &world.witnesses);
        world.neighbor_positions.clear();
        for id in &neighbors {
            let (_, p) = world
                .candidates
                .iter()
                .find(|(c, _)| c == id)
                .expect("neighbours are candidates");
            world.neighbor_positions.push(*p);
        }
        self.control = match self.autonomy.mode() {
            Mode::Primary => primary_control(
                model,
                me,
                vel,
                world.neighbor_positions.iter().copied(),
                self.sensed.iter().copied(),
            ),
            Mode::Hidden { target, .. } => hidden_control(&mission.hidden, me, vel, target),
        };
        self.autonomy.set_neighbors(&neighbors);
        neighbors
    }

    /// Its broadcast at `t`, as it sends it.
    fn packet(&self, i: usize, t: f64, neighbors: Vec<RobotId>) -> Packet {
        Packet {
            sender: i as RobotId,
            stamp: t,
            state: self.estimate,
            obstacles: self.sensed.clone(),
            neighbors,
            control_unknown: false,
        }
    }

    /// A teammate's broadcast reaches its detectors.
    fn receive<R: Recorder>(
        &mut self,
        packet: &Packet,
        run: &mut Run,
        world: &mut World<'_>,
        recorder: &mut R,
    ) {
        world.transitions.clear();
        self.observer.receive(packet, &mut world.transitions);
        let own_pos = position(&self.estimate);
        let i = self.observer.id() as usize;
        for tr in &world.transitions {
            let change = self.autonomy.on_transition(own_pos, tr);
            self.record_task(i, change, &mut run.truth);
            recorder.transition(run, tr);
        }
    }

    /// Opens or closes its task in the ground truth on a change of mode.
    fn record_task(&mut self, i: usize, change: Option<ModeChange>, truth: &mut GroundTruth) {
        let Some(change) = change else { return };
        match change.mode {
            Mode::Hidden { .. } => {
                if let Some(open) = self.task.take() {
                    truth.tasks[open].end_s = Some(change.stamp);
                }
                self.task = Some(truth.tasks.len());
                truth.tasks.push(TaskTruth {
                    robot: truth.robots[i].clone(),
                    start_s: change.stamp,
                    end_s: None,
                });
            }
            Mode::Primary => {
                if let Some(open) = self.task.take() {
                    truth.tasks[open].end_s = Some(change.stamp);
                }
            }
        }
    }

    /// The true state moves with its control and process noise over
    /// `dynamics`' period; the filter predicts over the same period and
    /// corrects with a position measurement.
    fn physics(&mut self, dynamics: &DoubleIntegrator, world: &World<'_>, rng: &mut ChaCha8Rng) {
        self.truth = world.noise.step(dynamics, &self.truth, &self.control, rng);
        let y = world.noise.measure(&self.truth, rng);
        self.estimate = world
            .setup
            .kalman
            .correct(&dynamics.step(&self.estimate, &self.control), &y);
    }

    fn step(&self, i: usize, stamp_ns: u64) -> VehicleStep<'_> {
        VehicleStep {
            id: i as RobotId,
            stamp_ns,
            truth: &self.truth,
            estimate: &self.estimate,
            mode: self.autonomy.mode(),
            compromised: &self.compromised,
        }
    }
}

impl World<'_> {
    /// The man-in-the-middle on vehicle `i`'s broadcasts, if any.
    fn spoof(&self, i: usize, packet: &mut Packet, t: f64, names: &[String]) {
        for (robot, attack) in &self.attacks {
            if *robot as usize == i {
                spoof(packet, attack, t, names);
            }
        }
    }
}

fn id_of(names: &[String], name: &str) -> RobotId {
    names
        .iter()
        .position(|n| n == name)
        .expect("scenario checked attack robots") as RobotId
}

/// Applies a man-in-the-middle attack to a broadcast (eq:spoofed_information).
fn spoof(packet: &mut Packet, attack: &AttackSpec, t: f64, names: &[String]) {
    if t < attack.start || attack.end.is_some_and(|e| t >= e) {
        return;
    }
    let elapsed = t - attack.start;
    match attack.kind.as_str() {
        "drift" => {
            // A position ramp matched by a velocity offset: xi(k+1) = A xi(k),
            // so the falsified track is kinematically consistent and only the
            // springs betray it. The ramp stops at `max_offset`.
            let rate = Vec2::new(attack.rate[0], attack.rate[1]);
            let speed = rate.norm();
            let (offset, vel) = if speed * elapsed <= attack.max_offset || speed == 0.0 {
                (rate * elapsed, rate)
            } else {
                (rate * (attack.max_offset / speed), Vec2::zeros())
            };
            packet.state[0] += offset[0];
            packet.state[1] += offset[1];
            packet.state[2] += vel[0];
            packet.state[3] += vel[1];
        }
        "offset" => {
            for q in 0..4 {
                packet.state[q] += attack.offset[q];
            }
        }
        "obstacles" => {
            for o in &mut packet.obstacles {
                o[0] += attack.offset[0];
                o[1] += attack.offset[1];
            }
        }
        "neighbors" => {
            let id = |n: &String| names.iter().position(|m| m == n).map(|i| i as RobotId);
            let remove: Vec<RobotId> = attack.remove.iter().filter_map(id).collect();
            packet.neighbors.retain(|j| !remove.contains(j));
            for j in attack.add.iter().filter_map(id) {
                if !packet.neighbors.contains(&j) {
                    packet.neighbors.push(j);
                }
            }
        }
        _ => {}
    }
}
