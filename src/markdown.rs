//! Markdown for job summaries (`$GITHUB_STEP_SUMMARY`) and merge-request
//! comments: GitHub-flavoured tables whose cells cannot break the table,
//! and robots listed in their natural order.

use std::fmt::Write;

use meshwatch_analyze::RobotTable;

/// A table: a header row, then one row per call of [`Table::row`].
pub(crate) struct Table {
    head: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column headings.
    pub(crate) fn new(head: &[&str]) -> Self {
        Table {
            head: head.iter().map(|h| cell(h)).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row; each cell is escaped.
    pub(crate) fn row<S: AsRef<str>>(&mut self, cells: &[S]) {
        self.rows
            .push(cells.iter().map(|c| cell(c.as_ref())).collect());
    }

    /// No row was added.
    pub(crate) fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The table, a blank line after it.
    pub(crate) fn render(&self) -> String {
        let mut o = String::new();
        let line = |o: &mut String, cells: &[String]| {
            let _ = writeln!(o, "| {} |", cells.join(" | "));
        };
        line(&mut o, &self.head);
        let rule: Vec<String> = self.head.iter().map(|_| "---".to_string()).collect();
        line(&mut o, &rule);
        for r in &self.rows {
            line(&mut o, r);
        }
        o.push('\n');
        o
    }
}

/// `text` as one table cell: a `|` escaped, a line break made a space, and
/// `<` and `&` as entities, so that no name or message becomes markup.
pub(crate) fn cell(text: &str) -> String {
    let mut o = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '|' => o.push_str("\\|"),
            '\n' | '\r' => o.push(' '),
            '<' => o.push_str("&lt;"),
            '&' => o.push_str("&amp;"),
            c => o.push(c),
        }
    }
    o
}

/// A collapsed section (GitHub and GitLab render `<details>`): `summary`,
/// then `body` when opened.
pub(crate) fn details(summary: &str, body: &str) -> String {
    format!(
        "<details><summary>{}</summary>\n\n{body}</details>\n\n",
        cell(summary)
    )
}

/// `names` in their natural order (`robot2` before `robot10`), as the
/// printed summary lists robots.
pub(crate) fn natural_order<S: AsRef<str>>(names: &[S]) -> Vec<String> {
    RobotTable::new(names).names().to_vec()
}

/// A number as a report's reader wants it: at most three decimals, no
/// trailing zeros (`3.6000000000000014` is `3.6`).
pub(crate) fn num(x: f64) -> String {
    decimals(x, 3)
}

/// `x` to at most `places` decimals, without trailing zeros (nor `-0`).
pub(crate) fn decimals(x: f64, places: usize) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    let s = format!("{x:.places$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_cannot_break_its_table() {
        assert_eq!(cell("a|b\nc <d> & e"), "a\\|b c &lt;d> &amp; e");
        let mut t = Table::new(&["robot", "verdict"]);
        t.row(&["robot|1", "trusted"]);
        assert_eq!(
            t.render(),
            "| robot | verdict |\n| --- | --- |\n| robot\\|1 | trusted |\n\n"
        );
    }

    #[test]
    fn numbers_read_as_the_report_means_them() {
        assert_eq!(num(3.6000000000000014), "3.6");
        assert_eq!(num(4.0), "4");
        assert_eq!(num(-0.0001), "0");
        assert_eq!(num(0.48871), "0.489");
    }

    #[test]
    fn robots_come_in_natural_order() {
        assert_eq!(
            natural_order(&["robot10", "robot2", "robot1"]),
            ["robot1", "robot2", "robot10"]
        );
    }
}
