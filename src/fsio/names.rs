//! Every file name the tool writes into a run directory, in one place.

/// The checkpoint: byte-reproducible for a given config and seed.
pub const MODEL: &str = "model.json";
/// Provenance and timings of a run (everything in a run that is not reproducible).
pub const RUN_INFO: &str = "run.json";
pub const TRAIN_CSV: &str = "train.csv";
pub const TRAINING_CURVE: &str = "training_curve.svg";
/// A multi-seed run's training curve data (a single run's is `train.csv`).
pub const TRAINING_CURVE_CSV: &str = "training_curve.csv";
/// The plan of a multi-seed run: config and seeds, written before any seed trains.
pub const SEEDS_PLAN: &str = "seeds.json";
/// The summary of a finished multi-seed run.
pub const SEEDS_CSV: &str = "seeds.csv";
pub const CONTEXT_PCA: &str = "context_pca.svg";
/// The PCA figure's data: one row per probe.
pub const CONTEXT_PCA_CSV: &str = "context_pca.csv";
pub const SWEEP_CSV: &str = "sweep.csv";
pub const SWEEP_SVG: &str = "sweep.svg";
/// Held while a process writes the directory.
pub const LOCK: &str = ".lock";
/// A study (`metarl study`): its plan, written before any training.
pub const STUDY_PLAN: &str = "study-plan.json";
/// Every number of a study's report.
pub const STUDY_JSON: &str = "study.json";
/// A study's report, rendered from `study.json`'s data.
pub const STUDY_REPORT: &str = "REPORT.md";
/// The files a study writes at its top level (each context mode's multi-seed run goes in
/// a directory named after the mode, [`STUDY_MODES`]).
pub const STUDY_FILES: [&str; 3] = [STUDY_PLAN, STUDY_JSON, STUDY_REPORT];
/// `study --vary PATH=V1,V2,…`: its plan (the field, the values, the study's arguments),
/// written before any training; each value's study goes in `PATH=VALUE/`.
pub const VARY_PLAN: &str = "vary-plan.json";
/// Every number of the `--vary` comparison's report (`REPORT.md` beside it).
pub const VARY_JSON: &str = "vary.json";
/// The files `study --vary` writes at its top level.
pub const VARY_FILES: [&str; 3] = [VARY_PLAN, VARY_JSON, STUDY_REPORT];
/// The directories of a study's context modes (`agent.context` values).
pub const STUDY_MODES: [&str; 3] = ["learned", "none", "oracle"];
/// Names written by metarl 0.1's first layout, still cleared by `--force`.
pub const LEGACY: [&str; 5] = [
    "eval.csv",
    "returns.svg",
    "ablation.csv",
    "ablation.svg",
    "eval.svg",
];

/// The directory of seed `seed` inside a multi-seed run.
pub fn seed_dir(seed: u64) -> String {
    format!("seed-{seed}")
}

/// `seed-N` → `N`.
pub fn parse_seed_dir(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("seed-")?;
    (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// Which evaluation an output belongs to: `eval`, the point robot's `paths` (written by
/// `eval`), `ablation`, or an adaptation curve
/// (`metarl adapt shots|probe-steps|episodes`, and episodes with `--posterior sample`).
pub const KINDS: [&str; 7] = [
    "eval",
    "paths",
    "ablation",
    "adapt-shots",
    "adapt-probe-steps",
    "adapt-episodes",
    "adapt-episodes-posterior-sample",
];
/// Variant selections, in the order they appear in a name.
pub const SPLITS: [&str; 3] = ["train", "unseen", "custom"];

/// What makes an evaluation of the same variants and action mode another evaluation, named
/// apart: N-shot contexts and online re-encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tag {
    /// Probes per trial; above 1, `-shotsN`.
    pub shots: usize,
    /// Steps between re-encodings; above 0, `-reencodeK`.
    pub reencode_every: usize,
}

impl Tag {
    /// One probe, no re-encoding: the names without a suffix.
    pub const PLAIN: Tag = Tag {
        shots: 1,
        reencode_every: 0,
    };

    fn suffix(self) -> String {
        let mut s = String::new();
        if self.shots > 1 {
            s.push_str(&format!("-shots{}", self.shots));
        }
        if self.reencode_every > 0 {
            s.push_str(&format!("-reencode{}", self.reencode_every));
        }
        s
    }
}

/// `eval-train-unseen.csv`, `ablation-unseen-sampled.svg`, …: one file per evaluation kind,
/// variant selection and action mode, so one evaluation never replaces another.
/// `tag`'s suffix follows (`-shotsN`, `-reencodeK`: another evaluation).
pub fn evaluation(kind: &str, splits: &[&str], sampled: bool, tag: Tag, ext: &str) -> String {
    let mut name = kind.to_string();
    for s in SPLITS.iter().filter(|s| splits.contains(s)) {
        name.push('-');
        name.push_str(s);
    }
    if sampled {
        name.push_str("-sampled");
    }
    format!("{name}{}.{ext}", tag.suffix())
}

/// `sweep.csv`, `sweep-sampled-shots2.svg`, …: a sweep's files, named apart by action
/// mode as evaluations are (a sampled sweep never replaces the greedy one), then `tag`.
pub fn sweep(sampled: bool, tag: Tag, ext: &str) -> String {
    let stem = if sampled { "sweep-sampled" } else { "sweep" };
    format!("{stem}{}.{ext}", tag.suffix())
}

/// A study's sweep at other fixed parameters than its base's: `sweep-force_mag=-10.csv`
/// (`fixed` empty: `sweep.csv`).
pub fn sweep_slice(fixed: &[(&str, f64)], ext: &str) -> String {
    if fixed.is_empty() {
        return format!("sweep.{ext}");
    }
    let pairs: Vec<String> = fixed.iter().map(|(n, v)| format!("{n}={v}")).collect();
    format!("sweep-{}.{ext}", pairs.join(","))
}

/// Whether `name` is a [`sweep_slice`] name: `sweep-` then `PARAM=NUMBER` pairs.
fn is_sweep_slice(name: &str) -> bool {
    let Some((stem, ext)) = name.rsplit_once('.') else {
        return false;
    };
    let Some(pairs) = stem.strip_prefix("sweep-") else {
        return false;
    };
    ["csv", "svg"].contains(&ext)
        && pairs.split(',').all(|p| {
            p.split_once('=').is_some_and(|(n, v)| {
                crate::env::PARAMS.iter().any(|s| s.name == n) && v.parse::<f64>().is_ok()
            })
        })
}

/// `name` (a fixed output name) with `tag`'s suffix before its extension.
pub fn tagged(name: &str, tag: Tag) -> String {
    match name.rsplit_once('.') {
        Some((stem, ext)) => format!("{stem}{}.{ext}", tag.suffix()),
        None => name.to_string(),
    }
}

/// `name` without a tag's suffix (`-shotsN`, then `-reencodeK`) before its extension.
fn untagged(name: &str) -> std::borrow::Cow<'_, str> {
    let Some((stem, ext)) = name.rsplit_once('.') else {
        return name.into();
    };
    let strip = |stem: &'_ str, marker: &str| -> Option<usize> {
        let (base, n) = stem.rsplit_once(marker)?;
        (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())).then_some(base.len())
    };
    let mut base = stem;
    if let Some(len) = strip(base, "-reencode") {
        base = &base[..len];
    }
    if let Some(len) = strip(base, "-shots") {
        base = &base[..len];
    }
    if base.len() == stem.len() {
        name.into()
    } else {
        format!("{base}.{ext}").into()
    }
}

/// Whether `name` is a file this tool writes into a run directory.
pub fn is_output(name: &str) -> bool {
    let fixed = [
        MODEL,
        RUN_INFO,
        TRAIN_CSV,
        TRAINING_CURVE,
        TRAINING_CURVE_CSV,
        SEEDS_PLAN,
        SEEDS_CSV,
    ];
    if fixed.contains(&name) || LEGACY.contains(&name) || is_temp(name) || is_sweep_slice(name) {
        return true;
    }
    // Only evaluation outputs carry a tag (`-shotsN`, `-reencodeK`): a user's
    // `train-shots2.csv` is not ours.
    let name: &str = &untagged(name);
    let sweeps = [false, true].map(|s| ["csv", "svg"].map(|e| sweep(s, Tag::PLAIN, e)));
    if [CONTEXT_PCA, CONTEXT_PCA_CSV].contains(&name) || sweeps.iter().flatten().any(|n| n == name)
    {
        return true;
    }
    // Every evaluation name: 6 kinds × 7 non-empty selections × 2 modes × 2 extensions.
    (1u8..8).any(|mask| {
        let splits: Vec<&str> = (0..3)
            .filter(|b| mask & (1 << b) != 0)
            .map(|b| SPLITS[b])
            .collect();
        KINDS.iter().any(|k| {
            [false, true].iter().any(|&s| {
                ["csv", "svg"]
                    .iter()
                    .any(|e| evaluation(k, &splits, s, Tag::PLAIN, e) == name)
            })
        })
    })
}

/// A temporary file of [`super::write_atomic`]: `.NAME.tmp-PID`.
pub fn is_temp(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp-")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}
