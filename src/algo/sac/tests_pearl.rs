//! SAC with PEARL's encoder: the whole encoder loss (critics through the sampled `z`, plus
//! the KL) against central differences, per transition and with a meta-batch, and the
//! gradient step's `z` a sample of the posterior.

use super::loss::{critic_loss_and_backward, soft_targets, LossWorkspace};
use super::tests::{config, flat, normals, sac, step_inputs, transitions};
use super::*;
use crate::agent::posterior::kl_to_standard_normal;
use crate::algo::Algorithm;
use crate::config::EncoderKind;
use crate::data::replay::ReplayBatch;
use crate::nn::gradcheck::{assert_grad_close, numeric_grad};
use crate::train::Trainer;
use rand::SeedableRng;

/// The whole PEARL encoder loss of one gradient step's batch `b`: `z = spread(μ + σ ε, per)`
/// of its contexts (`ε = noise`, fixed), the critics' loss on targets `y` held fixed, plus
/// `w` × the KL averaged over the contexts.
struct PearlLoss<'a> {
    s: &'a Sac,
    b: &'a ReplayBatch,
    noise: &'a Mat,
    per: usize,
    w: f64,
    y: Vec<f64>,
}

impl PearlLoss<'_> {
    fn z(&self, agent: &Agent, cache: &mut EncoderCache) -> Mat {
        let mut z = Mat::default();
        spread(
            agent.encode(&self.b.features, Some(self.noise), cache),
            self.per,
            &mut z,
        );
        z
    }

    /// The critics' loss at `z`, its dL/dz into `dz`.
    fn critics(&self, z: &Mat, dz: &mut Mat) -> f64 {
        critic_loss_and_backward(
            &mut self.s.critics.clone(),
            &transitions(self.b, z),
            self.s.input,
            &self.y,
            &mut LossWorkspace::default(),
            dz,
        )
    }

    fn value(&self, agent: &Agent) -> f64 {
        let mut cache = EncoderCache::default();
        let z = self.z(agent, &mut cache);
        let (mu, sigma) = agent.encoder().unwrap().posterior(&cache).unwrap();
        let (mut a, mut b) = (
            Mat::zeros(mu.rows(), mu.cols()),
            Mat::zeros(mu.rows(), mu.cols()),
        );
        let kl = kl_to_standard_normal(mu, sigma, self.w / mu.rows() as f64, &mut a, &mut b);
        self.critics(&z, &mut Mat::default()) + kl
    }

    /// The encoder's gradient at `agent` (accumulated), through `gather` and
    /// `context_backward`; returns the critics' loss and the KL term.
    fn backward(&self, agent: &mut Agent) -> (f64, f64) {
        agent.zero_grad();
        let mut cache = EncoderCache::default();
        let z = self.z(agent, &mut cache);
        let mut dz = Mat::default();
        let critic = self.critics(&z, &mut dz);
        let mut dzc = Mat::default();
        gather(&dz, self.per, &mut dzc);
        let scratch = (&mut Mat::default(), &mut Mat::default());
        let kl = context_backward(
            agent.encoder_mut().unwrap(),
            &self.b.features,
            &mut cache,
            &dzc,
            Some(self.w),
            scratch,
        );
        (critic, kl)
    }

    /// Analytic against central differences w.r.t. every parameter of the factor network.
    fn gradcheck(&self, at: &Agent, what: &str) {
        let mut agent = at.clone();
        self.backward(&mut agent);
        let analytic = agent.encoder().unwrap().flat_grads();
        let mut x = flat(agent.encoder().unwrap());
        let numeric = numeric_grad(&mut x, 1e-6, |p| {
            let mut a = at.clone();
            a.encoder_mut().unwrap().set_flat_params(p).unwrap();
            self.value(&a)
        });
        assert_grad_close(what, &analytic, &numeric, 1e-4);
    }
}

/// The soft targets of batch `b` at contexts `z` (no gradient).
fn targets(t: &Trainer, s: &Sac, b: &ReplayBatch, z: &Mat, eps: &[f64]) -> Vec<f64> {
    let mut y = Vec::new();
    let tr = transitions(b, z);
    let mut ws = LossWorkspace::default();
    soft_targets(
        t.agent.policy(),
        &s.targets,
        &tr,
        s.input,
        0.7,
        0.9,
        eps,
        &mut ws,
        &mut y,
    );
    y
}

/// PEARL under SAC: the critics' loss through `z = μ + σ ε` (`ε` fixed) plus `kl_weight` ×
/// the KL averaged over the transitions, against central differences w.r.t. every parameter
/// of the factor network.
#[test]
fn the_pearl_posterior_learns_from_the_critics_and_the_kl() {
    let w = 0.3;
    for continuous in [true, false] {
        let c = config(continuous, |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.kl_weight = w;
        });
        let (mut t, b, _) = step_inputs(c);
        let s = sac(&mut t).clone();
        let (m, l) = (b.obs.rows(), t.agent.latent_dim());
        let noise = Mat::from_rows(m, l, normals(m * l, 5));
        let mut loss = PearlLoss {
            s: &s,
            b: &b,
            noise: &noise,
            per: 1,
            w,
            y: Vec::new(),
        };
        let z = loss.z(&t.agent, &mut EncoderCache::default());
        loss.y = targets(&t, &s, &b, &z, &normals(m, 1));
        let (critic, kl) = loss.backward(&mut t.agent.clone());
        assert!(kl > 0.0, "a posterior other than the prior has a KL: {kl}");
        assert!((critic + kl - loss.value(&t.agent)).abs() < 1e-12);
        loss.gradcheck(&t.agent, "pearl factors");
    }
}

/// PEARL's meta-batch: 4 episodes × 4 transitions, one posterior sample per episode spread
/// over its transitions; the whole encoder loss (critics + KL over the 4 contexts) against
/// central differences through `spread` and its backward `gather`.
#[test]
fn a_meta_batch_shares_one_sample_per_episode_and_sums_its_gradient() {
    let w = 0.2;
    let c = config(false, |c| {
        c.agent.encoder = EncoderKind::Pearl;
        c.train.kl_weight = w;
        c.train.sac.meta_batch = Some(4);
    });
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let s = sac(&mut t).clone();
    let mut b = ReplayBatch::default();
    s.replay
        .sample_episodes(4, 4, &mut Rng::seed_from_u64(9), &mut b);
    let noise = context_noise(&t, &b);
    let (loss, z) = meta_batch_loss(&t, &s, &b, &noise, w);
    for r in 0..16 {
        assert_eq!(z.row(r), z.row(4 * (r / 4)), "one z per episode");
    }
    loss.gradcheck(&t.agent, "pearl factors, meta-batch");
}

/// A fixed `ε` per context row of `b` (seeded).
fn context_noise(t: &Trainer, b: &ReplayBatch) -> Mat {
    let (k, l) = (b.features.rows(), t.agent.latent_dim());
    Mat::from_rows(k, l, normals(k * l, 6))
}

/// The whole encoder loss of meta-batch `b` (`b.per` transitions per context) at `t`'s agent,
/// its targets held at the contexts' `z`; returns the loss and that `z`.
fn meta_batch_loss<'a>(
    t: &Trainer,
    s: &'a Sac,
    b: &'a ReplayBatch,
    noise: &'a Mat,
    w: f64,
) -> (PearlLoss<'a>, Mat) {
    let mut loss = PearlLoss {
        s,
        b,
        noise,
        per: b.per,
        w,
        y: Vec::new(),
    };
    let z = loss.z(&t.agent, &mut EncoderCache::default());
    loss.y = targets(t, s, b, &z, &[]);
    (loss, z)
}

/// A PEARL encoder's gradient step uses a sample of each transition's posterior, `μ + σ ε`
/// with `ε ≠ 0`, not its mean; a deterministic encoder's z is its output.
#[test]
fn a_pearl_step_samples_the_posterior() {
    let c = config(true, |c| c.agent.encoder = EncoderKind::Pearl);
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let Algorithm::Sac(s) = &t.algorithm else {
        panic!("a SAC run")
    };
    let ws = &s.ws;
    assert!(ws.z.rows() > 0, "a gradient step ran");
    let (mu, sigma) = t.agent.encoder().unwrap().posterior(&ws.encoder).unwrap();
    let mut off = 0;
    for i in 0..ws.z.rows() {
        for j in 0..ws.z.cols() {
            let e = ws.noise.get(i, j);
            assert_eq!(ws.z.get(i, j), mu.get(i, j) + sigma.get(i, j) * e);
            off += usize::from(e != 0.0);
        }
    }
    assert_eq!(off, ws.z.rows() * ws.z.cols(), "every ε drawn");
}

/// The gradient step itself: a meta-batch of k = 2 episodes × 8 transitions (k ≠ batch / k,
/// so a swap shows), one context per episode, and PEARL's KL of the step's two posteriors in
/// its loss (loss − critics − actor).
#[test]
fn a_pearl_gradient_step_encodes_k_episodes_and_adds_their_kl() {
    let w = 0.4;
    let c = config(false, |c| {
        c.agent.encoder = EncoderKind::Pearl;
        c.train.kl_weight = w;
        c.train.sac.meta_batch = Some(2);
    });
    assert_eq!(c.train.sac.batch_size, 16);
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    let mut agent = t.agent.clone();
    let s = sac(&mut t);
    let stats = s
        .gradient_step(&mut agent, &mut Rng::seed_from_u64(4), 7)
        .unwrap();
    let ws = &s.ws;
    assert_eq!(
        (ws.batch.features.rows(), ws.batch.per, ws.z.rows()),
        (2, 8, 16)
    );
    let (mu, sigma) = agent.encoder().unwrap().posterior(&ws.encoder).unwrap();
    assert_eq!(mu.rows(), 2, "one posterior per episode");
    let (mut a, mut b) = (Mat::zeros(2, mu.cols()), Mat::zeros(2, mu.cols()));
    let kl = kl_to_standard_normal(mu, sigma, w / 2.0, &mut a, &mut b);
    assert!(kl > 0.0);
    let l = &stats.loss;
    let rest = l.loss - l.value_loss - l.policy_loss;
    assert!(
        (rest - kl).abs() < 1e-9 * (1.0 + kl),
        "{rest} against the KL {kl}"
    );
}

/// PEARL's per-task contexts (`train.sac.context = "recent"`) on CartPole's two fixed variants,
/// 4 episodes per update (episodes 0 and 2 in variant 0, 1 and 3 in variant 1), contexts of 5
/// transitions from probes of 3, a meta-batch of 8 episodes × 2 transitions.
fn recent(edit: impl FnOnce(&mut crate::config::Config)) -> Trainer {
    let c = config(false, |c| {
        c.agent.encoder = EncoderKind::Pearl;
        c.agent.probe_features = crate::data::ProbeLayout::PlainReward;
        c.train.kl_weight = 0.3;
        c.train.sac.meta_batch = Some(8);
        c.train.sac.context = crate::config::SacContext::Recent;
        c.train.sac.context_size = Some(5);
        c.train.sac.context_buffer = 1000;
        c.train.episodes_per_update = 4;
        edit(c);
    });
    let mut t = Trainer::new(c, 3);
    t.update().unwrap();
    t
}

/// Each variant's ring holds, in order, each of its episodes' probe (the encoder input the
/// episode ran with) followed by every transition of that episode proper, in the probe's
/// layout — and nothing of the other variant's episodes.
#[test]
fn a_tasks_recent_transitions_are_its_probes_and_its_episodes() {
    let mut t = recent(|_| {});
    let (kind, layout) = (t.agent.kind(), t.agent.probe_layout().unwrap());
    let history = t
        .batch
        .history
        .clone()
        .expect("training kept the transitions");
    let features = t.batch.features.clone();
    let c = sac(&mut t).contexts.as_ref().expect("recent contexts");
    assert_eq!(c.size, 5);
    let per = c.rings.per();
    assert_eq!(per, layout.per_step(kind));
    assert_eq!(history.len(), 4);
    for v in 0..2 {
        let mut want: Vec<Vec<f64>> = Vec::new();
        // Variants round-robin: episodes v and v + 2 ran in variant v.
        for e in [v, v + 2] {
            want.extend(features.row(e).chunks(per).map(<[f64]>::to_vec));
            assert!(!history[e].is_empty(), "an episode proper ran");
            for tr in &history[e] {
                let mut chunk = vec![0.0; per];
                tr.write_features(kind, layout, &mut chunk);
                want.push(chunk);
            }
        }
        assert_eq!(
            c.rings.len(v),
            want.len(),
            "variant {v}: 2 × (3 probe + episode)"
        );
        for (i, w) in want.iter().enumerate() {
            assert_eq!(c.rings.get(v, i), &w[..], "variant {v}, transition {i}");
        }
    }
}

/// A gradient step's contexts are `context_size` transitions of each drawn episode's own
/// task (every drawn one in that task's ring, episodes' as well as probes'), and the whole
/// encoder loss through those wider contexts matches central differences.
#[test]
fn a_recent_context_is_drawn_from_its_own_tasks_transitions() {
    let mut t = recent(|_| {});
    let probes = t.batch.features.clone();
    let mut agent = t.agent.clone();
    let s = sac(&mut t);
    s.gradient_step(&mut agent, &mut Rng::seed_from_u64(4), 7)
        .unwrap();
    let contexts = &s.contexts.as_ref().unwrap().rings;
    let b = s.ws.batch.clone();
    let per = contexts.per();
    assert_eq!((b.features.rows(), b.features.cols()), (8, 5 * per));
    let ring = |task: usize| -> Vec<&[f64]> {
        (0..contexts.len(task))
            .map(|i| contexts.get(task, i))
            .collect()
    };
    let mut tasks = b.tasks.clone();
    for (j, &task) in b.tasks.iter().enumerate() {
        let own = ring(task);
        let other = ring(1 - task);
        let chunks: Vec<&[f64]> = b.features.row(j).chunks(per).collect();
        assert!(
            chunks.iter().all(|c| own.contains(c)),
            "row {j}: task {task}'s own"
        );
        assert!(
            chunks.iter().any(|c| !other.contains(c)),
            "row {j} tells its task from the other"
        );
    }
    tasks.sort_unstable();
    tasks.dedup();
    assert_eq!(tasks, vec![0, 1], "both tasks drawn");
    let probe_chunks: Vec<&[f64]> = (0..probes.rows())
        .flat_map(|e| probes.row(e).chunks(per))
        .collect();
    assert!(
        b.features
            .as_slice()
            .chunks(per)
            .any(|c| !probe_chunks.contains(&c)),
        "the contexts hold transitions of the episodes proper, not only probes"
    );

    let s = s.clone();
    let noise = context_noise(&t, &b);
    let (loss, _) = meta_batch_loss(&t, &s, &b, &noise, 0.3);
    loss.gradcheck(&t.agent, "pearl factors, recent contexts of 5");
}

/// `"recent"` changes what the encoder learns; the default keeps no transitions (its bits are
/// pinned in tests/pinned.rs: PEARL-SAC with the probe context).
#[test]
fn recent_contexts_change_what_the_encoder_learns() {
    let train = |context| {
        let c = config(false, |c| {
            c.agent.encoder = EncoderKind::Pearl;
            c.train.sac.meta_batch = Some(8);
            c.train.sac.context = context;
        });
        let mut t = Trainer::new(c, 3);
        for _ in 0..3 {
            t.update().unwrap();
        }
        (
            t.agent.encoder().unwrap().flat_params(),
            t.batch.history.is_some(),
        )
    };
    let (base, kept) = train(crate::config::SacContext::Probe);
    assert!(!kept, "the probe context keeps no transitions");
    let (recent, kept) = train(crate::config::SacContext::Recent);
    assert!(kept);
    assert_ne!(base, recent, "the contexts are other transitions");
}
