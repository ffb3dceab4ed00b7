//! VariBAD's grid navigation (Zintgraf et al. 2020, lmzintgraf/varibad
//! `environments/navigation/gridworld.py`): a task that differs in **reward**, not dynamics.
//!
//! ## Description
//! An agent walks a `num_cells × num_cells` grid from the corner `(0, 0)` towards a goal cell
//! it cannot see: the goal is the task's hidden parameter, found only through the reward. One
//! step moves one cell (or stays), clamped at the walls.
//!
//! ## Action space
//! Five, as VariBAD's: 0 stay, 1 up (`y + 1`), 2 right (`x + 1`), 3 down (`y − 1`), 4 left
//! (`x − 1`).
//!
//! ## Observation space
//! `[x, y]`, the cell (whole numbers as `f64`).
//!
//! ## Rewards
//! After the move: +1 on the goal cell, −0.1 anywhere else (staying on the goal keeps paying).
//!
//! ## Starting state
//! Always `(0, 0)`.
//!
//! ## Episode end
//! Never *terminated*. *Truncated* when the step count reaches `max_steps` (15).
//!
//! ## Arguments
//! See [`GridNaviParams`] and the parameter table [`PARAMS`].

use serde::{Deserialize, Serialize};

use super::params::{ParamError, ParamKind};
use super::table::{check_fields, step_count, Param};
use super::Outcome;

/// What one step returns: `[x, y]` after it.
pub type Step = Outcome<2>;

/// Reward on the goal cell, and anywhere else.
const ON_GOAL: f64 = 1.0;
const OFF_GOAL: f64 = -0.1;

/// One of the five moves, by VariBAD's action number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Stay,
    Up,
    Right,
    Down,
    Left,
}

impl Action {
    /// VariBAD's action number, or `None` for anything but 0 to 4.
    pub fn from_index(index: usize) -> Option<Action> {
        [
            Action::Stay,
            Action::Up,
            Action::Right,
            Action::Down,
            Action::Left,
        ]
        .get(index)
        .copied()
    }
}

/// The grid's size, the goal and the horizon; `Default` is VariBAD's grid with a goal in the
/// far corner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridNaviParams {
    /// Cells per side.
    pub num_cells: u32,
    /// The goal's column and row, each in `0..num_cells`.
    pub goal_x: u32,
    pub goal_y: u32,
    /// Steps after which the episode is truncated.
    pub max_steps: u32,
}

impl Default for GridNaviParams {
    fn default() -> Self {
        GridNaviParams {
            num_cells: 5,
            goal_x: 4,
            goal_y: 4,
            max_steps: 15,
        }
    }
}

/// A grid's size: a whole number, 2 or more (one cell would be the start and the goal).
fn side(v: f64) -> Result<(), &'static str> {
    if (2.0..=f64::from(u32::MAX)).contains(&v) && v.fract() == 0.0 {
        Ok(())
    } else {
        Err("must be a whole number, at least 2")
    }
}

/// A cell index: a whole number, 0 or more.
fn cell(v: f64) -> Result<(), &'static str> {
    if (0.0..=f64::from(u32::MAX)).contains(&v) && v.fract() == 0.0 {
        Ok(())
    } else {
        Err("must be a whole number, 0 or more")
    }
}

/// Every field of [`GridNaviParams`], in its declaration order.
pub const PARAMS: [Param<GridNaviParams>; 4] = [
    Param {
        name: "num_cells",
        unit: "cells",
        about: "cells per side of the square grid",
        kind: ParamKind::Whole,
        get: |p| f64::from(p.num_cells),
        set: |p, v| p.num_cells = v as u32,
        check: side,
    },
    Param {
        name: "goal_x",
        unit: "cell",
        about: "the goal's column (the agent starts in column 0)",
        kind: ParamKind::Whole,
        get: |p| f64::from(p.goal_x),
        set: |p, v| p.goal_x = v as u32,
        check: cell,
    },
    Param {
        name: "goal_y",
        unit: "cell",
        about: "the goal's row (the agent starts in row 0)",
        kind: ParamKind::Whole,
        get: |p| f64::from(p.goal_y),
        set: |p, v| p.goal_y = v as u32,
        check: cell,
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

impl GridNaviParams {
    /// Every field passes its check in [`PARAMS`] (at least 2 cells a side) and the goal is on
    /// the grid.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_fields(&PARAMS, self)?;
        for (field, v) in [("goal_x", self.goal_x), ("goal_y", self.goal_y)] {
            if v >= self.num_cells {
                return Err(ParamError {
                    field,
                    value: f64::from(v),
                    reason: "must be a cell of the grid: below num_cells (the default goal, \
                             4, 4, is a cell of the default 5 × 5 grid only: on a smaller one \
                             set goal_x and goal_y too)",
                });
            }
        }
        Ok(())
    }
}

/// One grid: parameters, the agent's cell, the step counter.
#[derive(Debug, Clone)]
pub struct GridNavi {
    params: GridNaviParams,
    cell: [u32; 2],
    steps: u32,
}

impl GridNavi {
    /// A grid with validated parameters, the agent in `(0, 0)`.
    pub fn new(params: GridNaviParams) -> Result<GridNavi, ParamError> {
        params.validate()?;
        Ok(GridNavi {
            params,
            cell: [0, 0],
            steps: 0,
        })
    }

    pub fn params(&self) -> &GridNaviParams {
        &self.params
    }

    /// Back to `(0, 0)` (the start is not random); the first observation.
    pub fn reset(&mut self) -> [f64; 2] {
        self.set_state([0, 0]);
        self.observe()
    }

    /// Put the agent on cell `[x, y]` (clamped to the grid) and restart the step counter.
    pub fn set_state(&mut self, [x, y]: [u32; 2]) {
        let last = self.params.num_cells - 1;
        self.cell = [x.min(last), y.min(last)];
        self.steps = 0;
    }

    /// The agent's cell `[x, y]`.
    pub fn state(&self) -> [u32; 2] {
        self.cell
    }

    /// Move one cell (clamped at the walls) and pay by where the move ends.
    #[inline]
    pub fn step(&mut self, action: Action) -> Step {
        let last = self.params.num_cells - 1;
        let [x, y] = &mut self.cell;
        match action {
            Action::Stay => {}
            Action::Up => *y = (*y + 1).min(last),
            Action::Right => *x = (*x + 1).min(last),
            Action::Down => *y = y.saturating_sub(1),
            Action::Left => *x = x.saturating_sub(1),
        }
        self.steps += 1;
        let on_goal = self.cell == [self.params.goal_x, self.params.goal_y];
        Step {
            obs: self.observe(),
            reward: if on_goal { ON_GOAL } else { OFF_GOAL },
            terminated: false,
            truncated: self.steps >= self.params.max_steps,
        }
    }

    fn observe(&self) -> [f64; 2] {
        self.cell.map(f64::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VariBAD's moves, walls and rewards: from (0, 0) to a goal at (1, 2) and staying there.
    #[test]
    fn moves_walls_and_rewards_are_varibads() {
        let p = GridNaviParams {
            goal_x: 1,
            goal_y: 2,
            max_steps: 8,
            ..Default::default()
        };
        let mut g = GridNavi::new(p).unwrap();
        assert_eq!(g.reset(), [0.0, 0.0]);
        let path = [
            (Action::Left, [0.0, 0.0], OFF_GOAL), // the wall
            (Action::Down, [0.0, 0.0], OFF_GOAL),
            (Action::Up, [0.0, 1.0], OFF_GOAL),
            (Action::Right, [1.0, 1.0], OFF_GOAL),
            (Action::Up, [1.0, 2.0], ON_GOAL),
            (Action::Stay, [1.0, 2.0], ON_GOAL),
            (Action::Right, [2.0, 2.0], OFF_GOAL),
            (Action::Left, [1.0, 2.0], ON_GOAL),
        ];
        for (k, (a, obs, r)) in path.into_iter().enumerate() {
            let s = g.step(a);
            assert_eq!((s.obs, s.reward), (obs, r), "step {k}: {a:?}");
            assert!(!s.terminated);
            assert_eq!(s.truncated, k == 7, "step {k}");
        }
        g.set_state([4, 4]);
        assert_eq!(g.step(Action::Up).obs, [4.0, 4.0]);
        assert_eq!(g.step(Action::Right).obs, [4.0, 4.0]);
        assert_eq!(Action::from_index(5), None);
    }

    /// A goal off the grid, a one-cell grid or a zero horizon is refused with its field.
    #[test]
    fn bad_params_name_their_field() {
        let d = GridNaviParams::default();
        for (p, field) in [
            (GridNaviParams { goal_x: 5, ..d }, "goal_x"),
            (GridNaviParams { goal_y: 7, ..d }, "goal_y"),
            (
                GridNaviParams {
                    num_cells: 1,
                    goal_x: 0,
                    goal_y: 0,
                    ..d
                },
                "num_cells",
            ),
            (GridNaviParams { max_steps: 0, ..d }, "max_steps"),
        ] {
            assert_eq!(GridNavi::new(p).unwrap_err().field, field);
        }
    }
}
