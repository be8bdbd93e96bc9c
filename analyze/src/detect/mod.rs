//! The detectors of the paper's section III, each a small state machine or a
//! closed-form computation. See DESIGN.md, "The detectors".

pub mod bounds;
pub mod chain;
pub mod cusign;
pub mod mre;
pub mod sign_switch;
