//! FLAP's networks (Peng et al. 2021, "Linear Representation Meta-Reinforcement Learning for
//! Instant Adaptation"): a policy body shared by every task, one linear output layer per
//! training variant, and an adapter that predicts a variant's layer from its transitions.
//!
//! Here the layer is the policy's context: the policy is built with `conditioning = "head"`
//! (`z` is its last layer, `(H + 1) · k` numbers, [`crate::nn::head`]). In training an
//! episode of variant `v` acts with `z = heads[v]`, and the policy gradient trains the body
//! and that row; the adapter — the set encoder, which averages per-transition features
//! before a linear map, i.e. averages per-transition predictions as FLAP does — regresses
//! `heads[v]` from the episode's probe (`½ ‖adapter(probe) − heads[v]‖²`, mean over episodes,
//! the heads held fixed) with an optimizer of its own. At evaluation `z = adapter(probe)`:
//! one forward pass, no gradient step, and every ablation of `z` replaces the predicted layer.

use super::encoder::{Encoder, EncoderCache};
use super::policy::Policy;
use crate::nn::{head, Init, Linear, Mat, Mlp, Params};
use crate::rng::Rng;

/// The adapter, the body and the table of per-variant output layers.
#[derive(Debug, Clone, PartialEq)]
pub struct FlapNets {
    /// The set encoder: probe → predicted output layer.
    pub adapter: Encoder,
    /// The shared body; its output layer is `z`.
    pub policy: Policy,
    /// One output layer per training variant, row `v` of a `(V, latent)` table, stored as the
    /// bias of a layer with no inputs (`flap-heads` in a checkpoint).
    pub heads: Mlp,
}

impl FlapNets {
    /// `variants` output layers for `policy`'s body, each drawn as the context method's own
    /// output layer is (Xavier scaled by `head_init`, biases 0: the policy starts near uniform).
    pub fn new(
        adapter: Encoder,
        policy: Policy,
        variants: usize,
        head_init: f64,
        rng: &mut Rng,
    ) -> Self {
        let features = policy.net.outputs();
        let k = policy.outputs();
        let width = head::width(features, k);
        let mut table = Vec::with_capacity(variants * width);
        for _ in 0..variants {
            let layer = Linear::new(features, k, Init::Xavier(head_init), rng);
            for j in 0..k {
                table.extend((0..features).map(|i| layer.w.get(i, j)));
                table.push(0.0);
            }
        }
        // No inputs: nothing is drawn; the table is its bias.
        let mut layer = Linear::new(0, variants * width, Init::Xavier(1.0), rng);
        layer.b = table;
        let heads = Mlp {
            layers: vec![layer],
            activation: policy.net.activation,
        };
        FlapNets {
            adapter,
            policy,
            heads,
        }
    }

    /// Numbers per output layer (the context's width).
    pub fn width(&self) -> usize {
        head::width(self.policy.net.outputs(), self.policy.outputs())
    }

    /// Training variants (rows of the table).
    pub fn variants(&self) -> usize {
        self.heads.layers[0].b.len() / self.width()
    }

    /// Variant `v`'s output layer.
    pub fn head(&self, v: usize) -> &[f64] {
        let w = self.width();
        &self.heads.layers[0].b[v * w..(v + 1) * w]
    }

    /// `z` row `e` = the output layer of episode `e`'s variant.
    pub fn write_heads(&self, variant: &[usize], z: &mut Mat) {
        z.set_shape(variant.len(), self.width());
        for (e, &v) in variant.iter().enumerate() {
            z.row_mut(e).copy_from_slice(self.head(v));
        }
    }

    // z[e] = heads[variant[e]], so dL/dheads[v] = Σ_{e of v} dL/dz[e] (accumulated).
    pub fn heads_backward(&mut self, variant: &[usize], dz: &Mat) {
        let w = self.width();
        let db = &mut self.heads.layers[0].db;
        for (e, &v) in variant.iter().enumerate() {
            for (d, g) in db[v * w..(v + 1) * w].iter_mut().zip(dz.row(e)) {
                *d += g;
            }
        }
    }

    // L = 1/(2B) Σ_e ‖adapter(x_e) − heads[v_e]‖², the heads fixed: dL/dẑ_e = (ẑ_e − heads[v_e])/B,
    // accumulated into the adapter; returns L.
    pub fn adapter_loss_and_backward(
        &mut self,
        features: &Mat,
        variant: &[usize],
        cache: &mut EncoderCache,
        dz: &mut Mat,
    ) -> f64 {
        let n = variant.len();
        assert_eq!(features.rows(), n, "one probe per episode");
        let predicted = self.adapter.forward(features, None, cache);
        dz.set_shape(n, self.width());
        let mut loss = 0.0;
        for (e, &v) in variant.iter().enumerate() {
            let target = self.head(v);
            for ((d, &p), &t) in dz.row_mut(e).iter_mut().zip(predicted.row(e)).zip(target) {
                let diff = p - t;
                loss += 0.5 * diff * diff / n as f64;
                *d = diff / n as f64;
            }
        }
        self.adapter.backward(features, cache, dz, None);
        loss
    }

    /// The networks to store, by name, in parameter order.
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        let mut nets = self.adapter.networks();
        nets.extend(self.policy.networks());
        nets.push(("flap-heads", &self.heads));
        nets
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        let mut nets = self.adapter.networks_mut();
        nets.extend(self.policy.networks_mut());
        nets.push(("flap-heads", &mut self.heads));
        nets
    }
}

impl Params for FlapNets {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.adapter.visit_mut(f);
        self.policy.visit_mut(f);
        self.heads.visit_mut(f);
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.adapter.visit(f);
        self.policy.visit(f);
        self.heads.visit(f);
    }
}
