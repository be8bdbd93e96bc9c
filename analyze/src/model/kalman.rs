//! The steady-state Kalman filter each vehicle runs on its position
//! measurements (section II, eq:output_vector), with the gain from the
//! discrete algebraic Riccati equation.
//!
//! The axes are decoupled (A, B, C and the noise are block-diagonal per axis),
//! so the filter is solved on one axis and applied to both; the 4x2 gain has
//! the same two numbers `k_p`, `k_v` on each axis.

use nalgebra::{Matrix2, Matrix4x2, Vector2};

use super::{State, Vec2};
use crate::mission::ProcessModel;

/// The converged filter for one period, process and measurement noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyKalman {
    /// Gain of the position row, per axis.
    pub k_p: f64,
    /// Gain of the velocity row, per axis.
    pub k_v: f64,
    /// Prior (predicted) error covariance of one axis, `[p, v]`.
    pub prior: Matrix2<f64>,
    /// Innovation variance per axis, `C P C' + R`.
    pub innovation_var: f64,
}

impl SteadyKalman {
    /// Solves the Riccati recursion to convergence for a double integrator
    /// with period `dt`, white acceleration noise of standard deviation
    /// `process_std` (so `Q = process_std^2 B B'`) and position measurements of
    /// standard deviation `measurement_std`.
    pub fn solve(dt: f64, process_std: f64, measurement_std: f64) -> Self {
        Self::solve_for(dt, ProcessModel::Acceleration, process_std, measurement_std)
    }

    /// [`SteadyKalman::solve`] with the process noise stated as `model`
    /// says: `Q = process_std^2 B B'` for an acceleration disturbance,
    /// `Q = process_std^2 I` for noise on each state component.
    pub fn solve_for(dt: f64, model: ProcessModel, process_std: f64, measurement_std: f64) -> Self {
        let a = Matrix2::new(1.0, dt, 0.0, 1.0);
        let b = Vector2::new(dt * dt / 2.0, dt);
        let q = match model {
            ProcessModel::Acceleration => b * b.transpose(),
            ProcessModel::State => Matrix2::identity(),
        } * (process_std * process_std);
        let r = measurement_std * measurement_std;
        let mut p = q + Matrix2::identity() * r;
        let mut prior = Matrix2::zeros();
        let mut k = Vector2::zeros();
        for _ in 0..100_000 {
            let prior_new = a * p * a.transpose() + q;
            let s = prior_new[(0, 0)] + r;
            k = Vector2::new(prior_new[(0, 0)] / s, prior_new[(1, 0)] / s);
            // Joseph form keeps the covariance symmetric and positive.
            let i_kc = Matrix2::new(1.0 - k[0], 0.0, -k[1], 1.0);
            p = i_kc * prior_new * i_kc.transpose() + k * k.transpose() * r;
            let converged = (prior_new - prior).norm() <= 1e-15 * prior_new.norm();
            prior = prior_new;
            if converged {
                break;
            }
        }
        SteadyKalman {
            k_p: k[0],
            k_v: k[1],
            prior,
            innovation_var: prior[(0, 0)] + r,
        }
    }

    /// The 4x2 gain `K` of the paper.
    pub fn gain(&self) -> Matrix4x2<f64> {
        Matrix4x2::new(self.k_p, 0.0, 0.0, self.k_p, self.k_v, 0.0, 0.0, self.k_v)
    }

    /// The measurement update: `x = x_pred + K (y - C x_pred)`.
    pub fn correct(&self, predicted: &State, measured: &Vec2) -> State {
        let nu = measured - Vec2::new(predicted[0], predicted[1]);
        State::new(
            predicted[0] + self.k_p * nu[0],
            predicted[1] + self.k_p * nu[1],
            predicted[2] + self.k_v * nu[0],
            predicted[3] + self.k_v * nu[1],
        )
    }

    /// Standard deviation of each element `q` of the inter-vehicle residual
    /// under nominal conditions (eq:update_residual_distribution):
    /// `[k_p, k_p, k_v, k_v] * sqrt(innovation_var)`.
    pub fn residual_std(&self) -> [f64; 4] {
        let s = self.innovation_var.sqrt();
        [self.k_p * s, self.k_p * s, self.k_v * s, self.k_v * s]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gain_of_a_static_position_with_no_process_noise_decays_to_zero() {
        // With no process noise the filter trusts its model more and more.
        let k = SteadyKalman::solve(1.0, 0.0, 1.0);
        assert!(k.k_p < 1e-3 && k.k_v.abs() < 1e-3, "{k:?}");
    }

    #[test]
    fn gain_matches_kalatas_closed_form_for_tracking_index_one() {
        // For the piecewise-constant white-acceleration model the steady gain
        // is Kalata's alpha-beta filter with tracking index
        // lambda = process_std dt^2 / measurement_std. By hand for lambda = 1:
        // r = (4 + lambda - sqrt(lambda^2 + 8 lambda)) / 4 = 1/2,
        // alpha = 1 - r^2 = 3/4, beta = 2 (2 - alpha) - 4 sqrt(1 - alpha) = 1/2,
        // and k_p = alpha, k_v = beta / dt.
        let k = SteadyKalman::solve(1.0, 1.0, 1.0);
        assert!((k.k_p - 0.75).abs() < 1e-9, "k_p = {}", k.k_p);
        assert!((k.k_v - 0.5).abs() < 1e-9, "k_v = {}", k.k_v);
        let k = SteadyKalman::solve(0.5, 4.0, 1.0); // lambda = 4 * 0.25 / 1 = 1 again
        assert!(
            (k.k_p - 0.75).abs() < 1e-9 && (k.k_v - 1.0).abs() < 1e-9,
            "{k:?}"
        );
    }
}
