//! How one channel's payloads become [`Record`]s: the typed decoder of a
//! log-schema type, a value tree from the recording's definition, or
//! nothing (a type outside the schema, or one that cannot be decoded).

use std::sync::Arc;

use meshwatch_analyze::TopicRole;

use crate::accounting::{SkipCounter, TopicInfo};
use crate::cdr::CdrError;
use crate::definition::{service_event_schema, DefError};
use crate::dynamic::decode_value;
use crate::mapping::{self, known_from_value, ChannelMapping, Latest};
use crate::message::decode_broadcast_resolved;
use crate::options::DecodeContext;
use crate::record::{KnownType, Message, Record};
use crate::registry::{DefinitionSource, MsgLayout, MsgRegistry};
use crate::ros1::decode_ros1_value;

/// How one topic's payloads are turned into [`Record`]s.
#[derive(Clone, Debug)]
pub(crate) struct ChannelDecoder {
    /// The topic as the recording names it (as exposed for a robot's own
    /// recording): what the accounting and the skips name.
    topic: Arc<str>,
    /// The topic its records carry: `topic`, or the schema topic a
    /// mapping reads it as (`/tb3_1/received`).
    record_topic: Arc<str>,
    type_name: Arc<str>,
    decoder: Decoder,
    definition: DefinitionSource,
    /// The embedded definition could not be used: why, and what was done.
    definition_error: Option<String>,
    /// The message (serialization) encoding: `cdr` for ROS 2.
    message_encoding: String,
    /// The embedded definition's encoding; empty when there is none.
    schema_encoding: String,
    /// Decoded as the empty message its empty embedded definition says.
    empty_embedded: bool,
    /// Why it cannot be decoded and what meshwatch decodes, when longer
    /// than the skip reason.
    explained: Option<String>,
    /// A mapping that would read this type outside the log schema.
    starter_mapping: Option<String>,
    /// A mapping's path reads this topic's latest message: its layout and
    /// wire form, and where it is kept.
    watched: Option<(Arc<MsgLayout>, Wire, Arc<Latest>)>,
    /// The mapping that reads this channel (`topics[i]`) and the schema
    /// topic its records carry.
    mapped_by: Option<(usize, Arc<str>)>,
    /// The robot whose received copies of broadcasts the channel carries,
    /// when it decodes them typed: their names can be read as ids
    /// ([`crate::message::decode_broadcast_resolved`]).
    received_by: Option<Box<str>>,
}

#[derive(Clone, Debug)]
enum Decoder {
    /// A log-schema type in CDR: the typed fast path.
    Known(KnownType),
    /// A log-schema type in another wire form (ROS 1), decoded to a value
    /// tree from the recording's definition and read from it.
    Converted {
        layout: Arc<MsgLayout>,
        kind: KnownType,
    },
    /// Outside the log schema, decoded to a value tree.
    Dynamic(Arc<MsgLayout>, Wire),
    /// Outside the log schema: yielded as [`Message::Other`].
    Other,
    /// Cannot be decoded at all (not CDR, a definition that contradicts the
    /// log schema's); every message is skipped.
    Unusable(String),
    /// Decoded to a value tree from its definition, then read as the log
    /// schema by a mapping (the mission's `[[topics]]`).
    Mapped {
        layout: Arc<MsgLayout>,
        wire: Wire,
        mapping: Arc<ChannelMapping>,
        /// The latest messages of the other topics its paths read.
        latest: Arc<Latest>,
    },
}

/// The serialization a channel's payloads are in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Wire {
    /// ROS 2's CDR (`cdr`).
    Cdr,
    /// ROS 1's (`ros1`): a `.bag`, or an MCAP converted from one.
    Ros1,
}

impl Wire {
    fn decode(self, layout: &MsgLayout, data: &[u8]) -> Result<crate::dynamic::Value, CdrError> {
        match self {
            Wire::Cdr => decode_value(layout, data),
            Wire::Ros1 => decode_ros1_value(layout, data),
        }
    }
}

/// An embedded schema: its encoding (`ros2msg`, `ros2idl`) and text.
pub(crate) type SchemaRef<'a> = Option<(&'a str, &'a [u8])>;

/// Why messages of the message encoding `encoding` cannot be decoded.
pub(crate) fn not_cdr(encoding: &str) -> String {
    format!(
        "message encoding {encoding:?} is neither CDR nor ROS 1 (meshwatch decodes `cdr` and `ros1`)"
    )
}

/// The definition encodings meshwatch parses.
fn is_ros_schema_encoding(encoding: &str) -> bool {
    matches!(encoding, "ros2msg" | "ros2idl" | "ros1msg" | "")
}

impl ChannelDecoder {
    /// `encoding` is the message (serialization) encoding, `cdr` for ROS 2,
    /// `ros1` for ROS 1; `schema` the definition the recording embeds, if
    /// any (`ros1msg` for ROS 1). The topic is exposed under the context's
    /// robot when it names one, and read as a mapping's schema topic when
    /// one of the context's mappings reads it.
    ///
    /// A ROS 1 channel is decoded from its definition; a log-schema type
    /// (`nav_msgs/Odometry`, with its header's `seq`) is then read as the
    /// schema's. A channel whose message encoding is neither is not
    /// decoded, and its
    /// definition is not parsed (a JSON channel's `jsonschema` is no
    /// definition meshwatch reads, and no fault of the recording). An
    /// embedded definition that is empty (`std_msgs/msg/Empty`, 0 bytes) is
    /// an empty message, unless meshwatch knows the type otherwise (then the
    /// writer left it out). A service event channel (`pkg/srv/X_Event`)
    /// whose definition is the `.srv` text (request `---` response), as
    /// rosbag2 records them, is read as the event message rosidl generates
    /// from it ([`service_event_schema`]).
    pub(crate) fn new(
        topic: &str,
        type_name: &str,
        encoding: &str,
        schema: SchemaRef<'_>,
        ctx: &DecodeContext,
    ) -> Self {
        let topic = ctx.exposed_topic(topic);
        let schema_encoding = schema.map_or("", |(e, _)| e).to_owned();
        let known = KnownType::from_type_name(type_name);
        let wire = match encoding {
            "cdr" => Wire::Cdr,
            "ros1" => Wire::Ros1,
            _ => return Self::not_cdr(&topic, type_name, encoding, schema, schema_encoding, ctx),
        };
        let srv_text;
        let schema = match schema {
            Some((enc, text)) if enc == "ros2msg" || enc.is_empty() => {
                match service_event_schema(type_name, &String::from_utf8_lossy(text)) {
                    Some(t) => {
                        srv_text = t;
                        Some((enc, srv_text.as_bytes()))
                    }
                    None => schema,
                }
            }
            _ => schema,
        };
        // (The registry reads an empty ROS 1 definition as the empty message.)
        let empty_embedded = wire == Wire::Cdr
            && matches!(schema, Some((enc, text))
            if is_ros_schema_encoding(enc) && text.iter().all(u8::is_ascii_whitespace))
            && ctx.registry.get(type_name).is_none();
        let default_encoding = match wire {
            Wire::Cdr => "ros2msg",
            Wire::Ros1 => "ros1msg",
        };
        let (schema_enc, schema_text) = schema.unwrap_or((default_encoding, b""));
        let resolved = if empty_embedded {
            ctx.registry.resolve_empty(type_name)
        } else {
            ctx.registry
                .resolve_schema(type_name, schema_enc, schema_text)
        };
        let definition = match &resolved {
            Ok((_, source)) => *source,
            Err(_) if !schema_text.is_empty() => DefinitionSource::Embedded,
            Err(_) => ctx
                .registry
                .get(type_name)
                .map_or(DefinitionSource::Missing, |(_, s)| s),
        };
        let definition_error = match &resolved {
            Err(e) if !schema_text.is_empty() => Some(match known {
                Some(_) if wire == Wire::Ros1 => format!(
                    "the recording's definition of {type_name} is unusable ({e}): its messages are skipped"
                ),
                Some(_) => format!(
                    "the recording's definition of {type_name} is unusable ({e}): decoded with the log schema's"
                ),
                None if ctx.decode_other => {
                    format!("the recording's definition of {type_name} is unusable ({e}): its messages are skipped")
                }
                None => format!(
                    "the recording's definition of {type_name} is unusable ({e}); its messages are outside the log schema and not decoded"
                ),
            }),
            _ => None,
        };
        let known_for = |kind: KnownType| match (wire, &resolved) {
            (Wire::Cdr, _) => known_decoder(kind, &resolved),
            (Wire::Ros1, Ok((layout, _))) => Decoder::Converted {
                layout: layout.clone(),
                kind,
            },
            (Wire::Ros1, Err(e)) => Decoder::Unusable(format!("no usable definition: {e}")),
        };
        let mapped = mapping::find(&ctx.mappings, &topic, type_name);
        // A mapping that gives no fields reads a topic of the role's own
        // schema type under another name (`/{robot}/odometry/filtered`).
        let decoder = if let Some((index, m, _)) = mapped.filter(|(_, m, _)| m.fields.is_empty()) {
            let want = mapping::schema_type_of(m.role);
            if known == Some(want) {
                known_for(want)
            } else {
                Decoder::Unusable(format!(
                    "mapping topics[{index}] ({}) of {topic} ({type_name}): it gives no fields, and {type_name} is not {}: give the fields of a `{}` mapping",
                    m.topic,
                    want.type_name(),
                    m.role
                ))
            }
        } else if let Some((index, m, robot)) = mapped {
            match &resolved {
                Ok((layout, _)) => {
                    match ChannelMapping::compile(index, m, &topic, robot, type_name, layout) {
                        Ok(mapping) => Decoder::Mapped {
                            layout: layout.clone(),
                            wire,
                            mapping: Arc::new(mapping),
                            latest: ctx.latest.clone(),
                        },
                        Err(why) => Decoder::Unusable(why),
                    }
                }
                Err(e) => Decoder::Unusable(format!(
                    "mapping topics[{index}] ({}) of {topic} ({type_name}) cannot be applied: no usable definition of the type: {e}",
                    m.topic
                )),
            }
        } else if let Some(kind) = known {
            known_for(kind)
        } else {
            match &resolved {
                Ok((layout, _)) if ctx.decode_other => Decoder::Dynamic(layout.clone(), wire),
                Err(e) if ctx.decode_other => {
                    Decoder::Unusable(format!("no usable definition: {e}"))
                }
                _ => Decoder::Other,
            }
        };
        // What the mapping reads it as: its compiled out topic, or, for one
        // that gives no fields, the role's schema topic.
        let mapped_by = match (&decoder, mapped) {
            (Decoder::Mapped { mapping, .. }, _) => {
                Some((mapping.index(), mapping.out_topic().clone()))
            }
            (Decoder::Unusable(_), _) | (_, None) => None,
            (_, Some((i, m, robot))) => Some((i, m.role.schema_topic(robot).into())),
        };
        let record_topic: Arc<str> = match &mapped_by {
            Some((_, t)) => t.clone(),
            None => topic.as_ref().into(),
        };
        let received_by = match (&decoder, TopicRole::classify(&record_topic)) {
            (Decoder::Known(KnownType::Broadcast), Some(TopicRole::Received(robot))) => {
                Some(robot.into())
            }
            _ => None,
        };
        let watched = match &resolved {
            Ok((layout, _)) if mapping::is_read_by_paths(&ctx.mappings, &topic) => {
                Some((layout.clone(), wire, ctx.latest.clone()))
            }
            _ => None,
        };
        let starter_mapping = match (&decoder, &resolved) {
            (Decoder::Other | Decoder::Dynamic(..), Ok((layout, _))) => {
                mapping::starter_mapping(&topic, type_name, layout)
            }
            _ => None,
        };
        ChannelDecoder {
            record_topic,
            topic: topic.as_ref().into(),
            type_name: type_name.into(),
            decoder,
            definition,
            definition_error,
            message_encoding: encoding.to_owned(),
            schema_encoding,
            empty_embedded,
            explained: None,
            starter_mapping,
            watched,
            mapped_by,
            received_by,
        }
    }

    /// A channel whose message encoding is not CDR: every message is
    /// skipped, and its definition is not parsed.
    fn not_cdr(
        topic: &str,
        type_name: &str,
        encoding: &str,
        schema: SchemaRef<'_>,
        schema_encoding: String,
        ctx: &DecodeContext,
    ) -> Self {
        let explained = if is_ros_schema_encoding(&schema_encoding) || schema.is_none() {
            not_cdr(encoding)
        } else {
            format!(
                "message encoding {encoding:?} is neither CDR nor ROS 1 (its schema encoding is {schema_encoding:?}; \
                 meshwatch decodes ROS 2 CDR, `cdr`, with ros2msg or ros2idl definitions, and ROS 1, `ros1`, with ros1msg)"
            )
        };
        let definition = match schema {
            Some((_, text)) if !text.is_empty() => DefinitionSource::Embedded,
            _ => ctx
                .registry
                .get(type_name)
                .map_or(DefinitionSource::Missing, |(_, s)| s),
        };
        ChannelDecoder {
            topic: topic.into(),
            record_topic: topic.into(),
            type_name: type_name.into(),
            decoder: Decoder::Unusable(format!(
                "message encoding {encoding:?} is neither CDR nor ROS 1"
            )),
            explained: Some(explained),
            definition,
            definition_error: None,
            message_encoding: encoding.to_owned(),
            schema_encoding,
            empty_embedded: false,
            starter_mapping: None,
            watched: None,
            mapped_by: None,
            received_by: None,
        }
    }

    /// The topic as a recording declares it, with `count` messages.
    pub(crate) fn topic_info(&self, count: Option<u64>) -> TopicInfo {
        TopicInfo {
            topic: self.topic.to_string(),
            type_name: self.type_name.to_string(),
            message_count: count,
            definition: self.definition,
            message_encoding: self.message_encoding.clone(),
            schema_encoding: self.schema_encoding.clone(),
            undecodable: self.unusable().map(str::to_owned),
            mapped: self.mapped_by.as_ref().map(|(i, t)| (*i, t.to_string())),
            starter_mapping: self.starter_mapping.clone(),
        }
    }

    /// Why none of this channel's messages can be decoded, when so.
    pub(crate) fn unusable(&self) -> Option<&str> {
        match &self.decoder {
            Decoder::Unusable(why) => Some(self.explained.as_deref().unwrap_or(why)),
            _ => None,
        }
    }

    /// Whether decoding reads the payload (a type outside the log schema,
    /// not decoded dynamically, passes as it is).
    pub(crate) fn reads_payload(&self) -> bool {
        matches!(
            self.decoder,
            Decoder::Known(_)
                | Decoder::Converted { .. }
                | Decoder::Dynamic(..)
                | Decoder::Mapped { .. }
        )
    }

    /// Why the recording's own definition of this channel's type could not
    /// be used, when it could not (a parse error, a type that refers to
    /// itself, nesting too deep), and what was done instead.
    pub(crate) fn definition_error(&self) -> Option<&str> {
        self.definition_error.as_deref()
    }

    pub(crate) fn topic(&self) -> &str {
        &self.topic
    }

    pub(crate) fn type_name(&self) -> &str {
        &self.type_name
    }

    /// Decodes one payload into `record`; `false` with the failure counted.
    pub(crate) fn decode_into(
        &self,
        skipped: &mut SkipCounter,
        log_time_ns: u64,
        data: &[u8],
        record: &mut Record,
    ) -> bool {
        if let Some((layout, wire, latest)) = &self.watched {
            // Kept for the mapping that reads it; what this channel itself
            // gives is decided below, and a payload that does not decode
            // is counted there.
            if let Ok(value) = wire.decode(layout, data) {
                latest.put(&self.topic, log_time_ns, value);
            }
        }
        record.names.resolved = false;
        let result = match &self.decoder {
            Decoder::Known(kind) => {
                record.prepare(*kind);
                let Record { message, names, .. } = &mut *record;
                if let (Some(robot), Some(table), Message::Broadcast(msg)) =
                    (&self.received_by, &names.table, &mut *message)
                {
                    names.resolved =
                        decode_broadcast_resolved(data, msg, table, robot, &mut names.ids);
                }
                if names.resolved {
                    Ok(())
                } else {
                    kind.decode_into(data, message)
                }
            }
            Decoder::Converted { layout, kind } => match decode_ros1_value(layout, data) {
                Ok(value) => match known_from_value(*kind, &value) {
                    Ok(message) => {
                        record.message = message;
                        Ok(())
                    }
                    Err(why) => {
                        let reason = format!("not a {}: {why}", kind.type_name());
                        skipped.add(
                            &self.topic,
                            &self.type_name,
                            log_time_ns,
                            reason.clone(),
                            reason,
                        );
                        return false;
                    }
                },
                Err(e) => Err(e),
            },
            Decoder::Dynamic(layout, wire) => wire.decode(layout, data).map(|value| {
                record.message = Message::Value {
                    type_name: self.type_name.clone(),
                    value,
                };
            }),
            Decoder::Other => {
                record.message = Message::Other {
                    type_name: self.type_name.clone(),
                };
                Ok(())
            }
            Decoder::Mapped {
                layout,
                wire,
                mapping,
                latest,
            } => match wire.decode(layout, data) {
                Ok(value) => {
                    if let Err(why) = record.fill_mapped(&value, mapping, log_time_ns, latest) {
                        let reason = format!("mapping topics[{}]: {why}", mapping.index());
                        skipped.add(
                            &self.topic,
                            &self.type_name,
                            log_time_ns,
                            reason.clone(),
                            reason,
                        );
                        return false;
                    }
                    Ok(())
                }
                Err(e) => Err(e),
            },
            Decoder::Unusable(why) => {
                skipped.add(
                    &self.topic,
                    &self.type_name,
                    log_time_ns,
                    why.clone(),
                    why.clone(),
                );
                return false;
            }
        };
        if let Err(e) = result {
            if self.empty_embedded {
                // An empty schema may also be a writer's "I have none".
                let why = format!(
                    "no usable definition: the recording's definition of {} is empty, but its payloads are not",
                    self.type_name
                );
                skipped.add(
                    &self.topic,
                    &self.type_name,
                    log_time_ns,
                    why,
                    e.to_string(),
                );
                return false;
            }
            skipped.add(
                &self.topic,
                &self.type_name,
                log_time_ns,
                e.reason(),
                e.to_string(),
            );
            return false;
        }
        if !Arc::ptr_eq(&record.topic, &self.record_topic) {
            record.topic = self.record_topic.clone();
        }
        record.log_time_ns = log_time_ns;
        true
    }
}

/// The typed decoder of `kind`, unless the recording embeds a definition of
/// it that differs from the log schema's: then decoding it as ours would
/// misread every field, and its messages are skipped with that reason.
fn known_decoder(
    kind: KnownType,
    resolved: &Result<(Arc<MsgLayout>, DefinitionSource), DefError>,
) -> Decoder {
    let Ok((layout, DefinitionSource::Embedded)) = resolved else {
        return Decoder::Known(kind);
    };
    match MsgRegistry::bundled().resolve(kind.type_name()) {
        Ok(ours) if same_wire_layout(&ours, layout) => Decoder::Known(kind),
        Ok(_) => Decoder::Unusable(format!(
            "the recording's definition of {} differs from the log schema's",
            kind.type_name()
        )),
        Err(_) => Decoder::Known(kind),
    }
}

/// Same fields, names and types, all the way down (names of nested types
/// aside: `geometry_msgs/Point` and `Vector3` have the same wire form).
fn same_wire_layout(a: &MsgLayout, b: &MsgLayout) -> bool {
    use crate::registry::FieldKind;
    a.fields.len() == b.fields.len()
        && a.fields.iter().zip(&b.fields).all(|(x, y)| {
            x.name == y.name
                && x.array == y.array
                && match (&x.kind, &y.kind) {
                    (FieldKind::Message(m), FieldKind::Message(n)) => same_wire_layout(m, n),
                    (FieldKind::Primitive(p), FieldKind::Primitive(q)) => p == q,
                    (FieldKind::String { .. }, FieldKind::String { .. }) => true,
                    (FieldKind::WString { .. }, FieldKind::WString { .. }) => true,
                    _ => false,
                }
        })
}
