//! meshwatch-viz: draws a meshwatch analysis in the Rerun viewer or into an
//! `.rrd` file. It only draws: it never decodes a file and never recomputes a
//! detector.
//!
//! Not yet written (issue 5); the crate exists so that the workspace has the
//! layout of DESIGN.md.
