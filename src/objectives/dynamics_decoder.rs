//! A dynamics decoder (the CaDM / VariBAD signal): from the state, the action and `z`, predict
//! each probe transition's state change (`train.decoder_weight`). Without `z` it can at best
//! learn the dynamics averaged over the variants; doing better needs `z` to carry the
//! variant's, so it trains the encoder with what the probe plainly shows.
//!
//! Control-affine, as CartPole's step is: an MLP on `[state, z]` outputs `f` and `g` (4 each)
//! and the prediction is `Δ̂ = f + a·g` — the action enters as it does in the physics, so the
//! decoder need not learn a product of its inputs.

use super::{ContextBatch, ContextGrad, ContextObjective};
use crate::data::RECORD_LAYOUT;
use crate::env::EnvKind;
use crate::nn::{Activation, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

const STATE: usize = 4;

/// Numbers per recorded CartPole transition: `[s (4), a, Δ (4), r]`.
fn per_step() -> usize {
    RECORD_LAYOUT.per_step(EnvKind::CartPole)
}

#[derive(Debug, Clone)]
pub struct DynamicsDecoder {
    /// `4 + latent_dim → hidden… → 8` (`f`, then `g`).
    net: Mlp,
    weight: f64,
    input: Mat,
    cache: MlpCache,
    dout: Mat,
    dinput: Mat,
}

impl DynamicsDecoder {
    pub fn new(
        latent_dim: usize,
        hidden: &[usize],
        activation: Activation,
        weight: f64,
        rng: &mut Rng,
    ) -> DynamicsDecoder {
        let mut sizes = vec![STATE + latent_dim];
        sizes.extend(hidden);
        sizes.push(2 * STATE);
        DynamicsDecoder {
            net: Mlp::new(&sizes, activation, 1.0, rng),
            weight,
            input: Mat::default(),
            cache: MlpCache::default(),
            dout: Mat::default(),
            dinput: Mat::default(),
        }
    }
}

impl ContextObjective for DynamicsDecoder {
    fn name(&self) -> &'static str {
        "dynamics-decoder"
    }

    // Rows r = (e, t) over the B·T probe transitions: Δ̂ = f + a·g from [s_t, z_e];
    // L = w/R Σ_r Σ_j (Δ̂_j − Δ_j)², so dΔ̂ = 2w(Δ̂ − Δ)/R, df = dΔ̂, dg = a·dΔ̂, and
    // dz_e += Σ_t dL/dinput[r, 4..].
    fn loss_and_backward(&mut self, batch: &ContextBatch, grad: &mut ContextGrad) -> f64 {
        let dz = &mut grad.dz;
        let (b, latent) = (batch.z.rows(), batch.z.cols());
        let per = per_step();
        let steps = batch.probes.cols() / per;
        let rows = b * steps;
        self.input.set_shape(rows, STATE + latent);
        for e in 0..b {
            let probe = batch.probes.row(e);
            for t in 0..steps {
                let row = self.input.row_mut(e * steps + t);
                let at = t * per;
                row[..STATE].copy_from_slice(&probe[at..at + STATE]);
                row[STATE..].copy_from_slice(batch.z.row(e));
            }
        }
        let out = self.net.forward(self.input.view(), &mut self.cache);
        self.dout.set_shape(rows, 2 * STATE);
        let scale = self.weight / rows as f64;
        let mut loss = 0.0;
        for e in 0..b {
            let probe = batch.probes.row(e);
            for t in 0..steps {
                let r = e * steps + t;
                let at = t * per;
                let a = probe[at + STATE];
                for j in 0..STATE {
                    let pred = out.get(r, j) + a * out.get(r, STATE + j);
                    let diff = pred - probe[at + STATE + 1 + j];
                    loss += scale * diff * diff;
                    let d = 2.0 * scale * diff;
                    self.dout.row_mut(r)[j] = d;
                    self.dout.row_mut(r)[STATE + j] = d * a;
                }
            }
        }
        self.net.backward(
            self.input.view(),
            &mut self.cache,
            &self.dout,
            Some(&mut self.dinput),
        );
        for r in 0..rows {
            let src = &self.dinput.row(r)[STATE..];
            for (d, s) in dz.row_mut(r / steps).iter_mut().zip(src) {
                *d += s;
            }
        }
        loss
    }

    fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        vec![("dynamics-decoder", &self.net)]
    }

    fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        vec![("dynamics-decoder", &mut self.net)]
    }

    fn clone_box(&self) -> Box<dyn ContextObjective> {
        Box::new(self.clone())
    }
}

impl Params for DynamicsDecoder {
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

    /// The loss's value by hand: with every parameter 0.5 and a state and `z` of zeros, the
    /// net outputs f = g = 0.5, so Δ̂ = 0.5 + 0.5·a (1 for a push right, 0 left), and the loss
    /// is w/R Σ (Δ̂ − Δ)² over the R probe transitions against each one's own Δ. (The
    /// gradient check cannot see a wrong target or scale: they are self-consistent.)
    #[test]
    fn the_loss_is_the_mean_squared_error_against_each_transitions_own_change() {
        let mut rng = crate::rng::derive(0, Purpose::Init, 0, 0);
        let mut dec = DynamicsDecoder::new(1, &[], Activation::Tanh, 2.0, &mut rng);
        dec.net.visit_mut(&mut |p, _| p.fill(0.5));
        // Two episodes of two transitions: [state = 0, action, Δ].
        let steps: [[f64; 5]; 4] = [
            [1.0, 1.0, 2.0, 3.0, 4.0],
            [-1.0, 0.0, -1.0, 0.5, 2.0],
            [-1.0, 0.25, 0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0, 1.0, 1.0],
        ];
        let mut probes = Mat::zeros(2, 2 * per_step());
        for (i, s) in steps.iter().enumerate() {
            let at = (i % 2) * per_step();
            probes.row_mut(i / 2)[at + STATE..at + 2 * STATE + 1].copy_from_slice(s);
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
            .map(|s| {
                let pred = 0.5 + 0.5 * s[0];
                s[1..].iter().map(|d| (pred - d).powi(2)).sum::<f64>()
            })
            .sum();
        assert_eq!(by_hand, 19.3125);
        let loss = dec.loss_and_backward(&batch, &mut grad);
        assert!((loss - 2.0 / 4.0 * by_hand).abs() < 1e-12, "{loss}");
    }
}
