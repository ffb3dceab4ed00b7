//! Parameter tables for the environments after CartPole: the shape of CartPole's
//! [`super::PARAMS`] (name, unit, meaning, kind, getter, setter, check), generic over the
//! parameter struct, and the checks they share. Overrides, `metarl simulate --param` and
//! validation go through a table, so a field is listed once.

use super::params::{ParamError, ParamKind};

/// One field of an environment's parameters `P`. Values travel as `f64` (a whole number too).
#[derive(Debug)]
pub struct Param<P: 'static> {
    /// The field's name: Gymnasium's attribute in lower case.
    pub name: &'static str,
    pub unit: &'static str,
    pub about: &'static str,
    pub kind: ParamKind,
    pub get: fn(&P) -> f64,
    pub set: fn(&mut P, f64),
    /// `Err(reason)` for a value no environment can have, whatever the other fields.
    pub check: fn(f64) -> Result<(), &'static str>,
}

impl<P> Param<P> {
    /// Parse a value from text (`--param name=value`).
    pub fn parse(&self, text: &str) -> Result<f64, String> {
        let text = text.trim();
        match self.kind {
            ParamKind::Whole => text
                .parse::<u32>()
                .map(f64::from)
                .map_err(|_| format!("`{text}` is not a whole number")),
            ParamKind::Real => text
                .parse::<f64>()
                .map_err(|_| format!("`{text}` is not a number")),
            ParamKind::Choice(names) => names
                .iter()
                .position(|n| *n == text)
                .map(|i| i as f64)
                .ok_or_else(|| format!("`{text}` is not one of {}", names.join(", "))),
        }
    }
}

/// The entry of `table` named `name`.
pub fn find<'t, P>(table: &'t [Param<P>], name: &str) -> Option<&'t Param<P>> {
    table.iter().find(|p| p.name == name)
}

/// Every field of `p` through its check, in table order; the first failure names its field.
pub fn check_fields<P>(table: &[Param<P>], p: &P) -> Result<(), ParamError> {
    for spec in table {
        let value = (spec.get)(p);
        (spec.check)(value).map_err(|reason| ParamError {
            field: spec.name,
            value,
            reason,
        })?;
    }
    Ok(())
}

/// `Err` naming `field` unless `low <= high`: an interval of the starting state.
pub fn ordered(
    field: &'static str,
    low: f64,
    high: f64,
    reason: &'static str,
) -> Result<(), ParamError> {
    if low <= high {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value: low,
            reason,
        })
    }
}

pub fn positive(v: f64) -> Result<(), &'static str> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err("must be a finite number greater than 0")
    }
}

pub fn non_negative(v: f64) -> Result<(), &'static str> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err("must be a finite number, 0 or greater")
    }
}

pub fn finite(v: f64) -> Result<(), &'static str> {
    if v.is_finite() {
        Ok(())
    } else {
        Err("must be a finite number")
    }
}

pub fn step_count(v: f64) -> Result<(), &'static str> {
    if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
        Ok(())
    } else {
        Err("must be a whole number, at least 1")
    }
}
