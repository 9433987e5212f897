//! Trial speed: `cargo bench -p kokone-tune`.
//!
//! One trial of the default candidate (the dynamic walk at 5 cm/s, 30 steps of 0.2 s, balanced)
//! in 2 and in 10 worlds of seed 1 drawn from the default ranges, on 1 thread and on 2: each world
//! a whole session against its own simulated board, a fallen one ended at its fall. Trials per minute =
//! 60 s ÷ the median; the speed-up from 1 to 2 threads = the 1-thread median ÷ the 2-thread one
//! (when worlds differ in length — one falls early — the longest bounds the 2-thread time: the
//! 10-world trial is the fairer measure of the pool).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_model::Robot;
use kokone_ssc32::Calibration;
use kokone_tune::{Candidate, WorldRanges, trial};

fn trials(c: &mut Criterion) {
    let robot = Robot::kokone();
    let calibration = Calibration::kokone(robot.description()).unwrap_or_else(|e| panic!("{e}"));
    let candidate = Candidate { balance: Some(kokone_balance::BalanceParams::default()), ..Candidate::default() };
    let ranges = WorldRanges::default();
    let mut group = c.benchmark_group("trial");
    group.sample_size(10);
    for worlds in [2, 10] {
        for threads in [1, 2] {
            group.bench_function(format!("{worlds} worlds of the default balanced walk, {threads} thread(s)"), |b| {
                b.iter(|| black_box(trial(&robot, &calibration, &candidate, &ranges, worlds, 1, threads)))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, trials);
criterion_main!(benches);
