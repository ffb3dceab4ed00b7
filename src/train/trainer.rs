//! The training loop. One update: roll out `episodes_per_update` episodes (variants
//! round-robin, every episode a probe, `z = encoder(probe)`, an episode sampled from
//! `π(a | state, z)`, all in lockstep), let the algorithm learn from them, then book-keep.
//! Every `eval_every` updates (when the batch looks good enough) a greedy evaluation on each
//! training variant decides whether to stop; the best parameters seen are kept.

use std::time::Instant;

use rand::RngCore;

use super::state::{Best, Timings, TrainSummary, TrainerState, UpdateRecord};
use crate::agent::{ActionMode, Agent, AgentCache};
use crate::algo::{clip_and_step, Algorithm, Critic, EpisodeInfo, Experience, Learner, Warmup};
use crate::config::{AlgorithmKind, Config, ResolvedVariant};
use crate::data::HiddenParams;
use crate::error::{Error, Result};
use crate::eval::{greedy_means_adapted, EvalWorkspace};
use crate::nn::{Adam, Mat, Mlp, Params};
use crate::objectives::{self, ContextObjective};
use crate::rng::{self, Purpose};
use crate::rollout::EpisodeBatch;
use crate::rollout::Rl2Sequence;

/// Why a SAC checkpoint cannot continue where it stopped (`--resume` restarts a SAC seed from
/// the beginning instead: [`crate::run::single::resume_in`]).
pub const SAC_NOT_RESUMABLE: &str = "train.algorithm \"sac\": a SAC run cannot be resumed (its \
     replay buffer, critics and temperature are not checkpointed); train it again";

/// A run in progress: its agent, objectives, algorithm and [`TrainerState`].
pub struct Trainer {
    pub config: Config,
    pub seed: u64,
    pub agent: Agent,
    objectives: Vec<Box<dyn ContextObjective>>,
    /// PPO's value head `[state / OBS_SCALE, z] → value_hidden… → 1` (none for REINFORCE).
    pub value: Option<Mlp>,
    pub(crate) algorithm: Algorithm,
    warmup: Warmup,
    /// Everything else that changes between updates.
    state: TrainerState,
    variants: Vec<ResolvedVariant>,
    /// How hidden parameters are standardised.
    hidden_params: HiddenParams,
    /// Standardised hidden parameters of each episode of the batch, `(B, k)`.
    hidden: Mat,
    /// Training-variant index of each episode of a batch (round-robin).
    episode_variant: Vec<usize>,
    pub(crate) batch: EpisodeBatch,
    cache: AgentCache,
    eval_ws: EvalWorkspace,
    /// When the clock of this session started; `None` once training has stopped (what
    /// follows — the final evaluation, writing files — is not training time).
    started: Option<Instant>,
    /// Timings of earlier sessions of a resumed run, then of this one.
    timings: Timings,
    /// FLAP's adapter regression scratch (`dL/dẑ`).
    flap_dz: Mat,
}

impl Trainer {
    /// A fresh run of `config` with `seed` (the config must be validated). Every network
    /// starts from its own initialisation stream ([`rng::init_stream`]): the agent's, the
    /// objectives' heads and (PPO only) the value head, `"value"`.
    pub fn new(config: Config, seed: u64) -> Trainer {
        let agent = Agent::new(&config, seed);
        let variants = config.variants(true, false);
        let hidden_params = HiddenParams::new(config.hidden_params(), &config.training_points());
        let objectives = objectives::build(&config, hidden_params.len(), seed);
        let value = (config.train.algorithm == AlgorithmKind::Ppo).then(|| {
            let mut sizes = vec![config.kind().obs_dim() + config.agent.latent_dim];
            sizes.extend(&config.train.value_hidden);
            sizes.push(1);
            Mlp::new(
                &sizes,
                config.agent.activation,
                1.0,
                &mut rng::init_stream(seed, "value"),
            )
        });
        let value_adam = value
            .as_ref()
            .map(|v| Adam::new(config.train.learning_rate, v.num_params()));
        let num_params =
            agent.num_params() + objectives.iter().map(|o| o.num_params()).sum::<usize>();
        let b = config.train.episodes_per_update;
        let mut eval_ws = EvalWorkspace::new(&agent);
        eval_ws.join_episodes(config.train.episodes_per_task);
        Trainer {
            eval_ws,
            cache: agent.new_cache(),
            algorithm: Algorithm::new(&config, &agent, seed),
            warmup: Warmup::default(),
            state: TrainerState {
                adam: Adam::new(config.train.learning_rate, num_params),
                warmup_adam: Warmup::adam(&config.train, &agent, &objectives),
                value_adam,
                adapter_adam: agent
                    .flap()
                    .map(|f| Adam::new(config.train.learning_rate, f.adapter.num_params())),
                rng: rng::derive(seed, Purpose::Train, 0, 0),
                episodes: 0,
                env_steps: 0,
                updates: 0,
                evals: 0,
                streak: 0,
                solved: false,
                best: None,
                history: Vec::new(),
            },
            episode_variant: (0..b).map(|e| e % variants.len()).collect(),
            config,
            seed,
            agent,
            objectives,
            value,
            variants,
            hidden_params,
            hidden: Mat::default(),
            batch: EpisodeBatch::default(),
            started: Some(Instant::now()),
            timings: Timings::default(),
            flap_dz: Mat::default(),
        }
    }

    pub fn variants(&self) -> &[ResolvedVariant] {
        &self.variants
    }

    /// The resumable state (what a checkpoint stores besides the networks).
    pub fn state(&self) -> &TrainerState {
        &self.state
    }

    /// Whether an early-stopping evaluation has found every variant above the threshold.
    pub fn solved(&self) -> bool {
        self.state.solved
    }

    pub fn episodes(&self) -> usize {
        self.state.episodes
    }

    pub fn env_steps(&self) -> usize {
        self.state.env_steps
    }

    /// The per-episode facts of a batch (variant of each episode, hidden-parameter table).
    pub fn episode_info(&self) -> EpisodeInfo<'_> {
        EpisodeInfo {
            variant: &self.episode_variant,
            variants: self.variants.len(),
            hidden: &self.hidden,
        }
    }

    /// The context objectives (with their heads).
    pub fn objectives(&self) -> &[Box<dyn ContextObjective>] {
        &self.objectives
    }

    /// Every network the run learns, by name: the agent's, the objectives' heads, then PPO's
    /// value head (`value`).
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        let mut nets = self.agent.networks();
        for o in &self.objectives {
            nets.extend(o.networks());
        }
        nets.extend(self.value.iter().map(|v| ("value", v)));
        nets
    }

    /// One update: rollout, learning, book-keeping (see the module docs).
    pub fn update(&mut self) -> Result<UpdateRecord> {
        let b = self.config.train.episodes_per_update;
        let nv = self.variants.len();
        // 1. Rollout (unless the algorithm collects its own: MAML, per task).
        let own = self.algorithm.collects_its_own_episodes();
        let env_steps = if own { 0 } else { self.rollout()? };

        // 2. Learn from the batch.
        let update = self.state.updates + 1;
        let critic = match (self.value.as_mut(), self.state.value_adam.as_mut()) {
            (Some(net), Some(adam)) => Some(Critic { net, adam }),
            _ => None,
        };
        let mut learner = Learner {
            agent: &mut self.agent,
            objectives: &mut self.objectives,
            adam: &mut self.state.adam,
            critic,
        };
        let episodes = EpisodeInfo {
            variant: &self.episode_variant,
            variants: self.variants.len(),
            hidden: &self.hidden,
        };
        let experience = if own {
            Experience::Tasks(&self.variants)
        } else {
            Experience::Batch {
                batch: &mut self.batch,
                episodes: &episodes,
            }
        };
        let (stats, collected) = self.algorithm.update(
            &mut learner,
            experience,
            &self.config.train,
            update,
            &mut self.state.rng,
        )?;

        if let (Some(flap), Some(adam)) = (self.agent.flap_mut(), self.state.adapter_adam.as_mut())
        {
            // FLAP's adapter regresses each episode's variant's layer, after the layers' step.
            // (The main Adam spans the adapter too, but its gradient there is always 0, so
            // those moments stay 0 and the main step never moves it.)
            flap.adapter.zero_grad();
            flap.adapter_loss_and_backward(
                &self.batch.features,
                &self.episode_variant,
                &mut self.cache.encoder,
                &mut self.flap_dz,
            );
            clip_and_step(
                &mut [&mut flap.adapter],
                adam,
                self.config.train.grad_clip,
                update,
            )?;
        }

        if Warmup::due(&self.config.train, update) {
            if let Some(adam) = self.state.warmup_adam.as_mut() {
                let mut learner = Learner {
                    agent: &mut self.agent,
                    objectives: &mut self.objectives,
                    adam,
                    critic: None,
                };
                self.warmup.run(
                    &mut learner,
                    &self.batch,
                    &episodes,
                    &self.config.train,
                    update,
                )?;
            }
        }

        // 3. Book-keeping and, when due, an early-stopping evaluation.
        self.state.updates = update;
        let returns = match collected {
            Some(c) => {
                self.state.episodes += c.budget.episodes;
                self.state.env_steps += c.budget.env_steps;
                c.returns
            }
            None => {
                // An RL² trial of several episodes counts each.
                self.state.episodes += b * self.config.train.episodes_per_task;
                self.state.env_steps += env_steps;
                let mut returns = vec![0.0; nv];
                for (i, r) in self.batch.returns.iter().enumerate() {
                    returns[i % nv] += r / (b / nv) as f64;
                }
                returns
            }
        };
        let eval = self.maybe_evaluate(&returns)?;
        let record = UpdateRecord {
            update,
            episodes: self.state.episodes,
            env_steps: self.state.env_steps,
            returns,
            loss: stats.loss.loss,
            grad_norm: stats.grad_norm,
            entropy: stats.loss.entropy,
            eval,
        };
        self.state.history.push(record.clone());
        let wall = self.wall_s();
        self.timings.update_wall_s.push(wall);
        Ok(record)
    }

    /// A batch of `episodes_per_update` episodes, variants round-robin (exactly b / nv of each),
    /// each episode with its own generator drawn from the training stream; returns the
    /// environment steps taken, probes included.
    fn rollout(&mut self) -> Result<usize> {
        let b = self.config.train.episodes_per_update;
        let nv = self.variants.len();
        // A ranged variant draws its parameters from a stream of its own (fixed ones draw
        // nothing), so the episodes' own streams are those of a fixed config.
        let seeds: Vec<u64> = (0..b).map(|_| self.state.rng.next_u64()).collect();
        let variants = &self.variants;
        self.batch.reset(seeds.iter().enumerate().map(|(i, &s)| {
            let params = variants[i % nv].sample(&mut rng::derive(s, Purpose::Domain, 0, 0));
            (params, rng::derive(s, Purpose::Train, 0, 0))
        }))?;
        self.hidden.set_shape(b, self.hidden_params.len());
        for (e, env) in self.batch.envs.iter().enumerate() {
            self.hidden_params
                .write(&env.params(), self.hidden.row_mut(e));
        }
        let probe_steps =
            self.batch
                .collect_probes(&self.agent, self.config.agent.probe_policy, &mut self.cache);
        match self.agent.flap() {
            // FLAP trains each variant's own output layer (no adapter pass: its adapter, a
            // deterministic set encoder, draws nothing, so skipping it moves no draw).
            Some(flap) => flap.write_heads(&self.episode_variant, &mut self.batch.z),
            None => self.batch.encode_sampled(&self.agent, &mut self.cache),
        }
        if self.algorithm.reads_transitions() {
            // Kept from update to update: cleared, not reallocated.
            let h = self.batch.history.get_or_insert_with(Vec::new);
            h.resize_with(b, Vec::new);
            h.iter_mut().for_each(Vec::clear);
        }
        let per_task = self.config.train.episodes_per_task;
        self.batch.rl2_sequence = Rl2Sequence::of_trials(per_task);
        let steps = self
            .batch
            .run(&self.agent, &mut self.cache, ActionMode::Sample, true);
        Ok(probe_steps + steps)
    }

    /// Wall seconds of training so far, earlier sessions of a resumed run included.
    pub fn wall_s(&self) -> f64 {
        self.timings.wall_s + self.started.map_or(0.0, |t| t.elapsed().as_secs_f64())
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
            .resize(self.state.history.len(), f64::NAN);
        self.started = Some(Instant::now());
    }

    /// Every update so far (the rows of `train.csv`).
    pub fn history(&self) -> &[UpdateRecord] {
        &self.state.history
    }

    /// Continue a run from its checkpointed networks (by name) and state; the remaining
    /// updates are bit-identical to those of an uninterrupted run.
    pub fn resume(
        config: Config,
        seed: u64,
        networks: &[(String, Vec<usize>, Vec<f64>)],
        state: TrainerState,
    ) -> Result<Trainer, String> {
        if config.train.algorithm == AlgorithmKind::Sac {
            return Err(SAC_NOT_RESUMABLE.into());
        }
        let mut t = Trainer::new(config, seed);
        load_networks(&mut t, networks)?;
        moments_fit(
            "state.adam",
            Some(&t.state.adam),
            Some(&state.adam),
            "policy",
        )?;
        moments_fit(
            "state.warmup_adam",
            t.state.warmup_adam.as_ref(),
            state.warmup_adam.as_ref(),
            "context warm-up",
        )?;
        moments_fit(
            "state.adapter_adam",
            t.state.adapter_adam.as_ref(),
            state.adapter_adam.as_ref(),
            "FLAP adapter",
        )?;
        moments_fit(
            "state.value_adam",
            t.state.value_adam.as_ref(),
            state.value_adam.as_ref(),
            "PPO value head",
        )?;
        if let Some(best) = &state.best {
            if best.agent.len() != t.agent.num_params() {
                return Err(format!(
                    "best parameters: {} values for an agent of {}",
                    best.agent.len(),
                    t.agent.num_params()
                ));
            }
        }
        t.timings.update_wall_s = vec![f64::NAN; state.history.len()];
        t.state = state;
        Ok(t)
    }

    /// Greedy evaluation on every training variant when due and the batch passes the gate.
    fn maybe_evaluate(&mut self, batch_returns: &[f64]) -> Result<Option<Vec<f64>>> {
        let t = &self.config.train;
        let due = self.state.updates.is_multiple_of(t.eval_every);
        let gated = batch_returns.iter().all(|&r| r >= t.eval_gate);
        if !(due && gated) {
            return Ok(None);
        }
        self.state.evals += 1;
        let started = Instant::now();
        let means = greedy_means_adapted(
            &self.agent,
            &self.variants,
            self.config.eval.trials,
            self.seed ^ self.state.evals.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            Purpose::StopEval,
            self.config.agent.probe_policy,
            &mut self.eval_ws,
        )?;
        self.timings.eval_s += started.elapsed().as_secs_f64();
        let score = means.iter().cloned().fold(f64::INFINITY, f64::min);
        let mean = crate::stats::mean_std(&means).0;
        if self
            .state
            .best
            .as_ref()
            .is_none_or(|b| b.beaten_by(score, mean))
        {
            self.state.best = Some(Best {
                score,
                mean: Some(mean),
                agent: self.agent.flat_params(),
            });
        }
        self.state
            .record_score(score, self.config.eval.threshold, t.solve_streak);
        Ok(Some(means))
    }

    /// Train until solved or `max_episodes`. `on_update` sees the trainer and every update
    /// (progress, CSV, periodic checkpoints); an error from it stops training.
    pub fn run(
        &mut self,
        on_update: &mut dyn FnMut(&Trainer, &UpdateRecord) -> Result<()>,
    ) -> Result<TrainSummary> {
        // The clock runs from here: what the caller did since construction (writing run.json,
        // say) is not training time.
        self.started = Some(Instant::now());
        while !self.state.solved && self.state.episodes < self.config.train.max_episodes {
            let record = self.update()?;
            on_update(self, &record)?;
        }
        self.timings.wall_s = self.wall_s();
        self.started = None;
        // Keep the best parameters seen (the solving ones when solved).
        if let Some(best) = &self.state.best {
            if !self.state.solved {
                self.agent
                    .set_flat_params(&best.agent)
                    .map_err(|e| Error::Internal(format!("restoring the best parameters: {e}")))?;
            }
        }
        let finals = greedy_means_adapted(
            &self.agent,
            &self.variants,
            self.config.eval.trials,
            self.seed,
            Purpose::FinalEval,
            self.config.agent.probe_policy,
            &mut self.eval_ws,
        )?;
        let s = &self.state;
        Ok(TrainSummary {
            solved: s.solved,
            episodes: s.episodes,
            env_steps: s.env_steps,
            updates: s.updates,
            evals: s.evals,
            best_score: s.best.as_ref().map(|b| b.score),
            final_eval: self
                .variants
                .iter()
                .map(|v| v.name.clone())
                .zip(finals)
                .collect(),
            trial_episodes: self.config.train.episodes_per_task,
        })
    }
}

/// Set every network of `t` from `(name, sizes, params)`; each must be present with the shape
/// the config gives it, and nothing else may be.
fn load_networks(t: &mut Trainer, stored: &[(String, Vec<usize>, Vec<f64>)]) -> Result<(), String> {
    let mut nets: Vec<(&'static str, &mut Mlp)> = t.agent.networks_mut();
    for o in &mut t.objectives {
        nets.extend(o.networks_mut());
    }
    nets.extend(t.value.iter_mut().map(|v| ("value", v)));
    if nets.len() != stored.len() {
        let want: Vec<&str> = nets.iter().map(|(n, _)| *n).collect();
        let have: Vec<&str> = stored.iter().map(|(n, _, _)| n.as_str()).collect();
        return Err(format!(
            "networks {have:?} do not match the config's {want:?}"
        ));
    }
    for (name, net) in nets {
        load_network(name, net, stored)?;
    }
    Ok(())
}

/// Set `net` from the entry named `name` of `stored`, checking its layer sizes.
pub fn load_network(
    name: &str,
    net: &mut Mlp,
    stored: &[(String, Vec<usize>, Vec<f64>)],
) -> Result<(), String> {
    let (_, sizes, params) = stored
        .iter()
        .find(|(n, _, _)| n == name)
        .ok_or_else(|| format!("no `{name}` network"))?;
    if *sizes != net.sizes() {
        return Err(format!(
            "{name} sizes {sizes:?} do not match its config ({:?})",
            net.sizes()
        ));
    }
    net.set_flat_params(params)
        .map_err(|e| format!("{name}: {e} for sizes {sizes:?}"))
}

#[path = "trainer_maml.rs"]
mod maml;

/// Whether a checkpoint's optimiser state `have` fits the one the config builds (`want`):
/// both absent, or both present with `m` and `v` one entry per parameter. `what` names the
/// network it steps (a consonant-initial noun: "… has a {what}").
fn moments_fit(
    field: &str,
    want: Option<&Adam>,
    have: Option<&Adam>,
    what: &str,
) -> std::result::Result<(), String> {
    match (want, have) {
        (None, None) => Ok(()),
        (Some(w), Some(h)) if h.m.len() == w.m.len() && h.v.len() == w.m.len() => Ok(()),
        (Some(w), Some(h)) => Err(format!(
            "{field}: {} and {} moment entries for {} parameters",
            h.m.len(),
            h.v.len(),
            w.m.len()
        )),
        (Some(_), None) => Err(format!("{field}: missing, but the config has a {what}")),
        (None, Some(_)) => Err(format!("{field}: present, but the config has no {what}")),
    }
}

#[cfg(test)]
#[path = "trainer_tests.rs"]
pub(crate) mod tests;

#[cfg(test)]
#[path = "trainer_best_tests.rs"]
mod best_tests;
