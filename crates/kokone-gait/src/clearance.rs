//! Clearance of the feet between keyframes: what the board does between two poses is a linear
//! move of every servo's pulse, so the joints move linearly from one pose's angles to the next;
//! the foot on the ground stays where it is and the rest of the robot follows from it. Sampled
//! through every move, this gives the smallest gap between the two soles (seen from above) and
//! the lowest point of a lifted sole.

use kokone_model::{LegJoints, Robot, Side};
use nalgebra::{Isometry3, Point3};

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

/// The four corners of a sole (bottom face) in the world.
fn corners(robot: &Robot, world_from_foot: &Isometry3<f64>) -> [Point3<f64>; 4] {
    let foot = &robot.description().foot;
    let [cx, cy] = foot.sole_centre_in_foot_m;
    let (hx, hy) = (foot.length_m / 2.0, foot.width_m / 2.0);
    [(hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy)].map(|(dx, dy)| world_from_foot * Point3::new(cx + dx, cy + dy, 0.0))
}

/// Distance from `p` to the segment `a`–`b` in the plane.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let u = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    ((p[0] - a[0] - u * dx).powi(2) + (p[1] - a[1] - u * dy).powi(2)).sqrt()
}

/// Whether `p` lies inside the convex quadrilateral `q` (corners in order).
fn inside(p: [f64; 2], q: &[[f64; 2]; 4]) -> bool {
    let side = |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let s: Vec<f64> = (0..4).map(|i| side(q[i], q[(i + 1) % 4])).collect();
    s.iter().all(|&v| v >= 0.0) || s.iter().all(|&v| v <= 0.0)
}

/// The gap between two convex quadrilaterals in the plane; 0 or less when they overlap.
pub fn gap_m(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> f64 {
    if a.iter().any(|&p| inside(p, b)) || b.iter().any(|&p| inside(p, a)) {
        return 0.0;
    }
    let mut d = f64::INFINITY;
    for i in 0..4 {
        for &p in a {
            d = d.min(to_segment(p, b[i], b[(i + 1) % 4]));
        }
        for &p in b {
            d = d.min(to_segment(p, a[i], a[(i + 1) % 4]));
        }
    }
    d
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
            let soles = feet.map(|f| corners(robot, &f));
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
