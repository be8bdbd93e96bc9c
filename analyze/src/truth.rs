//! The ground truth a simulated (or instrumented) run records beside its
//! messages: attack windows, objects and discoveries. A log embeds it as JSON
//! so that an analysis can score itself.

use serde::{Deserialize, Serialize};

/// What really happened in a run. Times are seconds from the log's first
/// message.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GroundTruth {
    /// The robots of the run, in id order.
    pub robots: Vec<String>,
    /// The man-in-the-middle attacks of the run.
    pub attacks: Vec<AttackWindow>,
    /// The objects of interest placed in the map.
    pub objects: Vec<ObjectTruth>,
    /// Which robot found which object, and when.
    pub discoveries: Vec<Discovery>,
    /// Every stretch a robot spent on the hidden model, whether it sensed
    /// the object itself or followed a teammate's signature.
    pub tasks: Vec<TaskTruth>,
}

/// A robot on the hidden model (eq:signature_spring_force).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskTruth {
    /// The robot.
    pub robot: String,
    /// When it switched to the hidden model, s.
    pub start_s: f64,
    /// When it returned to the primary model; None: at the end of the run.
    pub end_s: Option<f64>,
}

/// A man-in-the-middle attack on one robot's broadcasts (eq:spoofed_information).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttackWindow {
    /// The robot whose broadcasts were falsified.
    pub robot: String,
    /// `drift`, `offset`, `obstacles` or `neighbors`.
    pub kind: String,
    /// When the attack began, s.
    pub start_s: f64,
    /// None: until the end of the run.
    pub end_s: Option<f64>,
    /// The receivers whose copies were falsified; empty: every receiver.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub receivers: Vec<String>,
}

/// An object of interest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectTruth {
    /// The object's name, e.g. `object1`.
    pub name: String,
    /// Where it is, m.
    pub position: [f64; 2],
}

/// A robot sensing an object and switching to the hidden model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Discovery {
    /// The robot that sensed the object.
    pub robot: String,
    /// The object's name.
    pub object: String,
    /// When it sensed it, s.
    pub t_s: f64,
}

impl GroundTruth {
    /// As the JSON a log embeds (metadata `meshwatch/ground_truth`).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("ground truth always serialises")
    }

    /// Reads the JSON a log embeds; a part it leaves out is empty.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Every robot's time on the hidden model, `(robot, from_s, to_s)`: the
    /// recorded tasks, or (a log from before tasks were recorded) each
    /// discovery for `task_duration`.
    pub fn task_windows(&self, task_duration: f64) -> Vec<(String, f64, f64)> {
        if !self.tasks.is_empty() {
            return self
                .tasks
                .iter()
                .map(|t| (t.robot.clone(), t.start_s, t.end_s.unwrap_or(f64::INFINITY)))
                .collect();
        }
        self.discoveries
            .iter()
            .map(|d| (d.robot.clone(), d.t_s, d.t_s + task_duration))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_truth_survives_its_json_and_missing_parts_are_empty() {
        let g = GroundTruth {
            robots: vec!["robot1".into(), "robot4".into()],
            attacks: vec![AttackWindow {
                robot: "robot4".into(),
                kind: "drift".into(),
                start_s: 15.0,
                end_s: Some(30.000000000000004),
                receivers: vec!["robot1".into()],
            }],
            objects: vec![ObjectTruth {
                name: "object1".into(),
                position: [12.0, 4.0],
            }],
            discoveries: vec![Discovery {
                robot: "robot1".into(),
                object: "object1".into(),
                t_s: 31.1,
            }],
            tasks: vec![TaskTruth {
                robot: "robot1".into(),
                start_s: 31.1,
                end_s: Some(51.1),
            }],
        };
        assert_eq!(GroundTruth::from_json(&g.to_json()).unwrap(), g);
        let partial = GroundTruth::from_json(r#"{"robots": ["a"]}"#).unwrap();
        assert_eq!(partial.robots, ["a"]);
        assert!(partial.attacks.is_empty() && partial.objects.is_empty());
        assert!(GroundTruth::from_json("[1, 2]").is_err());
        // An attack on every link writes no receivers, as before they existed.
        let mut every = g.clone();
        every.attacks[0].receivers.clear();
        assert!(!every.to_json().contains("receivers"));
        assert_eq!(GroundTruth::from_json(&every.to_json()).unwrap(), every);
    }
}
