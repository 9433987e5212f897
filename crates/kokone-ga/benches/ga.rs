//! The GA's hot loop and whole solves: `cargo bench -p kokone-ga`.
//!
//! - the fitness of one individual (scalar FK) and of four at once (the SIMD batch);
//! - whole solves of Kokone's default and of the faithful preset, on one thread, cycling over
//!   64 random workspace poses (a new seed each iteration);
//! - a warm-started solve one 50 Hz tick of the walk away from the previous solution.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_ga::{GaOptions, NoObserver, fitness, fitness_x4, positions, solve, solve_from};
use kokone_model::{Robot, Side, frames};

fn ga(c: &mut Criterion) {
    let robot = Robot::kokone();
    let poses = positions::workspace(&robot, 64, 1);
    let p = poses[0];
    let leg = robot.leg(p.leg);
    let target = p.hip_from_foot();
    let wanted = frames::body_pose_to_dh(&target);
    let wanted_r = wanted.rotation.to_rotation_matrix().into_inner();
    let wanted_p_cm = wanted.translation.vector * 100.0;
    let q = leg.neutral();
    c.bench_function("ga_fitness/one individual", |b| {
        b.iter(|| black_box(fitness(&wanted_r, &wanted_p_cm, leg, black_box(&q))))
    });
    let q4 = [q, q, q, q];
    c.bench_function("ga_fitness/four individuals (x4)", |b| {
        b.iter(|| black_box(fitness_x4(&wanted_r, &wanted_p_cm, leg, black_box(&q4))))
    });
    let mut group = c.benchmark_group("ga_solve");
    group.sample_size(50);
    for (name, preset) in [("default", GaOptions::default()), ("faithful", GaOptions::faithful())] {
        let mut k = 0u64;
        group.bench_function(format!("{name}, workspace poses, one thread"), |b| {
            b.iter(|| {
                k += 1;
                let p = &poses[(k % 64) as usize];
                let options = GaOptions { seed: k, threads: 1, ..preset };
                black_box(solve(robot.leg(p.leg), &p.hip_from_foot(), 0, &options, &mut NoObserver))
            })
        });
    }
    // One 50 Hz tick of the walk: the previous tick's solution as the start.
    let plan = kokone_gait::plan_walk(&robot, &kokone_gait::WalkParams::default()).unwrap_or_default();
    let ticks = kokone_gait::interpolate(&plan, 50.0);
    let right = robot.leg(Side::Right);
    let solutions: Vec<_> =
        ticks.iter().filter_map(|t| right.ik_nearest(&t.hip_from_foot(Side::Right), &right.neutral()).ok()).collect();
    let mut k = 0usize;
    group.bench_function("default, warm start from the previous 50 Hz tick of the walk", |b| {
        b.iter(|| {
            k = (k + 1) % (ticks.len() - 1);
            let options = GaOptions { seed: k as u64, threads: 1, ..GaOptions::default() };
            let target = ticks[k + 1].hip_from_foot(Side::Right);
            black_box(solve_from(right, &target, 0, &options, Some(&solutions[k]), &mut NoObserver))
        })
    });
    group.finish();
}

criterion_group!(benches, ga);
criterion_main!(benches);
