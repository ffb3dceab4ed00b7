//! `metarl study`: every context mode of one config trained over the same seeds (the
//! multi-seed run `train --seeds` writes, in `DIR/<mode>/`), then evaluated, ablated and swept
//! with the functions `eval` and `ablate` use, and summarised in `DIR/study.json` and
//! `DIR/REPORT.md`. Rerunning the same command continues the study.

use std::path::{Path, PathBuf};

use super::args::{RunArgs, StudyArgs};
use super::seeds::{compute, write_outputs, Selection};
use super::{print, progress_bar, settings, warn};
use crate::config::{Config, ContextKind, Method};
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode};
use crate::fsio::{self, names, write_atomic, DirLock, OutDir};
use crate::report::study::{
    write_sweep_over_seeds_csv, Figure, MissingSeed, ModeInput, Study, StudyHeader, SweepStats,
};
use crate::report::EvalInfo;
use crate::run::seeds::{
    aggregate, first_difference, load_seeds, SeedsPlan, Shard, SHARED_FILES_WAIT,
};
use crate::run::study::{parse_contexts, StudyPlan, STUDY_VERSION};
use crate::run::RunInfo;

/// The sweep's grid: `eval --sweep`'s default.
const SWEEP_MASSPOLE: &str = "0.01:3.0:12";
const SWEEP_LENGTH: &str = "0.05:3.0:12";

pub fn study(args: StudyArgs) -> Result<()> {
    if let Some(dir) = &args.aggregate {
        return aggregate_study(dir, &args);
    }
    let (Some(config_arg), Some(seeds_arg)) = (&args.config, &args.seeds) else {
        return Err(Error::Usage(
            "study needs --config FILE and --seeds A..B (or --aggregate DIR)".into(),
        ));
    };
    // Everything is checked before --out is made.
    let shard = args
        .shard
        .as_deref()
        .map(super::train::parse_shard)
        .transpose()?;
    let contexts = parse_contexts(&args.contexts)?;
    let seeds = super::train::parse_seeds(seeds_arg)?;
    let threads = super::train::threads(args.threads, true)?;
    let path = Config::resolve_path(config_arg);
    let config = Config::load_with(&path, &args.overrides)?;
    if config.kind() != crate::env::EnvKind::CartPole {
        // Its sweeps and figures are over CartPole's pole mass and length.
        return Err(Error::Config {
            path: path.clone(),
            message: format!(
                "env.kind: `metarl study` runs CartPole only so far (its sweep is over the \
                 pole's mass and length), and this config's is \"{}\"; compare methods with \
                 `metarl train --seeds` and `metarl eval --unseen` on each run",
                config.kind().name()
            ),
        });
    }
    // The resolved number, so `--trials 20` and the default 20 are the same plan.
    let trials = args.trials.unwrap_or(config.eval.trials);
    let plan = StudyPlan {
        format_version: STUDY_VERSION,
        config_path: path.display().to_string(),
        config,
        seeds,
        contexts,
        overrides: args.overrides.clone(),
        trials,
    };
    let mode_plans = plan
        .contexts
        .iter()
        .map(|&m| plan.seeds_plan(m))
        .collect::<Result<Vec<_>>>()?;
    if trials == 0 || trials > crate::config::MAX_TRIALS {
        return Err(Error::Usage(format!(
            "--trials {trials}: must be between 1 and {}",
            crate::config::MAX_TRIALS
        )));
    }
    super::probe_budget(trials, 1, plan.config.agent.probe_steps)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("study-{}", plan.config.name)));
    let quiet = args.quiet || args.json;
    if let Some(shard) = shard {
        return train_study_shard(&out, &plan, &mode_plans, shard, threads, quiet);
    }

    let (dir, lock) = OutDir::prepare_locked(&out)?;
    let result = (|| {
        claim(&out, &plan, args.force, quiet)?;
        plan.save(&out)?;
        for (&mode, sp) in plan.contexts.iter().zip(&mode_plans) {
            train_mode(&out, mode, sp, threads, quiet)?;
        }
        let study = evaluate(&out, &plan, trials, quiet, false)?;
        write_study(&out, &study, &args)
    })();
    drop(lock);
    // One instruction, the study's (an interrupted mode's error names its own `train --resume`).
    let result = result.map_err(|e| {
        if e.exit_code() == 130 {
            Error::StudyInterrupted
        } else {
            e
        }
    });
    if result.is_err() && !out.join(names::STUDY_PLAN).exists() {
        dir.discard_if_created();
    }
    result
}

/// `study.json` and `REPORT.md` in `out`, and one of them on stdout.
fn write_study(out: &Path, study: &Study, args: &StudyArgs) -> Result<()> {
    let json = serde_json::to_string_pretty(study)
        .map_err(|e| Error::Internal(format!("study.json: {e}")))?;
    let report = crate::report::study::render(study);
    write_atomic(&out.join(names::STUDY_JSON), json.as_bytes())?;
    write_atomic(&out.join(names::STUDY_REPORT), report.as_bytes())?;
    if args.json {
        print(&format!("{json}\n"))?;
    } else if !args.quiet {
        print(&format!(
            "{report}\nwrote {}, {}\n",
            out.join(names::STUDY_REPORT).display(),
            out.join(names::STUDY_JSON).display()
        ))?;
    }
    Ok(())
}

/// `study --shard K/N`: this shard's slice of the seeds in every mode, through the same
/// shard path as `train --shard` (per-seed locks, the plan written once); no evaluation.
fn train_study_shard(
    out: &Path,
    plan: &StudyPlan,
    mode_plans: &[SeedsPlan],
    shard: Shard,
    threads: usize,
    quiet: bool,
) -> Result<()> {
    let dir = OutDir::prepare(out)?;
    let claimed = (|| {
        let _lock = DirLock::acquire_within(out, SHARED_FILES_WAIT)?;
        claim(out, plan, false, quiet)?;
        if StudyPlan::load(out)?.is_none() {
            plan.save(out)?;
        }
        Ok(())
    })();
    if let Err(e) = claimed {
        if !out.join(names::STUDY_PLAN).exists() {
            dir.discard_if_created();
        }
        return Err(e);
    }
    for (&mode, sp) in plan.contexts.iter().zip(mode_plans) {
        if !quiet {
            eprintln!("metarl: shard {shard}: agent.context={}", mode.as_str());
        }
        // The study's instruction, not the mode's slice's.
        super::train::train_shard(
            sp.clone(),
            &StudyPlan::mode_dir(out, mode),
            shard,
            threads,
            quiet,
        )
        .map_err(|e| {
            if e.exit_code() == 130 {
                Error::StudyInterrupted
            } else {
                e
            }
        })?;
    }
    if !quiet {
        eprintln!(
            "metarl: shard {shard} trained its seeds of every mode; `metarl study --aggregate {}` \
             evaluates the seeds finished so far and writes the report",
            out.display()
        );
    }
    Ok(())
}

/// `study --aggregate DIR`: evaluate every mode over the seeds that have finished (shards may
/// still be training the others) and write the report, naming the missing seeds.
fn aggregate_study(dir: &Path, args: &StudyArgs) -> Result<()> {
    if !dir.is_dir() {
        return Err(Error::Usage(format!(
            "--aggregate {}: no such directory",
            dir.display()
        )));
    }
    let plan = StudyPlan::load(dir)?.ok_or_else(|| {
        Error::Usage(format!(
            "--aggregate {}: not a study directory (no {})",
            dir.display(),
            names::STUDY_PLAN
        ))
    })?;
    if args.trials.is_some_and(|t| t != plan.trials) {
        return Err(Error::Usage(format!(
            "--trials: the study in {} plans {} trials; --aggregate evaluates with the plan's \
             (drop --trials)",
            dir.display(),
            plan.trials
        )));
    }
    let quiet = args.quiet || args.json;
    // No lock while evaluating (a shard starting meanwhile takes the study's lock to join);
    // the study's lock only to write its report.
    let study = evaluate(dir, &plan, plan.trials, quiet, true)?;
    let _lock = DirLock::acquire_within(dir, SHARED_FILES_WAIT)?;
    for m in study.modes.iter().filter(|m| !m.missing_seeds.is_empty()) {
        warn(&format!(
            "{}: mode {} aggregated over {} of its {} planned seeds (REPORT.md says which)",
            dir.display(),
            m.mode,
            m.training.n_seeds,
            m.n_planned_seeds
        ));
    }
    write_study(dir, &study, args)
}

/// Make `out` this plan's: a study with the same plan continues; one with another plan is
/// refused (naming the field) unless `force`, which clears it; a directory holding something
/// else named like a study's outputs is refused.
fn claim(out: &Path, plan: &StudyPlan, force: bool, quiet: bool) -> Result<()> {
    match StudyPlan::load(out)? {
        Some(old) => {
            let differs = old.first_difference(plan);
            if let (Some(field), false) = (&differs, force) {
                return Err(Error::Usage(format!(
                    "{} holds a study with another plan (`{field}` differs); rerun it with \
                     the same arguments to continue it, pass --force to replace it, or use \
                     another --out",
                    out.display()
                )));
            }
            if force {
                let removed = fsio::clear_study(out)?;
                if !quiet {
                    eprintln!(
                        "metarl: --force: removed {} file(s) and directories of the earlier study in {}",
                        removed.len(),
                        out.display()
                    );
                }
            }
            Ok(())
        }
        None => {
            let mut found: Vec<String> = names::STUDY_FILES
                .iter()
                .filter(|f| out.join(f).exists())
                .map(|f| format!("`{f}`"))
                .collect();
            found.extend(
                names::STUDY_MODES
                    .iter()
                    .filter(|m| out.join(m).exists())
                    .map(|m| format!("`{m}/`")),
            );
            if found.is_empty() {
                Ok(())
            } else {
                Err(Error::Usage(format!(
                    "{} has {} but no {} of metarl's; a study there would write over them. \
                     Move them or use another --out",
                    out.display(),
                    found.join(", "),
                    names::STUDY_PLAN
                )))
            }
        }
    }
}

/// Train (or continue) mode `mode`'s multi-seed run, exactly as `train --seeds` does; a
/// finished one is left as it is.
fn train_mode(
    out: &Path,
    mode: ContextKind,
    plan: &SeedsPlan,
    threads: usize,
    quiet: bool,
) -> Result<()> {
    let dir = StudyPlan::mode_dir(out, mode);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let _lock = DirLock::acquire(&dir)?;
    fsio::check_no_foreign_outputs(&dir)?;
    match SeedsPlan::load(&dir)? {
        Some(existing) if existing == *plan => {}
        Some(existing) => {
            let field =
                first_difference(&existing.config, &plan.config).unwrap_or_else(|| "seeds".into());
            return Err(Error::Usage(format!(
                "{}: its multi-seed plan differs from this study's (`{field}`); pass --force \
                 to retrain the study",
                dir.display()
            )));
        }
        None if dir.join(names::MODEL).exists() => {
            return Err(Error::Usage(format!(
                "{} holds a single-seed run, not this study's multi-seed run; pass --force to \
                 retrain the study",
                dir.display()
            )));
        }
        None => plan.save(&dir)?,
    }
    if super::train::already_finished(&dir)? {
        return Ok(());
    }
    fsio::remove_stray_temps(&dir)?;
    if !quiet {
        eprintln!(
            "metarl: training agent.context={} over {} seeds",
            mode.as_str(),
            plan.seeds.len()
        );
    }
    super::train::run_seeds(plan, &dir, threads, quiet)
}

/// Evaluate, ablate and sweep every mode, each into its directory; the study's numbers.
/// With `partial`, each mode over its finished seeds (the others recorded as missing);
/// otherwise every planned seed must have finished.
fn evaluate(
    out: &Path,
    plan: &StudyPlan,
    trials: usize,
    quiet: bool,
    partial: bool,
) -> Result<Study> {
    let run_args = RunArgs {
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
    let masses = super::eval::parse_range("--sweep-masspole", SWEEP_MASSPOLE)?;
    let lengths = super::eval::parse_range("--sweep-length", SWEEP_LENGTH)?;
    // Per mode: eval, ablation, then one sweep per seed.
    let steps = plan.contexts.len() * (2 + plan.seeds.len());
    let bar = progress_bar(steps as u64, quiet);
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
            .map(|run| settings(&run_args, &run.ck))
            .collect::<Result<Vec<_>>>()?;
        let rel = |name: &str| format!("{}/{name}", mode.as_str());
        let mut figures_out = Vec::new();

        bar.set_message(format!("{}: eval", mode.as_str()));
        let pick = |c: &Config| (c.variants(true, true), Vec::new());
        let sel = Selection {
            kind: "eval",
            contexts: &[ContextMode::Learned],
            pick: &pick,
        };
        let e = compute(&config, &runs, &all_settings, &sel)?;
        let written = write_outputs(&dir, &dir, &sel, &e, None, config.eval.threshold)?;
        push_figure(&mut figures_out, "eval", &written, &rel);
        bar.inc(1);

        bar.set_message(format!("{}: ablation", mode.as_str()));
        let a = if mode == ContextKind::None {
            None
        } else {
            let pick = |c: &Config| (c.variants(true, true), c.variants(true, true));
            let contexts = match config.agent.method {
                Method::Maml => &[ContextMode::Learned, ContextMode::Zero][..],
                Method::Context | Method::Rl2 => &ContextMode::ALL[..],
            };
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
        bar.inc(1);

        bar.set_message(format!("{}: sweep", mode.as_str()));
        let first = &runs[0];
        let sweep = if first.agent.adaptation.is_some() {
            warn(&format!(
                "{}: a MAML run is scored after adapting to each variant; not swept",
                dir.display()
            ));
            None
        } else {
            let sweeps = sweep_seeds(&config, &runs, &all_settings, &masses, &lengths, &|| {
                bar.inc(1)
            })?;
            let base = *config.base_params().cartpole();
            let seeds: Vec<(u64, u64)> = runs
                .iter()
                .zip(&all_settings)
                .map(|(r, s)| (r.seed, s.seed))
                .collect();
            write_sweep_over_seeds_csv(
                &dir.join(names::SWEEP_CSV),
                &dir,
                &seeds,
                trials,
                &sweeps,
                &base,
            )?;
            if let Some(mean) = eval::Sweep::mean_over(&sweeps) {
                super::eval::sweep_figure(
                    &dir.join(names::SWEEP_SVG),
                    &dir,
                    &format!("mean over {} seeds", sweeps.len()),
                    &mean,
                    &base,
                    &config.variants(true, true),
                    config.eval.threshold,
                )?;
                figures_out.push(Figure {
                    label: format!("sweep, mean over {} seeds", sweeps.len()),
                    path: rel(names::SWEEP_SVG),
                });
            }
            SweepStats::of(
                runs.iter().map(|r| r.seed).collect(),
                &sweeps,
                config.eval.threshold,
                base.force_mag,
            )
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
        evaluated.push((mode, e, a, sweep, figures_out, training, missing));
    }
    bar.finish_and_clear();
    let inputs: Vec<ModeInput> = evaluated
        .iter()
        .map(|(mode, e, a, sweep, figs, training, missing)| ModeInput {
            mode: mode.as_str(),
            dir: mode.as_str().into(),
            training: training.clone(),
            planned_seeds: plan.seeds.clone(),
            missing_seeds: missing.clone(),
            eval: &e.cells,
            ablation: a.as_ref().map_or(&[][..], |a| &a.cells),
            context_r2: if *mode == ContextKind::None {
                &[]
            } else {
                &e.summary.context_r2
            },
            sweep: sweep.clone(),
            figures: figs.clone(),
        })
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

/// Every seed's sweep, each written into its seed directory as `eval --run DIR/seed-N --sweep`
/// writes it.
fn sweep_seeds(
    config: &Config,
    runs: &[crate::run::seeds::SeedRun],
    all_settings: &[eval::EvalSettings],
    masses: &[f64],
    lengths: &[f64],
    on_seed: &dyn Fn(),
) -> Result<Vec<eval::Sweep>> {
    let base = *config.base_params().cartpole();
    let marks = config.variants(true, true);
    let mut sweeps = Vec::new();
    for (run, s) in runs.iter().zip(all_settings) {
        let sw = eval::sweep(&run.agent, &base, masses, lengths, s, || {})?;
        let _lock = DirLock::acquire(&run.dir)?;
        let info = EvalInfo {
            run: &run.dir,
            train_seed: run.seed,
            settings: s,
        };
        super::eval::write_sweep(
            &run.dir.join(names::SWEEP_CSV),
            &run.dir.join(names::SWEEP_SVG),
            &info,
            &sw,
            &base,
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
