//! Parts of the report as HTML tables, from their JSON form (the same
//! fields and names as `--report FILE.json`): an object is a table of its
//! fields, a list of objects a table with a row per item, a list of plain
//! values one comma-separated cell.

use std::fmt::Write as _;

use serde_json::Value;

use super::svg::esc;

/// `value` as HTML: a table for an object or a list of objects, text
/// otherwise.
pub(super) fn table(value: &Value) -> String {
    let mut out = String::new();
    render(&mut out, value, 0);
    out
}

fn scalar(v: &Value) -> String {
    match v {
        Value::Null => "–".to_string(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => match n.as_f64() {
            Some(f) if n.is_f64() => {
                if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) {
                    format!("{f:.4e}")
                } else {
                    let s = format!("{f:.4}");
                    s.trim_end_matches('0').trim_end_matches('.').to_string()
                }
            }
            _ => n.to_string(),
        },
        Value::String(s) => esc(s),
        Value::Array(_) | Value::Object(_) => String::new(),
    }
}

fn is_plain(v: &Value) -> bool {
    match v {
        Value::Array(items) => items.iter().all(|i| !i.is_array() && !i.is_object()),
        Value::Object(_) => false,
        _ => true,
    }
}

fn plain(v: &Value) -> String {
    match v {
        Value::Array(items) if items.is_empty() => "none".to_string(),
        Value::Array(items) => items.iter().map(scalar).collect::<Vec<_>>().join(", "),
        v => scalar(v),
    }
}

fn render(out: &mut String, value: &Value, depth: usize) {
    match value {
        Value::Object(fields) if fields.is_empty() => out.push_str("none"),
        Value::Object(fields) => {
            out.push_str(r#"<table class="kv">"#);
            for (k, v) in fields {
                let _ = write!(out, "<tr><th>{}</th><td>", esc(k));
                if is_plain(v) {
                    out.push_str(&plain(v));
                } else if depth < 6 {
                    render(out, v, depth + 1);
                }
                out.push_str("</td></tr>");
            }
            out.push_str("</table>");
        }
        Value::Array(items) if items.iter().all(Value::is_object) && !items.is_empty() => {
            let mut columns: Vec<&str> = Vec::new();
            for item in items {
                for k in item.as_object().into_iter().flat_map(|o| o.keys()) {
                    if !columns.contains(&k.as_str()) {
                        columns.push(k);
                    }
                }
            }
            out.push_str(r#"<table class="rows"><tr>"#);
            for c in &columns {
                let _ = write!(out, "<th>{}</th>", esc(c));
            }
            out.push_str("</tr>");
            for item in items {
                out.push_str("<tr>");
                for c in &columns {
                    out.push_str("<td>");
                    match item.get(c) {
                        None => {}
                        Some(v) if is_plain(v) => out.push_str(&plain(v)),
                        Some(v) if depth < 6 => render(out, v, depth + 1),
                        Some(_) => {}
                    }
                    out.push_str("</td>");
                }
                out.push_str("</tr>");
            }
            out.push_str("</table>");
        }
        Value::Array(items) if !is_plain(value) => {
            for v in items {
                render(out, v, depth + 1);
            }
        }
        v => out.push_str(&plain(v)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_object_is_a_table_of_its_fields_and_text_is_escaped() {
        let v = serde_json::json!({"rule": "same_step", "n": 3, "who": ["a<b", "c"], "rows": [{"x": 1.5}, {"x": 2, "y": true}]});
        let html = table(&v);
        assert!(html.contains("<th>rule</th><td>same_step</td>"), "{html}");
        assert!(html.contains("a&lt;b, c"), "{html}");
        assert!(html.contains("<th>x</th><th>y</th>"), "{html}");
    }
}
