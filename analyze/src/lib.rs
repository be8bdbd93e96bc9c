//! meshwatch-analyze: the pure core of meshwatch.
//!
//! It holds the model of Bonczek & Bezzo's resilient spring-damper mesh
//! (double integrator, steady-state Kalman filter, the primary control of
//! eq:spring_force, the Gabriel rule of eq:neighbor_set, the hidden model of
//! eq:signature_spring_force), the detectors of their section III (CUSIGN,
//! the MRE, the alarm-rate bounds, the sign-switch signature detector, the
//! object estimate), the per-observer detector bank that runs them on
//! received broadcasts ([`observer::Observer`]), and the mission file that
//! parameterises it all.
//!
//! It does no I/O and knows no file format: it takes decoded log records
//! ([`schema`]) and returns decisions, events and series. Everything in it is
//! deterministic.
//!
//! ```
//! use meshwatch_analyze::{mission::Mission, setup::DetectorSetup};
//! let setup = DetectorSetup::new(&Mission::default());
//! // Lemma 1 at tau = 3: E[A+] = 1 / (tau (tau + 1)).
//! assert!((setup.expected_plus - 1.0 / 12.0).abs() < 1e-12);
//! ```

pub mod calibrate;
pub mod detect;
pub mod mission;
pub mod model;
pub mod observer;
pub mod onboard;
pub mod replay;
pub mod report;
pub mod schema;
pub mod setup;
pub mod truth;
pub mod tune;
