//! `kokone replay`, `kokone diff`, `kokone recover`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use clap::{Args, ValueEnum};
use kokone_ga::GaOptions;
use kokone_gait::{TargetsFile, WalkParams};
use kokone_log::messages::PlanParams;
use kokone_log::{Recording, Topic};
use kokone_model::Robot;
use kokone_pipeline::replay::{self, ReplayOptions};
use kokone_pipeline::{Control, PipelineError, Solver};
use kokone_ssc32::Calibration;

use crate::kinematics::{SolverArg, info, print_json, warn};
use crate::recording_file;
use crate::session::{Setup, Target, TargetArgs, open_target};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StageArg {
    /// Re-plan from `/plan/params`, then solve, encode and send.
    Plan,
    /// Solve `/plan/targets` again, then encode and send.
    Ik,
    /// Encode `/ik/solution` again (with today's calibration), then send.
    Encode,
}

/// Replays a recording: re-sends its SSC-32 frames on their recorded schedule, or re-runs its
/// stages from a recorded one (`--from`), writing a new recording.
///
/// Every frame is parsed and checked against the current calibration first; a recording made
/// with another robot description or calibration is refused unless --force. With a terminal on
/// stdin, space pauses and resumes, q stops.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording.
    file: PathBuf,
    /// Re-run the stages from this one on instead of re-sending the recorded frames.
    #[arg(long, value_enum)]
    from: Option<StageArg>,
    /// Speed factor of the recorded timing (2: twice as fast).
    #[arg(long, default_value_t = 1.0)]
    rate: f64,
    /// Replay the frames N times.
    #[arg(long = "loop", value_name = "N", default_value_t = 1)]
    loops: u32,
    /// Skip frames recorded before this many seconds (from the first frame).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    start: f64,
    /// Skip frames recorded after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    end: Option<f64>,
    /// Print what would be sent; send nothing, write nothing.
    #[arg(long)]
    dry_run: bool,
    /// Replay a recording made with another robot description or calibration.
    #[arg(long)]
    force: bool,
    /// IK solver for --from plan|ik (default: the recording's).
    #[arg(long, value_enum)]
    solver: Option<SolverArg>,
    /// GA seed for --from plan|ik (default: the recording's).
    #[arg(long)]
    seed: Option<u64>,
    /// GA population for --from plan|ik (default: the recording's).
    #[arg(long)]
    population: Option<usize>,
    /// With --from: send frames whose GA solve did not converge.
    #[arg(long)]
    send_unconverged: bool,
    /// With --from: lengthen a move that is faster than the servos, instead of refusing it.
    #[arg(long)]
    stretch_time: bool,
    /// The new recording (default: <input>-replay-<UTC time>.mcap beside the input).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Show progress.
    #[arg(long)]
    progress: bool,
    #[command(flatten)]
    target: TargetArgs,
}

fn read_recording(path: &Path) -> anyhow::Result<Recording> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    kokone_log::read(&bytes).with_context(|| format!("{} is not a readable recording", path.display()))
}

pub fn replay(robot: &Robot, calibration: &Calibration, args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        anyhow::bail!("--rate {} must be a positive number", args.rate);
    }
    if args.loops == 0 {
        anyhow::bail!("--loop must be at least 1");
    }
    let end = args.end.unwrap_or(f64::INFINITY);
    if !(args.start >= 0.0 && args.start < end) {
        anyhow::bail!("--start {} must be at least 0 and before --end {end}", args.start);
    }
    let rec = read_recording(&args.file)?;
    if !args.force {
        replay::check_setup(&rec, robot, calibration)
            .with_context(|| format!("{} is not replayed", args.file.display()))?;
    }
    let truncated = (!rec.complete).then(|| rec.damage.clone().unwrap_or_else(|| "no footer".into()));
    let code = match args.from {
        Some(stage) => rerun(robot, calibration, &rec, stage, args)?,
        None => resend(robot, calibration, &rec, args)?,
    };
    if let Some(damage) = truncated {
        anyhow::bail!(
            "{} is truncated ({damage}): replay stopped at its last complete message; `kokone recover` makes a clean copy",
            args.file.display()
        );
    }
    Ok(code)
}

/// Stops on Ctrl-C or q; space pauses (with a terminal on stdin).
struct Keys {
    stop: Arc<AtomicBool>,
    paused: bool,
    raw: bool,
}

impl Keys {
    fn new() -> anyhow::Result<Keys> {
        let stop = Arc::new(AtomicBool::new(false));
        {
            let stop = Arc::clone(&stop);
            ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
                .context("cannot install the Ctrl-C handler")?;
        }
        let raw = std::io::stdin().is_terminal() && crossterm::terminal::enable_raw_mode().is_ok();
        if raw {
            info("space pauses and resumes, q stops");
        }
        Ok(Keys { stop, paused: false, raw })
    }

    fn poll(&mut self) {
        use crossterm::event::{Event, KeyCode, KeyEventKind, KeyModifiers, poll, read};
        while self.raw && poll(Duration::ZERO).unwrap_or(false) {
            if let Ok(Event::Key(k)) = read()
                && k.kind == KeyEventKind::Press
            {
                match k.code {
                    KeyCode::Char(' ') => self.paused = !self.paused,
                    KeyCode::Char('q') | KeyCode::Esc => self.stop.store(true, Ordering::SeqCst),
                    KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                        self.stop.store(true, Ordering::SeqCst)
                    }
                    _ => {}
                }
            }
        }
    }
}

impl Drop for Keys {
    fn drop(&mut self) {
        if self.raw {
            let _ = crossterm::terminal::disable_raw_mode();
        }
    }
}

impl Control for Keys {
    fn should_stop(&mut self) -> bool {
        self.poll();
        self.stop.load(Ordering::SeqCst)
    }

    fn paused(&mut self) -> bool {
        self.poll();
        self.paused
    }
}

fn resend(robot: &Robot, calibration: &Calibration, rec: &Recording, args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let frames = replay::frames(rec)?;
    replay::check_frames(&frames, calibration).with_context(|| format!("{} is not replayed", args.file.display()))?;
    let options = ReplayOptions {
        rate: args.rate,
        loops: args.loops,
        start_s: args.start,
        end_s: args.end.unwrap_or(f64::INFINITY),
    };
    let scheduled = replay::schedule(&frames, &options);
    if scheduled.is_empty() {
        anyhow::bail!("no frame of {} lies between --start {} and --end", args.file.display(), args.start);
    }
    if args.dry_run {
        let mut text = String::new();
        for (pass, due, f) in &scheduled {
            text += &format!("{due:10.4} s  loop {pass}  pose {:3}  {}\n", f.pose_index, f.command.ascii.trim_end());
        }
        text += &format!("dry run: {} frames would be sent; nothing was sent\n", scheduled.len());
        #[allow(clippy::print_stdout, reason = "the command's output")]
        {
            print!("{text}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let mut target = open_target(&args.target)?;
    let out = args.out.clone().unwrap_or_else(|| recording_file::derived_path(&args.file, "replay"));
    let mut recorder =
        recording_file::create(&out, BTreeMap::from([("replay_of".to_string(), args.file.display().to_string())]))?;
    let base = match &target {
        Target::Serial(..) => recording_file::wall_clock_ns(),
        _ => 0,
    };
    recorder.write(Topic::RobotDescription, base, robot.description())?;
    recorder.write(Topic::Calibration, base, calibration.file())?;
    if let Some(p) = rec.on(Topic::PlanParams).next() {
        recorder.write_raw(Topic::PlanParams, base, &p.data)?;
    }
    let mut keys = Keys::new()?;
    let result = match &mut target {
        Target::Emulated(t) => replay::replay(&scheduled, t.as_mut(), &mut recorder, base, &mut keys),
        Target::Mock(t) => replay::replay(&scheduled, t.as_mut(), &mut recorder, base, &mut keys),
        Target::Serial(t, _) => replay::replay(&scheduled, t.as_mut(), &mut recorder, base, &mut keys),
        Target::None => anyhow::bail!("--no-port sends nothing: use --dry-run to see the frames"),
    };
    drop(keys);
    recorder.finish()?;
    match result {
        Ok(j) => {
            #[allow(clippy::print_stdout, reason = "the command's summary")]
            {
                println!(
                    "replayed {} frames of {} into {}\nsend-time jitter: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
                    j.frames,
                    args.file.display(),
                    out.display(),
                    j.median_s * 1e3,
                    j.p99_s * 1e3,
                    j.max_s * 1e3
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(PipelineError::Interrupted { pose }) => {
            warn(&format!("stopped at pose {pose}; {} holds what was sent", out.display()));
            Ok(ExitCode::from(130))
        }
        Err(e) => {
            Err(anyhow::Error::new(e).context(format!("the replay stopped; {} holds what was sent", out.display())))
        }
    }
}

fn rerun(
    robot: &Robot,
    calibration: &Calibration,
    rec: &Recording,
    stage: StageArg,
    args: &ReplayArgs,
) -> anyhow::Result<ExitCode> {
    let params_msg =
        rec.on(Topic::PlanParams).next().context("the recording has no /plan/params: it cannot be re-run")?;
    let params: PlanParams = params_msg.decode()?;
    // The solver: the recording's, with the flags on top.
    let recorded_ga: Option<GaOptions> =
        params.ga.clone().map(serde_json::from_value).transpose().context("/plan/params has unreadable GA options")?;
    let solver_arg =
        args.solver.unwrap_or(if params.solver == "analytic" { SolverArg::Analytic } else { SolverArg::Ga });
    let solver = match solver_arg {
        SolverArg::Analytic => Solver::Analytic,
        SolverArg::Ga => {
            let mut o = recorded_ga.unwrap_or_default();
            if let Some(s) = args.seed {
                o.seed = s;
            }
            if let Some(n) = args.population {
                o.population_size = n;
            }
            Solver::Ga(o)
        }
    };
    let seed = if let Solver::Ga(o) = &solver { o.seed } else { args.seed.unwrap_or(0) };
    let plan = match stage {
        StageArg::Plan => match params.source.as_str() {
            "walk" => {
                let walk: WalkParams =
                    serde_json::from_value(params.walk.clone().context("/plan/params has no walk parameters")?)?;
                kokone_gait::plan_walk(robot, &walk).context("the recorded walk cannot be planned again")?
            }
            _ => {
                let file: TargetsFile =
                    serde_json::from_value(params.targets.clone().context("/plan/params has no targets file")?)?;
                kokone_gait::plan_keyframes(robot, &file, params.min_margin_m)
                    .context("the recorded keyframes cannot be planned again")?
            }
        },
        StageArg::Ik | StageArg::Encode => replay::plan_from(rec)?,
    };
    let given = match stage {
        StageArg::Encode => Some(replay::ik_from(rec, plan.len())?),
        _ => None,
    };
    let setup = Setup {
        solver,
        rrd: None,
        seed,
        send_unconverged: args.send_unconverged,
        stretch_time: args.stretch_time,
        out: Some(args.out.clone().unwrap_or_else(|| recording_file::derived_path(&args.file, "rerun"))),
        target: &args.target,
        progress: args.progress,
        given: given.as_deref(),
    };
    crate::session::session(robot, calibration, &plan, params, &setup)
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
        anyhow::bail!("--tolerance {} must be a non-negative number", args.tolerance);
    }
    let a = read_recording(&args.a)?;
    let b = read_recording(&args.b)?;
    let report = kokone_log::diff::diff(&a, &b, args.tolerance);
    let code = if report.equal() { ExitCode::SUCCESS } else { ExitCode::from(1) };
    if args.json {
        print_json(&report)?;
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
        if let Some(d) = &c.first {
            text += &format!("    first divergence: message {} at {:?}: {} vs {}\n", d.index, d.path, d.a, d.b);
            text += &format!("      a: {}\n      b: {}\n", shorten(&d.a_message), shorten(&d.b_message));
        }
    }
    #[allow(clippy::print_stdout, reason = "the command's output")]
    {
        print!("{text}");
    }
    Ok(code)
}

fn shorten(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.len() > 240 { format!("{}…", &s[..s.char_indices().nth(240).map_or(s.len(), |(i, _)| i)]) } else { s }
}

/// Salvages every complete message of a truncated or unfinished recording into a valid,
/// indexed file. Exit 0: everything recovered, 3: some lost, 1: nothing recovered.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The broken recording.
    broken: PathBuf,
    /// The new file.
    out: PathBuf,
}

pub fn recover(args: &RecoverArgs) -> anyhow::Result<ExitCode> {
    let rec = read_recording(&args.broken)?;
    let file = File::create(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let (_, report) = kokone_log::recover::recover(&rec, BufWriter::new(file))?;
    let code = report.exit_code();
    #[allow(clippy::print_stdout, reason = "the command's report")]
    {
        println!(
            "{}: recovered {} messages on {} channels, {} metadata, {} attachments into {}{}",
            args.broken.display(),
            report.messages,
            report.channels,
            report.metadata,
            report.attachments,
            args.out.display(),
            match (&report.damage, report.source_complete, report.lost_some) {
                (None, true, _) => " (the file was complete)".to_string(),
                (None, false, _) => " (nothing lost: the file ended at a record boundary)".to_string(),
                (Some(d), _, false) => format!(" (nothing lost: the damage is after the data: {d})"),
                (Some(d), _, true) => format!("; lost everything after the damage: {d}"),
            }
        );
    }
    Ok(ExitCode::from(code))
}

/// `kokone plot`: the recording's pictures into a folder.
pub fn plot(file: &Path, out: &Path) -> anyhow::Result<ExitCode> {
    let rec = read_recording(file)?;
    let pictures = kokone_plot::plots(&rec).with_context(|| format!("cannot draw {}", file.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create folder {}", out.display()))?;
    for (name, svg) in &pictures {
        let path = out.join(name);
        std::fs::write(&path, svg).with_context(|| format!("cannot write {}", path.display()))?;
        #[allow(clippy::print_stdout, reason = "the command's output")]
        {
            println!("{}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `kokone export rerun`: the recording as a rerun `.rrd`.
pub fn export_rerun(input: &Path, output: &Path) -> anyhow::Result<ExitCode> {
    let rec = read_recording(input)?;
    let report = kokone_rerun::export(&rec, output)
        .with_context(|| format!("cannot export {} to {}", input.display(), output.display()))?;
    let total: usize = report.messages.values().sum();
    #[allow(clippy::print_stdout, reason = "the command's output")]
    {
        println!("exported {total} messages of {} into {}", input.display(), output.display());
    }
    Ok(ExitCode::SUCCESS)
}
