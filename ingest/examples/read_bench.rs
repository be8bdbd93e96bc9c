//! Reading speed of a long log of broadcasts: the `mcap` crate's raw
//! message iteration (no decoding) against `open` + the iterator and
//! `open` + `next_into` (decoding every Broadcast).
//!
//! ```text
//! cargo run --release -p meshwatch-ingest --example read_bench -- [MESSAGES]
//! ```

use std::time::Instant;

use meshwatch_analyze::{Broadcast, Header, Time};
use meshwatch_ingest::{open, Format, LogWriter, Message, Record};

fn broadcast(k: u32) -> Broadcast {
    Broadcast {
        header: Header {
            stamp: Time::from_nanos(k as i64 * 10_000_000),
            frame_id: "world".into(),
        },
        sender: format!("robot{}", k % 10 + 1),
        receiver: format!("robot{}", (k / 10) % 10 + 1),
        position: [k as f64 * 0.01, 2.0, 0.0],
        velocity: [0.5, -0.25, 0.0],
        obstacles: vec![[1.0, 2.0, 0.0], [3.0, 4.0, 0.0], [5.0, 6.0, 0.0]],
        neighbors: vec![
            "robot1".into(),
            "robot2".into(),
            "robot3".into(),
            "robot4".into(),
        ],
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: u32 = std::env::args()
        .nth(1)
        .map_or(Ok(1_000_000), |s| s.parse())?;
    let path = std::env::temp_dir().join(format!("meshwatch_bench_{n}.mcap"));
    if !path.exists() {
        let mut log = LogWriter::create(&path, Format::Mcap)?;
        for k in 0..n {
            let b = broadcast(k);
            log.write(
                &format!("/{}/received", b.receiver),
                k as u64 * 1_000_000,
                &b,
            )?;
        }
        log.finish()?;
    }
    let size = std::fs::metadata(&path)?.len();
    println!("{n} broadcasts, {:.1} MB", size as f64 / 1e6);

    let t = Instant::now();
    let bytes = std::fs::read(&path)?;
    let mut raw = 0usize;
    for m in mcap::MessageStream::new(&bytes)? {
        raw += m?.data.len();
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "mcap MessageStream (no decode): {dt:.3} s, {:.2} M msg/s ({raw} payload bytes)",
        n as f64 / dt / 1e6
    );

    let t = Instant::now();
    let mut count = 0u64;
    for r in open(&path)? {
        if let Message::Broadcast(b) = r?.message {
            count += b.neighbors.len() as u64;
        }
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "open + Iterator (decoded):      {dt:.3} s, {:.2} M msg/s ({count})",
        n as f64 / dt / 1e6
    );

    let t = Instant::now();
    let mut reader = open(&path)?;
    let mut record = Record::default();
    let mut count = 0u64;
    while let Some(r) = reader.next_into(&mut record) {
        r?;
        if let Message::Broadcast(b) = &record.message {
            count += b.neighbors.len() as u64;
        }
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "open + next_into (decoded):     {dt:.3} s, {:.2} M msg/s ({count})",
        n as f64 / dt / 1e6
    );
    Ok(())
}
