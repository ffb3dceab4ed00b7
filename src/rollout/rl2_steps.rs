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
}

/// The running episodes' GRU states (row `j` is `active[j]`'s), and each episode's previous
/// action and reward.
#[derive(Debug, Clone, Default)]
pub(super) struct Rl2State {
    h: Mat,
    prev_action: Vec<usize>,
    prev_reward: Vec<f64>,
}

impl EpisodeBatch {
    /// RL²'s episodes proper: each from a fresh reset, its GRU state carried over from `z` (the
    /// probe's, whatever an ablation made it; in a later episode of a multi-episode trial,
    /// [`Rl2Sequence::Next`], the state the last episode ended in, which `First` and `Next`
    /// write back into `z`), one GRU step per environment step on
    /// `[s_t, onehot(a_{t−1}), r_{t−1}, reset_t]` (at `t = 0`: the probe's — or with `Next` the
    /// last episode's — last action and reward, reset 1; scaled as [`rl2::write_step_input`] says), actions from the head's logits. Needs
    /// [`EpisodeBatch::collect_probes`] and [`EpisodeBatch::encode`] first.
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
        // The state after the probe is carried across the probe → episode reset.
        self.rl2.h.copy_from(&self.z);
        let mut total = 0;
        let mut t = 0;
        while !self.active.is_empty() && !self.stopped() {
            let k = self.active.len();
            let start = if record { self.buffer.inputs.rows() } else { 0 };
            self.buffer.inputs.set_rows(start + k);
            for (j, &i) in self.active.iter().enumerate() {
                let prev = Some((self.rl2.prev_action[i], self.rl2.prev_reward[i]));
                let row = self.buffer.inputs.row_mut(start + j);
                rl2::write_step_input(kind, &self.obs[i], prev, t == 0, row);
            }
            let x = self.buffer.inputs.rows_view(start, k);
            net.step(x, self.rl2.h.rows_view(0, k), cache);
            let logits = cache.logits();
            let mut still = 0;
            for j in 0..k {
                let i = self.active[j];
                let a = choose(logits.row(j), mode, &mut self.rngs[i]);
                let step = self.envs[i].step(Act::Discrete(a));
                if record {
                    let lp = log_prob(logits.row(j), a);
                    let (ts, r) = (self.lengths[i], step.reward);
                    self.buffer.push(
                        i,
                        ts,
                        Act::Discrete(a),
                        lp,
                        r,
                        step.terminated,
                        step.truncated,
                    );
                }
                self.rl2.prev_action[i] = a;
                self.rl2.prev_reward[i] = step.reward;
                self.returns[i] += step.reward;
                self.lengths[i] += 1;
                self.obs[i] = step.obs;
                if !(step.terminated || step.truncated) {
                    // Compact the states with the active list (row `still` ≤ `j`).
                    self.rl2
                        .h
                        .row_mut(still)
                        .copy_from_slice(cache.step.h.row(j));
                    self.active[still] = i;
                    still += 1;
                } else if sequence != Rl2Sequence::Single {
                    self.z.row_mut(i).copy_from_slice(cache.step.h.row(j));
                }
            }
            self.active.truncate(still);
            total += k;
            t += 1;
        }
        total
    }
}
