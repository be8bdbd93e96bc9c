//! `describe` from the command line, without the rest of meshwatch (what
//! `meshwatch info` prints, from this crate alone):
//!
//! ```text
//! cargo run -p meshwatch-ingest --example info -- LOG... [--json] [--scan] [--no-hash]
//! ```
//!
//! A LOG is a path or `NAME=PATH` ([`meshwatch_ingest::LogSource::parse`]).
//! Errors print as the CLI prints them: the whole chain, `{:#}` style.

use meshwatch_ingest::{describe_opts, DescribeOptions, LogSource, OpenOptions};

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let sources: Result<Vec<LogSource>, _> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(|a| LogSource::parse(a))
        .collect();
    let result = sources
        .map_err(|e| Box::new(e) as Box<dyn std::error::Error>)
        .and_then(|sources| {
            let options = OpenOptions {
                hash_inputs: !flag("--no-hash"),
                ..OpenOptions::default()
            };
            describe_opts(
                &sources,
                &options,
                DescribeOptions {
                    scan: flag("--scan"),
                },
            )
            .map_err(|e| Box::new(e) as Box<dyn std::error::Error>)
        });
    match result {
        Ok(info) => {
            if flag("--json") {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&info).expect("info serialises")
                );
            } else {
                print!("{}", meshwatch_ingest::render(&info));
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            let mut text = e.to_string();
            let mut source = e.source();
            while let Some(s) = source {
                text.push_str(&format!(": {s}"));
                source = s.source();
            }
            eprintln!("info: error: {text}");
            std::process::ExitCode::FAILURE
        }
    }
}
