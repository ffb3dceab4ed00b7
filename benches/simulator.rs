//! Raw CartPole step throughput, one core. `cargo bench --bench simulator`.
//!
//! Steps a batch of independent environments with a fixed pseudo-random action pattern and
//! resets on termination, like a vectorised env. Reports the best of several timed rounds.

use std::hint::black_box;
use std::time::Instant;

use metarl::env::{Action, CartPole, CartPoleParams};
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
}
