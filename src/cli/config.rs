//! `metarl config fields` and `metarl config show FILE`: the reference and a file's effective
//! config, both from the library ([`crate::config::fields`]).

use super::print;
use crate::cli::args::{ConfigArgs, ConfigCommand};
use crate::config::fields::{effective_config, fields, markdown, OMITTED_NOTE};
use crate::error::{Error, Result};

pub fn config(args: ConfigArgs) -> Result<()> {
    match args.command {
        ConfigCommand::Fields(a) => {
            let fields = fields();
            if a.json {
                let text = serde_json::to_string_pretty(&fields)
                    .map_err(|e| Error::Internal(format!("fields to JSON: {e}")))?;
                return print(&format!("{text}\n"));
            }
            if a.markdown {
                return print(&markdown(&fields));
            }
            // Left-aligned columns: a default is a value, not a quantity to line up.
            let cells: Vec<[String; 4]> = fields
                .iter()
                .map(|f| {
                    let mark = if f.omitted_at_default { " †" } else { "" };
                    [
                        f.path.clone(),
                        f.kind.clone(),
                        format!("{}{mark}", f.default),
                        f.meaning.clone(),
                    ]
                })
                .collect();
            let header = ["field", "type", "default", "meaning"].map(String::from);
            let mut width = [0; 3];
            for row in std::iter::once(&header).chain(&cells) {
                for (w, c) in width.iter_mut().zip(row) {
                    *w = (*w).max(c.chars().count());
                }
            }
            let mut out = String::new();
            for row in std::iter::once(&header).chain(&cells) {
                let [a, b, c, d] = row;
                let [wa, wb, wc] = width;
                out.push_str(&format!("{a:<wa$}  {b:<wb$}  {c:<wc$}  {d}\n"));
            }
            print(&format!("{out}\n{OMITTED_NOTE}\n"))
        }
        ConfigCommand::Show(a) => {
            let value = effective_config(&a.file, &a.overrides)?;
            let text = serde_json::to_string_pretty(&value)
                .map_err(|e| Error::Internal(format!("config to JSON: {e}")))?;
            print(&format!("{text}\n"))
        }
    }
}
