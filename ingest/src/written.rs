//! What a finished writer wrote.

/// How many messages one topic received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicCount {
    /// The topic.
    pub topic: String,
    /// Its type, `pkg/msg/Type`.
    pub type_name: String,
    /// Messages written on it.
    pub count: u64,
}

/// What a finished writer wrote, topics sorted by name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct WriteSummary {
    /// Every topic written, sorted by name.
    pub topics: Vec<TopicCount>,
}

impl WriteSummary {
    /// Messages written, over every topic.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }
}
