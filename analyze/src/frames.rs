//! Frames: the transform tree a log's `/tf` and `/tf_static` carry (REP
//! 105), and where it places each robot's odometry (docs/model.md, *Frames*).
//!
//! A multi-robot fleet logs each robot's odometry in its own `odom` frame
//! (its origin where it started, a heading of its own), tied to a common
//! frame by transforms: `world -> robot1/odom` on `/tf_static`, or AMCL's
//! `map -> robot1/odom` on `/tf`, moving as the localisation corrects it. The
//! paper's model is in one world frame, so every odometry message is placed
//! there at its stamp, up the tree from its `header.frame_id`: static
//! transforms hold at every time; dynamic ones are interpolated between the
//! two that bracket the stamp (after the latest, extrapolated from the last
//! two for at most two of their intervals, then held).
//!
//! The motion is planar: a transform is its translation in x, y and its
//! rotation about z. Frames are named as the log names them, without a
//! leading `/`. A namespace's own tree (`/<ns>/tf`) is looked up first for
//! that namespace's robot, then the global one.
//!
//! The world frame is the mission's `map.world_frame`, or else the root of
//! the tree that the most robots' odometry frames reach. When no robot's
//! odometry frame is in the tree, the tree says nothing of odometry, and the
//! frames are taken as the world's, as logged.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use crate::schema::{TfMessage, Time};

/// A planar rigid transform: where a child frame is in its parent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Planar {
    /// The child's origin in the parent, m.
    pub x: f64,
    /// The child's origin in the parent, m.
    pub y: f64,
    /// The child's heading in the parent, radians counter-clockwise.
    pub yaw: f64,
}

impl Planar {
    /// `self` then `inner`: where a frame placed by `inner` in this
    /// transform's child frame is in its parent.
    pub fn then(self, inner: Planar) -> Planar {
        let (s, c) = self.yaw.sin_cos();
        Planar {
            x: self.x + c * inner.x - s * inner.y,
            y: self.y + s * inner.x + c * inner.y,
            yaw: self.yaw + inner.yaw,
        }
    }

    /// A point of the child frame in the parent frame.
    pub fn apply(self, [x, y]: [f64; 2]) -> [f64; 2] {
        let p = self.then(Planar { x, y, yaw: 0.0 });
        [p.x, p.y]
    }

    fn between(a: Planar, b: Planar, f: f64) -> Planar {
        let dyaw = wrap(b.yaw - a.yaw);
        Planar {
            x: a.x + f * (b.x - a.x),
            y: a.y + f * (b.y - a.y),
            yaw: a.yaw + f * dyaw,
        }
    }
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn yaw_of([x, y, z, w]: [f64; 4]) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

fn frame_name(f: &str) -> &str {
    f.strip_prefix('/').unwrap_or(f)
}

/// Odometry frames of one robot that vote for the world frame.
const VOTING_FRAMES: usize = 8;

/// How long a dynamic transform's samples are kept behind its newest, ns.
const HORIZON_NS: i64 = 30_000_000_000;

/// One edge of the tree: a child frame's parent and the transform to it.
#[derive(Clone, Debug)]
struct Edge {
    parent: String,
    /// Static: one transform, at every time.
    fixed: Option<Planar>,
    /// Dynamic: transforms by header stamp (ns), in stamp order.
    samples: Vec<(i64, Planar)>,
}

impl Edge {
    fn at(&self, t: i64) -> Option<Planar> {
        if let Some(p) = self.fixed {
            return Some(p);
        }
        let s = &self.samples;
        let i = s.partition_point(|(u, _)| *u <= t);
        match (i.checked_sub(1).map(|k| s[k]), s.get(i)) {
            (Some((a, pa)), Some(&(b, pb))) => {
                Some(Planar::between(pa, pb, (t - a) as f64 / (b - a) as f64))
            }
            (Some((a, pa)), None) => {
                // After the latest: extrapolated from the last two, for at
                // most two of their intervals, then held.
                let Some(&(z, pz)) = i.checked_sub(2).map(|k| &s[k]) else {
                    return Some(pa);
                };
                let step = (a - z).max(1);
                let ahead = (t - a).min(2 * step);
                Some(Planar::between(pz, pa, 1.0 + ahead as f64 / step as f64))
            }
            // Before the earliest: the earliest.
            (None, Some(&(_, pb))) => Some(pb),
            (None, None) => None,
        }
    }
}

/// Why a frame could not be placed in the world frame.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Unplaced {
    /// The frame.
    pub frame: String,
    /// The transform the log lacks, `parent -> child`.
    pub missing: String,
}

/// The transform tree of a log, as it has been read so far.
#[derive(Clone, Debug, Default)]
pub struct FrameTree {
    /// Edges by namespace (empty for `/tf`), then child frame.
    edges: HashMap<String, HashMap<String, Edge>>,
    /// The mission's world frame, when it names one.
    world_setting: Option<String>,
    /// The world frame found (`Some(None)`: none yet), cached until the tree
    /// changes shape or a new odometry frame is seen.
    world: Option<Option<String>>,
    /// The log has transform topics: until the first transform, a frame is
    /// not placed rather than taken as logged.
    expect_transforms: bool,
    /// Robot odometry frames seen, by robot: in the tree or not.
    odometry_frames: HashMap<String, Vec<String>>,
}

impl FrameTree {
    /// An empty tree; `world` is the mission's world frame (empty: the
    /// common root); `expect_transforms` when the log has transform topics,
    /// whose first message may come after the first odometry.
    pub fn new(world: &str, expect_transforms: bool) -> Self {
        FrameTree {
            world_setting: (!world.is_empty()).then(|| frame_name(world).to_string()),
            expect_transforms,
            ..FrameTree::default()
        }
    }

    /// Whether the tree has any transform.
    pub fn is_empty(&self) -> bool {
        self.edges.values().all(HashMap::is_empty)
    }

    /// Adds the transforms of one message of `/tf` (dynamic) or
    /// `/tf_static`, of `namespace` (empty for the global topics).
    /// Non-finite transforms are left out; the count of those is returned.
    pub fn add(&mut self, namespace: &str, is_static: bool, msg: &TfMessage) -> usize {
        let mut bad = 0;
        for t in &msg.transforms {
            let [x, y, _] = t.translation;
            let yaw = yaw_of(t.rotation);
            let child = frame_name(&t.child_frame_id);
            let parent = frame_name(&t.header.frame_id);
            if !(x.is_finite() && y.is_finite() && yaw.is_finite())
                || child.is_empty()
                || parent.is_empty()
                || child == parent
            {
                bad += 1;
                continue;
            }
            let p = Planar { x, y, yaw };
            if !self.edges.contains_key(namespace) {
                self.edges.insert(namespace.to_string(), HashMap::new());
            }
            let tree = self.edges.get_mut(namespace).expect("inserted above");
            if !tree.contains_key(child) {
                tree.insert(
                    child.to_string(),
                    Edge {
                        parent: parent.to_string(),
                        fixed: None,
                        samples: Vec::new(),
                    },
                );
                self.world = None;
            }
            let edge = tree.get_mut(child).expect("inserted above");
            if edge.parent != parent {
                // Reparented: the newest word on the tree holds.
                edge.parent = parent.to_string();
                edge.samples.clear();
                edge.fixed = None;
                self.world = None;
            }
            if is_static {
                edge.fixed = Some(p);
                edge.samples.clear();
            } else if edge.fixed.is_none() {
                let stamp = t.header.stamp.as_nanos();
                let at = edge.samples.partition_point(|(u, _)| *u <= stamp);
                if at > 0 && edge.samples[at - 1].0 == stamp {
                    edge.samples[at - 1].1 = p;
                } else {
                    edge.samples.insert(at, (stamp, p));
                }
                let newest = edge.samples.last().map_or(stamp, |s| s.0);
                let old = edge
                    .samples
                    .partition_point(|(u, _)| *u < newest - HORIZON_NS);
                // Keep one sample before the horizon to interpolate from.
                if old > 1 {
                    edge.samples.drain(..old - 1);
                }
            }
        }
        bad
    }

    /// The edge of `frame` as seen from `namespace`: its own tree first,
    /// then the global one; with the namespace it was found in.
    fn edge(&self, namespace: &str, frame: &str) -> Option<(&str, &Edge)> {
        fn in_tree<'a>(
            (ns, tree): (&'a String, &'a HashMap<String, Edge>),
            frame: &str,
        ) -> Option<(&'a str, &'a Edge)> {
            tree.get(frame).map(|e| (ns.as_str(), e))
        }
        let own = (!namespace.is_empty())
            .then(|| self.edges.get_key_value(namespace))
            .flatten();
        own.and_then(|t| in_tree(t, frame))
            .or_else(|| self.edges.get_key_value("").and_then(|t| in_tree(t, frame)))
    }

    /// Whether `frame` is in the tree, as a child or a parent.
    fn knows(&self, namespace: &str, frame: &str) -> bool {
        self.edge(namespace, frame).is_some()
            || self.edges.iter().any(|(ns, tree)| {
                (ns.is_empty() || ns == namespace) && tree.values().any(|e| e.parent == frame)
            })
    }

    /// The frames from `frame` up to its root, inclusive.
    pub fn chain(&self, namespace: &str, frame: &str) -> Vec<String> {
        let mut chain = vec![frame_name(frame).to_string()];
        let mut ns = namespace;
        while let Some((found_in, e)) = self.edge(ns, chain.last().expect("non-empty")) {
            if chain.len() > 64 || chain.contains(&e.parent) {
                break; // a cycle: stop where it closes
            }
            if !found_in.is_empty() {
                ns = found_in;
            }
            chain.push(e.parent.clone());
        }
        chain
    }

    /// The world frame: the mission's, or the root the most odometry frames
    /// seen reach.
    fn world(&mut self) -> Option<&str> {
        if self.world_setting.is_none() && self.world.is_none() {
            let mut votes: BTreeMap<String, usize> = BTreeMap::new();
            for (robot, frames) in &self.odometry_frames {
                for frame in frames.iter().filter(|f| self.knows(robot, f)) {
                    let root = self.chain(robot, frame).pop().unwrap_or_default();
                    *votes.entry(root).or_default() += 1;
                }
            }
            let found = votes
                .into_iter()
                .max_by(|a, b| a.1.cmp(&b.1).then_with(|| b.0.cmp(&a.0)))
                .map(|(w, _)| w);
            self.world = Some(found);
        }
        match &self.world_setting {
            Some(w) => Some(w),
            None => self.world.as_ref().and_then(|w| w.as_deref()),
        }
    }

    /// Places robot `robot`'s odometry frame `frame` in the world frame at
    /// `stamp` (on the clock the transforms are stamped on). `Ok(None)` when
    /// the tree says nothing of odometry frames: the frame is taken as the
    /// world's.
    pub fn place_odometry(
        &mut self,
        robot: &str,
        frame: &str,
        stamp: Time,
    ) -> Result<Option<Planar>, Unplaced> {
        let frame = frame_name(frame);
        let frames = self.odometry_frames.get(robot);
        let seen = frames.is_some_and(|f| f.iter().any(|f| f == frame));
        // A robot logs its odometry in a frame or two; a log that names a
        // new one per message votes with its first few only (the vote is
        // taken again for each new frame).
        let room = frames.is_none_or(|f| f.len() < VOTING_FRAMES);
        if !seen && room {
            self.odometry_frames
                .entry(robot.to_string())
                .or_default()
                .push(frame.to_string());
            self.world = None;
        }
        self.place(robot, frame, stamp)
    }

    /// Places `frame` (of `namespace`'s robot, or global) in the world frame
    /// at `stamp`, as [`FrameTree::place_odometry`] does, without counting it
    /// as an odometry frame (a true pose's).
    pub fn place(
        &mut self,
        namespace: &str,
        frame: &str,
        stamp: Time,
    ) -> Result<Option<Planar>, Unplaced> {
        let frame = frame_name(frame);
        if self.edges.is_empty() {
            return if self.expect_transforms {
                Err(Unplaced {
                    frame: frame.to_string(),
                    missing: "transform before it (the first comes later)".to_string(),
                })
            } else {
                Ok(None)
            };
        }
        if self.world().is_none() {
            return Ok(None);
        }
        let tree = &*self;
        let world = tree.world_frame_cached();
        if frame == world || frame.is_empty() {
            return Ok(Some(Planar::default()));
        }
        let unplaced = |missing: String| Unplaced {
            frame: frame.to_string(),
            missing,
        };
        let t = stamp.as_nanos();
        let mut transform = Planar::default();
        let mut current = frame;
        let mut ns = namespace;
        for _ in 0..64 {
            if current == world {
                return Ok(Some(transform));
            }
            let Some((found_in, edge)) = tree.edge(ns, current) else {
                return Err(unplaced(format!("{world} -> {current}")));
            };
            let Some(step) = edge.at(t) else {
                return Err(unplaced(format!("{} -> {current}", edge.parent)));
            };
            transform = step.then(transform);
            if !found_in.is_empty() {
                ns = found_in;
            }
            current = &edge.parent;
        }
        Err(unplaced(format!(
            "{world} -> {frame} (the tree has a cycle)"
        )))
    }

    /// The world frame once [`FrameTree::world`] has found it.
    fn world_frame_cached(&self) -> &str {
        match &self.world_setting {
            Some(w) => w,
            None => self.world.as_ref().and_then(|w| w.as_deref()).unwrap_or(""),
        }
    }

    /// The world frame in force, when there is one.
    pub fn world_frame(&mut self) -> Option<String> {
        self.world().map(str::to_string)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{Header, TransformStamped};

    fn tf(parent: &str, child: &str, ns: i64, [x, y, yaw]: [f64; 3]) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp: Time::from_nanos(ns),
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            translation: [x, y, 0.0],
            rotation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
        }
    }

    fn msg(t: Vec<TransformStamped>) -> TfMessage {
        TfMessage { transforms: t }
    }

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9
    }

    #[test]
    fn static_odom_frames_place_each_robot_in_the_common_root() {
        let mut tree = FrameTree::new("", true);
        tree.add(
            "",
            true,
            &msg(vec![
                tf(
                    "world",
                    "r1/odom",
                    0,
                    [1.0, 2.0, std::f64::consts::FRAC_PI_2],
                ),
                tf("world", "r2/odom", 0, [-3.0, 0.0, 0.0]),
            ]),
        );
        let p = tree
            .place_odometry("r1", "r1/odom", Time::default())
            .unwrap()
            .unwrap();
        // (1, 0) in r1/odom, a quarter turn: (1, 3) in the world.
        assert!(close(p.apply([1.0, 0.0]), [1.0, 3.0]), "{p:?}");
        assert_eq!(tree.chain("r1", "r1/odom"), ["r1/odom", "world"]);
        assert_eq!(tree.world_frame().as_deref(), Some("world"));
        // r3's link is missing: named.
        let e = tree
            .place_odometry("r3", "/r3/odom", Time::default())
            .unwrap_err();
        assert_eq!(e.missing, "world -> r3/odom");
    }

    #[test]
    fn odometry_before_the_logs_first_transform_is_not_placed_as_logged() {
        // The log has transform topics, the first comes late (a latched
        // /tf_static recorded after the first odometry).
        let mut tree = FrameTree::new("", true);
        let early = tree.place_odometry("r1", "r1/odom", Time::default());
        assert!(early.unwrap_err().missing.contains("before it"));
        tree.add(
            "",
            true,
            &msg(vec![tf("world", "r1/odom", 0, [1.0, 0.0, 0.0])]),
        );
        let p = tree
            .place_odometry("r1", "r1/odom", Time::default())
            .unwrap()
            .unwrap();
        assert_eq!(p.x, 1.0);
        // A log without transform topics keeps its frames as logged.
        let mut none = FrameTree::new("", false);
        assert_eq!(
            none.place_odometry("r1", "r1/odom", Time::default()),
            Ok(None)
        );
    }

    #[test]
    fn a_tree_that_says_nothing_of_odometry_leaves_frames_as_logged() {
        let mut tree = FrameTree::new("", true);
        tree.add(
            "",
            true,
            &msg(vec![tf("base_link", "laser", 0, [0.1, 0.0, 0.0])]),
        );
        assert_eq!(tree.place_odometry("r1", "odom", Time::default()), Ok(None));
    }

    #[test]
    fn dynamic_transforms_are_interpolated_and_chains_compose() {
        let mut tree = FrameTree::new("map", true);
        for k in 0..3 {
            let t = k as f64;
            tree.add(
                "",
                false,
                &msg(vec![tf("map", "odom", k * 1_000_000_000, [t, 0.0, 0.0])]),
            );
        }
        tree.add(
            "tb1",
            true,
            &msg(vec![tf("odom", "base", 0, [0.0, 1.0, 0.0])]),
        );
        let at = |tree: &mut FrameTree, ns: i64| {
            tree.place("tb1", "base", Time::from_nanos(ns))
                .unwrap()
                .unwrap()
        };
        let p = at(&mut tree, 1_500_000_000);
        assert!(close([p.x, p.y], [1.5, 1.0]), "{p:?}");
        // After the latest: extrapolated two intervals, then held.
        let p = at(&mut tree, 2_500_000_000);
        assert!(close([p.x, p.y], [2.5, 1.0]), "{p:?}");
        let p = at(&mut tree, 9_000_000_000);
        assert!(close([p.x, p.y], [4.0, 1.0]), "{p:?}");
    }

    #[test]
    fn a_namespace_tree_is_the_robots_own() {
        let mut tree = FrameTree::new("", true);
        tree.add(
            "r1",
            true,
            &msg(vec![tf("world", "odom", 0, [1.0, 0.0, 0.0])]),
        );
        tree.add(
            "r2",
            true,
            &msg(vec![tf("world", "odom", 0, [5.0, 0.0, 0.0])]),
        );
        let x = |tree: &mut FrameTree, r: &str| {
            tree.place_odometry(r, "odom", Time::default())
                .unwrap()
                .unwrap()
                .x
        };
        assert_eq!((x(&mut tree, "r1"), x(&mut tree, "r2")), (1.0, 5.0));
    }
}
