//! The physical parameters of a CartPole variant, and [`PARAMS`]: the one table of their names,
//! units, checks, getters and setters. Config overrides, `--variant key=value`, CSV columns,
//! hidden-parameter detection and reports all go through the table, so a field is listed once.

use serde::{Deserialize, Serialize};

/// Gymnasium's angle threshold: 12 degrees, computed as Gymnasium does.
pub const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;

/// Gymnasium's cart-position threshold.
pub const X_THRESHOLD: f64 = 2.4;

/// How the state is advanced by one `tau` step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Explicit Euler: positions use the old velocities (Gymnasium's default, `"euler"`).
    #[default]
    Euler,
    /// Semi-implicit Euler: velocities first, positions from the new velocities.
    SemiImplicitEuler,
}

impl Integrator {
    /// Names as in configs, in index order.
    pub const NAMES: [&'static str; 2] = ["euler", "semi-implicit-euler"];

    fn index(self) -> f64 {
        match self {
            Integrator::Euler => 0.0,
            Integrator::SemiImplicitEuler => 1.0,
        }
    }

    fn from_index(v: f64) -> Integrator {
        if v == 1.0 {
            Integrator::SemiImplicitEuler
        } else {
            Integrator::Euler
        }
    }
}

/// Physical parameters of one CartPole variant. `Default` is Gymnasium's `CartPole`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CartPoleParams {
    /// Gravitational acceleration, m/s².
    pub gravity: f64,
    /// Mass of the cart, kg.
    pub masscart: f64,
    /// Mass of the pole, kg.
    pub masspole: f64,
    /// Actually *half* the pole's length, m (Gymnasium's convention).
    pub length: f64,
    /// Force of the push applied each step, N; negative when the motor is wired backwards.
    pub force_mag: f64,
    /// Seconds between state updates.
    pub tau: f64,
    /// Integration scheme.
    pub integrator: Integrator,
    /// Cart position beyond which the episode terminates, m.
    pub x_threshold: f64,
    /// Pole angle beyond which the episode terminates, rad.
    pub theta_threshold: f64,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
}

impl Default for CartPoleParams {
    fn default() -> Self {
        CartPoleParams {
            gravity: 9.8,
            masscart: 1.0,
            masspole: 0.1,
            length: 0.5,
            force_mag: 10.0,
            tau: 0.02,
            integrator: Integrator::Euler,
            x_threshold: X_THRESHOLD,
            theta_threshold: THETA_THRESHOLD_RADIANS,
            max_steps: 200,
        }
    }
}

/// A parameter that cannot describe a physical CartPole.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {reason}")]
pub struct ParamError {
    /// Name of the offending field, as in [`CartPoleParams`].
    pub field: &'static str,
    /// The value given.
    pub value: f64,
    /// What a valid value looks like.
    pub reason: &'static str,
}

/// What values a parameter takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A real number.
    Real,
    /// A whole number.
    Whole,
    /// One of named choices, stored as its index.
    Choice(&'static [&'static str]),
}

/// One field of [`CartPoleParams`]. Values travel as `f64` (a choice as its index) so that
/// every consumer — overrides, reports, hidden-parameter targets — handles fields alike.
#[derive(Debug, Clone, Copy)]
pub struct ParamSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub about: &'static str,
    pub kind: ParamKind,
    pub get: fn(&CartPoleParams) -> f64,
    pub set: fn(&mut CartPoleParams, f64),
    /// `Err(reason)` for a value no CartPole can have.
    pub check: fn(f64) -> Result<(), &'static str>,
}

fn positive(v: f64) -> Result<(), &'static str> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err("must be a finite number greater than 0")
    }
}

fn non_negative(v: f64) -> Result<(), &'static str> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err("must be a finite number, 0 or greater")
    }
}

/// A motor's force: any finite non-zero number; negative is a motor wired backwards (Gymnasium
/// computes `force = ±force_mag` the same way).
fn nonzero(v: f64) -> Result<(), &'static str> {
    if v.is_finite() && v != 0.0 {
        Ok(())
    } else {
        Err("must be a finite number other than 0 (negative: the motor is reversed)")
    }
}

fn step_count(v: f64) -> Result<(), &'static str> {
    if v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
        Ok(())
    } else {
        Err("must be at least 1")
    }
}

fn any_choice(_: f64) -> Result<(), &'static str> {
    Ok(())
}

/// Every field of [`CartPoleParams`], in its declaration order.
pub const PARAMS: [ParamSpec; 10] = [
    ParamSpec {
        name: "gravity",
        unit: "m/s²",
        about: "gravitational acceleration",
        kind: ParamKind::Real,
        get: |p| p.gravity,
        set: |p, v| p.gravity = v,
        check: non_negative,
    },
    ParamSpec {
        name: "masscart",
        unit: "kg",
        about: "mass of the cart",
        kind: ParamKind::Real,
        get: |p| p.masscart,
        set: |p, v| p.masscart = v,
        check: positive,
    },
    ParamSpec {
        name: "masspole",
        unit: "kg",
        about: "mass of the pole",
        kind: ParamKind::Real,
        get: |p| p.masspole,
        set: |p, v| p.masspole = v,
        check: positive,
    },
    ParamSpec {
        name: "length",
        unit: "m",
        about: "half the pole's length (Gymnasium's convention)",
        kind: ParamKind::Real,
        get: |p| p.length,
        set: |p, v| p.length = v,
        check: positive,
    },
    ParamSpec {
        name: "force_mag",
        unit: "N",
        about: "force of one push; negative: the motor is wired backwards",
        kind: ParamKind::Real,
        get: |p| p.force_mag,
        set: |p, v| p.force_mag = v,
        check: nonzero,
    },
    ParamSpec {
        name: "tau",
        unit: "s",
        about: "seconds per step",
        kind: ParamKind::Real,
        get: |p| p.tau,
        set: |p, v| p.tau = v,
        check: positive,
    },
    ParamSpec {
        name: "integrator",
        unit: "",
        about: "integration scheme",
        kind: ParamKind::Choice(&Integrator::NAMES),
        get: |p| p.integrator.index(),
        set: |p, v| p.integrator = Integrator::from_index(v),
        check: any_choice,
    },
    ParamSpec {
        name: "x_threshold",
        unit: "m",
        about: "cart position that terminates",
        kind: ParamKind::Real,
        get: |p| p.x_threshold,
        set: |p, v| p.x_threshold = v,
        check: positive,
    },
    ParamSpec {
        name: "theta_threshold",
        unit: "rad",
        about: "pole angle that terminates",
        kind: ParamKind::Real,
        get: |p| p.theta_threshold,
        set: |p, v| p.theta_threshold = v,
        check: positive,
    },
    ParamSpec {
        name: "max_steps",
        unit: "steps",
        about: "truncation",
        kind: ParamKind::Whole,
        get: |p| p.max_steps as f64,
        set: |p, v| p.max_steps = v as u32,
        check: step_count,
    },
];

/// The table's names, in order.
pub fn param_names() -> Vec<&'static str> {
    PARAMS.iter().map(|p| p.name).collect()
}

/// The spec named `name`.
pub fn param(name: &str) -> Option<&'static ParamSpec> {
    PARAMS.iter().find(|p| p.name == name)
}

impl ParamSpec {
    /// The value as written in configs and CSV: a number, or a choice's name.
    pub fn format(&self, p: &CartPoleParams) -> String {
        let v = (self.get)(p);
        match self.kind {
            ParamKind::Choice(names) => names[v as usize].to_string(),
            ParamKind::Whole | ParamKind::Real => format!("{v}"),
        }
    }

    /// Parse a value from text (`--variant key=value`).
    pub fn parse(&self, text: &str) -> Result<f64, String> {
        let text = text.trim();
        let v = match self.kind {
            ParamKind::Choice(names) => names
                .iter()
                .position(|n| *n == text)
                .map(|i| i as f64)
                .ok_or_else(|| {
                    let quoted: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
                    format!("`{text}` is not one of {}", quoted.join(", "))
                })?,
            ParamKind::Whole => text
                .parse::<u32>()
                .map(f64::from)
                .map_err(|_| format!("`{text}` is not a whole number"))?,
            ParamKind::Real => text
                .parse::<f64>()
                .map_err(|_| format!("`{text}` is not a number"))?,
        };
        Ok(v)
    }
}

impl CartPoleParams {
    /// Every field must pass its check in [`PARAMS`]: masses, lengths, `tau` and thresholds
    /// finite and positive, `force_mag` finite and non-zero (negative reverses the motor),
    /// gravity finite and non-negative, `max_steps` at least 1.
    pub fn validate(&self) -> Result<(), ParamError> {
        for spec in &PARAMS {
            let value = (spec.get)(self);
            (spec.check)(value).map_err(|reason| ParamError {
                field: spec.name,
                value,
                reason,
            })?;
        }
        Ok(())
    }

    /// `masspole + masscart`, as Gymnasium's `total_mass`.
    pub fn total_mass(&self) -> f64 {
        self.masspole + self.masscart
    }

    /// `masspole * length`, as Gymnasium's `polemass_length`.
    pub fn polemass_length(&self) -> f64 {
        self.masspole * self.length
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_reads_and_writes_every_field() {
        assert_eq!(param_names().len(), 10);
        let mut p = CartPoleParams::default();
        for (i, spec) in PARAMS.iter().enumerate() {
            let v = match spec.kind {
                ParamKind::Choice(_) => 1.0,
                _ => 3.0 + i as f64,
            };
            (spec.set)(&mut p, v);
            assert_eq!((spec.get)(&p), v, "{}", spec.name);
        }
        // Every field changed: the table covers the whole struct.
        let d = CartPoleParams::default();
        for spec in &PARAMS {
            assert_ne!((spec.get)(&p), (spec.get)(&d), "{}", spec.name);
        }
        assert_eq!(
            param("integrator").unwrap().format(&p),
            "semi-implicit-euler"
        );
        assert_eq!(param("max_steps").unwrap().parse("500"), Ok(500.0));
        assert!(param("max_steps").unwrap().parse("5.5").is_err());
        assert!(param("integrator").unwrap().parse("rk4").is_err());
    }
}
