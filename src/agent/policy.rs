//! The policy: an MLP from the scaled observation and the context to action logits.

use crate::data::probe::OBS_SCALE;
use crate::nn::{Activation, Mat, MatRef, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// CartPole's observation size.
pub const OBS_DIM: usize = 4;
/// Left, right.
pub const NUM_ACTIONS: usize = 2;

/// `concat(state / OBS_SCALE, z) → policy_hidden… → 2` logits.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    pub net: Mlp,
}

impl Policy {
    /// The last layer's initial weights are scaled by `head_init` (start near uniform).
    pub fn new(
        latent_dim: usize,
        hidden: &[usize],
        activation: Activation,
        head_init: f64,
        rng: &mut Rng,
    ) -> Policy {
        let mut sizes = vec![OBS_DIM + latent_dim];
        sizes.extend(hidden);
        sizes.push(NUM_ACTIONS);
        Policy {
            net: Mlp::new(&sizes, activation, head_init, rng),
        }
    }

    /// The input row: the scaled observation, then `z`.
    pub fn write_input(obs: &[f64; 4], z: &[f64], row: &mut [f64]) {
        assert_eq!(row.len(), OBS_DIM + z.len(), "policy input width");
        for k in 0..OBS_DIM {
            row[k] = obs[k] / OBS_SCALE[k];
        }
        row[OBS_DIM..].copy_from_slice(z);
    }

    pub fn input_width(&self) -> usize {
        self.net.inputs()
    }

    pub fn new_cache(&self) -> MlpCache {
        self.net.new_cache()
    }

    // inputs is (n, 4 + latent_dim) rows of [`Policy::write_input`]; returns logits (n, 2).
    pub fn forward<'c>(&self, inputs: MatRef, cache: &'c mut MlpCache) -> &'c Mat {
        self.net.forward(inputs, cache)
    }

    // From dL/dlogits: accumulate parameter gradients; dL/dinputs into `dinputs`.
    pub fn backward(
        &mut self,
        inputs: &Mat,
        cache: &mut MlpCache,
        dlogits: &Mat,
        dinputs: &mut Mat,
    ) {
        self.net.backward(inputs, cache, dlogits, Some(dinputs));
    }
}

impl Params for Policy {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.net.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.net.visit(f);
    }
}
