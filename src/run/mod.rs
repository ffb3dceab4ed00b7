//! Runs on disk. A run is a directory: `model.json` ([`checkpoint`], byte-reproducible),
//! `run.json` ([`info`], provenance and timings), `train.csv` and figures; [`single`] trains
//! one into its directory and resumes it. A multi-seed run ([`seeds`]) is a directory of
//! `seed-N/` runs with its plan (`seeds.json`) and summary (`seeds.csv`), trained by one
//! process or by several shards, and aggregated as it stands; a [`study`] is one multi-seed
//! run per context mode under one plan (`study-plan.json`). [`listing`] finds and summarises
//! the runs under a directory (`metarl runs`). [`evaluate`] is `eval` and `ablate` of a
//! run directory as pipelines (load, evaluate, show, write); [`observe`] is what a pipeline
//! tells its caller as it goes (results, warnings, progress, the stop flag); [`training`] is `train` (one seed, several,
//! a shard, `--resume`).

pub mod checkpoint;
pub mod evaluate;
pub mod info;
pub mod listing;
pub mod observe;
pub mod seeds;
pub mod single;
pub mod study;
pub mod training;

pub use checkpoint::Checkpoint;
pub use info::{RunInfo, Status};
pub use single::{Control, Outcome};
