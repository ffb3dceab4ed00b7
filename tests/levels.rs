//! The SIMD levels from the outside: `METARL_SIMD` caps the level (a bad value is bad input),
//! `run.json` records the level that ran, and every shipped config trains to the same
//! `model.json` bytes at every level this CPU runs — so a Slurm array over mixed nodes gives
//! the numbers one machine gives.

mod common;

use common::{bin, stderr};
use metarl::nn::simd::Level;

#[test]
fn every_shipped_config_trains_to_the_same_bytes_at_every_level() {
    let tmp = tempfile::tempdir().unwrap();
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut names: Vec<_> = std::fs::read_dir(&configs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    names.sort();
    assert!(names.len() >= 4, "shipped configs: {names:?}");
    let levels = Level::supported_levels();
    eprintln!("levels: {levels:?}");
    for config in &names {
        // SAC's gradient steps cost far more than an episode: a short run past its first
        // gradient steps covers its kernels.
        let text = std::fs::read_to_string(config).unwrap();
        let sac: &[&str] = if text.contains(r#""algorithm": "sac""#) {
            &[
                "--set",
                "train.max_episodes=12",
                "--set",
                "train.sac.learning_starts=200",
                "--set",
                "train.sac.batch_size=32",
                "--set",
                "train.sac.updates_per_step=0.25",
            ]
        } else {
            &[]
        };
        let mut first: Option<(Level, Vec<u8>)> = None;
        for &level in &levels {
            let out = tmp.path().join(format!(
                "{}-{level}",
                config.file_stem().unwrap().to_string_lossy()
            ));
            let o = bin()
                .args(["train", "-q", "-c"])
                .arg(config)
                // Enough updates to cover every kernel the run uses; Pendulum's families
                // train for thousands of episodes, which the bytes do not need.
                .args(["--set", "train.max_episodes=240"])
                .args(sac)
                .arg("--out")
                .arg(&out)
                .current_dir(tmp.path())
                .env("METARL_SIMD", level.name())
                .output()
                .unwrap();
            assert!(o.status.success(), "{config:?} at {level}: {}", stderr(&o));
            let info = common::json(&out.join("run.json"));
            assert_eq!(
                info["sessions"][0]["host"]["simd"],
                level.name(),
                "run.json records the level that ran"
            );
            let model = std::fs::read(out.join("model.json")).unwrap();
            match &first {
                None => first = Some((level, model)),
                Some((l0, m0)) => assert!(
                    *m0 == model,
                    "{config:?}: model.json at {level} differs from {l0}'s"
                ),
            }
        }
    }
}

#[test]
fn a_bad_or_unsupported_level_is_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |value: &str| {
        bin()
            .args(["train", "-q", "-c"])
            .arg(common::default_config())
            .arg("--out")
            .arg(tmp.path().join("run"))
            .current_dir(tmp.path())
            .env("METARL_SIMD", value)
            .output()
            .unwrap()
    };
    let o = run("avx-2");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("METARL_SIMD=\"avx-2\" is not a level: use avx512, avx2 or portable"),
        "{}",
        stderr(&o)
    );
    assert!(!tmp.path().join("run").exists(), "nothing written");
    // A level the CPU lacks (only where there is one: the message names what it lacks).
    for level in Level::ALL.into_iter().filter(|l| !l.supported()) {
        let o = run(level.name());
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("this CPU lacks"), "{}", stderr(&o));
        assert!(!tmp.path().join("run").exists(), "nothing written");
    }
    // Empty is unset: the best level.
    let o = run("");
    assert!(o.status.success(), "{}", stderr(&o));
    let info = common::json(&tmp.path().join("run/run.json"));
    assert_eq!(info["sessions"][0]["host"]["simd"], Level::best().name());
}
