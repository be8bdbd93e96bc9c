//! How the vehicles of a run tick: all at `k dt` under sync and latency
//! (broadcasts delivered, then controls, then the detectors fed, then
//! physics), or each at its own phase under async, on a queue of ticks and
//! broadcast arrivals; and the noise streams both draw from.

use std::borrow::Cow;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::rc::Rc;

use meshwatch_analyze::DoubleIntegrator;
use meshwatch_analyze::{Packet, RobotId};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scenario::Convention;

use super::vehicle::{position, Vehicle, World};
use super::{round_to, seconds, Recorder, Run, VehicleStep};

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
pub(super) fn run_stepped<R: Recorder>(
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
    // Each vehicle's broadcast as every link carries it, and, for a vehicle
    // attacked on some links only, as it sent it (each link's copy is made
    // from it: `World::link_copy`).
    let mut transmitted: Vec<Packet> = vec![Packet::default(); n];
    let mut honest: Vec<Option<Packet>> = vec![None; n];
    let mut deliveries: Vec<(usize, usize)> = Vec::new();

    for k in 0..run.steps {
        let t_ns = k * run.dt_ns;
        let t = run.stamp_s(k);
        recorder.advance(run, t_ns)?;
        // 1. Every vehicle has its estimate of step k.
        for (i, v) in vehicles.iter_mut().enumerate() {
            v.begin_tick(i, t, run, world, recorder);
            transmitted[i] = v.packet(i, t, Vec::new());
            honest[i] = world.per_link(i).then(|| transmitted[i].clone());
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
                let copy = world.link_copy(i, r, honest[i].as_ref(), packet, t, &run.names);
                v.cache.store(i as RobotId, t, position(&copy.state));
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
            honest[i] = world.per_link(i).then(|| transmitted[i].clone());
            world.spoof(i, &mut transmitted[i], t, &run.names);
        }
        // 4. The detectors run on what each vehicle received: the copy its
        // link carried.
        for &(i, r) in &deliveries {
            let copy = world.link_copy(i, r, honest[i].as_ref(), &transmitted[i], t, &run.names);
            recorder.received(run, k, r as RobotId, &copy)?;
            vehicles[r].receive(&copy, run, world, recorder);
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
/// [`Timings::transmit_ns`](super::Timings::transmit_ns) after their stamp.
pub(super) fn run_async<R: Recorder>(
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
                let honest = world.per_link(i).then(|| own.clone());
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
                    // The copy the link to `r` carries.
                    let packet = match world.link_copy(i, r, honest.as_ref(), &sent, t, &run.names)
                    {
                        Cow::Borrowed(_) => Rc::clone(&sent),
                        Cow::Owned(copy) => Rc::new(copy),
                    };
                    let arrival = Event::Arrival {
                        receiver: r,
                        step,
                        packet,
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
