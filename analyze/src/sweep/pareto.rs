//! The Pareto front of detection delay against false isolations, and the
//! order the table lists the settings in.

use super::Row;

/// Marks the rows on the Pareto front of (median detection delay, false
/// isolations per pair-hour), both to be small: a row is on the front when
/// no other row is at least as good in both and better in one. A row with
/// no attack to detect counts its delay as 0. A row with no scored log
/// (no ground truth in any of its logs) is never on the front and does not
/// push others off it: its zeros are not measurements.
fn mark_pareto(rows: &mut [Row]) {
    let key = |r: &Row| {
        (
            r.median_detection_delay_s.unwrap_or(0.0),
            r.false_isolations_per_pair_hour,
        )
    };
    let keys: Vec<(f64, f64)> = rows.iter().map(key).collect();
    let scored: Vec<bool> = rows.iter().map(|r| r.scored_logs > 0).collect();
    for (i, row) in rows.iter_mut().enumerate() {
        let (d, f) = keys[i];
        row.pareto = scored[i]
            && !keys.iter().enumerate().any(|(j, &(dj, fj))| {
                j != i && scored[j] && dj <= d && fj <= f && (dj < d || fj < f)
            });
    }
}

/// Marks the Pareto front (`mark_pareto`) and orders the rows for the
/// table: the front first, then scored rows before unscored, fewer missed
/// attacks, fewer false
/// isolations per pair-hour, a shorter median detection delay (a row with
/// no attack to detect counts its delay as 0). The sort is stable: rows
/// equal in all of these keep the grid's order.
pub fn rank(rows: &mut [Row]) {
    mark_pareto(rows);
    rows.sort_by(|a, b| {
        b.pareto
            .cmp(&a.pareto)
            .then((b.scored_logs > 0).cmp(&(a.scored_logs > 0)))
            .then(a.missed.cmp(&b.missed))
            .then(
                a.false_isolations_per_pair_hour
                    .total_cmp(&b.false_isolations_per_pair_hour),
            )
            .then(
                a.median_detection_delay_s
                    .unwrap_or(0.0)
                    .total_cmp(&b.median_detection_delay_s.unwrap_or(0.0)),
            )
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_of_a_hand_made_table() {
        // (median delay, false isolations per pair-hour):
        // A (2, 0.5) front; B (3, 0.1) front; C (3, 0.5) dominated by A and B;
        // D (1, 2.0) front; E (2, 0.5) ties A: neither dominates, both front;
        // F (5, 0.1) dominated by B; G (inf: missed, 0.0) front (nothing has
        // fewer false isolations).
        let table = [
            (Some(2.0), 0.5),
            (Some(3.0), 0.1),
            (Some(3.0), 0.5),
            (Some(1.0), 2.0),
            (Some(2.0), 0.5),
            (Some(5.0), 0.1),
            (Some(f64::INFINITY), 0.0),
        ];
        let mut rows: Vec<Row> = table
            .iter()
            .map(|&(d, f)| Row {
                scored_logs: 1,
                median_detection_delay_s: d,
                false_isolations_per_pair_hour: f,
                ..Row::default()
            })
            .collect();
        mark_pareto(&mut rows);
        let front: Vec<bool> = rows.iter().map(|r| r.pareto).collect();
        assert_eq!(front, [true, true, false, true, true, false, true]);
    }

    #[test]
    fn unscored_rows_are_off_the_front_and_dominate_nothing() {
        // An unscored row's zeros would dominate every scored row.
        let mut rows = vec![
            Row {
                scored_logs: 0,
                ..Row::default()
            },
            Row {
                scored_logs: 2,
                median_detection_delay_s: Some(4.0),
                false_isolations_per_pair_hour: 0.3,
                ..Row::default()
            },
        ];
        rank(&mut rows);
        assert_eq!(rows[0].scored_logs, 2);
        assert!(rows[0].pareto);
        assert!(!rows[1].pareto);
    }
}
