//! `kokone replay`: re-send a recording's frames, or re-run its stages from a recorded one.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, ValueEnum};
use kokone_log::Recording;
use kokone_log::messages::Ssc32Command;
use kokone_model::Robot;
use kokone_pipeline::replay::{self, ReplayOptions, Schedule, Scheduled, SolverChoice, Stage};
use kokone_pipeline::{Header, PlanParams, Session, SessionConfig};
use kokone_ssc32::{Calibration, PortSpec};

use crate::args::{LiveArgs, OutArgs, PortArgs, SendArgs, SolverArg, SolverArgs};
use crate::control::CliControl;
use crate::io::{self, Files, Written};
use crate::recording_file;
use crate::session::{self, Origin, Setup};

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
/// Every frame is checked first against the current calibration (channels, pulse limits, the
/// servos' rated speed); a recording made with another robot description or calibration is
/// refused unless --force. With a terminal on stdin, as `ros2 bag play`: space pauses and
/// resumes, → sends the next frame while paused, ↑/↓ make the replay 10% faster/slower (the
/// frames keep their move times; speed changes are on /log), q stops.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording.
    file: PathBuf,
    /// Re-run the stages from this one on instead of re-sending the recorded frames (on the
    /// plan's own schedule: --rate, --loop, --start and --end do not apply).
    #[arg(long, value_enum)]
    from: Option<StageArg>,
    /// Speed factor of the recorded timing (2: twice as fast).
    #[arg(long, default_value_t = 1.0, conflicts_with = "from")]
    rate: f64,
    /// Replay the frames N times.
    #[arg(long = "loop", value_name = "N", default_value_t = 1, conflicts_with = "from")]
    loops: u32,
    /// Skip frames recorded before this many seconds (from the first frame).
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0, conflicts_with = "from")]
    start: f64,
    /// Skip frames recorded after this many seconds.
    #[arg(long, value_name = "SECONDS", conflicts_with = "from")]
    end: Option<f64>,
    /// Print what would be sent; open no port, send nothing, write nothing.
    #[arg(long)]
    dry_run: bool,
    /// Start paused (space starts it, → sends one frame at a time); needs a terminal.
    #[arg(long, conflicts_with_all = ["from", "dry_run"])]
    start_paused: bool,
    /// Replay a recording made with another robot description or calibration.
    #[arg(long)]
    force: bool,
    /// With --from: the solver of the re-run (the GA's flags on top of the recording's).
    #[command(flatten)]
    solver: SolverArgs,
    /// With --from: what the re-run may send.
    #[command(flatten)]
    send: SendArgs,
    #[command(flatten)]
    out: OutArgs,
    #[command(flatten)]
    port: PortArgs,
    #[command(flatten)]
    live: LiveArgs,
}

pub fn replay(robot: &Robot, calibration: &Calibration, args: &ReplayArgs, files: Files) -> anyhow::Result<ExitCode> {
    let num = kokone_model::Num;
    if !(args.rate.is_finite() && args.rate > 0.0) {
        anyhow::bail!("--rate {} must be a positive number", num(args.rate));
    }
    if args.loops == 0 {
        anyhow::bail!("--loop must be at least 1");
    }
    let end = args.end.unwrap_or(f64::INFINITY);
    if !(args.start.is_finite() && args.start >= 0.0 && args.start < end) {
        anyhow::bail!("--start {} must be at least 0 and before --end {}", num(args.start), num(end));
    }
    if args.from.is_none() && (args.solver.any_given() || args.send.send_unconverged || args.send.stretch_time) {
        anyhow::bail!(
            "--solver, --seed, --population, --max-generations, --max-restarts, --send-unconverged and --stretch-time apply to re-runs: add --from plan|ik|encode"
        );
    }
    let files = files.and_reading(&args.file);
    // Reading warns of damage before anything is sent.
    let rec = io::read_recording(&args.file)?;
    if !args.force {
        replay::check_setup(&rec, robot, calibration)
            .with_context(|| format!("{} is not replayed", args.file.display()))?;
    }
    let damaged = rec.problem();
    let code = match args.from {
        Some(stage) => rerun_stages(robot, calibration, &rec, stage, args, files)?,
        None => resend(robot, calibration, &rec, args, files)?,
    };
    if let Some(problem) = damaged {
        anyhow::bail!(
            "{} is truncated or damaged ({problem}): replay stopped at its last complete message; `kokone recover` makes a clean copy",
            args.file.display()
        );
    }
    Ok(code)
}

fn frame_line(s: &Scheduled<'_>) -> String {
    format!("{:10.4} s  loop {}  pose {:3}  {}", s.due_s, s.pass, s.frame.pose_index, s.frame.command.ascii.trim_end())
}

fn resend(
    robot: &Robot,
    calibration: &Calibration,
    rec: &Recording,
    args: &ReplayArgs,
    mut files: Files,
) -> anyhow::Result<ExitCode> {
    let frames = replay::frames(rec)?;
    let options = ReplayOptions {
        rate: args.rate,
        loops: args.loops,
        start_s: args.start,
        end_s: args.end.unwrap_or(f64::INFINITY),
    };
    let schedule = Schedule::new(&frames, &options);
    if schedule.is_empty() {
        anyhow::bail!("no frame of {} lies between --start {} and --end", args.file.display(), args.start);
    }
    schedule.check(calibration).with_context(|| format!("{} is not replayed", args.file.display()))?;
    if args.start_paused && !std::io::IsTerminal::is_terminal(&std::io::stdin()) {
        anyhow::bail!("--start-paused needs a terminal on stdin (its keys resume the replay); nothing was sent");
    }
    if args.dry_run {
        io::print_lines(schedule.iter().map(|s| frame_line(&s)))?;
        io::print(&format!("dry run: {} frames would be sent; nothing was sent\n", schedule.len()))?;
        return Ok(ExitCode::SUCCESS);
    }
    let choice = args
        .port
        .choice(PortSpec::Emulator)?
        .context("--no-port sends nothing and replay has nothing else to do: use --dry-run to see the frames")?;
    let out_path = args.out.out.clone().unwrap_or_else(|| recording_file::derived_path(&args.file, "replay"));
    let out = files.output(&out_path, Written::AsItRuns)?;
    let transport = choice.open(robot, calibration)?;
    let base = recording_file::base_time_ns(Some(transport.port().as_ref()));
    let metadata =
        recording_file::metadata(BTreeMap::from([("replay_of".to_string(), args.file.display().to_string())]));
    let live = session::start_live(robot, &args.live)?;
    let config = SessionConfig { base_time_ns: base, live: live.tap(), ..SessionConfig::default() };
    let file = std::io::BufWriter::new(out.create("recording")?);
    let mut session = Session::start(robot, calibration, config, Header::Replay(rec), file, &metadata, Some(transport))
        .with_context(|| format!("cannot write {}", out_path.display()))?;
    let mut control = CliControl::with_keys(schedule.len(), "frames", args.solver.progress, true, args.start_paused)?;
    let result = session.replay(&schedule, &mut control);
    drop(control);
    session::end_live(&mut session, live)?;
    let (_, transport) = session.finish().with_context(|| format!("cannot finish {}", out_path.display()))?;
    out.commit()?;
    let file = args.file.display();
    let port = transport.as_ref().map(|t| t.port().as_ref());
    let code = session::ended(result, &out_path, |j| {
        io::print(&format!("replayed {} frames of {file} into {}\n{j}\n", j.frames, out_path.display()))?;
        if let Some(report) = port.and_then(|p| p.report()) {
            io::print(&format!("{report}\n"))?;
        }
        Ok(())
    })?;
    Ok(session::sim_outcome(port, &out_path).unwrap_or(code))
}

/// `--from plan|ik|encode`: the stages from the chosen one, with today's code and options.
fn rerun_stages(
    robot: &Robot,
    calibration: &Calibration,
    rec: &Recording,
    stage: StageArg,
    args: &ReplayArgs,
    files: Files,
) -> anyhow::Result<ExitCode> {
    let stage = match stage {
        StageArg::Plan => Stage::Plan,
        StageArg::Ik => Stage::Ik,
        StageArg::Encode => Stage::Encode,
    };
    let choice = SolverChoice {
        analytic: args.solver.solver.map(|s| s == SolverArg::Analytic),
        seed: args.solver.seed,
        population: args.solver.population,
        max_generations: args.solver.max_generations,
        max_restarts: args.solver.max_restarts,
        faithful: args.solver.faithful,
    };
    let rerun = replay::rerun_from(robot, rec, stage, choice)
        .with_context(|| format!("{} cannot be re-run", args.file.display()))?;
    let setup = Setup {
        solver: rerun.solver,
        rrd: None,
        seed: rerun.seed,
        send: args.send.clone(),
        out: Some(args.out.out.clone().unwrap_or_else(|| recording_file::derived_path(&args.file, "rerun"))),
        port: if args.dry_run { None } else { args.port.choice(PortSpec::Emulator)? },
        progress: args.solver.progress,
        given: rerun.given.as_deref(),
        dynamic: rerun.dynamic.as_ref(),
        live: args.live.clone(),
    };
    if args.dry_run {
        return dry_rerun(robot, calibration, &rerun.plan, &rerun.params, &setup);
    }
    session::session(robot, calibration, &rerun.plan, Origin::Recorded(Box::new(rerun.params.clone())), &setup, files)
}

/// A dry re-run: the stages run into memory, with no port; their frames are printed.
fn dry_rerun(
    robot: &Robot,
    calibration: &Calibration,
    plan: &[kokone_gait::PlannedPose],
    params: &PlanParams,
    setup: &Setup<'_>,
) -> anyhow::Result<ExitCode> {
    let kokone_pipeline::DryRun { frames, result } = kokone_pipeline::dry_run(
        robot,
        calibration,
        SessionConfig { ease_steps: setup.ease_steps(Some(params.ease_steps)), ..setup.config(0) },
        params,
        plan,
        setup.given,
    )?;
    let line = |(t, c): &(f64, Ssc32Command)| format!("{t:10.4} s  pose {:3}  {}", c.pose_index, c.ascii.trim_end());
    io::print_lines(frames.iter().map(line))?;
    result.context("the re-run stopped; nothing was sent or written")?;
    io::print(&format!("dry run: {} frames would be sent; nothing was sent or written\n", frames.len()))?;
    Ok(ExitCode::SUCCESS)
}
