//! Multi-seed runs: `DIR/seeds.json` (the plan: config and seeds, written before any seed
//! trains), one run per seed in `DIR/seed-N/`, and `DIR/seeds.csv` once all have finished.
//! The same function starts and resumes one: each seed is finished, resumed from its
//! checkpoint or started, so an interrupted run continues where it stopped.
//!
//! A run can also be trained in [`Shard`]s — separate processes, on one machine or several
//! sharing a filesystem, each training its slice of the plan into the same directory
//! ([`join_shard`], [`train_some_seeds`], [`leave_shard`]): each seed is guarded by its own
//! lock (`seed-N/.lock`), the directory's lock is held only while its shared files (`seeds.json`,
//! `run.json`, `seeds.csv`) are updated. [`aggregate`] says which planned seeds are complete
//! and why the others are missing.
//!
//! `plan` is `seeds.json`, `train` brings the seeds to the end, `status` says where
//! they stand, `shard` runs a slice of them; `text` names seed lists in messages and reads them (`--seeds`).

mod plan;
mod shard;
mod status;
mod text;
mod train;

pub use plan::{
    difference_text, first_difference, first_value_difference, seed_mismatch, SeedsPlan,
    PLAN_VERSION,
};
pub use shard::{join_shard, leave_shard, parse_shard, Shard, ShardSession, SHARED_FILES_WAIT};
pub use status::{
    aggregate, describe_statuses, load_seeds, seed_statuses, Aggregate, SeedRun, SeedState,
    SeedStatus,
};
pub use text::{diverged_seeds_text, parse_seeds, seeds_text, MAX_SEEDS};
pub use train::{finished_outcome, train_seeds, train_some_seeds};
