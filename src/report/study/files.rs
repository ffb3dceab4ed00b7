//! A study on disk: `study.json` and `REPORT.md` written together, and `study.json` read back
//! when it covers every planned seed.

use std::path::Path;

use super::markdown::render;
use super::schema::{Study, STUDY_FORMAT};
use crate::error::{Error, Result};
use crate::fsio::{self, names, write_atomic};

/// `out`'s `study.json` when it covers every planned seed of every mode, else `None`.
pub fn finished_study(out: &Path) -> Result<Option<Study>> {
    let Some(text) = fsio::read_if_present(&out.join(names::STUDY_JSON))? else {
        return Ok(None);
    };
    let Ok(study) = serde_json::from_str::<Study>(&text) else {
        return Ok(None);
    };
    let complete = study.format_version == STUDY_FORMAT
        && study.modes.iter().all(|m| m.missing_seeds.is_empty());
    Ok(complete.then_some(study))
}

/// `study.json` and `REPORT.md` in `out`.
pub fn save_study(out: &Path, study: &Study) -> Result<()> {
    let json = serde_json::to_string_pretty(study)
        .map_err(|e| Error::Internal(format!("study.json: {e}")))?;
    let report = render(study);
    write_atomic(&out.join(names::STUDY_JSON), json.as_bytes())?;
    write_atomic(&out.join(names::STUDY_REPORT), report.as_bytes())
}
