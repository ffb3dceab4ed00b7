//! A grid of pole masses × half-lengths, evaluated with the learned context.

use serde::Serialize;

use super::trials::{run_trials, EvalSettings, EvalWorkspace};
use super::ContextMode;
use crate::agent::Agent;
use crate::config::ResolvedVariant;
use crate::env::{CartPoleParams, EnvParams, ParamRef};
use crate::error::Result;
use crate::stats::mean_std;

/// Where a study sweeps its grid: the config's `env` (its base), then every other
/// combination of the hidden parameters the grid does not sweep (all but masspole and length)
/// that a training variant has — on `reversed.json` the normal motor (`force_mag` 10) and the
/// reversed one (−10). Each slice: the parameters it fixes (name, value), and its base.
pub fn slices(config: &crate::config::Config) -> Vec<(Vec<(&'static str, f64)>, CartPoleParams)> {
    let base = config.base_params();
    let fixed: Vec<ParamRef> = config
        .hidden_params()
        .into_iter()
        .filter(|p| !matches!(p.name(), "masspole" | "length"))
        .collect();
    let tuple = |p: &EnvParams| -> Vec<(&'static str, f64)> {
        fixed
            .iter()
            .map(|spec| (spec.name(), spec.get(p)))
            .collect()
    };
    let mut out = vec![(tuple(&base), base)];
    for v in config.variants(true, false) {
        let t = tuple(&v.params);
        if out.iter().any(|(u, _)| *u == t) {
            continue;
        }
        let mut p = base;
        for (spec, (_, value)) in fixed.iter().zip(&t) {
            spec.set(&mut p, *value);
        }
        out.push((t, p));
    }
    // A study sweeps CartPole only (another kind's has no sweep).
    out.into_iter().map(|(t, p)| (t, *p.cartpole())).collect()
}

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

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};

    use super::*;
    use crate::agent::ActionMode;
    use crate::config::{Config, ProbePolicy};
    use crate::error::Error;
    use crate::eval::{collect_contexts, curve, evaluate, posterior_widths, CurveAxis};

    fn setup(stop: &'static AtomicBool) -> (Config, Agent, EvalSettings) {
        let mut config = Config::from_json(
            r#"{"train_variants": [{"name": "a"}, {"name": "b", "params": {"masspole": 0.5}}],
                "agent": {"encoder": "pearl", "encoder_hidden": [8], "policy_hidden": [8]}}"#,
        )
        .unwrap();
        config.train.policy_head_init = 1.0;
        let agent = Agent::new(&config, 0);
        let s = EvalSettings {
            trials: 3,
            seed: 1,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: Some(stop),
        };
        (config, agent, s)
    }

    /// A stop asked for during a sweep ends it before the next cell.
    #[test]
    fn a_stop_ends_a_sweep_before_its_next_cell() {
        static STOP: AtomicBool = AtomicBool::new(false);
        let (config, agent, s) = setup(&STOP);
        let mut cells = 0;
        let r = sweep(
            &agent,
            config.base_params().cartpole(),
            &[0.1, 0.2],
            &[0.5, 1.0],
            &s,
            || {
                cells += 1;
                if cells == 3 {
                    STOP.store(true, Ordering::SeqCst);
                }
            },
        );
        assert!(
            matches!(r, Err(Error::Interrupted { resume: None })),
            "{r:?}"
        );
        assert_eq!(cells, 3);
    }

    /// A batch of trials raised mid-run stops at its next lockstep step (a variant's trials
    /// run as one batch: 66,000 of them took ~20 s to finish after a Ctrl-C): no step is taken
    /// once the flag is up, and the trials return [`Error::Interrupted`], not partial returns.
    #[test]
    fn a_stop_ends_a_batch_of_trials_at_its_next_step() {
        static STOP: AtomicBool = AtomicBool::new(true);
        let (config, agent, s) = setup(&STOP);
        let vs = config.variants(true, false);
        let mut ws = EvalWorkspace::new(&agent);
        let r = run_trials(&agent, &s.spec(&vs[0]), ContextMode::Learned, None, &mut ws);
        assert!(
            matches!(r, Err(Error::Interrupted { resume: None })),
            "{r:?}"
        );
        assert!(
            ws.batch.lengths.iter().all(|&l| l == 0),
            "{:?}",
            ws.batch.lengths
        );
        assert!(
            ws.batch.stop.is_none(),
            "the workspace keeps no flag for its next use"
        );
        let go = EvalSettings { stop: None, ..s };
        let r = run_trials(
            &agent,
            &go.spec(&vs[0]),
            ContextMode::Learned,
            None,
            &mut ws,
        );
        assert_eq!(r.unwrap().len(), 3);
        assert!(ws.batch.lengths.iter().all(|&l| l > 0));
    }

    /// A stop raised while the trials run (episodes that cannot end: no gravity, no bounds,
    /// 2 million steps) ends them at their next step — for the policy's rollout and RL²'s.
    /// Without the check in the step loop the batch runs to its truncation and the lengths
    /// assertion fails.
    #[test]
    fn a_stop_raised_mid_batch_ends_it() {
        for method in [r#""context", "encoder_hidden": [8]"#, r#""rl2""#] {
            static STOP: AtomicBool = AtomicBool::new(false);
            STOP.store(false, Ordering::SeqCst);
            let config = Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a"}}],
                    "agent": {{"method": {method}, "policy_hidden": [8]}}}}"#
            ))
            .unwrap();
            let agent = Agent::new(&config, 0);
            let (_, _, s) = setup(&STOP);
            let endless = ResolvedVariant::fixed(
                "endless".into(),
                crate::config::Split::Custom,
                CartPoleParams {
                    gravity: 0.0,
                    x_threshold: 1e300,
                    theta_threshold: 1e300,
                    max_steps: 2_000_000,
                    ..*config.base_params().cartpole()
                },
            );
            let raise = std::thread::spawn(|| {
                std::thread::sleep(std::time::Duration::from_millis(50));
                STOP.store(true, Ordering::SeqCst);
            });
            let mut ws = EvalWorkspace::new(&agent);
            let r = run_trials(
                &agent,
                &s.spec(&endless),
                ContextMode::Learned,
                None,
                &mut ws,
            );
            raise.join().unwrap();
            assert!(
                matches!(r, Err(Error::Interrupted { resume: None })),
                "{method}: {r:?}"
            );
            assert!(
                ws.batch.lengths.iter().all(|&l| l > 0 && l < 2_000_000),
                "{method}: {:?}",
                ws.batch.lengths
            );
        }
    }

    /// Every evaluation returns [`Error::Interrupted`] once a stop is asked for.
    #[test]
    fn a_stop_ends_every_evaluation() {
        static STOP: AtomicBool = AtomicBool::new(true);
        let (config, agent, s) = setup(&STOP);
        let vs = config.variants(true, true);
        let stopped = |r: Result<()>| matches!(r, Err(Error::Interrupted { resume: None }));
        assert!(stopped(
            evaluate(&agent, &vs, &vs, &ContextMode::ALL, &s).map(|_| ())
        ));
        assert!(stopped(collect_contexts(&agent, &vs, &s).map(|_| ())));
        assert!(stopped(posterior_widths(&agent, &vs, &s).map(|_| ())));
        assert!(stopped(
            curve(
                &agent,
                &vs,
                CurveAxis::Shots,
                &[1, 2],
                &s,
                crate::eval::Posterior::Mean,
                || {}
            )
            .map(|_| ())
        ));
        // Not stopped: each runs.
        let go = EvalSettings { stop: None, ..s };
        assert!(!posterior_widths(&agent, &vs, &go).unwrap().is_empty());
        assert_eq!(
            evaluate(&agent, &vs, &vs, &ContextMode::ALL, &go)
                .unwrap()
                .len(),
            8
        );
    }
}
