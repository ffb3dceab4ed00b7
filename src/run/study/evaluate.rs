//! The study's evaluation: every mode evaluated, ablated and swept into its directory with
//! the functions `eval` and `ablate` use, then the study's numbers built from them.

use std::path::{Path, PathBuf};

use crate::config::{Config, ContextKind};
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode};
use crate::fsio::{names, DirLock};
use crate::report::study::{
    write_sweep_over_seeds_csv, Figure, MissingSeed, ModeInput, Study, StudyHeader, SweepStats,
};
use crate::report::EvalInfo;
use crate::run::evaluate::seeds::{compute, write_outputs, Selection};
use crate::run::evaluate::{parse_range, settings, sweep_figure, write_sweep, EvalOptions};
use crate::run::observe::Observer;
use crate::run::seeds::{aggregate, load_seeds};
use crate::run::study::StudyPlan;
use crate::run::RunInfo;

/// The sweep's grid: `eval --sweep`'s default.
const SWEEP_MASSPOLE: &str = "0.01:3.0:12";
const SWEEP_LENGTH: &str = "0.05:3.0:12";

/// Evaluate, ablate and sweep every mode, each into its directory; the study's numbers.
/// With `partial`, each mode over its finished seeds (the others recorded as missing);
/// otherwise every planned seed must have finished.
pub(super) fn evaluate(
    out: &Path,
    plan: &StudyPlan,
    trials: usize,
    quiet: bool,
    partial: bool,
    obs: &dyn Observer,
) -> Result<Study> {
    let run_args = EvalOptions {
        run: None,
        trials: Some(trials),
        seed: None,
        sample: false,
        shots: 1,
        reencode_every: None,
        json: false,
        out: None,
        no_write: false,
        quiet,
    };
    let masses = parse_range("--sweep-masspole", SWEEP_MASSPOLE)?;
    let lengths = parse_range("--sweep-length", SWEEP_LENGTH)?;
    // Per mode: eval, ablation, then one sweep per seed and slice. The sweep is over CartPole's
    // pole mass and half-length; another world's study has none.
    let swept = plan.config.kind() == crate::env::EnvKind::CartPole;
    let slices = if swept {
        eval::sweep::slices(&plan.config).len()
    } else {
        0
    };
    let steps = plan.contexts.len() * (2 + slices * plan.seeds.len());
    let bar = obs.progress(steps as u64, "");
    let mut evaluated = Vec::new();
    for &mode in &plan.contexts {
        let dir = StudyPlan::mode_dir(out, mode);
        let (_lock, config, runs, missing) = if partial {
            // No lock held while evaluating: a shard that ends meanwhile needs it to close its
            // session; the outputs here are other files, each written atomically.
            let agg = aggregate(&dir)?.ok_or_else(|| {
                Error::Usage(format!(
                    "{}: mode {} has no multi-seed run yet (no shard has started it)",
                    out.display(),
                    mode.as_str()
                ))
            })?;
            let missing: Vec<MissingSeed> = agg
                .missing
                .iter()
                .map(|m| MissingSeed {
                    seed: m.seed,
                    state: m.state.as_str().into(),
                })
                .collect();
            if agg.runs.is_empty() {
                return Err(Error::Usage(format!(
                    "{}: mode {} has no finished seed yet: {}",
                    out.display(),
                    mode.as_str(),
                    crate::run::seeds::describe_statuses(&agg.missing)
                )));
            }
            (None, agg.config, agg.runs, missing)
        } else {
            let lock = DirLock::acquire(&dir)?;
            let (config, runs) = load_seeds(&dir)?.ok_or_else(|| {
                Error::Internal(format!("{} holds no multi-seed run", dir.display()))
            })?;
            (Some(lock), config, runs, Vec::new())
        };
        let all_settings = runs
            .iter()
            .map(|run| settings(&run_args, &run.ck, obs))
            .collect::<Result<Vec<_>>>()?;
        let rel = |name: &str| format!("{}/{name}", mode.as_str());
        let mut figures_out = Vec::new();

        bar.message(format!("{}: eval", mode.as_str()));
        let pick = |c: &Config| (c.variants(true, true), Vec::new());
        let sel = Selection {
            kind: "eval",
            contexts: &[ContextMode::Learned],
            pick: &pick,
        };
        let e = compute(&config, &runs, &all_settings, &sel)?;
        let written = write_outputs(&dir, &dir, &sel, &e, None, config.eval.threshold)?;
        push_figure(&mut figures_out, "eval", &written, &rel);
        bar.inc();

        bar.message(format!("{}: ablation", mode.as_str()));
        let a = if mode == ContextKind::None {
            None
        } else {
            let pick = |c: &Config| (c.variants(true, true), c.variants(true, true));
            let contexts = crate::eval::method_ablation_modes(config.agent.method);
            let sel = Selection {
                kind: "ablation",
                contexts,
                pick: &pick,
            };
            let a = compute(&config, &runs, &all_settings, &sel)?;
            let written = write_outputs(&dir, &dir, &sel, &a, None, config.eval.threshold)?;
            push_figure(&mut figures_out, "ablation", &written, &rel);
            Some(a)
        };
        bar.inc();

        bar.message(format!("{}: sweep", mode.as_str()));
        let first = &runs[0];
        let sweeps = if !swept {
            Vec::new()
        } else if first.agent.adaptation().is_some() {
            obs.warn(&format!(
                "{}: a MAML run is scored after adapting to each variant; not swept",
                dir.display()
            ));
            Vec::new()
        } else {
            let seeds: Vec<(u64, u64)> = runs
                .iter()
                .zip(&all_settings)
                .map(|(r, s)| (r.seed, s.seed))
                .collect();
            let mut stats = Vec::new();
            // The base, then every other combination of the unswept hidden parameters a
            // training variant has (reversed.json: both motor signs).
            for (fixed, base) in eval::sweep::slices(&config) {
                let named = if stats.is_empty() {
                    &[][..]
                } else {
                    &fixed[..]
                };
                let (csv, svg) = (
                    names::sweep_slice(named, "csv"),
                    names::sweep_slice(named, "svg"),
                );
                let sweeps = sweep_seeds(
                    &config,
                    &runs,
                    &all_settings,
                    (&masses, &lengths),
                    &base,
                    (&csv, &svg),
                    &|| bar.inc(),
                )?;
                write_sweep_over_seeds_csv(&dir.join(&csv), &dir, &seeds, trials, &sweeps, &base)?;
                if let Some(mean) = eval::Sweep::mean_over(&sweeps) {
                    sweep_figure(
                        &dir.join(&svg),
                        &dir,
                        &format!("mean over {} seeds", sweeps.len()),
                        &mean,
                        &base,
                        &config.variants(true, true),
                        config.eval.threshold,
                    )?;
                    let at: Vec<String> = named.iter().map(|(n, v)| format!(", {n} {v}")).collect();
                    figures_out.push(Figure {
                        label: format!("sweep{}, mean over {} seeds", at.concat(), sweeps.len()),
                        path: rel(&svg),
                    });
                }
                stats.extend(SweepStats::of(
                    runs.iter().map(|r| r.seed).collect(),
                    &sweeps,
                    config.eval.threshold,
                    base.force_mag,
                    &fixed,
                ));
            }
            stats
        };
        // The curve over seeds once every seed has finished; else the first seed's.
        figures_out.push(if dir.join(names::TRAINING_CURVE).is_file() {
            Figure {
                label: format!("training curve, {} seeds", runs.len()),
                path: rel(names::TRAINING_CURVE),
            }
        } else {
            Figure {
                label: format!("training curve, seed {}", first.seed),
                path: rel(&format!(
                    "{}/{}",
                    names::seed_dir(first.seed),
                    names::TRAINING_CURVE
                )),
            }
        });
        let training = runs
            .iter()
            .map(|r| {
                let s = r.ck.summary.as_ref();
                let wall = RunInfo::load(&r.dir).map_or(f64::NAN, |i| i.timings.wall_s);
                (
                    r.seed,
                    s.is_some_and(|s| s.solved),
                    s.map_or(0, |s| s.episodes),
                    wall,
                )
            })
            .collect::<Vec<_>>();
        let info = RunInfo::load(&dir);
        let threads = info
            .as_ref()
            .map_or_else(Vec::new, RunInfo::session_threads);
        let sharded = info.as_ref().is_some_and(RunInfo::sharded);
        evaluated.push((
            mode,
            e,
            a,
            sweeps,
            figures_out,
            training,
            missing,
            threads,
            sharded,
        ));
    }
    bar.finish();
    let inputs: Vec<ModeInput> = evaluated
        .iter()
        .map(
            |(mode, e, a, sweeps, figs, training, missing, threads, sharded)| ModeInput {
                mode: mode.as_str(),
                dir: mode.as_str().into(),
                training: training.clone(),
                threads: threads.clone(),
                sharded: *sharded,
                planned_seeds: plan.seeds.clone(),
                missing_seeds: missing.clone(),
                eval: &e.cells,
                ablation: a.as_ref().map_or(&[][..], |a| &a.cells),
                context_r2: if *mode == ContextKind::None {
                    &[]
                } else {
                    &e.summary.context_r2
                },
                sweeps: sweeps.clone(),
                figures: figs.clone(),
            },
        )
        .collect();
    Ok(Study::build(
        StudyHeader {
            config: &plan.config,
            config_path: plan.config_path.clone(),
            overrides: plan.overrides.clone(),
            seeds: plan.seeds.clone(),
            trials,
        },
        inputs,
    ))
}

/// Every seed's sweep of the grid `(masses, lengths)` at `base`, each written into its seed
/// directory as `files` (CSV, SVG), as `eval --run DIR/seed-N --sweep` writes it.
fn sweep_seeds(
    config: &Config,
    runs: &[crate::run::seeds::SeedRun],
    all_settings: &[eval::EvalSettings],
    (masses, lengths): (&[f64], &[f64]),
    base: &crate::env::CartPoleParams,
    (csv, svg): (&str, &str),
    on_seed: &dyn Fn(),
) -> Result<Vec<eval::Sweep>> {
    let marks = config.variants(true, true);
    let mut sweeps = Vec::new();
    for (run, s) in runs.iter().zip(all_settings) {
        let sw = eval::sweep(&run.agent, base, masses, lengths, s, || {})?;
        let _lock = DirLock::acquire(&run.dir)?;
        let info = EvalInfo {
            run: &run.dir,
            train_seed: run.seed,
            settings: s,
        };
        write_sweep(
            &run.dir.join(csv),
            &run.dir.join(svg),
            &info,
            &sw,
            base,
            &marks,
            config.eval.threshold,
        )?;
        sweeps.push(sw);
        on_seed();
    }
    Ok(sweeps)
}

/// The figure among `written` (its `.svg`), relative to the study directory.
fn push_figure(
    out: &mut Vec<Figure>,
    label: &str,
    written: &[PathBuf],
    rel: &dyn Fn(&str) -> String,
) {
    for p in written {
        if p.extension().is_some_and(|e| e == "svg") {
            if let Some(name) = p.file_name() {
                out.push(Figure {
                    label: label.into(),
                    path: rel(&name.to_string_lossy()),
                });
            }
        }
    }
}
