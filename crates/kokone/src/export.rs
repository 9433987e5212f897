//! The rerun export, for `kokone export rerun` and `walk --rrd` alike.

use std::path::Path;

use anyhow::Context;

use crate::io::{self, Output};

/// Exports the recording `input` (the topics `topics` takes) into the prepared output `out`,
/// and says so.
pub fn rerun_file(input: &Path, out: Output, topics: &kokone_log::cut::TopicFilter) -> anyhow::Result<()> {
    let mut rec = io::read_recording(input)?;
    if !topics.is_everything() {
        topics.check(&rec.topics()).with_context(|| format!("cannot export {}", input.display()))?;
        rec.retain_topics(topics);
    }
    if rec.messages.is_empty() {
        anyhow::bail!("{} holds no complete message: nothing to export", input.display());
    }
    let report = kokone_rerun::export(&rec, out.write_path())
        .with_context(|| format!("cannot export {} to {}", input.display(), out.path().display()))?;
    let path = out.path().display().to_string();
    out.commit()?;
    let total: usize = report.messages.values().sum();
    io::print(&format!("exported {total} messages of {} into {path}\n", input.display()))
}
