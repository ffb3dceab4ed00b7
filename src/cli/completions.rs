//! `metarl completions SHELL` and `metarl man`: generated from the clap definitions in
//! [`super::args`], so they never drift from the real flags.

use clap::CommandFactory;

use super::print;
use crate::cli::args::{Cli, CompletionsArgs, ManArgs};
use crate::error::{Error, Result};
use crate::fsio::{write_atomic, OutDir};

pub fn completions(args: CompletionsArgs) -> Result<()> {
    let mut buf = Vec::new();
    clap_complete::generate(args.shell, &mut Cli::command(), "metarl", &mut buf);
    print(&String::from_utf8_lossy(&buf))
}

pub fn man(args: ManArgs) -> Result<()> {
    let pages = man_pages()?;
    match &args.out {
        None => print(&pages[0].1),
        Some(dir) => {
            // Every page is rendered before the directory is touched.
            OutDir::prepare(dir)?;
            for (name, text) in &pages {
                write_atomic(&dir.join(name), text.as_bytes())?;
            }
            let names: Vec<&str> = pages.iter().map(|(n, _)| n.as_str()).collect();
            eprintln!("metarl: wrote {} into {}", names.join(", "), dir.display());
            Ok(())
        }
    }
}

/// `(file name, roff)` of metarl.1, then of each command's page (metarl-train.1, ...).
fn man_pages() -> Result<Vec<(String, String)>> {
    fn render(cmd: clap::Command, pages: &mut Vec<(String, String)>) -> Result<()> {
        let man = clap_mangen::Man::new(cmd.clone());
        let mut buf = Vec::new();
        man.render(&mut buf)
            .map_err(|e| Error::io("<man page>", e))?;
        pages.push((
            man.get_filename(),
            String::from_utf8_lossy(&buf).into_owned(),
        ));
        for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
            render(sub.clone(), pages)?;
        }
        Ok(())
    }
    // Built once so each command's display name is its full name (`metarl-train`).
    let mut cmd = Cli::command().disable_help_subcommand(true);
    cmd.build();
    let mut pages = Vec::new();
    render(cmd, &mut pages)?;
    Ok(pages)
}
