//! The docs cannot rot. Every `metarl …` command line in a code block of README.md and
//! docs/*.md is parsed by the CLI's own parser (`Cli::try_parse_from`); the cheap ones (help,
//! `config`, `simulate`, `completions`, `man`) run for real in a scratch directory, and where a
//! ```console block shows their output, the output must be what they print. Every inline
//! `metarl …` in the prose must name a real command and real flags, and docs/configs.md's field
//! table must be the one `metarl config fields --markdown` generates, documenting exactly the
//! fields the parser accepts.
//!
//! How commands are found, so that none is left out silently:
//! - ```sh (also bash, shell) blocks: every line is shell; a simple command whose word is
//!   `metarl` (also after `xargs …` or `parallel …`, or as `cargo run [--release] -- ARGS`) is a
//!   command. Comments, redirections, pipes, `;`, `&&` and `for X in A …; do … done` are
//!   understood; `$HOME`, the Slurm variables and loop variables are given values, and any
//!   other variable fails the test.
//! - ```console blocks: a line starting with `$ ` is a command, the lines after it its output
//!   (`…` alone stands for lines left out, a trailing `…` for the rest of a line).
//! - any other block: a line starting with `metarl ` or `$ metarl` fails the test, unless the
//!   block is marked `<!-- docs-test: synopsis -->` on the line before it. A synopsis (brackets,
//!   placeholders such as `KIND` or `A..B`) cannot be parsed as a command line on purpose; its
//!   subcommand and every `--flag` it names must still exist.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use clap::{CommandFactory, Parser};
use metarl::cli::Cli;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every docs/*.md, sorted.
fn doc_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

/// A fenced code block: where it starts, its language, its lines (numbered) and its marker.
struct Block {
    lang: String,
    lines: Vec<(usize, String)>,
    marker: Option<String>,
}

/// The fenced blocks of a Markdown text, and the prose lines outside them.
fn blocks(text: &str) -> (Vec<Block>, Vec<(usize, String)>) {
    let mut out = Vec::new();
    let mut prose = Vec::new();
    let mut open: Option<(usize, Block)> = None;
    let mut previous = String::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        match &mut open {
            None if trimmed.starts_with("```") => {
                let marker = previous
                    .trim()
                    .strip_prefix("<!-- docs-test:")
                    .and_then(|m| m.strip_suffix("-->"))
                    .map(|m| m.trim().to_string());
                open = Some((
                    indent,
                    Block {
                        lang: trimmed.trim_start_matches('`').trim().to_string(),
                        lines: Vec::new(),
                        marker,
                    },
                ));
            }
            None => prose.push((n, line.to_string())),
            Some((_, _)) if trimmed.starts_with("```") => {
                out.push(open.take().unwrap().1);
            }
            Some((indent, block)) => {
                let cut = line
                    .char_indices()
                    .take_while(|(i, c)| *i < *indent && c.is_whitespace())
                    .count();
                block.lines.push((n, line[cut..].to_string()));
            }
        }
        if !line.trim().is_empty() {
            previous = line.to_string();
        }
    }
    assert!(open.is_none(), "a code block is never closed");
    (out, prose)
}

/// Lines ending in `\` joined with the next, numbered by their first line.
fn logical_lines(lines: &[(usize, String)]) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (n, line) in lines {
        let (start, mut text) = match pending.take() {
            Some((s, t)) => (s, t + " " + line.trim_start()),
            None => (*n, line.clone()),
        };
        if text.ends_with('\\') {
            text.pop();
            pending = Some((start, text));
        } else {
            out.push((start, text));
        }
    }
    out.extend(pending);
    out
}

/// One shell line cut into its simple commands at `|`, `||`, `&&`, `;` and `&` outside quotes,
/// its comment dropped.
fn split_simple(line: &str) -> Result<Vec<String>, String> {
    let chars: Vec<char> = line.chars().collect();
    let mut out = vec![String::new()];
    let mut quote: Option<char> = None;
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let cur = out.last_mut().unwrap();
        match (quote, c) {
            (Some(q), c) if c == q => {
                quote = None;
                cur.push(c);
            }
            (Some('"'), '\\') if i + 1 < chars.len() => {
                cur.push(c);
                cur.push(chars[i + 1]);
                i += 1;
            }
            (Some(_), c) => cur.push(c),
            (None, '\'' | '"') => {
                quote = Some(c);
                cur.push(c);
            }
            (None, '\\') if i + 1 < chars.len() => {
                cur.push(c);
                cur.push(chars[i + 1]);
                i += 1;
            }
            (None, '#') if cur.is_empty() || cur.ends_with(char::is_whitespace) => break,
            // `2>&1` and `&>` are redirections, not `&`.
            (None, '&') if i > 0 && chars[i - 1] == '>' || chars.get(i + 1) == Some(&'>') => {
                cur.push(c)
            }
            (None, '|' | ';' | '&') => {
                if matches!(chars.get(i + 1), Some('|' | '&')) && c != ';' {
                    i += 1;
                }
                out.push(String::new());
            }
            (None, c) => cur.push(c),
        }
        i += 1;
    }
    if quote.is_some() {
        return Err(format!("an unclosed quote in `{line}`"));
    }
    Ok(out.into_iter().filter(|c| !c.trim().is_empty()).collect())
}

/// The words of one simple command: quotes and escapes resolved, variables and `~` expanded,
/// redirections dropped.
fn words(cmd: &str, vars: &HashMap<String, String>) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut word: Option<String> = None;
    let mut skip_target = false;
    let chars: Vec<char> = cmd.chars().collect();
    let mut i = 0;
    let expand = |i: &mut usize, into: &mut String| -> Result<(), String> {
        // `chars[*i]` is `$`.
        let braced = chars.get(*i + 1) == Some(&'{');
        let start = *i + 1 + usize::from(braced);
        let mut end = start;
        while end < chars.len() && (chars[end].is_ascii_alphanumeric() || chars[end] == '_') {
            end += 1;
        }
        let name: String = chars[start..end].iter().collect();
        if name.is_empty() {
            return Err(format!("a `$` that is not a variable in `{cmd}`"));
        }
        let value = vars
            .get(&name)
            .ok_or_else(|| format!("unknown variable ${name} in `{cmd}`"))?;
        into.push_str(value);
        *i = end + usize::from(braced);
        Ok(())
    };
    let finish = |word: &mut Option<String>, out: &mut Vec<String>, skip: &mut bool| {
        if let Some(w) = word.take() {
            if *skip {
                *skip = false;
            } else {
                out.push(w);
            }
        }
    };
    while i < chars.len() {
        let c = chars[i];
        match c {
            ' ' | '\t' => {
                finish(&mut word, &mut out, &mut skip_target);
                i += 1;
            }
            '\'' => {
                let end = chars[i + 1..]
                    .iter()
                    .position(|&c| c == '\'')
                    .ok_or_else(|| format!("an unclosed ' in `{cmd}`"))?;
                word.get_or_insert_with(String::new)
                    .extend(&chars[i + 1..i + 1 + end]);
                i += end + 2;
            }
            '"' => {
                let w = word.get_or_insert_with(String::new);
                i += 1;
                loop {
                    match chars.get(i) {
                        None => return Err(format!("an unclosed \" in `{cmd}`")),
                        Some('"') => {
                            i += 1;
                            break;
                        }
                        Some('\\') if matches!(chars.get(i + 1), Some('"' | '\\' | '$')) => {
                            w.push(chars[i + 1]);
                            i += 2;
                        }
                        Some('$') => expand(&mut i, w)?,
                        Some(&c) => {
                            w.push(c);
                            i += 1;
                        }
                    }
                }
            }
            '\\' => {
                if let Some(&next) = chars.get(i + 1) {
                    word.get_or_insert_with(String::new).push(next);
                }
                i += 2;
            }
            '$' => expand(&mut i, word.get_or_insert_with(String::new))?,
            '~' if word.is_none() && matches!(chars.get(i + 1), None | Some('/' | ' ')) => {
                word = Some(vars["HOME"].clone());
                i += 1;
            }
            '>' | '<' => {
                // `2>`, `&>`: the descriptor goes with the operator.
                if matches!(word.as_deref(), Some("1" | "2" | "&")) {
                    word = None;
                }
                finish(&mut word, &mut out, &mut skip_target);
                i += 1;
                if chars.get(i) == Some(&'>') {
                    i += 1;
                }
                if chars.get(i) == Some(&'&') {
                    // `2>&1`: no target word.
                    i += 2;
                } else {
                    skip_target = true;
                }
            }
            _ => {
                word.get_or_insert_with(String::new).push(c);
                i += 1;
            }
        }
    }
    finish(&mut word, &mut out, &mut skip_target);
    Ok(out)
}

/// The `metarl` command lines of one shell line, its simple commands read in order (so that
/// `for X in …; do … $X …` sees `X`).
fn shell_commands(
    line: &str,
    vars: &mut HashMap<String, String>,
) -> Result<Vec<Vec<String>>, String> {
    let mut out = Vec::new();
    for cmd in split_simple(line)? {
        let w = words(&cmd, vars)?;
        if let Some(m) = metarl_words(&w, vars) {
            out.push(m);
        }
    }
    Ok(out)
}

/// A `metarl` command line in a simple command, if it holds one: from the word `metarl` on
/// (after `xargs …` or `parallel …`: up to `:::`, with `{}` as the first item), or
/// `cargo run [--release] -- ARGS`. `for` and assignments set variables.
fn metarl_words(words: &[String], vars: &mut HashMap<String, String>) -> Option<Vec<String>> {
    let mut words = words.to_vec();
    while matches!(
        words.first().map(String::as_str),
        Some("do" | "then" | "else" | "time")
    ) {
        words.remove(0);
    }
    match words.first().map(String::as_str) {
        Some("for") if words.len() >= 4 && words[2] == "in" => {
            vars.insert(words[1].clone(), words[3].clone());
            return None;
        }
        Some(w) if w.contains('=') && !w.starts_with('-') && words.len() == 1 => {
            let (k, v) = w.split_once('=').unwrap();
            vars.insert(k.to_string(), v.to_string());
            return None;
        }
        _ => {}
    }
    if words.len() > 2 && words[..2] == ["cargo", "run"] {
        let dashes = words.iter().position(|w| w == "--")?;
        let mut out = vec!["metarl".to_string()];
        out.extend(words[dashes + 1..].iter().cloned());
        return Some(out);
    }
    let at = words.iter().position(|w| w == "metarl")?;
    // After `xargs -I{}` or `parallel`, `{}` is the item: the first one, 0.
    let wrapped = at > 0;
    let mut out: Vec<String> = words[at..]
        .iter()
        .take_while(|w| !(wrapped && *w == ":::"))
        .map(|w| {
            if wrapped {
                w.replace("{}", "0")
            } else {
                w.clone()
            }
        })
        .collect();
    out[0] = "metarl".into();
    Some(out)
}

/// Whether a parsed command line is cheap enough to run here.
fn cheap(words: &[String]) -> bool {
    words
        .iter()
        .any(|w| matches!(w.as_str(), "--help" | "-h" | "--version" | "-V"))
        || matches!(
            words.get(1).map(String::as_str),
            Some("config" | "simulate" | "completions" | "man" | "help")
        )
}

/// Whether `shown` (a console block's output, `…` for lines left out, a trailing `…` for the
/// rest of a line) is what was printed.
fn shows(shown: &[String], printed: &str) -> Result<(), String> {
    let printed: Vec<&str> = printed.lines().map(str::trim_end).collect();
    let matches = |s: &str, p: &str| match s.strip_suffix('…') {
        Some(prefix) => p.starts_with(prefix),
        None => s == p,
    };
    let mut at = 0;
    let mut skipping = false;
    for s in shown.iter().map(|s| s.trim_end()) {
        if s == "…" {
            skipping = true;
            continue;
        }
        if skipping {
            match printed[at..].iter().position(|p| matches(s, p)) {
                Some(k) => at += k,
                None => return Err(format!("`{s}` is not printed (after line {at})")),
            }
        } else if printed.get(at).is_none_or(|p| !matches(s, p)) {
            return Err(format!(
                "line {} shown as `{s}`, printed as `{}`",
                at + 1,
                printed.get(at).unwrap_or(&"<nothing>")
            ));
        }
        at += 1;
        skipping = false;
    }
    Ok(())
}

/// The subcommand a synopsis or inline mention names and every `--flag` (or `-x`) it uses
/// exist. Placeholders (`KIND`, `<command>`, `A..B`) and brackets are allowed.
fn check_mention(text: &str) -> Result<(), String> {
    let cleaned = text.replace(['[', ']', '…'], " ").replace("...", " ");
    let tokens: Vec<&str> = cleaned.split_whitespace().collect();
    assert_eq!(tokens.first(), Some(&"metarl"));
    let mut cmd = Cli::command();
    cmd.build();
    let mut rest = &tokens[1..];
    while let Some(first) = rest.first() {
        match cmd.find_subcommand(first) {
            Some(sub) => {
                cmd = sub.clone();
                rest = &rest[1..];
            }
            None => {
                let placeholder = first.starts_with('<')
                    || first.starts_with('-')
                    || first.chars().any(|c| c.is_ascii_uppercase());
                if cmd.has_subcommands() && !placeholder {
                    return Err(format!(
                        "`{first}` is not a command of `{}`",
                        cmd.get_name()
                    ));
                }
                break;
            }
        }
    }
    for t in rest {
        let t = t.split('=').next().unwrap();
        let known = if let Some(long) = t.strip_prefix("--") {
            long.is_empty()
                || matches!(long, "help" | "version")
                || cmd.get_arguments().any(|a| a.get_long() == Some(long))
        } else if let Some(short) = t.strip_prefix('-').filter(|s| s.chars().count() == 1) {
            let c = short.chars().next().unwrap();
            !c.is_ascii_alphabetic()
                || matches!(c, 'h' | 'V')
                || cmd.get_arguments().any(|a| a.get_short() == Some(c))
        } else {
            true
        };
        if !known {
            return Err(format!("`{t}` is not a flag of `{}`", cmd.get_name()));
        }
    }
    Ok(())
}

/// A scratch directory with the shipped configs and a home of its own.
fn scratch() -> (tempfile::TempDir, HashMap<String, String>) {
    let tmp = tempfile::tempdir().unwrap();
    let configs = tmp.path().join("configs");
    std::fs::create_dir(&configs).unwrap();
    for e in std::fs::read_dir(root().join("configs")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), configs.join(e.file_name())).unwrap();
    }
    let home = tmp.path().join("home");
    for d in [
        ".local/share/bash-completion/completions",
        ".zfunc",
        ".config/fish/completions",
    ] {
        std::fs::create_dir_all(home.join(d)).unwrap();
    }
    let vars = HashMap::from([
        ("HOME".to_string(), home.display().to_string()),
        ("SLURM_ARRAY_TASK_ID".to_string(), "3".to_string()),
        ("SLURM_CPUS_PER_TASK".to_string(), "4".to_string()),
    ]);
    (tmp, vars)
}

#[test]
fn every_command_in_the_docs_parses_and_the_cheap_ones_run() {
    let (tmp, base_vars) = scratch();
    let mut problems = Vec::new();
    let (mut parsed, mut ran, mut outputs, mut synopses, mut inline) = (0, 0, 0, 0, 0);
    for file in doc_files() {
        let name = file.strip_prefix(root()).unwrap().display().to_string();
        let text = std::fs::read_to_string(&file).unwrap();
        let (blocks, prose) = blocks(&text);
        for block in &blocks {
            let lang = block.lang.split_whitespace().next().unwrap_or("");
            // (line, words, shown output) of every command of the block.
            let mut commands: Vec<(usize, Vec<String>, Option<Vec<String>>)> = Vec::new();
            let mut vars = base_vars.clone();
            match lang {
                "sh" | "bash" | "shell" => {
                    for (n, line) in logical_lines(&block.lines) {
                        match shell_commands(&line, &mut vars) {
                            Err(e) => problems.push(format!("{name}:{n}: {e}")),
                            Ok(cmds) => commands.extend(cmds.into_iter().map(|w| (n, w, None))),
                        }
                    }
                }
                "console" => {
                    let mut current: Option<(usize, String, Vec<String>)> = None;
                    for (n, line) in logical_lines(&block.lines) {
                        if let Some(cmd) = line.strip_prefix("$ ") {
                            commands.extend(
                                current.take().into_iter().flat_map(|c| {
                                    console_command(&name, c, &mut vars, &mut problems)
                                }),
                            );
                            current = Some((n, cmd.to_string(), Vec::new()));
                        } else if let Some((_, _, shown)) = &mut current {
                            shown.push(line);
                        } else if !line.trim().is_empty() {
                            problems.push(format!(
                                "{name}:{n}: a ```console block must start with a `$ ` command"
                            ));
                        }
                    }
                    commands.extend(
                        current
                            .take()
                            .into_iter()
                            .flat_map(|c| console_command(&name, c, &mut vars, &mut problems)),
                    );
                }
                _ => {
                    for (n, line) in &block.lines {
                        let t = line.trim_start();
                        let t = t.strip_prefix("$ ").unwrap_or(t);
                        if !(t.starts_with("metarl ") || t == "metarl") {
                            continue;
                        }
                        if block.marker.as_deref() == Some("synopsis") {
                            synopses += 1;
                            if let Err(e) = check_mention(t) {
                                problems.push(format!("{name}:{n}: synopsis `{t}`: {e}"));
                            }
                        } else {
                            problems.push(format!(
                                "{name}:{n}: a metarl command in a ```{lang} block: put it in \
                                 ```sh or ```console, or mark the block \
                                 <!-- docs-test: synopsis --> if it is not a command line"
                            ));
                        }
                    }
                }
            }
            for (n, words, shown) in commands {
                let line = words.join(" ");
                match Cli::try_parse_from(&words) {
                    Ok(_) => {}
                    Err(e)
                        if matches!(
                            e.kind(),
                            clap::error::ErrorKind::DisplayHelp
                                | clap::error::ErrorKind::DisplayVersion
                        ) => {}
                    Err(e) => {
                        problems.push(format!("{name}:{n}: `{line}` does not parse:\n{e}"));
                        continue;
                    }
                }
                parsed += 1;
                if !cheap(&words) {
                    continue;
                }
                ran += 1;
                let o = common::bin()
                    .args(&words[1..])
                    .current_dir(tmp.path())
                    .env("HOME", &base_vars["HOME"])
                    .output()
                    .unwrap();
                let printed = format!(
                    "{}{}",
                    String::from_utf8_lossy(&o.stdout),
                    String::from_utf8_lossy(&o.stderr)
                );
                let fails = shown
                    .as_ref()
                    .is_some_and(|s| s.iter().any(|l| l.starts_with("metarl: error:")));
                if o.status.success() == fails {
                    problems.push(format!(
                        "{name}:{n}: `{line}` exited {:?}{}:\n{printed}",
                        o.status.code(),
                        if fails {
                            ", and the docs show an error"
                        } else {
                            ""
                        }
                    ));
                    continue;
                }
                if let Some(shown) = shown.filter(|s| !s.is_empty()) {
                    outputs += 1;
                    if let Err(e) = shows(&shown, &printed) {
                        problems.push(format!("{name}:{n}: `{line}`'s output: {e}"));
                    }
                }
            }
        }
        // Inline `metarl …` in the prose: real commands and flags. A span may cross a line
        // break, so the prose is read a paragraph at a time.
        let mut paragraphs: Vec<(usize, String)> = Vec::new();
        let mut last = 0;
        for (n, line) in prose {
            if line.trim().is_empty() {
                continue;
            }
            match paragraphs.last_mut() {
                Some((_, p)) if n == last + 1 => {
                    p.push(' ');
                    p.push_str(line.trim());
                }
                _ => paragraphs.push((n, line.trim().to_string())),
            }
            last = n;
        }
        for (n, line) in paragraphs {
            for (k, span) in line.split('`').enumerate() {
                if k % 2 == 1 && (span.starts_with("metarl ") || span == "metarl") {
                    inline += 1;
                    if let Err(e) = check_mention(span) {
                        problems.push(format!("{name}:{n}: `{span}`: {e}"));
                    }
                }
            }
        }
    }
    println!(
        "docs: {parsed} command lines parsed, {ran} run ({outputs} with their output compared), \
         {synopses} synopses and {inline} inline mentions checked"
    );
    assert!(problems.is_empty(), "{}", problems.join("\n\n"));
    assert!(
        parsed >= 60 && ran >= 10 && outputs >= 2,
        "too few commands found: {parsed}, {ran}, {outputs}"
    );
}

/// A console block's command: its simple commands' metarl lines (the output goes with the last).
fn console_command(
    file: &str,
    (n, line, shown): (usize, String, Vec<String>),
    vars: &mut HashMap<String, String>,
    problems: &mut Vec<String>,
) -> Vec<(usize, Vec<String>, Option<Vec<String>>)> {
    match shell_commands(&line, vars) {
        Err(e) => {
            problems.push(format!("{file}:{n}: {e}"));
            Vec::new()
        }
        Ok(found) => {
            let last = found.len().saturating_sub(1);
            found
                .into_iter()
                .enumerate()
                .map(|(i, w)| (n, w, (i == last).then(|| shown.clone())))
                .collect()
        }
    }
}

/// GitHub's anchor of a heading: lower case, punctuation dropped (but `-` and `_`), spaces
/// as `-`.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// Every relative link of the docs points at a file that exists, and its `#anchor` at a heading
/// of that file.
#[test]
fn every_link_between_the_docs_resolves() {
    let mut problems = Vec::new();
    let headings = |path: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let (_, prose) = blocks(&text);
        prose
            .iter()
            .filter_map(|(_, l)| l.strip_prefix('#').map(|h| h.trim_start_matches('#')))
            .map(slug)
            .collect()
    };
    let mut links = 0;
    for file in doc_files() {
        let name = file.strip_prefix(root()).unwrap().display().to_string();
        let text = std::fs::read_to_string(&file).unwrap();
        let (_, prose) = blocks(&text);
        for (n, line) in prose {
            for part in line.split("](").skip(1) {
                let Some(target) = part.split(')').next() else {
                    continue;
                };
                if target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                links += 1;
                let (path, anchor) = target.split_once('#').unwrap_or((target, ""));
                let resolved = if path.is_empty() {
                    file.clone()
                } else {
                    file.parent().unwrap().join(path)
                };
                if !resolved.exists() {
                    problems.push(format!("{name}:{n}: `{target}`: no such file"));
                    continue;
                }
                if !anchor.is_empty() && !headings(&resolved).iter().any(|h| h == anchor) {
                    problems.push(format!(
                        "{name}:{n}: `{target}`: no heading with that anchor"
                    ));
                }
            }
        }
    }
    assert!(links > 20, "only {links} links found");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// docs/configs.md's reference is `metarl config fields --markdown`, and documents exactly the
/// paths the parser accepts (`params.*`: every CartPole parameter).
#[test]
fn configs_md_documents_exactly_the_fields_the_parser_accepts() {
    use metarl::config::fields::{accepted_paths, fields, markdown};
    let text = std::fs::read_to_string(root().join("docs/configs.md")).unwrap();
    let begin = "<!-- generated: metarl config fields --markdown -->\n";
    let end = "<!-- end of generated -->";
    let start = text
        .find(begin)
        .expect("docs/configs.md lacks the generated table's marker")
        + begin.len();
    let stop = start
        + text[start..]
            .find(end)
            .expect("the generated table's end marker");
    let table = &text[start..stop];

    let mut documented = Vec::new();
    for row in table.lines().filter(|l| l.starts_with("| `")) {
        let path = row.split('`').nth(1).unwrap();
        match path.strip_suffix('*') {
            Some(prefix) => documented.extend(
                std::iter::once("kind")
                    .chain(metarl::config::variants::param_slots().iter().copied())
                    .map(|p| format!("{prefix}{p}")),
            ),
            None => documented.push(path.to_string()),
        }
    }
    let accepted = accepted_paths();
    let missing: Vec<&String> = accepted
        .iter()
        .filter(|p| !documented.contains(p))
        .collect();
    let unknown: Vec<&String> = documented
        .iter()
        .filter(|p| !accepted.contains(p))
        .collect();
    assert!(
        missing.is_empty() && unknown.is_empty(),
        "docs/configs.md: accepted by the parser but not documented: {missing:?}; documented \
         but not accepted: {unknown:?}"
    );
    assert_eq!(
        table,
        markdown(&fields()),
        "docs/configs.md's table is not `metarl config fields --markdown`'s: regenerate it"
    );
}

#[test]
fn the_shell_reader_reads_what_the_docs_write() {
    let (_tmp, vars) = scratch();
    let home = vars["HOME"].clone();
    let mut v = vars.clone();
    let cmds = shell_commands(
        r#"metarl completions bash > ~/x 2>&1 | tee y; seq 0 3 | xargs -I{} metarl train --shard {}/4 "$HOME/r" 'a b' # c"#,
        &mut v,
    )
    .unwrap();
    assert_eq!(cmds.len(), 2, "{cmds:?}");
    assert_eq!(cmds[0], ["metarl", "completions", "bash"]);
    assert_eq!(
        cmds[1],
        [
            "metarl",
            "train",
            "--shard",
            "0/4",
            &format!("{home}/r"),
            "a b"
        ]
    );
    assert!(shell_commands("metarl eval --run $NOPE", &mut v).is_err());
    let cmds = shell_commands("for d in a b; do metarl eval --run $d; done", &mut v).unwrap();
    assert_eq!(cmds, [["metarl", "eval", "--run", "a"]]);
    let cmds = shell_commands("parallel -j4 metarl man ::: 0 1", &mut v).unwrap();
    assert_eq!(cmds, [["metarl", "man"]]);
    let cmds =
        shell_commands("cargo run --release -- train --config x.json   # y", &mut v).unwrap();
    assert_eq!(cmds, [["metarl", "train", "--config", "x.json"]]);
    let shown = ["a".to_string(), "…".into(), "d…".into()];
    assert!(shows(&shown, "a\nb\nc\ndone\n").is_ok());
    assert!(shows(&shown, "x\nd\n").is_err());
    assert!(check_mention("metarl train --config FILE [--set P=V …]").is_ok());
    assert!(check_mention("metarl train --nope").is_err());
    assert!(check_mention("metarl trian").is_err());
}
