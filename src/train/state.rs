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
}

/// The best agent parameters seen by early-stopping evaluations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Best {
    pub score: f64,
    /// The agent's flat parameters (every network, in checkpoint order).
    pub agent: Vec<f64>,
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
