//! metarl: context-based meta-reinforcement learning on classic-control tasks (CartPole first)
//! whose physics hides in parameters the agent never sees.
//!
//! The map, lower layers first:
//! - [`rng`] — seeding: named ChaCha8 streams from one seed.
//! - [`error`] — the error type.
//! - [`hint`] — "did you mean" for misspelt names in messages.
//! - [`stats`] — means, spreads and confidence intervals, named for what they are.
//! - [`env`] — Gymnasium-exact CartPole, Pendulum, Acrobot and MountainCarContinuous, and
//!   VariBAD's grid navigation, each with its table of hidden parameters.
//! - [`nn`] — matrices, layers, losses and Adam with hand-written backprop.
//! - [`config`] — experiment configuration, its parsing and validation, and the field reference.
//! - [`data`] — what experience looks like: the probe and the encoder's input layout, a batch's
//!   steps, returns and advantages, SAC's replay buffer.
//! - [`agent`] — one method's networks: the context encoder and the context-conditioned
//!   policy, MAML's policy, RL²'s recurrent network, or FLAP's adapter, body and layers.
//! - [`objectives`] — context losses beyond the policy gradient, behind one trait.
//! - [`rollout`] — batches of episodes stepped in lockstep.
//! - [`algo`] — learning algorithms: REINFORCE, PPO, SAC, first-order MAML, the context warm-up.
//! - [`train`] — the meta-training loop: rollout, update, early stopping.
//! - [`eval`] — zero-shot evaluation, context ablations, adaptation curves, sweeps.
//! - [`fsio`] — file names, atomic writes, locks, what the tool may delete, `runs/latest`.
//! - [`report`] — tables, CSV, SVG figures, study and comparison reports.
//! - [`run`] — run directories: `model.json`, `run.json`, multi-seed runs, studies, listing;
//!   and every command's pipeline (load → compute → show → write): [`run::training`]
//!   (`train`), [`run::evaluate`] (`eval`, `ablate`, `adapt`), [`run::study`] (`study`),
//!   reporting to a [`run::observe::Observer`].
//! - [`cli`] — the `metarl` command line: parses, calls one library function per command,
//!   prints and draws progress (the binary is a thin wrapper).

pub mod agent;
pub mod algo;
pub mod cli;
pub mod config;
pub mod data;
pub mod env;
pub mod error;
pub mod eval;
pub mod fsio;
pub mod hint;
pub mod nn;
pub mod objectives;
pub mod report;
pub mod rng;
pub mod rollout;
pub mod run;
pub mod stats;
pub mod train;

pub use error::{Error, Result};

/// The README's code examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

/// docs/code.md's library example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../docs/code.md")]
pub struct CodeDoctests;
