//! The dynamic CDR decoder against rosbags' serializer: every case of
//! tests/python/cdr_fixtures.py (alignment of float64 after a string, every
//! primitive, empty and nested sequences, fixed arrays, bool/byte/char,
//! trailing padding, bounded types, an empty message, Odometry), little- and
//! big-endian, decodes to exactly the value rosbags serialized.

use crate::common::*;
use meshwatch_ingest::decode_value;
use meshwatch_ingest::{DefinitionSource, MsgRegistry};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn dynamic_decoder_reads_what_rosbags_serializes_le_and_be() {
    let Some(python) = python() else { return };
    let fixtures = run_python_json(&python, "tests/python/cdr_fixtures.py", &[]);
    let cases = fixtures["cases"].as_array().unwrap();
    assert!(cases.len() >= 8);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let mut reg = MsgRegistry::bundled();
        for (ty, text) in case["defs"].as_object().unwrap() {
            reg.add_schema(
                ty,
                "ros2msg",
                text.as_str().unwrap(),
                DefinitionSource::User,
            )
            .unwrap();
        }
        reg.add_schema("std_msgs/msg/Empty", "ros2msg", "", DefinitionSource::User)
            .unwrap();
        let layout = reg.resolve(case["type"].as_str().unwrap()).unwrap();
        for endian in ["le", "be"] {
            let bytes = hex(case[endian].as_str().unwrap());
            let value =
                decode_value(&layout, &bytes).unwrap_or_else(|e| panic!("{name} ({endian}): {e}"));
            assert_eq!(
                serde_json::to_value(&value).unwrap(),
                case["value"],
                "{name} ({endian})"
            );
            // Every truncation is an error, never a panic.
            for cut in 0..bytes.len() {
                assert!(
                    decode_value(&layout, &bytes[..cut]).is_err(),
                    "{name} ({endian}) cut at {cut}"
                );
            }
        }
    }
}
