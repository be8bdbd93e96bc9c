//! What a finished writer wrote.

/// How many messages one topic received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicCount {
    pub topic: String,
    pub type_name: String,
    pub count: u64,
}

/// What a finished writer wrote, topics sorted by name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriteSummary {
    pub topics: Vec<TopicCount>,
}

impl WriteSummary {
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }
}
