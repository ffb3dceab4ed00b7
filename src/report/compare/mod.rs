//! `metarl compare A B`: two runs (single or multi-seed) or two studies, variant by variant,
//! split by split, and across variants.
//!
//! - Per variant and per split (each seed's mean over the split's variants): `A − B` with a
//!   95% t interval — paired on the per-seed differences when both sides hold the same
//!   training seeds evaluated with the same eval seeds and number of trials (the same trials),
//!   Welch's otherwise — and REPORT.md's verdict words ([`super::study::verdict`]).
//! - Across the variants of a split, rliable's aggregates ([`crate::stats::rliable`]): the
//!   interquartile mean of normalised scores of each side and their difference, and P(A > B),
//!   each with a seeded stratified-bootstrap 95% interval.
//! - The settings in which A and B differ: every config field that differs, by path.
//!
//! A run is evaluated afresh (greedy, one probe, its training seed as eval seed, as `eval`
//! does by default); a study's numbers are read from its `study.json` (which its REPORT.md
//! prints). Two studies are compared mode by mode; a run and a study compare the run with the
//! study's mode of the run's `agent.context`. [`open`] reads a side, [`compare`] compares two.
//!
//! `dirs` compares two directories: `side` opens and evaluates each, `compute` compares
//! them; `schema` is the report's layout (`compare --json`), `text` prints it.

mod compute;
mod dirs;
mod schema;
mod side;
mod text;

pub use compute::{compare, value_differences};
pub use dirs::{compare_dirs, Options};
pub use schema::*;
pub use side::{open, study_side, Arm, Opened, Side, VariantScores};
pub use text::render;

#[cfg(test)]
mod tests;
