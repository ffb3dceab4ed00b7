//! A study's numbers from its modes' evaluations: per mode the cells, split means and training
//! statistics, then the comparisons that say where the context matters.

use super::schema::*;
use crate::config::Config;
use crate::env::EnvKind;
use crate::report::results::{R2OverSeeds, SeedsCell};
use crate::stats::{paired_difference, welch_difference, Difference, OverSeeds};

/// One mode's inputs to [`Study::build`].
pub struct ModeInput<'a> {
    pub mode: &'static str,
    pub dir: String,
    /// `(seed, solved, episodes, wall seconds)` per seed.
    pub training: Vec<(u64, bool, usize, f64)>,
    /// The training sessions' worker threads, and whether any was a shard.
    pub threads: Vec<usize>,
    pub sharded: bool,
    pub planned_seeds: Vec<u64>,
    pub missing_seeds: Vec<MissingSeed>,
    pub eval: &'a [SeedsCell],
    pub ablation: &'a [SeedsCell],
    pub context_r2: &'a [R2OverSeeds],
    /// The base sweep, then the other slices'.
    pub sweeps: Vec<SweepStats>,
    pub figures: Vec<Figure>,
}

/// What the study was asked.
pub struct StudyHeader<'a> {
    pub config: &'a Config,
    pub config_path: String,
    pub overrides: Vec<String>,
    pub seeds: Vec<u64>,
    pub trials: usize,
}

impl Study {
    pub fn build(h: StudyHeader, modes: Vec<ModeInput>) -> Study {
        let config = h.config;
        let variants = config.variants(true, true);
        // The parameters that vary across all the variants (the hidden ones and any an unseen
        // variant changes), in the table's order.
        let kind = config.kind();
        let shown: Vec<usize> = kind
            .params()
            .filter(|spec| {
                let first = variants.first().map(|v| spec.get(&v.params));
                variants.iter().any(|v| {
                    Some(spec.get(&v.params)) != first || v.ranges.iter().any(|r| r.0 == spec.row)
                })
            })
            .map(|spec| spec.row)
            .collect();
        let variants = variants
            .iter()
            .map(|v| StudyVariant {
                name: v.name.clone(),
                split: v.split.as_str().into(),
                params: shown
                    .iter()
                    .map(|&i| ParamValue {
                        param: v.param(i).name().into(),
                        value: v.param(i).get(&v.params),
                        range: v.ranges.iter().find(|r| r.0 == i).map(|r| r.1.bounds()),
                    })
                    .collect(),
            })
            .collect();
        let modes: Vec<ModeStudy> = modes.into_iter().map(mode_study).collect();
        let comparisons = comparisons(&modes);
        Study {
            format_version: STUDY_FORMAT,
            config_name: config.name.clone(),
            config_path: h.config_path,
            env_kind: kind.name().into(),
            overrides: h.overrides,
            n_seeds: h.seeds.len(),
            seeds: h.seeds,
            trials: h.trials,
            threshold: config.eval.threshold,
            ci_percent: CI_PERCENT,
            equivalence_margin: equivalence_margin(config),
            hidden_params: config
                .hidden_params()
                .iter()
                .map(|p| p.name().into())
                .collect(),
            variants,
            // The paper's numbers are CartPole's.
            paper_reference: if kind == EnvKind::CartPole {
                vec![
                    PaperValue {
                        context: "learned".into(),
                        approx_return: 195.0,
                        at_least: true,
                    },
                    PaperValue {
                        context: "random".into(),
                        approx_return: 115.0,
                        at_least: false,
                    },
                    PaperValue {
                        context: "zero".into(),
                        approx_return: 190.0,
                        at_least: false,
                    },
                ]
            } else {
                Vec::new()
            },
            modes,
            comparisons,
        }
    }
}

/// The half-width under which a difference covering 0 reads "does as well": 2.5% of the span
/// of returns a training episode can have (CartPole's 200-step cap: 5; Acrobot's −500 to 0:
/// 12.5; the grid's −1.5 to 15: 0.41); [`EQUIVALENCE_MARGIN`] where returns are unbounded
/// below (Pendulum's costs, MountainCar's force cost on an unclipped action), the CartPole-sized
/// 5, which only makes "does as well" rarer there.
pub fn equivalence_margin(config: &Config) -> f64 {
    config
        .variants(true, false)
        .iter()
        .map(|v| v.return_range())
        .map(|(lo, hi)| {
            if lo.is_finite() && hi.is_finite() {
                (hi - lo) / 40.0
            } else {
                EQUIVALENCE_MARGIN
            }
        })
        .fold(0.0, f64::max)
}

fn mode_study(m: ModeInput) -> ModeStudy {
    let solved: Vec<&(u64, bool, usize, f64)> = m.training.iter().filter(|t| t.1).collect();
    let episodes: Vec<f64> = solved.iter().map(|t| t.2 as f64).collect();
    let seconds: Vec<f64> = solved.iter().map(|t| t.3).collect();
    let eval: Vec<StudyCell> = m.eval.iter().map(StudyCell::of).collect();
    let ablation: Vec<StudyCell> = m.ablation.iter().map(StudyCell::of).collect();
    let source = if ablation.is_empty() {
        &eval
    } else {
        &ablation
    };
    let mut split_means = Vec::new();
    for split in ["train", "unseen"] {
        let mut contexts: Vec<&str> = Vec::new();
        for c in source.iter().filter(|c| c.split == split) {
            if !contexts.contains(&c.context.as_str()) {
                contexts.push(&c.context);
            }
        }
        for context in contexts {
            let v = seed_values(
                source
                    .iter()
                    .filter(|c| c.split == split && c.context == context),
            );
            if let Some(o) = OverSeeds::of(&v) {
                split_means.push(SplitMean {
                    split: split.into(),
                    context: context.into(),
                    n_seeds: o.n_seeds,
                    mean: o.mean,
                    ci95: o.ci95,
                });
            }
        }
    }
    ModeStudy {
        mode: m.mode.into(),
        dir: m.dir,
        training: TrainingStats {
            n_seeds: m.training.len(),
            solved: solved.len(),
            threads: m.threads,
            sharded: m.sharded,
            episodes: SolveStats::of(&episodes),
            seconds: SolveStats::of(&seconds),
        },
        n_planned_seeds: m.planned_seeds.len(),
        planned_seeds: m.planned_seeds,
        missing_seeds: m.missing_seeds,
        eval,
        ablation,
        split_means,
        context_r2: m
            .context_r2
            .iter()
            .map(|r| R2Row {
                param: r.param.into(),
                train_in_sample: r.train_in_sample.as_ref().map(Stat::of),
                unseen: r.unseen.as_ref().map(Stat::of),
            })
            .collect(),
        sweep: m.sweeps.first().cloned(),
        other_sweeps: m.sweeps.iter().skip(1).cloned().collect(),
        figures: m.figures,
    }
}

/// Per seed, the mean over `cells` of the same split (or the one variant) of each seed's mean.
fn seed_values<'a>(cells: impl Iterator<Item = &'a StudyCell>) -> Vec<f64> {
    let cells: Vec<&StudyCell> = cells.collect();
    let Some(first) = cells.first() else {
        return Vec::new();
    };
    (0..first.seed_means.len())
        .map(|i| cells.iter().map(|c| c.seed_means[i]).sum::<f64>() / cells.len() as f64)
        .collect()
}

/// One side of a comparison: a mode, the context its policy got, and whether its cells are
/// the ablation's (the same trials as the other contexts) or the evaluation's.
type ArmRef<'a> = (&'a ModeStudy, &'a str, bool);

/// learned vs none (Welch), learned vs its zero-context ablation (paired), oracle vs learned
/// (Welch): per split, then per variant.
fn comparisons(modes: &[ModeStudy]) -> Vec<Comparison> {
    let find = |mode: &str| modes.iter().find(|m| m.mode == mode);
    // (a, b, paired).
    let mut pairs: Vec<(ArmRef, ArmRef, bool)> = Vec::new();
    if let Some(l) = find("learned") {
        if let Some(n) = find("none") {
            pairs.push(((l, "learned", false), (n, "none", false), false));
        }
        if !l.ablation.is_empty() {
            pairs.push(((l, "learned", true), (l, "zero", true), true));
        }
        if let Some(o) = find("oracle") {
            pairs.push(((o, "oracle", false), (l, "learned", false), false));
        }
    }
    let cells = |(m, context, ablation): ArmRef| -> Vec<StudyCell> {
        let list = if ablation { &m.ablation } else { &m.eval };
        list.iter()
            .filter(|c| c.context == context)
            .cloned()
            .collect()
    };
    let mut scopes: Vec<(&str, String)> = Vec::new();
    if let Some(first) = modes.first() {
        for split in ["train", "unseen"] {
            if first.eval.iter().any(|c| c.split == split) {
                scopes.push(("split", split.into()));
            }
        }
        scopes.extend(first.eval.iter().map(|c| ("variant", c.variant.clone())));
    }
    let mut out = Vec::new();
    for (scope, name) in &scopes {
        for &(a, b, paired) in &pairs {
            let pick = |arm: ArmRef| {
                let all = cells(arm);
                seed_values(all.iter().filter(|c| match *scope {
                    "split" => &c.split == name,
                    _ => &c.variant == name,
                }))
            };
            let (va, vb) = (pick(a), pick(b));
            let d = if paired {
                paired_difference(&va, &vb)
            } else {
                welch_difference(&va, &vb)
            };
            let Some(Difference {
                difference,
                ci95,
                df,
            }) = d.clone()
            else {
                continue;
            };
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            out.push(Comparison {
                scope: scope.to_string(),
                name: name.clone(),
                a: Arm {
                    mode: a.0.mode.clone(),
                    context: a.1.into(),
                },
                b: Arm {
                    mode: b.0.mode.clone(),
                    context: b.1.into(),
                },
                test: if paired { "paired" } else { "welch" }.into(),
                a_mean: mean(&va),
                b_mean: mean(&vb),
                n_a: va.len(),
                n_b: vb.len(),
                difference,
                ci95,
                df,
                detectable: d.and_then(|d| d.detectable()),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(json: &str) -> Config {
        Config::from_json(json).unwrap()
    }

    /// "Does as well" is sized to the world's returns: CartPole's 200-step cap gives 5,
    /// Acrobot's 500 steps of −1 give 12.5, the grid's 15 steps of −0.1 to +1 give 16.5 / 40;
    /// Pendulum's costs, unbounded below, keep 5.
    #[test]
    fn the_equivalence_margin_follows_the_worlds_returns() {
        let cartpole = config(r#"{"train_variants": [{"name": "a"}]}"#);
        assert_eq!(equivalence_margin(&cartpole), 5.0);
        let grid = config(
            r#"{"env": {"kind": "grid-navi"},
                "train_variants": [{"name": "a", "params": {"goal_x": 3}},
                                   {"name": "b", "params": {"goal_x": 4}}],
                "agent": {"probe_features": "plain-reward"},
                "eval": {"threshold": 5}}"#,
        );
        assert_eq!(equivalence_margin(&grid), 16.5 / 40.0);
        let acrobot = config(
            r#"{"env": {"kind": "acrobot"}, "train_variants": [{"name": "a"}],
                "eval": {"threshold": -100}}"#,
        );
        assert_eq!(equivalence_margin(&acrobot), 12.5);
        let pendulum = config(
            r#"{"env": {"kind": "pendulum"}, "train_variants": [{"name": "a"}],
                "eval": {"threshold": -500}}"#,
        );
        assert_eq!(equivalence_margin(&pendulum), EQUIVALENCE_MARGIN);
    }

    /// A study.json written before `env_kind` existed reads as CartPole's.
    #[test]
    fn an_old_study_json_is_cartpoles() {
        let cartpole = config(r#"{"train_variants": [{"name": "a"}]}"#);
        let study = Study::build(
            StudyHeader {
                config: &cartpole,
                config_path: "c.json".into(),
                overrides: Vec::new(),
                seeds: vec![0],
                trials: 1,
            },
            Vec::new(),
        );
        let mut v = serde_json::to_value(&study).unwrap();
        v.as_object_mut().unwrap().remove("env_kind");
        let back: Study = serde_json::from_value(v).unwrap();
        assert_eq!(back, study);
    }
}
