//! Bad input gets a clear error, exit code 2, and nothing written.

mod common;

use common::{default_config, metarl};

const V: &str = r#"{"name": "a", "params": {"masspole": 0.1}}"#;

/// `(config text, substring stderr must contain)`: the field path, or what is wrong.
fn cases() -> Vec<(String, &'static str)> {
    let with = |extra: &str| format!(r#"{{"train_variants": [{V}], {extra}}}"#);
    let variant = |params: &str| {
        format!(r#"{{"train_variants": [{{"name": "a", "params": {{{params}}}}}]}}"#)
    };
    let mut cases = vec![
        (String::new(), "empty"),
        ("   \n".into(), "empty"),
        (r#"{"train_variants": [{"name": "a""#.into(), "truncated"),
        ("[1, 2]".into(), "expected a JSON object"),
        ("42".into(), "expected a JSON object"),
        ("{}".into(), "missing field `train_variants`"),
        (
            r#"{"train_variants": []}"#.into(),
            "train_variants: needs at least one",
        ),
        (with(r#""trian": {}"#), "did you mean `train`"),
        (
            variant(r#""lenght": 0.5"#),
            "train_variants[0].params.lenght: unknown field `lenght`",
        ),
        (variant(r#""lenght": 0.5"#), "did you mean `length`"),
        (
            variant(r#""masspole": -0.1"#),
            "train_variants[0].params.masspole",
        ),
        (
            variant(r#""masspole": 0"#),
            "train_variants[0].params.masspole",
        ),
        (variant(r#""length": 0"#), "train_variants[0].params.length"),
        (
            variant(r#""masscart": -1"#),
            "train_variants[0].params.masscart",
        ),
        (variant(r#""tau": 0"#), "train_variants[0].params.tau"),
        (
            variant(r#""force_mag": 0"#),
            "train_variants[0].params.force_mag",
        ),
        (
            variant(r#""gravity": -9.8"#),
            "train_variants[0].params.gravity",
        ),
        (
            variant(r#""max_steps": 0"#),
            "train_variants[0].params.max_steps",
        ),
        (
            variant(r#""max_steps": -5"#),
            "train_variants[0].params.max_steps",
        ),
        (
            variant(r#""masspole": "heavy""#),
            "train_variants[0].params.masspole: invalid type",
        ),
        (
            variant(r#""integrator": "rk4""#),
            "train_variants[0].params.integrator: unknown variant",
        ),
        (
            variant(r#""masspole": 1e999"#),
            "train_variants[0].params.masspole",
        ),
        (with(r#""env": {"tau": -0.02}"#), "env.tau"),
        // A range in `env` is checked as in a variant's params, and the message quotes it;
        // a well-formed one is sent to the variants (in `env` it trained at its centre).
        (
            with(r#""env": {"masspole": {"uniform": [0.1, 0.3]}}"#),
            r#"env.masspole: {"uniform": [0.1, 0.3]}: a range is drawn per variant"#,
        ),
        (
            with(r#""env": {"force_mag": {"uniform": [-2, 4]}}"#),
            r#"env.force_mag: {"uniform": [-2, 4]} includes 0"#,
        ),
        (
            with(r#""env": {"force_mag": {"uniform": [-1, 1]}}"#),
            r#"env.force_mag: {"uniform": [-1, 1]} includes 0"#,
        ),
        (
            with(r#""env": {"masspole": {"uniform": [0.3, 0.1]}}"#),
            r#"env.masspole: {"uniform": [0.3, 0.1]} needs finite bounds"#,
        ),
        (
            with(r#""env": {"masspole": {"log_uniform": [0.3, 0.05]}}"#),
            r#"env.masspole: {"log_uniform": [0.3, 0.05]} needs finite bounds"#,
        ),
        (
            with(r#""env": {"masspole": {"uniform": [0, 1]}}"#),
            r#"env.masspole: {"uniform": [0, 1]}: its end 0 must be"#,
        ),
        (
            with(r#""env": {"masspole": {"uniform": [-5, -1]}}"#),
            r#"env.masspole: {"uniform": [-5, -1]}: its end -5 must be"#,
        ),
        (
            with(r#""env": {"length": {"log_uniform": [-1, 2]}}"#),
            r#"env.length: {"log_uniform": [-1, 2]} needs bounds of one sign"#,
        ),
        (
            with(r#""env": {"gravity": {"log_uniform": [0, 9.8]}}"#),
            r#"env.gravity: {"log_uniform": [0, 9.8]} needs bounds of one sign"#,
        ),
        (
            with(r#""env": {"gravity": {"uniform": [-1, 9.8]}}"#),
            r#"env.gravity: {"uniform": [-1, 9.8]}: its end -1 must be"#,
        ),
        (
            with(r#""env": {"tau": {"uniform": [0, 0.02]}}"#),
            r#"env.tau: {"uniform": [0, 0.02]}: its end 0 must be"#,
        ),
        (
            with(r#""env": {"masscart": {"uniform": [-1, 2]}}"#),
            r#"env.masscart: {"uniform": [-1, 2]} includes 0"#,
        ),
        (
            variant(r#""masspole": {"uniform": [0.3, 0.1]}"#),
            r#"train_variants[0].params.masspole: {"uniform": [0.3, 0.1]} needs finite bounds"#,
        ),
        (
            variant(r#""masspole": {"uniform": [-5, -1]}"#),
            r#"train_variants[0].params.masspole: {"uniform": [-5, -1]}: its end -5 must be"#,
        ),
        (
            format!(r#"{{"train_variants": [{V}, {V}]}}"#),
            "train_variants[1].name: `a` is used by another variant",
        ),
        (
            format!(r#"{{"train_variants": [{V}], "unseen_variants": [{V}]}}"#),
            "unseen_variants[0].name",
        ),
        (
            r#"{"train_variants": [{"name": ""}]}"#.into(),
            "train_variants[0].name: must not be empty",
        ),
        (
            r#"{"train_variants": [{"params": {}}]}"#.into(),
            "train_variants[0]: missing field `name`",
        ),
        (with(r#""agent": {"probe_steps": 0}"#), "agent.probe_steps"),
        (with(r#""agent": {"latent_dim": 0}"#), "agent.latent_dim"),
        (
            with(r#""agent": {"policy_hidden": [64, 0]}"#),
            "agent.policy_hidden[1]",
        ),
        (
            with(r#""agent": {"encoder_hidden": [1000000]}"#),
            "agent.encoder_hidden[0]",
        ),
        (
            with(r#""agent": {"encoder": "gru", "encoder_hidden": []}"#),
            "agent.encoder_hidden: a gru encoder",
        ),
        (
            with(r#""agent": {"encoder": "gru", "encoder_hidden": [4096]}"#),
            "parameters is more than the supported",
        ),
        (
            with(r#""agent": {"activation": "sigmoid"}"#),
            "agent.activation: unknown variant",
        ),
        (
            with(r#""agent": {"probe_policy": "greedy"}"#),
            "agent.probe_policy",
        ),
        (
            with(r#""agent": {"probe_policy": "learned", "probe_hidden": []}"#),
            "agent.probe_hidden: needs at least one width",
        ),
        (
            with(r#""agent": {"probe_policy": "learned", "probe_hidden": [16, 0]}"#),
            "agent.probe_hidden[1]: must be at least 1",
        ),
        (
            with(r#""agent": {"probe_hidden": [16]}"#),
            "agent.probe_hidden: only the learned probe policy has a network",
        ),
        (
            with(r#""train": {"probe_weight": -1}"#),
            "train.probe_weight",
        ),
        (
            with(r#""train": {"probe_entropy": -0.5}"#),
            "train.probe_entropy",
        ),
        (
            with(r#""agent": {"conditioning": "film", "policy_hidden": []}"#),
            "agent.conditioning",
        ),
        (
            with(r#""agent": {"context": "oracle"}"#),
            "agent.context: an oracle",
        ),
        (
            with(r#""agent": {"context": "none", "reencode_every": 5}"#),
            "agent.reencode_every",
        ),
        (
            with(r#""agent": {"reencode_every": -1}"#),
            "agent.reencode_every",
        ),
        (
            with(r#""agent": {"method": "rnn"}"#),
            "agent.method: unknown variant `rnn`",
        ),
        (
            with(r#""agent": {"method": "rl2", "rl2_hidden": 0}"#),
            "agent.rl2_hidden: must be at least 1",
        ),
        (
            with(r#""agent": {"method": "rl2", "rl2_hidden": 5000}"#),
            "agent.rl2_hidden",
        ),
        (
            with(r#""agent": {"method": "rl2"}, "train": {"algorithm": "ppo"}"#),
            "train.algorithm: RL² (agent.method \"rl2\") trains with \"reinforce\" only",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"algorithm": "ppo"}"#),
            "train.algorithm: MAML (agent.method \"maml\") adapts and meta-trains with",
        ),
        (
            with(r#""agent": {"method": "maml", "reencode_every": 5}"#),
            "agent.reencode_every: unknown field for agent.method \"maml\" (a field of \"context\" and \"flap\")",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "baseline_loo": true}"#),
            "train.baseline_loo: REINFORCE's baseline, and train.algorithm is \"ppo\"",
        ),
        (
            with(r#""agent": {"rl2_hidden": 16}"#),
            "agent.rl2_hidden: unknown field for agent.method \"context\" (a field of \"rl2\")",
        ),
        (
            with(r#""agent": {"method": "rl2", "encoder": "set"}"#),
            "agent.encoder: unknown field for agent.method \"rl2\"",
        ),
        (
            with(r#""agent": {"method": "rl2", "conditioning": "film-output"}"#),
            "agent.conditioning: unknown field for agent.method \"rl2\"",
        ),
        (
            with(r#""agent": {"method": "rl2", "probe_policy": "learned"}"#),
            "agent.probe_policy: unknown field for agent.method \"rl2\"",
        ),
        (
            with(r#""agent": {"method": "rl2"}, "train": {"decoder_weight": 1.0}"#),
            "train.decoder_weight: unknown field for agent.method \"rl2\"",
        ),
        (
            with(r#""agent": {"method": "reptile"}"#),
            "agent.method: unknown variant",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"inner_steps": 0}"#),
            "train.inner_steps: 0 with agent.method \"maml\"",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"inner_lr": 0}"#),
            "train.inner_lr",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"inner_lr": -0.1}"#),
            "train.inner_lr",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"inner_episodes": 0}"#),
            "train.inner_episodes",
        ),
        (
            with(r#""agent": {"method": "maml", "context": "oracle"}"#),
            "agent.context: unknown field for agent.method \"maml\"",
        ),
        (
            with(r#""agent": {"method": "maml", "conditioning": "film-output"}"#),
            "agent.conditioning: unknown field for agent.method \"maml\"",
        ),
        (
            with(r#""agent": {"method": "maml"}, "train": {"decoder_weight": 1}"#),
            "train.decoder_weight: unknown field for agent.method \"maml\"",
        ),
        (
            with(r#""train": {"inner_steps": 3}"#),
            "train.inner_steps: unknown field for agent.method \"context\" (a field of \"maml\")",
        ),
        (
            with(r#""train": {"context_warmup_updates": 5, "context_warmup_steps": 3}"#),
            "train.context_warmup_steps",
        ),
        (
            with(r#""train": {"learning_rate": 0}"#),
            "train.learning_rate",
        ),
        (
            with(r#""train": {"learning_rate": -0.001}"#),
            "train.learning_rate",
        ),
        (with(r#""train": {"gamma": 1.5}"#), "train.gamma"),
        (with(r#""train": {"gamma": 0}"#), "train.gamma"),
        (
            with(r#""train": {"episodes_per_update": 0}"#),
            "train.episodes_per_update",
        ),
        (
            format!(
                r#"{{"train_variants": [{V}, {{"name": "b", "params": {{"masspole": 0.2}}}}], "train": {{"episodes_per_update": 3}}}}"#
            ),
            "train.episodes_per_update: 3 is not a multiple of the 2",
        ),
        (with(r#""train": {"grad_clip": 0}"#), "train.grad_clip"),
        (
            with(r#""train": {"entropy_coef": -1}"#),
            "train.entropy_coef",
        ),
        (with(r#""train": {"aux_weight": -1}"#), "train.aux_weight"),
        (
            with(r#""train": {"sac": {"tau": 0.5}}"#),
            "train.sac: SAC's settings, and train.algorithm is \"reinforce\"",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"tau": 0}}"#),
            "train.sac.tau: 0 must be in (0, 1]",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"batch_size": 0}}"#),
            "train.sac.batch_size: must be at least 1",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"replay": 10}}"#),
            "train.sac.replay: unknown field `replay`",
        ),
        (
            with(r#""agent": {"method": "rl2"}, "train": {"algorithm": "sac"}"#),
            "agent.method: train.algorithm \"sac\" does not train agent.method \"rl2\" yet",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"replay_size": 500}}"#),
            "train.sac.learning_starts: 1000 transitions before the first gradient step, but train.sac.replay_size keeps only 500",
        ),
        (
            with(r#""train": {"algorithm": "sac", "entropy_coef": 0.01}"#),
            "train.entropy_coef: a setting of REINFORCE or PPO, and train.algorithm is \"sac\"",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"batch_size": 128, "meta_batch": 5}}"#),
            "train.sac.meta_batch: 5 episodes do not divide train.sac.batch_size 128 transitions evenly",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"context_size": 20}}"#),
            "train.sac.context_size: a setting of the contexts drawn from recent transitions, and train.sac.context is \"probe\"",
        ),
        (
            with(r#""train": {"algorithm": "sac", "sac": {"context": "recent"}}"#),
            "train.sac.context: \"recent\" draws transitions for an encoder that reads a set of transitions",
        ),
        (
            r#"{"train_variants": [{"name": "r", "params": {"masspole": {"uniform": [0.05, 0.2]}}}],
                "agent": {"encoder": "pearl"}, "train": {"algorithm": "sac", "sac": {"context": "recent"}}}"#
                .to_string(),
            "train variant \"r\" draws its parameters afresh every episode",
        ),
        (
            with(r#""agent": {"encoder": "gru"}, "train": {"algorithm": "sac", "sac": {"context": "recent"}}"#),
            "train.sac.context: \"recent\" draws transitions for an encoder that reads a set of transitions (agent.encoder \"set\" or \"pearl\")",
        ),
        (
            with(r#""agent": {"encoder": "set"}, "train": {"algorithm": "sac", "sac": {"context": "recent", "context_size": 4096, "meta_batch": null, "batch_size": 65536}}"#),
            "train.sac.context_size: one gradient step's contexts would hold",
        ),
        (
            with(r#""agent": {"encoder": "set"}, "train": {"algorithm": "sac", "sac": {"context": "recent", "context_buffer": 0}}"#),
            "train.sac.context_buffer: must be at least 1",
        ),
        (
            with(r#""agent": {"conditioning": "head"}"#),
            "agent.latent_dim: 8 with agent.conditioning \"head\", whose z is the policy's output layer: (64 + 1) × 2 = 130 numbers; set agent.latent_dim = 130",
        ),
        (
            with(r#""agent": {"conditioning": "head", "latent_dim": 130, "context": "none"}"#),
            "agent.context: \"none\" with agent.conditioning \"head\": z ≡ 0 is an all-zero output layer",
        ),
        (
            with(r#""agent": {"method": "flap", "conditioning": "head", "latent_dim": 130}"#),
            "agent.encoder: \"flat\" with agent.method \"flap\", whose adapter averages its predictions over the probe's transitions (a set encoder)",
        ),
        (
            with(
                r#""agent": {"method": "flap", "encoder": "set", "conditioning": "head", "latent_dim": 130}, "train": {"algorithm": "ppo"}"#,
            ),
            "train.algorithm: agent.method \"flap\" trains its body and per-variant layers by REINFORCE here",
        ),
        (
            with(r#""agent": {"method": "flap", "encoder": "set", "latent_dim": 130}"#),
            "agent.conditioning: agent.method \"flap\" acts with a variant's output layer as z; set agent.conditioning = \"head\"",
        ),
        (
            with(r#""agent": {"probe_features": "reward"}"#),
            "agent.probe_features: unknown variant `reward`, expected one of `plain`, `signed`, `plain-reward`, `signed-reward`",
        ),
        (with(r#""train": {"kl_weight": -0.1}"#), "train.kl_weight"),
        (
            with(r#""train": {"kl_weight": 0.5}"#),
            "train.kl_weight: 0.5 weighs the KL of a \"pearl\" encoder's posterior, and agent.encoder is \"flat\"",
        ),
        (
            with(r#""agent": {"probe_policy": "zero-context"}, "train": {"probe_entropy": 0.1}"#),
            "train.probe_entropy: weighs a learned probe's term, and agent.probe_policy is \"zero-context\"",
        ),
        (
            with(r#""train": {"probe_weight": 2}"#),
            "train.probe_weight: weighs a learned probe's term",
        ),
        (with(r#""agent": {"encoder": "pearls"}"#), "agent.encoder"),
        (
            with(r#""train": {"max_episodes": 0}"#),
            "train.max_episodes",
        ),
        (with(r#""train": {"eval_every": 0}"#), "train.eval_every"),
        (
            with(r#""train": {"algorithm": "dqn"}"#),
            "train.algorithm: unknown variant",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "clip": 0}"#),
            "train.clip: 0 must be in (0, 1)",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "clip": 1.0}"#),
            "train.clip: 1 must be in (0, 1)",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "gae_lambda": 1.5}"#),
            "train.gae_lambda: 1.5 must be in [0, 1]",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "gae_lambda": -0.1}"#),
            "train.gae_lambda",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "ppo_epochs": 0}"#),
            "train.ppo_epochs: must be at least 1",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "minibatches": 0}"#),
            "train.minibatches: must be at least 1",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "episodes_per_update": 3, "minibatches": 4}"#),
            "train.minibatches: 4 minibatches of whole episodes need at least as many",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "value_coef": -1}"#),
            "train.value_coef",
        ),
        (
            with(r#""train": {"algorithm": "ppo", "value_hidden": [64, 0]}"#),
            "train.value_hidden[1]: must be at least 1",
        ),
        (
            with(r#""train": {"algorithm": "ppo"}, "agent": {"probe_policy": "learned"}"#),
            "train.algorithm: \"ppo\" does not train a learned probe policy",
        ),
        (
            with(r#""train": {"baseline": "learned"}"#),
            "train.baseline: unknown variant",
        ),
        (with(r#""eval": {"trials": 0}"#), "eval.trials"),
        (
            with(r#""eval": {"threshold": 250}"#),
            "eval.threshold: 250 can never be reached",
        ),
        (with(r#""seed": -1"#), "seed"),
        (
            with(r#""name": "../../etc""#),
            "name: `../../etc` must be a plain directory name",
        ),
        (
            format!(
                r#"{{"train_variants": [{V}, {{"name": "b", "params": {{"masspole": 0.1}}}}]}}"#
            ),
            "train_variants[1]: `b` has the same parameters as `a`",
        ),
        (
            format!(r#"{{"train_variants": [{V}]}} trailing"#),
            "trailing",
        ),
    ];
    // Pendulum (`env.kind`): its own table, its own threshold rule, what cannot take its
    // continuous torque yet.
    let pendulum = |env: &str, params: &str, extra: &str| {
        format!(
            r#"{{"env": {{"kind": "pendulum"{env}}},
                "train_variants": [{{"name": "a", "params": {{{params}}}}}],
                "eval": {{"threshold": -100}}{extra}}}"#
        )
    };
    let p = |params: &str| pendulum("", params, "");
    cases.extend([
        (
            with(r#""env": {"kind": "lunar"}"#),
            "env.kind: unknown variant `lunar`",
        ),
        (
            r#"{"env": {"kind": "mountain-car-continuous"}, "train_variants": [{"name": "a"}], "eval": {"threshold": 100}}"#.into(),
            "eval.threshold: 100 can never be reached: MountainCar's returns are at most 100",
        ),
        (
            r#"{"env": {"kind": "mountain-car-continuous"}, "train_variants": [{"name": "a", "params": {"power": -0.001}}], "eval": {"threshold": 90}}"#.into(),
            "train_variants[0].params.power",
        ),
        (
            r#"{"env": {"kind": "mountain-car-continuous"}, "train_variants": [{"name": "a", "params": {"m": 1.0}}], "eval": {"threshold": 90}}"#.into(),
            "train_variants[0].params.m: not a parameter of mountain-car-continuous",
        ),
        (
            with(r#""env": {"kind": "acrobot"}"#),
            "train_variants[0].params.masspole: not a parameter of acrobot",
        ),
        (
            r#"{"env": {"kind": "acrobot"}, "train_variants": [{"name": "a", "params": {"link_mass_2": -1}}], "eval": {"threshold": -100}}"#.into(),
            "train_variants[0].params.link_mass_2",
        ),
        (
            r#"{"env": {"kind": "acrobot"}, "train_variants": [{"name": "a"}]}"#.into(),
            "eval.threshold: 195 can never be reached: Acrobot's returns are at most 0",
        ),
        (
            r#"{"env": {"kind": "pendulum"}, "train_variants": [{"name": "a"}], "agent": {"method": "rl2"}, "eval": {"threshold": -500}}"#.into(),
            r#"agent.method: "rl2" does not take continuous actions yet, and env.kind "pendulum" has them"#,
        ),
        (
            r#"{"env": {"kind": "grid-navi"}, "train_variants": [{"name": "a", "params": {"goal_x": 5}}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}}"#.into(),
            "train_variants[0].params.goal_x = 5: must be a cell of the grid",
        ),
        (
            r#"{"env": {"kind": "grid-navi"}, "train_variants": [{"name": "a", "params": {"goal_x": 2}}, {"name": "b", "params": {"goal_x": 3}}], "eval": {"threshold": 5}}"#.into(),
            r#"agent.probe_features: "plain" on env.kind "grid-navi""#,
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a", "params": {"goal_angle": 3.5}}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}}"#.into(),
            "train_variants[0].params.goal_angle = 3.5: must be an angle in [0, π]",
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a", "params": {"goal_angle": 0.5}}, {"name": "b", "params": {"goal_angle": 2}}], "eval": {"threshold": 5}}"#.into(),
            r#"agent.probe_features: "plain" on env.kind "point-robot", where the goal shows in the reward only"#,
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a", "params": {"goal_angle": 0.5}}], "agent": {"probe_features": "signed-reward"}, "eval": {"threshold": 5}}"#.into(),
            "a signed layout takes one action number",
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a", "params": {"goal_angle": 0.5}}], "agent": {"context": "none", "probe_features": "signed"}, "eval": {"threshold": 5}}"#.into(),
            "a signed layout takes one action number",
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a", "params": {"goal_angle": 0.5, "reward": "dense"}}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}}"#.into(),
            "eval.threshold: 5 can never be reached: the point robot's dense returns are at most 0",
        ),
        (
            r#"{"env": {"kind": "point-robot", "reward": "shaped"}, "train_variants": [{"name": "a"}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}}"#.into(),
            "env.reward",
        ),
        (
            r#"{"env": {"kind": "point-robot"}, "train_variants": [{"name": "a"}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 25}}"#.into(),
            "eval.threshold: 25 can never be reached",
        ),
        (
            r#"{"env": {"kind": "point-robot", "reward": "dense"}, "train_variants": [{"name": "a"}], "agent": {"probe_features": "plain-reward"}, "eval": {"threshold": 5}}"#.into(),
            "eval.threshold: 5 can never be reached: the point robot's dense returns are at most 0",
        ),
        (
            p(r#""masspole": 0.2"#),
            "train_variants[0].params.masspole: not a parameter of pendulum",
        ),
        (
            variant(r#""m": 0.5"#),
            "train_variants[0].params.m: not a parameter of cartpole",
        ),
        (
            pendulum(r#", "length": 0.5"#, r#""m": 0.5"#, ""),
            "env.length: not a parameter of pendulum",
        ),
        (p(r#""m": -1"#), "train_variants[0].params.m"),
        (p(r#""l": 0"#), "train_variants[0].params.l"),
        (
            p(r#""m": {"uniform": [-1, 1]}"#),
            "train_variants[0].params.m: {\"uniform\": [-1, 1]} includes 0",
        ),
        (pendulum(r#", "dt": 0"#, r#""m": 0.5"#, ""), "env.dt"),
        (
            pendulum(r#", "max_torque": 0"#, r#""m": 0.5"#, ""),
            "env.max_torque",
        ),
        (
            p(r#""max_torque": -2"#),
            "train_variants[0].params.max_torque",
        ),
        (
            pendulum(
                r#", "init_theta_low": 1, "init_theta_high": 0"#,
                r#""m": 0.5"#,
                "",
            ),
            "env.init_theta_low",
        ),
        (
            p(r#""kind": "pendulum", "m": 0.5"#),
            "train_variants[0].params.kind: the environment is chosen once",
        ),
        (
            r#"{"env": {"kind": "pendulum"}, "train_variants": [{"name": "a"}]}"#.into(),
            "eval.threshold: 195 can never be reached",
        ),
        (
            pendulum("", r#""m": 0.5"#, r#", "agent": {"method": "rl2"}"#),
            r#"agent.method: "rl2" does not take continuous actions"#,
        ),
        (
            pendulum("", r#""m": 0.5"#, r#", "agent": {"method": "maml"}"#),
            r#"agent.method: "maml" does not take continuous actions"#,
        ),
        (
            pendulum(
                "",
                r#""m": 0.5"#,
                r#", "agent": {"probe_policy": "learned"}"#,
            ),
            "agent.probe_policy",
        ),
        (
            pendulum("", r#""m": 0.5"#, r#", "train": {"decoder_weight": 1}"#),
            "train.decoder_weight",
        ),
        (
            with(r#""train": {"reward_decoder_weight": -1}"#),
            "train.reward_decoder_weight",
        ),
        (
            with(r#""agent": {"method": "rl2"}, "train": {"reward_decoder_weight": 1}"#),
            "train.reward_decoder_weight: unknown field for agent.method \"rl2\"",
        ),
        (
            with(r#""train": {"algorithm": "sac", "reward_decoder_weight": 1}"#),
            "train.reward_decoder_weight",
        ),
    ]);
    cases
}

#[test]
fn malformed_configs_exit_2_name_the_field_and_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = cases();
    assert_eq!(
        cases.len(),
        171,
        "a case was added or lost: update the count"
    );
    for (i, (text, expect)) in cases.iter().enumerate() {
        let cfg = tmp.path().join(format!("bad-{i}.json"));
        std::fs::write(&cfg, text).unwrap();
        let out = tmp.path().join(format!("out-{i}"));
        let o = metarl(
            tmp.path(),
            &[
                "train",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {i} ({text}): {err}");
        assert!(
            err.contains(&format!("bad-{i}.json")),
            "case {i}: file not named: {err}"
        );
        assert!(
            err.contains(expect),
            "case {i} ({text}): expected `{expect}` in: {err}"
        );
        assert!(!err.contains("panicked"), "case {i}: {err}");
        assert!(!out.exists(), "case {i}: wrote {out:?}");
    }
    assert!(!tmp.path().join("runs").exists());
}

#[test]
fn unreadable_config_files_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("binary.json"), [0x7b, 0xff, 0xfe, 0x00]).unwrap();
    std::fs::create_dir(tmp.path().join("adir.json")).unwrap();
    for (file, expect) in [
        ("binary.json", "not UTF-8"),
        ("adir.json", "is a directory"),
        ("missing.json", "no such file"),
    ] {
        let o = metarl(tmp.path(), &["train", "--config", file]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(file) && err.contains(expect), "{file}: {err}");
    }
}

#[test]
fn bad_command_lines_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    for args in [
        vec!["train"],
        vec!["frobnicate"],
        vec!["train", "--config", "x.json", "--seeds", "5..2"],
        vec!["eval", "--trials", "abc"],
    ] {
        let o = metarl(tmp.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!o.stderr.is_empty());
    }
}

/// Train a tiny run once, then corrupt its checkpoint in every way we can think of.
#[test]
fn damaged_checkpoints_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = default_config();
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "good",
            "--quiet",
        ],
    );
    assert!(o.status.success());
    let good = std::fs::read_to_string(tmp.path().join("good/model.json")).unwrap();
    let value: serde_json::Value = serde_json::from_str(&good).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = value.clone();
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(String, &str)> = vec![
        (good[..good.len() / 2].to_string(), "truncated"),
        (String::new(), "empty"),
        ("garbage".into(), "not valid JSON"),
        (
            edit(&|v| v["format_version"] = 99.into()),
            "format version 99",
        ),
        (
            edit(&|v| {
                v.as_object_mut().unwrap().remove("format_version");
            }),
            "not a metarl checkpoint",
        ),
        (
            edit(&|v| {
                v["networks"][1]["params"].as_array_mut().unwrap().pop();
            }),
            "policy",
        ),
        (
            edit(&|v| v["networks"][0]["sizes"] = serde_json::json!([135, 64, 8])),
            "encoder sizes",
        ),
        (
            edit(&|v| v["config"]["agent"]["latent_dim"] = 4.into()),
            "encoder sizes",
        ),
        (
            edit(&|v| v["config"]["train"]["gamma"] = 7.into()),
            "stored config: train.gamma",
        ),
        (edit(&|v| v["seed"] = "zero".into()), "seed"),
        (
            edit(&|v| {
                v["state"]["adam"]["m"].as_array_mut().unwrap().pop();
            }),
            "state.adam",
        ),
        (
            edit(&|v| v["networks"][1]["name"] = "policy2".into()),
            "no `policy` network",
        ),
        (
            edit(&|v| v["state"]["warmup_adam"] = v["state"]["adam"].clone()),
            "state.warmup_adam: present",
        ),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("bad-{i}"));
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("model.json"), text).unwrap();
        let o = metarl(tmp.path(), &["eval", "--run", dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {i}: {err}");
        assert!(
            err.contains("model.json") && err.contains(expect),
            "case {i}: expected `{expect}`: {err}"
        );
        assert!(!err.contains("panicked"), "case {i}: {err}");
    }
}

/// A SAC run's replay buffer, critics and temperature are not checkpointed: `--resume` of an
/// unfinished SAC run trains the seed again from the start, to the bytes of an uninterrupted
/// run. (Its checkpoint is made unfinished by removing the summary a finished run has.)
#[test]
fn an_unfinished_sac_run_resumes_from_the_start_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/reversed-sac.json");
    let o = metarl(
        tmp.path(),
        &[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--set",
            "train.max_episodes=18",
            "--set",
            "train.sac.learning_starts=100",
            "--out",
            "sac",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let path = tmp.path().join("sac/model.json");
    let finished = std::fs::read(&path).unwrap();
    let mut value: serde_json::Value = serde_json::from_slice(&finished).unwrap();
    value.as_object_mut().unwrap().remove("summary");
    std::fs::write(&path, value.to_string()).unwrap();
    let o = metarl(tmp.path(), &["train", "--resume", "sac", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&path).unwrap(), finished);
}
