//! Build script: records the git commit the binary is built from, for `run.json` and
//! `metarl --version`. Sets
//! - `METARL_GIT_COMMIT`: the full commit hash, or empty when unknown (no git, or not built
//!   from this crate's own repository, e.g. from crates.io);
//! - `METARL_GIT_DIRTY`: `true` when src/, Cargo.toml or Cargo.lock differ from that commit
//!   (changed or untracked files), `false`, or empty when unknown;
//! - `METARL_LONG_VERSION`: `0.1.0 (abc1234)`, `0.1.0 (abc1234-dirty)` or `0.1.0`.
//!
//! Re-runs when HEAD moves (a commit, a checkout) or a source file changes.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let root = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    // What the binary is built from; `git status` looks at these alone.
    let sources = ["src", "Cargo.toml", "Cargo.lock"];
    for s in sources {
        println!("cargo:rerun-if-changed={s}");
    }
    let (mut commit, mut dirty) = (None, None);
    if own_repository(&root) {
        watch_head(&root);
        commit = git(&root, &["rev-parse", "--verify", "HEAD"]);
        let mut status = vec!["status", "--porcelain", "--"];
        status.extend(sources);
        dirty = commit
            .as_ref()
            .and_then(|_| git(&root, &status))
            .map(|s| !s.is_empty());
    }
    let version = std::env::var("CARGO_PKG_VERSION").expect("set by cargo");
    let long = match (&commit, dirty) {
        (Some(c), Some(true)) => format!("{version} ({}-dirty)", &c[..7.min(c.len())]),
        (Some(c), _) => format!("{version} ({})", &c[..7.min(c.len())]),
        (None, _) => version,
    };
    println!(
        "cargo:rustc-env=METARL_GIT_COMMIT={}",
        commit.unwrap_or_default()
    );
    println!(
        "cargo:rustc-env=METARL_GIT_DIRTY={}",
        dirty.map(|d| d.to_string()).unwrap_or_default()
    );
    println!("cargo:rustc-env=METARL_LONG_VERSION={long}");
}

/// Whether git runs and `root` is the top of a work tree (a crate unpacked inside some other
/// repository must not take that repository's commit).
fn own_repository(root: &Path) -> bool {
    let Some(top) = git(root, &["rev-parse", "--show-toplevel"]) else {
        return false;
    };
    match (Path::new(&top).canonicalize(), root.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Re-run when HEAD moves: HEAD itself (a checkout), the branch it points to (a commit; its
/// directory when the ref is packed), packed-refs and HEAD's reflog (every move). Not the index:
/// `git status` rewrites it (a test runs it), and every rewrite would rebuild the crate, while
/// staging alone never changes whether the sources differ from HEAD (`git rm --cached` of a
/// kept file aside). `--git-path` finds them in a worktree too, where `.git`
/// is a file; relative paths are taken from the package root, as cargo reads them. Only
/// existing paths are watched: cargo re-runs on every build for a missing one.
fn watch_head(root: &Path) {
    let path = |f: &str| git(root, &["rev-parse", "--git-path", f]).map(|p| root.join(p));
    let mut watched: Vec<PathBuf> = ["HEAD", "packed-refs", "logs/HEAD"]
        .iter()
        .filter_map(|f| path(f))
        .filter(|p| p.exists())
        .collect();
    if let Some(branch) = git(root, &["symbolic-ref", "-q", "HEAD"]).and_then(|b| path(&b)) {
        if branch.exists() {
            watched.push(branch);
        } else if let Some(dir) = branch.parent().filter(|d| d.exists()) {
            // A packed ref becomes a loose file in refs/heads/... at the next commit.
            watched.push(dir.to_path_buf());
        }
    }
    for p in watched {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}

/// The trimmed stdout of `git ARGS` run in `root`, or `None` when git is missing or fails.
fn git(root: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(root)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}
