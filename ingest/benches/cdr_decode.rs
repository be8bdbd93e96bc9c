//! Issue 7: CDR decode of one Broadcast and one Odometry into a warm target
//! (`decode_into` reuses the target's strings and vectors, as the reader does).

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use meshwatch_analyze::{Broadcast, Header, Odometry, Time};
use meshwatch_ingest::RosMessage;

fn header() -> Header {
    Header {
        stamp: Time {
            sec: 1_700_000_000,
            nanosec: 50_000_000,
        },
        frame_id: "map".into(),
    }
}

/// A Broadcast as the simulator records one on `/<r>/received`: two
/// obstacles and three neighbours.
fn broadcast() -> Broadcast {
    Broadcast {
        header: header(),
        sender: "robot4".into(),
        receiver: "robot7".into(),
        position: [12.5, -3.25, 0.0],
        velocity: [0.4, 0.1, 0.0],
        obstacles: vec![[20.0, 5.0, 0.0], [-4.0, 9.5, 0.0]],
        neighbors: vec!["robot1".into(), "robot3".into(), "robot8".into()],
    }
}

fn odometry() -> Odometry {
    let mut o = Odometry {
        header: header(),
        child_frame_id: "robot4/base_link".into(),
        ..Odometry::default()
    };
    o.pose.position = [12.5, -3.25, 0.0];
    o.twist_linear = [0.4, 0.0, 0.0];
    o
}

fn decode<M: RosMessage + Default>(c: &mut Criterion, name: &str, msg: &M) {
    let mut bytes = Vec::new();
    msg.encode(&mut bytes);
    let mut target = M::default();
    target
        .decode_into(&bytes)
        .expect("a freshly encoded message decodes");
    let mut group = c.benchmark_group("cdr_decode");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function(name, |b| {
        b.iter(|| {
            target
                .decode_into(black_box(&bytes))
                .expect("a freshly encoded message decodes")
        })
    });
    group.finish();
}

/// Two broadcasts in turn, as one robot's `/<r>/received` has them: the
/// same frame id and receiver, another sender and other neighbours. (Decoding
/// the same bytes again finds every string already in place in the target.)
fn decode_alternating(c: &mut Criterion) {
    let first = broadcast();
    let second = Broadcast {
        sender: "robot5".into(),
        neighbors: vec!["robot2".into(), "robot6".into(), "robot9".into()],
        ..broadcast()
    };
    let (mut a, mut b) = (Vec::new(), Vec::new());
    first.encode(&mut a);
    second.encode(&mut b);
    let mut target = Broadcast::default();
    let mut group = c.benchmark_group("cdr_decode");
    group.throughput(Throughput::Bytes((a.len() + b.len()) as u64));
    group.bench_function("broadcast_two_senders_in_turn", |bench| {
        bench.iter(|| {
            for bytes in [&a, &b] {
                target
                    .decode_into(black_box(bytes))
                    .expect("a freshly encoded message decodes");
            }
            black_box(&target);
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    decode(c, "broadcast", &broadcast());
    decode_alternating(c);
    decode(c, "odometry", &odometry());
}

criterion_group!(cdr, benches);
criterion_main!(cdr);
