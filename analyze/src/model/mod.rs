//! The model of the paper's section II: vehicles, estimation and control.

pub mod dynamics;
pub mod gabriel;
pub mod hidden;
pub mod kalman;
pub mod springs;

/// A planar vector, m or m/s.
pub type Vec2 = nalgebra::Vector2<f64>;
/// A vehicle state `x = [px, py, vx, vy]`.
pub type State = nalgebra::Vector4<f64>;

/// The position part of a state.
pub fn position(x: &State) -> Vec2 {
    Vec2::new(x[0], x[1])
}

/// The velocity part of a state.
pub fn velocity(x: &State) -> Vec2 {
    Vec2::new(x[2], x[3])
}
