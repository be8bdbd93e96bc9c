//! The exact stationary distribution of the MRE (eq:MRE_algorithm) fed by
//! the alarms of one CUSIGN test variable, from the Markov chain of
//! [`super::chain`].
//!
//! The normal approximation of `pro:CUSIGN_distribution` is poor in the lower
//! tail (docs/model.md, *Budget bounds*). [`MreDistribution`] computes the
//! stationary distribution of `(S+, A_hat)` on a grid, and from it quantiles,
//! the rate at which `A_hat` leaves a band (false isolations per sample) and
//! bounds calibrated to a budget of that rate.

use super::bounds::AlarmBounds;
use super::chain::AlarmChain;

/// The default number of grid points of [`MreDistribution`].
pub(crate) const DEFAULT_BINS: usize = 4000;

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
/// conditional means and variances (from the chain), so what is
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
/// 1 ms. The bench `mre_distribution` measures it; the example
/// `mre_grid_resolution` measures the effect of the grid.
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
    /// `DEFAULT_BINS` (4000) grid points. For `A_hat-` pass `1 - p_plus`.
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
        let states = chain.states();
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
    let mut guess = vec![0.0; chain.states() * n];
    for s in 0..chain.states() {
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
    use crate::detect::chain::tests::simulate;
    use crate::detect::chain::{expected_alarm_rate, theta};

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
        // docs/model.md, *Budget bounds*: the normal law of pro:CUSIGN_distribution is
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
}
