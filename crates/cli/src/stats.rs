//! `stats.jsonl`: the records of [`attend_pipeline::stats`].

use std::path::Path;

use anyhow::Result;
pub use attend_pipeline::stats::{BudgetRecord, FILE, FrameRecord};

/// The records of `path`, in file order ([`attend_pipeline::stats::read`]).
pub fn read(path: &Path) -> Result<Vec<FrameRecord>> {
    Ok(attend_pipeline::stats::read(path)?)
}
