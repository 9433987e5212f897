//! One GA solve of one leg, and the fitness evaluation it repeats: `cargo bench -p kokone-ga`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_ga::{GaOptions, NoObserver, fitness, positions, solve};
use kokone_model::{Robot, frames};

fn ga(c: &mut Criterion) {
    let robot = Robot::kokone();
    let ps = positions::thesis_experiment(&robot);
    let p = ps[0];
    let leg = robot.leg(p.leg);
    let target = p.hip_from_foot();
    let wanted = frames::body_pose_to_dh(&target);
    let wanted_r = wanted.rotation.to_rotation_matrix().into_inner();
    let wanted_p_cm = wanted.translation.vector * 100.0;
    let q = leg.neutral();
    c.bench_function("ga_fitness (one individual)", |b| {
        b.iter(|| black_box(fitness(&wanted_r, &wanted_p_cm, leg, black_box(&q))))
    });
    let mut seed = 0;
    let mut group = c.benchmark_group("ga_solve");
    group.sample_size(30);
    group.bench_function("position 1, thesis options, seeds 1000.., with restarts", |b| {
        b.iter(|| {
            seed += 1;
            black_box(solve(leg, &target, 1, &GaOptions { seed: 1000 + seed, ..GaOptions::default() }, &mut NoObserver))
        })
    });
    group.finish();
}

criterion_group!(benches, ga);
criterion_main!(benches);
