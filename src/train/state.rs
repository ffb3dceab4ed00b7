//! Everything a run carries from one update to the next, in one serialisable struct, plus
//! what it reports. A checkpoint is the networks' parameters and this state, nothing copied
//! field by field; timings live apart (they are not reproducible).

use serde::{Deserialize, Serialize};

use crate::nn::Adam;
use crate::rng;

/// One row of `train.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdateRecord {
    pub update: usize,
    /// Training episodes so far.
    pub episodes: usize,
    /// Environment steps so far, probes included.
    pub env_steps: usize,
    /// Mean (sampled) return of this batch per training variant, in config order.
    pub returns: Vec<f64>,
    pub loss: f64,
    pub grad_norm: f64,
    pub entropy: f64,
    /// Greedy mean return per variant when an early-stopping evaluation ran.
    pub eval: Option<Vec<f64>>,
}

/// Outcome of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    pub solved: bool,
    /// Episodes until solved (or the cap).
    pub episodes: usize,
    pub env_steps: usize,
    pub updates: usize,
    /// Early-stopping evaluations run.
    pub evals: u64,
    /// Best early-stopping score seen: the minimum over variants of the greedy mean; `None`
    /// when no early-stopping evaluation ran (a short cap, or the gate never passed).
    pub best_score: Option<f64>,
    /// Variant names and final greedy mean returns on fresh trials.
    pub final_eval: Vec<(String, f64)>,
    /// Episodes in each greedy trial the figures score, by their mean per episode:
    /// `train.episodes_per_task` (above 1 only for RL² trained on trials; left out at 1).
    #[serde(default = "one_episode", skip_serializing_if = "is_one_episode")]
    pub trial_episodes: usize,
}

fn one_episode() -> usize {
    1
}

fn is_one_episode(v: &usize) -> bool {
    *v == 1
}

/// The best agent parameters seen by early-stopping evaluations: the highest score (the worst
/// training variant's greedy mean), ties broken by the mean over the variants — where every
/// evaluation's worst variant scores the same (a grid's far goal, never reached: −1.5), the
/// first evaluation would otherwise be kept whatever came after.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Best {
    pub score: f64,
    /// The mean over the training variants of that evaluation (absent in checkpoints written
    /// before it was kept: any later evaluation of the same score replaces those).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean: Option<f64>,
    /// The agent's flat parameters (every network, in checkpoint order).
    pub agent: Vec<f64>,
}

impl Best {
    /// Whether an evaluation of `score` and `mean` is better than this one.
    pub fn beaten_by(&self, score: f64, mean: f64) -> bool {
        score > self.score || (score == self.score && self.mean.is_none_or(|m| mean > m))
    }
}

/// The resumable state of a trainer: optimizer, generator, counters, early stopping, history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerState {
    pub adam: Adam,
    /// The context warm-up's optimizer (encoder and objectives), when it is on.
    #[serde(default)]
    pub warmup_adam: Option<Adam>,
    /// PPO's value-head optimizer (absent for REINFORCE, and then not written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_adam: Option<Adam>,
    /// FLAP's adapter optimizer (absent for every other method, and then not written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter_adam: Option<Adam>,
    /// The training stream, mid-sequence.
    pub rng: rng::Rng,
    pub episodes: usize,
    pub env_steps: usize,
    pub updates: usize,
    pub evals: u64,
    /// Consecutive early-stopping evaluations above the threshold.
    pub streak: usize,
    pub solved: bool,
    pub best: Option<Best>,
    pub history: Vec<UpdateRecord>,
}

impl TrainerState {
    /// Book an early-stopping evaluation's score (its worst variant's mean return): solved
    /// after `needed` consecutive scores above `threshold` — one pass on 20 trials is a noisy
    /// estimate, selected for being high, so a failing one starts the count again.
    pub fn record_score(&mut self, score: f64, threshold: f64, needed: usize) {
        if score > threshold {
            self.streak += 1;
        } else {
            self.streak = 0;
        }
        self.solved = self.streak >= needed;
    }
}

/// Wall-clock measurements of a run: kept apart from the checkpoint so that `model.json` is
/// the same bytes for the same config and seed (they go to `run.json`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timings {
    /// Seconds of training, every session of a resumed run included.
    pub wall_s: f64,
    /// Part of `wall_s` spent in greedy early-stopping evaluations.
    pub eval_s: f64,
    /// `wall_s` at the end of each update (the `wall_s` column of `train.csv`).
    pub update_wall_s: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> TrainerState {
        TrainerState {
            adam: Adam::new(1e-3, 1),
            warmup_adam: None,
            value_adam: None,
            adapter_adam: None,
            rng: rng::derive(0, rng::Purpose::Train, 0, 0),
            episodes: 0,
            env_steps: 0,
            updates: 0,
            evals: 0,
            streak: 0,
            solved: false,
            best: None,
            history: Vec::new(),
        }
    }

    /// Solved after `needed` passing evaluations in a row, and only in a row: a failing one
    /// in between resets the count; a score equal to the threshold fails.
    #[test]
    fn a_failing_evaluation_resets_the_streak() {
        let mut s = state();
        for (score, solved) in [
            (199.0, false),
            (150.0, false),
            (199.0, false),
            (196.0, true),
        ] {
            s.record_score(score, 195.0, 2);
            assert_eq!(s.solved, solved, "after {score}: streak {}", s.streak);
        }
        let mut s = state();
        s.record_score(195.0, 195.0, 1);
        assert!(
            !s.solved && s.streak == 0,
            "the threshold itself does not pass"
        );
        s.record_score(195.5, 195.0, 1);
        assert!(s.solved);
    }
}
