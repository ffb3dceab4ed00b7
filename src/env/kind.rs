//! The environments by name: [`EnvKind`], what `env.kind` and `metarl simulate --env` say,
//! with each kind's parameter and state names. Knows nothing of agents or training.

use super::{acrobot, grid_navi, mountain_car, pendulum, point_robot};

/// The environments a config (`env.kind`) and `metarl simulate` can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvKind {
    CartPole,
    Pendulum,
    Acrobot,
    MountainCarContinuous,
    GridNavi,
    PointRobot,
}

impl EnvKind {
    pub const ALL: [EnvKind; 6] = [
        EnvKind::CartPole,
        EnvKind::Pendulum,
        EnvKind::Acrobot,
        EnvKind::MountainCarContinuous,
        EnvKind::GridNavi,
        EnvKind::PointRobot,
    ];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            EnvKind::CartPole => "cartpole",
            EnvKind::Pendulum => "pendulum",
            EnvKind::Acrobot => "acrobot",
            EnvKind::MountainCarContinuous => "mountain-car-continuous",
            EnvKind::GridNavi => "grid-navi",
            EnvKind::PointRobot => "point-robot",
        }
    }

    /// The name in prose: "CartPole", "Pendulum", "Acrobot", "MountainCar", ….
    pub fn title(self) -> &'static str {
        match self {
            EnvKind::CartPole => "CartPole",
            EnvKind::Pendulum => "Pendulum",
            EnvKind::Acrobot => "Acrobot",
            EnvKind::MountainCarContinuous => "MountainCar",
            EnvKind::GridNavi => "GridNavi",
            EnvKind::PointRobot => "PointRobot",
        }
    }

    /// Parameter names, in table order.
    pub fn param_names(self) -> Vec<&'static str> {
        match self {
            EnvKind::CartPole => super::PARAMS.iter().map(|p| p.name).collect(),
            EnvKind::Pendulum => pendulum::PARAMS.iter().map(|p| p.name).collect(),
            EnvKind::Acrobot => acrobot::PARAMS.iter().map(|p| p.name).collect(),
            EnvKind::MountainCarContinuous => mountain_car::PARAMS.iter().map(|p| p.name).collect(),
            EnvKind::GridNavi => grid_navi::PARAMS.iter().map(|p| p.name).collect(),
            EnvKind::PointRobot => point_robot::PARAMS.iter().map(|p| p.name).collect(),
        }
    }

    /// The internal state's components, in Gymnasium's order.
    pub fn state_names(self) -> &'static [&'static str] {
        match self {
            EnvKind::CartPole => &["x", "x_dot", "theta", "theta_dot"],
            EnvKind::Pendulum => &["theta", "theta_dot"],
            EnvKind::Acrobot => &["theta1", "theta2", "theta1_dot", "theta2_dot"],
            EnvKind::MountainCarContinuous => &["position", "velocity"],
            EnvKind::GridNavi | EnvKind::PointRobot => &["x", "y"],
        }
    }
}
