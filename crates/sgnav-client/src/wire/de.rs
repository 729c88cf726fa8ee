//! How request fields read JSON where serde's defaults and the contract (`openapi.yaml`)
//! disagree:
//!
//! - An optional field that is present must hold a value: `null` is not "absent". An
//!   optional number that is `null` (what a bare NaN becomes on the way in, see the service's
//!   `api::json`) is kept as NaN, so validation answers 422 naming the field instead of the
//!   default silently standing in; any other `null` is a type error (400).
//! - An integer is JSON Schema's integer: `447` and `447.0` alike (Python writes a float
//!   that way). A fraction, a negative number or one past the field's range is refused.

use serde::de::{self, Deserialize, Deserializer, Unexpected, Visitor};
use std::fmt;
use std::marker::PhantomData;

/// An optional number that is present: `null` reads as NaN, a number as itself.
pub(crate) fn present_number<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Ok(Some(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
}

/// An optional value that is present: `null` is a type error.
pub(crate) fn present<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(d).map(Some)
}

/// A non-negative integer of type `T`, written with or without a zero fraction.
pub(crate) struct Integer<T>(pub T);

struct IntegerVisitor<T>(PhantomData<T>);

/// 2^64: the first integral f64 past `u64::MAX`.
const TWO_POW_64: f64 = 18_446_744_073_709_551_616.0;

impl<T: TryFrom<u64>> IntegerVisitor<T> {
    fn fit<E: de::Error>(&self, v: u64) -> Result<T, E> {
        T::try_from(v).map_err(|_| E::invalid_value(Unexpected::Unsigned(v), self))
    }
}

impl<'de, T: TryFrom<u64>> Visitor<'de> for IntegerVisitor<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "a non-negative integer of at most {} bits",
            8 * std::mem::size_of::<T>()
        )
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<T, E> {
        self.fit(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<T, E> {
        match u64::try_from(v) {
            Ok(v) => self.fit(v),
            Err(_) => Err(E::invalid_value(Unexpected::Signed(v), &self)),
        }
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<T, E> {
        if v.fract() == 0.0 && (0.0..TWO_POW_64).contains(&v) {
            // Integral and in range, so the conversion is exact.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            self.fit(v as u64)
        } else {
            Err(E::invalid_value(Unexpected::Float(v), &self))
        }
    }
}

impl<'de, T: TryFrom<u64>> Deserialize<'de> for Integer<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(IntegerVisitor(PhantomData)).map(Integer)
    }
}

pub(crate) fn integer<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: Deserializer<'de>,
    T: TryFrom<u64>,
{
    Integer::deserialize(d).map(|Integer(v)| v)
}

pub(crate) fn present_integer<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: TryFrom<u64>,
{
    integer(d).map(Some)
}

pub(crate) fn integers<'de, D, T>(d: D) -> Result<Vec<T>, D::Error>
where
    D: Deserializer<'de>,
    T: TryFrom<u64>,
{
    Vec::<Integer<T>>::deserialize(d).map(|v| v.into_iter().map(|Integer(x)| x).collect())
}

pub(crate) fn integer_pair<'de, D, T>(d: D) -> Result<[T; 2], D::Error>
where
    D: Deserializer<'de>,
    T: TryFrom<u64>,
{
    <[Integer<T>; 2]>::deserialize(d).map(|[Integer(a), Integer(b)]| [a, b])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug, PartialEq)]
    struct Body {
        #[serde(deserialize_with = "integer")]
        n: u32,
        #[serde(default, deserialize_with = "present_number")]
        x: Option<f64>,
        #[serde(default, deserialize_with = "present")]
        s: Option<String>,
        #[serde(default, deserialize_with = "integers")]
        v: Vec<u32>,
    }

    fn parse(text: &str) -> Result<Body, serde_json::Error> {
        serde_json::from_str(text)
    }

    #[test]
    fn integers_with_a_zero_fraction_are_integers() {
        assert_eq!(parse(r#"{"n": 447.0}"#).unwrap().n, 447);
        assert_eq!(parse(r#"{"n": 7, "v": [1, 2.0]}"#).unwrap().v, vec![1, 2]);
        for bad in [
            r#"{"n": 1.5}"#,
            r#"{"n": -1}"#,
            r#"{"n": 4294967296}"#,
            r#"{"n": 1e300}"#,
            r#"{"n": "1"}"#,
            r#"{"n": null}"#,
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn null_is_not_absent() {
        let absent = parse(r#"{"n": 1}"#).unwrap();
        assert_eq!((absent.x, absent.s), (None, None));
        assert!(parse(r#"{"n": 1, "x": null}"#).unwrap().x.unwrap().is_nan());
        assert_eq!(parse(r#"{"n": 1, "x": 2.5}"#).unwrap().x, Some(2.5));
        assert!(parse(r#"{"n": 1, "s": null}"#).is_err());
        assert_eq!(
            parse(r#"{"n": 1, "s": "a"}"#).unwrap().s.as_deref(),
            Some("a")
        );
    }
}
