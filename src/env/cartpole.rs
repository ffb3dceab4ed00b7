//! CartPole with hidden parameters: Gymnasium's `CartPole` physics, exactly.
//!
//! ## Description
//! A pole is attached by an un-actuated joint to a cart that moves along a frictionless track.
//! The pole starts upright; the goal is to keep it balanced by pushing the cart left or right.
//! The equations, constants, thresholds and integrators are those of Gymnasium's
//! `gymnasium/envs/classic_control/cartpole.py` (Florian's corrected Barto–Sutton–Anderson
//! dynamics), in `f64`. The physical parameters are *hidden*: an agent only sees observations.
//!
//! ## Action space
//! [`Action::Left`] (Gymnasium's `0`) pushes the cart with `-force_mag`,
//! [`Action::Right`] (`1`) with `+force_mag`. A negative `force_mag` is a motor wired
//! backwards: Right then pushes left.
//!
//! ## Observation space
//! | index | observation           | min                  | max                 |
//! |-------|-----------------------|----------------------|---------------------|
//! | 0     | cart position `x`     | -4.8                 | 4.8                 |
//! | 1     | cart velocity         | -inf                 | inf                 |
//! | 2     | pole angle `theta`    | ~ -0.418 rad (-24°)  | ~ 0.418 rad (24°)   |
//! | 3     | pole angular velocity | -inf                 | inf                 |
//!
//! ## Rewards
//! `1.0` for every step, including the one that terminates; `0.0` for steps taken after
//! termination (Gymnasium calls that undefined behaviour and warns).
//!
//! ## Starting state
//! Every component uniform in `[-0.05, 0.05]`, drawn from the caller's RNG.
//!
//! ## Episode end
//! *Terminated* when `|x| > x_threshold` (2.4) or `|theta| > theta_threshold` (12°, in radians).
//! *Truncated* when the step count reaches `max_steps` (default 200, CartPole-v0; 500 is v1).
//! Both can be true on the same step.
//!
//! ## Arguments
//! See [`CartPoleParams`] and the parameter table [`super::params::PARAMS`]. Derived quantities (total mass, pole mass × length) are recomputed from
//! the parameters on every step, so they can never be stale.

use rand::Rng;

pub use super::params::{CartPoleParams, Integrator, ParamError};

/// Push direction. `Left` is Gymnasium's action 0, `Right` is 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Left,
    Right,
}

impl Action {
    /// `0 → Left`, anything else `→ Right` (callers pass the index of a 2-way softmax).
    pub fn from_index(index: usize) -> Action {
        if index == 0 {
            Action::Left
        } else {
            Action::Right
        }
    }

    /// Gymnasium's action number.
    pub fn index(self) -> usize {
        match self {
            Action::Left => 0,
            Action::Right => 1,
        }
    }

    /// `-1.0` for left, `+1.0` for right (the sign of the applied force).
    pub fn sign(self) -> f64 {
        match self {
            Action::Left => -1.0,
            Action::Right => 1.0,
        }
    }
}

/// What one step returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// `[x, x_dot, theta, theta_dot]` after the step.
    pub obs: [f64; 4],
    pub reward: f64,
    /// The pole fell or the cart left the track.
    pub terminated: bool,
    /// The time limit `max_steps` was reached.
    pub truncated: bool,
}

/// One CartPole instance: parameters, state, step counter.
#[derive(Debug, Clone)]
pub struct CartPole {
    params: CartPoleParams,
    state: [f64; 4],
    steps: u32,
    terminated: bool,
}

impl CartPole {
    /// A CartPole with validated parameters, in the all-zero state until [`CartPole::reset`].
    pub fn new(params: CartPoleParams) -> Result<CartPole, ParamError> {
        params.validate()?;
        Ok(CartPole {
            params,
            state: [0.0; 4],
            steps: 0,
            terminated: false,
        })
    }

    pub fn params(&self) -> &CartPoleParams {
        &self.params
    }

    /// Each state component uniform in `[-0.05, 0.05]`; returns the first observation.
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> [f64; 4] {
        for s in &mut self.state {
            *s = rng.random_range(-0.05..=0.05);
        }
        self.steps = 0;
        self.terminated = false;
        self.state
    }

    /// Put the system in a given state and restart the step counter.
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.steps = 0;
        self.terminated = false;
    }

    /// `[x, x_dot, theta, theta_dot]`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Steps taken since the last reset.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Advance by `tau` seconds under the given push.
    #[inline]
    pub fn step(&mut self, action: Action) -> Step {
        let p = &self.params;
        let [mut x, mut x_dot, mut theta, mut theta_dot] = self.state;
        let force = p.force_mag * action.sign();
        let (sintheta, costheta) = theta.sin_cos();
        let total_mass = p.total_mass();
        let polemass_length = p.polemass_length();

        let temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass;
        let thetaacc = (p.gravity * sintheta - costheta * temp)
            / (p.length * (4.0 / 3.0 - p.masspole * (costheta * costheta) / total_mass));
        let xacc = temp - polemass_length * thetaacc * costheta / total_mass;

        match p.integrator {
            Integrator::Euler => {
                x += p.tau * x_dot;
                x_dot += p.tau * xacc;
                theta += p.tau * theta_dot;
                theta_dot += p.tau * thetaacc;
            }
            Integrator::SemiImplicitEuler => {
                x_dot += p.tau * xacc;
                x += p.tau * x_dot;
                theta_dot += p.tau * thetaacc;
                theta += p.tau * theta_dot;
            }
        }
        self.state = [x, x_dot, theta, theta_dot];
        self.steps += 1;

        let was_terminated = self.terminated;
        let terminated = x < -p.x_threshold
            || x > p.x_threshold
            || theta < -p.theta_threshold
            || theta > p.theta_threshold;
        // Sticky, like Gymnasium's `steps_beyond_terminated`: once fallen, rewards stay 0.
        self.terminated = was_terminated || terminated;
        Step {
            obs: self.state,
            reward: if was_terminated { 0.0 } else { 1.0 },
            terminated,
            truncated: self.steps >= p.max_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::THETA_THRESHOLD_RADIANS;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Vectors {
        cases: Vec<Case>,
    }

    #[derive(Deserialize)]
    struct Case {
        integrator: String,
        params: CaseParams,
        start: [f64; 4],
        actions: Vec<usize>,
        steps: Vec<CaseStep>,
    }

    #[derive(Deserialize)]
    struct CaseParams {
        gravity: f64,
        masscart: f64,
        masspole: f64,
        length: f64,
        force_mag: f64,
        tau: f64,
    }

    #[derive(Deserialize)]
    struct CaseStep {
        state: [f64; 4],
        reward: f64,
        terminated: bool,
    }

    /// Trajectories recorded from Gymnasium 1.4.0 itself by `tests/data/gen_gymnasium_cartpole.py`.
    #[test]
    fn matches_gymnasium_trajectories() {
        let raw = include_str!("../../tests/data/gymnasium_cartpole.json");
        let vectors: Vectors = serde_json::from_str(raw).unwrap();
        assert_eq!(vectors.cases.len(), 64);
        let mut worst: f64 = 0.0;
        for (i, case) in vectors.cases.iter().enumerate() {
            let params = CartPoleParams {
                gravity: case.params.gravity,
                masscart: case.params.masscart,
                masspole: case.params.masspole,
                length: case.params.length,
                force_mag: case.params.force_mag,
                tau: case.params.tau,
                integrator: match case.integrator.as_str() {
                    "euler" => Integrator::Euler,
                    _ => Integrator::SemiImplicitEuler,
                },
                max_steps: 1000,
                ..CartPoleParams::default()
            };
            let mut env = CartPole::new(params).unwrap();
            env.set_state(case.start);
            for (t, (&a, expect)) in case.actions.iter().zip(&case.steps).enumerate() {
                let step = env.step(Action::from_index(a));
                for k in 0..4 {
                    let scale = expect.state[k].abs().max(1.0);
                    let err = (step.obs[k] - expect.state[k]).abs() / scale;
                    worst = worst.max(err);
                    assert!(err < 1e-12, "case {i} step {t} component {k}: {err:e}");
                }
                assert_eq!(step.terminated, expect.terminated, "case {i} step {t}");
                assert_eq!(step.reward, expect.reward, "case {i} step {t}");
            }
        }
        eprintln!("worst relative difference from Gymnasium: {worst:e}");
        assert!(worst < 1e-12);
    }

    /// One Euler step of the equations written out by hand, for a non-default variant.
    #[test]
    fn one_step_from_the_equations() {
        let p = CartPoleParams {
            masspole: 0.3,
            length: 0.7,
            masscart: 1.5,
            ..CartPoleParams::default()
        };
        let mut env = CartPole::new(p).unwrap();
        let s = [0.1, -0.2, 0.05, 0.3];
        env.set_state(s);
        let step = env.step(Action::Left);
        let (m, l, mc, g, f, tau) = (0.3, 0.7, 1.5, 9.8, -10.0, 0.02);
        let total = m + mc;
        let ml = m * l; // pole mass × half-length, not a sum
        let temp = (f + ml * s[3] * s[3] * s[2].sin()) / total;
        let thacc = (g * s[2].sin() - s[2].cos() * temp)
            / (l * (4.0 / 3.0 - m * s[2].cos() * s[2].cos() / total));
        let xacc = temp - ml * thacc * s[2].cos() / total;
        let expect = [
            s[0] + tau * s[1],
            s[1] + tau * xacc,
            s[2] + tau * s[3],
            s[3] + tau * thacc,
        ];
        for (got, want) in step.obs.iter().zip(expect) {
            assert!((got - want).abs() < 1e-15);
        }
    }

    /// A reversed motor mirrors the actions: Right with −10 N is Left with +10 N, bit for bit.
    #[test]
    fn a_reversed_motor_mirrors_the_actions() {
        let reversed = CartPoleParams {
            force_mag: -10.0,
            ..CartPoleParams::default()
        };
        let mut a = CartPole::new(reversed).unwrap();
        let mut b = CartPole::new(CartPoleParams::default()).unwrap();
        a.set_state([0.01, -0.02, 0.03, 0.04]);
        b.set_state([0.01, -0.02, 0.03, 0.04]);
        for i in 0..30 {
            let act = if i % 3 == 0 {
                Action::Left
            } else {
                Action::Right
            };
            let mirror = if act == Action::Left {
                Action::Right
            } else {
                Action::Left
            };
            assert_eq!(a.step(act), b.step(mirror), "step {i}");
        }
        let zero = CartPoleParams {
            force_mag: 0.0,
            ..CartPoleParams::default()
        };
        assert_eq!(CartPole::new(zero).unwrap_err().field, "force_mag");
    }

    #[test]
    fn semi_implicit_uses_new_velocities() {
        let p = CartPoleParams {
            integrator: Integrator::SemiImplicitEuler,
            ..CartPoleParams::default()
        };
        let mut env = CartPole::new(p).unwrap();
        env.set_state([0.0, 0.0, 0.0, 0.0]);
        let step = env.step(Action::Right);
        // Euler would leave x and theta at exactly 0 after one step from rest.
        assert!((step.obs[0] - 0.02 * step.obs[1]).abs() < 1e-15);
        assert!((step.obs[2] - 0.02 * step.obs[3]).abs() < 1e-15);
        assert!(step.obs[0] > 0.0 && step.obs[2] < 0.0);
    }

    #[test]
    fn derived_quantities_follow_parameters() {
        let mut p = CartPoleParams::default();
        assert!((p.total_mass() - 1.1).abs() < 1e-15);
        assert!((p.polemass_length() - 0.05).abs() < 1e-15);
        p.masspole = 0.2;
        p.length = 0.6;
        assert!((p.total_mass() - 1.2).abs() < 1e-15);
        assert!((p.polemass_length() - 0.12).abs() < 1e-15);
        assert!((THETA_THRESHOLD_RADIANS - 0.20943951023931953).abs() < 1e-16);
    }

    /// Place the system just inside a threshold with a velocity that carries it across.
    fn crosses(state: [f64; 4]) -> (Step, Step) {
        let mut env = CartPole::new(CartPoleParams::default()).unwrap();
        env.set_state(state);
        let first = env.step(Action::Right);
        let second = env.step(Action::Right);
        (first, second)
    }

    #[test]
    fn terminates_at_each_threshold() {
        // x_dot = 1 moves x by 0.02 per step.
        for (state, name) in [
            ([2.39, 1.0, 0.0, 0.0], "x > 2.4"),
            ([-2.39, -1.0, 0.0, 0.0], "x < -2.4"),
            ([0.0, 0.0, 0.205, 0.5], "theta > 12°"),
            ([0.0, 0.0, -0.205, -0.5], "theta < -12°"),
        ] {
            let (first, second) = crosses(state);
            assert!(!first.terminated || first.obs[0].abs() > 2.4 || first.obs[2].abs() > 0.2094);
            let t = if first.terminated { first } else { second };
            assert!(t.terminated, "{name} did not terminate");
            assert_eq!(t.reward, 1.0, "the terminating step is rewarded ({name})");
        }
        // Exactly at the threshold is still inside (strict inequality, as Gymnasium).
        let mut env = CartPole::new(CartPoleParams::default()).unwrap();
        env.set_state([2.4 - 0.02, 1.0, 0.0, 0.0]);
        let s = env.step(Action::Right);
        assert!(s.obs[0] <= 2.4 && !s.terminated);
        let s = env.step(Action::Right);
        assert!(s.obs[0] > 2.4 && s.terminated);
        // After termination rewards are 0 (sticky, like Gymnasium).
        assert_eq!(env.step(Action::Left).reward, 0.0);
    }

    #[test]
    fn truncates_at_max_steps() {
        for max_steps in [1u32, 200, 500] {
            let p = CartPoleParams {
                max_steps,
                // Thresholds out of reach: only the time limit can end the episode.
                x_threshold: 1e9,
                theta_threshold: 1e9,
                ..CartPoleParams::default()
            };
            let mut env = CartPole::new(p).unwrap();
            env.set_state([0.0; 4]);
            let mut n = 0;
            loop {
                let s = env.step(Action::Right);
                n += 1;
                assert!(!s.terminated);
                if s.truncated {
                    break;
                }
                assert!(n < max_steps);
            }
            assert_eq!(n, max_steps);
        }
    }

    #[test]
    fn reset_is_uniform_in_small_box_and_seeded() {
        let mut env = CartPole::new(CartPoleParams::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut max: f64 = 0.0;
        for _ in 0..2000 {
            let s = env.reset(&mut rng);
            max = s.iter().fold(max, |m, v| m.max(v.abs()));
        }
        assert!(max <= 0.05 && max > 0.049, "max |component| {max}");
        let a = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
        let b = env.reset(&mut ChaCha8Rng::seed_from_u64(9));
        assert_eq!(a, b);
        assert_eq!(env.steps(), 0);
    }

    #[test]
    fn invalid_parameters_are_errors() {
        let bad = [
            CartPoleParams {
                masspole: 0.0,
                ..Default::default()
            },
            CartPoleParams {
                masscart: -1.0,
                ..Default::default()
            },
            CartPoleParams {
                length: f64::NAN,
                ..Default::default()
            },
            CartPoleParams {
                tau: f64::INFINITY,
                ..Default::default()
            },
            CartPoleParams {
                gravity: -9.8,
                ..Default::default()
            },
            CartPoleParams {
                max_steps: 0,
                ..Default::default()
            },
        ];
        for p in bad {
            let err = CartPole::new(p).unwrap_err();
            assert!(!err.to_string().is_empty());
        }
        assert_eq!(
            CartPole::new(CartPoleParams {
                length: 0.0,
                ..Default::default()
            })
            .unwrap_err()
            .field,
            "length"
        );
    }
}
