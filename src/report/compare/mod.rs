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
//! `side` opens and evaluates the two sides, `compute` compares them, `schema` is the
//! report's layout (`compare --json`), `text` prints it.

mod compute;
mod schema;
mod side;
mod text;

pub use compute::{compare, value_differences};
pub use schema::*;
pub use side::{compare_dirs, open, study_side, Arm, Kind, Opened, Options, Side, VariantScores};
pub use text::render;

/// Bumped when `compare --json`'s layout changes.
pub const COMPARE_FORMAT: u32 = 1;

/// How scores are normalised for the aggregates across variants, in words (printed and in the
/// JSON).
pub const NORMALISATION: &str = "each seed's mean return on a variant divided by that \
    variant's largest possible return, its episode cap (max_steps; CartPole pays 1 a step), so \
    1 is every trial balanced to the cap and 0 is nothing: the same fixed scale for every run \
    and study, whatever else either holds";

#[cfg(test)]
mod tests;
