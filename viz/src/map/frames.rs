//! What the map draws of all robots at once, one frame per replay step: the
//! control graph's springs, the edges observers cut, and the ranges.
//!
//! A frame at `t = k dt` takes each robot's latest broadcast at or before
//! `t` (no older than `detector.restart_gap`). An edge `(i, j)` of the
//! control graph (eq:control_edges: `j` in `i`'s broadcast `S_i`) is drawn
//! as the half of the segment on `i`'s side, so a spring both ends use is a
//! full line and a one-sided one stops midway. Its colour is its stretch
//! `l_ij - l0_v`. An observer `i` that holds `j` isolated (suspect or
//! compromised: `j` in `R_i`) while `j` is within `delta_c` gets a red half
//! towards `j` instead: the spring it cut.

use meshwatch_analyze::observer::RobotId;
use rerun::LineStrips2D;

use crate::palette;
use crate::verdicts::Verdicts;
use crate::{DrawInput, Out, VizError};

/// Stretch at which a spring's colour saturates, m.
const FULL_STRETCH: f64 = 1.0;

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

fn build(input: &DrawInput<'_>, verdicts: &Verdicts) -> Frames {
    let a = input.analysis;
    let m = &input.setup.mission;
    let dt = m.model.dt;
    let stale = m.detector.restart_gap.max(2.0 * dt);
    let n = a.tracks.len();
    let steps = (a.end_s / dt).round().max(0.0) as usize;
    let cut_pairs: Vec<(RobotId, RobotId)> = verdicts.pairs_with_transitions().collect();
    let mut cursor = vec![0usize; n];
    let mut f = Frames {
        t_s: Vec::with_capacity(steps + 1),
        springs: Vec::with_capacity(steps + 1),
        spring_colors: Vec::new(),
        cut: Vec::with_capacity(steps + 1),
        centers: Vec::with_capacity(steps + 1),
    };
    // Per robot at the current frame: the index of its latest broadcast.
    let mut latest: Vec<Option<usize>> = vec![None; n];
    for k in 0..=steps {
        let t = k as f64 * dt;
        for (r, tr) in a.tracks.iter().enumerate() {
            let b = &tr.broadcast;
            while cursor[r] < b.len() && b.t_s[cursor[r]] <= t + dt / 2.0 {
                cursor[r] += 1;
            }
            latest[r] = cursor[r].checked_sub(1).filter(|&i| t - b.t_s[i] <= stale);
        }
        let pos = |r: usize| -> Option<[f64; 2]> {
            latest[r].map(|i| {
                let b = &a.tracks[r].broadcast;
                [b.x[i], b.y[i]]
            })
        };
        let centers: Vec<[f32; 2]> = (0..n)
            .filter_map(pos)
            .map(|p| [p[0] as f32, p[1] as f32])
            .collect();
        if centers.is_empty() {
            continue;
        }
        let mut springs = Vec::new();
        for (i, &idx) in latest.iter().enumerate() {
            let (Some(pi), Some(idx)) = (pos(i), idx) else {
                continue;
            };
            for &j in a.tracks[i].neighbors.get(idx).map_or(&[][..], |v| &v[..]) {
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

pub fn draw(out: &mut Out<'_>, input: &DrawInput<'_>, verdicts: &Verdicts) -> Result<(), VizError> {
    if input.analysis.tracks.iter().all(|t| t.broadcast.is_empty()) {
        return Ok(());
    }
    let f = build(input, verdicts);
    let model = &input.setup.mission.model;

    out.fixed(
        "map/springs",
        &LineStrips2D::update_fields()
            .with_radii([0.045])
            .with_draw_order(20.0),
    )?;
    let lengths: Vec<usize> = f.springs.iter().map(Vec::len).collect();
    out.columns(
        "map/springs",
        &f.t_s,
        LineStrips2D::update_fields()
            .with_strips(f.springs.iter().flatten().map(|s| s.to_vec()))
            .with_colors(f.spring_colors.iter().copied())
            .columns(lengths)?,
    )?;

    out.fixed(
        "map/cut",
        &LineStrips2D::update_fields()
            .with_radii([0.03])
            .with_colors([palette::CUT])
            .with_draw_order(21.0),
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
    for (leaf, r, color) in [
        ("sensing", model.delta_r, palette::SENSING),
        ("communication", model.delta_c, palette::COMMUNICATION),
    ] {
        let p = format!("map/ranges/{leaf}");
        out.fixed(
            &p,
            &rerun::Ellipses2D::update_fields()
                .with_colors([color])
                .with_line_radii([0.03])
                .with_draw_order(1.0),
        )?;
        out.columns(
            &p,
            &f.t_s,
            rerun::Ellipses2D::update_fields()
                .with_centers(all.iter().copied())
                .with_half_sizes(std::iter::repeat_n([r as f32, r as f32], all.len()))
                .columns(lengths.clone())?,
        )?;
    }
    Ok(())
}
