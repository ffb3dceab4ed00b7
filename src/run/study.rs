//! A study on disk: `DIR/study-plan.json` (what was asked: config, seeds, context modes,
//! `--set` overrides, trials; written before any training) and, per context mode, the
//! multi-seed run `DIR/<mode>/` that `train --seeds … --set agent.context=<mode>` writes.
//! Rerunning the same study continues it; a different plan is refused, naming the field.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{Config, ContextKind};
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
        let path = dir.join(names::STUDY_PLAN);
        let Some(text) = crate::fsio::read_if_present(&path)? else {
            return Ok(None);
        };
        let bad = |message: String| Error::Checkpoint {
            path: path.clone(),
            message,
        };
        let plan: StudyPlan = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if plan.format_version != STUDY_VERSION {
            return Err(bad(format!(
                "format version {}, this metarl reads {STUDY_VERSION}",
                plan.format_version
            )));
        }
        Ok(Some(plan))
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(names::STUDY_PLAN);
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| Error::io(&path, std::io::Error::other(e.to_string())))?;
        write_atomic(&path, json.as_bytes())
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

    /// The config of context mode `mode`: the study's with `agent.context` set, validated
    /// like `train --set agent.context=<mode>`.
    pub fn mode_config(&self, mode: ContextKind) -> Result<Config> {
        let mut config = self.config.clone();
        config.agent.context = mode;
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

/// `learned,none,oracle` → the modes, each once; the error names the bad one.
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
