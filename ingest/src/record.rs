//! What a reader hands out: [`Record`]s of one [`Message`] each, decoded
//! into the log schema's types ([`KnownType`]) or left as what they are.

use std::sync::Arc;

use meshwatch_analyze::{
    Broadcast, Odometry, PoseStamped, ResolvedBroadcast, RobotTable, Status, TfMessage, TopicRole,
};

use crate::bundled::normalize_type_name;
use crate::cdr::CdrError;
use crate::dynamic::Value;
use crate::mapping::{ChannelMapping, Latest};
use crate::message::RosMessage;

/// One decoded message of the log schema.
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    /// `meshwatch_msgs/msg/Broadcast`.
    Broadcast(Broadcast),
    /// `nav_msgs/msg/Odometry`, boxed: its covariances make it five times
    /// the size of the others, and a record reused across types moves its
    /// message in and out of its spares (the box is reused with it).
    Odometry(Box<Odometry>),
    /// `geometry_msgs/msg/PoseStamped`.
    Pose(PoseStamped),
    /// `meshwatch_msgs/msg/Status`.
    Status(Status),
    /// `tf2_msgs/msg/TFMessage`.
    Transforms(TfMessage),
    /// A type outside the log schema; its payload was not decoded.
    Other {
        /// Its type, as the recording names it.
        type_name: Arc<str>,
    },
    /// A type outside the log schema, decoded from its definition (with
    /// [`OpenOptions::decode_other`](crate::OpenOptions::decode_other)).
    Value {
        /// Its type, as the recording names it.
        type_name: Arc<str>,
        /// The message, decoded from its definition.
        value: Value,
    },
}

impl Message {
    /// The message's type, `pkg/msg/Type`: the schema type's
    /// [`RosMessage::TYPE_NAME`], or the type the recording names.
    pub fn type_name(&self) -> &str {
        match self {
            Message::Broadcast(_) => Broadcast::TYPE_NAME,
            Message::Odometry(_) => Odometry::TYPE_NAME,
            Message::Pose(_) => PoseStamped::TYPE_NAME,
            Message::Status(_) => Status::TYPE_NAME,
            Message::Transforms(_) => TfMessage::TYPE_NAME,
            Message::Other { type_name } | Message::Value { type_name, .. } => type_name,
        }
    }
}

/// The log-schema types a reader decodes, found from a schema name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KnownType {
    /// `meshwatch_msgs/msg/Broadcast`.
    Broadcast,
    /// `nav_msgs/msg/Odometry`.
    Odometry,
    /// `geometry_msgs/msg/PoseStamped`.
    Pose,
    /// `meshwatch_msgs/msg/Status`.
    Status,
    /// `tf2_msgs/msg/TFMessage`.
    Transforms,
}

impl KnownType {
    /// How many there are.
    const COUNT: usize = 5;

    /// The type the log schema gives a topic of this role.
    pub fn of_role(role: &TopicRole) -> Self {
        match role {
            TopicRole::Received(_) => KnownType::Broadcast,
            TopicRole::Odometry(_) => KnownType::Odometry,
            TopicRole::GroundTruth(_) => KnownType::Pose,
            TopicRole::Status(_) => KnownType::Status,
            TopicRole::Transforms { .. } => KnownType::Transforms,
        }
    }

    /// `pkg/msg/Type` or `pkg/Type`.
    pub fn from_type_name(name: &str) -> Option<Self> {
        let full = normalize_type_name(name)?;
        match full.as_str() {
            <Broadcast as RosMessage>::TYPE_NAME => Some(KnownType::Broadcast),
            <Odometry as RosMessage>::TYPE_NAME => Some(KnownType::Odometry),
            <PoseStamped as RosMessage>::TYPE_NAME => Some(KnownType::Pose),
            <Status as RosMessage>::TYPE_NAME => Some(KnownType::Status),
            <TfMessage as RosMessage>::TYPE_NAME => Some(KnownType::Transforms),
            _ => None,
        }
    }

    /// Decodes a CDR payload of this type into `msg`, reusing its
    /// allocations when it already holds this type.
    pub fn decode_into(self, payload: &[u8], msg: &mut Message) -> Result<(), CdrError> {
        match (self, &mut *msg) {
            (KnownType::Broadcast, Message::Broadcast(m)) => m.decode_into(payload),
            (KnownType::Odometry, Message::Odometry(m)) => m.decode_into(payload),
            (KnownType::Pose, Message::Pose(m)) => m.decode_into(payload),
            (KnownType::Status, Message::Status(m)) => m.decode_into(payload),
            (KnownType::Transforms, Message::Transforms(m)) => m.decode_into(payload),
            _ => {
                *msg = self.empty();
                self.decode_into(payload, msg)
            }
        }
    }

    /// An empty message of this type.
    fn empty(self) -> Message {
        match self {
            KnownType::Broadcast => Message::Broadcast(Broadcast::default()),
            KnownType::Odometry => Message::Odometry(Box::default()),
            KnownType::Pose => Message::Pose(PoseStamped::default()),
            KnownType::Status => Message::Status(Status::default()),
            KnownType::Transforms => Message::Transforms(TfMessage::default()),
        }
    }

    /// The full type name.
    pub fn type_name(self) -> &'static str {
        match self {
            KnownType::Broadcast => <Broadcast as RosMessage>::TYPE_NAME,
            KnownType::Odometry => <Odometry as RosMessage>::TYPE_NAME,
            KnownType::Pose => <PoseStamped as RosMessage>::TYPE_NAME,
            KnownType::Status => <Status as RosMessage>::TYPE_NAME,
            KnownType::Transforms => <TfMessage as RosMessage>::TYPE_NAME,
        }
    }

    /// Decodes a CDR payload of this type.
    pub fn decode(self, payload: &[u8]) -> Result<Message, CdrError> {
        Ok(match self {
            KnownType::Broadcast => Message::Broadcast(Broadcast::decode(payload)?),
            KnownType::Odometry => Message::Odometry(Box::new(Odometry::decode(payload)?)),
            KnownType::Pose => Message::Pose(PoseStamped::decode(payload)?),
            KnownType::Status => Message::Status(Status::decode(payload)?),
            KnownType::Transforms => Message::Transforms(TfMessage::decode(payload)?),
        })
    }
}

/// One message of a recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// The topic it was published on.
    pub topic: Arc<str>,
    /// When it was logged, ns since the epoch.
    pub log_time_ns: u64,
    /// The message.
    pub message: Message,
    /// The messages of the other log-schema types this record held before.
    spares: Spares,
    /// The records after this one that the same message gave (a mapping's
    /// sliced array), last first; `None` when it gave none at all.
    rest: Option<Vec<Message>>,
    /// Its received broadcast's robots as ids, when the reader resolved
    /// them as it decoded ([`crate::LogReader::resolve_names_in`]).
    pub(crate) names: Names,
}

/// Where a record's received broadcasts' names go as ids: the reader's
/// table (`None`: they are decoded as strings), and the last broadcast's
/// ids, which hold its names when `resolved`. A record is equal to another
/// by its ids, not by the table it was read with.
#[derive(Clone, Debug, Default)]
pub(crate) struct Names {
    pub(crate) table: Option<Arc<RobotTable>>,
    pub(crate) ids: ResolvedBroadcast,
    pub(crate) resolved: bool,
}

impl Names {
    fn get(&self) -> Option<&ResolvedBroadcast> {
        self.resolved.then_some(&self.ids)
    }
}

impl PartialEq for Names {
    fn eq(&self, other: &Self) -> bool {
        self.get() == other.get()
    }
}

/// Messages kept for their buffers, at most one per [`KnownType`]: a log
/// interleaves broadcasts, odometry and status, and reading into one
/// [`Record`] reuses every type's strings and vectors, not only the last's.
/// Not part of what a record is: equal whatever it holds.
#[derive(Clone, Debug, Default)]
struct Spares([Option<Message>; KnownType::COUNT]);

impl PartialEq for Spares {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

fn known_type(m: &Message) -> Option<KnownType> {
    match m {
        Message::Broadcast(_) => Some(KnownType::Broadcast),
        Message::Odometry(_) => Some(KnownType::Odometry),
        Message::Pose(_) => Some(KnownType::Pose),
        Message::Status(_) => Some(KnownType::Status),
        Message::Transforms(_) => Some(KnownType::Transforms),
        Message::Other { .. } | Message::Value { .. } => None,
    }
}

impl Record {
    /// Its received broadcast's sender, receiver and neighbours as ids in
    /// the table the reader was given ([`crate::LogReader::resolve_names_in`]),
    /// when the reader resolved them as it decoded: then the message's
    /// `sender`, `receiver` and `neighbors` are empty, and these are its
    /// names. `None` for every other record, for a broadcast whose names
    /// the table did not all have or that a replay sets aside (no sender,
    /// the receiver's own, another robot's copy), and for one read through
    /// a mapping or from a ROS 1 bag: its names are in the message, as
    /// strings.
    pub fn resolved_names(&self) -> Option<&ResolvedBroadcast> {
        self.names.get()
    }

    /// Fills the record with what `mapping` reads from `value`: the first
    /// record, the others kept for [`Batch::take_from`].
    pub(crate) fn fill_mapped(
        &mut self,
        value: &Value,
        mapping: &ChannelMapping,
        log_time_ns: u64,
        latest: &Latest,
    ) -> Result<(), String> {
        let mut out = self.rest.take().unwrap_or_default();
        out.clear();
        let result = mapping.apply(value, log_time_ns, latest, &mut out);
        if result.is_err() || out.is_empty() {
            out.clear();
            self.rest = result.is_err().then_some(out);
            return result;
        }
        out.reverse();
        self.message = out.pop().expect("not empty");
        self.rest = Some(out);
        Ok(())
    }

    /// Makes `message` a `kind`, with a spare's buffers when there is one.
    pub(crate) fn prepare(&mut self, kind: KnownType) {
        if known_type(&self.message) == Some(kind) {
            return;
        }
        let fresh = self.spares.0[kind as usize]
            .take()
            .unwrap_or_else(|| kind.empty());
        let old = std::mem::replace(&mut self.message, fresh);
        if let Some(k) = known_type(&old) {
            self.spares.0[k as usize] = Some(old);
        }
    }
}

/// The records still to come of one mapped message ([`Record::fill_mapped`]),
/// kept by the reader between calls.
#[derive(Debug, Default)]
pub(crate) struct Batch {
    /// Last first.
    rest: Vec<Message>,
    topic: Option<Arc<str>>,
    log_time_ns: u64,
}

impl Batch {
    /// Moves the records after the first out of a record just read;
    /// `false` when its message gave no record at all.
    pub(crate) fn take_from(&mut self, record: &mut Record) -> bool {
        match &mut record.rest {
            None => {
                record.rest = Some(std::mem::take(&mut self.rest));
                false
            }
            Some(rest) if rest.is_empty() => true,
            Some(rest) => {
                std::mem::swap(rest, &mut self.rest);
                self.topic = Some(record.topic.clone());
                self.log_time_ns = record.log_time_ns;
                true
            }
        }
    }

    /// Fills `record` with the next record of the batch, when one is left.
    pub(crate) fn next_into(&mut self, record: &mut Record) -> bool {
        let Some(m) = self.rest.pop() else {
            return false;
        };
        record.message = m;
        record.names.resolved = false;
        if let Some(t) = &self.topic {
            record.topic = t.clone();
        }
        record.log_time_ns = self.log_time_ns;
        true
    }
}

impl Default for Record {
    /// An empty record to read into; allocation-free (one shared `""`).
    fn default() -> Self {
        static EMPTY: std::sync::OnceLock<Arc<str>> = std::sync::OnceLock::new();
        let empty = EMPTY.get_or_init(|| Arc::from(""));
        Record {
            topic: empty.clone(),
            log_time_ns: 0,
            message: Message::Other {
                type_name: empty.clone(),
            },
            spares: Spares::default(),
            rest: Some(Vec::new()),
            names: Names::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_keeps_each_types_buffers_across_interleaved_types() {
        let mut record = Record::default();
        record.prepare(KnownType::Broadcast);
        let Message::Broadcast(b) = &mut record.message else {
            panic!("a broadcast was prepared, got {:?}", record.message);
        };
        b.neighbors = Vec::with_capacity(16);
        b.neighbors.push("robot2".into());
        let buffer = b.neighbors.as_ptr();
        for kind in [KnownType::Odometry, KnownType::Status, KnownType::Pose] {
            record.prepare(kind);
            assert_eq!(known_type(&record.message), Some(kind));
        }
        record.prepare(KnownType::Broadcast);
        let Message::Broadcast(b) = &record.message else {
            panic!("a broadcast was prepared, got {:?}", record.message);
        };
        assert_eq!(
            b.neighbors.as_ptr(),
            buffer,
            "the broadcast's vector was reallocated"
        );
        let spares = record.spares.0.iter().flatten().count();
        assert_eq!(spares, 3, "one spare per other type");
    }
}
