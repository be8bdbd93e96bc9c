//! `describe` from the command line, without the rest of meshwatch (what
//! `meshwatch info` prints, from this crate alone):
//!
//! ```text
//! cargo run -p meshwatch-ingest --example info -- LOG... [--json]
//! ```

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let json = args.iter().any(|a| a == "--json");
    let paths: Vec<PathBuf> = args
        .iter()
        .filter(|a| *a != "--json")
        .map(PathBuf::from)
        .collect();
    let info = meshwatch_ingest::describe(&paths)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print!("{}", meshwatch_ingest::render(&info));
    }
    Ok(())
}
