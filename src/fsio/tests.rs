//! Tests of `fsio`.

use std::path::Path;

use super::*;
use crate::error::Error;

#[test]
fn output_names_are_recognised_and_others_are_not() {
    let shots = |n| names::Tag {
        shots: n,
        reencode_every: 0,
    };
    for n in [
        "model.json",
        "eval-train-unseen.csv",
        "ablation-unseen-sampled.svg",
        "eval-custom.csv",
        ".model.json.tmp-123",
        "eval.csv",
        "eval-unseen-shots4.csv",
        "context_pca-shots8.svg",
        "context_pca.csv",
        "context_pca-shots8.csv",
        "training_curve.csv",
        "sweep-shots2.csv",
        "adapt-shots-unseen.svg",
        "adapt-probe-steps-train-unseen-shots4.csv",
        "adapt-episodes-unseen-shots2.svg",
        "adapt-episodes-posterior-sample-unseen-sampled-shots2.svg",
        "eval-unseen-reencode10.csv",
        "ablation-train-unseen-shots4-reencode1.svg",
        "sweep-reencode50.svg",
    ] {
        assert!(names::is_output(n), "{n}");
    }
    for n in [
        "notes.txt",
        "eval-notes.csv",
        "eval-unseen-train.csv",
        ".model.json.tmp-",
        "model.json.bak",
        "eval-unseen-shots.csv",
        "notes-shots4.txt",
        "train-shots2.csv",
        "model-reencode1.json",
        "seeds-shots3.csv",
        "training_curve-shots2.csv",
        "eval-unseen-reencode.csv",
        "eval-unseen-reencode10-shots4.csv",
        "notes-reencode5.txt",
    ] {
        assert!(!names::is_output(n), "{n}");
    }
    assert_eq!(
        names::evaluation(
            "eval",
            &["unseen", "train"],
            false,
            names::Tag::PLAIN,
            "csv"
        ),
        "eval-train-unseen.csv"
    );
    assert_eq!(
        names::evaluation("ablation", &["unseen"], true, shots(4), "svg"),
        "ablation-unseen-sampled-shots4.svg"
    );
    let reencode = |k| names::Tag {
        shots: 1,
        reencode_every: k,
    };
    assert_eq!(
        names::evaluation("eval", &["unseen"], false, reencode(10), "csv"),
        "eval-unseen-reencode10.csv"
    );
    let both = names::Tag {
        shots: 2,
        reencode_every: 5,
    };
    assert_eq!(
        names::evaluation("eval", &["train"], true, both, "svg"),
        "eval-train-sampled-shots2-reencode5.svg"
    );
    assert_eq!(
        names::tagged(names::SWEEP_CSV, shots(2)),
        "sweep-shots2.csv"
    );
    assert_eq!(names::tagged(names::SWEEP_CSV, shots(1)), "sweep.csv");
    assert_eq!(
        names::tagged(names::SWEEP_SVG, reencode(1)),
        "sweep-reencode1.svg"
    );
    assert_eq!(names::sweep(false, shots(1), "csv"), names::SWEEP_CSV);
    assert_eq!(
        names::sweep(false, reencode(1), "svg"),
        "sweep-reencode1.svg"
    );
    assert_eq!(
        names::sweep(true, shots(2), "csv"),
        "sweep-sampled-shots2.csv"
    );
    for name in ["sweep-sampled.svg", "sweep-sampled-shots2-reencode5.csv"] {
        assert!(names::is_output(name), "{name}");
    }
    assert!(!names::is_output("sweep-mine.csv"));
    assert_eq!(names::parse_seed_dir("seed-12"), Some(12));
    assert_eq!(names::parse_seed_dir("seed-"), None);
    assert_eq!(names::parse_seed_dir("seed-1x"), None);
}

#[test]
fn clearing_removes_only_what_the_tool_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let ours = r#"{"format_version": 2, "written_by": "metarl 0.1.0"}"#;
    std::fs::write(
        d.join("seeds.json"),
        r#"{"format_version": 1, "seeds": [3]}"#,
    )
    .unwrap();
    for f in ["seeds.csv", "notes.txt", "eval-unseen.csv"] {
        std::fs::write(d.join(f), "x").unwrap();
    }
    std::fs::create_dir(d.join("seed-3")).unwrap();
    std::fs::write(d.join("seed-3/model.json"), ours).unwrap();
    std::fs::create_dir(d.join("seed-4")).unwrap();
    std::fs::write(d.join("seed-4/mine.txt"), "x").unwrap();
    std::fs::create_dir(d.join("seed-5")).unwrap();
    std::fs::write(d.join("seed-5/model.json"), r#"{"my": "weights"}"#).unwrap();
    std::fs::create_dir(d.join("other")).unwrap();
    std::fs::write(d.join("other/model.json"), ours).unwrap();
    // A seed being trained (a shard holds its lock) refuses the clearing, removing nothing.
    let held = DirLock::acquire(&d.join("seed-3")).unwrap();
    let mut before = walk(d);
    before.sort();
    assert!(matches!(clear_outputs(d), Err(Error::Locked { .. })));
    let mut after = walk(d);
    after.sort();
    assert_eq!(after, before);
    drop(held);
    clear_outputs(d).unwrap();
    let mut left: Vec<String> = walk(d);
    left.sort();
    let want = [
        "notes.txt",
        "other",
        "other/model.json",
        "seed-4",
        "seed-4/mine.txt",
        "seed-5",
        "seed-5/model.json",
    ];
    assert_eq!(left, want);
    // A directory without a metarl run keeps even its output-named files.
    let u = tmp.path().join("user");
    std::fs::create_dir(&u).unwrap();
    std::fs::write(u.join("train.csv"), "mine").unwrap();
    assert!(clear_outputs(&u).unwrap().is_empty());
    assert_eq!(foreign_outputs(&u), ["train.csv"]);
    assert!(check_no_foreign_outputs(&u).is_err());
}

fn walk(d: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        if e.path().is_dir() {
            for inner in walk(&e.path()) {
                out.push(format!("{name}/{inner}"));
            }
        }
        out.push(name);
    }
    out
}

#[test]
fn a_lock_is_exclusive_and_a_dead_holders_file_does_not_block() {
    let tmp = tempfile::tempdir().unwrap();
    let lock = DirLock::acquire(tmp.path()).unwrap();
    let err = DirLock::acquire(tmp.path()).unwrap_err().to_string();
    assert!(
        err.contains(&format!("process {}", std::process::id())),
        "{err}"
    );
    drop(lock);
    assert!(!tmp.path().join(names::LOCK).exists());
    // A lock file left by a process that died (nobody holds the OS lock) does not block.
    std::fs::write(
        tmp.path().join(names::LOCK),
        format!("pid 4294967\nhost {}\ncommand metarl train\n", hostname()),
    )
    .unwrap();
    let taken = DirLock::acquire(tmp.path()).unwrap();
    let text = std::fs::read_to_string(tmp.path().join(names::LOCK)).unwrap();
    assert!(
        text.starts_with(&format!("pid {}\n", std::process::id())),
        "{text}"
    );
    drop(taken);
}

#[test]
fn stray_temps_are_removed() {
    let tmp = tempfile::tempdir().unwrap();
    // pid 4294967 cannot run (above the kernel's limit); pid 1 always does.
    std::fs::write(tmp.path().join(".model.json.tmp-4294967"), "x").unwrap();
    std::fs::write(tmp.path().join(".eval.csv.tmp-1"), "x").unwrap();
    std::fs::write(tmp.path().join("keep.tmp-4294967"), "x").unwrap();
    assert_eq!(remove_stray_temps(tmp.path()).unwrap(), 1);
    assert!(tmp.path().join("keep.tmp-4294967").exists());
    assert!(
        tmp.path().join(".eval.csv.tmp-1").exists(),
        "a live process's temp file"
    );
}
