//! "How to read this": the drawing's key, with the numbers in force, as a
//! document beside the event log.

use rerun::TextDocument;

use crate::{DrawInput, Out, VizError};

pub(crate) fn text(input: &DrawInput<'_>) -> String {
    let s = input.setup;
    let m = &s.mission;
    let (bp, sb) = (&s.bounds_plus, &s.switch_bounds);
    format!(
        "\
## Map (metres, y up)

- **Squares**: obstacles. **Red ✕**: the goal. **Orange disc**: the object, where it really is (ground truth).
- **Labelled discs**: each robot at its position *as broadcast and received*, coloured by its overall verdict:
  **green** trusted, **amber** suspect, **blue** hidden (recognised as following the hidden model),
  **red** compromised. The overall verdict is the report's rule (a majority of the robot's observers)
  applied at each instant, so the last frame matches the report's verdicts of its observers. A robot the
  model does not fit from the start heads the report panel as a *model misfit*: its colours show what its
  observers decided, which is not an accusation.
- **Trails**: the broadcast path so far, coloured the same way over time.
- **White dots**: true positions. **Magenta lines**: from the true position to the broadcast one; a spoofed
  broadcast shows as a growing line.
- **Arrows**: broadcast velocity ({velocity} s of travel).
- **Springs** (eq:control_edges, `j` in the broadcast `S_i`): each edge is the half on `i`'s side, so a
  spring both robots use is a full line. Colour: stretch `l_ij - l0_v` (`l0_v` = {l0} m), teal compressed,
  grey at rest, violet stretched.
- **Red half-lines**: observer `i` cut `j` (holds it suspect or compromised, `j` in `R_i`) while `j` is
  within `delta_c` = {dc} m.
- **Gold dots**: each observer's object estimate (eq:object_estimate).
- **Violet lines** (`map/links`): a link found tampered with, from its first tampered broadcast: from the
  receiver to where it was told the sender was (a violet disc). Copies of one broadcast that differ
  between receivers prove a man-in-the-middle on that link; the report's forensic view names them.
- Tab *Map with sensing and communication ranges*: `delta_r` = {dr} m (green), `delta_c` (blue).

## Detectors (entity `detectors/<observer>/<subject>`)

- `alarm_rate`: `A+` (bright) and `A-` (dark) per element, px cyan, py purple, vx olive, vy pink.
  **Red dots**: {bounds_name}: lower {lo:.4}, upper {hi:.4}; **grey dots**: `E[A]` = {ea:.4}
  (tau = {tau}, ell = {ell}).
- `test_variable`: `S+`, `S-` per element, red dots at `-tau`, `tau`.
- `switch_rate`: `H` while the sign-switch detector runs, red dots `Psi-` = {plo:.3}, `Psi+` = {phi:.3}.
- `verdict`, `consistency`: one lane per pair; the tab *All pairs* shows them all.
- `residual`: `r_ij` per element, when drawn with `--residuals`.

## Time

`mission_time`: seconds from the log's first message (the report's `t_s`); `log_time`: the log's own
clock; `step`: the replay step at dt = {dt} s.
",
        velocity = crate::map::VELOCITY_SECONDS,
        l0 = m.model.l0_v,
        dc = m.model.delta_c,
        dr = m.model.delta_r,
        lo = bp.lower,
        hi = bp.upper,
        ea = bp.expected,
        tau = m.detector.tau,
        ell = m.detector.ell,
        bounds_name = if s.bounds_source == "paper" {
            "Corollary 2's `Omega-`, `Omega+` (alpha per sample, normal approximation)".to_string()
        } else {
            format!(
                "the budget's quantiles of the exact MRE distribution ({} false isolations per pair-hour, not Corollary 2's `Omega`)",
                m.detector.false_isolations_per_hour
            )
        },
        plo = sb.lower,
        phi = sb.upper,
        dt = m.model.dt,
    )
}

pub(crate) fn draw(out: &mut Out<'_>, input: &DrawInput<'_>) -> Result<(), VizError> {
    out.fixed(
        "legend",
        &TextDocument::new(text(input)).with_media_type(rerun::MediaType::markdown()),
    )
}
