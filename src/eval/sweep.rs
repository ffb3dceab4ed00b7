//! A grid of pole masses × half-lengths, evaluated with the learned context.

use serde::Serialize;

use super::trials::{run_trials, EvalSettings, EvalWorkspace};
use super::ContextMode;
use crate::agent::Agent;
use crate::config::ResolvedVariant;
use crate::env::CartPoleParams;
use crate::error::Result;
use crate::stats::mean_std;

/// A grid of pole masses × half-lengths, evaluated with the learned context.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    pub masspoles: Vec<f64>,
    pub lengths: Vec<f64>,
    /// `mean[i][j]`: mean return at `masspoles[i]`, `lengths[j]`.
    pub mean: Vec<Vec<f64>>,
}

impl Sweep {
    /// Cell by cell, the mean over `sweeps` (one per seed, the same grid); `None` for none.
    pub fn mean_over(sweeps: &[Sweep]) -> Option<Sweep> {
        let first = sweeps.first()?;
        let n = sweeps.len() as f64;
        let mean = (0..first.masspoles.len())
            .map(|i| {
                (0..first.lengths.len())
                    .map(|j| sweeps.iter().map(|s| s.mean[i][j]).sum::<f64>() / n)
                    .collect()
            })
            .collect();
        Some(Sweep {
            masspoles: first.masspoles.clone(),
            lengths: first.lengths.clone(),
            mean,
        })
    }
}

/// Mean return of `settings.trials` trials in every grid cell, other parameters from `base`.
pub fn sweep(
    agent: &Agent,
    base: &CartPoleParams,
    masspoles: &[f64],
    lengths: &[f64],
    settings: &EvalSettings,
    mut on_cell: impl FnMut(),
) -> Result<Sweep> {
    let mut ws = EvalWorkspace::new(agent);
    let mut mean = Vec::with_capacity(masspoles.len());
    for &m in masspoles {
        let mut row = Vec::with_capacity(lengths.len());
        for &l in lengths {
            settings.check_stop()?;
            let v = ResolvedVariant::fixed(
                format!("masspole={m},length={l}"),
                crate::config::Split::Custom,
                CartPoleParams {
                    masspole: m,
                    length: l,
                    ..*base
                },
            );
            let r = run_trials(
                agent,
                &settings.spec(&v),
                ContextMode::Learned,
                None,
                &mut ws,
            )?;
            row.push(mean_std(&r).0);
            on_cell();
        }
        mean.push(row);
    }
    Ok(Sweep {
        masspoles: masspoles.to_vec(),
        lengths: lengths.to_vec(),
        mean,
    })
}
