//! `kokone walk`, `kokone run` and `kokone inspect`: recorded sessions.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kokone_ga::GenerationReport;
use kokone_gait::{PlannedPose, TargetsFile, WalkParams};
use kokone_log::Topic;
use kokone_log::messages::PlanParams;
use kokone_model::Robot;
use kokone_pipeline::{Control, GivenIk, PipelineError, SessionConfig, Solver, Summary};
use kokone_ssc32::emulator::PtyEmulator;
use kokone_ssc32::transport::FlowControl;
use kokone_ssc32::{Calibration, EmulatedPort, MockPort, Port as _, SerialPort, SpeedPolicy, Transport};
use serde::Serialize;

use crate::kinematics::{GaArgs, SolverArg, print_json, warn};
use crate::ssc32_cmd::FlowArg;

/// Where a session's commands go.
#[derive(Debug, Clone, Args)]
pub struct TargetArgs {
    /// Serial device of a real SSC-32 (115200 baud, 8N1); the session runs in real time.
    #[arg(long, value_name = "PATH", conflicts_with_all = ["pty_emulator", "no_port"])]
    port: Option<String>,
    /// Run the SSC-32 emulator on a pseudo-terminal in real time and drive it through the
    /// serial code (instead of the default in-memory emulator on a virtual clock).
    #[arg(long, conflicts_with = "no_port")]
    pty_emulator: bool,
    /// Send nothing: plan, solve and encode only.
    #[arg(long)]
    no_port: bool,
    /// Send to an in-memory mock port that records the bytes and answers `Q` with `.`.
    #[arg(long, conflicts_with_all = ["port", "pty_emulator", "no_port"])]
    mock: bool,
    /// Serial flow control (with --port or --pty-emulator).
    #[arg(long, value_enum, default_value = "none")]
    flow_control: FlowArg,
}

/// Options every recorded session shares.
#[derive(Debug, Clone, Args)]
pub struct SessionArgs {
    /// IK solver.
    #[arg(long, value_enum, default_value = "ga")]
    solver: SolverArg,
    #[command(flatten)]
    ga: GaArgs,
    /// Send frames whose GA solve did not converge (by default such a pose stops the session
    /// before anything is sent for it).
    #[arg(long)]
    send_unconverged: bool,
    /// Lengthen a move that would need a servo faster than its rating, instead of refusing it.
    #[arg(long)]
    stretch_time: bool,
    /// Smallest accepted static-stability margin, millimetres.
    #[arg(long, default_value_t = 2.0, allow_hyphen_values = true)]
    min_margin_mm: f64,
    /// The recording to write (default: kokone-<UTC time>.mcap in the current folder).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Also export the recording to this rerun .rrd file.
    #[arg(long, value_name = "FILE")]
    rrd: Option<PathBuf>,
    #[command(flatten)]
    target: TargetArgs,
}

/// Plans the thesis' static walk, solves, encodes and sends it, recording everything.
///
/// Defaults: 2 cycles, step 2 cm, foot lift 1 cm, the hip 1 cm below standing, sway chosen so
/// that the centre of mass sits over the support foot, 0.8 s per pose, the GA with seed 1, the
/// built-in SSC-32 emulator on a virtual clock (the recording is then deterministic), output
/// kokone-<UTC time>.mcap.
#[derive(Debug, Args)]
pub struct WalkArgs {
    /// Walk cycles (8 poses each, after 4 initialisation poses).
    #[arg(long, default_value_t = 2)]
    cycles: u32,
    /// Step length, metres.
    #[arg(long, default_value_t = 0.02)]
    step_length_m: f64,
    /// Foot lift, metres.
    #[arg(long, default_value_t = 0.01)]
    foot_lift_m: f64,
    /// Hip height while walking, metres (default: 1 cm below the standing height).
    #[arg(long)]
    hip_height_m: Option<f64>,
    /// Sideways hip sway over the support foot, metres (default: automatic, CoM over the sole).
    #[arg(long)]
    lateral_sway_m: Option<f64>,
    /// Duration of each pose, seconds.
    #[arg(long, default_value_t = 0.8)]
    pose_duration_s: f64,
    #[command(flatten)]
    session: SessionArgs,
}

/// Runs a scripted motion: keyframes of hip and feet (schemas/targets.schema.json).
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The targets file.
    #[arg(long, value_name = "FILE")]
    targets: PathBuf,
    /// Accept keyframes that are not statically stable (the robot is held).
    #[arg(long)]
    allow_unstable: bool,
    #[command(flatten)]
    session: SessionArgs,
}

pub fn walk(robot: &Robot, calibration: &Calibration, args: &WalkArgs) -> anyhow::Result<ExitCode> {
    let s = &args.session;
    let params = WalkParams {
        step_length_m: args.step_length_m,
        foot_lift_m: args.foot_lift_m,
        hip_height_m: args.hip_height_m,
        lateral_sway_m: args.lateral_sway_m,
        pose_duration_s: args.pose_duration_s,
        cycles: args.cycles,
        min_margin_m: s.min_margin_mm / 1000.0,
    };
    let plan = kokone_gait::plan_walk(robot, &params).context("the walk cannot be planned")?;
    let plan_params = PlanParams {
        source: "walk".into(),
        walk: Some(serde_json::to_value(params)?),
        targets_name: None,
        targets: None,
        keyframes: None,
        poses: plan.len() as u32,
        solver: String::new(),
        ga: None,
        min_margin_m: params.min_margin_m,
        port: String::new(),
        send_unconverged: s.send_unconverged,
    };
    session(robot, calibration, &plan, plan_params, &s.setup())
}

pub fn run(robot: &Robot, calibration: &Calibration, args: &RunArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.targets)
        .with_context(|| format!("cannot read targets file {}", args.targets.display()))?;
    let file = TargetsFile::from_json_str(&text)
        .with_context(|| format!("{} is not a valid targets file", args.targets.display()))?;
    let min_margin_m = if args.allow_unstable { f64::NEG_INFINITY } else { args.session.min_margin_mm / 1000.0 };
    let plan = kokone_gait::plan_keyframes(robot, &file, min_margin_m)
        .with_context(|| format!("{} cannot be run", args.targets.display()))?;
    let plan_params = PlanParams {
        source: "targets".into(),
        walk: None,
        targets_name: Some(file.name.clone()),
        targets: Some(serde_json::to_value(&file)?),
        keyframes: Some(file.keyframes.len() as u32),
        poses: plan.len() as u32,
        solver: String::new(),
        ga: None,
        min_margin_m: if min_margin_m.is_finite() { min_margin_m } else { -1.0e9 },
        port: String::new(),
        send_unconverged: args.session.send_unconverged,
    };
    session(robot, calibration, &plan, plan_params, &args.session.setup())
}

/// Stops on Ctrl-C; shows the GA's progress.
struct CliControl {
    stop: Arc<AtomicBool>,
    bar: ProgressBar,
}

impl Control for CliControl {
    fn should_stop(&mut self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    fn generation(&mut self, r: &GenerationReport) {
        if r.generation.is_multiple_of(200) {
            self.bar.set_message(format!(
                "GA pose {} {} leg, restart {}, best {:.6}",
                r.pose_index, r.leg, r.restart, r.best_fitness
            ));
        }
    }

    fn pose_done(&mut self, _pose: &PlannedPose) {
        self.bar.inc(1);
    }
}

/// Where a session's bytes go; the emulator (if any) lives as long as the session.
pub enum Target {
    Emulated(Box<Transport<EmulatedPort>>),
    Mock(Box<Transport<MockPort>>),
    Serial(Box<Transport<SerialPort>>, Option<Box<PtyEmulator>>),
    None,
}

/// Everything a recorded session needs besides its plan.
pub struct Setup<'a> {
    pub solver: Solver,
    /// Also export to this .rrd file.
    pub rrd: Option<PathBuf>,
    pub seed: u64,
    pub send_unconverged: bool,
    pub stretch_time: bool,
    pub out: Option<PathBuf>,
    pub target: &'a TargetArgs,
    pub progress: bool,
    /// The recorded IK stage, when only the stages after it are re-run.
    pub given: Option<&'a [GivenIk]>,
}

impl SessionArgs {
    fn setup(&self) -> Setup<'_> {
        Setup {
            solver: match self.solver {
                SolverArg::Analytic => Solver::Analytic,
                SolverArg::Ga => Solver::Ga(self.ga.options()),
            },
            seed: self.ga.seed,
            rrd: self.rrd.clone(),
            send_unconverged: self.send_unconverged,
            stretch_time: self.stretch_time,
            out: self.out.clone(),
            target: &self.target,
            progress: self.ga.progress,
            given: None,
        }
    }
}

/// Opens where a session's bytes go.
pub fn open_target(t: &TargetArgs) -> anyhow::Result<Target> {
    let flow = FlowControl::from(t.flow_control);
    Ok(if t.no_port {
        Target::None
    } else if t.mock {
        Target::Mock(Box::new(Transport::new(MockPort::idle_board())))
    } else if let Some(path) = &t.port {
        Target::Serial(Box::new(Transport::new(SerialPort::open(path, flow)?)), None)
    } else if t.pty_emulator {
        let emulator = PtyEmulator::start().context("cannot start the SSC-32 emulator")?;
        let port = SerialPort::open(emulator.path(), flow)
            .with_context(|| format!("cannot open the emulator's pty {}", emulator.path()))?;
        Target::Serial(Box::new(Transport::new(port)), Some(Box::new(emulator)))
    } else {
        Target::Emulated(Box::new(Transport::new(EmulatedPort::new())))
    })
}

pub fn session(
    robot: &Robot,
    calibration: &Calibration,
    plan: &[PlannedPose],
    mut params: PlanParams,
    s: &Setup<'_>,
) -> anyhow::Result<ExitCode> {
    let solver = s.solver;
    params.solver = solver.name().into();
    params.ga = match &solver {
        Solver::Ga(o) => Some(serde_json::to_value(o)?),
        Solver::Analytic => None,
    };
    let mut target = open_target(s.target)?;
    params.port = match &target {
        Target::Emulated(_) => "emulator (virtual clock)".into(),
        Target::Serial(t, Some(_)) => format!("emulator on {}", t.port().name()),
        Target::Serial(t, None) => t.port().name().to_string(),
        Target::Mock(_) => "mock".into(),
        Target::None => "none".into(),
    };
    // Offline (virtual clock) recordings start at t = 0 so that they are reproducible; real-time
    // ones carry the wall clock.
    let base_time_ns = match &target {
        Target::Emulated(_) | Target::Mock(_) | Target::None => 0,
        Target::Serial(..) => crate::recording_file::wall_clock_ns(),
    };
    let config = SessionConfig {
        solver,
        send_unconverged: s.send_unconverged,
        speed_policy: if s.stretch_time { SpeedPolicy::StretchTime } else { SpeedPolicy::Refuse },
        base_time_ns,
        ..SessionConfig::default()
    };
    let out = s.out.clone().unwrap_or_else(|| crate::recording_file::stamped_path(None, "kokone"));
    let mut recorder = crate::recording_file::create(
        &out,
        BTreeMap::from([
            ("robot".to_string(), robot.description().name.clone()),
            ("solver".to_string(), params.solver.clone()),
            ("seed".to_string(), s.seed.to_string()),
            ("port".to_string(), params.port.clone()),
            ("parameters".to_string(), serde_json::to_string(&params)?),
        ]),
    )?;
    kokone_pipeline::record_header(&mut recorder, robot, calibration, &params, base_time_ns)?;
    recorder.attach("robot.urdf", "application/xml", base_time_ns, kokone_model::urdf::urdf(robot).as_bytes())?;
    recorder.flush()?;

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("cannot install the Ctrl-C handler")?;
    }
    let show = s.progress || std::io::stderr().is_terminal();
    let bar = if show { ProgressBar::new(plan.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} poses {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut control = CliControl { stop, bar };
    let result = match &mut target {
        Target::Emulated(t) => {
            kokone_pipeline::run(robot, calibration, plan, s.given, &config, &mut recorder, Some(t), &mut control)
        }
        Target::Serial(t, _) => {
            kokone_pipeline::run(robot, calibration, plan, s.given, &config, &mut recorder, Some(t), &mut control)
        }
        Target::Mock(t) => {
            kokone_pipeline::run(robot, calibration, plan, s.given, &config, &mut recorder, Some(t), &mut control)
        }
        Target::None => kokone_pipeline::run::<_, EmulatedPort>(
            robot,
            calibration,
            plan,
            s.given,
            &config,
            &mut recorder,
            None,
            &mut control,
        ),
    };
    control.bar.finish_and_clear();
    let counts = recorder.counts().clone();
    recorder.finish().with_context(|| format!("cannot finish {}", out.display()))?;
    if let Some(rrd) = &s.rrd {
        crate::replay_cmd::export_rerun(&out, rrd)?;
    }
    match result {
        Ok(summary) => {
            print_summary(&out, plan, &summary, &counts);
            Ok(ExitCode::SUCCESS)
        }
        Err(PipelineError::Interrupted { pose }) => {
            warn(&format!("interrupted at pose {pose}; {} holds everything recorded before", out.display()));
            Ok(ExitCode::from(130))
        }
        Err(e) => Err(anyhow::Error::new(e)
            .context(format!("the session stopped; {} holds everything recorded before", out.display()))),
    }
}

fn print_summary(out: &Path, plan: &[PlannedPose], summary: &Summary, counts: &BTreeMap<Topic, u64>) {
    let singles = plan.iter().filter(|p| p.support != kokone_gait::Support::Double).count();
    let mut text = format!(
        "recorded {}\nposes: {} ({} in single support), {:.1} s\nstability margin: min {:.1} mm\n",
        out.display(),
        summary.poses_done,
        singles,
        summary.duration_s,
        summary.min_margin_m * 1000.0
    );
    if summary.ga_solves > 0 {
        text += &format!(
            "GA: {}/{} solves converged, {} generations in all, worst foot error {:.3} mm\n",
            summary.ga_converged,
            summary.ga_solves,
            summary.ga_generations,
            summary.worst_position_error_m * 1000.0
        );
    } else {
        text += &format!("closed-form IK: worst foot error {:.2e} m\n", summary.worst_position_error_m);
    }
    text += &format!(
        "SSC-32: {} frames, {} bytes sent, {} received\n",
        summary.frames_sent, summary.tx_bytes, summary.rx_bytes
    );
    let total: u64 = counts.values().sum();
    text += &format!("messages: {total} on {} channels\n", counts.len());
    #[allow(clippy::print_stdout, reason = "the command's summary")]
    {
        print!("{text}");
    }
}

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
    damage: Option<String>,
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
    let bytes = std::fs::read(&args.file).with_context(|| format!("cannot read {}", args.file.display()))?;
    let rec =
        kokone_log::read(&bytes).with_context(|| format!("{} is not a readable recording", args.file.display()))?;
    let channels = rec
        .channels
        .values()
        .map(|(topic, schema, encoding)| ChannelOut {
            topic: topic.clone(),
            schema: schema.clone(),
            encoding: encoding.clone(),
            messages: rec.messages.iter().filter(|m| &m.topic == topic).count(),
        })
        .collect();
    let out = InspectOut {
        file: args.file.display().to_string(),
        complete: rec.complete,
        damage: rec.damage.clone(),
        messages: rec.messages.len(),
        start_ns: rec.messages.iter().map(|m| m.log_time_ns).min(),
        end_ns: rec.messages.iter().map(|m| m.log_time_ns).max(),
        channels,
        metadata: rec.metadata.clone(),
        attachments: rec
            .attachments
            .iter()
            .map(|a| format!("{} ({}, {} bytes)", a.name, a.media_type, a.data.len()))
            .collect(),
    };
    if !rec.complete {
        warn(&format!(
            "{} is incomplete ({}); the {} complete messages before the damage are shown",
            args.file.display(),
            rec.damage.as_deref().unwrap_or("no footer"),
            rec.messages.len()
        ));
    }
    if args.json {
        return print_json(&out);
    }
    let mut text =
        format!("{}: {} messages, {}\n", out.file, out.messages, if out.complete { "complete" } else { "INCOMPLETE" });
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
    #[allow(clippy::print_stdout, reason = "the command's output")]
    {
        print!("{text}");
    }
    Ok(ExitCode::SUCCESS)
}
