//! The 30 fixed positions of the thesis' experiment (Tables 4.4 and 4.5).
//!
//! The thesis solved "30 positions of the feet and the body of the robot" without listing them.
//! Ours are a fixed grid over the static walk's range of motion: the hip 1 cm below the
//! standing height, swayed 0 or ±1.5 cm sideways over the support foot, the foot 2 cm behind to
//! 2 cm ahead of the hip, on the ground or lifted 1 cm (the swing foot), flat and pointing
//! forward; the legs alternate, right first. Each is reachable (tested with the closed form).
//!
//! [`workspace`] draws poses over the whole reachable workspace instead, for the experiment
//! beyond the walk's range.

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

/// The ChaCha8 stream of [`workspace`]'s draws ("pose" in ASCII).
pub const WORKSPACE_STREAM: u64 = 0x706f_7365;

/// `n` random reachable foot poses over the legs' whole workspace: each is the forward
/// kinematics of a configuration drawn uniformly inside the joint ranges (ChaCha8 from `seed`,
/// stream [`WORKSPACE_STREAM`]),
/// the legs alternating, right first; the hip upright at the origin of the world frame.
pub fn workspace(robot: &Robot, n: usize, seed: u64) -> Vec<Position> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    // A stream of its own: the GA draws its first population from stream 0 of its seed, and a
    // pose drawn from the same numbers would be solved by chance in generation 0.
    rng.set_stream(WORKSPACE_STREAM);
    (0..n)
        .map(|k| {
            let leg = if k % 2 == 0 { Side::Right } else { Side::Left };
            let joints = &robot.leg(leg).joints;
            let q: [f64; 6] = std::array::from_fn(|i| rng.random_range(joints[i].min_rad..=joints[i].max_rad));
            Position {
                number: u32::try_from(k + 1).unwrap_or(u32::MAX),
                leg,
                world_from_hip: Isometry3::identity(),
                world_from_foot: robot.leg(leg).hip_from_foot(&q),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn workspace_poses_are_seeded_and_reachable() {
        let robot = Robot::kokone();
        let poses = workspace(&robot, 300, 7);
        assert_eq!(poses, workspace(&robot, 300, 7), "same seed, same poses");
        assert_ne!(poses[0].world_from_foot, workspace(&robot, 1, 8)[0].world_from_foot);
        for p in &poses {
            let solutions = robot.leg(p.leg).ik_all(&p.hip_from_foot());
            assert!(solutions.is_ok_and(|s| !s.as_slice().is_empty()), "pose {} is reachable", p.number);
        }
    }
}
