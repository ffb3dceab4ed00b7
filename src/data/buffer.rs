//! The steps of one batch of episodes, as the lockstep rollout produced them.
//!
//! Rows are *time-major*: all episodes still running at step `t` form one contiguous block,
//! episodes in batch order within it. That is the layout a batched recurrent pass steps
//! through (one block per time step), and the order every sum over rows takes, so results are
//! bit-reproducible. [`Buffer::episode_rows`] gives one episode's rows in time order.

use crate::env::{Act, MAX_ACT};
use crate::nn::Mat;

/// One row per environment step of the batch.
#[derive(Debug, Clone, Default)]
pub struct Buffer {
    /// `(N, d + latent_dim)` policy inputs: the scaled observation, then the episode's `z`.
    pub inputs: Mat,
    /// A discrete action's index (0 for a continuous action).
    pub actions: Vec<usize>,
    /// A continuous action's sampled numbers (before the environment clips them),
    /// `action_dim` per row; a discrete one's index (as in `actions`).
    pub values: Vec<f64>,
    /// Numbers per row in `values` (the environment's [`crate::env::EnvKind::action_dim`]).
    pub action_dim: usize,
    /// Whether the rows' actions are continuous (the last push's kind: a batch is one
    /// environment's).
    pub continuous: bool,
    /// `log π(a_t | s_t, z)` of the taken action under the policy that acted (for importance
    /// ratios; REINFORCE recomputes it inside its loss).
    pub log_probs: Vec<f64>,
    /// Episode index of each row.
    pub episode: Vec<usize>,
    /// Timestep within its episode of each row.
    pub timestep: Vec<usize>,
    pub rewards: Vec<f64>,
    /// The step ended its episode by termination (the pole fell or the cart left): no future.
    pub terminated: Vec<bool>,
    /// The step ended its episode by the time limit: the state still has a future (a method with
    /// a value function bootstraps there; REINFORCE does not).
    pub truncated: Vec<bool>,
}

impl Buffer {
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Empty the buffer for rows of `cols` policy inputs and actions of `action_dim` numbers
    /// (storage is kept).
    pub fn clear(&mut self, cols: usize, action_dim: usize) {
        self.inputs.set_shape(0, cols);
        self.action_dim = action_dim;
        self.actions.clear();
        self.values.clear();
        self.log_probs.clear();
        self.episode.clear();
        self.timestep.clear();
        self.rewards.clear();
        self.terminated.clear();
        self.truncated.clear();
    }

    /// Append the bookkeeping of one row (its policy input is written by the rollout).
    #[allow(clippy::too_many_arguments)] // one value per column of a row
    pub fn push(
        &mut self,
        episode: usize,
        timestep: usize,
        action: Act,
        log_prob: f64,
        reward: f64,
        terminated: bool,
        truncated: bool,
    ) {
        self.episode.push(episode);
        self.timestep.push(timestep);
        self.continuous = matches!(action, Act::Continuous(_));
        self.actions.push(action.index());
        assert!(
            self.action_dim > 0,
            "Buffer::clear sets the action width first"
        );
        match action {
            Act::Continuous(u) => self.values.extend_from_slice(&u[..self.action_dim]),
            Act::Discrete(i) => self.values.push(i as f64),
        }
        self.log_probs.push(log_prob);
        self.rewards.push(reward);
        self.terminated.push(terminated);
        self.truncated.push(truncated);
    }

    /// Row `r`'s action, as it was pushed.
    pub fn act(&self, r: usize) -> Act {
        if self.continuous {
            let mut a = [0.0; MAX_ACT];
            let m = self.action_dim;
            a[..m].copy_from_slice(&self.values[r * m..(r + 1) * m]);
            Act::Continuous(a)
        } else {
            Act::Discrete(self.actions[r])
        }
    }

    /// The rows of episode `e`, in time order.
    pub fn episode_rows(&self, e: usize) -> Vec<usize> {
        (0..self.len()).filter(|&r| self.episode[r] == e).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two-number actions keep both numbers per row, in row order; a discrete kind's index
    /// is one number.
    #[test]
    fn rows_give_back_the_actions_pushed() {
        let mut b = Buffer::default();
        b.clear(3, 2);
        let acts = [[0.1, -0.2], [0.3, 0.4], [-0.5, 0.6]];
        for (t, a) in acts.iter().enumerate() {
            b.push(0, t, Act::Continuous(*a), -1.0, 0.0, false, false);
        }
        assert_eq!(b.values, [0.1, -0.2, 0.3, 0.4, -0.5, 0.6]);
        for (r, a) in acts.iter().enumerate() {
            assert_eq!(b.act(r), Act::Continuous(*a), "row {r}");
        }
        b.clear(3, 1);
        b.push(0, 0, Act::Discrete(4), -1.0, 0.0, false, false);
        assert_eq!(
            (b.act(0), b.values.as_slice()),
            (Act::Discrete(4), &[4.0][..])
        );
    }
}
