//! The detector state an observer keeps per vehicle it hears ([`Pair`]),
//! and the latest broadcasts it heard from each ([`Heard`]).

use super::{Evidence, Packet, Verdict, ELEMENTS};
use crate::detect::cusign::Cusign;
use crate::detect::mre::Mre;
use crate::detect::sign_switch::SignSwitch;
use crate::model::{State, Vec2};
use crate::setup::DetectorSetup;

#[derive(Clone, Debug)]
pub(super) struct Pending {
    pub(super) stamp: f64,
    pub(super) state: State,
    pub(super) control: Vec2,
}

#[derive(Clone, Debug)]
pub(super) struct Pair {
    pub(super) verdict: Verdict,
    pub(super) cusign: [Cusign; 4],
    pub(super) plus: [Mre; 4],
    pub(super) minus: [Mre; 4],
    pub(super) samples: u64,
    pub(super) pending: Option<Pending>,
    pub(super) last_stamp: Option<f64>,
    pub(super) prev_speed: Option<f64>,
    pub(super) switch: SignSwitch,
    pub(super) window: u32,
    pub(super) consistent: u32,
    pub(super) object_sum: Vec2,
    pub(super) object_weight: f64,
}

impl Pair {
    pub(super) fn new(setup: &DetectorSetup) -> Self {
        let d = &setup.mission.detector;
        let s = &setup.mission.signature;
        Pair {
            verdict: Verdict::Trusted,
            cusign: std::array::from_fn(|_| Cusign::new(d.tau)),
            plus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_plus)),
            minus: std::array::from_fn(|_| Mre::new(d.ell, setup.expected_minus)),
            samples: 0,
            pending: None,
            last_stamp: None,
            prev_speed: None,
            switch: SignSwitch::new(s.ell, setup.switch_rate),
            window: 0,
            consistent: 0,
            object_sum: Vec2::zeros(),
            object_weight: 0.0,
        }
    }

    /// Restarts the detectors (not the verdict) after a gap.
    pub(super) fn restart(&mut self, setup: &DetectorSetup) {
        let verdict = self.verdict;
        *self = Pair::new(setup);
        self.verdict = verdict;
    }

    pub(super) fn start_signature_watch(&mut self, setup: &DetectorSetup) {
        self.switch.reset(setup.switch_rate);
        self.window = 0;
        self.object_sum = Vec2::zeros();
        self.object_weight = 0.0;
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

/// The latest two broadcasts heard from one sender, newest last.
#[derive(Clone, Debug, Default)]
pub(super) struct Heard {
    slots: [Packet; 2],
    filled: usize,
    newest: usize,
}

impl Heard {
    pub(super) fn push(&mut self, p: &Packet) {
        if self.filled > 0 && p.stamp <= self.slots[self.newest].stamp {
            return; // out of order or repeated: keep the newer
        }
        let slot = if self.filled == 0 { 0 } else { 1 - self.newest };
        // clone_from reuses the slot's allocations.
        self.slots[slot].clone_from(p);
        self.newest = slot;
        self.filled = (self.filled + 1).min(2);
    }

    /// The newest broadcast stamped strictly before `t`.
    pub(super) fn before(&self, t: f64) -> Option<&Packet> {
        let newest = &self.slots[self.newest];
        if self.filled >= 1 && newest.stamp < t {
            return Some(newest);
        }
        let older = &self.slots[1 - self.newest];
        (self.filled == 2 && older.stamp < t).then_some(older)
    }
}
