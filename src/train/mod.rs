//! Meta-training: the loop ([`trainer`]: rollout, algorithm update, early stopping, best
//! parameters) and the state it carries between updates ([`state`]).

pub mod state;
pub mod trainer;

pub use state::{Best, Timings, TrainSummary, TrainerState, UpdateRecord};
pub use trainer::Trainer;
