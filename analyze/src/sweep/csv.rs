//! The sweep's table as CSV (`tune --out FILE.csv`, and the table `tune`
//! prints).

use super::Row;

/// The rows as CSV, one per setting, columns in a fixed order.
pub fn to_csv(rows: &[Row]) -> String {
    let keys: Vec<String> = rows
        .first()
        .map(|r| r.setting.keys().cloned().collect())
        .unwrap_or_default();
    let mut out = String::new();
    let mut header: Vec<String> = keys.clone();
    header.extend(
        [
            "logs",
            "scored_logs",
            "isolated",
            "attacked",
            "detected",
            "missed",
            "false_isolations",
            "honest_pair_hours",
            "false_isolations_per_pair_hour",
            "promised_per_pair_hour",
            "median_detection_delay_s",
            "worst_detection_delay_s",
            "time_outside_bounds",
            "signature_delay_s",
            "object_error_m",
            "pareto",
        ]
        .map(String::from),
    );
    out.push_str(&header.join(","));
    out.push('\n');
    let opt = |v: Option<f64>| {
        v.map_or(String::new(), |v| {
            if v.is_finite() {
                format!("{v:.4}")
            } else {
                "inf".into()
            }
        })
    };
    for r in rows {
        let mut cells: Vec<String> = keys.iter().map(|k| r.setting[k].clone()).collect();
        cells.extend([
            r.logs.to_string(),
            r.scored_logs.to_string(),
            r.isolated.to_string(),
            r.attacked.to_string(),
            r.detected.to_string(),
            r.missed.to_string(),
            r.false_isolations.to_string(),
            format!("{:.4}", r.honest_pair_hours),
            format!("{:.6}", r.false_isolations_per_pair_hour),
            format!("{:.6}", r.promised_per_pair_hour),
            opt(r.median_detection_delay_s),
            opt(r.worst_detection_delay_s),
            format!("{:.6}", r.time_outside_bounds),
            opt(r.signature_delay_s),
            opt(r.object_error_m),
            r.pareto.to_string(),
        ]);
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}
