//! The detector state an observer keeps per vehicle it hears ([`Pair`]),
//! with the broadcast whose control is still to be computed ([`Pending`]).

use super::{Evidence, Packet, RobotId, Verdict, ELEMENTS};
use crate::detect::cusign::Cusign;
use crate::detect::mre::Mre;
use crate::detect::sign_switch::SignSwitch;
use crate::model::{State, Vec2};
use crate::motion::MotionSample;
use crate::setup::DetectorSetup;

/// The sender's previous broadcast, kept until the next one arrives: its
/// control is computed then, once the teammate broadcasts it used (by the
/// timing rule) have had time to arrive.
#[derive(Clone, Debug, Default)]
pub(super) struct Pending {
    pub(super) valid: bool,
    /// Its control cannot be predicted ([`Packet::control_unknown`]).
    pub(super) unknown: bool,
    pub(super) stamp: f64,
    pub(super) state: State,
    pub(super) neighbors: Vec<RobotId>,
    pub(super) obstacles: Vec<Vec2>,
}

impl Pending {
    /// Keeps `p`, reusing the allocations.
    pub(super) fn set(&mut self, p: &Packet) {
        self.valid = true;
        self.unknown = p.control_unknown;
        self.stamp = p.stamp;
        self.state = p.state;
        self.neighbors.clone_from(&p.neighbors);
        self.obstacles.clone_from(&p.obstacles);
    }
}

#[derive(Clone, Debug)]
pub(super) struct Pair {
    pub(super) verdict: Verdict,
    pub(super) cusign: [Cusign; 4],
    pub(super) plus: [Mre; 4],
    pub(super) minus: [Mre; 4],
    pub(super) samples: u64,
    pub(super) pending: Pending,
    pub(super) last_stamp: Option<f64>,
    pub(super) prev_speed: Option<f64>,
    pub(super) switch: SignSwitch,
    pub(super) window: u32,
    pub(super) consistent: u32,
    pub(super) object_sum: Vec2,
    pub(super) object_weight: f64,
    /// The broadcast positions and speeds of the signature window.
    pub(super) motion: Vec<MotionSample>,
    /// When the pair entered hidden, s.
    pub(super) hidden_since: Option<f64>,
    /// A suspect whose broadcasts stopped (with `detector.no_way_back`):
    /// after they resume it is examined afresh. Its alarm rates inside their
    /// bounds for `detector.recovery` samples clear it; leaving them starts
    /// its signature window.
    pub(super) reexamine: bool,
}

/// CUSIGN per element as a pair starts (or restarts) it.
pub(super) fn fresh_cusign(setup: &DetectorSetup) -> [Cusign; 4] {
    std::array::from_fn(|_| Cusign::new(setup.mission.detector.tau))
}

impl Pair {
    pub(super) fn new(setup: &DetectorSetup) -> Self {
        let d = &setup.mission.detector;
        let s = &setup.mission.signature;
        Pair {
            verdict: Verdict::Trusted,
            cusign: fresh_cusign(setup),
            plus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_plus)),
            minus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_minus)),
            samples: 0,
            pending: Pending::default(),
            last_stamp: None,
            prev_speed: None,
            switch: SignSwitch::new(s.ell, setup.switch_rate),
            window: 0,
            consistent: 0,
            object_sum: Vec2::zeros(),
            object_weight: 0.0,
            motion: Vec::new(),
            hidden_since: None,
            reexamine: false,
        }
    }

    /// Restarts the detectors (not the verdict) after a gap.
    pub(super) fn restart(&mut self, setup: &DetectorSetup) {
        let (verdict, hidden_since) = (self.verdict, self.hidden_since);
        *self = Pair::new(setup);
        self.verdict = verdict;
        self.hidden_since = hidden_since;
    }

    pub(super) fn start_signature_watch(&mut self, setup: &DetectorSetup) {
        self.switch.reset(setup.switch_rate);
        self.window = 0;
        self.object_sum = Vec2::zeros();
        self.object_weight = 0.0;
        self.motion.clear();
    }

    /// The first alarm rate outside its bounds, element by element.
    pub(super) fn out_of_bounds(&self, setup: &DetectorSetup) -> Option<Evidence> {
        for (q, element) in ELEMENTS.iter().enumerate() {
            for (sign, mre, b) in [
                ("+", &self.plus[q], &setup.bounds_plus),
                ("-", &self.minus[q], &setup.bounds_minus),
            ] {
                let rate = mre.value();
                if !b.contains(rate) {
                    return Some(Evidence::AlarmRate {
                        element,
                        sign,
                        rate,
                        lower: b.lower,
                        upper: b.upper,
                    });
                }
            }
        }
        None
    }
}
