//! `eval` and `ablate` on a multi-seed run: every seed evaluated the same way, then each
//! (variant, context) cell summarised over seeds — rows paired by name, never by position.
//! With `--aggregate`, the seeds that have finished, and the others named.

use std::path::{Path, PathBuf};

use super::{
    check_stop, destination_within, report_written, settings, splits_of, tag as tag_of,
    write_failed, EvalOptions,
};
use crate::agent::ActionMode;
use crate::config::{Config, ResolvedVariant};
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode, VariantResult};
use crate::fsio::names;
use crate::report::figures::{self, Bar};
use crate::report::results::write_seeds_results_csv_with;
use crate::report::{
    r2_over_seeds, seeds_results_json, seeds_results_table, seeds_summary_text, splits_over_seeds,
    SeedsCell, SeedsInfo, SeedsSummary,
};
use crate::run::observe::Observer;
use crate::run::seeds::{aggregate, Aggregate, SeedRun, SeedStatus};
use crate::stats::OverSeeds;

/// `--aggregate DIR`: the multi-seed run as it stands, with at least one finished seed.
pub fn load_aggregate(dir: &Path) -> Result<Aggregate> {
    let agg = aggregate(dir)?.ok_or_else(|| {
        Error::Usage(format!(
            "--aggregate: {} is not a multi-seed run (no {}); evaluate a single run without \
             --aggregate",
            dir.display(),
            names::SEEDS_PLAN
        ))
    })?;
    if agg.runs.is_empty() {
        return Err(Error::Usage(format!(
            "--aggregate: no seed of {} has finished yet: {}",
            dir.display(),
            crate::run::seeds::describe_statuses(&agg.missing)
        )));
    }
    Ok(agg)
}

/// What an `--aggregate` evaluation covers: the plan's seeds and those left out.
#[derive(Clone, Copy)]
pub struct Coverage<'a> {
    pub planned: &'a [u64],
    pub missing: &'a [SeedStatus],
}

impl<'a> Coverage<'a> {
    pub fn of(agg: &'a Aggregate) -> Coverage<'a> {
        Coverage {
            planned: &agg.planned,
            missing: &agg.missing,
        }
    }

    /// The first line of the printed table.
    pub fn headline(&self, complete: usize) -> String {
        if self.missing.is_empty() {
            format!(
                "aggregate: all {} planned seeds finished\n",
                self.planned.len()
            )
        } else {
            format!(
                "aggregate: {complete} of {} planned seeds; missing {}\n",
                self.planned.len(),
                crate::run::seeds::describe_statuses(self.missing)
            )
        }
    }

    /// The CSV's extra columns: `planned_seeds` (`0;1;2`), `missing_seeds` (`2:running`).
    pub fn columns(&self) -> Vec<(&'static str, String)> {
        let planned: Vec<String> = self.planned.iter().map(u64::to_string).collect();
        let missing: Vec<String> = self
            .missing
            .iter()
            .map(|m| format!("{}:{}", m.seed, m.state.as_str()))
            .collect();
        vec![
            ("planned_seeds", planned.join(";")),
            ("missing_seeds", missing.join(";")),
        ]
    }
}

/// Training/unseen variants to evaluate, and donors for the mismatched context.
type VariantPick = dyn Fn(&Config) -> (Vec<ResolvedVariant>, Vec<ResolvedVariant>);

/// What a multi-seed evaluation covers.
pub struct Selection<'a> {
    /// `eval` or `ablation`: the outputs' names.
    pub kind: &'static str,
    pub contexts: &'a [ContextMode],
    pub pick: &'a VariantPick,
}

pub fn evaluate_seeds(
    dir: &Path,
    config: &Config,
    runs: &[SeedRun],
    args: &EvalOptions,
    sel: &Selection,
    coverage: Option<Coverage>,
    obs: &dyn Observer,
) -> Result<()> {
    let (variants, _) = (sel.pick)(config);
    if variants.is_empty() {
        return Err(Error::Usage(
            "the runs' config has no variants of that split".into(),
        ));
    }
    // Every seed's settings are checked before the output directory is made.
    let all_settings = runs
        .iter()
        .map(|run| settings(args, &run.ck, obs))
        .collect::<Result<Vec<_>>>()?;
    if let Some(c) = coverage.filter(|c| !c.missing.is_empty()) {
        // The table's first line says it too; JSON and --quiet have no table.
        if args.json || args.quiet {
            obs.warn(&format!(
                "{}: aggregating {} of {} planned seeds; missing {}",
                dir.display(),
                runs.len(),
                c.planned.len(),
                crate::run::seeds::describe_statuses(c.missing)
            ));
        }
    }
    // Shards hold the run's lock for moments while they update its shared files.
    let wait = match coverage {
        Some(_) => std::time::Duration::from_secs(10),
        None => std::time::Duration::ZERO,
    };
    let mut dest = destination_within(args, dir, wait)?;
    let writes = dest.is_some();
    if coverage.is_some() {
        // Checked, then let go while evaluating: a shard that ends meanwhile needs the lock
        // to close its session (the outputs are written atomically, under the lock again).
        dest = None;
    }
    let e = compute(config, runs, &all_settings, sel)?;
    check_stop(obs)?;
    if coverage.is_some() && writes {
        dest = destination_within(args, dir, wait)?;
    }
    let info = e.info(dir);
    if args.json {
        let mut value = seeds_results_json(&info, &e.cells, &e.summary);
        if let Some(c) = coverage {
            value["aggregate"] = serde_json::json!({
                "planned_seeds": c.planned,
                "complete_seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
                "missing_seeds": c.missing,
            });
        }
        obs.print(&format!("{value}\n"))?;
    } else if !args.quiet {
        let mut table = seeds_results_table(&info, &e.cells);
        if let Some(c) = coverage {
            table = format!("{}{table}", c.headline(runs.len()));
        }
        let all: Vec<&VariantResult> = e.per_seed.iter().flat_map(|(_, _, r)| r).collect();
        let budget = match sel.kind {
            "eval" => eval::adaptation::budget_note(&all, config.agent.probe_steps, e.tag.shots),
            _ => String::new(),
        };
        obs.print(&format!(
            "{table}\n{budget}{}",
            seeds_summary_text(&e.summary)
        ))?;
    }
    let Some(dest) = dest else {
        return Ok(());
    };
    let written = write_outputs(&dest, dir, sel, &e, coverage, config.eval.threshold)
        .map_err(write_failed)?;
    report_written(&written, args.quiet || args.json, obs)
}

/// A multi-seed evaluation's results: per seed, and summarised per (variant, context).
pub struct SeedsEvaluation {
    /// `(training seed, eval seed, results)` per seed.
    pub per_seed: Vec<(u64, u64, Vec<VariantResult>)>,
    pub cells: Vec<SeedsCell>,
    pub summary: SeedsSummary,
    pub variants: Vec<ResolvedVariant>,
    pub trials: usize,
    pub tag: names::Tag,
    pub mode: ActionMode,
}

impl SeedsEvaluation {
    pub fn info<'a>(&self, dir: &'a Path) -> SeedsInfo<'a> {
        SeedsInfo {
            run: dir,
            trials: self.trials,
            shots: self.tag.shots,
            reencode_every: self.tag.reencode_every,
            mode: self.mode,
        }
    }
}

/// Evaluate every seed of `runs` with its settings (`eval` also measures context quality),
/// then summarise over seeds.
pub fn compute(
    config: &Config,
    runs: &[SeedRun],
    all_settings: &[eval::EvalSettings],
    sel: &Selection,
) -> Result<SeedsEvaluation> {
    let (variants, donors) = (sel.pick)(config);
    if variants.is_empty() {
        return Err(Error::Usage(
            "the runs' config has no variants of that split".into(),
        ));
    }
    let mut per_seed: Vec<(u64, u64, Vec<VariantResult>)> = Vec::new();
    let mut trials = 0;
    let mut tag = names::Tag::PLAIN;
    let mut mode = ActionMode::Greedy;
    let mut qualities = Vec::new();
    for (run, &s) in runs.iter().zip(all_settings) {
        trials = s.trials;
        tag = tag_of(&s);
        mode = s.mode;
        let results = eval::evaluate(&run.agent, &variants, &donors, sel.contexts, &s)?;
        per_seed.push((run.seed, s.seed, results));
        if sel.kind == "eval" {
            let (train_vs, unseen_vs) =
                (config.variants(true, false), config.variants(false, true));
            let all = [train_vs.clone(), unseen_vs.clone()].concat();
            let contexts = eval::collect_contexts(&run.agent, &all, &s)?;
            let hidden = config.hidden_params();
            qualities.push(eval::context_quality(
                &contexts, &train_vs, &unseen_vs, &hidden,
            ));
        }
    }
    let cells = summarise(&per_seed, &variants, sel.contexts)?;
    let summary = SeedsSummary {
        worst: splits_over_seeds(&cells, cells.first().map_or("learned", |c| c.context)),
        context_r2: r2_over_seeds(&qualities),
    };
    Ok(SeedsEvaluation {
        per_seed,
        cells,
        summary,
        variants,
        trials,
        tag,
        mode,
    })
}

/// The evaluation's CSV and figure in `dest`; returns their paths. `coverage`: an
/// `--aggregate` evaluation's planned and missing seeds, in the CSV and the title.
pub fn write_outputs(
    dest: &Path,
    dir: &Path,
    sel: &Selection,
    e: &SeedsEvaluation,
    coverage: Option<Coverage>,
    threshold: f64,
) -> Result<Vec<PathBuf>> {
    let n_seeds = e.per_seed.len();
    let info = e.info(dir);
    let splits = splits_of(&e.variants);
    let sampled = e.mode == ActionMode::Sample;
    let tag = e.tag;
    let csv = dest.join(names::evaluation(sel.kind, &splits, sampled, tag, "csv"));
    let svg = dest.join(names::evaluation(sel.kind, &splits, sampled, tag, "svg"));
    let points: Vec<Vec<f64>> = e
        .cells
        .iter()
        .map(|c| c.per_seed.iter().map(|p| p.2).collect())
        .collect();
    let bars: Vec<Bar> = e
        .cells
        .iter()
        .zip(&points)
        .map(|(c, points)| Bar {
            variant: &c.variant,
            split: c.split,
            context: c.context,
            mean: c.over_seeds.mean,
            err: c.over_seeds.ci95.unwrap_or(f64::NAN),
            // What returns can be (a CI of the mean may pass the seeds' own range).
            range: e
                .variants
                .iter()
                .find(|v| v.name == c.variant)
                .map_or((0.0, f64::INFINITY), ResolvedVariant::return_range),
            points,
        })
        .collect();
    let extra = coverage.map(|c| c.columns()).unwrap_or_default();
    write_seeds_results_csv_with(&csv, &info, &e.cells, &extra)?;
    let mut what = format!("{} {}", sel.kind, splits.join("+"));
    if tag.shots > 1 {
        what.push_str(&format!(", {} shots", tag.shots));
    }
    if tag.reencode_every > 0 {
        what.push_str(&format!(", re-encoded every {}", tag.reencode_every));
    }
    if let Some(c) = coverage.filter(|c| !c.missing.is_empty()) {
        what.push_str(&format!(", {n_seeds} of {} planned seeds", c.planned.len()));
    }
    figures::seeds_bars(
        &svg,
        dir,
        n_seeds,
        &bars,
        sel.contexts.len() > 1,
        &what,
        threshold,
    )?;
    Ok(vec![csv, svg])
}

/// One cell per (variant, context), pairing each seed's result by name — never by position.
fn summarise(
    per_seed: &[(u64, u64, Vec<VariantResult>)],
    variants: &[ResolvedVariant],
    contexts: &[ContextMode],
) -> Result<Vec<SeedsCell>> {
    let mut cells = Vec::new();
    for v in variants {
        for &c in contexts {
            let mut values = Vec::new();
            let mut label = c.as_str();
            for (train_seed, eval_seed, results) in per_seed {
                // The agent's own context is labelled "none" or "oracle" for those agents.
                let r = results
                    .iter()
                    .find(|r| {
                        r.variant == v.name
                            && (r.context == c.as_str()
                                || (c == ContextMode::Learned
                                    && matches!(r.context, "none" | "oracle" | "adapted"))
                                || (c == ContextMode::Zero && r.context == eval::NO_ADAPTATION))
                    })
                    .ok_or_else(|| {
                        Error::Usage(format!(
                            "seed {train_seed} has no result for variant `{}`",
                            v.name
                        ))
                    })?;
                label = r.context;
                values.push((*train_seed, *eval_seed, r.mean));
            }
            let means: Vec<f64> = values.iter().map(|p| p.2).collect();
            let over_seeds =
                OverSeeds::of(&means).ok_or_else(|| Error::Usage("no seed to summarise".into()))?;
            cells.push(SeedsCell {
                variant: v.name.clone(),
                split: v.split.as_str(),
                context: label,
                params: v.params,
                per_seed: values,
                over_seeds,
            });
        }
    }
    Ok(cells)
}
