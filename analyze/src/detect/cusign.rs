//! The Cumulative Sign (CUSIGN) detector of the paper's `pro:CUSIGN`.
//!
//! One [`Cusign`] watches one element `q` of one inter-vehicle residual
//! `r_ij` (eq:prediction_residual). It keeps two test variables that count
//! runs of like-signed residuals:
//!
//! ```text
//! S+(k) = max(0, S+(k-1) + sgn r(k))      alarm zeta+ = 1 when S+(k) = tau, then S+(k) = 0
//! S-(k) = min(0, S-(k-1) + sgn r(k))      alarm zeta- = 1 when S-(k) = -tau, then S-(k) = 0
//! ```
//!
//! *Resolved ambiguity (docs/model.md, *Resolved ambiguities*):* the paper
//! writes the reset as "if `S(k-1) = tau`", which would hold the variable at
//! `tau` for one sample and raise the alarm a sample late. We raise the alarm
//! at the sample where the variable reaches the threshold and reset it in that
//! same sample; with this reading the Markov chain of Lemma
//! `lem:CUSIGN_exp_AR` (see [`super::chain`]) is exact.
//!
//! The detector only counts signs; it does not know what the alarm rate
//! should be nor decide anything. The alarms go to an MRE
//! ([`super::mre::Mre`], eq:MRE_algorithm) and the bounds
//! ([`super::bounds`]) decide.

/// The sign of a residual as CUSIGN counts it: `+1`, `-1`, or `0` for an
/// exact zero and for NaN (a missing or undefined residual changes nothing).
pub(crate) fn sgn(residual: f64) -> i32 {
    if residual > 0.0 {
        1
    } else if residual < 0.0 {
        -1
    } else {
        0
    }
}

/// The alarms one CUSIGN update raised: `zeta+` and `zeta-` of `pro:CUSIGN`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct CusignAlarm {
    /// `zeta+ = 1`: `S+` reached `tau` in this sample.
    pub plus: bool,
    /// `zeta- = 1`: `S-` reached `-tau` in this sample.
    pub minus: bool,
}

/// The CUSIGN detector of `pro:CUSIGN` for one residual element: the test
/// variables `S+ >= 0` and `S- <= 0` and the threshold `tau`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Cusign {
    tau: i32,
    s_plus: i32,
    s_minus: i32,
}

impl Cusign {
    /// A detector with threshold `tau` and both test variables at 0
    /// (the paper's initialisation `S+(0) = S-(0) = 0`).
    ///
    /// # Panics
    /// If `tau` is 0 or does not fit an `i32`: the paper takes `tau` in the
    /// naturals, and a threshold of 0 would alarm on every sample. Mission
    /// validation is expected to reject such values before they get here.
    pub(crate) fn new(tau: u32) -> Self {
        assert!(tau >= 1, "CUSIGN threshold tau must be at least 1");
        let tau = i32::try_from(tau).expect("CUSIGN threshold tau must fit an i32");
        Cusign {
            tau,
            s_plus: 0,
            s_minus: 0,
        }
    }

    /// Feeds one residual sample `r(k)` and returns the alarms it raised.
    ///
    /// A zero or NaN residual has `sgn = 0`, which leaves both test variables
    /// where they are.
    pub(crate) fn update(&mut self, residual: f64) -> CusignAlarm {
        let sign = sgn(residual);
        let mut alarm = CusignAlarm::default();

        self.s_plus = (self.s_plus + sign).max(0);
        if self.s_plus >= self.tau {
            alarm.plus = true;
            self.s_plus = 0;
        }

        self.s_minus = (self.s_minus + sign).min(0);
        if self.s_minus <= -self.tau {
            alarm.minus = true;
            self.s_minus = 0;
        }

        alarm
    }

    /// The test variable `S+`, in `0..tau`.
    pub(crate) fn s_plus(&self) -> i32 {
        self.s_plus
    }

    /// The test variable `S-`, in `-(tau-1)..=0`.
    pub(crate) fn s_minus(&self) -> i32 {
        self.s_minus
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(cusign: &mut Cusign, residuals: &[f64]) -> Vec<CusignAlarm> {
        residuals.iter().map(|&r| cusign.update(r)).collect()
    }

    #[test]
    fn sgn_of_zero_and_nan_is_zero() {
        assert_eq!(sgn(0.0), 0);
        assert_eq!(sgn(-0.0), 0);
        assert_eq!(sgn(f64::NAN), 0);
        assert_eq!(sgn(1e-300), 1);
        assert_eq!(sgn(-1e-300), -1);
        assert_eq!(sgn(f64::INFINITY), 1);
        assert_eq!(sgn(f64::NEG_INFINITY), -1);
    }

    #[test]
    fn alarm_fires_in_the_sample_s_plus_reaches_tau_and_resets_it() {
        let mut c = Cusign::new(3);
        let alarms = feed(&mut c, &[1.0, 2.0]);
        assert!(alarms.iter().all(|a| !(a.plus || a.minus)));
        assert_eq!(c.s_plus(), 2);
        let alarm = c.update(0.5);
        assert_eq!(
            alarm,
            CusignAlarm {
                plus: true,
                minus: false
            }
        );
        assert_eq!(c.s_plus(), 0, "S+ resets in the alarm sample");
        // The next run needs tau more positive signs.
        let alarms = feed(&mut c, &[1.0, 1.0, 1.0]);
        assert_eq!(
            alarms.iter().map(|a| a.plus).collect::<Vec<_>>(),
            [false, false, true]
        );
    }

    #[test]
    fn alarm_fires_in_the_sample_s_minus_reaches_minus_tau() {
        let mut c = Cusign::new(2);
        assert_eq!(c.update(-1.0), CusignAlarm::default(), "no alarm yet");
        assert_eq!(c.s_minus(), -1);
        let alarm = c.update(-1.0);
        assert!(alarm.minus && !alarm.plus);
        assert_eq!(c.s_minus(), 0);
    }

    #[test]
    fn test_variables_are_clamped_at_zero() {
        let mut c = Cusign::new(4);
        feed(&mut c, &[-1.0, -1.0, -1.0]);
        assert_eq!(c.s_plus(), 0);
        assert_eq!(c.s_minus(), -3);
        c.update(1.0);
        assert_eq!(c.s_plus(), 1);
        assert_eq!(c.s_minus(), -2);
    }

    #[test]
    fn zero_and_nan_residuals_change_nothing() {
        let mut c = Cusign::new(3);
        feed(&mut c, &[1.0, 1.0]);
        let before = c.clone();
        let alarms = feed(&mut c, &[0.0, f64::NAN, -0.0]);
        assert!(alarms.iter().all(|a| !(a.plus || a.minus)));
        assert_eq!(c, before);
        assert!(c.update(1.0).plus);
    }

    #[test]
    fn threshold_one_alarms_on_every_nonzero_sign() {
        let mut c = Cusign::new(1);
        let alarms = feed(&mut c, &[1.0, -1.0, 0.0, 1.0]);
        assert_eq!(
            alarms,
            [
                CusignAlarm {
                    plus: true,
                    minus: false
                },
                CusignAlarm {
                    plus: false,
                    minus: true
                },
                CusignAlarm::default(),
                CusignAlarm {
                    plus: true,
                    minus: false
                },
            ]
        );
    }

    #[test]
    #[should_panic(expected = "at least 1")]
    fn threshold_zero_is_rejected() {
        let _ = Cusign::new(0);
    }
}
