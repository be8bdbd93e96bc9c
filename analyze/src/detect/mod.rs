//! The detectors of the paper's section III, each a small state machine or a
//! closed-form computation. See docs/model.md, from *CUSIGN* to *Sign
//! switching and the hidden signature*.

pub(crate) mod bounds;
pub(crate) mod chain;
pub(crate) mod cusign;
pub(crate) mod mre;
pub(crate) mod mre_distribution;
pub(crate) mod sign_switch;
