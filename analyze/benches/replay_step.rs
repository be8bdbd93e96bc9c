//! Issue 7: one replay step for one observer, and the Gabriel graph of a
//! fleet.
//!
//! The observer setup is small and synthetic: the default mission, observer
//! 0 and eight vehicles it hears on a 3x3 grid, moving at constant velocity;
//! one step is `tick` plus one `receive` per sender, at the mission's rate.

use std::sync::Arc;

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use meshwatch_analyze::gabriel_neighbors;
use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::{Observer, Packet, RobotId};
use meshwatch_analyze::{State, Vec2};

const SIDE: usize = 3;

/// The packets every vehicle of the grid broadcasts at step `k`.
fn packets_at(k: u64, dt: f64, out: &mut [Packet]) {
    let t = k as f64 * dt;
    for (p, pkt) in out.iter_mut().enumerate() {
        let (x, y) = ((p % SIDE) as f64 * 5.0, (p / SIDE) as f64 * 5.0);
        pkt.sender = p as RobotId;
        pkt.stamp = t;
        pkt.state = State::new(x + 0.2 * t, y, 0.2, 0.0);
        pkt.neighbors.clear();
        // Grid neighbours: left, right, up, down.
        let (c, r) = (p % SIDE, p / SIDE);
        if c > 0 {
            pkt.neighbors.push((p - 1) as RobotId);
        }
        if c + 1 < SIDE {
            pkt.neighbors.push((p + 1) as RobotId);
        }
        if r > 0 {
            pkt.neighbors.push((p - SIDE) as RobotId);
        }
        if r + 1 < SIDE {
            pkt.neighbors.push((p + SIDE) as RobotId);
        }
    }
}

fn replay_step(c: &mut Criterion) {
    let mission = Mission::default();
    let dt = mission.model.dt;
    let setup = Arc::new(DetectorSetup::new(&mission));
    let mut observer = Observer::new(0, setup);
    let mut packets = vec![Packet::default(); SIDE * SIDE];
    let mut sink: Vec<meshwatch_analyze::Transition> = Vec::new();
    // Warm up past the first broadcasts so every pair has a prediction.
    let mut k = 0u64;
    for _ in 0..50 {
        packets_at(k, dt, &mut packets);
        observer.tick(k as f64 * dt, &mut sink);
        for p in &packets {
            observer.receive(p, &mut sink);
        }
        k += 1;
    }
    c.bench_function("observer_step/9_vehicles", |b| {
        b.iter(|| {
            packets_at(k, dt, &mut packets);
            observer.tick(k as f64 * dt, &mut sink);
            for p in &packets {
                observer.receive(black_box(p), &mut sink);
            }
            sink.clear();
            k += 1;
        })
    });
}

/// Every vehicle's Gabriel neighbour set, all vehicles in range of each
/// other (the worst case for the rule: every vehicle is a witness).
fn gabriel(c: &mut Criterion) {
    let mut group = c.benchmark_group("gabriel_all_vehicles");
    group.sample_size(10);
    for n in [10usize, 100, 1000] {
        // A jittered grid: deterministic, no coincident points.
        let side = (n as f64).sqrt().ceil() as usize;
        let fleet: Vec<(RobotId, Vec2)> = (0..n)
            .map(|i| {
                let jitter = ((i * 7919) % 101) as f64 / 101.0;
                let p = Vec2::new(
                    (i % side) as f64 * 4.0 + jitter,
                    (i / side) as f64 * 4.0 - jitter,
                );
                (i as RobotId, p)
            })
            .collect();
        group.bench_with_input(BenchmarkId::from_parameter(n), &fleet, |b, fleet| {
            b.iter(|| {
                let mut edges = 0usize;
                for (idx, &(_, me)) in fleet.iter().enumerate() {
                    let others: Vec<(RobotId, Vec2)> = fleet
                        .iter()
                        .enumerate()
                        .filter(|&(o, _)| o != idx)
                        .map(|(_, &v)| v)
                        .collect();
                    edges += gabriel_neighbors(me, &others, &others).len();
                }
                black_box(edges)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, replay_step, gabriel);
criterion_main!(benches);
