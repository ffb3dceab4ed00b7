//! Re-encoding's windows: each running episode's most recent `probe_steps` transitions, from
//! the probe's tail on ([`EpisodeBatch::run_reencoding`]).

use super::EpisodeBatch;
use crate::agent::{Agent, AgentCache};
use crate::data::{Probe, Transition};
use crate::nn::Mat;

/// `probe_steps` transitions per episode (episode `i`'s at `i · probe_steps ..`), each a ring
/// whose oldest transition is at `oldest[i]`, and the due windows as one encoder input.
#[derive(Debug, Clone, Default)]
pub(super) struct Windows {
    ring: Vec<Transition>,
    oldest: Vec<usize>,
    /// `(due episodes, input_width)`.
    features: Mat,
}

impl Windows {
    /// Every episode's window starts as its probe.
    pub(super) fn start(&mut self, probes: &[Probe]) {
        self.ring.clear();
        for probe in probes {
            self.ring.extend_from_slice(probe.transitions());
        }
        self.oldest.clear();
        self.oldest.resize(probes.len(), 0);
    }

    /// Episode `i`'s newest transition overwrites its oldest.
    pub(super) fn push(&mut self, i: usize, steps: usize, transition: Transition) {
        let oldest = &mut self.oldest[i];
        self.ring[i * steps + *oldest] = transition;
        *oldest = (*oldest + 1) % steps;
    }
}

impl EpisodeBatch {
    /// `z = encoder(window)` (a posterior's mean) for every active episode, in one pass; the
    /// window oldest transition first, each in the probe's layout.
    pub(super) fn reencode(&mut self, agent: &Agent, cache: &mut AgentCache) {
        let layout = agent
            .probe_layout()
            .expect("a learned context reads probe features");
        let kind = agent.kind();
        let (steps, per) = (agent.probe_steps(), layout.per_step(kind));
        let w = &mut self.windows;
        w.features
            .set_shape(self.active.len(), Probe::feature_len(steps, layout, kind));
        for (j, &i) in self.active.iter().enumerate() {
            let ring = &w.ring[i * steps..(i + 1) * steps];
            let start = w.oldest[i];
            let row = w.features.row_mut(j);
            for (s, chunk) in row.chunks_exact_mut(per).enumerate() {
                ring[(start + s) % steps].write_features(kind, layout, chunk);
            }
        }
        let z = agent.encode(&w.features, None, &mut cache.encoder);
        for (j, &i) in self.active.iter().enumerate() {
            self.z.row_mut(i).copy_from_slice(z.row(j));
        }
    }
}
