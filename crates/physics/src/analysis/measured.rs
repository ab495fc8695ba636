//! [`Measured`]: a quantity of the analysis, or the reason it could not be
//! measured (result.json schema 2; docs/operations.md, "result.json
//! schema 2").
//!
//! In `result.json` a measured value is written as itself (`0.61`,
//! `{"k": 1.04, "ci95": [0.95, 1.13], "stderr": 0.04}`) and a missing one
//! as `{"missing": "<why>"}`. No value that holds a non-finite number is
//! ever written: [`Measured::from_result`] turns one into a `Missing` where
//! it is made, and serialisation does the same for a `Value` built by hand,
//! so every written file reads back.

use std::fmt;
use std::marker::PhantomData;

use serde::de::value::{MapAccessDeserializer, SeqAccessDeserializer};
use serde::de::{self, DeserializeSeed, IntoDeserializer, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A value, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub enum Measured<T> {
    Value(T),
    Missing { reason: String },
}

/// Values whose numbers can all be checked for finiteness (JSON has no
/// NaN or infinity: serde_json would write `null`, which does not read
/// back as a number).
pub trait Finite {
    /// Whether every number in the value is finite.
    fn is_finite(&self) -> bool;
}

impl Finite for f64 {
    fn is_finite(&self) -> bool {
        f64::is_finite(*self)
    }
}

impl Finite for [f64; 2] {
    fn is_finite(&self) -> bool {
        self.iter().all(|v| v.is_finite())
    }
}

impl<T: Finite> Finite for Vec<T> {
    fn is_finite(&self) -> bool {
        self.iter().all(Finite::is_finite)
    }
}

impl<T: Finite> Finite for Measured<T> {
    fn is_finite(&self) -> bool {
        match self {
            Measured::Value(v) => v.is_finite(),
            Measured::Missing { .. } => true,
        }
    }
}

/// The reason given for a value that held a non-finite number.
pub const NON_FINITE: &str = "the computation gave a non-finite number";

impl<T> Measured<T> {
    /// A missing value with `reason`.
    pub fn missing(reason: impl Into<String>) -> Self {
        Measured::Missing {
            reason: reason.into(),
        }
    }

    /// The value, if measured.
    pub fn value(&self) -> Option<&T> {
        match self {
            Measured::Value(v) => Some(v),
            Measured::Missing { .. } => None,
        }
    }

    /// Why the value is missing (`None` when it was measured).
    pub fn reason(&self) -> Option<&str> {
        match self {
            Measured::Value(_) => None,
            Measured::Missing { reason } => Some(reason),
        }
    }

    /// Whether the value was measured.
    pub fn is_value(&self) -> bool {
        matches!(self, Measured::Value(_))
    }

    /// The value mapped by `f`; a missing value keeps its reason.
    pub fn map<U>(&self, f: impl FnOnce(&T) -> U) -> Measured<U> {
        match self {
            Measured::Value(v) => Measured::Value(f(v)),
            Measured::Missing { reason } => Measured::missing(reason.clone()),
        }
    }
}

impl<T: Finite> Measured<T> {
    /// `Ok(v)` as a value, `Err(why)` as missing for that reason; a value
    /// holding a non-finite number is missing ([`NON_FINITE`]).
    pub fn from_result(r: Result<T, String>) -> Self {
        match r {
            Ok(v) if v.is_finite() => Measured::Value(v),
            Ok(_) => Measured::missing(NON_FINITE),
            Err(why) => Measured::missing(why),
        }
    }

    /// `Some(v)` as [`Measured::from_result`] reads `Ok(v)`; `None` as
    /// missing for `reason`.
    pub fn from_option(v: Option<T>, reason: impl FnOnce() -> String) -> Self {
        Self::from_result(v.ok_or_else(reason))
    }
}

impl<T: Copy> Measured<T> {
    /// A copy of the value, if measured.
    pub fn get(&self) -> Option<T> {
        self.value().copied()
    }
}

/// The JSON form of a missing value.
#[derive(Serialize)]
struct MissingJson<R> {
    missing: R,
}

impl<T: Serialize + Finite> Serialize for Measured<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Measured::Value(v) if v.is_finite() => v.serialize(s),
            Measured::Value(_) => MissingJson {
                missing: NON_FINITE,
            }
            .serialize(s),
            Measured::Missing { reason } => MissingJson { missing: reason }.serialize(s),
        }
    }
}

/// How a [`Measured`] reads: `{"missing": "..."}`, else the value.
///
/// The reader decides on the first token and the first key: a map whose
/// first key is `missing` is a reason, anything else is handed to `T` as it
/// streams (the map with its first key replayed). Nothing is buffered, so a
/// 10,000-run report does not copy every value into an intermediate tree
/// before reading it (issue 31's profile: serde's untagged enums did).
impl<'de, T: Deserialize<'de>> Deserialize<'de> for Measured<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(MeasuredVisitor(PhantomData))
    }
}

struct MeasuredVisitor<T>(PhantomData<T>);

impl<T> MeasuredVisitor<T> {
    fn value<'de, E: de::Error, D: Deserializer<'de, Error = E>>(d: D) -> Result<Measured<T>, E>
    where
        T: Deserialize<'de>,
    {
        T::deserialize(d).map(Measured::Value)
    }
}

impl<'de, T: Deserialize<'de>> Visitor<'de> for MeasuredVisitor<T> {
    type Value = Measured<T>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a measured value or {\"missing\": \"<why>\"}")
    }

    fn visit_bool<E: de::Error>(self, v: bool) -> Result<Self::Value, E> {
        Self::value(v.into_deserializer())
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
        Self::value(v.into_deserializer())
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
        Self::value(v.into_deserializer())
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
        Self::value(v.into_deserializer())
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
        Self::value(v.to_owned().into_deserializer())
    }

    fn visit_string<E: de::Error>(self, v: String) -> Result<Self::Value, E> {
        Self::value(v.into_deserializer())
    }

    fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
        Self::value(().into_deserializer())
    }

    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Self::Value, A::Error> {
        Self::value(SeqAccessDeserializer::new(seq))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let first: Option<String> = map.next_key()?;
        if first.as_deref() == Some("missing") {
            let reason: String = map.next_value()?;
            if let Some(other) = map.next_key::<String>()? {
                return Err(de::Error::custom(format!(
                    "unknown field `{other}` beside `missing`: a missing value holds only its reason"
                )));
            }
            return Ok(Measured::Missing { reason });
        }
        Self::value(MapAccessDeserializer::new(FirstKeyReplayed {
            first,
            rest: map,
        }))
    }
}

/// A map whose first key was already read: it is given back first, then
/// the rest of the map streams on.
struct FirstKeyReplayed<A> {
    first: Option<String>,
    rest: A,
}

impl<'de, A: MapAccess<'de>> MapAccess<'de> for FirstKeyReplayed<A> {
    type Error = A::Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, A::Error> {
        match self.first.take() {
            Some(key) => seed.deserialize(key.into_deserializer()).map(Some),
            None => self.rest.next_key_seed(seed),
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        self.rest.next_value_seed(seed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_and_reasons_round_trip_readably() {
        let v: Measured<f64> = Measured::Value(0.61);
        let m: Measured<f64> = Measured::missing("no particle");
        assert_eq!(serde_json::to_string(&v).unwrap(), "0.61");
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            r#"{"missing":"no particle"}"#
        );
        for x in [v, m] {
            let back: Measured<f64> =
                serde_json::from_str(&serde_json::to_string(&x).unwrap()).unwrap();
            assert_eq!(back, x);
        }
        let ci: Measured<[f64; 2]> = serde_json::from_str("[0.5, 1.5]").unwrap();
        assert_eq!(ci.get(), Some([0.5, 1.5]));
    }

    #[test]
    fn maps_lists_and_names_read_as_values_unless_they_are_a_reason() {
        #[derive(Debug, PartialEq, Deserialize)]
        struct Tail {
            k: f64,
            ci95: [f64; 2],
        }
        #[derive(Debug, PartialEq, Deserialize)]
        #[serde(rename_all = "lowercase")]
        enum Kind {
            Exponential,
        }
        // The first key is given back to the value's own reader.
        let tail: Measured<Tail> =
            serde_json::from_str(r#"{"k": 1.3, "ci95": [1.2, 1.4]}"#).unwrap();
        assert_eq!(
            tail.value(),
            Some(&Tail {
                k: 1.3,
                ci95: [1.2, 1.4]
            })
        );
        let gone: Measured<Tail> = serde_json::from_str(r#"{"missing": "2 tail bins"}"#).unwrap();
        assert_eq!(gone.reason(), Some("2 tail bins"));
        let kind: Measured<Kind> = serde_json::from_str(r#""exponential""#).unwrap();
        assert_eq!(kind.value(), Some(&Kind::Exponential));
        let list: Vec<Measured<u64>> =
            serde_json::from_str(r#"[3, {"missing": "no peak"}]"#).unwrap();
        assert_eq!(list, vec![Measured::Value(3), Measured::missing("no peak")]);
        // The value's reader names what is wrong with it.
        let bad = serde_json::from_str::<Measured<Tail>>(r#"{"k": 1.3}"#).unwrap_err();
        assert!(bad.to_string().contains("missing field `ci95`"), "{bad}");
        // A reason holds nothing else.
        let mixed =
            serde_json::from_str::<Measured<f64>>(r#"{"missing": "x", "k": 1}"#).unwrap_err();
        assert!(
            mixed
                .to_string()
                .contains("unknown field `k` beside `missing`"),
            "{mixed}"
        );
    }

    #[test]
    fn a_non_finite_number_becomes_a_reason() {
        let made = Measured::from_result(Ok([0.5, f64::NAN]));
        assert_eq!(made.reason(), Some(NON_FINITE));
        // A value set by hand is written as missing too, and reads back.
        let by_hand = Measured::Value(f64::INFINITY);
        let json = serde_json::to_string(&by_hand).unwrap();
        let back: Measured<f64> = serde_json::from_str(&json).unwrap();
        assert_eq!(back.reason(), Some(NON_FINITE));
        let none = Measured::<f64>::from_option(None, || "why".into());
        assert_eq!(none.reason(), Some("why"));
    }
}
