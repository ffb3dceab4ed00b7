//! Every figure's data is in a CSV beside it, and the figures say what they show: the solved
//! threshold on each return plot, what the error bars are, colour bars where colour is a value.

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::{default_config, ok};
use metarl::report::figures::{pca_2d, solved_label};

/// A CSV as (header, rows); every row must have the header's number of cells.
fn read_csv(path: &Path) -> (Vec<String>, Vec<HashMap<String, String>>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(rec.len(), header.len(), "{}: ragged row", path.display());
            header
                .iter()
                .cloned()
                .zip(rec.iter().map(str::to_string))
                .collect()
        })
        .collect();
    (header, rows)
}

fn svg(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The contents of the SVG's `<text>` elements, trimmed.
fn texts(svg: &str) -> Vec<&str> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            Some(body[..body.find("</text>")?].trim())
        })
        .collect()
}

/// A text element of the SVG reads exactly `text`.
fn has_text(svg: &str, text: &str) -> bool {
    texts(svg).contains(&text)
}

fn f(row: &HashMap<String, String>, k: &str) -> f64 {
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("{k} = `{}`", row[k]))
}

/// The multi-seed training curve is the mean over seeds of their `train.csv` returns, each
/// seed counting with its last batch at or before an episode count (kept after it stopped).
#[test]
fn the_multi_seed_training_curve_is_the_mean_of_the_seeds_train_csv() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    ok(
        d,
        &[
            "train", "--config", cfg, "--out", "m", "--seeds", "0..5", "-q",
        ],
    );
    let (header, rows) = read_csv(&d.join("m/training_curve.csv"));
    assert_eq!(
        header,
        [
            "config",
            "episodes",
            "variant",
            "n_seeds",
            "seeds_training",
            "mean_return",
            "sd",
            "ci95_half_width",
            "min",
            "max"
        ]
    );
    let seeds: Vec<Vec<HashMap<String, String>>> = (0..5)
        .map(|s| read_csv(&d.join(format!("m/seed-{s}/train.csv"))).1)
        .collect();
    let last_episodes: Vec<f64> = seeds
        .iter()
        .map(|t| f(t.last().unwrap(), "episodes"))
        .collect();
    let longest = last_episodes.iter().cloned().fold(0.0, f64::max);
    assert!(
        last_episodes.iter().any(|&e| e < longest),
        "a seed stops early in this run, so the carried-forward value is exercised: {last_episodes:?}"
    );
    let variants = ["light", "medium", "heavy"];
    assert_eq!(rows.len() % variants.len(), 0);
    let mut stopped_seen = false;
    for row in &rows {
        let x = f(row, "episodes");
        let col = format!("return_{}", row["variant"]);
        let values: Vec<f64> = seeds
            .iter()
            .filter_map(|t| t.iter().rev().find(|r| f(r, "episodes") <= x))
            .map(|r| f(r, &col))
            .collect();
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        assert_eq!(f(row, "n_seeds") as usize, values.len(), "{row:?}");
        assert!(
            (f(row, "mean_return") - mean).abs() < 1e-9,
            "{row:?}: {mean}"
        );
        let min = values.iter().cloned().fold(f64::INFINITY, f64::min);
        assert_eq!(f(row, "min"), min, "{row:?}");
        let training = last_episodes.iter().filter(|&&e| e >= x).count();
        assert_eq!(f(row, "seeds_training") as usize, training, "{row:?}");
        stopped_seen |= training < 5;
        assert!(f(row, "ci95_half_width") > 0.0 || values.iter().all(|&v| v == mean));
    }
    assert!(stopped_seen);
    let s = svg(&d.join("m/training_curve.svg"));
    assert!(
        has_text(&s, &solved_label(195.0)),
        "threshold in the legend"
    );
    assert!(
        has_text(
            &s,
            "band: 95% CI over seeds (n = 5), clipped to the seeds&apos; range; a seed that stopped keeps its last value"
        ),
        "the band is named"
    );
    assert!(has_text(
        &svg(&d.join("m/seed-0/training_curve.svg")),
        &solved_label(195.0)
    ));

    // Multi-seed evaluation: CIs over seeds, named so.
    ok(d, &["eval", "--run", "m", "--trials", "3", "-q"]);
    let s = svg(&d.join("m/eval-train-unseen.svg"));
    assert!(has_text(&s, &solved_label(195.0)));
    assert!(has_text(
        &s,
        "error bars: 95% CI over seeds (n = 5), clipped to the possible returns"
    ));
}

/// `context_pca.csv` holds each probe's z and the principal components drawn from them; the
/// figure has a colour bar per hidden parameter; single-run figures name their error bars
/// and show the threshold.
#[test]
fn single_run_figures_show_the_threshold_and_the_pca_has_its_data() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cfg = default_config();
    let cfg = cfg.to_str().unwrap();
    ok(d, &["train", "--config", cfg, "--out", "r", "-q"]);
    ok(
        d,
        &[
            "eval",
            "--run",
            "r",
            "--trials",
            "4",
            "--sweep",
            "--sweep-masspole",
            "0.05:0.2:3",
            "--sweep-length",
            "0.3:0.6:3",
            "-q",
        ],
    );
    let (header, rows) = read_csv(&d.join("r/context_pca.csv"));
    let zcols: Vec<&String> = header.iter().filter(|h| h.starts_with('z')).collect();
    assert!(!zcols.is_empty());
    // Six variants (three training, three unseen) × four probes.
    assert_eq!(rows.len(), 24);
    let zs: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| zcols.iter().map(|k| f(r, k)).collect())
        .collect();
    for (row, (a, b)) in rows.iter().zip(pca_2d(&zs)) {
        assert_eq!((f(row, "pc1"), f(row, "pc2")), (a, b), "{row:?}");
    }
    // (masspole, split) of each variant of the config.
    let of: HashMap<&str, (f64, &str)> = [
        ("light", (0.05, "train")),
        ("medium", (0.1, "train")),
        ("heavy", (0.2, "train")),
        ("medium-heavy", (0.15, "unseen")),
        ("feather", (0.03, "unseen")),
        ("very-heavy", (0.3, "unseen")),
    ]
    .into();
    for row in &rows {
        let (m, split) = of[row["variant"].as_str()];
        assert_eq!(
            (f(row, "masspole"), row["split"].as_str()),
            (m, split),
            "{row:?}"
        );
    }
    let s = svg(&d.join("r/context_pca.svg"));
    for text in [
        "coloured by variant",
        "coloured by masspole",
        "masspole (kg)",
        "coloured by length",
        "length (m)",
    ] {
        assert!(has_text(&s, text), "context_pca.svg: no `{text}`");
    }

    let sw = svg(&d.join("r/sweep.svg"));
    // The colour scale starts near the lowest cell (`mean return (colour; from 5, …)`).
    assert!(
        texts(&sw)
            .iter()
            .any(|t| t.starts_with("mean return (colour")),
        "sweep.svg: no colour bar title"
    );
    for text in [
        "solved 195",
        "training variant",
        "unseen variant",
        "light",
        // Off the grid (masspole 0.03 and 0.3 of 0.05..0.2): named beside it, not drawn.
        "off this grid:",
        "feather",
        "very-heavy",
        // Log axes ticked at round values.
        "0.05",
        "0.1",
        "0.2",
        "0.3",
        "0.4",
    ] {
        assert!(has_text(&sw, text), "sweep.svg: no `{text}`");
    }
    // Only the on-grid variants are marked: three circles' worth of labels with a halo (9
    // copies each), none for the off-grid ones.
    let halo_copies = |name: &str| texts(&sw).iter().filter(|t| **t == name).count();
    assert_eq!(halo_copies("medium"), 9);
    assert_eq!(
        halo_copies("feather"),
        1,
        "feather is off the grid, named once"
    );

    let s = svg(&d.join("r/eval-train-unseen.svg"));
    assert!(has_text(&s, &solved_label(195.0)));
    assert!(has_text(
        &s,
        "error bars: ± 1 std over trials, clipped to the trials&apos; range"
    ));
    ok(d, &["ablate", "--run", "r", "--trials", "3", "-q"]);
    let s = svg(&d.join("r/ablation-train-unseen.svg"));
    assert!(has_text(&s, &solved_label(195.0)));
    assert!(has_text(
        &s,
        "error bars: ± 1 std over trials, clipped to the trials&apos; range"
    ));
    ok(
        d,
        &[
            "adapt", "shots", "--run", "r", "--trials", "2", "--values", "1,2", "-q",
        ],
    );
    let s = svg(&d.join("r/adapt-shots-train-unseen.svg"));
    assert!(has_text(&s, &solved_label(195.0)));
    assert!(has_text(&s, "no error bars: one seed has no CI over seeds"));
    assert!(has_text(
        &svg(&d.join("r/training_curve.svg")),
        &solved_label(195.0)
    ));
}
