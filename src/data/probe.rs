//! The probe: a short rollout at the start of every episode whose transitions are the only thing
//! the context encoder sees of the variant's hidden dynamics.
//!
//! Input layout of the encoder, fixed by [`Probe::write_features`] and used by training and
//! evaluation alike: for each of the `probe_steps` transitions, in order,
//! `[state / OBS_SCALE (4), action as ±1 (1), (next_state − state) / DELTA_SCALE (4)]`,
//! so `FEATURES_PER_STEP = 9` numbers per transition (135 for 15 steps). The state change carries
//! the accelerations `tau·ẍ` and `tau·θ̈` that depend on the pole's mass and length.
//!
//! [`ProbeLayout::Signed`] appends `action · (next_state − state) / DELTA_SCALE (4)`, 13 numbers
//! per transition. CartPole's step is affine in the force, `Δ = f(s) + a·g(s, params)`, so `a·Δ`
//! carries `g` — the motor's sign and gain, and through them mass and length — linearly, where
//! the plain layout makes an encoder learn a product of two of its inputs.

use rand::Rng as _;

use crate::env::{Action, CartPole};
use crate::rng::Rng;

/// Numbers per transition in the plain layout (the first 9 of every layout).
pub const FEATURES_PER_STEP: usize = 9;

/// How a probe's transitions become encoder inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeLayout {
    /// `[s, a, Δ]`, 9 per transition (the paper's).
    #[default]
    Plain,
    /// `[s, a, Δ, a·Δ]`, 13 per transition.
    Signed,
}

impl ProbeLayout {
    /// Numbers per transition.
    pub fn per_step(self) -> usize {
        match self {
            ProbeLayout::Plain => FEATURES_PER_STEP,
            ProbeLayout::Signed => FEATURES_PER_STEP + 4,
        }
    }
}

/// Observation scale shared by the probe features and the policy input: the termination
/// thresholds for position and angle, typical magnitudes for the velocities.
pub const OBS_SCALE: [f64; 4] = [2.4, 3.0, 0.21, 3.0];

/// Typical one-step changes of each state component under Gymnasium's `tau = 0.02`.
pub const DELTA_SCALE: [f64; 4] = [0.02, 0.2, 0.02, 0.3];

/// One environment transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub state: [f64; 4],
    pub action: Action,
    pub next_state: [f64; 4],
}

/// Exactly `steps` transitions from a variant, collected from a fresh reset. If the probe's
/// episode terminates or truncates it is reset and continued, so the length is always `steps`.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    steps: usize,
    transitions: Vec<Transition>,
    /// Whether transition `k`'s state came from a reset (the first one's always does).
    fresh: Vec<bool>,
    resets: usize,
}

impl Probe {
    /// An empty probe buffer for `steps` transitions (allocated once, reused by `collect`).
    pub fn new(steps: usize) -> Probe {
        Probe {
            steps,
            transitions: Vec::with_capacity(steps),
            fresh: Vec::with_capacity(steps),
            resets: 0,
        }
    }

    /// Number of encoder inputs for a probe of `steps` transitions.
    pub fn feature_len(steps: usize, layout: ProbeLayout) -> usize {
        steps * layout.per_step()
    }

    /// Transitions per probe.
    pub fn steps(&self) -> usize {
        self.steps
    }

    pub fn transitions(&self) -> &[Transition] {
        &self.transitions
    }

    /// Whether transition `k` starts from a reset: the first, and any after the probe's
    /// episode ended (its predecessor's `next_state` is then not its `state`).
    pub fn starts_episode(&self, k: usize) -> bool {
        self.fresh[k]
    }

    /// Resets needed after the first (0 when the probe's episode lasted all the steps).
    pub fn resets(&self) -> usize {
        self.resets
    }

    /// Overwrite this probe with `steps` transitions in `env`, actions from `choose`.
    pub fn collect(
        &mut self,
        env: &mut CartPole,
        rng: &mut Rng,
        mut choose: impl FnMut(&[f64; 4], &mut Rng) -> Action,
    ) {
        self.transitions.clear();
        self.fresh.clear();
        self.resets = 0;
        let mut state = env.reset(rng);
        let mut fresh = true;
        while self.transitions.len() < self.steps {
            let action = choose(&state, rng);
            let step = env.step(action);
            self.transitions.push(Transition {
                state,
                action,
                next_state: step.obs,
            });
            self.fresh.push(fresh);
            state = step.obs;
            fresh = false;
            if (step.terminated || step.truncated) && self.transitions.len() < self.steps {
                state = env.reset(rng);
                self.resets += 1;
                fresh = true;
            }
        }
    }

    /// Uniformly random actions (the default probe policy).
    pub fn random_action(_state: &[f64; 4], rng: &mut Rng) -> Action {
        if rng.random::<bool>() {
            Action::Right
        } else {
            Action::Left
        }
    }

    /// Write the encoder input (layout in the module docs) into `row`.
    pub fn write_features(&self, layout: ProbeLayout, row: &mut [f64]) {
        assert_eq!(
            self.transitions.len(),
            self.steps,
            "a probe has exactly probe_steps transitions"
        );
        assert_eq!(
            row.len(),
            Probe::feature_len(self.steps, layout),
            "encoder input width"
        );
        for (t, chunk) in self
            .transitions
            .iter()
            .zip(row.chunks_exact_mut(layout.per_step()))
        {
            t.write_features(layout, chunk);
        }
    }
}

impl Transition {
    /// One transition's encoder input (`layout.per_step()` numbers, the layout in the module
    /// docs): the one place a transition becomes features, for probes and for the windows an
    /// episode re-encodes ([`crate::rollout`]).
    pub fn write_features(&self, layout: ProbeLayout, chunk: &mut [f64]) {
        assert_eq!(chunk.len(), layout.per_step(), "features per transition");
        let a = self.action.sign();
        for k in 0..4 {
            chunk[k] = self.state[k] / OBS_SCALE[k];
            chunk[5 + k] = (self.next_state[k] - self.state[k]) / DELTA_SCALE[k];
        }
        chunk[4] = a;
        if layout == ProbeLayout::Signed {
            for k in 0..4 {
                chunk[9 + k] = a * chunk[5 + k];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPoleParams;
    use rand::SeedableRng;

    #[test]
    fn probe_has_exactly_probe_steps_and_pads_by_reset() {
        // A very short, light pole under constant push falls in a few steps: resets are needed.
        let p = CartPoleParams {
            length: 0.05,
            masspole: 0.01,
            ..CartPoleParams::default()
        };
        let mut env = CartPole::new(p).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let mut probe = Probe::new(15);
        probe.collect(&mut env, &mut rng, |_, _| Action::Right);
        assert_eq!(probe.transitions().len(), 15);
        assert!(
            probe.resets() >= 1,
            "expected resets, got {}",
            probe.resets()
        );
        // After a reset the next transition starts from a fresh state in the reset box.
        let ts = probe.transitions();
        let restart = (1..15)
            .find(|&i| ts[i].state != ts[i - 1].next_state)
            .expect("a reset shows as a discontinuity");
        assert!(ts[restart].state.iter().all(|v| v.abs() <= 0.05));
        // A default CartPole survives 15 random steps most of the time: no reset then.
        let mut env = CartPole::new(CartPoleParams::default()).unwrap();
        probe.collect(&mut env, &mut rng, |_, _| Action::Left);
        assert_eq!(probe.transitions().len(), 15);
    }

    #[test]
    fn features_follow_the_documented_layout() {
        let mut env = CartPole::new(CartPoleParams::default()).unwrap();
        let mut rng = Rng::seed_from_u64(1);
        let mut probe = Probe::new(3);
        probe.collect(&mut env, &mut rng, Probe::random_action);
        let mut row = vec![0.0; Probe::feature_len(3, ProbeLayout::Plain)];
        probe.write_features(ProbeLayout::Plain, &mut row);
        let t1 = probe.transitions()[1];
        let chunk = &row[9..18];
        assert_eq!(chunk[2], t1.state[2] / OBS_SCALE[2]);
        assert_eq!(chunk[4], t1.action.sign());
        assert_eq!(chunk[8], (t1.next_state[3] - t1.state[3]) / DELTA_SCALE[3]);
        let mut signed = vec![0.0; Probe::feature_len(3, ProbeLayout::Signed)];
        probe.write_features(ProbeLayout::Signed, &mut signed);
        let chunk = &signed[13..26];
        assert_eq!(
            &chunk[..9],
            &row[9..18],
            "the signed layout extends the plain one"
        );
        assert_eq!(chunk[12], t1.action.sign() * chunk[8]);
    }
}
