//! Runs on disk. A run is a directory: `model.json` ([`checkpoint`], byte-reproducible),
//! `run.json` ([`info`], provenance and timings), `train.csv` and figures; [`single`] trains
//! one into its directory and resumes it. A multi-seed run ([`seeds`]) is a directory of
//! `seed-N/` runs with its plan (`seeds.json`) and summary (`seeds.csv`), trained by one
//! process or by several shards, and aggregated as it stands; a [`study`] is one multi-seed
//! run per context mode under one plan (`study-plan.json`). [`listing`] finds and summarises
//! the runs under a directory (`metarl runs`).

pub mod checkpoint;
pub mod info;
pub mod listing;
pub mod seeds;
pub mod single;
pub mod study;

pub use checkpoint::Checkpoint;
pub use info::{RunInfo, Status};
pub use single::{Control, Outcome};
