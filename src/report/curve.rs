//! What `metarl adapt` reports: per seed, per axis value, per variant the mean return (CSV, long
//! form for pandas), and over seeds the mean with its 95% CI and the worst variant (table, JSON,
//! figure).

use std::path::Path;

use super::table::{fixed, num, param_cells, param_header, strings, write_csv, Table};
use crate::agent::ActionMode;
use crate::error::Result;
use crate::eval::{CurveAxis, CurvePoint};
use crate::stats::OverSeeds;

/// One seed's curve.
#[derive(Debug, Clone)]
pub struct SeedCurve {
    pub train_seed: u64,
    pub eval_seed: u64,
    pub points: Vec<CurvePoint>,
}

/// How a curve was made.
#[derive(Debug, Clone, Copy)]
pub struct CurveInfo<'a> {
    pub run: &'a Path,
    pub axis: CurveAxis,
    pub trials: usize,
    pub mode: ActionMode,
    /// Probes per trial on the probe-length axis (`--shots`); 1 on the shots axis's own.
    pub shots: usize,
    /// Steps between online re-encodings (0: never).
    pub reencode_every: usize,
    /// A PEARL posterior's mean or samples (the episodes axis).
    pub posterior: crate::eval::Posterior,
}

/// One (axis value, variant) cell over seeds; the variant `"worst <split>"` is each seed's
/// lowest mean over that split's variants at that value.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CurveCell {
    pub value: usize,
    pub variant: String,
    pub split: &'static str,
    pub over_seeds: OverSeeds,
}

/// Name of the per-value worst-variant cell of `split`.
pub fn worst_name(split: &str) -> String {
    format!("worst {split}")
}

/// Cells by value, then variant in the curves' order, then the worst variant of each split.
pub fn summarise(curves: &[SeedCurve]) -> Vec<CurveCell> {
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    let mut cells = Vec::new();
    for (p, point) in first.points.iter().enumerate() {
        let per_seed = |pick: &dyn Fn(&CurvePoint) -> f64| -> OverSeeds {
            let v: Vec<f64> = curves.iter().map(|c| pick(&c.points[p])).collect();
            OverSeeds::of(&v).expect("at least one seed")
        };
        for r in &point.results {
            let name = r.variant.clone();
            let over_seeds = per_seed(&|pt| {
                // Paired by name: every seed evaluated the same variants.
                pt.results
                    .iter()
                    .find(|x| x.variant == name)
                    .map_or(f64::NAN, |x| x.mean)
            });
            cells.push(CurveCell {
                value: point.value,
                variant: r.variant.clone(),
                split: r.split,
                over_seeds,
            });
        }
        for split in ["train", "unseen", "custom"] {
            if !point.results.iter().any(|r| r.split == split) {
                continue;
            }
            cells.push(CurveCell {
                value: point.value,
                variant: worst_name(split),
                split,
                over_seeds: per_seed(&|pt| {
                    pt.results
                        .iter()
                        .filter(|x| x.split == split)
                        .map(|x| x.mean)
                        .fold(f64::INFINITY, f64::min)
                }),
            });
        }
    }
    cells
}

fn actions(mode: ActionMode) -> &'static str {
    match mode {
        ActionMode::Greedy => "greedy",
        ActionMode::Sample => "sampled",
    }
}

/// The table: one row per axis value, one column per variant (mean over seeds, ± 95% CI with
/// several seeds), the worst variant last.
pub fn curve_table(info: &CurveInfo, seeds: usize, cells: &[CurveCell]) -> String {
    let mut variants: Vec<&str> = Vec::new();
    for c in cells {
        if !variants.contains(&c.variant.as_str()) {
            variants.push(&c.variant);
        }
    }
    let mut header = vec![info.axis.as_str()];
    header.extend(variants.iter().copied());
    let mut t = Table::new(&header);
    let mut values: Vec<usize> = cells.iter().map(|c| c.value).collect();
    values.dedup();
    for v in values {
        let mut row = vec![v.to_string()];
        for name in &variants {
            let cell = cells.iter().find(|c| c.value == v && c.variant == *name);
            row.push(cell.map_or_else(String::new, |c| match c.over_seeds.ci95 {
                Some(ci) => format!("{:.1} ± {:.1}", c.over_seeds.mean, ci),
                None => fixed(c.over_seeds.mean, 1),
            }));
        }
        t.row(row);
    }
    let spread = if seeds > 1 {
        format!("mean over {seeds} seeds ± 95% CI")
    } else {
        "one seed".into()
    };
    format!(
        "run {} · {} trials per cell · {} actions · {spread}{}{}\n\n{}",
        info.run.display(),
        info.trials,
        actions(info.mode),
        match info.axis {
            CurveAxis::ProbeSteps | CurveAxis::Episodes if info.shots > 1 => {
                format!(" · {} shots", info.shots)
            }
            _ => String::new(),
        },
        if info.posterior == crate::eval::Posterior::Sample {
            " · z sampled from the posterior before every episode"
        } else {
            ""
        },
        t.render()
    )
}

/// `adapt --json`.
pub fn curve_json(
    info: &CurveInfo,
    curves: &[SeedCurve],
    cells: &[CurveCell],
) -> serde_json::Value {
    let per_seed: Vec<serde_json::Value> = curves
        .iter()
        .map(|c| {
            serde_json::json!({
                "train_seed": c.train_seed,
                "eval_seed": c.eval_seed,
                "points": c.points.iter().map(|p| serde_json::json!({
                    "value": p.value,
                    "results": p.results,
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "run": info.run.display().to_string(),
        "axis": info.axis.as_str(),
        "trials": info.trials,
        "shots": info.shots,
        "reencode_every": info.reencode_every,
        "posterior": info.posterior.as_str(),
        "actions": actions(info.mode),
        "summary": cells,
        "per_seed": per_seed,
    })
}

/// `adapt-<axis>-<splits>.csv`: one row per (seed, value, variant).
pub fn write_curve_csv(path: &Path, info: &CurveInfo, curves: &[SeedCurve]) -> Result<()> {
    let mut header = strings(&[
        "run",
        "train_seed",
        "eval_seed",
        "trials",
        "actions",
        "axis",
        "value",
        "shots",
        "reencode_every",
        "posterior",
        "variant",
        "split",
    ]);
    header.extend(param_header(
        curves
            .first()
            .and_then(|c| c.points.first())
            .and_then(|p| p.results.first())
            .map(|r| &r.params),
    ));
    header.extend(strings(&["mean", "std_over_trials", "min", "max"]));
    let mut rows = Vec::new();
    for c in curves {
        for p in &c.points {
            let shots = match info.axis {
                CurveAxis::Shots => p.value,
                CurveAxis::ProbeSteps | CurveAxis::Episodes => info.shots,
            };
            for r in &p.results {
                let mut row = vec![
                    info.run.display().to_string(),
                    c.train_seed.to_string(),
                    c.eval_seed.to_string(),
                    info.trials.to_string(),
                    actions(info.mode).to_string(),
                    info.axis.as_str().to_string(),
                    p.value.to_string(),
                    shots.to_string(),
                    info.reencode_every.to_string(),
                    info.posterior.as_str().to_string(),
                    r.variant.clone(),
                    r.split.into(),
                ];
                row.extend(param_cells(&r.params));
                row.extend([num(r.mean), num(r.std_over_trials), num(r.min), num(r.max)]);
                rows.push(row);
            }
        }
    }
    write_csv(path, &header, &rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::CartPoleParams;
    use crate::eval::VariantResult;

    fn point(value: usize, means: &[(&str, f64)]) -> CurvePoint {
        let results = means
            .iter()
            .map(|(n, m)| {
                let v = crate::config::ResolvedVariant::fixed(
                    n.to_string(),
                    crate::config::Split::Unseen,
                    CartPoleParams::default(),
                );
                VariantResult::new(&v, "learned", vec![*m, *m])
            })
            .collect();
        CurvePoint { value, results }
    }

    /// Cells pair seeds by variant name, and the worst variant is taken per seed (the mean of
    /// the per-seed minima, not the minimum of the means).
    #[test]
    fn cells_pair_by_name_and_take_the_worst_per_seed() {
        let curves = vec![
            SeedCurve {
                train_seed: 0,
                eval_seed: 0,
                points: vec![point(1, &[("a", 100.0), ("b", 200.0)])],
            },
            SeedCurve {
                train_seed: 1,
                eval_seed: 1,
                points: vec![point(1, &[("b", 50.0), ("a", 200.0)])],
            },
        ];
        let cells = summarise(&curves);
        let get = |n: &str| {
            cells
                .iter()
                .find(|c| c.variant == n)
                .unwrap()
                .over_seeds
                .mean
        };
        assert_eq!(get("a"), 150.0);
        assert_eq!(get("b"), 125.0);
        assert_eq!(get(&worst_name("unseen")), 75.0);
        assert!(cells.iter().all(|c| c.variant != worst_name("train")));
    }
}
