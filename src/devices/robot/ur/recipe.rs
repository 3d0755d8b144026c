//! RTDE recipes: the type of each variable and the layout of a data package's body.
//!
//! A data package holds the recipe's variables in order, each big-endian in its type's size,
//! with no padding (`RTDE_Python_Client_Library:rtde/serialize.py` `DataConfig.unpack_recipe`:
//! the struct format is `>B` for the recipe id followed by one code per type). Type names as
//! the controller spells them in a setup reply (`serialize.py`; `Universal_Robots_Client_Library:
//! src/rtde/data_package.cpp` `g_type_list` for which variable has which type).

use super::rtde::RtdeError;

/// The types a recipe variable may have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    Bool,
    Uint8,
    Uint32,
    Uint64,
    Int32,
    Double,
    Vector3d,
    Vector6d,
    Vector6Int32,
    Vector6Uint32,
}

impl FieldType {
    pub const ALL: [FieldType; 10] = [
        FieldType::Bool,
        FieldType::Uint8,
        FieldType::Uint32,
        FieldType::Uint64,
        FieldType::Int32,
        FieldType::Double,
        FieldType::Vector3d,
        FieldType::Vector6d,
        FieldType::Vector6Int32,
        FieldType::Vector6Uint32,
    ];

    /// The name in a setup reply.
    pub fn name(self) -> &'static str {
        match self {
            FieldType::Bool => "BOOL",
            FieldType::Uint8 => "UINT8",
            FieldType::Uint32 => "UINT32",
            FieldType::Uint64 => "UINT64",
            FieldType::Int32 => "INT32",
            FieldType::Double => "DOUBLE",
            FieldType::Vector3d => "VECTOR3D",
            FieldType::Vector6d => "VECTOR6D",
            FieldType::Vector6Int32 => "VECTOR6INT32",
            FieldType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    pub fn from_name(name: &str) -> Option<FieldType> {
        FieldType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Bytes in a data package.
    pub fn size(self) -> usize {
        match self {
            FieldType::Bool | FieldType::Uint8 => 1,
            FieldType::Uint32 | FieldType::Int32 => 4,
            FieldType::Uint64 | FieldType::Double => 8,
            FieldType::Vector3d => 24,
            FieldType::Vector6d => 48,
            FieldType::Vector6Int32 | FieldType::Vector6Uint32 => 24,
        }
    }
}

/// One variable's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Uint8(u8),
    Uint32(u32),
    Uint64(u64),
    Int32(i32),
    Double(f64),
    Vector3d([f64; 3]),
    Vector6d([f64; 6]),
    Vector6Int32([i32; 6]),
    Vector6Uint32([u32; 6]),
}

impl Value {
    pub fn field_type(&self) -> FieldType {
        match self {
            Value::Bool(_) => FieldType::Bool,
            Value::Uint8(_) => FieldType::Uint8,
            Value::Uint32(_) => FieldType::Uint32,
            Value::Uint64(_) => FieldType::Uint64,
            Value::Int32(_) => FieldType::Int32,
            Value::Double(_) => FieldType::Double,
            Value::Vector3d(_) => FieldType::Vector3d,
            Value::Vector6d(_) => FieldType::Vector6d,
            Value::Vector6Int32(_) => FieldType::Vector6Int32,
            Value::Vector6Uint32(_) => FieldType::Vector6Uint32,
        }
    }

    fn write(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Reads one value of `ty` from `bytes`, which holds exactly `ty.size()` bytes.
    fn read(ty: FieldType, bytes: &[u8]) -> Value {
        let u32_at =
            |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let f64_at = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[i..i + 8]);
            f64::from_be_bytes(b)
        };
        match ty {
            FieldType::Bool => Value::Bool(bytes[0] != 0),
            FieldType::Uint8 => Value::Uint8(bytes[0]),
            FieldType::Uint32 => Value::Uint32(u32_at(0)),
            FieldType::Int32 => Value::Int32(u32_at(0) as i32),
            FieldType::Uint64 => {
                let mut b = [0u8; 8];
                b.copy_from_slice(&bytes[..8]);
                Value::Uint64(u64::from_be_bytes(b))
            }
            FieldType::Double => Value::Double(f64_at(0)),
            FieldType::Vector3d => Value::Vector3d(std::array::from_fn(|i| f64_at(8 * i))),
            FieldType::Vector6d => Value::Vector6d(std::array::from_fn(|i| f64_at(8 * i))),
            FieldType::Vector6Int32 => {
                Value::Vector6Int32(std::array::from_fn(|i| u32_at(4 * i) as i32))
            }
            FieldType::Vector6Uint32 => {
                Value::Vector6Uint32(std::array::from_fn(|i| u32_at(4 * i)))
            }
        }
    }
}

/// What a controller answered for one variable of a setup request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SetupAnswer {
    Type(FieldType),
    /// `NOT_FOUND`: the controller has no such variable (a typo or an older software).
    NotFound,
    /// `IN_USE`: an input another client already writes.
    InUse,
    /// A type name this code does not know.
    Unknown(String),
}

impl SetupAnswer {
    pub fn parse(name: &str) -> SetupAnswer {
        match name {
            "NOT_FOUND" => SetupAnswer::NotFound,
            "IN_USE" => SetupAnswer::InUse,
            other => FieldType::from_name(other)
                .map(SetupAnswer::Type)
                .unwrap_or_else(|| SetupAnswer::Unknown(other.to_string())),
        }
    }
}

/// An accepted output recipe: the id the controller gave it and each variable's type.
#[derive(Debug, Clone, PartialEq)]
pub struct Recipe {
    pub id: u8,
    pub fields: Vec<(String, FieldType)>,
}

impl Recipe {
    /// The recipe the controller's setup reply describes for the `requested` variables, or why
    /// it cannot be used (naming the variable).
    pub fn from_setup_reply(
        requested: &[String],
        recipe_id: u8,
        types: &[String],
    ) -> Result<Recipe, RtdeError> {
        if types.len() != requested.len() {
            return Err(RtdeError::Data(format!(
                "setup reply lists {} types for {} variables",
                types.len(),
                requested.len()
            )));
        }
        let mut fields = Vec::with_capacity(types.len());
        for (name, ty) in requested.iter().zip(types) {
            match SetupAnswer::parse(ty) {
                SetupAnswer::Type(t) => fields.push((name.clone(), t)),
                SetupAnswer::NotFound => {
                    return Err(RtdeError::Data(format!(
                        "the controller has no variable `{name}` (NOT_FOUND)"
                    )))
                }
                SetupAnswer::InUse => return Err(RtdeError::Data(format!("`{name}` is IN_USE"))),
                SetupAnswer::Unknown(t) => {
                    return Err(RtdeError::Data(format!("`{name}` has unknown type `{t}`")))
                }
            }
        }
        if recipe_id == 0 {
            return Err(RtdeError::Data(
                "the controller refused the recipe (id 0)".into(),
            ));
        }
        Ok(Recipe {
            id: recipe_id,
            fields,
        })
    }

    /// Bytes of a data package body (after the recipe id).
    pub fn body_len(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// The values of a data package body, in recipe order; the length must match exactly.
    pub fn decode(&self, recipe_id: u8, body: &[u8]) -> Result<Vec<Value>, RtdeError> {
        if recipe_id != self.id {
            return Err(RtdeError::Data(format!(
                "recipe id {recipe_id}, expected {}",
                self.id
            )));
        }
        if body.len() != self.body_len() {
            return Err(RtdeError::Data(format!(
                "body of {} bytes, the recipe needs {}",
                body.len(),
                self.body_len()
            )));
        }
        let mut at = 0;
        Ok(self
            .fields
            .iter()
            .map(|(_, ty)| {
                let v = Value::read(*ty, &body[at..at + ty.size()]);
                at += ty.size();
                v
            })
            .collect())
    }

    /// A data package body from values in recipe order; each value must have its field's type.
    pub fn encode(&self, values: &[Value]) -> Result<Vec<u8>, RtdeError> {
        if values.len() != self.fields.len() {
            return Err(RtdeError::Data(format!(
                "{} values for {} fields",
                values.len(),
                self.fields.len()
            )));
        }
        let mut out = Vec::with_capacity(self.body_len());
        for ((name, ty), value) in self.fields.iter().zip(values) {
            if value.field_type() != *ty {
                return Err(RtdeError::Data(format!(
                    "`{name}` is {}, got a {}",
                    ty.name(),
                    value.field_type().name()
                )));
            }
            value.write(&mut out);
        }
        Ok(out)
    }
}
