//! Mountain car with hidden parameters: Gymnasium's `MountainCarContinuous-v0`, bit for bit,
//! float32 state included.
//!
//! ## Description
//! A car sits in a valley between two hills (the track's height is `sin 3x`); its engine is
//! too weak to climb the right hill directly, so it must rock back and forth to build momentum.
//! One step from position `x` and velocity `v` under action `a` (Gymnasium's
//! `gymnasium/envs/classic_control/continuous_mountain_car.py`):
//! - `f = clip(a, −1, 1)`; `v += f·power − 0.0025 cos 3x`, clipped to `±max_speed`;
//! - `x += v`, clipped to `[min_position, max_position]`; at the left wall a negative `v` is
//!   set to 0 (an inelastic wall), at the right one it is kept.
//!
//! **Float32 as Gymnasium has it.** Gymnasium keeps the state in a float32 array and does the
//! arithmetic on NumPy scalars, so NumPy 2's promotion rules (NEP 50) decide each operation's
//! precision: next to a float32 a Python float is rounded to float32 first, in arithmetic and
//! in comparisons alike; a clip replaces a float32 by a Python float (the bound, float64 until
//! the state is stored); `force·power` is float32 unless the action was clipped (then it is the
//! float64 `±power`). This module models those scalars ([`Num`]) instead of guessing, and the
//! recorded trajectories match to the bit. Gymnasium's `reset` leaves a *float64* state, so the
//! first step after a reset is computed in float64 (and stored as float32): [`MountainCar::reset`]
//! does the same; [`MountainCar::set_state`] gives the float32 state every later step has, and
//! [`MountainCar::set_state_float64`] the float64 one.
//!
//! ## Action space
//! One force, an `f64` handed to [`MountainCar::step`], rounded to float32 (Gymnasium's action
//! dtype) and clipped to `[-1, 1]`; the reward's penalty uses the unclipped value.
//!
//! ## Observation space
//! | index | observation | min           | max          |
//! |-------|-------------|---------------|--------------|
//! | 0     | position, m | min_position  | max_position |
//! | 1     | velocity    | -max_speed    | max_speed    |
//!
//! The float32 state itself, widened exactly to `f64` (position in metres, velocity in metres
//! per step).
//!
//! ## Rewards
//! `100` on reaching the goal, minus `0.1 a²` every step (`a` unclipped).
//!
//! ## Starting state
//! Position uniform in `[init_position_low, init_position_high]` (Gymnasium's `[-0.6, -0.4]`),
//! velocity 0.
//!
//! ## Episode end
//! *Terminated* when `x ≥ goal_position` and `v ≥ goal_velocity`. *Truncated* when the step count
//! reaches `max_steps` (999). Stepping on after termination goes on with the same rules, as
//! in Gymnasium.
//!
//! ## Arguments
//! See [`MountainCarParams`] and the parameter table [`PARAMS`].

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::params::{ParamError, ParamKind};
use super::table::{check_fields, finite, positive, step_count, Param};
use super::Outcome;

/// What one step returns: `[position, velocity]` after it.
pub type Step = Outcome<2>;

/// Physical parameters and starting distribution of one MountainCarContinuous variant;
/// fields are Gymnasium's attribute names. `Default` is Gymnasium's `MountainCarContinuous-v0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountainCarParams {
    /// Left wall, m.
    pub min_position: f64,
    /// Right wall, m.
    pub max_position: f64,
    /// Speed limit, m per step.
    pub max_speed: f64,
    /// Position to reach, m.
    pub goal_position: f64,
    /// Least velocity at the goal, m per step (Gymnasium's default 0: any forward speed).
    pub goal_velocity: f64,
    /// Velocity gained per step per unit of force, m per step per step.
    pub power: f64,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
    /// Starting position interval, m.
    pub init_position_low: f64,
    pub init_position_high: f64,
}

impl Default for MountainCarParams {
    fn default() -> Self {
        MountainCarParams {
            min_position: -1.2,
            max_position: 0.6,
            max_speed: 0.07,
            goal_position: 0.45,
            goal_velocity: 0.0,
            power: 0.0015,
            max_steps: 999,
            init_position_low: -0.6,
            init_position_high: -0.4,
        }
    }
}

/// Every field of [`MountainCarParams`], in its declaration order.
pub const PARAMS: [Param<MountainCarParams>; 9] = [
    Param {
        name: "min_position",
        unit: "m",
        about: "left wall (inelastic)",
        kind: ParamKind::Real,
        get: |p| p.min_position,
        set: |p, v| p.min_position = v,
        check: finite,
    },
    Param {
        name: "max_position",
        unit: "m",
        about: "right wall",
        kind: ParamKind::Real,
        get: |p| p.max_position,
        set: |p, v| p.max_position = v,
        check: finite,
    },
    Param {
        name: "max_speed",
        unit: "m/step",
        about: "speed limit (the velocity is clipped to it)",
        kind: ParamKind::Real,
        get: |p| p.max_speed,
        set: |p, v| p.max_speed = v,
        check: positive,
    },
    Param {
        name: "goal_position",
        unit: "m",
        about: "position that ends the episode",
        kind: ParamKind::Real,
        get: |p| p.goal_position,
        set: |p, v| p.goal_position = v,
        check: finite,
    },
    Param {
        name: "goal_velocity",
        unit: "m/step",
        about: "least velocity at the goal",
        kind: ParamKind::Real,
        get: |p| p.goal_velocity,
        set: |p, v| p.goal_velocity = v,
        check: finite,
    },
    Param {
        name: "power",
        unit: "m/step²",
        about: "velocity gained per step at full force",
        kind: ParamKind::Real,
        get: |p| p.power,
        set: |p, v| p.power = v,
        check: positive,
    },
    Param {
        name: "max_steps",
        unit: "steps",
        about: "truncation",
        kind: ParamKind::Whole,
        get: |p| p.max_steps as f64,
        set: |p, v| p.max_steps = v as u32,
        check: step_count,
    },
    Param {
        name: "init_position_low",
        unit: "m",
        about: "lowest starting position (velocity starts at 0)",
        kind: ParamKind::Real,
        get: |p| p.init_position_low,
        set: |p, v| p.init_position_low = v,
        check: finite,
    },
    Param {
        name: "init_position_high",
        unit: "m",
        about: "highest starting position",
        kind: ParamKind::Real,
        get: |p| p.init_position_high,
        set: |p, v| p.init_position_high = v,
        check: finite,
    },
];

impl MountainCarParams {
    /// Every field passes its check in [`PARAMS`] (all finite; `max_speed` and `power`
    /// positive; `max_steps` at least 1), `min_position < max_position`, the goal within
    /// reach (`goal_position ≤ max_position`), and the starting interval ordered and between
    /// the walls.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(&PARAMS, self)?;
        let err = |field, value, reason| {
            Err(ParamError {
                field,
                value,
                reason,
            })
        };
        if self.min_position >= self.max_position {
            return err(
                "min_position",
                self.min_position,
                "must be less than max_position",
            );
        }
        if self.goal_position > self.max_position {
            return err(
                "goal_position",
                self.goal_position,
                "must be at most max_position (beyond the wall the car never reaches it)",
            );
        }
        if self.init_position_low > self.init_position_high {
            return err(
                "init_position_low",
                self.init_position_low,
                "must be at most init_position_high",
            );
        }
        if self.init_position_low < self.min_position || self.init_position_high > self.max_position
        {
            return err(
                "init_position_low",
                self.init_position_low,
                "the starting interval must lie between min_position and max_position",
            );
        }
        Ok(())
    }
}

/// A number as Gymnasium's step holds it, with NumPy 2's promotion (NEP 50): a float32 or
/// float64 NumPy scalar, or a Python float (or int), which is "weak": next to a float32 it is
/// rounded to float32 first, next to anything else it is a float64.
#[derive(Debug, Clone, Copy)]
enum Num {
    F32(f32),
    F64(f64),
    Py(f64),
}

/// Two operands brought to their common precision.
enum Pair {
    F32(f32, f32),
    F64(f64, f64),
}

impl Num {
    fn pair(self, other: Num) -> (Pair, bool) {
        use Num::*;
        match (self, other) {
            (F32(a), F32(b)) => (Pair::F32(a, b), false),
            (F32(a), Py(b)) => (Pair::F32(a, b as f32), false),
            (Py(a), F32(b)) => (Pair::F32(a as f32, b), false),
            (Py(a), Py(b)) => (Pair::F64(a, b), true),
            (a, b) => (Pair::F64(a.wide(), b.wide()), false),
        }
    }

    /// `self op other` in the promoted precision; two Python floats give a Python float.
    fn apply(self, other: Num, op32: fn(f32, f32) -> f32, op64: fn(f64, f64) -> f64) -> Num {
        match self.pair(other) {
            (Pair::F32(a, b), _) => Num::F32(op32(a, b)),
            (Pair::F64(a, b), true) => Num::Py(op64(a, b)),
            (Pair::F64(a, b), false) => Num::F64(op64(a, b)),
        }
    }

    fn add(self, other: Num) -> Num {
        self.apply(other, |a, b| a + b, |a, b| a + b)
    }

    fn sub(self, other: Num) -> Num {
        self.apply(other, |a, b| a - b, |a, b| a - b)
    }

    fn mul(self, other: Num) -> Num {
        self.apply(other, |a, b| a * b, |a, b| a * b)
    }

    fn cmp(self, other: Num, op32: fn(&f32, &f32) -> bool, op64: fn(&f64, &f64) -> bool) -> bool {
        match self.pair(other).0 {
            Pair::F32(a, b) => op32(&a, &b),
            Pair::F64(a, b) => op64(&a, &b),
        }
    }

    fn gt(self, other: Num) -> bool {
        self.cmp(other, f32::gt, f64::gt)
    }

    fn lt(self, other: Num) -> bool {
        self.cmp(other, f32::lt, f64::lt)
    }

    fn ge(self, other: Num) -> bool {
        self.cmp(other, f32::ge, f64::ge)
    }

    fn eq(self, other: Num) -> bool {
        self.cmp(other, f32::eq, f64::eq)
    }

    /// The value as a float64 (exact): what `math.cos` and `float()` see.
    fn wide(self) -> f64 {
        match self {
            Num::F32(a) => f64::from(a),
            Num::F64(a) | Num::Py(a) => a,
        }
    }

    /// The value stored into Gymnasium's float32 state array.
    fn narrow(self) -> f32 {
        match self {
            Num::F32(a) => a,
            Num::F64(a) | Num::Py(a) => a as f32,
        }
    }
}

/// Python's `max(a, b)`: `a` unless `b > a`.
fn py_max(a: Num, b: Num) -> Num {
    if b.gt(a) {
        b
    } else {
        a
    }
}

/// Python's `min(a, b)`: `a` unless `b < a`.
fn py_min(a: Num, b: Num) -> Num {
    if b.lt(a) {
        b
    } else {
        a
    }
}

/// One MountainCarContinuous instance: parameters, state `[x, v]`, step counter.
#[derive(Debug, Clone)]
pub struct MountainCar {
    params: MountainCarParams,
    state: [f64; 2],
    /// The state is a float32 array (after any step, or [`MountainCar::set_state`]); `false`
    /// after a reset, whose state Gymnasium keeps in float64 until the first step.
    float32: bool,
    steps: u32,
}

impl MountainCar {
    /// A car with validated parameters, at rest at 0 until [`MountainCar::reset`].
    pub fn new(params: MountainCarParams) -> Result<MountainCar, ParamError> {
        params.validate()?;
        Ok(MountainCar {
            params,
            state: [0.0; 2],
            float32: true,
            steps: 0,
        })
    }

    pub fn params(&self) -> &MountainCarParams {
        &self.params
    }

    /// A position from the starting interval, at rest, in float64 as Gymnasium's reset leaves
    /// it; returns the first observation (float32).
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f64; 2] {
        let p = &self.params;
        let x = rng.random_range(p.init_position_low..=p.init_position_high);
        self.set_state_float64([x, 0.0]);
        self.observe()
    }

    /// Put the car in `[x, v]` rounded to float32: Gymnasium's `env.unwrapped.state` as every
    /// step leaves it. Restarts the step counter.
    pub fn set_state(&mut self, state: [f64; 2]) {
        self.state = state.map(|v| f64::from(v as f32));
        self.float32 = true;
        self.steps = 0;
    }

    /// Put the car in `[x, v]` kept in float64, as Gymnasium's reset leaves it: the next step
    /// is computed in float64. Restarts the step counter.
    pub fn set_state_float64(&mut self, state: [f64; 2]) {
        self.state = state;
        self.float32 = false;
        self.steps = 0;
    }

    /// `[x, v]`: m, m per step.
    pub fn state(&self) -> [f64; 2] {
        self.state
    }

    /// Steps taken since the last reset.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    fn observe(&self) -> [f64; 2] {
        self.state.map(|v| f64::from(v as f32))
    }

    /// Advance one step under `force` (rounded to float32; clipped to ±1 for the dynamics).
    #[inline]
    pub fn step(&mut self, force: f64) -> Step {
        use Num::{Py, F32, F64};
        let p = &self.params;
        let [x, v] = self.state;
        let (mut position, mut velocity) = if self.float32 {
            (F32(x as f32), F32(v as f32))
        } else {
            (F64(x), F64(v))
        };
        let action = F32(force as f32);
        let force = py_min(py_max(action, Py(-1.0)), Py(1.0));
        let slope = Py(0.0025).mul(Py(Py(3.0).mul(position).wide().cos()));
        velocity = velocity.add(force.mul(Py(p.power)).sub(slope));
        if velocity.gt(Py(p.max_speed)) {
            velocity = Py(p.max_speed);
        }
        if velocity.lt(Py(-p.max_speed)) {
            velocity = Py(-p.max_speed);
        }
        position = position.add(velocity);
        if position.gt(Py(p.max_position)) {
            position = Py(p.max_position);
        }
        if position.lt(Py(p.min_position)) {
            position = Py(p.min_position);
        }
        if position.eq(Py(p.min_position)) && velocity.lt(Py(0.0)) {
            velocity = Py(0.0);
        }
        let terminated = position.ge(Py(p.goal_position)) && velocity.ge(Py(p.goal_velocity));
        // `math.pow(a, 2)` of a float32 is exact in float64, so `a * a` is the same number.
        let a = action.wide();
        let reward = (if terminated { 100.0 } else { 0.0 }) - a * a * 0.1;
        self.state = [position, velocity].map(|n| f64::from(n.narrow()));
        self.float32 = true;
        self.steps += 1;
        Step {
            obs: self.observe(),
            reward,
            terminated,
            truncated: self.steps >= p.max_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::table::find;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_table_reads_and_writes_every_field() {
        let mut p = MountainCarParams::default();
        for (i, spec) in PARAMS.iter().enumerate() {
            let v = 20.0 + i as f64;
            (spec.set)(&mut p, v);
            assert_eq!((spec.get)(&p), v, "{}", spec.name);
        }
        let d = MountainCarParams::default();
        for spec in &PARAMS {
            assert_ne!((spec.get)(&p), (spec.get)(&d), "{}", spec.name);
        }
        let names: Vec<&str> = PARAMS.iter().map(|s| s.name).collect();
        let json = serde_json::to_value(d).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        assert_eq!(names, keys, "the table lists the struct's fields in order");
    }

    #[test]
    fn invalid_parameters_name_their_field() {
        for (field, value) in [
            ("power", 0.0),
            ("power", -0.001),
            ("max_speed", 0.0),
            ("min_position", 0.6),
            ("min_position", f64::NAN),
            ("goal_position", 0.7),
            ("init_position_low", -0.3),
            ("init_position_high", 0.9),
            ("max_steps", 0.0),
        ] {
            let mut p = MountainCarParams::default();
            (find(&PARAMS, field).unwrap().set)(&mut p, value);
            let err = MountainCar::new(p).unwrap_err();
            let named = err.field == field
                || (field == "init_position_high" && err.field == "init_position_low");
            assert!(named, "{field} = {value}: {err}");
        }
    }

    /// NumPy 2's rules on the examples that tell them apart from plain float32 or float64.
    #[test]
    fn numbers_promote_as_in_numpy_2() {
        use Num::*;
        // `np.float32(1) + 2**-24 * (1 + 2**-28)` is 1.0: the Python float is rounded first.
        let y = 2f64.powi(-24) * (1.0 + 2f64.powi(-28));
        assert_eq!(F32(1.0).add(Py(y)).wide(), 1.0);
        assert_eq!(
            (1.0 + y) as f32,
            1.0000001,
            "rounding the exact sum would differ"
        );
        // `np.float32(0.1) == 0.1` is True in NumPy 2.
        assert!(F32(0.1).eq(Py(0.1)));
        assert!(!F64(f64::from(0.1f32)).eq(Py(0.1)));
        // float64 wins over float32; two Python floats stay a Python float.
        assert!(matches!(F64(1.0).add(F32(2.0)), F64(_)));
        assert!(matches!(Py(1.0).add(Py(2.0)), Py(_)));
        assert!(matches!(Py(1.0).mul(F32(2.0)), F32(_)));
    }

    #[test]
    fn the_left_wall_stops_the_car_and_the_right_one_does_not() {
        let mut env = MountainCar::new(MountainCarParams::default()).unwrap();
        env.set_state([-1.19, -0.05]);
        let s = env.step(-1.0);
        assert_eq!(s.obs, [f64::from(-1.2f32), 0.0]);
        env.set_state([0.59, 0.05]);
        let s = env.step(1.0);
        assert_eq!(s.obs[0], f64::from(0.6f32));
        assert!(s.obs[1] > 0.0);
        assert!(s.terminated);
        assert!((s.reward - (100.0 - 0.1)).abs() < 1e-12);
    }

    #[test]
    fn speed_is_clipped_and_force_too_but_not_its_penalty() {
        let p = MountainCarParams {
            power: 0.1,
            ..Default::default()
        };
        let mut env = MountainCar::new(p).unwrap();
        env.set_state([-0.5, 0.0]);
        let s = env.step(3.0);
        assert_eq!(s.obs[1], f64::from(0.07f32));
        assert!(
            (s.reward + 0.9).abs() < 1e-6,
            "0.1 · 3² with the unclipped action"
        );
        let mut a = MountainCar::new(MountainCarParams::default()).unwrap();
        let mut b = a.clone();
        a.set_state([-0.5, 0.01]);
        b.set_state([-0.5, 0.01]);
        assert_eq!(a.step(5.0).obs, b.step(1.0).obs);
    }

    #[test]
    fn terminates_at_the_goal_with_enough_speed() {
        let p = MountainCarParams {
            goal_velocity: 0.01,
            ..Default::default()
        };
        let mut env = MountainCar::new(p).unwrap();
        env.set_state([0.44, 0.02]);
        assert!(env.step(1.0).terminated);
        env.set_state([0.449, -0.001]);
        let s = env.step(0.0);
        assert!(!s.terminated, "{:?}", s.obs);
    }

    #[test]
    fn reset_starts_at_rest_in_float64_and_truncates() {
        let p = MountainCarParams {
            max_steps: 3,
            ..Default::default()
        };
        let mut env = MountainCar::new(p).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let obs = env.reset(&mut rng);
            let [x, v] = env.state();
            assert!((-0.6..=-0.4).contains(&x) && v == 0.0);
            assert_eq!(obs, [f64::from(x as f32), 0.0]);
        }
        let flags: Vec<bool> = (0..4).map(|_| env.step(0.0).truncated).collect();
        assert_eq!(flags, [false, false, true, true]);
        for v in env.state() {
            assert_eq!(v, f64::from(v as f32), "float32 after a step");
        }
    }
}
