//! Pendulum with hidden parameters: Gymnasium's `Pendulum-v1`, bit for bit.
//!
//! ## Description
//! A rod of mass `m` and length `l` swings about a fixed pivot at one end; a motor at the pivot
//! applies a bounded torque. The goal is to swing it up and hold it upright, and the torque
//! limit is too small to lift it straight up: it must swing. `θ = 0` is upright, positive
//! counter-clockwise. The equations, clipping and casts are those of Gymnasium's
//! `gymnasium/envs/classic_control/pendulum.py`; the state is `f64`, as there.
//!
//! One step of `dt` seconds under torque `u`, from `(θ, θ̇)`:
//! - `u` is clipped to `±max_torque`;
//! - `θ̇′ = clip(θ̇ + (3g/(2l) sin θ + s · 3/(m l²) u) dt, ±max_speed)` (a uniform rod:
//!   `I = m l²/3`), with `s = torque_sign`: 1 is Gymnasium's pendulum, −1 a motor wired the other
//!   way round (not a Gymnasium attribute; the one thing a feedback policy cannot adapt to
//!   without a context, as CartPole's negative `force_mag`);
//! - `θ′ = θ + θ̇′ dt` (semi-implicit Euler; `θ` is never wrapped, only the cost normalises it).
//!
//! **Float32 where Gymnasium has it.** The action arrives as a float32 array (the dtype of its
//! action space), so under NumPy 2's promotion rules (NEP 50: a Python float next to a float32
//! becomes float32) the torque's terms are float32: `u` is rounded to float32, clipped to
//! `±f32(max_torque)`, `3/(m l²)` is rounded to float32 and multiplied by `u` in float32, and
//! the product is widened into the float64 sum; the cost's `0.001 u²` is
//! `f32(0.001) × powf(u, 2)` in float32. Everything else is float64, and every square is libm's
//! `pow(x, 2)` as in NumPy (see [`super::numpy`]). The recorded trajectories match to the bit.
//!
//! ## Action space
//! One torque in N·m, an `f64` handed to [`Pendulum::step`]; rounded to float32 and clipped to
//! `[-max_torque, max_torque]` (default ±2) as above. Out-of-range torques are allowed.
//!
//! ## Observation space
//! | index | observation        | min         | max        |
//! |-------|--------------------|-------------|------------|
//! | 0     | `x = cos θ`        | -1          | 1          |
//! | 1     | `y = sin θ`        | -1          | 1          |
//! | 2     | angular velocity θ̇ | -max_speed  | max_speed  |
//!
//! Float32 values (Gymnasium's observation dtype), widened exactly to `f64`.
//!
//! ## Rewards
//! `-(norm(θ)² + 0.1 θ̇² + 0.001 u²)` on the state *before* the step and the clipped torque,
//! with `norm(θ)` the angle wrapped into `[-π, π)`. At most 0 (upright, still, no torque); at
//! least about −16.27 with the defaults.
//!
//! ## Starting state
//! `θ ~ U[init_theta_low, init_theta_high]`, `θ̇ ~ U[init_theta_dot_low, init_theta_dot_high]`;
//! Gymnasium's `[-π, π] × [-1, 1]` by default. CaDM's hanging start is
//! `θ ∈ [7π/8, 9π/8]`, `θ̇ ∈ [-0.2, 0.2]`.
//!
//! ## Episode end
//! Never *terminated*. *Truncated* when the step count reaches `max_steps` (200).
//!
//! ## Arguments
//! See [`PendulumParams`] and the parameter table [`PARAMS`].

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::numpy::{clip, clip_f32, pow2, pow2_f32, remainder};
use super::params::{ParamError, ParamKind};
use super::table::{check_fields, finite, ordered, positive, step_count, Param};
use super::Outcome;

/// What one step returns: `[cos θ, sin θ, θ̇]` after it.
pub type Step = Outcome<3>;

/// Physical parameters and starting distribution of one Pendulum variant; fields are
/// Gymnasium's attribute names. `Default` is Gymnasium's `Pendulum-v1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PendulumParams {
    /// Gravitational acceleration, m/s².
    pub g: f64,
    /// Mass of the rod, kg.
    pub m: f64,
    /// Length of the rod, m.
    pub l: f64,
    /// Seconds per step.
    pub dt: f64,
    /// Angular speed limit, rad/s.
    pub max_speed: f64,
    /// Torque limit, N·m.
    pub max_torque: f64,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
    /// Starting angle interval, rad.
    pub init_theta_low: f64,
    pub init_theta_high: f64,
    /// Starting angular velocity interval, rad/s.
    pub init_theta_dot_low: f64,
    pub init_theta_dot_high: f64,
    /// The motor's polarity: 1 (Gymnasium's) or −1 (the applied torque reversed).
    pub torque_sign: f64,
}

impl Default for PendulumParams {
    fn default() -> Self {
        PendulumParams {
            g: 10.0,
            m: 1.0,
            l: 1.0,
            dt: 0.05,
            max_speed: 8.0,
            max_torque: 2.0,
            max_steps: 200,
            init_theta_low: -std::f64::consts::PI,
            init_theta_high: std::f64::consts::PI,
            init_theta_dot_low: -1.0,
            init_theta_dot_high: 1.0,
            torque_sign: 1.0,
        }
    }
}

/// Every field of [`PendulumParams`], in its declaration order.
pub const PARAMS: [Param<PendulumParams>; 12] = [
    Param {
        name: "g",
        unit: "m/s²",
        about: "gravitational acceleration",
        kind: ParamKind::Real,
        get: |p| p.g,
        set: |p, v| p.g = v,
        check: finite,
    },
    Param {
        name: "m",
        unit: "kg",
        about: "mass of the rod",
        kind: ParamKind::Real,
        get: |p| p.m,
        set: |p, v| p.m = v,
        check: positive,
    },
    Param {
        name: "l",
        unit: "m",
        about: "length of the rod",
        kind: ParamKind::Real,
        get: |p| p.l,
        set: |p, v| p.l = v,
        check: positive,
    },
    Param {
        name: "dt",
        unit: "s",
        about: "seconds per step",
        kind: ParamKind::Real,
        get: |p| p.dt,
        set: |p, v| p.dt = v,
        check: positive,
    },
    Param {
        name: "max_speed",
        unit: "rad/s",
        about: "angular speed limit (the velocity is clipped to it)",
        kind: ParamKind::Real,
        get: |p| p.max_speed,
        set: |p, v| p.max_speed = v,
        check: positive,
    },
    Param {
        name: "max_torque",
        unit: "N·m",
        about: "torque limit (the action is clipped to it)",
        kind: ParamKind::Real,
        get: |p| p.max_torque,
        set: |p, v| p.max_torque = v,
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
        name: "init_theta_low",
        unit: "rad",
        about: "lowest starting angle (0 is upright)",
        kind: ParamKind::Real,
        get: |p| p.init_theta_low,
        set: |p, v| p.init_theta_low = v,
        check: finite,
    },
    Param {
        name: "init_theta_high",
        unit: "rad",
        about: "highest starting angle",
        kind: ParamKind::Real,
        get: |p| p.init_theta_high,
        set: |p, v| p.init_theta_high = v,
        check: finite,
    },
    Param {
        name: "init_theta_dot_low",
        unit: "rad/s",
        about: "lowest starting angular velocity",
        kind: ParamKind::Real,
        get: |p| p.init_theta_dot_low,
        set: |p, v| p.init_theta_dot_low = v,
        check: finite,
    },
    Param {
        name: "init_theta_dot_high",
        unit: "rad/s",
        about: "highest starting angular velocity",
        kind: ParamKind::Real,
        get: |p| p.init_theta_dot_high,
        set: |p, v| p.init_theta_dot_high = v,
        check: finite,
    },
    Param {
        name: "torque_sign",
        unit: "",
        about: "the motor's polarity: 1 as in Gymnasium, −1 reverses the applied torque",
        kind: ParamKind::Real,
        get: |p| p.torque_sign,
        set: |p, v| p.torque_sign = v,
        check: sign,
    },
];

fn sign(v: f64) -> Result<(), &'static str> {
    if v == 1.0 || v == -1.0 {
        Ok(())
    } else {
        Err("must be 1 or -1")
    }
}

impl PendulumParams {
    /// Every field passes its check in [`PARAMS`] (mass, length, `dt` and both limits finite
    /// and positive, `g` and the starting intervals finite, `max_steps` at least 1,
    /// `torque_sign` 1 or −1), and each starting interval has `low <= high`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(&PARAMS, self)?;
        ordered(
            "init_theta_low",
            self.init_theta_low,
            self.init_theta_high,
            "must be at most init_theta_high",
        )?;
        ordered(
            "init_theta_dot_low",
            self.init_theta_dot_low,
            self.init_theta_dot_high,
            "must be at most init_theta_dot_high",
        )
    }
}

/// The angle wrapped into `[-π, π)`, as Gymnasium's `angle_normalize`.
fn angle_normalize(x: f64) -> f64 {
    use std::f64::consts::PI;
    remainder(x + PI, 2.0 * PI) - PI
}

/// One Pendulum instance: parameters, state `[θ, θ̇]`, step counter.
#[derive(Debug, Clone)]
pub struct Pendulum {
    params: PendulumParams,
    state: [f64; 2],
    steps: u32,
}

impl Pendulum {
    /// A Pendulum with validated parameters, upright and still until [`Pendulum::reset`].
    pub fn new(params: PendulumParams) -> Result<Pendulum, ParamError> {
        params.validate()?;
        Ok(Pendulum {
            params,
            state: [0.0; 2],
            steps: 0,
        })
    }

    pub fn params(&self) -> &PendulumParams {
        &self.params
    }

    /// A state from the starting intervals; returns the first observation.
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f64; 3] {
        let p = &self.params;
        let theta = rng.random_range(p.init_theta_low..=p.init_theta_high);
        let theta_dot = rng.random_range(p.init_theta_dot_low..=p.init_theta_dot_high);
        self.set_state([theta, theta_dot]);
        observe(self.state)
    }

    /// Put the pendulum in `[θ, θ̇]` (Gymnasium's `env.unwrapped.state`) and restart the step
    /// counter.
    pub fn set_state(&mut self, state: [f64; 2]) {
        self.state = state;
        self.steps = 0;
    }

    /// `[θ, θ̇]`: rad (not wrapped), rad/s.
    pub fn state(&self) -> [f64; 2] {
        self.state
    }

    /// Steps taken since the last reset.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Advance by `dt` seconds under `torque` N·m (rounded to float32, then clipped).
    #[inline]
    pub fn step(&mut self, torque: f64) -> Step {
        let p = &self.params;
        let [theta, theta_dot] = self.state;
        // Float32 from here, as Gymnasium's float32 action array; the bound too (NEP 50).
        let limit = p.max_torque as f32;
        let u = clip_f32(torque as f32, -limit, limit);
        // `0.001` is a float64 constant cast to float32, not the float32 nearest to 1e-3.
        let torque_cost = (0.001f64 as f32) * pow2_f32(u);
        let cost = pow2(angle_normalize(theta)) + 0.1 * pow2(theta_dot) + f64::from(torque_cost);

        let gravity = 3.0 * p.g / (2.0 * p.l) * theta.sin();
        // A float32 product, widened below; the sign (±1) changes no bit but the sign bit.
        let drive = (3.0 / (p.m * pow2(p.l))) as f32 * u * p.torque_sign as f32;
        let theta_dot = clip(
            theta_dot + (gravity + f64::from(drive)) * p.dt,
            -p.max_speed,
            p.max_speed,
        );
        let theta = theta + theta_dot * p.dt;
        self.state = [theta, theta_dot];
        self.steps += 1;
        Step {
            obs: observe(self.state),
            reward: -cost,
            terminated: false,
            truncated: self.steps >= p.max_steps,
        }
    }
}

/// `[cos θ, sin θ, θ̇]` rounded to float32, Gymnasium's observation.
fn observe([theta, theta_dot]: [f64; 2]) -> [f64; 3] {
    [
        f64::from(theta.cos() as f32),
        f64::from(theta.sin() as f32),
        f64::from(theta_dot as f32),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    #[test]
    fn the_table_reads_and_writes_every_field() {
        let mut p = PendulumParams::default();
        for (i, spec) in PARAMS.iter().enumerate() {
            let v = 20.0 + i as f64;
            (spec.set)(&mut p, v);
            assert_eq!((spec.get)(&p), v, "{}", spec.name);
        }
        let d = PendulumParams::default();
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
            ("m", -1.0),
            ("m", 0.0),
            ("l", 0.0),
            ("dt", 0.0),
            ("dt", -0.05),
            ("max_torque", 0.0),
            ("max_speed", -8.0),
            ("g", f64::NAN),
            ("max_steps", 0.0),
            ("init_theta_high", f64::INFINITY),
            ("torque_sign", 0.0),
            ("torque_sign", 0.5),
        ] {
            let mut p = PendulumParams::default();
            (super::super::table::find(&PARAMS, field).unwrap().set)(&mut p, value);
            let err = Pendulum::new(p).unwrap_err();
            assert_eq!(err.field, field, "{err}");
        }
        let p = PendulumParams {
            init_theta_low: 1.0,
            init_theta_high: 0.5,
            ..Default::default()
        };
        let err = Pendulum::new(p).unwrap_err();
        assert_eq!(err.field, "init_theta_low");
        assert!(err.to_string().contains("init_theta_high"), "{err}");
    }

    /// A reversed motor under `u` is Gymnasium's pendulum under `−u`, bit for bit (the clip
    /// and the cost are symmetric): the sign reaches the dynamics and nothing else.
    #[test]
    fn a_reversed_motor_is_the_opposite_torque() {
        let reversed = PendulumParams {
            torque_sign: -1.0,
            m: 0.7,
            l: 1.3,
            ..Default::default()
        };
        let forward = PendulumParams {
            torque_sign: 1.0,
            ..reversed
        };
        let (mut a, mut b) = (
            Pendulum::new(reversed).unwrap(),
            Pendulum::new(forward).unwrap(),
        );
        a.set_state([2.9, 0.4]);
        b.set_state([2.9, 0.4]);
        for u in [1.7, -0.3, 2.5, -4.0, 0.123456789] {
            let (sa, sb) = (a.step(u), b.step(-u));
            assert_eq!(a.state().map(f64::to_bits), b.state().map(f64::to_bits));
            assert_eq!(sa.reward.to_bits(), sb.reward.to_bits());
        }
        let mut c = Pendulum::new(forward).unwrap();
        c.set_state([2.9, 0.4]);
        c.step(1.7);
        assert_ne!(
            c.state(),
            Pendulum::new(reversed)
                .map(|mut r| {
                    r.set_state([2.9, 0.4]);
                    r.step(1.7);
                    r.state()
                })
                .unwrap(),
            "the sign changes the step"
        );
    }

    /// One step of the equations written out (in float64: a torque exact in float32 and a
    /// factor 3/(m l²) = 3 exact too, so the float32 casts change nothing here).
    #[test]
    fn one_step_from_the_equations() {
        let mut env = Pendulum::new(PendulumParams::default()).unwrap();
        let (th, thd, u) = (0.3, -0.5, 1.5);
        env.set_state([th, thd]);
        let s = env.step(u);
        let new_thd = thd + (3.0 * 10.0 / 2.0 * f64::sin(th) + 3.0 * u) * 0.05;
        let new_th = th + new_thd * 0.05;
        assert!((env.state()[0] - new_th).abs() < 1e-15);
        assert!((env.state()[1] - new_thd).abs() < 1e-15);
        let cost = th * th + 0.1 * thd * thd + 0.001 * u * u;
        assert!((s.reward + cost).abs() < 1e-9, "{} vs {}", s.reward, -cost);
        assert_eq!(s.obs[2], f64::from(new_thd as f32));
        assert!(!s.terminated && !s.truncated);
    }

    #[test]
    fn torque_and_speed_are_clipped() {
        let mut a = Pendulum::new(PendulumParams::default()).unwrap();
        let mut b = a.clone();
        a.set_state([0.1, 0.0]);
        b.set_state([0.1, 0.0]);
        assert_eq!(
            a.step(50.0),
            b.step(2.0),
            "torque beyond the limit acts as the limit"
        );
        a.set_state([0.0, 7.99]);
        a.step(2.0);
        assert_eq!(a.state()[1], 8.0, "velocity clipped to max_speed");
        a.set_state([0.0, -7.99]);
        a.step(-2.0);
        assert_eq!(a.state()[1], -8.0);
    }

    /// The cost wraps the angle: a full turn more or less costs the same.
    #[test]
    fn the_cost_normalises_the_angle() {
        let mut a = Pendulum::new(PendulumParams::default()).unwrap();
        a.set_state([PI - 0.25, 0.0]);
        let near = a.step(0.0).reward;
        a.set_state([PI - 0.25 + 4.0 * PI, 0.0]);
        let far = a.step(0.0).reward;
        assert!((near - far).abs() < 1e-12, "{near} vs {far}");
        assert!((near + (PI - 0.25) * (PI - 0.25)).abs() < 1e-12);
    }

    #[test]
    fn truncates_at_max_steps() {
        for max_steps in [1u32, 7, 200] {
            let p = PendulumParams {
                max_steps,
                ..Default::default()
            };
            let mut env = Pendulum::new(p).unwrap();
            env.reset(&mut ChaCha8Rng::seed_from_u64(1));
            for t in 1..=max_steps {
                let s = env.step(0.3);
                assert_eq!(s.truncated, t == max_steps, "step {t} of {max_steps}");
                assert!(!s.terminated);
            }
        }
    }

    #[test]
    fn reset_draws_from_the_starting_intervals() {
        let hanging = PendulumParams {
            init_theta_low: 7.0 * PI / 8.0,
            init_theta_high: 9.0 * PI / 8.0,
            init_theta_dot_low: -0.2,
            init_theta_dot_high: 0.2,
            ..Default::default()
        };
        let mut env = Pendulum::new(hanging).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..1000 {
            let obs = env.reset(&mut rng);
            let [th, thd] = env.state();
            assert!((7.0 * PI / 8.0..=9.0 * PI / 8.0).contains(&th));
            assert!((-0.2..=0.2).contains(&thd));
            assert_eq!(obs[0], f64::from(th.cos() as f32));
            assert!(obs[0] < -0.92, "hanging down");
        }
        let a = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
        let b = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(a, b);
        assert_eq!(env.steps(), 0);
    }
}
