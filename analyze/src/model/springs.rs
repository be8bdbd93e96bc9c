//! The virtual spring-damper controls: the primary model of eq:spring_force
//! and the hidden model of eq:signature_spring_force.

use super::Vec2;
use crate::mission::{HiddenParams, ModelParams};

/// The primary control `u_i` of eq:spring_force for a vehicle at `position`
/// with velocity `velocity`:
///
/// - a spring `kappa_v (l_ij - l0_v)` toward each neighbour in `S_i`,
/// - for each obstacle within sensing range `delta_r`, a spring that only
///   repels: `kappa_o max(0, l0_o - l_io)` away from it (docs/model.md, *The
///   primary control*, on the paper's `-kappa_o (l_io - l0_o) d_io`),
/// - a goal spring `kappa_g l_ig` toward the goal,
/// - damping `-gamma_v v`.
///
/// The sums run in the order given, so two callers that pass the same inputs
/// in the same order get bit-identical results: a vehicle and an observer
/// predicting it (eq:neighbor_predict) must agree exactly.
pub fn primary_control(
    params: &ModelParams,
    position: Vec2,
    velocity: Vec2,
    neighbors: impl IntoIterator<Item = Vec2>,
    obstacles: impl IntoIterator<Item = Vec2>,
) -> Vec2 {
    let mut u = Vec2::zeros();
    for pj in neighbors {
        let d = pj - position;
        let l = d.norm();
        if l > 0.0 {
            u += params.kappa_v * (l - params.l0_v) * (d / l);
        }
    }
    for po in obstacles {
        let d = position - po;
        let l = d.norm();
        if l > 0.0 && l <= params.delta_r && l < params.l0_o {
            u += params.kappa_o * (params.l0_o - l) * (d / l);
        }
    }
    let goal = Vec2::new(params.goal[0], params.goal[1]);
    u += params.kappa_g * (goal - position);
    u - params.gamma_v * velocity
}

/// The hidden control `u_i^H` of eq:signature_spring_force: one spring to the
/// object and damping; neighbour and goal springs are dropped.
pub fn hidden_control(params: &HiddenParams, position: Vec2, velocity: Vec2, object: Vec2) -> Vec2 {
    let d = object - position;
    let l = d.norm();
    let spring = if l > 0.0 {
        params.kappa_h * (l - params.l0_h) * (d / l)
    } else {
        Vec2::zeros()
    };
    spring - params.gamma_h * velocity
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ModelParams {
        ModelParams {
            goal: [0.0, 0.0],
            ..ModelParams::default()
        }
    }

    #[test]
    fn a_vehicle_at_the_goal_at_rest_feels_no_force() {
        let u = primary_control(&params(), Vec2::zeros(), Vec2::zeros(), [], []);
        assert_eq!(u, Vec2::zeros());
    }

    #[test]
    fn a_neighbour_farther_than_the_rest_length_pulls_and_closer_pushes() {
        let p = ModelParams {
            kappa_g: 0.0,
            ..params()
        };
        let far = primary_control(&p, Vec2::zeros(), Vec2::zeros(), [Vec2::new(2.5, 0.0)], []);
        // kappa_v (2.5 - 1.5) = 0.6 toward +x.
        assert!((far - Vec2::new(0.6, 0.0)).norm() < 1e-12, "{far}");
        let near = primary_control(&p, Vec2::zeros(), Vec2::zeros(), [Vec2::new(0.0, 1.0)], []);
        // kappa_v (1 - 1.5) = -0.3 along +y: a push toward -y.
        assert!((near - Vec2::new(0.0, -0.3)).norm() < 1e-12, "{near}");
    }

    #[test]
    fn an_obstacle_only_repels_and_only_inside_its_rest_length() {
        let p = ModelParams {
            kappa_g: 0.0,
            ..params()
        };
        let o = Vec2::new(0.5, 0.0);
        let u = primary_control(&p, Vec2::zeros(), Vec2::zeros(), [], [o]);
        // kappa_o (l0_o - 0.5) = 2 * 0.5 = 1 away from the obstacle, toward -x.
        assert!((u - Vec2::new(-1.0, 0.0)).norm() < 1e-12, "{u}");
        // Between l0_o and delta_r the spring is attached but slack.
        let slack = primary_control(&p, Vec2::zeros(), Vec2::zeros(), [], [Vec2::new(1.2, 0.0)]);
        assert_eq!(slack, Vec2::zeros());
    }

    #[test]
    fn goal_spring_is_linear_in_distance_and_damping_opposes_velocity() {
        let p = ModelParams {
            goal: [10.0, 0.0],
            ..ModelParams::default()
        };
        let u = primary_control(&p, Vec2::zeros(), Vec2::new(0.0, 0.5), [], []);
        // kappa_g * 10 = 0.25 toward +x; gamma_v * 0.5 = 0.5 toward -y.
        assert!((u - Vec2::new(0.25, -0.5)).norm() < 1e-12, "{u}");
    }

    #[test]
    fn hidden_spring_pulls_to_the_rest_length_around_the_object() {
        let h = HiddenParams::default();
        let u = hidden_control(&h, Vec2::zeros(), Vec2::zeros(), Vec2::new(2.5, 0.0));
        // kappa_h (2.5 - 0.5) = 1.25 * 2 = 2.5 toward the object.
        assert!((u - Vec2::new(2.5, 0.0)).norm() < 1e-12, "{u}");
        let at_rest = hidden_control(&h, Vec2::zeros(), Vec2::zeros(), Vec2::new(0.0, 0.5));
        assert!(at_rest.norm() < 1e-12);
    }
}
