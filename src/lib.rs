//! metarl: context-based meta-reinforcement learning on CartPole variants with hidden dynamics.
//!
//! The map:
//! - [`env`] — Gymnasium-exact CartPole with hidden physical parameters.
//! - [`nn`] — matrices, layers, losses and Adam with hand-written backprop.
//! - [`probe`] — the short rollout that starts every episode, and the encoder's input layout.
//! - [`agent`] — context encoder + context-conditioned policy.
//! - [`rollout`] — batches of episodes stepped in lockstep.
//! - [`train`] — joint REINFORCE training.
//! - [`evaluation`] — zero-shot evaluation and context ablations.
//! - [`config`] — experiment configuration and validation.
//! - [`run`] — run directories: `model.json`, `run.json`, multi-seed runs, resume, listing.
//! - [`fsio`] — atomic writes, locks, what the tool may delete, `runs/latest`.
//! - [`stats`] — means, spreads and confidence intervals, named for what they are.
//! - [`report`] — tables and CSV; [`figures`] — SVG plots.
//! - [`cli`] — the `metarl` command line (the binary is a thin wrapper).
//! - [`rng`] — seeding.
//! - [`error`] — the error type.

pub mod agent;
pub mod algo;
pub mod cli;
pub mod config;
pub mod data;
pub mod env;
pub mod error;
pub mod eval;
pub mod fsio;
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
