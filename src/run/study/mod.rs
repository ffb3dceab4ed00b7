//! A study on disk: `DIR/study-plan.json` (what was asked: config, seeds, context modes,
//! `--set` overrides, trials; written before any training) and, per context mode, the
//! multi-seed run `DIR/<mode>/` that `train --seeds … --set agent.context=<mode>` writes.
//! Rerunning the same study continues it; a different plan is refused, naming the field.
//!
//! The command itself is [`study`] ([`command`]): train every mode, evaluate it ([`evaluate`]),
//! write the report; [`shard`] is `study --shard` and `study --aggregate`, [`vary`] is
//! `study --vary`.

mod command;
mod evaluate;
mod shard;
mod vary;

pub use command::study;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{method_fields, Config, ContextKind};
use crate::error::{Error, Result};
use crate::fsio::{names, write_atomic};
use crate::run::seeds::{first_value_difference, SeedsPlan};

/// Bumped when the plan's layout changes.
pub const STUDY_VERSION: u32 = 1;

/// `study-plan.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyPlan {
    pub format_version: u32,
    /// The config file as given on the command line.
    pub config_path: String,
    /// The config with the overrides applied and defaults filled in (before `agent.context`).
    pub config: Config,
    pub seeds: Vec<u64>,
    pub contexts: Vec<ContextKind>,
    /// `--set` overrides, in order.
    pub overrides: Vec<String>,
    /// Trials per variant and seed of every evaluation (`--trials`, else `eval.trials`).
    pub trials: usize,
}

impl StudyPlan {
    /// `DIR/study-plan.json`, or `None` when there is none.
    pub fn load(dir: &Path) -> Result<Option<StudyPlan>> {
        let mut plan = load_plan(dir, names::STUDY_PLAN, |p: &StudyPlan| p.format_version)?;
        // As its modes' checkpoints read their configs.
        if let Some(p) = plan.as_mut() {
            p.config.reset_inapplicable_weights();
        }
        Ok(plan)
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        save_plan(self, dir, names::STUDY_PLAN)
    }

    /// The first field where `other` differs from this plan (`config.train.learning_rate`,
    /// `seeds`, …), or `None` when they are the same plan.
    pub fn first_difference(&self, other: &StudyPlan) -> Option<String> {
        let (a, b) = (
            serde_json::to_value(self).ok()?,
            serde_json::to_value(other).ok()?,
        );
        // The fields a user sets first, then the config they produce, then its path.
        for key in [
            "overrides",
            "seeds",
            "contexts",
            "trials",
            "config",
            "config_path",
        ] {
            if let Some(d) = first_value_difference(&a[key], &b[key], key) {
                return Some(d);
            }
        }
        first_value_difference(&a, &b, "")
    }

    /// The config of context mode `mode`: the study's with `agent.context` set (and for the
    /// bounds, SAC's recent-context settings at their defaults: they read no transitions),
    /// validated as `train` validates a config.
    pub fn mode_config(&self, mode: ContextKind) -> Result<Config> {
        let mut config = self.config.clone();
        let method = config.agent.method;
        if method_fields::owners("agent", "context").is_some_and(|o| !o.contains(&method.as_str()))
            && mode != ContextKind::Learned
        {
            // RL², MAML and FLAP have no `agent.context`: their one mode is the method itself.
            return Err(Error::Usage(format!(
                "--contexts {}: agent.method \"{}\" has no agent.context, so its study has one \
                 mode, learned (leave --contexts out; the context-free bound is a study of the \
                 context method)",
                mode.as_str(),
                method.as_str()
            )));
        }
        config.agent.context = mode;
        if mode != ContextKind::Learned {
            // Recent contexts are what a learned encoder reads; the bounds read no transitions
            // (no encoder, or the parameters), so their replayed episodes keep the default.
            let sac = &mut config.train.sac;
            sac.context = crate::config::SacContext::Probe;
            sac.context_size = None;
            sac.context_buffer = crate::config::sac::DEFAULT_CONTEXT_BUFFER;
        }
        config.validate().map_err(|e| Error::Config {
            path: PathBuf::from(&self.config_path),
            message: format!("{e} (with agent.context={})", mode.as_str()),
        })?;
        Ok(config)
    }

    /// The multi-seed plan of context mode `mode`.
    pub fn seeds_plan(&self, mode: ContextKind) -> Result<SeedsPlan> {
        Ok(SeedsPlan::new(self.mode_config(mode)?, self.seeds.clone()))
    }

    /// Where mode `mode`'s multi-seed run goes.
    pub fn mode_dir(dir: &Path, mode: ContextKind) -> PathBuf {
        dir.join(mode.as_str())
    }
}

/// `study --vary PATH=V1,V2,…` on disk: `DIR/vary-plan.json` (written before any training)
/// and one study per value in `DIR/PATH=VALUE/`, each exactly the study `metarl study … --set
/// PATH=VALUE --out DIR/PATH=VALUE` writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VaryPlan {
    pub format_version: u32,
    /// The config field varied (`agent.encoder`).
    pub path: String,
    /// Its values, as given (the first is the reference the others are compared with).
    pub values: Vec<String>,
    /// Every value's study plan, in the order of `values`.
    pub studies: Vec<StudyPlan>,
}

impl VaryPlan {
    /// `DIR/vary-plan.json`, or `None` when there is none.
    pub fn load(dir: &Path) -> Result<Option<VaryPlan>> {
        let mut plan = load_plan(dir, names::VARY_PLAN, |p: &VaryPlan| p.format_version)?;
        for s in plan.iter_mut().flat_map(|p| p.studies.iter_mut()) {
            s.config.reset_inapplicable_weights();
        }
        Ok(plan)
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        save_plan(self, dir, names::VARY_PLAN)
    }

    /// Each value's study directory, relative to the vary directory: `PATH=VALUE`.
    pub fn dirs(&self) -> Vec<String> {
        self.values
            .iter()
            .map(|v| vary_dir(&self.path, v))
            .collect()
    }

    /// The first field where `other` differs (`path`, `values`, `studies[1].trials`, …).
    pub fn first_difference(&self, other: &VaryPlan) -> Option<String> {
        if self.path != other.path {
            return Some("path".into());
        }
        if self.values != other.values {
            return Some("values".into());
        }
        if self.studies.len() != other.studies.len() {
            return Some("studies".into());
        }
        self.studies
            .iter()
            .zip(&other.studies)
            .find_map(|(a, b)| a.first_difference(b))
    }
}

/// The directory of value `value` of field `path`: `agent.encoder=flat`.
pub fn vary_dir(path: &str, value: &str) -> String {
    format!("{path}={value}")
}

/// `PATH=V1,V2,…` → the path and its values, each once; the values must name directories
/// (no `/`, no leading `.`, no control characters) and there must be two at least. The error
/// quotes the flag and names what is wrong.
pub fn parse_vary(text: &str) -> Result<(String, Vec<String>)> {
    let bad = |what: String| Error::Usage(format!("--vary {text}: {what}"));
    let (path, values) = text
        .split_once('=')
        .ok_or_else(|| bad("expected PATH=V1,V2,…, e.g. agent.encoder=flat,set".into()))?;
    let path = path.trim();
    if path.is_empty() {
        return Err(bad("no field path before `=`".into()));
    }
    if path == "agent.context" {
        return Err(bad(
            "a study trains every context mode already: choose them with --contexts".into(),
        ));
    }
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).collect();
    if values.iter().any(String::is_empty) {
        return Err(bad("an empty value (two commas, or one at an end)".into()));
    }
    if values.len() < 2 {
        return Err(bad(
            "one value; a comparison needs two at least (`PATH=V1,V2`)".into(),
        ));
    }
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            return Err(bad(format!("`{v}` is listed twice")));
        }
        if v.starts_with('.') || v.contains(['/', '\\']) || v.chars().any(char::is_control) {
            return Err(bad(format!(
                "`{v}` cannot name its study's directory ({}): no `/`, `\\` or leading `.`",
                vary_dir(path, v)
            )));
        }
    }
    Ok((path.to_string(), values))
}

/// The run to evaluate when `dir` is a study or a `study --vary` directory, with the notice
/// that says which: a study's `learned` mode (else its first mode present, in the order
/// learned, none, oracle); a vary directory's first value's study, and its mode so. `None`
/// for any other directory.
pub fn mode_of(dir: &Path) -> Result<Option<(PathBuf, String)>> {
    if dir.join(names::MODEL).exists() {
        return Ok(None);
    }
    if let Some(vary) = VaryPlan::load(dir)? {
        let first = dir.join(&vary.dirs()[0]);
        let Some((mode_dir, _)) = mode_of(&first)? else {
            return Err(Error::Usage(format!(
                "{}: a `study --vary` directory whose first study ({}) has no mode trained yet",
                dir.display(),
                first.display()
            )));
        };
        return Ok(Some((
            mode_dir.clone(),
            format!(
                "{} is a `study --vary {}` directory; evaluating its first value's study's mode \
                 {} ({}). Pass --run DIR/<{}=VALUE>/<mode> for another",
                dir.display(),
                vary.path,
                mode_dir
                    .file_name()
                    .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
                mode_dir.display(),
                vary.path
            ),
        )));
    }
    if !dir.join(names::STUDY_PLAN).is_file() {
        return Ok(None);
    }
    let modes: Vec<&str> = names::STUDY_MODES
        .iter()
        .copied()
        .filter(|m| dir.join(m).join(names::SEEDS_PLAN).is_file())
        .collect();
    let Some(mode) = modes.first() else {
        return Err(Error::Usage(format!(
            "{}: a study with no mode trained yet (no {}/{}); run its `metarl study` command \
             to train it",
            dir.display(),
            names::STUDY_MODES.join("|"),
            names::SEEDS_PLAN
        )));
    };
    let chosen = dir.join(mode);
    Ok(Some((
        chosen.clone(),
        format!(
            "{} is a study; evaluating its mode {mode} ({}). Its modes: {}; pass --run {}/<mode> \
             for another",
            dir.display(),
            chosen.display(),
            modes.join(", "),
            dir.display()
        ),
    )))
}

/// `learned,none,oracle` → the modes, each once; the error names the bad one.
/// The modes of a study of the context method when `--contexts` is not given.
pub const DEFAULT_CONTEXTS: &str = "learned,none,oracle";

pub fn parse_contexts(text: &str) -> Result<Vec<ContextKind>> {
    let mut out = Vec::new();
    for name in text.split(',').map(str::trim) {
        let mode = match name {
            "learned" => ContextKind::Learned,
            "none" => ContextKind::None,
            "oracle" => ContextKind::Oracle,
            _ => {
                return Err(Error::Usage(format!(
                    "--contexts {text}: `{name}` is not a context mode; the modes are the values \
                     of agent.context: learned, none, oracle{}",
                    crate::config::suggestion(name, &names::STUDY_MODES)
                )))
            }
        };
        if out.contains(&mode) {
            return Err(Error::Usage(format!(
                "--contexts {text}: `{name}` is listed twice"
            )));
        }
        out.push(mode);
    }
    Ok(out)
}

/// `metarl study`: the flags, as the command line reads them.
#[derive(Debug, Clone, Default)]
pub struct StudyRequest {
    /// Config file (a bare name is looked up in configs/).
    pub config: Option<PathBuf>,
    /// Training seeds of every mode, `A..B` or a list.
    pub seeds: Option<String>,
    /// `K/N`: train this shard's slice in every mode, no evaluation.
    pub shard: Option<String>,
    /// Evaluate the study (or `--vary`) in this directory as it stands.
    pub aggregate: Option<PathBuf>,
    /// Study directory (default: runs/study-<config name>).
    pub out: Option<PathBuf>,
    /// Context modes, comma-separated (default: [`DEFAULT_CONTEXTS`], or `learned` for a
    /// method without `agent.context`).
    pub contexts: Option<String>,
    /// Worker threads for training the seeds.
    pub threads: Option<usize>,
    /// Trials per variant and seed (default: `eval.trials`).
    pub trials: Option<usize>,
    /// `--set PATH=VALUE` overrides for every mode.
    pub overrides: Vec<String>,
    /// Replace the study in `out`.
    pub force: bool,
    /// No progress and no report shown.
    pub quiet: bool,
    /// Show study.json instead of the report.
    pub json: bool,
    /// `PATH=V1,V2,…`: the study once per value.
    pub vary: Option<String>,
}

/// `DIR/NAME` read as a plan of this format version, or `None` when there is none.
fn load_plan<P: serde::de::DeserializeOwned>(
    dir: &Path,
    name: &str,
    version: impl Fn(&P) -> u32,
) -> Result<Option<P>> {
    let path = dir.join(name);
    let Some(text) = crate::fsio::read_if_present(&path)? else {
        return Ok(None);
    };
    let bad = |message: String| Error::Checkpoint {
        path: path.clone(),
        message,
    };
    let plan: P = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    if version(&plan) != STUDY_VERSION {
        return Err(bad(format!(
            "format version {}, this metarl reads {STUDY_VERSION}",
            version(&plan)
        )));
    }
    Ok(Some(plan))
}

fn save_plan(plan: &impl serde::Serialize, dir: &Path, name: &str) -> Result<()> {
    let path = dir.join(name);
    let json = serde_json::to_string_pretty(plan)
        .map_err(|e| Error::io(&path, std::io::Error::other(e.to_string())))?;
    write_atomic(&path, json.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contexts_parse_and_bad_names_are_named() {
        assert_eq!(
            parse_contexts("learned, oracle").unwrap(),
            vec![ContextKind::Learned, ContextKind::Oracle]
        );
        let e = parse_contexts("learned,orcale").unwrap_err().to_string();
        assert!(
            e.contains("`orcale` is not a context mode") && e.contains("oracle"),
            "{e}"
        );
        let e = parse_contexts("none,none").unwrap_err().to_string();
        assert!(e.contains("listed twice"), "{e}");
        assert!(parse_contexts("").is_err());
    }

    #[test]
    fn vary_values_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_vary("agent.encoder=flat, set,gru").unwrap(),
            (
                "agent.encoder".to_string(),
                vec!["flat".to_string(), "set".to_string(), "gru".to_string()]
            )
        );
        for (text, want) in [
            ("agent.encoder", "expected PATH=V1,V2"),
            ("=a,b", "no field path"),
            ("agent.encoder=flat", "one value"),
            ("agent.encoder=flat,,set", "an empty value"),
            ("agent.encoder=flat,flat", "`flat` is listed twice"),
            (
                "agent.encoder=flat,../x",
                "cannot name its study's directory",
            ),
            ("agent.context=learned,none", "--contexts"),
        ] {
            let e = parse_vary(text).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("--vary"), "{text}: {e}");
        }
    }

    #[test]
    fn a_study_given_as_a_run_evaluates_a_named_mode() {
        let tmp = tempfile::tempdir().unwrap();
        let study = tmp.path();
        std::fs::write(study.join(names::STUDY_PLAN), "{}").unwrap();
        for mode in ["none", "learned"] {
            std::fs::create_dir(study.join(mode)).unwrap();
            std::fs::write(study.join(mode).join(names::SEEDS_PLAN), "{}").unwrap();
        }
        let (dir, notice) = mode_of(study).unwrap().unwrap();
        assert_eq!(dir, study.join("learned"));
        assert!(
            notice.contains("is a study; evaluating its mode learned")
                && notice.contains("Its modes: learned, none"),
            "{notice}"
        );
        // One mode's run is a run.
        assert!(mode_of(&study.join("none")).unwrap().is_none());
    }

    /// PEARL-SAC's recent contexts are the learned mode's: the bounds' configs keep the
    /// default (they read no transitions) and so validate.
    #[test]
    fn the_bounds_of_a_recent_context_study_read_their_probes() {
        let config = Config::load(std::path::Path::new("configs/reversed-pearl-sac.json")).unwrap();
        let plan = StudyPlan {
            format_version: STUDY_VERSION,
            config_path: "c.json".into(),
            config,
            seeds: vec![0],
            contexts: vec![ContextKind::Learned, ContextKind::None, ContextKind::Oracle],
            overrides: vec![],
            trials: 2,
        };
        let recent = crate::config::SacContext::Recent;
        assert_eq!(
            plan.mode_config(ContextKind::Learned)
                .unwrap()
                .train
                .sac
                .context,
            recent
        );
        // With sizes set too, the bounds are exactly those of the probe-context study.
        let mut sized = plan.clone();
        sized.config.train.sac.context_size = Some(64);
        sized.config.train.sac.context_buffer = 1000;
        let mut probe = plan.clone();
        probe.config.train.sac.context = crate::config::SacContext::Probe;
        for mode in [ContextKind::None, ContextKind::Oracle] {
            let c = sized.mode_config(mode).unwrap();
            assert_eq!(c, probe.mode_config(mode).unwrap(), "{mode:?}");
            assert_eq!(c.train.sac.context, crate::config::SacContext::Probe);
        }
    }

    #[test]
    fn a_method_without_agent_context_has_one_study_mode() {
        for (method, refused) in [("rl2", true), ("maml", true), ("context", false)] {
            let config = Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.2}}}}],
                    "agent": {{"method": "{method}"}}}}"#
            ))
            .unwrap();
            let plan = StudyPlan {
                format_version: STUDY_VERSION,
                config_path: "c.json".into(),
                config,
                seeds: vec![0],
                contexts: vec![ContextKind::Learned, ContextKind::None],
                overrides: vec![],
                trials: 2,
            };
            assert!(plan.mode_config(ContextKind::Learned).is_ok(), "{method}");
            let none = plan.mode_config(ContextKind::None);
            assert_eq!(none.is_err(), refused, "{method}");
            if let Err(e) = none {
                assert!(e.to_string().contains("has no agent.context"), "{e}");
            }
        }
    }

    #[test]
    fn a_differing_plan_names_its_field() {
        let config =
            Config::from_json(r#"{"train_variants": [{"name": "a", "params": {}}]}"#).unwrap();
        let plan = StudyPlan {
            format_version: STUDY_VERSION,
            config_path: "c.json".into(),
            config,
            seeds: vec![0, 1],
            contexts: vec![ContextKind::Learned],
            overrides: vec![],
            trials: 20,
        };
        assert_eq!(plan.first_difference(&plan.clone()), None);
        let mut other = plan.clone();
        other.config.train.learning_rate = 0.1;
        assert_eq!(
            plan.first_difference(&other).as_deref(),
            Some("config.train.learning_rate")
        );
        let mut other = plan.clone();
        other.seeds = vec![0, 1, 2];
        assert_eq!(plan.first_difference(&other).as_deref(), Some("seeds"));
        let mut other = plan.clone();
        other.trials = 5;
        assert_eq!(plan.first_difference(&other).as_deref(), Some("trials"));
    }
}
