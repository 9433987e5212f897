//! Scripted motions: keyframes of hip and feet poses in the world frame.
//!
//! The file format is JSON, `schemas/targets.schema.json`:
//!
//! ```json
//! { "format": "kokone-targets", "format_version": 1, "name": "thesis example 3",
//!   "keyframes": [ { "duration_s": 0.8,
//!     "hip":        { "position": {"x": 0, "y": 0, "z": 0.208}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1} },
//!     "right_foot": { "position": {"x": 0.0215, "y": -0.0225, "z": 0.0108}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1} },
//!     "left_foot":  { "position": {"x": 0, "y": 0.0225, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1} },
//!     "other_joints_rad": { "head_pan": 0.3 } } ] }
//! ```
//!
//! Metres; identity orientation = upright hip / flat foot pointing forward. A foot whose sole is
//! within [`GROUND_TOLERANCE_M`] of the ground carries weight; the support polygon and stability
//! margin follow from that.

use std::collections::BTreeMap;

use kokone_model::frames::PoseJson;
use kokone_model::{Robot, Side};
use serde::{Deserialize, Serialize};

use crate::stability::assess;
use crate::{GaitError, PlannedPose, Support};

/// A foot this close to the ground (or below it) is standing on it.
pub const GROUND_TOLERANCE_M: f64 = 0.001;

/// A targets file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetsFile {
    /// A JSON Schema reference, ignored.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    /// Always `kokone-targets`.
    pub format: String,
    /// Always 1.
    pub format_version: u32,
    /// What the motion is.
    #[serde(default)]
    pub name: String,
    /// The keyframes, in order.
    pub keyframes: Vec<Keyframe>,
}

/// One keyframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Time to move to this keyframe, seconds.
    pub duration_s: f64,
    /// The hip in the world frame.
    pub hip: PoseJson,
    /// The right foot in the world frame.
    pub right_foot: PoseJson,
    /// The left foot in the world frame.
    pub left_foot: PoseJson,
    /// Arm and head joints; the others keep their previous value (at first, neutral).
    #[serde(default)]
    pub other_joints_rad: BTreeMap<String, f64>,
}

impl TargetsFile {
    /// Parses a targets file; errors name the field.
    pub fn from_json_str(json: &str) -> Result<Self, GaitError> {
        let file: TargetsFile = serde_json::from_str(json)
            .map_err(|e| GaitError::Targets { message: format!("{e}; fix the targets file") })?;
        if file.format != "kokone-targets" || file.format_version != 1 {
            return Err(GaitError::Targets {
                message: format!(
                    "format must be \"kokone-targets\" version 1, found {:?} version {}",
                    file.format, file.format_version
                ),
            });
        }
        if file.keyframes.is_empty() {
            return Err(GaitError::Targets { message: "keyframes: there must be at least one".into() });
        }
        Ok(file)
    }
}

/// Turns keyframes into a plan, checking every keyframe's reach and static stability.
pub fn plan_keyframes(robot: &Robot, file: &TargetsFile, min_margin_m: f64) -> Result<Vec<PlannedPose>, GaitError> {
    let mut poses = Vec::with_capacity(file.keyframes.len());
    let mut reference = [robot.leg(Side::Right).neutral(), robot.leg(Side::Left).neutral()];
    let mut other: Vec<(String, f64)> =
        robot.description().other_joints.iter().map(|j| (j.name.clone(), j.neutral_rad)).collect();
    for (k, key) in file.keyframes.iter().enumerate() {
        let bad = |message: String| GaitError::Targets { message: format!("keyframes[{k}].{message}") };
        if !(key.duration_s.is_finite() && key.duration_s > 0.0 && key.duration_s <= 65.0) {
            return Err(bad(format!("duration_s: {} must be above 0 and at most 65 s", key.duration_s)));
        }
        let pose_of = |name: &str, p: &PoseJson| {
            let finite = [
                p.position.x,
                p.position.y,
                p.position.z,
                p.orientation.x,
                p.orientation.y,
                p.orientation.z,
                p.orientation.w,
            ]
            .iter()
            .all(|v| v.is_finite());
            p.to_isometry()
                .filter(|_| finite)
                .ok_or_else(|| bad(format!("{name}: position and orientation must be finite, the quaternion non-zero")))
        };
        let hip = pose_of("hip", &key.hip)?;
        let right = pose_of("right_foot", &key.right_foot)?;
        let left = pose_of("left_foot", &key.left_foot)?;
        for (name, &angle) in &key.other_joints_rad {
            let Some(spec) = robot.description().other_joints.iter().find(|j| &j.name == name) else {
                return Err(bad(format!("other_joints_rad: {name:?} is not an arm or head joint of the robot")));
            };
            if !(angle.is_finite() && spec.contains(angle)) {
                return Err(bad(format!(
                    "other_joints_rad.{name}: {angle} rad is outside [{}, {}]",
                    spec.min_rad, spec.max_rad
                )));
            }
            if let Some(slot) = other.iter_mut().find(|(n, _)| n == name) {
                slot.1 = angle;
            }
        }
        let index = k as u32;
        let phase = format!("keyframe/{k}");
        let on_ground = |p: &nalgebra::Isometry3<f64>| p.translation.z <= GROUND_TOLERANCE_M;
        let support = match (on_ground(&right), on_ground(&left)) {
            (true, true) => Support::Double,
            (true, false) => Support::Right,
            (false, true) => Support::Left,
            (false, false) => return Err(GaitError::NoSupport { pose: index, phase }),
        };
        let stability = assess(robot, support, &hip, &right, &left, &reference)
            .map_err(|error| GaitError::Unreachable { pose: index, phase: phase.clone(), error })?;
        if stability.margin_m < min_margin_m {
            return Err(GaitError::Unstable { pose: index, phase, margin_m: stability.margin_m, min_margin_m });
        }
        reference = stability.joints_rad;
        poses.push(PlannedPose {
            index,
            phase,
            support,
            duration_s: key.duration_s,
            world_from_hip: hip,
            world_from_right_foot: right,
            world_from_left_foot: left,
            other_joints_rad: other.clone(),
            stability,
        });
    }
    crate::check_stance_stiffness(robot, &poses)?;
    Ok(poses)
}
