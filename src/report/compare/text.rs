//! The printed comparison. Returns and differences 1 decimal, normalised scores and
//! probabilities 3.

use super::schema::{Kind, Report, Row};
use crate::run::seeds::seeds_text;

fn mean_ci(mean: f64, ci: Option<f64>) -> String {
    match ci {
        Some(c) => format!("{mean:.1} ± {c:.1}"),
        None => format!("{mean:.1}"),
    }
}

fn diff_text(r: &Row) -> String {
    match r.ci95 {
        Some(c) => format!("{:+.1} ± {c:.1}", r.difference),
        None => format!("{:+.1}", r.difference),
    }
}

fn interval(i: &crate::stats::rliable::Interval) -> String {
    format!("{:.3} [{:.3}, {:.3}]", i.estimate, i.low, i.high)
}

fn short(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}

/// The comparison as text: what is compared, the settings that differ, per mode a table of
/// variants, the split lines and the aggregates, and how every number was computed.
pub fn render(r: &Report) -> String {
    use crate::report::table::Table;
    let mut out = String::new();
    for (which, s) in [("A", &r.a), ("B", &r.b)] {
        out.push_str(&format!(
            "{which}: {} — {}, config `{}`, seeds {}, modes {}\n   {}\n",
            s.path,
            kind_name(s.kind),
            s.config_name,
            seeds_text(&s.seeds),
            s.modes.join(", "),
            s.source
        ));
    }
    out.push_str(&format!("Compared: {}.\n", r.pairing));
    if r.differing_settings.is_empty() {
        out.push_str("Settings that differ: none (the same config, seeds and trials).\n");
    } else {
        const SHOWN: usize = 12;
        let n = r.differing_settings.len();
        out.push_str(&format!("Settings that differ (A → B), {n}:\n"));
        for d in r.differing_settings.iter().take(SHOWN) {
            out.push_str(&format!(
                "  {}: {} → {}\n",
                d.field,
                short(&d.a),
                short(&d.b)
            ));
        }
        if n > SHOWN {
            out.push_str(&format!(
                "  … and {} more (--json lists every one)\n",
                n - SHOWN
            ));
        }
    }
    if !r.modes_only_in_a.is_empty() || !r.modes_only_in_b.is_empty() {
        out.push_str(&format!(
            "Not compared: modes only in A: {}; only in B: {}.\n",
            list_or_none(&r.modes_only_in_a),
            list_or_none(&r.modes_only_in_b)
        ));
    }
    for m in &r.modes {
        let title = if m.mode_a == m.mode_b {
            format!("mode {}", m.mode_a)
        } else {
            format!("A {} vs B {}", m.mode_a, m.mode_b)
        };
        out.push_str(&format!("\n== {title}: {} ({}) ==\n\n", m.test, m.why));
        let mut t = Table::new(&[
            "variant",
            "split",
            "A mean ± CI",
            "B mean ± CI",
            "A − B ± CI",
            "verdict",
        ]);
        let mine = |x: &&Row| x.mode_a == m.mode_a && x.mode_b == m.mode_b;
        for x in r.rows.iter().filter(mine).filter(|x| x.scope == "variant") {
            t.row(vec![
                x.name.clone(),
                x.split.clone(),
                mean_ci(x.a_mean, x.a_ci95),
                mean_ci(x.b_mean, x.b_ci95),
                diff_text(x),
                x.verdict.clone(),
            ]);
        }
        out.push_str(&t.render());
        out.push('\n');
        for x in r.rows.iter().filter(mine).filter(|x| x.scope == "split") {
            let what = if x.name == "train" {
                "training variants"
            } else {
                "unseen variants"
            };
            let df = x.df.map_or_else(String::new, |d| format!(", ν = {d:.1}"));
            let n = if x.test == "paired" {
                format!("{} seeds", x.n_a)
            } else {
                format!("{} vs {} seeds", x.n_a, x.n_b)
            };
            let line = format!(
                "- {what}: A − B = {} ({}, {n}{df}; {:.1} vs {:.1}): {}.",
                diff_text(x),
                x.test,
                x.a_mean,
                x.b_mean,
                x.statement
            );
            out.push_str(wrap(&line, 100).replace('\n', "\n  ").trim_end());
            out.push('\n');
        }
        for (side, list) in [("A", &m.variants_only_in_a), ("B", &m.variants_only_in_b)] {
            if !list.is_empty() {
                out.push_str(&format!(
                    "- not compared, only in {side}: {}\n",
                    list.join(", ")
                ));
            }
        }
        let mut t = Table::new(&[
            "split",
            "variants",
            "IQM A",
            "IQM B",
            "IQM A − B",
            "P(A > B)",
        ]);
        for g in r
            .aggregates
            .iter()
            .filter(|g| g.mode_a == m.mode_a && g.mode_b == m.mode_b)
        {
            t.row(vec![
                g.split.clone(),
                g.n_variants.to_string(),
                interval(&g.aggregates.iqm_a),
                interval(&g.aggregates.iqm_b),
                interval(&g.aggregates.iqm_difference),
                interval(&g.aggregates.probability_of_improvement),
            ]);
        }
        if t.is_empty() {
            out.push_str(
                "\nAcross variants: not computed (a variant's largest return is 0, as for \
                 Pendulum's costs: no fixed scale to normalise by).\n",
            );
        } else {
            out.push_str("\nAcross variants (normalised scores; estimate [95% bootstrap CI]):\n");
            out.push_str(&t.render());
        }
    }
    out.push('\n');
    out.push_str(&wrap(
        &format!(
            "Means are over seeds of each seed's mean return over its trials, ± the half-width of \
         a {pct}% Student-t CI; A − B is paired (t on the per-seed differences) when both sides \
         hold the same seeds, eval seeds and trials, else Welch's (ν its Welch–Satterthwaite \
         degrees of freedom, read at ⌊ν⌋). A CI that covers 0 is \"no detectable difference\", \
         inconclusive when wider than ±{margin}. Across variants (rliable, Agarwal et al. \
         2021): the interquartile mean of the normalised scores of every seed on every variant \
         of the split, and P(A > B), the chance that a seed of A beats a seed of B on a \
         variant (ties ½), averaged over the variants. Normalised score: {norm}. Intervals: a \
         stratified bootstrap, {res} resamples with seed {seed}, seeds drawn with replacement \
         within each variant, A and B independently; the {int} of the resampled statistic.\n",
            pct = r.ci_percent,
            margin = r.equivalence_margin,
            norm = r.normalisation,
            res = r.bootstrap.resamples,
            seed = r.bootstrap.seed,
            int = r.bootstrap.interval,
        ),
        100,
    ));
    out
}

/// `text` broken at spaces into lines of at most `width` characters (a longer word stands
/// alone).
fn wrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        out.push_str(&line);
        out.push('\n');
    }
    out
}

fn kind_name(k: Kind) -> &'static str {
    k.as_str()
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}
