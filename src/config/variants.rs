//! Variants: a name and parameter overrides resolved against the config's base, and the
//! overrides themselves, driven by the parameter table [`PARAMS`].

use serde::{Deserialize, Serialize};

use super::suggestion;
use crate::env::point_robot::Reward;
use crate::env::{EnvKind, EnvParams, ParamKind, ParamRef};

/// Domain randomisation: a real parameter drawn afresh for every episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Range {
    /// Uniform on `[a, b]`.
    Uniform([f64; 2]),
    /// Log-uniform on `[a, b]` (both of one sign, neither 0): `sign · exp(U(ln|a|, ln|b|))`.
    LogUniform([f64; 2]),
}

impl Range {
    pub fn bounds(self) -> [f64; 2] {
        match self {
            Range::Uniform(b) | Range::LogUniform(b) => b,
        }
    }

    /// The range's centre (arithmetic, or geometric for log-uniform): the variant's nominal
    /// value where one value is needed (reports, the mismatched donor).
    pub fn nominal(self) -> f64 {
        match self {
            Range::Uniform([a, b]) => 0.5 * (a + b),
            Range::LogUniform([a, b]) => a.signum() * (a.abs() * b.abs()).sqrt(),
        }
    }

    /// The value at `u ∈ [0, 1)`.
    pub fn at(self, u: f64) -> f64 {
        match self {
            Range::Uniform([a, b]) => a + (b - a) * u,
            Range::LogUniform([a, b]) => {
                let (la, lb) = (a.abs().ln(), b.abs().ln());
                a.signum() * (la + (lb - la) * u).exp()
            }
        }
    }

    /// `Err(reason)` for a range that is empty, unordered or (log-uniform) crosses 0.
    fn check(self) -> std::result::Result<(), &'static str> {
        let [a, b] = self.bounds();
        if !(a.is_finite() && b.is_finite() && a <= b) {
            return Err("needs finite bounds [a, b] with a <= b");
        }
        if matches!(self, Range::LogUniform(_)) && a * b <= 0.0 {
            return Err("needs bounds of one sign, neither 0");
        }
        Ok(())
    }
}

/// As the config writes it, `{"uniform": [0.05, 0.3]}`: errors quote the range, not its centre.
impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let kind = match self {
            Range::Uniform(_) => "uniform",
            Range::LogUniform(_) => "log_uniform",
        };
        let [a, b] = self.bounds();
        write!(f, r#"{{"{kind}": [{a}, {b}]}}"#)
    }
}

/// Every parameter name of every environment, once: CartPole's table, then the fields of
/// Pendulum's that CartPole lacks (`max_steps` is both's), then Acrobot's that neither has
/// (`dt`, `max_steps` and the starting intervals are Pendulum's names too), then the grid's,
/// then MountainCar's (`max_speed` and `max_steps` are Pendulum's names too), then the point
/// robot's (`max_steps` again). The slots of
/// [`ParamOverrides`], which a variant's `params` fill before the config's `env.kind` says
/// which table they belong to.
const SLOTS: [&str; 44] = [
    "gravity",
    "masscart",
    "masspole",
    "length",
    "force_mag",
    "tau",
    "integrator",
    "x_threshold",
    "theta_threshold",
    "max_steps",
    "g",
    "m",
    "l",
    "dt",
    "max_speed",
    "max_torque",
    "init_theta_low",
    "init_theta_high",
    "init_theta_dot_low",
    "init_theta_dot_high",
    "torque_sign",
    "link_length_1",
    "link_length_2",
    "link_mass_1",
    "link_mass_2",
    "link_com_pos_1",
    "link_com_pos_2",
    "link_moi",
    "max_vel_1",
    "max_vel_2",
    "num_cells",
    "goal_x",
    "goal_y",
    "min_position",
    "max_position",
    "goal_position",
    "goal_velocity",
    "power",
    "init_position_low",
    "init_position_high",
    "goal_angle",
    "reward",
    "goal_radius",
    "max_action",
];

/// Every parameter name a config's `env` and a variant's `params` accept (besides `env.kind`).
pub fn param_slots() -> &'static [&'static str] {
    &SLOTS
}

/// The first environment's field named like slot `i` in the order of [`SLOTS`] (how a value
/// is read).
fn slot_ref(i: usize) -> ParamRef {
    [
        EnvKind::CartPole,
        EnvKind::Pendulum,
        EnvKind::Acrobot,
        EnvKind::GridNavi,
        EnvKind::MountainCarContinuous,
        EnvKind::PointRobot,
    ]
    .into_iter()
    .find_map(|k| k.param(SLOTS[i]))
    .expect("every slot is a field of an environment")
}

fn slot_of(name: &str) -> Option<usize> {
    SLOTS.iter().position(|s| *s == name)
}

/// Overrides of an environment's Gymnasium constants, by name; absent fields keep the base
/// value. In JSON an object such as `{"masspole": 0.2, "length": 0.6}`; a real parameter may
/// be a [`Range`] instead, `{"masspole": {"uniform": [0.05, 0.3]}}`. The config's `env` also
/// names the environment, `{"kind": "pendulum", "m": 0.5}` (CartPole when absent). The names
/// are every environment's; [`ParamOverrides::check`] refuses one of another environment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamOverrides {
    /// `env.kind` (only the config's `env` may set it).
    pub kind: Option<EnvKind>,
    /// One slot per name of [`SLOTS`]; a range's slot holds its nominal value.
    values: [Option<f64>; SLOTS.len()],
    ranges: [Option<Range>; SLOTS.len()],
}

// By hand: the standard library derives `Default` for arrays of at most 32.
impl Default for ParamOverrides {
    fn default() -> Self {
        ParamOverrides {
            kind: None,
            values: [None; SLOTS.len()],
            ranges: [None; SLOTS.len()],
        }
    }
}

impl ParamOverrides {
    /// The override of `name`, if set.
    pub fn get(&self, name: &str) -> Option<f64> {
        slot_of(name).and_then(|i| self.values[i])
    }

    /// Set the override of `name` (a parameter name of an environment).
    pub fn set(&mut self, name: &str, value: f64) {
        let i = slot_of(name).expect("a parameter name of an environment");
        self.values[i] = Some(value);
    }

    /// The ranged parameters of an environment of `kind`, as (row of its table, range).
    pub fn ranges(&self, kind: EnvKind) -> Vec<(usize, Range)> {
        self.ranges
            .iter()
            .enumerate()
            .filter_map(|(i, r)| Some((kind.param(SLOTS[i])?.row, (*r)?)))
            .collect()
    }

    /// The one check of a set of overrides, the config's `env` (on Gymnasium's constants) and
    /// each variant's `params` (on the resolved `env`) alike: every name a parameter of
    /// `base`'s environment, every range well-formed, its parameter's check passed at both
    /// ends (and, for a parameter that may not be 0, not across 0), then the environment the
    /// overrides make of `base` (ranges at their centres). Ranges come first, so that an error
    /// quotes the range the user wrote and never its centre, a value they did not write.
    /// `Err("field: reason")`.
    pub fn check(&self, base: &EnvParams) -> std::result::Result<(), String> {
        let kind = base.kind();
        for (i, _) in self.values.iter().enumerate().filter(|(_, v)| v.is_some()) {
            if kind.param(SLOTS[i]).is_none() {
                let names: Vec<&str> = kind.params().map(ParamRef::name).collect();
                return Err(format!(
                    "{}: not a parameter of {} (env.kind); its parameters are {}",
                    SLOTS[i],
                    kind.name(),
                    names.join(", ")
                ));
            }
        }
        for (row, r) in self.ranges(kind) {
            let spec = ParamRef { kind, row };
            let name = spec.name();
            r.check().map_err(|e| format!("{name}: {r} {e}"))?;
            let [a, b] = r.bounds();
            if a < 0.0 && b > 0.0 {
                if let Err(e) = spec.check(0.0) {
                    return Err(format!("{name}: {r} includes 0, and {name} {e}"));
                }
            }
            // Each parameter's check is its own (`validate` is field by field).
            for end in [a, b] {
                spec.check(end)
                    .map_err(|e| format!("{name}: {r}: its end {end} {e}"))?;
            }
        }
        self.apply(base).validate().map_err(|e| e.to_string())
    }

    /// `base` with these overrides applied (ranges at their nominal values; names of another
    /// environment, which [`ParamOverrides::check`] refuses, are skipped).
    pub fn apply(&self, base: &EnvParams) -> EnvParams {
        let mut p = *base;
        for (i, v) in self.values.iter().enumerate() {
            if let (Some(v), Some(spec)) = (v, base.kind().param(SLOTS[i])) {
                spec.set(&mut p, *v);
            }
        }
        p
    }

    /// Parse `masspole=0.15,length=0.55` (parameter names, each at most once).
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
            let i = slot_of(key)
                .ok_or_else(|| format!("unknown parameter `{key}`{}", suggestion(key, &SLOTS)))?;
            if o.values[i].is_some() {
                return Err(format!("{key} is given twice"));
            }
            o.values[i] = Some(
                slot_ref(i)
                    .parse(value)
                    .map_err(|e| format!("{key}: {e}"))?,
            );
        }
        Ok(o)
    }
}

impl Serialize for ParamOverrides {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let set: Vec<(usize, f64)> = (0..SLOTS.len())
            .filter_map(|i| self.values[i].map(|v| (i, v)))
            .collect();
        let mut map = s.serialize_map(Some(set.len() + usize::from(self.kind.is_some())))?;
        if let Some(kind) = self.kind {
            map.serialize_entry("kind", kind.name())?;
        }
        for (i, v) in set {
            let name = SLOTS[i];
            if let Some(r) = self.ranges[i] {
                map.serialize_entry(name, &r)?;
                continue;
            }
            match slot_ref(i).kind() {
                ParamKind::Real => map.serialize_entry(name, &v)?,
                ParamKind::Whole => map.serialize_entry(name, &(v as u64))?,
                ParamKind::Choice(names) => map.serialize_entry(name, names[v as usize])?,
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
                const NAMES: [&str; SLOTS.len() + 1] = {
                    let mut n = ["kind"; SLOTS.len() + 1];
                    let mut i = 0;
                    while i < SLOTS.len() {
                        n[i + 1] = SLOTS[i];
                        i += 1;
                    }
                    n
                };
                let mut o = ParamOverrides::default();
                while let Some(key) = map.next_key::<String>()? {
                    if key == "kind" {
                        if o.kind.is_some() {
                            return map.next_value_seed(Fail(A::Error::duplicate_field("kind")));
                        }
                        o.kind = Some(map.next_value_seed(KindName)?);
                        continue;
                    }
                    // Errors are raised while reading the value, so the path names the field.
                    let Some(i) = slot_of(&key) else {
                        return map.next_value_seed(Fail(A::Error::unknown_field(&key, &NAMES)));
                    };
                    if o.values[i].is_some() {
                        let e = A::Error::duplicate_field(SLOTS[i]);
                        return map.next_value_seed(Fail(e));
                    }
                    o.values[i] = Some(match slot_ref(i).kind() {
                        ParamKind::Real => match map.next_value_seed(RealOrRange)? {
                            RealSetting::Value(v) => v,
                            RealSetting::Range(r) => {
                                o.ranges[i] = Some(r);
                                r.nominal()
                            }
                        },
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

/// A real parameter's setting: a number, or a range.
enum RealSetting {
    Value(f64),
    Range(Range),
}

struct RealOrRange;

impl<'de> serde::de::DeserializeSeed<'de> for RealOrRange {
    type Value = RealSetting;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<RealSetting, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for RealOrRange {
    type Value = RealSetting;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(r#"a number, or {"uniform": [a, b]} or {"log_uniform": [a, b]}"#)
    }
    fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<RealSetting, E> {
        Ok(RealSetting::Value(v))
    }
    fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<RealSetting, E> {
        Ok(RealSetting::Value(v as f64))
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<RealSetting, E> {
        Ok(RealSetting::Value(v as f64))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(
        self,
        map: A,
    ) -> std::result::Result<RealSetting, A::Error> {
        Range::deserialize(serde::de::value::MapAccessDeserializer::new(map))
            .map(RealSetting::Range)
    }
}

/// An environment's name (`env.kind`), as `metarl simulate --env` takes it.
struct KindName;

impl<'de> serde::de::DeserializeSeed<'de> for KindName {
    type Value = EnvKind;
    fn deserialize<D: serde::Deserializer<'de>>(
        self,
        d: D,
    ) -> std::result::Result<EnvKind, D::Error> {
        use serde::de::Error as _;
        const NAMES: [&str; 5] = [
            "cartpole",
            "pendulum",
            "acrobot",
            "mountain-car-continuous",
            "grid-navi",
        ];
        let v = String::deserialize(d)?;
        EnvKind::ALL
            .into_iter()
            .find(|k| k.name() == v)
            .ok_or_else(|| D::Error::unknown_variant(&v, &NAMES))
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
    /// The parameters (ranged ones at their nominal values).
    pub params: EnvParams,
    /// Parameters drawn afresh for every episode, as (row of the environment's table, range).
    pub ranges: Vec<(usize, Range)>,
}

impl ResolvedVariant {
    /// The largest return an episode can have: CartPole's one per step up to `max_steps` (the
    /// top of its range when it is drawn per episode); Pendulum's and Acrobot's 0 (every step
    /// costs, Acrobot's all but a terminal one); MountainCar's 100 (the goal's reward, less
    /// the force's cost); the point robot's one per step when sparse, 0 when dense.
    pub fn max_return(&self) -> f64 {
        match self.params {
            EnvParams::Pendulum(_) | EnvParams::Acrobot(_) => 0.0,
            EnvParams::PointRobot(p) if p.reward == Reward::Dense => 0.0,
            EnvParams::PointRobot(_) => self.longest_episode(),
            EnvParams::MountainCar(_) => 100.0,
            EnvParams::CartPole(_) | EnvParams::GridNavi(_) => self.longest_episode(),
        }
    }

    /// The most steps an episode can take: `max_steps`, the top of its range when it is
    /// drawn per episode.
    pub fn longest_episode(&self) -> f64 {
        self.ranges
            .iter()
            .filter(|(row, _)| self.param(*row).name() == "max_steps")
            .map(|(_, r)| r.bounds()[1])
            .fold(self.params.max_steps() as f64, f64::max)
    }

    /// What returns can be: CartPole's `[0, max_return]`, Pendulum's `(−∞, 0]`, Acrobot's
    /// `[−longest episode, 0]` (−1 per step up to a `max_steps` that may be drawn per episode),
    /// MountainCar's `(−∞, 100]` (its force's cost is on the unclipped action), the grid's
    /// `[−0.1, 1] × max_steps`, the point robot's `[0, max_steps]` sparse and `(−∞, 0]` dense.
    pub fn return_range(&self) -> (f64, f64) {
        match self.params {
            EnvParams::CartPole(_) => (0.0, self.max_return()),
            EnvParams::Pendulum(_) => (f64::NEG_INFINITY, 0.0),
            EnvParams::Acrobot(_) => (-self.longest_episode(), 0.0),
            EnvParams::MountainCar(_) => (f64::NEG_INFINITY, 100.0),
            // −0.1 off the goal, +1 on it, every step.
            EnvParams::GridNavi(_) => (-0.1 * self.max_return(), self.max_return()),
            EnvParams::PointRobot(p) if p.reward == Reward::Dense => (f64::NEG_INFINITY, 0.0),
            EnvParams::PointRobot(_) => (0.0, self.max_return()),
        }
    }

    /// The field of row `row` of this variant's environment.
    pub fn param(&self, row: usize) -> ParamRef {
        ParamRef {
            kind: self.params.kind(),
            row,
        }
    }

    /// A variant with fixed parameters.
    pub fn fixed(name: String, split: Split, params: impl Into<EnvParams>) -> ResolvedVariant {
        ResolvedVariant {
            name,
            split,
            params: params.into(),
            ranges: Vec::new(),
        }
    }

    /// One episode's parameters: the ranges drawn from `rng` (nothing is drawn for a fixed
    /// variant, so fixed configs keep their streams).
    pub fn sample(&self, rng: &mut crate::rng::Rng) -> EnvParams {
        use rand::Rng as _;
        let mut p = self.params;
        for (i, r) in &self.ranges {
            self.param(*i).set(&mut p, r.at(rng.random::<f64>()));
        }
        p
    }

    /// Parameters that stand for the variant in statistics over variants: itself, or for a
    /// ranged one every range at its lower and at its upper end.
    pub fn representatives(&self) -> Vec<EnvParams> {
        if self.ranges.is_empty() {
            return vec![self.params];
        }
        (0..2)
            .map(|end| {
                let mut p = self.params;
                for (i, r) in &self.ranges {
                    self.param(*i).set(&mut p, r.bounds()[end]);
                }
                p
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod range_tests;
