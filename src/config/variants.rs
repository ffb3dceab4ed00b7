//! Variants: a name and parameter overrides resolved against the config's base, and the
//! overrides themselves, driven by the parameter table [`PARAMS`].

use serde::{Deserialize, Serialize};

use super::suggestion;
use crate::env::{param_names, CartPoleParams, ParamKind, ParamSpec, PARAMS};

/// Overrides of Gymnasium's CartPole constants, keyed by the names in [`PARAMS`]; absent
/// fields keep the base value. In JSON an object such as `{"masspole": 0.2, "length": 0.6}`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ParamOverrides {
    /// One slot per row of [`PARAMS`].
    values: [Option<f64>; PARAMS.len()],
}

impl ParamOverrides {
    /// The override of `name`, if set.
    pub fn get(&self, name: &str) -> Option<f64> {
        PARAMS
            .iter()
            .position(|p| p.name == name)
            .and_then(|i| self.values[i])
    }

    /// Set the override of `name` (a name of [`PARAMS`]).
    pub fn set(&mut self, name: &str, value: f64) {
        let i = PARAMS
            .iter()
            .position(|p| p.name == name)
            .expect("a parameter name from PARAMS");
        self.values[i] = Some(value);
    }

    /// `base` with these overrides applied.
    pub fn apply(&self, base: &CartPoleParams) -> CartPoleParams {
        let mut p = *base;
        for (spec, v) in PARAMS.iter().zip(&self.values) {
            if let Some(v) = v {
                (spec.set)(&mut p, *v);
            }
        }
        p
    }

    /// Parse `masspole=0.15,length=0.55` (names of [`PARAMS`], each at most once).
    pub fn parse_assignments(text: &str) -> std::result::Result<ParamOverrides, String> {
        let mut o = ParamOverrides::default();
        if text.trim().is_empty() {
            return Err("empty; expected key=value pairs such as masspole=0.15,length=0.55".into());
        }
        for part in text.split(',').map(str::trim) {
            if part.is_empty() {
                return Err(format!("`{text}` has an empty item between commas"));
            }
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("`{part}` is not key=value"))?;
            let key = key.trim();
            let i = PARAMS.iter().position(|p| p.name == key).ok_or_else(|| {
                format!(
                    "unknown parameter `{key}`{}",
                    suggestion(key, &param_names())
                )
            })?;
            if o.values[i].is_some() {
                return Err(format!("{key} is given twice"));
            }
            o.values[i] = Some(PARAMS[i].parse(value).map_err(|e| format!("{key}: {e}"))?);
        }
        Ok(o)
    }
}

impl Serialize for ParamOverrides {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let set: Vec<(&ParamSpec, f64)> = PARAMS
            .iter()
            .zip(&self.values)
            .filter_map(|(spec, v)| v.map(|v| (spec, v)))
            .collect();
        let mut map = s.serialize_map(Some(set.len()))?;
        for (spec, v) in set {
            match spec.kind {
                ParamKind::Real => map.serialize_entry(spec.name, &v)?,
                ParamKind::Whole => map.serialize_entry(spec.name, &(v as u64))?,
                ParamKind::Choice(names) => map.serialize_entry(spec.name, names[v as usize])?,
            }
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for ParamOverrides {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = ParamOverrides;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object of CartPole parameters")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> std::result::Result<ParamOverrides, A::Error> {
                use serde::de::Error as _;
                const NAMES: [&str; PARAMS.len()] = {
                    let mut n = [""; PARAMS.len()];
                    let mut i = 0;
                    while i < PARAMS.len() {
                        n[i] = PARAMS[i].name;
                        i += 1;
                    }
                    n
                };
                let mut o = ParamOverrides::default();
                while let Some(key) = map.next_key::<String>()? {
                    // Errors are raised while reading the value, so the path names the field.
                    let Some(i) = PARAMS.iter().position(|p| p.name == key) else {
                        return map.next_value_seed(Fail(A::Error::unknown_field(&key, &NAMES)));
                    };
                    if o.values[i].is_some() {
                        let e = A::Error::duplicate_field(PARAMS[i].name);
                        return map.next_value_seed(Fail(e));
                    }
                    o.values[i] = Some(match PARAMS[i].kind {
                        ParamKind::Real => map.next_value::<f64>()?,
                        ParamKind::Whole => f64::from(map.next_value::<u32>()?),
                        ParamKind::Choice(names) => map.next_value_seed(Choice(names))?,
                    });
                }
                Ok(o)
            }
        }
        d.deserialize_map(Visit)
    }
}

/// Reads a value only to fail with the given error (inside the value's path).
struct Fail<E>(E);

impl<'de, E: serde::de::Error> serde::de::DeserializeSeed<'de> for Fail<E> {
    type Value = ParamOverrides;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<Self::Value, D::Error> {
        use serde::de::Error as _;
        let _ = serde::de::IgnoredAny::deserialize(d)?;
        Err(D::Error::custom(self.0))
    }
}

/// A choice's name, read as its index.
struct Choice(&'static [&'static str]);

impl<'de> serde::de::DeserializeSeed<'de> for Choice {
    type Value = f64;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<f64, D::Error> {
        use serde::de::Error as _;
        let v = String::deserialize(d)?;
        self.0
            .iter()
            .position(|n| *n == v)
            .map(|i| i as f64)
            .ok_or_else(|| D::Error::unknown_variant(&v, self.0))
    }
}

/// One CartPole variant: a name and its parameter overrides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    pub name: String,
    #[serde(default)]
    pub params: ParamOverrides,
}

/// Which list a variant comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Unseen,
    Custom,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Unseen => "unseen",
            Split::Custom => "custom",
        }
    }
}

/// A variant with its parameters resolved against the config's base.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedVariant {
    pub name: String,
    pub split: Split,
    pub params: CartPoleParams,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assignments_parse_and_reject() {
        let o = ParamOverrides::parse_assignments("masspole=0.15, length=0.55").unwrap();
        assert_eq!(
            (o.get("masspole"), o.get("length")),
            (Some(0.15), Some(0.55))
        );
        let err = ParamOverrides::parse_assignments("maspole=1").unwrap_err();
        assert!(err.contains("did you mean `masspole`"), "{err}");
        for (text, expect) in [
            ("length=abc", "not a number"),
            ("masspole=0.1,masspole=0.2", "masspole is given twice"),
            ("masspole=0.1,,length=0.5", "empty item"),
            ("masspole=0.1,", "empty item"),
            ("", "empty"),
            ("integrator=rk4", "not one of"),
        ] {
            let err = ParamOverrides::parse_assignments(text).unwrap_err();
            assert!(err.contains(expect), "{text}: {err}");
        }
        let o = ParamOverrides::parse_assignments("integrator=semi-implicit-euler,max_steps=500")
            .unwrap();
        let json = serde_json::to_string(&o).unwrap();
        assert_eq!(
            json,
            r#"{"integrator":"semi-implicit-euler","max_steps":500}"#
        );
        assert_eq!(serde_json::from_str::<ParamOverrides>(&json).unwrap(), o);
    }
}
