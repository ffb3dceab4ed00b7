//! Context encoders: a batch of encoder inputs (probe features, or an oracle's parameters) →
//! one context `z` per row. One enum of networks (flat MLP, deep sets, PEARL, GRU), each
//! forward above its backward, and an optional squashing of `z`. The PEARL encoder is
//! probabilistic: its `z` is a sample of a Gaussian posterior ([`super::posterior`]) for a
//! given noise, or the posterior mean.

use super::posterior::GaussianPosterior;
use crate::config::{EncoderKind, Squash};
use crate::nn::{Activation, Gru, GruCache, Mat, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// The network of an encoder.
#[derive(Debug, Clone, PartialEq)]
pub enum EncoderNet {
    /// The paper's: one MLP over the whole input row (for a probe, its transitions flattened in
    /// order): `width → encoder_hidden… → latent_dim`, linear output.
    Flat(Mlp),
    /// Deep sets: `φ` on every transition's features (`per_step → encoder_hidden…`, linear
    /// last), averaged over the `steps` transitions, the activation, then a linear `ρ` to
    /// `latent_dim`. Order-free; one set of weights for every transition.
    Set { phi: Mlp, rho: Mlp, steps: usize },
    /// PEARL: `φ` on every transition (`per_step → encoder_hidden… → 2·latent_dim`, linear
    /// last) gives a Gaussian factor `N(m_t, σ²_t)`, `σ²_t = 1e-7 + softplus(s_t)`; the
    /// posterior is their product and `z = μ + σ ⊙ ε` (training) or `μ` (evaluation). Any
    /// number of transitions (`steps` is only the input width's), in any order.
    Pearl { phi: Mlp, steps: usize },
    /// A GRU ([`crate::nn::gru`], `h_0 = 0`) over the `steps` transitions in order, then a
    /// linear `head` on the last state `h_T` to `latent_dim`. Every width of `encoder_hidden`
    /// but the last is a layer of `embed`, an MLP on each transition's features with the
    /// activation after every layer (none for a single width: the features go in as they are);
    /// the last width is the GRU's.
    Gru {
        embed: Option<Mlp>,
        gru: Gru,
        head: Mlp,
        steps: usize,
    },
}

/// An encoder: its network, then an optional squashing of `z`.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoder {
    pub net: EncoderNet,
    pub squash: Squash,
}

/// What an encoder's forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct EncoderCache {
    /// The flat MLP's, or `φ`'s.
    mlp: MlpCache,
    /// `ρ`'s, or the GRU's head's.
    rho: MlpCache,
    gru: GruCache,
    /// The set encoder's pooled, activated features `(B, width)`.
    pooled: Mat,
    /// `dL/d(pooled)`, or `dL/dh_T` for the GRU.
    dpooled: Mat,
    /// The GRU's embedded transitions `(B, T·width)` after the activation, and their gradient.
    embedded: Mat,
    dembedded: Mat,
    dphi: Mat,
    du: Mat,
    /// The PEARL encoder's posterior and its `z`.
    posterior: GaussianPosterior,
    z: Mat,
    /// A context-free agent's all-zero contexts ([`crate::agent::Agent::encode`]).
    pub(super) zero: Mat,
}

impl EncoderCache {
    /// The GRU's cache (also RL²'s probe pass: [`crate::agent::Agent::encode`]).
    pub(crate) fn gru_mut(&mut self) -> &mut GruCache {
        &mut self.gru
    }
}

impl Encoder {
    /// An encoder of `width`-number rows (a set or GRU encoder: `steps` transitions of
    /// `width / steps`); the last layer's initial weights are scaled by `head_init`.
    #[allow(clippy::too_many_arguments)] // one value per field of the agent config it reads
    pub fn new(
        kind: EncoderKind,
        width: usize,
        steps: usize,
        hidden: &[usize],
        latent_dim: usize,
        activation: Activation,
        head_init: f64,
        squash: Squash,
        rng: &mut Rng,
    ) -> Encoder {
        let net = match kind {
            EncoderKind::Flat => {
                let mut sizes = vec![width];
                sizes.extend(hidden);
                sizes.push(latent_dim);
                EncoderNet::Flat(Mlp::new(&sizes, activation, head_init, rng))
            }
            EncoderKind::Set => {
                let mut sizes = vec![width / steps];
                sizes.extend(hidden);
                let phi = Mlp::new(&sizes, activation, 1.0, rng);
                let pooled = *hidden.last().expect("validated: a set encoder has a width");
                let rho = Mlp::new(&[pooled, latent_dim], activation, head_init, rng);
                EncoderNet::Set { phi, rho, steps }
            }
            EncoderKind::Pearl => {
                let mut sizes = vec![width / steps];
                sizes.extend(hidden);
                sizes.push(2 * latent_dim);
                let phi = Mlp::new(&sizes, activation, head_init, rng);
                EncoderNet::Pearl { phi, steps }
            }
            EncoderKind::Gru => {
                let (&h, layers) = hidden
                    .split_last()
                    .expect("validated: a gru encoder has a width");
                let embed = (!layers.is_empty()).then(|| {
                    let sizes = [&[width / steps][..], layers].concat();
                    Mlp::new(&sizes, activation, 1.0, rng)
                });
                let gru_in = layers.last().copied().unwrap_or(width / steps);
                let gru = Gru::new(gru_in, h, rng);
                let head = Mlp::new(&[h, latent_dim], activation, head_init, rng);
                EncoderNet::Gru {
                    embed,
                    gru,
                    head,
                    steps,
                }
            }
        };
        Encoder { net, squash }
    }

    pub fn latent_dim(&self) -> usize {
        match &self.net {
            EncoderNet::Flat(m) => m.outputs(),
            EncoderNet::Set { rho, .. } => rho.outputs(),
            EncoderNet::Pearl { phi, .. } => phi.outputs() / 2,
            EncoderNet::Gru { head, .. } => head.outputs(),
        }
    }

    /// Whether `z` is a posterior's sample (the noise given to [`Encoder::forward`] matters).
    pub fn is_probabilistic(&self) -> bool {
        matches!(self.net, EncoderNet::Pearl { .. })
    }

    /// The posterior `(μ, σ)`, each `(B, latent_dim)`, of the last forward pass of a
    /// probabilistic encoder (before any squash of `z`).
    pub fn posterior<'c>(&self, cache: &'c EncoderCache) -> Option<(&'c Mat, &'c Mat)> {
        self.is_probabilistic()
            .then_some((&cache.posterior.mu, &cache.posterior.sigma))
    }

    /// Whether the encoder reads any whole number of transitions (set, PEARL, GRU), so several
    /// probes can be joined into one input row; the flat MLP reads exactly one probe.
    pub fn any_length(&self) -> bool {
        !matches!(self.net, EncoderNet::Flat(_))
    }

    /// Numbers per transition of a variable-length encoder's input.
    pub fn per_step(&self) -> usize {
        match &self.net {
            EncoderNet::Flat(m) => m.inputs(),
            EncoderNet::Set { phi, .. } | EncoderNet::Pearl { phi, .. } => phi.inputs(),
            EncoderNet::Gru { embed, gru, .. } => embed.as_ref().map_or(gru.inputs(), Mlp::inputs),
        }
    }

    /// Width of one input row.
    pub fn input_width(&self) -> usize {
        match &self.net {
            EncoderNet::Flat(m) => m.inputs(),
            EncoderNet::Set { phi, steps, .. } | EncoderNet::Pearl { phi, steps } => {
                phi.inputs() * steps
            }
            EncoderNet::Gru { steps, .. } => self.per_step() * steps,
        }
    }

    // inputs is (B, input_width), one probe (or oracle row) per row; returns z (B, latent_dim).
    // `noise` (B, latent_dim) is the ε of a probabilistic encoder's sample (None: the mean);
    // deterministic encoders ignore it. PEARL takes any whole number of transitions per row.
    pub fn forward<'c>(
        &self,
        inputs: &Mat,
        noise: Option<&Mat>,
        cache: &'c mut EncoderCache,
    ) -> &'c mut Mat {
        let z = match &self.net {
            EncoderNet::Flat(m) => {
                m.forward(inputs.view(), &mut cache.mlp);
                cache.mlp.output_mut()
            }
            EncoderNet::Set { phi, rho, .. } => {
                // p_b = (1/T) Σ_t φ(x_{b,t}), h = f(p), z = ρ(h); any whole number T of
                // transitions (several probes' are pooled the same way).
                let (b, t) = (inputs.rows(), inputs.cols() / phi.inputs());
                let per = phi.inputs();
                let feats = phi.forward(inputs.reshaped(b * t, per), &mut cache.mlp);
                let width = feats.cols();
                cache.pooled.set_shape(b, width);
                cache.pooled.fill(0.0);
                for r in 0..b * t {
                    let src = feats.row(r);
                    for (p, v) in cache.pooled.row_mut(r / t).iter_mut().zip(src) {
                        *p += v / t as f64;
                    }
                }
                phi.activation.forward(cache.pooled.as_mut_slice());
                rho.forward(cache.pooled.view(), &mut cache.rho);
                cache.rho.output_mut()
            }
            EncoderNet::Pearl { phi, .. } => {
                // Factors [m_t, s_t] = φ(x_{b,t}); z = μ + σ ⊙ ε of their product.
                let (b, per) = (inputs.rows(), phi.inputs());
                let t = inputs.cols() / per;
                assert_eq!(t * per, inputs.cols(), "whole transitions");
                let factors = phi.forward(inputs.reshaped(b * t, per), &mut cache.mlp);
                cache.posterior.forward(factors, t, noise, &mut cache.z);
                &mut cache.z
            }
            EncoderNet::Gru {
                embed, gru, head, ..
            } => {
                // e_t = f(embed(x_t)) (or x_t), h_T = GRU(e_1 … e_T), z = head(h_T); any whole
                // number T of transitions.
                let h = match embed {
                    None => gru.forward(inputs, inputs.cols() / gru.inputs(), &mut cache.gru),
                    Some(embed) => {
                        let (b, per) = (inputs.rows(), embed.inputs());
                        let t = inputs.cols() / per;
                        let e = embed.forward(inputs.reshaped(b * t, per), &mut cache.mlp);
                        // (B·T, width) rows in order are the (B, T·width) sequence rows.
                        cache.embedded.set_shape(b, t * e.cols());
                        cache.embedded.as_mut_slice().copy_from_slice(e.as_slice());
                        embed.activation.forward(cache.embedded.as_mut_slice());
                        gru.forward(&cache.embedded, t, &mut cache.gru)
                    }
                };
                head.forward(h.view(), &mut cache.rho);
                cache.rho.output_mut()
            }
        };
        if self.squash == Squash::Tanh {
            Activation::Tanh.forward(z.as_mut_slice());
        }
        z
    }

    // From dL/dz (B, latent_dim), and for PEARL optionally dL/dμ, dL/dσ of a loss on the
    // posterior itself: accumulate the encoder's parameter gradients. The squash z = tanh(u)
    // is undone first: du = dz ⊙ (1 − z²).
    pub fn backward(
        &mut self,
        inputs: &Mat,
        cache: &mut EncoderCache,
        dz: &Mat,
        dposterior: Option<(&Mat, &Mat)>,
    ) {
        cache.du.copy_from(dz);
        if self.squash == Squash::Tanh {
            let z = match &self.net {
                EncoderNet::Flat(_) => cache.mlp.output(),
                EncoderNet::Set { .. } | EncoderNet::Gru { .. } => cache.rho.output(),
                EncoderNet::Pearl { .. } => &cache.z,
            };
            Activation::Tanh.backward(z.as_slice(), cache.du.as_mut_slice());
        }
        match &mut self.net {
            EncoderNet::Flat(m) => m.backward(inputs.view(), &mut cache.mlp, &cache.du, None),
            EncoderNet::Set { phi, rho, .. } => {
                // dh = ρ'ᵀ du; dp = dh ⊙ f'(h); each φ(x_{b,t}) receives dp_b / T.
                let (b, t) = (inputs.rows(), inputs.cols() / phi.inputs());
                rho.backward(
                    cache.pooled.view(),
                    &mut cache.rho,
                    &cache.du,
                    Some(&mut cache.dpooled),
                );
                phi.activation
                    .backward(cache.pooled.as_slice(), cache.dpooled.as_mut_slice());
                cache.dphi.set_shape(b * t, cache.pooled.cols());
                for r in 0..b * t {
                    let src = cache.dpooled.row(r / t);
                    for (d, s) in cache.dphi.row_mut(r).iter_mut().zip(src) {
                        *d = s / t as f64;
                    }
                }
                let per = phi.inputs();
                phi.backward(
                    inputs.reshaped(b * t, per),
                    &mut cache.mlp,
                    &cache.dphi,
                    None,
                );
            }
            EncoderNet::Pearl { phi, .. } => {
                // Through the sample and the product into the factors, then φ.
                let (b, per) = (inputs.rows(), phi.inputs());
                let t = inputs.cols() / per;
                let factors = cache.mlp.output();
                let (du, dfactors) = (&cache.du, &mut cache.dphi);
                cache
                    .posterior
                    .backward(factors, t, du, dposterior, dfactors);
                phi.backward(
                    inputs.reshaped(b * t, per),
                    &mut cache.mlp,
                    &cache.dphi,
                    None,
                );
            }
            EncoderNet::Gru {
                embed, gru, head, ..
            } => {
                // dh_T = headᵀ du, then backprop through time (nn::gru) and, with an
                // embedding, de = dGRU/dinput ⊙ f'(e) into it.
                let h = cache.gru.output();
                head.backward(
                    h.view(),
                    &mut cache.rho,
                    &cache.du,
                    Some(&mut cache.dpooled),
                );
                match embed {
                    None => gru.backward(&mut cache.gru, &cache.dpooled, None),
                    Some(embed) => {
                        gru.backward(&mut cache.gru, &cache.dpooled, Some(&mut cache.dembedded));
                        embed
                            .activation
                            .backward(cache.embedded.as_slice(), cache.dembedded.as_mut_slice());
                        let (b, per) = (inputs.rows(), embed.inputs());
                        let t = inputs.cols() / per;
                        cache.dphi.set_shape(b * t, embed.outputs());
                        cache
                            .dphi
                            .as_mut_slice()
                            .copy_from_slice(cache.dembedded.as_slice());
                        embed.backward(
                            inputs.reshaped(b * t, per),
                            &mut cache.mlp,
                            &cache.dphi,
                            None,
                        );
                    }
                }
            }
        }
    }

    /// The networks to store in a checkpoint, by name, in parameter order.
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        match &self.net {
            EncoderNet::Flat(m) => vec![("encoder", m)],
            EncoderNet::Set { phi, rho, .. } => vec![("encoder-phi", phi), ("encoder-rho", rho)],
            EncoderNet::Pearl { phi, .. } => vec![("encoder-factors", phi)],
            EncoderNet::Gru {
                embed, gru, head, ..
            } => {
                let mut v: Vec<(&'static str, &Mlp)> =
                    embed.iter().map(|m| ("encoder-gru-embed", m)).collect();
                v.extend([
                    ("encoder-gru-z", &gru.update),
                    ("encoder-gru-r", &gru.reset),
                    ("encoder-gru-n", &gru.candidate),
                    ("encoder-head", head),
                ]);
                v
            }
        }
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        match &mut self.net {
            EncoderNet::Flat(m) => vec![("encoder", m)],
            EncoderNet::Set { phi, rho, .. } => vec![("encoder-phi", phi), ("encoder-rho", rho)],
            EncoderNet::Pearl { phi, .. } => vec![("encoder-factors", phi)],
            EncoderNet::Gru {
                embed, gru, head, ..
            } => {
                let mut v: Vec<(&'static str, &mut Mlp)> =
                    embed.iter_mut().map(|m| ("encoder-gru-embed", m)).collect();
                v.extend([
                    ("encoder-gru-z", &mut gru.update),
                    ("encoder-gru-r", &mut gru.reset),
                    ("encoder-gru-n", &mut gru.candidate),
                    ("encoder-head", head),
                ]);
                v
            }
        }
    }
}

impl Params for Encoder {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        for (_, net) in self.networks_mut() {
            net.visit_mut(f);
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        for (_, net) in self.networks() {
            net.visit(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{assert_grad_close, numeric_grad, probe_loss, random_mat};
    use rand::SeedableRng;

    fn encoder(kind: EncoderKind, squash: Squash, activation: Activation) -> Encoder {
        encoder_with(kind, &[5, 6], squash, activation)
    }

    fn encoder_with(
        kind: EncoderKind,
        hidden: &[usize],
        squash: Squash,
        activation: Activation,
    ) -> Encoder {
        let mut rng = Rng::seed_from_u64(4);
        Encoder::new(kind, 12, 3, hidden, 3, activation, 1.0, squash, &mut rng)
    }

    /// Every network, both squashes: parameters against central differences. For PEARL with a
    /// fixed ε, and a loss on the posterior's μ and σ as well as on z; the GRU with an
    /// embedding (two widths) and without (one).
    #[test]
    fn encoder_gradcheck() {
        let seeded = |s: u64| rand_chacha::ChaCha8Rng::seed_from_u64(s);
        let eps = random_mat(4, 3, &mut seeded(7));
        let (cmu, csig) = (
            random_mat(4, 3, &mut seeded(8)),
            random_mat(4, 3, &mut seeded(9)),
        );
        for (kind, hidden) in [
            (EncoderKind::Flat, &[5, 6][..]),
            (EncoderKind::Set, &[5, 6]),
            (EncoderKind::Pearl, &[5, 6]),
            (EncoderKind::Gru, &[5, 6]),
            (EncoderKind::Gru, &[6]),
        ] {
            for squash in [Squash::None, Squash::Tanh] {
                let mut enc = encoder_with(kind, hidden, squash, Activation::Relu);
                let pearl = enc.is_probabilistic();
                let noise = pearl.then_some(&eps);
                let dpost = pearl.then_some((&cmu, &csig));
                let x = random_mat(4, 12, &mut seeded(5));
                let c = random_mat(4, 3, &mut seeded(6));
                let mut cache = EncoderCache::default();
                enc.forward(&x, noise, &mut cache);
                enc.backward(&x, &mut cache, &c, dpost);
                let mut p = enc.flat_params();
                let mut e2 = enc.clone();
                let num = numeric_grad(&mut p, 1e-5, |p| {
                    e2.set_flat_params(p).unwrap();
                    let mut cache = EncoderCache::default();
                    let loss = probe_loss(e2.forward(&x, noise, &mut cache), &c);
                    match e2.posterior(&cache) {
                        Some((mu, sigma)) => loss + probe_loss(mu, &cmu) + probe_loss(sigma, &csig),
                        None => loss,
                    }
                });
                let what = format!("{kind:?} {hidden:?} {squash:?}");
                assert_grad_close(&what, &enc.flat_grads(), &num, 1e-6);
            }
        }
    }

    /// Set and PEARL encoders do not care about the order of the transitions (PEARL's sample
    /// neither, for a fixed ε).
    #[test]
    fn set_and_pearl_encoders_are_order_free() {
        let eps = random_mat(1, 3, &mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
        for kind in [EncoderKind::Set, EncoderKind::Pearl] {
            let enc = encoder(kind, Squash::None, Activation::Tanh);
            let x = random_mat(1, 12, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
            let mut swapped = x.clone();
            swapped.as_mut_slice().rotate_left(4); // transitions 1, 2, 0
            let noise = enc.is_probabilistic().then_some(&eps);
            let mut cache = EncoderCache::default();
            let a = enc.forward(&x, noise, &mut cache).clone();
            let b = enc.forward(&swapped, noise, &mut cache).clone();
            for (u, v) in a.as_slice().iter().zip(b.as_slice()) {
                assert!((u - v).abs() < 1e-12, "{kind:?}");
            }
        }
    }

    /// N-shot: the set encoder reads two probes joined as one set, so a probe joined with
    /// itself gives the same z and the order of the probes does not matter; the GRU reads
    /// the longer sequence.
    #[test]
    fn set_and_gru_encoders_read_joined_probes() {
        let seeded = |s: u64| rand_chacha::ChaCha8Rng::seed_from_u64(s);
        let (a, b) = (
            random_mat(1, 12, &mut seeded(5)),
            random_mat(1, 12, &mut seeded(6)),
        );
        let join = |x: &Mat, y: &Mat| Mat::from_rows(1, 24, [x.row(0), y.row(0)].concat());
        let mut cache = EncoderCache::default();
        let set = encoder(EncoderKind::Set, Squash::None, Activation::Tanh);
        let one = set.forward(&a, None, &mut cache).clone();
        let twice = set.forward(&join(&a, &a), None, &mut cache).clone();
        let ab = set.forward(&join(&a, &b), None, &mut cache).clone();
        let ba = set.forward(&join(&b, &a), None, &mut cache).clone();
        for (u, v) in one.as_slice().iter().zip(twice.as_slice()) {
            assert!((u - v).abs() < 1e-12);
        }
        for (u, v) in ab.as_slice().iter().zip(ba.as_slice()) {
            assert!((u - v).abs() < 1e-12);
        }
        assert_ne!(ab, one);
        let gru = encoder(EncoderKind::Gru, Squash::None, Activation::Tanh);
        let one = gru.forward(&a, None, &mut cache).clone();
        let ab = gru.forward(&join(&a, &b), None, &mut cache).clone();
        assert_eq!(ab.cols(), one.cols());
        assert_ne!(ab, one);
    }

    /// PEARL reads any number of transitions; every one more narrows the posterior in every
    /// dimension, and without noise z is the posterior mean.
    #[test]
    fn pearl_posterior_narrows_with_every_transition() {
        let enc = encoder(EncoderKind::Pearl, Squash::None, Activation::Tanh);
        let x = random_mat(2, 12, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let mut cache = EncoderCache::default();
        let mut last: Option<Mat> = None;
        for k in 1..=3 {
            let prefix: Vec<f64> = (0..2).flat_map(|r| x.row(r)[..4 * k].to_vec()).collect();
            let z = enc
                .forward(&Mat::from_rows(2, 4 * k, prefix), None, &mut cache)
                .clone();
            let (mu, sigma) = enc.posterior(&cache).unwrap();
            assert_eq!(&z, mu);
            if let Some(prev) = &last {
                for (a, b) in sigma.as_slice().iter().zip(prev.as_slice()) {
                    assert!(a < b, "σ must shrink: {a} vs {b}");
                }
            }
            last = Some(sigma.clone());
        }
        assert!(encoder(EncoderKind::Set, Squash::None, Activation::Tanh)
            .posterior(&cache)
            .is_none());
    }

    /// A GRU encoder reads the transitions in order; its checkpoint names are its gates' (and
    /// its embedding's: every width but the last is a layer of it).
    #[test]
    fn gru_encoder_depends_on_the_order() {
        let mut rng = Rng::seed_from_u64(4);
        let enc = Encoder::new(
            EncoderKind::Gru,
            12,
            3,
            &[5, 6],
            3,
            Activation::Tanh,
            1.0,
            Squash::None,
            &mut rng,
        );
        let names: Vec<_> = enc
            .networks()
            .iter()
            .map(|(n, m)| (*n, m.sizes()))
            .collect();
        assert_eq!(
            names,
            [
                ("encoder-gru-embed", vec![4, 5]),
                ("encoder-gru-z", vec![11, 6]),
                ("encoder-gru-r", vec![11, 6]),
                ("encoder-gru-n", vec![11, 6]),
                ("encoder-head", vec![6, 3]),
            ]
        );
        assert_eq!(enc.input_width(), 12);
        let x = random_mat(1, 12, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let mut swapped = x.clone();
        swapped.as_mut_slice().rotate_left(4);
        let mut cache = EncoderCache::default();
        let a = enc.forward(&x, None, &mut cache).clone();
        let b = enc.forward(&swapped, None, &mut cache).clone();
        assert!(a
            .as_slice()
            .iter()
            .zip(b.as_slice())
            .any(|(u, v)| (u - v).abs() > 1e-6));
    }
}
