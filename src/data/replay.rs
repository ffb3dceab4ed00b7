//! A bounded replay buffer of transitions `(s, a, r, s′, terminated)` for off-policy learning,
//! each tied to the episode it came from, whose encoder input (the probe's features, or an
//! oracle's parameters) and its task (the training variant it ran in) are kept once per
//! episode while any of its transitions remains.
//!
//! When full, a new transition overwrites the oldest; an episode's input is dropped once its
//! last transition has been. A time-limit truncation is stored as `terminated = false` with the
//! true next state: the state still has a future, and a critic bootstraps from it.

use std::collections::VecDeque;

use rand::Rng as _;

use crate::nn::Mat;
use crate::rng::Rng;

/// One transition as pushed.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// The (scaled) observation the action was taken in.
    pub obs: &'a [f64],
    /// The action's numbers (the buffer's `action_dim`): a continuous action as sampled (before
    /// any clip), a discrete one's index.
    pub action: &'a [f64],
    pub reward: f64,
    pub next_obs: &'a [f64],
    /// The episode ended here by termination (no future), not by the time limit.
    pub terminated: bool,
}

/// One stored transition and its episode's encoder input, as [`Replay::get`] reads it:
/// `(obs, action, reward, next_obs, terminated, features)`.
pub type Stored<'a> = (&'a [f64], &'a [f64], f64, &'a [f64], bool, &'a [f64]);

/// Transitions drawn for one gradient step (row `i` of each field is transition `i`).
#[derive(Debug, Clone, Default)]
pub struct ReplayBatch {
    pub obs: Mat,
    pub next_obs: Mat,
    /// `action_dim` numbers per transition.
    pub actions: Vec<f64>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    /// The encoder input of each transition's episode, one row per context: `(M, width)`
    /// from [`Replay::sample`]; `(k, width)` from [`Replay::sample_episodes`], whose episode
    /// `j` owns rows `j·per ..` of the other fields.
    pub features: Mat,
    /// Transitions per context row (1 from [`Replay::sample`]).
    pub per: usize,
    /// The task of each context row's episode.
    pub tasks: Vec<usize>,
}

/// The buffer: a ring of transitions and a queue of the episodes they belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    capacity: usize,
    obs_dim: usize,
    action_dim: usize,
    feature_width: usize,
    obs: Vec<f64>,
    next_obs: Vec<f64>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    /// The sequence number of each transition's episode.
    episode: Vec<u64>,
    /// Where the next transition goes.
    head: usize,
    len: usize,
    /// The encoder inputs of the episodes still referenced, oldest (`first_episode`) first.
    episodes: VecDeque<Vec<f64>>,
    /// Each of those episodes' task.
    tasks: VecDeque<usize>,
    /// Each of those episodes' first transition and count, as push sequence numbers.
    spans: VecDeque<(u64, u64)>,
    first_episode: u64,
    /// Transitions pushed so far (the next one's sequence number).
    pushed: u64,
}

impl Replay {
    /// An empty buffer of `capacity` transitions of `obs_dim` observations and `action_dim`
    /// action numbers, each episode's encoder input `feature_width` numbers.
    pub fn new(capacity: usize, obs_dim: usize, action_dim: usize, feature_width: usize) -> Replay {
        assert!(
            capacity > 0,
            "a replay buffer holds at least one transition"
        );
        Replay {
            capacity,
            obs_dim,
            action_dim,
            feature_width,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            terminated: Vec::new(),
            episode: Vec::new(),
            head: 0,
            len: 0,
            episodes: VecDeque::new(),
            tasks: VecDeque::new(),
            spans: VecDeque::new(),
            first_episode: 0,
            pushed: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Episodes with at least one transition in the buffer (or just started).
    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    /// Start an episode of task `task` whose encoder input is `features`; its transitions
    /// follow.
    pub fn start_episode(&mut self, features: &[f64], task: usize) {
        assert_eq!(features.len(), self.feature_width, "encoder input width");
        // An episode that got no transition is forgotten: only the newest can be empty.
        if self.spans.back().is_some_and(|s| s.1 == 0) {
            self.episodes.pop_back();
            self.tasks.pop_back();
            self.spans.pop_back();
        }
        self.episodes.push_back(features.to_vec());
        self.tasks.push_back(task);
        self.spans.push_back((self.pushed, 0));
    }

    /// Append a transition of the latest episode, overwriting the oldest when full.
    pub fn push(&mut self, step: Step) {
        let d = self.obs_dim;
        assert_eq!(step.obs.len(), d, "observation width");
        assert_eq!(step.next_obs.len(), d, "next observation width");
        let a = self.action_dim;
        assert_eq!(step.action.len(), a, "action width");
        assert!(!self.episodes.is_empty(), "a transition before any episode");
        let episode = self.first_episode + self.episodes.len() as u64 - 1;
        let i = self.head;
        if self.len < self.capacity {
            self.obs.extend_from_slice(step.obs);
            self.next_obs.extend_from_slice(step.next_obs);
            self.actions.extend_from_slice(step.action);
            self.rewards.push(step.reward);
            self.terminated.push(step.terminated);
            self.episode.push(episode);
            self.len += 1;
        } else {
            self.obs[i * d..(i + 1) * d].copy_from_slice(step.obs);
            self.next_obs[i * d..(i + 1) * d].copy_from_slice(step.next_obs);
            self.actions[i * a..(i + 1) * a].copy_from_slice(step.action);
            self.rewards[i] = step.reward;
            self.terminated[i] = step.terminated;
            self.episode[i] = episode;
        }
        self.head = (i + 1) % self.capacity;
        self.pushed += 1;
        self.spans.back_mut().expect("an episode").1 += 1;
        if self.len == self.capacity {
            // The oldest transition left is the next to be overwritten.
            let oldest = self.episode[self.head];
            while self.first_episode < oldest {
                self.episodes.pop_front();
                self.tasks.pop_front();
                self.spans.pop_front();
                self.first_episode += 1;
            }
        }
    }

    /// Transition `i` in storage order (oldest first until the ring wraps) and its episode's
    /// input: `(obs, action, reward, next_obs, terminated, features)`.
    pub fn get(&self, i: usize) -> Stored<'_> {
        let (d, a) = (self.obs_dim, self.action_dim);
        let e = (self.episode[i] - self.first_episode) as usize;
        (
            &self.obs[i * d..(i + 1) * d],
            &self.actions[i * a..(i + 1) * a],
            self.rewards[i],
            &self.next_obs[i * d..(i + 1) * d],
            self.terminated[i],
            &self.episodes[e],
        )
    }

    /// `m` transitions drawn uniformly (with replacement) into `out`.
    pub fn sample(&self, m: usize, rng: &mut Rng, out: &mut ReplayBatch) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        let d = self.obs_dim;
        out.obs.set_shape(m, d);
        out.next_obs.set_shape(m, d);
        out.features.set_shape(m, self.feature_width);
        out.per = 1;
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        out.tasks.clear();
        for j in 0..m {
            let i = rng.random_range(0..self.len);
            out.obs
                .row_mut(j)
                .copy_from_slice(&self.obs[i * d..(i + 1) * d]);
            out.next_obs
                .row_mut(j)
                .copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            out.actions
                .extend_from_slice(&self.actions[i * self.action_dim..(i + 1) * self.action_dim]);
            out.rewards.push(self.rewards[i]);
            out.terminated.push(self.terminated[i]);
            let e = (self.episode[i] - self.first_episode) as usize;
            out.features.row_mut(j).copy_from_slice(&self.episodes[e]);
            out.tasks.push(self.tasks[e]);
        }
    }
}

impl Replay {
    /// PEARL's meta-batch: `k` episodes drawn uniformly (with replacement) among those with a
    /// transition in the buffer, and `per` of each one's transitions drawn uniformly (with
    /// replacement) into `out`, episode `j`'s at rows `j·per ..`, its encoder input at
    /// `features` row `j`.
    pub fn sample_episodes(&self, k: usize, per: usize, rng: &mut Rng, out: &mut ReplayBatch) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        let d = self.obs_dim;
        let m = k * per;
        out.obs.set_shape(m, d);
        out.next_obs.set_shape(m, d);
        out.features.set_shape(k, self.feature_width);
        out.per = per;
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        out.tasks.clear();
        // Only the newest episode can be empty (started, nothing pushed yet).
        let stored = self.spans.len() - usize::from(self.spans.back().is_some_and(|s| s.1 == 0));
        let oldest_present = self.pushed - self.len as u64;
        for j in 0..k {
            let e = rng.random_range(0..stored);
            let (start, count) = self.spans[e];
            let first = start.max(oldest_present);
            out.features.row_mut(j).copy_from_slice(&self.episodes[e]);
            out.tasks.push(self.tasks[e]);
            for r in j * per..(j + 1) * per {
                let seq = rng.random_range(first..start + count);
                let i = (seq % self.capacity as u64) as usize;
                debug_assert_eq!(self.episode[i], self.first_episode + e as u64);
                out.obs
                    .row_mut(r)
                    .copy_from_slice(&self.obs[i * d..(i + 1) * d]);
                out.next_obs
                    .row_mut(r)
                    .copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
                out.actions.extend_from_slice(
                    &self.actions[i * self.action_dim..(i + 1) * self.action_dim],
                );
                out.rewards.push(self.rewards[i]);
                out.terminated.push(self.terminated[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn step(x: f64, terminated: bool) -> (Vec<f64>, Vec<f64>, bool) {
        (vec![x], vec![x + 0.5], terminated)
    }

    fn push(r: &mut Replay, x: f64) {
        let (o, n, t) = step(x, false);
        r.push(Step {
            obs: &o,
            action: &[x],
            reward: 10.0 * x,
            next_obs: &n,
            terminated: t,
        });
    }

    #[test]
    fn a_full_buffer_overwrites_the_oldest_and_drops_episodes_no_longer_referenced() {
        let mut r = Replay::new(3, 1, 1, 2);
        r.start_episode(&[0.0, 0.0], 0);
        push(&mut r, 1.0);
        push(&mut r, 2.0);
        r.start_episode(&[1.0, 1.0], 1);
        push(&mut r, 3.0);
        assert_eq!((r.len(), r.episodes()), (3, 2));
        // Overwrites 1.0; episode 0 still owns 2.0.
        push(&mut r, 4.0);
        assert_eq!(r.episodes(), 2);
        // Overwrites 2.0: episode 0 has nothing left.
        push(&mut r, 5.0);
        assert_eq!((r.len(), r.episodes()), (3, 1));
        let mut b = ReplayBatch::default();
        r.sample(200, &mut Rng::seed_from_u64(1), &mut b);
        let mut seen: Vec<f64> = b.actions.clone();
        seen.sort_by(f64::total_cmp);
        seen.dedup();
        assert_eq!(seen, vec![3.0, 4.0, 5.0]);
        for j in 0..200 {
            let x = b.actions[j];
            assert_eq!(b.obs.row(j), &[x]);
            assert_eq!(b.next_obs.row(j), &[x + 0.5]);
            assert_eq!(b.rewards[j], 10.0 * x);
            assert_eq!(b.features.row(j), &[1.0, 1.0], "its episode's input");
            assert_eq!(b.tasks[j], 1, "its episode's task");
        }
    }

    /// A meta-batch: `k` episodes, each with `per` of its own transitions still in the
    /// buffer and its input; every stored episode drawn, a partly overwritten one only for
    /// what is left of it, a started but empty one never.
    #[test]
    fn a_meta_batch_groups_each_episodes_transitions_under_its_input() {
        let mut r = Replay::new(7, 1, 1, 1);
        for e in 0..4 {
            r.start_episode(&[e as f64], e + 10);
            for t in 0..3 {
                push(&mut r, (10 * e + t) as f64);
            }
        }
        // Two episodes started with nothing pushed: the first is forgotten, the second kept.
        r.start_episode(&[8.0], 18);
        r.start_episode(&[9.0], 19);
        // 12 pushed into 7: episode 1 keeps 12 (one of three), 2 and 3 all theirs.
        assert_eq!(r.episodes(), 4);
        let mut b = ReplayBatch::default();
        let (k, per) = (40, 5);
        r.sample_episodes(k, per, &mut Rng::seed_from_u64(3), &mut b);
        assert_eq!((b.features.rows(), b.obs.rows(), b.per), (k, k * per, per));
        let mut episodes = std::collections::BTreeSet::new();
        let mut drawn = std::collections::BTreeSet::new();
        for j in 0..k {
            let e = b.features.row(j)[0];
            episodes.insert(e as i64);
            assert_eq!(b.tasks[j], e as usize + 10, "its episode's task");
            for row in j * per..(j + 1) * per {
                let x = b.actions[row];
                assert_eq!((x / 10.0).floor(), e, "row {row} belongs to episode {e}");
                assert_eq!(b.obs.row(row), &[x]);
                assert_eq!(b.rewards[row], 10.0 * x);
                drawn.insert(x as i64);
            }
        }
        assert_eq!(episodes.into_iter().collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(
            drawn.into_iter().collect::<Vec<_>>(),
            vec![12, 20, 21, 22, 30, 31, 32]
        );
    }

    #[test]
    fn each_transition_keeps_its_own_episodes_input() {
        let mut r = Replay::new(10, 1, 1, 1);
        for e in 0..4 {
            r.start_episode(&[e as f64], e + 10);
            for t in 0..2 {
                push(&mut r, (10 * e + t) as f64);
            }
        }
        let mut b = ReplayBatch::default();
        r.sample(100, &mut Rng::seed_from_u64(2), &mut b);
        for j in 0..100 {
            let e = (b.actions[j] / 10.0).floor();
            assert_eq!(b.features.row(j), &[e]);
            assert_eq!(b.tasks[j], e as usize + 10);
        }
    }

    /// Two-number actions stay together through overwriting, `sample` and `sample_episodes`.
    #[test]
    fn two_number_actions_travel_with_their_transition() {
        let mut r = Replay::new(4, 1, 2, 1);
        r.start_episode(&[0.0], 0);
        for x in 0..6 {
            let x = f64::from(x);
            r.push(Step {
                obs: &[x],
                action: &[x, -x],
                reward: 0.0,
                next_obs: &[x],
                terminated: false,
            });
        }
        assert_eq!(r.get(0).1, &[4.0, -4.0]);
        let mut b = ReplayBatch::default();
        r.sample(20, &mut Rng::seed_from_u64(1), &mut b);
        assert_eq!(b.actions.len(), 40);
        for j in 0..20 {
            let x = b.obs.row(j)[0];
            assert_eq!(&b.actions[2 * j..2 * j + 2], &[x, -x], "row {j}");
        }
        r.sample_episodes(2, 5, &mut Rng::seed_from_u64(2), &mut b);
        for j in 0..10 {
            let x = b.obs.row(j)[0];
            assert_eq!(&b.actions[2 * j..2 * j + 2], &[x, -x], "row {j}");
        }
    }
}
