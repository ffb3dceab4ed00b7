//! `metarl runs [DIR]`: the runs under DIR as a table or JSON ([`crate::run::listing`]).

use super::{print, warn};
use crate::cli::args::{RunsArgs, RunsSort};
use crate::error::Result;
use crate::report::Table;
use crate::run::info::{parse_rfc3339, unix_now};
use crate::run::listing::{age_text, list_runs, sort_rows, RunRow, SortKey};
use crate::run::seeds::seeds_text;

pub fn runs(args: RunsArgs) -> Result<()> {
    let now = unix_now();
    let mut rows = list_runs(&args.dir, now)?;
    sort_rows(
        &mut rows,
        match args.sort {
            RunsSort::Path => SortKey::Path,
            RunsSort::Age => SortKey::Age,
            RunsSort::Config => SortKey::Config,
            RunsSort::Episodes => SortKey::Episodes,
            RunsSort::Worst => SortKey::Worst,
        },
    );
    for p in rows.iter().flat_map(|r| &r.problems) {
        warn(p);
    }
    if args.json {
        let v: Vec<serde_json::Value> = rows.iter().map(json).collect();
        let text = serde_json::to_string_pretty(&v).expect("JSON values serialise");
        return print(&format!("{text}\n"));
    }
    if rows.is_empty() {
        eprintln!("metarl: no runs under {}", args.dir.display());
        return Ok(());
    }
    print(&table(&rows))
}

const NONE: &str = "–";

fn table(rows: &[RunRow]) -> String {
    let mut t = Table::new(&[
        "path",
        "config",
        "seeds",
        "mode",
        "solved",
        "episodes",
        "worst unseen",
        "status",
        "age",
    ]);
    for r in rows {
        let n = r.seeds.len();
        let status = if n > 1 && r.finished < n {
            format!("{} ({}/{n} trained)", r.status, r.finished)
        } else {
            r.status.clone()
        };
        t.row(vec![
            r.path.display().to_string(),
            r.config.clone().unwrap_or_else(|| NONE.into()),
            if n == 0 {
                NONE.into()
            } else {
                seeds_text(&r.seeds)
            },
            r.mode.as_ref().map_or_else(|| NONE.into(), |m| m.compact()),
            if n == 0 {
                NONE.into()
            } else {
                format!("{}/{n}", r.solved)
            },
            r.episodes_to_solve
                .map_or_else(|| NONE.into(), |e| format!("{e:.0}")),
            r.worst_unseen
                .map_or_else(|| NONE.into(), |w| format!("{w:.1}")),
            status,
            r.age_s.map_or_else(|| NONE.into(), age_text),
        ]);
    }
    t.render()
}

fn json(r: &RunRow) -> serde_json::Value {
    let time = |t: &Option<String>| t.as_ref().filter(|s| parse_rfc3339(s).is_some()).cloned();
    serde_json::json!({
        "path": r.path.display().to_string(),
        "config": r.config,
        "seeds": r.seeds,
        "context": r.mode.as_ref().map(|m| m.context.clone()),
        "method": r.mode.as_ref().map(|m| m.method.clone()),
        "algorithm": r.mode.as_ref().map(|m| m.algorithm.clone()),
        "seeds_finished": r.finished,
        "seeds_solved": r.solved,
        "episodes_to_solve": r.episodes_to_solve,
        "worst_unseen_mean": r.worst_unseen,
        "worst_unseen_file": r.worst_unseen_file,
        "status": r.status,
        "started": time(&r.started),
        "ended": time(&r.ended),
        "age_s": r.age_s,
        "problems": r.problems,
    })
}
