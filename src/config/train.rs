//! `train`: the learning algorithm's settings and the stop rule's cadence.

use serde::{Deserialize, Serialize};

use super::check::{at_least_one, at_most, non_negative, positive};
use super::SacConfig;
pub use crate::data::returns::Baseline;

/// The learning algorithm (`train.algorithm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmKind {
    /// REINFORCE with a per-timestep baseline (the paper's method).
    #[default]
    Reinforce,
    /// PPO: clipped surrogate, a value head on `(s, z)`, GAE(λ).
    Ppo,
    /// Soft actor-critic: off-policy, twin critics on `(s, z, a)`, a replay buffer, automatic
    /// temperature ([`super::SacConfig`]).
    Sac,
}

impl AlgorithmKind {
    fn is_reinforce(&self) -> bool {
        *self == AlgorithmKind::Reinforce
    }
}

/// The PPO settings are omitted from a checkpoint's config when they hold their defaults, so
/// REINFORCE runs keep their `model.json` bytes (as `agent.reencode_every` does).
macro_rules! default_is {
    ($name:ident, $ty:ty, $value:expr) => {
        fn $name(v: &$ty) -> bool {
            *v == $value
        }
    };
}
default_is!(is_default_value_hidden, Vec<usize>, vec![64]);
default_is!(is_default_gae_lambda, f64, 0.95);
default_is!(is_default_ppo_epochs, usize, 4);
default_is!(is_default_minibatches, usize, 4);
default_is!(is_default_clip, f64, 0.2);
default_is!(is_default_value_coef, f64, 0.5);
default_is!(is_false, bool, false);

/// Training settings (REINFORCE's, and PPO's where `algorithm = "ppo"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// `"reinforce"` or `"ppo"`.
    #[serde(skip_serializing_if = "AlgorithmKind::is_reinforce")]
    pub algorithm: AlgorithmKind,
    /// PPO: hidden widths of the value head `[s, z] → value_hidden… → 1`.
    #[serde(skip_serializing_if = "is_default_value_hidden")]
    pub value_hidden: Vec<usize>,
    /// PPO: λ of GAE(λ), in [0, 1] (0: one-step TD, 1: Monte-Carlo returns minus V).
    #[serde(skip_serializing_if = "is_default_gae_lambda")]
    pub gae_lambda: f64,
    /// PPO: passes over each batch.
    #[serde(skip_serializing_if = "is_default_ppo_epochs")]
    pub ppo_epochs: usize,
    /// PPO: minibatches (of whole episodes) per pass; at most `episodes_per_update`.
    #[serde(skip_serializing_if = "is_default_minibatches")]
    pub minibatches: usize,
    /// PPO: the ratio is clipped to `[1 − clip, 1 + clip]`, `clip` in (0, 1).
    #[serde(skip_serializing_if = "is_default_clip")]
    pub clip: f64,
    /// PPO: weight of the value loss `½ mean (V − R)²`.
    #[serde(skip_serializing_if = "is_default_value_coef")]
    pub value_coef: f64,
    /// PPO: let the value loss's gradient reach the encoder through `z` (PEARL's signal);
    /// off: `z` is a constant input of the value head.
    #[serde(skip_serializing_if = "is_false")]
    pub value_trains_encoder: bool,
    /// SAC's settings (`algorithm = "sac"` only; omitted from a checkpoint at its defaults).
    #[serde(skip_serializing_if = "SacConfig::is_default")]
    pub sac: SacConfig,
    /// Episodes per gradient update; a multiple of the number of training variants.
    pub episodes_per_update: usize,
    /// Adam step size.
    pub learning_rate: f64,
    /// Discount of the returns-to-go, in (0, 1].
    pub gamma: f64,
    /// Baseline subtracted from the returns-to-go.
    pub baseline: Baseline,
    /// The baseline is computed per training variant (over its episodes only).
    pub baseline_per_variant: bool,
    /// The baseline leaves the episode itself out (0 for an episode alone at a timestep).
    pub baseline_loo: bool,
    /// Scale advantages to zero mean and unit variance over the batch.
    pub normalize_advantages: bool,
    /// Normalise each training variant's advantages over its own rows.
    pub normalize_per_variant: bool,
    /// Give every training variant the same total weight in the loss, however many steps its
    /// episodes lasted (otherwise a failing variant's short episodes are outnumbered).
    pub equal_variant_weight: bool,
    /// Let the policy gradient flow into the encoder (off: only context objectives train it).
    pub policy_gradient_to_encoder: bool,
    /// Weight of the policy-entropy bonus (0 disables it).
    pub entropy_coef: f64,
    /// Weight of the learned probe policy's REINFORCE term (`agent.probe_policy = "learned"`;
    /// ignored otherwise). Left out of `model.json` at its default, so runs without a learned
    /// probe serialise as before it existed.
    #[serde(skip_serializing_if = "is_one")]
    pub probe_weight: f64,
    /// Weight of the learned probe policy's entropy bonus (0 disables it; not written at 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub probe_entropy: f64,
    /// Largest global gradient norm before clipping.
    pub grad_clip: f64,
    /// Weight of the supervised hidden-parameter loss on `z` (0 = pure REINFORCE encoder).
    pub aux_weight: f64,
    /// Weight of the dynamics decoder, which predicts each probe transition's state change
    /// from the state, the action and `z` (0 = off).
    pub decoder_weight: f64,
    /// Hidden widths of the dynamics decoder and the reward decoder.
    pub decoder_hidden: Vec<usize>,
    /// Weight of the reward decoder, which predicts each probe transition's reward from the
    /// transition and `z` (0 = off; not written at 0, so older runs read the same).
    #[serde(skip_serializing_if = "is_zero")]
    pub reward_decoder_weight: f64,
    /// Weight of the KL of a PEARL encoder's posterior from `N(0, I)`, per episode, averaged
    /// over the batch (0 = off; ignored by the other encoders).
    pub kl_weight: f64,
    /// For the first this many updates, extra steps on the context objectives alone (encoder
    /// and heads, their own optimizer) after each update.
    pub context_warmup_updates: usize,
    /// Extra context-objective steps per warm-up update.
    pub context_warmup_steps: usize,
    /// Scale of the policy's final-layer initial weights (small: start near uniform).
    pub policy_head_init: f64,
    /// Stop after this many training episodes if not solved.
    pub max_episodes: usize,
    /// Updates between greedy early-stopping evaluations.
    pub eval_every: usize,
    /// Skip an early-stopping evaluation unless every variant's batch mean return is at least
    /// this (a cheap gate: greedy evaluations cost more than the training they check).
    pub eval_gate: f64,
    /// Consecutive passing early-stopping evaluations needed to stop.
    pub solve_streak: usize,
    /// Updates between periodic checkpoints (0 disables them).
    pub checkpoint_every: usize,
    /// `agent.method = "maml"`: SGD steps of the inner loop (adaptation), each on
    /// `inner_episodes` fresh episodes. The three `inner_*` fields are omitted from a
    /// checkpoint's config at their defaults, so runs without MAML keep their bytes.
    #[serde(skip_serializing_if = "is_default_inner_steps")]
    pub inner_steps: usize,
    /// `agent.method = "maml"`: the inner loop's SGD step size.
    #[serde(skip_serializing_if = "is_default_inner_lr")]
    pub inner_lr: f64,
    /// `agent.method = "maml"`: episodes per inner step.
    #[serde(skip_serializing_if = "is_default_inner_episodes")]
    pub inner_episodes: usize,
    /// `agent.method = "rl2"`: episodes per training trial, one task's, the GRU's state
    /// carried from each into the next (RL²'s and VariBAD's protocol); the returns-to-go run
    /// across the trial and the training's greedy evaluations score the trial's mean return
    /// per episode. 1 (the default, omitted from a checkpoint's config): one episode per probe.
    #[serde(skip_serializing_if = "is_one_episode")]
    pub episodes_per_task: usize,
}

/// What MAML's inner loop (adaptation) needs, fixed at training: K SGD steps of step size
/// `lr`, each on `episodes` fresh episodes, the REINFORCE loss with the run's returns and
/// advantages. Carried by the agent, so evaluation adapts exactly as training did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnerLoop {
    pub steps: usize,
    pub lr: f64,
    /// The inner gradient's global-norm clip (`train.grad_clip`, as for the outer step).
    pub clip: f64,
    pub episodes: usize,
    pub gamma: f64,
    pub entropy_coef: f64,
    pub advantages: crate::data::returns::AdvantageOptions,
}

impl TrainConfig {
    /// The inner loop of these settings.
    pub fn inner_loop(&self) -> InnerLoop {
        InnerLoop {
            steps: self.inner_steps,
            lr: self.inner_lr,
            clip: self.grad_clip,
            episodes: self.inner_episodes,
            gamma: self.gamma,
            entropy_coef: self.entropy_coef,
            advantages: crate::data::returns::AdvantageOptions {
                baseline: self.baseline,
                baseline_per_variant: self.baseline_per_variant,
                baseline_loo: self.baseline_loo,
                normalize: self.normalize_advantages,
                normalize_per_variant: self.normalize_per_variant,
                equal_variant_weight: self.equal_variant_weight,
            },
        }
    }
}

/// Defaults of the MAML inner loop.
pub const DEFAULT_INNER_STEPS: usize = 1;
pub const DEFAULT_INNER_LR: f64 = 0.1;
pub const DEFAULT_INNER_EPISODES: usize = 4;

fn is_default_inner_steps(v: &usize) -> bool {
    *v == DEFAULT_INNER_STEPS
}

fn is_default_inner_lr(v: &f64) -> bool {
    *v == DEFAULT_INNER_LR
}

fn is_default_inner_episodes(v: &usize) -> bool {
    *v == DEFAULT_INNER_EPISODES
}

fn is_one_episode(v: &usize) -> bool {
    *v == 1
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            algorithm: AlgorithmKind::Reinforce,
            value_hidden: vec![64],
            gae_lambda: 0.95,
            ppo_epochs: 4,
            minibatches: 4,
            clip: 0.2,
            value_coef: 0.5,
            value_trains_encoder: false,
            sac: SacConfig::default(),
            episodes_per_update: 6,
            learning_rate: 0.003,
            gamma: 0.99,
            baseline: Baseline::TimestepMean,
            baseline_per_variant: false,
            baseline_loo: false,
            normalize_advantages: true,
            normalize_per_variant: false,
            equal_variant_weight: false,
            policy_gradient_to_encoder: true,
            entropy_coef: 0.0,
            probe_weight: 1.0,
            probe_entropy: 0.0,
            grad_clip: 1.0,
            aux_weight: 0.0,
            decoder_weight: 0.0,
            decoder_hidden: vec![64],
            reward_decoder_weight: 0.0,
            kl_weight: 0.1,
            context_warmup_updates: 0,
            context_warmup_steps: 0,
            policy_head_init: 0.01,
            max_episodes: 10_000,
            eval_every: 2,
            eval_gate: 100.0,
            solve_streak: 2,
            checkpoint_every: 50,
            inner_steps: DEFAULT_INNER_STEPS,
            inner_lr: DEFAULT_INNER_LR,
            inner_episodes: DEFAULT_INNER_EPISODES,
            episodes_per_task: 1,
        }
    }
}

impl TrainConfig {
    /// The MAML settings (`agent.method = "maml"`): the inner loop in range. (The settings
    /// that train a context are not MAML's fields: `super::method_fields`.)
    pub fn validate_maml(&self) -> std::result::Result<(), String> {
        let t = self;
        if t.inner_steps == 0 {
            return Err(
                "train.inner_steps: 0 with agent.method \"maml\" is a policy that never \
                        adapts (that is the context-free baseline: agent.method \"context\" with agent.context \"none\"); use 1 or more"
                    .into(),
            );
        }
        at_most("train.inner_steps", t.inner_steps, 100)?;
        positive("train.inner_lr", t.inner_lr)?;
        at_least_one("train.inner_episodes", t.inner_episodes)?;
        at_most("train.inner_episodes", t.inner_episodes, 1000)?;
        Ok(())
    }

    /// Every setting in range; batches balanced over the `variants` training variants.
    pub fn validate(&self, variants: usize) -> std::result::Result<(), String> {
        let t = self;
        at_least_one("train.episodes_per_update", t.episodes_per_update)?;
        at_most("train.episodes_per_update", t.episodes_per_update, 10_000)?;
        let n = variants;
        if !t.episodes_per_update.is_multiple_of(n) {
            return Err(format!(
                "train.episodes_per_update: {} is not a multiple of the {n} training variants \
                 (batches are balanced across variants); try {}",
                t.episodes_per_update,
                t.episodes_per_update.div_ceil(n) * n
            ));
        }
        positive("train.learning_rate", t.learning_rate)?;
        if !(t.gamma > 0.0 && t.gamma <= 1.0) {
            return Err(format!("train.gamma: {} must be in (0, 1]", t.gamma));
        }
        non_negative("train.entropy_coef", t.entropy_coef)?;
        non_negative("train.probe_weight", t.probe_weight)?;
        non_negative("train.probe_entropy", t.probe_entropy)?;
        positive("train.grad_clip", t.grad_clip)?;
        non_negative("train.aux_weight", t.aux_weight)?;
        non_negative("train.decoder_weight", t.decoder_weight)?;
        non_negative("train.reward_decoder_weight", t.reward_decoder_weight)?;
        non_negative("train.kl_weight", t.kl_weight)?;
        at_most(
            "train.decoder_hidden (number of layers)",
            t.decoder_hidden.len(),
            16,
        )?;
        for (i, &w) in t.decoder_hidden.iter().enumerate() {
            at_least_one(&format!("train.decoder_hidden[{i}]"), w)?;
            at_most(&format!("train.decoder_hidden[{i}]"), w, 4096)?;
        }
        at_most("train.context_warmup_steps", t.context_warmup_steps, 1000)?;
        let warmup = t.context_warmup_updates > 0 && t.context_warmup_steps > 0;
        if warmup
            && t.aux_weight == 0.0
            && t.decoder_weight == 0.0
            && t.reward_decoder_weight == 0.0
        {
            return Err(
                "train.context_warmup_steps: the warm-up trains the context objectives, \
                        but aux_weight, decoder_weight and reward_decoder_weight are all 0"
                    .into(),
            );
        }
        positive("train.policy_head_init", t.policy_head_init)?;
        at_least_one("train.max_episodes", t.max_episodes)?;
        at_least_one("train.eval_every", t.eval_every)?;
        at_least_one("train.solve_streak", t.solve_streak)?;
        at_least_one("train.episodes_per_task", t.episodes_per_task)?;
        at_most("train.episodes_per_task", t.episodes_per_task, 32)?;
        t.validate_ppo()?;
        t.sac.validate()?;
        if !t.eval_gate.is_finite() {
            return Err(format!(
                "train.eval_gate: {} must be a finite number",
                t.eval_gate
            ));
        }
        Ok(())
    }

    /// PPO's settings, range-checked whatever the algorithm (a typo is caught early); their
    /// relations to the batch and the other settings only under PPO.
    fn validate_ppo(&self) -> std::result::Result<(), String> {
        let t = self;
        if !(t.clip > 0.0 && t.clip < 1.0) {
            return Err(format!(
                "train.clip: {} must be in (0, 1) (the ratio is clipped to [1 − clip, 1 + clip])",
                t.clip
            ));
        }
        if !(0.0..=1.0).contains(&t.gae_lambda) {
            return Err(format!(
                "train.gae_lambda: {} must be in [0, 1]",
                t.gae_lambda
            ));
        }
        at_least_one("train.ppo_epochs", t.ppo_epochs)?;
        at_most("train.ppo_epochs", t.ppo_epochs, 1000)?;
        at_least_one("train.minibatches", t.minibatches)?;
        non_negative("train.value_coef", t.value_coef)?;
        at_most(
            "train.value_hidden (number of layers)",
            t.value_hidden.len(),
            16,
        )?;
        for (i, &w) in t.value_hidden.iter().enumerate() {
            at_least_one(&format!("train.value_hidden[{i}]"), w)?;
            at_most(&format!("train.value_hidden[{i}]"), w, 4096)?;
        }
        if t.algorithm == AlgorithmKind::Ppo && t.minibatches > t.episodes_per_update {
            return Err(format!(
                "train.minibatches: {} minibatches of whole episodes need at least as many \
                 episodes, but train.episodes_per_update is {}",
                t.minibatches, t.episodes_per_update
            ));
        }
        Ok(())
    }
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}
