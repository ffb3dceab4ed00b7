//! Discounted returns-to-go and REINFORCE's advantages, on a time-major [`super::Buffer`].

use serde::{Deserialize, Serialize};

/// What is subtracted from the returns-to-go.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// The mean return-to-go of the batch's episodes at the same timestep.
    #[default]
    TimestepMean,
    /// Raw returns-to-go.
    None,
}

/// Discounted returns-to-go for rows in lockstep order (each episode's rows in time order):
/// `G_t = r_t + γ G_{t+1}`, computed backwards with one running sum per episode.
pub fn returns_to_go(
    rewards: &[f64],
    episode: &[usize],
    num_episodes: usize,
    gamma: f64,
    running: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    running.clear();
    running.resize(num_episodes, 0.0);
    out.clear();
    out.resize(rewards.len(), 0.0);
    for r in (0..rewards.len()).rev() {
        let g = &mut running[episode[r]];
        *g = rewards[r] + gamma * *g;
        out[r] = *g;
    }
}

/// Scratch buffers of [`advantages`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    sums: Vec<f64>,
    counts: Vec<f64>,
}

/// Advantages from returns-to-go: subtract the baseline, then optionally normalise to zero mean
/// and unit variance over all rows.
pub fn advantages(
    rtg: &[f64],
    timestep: &[usize],
    baseline: Baseline,
    normalize: bool,
    scratch: &mut Scratch,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.extend_from_slice(rtg);
    if baseline == Baseline::TimestepMean {
        let Scratch { sums, counts } = scratch;
        let horizon = timestep.iter().max().map_or(0, |t| t + 1);
        sums.clear();
        sums.resize(horizon, 0.0);
        counts.clear();
        counts.resize(horizon, 0.0);
        for (&g, &t) in rtg.iter().zip(timestep) {
            sums[t] += g;
            counts[t] += 1.0;
        }
        for (a, &t) in out.iter_mut().zip(timestep) {
            *a -= sums[t] / counts[t];
        }
    }
    if normalize && !out.is_empty() {
        let n = out.len() as f64;
        let mean = out.iter().sum::<f64>() / n;
        let std = (out.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
        for a in out.iter_mut() {
            *a = (*a - mean) / (std + 1e-8);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_to_go_with_interleaved_episodes() {
        // Episode 0 has 3 steps, episode 1 has 2, in lockstep order.
        let episode = [0, 1, 0, 1, 0];
        let rewards = [1.0, 1.0, 1.0, 1.0, 1.0];
        let (mut run, mut out) = (Vec::new(), Vec::new());
        returns_to_go(&rewards, &episode, 2, 0.5, &mut run, &mut out);
        assert_eq!(out, vec![1.75, 1.5, 1.5, 1.0, 1.0]);
    }

    #[test]
    fn timestep_baseline_and_normalisation() {
        let rtg = [3.0, 1.0, 2.0, 0.0, 1.0];
        let t = [0, 0, 1, 1, 2];
        let (mut s, mut out) = (Scratch::default(), Vec::new());
        advantages(&rtg, &t, Baseline::TimestepMean, false, &mut s, &mut out);
        assert_eq!(out, vec![1.0, -1.0, 1.0, -1.0, 0.0]);
        advantages(&rtg, &t, Baseline::None, true, &mut s, &mut out);
        let mean: f64 = out.iter().sum::<f64>() / 5.0;
        let var: f64 = out.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / 5.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-6);
    }
}
