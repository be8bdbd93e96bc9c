//! What an observer decides of each vehicle it hears: a [`Verdict`], and
//! each change of it as a [`Transition`] with its [`Evidence`].

use serde::Serialize;

use super::RobotId;
use crate::motion::Motion;

/// What observer `i` holds of vehicle `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Used in `i`'s control graph.
    Trusted,
    /// An alarm rate left its bounds: in `R_i`, watched for the hidden signature.
    Suspect,
    /// Showed the hidden signature: following the hidden model, not in `R_i`.
    Hidden,
    /// No signature at the end of the window: in `R_i`.
    Compromised,
}

impl Verdict {
    /// The verdict's name, as the report writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Trusted => "trusted",
            Verdict::Suspect => "suspect",
            Verdict::Hidden => "hidden",
            Verdict::Compromised => "compromised",
        }
    }

    /// In `R_i`: not used in `i`'s control graph (eq:neighbor_set).
    pub fn isolated(self) -> bool {
        matches!(self, Verdict::Suspect | Verdict::Compromised)
    }
}

/// Names of the residual elements `q`.
pub const ELEMENTS: [&str; 4] = ["px", "py", "vx", "vy"];

/// Why a pair changed verdict.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Evidence {
    /// An alarm rate left `[Omega-, Omega+]`.
    AlarmRate {
        /// The residual element, one of [`ELEMENTS`].
        element: &'static str,
        /// `+` for `A_hat+`, `-` for `A_hat-`.
        sign: &'static str,
        /// The alarm rate.
        rate: f64,
        /// `Omega-`.
        lower: f64,
        /// `Omega+`.
        upper: f64,
    },
    /// A broadcast carried NaN or infinite values.
    NonFinite,
    /// `H_hat` inside `[Psi-, Psi+]` at the end of the window, with motion
    /// the hidden model explains.
    Signature {
        /// `H_hat`.
        rate: f64,
        /// `Psi-`.
        lower: f64,
        /// `Psi+`.
        upper: f64,
        /// The object estimate (eq:object_estimate) made over the window,
        /// when the vehicle moved.
        object: Option<[f64; 2]>,
        /// Its motion over the window.
        motion: Motion,
    },
    /// At the end of the window, `H_hat` outside `[Psi-, Psi+]`, or motion
    /// the hidden model does not explain (at rest, or not decaying).
    NoSignature {
        /// `H_hat`.
        rate: f64,
        /// `Psi-`.
        lower: f64,
        /// `Psi+`.
        upper: f64,
        /// Its motion over the window.
        motion: Motion,
    },
    /// Every alarm rate inside its bounds for this many samples.
    Consistent {
        /// The consistent samples in a row (`detector.recovery`).
        samples: u32,
    },
    /// The pair's broadcasts stopped for longer than `detector.restart_gap`
    /// (out of range, or silent), and `detector.no_way_back` is off: an
    /// undecided suspicion is dropped, and the detectors restart when
    /// broadcasts resume.
    LostContact {
        /// How long the broadcasts had stopped, s.
        silent_s: f64,
    },
    /// Hidden for longer than a task and its aftermath last
    /// (`hidden.task_duration`, three MRE pseudo-windows and a signature
    /// window) with its alarm rates still outside their
    /// bounds: whatever it follows, it is not the hidden model's task any
    /// more, and it is watched again.
    TaskOverdue {
        /// How long it had been hidden, s.
        hidden_s: f64,
    },
}

/// A verdict transition of one pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// Stamp of the broadcast that caused it, s.
    pub stamp: f64,
    /// The observing vehicle `i`.
    pub observer: RobotId,
    /// The vehicle observed, `j`.
    pub subject: RobotId,
    /// The verdict left.
    pub from: Verdict,
    /// The verdict entered.
    pub to: Verdict,
    /// Why.
    pub evidence: Evidence,
}
