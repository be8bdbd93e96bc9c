//! The short human summary `meshwatch analyze` prints, from a [`Report`].

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write;

use super::{Accusation, ForensicReport, Report, TimingReport};

impl Report {
    /// The short human summary `meshwatch analyze` prints. It leads with
    /// what makes the analysis doubtful (robots the model does not fit),
    /// and tells every accusation, not only the final verdicts.
    pub fn summary(&self) -> String {
        let mut o = String::new();
        let p = &self.parameters.computed;
        let t = &self.model_fit.timing;
        let _ = writeln!(
            o,
            "{} robot{}, {:.1} s, {} profile, timing {} ({}); tau {}, ell {}, bounds [{:.4}, {:.4}] ({}: {:.3} false isolations per pair-hour expected)",
            self.robots.len(),
            if self.robots.len() == 1 { "" } else { "s" },
            self.duration_s,
            self.profile,
            t.rule.as_str(),
            timing_note(t),
            p.tau,
            p.ell,
            p.bounds_plus.lower,
            p.bounds_plus.upper,
            bounds_name(p.bounds_source),
            p.false_isolations_per_pair_hour
        );
        if let Some(line) = self.noise.as_ref().and_then(noise_note) {
            let _ = writeln!(o, "{line}");
        }
        if let Some(f) = &self.frames {
            let tf: Vec<&str> = f
                .robots
                .iter()
                .filter(|(_, p)| p.by == "tf")
                .map(|(r, _)| r.as_str())
                .collect();
            let origin = f.robots.values().filter(|p| p.by == "odom_origin").count();
            let mut line = String::from("frames:");
            if let Some(w) = f.world.as_deref().filter(|_| !tf.is_empty()) {
                let _ = write!(line, " {} placed in {w} up the log's TF tree", tf.len());
            }
            if origin > 0 {
                let _ = write!(line, " {origin} by their odom_origin");
            }
            let _ = writeln!(o, "{line}");
        }
        if let Some(f) = &self.forensic {
            tampered_links_text(&mut o, f);
        }
        if let Some(why) = self.nothing_judged() {
            let _ = writeln!(o, "\nno pair judged: {why}");
        }
        for h in &self.hints {
            let _ = writeln!(o, "hint: {h}");
        }
        let fit = &self.model_fit;
        if !fit.misfit_robots.is_empty() {
            let _ = writeln!(
                o,
                "\nmodel misfit: {} (the model does not fit them from the start; what their observers decided is not an accusation)",
                fit.misfit_robots.join(", ")
            );
            for robot in &fit.misfit_robots {
                if let Some(pf) = fit.misfit_pairs.iter().find(|p| &p.subject == robot) {
                    let what: Vec<String> = pf.fit.misfits.iter().map(misfit_text).collect();
                    let _ = writeln!(
                        o,
                        "  {robot}: e.g. as {} saw it over its first {} residuals: {}",
                        pf.observer,
                        pf.fit.samples,
                        what.join("; ")
                    );
                }
            }
            for r in &fit.remedies {
                let _ = writeln!(o, "  to make it fit: {r}");
            }
        }
        if !fit.spread.is_empty() {
            let _ = writeln!(
                o,
                "\nresidual spread unlike the Kalman theory's of the noise in force (a finding: CUSIGN judges signs only):"
            );
            for f in &fit.spread {
                let levels = f.noise_levels.map_or(String::new(), |l| {
                    format!(
                        "; noise.process_std {:.4}, noise.measurement_std {:.4} would give it",
                        l.process_std, l.measurement_std
                    )
                });
                let _ = writeln!(
                    o,
                    "  {}: position {:.2}x, velocity {:.2}x{levels}",
                    f.robot, f.spread_ratio[0], f.spread_ratio[1]
                );
            }
        }
        let view = if self.forensic.is_some() {
            ", as the robots saw it (on board, each on its own copies)"
        } else {
            ""
        };
        if self.robots.is_empty() {
            let _ = writeln!(o, "\nrobots: none");
        } else {
            let _ = writeln!(o, "\nrobots{view}:");
        }
        let mut names: Vec<&String> = self.robots.keys().collect();
        names.sort_by(|a, b| crate::replay::natural_cmp(a, b));
        for n in names {
            let r = &self.robots[n];
            let mut line = format!("  {n:<10} {:<12}", r.verdict.as_str());
            let _ = write!(line, "{}", accusation_text(&r.accusations));
            if !r.signature_seen_by.is_empty() {
                let _ = write!(
                    line,
                    "; signature seen by {}",
                    r.signature_seen_by.join(", ")
                );
            }
            let _ = writeln!(o, "{}", line.trim_end());
        }
        if let Some(f) = &self.forensic {
            what_happened_text(&mut o, f, self);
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
                "\nscore ({}): attacked {:?}, detected {:?}, missed {:?}, false isolations {} ({:.3} per pair-hour)",
                if s.view == "forensic" { "what happened" } else { "as the robots saw it" },
                s.attacked.iter().chain(&s.link_attacked).collect::<Vec<_>>(),
                s.detected,
                s.missed,
                s.false_isolations,
                s.false_isolations_per_pair_hour
            );
            if s.truth == "witnessed" {
                let _ = writeln!(
                    o,
                    "  against the attacks motion capture witnessed (the log embeds no ground truth): a broadcast off its sender's true pose by more than {:.3} m",
                    self.witnessed.as_ref().and_then(|w| w.threshold_m).unwrap_or(f64::NAN)
                );
                for a in self.witnessed.iter().flat_map(|w| &w.attacks) {
                    let _ = writeln!(
                        o,
                        "  {} off its true pose from {:.1} s{}",
                        a.robot,
                        a.start_s,
                        a.end_s
                            .map_or_else(String::new, |e| format!(" to {e:.1} s"))
                    );
                }
            }
            if let Some(l) = s
                .links
                .as_ref()
                .filter(|l| !l.expected.is_empty() || !l.found.is_empty())
            {
                let _ = writeln!(
                    o,
                    "  links attacked {:?}, found {:?}, missed {:?}, found beyond them {:?}",
                    l.expected, l.found, l.missed, l.extra
                );
            }
            for (robot, d) in &s.first_detection_delay_s {
                let what = if s.link_attacked.contains(robot) {
                    "'s links first found tampered"
                } else {
                    " first isolated"
                };
                let _ = writeln!(o, "  {robot}{what} {d:.1} s after its attack began");
            }
        } else if let Some(note) = self.witnessed.as_ref().and_then(|w| w.note.as_deref()) {
            let _ = writeln!(
                o,
                "
no score: {note}"
            );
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
            // A warning loses no message: it has no count.
            let n = if *n == 0 {
                "-".to_string()
            } else {
                n.to_string()
            };
            let _ = writeln!(o, "  {n:>8}  {reason}");
        }
        // The reasons a user can act on, when they cost residuals.
        for (key, why) in [
            (
                "teammate_unplaced",
                "a teammate the log holds but could not place (above) may have been in range of the control",
            ),
            (
                "neighbor_record_missing",
                "a teammate broadcast the control used is not among the observer's records (the recorder lost it, or the observer never received it: a gap in what it heard of that teammate)",
            ),
        ] {
            if let Some(n) = self.messages.no_residual.get(key).filter(|n| **n > 0) {
                let _ = writeln!(o, "  no residual for {n} broadcasts: {why}");
            }
        }
        o
    }
}

/// The links found tampered with, first: direct evidence, no statistics.
fn tampered_links_text(o: &mut String, f: &ForensicReport) {
    if f.tampered_links.is_empty() {
        return;
    }
    let _ = writeln!(
        o,
        "\ntampered links: {} (copies of one broadcast that differ between its receivers: a man-in-the-middle on these links)",
        f.tampered_links.len()
    );
    for l in &f.tampered_links {
        let t = &l.found;
        let _ = writeln!(
            o,
            "  {:<22} {:6.1} s to {:6.1} s, {} broadcasts, up to {:.3} m and {:.3} m/s off{}",
            format!("{} -> {}", l.sender, l.receiver),
            t.first_s,
            t.last_s,
            t.broadcasts,
            t.max_position_m,
            t.max_velocity_mps,
            if t.changed_sets > 0 {
                format!(", {} with obstacles or neighbours changed", t.changed_sets)
            } else {
                String::new()
            }
        );
    }
}

/// The forensic view's verdicts, where they say more than the robots could.
fn what_happened_text(o: &mut String, f: &ForensicReport, r: &Report) {
    let inputs = if f.inputs_from_observer.is_empty() {
        String::new()
    } else {
        format!(
            "; {} from the observers' copies (no /<r>/received of theirs in the log)",
            f.inputs_from_observer.join(", ")
        )
    };
    if f.differs_from_on_board.is_empty() && f.tampered_links.is_empty() {
        let _ = writeln!(
            o,
            "\nwhat happened: the same verdicts, each robot judged on what it received ({} broadcasts compared across receivers, none differ{inputs})",
            f.broadcasts_compared
        );
        return;
    }
    let _ = writeln!(
        o,
        "\nwhat happened (each robot judged on what it received; {} broadcasts compared across receivers{inputs}):",
        f.broadcasts_compared
    );
    let mut names: Vec<&String> = f.robots.keys().collect();
    names.sort_by(|a, b| crate::replay::natural_cmp(a, b));
    for n in names {
        let v = &f.robots[n];
        let changed = if f.differs_from_on_board.contains(n) {
            let was = r.robots.get(n).map_or("-", |x| x.verdict.as_str());
            format!(" (on board: {was})")
        } else {
            String::new()
        };
        let by = if v.isolated_by.is_empty() {
            String::new()
        } else {
            format!(
                "; isolated by {} from {:.1} s",
                v.isolated_by.join(", "),
                v.first_isolation_s.unwrap_or(f64::NAN)
            )
        };
        let _ = writeln!(
            o,
            "  {n:<10} {:<15}{}{by}{changed}",
            v.verdict.as_str(),
            v.finding
        );
    }
    if f.broadcasts_disputed > 0 {
        let _ = writeln!(
            o,
            "  {} broadcasts disputed: their copies differ, with no odometry and no majority to say which is right",
            f.broadcasts_disputed
        );
    }
}

/// How the timing rule came to be.
fn timing_note(t: &TimingReport) -> String {
    match &t.fit {
        None if t.chosen_by == "default" => {
            "the default: the log had nothing to find it from".to_string()
        }
        None => "set by the mission".to_string(),
        Some(f) => {
            let own = f.candidates.iter().find(|c| c.rule == t.rule);
            // Rules that read the very same broadcasts here (the same step
            // and the latest before, when no stamps coincide) are twins of
            // the rule chosen, not rivals.
            let twin = |c: &&crate::probe::RuleFit| {
                own.is_some_and(|o| {
                    o.residuals == c.residuals
                        && o.sign_imbalance == c.sign_imbalance
                        && o.positive_share == c.positive_share
                })
            };
            let twins: Vec<&str> = f
                .candidates
                .iter()
                .filter(|c| c.rule != t.rule && twin(c))
                .map(|c| c.rule.as_str())
                .collect();
            let other = f
                .candidates
                .iter()
                .filter(|c| c.rule != t.rule && !twin(c) && c.sign_imbalance.is_finite())
                .min_by(|a, b| a.sign_imbalance.total_cmp(&b.sign_imbalance));
            let same = if twins.is_empty() {
                String::new()
            } else {
                format!(
                    ", where {} {} the same broadcasts",
                    twins.join(" and "),
                    if twins.len() == 1 { "reads" } else { "read" }
                )
            };
            match (f.decided, own, other) {
                (true, Some(own), Some(other)) => format!(
                    "found in the log{same}: sign imbalance {:.3}, against {:.3} for {}",
                    own.sign_imbalance,
                    other.sign_imbalance,
                    other.rule.as_str()
                ),
                (true, _, _) => format!("found in the log{same}"),
                (false, _, _) => "the log's opening did not settle it".to_string(),
            }
        }
    }
}

/// What the bounds in force are called: the paper's Omega only when they
/// are the paper's.
pub(crate) fn bounds_name(source: &str) -> &'static str {
    if source == "paper" {
        "Corollary 2's Omega"
    } else {
        "budget quantiles"
    }
}

/// One line on the noise levels when they are not simply the stated ones
/// (nor the defaults of a log with nothing to measure: no residual used them).
fn noise_note(n: &crate::noise::NoiseFit) -> Option<String> {
    let levels = |l: crate::noise::NoiseLevels| {
        format!(
            "process_std {:.4}, measurement_std {:.4}",
            l.process_std, l.measurement_std
        )
    };
    let off = n.stated_spread_ratio.map_or(String::new(), |r| {
        format!(
            "the log's residual spread is {:.2}x (position) and {:.2}x (velocity) what the stated levels predict",
            r[0], r[1]
        )
    });
    let stated = |k: usize| n.stated[k].map_or("auto".to_string(), |v| v.to_string());
    match (n.source, n.stated_fit) {
        ("measured", Some(false)) => Some(format!(
            "noise: {off}: stated process_std {}, measurement_std {} ({} process noise) do not fit, so the levels measured from the opening are used: {} (noise.when_misfit = \"stated\" keeps the stated ones)",
            stated(0),
            stated(1),
            n.process_model.as_str(),
            levels(n.used)
        )),
        ("measured", _) => Some(format!(
            "noise: measured from the opening over {} pairs: {}",
            n.pairs,
            levels(n.used)
        )),
        ("stated", Some(false)) => Some(format!(
            "noise: {off}; the stated levels are kept (noise.when_misfit = \"stated\")"
        )),
        _ => None,
    }
}

fn misfit_text(m: &crate::fit::Misfit) -> String {
    match m {
        crate::fit::Misfit::BiasedSigns {
            element,
            positive_share,
        } => {
            format!(
                "{element} residuals {:.0}% positive (fair: 50%)",
                100.0 * positive_share
            )
        }
        crate::fit::Misfit::DependentSigns {
            element,
            switch_share,
        } => format!(
            "{element} signs switch {:.0}% of the time (independent: 50%)",
            100.0 * switch_share
        ),
        crate::fit::Misfit::AlarmRate {
            element,
            alarm_ratio,
        } => format!("{element} CUSIGN alarms {alarm_ratio:.2}x E[A]"),
    }
}

/// The accusations of one robot, for its summary line.
fn accusation_text(acc: &[Accusation]) -> String {
    if acc.is_empty() {
        return String::new();
    }
    let one = |a: &Accusation| {
        let by = if a.by_compromised_observer {
            format!("{} (itself compromised)", a.observer)
        } else {
            a.observer.clone()
        };
        match a.to_s {
            Some(to) => format!("{by} from {:.1} s to {to:.1} s, cleared", a.from_s),
            None => format!("{by} from {:.1} s, {}", a.from_s, a.outcome),
        }
    };
    if acc.len() <= 4 {
        let parts: Vec<String> = acc.iter().map(one).collect();
        return format!(" accused by {}", parts.join("; "));
    }
    // Many observers: by outcome, with the first time of each.
    let mut by_outcome: BTreeMap<&str, Vec<&Accusation>> = BTreeMap::new();
    for a in acc {
        by_outcome.entry(a.outcome).or_default().push(a);
    }
    let parts: Vec<String> = by_outcome
        .iter()
        .map(|(outcome, list)| {
            let first = list.iter().map(|a| a.from_s).fold(f64::INFINITY, f64::min);
            let mut who: Vec<&str> = list.iter().map(|a| a.observer.as_str()).collect();
            who.dedup();
            format!("{} by {} from {first:.1} s", outcome, who.join(", "))
        })
        .collect();
    format!(" accused {} times: {}", acc.len(), parts.join("; "))
}
