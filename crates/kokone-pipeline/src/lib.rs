//! The stages wired together: plan → ik → encode → transport, each writing its channels into
//! the recording.
//!
//! For every pose of a plan, [`run`] records `/plan/targets`; solves both legs (closed form, or
//! the GA with every generation on `/ik/ga/generation`) into `/ik/solution`; records the robot
//! as Foxglove sees it (`/joint_states`, `/tf`, `/scene`); encodes the frame through the
//! calibration into `/ssc32/command`; sends it (when there is a port) and records the bytes
//! that went each way on `/ssc32/tx` and `/ssc32/rx`; waits out the pose on the port's clock,
//! asks the board whether the move is done (`Q`, polled until `.`); and flushes the recording, so that a crash loses at most the pose in progress.
//!
//! Time: a message's log time is `base_time_ns` plus its time in the session. Plan and IK
//! messages carry their pose's scheduled start; transfers carry the port clock. On the emulated
//! port (a virtual clock) and with `base_time_ns = 0`, the same inputs give the same messages.
//!
//! Nothing is sent for a pose unless both legs solved inside their joint ranges, a GA solve
//! converged (unless `send_unconverged`), and the encoder accepted every pulse. A stage that
//! fails stops the session: the failure is recorded on `/log` and returned.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

pub mod replay;
use std::time::Duration;

use kokone_ga::{GaOptions, GenerationReport, Observer};
use kokone_gait::PlannedPose;
use kokone_log::foxglove::{
    self, Color, FrameTransform, FrameTransforms, JointState, JointStates, LinePrimitive, Log, LogLevel, SceneEntity,
    SceneUpdate, SizedPrimitive, TextPrimitive, Time,
};
use kokone_log::messages::{
    CommandServo, GaGeneration, IkSolution, PlanParams, PlanTarget, SerialBytes, Ssc32Command, bytes_as_text,
};
use kokone_log::{LogError, Recorder, Topic};
use kokone_model::frames::{self, PoseJson};
use kokone_model::{LegJoints, ModelError, Robot, Side};
use kokone_ssc32::transport::Direction;
use kokone_ssc32::{Calibration, EncodeOptions, Port, SpeedPolicy, Ssc32Error, Transport};
use nalgebra::{Isometry3, Point3};

/// Which IK solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solver {
    /// The closed form (exact).
    Analytic,
    /// The thesis' GA with these options; each pose and leg gets its own seed, derived from
    /// `options.seed`, the pose index and the leg.
    Ga(GaOptions),
}

impl Solver {
    /// `analytic` or `ga`.
    pub fn name(&self) -> &'static str {
        match self {
            Solver::Analytic => "analytic",
            Solver::Ga(_) => "ga",
        }
    }
}

/// How a session runs.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// The IK solver.
    pub solver: Solver,
    /// Send frames whose GA solve did not converge.
    pub send_unconverged: bool,
    /// What the encoder does with a move faster than the servos.
    pub speed_policy: SpeedPolicy,
    /// Log time of the session's start, ns (0 for deterministic offline recordings).
    pub base_time_ns: u64,
    /// Longest wait on the port before the recording is flushed, so that a crash mid-pose loses
    /// at most this much of the transfers.
    pub flush_interval: Duration,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            solver: Solver::Analytic,
            send_unconverged: false,
            speed_policy: SpeedPolicy::Refuse,
            base_time_ns: 0,
            flush_interval: Duration::from_millis(100),
        }
    }
}

/// Hooks of the caller: stop requests (Ctrl-C) and progress.
pub trait Control {
    /// Polled between and during poses; `true` ends the session after the current step.
    fn should_stop(&mut self) -> bool {
        false
    }
    /// Polled by a replay while it waits; `true` holds it (the schedule resumes where it
    /// paused). Walks do not pause: their poses are a statically stable sequence in time.
    fn paused(&mut self) -> bool {
        false
    }
    /// Every GA generation, for a progress display.
    fn generation(&mut self, _report: &GenerationReport) {}
    /// After every pose.
    fn pose_done(&mut self, _pose: &PlannedPose) {}
    /// After every frame a replay sent.
    fn frame_sent(&mut self) {}
}

/// A recorded IK stage, to re-run only the stages after it (`replay --from encode`).
#[derive(Debug, Clone, PartialEq)]
pub struct GivenIk {
    /// The recorded `/ik/ga/generation` messages of the pose, as JSON bytes.
    pub generations: Vec<Vec<u8>>,
    /// The recorded `/ik/solution` of each leg, right then left.
    pub solutions: [IkSolution; 2],
}

/// A control that never stops and shows nothing.
#[derive(Debug, Default)]
pub struct NoControl;

impl Control for NoControl {}

/// Why a session stopped early.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The recording could not be written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A leg could not reach its pose (closed form).
    #[error("pose {pose}, {leg} leg: {error}")]
    Ik {
        /// Pose index.
        pose: u32,
        /// Leg.
        leg: Side,
        /// Why.
        error: ModelError,
    },
    /// The GA options are invalid.
    #[error("pose {pose}: {error}")]
    Ga {
        /// Pose index.
        pose: u32,
        /// Why.
        error: kokone_ga::GaError,
    },
    /// The GA did not converge and unconverged frames are not sent.
    #[error(
        "pose {pose}, {leg} leg: the GA did not converge (best fitness {fitness:.6} > {target}); nothing was sent for this pose; try another --seed, or --send-unconverged"
    )]
    NotConverged {
        /// Pose index.
        pose: u32,
        /// Leg.
        leg: Side,
        /// Best fitness.
        fitness: f64,
        /// Target fitness.
        target: f64,
    },
    /// The encoder refused the frame (nothing was sent), or the port failed.
    #[error("pose {pose}: {error}")]
    Ssc32 {
        /// Pose index.
        pose: u32,
        /// Why.
        error: Ssc32Error,
    },
    /// The caller asked to stop.
    #[error("stopped at pose {pose} on request")]
    Interrupted {
        /// The pose in progress.
        pose: u32,
    },
}

/// What a session did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Poses completed (recorded, and sent when there is a port).
    pub poses_done: u32,
    /// Smallest stability margin over the completed poses.
    pub min_margin_m: f64,
    /// GA solves (pose × leg) and how many converged.
    pub ga_solves: u32,
    /// Converged GA solves.
    pub ga_converged: u32,
    /// GA generations over all solves.
    pub ga_generations: u64,
    /// Worst foot position error of a solution.
    pub worst_position_error_m: f64,
    /// Frames sent.
    pub frames_sent: u32,
    /// Bytes written to the port.
    pub tx_bytes: u64,
    /// Bytes read from the port.
    pub rx_bytes: u64,
    /// Session time at the end, seconds.
    pub duration_s: f64,
}

/// The per-pose-and-leg GA seed: stable, distinct for every pose and leg.
pub fn ga_seed(base: u64, pose_index: u32, side: Side) -> u64 {
    base.wrapping_mul(1_000_003).wrapping_add(u64::from(pose_index) * 2 + u64::from(side == Side::Left))
}

/// Records the session's fixed channels: robot description, calibration, plan parameters.
pub fn record_header<W: Write + Seek>(
    recorder: &mut Recorder<W>,
    robot: &Robot,
    calibration: &Calibration,
    params: &PlanParams,
    base_time_ns: u64,
) -> Result<(), LogError> {
    recorder.write(Topic::RobotDescription, base_time_ns, robot.description())?;
    recorder.write(Topic::Calibration, base_time_ns, calibration.file())?;
    recorder.write(Topic::PlanParams, base_time_ns, params)?;
    Ok(())
}

/// Writes a `/log` line.
pub fn log_line<W: Write + Seek>(
    recorder: &mut Recorder<W>,
    time_ns: u64,
    level: LogLevel,
    message: &str,
) -> Result<(), LogError> {
    recorder.write(Topic::Log, time_ns, &Log::new(Time::from_nanos(time_ns), level, message))
}

/// Runs a plan. With `transport: None` nothing is sent (plan, IK and encoding are still
/// recorded). With `given`, one entry per pose, the IK stage is not run: its recorded messages
/// are written again and its joints are encoded. The caller writes the header first
/// ([`record_header`]) and finishes the recorder after, whatever this returns.
#[allow(clippy::too_many_arguments, reason = "the stages' inputs, each distinct")]
pub fn run<W: Write + Seek, P: Port>(
    robot: &Robot,
    calibration: &Calibration,
    plan: &[PlannedPose],
    given: Option<&[GivenIk]>,
    config: &SessionConfig,
    recorder: &mut Recorder<W>,
    mut transport: Option<&mut Transport<P>>,
    control: &mut dyn Control,
) -> Result<Summary, PipelineError> {
    let mut summary = Summary { min_margin_m: f64::INFINITY, ..Summary::default() };
    let port_epoch = transport.as_ref().map_or(Duration::ZERO, |t| t.port().now());
    let mut previous: Vec<(String, f64)> = Vec::new();
    let mut reference: [LegJoints; 2] = [robot.leg(Side::Right).neutral(), robot.leg(Side::Left).neutral()];
    let mut start_s = 0.0;
    let ns = |s: f64| config.base_time_ns + (s * 1e9).round() as u64;
    for pose in plan {
        let t = ns(start_s);
        let given_pose = given.and_then(|g| g.get(pose.index as usize));
        let result = run_pose(
            robot,
            calibration,
            pose,
            given_pose,
            config,
            recorder,
            transport.as_deref_mut(),
            control,
            start_s,
            &mut reference,
            &mut previous,
            port_epoch,
            &mut summary,
        );
        if let Err(e) = result {
            let at = transport
                .as_ref()
                .map_or(t, |tr| config.base_time_ns + duration_ns(tr.port().now().saturating_sub(port_epoch)));
            log_line(recorder, at.max(t), LogLevel::Error, &e.to_string())?;
            recorder.flush()?;
            return Err(e);
        }
        summary.poses_done += 1;
        summary.min_margin_m = summary.min_margin_m.min(pose.stability.margin_m);
        start_s += pose.duration_s;
        recorder.flush()?;
        control.pose_done(pose);
    }
    summary.duration_s = start_s;
    if summary.min_margin_m == f64::INFINITY {
        summary.min_margin_m = 0.0;
    }
    log_line(recorder, ns(start_s), LogLevel::Info, &format!("session done: {} poses", summary.poses_done))?;
    Ok(summary)
}

pub(crate) fn duration_ns(d: Duration) -> u64 {
    d.as_nanos().min(u128::from(u64::MAX)) as u64
}

struct GaRecorder<'a, W: Write + Seek> {
    recorder: &'a mut Recorder<W>,
    time_ns: u64,
    control: &'a mut dyn Control,
    error: Option<LogError>,
}

impl<W: Write + Seek> Observer for GaRecorder<'_, W> {
    fn generation(&mut self, r: &GenerationReport) {
        self.control.generation(r);
        if self.error.is_some() {
            return;
        }
        let msg = GaGeneration {
            pose_index: r.pose_index,
            leg: r.leg,
            restart: r.restart,
            generation: r.generation,
            best_fitness: r.best_fitness,
            mean_fitness: r.mean_fitness,
            best_joints_rad: r.best_joints_rad,
        };
        if let Err(e) = self.recorder.write(Topic::GaGeneration, self.time_ns, &msg) {
            self.error = Some(e);
        }
    }
}

#[allow(clippy::too_many_arguments, reason = "private: the state of one session's loop")]
fn run_pose<W: Write + Seek, P: Port>(
    robot: &Robot,
    calibration: &Calibration,
    pose: &PlannedPose,
    given: Option<&GivenIk>,
    config: &SessionConfig,
    recorder: &mut Recorder<W>,
    transport: Option<&mut Transport<P>>,
    control: &mut dyn Control,
    start_s: f64,
    reference: &mut [LegJoints; 2],
    previous: &mut Vec<(String, f64)>,
    port_epoch: Duration,
    summary: &mut Summary,
) -> Result<(), PipelineError> {
    let t = config.base_time_ns + (start_s * 1e9).round() as u64;
    let index = pose.index;
    if control.should_stop() {
        return Err(PipelineError::Interrupted { pose: index });
    }
    recorder.write(Topic::PlanTargets, t, &plan_target(pose, start_s))?;
    // IK, both legs.
    let mut joints: [LegJoints; 2] = *reference;
    for (k, side) in Side::BOTH.into_iter().enumerate() {
        let leg = robot.leg(side);
        let target = pose.hip_from_foot(side);
        if let Some(g) = given
            && k == 0
        {
            for data in &g.generations {
                recorder.write_raw(Topic::GaGeneration, t, data)?;
            }
        }
        let solution = match (&config.solver, given) {
            (_, Some(g)) => {
                let s = g.solutions[k].clone();
                if s.solver == "ga" {
                    summary.ga_solves += 1;
                    summary.ga_converged += u32::from(s.converged);
                    summary.ga_generations += u64::from(s.generations);
                }
                s
            }
            (Solver::Analytic, None) => {
                let q = leg.ik_nearest(&target, &reference[k]).map_err(|error| PipelineError::Ik {
                    pose: index,
                    leg: side,
                    error,
                })?;
                let (dp, dr) = frames::pose_error(&leg.hip_from_foot(&q), &target);
                IkSolution {
                    pose_index: index,
                    leg: side,
                    solver: "analytic".into(),
                    joint_names: leg.joints.iter().map(|j| j.name.clone()).collect(),
                    joints_rad: q,
                    fitness: None,
                    position_error_m: dp,
                    orientation_error_rad: dr,
                    converged: true,
                    generations: 0,
                    restarts: 0,
                }
            }
            (Solver::Ga(options), None) => {
                let options = GaOptions { seed: ga_seed(options.seed, index, side), ..*options };
                let mut observer =
                    GaRecorder { recorder: &mut *recorder, time_ns: t, control: &mut *control, error: None };
                let result = kokone_ga::solve(leg, &target, index, &options, &mut observer)
                    .map_err(|error| PipelineError::Ga { pose: index, error })?;
                if let Some(e) = observer.error {
                    return Err(e.into());
                }
                summary.ga_solves += 1;
                summary.ga_converged += u32::from(result.converged);
                summary.ga_generations += u64::from(result.generations);
                IkSolution {
                    pose_index: index,
                    leg: side,
                    solver: "ga".into(),
                    joint_names: leg.joints.iter().map(|j| j.name.clone()).collect(),
                    joints_rad: result.joints_rad,
                    fitness: Some(result.fitness),
                    position_error_m: result.position_error_m,
                    orientation_error_rad: result.orientation_error_rad,
                    converged: result.converged,
                    generations: result.generations,
                    restarts: result.restarts,
                }
            }
        };
        recorder.write(Topic::IkSolution, t, &solution)?;
        summary.worst_position_error_m = summary.worst_position_error_m.max(solution.position_error_m);
        if !solution.converged && !config.send_unconverged {
            let target_fitness = if let Solver::Ga(o) = &config.solver { o.target_fitness } else { 0.0 };
            return Err(PipelineError::NotConverged {
                pose: index,
                leg: side,
                fitness: solution.fitness.unwrap_or(f64::NAN),
                target: target_fitness,
            });
        }
        joints[k] = solution.joints_rad;
    }
    *reference = joints;
    // What Foxglove shows.
    record_robot(robot, pose, &joints, recorder, t)?;
    // Encode every servo.
    let mut frame: Vec<(&str, f64)> = Vec::with_capacity(22);
    for (k, side) in Side::BOTH.into_iter().enumerate() {
        for (j, &a) in robot.leg(side).joints.iter().zip(&joints[k]) {
            frame.push((j.name.as_str(), a));
        }
    }
    for (name, a) in &pose.other_joints_rad {
        frame.push((name.as_str(), *a));
    }
    let prev: Vec<(&str, f64)> = previous.iter().map(|(n, a)| (n.as_str(), *a)).collect();
    let options = EncodeOptions { speed_policy: config.speed_policy, ..EncodeOptions::timed(pose.duration_s) };
    let encoded = kokone_ssc32::encode(calibration, &frame, &prev, &options)
        .map_err(|error| PipelineError::Ssc32 { pose: index, error })?;
    recorder.write(
        Topic::Ssc32Command,
        t,
        &Ssc32Command {
            pose_index: index,
            time_ms: encoded.time_ms,
            stretched_from_ms: encoded.stretched_from_ms,
            servos: encoded
                .servos
                .iter()
                .map(|s| CommandServo {
                    joint: s.joint.clone(),
                    channel: s.channel,
                    angle_rad: s.angle_rad,
                    pulse_width_us: s.pulse_width_us,
                    speed_us_per_s: s.speed_us_per_s,
                })
                .collect(),
            ascii: String::from_utf8_lossy(&encoded.bytes).into_owned(),
            bytes_len: encoded.bytes.len() as u32,
        },
    )?;
    *previous = frame.iter().map(|(n, a)| (n.to_string(), *a)).collect();
    // Send, then wait out the pose on the port's clock.
    if let Some(tr) = transport {
        let ssc = |error| PipelineError::Ssc32 { pose: index, error };
        // Wait for the pose's start (the previous pose's move time) before sending.
        wait_until(tr, recorder, config, control, port_epoch, Duration::from_secs_f64(start_s), summary, index)?;
        tr.send(&encoded.bytes).map_err(ssc)?;
        summary.frames_sent += 1;
        drain_log(tr, recorder, config, port_epoch, summary)?;
        let end = Duration::from_secs_f64(start_s + pose.duration_s);
        wait_until(tr, recorder, config, control, port_epoch, end, summary, index)?;
        // The move should be done: ask the board (Q) and wait for it if it is not.
        tr.wait_until_idle(Duration::from_millis(20), Duration::from_secs(2)).map_err(ssc)?;
        drain_log(tr, recorder, config, port_epoch, summary)?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments, reason = "private: the state of one session's loop")]
fn wait_until<W: Write + Seek, P: Port>(
    tr: &mut Transport<P>,
    recorder: &mut Recorder<W>,
    config: &SessionConfig,
    control: &mut dyn Control,
    port_epoch: Duration,
    until: Duration,
    summary: &mut Summary,
    index: u32,
) -> Result<(), PipelineError> {
    loop {
        let now = tr.port().now().saturating_sub(port_epoch);
        if now >= until {
            return Ok(());
        }
        if control.should_stop() {
            return Err(PipelineError::Interrupted { pose: index });
        }
        tr.pause((until - now).min(config.flush_interval));
        drain_log(tr, recorder, config, port_epoch, summary)?;
        recorder.flush()?;
    }
}

fn drain_log<W: Write + Seek, P: Port>(
    tr: &mut Transport<P>,
    recorder: &mut Recorder<W>,
    config: &SessionConfig,
    port_epoch: Duration,
    summary: &mut Summary,
) -> Result<(), LogError> {
    let (tx, rx) = record_transfers(tr, recorder, config.base_time_ns, port_epoch)?;
    summary.tx_bytes += tx;
    summary.rx_bytes += rx;
    Ok(())
}

/// Moves the transport's log of transfers into `/ssc32/tx` and `/ssc32/rx`, timed by the port
/// clock since `port_epoch`. Returns the bytes sent and received.
pub(crate) fn record_transfers<W: Write + Seek, P: Port>(
    tr: &mut Transport<P>,
    recorder: &mut Recorder<W>,
    base_time_ns: u64,
    port_epoch: Duration,
) -> Result<(u64, u64), LogError> {
    let port = tr.port().name().to_string();
    let (mut tx, mut rx) = (0, 0);
    for event in tr.take_log() {
        let port_time = event.time.saturating_sub(port_epoch);
        let (topic, direction) = match event.direction {
            Direction::Tx => {
                tx += event.bytes.len() as u64;
                (Topic::Ssc32Tx, "tx")
            }
            Direction::Rx => {
                rx += event.bytes.len() as u64;
                (Topic::Ssc32Rx, "rx")
            }
        };
        recorder.write(
            topic,
            base_time_ns + duration_ns(port_time),
            &SerialBytes {
                port: port.clone(),
                direction: direction.into(),
                port_time_s: port_time.as_secs_f64(),
                text: bytes_as_text(&event.bytes),
                bytes: event.bytes,
            },
        )?;
    }
    Ok((tx, rx))
}

/// The `/plan/targets` message of a pose.
pub fn plan_target(pose: &PlannedPose, start_s: f64) -> PlanTarget {
    let s = &pose.stability;
    PlanTarget {
        pose_index: pose.index,
        phase: pose.phase.clone(),
        support: match pose.support {
            kokone_gait::Support::Double => "double",
            kokone_gait::Support::Left => "left",
            kokone_gait::Support::Right => "right",
        }
        .into(),
        start_time_s: start_s,
        duration_s: pose.duration_s,
        hip: PoseJson::from(&pose.world_from_hip),
        right_foot: PoseJson::from(&pose.world_from_right_foot),
        left_foot: PoseJson::from(&pose.world_from_left_foot),
        other_joints_rad: pose.other_joints_rad.iter().cloned().collect::<BTreeMap<_, _>>(),
        com_world_m: s.com_world_m,
        support_polygon_m: s.support_polygon_m.clone(),
        stability_margin_m: s.margin_m,
    }
}

fn v3(x: f64, y: f64, z: f64) -> foxglove::Vector3 {
    foxglove::Vector3 { x, y, z }
}

fn fox_pose(p: &Isometry3<f64>) -> foxglove::Pose {
    let j = PoseJson::from(p);
    foxglove::Pose {
        position: v3(j.position.x, j.position.y, j.position.z),
        orientation: foxglove::Quaternion {
            x: j.orientation.x,
            y: j.orientation.y,
            z: j.orientation.z,
            w: j.orientation.w,
        },
    }
}

fn transform(time: Time, parent: &str, child: &str, p: &Isometry3<f64>) -> FrameTransform {
    let f = fox_pose(p);
    FrameTransform {
        timestamp: time,
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: f.position,
        rotation: f.orientation,
    }
}

const GREY: Color = Color { r: 0.75, g: 0.75, b: 0.8, a: 1.0 };
const RED: Color = Color { r: 0.9, g: 0.15, b: 0.1, a: 1.0 };
const GREEN: Color = Color { r: 0.1, g: 0.75, b: 0.25, a: 0.6 };
const BLUE: Color = Color { r: 0.2, g: 0.4, b: 0.9, a: 0.5 };

/// `/joint_states`, `/tf` and `/scene` for one pose.
fn record_robot<W: Write + Seek>(
    robot: &Robot,
    pose: &PlannedPose,
    joints: &[LegJoints; 2],
    recorder: &mut Recorder<W>,
    t: u64,
) -> Result<(), LogError> {
    let time = Time::from_nanos(t);
    let mut states = Vec::with_capacity(22);
    let mut transforms = vec![transform(time, frames::WORLD, frames::HIP, &pose.world_from_hip)];
    let mut chains = Vec::new();
    let mut feet = Vec::new();
    for (k, side) in Side::BOTH.into_iter().enumerate() {
        let leg = robot.leg(side);
        for (j, &a) in leg.joints.iter().zip(&joints[k]) {
            states.push(JointState { name: j.name.clone(), position: a });
        }
        let f = leg.frames(&joints[k]);
        // The frame tree is a chain: hip → base → link1 → … → link6 → foot.
        transforms.push(transform(time, frames::HIP, &frames::leg_base_frame(side), &f.hip_from_base));
        let mut parent_name = frames::leg_base_frame(side);
        let mut parent = f.hip_from_base;
        for (i, link) in f.hip_from_links.iter().enumerate() {
            let name = frames::leg_link_frame(side, i + 1);
            transforms.push(transform(time, &parent_name, &name, &(parent.inverse() * link)));
            parent_name = name;
            parent = *link;
        }
        transforms.push(transform(
            time,
            &parent_name,
            &frames::foot_frame(side),
            &(parent.inverse() * f.hip_from_foot),
        ));
        let world = |p: &Isometry3<f64>| {
            let q = (pose.world_from_hip * p).translation.vector;
            v3(q.x, q.y, q.z)
        };
        let hip = pose.world_from_hip.translation.vector;
        let mut points = vec![v3(hip.x, hip.y, hip.z), world(&f.hip_from_base)];
        points.extend(f.hip_from_links.iter().map(world));
        chains.push(LinePrimitive {
            line_type: 0,
            pose: foxglove::Pose::identity(),
            thickness: 0.004,
            scale_invariant: false,
            points,
            color: GREY,
            colors: Vec::new(),
            indices: Vec::new(),
        });
        let foot = pose.world_from_hip * f.hip_from_foot;
        let d = &robot.description().foot;
        let sole = foot * nalgebra::Translation3::new(d.sole_centre_in_foot_m[0], d.sole_centre_in_foot_m[1], 0.002);
        feet.push(SizedPrimitive { pose: fox_pose(&sole), size: v3(d.length_m, d.width_m, 0.004), color: BLUE });
    }
    // In the description's order, whatever order the plan lists them in.
    for j in &robot.description().other_joints {
        if let Some((_, a)) = pose.other_joints_rad.iter().find(|(n, _)| *n == j.name) {
            states.push(JointState { name: j.name.clone(), position: *a });
        }
    }
    recorder.write(Topic::JointStates, t, &JointStates { timestamp: time, joints: states })?;
    recorder.write(Topic::Tf, t, &FrameTransforms { transforms })?;
    // The scene, in the world frame: the legs, the soles, the centre of mass and its
    // projection, the support polygon, the foot targets and a label.
    let s = &pose.stability;
    let ball = |p: [f64; 3], size: f64, color: Color| SizedPrimitive {
        pose: fox_pose(&Isometry3::translation(p[0], p[1], p[2])),
        size: v3(size, size, size),
        color,
    };
    let mut robot_entity = SceneEntity::new(time, frames::WORLD, "robot");
    robot_entity.lines = chains;
    robot_entity.cubes = feet;
    let mut com = SceneEntity::new(time, frames::WORLD, "centre_of_mass");
    com.spheres = vec![ball(s.com_world_m, 0.012, RED), ball([s.com_world_m[0], s.com_world_m[1], 0.0], 0.006, RED)];
    let mut support = SceneEntity::new(time, frames::WORLD, "support_polygon");
    support.lines = vec![LinePrimitive {
        line_type: 1,
        pose: foxglove::Pose::identity(),
        thickness: 0.002,
        scale_invariant: false,
        points: s.support_polygon_m.iter().map(|p| v3(p[0], p[1], 0.0005)).collect(),
        color: GREEN,
        colors: Vec::new(),
        indices: Vec::new(),
    }];
    let mut targets = SceneEntity::new(time, frames::WORLD, "foot_targets");
    for side in Side::BOTH {
        let p = pose.world_from_foot(side).transform_point(&Point3::origin());
        targets.spheres.push(ball([p.x, p.y, p.z], 0.008, Color { r: 1.0, g: 0.8, b: 0.0, a: 0.8 }));
    }
    let hip = pose.world_from_hip.translation.vector;
    targets.texts.push(TextPrimitive {
        pose: fox_pose(&Isometry3::translation(hip.x, hip.y, hip.z + 0.2)),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: GREY,
        text: format!("pose {} {} (margin {:.1} mm)", pose.index, pose.phase, s.margin_m * 1000.0),
    });
    recorder.write(
        Topic::Scene,
        t,
        &SceneUpdate { deletions: Vec::new(), entities: vec![robot_entity, com, support, targets] },
    )?;
    Ok(())
}
