//! Replaying a recording: its SSC-32 frames re-sent on their recorded schedule, and the stages
//! of a recording taken up again from any recorded stage.
//!
//! Before anything is sent, every frame is parsed and checked against the current
//! calibration: only servo moves, on calibrated channels, inside each servo's pulse limits.
//! A recording made with another robot description or calibration is refused unless forced.

use std::io::{Seek, Write};
use std::time::Duration;

use kokone_gait::{PlannedPose, Stability, Support};
use kokone_log::foxglove::LogLevel;
use kokone_log::messages::{IkSolution, PlanTarget, ReplayFrame, Ssc32Command};
use kokone_log::{LogError, Recorder, Recording, Topic};
use kokone_model::{Robot, Side};
use kokone_ssc32::protocol::{self, Command, Event};
use kokone_ssc32::{Calibration, Port, Transport};
use serde::Serialize;

use crate::{Control, GivenIk, PipelineError, log_line};

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording lacks a channel the replay needs.
    #[error("the recording has no {topic} messages: {why}")]
    Missing {
        /// The channel.
        topic: &'static str,
        /// What it is needed for.
        why: &'static str,
    },
    /// A message could not be decoded.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The recording was made with another robot description or calibration.
    #[error(
        "the recording was made with another {what} than the current one; replay it with the same --robot/--calibration, or pass --force"
    )]
    Foreign {
        /// `robot description` or `calibration`.
        what: &'static str,
    },
    /// A frame is not a safe move for the current calibration: nothing is sent.
    #[error("frame of pose {pose_index}: {problem}; nothing was sent")]
    UnsafeFrame {
        /// The frame's pose.
        pose_index: u32,
        /// What is wrong.
        problem: String,
    },
    /// A recorded value is inconsistent.
    #[error("pose {pose_index}: {problem}")]
    Inconsistent {
        /// The pose.
        pose_index: u32,
        /// What is wrong.
        problem: String,
    },
}

/// One frame to re-send.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The recorded pose.
    pub pose_index: u32,
    /// When it was sent, seconds from the first recorded frame.
    pub time_s: f64,
    /// The recorded command message.
    pub command: Ssc32Command,
}

/// The recording's frames, from `/ssc32/command`.
pub fn frames(rec: &Recording) -> Result<Vec<Frame>, ReplayError> {
    let mut out = Vec::new();
    let mut first = None;
    for m in rec.on(Topic::Ssc32Command) {
        let command: Ssc32Command = m.decode()?;
        let t0 = *first.get_or_insert(m.log_time_ns);
        out.push(Frame {
            pose_index: command.pose_index,
            time_s: (m.log_time_ns.saturating_sub(t0)) as f64 / 1e9,
            command,
        });
    }
    if out.is_empty() {
        return Err(ReplayError::Missing { topic: "/ssc32/command", why: "they are the frames to replay" });
    }
    Ok(out)
}

/// Refuses a recording made with another robot description or calibration.
pub fn check_setup(rec: &Recording, robot: &Robot, calibration: &Calibration) -> Result<(), ReplayError> {
    let same = |topic: Topic, current: serde_json::Value| -> Result<bool, ReplayError> {
        match rec.on(topic).next() {
            Some(m) => Ok(m.json()? == current),
            None => Ok(false),
        }
    };
    let to_value = |v: serde_json::Result<serde_json::Value>| v.unwrap_or(serde_json::Value::Null);
    if !same(Topic::RobotDescription, to_value(serde_json::to_value(robot.description())))? {
        return Err(ReplayError::Foreign { what: "robot description" });
    }
    if !same(Topic::Calibration, to_value(serde_json::to_value(calibration.file())))? {
        return Err(ReplayError::Foreign { what: "calibration" });
    }
    Ok(())
}

/// Parses every frame and checks it against the current calibration.
pub fn check_frames(frames: &[Frame], calibration: &Calibration) -> Result<(), ReplayError> {
    for f in frames {
        let unsafe_frame = |problem: String| ReplayError::UnsafeFrame { pose_index: f.pose_index, problem };
        let events = protocol::parse(f.command.ascii.as_bytes());
        let [Event::Line(commands)] = events.as_slice() else {
            return Err(unsafe_frame(format!("{:?} is not one complete command line", f.command.ascii)));
        };
        for c in commands {
            let Command::Move { servos, .. } = c else {
                return Err(unsafe_frame(format!("{c:?} is not a servo move")));
            };
            for s in servos {
                let Some((servo, _)) = calibration.servo_on_channel(s.channel) else {
                    return Err(unsafe_frame(format!("channel {} has no servo in the calibration", s.channel)));
                };
                if s.pulse_width_us < servo.min_pulse_width_us || s.pulse_width_us > servo.max_pulse_width_us {
                    return Err(unsafe_frame(format!(
                        "servo {} (channel {}) would get {} µs, outside its limits [{}, {}] µs",
                        servo.joint, s.channel, s.pulse_width_us, servo.min_pulse_width_us, servo.max_pulse_width_us
                    )));
                }
            }
        }
    }
    Ok(())
}

/// How to replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOptions {
    /// Speed factor: 2 replays twice as fast.
    pub rate: f64,
    /// Passes over the frames.
    pub loops: u32,
    /// Frames recorded before this (seconds from the first frame) are skipped.
    pub start_s: f64,
    /// Frames recorded after this are skipped.
    pub end_s: f64,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions { rate: 1.0, loops: 1, start_s: 0.0, end_s: f64::INFINITY }
    }
}

/// The frames a replay sends, in order, with their due times (seconds from its start).
pub fn schedule(frames: &[Frame], options: &ReplayOptions) -> Vec<(u32, f64, Frame)> {
    let chosen: Vec<&Frame> =
        frames.iter().filter(|f| f.time_s >= options.start_s && f.time_s <= options.end_s).collect();
    let Some(first) = chosen.first() else { return Vec::new() };
    let t0 = first.time_s;
    // One pass lasts until the last frame's move is done.
    let last = chosen[chosen.len() - 1];
    let pass_s = (last.time_s - t0) + f64::from(last.command.time_ms) / 1000.0;
    let mut out = Vec::new();
    for pass in 0..options.loops {
        for f in &chosen {
            let due = (f64::from(pass) * pass_s + (f.time_s - t0)) / options.rate;
            out.push((pass, due, (*f).clone()));
        }
    }
    out
}

/// Jitter statistics of a replay.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Jitter {
    /// Frames sent.
    pub frames: usize,
    /// Median |sent − due|, seconds.
    pub median_s: f64,
    /// 99th percentile.
    pub p99_s: f64,
    /// Largest.
    pub max_s: f64,
}

impl Jitter {
    /// From the per-frame `sent − due`.
    pub fn of(jitters: &[f64]) -> Jitter {
        let mut a: Vec<f64> = jitters.iter().map(|j| j.abs()).collect();
        a.sort_by(f64::total_cmp);
        if a.is_empty() {
            return Jitter::default();
        }
        let at = |p: f64| a[((a.len() as f64 - 1.0) * p).round() as usize];
        Jitter { frames: a.len(), median_s: at(0.5), p99_s: at(0.99), max_s: a[a.len() - 1] }
    }
}

/// Sends the scheduled frames through `transport`, recording every frame, every byte and the
/// jitter. Returns the jitter statistics.
pub fn replay<W: Write + Seek, P: Port>(
    scheduled: &[(u32, f64, Frame)],
    transport: &mut Transport<P>,
    recorder: &mut Recorder<W>,
    base_time_ns: u64,
    control: &mut dyn Control,
) -> Result<Jitter, PipelineError> {
    let mut epoch = transport.port().now();
    let mut jitters = Vec::with_capacity(scheduled.len());
    let ns = |s: f64| base_time_ns + (s.max(0.0) * 1e9).round() as u64;
    for (pass, due_s, frame) in scheduled {
        let index = frame.pose_index;
        // Wait for the frame's time, holding while paused (the schedule moves with the pause).
        // Compared in whole nanoseconds, so that every wait makes progress.
        let due = Duration::from_secs_f64(due_s.max(0.0));
        loop {
            if control.should_stop() {
                return Err(PipelineError::Interrupted { pose: index });
            }
            if control.paused() {
                // Hold; the schedule resumes where it stopped. The pause is on /log.
                let at = transport.port().now().saturating_sub(epoch).as_secs_f64();
                log_line(recorder, ns(at), LogLevel::Info, &format!("replay paused before pose {index}"))?;
                recorder.flush()?;
                let before = transport.port().now();
                while control.paused() && !control.should_stop() {
                    transport.pause(Duration::from_millis(20));
                }
                let held = transport.port().now() - before;
                epoch += held;
                log_line(
                    recorder,
                    ns(at),
                    LogLevel::Info,
                    &format!("replay resumed after {:.2} s", held.as_secs_f64()),
                )?;
                continue;
            }
            let now = transport.port().now().saturating_sub(epoch);
            if now >= due {
                break;
            }
            let wait = (due - now).min(Duration::from_millis(100));
            transport.pause(wait);
            if wait == Duration::from_millis(100) {
                recorder.flush()?;
            }
        }
        let sent_s = transport.port().now().saturating_sub(epoch).as_secs_f64();
        transport
            .send(frame.command.ascii.as_bytes())
            .map_err(|source| PipelineError::Ssc32 { pose: index, source })?;
        recorder.write(Topic::Ssc32Command, ns(*due_s), &frame.command)?;
        let jitter_s = sent_s - due_s;
        jitters.push(jitter_s);
        recorder.write(
            Topic::ReplayFrame,
            ns(sent_s),
            &ReplayFrame {
                pose_index: index,
                loop_index: *pass,
                scheduled_s: *due_s,
                sent_s,
                jitter_s,
                bytes_len: frame.command.ascii.len() as u32,
            },
        )?;
        crate::record_transfers(transport, recorder, base_time_ns, epoch)?;
    }
    // Let the last move finish before the replay ends.
    if let Some((_, due_s, last)) = scheduled.last() {
        let end = Duration::from_secs_f64(due_s + f64::from(last.command.time_ms) / 1000.0);
        let now = transport.port().now().saturating_sub(epoch);
        if end > now {
            transport.pause(end - now);
        }
    }
    let stats = Jitter::of(&jitters);
    let end_s = transport.port().now().saturating_sub(epoch).as_secs_f64();
    log_line(
        recorder,
        ns(end_s),
        LogLevel::Info,
        &format!(
            "replay done: {} frames, send-time jitter median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
            stats.frames,
            stats.median_s * 1e3,
            stats.p99_s * 1e3,
            stats.max_s * 1e3
        ),
    )?;
    Ok(stats)
}

/// The plan as recorded on `/plan/targets` (to re-run the stages after it).
pub fn plan_from(rec: &Recording) -> Result<Vec<PlannedPose>, ReplayError> {
    let mut plan = Vec::new();
    for m in rec.on(Topic::PlanTargets) {
        let t: PlanTarget = m.decode()?;
        let bad = |problem: &str| ReplayError::Inconsistent { pose_index: t.pose_index, problem: problem.into() };
        let support = match t.support.as_str() {
            "double" => Support::Double,
            "left" => Support::Left,
            "right" => Support::Right,
            _ => return Err(bad("unknown support")),
        };
        let pose = |p: &kokone_model::frames::PoseJson| p.to_isometry().ok_or_else(|| bad("a zero quaternion"));
        if t.pose_index as usize != plan.len() {
            return Err(bad("poses are not numbered 0, 1, 2, …"));
        }
        plan.push(PlannedPose {
            index: t.pose_index,
            phase: t.phase.clone(),
            support,
            duration_s: t.duration_s,
            world_from_hip: pose(&t.hip)?,
            world_from_right_foot: pose(&t.right_foot)?,
            world_from_left_foot: pose(&t.left_foot)?,
            other_joints_rad: t.other_joints_rad.clone().into_iter().collect(),
            stability: Stability {
                com_world_m: t.com_world_m,
                support_polygon_m: t.support_polygon_m.clone(),
                margin_m: t.stability_margin_m,
                // Not recorded: the planner's own IK; the stages after the plan do not use it.
                joints_rad: [[0.0; 6]; 2],
            },
        });
    }
    if plan.is_empty() {
        return Err(ReplayError::Missing { topic: "/plan/targets", why: "they are the plan to solve" });
    }
    Ok(plan)
}

/// The IK stage as recorded (`/ik/ga/generation`, `/ik/solution`), per pose.
pub fn ik_from(rec: &Recording, poses: usize) -> Result<Vec<GivenIk>, ReplayError> {
    let mut generations: Vec<Vec<Vec<u8>>> = vec![Vec::new(); poses];
    for m in rec.on(Topic::GaGeneration) {
        let pose = m.json()?["pose_index"].as_u64().unwrap_or(u64::MAX) as usize;
        if let Some(g) = generations.get_mut(pose) {
            g.push(m.data.clone());
        }
    }
    let mut solutions: Vec<[Option<IkSolution>; 2]> = vec![[None, None]; poses];
    for m in rec.on(Topic::IkSolution) {
        let s: IkSolution = m.decode()?;
        let k = usize::from(s.leg == Side::Left);
        if let Some(slot) = solutions.get_mut(s.pose_index as usize) {
            slot[k] = Some(s);
        }
    }
    solutions
        .into_iter()
        .zip(generations)
        .enumerate()
        .map(|(i, ([r, l], generations))| match (r, l) {
            (Some(r), Some(l)) => Ok(GivenIk { generations, solutions: [r, l] }),
            _ => Err(ReplayError::Inconsistent {
                pose_index: i as u32,
                problem: "a leg's /ik/solution is missing".into(),
            }),
        })
        .collect()
}
