//! The 30 fixed positions of the thesis' experiment (Tables 4.4 and 4.5).
//!
//! The thesis solved "30 positions of the feet and the body of the robot" without listing them.
//! Ours are a fixed grid over the static walk's range of motion: the hip 1 cm below the
//! standing height, swayed 0 or ±1.5 cm sideways over the support foot, the foot 2 cm behind to
//! 2 cm ahead of the hip, on the ground or lifted 1 cm (the swing foot), flat and pointing
//! forward; the legs alternate, right first. Each is reachable (tested with the closed form).

use kokone_model::{Robot, Side};
use nalgebra::Isometry3;

/// One position: a leg and where its foot must be relative to the hip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// 1..=30, as in the thesis' tables.
    pub number: u32,
    /// The leg to solve.
    pub leg: Side,
    /// The hip in the world frame.
    pub world_from_hip: Isometry3<f64>,
    /// The foot in the world frame.
    pub world_from_foot: Isometry3<f64>,
}

impl Position {
    /// The foot in the hip frame: what the GA solves.
    pub fn hip_from_foot(&self) -> Isometry3<f64> {
        self.world_from_hip.inverse() * self.world_from_foot
    }
}

/// The 30 positions for `robot` (the hip heights are relative to its standing height).
pub fn thesis_experiment(robot: &Robot) -> Vec<Position> {
    let standing_m = robot.neutral_hip_height_m();
    let half_stance_m = robot.description().legs.left.base_in_hip_m[1];
    let forward_m = [-0.02, -0.01, 0.0, 0.01, 0.02];
    let sway_m = [0.0, 0.015, -0.015];
    let lift = [(0.01, 0.0), (0.01, 0.01)]; // (hip lowered, foot lifted)
    let mut out = Vec::with_capacity(30);
    for &(lower_m, lift_m) in &lift {
        for &sway in &sway_m {
            for &fwd in &forward_m {
                let k = out.len();
                let leg = if k % 2 == 0 { Side::Right } else { Side::Left };
                let foot_y = if leg == Side::Right { -half_stance_m } else { half_stance_m };
                out.push(Position {
                    number: k as u32 + 1,
                    leg,
                    world_from_hip: Isometry3::translation(0.0, sway, standing_m - lower_m),
                    world_from_foot: Isometry3::translation(fwd, foot_y, lift_m),
                });
            }
        }
    }
    out
}
