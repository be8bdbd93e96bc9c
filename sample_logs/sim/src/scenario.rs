//! Scenario files: a mission (the sections of a mission file, README's "The
//! mission file") plus what the
//! simulator needs to stage a run: robots and their starts, attacks, objects.
//!
//! ```toml
//! [scenario]
//! name = "paper_sim_n10"
//! duration = 90.0          # s
//! seed = 1
//! [[robot]]
//! start = [0.0, 0.0]       # named robot1, robot2, ... in order
//! [[attack]]
//! robot = "robot4"
//! kind = "drift"           # drift | offset | obstacles | neighbors
//! start = 20.0
//! rate = [0.0, 0.01]       # m/s, drift only
//! [[object]]
//! position = [12.0, 4.0]
//! [model]                  # ... and every mission section
//! ```

use std::path::Path;

use meshwatch_analyze::{Mission, MissionError};
use serde::Deserialize;

/// A parsed scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// `[scenario]`.
    pub meta: ScenarioMeta,
    /// `[[robot]]`, in file order.
    pub robots: Vec<RobotSpec>,
    /// `[[attack]]`.
    pub attacks: Vec<AttackSpec>,
    /// `[[object]]`.
    pub objects: Vec<ObjectSpec>,
    /// Every mission section of the file, over the defaults.
    pub mission: Mission,
}

/// `[scenario]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioMeta {
    /// The scenario's name (the log's).
    pub name: String,
    #[serde(default)]
    /// What it stages, in a sentence or two.
    pub description: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Seed of the noise; `--seed` overrides.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The log clock at the first step, s since the Unix epoch.
    #[serde(default = "default_start_time")]
    pub start_time: f64,
    /// How odometry is written: `"world"` (frame `world`) or `"turtlebot"`
    /// (each robot in its own `odom` frame, with `base_footprint` children;
    /// the odom origins go into the mission's `[robots.<r>]`).
    #[serde(default = "default_odometry")]
    pub odometry: String,
    /// Write the `/<r>/received` topics (the received profile). Default true.
    #[serde(default = "default_true")]
    pub received: bool,
    /// Probability that a broadcast does not reach a receiver in range (a
    /// lossy radio), drawn per broadcast and receiver. Default 0.
    #[serde(default)]
    pub packet_loss: f64,
}

fn default_seed() -> u64 {
    1
}
fn default_start_time() -> f64 {
    1_767_225_600.0 // 2026-01-01T00:00:00Z
}
fn default_odometry() -> String {
    "world".into()
}
fn default_true() -> bool {
    true
}

/// `[[robot]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Default `robot<N>`, N counting from 1 in file order.
    #[serde(default)]
    pub name: Option<String>,
    /// Start position, m.
    pub start: [f64; 2],
    /// Initial heading, rad (for odometry frames). Default 0.
    #[serde(default)]
    pub yaw: f64,
}

/// `[[attack]]`: a man-in-the-middle on one robot's broadcasts
/// (eq:spoofed_information).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttackSpec {
    /// The robot whose broadcasts are falsified.
    pub robot: String,
    /// `drift`: a position ramp matched by a velocity offset (kinematically
    /// consistent, stealthy), capped at `max_offset`; `offset`: a constant
    /// state offset; `obstacles`: every broadcast obstacle moved by `offset`;
    /// `neighbors`: ids removed from / added to the neighbour set.
    pub kind: String,
    /// s from the start.
    pub start: f64,
    #[serde(default)]
    /// s from the start; none: until the end.
    pub end: Option<f64>,
    /// Drift rate, m/s.
    #[serde(default)]
    pub rate: [f64; 2],
    /// Cap of the drift's position offset, m. Default 2.
    #[serde(default = "default_max_offset")]
    pub max_offset: f64,
    /// `offset`: `[px, py, vx, vy]`; `obstacles`: `[dx, dy, 0, 0]`.
    #[serde(default)]
    pub offset: [f64; 4],
    #[serde(default)]
    /// `neighbors`: ids removed from the broadcast neighbour set.
    pub remove: Vec<String>,
    #[serde(default)]
    /// `neighbors`: ids added to it.
    pub add: Vec<String>,
}

fn default_max_offset() -> f64 {
    2.0
}

/// `[[object]]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    #[serde(default)]
    /// Default `object<N>`, N counting from 1 in file order.
    pub name: Option<String>,
    /// Position, m.
    pub position: [f64; 2],
}

#[derive(Deserialize)]
struct Staging {
    scenario: ScenarioMeta,
    #[serde(default)]
    robot: Vec<RobotSpec>,
    #[serde(default)]
    attack: Vec<AttackSpec>,
    #[serde(default)]
    object: Vec<ObjectSpec>,
}

/// What was wrong with a scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read, or is not a scenario.
    #[error("{path}: {message}")]
    Read {
        /// The file, or the bundled name.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Its mission sections are not a valid mission.
    #[error("scenario {name}: {source}")]
    Mission {
        /// The scenario's name.
        name: String,
        /// What is wrong with the mission, naming the key.
        #[source]
        source: MissionError,
    },
    /// A part of the scenario is not valid.
    #[error("scenario {name}: {message}")]
    Invalid {
        /// The scenario's name.
        name: String,
        /// What went wrong.
        message: String,
    },
}

/// The bundled scenarios, by name.
pub const BUNDLED: [(&str, &str); 3] = [
    ("paper_sim_n10", include_str!("../../paper_sim_n10.toml")),
    (
        "turtlebot_exp_n5",
        include_str!("../../turtlebot_exp_n5.toml"),
    ),
    ("nominal_n10", include_str!("../../nominal_n10.toml")),
];

impl Scenario {
    /// A bundled scenario by name, or a scenario file by path.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some((_, text)) = BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            return Scenario::parse(text, name_or_path);
        }
        let path = Path::new(name_or_path);
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
            path: name_or_path.to_string(),
            message: if e.kind() == std::io::ErrorKind::NotFound {
                format!(
                    "no such file, and not a bundled scenario (bundled: {})",
                    BUNDLED.map(|(n, _)| n).join(", ")
                )
            } else {
                e.to_string()
            },
        })?;
        Scenario::parse(&text, name_or_path)
    }

    /// Parses a scenario's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let read_err = |message: String| ScenarioError::Read {
            path: origin.to_string(),
            message,
        };
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| read_err(format!("not valid TOML: {e}")))?;
        let mut staging = toml::Table::new();
        for key in ["scenario", "robot", "attack", "object"] {
            if let Some(v) = table.remove(key) {
                staging.insert(key.to_string(), v);
            }
        }
        let staging: Staging = toml::Value::Table(staging)
            .try_into()
            .map_err(|e: toml::de::Error| read_err(e.message().to_string()))?;
        let name = staging.scenario.name.clone();
        let mission_text = toml::to_string(&table).expect("a parsed table serialises");
        let mission =
            Mission::from_toml_str(&mission_text).map_err(|source| ScenarioError::Mission {
                name: name.clone(),
                source,
            })?;
        let mut robots = staging.robot;
        for (i, r) in robots.iter_mut().enumerate() {
            r.name.get_or_insert_with(|| format!("robot{}", i + 1));
        }
        let scenario = Scenario {
            meta: staging.scenario,
            robots,
            attacks: staging.attack,
            objects: staging.object,
            mission,
        };
        scenario.check()?;
        Ok(scenario)
    }

    /// The robot names, in id order.
    pub fn robot_names(&self) -> Vec<String> {
        self.robots
            .iter()
            .map(|r| r.name.clone().expect("names are filled in by parse"))
            .collect()
    }

    /// Keeps `n` robots: the first `n` of the file, then more on a grid
    /// behind the formation. Attacks on dropped robots are dropped.
    pub fn resize(&mut self, n: usize) {
        let spacing = self.mission.model.l0_v;
        let (min_x, min_y) = self.robots.iter().fold((0.0f64, 0.0f64), |(x, y), r| {
            (x.min(r.start[0]), y.min(r.start[1]))
        });
        let columns = (n as f64).sqrt().ceil().max(1.0) as usize;
        let mut extra = 0usize;
        while self.robots.len() < n {
            let i = self.robots.len();
            let col = extra % columns;
            let row = extra / columns;
            extra += 1;
            self.robots.push(RobotSpec {
                name: Some(format!("robot{}", i + 1)),
                start: [
                    min_x - spacing * (1.0 + row as f64),
                    min_y + spacing * col as f64,
                ],
                yaw: 0.0,
            });
        }
        self.robots.truncate(n);
        let names = self.robot_names();
        self.attacks.retain(|a| names.contains(&a.robot));
    }

    fn check(&self) -> Result<(), ScenarioError> {
        let invalid = |message: String| ScenarioError::Invalid {
            name: self.meta.name.clone(),
            message,
        };
        if !self.meta.duration.is_finite() || self.meta.duration <= 0.0 {
            return Err(invalid("scenario.duration must be positive".into()));
        }
        let names = self.robot_names();
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(invalid(format!("robot name {n} appears twice")));
            }
        }
        for a in &self.attacks {
            if !names.contains(&a.robot) {
                return Err(invalid(format!("attack on unknown robot {}", a.robot)));
            }
            if !["drift", "offset", "obstacles", "neighbors"].contains(&a.kind.as_str()) {
                return Err(invalid(format!(
                    "attack kind {} (expected drift, offset, obstacles or neighbors)",
                    a.kind
                )));
            }
        }
        if !(0.0..1.0).contains(&self.meta.packet_loss) {
            return Err(invalid(format!(
                "scenario.packet_loss {} must lie in [0, 1)",
                self.meta.packet_loss
            )));
        }
        if !["world", "turtlebot"].contains(&self.meta.odometry.as_str()) {
            return Err(invalid(format!(
                "scenario.odometry {} (expected world or turtlebot)",
                self.meta.odometry
            )));
        }
        Ok(())
    }
}
