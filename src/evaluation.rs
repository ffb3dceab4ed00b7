//! Zero-shot evaluation: per trial one fresh probe, one encoder pass, one episode. No gradient
//! is computed and no parameter changes (`agent` is borrowed immutably throughout).

use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::agent::{ActionMode, Agent, AgentCache};
use crate::config::{ProbePolicy, ResolvedVariant};
use crate::env::{CartPoleParams, ParamError, ParamSpec};
use crate::error::{Error, Result};
use crate::rng::{self, Purpose};
use crate::rollout::EpisodeBatch;
use crate::stats::mean_std;

/// What the policy is given as context.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextMode {
    /// The encoder's output for this trial's probe.
    Learned,
    /// A fresh `N(0, I)` draw per trial.
    Random,
    /// All zeros.
    Zero,
    /// The encoder's output for a probe of a different variant (the farthest one).
    Mismatched,
}

impl ContextMode {
    pub const ALL: [ContextMode; 4] = [
        ContextMode::Learned,
        ContextMode::Random,
        ContextMode::Zero,
        ContextMode::Mismatched,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ContextMode::Learned => "learned",
            ContextMode::Random => "random",
            ContextMode::Zero => "zero",
            ContextMode::Mismatched => "mismatched",
        }
    }
}

/// Reusable buffers for evaluations.
#[derive(Debug, Clone, Default)]
pub struct EvalWorkspace {
    batch: EpisodeBatch,
    donor: EpisodeBatch,
    cache: AgentCache,
}

impl EvalWorkspace {
    pub fn new(agent: &Agent) -> EvalWorkspace {
        EvalWorkspace {
            cache: agent.new_cache(),
            ..Default::default()
        }
    }

    /// Contexts of the last [`EvalWorkspace::run_trials`] call, `(trials, latent_dim)`.
    pub fn contexts(&self) -> &crate::nn::Mat {
        &self.batch.z
    }
}

/// Where a trial set's episodes come from and how they are keyed.
#[derive(Debug, Clone, Copy)]
pub struct TrialSpec<'a> {
    pub params: &'a CartPoleParams,
    /// Stream key of the variant (see [`rng::name_key`]): the same variant gets the same
    /// trials whatever else is evaluated, and across context modes (paired comparisons).
    pub key: u64,
    pub trials: usize,
    pub seed: u64,
    pub purpose: Purpose,
    pub mode: ActionMode,
    pub probe_policy: ProbePolicy,
}

/// Returns of `spec.trials` episodes; `donor` is the variant whose probes feed the encoder in
/// [`ContextMode::Mismatched`].
pub fn run_trials(
    agent: &Agent,
    spec: &TrialSpec,
    context: ContextMode,
    donor: Option<(&CartPoleParams, u64)>,
    ws: &mut EvalWorkspace,
) -> Result<Vec<f64>, ParamError> {
    // The probe is always collected, so every mode consumes the same draws before the episode.
    probe_and_encode(
        agent,
        spec,
        spec.params,
        spec.key,
        &mut ws.batch,
        &mut ws.cache,
    )?;
    match context {
        ContextMode::Learned => {}
        ContextMode::Zero => ws.batch.z.fill(0.0),
        ContextMode::Random => {
            for i in 0..spec.trials {
                let mut r = rng::derive(spec.seed, Purpose::Ablation, spec.key, i as u64);
                for v in ws.batch.z.row_mut(i) {
                    *v = StandardNormal.sample(&mut r);
                }
            }
        }
        ContextMode::Mismatched => {
            // `evaluate` refuses a mismatched context without a donor; a caller of this
            // function that passes none gets the variant's own probes, i.e. `Learned`.
            let (params, key) = donor.unwrap_or((spec.params, spec.key));
            probe_and_encode(agent, spec, params, key, &mut ws.donor, &mut ws.cache)?;
            ws.batch.z.copy_from(&ws.donor.z);
        }
    }
    ws.batch.run(agent, &mut ws.cache, spec.mode, false);
    Ok(ws.batch.returns.clone())
}

/// Start `spec.trials` trials of `params` in `batch`, trial `i` drawing from the stream
/// `(spec.seed, spec.purpose, key, i)`: reset, probe, and one encoder pass for their contexts.
fn probe_and_encode(
    agent: &Agent,
    spec: &TrialSpec,
    params: &CartPoleParams,
    key: u64,
    batch: &mut EpisodeBatch,
    cache: &mut AgentCache,
) -> Result<(), ParamError> {
    batch.reset(
        (0..spec.trials).map(|i| (*params, rng::derive(spec.seed, spec.purpose, key, i as u64))),
    )?;
    batch.collect_probes(agent, spec.probe_policy, cache);
    batch.encode(agent, cache);
    Ok(())
}

/// Mean greedy return of each variant, learned context. All variants' trials run as one
/// lockstep batch (bigger matrices per step); each trial keeps its own generator, so the
/// returns equal those of [`run_trials`] per variant.
pub fn greedy_means(
    agent: &Agent,
    variants: &[ResolvedVariant],
    trials: usize,
    seed: u64,
    purpose: Purpose,
    probe_policy: ProbePolicy,
    ws: &mut EvalWorkspace,
) -> Result<Vec<f64>, ParamError> {
    let episodes = variants.iter().flat_map(|v| {
        let key = rng::name_key(&v.name);
        (0..trials).map(move |i| (v.params, rng::derive(seed, purpose, key, i as u64)))
    });
    ws.batch.reset(episodes)?;
    ws.batch.collect_probes(agent, probe_policy, &mut ws.cache);
    ws.batch.encode(agent, &mut ws.cache);
    ws.batch
        .run(agent, &mut ws.cache, ActionMode::Greedy, false);
    Ok(ws
        .batch
        .returns
        .chunks(trials.max(1))
        .map(|r| mean_std(r).0)
        .collect())
}

/// One evaluated (variant, context) cell, as printed and written by `eval` and `ablate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantResult {
    pub variant: String,
    pub split: &'static str,
    pub params: CartPoleParams,
    pub context: &'static str,
    /// Mean return over the trials.
    pub mean: f64,
    /// Population standard deviation of the return over the trials.
    pub std_over_trials: f64,
    pub min: f64,
    pub max: f64,
    pub returns: Vec<f64>,
}

impl VariantResult {
    /// `context` is the mode's name, or `"none"` for a context-free baseline's own context.
    pub fn new(v: &ResolvedVariant, context: &'static str, returns: Vec<f64>) -> VariantResult {
        let (mean, std) = mean_std(&returns);
        VariantResult {
            variant: v.name.clone(),
            split: v.split.as_str(),
            params: v.params,
            context,
            mean,
            std_over_trials: std,
            min: returns.iter().cloned().fold(f64::INFINITY, f64::min),
            max: returns.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            returns,
        }
    }
}

/// Settings shared by every trial set of one `eval`/`ablate` invocation.
#[derive(Debug, Clone, Copy)]
pub struct EvalSettings {
    pub trials: usize,
    pub seed: u64,
    pub mode: ActionMode,
    pub probe_policy: ProbePolicy,
}

impl EvalSettings {
    fn spec<'a>(&self, v: &'a ResolvedVariant) -> TrialSpec<'a> {
        TrialSpec {
            params: &v.params,
            key: rng::name_key(&v.name),
            trials: self.trials,
            seed: self.seed,
            purpose: Purpose::Eval,
            mode: self.mode,
            probe_policy: self.probe_policy,
        }
    }
}

/// The variant of `pool` farthest from `v` in (log pole mass, log length), for the
/// mismatched-context ablation; `None` when the pool has no other variant.
pub fn farthest<'a>(
    v: &ResolvedVariant,
    pool: &'a [ResolvedVariant],
) -> Option<&'a ResolvedVariant> {
    let dist = |a: &CartPoleParams, b: &CartPoleParams| {
        (a.masspole.ln() - b.masspole.ln()).powi(2) + (a.length.ln() - b.length.ln()).powi(2)
    };
    pool.iter()
        .filter(|o| o.name != v.name)
        .max_by(|a, b| dist(&a.params, &v.params).total_cmp(&dist(&b.params, &v.params)))
}

/// Every variant under every requested context mode; trials are paired across modes. A
/// mismatched context needs a donor among `donors` other than the variant itself.
pub fn evaluate(
    agent: &Agent,
    variants: &[ResolvedVariant],
    donors: &[ResolvedVariant],
    contexts: &[ContextMode],
    settings: &EvalSettings,
) -> Result<Vec<VariantResult>> {
    let mut ws = EvalWorkspace::new(agent);
    let mut out = Vec::new();
    for v in variants {
        let spec = settings.spec(v);
        for &c in contexts {
            let donor = farthest(v, donors).map(|d| (&d.params, rng::name_key(&d.name)));
            if c == ContextMode::Mismatched && donor.is_none() {
                return Err(Error::Usage(format!(
                    "a mismatched context for `{}` needs another variant to take probes from; \
                     the run's config has none",
                    v.name
                )));
            }
            let returns = run_trials(agent, &spec, c, donor, &mut ws)?;
            let label = if agent.context_free() && c == ContextMode::Learned {
                "none"
            } else {
                c.as_str()
            };
            out.push(VariantResult::new(v, label, returns));
        }
    }
    Ok(out)
}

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
    /// Why a statistic is missing, for the reader.
    pub notes: Vec<String>,
}

/// Contexts of `trials` probes per variant: rows of `(z, variant index)`.
pub fn collect_contexts(
    agent: &Agent,
    variants: &[ResolvedVariant],
    settings: &EvalSettings,
) -> Result<Vec<(Vec<f64>, usize)>, ParamError> {
    let mut ws = EvalWorkspace::new(agent);
    let mut out = Vec::new();
    for (vi, v) in variants.iter().enumerate() {
        let spec = settings.spec(v);
        probe_and_encode(
            agent,
            &spec,
            spec.params,
            spec.key,
            &mut ws.batch,
            &mut ws.cache,
        )?;
        for i in 0..spec.trials {
            out.push((ws.batch.z.row(i).to_vec(), vi));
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
    contexts: &[(Vec<f64>, usize)],
    train: &[ResolvedVariant],
    unseen: &[ResolvedVariant],
    hidden: &[&'static ParamSpec],
) -> ContextQuality {
    let l = contexts.first().map_or(0, |(z, _)| z.len());
    let mut notes = Vec::new();
    let (zs_train, zs_unseen): (Vec<_>, Vec<_>) =
        contexts.iter().partition(|(_, vi)| *vi < train.len());
    let params = |vi: usize| {
        if vi < train.len() {
            &train[vi].params
        } else {
            &unseen[vi - train.len()].params
        }
    };
    let design = |rows: &[&(Vec<f64>, usize)]| {
        nalgebra::DMatrix::from_fn(
            rows.len(),
            l + 1,
            |r, c| if c == l { 1.0 } else { rows[r].0[c] },
        )
    };
    let target = |rows: &[&(Vec<f64>, usize)], spec: &ParamSpec| {
        nalgebra::DVector::from_iterator(
            rows.len(),
            rows.iter().map(|(_, vi)| (spec.get)(params(*vi))),
        )
    };
    let distinct = |vs: &[ResolvedVariant], spec: &ParamSpec| {
        let mut values: Vec<f64> = vs.iter().map(|v| (spec.get)(&v.params)).collect();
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
    // Least squares by SVD (deterministic, rank-deficient safe), factorised once for all targets.
    let svd = enough.then(|| xt.clone().svd(true, true));
    let mut fits = Vec::new();
    for spec in hidden {
        let mut fit = ParamFit {
            param: spec.name,
            r2_train_in_sample: None,
            r2_unseen: None,
        };
        if let Some(svd) = &svd {
            let yt = target(&zs_train, spec);
            if let Ok(beta) = svd.solve(&yt, 1e-10) {
                fit.r2_train_in_sample = r_squared(&xt, &yt, &beta);
                if distinct(unseen, spec) >= 2 {
                    fit.r2_unseen = r_squared(&xu, &target(&zs_unseen, spec), &beta);
                } else if !unseen.is_empty() {
                    notes.push(format!(
                        "R² of {} on unseen variants needs two distinct unseen values",
                        spec.name
                    ));
                }
            }
        }
        fits.push(fit);
    }

    // Variance decomposition over all contexts, grouped by variant.
    let groups = train.len() + unseen.len();
    let n = contexts.len().max(1) as f64;
    let mut grand = vec![0.0; l];
    let mut means = vec![vec![0.0; l]; groups];
    let mut counts = vec![0.0f64; groups];
    for (z, g) in contexts {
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
    for (z, g) in contexts {
        for k in 0..l {
            total += (z[k] - grand[k]).powi(2);
            between += (means[*g][k] - grand[k]).powi(2);
        }
    }
    let per_variant = counts.iter().cloned().fold(f64::INFINITY, f64::min);
    let share_ok = groups >= 2 && per_variant >= 2.0 && total > 0.0;
    if !share_ok {
        notes.push("the between-variant share needs two variants with two probes each".into());
    }
    let mean_z_norm = contexts
        .iter()
        .map(|(z, _)| z.iter().map(|v| v * v).sum::<f64>().sqrt())
        .sum::<f64>()
        / n;
    ContextQuality {
        probes_per_variant: if per_variant.is_finite() {
            per_variant as usize
        } else {
            0
        },
        fits,
        between_variant_share: share_ok.then(|| between / total),
        mean_z_norm,
        notes,
    }
}

/// A grid of pole masses × half-lengths, evaluated with the learned context.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    pub masspoles: Vec<f64>,
    pub lengths: Vec<f64>,
    /// `mean[i][j]`: mean return at `masspoles[i]`, `lengths[j]`.
    pub mean: Vec<Vec<f64>>,
}

/// Mean return of `settings.trials` trials in every grid cell, other parameters from `base`.
pub fn sweep(
    agent: &Agent,
    base: &CartPoleParams,
    masspoles: &[f64],
    lengths: &[f64],
    settings: &EvalSettings,
    mut on_cell: impl FnMut(),
) -> Result<Sweep> {
    let mut ws = EvalWorkspace::new(agent);
    let mut mean = Vec::with_capacity(masspoles.len());
    for &m in masspoles {
        let mut row = Vec::with_capacity(lengths.len());
        for &l in lengths {
            let v = ResolvedVariant {
                name: format!("masspole={m},length={l}"),
                split: crate::config::Split::Custom,
                params: CartPoleParams {
                    masspole: m,
                    length: l,
                    ..*base
                },
            };
            let r = run_trials(
                agent,
                &settings.spec(&v),
                ContextMode::Learned,
                None,
                &mut ws,
            )?;
            row.push(mean_std(&r).0);
            on_cell();
        }
        mean.push(row);
    }
    Ok(Sweep {
        masspoles: masspoles.to_vec(),
        lengths: lengths.to_vec(),
        mean,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn batched_greedy_means_equal_per_variant_trials() {
        let config = Config::from_json(
            r#"{"train_variants": [{"name": "a", "params": {"masspole": 0.05}},
                                   {"name": "b", "params": {"length": 0.9}}],
                "agent": {"encoder_hidden": [8], "policy_hidden": [8]}}"#,
        );
        let config = config.unwrap();
        let mut init = rng::derive(0, Purpose::Init, 0, 0);
        let agent = Agent::new(&config.agent, 1.0, &mut init);
        let vs = config.variants(true, false);
        let mut ws = EvalWorkspace::new(&agent);
        let batched = greedy_means(
            &agent,
            &vs,
            7,
            3,
            Purpose::Eval,
            ProbePolicy::Random,
            &mut ws,
        )
        .unwrap();
        for (v, m) in vs.iter().zip(&batched) {
            let spec = TrialSpec {
                params: &v.params,
                key: rng::name_key(&v.name),
                trials: 7,
                seed: 3,
                purpose: Purpose::Eval,
                mode: ActionMode::Greedy,
                probe_policy: ProbePolicy::Random,
            };
            let r = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
            assert_eq!(mean_std(&r).0, *m);
        }
    }

    /// A constructed case with known answers: z = (masspole, ±1 noise) carries masspole
    /// exactly (R² 1, in and out of sample) and nothing of length (R² 0).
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
                contexts.push((vec![v.params.masspole, noise], vi));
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
    }

    #[test]
    fn ablation_modes_share_trials_and_differ_only_in_context() {
        let config = Config::from_json(
            r#"{"train_variants": [{"name": "a"}], "agent": {"encoder_hidden": [8], "policy_hidden": [8]}}"#,
        )
        .unwrap();
        let mut init = rng::derive(0, Purpose::Init, 0, 0);
        let agent = Agent::new(&config.agent, 1.0, &mut init);
        let v = &config.variants(true, false)[0];
        let spec = TrialSpec {
            params: &v.params,
            key: rng::name_key(&v.name),
            trials: 4,
            seed: 1,
            purpose: Purpose::Eval,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
        };
        let mut ws = EvalWorkspace::new(&agent);
        run_trials(&agent, &spec, ContextMode::Zero, None, &mut ws).unwrap();
        assert!(ws.contexts().as_slice().iter().all(|&z| z == 0.0));
        run_trials(&agent, &spec, ContextMode::Random, None, &mut ws).unwrap();
        let random = ws.contexts().clone();
        let norm: f64 = random.as_slice().iter().map(|z| z * z).sum::<f64>() / 4.0;
        assert!(
            norm > 1.0,
            "N(0, I) draws in 8 dims have squared norm ≈ 8, got {norm}"
        );
        run_trials(&agent, &spec, ContextMode::Random, None, &mut ws).unwrap();
        assert_eq!(
            &random,
            ws.contexts(),
            "random contexts are seeded per trial"
        );
    }
}
