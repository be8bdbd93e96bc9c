//! The short human summary `meshwatch analyze` prints, from a [`Report`].

use std::collections::BTreeSet;
use std::fmt::Write;

use super::Report;

impl Report {
    /// The short human summary `meshwatch analyze` prints.
    pub fn summary(&self) -> String {
        let mut o = String::new();
        let p = &self.parameters.computed;
        let _ = writeln!(
            o,
            "{} robots, {:.1} s, {} profile; tau {}, ell {}, bounds [{:.4}, {:.4}] ({}: {:.3} false isolations per pair-hour expected)",
            self.robots.len(),
            self.duration_s,
            self.profile,
            p.tau,
            p.ell,
            p.bounds_plus.lower,
            p.bounds_plus.upper,
            p.bounds_source,
            p.false_isolations_per_pair_hour
        );
        let _ = writeln!(o, "\nrobots:");
        let mut names: Vec<&String> = self.robots.keys().collect();
        names.sort_by(|a, b| crate::replay::natural_cmp(a, b));
        for n in names {
            let r = &self.robots[n];
            let mut line = format!("  {n:<10} {:<12}", r.verdict.as_str());
            if let Some(t) = r.first_isolation_s {
                let _ = write!(
                    line,
                    " isolated at {t:.1} s by {}",
                    r.isolated_by.join(", ")
                );
            }
            if !r.signature_seen_by.is_empty() {
                let _ = write!(
                    line,
                    "; signature seen by {}",
                    r.signature_seen_by.join(", ")
                );
            }
            let _ = writeln!(o, "{}", line.trim_end());
        }
        if !self.object_estimates.is_empty() {
            let errors: Vec<f64> = self
                .object_estimates
                .iter()
                .filter_map(|e| e.error_m)
                .collect();
            let _ = write!(o, "\nobject estimates: {}", self.object_estimates.len());
            if !errors.is_empty() {
                let mean = errors.iter().sum::<f64>() / errors.len() as f64;
                let max = errors.iter().cloned().fold(0.0, f64::max);
                let _ = write!(
                    o,
                    ", {mean:.2} m off the object on average, {max:.2} m at worst"
                );
            }
            let _ = writeln!(o, "; each observer's first:");
            let mut seen = BTreeSet::new();
            for e in &self.object_estimates {
                if seen.insert(e.observer.clone()) {
                    let _ = writeln!(
                        o,
                        "  {:<10} at {:6.1} s from {:<10} ({:.2}, {:.2})",
                        e.observer, e.t_s, e.source, e.x, e.y
                    );
                }
            }
        }
        if let Some(s) = &self.score {
            let _ = writeln!(
                o,
                "\nscore: attacked {:?}, detected {:?}, missed {:?}, false isolations {} ({:.3} per pair-hour)",
                s.attacked, s.detected, s.missed, s.false_isolations, s.false_isolations_per_pair_hour
            );
            for (robot, d) in &s.first_detection_delay_s {
                let _ = writeln!(
                    o,
                    "  {robot} first isolated {d:.1} s after its attack began"
                );
            }
        }
        if self.fidelity.compared > 0 {
            let _ = writeln!(
                o,
                "\non-board decisions: {} status messages compared, {} disagreements",
                self.fidelity.compared, self.fidelity.disagreements
            );
        }
        let skipped: u64 = self.messages.skipped.values().sum();
        let _ = writeln!(
            o,
            "\nmessages: {} read, {} used, {} skipped",
            self.messages.read, self.messages.used, skipped
        );
        for (reason, n) in &self.messages.skipped {
            let _ = writeln!(o, "  {n:>8}  {reason}");
        }
        o
    }
}
