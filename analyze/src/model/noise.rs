//! A vehicle's noise, drawn: what the simulator and the calibrations by
//! simulation (`switch_rate`) add to a vehicle's true motion and to its
//! position measurements (eq:vehicle_dynamical_model, eq:output_vector),
//! with the process noise as the mission's `noise.process_model` states it.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::dynamics::DoubleIntegrator;
use super::{State, Vec2};
use crate::mission::ProcessModel;

/// Draws a vehicle's process and measurement noise.
#[derive(Clone, Debug)]
pub struct NoiseSampler {
    model: ProcessModel,
    process: Normal<f64>,
    measure: Normal<f64>,
}

impl NoiseSampler {
    /// Noise of standard deviations `[process, measurement]`, the process
    /// noise as `model` states it. Negative or non-finite levels are taken
    /// as 0 and a tiny measurement noise: a mission validates them first.
    pub fn new(model: ProcessModel, [process, measurement]: [f64; 2]) -> Self {
        let level = |v: f64, least: f64| if v.is_finite() { v.max(least) } else { least };
        NoiseSampler {
            model,
            process: Normal::new(0.0, level(process, 0.0)).expect("a finite, non-negative level"),
            measure: Normal::new(0.0, level(measurement, 1e-12)).expect("a finite, positive level"),
        }
    }

    /// The true state one period on under control `u`: an acceleration
    /// disturbance per axis held over the step (`x' = A x + B (u + w)`), or
    /// noise on each of the four components (`x' = A x + B u + w`).
    pub fn step(
        &self,
        dynamics: &DoubleIntegrator,
        x: &State,
        u: &Vec2,
        rng: &mut impl Rng,
    ) -> State {
        match self.model {
            ProcessModel::Acceleration => {
                let w = Vec2::new(self.process.sample(rng), self.process.sample(rng));
                dynamics.step(x, &(u + w))
            }
            ProcessModel::State => {
                let w = State::from_fn(|_, _| self.process.sample(rng));
                dynamics.step(x, u) + w
            }
        }
    }

    /// A position measurement of the true state `x`.
    pub fn measure(&self, x: &State, rng: &mut impl Rng) -> Vec2 {
        Vec2::new(
            x[0] + self.measure.sample(rng),
            x[1] + self.measure.sample(rng),
        )
    }
}
