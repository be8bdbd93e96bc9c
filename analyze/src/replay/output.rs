//! What a replay hands out: the [`Analysis`] at its end (decisions,
//! object estimates, message accounting, the fidelity of on-board
//! decisions), and the detector series and tracks a viewer draws, whole or
//! taken in pieces.

use std::collections::BTreeMap;

use serde::Serialize;

use super::Profile;
use super::RobotTable;
use crate::clock::ClockMap;
use crate::fit::OpeningStats;
use crate::model::State;
use crate::neighbor_fit::NeighborSpan;
use crate::observer::{NoResidual, RobotId, Transition, Verdict};
use crate::unused::Unused;

/// Empirical statistics of the detectors over a time window, pooled over
/// pairs, per element `q` and sign (index `2 q + (0 for +, 1 for -)`). Only
/// samples of pairs that have run for at least `3 ell` samples count, so that
/// the MRE has forgotten its start at `E[A]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct WindowStats {
    /// Samples counted.
    pub samples: [u64; 8],
    /// Samples with a CUSIGN alarm.
    pub alarms: [u64; 8],
    /// Sum and sum of squares of `A_hat`.
    pub sum: [f64; 8],
    /// Sum of squares of `A_hat`.
    pub sum_sq: [f64; 8],
    /// Residual signs per element, and how often they switched
    /// (eq:Sign_Switch applied to the inter-vehicle residual).
    pub sign_samples: [u64; 4],
    /// Residual signs that switched from the element's previous sign.
    pub sign_switches: [u64; 4],
    /// Positive residual signs.
    pub positive: [u64; 4],
    /// `|r|` per element, for the residual spread (the noise levels that
    /// give it); at most [`WindowStats::SPREAD_CAP`] each.
    #[serde(skip)]
    pub abs_residual: [Vec<f64>; 4],
}

impl WindowStats {
    /// Residuals per element kept for the spread: 100 minutes of a
    /// ten-robot team at 10 Hz.
    pub const SPREAD_CAP: usize = 5_400_000;

    /// The robust residual spread `[position, velocity]` (median `|r|` over
    /// 0.6745, each axis averaged), when there are residuals.
    pub fn spread(&self) -> Option<[f64; 2]> {
        let sd = |q: usize| crate::fit::robust_sd(&self.abs_residual[q]);
        let s = [0.5 * (sd(0) + sd(1)), 0.5 * (sd(2) + sd(3))];
        s.iter().all(|x| x.is_finite() && *x > 0.0).then_some(s)
    }
}

/// One pair's detector series, columnar.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PairSeries {
    /// The observing vehicle.
    pub observer: RobotId,
    /// The vehicle observed.
    pub subject: RobotId,
    /// Stamps of the samples, s.
    pub t_s: Vec<f64>,
    /// `A_hat+` and `A_hat-` per element `[px, py, vx, vy]`.
    pub a_plus: [Vec<f64>; 4],
    /// `A_hat-` per element.
    pub a_minus: [Vec<f64>; 4],
    /// `S+` per element.
    pub s_plus: [Vec<i32>; 4],
    /// `S-` per element.
    pub s_minus: [Vec<i32>; 4],
    /// The residual `r_ij` per element.
    pub residual: [Vec<f64>; 4],
    /// `H_hat`, NaN while the sign-switch detector does not run.
    pub switch_rate: Vec<f64>,
    /// The pair's verdict after each sample.
    pub verdict: Vec<Verdict>,
}

impl PairSeries {
    /// An empty series of `observer` watching `subject`, with room for `n`
    /// samples in every column.
    pub fn with_capacity(observer: RobotId, subject: RobotId, n: usize) -> Self {
        let col = || Vec::with_capacity(n);
        PairSeries {
            observer,
            subject,
            t_s: col(),
            a_plus: std::array::from_fn(|_| col()),
            a_minus: std::array::from_fn(|_| col()),
            s_plus: std::array::from_fn(|_| Vec::with_capacity(n)),
            s_minus: std::array::from_fn(|_| Vec::with_capacity(n)),
            residual: std::array::from_fn(|_| col()),
            switch_rate: col(),
            verdict: Vec::with_capacity(n),
        }
    }
}

/// One robot's positions over time, columnar.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Track {
    /// Stamps, s.
    pub t_s: Vec<f64>,
    /// Positions x, m.
    pub x: Vec<f64>,
    /// Positions y, m.
    pub y: Vec<f64>,
    /// Velocities x, m/s.
    pub vx: Vec<f64>,
    /// Velocities y, m/s.
    pub vy: Vec<f64>,
}

impl Track {
    pub(super) fn push(&mut self, t: f64, s: &State) {
        self.t_s.push(t);
        self.x.push(s[0]);
        self.y.push(s[1]);
        self.vx.push(s[2]);
        self.vy.push(s[3]);
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Whether the track has no point.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// What the log shows of one robot's motion.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RobotTracks {
    /// Its broadcasts as received (after any tampering), one per stamp.
    pub broadcast: Track,
    /// Its broadcast neighbour set at each broadcast stamp.
    pub neighbors: Vec<Vec<RobotId>>,
    /// Its own estimate (`/<r>/odom`), world frame.
    pub estimate: Track,
    /// Its true pose, when the log has it.
    pub truth: Track,
}

/// An object estimate (eq:object_estimate) an observer made from a
/// recognised signature.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObjectEstimate {
    /// When the signature was recognised, s.
    pub t_s: f64,
    /// Who made the estimate.
    pub observer: RobotId,
    /// The vehicle whose signature it read.
    pub source: RobotId,
    /// The estimated object position x, m.
    pub x: f64,
    /// The estimated object position y, m.
    pub y: f64,
}

/// An on-board decision (`/<r>/status`) the replay did not reproduce.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    /// The stamp of the status message, s.
    pub t_s: f64,
    /// The robot that logged it.
    pub robot: RobotId,
    /// `R_i` as the robot logged it.
    pub on_board: Vec<RobotId>,
    /// `R_i` as the replay has it at that time.
    pub replay: Vec<RobotId>,
}

/// Messages given to the replay (or read by its caller) and what became of
/// them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MessageUse {
    /// Messages the replay used.
    pub used: u64,
    /// Messages not used, by why.
    pub skipped: BTreeMap<Unused, u64>,
}

impl MessageUse {
    /// Counts one message not used for `reason`.
    pub fn skip(&mut self, reason: Unused) {
        self.count(reason, 1);
    }

    /// Counts `n` messages not used for `reason`; with `n = 0` the reason
    /// is still listed (a warning loses nothing but is reported).
    pub fn count(&mut self, reason: Unused, n: u64) {
        *self.skipped.entry(reason).or_default() += n;
    }

    /// Whether every message not used lies outside the log schema
    /// ([`Unused::is_expected`]): the run is complete.
    pub fn is_complete(&self) -> bool {
        self.skipped.keys().all(Unused::is_expected)
    }
}

/// The result of a replay.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// The robots of the log, by id.
    pub robots: RobotTable,
    /// The input profile it ran.
    pub profile: Profile,
    /// Log time of the first message, ns since the epoch.
    pub start_ns: u64,
    /// Stamp of the last message, s.
    pub end_s: f64,
    /// Every verdict transition, in the order they happened.
    pub transitions: Vec<Transition>,
    /// The object estimates of recognised signatures.
    pub object_estimates: Vec<ObjectEstimate>,
    /// The detector series not yet taken ([`crate::Replay::take_series`]).
    pub series: Vec<PairSeries>,
    /// The tracks not yet taken ([`crate::Replay::take_tracks`]), by robot id.
    pub tracks: Vec<RobotTracks>,
    /// The final verdict of every pair that was monitored.
    pub final_verdicts: BTreeMap<(RobotId, RobotId), Verdict>,
    /// Pairs whose detectors produced at least one residual, with the number
    /// of residuals.
    pub monitored: BTreeMap<(RobotId, RobotId), u64>,
    /// Per pair, residual samples with each alarm rate outside its bounds,
    /// indexed `2 q + (0 for A_hat+, 1 for A_hat-)`, `q` over `[px, py, vx, vy]`.
    pub outside_bounds: BTreeMap<(RobotId, RobotId), [u64; 8]>,
    /// With [`crate::ReplayOptions::window`]: the detectors' empirical statistics.
    pub window_stats: Option<WindowStats>,
    /// On-board status messages compared with the replay.
    pub status_compared: u64,
    /// The on-board decisions the replay did not reproduce.
    pub disagreements: Vec<Disagreement>,
    /// Messages used and not used by the replay itself.
    pub messages: MessageUse,
    /// Broadcasts that gave no residual, by reason (not lost: a broadcast
    /// still updates what the observer heard).
    pub no_residual: BTreeMap<NoResidual, u64>,
    /// Odometry profile: per robot, when its inferred neighbour set changed
    /// (empty: every teammate in range throughout).
    pub neighbor_spans: Vec<Vec<NeighborSpan>>,
    /// Per pair, the residual statistics of its opening (before its first
    /// verdict change), for the model-fit check.
    pub openings: BTreeMap<(RobotId, RobotId), OpeningStats>,
    /// Neighbour look-ups of the predictions, and those that found a
    /// teammate broadcast stamped at the predicted robot's own stamp.
    pub lookups: (u64, u64),
    /// Each robot's clock on the log's time base, as the replay used it.
    pub clocks: ClockMap,
    /// The world frame odometry was placed in, when the log's transform
    /// tree placed any (`frames`).
    pub world_frame: Option<String>,
    /// How each robot's odometry was placed in the world frame, by id.
    pub placements: Vec<Option<Placement>>,
    /// What the true poses witnessed of the broadcasts, when the log has
    /// true poses (motion capture).
    pub witnessed: Option<crate::witness::Witnessed>,
    /// The forensic view (received profile, [`crate::ReplayOptions::forensic`]):
    /// every robot judged on what it received, and the links whose copies
    /// differ. The fields above are the robots' own view, on board.
    pub forensic: Option<ForensicAnalysis>,
}

/// What happened, as the recording shows it: each robot's control predicted
/// from its own received copies, and the copies of every broadcast compared
/// across its receivers (`links`).
#[derive(Clone, Debug)]
pub struct ForensicAnalysis {
    /// Every verdict transition of the forensic observers.
    pub transitions: Vec<Transition>,
    /// Their final verdict of every pair monitored.
    pub final_verdicts: BTreeMap<(RobotId, RobotId), Verdict>,
    /// Residuals per pair.
    pub monitored: BTreeMap<(RobotId, RobotId), u64>,
    /// Per pair, residual samples with each alarm rate outside its bounds
    /// (as [`Analysis::outside_bounds`]).
    pub outside_bounds: BTreeMap<(RobotId, RobotId), [u64; 8]>,
    /// Broadcasts that gave no residual, by reason.
    pub no_residual: BTreeMap<NoResidual, u64>,
    /// The links found tampered with.
    pub links: crate::links::LinkFindings,
    /// Robots whose control was predicted from the observers' copies: the
    /// log has no `/<r>/received` of theirs.
    pub inputs_from_observer: Vec<RobotId>,
}

/// How a robot's odometry was placed in the world frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Placement {
    /// `tf` (up the log's transform tree), `odom_origin` (the mission's
    /// `[robots.<r>] odom_origin`) or `as_logged` (its frame taken as the
    /// world's: the log's tree says nothing of it).
    pub by: &'static str,
    /// The frames it went up, from its odometry's `header.frame_id` to the
    /// world frame (`tf` only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub chain: Vec<String>,
    /// Odometry messages placed so.
    pub messages: u64,
}
