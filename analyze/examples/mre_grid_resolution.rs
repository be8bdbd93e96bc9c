//! How much the grid of the exact MRE distribution moves what is read off
//! it: quantiles, the exit rate of a band, budget bounds, for 1000 to 16000
//! bins at `tau = 3`, `ell = 100` (the default, 4000, is what
//! `MreDistribution`'s documentation quotes). A measurement, not a check:
//!
//! ```text
//! cargo run --release -p meshwatch-analyze --example mre_grid_resolution
//! ```

use meshwatch_analyze::MreDistribution;

fn main() {
    for bins in [1000, 2000, 4000, 8000, 16000] {
        let d = MreDistribution::with_bins(3, 0.5, 100.0, bins);
        let (lower, upper) = (d.quantile(0.02), d.quantile(0.98));
        let b = d.bounds_for_exit_rate(1e-7);
        println!(
            "bins {bins}: Q(0.001) {:.6} Q(0.999) {:.6} exit {:.6e} tail(1e-7) {:.4e} [{:.5}, {:.5}]",
            d.quantile(0.001),
            d.quantile(0.999),
            d.exit_rate(lower, upper),
            b.tail,
            b.bounds.lower,
            b.bounds.upper
        );
    }
}
