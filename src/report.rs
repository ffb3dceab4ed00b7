//! Plain-text tables, CSV files and JSON values. Every CSV and JSON names its statistics for
//! what they are and records the run, the training seed, the evaluation seed, the trials and
//! the action mode; variant parameters come from the one table [`crate::env::PARAMS`].

use std::path::Path;

use crate::agent::ActionMode;
use crate::config::Config;
use crate::env::{CartPoleParams, PARAMS};
use crate::error::{Error, Result};
use crate::evaluation::{EvalSettings, VariantResult};
use crate::fsio::{names, write_atomic};
use crate::stats::{median, OverSeeds};
use crate::train::{Timings, TrainSummary, UpdateRecord};

/// A table printed with aligned columns (numbers right-aligned).
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Table {
        Table {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    pub fn render(&self) -> String {
        let cols = self.header.len();
        let mut width = vec![0; cols];
        for row in std::iter::once(&self.header).chain(&self.rows) {
            for (w, c) in width.iter_mut().zip(row) {
                *w = (*w).max(c.chars().count());
            }
        }
        let numeric = |s: &str| s.parse::<f64>().is_ok() || s.contains(" ± ");
        let mut out = String::new();
        for (i, row) in std::iter::once(&self.header).chain(&self.rows).enumerate() {
            let cells: Vec<String> = row
                .iter()
                .zip(&width)
                .map(|(c, &w)| {
                    if i > 0 && numeric(c) {
                        format!("{c:>w$}")
                    } else {
                        format!("{c:<w$}")
                    }
                })
                .collect();
            out.push_str(cells.join("  ").trim_end());
            out.push('\n');
            if i == 0 {
                let rule: Vec<String> = width.iter().map(|&w| "-".repeat(w)).collect();
                out.push_str(&rule.join("  "));
                out.push('\n');
            }
        }
        out
    }
}

/// Rows of strings as CSV (header first), written atomically.
pub fn write_csv(path: &Path, header: &[String], rows: &[Vec<String>]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let io = |e: csv::Error| Error::io(path, std::io::Error::other(e.to_string()));
    w.write_record(header).map_err(io)?;
    for r in rows {
        w.write_record(r).map_err(io)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))?;
    write_atomic(path, &bytes)
}

/// A float for CSV: shortest exact representation; empty for a missing value.
pub fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// An optional float for CSV.
pub fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, num)
}

/// A float with fixed decimals for tables.
pub fn fixed(v: f64, decimals: usize) -> String {
    format!("{v:.decimals$}")
}

fn strings(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

/// Every parameter of a variant, one CSV cell per row of [`PARAMS`].
fn param_cells(p: &CartPoleParams) -> Vec<String> {
    PARAMS.iter().map(|spec| spec.format(p)).collect()
}

fn param_header() -> Vec<String> {
    PARAMS.iter().map(|spec| spec.name.to_string()).collect()
}

/// The table `metarl train` prints at the end.
pub fn summary_table(out: &Path, seed: u64, s: &TrainSummary, t: &Timings) -> String {
    let mut table = Table::new(&["variant", "greedy mean return (fresh trials)"]);
    for (name, mean) in &s.final_eval {
        table.row(vec![name.clone(), fixed(*mean, 1)]);
    }
    format!(
        "{} after {} episodes, {} env steps (probes included), {:.2} s wall, {} updates; seed {}\n\
         run: {}\n\n{}",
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
            row.extend(r.summary.final_eval.iter().map(|(_, m)| num(*m)));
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
        row.extend(r.summary.final_eval.iter().map(|(_, m)| fixed(*m, 1)));
        table.row(row);
    }
    let solved: Vec<&SeedRow> = rows.iter().filter(|r| r.summary.solved).collect();
    let times: Vec<f64> = solved.iter().map(|r| r.timings.wall_s).collect();
    let episodes: Vec<f64> = solved.iter().map(|r| r.summary.episodes as f64).collect();
    let medians = match (median(&times), median(&episodes)) {
        (Some(t), Some(e)) => {
            format!(" · median over solved seeds: {t:.3} s, {e} episodes to solve")
        }
        _ => " · no seed solved, so no time to solve".into(),
    };
    format!(
        "{}\nsolved {}/{} seeds{medians}\n",
        table.render(),
        solved.len(),
        rows.len()
    )
}

/// What every evaluation output records about how it was made.
#[derive(Debug, Clone, Copy)]
pub struct EvalInfo<'a> {
    pub run: &'a Path,
    pub train_seed: u64,
    pub settings: &'a EvalSettings,
}

fn actions(mode: ActionMode) -> &'static str {
    match mode {
        ActionMode::Greedy => "greedy",
        ActionMode::Sample => "sampled",
    }
}

/// `eval`/`ablate --json`: `{run, train_seed, eval_seed, trials, actions, results}`.
pub fn results_json(info: &EvalInfo, results: &[VariantResult]) -> serde_json::Value {
    serde_json::json!({
        "run": info.run.display().to_string(),
        "train_seed": info.train_seed,
        "eval_seed": info.settings.seed,
        "trials": info.settings.trials,
        "actions": actions(info.settings.mode),
        "results": results,
    })
}

/// `eval`/`ablate` table: variant, split, context, mean ± std over trials, min, max.
pub fn results_table(info: &EvalInfo, results: &[VariantResult]) -> String {
    let mut t = Table::new(&[
        "variant",
        "split",
        "context",
        "mean ± std (trials)",
        "min",
        "max",
    ]);
    for r in results {
        t.row(vec![
            r.variant.clone(),
            r.split.into(),
            r.context.into(),
            format!("{:.1} ± {:.1}", r.mean, r.std_over_trials),
            fixed(r.min, 0),
            fixed(r.max, 0),
        ]);
    }
    format!(
        "run {} · training seed {} · eval seed {} · {} trials per row · {} actions\n\n{}",
        info.run.display(),
        info.train_seed,
        info.settings.seed,
        info.settings.trials,
        actions(info.settings.mode),
        t.render()
    )
}

/// `eval-*.csv` / `ablation-*.csv`: one row per (variant, context).
pub fn write_results_csv(path: &Path, info: &EvalInfo, results: &[VariantResult]) -> Result<()> {
    let mut header = strings(&[
        "run",
        "train_seed",
        "eval_seed",
        "trials",
        "actions",
        "variant",
        "split",
        "context",
    ]);
    header.extend(param_header());
    header.extend(strings(&["mean", "std_over_trials", "min", "max"]));
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let mut row = vec![
                info.run.display().to_string(),
                info.train_seed.to_string(),
                info.settings.seed.to_string(),
                info.settings.trials.to_string(),
                actions(info.settings.mode).to_string(),
                r.variant.clone(),
                r.split.into(),
                r.context.into(),
            ];
            row.extend(param_cells(&r.params));
            row.extend([num(r.mean), num(r.std_over_trials), num(r.min), num(r.max)]);
            row
        })
        .collect();
    write_csv(path, &header, &rows)
}

/// One (variant, context) cell of a multi-seed evaluation: the per-seed means, summarised.
#[derive(Debug, Clone)]
pub struct SeedsCell {
    pub variant: String,
    pub split: &'static str,
    pub context: &'static str,
    pub params: CartPoleParams,
    /// `(training seed, eval seed, mean return over the trials)` per seed.
    pub per_seed: Vec<(u64, u64, f64)>,
    pub over_seeds: OverSeeds,
}

/// How a multi-seed evaluation was made.
#[derive(Debug, Clone, Copy)]
pub struct SeedsInfo<'a> {
    pub run: &'a Path,
    pub trials: usize,
    pub mode: ActionMode,
}

fn joined(values: impl Iterator<Item = String>) -> String {
    values.collect::<Vec<_>>().join(";")
}

/// Multi-seed `eval-*.csv` / `ablation-*.csv`: one row per (variant, context).
pub fn write_seeds_results_csv(path: &Path, info: &SeedsInfo, cells: &[SeedsCell]) -> Result<()> {
    let mut header = strings(&[
        "run",
        "n_seeds",
        "train_seeds",
        "eval_seeds",
        "trials",
        "actions",
        "variant",
        "split",
        "context",
    ]);
    header.extend(param_header());
    header.extend(strings(&[
        "mean_of_seed_means",
        "sd_of_seed_means",
        "ci95_half_width",
        "min_seed_mean",
        "max_seed_mean",
        "seed_means",
    ]));
    let rows: Vec<Vec<String>> = cells
        .iter()
        .map(|c| {
            let s = &c.over_seeds;
            let mut row = vec![
                info.run.display().to_string(),
                s.n_seeds.to_string(),
                joined(c.per_seed.iter().map(|p| p.0.to_string())),
                joined(c.per_seed.iter().map(|p| p.1.to_string())),
                info.trials.to_string(),
                actions(info.mode).to_string(),
                c.variant.clone(),
                c.split.into(),
                c.context.into(),
            ];
            row.extend(param_cells(&c.params));
            row.extend([
                num(s.mean),
                opt(s.sd),
                opt(s.ci95),
                num(s.min),
                num(s.max),
                joined(c.per_seed.iter().map(|p| num(p.2))),
            ]);
            row
        })
        .collect();
    write_csv(path, &header, &rows)
}

/// Multi-seed `--json`.
pub fn seeds_results_json(info: &SeedsInfo, cells: &[SeedsCell]) -> serde_json::Value {
    let seeds: Vec<u64> = cells
        .first()
        .map(|c| c.per_seed.iter().map(|p| p.0).collect())
        .unwrap_or_default();
    let results: Vec<serde_json::Value> = cells
        .iter()
        .map(|c| {
            serde_json::json!({
                "variant": c.variant, "split": c.split, "context": c.context, "params": c.params,
                "over_seeds": c.over_seeds,
                "seed_means": c.per_seed.iter().map(|p| p.2).collect::<Vec<_>>(),
                "eval_seeds": c.per_seed.iter().map(|p| p.1).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "run": info.run.display().to_string(),
        "train_seeds": seeds,
        "trials": info.trials,
        "actions": actions(info.mode),
        "results": results,
    })
}

/// Multi-seed table: mean of per-seed means ± 95% CI over seeds.
pub fn seeds_results_table(info: &SeedsInfo, cells: &[SeedsCell]) -> String {
    let mut t = Table::new(&[
        "variant",
        "split",
        "context",
        "mean ± 95% CI (seeds)",
        "min seed",
        "max seed",
        "seeds",
    ]);
    for c in cells {
        let s = &c.over_seeds;
        t.row(vec![
            c.variant.clone(),
            c.split.into(),
            c.context.into(),
            match s.ci95 {
                Some(ci) => format!("{:.1} ± {ci:.1}", s.mean),
                None => format!("{:.1} (1 seed, no CI)", s.mean),
            },
            fixed(s.min, 1),
            fixed(s.max, 1),
            s.n_seeds.to_string(),
        ]);
    }
    let n = cells.first().map_or(0, |c| c.over_seeds.n_seeds);
    format!(
        "run {} · {n} seeds · {} trials per seed and row · {} actions · mean of per-seed means ± \
         95% CI (Student t)\n\n{}",
        info.run.display(),
        info.trials,
        actions(info.mode),
        t.render()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_aligns_columns() {
        let mut t = Table::new(&["variant", "mean"]);
        t.row(vec!["light".into(), "199.5".into()]);
        t.row(vec!["very-heavy".into(), "12.0".into()]);
        let s = t.render();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[2].ends_with("199.5"));
        assert!(lines[3].starts_with("very-heavy"));
        assert_eq!(lines[2].len(), lines[3].len());
    }
}
