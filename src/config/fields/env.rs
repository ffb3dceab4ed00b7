//! The `env.*` rows of the config reference: `env.kind`, then every environment's parameters
//! in the order of [`crate::config::variants`]' slots (CartPole's, Pendulum's, Acrobot's, the
//! grid's, MountainCar's, the point robot's); a name two environments share is one row, its meaning naming the
//! other's default.

use super::{quoted, Field};
use crate::env::{CartPoleParams, ParamKind, PARAMS};

pub(super) fn env_fields() -> Vec<Field> {
    let mut out = Vec::new();
    out.push(Field {
        path: "env.kind".into(),
        kind: "\"cartpole\" | \"pendulum\" | \"acrobot\" | \"mountain-car-continuous\" | \
               \"grid-navi\" | \"point-robot\""
            .into(),
        default: "\"cartpole\"".into(),
        meaning: "the environment of every variant (Gymnasium's CartPole-v1, Pendulum-v1, \
                  Acrobot-v1 or MountainCarContinuous-v0, VariBAD's grid navigation or \
                  PEARL's sparse point robot); the env parameters below are CartPole's, then \
                  Pendulum's, then Acrobot's, then the grid's, then MountainCar's, then the \
                  point robot's"
            .into(),
        omitted_at_default: true,
    });
    let base = CartPoleParams::default();
    for p in PARAMS.iter() {
        let unit = unit_of(p.unit);
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: param_kind(p.kind),
            default: match p.kind {
                ParamKind::Choice(_) => format!("\"{}\"", p.format(&base)),
                _ => p.format(&base),
            },
            meaning: format!("{}{unit}: the base of every variant", p.about),
            omitted_at_default: false,
        });
    }
    let pendulum = crate::env::PendulumParams::default();
    for p in crate::env::pendulum::PARAMS.iter() {
        if PARAMS.iter().any(|q| q.name == p.name) {
            continue; // `max_steps`: both environments'
        }
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: param_kind(p.kind),
            default: format!("{}", (p.get)(&pendulum)),
            meaning: format!("Pendulum: {}{}", p.about, unit_of(p.unit)),
            omitted_at_default: false,
        });
    }
    let acrobot = crate::env::AcrobotParams::default();
    let pendulum_names = crate::env::pendulum::PARAMS.map(|p| p.name);
    for p in crate::env::acrobot::PARAMS.iter() {
        let shared = pendulum_names.contains(&p.name) || PARAMS.iter().any(|q| q.name == p.name);
        let default = format!("{}", (p.get)(&acrobot));
        if shared {
            // `dt`, `max_steps`, the starting intervals: Pendulum's names, Acrobot's defaults.
            append(
                &mut out,
                p.name,
                &format!("; Acrobot: {default} by default"),
            );
            continue;
        }
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: param_kind(p.kind),
            default,
            meaning: format!("Acrobot: {} [{}]", p.about, p.unit),
            omitted_at_default: false,
        });
    }
    let grid = crate::env::GridNaviParams::default();
    for p in crate::env::grid_navi::PARAMS.iter() {
        if p.name == "max_steps" {
            // Every environment's; the grid's default is VariBAD's 15.
            let default = (p.get)(&grid);
            append(
                &mut out,
                "max_steps",
                &format!("; GridNavi: {default} by default"),
            );
            continue;
        }
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: match p.name {
                "goal_x" | "goal_y" => "integer ≥ 0".into(),
                _ => "integer ≥ 2".into(),
            },
            default: format!("{}", (p.get)(&grid)),
            meaning: format!("GridNavi: {} [{}]", p.about, p.unit),
            omitted_at_default: false,
        });
    }
    let car = crate::env::MountainCarParams::default();
    for p in crate::env::mountain_car::PARAMS.iter() {
        let default = format!("{}", (p.get)(&car));
        if out.iter().any(|f| f.path == format!("env.{}", p.name)) {
            // `max_speed`, `max_steps`: Pendulum's names, MountainCar's defaults.
            let what = match p.name {
                "max_steps" => String::new(),
                _ => format!(", {} [{}]", p.about, p.unit),
            };
            append(
                &mut out,
                p.name,
                &format!("; MountainCar: {default} by default{what}"),
            );
            continue;
        }
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: param_kind(p.kind),
            default,
            meaning: format!("MountainCar: {}{}", p.about, unit_of(p.unit)),
            omitted_at_default: false,
        });
    }
    let robot = crate::env::PointRobotParams::default();
    for p in crate::env::point_robot::PARAMS.iter() {
        if p.name == "max_steps" {
            // Every environment's; the robot's default is PEARL's 20.
            let default = (p.get)(&robot);
            append(
                &mut out,
                "max_steps",
                &format!("; PointRobot: {default} by default"),
            );
            continue;
        }
        let default = match p.kind {
            ParamKind::Choice(names) => format!("\"{}\"", names[(p.get)(&robot) as usize]),
            _ => format!("{}", (p.get)(&robot)),
        };
        out.push(Field {
            path: format!("env.{}", p.name),
            kind: param_kind(p.kind),
            default,
            meaning: format!("PointRobot: {}{}", p.about, unit_of(p.unit)),
            omitted_at_default: false,
        });
    }
    out
}

/// Append `text` to the meaning of the row `env.{name}` (a name an earlier environment has).
fn append(out: &mut [Field], name: &str, text: &str) {
    if let Some(f) = out.iter_mut().find(|f| f.path == format!("env.{name}")) {
        f.meaning.push_str(text);
    }
}

/// ` [unit]`, or nothing for a number without one.
fn unit_of(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" [{unit}]")
    }
}

fn param_kind(kind: ParamKind) -> String {
    match kind {
        ParamKind::Real => "number".into(),
        ParamKind::Whole => "integer ≥ 1".into(),
        ParamKind::Choice(names) => quoted(names),
    }
}
