//! meshwatch-analyze: the pure core of meshwatch.
//!
//! It holds the model of Bonczek & Bezzo's resilient spring-damper mesh
//! (double integrator, steady-state Kalman filter, the primary control of
//! eq:spring_force, the Gabriel rule of eq:neighbor_set, the hidden model of
//! eq:signature_spring_force), the detectors of their section III (CUSIGN,
//! the MRE, the alarm-rate bounds, the sign-switch signature detector, the
//! object estimate), the per-observer detector bank that runs them on
//! received broadcasts ([`observer::Observer`]), and the mission file that
//! parameterises it all.
//!
//! It does no I/O and knows no file format: it takes decoded log records
//! ([`Broadcast`] and the other schema types) and returns decisions, events and series. Everything in it is
//! deterministic.
//!
//! ```
//! use meshwatch_analyze::{DetectorSetup, Mission};
//! let setup = DetectorSetup::new(&Mission::default());
//! // Lemma 1 at tau = 3: E[A+] = 1 / (tau (tau + 1)).
//! assert!((setup.expected_plus - 1.0 / 12.0).abs() < 1e-12);
//! ```

#![warn(missing_docs)]

mod calibrate;
mod clock;
mod detect;
mod fit;
mod frames;
mod lane;
mod links;
mod mission;
mod model;
mod motion;
mod neighbor_fit;
mod noise;
mod observer;
mod onboard;
mod prefetch;
mod probe;
mod replay;
mod report;
mod schema;
#[cfg(test)]
mod script;
mod setup;
mod sweep;
mod switch_rate;
mod topic_map;
mod truth;
mod unused;
mod witness;

pub use calibrate::{Calibration, EmpiricalRate};
pub use clock::{ClockMap, ClockOffset, ClockProbe};
pub use detect::bounds::AlarmBounds;
pub use detect::mre_distribution::{ExitRateBounds, MreDistribution};
pub use fit::{ElementFit, Misfit, OpeningStats, PairFit};
pub use frames::{FrameTree, Planar, Unplaced};
pub use lane::{GiveBack, Lane};
pub use links::{LinkFindings, LinkSample, TamperedLink};
pub use mission::{
    Computed, DetectorParams, HiddenParams, MapParams, Mission, MissionError, ModelParams,
    NoiseParams, ProcessModel, RobotParams, SignatureParams, TimingSetting, DEFAULT_NOISE,
};
pub use model::dynamics::DoubleIntegrator;
pub use model::gabriel::gabriel_neighbors;
pub use model::hidden::HiddenProfile;
pub use model::kalman::SteadyKalman;
pub use model::noise::NoiseSampler;
pub use model::springs::{hidden_control, primary_control};
pub use model::timing::{History, Lookup, Timing};
pub use model::{State, Vec2};
pub use motion::Motion;
pub use neighbor_fit::NeighborSpan;
pub use noise::{
    levels_for_spread, measured_spread, spreads_agree, theory_spread, NoiseFit, NoiseLevels,
    NOISE_TOLERANCE,
};
pub use observer::{
    Evidence, NoResidual, Observer, ObserverSink, Packet, PairSample, RobotId, Transition, Verdict,
    ELEMENTS,
};
pub use onboard::{Autonomy, Mode, ModeChange};
pub use probe::{RuleFit, TimingFit, TimingProbe};
pub use replay::{
    Analysis, Disagreement, ForensicAnalysis, LogEvent, MessageUse, ObjectEstimate, OwnedEvent,
    PairSeries, Placement, Profile, Replay, ReplayOptions, ResolvedBroadcast, RobotTable,
    RobotTracks, Track, WindowStats,
};
pub use report::{
    overall_verdicts, overall_verdicts_of, Accusation, DisagreementReport, EventReport, Fidelity,
    ForensicReport, ForensicRobot, FramesReport, InputDigest, LinkReport, LinkScore, MessageReport,
    ModelFitReport, NeighborSetReport, ObjectReport, PairFitReport, Parameters, Provenance, Report,
    ReportInput, RobotReport, RobotVerdict, Score, ScoreDefinitions, SpreadFinding, TimingReport,
};
pub use schema::{
    Broadcast, Header, Odometry, Pose, PoseStamped, Status, TfMessage, Time, TopicRole,
    TransformStamped, MOCAP_BRIDGES,
};
pub use setup::{mre_distribution, DetectorSetup, SetupSummary};
pub use sweep::{
    measure, rank, settings, to_csv, Grid, RateBounds, RateDistribution, Row, RATE_BINS,
};
pub use switch_rate::SwitchCalibration;
pub use topic_map::{
    match_pattern, FieldShape, MappedField, MappedRole, MappingError, MessagePath, Step,
    TopicMapping,
};
pub use truth::{AttackWindow, Discovery, GroundTruth, ObjectTruth, TaskTruth};
pub use unused::{LostCount, Unused};
pub use witness::{Witness, Witnessed};
