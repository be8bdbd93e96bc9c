//! The model of the paper's section II: vehicles, estimation and control.

pub(crate) mod dynamics;
pub(crate) mod gabriel;
pub(crate) mod hidden;
pub(crate) mod kalman;
pub(crate) mod springs;

/// A planar vector, m or m/s.
pub type Vec2 = nalgebra::Vector2<f64>;
/// A vehicle state `x = [px, py, vx, vy]`.
pub type State = nalgebra::Vector4<f64>;
