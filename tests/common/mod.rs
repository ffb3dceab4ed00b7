//! Helpers shared by the integration tests that drive the `metarl` binary.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_metarl"))
}

/// Run `metarl ARGS` in `dir` and wait for it.
pub fn metarl(dir: &Path, args: &[&str]) -> Output {
    bin()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run metarl")
}

/// `configs/light-medium-heavy.json`, absolute.
pub fn default_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/light-medium-heavy.json")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The default config with `edit` applied, written to `dir/name`.
pub fn config_with(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(default_config()).unwrap()).unwrap();
    edit(&mut v);
    let p = dir.join(name);
    std::fs::write(&p, v.to_string()).unwrap();
    p
}

/// Run `metarl ARGS` in `dir` and insist it succeeds.
pub fn ok(dir: &Path, args: &[&str]) -> Output {
    let o = metarl(dir, args);
    assert!(o.status.success(), "metarl {args:?}: {}", stderr(&o));
    o
}

/// A JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Names of the entries of `dir`, sorted.
pub fn ls(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[allow(unused_imports)] // each test binary uses its own subset
pub use metarl::nn::simd::testing::at_every_level;
