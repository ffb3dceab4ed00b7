//! The update's reuse of the rollout's activations ([`PolicyTape`]): bit for bit the
//! recomputed loss, at every SIMD level.

use super::*;
use crate::config::Config;
use crate::nn::{Params, SMALL_DIM};
use crate::rollout::EpisodeBatch;
use crate::train::Trainer;

/// The loss on the rollout's recorded activations ([`PolicyTape`]) is the loss on a
/// recomputed forward pass, bit for bit — loss and every gradient — for the case study's
/// network and for FiLM, film-output, PEARL, a learned probe and a small net, on batches
/// with lockstep steps of more and of at most `SMALL_DIM` episodes (whose rows the tape
/// recomputes as part of the whole batch). A tape whose parameters changed is not used.
/// At every SIMD level the CPU runs.
#[test]
fn the_rollouts_activations_give_the_recomputed_loss_at_every_level() {
    crate::nn::simd::testing::at_every_level(
        "algo::reinforce::tape_tests::the_rollouts_activations_give_the_recomputed_loss_bit_for_bit",
    );
}

/// [`the_rollouts_activations_give_the_recomputed_loss_at_every_level`] at this process's
/// level.
#[test]
#[ignore = "run once per SIMD level by the_rollouts_activations_give_the_recomputed_loss_at_every_level"]
fn the_rollouts_activations_give_the_recomputed_loss_bit_for_bit() {
    use crate::agent::ActionMode;
    use crate::config::{Conditioning, EncoderKind, ProbePolicy};
    use crate::rng::{derive, Purpose};
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit); 6] = [
        ("case study (width 64)", |_| {}),
        ("film", |c| c.agent.conditioning = Conditioning::Film),
        ("film-output, set encoder, decoder", |c| {
            c.agent.conditioning = Conditioning::FilmOutput;
            c.agent.encoder = EncoderKind::Set;
            c.train.decoder_weight = 0.5;
        }),
        ("pearl (sampled z)", |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.kl_weight = 0.2;
        }),
        ("learned probe policy, regression", |c| {
            c.agent.probe_policy = ProbePolicy::Learned;
            c.agent.probe_hidden = Some(vec![8]);
            c.train.aux_weight = 0.3;
        }),
        ("small net, 9 episodes", |c| {
            c.agent.policy_hidden = vec![8, 7];
            c.agent.encoder_hidden = vec![9];
            c.train.episodes_per_update = 9;
        }),
    ];
    for (name, edit) in cases {
        let mut config =
            Config::load(std::path::Path::new("configs/light-medium-heavy.json")).unwrap();
        edit(&mut config);
        config.validate().unwrap();
        let mut t = Trainer::new(config.clone(), 2);
        for _ in 0..3 {
            t.update().unwrap(); // parameters away from their initial values
        }
        let agent = t.agent.clone();
        let b = config.train.episodes_per_update;
        let vs = config.variants(true, false);
        let mut batch = EpisodeBatch::default();
        batch
            .reset((0..b).map(|i| {
                (
                    vs[i % vs.len()].params,
                    derive(7, Purpose::Train, 0, i as u64),
                )
            }))
            .unwrap();
        let mut cache = agent.new_cache();
        batch.collect_probes(&agent, config.agent.probe_policy, &mut cache);
        batch.encode_sampled(&agent, &mut cache);
        batch.run(&agent, &mut cache, ActionMode::Sample, true);
        let buffer = batch.buffer.clone();
        let n = buffer.len();
        let running: Vec<usize> = (0..=*buffer.timestep.iter().max().unwrap())
            .map(|ts| buffer.timestep.iter().filter(|&&x| x == ts).count())
            .collect();
        assert!(
            running.iter().any(|&k| k > SMALL_DIM) && running.iter().any(|&k| k <= SMALL_DIM),
            "{name}: lockstep steps of both kinds wanted, got {running:?}"
        );
        let weights: Vec<f64> = (0..n)
            .map(|i| ((i * 31) % 17) as f64 / 17.0 - 0.5)
            .collect();
        let info = t.episode_info();
        let pg = PgBatch {
            features: &batch.features,
            probes: &batch.probe_features,
            noise: batch.noise(),
            weights: &weights,
            entropy_coef: 0.05,
            pg_to_encoder: true,
            probe_weight: 0.8,
            probe_entropy: 0.1,
            episodes: &info,
        };
        let run = |agent: &Agent, tape: Option<&PolicyTape>| {
            let mut ws = LossWorkspace::default();
            if let Some(tape) = tape {
                ws.tape = tape.clone();
            }
            let mut agent = agent.clone();
            let mut objectives: Vec<Box<dyn ContextObjective>> = t.objectives().to_vec();
            agent.zero_grad();
            objectives.iter_mut().for_each(|o| o.zero_grad());
            let loss = loss_and_backward(
                &mut agent,
                &mut buffer.clone(),
                &pg,
                &mut objectives,
                &mut ws,
            );
            let mut bits = vec![loss.loss.to_bits(), loss.entropy.to_bits()];
            bits.extend(agent.flat_grads().iter().map(|g| g.to_bits()));
            for o in &objectives {
                bits.extend(o.flat_grads().iter().map(|g| g.to_bits()));
            }
            (ws.used_tape, bits)
        };
        let (used, reused) = run(&agent, Some(&batch.tape));
        let (recomputed_used, recomputed) = run(&agent, None);
        assert!(used && !recomputed_used, "{name}: tape used {used}");
        assert!(
            reused.iter().skip(2).any(|&g| g != 0),
            "{name}: no gradient"
        );
        let differ = reused
            .iter()
            .zip(&recomputed)
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            reused.len() == recomputed.len() && differ == 0,
            "{name}: {differ} of {} loss and gradient values differ",
            reused.len()
        );
        let mut moved = agent.clone();
        moved.policy_mut().net.layers[0].b[0] += 1e-9;
        assert!(!run(&moved, Some(&batch.tape)).0, "{name}: stale tape used");
    }
}
