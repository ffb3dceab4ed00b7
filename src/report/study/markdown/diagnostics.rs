//! The report's sections after the comparisons: how each mode trained, what its context
//! carries (R²), and the sweep.

use super::{ci, code, header, row};
use crate::env::EnvKind;
use crate::report::study::schema::*;

/// Episodes and seconds to solve per mode.
pub(super) fn training_section(s: &Study, out: &mut String) {
    out.push_str("## Training: episodes and seconds to solve (over the seeds that solved)\n\n");
    out.push_str(&header(&[
        "mode",
        "solved",
        "episodes: median",
        "mean ± CI",
        "range",
        "seconds: median",
        "mean ± CI",
        "range",
    ]));
    for m in &s.modes {
        let t = &m.training;
        // `whole`: episode counts, printed without decimals where they are whole (a median
        // of an even count may end in .5; a mean is a mean).
        let stats = |st: &Option<SolveStats>, d: usize, whole: bool| -> [String; 3] {
            let v = |x: f64| {
                if whole && x.fract() == 0.0 {
                    format!("{x:.0}")
                } else {
                    format!("{x:.d$}")
                }
            };
            match st {
                Some(st) => [
                    v(st.median),
                    ci(st.mean, st.ci95, d),
                    format!("{}–{}", v(st.min), v(st.max)),
                ],
                None => ["–".into(), "–".into(), "–".into()],
            }
        };
        let mut cells = vec![m.mode.clone(), format!("{}/{}", t.solved, t.n_seeds)];
        cells.extend(stats(&t.episodes, 1, true));
        cells.extend(stats(&t.seconds, 3, false));
        out.push_str(&row(&cells));
    }
    out.push_str(&format!(
        "\nSeconds are wall-clock training time of each seed; {}\n\n",
        how_trained(s)
    ));
}

/// How the seeds shared the machine while training, from the modes' recorded sessions.
fn how_trained(s: &Study) -> String {
    let threads: Vec<usize> = s
        .modes
        .iter()
        .flat_map(|m| m.training.threads.iter().copied())
        .collect();
    let sharded = s.modes.iter().any(|m| m.training.sharded);
    let most = threads.iter().copied().max();
    // One seed trains on one thread: a mode of fewer seeds than threads ran fewer at once.
    let at_once = most.map(|t| t.min(s.n_seeds.max(1)));
    let base = match at_once {
        None => "how many trained at once is not recorded, so they may depend on the machine's \
                 load"
            .to_string(),
        Some(1) => "the seeds trained one at a time (`--threads 1`)".to_string(),
        Some(n) => format!(
            "up to {n} seeds trained at once (`--threads {}`), sharing the machine's cores, so \
             they depend on its load",
            most.unwrap_or(n)
        ),
    };
    if sharded {
        format!("{base}; it was trained in shards, which may also have run side by side.")
    } else {
        format!("{base}.")
    }
}

/// R² of the linear probe z → hidden parameter per mode.
pub(super) fn quality_section(s: &Study, out: &mut String) {
    out.push_str("## Context quality (R² of a linear probe z → hidden parameter)\n\n");
    out.push_str(
        "Fitted on the training variants' probes (in-sample, so optimistic) and applied to the \
         unseen variants' (out of sample); mean ± CI over seeds.\n\n",
    );
    out.push_str(&header(&[
        "mode",
        "parameter",
        "in-sample (training)",
        "unseen",
    ]));
    for m in &s.modes {
        if m.context_r2.is_empty() {
            out.push_str(&row(&[
                m.mode.clone(),
                "–".into(),
                "z is 0 by construction".into(),
                "–".into(),
            ]));
        }
        for r in &m.context_r2 {
            let st = |v: &Option<Stat>| {
                v.as_ref().map_or_else(
                    || "n/a".to_string(),
                    |v| format!("{} ({} seeds)", ci(v.mean, v.ci95, 3), v.n_seeds),
                )
            };
            out.push_str(&row(&[
                m.mode.clone(),
                code(&r.param),
                st(&r.train_in_sample),
                st(&r.unseen),
            ]));
        }
    }
    let missing = s.modes.iter().flat_map(|m| &m.context_r2);
    if missing
        .into_iter()
        .any(|r| r.train_in_sample.is_none() || r.unseen.is_none())
    {
        out.push_str(
            "\n`n/a`: no seed could fit it — the fit needs more probes of the training variants \
             than twice the latent dimension (raise `--trials`), and an unseen cell needs unseen \
             variants.\n",
        );
    }
    out.push('\n');
}

/// The sweep per mode, one line per slice.
pub(super) fn sweep_section(s: &Study, out: &mut String) {
    if s.env_kind != EnvKind::CartPole.name() {
        out.push_str(&format!(
            "## Sweep\n\n\
             None: the sweep is over CartPole's pole mass and half-length, and this config's \
             `env.kind` is \"{}\". Evaluate other values of its hidden parameters over a \
             mode's seeds: `metarl eval --run DIR/<mode> --variant NAME=VALUE,…`.\n\n",
            s.env_kind
        ));
        return;
    }
    out.push_str("## Pole-mass × half-length sweep\n\n");
    for m in &s.modes {
        let Some(first) = &m.sweep else {
            out.push_str(&format!("- {}: not swept.\n", m.mode));
            continue;
        };
        for w in std::iter::once(first).chain(&m.other_sweeps) {
            let (m0, m1) = (w.masspoles.first(), w.masspoles.last());
            let (l0, l1) = (w.lengths.first(), w.lengths.last());
            let c = &w.seed_cells_above_threshold;
            let at = if w.fixed.is_empty() {
                format!("force_mag {}", w.force_mag)
            } else {
                let f: Vec<String> = w
                    .fixed
                    .iter()
                    .map(|p| format!("{} {}", p.param, p.value))
                    .collect();
                f.join(", ")
            };
            out.push_str(&format!(
                "- {}, {at}: {} × {} cells (pole mass {:.2}–{:.2} kg, half-length {:.2}–{:.2} m, \
                 log-spaced), {} trials per cell and seed, every seed swept ({} seeds). Cell by \
                 cell over seeds: {} of {} cells above {}, mean over cells {:.1}. Cells above {} \
                 per seed: {:.1}",
                m.mode,
                w.n_masspoles,
                w.n_lengths,
                m0.copied().unwrap_or(f64::NAN),
                m1.copied().unwrap_or(f64::NAN),
                l0.copied().unwrap_or(f64::NAN),
                l1.copied().unwrap_or(f64::NAN),
                s.trials,
                w.seeds.len(),
                w.cells_above_threshold,
                w.cells,
                s.threshold,
                w.mean_over_cells,
                s.threshold,
                c.mean
            ));
            match c.ci95 {
                Some(ci95) => out.push_str(&format!(" ± {ci95:.1}.\n")),
                None => out.push_str(".\n"),
            }
        }
    }
    out.push('\n');
}
