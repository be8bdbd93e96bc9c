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
//! receivers = ["robot1"]   # only these links; default: every receiver
//! [[object]]
//! position = [12.0, 4.0]
//! [fleet]                  # how the vehicles tick and talk; all optional
//! timing = "sync"          # sync (the paper) | async | latency
//! latency_steps = 1        # latency: the control at k uses step k - this
//! phases = "spread"        # async: spread (i dt / N) | random (seeded)
//! jitter_ms = 0.0          # async: uniform +- jitter on every tick
//! max_age = 0.5            # s: a cached broadcast older than this is dropped
//! [model]                  # ... and every mission section
//! ```

use std::path::Path;

use meshwatch_analyze::{Mission, MissionError, Timing};
use serde::Deserialize;

/// A parsed scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// `[scenario]`.
    pub meta: ScenarioMeta,
    /// `[fleet]`: the timing convention of the robots' controls.
    pub fleet: FleetSpec,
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

/// `[fleet]`: how the vehicles tick and exchange broadcasts (the simulator's
/// conventions; `sim` describes each one).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetSpec {
    /// The tick convention. Default `sync`, the paper's.
    pub timing: Convention,
    /// `latency`: the control at step `k` uses the broadcasts of step
    /// `k - latency_steps`, 1 to 3. Default 1.
    pub latency_steps: u32,
    /// `async`: how the vehicles' tick phases are chosen. Default `spread`.
    pub phases: Phases,
    /// `async`: a fresh uniform offset in `[-jitter_ms, +jitter_ms]` on every
    /// tick but the first, ms; less than a quarter period. Default 0.
    pub jitter_ms: f64,
    /// A vehicle's control keeps using the latest broadcast it received from
    /// a teammate (a lost one is not replaced) while it is at most this old,
    /// s (counted from the stamp the convention asks for). Default 0.5.
    pub max_age: f64,
}

impl Default for FleetSpec {
    fn default() -> Self {
        FleetSpec {
            timing: Convention::Sync,
            latency_steps: 1,
            phases: Phases::Spread,
            jitter_ms: 0.0,
            max_age: 0.5,
        }
    }
}

/// `fleet.timing`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// The paper's: every vehicle ticks at `k dt`, and its control at step
    /// `k` uses its teammates' broadcasts of step `k`.
    Sync,
    /// Every vehicle ticks at `k dt + phi_i`, and its control uses each
    /// teammate's latest broadcast stamped before its tick.
    Async,
    /// Ticks at `k dt`, and the control at step `k` uses the broadcasts of
    /// step `k - latency_steps`.
    Latency,
}

impl Convention {
    /// The convention's name in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Convention::Sync => "sync",
            Convention::Async => "async",
            Convention::Latency => "latency",
        }
    }

    /// Parses [`Convention::as_str`].
    pub fn parse(text: &str) -> Option<Convention> {
        [Convention::Sync, Convention::Async, Convention::Latency]
            .into_iter()
            .find(|c| c.as_str() == text)
    }
}

/// `fleet.phases`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phases {
    /// `phi_i = i dt / N`.
    Spread,
    /// Drawn from the seed, uniform in `[0, dt)`, the earliest at 0.
    Random,
}

impl Phases {
    /// The phases' name in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Phases::Spread => "spread",
            Phases::Random => "random",
        }
    }

    /// Parses [`Phases::as_str`].
    pub fn parse(text: &str) -> Option<Phases> {
        [Phases::Spread, Phases::Random]
            .into_iter()
            .find(|c| c.as_str() == text)
    }
}

impl FleetSpec {
    /// The rule by which a teammate's broadcast enters a control under this
    /// convention: what the vehicles' on-board detectors use.
    pub fn rule(&self) -> Timing {
        match (self.timing, self.latency_steps) {
            (Convention::Sync, _) => Timing::SameStep,
            (Convention::Async, _) => Timing::LatestBefore,
            (Convention::Latency, 1) => Timing::OneStepLate,
            (Convention::Latency, 2) => Timing::TwoStepsLate,
            (Convention::Latency, _) => Timing::ThreeStepsLate,
        }
    }

    /// One line for the log's metadata and for traces.
    pub fn describe(&self) -> String {
        let mut s = self.timing.as_str().to_string();
        match self.timing {
            Convention::Sync => {}
            Convention::Latency => s.push_str(&format!(" latency_steps={}", self.latency_steps)),
            Convention::Async => s.push_str(&format!(
                " phases={} jitter_ms={}",
                self.phases.as_str(),
                self.jitter_ms
            )),
        }
        s.push_str(&format!(" max_age={}", self.max_age));
        s
    }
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
    /// The receivers whose copies of the broadcasts are falsified (a
    /// man-in-the-middle on these links only); every other receiver gets
    /// the honest broadcast. Empty (the default): every receiver.
    #[serde(default)]
    pub receivers: Vec<String>,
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
    fleet: FleetSpec,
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
pub const BUNDLED: [(&str, &str); 5] = [
    ("paper_sim_n10", include_str!("../../paper_sim_n10.toml")),
    (
        "turtlebot_exp_n5",
        include_str!("../../turtlebot_exp_n5.toml"),
    ),
    ("nominal_n10", include_str!("../../nominal_n10.toml")),
    (
        "settled_attack_n6",
        include_str!("../../settled_attack_n6.toml"),
    ),
    ("link_attack_n6", include_str!("../../link_attack_n6.toml")),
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
        for key in ["scenario", "fleet", "robot", "attack", "object"] {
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
            fleet: staging.fleet,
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
        // An attack on links to dropped robots only is dropped with them (it
        // must not become an attack on every link).
        self.attacks.retain_mut(|a| {
            let named = !a.receivers.is_empty();
            a.receivers.retain(|r| names.contains(r));
            !named || !a.receivers.is_empty()
        });
    }

    /// Checks what the file cannot express by its types (also after
    /// [`crate::SimOptions`] changed it).
    pub fn check(&self) -> Result<(), ScenarioError> {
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
            for r in &a.receivers {
                if !names.contains(r) {
                    return Err(invalid(format!(
                        "attack on {}: attack.receivers names {r}, not a robot of the scenario",
                        a.robot
                    )));
                }
                if *r == a.robot {
                    return Err(invalid(format!(
                        "attack on {}: attack.receivers names the attacked robot itself",
                        a.robot
                    )));
                }
            }
        }
        if !(0.0..1.0).contains(&self.meta.packet_loss) {
            return Err(invalid(format!(
                "scenario.packet_loss {} must lie in [0, 1)",
                self.meta.packet_loss
            )));
        }
        let f = &self.fleet;
        let dt = self.mission.model.dt;
        if f.timing == Convention::Latency && !(1..=3).contains(&f.latency_steps) {
            return Err(invalid(format!(
                "fleet.latency_steps {} must be 1, 2 or 3",
                f.latency_steps
            )));
        }
        if !f.jitter_ms.is_finite() || f.jitter_ms < 0.0 {
            return Err(invalid(format!(
                "fleet.jitter_ms {} must be zero or positive",
                f.jitter_ms
            )));
        }
        if f.jitter_ms > 0.0 && f.timing != Convention::Async {
            return Err(invalid(format!(
                "fleet.jitter_ms is for timing = \"async\" (with {} every stamp falls on the step)",
                f.timing.as_str()
            )));
        }
        if f.jitter_ms * 1e-3 >= dt / 4.0 {
            return Err(invalid(format!(
                "fleet.jitter_ms {} must be less than a quarter period ({} ms)",
                f.jitter_ms,
                dt * 250.0
            )));
        }
        if !f.max_age.is_finite() || f.max_age <= 0.0 {
            return Err(invalid(format!(
                "fleet.max_age {} must be positive",
                f.max_age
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
