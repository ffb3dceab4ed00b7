//! Pendulum, Acrobot and MountainCarContinuous replay trajectories recorded from Gymnasium
//! itself (`tests/data/gym/record.py`, not run here) and must match them to the bit: every
//! internal state, observation and reward, and both flags, after every step.
//!
//! The worst difference is reported in ulps (of float64 for states and rewards, of float32 for
//! observations and MountainCar's state): `cargo test --release --test gym_fixtures -- --nocapture`.

use std::path::Path;

use metarl::env::table::{find, Param};
use metarl::env::{acrobot, mountain_car, pendulum, Acrobot, MountainCar, Pendulum};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    env: String,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    params: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    state_dtype: Option<String>,
    start: Vec<f64>,
    actions: Vec<serde_json::Value>,
    steps: Vec<Recorded>,
}

#[derive(Deserialize)]
struct Recorded {
    state: Vec<f64>,
    obs: Vec<f64>,
    reward: f64,
    terminated: bool,
    truncated: bool,
}

fn load(name: &str) -> Fixture {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gym")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path:?}: {e}"))
}

/// The case's parameters set through the environment's table (every recorded name must be
/// a parameter there).
fn params<P: Default>(table: &[Param<P>], case: &Case) -> P {
    let mut p = P::default();
    for (name, value) in &case.params {
        let spec =
            find(table, name).unwrap_or_else(|| panic!("{}: no parameter {name}", case.name));
        (spec.set)(&mut p, value.as_f64().unwrap());
    }
    p
}

/// Distance in ulps between two float64s (0 for identical bits; ±0 are one apart, which
/// also counts as a difference).
fn ulps64(a: f64, b: f64) -> u64 {
    let key = |x: f64| {
        let bits = x.to_bits() as i64;
        if bits < 0 {
            i64::MIN - bits
        } else {
            bits
        }
    };
    if a.to_bits() == b.to_bits() {
        0
    } else if a.is_nan() || b.is_nan() {
        u64::MAX
    } else {
        key(a).abs_diff(key(b)).max(1)
    }
}

/// Distance in float32 ulps between two float32 values held in float64s.
fn ulps32(a: f64, b: f64) -> u64 {
    let key = |x: f64| {
        let bits = (x as f32).to_bits() as i32 as i64;
        if bits < 0 {
            i32::MIN as i64 - bits
        } else {
            bits
        }
    };
    if a.to_bits() == b.to_bits() {
        0
    } else {
        key(a).abs_diff(key(b)).max(1)
    }
}

/// The worst differences over a fixture, with where they happened.
#[derive(Default)]
struct Worst {
    steps: usize,
    state: (u64, String),
    obs: (u64, String),
    reward: (u64, String),
    flags: Vec<String>,
}

impl Worst {
    fn note(slot: &mut (u64, String), d: u64, at: impl FnOnce() -> String) {
        if d > slot.0 || (d > 0 && slot.1.is_empty()) {
            *slot = (d, at());
        }
    }

    /// Compare one step; `state_f32`: the state is float32 (ulps counted in float32).
    #[allow(clippy::too_many_arguments)]
    fn check(
        &mut self,
        case: &str,
        t: usize,
        want: &Recorded,
        state: &[f64],
        state_f32: bool,
        obs: &[f64],
        reward: f64,
        flags: (bool, bool),
    ) {
        self.steps += 1;
        assert_eq!(state.len(), want.state.len());
        assert_eq!(obs.len(), want.obs.len());
        for (k, (&g, &w)) in state.iter().zip(&want.state).enumerate() {
            let d = if state_f32 {
                ulps32(g, w)
            } else {
                ulps64(g, w)
            };
            Worst::note(&mut self.state, d, || {
                format!("{case} step {t} state[{k}]: {g:e} vs {w:e}")
            });
        }
        for (k, (&g, &w)) in obs.iter().zip(&want.obs).enumerate() {
            Worst::note(&mut self.obs, ulps32(g, w), || {
                format!("{case} step {t} obs[{k}]: {g:e} vs {w:e}")
            });
        }
        Worst::note(&mut self.reward, ulps64(reward, want.reward), || {
            format!("{case} step {t} reward: {reward:e} vs {:e}", want.reward)
        });
        if flags != (want.terminated, want.truncated) {
            self.flags.push(format!(
                "{case} step {t}: (terminated, truncated) {flags:?} vs {:?}",
                (want.terminated, want.truncated)
            ));
        }
    }

    fn assert_exact(&self, env: &str, cases: usize) {
        eprintln!(
            "{env}: {cases} cases, {} steps; worst state {} ulp, obs {} ulp (float32), reward {} ulp; {} flag mismatches",
            self.steps,
            self.state.0,
            self.obs.0,
            self.reward.0,
            self.flags.len()
        );
        let mut problems = Vec::new();
        for (what, (d, at)) in [
            ("state", &self.state),
            ("obs", &self.obs),
            ("reward", &self.reward),
        ] {
            if *d > 0 {
                problems.push(format!("{what}: {d} ulp at {at}"));
            }
        }
        problems.extend(self.flags.iter().take(5).cloned());
        assert!(
            problems.is_empty(),
            "{env} differs from Gymnasium:\n{}",
            problems.join("\n")
        );
    }
}

#[test]
fn pendulum_matches_gymnasium_bit_for_bit() {
    let fx = load("pendulum.json");
    assert_eq!(fx.env, "Pendulum-v1");
    assert_eq!(fx.cases.len(), 30);
    let mut worst = Worst::default();
    for case in &fx.cases {
        let p: pendulum::PendulumParams = params(&pendulum::PARAMS, case);
        let mut env = Pendulum::new(p).unwrap();
        env.set_state(case.start[..].try_into().unwrap());
        for (t, (a, want)) in case.actions.iter().zip(&case.steps).enumerate() {
            let s = env.step(a.as_f64().unwrap());
            let flags = (s.terminated, s.truncated);
            worst.check(
                &case.name,
                t,
                want,
                &env.state(),
                false,
                &s.obs,
                s.reward,
                flags,
            );
        }
    }
    worst.assert_exact("Pendulum-v1", fx.cases.len());
}

#[test]
fn acrobot_matches_gymnasium_bit_for_bit() {
    let fx = load("acrobot.json");
    assert_eq!(fx.env, "Acrobot-v1");
    assert_eq!(fx.cases.len(), 30);
    let mut worst = Worst::default();
    for case in &fx.cases {
        let p: acrobot::AcrobotParams = params(&acrobot::PARAMS, case);
        let mut env = Acrobot::new(p).unwrap();
        env.set_state(case.start[..].try_into().unwrap());
        for (t, (a, want)) in case.actions.iter().zip(&case.steps).enumerate() {
            let action = acrobot::Action::from_index(a.as_u64().unwrap() as usize).unwrap();
            let s = env.step(action);
            let flags = (s.terminated, s.truncated);
            worst.check(
                &case.name,
                t,
                want,
                &env.state(),
                false,
                &s.obs,
                s.reward,
                flags,
            );
        }
    }
    worst.assert_exact("Acrobot-v1", fx.cases.len());
}

#[test]
fn mountain_car_matches_gymnasium_bit_for_bit() {
    let fx = load("mountain_car_continuous.json");
    assert_eq!(fx.env, "MountainCarContinuous-v0");
    assert_eq!(fx.cases.len(), 30);
    let mut worst = Worst::default();
    let mut float64_starts = 0;
    for case in &fx.cases {
        let p: mountain_car::MountainCarParams = params(&mountain_car::PARAMS, case);
        let mut env = MountainCar::new(p).unwrap();
        let start: [f64; 2] = case.start[..].try_into().unwrap();
        match case.state_dtype.as_deref() {
            Some("float64") => {
                env.set_state_float64(start);
                float64_starts += 1;
            }
            Some("float32") => env.set_state(start),
            other => panic!("{}: state_dtype {other:?}", case.name),
        }
        for (t, (a, want)) in case.actions.iter().zip(&case.steps).enumerate() {
            let s = env.step(a.as_f64().unwrap());
            let flags = (s.terminated, s.truncated);
            worst.check(
                &case.name,
                t,
                want,
                &env.state(),
                true,
                &s.obs,
                s.reward,
                flags,
            );
        }
    }
    assert!(float64_starts > 0);
    worst.assert_exact("MountainCarContinuous-v0", fx.cases.len());
}

/// The fixtures reach what they are meant to test: clipping, wrapping, termination, truncation.
#[test]
fn the_fixtures_cover_the_edges() {
    let count = |fx: &Fixture, f: &dyn Fn(&Case, &Recorded) -> bool| -> usize {
        fx.cases
            .iter()
            .map(|c| c.steps.iter().filter(|s| f(c, s)).count())
            .sum()
    };
    let p = |c: &Case, k: &str| c.params[k].as_f64().unwrap();
    let pend = load("pendulum.json");
    assert!(count(&pend, &|_, s| s.truncated) > 0);
    assert!(count(&pend, &|c, s| s.state[1].abs() == p(c, "max_speed")) > 10);
    assert!(
        pend.cases
            .iter()
            .flat_map(|c| c.actions.iter().map(move |a| (c, a)))
            .filter(|(c, a)| a.as_f64().unwrap().abs() > p(c, "max_torque"))
            .count()
            > 100
    );
    let acro = load("acrobot.json");
    assert!(count(&acro, &|_, s| s.terminated) > 50);
    assert!(count(&acro, &|_, s| s.truncated) > 0);
    assert!(count(&acro, &|c, s| s.state[2].abs() == p(c, "max_vel_1")) > 5);
    assert!(count(&acro, &|c, s| s.state[3].abs() == p(c, "max_vel_2")) > 5);
    let car = load("mountain_car_continuous.json");
    let f32_of = |x: f64| f64::from(x as f32);
    assert!(count(&car, &|_, s| s.terminated) > 50);
    assert!(count(&car, &|_, s| s.truncated) > 0);
    assert!(count(&car, &|c, s| s.state[0] == f32_of(p(c, "min_position"))) > 5);
    assert!(count(&car, &|c, s| s.state[0] == f32_of(p(c, "max_position"))) > 5);
    assert!(count(&car, &|c, s| s.state[1].abs() == f32_of(p(c, "max_speed"))) > 5);
}
