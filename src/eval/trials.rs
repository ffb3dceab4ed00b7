//! Trials: per trial one fresh probe, one encoder pass, one episode, each trial with its own
//! generator keyed by (seed, purpose, variant, trial) so comparisons are paired. No gradient is
//! computed and no parameter changes (`agent` is borrowed immutably throughout). A learned
//! probe policy samples its probe actions with the trial's own generator, so its trials are
//! as reproducible and as paired as the random probe's.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::agent::{ActionMode, Agent, AgentCache};
use crate::config::{ProbePolicy, ResolvedVariant};
use crate::env::{EnvParams, ParamError};
use crate::error::Error;
use crate::nn::Mat;
use crate::rng::{self, Purpose};
use crate::rollout::{EpisodeBatch, Rl2Sequence};
use crate::stats::mean_std;

use super::ContextMode;
use rand_distr::{Distribution, StandardNormal};

/// Reusable buffers for evaluations.
#[derive(Debug, Clone, Default)]
pub struct EvalWorkspace {
    pub(super) batch: EpisodeBatch,
    donor: EpisodeBatch,
    pub(super) cache: AgentCache,
}

impl EvalWorkspace {
    pub fn new(agent: &Agent) -> EvalWorkspace {
        EvalWorkspace {
            cache: agent.new_cache(),
            ..Default::default()
        }
    }

    /// RL² (`train.episodes_per_task`): every trial [`greedy_means`] runs is `k` episodes of
    /// its task, the GRU's state carried across them, scored by its mean return per episode
    /// ([`Rl2Sequence::Joined`]); 1: one episode (the default). Other agents run one episode
    /// whatever `k` is (only RL² carries anything across episodes).
    pub fn join_episodes(&mut self, k: usize) {
        self.batch.rl2_sequence = Rl2Sequence::of_trials(k);
    }

    /// Contexts of the last [`run_trials`] call, `(trials, latent_dim)`: the ones each
    /// episode ended with (with re-encoding, its last re-encoded `z`).
    pub fn contexts(&self) -> &crate::nn::Mat {
        &self.batch.z
    }
}

/// Where a trial set's episodes come from and how they are keyed.
#[derive(Debug, Clone, Copy)]
pub struct TrialSpec<'a> {
    pub variant: &'a ResolvedVariant,
    /// Stream key of the variant (see [`rng::name_key`]): the same variant gets the same
    /// trials whatever else is evaluated, and across context modes (paired comparisons).
    pub key: u64,
    pub trials: usize,
    pub seed: u64,
    pub purpose: Purpose,
    pub mode: ActionMode,
    pub probe_policy: ProbePolicy,
    /// Probes per trial ([`EvalSettings::shots`]).
    pub shots: usize,
    /// Steps between online re-encodings of a learned context ([`EvalSettings::reencode_every`]).
    pub reencode_every: usize,
    /// [`EvalSettings::stop`]: raised, the trials stop at their next step and return
    /// [`Error::Interrupted`].
    pub stop: Option<&'static AtomicBool>,
}

/// Returns of `spec.trials` episodes; `donor` is the variant whose probes feed the encoder in
/// [`ContextMode::Mismatched`].
pub fn run_trials(
    agent: &Agent,
    spec: &TrialSpec,
    context: ContextMode,
    donor: Option<(&ResolvedVariant, u64)>,
    ws: &mut EvalWorkspace,
) -> Result<Vec<f64>, Error> {
    // The probe is always collected, so every mode consumes the same draws before the episode.
    probe_and_encode(
        agent,
        spec,
        spec.variant,
        spec.key,
        &mut ws.batch,
        &mut ws.cache,
    )?;
    match context {
        ContextMode::Learned => {}
        ContextMode::Zero => ws.batch.z.fill(0.0),
        ContextMode::Random => {
            for i in 0..spec.trials {
                let mut r = rng::derive(spec.seed, Purpose::Ablation, spec.key, i as u64);
                for v in ws.batch.z.row_mut(i) {
                    *v = StandardNormal.sample(&mut r);
                }
            }
        }
        ContextMode::Mismatched => {
            // `evaluate` refuses a mismatched context without a donor; a caller of this
            // function that passes none gets the variant's own probes, i.e. `Learned`.
            let (variant, key) = donor.unwrap_or((spec.variant, spec.key));
            probe_and_encode(agent, spec, variant, key, &mut ws.donor, &mut ws.cache)?;
            ws.batch.z.copy_from(&ws.donor.z);
        }
    }
    // Only the learned context is re-encoded: an ablated one stays what the ablation made it.
    let every = match context {
        ContextMode::Learned => spec.reencode_every,
        _ => 0,
    };
    ws.batch.stop = spec.stop;
    ws.batch
        .run_reencoding(agent, &mut ws.cache, spec.mode, false, every);
    ws.batch.stop = None;
    if spec.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
        return Err(Error::Interrupted { resume: None });
    }
    Ok(ws.batch.returns.clone())
}

/// Trial `i` of `variant`: its parameters (drawn from a stream of their own when the variant is
/// ranged) and its generator, both keyed by `(seed, purpose, key, i)`.
fn trial(
    variant: &ResolvedVariant,
    seed: u64,
    purpose: Purpose,
    key: u64,
    i: usize,
) -> (EnvParams, crate::rng::Rng) {
    let domain = ((purpose as u64) << 32) | i as u64;
    let params = variant.sample(&mut rng::derive(seed, Purpose::Domain, key, domain));
    (params, rng::derive(seed, purpose, key, i as u64))
}

/// Start `spec.trials` trials of `params` in `batch`, trial `i` drawing from the stream
/// `(spec.seed, spec.purpose, key, i)`: reset, probe, and one encoder pass for their contexts.
pub(super) fn probe_and_encode(
    agent: &Agent,
    spec: &TrialSpec,
    variant: &ResolvedVariant,
    key: u64,
    batch: &mut EpisodeBatch,
    cache: &mut AgentCache,
) -> Result<(), ParamError> {
    batch.reset((0..spec.trials).map(|i| trial(variant, spec.seed, spec.purpose, key, i)))?;
    batch.collect_probes(agent, spec.probe_policy, cache);
    if spec.shots <= 1 {
        batch.encode(agent, cache);
        return Ok(());
    }
    // The first probe draws from the trial's generator, shot k > 0 from a stream of its own:
    // the episode's draws are the same whatever N is, so the points of a shots curve are
    // paired and differ only in the context.
    let (n, w) = (batch.features.rows(), batch.features.cols());
    let join = agent.any_length();
    let mut joined = Mat::zeros(n, if join { w * spec.shots } else { 0 });
    let mut mean_z = Mat::zeros(n, agent.latent_dim());
    let trial_rngs = batch.rngs.clone();
    for k in 0..spec.shots {
        if k > 0 {
            for (i, r) in batch.rngs.iter_mut().enumerate() {
                *r = shot_stream(spec.seed, spec.purpose, key, i, k);
            }
            batch.collect_probes(agent, spec.probe_policy, cache);
        }
        if join {
            for r in 0..n {
                joined.row_mut(r)[k * w..(k + 1) * w].copy_from_slice(batch.features.row(r));
            }
        } else {
            batch.encode(agent, cache);
            for (m, z) in mean_z.as_mut_slice().iter_mut().zip(batch.z.as_slice()) {
                *m += z / spec.shots as f64;
            }
        }
    }
    batch.rngs = trial_rngs;
    if join {
        batch.features = joined;
        batch.encode(agent, cache);
    } else {
        batch.z.copy_from(&mean_z);
    }
    Ok(())
}

/// The generator of probe `k > 0` of trial `i` in an N-shot evaluation.
fn shot_stream(seed: u64, purpose: Purpose, key: u64, i: usize, k: usize) -> crate::rng::Rng {
    rng::derive(
        seed,
        Purpose::Shot,
        key,
        ((purpose as u64) << 40) | ((i as u64) << 8) | k as u64,
    )
}

/// Mean greedy return of each variant, learned context. All variants' trials run as one
/// lockstep batch (bigger matrices per step); each trial keeps its own generator, so the
/// returns equal those of [`run_trials`] per variant.
pub fn greedy_means(
    agent: &Agent,
    variants: &[ResolvedVariant],
    trials: usize,
    seed: u64,
    purpose: Purpose,
    probe_policy: ProbePolicy,
    ws: &mut EvalWorkspace,
) -> Result<Vec<f64>, ParamError> {
    let episodes = variants.iter().flat_map(|v| {
        let key = rng::name_key(&v.name);
        (0..trials).map(move |i| trial(v, seed, purpose, key, i))
    });
    ws.batch.reset(episodes)?;
    ws.batch.collect_probes(agent, probe_policy, &mut ws.cache);
    ws.batch.encode(agent, &mut ws.cache);
    ws.batch
        .run(agent, &mut ws.cache, ActionMode::Greedy, false);
    Ok(ws
        .batch
        .returns
        .chunks(trials.max(1))
        .map(|r| mean_std(r).0)
        .collect())
}

/// Settings shared by every trial set of one `eval`/`ablate` invocation.
#[derive(Debug, Clone, Copy)]
pub struct EvalSettings {
    pub trials: usize,
    pub seed: u64,
    pub mode: ActionMode,
    pub probe_policy: ProbePolicy,
    /// Probes per trial the context is built from (N-shot): joined into one set or sequence
    /// for the set, PEARL and GRU encoders, the mean of the per-probe contexts for the flat MLP.
    pub shots: usize,
    /// Re-encode the learned context every this many steps of an episode from the episode's
    /// own most recent `probe_steps` transitions (0: never; `agent.reencode_every`, or
    /// `--reencode-every`). The ablated contexts (random, zero, mismatched) stay fixed.
    pub reencode_every: usize,
    /// Set (by the CLI's signal handler) to stop the evaluation: checked before every batch
    /// of trials (a variant's, a sweep cell's) and at every lockstep step of one, which then
    /// returns [`Error::Interrupted`].
    pub stop: Option<&'static AtomicBool>,
}

impl EvalSettings {
    /// [`Error::Interrupted`] once [`EvalSettings::stop`] is set.
    pub fn check_stop(&self) -> Result<(), Error> {
        match self.stop {
            Some(stop) if stop.load(Ordering::SeqCst) => Err(Error::Interrupted { resume: None }),
            _ => Ok(()),
        }
    }

    pub fn spec<'a>(&self, v: &'a ResolvedVariant) -> TrialSpec<'a> {
        TrialSpec {
            variant: v,
            key: rng::name_key(&v.name),
            trials: self.trials,
            seed: self.seed,
            purpose: Purpose::Eval,
            mode: self.mode,
            probe_policy: self.probe_policy,
            shots: self.shots,
            reencode_every: self.reencode_every,
            stop: self.stop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::Agent;
    use crate::config::Config;
    use crate::rng::{self, Purpose};

    #[test]
    fn batched_greedy_means_equal_per_variant_trials() {
        let config = Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.05}},
                                   {"name": "b", "params": {"length": 0.9}}],
                "agent": {"encoder_hidden": [8], "policy_hidden": [8]}}"#,
        );
        let mut config = config.unwrap();
        config.train.policy_head_init = 1.0;
        let agent = Agent::new(&config, 0);
        let vs = config.variants(true, false);
        let mut ws = EvalWorkspace::new(&agent);
        let batched = greedy_means(
            &agent,
            &vs,
            7,
            3,
            Purpose::Eval,
            ProbePolicy::Random,
            &mut ws,
        )
        .unwrap();
        for (v, m) in vs.iter().zip(&batched) {
            let spec = TrialSpec {
                variant: v,
                key: rng::name_key(&v.name),
                trials: 7,
                seed: 3,
                purpose: Purpose::Eval,
                mode: ActionMode::Greedy,
                probe_policy: ProbePolicy::Random,
                shots: 1,
                reencode_every: 0,
                stop: None,
            };
            let r = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
            assert_eq!(mean_std(&r).0, *m);
        }
    }

    /// Zero and random contexts replace z, random ones seeded per trial.
    #[test]
    fn ablation_modes_share_trials_and_differ_only_in_context() {
        let config = Config::from_json(
            r#"{"train_variants": [{"name": "a"}], "agent": {"encoder_hidden": [8], "policy_hidden": [8]}}"#,
        )
        .unwrap();
        let mut config = config;
        config.train.policy_head_init = 1.0;
        let agent = Agent::new(&config, 0);
        let v = &config.variants(true, false)[0];
        let spec = TrialSpec {
            variant: v,
            key: rng::name_key(&v.name),
            trials: 4,
            seed: 1,
            purpose: Purpose::Eval,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: None,
        };
        let mut ws = EvalWorkspace::new(&agent);
        run_trials(&agent, &spec, ContextMode::Zero, None, &mut ws).unwrap();
        assert!(ws.contexts().as_slice().iter().all(|&z| z == 0.0));
        run_trials(&agent, &spec, ContextMode::Random, None, &mut ws).unwrap();
        let random = ws.contexts().clone();
        let norm: f64 = random.as_slice().iter().map(|z| z * z).sum::<f64>() / 4.0;
        assert!(
            norm > 1.0,
            "N(0, I) draws in 8 dims have squared norm ≈ 8, got {norm}"
        );
        run_trials(&agent, &spec, ContextMode::Random, None, &mut ws).unwrap();
        assert_eq!(
            &random,
            ws.contexts(),
            "random contexts are seeded per trial"
        );
    }

    /// N-shot with the flat MLP: the context is the mean of the N probes' contexts, the
    /// probes drawn one after another from the trial's own generator; with a set encoder the
    /// N probes are one input row.
    #[test]
    fn shots_average_flat_contexts_and_join_set_probes() {
        for encoder in ["flat", "set"] {
            let mut config = Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a"}}],
                    "agent": {{"encoder": "{encoder}", "encoder_hidden": [8], "policy_hidden": [8]}}}}"#
            ))
            .unwrap();
            config.train.policy_head_init = 1.0;
            let agent = Agent::new(&config, 0);
            let v = &config.variants(true, false)[0];
            let spec = |shots| TrialSpec {
                variant: v,
                key: rng::name_key(&v.name),
                trials: 3,
                seed: 1,
                purpose: Purpose::Eval,
                mode: ActionMode::Greedy,
                probe_policy: ProbePolicy::Random,
                shots,
                reencode_every: 0,
                stop: None,
            };
            let mut ws = EvalWorkspace::new(&agent);
            probe_and_encode(
                &agent,
                &spec(3),
                v,
                spec(3).key,
                &mut ws.batch,
                &mut ws.cache,
            )
            .unwrap();
            let three = ws.batch.z.clone();
            // By hand: the first probe from the trials' generators, the others from the shots'.
            let b = &mut ws.batch;
            let key = spec(1).key;
            b.reset((0..3).map(|i| trial(v, 1, Purpose::Eval, key, i)))
                .unwrap();
            let mut rows = vec![Vec::new(); 3];
            let mut zs = Vec::new();
            for k in 0..3 {
                if k > 0 {
                    for (i, r) in b.rngs.iter_mut().enumerate() {
                        *r = shot_stream(1, Purpose::Eval, key, i, k);
                    }
                }
                b.collect_probes(&agent, ProbePolicy::Random, &mut ws.cache);
                for (r, row) in rows.iter_mut().enumerate() {
                    row.extend_from_slice(b.features.row(r));
                }
                b.encode(&agent, &mut ws.cache);
                zs.push(b.z.clone());
            }
            let want = if encoder == "flat" {
                let mut m = zs[0].clone();
                for (k, x) in m.as_mut_slice().iter_mut().enumerate() {
                    *x = (zs[0].as_slice()[k] + zs[1].as_slice()[k] + zs[2].as_slice()[k]) / 3.0;
                }
                m
            } else {
                let w = rows[0].len();
                b.features = Mat::from_rows(3, w, rows.concat());
                b.encode(&agent, &mut ws.cache);
                b.z.clone()
            };
            for (a, w) in three.as_slice().iter().zip(want.as_slice()) {
                assert!((a - w).abs() < 1e-12, "{encoder}: {a} vs {w}");
            }
            assert_ne!(three, zs[0], "{encoder}: three shots differ from one");
        }
    }

    /// Shots are paired: with the context taken away (zero), 1 and 4 shots give the same
    /// episodes, because only the first probe draws from the trial's generator.
    #[test]
    fn more_shots_leave_the_episodes_draws_alone() {
        let mut config = Config::from_json(
            r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder": "set", "encoder_hidden": [8], "policy_hidden": [8]}}"#,
        )
        .unwrap();
        config.train.policy_head_init = 1.0;
        let agent = Agent::new(&config, 0);
        let v = &config.variants(true, false)[0];
        let spec = |shots| TrialSpec {
            variant: v,
            key: rng::name_key(&v.name),
            trials: 6,
            seed: 4,
            purpose: Purpose::Eval,
            mode: ActionMode::Sample,
            probe_policy: ProbePolicy::Random,
            shots,
            reencode_every: 0,
            stop: None,
        };
        let mut ws = EvalWorkspace::new(&agent);
        let one = run_trials(&agent, &spec(1), ContextMode::Zero, None, &mut ws).unwrap();
        let four = run_trials(&agent, &spec(4), ContextMode::Zero, None, &mut ws).unwrap();
        assert_eq!(one, four);
    }
}
