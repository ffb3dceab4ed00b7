//! Training numbers pinned bit for bit: seeds 0–2 of both shipped configs, trained from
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
    eprintln!("level {}; measured: {got:?}", simd_level());
    for (pin, g) in PINS.iter().zip(&got) {
        assert_eq!(pin, g, "pinned (config, seed, episodes, parameter hash)");
    }
}
