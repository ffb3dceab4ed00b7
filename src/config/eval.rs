//! `eval`: greedy evaluation settings, also the training stop rule.

use serde::{Deserialize, Serialize};

use super::check::{at_least_one, at_most};
use super::{ResolvedVariant, MAX_EPISODE_STEPS, MAX_TRIALS};
use crate::env::EnvParams;

/// Greedy evaluation settings, also the training stop rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Episodes per variant in an evaluation.
    pub trials: usize,
    /// A variant is solved when its mean greedy return is above this.
    pub threshold: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            trials: 20,
            threshold: 195.0,
        }
    }
}

impl EvalConfig {
    /// Trials in range; a threshold every variant (of `variants`) can reach.
    pub fn validate(
        &self,
        variants: &[ResolvedVariant],
        base: &EnvParams,
    ) -> std::result::Result<(), String> {
        at_least_one("eval.trials", self.trials)?;
        at_most("eval.trials", self.trials, MAX_TRIALS)?;
        for v in variants {
            let path = format!("variant `{}`: max_steps", v.name);
            at_most(&path, v.params.max_steps() as usize, MAX_EPISODE_STEPS)?;
        }
        let th = self.threshold;
        if !th.is_finite() {
            return Err(format!("eval.threshold: {th} must be a finite number"));
        }
        if let EnvParams::Pendulum(_) | EnvParams::Acrobot(_) = base {
            // Every step costs at least 0: a return is at most 0.
            if th > 0.0 {
                return Err(format!(
                    "eval.threshold: {th} can never be reached: {}'s returns are at most 0 \
                     (each step's reward is minus a cost); set a negative threshold",
                    base.kind().title()
                ));
            }
            return Ok(());
        }
        let dense = |p: &EnvParams| matches!(p, EnvParams::PointRobot(q) if q.reward == crate::env::point_robot::Reward::Dense);
        if (dense(base) || variants.iter().any(|v| dense(&v.params))) && th > 0.0 {
            return Err(format!(
                "eval.threshold: {th} can never be reached: the point robot's dense returns are \
                 at most 0 (each step's reward is minus the distance to the goal); set a \
                 negative threshold"
            ));
        }
        if let EnvParams::MountainCar(_) = base {
            if th >= 100.0 {
                return Err(format!(
                    "eval.threshold: {th} can never be reached: MountainCar's returns are at \
                     most 100 (the goal pays 100, every step's force costs 0.1 a²) and solving \
                     needs a mean above the threshold; Gymnasium's is 90"
                ));
            }
            return Ok(());
        }
        let shortest = variants
            .iter()
            .map(|v| v.params.max_steps())
            .min()
            .unwrap_or(base.max_steps());
        if th > shortest as f64 {
            return Err(format!(
                "eval.threshold: {th} can never be reached: episodes end after {shortest} steps \
                 (env.max_steps) and a step pays at most 1"
            ));
        }
        Ok(())
    }
}
