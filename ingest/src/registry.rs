//! [`MsgRegistry`]: message definitions by name, and their resolution into
//! [`MsgLayout`]s, the trees the dynamic CDR decoder walks.
//!
//! A registry starts from the bundled definitions ([`crate::bundled`]), takes
//! a user's `.msg` files ([`MsgRegistry::add_dir`]), and for each channel of
//! a recording lays the definition the recording embeds over them
//! ([`MsgRegistry::resolve_schema`]): the embedded text wins, then the user's
//! files, then the bundled ones.
//!
//! Resolution refuses a definition that refers to itself and one nested
//! deeper than [`MAX_DEPTH`], so that no definition can overflow the stack.
//!
//! A ROS 1 channel's definition (`ros1msg`) is resolved over ROS 1's own
//! `std_msgs/Header` (with `seq`), `time` and `duration`
//! ([`ros1_builtins`]), never over the ROS 2 ones bundled here, and an empty
//! ROS 1 message takes no byte (ROS 2 pads one).

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use crate::bundled::BUNDLED;
use crate::definition::{
    full_type_name, parse_msg, parse_schema, ros1_builtins, ArrayKind, BaseType, DefError, Field,
    FieldType, MsgSpec, Primitive, MAX_DEPTH,
};

/// Where a definition came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DefinitionSource {
    /// The recording carries it (MCAP schema, rosbag2 `message_definitions`).
    Embedded,
    /// A `.msg` file of a `--msg-path` directory.
    User,
    /// meshwatch's own copy.
    Bundled,
    /// No definition anywhere: the type can only be passed through.
    Missing,
}

impl DefinitionSource {
    /// The source's name, as `meshwatch info` prints it.
    pub fn name(self) -> &'static str {
        match self {
            DefinitionSource::Embedded => "embedded",
            DefinitionSource::User => "user",
            DefinitionSource::Bundled => "bundled",
            DefinitionSource::Missing => "missing",
        }
    }
}

/// A message type resolved for decoding: every nested type in place.
#[derive(Debug, PartialEq)]
pub struct MsgLayout {
    /// Full name, `pkg/msg/Type`.
    pub name: String,
    /// The fields, in wire order.
    pub fields: Vec<LayoutField>,
    /// The fewest bytes one value takes on the wire (alignment aside).
    pub min_size: usize,
}

/// One field of a [`MsgLayout`].
#[derive(Debug, PartialEq)]
pub struct LayoutField {
    /// Shared with every decoded value, so decoding does not copy names.
    pub name: Arc<str>,
    /// One element's type.
    pub kind: FieldKind,
    /// One element, or an array of them.
    pub array: ArrayKind,
}

/// The element type of a [`LayoutField`].
#[derive(Debug, PartialEq)]
pub enum FieldKind {
    /// A primitive.
    Primitive(Primitive),
    /// `string` or `string<=N`.
    String {
        /// The bound `N`, when there is one.
        bound: Option<usize>,
    },
    /// `wstring` or `wstring<=N`.
    WString {
        /// The bound `N`, when there is one.
        bound: Option<usize>,
    },
    /// A nested message, resolved.
    Message(Arc<MsgLayout>),
}

impl FieldKind {
    fn min_size(&self) -> usize {
        match self {
            FieldKind::Primitive(p) => p.size(),
            FieldKind::String { .. } | FieldKind::WString { .. } => 4,
            FieldKind::Message(m) => m.min_size,
        }
    }
}

impl LayoutField {
    /// The fewest bytes of one element.
    pub fn element_min_size(&self) -> usize {
        self.kind.min_size()
    }

    fn min_size(&self) -> usize {
        match self.array {
            ArrayKind::Single => self.kind.min_size(),
            ArrayKind::Fixed(n) => self.kind.min_size().saturating_mul(n),
            ArrayKind::Bounded(_) | ArrayKind::Unbounded => 4,
        }
    }
}

/// Message definitions by full name (`pkg/msg/Type`), with their source.
#[derive(Clone, Debug, Default)]
pub struct MsgRegistry {
    specs: HashMap<String, (Arc<MsgSpec>, DefinitionSource)>,
}

impl MsgRegistry {
    /// An empty registry (no bundled definitions).
    pub fn empty() -> Self {
        MsgRegistry::default()
    }

    /// The bundled definitions (parsed once per process).
    pub fn bundled() -> Self {
        static BUNDLED_REGISTRY: OnceLock<MsgRegistry> = OnceLock::new();
        BUNDLED_REGISTRY
            .get_or_init(|| {
                let mut r = MsgRegistry::empty();
                for def in BUNDLED {
                    let spec = parse_msg(def.name, def.text)
                        .expect("bundled definitions parse (tested in bundled)");
                    r.insert(spec, DefinitionSource::Bundled);
                }
                r
            })
            .clone()
    }

    /// Adds (or replaces) one type.
    pub fn insert(&mut self, spec: MsgSpec, source: DefinitionSource) {
        self.specs
            .insert(spec.name.clone(), (Arc::new(spec), source));
    }

    /// Adds every type a schema text defines (see [`parse_schema`]).
    pub fn add_schema(
        &mut self,
        name: &str,
        encoding: &str,
        text: &str,
        source: DefinitionSource,
    ) -> Result<usize, DefError> {
        let specs = parse_schema(name, encoding, text)?;
        let n = specs.len();
        for spec in specs {
            self.insert(spec, source);
        }
        Ok(n)
    }

    /// Adds every `.msg` file under `dir` (recursively, a few levels deep).
    /// A file `<pkg>/msg/<Type>.msg` or `<pkg>/<Type>.msg` defines
    /// `<pkg>/msg/<Type>`; what it adds replaces bundled definitions.
    /// Returns how many types were added.
    pub fn add_dir(&mut self, dir: impl AsRef<Path>) -> Result<usize, DefError> {
        let mut added = 0;
        self.add_dir_inner(dir.as_ref(), 0, &mut added)?;
        Ok(added)
    }

    fn add_dir_inner(
        &mut self,
        dir: &Path,
        depth: usize,
        added: &mut usize,
    ) -> Result<(), DefError> {
        let io = |path: &Path, e: std::io::Error| DefError::Io {
            path: path.display().to_string(),
            why: e.to_string(),
        };
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .map_err(|e| io(dir, e))?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                // Bounded, so a symlink loop ends.
                if depth < 6 {
                    self.add_dir_inner(&path, depth + 1, added)?;
                }
                continue;
            }
            if path.extension().and_then(|e| e.to_str()) != Some("msg") {
                continue;
            }
            let Some(ty) = path.file_stem().and_then(|s| s.to_str()) else {
                continue;
            };
            let parent = path
                .parent()
                .and_then(|p| p.file_name())
                .and_then(|s| s.to_str());
            let pkg = match parent {
                Some("msg") => path
                    .parent()
                    .and_then(Path::parent)
                    .and_then(|p| p.file_name())
                    .and_then(|s| s.to_str()),
                other => other,
            };
            let Some(pkg) = pkg else { continue };
            let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
            let spec = parse_msg(&format!("{pkg}/msg/{ty}"), &text)?;
            self.insert(spec, DefinitionSource::User);
            *added += 1;
        }
        Ok(())
    }

    /// The definition of `name` (`pkg/Type` or `pkg/msg/Type`).
    pub fn get(&self, name: &str) -> Option<(&MsgSpec, DefinitionSource)> {
        let full = full_type_name(name)?;
        self.specs.get(&full).map(|(s, src)| (&**s, *src))
    }

    /// Resolves `name` with every nested type.
    pub fn resolve(&self, name: &str) -> Result<Arc<MsgLayout>, DefError> {
        let full =
            full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
        self.resolve_over(&full, &HashMap::new(), true)
    }

    /// Resolves the type `full` from `overlay` first, then this registry;
    /// `pad_empty` gives an empty message the byte ROS 2 pads it with.
    fn resolve_over(
        &self,
        full: &str,
        overlay: &HashMap<String, Arc<MsgSpec>>,
        pad_empty: bool,
    ) -> Result<Arc<MsgLayout>, DefError> {
        Resolver {
            overlay,
            base: self,
            memo: HashMap::new(),
            stack: Vec::new(),
            pad_empty,
        }
        .resolve(full, "the channel")
    }

    /// Resolves `name` from a schema a recording embeds (`encoding`
    /// ros2msg, ros2idl or ros1msg), falling back to this registry for
    /// types it leaves out. An empty schema means none: the registry alone
    /// decides. Returns the layout and where the top-level definition came
    /// from.
    ///
    /// A ros1msg layout is for the ROS 1 decoder: `Header`, `time`
    /// and `duration` are ROS 1's, whatever the text embeds or leaves out
    /// (the embedded text still wins when it defines them), and an empty
    /// message takes no byte.
    pub fn resolve_schema(
        &self,
        name: &str,
        encoding: &str,
        schema: &[u8],
    ) -> Result<(Arc<MsgLayout>, DefinitionSource), DefError> {
        let full =
            full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
        let text = String::from_utf8_lossy(schema);
        let ros1 = encoding == "ros1msg";
        let mut overlay = HashMap::new();
        if !text.trim().is_empty() {
            for spec in parse_schema(&full, encoding, &text)? {
                overlay.entry(spec.name.clone()).or_insert(Arc::new(spec));
            }
        } else if ros1 && !self.specs.contains_key(&full) {
            // ROS 1 records a definition for every connection: an empty
            // one is an empty message (`std_msgs/Empty`), of no bytes.
            let empty = MsgSpec {
                name: full.clone(),
                fields: Vec::new(),
                constants: Vec::new(),
            };
            overlay.insert(full.clone(), Arc::new(empty));
        }
        let source = if overlay.contains_key(&full) {
            DefinitionSource::Embedded
        } else {
            match self.specs.get(&full) {
                Some((_, src)) => *src,
                None => DefinitionSource::Missing,
            }
        };
        if ros1 {
            for spec in ros1_builtins() {
                overlay.entry(spec.name.clone()).or_insert(Arc::new(spec));
            }
        }
        Ok((self.resolve_over(&full, &overlay, !ros1)?, source))
    }

    /// Resolves `name` as an empty message: what a recording that embeds
    /// an empty definition for it (`std_msgs/msg/Empty`, 0 bytes) says.
    pub(crate) fn resolve_empty(
        &self,
        name: &str,
    ) -> Result<(Arc<MsgLayout>, DefinitionSource), DefError> {
        let full =
            full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
        let overlay = HashMap::from([(
            full.clone(),
            Arc::new(MsgSpec {
                name: full.clone(),
                fields: Vec::new(),
                constants: Vec::new(),
            }),
        )]);
        Ok((
            self.resolve_over(&full, &overlay, true)?,
            DefinitionSource::Embedded,
        ))
    }
}

struct Resolver<'a> {
    overlay: &'a HashMap<String, Arc<MsgSpec>>,
    base: &'a MsgRegistry,
    memo: HashMap<String, Arc<MsgLayout>>,
    stack: Vec<String>,
    /// ROS 2 (rosidl) gives an empty message one byte; ROS 1 none.
    pad_empty: bool,
}

impl Resolver<'_> {
    fn spec(&self, name: &str) -> Option<Arc<MsgSpec>> {
        self.overlay
            .get(name)
            .cloned()
            .or_else(|| self.base.specs.get(name).map(|(s, _)| s.clone()))
    }

    fn resolve(&mut self, name: &str, needed_by: &str) -> Result<Arc<MsgLayout>, DefError> {
        if let Some(done) = self.memo.get(name) {
            return Ok(done.clone());
        }
        if self.stack.iter().any(|n| n == name) {
            let mut chain = self.stack.clone();
            chain.push(name.to_owned());
            return Err(DefError::Recursive {
                chain: chain.join(" -> "),
            });
        }
        if self.stack.len() >= MAX_DEPTH {
            return Err(DefError::TooDeep {
                name: self.stack[0].clone(),
                max: MAX_DEPTH,
            });
        }
        let spec = self.spec(name).ok_or_else(|| DefError::Unknown {
            name: name.to_owned(),
            needed_by: needed_by.to_owned(),
        })?;
        self.stack.push(name.to_owned());
        let dummy;
        // An empty message still takes one byte on the wire (rosidl adds
        // `uint8 structure_needs_at_least_one_member`).
        let fields: &[Field] = if spec.fields.is_empty() && self.pad_empty {
            dummy = [Field {
                name: "structure_needs_at_least_one_member".into(),
                ty: FieldType {
                    base: BaseType::Primitive(Primitive::U8),
                    array: ArrayKind::Single,
                },
                default: None,
            }];
            &dummy
        } else {
            &spec.fields
        };
        let mut out = Vec::with_capacity(fields.len());
        for field in fields {
            let kind = match &field.ty.base {
                BaseType::Primitive(p) => FieldKind::Primitive(*p),
                BaseType::String { bound } => FieldKind::String { bound: *bound },
                BaseType::WString { bound } => FieldKind::WString { bound: *bound },
                BaseType::Message(m) => FieldKind::Message(self.resolve(m, name)?),
            };
            out.push(LayoutField {
                name: field.name.as_str().into(),
                kind,
                array: field.ty.array,
            });
        }
        self.stack.pop();
        let min_size = out
            .iter()
            .fold(0usize, |acc, f| acc.saturating_add(f.min_size()));
        let layout = Arc::new(MsgLayout {
            name: name.to_owned(),
            fields: out,
            min_size,
        });
        self.memo.insert(name.to_owned(), layout.clone());
        Ok(layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_odometry_resolves_with_every_nested_type() {
        let reg = MsgRegistry::bundled();
        let odom = reg.resolve("nav_msgs/Odometry").unwrap();
        let names: Vec<_> = odom.fields.iter().map(|f| &*f.name).collect();
        assert_eq!(names, ["header", "child_frame_id", "pose", "twist"]);
        let FieldKind::Message(pose) = &odom.fields[2].kind else {
            panic!("pose is a message")
        };
        assert_eq!(pose.name, "geometry_msgs/msg/PoseWithCovariance");
        assert_eq!(pose.fields[1].array, ArrayKind::Fixed(36));
        // header 4+4+4, child 4, pose 7*8 + 36*8, twist 6*8 + 36*8
        assert_eq!(odom.min_size, 12 + 4 + 56 + 288 + 48 + 288);
    }

    #[test]
    fn a_definition_that_refers_to_itself_is_an_error() {
        let mut reg = MsgRegistry::empty();
        reg.add_schema("p/A", "ros2msg", "p/B b\n", DefinitionSource::User)
            .unwrap();
        reg.add_schema("p/B", "ros2msg", "A[] back\n", DefinitionSource::User)
            .unwrap();
        assert_eq!(
            reg.resolve("p/A").unwrap_err(),
            DefError::Recursive {
                chain: "p/msg/A -> p/msg/B -> p/msg/A".into()
            }
        );
        reg.add_schema("p/Self", "ros2msg", "Self me\n", DefinitionSource::User)
            .unwrap();
        assert!(matches!(
            reg.resolve("p/Self"),
            Err(DefError::Recursive { .. })
        ));
    }

    #[test]
    fn nesting_deeper_than_the_bound_is_an_error_not_a_stack_overflow() {
        let mut reg = MsgRegistry::empty();
        for i in 0..1000 {
            reg.add_schema(
                &format!("p/T{i}"),
                "ros2msg",
                &format!("T{} next\n", i + 1),
                DefinitionSource::User,
            )
            .unwrap();
        }
        reg.add_schema("p/T1000", "ros2msg", "int32 x\n", DefinitionSource::User)
            .unwrap();
        assert!(matches!(
            reg.resolve("p/T0"),
            Err(DefError::TooDeep { max: MAX_DEPTH, .. })
        ));
        assert!(reg.resolve("p/T990").is_ok());
    }

    #[test]
    fn a_missing_nested_type_names_who_needed_it() {
        let reg = MsgRegistry::bundled();
        let err = reg
            .resolve_schema("p/T", "ros2msg", b"other_pkg/Nope n\n")
            .unwrap_err();
        assert_eq!(
            err,
            DefError::Unknown {
                name: "other_pkg/msg/Nope".into(),
                needed_by: "p/msg/T".into()
            }
        );
    }

    #[test]
    fn embedded_schema_wins_and_falls_back_to_bundled_types() {
        let reg = MsgRegistry::bundled();
        // Embeds only the top type; Header and Point come from the bundle.
        let (layout, src) = reg
            .resolve_schema(
                "meshwatch_msgs/msg/Broadcast",
                "ros2msg",
                b"Header header\nstring sender\ngeometry_msgs/Point p\n",
            )
            .unwrap();
        assert_eq!(src, DefinitionSource::Embedded);
        assert_eq!(layout.fields.len(), 3);
        let (bundled, src) = reg
            .resolve_schema("meshwatch_msgs/msg/Broadcast", "ros2msg", b"")
            .unwrap();
        assert_eq!(src, DefinitionSource::Bundled);
        assert_eq!(bundled.fields.len(), 7);
        assert_eq!(
            reg.resolve_schema("x/msg/Y", "ros2msg", b"").unwrap_err(),
            DefError::Unknown {
                name: "x/msg/Y".into(),
                needed_by: "the channel".into()
            }
        );
    }

    #[test]
    fn an_empty_message_takes_one_byte() {
        let mut reg = MsgRegistry::empty();
        reg.add_schema(
            "std_msgs/Empty",
            "ros2msg",
            "# nothing\n",
            DefinitionSource::User,
        )
        .unwrap();
        let layout = reg.resolve("std_msgs/msg/Empty").unwrap();
        assert_eq!(layout.fields.len(), 1);
        assert_eq!(layout.min_size, 1);
    }

    #[test]
    fn msg_files_of_a_directory_are_added_by_package() {
        let dir = std::env::temp_dir().join(format!("meshwatch-msgdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("fleet_msgs/msg")).unwrap();
        std::fs::create_dir_all(dir.join("other_pkg")).unwrap();
        std::fs::write(
            dir.join("fleet_msgs/msg/Beacon.msg"),
            "Header header\nBattery battery\n",
        )
        .unwrap();
        std::fs::write(dir.join("fleet_msgs/msg/Battery.msg"), "float32 volts\n").unwrap();
        std::fs::write(dir.join("other_pkg/Flag.msg"), "bool on\n").unwrap();
        std::fs::write(dir.join("other_pkg/README.md"), "not a msg").unwrap();
        let mut reg = MsgRegistry::bundled();
        assert_eq!(reg.add_dir(&dir).unwrap(), 3);
        let beacon = reg.resolve("fleet_msgs/Beacon").unwrap();
        assert_eq!(beacon.fields.len(), 2);
        assert_eq!(reg.get("other_pkg/Flag").unwrap().1, DefinitionSource::User);
        std::fs::write(dir.join("other_pkg/Bad.msg"), "int32\n").unwrap();
        assert!(matches!(
            MsgRegistry::empty().add_dir(&dir),
            Err(DefError::BadLine { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
