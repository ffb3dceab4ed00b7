//! Reading a config's text: `--set` overrides, parse errors said in the config's terms
//! (without Rust type names), and "did you mean" for a missing file.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{suggestion, Config};

/// Set `a.b.c=value` in a config's JSON: the value is read as JSON (numbers, `true`, `[64, 64]`)
/// or else taken as a string (`film`); missing objects on the way are created. `null` removes
/// the field, which then reads as its default.
pub(super) fn apply_override(
    root: &mut serde_json::Value,
    text: &str,
) -> std::result::Result<(), String> {
    let (path, raw) = text
        .split_once('=')
        .ok_or("expected PATH=VALUE, e.g. train.learning_rate=0.01")?;
    let value = serde_json::from_str(raw.trim())
        .unwrap_or_else(|_| serde_json::Value::String(raw.trim().to_string()));
    // `a[0].b`, as error messages write a path, is `a.0.b`.
    let mut dotted = String::new();
    let mut rest = path.trim();
    while let Some(open) = rest.find('[') {
        let (head, tail) = rest.split_at(open);
        let close = tail.find(']').unwrap_or(0);
        let index = &tail[1..close.max(1)];
        let after = &tail[close + 1..];
        if close == 0
            || index.is_empty()
            || !index.bytes().all(|b| b.is_ascii_digit())
            || (head.is_empty() && dotted.is_empty())
            || !(after.is_empty() || after.starts_with(['.', '[']))
        {
            return Err(format!("`{path}` is not a dotted field path"));
        }
        dotted.push_str(head);
        dotted.push('.');
        dotted.push_str(index);
        rest = after;
    }
    dotted.push_str(rest);
    let keys: Vec<&str> = dotted.split('.').collect();
    if keys.iter().any(|k| k.is_empty() || k.contains(']')) {
        return Err(format!("`{path}` is not a dotted field path"));
    }
    let (last, parents) = keys.split_last().expect("split gives at least one key");
    if value.is_null() {
        return remove(root, &keys, path);
    }
    let mut at = root;
    for (i, key) in parents.iter().enumerate() {
        let here = if i == 0 {
            "the config".to_string()
        } else {
            keys[..i].join(".")
        };
        at = match at {
            serde_json::Value::Object(map) => map
                .entry(key.to_string())
                .or_insert_with(|| serde_json::Value::Object(Default::default())),
            serde_json::Value::Array(items) => {
                let index: usize = key
                    .parse()
                    .map_err(|_| format!("{here} is a list: `{key}` is not an index"))?;
                let len = items.len();
                items
                    .get_mut(index)
                    .ok_or_else(|| format!("{here} has {len} items, no [{index}]"))?
            }
            _ => return Err(format!("{here} is not an object")),
        };
    }
    let here = if parents.is_empty() {
        "the config".to_string()
    } else {
        parents.join(".")
    };
    match at {
        serde_json::Value::Object(map) => {
            map.insert(last.to_string(), value);
        }
        serde_json::Value::Array(items) => {
            let index: usize = last
                .parse()
                .map_err(|_| format!("{here} is a list: `{last}` is not an index"))?;
            let len = items.len();
            *items
                .get_mut(index)
                .ok_or_else(|| format!("{here} has {len} items, no [{index}]"))? = value;
        }
        _ => return Err(format!("{here} is not an object")),
    }
    Ok(())
}

/// `--set PATH=null`: remove the field at `keys` (it then reads as its default; every optional
/// field's is null). A path that is no field of any config is an error with the nearest one
/// (a typo must not pass as a removal); a field already absent is left so, nothing created.
fn remove(
    root: &mut serde_json::Value,
    keys: &[&str],
    path: &str,
) -> std::result::Result<(), String> {
    // As the reference writes paths: list items as `[]`, any parameter of a variant as `*`.
    let mut shape = String::new();
    for k in keys {
        if k.bytes().all(|b| b.is_ascii_digit()) {
            shape.push_str("[]");
        } else {
            if !shape.is_empty() {
                shape.push('.');
            }
            shape.push_str(k);
        }
    }
    let known: Vec<String> = super::fields::fields()
        .into_iter()
        .map(|f| f.path)
        .collect();
    let matches = |f: &String| {
        *f == shape
            || f.strip_suffix('*').is_some_and(|prefix| {
                shape.starts_with(prefix) && !shape[prefix.len()..].contains('.')
            })
    };
    let is_section = known.iter().any(|f| f.starts_with(&format!("{shape}.")));
    if !known.iter().any(matches) && !is_section {
        let names: Vec<&str> = known.iter().map(String::as_str).collect();
        return Err(format!(
            "`{path}` is no config field, so there is nothing to remove{}",
            super::suggestion(&shape, &names)
        ));
    }
    let (last, parents) = keys.split_last().expect("at least one key");
    let mut at = root;
    for key in parents {
        let next = match at {
            serde_json::Value::Object(map) => map.get_mut(*key),
            serde_json::Value::Array(items) => {
                key.parse().ok().and_then(|i: usize| items.get_mut(i))
            }
            _ => None,
        };
        match next {
            Some(v) => at = v,
            None => return Ok(()),
        }
    }
    if let serde_json::Value::Object(map) = at {
        map.remove(*last);
    }
    Ok(())
}

/// A key one section too high (`train.batch_size` for SAC's `train.sac.batch_size`): the
/// field of that name inside the section, when exactly one has it.
fn deeper(path: &str, unknown: &str) -> String {
    let section = path.strip_suffix(unknown).unwrap_or(path);
    let section = section.trim_end_matches('.');
    let found: Vec<String> = super::fields::fields()
        .into_iter()
        .map(|f| f.path)
        .filter(|p| {
            p.strip_prefix(section).is_some_and(|rest| {
                rest.starts_with('.')
                    && rest.ends_with(&format!(".{unknown}"))
                    && rest.len() > unknown.len() + 1
            })
        })
        .collect();
    match found.as_slice() {
        [one] => format!(": did you mean `{one}`?"),
        _ => String::new(),
    }
}

pub(super) fn describe_parse(e: serde_path_to_error::Error<serde_json::Error>) -> String {
    let path = e.path().to_string();
    let inner = e.inner();
    let mut message = inner.to_string();
    // serde says "unknown field `lenght`, expected one of `a`, `b`": add the nearest one.
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some((unknown, expected)) = rest.split_once("`, expected ") {
            let keys: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            let mut hint = suggestion(unknown, &keys);
            if hint.is_empty() {
                hint = deeper(&path, unknown);
            }
            // With a likely key, the list of all ~40 would bury it.
            message = if hint.is_empty() {
                message
            } else {
                format!("unknown field `{unknown}`{hint}")
            };
        }
    }
    // … and "unknown variant `tanh_fma`, expected one of `tanh`, …": the nearest name first.
    if let Some(rest) = message.strip_prefix("unknown variant `") {
        if let Some((unknown, expected)) = rest.split_once("`, expected ") {
            let names: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
            let hint = suggestion(unknown, &names);
            // Before the position, which `--set` errors drop.
            let at = message.rfind(" at line ").unwrap_or(message.len());
            message.insert_str(at, &hint);
        }
    }
    // … and "expected usize": Rust's type names, said as a reader of the config would, with
    // the field's own minimum (`train.max_episodes` refuses 0).
    let whole = format!(
        "expected a whole number ≥ {}",
        super::fields::minimum(&path).unwrap_or(0)
    );
    for (rust, plain) in [
        ("expected usize", whole.as_str()),
        ("expected u64", whole.as_str()),
        ("expected f64", "expected a number"),
    ] {
        if let Some(at) = message.find(rust) {
            // Only as a whole word (`expected usize` never runs on into another word).
            let end = at + rust.len();
            if !message[end..].starts_with(|c: char| c.is_alphanumeric()) {
                message.replace_range(at..end, plain);
            }
        }
    }
    if inner.is_eof() {
        message = format!("the JSON ends early (truncated file?): {message}");
    }
    if path.is_empty() || path == "." {
        message
    } else {
        format!("{path}: {message}")
    }
}

/// serde_json says only "expected value" when a name (`"tanh"`) is given as a number, list,
/// object or null. Say what was expected and what was found: the names come from deserialising
/// again with a name no field has in its place, whose error lists them.
pub(super) fn describe_wrong_kind(
    text: &str,
    e: &serde_path_to_error::Error<serde_json::Error>,
) -> Option<String> {
    if !e.inner().to_string().starts_with("expected value") {
        return None;
    }
    let path = e.path().to_string();
    // A struct given as a list (`"agent": [1]`) is read by position: its `[0]` is no name.
    if path.ends_with(']') {
        return None;
    }
    let mut value: serde_json::Value = serde_json::from_str(text).ok()?;
    let slot = value_at(&mut value, &path)?;
    if slot.is_string() {
        // A key given twice: the last (a name) is not the one that failed.
        return None;
    }
    let mut found = slot.to_string();
    if found.chars().count() > 40 {
        found = found.chars().take(40).collect::<String>() + "…";
    }
    *slot = serde_json::Value::String("\u{1}".into());
    let again = serde_json::from_value::<Config>(value).err()?.to_string();
    // serde lists them as "expected `a`", "expected `a` or `b`" or "expected one of `a`, …".
    let names = again.split_once("`\u{1}`, expected ")?.1;
    let names = names.split(" at line ").next().unwrap_or(names);
    let names = names.strip_prefix("one of ").unwrap_or(names);
    Some(format!(
        "{path}: expected a name in quotes: {names}; found `{found}`"
    ))
}

/// The value at a serde_path_to_error path (`agent.activation`, `train_variants[0].name`).
fn value_at<'v>(v: &'v mut serde_json::Value, path: &str) -> Option<&'v mut serde_json::Value> {
    let mut cur = v;
    for part in path.split('.') {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            cur = cur.get_mut(key)?;
        }
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            cur = cur.get_mut(index.parse::<usize>().ok()?)?;
        }
    }
    Some(cur)
}

/// `"; did you mean `configs/reversed.json`?"` for a missing config file whose name is a typo
/// of a JSON file beside it or, for a bare name, in ./configs/.
pub(super) fn nearest_config(path: &Path) -> String {
    let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
        return String::new();
    };
    // `--config reversd` is looked up as reversd.json too: compare that.
    let with_ext;
    let name = if path.extension().is_none() {
        with_ext = format!("{name}.json");
        with_ext.as_str()
    } else {
        name
    };
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let mut dirs = vec![parent.unwrap_or(Path::new(".")).to_path_buf()];
    if parent.is_none() {
        dirs.push(PathBuf::from("configs"));
    }
    let files: Vec<String> = dirs
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json") && p.is_file())
        .filter_map(|p| {
            let p = p.strip_prefix(".").unwrap_or(&p).to_str()?.to_string();
            Some(p)
        })
        .collect();
    // Compare file names; suggest the path that finds it.
    let by_name: Vec<&str> = files
        .iter()
        .map(|f| {
            Path::new(f)
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or(f)
        })
        .collect();
    let hint = suggestion(name, &by_name);
    match by_name
        .iter()
        .position(|n| hint.contains(&format!("`{n}`")))
    {
        Some(i) => format!("; did you mean `{}`?", files[i]),
        None => String::new(),
    }
}

/// A unit enum's spelling in the config (its serde name).
pub(super) fn spelling(value: impl Serialize) -> String {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(s)) => s,
        other => format!("{other:?}"),
    }
}
