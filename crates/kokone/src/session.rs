//! `kokone walk`, `kokone run` and `kokone inspect`: recorded sessions.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use kokone_gait::{PlannedPose, TargetsFile, WalkParams};
use kokone_log::Topic;
use kokone_log::messages::PlanParams;
use kokone_model::Robot;
use kokone_pipeline::{GivenIk, Header, PipelineError, Session, SessionConfig, Solver, Summary};
use kokone_ssc32::{Calibration, MotionGuard, Port as _, PortSpec, SpeedPolicy};

use crate::args::PortArgs;
use crate::control::CliControl;
use crate::io::{self, Files, Written};
use crate::kinematics::{GaArgs, SolverArg};
use crate::recording_file;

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
    port: PortArgs,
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

pub fn walk(robot: &Robot, calibration: &Calibration, args: &WalkArgs, files: Files) -> anyhow::Result<ExitCode> {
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
    session(robot, calibration, &plan, plan_params, &s.setup(), files)
}

pub fn run(robot: &Robot, calibration: &Calibration, args: &RunArgs, files: Files) -> anyhow::Result<ExitCode> {
    let files = files.and_reading(&args.targets);
    let text = io::read_text(&args.targets, "targets file")?;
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
    session(robot, calibration, &plan, plan_params, &args.session.setup(), files)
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
    /// Where the bytes go; `None`: nowhere.
    pub port: Option<PortSpec>,
    pub progress: bool,
    /// The recorded IK stage, when only the stages after it are re-run.
    pub given: Option<&'a [GivenIk]>,
}

impl Setup<'_> {
    /// The pipeline's configuration, for a session whose log times start at `base_time_ns`.
    pub fn config(&self, base_time_ns: u64) -> SessionConfig {
        SessionConfig {
            solver: self.solver,
            send_unconverged: self.send_unconverged,
            speed_policy: if self.stretch_time { SpeedPolicy::StretchTime } else { SpeedPolicy::Refuse },
            base_time_ns,
            ..SessionConfig::default()
        }
    }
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
            port: self.port.spec(PortSpec::Emulator),
            progress: self.ga.progress,
            given: None,
        }
    }
}

/// Records a session: checks the outputs, opens the port, writes the header, runs the plan,
/// finishes the file (also after Ctrl-C, SIGTERM or a port error) and exports it if asked.
pub fn session(
    robot: &Robot,
    calibration: &Calibration,
    plan: &[PlannedPose],
    mut params: PlanParams,
    s: &Setup<'_>,
    mut files: Files,
) -> anyhow::Result<ExitCode> {
    let solver = s.solver;
    params.solver = solver.name().into();
    params.ga = match &solver {
        Solver::Ga(o) => Some(serde_json::to_value(o)?),
        Solver::Analytic => None,
    };
    // Outputs first: nothing is opened or sent for a command that would overwrite its input.
    let out_path = s.out.clone().unwrap_or_else(|| recording_file::stamped_path(None, "kokone"));
    let out = files.output(&out_path, Written::AsItRuns)?;
    let rrd = s.rrd.as_deref().map(|p| files.output(p, Written::AtTheEnd)).transpose()?;
    let transport = match &s.port {
        Some(spec) => Some(kokone_ssc32::open(spec, MotionGuard::new(calibration))?),
        None => None,
    };
    params.port = match (&s.port, &transport) {
        (Some(spec @ (PortSpec::Emulator | PortSpec::Mock)), _) => spec.describe(),
        (_, Some(t)) => t.port().name().to_string(),
        _ => "none".into(),
    };
    // Offline (virtual clock) recordings start at t = 0 so that they are reproducible; real-time
    // ones carry the wall clock.
    let real_time = transport.as_ref().is_some_and(|t| t.port().is_real_time());
    let base_time_ns = if real_time { recording_file::wall_clock_ns() } else { 0 };
    let config = s.config(base_time_ns);
    let metadata = recording_file::metadata(BTreeMap::from([
        ("robot".to_string(), robot.description().name.clone()),
        ("solver".to_string(), params.solver.clone()),
        ("seed".to_string(), s.seed.to_string()),
        ("port".to_string(), params.port.clone()),
        ("parameters".to_string(), serde_json::to_string(&params)?),
    ]));
    let file = std::io::BufWriter::new(out.create("recording")?);
    let mut session = Session::start(robot, calibration, config, Header::Session(&params), file, &metadata, transport)
        .with_context(|| format!("cannot write {}", out_path.display()))?;
    let mut control = CliControl::new(plan.len() as u64, "poses", s.progress, false)?;
    let result = session.run(plan, s.given, &mut control);
    drop(control);
    let counts = session.counts().clone();
    session.finish().with_context(|| format!("cannot finish {}", out_path.display()))?;
    out.commit()?;
    if let Some(rrd) = rrd {
        crate::export::rerun_file(&out_path, rrd)?;
    }
    match result {
        Ok(summary) => {
            print_summary(&out_path, plan, &summary, &counts)?;
            Ok(ExitCode::SUCCESS)
        }
        Err(PipelineError::Interrupted { pose }) => {
            io::warn(&format!("interrupted at pose {pose}; {} holds everything recorded before", out_path.display()));
            Ok(ExitCode::from(130))
        }
        Err(e) => Err(anyhow::Error::new(e)
            .context(format!("the session stopped; {} holds everything recorded before", out_path.display()))),
    }
}

fn print_summary(
    out: &Path,
    plan: &[PlannedPose],
    summary: &Summary,
    counts: &BTreeMap<Topic, u64>,
) -> anyhow::Result<()> {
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
    text += &format!("messages: {total} on {} of the {} channels declared\n", counts.len(), Topic::ALL.len());
    io::print(&text)
}
