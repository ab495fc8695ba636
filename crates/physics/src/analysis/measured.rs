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
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[derive(Deserialize)]
#[serde(untagged)]
enum MeasuredJson<T> {
    Missing(MissingJson<String>),
    Value(T),
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Measured<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(match MeasuredJson::deserialize(d)? {
            MeasuredJson::Missing(m) => Measured::Missing { reason: m.missing },
            MeasuredJson::Value(v) => Measured::Value(v),
        })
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
