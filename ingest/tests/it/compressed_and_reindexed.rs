//! Synthetic bags for what issue 13 found in real ones, each checked
//! against the same log read plain: per-message zstd (declared, and not:
//! a `.db3` alone), whole-file zstd (`.db3.zstd`, `.mcap.zstd`), a folder
//! without `metadata.yaml` (numbered past 9, with gaps), `NAME=PATH`
//! sources; and the hostile cases: a zstd bomb in a row (declared size and
//! streamed), a file that decompresses past the cap, garbage after the zstd
//! magic. Also what rosbags writes compressed (`rosbags-convert
//! --compress zstd --compress-mode message|file`), through the Python peer.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::common::*;
use crate::fixtures::*;
use meshwatch_ingest::{
    describe, open, open_many, open_with, Format, InputFile, LogSource, LogWriter, Message,
    OpenOptions, ReadError, Record,
};
use rusqlite::{params, Connection};

fn records(path: &Path, options: &OpenOptions) -> Vec<(String, u64, Message)> {
    let mut r = open_with(path, options).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let all: Vec<_> = r
        .by_ref()
        .map(|m| {
            let m: Record = m.unwrap();
            (m.topic.to_string(), m.log_time_ns, m.message)
        })
        .collect();
    assert!(r.accounting().balances(), "{:?}", r.accounting());
    all
}

/// A sample bag (sqlite3 storage) and the path of its one `.db3`.
fn sample_bag(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch_path(name);
    write_sample_log(&dir, Format::Rosbag2Sqlite3);
    let db3 = dir.join(format!("{name}_0.db3"));
    assert!(db3.is_file());
    (dir, db3)
}

/// Sets fields of a bag's `metadata.yaml` (`rosbag2_bagfile_information`).
fn edit_metadata(dir: &Path, fields: &[(&str, serde_yaml::Value)]) {
    let path = dir.join("metadata.yaml");
    let mut doc: serde_yaml::Value =
        serde_yaml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let info = doc
        .get_mut("rosbag2_bagfile_information")
        .and_then(serde_yaml::Value::as_mapping_mut)
        .expect("a rosbag2 metadata.yaml");
    for (key, value) in fields {
        info.insert((*key).into(), value.clone());
    }
    std::fs::write(&path, serde_yaml::to_string(&doc).unwrap()).unwrap();
}

/// `compression_format: zstd` with `compression_mode: mode`.
fn zstd_mode(mode: &str) -> [(&'static str, serde_yaml::Value); 2] {
    [
        ("compression_format", "zstd".into()),
        ("compression_mode", mode.into()),
    ]
}

/// Replaces every payload of `db3` by `f(payload)`.
fn rewrite_payloads(db3: &Path, f: impl Fn(i64, &[u8]) -> Vec<u8>) {
    let conn = Connection::open(db3).unwrap();
    let rows: Vec<(i64, Vec<u8>)> = conn
        .prepare("SELECT id, data FROM messages")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(Result::unwrap)
        .collect();
    for (id, data) in rows {
        conn.execute(
            "UPDATE messages SET data = ?1 WHERE id = ?2",
            params![f(id, &data), id],
        )
        .unwrap();
    }
}

fn zstd_file(src: &Path, dst: &Path) {
    let data = std::fs::read(src).unwrap();
    std::fs::write(dst, zstd::bulk::compress(&data, 3).unwrap()).unwrap();
}

/// Temporary files meshwatch made for `name` that are still there.
fn leftover_temp_files(name: &str) -> Vec<PathBuf> {
    let prefix = format!("meshwatch-{}-", std::process::id());
    std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with(&prefix) && n.contains(name)
        })
        .collect()
}

#[test]
fn a_bag_compressed_per_message_reads_as_the_plain_one() {
    let (plain, _) = sample_bag("msgcomp_plain");
    let expect = records(&plain, &OpenOptions::default());
    assert_eq!(expect.len(), 4 * STEPS as usize);

    let (dir, db3) = sample_bag("msgcomp_bag");
    rewrite_payloads(&db3, |_, d| zstd::bulk::compress(d, 3).unwrap());
    // As the bare .db3 it is now, nothing declares it: sniffed, with a warning.
    let mut r = open(&db3).unwrap();
    assert!(
        r.warnings()
            .iter()
            .any(|w| w.message.contains("zstd frames")),
        "{:?}",
        r.warnings()
    );
    assert_eq!(
        r.compression().as_deref(),
        Some("zstd per message, not declared")
    );
    let got: Vec<_> = r.by_ref().map(|m| m.unwrap().message).collect();
    assert_eq!(got, expect.iter().map(|e| e.2.clone()).collect::<Vec<_>>());
    assert!(r.skipped().is_empty(), "{:?}", r.skipped());

    // Declared in metadata.yaml (upper case, as rosbag2 writes it).
    edit_metadata(&dir, &zstd_mode("MESSAGE"));
    let info = describe(&[&dir]).unwrap();
    assert_eq!(
        info.files[0].compression.as_deref(),
        Some("zstd per message")
    );
    assert_eq!(info.message_count, 4 * STEPS as u64);
    assert!(info.warnings.is_empty(), "{:?}", info.warnings);
    assert_eq!(records(&dir, &OpenOptions::default()), expect);
}

/// A frame header that declares 1 TiB, then an empty last block.
fn bomb_declaring_a_terabyte() -> Vec<u8> {
    let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, 0xE0];
    f.extend_from_slice(&(1u64 << 40).to_le_bytes());
    f.extend_from_slice(&[0x01, 0x00, 0x00]);
    f
}

/// 8 MiB of zeros streamed (no declared size): a few hundred bytes.
fn streamed_bomb() -> Vec<u8> {
    let mut enc = zstd::stream::write::Encoder::new(Vec::new(), 19).unwrap();
    enc.include_contentsize(false).unwrap();
    enc.write_all(&vec![0u8; 8 << 20]).unwrap();
    let f = enc.finish().unwrap();
    assert!(f.len() < 4096, "{}", f.len());
    f
}

#[test]
fn zstd_bombs_in_rows_are_skipped_at_the_cap_and_the_rest_is_read() {
    let (dir, db3) = sample_bag("msgcomp_bomb");
    let bombs = [bomb_declaring_a_terabyte(), streamed_bomb()];
    rewrite_payloads(&db3, |id, d| match id {
        3 => bombs[0].clone(),
        7 => bombs[1].clone(),
        // Garbage after the magic.
        11 => vec![0x28, 0xB5, 0x2F, 0xFD, 0xFF, 0xFF],
        _ => zstd::bulk::compress(d, 1).unwrap(),
    });
    edit_metadata(&dir, &zstd_mode("message"));
    let options = OpenOptions {
        max_chunk_bytes: 1 << 20,
        ..OpenOptions::default()
    };
    let mut r = open_with(&dir, &options).unwrap();
    let n = r.by_ref().inspect(|m| assert!(m.is_ok(), "{m:?}")).count();
    assert_eq!(n, 4 * STEPS as usize - 3);
    let mut reasons = std::collections::BTreeMap::new();
    for s in r.skipped() {
        *reasons.entry(s.reason.clone()).or_insert(0) += s.count;
    }
    assert_eq!(
        reasons.into_iter().collect::<Vec<_>>(),
        [
            ("zstd frame does not decompress".to_owned(), 1),
            ("zstd frame larger than the decompression cap".to_owned(), 2),
        ]
    );
    assert!(r.accounting().balances(), "{:?}", r.accounting());
}

#[test]
fn a_file_compressed_bag_is_decompressed_to_a_temporary_file_within_the_cap() {
    let (plain, _) = sample_bag("filecomp_plain");
    let expect = records(&plain, &OpenOptions::default());
    let (dir, db3) = sample_bag("filecomp_bag");
    let zst = db3.with_extension("db3.zstd");
    zstd_file(&db3, &zst);
    std::fs::remove_file(&db3).unwrap();
    // As Galactic wrote version 4: the bag's name prefixed.
    edit_metadata(&dir, &zstd_mode("FILE"));
    edit_metadata(
        &dir,
        &[
            ("version", 4.into()),
            (
                "relative_file_paths",
                vec!["filecomp_bag/filecomp_bag_0.db3.zstd"].into(),
            ),
            ("files", serde_yaml::Value::Sequence(Vec::new())),
        ],
    );
    {
        let mut r = open(&dir).unwrap();
        assert_eq!(r.compression().as_deref(), Some("zstd per file"));
        assert_eq!(leftover_temp_files("filecomp_bag_0.db3").len(), 1);
        let got: Vec<_> = r.by_ref().map(|m| m.unwrap().message).collect();
        assert_eq!(got, expect.iter().map(|e| e.2.clone()).collect::<Vec<_>>());
        // The input is the compressed file, hashed as it was decompressed.
        let inputs = r.inputs();
        let zin = inputs.iter().find(|i| i.path == zst).unwrap();
        assert_eq!(zin.role, "sqlite3 (zstd)");
        assert_eq!(
            zin.sha256.as_deref(),
            Some(sha256_hex(&std::fs::read(&zst).unwrap()).as_str())
        );
    }
    assert!(
        leftover_temp_files("filecomp_bag_0.db3").is_empty(),
        "removed on drop"
    );
    // Past the cap: refused, nothing left behind.
    let small = OpenOptions {
        max_decompressed_file_bytes: 4096,
        ..OpenOptions::default()
    };
    let e = open_with(&dir, &small).err().expect("over the cap");
    let text = e.to_string();
    assert!(matches!(e, ReadError::Decompression { .. }), "{text}");
    assert!(text.contains("more than the cap of 4096"), "{text}");
    assert!(leftover_temp_files("filecomp_bag_0.db3").is_empty());
    // The .db3.zstd given alone.
    let got: Vec<_> = records(&zst, &OpenOptions::default())
        .into_iter()
        .map(|e| e.2)
        .collect();
    assert_eq!(got, expect.iter().map(|e| e.2.clone()).collect::<Vec<_>>());
}

#[test]
fn an_mcap_zstd_given_alone_reads_as_the_mcap_and_garbage_is_refused() {
    let mcap = scratch_path("filecomp.mcap");
    write_sample_log(&mcap, Format::Mcap);
    let zst = scratch_path("filecomp.mcap.zstd");
    zstd_file(&mcap, &zst);
    assert_eq!(
        records(&zst, &OpenOptions::default()),
        records(&mcap, &OpenOptions::default())
    );
    let info = describe(&[&zst]).unwrap();
    assert_eq!(info.files[0].format, "mcap");
    assert_eq!(info.files[0].compression.as_deref(), Some("zstd per file"));
    assert_eq!(info.message_count, 4 * STEPS as u64);
    // A zstd frame of something else, and a broken one.
    let other = scratch_path("other.zstd");
    std::fs::write(&other, zstd::bulk::compress(b"hello, world", 3).unwrap()).unwrap();
    let e = open(&other).err().unwrap();
    assert!(
        e.to_string().contains("neither an MCAP file nor a sqlite3"),
        "{e}"
    );
    let broken = scratch_path("broken.mcap.zstd");
    std::fs::write(&broken, [0x28, 0xB5, 0x2F, 0xFD, 0xFF, 0x00, 0x01]).unwrap();
    let e = open(&broken).err().unwrap();
    assert!(matches!(e, ReadError::Decompression { .. }), "{e}");
}

/// A bag of odometry on /robot7/odom at log times `ts`.
fn odometry_db3(path: &Path, ts: std::ops::Range<u64>) {
    let dir = scratch_path(&format!(
        "{}_bag",
        path.file_stem().unwrap().to_string_lossy()
    ));
    let mut w = LogWriter::create(&dir, Format::Rosbag2Sqlite3).unwrap();
    for t in ts {
        w.write("/robot7/odom", t, &odometry(t as u32)).unwrap();
    }
    w.finish().unwrap();
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    std::fs::copy(dir.join(format!("{name}_0.db3")), path).unwrap();
}

#[test]
fn a_folder_without_metadata_reads_its_files_by_number_and_says_what_is_missing() {
    let dir = scratch_path("reindexed");
    std::fs::create_dir_all(&dir).unwrap();
    // _2 before _10 (by number, not name); 1 and 3..9 missing.
    odometry_db3(&dir.join("run_0.db3"), 100..105);
    odometry_db3(&dir.join("run_2.db3"), 200..205);
    odometry_db3(&dir.join("run_10.db3"), 300..305);
    std::fs::write(dir.join("notes.txt"), "not a recording").unwrap();
    let mut r = open(&dir).unwrap();
    let times: Vec<u64> = r.by_ref().map(|m| m.unwrap().log_time_ns).collect();
    assert_eq!(times.len(), 15);
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    let warnings: Vec<String> = r.warnings().into_iter().map(|w| w.message).collect();
    assert!(warnings[0].starts_with("no metadata.yaml"), "{warnings:?}");
    assert!(
        warnings[0].contains("run_0.db3, run_2.db3, run_10.db3"),
        "{warnings:?}"
    );
    assert!(
        warnings.iter().any(|w| w.contains("number 1 is missing")),
        "{warnings:?}"
    );
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("numbers 3 to 9 are missing")),
        "{warnings:?}"
    );
    assert!(r.accounting().balances(), "{:?}", r.accounting());
    let info = describe(&[&dir]).unwrap();
    assert_eq!(info.message_count, 15);
    assert_eq!(info.read, "summary");

    // Nothing to read: clear errors, the chain without repeats.
    let empty = scratch_path("reindexed_empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = open(&empty).err().unwrap();
    assert!(matches!(e, ReadError::NoStorageFiles { .. }));
    assert!(e.to_string().ends_with("it holds no recording"), "{e}");
    let loose = scratch_path("reindexed_loose");
    std::fs::create_dir_all(&loose).unwrap();
    write_sample_log(&loose.join("a.mcap"), Format::Mcap);
    let e = open(&loose).err().unwrap();
    assert!(
        e.to_string()
            .contains("it holds recordings: a.mcap; give them as paths"),
        "{e}"
    );
    // Mixed storages are refused too.
    odometry_db3(&loose.join("x_0.db3"), 1..2);
    std::fs::copy(loose.join("a.mcap"), loose.join("x_1.mcap")).unwrap();
    let e = open(&loose).err().unwrap();
    assert!(matches!(e, ReadError::MixedStorage { .. }), "{e}");
}

#[test]
fn name_equals_path_puts_a_robots_own_topics_under_its_name() {
    let mut paths = Vec::new();
    for (name, dy) in [("selfrec_a.mcap", 0.0), ("selfrec_b.mcap", 1.0)] {
        let p = scratch_path(name);
        let mut w = LogWriter::create(&p, Format::Mcap).unwrap();
        for k in 0..4u32 {
            let mut o = odometry(k);
            o.pose.position[1] += dy;
            w.write("/odom", 1_000 + k as u64, &o).unwrap();
            w.write("/robot9/odom", 1_000 + k as u64, &o).unwrap();
            w.write("/status", 1_001 + k as u64, &status(k)).unwrap();
        }
        w.finish().unwrap();
        paths.push(p);
    }
    let sources: Vec<LogSource> = ["tb1", "tb2"]
        .iter()
        .zip(&paths)
        .map(|(n, p)| LogSource::parse(&format!("{n}={}", p.display())).unwrap())
        .collect();
    let r = open_many(&sources, &OpenOptions::default()).unwrap();
    let topics: Vec<&str> = r.topics().iter().map(|t| t.topic.as_str()).collect();
    assert_eq!(
        topics,
        [
            "/robot9/odom",
            "/tb1/odom",
            "/tb1/status",
            "/tb2/odom",
            "/tb2/status"
        ]
    );
    let seen: std::collections::BTreeSet<String> =
        r.map(|m| m.unwrap().topic.to_string()).collect();
    assert!(seen.contains("/tb1/odom") && seen.contains("/tb2/odom") && !seen.contains("/odom"));
    let info = describe(&sources).unwrap();
    assert_eq!(info.robots, ["robot9", "tb1", "tb2"]);
    assert_eq!(info.profile, Some("odometry"));
    assert!(info
        .files
        .iter()
        .all(|f| f.unnamespaced_schema_topics.is_empty()));
    let plain = describe(&paths[..1]).unwrap();
    assert_eq!(
        plain.files[0].unnamespaced_schema_topics,
        ["/odom", "/status"]
    );
    // A path with '=' in it is still a path.
    let odd = scratch_path("tb1=odd.mcap");
    std::fs::copy(&paths[0], &odd).unwrap();
    let s = LogSource::parse(odd.to_str().unwrap()).unwrap();
    assert_eq!(s.robot, None);
    assert_eq!(describe(&[s]).unwrap().message_count, 12);
}

#[test]
fn error_chains_say_each_thing_once() {
    // A missing path (was: the OS error twice).
    let e = open("/nonexistent/x.mcap").err().unwrap();
    let t = assert_no_repeat(&e);
    assert_eq!(t.matches("No such file or directory").count(), 1, "{t}");
    assert!(t.starts_with("/nonexistent/x.mcap: "), "{t}");
    // A missing --msg-path directory.
    let e = open_with(
        scratch_path("errs.mcap"),
        &OpenOptions {
            msg_paths: vec!["/nonexistent/msgs".into()],
            ..OpenOptions::default()
        },
    )
    .err()
    .unwrap();
    let t = assert_no_repeat(&e);
    assert_eq!(t.matches("/nonexistent/msgs").count(), 1, "{t}");
    // Writing into a missing directory.
    let e = LogWriter::create("/nonexistent/d/x.mcap", Format::Mcap)
        .err()
        .unwrap();
    let t = assert_no_repeat(&e);
    assert_eq!(t.matches("No such file or directory").count(), 1, "{t}");
    // A metadata.yaml that does not parse.
    let bad = scratch_path("errs_bag");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("metadata.yaml"), "rosbag2_bagfile_information: [").unwrap();
    assert_no_repeat(&open(&bad).err().unwrap());
    // sqlite magic, then garbage.
    let junk = scratch_path("errs.db3");
    let mut bytes = b"SQLite format 3\0".to_vec();
    bytes.extend(std::iter::repeat_n(0xAB, 4096));
    std::fs::write(&junk, bytes).unwrap();
    let t = assert_no_repeat(&open(&junk).err().unwrap());
    assert!(t.contains("sqlite3"), "{t}");
    // rusqlite's own chain repeats a message sqlite did not give.
    let e = ReadError::Sqlite {
        path: "x.db3".into(),
        source: meshwatch_ingest::SqliteError(rusqlite::Error::SqliteFailure(
            rusqlite::ffi::Error::new(11),
            None,
        )),
    };
    let t = assert_no_repeat(&e);
    assert_eq!(t.matches("malformed").count(), 1, "{t}");
    // An old ROS 1 bag: what it is and what to do; a ROS 1 bag (2.0)
    // that is not one: what is wrong.
    let ros1 = scratch_path("errs.bag");
    std::fs::write(&ros1, b"#ROSRECORD V1.2\n\0\0\0\0").unwrap();
    let e = open(&ros1).err().unwrap();
    let t = assert_no_repeat(&e);
    assert!(
        t.contains("a ROS 1 bag of format 1.2") && t.contains("rosbag filter"),
        "{t}"
    );
    std::fs::write(&ros1, b"#ROSBAG V2.0\n\0\0\0\0").unwrap();
    let e = open(&ros1).err().unwrap();
    let t = assert_no_repeat(&e);
    assert!(t.contains("not a ROS 1 bag"), "{t}");
}

fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The input's hash and size are its file's.
fn assert_hashed(i: &InputFile) {
    let bytes = std::fs::read(&i.path).unwrap();
    assert_eq!(
        i.sha256.as_deref(),
        Some(sha256_hex(&bytes).as_str()),
        "{}",
        i.path.display()
    );
    assert_eq!(i.bytes, bytes.len() as u64, "{}", i.path.display());
}

#[test]
fn inputs_are_hashed_as_read_whatever_the_reader_skips_or_reads_first() {
    // Indexed (footer and summary read first), cut off (read linearly), a
    // bag of two storage kinds, and hashing off.
    let mcap = scratch_path("hash.mcap");
    write_sample_log(&mcap, Format::Mcap);
    let data = std::fs::read(&mcap).unwrap();
    let cut = scratch_path("hash_cut.mcap");
    std::fs::write(&cut, &data[..data.len() * 2 / 3]).unwrap();
    let bag = scratch_path("hash_bag");
    write_sample_log(&bag, Format::Rosbag2Mcap);
    for path in [&mcap, &cut, &bag] {
        let mut r = open(path).unwrap();
        for m in r.by_ref() {
            m.unwrap();
        }
        r.inputs().iter().for_each(assert_hashed);
    }
    let mut r = open_with(
        &mcap,
        &OpenOptions {
            hash_inputs: false,
            ..OpenOptions::default()
        },
    )
    .unwrap();
    for m in r.by_ref() {
        m.unwrap();
    }
    assert_eq!(r.inputs().len(), 1);
    assert_eq!(r.inputs()[0].sha256, None);
    assert_eq!(r.inputs()[0].bytes, data.len() as u64);
}

#[test]
fn what_rosbags_writes_compressed_reads_as_the_source() {
    let Some(python) = python() else { return };
    let convert = python.with_file_name("rosbags-convert");
    let (src, _) = sample_bag("rb_src");
    let expect = records(&src, &OpenOptions::default());
    for storage in ["sqlite3", "mcap"] {
        for mode in ["message", "file"] {
            let dst = scratch_path(&format!("rb_{storage}_{mode}"));
            let out = std::process::Command::new(&convert)
                .args(["--src"])
                .arg(&src)
                .arg("--dst")
                .arg(&dst)
                .args([
                    "--dst-storage",
                    storage,
                    "--compress",
                    "zstd",
                    "--compress-mode",
                    mode,
                ])
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let got = records(&dst, &OpenOptions::default());
            assert_eq!(got.len(), expect.len(), "{storage} {mode}");
            assert_eq!(
                got.iter().map(|g| &g.2).collect::<Vec<_>>(),
                expect.iter().map(|e| &e.2).collect::<Vec<_>>(),
                "{storage} {mode}"
            );
            let info = describe(&[&dst]).unwrap();
            assert_eq!(
                info.files[0].compression.as_deref(),
                Some(if mode == "file" {
                    "zstd per file"
                } else {
                    "zstd per message"
                }),
                "{storage} {mode}"
            );
            assert_eq!(info.message_count, expect.len() as u64);
            // Each storage file alone: sniffed or declared, never plain CDR.
            for f in std::fs::read_dir(&dst).unwrap() {
                let p = f.unwrap().path();
                if p.file_name().unwrap() == "metadata.yaml" {
                    continue;
                }
                let got = records(&p, &OpenOptions::default());
                assert_eq!(got.len(), expect.len(), "{}", p.display());
            }
        }
    }
}

#[test]
fn damaged_compressed_files_never_panic_and_fail_or_read_clearly() {
    fn drain(path: &Path) {
        let options = OpenOptions {
            decode_other: true,
            max_chunk_bytes: 1 << 20,
            max_decompressed_file_bytes: 16 << 20,
            ..OpenOptions::default()
        };
        match open_with(path, &options) {
            Ok(mut r) => {
                let mut n = 0u64;
                for m in r.by_ref() {
                    if m.is_err() {
                        break;
                    }
                    n += 1;
                }
                let a = r.accounting();
                assert!(a.yielded == n, "{a:?}");
            }
            Err(e) => {
                assert_no_repeat(&e);
            }
        }
    }
    // A whole-file zstd .db3 and .mcap, and a per-message compressed .db3:
    // bytes flipped and files cut at spread positions.
    let (_, db3) = sample_bag("hostile_src");
    let mcap = scratch_path("hostile_src.mcap");
    write_sample_log(&mcap, Format::Mcap);
    let (_, msg_db3) = sample_bag("hostile_msg");
    rewrite_payloads(&msg_db3, |_, d| zstd::bulk::compress(d, 3).unwrap());
    let inputs = [
        (
            "db3.zstd",
            zstd::bulk::compress(&std::fs::read(&db3).unwrap(), 3).unwrap(),
        ),
        (
            "mcap.zstd",
            zstd::bulk::compress(&std::fs::read(&mcap).unwrap(), 3).unwrap(),
        ),
        ("db3", std::fs::read(&msg_db3).unwrap()),
    ];
    for (ext, data) in inputs {
        let path = scratch_path(&format!("hostile.{ext}"));
        let step = (data.len() / 97).max(1);
        for at in (0..data.len()).step_by(step) {
            let mut flipped = data.clone();
            flipped[at] ^= 0x5A;
            std::fs::write(&path, &flipped).unwrap();
            drain(&path);
            std::fs::write(&path, &data[..at]).unwrap();
            drain(&path);
        }
    }
    assert!(leftover_temp_files("hostile").is_empty());
}

#[test]
fn a_reader_can_move_to_another_thread() {
    fn send<T: Send>(_: &T) {}
    let (dir, _) = sample_bag("send_bag");
    let r = open(&dir).unwrap();
    send(&r);
}

#[test]
fn a_db3_with_a_pending_wal_lists_and_hashes_both() {
    let (_, db3) = sample_bag("wal_bag");
    {
        let conn = Connection::open(&db3).unwrap();
        conn.execute_batch("PRAGMA journal_mode=WAL; PRAGMA wal_autocheckpoint=0;")
            .unwrap();
        conn.execute(
            "INSERT INTO messages(topic_id, timestamp, data) SELECT topic_id, timestamp + 1, data FROM messages WHERE id = 1",
            [],
        )
        .unwrap();
        // No checkpoint at close: the row stays in the -wal, as a recorder
        // that died leaves it.
        std::mem::forget(conn);
    }
    let mut wal = db3.as_os_str().to_owned();
    wal.push("-wal");
    let wal = PathBuf::from(wal);
    assert!(std::fs::metadata(&wal).unwrap().len() > 0);
    let mut r = open(&db3).unwrap();
    assert_eq!(
        r.by_ref().map(Result::unwrap).count(),
        4 * STEPS as usize + 1
    );
    let inputs = r.inputs();
    let roles: Vec<&str> = inputs.iter().map(|i| i.role.as_str()).collect();
    assert_eq!(roles, ["sqlite3", "sqlite3-wal"]);
    inputs.iter().for_each(assert_hashed);
}
