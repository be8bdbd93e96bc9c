//! Every verdict transition as a text log entry at its time, by pair,
//! with a level by severity; the ground truth's attacks and discoveries
//! beside them; and the report's summary as a document.

use meshwatch_analyze::{Evidence, RobotId, Transition, Verdict};
use rerun::components::TextLogLevel;
use rerun::{TextDocument, TextLog};

use crate::palette;
use crate::{DrawInput, Out, VizError};

/// The ground truth's entries take this level, so they stand apart.
pub(crate) const TRUTH_LEVEL: &str = "TRUTH";

pub(crate) fn level(to: Verdict) -> &'static str {
    match to {
        Verdict::Compromised => TextLogLevel::ERROR,
        Verdict::Suspect => TextLogLevel::WARN,
        Verdict::Hidden => TextLogLevel::INFO,
        Verdict::Trusted => TextLogLevel::DEBUG,
    }
}

/// "robot7 → robot4: suspect (A+ py 0.1803 above the budget's upper
/// quantile 0.1742)"; the bounds are called Ω± only when they are
/// Corollary 2's (`detector.bounds = "paper"`).
pub(crate) fn describe(input: &DrawInput<'_>, t: &Transition) -> String {
    let r = &input.analysis.robots;
    let (upper_name, lower_name) = if input.setup.bounds_source == "paper" {
        ("Ω+", "Ω-")
    } else {
        ("the budget's upper quantile", "the budget's lower quantile")
    };
    let why = match &t.evidence {
        Evidence::AlarmRate {
            element,
            sign,
            rate,
            lower,
            upper,
        } => {
            if rate > upper {
                format!("A{sign} {element} = {rate:.4} above {upper_name} {upper:.4}")
            } else {
                format!("A{sign} {element} = {rate:.4} below {lower_name} {lower:.4}")
            }
        }
        Evidence::NonFinite => "a broadcast with NaN or infinite values".to_string(),
        Evidence::Signature {
            rate,
            lower,
            upper,
            object,
            motion,
        } => {
            let mut s = format!(
                "hidden signature: H = {rate:.3} in [{lower:.3}, {upper:.3}], moving at {:.3} m/s as the hidden model does",
                motion.mean_speed
            );
            if let Some([x, y]) = object {
                s.push_str(&format!("; object estimated at ({x:.2}, {y:.2})"));
            }
            s
        }
        Evidence::NoSignature {
            rate,
            lower,
            upper,
            motion,
        } => {
            if !(lower..=upper).contains(&rate) {
                format!("no signature: H = {rate:.3} outside [{lower:.3}, {upper:.3}]")
            } else if motion.mean_speed < motion.speed_floor {
                format!(
                    "no signature: H = {rate:.3} in bounds, but at rest ({:.3} m/s, below {:.3})",
                    motion.mean_speed, motion.speed_floor
                )
            } else {
                format!(
                    "no signature: H = {rate:.3} in bounds, but its motion is not the hidden model's (speed {:+.3} m/s off h's decay, {:+.2} m off f's way)",
                    motion.decay_excess, motion.travel_excess
                )
            }
        }
        Evidence::TaskOverdue { hidden_s } => {
            format!("still inconsistent {hidden_s:.1} s after its signature: watched again")
        }
        Evidence::Consistent { samples } => {
            format!("consistent again for {samples} samples")
        }
        Evidence::LostContact { silent_s } => {
            format!("lost contact for {silent_s:.1} s, the suspicion dropped")
        }
    };
    format!(
        "{} → {}: {} → {} ({why})",
        r.name(t.observer),
        r.name(t.subject),
        t.from.as_str(),
        t.to.as_str()
    )
}

pub(crate) fn draw(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    let a = input.analysis;
    let mut pairs: Vec<(RobotId, RobotId)> = a
        .transitions
        .iter()
        .map(|t| (t.observer, t.subject))
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    for (i, j) in pairs {
        let mine: Vec<&Transition> = a
            .transitions
            .iter()
            .filter(|t| (t.observer, t.subject) == (i, j))
            .collect();
        let t_s: Vec<f64> = mine.iter().map(|t| t.stamp).collect();
        out.columns(
            &format!("events/{}/{}", a.robots.name(i), a.robots.name(j)),
            &t_s,
            TextLog::update_fields()
                .with_many_text(mine.iter().map(|t| describe(input, t)))
                .with_many_level(mine.iter().map(|t| level(t.to)))
                .with_many_color(mine.iter().map(|t| palette::verdict(t.to)))
                .columns_of_unit_batches()?,
        )?;
    }
    ground_truth(out, input)?;
    out.fixed(
        "report",
        &TextDocument::new(format!("```\n{}```", input.report.summary()))
            .with_media_type(rerun::MediaType::markdown()),
    )
}

fn ground_truth(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    let Some(g) = input.truth else {
        return Ok(());
    };
    let mut entries: Vec<(f64, String)> = Vec::new();
    for w in &g.attacks {
        let to = if w.receivers.is_empty() {
            String::new()
        } else {
            format!(" to {} only", w.receivers.join(", "))
        };
        entries.push((
            w.start_s,
            format!(
                "ground truth: {} attack on {}'s broadcasts{to} begins",
                w.kind, w.robot
            ),
        ));
        if let Some(end) = w.end_s {
            entries.push((
                end,
                format!("ground truth: {} attack on {} ends", w.kind, w.robot),
            ));
        }
    }
    for d in &g.discoveries {
        entries.push((
            d.t_s,
            format!(
                "ground truth: {} discovers {} and switches to the hidden model",
                d.robot, d.object
            ),
        ));
    }
    entries.sort_by(|x, y| x.0.total_cmp(&y.0));
    let t_s: Vec<f64> = entries.iter().map(|e| e.0).collect();
    out.columns(
        "events/ground_truth",
        &t_s,
        TextLog::update_fields()
            .with_many_text(entries.iter().map(|e| e.1.as_str()))
            .with_many_level(std::iter::repeat_n(TRUTH_LEVEL, entries.len()))
            .with_many_color(std::iter::repeat_n(palette::OFFSET, entries.len()))
            .columns_of_unit_batches()?,
    )
}
