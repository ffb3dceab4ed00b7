//! Raw step throughput of each simulator, one core. `cargo bench --bench simulator`.
//!
//! Steps a batch of independent environments with a fixed pseudo-random action pattern and
//! resets on termination, like a vectorised env. Reports the best of several timed rounds.
//! CartPole first (its line unchanged), then Pendulum, Acrobot and MountainCarContinuous.

use std::hint::black_box;
use std::time::Instant;

use metarl::env::{acrobot, Action, CartPole, CartPoleParams};
use metarl::env::{Acrobot, AcrobotParams, MountainCar, MountainCarParams};
use metarl::env::{Pendulum, PendulumParams};
use rand::SeedableRng;

fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut envs: Vec<CartPole> = (0..64)
        .map(|i| {
            let p = CartPoleParams {
                masspole: 0.05 + 0.01 * i as f64,
                length: 0.4 + 0.01 * i as f64,
                ..CartPoleParams::default()
            };
            let mut e = CartPole::new(p).expect("valid parameters");
            e.reset(&mut rng);
            e
        })
        .collect();
    let steps_per_round = 20_000_000u64;
    let mut best = f64::INFINITY;
    let mut pattern = 0x9E37_79B9_7F4A_7C15u64;
    let mut resets = 0u64;
    for _round in 0..5 {
        let start = Instant::now();
        let mut n = 0u64;
        while n < steps_per_round {
            for env in envs.iter_mut() {
                pattern = pattern.rotate_left(1);
                let a = if pattern & 1 == 0 {
                    Action::Left
                } else {
                    Action::Right
                };
                let s = env.step(a);
                if s.terminated || s.truncated {
                    // Reset without the RNG's cost: the bench measures the physics.
                    env.set_state([0.01, 0.0, -0.01, 0.0]);
                    resets += 1;
                }
            }
            n += envs.len() as u64;
        }
        best = best.min(start.elapsed().as_secs_f64());
        black_box(&envs);
    }
    let rate = steps_per_round as f64 / best;
    println!(
        "simulator: {:.1} M steps/s (best of 5 rounds of {} steps, 64 envs, {} resets)",
        rate / 1e6,
        steps_per_round,
        resets
    );
    others();
}

/// Best-of-5 steps/s of `step` over `envs`, `steps_per_round` steps a round; `step` gets an
/// environment and 64 pseudo-random bits and says whether the episode ended (then it resets).
fn rate<E>(envs: &mut [E], steps_per_round: u64, mut step: impl FnMut(&mut E, u64)) -> f64 {
    let mut best = f64::INFINITY;
    let mut pattern = 0x9E37_79B9_7F4A_7C15u64;
    for _round in 0..5 {
        let start = Instant::now();
        let mut n = 0u64;
        while n < steps_per_round {
            for env in envs.iter_mut() {
                pattern = pattern.rotate_left(1) ^ 0x5851_F42D;
                step(env, pattern);
            }
            n += envs.len() as u64;
        }
        best = best.min(start.elapsed().as_secs_f64());
        black_box(&envs);
    }
    steps_per_round as f64 / best
}

fn report(name: &str, rate: f64, steps_per_round: u64) {
    println!(
        "{name}: {:.1} M steps/s (best of 5 rounds of {steps_per_round} steps, 64 envs)",
        rate / 1e6
    );
}

/// A torque or force in [-1.5, 1.5] × `scale` from the pattern's low bits (beyond the limits too).
fn continuous(bits: u64, scale: f64) -> f64 {
    ((bits & 0xFF) as f64 / 255.0 * 3.0 - 1.5) * scale
}

fn others() {
    let steps = 10_000_000u64;
    let mut pendulums: Vec<Pendulum> = (0..64)
        .map(|i| {
            let p = PendulumParams {
                m: 0.5 + 0.02 * i as f64,
                l: 0.6 + 0.01 * i as f64,
                ..PendulumParams::default()
            };
            let mut e = Pendulum::new(p).expect("valid parameters");
            e.set_state([3.0, 0.0]);
            e
        })
        .collect();
    let r = rate(&mut pendulums, steps, |e, bits| {
        if e.step(continuous(bits, 2.0)).truncated {
            e.set_state([3.0, 0.0]);
        }
    });
    report("pendulum", r, steps);

    let acrobot_steps = 2_000_000u64;
    let mut acrobots: Vec<Acrobot> = (0..64)
        .map(|i| {
            let p = AcrobotParams {
                link_mass_1: 0.5 + 0.02 * i as f64,
                link_length_1: 0.6 + 0.01 * i as f64,
                ..AcrobotParams::default()
            };
            let mut e = Acrobot::new(p).expect("valid parameters");
            e.set_state([0.05, -0.02, 0.0, 0.01]);
            e
        })
        .collect();
    let r = rate(&mut acrobots, acrobot_steps, |e, bits| {
        let a = acrobot::Action::from_index((bits % 3) as usize).expect("0, 1 or 2");
        let s = e.step(a);
        if s.terminated || s.truncated {
            e.set_state([0.05, -0.02, 0.0, 0.01]);
        }
    });
    report("acrobot", r, acrobot_steps);

    let mut cars: Vec<MountainCar> = (0..64)
        .map(|i| {
            let p = MountainCarParams {
                power: 0.0008 + 0.00003 * i as f64,
                ..MountainCarParams::default()
            };
            let mut e = MountainCar::new(p).expect("valid parameters");
            e.set_state([-0.5, 0.0]);
            e
        })
        .collect();
    let r = rate(&mut cars, steps, |e, bits| {
        let s = e.step(continuous(bits, 1.0));
        if s.terminated || s.truncated {
            e.set_state([-0.5, 0.0]);
        }
    });
    report("mountain-car-continuous", r, steps);
}
