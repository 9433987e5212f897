//! Simulation speed: `cargo bench -p kokone-sim`.
//!
//! - 10 s of the neutral stance (`Sim::step`, 2000 steps of 5 ms);
//! - the golden two-cycle walk (`recordings/walk-analytic.mcap`): its recorded bytes written to a
//!   `SimPort` at their recorded times, 20 s of robot time plus the 2 s settle, `/sim/*`
//!   serialised as in a session.
//!
//! - a walk's recorded bytes through an unrecorded `SimPort` (the physics and the board only,
//!   as a tuning trial runs it), and the same with one contact iteration a substep (rapier's
//!   default) instead of the default's 8: the recording `KOKONE_SIM_BENCH_RECORDING` names, by default
//!   `recordings/sim-walk-zmp.mcap`. `tools/sim_speed.py` gives it the 20-cycle walk and steps
//!   MuJoCo on the same commands in the same run.
//!
//! Robot seconds per wall second = simulated time ÷ the median.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_log::Topic;
use kokone_model::Robot;
use kokone_sim::{Sim, SimOptions, SimPort, hold};
use kokone_ssc32::{Calibration, Port};

fn sim(c: &mut Criterion) {
    let robot = Robot::kokone();
    let mut group = c.benchmark_group("sim");
    group.sample_size(10);
    group.bench_function("neutral stance, 10 s of robot time", |b| {
        b.iter(|| {
            let mut sim = Sim::new(&robot, SimOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            black_box(hold(&mut sim, 10.0))
        })
    });
    let golden = sends("../../recordings/walk-analytic.mcap");
    let calibration = Calibration::kokone(robot.description()).unwrap_or_else(|e| panic!("{e}"));
    group.bench_function("the golden two-cycle walk's bytes, 22 s of robot time", |b| {
        b.iter(|| {
            let mut port = SimPort::new(&robot, &calibration, SimOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            let mut records = 0;
            for (at, bytes) in &golden {
                port.wait(at.saturating_sub(port.now()));
                let _ = port.write_bytes(bytes);
                records += port.take_records(false).len();
            }
            records += port.take_records(true).len();
            black_box(records)
        })
    });
    let path = std::env::var("KOKONE_SIM_BENCH_RECORDING")
        .unwrap_or_else(|_| "../../recordings/sim-walk-zmp.mcap".to_string());
    let walk = sends(&path);
    let robot_s = walk.last().map_or(0.0, |(at, _)| at.as_secs_f64()) + SimOptions::default().settle_s;
    #[allow(clippy::print_stdout, reason = "the bench says which walk it steps and how long it is")]
    {
        println!("{path}: {} frames, {robot_s:.2} s of robot time with the settle", walk.len());
    }
    // The same with rapier's default of one contact iteration a substep: what the default's 8
    // cost (SimOptions::pgs_iterations).
    for (name, options) in [
        ("a walk's bytes, unrecorded (the physics and the board)", SimOptions::default()),
        ("a walk's bytes, unrecorded, 1 contact iteration", SimOptions { pgs_iterations: 1, ..SimOptions::default() }),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut port =
                    SimPort::new(&robot, &calibration, options).unwrap_or_else(|e| panic!("{e}")).unrecorded();
                for (at, bytes) in &walk {
                    port.wait(at.saturating_sub(port.now()));
                    let _ = port.write_bytes(bytes);
                }
                let _ = port.take_records(true);
                black_box(port.verdict())
            })
        });
    }
    group.finish();
}

/// A recording's SSC-32 sends and their times.
fn sends(path: &str) -> Vec<(Duration, Vec<u8>)> {
    let rec = kokone_log::read(&std::fs::read(path).unwrap_or_default()).unwrap_or_else(|e| panic!("{path}: {e}"));
    rec.on(Topic::Ssc32Tx)
        .filter_map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).ok()?;
            let bytes: Vec<u8> = serde_json::from_value(v["bytes"].clone()).ok()?;
            Some((Duration::from_nanos(m.log_time_ns), bytes))
        })
        .collect()
}

criterion_group!(benches, sim);
criterion_main!(benches);
