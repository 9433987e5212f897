//! Sanity cases of the physics, each able to fail.

use kokone_model::Robot;
use kokone_sim::{Sim, SimOptions, hold};

fn run_with(pitch_deg: f64, seconds: f64, options: SimOptions) -> kokone_sim::Verdict {
    let robot = Robot::kokone();
    let mut sim = Sim::new(&robot, SimOptions { initial_pitch_rad: pitch_deg.to_radians(), ..options }).unwrap();
    hold(&mut sim, seconds)
}

fn run(pitch_deg: f64, seconds: f64) -> kokone_sim::Verdict {
    run_with(pitch_deg, seconds, SimOptions::default())
}

/// The default step (5 ms, one substep) against 1 ms × 4 substeps: the same verdicts, the
/// largest tilts within 0.5°.
#[test]
fn the_default_step_agrees_with_a_fine_one() {
    let fine = SimOptions { dt_s: 0.001, substeps: 4, ..SimOptions::default() };
    for (pitch, seconds) in [(0.0, 2.0), (5.0, 3.0), (20.0, 1.5)] {
        let (a, b) = (run(pitch, seconds), run_with(pitch, seconds, fine));
        assert_eq!(a.fell, b.fell, "{pitch}°: {a:?} vs {b:?}");
        if !a.fell {
            assert!((a.max_tilt_rad - b.max_tilt_rad).abs() < 0.5f64.to_radians(), "{pitch}°: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn the_neutral_stance_held_10_s_stays_up() {
    let v = run(0.0, 10.0);
    assert!(!v.fell, "{v:?}");
    assert!(v.max_tilt_rad < 3f64.to_radians(), "{v:?}");
}

#[test]
fn tilted_20_degrees_it_falls_within_a_second() {
    let v = run(20.0, 1.5);
    assert!(v.fell && v.fell_at_s.unwrap() <= 1.0, "{v:?}");
}

#[test]
fn tilted_5_degrees_it_recovers() {
    let v = run(5.0, 3.0);
    assert!(!v.fell, "{v:?}");
}

/// Commanded the droop-compensated angles (kokone_model::statics), the servos settle at the
/// planned ones: the steady error is a fraction of the uncompensated one.
#[test]
fn droop_compensation_brings_the_joints_to_the_plan() {
    let robot = Robot::kokone();
    // The walk's crouch: the hip 1.5 cm below standing, the feet flat under the hip joints.
    let hip = nalgebra::Isometry3::translation(0.0, 0.0, robot.neutral_hip_height_m() - 0.015);
    let plan = [kokone_model::Side::Right, kokone_model::Side::Left].map(|side| {
        let leg = robot.leg(side);
        let y =
            robot.description().legs.left.base_in_hip_m[1] * if side == kokone_model::Side::Right { -1.0 } else { 1.0 };
        let foot = hip.inverse() * nalgebra::Isometry3::translation(0.0, y, 0.0);
        leg.ik_nearest(&foot, &leg.neutral()).unwrap()
    });
    let settle = |command: [[f64; 6]; 2]| {
        let mut sim = Sim::new(&robot, SimOptions::default()).unwrap();
        let names: Vec<String> = sim.joint_names().iter().map(|s| s.to_string()).collect();
        let start = sim.joint_angles_rad();
        // Ramp to the command over a second, as the board would with a timed move.
        let steps = (1.0 / sim.options().dt_s) as usize;
        for n in 1..=steps {
            let u = n as f64 / steps as f64;
            for (i, name) in names.iter().enumerate() {
                sim.command(name, start[i] + u * (command[i / 6][i % 6] - start[i]));
            }
            sim.step();
        }
        let v = hold(&mut sim, 2.0);
        assert!(!v.fell);
        let measured = sim.joint_angles_rad();
        (0..12).map(|i| (measured[i] - plan[i / 6][i % 6]).abs()).fold(0.0, f64::max)
    };
    let stiffness = SimOptions::default().servo.stiffness_n_m_per_rad();
    let compensated = robot.droop_compensated(&hip, &plan, [0.5, 0.5], stiffness);
    let (plain, better) = (settle(plan), settle(compensated));
    assert!(plain > 1f64.to_radians(), "the servos droop without compensation: {plain}");
    assert!(better < plain / 3.0, "plain {plain} rad, compensated {better} rad");
}

/// The default servo is the description's, and a description without it is refused by name.
#[test]
fn the_servo_comes_from_the_robot_description() {
    let robot = Robot::kokone();
    assert_eq!(SimOptions::for_robot(&robot).unwrap(), SimOptions::default());
    let servo = robot.description().servo_model.clone();
    assert_eq!(kokone_sim::ServoModel::from_description(&servo).unwrap().stall_torque_n_m, 0.4119);
    let missing = kokone_model::description::ServoModel { full_torque_error_rad: None, ..servo };
    let e = kokone_sim::ServoModel::from_description(&missing).unwrap_err();
    assert!(e.to_string().contains("servo_model.full_torque_error_rad"), "{e}");
}
