//! Where an observer's outputs go ([`ObserverSink`]): its transitions, the
//! detector state of each pair after each sample ([`PairSample`]), and the
//! broadcasts that gave no residual ([`NoResidual`]).

use serde::Serialize;

use super::{RobotId, Transition, Verdict};

/// The detector state of one pair after one sample, for series.
#[derive(Clone, Debug, PartialEq)]
pub struct PairSample {
    /// The broadcast's stamp, s.
    pub stamp: f64,
    /// The observing vehicle `i`.
    pub observer: RobotId,
    /// The vehicle observed, `j`.
    pub subject: RobotId,
    /// The residual `r_ij` (eq:prediction_residual) per element.
    pub residual: [f64; 4],
    /// The CUSIGN test variables `S+` per element.
    pub s_plus: [i32; 4],
    /// The CUSIGN test variables `S-` per element.
    pub s_minus: [i32; 4],
    /// The alarm rates `A_hat+` per element (the MRE).
    pub a_plus: [f64; 4],
    /// The alarm rates `A_hat-` per element.
    pub a_minus: [f64; 4],
    /// CUSIGN alarms `zeta+`, `zeta-` of this sample.
    pub alarm_plus: [bool; 4],
    /// Per element, whether `S-` raised an alarm in this sample.
    pub alarm_minus: [bool; 4],
    /// `H_hat`, while the pair's sign-switch detector runs.
    pub switch_rate: Option<f64>,
    /// The per-step object estimate, while it is being made.
    pub object: Option<[f64; 2]>,
    /// The pair's verdict after the sample.
    pub verdict: Verdict,
}

/// Where an observer's outputs go. Every method has a no-op default.
pub trait ObserverSink {
    /// A verdict changed.
    fn transition(&mut self, _t: &Transition) {}
    /// A residual was formed and fed to the detectors.
    fn sample(&mut self, _s: &PairSample) {}
    /// A broadcast that could not be used, with the reason.
    fn no_residual(&mut self, _observer: RobotId, _subject: RobotId, _reason: NoResidual) {}
    /// A residual formed under the `k`-th of the rules the observer also
    /// forms them under ([`Observer::also_under`]), of the pair
    /// `(observer, subject)`, with whether CUSIGN alarmed (either sign) on
    /// each element.
    ///
    /// [`Observer::also_under`]: super::Observer::also_under
    fn sample_beside(
        &mut self,
        _k: usize,
        _pair: (RobotId, RobotId),
        _residual: &[f64; 4],
        _alarms: [bool; 4],
    ) {
    }
}

/// Collects transitions only.
impl ObserverSink for Vec<Transition> {
    fn transition(&mut self, t: &Transition) {
        self.push(t.clone());
    }
}

/// Why a broadcast gave no residual.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NoResidual {
    /// Its stamp is not after the previous broadcast's: duplicated or late.
    StaleStamp,
    /// Not every member of its neighbour set had been heard: no prediction.
    NeighborsUnheard,
    /// NaN or infinite values.
    NonFinite,
    /// A teammate's broadcast that its control used is not in the log (the
    /// recorder lost it, or this observer never received it): the control
    /// cannot be predicted, and an older broadcast would bias the residual.
    NeighborRecordMissing,
    /// A teammate whose odometry the log holds but whose frame its transform
    /// tree does not place may have been in range of the control (odometry
    /// profile): its control cannot be predicted.
    TeammateUnplaced,
    /// The previous broadcast was missed (more than 1.5 periods since the
    /// last one heard): the prediction spans a control update `i` cannot
    /// know, so no residual is formed; the next one is.
    MissedBroadcast,
}
