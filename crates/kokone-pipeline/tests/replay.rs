//! Replay in process: over a real pty to the emulator, the safety checks, the re-run inputs.

use std::collections::BTreeMap;
use std::io::Cursor;

use kokone_gait::{WalkParams, plan_walk};
use kokone_log::{Recorder, Recording, Topic};
use kokone_model::Robot;
use kokone_pipeline::replay::{self, ReplayError, ReplayOptions};
use kokone_pipeline::{NoControl, SessionConfig, record_header, run};
use kokone_ssc32::calibration::CalibrationFile;
use kokone_ssc32::emulator::PtyEmulator;
use kokone_ssc32::transport::FlowControl;
use kokone_ssc32::{Calibration, EmulatedPort, SerialPort, Transport};

fn walk_recording() -> Recording {
    let robot = Robot::kokone();
    let calibration = Calibration::kokone(robot.description()).unwrap();
    let plan = plan_walk(&robot, &WalkParams { cycles: 1, ..WalkParams::default() }).unwrap();
    let params = kokone_log::messages::PlanParams {
        source: "walk".into(),
        walk: None,
        targets_name: None,
        targets: None,
        keyframes: None,
        poses: plan.len() as u32,
        solver: "analytic".into(),
        ga: None,
        min_margin_m: 0.002,
        port: "emulator".into(),
        send_unconverged: false,
    };
    let mut recorder = Recorder::new(Cursor::new(Vec::new()), &BTreeMap::new()).unwrap();
    record_header(&mut recorder, &robot, &calibration, &params, 0).unwrap();
    let mut t = Transport::new(EmulatedPort::new());
    run(&robot, &calibration, &plan, None, &SessionConfig::default(), &mut recorder, Some(&mut t), &mut NoControl)
        .unwrap();
    kokone_log::read(&recorder.finish().unwrap().into_inner()).unwrap()
}

#[test]
fn replay_over_a_pty_sends_exactly_the_recorded_commands_in_order() {
    let rec = walk_recording();
    let robot = Robot::kokone();
    let calibration = Calibration::kokone(robot.description()).unwrap();
    replay::check_setup(&rec, &robot, &calibration).unwrap();
    let frames = replay::frames(&rec).unwrap();
    replay::check_frames(&frames, &calibration).unwrap();
    let scheduled = replay::schedule(&frames, &ReplayOptions { rate: 20.0, ..ReplayOptions::default() });
    assert_eq!(scheduled.len(), 17);
    let emulator = PtyEmulator::start().unwrap();
    let mut t = Transport::new(SerialPort::open(emulator.path(), FlowControl::None).unwrap());
    let mut recorder = Recorder::new(Cursor::new(Vec::new()), &BTreeMap::new()).unwrap();
    let jitter = replay::replay(&scheduled, &mut t, &mut recorder, 0, &mut NoControl).unwrap();
    // Wait until the emulator has read everything.
    let want: Vec<u8> = frames.iter().flat_map(|f| f.command.ascii.bytes()).collect();
    for _ in 0..100 {
        if emulator.board().received_bytes().len() >= want.len() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert_eq!(emulator.board().received_bytes(), want, "the emulator's log equals /ssc32/command, in order");
    assert!(emulator.board().errors().is_empty());
    assert_eq!(jitter.frames, 17);
    let out = kokone_log::read(&recorder.finish().unwrap().into_inner()).unwrap();
    assert_eq!(out.on(Topic::ReplayFrame).count(), 17);
    assert_eq!(out.on(Topic::Ssc32Command).count(), 17);
}

#[test]
fn rate_loop_start_and_end_shape_the_schedule() {
    let frames = replay::frames(&walk_recording()).unwrap();
    let all = replay::schedule(&frames, &ReplayOptions::default());
    assert_eq!(all.len(), 17);
    assert!((all[1].1 - 0.8).abs() < 1e-9);
    let fast = replay::schedule(&frames, &ReplayOptions { rate: 2.0, loops: 2, ..ReplayOptions::default() });
    assert_eq!(fast.len(), 34);
    assert!((fast[1].1 - 0.4).abs() < 1e-9);
    // The second pass starts after the first one's last move (16 × 0.8 s + 0.8 s), halved.
    assert!((fast[17].1 - 6.8).abs() < 1e-9, "{}", fast[17].1);
    let window = replay::schedule(&frames, &ReplayOptions { start_s: 1.6, end_s: 4.0, ..ReplayOptions::default() });
    assert_eq!(window.iter().map(|f| f.2.pose_index).collect::<Vec<_>>(), [2, 3, 4, 5]);
    assert_eq!(window[0].1, 0.0, "the window starts at once");
}

#[test]
fn frames_outside_the_current_limits_and_foreign_setups_are_refused() {
    let rec = walk_recording();
    let robot = Robot::kokone();
    let mut file: CalibrationFile = serde_json::from_str(kokone_ssc32::calibration::KOKONE_CALIBRATION_JSON).unwrap();
    let knee = file.servos.iter_mut().find(|s| s.joint == "right_knee_pitch").unwrap();
    knee.max_pulse_width_us = 1400;
    let narrow = Calibration::new(file, robot.description()).unwrap();
    assert!(matches!(replay::check_setup(&rec, &robot, &narrow), Err(ReplayError::Foreign { what: "calibration" })));
    let frames = replay::frames(&rec).unwrap();
    match replay::check_frames(&frames, &narrow) {
        Err(ReplayError::UnsafeFrame { pose_index: 0, problem }) => {
            assert!(
                problem.contains("right_knee_pitch (channel 3) would get 1481 µs, outside its limits [1000, 1400]"),
                "{problem}"
            )
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_recorded_plan_and_ik_stage_read_back() {
    let rec = walk_recording();
    let plan = replay::plan_from(&rec).unwrap();
    assert_eq!(plan.len(), 17);
    let original = plan_walk(&Robot::kokone(), &WalkParams { cycles: 1, ..WalkParams::default() }).unwrap();
    for (a, b) in plan.iter().zip(&original) {
        assert_eq!(a.world_from_hip, b.world_from_hip, "bit for bit through JSON");
        assert_eq!(a.world_from_left_foot, b.world_from_left_foot);
        assert_eq!(a.stability.margin_m, b.stability.margin_m);
    }
    let ik = replay::ik_from(&rec, plan.len()).unwrap();
    assert_eq!(ik.len(), 17);
    assert!(ik.iter().all(|g| g.solutions[0].solver == "analytic" && g.generations.is_empty()));
}
