//! Every public recording of `../shared/realdata/` (PROVENANCE.md there):
//! rosbag2's own test bags from Dashing to Rolling, a Nav2 TurtleBot run,
//! file- and message-compressed bags, folders without `metadata.yaml`. They
//! are read where they lie, never copied into the project.
//!
//! The folder is `<project root>/../shared/realdata`, or `MESHWATCH_REALDATA`
//! when set (a checkout elsewhere). When it is absent (a user's clone has
//! no shared/) each test prints that it skipped and passes.
//!
//! Checked: every recording is described (from its summary and by a full
//! scan) or refused with a clear error whose chain repeats no segment, and
//! never panics; the counts and log-time spans match the raw storage as
//! independent readers counted them (issue 13's FINDINGS, table B); and the
//! figures the issue names.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::fixtures::assert_no_repeat;
use meshwatch_ingest::{
    describe_opts, open_many, open_with, DefinitionSource, DescribeOptions, Info, LogSource,
    Message, OpenOptions, ReadError,
};

fn realdata() -> Option<PathBuf> {
    let dir = match std::env::var_os("MESHWATCH_REALDATA") {
        Some(d) => PathBuf::from(d),
        None => crate::common::repo_root().join("../shared/realdata"),
    };
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipped: no public recordings at {} (set MESHWATCH_REALDATA to read them from elsewhere)",
            dir.display()
        );
        None
    }
}

/// Table B of issue 13's findings: the raw truth per recording (relative
/// path, messages, first and last log time in ns; 0 when it holds none),
/// counted by Python's `mcap` and sqlite3 readers.
const TABLE_B: &[(&str, u64, u64, u64)] = &[
    ("evo/nav2_turtlebot.mcap", 8197, 1778234353382747000, 1778234450738043000),
    ("rosbag2-master/rosbag2_tests/resources/mcap/cdr_test/cdr_test_0.mcap", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/mcap/wrong_rmw_test/wrong_rmw_test_0.mcap", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap", 12, 1697521953726475197, 1697521956226579212),
    ("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/only_topics.mcap", 7, 1697521620031724098, 1697521620038262023),
    ("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.mcap", 13, 1697522263121459207, 1697522264629347866),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_a/rewriter_a_0.mcap", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_b/rewriter_b_0.mcap", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files/multiple_files_0.mcap", 1324, 1616653333034080451, 1616653335680263369),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files/multiple_files_1.mcap", 1324, 1616653335682137991, 1616653338328104450),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files/multiple_files_2.mcap", 529, 1616653338330343018, 1616653339386193357),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/talker/talker.mcap", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag/wbag_0.mcap", 1246, 1000, 1408),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag/wbag_1.mcap", 1240, 1410, 1821),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag/wbag_2.mcap", 1240, 1821, 2232),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag/wbag_3.mcap", 1240, 2233, 2623),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag/wbag_4.mcap", 1108, 2623, 2998),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap", 10, 1699345836270074454, 1699345836340728398),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/cdr_test/cdr_test_0.mcap", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/wrong_rmw_test/wrong_rmw_test_0.mcap", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/rewriter_a/rewriter_a_0.mcap", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/rewriter_b/rewriter_b_0.mcap", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/test_bag_for_seek/test_bag_for_seek_0.mcap", 5, 1000000000, 1400000000),
    ("assembled/galactic_message_compression", 1127, 1604581357697556242, 1604581542133285933),
    ("assembled/galactic_multiple_files", 3177, 1616653333034080451, 1616653339386193357),
    ("evo/tf_example", 518, 1714741164111822142, 1714741215796545476),
    ("rosbag2-dashing/rosbag2_tests/resources/cdr_test", 7, 1537282604241440135, 1537282604397419946),
    ("rosbag2-dashing/rosbag2_tests/resources/wrong_rmw_test", 7, 1537282604241440135, 1537282604397419946),
    ("rosbag2-foxy/ros2bag/test/resources/empty_bag", 0, 0, 0),
    ("rosbag2-foxy/rosbag2_tests/resources/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-foxy/rosbag2_tests/resources/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-galactic/ros2bag/test/resources/empty_bag", 0, 0, 0),
    ("rosbag2-galactic/rosbag2_py/resources/talker", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-galactic/rosbag2_tests/resources/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/target_metadata/file_compression", 0, 0, 0),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/target_metadata/message_compression", 0, 0, 0),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/target_metadata/multiple_files", 0, 0, 0),
    ("rosbag2-galactic/rosbag2_tests/resources/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/mcap/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/mcap/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/sqlite3/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/sqlite3/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/ros2bag/test/resources/empty_bag", 0, 0, 0),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_a", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_b", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/talker", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag", 6074, 1000, 2998),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/convert_a", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/convert_b", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/talker", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag", 6074, 1000, 2998),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events", 10, 1699345836270074454, 1699345836340728398),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_tests/resources/mcap/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/bag_with_topics_and_service_events", 10, 1699345836023194036, 1699345836093827766),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/cdr_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/wrong_rmw_test", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/rewriter_a", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/rewriter_b", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/mcap/test_bag_for_seek", 5, 1000000000, 1400000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/rewriter_a", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/rewriter_b", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/test_bag_for_seek", 5, 1000000000, 1400000000),
    ("assembled/galactic_message_compression/message_compression_0.db3", 380, 1604581357697556242, 1604581417570143847),
    ("assembled/galactic_message_compression/message_compression_1.db3", 360, 1604581418072795967, 1604581477602266887),
    ("assembled/galactic_message_compression/message_compression_2.db3", 360, 1604581478102932667, 1604581537632341868),
    ("assembled/galactic_message_compression/message_compression_3.db3", 27, 1604581538133709023, 1604581542133285933),
    ("assembled/galactic_multiple_files/multiple_files_0.db3", 1324, 1616653333034080451, 1616653335680263369),
    ("assembled/galactic_multiple_files/multiple_files_1.db3", 1324, 1616653335682137991, 1616653338328104450),
    ("assembled/galactic_multiple_files/multiple_files_2.db3", 529, 1616653338330343018, 1616653339386193357),
    ("evo/tf_example/tf_example.db3", 518, 1714741164111822142, 1714741215796545476),
    ("rosbag2-dashing/rosbag2_tests/resources/cdr_test/cdr_test.db3", 7, 1537282604241440135, 1537282604397419946),
    ("rosbag2-dashing/rosbag2_tests/resources/cdr_test/test.db3", 7, 1537282604241440135, 1537282604397419946),
    ("rosbag2-dashing/rosbag2_tests/resources/wrong_rmw_test/wrong_rmw_test.db3", 7, 1537282604241440135, 1537282604397419946),
    ("rosbag2-foxy/ros2bag/test/resources/empty_bag/empty_bag_0.db3", 0, 0, 0),
    ("rosbag2-foxy/rosbag2_tests/resources/cdr_test/cdr_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-foxy/rosbag2_tests/resources/wrong_rmw_test/wrong_rmw_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-galactic/ros2bag/test/resources/empty_bag/empty_bag_0.db3", 0, 0, 0),
    ("rosbag2-galactic/rosbag2_py/resources/reindex_test_bags/multiple_files/multiple_files_0.db3", 1324, 1616653333034080451, 1616653335680263369),
    ("rosbag2-galactic/rosbag2_py/resources/reindex_test_bags/multiple_files/multiple_files_1.db3", 1324, 1616653335682137991, 1616653338328104450),
    ("rosbag2-galactic/rosbag2_py/resources/reindex_test_bags/multiple_files/multiple_files_2.db3", 529, 1616653338330343018, 1616653339386193357),
    ("rosbag2-galactic/rosbag2_py/resources/talker/talker.db3", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-galactic/rosbag2_tests/resources/cdr_test/cdr_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression/message_compression_0.db3", 380, 1604581357697556242, 1604581417570143847),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression/message_compression_1.db3", 360, 1604581418072795967, 1604581477602266887),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression/message_compression_2.db3", 360, 1604581478102932667, 1604581537632341868),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression/message_compression_3.db3", 27, 1604581538133709023, 1604581542133285933),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/multiple_files/multiple_files_0.db3", 1324, 1616653333034080451, 1616653335680263369),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/multiple_files/multiple_files_1.db3", 1324, 1616653335682137991, 1616653338328104450),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/multiple_files/multiple_files_2.db3", 529, 1616653338330343018, 1616653339386193357),
    ("rosbag2-galactic/rosbag2_tests/resources/wrong_rmw_test/wrong_rmw_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/sqlite3/cdr_test/cdr_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-master/rosbag2_tests/resources/sqlite3/wrong_rmw_test/wrong_rmw_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/ros2bag/test/resources/empty_bag/empty_bag_0.db3", 0, 0, 0),
    ("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.db3", 13, 1697522387465250790, 1697522388973342699),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/convert_a/rewriter_a_0.db3", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/convert_b/rewriter_b_0.db3", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files/multiple_files_0.db3", 1324, 1616653333034080451, 1616653335680263369),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files/multiple_files_1.db3", 1324, 1616653335682137991, 1616653338328104450),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files/multiple_files_2.db3", 529, 1616653338330343018, 1616653339386193357),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/talker/talker.db3", 20, 1585866235112411371, 1585866239643508139),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag/wbag_0.db3", 1246, 1000, 1408),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag/wbag_1.db3", 1240, 1410, 1821),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag/wbag_2.db3", 1240, 1821, 2232),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag/wbag_3.db3", 1240, 2233, 2623),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/wbag/wbag_4.db3", 1108, 2623, 2998),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/bag_with_topics_and_service_events/bag_with_topics_and_service_events.db3", 10, 1699345836023194036, 1699345836093827766),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/cdr_test/cdr_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_tests/resources/sqlite3/wrong_rmw_test/wrong_rmw_test_0.db3", 7, 1586406456763032325, 1586406456914169506),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/rewriter_a/rewriter_a_0.db3", 150, 0, 100000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/rewriter_b/rewriter_b_0.db3", 75, 0, 222000000),
    ("rosbag2-rolling/rosbag2_transport/test/resources/sqlite3/test_bag_for_seek/test_bag_for_seek_0.db3", 5, 1000000000, 1400000000),
    ("evo", 8197, 1778234353382747000, 1778234450738043000),
    ("rosbag2-galactic/rosbag2_py/resources/reindex_test_bags/multiple_files", 3177, 1616653333034080451, 1616653339386193357),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression", 1127, 1604581357697556242, 1604581542133285933),
    ("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/multiple_files", 3177, 1616653333034080451, 1616653339386193357),
    ("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags", 45, 1697521620031724098, 1697522388973342699),
    ("rosbag2-rolling/rosbag2_py/test/resources/mcap/reindex_test_bags/multiple_files", 3177, 1616653333034080451, 1616653339386193357),
    ("rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files", 3177, 1616653333034080451, 1616653339386193357),
];

/// Folders of separate recordings, not bags: refused, with the list.
const NOT_BAGS: &[&str] = &["evo", "rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags"];

fn describe(path: &Path, scan: bool) -> Result<Info, ReadError> {
    describe_opts(&[path], &OpenOptions::default(), DescribeOptions { scan })
}

/// Every recording under `root`: `.mcap`, `.db3`, folders holding a
/// `metadata.yaml` or storage files.
fn recordings(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        let mut has_storage = dir.join("metadata.yaml").is_file();
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if matches!(p.extension().and_then(|x| x.to_str()), Some("mcap" | "db3")) {
                has_storage = true;
                out.push(p);
            }
        }
        if has_storage && dir != root {
            out.push(dir);
        }
    }
    out.sort();
    out
}

#[test]
fn every_recording_is_described_or_refused_clearly_and_counts_match_raw_storage() {
    let Some(root) = realdata() else { return };
    let truth: BTreeMap<&str, (u64, u64, u64)> =
        TABLE_B.iter().map(|&(p, n, s, e)| (p, (n, s, e))).collect();
    let all = recordings(&root);
    assert!(all.len() >= 119, "{} recordings found", all.len());
    let (mut described, mut refused, mut checked) = (0, 0, 0);
    for path in &all {
        let rel = path.strip_prefix(&root).unwrap().to_str().unwrap();
        let summary = describe(path, false);
        let scan = describe(path, true);
        match (&summary, &scan) {
            (Ok(s), Ok(c)) => {
                described += 1;
                assert_eq!(c.read, "scan", "{rel}");
                assert_eq!(s.message_count, c.message_count, "{rel}: summary vs scan");
                assert_eq!(
                    (s.start_ns, s.end_ns),
                    (c.start_ns, c.end_ns),
                    "{rel}: span"
                );
                let counts = |i: &Info| -> Vec<(String, u64)> {
                    i.topics.iter().map(|t| (t.name.clone(), t.count)).collect()
                };
                assert_eq!(counts(s), counts(c), "{rel}: per topic");
                assert!(
                    c.accounting.balances() || !c.losses.is_empty(),
                    "{rel}: {:?}",
                    c.accounting
                );
                if let Some(&(n, start, end)) = truth.get(rel) {
                    checked += 1;
                    assert_eq!(c.message_count, n, "{rel}: raw storage holds {n}");
                    if n > 0 {
                        assert_eq!(c.start_ns, Some(start), "{rel}: first log time");
                        assert_eq!(c.end_ns, Some(end), "{rel}: last log time");
                    }
                }
            }
            (Err(a), Err(b)) => {
                refused += 1;
                let text = assert_no_repeat(a);
                assert_eq!(text, assert_no_repeat(b), "{rel}");
                assert!(NOT_BAGS.contains(&rel), "{rel} refused: {text}");
                assert!(text.contains("give them as paths"), "{text}");
            }
            _ => panic!(
                "{rel}: summary {:?} but scan {:?}",
                summary.err(),
                scan.err()
            ),
        }
    }
    println!("{described} described, {refused} refused, {checked} checked against table B");
    assert_eq!(refused, NOT_BAGS.len());
    assert!(checked >= 117, "{checked}");
}

#[test]
fn the_figures_issue_13_names() {
    let Some(root) = realdata() else { return };
    // A Galactic bag compressed per message (zstd), metadata version 4 with
    // the bag's name prefixed to its file names.
    let bag = root.join("assembled/galactic_message_compression");
    for scan in [false, true] {
        let info = describe(&bag, scan).unwrap();
        assert_eq!(info.message_count, 1127, "scan {scan}");
        assert_eq!(
            info.files[0].compression.as_deref(),
            Some("zstd per message")
        );
        let counts: Vec<_> = info
            .topics
            .iter()
            .map(|t| (t.name.as_str(), t.count))
            .collect();
        assert_eq!(
            counts,
            [("/parameter_events", 0), ("/rosout", 758), ("/topic", 369)]
        );
        // metadata.yaml's starting_time and duration disagree with the files.
        assert_eq!(info.start_ns, Some(1604581357697556242));
        assert_eq!(info.end_ns, Some(1604581542133285933));
    }
    let s = describe(&bag, false).unwrap();
    assert_eq!(s.read, "summary");
    assert_eq!(s.sources.message_count, "metadata.yaml");
    assert!(
        s.sources.start.starts_with("storage files"),
        "{:?}",
        s.sources
    );
    assert!(
        s.notes.iter().any(|n| n.contains("starting_time")),
        "{:?}",
        s.notes
    );
    // Decoded too: rcl_interfaces/msg/Log and std_msgs/msg/String are
    // outside the log schema; dynamic decoding reads their payloads.
    let mut r = open_with(
        &bag,
        &OpenOptions {
            decode_other: true,
            msg_paths: vec![],
            ..OpenOptions::default()
        },
    )
    .unwrap();
    let n = r.by_ref().filter(|m| m.is_ok()).count() as u64;
    let skipped: u64 = r.skipped().iter().map(|s| s.count).sum();
    assert_eq!(n + skipped, 1127);
    assert!(
        r.skipped()
            .iter()
            .all(|s| !s.reason.contains("encapsulation")),
        "a zstd frame was taken as CDR: {:?}",
        r.skipped()
    );

    // The same files without metadata.yaml (galactic's originals), and each
    // .db3 alone: sniffed, read decompressed, with a warning.
    let plain =
        root.join("rosbag2-galactic/rosbag2_tests/resources/reindex_test_bags/message_compression");
    let info = describe(&plain, false).unwrap();
    assert_eq!(info.message_count, 1127);
    assert!(info
        .warnings
        .iter()
        .any(|w| w.message.contains("no metadata.yaml")));
    assert!(info
        .warnings
        .iter()
        .any(|w| w.message.contains("zstd frames")));
    let one = describe(&bag.join("message_compression_0.db3"), true).unwrap();
    assert_eq!(one.message_count, 380);
    assert_eq!(
        one.files[0].compression.as_deref(),
        Some("zstd per message, not declared")
    );
    assert!(
        one.warnings
            .iter()
            .any(|w| w.message.contains("zstd frames")),
        "{:?}",
        one.warnings
    );

    // A folder without metadata.yaml: its files in reindex order.
    for storage in ["sqlite3", "mcap"] {
        let dir = root.join(format!(
            "rosbag2-rolling/rosbag2_py/test/resources/{storage}/reindex_test_bags/multiple_files"
        ));
        for scan in [false, true] {
            let info = describe(&dir, scan).unwrap();
            assert_eq!(info.message_count, 3177, "{storage} scan {scan}");
            assert_eq!(info.start_ns, Some(1616653333034080451));
            assert_eq!(info.end_ns, Some(1616653339386193357));
            assert!(
                info.warnings
                    .iter()
                    .any(|w| w.message.starts_with("no metadata.yaml")),
                "{:?}",
                info.warnings
            );
        }
    }

    // The Nav2 TurtleBot run: /odom has no namespace.
    let nav2 = root.join("evo/nav2_turtlebot.mcap");
    let info = describe(&nav2, false).unwrap();
    assert_eq!(info.files[0].unnamespaced_schema_topics, ["/odom"]);
    assert!(info.robots.is_empty());
    let tb3 = LogSource::parse(&format!("tb3={}", nav2.display())).unwrap();
    for scan in [false, true] {
        let info =
            describe_opts(&[&tb3], &OpenOptions::default(), DescribeOptions { scan }).unwrap();
        assert_eq!(info.robots, ["tb3"]);
        assert_eq!(info.profile, Some("odometry"));
        assert_eq!(info.message_count, 8197);
        assert_eq!(info.start_ns, Some(1778234353382747000));
        assert!(
            (info.duration_s - 97.355296).abs() < 1e-6,
            "{}",
            info.duration_s
        );
        assert_eq!(info.files[0].robot.as_deref(), Some("tb3"));
        assert!(info.files[0].unnamespaced_schema_topics.is_empty());
        let odom = info.topics.iter().find(|t| t.name == "/tb3/odom").unwrap();
        assert_eq!(odom.count, 2639);
        assert!(
            info.topics.iter().any(|t| t.name == "/tf"),
            "other topics keep their names"
        );
    }
    let mut r = open_many(&[tb3], &OpenOptions::default()).unwrap();
    let odometry = r
        .by_ref()
        .filter(|m| matches!(&m.as_ref().unwrap().message, Message::Odometry(_)))
        .count();
    assert_eq!(odometry, 2639);
}

#[test]
fn where_nothing_decodes_the_span_comes_from_log_times_and_the_reason_is_given() {
    let Some(root) = realdata() else { return };
    for rel in [
        "rosbag2-rolling/rosbag2_tests/resources/mcap/wrong_rmw_test/wrong_rmw_test_0.mcap",
        "rosbag2-master/rosbag2_tests/resources/mcap/wrong_rmw_test",
        "rosbag2-dashing/rosbag2_tests/resources/wrong_rmw_test/wrong_rmw_test.db3",
    ] {
        for scan in [false, true] {
            let info = describe(&root.join(rel), scan).unwrap();
            assert_eq!(info.message_count, 7, "{rel}");
            assert!(info.start_ns.is_some(), "{rel} scan {scan}: no start");
            assert!((info.duration_s - 0.151137181).abs() < 1e-6 || rel.contains("dashing"));
            let why = info
                .undecodable
                .as_deref()
                .unwrap_or_else(|| panic!("{rel}: no reason"));
            assert!(
                why.contains("\"wrong_format\" is neither CDR nor ROS 1"),
                "{why}"
            );
            for t in info.topics.iter().filter(|t| t.count > 0) {
                assert_eq!(t.message_encoding, "wrong_format");
                assert!(t
                    .undecodable
                    .as_deref()
                    .unwrap()
                    .contains("meshwatch decodes `cdr` and `ros1`"));
            }
            // No "definition unusable" warnings for channels not decoded.
            assert!(
                info.warnings
                    .iter()
                    .all(|w| !w.message.contains("unusable")),
                "{:?}",
                info.warnings
            );
            assert_eq!(info.accounting.skipped, 7, "{rel} scan {scan}");
        }
    }
    // The sqlite twins say cdr in the .db3, wrong_format in metadata.yaml:
    // read as the .db3 says, with a warning.
    let info = describe(
        &root.join("rosbag2-rolling/rosbag2_tests/resources/sqlite3/wrong_rmw_test"),
        true,
    )
    .unwrap();
    assert_eq!(info.accounting.yielded, 7);
    assert!(
        info.warnings
            .iter()
            .any(|w| w.message.contains("wrong_format")),
        "{:?}",
        info.warnings
    );
}

#[test]
fn smaller_ones_empty_definitions_distros_service_events_and_refusals() {
    let Some(root) = realdata() else { return };
    // An empty embedded definition is an empty message, decoded as one.
    let a = root.join("rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_a/rewriter_a_0.mcap");
    let info = describe(&a, false).unwrap();
    let empty = info.topics.iter().find(|t| t.name == "a_empty").unwrap();
    assert_eq!(empty.definition, DefinitionSource::Embedded);
    // Its statistics say the first message is at 1 ms; the chunk index
    // (and the message) say 0.
    assert_eq!(info.start_ns, Some(0));
    assert!(
        info.notes.iter().any(|n| n.contains("statistics")),
        "{:?}",
        info.notes
    );
    let mut r = open_with(
        &a,
        &OpenOptions {
            decode_other: true,
            ..OpenOptions::default()
        },
    )
    .unwrap();
    assert_eq!(r.by_ref().filter(|m| m.is_ok()).count(), 150);
    assert!(r.skipped().is_empty(), "{:?}", r.skipped());

    // Distros: a folder as its .db3; "" is unknown.
    let cdr = root.join("rosbag2-rolling/rosbag2_tests/resources/sqlite3/cdr_test");
    let folder = describe(&cdr, false).unwrap();
    let file = describe(&cdr.join("cdr_test_0.db3"), false).unwrap();
    assert_eq!(folder.files[0].distro.as_deref(), Some("rolling"));
    assert_eq!(folder.files[0].distro, file.files[0].distro);
    let only = describe(
        &root.join("rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap"),
        false,
    )
    .unwrap();
    assert_eq!(only.files[0].distro.as_deref(), Some("rolling"));
    let blank = describe(
        &root.join(
            "rosbag2-rolling/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events",
        ),
        false,
    )
    .unwrap();
    assert_eq!(blank.files[0].distro, None);
    let text = meshwatch_ingest::render(&blank);
    assert!(text.contains("distro unknown"), "{text}");
    assert!(!text.contains("distro )"), "{text}");

    // Service events whose definition is the .srv text decode as events.
    for rel in [
        "rosbag2-rolling/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap",
        "rosbag2-rolling/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events",
        "rosbag2-rolling/rosbag2_tests/resources/sqlite3/bag_with_topics_and_service_events",
    ] {
        let opts = OpenOptions {
            decode_other: true,
            ..OpenOptions::default()
        };
        let mut r = open_with(root.join(rel), &opts).unwrap();
        assert!(
            r.warnings().iter().all(|w| !w.message.contains("unusable")),
            "{rel}: {:?}",
            r.warnings()
        );
        let mut events = 0;
        for m in r.by_ref() {
            if let Message::Value { type_name, value } = m.unwrap().message {
                if type_name.ends_with("_Event") {
                    events += 1;
                    assert!(
                        value.field("info").is_some() && value.field("request").is_some(),
                        "{value:?}"
                    );
                }
            }
        }
        assert!(events >= 8, "{rel}: {events} events");
        assert!(r.skipped().is_empty(), "{rel}: {:?}", r.skipped());
    }

    // A metadata.yaml given as the recording: give its folder.
    let yaml = root.join("rosbag2-rolling/rosbag2_tests/resources/mcap/cdr_test/metadata.yaml");
    let e = describe(&yaml, false).unwrap_err();
    assert!(matches!(e, ReadError::MetadataYamlPath { .. }), "{e}");
    assert!(assert_no_repeat(&e).contains("give the bag's directory"));
    // Folders that hold no storage file: what they hold, and what to do.
    let e = describe(&root.join("evo"), false).unwrap_err();
    let text = assert_no_repeat(&e);
    assert!(
        text.contains("nav2_turtlebot.mcap") && text.contains("tf_example/"),
        "{text}"
    );
}

#[test]
fn inputs_carry_the_size_and_sha256_sha256sum_gives() {
    let Some(root) = realdata() else { return };
    for rel in [
        "evo/nav2_turtlebot.mcap",
        "assembled/galactic_message_compression",
        "rosbag2-rolling/rosbag2_py/test/resources/mcap/wbag",
        "rosbag2-rolling/rosbag2_py/test/resources/sqlite3/reindex_test_bags/multiple_files",
        "rosbag2-rolling/rosbag2_py/test/resources/mcap/convert_a/rewriter_a_0.mcap",
    ] {
        let mut r = open_with(root.join(rel), &OpenOptions::default()).unwrap();
        // metadata.yaml is read (and hashed) whole when the bag is opened;
        // storage files as their messages are read.
        assert!(
            r.inputs()
                .iter()
                .filter(|i| i.role != "metadata.yaml")
                .all(|i| i.sha256.is_none()),
            "{rel}: complete before reading"
        );
        for m in r.by_ref() {
            m.unwrap();
        }
        let inputs = r.inputs();
        assert!(!inputs.is_empty());
        for i in &inputs {
            let out = std::process::Command::new("sha256sum")
                .arg(&i.path)
                .output()
                .unwrap();
            let expect = String::from_utf8(out.stdout).unwrap();
            let expect = expect.split_whitespace().next().unwrap();
            assert_eq!(i.sha256.as_deref(), Some(expect), "{}", i.path.display());
            assert_eq!(i.bytes, std::fs::metadata(&i.path).unwrap().len());
        }
    }
}
