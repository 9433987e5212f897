//! The rerun export, for `kokone export rerun` and `walk --rrd` alike.

use std::path::Path;

use anyhow::Context;

use crate::io::{self, Output};

/// Exports the recording `input` (the topics `topics` takes) into the prepared output `out`,
/// and says so.
pub fn rerun_file(input: &Path, out: Output, topics: &kokone_log::filter::TopicFilter) -> anyhow::Result<()> {
    let mut rec = io::read_recording(input)?;
    if !topics.is_everything() {
        topics.check(&rec.topics()).with_context(|| format!("cannot export {}", input.display()))?;
        rec.retain_topics(topics);
    }
    if rec.messages.is_empty() {
        anyhow::bail!("{} holds no complete message: nothing to export", input.display());
    }
    // Elapsed, remaining and messages on a terminal, as a walk shows its poses.
    let bar = crate::control::bar(
        rec.messages.len() as u64,
        "{bar:30} {pos}/{len} messages {elapsed_precise} elapsed, {eta} left",
        false,
    );
    let report = kokone_rerun::export_with_progress(&rec, out.write_path(), &mut |done| bar.set_position(done as u64))
        .with_context(|| format!("cannot export {} to {}", input.display(), out.path().display()))?;
    bar.finish_and_clear();
    let path = out.path().display().to_string();
    out.commit()?;
    let total: usize = report.messages.values().sum();
    io::print(&format!("exported {total} messages of {} into {path}\n", input.display()))
}
