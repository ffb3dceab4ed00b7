//! Evaluation of a MAML run (`agent.method = "maml"`): before a variant's trials are scored,
//! a copy of the agent runs the inner loop on that variant ([`crate::algo::maml`]: K SGD steps,
//! each on `inner_episodes` fresh episodes drawn from the stream
//! `(seed, Adapt, variant key, purpose)`), and the trials are scored with the copy. The
//! meta-parameters are borrowed immutably: no adaptation reaches them (or a checkpoint).
//! An agent without adaptation (the context method) is scored as it is.

use super::trials::{greedy_means, EvalWorkspace};
use crate::agent::Agent;
use crate::algo::maml::{Budget, Maml};
use crate::config::{ProbePolicy, ResolvedVariant};
use crate::error::Result;
use crate::rng::{self, Purpose};

/// `agent` adapted to `variant` with its own inner loop, and what that cost; `None` for an
/// agent without one (nothing to adapt). `purpose` tells apart the adaptations of an
/// `eval`, an early-stopping evaluation and the final one (each its own stream).
pub fn adapt(
    agent: &Agent,
    variant: &ResolvedVariant,
    seed: u64,
    purpose: Purpose,
) -> Result<Option<(Agent, Budget)>> {
    let Some(inner) = agent.adaptation() else {
        return Ok(None);
    };
    let mut adapted = agent.clone();
    let key = rng::name_key(&variant.name);
    let mut rng = rng::derive(seed, Purpose::Adapt, key, purpose as u64);
    let budget = Maml::default().adapt(&mut adapted, variant, &mut rng, &inner, 0)?;
    Ok(Some((adapted, budget)))
}

/// [`greedy_means`], each variant's trials scored after adapting to it ([`adapt`]) when the
/// agent has an inner loop; exactly `greedy_means` otherwise.
pub fn greedy_means_adapted(
    agent: &Agent,
    variants: &[ResolvedVariant],
    trials: usize,
    seed: u64,
    purpose: Purpose,
    probe_policy: ProbePolicy,
    ws: &mut EvalWorkspace,
) -> Result<Vec<f64>> {
    if agent.adaptation().is_none() {
        return Ok(greedy_means(
            agent,
            variants,
            trials,
            seed,
            purpose,
            probe_policy,
            ws,
        )?);
    }
    let mut means = Vec::with_capacity(variants.len());
    for v in variants {
        let (adapted, _) = adapt(agent, v, seed, purpose)?.expect("an inner loop");
        let one = std::slice::from_ref(v);
        means.extend(greedy_means(
            &adapted,
            one,
            trials,
            seed,
            purpose,
            probe_policy,
            ws,
        )?);
    }
    Ok(means)
}

/// The adaptation budget under an `eval` table: for a MAML run, per variant the episodes, the
/// environment steps (mean over the seeds given) and the gradient steps spent before scoring;
/// for the context method, its `shots` probes (`shots · probe_steps` env steps per trial, no
/// gradient step).
pub fn budget_note(results: &[&super::VariantResult], probe_steps: usize, shots: usize) -> String {
    let mut rows: Vec<(&str, Vec<Budget>)> = Vec::new();
    for r in results {
        let Some(b) = r.adaptation else { continue };
        match rows.iter_mut().find(|(v, _)| *v == r.variant) {
            Some((_, bs)) => bs.push(b),
            None => rows.push((&r.variant, vec![b])),
        }
    }
    if rows.is_empty() {
        let probes = match shots {
            1 => "one probe".to_string(),
            n => format!("{n} probes"),
        };
        return format!(
            "adaptation budget: {probes} per trial, {} env steps, 0 episodes, 0 gradient steps\n",
            shots * probe_steps
        );
    }
    let mut out = String::from(
        "adaptation budget before scoring (MAML inner loop, per variant; env steps: mean over \
         seeds):\n",
    );
    for (v, bs) in rows {
        let env = bs.iter().map(|b| b.env_steps as f64).sum::<f64>() / bs.len() as f64;
        out.push_str(&format!(
            "  {v}: {} episodes, {env:.0} env steps, {} gradient steps\n",
            bs[0].episodes, bs[0].gradient_steps
        ));
    }
    out
}
