//! Forward and closed-form inverse kinematics of one leg: `cargo bench -p kokone-model`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_model::{LegJoints, Robot, Side};
use rand::{Rng, SeedableRng};

fn configurations(robot: &Robot, n: usize) -> Vec<LegJoints> {
    let leg = robot.leg(Side::Right);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    (0..n).map(|_| std::array::from_fn(|i| rng.random_range(leg.joints[i].min_rad..=leg.joints[i].max_rad))).collect()
}

fn kinematics(c: &mut Criterion) {
    let robot = Robot::kokone();
    let leg = robot.leg(Side::Right);
    let qs = configurations(&robot, 1024);
    let feet: Vec<_> = qs.iter().map(|q| leg.hip_from_foot(q)).collect();
    let mut i = 0;
    c.bench_function("fk_foot_in_hip_dh (GA hot path, per leg)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(leg.foot_in_hip_dh(black_box(&qs[i])))
        })
    });
    c.bench_function("fk_hip_from_foot (isometry, per leg)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(leg.hip_from_foot(black_box(&qs[i])))
        })
    });
    c.bench_function("fk_all_frames (per leg)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(leg.frames(black_box(&qs[i])))
        })
    });
    let reference = leg.neutral();
    c.bench_function("ik_closed_form_nearest (per leg)", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(leg.ik_nearest(black_box(&feet[i]), &reference).ok())
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
