//! Clearance of the feet between keyframes: what the board does between two poses is a linear
//! move of every servo's pulse, so the joints move linearly from one pose's angles to the next;
//! the foot on the ground stays where it is and the rest of the robot follows from it. Sampled
//! through every move, this gives the smallest gap between the two soles (seen from above) and
//! the lowest point of a lifted sole.

use kokone_model::{LegJoints, Robot, Side};
use nalgebra::Point3;

use crate::stability::{convex_hull, signed_margin, sole_corners_3d};
use crate::{PlannedPose, Support};

/// Samples per move.
const SAMPLES: usize = 16;

/// The worst clearance over a plan's moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// The smallest gap between the two soles seen from above, metres (negative: they overlap).
    pub min_gap_m: f64,
    /// The move (the index of the pose it goes to) where it is.
    pub min_gap_pose: u32,
    /// The lowest point of a sole that is not on the ground (moving or lifted), metres above
    /// the floor (negative: the plan drives it into the floor).
    pub min_swing_height_m: f64,
    /// The move where that is.
    pub min_swing_pose: u32,
}

fn lerp(a: &LegJoints, b: &LegJoints, u: f64) -> LegJoints {
    std::array::from_fn(|i| a[i] + u * (b[i] - a[i]))
}

/// The gap between two convex polygons in the plane (any vertex order); 0 when they overlap.
/// The closest points of two disjoint convex polygons include a vertex of one of them.
pub fn gap_m(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let (ha, hb) = (convex_hull(a), convex_hull(b));
    let mut d = f64::INFINITY;
    for (points, hull) in [(a, &hb), (b, &ha)] {
        for &p in points {
            d = d.min(-signed_margin(hull, p));
        }
    }
    d.max(0.0)
}

/// The clearance of `plan`'s moves, each joint moving linearly in time (the board's group
/// move), the reference foot (the one on the ground at both ends, the right one when both
/// are) where the plan puts it.
pub fn clearance(robot: &Robot, plan: &[PlannedPose]) -> Clearance {
    let mut worst =
        Clearance { min_gap_m: f64::INFINITY, min_gap_pose: 0, min_swing_height_m: f64::INFINITY, min_swing_pose: 0 };
    let on_ground = |p: &PlannedPose, side: Side| match p.support {
        Support::Double => true,
        Support::Right => side == Side::Right,
        Support::Left => side == Side::Left,
    };
    for pair in plan.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let reference = if on_ground(a, Side::Right) && on_ground(b, Side::Right) { Side::Right } else { Side::Left };
        let k = usize::from(reference == Side::Left);
        let world_from_reference = b.world_from_foot(reference);
        for s in 0..=SAMPLES {
            let u = s as f64 / SAMPLES as f64;
            let joints = [
                lerp(&a.stability.joints_rad[0], &b.stability.joints_rad[0], u),
                lerp(&a.stability.joints_rad[1], &b.stability.joints_rad[1], u),
            ];
            let hip_from_reference = robot.leg(reference).hip_from_foot(&joints[k]);
            let world_from_hip = world_from_reference * hip_from_reference.inverse();
            let feet = Side::BOTH
                .map(|side| world_from_hip * robot.leg(side).hip_from_foot(&joints[usize::from(side == Side::Left)]));
            let soles = feet.map(|f| sole_corners_3d(robot, &f));
            let flat = |c: &[Point3<f64>; 4]| c.map(|p| [p.x, p.y]);
            let gap = gap_m(&flat(&soles[0]), &flat(&soles[1]));
            if gap < worst.min_gap_m {
                worst.min_gap_m = gap;
                worst.min_gap_pose = b.index;
            }
            for (side, sole) in Side::BOTH.iter().zip(&soles) {
                if *side != reference && !(on_ground(a, *side) && on_ground(b, *side)) {
                    let low = sole.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
                    if low < worst.min_swing_height_m {
                        worst.min_swing_height_m = low;
                        worst.min_swing_pose = b.index;
                    }
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_between_rectangles() {
        let a = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let b = [[0.0, 1.5], [1.0, 1.5], [1.0, 2.5], [0.0, 2.5]];
        assert!((gap_m(&a, &b) - 0.5).abs() < 1e-12);
        let c = [[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5]];
        assert_eq!(gap_m(&a, &c), 0.0, "overlapping");
        let d = [[2.0, 2.0], [3.0, 2.0], [3.0, 3.0], [2.0, 3.0]];
        assert!((gap_m(&a, &d) - 2f64.sqrt()).abs() < 1e-12, "corner to corner");
    }
}
