//! Frames and the one fixed rotation between Kokone's body frames and the thesis' DH frames.
//!
//! Body frames (`world`, `hip`, `<side>_foot`) follow the usual robotics convention: x forward,
//! y left, z up. An identity `world_from_hip` rotation means the hip is upright; an identity
//! `hip_from_foot` rotation means the foot is flat and points forward.
//!
//! The thesis' DH frames (`<side>_leg_base`, `<side>_leg_link<i>`) have x up, y right and
//! z forward in the neutral stance: the thesis writes the standing hip as
//! `A_mc = [[0,0,1,0],[0,-1,0,0],[1,0,0,21.8],[0,0,0,1]]`. [`body_from_dh`] is that rotation and
//! is the only place where it is written down.

use std::fmt;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Which leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// The right leg (negative hip y).
    Right,
    /// The left leg (positive hip y).
    Left,
}

impl Side {
    /// Both sides, right first (the thesis' order).
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];

    /// `"right"` or `"left"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    /// The other leg.
    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which feet carry the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Support {
    /// Both feet on the ground.
    Double,
    /// Only the left foot.
    Left,
    /// Only the right foot.
    Right,
}

impl Support {
    /// The single foot carrying the robot, if only one does.
    pub fn single(self) -> Option<Side> {
        match self {
            Support::Double => None,
            Support::Left => Some(Side::Left),
            Support::Right => Some(Side::Right),
        }
    }
}

impl fmt::Display for Support {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Support::Double => "double",
            Support::Left => "left",
            Support::Right => "right",
        })
    }
}

impl std::str::FromStr for Side {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "right" | "r" => Ok(Side::Right),
            "left" | "l" => Ok(Side::Left),
            other => Err(format!("unknown leg {other:?}: expected right or left")),
        }
    }
}

/// Name of the world frame.
pub const WORLD: &str = "world";
/// Name of the hip (body) frame.
pub const HIP: &str = "hip";

/// Name of a leg's DH base frame, `<side>_leg_base`.
pub fn leg_base_frame(side: Side) -> String {
    format!("{side}_leg_base")
}

/// Name of DH link frame `i` (1..=6) of a leg, `<side>_leg_link<i>`.
pub fn leg_link_frame(side: Side, i: usize) -> String {
    format!("{side}_leg_link{i}")
}

/// Name of a foot (body-convention) frame, `<side>_foot`: origin at the sole point of DH frame 6.
pub fn foot_frame(side: Side) -> String {
    format!("{side}_foot")
}

/// Name of an arm or head joint's link frame, `<joint>_link`.
pub fn joint_link_frame(joint: &str) -> String {
    format!("{joint}_link")
}

/// A frame a mass can be attached to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MassFrame<'a> {
    /// The hip body frame.
    Hip,
    /// DH link frame `link` (1..=6) of a leg.
    LegLink {
        /// Which leg.
        side: Side,
        /// 1..=6.
        link: usize,
    },
    /// The link frame of an arm or head joint (whether it exists is the description's to say).
    JointLink {
        /// The joint's name.
        joint: &'a str,
    },
}

impl<'a> MassFrame<'a> {
    /// Parses `hip`, `<side>_leg_link<i>` or `<joint>_link`.
    pub fn parse(name: &'a str) -> Option<Self> {
        if name == HIP {
            return Some(MassFrame::Hip);
        }
        if let Some((side, rest)) = name.split_once("_leg_link") {
            let side = side.parse().ok()?;
            let link: usize = rest.parse().ok()?;
            return (1..=6).contains(&link).then_some(MassFrame::LegLink { side, link });
        }
        let joint = name.strip_suffix("_link").filter(|j| !j.is_empty())?;
        Some(MassFrame::JointLink { joint })
    }
}

/// The fixed rotation from a thesis DH frame to the body frame at the same place:
/// DH x → body z (up), DH y → body −y (right), DH z → body x (forward).
pub fn body_from_dh() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        0.0, -1.0, 0.0, //
        1.0, 0.0, 0.0,
    ))
}

/// Same as [`body_from_dh`] as a unit quaternion.
pub fn body_from_dh_quat() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&body_from_dh())
}

/// Turns a pose between two DH-convention frames into the same pose between the corresponding
/// body-convention frames: `body_from_dh · T · dh_from_body`.
pub fn dh_pose_to_body(dh_pose: &Isometry3<f64>) -> Isometry3<f64> {
    let q = body_from_dh_quat();
    Isometry3::from_parts(Translation3::from(q * dh_pose.translation.vector), q * dh_pose.rotation * q.inverse())
}

/// Inverse of [`dh_pose_to_body`].
pub fn body_pose_to_dh(body_pose: &Isometry3<f64>) -> Isometry3<f64> {
    let q = body_from_dh_quat();
    Isometry3::from_parts(
        Translation3::from(q.inverse() * body_pose.translation.vector),
        q.inverse() * body_pose.rotation * q,
    )
}

/// A pose from a position (metres) and roll, pitch, yaw (radians; rotation = Rz(yaw)·Ry(pitch)·Rx(roll)).
pub fn pose_from_xyz_rpy(xyz_m: [f64; 3], rpy_rad: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz_m[0], xyz_m[1], xyz_m[2]),
        UnitQuaternion::from_euler_angles(rpy_rad[0], rpy_rad[1], rpy_rad[2]),
    )
}

/// The pose as a homogeneous 4×4 matrix, rows first.
pub fn to_matrix_rows(pose: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = pose.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// Position error (metres) and orientation error (radians, rotation angle) between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    (dp, dr)
}

/// A vector `[x, y, z]` as nalgebra.
pub fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// A position in metres, `{"x","y","z"}` (Foxglove's `Vector3`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionJson {
    /// x (forward), metres.
    pub x: f64,
    /// y (left), metres.
    pub y: f64,
    /// z (up), metres.
    pub z: f64,
}

/// A unit quaternion `{"x","y","z","w"}` (Foxglove's `Quaternion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuaternionJson {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real component.
    pub w: f64,
}

/// A pose as it appears in Kokone's JSON files and messages (Foxglove's `Pose` layout).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// Position, metres.
    pub position: PositionJson,
    /// Orientation; identity = upright hip / flat foot pointing forward.
    pub orientation: QuaternionJson,
}

impl From<&Isometry3<f64>> for PoseJson {
    fn from(pose: &Isometry3<f64>) -> Self {
        let t = pose.translation.vector;
        let q = pose.rotation.quaternion();
        PoseJson {
            position: PositionJson { x: t.x, y: t.y, z: t.z },
            orientation: QuaternionJson { x: q.i, y: q.j, z: q.k, w: q.w },
        }
    }
}

impl PoseJson {
    /// The isometry; the quaternion is normalised, and must not be zero.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        let o = self.orientation;
        let q = nalgebra::Quaternion::new(o.w, o.x, o.y, o.z);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 1e-9) {
            return None;
        }
        let p = self.position;
        // A quaternion that is already unit (as written by `From<&Isometry3>`) is taken as it
        // is, so that a pose survives a JSON round trip bit for bit.
        let rotation = if (norm - 1.0).abs() < 1e-12 {
            UnitQuaternion::new_unchecked(q)
        } else {
            UnitQuaternion::from_quaternion(q)
        };
        Some(Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), rotation))
    }
}
