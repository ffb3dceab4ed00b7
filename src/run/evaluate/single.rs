//! `metarl eval` and `metarl ablate` of a run: a single run here, a multi-seed run handed to
//! [`super::seeds`] (its seeds evaluated alike, then summarised).

use std::path::{Path, PathBuf};

use super::{
    check_stop, destination, load_run, report_written, resolve_run, seeds, settings, splits,
    splits_of, tag, write_failed, EvalOptions,
};
use crate::agent::ActionMode;
use crate::config::{ParamOverrides, ResolvedVariant, Split};
use crate::error::{Error, Result};
use crate::eval::{self, ContextMode, ContextQuality, VariantResult};
use crate::fsio::names;
use crate::report::figures;
use crate::report::{
    results_json, results_table, write_context_csv, write_results_csv, write_sweep_csv, EvalInfo,
};
use crate::run::observe::Observer;
use crate::run::seeds::load_seeds;

/// `MIN:MAX:N` → N log-spaced values.
pub fn parse_range(flag: &str, text: &str) -> Result<Vec<f64>> {
    let bad = || {
        Error::Usage(format!(
            "{flag}: `{text}` is not MIN:MAX:N with 0 < MIN <= MAX, 1 <= N <= 200"
        ))
    };
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let lo: f64 = parts[0].trim().parse().map_err(|_| bad())?;
    let hi: f64 = parts[1].trim().parse().map_err(|_| bad())?;
    let n: usize = parts[2].trim().parse().map_err(|_| bad())?;
    if !(lo > 0.0 && hi >= lo && hi.is_finite() && (1..=200).contains(&n)) {
        return Err(bad());
    }
    if n == 1 {
        return Ok(vec![lo]);
    }
    let (a, b) = (lo.ln(), hi.ln());
    Ok((0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp())
        .collect())
}

/// `--variant` texts, parsed before anything is loaded so a typo fails fast.
fn parse_variants(texts: &[String]) -> Result<Vec<(String, ParamOverrides)>> {
    texts
        .iter()
        .map(|text| {
            ParamOverrides::parse_assignments(text)
                .map(|o| (text.trim().to_string(), o))
                .map_err(|e| Error::Usage(format!("--variant {text}: {e}")))
        })
        .collect()
}

/// The config's variants of the splits asked for, then the ad-hoc ones: those alone unless
/// `--train` or `--unseen` asks for more (with neither and no ad-hoc variant: both splits).
fn selected(
    cfg: &crate::config::Config,
    (train, unseen): (bool, bool),
    custom: &[ResolvedVariant],
) -> Vec<ResolvedVariant> {
    let (t, u) = if custom.is_empty() {
        splits(train, unseen)
    } else {
        (train, unseen)
    };
    let mut variants = cfg.variants(t, u);
    variants.extend(custom.iter().cloned());
    variants
}

fn custom_variants(
    parsed: &[(String, ParamOverrides)],
    base: &crate::env::EnvParams,
) -> Result<Vec<ResolvedVariant>> {
    parsed
        .iter()
        .map(|(name, o)| {
            o.check(base)
                .map_err(|e| Error::Usage(format!("--variant {name}: {e}")))?;
            let params = o.apply(base);
            Ok(ResolvedVariant::fixed(name.clone(), Split::Custom, params))
        })
        .collect()
}

fn quality_text(q: &ContextQuality) -> String {
    let r2 = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |v| format!("{v:.3}"));
    let mut out = format!(
        "context quality ({} probes per variant; linear probe z → hidden parameter, fitted on \
         training variants):\n",
        q.probes_per_variant
    );
    let width = q.fits.iter().map(|f| f.param.len()).fold(10, usize::max);
    for f in &q.fits {
        out.push_str(&format!(
            "  R² {:<width$} train (in-sample) {}, unseen {}\n",
            f.param,
            r2(f.r2_train_in_sample),
            r2(f.r2_unseen)
        ));
    }
    out.push_str(&format!(
        "  between-variant share of z variance: {} (mean |z| {:.3})\n",
        r2(q.between_variant_share),
        q.mean_z_norm
    ));
    if !q.posterior_sigma.is_empty() {
        let (ks, sigmas): (Vec<String>, Vec<String>) = q
            .posterior_sigma
            .iter()
            .map(|w| (w.transitions.to_string(), format!("{:.3}", w.mean_sigma)))
            .unzip();
        out.push_str(&format!(
            "  posterior σ (mean over probes and dims) after {} transitions: {}\n",
            ks.join(" / "),
            sigmas.join(" / ")
        ));
    }
    for n in &q.notes {
        out.push_str(&format!("  note: {n}\n"));
    }
    out
}

/// `metarl eval`: the run and the options every evaluation shares, then eval's own.
#[derive(Debug, Clone, Default)]
pub struct EvalRequest {
    pub run: EvalOptions,
    /// The training variants (with neither `train` nor `unseen`, both).
    pub train: bool,
    /// The unseen variants.
    pub unseen: bool,
    /// Ad-hoc variants, `masspole=0.15,length=0.55` each.
    pub variants: Vec<String>,
    /// Also a pole-mass × half-length grid.
    pub sweep: bool,
    /// The grid's axes, `MIN:MAX:N` (defaults `0.01:3.0:12`, `0.05:3.0:12`).
    pub sweep_masspole: Option<String>,
    pub sweep_length: Option<String>,
    /// The other parameters of the grid's cells, `force_mag=-10`.
    pub sweep_fixed: Option<String>,
    /// A multi-seed run as it stands: its finished seeds.
    pub aggregate: bool,
}

/// `metarl ablate`: the run and the shared options, the splits, `--aggregate`.
#[derive(Debug, Clone, Default)]
pub struct AblateRequest {
    pub run: EvalOptions,
    pub train: bool,
    pub unseen: bool,
    pub aggregate: bool,
}

/// Evaluate a run (single or multi-seed) zero-shot: show the results, then write them.
pub fn eval(args: &EvalRequest, obs: &dyn Observer) -> Result<()> {
    let parsed = parse_variants(&args.variants)?;
    let dir = resolve_run(args.run.run.as_deref(), obs)?;
    if args.aggregate {
        let agg = seeds::load_aggregate(&dir)?;
        let coverage = seeds::Coverage::of(&agg);
        return eval_seeds(
            args,
            &parsed,
            &dir,
            &agg.config,
            &agg.runs,
            Some(coverage),
            obs,
        );
    }
    if let Some((config, runs)) = load_seeds(&dir)? {
        return eval_seeds(args, &parsed, &dir, &config, &runs, None, obs);
    }
    let sweep_axes = sweep_axes(args)?;
    let run = load_run(&dir, obs)?;
    let s = settings(&args.run, &run.ck, obs)?;
    if sweep_axes.is_some() && run.agent.adaptation().is_some() {
        return Err(Error::Usage(
            "--sweep scores the policy as it is, and a MAML run's is scored after adapting to \
             each variant: sweep it by --variant instead"
                .into(),
        ));
    }
    let cfg = &run.ck.config;
    let custom = custom_variants(&parsed, &cfg.base_params())?;
    let variants = selected(cfg, (args.train, args.unseen), &custom);
    if variants.is_empty() {
        return Err(Error::Usage(
            "nothing to evaluate: the run's config has no variants of that split".into(),
        ));
    }
    let sweep_base = match &args.sweep_fixed {
        Some(text)
            if text.split(',').any(|kv| {
                matches!(
                    kv.split('=').next().map(str::trim),
                    Some("masspole" | "length")
                )
            }) =>
        {
            return Err(Error::Usage(format!(
                "--sweep-fixed {text}: masspole and length are the sweep's own axes \
                 (--sweep-masspole, --sweep-length); fix the other parameters here"
            )));
        }
        Some(text) => {
            let o = ParamOverrides::parse_assignments(text)
                .map_err(|e| Error::Usage(format!("--sweep-fixed {text}: {e}")))?;
            o.check(&cfg.base_params())
                .map_err(|e| Error::Usage(format!("--sweep-fixed {text}: {e}")))?;
            o.apply(&cfg.base_params())
        }
        None => cfg.base_params(),
    };
    if sweep_axes.is_some() && cfg.kind() != crate::env::EnvKind::CartPole {
        return Err(Error::Usage(format!(
            "--sweep: the sweep is over CartPole's pole mass and length, and this run's \
             env.kind is \"{}\"",
            cfg.kind().name()
        )));
    }
    let dest = destination(&args.run, &dir)?;
    let results = eval::evaluate(&run.agent, &variants, &[], &[ContextMode::Learned], &s)?;
    let (train_vs, unseen_vs) = (cfg.variants(true, false), cfg.variants(false, true));
    // One set of probes per variant feeds both the context-quality numbers and the PCA figure.
    let all_vs = [train_vs.clone(), unseen_vs.clone()].concat();
    let contexts = eval::collect_contexts(&run.agent, &all_vs, &s)?;
    let mut quality = eval::context_quality(&contexts, &train_vs, &unseen_vs, &cfg.hidden_params());
    quality.posterior_sigma = eval::posterior_widths(&run.agent, &all_vs, &s)?;
    if run.agent.context_free() {
        quality.notes.push(
            "this agent's z is 0 by construction (agent.context \"none\" or MAML): the numbers \
             above describe a constant, not a context"
                .into(),
        );
    }
    let sweep = match &sweep_axes {
        Some((masses, lengths)) => {
            let bar = obs.progress((masses.len() * lengths.len()) as u64, "sweep cells");
            let base = sweep_base;
            let sw = eval::sweep(&run.agent, base.cartpole(), masses, lengths, &s, || {
                bar.inc()
            })?;
            bar.finish();
            Some(sw)
        }
        None => None,
    };
    // The point robot's paths: trial 0 of every evaluated variant (the figure draws 12).
    let paths = match cfg.kind() {
        crate::env::EnvKind::PointRobot if dest.is_some() => {
            Some(eval::trial_paths(&run.agent, &variants, &s)?)
        }
        _ => None,
    };
    check_stop(obs)?;
    let info = EvalInfo {
        run: &dir,
        train_seed: run.ck.seed,
        settings: &s,
    };
    if args.run.json {
        let mut value = results_json(&info, &results);
        value["context_quality"] = serde_json::json!(quality);
        if let Some(sw) = &sweep {
            value["sweep"] = serde_json::json!(sw);
        }
        obs.print(&format!("{value}\n"))?;
    } else if !args.run.quiet {
        let table = results_table(&info, &results);
        let budget = eval::adaptation::budget_note(
            &results.iter().collect::<Vec<_>>(),
            run.agent.probe_steps(),
            s.shots,
        );
        obs.print(&format!("{table}\n{budget}{}", quality_text(&quality)))?;
    }
    let Some(dest) = dest else {
        return Ok(());
    };
    let splits = splits_of(&variants);
    let outputs = EvalOutputs {
        dest: &dest,
        info: &info,
        splits: &splits,
        results: &results,
        variants: &all_vs,
        contexts: &contexts,
        sweep: sweep.as_ref(),
        paths: paths.as_deref(),
        base: sweep_base,
        hidden: cfg.hidden_params(),
        threshold: cfg.eval.threshold,
    };
    let written = outputs.write().map_err(write_failed)?;
    report_written(&written, args.run.quiet || args.run.json, obs)
}

/// `eval` of a multi-seed run: the learned context, summarised over seeds.
fn eval_seeds(
    args: &EvalRequest,
    parsed: &[(String, ParamOverrides)],
    dir: &Path,
    config: &crate::config::Config,
    runs: &[crate::run::seeds::SeedRun],
    coverage: Option<seeds::Coverage>,
    obs: &dyn Observer,
) -> Result<()> {
    if args.sweep {
        return Err(Error::Usage(
            "--sweep works on a single-seed run; pass --run DIR/seed-N".into(),
        ));
    }
    let custom = custom_variants(parsed, &config.base_params())?;
    let asked = (args.train, args.unseen);
    let pick = move |c: &crate::config::Config| (selected(c, asked, &custom), Vec::new());
    let sel = seeds::Selection {
        kind: "eval",
        contexts: &[ContextMode::Learned],
        pick: &pick,
    };
    seeds::evaluate_seeds(dir, config, runs, &args.run, &sel, coverage, obs)
}

/// The sweep's grid from `--sweep-masspole` / `--sweep-length`, when `--sweep` is given.
fn sweep_axes(args: &EvalRequest) -> Result<Option<(Vec<f64>, Vec<f64>)>> {
    if !args.sweep {
        return Ok(None);
    }
    let masses = args.sweep_masspole.as_deref().unwrap_or("0.01:3.0:12");
    let lengths = args.sweep_length.as_deref().unwrap_or("0.05:3.0:12");
    Ok(Some((
        parse_range("--sweep-masspole", masses)?,
        parse_range("--sweep-length", lengths)?,
    )))
}

/// Everything `eval` writes, and where.
struct EvalOutputs<'a> {
    dest: &'a Path,
    info: &'a EvalInfo<'a>,
    splits: &'a [&'a str],
    results: &'a [VariantResult],
    /// The config's training and unseen variants (PCA and sweep marks).
    variants: &'a [ResolvedVariant],
    contexts: &'a [eval::Context],
    sweep: Option<&'a eval::Sweep>,
    /// The point robot's trial paths.
    paths: Option<&'a [eval::TrialPath]>,
    /// The parameters a sweep cell does not set.
    base: crate::env::EnvParams,
    /// The config's hidden parameters (a PCA panel each) and its solved threshold.
    hidden: Vec<crate::env::ParamRef>,
    threshold: f64,
}

impl EvalOutputs<'_> {
    /// Write every file; returns their paths.
    fn write(&self) -> Result<Vec<PathBuf>> {
        let s = self.info.settings;
        let run = self.info.run;
        let sampled = s.mode == ActionMode::Sample;
        let tag = tag(s);
        let csv = self
            .dest
            .join(names::evaluation("eval", self.splits, sampled, tag, "csv"));
        let svg = self
            .dest
            .join(names::evaluation("eval", self.splits, sampled, tag, "svg"));
        write_results_csv(&csv, self.info, self.results)?;
        figures::returns_per_variant(&svg, run, s.seed, self.results, self.threshold)?;
        let names_splits: Vec<(String, Split)> = self
            .variants
            .iter()
            .map(|v| (v.name.clone(), v.split))
            .collect();
        // The PCA is of the probes' contexts: re-encoding does not change it.
        let probes_only = names::Tag {
            reencode_every: 0,
            ..tag
        };
        let pca = self
            .dest
            .join(names::tagged(names::CONTEXT_PCA, probes_only));
        let pca_csv = self
            .dest
            .join(names::tagged(names::CONTEXT_PCA_CSV, probes_only));
        let zs: Vec<Vec<f64>> = self.contexts.iter().map(|c| c.z.clone()).collect();
        let pts = figures::pca_2d(&zs);
        write_context_csv(&pca_csv, self.info, &names_splits, self.contexts, &pts)?;
        let hidden = figures::varying_params(&self.hidden, self.contexts);
        figures::context_embedding(
            &pca,
            run,
            s.seed,
            &names_splits,
            self.contexts,
            &pts,
            &hidden,
        )?;
        let mut written = vec![csv, svg, pca_csv, pca];
        if let Some(paths) = self.paths {
            // One probe, no re-encoding, whatever the evaluation's tag: the paths do not
            // depend on it.
            let plain = names::Tag::PLAIN;
            let csv = self.dest.join(names::evaluation(
                "paths",
                self.splits,
                sampled,
                plain,
                "csv",
            ));
            let svg = self.dest.join(names::evaluation(
                "paths",
                self.splits,
                sampled,
                plain,
                "svg",
            ));
            crate::report::write_paths_csv(&csv, self.info, paths)?;
            figures::point_robot_paths(&svg, run, s.seed, paths)?;
            written.push(csv);
            written.push(svg);
        }
        if let Some(sw) = self.sweep {
            let csv = self.dest.join(names::sweep(sampled, tag, "csv"));
            let path = self.dest.join(names::sweep(sampled, tag, "svg"));
            write_sweep(
                &csv,
                &path,
                self.info,
                sw,
                self.base.cartpole(),
                self.variants,
                self.threshold,
            )?;
            written.push(csv);
            written.push(path);
        }
        Ok(written)
    }
}

/// A sweep's CSV and heatmap (the variants marked on it), as `eval --sweep` and `study` write
/// them.
pub fn write_sweep(
    csv: &Path,
    svg: &Path,
    info: &EvalInfo,
    sw: &eval::Sweep,
    base: &crate::env::CartPoleParams,
    marks: &[ResolvedVariant],
    threshold: f64,
) -> Result<()> {
    write_sweep_csv(csv, info, sw, base)?;
    let over = format!("eval seed {}", info.settings.seed);
    sweep_figure(svg, info.run, &over, sw, base, marks, threshold)
}

/// The heatmap of `sw` (a sweep, or the mean of several: `over` says which), titled with the
/// fixed parameter it was swept at.
pub fn sweep_figure(
    svg: &Path,
    run: &Path,
    over: &str,
    sw: &eval::Sweep,
    base: &crate::env::CartPoleParams,
    marks: &[ResolvedVariant],
    threshold: f64,
) -> Result<()> {
    let fixed = match base.force_mag {
        f if f < 0.0 => format!("force_mag {f}, reversed"),
        f => format!("force_mag {f}"),
    };
    figures::sweep_heatmap(svg, run, over, sw, marks, base, &fixed, threshold)
}

/// The context ablations of a run (single or multi-seed): show them, then write them.
pub fn ablate(args: &AblateRequest, obs: &dyn Observer) -> Result<()> {
    let dir = resolve_run(args.run.run.as_deref(), obs)?;
    let (t, u) = splits(args.train, args.unseen);
    // A context-free policy (agent.context "none", a field of the context methods only) gets
    // z = 0 under every ablation: its own row says it all.
    let context_free =
        |config: &crate::config::Config| config.agent.context == crate::config::ContextKind::None;
    let say_context_free = || {
        if !args.run.quiet {
            obs.warn(
                "agent.context is \"none\": z is 0 whatever the ablation, so random, zero and \
                 mismatched contexts would each repeat the policy's own row; one row per variant \
                 is evaluated and printed (`study` skips the ablation of this mode)",
            );
        }
    };
    // A multi-seed run: every seed's contexts ablated the same way.
    let ablate_seeds = |config: &crate::config::Config, runs: &[_], coverage| {
        let pick = move |c: &crate::config::Config| (c.variants(t, u), c.variants(true, true));
        let contexts = match config.agent.method {
            _ if context_free(config) => {
                say_context_free();
                &[ContextMode::Learned][..]
            }
            method => crate::eval::method_ablation_modes(method),
        };
        let sel = seeds::Selection {
            kind: "ablation",
            contexts,
            pick: &pick,
        };
        seeds::evaluate_seeds(&dir, config, runs, &args.run, &sel, coverage, obs)
    };
    if args.aggregate {
        let agg = seeds::load_aggregate(&dir)?;
        return ablate_seeds(&agg.config, &agg.runs, Some(seeds::Coverage::of(&agg)));
    }
    if let Some((config, runs)) = load_seeds(&dir)? {
        return ablate_seeds(&config, &runs, None);
    }
    let run = load_run(&dir, obs)?;
    let s = settings(&args.run, &run.ck, obs)?;
    let cfg = &run.ck.config;
    let variants = cfg.variants(t, u);
    if variants.is_empty() {
        return Err(Error::Usage(
            "the run's config has no unseen variants; ablate the training ones with --train".into(),
        ));
    }
    let modes = if context_free(cfg) {
        say_context_free();
        &[ContextMode::Learned][..]
    } else {
        eval::ablation_modes(&run.agent)
    };
    let dest = destination(&args.run, &dir)?;
    let donors = cfg.variants(true, true);
    let results = eval::evaluate(&run.agent, &variants, &donors, modes, &s)?;
    check_stop(obs)?;
    let info = EvalInfo {
        run: &dir,
        train_seed: run.ck.seed,
        settings: &s,
    };
    if args.run.json {
        obs.print(&format!("{}\n", results_json(&info, &results)))?;
    } else if !args.run.quiet {
        obs.print(&results_table(&info, &results))?;
    }
    let Some(dest) = dest else {
        return Ok(());
    };
    let sel = splits_of(&variants);
    let sampled = s.mode == ActionMode::Sample;
    let csv = dest.join(names::evaluation("ablation", &sel, sampled, tag(&s), "csv"));
    let svg = dest.join(names::evaluation("ablation", &sel, sampled, tag(&s), "svg"));
    (|| {
        write_results_csv(&csv, &info, &results)?;
        figures::ablation_bars(&svg, &dir, s.seed, &results, cfg.eval.threshold)
    })()
    .map_err(write_failed)?;
    report_written(&[csv, svg], args.run.quiet || args.run.json, obs)
}
