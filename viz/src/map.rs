//! The map: obstacles, goal, objects, the robots (broadcast and true
//! positions, velocities, trails), the control graph and the object
//! estimates. Paths are listed in the crate docs.
//!
//! What moves is drawn a piece of the log at a time ([`piece`]: every
//! stamp before a time the replay has passed), from the robots' tracks of
//! that piece and a small [`Carry`] of what the next piece needs: the
//! broadcasts the frames have not passed yet, each robot's latest broadcast,
//! the true pose the next offset starts at, each trail's newest segment.
//! [`finish`] draws the last piece and what does not move. Drawn in one
//! piece or in many, the rows are the same.

mod frames;
mod links;

use meshwatch_analyze::RobotId;
use meshwatch_analyze::{RobotTracks, Track};
use rerun::{Arrows2D, Boxes2D, LineStrips2D, Points2D, Transform3D};

use crate::palette;
use crate::verdicts::Verdicts;
use crate::{Ctx, DrawInput, Out, VizError};

/// Robot marker radius, m.
const ROBOT_RADIUS: f32 = 0.22;
/// Drawn half-size of an obstacle, m (the model treats obstacles as points).
const OBSTACLE_HALF: f32 = 0.3;
/// An arrow shows this many seconds of travel at the broadcast velocity.
pub(crate) const VELOCITY_SECONDS: f64 = 2.0;
/// A trail keeps one point per this many seconds.
const TRAIL_PERIOD_S: f64 = 0.5;

/// Points of a trail's segment: a minute at [`TRAIL_PERIOD_S`].
const TRAIL_SEGMENT: usize = 120;

/// How far after a broadcast's stamp a true pose still counts as at or
/// before it, s.
const SAME_STAMP_S: f64 = 1e-9;

pub(crate) fn robot_path(name: &str) -> String {
    format!("map/robots/{name}")
}

/// What the map keeps between pieces.
#[derive(Clone, Debug, Default)]
pub(crate) struct Carry {
    robots: Vec<RobotCarry>,
    /// The next frame's replay step.
    next_step: u64,
    /// Whether the frames' styles were sent (with the first broadcast).
    frames_styled: bool,
}

/// What the map keeps of one robot between pieces.
#[derive(Clone, Debug, Default)]
struct RobotCarry {
    /// Broadcasts from the first one not both drawn and passed by the
    /// frames, with their neighbour sets (taken by the frames).
    broadcast: Track,
    neighbors: Vec<Vec<RobotId>>,
    /// Of those, how many are drawn, and how many the frames passed.
    drawn: usize,
    framed: usize,
    /// The latest broadcast the frames passed.
    latest: Option<Latest>,
    /// True poses from the one the next offset starts at.
    truth: Vec<(f64, [f32; 2])>,
    /// Stamp of the first true pose (its own estimate is drawn before).
    first_truth: Option<f64>,
    estimate_styled: bool,
    trail: Trail,
    truth_trail: Trail,
}

/// A robot's broadcast at a frame.
#[derive(Clone, Debug)]
struct Latest {
    t_s: f64,
    at: [f64; 2],
    neighbors: Vec<RobotId>,
}

/// A trail being drawn: what its next point needs.
#[derive(Clone, Debug, Default)]
struct Trail {
    /// Points kept so far.
    kept: usize,
    /// Stamp of the last point kept.
    last: Option<f64>,
    /// The newest segment's points, with the colour of the stretch each ends.
    points: Vec<[f32; 2]>,
    colors: Vec<rerun::Color>,
    /// The latest point, when it was not kept (a track's last point is kept
    /// in any case, at the end).
    skipped: Option<(f64, [f32; 2], rerun::Color)>,
}

/// One segment's rows in a piece.
struct SegmentRows {
    segment: usize,
    /// Whether the segment begins in this piece (its style goes with it).
    new: bool,
    t_s: Vec<f64>,
    strips: Vec<Vec<[f32; 2]>>,
    colors: Vec<rerun::Color>,
    lengths: Vec<usize>,
}

impl Trail {
    fn push(&mut self, t: f64, p: [f32; 2], color: rerun::Color, rows: &mut Vec<SegmentRows>) {
        if self
            .last
            .is_some_and(|last| t + 1e-9 < last + TRAIL_PERIOD_S)
        {
            self.skipped = Some((t, p, color));
            return;
        }
        self.keep(t, p, color, rows);
    }

    /// At the end of the track: its last point, if it was not kept.
    fn end(&mut self, rows: &mut Vec<SegmentRows>) {
        if let Some((t, p, color)) = self.skipped.take() {
            self.keep(t, p, color, rows);
        }
    }

    fn keep(&mut self, t: f64, p: [f32; 2], color: rerun::Color, rows: &mut Vec<SegmentRows>) {
        self.last = Some(t);
        self.skipped = None;
        let k = self.kept;
        self.kept += 1;
        if k == 0 {
            self.points = vec![p];
            self.colors = vec![color];
            return;
        }
        let segment = (k - 1) / TRAIL_SEGMENT;
        let new = (k - 1).is_multiple_of(TRAIL_SEGMENT);
        if new {
            // Segments join end to start: this one starts at the last point.
            let (p0, c0) = (
                self.points[self.points.len() - 1],
                self.colors[self.colors.len() - 1],
            );
            self.points = vec![p0];
            self.colors = vec![c0];
        }
        self.points.push(p);
        self.colors.push(color);
        if rows.last().is_none_or(|r| r.segment != segment) {
            rows.push(SegmentRows {
                segment,
                new,
                t_s: Vec::new(),
                strips: Vec::new(),
                colors: Vec::new(),
                lengths: Vec::new(),
            });
        }
        let row = rows.last_mut().expect("pushed above");
        row.t_s.push(t);
        // Runs of one colour; each run starts at the last point of the one before.
        let n = self.points.len();
        let mut count = 0;
        let mut start = 0;
        for m in 1..n {
            if m + 1 == n || self.colors[m + 1] != self.colors[m] {
                row.strips.push(self.points[start..=m].to_vec());
                row.colors.push(self.colors[m]);
                count += 1;
                start = m;
            }
        }
        row.lengths.push(count);
    }
}

/// Draws every stamp of the map before `up_to_s`: the robots' track points
/// of this piece (`tracks`, by robot id, after those of the pieces before)
/// with what `carry` kept of those. `verdicts` must be settled up to
/// `up_to_s`. With `last_step` (the log's last replay step) this is the last
/// piece: everything left is drawn, `up_to_s` is infinite.
pub(crate) fn piece(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    carry: &mut Carry,
    verdicts: &Verdicts,
    tracks: &[RobotTracks],
    up_to_s: f64,
    last_step: Option<u64>,
) -> Result<(), VizError> {
    carry.take_in(tracks, ctx.robots.len());
    let empty = RobotTracks::default();
    for (id, c) in carry.robots.iter_mut().enumerate() {
        let Some(name) = ctx.robots.names().get(id) else {
            continue;
        };
        let tr = tracks.get(id).unwrap_or(&empty);
        let last = last_step.is_some();
        robot(out, name, id as RobotId, c, tr, verdicts, up_to_s, last)?;
    }
    if !carry.frames_styled && tracks.iter().any(|t| !t.broadcast.is_empty()) {
        frames::styles(out)?;
        carry.frames_styled = true;
    }
    frames::piece(out, ctx, carry, verdicts, up_to_s, last_step)?;
    carry.drop_done();
    Ok(())
}

impl Carry {
    /// Takes in a piece's broadcasts, for `robots` robots at least.
    fn take_in(&mut self, tracks: &[RobotTracks], robots: usize) {
        let n = tracks.len().max(robots);
        if self.robots.len() < n {
            self.robots.resize_with(n, RobotCarry::default);
        }
        for (c, tr) in self.robots.iter_mut().zip(tracks) {
            append(&mut c.broadcast, &tr.broadcast);
            c.neighbors.extend(tr.neighbors.iter().cloned());
        }
    }

    /// Lets go of the broadcasts both drawn and passed by the frames.
    fn drop_done(&mut self) {
        for c in &mut self.robots {
            let done = c.drawn.min(c.framed);
            drain(&mut c.broadcast, done);
            c.neighbors.drain(..done);
            c.drawn -= done;
            c.framed -= done;
        }
    }
}

/// The last piece (what is left in the analysis's tracks), and everything
/// that does not move.
pub(crate) fn finish(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    input: &DrawInput<'_>,
    carry: &mut Carry,
    verdicts: &Verdicts,
) -> Result<(), VizError> {
    let a = input.analysis;
    let steps = (a.end_s / input.setup.mission.model.dt).round().max(0.0) as u64;
    piece(
        out,
        ctx,
        carry,
        verdicts,
        &a.tracks,
        f64::INFINITY,
        Some(steps),
    )?;
    statics(out, input)?;
    for (id, name) in a.robots.names().iter().enumerate() {
        if id < a.tracks.len() {
            robot_styles(out, name)?;
        }
    }
    links::draw(out, input)?;
    object_estimates(out, input)
}

fn append(to: &mut Track, from: &Track) {
    to.t_s.extend_from_slice(&from.t_s);
    to.x.extend_from_slice(&from.x);
    to.y.extend_from_slice(&from.y);
    to.vx.extend_from_slice(&from.vx);
    to.vy.extend_from_slice(&from.vy);
}

fn drain(track: &mut Track, n: usize) {
    track.t_s.drain(..n);
    track.x.drain(..n);
    track.y.drain(..n);
    track.vx.drain(..n);
    track.vy.drain(..n);
}

fn xy(track: &Track, k: usize) -> [f32; 2] {
    [track.x[k] as f32, track.y[k] as f32]
}

fn statics(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    // World coordinates are y-up; Rerun's 2D views are y-down.
    out.fixed("map", &Transform3D::from_scale([1.0, -1.0, 1.0]))?;
    let mission = &input.setup.mission;
    let obstacles: Vec<[f32; 2]> = mission
        .map
        .obstacles
        .iter()
        .map(|o| [o[0] as f32, o[1] as f32])
        .collect();
    if !obstacles.is_empty() {
        out.fixed(
            "map/obstacles",
            &Boxes2D::from_centers_and_half_sizes(
                obstacles.iter().copied(),
                std::iter::repeat_n([OBSTACLE_HALF, OBSTACLE_HALF], obstacles.len()),
            )
            .with_colors([palette::OBSTACLE])
            .with_radii([0.08]),
        )?;
    }
    let [gx, gy] = mission.model.goal.map(|v| v as f32);
    let h = 0.45;
    out.fixed(
        "map/goal",
        &LineStrips2D::new([
            [[gx - h, gy - h], [gx + h, gy + h]],
            [[gx - h, gy + h], [gx + h, gy - h]],
        ])
        .with_colors([palette::GOAL])
        .with_radii([0.09]),
    )?;
    out.fixed(
        "map/goal",
        &Points2D::new([[gx, gy]])
            .with_radii([0.05])
            .with_colors([palette::GOAL])
            .with_labels(["goal"])
            .with_show_labels(true),
    )?;
    if let Some(truth) = input.truth {
        for o in &truth.objects {
            out.fixed(
                &format!("map/objects/{}", o.name),
                &Points2D::new([[o.position[0] as f32, o.position[1] as f32]])
                    .with_radii([0.4])
                    .with_colors([palette::OBJECT])
                    .with_labels([format!("{} (true)", o.name)])
                    .with_show_labels(true)
                    .with_draw_order(5.0),
            )?;
        }
    }
    Ok(())
}

/// The styles of a robot's marker and velocity arrow.
fn robot_styles(out: &mut Out<'_>, name: &str) -> Result<(), VizError> {
    let path = robot_path(name);
    out.fixed(
        &path,
        &Points2D::update_fields()
            .with_radii([ROBOT_RADIUS])
            .with_labels([name])
            .with_show_labels(true)
            .with_draw_order(40.0),
    )?;
    out.fixed(
        &format!("{path}/velocity"),
        &Arrows2D::update_fields()
            .with_radii([0.035])
            .with_draw_order(35.0),
    )
}

/// One robot's piece: its true poses (or its own estimate before it has
/// any), then its broadcasts whose true pose is known, with their offsets
/// and trails.
#[allow(clippy::too_many_arguments)]
fn robot(
    out: &mut Out<'_>,
    name: &str,
    id: RobotId,
    c: &mut RobotCarry,
    tr: &RobotTracks,
    verdicts: &Verdicts,
    up_to_s: f64,
    last: bool,
) -> Result<(), VizError> {
    let path = robot_path(name);
    let mut segments = Vec::new();

    // True poses need nothing after them.
    let truth = &tr.truth;
    if !truth.is_empty() && c.first_truth.is_none() {
        c.first_truth = Some(truth.t_s[0]);
        true_styles(out, &path, "truth")?;
        out.fixed(
            &format!("{path}/offset"),
            &LineStrips2D::update_fields()
                .with_radii([0.04])
                .with_colors([palette::OFFSET])
                .with_draw_order(44.0),
        )?;
    }
    out.columns(
        &format!("{path}/truth"),
        &truth.t_s,
        Points2D::update_fields()
            .with_positions((0..truth.len()).map(|k| xy(truth, k)))
            .columns_of_unit_batches()?,
    )?;
    // Under the broadcast trail: it shows where the broadcast departs.
    let white = palette::faded(palette::TRUTH, 150);
    for k in 0..truth.len() {
        c.truth_trail
            .push(truth.t_s[k], xy(truth, k), white, &mut segments);
        c.truth.push((truth.t_s[k], xy(truth, k)));
    }
    if last {
        c.truth_trail.end(&mut segments);
    }
    trail_rows(out, &format!("{path}/truth_trail"), segments, 0.025, 9.0)?;

    // Its own estimate, where there is no true pose (yet): every true pose
    // before `up_to_s` is in by now.
    let e = &tr.estimate;
    let before = e
        .t_s
        .iter()
        .position(|&t| c.first_truth.is_some_and(|t0| t >= t0))
        .unwrap_or(e.len());
    if before > 0 {
        if !c.estimate_styled {
            true_styles(out, &path, "estimate")?;
            c.estimate_styled = true;
        }
        out.columns(
            &format!("{path}/estimate"),
            &e.t_s[..before],
            Points2D::update_fields()
                .with_positions((0..before).map(|k| xy(e, k)))
                .columns_of_unit_batches()?,
        )?;
    }

    // Broadcasts whose true pose at or before them is known.
    let b = &c.broadcast;
    let mut t_s = Vec::new();
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    let mut vectors = Vec::new();
    let mut offset_t = Vec::new();
    let mut offsets = Vec::new();
    let mut segments = Vec::new();
    let mut cursor = 0usize;
    while c.drawn < b.len() && b.t_s[c.drawn] + SAME_STAMP_S < up_to_s {
        let k = c.drawn;
        c.drawn += 1;
        let t = b.t_s[k];
        let p = xy(b, k);
        let color = palette::verdict(verdicts.overall_at(id, t));
        t_s.push(t);
        positions.push(p);
        colors.push(color);
        vectors.push([
            (b.vx[k] * VELOCITY_SECONDS) as f32,
            (b.vy[k] * VELOCITY_SECONDS) as f32,
        ]);
        c.trail
            .push(t, p, palette::faded(color, 170), &mut segments);
        // From the true position to the broadcast one: a spoofed broadcast
        // shows as a growing line.
        while cursor + 1 < c.truth.len() && c.truth[cursor + 1].0 <= t + SAME_STAMP_S {
            cursor += 1;
        }
        if let Some(&(tt, at)) = c.truth.get(cursor) {
            if tt <= t + SAME_STAMP_S {
                offset_t.push(t);
                offsets.push(vec![at, p]);
            }
        }
    }
    c.truth.drain(..cursor);
    if last {
        c.trail.end(&mut segments);
    }
    out.columns(
        &path,
        &t_s,
        Points2D::update_fields()
            .with_positions(positions.iter().copied())
            .with_colors(colors.iter().copied())
            .columns_of_unit_batches()?,
    )?;
    out.columns(
        &format!("{path}/velocity"),
        &t_s,
        Arrows2D::update_fields()
            .with_origins(positions)
            .with_vectors(vectors)
            .with_colors(colors)
            .columns_of_unit_batches()?,
    )?;
    trail_rows(out, &format!("{path}/trail"), segments, 0.05, 10.0)?;
    out.columns(
        &format!("{path}/offset"),
        &offset_t,
        LineStrips2D::update_fields()
            .with_strips(offsets)
            .columns_of_unit_batches()?,
    )
}

/// The style of the true (or own-estimate) position: a small ring under the
/// broadcast one.
fn true_styles(out: &mut Out<'_>, path: &str, leaf: &str) -> Result<(), VizError> {
    out.fixed(
        &format!("{path}/{leaf}"),
        &Points2D::update_fields()
            .with_radii([0.09])
            .with_colors([palette::TRUTH])
            .with_draw_order(45.0),
    )
}

/// A path so far, one point per [`TRAIL_PERIOD_S`], updated at each kept
/// point (the robot marker covers the last stretch). Each stretch takes the
/// colour of its end point, so the broadcast trail tells when a robot turned
/// suspect, hidden or compromised, and where it was then.
///
/// A row holding the whole path so far would make the file quadratic in the
/// log's length (an hour is 7200 points a row). So the path is cut into
/// segments of [`TRAIL_SEGMENT`] points, one entity each (`PATH/<g>`,
/// joined end to start): a segment's rows grow only while it is the newest,
/// and its last row holds from then on.
fn trail_rows(
    out: &mut Out<'_>,
    path: &str,
    segments: Vec<SegmentRows>,
    radius: f32,
    draw_order: f32,
) -> Result<(), VizError> {
    for s in segments {
        let p = format!("{path}/{:04}", s.segment);
        if s.new {
            out.fixed(
                &p,
                &LineStrips2D::update_fields()
                    .with_radii([radius])
                    .with_draw_order(draw_order),
            )?;
        }
        out.columns(
            &p,
            &s.t_s,
            LineStrips2D::update_fields()
                .with_strips(s.strips)
                .with_colors(s.colors)
                .columns(s.lengths)?,
        )?;
    }
    Ok(())
}

/// Each observer's object estimates (eq:object_estimate), from the time it
/// recognised a signature; the latest holds.
fn object_estimates(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    let a = input.analysis;
    for (id, name) in a.robots.names().iter().enumerate() {
        let mine: Vec<_> = a
            .object_estimates
            .iter()
            .filter(|e| e.observer as usize == id)
            .collect();
        if mine.is_empty() {
            continue;
        }
        let p = format!("map/object_estimates/{name}");
        out.fixed(
            &p,
            &Points2D::update_fields()
                .with_radii([0.12])
                .with_colors([palette::ESTIMATE])
                .with_show_labels(false)
                .with_draw_order(50.0),
        )?;
        let t_s: Vec<f64> = mine.iter().map(|e| e.t_s).collect();
        out.columns(
            &p,
            &t_s,
            Points2D::update_fields()
                .with_positions(mine.iter().map(|e| [e.x as f32, e.y as f32]))
                .with_labels(
                    mine.iter()
                        .map(|e| format!("{name}'s estimate (from {})", a.robots.name(e.source))),
                )
                .columns_of_unit_batches()?,
        )?;
    }
    Ok(())
}
