//! What training reports: the summary table, `train.csv`, and a multi-seed run's `seeds.csv`.

use std::path::Path;

use super::table::{fixed, num, strings, write_csv, Table};
use crate::config::Config;
use crate::error::Result;
use crate::fsio::names;
use crate::stats::{median, OverSeeds};
use crate::train::{Timings, TrainSummary, UpdateRecord};

/// The table `metarl train` prints at the end.
pub fn summary_table(out: &Path, seed: u64, s: &TrainSummary, t: &Timings) -> String {
    let column = match s.trial_episodes {
        1 => "greedy mean return (fresh trials)".to_string(),
        k => format!("greedy mean return per episode (fresh trials of {k} episodes)"),
    };
    let mut table = Table::new(&["variant", &column]);
    for (name, mean) in &s.final_eval {
        table.row(vec![name.clone(), fixed(*mean, 1)]);
    }
    let why = if s.solved {
        ""
    } else {
        " (solving needs train.solve_streak consecutive early-stopping evaluations above \
         eval.threshold on every training variant before train.max_episodes; the table is one more \
         evaluation on fresh trials)"
    };
    format!(
        "{}{why} after {} episodes, {} env steps (probes included), {:.2} s wall, {} updates; \
         seed {}\nrun: {}\n\n{}",
        if s.solved { "solved" } else { "NOT solved" },
        s.episodes,
        s.env_steps,
        t.wall_s,
        s.updates,
        seed,
        out.display(),
        table.render()
    )
}

/// `train.csv`: one row per update; `wall_s` from the run's timings (empty where unknown).
pub fn write_train_csv(
    dir: &Path,
    config: &Config,
    seed: u64,
    variants: &[String],
    history: &[UpdateRecord],
    update_wall_s: &[f64],
) -> Result<()> {
    let mut header = strings(&[
        "config",
        "seed",
        "update",
        "episodes",
        "env_steps",
        "wall_s",
    ]);
    header.extend(variants.iter().map(|n| format!("return_{n}")));
    header.extend(strings(&["loss", "grad_norm", "entropy"]));
    header.extend(variants.iter().map(|n| format!("eval_{n}")));
    let rows: Vec<Vec<String>> = history
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut row = vec![
                config.name.clone(),
                seed.to_string(),
                r.update.to_string(),
                r.episodes.to_string(),
                r.env_steps.to_string(),
                update_wall_s
                    .get(i)
                    .filter(|w| w.is_finite())
                    .map_or_else(String::new, |w| format!("{w:.6}")),
            ];
            row.extend(r.returns.iter().map(|&v| num(v)));
            row.extend([num(r.loss), num(r.grad_norm), num(r.entropy)]);
            match &r.eval {
                Some(e) => row.extend(e.iter().map(|&v| num(v))),
                None => row.extend(variants.iter().map(|_| String::new())),
            }
            row
        })
        .collect();
    write_csv(&dir.join(names::TRAIN_CSV), &header, &rows)
}

/// A summary's final greedy mean of the variant named `name` (by name, never by position).
fn greedy_of(summary: &TrainSummary, name: &str) -> Option<f64> {
    summary
        .final_eval
        .iter()
        .find(|(n, _)| n == name)
        .map(|(_, m)| *m)
}

/// One finished seed of a multi-seed run, for `seeds.csv` and its table.
pub struct SeedRow<'a> {
    pub seed: u64,
    pub summary: &'a TrainSummary,
    pub timings: &'a Timings,
}

/// `seeds.csv`: one row per seed.
pub fn write_seeds_csv(dir: &Path, config: &Config, rows: &[SeedRow]) -> Result<()> {
    let mut header = strings(&[
        "config",
        "seed",
        "solved",
        "episodes",
        "env_steps",
        "wall_s",
        "eval_s",
    ]);
    header.extend(
        config
            .train_variants
            .iter()
            .map(|v| format!("greedy_{}", v.name)),
    );
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut row = vec![
                config.name.clone(),
                r.seed.to_string(),
                r.summary.solved.to_string(),
                r.summary.episodes.to_string(),
                r.summary.env_steps.to_string(),
                num(r.timings.wall_s),
                num(r.timings.eval_s),
            ];
            row.extend(
                config
                    .train_variants
                    .iter()
                    .map(|v| greedy_of(r.summary, &v.name).map_or_else(String::new, num)),
            );
            row
        })
        .collect();
    write_csv(&dir.join(names::SEEDS_CSV), &header, &body)
}

/// The table `metarl train --seeds` prints, with the median time and episodes to solve.
pub fn seeds_table(config: &Config, rows: &[SeedRow]) -> String {
    let mut header = strings(&["seed", "solved", "episodes", "env steps", "wall s"]);
    header.extend(config.train_variants.iter().map(|v| v.name.clone()));
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::new(&h);
    for r in rows {
        let mut row = vec![
            r.seed.to_string(),
            if r.summary.solved { "yes" } else { "no" }.to_string(),
            r.summary.episodes.to_string(),
            r.summary.env_steps.to_string(),
            fixed(r.timings.wall_s, 3),
        ];
        row.extend(
            config
                .train_variants
                .iter()
                .map(|v| greedy_of(r.summary, &v.name).map_or_else(|| "–".into(), |m| fixed(m, 1))),
        );
        table.row(row);
    }
    let solved: Vec<&SeedRow> = rows.iter().filter(|r| r.summary.solved).collect();
    let times: Vec<f64> = solved.iter().map(|r| r.timings.wall_s).collect();
    let episodes: Vec<f64> = solved.iter().map(|r| r.summary.episodes as f64).collect();
    let medians = match (median(&times), median(&episodes)) {
        (Some(t), Some(e)) => {
            let spread = |v: &[f64], digits: usize| {
                let o = crate::stats::OverSeeds::of(v).expect("solved seeds");
                match o.ci95 {
                    Some(ci) => format!(
                        "mean {:.digits$} ± {ci:.digits$} (95% CI), {:.digits$}–{:.digits$}",
                        o.mean, o.min, o.max
                    ),
                    None => "one seed".into(),
                }
            };
            format!(
                " · median over solved seeds: {t:.3} s, {e} episodes to solve\n  episodes: {}\n  \
                 seconds: {}",
                spread(&episodes, 0),
                spread(&times, 3)
            )
        }
        _ => " · no seed solved, so no time to solve".into(),
    };
    // A column above the threshold beside "no" reads as a bug without the rule.
    let above_unsolved = rows.iter().any(|r| {
        !r.summary.solved
            && config
                .train_variants
                .iter()
                .all(|v| greedy_of(r.summary, &v.name).is_some_and(|m| m > config.eval.threshold))
    });
    let rule = if above_unsolved {
        format!(
            "(a seed solves when its early-stopping evaluations pass train.solve_streak = {} \
             times in a row during training; an unsolved seed's columns, its final parameters' \
             fresh trials, can still be above eval.threshold {})\n",
            config.train.solve_streak, config.eval.threshold
        )
    } else {
        String::new()
    };
    let per_episode = match rows.first().map_or(1, |r| r.summary.trial_episodes) {
        1 => String::new(),
        k => format!(
            "(each variant's column: the greedy mean return per episode of fresh {k}-episode trials)\n"
        ),
    };
    format!(
        "{}\n{per_episode}{rule}solved {}/{} seeds{medians}\n",
        table.render(),
        solved.len(),
        rows.len()
    )
}

/// One episode count of a multi-seed training curve.
#[derive(Debug, Clone)]
pub struct SeedsCurvePoint {
    pub episodes: usize,
    /// Seeds whose training reached this episode count (the others had stopped).
    pub training: usize,
    /// Per training variant, the sampled return over the seeds that count here.
    pub per_variant: Vec<OverSeeds>,
}

/// A multi-seed run's training curve. At every episode count any seed logged, each seed
/// counts with its last batch at or before it: a seed that stopped (solved early) keeps its
/// last value from then on. A seed counts from its own first batch.
#[derive(Debug, Clone)]
pub struct SeedsCurve {
    pub seeds: usize,
    pub points: Vec<SeedsCurvePoint>,
}

/// The curve of `histories` (one per seed, each in training order).
pub fn seeds_curve(histories: &[&[UpdateRecord]]) -> SeedsCurve {
    let mut grid: Vec<usize> = histories
        .iter()
        .flat_map(|h| h.iter().map(|r| r.episodes))
        .collect();
    grid.sort_unstable();
    grid.dedup();
    let variants = histories
        .iter()
        .find_map(|h| h.first())
        .map_or(0, |r| r.returns.len());
    let points = grid
        .into_iter()
        .map(|x| {
            let at: Vec<&UpdateRecord> = histories
                .iter()
                .filter_map(|h| h.iter().rev().find(|r| r.episodes <= x))
                .collect();
            let training = histories
                .iter()
                .filter(|h| h.last().is_some_and(|r| r.episodes >= x))
                .count();
            let per_variant = (0..variants)
                .filter_map(|v| {
                    let values: Vec<f64> = at.iter().map(|r| r.returns[v]).collect();
                    OverSeeds::of(&values)
                })
                .collect();
            SeedsCurvePoint {
                episodes: x,
                training,
                per_variant,
            }
        })
        .filter(|p| p.per_variant.len() == variants)
        .collect();
    SeedsCurve {
        seeds: histories.len(),
        points,
    }
}

/// `training_curve.csv` of a multi-seed run: one row per (episode count, variant), exactly
/// what its `training_curve.svg` draws.
pub fn write_seeds_curve_csv(
    path: &Path,
    config: &Config,
    variants: &[String],
    curve: &SeedsCurve,
) -> Result<()> {
    let header = strings(&[
        "config",
        "episodes",
        "variant",
        "n_seeds",
        "seeds_training",
        "mean_return",
        "sd",
        "ci95_half_width",
        "min",
        "max",
    ]);
    let rows: Vec<Vec<String>> = curve
        .points
        .iter()
        .flat_map(|p| {
            variants.iter().zip(&p.per_variant).map(|(name, o)| {
                vec![
                    config.name.clone(),
                    p.episodes.to_string(),
                    name.clone(),
                    o.n_seeds.to_string(),
                    p.training.to_string(),
                    num(o.mean),
                    o.sd.map_or_else(String::new, num),
                    o.ci95.map_or_else(String::new, num),
                    num(o.min),
                    num(o.max),
                ]
            })
        })
        .collect();
    write_csv(path, &header, &rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(episodes: usize, r: f64) -> UpdateRecord {
        UpdateRecord {
            update: episodes / 10,
            episodes,
            env_steps: 0,
            returns: vec![r],
            loss: 0.0,
            grad_norm: 0.0,
            entropy: 0.0,
            eval: None,
        }
    }

    #[test]
    fn a_stopped_seed_keeps_its_last_value_and_a_late_one_counts_from_its_start() {
        let a = [rec(10, 1.0), rec(20, 3.0)];
        let b = [rec(10, 5.0), rec(20, 7.0), rec(30, 9.0)];
        let c = [rec(20, 2.0)];
        let curve = seeds_curve(&[&a, &b, &c]);
        let at: Vec<(usize, usize, usize, f64)> = curve
            .points
            .iter()
            .map(|p| {
                (
                    p.episodes,
                    p.training,
                    p.per_variant[0].n_seeds,
                    p.per_variant[0].mean,
                )
            })
            .collect();
        assert_eq!(
            at,
            vec![
                (10, 3, 2, 3.0),
                (20, 3, 3, 4.0),
                (30, 1, 3, (3.0 + 9.0 + 2.0) / 3.0)
            ]
        );
        assert!(curve.points[0].per_variant[0].ci95.is_some());
    }
}
