use super::*;
use crate::agent::OBS_DIM;
use crate::env::{Action, CartPoleParams};
use crate::rng::{derive, Purpose};

fn agent() -> Agent {
    let mut cfg = crate::config::Config::from_json(
        r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder_hidden": [6], "policy_hidden": [6]}}"#,
    )
    .unwrap();
    cfg.train.policy_head_init = 1.0;
    Agent::new(&cfg, 0)
}

#[test]
fn zero_context_probe_acts_with_the_policy() {
    let mut agent = agent();
    let last = agent.policy().net.layers.len() - 1;
    agent.policy_mut().net.layers[last].b = vec![-50.0, 50.0]; // always push right
    let mut batch = EpisodeBatch::default();
    let p = CartPoleParams::default();
    batch
        .reset([(p.into(), derive(1, Purpose::Eval, 0, 0))])
        .unwrap();
    let mut cache = agent.new_cache();
    let steps = batch.collect_probes(&agent, ProbePolicy::ZeroContext, &mut cache);
    assert_eq!(steps, 15);
    let probe = &batch.probes[0];
    assert!(probe
        .transitions()
        .iter()
        .all(|t| t.action == Act::Discrete(Action::Right.index())));
    // The random probe policy mixes actions.
    batch
        .reset([(p.into(), derive(1, Purpose::Eval, 0, 0))])
        .unwrap();
    batch.collect_probes(&agent, ProbePolicy::Random, &mut cache);
    let rights = batch.probes[0]
        .transitions()
        .iter()
        .filter(|t| t.action == Act::Discrete(1))
        .count();
    assert!(rights > 0 && rights < 15);
}

/// A learned probe acts with its network, sampling with each episode's own generator:
/// the same generators give the same probes (trials stay reproducible).
#[test]
fn learned_probe_acts_with_its_network_and_own_generator() {
    let cfg = crate::config::Config::from_json(
        r#"{"train_variants": [{"name": "a"}],
                "agent": {"encoder_hidden": [6], "policy_hidden": [6],
                          "probe_policy": "learned", "probe_hidden": [3]}}"#,
    )
    .unwrap();
    cfg.validate().unwrap();
    let mut agent = Agent::new(&cfg, 0);
    let p = CartPoleParams::default();
    let mut cache = agent.new_cache();
    let probes = |agent: &Agent, cache: &mut AgentCache| {
        let mut batch = EpisodeBatch::default();
        batch
            .reset((0..3).map(|i| (p.into(), derive(1, Purpose::Eval, 0, i))))
            .unwrap();
        assert_eq!(batch.collect_probes(agent, ProbePolicy::Learned, cache), 45);
        batch.probe_features.clone()
    };
    let first = probes(&agent, &mut cache);
    assert_eq!(first, probes(&agent, &mut cache));
    // The network, not the random probe, chose those actions (same generators).
    let mut random = EpisodeBatch::default();
    random
        .reset((0..3).map(|i| (p.into(), derive(1, Purpose::Eval, 0, i))))
        .unwrap();
    random.collect_probes(&agent, ProbePolicy::Random, &mut cache);
    assert_ne!(first, random.probe_features);
    let net = &mut agent.probe_net_mut().unwrap().net;
    let last = net.layers.len() - 1;
    net.layers[last].b = vec![-50.0, 50.0]; // always push right
    let pushed = probes(&agent, &mut cache);
    // The recorded layout `[s (4), a, Δ (4), r]`: the push is number 4 of 10.
    assert!((0..3).all(|e| pushed.row(e).chunks(10).all(|c| c[4] == 1.0)));
}

fn agent_with(encoder: &str, layout: &str) -> Agent {
    let mut cfg = crate::config::Config::from_json(&format!(
        r#"{{"train_variants": [{{"name": "a"}}],
                "agent": {{"encoder": "{encoder}", "probe_features": "{layout}",
                          "probe_steps": 5, "z_squash": "tanh",
                          "encoder_hidden": [6], "policy_hidden": [6]}}}}"#
    ))
    .unwrap();
    cfg.train.policy_head_init = 1.0;
    cfg.agent.encoder_head_init = 1.0;
    Agent::new(&cfg, 0)
}

/// A batch of `n` episodes of the default CartPole with their probes collected and
/// encoded, and a copy of their environments and generators as they were before `run`.
fn probed(agent: &Agent, n: usize, cache: &mut AgentCache) -> (EpisodeBatch, Vec<(World, Rng)>) {
    let mut b = EpisodeBatch::default();
    let p = CartPoleParams::default();
    b.reset((0..n).map(|i| (p.into(), derive(3, Purpose::Eval, 0, i as u64))))
        .unwrap();
    b.collect_probes(agent, ProbePolicy::Random, cache);
    b.encode(agent, cache);
    let before = b.envs.iter().cloned().zip(b.rngs.iter().cloned()).collect();
    (b, before)
}

/// The `z` every recorded step of episode `e` acted on, in time order.
fn contexts_used(b: &EpisodeBatch, e: usize) -> Vec<Vec<f64>> {
    b.buffer
        .episode_rows(e)
        .into_iter()
        .map(|r| b.buffer.inputs.row(r)[OBS_DIM..].to_vec())
        .collect()
}

/// With `reencode_every` K, the z acting at step t is the probe's for t < K and, from every
/// positive multiple of K on, the encoder's output for the last `probe_steps` transitions
/// of probe and episode — rebuilt here by replaying the recorded actions in a copy of the
/// environment: every encoder, both layouts (a PEARL encoder: its posterior mean).
#[test]
fn reencoding_uses_the_episodes_most_recent_transitions() {
    let every = 3;
    for (encoder, layout) in [
        ("flat", "plain"),
        ("set", "signed"),
        ("pearl", "plain"),
        ("gru", "signed"),
    ] {
        let agent = agent_with(encoder, layout);
        let layout = agent.probe_layout().unwrap();
        let steps = agent.probe_steps();
        let mut cache = agent.new_cache();
        let (mut b, before) = probed(&agent, 4, &mut cache);
        let z0 = b.z.clone();
        b.run_reencoding(&agent, &mut cache, ActionMode::Sample, true, every);
        let longest = b.lengths.iter().max().copied().unwrap();
        assert!(
            longest > 3 * every,
            "{encoder}: episodes too short ({longest})"
        );
        let mut changed = false;
        for (e, (env, rng)) in before.into_iter().enumerate() {
            // Replay: the episode's transitions from its own reset and recorded actions.
            let (mut env, mut rng) = (env, rng);
            let mut state = env.reset(&mut rng);
            let mut transitions = b.probes[e].transitions().to_vec();
            for r in b.buffer.episode_rows(e) {
                let action = b.buffer.act(r);
                let step = env.step(action);
                let next = step.obs;
                transitions.push(Transition {
                    state,
                    action,
                    next_state: next,
                    reward: step.reward,
                });
                state = next;
            }
            let used = contexts_used(&b, e);
            let mut want = z0.row(e).to_vec();
            for (t, z) in used.iter().enumerate() {
                if t > 0 && t % every == 0 {
                    let end = steps + t; // the probe's transitions, then the episode's
                    let window = &transitions[end - steps..end];
                    let kind = crate::env::EnvKind::CartPole;
                    let mut x = Mat::zeros(1, Probe::feature_len(steps, layout, kind));
                    for (tr, chunk) in window
                        .iter()
                        .zip(x.row_mut(0).chunks_exact_mut(layout.per_step(kind)))
                    {
                        tr.write_features(kind, layout, chunk);
                    }
                    want = agent.encode(&x, None, &mut cache.encoder).row(0).to_vec();
                    changed |= want.as_slice() != z0.row(e);
                }
                for (u, w) in z.iter().zip(&want) {
                    assert!(
                        (u - w).abs() < 1e-12,
                        "{encoder}: episode {e}, step {t}: {u} vs {w}"
                    );
                }
            }
        }
        assert!(changed, "{encoder}: re-encoding never changed z");
    }
}

/// K = 0 runs exactly as `run` does, with z fixed for the whole episode; a K no episode
/// reaches re-encodes nothing.
#[test]
fn no_reencoding_leaves_z_fixed() {
    let agent = agent_with("set", "signed");
    let mut cache = agent.new_cache();
    let (mut plain, _) = probed(&agent, 4, &mut cache);
    plain.run(&agent, &mut cache, ActionMode::Sample, true);
    for e in 0..4 {
        assert!(contexts_used(&plain, e).iter().all(|z| z == plain.z.row(e)));
    }
    for every in [0, 10_000] {
        let (mut b, _) = probed(&agent, 4, &mut cache);
        b.run_reencoding(&agent, &mut cache, ActionMode::Sample, true, every);
        assert_eq!(b.returns, plain.returns, "K = {every}");
        assert_eq!(b.buffer.inputs, plain.buffer.inputs, "K = {every}");
        assert_eq!(b.buffer.actions, plain.buffer.actions, "K = {every}");
    }
}

#[test]
fn lockstep_episodes_match_their_own_generators() {
    // An episode's return does not depend on which other episodes share its batch.
    let agent = agent();
    let mut cache = agent.new_cache();
    let p = CartPoleParams::default();
    let run = |n: usize, cache: &mut AgentCache| {
        let mut b = EpisodeBatch::default();
        b.reset((0..n).map(|i| (p.into(), derive(2, Purpose::Eval, 0, i as u64))))
            .unwrap();
        b.collect_probes(&agent, ProbePolicy::Random, cache);
        b.encode(&agent, cache);
        b.run(&agent, cache, ActionMode::Sample, true);
        b.returns.clone()
    };
    let nine = run(9, &mut cache);
    let two = run(2, &mut cache);
    assert_eq!(&nine[..2], &two[..]);
}
