//! What experience looks like: the probe and the encoder's input layout ([`probe`]), the
//! steps of a batch of episodes ([`buffer`]), returns and advantages ([`returns`]), an off-policy replay buffer ([`replay`]), PEARL's per-task contexts ([`task_context`]), and the
//! run's hidden parameters as normalised targets ([`hidden`]). Knows nothing of networks.

pub mod buffer;
pub mod hidden;
pub mod probe;
pub mod replay;
pub mod returns;
pub mod task_context;

pub use buffer::Buffer;
pub use hidden::HiddenParams;
pub use probe::{
    Probe, ProbeLayout, Transition, DELTA_SCALE, FEATURES_PER_STEP, OBS_SCALE, RECORD_LAYOUT,
};
