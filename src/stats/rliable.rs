//! Aggregates over tasks for comparisons with few seeds, as rliable computes them (Agarwal et
//! al. 2021, "Deep Reinforcement Learning at the Edge of the Statistical Precipice"): the
//! interquartile mean of normalised scores ([`iqm`]), the probability of improvement
//! ([`probability_of_improvement`]), and a seeded stratified bootstrap for their 95% intervals
//! ([`Bootstrap`]).
//!
//! Scores are given per task (here: a variant), one value per run (here: a training seed's
//! mean over its trials): `scores[task][run]`. Tasks may hold different numbers of runs.

use serde::{Deserialize, Serialize};

use crate::rng::{self, Purpose};

/// The interquartile mean of every value of every task pooled, as `scipy.stats.trim_mean(x,
/// 0.25)` on the flattened scores (rliable's `aggregate_iqm`): sorted, `⌊n/4⌋` values cut from
/// each end, the mean of the rest. `NaN` for no values.
pub fn iqm(scores: &[Vec<f64>]) -> f64 {
    let mut all: Vec<f64> = scores.iter().flatten().copied().collect();
    if all.is_empty() {
        return f64::NAN;
    }
    all.sort_by(f64::total_cmp);
    let cut = all.len() / 4;
    let kept = &all[cut..all.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// P(X > Y): per task, the chance that a run of `x` scores above a run of `y`, ties counting
/// one half (the Mann–Whitney U of `x` over `n_x · n_y`), averaged over the tasks (rliable's
/// `probability_of_improvement`). Tasks are paired by position; a task empty on either side is
/// left out. `NaN` when none is left.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| !a.is_empty() && !b.is_empty())
        .map(|(a, b)| {
            let wins: f64 = a
                .iter()
                .map(|&u| {
                    b.iter()
                        .map(|&v| match u.total_cmp(&v) {
                            std::cmp::Ordering::Greater => 1.0,
                            std::cmp::Ordering::Equal => 0.5,
                            std::cmp::Ordering::Less => 0.0,
                        })
                        .sum::<f64>()
                })
                .sum();
            wins / (a.len() * b.len()) as f64
        })
        .collect();
    if per_task.is_empty() {
        return f64::NAN;
    }
    per_task.iter().sum::<f64>() / per_task.len() as f64
}

/// A point estimate with its bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The statistic on the scores themselves.
    pub estimate: f64,
    /// The 2.5th and 97.5th percentiles of the statistic over the resamples.
    pub low: f64,
    pub high: f64,
}

/// The four aggregates of one comparison of `x` (A) with `y` (B), each with its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aggregates {
    pub iqm_a: Interval,
    pub iqm_b: Interval,
    /// `iqm(A) − iqm(B)`, its interval from the same resamples.
    pub iqm_difference: Interval,
    /// P(A > B).
    pub probability_of_improvement: Interval,
}

/// The number of resamples of every interval [`Bootstrap::default`] gives.
pub const RESAMPLES: usize = 10_000;
/// The seed of [`Bootstrap::default`]: the same scores always give the same interval.
pub const SEED: u64 = 0;

/// A seeded stratified bootstrap (rliable's `StratifiedIndependentBootstrap`): every resample
/// draws, within each task, as many runs as the task holds, uniformly with replacement, from
/// that task's runs alone (the strata are the tasks), for A and B independently; the interval
/// is the 2.5th–97.5th percentile of the statistic over the resamples (linear interpolation,
/// numpy's default). A and B draw from separate streams of `seed`, so A's interval does not
/// depend on B's scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Bootstrap {
    pub resamples: usize,
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Bootstrap {
        Bootstrap {
            resamples: RESAMPLES,
            seed: SEED,
        }
    }
}

impl Bootstrap {
    /// IQM of A, of B, their difference and P(A > B), with intervals from the same resamples.
    pub fn aggregates(&self, x: &[Vec<f64>], y: &[Vec<f64>]) -> Aggregates {
        let (mut rx, mut ry) = (
            rng::derive(self.seed, Purpose::Bootstrap, 0, 0),
            rng::derive(self.seed, Purpose::Bootstrap, 1, 0),
        );
        let (mut bx, mut by) = (x.to_vec(), y.to_vec());
        let mut stats: [Vec<f64>; 4] = Default::default();
        for _ in 0..self.resamples {
            resample(x, &mut bx, &mut rx);
            resample(y, &mut by, &mut ry);
            let (ix, iy) = (iqm(&bx), iqm(&by));
            stats[0].push(ix);
            stats[1].push(iy);
            stats[2].push(ix - iy);
            stats[3].push(probability_of_improvement(&bx, &by));
        }
        let interval = |estimate: f64, values: &mut Vec<f64>| {
            values.sort_by(f64::total_cmp);
            Interval {
                estimate,
                low: percentile(values, 2.5),
                high: percentile(values, 97.5),
            }
        };
        let [s0, s1, s2, s3] = &mut stats;
        let (ix, iy) = (iqm(x), iqm(y));
        Aggregates {
            iqm_a: interval(ix, s0),
            iqm_b: interval(iy, s1),
            iqm_difference: interval(ix - iy, s2),
            probability_of_improvement: interval(probability_of_improvement(x, y), s3),
        }
    }
}

/// One stratified resample of `scores` into `out` (same shape): each task's runs drawn from
/// that task's runs.
fn resample(scores: &[Vec<f64>], out: &mut [Vec<f64>], rng: &mut rng::Rng) {
    for (task, drawn) in scores.iter().zip(out.iter_mut()) {
        for d in drawn.iter_mut() {
            *d = task[index_below(rng, task.len())];
        }
    }
}

/// A uniform index in `0..n` from the generator's next 64 bits (Lemire's multiply-shift; its
/// bias, below n / 2⁶⁴, is nil at these sizes). Written out so that the intervals depend only on
/// ChaCha8's stream, never on a rand version's sampling algorithm.
fn index_below(rng: &mut rng::Rng, n: usize) -> usize {
    use rand::RngCore;
    ((rng.next_u64() as u128 * n as u128) >> 64) as usize
}

/// The `p`-th percentile of sorted values, interpolating linearly between the two nearest
/// ranks (numpy's default): rank `h = (n − 1) · p / 100`. `NaN` for no values.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p / 100.0;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_trims_a_quarter_from_each_end() {
        // 8 values: 2 cut from each end, the mean of 3, 4, 5, 6.
        let s = vec![vec![8.0, 1.0, 3.0], vec![2.0, 6.0, 100.0, 4.0, 5.0]];
        assert_eq!(iqm(&s), 4.5);
        // 10 values: ⌊10/4⌋ = 2 cut each end (scipy's trim_mean), the mean of 2..=7.
        let ten = vec![(0..10).map(f64::from).collect::<Vec<_>>()];
        assert_eq!(iqm(&ten), 4.5);
        // 3 values: nothing cut.
        assert_eq!(iqm(&[vec![0.0, 0.0, 9.0]]), 3.0);
        // An outlier moves the mean, not the IQM.
        let with = vec![vec![1.0, 2.0, 3.0, 1000.0]];
        assert_eq!(iqm(&with), 2.5);
        assert!(iqm(&[]).is_nan());
    }

    #[test]
    fn probability_of_improvement_counts_pairs_and_half_ties() {
        // Task 1: pairs (x > y) of 3 × 2 = 6: 3 > 1, 3 > 2, 2 > 1, 2 = 2 (½), 1 = 1 (½) → 4 / 6.
        // Task 2: 10 above every y → 1. Mean over tasks: (2/3 + 1) / 2 = 5/6.
        let x = vec![vec![1.0, 2.0, 3.0], vec![10.0]];
        let y = vec![vec![1.0, 2.0], vec![0.0, 5.0]];
        assert!((probability_of_improvement(&x, &y) - 5.0 / 6.0).abs() < 1e-15);
        // Symmetric: P(Y > X) = 1 − P(X > Y) per task.
        assert!((probability_of_improvement(&y, &x) - 1.0 / 6.0).abs() < 1e-15);
        // The same scores: ½.
        assert_eq!(probability_of_improvement(&x, &x), 0.5);
        // Per-task means, not pooled pairs: one task of 1 × 1 and one of 2 × 2.
        let x = vec![vec![1.0], vec![0.0, 0.0]];
        let y = vec![vec![0.0], vec![1.0, 1.0]];
        assert_eq!(probability_of_improvement(&x, &y), 0.5);
    }

    #[test]
    fn percentiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        // np.percentile([1, 2, 3, 4], [2.5, 50, 97.5]) = [1.075, 2.5, 3.925]
        assert!((percentile(&v, 2.5) - 1.075).abs() < 1e-12);
        assert_eq!(percentile(&v, 50.0), 2.5);
        assert!((percentile(&v, 97.5) - 3.925).abs() < 1e-12);
        assert_eq!(percentile(&[7.0], 2.5), 7.0);
    }

    #[test]
    fn the_bootstrap_is_seeded_stratified_and_brackets_its_estimate() {
        let x = vec![vec![0.9, 1.0, 0.8, 0.95], vec![0.5, 0.6, 0.55, 0.7]];
        let y = vec![vec![0.7, 0.8, 0.6, 0.75], vec![0.5, 0.4, 0.45, 0.3]];
        let b = Bootstrap {
            resamples: 2000,
            seed: 3,
        };
        let a = b.aggregates(&x, &y);
        assert_eq!(
            a,
            b.aggregates(&x, &y),
            "the same inputs, the same intervals"
        );
        let other = Bootstrap { seed: 4, ..b }.aggregates(&x, &y);
        assert_ne!(a, other, "another seed, other resamples");
        for i in [
            a.iqm_a,
            a.iqm_b,
            a.iqm_difference,
            a.probability_of_improvement,
        ] {
            assert!(i.low <= i.estimate && i.estimate <= i.high, "{i:?}");
        }
        // Every x of a task beats every y of it except ties: P near 1, never above it.
        assert!(a.probability_of_improvement.high <= 1.0);
        assert!(a.probability_of_improvement.estimate > 0.8);
        // A's interval does not depend on B.
        let a2 = b.aggregates(&x, &[vec![0.0], vec![0.0]]);
        assert_eq!(a.iqm_a, a2.iqm_a);
        // Strata: a task whose runs all agree resamples to itself, so with every task
        // constant the intervals have no width — runs are never drawn across tasks.
        let c = vec![vec![1.0, 1.0, 1.0], vec![0.0, 0.0, 0.0]];
        let k = b.aggregates(&c, &c);
        assert_eq!((k.iqm_a.low, k.iqm_a.high), (0.5, 0.5));
        assert_eq!(
            (
                k.probability_of_improvement.low,
                k.probability_of_improvement.high
            ),
            (0.5, 0.5)
        );
    }

    #[test]
    fn indices_are_uniform_and_in_range() {
        let mut r = rng::derive(0, Purpose::Bootstrap, 0, 0);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[index_below(&mut r, 5)] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }
}
