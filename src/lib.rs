//! metarl: context-based meta-reinforcement learning on CartPole variants with hidden dynamics.
//!
//! The map:
//! - [`env`]: Gymnasium-exact CartPole with hidden physical parameters.
//! - [`nn`]: matrices, layers, losses and Adam with hand-written backprop.

pub mod env;
pub mod nn;
