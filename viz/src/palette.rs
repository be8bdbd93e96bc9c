//! Colours. Verdicts keep one colour everywhere (map, state lanes, events);
//! springs use a scale of their own so that they never read as a verdict.

use meshwatch_analyze::Verdict;
use rerun::datatypes::Rgba32;
use rerun::Color;

const fn rgba(r: u8, g: u8, b: u8, a: u8) -> Color {
    Color(Rgba32(u32::from_be_bytes([r, g, b, a])))
}

const fn rgb(r: u8, g: u8, b: u8) -> Color {
    rgba(r, g, b, 255)
}

pub(crate) fn verdict(v: Verdict) -> Color {
    match v {
        Verdict::Trusted => rgb(46, 160, 67),
        Verdict::Suspect => rgb(255, 176, 0),
        Verdict::Hidden => rgb(40, 120, 255),
        Verdict::Compromised => rgb(220, 38, 38),
    }
}

/// `c` with opacity `alpha`.
pub(crate) fn faded(c: Color, alpha: u8) -> Color {
    let [r, g, b, _] = c.0 .0.to_be_bytes();
    rgba(r, g, b, alpha)
}

/// Every verdict, in the order of the state lanes' legend.
pub(crate) const VERDICTS: [Verdict; 4] = [
    Verdict::Trusted,
    Verdict::Suspect,
    Verdict::Hidden,
    Verdict::Compromised,
];

/// Bounds (`Omega`, `Psi`, `tau`): the paper's red dashes, drawn dotted.
pub(crate) const BOUND: Color = rgb(230, 30, 30);
pub(crate) const EXPECTED: Color = rgb(150, 150, 150);
pub(crate) const OBSTACLE: Color = rgb(90, 90, 90);
pub(crate) const GOAL: Color = rgb(230, 30, 30);
pub(crate) const OBJECT: Color = rgb(255, 140, 0);
pub(crate) const ESTIMATE: Color = rgb(255, 215, 0);
pub(crate) const TRUTH: Color = rgb(235, 235, 235);
pub(crate) const OFFSET: Color = rgb(255, 60, 200);
pub(crate) const CUT: Color = rgb(200, 0, 0);
/// A link found tampered with (the forensic view): its own colour, in no
/// verdict's nor any robot's.
pub(crate) const TAMPERED: Color = rgb(190, 60, 255);
pub(crate) const SENSING: Color = rgba(60, 200, 90, 120);
pub(crate) const COMMUNICATION: Color = rgba(120, 150, 255, 90);

/// One colour per robot, where series of several robots share a plot (none
/// of them red, the colour of bounds).
pub(crate) fn robot(id: u16) -> Color {
    const CYCLE: [[u8; 3]; 8] = [
        [255, 140, 0],
        [40, 160, 255],
        [90, 200, 90],
        [200, 110, 255],
        [240, 200, 40],
        [0, 200, 190],
        [255, 120, 190],
        [170, 170, 170],
    ];
    let [r, g, b] = CYCLE[id as usize % CYCLE.len()];
    rgb(r, g, b)
}

/// Per residual element `[px, py, vx, vy]`: the `+` series in full colour,
/// the `-` series darker.
const ELEMENT: [[u8; 3]; 4] = [
    [0, 190, 210],
    [170, 110, 255],
    [190, 200, 40],
    [255, 120, 190],
];

pub(crate) fn element(q: usize, plus: bool) -> Color {
    let [r, g, b] = ELEMENT[q % 4];
    if plus {
        rgb(r, g, b)
    } else {
        let dim = |c: u8| (c as f32 * 0.55) as u8;
        rgb(dim(r), dim(g), dim(b))
    }
}

/// A spring's colour by its stretch `l_ij - l0_v` (m): teal when
/// compressed, light grey at rest, violet when stretched, saturating at
/// `full` metres either way.
pub(crate) fn stretch(stretch: f64, full: f64) -> Color {
    let x = (stretch / full.max(1e-9)).clamp(-1.0, 1.0);
    let rest = [200.0, 200.0, 200.0];
    let end = if x < 0.0 {
        [0.0, 170.0, 170.0]
    } else {
        [180.0, 60.0, 255.0]
    };
    let a = x.abs();
    let mix = |i: usize| (rest[i] + (end[i] - rest[i]) * a) as u8;
    rgb(mix(0), mix(1), mix(2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spring_at_rest_is_grey_and_saturates_past_full_stretch() {
        assert_eq!(stretch(0.0, 1.0), rgb(200, 200, 200));
        assert_eq!(stretch(5.0, 1.0), stretch(1.0, 1.0));
        assert_eq!(stretch(-5.0, 1.0), rgb(0, 170, 170));
    }
}
