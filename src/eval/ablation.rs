//! Evaluation under context modes: the learned context and its ablations (random, zero,
//! mismatched), on the same trials.

use serde::Serialize;

use super::trials::{run_trials, EvalSettings, EvalWorkspace};
use crate::agent::Agent;
use crate::config::{ContextKind, ResolvedVariant};
use crate::data::HiddenParams;
use crate::env::{EnvParams, ParamRef};
use crate::error::{Error, Result};
use crate::rng;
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

/// The label of a MAML run's unadapted (K = 0) rows, which `ablate` asks for with
/// [`ContextMode::Zero`].
pub const NO_ADAPTATION: &str = "no-adaptation";

/// The context modes `ablate` evaluates for `agent`: all four, or for a MAML agent the
/// adapted policy and its no-adaptation ablation.
pub fn ablation_modes(agent: &Agent) -> &'static [ContextMode] {
    if agent.adaptation().is_some() {
        &[ContextMode::Learned, ContextMode::Zero]
    } else {
        &ContextMode::ALL
    }
}

/// [`ablation_modes`] by a config's method, before an agent exists.
pub fn method_ablation_modes(method: crate::config::Method) -> &'static [ContextMode] {
    use crate::config::Method;
    match method {
        Method::Maml => &[ContextMode::Learned, ContextMode::Zero],
        Method::Context | Method::Rl2 | Method::Flap => &ContextMode::ALL,
    }
}

/// One evaluated (variant, context) cell, as printed and written by `eval` and `ablate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VariantResult {
    pub variant: String,
    pub split: &'static str,
    pub params: EnvParams,
    pub context: &'static str,
    /// Mean return over the trials.
    pub mean: f64,
    /// Population standard deviation of the return over the trials.
    pub std_over_trials: f64,
    pub min: f64,
    pub max: f64,
    pub returns: Vec<f64>,
    /// A MAML run's adaptation to this variant before its trials (episodes, env steps,
    /// gradient steps); absent for the context method, whose adaptation is the trial's probe.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adaptation: Option<crate::algo::maml::Budget>,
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
            adaptation: None,
        }
    }
}

/// The agent's own context, named for where it comes from: `learned`, `none` (a context-free
/// baseline) or `oracle`.
pub fn own_label(agent: &Agent) -> &'static str {
    match agent.context() {
        ContextKind::Learned => ContextMode::Learned.as_str(),
        ContextKind::None => "none",
        ContextKind::Oracle => "oracle",
    }
}

/// The variant of `pool` most unlike `v`, for the mismatched-context ablation: the one that
/// differs from it in the most of the parameters varying within the pool, and among those the
/// farthest by Euclidean distance over those parameters, each standardised over the pool (so a
/// reversed motor counts like a heavier pole); `None` when the pool has no other variant.
pub fn farthest<'a>(
    v: &ResolvedVariant,
    pool: &'a [ResolvedVariant],
) -> Option<&'a ResolvedVariant> {
    let params: Vec<EnvParams> = pool.iter().map(|p| p.params).collect();
    let specs: Vec<ParamRef> = v
        .params
        .kind()
        .params()
        .filter(|spec| params.iter().any(|p| spec.get(p) != spec.get(&params[0])))
        .collect();
    let h = HiddenParams::new(specs, &params);
    let (mut x, mut y) = (vec![0.0; h.len()], vec![0.0; h.len()]);
    let mut unlike = |a: &EnvParams| {
        h.write(a, &mut x);
        h.write(&v.params, &mut y);
        let differ = x.iter().zip(&y).filter(|(p, q)| p != q).count();
        let dist = x.iter().zip(&y).map(|(p, q)| (p - q).powi(2)).sum::<f64>();
        (differ, dist)
    };
    let mut best: Option<(&ResolvedVariant, (usize, f64))> = None;
    for o in pool.iter().filter(|o| o.name != v.name) {
        let d = unlike(&o.params);
        if best.is_none_or(|(_, bd)| d.0 > bd.0 || (d.0 == bd.0 && d.1 > bd.1)) {
            best = Some((o, d));
        }
    }
    best.map(|(o, _)| o)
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
        settings.check_stop()?;
        let spec = settings.spec(v);
        // A MAML agent adapts to the variant first (a copy; `agent` stays the meta-parameters).
        let adapted = super::adaptation::adapt(agent, v, settings.seed, spec.purpose)?;
        let meta = agent;
        let (agent, budget) = match &adapted {
            Some((a, b)) => (a, Some(*b)),
            None => (agent, None),
        };
        for &c in contexts {
            settings.check_stop()?;
            if budget.is_some() && c != ContextMode::Learned {
                // MAML's one ablation: no adaptation (K = 0), the meta-parameters as trained,
                // on the same trials; its z is 0 in both, so the context modes do not apply.
                if c != ContextMode::Zero {
                    return Err(Error::Usage(format!(
                        "a MAML run has no context to make {}; its ablation is no adaptation \
                         (`metarl ablate` compares adapted with unadapted)",
                        c.as_str()
                    )));
                }
                let returns = run_trials(meta, &spec, ContextMode::Learned, None, &mut ws)?;
                out.push(VariantResult::new(v, NO_ADAPTATION, returns));
                continue;
            }
            let donor = farthest(v, donors).map(|d| (d, rng::name_key(&d.name)));
            if c == ContextMode::Mismatched && donor.is_none() {
                return Err(Error::Usage(format!(
                    "a mismatched context for `{}` needs another variant to take probes from; \
                     the run's config has none",
                    v.name
                )));
            }
            let returns = run_trials(agent, &spec, c, donor, &mut ws)?;
            let label = match c {
                ContextMode::Learned if budget.is_some() => "adapted",
                ContextMode::Learned => own_label(agent),
                _ => c.as_str(),
            };
            out.push(VariantResult {
                adaptation: budget,
                ..VariantResult::new(v, label, returns)
            });
        }
    }
    Ok(out)
}
