//! Training numbers pinned bit for bit: seeds 0–2 of both shipped configs (and RL² on the case
//! study, seed 0, 96 episodes of PEARL-SAC with the probe as context, and Pendulum's Gaussian
//! head under PPO and SAC), trained from
//! scratch, must end with exactly these parameters at every SIMD level this CPU runs (each
//! level computes the same operations in the same order: a level is a speed, not a result). A
//! refactor that changes any draw, any summation order or any default shows up here.

mod common;

use std::path::Path;

use metarl::config::Config;
use metarl::nn::{simd_level, Params};
use metarl::train::Trainer;

/// `(config, seed, episodes to solve, FNV-1a hash of the final parameters' bits)`.
const PINS: [(&str, u64, usize, u64); 6] = [
    ("light-medium-heavy", 0, 120, 1139764715032362629),
    ("light-medium-heavy", 1, 252, 4481652604685184796),
    ("light-medium-heavy", 2, 132, 15915717888384575663),
    ("wide", 0, 384, 14100179061519820399),
    ("wide", 1, 352, 14720494066163242888),
    ("wide", 2, 224, 5238710973487399679),
];

/// RL² (`agent = {"method": "rl2"}`) on the case study, seed 0: its GRU, its step inputs and
/// its head (unchanged to the bit when RL² was opened to every discrete world).
const RL2_PIN: (u64, usize, u64) = (0, 192, 6241966939511913332);

/// PEARL-SAC (`reversed-pearl-sac.json` with `train.sac.context` and its sizes left out: each
/// replayed episode's own probe as context), seed 0, 96 episodes: `(env steps, parameter
/// hash)`. The same computation with the code of 13ed7ea (before recent contexts existed) gave
/// the same pair on the AVX2 Zen 3 (`cargo test --release` of this test's body there).
const SAC_PIN: (usize, u64) = (3619, 5920881191847370610);

/// Continuous actions (the Gaussian head, one torque): `pendulum-wide.json` (PPO) for 160
/// episodes and `pendulum-wide-sac.json` (SAC) for 8, seed 0: `(env steps, parameter hash)`
/// each. Computed with the code of 32a5e03 (before actions could have two numbers) and with
/// this code: the same on the AVX2 Zen 3.
const CONTINUOUS_PINS: [(&str, usize, usize, u64); 2] = [
    ("pendulum-wide", 160, 34400, 4328401029827557616),
    ("pendulum-wide-sac", 8, 1720, 18443197379968453501),
];

fn fnv(values: &[f64]) -> u64 {
    values.iter().fold(0xcbf2_9ce4_8422_2325, |h, v| {
        v.to_bits().to_le_bytes().iter().fold(h, |h, b| {
            (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01B3)
        })
    })
}

#[test]
fn the_pins_hold_at_every_level() {
    common::at_every_level("pins_at_this_level");
}

/// The pins at the level `METARL_SIMD` sets (run by [`the_pins_hold_at_every_level`]).
#[test]
#[ignore = "run once per SIMD level by the_pins_hold_at_every_level"]
fn pins_at_this_level() {
    let mut got = Vec::new();
    for (name, seed, _, _) in PINS {
        let path = format!("configs/{name}.json");
        let config = Config::load(Path::new(&path)).unwrap();
        let mut trainer = Trainer::new(config, seed);
        let summary = trainer.run(&mut |_, _| Ok(())).unwrap();
        assert!(summary.solved, "{name} seed {seed} not solved");
        got.push((
            name,
            seed,
            summary.episodes,
            fnv(&trainer.agent.flat_params()),
        ));
    }
    let text = std::fs::read_to_string("configs/light-medium-heavy.json").unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    json["agent"] = serde_json::json!({"method": "rl2"});
    let config = Config::from_json(&json.to_string()).unwrap();
    let mut trainer = Trainer::new(config, RL2_PIN.0);
    let summary = trainer.run(&mut |_, _| Ok(())).unwrap();
    let rl2 = (
        RL2_PIN.0,
        summary.episodes,
        fnv(&trainer.agent.flat_params()),
    );
    let text = std::fs::read_to_string("configs/reversed-pearl-sac.json").unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let sac = json["train"]["sac"].as_object_mut().unwrap();
    for field in ["context", "context_size", "context_buffer"] {
        sac.remove(field);
    }
    json["train"]["max_episodes"] = serde_json::json!(96);
    let mut trainer = Trainer::new(Config::from_json(&json.to_string()).unwrap(), 0);
    trainer.run(&mut |_, _| Ok(())).unwrap();
    let sac = (trainer.env_steps(), fnv(&trainer.agent.flat_params()));
    let continuous: Vec<(&str, usize, usize, u64)> = CONTINUOUS_PINS
        .iter()
        .map(|&(name, episodes, _, _)| {
            let text = std::fs::read_to_string(format!("configs/{name}.json")).unwrap();
            let mut json: serde_json::Value = serde_json::from_str(&text).unwrap();
            json["train"]["max_episodes"] = serde_json::json!(episodes);
            let mut trainer = Trainer::new(Config::from_json(&json.to_string()).unwrap(), 0);
            trainer.run(&mut |_, _| Ok(())).unwrap();
            let hash = fnv(&trainer.agent.flat_params());
            (name, episodes, trainer.env_steps(), hash)
        })
        .collect();
    eprintln!(
        "level {}; measured: {got:?}, RL² {rl2:?}, PEARL-SAC {sac:?}, continuous {continuous:?}",
        simd_level()
    );
    for (pin, g) in PINS.iter().zip(&got) {
        assert_eq!(pin, g, "pinned (config, seed, episodes, parameter hash)");
    }
    assert!(summary.solved, "RL² seed {} not solved", RL2_PIN.0);
    assert_eq!(RL2_PIN, rl2, "pinned RL² (seed, episodes, parameter hash)");
    assert_eq!(SAC_PIN, sac, "pinned PEARL-SAC (env steps, parameter hash)");
    for (pin, g) in CONTINUOUS_PINS.iter().zip(&continuous) {
        assert_eq!(
            pin, g,
            "pinned (config, episodes, env steps, parameter hash)"
        );
    }
}
