//! `REPORT.md`, rendered from a [`Study`] alone. Numbers are printed at fixed precisions:
//! returns and differences 1 decimal, R² 3, seconds 3, episodes whole (1 decimal for a mean or
//! a median between two); parameters as stored. Names and paths go in backticks.

use super::schema::*;
use crate::stats::Difference;

mod diagnostics;
use diagnostics::{quality_section, sweep_section, training_section};

fn ci(mean: f64, ci95: Option<f64>, digits: usize) -> String {
    match ci95 {
        Some(c) => format!("{mean:.digits$} ± {c:.digits$}"),
        None => format!("{mean:.digits$} (no CI: 1 seed)"),
    }
}

fn cell_text(c: Option<&StudyCell>) -> String {
    c.map_or_else(|| "–".into(), |c| ci(c.mean, c.ci95, 1))
}

fn signed(v: f64, digits: usize) -> String {
    format!("{v:+.digits$}")
}

/// The verdict of a difference in a word or three, as REPORT.md's tables print it (and
/// `metarl compare`'s): `no detectable difference` when its CI covers 0, `higher` or `lower`
/// (A than B) when it does not, `no CI (1 seed)` without one.
pub fn verdict(d: &Difference) -> &'static str {
    match d.detectable() {
        Some(false) => "no detectable difference",
        Some(true) if d.difference > 0.0 => "higher",
        Some(true) => "lower",
        None => "no CI (1 seed)",
    }
}

fn difference_text(c: &Comparison) -> String {
    match c.ci95 {
        Some(ci) => format!("{} ± {ci:.1}", signed(c.difference, 1)),
        None => signed(c.difference, 1),
    }
}

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn header(cells: &[&str]) -> String {
    let mut s = row(&cells.iter().map(|c| c.to_string()).collect::<Vec<_>>());
    s.push_str(&row(&cells
        .iter()
        .map(|_| "---".to_string())
        .collect::<Vec<_>>()));
    s
}

fn code(s: &str) -> String {
    format!("`{s}`")
}

/// `REPORT.md` from a study's data.
pub fn render(s: &Study) -> String {
    let mut out = String::new();
    let pct = s.ci_percent;
    out.push_str(&format!("# Study of {}\n\n", code(&s.config_name)));
    let overrides = if s.overrides.is_empty() {
        "no overrides".to_string()
    } else {
        let o: Vec<String> = s
            .overrides
            .iter()
            .map(|o| code(&format!("--set {o}")))
            .collect();
        format!("overrides {}", o.join(", "))
    };
    let seeds: Vec<String> = s.seeds.iter().map(|v| v.to_string()).collect();
    out.push_str(&format!(
        "Config {} from {}, {overrides}. Training seeds: {} ({}). Every evaluation: {} trials \
         per variant and seed, greedy actions. A seed *solved* when its greedy mean return was \
         above {} on every training variant. Every value is a mean over seeds of each seed's \
         mean return over its trials, ± the half-width of a {pct}% Student-t confidence \
         interval over seeds. Every number here is a field of {}; the statements are computed \
         from them.\n\n",
        code(&s.config_name),
        code(&s.config_path),
        s.n_seeds,
        seeds.join(", "),
        s.trials,
        s.threshold,
        code("study.json"),
    ));
    // Said before any number: an aggregate of unfinished shards leaves seeds out.
    for m in s.modes.iter().filter(|m| !m.missing_seeds.is_empty()) {
        let missing: Vec<String> = m
            .missing_seeds
            .iter()
            .map(|x| format!("{} ({})", x.seed, x.state))
            .collect();
        out.push_str(&format!(
            "**Incomplete:** mode {} is aggregated over {} of its {} planned seeds; every number \
             of it here leaves out seed {}.\n\n",
            code(&m.mode),
            m.training.n_seeds,
            m.n_planned_seeds,
            missing.join(", ")
        ));
    }
    variants_section(s, &mut out);
    returns_section(s, &mut out);
    ablations_section(s, &mut out);
    paper_section(s, &mut out);
    matters_section(s, &mut out);
    training_section(s, &mut out);
    quality_section(s, &mut out);
    sweep_section(s, &mut out);
    figures_section(s, &mut out);
    out
}

/// The hidden parameters and every variant with the parameters that vary.
fn variants_section(s: &Study, out: &mut String) {
    out.push_str("## Hidden parameters and variants\n\n");
    let hidden: Vec<String> = s.hidden_params.iter().map(|p| code(p)).collect();
    out.push_str(&format!(
        "Hidden parameters (they differ across the training variants): {}.\n\n",
        if hidden.is_empty() {
            "none".into()
        } else {
            hidden.join(", ")
        }
    ));
    if let Some(first) = s.variants.first() {
        let mut h = vec!["variant".to_string(), "split".to_string()];
        h.extend(first.params.iter().map(|p| code(&p.param)));
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name), v.split.clone()];
            cells.extend(v.params.iter().map(|p| match p.range {
                Some([a, b]) => format!("{a}–{b} (per episode)"),
                None => format!("{}", p.value),
            }));
            out.push_str(&row(&cells));
        }
        out.push('\n');
    }
}

/// The key table: every variant under each mode with its own context.
fn returns_section(s: &Study, out: &mut String) {
    let pct = s.ci_percent;
    out.push_str(&format!(
        "## Return by context mode (mean ± {pct}% CI over seeds)\n\n"
    ));
    let mut h = vec!["variant".to_string(), "split".to_string()];
    h.extend(s.modes.iter().map(|m| m.mode.clone()));
    let h: Vec<&str> = h.iter().map(String::as_str).collect();
    out.push_str(&header(&h));
    for v in &s.variants {
        let mut cells = vec![code(&v.name), v.split.clone()];
        for m in &s.modes {
            cells.push(cell_text(m.eval.iter().find(|c| c.variant == v.name)));
        }
        out.push_str(&row(&cells));
    }
    out.push('\n');
    let n: Vec<String> = s
        .modes
        .iter()
        .map(|m| {
            let n = m.eval.first().map_or(0, |c| c.n_seeds);
            format!("{} over {n} seeds", m.mode)
        })
        .collect();
    out.push_str(&format!("Seeds per column: {}.\n\n", n.join(", ")));
}

/// Per mode with a context to ablate, its ablations on the same trials.
fn ablations_section(s: &Study, out: &mut String) {
    for m in s.modes.iter().filter(|m| !m.ablation.is_empty()) {
        out.push_str(&format!(
            "## Ablations of the {} context (same agents, same trials)\n\n",
            m.mode
        ));
        let contexts: Vec<String> = {
            let mut c: Vec<String> = Vec::new();
            for cell in &m.ablation {
                if !c.contains(&cell.context) {
                    c.push(cell.context.clone());
                }
            }
            c
        };
        let mut h = vec!["variant".to_string(), "split".to_string()];
        h.extend(contexts.iter().cloned());
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name), v.split.clone()];
            for c in &contexts {
                cells.push(cell_text(
                    m.ablation
                        .iter()
                        .find(|x| x.variant == v.name && &x.context == c),
                ));
            }
            out.push_str(&row(&cells));
        }
        out.push('\n');
    }
}

/// The paper's reported numbers, as labelled reference values beside ours.
fn paper_section(s: &Study, out: &mut String) {
    out.push_str("## The paper's reported numbers (reference values only)\n\n");
    if s.paper_reference.is_empty() {
        out.push_str(&format!(
            "None: the paper reports CartPole's, and this config's `env.kind` is \"{}\".\n\n",
            s.env_kind
        ));
        return;
    }
    out.push_str(
        "The paper reports these on *its* light/medium/heavy variants, not on this config's; \
         they are shown for orientation, not as results of this study. Ours: the mean over \
         seeds of each seed's mean over the split's variants, from the ablation of the learned \
         context.\n\n",
    );
    out.push_str(&header(&[
        "context",
        "paper (its variants; reference)",
        "ours, training variants",
        "ours, unseen variants",
    ]));
    let learned = s.mode("learned");
    for p in &s.paper_reference {
        let ours = |split: &str| -> String {
            learned
                .and_then(|m| {
                    m.split_means
                        .iter()
                        .find(|x| x.split == split && x.context == p.context)
                })
                .map_or_else(|| "–".into(), |x| ci(x.mean, x.ci95, 1))
        };
        out.push_str(&row(&[
            p.context.clone(),
            format!("≈ {}{}", p.approx_return, if p.at_least { "+" } else { "" }),
            ours("train"),
            ours("unseen"),
        ]));
    }
    out.push('\n');
}

/// Where the context matters: the comparisons, per split and per variant.
fn matters_section(s: &Study, out: &mut String) {
    let pct = s.ci_percent;
    out.push_str("## Where the context matters\n\n");
    if s.comparisons.is_empty() {
        out.push_str(
            "Nothing to compare: a comparison needs the learned mode with `none` or `oracle` \
             beside it (`--contexts learned,none,oracle`), or a learned context to ablate.\n\n",
        );
        return;
    }
    out.push_str(&format!(
        "Differences of means over seeds, ± the half-width of their {pct}% CI: Welch's for two \
         separately trained sets of seeds, paired for one agent under two contexts on the same \
         trials. A CI that covers 0 is reported as *no detectable difference*; it is read as \
         \"does as well\" only when the CI is narrower than ±{} return points, and as \
         inconclusive otherwise. Each interval is a 95% one on its own, with no correction for the \
         many comparisons below: among a few dozen with no real effect, one or two would read \
         as a difference by chance.\n\n",
        s.equivalence_margin
    ));
    for c in s.comparisons.iter().filter(|c| c.scope == "split") {
        let what = match c.name.as_str() {
            "train" => "training variants",
            "unseen" => "unseen variants",
            other => other,
        };
        out.push_str(&format!(
            "- {what}: {} − {} = {} ({}; {:.1} vs {:.1}): {}.\n",
            c.a.label(),
            c.b.label(),
            difference_text(c),
            match c.test.as_str() {
                "paired" => format!("paired, {} seeds", c.n_a),
                t => format!("{t}, {} vs {} seeds", c.n_a, c.n_b),
            },
            c.a_mean,
            c.b_mean,
            plain(c, s.equivalence_margin)
        ));
    }
    out.push('\n');
    let kinds: Vec<(Arm, Arm)> = {
        let mut k: Vec<(Arm, Arm)> = Vec::new();
        for c in s.comparisons.iter().filter(|c| c.scope == "variant") {
            if !k.iter().any(|(a, b)| *a == c.a && *b == c.b) {
                k.push((c.a.clone(), c.b.clone()));
            }
        }
        k
    };
    if !kinds.is_empty() {
        let mut h = vec!["variant".to_string()];
        h.extend(
            kinds
                .iter()
                .map(|(a, b)| format!("{} − {}", a.label(), b.label())),
        );
        let h: Vec<&str> = h.iter().map(String::as_str).collect();
        out.push_str(&header(&h));
        for v in &s.variants {
            let mut cells = vec![code(&v.name)];
            for (a, b) in &kinds {
                cells.push(
                    s.comparisons
                        .iter()
                        .find(|c| {
                            c.scope == "variant" && c.name == v.name && c.a == *a && c.b == *b
                        })
                        .map_or_else(
                            || "–".into(),
                            |c| format!("{} ({})", difference_text(c), verdict(&c.difference())),
                        ),
                );
            }
            out.push_str(&row(&cells));
        }
        out.push('\n');
        for (a, b) in &kinds {
            let of = |want: Option<bool>| -> Vec<String> {
                s.comparisons
                    .iter()
                    .filter(|c| {
                        c.scope == "variant" && c.a == *a && c.b == *b && c.detectable == want
                    })
                    .map(|c| code(&c.name))
                    .collect()
            };
            let (same, differ) = (of(Some(false)), of(Some(true)));
            let verdict = match (same.is_empty(), differ.is_empty()) {
                (_, true) => "no detectable difference on any variant".to_string(),
                (true, false) => "a detectable difference on every variant".to_string(),
                (false, false) => format!(
                    "no detectable difference on {}; a difference on {}",
                    same.join(", "),
                    differ.join(", ")
                ),
            };
            out.push_str(&format!("- {} vs {}: {verdict}.\n", a.label(), b.label()));
        }
        out.push('\n');
    }
}

/// Links to the figures.
fn figures_section(s: &Study, out: &mut String) {
    out.push_str("## Figures\n\n");
    for m in &s.modes {
        let links: Vec<String> = m
            .figures
            .iter()
            .map(|f| format!("[{}]({})", f.label, f.path))
            .collect();
        out.push_str(&format!("- {}: {}\n", m.mode, links.join(" · ")));
    }
}

/// The verdict of a split comparison, in words: what no detectable difference means depends
/// on what is compared.
fn plain(c: &Comparison, margin: f64) -> String {
    verdict_sentence(
        &c.difference(),
        &c.a.label(),
        &c.b.label(),
        Some((&c.a.context, &c.b.context)),
        margin,
    )
}

/// A difference `a − b` in a sentence, as REPORT.md's split lines (and `metarl compare`)
/// write it: a CI covering 0 is *no detectable difference*, inconclusive when wider than
/// ±`margin`; one excluding 0 says which side is higher. `contexts`, when `a` and `b` are
/// context modes, says what an absent difference means (`learned` vs `none`: the context
/// does not matter here).
pub fn verdict_sentence(
    d: &Difference,
    a: &str,
    b: &str,
    contexts: Option<(&str, &str)>,
    margin: f64,
) -> String {
    if d.detectable() == Some(false) && d.ci95.is_some_and(|ci| ci > margin) {
        return format!(
            "no detectable difference, but inconclusive: the CI is wider than ±{margin}, so \
             neither \"the same\" nor \"different\" is shown; more seeds would tell"
        );
    }
    let same = match contexts {
        Some(("learned", "none")) => {
            "no detectable difference: the context does not matter here (a \
                                policy trained without one does as well)"
        }
        Some(("learned", "zero")) => {
            "no detectable difference: the context does not matter here (the \
                                trained policy does as well with z = 0)"
        }
        Some(("oracle", "learned")) => {
            "no detectable difference: the learned context does as well as \
                                  the true parameters"
        }
        _ => "no detectable difference",
    };
    match d.detectable() {
        Some(false) => same.into(),
        Some(true) if d.difference > 0.0 => format!("{a} is higher"),
        Some(true) => format!("{b} is higher"),
        None => "one seed, no CI".into(),
    }
}
