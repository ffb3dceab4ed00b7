//! The environment: Gymnasium-exact CartPole ([`cartpole`]) and its hidden physical parameters
//! ([`params`], one table of every field). Knows nothing of agents or training.

pub mod cartpole;
pub mod params;

pub use cartpole::{Action, CartPole, Step};
pub use params::{
    param, param_names, CartPoleParams, Integrator, ParamError, ParamKind, ParamSpec, PARAMS,
    THETA_THRESHOLD_RADIANS, X_THRESHOLD,
};
