//! The ros2msg parser (`.msg` texts and the concatenated schemas MCAP and
//! rosbag2 embed), and the resolution of what it parsed.
//!
//! Input: the first line names the top-level type, the rest is the schema.
//! Checks, besides "no panic, no hang": a parsed definition printed back as
//! ros2msg parses to the same definition.
#![no_main]

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::{parse_msg, parse_msg_schema, ArrayKind, FieldType, MsgSpec};
use meshwatch_ingest::MsgRegistry;

/// A spec as ros2msg text (fields, then constants).
fn print(spec: &MsgSpec) -> String {
    let mut out = String::new();
    for f in &spec.fields {
        out.push_str(&format!("{} {}", f.ty, f.name));
        if let Some(d) = &f.default {
            out.push(' ');
            out.push_str(d);
        }
        out.push('\n');
    }
    for c in &spec.constants {
        let ty = FieldType {
            base: c.ty.clone(),
            array: ArrayKind::Single,
        };
        out.push_str(&format!("{ty} {}={}\n", c.name, c.value));
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (name, body) = text.split_once('\n').unwrap_or(("fuzz_pkg/msg/Top", text));
    let _ = parse_msg(name, body);
    if let Ok(specs) = parse_msg_schema(name, body) {
        for spec in &specs {
            let printed = print(spec);
            let again = parse_msg(&spec.name, &printed)
                .unwrap_or_else(|e| panic!("printed {spec:?} as {printed:?}, which fails: {e}"));
            assert_eq!(
                (&again.fields, &again.constants),
                (&spec.fields, &spec.constants),
                "printed as {printed:?}"
            );
        }
    }
    let registry = MsgRegistry::bundled();
    if let Ok((layout, _)) = registry.resolve_schema(name, "ros2msg", body.as_bytes()) {
        // A payload of zeros as long as the least the layout takes.
        let mut payload = vec![0, 1, 0, 0];
        payload.resize(4 + layout.min_size.min(1 << 16), 0);
        let _ = meshwatch_ingest::decode_value(&layout, &payload);
    }
});
