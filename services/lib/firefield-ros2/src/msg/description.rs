//! REP-2011 type descriptions: what a message type's fields are, from which the RIHS01 type
//! hash (carried in rmw_zenoh's key expressions and liveliness tokens) and the MCAP `ros2msg`
//! schema text are both derived, so the two cannot disagree.
//!
//! The hash is SHA-256 over the JSON that rosidl (`rosidl_generator_type_description`) and the
//! rosbags Python package produce:
//! `{"type_description": {...}, "referenced_type_descriptions": [...]}`, the referenced types
//! sorted by name, each field as `{"name": ..., "type": {"type_id": ..., "capacity": ...,
//! "string_capacity": ..., "nested_type_name": ...}}`, default values left out, and Python's
//! `json.dumps` separators `", "` and `": "`.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use super::RosMessage;

/// A primitive ROS type, with its REP-2011 `FieldType` id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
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
    /// `char` (IDL `char`; a .msg `char` is a `uint8` to rosidl).
    Char,
    /// `bool`.
    Bool,
    /// `byte` (IDL `octet`).
    Byte,
    /// `string`, unbounded.
    String,
}

impl Primitive {
    /// The REP-2011 `FieldType` id of a single value of this type.
    #[must_use]
    pub const fn type_id(self) -> u8 {
        match self {
            Self::Int8 => 2,
            Self::UInt8 => 3,
            Self::Int16 => 4,
            Self::UInt16 => 5,
            Self::Int32 => 6,
            Self::UInt32 => 7,
            Self::Int64 => 8,
            Self::UInt64 => 9,
            Self::Float32 => 10,
            Self::Float64 => 11,
            Self::Char => 13,
            Self::Bool => 15,
            Self::Byte => 16,
            Self::String => 17,
        }
    }

    /// The type's name in a .msg file.
    #[must_use]
    pub const fn msg_name(self) -> &'static str {
        match self {
            Self::Int8 => "int8",
            Self::UInt8 => "uint8",
            Self::Int16 => "int16",
            Self::UInt16 => "uint16",
            Self::Int32 => "int32",
            Self::UInt32 => "uint32",
            Self::Int64 => "int64",
            Self::UInt64 => "uint64",
            Self::Float32 => "float32",
            Self::Float64 => "float64",
            Self::Char => "char",
            Self::Bool => "bool",
            Self::Byte => "byte",
            Self::String => "string",
        }
    }
}

/// The type of one element of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ElementType {
    /// A primitive.
    Primitive(Primitive),
    /// `string<=N`.
    BoundedString(u64),
    /// Another message type, by its ROS name (`"std_msgs/msg/Header"`).
    Nested(&'static str),
}

/// Whether a field holds one element, a fixed array or a sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Shape {
    /// One element: `float64 x`.
    Single,
    /// A fixed array: `float64[9] k`.
    Array(u64),
    /// A bounded sequence: `int32[<=3] ids`.
    BoundedSequence(u64),
    /// An unbounded sequence: `uint8[] data`.
    Sequence,
}

/// A field's type, as REP-2011 describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FieldType {
    /// The element type.
    pub element: ElementType,
    /// Single value, array or sequence.
    pub shape: Shape,
}

impl FieldType {
    /// The REP-2011 `type_id`: the element's id (nested = 1, bounded string = 21) plus 48 for
    /// a fixed array, 96 for a bounded sequence, 144 for an unbounded one.
    #[must_use]
    pub const fn type_id(&self) -> u8 {
        let element = match self.element {
            ElementType::Primitive(p) => p.type_id(),
            ElementType::BoundedString(_) => 21,
            ElementType::Nested(_) => 1,
        };
        let shape = match self.shape {
            Shape::Single => 0,
            Shape::Array(_) => 48,
            Shape::BoundedSequence(_) => 96,
            Shape::Sequence => 144,
        };
        element + shape
    }

    /// The array size or sequence bound; 0 otherwise.
    #[must_use]
    pub const fn capacity(&self) -> u64 {
        match self.shape {
            Shape::Array(n) | Shape::BoundedSequence(n) => n,
            Shape::Single | Shape::Sequence => 0,
        }
    }

    /// The bound of a bounded string; 0 otherwise.
    #[must_use]
    pub const fn string_capacity(&self) -> u64 {
        match self.element {
            ElementType::BoundedString(n) => n,
            ElementType::Primitive(_) | ElementType::Nested(_) => 0,
        }
    }

    /// The nested type's ROS name; "" for a primitive.
    #[must_use]
    pub const fn nested_type_name(&self) -> &'static str {
        match self.element {
            ElementType::Nested(name) => name,
            ElementType::Primitive(_) | ElementType::BoundedString(_) => "",
        }
    }

    /// The type as a .msg file writes it: `uint8[]`, `float64[9]`, `string<=8`,
    /// `std_msgs/Header`, `geometry_msgs/Point[]`.
    #[must_use]
    pub fn msg_text(&self) -> String {
        let mut s = match self.element {
            ElementType::Primitive(p) => p.msg_name().to_owned(),
            ElementType::BoundedString(n) => format!("string<={n}"),
            ElementType::Nested(name) => msg_file_name(name),
        };
        match self.shape {
            Shape::Single => {}
            Shape::Array(n) => {
                let _ = write!(s, "[{n}]");
            }
            Shape::BoundedSequence(n) => {
                let _ = write!(s, "[<={n}]");
            }
            Shape::Sequence => s.push_str("[]"),
        }
        s
    }
}

/// One field of a message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Field {
    /// The field's name in the .msg file.
    pub name: &'static str,
    /// Its type.
    pub field_type: FieldType,
}

/// A constant of a message type (not part of the hash; written in the schema text).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Constant {
    /// The constant's name (`CYLINDER`).
    pub name: &'static str,
    /// Its type.
    pub primitive: Primitive,
    /// Its value as the .msg file writes it (`3`).
    pub value: &'static str,
}

/// One message type's fields (REP-2011 `IndividualTypeDescription`), plus its constants.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct IndividualTypeDescription {
    /// The ROS name, `"sensor_msgs/msg/Image"`.
    pub type_name: &'static str,
    /// The fields, in declaration (and wire) order.
    pub fields: Vec<Field>,
    /// The constants, in declaration order.
    pub constants: Vec<Constant>,
}

impl IndividualTypeDescription {
    /// The type's .msg text as rosbags writes it: constant lines `int32 CYLINDER=3` first, then
    /// field lines `type name`, each ending in a newline; no comments, no default values.
    #[must_use]
    pub fn msg_text(&self) -> String {
        let mut s = String::new();
        for c in &self.constants {
            let _ = writeln!(s, "{} {}={}", c.primitive.msg_name(), c.name, c.value);
        }
        for f in &self.fields {
            let _ = writeln!(s, "{} {}", f.field_type.msg_text(), f.name);
        }
        s
    }

    /// The REP-2011 JSON of this type, as hashed (no default values).
    fn write_hash_json(&self, out: &mut String) {
        out.push_str("{\"type_name\": ");
        push_json_string(out, self.type_name);
        out.push_str(", \"fields\": [");
        // REP-2011: a struct without fields is described with one dummy member, as rosidl
        // generates it.
        let dummy = [Field {
            name: "structure_needs_at_least_one_member",
            field_type: FieldType {
                element: ElementType::Primitive(Primitive::UInt8),
                shape: Shape::Single,
            },
        }];
        let fields: &[Field] = if self.fields.is_empty() {
            &dummy
        } else {
            &self.fields
        };
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            out.push_str("{\"name\": ");
            push_json_string(out, f.name);
            let t = &f.field_type;
            let _ = write!(
                out,
                ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \
                 \"nested_type_name\": ",
                t.type_id(),
                t.capacity(),
                t.string_capacity()
            );
            push_json_string(out, t.nested_type_name());
            out.push_str("}}");
        }
        out.push_str("]}");
    }
}

/// A message type's description and that of every type it references, directly or not
/// (REP-2011 `TypeDescription`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TypeDescription {
    /// The type itself.
    pub type_description: IndividualTypeDescription,
    /// Every type it references, once each, sorted by type name.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

impl TypeDescription {
    /// Starts the description of the type named `type_name` (`"sensor_msgs/msg/Image"`).
    #[must_use]
    pub fn builder(type_name: &'static str) -> TypeDescriptionBuilder {
        TypeDescriptionBuilder {
            own: IndividualTypeDescription {
                type_name,
                fields: Vec::new(),
                constants: Vec::new(),
            },
            referenced: BTreeMap::new(),
        }
    }

    /// The canonical JSON that the RIHS01 hash is computed over.
    #[must_use]
    pub fn hash_json(&self) -> String {
        let mut out = String::from("{\"type_description\": ");
        self.type_description.write_hash_json(&mut out);
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, t) in self.referenced_type_descriptions.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            t.write_hash_json(&mut out);
        }
        out.push_str("]}");
        out
    }

    /// The RIHS01 type hash: `"RIHS01_"` and the SHA-256 of [`Self::hash_json`] in lowercase
    /// hex.
    #[must_use]
    pub fn rihs01(&self) -> String {
        let digest = Sha256::digest(self.hash_json().as_bytes());
        format!("RIHS01_{}", hex::encode(digest))
    }

    /// The MCAP `ros2msg` schema text, as rosbag2 and rosbags write it: this type's .msg text,
    /// then for every type it references (depth first, in the order the fields first name
    /// them) a line of 80 `=`, a line `MSG: pkg/Type` and that type's .msg text.
    #[must_use]
    pub fn ros2msg_schema(&self) -> String {
        let by_name: BTreeMap<&str, &IndividualTypeDescription> = self
            .referenced_type_descriptions
            .iter()
            .map(|t| (t.type_name, t))
            .collect();
        let mut order = Vec::new();
        let mut seen = BTreeSet::from([self.type_description.type_name]);
        visit(&self.type_description, &by_name, &mut seen, &mut order);
        let mut s = self.type_description.msg_text();
        for t in order {
            s.push_str(&"=".repeat(80));
            let _ = writeln!(s, "\nMSG: {}", msg_file_name(t.type_name));
            s.push_str(&t.msg_text());
        }
        s
    }
}

/// Appends the types `t`'s fields name, depth first (pre-order), each once.
fn visit<'a>(
    t: &IndividualTypeDescription,
    by_name: &BTreeMap<&str, &'a IndividualTypeDescription>,
    seen: &mut BTreeSet<&'static str>,
    order: &mut Vec<&'a IndividualTypeDescription>,
) {
    for f in &t.fields {
        let ElementType::Nested(name) = f.field_type.element else {
            continue;
        };
        if !seen.insert(name) {
            continue;
        }
        if let Some(&nested) = by_name.get(name) {
            order.push(nested);
            visit(nested, by_name, seen, order);
        }
    }
}

/// Builds a [`TypeDescription`] field by field; nested types bring their own references.
#[derive(Debug, Clone)]
pub struct TypeDescriptionBuilder {
    own: IndividualTypeDescription,
    referenced: BTreeMap<&'static str, IndividualTypeDescription>,
}

impl TypeDescriptionBuilder {
    /// Adds a field of any type. A nested element type must also be registered with
    /// [`Self::reference`] (the typed helpers do both).
    #[must_use]
    pub fn field_of(mut self, name: &'static str, field_type: FieldType) -> Self {
        self.own.fields.push(Field { name, field_type });
        self
    }

    /// Records a referenced type and everything it references.
    #[must_use]
    pub fn reference(mut self, description: TypeDescription) -> Self {
        let TypeDescription {
            type_description,
            referenced_type_descriptions,
        } = description;
        for t in std::iter::once(type_description).chain(referenced_type_descriptions) {
            self.referenced.entry(t.type_name).or_insert(t);
        }
        self
    }

    /// Adds a primitive field: `uint32 height`.
    #[must_use]
    pub fn field(self, name: &'static str, primitive: Primitive) -> Self {
        self.field_of(name, primitive_type(primitive, Shape::Single))
    }

    /// Adds a fixed array of primitives: `float64[9] k`.
    #[must_use]
    pub fn array(self, name: &'static str, primitive: Primitive, len: u64) -> Self {
        self.field_of(name, primitive_type(primitive, Shape::Array(len)))
    }

    /// Adds an unbounded sequence of primitives: `uint8[] data`.
    #[must_use]
    pub fn sequence(self, name: &'static str, primitive: Primitive) -> Self {
        self.field_of(name, primitive_type(primitive, Shape::Sequence))
    }

    /// Adds a field of another message type: `std_msgs/Header header`.
    #[must_use]
    pub fn nested<M: RosMessage>(self, name: &'static str) -> Self {
        self.field_of(name, nested_type::<M>(Shape::Single))
            .reference(M::description())
    }

    /// Adds an unbounded sequence of another message type: `geometry_msgs/Point[] points`.
    #[must_use]
    pub fn nested_sequence<M: RosMessage>(self, name: &'static str) -> Self {
        self.field_of(name, nested_type::<M>(Shape::Sequence))
            .reference(M::description())
    }

    /// Adds a constant: `int32 CYLINDER=3`.
    #[must_use]
    pub fn constant(
        mut self,
        name: &'static str,
        primitive: Primitive,
        value: &'static str,
    ) -> Self {
        self.own.constants.push(Constant {
            name,
            primitive,
            value,
        });
        self
    }

    /// The description: this type, and its references sorted by name.
    #[must_use]
    pub fn build(mut self) -> TypeDescription {
        self.referenced.remove(self.own.type_name);
        TypeDescription {
            type_description: self.own,
            referenced_type_descriptions: self.referenced.into_values().collect(),
        }
    }
}

fn primitive_type(primitive: Primitive, shape: Shape) -> FieldType {
    FieldType {
        element: ElementType::Primitive(primitive),
        shape,
    }
}

fn nested_type<M: RosMessage>(shape: Shape) -> FieldType {
    FieldType {
        element: ElementType::Nested(M::NAME),
        shape,
    }
}

/// `"std_msgs/msg/Header"` as a .msg file names it: `"std_msgs/Header"`.
fn msg_file_name(ros_name: &str) -> String {
    match ros_name.split('/').collect::<Vec<_>>().as_slice() {
        [package, _, name] => format!("{package}/{name}"),
        _ => ros_name.to_owned(),
    }
}

/// Appends `s` as a JSON string the way Python's `json.dumps` (`ensure_ascii`) writes it.
fn push_json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{08}' => out.push_str("\\b"),
            '\u{0c}' => out.push_str("\\f"),
            c if c.is_ascii() && !c.is_ascii_control() => out.push(c),
            c => {
                let mut units = [0u16; 2];
                for unit in c.encode_utf16(&mut units) {
                    let _ = write!(out, "\\u{unit:04x}");
                }
            }
        }
    }
    out.push('"');
}
