//! Commands on recording files: `inspect`, `diff`, `recover`, `plot`, `export rerun`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use kokone_log::Recording;
use serde::Serialize;

use crate::io::{self, Files, Written};

/// Prints a recording's channels, message counts, time range and session metadata.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The recording.
    file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct InspectOut {
    file: String,
    complete: bool,
    damage: Vec<kokone_log::reader::Damage>,
    messages_lost: Option<u64>,
    messages: usize,
    start_ns: Option<u64>,
    end_ns: Option<u64>,
    channels: Vec<ChannelOut>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    attachments: Vec<String>,
}

#[derive(Debug, Serialize)]
struct ChannelOut {
    topic: String,
    schema: String,
    encoding: String,
    messages: usize,
}

pub fn inspect(args: &InspectArgs) -> anyhow::Result<ExitCode> {
    let rec = io::read_recording(&args.file)?;
    let out = inspect_out(&args.file, &rec);
    if args.json {
        return io::print_json(&out);
    }
    let mut text =
        format!("{}: {} messages, {}\n", out.file, out.messages, if out.complete { "complete" } else { "INCOMPLETE" });
    if let Some(problem) = rec.problem() {
        text += &format!("damage: {problem}\n");
    }
    for d in &out.damage {
        text += &format!("  {d}\n");
    }
    if let (Some(a), Some(b)) = (out.start_ns, out.end_ns) {
        text += &format!("time: {:.3} s to {:.3} s ({:.3} s)\n", a as f64 / 1e9, b as f64 / 1e9, (b - a) as f64 / 1e9);
    }
    text += "channels:\n";
    for c in &out.channels {
        text += &format!("  {:<22} {:>7}  {} ({})\n", c.topic, c.messages, c.schema, c.encoding);
    }
    for (name, m) in &out.metadata {
        text += &format!("metadata {name}:\n");
        for (k, v) in m {
            text += &format!("  {k}: {v}\n");
        }
    }
    for a in &out.attachments {
        text += &format!("attachment: {a}\n");
    }
    io::print(&text)?;
    Ok(ExitCode::SUCCESS)
}

fn inspect_out(file: &Path, rec: &Recording) -> InspectOut {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &rec.messages {
        *counts.entry(m.topic.as_str()).or_default() += 1;
    }
    InspectOut {
        file: file.display().to_string(),
        complete: rec.complete,
        damage: rec.damage.clone(),
        messages_lost: rec.messages_lost(),
        messages: rec.messages.len(),
        start_ns: rec.messages.iter().map(|m| m.log_time_ns).min(),
        end_ns: rec.messages.iter().map(|m| m.log_time_ns).max(),
        channels: rec
            .channels
            .values()
            .map(|c| ChannelOut {
                topic: c.topic.clone(),
                schema: c.schema_name.clone(),
                encoding: c.message_encoding.clone(),
                messages: counts.get(c.topic.as_str()).copied().unwrap_or(0),
            })
            .collect(),
        metadata: rec.metadata.clone(),
        attachments: rec
            .attachments
            .iter()
            .map(|a| format!("{} ({}, {} bytes)", a.name, a.media_type, a.data.len()))
            .collect(),
    }
}

/// Compares two recordings channel by channel; exit 0 equal, 1 different, 2 error.
#[derive(Debug, Args)]
pub struct DiffArgs {
    /// The first recording.
    a: PathBuf,
    /// The second recording.
    b: PathBuf,
    /// Largest difference between two floats that counts as equal.
    #[arg(long, default_value_t = 1e-9)]
    tolerance: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn diff(args: &DiffArgs) -> anyhow::Result<ExitCode> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        anyhow::bail!("--tolerance {} must be a non-negative number", kokone_model::Num(args.tolerance));
    }
    let a = io::read_recording(&args.a)?;
    let b = io::read_recording(&args.b)?;
    let report = kokone_log::diff::diff(&a, &b, args.tolerance);
    let code = if report.equal() { ExitCode::SUCCESS } else { ExitCode::from(1) };
    if args.json {
        io::print_json(&report)?;
        return Ok(code);
    }
    let mut text = String::new();
    let differing: Vec<_> = report.channels.iter().filter(|c| c.differing > 0).collect();
    text += &format!(
        "{} vs {}: {} ({} channels, {} differ; floats within {})\n",
        args.a.display(),
        args.b.display(),
        if report.equal() { "equal" } else { "DIFFERENT" },
        report.channels.len(),
        differing.len(),
        args.tolerance
    );
    for c in &report.channels {
        text += &format!(
            "  {:<22} {:>7} vs {:<7} {}\n",
            c.topic,
            c.a_messages,
            c.b_messages,
            if c.differing == 0 { "equal".to_string() } else { format!("{} differ", c.differing) }
        );
        if c.not_json > 0 {
            text += &format!("    {} payloads are not JSON: compared byte for byte\n", c.not_json);
        }
        if let Some(d) = &c.first {
            text += &format!("    first divergence: message {} at {:?}: {} vs {}\n", d.index, d.path, d.a, d.b);
            text += &format!("      a: {}\n      b: {}\n", shorten(&d.a_message), shorten(&d.b_message));
        }
    }
    io::print(&text)?;
    Ok(code)
}

fn shorten(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.len() > 240 { format!("{}…", &s[..s.char_indices().nth(240).map_or(s.len(), |(i, _)| i)]) } else { s }
}

/// Salvages every message of every intact chunk of a truncated, unfinished or damaged
/// recording into a valid, indexed file. Exit 0: everything recovered, 3: some lost, 1: nothing
/// recovered (and nothing written).
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The broken recording.
    broken: PathBuf,
    /// The new file.
    out: PathBuf,
}

pub fn recover(args: &RecoverArgs, files: Files) -> anyhow::Result<ExitCode> {
    let mut files = files.and_reading(&args.broken);
    let out = files.output(&args.out, Written::AtTheEnd)?;
    let rec = io::read_recording(&args.broken)?;
    if rec.messages.is_empty() {
        anyhow::bail!(
            "{} holds no complete message: nothing recovered, {} not written{}",
            args.broken.display(),
            args.out.display(),
            rec.problem().map_or(String::new(), |p| format!(" ({p})"))
        );
    }
    let file = std::io::BufWriter::new(out.create("recording")?);
    let (written, report) = kokone_log::recover::recover(&rec, file)?;
    written
        .into_inner()
        .map_err(|e| e.into_error())
        .and_then(|f| f.sync_all())
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    out.commit()?;
    let mut text = format!(
        "{}: recovered {} messages on {} channels, {} metadata, {} attachments into {}",
        args.broken.display(),
        report.messages,
        report.channels,
        report.metadata,
        report.attachments,
        args.out.display(),
    );
    text += &if report.source_complete {
        " (the file was complete)".to_string()
    } else if !report.lost_some {
        " (nothing lost: the file ended at a record boundary or the damage is after the data)".to_string()
    } else {
        format!(
            "; lost {} in {} damaged stretch{}",
            report.messages_lost.map_or("an unknown number of messages".to_string(), |n| format!("{n} messages")),
            report.damage.len(),
            if report.damage.len() == 1 { "" } else { "es" }
        )
    };
    text.push('\n');
    for d in report.damage.iter().filter(|d| d.messages_lost != Some(0)) {
        text += &format!("  damaged: {d}\n");
    }
    io::print(&text)?;
    Ok(ExitCode::from(report.exit_code()))
}

/// `kokone plot`: the recording's pictures into a folder.
pub fn plot(file: &Path, out_dir: &Path, files: Files) -> anyhow::Result<ExitCode> {
    let mut files = files.and_reading(file);
    let rec = io::read_recording(file)?;
    let pictures = kokone_plot::plots(&rec).with_context(|| format!("cannot draw {}", file.display()))?;
    std::fs::create_dir_all(out_dir).with_context(|| format!("cannot create folder {}", out_dir.display()))?;
    let mut written = Vec::new();
    for (name, svg) in &pictures {
        let path = out_dir.join(name);
        let out = files.output(&path, Written::AtTheEnd)?;
        std::fs::write(out.write_path(), svg).with_context(|| format!("cannot write {}", path.display()))?;
        out.commit()?;
        written.push(path.display().to_string());
    }
    io::print_lines(written.into_iter())?;
    Ok(ExitCode::SUCCESS)
}

/// `kokone export rerun`: the recording as a rerun `.rrd`.
pub fn export_rerun(input: &Path, output: &Path, files: Files) -> anyhow::Result<ExitCode> {
    let mut files = files.and_reading(input);
    let out = files.output(output, Written::AtTheEnd)?;
    crate::export::rerun_file(input, out)?;
    Ok(ExitCode::SUCCESS)
}
