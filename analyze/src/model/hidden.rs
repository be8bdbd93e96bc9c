//! The hidden model's expected behaviour: the maps `h` (eq:velocity_prediction,
//! speed now to speed one period later) and `f` (eq:vel_to_dist_mapping, speed
//! to distance from the object), built by simulating the hidden model of
//! eq:signature_spring_force without noise and tabulated.
//!
//! Both are read off the decaying part of the trajectory, where the speed
//! falls monotonically toward the rest length: with an overdamped hidden
//! model that part is the slow manifold, the same for every starting
//! condition once the fast transient has died out.

use super::dynamics::DoubleIntegrator;
use super::springs::hidden_control;
use super::Vec2;
use crate::mission::HiddenParams;

/// The tabulated expected behaviour of a vehicle on the hidden model.
#[derive(Clone, Debug, PartialEq)]
pub struct HiddenProfile {
    /// Speeds along the decaying trajectory, strictly decreasing.
    speeds: Vec<f64>,
    /// Distance from the object at each tabulated speed.
    distances: Vec<f64>,
    /// Rest length `l0_h`: the distance at zero speed.
    rest: f64,
    /// The speed ratio of one period on the slow tail, for speeds below the table.
    tail_ratio: f64,
}

impl HiddenProfile {
    /// Simulates the hidden model from rest at `start_distance` from the
    /// object, with period `dt`, and tabulates the decaying part.
    pub fn simulate(params: &HiddenParams, dt: f64, start_distance: f64) -> Self {
        let model = DoubleIntegrator::new(dt);
        let object = Vec2::new(start_distance, 0.0);
        let mut x = super::State::zeros();
        let mut speeds = Vec::new();
        let mut distances = Vec::new();
        let mut peaked = false;
        let mut last_speed = 0.0;
        let steps = (600.0 / dt).ceil() as usize;
        for _ in 0..steps {
            let p = Vec2::new(x[0], x[1]);
            let v = Vec2::new(x[2], x[3]);
            let speed = v.norm();
            if !peaked && speed < last_speed {
                peaked = true;
                speeds.push(last_speed);
                distances.push((object - p + v * 0.0).norm() + last_speed * 0.0);
            }
            if peaked {
                if speed >= *speeds.last().expect("pushed at the peak") {
                    break; // no longer decaying (a spring overshoot): the table ends
                }
                speeds.push(speed);
                distances.push((object - p).norm());
                if speed < 1e-6 {
                    break;
                }
            }
            last_speed = speed;
            let u = hidden_control(params, p, v, object);
            x = model.step(&x, &u);
        }
        // The peak sample was recorded one step late; rebuild the pair from the
        // first decaying sample so that distances line up with their speeds.
        if speeds.len() >= 2 {
            speeds.remove(0);
            distances.remove(0);
        }
        let n = speeds.len();
        let tail_ratio = if n >= 2 {
            speeds[n - 1] / speeds[n - 2]
        } else {
            1.0
        };
        HiddenProfile {
            speeds,
            distances,
            rest: params.l0_h,
            tail_ratio,
        }
    }

    /// `h`: the speed expected one period after `speed` (eq:velocity_prediction).
    pub fn next_speed(&self, speed: f64) -> f64 {
        let n = self.speeds.len();
        if n < 2 || !speed.is_finite() {
            return speed;
        }
        match self.locate(speed) {
            Located::Above => {
                // Faster than anything on the table: extrapolate its first step.
                speed - (self.speeds[0] - self.speeds[1])
            }
            Located::Below => speed * self.tail_ratio,
            Located::Between(k, w) => {
                // speeds[k] >= speed >= speeds[k+1]; its successor lies between
                // speeds[k+1] and speeds[k+2] by the same fraction.
                let next_hi = self.speeds[k + 1];
                let next_lo = self
                    .speeds
                    .get(k + 2)
                    .copied()
                    .unwrap_or(next_hi * self.tail_ratio);
                next_hi + w * (next_lo - next_hi)
            }
        }
    }

    /// `f`: the expected distance from the object at `speed`
    /// (eq:vel_to_dist_mapping).
    pub fn distance(&self, speed: f64) -> f64 {
        let n = self.speeds.len();
        if n < 2 || !speed.is_finite() {
            return self.rest;
        }
        match self.locate(speed) {
            Located::Above => {
                let slope =
                    (self.distances[0] - self.distances[1]) / (self.speeds[0] - self.speeds[1]);
                self.distances[0] + slope * (speed - self.speeds[0])
            }
            Located::Below => {
                let last = n - 1;
                self.rest + (self.distances[last] - self.rest) * speed / self.speeds[last]
            }
            Located::Between(k, w) => {
                self.distances[k] + w * (self.distances[k + 1] - self.distances[k])
            }
        }
    }

    /// Finds `speed` in the decreasing table.
    fn locate(&self, speed: f64) -> Located {
        let n = self.speeds.len();
        if speed > self.speeds[0] {
            return Located::Above;
        }
        if speed <= self.speeds[n - 1] {
            return Located::Below;
        }
        // First index whose speed is below `speed`.
        let idx = self.speeds.partition_point(|&s| s >= speed);
        let k = idx - 1;
        let w = (self.speeds[k] - speed) / (self.speeds[k] - self.speeds[k + 1]);
        Located::Between(k, w)
    }
}

enum Located {
    Above,
    Below,
    Between(usize, f64),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_the_slow_manifold_speed_decays_by_the_slow_pole_each_period() {
        let params = HiddenParams::default(); // poles -0.5 and -2.5 1/s
        let dt = 0.1;
        let profile = HiddenProfile::simulate(&params, dt, 6.0);
        let v = 0.5;
        let ratio = profile.next_speed(v) / v;
        assert!((ratio - (-0.5f64 * dt).exp()).abs() < 3e-3, "ratio {ratio}");
    }

    #[test]
    fn distance_is_rest_length_plus_speed_over_the_slow_pole() {
        let params = HiddenParams::default();
        let profile = HiddenProfile::simulate(&params, 0.1, 6.0);
        for v in [0.1, 0.4, 0.8] {
            let d = profile.distance(v);
            let slow = params.l0_h + v / 0.5;
            assert!(
                (d - slow).abs() < 0.05,
                "f({v}) = {d}, slow manifold {slow}"
            );
        }
        assert!((profile.distance(0.0) - params.l0_h).abs() < 1e-9);
    }

    #[test]
    fn the_maps_are_monotone() {
        let profile = HiddenProfile::simulate(&HiddenParams::default(), 0.1, 6.0);
        let mut last = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for i in 0..200 {
            let v = i as f64 * 0.01;
            let (h, f) = (profile.next_speed(v), profile.distance(v));
            assert!(h >= last.0 - 1e-12 && f >= last.1 - 1e-12, "at {v}");
            assert!(h <= v + 1e-12, "h({v}) = {h} must not exceed v");
            last = (h, f);
        }
    }
}
