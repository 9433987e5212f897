//! Encoder and parser throughput, and the link's physical frame-rate limit:
//! `cargo bench -p kokone-ssc32`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kokone_model::RobotDescription;
use kokone_ssc32::protocol::Parser;
use kokone_ssc32::transport::BYTE_TIME;
use kokone_ssc32::{Calibration, EncodeOptions, encode};

/// Joint name and angle, as the encoder takes them.
type Frame<'a> = Vec<(&'a str, f64)>;

fn frames(robot: &RobotDescription) -> (Frame<'_>, Frame<'_>) {
    let legs: Frame = robot
        .legs
        .right
        .joints
        .iter()
        .chain(&robot.legs.left.joints)
        .map(|j| (j.name.as_str(), j.min_rad + 0.37 * (j.max_rad - j.min_rad)))
        .collect();
    let all: Vec<(&str, f64)> =
        robot.all_joints().map(|j| (j.name.as_str(), j.min_rad + 0.37 * (j.max_rad - j.min_rad))).collect();
    (legs, all)
}

fn ssc32(c: &mut Criterion) {
    let robot = RobotDescription::kokone();
    let calibration = Calibration::kokone(&robot).unwrap();
    let (legs, all) = frames(&robot);
    let options = EncodeOptions::timed(0.8);
    for (name, frame) in [("12 servos (legs)", &legs), ("22 servos (all)", &all)] {
        let bytes = encode(&calibration, frame, &[], &options).unwrap().bytes;
        let wire = BYTE_TIME * bytes.len() as u32;
        #[allow(clippy::print_stdout, reason = "the bench reports the link's physical limit")]
        {
            println!(
                "{name}: {} bytes per frame, {:.2} ms on the wire at 115200 8N1, at most {:.1} frames/s",
                bytes.len(),
                wire.as_secs_f64() * 1e3,
                1.0 / wire.as_secs_f64()
            );
        }
        let mut group = c.benchmark_group(format!("ssc32 {name}"));
        group.throughput(Throughput::Elements(1));
        group.bench_function("encode frame", |b| {
            b.iter(|| black_box(encode(&calibration, black_box(frame), &[], &options)))
        });
        let stream: Vec<u8> = bytes.iter().copied().cycle().take(bytes.len() * 100).collect();
        group.throughput(Throughput::Bytes(stream.len() as u64));
        group.bench_function("parse 100 frames", |b| {
            b.iter(|| {
                let mut parser = Parser::new();
                black_box(parser.push_all(black_box(&stream)))
            })
        });
        group.finish();
    }
}

criterion_group!(benches, ssc32);
criterion_main!(benches);
