//! The per-step hot path allocates nothing once its buffers have grown, at every SIMD level
//! this CPU runs: counted with a global allocator wrapper.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use metarl::agent::ActionMode;
use metarl::config::{Config, ProbePolicy};
use metarl::rng::{derive, Purpose};
use metarl::rollout::EpisodeBatch;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations counted while running three batches of `n` lockstep episodes (after the same
/// three as a warm-up), re-encoding every `reencode_every` steps (0: never), with the number of lockstep
/// steps.
fn count(n: usize, reencode_every: usize) -> (usize, usize) {
    count_with(n, reencode_every, false)
}

/// [`count`] for the case study's agent, or with `rl2` the RL² agent on it.
fn count_with(n: usize, reencode_every: usize, rl2: bool) -> (usize, usize) {
    let path = "configs/light-medium-heavy.json";
    // 30 updates: a policy that balances, 200-step episodes.
    count_in(path, n, reencode_every, rl2, 30, ActionMode::Greedy)
}

/// [`count`] for the agent of the config at `path` after `updates` updates, acting by `mode`.
fn count_in(
    path: &str,
    n: usize,
    reencode_every: usize,
    rl2: bool,
    updates: usize,
    mode: ActionMode,
) -> (usize, usize) {
    let mut config = Config::load(std::path::Path::new(path)).unwrap();
    if rl2 {
        config.agent.method = metarl::config::Method::Rl2;
    }
    let mut trainer = metarl::train::Trainer::new(config.clone(), 0);
    for _ in 0..updates {
        trainer.update().unwrap();
    }
    let agent = trainer.agent.clone();
    let mut cache = agent.new_cache();
    let mut batch = EpisodeBatch::default();
    let params: Vec<_> = config
        .variants(true, false)
        .iter()
        .map(|v| v.params)
        .collect();
    let episodes = |round: u64| -> Vec<_> {
        (0..n)
            .map(|i| {
                let p = params[i % params.len()];
                (p, derive(round, Purpose::Eval, 0, i as u64))
            })
            .collect()
    };
    // Three batches twice: the first pass grows the buffers to the longest of them, the
    // second is counted (growth is not per-step work; which batch is longest is not the test's
    // business).
    let inputs: Vec<Vec<_>> = (1..4).map(episodes).collect();
    let mut lockstep = 0;
    let mut before = 0;
    for pass in 0..2 {
        if pass == 1 {
            before = ALLOCATIONS.load(Ordering::Relaxed);
        }
        for input in &inputs {
            batch.reset(input.iter().cloned()).unwrap();
            batch.collect_probes(&agent, ProbePolicy::Random, &mut cache);
            batch.encode(&agent, &mut cache);
            batch.run_reencoding(&agent, &mut cache, mode, true, reencode_every);
            if pass == 1 {
                lockstep += batch.lengths.iter().max().copied().unwrap_or(0);
            }
        }
    }
    (ALLOCATIONS.load(Ordering::Relaxed) - before, lockstep)
}

#[test]
fn the_per_step_hot_path_allocates_nothing_at_every_level() {
    common::at_every_level("the_per_step_hot_path_allocates_nothing_of_its_own");
}

/// At the level `METARL_SIMD` sets (run by [`the_per_step_hot_path_allocates_nothing_at_every_level`]).
#[test]
#[ignore = "run once per SIMD level by the_per_step_hot_path_allocates_nothing_at_every_level"]
fn the_per_step_hot_path_allocates_nothing_of_its_own() {
    eprintln!("level {}", metarl::nn::simd_level());
    // Up to 5 rows per step every product follows the direct loop's arithmetic, from 6 rows
    // on the fused one: both in the kernel, which allocates nothing. Per batch,
    // collect_probes allocates two small scratch buffers; per step, nothing. Re-encoding at
    // every step (the windows, their features and the encoder's pass) adds nothing either.
    for (n, every) in [(5, 0), (5, 1), (6, 0), (6, 1)] {
        let (allocs, steps) = count(n, every);
        assert!(steps >= 300, "episodes too short to mean anything: {steps}");
        assert!(
            allocs <= 3 * 2,
            "{n} episodes, re-encoding every {every}: {allocs} allocations over {steps} lockstep steps"
        );
    }
    // The other heads, sampling: Pendulum's Gaussian (200-step episodes from the start),
    // Acrobot's three logits (up to 500 steps), the grid's five (15 steps: more episodes).
    for (world, path, sizes, least) in [
        (
            "Pendulum",
            "configs/pendulum-wide.json",
            [(5, 0), (6, 1)],
            300,
        ),
        (
            "Acrobot",
            "configs/acrobot-links.json",
            [(5, 0), (6, 1)],
            300,
        ),
        ("the grid", "configs/grid-navi.json", [(24, 0), (24, 1)], 15),
    ] {
        for (n, every) in sizes {
            let (allocs, steps) = count_in(path, n, every, false, 1, ActionMode::Sample);
            assert!(steps >= least, "{world}: episodes too short: {steps}");
            assert!(
                allocs <= 3 * 2,
                "{world}, {n} episodes, re-encoding every {every}: {allocs} allocations over \
                 {steps} lockstep steps"
            );
        }
    }
    // RL²: one GRU step and the head per lockstep step, nothing allocated either.
    let (allocs, steps) = count_with(5, 0, true);
    assert!(
        steps >= 300,
        "RL²: episodes too short to mean anything: {steps}"
    );
    assert!(
        allocs <= 3 * 2,
        "RL²: {allocs} allocations over {steps} lockstep steps"
    );
}
