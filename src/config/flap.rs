//! The checks of `agent.conditioning = "head"` (`z` is the policy's output layer) and of
//! `agent.method = "flap"`, which trains one such layer per variant and an adapter that
//! predicts it ([`crate::agent::FlapNets`]).

use super::parse::spelling;
use super::TrainConfig;
use super::{AlgorithmKind, Conditioning, Config, ContextKind, EncoderKind, Method, ProbePolicy};

impl Config {
    /// A head conditioning's `z` is exactly the output layer: `(H + 1) · k` numbers for the last
    /// hidden width `H` and `k` outputs (2 logits, or 1 Gaussian mean).
    pub(super) fn validate_head(&self) -> std::result::Result<(), String> {
        let a = &self.agent;
        if a.conditioning != Conditioning::Head {
            return Ok(());
        }
        let Some(&h) = a.policy_hidden.last() else {
            return Err(
                "agent.conditioning: \"head\" makes z the layer after the last hidden \
                        one, and agent.policy_hidden has none; add one (e.g. [64, 64])"
                    .into(),
            );
        };
        if a.context == ContextKind::None {
            return Err(
                "agent.context: \"none\" with agent.conditioning \"head\": z ≡ 0 is an \
                        all-zero output layer, a policy that never learns (its body's gradient is \
                        0 too); the context-free bound keeps agent.conditioning \"concat\""
                    .into(),
            );
        }
        if a.probe_policy == ProbePolicy::ZeroContext {
            return Err(
                "agent.probe_policy: \"zero-context\" with agent.conditioning \"head\" \
                        probes with an all-zero output layer (uniformly random); use \"random\""
                    .into(),
            );
        }
        let k = if self.kind().continuous() { 1 } else { 2 };
        let want = crate::nn::head::width(h, k);
        if a.latent_dim != want {
            return Err(format!(
                "agent.latent_dim: {} with agent.conditioning \"head\", whose z is the policy's \
                 output layer: ({h} + 1) × {k} = {want} numbers; set agent.latent_dim = {want}",
                a.latent_dim
            ));
        }
        Ok(())
    }

    /// FLAP here: REINFORCE trains the body and the variants' layers (the algorithm the
    /// families solve with; its batches hold every variant equally); the set encoder is the
    /// adapter (FLAP averages its predictions over the transitions); the layer is `z`. A
    /// setting FLAP has no use for is refused, naming it.
    pub(super) fn validate_flap(&self) -> std::result::Result<(), String> {
        let (a, t) = (&self.agent, &self.train);
        if a.method != Method::Flap {
            return Ok(());
        }
        let why = |field: &str, fix: &str| Err(format!("{field}: agent.method \"flap\" {fix}"));
        if t.algorithm != AlgorithmKind::Reinforce {
            return why(
                "train.algorithm",
                "trains its body and per-variant layers by REINFORCE here; set it to \"reinforce\"",
            );
        }
        if a.conditioning != Conditioning::Head {
            return why(
                "agent.conditioning",
                "acts with a variant's output layer as z; set agent.conditioning = \"head\"",
            );
        }
        if a.encoder != EncoderKind::Set {
            return Err(format!(
                "agent.encoder: \"{}\" with agent.method \"flap\", whose adapter averages its \
                 predictions over the probe's transitions (a set encoder); set agent.encoder = \
                 \"set\"",
                spelling(a.encoder)
            ));
        }
        if a.context != ContextKind::Learned {
            return Err(format!(
                "agent.context: \"{}\" with agent.method \"flap\": its context is always the \
                 adapter's prediction; the bounds are the context method's runs (agent.method \
                 \"context\"); a study of it trains `--contexts learned`",
                a.context.as_str()
            ));
        }
        if a.probe_policy != ProbePolicy::Random {
            return why(
                "agent.probe_policy",
                "probes at random (its adapter learns from those transitions); leave it out",
            );
        }
        if self.train_variants.len() < 2 {
            return Err(format!(
                "train_variants: {} with agent.method \"flap\", which learns one output layer \
                 per training variant and an adapter that tells them apart: it needs at least \
                 2 (a family drawn per episode from one ranged variant is the context method's)",
                self.train_variants.len()
            ));
        }
        if a.z_squash != super::Squash::None {
            return why(
                "agent.z_squash",
                "regresses unbounded output layers with its adapter; a squash would bound the \
                 predicted layer (leave it out)",
            );
        }
        if a.film_gain != super::AgentConfig::default().film_gain {
            return why("agent.film_gain", "has no FiLM generator; leave it out");
        }
        let d = TrainConfig::default();
        for (field, set) in [
            ("train.aux_weight", t.aux_weight != d.aux_weight),
            ("train.decoder_weight", t.decoder_weight != d.decoder_weight),
            ("train.kl_weight", t.kl_weight != d.kl_weight),
            (
                "train.context_warmup_updates",
                t.context_warmup_updates != d.context_warmup_updates,
            ),
            (
                "train.context_warmup_steps",
                t.context_warmup_steps != d.context_warmup_steps,
            ),
            (
                "train.policy_gradient_to_encoder",
                t.policy_gradient_to_encoder != d.policy_gradient_to_encoder,
            ),
        ] {
            if set {
                return why(
                    field,
                    "trains its adapter by regressing the variants' layers only; leave it out",
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::Config;

    /// Every FLAP refusal names its field (each removed by hand once: its case fails).
    #[test]
    fn flap_refuses_what_it_has_no_use_for_naming_the_field() {
        let base = r#""agent": {"method": "flap", "encoder": "set", "conditioning": "head",
                     "latent_dim": 130"#;
        let two = r#"[{"name": "a", "params": {"masspole": 0.05}},
                      {"name": "b", "params": {"masspole": 0.2}}]"#;
        let config = |agent: &str, train: &str, variants: &str| {
            let text = format!(
                r#"{{"train_variants": {variants}, {base}{agent}}}, "train": {{{train}}}}}"#
            );
            Config::from_json(&text).unwrap().validate()
        };
        assert!(config("", "", two).is_ok(), "{:?}", config("", "", two));
        let one = r#"[{"name": "a", "params": {"masspole": 0.05}}]"#;
        for (agent, train, variants, field) in [
            ("", "", one, "train_variants:"),
            (r#", "z_squash": "tanh""#, "", two, "agent.z_squash:"),
            (r#", "film_gain": 2.0"#, "", two, "agent.film_gain:"),
            (
                "",
                r#""context_warmup_steps": 3"#,
                two,
                "train.context_warmup_steps:",
            ),
            ("", r#""aux_weight": 0.5"#, two, "train.aux_weight:"),
            (
                r#", "probe_policy": "learned""#,
                "",
                two,
                "agent.probe_policy:",
            ),
            (r#", "context": "oracle""#, "", two, "agent.context:"),
        ] {
            let err = config(agent, train, variants).unwrap_err();
            assert!(err.starts_with(field), "{field}: {err}");
        }
    }
}
