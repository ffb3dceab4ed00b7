//! Multi-episode evaluation (`metarl adapt episodes`, VariBAD's and RL²'s protocol): each
//! trial is `K` consecutive episodes in the same task, and before every episode after the
//! first the learned context is rebuilt from everything the trial has seen so far — its
//! probe(s) and every earlier episode — with no gradient update.
//!
//! "Everything seen", per encoder:
//! - one that reads any number of transitions (set, PEARL, GRU) reads the probe's transitions
//!   followed by every earlier episode's, oldest first, each in the probe's layout (a PEARL
//!   posterior's mean: its product of Gaussians narrows with the evidence);
//! - the flat MLP, whose input is one probe wide, gets the mean of its contexts over the probe
//!   and every whole `probe_steps` window of the earlier episodes (consecutive, not
//!   overlapping; an episode's tail shorter than a window is left out) — as N-shot averages
//!   its probes' contexts;
//! - RL² carries its GRU state on: episode `k + 1` starts from the state episode `k` ended
//!   in, its first input holding episode `k`'s last action and reward (and the reset flag),
//!   as in RL²'s trials of several episodes.
//!
//! With [`Posterior::Sample`] (PEARL's evaluation, a PEARL encoder only) every episode, the
//! first included, acts with a sample `z ~ q(z | everything seen so far)` instead of the
//! posterior's mean: posterior sampling, which explores while the posterior is wide. The
//! noise comes from a stream of its own per trial (`Purpose::Posterior`, keyed by variant and
//! trial), so the trials' tasks and draws are those of the mean's.
//!
//! The oracle's and a context-free agent's `z` stay what they are, so their returns per
//! episode index are the bounds on the same trials. Episode `k + 1` of a trial resets from the
//! trial's own generator where episode `k` left it: episode 1 is exactly the one-episode
//! evaluation's trial, and every agent sees the same tasks.

use super::trials::{probe_and_encode, EvalWorkspace, TrialSpec};
use crate::agent::Agent;
use crate::config::ContextKind;
use crate::error::Error;
use crate::nn::Mat;
use crate::rng::{self, Purpose, Rng};
use crate::rollout::Rl2Sequence;
use rand_distr::{Distribution, StandardNormal};

/// Which `z` a PEARL posterior gives an episode of a multi-episode trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Posterior {
    /// Its mean (every other encoder's only `z`).
    #[default]
    Mean,
    /// A sample, drawn afresh before every episode (PEARL's posterior sampling).
    Sample,
}

impl Posterior {
    pub fn as_str(self) -> &'static str {
        match self {
            Posterior::Mean => "mean",
            Posterior::Sample => "sample",
        }
    }

    /// Sampling acts on the evidence of earlier episodes: only an episodes curve takes it.
    pub fn check_axis(self, axis: super::CurveAxis) -> crate::error::Result<()> {
        if self == Posterior::Sample && axis != super::CurveAxis::Episodes {
            return Err(Error::Usage(format!(
                "--posterior sample: posterior sampling acts on the evidence of earlier \
                 episodes; a {} curve scores one episode (use `metarl adapt episodes \
                 --posterior sample`)",
                axis.as_str()
            )));
        }
        Ok(())
    }

    /// Why `agent` cannot take this, if it cannot: sampling needs a posterior.
    pub fn unsupported(self, agent: &Agent) -> Option<String> {
        (self == Posterior::Sample && !agent.is_probabilistic()).then(|| {
            "--posterior sample: posterior sampling needs a PEARL encoder's posterior \
             (agent.encoder \"pearl\" on a learned context); this run's z has none: use \
             --posterior mean"
                .to_string()
        })
    }
}

/// Most episodes per trial `adapt episodes` accepts.
pub const MAX_EPISODES: usize = 32;

/// Most transitions a variant's trials may keep as evidence (`trials × (K − 1) × the longest
/// episode`): a few hundred megabytes.
pub const MAX_KEPT_TRANSITIONS: usize = 2_000_000;

/// Refuses a curve whose evidence would not fit ([`MAX_KEPT_TRANSITIONS`]).
pub fn history_budget(trials: usize, episodes: usize, longest: usize) -> crate::error::Result<()> {
    let n = trials
        .saturating_mul(episodes.saturating_sub(1))
        .saturating_mul(longest);
    if n > MAX_KEPT_TRANSITIONS {
        return Err(Error::Usage(format!(
            "{trials} trials × {} earlier episodes × up to {longest} steps = {n} transitions \
             to keep per variant, more than {MAX_KEPT_TRANSITIONS}: lower --trials or the \
             episodes",
            episodes.saturating_sub(1)
        )));
    }
    Ok(())
}

/// The settings an episodes curve refuses: re-encoding within an episode (another protocol).
pub fn check_settings(settings: &super::EvalSettings) -> crate::error::Result<()> {
    if settings.reencode_every > 0 {
        return Err(Error::Usage(format!(
            "--reencode-every {}: an episodes curve rebuilds the context between episodes, \
             from everything seen; re-encoding within one is another protocol (pass \
             --reencode-every 0)",
            settings.reencode_every
        )));
    }
    Ok(())
}

/// Returns of `episodes` consecutive episodes of each of `spec.trials` trials, indexed
/// `[episode][trial]`, the learned context rebuilt before each episode from everything seen
/// (module docs), its mean or a sample as `posterior` says. `spec.reencode_every` must be 0
/// (re-encoding within an episode is another protocol); MAML has no such context (see
/// [`super::CurveAxis::unsupported`]).
pub fn run_episodes(
    agent: &Agent,
    spec: &TrialSpec,
    episodes: usize,
    posterior: Posterior,
    ws: &mut EvalWorkspace,
) -> Result<Vec<Vec<f64>>, Error> {
    assert_eq!(
        spec.reencode_every, 0,
        "no re-encoding within a multi-episode trial"
    );
    assert!(
        agent.adaptation().is_none(),
        "MAML adapts by gradient steps"
    );
    if let Some(why) = posterior.unsupported(agent) {
        return Err(Error::Usage(why));
    }
    probe_and_encode(
        agent,
        spec,
        spec.variant,
        spec.key,
        &mut ws.batch,
        &mut ws.cache,
    )?;
    let n = spec.trials;
    let rl2 = agent.rl2().is_some();
    let mut seen = if rl2 {
        Evidence::Fixed
    } else {
        Evidence::start(agent, ws, spec.shots)
    };
    // Only evidence that is read is kept (not an oracle's, a context-free agent's or RL²'s).
    let keep = !matches!(seen, Evidence::Fixed);
    let mut draws: Option<Vec<Rng>> = (posterior == Posterior::Sample).then(|| {
        (0..n)
            .map(|i| rng::derive(spec.seed, Purpose::Posterior, spec.key, i as u64))
            .collect()
    });
    // Restored after: a workspace set to joined trials stays so for its owner.
    let sequence = ws.batch.rl2_sequence;
    ws.batch.history = keep.then(|| vec![Vec::new(); n]);
    let mut out = Vec::with_capacity(episodes);
    let result = (|| {
        for e in 0..episodes {
            if e > 0 || draws.is_some() {
                seen.encode(agent, ws, draws.as_deref_mut());
            }
            ws.batch.rl2_sequence = match (rl2, e) {
                (false, _) => Rl2Sequence::Single,
                (true, 0) => Rl2Sequence::First,
                (true, _) => Rl2Sequence::Next,
            };
            ws.batch.stop = spec.stop;
            ws.batch.run(agent, &mut ws.cache, spec.mode, false);
            let stopped = ws.batch.stopped();
            ws.batch.stop = None;
            if stopped {
                return Err(Error::Interrupted { resume: None });
            }
            out.push(ws.batch.returns.clone());
            if let (true, Some(history)) = (e + 1 < episodes, ws.batch.history.as_mut()) {
                seen.extend(agent, history, &mut ws.cache);
                history.iter_mut().for_each(Vec::clear);
            }
        }
        Ok(())
    })();
    // The workspace goes back to how it was whatever happened.
    ws.batch.history = None;
    ws.batch.rl2_sequence = sequence;
    result.map(|()| out)
}

/// What a trial has seen, in the form its encoder reads it.
enum Evidence {
    /// The context does not come from transitions (oracle, context-free), or RL² carries it
    /// in its GRU state: nothing to keep.
    Fixed,
    /// Per trial, every transition so far in the probe's layout (encoders of any length).
    Joined(Vec<Vec<f64>>),
    /// Per trial, the sum of its windows' contexts and how many there are (the flat MLP).
    Windows { sums: Mat, counts: Vec<usize> },
}

impl Evidence {
    /// The evidence after the probe(s), whose context `ws.batch.z` already holds.
    fn start(agent: &Agent, ws: &EvalWorkspace, shots: usize) -> Evidence {
        let b = &ws.batch;
        if agent.context() != ContextKind::Learned {
            return Evidence::Fixed;
        }
        if agent.any_length() {
            // With N shots `features` holds the N probes joined (`probe_and_encode`).
            let rows = (0..b.z.rows()).map(|i| b.features.row(i).to_vec());
            return Evidence::Joined(rows.collect());
        }
        // The flat MLP's z after N shots is the mean of N probes' contexts.
        let mut sums = b.z.clone();
        sums.as_mut_slice()
            .iter_mut()
            .for_each(|v| *v *= shots as f64);
        Evidence::Windows {
            sums,
            counts: vec![shots.max(1); b.z.rows()],
        }
    }

    /// Add every trial's transitions of the episode just run.
    fn extend(
        &mut self,
        agent: &Agent,
        history: &[Vec<crate::data::Transition>],
        cache: &mut crate::agent::AgentCache,
    ) {
        let layout = agent.probe_layout();
        let kind = agent.kind();
        match self {
            Evidence::Fixed => {}
            Evidence::Joined(rows) => {
                let layout = layout.expect("a learned context reads probe features");
                let per = layout.per_step(kind);
                for (row, episode) in rows.iter_mut().zip(history) {
                    let start = row.len();
                    row.resize(start + episode.len() * per, 0.0);
                    for (t, chunk) in episode.iter().zip(row[start..].chunks_exact_mut(per)) {
                        t.write_features(kind, layout, chunk);
                    }
                }
            }
            Evidence::Windows { sums, counts } => {
                let layout = layout.expect("a learned context reads probe features");
                let (steps, per) = (agent.probe_steps(), layout.per_step(kind));
                let owners: Vec<usize> = history
                    .iter()
                    .enumerate()
                    .flat_map(|(i, ep)| std::iter::repeat_n(i, ep.len() / steps))
                    .collect();
                if owners.is_empty() {
                    return;
                }
                let mut inputs = Mat::zeros(owners.len(), steps * per);
                let windows = history.iter().flat_map(|ep| ep.chunks_exact(steps));
                for (r, window) in windows.enumerate() {
                    for (t, chunk) in window.iter().zip(inputs.row_mut(r).chunks_exact_mut(per)) {
                        t.write_features(kind, layout, chunk);
                    }
                }
                let z = agent.encode(&inputs, None, &mut cache.encoder);
                for (r, &i) in owners.iter().enumerate() {
                    for (s, v) in sums.row_mut(i).iter_mut().zip(z.row(r)) {
                        *s += v;
                    }
                    counts[i] += 1;
                }
            }
        }
    }

    /// `ws.batch.z` from the evidence so far: the posterior's mean, or with `draws` (one
    /// stream per trial) a sample of it.
    fn encode(&self, agent: &Agent, ws: &mut EvalWorkspace, mut draws: Option<&mut [Rng]>) {
        match self {
            Evidence::Fixed => {}
            Evidence::Joined(rows) => {
                let mut one = Mat::zeros(1, 0);
                let mut noise = Mat::zeros(1, agent.latent_dim());
                for (i, row) in rows.iter().enumerate() {
                    one.set_shape(1, row.len());
                    one.row_mut(0).copy_from_slice(row);
                    let eps = draws.as_deref_mut().map(|d| {
                        for v in noise.as_mut_slice() {
                            *v = StandardNormal.sample(&mut d[i]);
                        }
                        &noise
                    });
                    let z = agent.encode(&one, eps, &mut ws.cache.encoder);
                    ws.batch.z.row_mut(i).copy_from_slice(z.row(0));
                }
            }
            Evidence::Windows { sums, counts } => {
                for (i, &c) in counts.iter().enumerate() {
                    for (z, s) in ws.batch.z.row_mut(i).iter_mut().zip(sums.row(i)) {
                        *z = s / c as f64;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::ActionMode;
    use crate::config::{Config, ProbePolicy, ResolvedVariant};
    use crate::data::ProbeLayout;
    use crate::eval::{run_trials, ContextMode, EvalSettings};

    fn agent(extra: &str) -> (Agent, Vec<ResolvedVariant>) {
        let mut config = Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.5}}}}],
                "agent": {{"encoder_hidden": [8], "policy_hidden": [8]{extra}}}}}"#
        ))
        .unwrap();
        config.train.policy_head_init = 1.0;
        (Agent::new(&config, 0), config.variants(true, false))
    }

    fn settings(shots: usize) -> EvalSettings {
        EvalSettings {
            trials: 3,
            seed: 5,
            mode: ActionMode::Sample,
            probe_policy: ProbePolicy::Random,
            shots,
            reencode_every: 0,
            stop: None,
        }
    }

    /// Episode 1 of a multi-episode trial is the one-episode evaluation's trial, bit for bit,
    /// for every kind of context.
    #[test]
    fn the_first_episode_is_the_one_episode_trial() {
        for extra in [
            r#", "encoder": "set""#,
            r#", "encoder": "flat""#,
            r#", "encoder": "gru""#,
            r#", "encoder": "pearl""#,
            r#", "context": "none""#,
            r#", "context": "oracle""#,
        ] {
            let (agent, vs) = agent(extra);
            for shots in [1, 2] {
                let s = settings(shots);
                let spec = s.spec(&vs[1]);
                let mut ws = EvalWorkspace::new(&agent);
                let seq = run_episodes(&agent, &spec, 3, Posterior::Mean, &mut ws).unwrap();
                assert_eq!(seq.len(), 3);
                let one = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
                assert_eq!(seq[0], one, "{extra}, {shots} shots");
                assert!(ws.batch.history.is_none(), "the history is not left behind");
            }
        }
    }

    /// The context before episode 2, by hand: a set encoder's reads the probe followed by
    /// episode 1's transitions; a flat encoder's is the mean over the probe's context and
    /// episode 1's whole windows; a context-free agent's stays 0. Episode 2 then runs on it.
    #[test]
    fn the_second_episode_acts_on_everything_seen() {
        for encoder in ["set", "flat"] {
            let (agent, vs) = agent(&format!(r#", "encoder": "{encoder}""#));
            let s = settings(1);
            let spec = s.spec(&vs[0]);
            let mut ws = EvalWorkspace::new(&agent);
            // Episode 1 by hand, keeping its transitions.
            start(&agent, &spec, &mut ws);
            let (probe_z, probe_rows) = (ws.batch.z.clone(), ws.batch.features.clone());
            ws.batch.history = Some(vec![Vec::new(); 3]);
            ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
            let history = ws.batch.history.take().unwrap();
            let (kind, layout) = (agent.kind(), ProbeLayout::Plain);
            let per = layout.per_step(kind);
            let mut cache = agent.new_cache();
            let mut want = Mat::zeros(3, agent.latent_dim());
            for (i, episode) in history.iter().enumerate() {
                assert_eq!(
                    episode.len(),
                    ws.batch.lengths[i],
                    "one transition per step"
                );
                let features = |ts: &[crate::data::Transition]| {
                    let mut row = vec![0.0; ts.len() * per];
                    for (t, c) in ts.iter().zip(row.chunks_exact_mut(per)) {
                        t.write_features(kind, layout, c);
                    }
                    row
                };
                if encoder == "set" {
                    let mut row = probe_rows.row(i).to_vec();
                    row.extend(features(episode));
                    let one = Mat::from_rows(1, row.len(), row);
                    want.row_mut(i)
                        .copy_from_slice(agent.encode(&one, None, &mut cache.encoder).row(0));
                } else {
                    let steps = agent.probe_steps();
                    let mut sum = probe_z.row(i).to_vec();
                    let windows = episode.chunks_exact(steps);
                    let count = 1 + windows.len();
                    assert!(count > 1, "a random policy's episode outlasts a probe");
                    for w in windows {
                        let row = features(w);
                        let one = Mat::from_rows(1, row.len(), row);
                        let z = agent.encode(&one, None, &mut cache.encoder);
                        sum.iter_mut().zip(z.row(0)).for_each(|(s, v)| *s += v);
                    }
                    for (w, s) in want.row_mut(i).iter_mut().zip(&sum) {
                        *w = s / count as f64;
                    }
                }
            }
            // Episode 2 on that context, from where episode 1 left each generator.
            ws.batch.z.copy_from(&want);
            ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
            let by_hand = ws.batch.returns.clone();
            let mut fresh = EvalWorkspace::new(&agent);
            let seq = run_episodes(&agent, &spec, 2, Posterior::Mean, &mut fresh).unwrap();
            assert_eq!(fresh.contexts(), &want, "{encoder}: episode 2's context");
            assert_eq!(seq[1], by_hand, "{encoder}");
            assert_ne!(want, probe_z, "{encoder}: the evidence moved z");
        }
    }

    /// Posterior sampling on a PEARL encoder: episode 1 acts with `μ + σ ε` of the probe's
    /// posterior, `ε` from the trial's own `Purpose::Posterior` stream (its first draw), not
    /// with the mean; the trials' tasks (probes) are the mean's; a second sampled run gives the
    /// same bits; an encoder without a posterior is refused.
    #[test]
    fn sampling_acts_with_a_draw_of_the_posterior_on_the_means_tasks() {
        let (set, _) = agent(r#", "encoder": "set""#);
        let (agent, vs) = agent(r#", "encoder": "pearl""#);
        let s = settings(1);
        let spec = s.spec(&vs[1]);
        let mut ws = EvalWorkspace::new(&agent);
        start(&agent, &spec, &mut ws);
        let (mean_z, probes) = (ws.batch.z.clone(), ws.batch.features.clone());
        let l = agent.latent_dim();
        let mut noise = Mat::zeros(3, l);
        for i in 0..3 {
            let mut r = rng::derive(spec.seed, Purpose::Posterior, spec.key, i as u64);
            for v in noise.row_mut(i) {
                *v = StandardNormal.sample(&mut r);
            }
        }
        let mut cache = agent.new_cache();
        let want = agent
            .encode(&probes, Some(&noise), &mut cache.encoder)
            .clone();
        assert_ne!(want, mean_z, "a sample is not the mean");
        ws.batch.z.copy_from(&want);
        ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
        let by_hand = ws.batch.returns.clone();

        let mut fresh = EvalWorkspace::new(&agent);
        let seq = run_episodes(&agent, &spec, 1, Posterior::Sample, &mut fresh).unwrap();
        assert_eq!(fresh.batch.features, probes, "the mean's tasks");
        assert_eq!(
            fresh.contexts(),
            &want,
            "episode 1's z: the probe's posterior, sampled"
        );
        assert_eq!(seq[0], by_hand);
        let again = run_episodes(&agent, &spec, 3, Posterior::Sample, &mut fresh).unwrap();
        assert_eq!(again[0], seq[0], "the same draws");
        let mean = run_episodes(&agent, &spec, 3, Posterior::Mean, &mut fresh).unwrap();
        assert_ne!(again, mean, "samples act otherwise");

        assert!(Posterior::Sample.unsupported(&set).is_some());
        assert!(Posterior::Mean.unsupported(&set).is_none());
        assert!(Posterior::Sample.unsupported(&agent).is_none());
    }

    /// A trial set's probes and first contexts in `ws`, as `run_episodes` starts it.
    fn start(agent: &Agent, spec: &TrialSpec, ws: &mut EvalWorkspace) {
        probe_and_encode(
            agent,
            spec,
            spec.variant,
            spec.key,
            &mut ws.batch,
            &mut ws.cache,
        )
        .unwrap();
    }

    /// A small RL² on two CartPole variants, untrained.
    fn rl2_agent() -> (Agent, Vec<ResolvedVariant>) {
        let config = Config::from_json(
            r#"{"train_variants": [{"name": "a"}, {"name": "b", "params": {"masspole": 0.5}}],
                "agent": {"method": "rl2", "rl2_hidden": 6, "probe_steps": 4, "policy_hidden": [8]},
                "train": {"policy_head_init": 1.0}}"#,
        )
        .unwrap();
        (Agent::new(&config, 0), config.variants(true, false))
    }

    /// RL² carries its GRU state across a trial's episodes: episode 1 is the one-episode
    /// trial; the state it ends in is the GRU's over the probe's and episode 1's inputs (the
    /// whole sequence from h_0 = 0), and episode 2's first input holds episode 1's last action
    /// and reward, with the reset flag. Training's joined trial of two episodes is that
    /// sequence in one run.
    #[test]
    fn rl2_carries_its_state_into_the_next_episode() {
        let (agent, vs) = rl2_agent();
        let s = settings(1);
        let spec = s.spec(&vs[1]);
        let mut ws = EvalWorkspace::new(&agent);
        let seq = run_episodes(&agent, &spec, 2, Posterior::Mean, &mut ws).unwrap();
        assert_eq!(ws.batch.rl2_sequence, Rl2Sequence::Single, "reset after");
        let ended = ws.contexts().clone();
        let one = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
        assert_eq!(seq[0], one);
        // By hand, recording both episodes' inputs.
        let mut ws = EvalWorkspace::new(&agent);
        start(&agent, &spec, &mut ws);
        let probe_inputs = ws.batch.features.clone();
        ws.batch.rl2_sequence = Rl2Sequence::First;
        ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
        let first = ws.batch.buffer.clone();
        let carried = ws.batch.z.clone();
        ws.batch.rl2_sequence = Rl2Sequence::Next;
        ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
        assert_eq!(ws.batch.returns, seq[1], "episode 2");
        assert_eq!(ws.batch.z, ended, "the state episode 2 ended in");
        assert_ne!(ws.batch.z, carried, "episode 2 moved the state");
        let second = ws.batch.buffer.clone();
        let net = agent.rl2().unwrap();
        let w = net.input_width();
        for i in 0..spec.trials {
            let rows = first.episode_rows(i);
            let mut x = probe_inputs.row(i).to_vec();
            rows.iter()
                .for_each(|&r| x.extend_from_slice(first.inputs.row(r)));
            let whole = Mat::from_rows(1, x.len(), x);
            let h = net.encode(&whole, &mut Default::default()).clone();
            for (a, b) in h.row(0).iter().zip(carried.row(i)) {
                assert!((a - b).abs() < 1e-12, "trial {i}: {a} vs {b}");
            }
            let last = *rows.last().unwrap();
            let x0 = second.inputs.row(second.episode_rows(i)[0]);
            let (d, k) = (4, 2);
            assert_eq!(x0[d + first.actions[last]], 1.0, "trial {i}");
            assert_eq!(x0[d + 1 - first.actions[last]], 0.0);
            assert_eq!((x0[d + k], x0[w - 1]), (first.rewards[last], 1.0));
        }
        // Training's trial of two episodes in one run is the same sequence: the same inputs,
        // actions and rewards, step for step, and the mean of the two returns.
        start(&agent, &spec, &mut ws);
        ws.batch.rl2_sequence = Rl2Sequence::Joined(2);
        ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
        let joined = ws.batch.buffer.clone();
        let steps = |b: &crate::data::Buffer, i: usize| -> Vec<(Vec<f64>, usize, f64)> {
            b.episode_rows(i)
                .iter()
                .map(|&r| (b.inputs.row(r).to_vec(), b.actions[r], b.rewards[r]))
                .collect()
        };
        for (i, (r1, r2)) in seq[0].iter().zip(&seq[1]).enumerate() {
            let want = [steps(&first, i), steps(&second, i)].concat();
            assert_eq!(steps(&joined, i), want, "trial {i}");
            let mean = (r1 + r2) / 2.0;
            assert!((ws.batch.returns[i] - mean).abs() < 1e-12, "trial {i}");
        }
    }

    /// A workspace told to join two episodes (the training's evaluations under
    /// `train.episodes_per_task` 2) scores RL²'s greedy trials by the mean of the two
    /// episodes `adapt episodes` runs on them.
    #[test]
    fn joined_greedy_means_are_the_two_episodes_mean() {
        let (agent, vs) = rl2_agent();
        let s = EvalSettings {
            mode: ActionMode::Greedy,
            ..settings(1)
        };
        let mut ws = EvalWorkspace::new(&agent);
        ws.join_episodes(2);
        let means = crate::eval::greedy_means(
            &agent,
            &vs,
            s.trials,
            s.seed,
            s.spec(&vs[0]).purpose,
            s.probe_policy,
            &mut ws,
        )
        .unwrap();
        let mut one = EvalWorkspace::new(&agent);
        let single = crate::eval::greedy_means(
            &agent,
            &vs,
            s.trials,
            s.seed,
            s.spec(&vs[0]).purpose,
            s.probe_policy,
            &mut one,
        )
        .unwrap();
        assert_ne!(means, single, "the second episode counts");
        for (v, &got) in vs.iter().zip(&means) {
            let seq = run_episodes(&agent, &s.spec(v), 2, Posterior::Mean, &mut one).unwrap();
            let per_trial: Vec<f64> = (0..s.trials)
                .map(|i| (seq[0][i] + seq[1][i]) / 2.0)
                .collect();
            let want = crate::stats::mean_std(&per_trial).0;
            assert!((got - want).abs() < 1e-9, "{}: {got} vs {want}", v.name);
        }
    }

    /// A raised stop flag ends the trial set with `Interrupted` (not with partial returns),
    /// and leaves the workspace as it found it.
    #[test]
    fn a_raised_stop_interrupts_and_resets_the_workspace() {
        static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);
        let (agent, vs) = agent(r#", "encoder": "set""#);
        let s = EvalSettings {
            stop: Some(&STOP),
            ..settings(1)
        };
        let mut ws = EvalWorkspace::new(&agent);
        let out = run_episodes(&agent, &s.spec(&vs[0]), 3, Posterior::Mean, &mut ws);
        assert!(matches!(out, Err(Error::Interrupted { .. })), "{out:?}");
        assert!(ws.batch.history.is_none());
        assert_eq!(ws.batch.rl2_sequence, Rl2Sequence::Single);
    }
}
