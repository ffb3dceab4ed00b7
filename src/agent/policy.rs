//! The policy: the action distribution's parameters from the scaled observation and the
//! context, by one of four conditionings (concatenation, FiLM of the hidden layers, FiLM of
//! the output layer, `z` as the output layer). Its head is the environment's action space: a
//! softmax over the discrete actions (CartPole's two pushes, Acrobot's three torques; the
//! network's outputs are logits), or for a continuous action a diagonal
//! Gaussian whose mean is the network's output and whose log-std is a learned,
//! state-independent parameter ([`Policy::log_std`]).
//!
//! **Clipped, not squashed.** A Gaussian action is sampled unbounded and the environment
//! clips it to its bounds, as Gymnasium's Pendulum does with any torque (and CleanRL's
//! continuous PPO): the log-probability is the Gaussian's of the sampled number, exact and
//! with no Jacobian term, and the greedy action is the mean. A tanh squash would bound the
//! mean too, but its log-probability needs the `log(1 − tanh²)` correction and its greedy
//! action is not the mode of the squashed density; nothing here needs a bounded sample.

use crate::config::Conditioning;
use crate::data::probe::Scales;
use crate::env::{Act, EnvKind, Obs, MAX_ACT};
use crate::nn::film::{self, generator_width, FilmCache, FilmMode};
use crate::nn::{head, Activation, Init, Linear, Mat, MatRef, Mlp, MlpCache, Params, SMALL_DIM};
use crate::rng::Rng;
use rand_distr::{Distribution, StandardNormal};

/// CartPole's observation size.
pub const OBS_DIM: usize = 4;
/// CartPole's actions (left, right).
pub const NUM_ACTIONS: usize = 2;

/// The Gaussian head's starting log-std: σ = 1, half of Pendulum's torque limit, MountainCar's
/// whole force and ten times the point robot's step (whose clipped actions then start as
/// nearly random corners of its box: the exploration its sparse reward needs).
pub const INITIAL_LOG_STD: f64 = 0.0;

// The Gaussian losses hold a log-std gradient per action dimension in a fixed array.
const _: () = assert!(crate::nn::MAX_GAUSSIAN_DIM >= MAX_ACT);

/// The policy network. Its input rows are always `[state / obs scale, z]`
/// ([`Policy::write_input`]); how `z` is used depends on the conditioning.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// `concat`: `d + latent_dim → policy_hidden… → k`; FiLM: `d → policy_hidden… → k`, with
    /// `d` the observation width and `k` the logits (2) or the Gaussian's means (one per
    /// action dimension); `head`:
    /// the body `d → policy_hidden…` (its last layer activated here), `z` the layer after it.
    pub net: Mlp,
    /// FiLM's generator `latent_dim → coefficients`, one linear layer (absent for `concat`).
    pub film: Option<Mlp>,
    /// The Gaussian head's log-std, one per action dimension: the bias of a layer with no
    /// inputs (so a checkpoint stores it as a network, `policy-log-std`); absent for a
    /// softmax head.
    pub log_std: Option<Mlp>,
    conditioning: Conditioning,
    gain: f64,
    kind: EnvKind,
}

/// What a policy forward pass keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct PolicyCache {
    mlp: MlpCache,
    film: FilmCache,
    dz: Mat,
    /// `head`: the body's activated features, the outputs, and the backward's scratch.
    phi: Mat,
    out: Mat,
    dphi: Mat,
}

impl PolicyCache {
    fn clear_rows(&mut self) {
        self.mlp.clear_rows();
        self.film.clear_rows();
    }

    fn append_rows(&mut self, other: &PolicyCache) {
        self.mlp.append_rows(&other.mlp);
        self.film.append_rows(&other.film);
    }
}

/// The policy's activations on every step a rollout recorded, kept for the update: its loss
/// needs the policy's forward pass over all those rows, and the rollout has just computed
/// every row of it. A row's activations depend only on its input, the parameters and whether
/// the pass has more than [`SMALL_DIM`] rows (which picks the matrix products' arithmetic), so
/// the rows of lockstep steps stacked are the whole pass — the rows of steps with at most
/// [`SMALL_DIM`] episodes running once recomputed as part of a larger batch. The tape keeps
/// the inputs and parameters it saw and is used only when both are unchanged
/// ([`PolicyTape::activations`]).
#[derive(Debug, Clone, Default)]
pub struct PolicyTape {
    /// The stacked activations, and the backward pass's scratch.
    cache: PolicyCache,
    inputs: Mat,
    /// The policy's parameters, gain and conditioning when recorded.
    params: Vec<f64>,
    key: (u64, Option<(Conditioning, Activation)>),
    /// A small step's rows recomputed as part of a larger batch.
    scratch: PolicyCache,
}

impl PolicyTape {
    /// Start recording for `policy` (its current parameters).
    pub fn start(&mut self, policy: &Policy) {
        self.cache.clear_rows();
        self.inputs.set_rows(0);
        self.params.clear();
        policy.visit(&mut |p, _| self.params.extend_from_slice(p));
        self.key = policy.tape_key();
    }

    /// Record one lockstep step: `inputs` and `step`, the activations `policy.forward(inputs)`
    /// left.
    pub fn record(&mut self, policy: &Policy, inputs: MatRef, step: &PolicyCache) {
        if policy.is_head() {
            return; // its few per-row products are recomputed (`activations` says None)
        }
        let k = inputs.nrows();
        let start = self.inputs.rows();
        self.inputs.set_shape(start + k, inputs.ncols());
        for r in 0..k {
            for (c, v) in self.inputs.row_mut(start + r).iter_mut().enumerate() {
                *v = inputs.get(r, c);
            }
        }
        if k > SMALL_DIM {
            self.cache.append_rows(step);
        } else {
            policy.forward_in_batch(inputs, &mut self.scratch, usize::MAX);
            self.cache.append_rows(&self.scratch);
        }
    }

    /// The activations of `policy.forward(inputs)` — when the tape holds exactly them (the
    /// same inputs and parameters, more than [`SMALL_DIM`] rows); `None` otherwise.
    pub fn activations(&mut self, policy: &Policy, inputs: &Mat) -> Option<&mut PolicyCache> {
        let rows = inputs.rows();
        if rows <= SMALL_DIM
            || policy.is_head()
            || self.key != policy.tape_key()
            || !bits_equal(self.inputs.as_slice(), inputs.as_slice())
            || self.inputs.cols() != inputs.cols()
        {
            return None;
        }
        let mut offset = 0;
        let mut same = true;
        policy.visit(&mut |p, _| {
            let end = offset + p.len();
            same &= self
                .params
                .get(offset..end)
                .is_some_and(|q| bits_equal(p, q));
            offset = end;
        });
        (same && offset == self.params.len()).then_some(&mut self.cache)
    }
}

fn bits_equal(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

impl Policy {
    /// The last layer's initial weights are scaled by `head_init` (start near uniform). FiLM's
    /// generator starts Xavier-uniform for hidden layers and at zero for the output gain (so a
    /// `film-output` policy starts as its unconditioned trunk).
    #[allow(clippy::too_many_arguments)] // the policy's shape, each a config field
    pub fn new(
        kind: EnvKind,
        latent_dim: usize,
        hidden: &[usize],
        activation: Activation,
        head_init: f64,
        conditioning: Conditioning,
        gain: f64,
        rng: &mut Rng,
    ) -> Policy {
        let obs = kind.obs_dim();
        let input = match conditioning {
            Conditioning::Concat => obs + latent_dim,
            Conditioning::Film | Conditioning::FilmOutput | Conditioning::Head => obs,
        };
        let outputs = kind.action_outputs();
        let mut sizes = vec![input];
        sizes.extend(hidden);
        let net = if conditioning == Conditioning::Head {
            // The body ends at its last hidden layer (Xavier: `z` is the head).
            assert!(
                !hidden.is_empty(),
                "a head conditioning needs a hidden layer"
            );
            Mlp::new(&sizes, activation, 1.0, rng)
        } else {
            sizes.push(outputs);
            Mlp::new(&sizes, activation, head_init, rng)
        };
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
        // No inputs: nothing is drawn, so the other networks' draws are untouched.
        let log_std = kind.continuous().then(|| {
            let mut layer = Linear::new(0, outputs, Init::Xavier(1.0), rng);
            layer.b.fill(INITIAL_LOG_STD);
            Mlp {
                layers: vec![layer],
                activation,
            }
        });
        Policy {
            net,
            film,
            log_std,
            conditioning,
            gain,
            kind,
        }
    }

    /// Numbers per observation in the input rows.
    pub fn obs_dim(&self) -> usize {
        self.kind.obs_dim()
    }

    /// The head's outputs per row: the logits (one per action) or the Gaussian's means (one
    /// per action dimension).
    pub fn outputs(&self) -> usize {
        self.kind.action_outputs()
    }

    /// Whether `z` is the output layer (`conditioning = "head"`).
    pub fn is_head(&self) -> bool {
        self.conditioning == Conditioning::Head
    }

    /// The Gaussian head's log-std per action dimension (`None`: a softmax head).
    pub fn log_std(&self) -> Option<&[f64]> {
        self.log_std.as_ref().map(|m| m.layers[0].b.as_slice())
    }

    /// An action from one row of the head's outputs: for a softmax, an index from its logits
    /// ([`super::choose`]); for the Gaussian, the mean (greedy) or `μ + σ ε`, `ε ~ N(0, 1)`
    /// from `rng`.
    pub fn act(&self, out: &[f64], mode: super::ActionMode, rng: &mut Rng) -> Act {
        match self.log_std() {
            None => Act::Discrete(super::choose(out, mode, rng)),
            Some(log_std) => {
                let mut a = [0.0; MAX_ACT];
                for (j, u) in a[..log_std.len()].iter_mut().enumerate() {
                    *u = match mode {
                        super::ActionMode::Greedy => out[j],
                        super::ActionMode::Sample => {
                            let e: f64 = StandardNormal.sample(rng);
                            out[j] + log_std[j].exp() * e
                        }
                    };
                }
                Act::Continuous(a)
            }
        }
    }

    /// `log π(a)` under one row of the head's outputs.
    pub fn log_prob(&self, out: &[f64], a: Act) -> f64 {
        match self.log_std() {
            None => super::sampler::log_prob(out, a.index()),
            // A diagonal Gaussian: the dimensions' log-densities add.
            Some(log_std) => {
                let Act::Continuous(u) = a else {
                    unreachable!("{a:?} under a Gaussian head")
                };
                (0..log_std.len())
                    .map(|j| crate::nn::gaussian_log_prob(out[j], log_std[j], u[j]))
                    .fold(0.0, |sum, lp| sum + lp)
            }
        }
    }

    /// What besides the parameters a forward pass depends on.
    fn tape_key(&self) -> (u64, Option<(Conditioning, Activation)>) {
        (
            self.gain.to_bits(),
            Some((self.conditioning, self.net.activation)),
        )
    }

    fn mode(conditioning: Conditioning) -> Option<FilmMode> {
        match conditioning {
            Conditioning::Concat | Conditioning::Head => None,
            Conditioning::Film => Some(FilmMode::Hidden),
            Conditioning::FilmOutput => Some(FilmMode::Output),
        }
    }

    /// The input row: the scaled observation, then `z`.
    pub fn write_input(&self, obs: &Obs, z: &[f64], row: &mut [f64]) {
        let d = self.obs_dim();
        assert_eq!(row.len(), d + z.len(), "policy input width");
        let scale = &Scales::of(self.kind).obs;
        for k in 0..d {
            row[k] = obs[k] / scale[k];
        }
        row[d..].copy_from_slice(z);
    }

    // inputs is (n, d + latent_dim) rows of [`Policy::write_input`]; returns the head's
    // outputs (n, k): logits, or the Gaussian's means.
    pub fn forward<'c>(&self, inputs: MatRef, cache: &'c mut PolicyCache) -> &'c Mat {
        self.forward_in_batch(inputs, cache, inputs.nrows())
    }

    /// [`Policy::forward`] of `inputs`' rows as part of a batch of `batch_rows` rows: the bits
    /// the whole batch's pass gives them.
    pub fn forward_in_batch<'c>(
        &self,
        inputs: MatRef,
        cache: &'c mut PolicyCache,
        batch_rows: usize,
    ) -> &'c Mat {
        if self.is_head() {
            let d = self.obs_dim();
            let (x, z) = (inputs.cols(0, d), inputs.cols(d, inputs.ncols() - d));
            let h = self.net.forward_in_batch(x, &mut cache.mlp, batch_rows);
            cache.phi.copy_from(h);
            self.net.activation.forward(cache.phi.as_mut_slice());
            head::forward(&cache.phi, z, self.outputs(), &mut cache.out);
            return &cache.out;
        }
        match (&self.film, Self::mode(self.conditioning)) {
            (Some(g), Some(mode)) => {
                let d = self.obs_dim();
                let latent = inputs.ncols() - d;
                let (x, z) = (inputs.cols(0, d), inputs.cols(d, latent));
                film::forward_in_batch(
                    &self.net,
                    &g.layers[0],
                    mode,
                    self.gain,
                    x,
                    z,
                    &mut cache.film,
                    batch_rows,
                )
            }
            _ => self
                .net
                .forward_in_batch(inputs, &mut cache.mlp, batch_rows),
        }
    }

    /// The logits of the forward pass `cache` holds.
    pub fn logits<'c>(&self, cache: &'c PolicyCache) -> &'c Mat {
        if self.is_head() {
            return &cache.out;
        }
        match self.film {
            Some(_) => cache.film.output(),
            None => cache.mlp.output(),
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
        if self.is_head() {
            let d = self.obs_dim();
            let latent = inputs.cols() - d;
            let PolicyCache {
                mlp, phi, dphi, dz, ..
            } = cache;
            // y = W(z)·φ + b(z): dz from φ, dφ from W(z); then φ = f(a): da = dφ ⊙ f'(φ).
            head::backward(phi, inputs.cols_view(d, latent), dlogits, dz, dphi);
            self.net
                .activation
                .backward(phi.as_slice(), dphi.as_mut_slice());
            self.net.backward(inputs.cols_view(0, d), mlp, dphi, None);
            dinputs.set_shape(inputs.rows(), inputs.cols());
            for r in 0..inputs.rows() {
                let row = dinputs.row_mut(r);
                row[..d].fill(0.0);
                row[d..].copy_from_slice(dz.row(r));
            }
            return;
        }
        match (&mut self.film, Self::mode(self.conditioning)) {
            (Some(g), Some(mode)) => {
                let d = self.kind.obs_dim();
                let latent = inputs.cols() - d;
                let x = inputs.cols_view(0, d);
                let z = inputs.cols_view(d, latent);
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
                    row[..d].fill(0.0);
                    row[d..].copy_from_slice(cache.dz.row(r));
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
        nets.extend(self.log_std.iter().map(|f| ("policy-log-std", f)));
        nets
    }

    pub fn networks_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        let mut nets = vec![("policy", &mut self.net)];
        nets.extend(self.film.iter_mut().map(|f| ("policy-film", f)));
        nets.extend(self.log_std.iter_mut().map(|f| ("policy-log-std", f)));
        nets
    }
}

// The order of `networks`, without its allocation (the tape visits the parameters per batch).
impl Params for Policy {
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64])) {
        self.net.visit_mut(f);
        if let Some(film) = &mut self.film {
            film.visit_mut(f);
        }
        if let Some(log_std) = &mut self.log_std {
            log_std.visit_mut(f);
        }
    }

    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64])) {
        self.net.visit(f);
        if let Some(film) = &self.film {
            film.visit(f);
        }
        if let Some(log_std) = &self.log_std {
            log_std.visit(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The two-dimensional Gaussian head: greedy acts are the means, sampled ones `μ_j + σ_j ε_j`
    /// in dimension order from one stream, and `log π` adds the dimensions' densities.
    #[test]
    fn a_two_dimensional_head_acts_and_scores_each_dimension() {
        let mut rng = Rng::seed_from_u64(0);
        let mut p = Policy::new(
            EnvKind::PointRobot,
            2,
            &[4],
            Activation::Tanh,
            1.0,
            Conditioning::Concat,
            1.0,
            &mut rng,
        );
        assert_eq!(p.outputs(), 2);
        p.log_std.as_mut().unwrap().layers[0].b = vec![-1.0, 0.5];
        let out = [0.3, -0.2];
        let greedy = p.act(&out, super::super::ActionMode::Greedy, &mut rng);
        assert_eq!(greedy, Act::Continuous([0.3, -0.2]));
        let (mut r1, mut r2) = (Rng::seed_from_u64(5), Rng::seed_from_u64(5));
        let a = p.act(&out, super::super::ActionMode::Sample, &mut r1);
        let (e0, e1): (f64, f64) = (
            StandardNormal.sample(&mut r2),
            StandardNormal.sample(&mut r2),
        );
        let want = [0.3 + (-1.0f64).exp() * e0, -0.2 + 0.5f64.exp() * e1];
        assert_eq!(a, Act::Continuous(want));
        let lp = p.log_prob(&out, a);
        let by_hand = crate::nn::gaussian_log_prob(0.3, -1.0, want[0])
            + crate::nn::gaussian_log_prob(-0.2, 0.5, want[1]);
        assert!((lp - by_hand).abs() < 1e-12, "{lp} vs {by_hand}");
    }
}
