//! Meta-training: REINFORCE on encoder and policy jointly.
//!
//! One update, top to bottom (CleanRL style):
//! 1. **Rollout.** `episodes_per_update` episodes, variants round-robin so every variant has the
//!    same number in the batch. Each: a probe, `z = encoder(probe)`, an episode sampled from
//!    `π(a | state, z)`. All episodes run in lockstep through one policy matrix per step.
//! 2. **Returns.** Discounted returns-to-go `G_t`, minus a baseline (per-timestep batch mean by
//!    default), normalised over the batch: advantages `A_t`.
//! 3. **Loss.** `L = −(1/B) Σ_episodes Σ_t A_t log π(a_t|s_t, z) − β·(1/B) Σ H + aux`. `z` is
//!    recomputed from the probes *inside* the loss, so its gradient flows into the encoder.
//! 4. **Update.** Global-norm clipping, Adam.
//!
//! Every `eval_every` updates (when the batch looks good enough) a greedy evaluation on each
//! training variant decides whether to stop; the best parameters seen are kept.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::agent::{ActionMode, Agent, AgentCache, OBS_DIM};
use crate::config::{Baseline, Config, ResolvedVariant};
use crate::error::{Error, Result};
use crate::evaluation::{greedy_means, EvalWorkspace};
use crate::nn::{clip_grad_norm, policy_gradient_loss, Adam, Init, Linear, Mat, Params};
use crate::rng::{self, Purpose};
use crate::rollout::{EpisodeBatch, StepRecord};
use rand::RngCore;

/// Discounted returns-to-go for rows in lockstep order (each episode's rows in time order):
/// `G_t = r_t + γ G_{t+1}`, computed backwards with one running sum per episode.
pub fn returns_to_go(
    rewards: &[f64],
    episode: &[usize],
    num_episodes: usize,
    gamma: f64,
    running: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    running.clear();
    running.resize(num_episodes, 0.0);
    out.clear();
    out.resize(rewards.len(), 0.0);
    for r in (0..rewards.len()).rev() {
        let g = &mut running[episode[r]];
        *g = rewards[r] + gamma * *g;
        out[r] = *g;
    }
}

/// Advantages from returns-to-go: subtract the baseline, then optionally normalise to zero mean
/// and unit variance over all rows. `sums`/`counts` are scratch.
pub fn advantages(
    rtg: &[f64],
    timestep: &[usize],
    baseline: Baseline,
    normalize: bool,
    sums: &mut Vec<f64>,
    counts: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.extend_from_slice(rtg);
    if baseline == Baseline::TimestepMean {
        let horizon = timestep.iter().max().map_or(0, |t| t + 1);
        sums.clear();
        sums.resize(horizon, 0.0);
        counts.clear();
        counts.resize(horizon, 0.0);
        for (&g, &t) in rtg.iter().zip(timestep) {
            sums[t] += g;
            counts[t] += 1.0;
        }
        for (a, &t) in out.iter_mut().zip(timestep) {
            *a -= sums[t] / counts[t];
        }
    }
    if normalize && !out.is_empty() {
        let n = out.len() as f64;
        let mean = out.iter().sum::<f64>() / n;
        let std = (out.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
        for a in out.iter_mut() {
            *a = (*a - mean) / (std + 1e-8);
        }
    }
}

/// Buffers for [`loss_and_backward`].
#[derive(Debug, Clone, Default)]
pub struct LossWorkspace {
    pub cache: AgentCache,
    z: Mat,
    log_probs: Mat,
    dlogits: Mat,
    dinputs: Mat,
    dz: Mat,
    aux_pred: Mat,
    aux_dpred: Mat,
    aux_dz: Mat,
}

/// The supervised head on `z` and its targets (the variants' normalised hidden parameters).
pub struct AuxTarget<'a> {
    pub head: &'a mut Linear,
    pub weight: f64,
    /// `(B, k)` targets, one row per episode.
    pub targets: &'a Mat,
}

/// What one loss evaluation measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossStats {
    pub loss: f64,
    pub policy_loss: f64,
    pub aux_loss: f64,
    /// Mean policy entropy per step.
    pub entropy: f64,
}

/// The full training loss of one batch, with gradients *accumulated* into `agent` (and the aux
/// head). The loss is a function of the parameters alone: probes, states, actions and
/// `weights` (= advantage / B) are fixed; `z` is recomputed from the probes here.
#[allow(clippy::too_many_arguments)]
pub fn loss_and_backward(
    agent: &mut Agent,
    features: &Mat,
    steps: &mut StepRecord,
    weights: &[f64],
    entropy_coef: f64,
    num_episodes: usize,
    aux: Option<AuxTarget>,
    ws: &mut LossWorkspace,
) -> LossStats {
    let latent = agent.latent_dim();
    let n = steps.len();
    // Forward: z = encoder(probe features), then policy on concat(state, z[episode]).
    let z = agent.encode(features, &mut ws.cache.encoder);
    ws.z.copy_from(z);
    for r in 0..n {
        let ep = steps.episode[r];
        steps.inputs.row_mut(r)[OBS_DIM..].copy_from_slice(ws.z.row(ep));
    }
    let logits = agent
        .policy
        .forward(steps.inputs.view(), &mut ws.cache.policy);
    // The entropy bonus is averaged per episode like the policy term: β/B per step.
    let beta = entropy_coef / num_episodes as f64;
    let pg = policy_gradient_loss(
        logits,
        &steps.actions,
        weights,
        beta,
        &mut ws.log_probs,
        &mut ws.dlogits,
    );
    // Backward through the policy, into its inputs.
    agent.policy.backward(
        &steps.inputs,
        &mut ws.cache.policy,
        &ws.dlogits,
        Some(&mut ws.dinputs),
    );
    // z[e] feeds every step of episode e: dL/dz[e] = Σ_{rows of e} dL/dinput[row, 4..].
    ws.dz.set_shape(num_episodes, latent);
    ws.dz.fill(0.0);
    for r in 0..n {
        let ep = steps.episode[r];
        let src = &ws.dinputs.row(r)[OBS_DIM..];
        for (d, s) in ws.dz.row_mut(ep).iter_mut().zip(src) {
            *d += s;
        }
    }
    let mut aux_loss = 0.0;
    if let Some(aux) = aux {
        // aux = w · (1/B) Σ_e ||head(z_e) − target_e||², so dpred = 2w (pred − target) / B.
        aux.head.forward(ws.z.view(), &mut ws.aux_pred);
        let k = aux.head.outputs();
        ws.aux_dpred.set_shape(num_episodes, k);
        for e in 0..num_episodes {
            for j in 0..k {
                let diff = ws.aux_pred.get(e, j) - aux.targets.get(e, j);
                aux_loss += aux.weight * diff * diff / num_episodes as f64;
                ws.aux_dpred.row_mut(e)[j] = 2.0 * aux.weight * diff / num_episodes as f64;
            }
        }
        aux.head
            .backward(&ws.z, &ws.aux_dpred, Some(&mut ws.aux_dz));
        for (d, a) in ws.dz.as_mut_slice().iter_mut().zip(ws.aux_dz.as_slice()) {
            *d += a;
        }
    }
    // A context-free baseline's z is constant 0: nothing flows back into its encoder.
    if !agent.context_free() {
        agent
            .encoder
            .backward(features, &mut ws.cache.encoder, &ws.dz, None);
    }
    LossStats {
        loss: pg.loss + aux_loss,
        policy_loss: pg.loss,
        aux_loss,
        entropy: if n > 0 {
            pg.entropy_sum / n as f64
        } else {
            0.0
        },
    }
}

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

/// The best parameters seen by early-stopping evaluations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Best {
    score: f64,
    encoder: Vec<f64>,
    policy: Vec<f64>,
}

/// The resumable part of a [`Trainer`], stored in periodic checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerState {
    pub adam: Adam,
    /// The training stream, mid-sequence.
    pub rng: rng::Rng,
    pub aux_head: Option<Vec<f64>>,
    pub episodes: usize,
    pub env_steps: usize,
    pub updates: usize,
    pub evals: u64,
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

/// Training state: everything a run needs between updates.
pub struct Trainer {
    pub config: Config,
    pub seed: u64,
    pub agent: Agent,
    aux_head: Option<Linear>,
    adam: Adam,
    rng: rng::Rng,
    variants: Vec<ResolvedVariant>,
    /// Normalised hidden parameters per variant (aux targets), `(variants, 2)`.
    variant_targets: Mat,
    pub episodes: usize,
    pub env_steps: usize,
    pub updates: usize,
    evals: u64,
    /// Consecutive early-stopping evaluations above the threshold.
    streak: usize,
    best: Option<Best>,
    solved: bool,
    started: Instant,
    /// Timings of earlier sessions of a resumed run, then of this one.
    timings: Timings,
    history: Vec<UpdateRecord>,
    batch: EpisodeBatch,
    cache: AgentCache,
    loss_ws: LossWorkspace,
    eval_ws: EvalWorkspace,
    aux_targets: Mat,
    scratch: [Vec<f64>; 5],
}

impl Trainer {
    /// A fresh run of `config` with `seed` (the config must be validated).
    pub fn new(config: Config, seed: u64) -> Trainer {
        let mut init = rng::derive(seed, Purpose::Init, 0, 0);
        let agent = Agent::new(&config.agent, config.train.policy_head_init, &mut init);
        let variants = config.variants(true, false);
        let variant_targets = normalised_hidden_params(&variants);
        let aux_head = (config.train.aux_weight > 0.0).then(|| {
            Linear::new(
                config.agent.latent_dim,
                variant_targets.cols(),
                Init::Xavier(1.0),
                &mut init,
            )
        });
        let num_params = agent.num_params() + aux_head.as_ref().map_or(0, |h| h.num_params());
        let adam = Adam::new(config.train.learning_rate, num_params);
        Trainer {
            eval_ws: EvalWorkspace::new(&agent),
            cache: agent.new_cache(),
            loss_ws: LossWorkspace {
                cache: agent.new_cache(),
                ..Default::default()
            },
            rng: rng::derive(seed, Purpose::Train, 0, 0),
            config,
            seed,
            agent,
            aux_head,
            adam,
            variants,
            variant_targets,
            episodes: 0,
            env_steps: 0,
            updates: 0,
            evals: 0,
            streak: 0,
            best: None,
            solved: false,
            started: Instant::now(),
            timings: Timings::default(),
            history: Vec::new(),
            batch: EpisodeBatch::default(),
            aux_targets: Mat::default(),
            scratch: Default::default(),
        }
    }

    pub fn variants(&self) -> &[ResolvedVariant] {
        &self.variants
    }

    /// Whether an early-stopping evaluation has found every variant above the threshold.
    pub fn solved(&self) -> bool {
        self.solved
    }

    /// One REINFORCE update (see the module docs).
    pub fn update(&mut self) -> Result<UpdateRecord> {
        let cfg = &self.config.train;
        let b = cfg.episodes_per_update;
        let nv = self.variants.len();
        // 1. Rollout, variants round-robin: exactly b / nv episodes of each.
        let episode_rngs: Vec<rng::Rng> = (0..b)
            .map(|_| {
                let s = self.rng.next_u64();
                rng::derive(s, Purpose::Train, 0, 0)
            })
            .collect();
        let variants = &self.variants;
        self.batch.reset(
            episode_rngs
                .into_iter()
                .enumerate()
                .map(|(i, r)| (variants[i % nv].params, r)),
        )?;
        let probe_steps =
            self.batch
                .collect_probes(&self.agent, self.config.agent.probe_policy, &mut self.cache);
        self.batch.encode(&self.agent, &mut self.cache);
        let steps = self
            .batch
            .run(&self.agent, &mut self.cache, ActionMode::Sample, true);

        // 2. Returns-to-go and advantages; weights carry the 1/B of the batch mean.
        let [running, rtg, sums, counts, adv] = &mut self.scratch;
        let rec = &self.batch.steps;
        returns_to_go(&rec.rewards, &rec.episode, b, cfg.gamma, running, rtg);
        advantages(
            rtg,
            &rec.timestep,
            cfg.baseline,
            cfg.normalize_advantages,
            sums,
            counts,
            adv,
        );
        adv.iter_mut().for_each(|a| *a /= b as f64);

        // 3. Loss and gradients through policy and encoder.
        self.agent.zero_grad();
        let aux = match self.aux_head.as_mut() {
            Some(head) => {
                self.aux_targets.set_shape(b, self.variant_targets.cols());
                for e in 0..b {
                    let src = self.variant_targets.row(e % nv);
                    self.aux_targets.row_mut(e).copy_from_slice(src);
                }
                head.zero_grad();
                Some(AuxTarget {
                    head,
                    weight: cfg.aux_weight,
                    targets: &self.aux_targets,
                })
            }
            None => None,
        };
        let stats = loss_and_backward(
            &mut self.agent,
            &self.batch.features,
            &mut self.batch.steps,
            adv,
            cfg.entropy_coef,
            b,
            aux,
            &mut self.loss_ws,
        );
        let update = self.updates + 1;
        if !stats.loss.is_finite() {
            return Err(Error::Diverged(format!(
                "update {update}: the loss is {}",
                stats.loss
            )));
        }

        // 4. Clip and step.
        let mut nets: Vec<&mut dyn Params> = vec![&mut self.agent];
        if let Some(h) = self.aux_head.as_mut() {
            nets.push(h);
        }
        let grad_norm = clip_grad_norm(&mut nets, cfg.grad_clip);
        if !grad_norm.is_finite() {
            return Err(Error::Diverged(format!(
                "update {update}: the gradient norm is {grad_norm}"
            )));
        }
        self.adam.step(&mut nets);
        if !nets.iter().all(|n| n.all_finite()) {
            return Err(Error::Diverged(format!(
                "update {update}: a parameter became NaN or infinite"
            )));
        }

        self.updates = update;
        self.episodes += b;
        self.env_steps += probe_steps + steps;
        let mut returns = vec![0.0; nv];
        for (i, r) in self.batch.returns.iter().enumerate() {
            returns[i % nv] += r / (b / nv) as f64;
        }
        let eval = self.maybe_evaluate(&returns)?;
        let record = UpdateRecord {
            update,
            episodes: self.episodes,
            env_steps: self.env_steps,
            returns,
            loss: stats.loss,
            grad_norm,
            entropy: stats.entropy,
            eval,
        };
        self.history.push(record.clone());
        let wall = self.wall_s();
        self.timings.update_wall_s.push(wall);
        Ok(record)
    }

    /// Wall seconds of training so far, earlier sessions of a resumed run included.
    pub fn wall_s(&self) -> f64 {
        self.timings.wall_s + self.started.elapsed().as_secs_f64()
    }

    /// The run's timings so far (earlier sessions included).
    pub fn timings(&self) -> Timings {
        Timings {
            wall_s: self.wall_s(),
            ..self.timings.clone()
        }
    }

    /// Continue the timings of earlier sessions (from `run.json`); without them a resumed
    /// run's clock restarts at 0 and `train.csv` has no wall times for the earlier updates.
    pub fn continue_timings(&mut self, earlier: Timings) {
        self.timings = earlier;
        self.timings
            .update_wall_s
            .resize(self.history.len(), f64::NAN);
        self.started = Instant::now();
    }

    /// Every update so far (the rows of `train.csv`).
    pub fn history(&self) -> &[UpdateRecord] {
        &self.history
    }

    /// Everything beyond the agent's parameters that the next update depends on.
    pub fn state(&self) -> TrainerState {
        TrainerState {
            adam: self.adam.clone(),
            rng: self.rng.clone(),
            aux_head: self.aux_head.as_ref().map(|h| h.flat_params()),
            episodes: self.episodes,
            env_steps: self.env_steps,
            updates: self.updates,
            evals: self.evals,
            streak: self.streak,
            solved: self.solved,
            best: self.best.clone(),
            history: self.history.clone(),
        }
    }

    /// Continue a run from its checkpointed agent and state; the remaining updates are
    /// bit-identical to those of an uninterrupted run.
    pub fn resume(
        config: Config,
        seed: u64,
        agent: Agent,
        state: TrainerState,
    ) -> Result<Trainer, String> {
        let mut t = Trainer::new(config, seed);
        if agent.num_params() != t.agent.num_params() {
            return Err("agent shape does not match the config".into());
        }
        t.agent = agent;
        match (&mut t.aux_head, &state.aux_head) {
            (Some(h), Some(p)) => h.set_flat_params(p).map_err(|e| format!("aux head: {e}"))?,
            (None, None) => {}
            _ => return Err("aux head present in only one of config and state".into()),
        }
        if state.adam.m.len() != t.adam.m.len() || state.adam.v.len() != t.adam.m.len() {
            return Err(format!(
                "optimizer state has {} entries, the networks {}",
                state.adam.m.len(),
                t.adam.m.len()
            ));
        }
        t.adam = state.adam;
        t.rng = state.rng;
        t.episodes = state.episodes;
        t.env_steps = state.env_steps;
        t.updates = state.updates;
        t.evals = state.evals;
        t.streak = state.streak;
        t.solved = state.solved;
        t.best = state.best;
        t.history = state.history;
        t.timings.update_wall_s = vec![f64::NAN; t.history.len()];
        Ok(t)
    }

    /// Greedy evaluation on every training variant when due and the batch passes the gate.
    fn maybe_evaluate(&mut self, batch_returns: &[f64]) -> Result<Option<Vec<f64>>> {
        let t = &self.config.train;
        let due = self.updates.is_multiple_of(t.eval_every);
        let gated = batch_returns.iter().all(|&r| r >= t.eval_gate);
        if !(due && gated) {
            return Ok(None);
        }
        self.evals += 1;
        let started = Instant::now();
        let means = greedy_means(
            &self.agent,
            &self.variants,
            self.config.eval.trials,
            self.seed ^ self.evals.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            Purpose::StopEval,
            self.config.agent.probe_policy,
            &mut self.eval_ws,
        )?;
        self.timings.eval_s += started.elapsed().as_secs_f64();
        let score = means.iter().cloned().fold(f64::INFINITY, f64::min);
        if self.best.as_ref().is_none_or(|b| score > b.score) {
            self.best = Some(Best {
                score,
                encoder: self.agent.encoder.flat_params(),
                policy: self.agent.policy.flat_params(),
            });
        }
        // Solved after `solve_streak` consecutive passing evaluations: one pass on 20 trials is
        // a noisy estimate, selected for being high.
        if score > self.config.eval.threshold {
            self.streak += 1;
        } else {
            self.streak = 0;
        }
        self.solved = self.streak >= t.solve_streak;
        Ok(Some(means))
    }

    /// Train until solved or `max_episodes`. `on_update` sees the trainer and every update
    /// (progress, CSV, periodic checkpoints); an error from it stops training.
    pub fn run(
        &mut self,
        on_update: &mut dyn FnMut(&Trainer, &UpdateRecord) -> Result<()>,
    ) -> Result<TrainSummary> {
        while !self.solved && self.episodes < self.config.train.max_episodes {
            let record = self.update()?;
            on_update(self, &record)?;
        }
        // Keep the best parameters seen (the solving ones when solved).
        if let Some(best) = &self.best {
            if !self.solved {
                self.agent
                    .encoder
                    .set_flat_params(&best.encoder)
                    .map_err(Error::Usage)?;
                self.agent
                    .policy
                    .set_flat_params(&best.policy)
                    .map_err(Error::Usage)?;
            }
        }
        let finals = greedy_means(
            &self.agent,
            &self.variants,
            self.config.eval.trials,
            self.seed,
            Purpose::FinalEval,
            self.config.agent.probe_policy,
            &mut self.eval_ws,
        )?;
        Ok(TrainSummary {
            solved: self.solved,
            episodes: self.episodes,
            env_steps: self.env_steps,
            updates: self.updates,
            evals: self.evals,
            best_score: self.best.as_ref().map(|b| b.score),
            final_eval: self
                .variants
                .iter()
                .map(|v| v.name.clone())
                .zip(finals)
                .collect(),
        })
    }
}

/// Pole mass and half-length of each variant, standardised over the variants (training-time
/// targets of the aux head; the only place hidden parameters are used).
pub fn normalised_hidden_params(variants: &[ResolvedVariant]) -> Mat {
    let raw: Vec<[f64; 2]> = variants
        .iter()
        .map(|v| [v.params.masspole, v.params.length])
        .collect();
    let n = raw.len().max(1) as f64;
    let mut out = Mat::zeros(raw.len(), 2);
    for j in 0..2 {
        let mean = raw.iter().map(|r| r[j]).sum::<f64>() / n;
        let std = (raw.iter().map(|r| (r[j] - mean).powi(2)).sum::<f64>() / n).sqrt();
        let std = if std > 0.0 { std } else { 1.0 };
        for (i, r) in raw.iter().enumerate() {
            out.row_mut(i)[j] = (r[j] - mean) / std;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad};

    fn small_config() -> Config {
        let mut c = Config::from_json(
            r#"{"train_variants": [
                {"name": "light", "params": {"masspole": 0.05, "length": 0.4}},
                {"name": "heavy", "params": {"masspole": 0.2, "length": 0.6}}],
              "agent": {"probe_steps": 3, "latent_dim": 3, "encoder_hidden": [5],
                        "policy_hidden": [6, 4], "encoder_head_init": 1.0},
              "train": {"episodes_per_update": 4, "policy_head_init": 1.0}}"#,
        )
        .unwrap();
        c.validate().unwrap();
        c.name = "test".into();
        c
    }

    #[test]
    fn returns_to_go_with_interleaved_episodes() {
        // Episode 0 has 3 steps, episode 1 has 2, in lockstep order.
        let episode = [0, 1, 0, 1, 0];
        let rewards = [1.0, 1.0, 1.0, 1.0, 1.0];
        let (mut run, mut out) = (Vec::new(), Vec::new());
        returns_to_go(&rewards, &episode, 2, 0.5, &mut run, &mut out);
        assert_eq!(out, vec![1.75, 1.5, 1.5, 1.0, 1.0]);
    }

    #[test]
    fn timestep_baseline_and_normalisation() {
        let rtg = [3.0, 1.0, 2.0, 0.0, 1.0];
        let t = [0, 0, 1, 1, 2];
        let (mut s, mut c, mut out) = (Vec::new(), Vec::new(), Vec::new());
        advantages(
            &rtg,
            &t,
            Baseline::TimestepMean,
            false,
            &mut s,
            &mut c,
            &mut out,
        );
        assert_eq!(out, vec![1.0, -1.0, 1.0, -1.0, 0.0]);
        advantages(&rtg, &t, Baseline::None, true, &mut s, &mut c, &mut out);
        let mean: f64 = out.iter().sum::<f64>() / 5.0;
        let var: f64 = out.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / 5.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-6);
    }

    /// The full loss — policy term, entropy bonus and aux head — against central differences,
    /// w.r.t. every encoder, policy and aux parameter: the policy gradient reaches the encoder.
    #[test]
    fn full_loss_gradcheck_through_policy_into_encoder() {
        let config = small_config();
        let mut t = Trainer::new(config, 3);
        // Collect a real batch.
        t.update().unwrap();
        let b = t.config.train.episodes_per_update;
        let features = t.batch.features.clone();
        let mut steps = t.batch.steps.clone();
        let n = steps.len();
        assert!(n > 10);
        let weights: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
            .collect();
        let mut targets = Mat::zeros(b, 2);
        for e in 0..b {
            targets
                .row_mut(e)
                .copy_from_slice(t.variant_targets.row(e % 2));
        }
        let mut head = Linear::new(
            3,
            2,
            Init::Xavier(1.0),
            &mut rng::derive(1, Purpose::Init, 1, 1),
        );
        let mut ws = LossWorkspace::default();
        let mut agent = t.agent.clone();
        agent.zero_grad();
        head.zero_grad();
        let aux = AuxTarget {
            head: &mut head,
            weight: 0.7,
            targets: &targets,
        };
        loss_and_backward(
            &mut agent,
            &features,
            &mut steps,
            &weights,
            0.05,
            b,
            Some(aux),
            &mut ws,
        );
        let enc_grad = agent.encoder.flat_grads();
        let pol_grad = agent.policy.flat_grads();
        let head_grad = head.flat_grads();
        assert!(
            enc_grad.iter().any(|g| g.abs() > 1e-6),
            "no gradient reached the encoder"
        );

        let eval_loss = |agent: &mut Agent, head: &mut Linear| {
            let mut ws = LossWorkspace::default();
            let aux = AuxTarget {
                head,
                weight: 0.7,
                targets: &targets,
            };
            let mut steps = steps.clone();
            loss_and_backward(
                agent,
                &features,
                &mut steps,
                &weights,
                0.05,
                b,
                Some(aux),
                &mut ws,
            )
            .loss
        };
        let mut p = agent.encoder.flat_params();
        let mut a2 = agent.clone();
        let mut h2 = head.clone();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            a2.encoder.set_flat_params(p).unwrap();
            eval_loss(&mut a2, &mut h2)
        });
        assert_grad_close("encoder params", &enc_grad, &num, 1e-6);
        let mut a2 = agent.clone();
        let mut p = agent.policy.flat_params();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            a2.policy.set_flat_params(p).unwrap();
            eval_loss(&mut a2, &mut h2)
        });
        assert_grad_close("policy params", &pol_grad, &num, 1e-6);
        let mut a2 = agent.clone();
        let mut p = head.flat_params();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            h2.set_flat_params(p).unwrap();
            eval_loss(&mut a2, &mut h2)
        });
        assert_grad_close("aux head params", &head_grad, &num, 1e-6);
    }

    /// With clipping off, an update's gradient is exactly that of
    /// `−(1/B) Σ_t A_t log π(a_t|s_t, z)`, the advantages recomputed here from the batch by a
    /// plain reference (returns-to-go, per-timestep mean baseline, batch normalisation).
    /// Dropping the 1/B, the baseline or the normalisation changes it.
    #[test]
    fn update_gradient_is_the_batch_mean_policy_gradient() {
        let mut config = small_config();
        config.train.grad_clip = 1e300;
        let (b, gamma) = (config.train.episodes_per_update, config.train.gamma);
        let mut t = Trainer::new(config, 8);
        t.update().unwrap();
        let before = t.agent.clone();
        t.update().unwrap();
        let grads = t.agent.flat_grads();
        let mut steps = t.batch.steps.clone();
        let n = steps.len();
        let rtg: Vec<f64> = (0..n)
            .map(|r| {
                let (e, ts) = (steps.episode[r], steps.timestep[r]);
                (r..n)
                    .filter(|&k| steps.episode[k] == e)
                    .map(|k| gamma.powi((steps.timestep[k] - ts) as i32) * steps.rewards[k])
                    .sum()
            })
            .collect();
        let mut adv: Vec<f64> = (0..n)
            .map(|r| {
                let same: Vec<f64> = (0..n)
                    .filter(|&k| steps.timestep[k] == steps.timestep[r])
                    .map(|k| rtg[k])
                    .collect();
                rtg[r] - same.iter().sum::<f64>() / same.len() as f64
            })
            .collect();
        let mean = adv.iter().sum::<f64>() / n as f64;
        let sd = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        adv.iter_mut()
            .for_each(|a| *a = (*a - mean) / (sd + 1e-8) / b as f64);
        let mut agent = before;
        agent.zero_grad();
        let mut ws = LossWorkspace::default();
        loss_and_backward(
            &mut agent,
            &t.batch.features,
            &mut steps,
            &adv,
            0.0,
            b,
            None,
            &mut ws,
        );
        assert_grad_close("update gradient", &grads, &agent.flat_grads(), 1e-9);
        assert!(grads.iter().map(|g| g * g).sum::<f64>() > 1e-12);
    }

    #[test]
    fn batches_are_balanced_and_z_is_constant_within_an_episode() {
        let mut t = Trainer::new(small_config(), 5);
        for _ in 0..3 {
            t.update().unwrap();
            let light = t
                .batch
                .envs
                .iter()
                .filter(|e| e.params().masspole == 0.05)
                .count();
            let heavy = t
                .batch
                .envs
                .iter()
                .filter(|e| e.params().masspole == 0.2)
                .count();
            assert_eq!((light, heavy), (2, 2));
            let s = &t.batch.steps;
            for r in 0..s.len() {
                let z_row = &s.inputs.row(r)[OBS_DIM..];
                assert_eq!(z_row, t.batch.z.row(s.episode[r]), "row {r}");
            }
            // Every episode's timesteps run 0, 1, 2, ... in order.
            for e in 0..t.batch.len() {
                let ts: Vec<usize> = (0..s.len())
                    .filter(|&r| s.episode[r] == e)
                    .map(|r| s.timestep[r])
                    .collect();
                assert_eq!(ts, (0..t.batch.lengths[e]).collect::<Vec<_>>());
            }
        }
        // Env steps count probes: 3 probe steps per episode.
        let probe_steps = t.episodes * 3;
        let rollout_steps: usize = t.env_steps - probe_steps;
        assert!(rollout_steps >= t.episodes);
    }

    /// The agent's only view of a variant is the probe features: the same features give the
    /// same context whatever variant the episode runs in.
    #[test]
    fn context_depends_only_on_probe_features() {
        let config = small_config();
        let t = Trainer::new(config.clone(), 1);
        let vs = config.variants(true, false);
        let mut cache = t.agent.new_cache();
        let mut a = EpisodeBatch::default();
        let mut b = EpisodeBatch::default();
        a.reset([(vs[0].params, rng::derive(1, Purpose::Eval, 0, 0))])
            .unwrap();
        b.reset([(vs[1].params, rng::derive(1, Purpose::Eval, 0, 0))])
            .unwrap();
        a.collect_probes(&t.agent, config.agent.probe_policy, &mut cache);
        b.collect_probes(&t.agent, config.agent.probe_policy, &mut cache);
        a.encode(&t.agent, &mut cache);
        b.encode(&t.agent, &mut cache);
        assert_ne!(a.z, b.z, "different dynamics, different probes");
        b.features = a.features.clone();
        b.encode(&t.agent, &mut cache);
        assert_eq!(a.z, b.z);
    }

    /// A run checkpointed after 5 updates (through JSON, RNG and Adam state included) and
    /// resumed ends bit-identical to an uninterrupted one.
    #[test]
    fn resumed_run_is_bit_identical_to_uninterrupted() {
        let mut config = small_config();
        config.train.eval_gate = 5.0; // let early-stopping evaluations run too
        config.train.aux_weight = 0.5;
        let mut whole = Trainer::new(config.clone(), 21);
        for _ in 0..12 {
            whole.update().unwrap();
        }
        let mut first = Trainer::new(config.clone(), 21);
        for _ in 0..5 {
            first.update().unwrap();
        }
        let json = serde_json::to_string(&crate::run::Checkpoint::of(&first, None)).unwrap();
        drop(first);
        let ck = crate::run::Checkpoint::from_json(&json).unwrap();
        let agent = ck.agent().unwrap();
        let mut resumed = Trainer::resume(ck.config, ck.seed, agent, ck.state.unwrap()).unwrap();
        for _ in 0..7 {
            resumed.update().unwrap();
        }
        let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect::<Vec<_>>();
        assert_eq!(
            bits(whole.agent.flat_params()),
            bits(resumed.agent.flat_params())
        );
        let (a, b) = (whole.state(), resumed.state());
        assert_eq!(a, b);
        assert!(
            a.evals > 0,
            "the test should cover early-stopping evaluations"
        );
    }

    #[test]
    fn context_free_baseline_has_zero_context_and_a_frozen_encoder() {
        let mut config = small_config();
        config.agent.context = crate::config::ContextKind::None;
        let mut t = Trainer::new(config, 4);
        let encoder_before = t.agent.encoder.flat_params();
        for _ in 0..3 {
            t.update().unwrap();
            assert!(t.batch.z.as_slice().iter().all(|&z| z == 0.0));
            assert!(t.agent.encoder.flat_grads().iter().all(|&g| g == 0.0));
        }
        assert_eq!(t.agent.encoder.flat_params(), encoder_before);
        assert!(t.batch.steps.inputs.as_slice().iter().any(|&x| x != 0.0));
    }

    #[test]
    fn a_nan_parameter_stops_training_naming_the_update() {
        let mut t = Trainer::new(small_config(), 2);
        for _ in 0..3 {
            t.update().unwrap();
        }
        t.agent.policy.layers[0].w.as_mut_slice()[0] = f64::NAN;
        let err = t.update().unwrap_err().to_string();
        assert!(
            err.contains("diverged") && err.contains("update 4"),
            "{err}"
        );
    }

    #[test]
    fn same_seed_same_parameters_different_seed_different() {
        let run = |seed| {
            let mut t = Trainer::new(small_config(), seed);
            for _ in 0..4 {
                t.update().unwrap();
            }
            t.agent.flat_params()
        };
        assert_eq!(run(11), run(11));
        assert_ne!(run(11), run(12));
    }
}
