//! `seeds.json`, a multi-seed run's plan (config and seeds, written before any seed trains),
//! and how a seed's checkpoint is held against it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::text::seeds_text;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::fsio::{names, write_atomic};
use crate::run::Checkpoint;

/// Bumped when the plan's layout changes.
pub const PLAN_VERSION: u32 = 1;

/// `seeds.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeedsPlan {
    pub format_version: u32,
    pub config: Config,
    pub seeds: Vec<u64>,
}

impl SeedsPlan {
    pub fn new(config: Config, seeds: Vec<u64>) -> SeedsPlan {
        SeedsPlan {
            format_version: PLAN_VERSION,
            config,
            seeds,
        }
    }

    /// `DIR/seeds.json`, or `None` when `dir` is not a multi-seed run of this layout.
    pub fn load(dir: &Path) -> Result<Option<SeedsPlan>> {
        let path = dir.join(names::SEEDS_PLAN);
        let Some(text) = crate::fsio::read_if_present(&path)? else {
            return Ok(None);
        };
        let bad = |message: String| Error::Checkpoint {
            path: path.clone(),
            message,
        };
        let mut plan: SeedsPlan = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        plan.read_as_its_seeds_ran(dir);
        if plan.format_version != PLAN_VERSION {
            return Err(bad(format!(
                "format version {}, this metarl reads {PLAN_VERSION}",
                plan.format_version
            )));
        }
        plan.config
            .validate()
            .map_err(|e| bad(format!("stored config: {e}")))?;
        Ok(Some(plan))
    }

    /// The stored config as its seeds' checkpoints read theirs (see
    /// [`Checkpoint::from_json`]): weights that had no effect at their defaults, and a GRU
    /// written before the embedding with its one width, decided by a seed's stored networks.
    fn read_as_its_seeds_ran(&mut self, dir: &Path) {
        self.config.reset_inapplicable_weights();
        let a = &self.config.agent;
        if a.encoder != crate::config::EncoderKind::Gru || a.encoder_hidden.len() < 2 {
            return;
        }
        #[derive(Deserialize)]
        struct Named {
            name: String,
        }
        #[derive(Deserialize)]
        struct Networks {
            networks: Vec<Named>,
        }
        let stored = self.seeds.iter().find_map(|&s| {
            let text = std::fs::read_to_string(self.seed_dir(dir, s).join(names::MODEL)).ok()?;
            serde_json::from_str::<Networks>(&text).ok()
        });
        if let Some(stored) = stored {
            let names: Vec<&str> = stored.networks.iter().map(|n| n.name.as_str()).collect();
            if crate::run::checkpoint::unembedded_gru(&self.config, &names) {
                let h = &mut self.config.agent.encoder_hidden;
                h.drain(..h.len() - 1);
            }
        }
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        let path = dir.join(names::SEEDS_PLAN);
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| Error::io(&path, std::io::Error::other(e.to_string())))?;
        write_atomic(&path, json.as_bytes())
    }

    pub fn seed_dir(&self, dir: &Path, seed: u64) -> PathBuf {
        dir.join(names::seed_dir(seed))
    }
}

/// A seed directory trained with another config or seed than the plan's is refused.
pub(super) fn check_matches_plan(plan: &SeedsPlan, dir: &Path, seed: u64) -> Result<Checkpoint> {
    let ck = Checkpoint::load(dir)?;
    match seed_mismatch(plan, dir, seed, ck.seed, &ck.config) {
        Some(message) => Err(Error::Checkpoint {
            path: dir.join(names::MODEL),
            message,
        }),
        None => Ok(ck),
    }
}

/// How the checkpoint in the seed directory `sdir` (of planned seed `seed`), holding seed
/// `held` trained with `config`, departs from `plan`, with the commands that mend it; `None`
/// when it matches.
pub fn seed_mismatch(
    plan: &SeedsPlan,
    sdir: &Path,
    seed: u64,
    held: u64,
    config: &Config,
) -> Option<String> {
    let what = if held != seed {
        format!("holds seed {held}, the directory says {seed}")
    } else {
        let field = first_difference(&plan.config, config)?;
        format!("trained with a different config than this multi-seed run (`{field}` differs)")
    };
    let run = sdir.parent().unwrap_or(sdir);
    Some(format!(
        "{what}; to retrain seed {seed} with the run's config, move {} aside and run `metarl \
         train --resume {}`, or retrain the whole run: `metarl train --config … --seeds {} --out \
         {} --force`",
        sdir.display(),
        run.display(),
        seeds_text(&plan.seeds),
        run.display()
    ))
}

/// The first field path where two configs differ, or `None` when they are equal.
pub fn first_difference(a: &Config, b: &Config) -> Option<String> {
    let (a, b) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
    first_value_difference(&a, &b, "")
}

/// The first field path (below `path`) where two JSON values differ, or `None`.
pub fn first_value_difference(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
) -> Option<String> {
    fn walk(a: &serde_json::Value, b: &serde_json::Value, path: &str) -> Option<String> {
        use serde_json::Value::{Array, Object};
        match (a, b) {
            (Object(x), Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(u, v, &p),
                        _ => Some(p),
                    }
                })
            }
            (Array(x), Array(y)) if x.len() == y.len() => x
                .iter()
                .zip(y)
                .enumerate()
                .find_map(|(i, (u, v))| walk(u, v, &format!("{path}[{i}]"))),
            _ if a == b => None,
            _ => Some(if path.is_empty() {
                ".".into()
            } else {
                path.into()
            }),
        }
    }
    walk(a, b, path)
}

/// The value at a path [`first_value_difference`] names (`overrides[0]`, `config.train.gamma`).
pub fn value_at<'v>(v: &'v serde_json::Value, path: &str) -> Option<&'v serde_json::Value> {
    if path == "." {
        return Some(v);
    }
    path.split('.').try_fold(v, |v, segment| {
        let mut parts = segment.split('[');
        let key = parts.next()?;
        let v = if key.is_empty() { v } else { v.get(key)? };
        parts.try_fold(v, |v, index| {
            v.get(index.strip_suffix(']')?.parse::<usize>().ok()?)
        })
    })
}

/// "`field` differs: OLD there, NEW here", the values as JSON when both are short (a whole
/// config would not be), else "`field` differs".
pub fn difference_text(old: &serde_json::Value, new: &serde_json::Value, field: &str) -> String {
    let show = |v: &serde_json::Value| Some(v.to_string()).filter(|s| s.len() <= 80);
    let (a, b) = (value_at(old, field), value_at(new, field));
    match (a.and_then(show), b.and_then(show)) {
        (Some(a), Some(b)) => format!("`{field}` differs: {a} there, {b} here"),
        (None, Some(b)) if a.is_none() => format!("`{field}` differs: absent there, {b} here"),
        (Some(a), None) if b.is_none() => format!("`{field}` differs: {a} there, absent here"),
        _ => format!("`{field}` differs"),
    }
}

/// The plan of a first-layout multi-seed run: seeds from `seeds.csv`, config from the first.
pub(super) fn legacy_plan(dir: &Path) -> Result<SeedsPlan> {
    let path = dir.join(names::SEEDS_CSV);
    let bad = |message: String| Error::Checkpoint {
        path: path.clone(),
        message,
    };
    let mut reader = csv::Reader::from_path(&path).map_err(|e| bad(e.to_string()))?;
    let col = reader
        .headers()
        .map_err(|e| bad(e.to_string()))?
        .iter()
        .position(|h| h == "seed")
        .ok_or_else(|| bad("no `seed` column".into()))?;
    let mut seeds = Vec::new();
    for rec in reader.records() {
        let rec = rec.map_err(|e| bad(e.to_string()))?;
        let seed = rec
            .get(col)
            .and_then(|s| s.parse::<u64>().ok())
            .ok_or_else(|| bad("a `seed` value is not a whole number".into()))?;
        seeds.push(seed);
    }
    let first = seeds.first().ok_or_else(|| bad("lists no seeds".into()))?;
    let ck = Checkpoint::load(&dir.join(names::seed_dir(*first)))?;
    Ok(SeedsPlan::new(ck.config, seeds))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EncoderKind;
    use crate::train::trainer::tests::small_config;
    use crate::train::Trainer;

    /// The differing field is named with both values, found where the walk named it.
    #[test]
    fn a_difference_is_told_with_both_values() {
        let a = serde_json::json!({"overrides": ["train.max_episodes=64"], "config": {"train": {"gamma": 0.99}}, "seeds": [0, 1]});
        let mut b = a.clone();
        b["overrides"][0] = "train.max_episodes=65".into();
        let field = first_value_difference(&a, &b, "").unwrap();
        assert_eq!(field, "overrides[0]");
        assert_eq!(
            difference_text(&a, &b, &field),
            r#"`overrides[0]` differs: "train.max_episodes=64" there, "train.max_episodes=65" here"#
        );
        let mut c = a.clone();
        c["config"]["train"]["gamma"] = 0.9.into();
        let field = first_value_difference(&a, &c, "").unwrap();
        assert_eq!(
            difference_text(&a, &c, &field),
            "`config.train.gamma` differs: 0.99 there, 0.9 here"
        );
        let mut d = a.clone();
        d["seeds"] = serde_json::json!([0, 1, 2]);
        let field = first_value_difference(&a, &d, "").unwrap();
        assert_eq!(
            difference_text(&a, &d, &field),
            "`seeds` differs: [0,1] there, [0,1,2] here"
        );
        assert_eq!(value_at(&a, "."), Some(&a));
        assert_eq!(value_at(&a, "nothing[3]"), None);
    }

    /// A multi-seed GRU run written when only the last width counted reads as its seeds ran:
    /// the plan's config takes the one width its checkpoints were trained with, and a seed
    /// matches the plan (eval, aggregate and resume accept it).
    #[test]
    fn an_unembedded_gru_plan_reads_as_its_seeds_ran() {
        let dir = tempfile::tempdir().unwrap();
        let mut config = small_config();
        config.agent.encoder = EncoderKind::Gru;
        config.agent.encoder_hidden = vec![12];
        let t = Trainer::new(config.clone(), 0);
        let mut old = serde_json::to_value(Checkpoint::of(&t, None)).unwrap();
        old["config"]["agent"]["encoder_hidden"] = serde_json::json!([40, 12]);
        config.agent.encoder_hidden = vec![40, 12];
        let plan = SeedsPlan::new(config, vec![0]);
        plan.save(dir.path()).unwrap();
        let sdir = plan.seed_dir(dir.path(), 0);
        std::fs::create_dir_all(&sdir).unwrap();
        std::fs::write(sdir.join(names::MODEL), old.to_string()).unwrap();

        let plan = SeedsPlan::load(dir.path()).unwrap().unwrap();
        assert_eq!(plan.config.agent.encoder_hidden, [12]);
        check_matches_plan(&plan, &sdir, 0).unwrap();
    }
}
