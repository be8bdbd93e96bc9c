//! Attacks witnessed by the true poses (docs/model.md, *Ground truth from
//! motion capture*): a log whose true poses come from motion capture
//! (`/vrpn_client_node/<r>/pose`) but that embeds no ground truth of the
//! attacks can still be scored, because a falsified broadcast
//! (eq:spoofed_information) puts the sender where motion capture does not
//! see it.
//!
//! Each broadcast position (the first copy of each sender's stamp) is
//! compared with the sender's true position at the broadcast's stamp,
//! interpolated between true poses. The opening's comparisons fix what an
//! honest broadcast's deviation looks like: the fleet's median deviation
//! (an offset between the motion-capture frame and the world frame, taken
//! out) and its robust spread. A sender is attacked from the first of
//! [`HOLD`] consecutive broadcasts that deviate by more than [`SPREADS`]
//! spreads (and at least [`FLOOR_M`]) until [`HOLD`] consecutive broadcasts
//! are back within it. Attacks that leave the position alone (falsified
//! obstacles or neighbour sets) are invisible to motion capture.

use std::collections::VecDeque;

use serde::Serialize;

use crate::fit::robust_sd;
use crate::observer::RobotId;
use crate::truth::{AttackWindow, GroundTruth};

/// Consecutive broadcasts that open (deviating) or close (back within) an
/// attack window: 1 s at 10 Hz.
const HOLD: usize = 10;
/// A deviation past this many robust spreads of the opening's is an attack.
const SPREADS: f64 = 8.0;
/// And past this, m (motion capture and a good filter agree to millimetres).
const FLOOR_M: f64 = 0.05;
/// An attack window starts where its deviation last rose past this many
/// spreads: a drift crosses the threshold late, the onset is earlier.
const ONSET_SPREADS: f64 = 3.0;
/// Deviations kept per sender to find that onset.
const RECENT: usize = 300;
/// Comparisons the opening needs before the honest spread is fixed.
const OPENING: usize = 200;
/// True poses kept behind the newest, s: broadcasts may lag them.
const KEEP_S: f64 = 2.0;
/// An opening spread above this, m, says the two frames do not agree.
const FRAMES_DISAGREE_M: f64 = 0.5;

/// The comparisons, as they are made.
#[derive(Clone, Debug, Default)]
pub struct Witness {
    /// Per robot: recent true positions, by stamp.
    truth: Vec<VecDeque<(f64, [f64; 2])>>,
    /// Per sender: broadcasts newer than its latest true pose.
    waiting: Vec<VecDeque<(f64, [f64; 2])>>,
    /// Per sender: the stamp of the last broadcast taken.
    last: Vec<f64>,
    /// The opening's deviations, until the spread is fixed.
    opening: Vec<(RobotId, f64, [f64; 2])>,
    calibration: Option<Calibration>,
    runs: Vec<Run>,
    /// Per sender: its latest deviations, (stamp, m).
    recent: Vec<VecDeque<(f64, f64)>>,
    windows: Vec<(RobotId, f64, f64)>,
    max_deviation: Vec<f64>,
    compared: u64,
    /// Broadcasts older than every true pose kept: not compared.
    uncovered: u64,
    /// Most senders' broadcasts sit away from their true poses from the
    /// opening on: the frames differ, and nothing is witnessed.
    frames_disagree: bool,
}

#[derive(Clone, Copy, Debug)]
struct Calibration {
    offset: [f64; 2],
    spread: f64,
    threshold: f64,
}

/// One sender's streaks.
#[derive(Clone, Copy, Debug, Default)]
struct Run {
    /// In an attack window since this stamp.
    open: Option<f64>,
    /// Consecutive broadcasts on the other side of the threshold, and the
    /// stamp of the first of them (opening) or of the last deviating one
    /// (closing).
    streak: usize,
    mark: f64,
}

/// What the true poses witnessed (the report's `witnessed`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Witnessed {
    /// Broadcasts compared with a true pose.
    pub compared: u64,
    /// Broadcasts older than the true poses kept, not compared.
    pub uncovered: u64,
    /// The median broadcast-minus-truth offset of the opening, m: what
    /// separates the motion-capture frame from the world frame.
    pub offset_m: Option<[f64; 2]>,
    /// The robust spread of the opening's deviations, m.
    pub spread_m: Option<f64>,
    /// A deviation past this is an attack, m.
    pub threshold_m: Option<f64>,
    /// Per robot: the largest deviation of its broadcasts, m.
    pub max_deviation_m: std::collections::BTreeMap<String, f64>,
    /// The attacks found.
    pub attacks: Vec<AttackWindow>,
    /// Why no attack could be witnessed, when none could.
    pub note: Option<String>,
}

impl Witness {
    fn grow(&mut self, id: RobotId) {
        let n = id as usize + 1;
        if self.truth.len() < n {
            self.truth.resize_with(n, VecDeque::new);
            self.waiting.resize_with(n, VecDeque::new);
            self.last.resize(n, f64::NEG_INFINITY);
            self.runs.resize(n, Run::default());
            self.recent.resize_with(n, VecDeque::new);
            self.max_deviation.resize(n, 0.0);
        }
    }

    /// Whether a true pose was seen.
    pub fn has_truth(&self) -> bool {
        self.truth.iter().any(|t| !t.is_empty())
    }

    /// Robot `id`'s true position at stamp `t`, s.
    pub fn truth(&mut self, id: RobotId, t: f64, p: [f64; 2]) {
        self.grow(id);
        let poses = &mut self.truth[id as usize];
        if poses.back().is_some_and(|&(last, _)| t <= last) {
            return;
        }
        poses.push_back((t, p));
        while poses.front().is_some_and(|&(first, _)| first < t - KEEP_S) && poses.len() > 2 {
            poses.pop_front();
        }
        while let Some(&(tb, pb)) = self.waiting[id as usize].front() {
            if tb > t {
                break;
            }
            self.waiting[id as usize].pop_front();
            self.compare(id, tb, pb);
        }
    }

    /// A broadcast of `sender` at stamp `t` put it at `p`.
    pub fn broadcast(&mut self, sender: RobotId, t: f64, p: [f64; 2]) {
        self.grow(sender);
        let s = sender as usize;
        if t <= self.last[s] {
            return; // another receiver's copy
        }
        self.last[s] = t;
        if self.truth[s].back().is_some_and(|&(last, _)| last >= t) {
            self.compare(sender, t, p);
        } else if !self.truth[s].is_empty() || self.compared > 0 {
            let w = &mut self.waiting[s];
            w.push_back((t, p));
            while w.front().is_some_and(|&(first, _)| first < t - KEEP_S) {
                w.pop_front();
                self.uncovered += 1;
            }
        }
    }

    fn compare(&mut self, sender: RobotId, t: f64, p: [f64; 2]) {
        let Some(truth) = interpolate(&self.truth[sender as usize], t) else {
            self.uncovered += 1;
            return;
        };
        self.compared += 1;
        let d = [p[0] - truth[0], p[1] - truth[1]];
        match self.calibration {
            Some(c) => self.judge(sender, t, d, c),
            None => {
                self.opening.push((sender, t, d));
                if self.opening.len() >= OPENING {
                    self.calibrate();
                }
            }
        }
    }

    fn calibrate(&mut self) {
        let offset = median_offset(self.opening.iter().map(|o| o.2));
        let spread = (0..2)
            .map(|i| {
                let abs: Vec<f64> = self
                    .opening
                    .iter()
                    .map(|o| (o.2[i] - offset[i]).abs())
                    .collect();
                robust_sd(&abs)
            })
            .fold(0.0, f64::max);
        let threshold = (SPREADS * spread).max(FLOOR_M);
        // Each sender's own median offset: when most of them sit away from
        // the fleet's, the broadcasts are in frames the true poses are not.
        let mut senders: Vec<RobotId> = self.opening.iter().map(|o| o.0).collect();
        senders.sort_unstable();
        senders.dedup();
        let away = senders
            .iter()
            .filter(|&&s| {
                let own = median_offset(self.opening.iter().filter(|o| o.0 == s).map(|o| o.2));
                ((own[0] - offset[0]).powi(2) + (own[1] - offset[1]).powi(2)).sqrt() > threshold
            })
            .count();
        self.frames_disagree = 2 * away > senders.len() || spread > FRAMES_DISAGREE_M;
        let c = Calibration {
            offset,
            spread,
            threshold,
        };
        self.calibration = Some(c);
        for (sender, t, d) in std::mem::take(&mut self.opening) {
            self.judge(sender, t, d, c);
        }
    }

    fn judge(&mut self, sender: RobotId, t: f64, d: [f64; 2], c: Calibration) {
        let s = sender as usize;
        let dev = ((d[0] - c.offset[0]).powi(2) + (d[1] - c.offset[1]).powi(2)).sqrt();
        self.max_deviation[s] = self.max_deviation[s].max(dev);
        let recent = &mut self.recent[s];
        if recent.len() == RECENT {
            recent.pop_front();
        }
        recent.push_back((t, dev));
        let run = &mut self.runs[s];
        let deviating = dev > c.threshold;
        match run.open {
            None if deviating => {
                if run.streak == 0 {
                    run.mark = t;
                }
                run.streak += 1;
                if run.streak >= HOLD {
                    // Back to where the deviation rose out of the honest spread.
                    let onset = (ONSET_SPREADS * c.spread).min(c.threshold);
                    let start = recent
                        .iter()
                        .rev()
                        .take_while(|&&(_, d)| d > onset)
                        .last()
                        .map_or(run.mark, |&(s, _)| s.min(run.mark));
                    run.open = Some(start);
                    run.streak = 0;
                    run.mark = t;
                }
            }
            None => run.streak = 0,
            Some(_) if deviating => {
                run.streak = 0;
                run.mark = t;
            }
            Some(start) => {
                run.streak += 1;
                if run.streak >= HOLD {
                    self.windows.push((sender, start, run.mark));
                    *run = Run::default();
                }
            }
        }
    }

    /// The attacks witnessed, with `name` giving each robot's name.
    pub fn finish(mut self, name: impl Fn(RobotId) -> String) -> Witnessed {
        if self.calibration.is_none() && !self.opening.is_empty() {
            self.calibrate();
        }
        let mut note = None;
        if let Some(c) = self.calibration {
            if self.frames_disagree {
                note = Some(format!(
                    "most robots' broadcasts sit away from their true poses from the opening on (spread {:.2} m): the two are in different frames (set map.world_frame, or place the motion capture on /tf); no attack is witnessed",
                    c.spread
                ));
                self.windows.clear();
                self.runs.iter_mut().for_each(|r| r.open = None);
            }
        } else {
            note = Some(
                "no broadcast could be compared with a true pose of its sender at its stamp".into(),
            );
        }
        for (s, run) in self.runs.iter().enumerate() {
            if let Some(start) = run.open {
                self.windows.push((s as RobotId, start, f64::INFINITY));
            }
        }
        self.windows
            .sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let attacks = self
            .windows
            .iter()
            .map(|&(s, start, end)| AttackWindow {
                robot: name(s),
                kind: "position".into(),
                start_s: start,
                end_s: end.is_finite().then_some(end),
                receivers: Vec::new(),
            })
            .collect();
        let c = self.calibration;
        Witnessed {
            compared: self.compared,
            uncovered: self.uncovered + self.waiting.iter().map(|w| w.len() as u64).sum::<u64>(),
            offset_m: c.map(|c| c.offset),
            spread_m: c.map(|c| c.spread),
            threshold_m: c.map(|c| c.threshold),
            max_deviation_m: self
                .max_deviation
                .iter()
                .enumerate()
                .filter(|(s, _)| !self.truth[*s].is_empty())
                .map(|(s, &d)| (name(s as RobotId), d))
                .collect(),
            attacks,
            note,
        }
    }
}

impl Witnessed {
    /// The ground truth it amounts to: the attacks, on the robots given.
    pub fn ground_truth(&self, robots: Vec<String>) -> GroundTruth {
        GroundTruth {
            robots,
            attacks: self.attacks.clone(),
            objects: Vec::new(),
            discoveries: Vec::new(),
            tasks: Vec::new(),
        }
    }
}

/// The component-wise median of deviations.
fn median_offset(d: impl Iterator<Item = [f64; 2]>) -> [f64; 2] {
    let (mut x, mut y): (Vec<f64>, Vec<f64>) = d.map(|d| (d[0], d[1])).unzip();
    let median = |v: &mut Vec<f64>| {
        if v.is_empty() {
            return 0.0;
        }
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    [median(&mut x), median(&mut y)]
}

/// The position at `t` between the poses around it; `None` when `t` is
/// before the first.
fn interpolate(poses: &VecDeque<(f64, [f64; 2])>, t: f64) -> Option<[f64; 2]> {
    let after = poses.iter().position(|&(s, _)| s >= t)?;
    let (t1, p1) = poses[after];
    if after == 0 {
        return (t1 == t).then_some(p1);
    }
    let (t0, p0) = poses[after - 1];
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    Some([p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1])])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two robots at 10 Hz for 60 s, robot 1's broadcasts drifting away
    /// from 30 s to 45 s; the motion capture 0.3 m off in x throughout.
    #[test]
    fn a_drift_is_witnessed_from_where_it_leaves_the_honest_spread() {
        let mut w = Witness::default();
        let mut noise = 0.0f64;
        for k in 0..600 {
            let t = k as f64 * 0.1;
            for id in 0..2u16 {
                let truth = [t * 0.1 + id as f64, 0.0];
                w.truth(id, t, [truth[0] - 0.3, truth[1]]);
                noise = (noise * 1.7 + 0.37).fract();
                let mut p = [truth[0] + 0.01 * (noise - 0.5), truth[1]];
                if id == 1 && (30.0..45.0).contains(&t) {
                    p[1] += 0.05 * (t - 30.0);
                }
                w.broadcast(id, t, p);
                w.broadcast(id, t, p); // a second receiver's copy
            }
        }
        let seen = w.finish(|id| format!("robot{}", id + 1));
        assert_eq!(seen.compared, 1200);
        let o = seen.offset_m.unwrap();
        assert!((o[0] - 0.3).abs() < 0.01 && o[1].abs() < 0.01, "{o:?}");
        assert_eq!(seen.attacks.len(), 1, "{:?}", seen.attacks);
        let a = &seen.attacks[0];
        assert_eq!(a.robot, "robot2");
        // 0.05 m/s of drift passes the 0.05 m floor after 1 s, and three
        // spreads (about 0.01 m) after 0.2 s: the onset found.
        assert!(a.start_s > 30.0 && a.start_s < 30.5, "{a:?}");
        assert!(a.end_s.is_some_and(|e| (44.5..45.1).contains(&e)), "{a:?}");
        assert!(seen.note.is_none());
    }

    #[test]
    fn frames_that_disagree_witness_nothing() {
        let mut w = Witness::default();
        for k in 0..400 {
            let t = k as f64 * 0.1;
            for id in 0..3u16 {
                w.truth(id, t, [0.0, 0.0]);
                // Each robot in its own odom frame, metres apart.
                w.broadcast(id, t, [id as f64 * 3.0 + t * 0.05, 0.0]);
            }
        }
        let seen = w.finish(|id| id.to_string());
        assert!(seen.attacks.is_empty(), "{:?}", seen.attacks);
        assert!(seen.note.unwrap().contains("different frames"));
    }
}
