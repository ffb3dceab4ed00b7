//! The policy: action logits from the scaled observation and the context, by one of three
//! conditionings (concatenation, FiLM of the hidden layers, FiLM of the output logits).

use crate::config::Conditioning;
use crate::data::probe::OBS_SCALE;
use crate::nn::film::{self, generator_width, FilmCache, FilmMode};
use crate::nn::{Activation, Init, Linear, Mat, MatRef, Mlp, MlpCache, Params};
use crate::rng::Rng;

/// CartPole's observation size.
pub const OBS_DIM: usize = 4;
/// Left, right.
pub const NUM_ACTIONS: usize = 2;

/// The policy network. Its input rows are always `[state / OBS_SCALE, z]`
/// ([`Policy::write_input`]); how `z` is used depends on the conditioning.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// `concat`: `4 + latent_dim → policy_hidden… → 2`; FiLM: `4 → policy_hidden… → 2`.
    pub net: Mlp,
    /// FiLM's generator `latent_dim → coefficients`, one linear layer (absent for `concat`).
    pub film: Option<Mlp>,
    conditioning: Conditioning,
    gain: f64,
}

/// What a policy forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct PolicyCache {
    mlp: MlpCache,
    film: FilmCache,
    dz: Mat,
}

impl Policy {
    /// The last layer's initial weights are scaled by `head_init` (start near uniform). FiLM's
    /// generator starts Xavier-uniform for hidden layers and at zero for the output gain (so a
    /// `film-output` policy starts as its unconditioned trunk).
    pub fn new(
        latent_dim: usize,
        hidden: &[usize],
        activation: Activation,
        head_init: f64,
        conditioning: Conditioning,
        gain: f64,
        rng: &mut Rng,
    ) -> Policy {
        let input = match conditioning {
            Conditioning::Concat => OBS_DIM + latent_dim,
            Conditioning::Film | Conditioning::FilmOutput => OBS_DIM,
        };
        let mut sizes = vec![input];
        sizes.extend(hidden);
        sizes.push(NUM_ACTIONS);
        let net = Mlp::new(&sizes, activation, head_init, rng);
        let film = Self::mode(conditioning).map(|mode| {
            let mut layer = Linear::new(
                latent_dim,
                generator_width(&net, mode),
                Init::Xavier(1.0),
                rng,
            );
            if mode == FilmMode::Output {
                layer.w.fill(0.0);
            }
            Mlp {
                layers: vec![layer],
                activation,
            }
        });
        Policy {
            net,
            film,
            conditioning,
            gain,
        }
    }

    fn mode(conditioning: Conditioning) -> Option<FilmMode> {
        match conditioning {
            Conditioning::Concat => None,
            Conditioning::Film => Some(FilmMode::Hidden),
            Conditioning::FilmOutput => Some(FilmMode::Output),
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

    // inputs is (n, 4 + latent_dim) rows of [`Policy::write_input`]; returns logits (n, 2).
    pub fn forward<'c>(&self, inputs: MatRef, cache: &'c mut PolicyCache) -> &'c Mat {
        match (&self.film, Self::mode(self.conditioning)) {
            (Some(g), Some(mode)) => {
                let latent = inputs.ncols() - OBS_DIM;
                let (x, z) = (inputs.cols(0, OBS_DIM), inputs.cols(OBS_DIM, latent));
                film::forward(
                    &self.net,
                    &g.layers[0],
                    mode,
                    self.gain,
                    x,
                    z,
                    &mut cache.film,
                )
            }
            _ => self.net.forward(inputs, &mut cache.mlp),
        }
    }

    // From dL/dlogits: accumulate parameter gradients; dL/dinputs into `dinputs` — its z
    // columns are what the context receives (the state columns are zero under FiLM).
    pub fn backward(
        &mut self,
        inputs: &Mat,
        cache: &mut PolicyCache,
        dlogits: &Mat,
        dinputs: &mut Mat,
    ) {
        match (&mut self.film, Self::mode(self.conditioning)) {
            (Some(g), Some(mode)) => {
                let latent = inputs.cols() - OBS_DIM;
                let x = inputs.cols_view(0, OBS_DIM);
                let z = inputs.cols_view(OBS_DIM, latent);
                film::backward(
                    &mut self.net,
                    &mut g.layers[0],
                    mode,
                    self.gain,
                    x,
                    z,
                    &mut cache.film,
                    dlogits,
                    &mut cache.dz,
                );
                dinputs.set_shape(inputs.rows(), inputs.cols());
                for r in 0..inputs.rows() {
                    let row = dinputs.row_mut(r);
                    row[..OBS_DIM].fill(0.0);
                    row[OBS_DIM..].copy_from_slice(cache.dz.row(r));
                }
            }
            _ => self
                .net
                .backward(inputs.view(), &mut cache.mlp, dlogits, Some(dinputs)),
        }
    }

    /// The networks to store in a checkpoint, by name, in parameter order.
    pub fn networks(&self) -> Vec<(&'static str, &Mlp)> {
        let mut nets = vec![("policy", &self.net)];
        nets.extend(self.film.iter().map(|f| ("policy-film", f)));
        nets
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        let mut nets = vec![("policy", &mut self.net)];
        nets.extend(self.film.iter_mut().map(|f| ("policy-film", f)));
        nets
    }
}

impl Params for Policy {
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
