//! The links found tampered with (the report's forensic view): from its
//! first tampered broadcast on, each link is a line in its own colour from
//! the receiver to where it was told the sender was, and a point there.
//! Drawn at the end, every half second of the link's tampered broadcasts
//! (`LinkSample`); the latest holds between them.

use rerun::{LineStrips2D, Points2D};

use crate::palette;
use crate::{DrawInput, Out, VizError};

/// `map/links/<sender>_to_<receiver>` (an entity path takes no `>`).
fn link_path(sender: &str, receiver: &str) -> String {
    format!("map/links/{sender}_to_{receiver}")
}

pub(super) fn draw(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    let a = input.analysis;
    let Some(f) = &a.forensic else {
        return Ok(());
    };
    for link in &f.links.links {
        let sender = a.robots.name(link.sender);
        let receiver = a.robots.name(link.receiver);
        let path = link_path(sender, receiver);
        let samples: Vec<_> = link.path.iter().filter(|s| s.receiver.is_some()).collect();
        if samples.is_empty() {
            continue;
        }
        let label = format!("{sender} as {receiver} was told");
        out.fixed(
            &path,
            &LineStrips2D::update_fields()
                .with_radii([0.05])
                .with_colors([palette::TAMPERED])
                .with_draw_order(46.0),
        )?;
        out.fixed(
            &format!("{path}/told"),
            &Points2D::update_fields()
                .with_radii([0.15])
                .with_colors([palette::TAMPERED])
                .with_labels([label])
                .with_show_labels(false)
                .with_draw_order(47.0),
        )?;
        let t_s: Vec<f64> = samples.iter().map(|s| s.t_s).collect();
        let xy = |p: [f64; 2]| [p[0] as f32, p[1] as f32];
        out.columns(
            &path,
            &t_s,
            LineStrips2D::update_fields()
                .with_strips(samples.iter().map(|s| {
                    let r = s.receiver.expect("kept above");
                    vec![xy(r), xy(s.told)]
                }))
                .columns_of_unit_batches()?,
        )?;
        out.columns(
            &format!("{path}/told"),
            &t_s,
            Points2D::update_fields()
                .with_positions(samples.iter().map(|s| xy(s.told)))
                .columns_of_unit_batches()?,
        )?;
    }
    Ok(())
}
