//! The sign-switching alarm of the paper's eq:Sign_Switch and its run-time
//! rate `H_hat`, the hidden-signature test of eq:Signature_detect.
//!
//! ```text
//! psi(k) = 1  if sgn(r_breve(k)) = -sgn(r_breve(k-1)),   0 otherwise
//! H_hat(k) = H_hat(k-1) + (psi(k) - H_hat(k-1)) / ell     (eq:MRE_algorithm)
//! ```
//!
//! `r_breve` is the hidden velocity residual (eq:velocity_residual). The
//! signature is detected while `H_hat` stays in `[Psi-, Psi+]`
//! (Corollary `cor:RoR_bounds`, [`super::bounds::switch_bounds`]).
//!
//! The paper's expected rate and variance ([`paper_switch_rate`],
//! [`paper_switch_variance`]) assume independent residual signs. Real
//! residuals are correlated (docs/model.md, *Sign switching and the hidden
//! signature*): for differenced white noise the switch rate is 2/3, and
//! Kalman estimates are correlated too. The rate used must be calibrated
//! from the hidden and noise models; `crate::switch_rate` does that, not
//! this module.

use super::cusign::sgn;
use super::mre::Mre;

/// The sign-switch alarm `psi` of eq:Sign_Switch feeding an MRE that gives
/// `H_hat`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SignSwitch {
    mre: Mre,
    /// The sign of the last residual with a sign (`+1` or `-1`), 0 if none yet.
    previous_sign: i32,
    samples: u64,
}

impl SignSwitch {
    /// A detector with pseudo-window `ell` whose rate starts at
    /// `initial_rate` (the expected switch rate).
    ///
    /// # Panics
    /// If `ell` is not a finite number `>= 1` (see [`Mre::new`]).
    pub(crate) fn new(ell: f64, initial_rate: f64) -> Self {
        SignSwitch {
            mre: Mre::new(ell, initial_rate),
            previous_sign: 0,
            samples: 0,
        }
    }

    /// Feeds one hidden velocity residual `r_breve(k)`; returns `psi(k)`.
    ///
    /// A switch needs two nonzero signs: the first sample gives none, and a
    /// zero or NaN residual gives none and is not remembered as the previous
    /// sign (the next signed residual is compared with the one before it).
    /// Every call is a sample: `H_hat` is updated with `psi(k)`, 0 included,
    /// as eq:Sign_Switch's "otherwise" reads.
    pub(crate) fn update(&mut self, residual: f64) -> bool {
        let sign = sgn(residual);
        let switched = sign != 0 && sign == -self.previous_sign;
        if sign != 0 {
            self.previous_sign = sign;
        }
        self.mre.update(switched);
        self.samples += 1;
        switched
    }

    /// The sign-switching rate estimate `H_hat(k)`.
    pub(crate) fn rate(&self) -> f64 {
        self.mre.value()
    }

    /// The samples fed since construction or the last reset.
    pub(crate) fn samples(&self) -> u64 {
        self.samples
    }

    /// Forgets the previous sign and the counts and restarts `H_hat` at
    /// `initial_rate` (e.g. when monitoring of a vehicle starts again).
    pub(crate) fn reset(&mut self, initial_rate: f64) {
        self.mre.reset(initial_rate);
        self.previous_sign = 0;
        self.samples = 0;
    }
}

/// The paper's expected switch rate `E[H] = 2 p+ p- = 1/2`
/// (Lemma `lem:RoR_expected_AR`), which assumes independent residual signs
/// with `p+ = p- = 1/2`. The real rate must be calibrated (docs/model.md,
/// *Sign switching and the hidden signature*); this is what the paper
/// assumes.
pub(crate) fn paper_switch_rate() -> f64 {
    0.5
}

/// The paper's variance of `H_hat`, `E[H] (1 - E[H]) / (2 ell - 1) =
/// 1 / (4 (2 ell - 1))` (Lemma `lem:RoR_variance_AR`): the Bernoulli
/// formula, which assumes independent switches. For independent fair signs
/// it is exact: whatever the signs before, the next one switches with
/// probability 1/2, so the switch indicators are independent too. Real
/// residual signs are correlated, so this is what the paper assumes, not a
/// calibrated value.
pub(crate) fn paper_switch_variance(ell: f64) -> f64 {
    1.0 / (4.0 * (2.0 * ell - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    #[test]
    fn first_sample_gives_no_switch() {
        let mut d = SignSwitch::new(50.0, 0.5);
        assert!(!d.update(-1.0));
        assert!(d.update(1.0));
        assert_eq!(d.samples(), 2);
    }

    #[test]
    fn alternating_signs_switch_every_sample_and_like_signs_never() {
        let mut d = SignSwitch::new(10.0, 0.5);
        let psi: Vec<bool> = [1.0, -2.0, 3.0, -0.1]
            .iter()
            .map(|&r| d.update(r))
            .collect();
        assert_eq!(psi, [false, true, true, true]);
        let mut d = SignSwitch::new(10.0, 0.5);
        assert!([1.0, 2.0, 3.0, 0.1].iter().all(|&r| !d.update(r)));
    }

    #[test]
    fn zero_and_nan_residuals_give_no_switch_and_are_skipped_as_previous_sign() {
        let mut d = SignSwitch::new(10.0, 0.5);
        d.update(1.0);
        assert!(!d.update(0.0));
        assert!(!d.update(f64::NAN));
        assert!(d.update(-1.0), "compared with the last signed residual");
        assert!(!d.update(-1.0));
        assert_eq!(d.samples(), 5);
    }

    #[test]
    fn rate_is_the_mre_of_the_switch_alarms() {
        let ell = 10.0;
        let mut d = SignSwitch::new(ell, 0.5);
        let mut mre = Mre::new(ell, 0.5);
        for r in [1.0, -1.0, -1.0, 0.0, 1.0, 1.0, -1.0] {
            let psi = d.update(r);
            mre.update(psi);
        }
        assert_eq!(d.rate(), mre.value());
        d.reset(0.4);
        assert_eq!((d.rate(), d.samples()), (0.4, 0));
        assert!(!d.update(-1.0), "reset forgets the previous sign");
    }

    #[test]
    fn paper_values_are_one_half_and_one_over_four_times_two_ell_minus_one() {
        assert_eq!(paper_switch_rate(), 0.5);
        assert!((paper_switch_variance(50.0) - 1.0 / 396.0).abs() < 1e-18);
    }

    /// Runs the detector on `residuals` and returns the fraction of samples
    /// that switched and the time average of `H_hat` after a burn-in.
    fn rates(residuals: impl Iterator<Item = f64>, ell: f64, start: f64) -> (f64, f64) {
        let mut d = SignSwitch::new(ell, start);
        let (mut sum, mut count, mut switches) = (0.0, 0u64, 0u64);
        for (k, r) in residuals.enumerate() {
            switches += u64::from(d.update(r));
            if k >= 1000 {
                sum += d.rate();
                count += 1;
            }
        }
        (switches as f64 / d.samples() as f64, sum / count as f64)
    }

    #[test]
    fn switch_rate_on_iid_fair_signs_is_one_half() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5157_c401);
        let n = 400_000;
        let residuals = (0..n).map(|_| if rng.gen::<bool>() { 1.0 } else { -1.0 });
        let (fraction, average) = rates(residuals, 50.0, 0.5);
        // Standard error of the fraction: about 0.5 / sqrt(n) = 8e-4.
        assert!((fraction - 0.5).abs() < 4e-3, "switch fraction {fraction}");
        assert!((average - 0.5).abs() < 4e-3, "mean H_hat {average}");
    }

    #[test]
    fn switch_rate_on_differenced_white_noise_is_two_thirds() {
        // r(k) = e(k) - e(k-1): the signs of consecutive differences disagree
        // when e(k-1) is the largest or smallest of three, with probability 2/3.
        let mut rng = ChaCha8Rng::seed_from_u64(0xd1ff_0002);
        let n = 400_000;
        let mut previous: f64 = rng.sample(StandardNormal);
        let residuals = (0..n).map(|_| {
            let e: f64 = rng.sample(StandardNormal);
            let r = e - previous;
            previous = e;
            r
        });
        let (fraction, average) = rates(residuals, 50.0, 0.5);
        assert!(
            (fraction - 2.0 / 3.0).abs() < 4e-3,
            "switch fraction {fraction}"
        );
        assert!((average - 2.0 / 3.0).abs() < 4e-3, "mean H_hat {average}");
    }
}
