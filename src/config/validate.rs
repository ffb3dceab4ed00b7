//! [`Config::validate`]: every semantic check of a config, section by section, and its
//! warnings (what is accepted but likely a mistake). SAC's checks are in [`super::sac`].

use super::parse::spelling;
use super::{
    AlgorithmKind, Config, ContextKind, EncoderKind, Method, ProbePolicy, ResolvedVariant,
    TrainConfig,
};
use crate::env::{EnvParams, ParamRef};

/// An unseen variant whose every parameter is within this relative distance of a training
/// variant's (`|u − t| / max(|u|, |t|)`) draws a warning: 1%. The shipped configs' nearest
/// pair differs by 30% (`medium-rev-7`'s force_mag −7 against `medium-rev`'s −10), and a 1%
/// change of a pole's mass or length is within what one trained policy balances anyway.
pub const NEAR_RELATIVE: f64 = 0.01;

/// The largest relative difference over every parameter, and in which.
fn relative_distance(a: &EnvParams, b: &EnvParams) -> (f64, &'static str) {
    a.kind()
        .params()
        .map(|spec| {
            let (x, y) = (spec.get(a), spec.get(b));
            let scale = x.abs().max(y.abs());
            let d = if scale == 0.0 {
                0.0
            } else {
                (x - y).abs() / scale
            };
            (d, spec.name())
        })
        .fold((0.0, "none"), |m, d| if d.0 > m.0 { d } else { m })
}

impl Config {
    /// Every semantic check, section by section; `Err` is `"field.path: what is wrong"`.
    pub fn validate(&self) -> std::result::Result<(), String> {
        // Empty is allowed here: `load` names a config after its file.
        let name = self.name.as_str();
        if name.starts_with('.')
            || name.contains(['/', '\\'])
            || name.chars().any(char::is_control)
            || (name.trim().is_empty() && !name.is_empty())
        {
            return Err(format!(
                "name: `{}` must be a plain directory name (runs/<name>): no `/`, `\\` or leading `.`",
                self.name
            ));
        }
        let kind = self.kind();
        self.env
            .check(&EnvParams::default_of(kind))
            .map_err(|e| format!("env.{e}"))?;
        // Only a variant's ranges are drawn: one in `env` would train at its centre.
        if let Some(&(i, r)) = self.env.ranges(kind).first() {
            return Err(format!(
                "env.{0}: {r}: a range is drawn per variant, not in `env` (which holds the \
                 values every variant starts from): put it in the `params` of each variant \
                 that should vary, e.g. train_variants[0].params.{0}",
                ParamRef { kind, row: i }.name()
            ));
        }
        let base = self.base_params();
        self.validate_variants(&base)?;
        self.agent.validate()?;
        super::method_fields::validate(self)?;
        if self.agent.context == ContextKind::Oracle && self.hidden_params().is_empty() {
            return Err(
                "agent.context: an oracle reads the hidden parameters, but the training \
                        variants do not differ in any parameter"
                    .into(),
            );
        }
        self.train.validate(self.train_variants.len())?;
        self.validate_applicable_weights()?;
        self.validate_kind_support()?;
        // FLAP's refusals first: its algorithm is the conflict to name, not SAC's settings.
        self.validate_head()?;
        self.validate_flap()?;
        self.validate_sac()?;
        let t = &self.train;
        if t.algorithm == AlgorithmKind::Ppo {
            let set = [
                ("baseline", t.baseline != TrainConfig::default().baseline),
                ("baseline_per_variant", t.baseline_per_variant),
                ("baseline_loo", t.baseline_loo),
            ];
            if let Some((name, _)) = set.iter().find(|(_, on)| *on) {
                return Err(format!(
                    "train.{name}: REINFORCE's baseline, and train.algorithm is \"ppo\", whose \
                     value head is the baseline; remove train.{name}"
                ));
            }
        }
        if self.train.algorithm == AlgorithmKind::Ppo
            && self.agent.probe_policy == ProbePolicy::Learned
        {
            return Err(
                "train.algorithm: \"ppo\" does not train a learned probe policy yet; use \
                 agent.probe_policy \"random\" or \"zero-context\", or train.algorithm \
                 \"reinforce\""
                    .into(),
            );
        }
        if self.agent.method == Method::Rl2 && self.train.algorithm == AlgorithmKind::Ppo {
            return Err("train.algorithm: RL² (agent.method \"rl2\") trains with \
                        \"reinforce\" only; PPO's value head reads (s, z) and RL² has no z"
                .into());
        }
        if self.agent.method == Method::Maml {
            if self.train.algorithm == AlgorithmKind::Ppo {
                return Err("train.algorithm: MAML (agent.method \"maml\") adapts and \
                            meta-trains with \"reinforce\" only"
                    .into());
            }
            self.train.validate_maml()?;
        }
        self.eval.validate(&self.variants(true, true), &base)
    }

    /// A config stored before [`Config::validate_applicable_weights`] may hold a weight that
    /// had no effect, or a field of another method; it reads as its default (the same run,
    /// bit for bit).
    pub fn reset_inapplicable_weights(&mut self) {
        // Another method's fields (stored before they were unknown fields for this one).
        // (A config that does not read back, e.g. with an infinite gate, stays as it is.)
        if let Ok(own) = serde_json::from_value(super::method_fields::recorded(self)) {
            *self = own;
        }
        let d = TrainConfig::default();
        if self.agent.encoder != EncoderKind::Pearl {
            self.train.kl_weight = d.kl_weight;
        }
        if self.agent.probe_policy != ProbePolicy::Learned {
            self.train.probe_weight = d.probe_weight;
            self.train.probe_entropy = d.probe_entropy;
        }
    }

    /// A weight of a network the run does not have is refused, not ignored: the KL is a PEARL
    /// encoder's, the probe terms a learned probe's. (Their defaults stay accepted, so that
    /// `study --vary agent.encoder=…` runs every encoder from one config.)
    fn validate_applicable_weights(&self) -> std::result::Result<(), String> {
        let (t, d, a) = (&self.train, TrainConfig::default(), &self.agent);
        if t.kl_weight != d.kl_weight && a.encoder != EncoderKind::Pearl {
            return Err(format!(
                "train.kl_weight: {} weighs the KL of a \"pearl\" encoder's posterior, and \
                 agent.encoder is \"{}\"; remove train.kl_weight or set agent.encoder = \"pearl\"",
                t.kl_weight,
                spelling(a.encoder)
            ));
        }
        for (field, set) in [
            ("probe_weight", t.probe_weight != d.probe_weight),
            ("probe_entropy", t.probe_entropy != d.probe_entropy),
        ] {
            if set && a.probe_policy != ProbePolicy::Learned {
                return Err(format!(
                    "train.{field}: weighs a learned probe's term, and agent.probe_policy is \
                     \"{}\"; remove train.{field} or set agent.probe_policy = \"learned\"",
                    spelling(a.probe_policy)
                ));
            }
        }
        Ok(())
    }

    /// What runs on CartPole only yet, refused for another `env.kind` with its field named: the
    /// dynamics decoder (CartPole's transition layout); and for a continuous kind the learned
    /// probe policy (a softmax over the actions), RL² and MAML, whose policies are discrete
    /// (RL²'s input one-hot codes the previous action).
    fn validate_kind_support(&self) -> std::result::Result<(), String> {
        let kind = self.kind();
        if kind == crate::env::EnvKind::CartPole {
            return Ok(());
        }
        let (a, t) = (&self.agent, &self.train);
        let refused = [
            (
                "agent.method",
                a.method == Method::Rl2 && kind.continuous(),
                "\"rl2\"",
            ),
            (
                "agent.method",
                a.method == Method::Maml && kind.continuous(),
                "\"maml\"",
            ),
            (
                "agent.probe_policy",
                a.probe_policy == ProbePolicy::Learned && kind.continuous(),
                "\"learned\"",
            ),
            (
                "train.decoder_weight",
                t.decoder_weight != 0.0,
                "a dynamics decoder",
            ),
        ];
        if kind.action_dim() > 1 && a.probe_features.signed() {
            // a·Δ multiplies one action number by the state change; the robot's are two.
            return Err(format!(
                "agent.probe_features: \"{}\" on env.kind \"{}\": a signed layout takes one \
                 action number and the robot's are two; use \"plain-reward\" (or \"plain\" \
                 for a context-free or oracle run)",
                spelling(a.probe_features),
                kind.name()
            ));
        }
        let reward_task = matches!(
            kind,
            crate::env::EnvKind::GridNavi | crate::env::EnvKind::PointRobot
        );
        if reward_task
            && a.context == ContextKind::Learned
            && matches!(a.method, Method::Context | Method::Flap)
            && (!a.probe_features.reward() || a.probe_features.signed())
        {
            // The goal changes nothing but the reward: without it a probe shows nothing.
            // (A signed layout's a·Δ multiplies a grid move's number, a category, by the move,
            // and takes one action number: the point robot's are two.)
            return Err(format!(
                "agent.probe_features: \"{}\" on env.kind \"{}\", where the goal shows in the \
                 reward only{}; use \"plain-reward\"",
                spelling(a.probe_features),
                kind.name(),
                if kind == crate::env::EnvKind::GridNavi {
                    " and a move's number is no signed quantity"
                } else {
                    " and a signed layout takes one action number (the robot's are two)"
                }
            ));
        }
        let Some((field, _, what)) = refused.iter().find(|(_, on, _)| *on) else {
            return Ok(());
        };
        let has = if kind.continuous() {
            "does not take continuous actions yet, and env.kind \"{kind}\" has them"
        } else {
            "runs on CartPole only yet (two pushes, four observations), and env.kind is \"{kind}\""
        };
        Err(format!(
            "{field}: {what} {}; remove {field} (or set it to its default)",
            has.replace("{kind}", kind.name())
        ))
    }

    /// Names unique and non-empty, parameters physical, unseen variants unlike training ones.
    fn validate_variants(&self, base: &EnvParams) -> std::result::Result<(), String> {
        if self.train_variants.is_empty() {
            return Err("train_variants: needs at least one variant".into());
        }
        let mut names = std::collections::BTreeSet::new();
        for (list, variants) in [
            ("train_variants", &self.train_variants),
            ("unseen_variants", &self.unseen_variants),
        ] {
            for (i, v) in variants.iter().enumerate() {
                if v.name.trim().is_empty() {
                    return Err(format!("{list}[{i}].name: must not be empty"));
                }
                if !names.insert(v.name.clone()) {
                    return Err(format!(
                        "{list}[{i}].name: `{}` is used by another variant; names must be unique",
                        v.name
                    ));
                }
                if v.params.kind.is_some() {
                    return Err(format!(
                        "{list}[{i}].params.kind: the environment is chosen once for every \
                         variant, in env.kind"
                    ));
                }
                v.params
                    .check(base)
                    .map_err(|e| format!("{list}[{i}].params.{e}"))?;
            }
        }
        let train = self.variants(true, false);
        for (i, v) in train.iter().enumerate() {
            if let Some(t) = train[..i]
                .iter()
                .find(|t| t.params == v.params && t.ranges == v.ranges)
            {
                return Err(format!(
                    "train_variants[{i}]: `{}` has the same parameters as `{}`; training variants \
                     must differ",
                    v.name, t.name
                ));
            }
        }
        for (i, u) in self.variants(false, true).iter().enumerate() {
            if let Some(t) = train
                .iter()
                .find(|t| t.params == u.params && t.ranges == u.ranges)
            {
                return Err(format!(
                    "unseen_variants[{i}]: `{}` has the same parameters as training variant `{}`; \
                     an unseen variant must differ from every training variant",
                    u.name, t.name
                ));
            }
        }
        Ok(())
    }

    /// What is accepted but likely a mistake, one sentence each: an unseen variant within
    /// [`NEAR_RELATIVE`] of a training variant in every parameter (it tests nothing unseen);
    /// an early-stopping gate that some training variant's batch mean can never reach (an
    /// evaluation runs only when every variant's reaches it: none would ever run).
    pub fn warnings(&self) -> Vec<String> {
        let train = self.variants(true, false);
        let mut out = Vec::new();
        let gate = self.train.eval_gate;
        // MountainCar's 100 is paid only to a car that reaches the goal without any force.
        let out_of_reach = |v: &&ResolvedVariant| match v.params {
            EnvParams::MountainCar(_) => gate >= v.max_return(),
            _ => gate > v.max_return(),
        };
        if let Some(v) = train.iter().find(out_of_reach) {
            out.push(format!(
                "train.eval_gate: {gate} is out of reach for training variant `{}` (its \
                 returns are at most {}): no early-stopping evaluation will run, so training \
                 never stops early and keeps its last parameters; set a gate below the \
                 threshold ({})",
                v.name,
                v.max_return(),
                self.eval.threshold
            ));
        }
        let sac = &self.train.sac;
        if sac.context == super::SacContext::Recent {
            let size = sac.context_size.unwrap_or(self.agent.probe_steps);
            let kept = sac.context_buffer;
            if size > kept {
                out.push(format!(
                    "train.sac.context_size: {size} transitions per context from a task's \
                     {kept} most recent (train.sac.context_buffer): every context repeats \
                     transitions"
                ));
            }
        }
        for (i, u) in self.variants(false, true).iter().enumerate() {
            let nearest = train
                .iter()
                .filter(|t| t.ranges == u.ranges)
                .map(|t| (t, relative_distance(&t.params, &u.params)))
                .min_by(|a, b| a.1 .0.total_cmp(&b.1 .0));
            if let Some((t, (d, param))) = nearest {
                if d < NEAR_RELATIVE {
                    out.push(format!(
                        "unseen_variants[{i}]: `{}` is within {}% of training variant `{}` in \
                         every parameter (largest relative difference {d:.1e}, in `{param}`): \
                         it tests no unseen dynamics; move it further (or drop it)",
                        u.name,
                        NEAR_RELATIVE * 100.0,
                        t.name
                    ));
                }
            }
        }
        out
    }
}
