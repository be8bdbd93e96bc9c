//! The ros2idl parser (as rosbag2 and MCAP embed `.idl` schemas) and the
//! resolution of every type it defines.
#![no_main]

use libfuzzer_sys::fuzz_target;
use meshwatch_ingest::parse_idl;
use meshwatch_ingest::MsgRegistry;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(specs) = parse_idl(text) else {
        return;
    };
    let registry = MsgRegistry::bundled();
    for spec in specs.iter().take(16) {
        if let Ok((layout, _)) = registry.resolve_schema(&spec.name, "ros2idl", data) {
            let mut payload = vec![0, 1, 0, 0];
            payload.resize(4 + layout.min_size.min(1 << 16), 0);
            let _ = meshwatch_ingest::decode_value(&layout, &payload);
        }
    }
});
