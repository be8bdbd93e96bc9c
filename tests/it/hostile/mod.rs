//! Hostile and broken inputs (issue 8): each case builds one bad recording,
//! runs `meshwatch analyze` on it under a 10 s timeout and an address-space
//! limit of 256 MiB beyond the binary's baseline, and checks what
//! `tests/it/hostile/manifest.json` says it must produce: the exit code (0 ok, 2
//! analysed but some input unusable, 1 failure) and the words its output
//! must contain (the file, topic, log time and field where they apply). No
//! case may panic (exit 101 or "panicked"), die of a signal (an abort on a
//! failed allocation, a stack overflow), run out of time or out of memory.
//!
//! Inputs are built at run time from a small simulated log (made once per
//! test run by `meshwatch simulate`), from `sample_logs/turtlebot_exp_n5.mcap`,
//! or byte by byte (`tests/it/mcap.rs`). A case the current code fails is
//! `#[ignore]`d with the reason; `cargo test --test it hostile -- --ignored`
//! runs them. The manifest's `status` says the same for each.

mod harness;
mod inputs;

use std::ffi::OsString;
use std::path::Path;

use meshwatch_analyze::Broadcast;
use meshwatch_ingest::{open, Format, Message, RosMessage};

use crate::common;
use crate::cut::{analyse, chunk_spans};
use crate::mcap;

use harness::{
    baseline_kib, check, manifest, run_with_limit, Built, Outcome, MEMORY_BEYOND_BASELINE,
};
use inputs::*;

// ================================================================== cases
// MCAP files cut off, as when a robot's battery dies mid-recording.

#[test]
fn mcap_cut_right_after_the_magic() {
    let dir = common::scratch("mcap_cut_right_after_the_magic");
    let path = file(&dir, "cut.mcap", &sample_bytes()[..8]);
    check("mcap_cut_right_after_the_magic", &Built::new(&dir, path));
}

#[test]
fn mcap_cut_inside_the_header_record() {
    let dir = common::scratch("mcap_cut_inside_the_header_record");
    let path = file(&dir, "cut.mcap", &sample_bytes()[..20]);
    check("mcap_cut_inside_the_header_record", &Built::new(&dir, path));
}

#[test]
fn mcap_cut_at_a_tenth() {
    check(
        "mcap_cut_at_a_tenth",
        &cut_sample("mcap_cut_at_a_tenth", 0.1),
    );
}

#[test]
fn mcap_cut_at_half() {
    check("mcap_cut_at_half", &cut_sample("mcap_cut_at_half", 0.5));
}

#[test]
fn mcap_cut_inside_the_summary() {
    check(
        "mcap_cut_inside_the_summary",
        &cut_sample("mcap_cut_inside_the_summary", 0.999),
    );
}

#[test]
fn mcap_unclosed_chunk() {
    // The recorder died while writing a chunk: its records stop mid-way
    // and nothing follows.
    let dir = common::scratch("mcap_unclosed_chunk");
    let records = good_records(T0, 20);
    let chunk = mcap::plain_chunk((T0, T0 + 2_000_000_000), &records);
    let text = meshwatch_ingest::schema_text(Broadcast::TYPE_NAME).expect("bundled");
    let mut f = mcap::start();
    f.extend(mcap::schema(
        1,
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    ));
    f.extend(mcap::channel(1, 1, "/robot1/received"));
    f.extend(mcap::channel(2, 1, "/robot2/received"));
    f.extend_from_slice(&chunk[..chunk.len() / 2]);
    let path = file(&dir, "unclosed.mcap", &f);
    check("mcap_unclosed_chunk", &Built::new(&dir, path));
}

#[test]
fn a_cut_log_is_analysed_in_the_profile_of_the_whole_log() {
    // A file cut before its summary declares its channels only inside its
    // chunks: the profile must not be chosen before they are read.
    let built = cut_sample("a_cut_log_is_analysed_in_the_profile_of_the_whole_log", 0.5);
    let outcome = check(
        "a_cut_log_is_analysed_in_the_profile_of_the_whole_log",
        &built,
    );
    let report = outcome.report.as_ref().expect("a report was written");
    assert_eq!(report["profile"], "received", "{}", report["messages"]);
}

// MCAP chunks that are corrupt: each is skipped, counted, the rest read.

/// The sample minus one chunk still gives most of its messages.
fn assert_rest_read(outcome: &Outcome) {
    let read = outcome.messages()["read"].as_u64().expect("messages.read");
    assert!(
        read > 20_000 && read < 28_000,
        "the chunks around the bad one are read: {read} of 28000 messages"
    );
}

#[test]
fn mcap_chunk_with_a_bad_crc() {
    let built = patch_third_chunk("mcap_chunk_with_a_bad_crc", |body| {
        body[mcap::chunk_body::CRC] ^= 0x5a;
    });
    assert_rest_read(&check("mcap_chunk_with_a_bad_crc", &built));
}

#[test]
fn mcap_chunk_with_bad_zstd_data() {
    let built = patch_third_chunk("mcap_chunk_with_bad_zstd_data", |body| {
        let start = mcap::chunk_body::records_start(body);
        let mid = start + (body.len() - start) / 2;
        for b in &mut body[mid..mid + 64] {
            *b ^= 0xff;
        }
    });
    assert_rest_read(&check("mcap_chunk_with_bad_zstd_data", &built));
}

#[test]
fn mcap_chunk_smaller_than_it_declares() {
    let built = patch_third_chunk("mcap_chunk_smaller_than_it_declares", |body| {
        let at = mcap::chunk_body::UNCOMPRESSED_SIZE;
        let n = u64::from_le_bytes(body[at..at + 8].try_into().expect("8 bytes"));
        body[at..at + 8].copy_from_slice(&(n + 1).to_le_bytes());
    });
    assert_rest_read(&check("mcap_chunk_smaller_than_it_declares", &built));
}

#[test]
fn mcap_chunk_declaring_a_petabyte() {
    let built = patch_third_chunk("mcap_chunk_declaring_a_petabyte", |body| {
        let at = mcap::chunk_body::UNCOMPRESSED_SIZE;
        body[at..at + 8].copy_from_slice(&(1u64 << 50).to_le_bytes());
    });
    assert_rest_read(&check("mcap_chunk_declaring_a_petabyte", &built));
}

#[test]
fn mcap_indexed_chunk_with_a_length_of_u64_max() {
    let case = "mcap_indexed_chunk_with_a_length_of_u64_max";
    let dir = common::scratch(case);
    let mut bytes = sample_bytes();
    let chunk = mcap::chunks(&bytes)[2];
    bytes[chunk.offset + 1..chunk.offset + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    let path = file(&dir, "patched.mcap", &bytes);
    assert_rest_read(&check(case, &Built::new(&dir, path)));
}

#[test]
fn mcap_zstd_bomb_at_the_default_cap() {
    // 64 KiB of zstd RLE blocks that expand to 256 MiB: one message record
    // on /robot1/received whose payload is zeros.
    let case = "mcap_zstd_bomb_at_the_default_cap";
    let dir = common::scratch(case);
    let size: u64 = 256 << 20;
    let head = mcap::message_head(1, 0, T0 + 1);
    let mut prefix = vec![mcap::op::MESSAGE];
    prefix.extend_from_slice(&(size - 9).to_le_bytes());
    prefix.extend_from_slice(&head);
    let zeros = size - prefix.len() as u64;
    let bomb = mcap::zstd_bomb(&prefix, zeros);
    let mut body = good_records(T0, 5);
    body.extend(mcap::chunk((T0 + 1, T0 + 1), size, 0, "zstd", &bomb));
    body.extend(good_records(T0 + 1_000_000_000, 5));
    let path = file(&dir, "bomb.mcap", &handmade(&body));
    check(case, &Built::new(&dir, path));
}

#[test]
fn mcap_overlapping_chunks_that_expand_beyond_the_budget() {
    // Four indexed chunks, 40 MiB each once decompressed (under the 64 MiB
    // cap of one chunk), all starting at the same time: a reader that
    // merges them all holds 160 MiB, past the 128 MiB cap of what it holds.
    let case = "mcap_overlapping_chunks_that_expand_beyond_the_budget";
    let dir = common::scratch(case);
    let size: u64 = 40 << 20;
    let mut f = mcap::start();
    let text = meshwatch_ingest::schema_text(Broadcast::TYPE_NAME).expect("bundled");
    f.extend(mcap::schema(
        1,
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    ));
    f.extend(mcap::channel(1, 1, "/robot1/received"));
    let mut indexes = Vec::new();
    for k in 0..4u64 {
        // Each chunk: a good broadcast at T0 + k, then a record of zeros
        // (opcode 0, an unknown record, skipped by readers) to the end.
        let good = mcap::message(
            1,
            k as u32,
            T0 + k,
            &encode(&broadcast(0, "robot2", "robot1")),
        );
        let mut prefix = good.clone();
        prefix.push(0x00);
        prefix.extend_from_slice(&(size - good.len() as u64 - 9).to_le_bytes());
        let bomb = mcap::zstd_bomb(&prefix, size - prefix.len() as u64);
        let record = mcap::chunk((T0, T0 + 10), size, 0, "zstd", &bomb);
        indexes.push(mcap::ChunkIndex {
            times: (T0, T0 + 10),
            offset: f.len() as u64,
            length: record.len() as u64,
            uncompressed_size: size,
        });
        f.extend(record);
    }
    let mut summary = Vec::new();
    summary.extend(mcap::schema(
        1,
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    ));
    summary.extend(mcap::channel(1, 1, "/robot1/received"));
    for i in &indexes {
        summary.extend(mcap::chunk_index(i));
    }
    let path = file(&dir, "overlapping.mcap", &mcap::finish(f, &summary));
    let outcome = check(case, &Built::new(&dir, path));
    assert_eq!(
        outcome.messages()["used"],
        4,
        "every chunk is read: {}",
        outcome.messages()
    );
}

#[test]
fn mcap_record_length_of_u64_max_without_summary() {
    // The magic, then a record that claims 2^64-1 bytes: 17 bytes in all.
    let case = "mcap_record_length_of_u64_max_without_summary";
    let dir = common::scratch(case);
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.push(mcap::op::HEADER);
    bytes.extend_from_slice(&u64::MAX.to_le_bytes());
    let path = file(&dir, "huge-record.mcap", &bytes);
    check(case, &Built::new(&dir, path));
}

#[test]
fn mcap_chunk_index_pointing_near_u64_max() {
    let case = "mcap_chunk_index_pointing_near_u64_max";
    let dir = common::scratch(case);
    let mut bytes = std::fs::read(base_mcap()).expect("the base log is there");
    let records = mcap::walk(&bytes);
    let index = records
        .iter()
        .find(|r| r.opcode == mcap::op::CHUNK_INDEX)
        .expect("the base log indexes its chunks");
    // chunk_start_offset follows the start and end times.
    let at = index.offset + 9 + 16;
    bytes[at..at + 8].copy_from_slice(&(u64::MAX - 7).to_le_bytes());
    // The footer's summary CRC (0: not checked), after two u64 offsets.
    let footer = records.last().expect("a footer");
    assert_eq!(footer.opcode, mcap::op::FOOTER);
    let crc = footer.offset + 9 + 16;
    bytes[crc..crc + 4].fill(0);
    let path = file(&dir, "bad-index.mcap", &bytes);
    check(case, &Built::new(&dir, path));
}

#[test]
fn mcap_channel_record_with_a_string_length_of_4_gib() {
    // A channel record of 8 bytes whose topic claims 0xFFFF_FFF0 bytes:
    // the length must be checked against the record before anything is
    // allocated.
    let case = "mcap_channel_record_with_a_string_length_of_4_gib";
    let dir = common::scratch(case);
    let mut channel = 9u16.to_le_bytes().to_vec();
    channel.extend_from_slice(&1u16.to_le_bytes());
    channel.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let mut body = mcap::record(mcap::op::CHANNEL, &channel);
    body.extend(good_records(T0, 5));
    let path = file(&dir, "huge-string.mcap", &handmade(&body));
    check(case, &Built::new(&dir, path));
}

#[test]
fn mcap_not_an_mcap_file() {
    let dir = common::scratch("mcap_not_an_mcap_file");
    let path = file(&dir, "noise.mcap", &[0x42; 4096]);
    check("mcap_not_an_mcap_file", &Built::new(&dir, path));
}

#[test]
fn mcap_empty_file() {
    let dir = common::scratch("mcap_empty_file");
    let path = file(&dir, "empty.mcap", &[]);
    check("mcap_empty_file", &Built::new(&dir, path));
}

#[test]
fn mcap_message_on_an_undeclared_channel() {
    let dir = common::scratch("mcap_message_on_an_undeclared_channel");
    let mut body = good_records(T0, 5);
    let t = T0 + 1_000_000_000 + 7;
    body.extend(mcap::message(
        99,
        0,
        t,
        &encode(&broadcast(1, "robot2", "robot1")),
    ));
    body.extend(good_records(T0 + 2_000_000_000, 5));
    let path = file(&dir, "undeclared.mcap", &handmade(&body));
    check(
        "mcap_message_on_an_undeclared_channel",
        &Built::new(&dir, path).var("log_time", t),
    );
}

#[test]
fn mcap_log_times_out_of_order_across_chunks() {
    // No summary, two chunks, the later one first: a linear read meets log
    // times that go back.
    let dir = common::scratch("mcap_log_times_out_of_order_across_chunks");
    let late = good_records(T0 + 5_000_000_000, 20);
    let early = good_records(T0, 20);
    let mut body = mcap::plain_chunk((T0 + 5_000_000_000, T0 + 7_000_000_000), &late);
    body.extend(mcap::plain_chunk((T0, T0 + 2_000_000_000), &early));
    let path = file(&dir, "reordered.mcap", &handmade(&body));
    let outcome = check(
        "mcap_log_times_out_of_order_across_chunks",
        &Built::new(&dir, path),
    );
    assert_eq!(outcome.messages()["read"], 80, "every message is read");
}

// Payloads that do not match their definition.

#[test]
fn cdr_string_with_a_length_of_u32_max() {
    let dir = common::scratch("cdr_string_with_a_length_of_u32_max");
    let mut p = vec![0, 1, 0, 0];
    p.extend_from_slice(&12i32.to_le_bytes());
    p.extend_from_slice(&0u32.to_le_bytes());
    p.extend_from_slice(&u32::MAX.to_le_bytes());
    p.extend_from_slice(b"world\0");
    let built = with_bad_broadcast(&dir, p).var("field", "header.frame_id");
    check("cdr_string_with_a_length_of_u32_max", &built);
}

#[test]
fn cdr_sequence_with_a_count_of_u32_max() {
    let dir = common::scratch("cdr_sequence_with_a_count_of_u32_max");
    let mut b = broadcast(2, "robot2", "robot1");
    b.obstacles.clear();
    b.neighbors.clear();
    let mut p = encode(&b);
    // The obstacles count is the 8 bytes before the (empty) neighbours.
    let at = p.len() - 8;
    p[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let built = with_bad_broadcast(&dir, p).var("field", "obstacles");
    check("cdr_sequence_with_a_count_of_u32_max", &built);
}

#[test]
fn cdr_payload_cut_inside_a_field() {
    let dir = common::scratch("cdr_payload_cut_inside_a_field");
    let p = encode(&broadcast(2, "robot2", "robot1"));
    // header 4, stamp 8, "world" 10, "robot2" 11, "robot1" 11, pad to 48:
    // position starts at 4 + 48.
    let built = with_bad_broadcast(&dir, p[..4 + 48 + 12].to_vec()).var("field", "position");
    check("cdr_payload_cut_inside_a_field", &built);
}

#[test]
fn cdr_bytes_left_over_after_the_message() {
    let dir = common::scratch("cdr_bytes_left_over_after_the_message");
    let mut p = encode(&broadcast(2, "robot2", "robot1"));
    p.extend_from_slice(&[0; 64]);
    check(
        "cdr_bytes_left_over_after_the_message",
        &with_bad_broadcast(&dir, p),
    );
}

#[test]
fn cdr_odometry_bytes_under_the_broadcast_type() {
    let dir = common::scratch("cdr_odometry_bytes_under_the_broadcast_type");
    let odom = base_log()
        .records
        .iter()
        .find_map(|(_, _, m)| match m {
            Message::Odometry(o) => Some(encode(&**o)),
            _ => None,
        })
        .expect("the base log has odometry");
    check(
        "cdr_odometry_bytes_under_the_broadcast_type",
        &with_bad_broadcast(&dir, odom),
    );
}

#[test]
fn cdr_unsupported_encapsulation() {
    let dir = common::scratch("cdr_unsupported_encapsulation");
    let mut p = encode(&broadcast(2, "robot2", "robot1"));
    p[1] = 0x0b; // PL_CDR2
    check(
        "cdr_unsupported_encapsulation",
        &with_bad_broadcast(&dir, p),
    );
}

// Definitions: unknown types, embedded definitions that differ, refer to
// themselves, or nest without end.

#[test]
fn unknown_message_type() {
    let dir = common::scratch("unknown_message_type");
    let built = handmade_typed(
        &dir,
        "/robot1/battery",
        "fleet_msgs/msg/Battery",
        "ros2msg",
        b"float32 volts\nuint8 cells\n",
    );
    check("unknown_message_type", &built);
}

#[test]
fn unknown_message_type_on_a_schema_topic() {
    let dir = common::scratch("unknown_message_type_on_a_schema_topic");
    let built = handmade_typed(
        &dir,
        "/robot3/received",
        "fleet_msgs/msg/Battery",
        "ros2msg",
        b"float32 volts\n",
    );
    check("unknown_message_type_on_a_schema_topic", &built);
}

#[test]
fn embedded_definition_differs_from_the_log_schema() {
    let dir = common::scratch("embedded_definition_differs_from_the_log_schema");
    let mut text = meshwatch_ingest::schema_text(Broadcast::TYPE_NAME).expect("bundled");
    text = text.replacen("string receiver", "string receiver\nfloat64 battery", 1);
    let built = handmade_typed(
        &dir,
        "/robot3/received",
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    );
    check("embedded_definition_differs_from_the_log_schema", &built);
}

#[test]
fn self_referential_definition() {
    let dir = common::scratch("self_referential_definition");
    let built = handmade_typed(
        &dir,
        "/robot1/tree",
        "tree_msgs/msg/Node",
        "ros2msg",
        b"string name\ntree_msgs/Node[] children\n",
    );
    check("self_referential_definition", &built);
}

#[test]
fn self_referential_definition_of_a_schema_type() {
    let dir = common::scratch("self_referential_definition_of_a_schema_type");
    let text = meshwatch_ingest::schema_text(Broadcast::TYPE_NAME)
        .expect("bundled")
        .replacen(
            "string receiver",
            "string receiver\nmeshwatch_msgs/Broadcast[] relayed",
            1,
        );
    let built = handmade_typed(
        &dir,
        "/robot3/received",
        Broadcast::TYPE_NAME,
        "ros2msg",
        text.as_bytes(),
    );
    check("self_referential_definition_of_a_schema_type", &built);
}

#[test]
fn definition_nested_ten_thousand_deep() {
    let dir = common::scratch("definition_nested_ten_thousand_deep");
    let built = handmade_typed(
        &dir,
        "/robot1/deep",
        "deep_pkg/msg/T0",
        "ros2msg",
        nested_msg_schema(10_000).as_bytes(),
    );
    check("definition_nested_ten_thousand_deep", &built);
}

#[test]
fn idl_modules_nested_a_hundred_thousand_deep() {
    let dir = common::scratch("idl_modules_nested_a_hundred_thousand_deep");
    let n = 100_000;
    let idl = format!(
        "{}struct T {{ int32 x; }};{}",
        "module m { ".repeat(n),
        "};".repeat(n)
    );
    let built = handmade_typed(&dir, "/robot1/idl", "m/msg/T", "ros2idl", idl.as_bytes());
    check("idl_modules_nested_a_hundred_thousand_deep", &built);
}

#[test]
fn idl_sequences_nested_a_hundred_thousand_deep() {
    let dir = common::scratch("idl_sequences_nested_a_hundred_thousand_deep");
    let n = 100_000;
    let idl = format!(
        "module p {{ module msg {{ struct T {{ {}int32{} x; }}; }}; }};",
        "sequence<".repeat(n),
        ">".repeat(n)
    );
    let built = handmade_typed(&dir, "/robot1/idl", "p/msg/T", "ros2idl", idl.as_bytes());
    check("idl_sequences_nested_a_hundred_thousand_deep", &built);
}

// What a field log has: duplicates, clocks that jump, silent robots, NaN.

#[test]
fn duplicated_messages() {
    let dir = common::scratch("duplicated_messages");
    let records: Vec<_> = base_log()
        .records
        .iter()
        .flat_map(|(topic, t, m)| {
            [
                (topic.clone(), *t, Out::Msg(m.clone())),
                (topic.clone(), *t, Out::Msg(m.clone())),
            ]
        })
        .collect();
    let path = dir.join("doubled.mcap");
    write_log(&path, Format::Mcap, records);
    let outcome = check("duplicated_messages", &Built::new(&dir, path));
    assert_eq!(
        outcome.messages()["read"].as_u64(),
        Some(2 * base_log().records.len() as u64),
        "every copy is read and accounted for"
    );
}

#[test]
fn header_stamps_go_backwards() {
    let dir = common::scratch("header_stamps_go_backwards");
    let start = base_log().start();
    let records = rewritten(|_, t, m| {
        let mut m = m.clone();
        if let Message::Broadcast(b) = &mut m {
            if b.sender == "robot3" && (4_000_000_000..6_000_000_000).contains(&(t - start)) {
                b.header.stamp.sec -= 3;
            }
        }
        Some((t, m))
    });
    let path = dir.join("backwards.mcap");
    write_log(&path, Format::Mcap, records);
    check("header_stamps_go_backwards", &Built::new(&dir, path));
}

#[test]
fn clock_jumps_ten_years_forward() {
    let dir = common::scratch("clock_jumps_ten_years_forward");
    let start = base_log().start();
    // Stamps are i32 seconds: ten years on from 2026 still fits.
    let jump_s: i32 = 10 * 365 * 24 * 3600;
    let records = rewritten(|_, t, m| {
        if t - start < 5_000_000_000 {
            return Some((t, m.clone()));
        }
        let mut m = m.clone();
        match &mut m {
            Message::Broadcast(b) => b.header.stamp.sec += jump_s,
            Message::Odometry(o) => o.header.stamp.sec += jump_s,
            Message::Pose(p) => p.header.stamp.sec += jump_s,
            Message::Status(s) => s.header.stamp.sec += jump_s,
            _ => {}
        }
        Some((t + jump_s as u64 * 1_000_000_000, m))
    });
    let path = dir.join("jump.mcap");
    write_log(&path, Format::Mcap, records);
    check("clock_jumps_ten_years_forward", &Built::new(&dir, path));
}

#[test]
fn extreme_timestamps() {
    let dir = common::scratch("extreme_timestamps");
    let mut records = rewritten(|_, t, m| Some((t, m.clone())));
    for (sec, t) in [(i32::MIN, 0), (i32::MAX, u64::MAX), (-1, 1)] {
        let b = broadcast(sec, "robot2", "robot1");
        records.push((
            "/robot1/received".into(),
            t,
            Out::Msg(Message::Broadcast(b)),
        ));
    }
    records.sort_by_key(|r| r.1);
    let path = dir.join("extreme.mcap");
    write_log(&path, Format::Mcap, records);
    check("extreme_timestamps", &Built::new(&dir, path));
}

#[test]
fn a_robot_goes_silent() {
    let dir = common::scratch("a_robot_goes_silent");
    let start = base_log().start();
    let records = rewritten(|topic, t, m| {
        let silent = t - start > 4_000_000_000;
        let from_robot3 = topic.starts_with("/robot3/")
            || matches!(m, Message::Broadcast(b) if b.sender == "robot3");
        (!(silent && from_robot3)).then(|| (t, m.clone()))
    });
    let path = dir.join("silent.mcap");
    write_log(&path, Format::Mcap, records);
    check("a_robot_goes_silent", &Built::new(&dir, path));
}

#[test]
fn nan_and_infinite_values_in_broadcasts() {
    let dir = common::scratch("nan_and_infinite_values_in_broadcasts");
    let start = base_log().start();
    let records = rewritten(|_, t, m| {
        let mut m = m.clone();
        if let Message::Broadcast(b) = &mut m {
            if b.sender == "robot2" && t - start > 3_000_000_000 {
                b.position[0] = f64::NAN;
                b.velocity[1] = f64::INFINITY;
                if let Some(o) = b.obstacles.first_mut() {
                    o[0] = f64::NEG_INFINITY;
                }
            }
        }
        Some((t, m))
    });
    let path = dir.join("nan.mcap");
    write_log(&path, Format::Mcap, records);
    check(
        "nan_and_infinite_values_in_broadcasts",
        &Built::new(&dir, path),
    );
}

#[test]
fn an_empty_log() {
    let dir = common::scratch("an_empty_log");
    let path = dir.join("empty.mcap");
    write_log(&path, Format::Mcap, Vec::new());
    check("an_empty_log", &Built::new(&dir, path));
}

// Missions a log embeds: the log decides how long the analysis takes.

#[test]
fn embedded_mission_is_not_toml() {
    check(
        "embedded_mission_is_not_toml",
        &with_mission("embedded_mission_is_not_toml", "[model\ndt = "),
    );
}

#[test]
fn embedded_mission_with_a_tiny_dt() {
    check(
        "embedded_mission_with_a_tiny_dt",
        &with_mission("embedded_mission_with_a_tiny_dt", "[model]\ndt = 1e-9\n"),
    );
}

#[test]
fn embedded_mission_with_a_huge_task_duration() {
    check(
        "embedded_mission_with_a_huge_task_duration",
        &with_mission(
            "embedded_mission_with_a_huge_task_duration",
            "[hidden]\ntask_duration = 1e12\n",
        ),
    );
}

#[test]
fn embedded_mission_with_a_huge_ell() {
    check(
        "embedded_mission_with_a_huge_ell",
        &with_mission(
            "embedded_mission_with_a_huge_ell",
            "[detector]\nell = 1e12\n[signature]\nell = 1e12\n",
        ),
    );
}

#[test]
fn embedded_mission_with_ell_of_one() {
    check(
        "embedded_mission_with_ell_of_one",
        &with_mission("embedded_mission_with_ell_of_one", "[detector]\nell = 1\n"),
    );
}

#[test]
fn embedded_mission_with_twenty_thousand_robots() {
    let mut mission = String::new();
    for i in 0..20_000 {
        mission.push_str(&format!("[robots.r{i}]\nodom_origin = [0.0, 0.0, 0.0]\n"));
    }
    check(
        "embedded_mission_with_twenty_thousand_robots",
        &with_mission("embedded_mission_with_twenty_thousand_robots", &mission),
    );
}

#[test]
fn embedded_ground_truth_is_not_json() {
    let case = "embedded_ground_truth_is_not_json";
    let dir = common::scratch(case);
    let mut metadata = base_log().metadata.clone();
    metadata
        .entry("meshwatch".into())
        .or_default()
        .insert("ground_truth".into(), "{\"attacks\": [".into());
    let path = dir.join("log.mcap");
    write_log_with(
        &path,
        Format::Mcap,
        &metadata,
        rewritten(|_, t, m| Some((t, m.clone()))),
    );
    check(case, &Built::new(&dir, path));
}

// rosbag2 bags: storage cut off, metadata.yaml that disagrees, missing pieces.

#[test]
fn rosbag2_db3_cut_in_half() {
    let dir = common::scratch("rosbag2_db3_cut_in_half");
    let bag = copy_bag(&dir);
    let db = bag.join("bag_0.db3");
    let bytes = std::fs::read(&db).expect("the db3 is there");
    std::fs::write(&db, &bytes[..bytes.len() / 2]).expect("scratch is writable");
    let built = Built::new(&dir, bag).var("file", db.display());
    check("rosbag2_db3_cut_in_half", &built);
}

#[test]
fn rosbag2_db3_alone_cut_at_three_quarters() {
    let dir = common::scratch("rosbag2_db3_alone_cut_at_three_quarters");
    let bytes = std::fs::read(base_bag().join("bag_0.db3")).expect("the db3 is there");
    let path = file(&dir, "alone.db3", &bytes[..bytes.len() * 3 / 4]);
    check(
        "rosbag2_db3_alone_cut_at_three_quarters",
        &Built::new(&dir, path),
    );
}

#[test]
fn rosbag2_db3_that_is_not_sqlite() {
    let dir = common::scratch("rosbag2_db3_that_is_not_sqlite");
    let bag = copy_bag(&dir);
    let db = bag.join("bag_0.db3");
    std::fs::write(&db, [0x42u8; 8192]).expect("scratch is writable");
    let built = Built::new(&dir, bag).var("file", db.display());
    check("rosbag2_db3_that_is_not_sqlite", &built);
}

#[test]
fn rosbag2_metadata_declares_more_messages_than_stored() {
    let dir = common::scratch("rosbag2_metadata_declares_more_messages_than_stored");
    let bag = copy_bag(&dir);
    let declared = edit_declared_count(&bag, |n| n + 100);
    let built = Built::new(&dir, bag).var("declared", declared);
    check(
        "rosbag2_metadata_declares_more_messages_than_stored",
        &built,
    );
}

#[test]
fn rosbag2_metadata_declares_fewer_messages_than_stored() {
    let dir = common::scratch("rosbag2_metadata_declares_fewer_messages_than_stored");
    let bag = copy_bag(&dir);
    let declared = edit_declared_count(&bag, |n| n / 2);
    let built = Built::new(&dir, bag).var("declared", declared);
    check(
        "rosbag2_metadata_declares_fewer_messages_than_stored",
        &built,
    );
}

#[test]
fn rosbag2_metadata_names_the_wrong_storage() {
    let dir = common::scratch("rosbag2_metadata_names_the_wrong_storage");
    let bag = copy_bag(&dir);
    let path = bag.join("metadata.yaml");
    let text = std::fs::read_to_string(&path).expect("metadata.yaml is there");
    std::fs::write(
        &path,
        text.replace("storage_identifier: sqlite3", "storage_identifier: mcap"),
    )
    .expect("scratch is writable");
    let built = Built::new(&dir, bag.clone()).var("file", bag.join("bag_0.db3").display());
    check("rosbag2_metadata_names_the_wrong_storage", &built);
}

#[test]
fn rosbag2_metadata_is_not_yaml() {
    let dir = common::scratch("rosbag2_metadata_is_not_yaml");
    let bag = copy_bag(&dir);
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information: [\n  {",
    )
    .expect("scratch is writable");
    check("rosbag2_metadata_is_not_yaml", &Built::new(&dir, bag));
}

#[test]
fn rosbag2_split_bag_reads_whole() {
    let dir = common::scratch("rosbag2_split_bag_reads_whole");
    let bag = split_bag(&dir);
    let outcome = check("rosbag2_split_bag_reads_whole", &Built::new(&dir, bag));
    assert_eq!(
        outcome.messages()["read"].as_u64(),
        Some(base_log().records.len() as u64),
        "both pieces are read"
    );
}

#[test]
fn rosbag2_split_bag_with_a_missing_piece() {
    let dir = common::scratch("rosbag2_split_bag_with_a_missing_piece");
    let bag = split_bag(&dir);
    std::fs::remove_file(bag.join("bag_1.db3")).expect("the second piece is there");
    check(
        "rosbag2_split_bag_with_a_missing_piece",
        &Built::new(&dir, bag),
    );
}

// Outputs.

#[test]
fn a_failed_run_keeps_the_earlier_report() {
    let dir = common::scratch("a_failed_run_keeps_the_earlier_report");
    let report = dir.join("report.json");
    std::fs::write(&report, "{\"earlier\": true}").expect("scratch is writable");
    let path = file(&dir, "noise.mcap", &[0x42; 100]);
    let built = Built::new(&dir, path);
    // `check` would remove the report first: run by hand.
    let args: Vec<OsString> = vec![
        "analyze".into(),
        built.input.clone().into(),
        "--report".into(),
        report.clone().into(),
    ];
    let outcome = run_with_limit(&dir, &args, baseline_kib() + (MEMORY_BEYOND_BASELINE >> 10));
    assert_eq!(outcome.code, Some(1), "stderr: {}", outcome.stderr);
    assert_eq!(
        std::fs::read_to_string(&report).expect("the report is still there"),
        "{\"earlier\": true}"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("scratch lists")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// Every case of the manifest has a test here, and every test a case.
#[test]
fn every_manifest_case_has_a_test() {
    let source = include_str!("mod.rs");
    let cases = manifest()["cases"].as_object().expect("cases is a map");
    for name in cases.keys() {
        assert!(
            source.contains(&format!("fn {name}()")),
            "manifest case {name} has no test function"
        );
        let status = cases[name]["status"].as_str().unwrap_or("");
        assert!(
            status == "passes" || status.starts_with("fails"),
            "case {name}: status is \"passes\" or \"fails: why\""
        );
    }
}

// ================================================================== accounting
// A cut sample log: used + skipped + lost in the cut = what the whole file
// holds.

/// Cuts of the sample: (name, offset, messages whose chunk lies wholly
/// before the offset). At a chunk boundary, and inside a chunk.
fn sample_cuts() -> Vec<(String, usize, u64)> {
    let (chunks, _) = chunk_spans(&sample_bytes());
    let total: u64 = chunks.iter().map(|c| c.messages).sum();
    assert_eq!(
        total, 28_000,
        "the sample's message indexes list every message"
    );
    let mut cuts = Vec::new();
    for k in [1, chunks.len() / 2, chunks.len() - 2] {
        let before: u64 = chunks[..k].iter().map(|c| c.messages).sum();
        cuts.push((format!("after-chunk-{k}"), chunks[k].start, before));
        let mid = (chunks[k].start + chunks[k].indexes_end) / 2;
        cuts.push((format!("inside-chunk-{k}"), mid, before));
    }
    cuts
}

#[test]
fn a_cut_sample_log_yields_every_message_that_survived_the_cut() {
    // The library's view: what the reader yields or skips is exactly what
    // the whole chunks before the cut hold; what it counts as lost never
    // exceeds what the cut took.
    let dir = common::scratch("a_cut_sample_log_yields_every_message");
    let bytes = sample_bytes();
    for (name, at, survived) in sample_cuts() {
        let path = file(&dir, &format!("{name}.mcap"), &bytes[..at]);
        let mut reader = open(&path).expect("a cut file opens");
        for r in &mut reader {
            r.expect("a cut file reads to its end without an error");
        }
        let a = reader.accounting();
        assert_eq!(
            a.yielded + a.skipped,
            survived,
            "{name}: used and skipped are the messages of the whole chunks: {a:?}"
        );
        assert!(
            a.lost <= 28_000 - survived,
            "{name}: more lost than the cut took: {a:?}"
        );
        assert!(
            a.lost_unknown || reader.losses().iter().any(|l| l.at_least),
            "{name}: the loss of the chunks after the cut is marked as unknown or a lower bound: {:?}",
            reader.losses()
        );
    }
}

/// The sample cut at `at`, analysed (see [`crate::cut`]): (used, skipped
/// but not lost, lost, whether `lost` is only a lower bound). Every loss
/// names the file.
fn analyse_cut(dir: &Path, name: &str, at: usize) -> (u64, u64, u64, bool) {
    let path = file(dir, &format!("{name}.mcap"), &sample_bytes()[..at]);
    let c = analyse(&path, &dir.join(format!("{name}.json")));
    let shown = path.display().to_string();
    for loss in &c.losses {
        assert!(
            loss.contains(&shown),
            "{name}: a loss names its file: {loss}"
        );
    }
    (c.used, c.skipped, c.lost, c.lost_is_bound)
}

#[test]
fn a_cut_sample_log_reports_every_message_that_survived_the_cut() {
    // The report's view: used + skipped (losses aside) = the messages of
    // the whole chunks before the cut.
    let dir = common::scratch("a_cut_sample_log_reports_every_message");
    for (name, at, survived) in sample_cuts() {
        let (used, skipped, _, _) = analyse_cut(&dir, &name, at);
        assert_eq!(
            used + skipped,
            survived,
            "{name}: used {used}, skipped {skipped}"
        );
    }
}

#[test]
fn a_cut_sample_log_report_adds_up_to_the_whole_file() {
    // used + skipped + lost = 28000 where the report says its loss count is
    // exact; where it gives a lower bound (the chunks after a cut are gone
    // with their count) the sum may only fall short, and a cut inside a
    // chunk loses at least that chunk's whole records.
    let dir = common::scratch("a_cut_sample_log_report_adds_up");
    let len = sample_bytes().len();
    let mut cuts = sample_cuts();
    cuts.push(("inside-the-summary".into(), len - 200, 28_000));
    for (name, at, survived) in cuts {
        let (used, skipped, lost, bound) = analyse_cut(&dir, &name, at);
        let sum = used + skipped + lost;
        if bound {
            assert!(sum <= 28_000, "{name}: {used} + {skipped} + {lost}");
            if name.starts_with("inside-chunk") {
                assert!(
                    sum > survived,
                    "{name}: the cut chunk's whole records count as lost"
                );
            }
        } else {
            assert_eq!(sum, 28_000, "{name}: {used} + {skipped} + {lost}");
        }
    }
}
