use super::*;
use crate::config::Config;
use rand::SeedableRng;

fn config(params: &str) -> std::result::Result<Config, String> {
    let text =
        format!(r#"{{"train_variants": [{{"name": "a", "params": {params}}}, {{"name": "b"}}]}}"#);
    let c = Config::from_json(&text)?;
    c.validate()?;
    Ok(c)
}

#[test]
fn ranges_parse_sample_and_round_trip() {
    let c = config(
        r#"{"masspole": {"log_uniform": [0.05, 0.3]}, "force_mag": {"uniform": [-12, -8]}}"#,
    )
    .unwrap();
    let v = &c.variants(true, false)[0];
    assert_eq!(v.ranges.len(), 2);
    assert!(
        (v.params.cartpole().masspole - (0.05f64 * 0.3).sqrt()).abs() < 1e-15,
        "nominal"
    );
    assert_eq!(v.params.cartpole().force_mag, -10.0);
    let mut rng = crate::rng::Rng::seed_from_u64(3);
    for _ in 0..200 {
        let p = *v.sample(&mut rng).cartpole();
        assert!((0.05..=0.3).contains(&p.masspole) && (-12.0..=-8.0).contains(&p.force_mag));
    }
    // A fixed variant draws nothing: its episodes' streams are untouched.
    let fixed = &c.variants(true, false)[1];
    let before = rng.clone();
    assert_eq!(fixed.sample(&mut rng), fixed.params);
    assert_eq!(rng, before);
    // Ranged fields are hidden parameters; the JSON round-trips.
    let names: Vec<&str> = c.hidden_params().iter().map(|p| p.name()).collect();
    assert_eq!(names, ["masspole", "force_mag"]);
    let json = serde_json::to_string(&c.train_variants[0].params).unwrap();
    assert_eq!(
        json,
        r#"{"masspole":{"log_uniform":[0.05,0.3]},"force_mag":{"uniform":[-12.0,-8.0]}}"#
    );
    let back: ParamOverrides = serde_json::from_str(&json).unwrap();
    assert_eq!(back, c.train_variants[0].params);
}

/// One rule for a range, in a variant's `params` and in `env` alike: the same message
/// after the field's path, quoting the range as written.
#[test]
fn bad_ranges_are_named_in_variants_and_env_alike() {
    for (params, expect) in [
        (
            r#"{"masspole": {"uniform": [0.3, 0.05]}}"#,
            r#"masspole: {"uniform": [0.3, 0.05]} needs finite bounds [a, b] with a <= b"#,
        ),
        (
            r#"{"force_mag": {"uniform": [-10, 10]}}"#,
            r#"force_mag: {"uniform": [-10, 10]} includes 0, and force_mag must be a finite number other than 0"#,
        ),
        (
            r#"{"length": {"log_uniform": [-1, 2]}}"#,
            r#"length: {"log_uniform": [-1, 2]} needs bounds of one sign, neither 0"#,
        ),
        (
            r#"{"masspole": {"uniform": [0, 0.3]}}"#,
            r#"masspole: {"uniform": [0, 0.3]}: its end 0 must be a finite number greater than 0"#,
        ),
        (
            r#"{"masspole": {"uniform": [-5, -1]}}"#,
            r#"masspole: {"uniform": [-5, -1]}: its end -5 must be"#,
        ),
        (
            r#"{"masspole": {"normal": [0.1, 0.3]}}"#,
            "masspole.normal: unknown variant `normal`",
        ),
        (
            r#"{"max_steps": {"uniform": [100, 200]}}"#,
            "max_steps: invalid type: map",
        ),
        (
            r#"{"integrator": {"uniform": [0, 1]}}"#,
            "integrator: invalid type: map",
        ),
    ] {
        let err = config(params).unwrap_err();
        let in_variant = format!("train_variants[0].params.{expect}");
        assert!(err.starts_with(&in_variant), "{params}: {err}");
        let text = format!(r#"{{"env": {params}, "train_variants": [{{"name": "a"}}]}}"#);
        let err = Config::from_json(&text)
            .and_then(|c| c.validate())
            .unwrap_err();
        assert!(err.starts_with(&format!("env.{expect}")), "{params}: {err}");
    }
}

/// A well-formed range in `env` is refused, naming the variants' field (in `env` it
/// trained at its centre); in a variant it loads.
#[test]
fn well_formed_env_ranges_are_sent_to_the_variants() {
    // A range in `env` was accepted and trained at its centre, never drawn.
    let text = r#"{"env": {"masspole": {"log_uniform": [0.05, 0.3]},
                               "force_mag": {"uniform": [-12, -8]}},
                       "train_variants": [{"name": "a"}]}"#;
    let err = Config::from_json(text).unwrap().validate().unwrap_err();
    assert!(
        err.starts_with(
            "env.masspole: {\"log_uniform\": [0.05, 0.3]}: a range is drawn per variant"
        ) && err.contains("train_variants[0].params.masspole"),
        "{err}"
    );
    // The same range in a variant loads.
    let text = r#"{"train_variants": [{"name": "a",
                        "params": {"masspole": {"log_uniform": [0.05, 0.3]}}}]}"#;
    Config::from_json(text).unwrap().validate().unwrap();
}
