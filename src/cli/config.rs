//! `metarl config fields` and `metarl config show FILE`: the reference and a file's effective
//! config, both from the library ([`crate::config::fields`]).

use super::print;
use crate::cli::args::{ConfigArgs, ConfigCommand};
use crate::config::fields::{effective_config, fields, markdown, text};
use crate::error::{Error, Result};

pub fn config(args: ConfigArgs) -> Result<()> {
    match args.command {
        ConfigCommand::Fields(a) => {
            let fields = fields();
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
            let value = effective_config(&a.file, &a.overrides)?;
            let json = serde_json::to_string_pretty(&value)
                .map_err(|e| Error::Internal(format!("config to JSON: {e}")))?;
            print(&format!("{json}\n"))
        }
    }
}
