//! Acrobot with hidden parameters: Gymnasium's `Acrobot-v1` ("book" dynamics), bit for bit.
//!
//! ## Description
//! Two links hang in a chain from a fixed pivot; only the joint between them is actuated. The
//! goal is to swing the free end above a line one link length over the pivot. The equations
//! are Sutton & Barto's ("book", Gymnasium's default `book_or_nips`), as in Gymnasium's
//! `gymnasium/envs/classic_control/acrobot.py`, in `f64`:
//! one classical Runge–Kutta (RK4) step over `[0, dt]` of the state with the torque appended as
//! a fifth, constant component; then both angles wrapped into `[-π, π]` (by repeated ±2π, as
//! Gymnasium's `wrap`), `θ̇1` clipped to `±max_vel_1`, `θ̇2` to `±max_vel_2`. Gravity is
//! Gymnasium's constant 9.8 m/s² (a local there, not an attribute) and both links have the
//! same moment of inertia `link_moi`.
//!
//! **`link_length_2` changes nothing but the picture**: the book's equations involve the
//! second link only through `link_com_pos_2`, and the terminal test assumes unit links. It is
//! a parameter because it is Gymnasium's attribute; hidden, it is unobservable by design.
//!
//! Squares are libm's `pow(x, 2)` as in NumPy and CPython (see [`super::numpy`]); sums and
//! products are in Gymnasium's order, so the recorded trajectories match to the bit.
//!
//! ## Action space
//! [`Action`]: Gymnasium's `0`, `1`, `2` apply a torque of −1, 0, +1 N·m at the joint.
//!
//! ## Observation space
//! | index | observation   | min                   | max                  |
//! |-------|---------------|-----------------------|----------------------|
//! | 0     | `cos θ1`      | -1                    | 1                    |
//! | 1     | `sin θ1`      | -1                    | 1                    |
//! | 2     | `cos θ2`      | -1                    | 1                    |
//! | 3     | `sin θ2`      | -1                    | 1                    |
//! | 4     | `θ̇1`          | -max_vel_1 (−4π)      | max_vel_1 (4π)       |
//! | 5     | `θ̇2`          | -max_vel_2 (−9π)      | max_vel_2 (9π)       |
//!
//! `θ1` is the first link's angle from straight down, `θ2` the second's relative to the first.
//! Float32 values (Gymnasium's observation dtype), widened exactly to `f64`.
//!
//! ## Rewards
//! −1 for every step that does not reach the goal, 0 for the one that does.
//!
//! ## Starting state
//! Both angles uniform in `[init_theta_low, init_theta_high]`, both velocities in
//! `[init_theta_dot_low, init_theta_dot_high]`, rounded to float32 as Gymnasium does; its
//! `[-0.1, 0.1]` for all four by default.
//!
//! ## Episode end
//! *Terminated* when `−cos θ1 − cos(θ1 + θ2) > 1` (the free end above the line). *Truncated*
//! when the step count reaches `max_steps` (500). Stepping on after termination goes on with
//! the same rules, as in Gymnasium.
//!
//! ## Arguments
//! See [`AcrobotParams`] and the parameter table [`PARAMS`]. Not supported: Gymnasium's
//! `torque_noise_max` (0 there by default; noise would need an RNG in `step`) and the `"nips"`
//! dynamics.

use std::f64::consts::PI;

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::numpy::pow2;
use super::params::{ParamError, ParamKind};
use super::table::{check_fields, finite, non_negative, ordered, positive, step_count, Param};
use super::Outcome;

/// What one step returns: `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` after it.
pub type Step = Outcome<6>;

/// Gymnasium's gravity in `_dsdt`, m/s².
const G: f64 = 9.8;

/// Torque at the joint. `Minus` is Gymnasium's action 0, `Zero` 1, `Plus` 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Minus,
    Zero,
    Plus,
}

impl Action {
    /// Gymnasium's action number, or `None` for anything but 0, 1, 2.
    pub fn from_index(index: usize) -> Option<Action> {
        match index {
            0 => Some(Action::Minus),
            1 => Some(Action::Zero),
            2 => Some(Action::Plus),
            _ => None,
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }

    /// The torque, N·m (Gymnasium's `AVAIL_TORQUE`).
    pub fn torque(self) -> f64 {
        match self {
            Action::Minus => -1.0,
            Action::Zero => 0.0,
            Action::Plus => 1.0,
        }
    }
}

/// Physical parameters and starting distribution of one Acrobot variant; fields are
/// Gymnasium's attribute names in lower case. `Default` is Gymnasium's `Acrobot-v1`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcrobotParams {
    /// Length of the first link, m.
    pub link_length_1: f64,
    /// Length of the second link, m: drawn only, it enters neither dynamics nor termination.
    pub link_length_2: f64,
    /// Mass of the first link, kg.
    pub link_mass_1: f64,
    /// Mass of the second link, kg.
    pub link_mass_2: f64,
    /// Distance from the pivot to the first link's centre of mass, m.
    pub link_com_pos_1: f64,
    /// Distance from the joint to the second link's centre of mass, m.
    pub link_com_pos_2: f64,
    /// Moment of inertia of each link, kg·m².
    pub link_moi: f64,
    /// Speed limit of the first joint, rad/s.
    pub max_vel_1: f64,
    /// Speed limit of the second joint, rad/s.
    pub max_vel_2: f64,
    /// Seconds per step (one RK4 step).
    pub dt: f64,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
    /// Starting interval of both angles, rad.
    pub init_theta_low: f64,
    pub init_theta_high: f64,
    /// Starting interval of both angular velocities, rad/s.
    pub init_theta_dot_low: f64,
    pub init_theta_dot_high: f64,
}

impl Default for AcrobotParams {
    fn default() -> Self {
        AcrobotParams {
            link_length_1: 1.0,
            link_length_2: 1.0,
            link_mass_1: 1.0,
            link_mass_2: 1.0,
            link_com_pos_1: 0.5,
            link_com_pos_2: 0.5,
            link_moi: 1.0,
            max_vel_1: 4.0 * PI,
            max_vel_2: 9.0 * PI,
            dt: 0.2,
            max_steps: 500,
            init_theta_low: -0.1,
            init_theta_high: 0.1,
            init_theta_dot_low: -0.1,
            init_theta_dot_high: 0.1,
        }
    }
}

/// Every field of [`AcrobotParams`], in its declaration order.
pub const PARAMS: [Param<AcrobotParams>; 15] = [
    Param {
        name: "link_length_1",
        unit: "m",
        about: "length of the first link",
        kind: ParamKind::Real,
        get: |p| p.link_length_1,
        set: |p, v| p.link_length_1 = v,
        check: positive,
    },
    Param {
        name: "link_length_2",
        unit: "m",
        about: "length of the second link (drawn only: no effect on dynamics or termination)",
        kind: ParamKind::Real,
        get: |p| p.link_length_2,
        set: |p, v| p.link_length_2 = v,
        check: positive,
    },
    Param {
        name: "link_mass_1",
        unit: "kg",
        about: "mass of the first link",
        kind: ParamKind::Real,
        get: |p| p.link_mass_1,
        set: |p, v| p.link_mass_1 = v,
        check: positive,
    },
    Param {
        name: "link_mass_2",
        unit: "kg",
        about: "mass of the second link",
        kind: ParamKind::Real,
        get: |p| p.link_mass_2,
        set: |p, v| p.link_mass_2 = v,
        check: positive,
    },
    Param {
        name: "link_com_pos_1",
        unit: "m",
        about: "pivot to the first link's centre of mass",
        kind: ParamKind::Real,
        get: |p| p.link_com_pos_1,
        set: |p, v| p.link_com_pos_1 = v,
        check: non_negative,
    },
    Param {
        name: "link_com_pos_2",
        unit: "m",
        about: "joint to the second link's centre of mass",
        kind: ParamKind::Real,
        get: |p| p.link_com_pos_2,
        set: |p, v| p.link_com_pos_2 = v,
        check: non_negative,
    },
    Param {
        name: "link_moi",
        unit: "kg·m²",
        about: "moment of inertia of each link",
        kind: ParamKind::Real,
        get: |p| p.link_moi,
        set: |p, v| p.link_moi = v,
        check: positive,
    },
    Param {
        name: "max_vel_1",
        unit: "rad/s",
        about: "speed limit of the first joint",
        kind: ParamKind::Real,
        get: |p| p.max_vel_1,
        set: |p, v| p.max_vel_1 = v,
        check: positive,
    },
    Param {
        name: "max_vel_2",
        unit: "rad/s",
        about: "speed limit of the second joint",
        kind: ParamKind::Real,
        get: |p| p.max_vel_2,
        set: |p, v| p.max_vel_2 = v,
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
        about: "lowest starting angle, both joints (0 hangs straight down)",
        kind: ParamKind::Real,
        get: |p| p.init_theta_low,
        set: |p, v| p.init_theta_low = v,
        check: finite,
    },
    Param {
        name: "init_theta_high",
        unit: "rad",
        about: "highest starting angle, both joints",
        kind: ParamKind::Real,
        get: |p| p.init_theta_high,
        set: |p, v| p.init_theta_high = v,
        check: finite,
    },
    Param {
        name: "init_theta_dot_low",
        unit: "rad/s",
        about: "lowest starting angular velocity, both joints",
        kind: ParamKind::Real,
        get: |p| p.init_theta_dot_low,
        set: |p, v| p.init_theta_dot_low = v,
        check: finite,
    },
    Param {
        name: "init_theta_dot_high",
        unit: "rad/s",
        about: "highest starting angular velocity, both joints",
        kind: ParamKind::Real,
        get: |p| p.init_theta_dot_high,
        set: |p, v| p.init_theta_dot_high = v,
        check: finite,
    },
];

impl AcrobotParams {
    /// Every field passes its check in [`PARAMS`] (lengths, masses, inertia, speed limits and
    /// `dt` finite and positive, centre-of-mass positions finite and ≥ 0, starting intervals
    /// finite, `max_steps` at least 1), and each starting interval has `low <= high`.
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

/// One Acrobot instance: parameters, state `[θ1, θ2, θ̇1, θ̇2]`, step counter.
#[derive(Debug, Clone)]
pub struct Acrobot {
    params: AcrobotParams,
    state: [f64; 4],
    steps: u32,
}

impl Acrobot {
    /// An Acrobot with validated parameters, hanging still until [`Acrobot::reset`].
    pub fn new(params: AcrobotParams) -> Result<Acrobot, ParamError> {
        params.validate()?;
        Ok(Acrobot {
            params,
            state: [0.0; 4],
            steps: 0,
        })
    }

    pub fn params(&self) -> &AcrobotParams {
        &self.params
    }

    /// A state from the starting intervals, rounded to float32; returns the first observation.
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f64; 6] {
        let p = self.params;
        let mut s = [0.0; 4];
        for (i, v) in s.iter_mut().enumerate() {
            let x = if i < 2 {
                rng.random_range(p.init_theta_low..=p.init_theta_high)
            } else {
                rng.random_range(p.init_theta_dot_low..=p.init_theta_dot_high)
            };
            *v = f64::from(x as f32);
        }
        self.set_state(s);
        observe(self.state)
    }

    /// Put the system in `[θ1, θ2, θ̇1, θ̇2]` (Gymnasium's `env.unwrapped.state`) and restart
    /// the step counter.
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.steps = 0;
    }

    /// `[θ1, θ2, θ̇1, θ̇2]`: rad, rad/s.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Steps taken since the last reset.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Advance by `dt` seconds (one RK4 step) under the action's torque.
    #[inline]
    pub fn step(&mut self, action: Action) -> Step {
        let p = &self.params;
        let torque = action.torque();
        let y0 = self.state;
        let squares = Squares::of(p);
        let dt = p.dt;
        let dt2 = dt / 2.0;
        let f = |y: [f64; 4]| dsdt(p, &squares, y, torque);
        let along =
            |k: &[f64; 4], h: f64| -> [f64; 4] { std::array::from_fn(|i| y0[i] + h * k[i]) };
        let k1 = f(y0);
        let k2 = f(along(&k1, dt2));
        let k3 = f(along(&k2, dt2));
        let k4 = f(along(&k3, dt));
        // NumPy's `y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)`, element by element.
        let mut ns: [f64; 4] =
            std::array::from_fn(|i| y0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        ns[0] = wrap(ns[0], -PI, PI);
        ns[1] = wrap(ns[1], -PI, PI);
        ns[2] = bound(ns[2], -p.max_vel_1, p.max_vel_1);
        ns[3] = bound(ns[3], -p.max_vel_2, p.max_vel_2);
        self.state = ns;
        self.steps += 1;
        let terminated = -ns[0].cos() - (ns[1] + ns[0]).cos() > 1.0;
        Step {
            obs: observe(ns),
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            truncated: self.steps >= p.max_steps,
        }
    }
}

/// The squared parameters of `_dsdt`, computed once per step (each is a libm `pow` call).
struct Squares {
    lc1: f64,
    l1: f64,
    lc2: f64,
}

impl Squares {
    fn of(p: &AcrobotParams) -> Squares {
        Squares {
            lc1: pow2(p.link_com_pos_1),
            l1: pow2(p.link_length_1),
            lc2: pow2(p.link_com_pos_2),
        }
    }
}

/// The time derivative of `[θ1, θ2, θ̇1, θ̇2]` under torque `a` (the book's equations), with
/// Gymnasium's grouping of every sum and product.
#[inline]
fn dsdt(p: &AcrobotParams, sq: &Squares, s: [f64; 4], a: f64) -> [f64; 4] {
    let (m1, m2) = (p.link_mass_1, p.link_mass_2);
    let (l1, lc1, lc2) = (p.link_length_1, p.link_com_pos_1, p.link_com_pos_2);
    let (i1, i2) = (p.link_moi, p.link_moi);
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let (sin2, cos2) = (theta2.sin(), theta2.cos());
    // Mass-matrix entries (d1: first row, d2: coupling).
    let d1 = m1 * sq.lc1 + m2 * (sq.l1 + sq.lc2 + 2.0 * l1 * lc2 * cos2) + i1 + i2;
    let d2 = m2 * (sq.lc2 + l1 * lc2 * cos2) + i2;
    // Gravity and Coriolis terms.
    let phi2 = m2 * lc2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * pow2(dtheta2) * sin2
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin2
        + (m1 * lc1 + m2 * l1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * pow2(dtheta1) * sin2 - phi2)
        / (m2 * sq.lc2 + i2 - pow2(d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

/// Gymnasium's `wrap`: add or subtract `hi − lo` until `x` is within `[lo, hi]`, one turn at a
/// time (not `rem_euclid`: the repeated subtraction rounds differently). A value more than a
/// million radians out, which Gymnasium would take that many turns (or forever) to bring
/// back, is wrapped in one `rem_euclid` instead; a NaN or infinity is returned as it is.
fn wrap(mut x: f64, lo: f64, hi: f64) -> f64 {
    let diff = hi - lo;
    if !x.is_finite() {
        return x;
    }
    if x.abs() > 1e6 {
        return lo + (x - lo).rem_euclid(diff);
    }
    while x > hi {
        x -= diff;
    }
    while x < lo {
        x += diff;
    }
    x
}

/// Gymnasium's `bound`: Python's `min(max(x, lo), hi)` (a NaN stays NaN).
fn bound(x: f64, lo: f64, hi: f64) -> f64 {
    let r = if lo > x { lo } else { x };
    if hi < r {
        hi
    } else {
        r
    }
}

/// `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]` rounded to float32, Gymnasium's observation.
fn observe(s: [f64; 4]) -> [f64; 6] {
    let f = |x: f64| f64::from(x as f32);
    [
        f(s[0].cos()),
        f(s[0].sin()),
        f(s[1].cos()),
        f(s[1].sin()),
        f(s[2]),
        f(s[3]),
    ]
}

#[cfg(test)]
mod tests;
