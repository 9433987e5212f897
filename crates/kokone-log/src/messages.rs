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
    /// The sole's outline on the floor, counter-clockwise, m.
    pub sole_polygon_m: Vec<[f64; 2]>,
    /// When it is down from, seconds from the session start.
    pub down_from_s: f64,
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
