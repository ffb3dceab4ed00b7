//! The checks of `agent.conditioning = "head"` (`z` is the policy's output layer) and of
//! `agent.method = "flap"`, which trains one such layer per variant and an adapter that
//! predicts it ([`crate::agent::FlapNets`]).

use super::parse::spelling;
use super::{AlgorithmKind, Conditioning, Config, ContextKind, EncoderKind, Method, ProbePolicy};

impl Config {
    /// A head conditioning's `z` is exactly the output layer: `(H + 1) · k` numbers for the last
    /// hidden width `H` and `k` outputs (a logit per action, or 1 Gaussian mean).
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
        let k = self.kind().action_outputs();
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
    /// adapter (FLAP averages its predictions over the transitions); the layer is `z`. (The
    /// context's own fields are no fields of FLAP's: see [`super::method_fields`].)
    pub(super) fn validate_flap(&self) -> std::result::Result<(), String> {
        let a = &self.agent;
        if a.method != Method::Flap {
            return Ok(());
        }
        let why = |field: &str, fix: &str| Err(format!("{field}: agent.method \"flap\" {fix}"));
        if self.train.algorithm != AlgorithmKind::Reinforce {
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
        if self.train_variants.len() < 2 {
            return Err(format!(
                "train_variants: {} with agent.method \"flap\", which learns one output layer \
                 per training variant and an adapter that tells them apart: it needs at least \
                 2 (a family drawn per episode from one ranged variant is the context method's)",
                self.train_variants.len()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::Config;

    /// Every FLAP refusal names its field (each removed by hand once: its case fails); the
    /// context's own fields are unknown for FLAP.
    #[test]
    fn flap_refuses_what_it_has_no_use_for_naming_the_field() {
        // FLAP's agent section with `agent`'s fields put over it.
        let flap = |agent: &str| {
            let mut a = serde_json::json!({"method": "flap", "encoder": "set",
                                           "conditioning": "head", "latent_dim": 130});
            let extra: serde_json::Value = serde_json::from_str(&format!("{{{agent}}}")).unwrap();
            for (k, v) in extra.as_object().unwrap() {
                a[k] = v.clone();
            }
            a.to_string()
        };
        let two = r#"[{"name": "a", "params": {"masspole": 0.05}},
                      {"name": "b", "params": {"masspole": 0.2}}]"#;
        let text = |agent: &str, train: &str, variants: &str| {
            let agent = flap(agent);
            format!(r#"{{"train_variants": {variants}, "agent": {agent}, "train": {{{train}}}}}"#)
        };
        let config = |agent: &str, train: &str, variants: &str| {
            Config::from_json(&text(agent, train, variants))
                .unwrap()
                .validate()
        };
        assert!(config("", "", two).is_ok(), "{:?}", config("", "", two));
        let one = r#"[{"name": "a", "params": {"masspole": 0.05}}]"#;
        for (agent, train, variants, field) in [
            ("", "", one, "train_variants:"),
            (r#""encoder": "gru""#, "", two, "agent.encoder:"),
            (r#""conditioning": "film""#, "", two, "agent.conditioning:"),
            ("", r#""algorithm": "ppo""#, two, "train.algorithm:"),
        ] {
            let err = config(agent, train, variants).unwrap_err();
            assert!(err.starts_with(field), "{field}: {err}");
        }
        for (agent, train, field) in [
            (r#""z_squash": "tanh""#, "", "agent.z_squash"),
            (r#""context": "oracle""#, "", "agent.context"),
            (r#""probe_policy": "learned""#, "", "agent.probe_policy"),
            ("", r#""aux_weight": 0.5"#, "train.aux_weight"),
            (
                "",
                r#""context_warmup_steps": 3"#,
                "train.context_warmup_steps",
            ),
        ] {
            let err = Config::from_json(&text(agent, train, two)).unwrap_err();
            let says = format!("{field}: unknown field for agent.method \"flap\"");
            assert!(err.starts_with(&says), "{err}");
        }
    }
}
