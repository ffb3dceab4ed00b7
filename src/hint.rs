//! "Did you mean": the closest of the known names to a misspelt one, for error messages
//! (config fields, parameters, study modes). Knows nothing of what the names mean.

/// `"; did you mean `x`?"` for the closest key within edit distance 3 and half its length
/// (letter case aside; `x` is 3 edits from `gru`, but no typo of it), or nothing.
pub fn suggestion(unknown: &str, keys: &[&str]) -> String {
    let unknown = unknown.to_lowercase();
    keys.iter()
        .map(|k| (edit_distance(&unknown, &k.to_lowercase()), *k))
        .filter(|(d, k)| *d <= 3.min((k.chars().count() / 2).max(1)))
        .min()
        .map(|(_, k)| format!("; did you mean `{k}`?"))
        .unwrap_or_default()
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, &cb) in b.iter().enumerate() {
            let cost = usize::from(ca != cb);
            cur.push((prev[j] + cost).min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}
