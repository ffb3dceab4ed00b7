//! Tests of `results.rs` (a child module).

use super::*;

fn cell(variant: &str, split: &'static str, means: &[f64]) -> SeedsCell {
    SeedsCell {
        variant: variant.into(),
        split,
        context: "learned",
        params: CartPoleParams::default().into(),
        per_seed: means
            .iter()
            .enumerate()
            .map(|(i, &m)| (i as u64, i as u64, m))
            .collect(),
        over_seeds: OverSeeds::of(means).unwrap(),
    }
}

/// The worst variant is taken within each seed (mean of the per-seed minima: 100), not as
/// the lowest mean over seeds (150), and per split.
#[test]
fn worst_variant_is_taken_per_seed_and_split() {
    let cells = [
        cell("a", "unseen", &[100.0, 200.0]),
        cell("b", "unseen", &[200.0, 100.0]),
        cell("c", "train", &[10.0, 20.0]),
    ];
    let w = splits_over_seeds(&cells, "learned");
    assert_eq!(w.len(), 2);
    assert_eq!((w[0].split, w[0].worst_variant_mean.mean), ("train", 15.0));
    assert_eq!(
        (w[1].split, w[1].worst_variant_mean.mean),
        ("unseen", 100.0)
    );
    assert!(splits_over_seeds(&cells, "zero").is_empty());
}

/// The mean over a split's variants is taken within each seed, then over the seeds: seed
/// means 100 and 200 on the unseen split (its variants' own means over seeds are 100, 250
/// and 100: another spread), 150 over the seeds.
#[test]
fn the_variants_mean_is_taken_per_seed_then_over_seeds() {
    let cells = [
        cell("a", "unseen", &[100.0, 100.0]),
        cell("b", "unseen", &[200.0, 300.0]),
        cell("c", "unseen", &[0.0, 200.0]),
        cell("d", "train", &[10.0, 20.0]),
    ];
    let w = splits_over_seeds(&cells, "learned");
    let unseen = &w[1].variants_mean;
    assert_eq!(
        (w[1].split, unseen.mean, unseen.min, unseen.max),
        ("unseen", 150.0, 100.0, 200.0)
    );
    assert_eq!(
        (w[0].variants_mean.min, w[0].variants_mean.max),
        (10.0, 20.0)
    );
}

/// R² pairs seeds by parameter and summarises only the seeds where a value exists.
#[test]
fn r2_over_seeds_skips_missing_values() {
    use crate::eval::{ContextQuality, ParamFit};
    let q = |train: f64, unseen: Option<f64>| ContextQuality {
        probes_per_variant: 20,
        fits: vec![ParamFit {
            param: "masspole",
            r2_train_in_sample: Some(train),
            r2_unseen: unseen,
        }],
        between_variant_share: None,
        mean_z_norm: 0.0,
        posterior_sigma: Vec::new(),
        notes: Vec::new(),
    };
    let r = r2_over_seeds(&[q(0.5, Some(0.2)), q(0.7, None), q(0.9, Some(0.4))]);
    assert_eq!(r.len(), 1);
    let t = r[0].train_in_sample.as_ref().unwrap();
    assert_eq!((t.n_seeds, (t.mean * 1e12).round() / 1e12), (3, 0.7));
    let u = r[0].unseen.as_ref().unwrap();
    assert_eq!((u.n_seeds, (u.mean * 1e12).round() / 1e12), (2, 0.3));
    assert!(r2_over_seeds(&[]).is_empty());
    assert!(seeds_summary_text(&SeedsSummary {
        worst: vec![],
        context_r2: r
    })
    .contains("masspole   train (in-sample) 0.700 ± "));
}
