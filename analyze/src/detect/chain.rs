//! The Markov chain of a CUSIGN test variable (Lemma `lem:CUSIGN_exp_AR`,
//! eq:mu) and what follows from it: the expected alarm rate, the scaling
//! constant `theta` of `pro:CUSIGN_distribution`, and the exact stationary
//! distribution of the MRE (eq:MRE_algorithm) fed by those alarms.
//!
//! # The chain
//!
//! Take `S+` of `pro:CUSIGN` with the reset of DESIGN.md (the alarm fires in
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
//! (DESIGN.md, step 6): with `p = E[A]`, `b = 1 - 1/ell` and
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
//! `theta -> Var[T] / (E[T] (E[T] - 1))` ([`theta_limit`]), the renewal
//! central limit theorem's ratio to the Bernoulli variance.
//!
//! # The exact distribution of `A_hat`
//!
//! The normal approximation of `pro:CUSIGN_distribution` is poor in the lower
//! tail (DESIGN.md, caution of step 8). [`MreDistribution`] computes the
//! stationary distribution of `(S+, A_hat)` on a grid, and from it quantiles,
//! the rate at which `A_hat` leaves a band (false isolations per sample) and
//! bounds calibrated to a budget of that rate.

use nalgebra::{DMatrix, DVector};

use super::bounds::AlarmBounds;

/// The Markov chain of one CUSIGN test variable with threshold `tau` and
/// probability `p_plus` of a step up (Lemma `lem:CUSIGN_exp_AR`).
#[derive(Clone, Debug, PartialEq)]
pub struct AlarmChain {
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
    pub fn new(tau: u32, p_plus: f64) -> Self {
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

    /// The threshold `tau`.
    pub fn tau(&self) -> u32 {
        self.tau as u32
    }

    /// The probability of a step up.
    pub fn p_plus(&self) -> f64 {
        self.p_plus
    }

    /// `Q+`, the `tau x tau` transient block.
    pub fn transient(&self) -> &DMatrix<f64> {
        &self.transient
    }

    /// `R`, the column of one-step alarm (absorption) probabilities.
    pub fn absorption(&self) -> &DVector<f64> {
        &self.absorption
    }

    /// `mu = (I - Q+)^-1 1` of eq:mu: expected samples to the next alarm
    /// from each state.
    pub fn mean_times(&self) -> &DVector<f64> {
        &self.mean_times
    }

    /// `mu_1`: the expected time between alarms `E[T]`.
    pub fn mean_time_to_alarm(&self) -> f64 {
        self.mean_times[0]
    }

    /// `E[A+] = 1 / mu_1` (Lemma `lem:CUSIGN_exp_AR`).
    pub fn expected_alarm_rate(&self) -> f64 {
        1.0 / self.mean_time_to_alarm()
    }

    /// `Var[T]` of the time between alarms, from `E[T(T-1)] = 2 [N Q mu]_1`
    /// with `N = (I - Q)^-1`.
    pub fn inter_alarm_variance(&self) -> f64 {
        let m = self.mean_time_to_alarm();
        let factorial_moment =
            2.0 * self.resolvent_solve(1.0, &(&self.transient * &self.mean_times))[0];
        factorial_moment + m - m * m
    }

    /// `F(s) = E[s^T] = [(I - s Q)^-1 s R]_1`, the generating function of the
    /// time between alarms, for `0 <= s <= 1`.
    pub fn generating_function(&self, s: f64) -> f64 {
        self.resolvent_solve(s, &(&self.absorption * s))[0]
    }

    /// `theta(ell)` of DESIGN.md step 6 (the paper's `theta` of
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
    pub fn theta(&self, ell: f64) -> f64 {
        assert!(ell >= 1.0, "MRE pseudo-window ell must be >= 1, got {ell}");
        if ell.is_infinite() {
            return self.theta_limit();
        }
        let b = 1.0 - 1.0 / ell;
        let g = self.resolvent_solve(b, &DVector::repeat(self.tau, 1.0));
        self.theta_from(&g)
    }

    /// `theta` as `ell -> infinity`: `Var[T] / (E[T] (E[T] - 1))`.
    pub fn theta_limit(&self) -> f64 {
        let mu = self.mean_times.clone();
        self.theta_from(&mu)
    }

    fn theta_from(&self, g: &DVector<f64>) -> f64 {
        let m = self.mean_time_to_alarm();
        let nqg = self.resolvent_solve(1.0, &(&self.transient * g))[0];
        2.0 * nqg / ((m - 1.0) * g[0]) - 1.0
    }

    /// The stationary distribution of `S+` (with the reset), `pi_s = N_1s / mu_1`.
    pub fn stationary_states(&self) -> DVector<f64> {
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
    pub fn mre_moments(&self, ell: f64) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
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

    /// The exact variance of the stationary MRE, from [`AlarmChain::mre_moments`].
    pub fn mre_variance(&self, ell: f64) -> f64 {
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

/// `mu_1` of eq:mu: the expected number of samples between `S+` alarms for
/// threshold `tau` and `P(sgn r = +1) = p_plus`. Equals `tau (tau + 1)` for
/// `p_plus = 1/2`.
pub fn mean_time_to_alarm(tau: u32, p_plus: f64) -> f64 {
    AlarmChain::new(tau, p_plus).mean_time_to_alarm()
}

/// `E[A+] = 1 / mu_1` (Lemma `lem:CUSIGN_exp_AR`). `E[A-]` is
/// `expected_alarm_rate(tau, 1 - p_plus)`.
pub fn expected_alarm_rate(tau: u32, p_plus: f64) -> f64 {
    AlarmChain::new(tau, p_plus).expected_alarm_rate()
}

/// `theta(ell)` for the `S+` alarms (DESIGN.md step 6; see
/// [`AlarmChain::theta`]): the stationary MRE's variance is
/// `theta E (1 - E) / (2 ell - 1)`.
pub fn theta(tau: u32, p_plus: f64, ell: f64) -> f64 {
    AlarmChain::new(tau, p_plus).theta(ell)
}

/// `theta` as `ell -> infinity` (see [`AlarmChain::theta_limit`]).
pub fn theta_limit(tau: u32, p_plus: f64) -> f64 {
    AlarmChain::new(tau, p_plus).theta_limit()
}

/// The default number of grid points of [`MreDistribution`].
pub const DEFAULT_BINS: usize = 4000;

/// The smallest tail probability [`MreDistribution::bounds_for_exit_rate`] tries.
const MIN_TAIL: f64 = 1e-300;

/// The stationary distribution of the MRE estimate `A_hat+` (eq:MRE_algorithm)
/// fed by the alarms of one CUSIGN test variable on i.i.d. signs, computed
/// exactly up to a grid.
///
/// `A_hat` lives on `[0, top]` with `top = w / (1 - b^tau)` (`w = 1/ell`,
/// `b = 1 - w`): alarms are at least `tau` samples apart, and `top` is the
/// fixed point of an alarm every `tau` samples, so the grid loses no mass. The
/// grid has `bins` points `x_i = i h`; a step `A' = b A + w zeta` moves each
/// point's mass to `b x_i + w zeta`, split linearly between the two
/// neighbouring points (which keeps the mean exact). The joint distribution of
/// `(S+, A_hat)` is started from normal distributions with the exact
/// conditional means and variances ([`AlarmChain::mre_moments`]), so what is
/// left to converge decays like `b^3` per step, and is power-iterated until
/// one step changes it by less than `1e-12 / ell` in L1 norm (what is left
/// is then about `3e-13` for `ell = 100`). Quantiles and band masses read each
/// grid point's mass as spread uniformly over its cell `[x_i - h/2, x_i + h/2]`.
///
/// Accuracy for `tau = 3`, `ell = 100`: against 16000 bins, 4000 bins move
/// the 0.1% and 99.9% quantiles by under 1e-5 (0.05% of a standard deviation)
/// and the exit rate of `[Q(0.02), Q(0.98)]` by 0.04%; the variance exceeds
/// the exact one by the grid's `h^2 ell / 12` (2e-4 relative).
///
/// Cost: about `bins * tau` work per iteration, and the iterations grow like
/// `ell` (841 for `ell = 100`, 424 for 50, 5330 for 500 at `tau = 3`).
/// Measured on a shared 2-core machine (fastest of 5 builds): `tau = 3`,
/// `ell = 100`, 4000 bins take about 35 ms in a release build and about the
/// same in this workspace's dev profile (opt-level 1); `tau = 3, ell = 50`
/// about 15 ms; `tau = 6, ell = 100` 50-65 ms; `tau = 3, ell = 500` about
/// 230 ms. [`MreDistribution::bounds_for_exit_rate`] then takes well under
/// 1 ms. The ignored test `distribution_builds_fast_enough_for_start_up` measures it.
#[derive(Clone, Debug)]
pub struct MreDistribution {
    expected: f64,
    weight: f64,
    decay: f64,
    step: f64,
    top: f64,
    /// Marginal mass of `A_hat` at each grid point.
    marginal: Vec<f64>,
    /// Mass at each grid point of the states whose next step raises no alarm
    /// (weighted by that probability).
    no_alarm: Vec<f64>,
    /// Mass at each grid point times the probability that its next step
    /// raises an alarm.
    alarm: Vec<f64>,
    /// `below[k]`: marginal mass of cells `0..k`.
    below: Vec<f64>,
    /// `above[k]`: marginal mass of cells `k..bins`.
    above: Vec<f64>,
    iterations: usize,
    last_change: f64,
}

/// Bounds symmetric in probability around the stationary `A_hat`, calibrated
/// to a budget of exits per sample ([`MreDistribution::bounds_for_exit_rate`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ExitRateBounds {
    /// `lower` is the `tail` quantile, `upper` the `1 - tail` quantile.
    pub bounds: AlarmBounds,
    /// The stationary probability of each tail.
    pub tail: f64,
    /// The stationary exit rate per sample of `bounds` (at most the budget).
    pub exit_rate: f64,
}

impl MreDistribution {
    /// The stationary distribution of `A_hat+` for threshold `tau`,
    /// `P(sgn r = +1) = p_plus` and pseudo-window `ell`, on
    /// [`DEFAULT_BINS`] grid points. For `A_hat-` pass `1 - p_plus`.
    ///
    /// # Panics
    /// If `tau` is 0, `p_plus` is not in `(0, 1)`, or `ell` is not a finite
    /// number `> 1`.
    pub fn new(tau: u32, p_plus: f64, ell: f64) -> Self {
        Self::with_bins(tau, p_plus, ell, DEFAULT_BINS)
    }

    /// As [`MreDistribution::new`], on `bins` grid points (at least 16).
    /// The work is about `bins * tau * ell` per digit of convergence.
    pub fn with_bins(tau: u32, p_plus: f64, ell: f64, bins: usize) -> Self {
        assert!(
            ell.is_finite() && ell > 1.0,
            "MRE pseudo-window ell must be a finite number > 1, got {ell}"
        );
        assert!(
            bins >= 16,
            "the MRE grid needs at least 16 points, got {bins}"
        );
        let chain = AlarmChain::new(tau, p_plus);
        let states = chain.tau;
        let n = bins;
        let p = p_plus;
        let weight = 1.0 / ell;
        let decay = 1.0 - weight;
        let top = weight / (1.0 - decay.powi(states as i32));
        let step = top / (n - 1) as f64;

        // Where one step sends grid point i, in grid units, split between
        // points j and j + 1 with fraction f on j + 1.
        let split = |y: f64| -> (usize, f64) {
            let y = y.clamp(0.0, (n - 1) as f64);
            let j = (y.floor() as usize).min(n - 2);
            (j, y - j as f64)
        };
        let quiet: Vec<(usize, f64)> = (0..n).map(|i| split(decay * i as f64)).collect();
        let alarmed: Vec<(usize, f64)> = (0..n)
            .map(|i| split(decay * i as f64 + weight / step))
            .collect();

        let guess = initial_guess(&chain, ell, n, step);
        let (mut current, iterations, last_change) =
            power_iterate(guess, states, p, &quiet, &alarmed, 1e-12 * weight, ell);

        let total: f64 = current.iter().sum();
        current.iter_mut().for_each(|x| *x /= total);
        let state = |s: usize| &current[s * n..(s + 1) * n];
        let mut marginal = vec![0.0; n];
        let mut no_alarm = vec![0.0; n];
        for s in 0..states {
            add_scaled(&mut marginal, state(s), 1.0);
            let quiet_probability = if s + 1 < states { 1.0 } else { 1.0 - p };
            add_scaled(&mut no_alarm, state(s), quiet_probability);
        }
        let alarm: Vec<f64> = state(states - 1).iter().map(|m| m * p).collect();
        let mut below = vec![0.0; n + 1];
        for i in 0..n {
            below[i + 1] = below[i] + marginal[i];
        }
        let mut above = vec![0.0; n + 1];
        for i in (0..n).rev() {
            above[i] = above[i + 1] + marginal[i];
        }

        MreDistribution {
            expected: chain.expected_alarm_rate(),
            weight,
            decay,
            step,
            top,
            marginal,
            no_alarm,
            alarm,
            below,
            above,
            iterations,
            last_change,
        }
    }

    /// `E[A_hat] = E[A] = 1 / mu_1`, exact.
    pub fn expected(&self) -> f64 {
        self.expected
    }

    /// The mean of the gridded distribution (equals [`Self::expected`] up to
    /// rounding: the linear split keeps the mean).
    pub fn mean(&self) -> f64 {
        self.marginal
            .iter()
            .enumerate()
            .map(|(i, m)| m * i as f64 * self.step)
            .sum()
    }

    /// The variance of the gridded distribution (the exact one plus about
    /// `h^2 ell / 12` from the grid).
    pub fn variance(&self) -> f64 {
        let mean = self.mean();
        self.marginal
            .iter()
            .enumerate()
            .map(|(i, m)| m * (i as f64 * self.step - mean).powi(2))
            .sum()
    }

    /// The largest value `A_hat` can take, `w / (1 - b^tau)`.
    pub fn top(&self) -> f64 {
        self.top
    }

    /// The number of grid points.
    pub fn bins(&self) -> usize {
        self.marginal.len()
    }

    /// The power iterations it took, and the L1 change of the
    /// last one.
    pub fn convergence(&self) -> (usize, f64) {
        (self.iterations, self.last_change)
    }

    /// `P(A_hat <= x)` in the stationary state.
    pub fn cdf(&self, x: f64) -> f64 {
        if x.is_nan() {
            return f64::NAN;
        }
        if x <= 0.0 {
            return 0.0;
        }
        if x >= self.top {
            return self.below[self.bins()];
        }
        let k = self.cell_of(x);
        let (lo, hi) = self.cell(k);
        self.below[k] + self.marginal[k] * (x - lo) / (hi - lo)
    }

    /// The `q` quantile of the stationary `A_hat`. Upper quantiles are read
    /// from the upper tail's own sums, so that `1 - q` keeps its digits.
    pub fn quantile(&self, q: f64) -> f64 {
        if q.is_nan() {
            return f64::NAN;
        }
        if q <= 0.5 {
            self.lower_quantile(q)
        } else {
            self.upper_quantile(1.0 - q)
        }
    }

    /// The `x` with `P(A_hat <= x) = tail`.
    pub fn lower_quantile(&self, tail: f64) -> f64 {
        let n = self.bins();
        // Cells 0..k hold less than `tail`.
        let k = self.below[1..].partition_point(|&c| c < tail);
        if k >= n {
            return self.top;
        }
        let (lo, hi) = self.cell(k);
        if self.marginal[k] <= 0.0 {
            return lo;
        }
        let fraction = ((tail - self.below[k]) / self.marginal[k]).clamp(0.0, 1.0);
        lo + fraction * (hi - lo)
    }

    /// The `x` with `P(A_hat >= x) = tail`.
    pub fn upper_quantile(&self, tail: f64) -> f64 {
        // above[0..first] hold more than `tail`.
        let first = self.above.partition_point(|&c| c > tail);
        if first == 0 {
            return 0.0;
        }
        let k = first - 1;
        let (lo, hi) = self.cell(k);
        if self.marginal[k] <= 0.0 {
            return hi;
        }
        let fraction = ((tail - self.above[k + 1]) / self.marginal[k]).clamp(0.0, 1.0);
        hi - fraction * (hi - lo)
    }

    /// The stationary probability per sample that `A_hat` goes from inside
    /// `[lower, upper]` to outside it: the false-isolation rate per sample
    /// of those bounds (Corollary `cor:CUSIGN_bounds` reads leaving the band
    /// as detection). An empty band gives 0.
    ///
    /// A step without an alarm (`A' = b A`) leaves through `lower` from
    /// `[lower, lower / b)`; a step with an alarm (`A' = b A + w`) leaves
    /// through `upper` from `((upper - w) / b, upper]`; no other step leaves.
    pub fn exit_rate(&self, lower: f64, upper: f64) -> f64 {
        if lower.is_nan() || upper.is_nan() || lower > upper {
            return 0.0;
        }
        let down = if lower > 0.0 {
            self.band_mass(&self.no_alarm, lower, upper.min(lower / self.decay))
        } else {
            0.0
        };
        let up = self.band_mass(
            &self.alarm,
            lower.max((upper - self.weight) / self.decay),
            upper,
        );
        down + up
    }

    /// The widest-tailed bounds `[Q(t), Q(1 - t)]` whose exit rate per
    /// sample is at most `budget`.
    ///
    /// The exit rate is not monotone in `t`: it grows from about 0 for the
    /// widest bounds to a peak, then falls back to 0 as the band shrinks to
    /// the median (a band of width 0 holds nothing that could leave). So `t`
    /// is doubled from `1e-300` until the rate first exceeds the budget, and
    /// that crossing is bisected on `ln t`. If even `t = 1e-300` exceeds the
    /// budget, those bounds are returned with their exit rate, which the
    /// caller can compare with the budget; if no `t <= 1/2` does, the band
    /// at `t = 1/2` is.
    pub fn bounds_for_exit_rate(&self, budget: f64) -> ExitRateBounds {
        let at = |tail: f64| -> ExitRateBounds {
            let bounds = AlarmBounds {
                expected: self.expected,
                lower: self.lower_quantile(tail),
                upper: self.upper_quantile(tail),
            };
            ExitRateBounds {
                bounds,
                tail,
                exit_rate: self.exit_rate(bounds.lower, bounds.upper),
            }
        };
        let mut within = at(MIN_TAIL);
        if within.exit_rate > budget {
            return within;
        }
        loop {
            let wider_tail = (within.tail * 2.0).min(0.5);
            let candidate = at(wider_tail);
            if candidate.exit_rate > budget {
                break;
            }
            if wider_tail >= 0.5 {
                return candidate;
            }
            within = candidate;
        }
        let (mut lo, mut hi) = (within.tail.ln(), (within.tail * 2.0).min(0.5).ln());
        while hi - lo > 1e-10 {
            let mid = 0.5 * (lo + hi);
            let candidate = at(mid.exp());
            if candidate.exit_rate <= budget {
                within = candidate;
                lo = mid;
            } else {
                hi = mid;
            }
        }
        within
    }

    /// The cell of grid point `k`: `[x_k - h/2, x_k + h/2]` within `[0, top]`.
    fn cell(&self, k: usize) -> (f64, f64) {
        let centre = k as f64 * self.step;
        let lo = (centre - 0.5 * self.step).max(0.0);
        let hi = (centre + 0.5 * self.step).min(self.top);
        (lo, hi)
    }

    fn cell_of(&self, x: f64) -> usize {
        ((x / self.step + 0.5).floor().max(0.0) as usize).min(self.bins() - 1)
    }

    /// The mass of `cells` (a per-grid-point density) in `[a, c]`.
    fn band_mass(&self, cells: &[f64], a: f64, c: f64) -> f64 {
        let a = a.max(0.0);
        let c = c.min(self.top);
        if a.is_nan() || c.is_nan() || a >= c {
            return 0.0;
        }
        let (first, last) = (self.cell_of(a), self.cell_of(c));
        let covered = |k: usize, from: f64, to: f64| -> f64 {
            let (lo, hi) = self.cell(k);
            let overlap = (to.min(hi) - from.max(lo)).max(0.0);
            if hi > lo {
                cells[k] * overlap / (hi - lo)
            } else {
                0.0
            }
        };
        if first == last {
            return covered(first, a, c);
        }
        covered(first, a, c) + cells[first + 1..last].iter().sum::<f64>() + covered(last, a, c)
    }
}

/// The stationary bounds for a per-sample exit-rate budget, for threshold
/// `tau`, `P(sgn r = +1) = p_plus` and pseudo-window `ell` (see
/// [`MreDistribution::bounds_for_exit_rate`]).
pub fn exit_rate_bounds(tau: u32, p_plus: f64, ell: f64, budget: f64) -> ExitRateBounds {
    MreDistribution::new(tau, p_plus, ell).bounds_for_exit_rate(budget)
}

/// Steps the joint distribution of `(S+, A_hat)` (state-major, `states`
/// blocks of grid masses) until one step changes it by at most `tolerance`
/// in L1 norm; returns it with the iterations taken and the last
/// change.
fn power_iterate(
    mut current: Vec<f64>,
    states: usize,
    p: f64,
    quiet: &[(usize, f64)],
    alarmed: &[(usize, f64)],
    tolerance: f64,
    ell: f64,
) -> (Vec<f64>, usize, f64) {
    let n = quiet.len();
    let q = 1.0 - p;
    let mut next = vec![0.0; states * n];
    let mut gathered = vec![0.0; n];
    let max_iterations = (2000.0 * ell) as usize + 1000;
    let mut iterations = 0;
    let mut last_change = f64::INFINITY;
    while iterations < max_iterations && last_change > tolerance {
        next.fill(0.0);
        let block = |s: usize| &current[s * n..(s + 1) * n];
        for to in 0..states {
            // The mass that moves into state `to` without an alarm: up from
            // `to - 1`, down from `to + 1`, and for state 0 down from itself.
            match (to, to + 1 < states) {
                (0, true) => combine(&mut gathered, block(0), q, block(1), q),
                (0, false) => combine(&mut gathered, block(0), q, block(0), 0.0),
                (_, true) => combine(&mut gathered, block(to - 1), p, block(to + 1), q),
                (_, false) => combine(&mut gathered, block(to - 1), p, block(to - 1), 0.0),
            }
            scatter(&gathered, 1.0, quiet, &mut next[to * n..(to + 1) * n]);
        }
        // The alarm: the step up from tau - 1, back to state 0.
        scatter(block(states - 1), p, alarmed, &mut next[..n]);

        let mut change = 0.0;
        for (new, old) in next.iter_mut().zip(&current) {
            // Masses this small carry nothing and would turn subnormal.
            if *new < 1e-290 {
                *new = 0.0;
            }
            change += (*new - old).abs();
        }
        std::mem::swap(&mut current, &mut next);
        last_change = change;
        iterations += 1;
    }
    (current, iterations, last_change)
}

/// `into = a * x + b * y`, element by element.
fn combine(into: &mut [f64], x: &[f64], a: f64, y: &[f64], b: f64) {
    for ((out, x), y) in into.iter_mut().zip(x).zip(y) {
        *out = a * x + b * y;
    }
}

fn add_scaled(into: &mut [f64], from: &[f64], factor: f64) {
    for (a, b) in into.iter_mut().zip(from) {
        *a += factor * b;
    }
}

/// Moves `factor * mass[i]` to grid points `j` and `j + 1` of `into` with
/// fractions `1 - f` and `f`, where `(j, f) = to[i]`.
///
/// Both maps of a step have slope `b < 1`, so `j` never decreases and grows by
/// at most 1 from one `i` to the next; the two open targets are kept in
/// registers rather than read back from memory for every `i`.
fn scatter(mass: &[f64], factor: f64, to: &[(usize, f64)], into: &mut [f64]) {
    let Some(&(first, _)) = to.first() else {
        return;
    };
    let (mut j, mut low, mut high) = (first, 0.0, 0.0);
    for (&m, &(target, f)) in mass.iter().zip(to) {
        if target != j {
            debug_assert_eq!(target, j + 1, "a step's map has slope below 1");
            into[j] += low;
            low = high;
            high = 0.0;
            j = target;
        }
        let m = factor * m;
        low += m * (1.0 - f);
        high += m * f;
    }
    into[j] += low;
    into[j + 1] += high;
}

/// Per state `s`, a normal density on the grid holding mass `pi_s`, tilted
/// so that its mean and variance on the grid are exactly the conditional
/// mean and variance of `A_hat` given `S+ = s` (the variance plus what the
/// grid adds: a split at fraction `f` adds `f (1 - f) h^2` per step, `h^2 / 6`
/// on average, `h^2 / (6 (1 - b^2))` in the stationary state). With the first
/// two moments right (truncating the normal at 0 alone would leave a mean
/// error of order 1e-7 that decays only like `b` per step), what is left
/// decays like `b^3` per step or faster.
fn initial_guess(chain: &AlarmChain, ell: f64, n: usize, step: f64) -> Vec<f64> {
    let (pi, first, second) = chain.mre_moments(ell);
    let b = 1.0 - 1.0 / ell;
    let grid = step * step / (6.0 * (1.0 - b * b));
    let mut guess = vec![0.0; chain.tau * n];
    for s in 0..chain.tau {
        let cells = &mut guess[s * n..(s + 1) * n];
        let mean = first[s] / pi[s];
        let variance = (second[s] / pi[s] - mean * mean).max(0.0) + grid;
        for (i, cell) in cells.iter_mut().enumerate() {
            let z = i as f64 * step - mean;
            *cell = (-0.5 * z * z / variance).exp();
        }
        let total: f64 = cells.iter().sum();
        if total > 0.0 {
            tilt_to_moments(cells, step, mean, variance);
            let total: f64 = cells.iter().sum();
            cells.iter_mut().for_each(|c| *c *= pi[s] / total);
        } else {
            let nearest = ((mean / step).round().max(0.0) as usize).min(n - 1);
            cells[nearest] = pi[s];
        }
    }
    guess
}

/// Multiplies `cells` (grid masses at `i * step`) by `1 + c1 (x - m) +
/// c2 ((x - m)^2 - v)`, with `m`, `v` their own mean and variance, choosing
/// `c1`, `c2` so that the result has mean `mean` and variance `variance`.
/// Leaves `cells` as they are if their moments are degenerate.
fn tilt_to_moments(cells: &mut [f64], step: f64, mean: f64, variance: f64) {
    let total: f64 = cells.iter().sum();
    let moment = |k: i32, centre: f64| -> f64 {
        cells
            .iter()
            .enumerate()
            .map(|(i, c)| c * (i as f64 * step - centre).powi(k))
            .sum::<f64>()
            / total
    };
    let m = moment(1, 0.0);
    let v = moment(2, m);
    let (m3, m4) = (moment(3, m), moment(4, m));
    // With d = x - m and tilt 1 + c1 d + c2 (d^2 - v), the total is kept,
    // the new mean is m + c1 v + c2 m3 and the new second moment about m is
    // v + c1 m3 + c2 (m4 - v^2).
    let want_mean = mean - m;
    let want_second = variance + want_mean * want_mean - v;
    let det = v * (m4 - v * v) - m3 * m3;
    if det.is_nan() || det <= 0.0 {
        return;
    }
    let c1 = (want_mean * (m4 - v * v) - m3 * want_second) / det;
    let c2 = (v * want_second - m3 * want_mean) / det;
    for (i, cell) in cells.iter_mut().enumerate() {
        let d = i as f64 * step - m;
        // The tilt is tiny; it could only turn negative tens of standard
        // deviations out, where the masses are far below f64's range anyway.
        *cell *= (1.0 + c1 * d + c2 * (d * d - v)).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::cusign::Cusign;
    use crate::detect::mre::Mre;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// DESIGN.md, "Reference numbers": tau, theta(50), theta(100), theta_inf.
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
            assert!((mean_time_to_alarm(tau, 0.5) - t * (t + 1.0)).abs() < 1e-10);
        }
    }

    #[test]
    fn chain_for_p_plus_0_6_and_tau_4_has_mu_1_11_9753_and_theta_100_0_5293() {
        let chain = AlarmChain::new(4, 0.6);
        assert!((chain.mean_time_to_alarm() - 11.9753).abs() < 5e-5);
        assert!((theta(4, 0.6, 100.0) - 0.5293).abs() < 5e-5);
        // S- of the same signs is the chain with p mirrored: a longer wait.
        assert!(mean_time_to_alarm(4, 0.4) > chain.mean_time_to_alarm());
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
                theta_limit(tau, 0.5),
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
    struct Simulated {
        rate_plus: f64,
        rate_minus: f64,
        mean_plus: f64,
        variance_plus: f64,
        variance_minus: f64,
        values_plus: Vec<f64>,
    }

    fn simulate(tau: u32, p: f64, ell: f64, samples: usize, seed: u64, keep: bool) -> Simulated {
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

    #[test]
    fn distribution_has_the_exact_mean_and_variance_of_the_stationary_mre() {
        for (tau, p, ell) in [
            (3, 0.5, 100.0),
            (4, 0.6, 50.0),
            (1, 0.5, 20.0),
            (2, 0.4, 30.0),
        ] {
            let d = MreDistribution::new(tau, p, ell);
            let chain = AlarmChain::new(tau, p);
            assert!((d.mean() - chain.expected_alarm_rate()).abs() < 1e-12);
            let exact = chain.mre_variance(ell);
            // The grid adds about h^2 ell / 12 to the variance.
            let grid = (d.top() / (d.bins() - 1) as f64).powi(2) * ell / 12.0;
            assert!(
                (d.variance() - exact - grid).abs() < 0.05 * grid + 1e-12 * exact,
                "tau {tau}, p {p}, ell {ell}: {} vs {exact} + {grid}",
                d.variance()
            );
            let (iterations, change) = d.convergence();
            assert!(
                change <= 1e-12 / ell,
                "{iterations} iterations left {change}"
            );
        }
    }

    #[test]
    fn distribution_quantiles_and_exit_rate_agree_with_monte_carlo() {
        let (tau, ell) = (3, 100.0);
        let d = MreDistribution::new(tau, 0.5, ell);
        let levels = [0.001, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999];
        let points: Vec<f64> = levels.iter().map(|&q| d.quantile(q)).collect();
        let (lower, upper) = (d.quantile(0.02), d.quantile(0.98));
        let inside = |x: f64| lower <= x && x <= upper;

        // 20 consecutive batches of one long run; the spread of the batch
        // estimates gives their standard error, correlation included.
        let (batches, per_batch) = (20, 1_000_000);
        let sim = simulate(tau, 0.5, ell, batches * per_batch, 0x0e71_7000, true);
        let mut below = vec![vec![0.0; batches]; levels.len()];
        let mut exits = vec![0.0; batches];
        for (b, batch) in sim.values_plus.chunks(per_batch).enumerate() {
            for (l, &x) in points.iter().enumerate() {
                below[l][b] = batch.iter().filter(|&&a| a <= x).count() as f64 / per_batch as f64;
            }
            exits[b] = batch
                .windows(2)
                .filter(|w| inside(w[0]) && !inside(w[1]))
                .count() as f64
                / per_batch as f64;
        }
        let mean_and_error = |xs: &[f64]| {
            let n = xs.len() as f64;
            let mean = xs.iter().sum::<f64>() / n;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
            (mean, (var / n).sqrt())
        };
        for (l, &q) in levels.iter().enumerate() {
            let (mc, se) = mean_and_error(&below[l]);
            eprintln!("P(A <= Q({q})) = {mc:.5} +- {se:.5}; Q = {:.6}", points[l]);
            assert!(
                (mc - q).abs() < 4.0 * se + 1e-4,
                "level {q}: Monte Carlo {mc} +- {se}"
            );
        }
        let (mc, se) = mean_and_error(&exits);
        let exact = d.exit_rate(lower, upper);
        eprintln!(
            "exit rate of [Q(0.02), Q(0.98)]: exact {exact:.4e}, Monte Carlo {mc:.4e} +- {se:.1e}"
        );
        assert!(
            (mc - exact).abs() < 4.0 * se,
            "exit rate {exact} vs {mc} +- {se}"
        );
        assert!(
            se < 0.02 * exact,
            "the Monte Carlo is sharp enough to test the exit rate"
        );
    }

    #[test]
    fn normal_approximation_overstates_the_lower_tail_of_the_mre() {
        // DESIGN.md's caution: the normal law of pro:CUSIGN_distribution is
        // poor at the lower bound. Its 0.1% point holds far less than 0.1%.
        let (tau, ell) = (3, 100.0);
        let d = MreDistribution::new(tau, 0.5, ell);
        let e = d.expected();
        let sd = (theta(tau, 0.5, ell) * e * (1.0 - e) / (2.0 * ell - 1.0)).sqrt();
        let normal_lower = e + crate::detect::bounds::normal_quantile(1e-3) * sd;
        let normal_upper = e - crate::detect::bounds::normal_quantile(1e-3) * sd;
        let below = d.cdf(normal_lower);
        let above = 1.0 - d.cdf(normal_upper);
        eprintln!("normal 0.1% points hold {below:.2e} below and {above:.2e} above");
        assert!(below < 0.3e-3, "lower tail {below}");
        assert!(above > 1e-3, "upper tail {above}");
    }

    #[test]
    fn cdf_and_quantile_are_inverse() {
        let d = MreDistribution::new(3, 0.5, 50.0);
        for q in [1e-12, 1e-6, 0.01, 0.3, 0.5, 0.7, 0.99] {
            let x = d.quantile(q);
            assert!((d.cdf(x) - q).abs() < 1e-9 * q.max(1e-3), "q = {q}");
        }
        // Upper quantiles keep the digits of small upper tails.
        let x = d.upper_quantile(1e-12);
        assert!(x > d.quantile(0.99) && x <= d.top());
        assert_eq!(d.cdf(-1.0), 0.0);
        assert!((d.cdf(d.top()) - 1.0).abs() < 1e-12);
        assert!(d.quantile(f64::NAN).is_nan());
    }

    #[test]
    fn exit_rate_is_zero_for_bounds_that_hold_everything() {
        let d = MreDistribution::new(3, 0.5, 50.0);
        // The grid's linear split leaks a trace of mass where A_hat cannot be.
        assert!(d.exit_rate(0.0, d.top()) < 1e-60);
        assert_eq!(d.exit_rate(0.2, 0.1), 0.0, "an empty band");
        assert!(
            d.exit_rate(d.quantile(0.1), d.quantile(0.9))
                > d.exit_rate(d.quantile(0.01), d.quantile(0.99))
        );
    }

    #[test]
    fn bounds_for_an_exit_budget_meet_it_and_are_symmetric_in_probability() {
        let d = MreDistribution::new(3, 0.5, 100.0);
        let mut previous_tail = 0.5;
        for budget in [1e-3, 1e-5, 1e-7, 1e-9] {
            let found = d.bounds_for_exit_rate(budget);
            let b = found.bounds;
            assert!(found.exit_rate <= budget);
            assert!(
                found.exit_rate > 0.99 * budget,
                "the bisection stops at the budget"
            );
            assert!((d.exit_rate(b.lower, b.upper) - found.exit_rate).abs() < 1e-18);
            assert!((d.cdf(b.lower) / found.tail - 1.0).abs() < 1e-6);
            assert!(((1.0 - d.cdf(b.upper)) / found.tail - 1.0).abs() < 1e-3);
            assert!(
                found.tail < previous_tail,
                "a smaller budget widens the bounds"
            );
            assert!(b.lower < b.expected && b.expected < b.upper);
            previous_tail = found.tail;
            eprintln!(
                "budget {budget:e}: tail {:.3e}, [{:.5}, {:.5}]",
                found.tail, b.lower, b.upper
            );
        }
        let free = d.bounds_for_exit_rate(1.0);
        assert_eq!(free.tail, 0.5);
        let none = d.bounds_for_exit_rate(0.0);
        assert!(none.tail <= 1e-290 && none.exit_rate < 1e-60);
    }

    #[test]
    fn distribution_for_s_minus_is_the_mirrored_chain() {
        let plus = MreDistribution::new(4, 0.4, 50.0);
        assert!((plus.expected() - expected_alarm_rate(4, 0.4)).abs() < 1e-15);
        let minus = MreDistribution::new(4, 0.6, 50.0);
        assert!(minus.expected() > plus.expected());
    }

    #[test]
    #[ignore = "a measurement, not a check"]
    fn finer_grids_barely_move_quantiles_and_exit_rates() {
        for bins in [1000, 2000, 4000, 8000, 16000] {
            let d = MreDistribution::with_bins(3, 0.5, 100.0, bins);
            let (lower, upper) = (d.quantile(0.02), d.quantile(0.98));
            let b = d.bounds_for_exit_rate(1e-7);
            eprintln!("bins {bins}: Q(0.001) {:.6} Q(0.999) {:.6} exit {:.6e} tail(1e-7) {:.4e} [{:.5}, {:.5}]", d.quantile(0.001), d.quantile(0.999), d.exit_rate(lower, upper), b.tail, b.bounds.lower, b.bounds.upper);
        }
    }

    /// Build time of the start-up case; run with
    /// `cargo test -p meshwatch-analyze --release distribution_builds_fast -- --ignored --nocapture`.
    #[test]
    #[ignore = "a measurement, not a check"]
    fn distribution_builds_fast_enough_for_start_up() {
        for (tau, ell) in [(3, 100.0), (3, 50.0), (6, 100.0), (3, 500.0), (3, 100.0)] {
            // The fastest of a few builds: the machine is shared.
            let mut build = std::time::Duration::MAX;
            let mut d = MreDistribution::new(tau, 0.5, ell);
            for _ in 0..5 {
                let start = std::time::Instant::now();
                d = MreDistribution::new(tau, 0.5, ell);
                build = build.min(start.elapsed());
            }
            let start = std::time::Instant::now();
            let found = d.bounds_for_exit_rate(1e-7);
            let search = start.elapsed();
            eprintln!(
                "tau {tau}, ell {ell}: build {build:?} ({:?} iterations), bounds search {search:?}, tail {:.3e}",
                d.convergence(),
                found.tail
            );
        }
    }
}
