//! A reward decoder (VariBAD's): from a probe transition's state, action and state change and
//! `z`, predict its reward (`train.reward_decoder_weight`). Where the variants differ in
//! reward only — a goal — no other signal shows the encoder what to carry: without `z` the
//! decoder can at best learn the reward averaged over the goals, doing better needs `z` to
//! carry the goal. Any environment: it reads the probes' recorded layout
//! ([`RECORD_LAYOUT`], `[s (d), a (m), Δ (d), r]` over the kind's scales).

use super::{ContextBatch, ContextGrad, ContextObjective};
use crate::data::RECORD_LAYOUT;
use crate::env::EnvKind;
use crate::nn::{Activation, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

#[derive(Debug, Clone)]
pub struct RewardDecoder {
    /// `(2d + m) + latent_dim → hidden… → 1`.
    net: Mlp,
    weight: f64,
    /// Numbers per recorded transition (the reward the last).
    per_step: usize,
    input: Mat,
    cache: MlpCache,
    dout: Mat,
    dinput: Mat,
}

impl RewardDecoder {
    pub fn new(
        kind: EnvKind,
        latent_dim: usize,
        hidden: &[usize],
        activation: Activation,
        weight: f64,
        rng: &mut Rng,
    ) -> RewardDecoder {
        let per_step = RECORD_LAYOUT.per_step(kind);
        let mut sizes = vec![per_step - 1 + latent_dim];
        sizes.extend(hidden);
        sizes.push(1);
        RewardDecoder {
            net: Mlp::new(&sizes, activation, 1.0, rng),
            weight,
            per_step,
            input: Mat::default(),
            cache: MlpCache::default(),
            dout: Mat::default(),
            dinput: Mat::default(),
        }
    }
}

impl ContextObjective for RewardDecoder {
    fn name(&self) -> &'static str {
        "reward-decoder"
    }

    // Rows q = (e, t) over the B·T probe transitions: r̂ = net([s_t, a_t, Δ_t, z_e]);
    // L = w/R Σ_q (r̂_q − r_q)², so dr̂ = 2w(r̂ − r)/R and dz_e += Σ_t dL/dinput[q, x..]
    // (x = the transition's width without its reward).
    fn loss_and_backward(&mut self, batch: &ContextBatch, grad: &mut ContextGrad) -> f64 {
        let (b, latent) = (batch.z.rows(), batch.z.cols());
        let per = self.per_step;
        let x = per - 1;
        let steps = batch.probes.cols() / per;
        let rows = b * steps;
        self.input.set_shape(rows, x + latent);
        for e in 0..b {
            let probe = batch.probes.row(e);
            for t in 0..steps {
                let row = self.input.row_mut(e * steps + t);
                row[..x].copy_from_slice(&probe[t * per..t * per + x]);
                row[x..].copy_from_slice(batch.z.row(e));
            }
        }
        let out = self.net.forward(self.input.view(), &mut self.cache);
        self.dout.set_shape(rows, 1);
        let scale = self.weight / rows as f64;
        let mut loss = 0.0;
        for e in 0..b {
            let probe = batch.probes.row(e);
            for t in 0..steps {
                let q = e * steps + t;
                let diff = out.get(q, 0) - probe[t * per + x];
                loss += scale * diff * diff;
                self.dout.row_mut(q)[0] = 2.0 * scale * diff;
            }
        }
        self.net.backward(
            self.input.view(),
            &mut self.cache,
            &self.dout,
            Some(&mut self.dinput),
        );
        for q in 0..rows {
            let src = &self.dinput.row(q)[x..];
            for (d, s) in grad.dz.row_mut(q / steps).iter_mut().zip(src) {
                *d += s;
            }
        }
        loss
    }

    fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        vec![("reward-decoder", &self.net)]
    }

    fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        vec![("reward-decoder", &mut self.net)]
    }

    fn clone_box(&self) -> Box<dyn ContextObjective> {
        Box::new(self.clone())
    }
}

impl Params for RewardDecoder {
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
    use crate::rng::Purpose;

    /// The loss's value by hand on the grid (`[x, y, move, Δx, Δy, r]` per transition): with
    /// every parameter 0.5, no hidden layer and `z = 0`, r̂ = 0.5 + 0.5·(x + y + move + Δx + Δy),
    /// and the loss is w/R Σ (r̂ − r)² against each transition's own reward — the last number,
    /// not another (the gradient check cannot see a wrong target: it is self-consistent).
    #[test]
    fn the_loss_is_the_mean_squared_error_against_each_transitions_own_reward() {
        let mut rng = crate::rng::derive(0, Purpose::Init, 0, 0);
        let mut dec =
            RewardDecoder::new(EnvKind::GridNavi, 1, &[], Activation::Tanh, 2.0, &mut rng);
        dec.net.visit_mut(&mut |p, _| p.fill(0.5));
        let steps: [[f64; 6]; 4] = [
            [0.0, 0.5, 1.0, 0.0, 1.0, -0.1],
            [0.5, 0.5, 0.5, 1.0, 0.0, 1.0],
            [1.0, 0.0, 2.0, -1.0, 0.0, -0.1],
            [0.0, 0.0, 0.0, 0.0, 0.0, 3.0],
        ];
        let mut probes = Mat::zeros(2, 12);
        for (i, s) in steps.iter().enumerate() {
            let at = (i % 2) * 6;
            probes.row_mut(i / 2)[at..at + 6].copy_from_slice(s);
        }
        let (z, hidden) = (Mat::zeros(2, 1), Mat::zeros(2, 0));
        let batch = ContextBatch {
            z: &z,
            variant: &[0, 0],
            hidden: &hidden,
            probes: &probes,
            posterior: None,
        };
        let mut grad = ContextGrad {
            dz: Mat::zeros(2, 1),
            dmu: Mat::default(),
            dsigma: Mat::default(),
        };
        let by_hand: f64 = steps
            .iter()
            .map(|s| (0.5 + 0.5 * s[..5].iter().sum::<f64>() - s[5]).powi(2))
            .sum();
        assert!((by_hand - 12.795).abs() < 1e-12, "{by_hand}");
        let loss = dec.loss_and_backward(&batch, &mut grad);
        assert!((loss - 2.0 / 4.0 * by_hand).abs() < 1e-12, "{loss}");
    }
}
