//! meshwatch-viz on a small synthetic replay: a headless `.rrd`, written
//! atomically, and the errors a user can meet.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use meshwatch_analyze::DetectorSetup;
use meshwatch_analyze::Mission;
use meshwatch_analyze::{
    Analysis, LogEvent, MessageUse, Profile, Replay, ReplayOptions, RobotTable,
};
use meshwatch_analyze::{Broadcast, Header, Time};
use meshwatch_analyze::{Report, ReportInput};
use meshwatch_viz::{draw, DrawInput, DrawOptions, Sink, VizError};

const START_NS: i64 = 1_700_000_000_000_000_000;
const NAMES: [&str; 3] = ["robot1", "robot2", "robot3"];

/// Three robots in a column moving along x at 1 m/s, each hearing the
/// others for 6 s.
fn replay() -> (Analysis, Report, Arc<DetectorSetup>) {
    let setup = Arc::new(DetectorSetup::new(&Mission::default()));
    let mut r = Replay::new(
        setup.clone(),
        Profile::Received,
        RobotTable::new(&NAMES),
        START_NS as u64,
        ReplayOptions {
            series: true,
            trails: true,
            ..ReplayOptions::default()
        },
    );
    for k in 0..60i64 {
        let stamp = Time::from_nanos(START_NS + k * 100_000_000);
        for me in NAMES {
            for (j, other) in NAMES.iter().enumerate() {
                if *other == me {
                    continue;
                }
                let msg = Broadcast {
                    header: Header {
                        stamp,
                        frame_id: "world".into(),
                    },
                    sender: other.to_string(),
                    receiver: me.to_string(),
                    position: [0.1 * k as f64, 1.5 * j as f64, 0.0],
                    velocity: [1.0, 0.0, 0.0],
                    ..Broadcast::default()
                };
                r.push(LogEvent::Received {
                    robot: me,
                    msg: &msg,
                });
            }
        }
    }
    let a = r.finish();
    let report = Report::build(
        &a,
        &setup,
        ReportInput {
            logs: vec!["synthetic".into()],
            read: 0,
            unread: &MessageUse::default(),
            truth: None,
            timing_fit: None,
            noise_fit: None,
        },
    );
    (a, report, setup)
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("the target dir is writable");
    dir
}

#[test]
fn an_rrd_is_written_whole_under_its_name_and_nothing_else_is_left() {
    let (a, report, setup) = replay();
    let input = DrawInput {
        analysis: &a,
        report: &report,
        setup: &setup,
        truth: None,
        name: "synthetic",
    };
    let dir = scratch("viz_draw_rrd");
    let out = dir.join("run.rrd");
    let stats = draw(&input, Sink::Rrd(out.clone()), &DrawOptions::default())
        .expect("drawing to a file works");
    let size = std::fs::metadata(&out).expect("the file exists").len();
    assert_eq!(stats.bytes, Some(size));
    assert!(size > 1000, "{size} bytes");
    // 3 robots x (position, velocity, trail) at least, and 6 monitored pairs.
    assert!(stats.entities >= 9 + 6, "{stats:?}");
    assert!(stats.rows > 0);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .expect("the dir exists")
        .map(|e| {
            e.expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(names, ["run.rrd"]);
}

#[test]
fn an_rrd_in_a_missing_directory_is_an_error_naming_the_path() {
    let (a, report, setup) = replay();
    let input = DrawInput {
        analysis: &a,
        report: &report,
        setup: &setup,
        truth: None,
        name: "synthetic",
    };
    let out = scratch("viz_draw_missing").join("no/such/dir/run.rrd");
    let err = draw(&input, Sink::Rrd(out), &DrawOptions::default()).unwrap_err();
    assert!(matches!(err, VizError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("no/such/dir"), "{err}");
}

#[test]
fn an_observer_that_is_not_in_the_log_is_refused() {
    let (a, report, setup) = replay();
    let input = DrawInput {
        analysis: &a,
        report: &report,
        setup: &setup,
        truth: None,
        name: "synthetic",
    };
    let out = scratch("viz_draw_observer").join("run.rrd");
    let options = DrawOptions {
        observer: Some("robot9".into()),
        ..DrawOptions::default()
    };
    let err = draw(&input, Sink::Rrd(out.clone()), &options).unwrap_err();
    assert!(matches!(err, VizError::UnknownObserver { .. }), "{err:?}");
    assert!(!out.exists());
}
