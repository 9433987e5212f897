//! Whether the servos can hold a plan's one-foot poses at all. A compliant servo is a spring; on
//! one foot the robot is an inverted pendulum on a chain of six of them, and gravity pulls it
//! over harder the further it leans. Below a critical stiffness the pose is an unstable
//! equilibrium that no commanded angle makes stable ([`kokone_model::statics::StanceStiffness`]).
//! The planner refuses a plan whose one-foot poses need servos stiffer than the description's.

use kokone_model::{Robot, Side};

use crate::{GaitError, PlannedPose};

/// The one-foot pose of a plan that needs the stiffest servos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StanceLimit {
    /// The pose.
    pub pose: u32,
    /// Its standing foot.
    pub side: Side,
    /// The smallest stiffness (torque per radian of error, every standing-leg servo) that holds it.
    pub critical_stiffness_n_m_per_rad: f64,
    /// The largest full-torque error of the description's servo (stall ÷ critical stiffness)
    /// that holds it; `None` when the description has no stall torque.
    pub critical_full_torque_error_rad: Option<f64>,
}

/// The limit over the plan's single-support poses; `None` if it has none.
pub fn stance_limit(robot: &Robot, plan: &[PlannedPose]) -> Option<StanceLimit> {
    let stall = robot.description().servo_model.stall_torque_n_m;
    plan.iter()
        .filter_map(|p| {
            let side = p.support.single()?;
            let s = robot.stance_stiffness(side, &p.stability.joints_rad);
            Some(StanceLimit {
                pose: p.index,
                side,
                critical_stiffness_n_m_per_rad: s.critical_stiffness_n_m_per_rad,
                critical_full_torque_error_rad: stall.map(|t| s.critical_full_torque_error_rad(t)),
            })
        })
        .max_by(|a, b| a.critical_stiffness_n_m_per_rad.total_cmp(&b.critical_stiffness_n_m_per_rad))
}

/// Refuses a plan whose one-foot poses the description's servos cannot hold (a servo model
/// without stall torque or compliance is not checked).
pub fn check_stance_stiffness(robot: &Robot, plan: &[PlannedPose]) -> Result<Option<StanceLimit>, GaitError> {
    let limit = stance_limit(robot, plan);
    let servo = &robot.description().servo_model;
    if let (Some(l), Some(error_rad), Some(stall)) = (limit, servo.full_torque_error_rad, servo.stall_torque_n_m) {
        let stiffness = stall / error_rad;
        if stiffness < l.critical_stiffness_n_m_per_rad {
            return Err(GaitError::TooCompliant {
                pose: l.pose,
                side: l.side.as_str(),
                full_torque_error_rad: error_rad,
                critical_rad: l.critical_full_torque_error_rad.unwrap_or(0.0),
                stiffness_n_m_per_rad: stiffness,
                critical_stiffness_n_m_per_rad: l.critical_stiffness_n_m_per_rad,
            });
        }
    }
    Ok(limit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{WalkParams, plan_walk};

    #[test]
    fn the_walk_needs_full_torque_within_about_seven_degrees() {
        let robot = Robot::kokone();
        let plan = plan_walk(&robot, &WalkParams::default()).unwrap();
        let l = stance_limit(&robot, &plan).unwrap();
        let c = l.critical_full_torque_error_rad.unwrap().to_degrees();
        // The centre of mass ~17 cm above the ankle, 1.2 kg, six joints in series.
        assert!((6.5..8.0).contains(&c), "{l:?}");
        // The description's 5° holds it; twice as soft is refused before anything is sent.
        assert!(check_stance_stiffness(&robot, &plan).is_ok());
        let mut soft = robot.description().clone();
        soft.servo_model.full_torque_error_rad = Some(10f64.to_radians());
        let soft = Robot::new(soft).unwrap();
        let e = plan_walk(&soft, &WalkParams::default()).unwrap_err();
        assert!(matches!(e, GaitError::TooCompliant { .. }), "{e}");
        let text = e.to_string();
        assert!(text.contains("10.00°") && text.contains("full torque"), "{text}");
    }
}
