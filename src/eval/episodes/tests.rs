//! Tests of the multi-episode evaluation.

use super::*;
use crate::agent::ActionMode;
use crate::config::{Config, ProbePolicy, ResolvedVariant};
use crate::data::ProbeLayout;
use crate::eval::{run_trials, ContextMode, EvalSettings};

fn agent(extra: &str) -> (Agent, Vec<ResolvedVariant>) {
    let mut config = Config::from_json(&format!(
        r#"{{"train_variants": [{{"name": "a"}}, {{"name": "b", "params": {{"masspole": 0.5}}}}],
            "agent": {{"encoder_hidden": [8], "policy_hidden": [8]{extra}}}}}"#
    ))
    .unwrap();
    config.train.policy_head_init = 1.0;
    (Agent::new(&config, 0), config.variants(true, false))
}

fn settings(shots: usize) -> EvalSettings {
    EvalSettings {
        trials: 3,
        seed: 5,
        mode: ActionMode::Sample,
        probe_policy: ProbePolicy::Random,
        shots,
        reencode_every: 0,
        stop: None,
    }
}

/// Episode 1 of a multi-episode trial is the one-episode evaluation's trial, bit for bit,
/// for every kind of context.
#[test]
fn the_first_episode_is_the_one_episode_trial() {
    for extra in [
        r#", "encoder": "set""#,
        r#", "encoder": "flat""#,
        r#", "encoder": "gru""#,
        r#", "encoder": "pearl""#,
        r#", "context": "none""#,
        r#", "context": "oracle""#,
    ] {
        let (agent, vs) = agent(extra);
        for shots in [1, 2] {
            let s = settings(shots);
            let spec = s.spec(&vs[1]);
            let mut ws = EvalWorkspace::new(&agent);
            let seq = run_episodes(&agent, &spec, 3, Posterior::Mean, &mut ws).unwrap();
            assert_eq!(seq.len(), 3);
            let one = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
            assert_eq!(seq[0], one, "{extra}, {shots} shots");
            assert!(ws.batch.history.is_none(), "the history is not left behind");
        }
    }
}

/// The context before episode 2, by hand: a set encoder's reads the probe followed by
/// episode 1's transitions; a flat encoder's is the mean over the probe's context and
/// episode 1's whole windows; a context-free agent's stays 0. Episode 2 then runs on it.
#[test]
fn the_second_episode_acts_on_everything_seen() {
    for encoder in ["set", "flat"] {
        let (agent, vs) = agent(&format!(r#", "encoder": "{encoder}""#));
        let s = settings(1);
        let spec = s.spec(&vs[0]);
        let mut ws = EvalWorkspace::new(&agent);
        // Episode 1 by hand, keeping its transitions.
        start(&agent, &spec, &mut ws);
        let (probe_z, probe_rows) = (ws.batch.z.clone(), ws.batch.features.clone());
        ws.batch.history = Some(vec![Vec::new(); 3]);
        ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
        let history = ws.batch.history.take().unwrap();
        let (kind, layout) = (agent.kind(), ProbeLayout::Plain);
        let per = layout.per_step(kind);
        let mut cache = agent.new_cache();
        let mut want = Mat::zeros(3, agent.latent_dim());
        for (i, episode) in history.iter().enumerate() {
            assert_eq!(
                episode.len(),
                ws.batch.lengths[i],
                "one transition per step"
            );
            let features = |ts: &[crate::data::Transition]| {
                let mut row = vec![0.0; ts.len() * per];
                for (t, c) in ts.iter().zip(row.chunks_exact_mut(per)) {
                    t.write_features(kind, layout, c);
                }
                row
            };
            if encoder == "set" {
                let mut row = probe_rows.row(i).to_vec();
                row.extend(features(episode));
                let one = Mat::from_rows(1, row.len(), row);
                want.row_mut(i)
                    .copy_from_slice(agent.encode(&one, None, &mut cache.encoder).row(0));
            } else {
                let steps = agent.probe_steps();
                let mut sum = probe_z.row(i).to_vec();
                let windows = episode.chunks_exact(steps);
                let count = 1 + windows.len();
                assert!(count > 1, "a random policy's episode outlasts a probe");
                for w in windows {
                    let row = features(w);
                    let one = Mat::from_rows(1, row.len(), row);
                    let z = agent.encode(&one, None, &mut cache.encoder);
                    sum.iter_mut().zip(z.row(0)).for_each(|(s, v)| *s += v);
                }
                for (w, s) in want.row_mut(i).iter_mut().zip(&sum) {
                    *w = s / count as f64;
                }
            }
        }
        // Episode 2 on that context, from where episode 1 left each generator.
        ws.batch.z.copy_from(&want);
        ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
        let by_hand = ws.batch.returns.clone();
        let mut fresh = EvalWorkspace::new(&agent);
        let seq = run_episodes(&agent, &spec, 2, Posterior::Mean, &mut fresh).unwrap();
        assert_eq!(fresh.contexts(), &want, "{encoder}: episode 2's context");
        assert_eq!(seq[1], by_hand, "{encoder}");
        assert_ne!(want, probe_z, "{encoder}: the evidence moved z");
    }
}

/// Posterior sampling on a PEARL encoder: episode 1 acts with `μ + σ ε` of the probe's
/// posterior, `ε` from the trial's own `Purpose::Posterior` stream (its first draw), not
/// with the mean; the trials' tasks (probes) are the mean's; a second sampled run gives the
/// same bits; an encoder without a posterior is refused.
#[test]
fn sampling_acts_with_a_draw_of_the_posterior_on_the_means_tasks() {
    let (set, _) = agent(r#", "encoder": "set""#);
    let (agent, vs) = agent(r#", "encoder": "pearl""#);
    let s = settings(1);
    let spec = s.spec(&vs[1]);
    let mut ws = EvalWorkspace::new(&agent);
    start(&agent, &spec, &mut ws);
    let (mean_z, probes) = (ws.batch.z.clone(), ws.batch.features.clone());
    let l = agent.latent_dim();
    let mut noise = Mat::zeros(3, l);
    for i in 0..3 {
        let mut r = rng::derive(spec.seed, Purpose::Posterior, spec.key, i as u64);
        for v in noise.row_mut(i) {
            *v = StandardNormal.sample(&mut r);
        }
    }
    let mut cache = agent.new_cache();
    let want = agent
        .encode(&probes, Some(&noise), &mut cache.encoder)
        .clone();
    assert_ne!(want, mean_z, "a sample is not the mean");
    ws.batch.z.copy_from(&want);
    ws.batch.run(&agent, &mut ws.cache, spec.mode, false);
    let by_hand = ws.batch.returns.clone();

    let mut fresh = EvalWorkspace::new(&agent);
    let seq = run_episodes(&agent, &spec, 1, Posterior::Sample, &mut fresh).unwrap();
    assert_eq!(fresh.batch.features, probes, "the mean's tasks");
    assert_eq!(
        fresh.contexts(),
        &want,
        "episode 1's z: the probe's posterior, sampled"
    );
    assert_eq!(seq[0], by_hand);
    let again = run_episodes(&agent, &spec, 3, Posterior::Sample, &mut fresh).unwrap();
    assert_eq!(again[0], seq[0], "the same draws");
    let mean = run_episodes(&agent, &spec, 3, Posterior::Mean, &mut fresh).unwrap();
    assert_ne!(again, mean, "samples act otherwise");

    assert!(Posterior::Sample.unsupported(&set).is_some());
    assert!(Posterior::Mean.unsupported(&set).is_none());
    assert!(Posterior::Sample.unsupported(&agent).is_none());
}

/// A trial set's probes and first contexts in `ws`, as `run_episodes` starts it.
fn start(agent: &Agent, spec: &TrialSpec, ws: &mut EvalWorkspace) {
    probe_and_encode(
        agent,
        spec,
        spec.variant,
        spec.key,
        &mut ws.batch,
        &mut ws.cache,
    )
    .unwrap();
}

/// A small RL² on two CartPole variants, untrained.
fn rl2_agent() -> (Agent, Vec<ResolvedVariant>) {
    let config = Config::from_json(
        r#"{"train_variants": [{"name": "a"}, {"name": "b", "params": {"masspole": 0.5}}],
            "agent": {"method": "rl2", "rl2_hidden": 6, "probe_steps": 4, "policy_hidden": [8]},
            "train": {"policy_head_init": 1.0}}"#,
    )
    .unwrap();
    (Agent::new(&config, 0), config.variants(true, false))
}

/// RL² carries its GRU state across a trial's episodes: episode 1 is the one-episode
/// trial; the state it ends in is the GRU's over the probe's and episode 1's inputs (the
/// whole sequence from h_0 = 0), and episode 2's first input holds episode 1's last action
/// and reward, with the reset flag. Training's joined trial of two episodes is that
/// sequence in one run.
#[test]
fn rl2_carries_its_state_into_the_next_episode() {
    let (agent, vs) = rl2_agent();
    let s = settings(1);
    let spec = s.spec(&vs[1]);
    let mut ws = EvalWorkspace::new(&agent);
    let seq = run_episodes(&agent, &spec, 2, Posterior::Mean, &mut ws).unwrap();
    assert_eq!(ws.batch.rl2_sequence, Rl2Sequence::Single, "reset after");
    let ended = ws.contexts().clone();
    let one = run_trials(&agent, &spec, ContextMode::Learned, None, &mut ws).unwrap();
    assert_eq!(seq[0], one);
    // By hand, recording both episodes' inputs.
    let mut ws = EvalWorkspace::new(&agent);
    start(&agent, &spec, &mut ws);
    let probe_inputs = ws.batch.features.clone();
    ws.batch.rl2_sequence = Rl2Sequence::First;
    ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
    let first = ws.batch.buffer.clone();
    let carried = ws.batch.z.clone();
    ws.batch.rl2_sequence = Rl2Sequence::Next;
    ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
    assert_eq!(ws.batch.returns, seq[1], "episode 2");
    assert_eq!(ws.batch.z, ended, "the state episode 2 ended in");
    assert_ne!(ws.batch.z, carried, "episode 2 moved the state");
    let second = ws.batch.buffer.clone();
    let net = agent.rl2().unwrap();
    let w = net.input_width();
    for i in 0..spec.trials {
        let rows = first.episode_rows(i);
        let mut x = probe_inputs.row(i).to_vec();
        rows.iter()
            .for_each(|&r| x.extend_from_slice(first.inputs.row(r)));
        let whole = Mat::from_rows(1, x.len(), x);
        let h = net.encode(&whole, &mut Default::default()).clone();
        for (a, b) in h.row(0).iter().zip(carried.row(i)) {
            assert!((a - b).abs() < 1e-12, "trial {i}: {a} vs {b}");
        }
        let last = *rows.last().unwrap();
        let x0 = second.inputs.row(second.episode_rows(i)[0]);
        let (d, k) = (4, 2);
        assert_eq!(x0[d + first.actions[last]], 1.0, "trial {i}");
        assert_eq!(x0[d + 1 - first.actions[last]], 0.0);
        assert_eq!((x0[d + k], x0[w - 1]), (first.rewards[last], 1.0));
    }
    // Training's trial of two episodes in one run is the same sequence: the same inputs,
    // actions and rewards, step for step, and the mean of the two returns.
    start(&agent, &spec, &mut ws);
    ws.batch.rl2_sequence = Rl2Sequence::Joined(2);
    ws.batch.run(&agent, &mut ws.cache, spec.mode, true);
    let joined = ws.batch.buffer.clone();
    let steps = |b: &crate::data::Buffer, i: usize| -> Vec<(Vec<f64>, usize, f64)> {
        b.episode_rows(i)
            .iter()
            .map(|&r| (b.inputs.row(r).to_vec(), b.actions[r], b.rewards[r]))
            .collect()
    };
    for (i, (r1, r2)) in seq[0].iter().zip(&seq[1]).enumerate() {
        let want = [steps(&first, i), steps(&second, i)].concat();
        assert_eq!(steps(&joined, i), want, "trial {i}");
        let mean = (r1 + r2) / 2.0;
        assert!((ws.batch.returns[i] - mean).abs() < 1e-12, "trial {i}");
    }
}

/// A workspace told to join two episodes (the training's evaluations under
/// `train.episodes_per_task` 2) scores RL²'s greedy trials by the mean of the two
/// episodes `adapt episodes` runs on them.
#[test]
fn joined_greedy_means_are_the_two_episodes_mean() {
    let (agent, vs) = rl2_agent();
    let s = EvalSettings {
        mode: ActionMode::Greedy,
        ..settings(1)
    };
    let greedy = |ws: &mut EvalWorkspace| {
        let purpose = s.spec(&vs[0]).purpose;
        crate::eval::greedy_means(&agent, &vs, s.trials, s.seed, purpose, s.probe_policy, ws)
            .unwrap()
    };
    let mut ws = EvalWorkspace::new(&agent);
    ws.join_episodes(2);
    let means = greedy(&mut ws);
    let mut one = EvalWorkspace::new(&agent);
    let single = greedy(&mut one);
    assert_ne!(means, single, "the second episode counts");
    for (v, &got) in vs.iter().zip(&means) {
        let seq = run_episodes(&agent, &s.spec(v), 2, Posterior::Mean, &mut one).unwrap();
        let per_trial: Vec<f64> = (0..s.trials)
            .map(|i| (seq[0][i] + seq[1][i]) / 2.0)
            .collect();
        let want = crate::stats::mean_std(&per_trial).0;
        assert!((got - want).abs() < 1e-9, "{}: {got} vs {want}", v.name);
    }
}

/// A raised stop flag ends the trial set with `Interrupted` (not with partial returns),
/// and leaves the workspace as it found it.
#[test]
fn a_raised_stop_interrupts_and_resets_the_workspace() {
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);
    let (agent, vs) = agent(r#", "encoder": "set""#);
    let s = EvalSettings {
        stop: Some(&STOP),
        ..settings(1)
    };
    let mut ws = EvalWorkspace::new(&agent);
    let out = run_episodes(&agent, &s.spec(&vs[0]), 3, Posterior::Mean, &mut ws);
    assert!(matches!(out, Err(Error::Interrupted { .. })), "{out:?}");
    assert!(ws.batch.history.is_none());
    assert_eq!(ws.batch.rl2_sequence, Rl2Sequence::Single);
}
