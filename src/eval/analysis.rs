//! What the context carries: contexts of many probes, linear-probe R² per hidden parameter,
//! the between-variant share of z's variance, and a probabilistic encoder's posterior width
//! as transitions accumulate.

use serde::Serialize;

use super::trials::{probe_and_encode, EvalSettings, EvalWorkspace};
use crate::agent::{Agent, EncoderCache};
use crate::config::ResolvedVariant;
use crate::env::{EnvParams, ParamRef};
use crate::nn::Mat;

/// How well a linear probe from `z` recovers one hidden parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamFit {
    pub param: &'static str,
    /// R² of the least-squares probe `[z, 1] → param` on the training variants' probes it was
    /// fitted on (in-sample, so optimistic); `None` when there are too few probes.
    pub r2_train_in_sample: Option<f64>,
    /// The same probe applied to unseen variants' probes (out of sample); `None` unless the
    /// unseen variants take at least two distinct values of the parameter.
    pub r2_unseen: Option<f64>,
}

/// How much of the hidden parameters the context carries.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContextQuality {
    /// Probes per variant the numbers are computed from.
    pub probes_per_variant: usize,
    /// One fit per hidden parameter (the fields that differ across training variants).
    pub fits: Vec<ParamFit>,
    /// Share of z's total variance that lies between variants (1 = z identifies the variant,
    /// 0 = z varies only with the probe's randomness), over training and unseen variants;
    /// `None` with fewer than two variants or two probes each.
    pub between_variant_share: Option<f64>,
    /// Mean norm of z.
    pub mean_z_norm: f64,
    /// A probabilistic encoder's posterior σ by transitions seen ([`posterior_widths`]);
    /// empty (and not serialised) for a deterministic one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub posterior_sigma: Vec<PosteriorWidth>,
    /// Why a statistic is missing, for the reader.
    pub notes: Vec<String>,
}

/// One probe's context, with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Context {
    pub z: Vec<f64>,
    /// Index of its variant in the list it was collected from.
    pub variant: usize,
    /// The parameters it ran with (as drawn, for a ranged variant).
    pub params: EnvParams,
}

/// Contexts of `trials` probes per variant.
pub fn collect_contexts(
    agent: &Agent,
    variants: &[ResolvedVariant],
    settings: &EvalSettings,
) -> crate::error::Result<Vec<Context>> {
    let mut ws = EvalWorkspace::new(agent);
    let mut out = Vec::new();
    for (vi, v) in variants.iter().enumerate() {
        settings.check_stop()?;
        let spec = settings.spec(v);
        probe_and_encode(
            agent,
            &spec,
            spec.variant,
            spec.key,
            &mut ws.batch,
            &mut ws.cache,
        )?;
        for i in 0..spec.trials {
            out.push(Context {
                z: ws.batch.z.row(i).to_vec(),
                variant: vi,
                params: ws.batch.envs[i].params(),
            });
        }
    }
    Ok(out)
}

/// R² of predictions `x·beta` of `y`; `None` when `y` is (numerically) constant.
fn r_squared(
    x: &nalgebra::DMatrix<f64>,
    y: &nalgebra::DVector<f64>,
    beta: &nalgebra::DVector<f64>,
) -> Option<f64> {
    let mean = y.mean();
    let ss_tot: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
    let ss_res: f64 = (y - x * beta).iter().map(|v| v * v).sum();
    (ss_tot > 1e-12 * y.len() as f64 * mean.abs().max(1.0).powi(2)).then(|| 1.0 - ss_res / ss_tot)
}

/// Linear-probe R² per hidden parameter and the variance decomposition (see
/// [`ContextQuality`]) of `contexts` from [`collect_contexts`] over `train` followed by
/// `unseen`: variant index `i < train.len()` is training variant `i`, the rest are unseen.
pub fn context_quality(
    contexts: &[Context],
    train: &[ResolvedVariant],
    unseen: &[ResolvedVariant],
    hidden: &[ParamRef],
) -> ContextQuality {
    let mut notes = Vec::new();
    let fits = linear_probes(contexts, train, unseen, hidden, &mut notes);
    let groups = train.len() + unseen.len();
    let (share, per_variant) = between_variant_share(contexts, groups);
    if share.is_none() {
        notes.push(
            "no between-variant share: it needs two variants with two probes each and a finite z"
                .into(),
        );
    }
    let n = contexts.len().max(1) as f64;
    let mean_z_norm = contexts
        .iter()
        .map(|c| c.z.iter().map(|v| v * v).sum::<f64>().sqrt())
        .sum::<f64>()
        / n;
    ContextQuality {
        probes_per_variant: per_variant,
        fits,
        between_variant_share: share,
        mean_z_norm,
        posterior_sigma: Vec::new(),
        notes,
    }
}

/// The transition counts at which a posterior's width is reported (up to the probe's length).
pub const POSTERIOR_TRANSITIONS: [usize; 5] = [1, 2, 4, 8, 15];

/// A probabilistic encoder's posterior width after the first `transitions` of each probe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PosteriorWidth {
    pub transitions: usize,
    /// Posterior σ averaged over the probes of every variant and the latent dimensions.
    pub mean_sigma: f64,
}

/// For a probabilistic encoder, the mean posterior σ from the first `k` transitions of each
/// probe — the probes [`collect_contexts`] sees for `variants` — for every `k` of
/// [`POSTERIOR_TRANSITIONS`] below the probe's length and the whole probe; empty for a
/// deterministic encoder (and the context-free baseline).
pub fn posterior_widths(
    agent: &Agent,
    variants: &[ResolvedVariant],
    settings: &EvalSettings,
) -> crate::error::Result<Vec<PosteriorWidth>> {
    let Some(encoder) = agent.encoder().filter(|e| e.is_probabilistic()) else {
        return Ok(Vec::new());
    };
    // With N shots the probes are joined: up to N · probe_steps transitions.
    let steps = agent.probe_steps() * settings.shots.max(1);
    let per = encoder.per_step();
    let mut ks: Vec<usize> = POSTERIOR_TRANSITIONS
        .into_iter()
        .filter(|&k| k < steps)
        .collect();
    ks.push(steps);
    let (mut sums, mut count) = (vec![0.0; ks.len()], 0);
    let mut ws = EvalWorkspace::new(agent);
    let mut cache = EncoderCache::default();
    for v in variants {
        settings.check_stop()?;
        let spec = settings.spec(v);
        probe_and_encode(
            agent,
            &spec,
            spec.variant,
            spec.key,
            &mut ws.batch,
            &mut ws.cache,
        )?;
        let features = &ws.batch.features;
        for (&k, sum) in ks.iter().zip(&mut sums) {
            let rows = features.rows();
            let prefix = (0..rows).flat_map(|r| features.row(r)[..k * per].iter().copied());
            let prefix = Mat::from_rows(rows, k * per, prefix.collect());
            encoder.forward(&prefix, None, &mut cache);
            let (_, sigma) = encoder.posterior(&cache).expect("a probabilistic encoder");
            *sum += sigma.as_slice().iter().sum::<f64>();
        }
        count += features.rows() * agent.latent_dim();
    }
    Ok(ks
        .into_iter()
        .zip(sums)
        .map(|(transitions, sum)| PosteriorWidth {
            transitions,
            mean_sigma: sum / count.max(1) as f64,
        })
        .collect())
}

/// One least-squares probe `[z, 1] → param` per hidden parameter, fitted on the training
/// variants' contexts and applied to the unseen ones; why a number is missing goes to `notes`.
fn linear_probes(
    contexts: &[Context],
    train: &[ResolvedVariant],
    unseen: &[ResolvedVariant],
    hidden: &[ParamRef],
    notes: &mut Vec<String>,
) -> Vec<ParamFit> {
    let l = contexts.first().map_or(0, |c| c.z.len());
    let (zs_train, zs_unseen): (Vec<_>, Vec<_>) =
        contexts.iter().partition(|c| c.variant < train.len());
    let design = |rows: &[&Context]| {
        nalgebra::DMatrix::from_fn(
            rows.len(),
            l + 1,
            |r, c| if c == l { 1.0 } else { rows[r].z[c] },
        )
    };
    let target = |rows: &[&Context], spec: ParamRef| {
        nalgebra::DVector::from_iterator(rows.len(), rows.iter().map(|c| spec.get(&c.params)))
    };
    let distinct = |rows: &[&Context], spec: ParamRef| {
        let mut values: Vec<f64> = rows.iter().map(|c| spec.get(&c.params)).collect();
        values.sort_by(f64::total_cmp);
        values.dedup();
        values.len()
    };
    // An in-sample fit of l + 1 coefficients needs well more rows than that to mean anything.
    let needed = 2 * (l + 1);
    let enough = zs_train.len() >= needed;
    if !enough {
        notes.push(format!(
            "R² on training variants needs at least {needed} probes (2 × (latent_dim + 1)), got \
             {}; raise --trials",
            zs_train.len()
        ));
    }
    let xt = design(&zs_train);
    let xu = design(&zs_unseen);
    let finite = xt.iter().chain(xu.iter()).all(|v| v.is_finite());
    if !finite {
        notes.push("z is not finite (a diverged agent?): no R²".into());
    }
    // Least squares by SVD (deterministic, rank-deficient safe), factorised once for all
    // targets; bounded iterations, as an SVD that cannot converge must not hang evaluation.
    let svd = (enough && finite)
        .then(|| xt.clone().try_svd(true, true, f64::EPSILON, 10_000))
        .flatten();
    let mut fits = Vec::new();
    for spec in hidden {
        let mut fit = ParamFit {
            param: spec.name(),
            r2_train_in_sample: None,
            r2_unseen: None,
        };
        if let Some(svd) = &svd {
            let yt = target(&zs_train, *spec);
            if let Ok(beta) = svd.solve(&yt, 1e-10) {
                fit.r2_train_in_sample = r_squared(&xt, &yt, &beta);
                if distinct(&zs_unseen, *spec) >= 2 {
                    fit.r2_unseen = r_squared(&xu, &target(&zs_unseen, *spec), &beta);
                } else if !unseen.is_empty() {
                    notes.push(format!(
                        "R² of {} on unseen variants needs two distinct unseen values",
                        spec.name()
                    ));
                }
            }
        }
        fits.push(fit);
    }
    fits
}

/// Share of the contexts' total variance between the `groups` variants' means, and the
/// fewest probes any variant has; `None` with fewer than two variants or two probes each.
fn between_variant_share(contexts: &[Context], groups: usize) -> (Option<f64>, usize) {
    let l = contexts.first().map_or(0, |c| c.z.len());
    let n = contexts.len().max(1) as f64;
    let mut grand = vec![0.0; l];
    let mut means = vec![vec![0.0; l]; groups];
    let mut counts = vec![0.0f64; groups];
    for Context { z, variant: g, .. } in contexts {
        counts[*g] += 1.0;
        for k in 0..l {
            grand[k] += z[k] / n;
            means[*g][k] += z[k];
        }
    }
    for (m, c) in means.iter_mut().zip(&counts) {
        m.iter_mut().for_each(|v| *v /= c.max(1.0f64));
    }
    let (mut total, mut between) = (0.0, 0.0);
    for Context { z, variant: g, .. } in contexts {
        for k in 0..l {
            total += (z[k] - grand[k]).powi(2);
            between += (means[*g][k] - grand[k]).powi(2);
        }
    }
    let per_variant = counts.iter().cloned().fold(f64::INFINITY, f64::min);
    let per_variant = if per_variant.is_finite() {
        per_variant as usize
    } else {
        0
    };
    let ok = groups >= 2 && per_variant >= 2 && total > 0.0 && (between / total).is_finite();
    (ok.then(|| between / total), per_variant)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn context_quality_recovers_known_r_squared() {
        let config = Config::from_json(
            r#"{"train_variants": [
                 {"name": "a", "params": {"masspole": 0.1, "length": 0.4}},
                 {"name": "b", "params": {"masspole": 0.2, "length": 0.4}},
                 {"name": "c", "params": {"masspole": 0.1, "length": 0.6}},
                 {"name": "d", "params": {"masspole": 0.2, "length": 0.6}}],
               "unseen_variants": [
                 {"name": "u", "params": {"masspole": 0.15, "length": 0.5}},
                 {"name": "v", "params": {"masspole": 0.25, "length": 0.5}}]}"#,
        )
        .unwrap();
        let (train, unseen) = (config.variants(true, false), config.variants(false, true));
        let all: Vec<&ResolvedVariant> = train.iter().chain(&unseen).collect();
        let mut contexts = Vec::new();
        for (vi, v) in all.iter().enumerate() {
            for k in 0..6 {
                let noise = if k % 2 == 0 { 1.0 } else { -1.0 };
                contexts.push(Context {
                    z: vec![v.params.cartpole().masspole, noise],
                    variant: vi,
                    params: v.params,
                });
            }
        }
        let q = context_quality(&contexts, &train, &unseen, &config.hidden_params());
        let fit = |name: &str| q.fits.iter().find(|f| f.param == name).unwrap().clone();
        let m = fit("masspole");
        assert!((m.r2_train_in_sample.unwrap() - 1.0).abs() < 1e-9, "{m:?}");
        assert!((m.r2_unseen.unwrap() - 1.0).abs() < 1e-9, "{m:?}");
        let l = fit("length");
        assert!(l.r2_train_in_sample.unwrap().abs() < 1e-9, "{l:?}");
        assert_eq!(l.r2_unseen, None, "one unseen length value: no R²");
        // Between-variant variance: only z[0] differs between variants.
        let share = q.between_variant_share.unwrap();
        assert!(share > 0.0 && share < 0.01, "{share}");
        // Too few probes for the fit: withheld, with a note.
        let few: Vec<_> = contexts.iter().step_by(6).cloned().collect();
        let q = context_quality(&few, &train, &unseen, &config.hidden_params());
        assert_eq!(q.fits[0].r2_train_in_sample, None);
        assert!(q.notes[0].contains("raise --trials"));
        // A diverged agent's infinite contexts: no statistic, a note, and no endless SVD.
        let mut inf = contexts.clone();
        inf[0].z[0] = f64::INFINITY;
        let q = context_quality(&inf, &train, &unseen, &config.hidden_params());
        assert!(q.fits.iter().all(|f| f.r2_train_in_sample.is_none()));
        assert_eq!(q.between_variant_share, None);
        assert!(
            q.notes.iter().any(|n| n.contains("not finite")),
            "{:?}",
            q.notes
        );
        let rows: Vec<Vec<f64>> = inf.iter().map(|c| c.z.clone()).collect();
        assert!(crate::report::figures::pca_2d(&rows)
            .iter()
            .all(|p| *p == (0.0, 0.0)));
    }

    /// A PEARL agent's posterior narrows with every transition it reads; the reported counts
    /// stop at the probe's length; deterministic encoders report nothing.
    #[test]
    fn posterior_widths_shrink_with_transitions() {
        use crate::agent::ActionMode;
        use crate::config::ProbePolicy;
        let json = |encoder: &str| {
            let c = Config::from_json(&format!(
                r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"length": 0.8}}}}],
                    "agent": {{"encoder": "{encoder}", "probe_steps": 5, "latent_dim": 2,
                              "encoder_hidden": [6], "encoder_head_init": 1.0}}}}"#
            ))
            .unwrap();
            c.validate().unwrap();
            c
        };
        let settings = EvalSettings {
            trials: 4,
            seed: 1,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: None,
        };
        let config = json("pearl");
        let agent = Agent::new(&config, 0);
        let vs = config.variants(true, false);
        let w = posterior_widths(&agent, &vs, &settings).unwrap();
        let ks: Vec<usize> = w.iter().map(|w| w.transitions).collect();
        assert_eq!(ks, [1, 2, 4, 5]);
        assert!(
            w.windows(2).all(|p| p[1].mean_sigma < p[0].mean_sigma),
            "{w:?}"
        );
        let config = json("set");
        let agent = Agent::new(&config, 0);
        assert!(posterior_widths(&agent, &vs, &settings).unwrap().is_empty());
    }
}
