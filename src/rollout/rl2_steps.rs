//! RL²'s episodes proper in a batch: the GRU state carried from the probe, one lockstep GRU
//! step per environment step ([`crate::agent::rl2`]).

use super::EpisodeBatch;
use crate::agent::rl2;
use crate::agent::{choose, sampler::log_prob, ActionMode, Rl2Cache, Rl2Net};
use crate::env::Act;
use crate::nn::Mat;

/// Where an RL² run's sequences start and what they leave behind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Rl2Sequence {
    /// The probe, then one episode (training and the one-episode evaluation).
    #[default]
    Single,
    /// The first episode of a multi-episode trial: as `Single`, and each episode's last GRU
    /// state is written into `z` for the next.
    First,
    /// A later episode: the GRU starts from `z` (the state the trial's last episode ended
    /// in), the previous action and reward are that episode's last, and the state it ends in
    /// is written into `z` again.
    Next,
    /// `K` episodes in one run (RL²'s training trial, `train.episodes_per_task`): when an
    /// episode ends and the trial has episodes left, its environment resets from its generator
    /// and the GRU carries on (the next input: the new state, the ended episode's last action
    /// and reward, reset 1) — the sequence `First` then `Next` give, as one. The buffer sees
    /// one episode of all the trial's steps (timesteps counted on, end flags only on the
    /// last), so returns-to-go run across the trial; `returns` is the mean per episode.
    Joined(usize),
}

impl Rl2Sequence {
    /// Runs of `k` episodes each: `Joined(k)`, or `Single` for one (or none).
    pub fn of_trials(k: usize) -> Rl2Sequence {
        match k {
            0 | 1 => Rl2Sequence::Single,
            k => Rl2Sequence::Joined(k),
        }
    }
}

/// The running episodes' GRU states (row `j` is `active[j]`'s), and each episode's previous
/// action and reward.
#[derive(Debug, Clone, Default)]
pub(super) struct Rl2State {
    h: Mat,
    prev_action: Vec<usize>,
    prev_reward: Vec<f64>,
    /// Whether each episode's next input follows a reset.
    reset: Vec<bool>,
    /// Episodes each trial has ended ([`Rl2Sequence::Joined`]).
    ended: Vec<usize>,
}

impl EpisodeBatch {
    /// RL²'s episodes proper: each from a fresh reset, its GRU state carried over from `z` (the
    /// probe's, whatever an ablation made it; in a later episode of a multi-episode trial,
    /// [`Rl2Sequence::Next`], the state the last episode ended in, which `First` and `Next`
    /// write back into `z`), one GRU step per environment step on
    /// `[s_t, onehot(a_{t−1}), r_{t−1}, reset_t]` (at `t = 0`: the probe's — or with `Next` the
    /// last episode's — last action and reward, reset 1; scaled as [`rl2::write_step_input`]
    /// says), actions from the head's logits; with [`Rl2Sequence::Joined`] the trial's
    /// episodes follow one another in the one run. Needs [`EpisodeBatch::collect_probes`] and
    /// [`EpisodeBatch::encode`] first.
    pub(super) fn run_rl2(
        &mut self,
        net: &Rl2Net,
        cache: &mut Rl2Cache,
        mode: ActionMode,
        record: bool,
    ) -> usize {
        let n = self.len();
        assert_eq!(self.z.rows(), n, "one context per episode");
        assert_eq!(
            self.z.cols(),
            net.hidden(),
            "RL²'s context is its GRU state"
        );
        assert!(self.probes.len() >= n, "RL² starts from the probes");
        let kind = self.probes[0].kind();
        self.start_episodes(net.input_width());
        let sequence = self.rl2_sequence;
        if sequence == Rl2Sequence::Next {
            assert_eq!(
                self.rl2.prev_action.len(),
                n,
                "a later episode follows an earlier one"
            );
        } else {
            self.rl2.prev_action.clear();
            self.rl2.prev_reward.clear();
            for i in 0..n {
                let (a, r) = rl2::last_probe_step(&self.probes[i]);
                self.rl2.prev_action.push(a);
                self.rl2.prev_reward.push(r);
            }
        }
        let episodes = match sequence {
            Rl2Sequence::Joined(k) => k.max(1),
            _ => 1,
        };
        self.rl2.reset.clear();
        self.rl2.reset.resize(n, true);
        self.rl2.ended.clear();
        self.rl2.ended.resize(n, 0);
        // The state after the probe is carried across the probe → episode reset.
        self.rl2.h.copy_from(&self.z);
        let mut total = 0;
        while !self.active.is_empty() && !self.stopped() {
            let k = self.active.len();
            let start = if record { self.buffer.inputs.rows() } else { 0 };
            self.buffer.inputs.set_rows(start + k);
            for (j, &i) in self.active.iter().enumerate() {
                let prev = Some((self.rl2.prev_action[i], self.rl2.prev_reward[i]));
                let row = self.buffer.inputs.row_mut(start + j);
                rl2::write_step_input(kind, &self.obs[i], prev, self.rl2.reset[i], row);
                self.rl2.reset[i] = false;
            }
            let x = self.buffer.inputs.rows_view(start, k);
            net.step(x, self.rl2.h.rows_view(0, k), cache);
            let logits = cache.logits();
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = choose(logits.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(Act::Discrete(a));
                let ended = step.terminated || step.truncated;
                // The trial goes on past this episode's end (only `Joined` has more than one).
                let more = ended && self.rl2.ended[i] + 1 < episodes;
                if record {
                    let lp = log_prob(logits.row(j), a);
                    let (ts, r) = (self.lengths[i], step.reward);
                    self.buffer.push(
                        i,
                        ts,
                        Act::Discrete(a),
                        lp,
                        r,
                        step.terminated && !more,
                        step.truncated && !more,
                    );
                }
                self.rl2.prev_action[i] = a;
                self.rl2.prev_reward[i] = step.reward;
                self.returns[i] += step.reward;
                self.lengths[i] += 1;
                self.obs[i] = step.obs;
                if more {
                    self.rl2.ended[i] += 1;
                    self.rl2.reset[i] = true;
                    self.obs[i] = self.envs[i].reset(&mut self.rngs[i]);
                }
                if !ended || more {
                    // Compact the states with the active list (row `still` ≤ `j`).
                    self.rl2
                        .h
                        .row_mut(still)
                        .copy_from_slice(cache.step.h.row(j));
                    self.active[still] = i;
                    still += 1;
                } else if !matches!(sequence, Rl2Sequence::Single | Rl2Sequence::Joined(_)) {
                    self.z.row_mut(i).copy_from_slice(cache.step.h.row(j));
                }
            }
            self.active.truncate(still);
            total += k;
        }
        if episodes > 1 {
            self.returns.iter_mut().for_each(|r| *r /= episodes as f64);
        }
        total
    }
}
