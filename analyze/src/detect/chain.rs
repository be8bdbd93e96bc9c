//! The Markov chain of a CUSIGN test variable (Lemma `lem:CUSIGN_exp_AR`,
//! eq:mu) and what follows from it: the expected alarm rate, the scaling
//! constant `theta` of `pro:CUSIGN_distribution`, and the exact stationary
//! distribution of the MRE (eq:MRE_algorithm) fed by those alarms.
//!
//! # The chain
//!
//! Take `S+` of `pro:CUSIGN` with the reset of docs/model.md, *CUSIGN* (the alarm fires in
//! the sample `S+` reaches `tau`, which resets it to 0). If each residual sign
//! is `+1` with probability `p` and `-1` otherwise, independently (a zero
//! residual has probability 0), `S+` is a Markov chain on `0..tau`: from `s`
//! it moves to `s + 1` with probability `p` and to `max(0, s - 1)` with
//! probability `1 - p`; the move from `tau - 1` to `tau` is the alarm. The
//! `tau x tau` block `Q+` of moves between `0..tau` is the transient part,
//! `R = (0, .., 0, p)` the column of one-step alarm probabilities, and
//! `mu = (I - Q+)^-1 1` (eq:mu) the expected number of samples to the next
//! alarm from each state. Alarms are a renewal process whose inter-alarm time
//! `T` has `E[T] = mu_1`, so `E[A+] = 1 / mu_1`; `S-` is the same chain with
//! `p` replaced by `1 - p`. For `p = 1/2`, `mu_1 = tau (tau + 1)`.
//!
//! # theta
//!
//! The paper leaves `theta` as a "scaling constant". For the MRE's
//! exponentially weighted average of renewal alarms it is exact
//! (docs/model.md, *Corollary 2 and theta*): with `p = E[A]`, `b = 1 - 1/ell` and
//! `F(b) = E[b^T] = [(I - b Q)^-1 b R]_1`,
//!
//! ```text
//! theta(ell) = 1 + 2/(1 - p) * (F(b) / (1 - F(b)) - p (ell - 1))
//!            = Var[A_hat] / (E[A] (1 - E[A]) / (2 ell - 1))   for the stationary MRE.
//! ```
//!
//! Derivation: `A_hat = (1/ell) sum_j b^j zeta(k - j)`, so
//! `Var[A_hat] = (gamma_0 + 2 sum_{h>=1} b^h gamma_h) / (2 ell - 1)` with
//! `gamma_h = p u_h - p^2` the alarm autocovariance and `u_h` the renewal
//! sequence, whose generating function is `1 / (1 - F)`. The two terms
//! `F/(1-F)` and `p (ell - 1)` are both of order `ell` and cancel; [`theta`]
//! evaluates the same quantity in a form without that cancellation (see
//! [`AlarmChain::theta`]). As `ell -> infinity`,
//! `theta -> Var[T] / (E[T] (E[T] - 1))` ([`AlarmChain::theta_limit`]), the renewal
//! central limit theorem's ratio to the Bernoulli variance.
//!
//! The exact distribution of `A_hat` that follows from the chain is
//! [`super::mre_distribution`]'s.

use nalgebra::{DMatrix, DVector};

/// The Markov chain of one CUSIGN test variable with threshold `tau` and
/// probability `p_plus` of a step up (Lemma `lem:CUSIGN_exp_AR`).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct AlarmChain {
    tau: usize,
    p_plus: f64,
    /// `Q+`: moves between the transient states `0..tau`.
    transient: DMatrix<f64>,
    /// `R`: the probability of an alarm in one step from each state.
    absorption: DVector<f64>,
    /// `mu = (I - Q+)^-1 1` (eq:mu).
    mean_times: DVector<f64>,
}

impl AlarmChain {
    /// The chain of `S+` for threshold `tau` when `sgn r = +1` with
    /// probability `p_plus` and `-1` otherwise (`S-`: pass `1 - p_plus`).
    ///
    /// # Panics
    /// If `tau` is 0 or `p_plus` is not in the open interval `(0, 1)`.
    pub(crate) fn new(tau: u32, p_plus: f64) -> Self {
        assert!(tau >= 1, "CUSIGN threshold tau must be at least 1");
        assert!(
            p_plus > 0.0 && p_plus < 1.0,
            "the probability of a positive sign must be in (0, 1), got {p_plus}"
        );
        let n = tau as usize;
        let mut transient = DMatrix::zeros(n, n);
        let mut absorption = DVector::zeros(n);
        for s in 0..n {
            if s + 1 < n {
                transient[(s, s + 1)] += p_plus;
            } else {
                absorption[s] = p_plus;
            }
            transient[(s, s.saturating_sub(1))] += 1.0 - p_plus;
        }
        let mut chain = AlarmChain {
            tau: n,
            p_plus,
            transient,
            absorption,
            mean_times: DVector::zeros(n),
        };
        chain.mean_times = chain.resolvent_solve(1.0, &DVector::repeat(n, 1.0));
        chain
    }

    /// The transient states `0..tau` of the chain: `tau` of them.
    pub(crate) fn states(&self) -> usize {
        self.tau
    }

    /// `mu_1`: the expected time between alarms `E[T]`.
    pub(crate) fn mean_time_to_alarm(&self) -> f64 {
        self.mean_times[0]
    }

    /// `E[A+] = 1 / mu_1` (Lemma `lem:CUSIGN_exp_AR`).
    pub(crate) fn expected_alarm_rate(&self) -> f64 {
        1.0 / self.mean_time_to_alarm()
    }

    // Checked against theta in the tests; the detectors need only theta.
    #[cfg(test)]
    /// `Var[T]` of the time between alarms, from `E[T(T-1)] = 2 [N Q mu]_1`
    /// with `N = (I - Q)^-1`.
    pub(crate) fn inter_alarm_variance(&self) -> f64 {
        let m = self.mean_time_to_alarm();
        let factorial_moment =
            2.0 * self.resolvent_solve(1.0, &(&self.transient * &self.mean_times))[0];
        factorial_moment + m - m * m
    }

    // Checked against theta in the tests; the detectors need only theta.
    #[cfg(test)]
    /// `F(s) = E[s^T] = [(I - s Q)^-1 s R]_1`, the generating function of the
    /// time between alarms, for `0 <= s <= 1`.
    pub(crate) fn generating_function(&self, s: f64) -> f64 {
        self.resolvent_solve(s, &(&self.absorption * s))[0]
    }

    /// `theta(ell)` of docs/model.md, *Corollary 2 and theta* (the paper's `theta` of
    /// `pro:CUSIGN_distribution`): the variance of the stationary MRE over
    /// the Bernoulli formula `E (1 - E) / (2 ell - 1)`. `ell = inf` gives
    /// [`AlarmChain::theta_limit`].
    ///
    /// Computed without the cancellation of the `F(b)` form: with
    /// `g = (I - bQ)^-1 1`, `1 - F(b) = (1 - b) g_1` (rows of `[Q R]` sum
    /// to 1), and by the resolvent identity `mu_1 - g_1 = (1 - b) [N Q g]_1`,
    /// so that `theta = 2 [N Q g]_1 / ((mu_1 - 1) g_1) - 1`.
    ///
    /// # Panics
    /// If `ell < 1` or NaN.
    pub(crate) fn theta(&self, ell: f64) -> f64 {
        assert!(ell >= 1.0, "MRE pseudo-window ell must be >= 1, got {ell}");
        if ell.is_infinite() {
            return self.theta_limit();
        }
        let b = 1.0 - 1.0 / ell;
        let g = self.resolvent_solve(b, &DVector::repeat(self.tau, 1.0));
        self.theta_from(&g)
    }

    /// `theta` as `ell -> infinity`: `Var[T] / (E[T] (E[T] - 1))`.
    pub(crate) fn theta_limit(&self) -> f64 {
        let mu = self.mean_times.clone();
        self.theta_from(&mu)
    }

    fn theta_from(&self, g: &DVector<f64>) -> f64 {
        let m = self.mean_time_to_alarm();
        let nqg = self.resolvent_solve(1.0, &(&self.transient * g))[0];
        2.0 * nqg / ((m - 1.0) * g[0]) - 1.0
    }

    /// The stationary distribution of `S+` (with the reset), `pi_s = N_1s / mu_1`.
    pub(crate) fn stationary_states(&self) -> DVector<f64> {
        let n = self.tau;
        let lhs = DMatrix::identity(n, n) - self.transient.transpose();
        let mut first = DVector::zeros(n);
        first[0] = 1.0;
        let visits = lhs.lu().solve(&first).expect(
            "I - Q+ is invertible: every state reaches the alarm with positive probability",
        );
        visits / self.mean_time_to_alarm()
    }

    /// The exact first two moments of the stationary MRE jointly with the
    /// chain state: `(pi_s, E[A_hat 1{S = s}], E[A_hat^2 1{S = s}])`.
    ///
    /// With `P = Q + R e_1^T` the chain with its reset and `C = R e_1^T` its
    /// alarm moves, `A' = b A + w zeta` (eq:MRE_algorithm, `w = 1/ell`) gives
    /// `a = b P^T a + w C^T pi` and `v = b^2 P^T v + 2 b w C^T a + w^2 C^T pi`.
    ///
    /// # Panics
    /// If `ell` is not a finite number `>= 1`.
    pub(crate) fn mre_moments(&self, ell: f64) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        assert!(
            ell.is_finite() && ell >= 1.0,
            "MRE pseudo-window ell must be a finite number >= 1, got {ell}"
        );
        let n = self.tau;
        let w = 1.0 / ell;
        let b = 1.0 - w;
        let mut alarm_moves = DMatrix::zeros(n, n);
        for s in 0..n {
            alarm_moves[(s, 0)] = self.absorption[s];
        }
        let moves_t = (&self.transient + &alarm_moves).transpose();
        let alarm_t = alarm_moves.transpose();
        let identity = DMatrix::<f64>::identity(n, n);
        let pi = self.stationary_states();
        let alarm_mass = &alarm_t * &pi;
        let first = (&identity - &moves_t * b)
            .lu()
            .solve(&(&alarm_mass * w))
            .expect("I - b P^T is invertible for b < 1");
        let rhs = &alarm_t * &first * (2.0 * b * w) + &alarm_mass * (w * w);
        let second = (&identity - &moves_t * (b * b))
            .lu()
            .solve(&rhs)
            .expect("I - b^2 P^T is invertible for b < 1");
        (pi, first, second)
    }

    // Checked against theta in the tests; the detectors need only theta.
    #[cfg(test)]
    /// The exact variance of the stationary MRE, from [`AlarmChain::mre_moments`].
    pub(crate) fn mre_variance(&self, ell: f64) -> f64 {
        let (_, first, second) = self.mre_moments(ell);
        let mean = first.sum();
        second.sum() - mean * mean
    }

    /// `(I - s Q)^-1 rhs`.
    fn resolvent_solve(&self, s: f64, rhs: &DVector<f64>) -> DVector<f64> {
        let n = self.tau;
        (DMatrix::identity(n, n) - &self.transient * s)
            .lu()
            .solve(rhs)
            .expect("I - sQ+ is invertible for s <= 1: every state reaches the alarm with positive probability")
    }
}

/// `E[A+] = 1 / mu_1` (Lemma `lem:CUSIGN_exp_AR`). `E[A-]` is
/// `expected_alarm_rate(tau, 1 - p_plus)`.
pub(crate) fn expected_alarm_rate(tau: u32, p_plus: f64) -> f64 {
    AlarmChain::new(tau, p_plus).expected_alarm_rate()
}

/// `theta(ell)` for the `S+` alarms (docs/model.md, *Corollary 2 and theta*; see
/// [`AlarmChain::theta`]): the stationary MRE's variance is
/// `theta E (1 - E) / (2 ell - 1)`.
pub(crate) fn theta(tau: u32, p_plus: f64, ell: f64) -> f64 {
    AlarmChain::new(tau, p_plus).theta(ell)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::detect::cusign::Cusign;
    use crate::detect::mre::Mre;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The reference numbers of docs/model.md, *Corollary 2 and theta*: tau,
    /// theta(50), theta(100), theta_inf.
    const DESIGN_THETA: [(u32, f64, f64, f64); 8] = [
        (1, 1.0000, 1.0000, 1.0000),
        (2, 0.7369, 0.7351, 0.7333),
        (3, 0.7046, 0.7008, 0.6970),
        (4, 0.6971, 0.6907, 0.6842),
        (5, 0.6973, 0.6879, 0.6782),
        (6, 0.7012, 0.6883, 0.6748),
        (8, 0.7148, 0.6941, 0.6714),
        (10, 0.7327, 0.7036, 0.6697),
    ];

    /// Agreement to the 4 decimals a table shows.
    fn assert_4_digits(actual: f64, table: f64, what: &str) {
        assert!(
            (actual - table).abs() <= 5e-5 + 1e-12,
            "{what}: {actual:.6} does not round to {table:.4}"
        );
    }

    #[test]
    fn expected_alarm_rate_is_one_over_tau_times_tau_plus_one_for_fair_signs() {
        for tau in 1..=10u32 {
            let t = tau as f64;
            let rate = expected_alarm_rate(tau, 0.5);
            assert!(
                (rate - 1.0 / (t * (t + 1.0))).abs() < 1e-13,
                "tau = {tau}: E[A+] = {rate}"
            );
            assert!((AlarmChain::new(tau, 0.5).mean_time_to_alarm() - t * (t + 1.0)).abs() < 1e-10);
        }
    }

    #[test]
    fn chain_for_p_plus_0_6_and_tau_4_has_mu_1_11_9753_and_theta_100_0_5293() {
        let chain = AlarmChain::new(4, 0.6);
        assert!((chain.mean_time_to_alarm() - 11.9753).abs() < 5e-5);
        assert!((theta(4, 0.6, 100.0) - 0.5293).abs() < 5e-5);
        // S- of the same signs is the chain with p mirrored: a longer wait.
        assert!(AlarmChain::new(4, 0.4).mean_time_to_alarm() > chain.mean_time_to_alarm());
    }

    #[test]
    fn theta_matches_the_design_table_for_every_tau() {
        for (tau, at_50, at_100, limit) in DESIGN_THETA {
            assert_4_digits(
                theta(tau, 0.5, 50.0),
                at_50,
                &format!("theta(50), tau {tau}"),
            );
            assert_4_digits(
                theta(tau, 0.5, 100.0),
                at_100,
                &format!("theta(100), tau {tau}"),
            );
            assert_4_digits(
                AlarmChain::new(tau, 0.5).theta_limit(),
                limit,
                &format!("theta_inf, tau {tau}"),
            );
        }
    }

    #[test]
    fn theta_equals_the_generating_function_formula_of_the_design() {
        for tau in [1, 2, 3, 5, 8] {
            for p in [0.3, 0.5, 0.6, 0.8] {
                let chain = AlarmChain::new(tau, p);
                let e = chain.expected_alarm_rate();
                for ell in [1.0, 10.0, 50.0, 100.0, 1000.0] {
                    let f = chain.generating_function(1.0 - 1.0 / ell);
                    let design = 1.0 + 2.0 / (1.0 - e) * (f / (1.0 - f) - e * (ell - 1.0));
                    let stable = chain.theta(ell);
                    assert!(
                        (design - stable).abs() < 1e-9 * ell,
                        "tau {tau}, p {p}, ell {ell}: {design} vs {stable}"
                    );
                }
            }
        }
    }

    #[test]
    fn theta_is_the_variance_ratio_of_the_stationary_mre() {
        for tau in [1, 2, 3, 4, 6] {
            for p in [0.4, 0.5, 0.6] {
                let chain = AlarmChain::new(tau, p);
                let e = chain.expected_alarm_rate();
                for ell in [10.0, 50.0, 100.0] {
                    let ratio = chain.mre_variance(ell) / (e * (1.0 - e) / (2.0 * ell - 1.0));
                    assert!(
                        (ratio - chain.theta(ell)).abs() < 1e-9,
                        "tau {tau}, p {p}, ell {ell}: {ratio} vs {}",
                        chain.theta(ell)
                    );
                }
            }
        }
    }

    #[test]
    fn theta_tends_to_the_renewal_variance_ratio() {
        for tau in [1, 3, 7] {
            for p in [0.45, 0.5, 0.7] {
                let chain = AlarmChain::new(tau, p);
                let m = chain.mean_time_to_alarm();
                let renewal = chain.inter_alarm_variance() / (m * (m - 1.0));
                assert!((chain.theta_limit() - renewal).abs() < 1e-10);
                assert!((chain.theta(1e8) - renewal).abs() < 1e-6);
                assert_eq!(chain.theta(f64::INFINITY), chain.theta_limit());
            }
        }
        // Bernoulli alarms (tau = 1): theta = 1 for every ell.
        assert!((theta(1, 0.3, 37.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn stationary_states_are_the_visits_from_state_zero_over_mu_1() {
        let chain = AlarmChain::new(3, 0.5);
        let pi = chain.stationary_states();
        assert!((pi.sum() - 1.0).abs() < 1e-14);
        // Fair signs, tau = 3: visits from 0 before the alarm are (6, 4, 2).
        for (got, want) in pi.iter().zip([0.5, 1.0 / 3.0, 1.0 / 6.0]) {
            assert!((got - want).abs() < 1e-14);
        }
    }

    /// CUSIGN + MRE on i.i.d. signs with `P(+) = p`: the alarm rates and the
    /// sample mean and variance of `A_hat+-` after a burn-in.
    pub(crate) struct Simulated {
        pub(crate) rate_plus: f64,
        pub(crate) rate_minus: f64,
        pub(crate) mean_plus: f64,
        pub(crate) variance_plus: f64,
        pub(crate) variance_minus: f64,
        pub(crate) values_plus: Vec<f64>,
    }

    pub(crate) fn simulate(
        tau: u32,
        p: f64,
        ell: f64,
        samples: usize,
        seed: u64,
        keep: bool,
    ) -> Simulated {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut cusign = Cusign::new(tau);
        let start_plus = expected_alarm_rate(tau, p);
        let start_minus = expected_alarm_rate(tau, 1.0 - p);
        let mut plus = Mre::new(ell, start_plus);
        let mut minus = Mre::new(ell, start_minus);
        let burn_in = (20.0 * ell) as usize;
        let (mut alarms_plus, mut alarms_minus) = (0u64, 0u64);
        let (mut sum_p, mut sq_p, mut sq_m) = (0.0, 0.0, 0.0);
        let mut values_plus = Vec::with_capacity(if keep { samples } else { 0 });
        for k in 0..burn_in + samples {
            let r = if rng.gen_bool(p) { 1.0 } else { -1.0 };
            let alarm = cusign.update(r);
            let a_plus = plus.update(alarm.plus);
            let a_minus = minus.update(alarm.minus);
            if k >= burn_in {
                alarms_plus += u64::from(alarm.plus);
                alarms_minus += u64::from(alarm.minus);
                sum_p += a_plus;
                sq_p += (a_plus - start_plus).powi(2);
                sq_m += (a_minus - start_minus).powi(2);
                if keep {
                    values_plus.push(a_plus);
                }
            }
        }
        let n = samples as f64;
        Simulated {
            rate_plus: alarms_plus as f64 / n,
            rate_minus: alarms_minus as f64 / n,
            mean_plus: sum_p / n,
            // Deviations from the exact mean, which the MRE shares.
            variance_plus: sq_p / n,
            variance_minus: sq_m / n,
            values_plus,
        }
    }

    #[test]
    fn monte_carlo_alarm_rate_and_mre_variance_match_the_chain_for_tau_3_and_ell_50() {
        let (tau, ell) = (3, 50.0);
        let sim = simulate(tau, 0.5, ell, 2_000_000, 0x00c0_5160, false);
        let e = expected_alarm_rate(tau, 0.5);
        let variance = theta(tau, 0.5, ell) * e * (1.0 - e) / (2.0 * ell - 1.0);
        eprintln!(
            "MC tau 3 ell 50: rate+ {:.5} rate- {:.5} (E {e:.5}); var+/Bernoulli {:.4} var-/Bernoulli {:.4} (theta {:.4})",
            sim.rate_plus,
            sim.rate_minus,
            sim.variance_plus / (variance / theta(tau, 0.5, ell)),
            sim.variance_minus / (variance / theta(tau, 0.5, ell)),
            theta(tau, 0.5, ell)
        );
        for (what, got, want) in [
            ("alarm rate +", sim.rate_plus, e),
            ("alarm rate -", sim.rate_minus, e),
            ("MRE mean +", sim.mean_plus, e),
            ("MRE variance +", sim.variance_plus, variance),
            ("MRE variance -", sim.variance_minus, variance),
        ] {
            assert!(
                ((got - want) / want).abs() < 0.03,
                "{what}: Monte Carlo {got} vs exact {want}"
            );
        }
    }

    #[test]
    fn monte_carlo_of_biased_signs_matches_the_chain_for_p_plus_0_6_and_tau_4() {
        let (tau, p, ell) = (4, 0.6, 100.0);
        let sim = simulate(tau, p, ell, 2_000_000, 0x0060_0004, false);
        let e_plus = expected_alarm_rate(tau, p);
        let e_minus = expected_alarm_rate(tau, 1.0 - p);
        let bernoulli = e_plus * (1.0 - e_plus) / (2.0 * ell - 1.0);
        eprintln!(
            "MC p+ 0.6 tau 4 ell 100: rate+ {:.5} (E {e_plus:.5}), rate- {:.6} (E {e_minus:.6}), var+/Bernoulli {:.4} (theta {:.4})",
            sim.rate_plus,
            sim.rate_minus,
            sim.variance_plus / bernoulli,
            theta(tau, p, ell)
        );
        assert!(((sim.rate_plus - e_plus) / e_plus).abs() < 0.03);
        assert!(((sim.rate_minus - e_minus) / e_minus).abs() < 0.05);
        assert!((sim.variance_plus / bernoulli / theta(tau, p, ell) - 1.0).abs() < 0.05);
    }
}
