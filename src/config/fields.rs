//! The config reference, generated from the code: every field's path, type, default and
//! meaning (`metarl config fields`), and a config's effective JSON with every default filled in
//! (`metarl config show`).
//!
//! The fields themselves are the serde structs of this module's parent; what [`fields`] adds is
//! one line of meaning per field, through an accessor the compiler checks (`agent.encoder` must
//! be a field of [`Config`]). Types are found by asking serde which JSON values a field's Rust
//! type accepts, defaults by serialising the `Default` sections, and the CartPole parameters come
//! from [`crate::env::PARAMS`]. [`accepted_paths`] asks the parser which paths it accepts, and a
//! test holds [`fields`] to exactly those, in their order.

use serde::de::DeserializeOwned;
use serde_json::{json, Value};

use super::method_fields::recorded;
use super::Config;

/// One row of the reference.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Field {
    /// As `--set` and error messages write it: `train.learning_rate`; a list's items as `[]`
    /// (`train_variants[].name`); `*` for every CartPole parameter (`train_variants[].params.*`).
    pub path: String,
    /// The JSON values accepted: `number`, `integer ≥ 0`, `true | false`, `"flat" | "set"`, …
    #[serde(rename = "type")]
    pub kind: String,
    /// The default as JSON, or what stands in for it (`required`, `the file's stem`).
    pub default: String,
    /// One line.
    pub meaning: String,
    /// `model.json` leaves the field out while it holds its default (so that runs from before
    /// the field existed keep their bytes); `config show` prints it all the same.
    pub omitted_at_default: bool,
}

/// A field of a config section, read through a checked accessor.
struct Row {
    path: &'static [&'static str],
    value: fn(&Config) -> Value,
    kind: fn() -> String,
    /// The least whole number validation accepts (1 where it refuses 0; for a list of widths,
    /// its items'); 0 for the other fields.
    min: u64,
    meaning: &'static str,
}

/// `field!(train.learning_rate, "…")`: the path, an accessor of it and its type's JSON kind;
/// `field!(train.max_episodes, min 1, "…")` for a whole number (or list of them) that
/// validation refuses below 1.
macro_rules! field {
    ($($seg:ident).+, $meaning:expr) => {
        field!($($seg).+, min 0, $meaning)
    };
    ($($seg:ident).+, min $min:literal, $meaning:expr) => {
        Row {
            path: &[$(stringify!($seg)),+],
            value: |c: &Config| serde_json::to_value(&c.$($seg).+).expect("config values serialise"),
            kind: kind_fn(|c: &Config| &c.$($seg).+),
            min: $min,
            meaning: $meaning,
        }
    };
}

/// The fields of the sections whose values are plain settings, in declaration order.
fn rows() -> Vec<Row> {
    vec![
        field!(name, "experiment name; the run directory defaults to runs/<name>"),
        field!(seed, "seed of every random draw (`train --seed` overrides it)"),
        // env, train_variants and unseen_variants: see `fields`.
        field!(agent.method, "\"context\": this system (a probe, an encoder, a policy on [s, z]); \"rl2\": the RL² baseline (one GRU over probe and episode); \"maml\": a context-free policy meta-trained by first-order MAML; \"flap\": FLAP (a shared body, one output layer per training variant, an adapter that predicts the layer from the probe; needs conditioning \"head\" and the set encoder, trains by REINFORCE)"),
        field!(agent.rl2_hidden, min 1, "RL²'s GRU width, 1–4096 (null: 32)"),
        field!(agent.probe_steps, min 1, "transitions in the probe that starts every episode, 1–1000"),
        field!(agent.latent_dim, min 1, "size of the context z, 1–1024 (with conditioning \"head\", the output layer's size)"),
        field!(agent.encoder_hidden, min 1, "encoder hidden widths (set, pearl: the per-transition MLP's, the last one pooled; gru: an MLP on each transition, the last width the GRU's)"),
        field!(agent.policy_hidden, min 1, "policy hidden widths"),
        field!(agent.activation, "nonlinearity of the hidden layers; \"tanh-fma\": a faster tanh within 4 ulp, other bits than \"tanh\""),
        field!(agent.probe_policy, "how probe actions are chosen: uniformly at random, by the policy with z = 0, or by a probe network of its own trained by REINFORCE"),
        field!(agent.probe_hidden, min 1, "hidden widths of the learned probe network (null: [16]); only with probe_policy \"learned\""),
        field!(agent.encoder_head_init, "scale of the encoder's last-layer initial weights (z starts near 0)"),
        field!(agent.context, "where z comes from: the encoder; \"none\": z ≡ 0 (a context-free lower bound; it builds no context objective); \"oracle\": an MLP of the true hidden parameters (upper bound)"),
        field!(agent.probe_features, "encoder input per transition: [s, a, Δ] (9 numbers for CartPole), \"signed\": [s, a, Δ, a·Δ] (13); \"plain-reward\", \"signed-reward\": the same and the reward r (PEARL's context)"),
        field!(agent.encoder, "one MLP over the concatenated probe; \"set\": mean of a per-transition MLP (deep sets); \"pearl\": a product of per-transition Gaussians; \"gru\": a GRU over the transitions; an oracle context always uses a flat MLP on the true parameters"),
        field!(agent.encoder_activation, "the encoder's nonlinearity (null: agent.activation); not used by \"gru\""),
        field!(agent.z_squash, "squashing of z: none, or tanh"),
        field!(agent.conditioning, "how z enters the policy: concatenated to the state; \"film\": scale and shift of every hidden pre-activation; \"film-output\": a gain per output logit; \"head\": z is the output layer itself ((H + 1) × outputs numbers for the last hidden width H: latent_dim must equal it)"),
        field!(agent.film_gain, "multiplier of FiLM's coefficients γ(z), β(z) (with Adam, a learning-rate multiplier of FiLM's generator)"),
        field!(agent.reencode_every, "evaluation only: every K steps re-encode z from the episode's own last probe_steps transitions (0: never)"),
        field!(train.algorithm, "REINFORCE; PPO (clipped surrogate, a value head on [s, z], GAE(λ)); or SAC (off-policy: twin critics, a replay buffer, automatic temperature; the encoder learns from the critics' loss)"),
        field!(train.value_hidden, min 1, "PPO: hidden widths of the value head [s, z] → … → 1"),
        field!(train.gae_lambda, "PPO: λ of GAE(λ), in [0, 1]"),
        field!(train.ppo_epochs, min 1, "PPO: passes over each batch"),
        field!(train.minibatches, min 1, "PPO: minibatches of whole episodes per pass, at most episodes_per_update"),
        field!(train.clip, "PPO: the ratio π/π_old is clipped to [1 − clip, 1 + clip], clip in (0, 1)"),
        field!(train.value_coef, "PPO: weight of the value loss ½ mean (V − R)²"),
        field!(train.value_trains_encoder, "PPO: the value loss's gradient reaches the encoder through z"),
        field!(train.sac.critic_hidden, min 1, "SAC: hidden widths of each twin critic [s, z, a] → … → 1 (discrete: [s, z] → … → one Q per action)"),
        field!(train.sac.replay_size, min 1, "SAC: transitions the replay buffer keeps (the oldest go first)"),
        field!(train.sac.batch_size, min 1, "SAC: transitions per gradient step, drawn uniformly from the buffer"),
        field!(train.sac.updates_per_step, "SAC: gradient steps per environment step of the episodes (probes excluded), up to 64"),
        field!(train.sac.learning_starts, "SAC: transitions in the buffer before the first gradient step"),
        field!(train.sac.tau, "SAC: Polyak step of the target critics after every gradient step, in (0, 1]"),
        field!(train.sac.critic_learning_rate, "SAC: Adam step size of the critics, the encoder and the temperature (train.learning_rate is the actor's)"),
        field!(train.sac.meta_batch, min 1, "SAC: PEARL's meta-batch, episodes per gradient step, each encoded once (one z, one posterior sample) for batch_size / meta_batch of its transitions; must divide batch_size (null: each transition drawn alone with its episode's context)"),
        field!(train.sac.context, "SAC: a replayed episode's encoder input: \"probe\" its own probe; \"recent\" PEARL's, context_size transitions drawn (with replacement) from the context_buffer most recent of its task (a training variant with fixed parameters; set or PEARL encoder)"),
        field!(train.sac.context_size, min 1, "SAC, context \"recent\": transitions per drawn context, up to 4096 (null: agent.probe_steps, the probe's size); a step encodes meta_batch contexts (batch_size without one), so its cost grows with both"),
        field!(train.sac.context_buffer, min 1, "SAC, context \"recent\": the most recent transitions (probes' and episodes') each task keeps, up to 1,000,000 (400: PEARL's prior-collection steps per task)"),
        field!(train.sac.target_entropy, "SAC: the entropy the temperature α is tuned towards (null: minus the action's dimensions for a continuous action, in its own units, e.g. −1 for Pendulum's torque, −2 for the point robot's move; 0.98 ln |A| for a discrete one)"),
        field!(train.episodes_per_update, min 1, "episodes per gradient update (RL² with train.episodes_per_task K: trials of K episodes); a multiple of the number of training variants"),
        field!(train.learning_rate, "Adam step size"),
        field!(train.gamma, "discount of the returns-to-go, in (0, 1]"),
        field!(train.baseline, "subtracted from the returns-to-go: the batch's mean at the same timestep, or nothing"),
        field!(train.baseline_per_variant, "the baseline averages over the row's own training variant only"),
        field!(train.baseline_loo, "the baseline leaves the episode itself out"),
        field!(train.normalize_advantages, "scale the advantages to zero mean and unit variance over the batch"),
        field!(train.normalize_per_variant, "… over each training variant's rows separately"),
        field!(train.equal_variant_weight, "every training variant gets the same total weight in the loss, however long its episodes"),
        field!(train.policy_gradient_to_encoder, "the policy gradient reaches the encoder through z (false: only the context objectives train it; under SAC the actor never does, the critics train it)"),
        field!(train.entropy_coef, "weight of the policy-entropy bonus"),
        field!(train.probe_weight, "weight of the learned probe's REINFORCE term (another value than the default is refused unless probe_policy is \"learned\")"),
        field!(train.probe_entropy, "weight of the learned probe's entropy bonus (likewise)"),
        field!(train.grad_clip, "largest global gradient norm; larger gradients are scaled down to it"),
        field!(train.aux_weight, "weight of a linear head regressing the standardised hidden parameters from z (0: off)"),
        field!(train.decoder_weight, "weight of the dynamics decoder, which predicts each probe transition's Δ from [s, z] and a (0: off)"),
        field!(train.decoder_hidden, min 1, "hidden widths of the dynamics and the reward decoders"),
        field!(train.reward_decoder_weight, "weight of the reward decoder (VariBAD's), which predicts each probe transition's reward from [s, a, Δ] and z (0: off); any environment"),
        field!(train.kl_weight, "weight of KL(posterior ‖ N(0, I)) of a pearl encoder (0: off; another value with another encoder is refused)"),
        field!(train.context_warmup_updates, "for this many first updates, extra steps on the context objectives alone"),
        field!(train.context_warmup_steps, "extra context-objective steps per warm-up update"),
        field!(train.policy_head_init, "scale of the policy's last-layer initial weights (start near uniform)"),
        field!(train.max_episodes, min 1, "stop after this many training episodes if not solved (checked between updates)"),
        field!(train.eval_every, min 1, "updates between greedy early-stopping evaluations"),
        field!(train.eval_gate, "skip an early-stopping evaluation unless every variant's batch mean return reaches this"),
        field!(train.solve_streak, min 1, "consecutive passing early-stopping evaluations needed to stop"),
        field!(train.checkpoint_every, "updates between periodic checkpoints (0: none; an interrupt always checkpoints)"),
        field!(train.inner_steps, min 1, "MAML: SGD steps of the inner loop (adaptation), each on fresh episodes"),
        field!(train.inner_lr, "MAML: step size of the inner SGD steps"),
        field!(train.inner_episodes, min 1, "MAML: episodes per inner step"),
        field!(train.episodes_per_task, min 1, "RL²: episodes per training trial of one task, the GRU's state carried across them, 1–32 (train.episodes_per_update then counts trials; backprop through time runs over the probe and all K episodes)"),
        field!(eval.trials, min 1, "episodes per variant in an evaluation, 1–100000"),
        field!(eval.threshold, "solved: the greedy mean return is above this on every training variant"),
    ]
}

/// Every field of a config, in the order of the structs: the sections' settings, `env`'s
/// (every environment's parameters, [`env`]) and the variants' fields.
pub fn fields() -> Vec<Field> {
    let defaults = recorded(&default_config());
    let mut out = Vec::new();
    let rows = rows();
    let row = |r: &Row| {
        let default = (r.value)(&default_config());
        // Left out of the recorded defaults at some level of its path (`train.sac.*`: the
        // whole section is).
        let omitted = r.path.len() >= 2
            && r.path
                .iter()
                .try_fold(&defaults, |v, key| v.get(*key))
                .is_none();
        let mut meaning = r.meaning.to_string();
        if let Some(owners) = r
            .path
            .get(1)
            .and_then(|k| super::method_fields::owners(r.path[0], k))
        {
            // Another method's field is an unknown field: say whose it is.
            let m: Vec<String> = owners.iter().map(|m| format!("\"{m}\"")).collect();
            meaning.push_str(&format!(" (agent.method {} only)", m.join(", ")));
        }
        Field {
            path: r.path.join("."),
            kind: with_min((r.kind)(), r.min),
            default: show_value(&default),
            meaning,
            omitted_at_default: omitted,
        }
    };
    for r in rows.iter().filter(|r| r.path.len() == 1) {
        let mut f = row(r);
        if f.path == "name" {
            f.default = "the file's stem".into();
        }
        out.push(f);
    }
    out.extend(env::env_fields());
    for (list, what) in [
        (
            "train_variants",
            "a training variant's name, unique over both lists (the list is required: at least one variant)",
        ),
        (
            "unseen_variants",
            "a held-out variant's name, for zero-shot evaluation (the list defaults to [])",
        ),
    ] {
        out.push(Field {
            path: format!("{list}[].name"),
            kind: "text".into(),
            default: "required".into(),
            meaning: what.into(),
            omitted_at_default: false,
        });
        out.push(Field {
            path: format!("{list}[].params.*"),
            kind: "as env.*, or a range".into(),
            default: "env.*".into(),
            meaning: "the variant's value of an env parameter; a real one may be a range, {\"uniform\": [a, b]} or {\"log_uniform\": [a, b]}, drawn afresh for every episode and trial".into(),
            omitted_at_default: false,
        });
    }
    for r in rows.iter().filter(|r| r.path.len() >= 2) {
        out.push(row(r));
    }
    out
}

/// A config of defaults: the one field without a default given.
fn default_config() -> Config {
    Config::from_json(r#"{"train_variants": [{"name": "a"}]}"#)
        .expect("a config of defaults parses")
}

fn show_value(v: &Value) -> String {
    match v {
        Value::Array(items) => {
            let items: Vec<String> = items.iter().map(show_value).collect();
            format!("[{}]", items.join(", "))
        }
        v => v.to_string(),
    }
}

/// The smallest whole number the field at `path` (or an item of it, `path[i]`) accepts, if
/// it is a listed field.
pub(super) fn minimum(path: &str) -> Option<u64> {
    let path = path.split('[').next().unwrap_or(path);
    rows()
        .into_iter()
        .find(|r| r.path.join(".") == path)
        .map(|r| r.min)
}

/// A whole-number kind (`integer ≥ 0`, `list of integers ≥ 0`) with the row's minimum.
fn with_min(kind: String, min: u64) -> String {
    if min == 0 {
        return kind;
    }
    kind.replace("integers ≥ 0", &format!("integers ≥ {min}"))
        .replace("integer ≥ 0", &format!("integer ≥ {min}"))
}

fn quoted(names: &[&str]) -> String {
    let q: Vec<String> = names.iter().map(|n| format!("\"{n}\"")).collect();
    q.join(" | ")
}

/// The kind of the field an accessor reaches (see [`kind_of`]).
fn kind_fn<T: DeserializeOwned>(_: for<'c> fn(&'c Config) -> &'c T) -> fn() -> String {
    kind_of::<T>
}

/// The JSON values a type accepts, found by asking serde: names (an enum's, from its error for
/// an unknown name), text, booleans, numbers, whole numbers, lists of them, null.
fn kind_of<T: DeserializeOwned>() -> String {
    let accepts = |v: Value| serde_json::from_value::<T>(v).is_ok();
    let mut kinds = Vec::new();
    match serde_json::from_value::<T>(json!("\u{1}")) {
        Ok(_) => kinds.push("text".to_string()),
        Err(e) => {
            if let Some(names) = names_in(&e.to_string(), "unknown variant") {
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                kinds.push(quoted(&names));
            }
        }
    }
    if accepts(json!(true)) {
        kinds.push("true | false".into());
    }
    if accepts(json!(0.5)) {
        kinds.push("number".into());
    } else if accepts(json!(1)) {
        kinds.push(
            if accepts(json!(0)) {
                "integer ≥ 0"
            } else {
                "integer ≥ 1"
            }
            .into(),
        );
    }
    if accepts(json!([0.5])) {
        kinds.push("list of numbers".into());
    } else if accepts(json!([1])) {
        kinds.push("list of integers ≥ 0".into());
    }
    if accepts(Value::Null) {
        kinds.push("null".into());
    }
    kinds.join(" | ")
}

/// The names serde lists in an error that starts with `what` ("unknown field `x`, expected one
/// of `a`, `b`", "… expected `a` or `b`", "… expected `a`"; "there are no fields": none).
fn names_in(message: &str, what: &str) -> Option<Vec<String>> {
    if !message.starts_with(what) {
        return None;
    }
    if message.contains("there are no fields") || message.contains("there are no variants") {
        return Some(Vec::new());
    }
    let (_, expected) = message.split_once(", expected ")?;
    let expected = expected.split(" at line ").next().unwrap_or(expected);
    Some(
        expected
            .split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect(),
    )
}

/// A key no config field has: its "unknown field" error lists the fields there are.
const PROBE: &str = "\u{1}";

/// Every path the parser accepts, in declaration order, asked of serde: an object with an
/// unknown key is put at each place of a minimal config, and the "unknown field" error lists
/// the keys that place takes. A key whose value is an object (or a list of objects) that
/// answers the same way is a section (or a list, written `name[]`); the others are fields.
pub fn accepted_paths() -> Vec<String> {
    let base: Value = json!({"train_variants": [{"name": "a"}]});
    let mut out = Vec::new();
    walk(&base, &[], &mut out);
    out
}

/// A step of a path into the config's JSON.
#[derive(Clone)]
enum Step {
    Key(String),
    Item,
}

fn walk(base: &Value, at: &[Step], out: &mut Vec<String>) {
    let Some(keys) = keys_at(base, at) else {
        return;
    };
    for key in keys {
        let mut here = at.to_vec();
        here.push(Step::Key(key));
        let mut item = here.clone();
        item.push(Step::Item);
        if keys_at(base, &here).is_some() {
            walk(base, &here, out);
        } else if keys_at(base, &item).is_some() {
            walk(base, &item, out);
        } else {
            out.push(display(&here));
        }
    }
}

/// The keys the parser takes at `at`, if it takes an object with keys there.
fn keys_at(base: &Value, at: &[Step]) -> Option<Vec<String>> {
    let mut value = base.clone();
    let probe = json!({ PROBE: 0 });
    if at.is_empty() {
        value[PROBE] = json!(0);
    } else {
        *slot(&mut value, at) = probe;
    }
    let err = serde_path_to_error::deserialize::<_, Config>(value).err()?;
    // The error must be the probe's own, at `at` (ParamOverrides reports it at the key).
    let path = err.path().to_string();
    let path = path
        .strip_suffix(&format!(".{PROBE}"))
        .or_else(|| path.strip_suffix(PROBE))
        .unwrap_or(&path);
    let want = display(at).replace("[]", "[0]");
    if path.trim_start_matches('.') != want {
        return None;
    }
    names_in(
        &err.inner().to_string(),
        &format!("unknown field `{PROBE}`"),
    )
}

/// The value at `at`, created (as objects, and a one-item list) on the way.
fn slot<'v>(v: &'v mut Value, at: &[Step]) -> &'v mut Value {
    let mut cur = v;
    for step in at {
        cur = match step {
            Step::Key(k) => {
                if !cur.is_object() {
                    *cur = json!({});
                }
                cur.as_object_mut()
                    .expect("an object")
                    .entry(k.clone())
                    .or_insert(Value::Null)
            }
            Step::Item => {
                if cur.as_array().is_none_or(|a| a.is_empty()) {
                    *cur = json!([{}]);
                }
                &mut cur.as_array_mut().expect("a list")[0]
            }
        };
    }
    cur
}

fn display(at: &[Step]) -> String {
    let mut s = String::new();
    for step in at {
        match step {
            Step::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Item => s.push_str("[]"),
        }
    }
    s
}

/// The reference as a Markdown table (`config fields --markdown`, docs/configs.md).
pub fn markdown(fields: &[Field]) -> String {
    let mut out = String::from("| field | type | default | meaning |\n|---|---|---|---|\n");
    for f in fields {
        let cell = |s: &str| s.replace('|', "\\|");
        // A JSON default as code; a phrase (`required`, `env.*`) as it is.
        let default = if serde_json::from_str::<Value>(&f.default).is_ok() {
            format!("`{}`", f.default)
        } else {
            cell(&f.default)
        };
        out.push_str(&format!(
            "| `{}` | {} | {default}{} | {} |\n",
            f.path,
            cell(&f.kind),
            if f.omitted_at_default { " †" } else { "" },
            cell(&f.meaning)
        ));
    }
    out.push_str(OMITTED_NOTE);
    out.push('\n');
    out
}

/// The reference as aligned text (`config fields`): left-aligned columns, the meaning last.
pub fn text(fields: &[Field]) -> String {
    let cells: Vec<[String; 4]> = fields
        .iter()
        .map(|f| {
            let mark = if f.omitted_at_default { " †" } else { "" };
            [
                f.path.clone(),
                f.kind.clone(),
                format!("{}{mark}", f.default),
                f.meaning.clone(),
            ]
        })
        .collect();
    let header = ["field", "type", "default", "meaning"].map(String::from);
    let mut width = [0; 3];
    for row in std::iter::once(&header).chain(&cells) {
        for (w, c) in width.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    for [a, b, c, d] in std::iter::once(&header).chain(&cells) {
        let [wa, wb, wc] = width;
        out.push_str(&format!("{a:<wa$}  {b:<wb$}  {c:<wc$}  {d}\n"));
    }
    format!("{out}\n{OMITTED_NOTE}\n")
}

/// What † means.
pub const OMITTED_NOTE: &str =
    "† model.json leaves the field out while it holds its default (runs from before it existed \
     keep their bytes); `metarl config show` prints it.";

mod effective;
mod env;
pub use effective::{effective_config, effective_json};

#[cfg(test)]
mod tests;
