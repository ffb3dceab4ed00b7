//! Network layers with hand-written backprop on nalgebra, in `f64`. Knows nothing of agents or
//! training.
//!
//! Conventions (llm.c style):
//! - Batches are row-major: row `i` of an `(n, d)` [`Mat`] is sample `i`.
//! - Every `forward` sits directly above its `backward`. Forward stores what backward needs
//!   (a layer's input or output); backward *accumulates* (`+=`) into gradient buffers and never
//!   touches the weights. [`Params::zero_grad`] clears them; the optimizer applies them.
//! - Matrix products go through [`gemm`] on strided views, so transposes are free and nothing
//!   is allocated once the buffers have reached their working size.
//! - Every backward is checked against central differences ([`gradcheck`], tests only).

pub mod activation;
pub mod film;
#[cfg(test)]
pub(crate) mod gradcheck;
pub mod gru;
pub mod head;
mod kernel;
pub mod linear;
pub mod loss;
pub mod mat;
pub mod mlp;
pub mod optim;
pub mod params;
pub mod simd;
mod storage;
mod wide;

pub use activation::{tanh, Activation};
pub use film::{FilmCache, FilmMode};
pub use gru::{Gru, GruCache, GruStep};
pub use linear::{Init, Linear};
pub use loss::{
    argmax, clipped_surrogate_loss, gaussian_clipped_surrogate_loss, gaussian_log_prob,
    gaussian_policy_gradient_loss, log_softmax, policy_gradient_loss, PolicyLoss, SurrogateLoss,
    MAX_GAUSSIAN_DIM,
};
pub use mat::{
    gemm, gemm_in_batch, gemm_part, simd_level, Mat, MatRef, View, ViewMut, INNER_BLOCK, SMALL_DIM,
};
pub use mlp::{Mlp, MlpCache};
pub use optim::{clip_grad_norm, Adam};
pub use params::Params;
