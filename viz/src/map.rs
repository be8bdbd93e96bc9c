//! The map: obstacles, goal, objects, the robots (broadcast and true
//! positions, velocities, trails), the control graph and the object
//! estimates. Paths are listed in the crate docs.

mod frames;

use meshwatch_analyze::replay::Track;
use rerun::{Arrows2D, Boxes2D, LineStrips2D, Points2D, Transform3D};

use crate::palette;
use crate::verdicts::Verdicts;
use crate::{DrawInput, Out, VizError};

/// Robot marker radius, m.
const ROBOT_RADIUS: f32 = 0.22;
/// Drawn half-size of an obstacle, m (the model treats obstacles as points).
const OBSTACLE_HALF: f32 = 0.3;
/// An arrow shows this many seconds of travel at the broadcast velocity.
pub const VELOCITY_SECONDS: f64 = 2.0;
/// A trail keeps one point per this many seconds.
const TRAIL_PERIOD_S: f64 = 0.5;

/// Points of a trail's segment: a minute at [`TRAIL_PERIOD_S`].
const TRAIL_SEGMENT: usize = 120;

pub fn robot_path(name: &str) -> String {
    format!("map/robots/{name}")
}

pub fn draw(out: &mut Out<'_>, input: &DrawInput<'_>, verdicts: &Verdicts) -> Result<(), VizError> {
    statics(out, input)?;
    for (id, name) in input.analysis.robots.names().iter().enumerate() {
        let Some(tracks) = input.analysis.tracks.get(id) else {
            continue;
        };
        robot(out, name, id as u16, tracks, verdicts)?;
    }
    object_estimates(out, input)?;
    frames::draw(out, input, verdicts)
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

fn robot(
    out: &mut Out<'_>,
    name: &str,
    id: u16,
    tracks: &meshwatch_analyze::replay::RobotTracks,
    verdicts: &Verdicts,
) -> Result<(), VizError> {
    let path = robot_path(name);
    let b = &tracks.broadcast;
    out.fixed(
        &path,
        &Points2D::update_fields()
            .with_radii([ROBOT_RADIUS])
            .with_labels([name])
            .with_show_labels(true)
            .with_draw_order(40.0),
    )?;
    let n = b.len();
    let positions: Vec<[f32; 2]> = (0..n).map(|k| xy(b, k)).collect();
    let colors: Vec<rerun::Color> = b
        .t_s
        .iter()
        .map(|&t| palette::verdict(verdicts.overall_at(id, t)))
        .collect();
    out.columns(
        &path,
        &b.t_s,
        Points2D::update_fields()
            .with_positions(positions.iter().copied())
            .with_colors(colors.iter().copied())
            .columns_of_unit_batches()?,
    )?;

    let velocity = format!("{path}/velocity");
    out.fixed(
        &velocity,
        &Arrows2D::update_fields()
            .with_radii([0.035])
            .with_draw_order(35.0),
    )?;
    out.columns(
        &velocity,
        &b.t_s,
        Arrows2D::update_fields()
            .with_origins(positions.iter().copied())
            .with_vectors((0..n).map(|k| {
                [
                    (b.vx[k] * VELOCITY_SECONDS) as f32,
                    (b.vy[k] * VELOCITY_SECONDS) as f32,
                ]
            }))
            .with_colors(colors.iter().copied())
            .columns_of_unit_batches()?,
    )?;

    let faded = |k: usize| palette::faded(colors[k], 170);
    trail(out, &format!("{path}/trail"), b, &faded, 0.05, 10.0)?;

    let truth = &tracks.truth;
    if !truth.is_empty() {
        true_positions(out, &path, "truth", truth, palette::TRUTH)?;
        // Under the broadcast trail: it shows where the broadcast departs.
        let white = |_| palette::faded(palette::TRUTH, 150);
        trail(
            out,
            &format!("{path}/truth_trail"),
            truth,
            &white,
            0.025,
            9.0,
        )?;
        offsets(out, &path, b, truth)?;
    } else if !tracks.estimate.is_empty() {
        true_positions(out, &path, "estimate", &tracks.estimate, palette::TRUTH)?;
    }
    Ok(())
}

/// The true (or own-estimate) position: a small ring under the broadcast one.
fn true_positions(
    out: &mut Out<'_>,
    path: &str,
    leaf: &str,
    track: &Track,
    color: rerun::Color,
) -> Result<(), VizError> {
    let p = format!("{path}/{leaf}");
    out.fixed(
        &p,
        &Points2D::update_fields()
            .with_radii([0.09])
            .with_colors([color])
            .with_draw_order(45.0),
    )?;
    out.columns(
        &p,
        &track.t_s,
        Points2D::update_fields()
            .with_positions((0..track.len()).map(|k| xy(track, k)))
            .columns_of_unit_batches()?,
    )
}

/// From the true position to the broadcast one, at each broadcast that has
/// a true pose at (or just before) its stamp: a spoofed broadcast shows as
/// a growing line.
fn offsets(out: &mut Out<'_>, path: &str, b: &Track, truth: &Track) -> Result<(), VizError> {
    let mut t_s = Vec::with_capacity(b.len());
    let mut strips = Vec::with_capacity(b.len());
    let mut cursor = 0usize;
    for k in 0..b.len() {
        let t = b.t_s[k];
        while cursor + 1 < truth.len() && truth.t_s[cursor + 1] <= t + 1e-9 {
            cursor += 1;
        }
        if truth.t_s[cursor] > t + 1e-9 {
            continue;
        }
        t_s.push(t);
        strips.push(vec![xy(truth, cursor), xy(b, k)]);
    }
    let p = format!("{path}/offset");
    out.fixed(
        &p,
        &LineStrips2D::update_fields()
            .with_radii([0.04])
            .with_colors([palette::OFFSET])
            .with_draw_order(44.0),
    )?;
    out.columns(
        &p,
        &t_s,
        LineStrips2D::update_fields()
            .with_strips(strips)
            .columns_of_unit_batches()?,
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
fn trail(
    out: &mut Out<'_>,
    path: &str,
    b: &Track,
    colors: &dyn Fn(usize) -> rerun::Color,
    radius: f32,
    draw_order: f32,
) -> Result<(), VizError> {
    let mut kept: Vec<usize> = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for k in 0..b.len() {
        if b.t_s[k] + 1e-9 < last + TRAIL_PERIOD_S && k + 1 != b.len() {
            continue;
        }
        last = b.t_s[k];
        kept.push(k);
    }
    if kept.len() < 2 {
        return Ok(());
    }
    for (g, first) in (0..kept.len() - 1).step_by(TRAIL_SEGMENT).enumerate() {
        let end = (first + TRAIL_SEGMENT).min(kept.len() - 1);
        let segment = &kept[first..=end];
        let mut t_s = Vec::with_capacity(segment.len() - 1);
        let mut lengths = Vec::with_capacity(segment.len() - 1);
        let mut strips: Vec<Vec<[f32; 2]>> = Vec::new();
        let mut strip_colors = Vec::new();
        for n in 2..=segment.len() {
            t_s.push(b.t_s[segment[n - 1]]);
            // Runs of one colour; each run starts at the last point of the one before.
            let mut count = 0;
            let mut start = 0;
            for m in 1..n {
                if m + 1 == n || colors(segment[m + 1]) != colors(segment[m]) {
                    strips.push(segment[start..=m].iter().map(|&k| xy(b, k)).collect());
                    strip_colors.push(colors(segment[m]));
                    count += 1;
                    start = m;
                }
            }
            lengths.push(count);
        }
        let p = format!("{path}/{g:04}");
        out.fixed(
            &p,
            &LineStrips2D::update_fields()
                .with_radii([radius])
                .with_draw_order(draw_order),
        )?;
        out.columns(
            &p,
            &t_s,
            LineStrips2D::update_fields()
                .with_strips(strips)
                .with_colors(strip_colors)
                .columns(lengths)?,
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
