//! A study mode's sweep over seeds: its statistics in `study.json` and its `sweep.csv`.

use super::schema::{ParamValue, Stat, SweepStats};
use crate::stats::OverSeeds;

impl SweepStats {
    /// From one sweep per seed (same grid); `None` for no sweep.
    pub fn of(
        seeds: Vec<u64>,
        sweeps: &[crate::eval::Sweep],
        threshold: f64,
        force_mag: f64,
        fixed: &[(&str, f64)],
    ) -> Option<SweepStats> {
        let first = sweeps.first()?;
        let mean = crate::eval::Sweep::mean_over(sweeps)?.mean;
        let all: Vec<f64> = mean.iter().flatten().copied().collect();
        let per_seed: Vec<f64> = sweeps
            .iter()
            .map(|s| s.mean.iter().flatten().filter(|&&m| m > threshold).count() as f64)
            .collect();
        Some(SweepStats {
            seeds,
            masspoles: first.masspoles.clone(),
            lengths: first.lengths.clone(),
            n_masspoles: first.masspoles.len(),
            n_lengths: first.lengths.len(),
            cells: all.len(),
            cells_above_threshold: all.iter().filter(|&&m| m > threshold).count(),
            seed_cells_above_threshold: Stat::of(&OverSeeds::of(&per_seed)?),
            mean_over_cells: all.iter().sum::<f64>() / all.len().max(1) as f64,
            force_mag,
            fixed: fixed
                .iter()
                .map(|&(param, value)| ParamValue {
                    param: param.into(),
                    value,
                    range: None,
                })
                .collect(),
        })
    }
}

/// A study mode's `sweep.csv`: one row per grid cell, every parameter of the cell (the grid's
/// two, the rest from `base`), the mean over seeds of each seed's mean return, its CI and the
/// seed means. `seeds` are `(training seed, eval seed)` in the order of `sweeps`.
pub fn write_sweep_over_seeds_csv(
    path: &std::path::Path,
    run: &std::path::Path,
    seeds: &[(u64, u64)],
    trials: usize,
    sweeps: &[crate::eval::Sweep],
    base: &crate::env::CartPoleParams,
) -> crate::error::Result<()> {
    use crate::report::table::{num, opt, param_cells, param_header, strings, write_csv};
    let mut header = strings(&[
        "run",
        "n_seeds",
        "train_seeds",
        "eval_seeds",
        "trials",
        "actions",
    ]);
    header.extend(param_header(None));
    header.extend(strings(&[
        "mean_of_seed_means",
        "ci95_half_width",
        "seed_means",
    ]));
    let joined = |v: Vec<String>| v.join(";");
    let mut rows = Vec::new();
    let Some(first) = sweeps.first() else {
        return write_csv(path, &header, &rows);
    };
    for (i, &m) in first.masspoles.iter().enumerate() {
        for (j, &l) in first.lengths.iter().enumerate() {
            let cell = crate::env::CartPoleParams {
                masspole: m,
                length: l,
                ..*base
            };
            let means: Vec<f64> = sweeps.iter().map(|s| s.mean[i][j]).collect();
            let o = OverSeeds::of(&means).expect("one sweep at least");
            let mut row = vec![
                run.display().to_string(),
                seeds.len().to_string(),
                joined(seeds.iter().map(|s| s.0.to_string()).collect()),
                joined(seeds.iter().map(|s| s.1.to_string()).collect()),
                trials.to_string(),
                "greedy".to_string(),
            ];
            row.extend(param_cells(&cell.into()));
            row.extend([
                num(o.mean),
                opt(o.ci95),
                joined(means.iter().map(|&v| num(v)).collect()),
            ]);
            rows.push(row);
        }
    }
    write_csv(path, &header, &rows)
}
