//! How one channel's payloads become [`Record`]s: the typed decoder of a
//! log-schema type, a value tree from the recording's definition, or
//! nothing (a type outside the schema, or one that cannot be decoded).

use std::sync::Arc;

use crate::accounting::SkipCounter;
use crate::definition::DefError;
use crate::dynamic::decode_value;
use crate::options::DecodeContext;
use crate::record::{KnownType, Message, Record};
use crate::registry::{DefinitionSource, MsgLayout, MsgRegistry};

/// How one topic's payloads are turned into [`Record`]s.
#[derive(Clone, Debug)]
pub(crate) struct ChannelDecoder {
    topic: Arc<str>,
    type_name: Arc<str>,
    decoder: Decoder,
    definition: DefinitionSource,
    /// The embedded definition could not be used: why, and what was done.
    definition_error: Option<String>,
}

#[derive(Clone, Debug)]
enum Decoder {
    Known(KnownType),
    /// Outside the log schema, decoded to a value tree.
    Dynamic(Arc<MsgLayout>),
    /// Outside the log schema: yielded as [`Message::Other`].
    Other,
    /// Cannot be decoded at all (not CDR, a definition that contradicts the
    /// log schema's); every message is skipped.
    Unusable(String),
}

/// An embedded schema: its encoding (`ros2msg`, `ros2idl`) and text.
pub(crate) type SchemaRef<'a> = Option<(&'a str, &'a [u8])>;

impl ChannelDecoder {
    /// `encoding` is the message (serialization) encoding, `cdr` for ROS 2;
    /// `schema` the definition the recording embeds, if any.
    pub(crate) fn new(
        topic: &str,
        type_name: &str,
        encoding: &str,
        schema: SchemaRef<'_>,
        ctx: &DecodeContext,
    ) -> Self {
        let (schema_encoding, schema_text) = schema.unwrap_or(("ros2msg", b""));
        let resolved = ctx
            .registry
            .resolve_schema(type_name, schema_encoding, schema_text);
        let definition = match &resolved {
            Ok((_, source)) => *source,
            Err(_) if !schema_text.is_empty() => DefinitionSource::Embedded,
            Err(_) => ctx
                .registry
                .get(type_name)
                .map_or(DefinitionSource::Missing, |(_, s)| s),
        };
        let known = KnownType::from_type_name(type_name);
        let definition_error = match &resolved {
            Err(e) if !schema_text.is_empty() => Some(match known {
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
        let decoder = if encoding != "cdr" {
            Decoder::Unusable(format!("message encoding {encoding:?} is not CDR"))
        } else if let Some(kind) = known {
            known_decoder(kind, &resolved)
        } else {
            match resolved {
                Ok((layout, _)) if ctx.decode_other => Decoder::Dynamic(layout),
                Err(e) if ctx.decode_other => {
                    Decoder::Unusable(format!("no usable definition: {e}"))
                }
                _ => Decoder::Other,
            }
        };
        ChannelDecoder {
            topic: topic.into(),
            type_name: type_name.into(),
            decoder,
            definition,
            definition_error,
        }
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

    pub(crate) fn definition(&self) -> DefinitionSource {
        self.definition
    }

    /// Decodes one payload into `record`; `false` with the failure counted.
    pub(crate) fn decode_into(
        &self,
        skipped: &mut SkipCounter,
        log_time_ns: u64,
        data: &[u8],
        record: &mut Record,
    ) -> bool {
        let result = match &self.decoder {
            Decoder::Known(kind) => {
                record.prepare(*kind);
                kind.decode_into(data, &mut record.message)
            }
            Decoder::Dynamic(layout) => decode_value(layout, data).map(|value| {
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
            skipped.add(
                &self.topic,
                &self.type_name,
                log_time_ns,
                e.reason(),
                e.to_string(),
            );
            return false;
        }
        if !Arc::ptr_eq(&record.topic, &self.topic) {
            record.topic = self.topic.clone();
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
