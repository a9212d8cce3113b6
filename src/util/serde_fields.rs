//! The keys a struct with a derived `Deserialize` accepts, read from the derive
//! itself, so that an error can list them without a hand-kept copy of the list.

use std::fmt;

use serde::de::{self, Deserialize, Deserializer, Visitor};

/// The field names `T` reads (its serde names, in declaration order), or an empty
/// list when `T` is not a plain derived struct (a map, an enum, a `flatten`ed struct).
pub fn field_names<T: for<'de> Deserialize<'de>>() -> &'static [&'static str] {
    let mut names: &'static [&'static str] = &[];
    // The probe always fails: it only records what the derive asked for.
    let _ = T::deserialize(FieldProbe { names: &mut names });
    names
}

/// A deserializer that records the field list `deserialize_struct` is called with.
struct FieldProbe<'a> {
    names: &'a mut &'static [&'static str],
}

/// The probe's only error: it never produces a value.
#[derive(Debug)]
struct Probed;

impl fmt::Display for Probed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("field-name probe")
    }
}

impl std::error::Error for Probed {}

impl de::Error for Probed {
    fn custom<T: fmt::Display>(_msg: T) -> Self {
        Probed
    }
}

impl<'de> Deserializer<'de> for FieldProbe<'_> {
    type Error = Probed;

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, Probed> {
        *self.names = fields;
        Err(Probed)
    }

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, Probed> {
        Err(Probed)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize as DeriveDeserialize;

    #[derive(DeriveDeserialize)]
    #[allow(dead_code)]
    struct Example {
        alpha: u32,
        #[serde(rename = "beta_renamed", default)]
        beta: Option<f64>,
    }

    #[test]
    fn lists_a_derived_structs_serde_names() {
        assert_eq!(field_names::<Example>(), ["alpha", "beta_renamed"]);
    }

    #[test]
    fn non_structs_have_no_fields() {
        assert!(field_names::<std::collections::HashMap<String, u32>>().is_empty());
        assert!(field_names::<u32>().is_empty());
    }
}
