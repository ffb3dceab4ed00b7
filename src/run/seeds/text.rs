//! How messages name a multi-seed run's seeds: a seed list as `--seeds` reads it, and the
//! diverged seeds with the command that retrains them.

use std::path::Path;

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
}
