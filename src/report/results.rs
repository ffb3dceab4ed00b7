//! What evaluation reports: tables, CSV and JSON of one run, and of a multi-seed run summarised
//! over seeds. Every output records the run, the seeds, the trials and the action mode.

use std::path::Path;

use super::table::{fixed, num, opt, param_cells, param_header, strings, write_csv, Table};
use crate::agent::ActionMode;
use crate::env::CartPoleParams;
use crate::error::Result;
use crate::eval::{EvalSettings, VariantResult};
use crate::stats::OverSeeds;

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

/// The tables' note of online re-encoding (nothing when off).
fn reencoding(every: usize) -> String {
    match every {
        0 => String::new(),
        k => format!(" · learned z re-encoded every {k} steps"),
    }
}

/// `eval`/`ablate --json`: `{run, train_seed, eval_seed, trials, actions, results}`.
pub fn results_json(info: &EvalInfo, results: &[VariantResult]) -> serde_json::Value {
    serde_json::json!({
        "run": info.run.display().to_string(),
        "train_seed": info.train_seed,
        "eval_seed": info.settings.seed,
        "trials": info.settings.trials,
        "shots": info.settings.shots,
        "reencode_every": info.settings.reencode_every,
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
        "run {} · training seed {} · eval seed {} · {} trials per row · {} actions{}\n\n{}",
        info.run.display(),
        info.train_seed,
        info.settings.seed,
        info.settings.trials,
        actions(info.settings.mode),
        reencoding(info.settings.reencode_every),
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
        "shots",
        "reencode_every",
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
                info.settings.shots.to_string(),
                info.settings.reencode_every.to_string(),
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

/// `sweep.csv`: one row per grid cell, every parameter of the cell (the grid's two, the rest
/// from `base`) and its mean return.
pub fn write_sweep_csv(
    path: &Path,
    info: &EvalInfo,
    sweep: &crate::eval::Sweep,
    base: &CartPoleParams,
) -> Result<()> {
    let mut header = strings(&["run", "train_seed", "eval_seed", "trials", "actions"]);
    header.extend(param_header());
    header.push("mean".into());
    let mut rows = Vec::new();
    for (i, &m) in sweep.masspoles.iter().enumerate() {
        for (j, &l) in sweep.lengths.iter().enumerate() {
            let cell = CartPoleParams {
                masspole: m,
                length: l,
                ..*base
            };
            let mut row = vec![
                info.run.display().to_string(),
                info.train_seed.to_string(),
                info.settings.seed.to_string(),
                info.settings.trials.to_string(),
                actions(info.settings.mode).to_string(),
            ];
            row.extend(param_cells(&cell));
            row.push(num(sweep.mean[i][j]));
            rows.push(row);
        }
    }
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
    pub shots: usize,
    pub reencode_every: usize,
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
        "shots",
        "reencode_every",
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
                info.shots.to_string(),
                info.reencode_every.to_string(),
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
            let s = &c.over_seeds;
            serde_json::json!({
                "variant": c.variant, "split": c.split, "context": c.context, "params": c.params,
                "n_seeds": s.n_seeds,
                "mean_of_seed_means": s.mean,
                "sd_of_seed_means": s.sd,
                "ci95_half_width": s.ci95,
                "min_seed_mean": s.min,
                "max_seed_mean": s.max,
                "seed_means": c.per_seed.iter().map(|p| p.2).collect::<Vec<_>>(),
                "eval_seeds": c.per_seed.iter().map(|p| p.1).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "run": info.run.display().to_string(),
        "train_seeds": seeds,
        "trials": info.trials,
        "shots": info.shots,
        "reencode_every": info.reencode_every,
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
        "min seed mean",
        "max seed mean",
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
        "run {} · {n} seeds · {} trials per seed and row · {} actions{} · mean of per-seed means \
         ± 95% CI (Student t)\n\n{}",
        info.run.display(),
        info.trials,
        actions(info.mode),
        reencoding(info.reencode_every),
        t.render()
    )
}
