//! The ROS 2 `.msg` grammar and rosbag2's `ros2msg` schema encoding.
//!
//! [`parse_msg`] parses one `.msg` text (comments, constants, default values,
//! fixed / bounded / unbounded arrays, bounded strings, every builtin type
//! including `wstring` and the `byte` / `char` / `octet` aliases);
//! [`Schema::parse`] parses a complete `ros2msg` schema (the root text, then
//! each dependency after a line of 80 `=` and `MSG: pkg/Type`);
//! [`full_definition`] builds such a schema from `.msg` texts the way
//! rosbag2's `LocalMessageDefinitionSource` does. No I/O.

use std::collections::{BTreeMap, BTreeSet};

/// The line of 80 `=` that introduces each dependency in a `ros2msg` schema.
pub const SEPARATOR: &str =
    "================================================================================";

/// A `.msg` text or `ros2msg` schema that does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{type_name}, line {line}: {message}")]
pub struct MsgDefError {
    /// The message type whose text is wrong (`pkg/Type`).
    pub type_name: String,
    /// 1-based line within that type's text (0: the schema as a whole).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

/// A builtin (primitive) field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    /// `bool`: one byte, 0 or 1.
    Bool,
    /// `byte` / `octet`: one unsigned byte.
    Byte,
    /// `char`: one unsigned byte (ROS 2).
    Char,
    /// `int8`.
    Int8,
    /// `uint8`.
    UInt8,
    /// `int16`.
    Int16,
    /// `uint16`.
    UInt16,
    /// `int32`.
    Int32,
    /// `uint32`.
    UInt32,
    /// `int64`.
    Int64,
    /// `uint64`.
    UInt64,
    /// `float32`.
    Float32,
    /// `float64`.
    Float64,
}

impl Primitive {
    /// The primitive named `name` in a `.msg` file, if it is one.
    pub fn from_name(name: &str) -> Option<Primitive> {
        Some(match name {
            "bool" => Primitive::Bool,
            "byte" | "octet" => Primitive::Byte,
            "char" => Primitive::Char,
            "int8" => Primitive::Int8,
            "uint8" => Primitive::UInt8,
            "int16" => Primitive::Int16,
            "uint16" => Primitive::UInt16,
            "int32" => Primitive::Int32,
            "uint32" => Primitive::UInt32,
            "int64" => Primitive::Int64,
            "uint64" => Primitive::UInt64,
            "float32" => Primitive::Float32,
            "float64" => Primitive::Float64,
            _ => return None,
        })
    }

    /// Size on the wire (and CDR alignment), bytes.
    pub fn size(self) -> usize {
        match self {
            Primitive::Bool | Primitive::Byte | Primitive::Char | Primitive::Int8 | Primitive::UInt8 => 1,
            Primitive::Int16 | Primitive::UInt16 => 2,
            Primitive::Int32 | Primitive::UInt32 | Primitive::Float32 => 4,
            Primitive::Int64 | Primitive::UInt64 | Primitive::Float64 => 8,
        }
    }
}

/// The element type of a field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    /// A builtin number or bool.
    Primitive(Primitive),
    /// `string` or `string<=N` (bound in bytes).
    String(Option<usize>),
    /// `wstring` or `wstring<=N` (bound in characters).
    WString(Option<usize>),
    /// Another message, `pkg/Type` (relative names resolved to the package).
    Message(String),
}

/// Array-ness of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// A single value.
    Scalar,
    /// `T[N]`: exactly N elements, no length on the wire.
    Fixed(usize),
    /// `T[<=N]`: at most N elements, length on the wire.
    Bounded(usize),
    /// `T[]`: any number of elements, length on the wire.
    Unbounded,
}

/// A field's type: element type and array-ness.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    /// Element type.
    pub base: BaseType,
    /// Array-ness.
    pub array: ArrayKind,
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Field name (shared with every decoded value of the field).
    pub name: std::sync::Arc<str>,
    /// Field type.
    pub ty: FieldType,
    /// Default value as written (text), if any.
    pub default: Option<String>,
    /// 1-based line of the field in its text (in a schema: in the whole schema).
    pub line: usize,
}

/// One constant of a message (`int32 ADD=0`).
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    /// Constant name.
    pub name: String,
    /// Constant type.
    pub ty: FieldType,
    /// Value as written (text).
    pub value: String,
}

/// A parsed `.msg` text.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MsgSpec {
    /// Fields, in wire order.
    pub fields: Vec<Field>,
    /// Constants (not on the wire).
    pub constants: Vec<Constant>,
}

/// `pkg/msg/Type` or `pkg/Type` to `pkg/Type`.
pub fn normalize_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

/// The package of `pkg/Type` or `pkg/msg/Type` ("" when there is none).
pub fn package_of(name: &str) -> &str {
    name.split('/').next().filter(|_| name.contains('/')).unwrap_or("")
}

fn valid_name(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Strips a comment (`#` outside quotes) from a line.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '#') => return &line[..i],
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            _ => {}
        }
    }
    line
}

fn parse_bound(s: &str) -> Option<usize> {
    s.trim().parse::<usize>().ok()
}

/// Parses a type token (`float64`, `string<=8`, `geometry_msgs/Point[]`, `Fragment[<=3]`).
fn parse_type(token: &str, package: &str) -> Result<FieldType, String> {
    let (base_text, array) = match token.find('[') {
        None => (token, ArrayKind::Scalar),
        Some(i) => {
            let inner = token[i + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("unclosed array bracket in '{token}'"))?;
            let array = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_bound(n).ok_or_else(|| format!("bad array bound in '{token}'"))?)
            } else {
                ArrayKind::Fixed(parse_bound(inner).ok_or_else(|| format!("bad array size in '{token}'"))?)
            };
            (&token[..i], array)
        }
    };
    let base = if let Some(p) = Primitive::from_name(base_text) {
        BaseType::Primitive(p)
    } else if base_text == "string" {
        BaseType::String(None)
    } else if base_text == "wstring" {
        BaseType::WString(None)
    } else if let Some(n) = base_text.strip_prefix("string<=") {
        BaseType::String(Some(parse_bound(n).ok_or_else(|| format!("bad string bound in '{token}'"))?))
    } else if let Some(n) = base_text.strip_prefix("wstring<=") {
        BaseType::WString(Some(parse_bound(n).ok_or_else(|| format!("bad wstring bound in '{token}'"))?))
    } else {
        let parts: Vec<&str> = base_text.split('/').collect();
        let full = match parts.as_slice() {
            [ty] if valid_name(ty) => {
                if *ty == "Header" && package != "std_msgs" {
                    "std_msgs/Header".to_string()
                } else if package.is_empty() {
                    return Err(format!("relative type '{ty}' outside a package"));
                } else {
                    format!("{package}/{ty}")
                }
            }
            [pkg, ty] if valid_name(pkg) && valid_name(ty) => format!("{pkg}/{ty}"),
            [pkg, "msg", ty] if valid_name(pkg) && valid_name(ty) => format!("{pkg}/{ty}"),
            _ => return Err(format!("unknown type '{base_text}'")),
        };
        BaseType::Message(full)
    };
    Ok(FieldType { base, array })
}

/// Parses one `.msg` text of package `package` (relative type names resolve to it).
/// `type_name` (`pkg/Type`) only names the type in errors.
pub fn parse_msg(text: &str, package: &str, type_name: &str) -> Result<MsgSpec, MsgDefError> {
    let mut spec = MsgSpec::default();
    let err = |line: usize, message: String| MsgDefError { type_name: type_name.to_string(), line, message };
    let mut names = BTreeSet::new();
    for (i, raw) in text.lines().enumerate() {
        let lineno = i + 1;
        let line = strip_comment(raw).trim();
        if line.is_empty() {
            continue;
        }
        let (type_token, rest) = match line.find(char::is_whitespace) {
            Some(k) => (&line[..k], line[k..].trim_start()),
            None => return Err(err(lineno, format!("expected 'TYPE NAME', got '{line}'"))),
        };
        // A bounded type may be written with spaces: `string <= 5`? Not valid .msg; keep strict.
        let ty = parse_type(type_token, package).map_err(|m| err(lineno, m))?;
        if let Some(eq) = rest.find('=') {
            let name = rest[..eq].trim();
            let value = rest[eq + 1..].trim();
            if !valid_name(name) {
                return Err(err(lineno, format!("bad constant name '{name}'")));
            }
            if ty.array != ArrayKind::Scalar || matches!(ty.base, BaseType::Message(_)) {
                return Err(err(lineno, format!("constant '{name}' must be of a primitive or string type")));
            }
            if value.is_empty() {
                return Err(err(lineno, format!("constant '{name}' has no value")));
            }
            spec.constants.push(Constant { name: name.to_string(), ty, value: value.to_string() });
            continue;
        }
        let (name, default) = match rest.find(char::is_whitespace) {
            Some(k) => (&rest[..k], Some(rest[k..].trim().to_string())),
            None => (rest, None),
        };
        if !valid_name(name) {
            return Err(err(lineno, format!("bad field name '{name}'")));
        }
        if !names.insert(name.to_string()) {
            return Err(err(lineno, format!("duplicate field '{name}'")));
        }
        if default.is_some() && matches!(ty.base, BaseType::Message(_)) {
            return Err(err(
                lineno,
                format!("field '{name}': only builtin types take a default value (is this a field line?)"),
            ));
        }
        spec.fields.push(Field { name: name.into(), ty, default, line: lineno });
    }
    Ok(spec)
}

/// The dependencies of a `.msg` text exactly as rosbag2 finds them (the
/// first token of each line that is not a builtin type, relative names
/// prefixed with `package`), sorted as rosbag2's `std::set` sorts them.
/// This is what decides the order of sections in a `ros2msg` schema.
pub fn rosbag2_dependencies(text: &str, package: &str) -> BTreeSet<String> {
    const PRIMITIVES: [&str; 14] = [
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
        "int64", "uint64", "string",
    ];
    let mut deps = BTreeSet::new();
    for line in text.lines() {
        let t = line.trim_start();
        let end = t.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/')).unwrap_or(t.len());
        if end == 0 {
            continue;
        }
        let ty = &t[..end];
        let mut after = &t[end..];
        if after.starts_with('[') {
            match after.find(']') {
                Some(k) => after = &after[k + 1..],
                None => continue,
            }
        }
        // The type must be followed by white space (a field or constant name follows).
        if !after.starts_with([' ', '\t']) {
            continue;
        }
        if PRIMITIVES.contains(&ty) {
            continue;
        }
        if ty.contains('/') {
            deps.insert(ty.to_string());
        } else {
            deps.insert(format!("{package}/{ty}"));
        }
    }
    deps
}

/// Builds the `ros2msg` schema of `root` (`pkg/Type`) the way rosbag2 does:
/// the root's text, then, depth first over each text's sorted dependencies,
/// every type not yet written, introduced by `\n`, a line of 80 `=` and
/// `MSG: pkg/Type`. `lookup` gives the `.msg` text of a `pkg/Type`.
pub fn full_definition(
    root: &str,
    lookup: &dyn Fn(&str) -> Option<&'static str>,
) -> Result<String, MsgDefError> {
    fn append(
        name: &str,
        lookup: &dyn Fn(&str) -> Option<&'static str>,
        seen: &mut BTreeSet<String>,
        depth: usize,
        out: &mut String,
    ) -> Result<(), MsgDefError> {
        if depth > 50 {
            return Err(MsgDefError {
                type_name: name.to_string(),
                line: 0,
                message: "dependencies nest too deep".into(),
            });
        }
        let text = lookup(name).ok_or_else(|| MsgDefError {
            type_name: name.to_string(),
            line: 0,
            message: "no .msg definition embedded for this type".into(),
        })?;
        out.push_str(text);
        for dep in rosbag2_dependencies(text, package_of(name)) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(SEPARATOR);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                append(&dep, lookup, seen, depth + 1, out)?;
            }
        }
        Ok(())
    }
    let root = normalize_type_name(root);
    let mut out = String::new();
    let mut seen = BTreeSet::new();
    append(&root, lookup, &mut seen, 0, &mut out)?;
    Ok(out)
}

/// A parsed `ros2msg` schema: the root type and every type it uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Schema {
    /// The root type, `pkg/Type`.
    pub root: String,
    /// Every type's spec by `pkg/Type` (the root included).
    pub types: BTreeMap<String, MsgSpec>,
}

impl Schema {
    /// Parses the schema text of type `root` (`pkg/msg/Type` or `pkg/Type`),
    /// checking that every field type used is defined in it.
    pub fn parse(root: &str, text: &str) -> Result<Schema, MsgDefError> {
        let root = normalize_type_name(root);
        let err =
            |t: &str, line: usize, message: String| MsgDefError { type_name: t.to_string(), line, message };
        let mut sections: Vec<(String, String, usize)> = Vec::new(); // (type, text, first line)
        let mut current = (root.clone(), String::new(), 1usize);
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            let line = lines[i];
            if line.trim_end() == SEPARATOR {
                let next = lines.get(i + 1).map(|l| l.trim()).unwrap_or("");
                let Some(name) = next.strip_prefix("MSG:") else {
                    if next.starts_with("IDL:") {
                        return Err(err(
                            &root,
                            i + 2,
                            "IDL sections are not supported (ros2msg only)".into(),
                        ));
                    }
                    return Err(err(
                        &root,
                        i + 2,
                        format!("expected 'MSG: pkg/Type' after the separator, got '{next}'"),
                    ));
                };
                let name = normalize_type_name(name.trim());
                if !name.contains('/') {
                    return Err(err(&root, i + 2, format!("'MSG: {name}' names no package")));
                }
                sections.push(std::mem::replace(&mut current, (name, String::new(), i + 3)));
                i += 2;
                continue;
            }
            current.1.push_str(line);
            current.1.push('\n');
            i += 1;
        }
        sections.push(current);
        let mut types = BTreeMap::new();
        for (name, body, first) in sections {
            let mut spec = parse_msg(&body, package_of(&name), &name).map_err(|mut e| {
                e.line += first - 1;
                e.type_name = format!("{} (schema of {root})", e.type_name);
                e
            })?;
            for f in &mut spec.fields {
                f.line += first - 1;
            }
            // A type may appear twice (some writers repeat); the first wins.
            types.entry(name).or_insert(spec);
        }
        let schema = Schema { root: root.clone(), types };
        schema.check()?;
        Ok(schema)
    }

    /// Every message field refers to a defined type, and no type contains itself.
    fn check(&self) -> Result<(), MsgDefError> {
        for (name, spec) in &self.types {
            for f in &spec.fields {
                if let BaseType::Message(t) = &f.ty.base {
                    if !self.types.contains_key(t) {
                        return Err(MsgDefError {
                            type_name: name.clone(),
                            line: 0,
                            message: format!(
                                "field '{}' uses type {t}, which the schema does not define",
                                f.name
                            ),
                        });
                    }
                }
            }
        }
        // Cycle check (depth-first with colours).
        fn visit<'a>(
            s: &'a Schema,
            t: &'a str,
            stack: &mut Vec<&'a str>,
            done: &mut BTreeSet<&'a str>,
        ) -> bool {
            if done.contains(t) {
                return true;
            }
            if stack.contains(&t) {
                return false;
            }
            stack.push(t);
            for f in &s.types[t].fields {
                if let BaseType::Message(c) = &f.ty.base {
                    // A type in an unbounded array could in principle recurse finitely, but ROS forbids it.
                    if !visit(s, c, stack, done) {
                        return false;
                    }
                }
            }
            stack.pop();
            done.insert(t);
            true
        }
        let mut done = BTreeSet::new();
        for t in self.types.keys() {
            if !visit(self, t, &mut Vec::new(), &mut done) {
                return Err(MsgDefError {
                    type_name: t.clone(),
                    line: 0,
                    message: "the type contains itself".into(),
                });
            }
        }
        if !self.types.contains_key(&self.root) {
            return Err(MsgDefError {
                type_name: self.root.clone(),
                line: 0,
                message: "root type missing".into(),
            });
        }
        Ok(())
    }

    /// The spec of the root type.
    pub fn root_spec(&self) -> &MsgSpec {
        &self.types[&self.root]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammar() {
        let text = "# comment\nint32 A=1 # c\nstring S=\"x#y\"\nfloat64 x 0.5\nuint8[] data\nstring<=8 name\n\
                    wstring w\nPoint[3] pts\nstd_msgs/Header header\nbyte[<=4] b\nchar c\noctet o\nHeader h2\n";
        let s = parse_msg(text, "geometry_msgs", "geometry_msgs/T").unwrap();
        assert_eq!(s.constants.len(), 2);
        assert_eq!(s.constants[1].value, "\"x#y\"");
        assert_eq!(s.fields[0].default.as_deref(), Some("0.5"));
        assert_eq!(s.fields[1].ty.array, ArrayKind::Unbounded);
        assert_eq!(s.fields[2].ty.base, BaseType::String(Some(8)));
        assert_eq!(s.fields[3].ty.base, BaseType::WString(None));
        assert_eq!(
            s.fields[4].ty,
            FieldType { base: BaseType::Message("geometry_msgs/Point".into()), array: ArrayKind::Fixed(3) }
        );
        assert_eq!(s.fields[6].ty.array, ArrayKind::Bounded(4));
        assert_eq!(s.fields[9].ty.base, BaseType::Message("std_msgs/Header".into()));
        let e = parse_msg("int32\n", "p", "p/T").unwrap_err();
        assert_eq!(e.line, 1);
        let e = parse_msg("float64 x\nfoo-bar y\n", "p", "p/T").unwrap_err();
        assert_eq!(e.line, 2);
    }

    #[test]
    fn rosbag2_deps_sorted_and_relative() {
        let d = rosbag2_dependencies(
            "std_msgs/Header header\nUVCoordinate[] uv\nint32 X=1\n# geometry_msgs/Foo x\n",
            "v",
        );
        assert_eq!(
            d.into_iter().collect::<Vec<_>>(),
            vec!["std_msgs/Header".to_string(), "v/UVCoordinate".to_string()]
        );
    }
}
