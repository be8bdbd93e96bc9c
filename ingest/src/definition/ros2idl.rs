//! ros2idl: `module pkg { module msg { struct Type { ... }; }; };`, typedefs,
//! `sequence<T>` / `sequence<T, N>`, `string<N>`, arrays `T name[N]`,
//! `const` in `Type_Constants` modules, annotations skipped, sections opened
//! by `IDL: pkg/msg/Type`.

use super::{
    is_separator, parse_bound, ArrayKind, BaseType, Constant, DefError, Field, FieldType, MsgSpec,
    Primitive, MAX_DEPTH,
};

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
/// bound on nested message types ([`MAX_DEPTH`]), so that no text can
/// overflow the parser's stack.
pub(crate) const MAX_IDL_DEPTH: usize = MAX_DEPTH;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::definition::{prim, ty};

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
}
