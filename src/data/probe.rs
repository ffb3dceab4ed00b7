//! The probe: a short rollout at the start of every episode whose transitions are the only thing
//! the context encoder sees of the variant's hidden dynamics.
//!
//! Input layout of the encoder, fixed by [`Probe::write_features`] and used by training and
//! evaluation alike: for each of the `probe_steps` transitions, in order,
//! `[state / obs scale (d), action / action scale (m), (next_state − state) / delta scale (d)]`
//! with `d` the environment's observation width, `m` its action's numbers (1 but for the point
//! robot's 2) and the scales its [`Scales`]. For CartPole
//! (`d = 4`, the action as ±1) that is `FEATURES_PER_STEP = 9` numbers per transition (135 for
//! 15 steps); the state change carries the accelerations `tau·ẍ` and `tau·θ̈` that depend on
//! the pole's mass and length. For Pendulum (`d = 3`, the torque over 2 N·m) it is 7, and the
//! change of `θ̇` carries `(3g/(2l) sin θ + 3u/(m l²)) dt`.
//!
//! [`ProbeLayout::Signed`] appends `action · (next_state − state) / delta scale (d)`, 13 numbers
//! per CartPole transition. CartPole's step is affine in the force, `Δ = f(s) + a·g(s, params)`,
//! so `a·Δ` carries `g` — the motor's sign and gain, and through them mass and length —
//! linearly, where the plain layout makes an encoder learn a product of two of its inputs.
//!
//! [`ProbeLayout::PlainReward`] and [`ProbeLayout::SignedReward`] append the reward over its
//! scale (PEARL's context is `(s, a, r, s′)`; tasks that differ in reward need it).

use crate::env::{Act, EnvKind, Obs, World, MAX_OBS};
use crate::rng::Rng;

/// Numbers per CartPole transition in the plain layout (the first 9 of every layout).
pub const FEATURES_PER_STEP: usize = 9;

/// The layout of the probes kept beside the encoder's input for the context objectives and
/// the learned probe policy, whatever the encoder reads: the plain layout and the reward (a
/// reward decoder needs the reward; the others read the plain part).
pub const RECORD_LAYOUT: ProbeLayout = ProbeLayout::PlainReward;

/// How a probe's transitions become encoder inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProbeLayout {
    /// `[s, a, Δ]`, 9 per transition (the paper's).
    #[default]
    Plain,
    /// `[s, a, Δ, a·Δ]`, 13 per transition.
    Signed,
    /// `[s, a, Δ, r]`: the plain layout and the reward (PEARL's context; 10 per transition).
    PlainReward,
    /// `[s, a, Δ, a·Δ, r]`.
    SignedReward,
}

impl ProbeLayout {
    /// Numbers per transition of an environment of `kind`.
    pub fn per_step(self, kind: EnvKind) -> usize {
        let d = kind.obs_dim();
        2 * d + kind.action_dim() + if self.signed() { d } else { 0 } + usize::from(self.reward())
    }

    /// Whether the layout holds `a·Δ`.
    pub fn signed(self) -> bool {
        matches!(self, ProbeLayout::Signed | ProbeLayout::SignedReward)
    }

    /// Whether the layout ends with the reward.
    pub fn reward(self) -> bool {
        matches!(self, ProbeLayout::PlainReward | ProbeLayout::SignedReward)
    }
}

/// CartPole's observation scale, shared by the probe features and the policy input: the
/// termination thresholds for position and angle, typical magnitudes for the velocities.
pub const OBS_SCALE: [f64; 4] = [2.4, 3.0, 0.21, 3.0];

/// Typical one-step changes of each CartPole state component under Gymnasium's `tau = 0.02`.
pub const DELTA_SCALE: [f64; 4] = [0.02, 0.2, 0.02, 0.3];

/// A CartPole scale in the fixed-size observation layout (1 after its four: never divided by).
const fn pad(scale: [f64; 4]) -> [f64; MAX_OBS] {
    let mut out = [1.0; MAX_OBS];
    let mut k = 0;
    while k < 4 {
        out[k] = scale[k];
        k += 1;
    }
    out
}

/// What an environment's observations, their one-step changes and its actions are divided by
/// in the encoder's and the policy's inputs (fixed per kind, never per variant: a scale must
/// not carry the hidden parameters). Entries past the observation width are unused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    pub obs: [f64; MAX_OBS],
    pub delta: [f64; MAX_OBS],
    pub action: f64,
    /// The reward's typical magnitude (in the reward layouts).
    pub reward: f64,
}

impl Scales {
    pub fn of(kind: EnvKind) -> &'static Scales {
        const CARTPOLE: Scales = Scales {
            obs: pad(OBS_SCALE),
            delta: pad(DELTA_SCALE),
            action: 1.0,
            reward: 1.0,
        };
        // `cos θ`, `sin θ` are within ±1 already; `θ̇` is at most 8 and typically a few rad/s.
        // One step of dt = 0.05 moves `cos`/`sin` by up to `|θ̇| dt` and `θ̇` by
        // `(15 sin θ + 3u) dt` ≲ 1 with the defaults; the torque limit is 2 N·m.
        const PENDULUM: Scales = Scales {
            obs: [1.0, 1.0, 4.0, 1.0, 1.0, 1.0],
            delta: [0.2, 0.2, 0.5, 1.0, 1.0, 1.0],
            action: 2.0,
            // −(θ² + 0.1 θ̇² + 0.001 u²) lies in [−16.3, 0].
            reward: 8.0,
        };
        // `cos`, `sin` of both angles within ±1; the speeds are limited to 4π and 9π and
        // typically a few rad/s. One step of dt = 0.2 moves `cos`/`sin` by up to `|θ̇| dt`; the
        // torque is −1, 0 or +1; every step but the last costs 1.
        const ACROBOT: Scales = Scales {
            obs: [1.0, 1.0, 1.0, 1.0, 4.0, 8.0],
            delta: [0.5, 0.5, 0.5, 0.5, 1.0, 2.0],
            action: 1.0,
            reward: 1.0,
        };
        // The grid's cells are 0 to 4 on VariBAD's grid, a move changes one by at most 1; the
        // action is the move's number (0 to 4); the reward +1 or −0.1.
        const GRID: Scales = Scales {
            obs: [2.0, 2.0, 1.0, 1.0, 1.0, 1.0],
            delta: [1.0; MAX_OBS],
            action: 2.0,
            reward: 1.0,
        };
        // The car's position is within [−1.2, 0.6], its speed at most 0.07 per step; a step
        // moves the position by the speed and the speed by at most `power` + 0.0025 (0.004
        // with the defaults); the force is clipped to ±1; a step costs 0.1 a², the goal pays 100.
        const MOUNTAIN_CAR: Scales = Scales {
            obs: [1.0, 0.05, 1.0, 1.0, 1.0, 1.0],
            delta: [0.05, 0.003, 1.0, 1.0, 1.0, 1.0],
            action: 1.0,
            reward: 10.0,
        };
        // The point robot's position is within about ±1 (the goals are on the unit circle), a
        // step moves it by at most 0.1 per axis; the sparse reward is within [0, 1].
        const POINT_ROBOT: Scales = Scales {
            obs: [1.0; MAX_OBS],
            delta: [0.1, 0.1, 1.0, 1.0, 1.0, 1.0],
            action: 0.1,
            reward: 1.0,
        };
        match kind {
            EnvKind::PointRobot => &POINT_ROBOT,
            EnvKind::CartPole => &CARTPOLE,
            EnvKind::Pendulum => &PENDULUM,
            EnvKind::Acrobot => &ACROBOT,
            EnvKind::MountainCarContinuous => &MOUNTAIN_CAR,
            EnvKind::GridNavi => &GRID,
        }
    }
}

/// One environment transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub state: Obs,
    pub action: Act,
    pub next_state: Obs,
    pub reward: f64,
}

/// Exactly `steps` transitions from a variant, collected from a fresh reset. If the probe's
/// episode terminates or truncates it is reset and continued, so the length is always `steps`.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    steps: usize,
    /// The environment the transitions come from (their layout depends on it).
    kind: EnvKind,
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
            kind: EnvKind::CartPole,
            transitions: Vec::with_capacity(steps),
            fresh: Vec::with_capacity(steps),
            resets: 0,
        }
    }

    /// Number of encoder inputs for a probe of `steps` transitions of an environment of `kind`.
    pub fn feature_len(steps: usize, layout: ProbeLayout, kind: EnvKind) -> usize {
        steps * layout.per_step(kind)
    }

    /// The environment of the last [`Probe::collect`].
    pub fn kind(&self) -> EnvKind {
        self.kind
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
        env: &mut World,
        rng: &mut Rng,
        mut choose: impl FnMut(&Obs, &mut Rng) -> Act,
    ) {
        self.kind = env.kind();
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
                reward: step.reward,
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

    /// Write the encoder input (layout in the module docs) into `row`.
    pub fn write_features(&self, layout: ProbeLayout, row: &mut [f64]) {
        assert_eq!(
            self.transitions.len(),
            self.steps,
            "a probe has exactly probe_steps transitions"
        );
        assert_eq!(
            row.len(),
            Probe::feature_len(self.steps, layout, self.kind),
            "encoder input width"
        );
        for (t, chunk) in self
            .transitions
            .iter()
            .zip(row.chunks_exact_mut(layout.per_step(self.kind)))
        {
            t.write_features(self.kind, layout, chunk);
        }
    }
}

impl Transition {
    /// One transition's encoder input (`layout.per_step()` numbers, the layout in the module
    /// docs): the one place a transition becomes features, for probes and for the windows an
    /// episode re-encodes ([`crate::rollout`]).
    /// `kind` is the environment's the transition comes from.
    pub fn write_features(&self, kind: EnvKind, layout: ProbeLayout, chunk: &mut [f64]) {
        assert_eq!(
            chunk.len(),
            layout.per_step(kind),
            "features per transition"
        );
        let (d, m, s) = (kind.obs_dim(), kind.action_dim(), Scales::of(kind));
        for k in 0..d {
            chunk[k] = self.state[k] / s.obs[k];
            chunk[d + m + k] = (self.next_state[k] - self.state[k]) / s.delta[k];
        }
        self.action.write_values(kind, &mut chunk[d..d + m]);
        for a in &mut chunk[d..d + m] {
            *a /= s.action;
        }
        if layout.signed() {
            // One action number: config validation refuses the signed layouts otherwise.
            assert_eq!(m, 1, "a signed layout takes one action number");
            let a = chunk[d];
            for k in 0..d {
                chunk[2 * d + 1 + k] = a * chunk[d + 1 + k];
            }
        }
        if layout.reward() {
            chunk[chunk.len() - 1] = self.reward / s.reward;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{CartPoleParams, EnvParams, PendulumParams};
    use rand::SeedableRng;

    fn random(env: &World) -> impl FnMut(&Obs, &mut Rng) -> Act {
        let space = env.params().action_space();
        move |_, rng| space.sample(rng)
    }

    #[test]
    fn probe_has_exactly_probe_steps_and_pads_by_reset() {
        // A very short, light pole under constant push falls in a few steps: resets are needed.
        let p = CartPoleParams {
            length: 0.05,
            masspole: 0.01,
            ..CartPoleParams::default()
        };
        let mut env = World::new(p.into()).unwrap();
        let mut rng = Rng::seed_from_u64(0);
        let mut probe = Probe::new(15);
        probe.collect(&mut env, &mut rng, |_, _| Act::Discrete(1));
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
        let mut env = World::new(CartPoleParams::default().into()).unwrap();
        probe.collect(&mut env, &mut rng, |_, _| Act::Discrete(0));
        assert_eq!(probe.transitions().len(), 15);
    }

    #[test]
    fn features_follow_the_documented_layout() {
        let mut env = World::new(CartPoleParams::default().into()).unwrap();
        let mut rng = Rng::seed_from_u64(1);
        let mut probe = Probe::new(3);
        let w = env.clone();
        probe.collect(&mut env, &mut rng, random(&w));
        let kind = EnvKind::CartPole;
        let mut row = vec![0.0; Probe::feature_len(3, ProbeLayout::Plain, kind)];
        probe.write_features(ProbeLayout::Plain, &mut row);
        let t1 = probe.transitions()[1];
        let chunk = &row[9..18];
        assert_eq!(chunk[2], t1.state[2] / OBS_SCALE[2]);
        assert_eq!(chunk[4], t1.action.value(EnvKind::CartPole));
        assert_eq!(chunk[8], (t1.next_state[3] - t1.state[3]) / DELTA_SCALE[3]);
        let mut signed = vec![0.0; Probe::feature_len(3, ProbeLayout::Signed, kind)];
        probe.write_features(ProbeLayout::Signed, &mut signed);
        let chunk = &signed[13..26];
        assert_eq!(
            &chunk[..9],
            &row[9..18],
            "the signed layout extends the plain one"
        );
        assert_eq!(chunk[12], t1.action.value(EnvKind::CartPole) * chunk[8]);
    }

    /// The reward layouts are the plain and signed ones with the reward over its scale
    /// appended; Pendulum's reward varies, and its scale divides it.
    #[test]
    fn reward_layouts_append_the_scaled_reward() {
        for (params, kind) in [
            (
                EnvParams::from(CartPoleParams::default()),
                EnvKind::CartPole,
            ),
            (
                EnvParams::Pendulum(PendulumParams::default()),
                EnvKind::Pendulum,
            ),
        ] {
            let mut env = World::new(params).unwrap();
            let mut rng = Rng::seed_from_u64(3);
            let mut probe = Probe::new(3);
            let w = env.clone();
            probe.collect(&mut env, &mut rng, random(&w));
            for (base, with) in [
                (ProbeLayout::Plain, ProbeLayout::PlainReward),
                (ProbeLayout::Signed, ProbeLayout::SignedReward),
            ] {
                let (p, q) = (base.per_step(kind), with.per_step(kind));
                assert_eq!(q, p + 1);
                let mut a = vec![0.0; 3 * p];
                let mut b = vec![0.0; 3 * q];
                probe.write_features(base, &mut a);
                probe.write_features(with, &mut b);
                for (k, t) in probe.transitions().iter().enumerate() {
                    assert_eq!(&b[k * q..k * q + p], &a[k * p..(k + 1) * p]);
                    assert_eq!(b[k * q + p], t.reward / Scales::of(kind).reward);
                }
            }
        }
        // Pendulum's probe rewards differ from step to step (a real signal, not a constant).
        let mut env = World::new(EnvParams::Pendulum(PendulumParams::default())).unwrap();
        let mut probe = Probe::new(3);
        let w = env.clone();
        probe.collect(&mut env, &mut Rng::seed_from_u64(4), random(&w));
        let r: Vec<f64> = probe.transitions().iter().map(|t| t.reward).collect();
        assert!(r[0] != r[1] && r.iter().all(|&v| v < 0.0), "{r:?}");
    }

    /// The point robot's transitions with the reward: 7 numbers, `[x, y, dx / 0.1, dy / 0.1,
    /// Δx / 0.1, Δy / 0.1, r]`, both action numbers in order.
    #[test]
    fn point_robot_features_hold_both_action_numbers() {
        let p = crate::env::PointRobotParams {
            reward: crate::env::point_robot::Reward::Dense,
            ..Default::default()
        };
        let mut env = World::new(EnvParams::PointRobot(p)).unwrap();
        let mut probe = Probe::new(3);
        let moves = [[0.05, -0.02], [0.3, 0.01], [-0.07, 0.09]];
        let mut k = 0;
        probe.collect(&mut env, &mut Rng::seed_from_u64(0), |_, _| {
            k += 1;
            Act::Continuous(moves[k - 1])
        });
        let kind = EnvKind::PointRobot;
        assert_eq!(ProbeLayout::PlainReward.per_step(kind), 7);
        let mut row = vec![0.0; Probe::feature_len(3, ProbeLayout::PlainReward, kind)];
        probe.write_features(ProbeLayout::PlainReward, &mut row);
        let t = probe.transitions()[1];
        let chunk = &row[7..14];
        assert_eq!(&chunk[..2], &t.state[..2]);
        assert_eq!(&chunk[2..4], &[0.3 / 0.1, 0.01 / 0.1]);
        // The move was clipped to 0.1 along x.
        assert!((chunk[4] - 1.0).abs() < 1e-12 && (chunk[5] - 0.1).abs() < 1e-12);
        assert_eq!(chunk[6], t.reward);
        assert!(t.reward < 0.0);
    }

    /// Pendulum's transitions: 7 numbers, `[cos θ, sin θ, θ̇ / 4, u / 2, Δ / scale]`.
    #[test]
    fn pendulum_features_follow_the_documented_layout() {
        let mut env = World::new(EnvParams::Pendulum(PendulumParams::default())).unwrap();
        let mut rng = Rng::seed_from_u64(2);
        let mut probe = Probe::new(4);
        let w = env.clone();
        probe.collect(&mut env, &mut rng, random(&w));
        let kind = EnvKind::Pendulum;
        assert_eq!(probe.kind(), kind);
        let mut row = vec![0.0; Probe::feature_len(4, ProbeLayout::Plain, kind)];
        assert_eq!(row.len(), 28);
        probe.write_features(ProbeLayout::Plain, &mut row);
        let t2 = probe.transitions()[2];
        let chunk = &row[14..21];
        assert_eq!(chunk[1], t2.state[1]);
        assert_eq!(chunk[2], t2.state[2] / 4.0);
        assert_eq!(chunk[3], t2.action.value(EnvKind::Pendulum) / 2.0);
        assert_eq!(chunk[6], (t2.next_state[2] - t2.state[2]) / 0.5);
        assert!(
            t2.action.value(EnvKind::Pendulum).abs() <= 2.0
                && t2.action.value(EnvKind::Pendulum) != 0.0
        );
    }
}
