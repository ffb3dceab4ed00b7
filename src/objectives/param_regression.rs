//! Hidden-parameter regression: a linear head predicts the episode's standardised hidden
//! parameters from `z` (`train.aux_weight`). Supervised by the true parameters, so it trains
//! the encoder to carry them.

use super::{ContextBatch, ContextGrad, ContextObjective};
use crate::nn::{Init, Linear, Mat, Mlp, Params};
use crate::rng::Rng;

#[derive(Debug, Clone)]
pub struct ParamRegression {
    /// `latent_dim → k`, one linear layer.
    head: Mlp,
    weight: f64,
    pred: Mat,
    dpred: Mat,
    dz: Mat,
}

impl ParamRegression {
    pub fn new(latent_dim: usize, k: usize, weight: f64, rng: &mut Rng) -> ParamRegression {
        let layer = Linear::new(latent_dim, k, Init::Xavier(1.0), rng);
        ParamRegression {
            head: Mlp {
                layers: vec![layer],
                activation: Default::default(),
            },
            weight,
            pred: Mat::default(),
            dpred: Mat::default(),
            dz: Mat::default(),
        }
    }
}

impl ContextObjective for ParamRegression {
    fn name(&self) -> &'static str {
        "param-regression"
    }

    // L = w · (1/B) Σ_e ||head(z_e) − target_e||², so dpred = 2w (pred − target) / B.
    fn loss_and_backward(&mut self, batch: &ContextBatch, grad: &mut ContextGrad) -> f64 {
        let dz = &mut grad.dz;
        let b = batch.z.rows();
        let layer = &mut self.head.layers[0];
        layer.forward(batch.z.view(), &mut self.pred);
        let k = layer.outputs();
        self.dpred.set_shape(b, k);
        let mut loss = 0.0;
        for e in 0..b {
            let target = batch.hidden.row(e);
            for (j, t) in target.iter().enumerate() {
                let diff = self.pred.get(e, j) - t;
                loss += self.weight * diff * diff / b as f64;
                self.dpred.row_mut(e)[j] = 2.0 * self.weight * diff / b as f64;
            }
        }
        layer.backward(batch.z.view(), &self.dpred, Some(&mut self.dz));
        for (d, a) in dz.as_mut_slice().iter_mut().zip(self.dz.as_slice()) {
            *d += a;
        }
        loss
    }

    fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        vec![("param-regression", &self.head)]
    }

    fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        vec![("param-regression", &mut self.head)]
    }

    fn clone_box(&self) -> Box<dyn ContextObjective> {
        Box::new(self.clone())
    }
}

impl Params for ParamRegression {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.head.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.head.visit(f);
    }
}
