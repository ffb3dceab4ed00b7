//! PEARL's context during training (Rakelly et al. 2019): for every training task, a ring of
//! its most recent transitions, each in the probe's layout ([`crate::data::probe`]); a
//! context is a draw of some of them, uniformly and with replacement, as PEARL samples its
//! per-task encoder buffer. A task is a training variant with fixed parameters (a ranged one
//! draws a new task every episode, which no buffer of recent transitions describes).

use rand::Rng as _;

use crate::rng::Rng;

/// One ring per task of the last `capacity` transitions, `per` numbers each.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskContexts {
    per: usize,
    capacity: usize,
    rings: Vec<Ring>,
}

#[derive(Debug, Clone, PartialEq, Default)]
struct Ring {
    /// `len × per` numbers; transition `i` at `i·per ..`.
    data: Vec<f64>,
    /// Where the next transition goes once the ring is full.
    head: usize,
    len: usize,
}

impl TaskContexts {
    /// Empty rings for `tasks` tasks, each keeping its last `capacity` transitions of `per`
    /// numbers.
    pub fn new(tasks: usize, capacity: usize, per: usize) -> TaskContexts {
        assert!(
            capacity > 0 && per > 0,
            "a ring holds at least one transition"
        );
        TaskContexts {
            per,
            capacity,
            rings: vec![Ring::default(); tasks],
        }
    }

    /// Numbers per transition.
    pub fn per(&self) -> usize {
        self.per
    }

    /// Transitions task `task` keeps now.
    pub fn len(&self, task: usize) -> usize {
        self.rings[task].len
    }

    /// Transition `i` of task `task` in storage order (oldest first until its ring wraps).
    pub fn get(&self, task: usize, i: usize) -> &[f64] {
        let ring = &self.rings[task];
        assert!(i < ring.len, "transition {i} of {}", ring.len);
        &ring.data[i * self.per..(i + 1) * self.per]
    }

    /// Append one transition (`per` numbers) of task `task`, overwriting its oldest when full.
    pub fn push(&mut self, task: usize, transition: &[f64]) {
        let per = self.per;
        assert_eq!(transition.len(), per, "numbers per transition");
        let ring = &mut self.rings[task];
        if ring.len < self.capacity {
            ring.data.extend_from_slice(transition);
            ring.len += 1;
        } else {
            let i = ring.head;
            ring.data[i * per..(i + 1) * per].copy_from_slice(transition);
            ring.head = (i + 1) % self.capacity;
        }
    }

    /// Every transition of `transitions` (a whole number of `per`-wide chunks), in order.
    pub fn extend(&mut self, task: usize, transitions: &[f64]) {
        assert!(
            transitions.len().is_multiple_of(self.per),
            "whole transitions"
        );
        for t in transitions.chunks_exact(self.per) {
            self.push(task, t);
        }
    }

    /// A context of task `task`: `out.len() / per` of its transitions drawn uniformly with
    /// replacement, written one after another into `out`.
    pub fn draw(&self, task: usize, rng: &mut Rng, out: &mut [f64]) {
        let per = self.per;
        let ring = &self.rings[task];
        assert!(ring.len > 0, "a context of a task with no transition");
        assert!(out.len().is_multiple_of(per), "whole transitions");
        for chunk in out.chunks_exact_mut(per) {
            let i = rng.random_range(0..ring.len);
            chunk.copy_from_slice(&ring.data[i * per..(i + 1) * per]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A transition of task `t`, number `k`: both readable back from its two numbers.
    fn t(task: usize, k: usize) -> [f64; 2] {
        [task as f64, k as f64]
    }

    #[test]
    fn each_task_keeps_its_own_most_recent_transitions() {
        let mut c = TaskContexts::new(3, 4, 2);
        for k in 0..10 {
            c.push(0, &t(0, k));
        }
        for k in 0..2 {
            c.push(2, &t(2, k));
        }
        assert_eq!((c.len(0), c.len(1), c.len(2)), (4, 0, 2));
        let mut out = vec![0.0; 2 * 400];
        let mut rng = Rng::seed_from_u64(5);
        c.draw(0, &mut rng, &mut out);
        let mut seen: Vec<usize> = out
            .chunks_exact(2)
            .map(|x| {
                assert_eq!(x[0], 0.0, "task 0's own");
                x[1] as usize
            })
            .collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen, vec![6, 7, 8, 9], "the last 4 of 10, every one drawn");
        c.draw(2, &mut rng, &mut out);
        assert!(out.chunks_exact(2).all(|x| x[0] == 2.0 && x[1] < 2.0));
    }

    #[test]
    fn extend_pushes_whole_transitions_in_order() {
        let mut c = TaskContexts::new(1, 3, 2);
        c.extend(0, &[0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0, 4.0]);
        assert_eq!(c.len(0), 3);
        let mut out = vec![0.0; 2 * 200];
        c.draw(0, &mut Rng::seed_from_u64(1), &mut out);
        let mut seen: Vec<f64> = out.chunks_exact(2).map(|x| x[1]).collect();
        seen.sort_by(f64::total_cmp);
        seen.dedup();
        assert_eq!(seen, vec![2.0, 3.0, 4.0], "the oldest overwritten");
    }
}
