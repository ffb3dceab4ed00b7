//! RL² (Duan et al. 2016), the recurrent baseline (`agent.method = "rl2"`): one GRU reads the
//! whole sequence — the probe's transitions first, then the episode proper — and a head on
//! its state gives the action logits. Its "context" is the GRU state after the probe.
//!
//! Input layout (one function, [`write_step_input`], used by the rollout and the loss alike),
//! [`input_width`] numbers per step — for an environment of `d` observations and `k` discrete
//! actions, `d + k + 2` (CartPole's 8):
//!
//! ```text
//! x_k = [s_k / obs scale (d), onehot(a_{k−1}) (k), r_{k−1} / reward scale (1), reset_k (1)]
//! ```
//!
//! `a_{k−1}, r_{k−1}` are the previous step's action and reward in the sequence (zeros at its
//! start, `k = 0`), `reset_k` is 1 when `s_k` comes from a reset; the scales are the kind's
//! [`Scales`] (CartPole's: [`OBS_SCALE`] and 1). The sequence is: the `probe_steps` probe
//! transitions (`s_k` their states, actions the probe's, rewards the probe's — every CartPole
//! step pays 1; a grid's rewards show its goal; a reset inside the probe sets the flag), then
//! the episode proper from its own reset (flag 1, previous action and reward the probe's
//! last).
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

use crate::data::probe::Scales;
use crate::data::{Buffer, Probe};
use crate::env::EnvKind;
use crate::nn::{
    policy_gradient_loss, Activation, Gru, GruCache, GruStep, Mat, MatRef, Mlp, MlpCache, Params,
    PolicyLoss,
};

/// Numbers per step of RL²'s input on an environment of `kind` (discrete actions): state,
/// one-hot previous action, previous reward, reset.
pub fn input_width(kind: EnvKind) -> usize {
    kind.obs_dim() + kind.action_outputs() + 2
}

/// Step `k`'s input row on an environment of `kind`: `[s / obs scale, onehot(prev action),
/// prev reward / reward scale, reset]`; `prev` is `None` at the sequence's start.
pub fn write_step_input(
    kind: EnvKind,
    obs: &[f64],
    prev: Option<(usize, f64)>,
    reset: bool,
    row: &mut [f64],
) {
    let (d, k) = (kind.obs_dim(), kind.action_outputs());
    assert_eq!(row.len(), d + k + 2, "an RL² input row");
    let scales = Scales::of(kind);
    for (j, v) in row[..d].iter_mut().enumerate() {
        *v = obs[j] / scales.obs[j];
    }
    row[d..].fill(0.0);
    if let Some((a, r)) = prev {
        row[d + a] = 1.0;
        row[d + k] = r / scales.reward;
    }
    row[d + k + 1] = if reset { 1.0 } else { 0.0 };
}

/// The probe's `P` inputs in order, `(P · input_width)` numbers.
pub fn write_probe_inputs(probe: &Probe, row: &mut [f64]) {
    let (kind, ts) = (probe.kind(), probe.transitions());
    let width = input_width(kind);
    assert_eq!(row.len(), ts.len() * width, "RL² probe inputs");
    for (k, chunk) in row.chunks_exact_mut(width).enumerate() {
        let prev = (k > 0).then(|| (ts[k - 1].action.index(), ts[k - 1].reward));
        write_step_input(kind, &ts[k].state, prev, probe.starts_episode(k), chunk);
    }
}

/// The action index and reward of the probe's last transition (the episode's first
/// "previous action" and "previous reward").
pub fn last_probe_step(probe: &Probe) -> (usize, f64) {
    probe
        .transitions()
        .last()
        .map(|t| (t.action.index(), t.reward))
        .expect("a probe has at least one transition")
}

/// The GRU and its head `hidden → policy_hidden… → actions`.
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
    /// `(B, steps · input_width)` the padded sequences of the loss.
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
    /// The GRU (`input_width(kind) → hidden`) first, then the head (one logit per action),
    /// its last layer scaled by `head_init` (start near uniform).
    pub fn new<R: Rng + ?Sized>(
        kind: EnvKind,
        hidden: usize,
        head_hidden: &[usize],
        activation: Activation,
        head_init: f64,
        rng: &mut R,
    ) -> Rl2Net {
        let gru = Gru::new(input_width(kind), hidden, rng);
        let sizes = [&[hidden][..], head_hidden, &[kind.action_outputs()]].concat();
        let head = Mlp::new(&sizes, activation, head_init, rng);
        Rl2Net { gru, head }
    }

    pub fn hidden(&self) -> usize {
        self.gru.hidden()
    }

    /// Numbers per step input ([`input_width`] of the kind it was built for).
    pub fn input_width(&self) -> usize {
        self.gru.inputs()
    }

    // features (B, P·w): the probes' inputs → z = h_P (B, hidden), from h_0 = 0.
    pub fn encode<'c>(&self, features: &Mat, cache: &'c mut GruCache) -> &'c Mat {
        let w = self.input_width();
        assert_eq!(features.cols() % w, 0, "whole RL² steps");
        self.gru.forward(features, features.cols() / w, cache)
    }

    // One lockstep step: x (k, w), h (k, hidden) → the new state in `cache.step.h` and the
    // logits (k, actions) in `cache.logits()`.
    pub fn step(&self, x: MatRef, h: MatRef, cache: &mut Rl2Cache) {
        let h_next = self.gru.step(x, h, &mut cache.step);
        self.head.forward(h_next.view(), &mut cache.head);
    }

    /// REINFORCE's loss of a batch, gradients *accumulated* into the GRU and head (see the
    /// module docs). `features` `(B, P·w)` are the probes' inputs, `buffer.inputs` `(N, w)`
    /// the episode steps' (as the rollout wrote them), `weights` `A_t / B` per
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
        let w = self.input_width();
        let p = features.cols() / w;
        assert_eq!(features.cols(), p * w, "whole RL² probe steps");
        assert_eq!(buffer.inputs.cols(), w, "RL² step inputs");
        let longest = buffer.timestep.iter().map(|&t| t + 1).max().unwrap_or(0);
        let steps = p + longest;
        // The sequences: probe, then episode step t at position P + t.
        let x = &mut cache.x;
        x.set_shape(b, steps * w);
        x.fill(0.0);
        for e in 0..b {
            x.row_mut(e)[..p * w].copy_from_slice(features.row(e));
        }
        for r in 0..n {
            let at = (p + buffer.timestep[r]) * w;
            x.row_mut(buffer.episode[r])[at..at + w].copy_from_slice(buffer.inputs.row(r));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{loss_and_backward, LossWorkspace, PgBatch};
    use crate::config::Config;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
    use crate::train::Trainer;

    /// RL² on CartPole (two pushes, reward 1 per step) and on a grid whose goals lie next to
    /// the start (five moves; random probes and episodes reach +1).
    fn rl2_configs() -> [Config; 2] {
        let agent = r#""agent": {"method": "rl2", "rl2_hidden": 5, "probe_steps": 4, "policy_hidden": [6]},
              "train": {"episodes_per_update": 4, "policy_head_init": 1.0}"#;
        [
            format!(
                r#"{{"train_variants": [
                {{"name": "light", "params": {{"masspole": 0.05, "length": 0.4}}}},
                {{"name": "heavy-rev", "params": {{"masspole": 0.2, "length": 0.6, "force_mag": -10}}}}],
              {agent}}}"#
            ),
            format!(
                r#"{{"env": {{"kind": "grid-navi"}}, "train_variants": [
                {{"name": "right", "params": {{"goal_x": 1, "goal_y": 0}}}},
                {{"name": "up", "params": {{"goal_x": 0, "goal_y": 1}}}}],
              {agent}, "eval": {{"threshold": 5}}}}"#
            ),
        ]
        .map(|json| {
            let c = Config::from_json(&json).unwrap();
            c.validate().unwrap();
            c
        })
    }

    /// The same two, and each again with trials of `k` episodes (`train.episodes_per_task`).
    fn rl2_configs_joined(k: usize) -> Vec<Config> {
        rl2_configs()
            .into_iter()
            .flat_map(|c| {
                let mut joined = c.clone();
                joined.train.episodes_per_task = k;
                joined.validate().unwrap();
                [c, joined]
            })
            .collect()
    }

    /// A trainer after one real update (a batch in `t.batch`).
    fn trained_once(c: &Config) -> Trainer {
        trained_once_with_before(c).0
    }

    /// The same, with the agent as it was when it collected the batch.
    fn trained_once_with_before(c: &Config) -> (Trainer, crate::agent::Agent) {
        let mut t = Trainer::new(c.clone(), 3);
        t.update().unwrap();
        let before = t.agent.clone();
        t.update().unwrap();
        (t, before)
    }

    /// The whole loss (policy term and entropy bonus, through the head and the GRU over probe
    /// and episode) against central differences w.r.t. every RL² parameter; the probe's inputs
    /// reach the loss (through the state carried into the episode).
    #[test]
    fn rl2_full_loss_gradcheck_through_time() {
        for c in rl2_configs_joined(2) {
            rl2_full_loss_gradcheck(&c);
        }
    }

    fn rl2_full_loss_gradcheck(c: &Config) {
        let t = trained_once(c);
        let (features, buffer) = (t.batch.features.clone(), t.batch.buffer.clone());
        let n = buffer.len();
        assert!(n > 10);
        let weights: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
            .collect();
        let info = t.episode_info();
        let probes = t.batch.probe_features.clone();
        let loss = |agent: &mut crate::agent::Agent, features: &Mat| {
            let batch = PgBatch {
                features,
                probes: &probes,
                noise: None,
                weights: &weights,
                entropy_coef: 0.05,
                pg_to_encoder: true,
                probe_weight: 1.0,
                probe_entropy: 0.0,
                episodes: &info,
            };
            let mut ws = LossWorkspace::default();
            loss_and_backward(agent, &mut buffer.clone(), &batch, &mut [], &mut ws).loss
        };
        let mut agent = t.agent.clone();
        agent.zero_grad();
        loss(&mut agent, &features);
        let grads = agent.flat_grads();
        assert_eq!(grads.len(), agent.rl2().unwrap().num_params());
        let mut p = agent.flat_params();
        let mut a2 = agent.clone();
        let num = numeric_grad(&mut p, 1e-5, |p| {
            a2.set_flat_params(p).unwrap();
            loss(&mut a2, &features)
        });
        assert_grad_close("rl2 params", &grads, &num, 1e-6);
        // The probe matters: change one probe state and the loss changes.
        let mut other = features.clone();
        other.row_mut(0)[2] += 0.5;
        assert_ne!(loss(&mut agent, &features), loss(&mut agent, &other));
    }

    /// The rollout's per-step log-probabilities (GRU stepped in lockstep from the post-probe
    /// state) are those of the loss's whole-sequence pass from h_0 = 0 over probe + episode:
    /// the state is carried across the probe → episode reset in both.
    #[test]
    fn rollout_and_loss_see_the_same_sequence() {
        for c in rl2_configs_joined(3) {
            let (t, before) = trained_once_with_before(&c);
            let mut net = before.rl2().unwrap().clone();
            let buffer = &t.batch.buffer;
            let mut cache = Rl2Cache::default();
            let zero = vec![0.0; buffer.len()];
            net.loss_and_backward(&t.batch.features, buffer, &zero, 0.0, &mut cache);
            for r in 0..buffer.len() {
                let recomputed = cache.log_probs.row(r)[buffer.actions[r]];
                assert!(
                    (recomputed - buffer.log_probs[r]).abs() < 1e-9,
                    "{}: row {r}: rollout {} vs loss {recomputed}",
                    c.name,
                    buffer.log_probs[r]
                );
            }
        }
    }

    /// Every recorded step input follows the layout: the previous action is the episode's
    /// previous one (the probe's last at t = 0), the previous reward its reward over the
    /// kind's scale (CartPole: always 1; the grid: +1 on the goal, −0.1 elsewhere), reset
    /// only at t = 0; the probe's inputs carry the probe's own actions and rewards.
    #[test]
    fn step_inputs_carry_the_previous_action_reward_and_reset() {
        for c in rl2_configs() {
            let t = trained_once(&c);
            let kind = c.kind();
            let (d, na) = (kind.obs_dim(), kind.action_outputs());
            let (w, scale) = (input_width(kind), Scales::of(kind).reward);
            assert_eq!(w, d + na + 2);
            let (b, buf) = (&t.batch, &t.batch.buffer);
            let mut goal_seen = false;
            for e in 0..b.len() {
                let rows = buf.episode_rows(e);
                for (k, &r) in rows.iter().enumerate() {
                    let x = buf.inputs.row(r);
                    let (prev, reward) = match k {
                        0 => last_probe_step(&b.probes()[e]),
                        _ => (buf.actions[rows[k - 1]], buf.rewards[rows[k - 1]]),
                    };
                    let mut want = vec![0.0; na];
                    want[prev] = 1.0;
                    assert_eq!(&x[d..d + na], &want[..], "{}: episode {e} step {k}", c.name);
                    assert_eq!(x[d + na], reward / scale);
                    assert_eq!(x[w - 1], f64::from(u8::from(k == 0)));
                    goal_seen |= reward > 0.5 && kind == EnvKind::GridNavi;
                }
            }
            // The probe's inputs: no previous action at its start, reset flags where it reset.
            for (e, probe) in b.probes().iter().enumerate() {
                let f = b.features.row(e);
                assert_eq!(&f[d..w], &[&vec![0.0; na + 1][..], &[1.0]].concat()[..]);
                let ts = probe.transitions();
                for k in 1..probe.steps() {
                    let x = &f[k * w..(k + 1) * w];
                    assert_eq!(x[d + ts[k - 1].action.index()], 1.0);
                    assert_eq!(x[d + na], ts[k - 1].reward / scale);
                    assert_eq!(x[w - 1] == 1.0, probe.starts_episode(k));
                    goal_seen |= ts[k - 1].reward > 0.5 && kind == EnvKind::GridNavi;
                }
            }
            assert_eq!(goal_seen, kind == EnvKind::GridNavi, "{}", c.name);
        }
    }

    /// A training trial of K episodes is one sequence: K reset flags (the grid's every 15
    /// steps, its episodes' length), the previous action and reward running on across each
    /// reset, end flags on the trial's last step only, the batch's returns the mean per
    /// episode, and K episodes counted per trial.
    #[test]
    fn a_joined_trial_is_one_sequence_of_its_episodes() {
        let k = 3;
        for c in rl2_configs_joined(k).into_iter().skip(1).step_by(2) {
            let t = trained_once(&c);
            let kind = c.kind();
            let (d, w) = (kind.obs_dim(), input_width(kind));
            let (b, buf) = (&t.batch, &t.batch.buffer);
            for e in 0..b.len() {
                let rows = buf.episode_rows(e);
                let resets: Vec<usize> = (0..rows.len())
                    .filter(|&j| buf.inputs.row(rows[j])[w - 1] == 1.0)
                    .collect();
                assert_eq!(resets.len(), k, "{}: trial {e}", c.name);
                assert_eq!(resets[0], 0);
                if kind == EnvKind::GridNavi {
                    assert_eq!(resets, [0, 15, 30]);
                }
                for j in 1..rows.len() {
                    let (x, before) = (buf.inputs.row(rows[j]), rows[j - 1]);
                    assert_eq!(x[d + buf.actions[before]], 1.0, "{}: step {j}", c.name);
                    assert_eq!(x[w - 2], buf.rewards[before] / Scales::of(kind).reward);
                }
                for (j, &r) in rows.iter().enumerate() {
                    let end = buf.terminated[r] || buf.truncated[r];
                    assert_eq!(end, j + 1 == rows.len(), "{}: step {j}", c.name);
                }
                let total: f64 = rows.iter().map(|&r| buf.rewards[r]).sum();
                assert!((b.returns[e] - total / k as f64).abs() < 1e-12);
            }
            assert_eq!(t.episodes(), 2 * b.len() * k, "{}", c.name);
        }
    }

    /// A run with trials of K episodes is scored by K-episode trials: its final greedy
    /// figures are the joined workspace's, not the one-episode evaluation's.
    #[test]
    fn a_joined_run_is_evaluated_over_its_trials() {
        let mut c = rl2_configs_joined(2).remove(3);
        c.train.max_episodes = 16;
        let mut t = Trainer::new(c.clone(), 1);
        let summary = t.run(&mut |_, _| Ok(())).unwrap();
        let score = |k: usize| {
            let mut ws = crate::eval::EvalWorkspace::new(&t.agent);
            ws.join_episodes(k);
            crate::eval::greedy_means(
                &t.agent,
                &c.variants(true, false),
                c.eval.trials,
                1,
                crate::rng::Purpose::FinalEval,
                c.agent.probe_policy,
                &mut ws,
            )
            .unwrap()
        };
        let finals: Vec<f64> = summary.final_eval.iter().map(|(_, v)| *v).collect();
        assert_eq!(finals, score(2));
        assert_ne!(finals, score(1));
    }
}
