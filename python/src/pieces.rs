//! A campaign's pieces: `tune` split by log (one piece per log and
//! setting, made where the log lies), and merged back with tune's own
//! aggregation.
//!
//! A piece is what `measure` reads of one report (the promised rate, the
//! robots isolated, the score), so that it can cross machines as Arrow
//! columns; the merge makes a report of each piece again (the empty
//! report's other fields) and calls the library's `measure` and `rank`, as
//! `meshwatch tune` does over the logs in the order given. The Python tests
//! compare the merged rows with `meshwatch tune`'s, row for row: a field
//! `measure` comes to read and a piece does not carry shows there.

use std::collections::{BTreeMap, HashMap};

use anyhow::Result;
use meshwatch::{decode, replay_one, MissionOptions, Setting};
use meshwatch_analyze::{
    measure, rank, DetectorSetup, GroundTruth, MessageUse, Mission, Profile, Replay, ReplayOptions,
    Report, ReportInput, RobotReport, RobotTable, RobotVerdict, Row, Score, ScoreDefinitions,
};

/// One log under one setting: what `measure` needs of its report, or why
/// there is none.
#[derive(Clone, Debug)]
pub(crate) struct Piece {
    pub(crate) log: String,
    pub(crate) setting: Setting,
    pub(crate) outcome: std::result::Result<PieceScore, String>,
}

/// What `measure` reads of one report, and a little context for the
/// campaign's dataset.
#[derive(Clone, Debug)]
pub(crate) struct PieceScore {
    /// `parameters.computed.false_isolations_per_pair_hour`.
    pub(crate) promised_per_pair_hour: f64,
    /// The robots some teammate isolated, with who did (`isolated_by`).
    pub(crate) isolated_by: BTreeMap<String, Vec<String>>,
    pub(crate) score: Option<Score>,
    pub(crate) duration_s: f64,
    pub(crate) messages_read: u64,
    pub(crate) robots: usize,
    pub(crate) profile: &'static str,
}

impl PieceScore {
    fn of(r: Report) -> PieceScore {
        PieceScore {
            promised_per_pair_hour: r.parameters.computed.false_isolations_per_pair_hour,
            isolated_by: r
                .robots
                .iter()
                .filter(|(_, v)| !v.isolated_by.is_empty())
                .map(|(k, v)| (k.clone(), v.isolated_by.clone()))
                .collect(),
            duration_s: r.duration_s,
            messages_read: r.messages.read,
            robots: r.robots.len(),
            profile: r.profile,
            score: r.score,
        }
    }
}

/// Decodes `log` once (as `tune` does) and replays it under each setting:
/// one piece per setting, in order. A log that cannot be decoded gives a
/// piece with tune's error for every setting, never an exception.
pub(crate) fn pieces(log: &str, settings: &[Setting], mission: &MissionOptions) -> Vec<Piece> {
    let piece = |setting: &Setting, outcome| Piece {
        log: log.to_string(),
        setting: setting.clone(),
        outcome,
    };
    let loaded =
        match crate::calls::log_arguments(&[log.to_string()]).and_then(|p| decode(&p, mission)) {
            Ok(mut l) => l.remove(0),
            Err(e) => {
                let message = format!("{e:#}");
                return settings
                    .iter()
                    .map(|s| piece(s, Err(message.clone())))
                    .collect();
            }
        };
    settings
        .iter()
        .map(|s| {
            let outcome = replay_one(&loaded, mission, s, false)
                .map(|(r, _)| PieceScore::of(r))
                .map_err(|e| format!("{e:#}"));
            piece(s, outcome)
        })
        .collect()
}

/// What a merge found missing or failed.
#[derive(Clone, Debug, Default)]
pub(crate) struct MergeNotes {
    /// (log, setting) with no piece at all.
    pub(crate) missing: Vec<(String, Setting)>,
    /// (log, setting, error): left out of the rows, as a log `tune` could
    /// not read would have stopped it.
    pub(crate) errors: Vec<(String, Setting, String)>,
}

/// The report of an empty log with (empty) ground truth: every field a
/// piece does not carry, and the score's definitions. Made once per merge
/// (the default mission's setup costs about 80 ms in a debug build).
pub(crate) fn empty_report() -> Report {
    let setup = std::sync::Arc::new(DetectorSetup::new(&Mission::default()));
    let analysis = Replay::new(
        setup.clone(),
        Profile::Received,
        RobotTable::new(&[] as &[String]),
        0,
        ReplayOptions::default(),
    )
    .finish();
    let truth = GroundTruth::default();
    Report::build(
        &analysis,
        &setup,
        ReportInput {
            logs: Vec::new(),
            read: 0,
            unread: &MessageUse::default(),
            truth: Some(&truth),
            timing_fit: None,
            noise_fit: None,
        },
    )
}

/// The report `measure` reads a piece as: the empty report with the
/// piece's promise, isolations and score.
fn report_of(piece: &PieceScore, empty: &Report) -> Report {
    let mut r = empty.clone();
    r.parameters.computed.false_isolations_per_pair_hour = piece.promised_per_pair_hour;
    r.profile = piece.profile;
    r.duration_s = piece.duration_s;
    r.messages.read = piece.messages_read;
    // Only `isolated_by` is carried (the rest of a robot's report is not
    // read by `measure`).
    r.robots = piece
        .isolated_by
        .iter()
        .map(|(robot, by)| {
            let report = RobotReport {
                verdict: RobotVerdict::Suspect,
                isolated_by: by.clone(),
                first_isolation_s: None,
                compromised_by: Vec::new(),
                signature_seen_by: Vec::new(),
                observers: BTreeMap::new(),
                accusations: Vec::new(),
            };
            (robot.clone(), report)
        })
        .collect();
    r.score = piece.score.clone();
    r
}

/// The definitions every score carries (the library's own), from
/// [`empty_report`].
pub(crate) fn score_definitions(empty: &Report) -> ScoreDefinitions {
    empty
        .score
        .as_ref()
        .expect("a report with ground truth has a score")
        .definitions
        .clone()
}

fn setting_key(s: &[(String, String)]) -> Vec<(String, String)> {
    let mut k = s.to_vec();
    k.sort();
    k
}

/// The rows `tune` gives over `logs` (in that order) and `settings` (in
/// grid order), from pieces: per setting, `measure` over the pieces'
/// reports in log order, then `rank`. Pieces with an error are left out
/// (and listed); a missing piece is listed, and its setting's row is made
/// from what is there.
pub(crate) fn merge(
    settings: &[Setting],
    logs: &[String],
    pieces: Vec<Piece>,
    empty: &Report,
) -> (Vec<Row>, MergeNotes) {
    let mut by: HashMap<(Vec<(String, String)>, String), Piece> = HashMap::new();
    for p in pieces {
        by.insert((setting_key(&p.setting), p.log.clone()), p);
    }
    let mut notes = MergeNotes::default();
    let mut rows = Vec::with_capacity(settings.len());
    for s in settings {
        let key = setting_key(s);
        let mut reports = Vec::with_capacity(logs.len());
        for log in logs {
            match by.get(&(key.clone(), log.clone())) {
                None => notes.missing.push((log.clone(), s.clone())),
                Some(Piece {
                    outcome: Err(e), ..
                }) => notes.errors.push((log.clone(), s.clone(), e.clone())),
                Some(Piece { outcome: Ok(p), .. }) => reports.push(report_of(p, empty)),
            }
        }
        rows.push(measure(s, &reports));
    }
    rank(&mut rows);
    (rows, notes)
}

/// The settings of `--grid` specs (their product, in tune's order),
/// checked against the default mission, the mission file and the fixed
/// overrides before any log is read, so that a bad grid fails at once with
/// tune's message.
pub(crate) fn grid_settings(grids: &[String], mission: &MissionOptions) -> Result<Vec<Setting>> {
    anyhow::ensure!(!grids.is_empty(), "no grid given");
    let all = meshwatch_analyze::settings(&meshwatch::parse_grids(grids)?);
    let file = mission.file_text()?;
    for s in &all {
        Mission::layered(None, file.as_deref(), &mission.sets_with(s))?;
    }
    Ok(all)
}
