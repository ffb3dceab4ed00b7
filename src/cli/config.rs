//! `metarl config fields` and `metarl config show FILE`: the reference and a file's effective
//! config, both from the library ([`crate::config::fields`]).

use super::print;
use crate::cli::args::{ConfigArgs, ConfigCommand};
use crate::config::fields::{effective_json, fields, markdown, text};
use crate::config::Config;
use crate::error::{Error, Result};

pub fn config(args: ConfigArgs) -> Result<()> {
    match args.command {
        ConfigCommand::Fields(a) => {
            let mut fields = fields();
            if let Some(pattern) = &a.pattern {
                let p = pattern.to_lowercase();
                fields.retain(|f| {
                    f.path.to_lowercase().contains(&p) || f.meaning.to_lowercase().contains(&p)
                });
                if fields.is_empty() {
                    return Err(Error::Usage(format!(
                        "config fields {pattern}: no field's path or meaning contains \"{pattern}\" \
                         (`metarl config fields` lists them all)"
                    )));
                }
            }
            if a.json {
                let json = serde_json::to_string_pretty(&fields)
                    .map_err(|e| Error::Internal(format!("fields to JSON: {e}")))?;
                return print(&format!("{json}\n"));
            }
            if a.markdown {
                return print(&markdown(&fields));
            }
            print(&text(&fields))
        }
        ConfigCommand::Show(a) => {
            // Checked as `train` checks it, and warned about as `train` warns.
            let path = Config::resolve_path(&a.file);
            let config = Config::load_with(&path, &a.overrides)?;
            for w in config.warnings() {
                super::warn(&format!("config {}: {w}", path.display()));
            }
            let value = effective_json(&config);
            let json = serde_json::to_string_pretty(&value)
                .map_err(|e| Error::Internal(format!("config to JSON: {e}")))?;
            print(&format!("{json}\n"))
        }
    }
}
