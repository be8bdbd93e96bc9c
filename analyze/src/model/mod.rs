//! The model of the paper's section II: vehicles, estimation and control.

pub(crate) mod dynamics;
pub(crate) mod gabriel;
pub(crate) mod hidden;
pub(crate) mod kalman;
pub(crate) mod noise;
pub(crate) mod springs;
pub(crate) mod timing;

/// A planar vector, m or m/s.
pub type Vec2 = nalgebra::Vector2<f64>;
/// A vehicle state `x = [px, py, vx, vy]`.
pub type State = nalgebra::Vector4<f64>;

/// The position part of a state.
pub(crate) fn position(x: &State) -> Vec2 {
    Vec2::new(x[0], x[1])
}

/// The velocity part of a state.
pub(crate) fn velocity(x: &State) -> Vec2 {
    Vec2::new(x[2], x[3])
}
