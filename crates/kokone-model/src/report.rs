//! Kinematics as people read it (`kokone fk`, `kokone ik`): every link frame, the foot in the
//! hip and world frames, the thesis' `A_C` matrix in centimetres, joints in radians and
//! degrees. Pure: reports from a robot and its joints.

use nalgebra::Isometry3;
use serde::Serialize;

use crate::frames::{self, PoseJson, Side};
use crate::robot::{Leg, LegJoints, Robot};

/// A joint's angle, both units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointReport {
    /// The joint.
    pub name: String,
    /// Its angle.
    pub angle_rad: f64,
    /// The same in degrees.
    pub angle_deg: f64,
}

impl JointReport {
    /// Every joint of `leg` at `q`.
    pub fn of(leg: &Leg, q: &LegJoints) -> Vec<JointReport> {
        leg.joints
            .iter()
            .zip(q)
            .map(|(j, &angle_rad)| JointReport { name: j.name.clone(), angle_rad, angle_deg: angle_rad.to_degrees() })
            .collect()
    }
}

/// A pose: position and quaternion, and roll/pitch/yaw in degrees.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseReport {
    /// Position and orientation.
    #[serde(flatten)]
    pub pose: PoseJson,
    /// Roll, pitch, yaw (rotation = Rz(yaw)·Ry(pitch)·Rx(roll)), degrees.
    pub rpy_deg: [f64; 3],
}

impl From<&Isometry3<f64>> for PoseReport {
    fn from(pose: &Isometry3<f64>) -> Self {
        let (r, p, y) = pose.rotation.euler_angles();
        PoseReport { pose: pose.into(), rpy_deg: [r.to_degrees(), p.to_degrees(), y.to_degrees()] }
    }
}

impl std::fmt::Display for PoseReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = &self.pose.position;
        let [r, pi, y] = self.rpy_deg;
        write!(f, "({:.4}, {:.4}, {:.4}) m, roll/pitch/yaw ({r:.1}, {pi:.1}, {y:.1})°", p.x, p.y, p.z)
    }
}

/// A named frame and its pose in its parent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameReport {
    /// The frame (named like `/tf`).
    pub name: String,
    /// Its parent frame.
    pub parent: &'static str,
    /// Its pose in the parent.
    #[serde(flatten)]
    pub pose: PoseReport,
}

/// Forward kinematics of one leg.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FkReport {
    /// The leg.
    pub leg: Side,
    /// Its joints.
    pub joints: Vec<JointReport>,
    /// Names of the joints outside their range (FK is computed anyway).
    pub out_of_range: Vec<String>,
    /// The foot in the hip frame.
    pub foot_in_hip: PoseReport,
    /// The hip in the world frame.
    pub world_from_hip: PoseReport,
    /// The foot in the world frame.
    pub foot_in_world: PoseReport,
    /// The leg base, every DH link frame and the foot, in the hip frame.
    pub frames_in_hip: Vec<FrameReport>,
    /// The thesis' A_CD (right) or A_CI (left): DH frame 6 in the hip DH frame, centimetres.
    pub thesis_a_c_cm: [[f64; 4]; 4],
}

impl FkReport {
    /// The report of `side` at joints `q`, the hip at `world_from_hip`.
    pub fn of(robot: &Robot, side: Side, q: &LegJoints, world_from_hip: &Isometry3<f64>) -> FkReport {
        let leg = robot.leg(side);
        let leg_frames = leg.frames(q);
        let in_hip = |name: String, pose: &Isometry3<f64>| FrameReport { name, parent: frames::HIP, pose: pose.into() };
        let mut frames_in_hip = vec![in_hip(frames::leg_base_frame(side), &leg_frames.hip_from_base)];
        for (i, link) in leg_frames.hip_from_links.iter().enumerate() {
            frames_in_hip.push(in_hip(frames::leg_link_frame(side, i + 1), link));
        }
        frames_in_hip.push(in_hip(frames::foot_frame(side), &leg_frames.hip_from_foot));
        let (r, p) = leg.foot_in_hip_dh(q);
        let mut a_c = [[0.0; 4]; 4];
        for (row, out) in a_c.iter_mut().enumerate().take(3) {
            for (col, v) in out.iter_mut().enumerate().take(3) {
                *v = r[(row, col)];
            }
            out[3] = p[row] * 100.0;
        }
        a_c[3][3] = 1.0;
        let hip_from_foot = leg.hip_from_foot(q);
        FkReport {
            leg: side,
            joints: JointReport::of(leg, q),
            out_of_range: leg
                .joints
                .iter()
                .zip(q)
                .filter(|(j, a)| !j.contains(**a))
                .map(|(j, _)| j.name.clone())
                .collect(),
            foot_in_hip: (&hip_from_foot).into(),
            world_from_hip: world_from_hip.into(),
            foot_in_world: (&(world_from_hip * hip_from_foot)).into(),
            frames_in_hip,
            thesis_a_c_cm: a_c,
        }
    }
}
