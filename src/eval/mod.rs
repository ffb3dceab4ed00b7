//! Zero-shot evaluation: [`trials`] (paired, seeded trials of fresh probes), [`ablation`]
//! (context modes), [`analysis`] (what z carries), [`curve`] (returns as the probes grow), [`episodes`] (several episodes per task), [`paths`] (where a point robot's trial went) and [`sweep`] (a parameter grid). Nothing
//! here changes a parameter.

pub mod ablation;
pub mod adaptation;
pub mod analysis;
pub mod curve;
pub mod episodes;
pub mod paths;
pub mod sweep;
pub mod trials;

pub use ablation::{
    ablation_modes, evaluate, farthest, method_ablation_modes, ContextMode, VariantResult,
    NO_ADAPTATION,
};
pub use adaptation::greedy_means_adapted;
pub use analysis::{
    collect_contexts, context_quality, posterior_widths, Context, ContextQuality, ParamFit,
    PosteriorWidth,
};
pub use curve::{curve, CurveAxis, CurvePoint};
pub use episodes::Posterior;
pub use paths::{trial_paths, TrialPath};
pub use sweep::{sweep, Sweep};
pub use trials::{greedy_means, run_trials, EvalSettings, EvalWorkspace, TrialSpec};
