//! A check run as JUnit XML, in the structure GitLab, Jenkins and GitHub's
//! test-report actions read (the common `junit-10.xsd` one): `testsuites`,
//! a `testsuite` per log, a `testcase` per expectation named as the file
//! states it, and a `failure` whose `message` is the first failure and
//! whose text is every one.

use std::fmt::Write;

use super::CheckRun;

pub(super) fn xml(run: &CheckRun) -> String {
    let (cases, failed) = run.counts();
    let total_s: f64 = run.logs.iter().map(|l| l.seconds).sum();
    let mut o = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        o,
        "<testsuites name=\"meshwatch check\" tests=\"{cases}\" failures=\"{failed}\" errors=\"0\" time=\"{total_s:.3}\">"
    );
    for log in &run.logs {
        let failed = log.cases.iter().filter(|c| !c.holds()).count();
        let _ = writeln!(
            o,
            "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failed}\" errors=\"0\" skipped=\"0\" time=\"{:.3}\">",
            escape(&log.log.to_string()),
            log.cases.len(),
            log.seconds
        );
        // A class name's dots are package separators to Jenkins: the log's
        // file stem, its dots made underscores.
        let class = log
            .log
            .path
            .file_stem()
            .map_or_else(|| log.log.to_string(), |s| s.to_string_lossy().into_owned())
            .replace('.', "_");
        for case in &log.cases {
            let name = escape(&case.expectation.stated());
            let class = escape(&class);
            match case.failures.first() {
                None => {
                    let _ = writeln!(o, "    <testcase name=\"{name}\" classname=\"{class}\"/>");
                }
                Some(first) => {
                    let _ = writeln!(o, "    <testcase name=\"{name}\" classname=\"{class}\">");
                    let _ = writeln!(
                        o,
                        "      <failure message=\"{}\" type=\"{}\">{}</failure>",
                        escape(first),
                        case.expectation.key(),
                        escape(&case.failures.join("\n"))
                    );
                    o.push_str("    </testcase>\n");
                }
            }
        }
        o.push_str("  </testsuite>\n");
    }
    o.push_str("</testsuites>\n");
    o
}

/// `text` as XML character data or an attribute value: the five markup
/// characters as entities, a line break in an attribute kept as one, and
/// the characters XML 1.0 forbids dropped.
fn escape(text: &str) -> String {
    let mut o = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            '\n' => o.push_str("&#10;"),
            '\t' | '\r' => o.push(c),
            c if (c as u32) < 0x20 || matches!(c, '\u{FFFE}' | '\u{FFFF}') => {}
            c => o.push(c),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markup_and_forbidden_characters_cannot_break_the_xml() {
        assert_eq!(
            escape("a<b & \"c\" 'd'>\u{1}\ne"),
            "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;&#10;e"
        );
    }
}
