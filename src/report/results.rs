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
        // Whole returns (CartPole's, Acrobot's) as they are; a fraction (the grid's −0.1
        // steps, Pendulum's costs) to the mean's precision, never rounded past it.
        let digits = if r.min.fract() == 0.0 && r.max.fract() == 0.0 {
            0
        } else {
            1
        };
        t.row(vec![
            r.variant.clone(),
            r.split.into(),
            r.context.into(),
            format!("{:.1} ± {:.1}", r.mean, r.std_over_trials),
            fixed(r.min, digits),
            fixed(r.max, digits),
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
    header.extend(param_header(results.first().map(|r| &r.params)));
    header.extend(strings(&["mean", "std_over_trials", "min", "max"]));
    // A MAML run's adaptation budget per row (absent for the context method).
    let adapted = results.iter().any(|r| r.adaptation.is_some());
    if adapted {
        header.extend(strings(&[
            "adapt_episodes",
            "adapt_env_steps",
            "adapt_gradient_steps",
        ]));
    }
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
            if adapted {
                let b = r.adaptation.unwrap_or_default();
                row.extend([b.episodes, b.env_steps, b.gradient_steps].map(|v| v.to_string()));
            }
            row
        })
        .collect();
    write_csv(path, &header, &rows)
}

/// `context_pca.csv`: the PCA figure's data, one row per probe — its variant and split,
/// its coordinates on the first two principal components (`pts`, as drawn), every parameter
/// it ran with (as drawn, for a ranged variant) and its context `z`.
pub fn write_context_csv(
    path: &Path,
    info: &EvalInfo,
    variants: &[(String, crate::config::Split)],
    contexts: &[crate::eval::Context],
    pts: &[(f64, f64)],
) -> Result<()> {
    let dims = contexts.first().map_or(0, |c| c.z.len());
    let mut header = strings(&[
        "run",
        "train_seed",
        "eval_seed",
        "shots",
        "probe",
        "variant",
        "split",
        "pc1",
        "pc2",
    ]);
    header.extend(param_header(contexts.first().map(|c| &c.params)));
    header.extend((0..dims).map(|k| format!("z{k}")));
    let mut seen = vec![0usize; variants.len()];
    let rows: Vec<Vec<String>> = contexts
        .iter()
        .zip(pts)
        .map(|(c, p)| {
            let (name, split) = &variants[c.variant];
            let probe = seen[c.variant];
            seen[c.variant] += 1;
            let mut row = vec![
                info.run.display().to_string(),
                info.train_seed.to_string(),
                info.settings.seed.to_string(),
                info.settings.shots.to_string(),
                probe.to_string(),
                name.clone(),
                split.as_str().to_string(),
                num(p.0),
                num(p.1),
            ];
            row.extend(param_cells(&c.params));
            row.extend(c.z.iter().map(|&v| num(v)));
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
    header.extend(param_header(None));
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
            row.extend(param_cells(&cell.into()));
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
    pub params: crate::env::EnvParams,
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
    write_seeds_results_csv_with(path, info, cells, &[])
}

/// [`write_seeds_results_csv`] with `extra` `(column, value)` pairs, the same on every row,
/// after the others (an aggregate's planned and missing seeds).
pub fn write_seeds_results_csv_with(
    path: &Path,
    info: &SeedsInfo,
    cells: &[SeedsCell],
    extra: &[(&str, String)],
) -> Result<()> {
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
    header.extend(param_header(cells.first().map(|c| &c.params)));
    header.extend(strings(&[
        "mean_of_seed_means",
        "sd_of_seed_means",
        "ci95_half_width",
        "min_seed_mean",
        "max_seed_mean",
        "seed_means",
    ]));
    header.extend(extra.iter().map(|(k, _)| k.to_string()));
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
            row.extend(extra.iter().map(|(_, v)| v.clone()));
            row
        })
        .collect();
    write_csv(path, &header, &rows)
}

/// Multi-seed `--json`.
pub fn seeds_results_json(
    info: &SeedsInfo,
    cells: &[SeedsCell],
    summary: &SeedsSummary,
) -> serde_json::Value {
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
        "over_seeds": summary,
    })
}

/// Over seeds, for one context: each seed's lowest variant mean and mean over the variants per
/// split (`worst`, its JSON name since before the mean), and each hidden parameter's R² of the
/// linear probe z → parameter.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct SeedsSummary {
    pub worst: Vec<SplitOverSeeds>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub context_r2: Vec<R2OverSeeds>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SplitOverSeeds {
    pub split: &'static str,
    /// Over seeds of each seed's lowest mean return among the split's variants.
    pub worst_variant_mean: OverSeeds,
    /// Over seeds of each seed's mean return over the split's variants (the number a family
    /// of many goals is read by).
    pub variants_mean: OverSeeds,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct R2OverSeeds {
    pub param: &'static str,
    /// Over the seeds where the statistic exists (see `ContextQuality`).
    pub train_in_sample: Option<OverSeeds>,
    pub unseen: Option<OverSeeds>,
}

/// Per split, each seed's worst variant and its mean over the variants, over seeds, from
/// `context`'s cells.
pub fn splits_over_seeds(cells: &[SeedsCell], context: &str) -> Vec<SplitOverSeeds> {
    let mut out = Vec::new();
    for split in ["train", "unseen", "custom"] {
        let mine: Vec<&SeedsCell> = cells
            .iter()
            .filter(|c| c.split == split && c.context == context)
            .collect();
        let Some(first) = mine.first() else { continue };
        let worst: Vec<f64> = (0..first.per_seed.len())
            .map(|i| {
                mine.iter()
                    .map(|c| c.per_seed[i].2)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let means: Vec<f64> = (0..first.per_seed.len())
            .map(|i| mine.iter().map(|c| c.per_seed[i].2).sum::<f64>() / mine.len() as f64)
            .collect();
        if let (Some(o), Some(m)) = (OverSeeds::of(&worst), OverSeeds::of(&means)) {
            out.push(SplitOverSeeds {
                split,
                worst_variant_mean: o,
                variants_mean: m,
            });
        }
    }
    out
}

/// Each hidden parameter's R² over the seeds where it exists.
pub fn r2_over_seeds(qualities: &[crate::eval::ContextQuality]) -> Vec<R2OverSeeds> {
    let Some(first) = qualities.first() else {
        return Vec::new();
    };
    first
        .fits
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let over = |pick: fn(&crate::eval::ParamFit) -> Option<f64>| {
                let v: Vec<f64> = qualities.iter().filter_map(|q| pick(&q.fits[i])).collect();
                OverSeeds::of(&v)
            };
            R2OverSeeds {
                param: f.param,
                train_in_sample: over(|f| f.r2_train_in_sample),
                unseen: over(|f| f.r2_unseen),
            }
        })
        .collect()
}

/// The summary's lines under a multi-seed table.
pub fn seeds_summary_text(summary: &SeedsSummary) -> String {
    let show = |o: &OverSeeds, digits: usize| match o.ci95 {
        Some(ci) => format!(
            "{:.digits$} ± {ci:.digits$} ({:.digits$}–{:.digits$}, {} seeds)",
            o.mean, o.min, o.max, o.n_seeds
        ),
        None => format!("{:.digits$} (1 seed)", o.mean),
    };
    let mut out = String::new();
    for w in &summary.worst {
        out.push_str(&format!(
            "mean over the {} variants per seed, mean ± 95% CI: {}\n",
            w.split,
            show(&w.variants_mean, 2)
        ));
        out.push_str(&format!(
            "worst {} variant per seed, mean ± 95% CI: {}\n",
            w.split,
            show(&w.worst_variant_mean, 1)
        ));
    }
    if !summary.context_r2.is_empty() {
        out.push_str("context quality over seeds (R² of a linear probe z → parameter):\n");
        let width = summary
            .context_r2
            .iter()
            .map(|r| r.param.len())
            .fold(10, usize::max);
        for r in &summary.context_r2 {
            let o = |v: &Option<OverSeeds>| v.as_ref().map_or_else(|| "n/a".into(), |o| show(o, 3));
            out.push_str(&format!(
                "  {:<width$} train (in-sample) {}, unseen {}\n",
                r.param,
                o(&r.train_in_sample),
                o(&r.unseen)
            ));
        }
    }
    out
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

#[cfg(test)]
mod tests;
