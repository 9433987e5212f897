//! Closed-form inverse kinematics of one leg.
//!
//! The thesis' leg is hip roll (θ1) and hip yaw (θ2) meeting at the leg base, hip pitch (θ3)
//! `d2` below on the yaw axis, knee (θ4) and ankle pitch (θ5) parallel to it, ankle roll (θ6)
//! `a5` further on, and the sole `a6` below the roll axis. Because the three pitch axes are
//! parallel and the pitch plane contains the yaw axis, the problem decouples:
//!
//! 1. The target gives frame 6, hence the ankle-roll point `o5 = o6 − a6·x6` and the roll axis.
//! 2. The pitch axis is `p(θ6) = ±(sin θ6·x6 + cos θ6·y6)`; the pitch plane passes through the
//!    leg base, so `o5·p = 0`: `θ6 = atan2(−o5·y6, o5·x6)` (two roots, π apart).
//! 3. The yaw axis `z1(θ1)` must be perpendicular to `p`: `θ1 = atan2(p_y, p_x)` (two roots).
//! 4. `θ2` turns the hip pitch axis onto `p`; then `θ3, θ4, θ5` are a planar 3R chain whose last
//!    link direction `x5` is known: the classic two-link solution for `θ4` (two roots).
//!
//! Up to eight candidates; those inside the joint ranges are returned, verified by forward
//! kinematics. At full extension (`|cos θ4| = 1`) the cosine is clamped, so the stretched
//! standing pose solves exactly and never yields NaN.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Matrix3, Vector3};

use crate::description::LEG_JOINTS;
use crate::error::ModelError;
use crate::frames;
use crate::robot::{Leg, LegJoints};

/// Joint values closer than this to a limit are clamped onto it (round-off at the limits).
pub const RANGE_TOLERANCE_RAD: f64 = 1e-9;
/// A target this close beyond full extension counts as fully extended (round-off).
pub const REACH_TOLERANCE_M: f64 = 1e-12;
/// `1 − |cos θ4|` below this is a fully stretched (or folded) knee, see [`Leg::ik_all`].
const STRETCH_SNAP: f64 = 1e-14;
/// Forward-kinematics check of every candidate: position.
const VERIFY_TOLERANCE_M: f64 = 1e-9;
/// Forward-kinematics check of every candidate: orientation.
const VERIFY_TOLERANCE_RAD: f64 = 1e-9;

/// The in-range solutions of one IK problem (at most 8), without allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solutions {
    items: [LegJoints; 8],
    len: usize,
}

impl Solutions {
    /// The solutions as a slice.
    pub fn as_slice(&self) -> &[LegJoints] {
        &self.items[..self.len]
    }

    /// The solution nearest `reference` (sum of squared joint differences).
    pub fn nearest(&self, reference: &LegJoints) -> Option<LegJoints> {
        self.as_slice().iter().copied().min_by(|a, b| distance2(a, reference).total_cmp(&distance2(b, reference)))
    }

    fn push(&mut self, q: LegJoints) {
        if self.as_slice().iter().any(|s| distance2(s, &q) < 1e-18) {
            return;
        }
        self.items[self.len] = q;
        self.len += 1;
    }
}

fn distance2(a: &LegJoints, b: &LegJoints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Wraps `angle` into `[centre − π, centre + π)`.
fn wrap_near(angle: f64, centre: f64) -> f64 {
    angle - TAU * ((angle - centre + PI) / TAU).floor()
}

impl Leg {
    /// Checks that this leg has the structure the closed form relies on (the thesis' leg).
    pub fn check_analytic_structure(&self) -> Result<(), ModelError> {
        let r = &self.rows;
        let unsupported =
            |reason: &str| Err(ModelError::UnsupportedGeometry { leg: self.side, reason: reason.to_string() });
        let zero = |v: f64| v.abs() < 1e-12;
        let right_angle = |c: f64, s: f64| zero(c) && (s.abs() - 1.0).abs() < 1e-12;
        if !(zero(r[0].d_m) && zero(r[0].a_m) && zero(r[1].a_m)) {
            return unsupported("joints 1 and 2 must meet at the leg base (d1 = a1 = a2 = 0)");
        }
        if !(right_angle(r[0].cos_alpha, r[0].sin_alpha) && right_angle(r[1].cos_alpha, r[1].sin_alpha)) {
            return unsupported("alpha1 and alpha2 must be ±90°");
        }
        if !(zero(r[2].sin_alpha) && zero(r[3].sin_alpha) && r[2].cos_alpha > 0.0 && r[3].cos_alpha > 0.0) {
            return unsupported("joints 3, 4 and 5 must be parallel (alpha3 = alpha4 = 0)");
        }
        if !right_angle(r[4].cos_alpha, r[4].sin_alpha) {
            return unsupported("alpha5 must be ±90°");
        }
        if !(zero(r[5].sin_alpha) && r[5].cos_alpha > 0.0) {
            return unsupported("alpha6 must be 0");
        }
        if !(zero(r[2].d_m) && zero(r[3].d_m) && zero(r[4].d_m) && zero(r[5].d_m)) {
            return unsupported("d3 to d6 must be 0");
        }
        if zero(r[2].a_m) || zero(r[3].a_m) {
            return unsupported("the thigh and shank (a3, a4) must have a length");
        }
        Ok(())
    }

    /// Every in-range solution for the foot pose `hip_from_foot` (body convention).
    ///
    /// Errors: [`ModelError::Unreachable`] when no candidate reaches the pose (with how far it is
    /// outside the workspace), [`ModelError::JointOutOfRange`] when candidates reach it but each
    /// breaks a range (the least-violating candidate's worst joint).
    pub fn ik_all(&self, hip_from_foot: &Isometry3<f64>) -> Result<Solutions, ModelError> {
        self.check_analytic_structure()?;
        let target_dh = frames::body_pose_to_dh(hip_from_foot);
        let r6: Matrix3<f64> = target_dh.rotation.to_rotation_matrix().into_inner();
        let o6: Vector3<f64> = target_dh.translation.vector - self.base_in_hip_dh_m;
        self.ik_all_dh(&r6, &o6, hip_from_foot)
    }

    /// The in-range solution nearest `reference` (the previous configuration, or the neutral).
    pub fn ik_nearest(&self, hip_from_foot: &Isometry3<f64>, reference: &LegJoints) -> Result<LegJoints, ModelError> {
        let solutions = self.ik_all(hip_from_foot)?;
        solutions.nearest(reference).ok_or_else(|| unreachable!("ik_all never returns an empty set"))
    }

    fn ik_all_dh(
        &self,
        r6: &Matrix3<f64>,
        o6: &Vector3<f64>,
        hip_from_foot: &Isometry3<f64>,
    ) -> Result<Solutions, ModelError> {
        let rows = &self.rows;
        let (s2, s5) = (rows[1].sin_alpha.signum(), rows[4].sin_alpha.signum());
        let (a3, a4, a5, a6, d2) = (rows[2].a_m, rows[3].a_m, rows[4].a_m, rows[5].a_m, rows[1].d_m);
        let x6: Vector3<f64> = r6.column(0).into();
        let y6: Vector3<f64> = r6.column(1).into();
        let o5 = o6 - x6 * a6;
        let reference = self.neutral();

        let theta6_root = {
            let (u, v) = (o5.dot(&x6), o5.dot(&y6));
            if u.hypot(v) < 1e-12 { reference[5] } else { (-v).atan2(u) }
        };

        let mut solutions = Solutions { items: [[0.0; LEG_JOINTS]; 8], len: 0 };
        let mut closest_miss_m = f64::INFINITY;
        let mut best_violation: Option<(f64, ModelError)> = None;

        for theta6 in [theta6_root, theta6_root + PI] {
            let (st6, ct6) = theta6.sin_cos();
            // R5 = R6·Rz(−θ6).
            let x5 = x6 * ct6 - y6 * st6;
            let y5 = x6 * st6 + y6 * ct6;
            let p = y5 * s5; // the pitch axis z2 = z3 = z4
            let theta1_root = if p.x.hypot(p.y) < 1e-12 { reference[0] } else { p.y.atan2(p.x) };
            for theta1 in [theta1_root, theta1_root + PI] {
                let (r1, _) = rows[0].transform(theta1);
                let z1: Vector3<f64> = r1.column(2).into();
                let x1: Vector3<f64> = r1.column(0).into();
                let y1: Vector3<f64> = r1.column(1).into();
                let theta2 = (s2 * p.dot(&x1)).atan2(-s2 * p.dot(&y1));
                let (r2_local, _) = rows[1].transform(theta2);
                let r2 = r1 * r2_local;
                let x2: Vector3<f64> = r2.column(0).into();
                let y2: Vector3<f64> = r2.column(1).into();
                let o2 = z1 * d2;
                let phi = x5.dot(&y2).atan2(x5.dot(&x2)); // θ3 + θ4 + θ5
                let w = o5 - x5 * a5 - o2;
                let (wx, wy) = (w.dot(&x2), w.dot(&y2));
                let reach2 = wx * wx + wy * wy;
                let reach = reach2.sqrt();
                let max_reach = a3.abs() + a4.abs();
                let min_reach = (a3.abs() - a4.abs()).abs();
                if reach > max_reach + REACH_TOLERANCE_M || reach < min_reach - REACH_TOLERANCE_M {
                    let miss = if reach > max_reach { reach - max_reach } else { min_reach - reach };
                    closest_miss_m = closest_miss_m.min(miss);
                    continue;
                }
                let c4 = ((reach2 - a3 * a3 - a4 * a4) / (2.0 * a3 * a4)).clamp(-1.0, 1.0);
                // acos has an infinite slope at ±1: a round-off of 1e-16 in c4 would bend a
                // stretched knee by 1e-8 rad, so snap cosines that are 1 up to round-off.
                let theta4_root =
                    if 1.0 - c4.abs() < STRETCH_SNAP { if c4 > 0.0 { 0.0 } else { PI } } else { c4.acos() };
                for theta4 in [theta4_root, -theta4_root] {
                    let (s4, c4) = theta4.sin_cos();
                    let theta3 = wy.atan2(wx) - (a4 * s4).atan2(a3 + a4 * c4);
                    let theta5 = phi - theta3 - theta4;
                    let raw = [theta1, theta2, theta3, theta4, theta5, theta6];
                    match self.fit_ranges(&raw) {
                        Ok(q) => {
                            let (dp, dr) = frames::pose_error(&self.hip_from_foot(&q), hip_from_foot);
                            if dp < VERIFY_TOLERANCE_M && dr < VERIFY_TOLERANCE_RAD {
                                solutions.push(q);
                            }
                        }
                        Err((violation, error)) => {
                            if best_violation.as_ref().is_none_or(|(v, _)| violation < *v) {
                                best_violation = Some((violation, error));
                            }
                        }
                    }
                }
            }
        }
        if solutions.len > 0 {
            return Ok(solutions);
        }
        if let Some((_, error)) = best_violation {
            return Err(error);
        }
        Err(ModelError::Unreachable { leg: self.side, distance_m: closest_miss_m })
    }

    /// Wraps each angle into its range's neighbourhood and clamps round-off at the limits.
    /// On failure returns the total violation and the worst joint's error.
    fn fit_ranges(&self, raw: &LegJoints) -> Result<LegJoints, (f64, ModelError)> {
        let mut q = [0.0; LEG_JOINTS];
        let mut total = 0.0;
        let mut worst: Option<(f64, usize)> = None;
        for (i, joint) in self.joints.iter().enumerate() {
            let centre = 0.5 * (joint.min_rad + joint.max_rad);
            let angle = wrap_near(raw[i], centre);
            let violation = (joint.min_rad - angle).max(angle - joint.max_rad).max(0.0);
            q[i] = if violation <= RANGE_TOLERANCE_RAD { angle.clamp(joint.min_rad, joint.max_rad) } else { angle };
            if violation > RANGE_TOLERANCE_RAD {
                total += violation;
                if worst.is_none_or(|(v, _)| violation > v) {
                    worst = Some((violation, i));
                }
            }
        }
        match worst {
            None => Ok(q),
            Some((_, i)) => {
                let joint = &self.joints[i];
                Err((
                    total,
                    ModelError::JointOutOfRange {
                        joint: joint.name.clone(),
                        angle_rad: q[i],
                        min_rad: joint.min_rad,
                        max_rad: joint.max_rad,
                    },
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn wrap_near_keeps_angles_in_the_window() {
        assert!((wrap_near(3.0 * PI, 0.0) - -PI).abs() < 1e-12);
        assert!((wrap_near(-FRAC_PI_2, FRAC_PI_2) - -FRAC_PI_2).abs() < 1e-12);
        assert!((wrap_near(-3.0 * FRAC_PI_2, FRAC_PI_2) - FRAC_PI_2).abs() < 1e-12);
    }
}
