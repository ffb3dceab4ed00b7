//! The learned probe policy (`agent.probe_policy = "learned"`): a small MLP that chooses the
//! probe's actions so that the probe is informative, trained by REINFORCE on the return of the
//! episode that follows (the context the probe yields is what the episode acts on). Any kind
//! with discrete actions: CartPole's two pushes, Acrobot's three torques, the grid's five moves.
//!
//! Input row, written by [`ProbeNet::write_input`] in the rollout and rebuilt from the probe's
//! recorded features by [`ProbeNet::inputs_from_probes`] in the loss (the same numbers, bit for
//! bit): `[state / obs scale (d), t / T (1)]`, the kind's [`Scales`] and observation width `d`
//! (CartPole's 4), `t` the transition's index in the probe (resets inside the probe do not
//! restart it) and `T = probe_steps`. Output: one logit per action.

use crate::data::probe::{Scales, RECORD_LAYOUT};
use crate::env::{Act, EnvKind};
use crate::nn::{policy_gradient_loss, Activation, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// The probe network `d + 1 → probe_hidden… → actions`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeNet {
    pub net: Mlp,
    steps: usize,
    kind: EnvKind,
}

/// What the probe loss keeps between calls (one per concurrent use).
#[derive(Debug, Clone, Default)]
pub struct ProbeCache {
    pub mlp: MlpCache,
    inputs: Mat,
    actions: Vec<usize>,
    weights: Vec<f64>,
    log_probs: Mat,
    dlogits: Mat,
}

impl ProbeNet {
    /// Numbers per input row on `kind`: the scaled observation and the probe's progress.
    pub fn input_width(kind: EnvKind) -> usize {
        kind.obs_dim() + 1
    }

    /// The last layer's initial weights are scaled by `head_init`: a small one starts the
    /// probe near the uniformly random probe. `kind`'s actions must be discrete.
    pub fn new(
        kind: EnvKind,
        steps: usize,
        hidden: &[usize],
        activation: Activation,
        head_init: f64,
        rng: &mut Rng,
    ) -> ProbeNet {
        assert!(!kind.continuous(), "a learned probe picks discrete actions");
        let sizes = [
            &[Self::input_width(kind)][..],
            hidden,
            &[kind.action_outputs()],
        ]
        .concat();
        ProbeNet {
            net: Mlp::new(&sizes, activation, head_init, rng),
            steps,
            kind,
        }
    }

    /// The input row of the probe's transition `t` (of `steps`) from state `obs` on `kind`.
    pub fn write_input(kind: EnvKind, obs: &[f64], t: usize, steps: usize, row: &mut [f64]) {
        let d = kind.obs_dim();
        assert_eq!(row.len(), d + 1, "probe input width");
        let scale = &Scales::of(kind).obs;
        for k in 0..d {
            row[k] = obs[k] / scale[k];
        }
        row[d] = t as f64 / steps as f64;
    }

    /// Rows `e·T + t` of `inputs` `(B·T, d + 1)` and `actions` from the probes' recorded
    /// features `(B, T·(2d + 2))` (per transition `[state / obs scale, action / action scale,
    /// Δ, r]`, [`RECORD_LAYOUT`]).
    pub fn inputs_from_probes(&self, probes: &Mat, inputs: &mut Mat, actions: &mut Vec<usize>) {
        let (steps, kind) = (self.steps, self.kind);
        let (d, per_step) = (kind.obs_dim(), RECORD_LAYOUT.per_step(kind));
        assert_eq!(probes.cols(), steps * per_step, "recorded probe width");
        let action_scale = Scales::of(kind).action;
        let b = probes.rows();
        inputs.set_shape(b * steps, d + 1);
        actions.clear();
        for e in 0..b {
            let chunks = probes.row(e).chunks_exact(per_step);
            for (t, chunk) in chunks.enumerate() {
                let row = inputs.row_mut(e * steps + t);
                row[..d].copy_from_slice(&chunk[..d]);
                row[d] = t as f64 / steps as f64;
                actions.push(Act::index_of(kind, chunk[d] * action_scale));
            }
        }
    }

    // inputs is (n, d + 1); returns logits (n, actions).
    pub fn forward<'c>(&self, inputs: &Mat, cache: &'c mut MlpCache) -> &'c Mat {
        self.net.forward(inputs.view(), cache)
    }

    /// The probe's REINFORCE loss on a batch, gradients accumulated into the network:
    /// `L = −Σ_e w_e Σ_t log π(a_{e,t}|x_{e,t}) − β Σ_e Σ_t H(π(·|x_{e,t}))`, with
    /// `episode_weights[e] = w_e` (the episode's advantage, already divided by the batch size
    /// and multiplied by `train.probe_weight`) and `β = train.probe_entropy / B`. Returns `L`.
    pub fn loss_and_backward(
        &mut self,
        probes: &Mat,
        episode_weights: &[f64],
        entropy_coef: f64,
        cache: &mut ProbeCache,
    ) -> f64 {
        let b = probes.rows();
        assert_eq!(episode_weights.len(), b, "one weight per episode");
        let ProbeCache {
            mlp,
            inputs,
            actions,
            weights,
            log_probs,
            dlogits,
        } = cache;
        self.inputs_from_probes(probes, inputs, actions);
        weights.clear();
        for &w in episode_weights {
            weights.extend(std::iter::repeat_n(w, self.steps));
        }
        let beta = entropy_coef / b.max(1) as f64;
        let logits = self.net.forward(inputs.view(), mlp);
        // dL/dlogits = w (π − onehot(a)) + β π (log π + H), per row (see policy_gradient_loss).
        let loss = policy_gradient_loss(logits, actions, weights, beta, log_probs, dlogits);
        self.net.backward(inputs.view(), mlp, dlogits, None);
        loss.loss
    }

    /// `log π_probe(a_{e,t} | x_{e,t})` of every probe action, rows `e·T + t` (diagnostics and
    /// tests).
    pub fn log_probs(&self, probes: &Mat, cache: &mut ProbeCache) -> Vec<f64> {
        let ProbeCache {
            mlp,
            inputs,
            actions,
            log_probs,
            ..
        } = cache;
        self.inputs_from_probes(probes, inputs, actions);
        let logits = self.net.forward(inputs.view(), mlp);
        crate::nn::log_softmax(logits, log_probs);
        (0..actions.len())
            .map(|r| log_probs.get(r, actions[r]))
            .collect()
    }
}

impl Params for ProbeNet {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.net.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.net.visit(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Probe;
    use crate::env::{AcrobotParams, CartPoleParams, EnvParams, GridNaviParams, World};
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
    use crate::rng::{derive, Purpose};
    use rand::SeedableRng;

    /// One variant of every kind a learned probe runs on (the grid's goal off the start).
    fn worlds() -> [EnvParams; 3] {
        [
            CartPoleParams::default().into(),
            EnvParams::Acrobot(AcrobotParams::default()),
            EnvParams::GridNavi(GridNaviParams {
                goal_x: 1,
                goal_y: 2,
                ..GridNaviParams::default()
            }),
        ]
    }

    /// `B` random probes of `steps` transitions in the recorded layout.
    fn probes(params: EnvParams, b: usize, steps: usize) -> Mat {
        let kind = params.kind();
        let mut out = Mat::zeros(b, Probe::feature_len(steps, RECORD_LAYOUT, kind));
        let mut env = World::new(params).unwrap();
        let mut rng = Rng::seed_from_u64(3);
        let mut probe = Probe::new(steps);
        let space = env.params().action_space();
        for e in 0..b {
            probe.collect(&mut env, &mut rng, |_, rng| space.sample(rng));
            probe.write_features(RECORD_LAYOUT, out.row_mut(e));
        }
        out
    }

    fn net(kind: EnvKind, steps: usize) -> ProbeNet {
        ProbeNet::new(
            kind,
            steps,
            &[6, 5],
            Activation::Tanh,
            1.0,
            &mut derive(0, Purpose::Init, 0, 0),
        )
    }

    /// The probe loss, with its entropy bonus, against central differences w.r.t. every
    /// parameter of the probe network, on every kind.
    #[test]
    fn probe_loss_gradcheck() {
        let (b, steps) = (5, 4);
        let weights = [0.7, -1.2, 0.3, 0.0, -0.4];
        for params in worlds() {
            let probes = probes(params, b, steps);
            for beta in [0.0, 0.3] {
                let mut p = net(params.kind(), steps);
                for l in &mut p.net.layers {
                    l.b.iter_mut()
                        .enumerate()
                        .for_each(|(i, v)| *v = 0.1 * i as f64 - 0.2);
                }
                p.zero_grad();
                let mut cache = ProbeCache::default();
                p.loss_and_backward(&probes, &weights, beta, &mut cache);
                let analytic = p.flat_grads();
                assert!(analytic.iter().any(|g| g.abs() > 1e-6));
                let mut params = p.flat_params();
                let mut q = p.clone();
                let num = numeric_grad(&mut params, 1e-5, |v| {
                    q.set_flat_params(v).unwrap();
                    q.loss_and_backward(&probes, &weights, beta, &mut ProbeCache::default())
                });
                assert_grad_close("probe-policy params", &analytic, &num, 1e-6);
            }
        }
    }

    /// The inputs rebuilt from the features are the rollout's, bit for bit, and the actions
    /// the probe took, on every kind.
    #[test]
    fn inputs_from_probes_match_the_rollout_rows() {
        let steps = 12;
        for params in worlds() {
            let kind = params.kind();
            let mut env = World::new(params).unwrap();
            let mut rng = Rng::seed_from_u64(9);
            let mut probe = Probe::new(steps);
            let mut rows = Vec::new();
            let space = env.params().action_space();
            probe.collect(&mut env, &mut rng, |obs, rng| {
                let mut row = vec![0.0; ProbeNet::input_width(kind)];
                ProbeNet::write_input(kind, obs, rows.len(), steps, &mut row);
                rows.push(row);
                space.sample(rng)
            });
            let mut feats = Mat::zeros(1, Probe::feature_len(steps, RECORD_LAYOUT, kind));
            probe.write_features(RECORD_LAYOUT, feats.row_mut(0));
            let (mut inputs, mut actions) = (Mat::default(), Vec::new());
            net(kind, steps).inputs_from_probes(&feats, &mut inputs, &mut actions);
            let taken: Vec<usize> = probe
                .transitions()
                .iter()
                .map(|t| t.action.index())
                .collect();
            for (t, row) in rows.iter().enumerate() {
                assert_eq!(inputs.row(t), &row[..], "{} step {t}", kind.name());
            }
            assert_eq!(actions, taken, "{}", kind.name());
            // Every action of the kind turns up in 12 random steps (a constant would not pass).
            for a in 0..kind.action_outputs() {
                assert!(
                    taken.contains(&a),
                    "{}: action {a} never taken",
                    kind.name()
                );
            }
        }
    }

    /// One gradient step on the probe loss raises the log-probability of an episode's probe
    /// actions when its advantage is positive and lowers it when negative (REINFORCE ascends
    /// the return, it does not descend it).
    #[test]
    fn a_step_on_the_probe_loss_follows_the_advantage() {
        let (b, steps) = (2, 5);
        let probes = probes(CartPoleParams::default().into(), b, steps);
        let sum = |v: &[f64]| v[..steps].iter().sum::<f64>();
        for advantage in [1.0, -1.0] {
            let mut p = net(EnvKind::CartPole, steps);
            let mut cache = ProbeCache::default();
            let before = sum(&p.log_probs(&probes, &mut cache));
            p.zero_grad();
            p.loss_and_backward(&probes, &[advantage, 0.0], 0.0, &mut cache);
            p.visit_mut(&mut |w, g| w.iter_mut().zip(g.iter()).for_each(|(w, g)| *w -= 0.02 * g));
            let after = sum(&p.log_probs(&probes, &mut cache));
            assert_eq!(
                (after - before).signum(),
                advantage,
                "advantage {advantage}: log π_probe {before} → {after}"
            );
        }
    }
}
