//! Context encoders: a batch of probes → one context `z` per probe. One enum, one variant per
//! encoder; each variant's forward sits above its backward.

use crate::data::probe::Probe;
use crate::nn::{Activation, Mat, MatRef, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// How the probe becomes `z`.
#[derive(Debug, Clone, PartialEq)]
pub enum Encoder {
    /// The paper's: one MLP over the probe's transitions flattened in order,
    /// `probe_steps · 9 → encoder_hidden… → latent_dim`, linear output.
    Flat(Mlp),
}

/// What an encoder's forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct EncoderCache {
    mlp: MlpCache,
}

impl EncoderCache {
    /// The contexts of the last forward pass, `(B, latent_dim)`.
    pub fn output(&self) -> &Mat {
        self.mlp.output()
    }

    pub fn output_mut(&mut self) -> &mut Mat {
        self.mlp.output_mut()
    }
}

impl Encoder {
    /// A flat MLP encoder; the last layer's initial weights are scaled by `head_init`.
    pub fn flat(
        probe_steps: usize,
        hidden: &[usize],
        latent_dim: usize,
        activation: Activation,
        head_init: f64,
        rng: &mut Rng,
    ) -> Encoder {
        let mut sizes = vec![Probe::feature_len(probe_steps)];
        sizes.extend(hidden);
        sizes.push(latent_dim);
        Encoder::Flat(Mlp::new(&sizes, activation, head_init, rng))
    }

    pub fn latent_dim(&self) -> usize {
        match self {
            Encoder::Flat(m) => m.outputs(),
        }
    }

    /// Width of one probe's features.
    pub fn input_width(&self) -> usize {
        match self {
            Encoder::Flat(m) => m.inputs(),
        }
    }

    pub fn new_cache(&self) -> EncoderCache {
        match self {
            Encoder::Flat(m) => EncoderCache { mlp: m.new_cache() },
        }
    }

    // features is (B, probe_steps · 9), one probe per row (layout: [`Probe::write_features`]);
    // returns z (B, latent_dim).
    pub fn forward<'c>(&self, features: MatRef, cache: &'c mut EncoderCache) -> &'c Mat {
        match self {
            Encoder::Flat(m) => m.forward(features, &mut cache.mlp),
        }
    }

    // From dL/dz (B, latent_dim): accumulate the encoder's parameter gradients.
    pub fn backward(&mut self, features: &Mat, cache: &mut EncoderCache, dz: &Mat) {
        match self {
            Encoder::Flat(m) => m.backward(features, &mut cache.mlp, dz, None),
        }
    }

    /// The networks to store in a checkpoint, by name.
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        match self {
            Encoder::Flat(m) => vec![("encoder", m)],
        }
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        match self {
            Encoder::Flat(m) => vec![("encoder", m)],
        }
    }
}

impl Params for Encoder {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        match self {
            Encoder::Flat(m) => m.visit_mut(f),
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        match self {
            Encoder::Flat(m) => m.visit(f),
        }
    }
}
