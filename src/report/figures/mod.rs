//! SVG figures (plotters, SVG backend only), one module per kind; every title names the run
//! and the seed. `chart` and `colour` are what they share, `log_axis` the sweep's axes.

mod bars;
mod chart;
mod colour;
mod curve;
mod embedding;
mod log_axis;
mod paths;
mod sweep;
mod training;

pub use bars::{ablation_bars, returns_per_variant, seeds_bars, Bar};
pub use chart::{solved_label, ErrorBars};
pub use curve::{adaptation_curve, CurveLine};
pub use embedding::{context_embedding, param_desc, pca_2d, varying_params};
pub use paths::point_robot_paths;
pub use sweep::sweep_heatmap;
pub use training::{seeds_training_curve, training_curve};
