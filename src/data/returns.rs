//! Discounted returns-to-go and REINFORCE's advantages, and PPO's GAE(λ), on a time-major
//! [`super::Buffer`].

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

/// The end of an episode as GAE sees it.
#[derive(Debug, Clone, Copy)]
pub struct Ends<'a> {
    /// Row `r` ended its episode by termination: the next state has value 0.
    pub terminated: &'a [bool],
    /// Row `r` ended its episode by the time limit: the next state `s_T` still has a future,
    /// worth `bootstrap[episode]`.
    pub truncated: &'a [bool],
    /// `V(s_T)` of each episode's last next-state (read only where it was truncated).
    pub bootstrap: &'a [f64],
}

/// Generalised advantage estimation over rows in lockstep order (each episode's rows in time
/// order), computed backwards with one running sum per episode:
/// `δ_t = r_t + γ V(s_{t+1}) − V(s_t)` and `A_t = δ_t + γλ A_{t+1}`, where at an episode's last
/// row `V(s_{t+1})` is 0 after termination and `bootstrap[e] = V(s_T)` after truncation (the
/// time limit is not a terminal state), and `A_{t+1} = 0`. Writes the advantages into `adv`
/// and the value targets `R_t = A_t + V(s_t)` into `targets`. `next` holds, per episode, the
/// value of the row after the current one.
#[allow(clippy::too_many_arguments)] // the columns of a buffer, each a slice
pub fn gae(
    rewards: &[f64],
    episode: &[usize],
    values: &[f64],
    ends: Ends,
    num_episodes: usize,
    gamma: f64,
    lambda: f64,
    next: &mut Vec<f64>,
    running: &mut Vec<f64>,
    adv: &mut Vec<f64>,
    targets: &mut Vec<f64>,
) {
    let n = rewards.len();
    assert!(
        episode.len() == n && values.len() == n,
        "gae: one value per row"
    );
    running.clear();
    running.resize(num_episodes, 0.0);
    next.clear();
    next.resize(num_episodes, 0.0);
    adv.clear();
    adv.resize(n, 0.0);
    targets.clear();
    targets.resize(n, 0.0);
    for r in (0..n).rev() {
        let e = episode[r];
        let next_value = if ends.terminated[r] {
            0.0
        } else if ends.truncated[r] {
            ends.bootstrap[e]
        } else {
            next[e]
        };
        let last = ends.terminated[r] || ends.truncated[r];
        let later = if last { 0.0 } else { running[e] };
        let delta = rewards[r] + gamma * next_value - values[r];
        let a = delta + gamma * lambda * later;
        running[e] = a;
        next[e] = values[r];
        adv[r] = a;
        targets[r] = a + values[r];
    }
}

/// How REINFORCE turns returns-to-go into advantages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AdvantageOptions {
    pub baseline: Baseline,
    /// The baseline averages over the row's own variant only.
    pub baseline_per_variant: bool,
    /// The baseline leaves the row's own episode out (0 when it is alone at its timestep).
    pub baseline_loo: bool,
    /// Zero mean, unit variance.
    pub normalize: bool,
    /// ...over each variant's rows separately.
    pub normalize_per_variant: bool,
    /// Scale each variant's rows so every variant has the same total weight.
    pub equal_variant_weight: bool,
}

/// Scratch buffers of [`advantages`].
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    sums: Vec<f64>,
    counts: Vec<f64>,
    moments: Vec<f64>,
}

/// Advantages from returns-to-go, in place of `out`; `group[r]` is row `r`'s training variant
/// (of `groups`). With the default options: `A = G − mean_t(G)` over the batch's rows at the
/// same timestep, then normalised over all rows — the per-variant, leave-one-out and
/// equal-weight options change only the sets the statistics run over.
pub fn advantages(
    rtg: &[f64],
    timestep: &[usize],
    group: &[usize],
    groups: usize,
    opts: AdvantageOptions,
    scratch: &mut Scratch,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.extend_from_slice(rtg);
    if opts.baseline == Baseline::TimestepMean {
        subtract_baseline(rtg, timestep, group, groups, opts, scratch, out);
    }
    if opts.normalize && !out.is_empty() {
        normalise(group, groups, opts.normalize_per_variant, scratch, out);
    }
    if opts.equal_variant_weight && groups > 1 {
        // w_r = A_r · R / (n_v · R_v): each variant's rows carry 1/n_v of the total weight.
        let counts = &mut scratch.counts;
        counts.clear();
        counts.resize(groups, 0.0);
        for &g in group.iter().take(out.len()) {
            counts[g] += 1.0;
        }
        let rows = out.len() as f64;
        for (r, a) in out.iter_mut().enumerate() {
            *a *= rows / (groups as f64 * counts[group[r]]);
        }
    }
}

/// `A −= mean of G over the rows at the same timestep` (of the same variant, leaving the
/// row's own episode out, as the options say).
fn subtract_baseline(
    rtg: &[f64],
    timestep: &[usize],
    group: &[usize],
    groups: usize,
    opts: AdvantageOptions,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    let Scratch { sums, counts, .. } = scratch;
    let horizon = timestep.iter().max().map_or(0, |t| t + 1);
    let slot = |r: usize| {
        let g = if opts.baseline_per_variant {
            group[r]
        } else {
            0
        };
        g * horizon + timestep[r]
    };
    sums.clear();
    sums.resize(groups.max(1) * horizon, 0.0);
    counts.clear();
    counts.resize(groups.max(1) * horizon, 0.0);
    for (r, &g) in rtg.iter().enumerate() {
        sums[slot(r)] += g;
        counts[slot(r)] += 1.0;
    }
    for (r, a) in out.iter_mut().enumerate() {
        let (s, c) = (sums[slot(r)], counts[slot(r)]);
        *a -= if !opts.baseline_loo {
            s / c
        } else if c > 1.0 {
            (s - rtg[r]) / (c - 1.0)
        } else {
            0.0
        };
    }
}

/// Zero mean and unit variance over all rows, or over each variant's rows (population
/// statistics, each sum taken in row order).
fn normalise(
    group: &[usize],
    groups: usize,
    per_variant: bool,
    scratch: &mut Scratch,
    out: &mut [f64],
) {
    let g_of = |r: usize| if per_variant { group[r] } else { 0 };
    let moments = &mut scratch.moments;
    let k = groups.max(1);
    // Per group: count, mean, standard deviation.
    moments.clear();
    moments.resize(3 * k, 0.0);
    for (r, a) in out.iter().enumerate() {
        moments[3 * g_of(r)] += 1.0;
        moments[3 * g_of(r) + 1] += a;
    }
    for g in 0..k {
        moments[3 * g + 1] /= moments[3 * g].max(1.0);
    }
    for (r, a) in out.iter().enumerate() {
        moments[3 * g_of(r) + 2] += (a - moments[3 * g_of(r) + 1]).powi(2);
    }
    for g in 0..k {
        moments[3 * g + 2] = (moments[3 * g + 2] / moments[3 * g].max(1.0)).sqrt();
    }
    for (r, a) in out.iter_mut().enumerate() {
        let m = &moments[3 * g_of(r)..3 * g_of(r) + 3];
        *a = (*a - m[1]) / (m[2] + 1e-8);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3-step episode by hand, once ending by termination and once by truncation, with a
    /// second episode interleaved (lockstep order) that must not leak into it.
    /// γ = 0.9, λ = 0.5, rewards 1, V(s_0..s_2) = 2, 3, 4, V(s_3) = 10 (the bootstrap).
    ///   terminated: δ_2 = 1 + 0 − 4 = −3;         A_2 = −3
    ///               δ_1 = 1 + 0.9·4 − 3 = 1.6;    A_1 = 1.6 + 0.45·(−3) = 0.25
    ///               δ_0 = 1 + 0.9·3 − 2 = 1.7;    A_0 = 1.7 + 0.45·0.25 = 1.8125
    ///   truncated:  δ_2 = 1 + 0.9·10 − 4 = 6;     A_2 = 6
    ///               A_1 = 1.6 + 0.45·6 = 4.3;     A_0 = 1.7 + 0.45·4.3 = 3.635
    /// (Bootstrapping a truncated state with 0 instead of `V(s_T)` fails here: tried by hand.)
    #[test]
    fn gae_by_hand_terminated_and_truncated() {
        // Rows: e0 t0, e1 t0, e0 t1, e1 t1 (e1 ends: terminated), e0 t2 (e0 ends).
        let episode = [0, 1, 0, 1, 0];
        let rewards = [1.0; 5];
        let values = [2.0, 7.0, 3.0, 7.0, 4.0];
        let bootstrap = [10.0, 99.0];
        let run = |truncated_end: bool| {
            let terminated = [false, false, false, true, !truncated_end];
            let truncated = [false, false, false, false, truncated_end];
            let ends = Ends {
                terminated: &terminated,
                truncated: &truncated,
                bootstrap: &bootstrap,
            };
            let (mut next, mut running, mut adv, mut targets) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            gae(
                &rewards,
                &episode,
                &values,
                ends,
                2,
                0.9,
                0.5,
                &mut next,
                &mut running,
                &mut adv,
                &mut targets,
            );
            (adv, targets)
        };
        let close = |got: &[f64], want: &[f64]| {
            assert!(
                got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-12),
                "{got:?} vs {want:?}"
            )
        };
        // Episode 1: δ_1 = 1 − 7 = −6 (terminated, 99 ignored); A_0 = 1 + 6.3 − 7 + 0.45·(−6).
        let e1 = [1.0 + 0.9 * 7.0 - 7.0 + 0.45 * -6.0, -6.0];
        let (adv, targets) = run(false);
        close(&[adv[0], adv[2], adv[4]], &[1.8125, 0.25, -3.0]);
        close(&[adv[1], adv[3]], &e1);
        close(&targets, &[3.8125, e1[0] + 7.0, 3.25, 1.0, 1.0]);
        let (adv, targets) = run(true);
        close(&[adv[0], adv[2], adv[4]], &[3.635, 4.3, 6.0]);
        close(&[adv[1], adv[3]], &e1);
        close(&[targets[4]], &[10.0]);
        // λ = 1 and V = 0 are the discounted returns-to-go (terminated episodes).
        let terminated = [false, false, false, true, true];
        let ends = Ends {
            terminated: &terminated,
            truncated: &[false; 5],
            bootstrap: &bootstrap,
        };
        let (mut a, mut b, mut adv, mut targets) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        gae(
            &rewards,
            &episode,
            &[0.0; 5],
            ends,
            2,
            0.5,
            1.0,
            &mut a,
            &mut b,
            &mut adv,
            &mut targets,
        );
        let mut rtg = Vec::new();
        returns_to_go(&rewards, &episode, 2, 0.5, &mut a, &mut rtg);
        close(&adv, &rtg);
    }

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
        let group = [0; 5];
        let base = AdvantageOptions::default();
        let plain = AdvantageOptions {
            normalize: false,
            ..base
        };
        advantages(&rtg, &t, &group, 1, plain, &mut s, &mut out);
        assert_eq!(out, vec![1.0, -1.0, 1.0, -1.0, 0.0]);
        let raw = AdvantageOptions {
            baseline: Baseline::None,
            normalize: true,
            ..base
        };
        advantages(&rtg, &t, &group, 1, raw, &mut s, &mut out);
        let mean: f64 = out.iter().sum::<f64>() / 5.0;
        let var: f64 = out.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / 5.0;
        assert!(mean.abs() < 1e-12 && (var - 1.0).abs() < 1e-6);
    }

    /// Per-variant and leave-one-out baselines, per-variant normalisation and equal variant
    /// weight, against hand-computed values.
    #[test]
    fn per_variant_options() {
        // Rows: (timestep, variant, G): two episodes of variant 0, one of variant 1.
        let t = [0, 0, 0, 1, 1];
        let group = [0, 0, 1, 0, 1];
        let rtg = [4.0, 2.0, 9.0, 3.0, 7.0];
        let (mut s, mut out) = (Scratch::default(), Vec::new());
        let opts = |f: fn(&mut AdvantageOptions)| {
            let mut o = AdvantageOptions {
                normalize: false,
                ..Default::default()
            };
            f(&mut o);
            o
        };
        let run = |o, s: &mut Scratch, out: &mut Vec<f64>| {
            advantages(&rtg, &t, &group, 2, o, s, out);
            out.clone()
        };
        // Per variant at t = 0: variant 0's mean is 3, variant 1's 9.
        let pv = run(opts(|o| o.baseline_per_variant = true), &mut s, &mut out);
        assert_eq!(pv, vec![1.0, -1.0, 0.0, 0.0, 0.0]);
        // Leave one out over the batch at t = 0: row 0 sees (2 + 9) / 2.
        let loo = run(opts(|o| o.baseline_loo = true), &mut s, &mut out);
        assert_eq!(
            loo,
            vec![4.0 - 5.5, 2.0 - 6.5, 9.0 - 3.0, 3.0 - 7.0, 7.0 - 3.0]
        );
        // Leave one out per variant: alone at its timestep, the baseline is 0.
        let both = run(
            opts(|o| {
                o.baseline_per_variant = true;
                o.baseline_loo = true
            }),
            &mut s,
            &mut out,
        );
        assert_eq!(both, vec![2.0, -2.0, 9.0, 3.0, 7.0]);
        // Equal weight: variant 0 has 3 rows of 5, variant 1 has 2: factors 5/6 and 5/4.
        let eq = run(
            opts(|o| {
                o.baseline = Baseline::None;
                o.equal_variant_weight = true
            }),
            &mut s,
            &mut out,
        );
        let want = [
            4.0 * 5.0 / 6.0,
            2.0 * 5.0 / 6.0,
            9.0 * 1.25,
            3.0 * 5.0 / 6.0,
            7.0 * 1.25,
        ];
        for (g, w) in eq.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{eq:?}");
        }
        // Per-variant normalisation: each variant's rows have mean 0 and variance 1.
        let norm = run(
            opts(|o| {
                o.baseline = Baseline::None;
                o.normalize = true;
                o.normalize_per_variant = true
            }),
            &mut s,
            &mut out,
        );
        for v in 0..2 {
            let rows: Vec<f64> = (0..5).filter(|&r| group[r] == v).map(|r| norm[r]).collect();
            let m = rows.iter().sum::<f64>() / rows.len() as f64;
            let var = rows.iter().map(|a| (a - m).powi(2)).sum::<f64>() / rows.len() as f64;
            assert!(
                m.abs() < 1e-12 && (var - 1.0).abs() < 1e-6,
                "variant {v}: {rows:?}"
            );
        }
    }

    /// The timestep baseline against a brute-force reference on a batch with more variants
    /// and timesteps than the hand-computed cases (3 variants, episodes of 1 to 5 steps):
    /// every row's baseline is the mean return-to-go of the rows at its timestep (of its own
    /// variant, without its own row, as the options say; 0 when no other row is left).
    #[test]
    fn timestep_baseline_matches_a_brute_force_reference() {
        let lengths = [5, 1, 3, 4, 2, 5, 3];
        let variant = [0, 1, 2, 0, 1, 2, 2];
        let (mut t, mut group, mut rtg) = (Vec::new(), Vec::new(), Vec::new());
        for step in 0..5 {
            for (e, &len) in lengths.iter().enumerate() {
                if step < len {
                    t.push(step);
                    group.push(variant[e]);
                    rtg.push(((e * 31 + step * 17) % 11) as f64 - 4.0);
                }
            }
        }
        let (mut s, mut out) = (Scratch::default(), Vec::new());
        for (per_variant, loo) in [(false, false), (true, false), (false, true), (true, true)] {
            let opts = AdvantageOptions {
                baseline_per_variant: per_variant,
                baseline_loo: loo,
                normalize: false,
                ..Default::default()
            };
            advantages(&rtg, &t, &group, 3, opts, &mut s, &mut out);
            for r in 0..rtg.len() {
                let others: Vec<f64> = (0..rtg.len())
                    .filter(|&q| t[q] == t[r] && (!per_variant || group[q] == group[r]))
                    .filter(|&q| !loo || q != r)
                    .map(|q| rtg[q])
                    .collect();
                let base = if others.is_empty() {
                    0.0
                } else {
                    others.iter().sum::<f64>() / others.len() as f64
                };
                let want = rtg[r] - base;
                assert!(
                    (out[r] - want).abs() < 1e-12,
                    "per_variant {per_variant}, loo {loo}, row {r}: {} vs {want}",
                    out[r]
                );
            }
        }
    }
}
