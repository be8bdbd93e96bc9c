//! The simulator: the paper's multi-vehicle run (section IV-A), each vehicle
//! with its Kalman filter, its broadcasts, and the detector core on board.
//!
//! A step `k` of period `dt`, for every vehicle `i`:
//! 1. `i` computes its neighbour set `S_i(k)` (eq:neighbor_set) from its own
//!    estimate and the broadcasts it received at `k-1`, leaving out the
//!    vehicles it does not trust, and its control `u_i(k)`: the primary model
//!    (eq:spring_force) or, on a task, the hidden model
//!    (eq:signature_spring_force);
//! 2. it broadcasts `x_hat_i(k)`, the obstacles it senses and `S_i(k)`; a
//!    man-in-the-middle may falsify what the others receive
//!    (eq:spoofed_information);
//! 3. every vehicle within `delta_c` receives the broadcast and feeds it to
//!    its on-board [`Observer`], which may isolate the sender or recognise its
//!    hidden signature, and may send the receiver after the object;
//! 4. the true state moves with `u_i(k)` plus process noise, and the Kalman
//!    filter corrects the estimate with a noisy position measurement.
//!
//! Deterministic for a given scenario and seed.

use std::sync::Arc;

use meshwatch_analyze::gabriel_neighbors;
use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::{hidden_control, primary_control};
use meshwatch_analyze::{AttackWindow, Discovery, GroundTruth, ObjectTruth};
use meshwatch_analyze::{Autonomy, Mode};
use meshwatch_analyze::{Observer, Packet, RobotId, Transition, Verdict};
use meshwatch_analyze::{State, Vec2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::scenario::{AttackSpec, Scenario};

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
}

/// One vehicle's state at one step, as the simulator hands it to a recorder.
#[derive(Clone, Debug)]
pub struct VehicleStep<'a> {
    /// The vehicle.
    pub id: RobotId,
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
pub trait Recorder {
    /// Why recording failed.
    type Error;
    /// Called once before the first step.
    fn begin(&mut self, run: &Run) -> Result<(), Self::Error>;
    /// `receiver` received `packet` at step `step`.
    fn received(
        &mut self,
        run: &Run,
        step: u64,
        receiver: RobotId,
        packet: &Packet,
    ) -> Result<(), Self::Error>;
    /// The state of every vehicle after step `step`'s decisions.
    fn vehicles(
        &mut self,
        run: &Run,
        step: u64,
        vehicles: &[VehicleStep<'_>],
    ) -> Result<(), Self::Error>;
    /// An on-board detector transition (for traces; logs carry the status topics).
    fn transition(&mut self, _run: &Run, _t: &Transition) {}
}

/// What a recorder needs to know of the run.
#[derive(Clone, Debug)]
pub struct Run {
    /// The scenario being run (resized to the robots asked for).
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
    /// Steps simulated.
    pub steps: u64,
    /// What really happened: attacks, objects, discoveries.
    pub truth: GroundTruth,
}

impl Run {
    /// Seconds from the first message at step `k`, computed the way a replay
    /// computes it from the stamps in the log.
    pub fn stamp_s(&self, k: u64) -> f64 {
        (k * self.dt_ns) as f64 / 1e9
    }
}

struct Vehicle {
    truth: State,
    estimate: State,
    observer: Observer,
    autonomy: Autonomy,
    /// Broadcasts received at the previous step, by sender id.
    inbox: Vec<Packet>,
    /// Broadcasts received at this step.
    next_inbox: Vec<Packet>,
    control: Vec2,
    own: Packet,
    compromised: Vec<RobotId>,
}

/// Prepares a run: applies the options, fills in the ground truth.
pub fn prepare(scenario: &Scenario, options: &SimOptions) -> Run {
    let mut scenario = scenario.clone();
    if let Some(n) = options.robots {
        scenario.resize(n);
    }
    if let Some(d) = options.duration {
        scenario.meta.duration = d;
    }
    if let Some(rate) = options.rate {
        scenario.mission.model.dt = 1.0 / rate;
    }
    let seed = options.seed.unwrap_or(scenario.meta.seed);
    let names = scenario.robot_names();
    let mut mission = scenario.mission.clone();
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
    Run {
        start_ns: (scenario.meta.start_time * 1e9).round() as u64,
        truth: GroundTruth {
            robots: names.clone(),
            attacks,
            objects,
            discoveries: Vec::new(),
        },
        scenario,
        mission,
        names,
        seed,
        dt_ns,
        steps,
    }
}

/// Runs the simulation into `recorder`. Returns the run, with the
/// discoveries filled into its ground truth.
pub fn simulate<R: Recorder>(
    scenario: &Scenario,
    options: &SimOptions,
    recorder: &mut R,
) -> Result<Run, R::Error> {
    let mut run = prepare(scenario, options);
    let mission = run.mission.clone();
    let setup = Arc::new(DetectorSetup::new(&mission));
    let model = &mission.model;
    let n = run.names.len();
    let mut rng = ChaCha8Rng::seed_from_u64(run.seed);
    // Losses draw from a stream of their own, so that a lossless run's noise
    // does not depend on whether losses are simulated.
    let mut radio = ChaCha8Rng::seed_from_u64(run.seed ^ 0x005e_ed0f_1055);
    let loss = run.scenario.meta.packet_loss;
    let process = Normal::new(0.0, mission.noise.process_std).expect("validated noise");
    let measure = Normal::new(0.0, mission.noise.measurement_std).expect("validated noise");
    let attacks: Vec<(RobotId, AttackSpec)> = run
        .scenario
        .attacks
        .iter()
        .map(|a| (id_of(&run.names, &a.robot), a.clone()))
        .collect();
    let objects: Vec<(String, Vec2)> = run
        .truth
        .objects
        .iter()
        .map(|o| (o.name.clone(), Vec2::new(o.position[0], o.position[1])))
        .collect();
    let obstacles: Vec<Vec2> = mission
        .map
        .obstacles
        .iter()
        .map(|o| Vec2::new(o[0], o[1]))
        .collect();

    let mut vehicles: Vec<Vehicle> = run
        .scenario
        .robots
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let x = State::new(r.start[0], r.start[1], 0.0, 0.0);
            Vehicle {
                truth: x,
                estimate: x,
                observer: Observer::new(i as RobotId, Arc::clone(&setup)),
                autonomy: Autonomy::new(mission.hidden.clone(), model.delta_r),
                inbox: Vec::new(),
                next_inbox: Vec::new(),
                control: Vec2::zeros(),
                own: Packet::default(),
                compromised: Vec::new(),
            }
        })
        .collect();

    recorder.begin(&run)?;
    let mut transitions: Vec<Transition> = Vec::new();
    let mut candidates: Vec<(RobotId, Vec2)> = Vec::new();
    let mut witnesses: Vec<(RobotId, Vec2)> = Vec::new();
    let mut neighbor_positions: Vec<Vec2> = Vec::new();
    let mut transmitted: Vec<Packet> = vec![Packet::default(); n];

    for k in 0..run.steps {
        let t = run.stamp_s(k);
        // 1. Decide, control and broadcast.
        for (i, v) in vehicles.iter_mut().enumerate() {
            v.autonomy.tick(t);
            transitions.clear();
            v.observer.tick(t, &mut transitions);
            for tr in &transitions {
                recorder.transition(&run, tr);
            }
            let p_true = Vec2::new(v.truth[0], v.truth[1]);
            for (name, o) in &objects {
                if (p_true - o).norm() <= model.delta_r && v.autonomy.sense(t, *o).is_some() {
                    run.truth.discoveries.push(Discovery {
                        robot: run.names[i].clone(),
                        object: name.clone(),
                        t_s: t,
                    });
                }
            }
            let me = Vec2::new(v.estimate[0], v.estimate[1]);
            let vel = Vec2::new(v.estimate[2], v.estimate[3]);
            candidates.clear();
            witnesses.clear();
            for b in &v.inbox {
                let pos = Vec2::new(b.state[0], b.state[1]);
                witnesses.push((b.sender, pos));
                if v.observer.verdict(b.sender) == Verdict::Trusted {
                    candidates.push((b.sender, pos));
                }
            }
            let neighbors = gabriel_neighbors(me, &candidates, &witnesses);
            let sensed: Vec<Vec2> = obstacles
                .iter()
                .copied()
                .filter(|o| (o - me).norm() <= model.delta_r)
                .collect();
            neighbor_positions.clear();
            for id in &neighbors {
                let b = v
                    .inbox
                    .iter()
                    .find(|b| b.sender == *id)
                    .expect("neighbours come from the inbox");
                neighbor_positions.push(Vec2::new(b.state[0], b.state[1]));
            }
            v.control = match v.autonomy.mode() {
                Mode::Primary => primary_control(
                    model,
                    me,
                    vel,
                    neighbor_positions.iter().copied(),
                    sensed.iter().copied(),
                ),
                Mode::Hidden { target, .. } => hidden_control(&mission.hidden, me, vel, target),
            };
            v.autonomy.set_neighbors(&neighbors);
            v.own = Packet {
                sender: i as RobotId,
                stamp: t,
                state: v.estimate,
                obstacles: sensed,
                neighbors,
            };
            v.observer.own(&v.own);
            transmitted[i].clone_from(&v.own);
            for (robot, attack) in &attacks {
                if *robot as usize == i {
                    spoof(&mut transmitted[i], attack, t, &run.names);
                }
            }
        }

        // 2. Deliver within communication range; the observers run.
        for v in vehicles.iter_mut() {
            v.next_inbox.clear();
        }
        for (i, packet) in transmitted.iter().enumerate() {
            let pi = Vec2::new(vehicles[i].truth[0], vehicles[i].truth[1]);
            for (r, v) in vehicles.iter_mut().enumerate() {
                let pr = Vec2::new(v.truth[0], v.truth[1]);
                if r == i || (pi - pr).norm() > model.delta_c {
                    continue;
                }
                if loss > 0.0 && radio.gen::<f64>() < loss {
                    continue;
                }
                recorder.received(&run, k, r as RobotId, packet)?;
                v.next_inbox.push(packet.clone());
                transitions.clear();
                v.observer.receive(packet, &mut transitions);
                let own_pos = Vec2::new(v.estimate[0], v.estimate[1]);
                for tr in &transitions {
                    v.autonomy.on_transition(own_pos, tr);
                    recorder.transition(&run, tr);
                }
            }
        }
        for v in vehicles.iter_mut() {
            std::mem::swap(&mut v.inbox, &mut v.next_inbox);
            v.compromised = v.observer.compromised_set();
            v.compromised.sort_unstable();
        }
        {
            let steps: Vec<VehicleStep<'_>> = vehicles
                .iter()
                .enumerate()
                .map(|(i, v)| VehicleStep {
                    id: i as RobotId,
                    truth: &v.truth,
                    estimate: &v.estimate,
                    mode: v.autonomy.mode(),
                    compromised: &v.compromised,
                })
                .collect();
            recorder.vehicles(&run, k, &steps)?;
        }

        // 3. Physics and estimation.
        let dynamics = &setup.dynamics;
        for v in vehicles.iter_mut() {
            let w = Vec2::new(process.sample(&mut rng), process.sample(&mut rng));
            v.truth = dynamics.step(&v.truth, &(v.control + w));
            let y = Vec2::new(
                v.truth[0] + measure.sample(&mut rng),
                v.truth[1] + measure.sample(&mut rng),
            );
            v.estimate = setup
                .kalman
                .correct(&dynamics.step(&v.estimate, &v.control), &y);
        }
    }
    Ok(run)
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
