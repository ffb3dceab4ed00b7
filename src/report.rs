//! Plain-text tables and CSV files.

use std::path::Path;

use crate::agent::ActionMode;
use crate::checkpoint::write_atomic;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::evaluation::{EvalSettings, VariantResult};
use crate::train::{TrainSummary, UpdateRecord};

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

/// A float for CSV/tables: shortest exact representation.
pub fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// A float with fixed decimals for tables.
pub fn fixed(v: f64, decimals: usize) -> String {
    format!("{v:.decimals$}")
}

/// The table `metarl train` prints at the end.
pub fn summary_table(out: &Path, seed: u64, s: &TrainSummary) -> String {
    let mut t = Table::new(&["variant", "greedy mean return (fresh trials)"]);
    for (name, mean) in &s.final_eval {
        t.row(vec![name.clone(), fixed(*mean, 1)]);
    }
    format!(
        "{} after {} episodes, {} env steps (probes included), {:.2} s wall, {} updates; seed {}\n\
         run: {}\n\n{}",
        if s.solved { "solved" } else { "NOT solved" },
        s.episodes,
        s.env_steps,
        s.wall_s,
        s.updates,
        seed,
        out.display(),
        t.render()
    )
}

/// `train.csv`: one row per update.
pub fn write_train_csv(
    dir: &Path,
    config: &Config,
    seed: u64,
    names: &[String],
    history: &[UpdateRecord],
) -> Result<()> {
    let mut header: Vec<String> = [
        "config",
        "seed",
        "update",
        "episodes",
        "env_steps",
        "wall_s",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(names.iter().map(|n| format!("return_{n}")));
    header.extend(
        ["loss", "grad_norm", "entropy"]
            .iter()
            .map(|s| s.to_string()),
    );
    header.extend(names.iter().map(|n| format!("eval_{n}")));
    let rows: Vec<Vec<String>> = history
        .iter()
        .map(|r| {
            let mut row = vec![
                config.name.clone(),
                seed.to_string(),
                r.update.to_string(),
                r.episodes.to_string(),
                r.env_steps.to_string(),
                format!("{:.6}", r.wall_s),
            ];
            row.extend(r.returns.iter().map(|&v| num(v)));
            row.extend([num(r.loss), num(r.grad_norm), num(r.entropy)]);
            match &r.eval {
                Some(e) => row.extend(e.iter().map(|&v| num(v))),
                None => row.extend(names.iter().map(|_| String::new())),
            }
            row
        })
        .collect();
    write_csv(&dir.join("train.csv"), &header, &rows)
}

/// `eval`/`ablate --json`: `{run, seed, trials, results}`.
pub fn results_json(
    run_dir: &Path,
    s: &EvalSettings,
    results: &[VariantResult],
) -> serde_json::Value {
    serde_json::json!({
        "run": run_dir.display().to_string(),
        "seed": s.seed,
        "trials": s.trials,
        "results": results,
    })
}

/// `eval`/`ablate` table: variant, split, context, mean ± std, min, max.
pub fn results_table(run_dir: &Path, s: &EvalSettings, results: &[VariantResult]) -> String {
    let mut t = Table::new(&["variant", "split", "context", "mean ± std", "min", "max"]);
    for r in results {
        t.row(vec![
            r.variant.clone(),
            r.split.into(),
            r.context.into(),
            format!("{:.1} ± {:.1}", r.mean, r.std),
            fixed(r.min, 0),
            fixed(r.max, 0),
        ]);
    }
    format!(
        "run {} · seed {} · {} trials per row · {} actions\n\n{}",
        run_dir.display(),
        s.seed,
        s.trials,
        if s.mode == ActionMode::Greedy {
            "greedy"
        } else {
            "sampled"
        },
        t.render()
    )
}

/// `eval.csv` / `ablation.csv`: one row per (variant, context).
pub fn write_results_csv(
    path: &Path,
    run_dir: &Path,
    s: &EvalSettings,
    results: &[VariantResult],
) -> Result<()> {
    let header: Vec<String> = [
        "run",
        "seed",
        "trials",
        "variant",
        "split",
        "context",
        "masspole",
        "length",
        "masscart",
        "gravity",
        "force_mag",
        "tau",
        "max_steps",
        "mean",
        "std",
        "min",
        "max",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            vec![
                run_dir.display().to_string(),
                s.seed.to_string(),
                s.trials.to_string(),
                r.variant.clone(),
                r.split.into(),
                r.context.into(),
                num(r.params.masspole),
                num(r.params.length),
                num(r.params.masscart),
                num(r.params.gravity),
                num(r.params.force_mag),
                num(r.params.tau),
                r.params.max_steps.to_string(),
                num(r.mean),
                num(r.std),
                num(r.min),
                num(r.max),
            ]
        })
        .collect();
    write_csv(path, &header, &rows)
}

/// Two-sided 95% Student-t quantile for `df` degrees of freedom.
pub fn t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if df == 0 {
        f64::NAN
    } else {
        T.get(df - 1).copied().unwrap_or(1.96)
    }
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
