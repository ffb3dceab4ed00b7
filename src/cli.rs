//! The command line: argument definitions (clap) and the three commands. `main.rs` only calls
//! [`run`] and turns its error into an exit code.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::agent::ActionMode;
use crate::checkpoint::{self, Checkpoint};
use crate::config::{Config, ParamOverrides, ResolvedVariant, Split};
use crate::error::{Error, Result};
use crate::evaluation::{self, ContextMode, EvalSettings, VariantResult};
use crate::figures;
use crate::report::{
    fixed, num, results_json, results_table, summary_table, t95, write_csv, write_results_csv,
    write_train_csv, Table,
};
use crate::train::{TrainSummary, Trainer, UpdateRecord};

#[derive(Debug, Parser)]
#[command(
    name = "metarl",
    version,
    about = "Context-based meta-RL: a policy that adapts zero-shot to CartPole variants with hidden dynamics",
    long_about = "Context-based meta-RL on CartPole.\n\n\
        Each episode starts with a 15-step probe rollout; an MLP encoder turns it into a context \
        vector z, and an MLP policy acts on concat(state, z). Encoder and policy are trained \
        jointly with REINFORCE, then evaluated zero-shot on unseen variants.\n\n\
        Typical use:\n  metarl train --config light-medium-heavy.json\n  metarl eval --unseen\n  metarl ablate"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Meta-train encoder and policy on a config's training variants.
    Train(TrainArgs),
    /// Zero-shot evaluation of a trained run (no gradient updates).
    Eval(EvalArgs),
    /// Replace the learned context by random, zero and mismatched ones, on the same trials.
    Ablate(AblateArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Config file; a bare name is looked up in configs/ (e.g. light-medium-heavy.json).
    #[arg(long, short, required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Seed of every random draw (default: the config's `seed`).
    #[arg(long, conflicts_with = "seeds")]
    pub seed: Option<u64>,
    /// Train several seeds in parallel, e.g. `0..10` (end exclusive) or `1,5,9`; each goes to
    /// OUT/seed-N and a table summarises them.
    #[arg(long, value_name = "A..B")]
    pub seeds: Option<String>,
    /// Worker threads for --seeds (default: the number of cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run directory (default: runs/<config name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing run directory's results.
    #[arg(long)]
    pub force: bool,
    /// Continue the run in DIR from its last checkpoint (same config and seed).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "seeds", "seed", "out"])]
    pub resume: Option<PathBuf>,
    /// No progress bar and no table; errors still go to stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run directory (default: the latest run, recorded in runs/latest).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Trials per variant (default: the config's eval.trials).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Seed of the evaluation trials (default: the run's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sample actions from the policy instead of taking the greedy one.
    #[arg(long)]
    pub sample: bool,
    /// Print the results as JSON on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Evaluate the config's unseen variants.
    #[arg(long)]
    pub unseen: bool,
    /// Evaluate the config's training variants.
    #[arg(long)]
    pub train: bool,
    /// An ad-hoc variant, e.g. `masspole=0.15,length=0.55` (repeatable; any CartPole parameter).
    #[arg(long = "variant", value_name = "KEY=VALUE,...")]
    pub variants: Vec<String>,
    /// Also evaluate a pole-mass × half-length grid (CSV + heatmap).
    #[arg(long)]
    pub sweep: bool,
    /// Sweep pole masses as `MIN:MAX:N` (log-spaced).
    #[arg(long, default_value = "0.01:3.0:12", value_name = "MIN:MAX:N")]
    pub sweep_masspole: String,
    /// Sweep half-lengths as `MIN:MAX:N` (log-spaced).
    #[arg(long, default_value = "0.05:3.0:12", value_name = "MIN:MAX:N")]
    pub sweep_length: String,
}

#[derive(Debug, Args)]
pub struct AblateArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Include the training variants (default: unseen variants only).
    #[arg(long)]
    pub train: bool,
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train(a) => train(a),
        Command::Eval(a) => eval(a),
        Command::Ablate(a) => ablate(a),
    }
}

/// Write to stdout; a closed pipe (`metarl eval | head`) ends quietly.
fn print(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        Err(e) => Err(Error::io("<stdout>", e)),
    }
}

fn progress_bar(len: u64, quiet: bool) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if quiet || !std::io::stdout().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar
}

/// Most seeds one `--seeds` may train.
const MAX_SEEDS: usize = 10_000;

/// `0..10` (end exclusive) or `1,5,9`.
fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = || {
        Error::Usage(format!(
            "--seeds {text}: expected A..B (end exclusive) or a list like 1,5,9"
        ))
    };
    let seeds: Vec<u64> = if let Some((a, b)) = text.split_once("..") {
        let a: u64 = a.trim().parse().map_err(|_| bad())?;
        let b: u64 = b.trim().parse().map_err(|_| bad())?;
        if b.saturating_sub(a) > MAX_SEEDS as u64 {
            return Err(Error::Usage(format!(
                "--seeds {text}: at most {MAX_SEEDS} seeds"
            )));
        }
        (a..b).collect()
    } else {
        text.split(',')
            .map(|p| p.trim().parse::<u64>().map_err(|_| bad()))
            .collect::<Result<_>>()?
    };
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    if seeds.is_empty() || unique.len() != seeds.len() || seeds.len() > MAX_SEEDS {
        return Err(bad());
    }
    Ok(seeds)
}

/// Check that `out` may receive a run; nothing is written here.
fn check_out(out: &Path, force: bool) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::Usage(format!(
            "--out {}: not a directory",
            out.display()
        )));
    }
    let taken = out.join(checkpoint::MODEL_FILE).exists() || out.join(MULTI_FILE).exists();
    if taken && !force {
        return Err(Error::Usage(format!(
            "{} already holds a run; pass --force to replace it or --out DIR for a new one",
            out.display()
        )));
    }
    Ok(())
}

/// Marks a directory of per-seed runs (`seed-N/`), with their summary.
const MULTI_FILE: &str = "seeds.csv";

fn train(args: TrainArgs) -> Result<()> {
    if let Some(dir) = &args.resume {
        return resume(dir, args.quiet);
    }
    let path = Config::resolve_path(args.config.as_deref().unwrap_or(Path::new("")));
    let config = Config::load(&path)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&config.name));
    if let Some(text) = &args.seeds {
        let seeds = parse_seeds(text)?;
        let threads = match args.threads {
            Some(0) => return Err(Error::Usage("--threads: must be at least 1".into())),
            Some(n) => n,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        check_out(&out, args.force)?;
        return train_seeds(&config, &seeds, threads, &out, args.force, args.quiet);
    }
    let seed = args.seed.unwrap_or(config.seed);
    check_out(&out, args.force)?;
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let trainer = Trainer::new(config, seed);
    let summary = train_into(trainer, &out, args.quiet).inspect_err(|_| {
        // A run that failed before its first checkpoint leaves no empty directory behind.
        let _ = std::fs::remove_dir(&out);
    })?;
    checkpoint::record_latest(&out)?;
    if !args.quiet {
        print(&summary_table(&out, seed, &summary))?;
    }
    Ok(())
}

fn resume(dir: &Path, quiet: bool) -> Result<()> {
    let ck = Checkpoint::load(dir)?;
    let bad = |message: String| Error::Checkpoint {
        path: dir.join(checkpoint::MODEL_FILE),
        message,
    };
    if ck.summary.is_some() {
        return Err(Error::Usage(format!(
            "{}: this run has finished; nothing to resume",
            dir.display()
        )));
    }
    let state = ck
        .state
        .clone()
        .ok_or_else(|| bad("no training state to resume from".into()))?;
    let agent = ck.agent().map_err(bad)?;
    let trainer = Trainer::resume(ck.config.clone(), ck.seed, agent, state).map_err(bad)?;
    let summary = train_into(trainer, dir, quiet)?;
    checkpoint::record_latest(dir)?;
    if !quiet {
        print(&summary_table(dir, ck.seed, &summary))?;
    }
    Ok(())
}

/// Run `trainer` to the end with periodic checkpoints, then write every output into `out`.
fn train_into(mut trainer: Trainer, out: &Path, quiet: bool) -> Result<TrainSummary> {
    let config = trainer.config.clone();
    let seed = trainer.seed;
    let names: Vec<String> = trainer.variants().iter().map(|v| v.name.clone()).collect();
    let bar = progress_bar(config.train.max_episodes as u64, quiet);
    let every = config.train.checkpoint_every;
    let result = trainer.run(&mut |t: &Trainer, rec: &UpdateRecord| {
        bar.set_position(rec.episodes as u64);
        let rets: Vec<String> = names
            .iter()
            .zip(&rec.returns)
            .map(|(n, r)| format!("{n} {r:.0}"))
            .collect();
        bar.set_message(format!(
            "episodes | {:.2}M env steps/s | {}",
            rec.env_steps as f64 / rec.wall_s.max(1e-9) / 1e6,
            rets.join("  ")
        ));
        if every > 0 && rec.update.is_multiple_of(every) {
            // Periodic checkpoint: a crash loses at most `checkpoint_every` updates.
            Checkpoint::of(t, None).save(out)?;
            write_train_csv(out, &config, seed, &names, t.history())?;
        }
        Ok(())
    });
    bar.finish_and_clear();
    let summary = result?;
    Checkpoint::of(&trainer, Some(summary.clone())).save(out)?;
    write_train_csv(out, &config, seed, &names, trainer.history())?;
    figures::training_curve(
        &out.join("training_curve.svg"),
        &config.name,
        seed,
        &names,
        trainer.history(),
    )?;
    Ok(summary)
}

/// Train every seed into `out/seed-N`, `threads` at a time, then tabulate.
fn train_seeds(
    config: &Config,
    seeds: &[u64],
    threads: usize,
    out: &Path,
    force: bool,
    quiet: bool,
) -> Result<()> {
    for &s in seeds {
        check_out(&out.join(format!("seed-{s}")), force)?;
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let bar = progress_bar(seeds.len() as u64, quiet);
    bar.set_message("seeds trained");
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Option<Result<TrainSummary>>>> =
        std::sync::Mutex::new((0..seeds.len()).map(|_| None).collect());
    let started = std::time::Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..threads.min(seeds.len()) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(&seed) = seeds.get(i) else { break };
                let dir = out.join(format!("seed-{seed}"));
                let r = std::fs::create_dir_all(&dir)
                    .map_err(|e| Error::io(&dir, e))
                    .and_then(|_| train_into(Trainer::new(config.clone(), seed), &dir, true));
                if let Ok(mut all) = results.lock() {
                    all[i] = Some(r);
                }
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let results = results
        .into_inner()
        .map_err(|_| Error::Usage("a training thread panicked".into()))?;
    let mut summaries = Vec::new();
    for (seed, r) in seeds.iter().zip(results) {
        match r {
            Some(Ok(s)) => summaries.push((*seed, s)),
            Some(Err(e)) => return Err(e),
            None => return Err(Error::Usage(format!("seed {seed} did not run"))),
        }
    }
    let names: Vec<String> = config
        .train_variants
        .iter()
        .map(|v| v.name.clone())
        .collect();
    let mut header: Vec<String> = [
        "config",
        "seed",
        "solved",
        "episodes",
        "env_steps",
        "wall_s",
        "eval_s",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(names.iter().map(|n| format!("greedy_{n}")));
    let mut table_header: Vec<String> = ["seed", "solved", "episodes", "env steps", "wall s"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    table_header.extend(names.iter().cloned());
    let th: Vec<&str> = table_header.iter().map(String::as_str).collect();
    let mut table = Table::new(&th);
    let mut rows = Vec::new();
    for (seed, s) in &summaries {
        let mut row = vec![
            config.name.clone(),
            seed.to_string(),
            s.solved.to_string(),
            s.episodes.to_string(),
            s.env_steps.to_string(),
            format!("{:.6}", s.wall_s),
            format!("{:.6}", s.eval_s),
        ];
        row.extend(s.final_eval.iter().map(|(_, m)| num(*m)));
        rows.push(row);
        let mut trow = vec![
            seed.to_string(),
            if s.solved { "yes" } else { "no" }.to_string(),
            s.episodes.to_string(),
            s.env_steps.to_string(),
            fixed(s.wall_s, 3),
        ];
        trow.extend(s.final_eval.iter().map(|(_, m)| fixed(*m, 1)));
        table.row(trow);
    }
    write_csv(&out.join(MULTI_FILE), &header, &rows)?;
    checkpoint::record_latest(out)?;
    if !quiet {
        let solved: Vec<&TrainSummary> = summaries
            .iter()
            .map(|(_, s)| s)
            .filter(|s| s.solved)
            .collect();
        let mut times: Vec<f64> = solved.iter().map(|s| s.wall_s).collect();
        times.sort_by(f64::total_cmp);
        let mut eps: Vec<f64> = solved.iter().map(|s| s.episodes as f64).collect();
        eps.sort_by(f64::total_cmp);
        let median = |v: &[f64]| match v.len() {
            0 => f64::NAN,
            n if n % 2 == 1 => v[n / 2],
            n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        };
        print(&format!(
            "{}
solved {}/{} seeds · median time to solve {:.3} s · median episodes {} · {} threads, {:.2} s wall in all
runs: {}/seed-N, summary {}
",
            table.render(),
            solved.len(),
            summaries.len(),
            median(&times),
            median(&eps),
            threads.min(seeds.len()),
            wall,
            out.display(),
            out.join(MULTI_FILE).display()
        ))?;
    }
    Ok(())
}

/// A loaded run: its directory and checkpoint.
struct LoadedRun {
    dir: PathBuf,
    ck: Checkpoint,
    agent: crate::agent::Agent,
}

fn load_run(run: Option<&Path>) -> Result<LoadedRun> {
    let dir = checkpoint::resolve_run(run)?;
    let ck = Checkpoint::load(&dir)?;
    let agent = ck.agent().map_err(|message| Error::Checkpoint {
        path: dir.join(checkpoint::MODEL_FILE),
        message,
    })?;
    Ok(LoadedRun { dir, ck, agent })
}

fn settings(args: &RunArgs, run: &LoadedRun) -> Result<EvalSettings> {
    let trials = args.trials.unwrap_or(run.ck.config.eval.trials);
    if trials == 0 || trials > crate::config::MAX_TRIALS {
        return Err(Error::Usage(format!(
            "--trials {trials}: must be between 1 and {}",
            crate::config::MAX_TRIALS
        )));
    }
    Ok(EvalSettings {
        trials,
        seed: args.seed.unwrap_or(run.ck.seed),
        mode: if args.sample {
            ActionMode::Sample
        } else {
            ActionMode::Greedy
        },
        probe_policy: run.ck.config.agent.probe_policy,
    })
}

/// `MIN:MAX:N` → N log-spaced values.
fn parse_range(flag: &str, text: &str) -> Result<Vec<f64>> {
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

fn eval(args: EvalArgs) -> Result<()> {
    if let Some(seed_dirs) = multi_seed_dirs(args.run.run.as_deref())? {
        if args.sweep || !args.variants.is_empty() {
            return Err(Error::Usage(
                "--sweep and --variant work on a single-seed run; pass --run DIR/seed-N".into(),
            ));
        }
        let (t, u) = match (args.train, args.unseen) {
            (false, false) => (true, true),
            tu => tu,
        };
        return eval_seeds(
            &seed_dirs,
            &args.run,
            "eval",
            &[ContextMode::Learned],
            &move |c: &Config| (c.variants(t, u), Vec::new()),
        );
    }
    let run = load_run(args.run.run.as_deref())?;
    let s = settings(&args.run, &run)?;
    let cfg = &run.ck.config;
    let base = cfg.base_params();
    let mut variants = Vec::new();
    let (want_train, want_unseen) = match (args.train, args.unseen, args.variants.is_empty()) {
        (false, false, true) => (true, true),
        (t, u, _) => (t, u),
    };
    variants.extend(cfg.variants(want_train, want_unseen));
    for (i, text) in args.variants.iter().enumerate() {
        let o = ParamOverrides::parse_assignments(text)
            .map_err(|e| Error::Usage(format!("--variant {text}: {e}")))?;
        let params = o.apply(&base);
        params
            .validate()
            .map_err(|e| Error::Usage(format!("--variant {text}: {e}")))?;
        let name = if text.trim().is_empty() {
            format!("custom-{i}")
        } else {
            text.trim().to_string()
        };
        variants.push(ResolvedVariant {
            name,
            split: Split::Custom,
            params,
        });
    }
    let sweep_axes = if args.sweep {
        Some((
            parse_range("--sweep-masspole", &args.sweep_masspole)?,
            parse_range("--sweep-length", &args.sweep_length)?,
        ))
    } else {
        None
    };
    let results = evaluation::evaluate(&run.agent, &variants, &[], &[ContextMode::Learned], &s)?;
    let train_vs = cfg.variants(true, false);
    let unseen_vs = cfg.variants(false, true);
    // One set of probes per variant feeds both the context-quality numbers and the PCA figure.
    let contexts = evaluation::collect_contexts(
        &run.agent,
        &[train_vs.clone(), unseen_vs.clone()].concat(),
        &s,
    )?;
    let quality = evaluation::context_quality(&contexts, &train_vs, &unseen_vs);
    write_results_csv(&run.dir.join("eval.csv"), &run.dir, &s, &results)?;
    figures::returns_per_variant(&run.dir.join("returns.svg"), &run.dir, s.seed, &results)?;
    let names: Vec<(String, Split)> = train_vs
        .iter()
        .chain(&unseen_vs)
        .map(|v| (v.name.clone(), v.split))
        .collect();
    figures::context_embedding(
        &run.dir.join("context_pca.svg"),
        &run.dir,
        s.seed,
        &names,
        &contexts,
    )?;

    let mut sweep_text = String::new();
    if let Some((masses, lengths)) = sweep_axes {
        let bar = progress_bar((masses.len() * lengths.len()) as u64, args.run.json);
        bar.set_message("sweep cells");
        let sw = evaluation::sweep(&run.agent, &base, &masses, &lengths, &s, || bar.inc(1))?;
        bar.finish_and_clear();
        let header: Vec<String> = ["run", "seed", "trials", "masspole", "length", "mean"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let mut rows = Vec::new();
        for (i, m) in sw.masspoles.iter().enumerate() {
            for (j, l) in sw.lengths.iter().enumerate() {
                rows.push(vec![
                    run.dir.display().to_string(),
                    s.seed.to_string(),
                    s.trials.to_string(),
                    num(*m),
                    num(*l),
                    num(sw.mean[i][j]),
                ]);
            }
        }
        write_csv(&run.dir.join("sweep.csv"), &header, &rows)?;
        let marks: Vec<ResolvedVariant> = train_vs.iter().chain(&unseen_vs).cloned().collect();
        figures::sweep_heatmap(&run.dir.join("sweep.svg"), &run.dir, s.seed, &sw, &marks)?;
        sweep_text = format!(
            "\nsweep: {} cells → {}, {}\n",
            rows.len(),
            run.dir.join("sweep.csv").display(),
            run.dir.join("sweep.svg").display()
        );
    }
    if args.run.json {
        let mut value = results_json(&run.dir, &s, &results);
        value["context_quality"] = serde_json::json!(quality);
        print(&format!("{value}\n"))
    } else {
        let q = &quality;
        print(&format!(
            "{}\ncontext quality (linear probe z → hidden parameter, fitted on training variants):\n  \
             R² masspole: train {:.3}, unseen {:.3}\n  R² length:   train {:.3}, unseen {:.3}\n  \
             between-variant share of z variance: {:.3} (mean |z| {:.3})\n\nwrote {} and figures in {}\n{}",
            results_table(&run.dir, &s, &results),
            q.r2_masspole_train,
            q.r2_masspole_unseen,
            q.r2_length_train,
            q.r2_length_unseen,
            q.between_variant_share,
            q.mean_z_norm,
            run.dir.join("eval.csv").display(),
            run.dir.display(),
            sweep_text
        ))
    }
}

fn ablate(args: AblateArgs) -> Result<()> {
    if let Some(seed_dirs) = multi_seed_dirs(args.run.run.as_deref())? {
        let train = args.train;
        return eval_seeds(
            &seed_dirs,
            &args.run,
            "ablation",
            &ContextMode::ALL,
            &move |c: &Config| (c.variants(train, true), c.variants(true, true)),
        );
    }
    let run = load_run(args.run.run.as_deref())?;
    let s = settings(&args.run, &run)?;
    let cfg = &run.ck.config;
    let variants = cfg.variants(args.train, true);
    if variants.is_empty() {
        return Err(Error::Usage(
            "the run's config has no unseen variants; pass --train to ablate on the training ones"
                .into(),
        ));
    }
    let donors = cfg.variants(true, true);
    let results = evaluation::evaluate(&run.agent, &variants, &donors, &ContextMode::ALL, &s)?;
    write_results_csv(&run.dir.join("ablation.csv"), &run.dir, &s, &results)?;
    figures::ablation_bars(&run.dir.join("ablation.svg"), &run.dir, s.seed, &results)?;
    if args.run.json {
        print(&format!("{}\n", results_json(&run.dir, &s, &results)))
    } else {
        print(&format!(
            "{}\nwrote {} and {}\n",
            results_table(&run.dir, &s, &results),
            run.dir.join("ablation.csv").display(),
            run.dir.join("ablation.svg").display()
        ))
    }
}

/// The `seed-N` run directories of a multi-seed run, or `None` for a single run.
fn multi_seed_dirs(run: Option<&Path>) -> Result<Option<(PathBuf, Vec<PathBuf>)>> {
    let dir = checkpoint::resolve_run(run)?;
    if dir.join(checkpoint::MODEL_FILE).exists() || !dir.join(MULTI_FILE).exists() {
        return Ok(None);
    }
    let entries = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut seeds: Vec<(u64, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let seed = name.strip_prefix("seed-")?.parse::<u64>().ok()?;
            Some((seed, e.path()))
        })
        .collect();
    seeds.sort();
    if seeds.is_empty() {
        return Err(Error::Usage(format!(
            "{}: no seed-N runs inside",
            dir.display()
        )));
    }
    Ok(Some((dir, seeds.into_iter().map(|(_, p)| p).collect())))
}

type VariantPick = dyn Fn(&Config) -> (Vec<ResolvedVariant>, Vec<ResolvedVariant>);

/// Evaluate every seed's run the same way and report mean ± 95% CI of the per-seed means.
fn eval_seeds(
    (base, dirs): &(PathBuf, Vec<PathBuf>),
    args: &RunArgs,
    what: &str,
    contexts: &[ContextMode],
    pick: &VariantPick,
) -> Result<()> {
    let mut per_seed: Vec<(u64, Vec<VariantResult>)> = Vec::new();
    let mut trials = 0;
    for dir in dirs {
        let run = load_run(Some(dir))?;
        let s = settings(args, &run)?;
        trials = s.trials;
        let (variants, donors) = pick(&run.ck.config);
        let results = evaluation::evaluate(&run.agent, &variants, &donors, contexts, &s)?;
        per_seed.push((run.ck.seed, results));
    }
    let first = &per_seed[0].1;
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    let mut table = Table::new(&[
        "variant",
        "split",
        "context",
        "mean ± 95% CI",
        "min",
        "max",
        "seeds",
    ]);
    let mut bars = Vec::new();
    for (i, r0) in first.iter().enumerate() {
        let means: Vec<f64> = per_seed
            .iter()
            .filter_map(|(_, rs)| rs.get(i).map(|r| r.mean))
            .collect();
        let n = means.len();
        let mean = means.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let ci = if n > 1 {
            t95(n - 1) * sd / (n as f64).sqrt()
        } else {
            f64::NAN
        };
        let lo = means.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = means.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        table.row(vec![
            r0.variant.clone(),
            r0.split.into(),
            r0.context.into(),
            format!("{mean:.1} ± {:.1}", if ci.is_finite() { ci } else { 0.0 }),
            fixed(lo, 1),
            fixed(hi, 1),
            n.to_string(),
        ]);
        rows.push(vec![
            base.display().to_string(),
            n.to_string(),
            trials.to_string(),
            r0.variant.clone(),
            r0.split.into(),
            r0.context.into(),
            num(r0.params.masspole),
            num(r0.params.length),
            num(mean),
            num(sd),
            num(ci),
            num(lo),
            num(hi),
        ]);
        json_rows.push(serde_json::json!({
            "variant": r0.variant, "split": r0.split, "params": r0.params, "context": r0.context,
            "mean": mean, "std": sd, "ci95": ci, "min": lo, "max": hi, "seed_means": means,
        }));
        bars.push(VariantResult {
            std: if ci.is_finite() { ci } else { 0.0 },
            mean,
            ..r0.clone()
        });
    }
    let header: Vec<String> = [
        "run", "seeds", "trials", "variant", "split", "context", "masspole", "length", "mean",
        "std", "ci95", "min", "max",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let csv_path = base.join(format!("{what}.csv"));
    write_csv(&csv_path, &header, &rows)?;
    let svg_path = base.join(format!("{what}.svg"));
    figures::seeds_bars(&svg_path, base, per_seed.len(), &bars, contexts.len() > 1)?;
    let seeds: Vec<u64> = per_seed.iter().map(|(s, _)| *s).collect();
    if args.json {
        let v = serde_json::json!({
            "run": base.display().to_string(), "seeds": seeds, "trials": trials,
            "results": json_rows,
        });
        print(&format!("{v}\n"))
    } else {
        print(&format!(
            "run {} · {} seeds · {} trials per seed and row · mean of per-seed means ± 95% CI (t)\n\n{}\nwrote {} and {}\n",
            base.display(),
            seeds.len(),
            trials,
            table.render(),
            csv_path.display(),
            svg_path.display()
        ))
    }
}
