//! RL² (Duan et al. 2016), the recurrent baseline (`agent.method = "rl2"`): one GRU reads the
//! whole sequence — the probe's transitions first, then the episode proper — and a head on
//! its state gives the action logits. Its "context" is the GRU state after the probe.
//!
//! Input layout (one function, [`write_step_input`], used by the rollout and the loss alike),
//! `RL2_INPUT = 8` numbers per step:
//!
//! ```text
//! x_k = [s_k / OBS_SCALE (4), onehot(a_{k−1}) (2), r_{k−1} (1), reset_k (1)]
//! ```
//!
//! `a_{k−1}, r_{k−1}` are the previous step's action and reward in the sequence (zeros at its
//! start, `k = 0`), `reset_k` is 1 when `s_k` comes from a reset. The sequence is: the
//! `probe_steps` probe transitions (`s_k` their states, actions the random probe's, reward 1
//! — every CartPole step before termination pays 1; a reset inside the probe sets the flag),
//! then the episode proper from its own reset (flag 1, previous action the probe's last).
//! As in RL²'s auto-reset interface the state a step ends in is seen only as the next input,
//! so the outcome of the probe's *last* transition (and of a terminating one) is never seen:
//! the GRU sees `probe_steps − 1` of the probe's dynamics.
//!
//! ```text
//! h_0 = 0,  h_{k+1} = GRU(x_k, h_k)            probe: k = 0 … P−1, no loss (random actions)
//! z = h_P                                       the context (what `ablate` replaces)
//! h_{P+t+1} = GRU(x_{P+t}, h_{P+t}),  logits_t = head(h_{P+t+1})   episode: t = 0 … T−1
//! ```
//!
//! The hidden state is carried across the probe → episode reset. The loss is REINFORCE's,
//! `−Σ_t w_t log π(a_t | h_{P+t+1}) − β Σ H`, backpropagated through the *whole* sequence
//! (probe and episode, up to `probe_steps + max_steps` steps; no truncation).

use rand::Rng;

use super::policy::{NUM_ACTIONS, OBS_DIM};
use crate::data::{Buffer, Probe, OBS_SCALE};
use crate::nn::{
    policy_gradient_loss, Activation, Gru, GruCache, GruStep, Mat, MatRef, Mlp, MlpCache, Params,
    PolicyLoss,
};

/// Numbers per step of RL²'s input: state, one-hot previous action, previous reward, reset.
pub const RL2_INPUT: usize = OBS_DIM + NUM_ACTIONS + 2;

/// Every probe step's reward: CartPole pays 1 per step until it has terminated, and the probe
/// resets as soon as its episode ends.
pub const PROBE_REWARD: f64 = 1.0;

/// Step `k`'s input row: `[s / OBS_SCALE, onehot(prev action), prev reward, reset]`; `prev`
/// is `None` at the sequence's start.
pub fn write_step_input(obs: &[f64; 4], prev: Option<(usize, f64)>, reset: bool, row: &mut [f64]) {
    assert_eq!(row.len(), RL2_INPUT, "an RL² input row");
    for (k, v) in row[..OBS_DIM].iter_mut().enumerate() {
        *v = obs[k] / OBS_SCALE[k];
    }
    row[OBS_DIM..].fill(0.0);
    if let Some((a, r)) = prev {
        row[OBS_DIM + a] = 1.0;
        row[OBS_DIM + NUM_ACTIONS] = r;
    }
    row[OBS_DIM + NUM_ACTIONS + 1] = if reset { 1.0 } else { 0.0 };
}

/// The probe's `P` inputs in order, `(P · RL2_INPUT)` numbers.
pub fn write_probe_inputs(probe: &Probe, row: &mut [f64]) {
    let ts = probe.transitions();
    assert_eq!(row.len(), ts.len() * RL2_INPUT, "RL² probe inputs");
    for (k, chunk) in row.chunks_exact_mut(RL2_INPUT).enumerate() {
        let prev = (k > 0).then(|| (ts[k - 1].action.index(), PROBE_REWARD));
        write_step_input(&ts[k].state, prev, probe.starts_episode(k), chunk);
    }
}

/// The action index of the probe's last transition (the episode's first "previous action").
pub fn last_probe_action(probe: &Probe) -> usize {
    probe
        .transitions()
        .last()
        .map(|t| t.action.index())
        .expect("a probe has at least one transition")
}

/// The GRU and its head `hidden → policy_hidden… → 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct Rl2Net {
    pub gru: Gru,
    pub head: Mlp,
}

/// Forward caches and scratch of one use of an [`Rl2Net`].
#[derive(Debug, Clone, Default)]
pub struct Rl2Cache {
    /// The whole-sequence pass of the loss (or the probe's, for `z`).
    pub seq: GruCache,
    /// The rollout's one-step pass; `step.h` is the new state.
    pub step: GruStep,
    head: MlpCache,
    /// `(B, steps · RL2_INPUT)` the padded sequences of the loss.
    x: Mat,
    /// `(N, hidden)` the state each buffer row acted on, and its gradient.
    hs: Mat,
    dhs: Mat,
    /// `(steps · B, hidden)` dL/dh_t of every step, time-major.
    dsteps: Mat,
    log_probs: Mat,
    dlogits: Mat,
}

impl Rl2Cache {
    /// The logits of the last [`Rl2Net::step`].
    pub fn logits(&self) -> &Mat {
        self.head.output()
    }
}

impl Rl2Net {
    /// The GRU (`RL2_INPUT → hidden`) first, then the head, its last layer scaled by
    /// `head_init` (start near uniform).
    pub fn new<R: Rng + ?Sized>(
        hidden: usize,
        head_hidden: &[usize],
        activation: Activation,
        head_init: f64,
        rng: &mut R,
    ) -> Rl2Net {
        let gru = Gru::new(RL2_INPUT, hidden, rng);
        let sizes = [&[hidden][..], head_hidden, &[NUM_ACTIONS]].concat();
        let head = Mlp::new(&sizes, activation, head_init, rng);
        Rl2Net { gru, head }
    }

    pub fn hidden(&self) -> usize {
        self.gru.hidden()
    }

    // features (B, P·RL2_INPUT): the probes' inputs → z = h_P (B, hidden), from h_0 = 0.
    pub fn encode<'c>(&self, features: &Mat, cache: &'c mut GruCache) -> &'c Mat {
        assert_eq!(features.cols() % RL2_INPUT, 0, "whole RL² steps");
        self.gru
            .forward(features, features.cols() / RL2_INPUT, cache)
    }

    // One lockstep step: x (k, RL2_INPUT), h (k, hidden) → the new state in `cache.step.h`
    // and the logits (k, 2) in `cache.logits()`.
    pub fn step(&self, x: MatRef, h: MatRef, cache: &mut Rl2Cache) {
        let h_next = self.gru.step(x, h, &mut cache.step);
        self.head.forward(h_next.view(), &mut cache.head);
    }

    /// REINFORCE's loss of a batch, gradients *accumulated* into the GRU and head (see the
    /// module docs). `features` `(B, P·RL2_INPUT)` are the probes' inputs, `buffer.inputs`
    /// `(N, RL2_INPUT)` the episode steps' (as the rollout wrote them), `weights` `A_t / B` per
    /// row, `beta` the per-step entropy weight. Episodes shorter than the longest are padded
    /// with zero inputs after their end: a padded step only feeds later padded steps, which
    /// carry no loss, so the gradient is exact.
    pub fn loss_and_backward(
        &mut self,
        features: &Mat,
        buffer: &Buffer,
        weights: &[f64],
        beta: f64,
        cache: &mut Rl2Cache,
    ) -> PolicyLoss {
        let (b, n, hid) = (features.rows(), buffer.len(), self.hidden());
        let p = features.cols() / RL2_INPUT;
        assert_eq!(features.cols(), p * RL2_INPUT, "whole RL² probe steps");
        assert_eq!(buffer.inputs.cols(), RL2_INPUT, "RL² step inputs");
        let longest = buffer.timestep.iter().map(|&t| t + 1).max().unwrap_or(0);
        let steps = p + longest;
        // The sequences: probe, then episode step t at position P + t.
        let x = &mut cache.x;
        x.set_shape(b, steps * RL2_INPUT);
        x.fill(0.0);
        for e in 0..b {
            x.row_mut(e)[..p * RL2_INPUT].copy_from_slice(features.row(e));
        }
        for r in 0..n {
            let at = (p + buffer.timestep[r]) * RL2_INPUT;
            x.row_mut(buffer.episode[r])[at..at + RL2_INPUT].copy_from_slice(buffer.inputs.row(r));
        }
        self.gru.forward(x, steps, &mut cache.seq);
        // Row r of episode e at step t acts on h after input P + t.
        cache.hs.set_shape(n, hid);
        for r in 0..n {
            let h = cache.seq.state(p + buffer.timestep[r]);
            cache
                .hs
                .row_mut(r)
                .copy_from_slice(h.row(buffer.episode[r]));
        }
        let logits = self.head.forward(cache.hs.view(), &mut cache.head);
        let pg = policy_gradient_loss(
            logits,
            &buffer.actions,
            weights,
            beta,
            &mut cache.log_probs,
            &mut cache.dlogits,
        );
        self.head.backward(
            cache.hs.view(),
            &mut cache.head,
            &cache.dlogits,
            Some(&mut cache.dhs),
        );
        // Each row's dL/dh into its step's block; then through time over the whole sequence.
        cache.dsteps.set_shape(steps * b, hid);
        cache.dsteps.fill(0.0);
        for r in 0..n {
            let row = (p + buffer.timestep[r]) * b + buffer.episode[r];
            let dst = cache.dsteps.row_mut(row);
            dst.iter_mut()
                .zip(cache.dhs.row(r))
                .for_each(|(d, g)| *d += g);
        }
        self.gru.backward_steps(&mut cache.seq, &cache.dsteps, None);
        pg
    }

    /// The networks to store in a checkpoint, by name, in parameter order.
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        vec![
            ("rl2-gru-z", &self.gru.update),
            ("rl2-gru-r", &self.gru.reset),
            ("rl2-gru-n", &self.gru.candidate),
            ("rl2-head", &self.head),
        ]
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        vec![
            ("rl2-gru-z", &mut self.gru.update),
            ("rl2-gru-r", &mut self.gru.reset),
            ("rl2-gru-n", &mut self.gru.candidate),
            ("rl2-head", &mut self.head),
        ]
    }
}

impl Params for Rl2Net {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.gru.visit_mut(f);
        self.head.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.gru.visit(f);
        self.head.visit(f);
    }
}
