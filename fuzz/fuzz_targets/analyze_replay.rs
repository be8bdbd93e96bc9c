//! The path of `meshwatch analyze` from bytes (issue 13): the bytes are
//! written to a file and opened as the CLI opens a recording (the
//! application layer's own `src/load.rs` and `src/mission.rs`, included by
//! path: the mission the log embeds, the opening's clock and timing probes,
//! each record classified into a replay event), replayed through the
//! detectors as the streaming analysis replays them, with the series and
//! tracks a drawing takes handed out piece by piece, then reported and
//! summarised. Errors are fine; a panic, a hang or an allocation no cap
//! bounds is not.
//!
//! It stops short of the drawing: the `meshwatch` crate and viz would bring
//! the Rerun SDK (475 crates in all) into this build, release with
//! AddressSanitizer and one codegen unit: on 2 busy cores a cold build of
//! a drawing target had compiled 80 of them after 14 min (257 s of CPU;
//! arrow's crates take minutes each), while this target's cold build, every
//! dependency of ingest and analyze included, took 21 min (731 s of CPU).
//! The drawing of hostile logs is tested in `tests/it/stamps.rs` instead,
//! in process through the library and through `analyze --rrd`.
#![no_main]

#[path = "common.rs"]
mod common;
#[allow(dead_code)]
#[path = "../../src/load.rs"]
mod load;
#[allow(dead_code)]
#[path = "../../src/mission.rs"]
mod mission;

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use libfuzzer_sys::fuzz_target;
use meshwatch_analyze::{
    MessageUse, Mission, Replay, ReplayOptions, Report, ReportInput, RobotTable, TopicRole,
};
use meshwatch_ingest::{LogSource, Record};

use load::Classified;

fn path() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| common::scratch_dir("analyze").join("input.mcap"))
}

/// Detector samples the replay buffers before they are taken, as a
/// drawing takes them (small, so that every input crosses a few pieces).
const PIECE: usize = 256;

/// The log's mission, as the CLI finds it (the exact law of the MRE behind
/// its bounds, most of an execution's time, is computed once per process:
/// `meshwatch_analyze::mre_distribution`).
fn mission_of(info: &load::LogInfo) -> anyhow::Result<Mission> {
    mission::MissionOptions::default().mission(info, &[])
}

fn analyze(path: &Path) -> anyhow::Result<()> {
    let logs = [LogSource::path(path)];
    let decoding = load::Decoding::default();
    let (mut reader, info) = load::open_log(&logs, &decoding)?;
    let resolved = mission_of(&info)?;
    let profile = mission::MissionOptions::default().profile(&info)?;
    let (mut setup, opening) =
        load::opening_of_files(&logs, &decoding, &resolved, profile, &info, (true, None))?;
    opening.apply(&mut setup);
    let opening_start = opening.start_ns;
    let setup = Arc::new(setup);
    let options = ReplayOptions {
        series: true,
        trails: true,
        forensic: true,
        clocks: opening.clocks,
        transforms: info.has_transforms,
        ..ReplayOptions::default()
    };
    let robots = RobotTable::new(&info.robots);
    let mut replay: Option<Replay> = None;
    let (mut unread, mut read) = (MessageUse::default(), 0u64);
    let mut record = Record::default();
    // A hostile file cannot make the stream longer than its bytes allow;
    // the bound only keeps a bug from looking like a hang.
    while read < 10_000_000 {
        let Some(item) = reader.next_into(&mut record) else {
            break;
        };
        item?;
        read += 1;
        let r = replay.get_or_insert_with(|| {
            let start = load::time_origin(opening_start, record.log_time_ns);
            Replay::new(
                setup.clone(),
                profile,
                robots.clone(),
                start,
                options.clone(),
            )
        });
        let role = TopicRole::classify(&record.topic);
        match load::classify(&role, &record.topic, &record.message) {
            Classified::Event(e) => r.push_at(e, record.log_time_ns),
            Classified::Ignored(reason) => unread.skip(reason),
            Classified::Unusable(reason) => r.skip(reason),
        }
        if r.buffered_samples() >= PIECE {
            let _ = r.take_series();
            let _ = r.transitions().len();
            let _ = r.take_tracks(r.latest_s() - 2.0);
        }
    }
    let replay = replay.unwrap_or_else(|| Replay::new(setup.clone(), profile, robots, 0, options));
    let analysis = replay.finish();
    load::reader_losses(&reader, &mut unread);
    let report = Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: logs.iter().map(LogSource::to_string).collect(),
            read,
            unread: &unread,
            truth: info.truth.as_ref(),
            timing_fit: opening.timing.as_ref(),
            noise_fit: opening.noise.as_ref(),
        },
    );
    let _ = (
        report.summary(),
        report.nothing_judged(),
        report.has_doubts(),
    );
    let _ = serde_json::to_vec(&report).expect("a report serialises");
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    std::fs::write(path(), data).expect("the scratch file can be written");
    if let Err(e) = analyze(path()) {
        let _ = format!("{e:#}");
    }
});
