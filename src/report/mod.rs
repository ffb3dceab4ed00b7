//! Reports: [`table`] (aligned text tables, CSV cells), [`training`] (summary, `train.csv`,
//! `seeds.csv`), [`results`] (evaluation tables, CSV and JSON), [`curve`] (adaptation curves), [`paths`] (the point robot's paths) and [`figures`] (SVG plots).
//! Statistics are named for what they are; parameters come from the one table
//! [`crate::env::PARAMS`].

pub mod compare;
pub mod curve;
pub mod figures;
pub mod paths;
pub mod results;
pub mod study;
pub mod table;
pub mod training;
pub mod vary;

pub use paths::write_paths_csv;
pub use results::{
    r2_over_seeds, results_json, results_table, seeds_results_json, seeds_results_table,
    seeds_summary_text, splits_over_seeds, write_context_csv, write_results_csv,
    write_seeds_results_csv, write_sweep_csv, EvalInfo, R2OverSeeds, SeedsCell, SeedsInfo,
    SeedsSummary,
};
pub use table::{fixed, num, opt, write_csv, Table};
pub use training::{
    seeds_curve, seeds_table, summary_table, write_seeds_csv, write_seeds_curve_csv,
    write_train_csv, SeedRow, SeedsCurve, SeedsCurvePoint,
};
