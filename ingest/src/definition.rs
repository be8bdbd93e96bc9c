//! Message definitions, parsed: ros2msg text and ros2idl as rosbag2 and MCAP
//! embed them, into [`MsgSpec`]s (one per message type, fields in wire order).
//!
//! Sans-io: the parsers take `&str` and return specs or a [`DefError`] naming
//! the line. They do not resolve the types a field refers to; that is
//! [`crate::registry`]'s job.
//!
//! ros2msg (`.msg`): one field per line, `type name [default]`, constants
//! `type NAME=value`, `#` comments, bounded strings `string<=10`, arrays
//! `T[]`, `T[3]`, `T[<=5]`, nested types `pkg/Type`, `pkg/msg/Type`, `Type`
//! (same package) and bare `Header` (`std_msgs/msg/Header`). A schema holds
//! the top-level type's text, then one section per dependency opened by a line
//! of `=` and `MSG: pkg/Type`.
//!
//! ros2idl: `module pkg { module msg { struct Type { ... }; }; };`, typedefs,
//! `sequence<T>` / `sequence<T, N>`, `string<N>`, arrays `T name[N]`,
//! `const` in `Type_Constants` modules, annotations skipped, sections opened
//! by `IDL: pkg/msg/Type`.

use std::fmt;

/// Fixed arrays larger than this are refused at parse time: no message of a
/// robot has one, and a hostile definition must not make the decoder loop.
pub const MAX_FIXED_ARRAY: usize = 1 << 24;

/// A primitive type of the wire format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Primitive {
    Bool,
    /// `byte` (IDL `octet`).
    Byte,
    /// `char`: one byte, decoded as `u8` (as rosbags does).
    Char,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Primitive {
    /// Size (and CDR alignment) in bytes.
    pub fn size(self) -> usize {
        match self {
            Primitive::Bool | Primitive::Byte | Primitive::Char | Primitive::I8 | Primitive::U8 => {
                1
            }
            Primitive::I16 | Primitive::U16 => 2,
            Primitive::I32 | Primitive::U32 | Primitive::F32 => 4,
            Primitive::I64 | Primitive::U64 | Primitive::F64 => 8,
        }
    }

    /// The ros2msg name.
    pub fn msg_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte => "byte",
            Primitive::Char => "char",
            Primitive::I8 => "int8",
            Primitive::U8 => "uint8",
            Primitive::I16 => "int16",
            Primitive::U16 => "uint16",
            Primitive::I32 => "int32",
            Primitive::U32 => "uint32",
            Primitive::I64 => "int64",
            Primitive::U64 => "uint64",
            Primitive::F32 => "float32",
            Primitive::F64 => "float64",
        }
    }

    fn from_msg_name(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Primitive::Bool,
            "byte" => Primitive::Byte,
            "char" => Primitive::Char,
            "int8" => Primitive::I8,
            "uint8" => Primitive::U8,
            "int16" => Primitive::I16,
            "uint16" => Primitive::U16,
            "int32" => Primitive::I32,
            "uint32" => Primitive::U32,
            "int64" => Primitive::I64,
            "uint64" => Primitive::U64,
            "float32" => Primitive::F32,
            "float64" => Primitive::F64,
            _ => return None,
        })
    }
}

/// What one element of a field is.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BaseType {
    Primitive(Primitive),
    /// `string` or `string<=N`.
    String {
        bound: Option<usize>,
    },
    /// `wstring` or `wstring<=N`.
    WString {
        bound: Option<usize>,
    },
    /// A nested message, by full name `pkg/msg/Type`.
    Message(String),
}

/// Whether a field is one element or an array of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArrayKind {
    Single,
    /// `T[N]`: exactly `N`, no length on the wire.
    Fixed(usize),
    /// `T[<=N]`: a sequence of at most `N`.
    Bounded(usize),
    /// `T[]`: a sequence.
    Unbounded,
}

/// A field's type.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FieldType {
    pub base: BaseType,
    pub array: ArrayKind,
}

/// One field, in wire order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub ty: FieldType,
    /// The default value as written (ros2msg `float64 w 1`, IDL `@default`).
    pub default: Option<String>,
}

/// A constant of a message (`int32 X=3`); not on the wire.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Constant {
    pub name: String,
    pub ty: BaseType,
    pub value: String,
}

/// One message type, parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MsgSpec {
    /// Full name, `pkg/msg/Type`.
    pub name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
}

/// Why a definition could not be parsed or resolved.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DefError {
    #[error("{type_name}, line {line}: {why}: {text:?}")]
    BadLine {
        type_name: String,
        line: usize,
        text: String,
        why: &'static str,
    },
    #[error("ros2idl, line {line}: {why} (at {near:?})")]
    BadIdl {
        line: usize,
        near: String,
        why: String,
    },
    #[error("{name:?} is not a message type name (expected pkg/Type or pkg/msg/Type)")]
    BadTypeName { name: String },
    #[error("no definition for message type {name} (needed by {needed_by})")]
    Unknown { name: String, needed_by: String },
    #[error("message type {chain} refers to itself")]
    Recursive { chain: String },
    #[error("message type {name} nests deeper than {max} levels")]
    TooDeep { name: String, max: usize },
    #[error("message definition encoding {encoding:?} is not supported (ros2msg and ros2idl are)")]
    UnsupportedEncoding { encoding: String },
    #[error("{path}: {why}")]
    Io { path: String, why: String },
}

/// `pkg/Type` as `pkg/msg/Type`; `pkg/msg/Type`, `pkg/srv/Type`,
/// `pkg/action/Type` as they are. `None` for anything else.
pub fn full_type_name(name: &str) -> Option<String> {
    let name = name.trim();
    let parts: Vec<&str> = name.split('/').collect();
    let ok = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    match parts.as_slice() {
        [pkg, ty] if ok(pkg) && ok(ty) => Some(format!("{pkg}/msg/{ty}")),
        [pkg, kind, ty] if ok(pkg) && ok(kind) && ok(ty) => Some(name.to_owned()),
        _ => None,
    }
}

fn package_of(full: &str) -> &str {
    full.split('/').next().unwrap_or("")
}

// ---------------------------------------------------------------- ros2msg

/// Whether `line` separates the sections of a concatenated schema.
fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.bytes().all(|b| b == b'=')
}

/// Parses a ros2msg schema: `name`'s own text, then `MSG: pkg/Type`
/// sections. Returns every type it defines, `name` first.
pub fn parse_msg_schema(name: &str, text: &str) -> Result<Vec<MsgSpec>, DefError> {
    let top = full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
    let mut specs = Vec::new();
    let mut current = top;
    let mut body: Vec<(usize, &str)> = Vec::new();
    let mut expect_header = false;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        if is_separator(line) {
            specs.push(parse_msg_lines(&current, &body)?);
            body.clear();
            expect_header = true;
            continue;
        }
        if expect_header {
            let t = line.trim();
            if t.is_empty() {
                continue;
            }
            let Some(n) = t.strip_prefix("MSG:") else {
                return Err(DefError::BadLine {
                    type_name: current,
                    line: lineno,
                    text: line.into(),
                    why: "a section separator must be followed by `MSG: pkg/Type`",
                });
            };
            current = full_type_name(n).ok_or_else(|| DefError::BadTypeName {
                name: n.trim().into(),
            })?;
            expect_header = false;
            continue;
        }
        body.push((lineno, line));
    }
    if !expect_header {
        specs.push(parse_msg_lines(&current, &body)?);
    }
    Ok(specs)
}

/// Parses one `.msg` text of type `name` (no sections).
pub fn parse_msg(name: &str, text: &str) -> Result<MsgSpec, DefError> {
    let full = full_type_name(name).ok_or_else(|| DefError::BadTypeName { name: name.into() })?;
    let lines: Vec<(usize, &str)> = text.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
    parse_msg_lines(&full, &lines)
}

/// The byte index of the `#` that starts a comment, outside quotes.
fn comment_start(line: &str) -> Option<usize> {
    let mut quote: Option<u8> = None;
    for (i, b) in line.bytes().enumerate() {
        match (quote, b) {
            (None, b'#') => return Some(i),
            (None, b'"' | b'\'') => quote = Some(b),
            (Some(q), _) if b == q => quote = None,
            _ => {}
        }
    }
    None
}

fn parse_msg_lines(name: &str, lines: &[(usize, &str)]) -> Result<MsgSpec, DefError> {
    let pkg = package_of(name).to_owned();
    let mut spec = MsgSpec {
        name: name.to_owned(),
        fields: Vec::new(),
        constants: Vec::new(),
    };
    for &(lineno, raw) in lines {
        let bad = |why: &'static str| DefError::BadLine {
            type_name: name.to_owned(),
            line: lineno,
            text: raw.to_owned(),
            why,
        };
        let code = match comment_start(raw) {
            Some(i) => &raw[..i],
            None => raw,
        };
        let code = code.trim();
        if code.is_empty() {
            continue;
        }
        let (ty_text, rest) = code
            .split_once(|c: char| c.is_whitespace())
            .ok_or_else(|| bad("expected `type name`"))?;
        let rest = rest.trim();
        let ty = parse_msg_type(ty_text, &pkg).map_err(bad)?;
        // A constant: `TYPE NAME=value` (a `#` inside quotes was kept above).
        if let Some((cname, value)) = rest.split_once('=') {
            let cname = cname.trim();
            if !is_identifier(cname) {
                return Err(bad("bad constant name"));
            }
            if ty.array != ArrayKind::Single {
                return Err(bad("a constant cannot be an array"));
            }
            if matches!(ty.base, BaseType::Message(_)) {
                return Err(bad("a constant must have a primitive type"));
            }
            spec.constants.push(Constant {
                name: cname.to_owned(),
                ty: ty.base,
                value: value.trim().to_owned(),
            });
            continue;
        }
        let (fname, default) = match rest.split_once(|c: char| c.is_whitespace()) {
            Some((n, d)) => (n, Some(d.trim().to_owned())),
            None => (rest, None),
        };
        if !is_identifier(fname) {
            return Err(bad("bad field name"));
        }
        spec.fields.push(Field {
            name: fname.to_owned(),
            ty,
            default,
        });
    }
    Ok(spec)
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn parse_bound(text: &str) -> Result<usize, &'static str> {
    let n: usize = text
        .trim()
        .parse()
        .map_err(|_| "bad array or string bound")?;
    if n > MAX_FIXED_ARRAY {
        return Err("array or string bound too large");
    }
    Ok(n)
}

/// `float64[<=3]`, `string<=10[]`, `geometry_msgs/Point[2]`, `Header`, ...
fn parse_msg_type(text: &str, pkg: &str) -> Result<FieldType, &'static str> {
    let (base_text, array) = match text.split_once('[') {
        None => (text, ArrayKind::Single),
        Some((base, rest)) => {
            let inner = rest.strip_suffix(']').ok_or("unclosed `[`")?;
            let array = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(b) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_bound(b)?)
            } else {
                let n = parse_bound(inner)?;
                if n == 0 {
                    return Err("a fixed array must have at least one element");
                }
                ArrayKind::Fixed(n)
            };
            (base, array)
        }
    };
    let base = if let Some(p) = Primitive::from_msg_name(base_text) {
        BaseType::Primitive(p)
    } else if base_text == "string" {
        BaseType::String { bound: None }
    } else if base_text == "wstring" {
        BaseType::WString { bound: None }
    } else if let Some(b) = base_text.strip_prefix("string<=") {
        BaseType::String {
            bound: Some(parse_bound(b)?),
        }
    } else if let Some(b) = base_text.strip_prefix("wstring<=") {
        BaseType::WString {
            bound: Some(parse_bound(b)?),
        }
    } else {
        BaseType::Message(message_ref(base_text, pkg).ok_or("unknown field type")?)
    };
    Ok(FieldType { base, array })
}

/// The full name a field's type refers to, from within package `pkg`.
fn message_ref(text: &str, pkg: &str) -> Option<String> {
    match text {
        "Header" => Some("std_msgs/msg/Header".into()),
        // ROS 1 names rosbags accepts too.
        "time" => Some("builtin_interfaces/msg/Time".into()),
        "duration" => Some("builtin_interfaces/msg/Duration".into()),
        _ if text.contains('/') => full_type_name(text),
        _ if is_identifier(text) && !pkg.is_empty() => Some(format!("{pkg}/msg/{text}")),
        _ => None,
    }
}

// ---------------------------------------------------------------- ros2idl

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// A literal (number, string, char), as written.
    Lit(String),
    Punct(char),
    /// `::`
    Scope,
}

fn tokenize_idl(text: &str) -> Result<Vec<(usize, Tok)>, DefError> {
    let mut toks = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    let mut line = 1;
    let mut line_start = true;
    while i < bytes.len() {
        let b = bytes[i];
        if b == b'\n' {
            line += 1;
            line_start = true;
            i += 1;
            continue;
        }
        if b.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        // Preprocessor lines (#include, #ifndef, ...) carry nothing we need.
        if b == b'#' && line_start {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        line_start = false;
        if text[i..].starts_with("//") {
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        if text[i..].starts_with("/*") {
            let end = text[i + 2..].find("*/").ok_or_else(|| DefError::BadIdl {
                line,
                near: "/*".into(),
                why: "unclosed comment".into(),
            })?;
            line += text[i..i + 2 + end].matches('\n').count();
            i += end + 4;
            continue;
        }
        if text[i..].starts_with("::") {
            toks.push((line, Tok::Scope));
            i += 2;
            continue;
        }
        if b.is_ascii_alphabetic() || b == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            toks.push((line, Tok::Ident(text[start..i].to_owned())));
            continue;
        }
        if b.is_ascii_digit() || (b == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            let start = i;
            i += 1;
            while i < bytes.len()
                && (bytes[i].is_ascii_alphanumeric()
                    || bytes[i] == b'.'
                    || ((bytes[i] == b'-' || bytes[i] == b'+')
                        && matches!(bytes[i - 1], b'e' | b'E')))
            {
                i += 1;
            }
            toks.push((line, Tok::Lit(text[start..i].to_owned())));
            continue;
        }
        if b == b'"' || b == b'\'' {
            let start = i;
            i += 1;
            while i < bytes.len() && bytes[i] != b {
                if bytes[i] == b'\\' {
                    i += 1;
                }
                if bytes.get(i) == Some(&b'\n') {
                    line += 1;
                }
                i += 1;
            }
            i = (i + 1).min(bytes.len());
            toks.push((line, Tok::Lit(text[start..i].to_owned())));
            continue;
        }
        // Multi-byte UTF-8 outside strings and comments is not IDL.
        let c = text[i..].chars().next().expect("i is on a char boundary");
        toks.push((line, Tok::Punct(c)));
        i += c.len_utf8();
    }
    Ok(toks)
}

/// How deep `module`s and `sequence<`s may nest in a ros2idl text: the
/// registry's bound on nested message types ([`crate::registry::MAX_DEPTH`]),
/// so that no text can overflow the parser's stack.
pub const MAX_IDL_DEPTH: usize = crate::registry::MAX_DEPTH;

struct IdlParser {
    toks: Vec<(usize, Tok)>,
    pos: usize,
    /// Nested `sequence<`s being parsed.
    sequence_depth: usize,
    modules: Vec<String>,
    /// typedefs by scoped name (`pkg::msg::name`) and by bare name.
    typedefs: Vec<(Vec<String>, FieldType)>,
    specs: Vec<MsgSpec>,
    /// Constants of `Type_Constants` modules, by the type's full name.
    constants: Vec<(String, Constant)>,
}

impl IdlParser {
    fn line(&self) -> usize {
        self.toks
            .get(self.pos.min(self.toks.len().saturating_sub(1)))
            .map_or(0, |t| t.0)
    }

    fn err(&self, why: impl Into<String>) -> DefError {
        let near = self
            .toks
            .get(self.pos)
            .map_or_else(|| "end of text".to_owned(), |(_, t)| format!("{t:?}"));
        DefError::BadIdl {
            line: self.line(),
            near,
            why: why.into(),
        }
    }

    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.1)
    }

    fn bump(&mut self) -> Option<Tok> {
        let t = self.toks.get(self.pos).map(|t| t.1.clone());
        self.pos += 1;
        t
    }

    fn eat_punct(&mut self, c: char) -> bool {
        if self.peek() == Some(&Tok::Punct(c)) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn expect_punct(&mut self, c: char) -> Result<(), DefError> {
        if self.eat_punct(c) {
            Ok(())
        } else {
            Err(self.err(format!("expected `{c}`")))
        }
    }

    fn ident(&mut self) -> Result<String, DefError> {
        match self.bump() {
            Some(Tok::Ident(s)) => Ok(s),
            _ => {
                self.pos -= 1;
                Err(self.err("expected a name"))
            }
        }
    }

    fn eat_keyword(&mut self, kw: &str) -> bool {
        if matches!(self.peek(), Some(Tok::Ident(s)) if s == kw) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    /// Skips `@name` or `@name(...)`; returns the name and the raw text
    /// between the parentheses.
    fn annotation(&mut self) -> Result<Option<(String, Vec<Tok>)>, DefError> {
        if !self.eat_punct('@') {
            return Ok(None);
        }
        let name = self.ident()?;
        let mut args = Vec::new();
        if self.eat_punct('(') {
            let mut depth = 1;
            loop {
                match self.bump() {
                    None => return Err(self.err("unclosed annotation")),
                    Some(Tok::Punct('(')) => depth += 1,
                    Some(Tok::Punct(')')) => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    Some(t) => args.push(t),
                }
            }
        }
        Ok(Some((name, args)))
    }

    fn definitions(&mut self, until_close: bool) -> Result<(), DefError> {
        loop {
            // Annotations on modules, structs and typedefs carry nothing we need.
            while self.annotation()?.is_some() {}
            match self.peek() {
                None if !until_close => return Ok(()),
                None => return Err(self.err("expected `}`")),
                Some(Tok::Punct('}')) if until_close => {
                    self.pos += 1;
                    self.eat_punct(';');
                    return Ok(());
                }
                Some(Tok::Punct(';')) => {
                    self.pos += 1;
                }
                Some(Tok::Ident(kw)) => match kw.as_str() {
                    "module" => {
                        self.pos += 1;
                        if self.modules.len() >= MAX_IDL_DEPTH {
                            return Err(self
                                .err(format!("modules nest deeper than {MAX_IDL_DEPTH} levels")));
                        }
                        let name = self.ident()?;
                        self.expect_punct('{')?;
                        self.modules.push(name);
                        self.definitions(true)?;
                        self.modules.pop();
                    }
                    "struct" => self.structure()?,
                    "typedef" => self.typedef()?,
                    "const" => self.constant()?,
                    "enum" | "union" => self.skip_block()?,
                    _ => return Err(self.err("expected module, struct, typedef or const")),
                },
                Some(_) => return Err(self.err("expected a definition")),
            }
        }
    }

    fn skip_block(&mut self) -> Result<(), DefError> {
        while !self.eat_punct('{') {
            if self.bump().is_none() {
                return Err(self.err("expected `{`"));
            }
        }
        let mut depth = 1;
        while depth > 0 {
            match self.bump() {
                None => return Err(self.err("unclosed block")),
                Some(Tok::Punct('{')) => depth += 1,
                Some(Tok::Punct('}')) => depth -= 1,
                _ => {}
            }
        }
        self.eat_punct(';');
        Ok(())
    }

    fn full_name(&self, name: &str) -> String {
        let mut parts = self.modules.clone();
        parts.push(name.to_owned());
        parts.join("/")
    }

    fn structure(&mut self) -> Result<(), DefError> {
        self.pos += 1; // struct
        let name = self.ident()?;
        if self.eat_punct(';') {
            return Ok(()); // forward declaration
        }
        self.expect_punct('{')?;
        let mut fields = Vec::new();
        loop {
            let mut default = None;
            while let Some((ann, args)) = self.annotation()? {
                if ann == "default" {
                    default = args.iter().rev().find_map(|t| match t {
                        Tok::Lit(s) | Tok::Ident(s) if s != "value" => Some(s.clone()),
                        _ => None,
                    });
                }
            }
            if self.eat_punct('}') {
                self.eat_punct(';');
                break;
            }
            let ty = self.type_spec()?;
            loop {
                let fname = self.ident()?;
                let ty = self.array_dims(ty.clone())?;
                fields.push(Field {
                    name: fname,
                    ty,
                    default: default.clone(),
                });
                if !self.eat_punct(',') {
                    break;
                }
            }
            self.expect_punct(';')?;
        }
        let full = self.full_name(&name);
        self.specs.push(MsgSpec {
            name: full,
            fields,
            constants: Vec::new(),
        });
        Ok(())
    }

    /// `name[3][4]` dims after a declarator (one dimension supported).
    fn array_dims(&mut self, ty: FieldType) -> Result<FieldType, DefError> {
        if !self.eat_punct('[') {
            return Ok(ty);
        }
        let n = match self.bump() {
            Some(Tok::Lit(n)) => parse_bound(&n).map_err(|w| self.err(w))?,
            _ => return Err(self.err("expected an array size")),
        };
        self.expect_punct(']')?;
        if n == 0 {
            return Err(self.err("a fixed array must have at least one element"));
        }
        if ty.array != ArrayKind::Single || self.peek() == Some(&Tok::Punct('[')) {
            return Err(self.err("arrays of arrays are not supported"));
        }
        Ok(FieldType {
            base: ty.base,
            array: ArrayKind::Fixed(n),
        })
    }

    fn typedef(&mut self) -> Result<(), DefError> {
        self.pos += 1; // typedef
        let ty = self.type_spec()?;
        let name = self.ident()?;
        let ty = self.array_dims(ty)?;
        self.expect_punct(';')?;
        let mut scoped = self.modules.clone();
        scoped.push(name);
        self.typedefs.push((scoped, ty));
        Ok(())
    }

    fn constant(&mut self) -> Result<(), DefError> {
        self.pos += 1; // const
        let ty = self.type_spec()?;
        let name = self.ident()?;
        self.expect_punct('=')?;
        let mut value = String::new();
        while let Some(t) = self.peek() {
            if *t == Tok::Punct(';') {
                break;
            }
            match self.bump().expect("peeked") {
                Tok::Ident(s) | Tok::Lit(s) => value.push_str(&s),
                Tok::Punct(c) => value.push(c),
                Tok::Scope => value.push_str("::"),
            }
        }
        self.expect_punct(';')?;
        // `module Type_Constants { const ... }` holds the constants of Type.
        if let Some(owner) = self
            .modules
            .last()
            .and_then(|m| m.strip_suffix("_Constants"))
        {
            let mut parts = self.modules[..self.modules.len() - 1].to_vec();
            parts.push(owner.to_owned());
            self.constants.push((
                parts.join("/"),
                Constant {
                    name,
                    ty: ty.base,
                    value,
                },
            ));
        }
        Ok(())
    }

    fn scoped_name(&mut self) -> Result<Vec<String>, DefError> {
        let mut parts = Vec::new();
        self.eat_scope();
        parts.push(self.ident()?);
        while self.eat_scope() {
            parts.push(self.ident()?);
        }
        Ok(parts)
    }

    fn eat_scope(&mut self) -> bool {
        if self.peek() == Some(&Tok::Scope) {
            self.pos += 1;
            true
        } else {
            false
        }
    }

    fn type_spec(&mut self) -> Result<FieldType, DefError> {
        let single = |base| FieldType {
            base,
            array: ArrayKind::Single,
        };
        if self.eat_keyword("sequence") {
            self.expect_punct('<')?;
            if self.sequence_depth >= MAX_IDL_DEPTH {
                return Err(self.err(format!("sequences nest deeper than {MAX_IDL_DEPTH} levels")));
            }
            self.sequence_depth += 1;
            let inner = self.type_spec();
            self.sequence_depth -= 1;
            let inner = inner?;
            if inner.array != ArrayKind::Single {
                return Err(self.err("sequences of arrays are not supported"));
            }
            let array = if self.eat_punct(',') {
                match self.bump() {
                    Some(Tok::Lit(n)) => {
                        ArrayKind::Bounded(parse_bound(&n).map_err(|w| self.err(w))?)
                    }
                    _ => return Err(self.err("expected a sequence bound")),
                }
            } else {
                ArrayKind::Unbounded
            };
            self.expect_punct('>')?;
            return Ok(FieldType {
                base: inner.base,
                array,
            });
        }
        for (kw, wide) in [("string", false), ("wstring", true)] {
            if self.eat_keyword(kw) {
                let bound = if self.eat_punct('<') {
                    let n = match self.bump() {
                        Some(Tok::Lit(n)) => parse_bound(&n).map_err(|w| self.err(w))?,
                        _ => return Err(self.err("expected a string bound")),
                    };
                    self.expect_punct('>')?;
                    Some(n)
                } else {
                    None
                };
                return Ok(single(if wide {
                    BaseType::WString { bound }
                } else {
                    BaseType::String { bound }
                }));
            }
        }
        let parts = self.scoped_name()?;
        let prim = |p| Ok(single(BaseType::Primitive(p)));
        if parts.len() == 1 {
            match parts[0].as_str() {
                "boolean" => return prim(Primitive::Bool),
                "octet" => return prim(Primitive::Byte),
                "char" | "wchar" => return prim(Primitive::Char),
                "int8" => return prim(Primitive::I8),
                "uint8" => return prim(Primitive::U8),
                "int16" | "short" => return prim(Primitive::I16),
                "uint16" => return prim(Primitive::U16),
                "int32" => return prim(Primitive::I32),
                "uint32" => return prim(Primitive::U32),
                "int64" => return prim(Primitive::I64),
                "uint64" => return prim(Primitive::U64),
                "float" => return prim(Primitive::F32),
                "double" => return prim(Primitive::F64),
                "long" => {
                    if self.eat_keyword("long") {
                        return prim(Primitive::I64);
                    }
                    if self.eat_keyword("double") {
                        return Err(self.err("long double is not supported"));
                    }
                    return prim(Primitive::I32);
                }
                "unsigned" => {
                    if self.eat_keyword("short") {
                        return prim(Primitive::U16);
                    }
                    if self.eat_keyword("long") {
                        if self.eat_keyword("long") {
                            return prim(Primitive::U64);
                        }
                        return prim(Primitive::U32);
                    }
                    return Err(self.err("expected short or long after unsigned"));
                }
                _ => {}
            }
        }
        // A typedef, innermost module scope first.
        if let Some(ty) = self.lookup_typedef(&parts) {
            return Ok(ty);
        }
        let name = if parts.len() == 1 {
            self.full_name(&parts[0])
        } else {
            parts.join("/")
        };
        Ok(single(BaseType::Message(name)))
    }

    fn lookup_typedef(&self, parts: &[String]) -> Option<FieldType> {
        for depth in (0..=self.modules.len()).rev() {
            let mut scoped = self.modules[..depth].to_vec();
            scoped.extend_from_slice(parts);
            if let Some((_, ty)) = self.typedefs.iter().rev().find(|(n, _)| *n == scoped) {
                return Some(ty.clone());
            }
        }
        None
    }
}

/// Parses a ros2idl text: every struct it defines, with the constants of
/// its `Type_Constants` module. `IDL:` section lines and separators are
/// skipped, so a whole embedded schema parses in one call.
pub fn parse_idl(text: &str) -> Result<Vec<MsgSpec>, DefError> {
    // Section headers are not IDL; blank them out but keep line numbers.
    let cleaned: String = text
        .lines()
        .map(|l| {
            if is_separator(l) || l.trim_start().starts_with("IDL:") {
                ""
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let mut p = IdlParser {
        toks: tokenize_idl(&cleaned)?,
        pos: 0,
        sequence_depth: 0,
        modules: Vec::new(),
        typedefs: Vec::new(),
        specs: Vec::new(),
        constants: Vec::new(),
    };
    p.definitions(false)?;
    let mut specs = p.specs;
    for (owner, c) in p.constants {
        if let Some(spec) = specs.iter_mut().find(|s| s.name == owner) {
            spec.constants.push(c);
        }
    }
    Ok(specs)
}

/// Parses a schema in `encoding` (`ros2msg` or `ros2idl`); `name` is the
/// top-level type (a ros2msg text does not name it).
pub fn parse_schema(name: &str, encoding: &str, text: &str) -> Result<Vec<MsgSpec>, DefError> {
    match encoding {
        "ros2msg" | "" => parse_msg_schema(name, text),
        "ros2idl" => parse_idl(text),
        other => Err(DefError::UnsupportedEncoding {
            encoding: other.to_owned(),
        }),
    }
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.base {
            BaseType::Primitive(p) => f.write_str(p.msg_name())?,
            BaseType::String { bound: None } => f.write_str("string")?,
            BaseType::String { bound: Some(n) } => write!(f, "string<={n}")?,
            BaseType::WString { bound: None } => f.write_str("wstring")?,
            BaseType::WString { bound: Some(n) } => write!(f, "wstring<={n}")?,
            BaseType::Message(m) => f.write_str(m)?,
        }
        match self.array {
            ArrayKind::Single => Ok(()),
            ArrayKind::Fixed(n) => write!(f, "[{n}]"),
            ArrayKind::Bounded(n) => write!(f, "[<={n}]"),
            ArrayKind::Unbounded => f.write_str("[]"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ty(base: BaseType, array: ArrayKind) -> FieldType {
        FieldType { base, array }
    }

    fn prim(p: Primitive) -> BaseType {
        BaseType::Primitive(p)
    }

    #[test]
    fn msg_fields_constants_defaults_bounds_and_arrays_parse() {
        let text = "\
# a comment line
int32 X=3            # constant
string NAME=\"a # b\"  # the value keeps the quoted hash
float64 w 1          # default
string<=10 label
int32[<=5] small
uint8[] data
float64[3] xyz
geometry_msgs/Point p
Header header
Other same_pkg
bool flag true
char c
byte b
string<=4[<=2] tags
";
        let spec = parse_msg("my_pkg/msg/Thing", text).unwrap();
        assert_eq!(spec.name, "my_pkg/msg/Thing");
        assert_eq!(
            spec.constants,
            [
                Constant {
                    name: "X".into(),
                    ty: prim(Primitive::I32),
                    value: "3".into()
                },
                Constant {
                    name: "NAME".into(),
                    ty: BaseType::String { bound: None },
                    value: "\"a # b\"".into()
                },
            ]
        );
        let fields: Vec<_> = spec
            .fields
            .iter()
            .map(|f| (f.name.as_str(), f.ty.clone(), f.default.as_deref()))
            .collect();
        use ArrayKind::*;
        assert_eq!(
            fields,
            [
                ("w", ty(prim(Primitive::F64), Single), Some("1")),
                (
                    "label",
                    ty(BaseType::String { bound: Some(10) }, Single),
                    None
                ),
                ("small", ty(prim(Primitive::I32), Bounded(5)), None),
                ("data", ty(prim(Primitive::U8), Unbounded), None),
                ("xyz", ty(prim(Primitive::F64), Fixed(3)), None),
                (
                    "p",
                    ty(BaseType::Message("geometry_msgs/msg/Point".into()), Single),
                    None
                ),
                (
                    "header",
                    ty(BaseType::Message("std_msgs/msg/Header".into()), Single),
                    None
                ),
                (
                    "same_pkg",
                    ty(BaseType::Message("my_pkg/msg/Other".into()), Single),
                    None
                ),
                ("flag", ty(prim(Primitive::Bool), Single), Some("true")),
                ("c", ty(prim(Primitive::Char), Single), None),
                ("b", ty(prim(Primitive::Byte), Single), None),
                (
                    "tags",
                    ty(BaseType::String { bound: Some(4) }, Bounded(2)),
                    None
                ),
            ]
        );
    }

    #[test]
    fn msg_schema_sections_each_become_a_type() {
        let text = format!(
            "std_msgs/Header header\nPoint p\n{sep}\nMSG: std_msgs/Header\n\
             builtin_interfaces/Time stamp\nstring frame_id\n{sep}\n\
             MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
            sep = "=".repeat(80)
        );
        let specs = parse_msg_schema("geometry_msgs/PointStamped", &text).unwrap();
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "geometry_msgs/msg/PointStamped",
                "std_msgs/msg/Header",
                "builtin_interfaces/msg/Time"
            ]
        );
        assert_eq!(
            specs[0].fields[1].ty.base,
            BaseType::Message("geometry_msgs/msg/Point".into())
        );
        assert_eq!(specs[2].fields.len(), 2);
    }

    #[test]
    fn malformed_msg_lines_are_errors_naming_the_line() {
        for (text, line) in [
            ("int32\n", 1),
            ("int32 a\nfloat64[ b\n", 2),
            ("int32 9bad\n", 1),
            ("uint8[0] none\n", 1),
            ("foo/bar/baz/qux x\n", 1),
            ("int32[] X=1\n", 1),
        ] {
            match parse_msg("p/T", text) {
                Err(DefError::BadLine { line: l, .. }) => assert_eq!(l, line, "{text:?}"),
                other => panic!("{text:?}: {other:?}"),
            }
        }
        assert!(matches!(
            parse_msg_schema("p/T", &format!("int32 a\n{}\nint32 b\n", "=".repeat(80))),
            Err(DefError::BadLine { line: 3, .. })
        ));
    }

    const ODOM_IDL: &str = r#"
================================================================================
IDL: nav_msgs/msg/Odometry
// generated from rosidl_adapter/resource/msg.idl.em
#include "geometry_msgs/msg/PoseWithCovariance.idl"
#include "std_msgs/msg/Header.idl"

module nav_msgs {
  module msg {
    @verbatim (language="comment", text=
      "This represents an estimate of a position and velocity in free space.")
    struct Odometry {
      std_msgs::msg::Header header;
      string child_frame_id;
      geometry_msgs::msg::PoseWithCovariance pose;
    };
  };
};
================================================================================
IDL: geometry_msgs/msg/PoseWithCovariance
module geometry_msgs {
  module msg {
    typedef double double__36[36];
    struct PoseWithCovariance {
      geometry_msgs::msg::Pose pose;
      double__36 covariance;
    };
  };
};
================================================================================
IDL: my_pkg/msg/Kinds
module my_pkg {
  module msg {
    module Kinds_Constants {
      const uint8 MODE_A = 1;
      const string NAME = "x;y";
    };
    /* block
       comment */
    struct Kinds {
      @default (value=7)
      int32 a;
      sequence<float, 3> bounded;
      sequence<my_pkg::msg::Other> others;
      string<5> short_name;
      unsigned long long big;
      long long signed_big;
      boolean flag;
      octet raw[4];
      uint8 structure_needs_at_least_one_member;
    };
  };
};
"#;

    #[test]
    fn idl_modules_structs_typedefs_sequences_and_constants_parse() {
        let specs = parse_idl(ODOM_IDL).unwrap();
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "nav_msgs/msg/Odometry",
                "geometry_msgs/msg/PoseWithCovariance",
                "my_pkg/msg/Kinds"
            ]
        );
        assert_eq!(
            specs[0].fields[0].ty.base,
            BaseType::Message("std_msgs/msg/Header".into())
        );
        assert_eq!(
            specs[1].fields[1].ty,
            ty(prim(Primitive::F64), ArrayKind::Fixed(36))
        );
        let k = &specs[2];
        let tys: Vec<String> = k.fields.iter().map(|f| f.ty.to_string()).collect();
        assert_eq!(
            tys,
            [
                "int32",
                "float32[<=3]",
                "my_pkg/msg/Other[]",
                "string<=5",
                "uint64",
                "int64",
                "bool",
                "byte[4]",
                "uint8"
            ]
        );
        assert_eq!(k.fields[0].default.as_deref(), Some("7"));
        assert_eq!(
            k.constants,
            [
                Constant {
                    name: "MODE_A".into(),
                    ty: prim(Primitive::U8),
                    value: "1".into()
                },
                Constant {
                    name: "NAME".into(),
                    ty: BaseType::String { bound: None },
                    value: "\"x;y\"".into()
                },
            ]
        );
    }

    #[test]
    fn idl_nested_past_the_bound_is_an_error_not_a_stack_overflow() {
        let modules = |n: usize| {
            let (open, close) = ("module m { ".repeat(n), "};".repeat(n));
            format!("{open}struct T {{ int32 x; }};{close}")
        };
        let sequences = |n: usize| {
            let (open, close) = ("sequence<".repeat(n), ">".repeat(n));
            format!("module p {{ module msg {{ struct T {{ {open}int32{close} x; }}; }}; }};")
        };
        for (text, what) in [
            (modules(100_000), "modules"),
            (sequences(100_000), "sequences"),
        ] {
            let e = parse_idl(&text).unwrap_err().to_string();
            assert!(
                e.contains(&format!("{what} nest deeper than 32 levels")),
                "{e}"
            );
        }
        // At the bound, modules still parse.
        assert_eq!(parse_idl(&modules(MAX_IDL_DEPTH)).unwrap().len(), 1);
    }

    #[test]
    fn malformed_idl_is_an_error_not_a_panic() {
        for text in [
            "module a {",
            "module a { struct B { int32 x } };",
            "struct { };",
            "module a { struct B { sequence<int32 x; }; };",
            "/* never closed",
            "module a { struct B { int32 x[0]; }; };",
            "module a { struct B { int32 x[99999999999]; }; };",
            "@",
        ] {
            assert!(parse_idl(text).is_err(), "{text:?}");
        }
    }

    #[test]
    fn type_names_take_the_msg_form() {
        assert_eq!(full_type_name("a/B").as_deref(), Some("a/msg/B"));
        assert_eq!(full_type_name("a/msg/B").as_deref(), Some("a/msg/B"));
        assert_eq!(
            full_type_name("a/action/B_Goal").as_deref(),
            Some("a/action/B_Goal")
        );
        assert_eq!(full_type_name("B"), None);
        assert_eq!(full_type_name("a//B"), None);
        assert_eq!(full_type_name("a/b/c/d"), None);
    }
}
