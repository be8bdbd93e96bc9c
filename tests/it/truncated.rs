//! A truncated sample log (issue 8): `sample_logs/paper_sim_n10.mcap` cut
//! at chunk boundaries, inside chunks (just past a chunk's header, at a
//! quarter, half and three quarters of its bytes), at the end of its data
//! section and inside its summary, each analysed by `meshwatch analyze
//! --report`. The report's counts must add up against what the untruncated
//! file holds, which the test reads from the whole file's message indexes:
//!
//! - `used` + `skipped` (losses aside) is exactly the messages of the chunks
//!   wholly before the cut: no surviving message is lost, none counted twice;
//! - so used + skipped + the messages lost in the cut (the cut chunk's and
//!   every later chunk's) is what the whole file holds;
//! - the report's own loss count never exceeds what the cut took, names the
//!   file, and is marked as a lower bound (`lost (at least)`, `lost (count
//!   unknown ...)`) whenever it is less: a cut file cannot know how many
//!   messages the bytes it lost held;
//! - `read` = `used` + the non-loss skips, and the exit code is 2 whenever
//!   something was lost, 0 when nothing was.

use std::path::{Path, PathBuf};

use crate::common;
use crate::cut::{analyse, chunk_spans, ChunkSpan};

fn sample() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sample_logs/paper_sim_n10.mcap")
}

/// The sample's bytes, chunks, data end offset and message count.
fn sample_layout() -> (Vec<u8>, Vec<ChunkSpan>, usize, u64) {
    let bytes = std::fs::read(sample()).expect("the sample log is there");
    let (chunks, data_end) = chunk_spans(&bytes);
    let total = chunks.iter().map(|c| c.messages).sum();
    let data_end = data_end.expect("the sample has a data end record");
    (bytes, chunks, data_end, total)
}

#[test]
fn the_untruncated_sample_is_wholly_used_and_matches_its_index() {
    let dir = common::scratch("truncated_whole");
    let (_, chunks, _, total) = sample_layout();
    assert!(chunks.len() > 10, "the sample has many chunks");
    let c = analyse(&sample(), &dir.join("whole.json"));
    assert_eq!(c.code, 0, "{c:?}");
    assert_eq!((c.used + c.skipped, c.lost), (total, 0), "{c:?}");
    assert_eq!(c.read, c.used + c.skipped, "{c:?}");
}

#[test]
fn a_truncated_sample_report_adds_up_to_what_the_whole_file_holds() {
    let dir = common::scratch("truncated_cuts");
    let (bytes, chunks, data_end, total) = sample_layout();
    // (name, where, the index of the first chunk the cut damages).
    let mut cuts: Vec<(String, usize, usize)> = Vec::new();
    for k in [1, chunks.len() / 2, chunks.len() - 1] {
        let c = &chunks[k];
        cuts.push((format!("before-chunk-{k}"), c.start, k));
        cuts.push((format!("chunk-{k}-past-its-header"), c.start + 64, k));
        for (q, name) in [(1, "quarter"), (2, "half"), (3, "three-quarters")] {
            let at = c.start + (c.end - c.start) * q / 4;
            cuts.push((format!("chunk-{k}-at-a-{name}"), at, k));
        }
    }
    cuts.push(("end-of-data".into(), data_end, chunks.len()));
    cuts.push(("inside-the-summary".into(), bytes.len() - 100, chunks.len()));
    for (name, at, first_damaged) in cuts {
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, &bytes[..at]).expect("scratch is writable");
        let c = analyse(&path, &dir.join(format!("{name}.json")));
        let survived: u64 = chunks[..first_damaged].iter().map(|c| c.messages).sum();
        let lost_in_cut: u64 = chunks[first_damaged..].iter().map(|c| c.messages).sum();
        assert_eq!(
            c.used + c.skipped,
            survived,
            "{name}: used + skipped are the messages of the whole chunks before the cut: {c:?}"
        );
        assert_eq!(c.used + c.skipped + lost_in_cut, total, "{name}: {c:?}");
        assert_eq!(c.read, c.used + c.skipped, "{name}: {c:?}");
        assert!(
            c.lost <= lost_in_cut,
            "{name}: the report loses {} of the {lost_in_cut} the cut took: {c:?}",
            c.lost
        );
        if c.lost < lost_in_cut {
            assert!(
                c.lost_is_bound,
                "{name}: a loss count short of what the cut took is marked as a lower bound: {c:?}"
            );
        }
        if lost_in_cut > 0 {
            assert_eq!(c.code, 2, "{name}: something was lost: {c:?}");
            assert!(!c.losses.is_empty(), "{name}: the cut is reported: {c:?}");
        }
        let shown = path.display().to_string();
        assert!(
            c.losses.iter().all(|l| l.contains(&shown)),
            "{name}: every loss names the file: {:?}",
            c.losses
        );
    }
}
