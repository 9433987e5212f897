//! Kokone's own message types, one per schema in `schemas/`.

use std::collections::BTreeMap;

use kokone_model::Side;
use kokone_model::frames::{PoseJson, Support};
use serde::{Deserialize, Serialize};

/// `/plan/targets` (`kokone.PlanTarget`), once per pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanTarget {
    /// 0-based pose index.
    pub pose_index: u32,
    /// What the pose does.
    pub phase: String,
    /// Which feet carry the robot.
    pub support: Support,
    /// When the move to this pose starts, seconds from the session start.
    pub start_time_s: f64,
    /// How long it takes.
    pub duration_s: f64,
    /// The hip in the world frame.
    pub hip: PoseJson,
    /// The right foot in the world frame.
    pub right_foot: PoseJson,
    /// The left foot in the world frame.
    pub left_foot: PoseJson,
    /// Arm and head joints.
    pub other_joints_rad: BTreeMap<String, f64>,
    /// Centre of mass in the world frame.
    pub com_world_m: [f64; 3],
    /// Support polygon on the ground, counter-clockwise.
    pub support_polygon_m: Vec<[f64; 2]>,
    /// Signed distance of the CoM projection to the polygon's edge, positive inside.
    pub stability_margin_m: f64,
}

/// `/ik/ga/generation` (`kokone.GaGeneration`), once per GA generation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaGeneration {
    /// The pose being solved.
    pub pose_index: u32,
    /// The leg.
    pub leg: Side,
    /// 0 for the first run.
    pub restart: u32,
    /// Generation within the run.
    pub generation: u32,
    /// Best fitness.
    pub best_fitness: f64,
    /// Mean fitness.
    pub mean_fitness: f64,
    /// The best individual.
    pub best_joints_rad: [f64; 6],
}

/// `/ik/solution` (`kokone.IkSolution`), once per pose and leg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkSolution {
    /// The pose.
    pub pose_index: u32,
    /// The leg.
    pub leg: Side,
    /// `analytic` or `ga`.
    pub solver: String,
    /// Joint names, hip to ankle.
    pub joint_names: Vec<String>,
    /// Joint angles.
    pub joints_rad: [f64; 6],
    /// The GA's fitness; `None` for the closed form.
    pub fitness: Option<f64>,
    /// Foot position error by FK.
    pub position_error_m: f64,
    /// Foot orientation error by FK.
    pub orientation_error_rad: f64,
    /// Whether the solve converged (always for the closed form).
    pub converged: bool,
    /// GA generations (0 for the closed form).
    pub generations: u32,
    /// GA restarts.
    pub restarts: u32,
}

/// One servo of a command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandServo {
    /// The joint.
    pub joint: String,
    /// SSC-32 channel.
    pub channel: u8,
    /// The joint angle encoded.
    pub angle_rad: f64,
    /// The pulse sent.
    pub pulse_width_us: u16,
    /// The speed sent, if any.
    pub speed_us_per_s: Option<u32>,
}

/// `/ssc32/command` (`kokone.Ssc32Command`), once per frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ssc32Command {
    /// The pose.
    pub pose_index: u32,
    /// Move time sent.
    pub time_ms: u16,
    /// The move time asked for, when the speed policy lengthened it.
    pub stretched_from_ms: Option<u16>,
    /// Servos in channel order.
    pub servos: Vec<CommandServo>,
    /// The exact bytes, as ASCII (ends with `\r`).
    pub ascii: String,
    /// Their count.
    pub bytes_len: u32,
}

/// `/ssc32/tx`, `/ssc32/rx` (`kokone.SerialBytes`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialBytes {
    /// The port's name.
    pub port: String,
    /// `tx` or `rx`.
    pub direction: String,
    /// The port clock when the transfer completed.
    pub port_time_s: f64,
    /// The bytes.
    pub bytes: Vec<u8>,
    /// The bytes as text, non-printable ones as `\xNN`.
    pub text: String,
}

/// `/ssc32/tx`: bytes sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TxBytes(pub SerialBytes);

/// `/ssc32/rx`: bytes received.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RxBytes(pub SerialBytes);

/// Bytes as readable text: printable ASCII as is, `\r` as `\r`, others as `\xNN`.
pub fn bytes_as_text(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len());
    for &b in bytes {
        match b {
            b'\r' => s.push_str("\\r"),
            b'\\' => s.push_str("\\\\"),
            0x20..=0x7e => s.push(b as char),
            _ => s.push_str(&format!("\\x{b:02x}")),
        }
    }
    s
}

/// `/replay/frame` (`kokone.ReplayFrame`), once per frame a replay sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayFrame {
    /// The recorded pose.
    pub pose_index: u32,
    /// Which pass of `--loop`.
    pub loop_index: u32,
    /// When it was due, seconds from the replay's start.
    pub scheduled_s: f64,
    /// When it was sent (the port clock).
    pub sent_s: f64,
    /// `sent_s − scheduled_s`.
    pub jitter_s: f64,
    /// Bytes sent.
    pub bytes_len: u32,
}

/// `/plan/footsteps` (`kokone.PlanFootsteps`), once before a dynamic walk's first pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFootsteps {
    /// When the walk's first control tick starts, seconds from the session start (after the
    /// hip is lowered).
    pub walk_start_s: f64,
    /// Time of one step (single and double support), s.
    pub step_time_s: f64,
    /// The part of a step on both feet.
    pub double_support_fraction: f64,
    /// The two starting feet, then one per step.
    pub footsteps: Vec<PlannedFootstep>,
}

/// One footstep of `/plan/footsteps`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedFootstep {
    /// 0: the two feet where they start (both listed); then 1, 2, … one per step.
    pub index: u32,
    /// Which foot.
    pub side: Side,
    /// Its sole centre on the floor, world frame, m (x forward, y left).
    pub position_m: [f64; 2],
    /// Its heading about the vertical through the sole centre, rad (absent: 0, along +x, as in
    /// every straight walk).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub yaw_rad: f64,
    /// The sole's outline on the floor, counter-clockwise, m.
    pub sole_polygon_m: Vec<[f64; 2]>,
    /// When it is down from, seconds from the session start.
    pub down_from_s: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `/cmd/velocity` (`kokone.CmdVelocity`), each velocity command a steered walk took: what was
/// asked, when, by whom, and what the walk's limits made of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CmdVelocity {
    /// From when it holds, seconds since the walk's start (after the hip is lowered).
    pub t_s: f64,
    /// Forward speed asked, m/s (negative: backward), hip frame.
    pub vx_m_s: f64,
    /// Sideways speed asked, m/s (positive: to the left).
    pub vy_m_s: f64,
    /// Turning rate asked, rad/s (positive: to the left).
    pub wz_rad_s: f64,
    /// Where it came from: `file`, `keyboard`, `foxglove` (a WebSocket client), `watchdog`
    /// (a live source fell silent), `end` (the source ended).
    pub source: String,
    /// The command within the walk's limits (vx, vy m/s; wz rad/s).
    pub limited: [f64; 3],
}

/// `/plan/zmp` (`kokone.PlanZmp`), once per control tick of a dynamic walk: the zero-moment
/// point asked for, the cart-table model's, and the full multibody model's, on the floor in the
/// world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanZmp {
    /// The pose this tick is (its `/plan/targets`).
    pub pose_index: u32,
    /// Seconds from the session start.
    pub time_s: f64,
    /// Which feet carry the robot.
    pub support: Support,
    /// The reference ZMP, m (x, y).
    pub reference_m: [f64; 2],
    /// The cart-table model's ZMP, m.
    pub cart_m: [f64; 2],
    /// The ZMP of every link's mass moving as planned, m.
    pub multibody_m: [f64; 2],
    /// Signed distance from the multibody ZMP to the support polygon's edge, m (inside > 0).
    pub multibody_margin_m: f64,
}

/// `/plan/com` (`kokone.PlanCom`), once per control tick of a dynamic walk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanCom {
    /// The pose this tick is (its `/plan/targets`).
    pub pose_index: u32,
    /// Seconds from the session start.
    pub time_s: f64,
    /// The cart-table centre of mass (preview control's output), world frame, m.
    pub cart_m: [f64; 3],
    /// Its velocity, m/s (x, y).
    pub cart_velocity_m_s: [f64; 2],
    /// The whole robot's centre of mass with the hip placed for it, world frame, m.
    pub robot_m: [f64; 3],
}

/// `/sensors/imu` (`kokone.ImuReading`): the trunk IMU as read from the board's analog inputs,
/// once per balanced control tick: the raw counts (as on `/ssc32/rx`), their volts and the SI
/// values through the calibration, in the hip frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuReading {
    /// The tick's pose (its `/plan/targets`).
    pub pose_index: u32,
    /// Seconds from the session start when the reply was complete.
    pub time_s: f64,
    /// From the query's first byte out to the reply's last byte in, seconds.
    pub age_s: f64,
    /// The inputs read, in order (`A`…`H`).
    pub inputs: Vec<String>,
    /// Their counts, 0–255 (4.98 V): what the board answered; fewer than `inputs` when short.
    pub counts: Vec<u8>,
    /// The counts' volts (the middle of each count's interval).
    pub volts: Vec<f64>,
    /// Specific force (acceleration less gravity) along the hip frame's x, y, z, m/s²; `null`
    /// where no sensor measures that axis or the reading is not valid.
    pub specific_force_m_s2: [Option<f64>; 3],
    /// Angular velocity about the hip frame's x (roll), y (pitch), z (yaw), rad/s; `null`
    /// where no sensor measures it or the reading is not valid.
    pub angular_velocity_rad_s: [Option<f64>; 3],
    /// Why this reading cannot be true (a rail, an open pin, a short or late reply); no
    /// correction is computed from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
}

/// What the balance stage is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BalanceMode {
    /// Corrections from the sensors.
    ClosedLoop,
    /// A sensor fault: the last corrections fade to zero; nothing new is computed.
    Fading,
    /// After a fault: the plan's joints as planned.
    OpenLoop,
}

/// `/control/balance` (`kokone.BalanceTick`): one control tick of the balance stage: its
/// estimate of the trunk's attitude and rates and the corrections it added to the tick's joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BalanceTick {
    /// The tick's pose.
    pub pose_index: u32,
    /// Seconds from the session start (the reading's).
    pub time_s: f64,
    /// Closed loop, fading after a fault, or open loop.
    pub mode: BalanceMode,
    /// Estimated trunk roll and pitch from gravity (about the hip frame's x and y), rad.
    pub attitude_rad: [f64; 2],
    /// Roll and pitch rates, low-passed, rad/s.
    pub rate_rad_s: [f64; 2],
    /// The attitude error's integral (roll, pitch), rad·s.
    pub integral_rad_s: [f64; 2],
    /// The lean every leg holds (roll, pitch), rad: the attitude error integrated while the
    /// plan held still (0 in recordings made before it existed).
    #[serde(default)]
    pub lean_rad: [f64; 2],
    /// The rotation of the trunk relative to the support foot asked for (roll, pitch), rad.
    pub trunk_command_rad: [f64; 2],
    /// The corrected joints.
    pub joints: Vec<String>,
    /// What was added to each, rad.
    pub corrections_rad: Vec<f64>,
    /// The fault that ended the closed loop, once it happened.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<String>,
    /// What the stage was given besides the reading, so that `replay --from control` can run
    /// it again: which feet carried the robot,
    pub support: kokone_model::frames::Support,
    /// the tick's length, s,
    pub dt_s: f64,
    /// the trunk's planned roll and pitch, rad,
    pub planned_attitude_rad: [f64; 2],
    /// the hip's planned acceleration in the planned hip frame, m/s²,
    pub planned_acceleration_in_hip_m_s2: [f64; 3],
    /// and the planned leg joints (right leg then left, hip to ankle; the IK's), rad.
    pub planned_joints_rad: Vec<f64>,
}
