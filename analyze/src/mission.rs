//! The mission file: everything the model and the detectors need, as TOML.
//!
//! Sections and key names are fixed (README, "The mission file"; users and
//! scripts write them); every key has a default, documented on its field. A
//! log embeds the mission it was recorded with; a mission file and `--set
//! section.key=value` override it, in that order ([`Mission::layered`]).
//!
//! ```
//! use meshwatch_analyze::Mission;
//! let mut m = Mission::from_toml_str("[detector]\ntau = 4\n").unwrap();
//! m.set("detector.ell=80").unwrap();
//! assert_eq!((m.detector.tau, m.detector.ell), (4, 80.0));
//! assert!(m.set("detector.tauu=3").unwrap_err().to_string().contains("detector.tauu"));
//! ```

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::model::timing::Timing;
use crate::topic_map::TopicMapping;

/// A mission file, deserialised. `#[serde(default)]` everywhere: a key the
/// file leaves out takes its default.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mission {
    /// `[model]`.
    pub model: ModelParams,
    /// `[hidden]`.
    pub hidden: HiddenParams,
    /// `[noise]`.
    pub noise: NoiseParams,
    /// `[detector]`.
    pub detector: DetectorParams,
    /// `[signature]`.
    pub signature: SignatureParams,
    /// `[map]`.
    pub map: MapParams,
    /// Per-robot settings, keyed by robot name (`[robots.robot4]`).
    pub robots: BTreeMap<String, RobotParams>,
    /// `[[topics]]`: a team's own message types read as the log schema
    /// ([`TopicMapping`]). A layer that gives any replaces the ones below.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub topics: Vec<TopicMapping>,
}

/// `[model]`: the vehicles and the primary control of eq:spring_force.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParams {
    /// Control and broadcast period, s. Default 0.1 (10 Hz).
    pub dt: f64,
    /// Neighbour spring stiffness `kappa_v`, 1/s^2. Default 0.6.
    pub kappa_v: f64,
    /// Neighbour spring rest length `l0_v`, m. Default 1.5.
    pub l0_v: f64,
    /// Obstacle spring stiffness `kappa_o`, 1/s^2. Default 2.0.
    pub kappa_o: f64,
    /// Obstacle spring rest length `l0_o`, m: the spring only repels, inside
    /// this distance (docs/model.md, *The primary control*). Default 1.0.
    pub l0_o: f64,
    /// Goal spring stiffness `kappa_g`, 1/s^2 (force `kappa_g * l_ig`). Default 0.025.
    pub kappa_g: f64,
    /// Damping `gamma_v`, 1/s. Default 1.0.
    pub gamma_v: f64,
    /// Communication range `delta_c`, m. Default 4.0.
    pub delta_c: f64,
    /// Sensing range `delta_r`, m (obstacles and objects). Default 1.5.
    pub delta_r: f64,
    /// Goal position, m. Default `[25, 0]`.
    pub goal: [f64; 2],
    /// Which teammate broadcasts a vehicle's control used at its step:
    /// `"same_step"` (the paper's synchronous model), `"latest_before"`
    /// (robots ticking at their own phases), `"one_step_late"` (a step of
    /// latency), or `"auto"` (default): found in each log from the residuals
    /// of its opening, and reported.
    pub timing: TimingSetting,
}

/// `model.timing`: a rule, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TimingSetting {
    /// Found in each log from the residuals of its opening.
    #[default]
    Auto,
    /// This rule.
    Rule(Timing),
}

impl TimingSetting {
    /// The rule, unless it is to be found.
    pub fn rule(self) -> Option<Timing> {
        match self {
            TimingSetting::Auto => None,
            TimingSetting::Rule(t) => Some(t),
        }
    }

    /// The name in mission files.
    pub fn as_str(self) -> &'static str {
        match self {
            TimingSetting::Auto => "auto",
            TimingSetting::Rule(t) => t.as_str(),
        }
    }
}

impl Serialize for TimingSetting {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for TimingSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        if text == "auto" {
            return Ok(TimingSetting::Auto);
        }
        Timing::parse(&text).map(TimingSetting::Rule).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "`{text}`: expected auto, same_step, latest_before, one_step_late, two_steps_late or three_steps_late"
            ))
        })
    }
}

impl Default for ModelParams {
    fn default() -> Self {
        ModelParams {
            dt: 0.1,
            kappa_v: 0.6,
            l0_v: 1.5,
            kappa_o: 2.0,
            l0_o: 1.0,
            kappa_g: 0.025,
            gamma_v: 1.0,
            delta_c: 4.0,
            delta_r: 1.5,
            goal: [25.0, 0.0],
            timing: TimingSetting::Auto,
        }
    }
}

/// `[hidden]`: the hidden model of eq:signature_spring_force and the task it
/// serves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HiddenParams {
    /// Object spring stiffness `kappa_h`, 1/s^2. Default 1.25.
    pub kappa_h: f64,
    /// Object spring rest length `l0_h`, m. Default 0.5.
    pub l0_h: f64,
    /// Damping `gamma_h`, 1/s. Default 3.0. With the default `kappa_h` the
    /// hidden model is overdamped (poles -0.5 and -2.5 1/s): after a short
    /// transient the speed is proportional to the remaining distance, which
    /// is what makes the speed-to-distance map `f` well defined.
    pub gamma_h: f64,
    /// How long a vehicle stays on the hidden task before it returns to the
    /// primary model, s. Default 20.
    pub task_duration: f64,
    /// A vehicle follows a recognised signature only when the estimated
    /// object is within this distance of it, m. Default 3.0.
    pub follow_range: f64,
}

impl Default for HiddenParams {
    fn default() -> Self {
        HiddenParams {
            kappa_h: 1.25,
            l0_h: 0.5,
            gamma_h: 3.0,
            task_duration: 20.0,
            follow_range: 3.0,
        }
    }
}

/// `[noise]`: the vehicles' noise, standard deviations (docs/model.md,
/// *Noise levels*). They set magnitudes only: the Kalman theory's residual
/// spread, the signature's `E[H]` calibration, the at-rest speed floor and
/// the motion check's margins. CUSIGN's false-isolation promise rests on the
/// residuals' signs, which no noise level changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseParams {
    /// Process noise, as `process_model` states it, or `"auto"` (default):
    /// measured from the log's opening.
    pub process_std: Computed,
    /// Position measurement noise per axis, m, or `"auto"` (default).
    pub measurement_std: Computed,
    /// What `process_std` is the standard deviation of:
    /// - `"acceleration"` (default): an acceleration disturbance per axis
    ///   held over the step, m/s^2, so `Q = process_std^2 B B'`;
    /// - `"state"`: noise on each of the four state components per step
    ///   (m and m/s), so `Q = process_std^2 I`, as many fleets' filters
    ///   state it.
    pub process_model: ProcessModel,
    /// When stated noise levels do not fit the log (their residual spread
    /// is off by more than [`crate::NOISE_TOLERANCE`]): `"measured"`
    /// (default) uses the levels measured from the log for the magnitudes
    /// and says so in the report; `"stated"` keeps the stated ones.
    pub when_misfit: String,
}

/// How a process noise level is meant ([`NoiseParams::process_model`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessModel {
    /// An acceleration disturbance per axis: `Q = q^2 B B'`.
    #[default]
    Acceleration,
    /// Noise on every state component: `Q = q^2 I`.
    State,
}

impl ProcessModel {
    /// The name in mission files and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            ProcessModel::Acceleration => "acceleration",
            ProcessModel::State => "state",
        }
    }
}

/// What the simulator and a setup without a measurement use for `"auto"`
/// noise: process, measurement standard deviations.
pub const DEFAULT_NOISE: [f64; 2] = [0.02, 0.02];

impl NoiseParams {
    /// The stated levels, `DEFAULT_NOISE` for `"auto"`.
    pub fn levels_or_default(&self) -> [f64; 2] {
        [
            self.process_std.value().unwrap_or(DEFAULT_NOISE[0]),
            self.measurement_std.value().unwrap_or(DEFAULT_NOISE[1]),
        ]
    }

    /// Both levels given as numbers.
    pub fn with_levels(&self, [process, measurement]: [f64; 2]) -> NoiseParams {
        NoiseParams {
            process_std: Computed::Value(process),
            measurement_std: Computed::Value(measurement),
            ..self.clone()
        }
    }
}

impl Default for NoiseParams {
    fn default() -> Self {
        NoiseParams {
            process_std: Computed::method("auto"),
            measurement_std: Computed::method("auto"),
            process_model: ProcessModel::Acceleration,
            when_misfit: "measured".to_string(),
        }
    }
}

/// A number, or a word asking meshwatch to compute it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Computed {
    /// A number given in the mission.
    Value(f64),
    /// How to compute it (`"renewal"`, `"calibrated"`, `"paper"`).
    Method(String),
}

impl Computed {
    fn method(name: &str) -> Self {
        Computed::Method(name.to_string())
    }

    /// The fixed value, if one was given.
    pub fn value(&self) -> Option<f64> {
        match self {
            Computed::Value(v) => Some(*v),
            Computed::Method(_) => None,
        }
    }
}

/// `[detector]`: CUSIGN (pro:CUSIGN), the MRE (eq:MRE_algorithm) and the
/// bounds of Corollary 2.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorParams {
    /// CUSIGN threshold `tau`. Default 3.
    pub tau: u32,
    /// MRE pseudo-window `ell`, samples. Default 100.
    pub ell: f64,
    /// Significance `alpha` of the paper's bounds, per sample (used when
    /// `bounds = "paper"`). Default 1e-4.
    pub alpha: f64,
    /// Which bounds `[Omega-, Omega+]` isolate a vehicle:
    /// - `"budget"` (default): quantiles of the exact stationary distribution
    ///   of the MRE (from the CUSIGN Markov chain), placed so that an honest
    ///   pair leaves them at most `false_isolations_per_hour` times per
    ///   pair-hour;
    /// - `"paper"`: Corollary cor:CUSIGN_bounds with `alpha` per sample and the
    ///   normal approximation. Read literally it isolates honest vehicles
    ///   every few minutes (the MRE's upper tail is heavier than the normal's).
    pub bounds: String,
    /// The false-isolation budget of `bounds = "budget"`: expected exits of an
    /// honest pair's alarm rates from their bounds per hour of monitoring,
    /// over all its elements and signs. Default 0.01.
    pub false_isolations_per_hour: f64,
    /// `theta` of Proposition pro:CUSIGN_distribution: `"renewal"` computes it
    /// from the renewal generating function (docs/model.md, *Corollary 2 and
    /// theta*); a number
    /// overrides. Default `"renewal"`.
    pub theta: Computed,
    /// Samples after a (re)start of a pair's detectors before its bounds are
    /// enforced, so that the MRE reflects data rather than its initial value.
    /// Default 0: the MRE starts at `E[A]` as the paper says.
    pub warmup: u32,
    /// The paper's semantics, and the default (true): a vehicle found
    /// compromised is never trusted again, and a suspect whose broadcasts
    /// stop stays suspect (its signature window decides when they resume). A
    /// forensic review should not see an accusation silently withdrawn.
    /// False: a compromised vehicle whose alarm rates stay inside their
    /// bounds for `recovery` samples is trusted again, and a suspect that
    /// falls silent for `restart_gap` is dropped. A hidden vehicle returns to
    /// trusted either way when it is consistent again (its task is over).
    pub no_way_back: bool,
    /// Samples of consistent behaviour (all alarm rates inside their bounds)
    /// after which a compromised or hidden vehicle is trusted again. Default 100.
    pub recovery: u32,
    /// A pair's detectors restart when its broadcasts are missing for longer
    /// than this, s. Default 1.0.
    pub restart_gap: f64,
}

impl Default for DetectorParams {
    fn default() -> Self {
        DetectorParams {
            tau: 3,
            ell: 100.0,
            alpha: 1e-4,
            bounds: "budget".to_string(),
            false_isolations_per_hour: 0.01,
            theta: Computed::method("renewal"),
            warmup: 0,
            no_way_back: true,
            recovery: 100,
            restart_gap: 1.0,
        }
    }
}

/// `[signature]`: the sign-switch detector of eq:Sign_Switch to
/// eq:Signature_detect.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SignatureParams {
    /// MRE pseudo-window for the switch rate `H_hat`, samples. Default 30.
    pub ell: f64,
    /// Significance of the bounds `Psi-`, `Psi+`. Default 0.01.
    pub alpha: f64,
    /// Expected switch rate `E[H]`: `"calibrated"` simulates the hidden model
    /// under the mission's noise (docs/model.md, *Sign switching and the
    /// hidden signature*: the paper's 1/2 assumes independent signs);
    /// `"paper"` takes 1/2; a number overrides.
    pub switch_rate: Computed,
    /// Variance of `H_hat`: `"calibrated"`, `"paper"` (1/(4(2 ell - 1))) or a number.
    pub switch_variance: Computed,
    /// Samples a suspect vehicle is watched before the decision: signature
    /// (`H_hat` inside its bounds at the end) or compromised. Default 30.
    pub window: u32,
    /// Seed of the calibration simulation. Default 7.
    pub calibration_seed: u64,
}

impl Default for SignatureParams {
    fn default() -> Self {
        SignatureParams {
            ell: 30.0,
            alpha: 0.01,
            switch_rate: Computed::method("calibrated"),
            switch_variance: Computed::method("calibrated"),
            window: 30,
            calibration_seed: 7,
        }
    }
}

/// `[map]`: what every vehicle knows of the environment.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// Obstacle positions, m.
    pub obstacles: Vec<[f64; 2]>,
    /// The world frame of the log's transform tree (`/tf`, `/tf_static`)
    /// that odometry is placed in (docs/model.md, *Frames*). Empty
    /// (default): the root of the tree that the most robots' odometry
    /// frames reach.
    pub world_frame: String,
}

/// `[robots.<name>]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotParams {
    /// The robot's odom frame in the world frame, `[x, y, yaw]` (metres,
    /// metres, radians counter-clockwise from the world's x axis), for
    /// odometry logged in a per-robot `odom` frame. It overrides what the
    /// log's TF tree says of that robot's frame.
    pub odom_origin: Option<[f64; 3]>,
}

/// What was wrong with a mission file or an override, naming the key.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionError {
    /// `section.key`, or empty when the problem is the file's syntax.
    pub key: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for MissionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "mission key `{}`: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for MissionError {}

fn err(key: impl Into<String>, message: impl Into<String>) -> MissionError {
    MissionError {
        key: key.into(),
        message: message.into(),
    }
}

impl Mission {
    /// Parses a mission file. Unknown sections and keys are errors.
    pub fn from_toml_str(text: &str) -> Result<Mission, MissionError> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err("", format!("not valid TOML: {e}")))?;
        let mut mission = Mission::default();
        mission.merge_table(&table)?;
        Ok(mission)
    }

    /// The mission a log embeds, overridden by a mission file, overridden by
    /// `--set` assignments, each layer only where it says something.
    pub fn layered(
        embedded: Option<&str>,
        file: Option<&str>,
        sets: &[String],
    ) -> Result<Mission, MissionError> {
        let mut mission = Mission::default();
        for text in [embedded, file].into_iter().flatten() {
            let table: toml::Table = text
                .parse()
                .map_err(|e: toml::de::Error| err("", format!("not valid TOML: {e}")))?;
            mission.merge_table(&table)?;
        }
        for s in sets {
            mission.set(s)?;
        }
        Ok(mission)
    }

    /// Writes the mission as TOML, every key present.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a Mission always serialises to TOML")
    }

    /// Applies one `section.key=value` assignment. The value is read as a
    /// TOML value (`3`, `1e-4`, `[1, 2]`, `true`), or else as a string.
    pub fn set(&mut self, assignment: &str) -> Result<(), MissionError> {
        let (key, value) = assignment.split_once('=').ok_or_else(|| {
            err(
                assignment.trim(),
                "an override is written section.key=value",
            )
        })?;
        let key = key.trim();
        let value = value.trim();
        let parsed: toml::Value = format!("v = {value}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.to_string()));
        let mut path: Vec<&str> = key.split('.').collect();
        if path.len() < 2 || path.iter().any(|p| p.is_empty()) {
            return Err(err(key, "an override names section.key, e.g. detector.tau"));
        }
        let leaf = path.pop().expect("path has at least two parts");
        let mut table = toml::Table::new();
        let mut inner = toml::Table::new();
        inner.insert(leaf.to_string(), parsed);
        // Build the nested table from the inside out: robots.robot4.odom_origin.
        let mut current = toml::Value::Table(inner);
        while path.len() > 1 {
            let name = path.pop().expect("checked len");
            let mut t = toml::Table::new();
            t.insert(name.to_string(), current);
            current = toml::Value::Table(t);
        }
        table.insert(path[0].to_string(), current);
        self.merge_table(&table)
    }

    /// Merges a parsed table over `self`, key by key, so that every error
    /// names the key it is about. Linear in the size of `overrides`: each
    /// key is checked by deserialising only what it changes (its section,
    /// or its `[robots.<r>]` table), the whole mission once at the end.
    fn merge_table(&mut self, overrides: &toml::Table) -> Result<(), MissionError> {
        let known = Mission::default_table();
        let mut base = toml::Table::try_from(&*self).expect("a Mission serialises to a table");
        let mut last_key = String::new();
        for (section, value) in overrides {
            if section == "topics" {
                validate_topics(value)?;
                base.insert(section.clone(), value.clone());
                last_key = section.clone();
                continue;
            }
            let Some(known_section) = known.get(section).and_then(|s| s.as_table()) else {
                let mut names: Vec<_> = known.keys().cloned().collect();
                names.push("[[topics]]".into());
                return Err(err(
                    section.clone(),
                    format!("unknown section (known: {})", names.join(", ")),
                ));
            };
            let Some(over_t) = value.as_table() else {
                return Err(err(section.clone(), "expected a [section] table"));
            };
            let free_keys = section == "robots";
            let base_t = base
                .entry(section.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .expect("every known section serialises as a table");
            for (key, v) in over_t {
                let full = format!("{section}.{key}");
                if !free_keys && !known_section.contains_key(key) {
                    let names: Vec<_> = known_section.keys().cloned().collect();
                    return Err(err(
                        full,
                        format!("unknown key (known in [{section}]: {})", names.join(", ")),
                    ));
                }
                let bad = |e: toml::de::Error| err(full.clone(), bad_value(&e));
                if free_keys {
                    let entry = base_t
                        .entry(key.clone())
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                    let (Some(e), Some(o)) = (entry.as_table_mut(), v.as_table()) else {
                        return Err(err(full, "expected a [robots.<name>] table"));
                    };
                    for (k, vv) in o {
                        e.insert(k.clone(), vv.clone());
                    }
                    RobotParams::deserialize(entry.clone()).map_err(bad)?;
                } else {
                    base_t.insert(key.clone(), v.clone());
                    let mut only = toml::Table::new();
                    only.insert(section.clone(), toml::Value::Table(base_t.clone()));
                    Mission::deserialize(toml::Value::Table(only)).map_err(bad)?;
                }
                last_key = full;
            }
        }
        let candidate: Mission = toml::Value::Table(base)
            .try_into()
            .map_err(|e: toml::de::Error| err(last_key.clone(), bad_value(&e)))?;
        candidate.validate().map_err(|mut e| {
            if e.key.is_empty() {
                e.key = last_key;
            }
            e
        })?;
        *self = candidate;
        Ok(())
    }

    fn default_table() -> toml::Table {
        toml::Table::try_from(Mission::default()).expect("a Mission serialises to a table")
    }

    /// Checks ranges that serde cannot: each error names its key.
    pub fn validate(&self) -> Result<(), MissionError> {
        let m = &self.model;
        // The hidden-model tables and the calibration simulate at dt: keep
        // their step counts bounded.
        bounded("model.dt", m.dt, 1e-3, 10.0)?;
        bounded(
            "hidden.task_duration",
            self.hidden.task_duration,
            0.0,
            3600.0,
        )?;
        for (k, v) in [
            ("model.kappa_v", m.kappa_v),
            ("model.l0_v", m.l0_v),
            ("model.kappa_o", m.kappa_o),
            ("model.l0_o", m.l0_o),
            ("model.kappa_g", m.kappa_g),
            ("model.gamma_v", m.gamma_v),
            ("hidden.kappa_h", self.hidden.kappa_h),
            ("hidden.l0_h", self.hidden.l0_h),
            ("hidden.gamma_h", self.hidden.gamma_h),
            ("hidden.task_duration", self.hidden.task_duration),
            ("hidden.follow_range", self.hidden.follow_range),
            ("detector.restart_gap", self.detector.restart_gap),
        ] {
            non_negative(k, v)?;
        }
        positive("model.delta_c", m.delta_c)?;
        positive("model.delta_r", m.delta_r)?;
        positive("hidden.gamma_h", self.hidden.gamma_h)?;
        computed(
            "noise.process_std",
            &self.noise.process_std,
            &["auto"],
            |v| v >= 0.0 && v.is_finite(),
        )?;
        computed(
            "noise.measurement_std",
            &self.noise.measurement_std,
            &["auto"],
            |v| v > 0.0 && v.is_finite(),
        )?;
        if !["measured", "stated"].contains(&self.noise.when_misfit.as_str()) {
            return Err(err(
                "noise.when_misfit",
                format!(
                    "`{}` is neither measured nor stated",
                    self.noise.when_misfit
                ),
            ));
        }
        if m.goal.iter().any(|g| !g.is_finite()) {
            return Err(err("model.goal", "must be two finite numbers"));
        }
        let d = &self.detector;
        if d.tau == 0 {
            return Err(err("detector.tau", "must be at least 1"));
        }
        if d.tau > 64 {
            return Err(err("detector.tau", "must be at most 64"));
        }
        // eq:MRE_algorithm asks ell >= 10: below it the MRE is a few
        // samples' average and its bounds (Corollary 2, or the budget
        // quantiles) say little. Its cost grows with ell: bound it where a
        // mission stays sensible.
        bounded("detector.ell", d.ell, 10.0, 100_000.0)?;
        probability("detector.alpha", d.alpha)?;
        if !["budget", "paper"].contains(&d.bounds.as_str()) {
            return Err(err(
                "detector.bounds",
                format!("`{}` is neither budget nor paper", d.bounds),
            ));
        }
        positive(
            "detector.false_isolations_per_hour",
            d.false_isolations_per_hour,
        )?;
        computed("detector.theta", &d.theta, &["renewal"], |v| v > 0.0)?;
        let s = &self.signature;
        bounded("signature.ell", s.ell, 10.0, 100_000.0)?;
        probability("signature.alpha", s.alpha)?;
        computed(
            "signature.switch_rate",
            &s.switch_rate,
            &["calibrated", "paper"],
            |v| v > 0.0 && v < 1.0,
        )?;
        computed(
            "signature.switch_variance",
            &s.switch_variance,
            &["calibrated", "paper"],
            |v| v > 0.0,
        )?;
        if s.window == 0 {
            return Err(err("signature.window", "must be at least 1"));
        }
        for (i, o) in self.map.obstacles.iter().enumerate() {
            if o.iter().any(|x| !x.is_finite()) {
                return Err(err(
                    "map.obstacles",
                    format!("obstacle {i} is not two finite numbers"),
                ));
            }
        }
        Ok(())
    }
}

/// Each `[[topics]]` entry deserialised and checked on its own, so that an
/// error names its index: `topics[1].fields.sendr`.
fn validate_topics(value: &toml::Value) -> Result<(), MissionError> {
    let Some(entries) = value.as_array() else {
        return Err(err(
            "topics",
            "expected [[topics]] tables (an array of mappings)",
        ));
    };
    for (i, entry) in entries.iter().enumerate() {
        let mapping = TopicMapping::deserialize(entry.clone())
            .map_err(|e| err(format!("topics[{i}]"), bad_value(&e)))?;
        mapping
            .validate()
            .map_err(|e| err(format!("topics[{i}].{}", e.key), e.message))?;
    }
    Ok(())
}

fn bad_value(e: &toml::de::Error) -> String {
    e.message().trim().to_string()
}

fn positive(key: &str, v: f64) -> Result<(), MissionError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be a positive number, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), MissionError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be a number >= 0, got {v}")))
    }
}

fn bounded(key: &str, v: f64, low: f64, high: f64) -> Result<(), MissionError> {
    if v.is_finite() && v >= low && v <= high {
        Ok(())
    } else {
        Err(err(key, format!("must lie in [{low}, {high}], got {v}")))
    }
}

fn probability(key: &str, v: f64) -> Result<(), MissionError> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(err(
            key,
            format!("must lie strictly between 0 and 1, got {v}"),
        ))
    }
}

fn computed(
    key: &str,
    c: &Computed,
    words: &[&str],
    ok: impl Fn(f64) -> bool,
) -> Result<(), MissionError> {
    match c {
        Computed::Value(v) if ok(*v) => Ok(()),
        Computed::Value(v) => Err(err(key, format!("{v} is out of range"))),
        Computed::Method(w) if words.contains(&w.as_str()) => Ok(()),
        Computed::Method(w) => Err(err(
            key,
            format!("`{w}` is neither a number nor one of {}", words.join(", ")),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn many_robot_tables_merge_in_one_pass_and_errors_name_their_robot() {
        // merge_table once re-validated the whole mission per key: 20 000
        // robots took hours. Linear now.
        let mut text = String::new();
        for i in 0..20_000 {
            text.push_str(&format!("[robots.r{i}]\nodom_origin = [{i}.0, 0.0, 0.0]\n"));
        }
        let started = std::time::Instant::now();
        let m = Mission::from_toml_str(&text).unwrap();
        assert_eq!(m.robots.len(), 20_000);
        assert_eq!(m.robots["r19999"].odom_origin, Some([19999.0, 0.0, 0.0]));
        assert!(started.elapsed().as_secs() < 20, "{:?}", started.elapsed());
        text.push_str("[robots.bad]\nodom_origin = [1.0]\n");
        let e = Mission::from_toml_str(&text).unwrap_err();
        assert_eq!(e.key, "robots.bad", "{e}");
    }

    #[test]
    fn an_empty_file_gives_the_defaults() {
        assert_eq!(Mission::from_toml_str("").unwrap(), Mission::default());
    }

    #[test]
    fn the_defaults_survive_a_round_trip_through_toml() {
        let m = Mission::default();
        assert_eq!(Mission::from_toml_str(&m.to_toml_string()).unwrap(), m);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let e = Mission::from_toml_str("[detector]\ntauu = 3\n").unwrap_err();
        assert_eq!(e.key, "detector.tauu");
        assert!(e.to_string().contains("unknown key"), "{e}");
    }

    #[test]
    fn an_unknown_section_is_an_error_naming_it() {
        let e = Mission::from_toml_str("[detectors]\ntau = 3\n").unwrap_err();
        assert_eq!(e.key, "detectors");
    }

    #[test]
    fn a_bad_value_is_an_error_naming_the_key() {
        let e = Mission::from_toml_str("[detector]\ntau = \"three\"\n").unwrap_err();
        assert_eq!(e.key, "detector.tau");
        let e = Mission::from_toml_str("[detector]\nalpha = 1.5\n").unwrap_err();
        assert_eq!(e.key, "detector.alpha");
        let e = Mission::default().set("detector.theta=banana").unwrap_err();
        assert_eq!(e.key, "detector.theta");
    }

    #[test]
    fn set_overrides_any_key_including_arrays_and_robot_tables() {
        let mut m = Mission::default();
        m.set("model.goal=[3, 4]").unwrap();
        m.set("detector.theta=0.7").unwrap();
        m.set("robots.tb3_1.odom_origin=[1.0, 2.0, 0.5]").unwrap();
        assert_eq!(m.model.goal, [3.0, 4.0]);
        assert_eq!(m.detector.theta, Computed::Value(0.7));
        assert_eq!(m.robots["tb3_1"].odom_origin, Some([1.0, 2.0, 0.5]));
    }

    #[test]
    fn layers_apply_in_order_embedded_then_file_then_set() {
        let m = Mission::layered(
            Some("[detector]\ntau = 4\nell = 50\n"),
            Some("[detector]\nell = 60\n"),
            &["detector.alpha=0.001".to_string()],
        )
        .unwrap();
        assert_eq!(m.detector.tau, 4);
        assert_eq!(m.detector.ell, 60.0);
        assert_eq!(m.detector.alpha, 0.001);
    }

    #[test]
    fn values_that_would_hang_or_panic_the_detectors_are_refused() {
        for (set, key) in [
            ("detector.ell=1", "detector.ell"),
            ("detector.ell=1e12", "detector.ell"),
            ("model.dt=1e-9", "model.dt"),
            ("hidden.task_duration=1e12", "hidden.task_duration"),
        ] {
            let e = Mission::default().set(set).unwrap_err();
            assert_eq!(e.key, key, "{set}");
        }
    }

    #[test]
    fn an_override_without_a_section_is_an_error() {
        let e = Mission::default().set("tau=3").unwrap_err();
        assert_eq!(e.key, "tau");
    }
}
