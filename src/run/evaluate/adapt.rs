//! `metarl adapt shots|probe-steps|episodes`: adaptation curves of a single or multi-seed run — every
//! seed evaluated at every value on the same trial seeds, summarised over seeds.

use super::{
    check_stop, destination, load_run, probe_budget, report_written, resolve_run, settings, splits,
    splits_of, write_failed, EvalOptions,
};
use crate::agent::ActionMode;
use crate::error::{Error, Result};
use crate::eval::{self, CurveAxis, Posterior};
use crate::fsio::names;
use crate::report::curve::{
    curve_json, curve_table, summarise, worst_name, write_curve_csv, CurveInfo, SeedCurve,
};
use crate::report::figures::{self, CurveLine};
use crate::run::observe::Observer;
use crate::run::seeds::load_seeds;

/// `metarl adapt AXIS`: the run and the shared options, the axis and its values, the splits.
#[derive(Debug, Clone)]
pub struct AdaptRequest {
    pub axis: CurveAxis,
    /// The axis's values (empty: its defaults).
    pub values: Vec<usize>,
    pub run: EvalOptions,
    pub train: bool,
    pub unseen: bool,
    /// The episodes axis's `z` of a PEARL posterior: its mean or samples.
    pub posterior: Posterior,
}

/// An adaptation curve of a run (single or multi-seed): show it, then write it.
pub fn adapt(args: &AdaptRequest, obs: &dyn Observer) -> Result<()> {
    let axis = args.axis;
    let mut values = if args.values.is_empty() {
        axis.default_values().to_vec()
    } else {
        args.values.clone()
    };
    // A curve runs left to right, each value once.
    values.sort_unstable();
    values.dedup();
    if let Some(&bad) = values.iter().find(|&&v| v == 0 || v > axis.max_value()) {
        return Err(Error::Usage(format!(
            "--values: {bad} is not between 1 and {} {}",
            axis.max_value(),
            axis.as_str()
        )));
    }
    if axis == CurveAxis::Shots && args.run.shots > 1 {
        return Err(Error::Usage(
            "--shots fixes the shots of a probe-steps curve; a shots curve takes --values".into(),
        ));
    }
    args.posterior.check_axis(axis)?;
    let dir = resolve_run(args.run.run.as_deref(), obs)?;
    // (training seed, checkpoint, agent) of every seed: one for a single run.
    let single;
    let seeds_run;
    let runs: Vec<(u64, &crate::run::Checkpoint, &crate::agent::Agent)> = match load_seeds(&dir)? {
        Some((_, runs)) => {
            seeds_run = runs;
            seeds_run
                .iter()
                .map(|r| (r.seed, &r.ck, &r.agent))
                .collect()
        }
        None => {
            single = load_run(&dir, obs)?;
            vec![(single.ck.seed, &single.ck, &single.agent)]
        }
    };
    let (t, u) = splits(args.train, args.unseen);
    let variants = runs[0].1.config.variants(t, u);
    let threshold = runs[0].1.config.eval.threshold;
    if variants.is_empty() {
        return Err(Error::Usage(
            "the run's config has no variants of that split".into(),
        ));
    }
    // Every check before the output directory is made: bad input writes nothing.
    let mut per_run = Vec::with_capacity(runs.len());
    for (_, ck, agent) in &runs {
        let mut s = settings(&args.run, ck, obs)?;
        if axis == CurveAxis::Episodes && args.run.reencode_every.is_none() {
            // A run's own re-encoding is a protocol of one episode; `--reencode-every K` asks
            // for it and is refused below.
            s.reencode_every = 0;
        }
        if let Some(why) = axis.unsupported(agent) {
            let flat = agent.adaptation().is_none()
                && agent.probe_net().is_none()
                && agent.context() != crate::config::ContextKind::Oracle
                && agent.with_probe_steps(1).is_none();
            let hint = if flat {
                " (train one run per probe length instead, `--set agent.probe_steps=N`)"
            } else {
                ""
            };
            return Err(Error::Usage(format!("{why}{hint}")));
        }
        if axis == CurveAxis::Episodes {
            eval::episodes::check_settings(&s)?;
            if let Some(why) = args.posterior.unsupported(agent) {
                return Err(Error::Usage(why));
            }
        }
        for &v in &values {
            match axis {
                CurveAxis::Shots => probe_budget(s.trials, v, agent.probe_steps())?,
                CurveAxis::ProbeSteps => probe_budget(s.trials, s.shots, v)?,
                CurveAxis::Episodes => {
                    probe_budget(s.trials, s.shots, agent.probe_steps())?;
                    let longest = variants
                        .iter()
                        .map(|v| v.longest_episode())
                        .fold(0.0, f64::max);
                    eval::episodes::history_budget(s.trials, v, longest as usize)?;
                }
            }
        }
        per_run.push(s);
    }
    let dest = destination(&args.run, &dir)?;
    let bar = obs.progress(
        (runs.len() * values.len()) as u64,
        &format!("{} points", axis.as_str()),
    );
    let mut curves = Vec::new();
    for ((train_seed, _, agent), s) in runs.iter().zip(&per_run) {
        let points = eval::curve(agent, &variants, axis, &values, s, args.posterior, || {
            bar.inc()
        })?;
        curves.push(SeedCurve {
            train_seed: *train_seed,
            eval_seed: s.seed,
            points,
        });
    }
    bar.finish();
    check_stop(obs)?;
    let s = per_run[0];
    let info = CurveInfo {
        run: &dir,
        axis,
        trials: s.trials,
        mode: s.mode,
        shots: s.shots,
        reencode_every: s.reencode_every,
        posterior: args.posterior,
    };
    let cells = summarise(&curves);
    if args.run.json {
        obs.print(&format!("{}\n", curve_json(&info, &curves, &cells)))?;
    } else if !args.run.quiet {
        obs.print(&curve_table(&info, curves.len(), &cells))?;
    }
    let Some(dest) = dest else {
        return Ok(());
    };
    let kind = match args.posterior {
        Posterior::Mean => format!("adapt-{}", axis.as_str()),
        Posterior::Sample => format!("adapt-{}-posterior-sample", axis.as_str()),
    };
    let sel = splits_of(&variants);
    let sampled = s.mode == ActionMode::Sample;
    let tag = names::Tag {
        shots: if axis == CurveAxis::Shots { 1 } else { s.shots },
        reencode_every: s.reencode_every,
    };
    let csv = dest.join(names::evaluation(&kind, &sel, sampled, tag, "csv"));
    let svg = dest.join(names::evaluation(&kind, &sel, sampled, tag, "svg"));
    let line = |name: &str| CurveLine {
        name: name.to_string(),
        points: cells
            .iter()
            .filter(|c| c.variant == name)
            .map(|c| {
                let o = &c.over_seeds;
                (c.value as f64, o.mean, o.ci95.unwrap_or(f64::NAN))
            })
            .collect(),
    };
    // The legend tells the held-out variants from the training ones.
    let lines: Vec<CurveLine> = variants
        .iter()
        .map(|v| {
            let mut l = line(&v.name);
            if v.split == crate::config::Split::Unseen {
                l.name.push_str(" (unseen)");
            }
            l
        })
        .collect();
    let worst: Vec<CurveLine> = sel.iter().map(|split| line(&worst_name(split))).collect();
    let x_desc = match axis {
        CurveAxis::Shots => "probes per context (shots)".to_string(),
        CurveAxis::ProbeSteps if s.shots > 1 => {
            format!("transitions per probe ({} shots)", s.shots)
        }
        CurveAxis::ProbeSteps => "transitions per probe".to_string(),
        CurveAxis::Episodes if s.shots > 1 => {
            format!("episode in the task ({} shots before the first)", s.shots)
        }
        CurveAxis::Episodes => "episode in the task".to_string(),
    };
    // The figure says which z the episodes acted with (its title is built from this).
    let x_desc = match args.posterior {
        Posterior::Mean => x_desc,
        Posterior::Sample => format!("{x_desc}, z sampled from the posterior"),
    };
    (|| {
        write_curve_csv(&csv, &info, &curves)?;
        // Error bars stop at what returns can be (the legend says so).
        let range = variants
            .iter()
            .map(crate::config::ResolvedVariant::return_range)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
                (lo.min(a), hi.max(b))
            });
        figures::adaptation_curve(
            &svg,
            &dir,
            curves.len(),
            &x_desc,
            (&lines, &worst),
            threshold,
            range,
        )
    })()
    .map_err(write_failed)?;
    report_written(&[csv, svg], args.run.quiet || args.run.json, obs)
}
