//! Footsteps for a dynamic walk, and the ZMP reference they imply.
//!
//! A request (speed, number of steps, width, step time, double-support fraction) becomes a list
//! of [`Footstep`]s: where each foot lands and when. The reference zero-moment point rests on
//! the support foot's sole centre in single support and moves linearly from one support foot to
//! the next in double support; it starts and ends between the feet.

use serde::{Deserialize, Serialize};

use crate::GaitError;
use kokone_model::{Robot, Side};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// What the user asks of the walk (in a file, every field has a default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootstepRequest {
    /// Forward speed, m/s (step length = speed × step time).
    pub speed_m_s: f64,
    /// Steps (each a foot lifted and put down ahead).
    pub steps: u32,
    /// Distance between the feet's centres, sideways, m.
    pub step_width_m: f64,
    /// Time of one step (single and double support), s.
    pub step_time_s: f64,
    /// Share of a step spent on both feet.
    pub double_support_fraction: f64,
}

impl Default for FootstepRequest {
    /// The dynamic walk's (`ZmpWalkParams::default`): 30 steps at 5 cm/s in 0.2 s steps (1 cm
    /// long), 20% of each on both feet, the feet's centres 5 cm apart: 1 cm between the 4 cm
    /// soles. At the stance's 4.5 cm the 5 mm left between them closed where the servos droop
    /// more than the model says (servos softer, the robot heavier): the swing sole landed on the
    /// standing one's edge (BENCHMARKS.md, "Closed loop"). The 0.3 s steps of before stood in
    /// fewer random worlds and conditions, open and closed loop, in both engines (BENCHMARKS.md,
    /// "The default walk on 0.2 s steps").
    fn default() -> Self {
        FootstepRequest {
            speed_m_s: 0.05,
            steps: 30,
            step_width_m: 0.05,
            step_time_s: 0.2,
            double_support_fraction: 0.2,
        }
    }
}

impl FootstepRequest {
    /// The step length.
    pub fn step_length_m(&self) -> f64 {
        self.speed_m_s * self.step_time_s
    }

    /// Refuses values that have no meaning (the reach and the servos are checked later, by
    /// the planner, with their limits named).
    pub fn validate(&self) -> Result<(), GaitError> {
        let check = GaitError::check_parameter;
        check("speed_m_s", self.speed_m_s, self.speed_m_s >= 0.0, "a speed of at least 0")?;
        check("steps", f64::from(self.steps), (1..=10_000).contains(&self.steps), "1 to 10000 steps")?;
        check("step_width_m", self.step_width_m, self.step_width_m > 0.0, "a positive width")?;
        check("step_time_s", self.step_time_s, self.step_time_s > 0.0, "a positive time")?;
        check(
            "double_support_fraction",
            self.double_support_fraction,
            self.double_support_fraction > 0.0 && self.double_support_fraction < 1.0,
            "a fraction strictly between 0 and 1",
        )
    }
}

/// One foot put down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Footstep {
    /// 0: the feet where they start (both listed), then one per step.
    pub index: u32,
    /// Which foot.
    pub side: Side,
    /// Where its sole centre is on the floor, m (x forward, y left).
    pub position_m: [f64; 2],
    /// Its heading about the vertical through the sole centre, rad (0 along +x; a straight
    /// walk's are all 0).
    pub yaw_rad: f64,
    /// When it is down from, s (0 for the starting feet).
    pub down_from_s: f64,
}

/// The foot frame, level and facing forward, whose sole centre is at `sole_centre_m` (x, y on
/// the floor, z its height above it): where a footstep's foot is.
pub fn world_from_foot(robot: &Robot, sole_centre_m: [f64; 3]) -> Isometry3<f64> {
    world_from_foot_turned(robot, sole_centre_m, 0.0)
}

/// The foot frame whose sole centre is at `sole_centre_m` (z: its height above the floor),
/// level, turned `yaw_rad` about the vertical through the sole centre.
pub fn world_from_foot_turned(robot: &Robot, sole_centre_m: [f64; 3], yaw_rad: f64) -> Isometry3<f64> {
    let sole = robot.description().foot.sole_centre_in_foot_m;
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    Isometry3::from_parts(Translation3::new(sole_centre_m[0], sole_centre_m[1], sole_centre_m[2]), turn)
        * Isometry3::translation(-sole[0], -sole[1], 0.0)
}

/// The minimum-jerk profile `10τ³ − 15τ⁴ + 6τ⁵` at `tau` (clamped to [0, 1]): 0 to 1 with zero
/// velocity and acceleration at both ends.
pub fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Time on both feet before the first step and after the last: the preview controller starts
/// the centre of mass moving before the first step (a horizon's worth of reference ahead), and
/// it settles between the feet at the end.
pub const STANDING_S: f64 = 1.0;

/// The footsteps of a request: the two starting feet, then `steps` steps (the right foot
/// first), the last bringing the feet together; and the total time, with [`STANDING_S`] on both
/// feet at each end.
pub fn plan_footsteps(request: &FootstepRequest) -> Result<(Vec<Footstep>, f64), GaitError> {
    request.validate()?;
    let half = request.step_width_m / 2.0;
    let y = |side: Side| if side == Side::Right { -half } else { half };
    let length = request.step_length_m();
    let mut steps = vec![
        Footstep { index: 0, side: Side::Right, position_m: [0.0, y(Side::Right)], yaw_rad: 0.0, down_from_s: 0.0 },
        Footstep { index: 0, side: Side::Left, position_m: [0.0, y(Side::Left)], yaw_rad: 0.0, down_from_s: 0.0 },
    ];
    let mut x = [0.0, 0.0]; // right, left
    for k in 1..=request.steps {
        let side = if k % 2 == 1 { Side::Right } else { Side::Left };
        let i = usize::from(side == Side::Left);
        let other = x[1 - i];
        // The first step goes half a length ahead, the last alongside the other foot.
        x[i] = if k == request.steps {
            other
        } else if k == 1 {
            other + length / 2.0
        } else {
            other + length
        };
        let down = STANDING_S + request.step_time_s * f64::from(k);
        steps.push(Footstep { index: k, side, position_m: [x[i], y(side)], yaw_rad: 0.0, down_from_s: down });
    }
    let total = 2.0 * STANDING_S + request.step_time_s * f64::from(request.steps);
    Ok((steps, total))
}

/// The reference ZMP (x, y) at every `period_s` from 0 to `total_s`: between the feet at the
/// start; each step begins with double support (`double_support_fraction` of the step time,
/// moving onto the standing foot), then single support on it while the other swings.
pub fn zmp_reference(request: &FootstepRequest, steps: &[Footstep], total_s: f64, period_s: f64) -> Vec<[f64; 2]> {
    let n = (total_s / period_s).round() as usize + 1;
    let t_step = request.step_time_s;
    let t_double = t_step * request.double_support_fraction;
    let start = |s: &[Footstep]| -> [f64; 2] {
        let (r, l) = (s[0].position_m, s[1].position_m);
        [(r[0] + l[0]) / 2.0, (r[1] + l[1]) / 2.0]
    };
    // Support points in order: between the feet, then the foot that stands during each step.
    let mut points = vec![start(steps)];
    let mut latest = [steps[0].position_m, steps[1].position_m];
    for s in &steps[2..] {
        let i = usize::from(s.side == Side::Left);
        // While `s` swings, the other foot stands.
        points.push(latest[1 - i]);
        latest[i] = s.position_m;
    }
    let end = [(latest[0][0] + latest[1][0]) / 2.0, (latest[0][1] + latest[1][1]) / 2.0];
    points.push(end);
    let lerp = |a: [f64; 2], b: [f64; 2], u: f64| [a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])];
    let last_step_end = STANDING_S + t_step * (points.len() - 2) as f64;
    (0..n)
        .map(|k| {
            let t = k as f64 * period_s;
            if t < STANDING_S {
                return points[0];
            }
            // Step j (1-based) from STANDING_S + t_step·(j − 1); its first t_double moves the
            // ZMP from point j − 1 to point j. After the last step, one more transfer to the end.
            let (j, local) = if t < last_step_end {
                let j = ((t - STANDING_S) / t_step).floor() as usize + 1;
                (j, t - STANDING_S - t_step * (j - 1) as f64)
            } else {
                (points.len() - 1, t - last_step_end)
            };
            if local < t_double { lerp(points[j - 1], points[j], local / t_double) } else { points[j] }
        })
        .collect()
}

/// A swing foot's position at `tau` ∈ [0, 1] of its swing from `from` to `to` (floor points, m),
/// lifted `lift_m` at mid-swing: horizontally the minimum-jerk profile `10τ³ − 15τ⁴ + 6τ⁵`,
/// vertically `(4τ(1 − τ))^p × lift` (`p` = `lift_exponent`; at 3, `64 τ³ (1 − τ)³ × lift`,
/// position, velocity and acceleration are continuous and the velocity is zero at lift-off and
/// touch-down; at 2 or more the vertical velocity is zero there).
pub fn swing_foot(from: [f64; 2], to: [f64; 2], lift_m: f64, lift_exponent: f64, tau: f64) -> [f64; 3] {
    let t = tau.clamp(0.0, 1.0);
    let s = min_jerk(t);
    // At 3 the profile as it always was, to the last bit (goldens, seeded studies).
    let shape =
        if lift_exponent == 3.0 { 64.0 * (t * (1.0 - t)).powi(3) } else { (4.0 * t * (1.0 - t)).powf(lift_exponent) };
    let z = shape * lift_m;
    [from[0] + s * (to[0] - from[0]), from[1] + s * (to[1] - from[1]), z]
}

/// Where both feet are at time `t` (right, left; x, y, z in m): on the floor at their latest
/// footstep, or swinging ([`swing_foot`]) during their step's single support.
pub fn feet_at(
    request: &FootstepRequest,
    steps: &[Footstep],
    lift_m: f64,
    lift_exponent: f64,
    t: f64,
) -> [[f64; 3]; 2] {
    let t_step = request.step_time_s;
    let t_double = t_step * request.double_support_fraction;
    let mut feet = [steps[0].position_m, steps[1].position_m].map(|p| [p[0], p[1], 0.0]);
    for s in &steps[2..] {
        let i = usize::from(s.side == Side::Left);
        let lift_off = s.down_from_s - t_step + t_double;
        if t >= s.down_from_s {
            feet[i] = [s.position_m[0], s.position_m[1], 0.0];
        } else if t > lift_off {
            let from = [feet[i][0], feet[i][1]];
            feet[i] =
                swing_foot(from, s.position_m, lift_m, lift_exponent, (t - lift_off) / (s.down_from_s - lift_off));
        } else {
            break;
        }
    }
    feet
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request() -> FootstepRequest {
        FootstepRequest {
            speed_m_s: 0.1,
            steps: 6,
            step_width_m: 0.045,
            step_time_s: 0.3,
            double_support_fraction: 0.2,
        }
    }

    #[test]
    fn steps_alternate_and_advance_by_speed_times_step_time() {
        let (steps, total) = plan_footsteps(&request()).unwrap();
        assert_eq!(steps.len(), 8);
        assert!((total - 3.8).abs() < 1e-12, "1 s standing at each end and six 0.3 s steps");
        assert_eq!(steps[2].side, Side::Right);
        assert_eq!(steps[3].side, Side::Left);
        assert!((steps[2].position_m[0] - 0.015).abs() < 1e-12, "half a step first: {:?}", steps[2]);
        assert!((steps[3].position_m[0] - 0.045).abs() < 1e-12, "{:?}", steps[3]);
        let last = steps[7];
        assert!((last.position_m[0] - steps[6].position_m[0]).abs() < 1e-12, "the feet end together");
    }

    #[test]
    fn the_reference_is_continuous_and_on_the_standing_sole_in_single_support() {
        let r = request();
        let (steps, total) = plan_footsteps(&r).unwrap();
        let z = zmp_reference(&r, &steps, total, 0.01);
        assert_eq!(z.len(), 381);
        // Continuous: the largest move between two samples is a step's diagonal over the six
        // samples of a double support.
        let max_jump = z.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).fold(0.0, f64::max);
        let bound = r.step_length_m().hypot(r.step_width_m) / 6.0;
        assert!(max_jump <= bound + 1e-12, "{max_jump} vs {bound}");
        // During the first step (1.0–1.3 s) the right foot swings: after the double support
        // (0.06 s) the ZMP is on the left sole.
        let k = 120; // 1.2 s
        assert!((z[k][1] - 0.0225).abs() < 1e-12 && z[k][0].abs() < 1e-12, "{:?}", z[k]);
        assert!(z[0] == [0.0, 0.0] && z[99] == [0.0, 0.0], "standing between the feet for the first second");
        assert!(z[380][1].abs() < 1e-12 && (z[380][0] - steps[7].position_m[0]).abs() < 1e-12, "and at the end");
    }

    #[test]
    #[allow(clippy::print_stdout, reason = "the test prints BENCHMARKS.md's tracking table")]
    fn zmp_tracking_at_ten_centimetres_a_second() {
        // `cargo test -p kokone-gait zmp_tracking -- --nocapture` prints the table of
        // BENCHMARKS.md: the cart-table ZMP against the reference, per axis.
        use crate::preview::{PreviewParams, preview_gains};
        let req = FootstepRequest { steps: 20, ..request() };
        let (steps, total) = plan_footsteps(&req).unwrap();
        for r in [1e-6, 1e-8, 1e-9] {
            let params = PreviewParams { period_s: 0.02, com_height_m: 0.21, q_e: 1.0, r, preview_s: 1.0 };
            let gains = preview_gains(&params).unwrap();
            let z = zmp_reference(&req, &steps, total, params.period_s);
            let mut figures = Vec::new();
            for axis in 0..2 {
                let reference: Vec<f64> = z.iter().map(|v| v[axis]).collect();
                let e: Vec<f64> = gains.track(&reference).iter().zip(&reference).map(|(o, r)| o.zmp_m - r).collect();
                let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
                let max = e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                figures.push((rms, max));
            }
            println!(
                "R {r:e}: forward RMS {:.3} mm, max {:.3} mm; sideways RMS {:.3} mm, max {:.3} mm",
                figures[0].0 * 1e3,
                figures[0].1 * 1e3,
                figures[1].0 * 1e3,
                figures[1].1 * 1e3
            );
            if r <= 1e-9 {
                assert!(figures[1].0 <= 0.5e-3 && figures[0].0 <= 0.5e-3, "{figures:?}");
            }
            if r >= 1e-6 {
                assert!(figures[1].0 > 0.5e-3, "Kajita's R is too large at this scale: {figures:?}");
            }
        }
    }

    #[test]
    fn a_swing_starts_and_stops_at_rest_and_peaks_at_the_lift() {
        let (a, b) = ([0.0, -0.0225], [0.03, -0.0225]);
        assert_eq!(swing_foot(a, b, 0.01, 3.0, 0.0), [0.0, -0.0225, 0.0]);
        assert_eq!(swing_foot(a, b, 0.01, 3.0, 1.0), [0.03, -0.0225, 0.0]);
        let mid = swing_foot(a, b, 0.01, 3.0, 0.5);
        assert!((mid[2] - 0.01).abs() < 1e-15 && (mid[0] - 0.015).abs() < 1e-15, "{mid:?}");
        let h = 1e-6;
        for tau in [0.0, 1.0 - h] {
            let (p, q) = (swing_foot(a, b, 0.01, 3.0, tau), swing_foot(a, b, 0.01, 3.0, tau + h));
            let speed = ((q[0] - p[0]).hypot(q[2] - p[2])) / h;
            assert!(speed < 1e-6, "at rest at {tau}: {speed}");
        }
        // Never below the floor, never beyond its ends.
        for k in 0..=100 {
            let p = swing_foot(a, b, 0.01, 3.0, f64::from(k) / 100.0);
            assert!(p[2] >= 0.0 && (0.0..=0.03).contains(&p[0]), "{p:?}");
        }
    }

    #[test]
    fn the_lift_exponent_shapes_the_swing_and_keeps_its_peak() {
        let (a, b) = ([0.0, 0.0], [0.03, 0.0]);
        let at = |p: f64, tau: f64| swing_foot(a, b, 0.01, p, tau)[2];
        for p in [1.0, 2.0, 3.0, 4.5, 8.0] {
            assert!((at(p, 0.5) - 0.01).abs() < 1e-15, "peak at {p}");
            assert_eq!(at(p, 0.0), 0.0);
            assert_eq!(at(p, 1.0), 0.0);
            // (4·0.25·0.75)^p of the lift a quarter into the swing.
            assert!((at(p, 0.25) - 0.01 * 0.75f64.powf(p)).abs() < 1e-15, "{p}");
        }
        // Lower lifts sooner, higher keeps the foot low longer; 3 is the old profile exactly.
        assert!(at(1.5, 0.2) > at(3.0, 0.2) && at(3.0, 0.2) > at(6.0, 0.2));
        assert_eq!(at(3.0, 0.3), 64.0 * (0.3f64 * 0.7).powi(3) * 0.01);
    }

    #[test]
    fn the_feet_swing_one_at_a_time_and_land_on_their_footsteps() {
        let r = request();
        let (steps, total) = plan_footsteps(&r).unwrap();
        let period = 0.01;
        // The fastest swing: two step lengths in the 0.24 s of single support, at the
        // minimum-jerk profile's peak of 1.875 × the mean speed (4.7 mm in 10 ms), plus the lift.
        let bound = 1.875 * 2.0 * r.step_length_m() / 0.24 * period + 0.001;
        let mut previous = feet_at(&r, &steps, 0.01, 3.0, 0.0);
        for k in 1..=((total / period).round() as usize) {
            let t = k as f64 * period;
            let feet = feet_at(&r, &steps, 0.01, 3.0, t);
            assert!(feet[0][2] == 0.0 || feet[1][2] == 0.0, "one foot down at {t}: {feet:?}");
            for (f, p) in feet.iter().zip(&previous) {
                let moved = (f[0] - p[0]).hypot(f[2] - p[2]);
                assert!(moved < bound, "continuous at {t}: {moved} vs {bound}");
            }
            previous = feet;
        }
        let end = feet_at(&r, &steps, 0.01, 3.0, total);
        assert_eq!(end[0][..2], steps[6].position_m[..]);
        assert_eq!(end[1][..2], steps[7].position_m[..]);
    }

    #[test]
    fn meaningless_requests_are_refused_with_the_parameter_named() {
        for (bad, name) in [
            (FootstepRequest { speed_m_s: -0.1, ..request() }, "speed_m_s"),
            (FootstepRequest { steps: 0, ..request() }, "steps"),
            (FootstepRequest { step_time_s: 0.0, ..request() }, "step_time_s"),
            (FootstepRequest { double_support_fraction: 1.0, ..request() }, "double_support_fraction"),
        ] {
            match plan_footsteps(&bad) {
                Err(GaitError::InvalidParameter { parameter, .. }) => assert_eq!(parameter, name),
                other => panic!("{other:?}"),
            }
        }
    }
}
