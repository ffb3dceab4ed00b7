//! SAC's three losses on one gradient step's transitions, each forward beside its backward:
//! the twin critics' soft Bellman loss (into the critics and `z`), the actor's (into the
//! policy), and the temperature's. The targets are computed first and held fixed (no
//! gradient), as are the contexts the actor sees.
//!
//! Continuous actions (`k` dimensions): the actor is the agent's diagonal Gaussian policy, mean
//! `μ(s, z)` and a learned state-independent `log σ` per dimension, reparameterised
//! `ã = μ + σ ⊙ ε`; the critics read the action as sampled (the environment clips it, as
//! Gymnasium's Pendulum clips any torque).
//! Discrete actions: the critics give `Q(s, z, ·)` for every action and expectations over
//! `π(·|s, z)` replace samples (Christodoulou 2019).

// Rows are transitions, indexed across several parallel columns (actions, rewards, noise).
#![allow(clippy::needless_range_loop)]

use crate::agent::{Policy, PolicyCache};
use crate::env::MAX_ACT;
use crate::nn::{gaussian_log_prob, log_softmax, Mat, Mlp, MlpCache};

/// The transitions of one gradient step and their contexts.
#[derive(Debug, Clone, Copy)]
pub struct Transitions<'a> {
    /// `(M, d)` scaled observations.
    pub obs: &'a Mat,
    pub next_obs: &'a Mat,
    /// A continuous action as sampled (`k` numbers per row), or a discrete action's index.
    pub actions: &'a [f64],
    pub rewards: &'a [f64],
    pub terminated: &'a [bool],
    /// `(M, latent_dim)` the context of each transition's episode.
    pub z: &'a Mat,
}

/// How the critics read actions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActionInput {
    /// `dim` numbers, each divided by `scale` (the action's scale, as the probe's features
    /// divide it).
    Continuous { scale: f64, dim: usize },
    /// The critics output one value per action.
    Discrete,
}

/// Forward caches and scratch of the losses (reused from step to step).
#[derive(Debug, Clone, Default)]
pub struct LossWorkspace {
    policy_in: Mat,
    policy: PolicyCache,
    critic_in: Mat,
    critic: [MlpCache; 2],
    dout: Mat,
    dinputs: Mat,
    log_probs: Mat,
    q_min: Vec<f64>,
    /// Whether row `i`'s smaller critic is the second.
    second: Vec<bool>,
    dmu: Mat,
    /// The discrete actor's `α log π_a − min_k Q_k,a` of one row.
    g: Vec<f64>,
    actions: Vec<f64>,
}

/// Rows `[s, z]` (the policy's input; the critics' for discrete actions).
fn write_state_rows(obs: &Mat, z: &Mat, out: &mut Mat) {
    let (d, l) = (obs.cols(), z.cols());
    out.set_shape(obs.rows(), d + l);
    for r in 0..obs.rows() {
        let row = out.row_mut(r);
        row[..d].copy_from_slice(obs.row(r));
        row[d..].copy_from_slice(z.row(r));
    }
}

/// Rows `[s, z, a / scale]` for continuous actions, `[s, z]` for discrete ones.
fn write_critic_rows(obs: &Mat, z: &Mat, actions: &[f64], input: ActionInput, out: &mut Mat) {
    match input {
        ActionInput::Discrete => write_state_rows(obs, z, out),
        ActionInput::Continuous { scale, dim } => {
            let w = obs.cols() + z.cols();
            out.set_shape(obs.rows(), w + dim);
            for r in 0..obs.rows() {
                let row = out.row_mut(r);
                row[..obs.cols()].copy_from_slice(obs.row(r));
                row[obs.cols()..w].copy_from_slice(z.row(r));
                for j in 0..dim {
                    row[w + j] = actions[r * dim + j] / scale;
                }
            }
        }
    }
}

/// `log π(a)` of one row under the diagonal Gaussian: the dimensions' log-densities added.
fn row_log_prob(mu: &[f64], log_std: &[f64], a: &[f64]) -> f64 {
    let mut lp = 0.0;
    for j in 0..mu.len() {
        lp += gaussian_log_prob(mu[j], log_std[j], a[j]);
    }
    lp
}

/// The soft Bellman targets `y_i = r_i + γ (1 − terminated_i) V̄(s′_i)` (a truncated
/// transition bootstraps; only termination masks), with
/// continuous: `V̄ = min_k Q̄_k(s′, z, a′) − α log π(a′|s′, z)`, `a′ = μ′ + σ ⊙ ε′_i`;
/// discrete: `V̄ = Σ_a π(a|s′, z) (min_k Q̄_k(s′, z)_a − α log π(a|s′, z))`.
#[allow(clippy::too_many_arguments)] // the target's inputs, each a column of the step
pub fn soft_targets(
    policy: &Policy,
    targets: &[Mlp; 2],
    t: &Transitions,
    input: ActionInput,
    alpha: f64,
    gamma: f64,
    eps_next: &[f64],
    ws: &mut LossWorkspace,
    y: &mut Vec<f64>,
) {
    let m = t.obs.rows();
    write_state_rows(t.next_obs, t.z, &mut ws.policy_in);
    let out = policy.forward(ws.policy_in.view(), &mut ws.policy);
    y.clear();
    match input {
        ActionInput::Continuous { dim, .. } => {
            let log_std = policy.log_std().expect("a Gaussian head");
            ws.actions.clear();
            ws.q_min.clear(); // here: log π(a′|s′) per row
            for i in 0..m {
                let mu = out.row(i);
                for j in 0..dim {
                    ws.actions
                        .push(mu[j] + log_std[j].exp() * eps_next[i * dim + j]);
                }
                let a = &ws.actions[i * dim..];
                ws.q_min.push(row_log_prob(mu, log_std, a));
            }
            write_critic_rows(t.next_obs, t.z, &ws.actions, input, &mut ws.critic_in);
            let [c0, c1] = &mut ws.critic;
            let q0 = targets[0].forward(ws.critic_in.view(), c0);
            let q1 = targets[1].forward(ws.critic_in.view(), c1);
            for i in 0..m {
                let v = q0.row(i)[0].min(q1.row(i)[0]) - alpha * ws.q_min[i];
                let future = if t.terminated[i] { 0.0 } else { gamma * v };
                y.push(t.rewards[i] + future);
            }
        }
        ActionInput::Discrete => {
            log_softmax(out, &mut ws.log_probs);
            let [c0, c1] = &mut ws.critic;
            let q0 = targets[0].forward(ws.policy_in.view(), c0);
            let q1 = targets[1].forward(ws.policy_in.view(), c1);
            for i in 0..m {
                let lp = ws.log_probs.row(i);
                let v: f64 = (0..lp.len())
                    .map(|a| lp[a].exp() * (q0.get(i, a).min(q1.get(i, a)) - alpha * lp[a]))
                    .sum();
                let future = if t.terminated[i] { 0.0 } else { gamma * v };
                y.push(t.rewards[i] + future);
            }
        }
    }
}

// L = (1/M) Σ_i Σ_k ½ (Q_k(s_i, z_i, a_i) − y_i)²; dL/dQ_k,i = (Q_k,i − y_i)/M (for a discrete
// action only at the taken action's output). Accumulates both critics' gradients and dL/dz
// (M, latent_dim) into `dz` (overwritten); returns L.
pub fn critic_loss_and_backward(
    critics: &mut [Mlp; 2],
    t: &Transitions,
    input: ActionInput,
    y: &[f64],
    ws: &mut LossWorkspace,
    dz: &mut Mat,
) -> f64 {
    let m = t.obs.rows();
    let (d, l) = (t.obs.cols(), t.z.cols());
    write_critic_rows(t.obs, t.z, t.actions, input, &mut ws.critic_in);
    dz.set_shape(m, l);
    dz.fill(0.0);
    let mut loss = 0.0;
    for (k, critic) in critics.iter_mut().enumerate() {
        let q = critic.forward(ws.critic_in.view(), &mut ws.critic[k]);
        ws.dout.set_shape(m, q.cols());
        ws.dout.fill(0.0);
        for i in 0..m {
            let col = match input {
                ActionInput::Continuous { .. } => 0,
                ActionInput::Discrete => t.actions[i] as usize,
            };
            let err = q.get(i, col) - y[i];
            loss += 0.5 * err * err / m as f64;
            ws.dout.row_mut(i)[col] = err / m as f64;
        }
        critic.backward(
            ws.critic_in.view(),
            &mut ws.critic[k],
            &ws.dout,
            Some(&mut ws.dinputs),
        );
        for i in 0..m {
            for (g, &v) in dz.row_mut(i).iter_mut().zip(&ws.dinputs.row(i)[d..d + l]) {
                *g += v;
            }
        }
    }
    loss
}

/// What the actor's loss measured.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActorStats {
    pub loss: f64,
    /// The batch mean of `log π` (continuous: of the samples; discrete: its expectation), i.e.
    /// minus the entropy: what the temperature is tuned on.
    pub mean_log_prob: f64,
}

// Continuous: ã_ij = μ_ij + σ_j ε_ij, log π(ã_i) = Σ_j −½ ε_ij² − log σ_j − ½ log 2π (ε fixed),
//   J = (1/M) Σ_i α log π(ã_i) − min_k Q_k(s_i, z_i, ã_i);
//   dJ/dμ_ij = dJ/dã_ij = −(1/M) ∂Q_min/∂ã_ij,  dJ/d log σ_j = Σ_i dJ/dã_ij σ_j ε_ij − α.
// Discrete: g_a = α log π_a − min_k Q_k,a, J = (1/M) Σ_i Σ_a π_a g_a;
//   dJ/dlogit_b = π_b (g_b − Σ_a π_a g_a) / M (the critics are constants: no backward).
// Accumulates the policy's gradients (the critics' are overwritten scratch); `z` is held fixed.
pub fn actor_loss_and_backward(
    policy: &mut Policy,
    critics: &mut [Mlp; 2],
    t: &Transitions,
    input: ActionInput,
    alpha: f64,
    eps: &[f64],
    ws: &mut LossWorkspace,
) -> ActorStats {
    let m = t.obs.rows();
    let inv_m = 1.0 / m as f64;
    write_state_rows(t.obs, t.z, &mut ws.policy_in);
    policy.forward(ws.policy_in.view(), &mut ws.policy);
    let out = policy.logits(&ws.policy);
    let (mut loss, mut sum_lp) = (0.0, 0.0);
    match input {
        ActionInput::Continuous { scale, dim } => {
            // Copied out: the policy is borrowed mutably for its backward below.
            let mut log_std = [0.0; MAX_ACT];
            log_std[..dim].copy_from_slice(policy.log_std().expect("a Gaussian head"));
            let sigma = log_std.map(f64::exp);
            ws.actions.clear();
            for i in 0..m {
                for j in 0..dim {
                    ws.actions.push(out.row(i)[j] + sigma[j] * eps[i * dim + j]);
                }
            }
            write_critic_rows(t.obs, t.z, &ws.actions, input, &mut ws.critic_in);
            let w = ws.critic_in.cols() - dim;
            ws.q_min.clear();
            ws.second.clear();
            {
                let [c0, c1] = &mut ws.critic;
                let q0 = critics[0].forward(ws.critic_in.view(), c0);
                let q1 = critics[1].forward(ws.critic_in.view(), c1);
                for i in 0..m {
                    let (a, b) = (q0.row(i)[0], q1.row(i)[0]);
                    ws.second.push(b < a); // ties go to the first critic
                    ws.q_min.push(a.min(b));
                }
            }
            // dJ/dã_i through whichever critic is the smaller at row i.
            ws.dmu.set_shape(m, dim);
            ws.dmu.fill(0.0);
            for (k, critic) in critics.iter_mut().enumerate() {
                ws.dout.set_shape(m, 1);
                let mut any = false;
                for i in 0..m {
                    let chosen = ws.second[i] == (k == 1);
                    ws.dout.row_mut(i)[0] = if chosen { -inv_m } else { 0.0 };
                    any |= chosen;
                }
                if !any {
                    continue;
                }
                critic.backward(
                    ws.critic_in.view(),
                    &mut ws.critic[k],
                    &ws.dout,
                    Some(&mut ws.dinputs),
                );
                for i in 0..m {
                    if ws.second[i] == (k == 1) {
                        for j in 0..dim {
                            ws.dmu.row_mut(i)[j] += ws.dinputs.get(i, w + j) / scale;
                        }
                    }
                }
            }
            let mut dlog_std = [-alpha; MAX_ACT];
            for i in 0..m {
                let mut lp = 0.0;
                for j in 0..dim {
                    let e = eps[i * dim + j];
                    lp += -0.5 * e * e - log_std[j] - HALF_LN_TWO_PI;
                    dlog_std[j] += ws.dmu.row(i)[j] * sigma[j] * e;
                }
                sum_lp += lp;
                loss += inv_m * (alpha * lp - ws.q_min[i]);
            }
            policy.backward(&ws.policy_in, &mut ws.policy, &ws.dmu, &mut ws.dinputs);
            let head = policy.log_std.as_mut().expect("a Gaussian head");
            for (db, g) in head.layers[0].db.iter_mut().zip(dlog_std) {
                *db += g;
            }
        }
        ActionInput::Discrete => {
            log_softmax(out, &mut ws.log_probs);
            let n = ws.log_probs.cols();
            let [c0, c1] = &mut ws.critic;
            let q0 = critics[0].forward(ws.policy_in.view(), c0);
            let q1 = critics[1].forward(ws.policy_in.view(), c1);
            ws.dout.set_shape(m, n);
            ws.g.clear();
            ws.g.resize(n, 0.0);
            let g = &mut ws.g;
            for i in 0..m {
                let lp = ws.log_probs.row(i);
                let mut mean_g = 0.0;
                for a in 0..n {
                    g[a] = alpha * lp[a] - q0.get(i, a).min(q1.get(i, a));
                    mean_g += lp[a].exp() * g[a];
                    sum_lp += lp[a].exp() * lp[a];
                }
                loss += inv_m * mean_g;
                for a in 0..n {
                    ws.dout.row_mut(i)[a] = lp[a].exp() * (g[a] - mean_g) * inv_m;
                }
            }
            let dout = std::mem::take(&mut ws.dout);
            policy.backward(&ws.policy_in, &mut ws.policy, &dout, &mut ws.dinputs);
            ws.dout = dout;
        }
    }
    ActorStats {
        loss,
        mean_log_prob: sum_lp * inv_m,
    }
}

const HALF_LN_TWO_PI: f64 = 0.918_938_533_204_672_8;

// J(log α) = −log α · (E[log π] + H̄): dJ/d log α = −(E[log π] + H̄). Too little entropy
// (E[log π] > −H̄) makes the gradient negative: α grows.
pub fn temperature_grad(mean_log_prob: f64, target_entropy: f64) -> f64 {
    -(mean_log_prob + target_entropy)
}

/// `θ̄ ← τ θ + (1 − τ) θ̄` for every parameter of `target`.
pub fn soft_update(target: &mut Mlp, online: &Mlp, tau: f64) {
    for (lt, l) in target.layers.iter_mut().zip(&online.layers) {
        for (p, &q) in lt.w.as_mut_slice().iter_mut().zip(l.w.as_slice()) {
            *p = tau * q + (1.0 - tau) * *p;
        }
        for (p, &q) in lt.b.iter_mut().zip(&l.b) {
            *p = tau * q + (1.0 - tau) * *p;
        }
    }
}
