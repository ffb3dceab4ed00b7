//! The environments: Gymnasium-exact CartPole ([`cartpole`]) and its hidden physical parameters
//! ([`params`], one table of every field); Gymnasium-exact Pendulum ([`pendulum`]), Acrobot
//! ([`acrobot`]) and MountainCarContinuous ([`mountain_car`]), and VariBAD's grid navigation
//! ([`grid_navi`]) and PEARL's point robot ([`point_robot`]), tasks that differ in reward, each with its own parameter table
//! ([`table`]); their names ([`kind`]); NumPy's arithmetic where it matters ([`numpy`]); the
//! layer training sees ([`world`]); and [`simulate`], which steps any of them from a given state. Knows nothing of agents or training.

pub mod acrobot;
pub mod cartpole;
pub mod grid_navi;
pub mod kind;
pub mod mountain_car;
pub mod numpy;
pub mod params;
pub mod pendulum;
pub mod point_robot;
pub mod simulate;
pub mod table;
pub mod world;

pub use acrobot::{Acrobot, AcrobotParams};
pub use cartpole::{Action, CartPole, Step};
pub use grid_navi::{GridNavi, GridNaviParams};
pub use kind::EnvKind;
pub use mountain_car::{MountainCar, MountainCarParams};
pub use params::{
    param, param_names, CartPoleParams, Integrator, ParamError, ParamKind, ParamSpec, PARAMS,
    THETA_THRESHOLD_RADIANS, X_THRESHOLD,
};
pub use pendulum::{Pendulum, PendulumParams};
pub use point_robot::{PointRobot, PointRobotParams};
pub use simulate::{simulate, SimulateError, Simulation};
pub use world::{Act, ActionSpace, EnvParams, Obs, ParamRef, World, WorldStep, MAX_ACT, MAX_OBS};

/// What one step of an environment with `N` observations returns. (CartPole's [`Step`] has the
/// same fields for `N = 4`; it predates this type and stays as it is.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome<const N: usize> {
    /// The observation after the step.
    pub obs: [f64; N],
    pub reward: f64,
    /// The episode reached a terminal state (the goal, for Acrobot and MountainCar).
    pub terminated: bool,
    /// The time limit `max_steps` was reached.
    pub truncated: bool,
}
