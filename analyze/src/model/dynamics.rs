//! The double integrator of eq:vehicle_dynamical_model, discretised with
//! period `dt`: `A = [[I, dt I], [0, I]]`, `B = [[dt^2/2 I], [dt I]]`.

use nalgebra::{Matrix4, Matrix4x2};

use super::{State, Vec2};

/// `A` and `B` for one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DoubleIntegrator {
    /// The period, s.
    pub dt: f64,
    /// `A`: the state one period on, without control.
    pub a: Matrix4<f64>,
    /// `B`: what the control adds over one period.
    pub b: Matrix4x2<f64>,
}

impl DoubleIntegrator {
    /// The model with period `dt`.
    pub fn new(dt: f64) -> Self {
        let h = dt * dt / 2.0;
        #[rustfmt::skip]
        let a = Matrix4::new(
            1.0, 0.0, dt, 0.0,
            0.0, 1.0, 0.0, dt,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        #[rustfmt::skip]
        let b = Matrix4x2::new(
            h, 0.0,
            0.0, h,
            dt, 0.0,
            0.0, dt,
        );
        DoubleIntegrator { dt, a, b }
    }

    /// `A x + B u`: the prediction of eq:neighbor_predict, without noise.
    pub fn step(&self, x: &State, u: &Vec2) -> State {
        // Written out rather than as matrix products: this is the hot path of
        // the replay, and the structure of A and B is fixed.
        let h = self.dt * self.dt / 2.0;
        State::new(
            x[0] + self.dt * x[2] + h * u[0],
            x[1] + self.dt * x[3] + h * u[1],
            x[2] + self.dt * u[0],
            x[3] + self.dt * u[1],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_equals_the_matrix_form() {
        let m = DoubleIntegrator::new(0.1);
        let x = State::new(1.0, -2.0, 0.3, 0.4);
        let u = Vec2::new(-0.5, 0.25);
        let expected = m.a * x + m.b * u;
        assert!((m.step(&x, &u) - expected).norm() < 1e-15);
    }

    #[test]
    fn a_constant_acceleration_gives_the_kinematic_formula() {
        let m = DoubleIntegrator::new(0.2);
        let mut x = State::zeros();
        let u = Vec2::new(1.0, 0.0);
        for _ in 0..10 {
            x = m.step(&x, &u);
        }
        // 2 s at 1 m/s^2: p = t^2/2 = 2 m, v = 2 m/s, exactly for a double integrator.
        assert!((x[0] - 2.0).abs() < 1e-12 && (x[2] - 2.0).abs() < 1e-12);
    }
}
