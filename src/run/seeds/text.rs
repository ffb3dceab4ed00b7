//! How messages name a multi-seed run's seeds: a seed list as `--seeds` reads it, and the
//! diverged seeds with the command that retrains them.

use std::path::Path;

use crate::error::{Error, Result};

/// `WHAT diverged WHEN (…/run.json says how); … resuming would repeat it: retrain …` — one
/// text for every place that names a multi-seed run's diverged seeds, whose retrain command
/// keeps the plan's seeds (without `--seeds`, `--force` would replace the run with one seed).
pub fn diverged_seeds_text(what: &str, when: &str, seeds: &[u64], run: &Path) -> String {
    let when = if when.is_empty() {
        String::new()
    } else {
        format!(" {when}")
    };
    format!(
        "{what} diverged{when} (its seed-N/run.json says how); training is deterministic, so \
         resuming would repeat it. Retrain the run with other settings: `metarl train --config \
         … --seeds {} --out {} --force`",
        seeds_text(seeds),
        run.display()
    )
}

/// `0..10` for a consecutive range (end excluded, as `--seeds` reads it), else a list with
/// the consecutive runs of three or more as ranges: `0..3,7,9`.
pub fn seeds_text(seeds: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        if j - i >= 2 {
            parts.push(format!("{}..{}", seeds[i], seeds[j] + 1));
        } else {
            parts.extend(seeds[i..=j].iter().map(u64::to_string));
        }
        i = j + 1;
    }
    parts.join(",")
}

/// Most seeds one `--seeds` may train.
pub const MAX_SEEDS: usize = 10_000;

/// `0..10` (end excluded) or `1,5,9`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = |why: String| Error::Usage(format!("--seeds {text}: {why}"));
    let number = |s: &str| {
        s.trim().parse::<u64>().map_err(|_| {
            bad(format!(
                "`{}` is not a whole number; expected A..B (B excluded), a list like 1,5,9, or both (0..3,7)",
                s.trim()
            ))
        })
    };
    // A comma list of seeds and ranges, the form `metarl runs` prints (`0..3,7`).
    let mut seeds = Vec::new();
    for item in text.split(',') {
        if let Some((a, b)) = item.split_once("..") {
            let (a, b) = (number(a)?, number(b)?);
            if b < a {
                return Err(bad(format!(
                    "the end {b} is below the start {a}; A..B runs from A up to B, B excluded"
                )));
            }
            if a == b {
                return Err(bad(format!(
                    "{a}..{b} is empty (B is excluded); for seed {a} alone use {a}..{}",
                    a + 1
                )));
            }
            if b - a > MAX_SEEDS as u64 {
                return Err(bad(format!("at most {MAX_SEEDS} seeds")));
            }
            seeds.extend(a..b);
        } else {
            seeds.push(number(item)?);
        }
        if seeds.len() > MAX_SEEDS {
            return Err(bad(format!("at most {MAX_SEEDS} seeds")));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for s in &seeds {
        if !seen.insert(*s) {
            return Err(bad(format!("seed {s} is listed twice")));
        }
    }
    Ok(seeds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_read_compactly() {
        assert_eq!(seeds_text(&[3]), "3");
        assert_eq!(seeds_text(&(0..10).collect::<Vec<_>>()), "0..10");
        assert_eq!(seeds_text(&[1, 5, 9]), "1,5,9");
        assert_eq!(seeds_text(&[0, 1, 2, 7, 8]), "0..3,7,8");
        assert_eq!(seeds_text(&[]), "");
    }

    #[test]
    fn seed_lists_parse_and_errors_name_the_problem() {
        assert_eq!(parse_seeds("0..3").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("1, 5,9").unwrap(), vec![1, 5, 9]);
        // The form `metarl runs` prints.
        assert_eq!(parse_seeds("0..3,7").unwrap(), vec![0, 1, 2, 7]);
        assert_eq!(parse_seeds("9,0..2,4..6").unwrap(), vec![9, 0, 1, 4, 5]);
        for (text, expect) in [
            ("0..3,2", "seed 2 is listed twice"),
            ("0..3,x", "`x` is not a whole number"),
            ("0..5000,5000..10001", "at most 10000"),
            ("10..0", "below the start"),
            ("5..5", "is empty"),
            ("1,1,2", "seed 1 is listed twice"),
            ("a..3", "`a` is not a whole number"),
            ("", "`` is not a whole number"),
            ("0..20000", "at most 10000"),
        ] {
            let err = parse_seeds(text).unwrap_err().to_string();
            assert!(err.contains(expect), "{text}: {err}");
        }
    }
}
