//! The environments training can run behind one interface: a kind's parameters
//! ([`EnvParams`], one enum over the parameter structs), a field of them by table row
//! ([`ParamRef`]), one instance ([`World`]) with `reset` and `step`, and the action space.
//! CartPole, Pendulum, Acrobot, MountainCarContinuous, the grid navigation and the point robot.
//!
//! Observations travel in a fixed-size array of [`MAX_OBS`] numbers (no allocation per step),
//! of which a kind's first [`EnvKind::obs_dim`] are its observation; the rest are 0.

use rand::Rng;

use super::acrobot::{self, Acrobot, AcrobotParams};
use super::grid_navi::{self, GridNavi, GridNaviParams};
use super::kind::EnvKind;
use super::mountain_car::{self, MountainCar, MountainCarParams};
use super::params::{CartPoleParams, ParamError, ParamKind, PARAMS};
use super::pendulum::{self, Pendulum, PendulumParams};
use super::point_robot::{self, PointRobot, PointRobotParams};
use super::{Action, CartPole};

/// The widest observation of a trainable kind (Acrobot's 6).
pub const MAX_OBS: usize = 6;

/// An observation: the kind's [`EnvKind::obs_dim`] numbers, then zeros.
pub type Obs = [f64; MAX_OBS];

/// The most numbers of a continuous action (the point robot's 2).
pub const MAX_ACT: usize = 2;

/// One action: an index for a discrete kind; for a continuous one its
/// [`EnvKind::action_dim`] numbers, then zeros.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Act {
    Discrete(usize),
    Continuous([f64; MAX_ACT]),
}

impl Act {
    /// A one-number continuous action (Pendulum's torque, MountainCar's force).
    pub fn scalar(u: f64) -> Act {
        let mut a = [0.0; MAX_ACT];
        a[0] = u;
        Act::Continuous(a)
    }

    /// The index of a discrete action (0 for a continuous one: only discrete paths ask).
    pub fn index(self) -> usize {
        match self {
            Act::Discrete(i) => i,
            Act::Continuous(_) => 0,
        }
    }

    /// The action as its [`EnvKind::action_dim`] numbers (what a probe's features and a
    /// replay buffer hold), written into `out[..action_dim]`: a discrete action's
    /// [`Act::value`], a continuous one's numbers as they are.
    pub fn write_values(self, kind: EnvKind, out: &mut [f64]) {
        match self {
            Act::Continuous(u) => out.copy_from_slice(&u[..out.len()]),
            Act::Discrete(_) => out[0] = self.value(kind),
        }
    }

    /// The action as one number (what a probe's features and a replay buffer hold of a kind
    /// with one action number, [`Act::write_values`] for any): on
    /// CartPole the push as ±1 (the sign of the force), on Acrobot the torque (−1, 0, +1), on
    /// the grid the move's number (0 to 4); a continuous action as it is.
    pub fn value(self, kind: EnvKind) -> f64 {
        match (self, kind) {
            (Act::Discrete(i), EnvKind::CartPole) => Action::from_index(i).sign(),
            (Act::Discrete(i), EnvKind::GridNavi) => i as f64,
            (Act::Discrete(i), EnvKind::Acrobot) => i as f64 - 1.0,
            (Act::Continuous(u), kind) if kind.action_dim() == 1 => u[0],
            (a, kind) => unreachable!("{a:?} on {}: not one number", kind.name()),
        }
    }

    /// The index of the discrete action whose [`Act::value`] on `kind` is `value` (rounded: a
    /// value read back from scaled features may carry a rounding).
    pub fn index_of(kind: EnvKind, value: f64) -> usize {
        debug_assert!((value - value.round()).abs() < 1e-9, "{value} is no action");
        match kind {
            EnvKind::CartPole => usize::from(value > 0.0),
            EnvKind::GridNavi => value.round() as usize,
            EnvKind::Acrobot => (value + 1.0).round() as usize,
            _ => unreachable!("{} has no discrete actions", kind.name()),
        }
    }
}

/// What a kind's actions are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionSpace {
    /// `n` actions, by index.
    Discrete(usize),
    /// `dim` numbers, each in `[-high, high]` (values outside are clipped by the environment).
    Continuous { high: f64, dim: usize },
}

impl ActionSpace {
    /// A uniformly random action (Gymnasium's `action_space.sample()` in distribution): for
    /// two actions a fair coin, as CartPole's random probe has always drawn it; a number
    /// uniform on `[-high, high]` per dimension, in order.
    pub fn sample<R: Rng + ?Sized>(self, rng: &mut R) -> Act {
        match self {
            ActionSpace::Discrete(2) => Act::Discrete(usize::from(rng.random::<bool>())),
            ActionSpace::Discrete(n) => Act::Discrete(rng.random_range(0..n)),
            ActionSpace::Continuous { high, dim } => {
                let mut a = [0.0; MAX_ACT];
                for u in &mut a[..dim] {
                    *u = rng.random_range(-high..=high);
                }
                Act::Continuous(a)
            }
        }
    }
}

impl EnvKind {
    /// The policy head's outputs per row: one logit per discrete action, or one Gaussian
    /// mean per action dimension.
    pub fn action_outputs(self) -> usize {
        match self {
            EnvKind::CartPole => 2,
            EnvKind::Acrobot => 3,
            EnvKind::GridNavi => 5,
            EnvKind::Pendulum | EnvKind::MountainCarContinuous => 1,
            EnvKind::PointRobot => 2,
        }
    }

    /// Numbers per action in a probe's features and a replay buffer: a continuous kind's
    /// dimensions, 1 for a discrete kind (its [`Act::value`]).
    pub fn action_dim(self) -> usize {
        if self.continuous() {
            self.action_outputs()
        } else {
            1
        }
    }

    /// Numbers per observation.
    pub fn obs_dim(self) -> usize {
        match self {
            EnvKind::CartPole => 4,
            EnvKind::Pendulum => 3,
            EnvKind::Acrobot => 6,
            EnvKind::MountainCarContinuous | EnvKind::GridNavi | EnvKind::PointRobot => 2,
        }
    }

    /// Whether the actions are numbers (a Gaussian policy) rather than indices.
    pub fn continuous(self) -> bool {
        matches!(
            self,
            EnvKind::Pendulum | EnvKind::MountainCarContinuous | EnvKind::PointRobot
        )
    }

    /// Rows of the kind's parameter table.
    pub fn param_count(self) -> usize {
        match self {
            EnvKind::CartPole => PARAMS.len(),
            EnvKind::Pendulum => pendulum::PARAMS.len(),
            EnvKind::Acrobot => super::acrobot::PARAMS.len(),
            EnvKind::MountainCarContinuous => mountain_car::PARAMS.len(),
            EnvKind::GridNavi => grid_navi::PARAMS.len(),
            EnvKind::PointRobot => point_robot::PARAMS.len(),
        }
    }

    /// The field named `name` of this kind's table.
    pub fn param(self, name: &str) -> Option<ParamRef> {
        (0..self.param_count())
            .map(|row| ParamRef { kind: self, row })
            .find(|p| p.name() == name)
    }

    /// Every field of the kind's table, in order.
    pub fn params(self) -> impl Iterator<Item = ParamRef> {
        (0..self.param_count()).map(move |row| ParamRef { kind: self, row })
    }
}

/// One field of a trainable kind's parameter table, by row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamRef {
    pub kind: EnvKind,
    pub row: usize,
}

impl ParamRef {
    /// CartPole's row as a reference.
    pub fn cartpole(row: usize) -> ParamRef {
        ParamRef {
            kind: EnvKind::CartPole,
            row,
        }
    }

    pub fn name(self) -> &'static str {
        match self.kind {
            EnvKind::CartPole => PARAMS[self.row].name,
            EnvKind::Pendulum => pendulum::PARAMS[self.row].name,
            EnvKind::Acrobot => super::acrobot::PARAMS[self.row].name,
            EnvKind::MountainCarContinuous => mountain_car::PARAMS[self.row].name,
            EnvKind::GridNavi => grid_navi::PARAMS[self.row].name,
            EnvKind::PointRobot => point_robot::PARAMS[self.row].name,
        }
    }

    pub fn unit(self) -> &'static str {
        match self.kind {
            EnvKind::CartPole => PARAMS[self.row].unit,
            EnvKind::Pendulum => pendulum::PARAMS[self.row].unit,
            EnvKind::Acrobot => super::acrobot::PARAMS[self.row].unit,
            EnvKind::MountainCarContinuous => mountain_car::PARAMS[self.row].unit,
            EnvKind::GridNavi => grid_navi::PARAMS[self.row].unit,
            EnvKind::PointRobot => point_robot::PARAMS[self.row].unit,
        }
    }

    pub fn kind(self) -> ParamKind {
        match self.kind {
            EnvKind::CartPole => PARAMS[self.row].kind,
            EnvKind::Pendulum => pendulum::PARAMS[self.row].kind,
            EnvKind::Acrobot => super::acrobot::PARAMS[self.row].kind,
            EnvKind::MountainCarContinuous => mountain_car::PARAMS[self.row].kind,
            EnvKind::GridNavi => grid_navi::PARAMS[self.row].kind,
            EnvKind::PointRobot => point_robot::PARAMS[self.row].kind,
        }
    }

    /// `Err(reason)` for a value no environment of the kind can have.
    pub fn check(self, v: f64) -> Result<(), &'static str> {
        match self.kind {
            EnvKind::CartPole => (PARAMS[self.row].check)(v),
            EnvKind::Pendulum => (pendulum::PARAMS[self.row].check)(v),
            EnvKind::Acrobot => (super::acrobot::PARAMS[self.row].check)(v),
            EnvKind::MountainCarContinuous => (mountain_car::PARAMS[self.row].check)(v),
            EnvKind::GridNavi => (grid_navi::PARAMS[self.row].check)(v),
            EnvKind::PointRobot => (point_robot::PARAMS[self.row].check)(v),
        }
    }

    /// Parse a value from text.
    pub fn parse(self, text: &str) -> Result<f64, String> {
        match self.kind {
            EnvKind::CartPole => PARAMS[self.row].parse(text),
            EnvKind::Pendulum => pendulum::PARAMS[self.row].parse(text),
            EnvKind::Acrobot => super::acrobot::PARAMS[self.row].parse(text),
            EnvKind::MountainCarContinuous => mountain_car::PARAMS[self.row].parse(text),
            EnvKind::GridNavi => grid_navi::PARAMS[self.row].parse(text),
            EnvKind::PointRobot => point_robot::PARAMS[self.row].parse(text),
        }
    }

    /// The field's value in `p` (of the same kind).
    pub fn get(self, p: &EnvParams) -> f64 {
        match p {
            EnvParams::CartPole(c) => (PARAMS[self.row].get)(c),
            EnvParams::Pendulum(q) => (pendulum::PARAMS[self.row].get)(q),
            EnvParams::Acrobot(q) => (acrobot::PARAMS[self.row].get)(q),
            EnvParams::MountainCar(q) => (mountain_car::PARAMS[self.row].get)(q),
            EnvParams::GridNavi(q) => (grid_navi::PARAMS[self.row].get)(q),
            EnvParams::PointRobot(q) => (point_robot::PARAMS[self.row].get)(q),
        }
    }

    pub fn set(self, p: &mut EnvParams, v: f64) {
        match p {
            EnvParams::CartPole(c) => (PARAMS[self.row].set)(c, v),
            EnvParams::Pendulum(q) => (pendulum::PARAMS[self.row].set)(q, v),
            EnvParams::Acrobot(q) => (acrobot::PARAMS[self.row].set)(q, v),
            EnvParams::MountainCar(q) => (mountain_car::PARAMS[self.row].set)(q, v),
            EnvParams::GridNavi(q) => (grid_navi::PARAMS[self.row].set)(q, v),
            EnvParams::PointRobot(q) => (point_robot::PARAMS[self.row].set)(q, v),
        }
    }

    /// The value as written in configs and CSV: a number, or a choice's name.
    pub fn format(self, p: &EnvParams) -> String {
        let v = self.get(p);
        match self.kind() {
            ParamKind::Choice(names) => names[v as usize].to_string(),
            ParamKind::Whole | ParamKind::Real => format!("{v}"),
        }
    }
}

/// One variant's parameters, of one trainable kind. Serialised as the kind's own struct (a
/// CartPole's as it always was).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum EnvParams {
    CartPole(CartPoleParams),
    Pendulum(PendulumParams),
    Acrobot(AcrobotParams),
    MountainCar(MountainCarParams),
    GridNavi(GridNaviParams),
    PointRobot(PointRobotParams),
}

impl Default for EnvParams {
    fn default() -> Self {
        EnvParams::CartPole(CartPoleParams::default())
    }
}

impl From<CartPoleParams> for EnvParams {
    fn from(p: CartPoleParams) -> Self {
        EnvParams::CartPole(p)
    }
}

impl EnvParams {
    /// Gymnasium's defaults of a trainable `kind`.
    pub fn default_of(kind: EnvKind) -> EnvParams {
        match kind {
            EnvKind::Pendulum => EnvParams::Pendulum(PendulumParams::default()),
            EnvKind::Acrobot => EnvParams::Acrobot(AcrobotParams::default()),
            EnvKind::MountainCarContinuous => EnvParams::MountainCar(MountainCarParams::default()),
            EnvKind::GridNavi => EnvParams::GridNavi(GridNaviParams::default()),
            EnvKind::PointRobot => EnvParams::PointRobot(PointRobotParams::default()),
            EnvKind::CartPole => EnvParams::CartPole(CartPoleParams::default()),
        }
    }

    pub fn kind(&self) -> EnvKind {
        match self {
            EnvParams::CartPole(_) => EnvKind::CartPole,
            EnvParams::Pendulum(_) => EnvKind::Pendulum,
            EnvParams::Acrobot(_) => EnvKind::Acrobot,
            EnvParams::MountainCar(_) => EnvKind::MountainCarContinuous,
            EnvParams::GridNavi(_) => EnvKind::GridNavi,
            EnvParams::PointRobot(_) => EnvKind::PointRobot,
        }
    }

    /// The CartPole parameters, for the CartPole-only paths (sweeps over pole mass and length,
    /// their figures), which config validation keeps to `env.kind = "cartpole"`.
    pub fn cartpole(&self) -> &CartPoleParams {
        match self {
            EnvParams::CartPole(p) => p,
            _ => unreachable!("a CartPole-only path on a {} run", self.kind().name()),
        }
    }

    /// Every field through its check, and the kind's cross-field checks.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            EnvParams::CartPole(p) => p.validate(),
            EnvParams::Pendulum(p) => p.validate(),
            EnvParams::Acrobot(p) => p.validate(),
            EnvParams::MountainCar(p) => p.validate(),
            EnvParams::GridNavi(p) => p.validate(),
            EnvParams::PointRobot(p) => p.validate(),
        }
    }

    /// Steps after which an episode is truncated.
    pub fn max_steps(&self) -> u32 {
        match self {
            EnvParams::CartPole(p) => p.max_steps,
            EnvParams::Pendulum(p) => p.max_steps,
            EnvParams::Acrobot(p) => p.max_steps,
            EnvParams::MountainCar(p) => p.max_steps,
            EnvParams::GridNavi(p) => p.max_steps,
            EnvParams::PointRobot(p) => p.max_steps,
        }
    }

    /// The action space of an environment with these parameters.
    pub fn action_space(&self) -> ActionSpace {
        match self {
            EnvParams::CartPole(_) => ActionSpace::Discrete(2),
            EnvParams::Pendulum(p) => ActionSpace::Continuous {
                high: p.max_torque,
                dim: 1,
            },
            EnvParams::Acrobot(_) => ActionSpace::Discrete(3),
            // Gymnasium's Box(-1, 1): the force is clipped to it.
            EnvParams::MountainCar(_) => ActionSpace::Continuous { high: 1.0, dim: 1 },
            EnvParams::GridNavi(_) => ActionSpace::Discrete(5),
            EnvParams::PointRobot(p) => ActionSpace::Continuous {
                high: p.max_action,
                dim: 2,
            },
        }
    }
}

/// One environment instance of a trainable kind.
#[derive(Debug, Clone)]
pub enum World {
    CartPole(CartPole),
    Pendulum(Pendulum),
    Acrobot(Acrobot),
    MountainCar(MountainCar),
    GridNavi(GridNavi),
    PointRobot(PointRobot),
}

/// What one step of a [`World`] returns.
pub type WorldStep = super::Outcome<MAX_OBS>;

impl World {
    /// An environment with validated parameters.
    pub fn new(params: EnvParams) -> Result<World, ParamError> {
        Ok(match params {
            EnvParams::CartPole(p) => World::CartPole(CartPole::new(p)?),
            EnvParams::Pendulum(p) => World::Pendulum(Pendulum::new(p)?),
            EnvParams::Acrobot(p) => World::Acrobot(Acrobot::new(p)?),
            EnvParams::MountainCar(p) => World::MountainCar(MountainCar::new(p)?),
            EnvParams::GridNavi(p) => World::GridNavi(GridNavi::new(p)?),
            EnvParams::PointRobot(p) => World::PointRobot(PointRobot::new(p)?),
        })
    }

    pub fn params(&self) -> EnvParams {
        match self {
            World::CartPole(e) => EnvParams::CartPole(*e.params()),
            World::Pendulum(e) => EnvParams::Pendulum(*e.params()),
            World::Acrobot(e) => EnvParams::Acrobot(*e.params()),
            World::MountainCar(e) => EnvParams::MountainCar(*e.params()),
            World::GridNavi(e) => EnvParams::GridNavi(*e.params()),
            World::PointRobot(e) => EnvParams::PointRobot(*e.params()),
        }
    }

    pub fn kind(&self) -> EnvKind {
        match self {
            World::CartPole(_) => EnvKind::CartPole,
            World::Pendulum(_) => EnvKind::Pendulum,
            World::Acrobot(_) => EnvKind::Acrobot,
            World::MountainCar(_) => EnvKind::MountainCarContinuous,
            World::GridNavi(_) => EnvKind::GridNavi,
            World::PointRobot(_) => EnvKind::PointRobot,
        }
    }

    /// A starting state from the kind's distribution; the first observation.
    pub fn reset<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Obs {
        match self {
            World::CartPole(e) => pad(e.reset(rng)),
            World::Pendulum(e) => pad(e.reset(rng)),
            World::Acrobot(e) => e.reset(rng),
            World::MountainCar(e) => pad(e.reset(rng)),
            World::GridNavi(e) => pad(e.reset()),
            World::PointRobot(e) => pad(e.reset()),
        }
    }

    /// One step under `action` (a discrete action on a continuous kind, or the reverse, is a
    /// bug of the caller: the agent's head matches its kind).
    #[inline]
    pub fn step(&mut self, action: Act) -> WorldStep {
        match (self, action) {
            (World::CartPole(e), Act::Discrete(i)) => {
                let s = e.step(Action::from_index(i));
                WorldStep {
                    obs: pad(s.obs),
                    reward: s.reward,
                    terminated: s.terminated,
                    truncated: s.truncated,
                }
            }
            (World::Pendulum(e), Act::Continuous(u)) => widened(e.step(u[0])),
            (World::MountainCar(e), Act::Continuous(u)) => widened(e.step(u[0])),
            (World::PointRobot(e), Act::Continuous(u)) => widened(e.step(u)),
            (World::Acrobot(e), Act::Discrete(i)) => {
                let a = acrobot::Action::from_index(i).expect("the head has three logits");
                widened(e.step(a))
            }
            (World::GridNavi(e), Act::Discrete(i)) => {
                let a = grid_navi::Action::from_index(i).expect("the head has five logits");
                widened(e.step(a))
            }
            (w, a) => unreachable!("{a:?} on {}", w.kind().name()),
        }
    }
}

/// A simulator's step with its observation in the fixed-size array.
#[inline]
fn widened<const N: usize>(s: super::Outcome<N>) -> WorldStep {
    WorldStep {
        obs: pad(s.obs),
        reward: s.reward,
        terminated: s.terminated,
        truncated: s.truncated,
    }
}

/// A narrower observation in the fixed-size array, zeros after it.
fn pad<const N: usize>(obs: [f64; N]) -> Obs {
    let mut out = [0.0; MAX_OBS];
    out[..N].copy_from_slice(&obs);
    out
}

#[cfg(test)]
mod tests;
