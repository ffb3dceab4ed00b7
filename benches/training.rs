//! Training-side benchmarks, single thread. `cargo bench --bench training`.
//!
//! 1. forward passes per step; 2. one REINFORCE update per batch (rollout + learning step);
//! 3. end-to-end time-to-solve on `configs/light-medium-heavy.json` over 10 seeds;
//! 4. zero-shot eval + all ablations of a run; 5. update cost vs batch size and hidden width;
//! 6. update cost of the flat, set, PEARL and GRU encoders on `configs/reversed.json`'s settings
//!    (alone: `cargo bench --bench training -- encoders`).
//!
//! Alone, with a mode (`cargo bench --bench training -- --help` lists them, [`USAGE`]):
//! `figures`, `threads`, `update`, `solve-time`, `kernel`, `encoders`, `solve`.
//!
//! Each timing is the median of repeated measurements (the kernel's: the fastest), in this
//! thread's CPU time.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use metarl::agent::{ActionMode, Agent};
use metarl::config::{Config, EncoderKind};
use metarl::eval::{evaluate, ContextMode, EvalSettings};
use metarl::nn::Mat;
use metarl::rng::{derive, Purpose};
use metarl::rollout::EpisodeBatch;
use metarl::train::Trainer;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median seconds per call of `f` over `rounds` rounds of `reps` calls, in this thread's CPU
/// time ([`cpu_s`]).
fn time(rounds: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let samples = (0..rounds)
        .map(|_| {
            let t = cpu_s();
            for _ in 0..reps {
                f();
            }
            (cpu_s() - t) / reps as f64
        })
        .collect();
    median(samples)
}

/// The fastest of `rounds` rounds of `reps` calls, seconds per call in CPU time: for short
/// kernels, whose slower rounds measure the interruptions of a loaded machine.
fn best(rounds: usize, reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..rounds)
        .map(|_| {
            let t = cpu_s();
            for _ in 0..reps {
                f();
            }
            (cpu_s() - t) / reps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// Seconds of CPU time this thread has used (Linux `CLOCK_THREAD_CPUTIME_ID`): on a loaded
/// machine it leaves out the time other processes held the core, which wall time does not; on
/// a quiet one the two agree. Other systems: wall time.
fn cpu_s() -> f64 {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timespec {
            sec: i64,
            nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec { sec: 0, nsec: 0 };
        // SAFETY: a valid clock id and a valid pointer to a timespec.
        if unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.sec as f64 + ts.nsec as f64 * 1e-9;
        }
    }
    EPOCH.with(|e| e.elapsed().as_secs_f64())
}

thread_local! {
    static EPOCH: Instant = Instant::now();
}

fn config() -> Config {
    Config::load(Path::new("configs/light-medium-heavy.json")).expect("default config")
}

/// A trainer trained until solved (realistic episode lengths for the cost measurements).
fn solved(cfg: &Config, seed: u64) -> Trainer {
    let mut t = Trainer::new(cfg.clone(), seed);
    let s = t.run(&mut |_, _| Ok(())).expect("training runs");
    assert!(s.solved, "bench setup did not solve");
    t
}

/// CPU seconds and env steps per update from an already-trained agent, early-stopping off.
fn update_cost(cfg: &Config, agent: &Agent, batch: usize) -> (f64, f64) {
    let mut c = cfg.clone();
    c.train.episodes_per_update = batch;
    c.train.eval_gate = 1e9;
    c.train.max_episodes = usize::MAX;
    let mut t = Trainer::new(c, 1);
    t.agent = agent.clone();
    let mut samples = Vec::new();
    let mut steps = 0.0;
    for _ in 0..30 {
        let before = t.env_steps();
        let start = cpu_s();
        t.update().expect("update");
        samples.push(cpu_s() - start);
        steps += (t.env_steps() - before) as f64;
    }
    (median(samples), steps / 30.0)
}

/// The arguments of `update [EPISODES] [tanh-fma]`, checked: the config to time.
fn update_config(mut cfg: Config, args: &[String]) -> Config {
    let mut fma = false;
    for (i, a) in args.iter().enumerate() {
        match (i, a.as_str(), a.parse::<usize>()) {
            (_, "tanh-fma", _) if !fma => fma = true,
            (0, _, Ok(n)) => cfg.train.episodes_per_update = n,
            _ => usage_error(&format!(
                "update: unexpected `{a}` (EPISODES, then tanh-fma)"
            )),
        }
    }
    if let Err(e) = cfg.validate() {
        usage_error(&format!("update {}: {e}", cfg.train.episodes_per_update));
    }
    if fma {
        cfg.agent.activation = metarl::nn::Activation::TanhFma;
    }
    cfg
}

/// REINFORCE env steps/s at width 64 with `cfg`'s episodes per update, median and best of 20
/// rates (each a median of 30 updates).
fn update_rates(cfg: &Config) {
    let batch = cfg.train.episodes_per_update;
    let fma = cfg.agent.activation == metarl::nn::Activation::TanhFma;
    let agent = solved(cfg, 0).agent;
    let rates: Vec<f64> = (0..20)
        .map(|_| {
            let (u, st) = update_cost(cfg, &agent, batch);
            st / u / 1e6
        })
        .collect();
    let best = rates.iter().copied().fold(0.0, f64::max);
    println!(
        "REINFORCE width 64{}, {batch} episodes per update: {:.3} M env steps/s median, {best:.3} M best of 20 (each a median of 30 updates)",
        if fma { ", tanh-fma" } else { "" },
        median(rates)
    );
}

const USAGE: &str = "usage: cargo bench --bench training [-- MODE]
  (none)                        forward passes, one update, time to solve, eval + ablations,
                                update cost by batch and width, the encoders
  figures                       the performance goals' figures (under `taskset -c 1`; the
                                2-thread line needs two cores: see `threads`)
  threads                       the 2-thread ratio of `train --seeds 0..10` beside the
                                machine's own, 15 triples (without taskset)
  update [EPISODES] [tanh-fma]  REINFORCE env steps/s, median and best of 20 (EPISODES per
                                update, default 6 = light-medium-heavy's)
  solve-time                    median time to solve light-medium-heavy, three times
  kernel                        each matrix product's speed against the FMA peak; tanh
  encoders                      the update cost of the flat, set, PEARL and GRU encoders
  solve                         train seeds 0-9 five times (for `perf record`)";

fn usage_error(message: &str) -> ! {
    eprintln!("training bench: {message}\n{USAGE}");
    std::process::exit(2);
}

fn main() {
    // Cargo passes `--bench` to a bench without the standard harness.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mode = args.first().map(String::as_str);
    if matches!(mode, Some("-h" | "--help" | "help")) {
        println!("{USAGE}");
        return;
    }
    let known = [
        "figures",
        "threads",
        "update",
        "solve-time",
        "kernel",
        "encoders",
        "solve",
    ];
    if let Some(m) = mode {
        if !known.contains(&m) {
            usage_error(&format!("unknown mode `{m}`"));
        }
        if m != "update" && args.len() > 1 {
            usage_error(&format!(
                "`{m}` takes no arguments (got `{}`)",
                args[1..].join(" ")
            ));
        }
    }
    let mut cfg = config();
    if mode == Some("update") {
        cfg = update_config(cfg, &args[1..]);
    }
    if mode == Some("threads") {
        println!("# metarl training benchmarks: threads (wall time, both cores)\n");
        thread_ratio(15);
        return;
    }
    println!("# metarl training benchmarks (single thread, release)\n");
    match mode {
        Some("encoders") => return encoders(),
        Some("kernel") => return kernel(),
        Some("figures") => return figures(),
        Some("solve-time") => {
            for _ in 0..3 {
                let (wall, cpu, n) = solve_times(&cfg);
                println!("light-medium-heavy, seeds 0-9: median {wall:.4} s by the run's clock, {cpu:.4} s CPU, solved {n}/10");
            }
            return;
        }
        Some("solve") => {
            for _ in 0..5 {
                black_box(solve_times(&cfg));
            }
            return;
        }
        Some("update") => return update_rates(&cfg),
        _ => {}
    }

    // 1. Forward passes.
    let trained = solved(&cfg, 0);
    let agent = trained.agent.clone();
    let mut cache = agent.new_cache();
    let mut batch = EpisodeBatch::default();
    let vs = cfg.variants(true, false);
    batch
        .reset((0..6).map(|i| (vs[i % 3].params, derive(0, Purpose::Eval, 0, i as u64))))
        .expect("params");
    batch.collect_probes(&agent, cfg.agent.probe_policy, &mut cache);
    let enc = time(7, 2000, || {
        black_box(agent.encode(&batch.features, None, &mut cache.encoder));
    });
    let mut one = Mat::zeros(1, 4 + agent.latent_dim());
    let pol1 = time(7, 20000, || {
        black_box(agent.policy().forward(one.view(), &mut cache.policy));
    });
    one.set_rows(6);
    let pol6 = time(7, 5000, || {
        black_box(agent.policy().forward(one.view(), &mut cache.policy));
    });
    println!("| forward pass | µs |\n|---|---|");
    println!("| encoder, 6 probes (135→64→64→8) | {:.2} |", enc * 1e6);
    println!("| policy, 1 row (12→64→64→2) | {:.2} |", pol1 * 1e6);
    println!(
        "| policy, 6 rows in lockstep | {:.2} ({:.2} per row) |\n",
        pol6 * 1e6,
        pol6 * 1e6 / 6.0
    );

    // 2. One update per batch, and the rollout alone.
    let (upd, steps) = update_cost(&cfg, &agent, 6);
    let rollout = time(7, 20, || {
        batch
            .reset((0..6).map(|i| (vs[i % 3].params, derive(1, Purpose::Train, 0, i as u64))))
            .expect("params");
        batch.collect_probes(&agent, cfg.agent.probe_policy, &mut cache);
        batch.encode(&agent, &mut cache);
        black_box(batch.run(&agent, &mut cache, ActionMode::Sample, true));
    });
    println!("| REINFORCE update, 6 episodes of a solved policy | value |\n|---|---|");
    println!("| env steps per update (probes included) | {steps:.0} |");
    println!("| update incl. rollout | {:.2} ms |", upd * 1e3);
    println!(
        "| of which rollout (probes, encoder, lockstep episodes) | {:.2} ms |",
        rollout * 1e3
    );
    println!(
        "| env steps/s in training (no evaluation) | {:.2} M |\n",
        steps / upd / 1e6
    );

    // 3. Time to solve, 10 seeds.
    println!("| seed | solved | episodes | env steps | wall s | of which early-stop eval s | training env steps/s |");
    println!("|---|---|---|---|---|---|---|");
    let mut walls = Vec::new();
    let mut eps = Vec::new();
    let mut solved_n = 0;
    for seed in 0..10 {
        let mut t = Trainer::new(cfg.clone(), seed);
        let s = t.run(&mut |_, _| Ok(())).expect("training runs");
        let timing = t.timings();
        if s.solved {
            solved_n += 1;
            walls.push(timing.wall_s);
            eps.push(s.episodes as f64);
        }
        println!(
            "| {seed} | {} | {} | {} | {:.3} | {:.3} | {:.2} M |",
            s.solved,
            s.episodes,
            s.env_steps,
            timing.wall_s,
            timing.eval_s,
            s.env_steps as f64 / (timing.wall_s - timing.eval_s) / 1e6
        );
    }
    println!(
        "\nsolved {solved_n}/10 · median time to solve {:.3} s · median episodes {:.0}\n",
        median(walls),
        median(eps)
    );

    // 4. Eval + all ablations of a run.
    let settings = EvalSettings {
        trials: cfg.eval.trials,
        seed: 0,
        mode: ActionMode::Greedy,
        probe_policy: cfg.agent.probe_policy,
        shots: 1,
        reencode_every: 0,
        stop: None,
    };
    let all = cfg.variants(true, true);
    let unseen = cfg.variants(false, true);
    let study = time(5, 1, || {
        black_box(evaluate(&agent, &all, &[], &[ContextMode::Learned], &settings).expect("eval"));
        black_box(evaluate(&agent, &unseen, &all, &ContextMode::ALL, &settings).expect("ablate"));
    });
    println!(
        "eval (6 variants) + ablation (3 unseen × 4 contexts), 20 trials each: {:.1} ms\n",
        study * 1e3
    );

    // 5. Scaling.
    println!("| batch (episodes) | ms / update | env steps / update | µs / env step |\n|---|---|---|---|");
    for b in [3, 6, 12, 24, 48] {
        let (u, st) = update_cost(&cfg, &agent, b);
        println!("| {b} | {:.2} | {st:.0} | {:.2} |", u * 1e3, u / st * 1e6);
    }
    println!("\n| hidden width (both nets, 2 layers) | ms / update (6 episodes) | env steps / update | µs / env step |\n|---|---|---|---|");
    for w in [16, 32, 64, 128] {
        let mut c = cfg.clone();
        c.agent.encoder_hidden = vec![w, w];
        c.agent.policy_hidden = vec![w, w];
        let t = solved(&c, 0);
        let (u, st) = update_cost(&c, &t.agent, 6);
        println!("| {w} | {:.2} | {st:.0} | {:.2} |", u * 1e3, u / st * 1e6);
    }
    encoders();
}

/// Section 6, each encoder on `reversed.json`'s settings: an agent trained with it (seed 0),
/// then the cost of an update (12 episodes, warm-up and early stopping off) and of the
/// encoder's forward and backward pass on the 12 probes alone.
fn encoders() {
    let rev = Config::load(Path::new("configs/reversed.json")).expect("reversed config");
    println!("| encoder (reversed.json) | seed 0 solved (episodes) | ms / update (12 episodes) | env steps / update | µs / env step | encoder forward + backward, 12 probes, µs |");
    println!("|---|---|---|---|---|---|");
    for kind in [
        EncoderKind::Flat,
        EncoderKind::Set,
        EncoderKind::Pearl,
        EncoderKind::Gru,
    ] {
        let mut c = rev.clone();
        c.agent.encoder = kind;
        let mut t = Trainer::new(c.clone(), 0);
        let s = t.run(&mut |_, _| Ok(())).expect("training runs");
        c.train.context_warmup_updates = 0;
        c.train.context_warmup_steps = 0;
        let (u, st) = update_cost(&c, &t.agent, 12);
        let mut agent = t.agent.clone();
        let mut cache = agent.new_cache();
        let mut batch = EpisodeBatch::default();
        let vs = c.variants(true, false);
        batch
            .reset((0..12).map(|i| {
                (
                    vs[i % vs.len()].params,
                    derive(0, Purpose::Eval, 0, i as u64),
                )
            }))
            .expect("params");
        batch.collect_probes(&agent, c.agent.probe_policy, &mut cache);
        let dz = Mat::from_rows(12, agent.latent_dim(), vec![1.0; 12 * agent.latent_dim()]);
        let enc = time(7, 500, || {
            black_box(agent.encoder().expect("a learned context").forward(
                &batch.features,
                None,
                &mut cache.encoder,
            ));
            agent.encoder_mut().expect("a learned context").backward(
                &batch.features,
                &mut cache.encoder,
                &dz,
                None,
            );
        });
        println!(
            "| {kind:?} | {} ({}) | {:.2} | {st:.0} | {:.2} | {:.1} |",
            s.solved,
            s.episodes,
            u * 1e3,
            u / st * 1e6,
            enc * 1e6
        );
    }
}

/// The matrix products of one training step at width 64 (policy 12→64→64→2, 6 episodes in
/// lockstep, an update of ~1,270 rows), each timed alone: GFLOP/s (2 flops per multiply-add).
fn kernel() {
    use metarl::nn::gemm;
    let mut rng = 1u64;
    let mut mat = |r: usize, c: usize| {
        let data = (0..r * c)
            .map(|_| {
                rng = rng
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        Mat::from_rows(r, c, data)
    };
    let (peak, how) = fma_peak();
    println!(
        "SIMD level {}; one core's f64 FMA peak at it, measured ({how}): {peak:.1} GFLOP/s\n",
        metarl::nn::simd_level()
    );
    println!("| product (m×k×n) | operands | µs | GFLOP/s | of peak |\n|---|---|---|---|---|");
    let n_rows = 1267;
    let cases: [(&str, usize, usize, usize, u8); 14] = [
        ("evaluation layer 1 (60 episodes)", 60, 12, 64, 0),
        ("evaluation layer 2", 60, 64, 64, 0),
        ("evaluation head", 60, 64, 2, 0),
        ("rollout layer 1", 6, 12, 64, 0),
        ("rollout layer 2", 6, 64, 64, 0),
        ("rollout head", 6, 64, 2, 0),
        (
            "rollout layer 2, 5 rows (direct-loop arithmetic)",
            5,
            64,
            64,
            0,
        ),
        ("update layer 1", n_rows, 12, 64, 0),
        ("update layer 2", n_rows, 64, 64, 0),
        ("update dW layer 2 (xᵀ·dy)", 64, n_rows, 64, 1),
        ("update dW layer 1 (xᵀ·dy)", 12, n_rows, 64, 1),
        ("update dW head (xᵀ·dy)", 64, n_rows, 2, 1),
        ("update dx layer 2 (dy·Wᵀ)", n_rows, 64, 64, 2),
        ("update dx layer 1 (dy·Wᵀ)", n_rows, 64, 12, 2),
    ];
    for (what, m, k, n, kind) in cases {
        let mut c = Mat::zeros(m, n);
        let secs = match kind {
            0 => {
                let (a, b) = (mat(m, k), mat(k, n));
                best(21, (4_000_000 / (m * k * n)).max(1), || {
                    gemm(&mut c, a.view(), b.view(), 1.0)
                })
            }
            1 => {
                let (a, b) = (mat(k, m), mat(k, n));
                best(21, (4_000_000 / (m * k * n)).max(1), || {
                    gemm(&mut c, a.t(), b.view(), 1.0)
                })
            }
            _ => {
                let (a, b) = (mat(m, k), mat(n, k));
                best(21, (4_000_000 / (m * k * n)).max(1), || {
                    gemm(&mut c, a.view(), b.t(), 0.0)
                })
            }
        };
        black_box(&c);
        let operands = ["a·b", "aᵀ·b", "a·bᵀ"][kind as usize];
        let gflops = 2.0 * (m * k * n) as f64 / secs / 1e9;
        println!(
            "| {what} ({m}×{k}×{n}) | {operands} | {:.2} | {gflops:.1} | {:.0}% |",
            secs * 1e6,
            100.0 * gflops / peak
        );
    }
    // The default tanh and the opt-in `tanh-fma`, alternately on the same inputs (in [-0.5, 0.5]).
    println!("\n| element-wise | elements | ns per element |\n|---|---|---|");
    use metarl::nn::Activation;
    for (what, len) in [
        ("a rollout layer (6×64)", 384),
        ("an update layer (1267×64)", n_rows * 64),
    ] {
        let x = mat(1, len);
        let mut y = x.clone();
        for (name, act) in [
            ("tanh", Activation::Tanh),
            ("tanh-fma", Activation::TanhFma),
        ] {
            let secs = best(21, (2_000_000 / len).max(1), || {
                y.as_mut_slice().copy_from_slice(x.as_slice());
                act.forward(y.as_mut_slice());
            });
            black_box(&y);
            println!(
                "| {name}, {what} | {len} | {:.2} |",
                secs * 1e9 / len as f64
            );
        }
    }
}

/// Time to solve `config` for seeds 0–9, one at a time on this thread: (median wall s as the
/// run's clock has it, median CPU s, solved count).
fn solve_times(cfg: &Config) -> (f64, f64, usize) {
    let (mut walls, mut cpus, mut solved) = (Vec::new(), Vec::new(), 0);
    for seed in 0..10 {
        let mut t = Trainer::new(cfg.clone(), seed);
        let start = cpu_s();
        let s = t.run(&mut |_, _| Ok(())).expect("training runs");
        let cpu = cpu_s() - start;
        if s.solved {
            solved += 1;
            walls.push(t.timings().wall_s);
            cpus.push(cpu);
        }
    }
    (median(walls), median(cpus), solved)
}

/// `metarl train --seeds 0..10 --threads N` on `config`, wall seconds.
fn train_seeds_wall(config: &str, threads: usize) -> f64 {
    train_seeds_walls(config, threads, 1)
}

/// Wall seconds until `copies` processes of `metarl train --seeds 0..10 --threads T`, started
/// together into their own directories, have all finished.
fn train_seeds_walls(config: &str, threads: usize, copies: usize) -> f64 {
    let out = tempfile::tempdir().expect("temporary directory");
    let start = Instant::now();
    let config = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(config);
    let children: Vec<_> = (0..copies)
        .map(|i| {
            std::process::Command::new(env!("CARGO_BIN_EXE_metarl"))
                // In the temporary directory, so its runs/latest is not the user's.
                .current_dir(out.path())
                .args(["train", "--seeds", "0..10", "-q", "--threads"])
                .arg(threads.to_string())
                .arg("-c")
                .arg(&config)
                .arg("--out")
                .arg(out.path().join(format!("run-{i}")))
                .spawn()
                .expect("metarl runs")
        })
        .collect();
    // Every child is waited for before a failure is reported.
    let ok: Vec<bool> = children
        .into_iter()
        .map(|mut child| child.wait().is_ok_and(|s| s.success()))
        .collect();
    assert!(ok.iter().all(|&ok| ok), "metarl train --seeds failed");
    start.elapsed().as_secs_f64()
}

/// The 2-thread ratio of `train --seeds 0..10` beside what this machine gives the same work
/// as two separate processes: triples run back to back (1 thread; 2 threads; two 1-thread
/// processes at once), so each compares one phase of a host whose speed drifts by up to ~1.5×
/// between minutes. The machine's ratio, 2·(1 thread) / (two at once), is the most two
/// threads can give here: two processes share nothing but the cores, caches and disk.
fn thread_ratio(triples: usize) {
    let lmh = "light-medium-heavy.json";
    // Each triple starts with the next of the three, so drift within a triple favours none.
    let runs: Vec<[f64; 3]> = (0..triples)
        .map(|t| {
            let mut walls = [0.0; 3];
            for i in (0..3).map(|i| (i + t) % 3) {
                walls[i] = match i {
                    0 => train_seeds_wall(lmh, 1),
                    1 => train_seeds_wall(lmh, 2),
                    _ => train_seeds_walls(lmh, 1, 2),
                };
            }
            walls
        })
        .collect();
    let spread = |f: &dyn Fn(&[f64; 3]) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        (median(v.clone()), v[0], v[v.len() - 1])
    };
    let (tool, tool_lo, tool_hi) = spread(&|r| r[0] / r[1]);
    let (machine, machine_lo, machine_hi) = spread(&|r| 2.0 * r[0] / r[2]);
    let (share, share_lo, share_hi) = spread(&|r| (r[0] / r[1]) / (2.0 * r[0] / r[2]));
    let wall = |i: usize| median(runs.iter().map(|r| r[i]).collect());
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        println!(
            "(the next line needs two cores and this process may use one: run it without taskset)"
        );
    }
    println!(
        "| `train --seeds 0..10` (light-medium-heavy), 2 threads vs 1 | ≥ 1.8× | {tool:.2}× ({tool_lo:.2}–{tool_hi:.2}×); the machine, two 1-thread processes at once: {machine:.2}× ({machine_lo:.2}–{machine_hi:.2}×); the tool's share of the machine's: {:.0}% ({:.0}–{:.0}%) — medians of {triples} back-to-back triples; median walls: 1 thread {:.2} s, 2 threads {:.2} s, two processes {:.2} s |",
        100.0 * share,
        100.0 * share_lo,
        100.0 * share_hi,
        wall(0),
        wall(1),
        wall(2),
    );
}

/// Issue 15's figures (`cargo bench --bench training -- figures`). Per-update and time-to-solve
/// figures in CPU time of this thread (on a loaded machine wall time counts other processes'
/// turns on the core; on a quiet one the two agree), time to solve also in the run's own wall
/// clock; the thread ratio in wall time (it needs both cores free).
fn figures() {
    println!("| figure | goal | measured |\n|---|---|---|");
    let lmh = config();
    let agent = solved(&lmh, 0).agent;
    let (u, st) = update_cost(&lmh, &agent, 6);
    println!(
        "| env steps/s in training, width 64, REINFORCE (rollout + update, 6 episodes of a solved policy, {st:.0} steps) | ≥ 1 M | {:.2} M |",
        st / u / 1e6
    );
    {
        let mut fma = lmh.clone();
        fma.agent.activation = metarl::nn::Activation::TanhFma;
        let agent = solved(&fma, 0).agent;
        let (u, st) = update_cost(&fma, &agent, 6);
        println!(
            "| the same with `agent.activation = \"tanh-fma\"` (opt-in; {st:.0} steps) | ≥ 1 M | {:.2} M |",
            st / u / 1e6
        );
    }
    let mut ppo = lmh.clone();
    ppo.train.algorithm = metarl::config::AlgorithmKind::Ppo;
    let (u, st) = update_cost(&ppo, &agent, 6);
    println!(
        "| the same, PPO (its epochs and minibatches) | stated | {:.2} M |",
        st / u / 1e6
    );
    let rev = Config::load(Path::new("configs/reversed.json")).expect("reversed config");
    for kind in [EncoderKind::Set, EncoderKind::Gru] {
        let mut c = rev.clone();
        c.agent.encoder = kind;
        let mut t = Trainer::new(c.clone(), 0);
        t.run(&mut |_, _| Ok(())).expect("training runs");
        c.train.context_warmup_updates = 0;
        c.train.context_warmup_steps = 0;
        let (u, st) = update_cost(&c, &t.agent, 12);
        println!(
            "| the same, {kind:?} encoder on reversed.json's settings (12 episodes) | stated | {:.2} M |",
            st / u / 1e6
        );
    }
    let mut lmh_fma = lmh.clone();
    lmh_fma.agent.activation = metarl::nn::Activation::TanhFma;
    for (name, cfg, goal) in [
        ("light-medium-heavy.json", &lmh, "≤ 0.03 s"),
        (
            "light-medium-heavy.json with `agent.activation = \"tanh-fma\"`",
            &lmh_fma,
            "≤ 0.03 s",
        ),
        ("reversed.json", &rev, "≤ 0.3 s"),
    ] {
        let (wall, cpu, n) = solve_times(cfg);
        println!(
            "| median time to solve {name}, seeds 0–9 (solved {n}/10) | {goal} | {cpu:.3} s CPU ({wall:.3} s by the run's clock) |"
        );
    }
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        println!(
            "(the 2-thread line is left out: this process may use one core; run `-- threads` without taskset)"
        );
    } else {
        thread_ratio(7);
    }
}

/// GFLOP/s of a loop of nothing but independent f64 FMAs at the process's SIMD level (no
/// memory): what one core can do at most at that level, and how it was measured. AVX-512: 16
/// chains of 8 lanes; AVX2: 12 chains of 4 lanes (16 registers); portable: 8 chains of
/// `f64::mul_add`, which is libm's `fma` on baseline x86-64.
fn fma_peak() -> (f64, &'static str) {
    use metarl::nn::simd::{level, Level};
    let n: u64 = 10_000_000;
    match level() {
        #[cfg(target_arch = "x86_64")]
        Level::Avx512 => {
            #[target_feature(enable = "avx512f")]
            unsafe fn chains(n: u64) {
                // SAFETY (caller): AVX-512F. Only vector registers are written.
                unsafe {
                    std::arch::asm!(
                        "vxorpd zmm16, zmm16, zmm16",
                        "vxorpd zmm17, zmm17, zmm17",
                        "2:",
                        "vfmadd231pd zmm0, zmm16, zmm17",
                        "vfmadd231pd zmm1, zmm16, zmm17",
                        "vfmadd231pd zmm2, zmm16, zmm17",
                        "vfmadd231pd zmm3, zmm16, zmm17",
                        "vfmadd231pd zmm4, zmm16, zmm17",
                        "vfmadd231pd zmm5, zmm16, zmm17",
                        "vfmadd231pd zmm6, zmm16, zmm17",
                        "vfmadd231pd zmm7, zmm16, zmm17",
                        "vfmadd231pd zmm8, zmm16, zmm17",
                        "vfmadd231pd zmm9, zmm16, zmm17",
                        "vfmadd231pd zmm10, zmm16, zmm17",
                        "vfmadd231pd zmm11, zmm16, zmm17",
                        "vfmadd231pd zmm12, zmm16, zmm17",
                        "vfmadd231pd zmm13, zmm16, zmm17",
                        "vfmadd231pd zmm14, zmm16, zmm17",
                        "vfmadd231pd zmm15, zmm16, zmm17",
                        "dec {n}",
                        "jnz 2b",
                        n = inout(reg) n => _,
                        out("zmm0") _, out("zmm1") _, out("zmm2") _, out("zmm3") _,
                        out("zmm4") _, out("zmm5") _, out("zmm6") _, out("zmm7") _,
                        out("zmm8") _, out("zmm9") _, out("zmm10") _, out("zmm11") _,
                        out("zmm12") _, out("zmm13") _, out("zmm14") _, out("zmm15") _,
                        out("zmm16") _, out("zmm17") _,
                        options(nostack, nomem),
                    );
                }
            }
            // SAFETY: the level is one the CPU runs.
            let secs = best(5, 1, || unsafe { chains(n) });
            (
                (16 * 2 * 8 * n) as f64 / secs / 1e9,
                "16 independent 8-lane FMA chains",
            )
        }
        #[cfg(target_arch = "x86_64")]
        Level::Avx2 => {
            #[target_feature(enable = "avx2,fma")]
            unsafe fn chains(n: u64) {
                // SAFETY (caller): AVX2 and FMA. Only vector registers are written.
                unsafe {
                    std::arch::asm!(
                        "vxorpd ymm14, ymm14, ymm14",
                        "vxorpd ymm15, ymm15, ymm15",
                        "2:",
                        "vfmadd231pd ymm0, ymm14, ymm15",
                        "vfmadd231pd ymm1, ymm14, ymm15",
                        "vfmadd231pd ymm2, ymm14, ymm15",
                        "vfmadd231pd ymm3, ymm14, ymm15",
                        "vfmadd231pd ymm4, ymm14, ymm15",
                        "vfmadd231pd ymm5, ymm14, ymm15",
                        "vfmadd231pd ymm6, ymm14, ymm15",
                        "vfmadd231pd ymm7, ymm14, ymm15",
                        "vfmadd231pd ymm8, ymm14, ymm15",
                        "vfmadd231pd ymm9, ymm14, ymm15",
                        "vfmadd231pd ymm10, ymm14, ymm15",
                        "vfmadd231pd ymm11, ymm14, ymm15",
                        "dec {n}",
                        "jnz 2b",
                        n = inout(reg) n => _,
                        out("ymm0") _, out("ymm1") _, out("ymm2") _, out("ymm3") _,
                        out("ymm4") _, out("ymm5") _, out("ymm6") _, out("ymm7") _,
                        out("ymm8") _, out("ymm9") _, out("ymm10") _, out("ymm11") _,
                        out("ymm14") _, out("ymm15") _,
                        options(nostack, nomem),
                    );
                }
            }
            // SAFETY: the level is one the CPU runs.
            let secs = best(5, 1, || unsafe { chains(n) });
            (
                (12 * 2 * 4 * n) as f64 / secs / 1e9,
                "12 independent 4-lane FMA chains",
            )
        }
        _ => {
            let n = n / 10;
            let secs = best(5, 1, || {
                let mut acc = [0.0f64; 8];
                let (a, b) = black_box((1.0 + 1e-9, 1e-9));
                for _ in 0..n {
                    for x in &mut acc {
                        *x = x.mul_add(a, b);
                    }
                }
                black_box(acc);
            });
            (
                (8 * 2 * n) as f64 / secs / 1e9,
                "8 independent chains of f64::mul_add",
            )
        }
    }
}
