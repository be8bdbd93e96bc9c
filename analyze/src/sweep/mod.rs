//! Re-tuning on recorded logs: parameter grids (`grid`), what each setting
//! measures against ground truth (`metrics`), the Pareto front of detection
//! delay against false isolations and the table's order (`pareto`), the
//! table as CSV (`csv`), and the alarm rates of nominal pairs for the plots
//! (`rates`). `meshwatch tune` replays; this module only measures.

mod csv;
mod grid;
mod metrics;
mod pareto;
mod rates;

pub use csv::to_csv;
pub use grid::{settings, Grid};
pub use metrics::{measure, Row};
pub use pareto::rank;
pub use rates::{RateBounds, RateDistribution, RATE_BINS};
