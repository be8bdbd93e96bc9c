//! The Memoryless Runtime Estimator (MRE) of the paper's `eq:MRE_algorithm`.
//!
//! ```text
//! A_hat(k) = A_hat(k-1) + (zeta(k) - A_hat(k-1)) / ell
//! ```
//!
//! It is an exponentially weighted moving average of the 0/1 alarms with
//! weight `1/ell` (the "pseudo-window" length; the paper asks `ell >= 10`),
//! started at the expected rate `A_hat(0) = E[A]` (Lemma
//! `lem:CUSIGN_exp_AR`). The same estimator turns CUSIGN alarms into
//! `A_hat+-` and sign-switch alarms into `H_hat` (eq:Sign_Switch).
//! The distribution of its output is in [`super::chain`].

/// One MRE (eq:MRE_algorithm): the running rate estimate and its `ell`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Mre {
    ell: f64,
    value: f64,
}

impl Mre {
    /// An estimator with pseudo-window `ell`, started at `initial`
    /// (the paper starts it at the expected rate).
    ///
    /// # Panics
    /// If `ell` is not a finite number `>= 1`: below 1 the update overshoots
    /// and the estimate is no longer a weighted average of alarms.
    pub(crate) fn new(ell: f64, initial: f64) -> Self {
        assert!(
            ell.is_finite() && ell >= 1.0,
            "MRE pseudo-window ell must be a finite number >= 1, got {ell}"
        );
        Mre {
            ell,
            value: initial,
        }
    }

    /// Feeds one alarm `zeta(k)` and returns the new estimate `A_hat(k)`.
    pub(crate) fn update(&mut self, alarm: bool) -> f64 {
        let zeta = if alarm { 1.0 } else { 0.0 };
        self.value += (zeta - self.value) / self.ell;
        self.value
    }

    /// The current estimate `A_hat(k)`.
    pub(crate) fn value(&self) -> f64 {
        self.value
    }

    /// Restarts the estimate at `initial`.
    pub(crate) fn reset(&mut self, initial: f64) {
        self.value = initial;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_moves_the_estimate_one_ell_th_of_the_way_to_the_alarm() {
        let mut mre = Mre::new(10.0, 0.5);
        assert!((mre.update(true) - 0.55).abs() < 1e-15);
        assert!((mre.update(false) - 0.495).abs() < 1e-15);
        assert!((mre.value() - 0.495).abs() < 1e-15);
    }

    #[test]
    fn estimate_is_the_exponentially_weighted_average_of_the_alarms() {
        let ell = 20.0;
        let alarms = [true, false, false, true, true, false, true, false];
        let initial = 0.1;
        let mut mre = Mre::new(ell, initial);
        for &a in &alarms {
            mre.update(a);
        }
        let b: f64 = 1.0 - 1.0 / ell;
        let n = alarms.len();
        let closed_form = b.powi(n as i32) * initial
            + alarms
                .iter()
                .enumerate()
                .map(|(k, &a)| {
                    if a {
                        b.powi((n - 1 - k) as i32) / ell
                    } else {
                        0.0
                    }
                })
                .sum::<f64>();
        assert!((mre.value() - closed_form).abs() < 1e-15);
    }

    #[test]
    fn constant_alarms_drive_the_estimate_to_that_constant() {
        let mut mre = Mre::new(10.0, 0.0);
        for _ in 0..1000 {
            mre.update(true);
        }
        assert!((mre.value() - 1.0).abs() < 1e-12);
        mre.reset(0.25);
        assert_eq!(mre.value(), 0.25);
    }

    #[test]
    fn ell_of_one_follows_the_last_alarm() {
        let mut mre = Mre::new(1.0, 0.3);
        assert_eq!(mre.update(true), 1.0);
        assert_eq!(mre.update(false), 0.0);
    }

    #[test]
    #[should_panic(expected = "ell must be")]
    fn ell_below_one_is_rejected() {
        let _ = Mre::new(0.5, 0.0);
    }
}
