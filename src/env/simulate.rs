//! Step one environment from a given internal state through given actions, for
//! `metarl simulate`: parameters by name through the environment's table, the state in
//! Gymnasium's `env.unwrapped.state` order, one action per step. Every input is checked
//! here and refused with the input named, so that the simulators can be checked against
//! Gymnasium from outside.

use serde::Serialize;

use super::params::{CartPoleParams, ParamError, ParamSpec};
use super::table::Param;
use super::{acrobot, cartpole, grid_navi, mountain_car, pendulum, point_robot};
use super::{Acrobot, CartPole, GridNavi, MountainCar, Outcome, Pendulum, PointRobot};
use crate::hint::suggestion;

pub use super::kind::EnvKind;

/// What `simulate` needs of a kind besides [`super::kind`]'s names.
impl EnvKind {
    /// The kind named `name`, or an error listing them (with a near name).
    pub fn from_name(name: &str) -> Result<EnvKind, SimulateError> {
        let names = EnvKind::ALL.map(EnvKind::name);
        EnvKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| SimulateError::UnknownEnv {
                name: name.to_string(),
                known: names.join(", "),
                hint: suggestion(name, &names),
            })
    }

    /// What an action is, for error messages.
    fn actions_are(self) -> &'static str {
        match self {
            EnvKind::CartPole => "0 (push left) or 1 (push right)",
            EnvKind::Pendulum => "a number: the torque, N·m (clipped to ±max_torque)",
            EnvKind::Acrobot => "0, 1 or 2 (torque −1, 0, +1 N·m)",
            EnvKind::MountainCarContinuous => "a number: the force (clipped to ±1)",
            EnvKind::GridNavi => "0 to 4 (stay, up, right, down, left)",
            EnvKind::PointRobot => "[dx, dy]: the move (each clipped to ±max_action)",
        }
    }
}

/// Bad input to [`simulate`]; each names the flag and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error("--env {name}: not an environment; the environments are {known}{hint}")]
    UnknownEnv {
        name: String,
        known: String,
        hint: String,
    },
    #[error("--param {given}: {reason}")]
    Param { given: String, reason: String },
    #[error("--param: {kind}'s {source}")]
    Invalid {
        kind: &'static str,
        source: ParamError,
    },
    #[error("--state: {0}")]
    State(String),
    #[error("--actions: {0}")]
    Actions(String),
}

/// Every step of a simulation, as `metarl simulate` prints it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Simulation {
    pub steps: Vec<SimulatedStep>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulatedStep {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

impl<const N: usize> From<Outcome<N>> for SimulatedStep {
    fn from(s: Outcome<N>) -> SimulatedStep {
        SimulatedStep {
            obs: s.obs.to_vec(),
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        }
    }
}

impl From<cartpole::Step> for SimulatedStep {
    fn from(s: cartpole::Step) -> SimulatedStep {
        SimulatedStep {
            obs: s.obs.to_vec(),
            reward: s.reward,
            terminated: s.terminated,
            truncated: s.truncated,
        }
    }
}

/// Step the environment `env` with parameters `params` (`NAME=VALUE`, each name at most once,
/// the others at their defaults) from `state` (a JSON array) through `actions` (a JSON array,
/// one per step). MountainCar's state is rounded to float32, the dtype Gymnasium's state has
/// after any step.
pub fn simulate(
    env: &str,
    params: &[String],
    state: &str,
    actions: &str,
) -> Result<Simulation, SimulateError> {
    let kind = EnvKind::from_name(env)?;
    let pairs = pairs(params)?;
    let invalid = |source| SimulateError::Invalid {
        kind: kind.name(),
        source,
    };
    let steps = match kind {
        EnvKind::CartPole => {
            let mut p = CartPoleParams::default();
            assign(kind, &super::PARAMS, &mut p, &pairs)?;
            let mut env = CartPole::new(p).map_err(invalid)?;
            env.set_state(parse_state(kind, state)?);
            let push = |i: usize| (i < 2).then(|| cartpole::Action::from_index(i));
            discrete(kind, actions, push)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
        EnvKind::Pendulum => {
            let mut p = pendulum::PendulumParams::default();
            assign(kind, &pendulum::PARAMS, &mut p, &pairs)?;
            let mut env = Pendulum::new(p).map_err(invalid)?;
            env.set_state(parse_state(kind, state)?);
            continuous(kind, actions)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
        EnvKind::Acrobot => {
            let mut p = acrobot::AcrobotParams::default();
            assign(kind, &acrobot::PARAMS, &mut p, &pairs)?;
            let mut env = Acrobot::new(p).map_err(invalid)?;
            env.set_state(parse_state(kind, state)?);
            discrete(kind, actions, acrobot::Action::from_index)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
        EnvKind::MountainCarContinuous => {
            let mut p = mountain_car::MountainCarParams::default();
            assign(kind, &mountain_car::PARAMS, &mut p, &pairs)?;
            let mut env = MountainCar::new(p).map_err(invalid)?;
            env.set_state(parse_state(kind, state)?);
            continuous(kind, actions)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
        EnvKind::GridNavi => {
            let mut p = grid_navi::GridNaviParams::default();
            assign(kind, &grid_navi::PARAMS, &mut p, &pairs)?;
            let mut env = GridNavi::new(p).map_err(invalid)?;
            let [x, y] = parse_state(kind, state)?;
            let last = f64::from(p.num_cells - 1);
            for (name, v) in [("x", x), ("y", y)] {
                if !(0.0..=last).contains(&v) || v.fract() != 0.0 {
                    return Err(SimulateError::State(format!(
                        "{name} = {v}: a cell is a whole number from 0 to {last}"
                    )));
                }
            }
            env.set_state([x as u32, y as u32]);
            discrete(kind, actions, grid_navi::Action::from_index)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
        EnvKind::PointRobot => {
            let mut p = point_robot::PointRobotParams::default();
            assign(kind, &point_robot::PARAMS, &mut p, &pairs)?;
            let mut env = PointRobot::new(p).map_err(invalid)?;
            env.set_state(parse_state(kind, state)?);
            pairs_of_numbers(kind, actions)?
                .into_iter()
                .map(|a| env.step(a).into())
                .collect()
        }
    };
    Ok(Simulation { steps })
}

/// `NAME=VALUE` split at the first `=`, each name at most once.
fn pairs(params: &[String]) -> Result<Vec<(&str, &str)>, SimulateError> {
    let mut out: Vec<(&str, &str)> = Vec::new();
    for given in params {
        let bad = |reason: String| SimulateError::Param {
            given: given.clone(),
            reason,
        };
        let Some((name, value)) = given.split_once('=') else {
            return Err(bad("expected NAME=VALUE, e.g. m=0.5".into()));
        };
        let name = name.trim();
        if out.iter().any(|(n, _)| *n == name) {
            return Err(bad(format!("`{name}` is given more than once")));
        }
        out.push((name, value));
    }
    Ok(out)
}

/// A parameter table's entry as [`assign`] needs it: CartPole's [`ParamSpec`] and the other
/// environments' [`Param`].
trait Entry<P> {
    fn name(&self) -> &'static str;
    fn parse(&self, text: &str) -> Result<f64, String>;
    fn set(&self, p: &mut P, v: f64);
}

impl Entry<CartPoleParams> for ParamSpec {
    fn name(&self) -> &'static str {
        self.name
    }
    fn parse(&self, text: &str) -> Result<f64, String> {
        ParamSpec::parse(self, text)
    }
    fn set(&self, p: &mut CartPoleParams, v: f64) {
        (self.set)(p, v)
    }
}

impl<P> Entry<P> for Param<P> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn parse(&self, text: &str) -> Result<f64, String> {
        Param::parse(self, text)
    }
    fn set(&self, p: &mut P, v: f64) {
        (self.set)(p, v)
    }
}

/// Set each named parameter of `p` from its text; a name not in `table` is refused, saying
/// whose parameter it is if another environment has it, or the nearest name.
fn assign<P, E: Entry<P>>(
    kind: EnvKind,
    table: &[E],
    p: &mut P,
    pairs: &[(&str, &str)],
) -> Result<(), SimulateError> {
    for &(name, text) in pairs {
        let bad = |reason: String| SimulateError::Param {
            given: format!("{name}={text}"),
            reason,
        };
        let Some(entry) = table.iter().find(|e| e.name() == name) else {
            let names: Vec<&str> = table.iter().map(|e| e.name()).collect();
            let owners: Vec<&str> = EnvKind::ALL
                .iter()
                .filter(|k| **k != kind && k.param_names().contains(&name))
                .map(|k| k.name())
                .collect();
            let reason = if owners.is_empty() {
                format!(
                    "{} has no parameter `{name}` (its parameters: {}){}",
                    kind.name(),
                    names.join(", "),
                    suggestion(name, &names)
                )
            } else {
                format!(
                    "`{name}` is a parameter of {}, not of {}; {}'s parameters are {}",
                    owners.join(" and "),
                    kind.name(),
                    kind.name(),
                    names.join(", ")
                )
            };
            return Err(bad(reason));
        };
        let value = entry.parse(text).map_err(bad)?;
        entry.set(p, value);
    }
    Ok(())
}

/// The state: a JSON array of exactly `N` numbers.
fn parse_state<const N: usize>(kind: EnvKind, text: &str) -> Result<[f64; N], SimulateError> {
    let names = kind.state_names();
    debug_assert_eq!(names.len(), N);
    let layout = format!(
        "{}'s state is {N} numbers [{}]",
        kind.name(),
        names.join(", ")
    );
    let bad = |what: String| SimulateError::State(format!("{what}; {layout}"));
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| bad(format!("not JSON ({e})")))?;
    let Some(items) = value.as_array() else {
        return Err(bad("expected a JSON array".into()));
    };
    if items.len() != N {
        return Err(bad(format!("got {} numbers", items.len())));
    }
    let mut state = [0.0; N];
    for (i, (item, slot)) in items.iter().zip(&mut state).enumerate() {
        *slot = item
            .as_f64()
            .ok_or_else(|| bad(format!("[{i}] ({}) = {item} is not a number", names[i])))?;
    }
    Ok(state)
}

/// The actions as a JSON array.
fn action_list(kind: EnvKind, text: &str) -> Result<Vec<serde_json::Value>, SimulateError> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        SimulateError::Actions(format!(
            "not JSON ({e}); expected an array with one action per step, each {}",
            kind.actions_are()
        ))
    })?;
    match value {
        serde_json::Value::Array(items) => Ok(items),
        _ => Err(SimulateError::Actions(format!(
            "expected a JSON array with one action per step, each {}",
            kind.actions_are()
        ))),
    }
}

/// Discrete actions: indices that `from_index` knows.
fn discrete<A>(
    kind: EnvKind,
    text: &str,
    from_index: impl Fn(usize) -> Option<A>,
) -> Result<Vec<A>, SimulateError> {
    let items = action_list(kind, text)?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let index = item.as_u64().and_then(|a| usize::try_from(a).ok());
            index.and_then(&from_index).ok_or_else(|| {
                SimulateError::Actions(format!(
                    "[{i}] = {item}: {}'s actions are {}",
                    kind.name(),
                    kind.actions_are()
                ))
            })
        })
        .collect()
}

/// Continuous actions: any JSON number (out-of-range values are clipped, as in Gymnasium).
fn continuous(kind: EnvKind, text: &str) -> Result<Vec<f64>, SimulateError> {
    let items = action_list(kind, text)?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            item.as_f64().ok_or_else(|| {
                SimulateError::Actions(format!(
                    "[{i}] = {item}: {}'s actions are each {}",
                    kind.name(),
                    kind.actions_are()
                ))
            })
        })
        .collect()
}

/// Two-number actions: each a JSON array of two numbers (clipped by the environment).
fn pairs_of_numbers(kind: EnvKind, text: &str) -> Result<Vec<[f64; 2]>, SimulateError> {
    let items = action_list(kind, text)?;
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let pair = item.as_array().and_then(|a| match a.as_slice() {
                [x, y] => Some([x.as_f64()?, y.as_f64()?]),
                _ => None,
            });
            pair.ok_or_else(|| {
                SimulateError::Actions(format!(
                    "[{i}] = {item}: {}'s actions are each {}",
                    kind.name(),
                    kind.actions_are()
                ))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(env: &str, params: &[&str], state: &str, actions: &str) -> Result<Simulation, String> {
        let params: Vec<String> = params.iter().map(|s| s.to_string()).collect();
        simulate(env, &params, state, actions).map_err(|e| e.to_string())
    }

    /// The point robot takes pairs: clipped per axis, the reward by name; a lone number is
    /// refused with the action's form.
    #[test]
    fn the_point_robot_steps_through_pairs() {
        let s = run(
            "point-robot",
            &["reward=dense", "goal_angle=0"],
            "[0, 0]",
            "[[0.05, 0.2], [0, 0]]",
        )
        .unwrap();
        assert_eq!(s.steps[0].obs, [0.05, 0.1]);
        assert!((s.steps[1].reward + (0.95f64.powi(2) + 0.01).sqrt()).abs() < 1e-12);
        let e = run("point-robot", &[], "[0, 0]", "[1]").unwrap_err();
        assert!(e.contains("[dx, dy]"), "{e}");
        let e = run("point-robot", &["goal_angle=4"], "[0, 0]", "[[0, 0]]").unwrap_err();
        assert!(e.contains("goal_angle") && e.contains("[0, π]"), "{e}");
    }

    #[test]
    fn every_kind_steps_through_its_actions() {
        let s = run("cartpole", &[], "[0, 0, 0.01, 0]", "[1, 0, 1]").unwrap();
        assert_eq!(s.steps.len(), 3);
        assert_eq!(s.steps[0].obs.len(), 4);
        let s = run(
            "pendulum",
            &["m=0.5", "l=1.5"],
            "[3.0, 0.1]",
            "[2.5, -1, 0]",
        )
        .unwrap();
        assert_eq!(s.steps.len(), 3);
        assert_eq!(s.steps[0].obs.len(), 3);
        let s = run("acrobot", &["link_mass_2=1.5"], "[0, 0, 0, 0]", "[0, 1, 2]").unwrap();
        assert_eq!(s.steps[2].obs.len(), 6);
        let s = run(
            "mountain-car-continuous",
            &["power=0.003"],
            "[-0.5, 0]",
            "[1]",
        )
        .unwrap();
        assert_eq!(s.steps[0].obs.len(), 2);
        let s = run("pendulum", &["max_steps=2"], "[0, 0]", "[0, 0, 0]").unwrap();
        let flags: Vec<bool> = s.steps.iter().map(|s| s.truncated).collect();
        assert_eq!(flags, [false, true, true]);
        assert!(run("acrobot", &[], "[0, 0, 0, 0]", "[]")
            .unwrap()
            .steps
            .is_empty());
    }

    #[test]
    fn simulating_is_stepping() {
        let mut env = Pendulum::new(pendulum::PendulumParams {
            m: 0.7,
            ..Default::default()
        })
        .unwrap();
        env.set_state([1.0, -0.5]);
        let want: Vec<SimulatedStep> = [0.3, 5.0, -1.25].map(|a| env.step(a).into()).to_vec();
        let got = run("pendulum", &["m=0.7"], "[1.0, -0.5]", "[0.3, 5, -1.25]").unwrap();
        assert_eq!(got.steps, want);
    }

    #[test]
    fn bad_input_names_what_is_wrong() {
        for (env, params, state, actions, want) in [
            (
                "pendulm",
                &[][..],
                "[0, 0]",
                "[]",
                "did you mean `pendulum`",
            ),
            ("walker", &[], "[0, 0]", "[]", "cartpole, pendulum, acrobot"),
            (
                "pendulum",
                &["mass=1"],
                "[0, 0]",
                "[]",
                "pendulum has no parameter `mass`",
            ),
            (
                "pendulum",
                &["max_torqe=1"],
                "[0, 0]",
                "[]",
                "did you mean `max_torque`",
            ),
            (
                "pendulum",
                &["masspole=1"],
                "[0, 0]",
                "[]",
                "a parameter of cartpole",
            ),
            (
                "cartpole",
                &["power=1"],
                "[0, 0, 0, 0]",
                "[]",
                "mountain-car-continuous",
            ),
            ("acrobot", &["dt=0.1"], "[0, 0, 0, 0]", "[]", ""),
            (
                "acrobot",
                &["dt"],
                "[0, 0, 0, 0]",
                "[]",
                "expected NAME=VALUE",
            ),
            (
                "acrobot",
                &["dt=0.1", "dt=0.2"],
                "[0, 0, 0, 0]",
                "[]",
                "more than once",
            ),
            (
                "pendulum",
                &["m=heavy"],
                "[0, 0]",
                "[]",
                "`heavy` is not a number",
            ),
            ("pendulum", &["m=-1"], "[0, 0]", "[]", "pendulum's m = -1"),
            ("pendulum", &["dt=0"], "[0, 0]", "[]", "dt = 0"),
            (
                "pendulum",
                &["max_torque=0"],
                "[0, 0]",
                "[]",
                "max_torque = 0",
            ),
            (
                "pendulum",
                &["max_steps=1.5"],
                "[0, 0]",
                "[]",
                "not a whole number",
            ),
            (
                "mountain-car-continuous",
                &["min_position=1"],
                "[0, 0]",
                "[]",
                "max_position",
            ),
            ("pendulum", &[], "[0, 0, 0]", "[]", "got 3 numbers"),
            ("pendulum", &[], "[0, \"x\"]", "[]", "[1] (theta_dot)"),
            ("pendulum", &[], "{}", "[]", "expected a JSON array"),
            ("pendulum", &[], "[0, 0", "[]", "not JSON"),
            (
                "acrobot",
                &[],
                "[0, 0]",
                "[]",
                "[theta1, theta2, theta1_dot, theta2_dot]",
            ),
            ("acrobot", &[], "[0, 0, 0, 0]", "[0, 3]", "[1] = 3"),
            ("acrobot", &[], "[0, 0, 0, 0]", "[1.0]", "0, 1 or 2"),
            (
                "cartpole",
                &[],
                "[0, 0, 0, 0]",
                "[-1]",
                "0 (push left) or 1",
            ),
            ("pendulum", &[], "[0, 0]", "[0.5, \"x\"]", "[1] = \"x\""),
            ("pendulum", &[], "[0, 0]", "0.5", "expected a JSON array"),
            (
                "mountain-car-continuous",
                &[],
                "[0, 0]",
                "[[1]]",
                "a number: the force",
            ),
        ] {
            let err = match run(env, params, state, actions) {
                Ok(_) if want.is_empty() => continue,
                Ok(_) => panic!("{env} {params:?} {state} {actions}: accepted"),
                Err(e) => e,
            };
            assert!(err.contains(want), "{err:?} should contain {want:?}");
        }
    }
}
