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
mod tests;
