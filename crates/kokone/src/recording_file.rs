//! Recording files: their default names, the metadata every one carries, and the wall-clock
//! base time of real-time sessions. Shared by `walk`/`run` and `replay`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use kokone_ssc32::Port;

/// `<prefix>-<UTC time>.mcap` beside `dir_of` (or in the current folder).
pub fn stamped_path(dir_of: Option<&Path>, prefix: &str) -> PathBuf {
    let stamp = humantime::format_rfc3339_seconds(SystemTime::now()).to_string().replace(':', "-");
    let name = format!("{prefix}-{stamp}.mcap");
    dir_of.map_or_else(|| PathBuf::from(&name), |p| p.with_file_name(&name))
}

/// `<input stem>-<what>-<UTC time>.mcap` beside `input`.
pub fn derived_path(input: &Path, what: &str) -> PathBuf {
    let stem = input.file_stem().map_or("recording".into(), |s| s.to_string_lossy().into_owned());
    stamped_path(Some(input), &format!("{stem}-{what}"))
}

/// The base time of a recording's log times: the wall clock (ns since the Unix epoch) for a
/// port that runs in real time; 0 offline (no port, or a virtual clock), so that offline
/// recordings are reproducible.
pub fn base_time_ns(port: Option<&dyn Port>) -> u64 {
    if !port.is_some_and(|p| p.is_real_time()) {
        return 0;
    }
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The metadata every recording carries: the Kokone version, the command line, and `extra`.
/// The command line as recorded: without the live viewers' flags, which do not change what is
/// recorded (a session streamed to Foxglove or rerun records the same file as one that is not).
fn command_line(args: impl Iterator<Item = String>) -> String {
    let mut out = Vec::new();
    let mut args = args.peekable();
    while let Some(a) = args.next() {
        if a == "--rerun-spawn" {
            continue;
        }
        if a == "--foxglove" || a == "--foxglove-wait-s" || a == "--rerun-connect" {
            if args.peek().is_some_and(|next| !next.starts_with('-')) {
                args.next();
            }
            continue;
        }
        if ["--foxglove=", "--foxglove-wait-s=", "--rerun-connect="].iter().any(|f| a.starts_with(f)) {
            continue;
        }
        out.push(a);
    }
    out.join(" ")
}

pub fn metadata(extra: BTreeMap<String, String>) -> BTreeMap<String, String> {
    let mut metadata = extra;
    metadata.insert("kokone_version".to_string(), env!("CARGO_PKG_VERSION").to_string());
    metadata.insert("command_line".to_string(), command_line(std::env::args()));
    metadata
}
