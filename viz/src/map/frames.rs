//! What the map draws of all robots at once, one frame per replay step: the
//! control graph's springs, the edges observers cut, and the ranges.
//!
//! A frame at `t = k dt` takes each robot's latest broadcast stamped at or
//! before `t + dt/2` (no older than `detector.restart_gap`). An edge
//! `(i, j)` of the control graph (eq:control_edges: `j` in `i`'s broadcast
//! `S_i`) is drawn as the half of the segment on `i`'s side, so a spring
//! both ends use is a full line and a one-sided one stops midway. Its colour
//! is its stretch `l_ij - l0_v`. An observer `i` that holds `j` isolated
//! (suspect or compromised: `j` in `R_i`) while `j` is within `delta_c`
//! gets a red half towards `j` instead: the spring it cut.
//!
//! A piece of the map draws the frames whose broadcasts are all in (`t +
//! dt/2` before the piece's end); each robot's latest broadcast carries over
//! to the next piece.

use meshwatch_analyze::RobotId;
use rerun::LineStrips2D;

use super::{Carry, Latest};
use crate::palette;
use crate::verdicts::Verdicts;
use crate::{Ctx, Out, VizError};

/// Stretch at which a spring's colour saturates, m.
const FULL_STRETCH: f64 = 1.0;

#[derive(Default)]
struct Frames {
    t_s: Vec<f64>,
    springs: Vec<Vec<[[f32; 2]; 2]>>,
    spring_colors: Vec<rerun::Color>,
    cut: Vec<Vec<[[f32; 2]; 2]>>,
    centers: Vec<Vec<[f32; 2]>>,
}

fn half(a: [f64; 2], b: [f64; 2]) -> [[f32; 2]; 2] {
    [
        [a[0] as f32, a[1] as f32],
        [((a[0] + b[0]) / 2.0) as f32, ((a[1] + b[1]) / 2.0) as f32],
    ]
}

/// The frames from `carry.next_step` on whose broadcasts are all in: those
/// with `t + dt/2` before `up_to_s`, up to `last_step` if given.
fn build(
    ctx: &Ctx<'_>,
    carry: &mut Carry,
    verdicts: &Verdicts,
    up_to_s: f64,
    last_step: Option<u64>,
) -> Frames {
    let m = &ctx.setup.mission;
    let dt = m.model.dt;
    let stale = m.detector.restart_gap.max(2.0 * dt);
    let cut_pairs: Vec<(RobotId, RobotId)> = verdicts.pairs_with_transitions().collect();
    let mut f = Frames::default();
    let robots = &mut carry.robots;
    // Per robot at the current frame: its latest broadcast's position.
    let mut latest: Vec<Option<[f64; 2]>> = vec![None; robots.len()];
    loop {
        let k = carry.next_step;
        let t = k as f64 * dt;
        if last_step.is_some_and(|last| k > last) || t + dt / 2.0 >= up_to_s {
            break;
        }
        carry.next_step += 1;
        for (r, c) in robots.iter_mut().enumerate() {
            let b = &c.broadcast;
            while c.framed < b.len() && b.t_s[c.framed] <= t + dt / 2.0 {
                let i = c.framed;
                c.latest = Some(Latest {
                    t_s: b.t_s[i],
                    at: [b.x[i], b.y[i]],
                    neighbors: std::mem::take(&mut c.neighbors[i]),
                });
                c.framed += 1;
            }
            latest[r] = c
                .latest
                .as_ref()
                .filter(|l| t - l.t_s <= stale)
                .map(|l| l.at);
        }
        let pos = |r: usize| -> Option<[f64; 2]> { latest.get(r).copied().flatten() };
        let centers: Vec<[f32; 2]> = (0..robots.len())
            .filter_map(pos)
            .map(|p| [p[0] as f32, p[1] as f32])
            .collect();
        if centers.is_empty() {
            // Nothing to draw until the next broadcast: go straight to its
            // frame, so that the work follows the broadcasts, not the span
            // of their stamps (a gap of hours is one step).
            let next = robots
                .iter()
                .filter_map(|c| c.broadcast.t_s.get(c.framed).copied())
                .fold(f64::INFINITY, f64::min);
            if !next.is_finite() {
                // Every broadcast of the piece is drawn: the next piece
                // starts here.
                break;
            }
            let frame = ((next - dt / 2.0) / dt).ceil().max(0.0);
            if frame > carry.next_step as f64 {
                carry.next_step = frame.min(u64::MAX as f64) as u64;
            }
            continue;
        }
        let mut springs = Vec::new();
        for (i, c) in robots.iter().enumerate() {
            let (Some(pi), Some(l)) = (pos(i), c.latest.as_ref()) else {
                continue;
            };
            for &j in &l.neighbors {
                let Some(pj) = pos(j as usize).filter(|_| j as usize != i) else {
                    continue;
                };
                let l = ((pi[0] - pj[0]).powi(2) + (pi[1] - pj[1]).powi(2)).sqrt();
                springs.push(half(pi, pj));
                f.spring_colors
                    .push(palette::stretch(l - m.model.l0_v, FULL_STRETCH));
            }
        }
        let mut cut = Vec::new();
        for &(i, j) in &cut_pairs {
            if !verdicts.pair_at(i, j, t).isolated() {
                continue;
            }
            if let (Some(pi), Some(pj)) = (pos(i as usize), pos(j as usize)) {
                let l = ((pi[0] - pj[0]).powi(2) + (pi[1] - pj[1]).powi(2)).sqrt();
                if l <= m.model.delta_c {
                    cut.push(half(pi, pj));
                }
            }
        }
        f.t_s.push(t);
        f.springs.push(springs);
        f.cut.push(cut);
        f.centers.push(centers);
    }
    f
}

/// The frames' styles, sent once there is a broadcast.
pub(super) fn styles(out: &mut Out<'_>) -> Result<(), VizError> {
    out.fixed(
        "map/springs",
        &LineStrips2D::update_fields()
            .with_radii([0.045])
            .with_draw_order(20.0),
    )?;
    out.fixed(
        "map/cut",
        &LineStrips2D::update_fields()
            .with_radii([0.03])
            .with_colors([palette::CUT])
            .with_draw_order(21.0),
    )?;
    for (leaf, color) in [
        ("sensing", palette::SENSING),
        ("communication", palette::COMMUNICATION),
    ] {
        out.fixed(
            &format!("map/ranges/{leaf}"),
            &rerun::Ellipses2D::update_fields()
                .with_colors([color])
                .with_line_radii([0.03])
                .with_draw_order(1.0),
        )?;
    }
    Ok(())
}

/// Draws the frames of a piece of the map (see [`super::piece`]).
pub(super) fn piece(
    out: &mut Out<'_>,
    ctx: &Ctx<'_>,
    carry: &mut Carry,
    verdicts: &Verdicts,
    up_to_s: f64,
    last_step: Option<u64>,
) -> Result<(), VizError> {
    let f = build(ctx, carry, verdicts, up_to_s, last_step);
    let model = &ctx.setup.mission.model;

    let lengths: Vec<usize> = f.springs.iter().map(Vec::len).collect();
    out.columns(
        "map/springs",
        &f.t_s,
        LineStrips2D::update_fields()
            .with_strips(f.springs.iter().flatten().map(|s| s.to_vec()))
            .with_colors(f.spring_colors.iter().copied())
            .columns(lengths)?,
    )?;

    let lengths: Vec<usize> = f.cut.iter().map(Vec::len).collect();
    out.columns(
        "map/cut",
        &f.t_s,
        LineStrips2D::update_fields()
            .with_strips(f.cut.iter().flatten().map(|s| s.to_vec()))
            .columns(lengths)?,
    )?;

    let lengths: Vec<usize> = f.centers.iter().map(Vec::len).collect();
    let all: Vec<[f32; 2]> = f.centers.iter().flatten().copied().collect();
    for (leaf, r) in [("sensing", model.delta_r), ("communication", model.delta_c)] {
        out.columns(
            &format!("map/ranges/{leaf}"),
            &f.t_s,
            rerun::Ellipses2D::update_fields()
                .with_centers(all.iter().copied())
                .with_half_sizes(std::iter::repeat_n([r as f32, r as f32], all.len()))
                .columns(lengths.clone())?,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use meshwatch_analyze::DetectorSetup;
    use meshwatch_analyze::{RobotTable, RobotTracks};

    /// Three robots broadcasting with jitter, one silent for a while (its
    /// latest broadcast goes stale, and may do so across a piece boundary).
    fn tracks(dt: f64) -> Vec<RobotTracks> {
        let mut all = Vec::new();
        for r in 0..3u16 {
            let mut tr = RobotTracks::default();
            for k in 0..200 {
                if r == 2 && (60..140).contains(&k) {
                    continue;
                }
                let t = k as f64 * dt + 0.013 * f64::from(r) - 0.004 * ((k % 3) as f64);
                let b = &mut tr.broadcast;
                b.t_s.push(t);
                b.x.push(f64::from(r) * 2.0 + 0.01 * k as f64);
                b.y.push(0.5 * f64::from(r));
                b.vx.push(0.1);
                b.vy.push(0.0);
                tr.neighbors.push((0..3).filter(|&j| j != r).collect());
            }
            all.push(tr);
        }
        all
    }

    /// The points of `tracks` stamped in `[from, to)`, as `take_tracks` gives.
    fn between(tracks: &[RobotTracks], from: f64, to: f64) -> Vec<RobotTracks> {
        tracks
            .iter()
            .map(|tr| {
                let b = &tr.broadcast;
                let mut out = RobotTracks::default();
                for k in (0..b.len()).filter(|&k| b.t_s[k] >= from && b.t_s[k] < to) {
                    out.broadcast.t_s.push(b.t_s[k]);
                    out.broadcast.x.push(b.x[k]);
                    out.broadcast.y.push(b.y[k]);
                    out.broadcast.vx.push(b.vx[k]);
                    out.broadcast.vy.push(b.vy[k]);
                    out.neighbors.push(tr.neighbors[k].clone());
                }
                out
            })
            .collect()
    }

    type Frame = (f64, Vec<[[f32; 2]; 2]>, Vec<[f32; 2]>);

    /// The frames of [`tracks`], the replay cut at `cuts` (the last one infinite).
    fn frames_in_pieces(cuts: &[f64]) -> Vec<Frame> {
        let setup = DetectorSetup::new(&Default::default());
        let robots = RobotTable::new(&["robot1", "robot2", "robot3"]);
        let ctx = Ctx {
            setup: &setup,
            robots: &robots,
        };
        let all = tracks(setup.mission.model.dt);
        let verdicts = Verdicts::default();
        let mut carry = Carry::default();
        let mut got = Vec::new();
        let mut from = f64::NEG_INFINITY;
        for (n, &cut) in cuts.iter().enumerate() {
            let last = (n + 1 == cuts.len()).then_some(200);
            carry.take_in(&between(&all, from, cut), 3);
            let f = build(&ctx, &mut carry, &verdicts, cut, last);
            for c in &mut carry.robots {
                c.drawn = c.broadcast.len();
            }
            carry.drop_done();
            for k in 0..f.t_s.len() {
                got.push((f.t_s[k], f.springs[k].clone(), f.centers[k].clone()));
            }
            from = cut;
        }
        got
    }

    #[test]
    fn frames_drawn_in_pieces_are_the_frames_drawn_at_once() {
        let dt = DetectorSetup::new(&Default::default()).mission.model.dt;
        let whole = frames_in_pieces(&[f64::INFINITY]);
        assert_eq!(whole.len(), 201);
        assert_eq!(whole[10].2.len(), 3);
        assert_eq!(whole[10].1.len(), 6);
        // Robot 3 goes stale in its silence, and comes back.
        assert!(whole.iter().any(|f| f.2.len() == 2 && f.1.len() == 2));
        assert_eq!(whole[199].2.len(), 3);
        for cuts in [
            vec![
                0.5 * dt,
                7.3 * dt,
                7.5 * dt,
                7.51 * dt,
                61.0 * dt,
                150.0 * dt,
                f64::INFINITY,
            ],
            (1..400)
                .map(|k| k as f64 * dt * 0.5)
                .chain([f64::INFINITY])
                .collect(),
        ] {
            assert_eq!(frames_in_pieces(&cuts), whole, "cuts {cuts:?}");
        }
    }

    #[test]
    fn a_stamp_years_away_costs_a_frame_not_a_frame_per_step() {
        let setup = DetectorSetup::new(&Default::default());
        let dt = setup.mission.model.dt;
        let robots = RobotTable::new(&["robot1"]);
        let ctx = Ctx {
            setup: &setup,
            robots: &robots,
        };
        let mut tr = RobotTracks::default();
        for t in (0..50).map(|k| k as f64 * dt).chain([3.8e8]) {
            let b = &mut tr.broadcast;
            b.t_s.push(t);
            b.x.push(0.0);
            b.y.push(0.0);
            b.vx.push(0.0);
            b.vy.push(0.0);
            tr.neighbors.push(Vec::new());
        }
        let mut carry = Carry::default();
        carry.take_in(&[tr], 1);
        let f = build(&ctx, &mut carry, &Verdicts::default(), f64::INFINITY, None);
        // 50 frames of broadcasts, the stale second after them, and the
        // frames of the far broadcast until it is stale too.
        let stale = setup.mission.detector.restart_gap.max(2.0 * dt);
        let expected = 50 + 2 * (stale / dt).round() as usize;
        assert!(
            f.t_s.len().abs_diff(expected) <= 2,
            "{} frames",
            f.t_s.len()
        );
        assert!(f.t_s.last().is_some_and(|&t| t >= 3.8e8));
    }
}
