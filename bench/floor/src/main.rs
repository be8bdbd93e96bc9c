//! The floor of issue 7: stream an MCAP file through the `mcap` crate's
//! sans-io `LinearReader`, decompress every chunk and touch every message,
//! and do nothing else. Anything meshwatch does on top of this is its cost.
//!
//! Usage: `meshwatch-bench-floor FILE.mcap` prints `messages bytes`.

use std::io::Read;

use mcap::records::op;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: meshwatch-bench-floor FILE.mcap")?;
    let mut file = std::fs::File::open(&path)?;
    let mut reader = LinearReader::new();
    let (mut messages, mut bytes, mut sum) = (0u64, 0u64, 0u64);
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            LinearReadEvent::Record { data, opcode } => {
                if opcode == op::MESSAGE {
                    if let mcap::records::Record::Message { data, .. } =
                        mcap::parse_record(opcode, data)?
                    {
                        messages += 1;
                        bytes += data.len() as u64;
                        // Touch the payload so the decompression is not for nothing.
                        sum = sum.wrapping_add(data.first().copied().unwrap_or(0) as u64);
                    }
                }
            }
        }
    }
    println!("{messages} {bytes} {sum}");
    Ok(())
}
