//! The command line's definitions (clap). Parsing only: checks that need more than one flag or
//! a file live in the commands.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "metarl",
    version = crate::run::info::LONG_VERSION,
    about = "Context-based meta-RL: a policy that adapts zero-shot to CartPole variants with hidden dynamics",
    long_about = "Context-based meta-RL on CartPole, Pendulum, Acrobot and MountainCar with hidden physics, \
        and on VariBAD's grid navigation and PEARL's point robot with a hidden goal.\n\n\
        Each episode starts with a 15-step probe rollout; an encoder turns it into a context \
        vector z, and an MLP policy acts on the state and z (concatenated, or through FiLM). \
        Encoder and policy are trained jointly with REINFORCE (or PPO, or off-policy SAC: \
        train.algorithm), then \
        evaluated zero-shot on unseen variants. Baselines: RL², first-order MAML and FLAP \
        (agent.method), PEARL's off-policy wiring (agent.encoder pearl under SAC).\n\n\
        Typical use:\n  metarl train --config light-medium-heavy.json\n  metarl eval --unseen\n  metarl ablate\n  metarl study --config reversed.json --seeds 0..10\n\n\
        Exit codes: 0 ok, 1 a run failed (diverged, locked, I/O), 2 bad input, 130 interrupted."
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
    /// Adaptation curves: return as the context is built from more probes (`shots`), longer
    /// ones (`probe-steps`) or earlier episodes in the same task (`episodes`), no gradient
    /// update.
    Adapt(AdaptArgs),
    /// List the runs under a directory: config, seeds, mode, solved, episodes, worst unseen
    /// mean, status, age. Reads only; trains and evaluates nothing.
    Runs(RunsArgs),
    /// Print a shell completion script to stdout, e.g. `metarl completions bash`.
    Completions(CompletionsArgs),
    /// Print the man page (roff) to stdout, or write one page per command with --out.
    Man(ManArgs),
    /// The whole study: train every context mode over the seeds, evaluate, ablate and (on
    /// CartPole) sweep each, and write DIR/REPORT.md and DIR/study.json. Rerun it to continue it.
    Study(StudyArgs),
    /// Compare two runs (single or multi-seed) or two studies: per variant and split, A − B
    /// with a 95% CI (paired when the seeds and trials match, else Welch) and REPORT.md's
    /// verdict; across variants, rliable's IQM of normalised scores and P(A > B) with
    /// stratified-bootstrap CIs; and the config fields in which A and B differ. A run is
    /// evaluated now (nothing written); a study's numbers come from its study.json.
    Compare(CompareArgs),
    /// Step one environment from a given internal state through given actions and print every
    /// step as JSON, to check the simulators against Gymnasium. Trains nothing, writes nothing.
    ///
    /// Prints `{"steps": [{"obs": [...], "reward": r, "terminated": b, "truncated": b}, ...]}`
    /// on one line, one entry per action. Stepping goes on after termination and truncation,
    /// as Gymnasium's environment itself does. Example: `metarl simulate --env pendulum
    /// --param m=0.5 --state '[3.1, 0.0]' --actions '[2.0, -2.0, 0.5]'`.
    Simulate(SimulateArgs),
    /// The config reference (`config fields`) and a config file's effective settings
    /// (`config show FILE`). Reads only; writes nothing.
    Config(ConfigArgs),
}

#[derive(Debug, Args)]
pub struct ConfigArgs {
    #[command(subcommand)]
    pub command: ConfigCommand,
}

#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// List every config field: its path (as `--set` takes it), type, default and meaning.
    /// Generated from the code; docs/configs.md holds the same table.
    Fields(FieldsArgs),
    /// Print FILE's effective config as JSON, after any --set, with every default of its
    /// agent.method's fields filled in:
    /// what `metarl train` would record in model.json (which leaves out the fields marked †
    /// by `config fields` while they hold their defaults). Checked as `train` checks it.
    Show(ShowArgs),
}

#[derive(Debug, Args)]
pub struct FieldsArgs {
    /// Only the fields whose path or meaning contains PATTERN (ignoring case), e.g. `rl2`,
    /// `episodes`, `train.sac`.
    #[arg(value_name = "PATTERN")]
    pub pattern: Option<String>,
    /// Print a Markdown table (the one in docs/configs.md) instead of aligned text.
    #[arg(long, conflicts_with = "json")]
    pub markdown: bool,
    /// Print a JSON array of {path, type, default, meaning, omitted_at_default}.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// Config file (JSON); a bare name is also looked up in configs/, e.g. reversed.json.
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Override a config field (repeatable), as for `train --set`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// A run directory (single or multi-seed) or a study directory.
    #[arg(value_name = "A")]
    pub a: PathBuf,
    /// Another, compared with A (A − B).
    #[arg(value_name = "B")]
    pub b: PathBuf,
    /// Trials per variant and seed when evaluating a run, 1 to 100000 [default: a study's
    /// on the other side, else the run's eval.trials].
    #[arg(long, value_name = "N")]
    pub trials: Option<usize>,
    /// Print the comparison as JSON (flat `rows` and `aggregates` lists for
    /// `pandas.json_normalize`) instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The environment: cartpole, pendulum (Gymnasium's Pendulum-v1), acrobot (Acrobot-v1),
    /// mountain-car-continuous (MountainCarContinuous-v0), grid-navi (VariBAD's GridNavi) or
    /// point-robot (PEARL's sparse point robot).
    #[arg(long, value_name = "KIND")]
    pub env: String,
    /// Set a parameter, named as Gymnasium's attribute in lower case (`m=0.5`,
    /// `link_mass_2=1.5`, `power=0.001`, `max_steps=50`; repeatable; Pendulum's `torque_sign`
    /// is metarl's own). The others keep their
    /// defaults: Gymnasium's, and for cartpole metarl's (Gymnasium's physics, 200 steps).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,
    /// The internal state to start from, a JSON array in the order of Gymnasium's
    /// `env.unwrapped.state`: cartpole [x, x_dot, theta, theta_dot], pendulum [theta,
    /// theta_dot], acrobot [theta1, theta2, theta1_dot, theta2_dot], mountain-car-continuous
    /// [position, velocity] (rounded to float32, the dtype of Gymnasium's state after a step),
    /// grid-navi [x, y] (cells), point-robot [x, y].
    #[arg(long, value_name = "JSON")]
    pub state: String,
    /// One action per step, a JSON array or @FILE holding one: 0 or 1 for cartpole, 0, 1 or 2
    /// for acrobot (torque −1, 0, +1), 0 to 4 for grid-navi (stay, up, right, down, left), a
    /// number for pendulum (torque, N·m) and mountain-car-continuous (force), a pair [dx, dy]
    /// for point-robot; numbers out of range are clipped as in Gymnasium (and oyster).
    #[arg(long, value_name = "JSON|@FILE")]
    pub actions: String,
}

#[derive(Debug, Args)]
pub struct StudyArgs {
    /// Config file (JSON); a bare name is also looked up in configs/, e.g. reversed.json.
    #[arg(
        long,
        short,
        required_unless_present = "aggregate",
        value_name = "FILE"
    )]
    pub config: Option<PathBuf>,
    /// Training seeds of every mode: `A..B` (B excluded), a list `1,5,9`, or both (`0..3,7`).
    #[arg(long, required_unless_present = "aggregate", value_name = "A..B|LIST")]
    pub seeds: Option<String>,
    /// Train only the K-th of N slices of the seeds, K from 0 (Slurm: `--shard
    /// $SLURM_ARRAY_TASK_ID/N`), in every mode, into the shared --out;
    /// no evaluation. Then `study --aggregate DIR` writes the report.
    #[arg(long, value_name = "K/N", conflicts_with_all = ["aggregate", "force"])]
    pub shard: Option<String>,
    /// Evaluate the study in DIR as it stands (shards may still be training): every mode over
    /// its finished seeds, the others named in REPORT.md and study.json. Trains nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "seeds", "out", "contexts", "overrides", "force", "threads", "vary"])]
    pub aggregate: Option<PathBuf>,
    /// Study directory [default: runs/study-<config name>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Context modes to train and compare (values of agent.context), comma-separated
    /// [default: learned,none,oracle; for RL² and MAML, which have no agent.context, learned].
    #[arg(long, value_name = "MODE,...")]
    pub contexts: Option<String>,
    /// Worker threads for training the seeds, at least 1 [default: the number of cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Trials per variant and seed in every evaluation, 1 to 100000, and trials × shots ×
    /// probe steps at most 1,000,000 [default: eval.trials].
    #[arg(long, value_name = "N")]
    pub trials: Option<usize>,
    /// Override a config field for every mode (repeatable), as for `train --set`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
    /// Replace the study in --out (also one with a different plan): every file metarl wrote
    /// there is removed first; other files stay.
    #[arg(long)]
    pub force: bool,
    /// No progress bars and no report on stdout; errors and warnings still go to stderr.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print study.json on stdout instead of the report (the files are written either way).
    #[arg(long)]
    pub json: bool,
    /// Run the study once per value of a config field, e.g. `agent.encoder=flat,set,pearl,gru`:
    /// each value's study in DIR/PATH=VALUE/ (exactly `study … --set PATH=VALUE`), then
    /// DIR/REPORT.md and DIR/vary.json compare every value with the first. Every value is
    /// checked before anything is written [default DIR: runs/study-<config name>-<path>].
    #[arg(long, value_name = "PATH=V1,V2,...")]
    pub vary: Option<String>,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Config file (JSON); a bare name is also looked up in configs/, e.g. light-medium-heavy.json.
    #[arg(long, short, required_unless_present = "resume", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override a config field, e.g. `--set train.learning_rate=0.01 --set agent.conditioning=film`
    /// (repeatable; the value is JSON, or a string). Checked like the file; recorded in the run's
    /// resolved config. Every field: `metarl config fields`.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub overrides: Vec<String>,
    /// Seed of every random draw [default: the config's `seed`].
    #[arg(long, conflicts_with = "seeds")]
    pub seed: Option<u64>,
    /// Train several seeds in parallel: `A..B` (B excluded, e.g. 0..10), a list `1,5,9`, or
    /// both (`0..3,7`); at most 10000. Each goes to OUT/seed-N; OUT/seeds.csv summarises them.
    #[arg(long, value_name = "A..B|LIST")]
    pub seeds: Option<String>,
    /// Train only the K-th of N slices of the seeds (K from 0: `0/10` … `9/10`), round-robin
    /// over the list: positions K, K+N, K+2N, … For job arrays (Slurm:
    /// `--shard $SLURM_ARRAY_TASK_ID/N` with N written out, not $SLURM_ARRAY_TASK_COUNT, which a
    /// re-submitted single task sees as 1) or several processes: all
    /// shards of one --seeds write into the same --out safely. With --resume DIR, resumes only
    /// that slice.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Worker threads for --seeds or for resuming a multi-seed run, at least 1 [default: the
    /// number of cores].
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Run directory [default: runs/<config name>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Replace the run already in --out: every file metarl wrote there (and its seed-N/
    /// directories) is removed first; other files stay.
    #[arg(long)]
    pub force: bool,
    /// Continue the run in DIR from its last checkpoint: a single run, or every unfinished
    /// seed of a multi-seed run. A finished run is reported and left as it is.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "seeds", "seed", "out", "force", "overrides"])]
    pub resume: Option<PathBuf>,
    /// No progress bar and no tables; errors and warnings still go to stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run directory, single- or multi-seed [default: the latest run, recorded in runs/latest].
    #[arg(long, value_name = "DIR")]
    pub run: Option<PathBuf>,
    /// Trials per variant, 1 to 100000, and trials × shots × probe steps at most 1,000,000
    /// [default: the run's eval.trials].
    #[arg(long, value_name = "N")]
    pub trials: Option<usize>,
    /// Seed of the evaluation trials [default: the run's training seed; per seed for a
    /// multi-seed run].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sample actions from the policy instead of taking the greedy one.
    #[arg(long)]
    pub sample: bool,
    /// Build each trial's context from N probes, 1 to 64: joined into one set (set, PEARL) or
    /// sequence (GRU) of transitions, averaged over the N contexts for the flat MLP.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub shots: usize,
    /// Re-encode the learned context every K steps of each episode from the episode's own
    /// most recent probe_steps transitions (0: never; outputs named -reencodeK). Evaluation
    /// only; the ablated contexts stay fixed; `adapt episodes` takes none [default: the run's
    /// agent.reencode_every, 0; for `adapt episodes` 0].
    #[arg(long, value_name = "K")]
    pub reencode_every: Option<usize>,
    /// Print the results as JSON on stdout and write no files (unless --out is given too).
    #[arg(long)]
    pub json: bool,
    /// Write the CSV and SVG outputs into DIR instead of the run directory.
    #[arg(long, value_name = "DIR", conflicts_with = "no_write")]
    pub out: Option<PathBuf>,
    /// Write no files (for a read-only run directory).
    #[arg(long)]
    pub no_write: bool,
    /// No tables and no progress bars; errors and warnings still go to stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Evaluate the config's training variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub train: bool,
    /// Evaluate the config's unseen variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub unseen: bool,
    /// An ad-hoc variant, e.g. `masspole=0.15,length=0.55` or Pendulum's `m=0.3,l=0.6`
    /// (repeatable; any parameter of the run's env.kind, each at most once; on a multi-seed run
    /// every seed is evaluated on it). Alone unless --train or --unseen is given too.
    #[arg(long = "variant", value_name = "KEY=VALUE,...")]
    pub variants: Vec<String>,
    /// Also evaluate a pole-mass × half-length grid (sweep.csv + sweep.svg).
    #[arg(long)]
    pub sweep: bool,
    /// Pole masses of the sweep as `MIN:MAX:N`, log-spaced, 0 < MIN ≤ MAX, 1 ≤ N ≤ 200
    /// [default: 0.01:3.0:12].
    #[arg(long, value_name = "MIN:MAX:N", requires = "sweep")]
    pub sweep_masspole: Option<String>,
    /// Half-lengths of the sweep as `MIN:MAX:N`, log-spaced [default: 0.05:3.0:12].
    #[arg(long, value_name = "MIN:MAX:N", requires = "sweep")]
    pub sweep_length: Option<String>,
    /// The sweep cells' other parameters, e.g. `force_mag=-10` [default: the config's `env`].
    #[arg(long, value_name = "KEY=VALUE,...", requires = "sweep")]
    pub sweep_fixed: Option<String>,
    /// For a multi-seed run still training (shards, say): evaluate the seeds that have
    /// finished and name the others (not started, running, interrupted, diverged) in the
    /// output, the CSV and --json.
    #[arg(long)]
    pub aggregate: bool,
}

#[derive(Debug, Args)]
pub struct AblateArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// Ablate on the config's training variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub train: bool,
    /// Ablate on the config's unseen variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub unseen: bool,
    /// For a multi-seed run still training (shards, say): ablate the seeds that have finished
    /// and name the others (not started, running, interrupted, diverged) in the output, the
    /// CSV and --json.
    #[arg(long)]
    pub aggregate: bool,
}

/// What `metarl adapt` varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AdaptAxis {
    /// Probes per trial the context is built from (as `eval --shots N`).
    Shots,
    /// Transitions per probe, for encoders that read any number (set, pearl, gru); the flat
    /// MLP reads exactly its training length.
    ProbeSteps,
    /// Consecutive episodes in the same task, the context rebuilt before each from the probe
    /// and every episode before it (no gradient step): episode k's return. RL²'s GRU carries
    /// its state from episode to episode instead (what `train.episodes_per_task` trains).
    Episodes,
}

#[derive(Debug, Args)]
pub struct AdaptArgs {
    /// What to vary.
    #[arg(value_enum)]
    pub axis: AdaptAxis,
    /// The values, comma-separated, each at least 1 (at most 64 shots, 200 probe steps, 32
    /// episodes) [default: 1,2,4,8 shots; 1,3,5,15 probe steps; 1,2,3,4 episodes].
    #[arg(long, value_delimiter = ',', value_name = "N,...")]
    pub values: Vec<usize>,
    #[command(flatten)]
    pub run: RunArgs,
    /// On the config's training variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub train: bool,
    /// On the config's unseen variants (with neither --train nor --unseen: both).
    #[arg(long)]
    pub unseen: bool,
    /// `episodes` with a PEARL encoder: act with the posterior's mean, or with a sample of it
    /// drawn before every episode (PEARL's posterior sampling; its files are named
    /// `adapt-episodes-posterior-sample…`).
    #[arg(long, value_enum, default_value_t = PosteriorArg::Mean)]
    pub posterior: PosteriorArg,
}

/// `metarl adapt --posterior`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PosteriorArg {
    /// The posterior's mean (every encoder's z).
    Mean,
    /// A fresh sample before every episode.
    Sample,
}

/// What `metarl runs --sort` orders by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunsSort {
    /// The run directory's path.
    Path,
    /// Most recently active first.
    Age,
    /// Config name.
    Config,
    /// Fewest episodes to solve first (median over solved seeds); unsolved last.
    Episodes,
    /// Highest worst-unseen mean first; never evaluated last.
    Worst,
}

#[derive(Debug, Args)]
pub struct RunsArgs {
    /// Directory to search for runs (a run directory itself lists one row).
    #[arg(value_name = "DIR", default_value = "runs")]
    pub dir: PathBuf,
    /// Order of the rows (ties by path).
    #[arg(long, value_enum, default_value_t = RunsSort::Path)]
    pub sort: RunsSort,
    /// Print a JSON array (ages in seconds, times RFC 3339, null where unknown) instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

#[derive(Debug, Args)]
pub struct ManArgs {
    /// Write metarl.1 and one page per command (metarl-train.1, ...) into DIR instead of
    /// printing metarl.1.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}
