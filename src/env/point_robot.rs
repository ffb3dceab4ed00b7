//! PEARL's sparse point robot (Rakelly et al. 2019, katerakelly/oyster
//! `rlkit/envs/point_robot.py`, `configs/sparse-point-robot.json`): a task that differs in
//! **reward**, with two-dimensional continuous actions.
//!
//! ## Description
//! A point moves on the plane from the origin towards a goal it cannot see, on the unit half
//! circle at angle `goal_angle`; the goal is the task's hidden parameter, found only through the
//! reward.
//!
//! ## Action space
//! Two numbers, the displacement `(dx, dy)`, each clipped to `[−max_action, max_action]`
//! (oyster's `Box(−0.1, 0.1, (2,))`). rlkit's `NormalizedBoxEnv` also rescales its tanh
//! policy's `[−1, 1]` to the box; here the action is in the box's own units, clipped only.
//!
//! ## Observation space
//! `[x, y]`, the position.
//!
//! ## Rewards
//! After the move, with `d` the distance to the goal (`(Δx ** 2 + Δy ** 2) ** 0.5`, NumPy's
//! arithmetic): **sparse** (PEARL's, what it conditions on) `1 − d` within `goal_radius`
//! (inclusive) and 0 outside; **dense** `−d`.
//!
//! ## Starting state
//! Always `(0, 0)`.
//!
//! ## Episode end
//! Never *terminated*. *Truncated* when the step count reaches `max_steps` (PEARL's 20).
//!
//! ## Arguments
//! See [`PointRobotParams`] and the parameter table [`PARAMS`].

use std::f64::consts::PI;
use std::hint::black_box;

use serde::{Deserialize, Serialize};

use super::numpy::{clip, pow2};
use super::params::{ParamError, ParamKind};
use super::table::{check_fields, positive, step_count, Param};
use super::Outcome;

/// What one step returns: `[x, y]` after it.
pub type Step = Outcome<2>;

/// Which reward the robot pays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Reward {
    /// `1 − d` within `goal_radius`, else 0 (PEARL's sparse point robot).
    #[default]
    Sparse,
    /// `−d` (oyster's `PointEnv`).
    Dense,
}

/// The reward choice's names, in the table's order.
const REWARDS: &[&str] = &["sparse", "dense"];

/// The goal's angle, the reward, the goal radius, the action limit and the horizon; `Default`
/// is PEARL's sparse point robot with its goal at angle 0, `(1, 0)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointRobotParams {
    /// The goal `(cos a, sin a)` on the unit half circle, `a` in `[0, π]`.
    pub goal_angle: f64,
    pub reward: Reward,
    /// Distance within which the sparse reward pays.
    pub goal_radius: f64,
    /// Largest displacement per step and axis.
    pub max_action: f64,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
}

impl Default for PointRobotParams {
    fn default() -> Self {
        PointRobotParams {
            goal_angle: 0.0,
            reward: Reward::Sparse,
            goal_radius: 0.2,
            max_action: 0.1,
            max_steps: 20,
        }
    }
}

/// PEARL's goals lie on the upper unit half circle: an angle in `[0, π]`.
fn half_circle(v: f64) -> Result<(), &'static str> {
    if (0.0..=PI).contains(&v) {
        Ok(())
    } else {
        Err(
            "must be an angle in [0, π] (the goals of PEARL's point robot lie on the upper \
             unit half circle)",
        )
    }
}

/// Every field of [`PointRobotParams`], in its declaration order.
pub const PARAMS: [Param<PointRobotParams>; 5] = [
    Param {
        name: "goal_angle",
        unit: "rad",
        about: "the goal's angle on the unit half circle: the goal is (cos, sin) of it",
        kind: ParamKind::Real,
        get: |p| p.goal_angle,
        set: |p, v| p.goal_angle = v,
        check: half_circle,
    },
    Param {
        name: "reward",
        unit: "",
        about: "sparse (1 − distance within goal_radius, else 0; PEARL's) or dense (−distance)",
        kind: ParamKind::Choice(REWARDS),
        get: |p| match p.reward {
            Reward::Sparse => 0.0,
            Reward::Dense => 1.0,
        },
        set: |p, v| {
            p.reward = if v == 0.0 {
                Reward::Sparse
            } else {
                Reward::Dense
            }
        },
        check: |_| Ok(()),
    },
    Param {
        name: "goal_radius",
        unit: "",
        about: "distance to the goal within which the sparse reward pays",
        kind: ParamKind::Real,
        get: |p| p.goal_radius,
        set: |p, v| p.goal_radius = v,
        check: positive,
    },
    Param {
        name: "max_action",
        unit: "",
        about: "largest displacement per step along each axis (actions are clipped to it)",
        kind: ParamKind::Real,
        get: |p| p.max_action,
        set: |p, v| p.max_action = v,
        check: positive,
    },
    Param {
        name: "max_steps",
        unit: "steps",
        about: "truncation",
        kind: ParamKind::Whole,
        get: |p| f64::from(p.max_steps),
        set: |p, v| p.max_steps = v as u32,
        check: step_count,
    },
];

impl PointRobotParams {
    /// Every field passes its check in [`PARAMS`].
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(&PARAMS, self)
    }

    /// The goal's position, `(cos a, sin a)` (NumPy's `radius * np.cos(angles)` with radius 1).
    pub fn goal(&self) -> [f64; 2] {
        [self.goal_angle.cos(), self.goal_angle.sin()]
    }
}

/// One point robot: parameters, position, step counter.
#[derive(Debug, Clone)]
pub struct PointRobot {
    params: PointRobotParams,
    goal: [f64; 2],
    state: [f64; 2],
    steps: u32,
}

impl PointRobot {
    /// A robot with validated parameters, at the origin.
    pub fn new(params: PointRobotParams) -> Result<PointRobot, ParamError> {
        params.validate()?;
        Ok(PointRobot {
            params,
            goal: params.goal(),
            state: [0.0, 0.0],
            steps: 0,
        })
    }

    pub fn params(&self) -> &PointRobotParams {
        &self.params
    }

    /// Back to the origin (the start is not random); the first observation.
    pub fn reset(&mut self) -> [f64; 2] {
        self.set_state([0.0, 0.0]);
        self.state
    }

    /// Put the robot at `[x, y]` and restart the step counter.
    pub fn set_state(&mut self, state: [f64; 2]) {
        self.state = state;
        self.steps = 0;
    }

    pub fn state(&self) -> [f64; 2] {
        self.state
    }

    /// Move by the clipped action and pay by the distance to the goal after the move.
    #[inline]
    pub fn step(&mut self, action: [f64; 2]) -> Step {
        let m = self.params.max_action;
        for (s, a) in self.state.iter_mut().zip(action) {
            *s += clip(a, -m, m);
        }
        self.steps += 1;
        let (dx, dy) = (self.state[0] - self.goal[0], self.state[1] - self.goal[1]);
        // oyster's `-(x ** 2 + y ** 2) ** 0.5`: libm's pow, not sqrt (black_box keeps LLVM
        // from rewriting pow(v, 0.5) as a square root).
        let dense = -(pow2(dx) + pow2(dy)).powf(black_box(0.5));
        let reward = match self.params.reward {
            Reward::Dense => dense,
            Reward::Sparse if dense >= -self.params.goal_radius => dense + 1.0,
            Reward::Sparse => 0.0,
        };
        Step {
            obs: self.state,
            reward,
            terminated: false,
            truncated: self.steps >= self.params.max_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Moves, clipping and both rewards by hand: towards the goal at angle 0, `(1, 0)`.
    #[test]
    fn moves_clips_and_pays_as_pearls() {
        let mut r = PointRobot::new(PointRobotParams {
            max_steps: 12,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(r.reset(), [0.0, 0.0]);
        // A too-large action is clipped to 0.1 per axis: nine steps of (0.5, 0) reach x = 0.9.
        let mut last = Step {
            obs: [0.0; 2],
            reward: 0.0,
            terminated: false,
            truncated: false,
        };
        for k in 0..9 {
            last = r.step([0.5, 0.0]);
            assert!(!last.truncated, "step {k}");
            if k < 7 {
                assert_eq!(last.reward, 0.0, "step {k}: outside the radius");
            }
        }
        assert!((last.obs[0] - 0.9).abs() < 1e-12 && last.obs[1] == 0.0);
        assert!((last.reward - 0.9).abs() < 1e-12, "{}", last.reward);
        // Sideways by 0.1: distance √0.02 ≈ 0.141 < 0.2 pays 1 − 0.141.
        let s = r.step([0.0, -0.1]);
        assert!((s.reward - (1.0 - 0.02f64.sqrt())).abs() < 1e-12);
        // Two more steps away: distance √(0.01 + 0.09) > 0.2 pays nothing; the last truncates.
        r.step([0.0, -0.1]);
        let s = r.step([0.0, -0.1]);
        assert_eq!(s.reward, 0.0);
        assert!(s.truncated);
        // Dense: minus the distance, to the goal at (0, 1) after a step of (0, 0.1).
        let mut d = PointRobot::new(PointRobotParams {
            reward: Reward::Dense,
            goal_angle: PI / 2.0,
            ..Default::default()
        })
        .unwrap();
        d.reset();
        let s = d.step([0.0, 0.1]);
        assert!((s.reward + 0.9).abs() < 1e-12, "{}", s.reward);
        assert!((d.params().goal()[0]).abs() < 1e-15 && d.params().goal()[1] == 1.0);
    }

    /// The sparse reward pays on the radius itself (oyster's `r >= -goal_radius`).
    #[test]
    fn sparse_reward_includes_the_radius() {
        let mut r = PointRobot::new(PointRobotParams {
            goal_radius: 0.5,
            ..Default::default()
        })
        .unwrap();
        r.set_state([0.4, 0.0]);
        let s = r.step([0.1, 0.0]);
        assert_eq!(s.reward, 0.5);
    }

    /// A goal off the half circle, a zero radius or action limit, a zero horizon: refused
    /// with the field named.
    #[test]
    fn bad_params_name_their_field() {
        let d = PointRobotParams::default();
        for (p, field) in [
            (
                PointRobotParams {
                    goal_angle: -0.1,
                    ..d
                },
                "goal_angle",
            ),
            (
                PointRobotParams {
                    goal_angle: 3.2,
                    ..d
                },
                "goal_angle",
            ),
            (
                PointRobotParams {
                    goal_angle: f64::NAN,
                    ..d
                },
                "goal_angle",
            ),
            (
                PointRobotParams {
                    goal_radius: 0.0,
                    ..d
                },
                "goal_radius",
            ),
            (
                PointRobotParams {
                    max_action: -1.0,
                    ..d
                },
                "max_action",
            ),
            (PointRobotParams { max_steps: 0, ..d }, "max_steps"),
        ] {
            assert_eq!(PointRobot::new(p).unwrap_err().field, field);
        }
        assert!(PointRobot::new(PointRobotParams {
            goal_angle: PI,
            ..d
        })
        .is_ok());
    }
}
