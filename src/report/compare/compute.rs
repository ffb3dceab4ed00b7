//! `A − B` per variant and split (paired or Welch), rliable's aggregates across variants, and
//! the config fields in which the two sides differ.

use super::schema::Kind;
use super::schema::{
    AggregateRow, BootstrapInfo, ModeInfo, Report, Row, SettingDifference, SideInfo,
    COMPARE_FORMAT, NORMALISATION,
};
use super::side::{Arm, Side, VariantScores};
use crate::error::{Error, Result};
use crate::report::study::{equivalence_margin, verdict, verdict_sentence};
use crate::run::seeds::seeds_text;
use crate::stats::rliable::Bootstrap;
use crate::stats::{paired_difference, welch_difference, Difference, OverSeeds};

/// Two evaluated sides compared: arms paired by mode (two studies), or a run's one arm with
/// the other side's (a study's: its mode of the run's context).
pub fn compare(a: &Side, b: &Side, bootstrap: Bootstrap) -> Result<Report> {
    let pairs: Vec<(&Arm, &Arm)> = match (a.kind, b.kind) {
        (Kind::Study, Kind::Study) => a
            .arms
            .iter()
            .filter_map(|x| b.arms.iter().find(|y| y.mode == x.mode).map(|y| (x, y)))
            .collect(),
        (Kind::Study, _) => b
            .arms
            .iter()
            .filter_map(|y| a.arms.iter().find(|x| x.mode == y.mode).map(|x| (x, y)))
            .collect(),
        (_, Kind::Study) => a
            .arms
            .iter()
            .filter_map(|x| b.arms.iter().find(|y| y.mode == x.mode).map(|y| (x, y)))
            .collect(),
        _ => a.arms.iter().zip(&b.arms).collect(),
    };
    if pairs.is_empty() {
        return Err(Error::Usage(format!(
            "A ({}) and B ({}) have no context mode in common (A: {}; B: {})",
            a.dir.display(),
            b.dir.display(),
            modes_of(a).join(", "),
            modes_of(b).join(", ")
        )));
    }
    // A study's modes that no pair uses (a run compares with one of them).
    let only = |x: &Side, pick: &dyn Fn(&(&Arm, &Arm)) -> *const Arm| -> Vec<String> {
        x.arms
            .iter()
            .filter(|m| !pairs.iter().any(|p| std::ptr::eq(pick(p), *m)))
            .map(|m| m.mode.clone())
            .collect()
    };
    let (only_a, only_b) = (only(a, &|p| p.0), only(b, &|p| p.1));
    let pairing = match (a.kind, b.kind) {
        (Kind::Study, Kind::Study) => format!(
            "two studies, mode by mode: {}",
            pairs
                .iter()
                .map(|p| p.0.mode.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        (Kind::Study, _) => format!(
            "B, a run of agent.context {m}, with A's mode {m}",
            m = pairs[0].1.mode
        ),
        (_, Kind::Study) => format!(
            "A, a run of agent.context {m}, with B's mode {m}",
            m = pairs[0].0.mode
        ),
        _ => format!(
            "A ({}) with B ({})",
            run_label(pairs[0].0),
            run_label(pairs[0].1)
        ),
    };
    // The study's margin for the worlds compared (the widest, if the two differ).
    let margin = pairs
        .iter()
        .flat_map(|(x, y)| [equivalence_margin(&x.config), equivalence_margin(&y.config)])
        .fold(0.0, f64::max);
    // Settings from the learned pair when there is one: a study's bounds may train on defaults
    // of settings only a learned context reads (recent contexts).
    let settings_pair = *pairs
        .iter()
        .find(|(x, _)| x.mode == "learned")
        .unwrap_or(&pairs[0]);
    let mut modes = Vec::new();
    let mut rows = Vec::new();
    let mut aggregates = Vec::new();
    for (x, y) in &pairs {
        let (info, r, g) = compare_arms(x, y, bootstrap, margin);
        modes.push(info);
        rows.extend(r);
        aggregates.extend(g);
    }
    Ok(Report {
        format_version: COMPARE_FORMAT,
        a: side_info(a),
        b: side_info(b),
        pairing,
        differing_settings: settings_differences(settings_pair.0, settings_pair.1, a, b),
        ci_percent: crate::report::study::CI_PERCENT,
        equivalence_margin: margin,
        normalisation: NORMALISATION.into(),
        bootstrap: BootstrapInfo {
            resamples: bootstrap.resamples,
            seed: bootstrap.seed,
            strata: "variant".into(),
            interval: "percentile (2.5th–97.5th)".into(),
        },
        modes_only_in_a: only_a,
        modes_only_in_b: only_b,
        modes,
        rows,
        aggregates,
    })
}

fn run_label(arm: &Arm) -> String {
    format!("agent.context {}", arm.mode)
}

fn modes_of(s: &Side) -> Vec<String> {
    s.arms.iter().map(|m| m.mode.clone()).collect()
}

fn side_info(s: &Side) -> SideInfo {
    let first = &s.arms[0];
    SideInfo {
        path: s.dir.display().to_string(),
        kind: s.kind,
        config_name: s.config_name.clone(),
        modes: modes_of(s),
        seeds: first.seeds.clone(),
        trials: first.trials,
        source: s.source.clone(),
    }
}

/// Whether two arms hold the same trials (paired), and why or why not.
fn pairing(a: &Arm, b: &Arm) -> (bool, String) {
    let mut sa = a.seeds.clone();
    let mut sb = b.seeds.clone();
    sa.sort_unstable();
    sb.sort_unstable();
    if sa != sb {
        return (
            false,
            format!(
                "different seeds (A {}, B {})",
                seeds_text(&a.seeds),
                seeds_text(&b.seeds)
            ),
        );
    }
    if a.trials != b.trials {
        return (
            false,
            format!("different trials ({} vs {})", a.trials, b.trials),
        );
    }
    let eval_seed = |arm: &Arm, seed: u64| {
        arm.seeds
            .iter()
            .position(|&s| s == seed)
            .map(|i| arm.eval_seeds[i])
    };
    if a.seeds.iter().any(|&s| eval_seed(a, s) != eval_seed(b, s)) {
        return (false, "different eval seeds".into());
    }
    if a.seeds.len() < 2 {
        return (true, "the same seed and trials; one seed, no CI".into());
    }
    (
        true,
        format!(
            "the same {} seeds, eval seeds and {} trials: per-seed differences",
            a.seeds.len(),
            a.trials
        ),
    )
}

/// B's seed means in A's seed order (paired), or as they are.
fn aligned(a: &Arm, b: &Arm, values: &[f64], paired: bool) -> Vec<f64> {
    if !paired {
        return values.to_vec();
    }
    a.seeds
        .iter()
        .map(|s| {
            let i = b.seeds.iter().position(|x| x == s).expect("paired seeds");
            values[i]
        })
        .collect()
}

fn compare_arms(
    a: &Arm,
    b: &Arm,
    bootstrap: Bootstrap,
    margin: f64,
) -> (ModeInfo, Vec<Row>, Vec<AggregateRow>) {
    let (paired, why) = pairing(a, b);
    let test = if paired { "paired" } else { "welch" };
    let matched: Vec<(&VariantScores, &VariantScores)> = a
        .variants
        .iter()
        .filter_map(|x| {
            b.variants
                .iter()
                .find(|y| y.name == x.name && y.split == x.split)
                .map(|y| (x, y))
        })
        .collect();
    let unmatched = |x: &Arm, y: &Arm| -> Vec<String> {
        x.variants
            .iter()
            .filter(|v| {
                !y.variants
                    .iter()
                    .any(|w| w.name == v.name && w.split == v.split)
            })
            .map(|v| format!("{} ({})", v.name, v.split))
            .collect()
    };
    let info = ModeInfo {
        mode_a: a.mode.clone(),
        mode_b: b.mode.clone(),
        test: test.into(),
        why,
        variants_only_in_a: unmatched(a, b),
        variants_only_in_b: unmatched(b, a),
    };
    let row = |scope: &str, name: &str, split: &str, va: &[f64], vb: &[f64]| -> Option<Row> {
        let vb = aligned(a, b, vb, paired);
        let d = if paired {
            paired_difference(va, &vb)
        } else {
            welch_difference(va, &vb)
        }?;
        let (oa, ob) = (OverSeeds::of(va)?, OverSeeds::of(&vb)?);
        let mut r = row_of(a, b, scope, name, split, test, &oa, &ob, d, margin);
        r.a_seed_means = va.to_vec();
        r.b_seed_means = vb;
        Some(r)
    };
    let mut rows = Vec::new();
    for (x, y) in &matched {
        rows.extend(row(
            "variant",
            &x.name,
            &x.split,
            &x.seed_means,
            &y.seed_means,
        ));
    }
    let mut aggregates = Vec::new();
    for split in ["train", "unseen"] {
        let in_split: Vec<&(&VariantScores, &VariantScores)> =
            matched.iter().filter(|(x, _)| x.split == split).collect();
        if in_split.is_empty() {
            continue;
        }
        let xs: Vec<&VariantScores> = in_split.iter().map(|p| p.0).collect();
        let ys: Vec<&VariantScores> = in_split.iter().map(|p| p.1).collect();
        let (va, vb) = (split_means(&xs), split_means(&ys));
        rows.extend(row("split", split, split, &va, &vb));
        // A score is normalised by a variant's largest return; where that is 0 (Pendulum's
        // costs) there is no fixed scale to put returns on, and no aggregate.
        if !xs.iter().chain(&ys).all(|v| v.max_return > 0.0) {
            continue;
        }
        let (xa, xb) = (normalised(&xs), normalised(&ys));
        aggregates.push(AggregateRow {
            mode_a: a.mode.clone(),
            mode_b: b.mode.clone(),
            split: split.into(),
            n_variants: in_split.len(),
            n_scores_a: xa.iter().map(Vec::len).sum(),
            n_scores_b: xb.iter().map(Vec::len).sum(),
            aggregates: bootstrap.aggregates(&xa, &xb),
        });
    }
    (info, rows, aggregates)
}

/// Per seed, the mean over `variants` of its mean return.
fn split_means(variants: &[&VariantScores]) -> Vec<f64> {
    let n = variants.first().map_or(0, |v| v.seed_means.len());
    (0..n)
        .map(|i| variants.iter().map(|v| v.seed_means[i]).sum::<f64>() / variants.len() as f64)
        .collect()
}

/// Per variant, each seed's mean return over the variant's cap.
fn normalised(variants: &[&VariantScores]) -> Vec<Vec<f64>> {
    variants
        .iter()
        .map(|v| v.seed_means.iter().map(|m| m / v.max_return).collect())
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn row_of(
    a: &Arm,
    b: &Arm,
    scope: &str,
    name: &str,
    split: &str,
    test: &str,
    oa: &OverSeeds,
    ob: &OverSeeds,
    d: Difference,
    margin: f64,
) -> Row {
    Row {
        mode_a: a.mode.clone(),
        mode_b: b.mode.clone(),
        scope: scope.into(),
        name: name.into(),
        split: split.into(),
        test: test.into(),
        n_a: oa.n_seeds,
        n_b: ob.n_seeds,
        a_mean: oa.mean,
        a_ci95: oa.ci95,
        b_mean: ob.mean,
        b_ci95: ob.ci95,
        difference: d.difference,
        ci95: d.ci95,
        ci_low: d.ci95.map(|c| d.difference - c),
        ci_high: d.ci95.map(|c| d.difference + c),
        df: d.df,
        detectable: d.detectable(),
        verdict: verdict(&d).into(),
        statement: verdict_sentence(&d, "A", "B", None, margin),
        a_seed_means: Vec::new(),
        b_seed_means: Vec::new(),
    }
}

/// Every config field in which the two arms differ (by path), then the seeds and trials.
fn settings_differences(x: &Arm, y: &Arm, a: &Side, b: &Side) -> Vec<SettingDifference> {
    let mut out = Vec::new();
    // A study's arms differ in agent.context by construction: its modes are listed instead.
    let (mut ca, mut cb) = (x.config.clone(), y.config.clone());
    if a.kind == Kind::Study && b.kind == Kind::Study {
        cb.agent.context = ca.agent.context;
    }
    ca.seed = 0;
    cb.seed = 0;
    // Each side's own fields, every default filled in (a field model.json leaves out at its
    // default reads as that default, not as null); a field only one side's method has is the
    // method's difference.
    use crate::config::fields::effective_json;
    use crate::config::method_fields::of_another;
    let (mut va, mut vb) = (effective_json(&ca), effective_json(&cb));
    let (ma, mb) = (ca.agent.method.as_str(), cb.agent.method.as_str());
    for section in ["agent", "train"] {
        for v in [&mut va, &mut vb] {
            if let Some(fields) = v.get_mut(section).and_then(|s| s.as_object_mut()) {
                fields.retain(|k, _| !of_another(section, k, ma) && !of_another(section, k, mb));
            }
        }
    }
    va["agent"]["method"] = ma.into();
    vb["agent"]["method"] = mb.into();
    value_differences(&va, &vb, "", &mut out);
    let json = |v: &[u64]| serde_json::json!(v);
    if x.seeds != y.seeds {
        out.push(SettingDifference {
            field: "seeds".into(),
            a: json(&x.seeds),
            b: json(&y.seeds),
        });
    }
    if x.trials != y.trials {
        out.push(SettingDifference {
            field: "trials".into(),
            a: x.trials.into(),
            b: y.trials.into(),
        });
    }
    let (ma, mb) = (modes_of(a), modes_of(b));
    if a.kind == Kind::Study && b.kind == Kind::Study && ma != mb {
        out.push(SettingDifference {
            field: "modes".into(),
            a: serde_json::json!(ma),
            b: serde_json::json!(mb),
        });
    }
    out
}

/// Every leaf where `a` and `b` differ, by path, in key order; arrays of different lengths
/// differ as a whole.
pub fn value_differences(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
    out: &mut Vec<SettingDifference>,
) {
    use serde_json::Value::{Array, Null, Object};
    let child = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Object(x), Object(y)) => {
            let mut keys: Vec<&String> = x.keys().collect();
            keys.extend(y.keys().filter(|k| !x.contains_key(*k)));
            for k in keys {
                let (u, v) = (x.get(k).unwrap_or(&Null), y.get(k).unwrap_or(&Null));
                value_differences(u, v, &child(k), out);
            }
        }
        (Array(x), Array(y)) if x.len() == y.len() => {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                value_differences(u, v, &format!("{path}[{i}]"), out);
            }
        }
        _ if a == b => {}
        _ => out.push(SettingDifference {
            field: if path.is_empty() {
                ".".into()
            } else {
                path.into()
            },
            a: a.clone(),
            b: b.clone(),
        }),
    }
}
