//! What an observer decides of each vehicle it hears: a [`Verdict`], and
//! each change of it as a [`Transition`] with its [`Evidence`].

use serde::Serialize;

use super::RobotId;

/// What observer `i` holds of vehicle `j`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Trusted,
    Suspect,
    Hidden,
    Compromised,
}

impl Verdict {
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
        element: &'static str,
        sign: &'static str,
        rate: f64,
        lower: f64,
        upper: f64,
    },
    /// A broadcast carried NaN or infinite values.
    NonFinite,
    /// `H_hat` inside `[Psi-, Psi+]` at the end of the window.
    Signature {
        rate: f64,
        lower: f64,
        upper: f64,
        object: Option<[f64; 2]>,
    },
    /// `H_hat` outside `[Psi-, Psi+]` at the end of the window.
    NoSignature { rate: f64, lower: f64, upper: f64 },
    /// Every alarm rate inside its bounds for this many samples.
    Consistent { samples: u32 },
    /// The pair's broadcasts stopped for longer than `detector.restart_gap`
    /// (out of range, or silent): an undecided suspicion is dropped, and the
    /// detectors restart when broadcasts resume.
    LostContact { silent_s: f64 },
}

/// A verdict transition of one pair.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Transition {
    /// Stamp of the broadcast that caused it, s.
    pub stamp: f64,
    pub observer: RobotId,
    pub subject: RobotId,
    pub from: Verdict,
    pub to: Verdict,
    pub evidence: Evidence,
}
