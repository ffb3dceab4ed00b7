//! Adaptation curves: the learned context's returns as the evidence it is built from grows —
//! more probes (N-shot), longer ones, or earlier episodes in the same task
//! ([`super::episodes`]) — with no gradient update.

use super::ablation::{evaluate, ContextMode, VariantResult};
use super::episodes::Posterior;
use super::trials::EvalSettings;
use crate::agent::Agent;
use crate::config::{ContextKind, ResolvedVariant};
use crate::error::{Error, Result};

/// What a curve varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CurveAxis {
    /// Probes the context is built from ([`EvalSettings::shots`]).
    Shots,
    /// Transitions per probe: the trained encoder reads probes of another length (set, PEARL
    /// and GRU encoders only; the flat MLP's input width is fixed).
    ProbeSteps,
    /// Episodes in the same task: the return of episode `k`, its context rebuilt from the
    /// probe and the `k − 1` episodes before it ([`super::episodes`]).
    Episodes,
}

impl CurveAxis {
    pub fn as_str(self) -> &'static str {
        match self {
            CurveAxis::Shots => "shots",
            CurveAxis::ProbeSteps => "probe-steps",
            CurveAxis::Episodes => "episodes",
        }
    }

    /// The axis's values when none are given: 1, 2, 4, 8 shots, 1, 3, 5, 15 probe steps and
    /// VariBAD's 4 episodes per task.
    pub fn default_values(self) -> &'static [usize] {
        match self {
            CurveAxis::Shots => &[1, 2, 4, 8],
            CurveAxis::ProbeSteps => &[1, 3, 5, 15],
            CurveAxis::Episodes => &[1, 2, 3, 4],
        }
    }

    /// Why `agent` has no curve along this axis, if it has none: a probe-length curve needs an
    /// encoder that reads any number of transitions, a probe, and a probe policy that does
    /// not depend on the probe's length.
    pub fn unsupported(self, agent: &Agent) -> Option<String> {
        if agent.adaptation().is_some() {
            return Some(match self {
                CurveAxis::Episodes => "a MAML run (agent.method \"maml\") adapts by gradient \
                     steps before its trials, not from the episodes it has seen: it has no \
                     episodes curve"
                    .into(),
                _ => "a MAML run (agent.method \"maml\") reads no probe: it adapts by gradient \
                     steps, so it has no curve over probes"
                    .into(),
            });
        }
        match self {
            CurveAxis::Shots => return None,
            CurveAxis::Episodes => return None,
            CurveAxis::ProbeSteps => {}
        }
        if agent.context() == ContextKind::Oracle {
            return Some(
                "an oracle agent's context is the true parameters, not a probe: it has no \
                 probe-length curve"
                    .into(),
            );
        }
        if agent.probe_net().is_some() {
            return Some(
                "a learned probe network reads t / probe_steps of the length it was trained \
                 with: it has no probe-length curve"
                    .into(),
            );
        }
        if agent.with_probe_steps(1).is_none() {
            return Some(format!(
                "a probe-length curve needs an encoder that reads any number of transitions \
                 (set, pearl or gru); this run's reads exactly {}",
                agent.probe_steps()
            ));
        }
        None
    }

    /// Largest value accepted.
    pub fn max_value(self) -> usize {
        match self {
            CurveAxis::Shots => 64,
            CurveAxis::ProbeSteps => 200,
            CurveAxis::Episodes => super::episodes::MAX_EPISODES,
        }
    }
}

/// One point of a curve: every variant's result at one value of the axis.
#[derive(Debug, Clone)]
pub struct CurvePoint {
    pub value: usize,
    pub results: Vec<VariantResult>,
}

/// The learned context's results on `variants` at each of `values` of `axis`, every point on
/// the same trials' seeds (`settings.seed`), so points differ only in the axis. `posterior`
/// is the episodes axis's (a PEARL posterior's mean or samples; the other axes score one
/// episode with the mean and refuse samples).
pub fn curve(
    agent: &Agent,
    variants: &[ResolvedVariant],
    axis: CurveAxis,
    values: &[usize],
    settings: &EvalSettings,
    posterior: Posterior,
    mut on_point: impl FnMut(),
) -> Result<Vec<CurvePoint>> {
    if axis == CurveAxis::Episodes {
        return episodes_curve(agent, variants, values, settings, posterior, on_point);
    }
    posterior.check_axis(axis)?;
    let mut points = Vec::with_capacity(values.len());
    for &value in values {
        let results = match axis {
            CurveAxis::Shots => {
                let s = EvalSettings {
                    shots: value,
                    ..*settings
                };
                evaluate(agent, variants, &[], &[ContextMode::Learned], &s)?
            }
            CurveAxis::Episodes => unreachable!("handled above"),
            CurveAxis::ProbeSteps => {
                if let Some(why) = axis.unsupported(agent) {
                    return Err(Error::Usage(why));
                }
                let a = agent.with_probe_steps(value).ok_or_else(|| {
                    Error::Usage(format!("{value} probe steps: a probe has at least one"))
                })?;
                evaluate(&a, variants, &[], &[ContextMode::Learned], settings)?
            }
        };
        points.push(CurvePoint { value, results });
        on_point();
    }
    Ok(points)
}

/// The episodes curve: every variant's trials run once for the most episodes asked, and point
/// `k` is episode `k`'s returns (the points of one trial are its consecutive episodes).
fn episodes_curve(
    agent: &Agent,
    variants: &[ResolvedVariant],
    values: &[usize],
    settings: &EvalSettings,
    posterior: Posterior,
    mut on_point: impl FnMut(),
) -> Result<Vec<CurvePoint>> {
    if let Some(why) = CurveAxis::Episodes
        .unsupported(agent)
        .or_else(|| posterior.unsupported(agent))
    {
        return Err(Error::Usage(why));
    }
    super::episodes::check_settings(settings)?;
    let most = values.iter().copied().max().unwrap_or(0);
    if values.contains(&0) || most > CurveAxis::Episodes.max_value() {
        return Err(Error::Usage(format!(
            "episodes: each value is between 1 and {}",
            CurveAxis::Episodes.max_value()
        )));
    }
    let mut ws = super::EvalWorkspace::new(agent);
    let label = super::ablation::own_label(agent);
    let mut per_variant = Vec::with_capacity(variants.len());
    for v in variants {
        settings.check_stop()?;
        per_variant.push(super::episodes::run_episodes(
            agent,
            &settings.spec(v),
            most,
            posterior,
            &mut ws,
        )?);
    }
    let points = values
        .iter()
        .map(|&value| {
            let results = variants
                .iter()
                .zip(&per_variant)
                .map(|(v, seq)| VariantResult::new(v, label, seq[value - 1].clone()))
                .collect();
            on_point();
            CurvePoint { value, results }
        })
        .collect();
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::ActionMode;
    use crate::config::{Config, ProbePolicy};

    fn agent(encoder: &str) -> (Config, Agent) {
        let mut config = Config::from_json(&format!(
            r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.5}}}}],
                "agent": {{"encoder": "{encoder}", "encoder_hidden": [8], "policy_hidden": [8]}}}}"#
        ))
        .unwrap();
        config.train.policy_head_init = 1.0;
        let agent = Agent::new(&config, 0);
        (config, agent)
    }

    fn settings() -> EvalSettings {
        EvalSettings {
            trials: 4,
            seed: 2,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: None,
        }
    }

    /// A point of the shots curve is exactly `eval --shots N`; a point of the probe-length curve
    /// at the trained length is exactly the plain evaluation.
    #[test]
    fn curve_points_are_the_evaluations_they_name() {
        let (config, agent) = agent("set");
        let vs = config.variants(true, false);
        let s = settings();
        let shots = curve(
            &agent,
            &vs,
            CurveAxis::Shots,
            &[1, 3],
            &s,
            Posterior::Mean,
            || {},
        )
        .unwrap();
        let three = EvalSettings { shots: 3, ..s };
        let want = evaluate(&agent, &vs, &[], &[ContextMode::Learned], &three).unwrap();
        assert_eq!(shots[1].value, 3);
        assert_eq!(shots[1].results, want);
        let plain = evaluate(&agent, &vs, &[], &[ContextMode::Learned], &s).unwrap();
        assert_eq!(shots[0].results, plain);
        let steps = curve(
            &agent,
            &vs,
            CurveAxis::ProbeSteps,
            &[2, 15],
            &s,
            Posterior::Mean,
            || {},
        )
        .unwrap();
        assert_eq!(steps[1].results, plain);
        assert_ne!(
            steps[0].results, plain,
            "a 2-step probe gives other contexts"
        );
    }

    #[test]
    fn a_flat_encoder_has_no_probe_length_curve() {
        let (config, agent) = agent("flat");
        let vs = config.variants(true, false);
        let err = curve(
            &agent,
            &vs,
            CurveAxis::ProbeSteps,
            &[3],
            &settings(),
            Posterior::Mean,
            || {},
        )
        .unwrap_err();
        assert!(err.to_string().contains("reads exactly 15"), "{err}");
    }
}
