//! A study's results ([`Study`], written as `study.json`) and its report ([`render`], written
//! as `REPORT.md`). The report is rendered from the [`Study`] alone: every number in it is a
//! field of `study.json`, and every statement about where the context matters is computed
//! from those numbers.
//!
//! `schema` is `study.json`'s layout, `build` computes it from the modes' evaluations,
//! `sweep` holds the sweep over seeds, `markdown` renders `REPORT.md`, `files` writes and
//! reads both.

mod build;
mod files;
mod markdown;
mod schema;
mod sweep;

pub use build::{equivalence_margin, ModeInput, StudyHeader};
pub use files::{finished_study, save_study};
pub use markdown::{render, verdict, verdict_sentence};
pub use schema::*;
pub use sweep::write_sweep_over_seeds_csv;
