//! The mission file: `Mission::from_toml_str`, then every line of the input
//! as a `--set` override, then the TOML round trip.
//!
//! Checks: a parsed mission validates, and what it writes parses back to a
//! mission that writes the same text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use meshwatch_analyze::Mission;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut mission = match Mission::from_toml_str(text) {
        Ok(m) => m,
        Err(e) => {
            let _ = e.to_string();
            Mission::default()
        }
    };
    for line in text.lines().take(64) {
        let _ = mission.set(line);
    }
    mission
        .validate()
        .expect("from_toml_str and set only accept valid missions");
    let written = mission.to_toml_string();
    let back = Mission::from_toml_str(&written)
        .unwrap_or_else(|e| panic!("a written mission does not parse back: {e}\n{written}"));
    assert_eq!(
        back.to_toml_string(),
        written,
        "the TOML round trip changes the mission"
    );
});
