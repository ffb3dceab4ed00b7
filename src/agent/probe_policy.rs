//! The learned probe policy (`agent.probe_policy = "learned"`): a small MLP that chooses the
//! probe's actions so that the probe is informative, trained by REINFORCE on the return of the
//! episode that follows (the context the probe yields is what the episode acts on).
//!
//! Input row, written by [`ProbeNet::write_input`] in the rollout and rebuilt from the probe's
//! plain features by [`ProbeNet::inputs_from_probes`] in the loss (the same numbers, bit for
//! bit): `[state / OBS_SCALE (4), t / T (1)]`, `t` the transition's index in the probe (resets
//! inside the probe do not restart it) and `T = probe_steps`. Output: 2 logits.

use super::policy::{NUM_ACTIONS, OBS_DIM};
use crate::data::probe::{FEATURES_PER_STEP, OBS_SCALE};
use crate::nn::{policy_gradient_loss, Activation, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// Numbers per probe-network input row: the scaled observation and the probe's progress.
pub const PROBE_INPUT: usize = OBS_DIM + 1;

/// The probe network `5 → probe_hidden… → 2`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeNet {
    pub net: Mlp,
    steps: usize,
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
    /// The last layer's initial weights are scaled by `head_init`: a small one starts the
    /// probe near the uniformly random probe.
    pub fn new(
        steps: usize,
        hidden: &[usize],
        activation: Activation,
        head_init: f64,
        rng: &mut Rng,
    ) -> ProbeNet {
        let sizes = [&[PROBE_INPUT][..], hidden, &[NUM_ACTIONS]].concat();
        ProbeNet {
            net: Mlp::new(&sizes, activation, head_init, rng),
            steps,
        }
    }

    /// The input row of the probe's transition `t` (of `steps`) from state `obs`.
    pub fn write_input(obs: &[f64], t: usize, steps: usize, row: &mut [f64]) {
        assert_eq!(row.len(), PROBE_INPUT, "probe input width");
        for k in 0..OBS_DIM {
            row[k] = obs[k] / OBS_SCALE[k];
        }
        row[OBS_DIM] = t as f64 / steps as f64;
    }

    /// Rows `e·T + t` of `inputs` `(B·T, 5)` and `actions` from the probes' plain features
    /// `(B, T·9)` (per transition `[state / OBS_SCALE, action ±1, Δ]`).
    pub fn inputs_from_probes(&self, probes: &Mat, inputs: &mut Mat, actions: &mut Vec<usize>) {
        let steps = self.steps;
        assert_eq!(
            probes.cols(),
            steps * FEATURES_PER_STEP,
            "plain probe width"
        );
        let b = probes.rows();
        inputs.set_shape(b * steps, PROBE_INPUT);
        actions.clear();
        for e in 0..b {
            let chunks = probes.row(e).chunks_exact(FEATURES_PER_STEP);
            for (t, chunk) in chunks.enumerate() {
                let row = inputs.row_mut(e * steps + t);
                row[..OBS_DIM].copy_from_slice(&chunk[..OBS_DIM]);
                row[OBS_DIM] = t as f64 / steps as f64;
                actions.push(usize::from(chunk[OBS_DIM] > 0.0));
            }
        }
    }

    // inputs is (n, 5); returns logits (n, 2).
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
    use crate::data::{Probe, ProbeLayout};
    use crate::env::{CartPoleParams, World};
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
    use crate::rng::{derive, Purpose};
    use rand::SeedableRng;

    /// `B` random probes of `steps` transitions in the plain layout.
    fn probes(b: usize, steps: usize) -> Mat {
        let mut out = Mat::zeros(b, steps * FEATURES_PER_STEP);
        let mut env = World::new(CartPoleParams::default().into()).unwrap();
        let mut rng = Rng::seed_from_u64(3);
        let mut probe = Probe::new(steps);
        let space = env.params().action_space();
        for e in 0..b {
            probe.collect(&mut env, &mut rng, |_, rng| space.sample(rng));
            probe.write_features(ProbeLayout::Plain, out.row_mut(e));
        }
        out
    }

    fn net(steps: usize) -> ProbeNet {
        ProbeNet::new(
            steps,
            &[6, 5],
            Activation::Tanh,
            1.0,
            &mut derive(0, Purpose::Init, 0, 0),
        )
    }

    /// The probe loss, with its entropy bonus, against central differences w.r.t. every
    /// parameter of the probe network.
    #[test]
    fn probe_loss_gradcheck() {
        let (b, steps) = (5, 4);
        let probes = probes(b, steps);
        let weights = [0.7, -1.2, 0.3, 0.0, -0.4];
        for beta in [0.0, 0.3] {
            let mut p = net(steps);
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

    /// The inputs rebuilt from the features are the rollout's, bit for bit.
    #[test]
    fn inputs_from_probes_match_the_rollout_rows() {
        let steps = 3;
        let mut env = World::new(CartPoleParams::default().into()).unwrap();
        let mut rng = Rng::seed_from_u64(9);
        let mut probe = Probe::new(steps);
        let mut rows = Vec::new();
        let space = env.params().action_space();
        probe.collect(&mut env, &mut rng, |obs, rng| {
            let mut row = [0.0; PROBE_INPUT];
            ProbeNet::write_input(obs, rows.len(), steps, &mut row);
            rows.push(row);
            space.sample(rng)
        });
        let mut feats = Mat::zeros(1, steps * FEATURES_PER_STEP);
        probe.write_features(ProbeLayout::Plain, feats.row_mut(0));
        let (mut inputs, mut actions) = (Mat::default(), Vec::new());
        net(steps).inputs_from_probes(&feats, &mut inputs, &mut actions);
        for (t, row) in rows.iter().enumerate() {
            assert_eq!(inputs.row(t), &row[..]);
            assert_eq!(actions[t], probe.transitions()[t].action.index());
        }
    }

    /// One gradient step on the probe loss raises the log-probability of an episode's probe
    /// actions when its advantage is positive and lowers it when negative (REINFORCE ascends
    /// the return, it does not descend it).
    #[test]
    fn a_step_on_the_probe_loss_follows_the_advantage() {
        let (b, steps) = (2, 5);
        let probes = probes(b, steps);
        let sum = |v: &[f64]| v[..steps].iter().sum::<f64>();
        for advantage in [1.0, -1.0] {
            let mut p = net(steps);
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
