//! The one error type of `kokone-model`.

use crate::frames::Side;

/// Everything that can go wrong in the robot model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The description is not valid JSON or has an unknown or missing field.
    #[error("robot description: {message}; fix the description file")]
    DescriptionJson {
        /// serde_json's message (names the field, line and column).
        message: String,
    },
    /// The description parsed but is inconsistent.
    #[error("robot description: field `{field}`: {problem}; fix that field")]
    InvalidDescription {
        /// Path of the offending field, e.g. `legs.right.joints[2] (right_hip_pitch).min_rad`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A joint value is outside its range.
    #[error(
        "joint {joint} would be at {:.4}° ({angle_rad:.6} rad), outside its range [{:.4}°, {:.4}°]; choose a target inside the joint ranges",
        angle_rad.to_degrees(), min_rad.to_degrees(), max_rad.to_degrees()
    )]
    JointOutOfRange {
        /// Joint name.
        joint: String,
        /// The value it would take.
        angle_rad: f64,
        /// Its lower limit.
        min_rad: f64,
        /// Its upper limit.
        max_rad: f64,
    },
    /// The foot pose is outside the leg's workspace.
    #[error("{leg} leg: the foot target is {:.3} mm outside the leg's reach; bring it closer to the hip", distance_m * 1000.0)]
    Unreachable {
        /// Which leg.
        leg: Side,
        /// How far the ankle-pitch point is from the reachable set.
        distance_m: f64,
    },
    /// The closed-form solver does not apply to this leg's DH structure.
    #[error("{leg} leg: the closed-form IK does not apply to this DH table: {reason} (use the GA solver)")]
    UnsupportedGeometry {
        /// Which leg.
        leg: Side,
        /// Which structural condition fails.
        reason: String,
    },
}
