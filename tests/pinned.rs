//! Training numbers pinned bit for bit: seeds 0–2 of both shipped configs, trained from
//! scratch, must end with exactly these parameters. A refactor that changes any draw, any
//! summation order or any default shows up here.
//!
//! Floating-point results depend on the matrix kernel matrixmultiply picks at run time
//! (AVX-512, FMA+AVX2, AVX, or portable), so the pins hold for the kernel they were recorded
//! with; on another one the test says so and checks only that training still solves.

use std::path::Path;

use metarl::config::Config;
use metarl::nn::{simd_level, Params};
use metarl::train::Trainer;

/// The kernel the pins were recorded with.
const PINNED_KERNEL: &str = "avx512";

/// `(config, seed, episodes to solve, FNV-1a hash of the final parameters' bits)`.
const PINS: [(&str, u64, usize, u64); 6] = [
    ("light-medium-heavy", 0, 120, 7798017085371148621),
    ("light-medium-heavy", 1, 120, 2192385109266816856),
    ("light-medium-heavy", 2, 120, 8210431102878440906),
    ("wide", 0, 368, 6282890891317210503),
    ("wide", 1, 560, 6470765780382287620),
    ("wide", 2, 224, 1678442501662302883),
];

fn fnv(values: &[f64]) -> u64 {
    values.iter().fold(0xcbf2_9ce4_8422_2325, |h, v| {
        v.to_bits().to_le_bytes().iter().fold(h, |h, b| {
            (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01B3)
        })
    })
}

#[test]
fn seeds_0_to_2_of_both_configs_train_to_pinned_parameters() {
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
    eprintln!("kernel {}; measured: {got:?}", simd_level());
    if simd_level() != PINNED_KERNEL {
        eprintln!("pins were recorded with the {PINNED_KERNEL} kernel: not compared here");
        return;
    }
    for (pin, g) in PINS.iter().zip(&got) {
        assert_eq!(pin, g, "pinned (config, seed, episodes, parameter hash)");
    }
}
