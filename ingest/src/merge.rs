//! Several recordings read as one stream, merged by log time.

use std::collections::BTreeMap;

use crate::accounting::TopicInfo;
use crate::error::ReadError;
use crate::record::Record;

/// What the merge needs of each recording it merges.
pub(crate) trait Part {
    /// Reads the next record into `record`; `None` at the end.
    fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>>;
    /// Metadata records by name.
    fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>>;
    /// The topics the recording declares.
    fn topics(&self) -> &[TopicInfo];
}

/// Several readers merged by log time: a head record per reader, the least
/// handed out next (k-way merge; k is small, a scan beats a heap).
pub(crate) struct Merged<R> {
    pub(crate) readers: Vec<R>,
    heads: Vec<Option<Record>>,
    started: bool,
    pub(crate) metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub(crate) topics: Vec<TopicInfo>,
}

impl<R: Part> Merged<R> {
    /// The readers' metadata (the first reader's value of a key stands) and
    /// topics (counts added), heads not yet read.
    pub(crate) fn new(readers: Vec<R>) -> Self {
        let mut metadata: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
        let mut topics: Vec<TopicInfo> = Vec::new();
        for r in &readers {
            for (name, map) in r.metadata() {
                let entry = metadata.entry(name.clone()).or_default();
                for (k, v) in map {
                    entry.entry(k.clone()).or_insert_with(|| v.clone());
                }
            }
            for t in r.topics() {
                match topics.iter_mut().find(|x| x.topic == t.topic) {
                    Some(x) => {
                        x.message_count = match (x.message_count, t.message_count) {
                            (Some(a), Some(b)) => Some(a + b),
                            _ => None,
                        };
                        // Decodable in one part is decodable.
                        if t.undecodable.is_none() {
                            x.undecodable = None;
                        }
                    }
                    None => topics.push(t.clone()),
                }
            }
        }
        topics.sort_by(|a, b| a.topic.cmp(&b.topic));
        let heads = readers.iter().map(|_| None).collect();
        Merged {
            readers,
            heads,
            started: false,
            metadata,
            topics,
        }
    }

    fn fill(&mut self, i: usize) -> Result<(), ReadError> {
        let mut rec = self.heads[i].take().unwrap_or_default();
        match self.readers[i].next_into(&mut rec) {
            Some(Ok(())) => self.heads[i] = Some(rec),
            Some(Err(e)) => return Err(e),
            None => {}
        }
        Ok(())
    }

    /// The least head record into `record`, refilled from its reader.
    pub(crate) fn next_into(&mut self, record: &mut Record) -> Option<Result<(), ReadError>> {
        if !self.started {
            self.started = true;
            for i in 0..self.readers.len() {
                if let Err(e) = self.fill(i) {
                    return Some(Err(e));
                }
            }
        }
        let i = self
            .heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|h| (h.log_time_ns, i)))
            .min()?
            .1;
        let head = self.heads[i].as_mut().expect("chosen head is present");
        std::mem::swap(head, record);
        // The swapped-out record's allocations are refilled in place.
        let mut spare = self.heads[i].take().expect("chosen head is present");
        match self.readers[i].next_into(&mut spare) {
            Some(Ok(())) => self.heads[i] = Some(spare),
            Some(Err(e)) => return Some(Err(e)),
            None => {}
        }
        Some(Ok(()))
    }
}
