//! The dynamic walk, planned and recorded offline: `cargo bench -p kokone-pipeline`.
//!
//! 100 steps at the default 5 cm/s (32 s, 1 601 poses): footsteps, preview control, the hip
//! placed under the centre of mass tick by tick (`plan_zmp_walk`); then a session on the
//! emulator's virtual clock — closed-form IK for every tick, encoding, one streamed frame per
//! tick, everything recorded into memory. Aim: under 1 s.
//!
//! The steered walk planned a tick at a time (`Steer`, each tick cloning the footsteps a
//! second ahead for the preview) over as many ticks: 10 s ahead at 5 cm/s, 10 s turning at
//! 20°/s, 10 s sideways at 2 cm/s, then to rest. A live walk has 20 ms a tick.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::io::Cursor;

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_gait::{ZmpWalkParams, plan_zmp_walk};
use kokone_model::Robot;
use kokone_pipeline::{Header, NoControl, PlanParams, Session, SessionConfig, Solver};
use kokone_ssc32::{Calibration, EmulatedPort, MotionGuard, Transport};

fn zmp(c: &mut Criterion) {
    let robot = Robot::kokone();
    let calibration = Calibration::kokone(robot.description()).unwrap_or_else(|e| panic!("{e}"));
    let mut params = ZmpWalkParams::default();
    params.footsteps.steps = 100;
    let mut group = c.benchmark_group("zmp");
    group.sample_size(10);
    group.bench_function("plan a 100-step dynamic walk", |b| {
        b.iter(|| black_box(plan_zmp_walk(&robot, &params).unwrap_or_else(|e| panic!("{e}"))))
    });
    group.bench_function("plan, solve, encode, stream and record a 100-step dynamic walk offline", |b| {
        b.iter(|| {
            let walk = plan_zmp_walk(&robot, &params).unwrap_or_else(|e| panic!("{e}"));
            let plan_params = PlanParams::zmp(params, walk.poses.len(), &Solver::Analytic, "emulator".into(), false);
            let transport = Transport::new(EmulatedPort::new(), MotionGuard::new(&calibration));
            let config = SessionConfig { stream: true, droop_compensation: true, ..SessionConfig::default() };
            let header = Header::Session(&plan_params);
            let out = Cursor::new(Vec::new());
            let mut session =
                Session::start(&robot, &calibration, config, header, out, &BTreeMap::new(), Some(transport))
                    .unwrap_or_else(|e| panic!("{e}"));
            session.run(&walk.poses, None, &mut NoControl).unwrap_or_else(|e| panic!("{e}"));
            black_box(session.finish().unwrap_or_else(|e| panic!("{e}")).0.into_inner().len())
        })
    });
    group.bench_function("plan a steered walk tick by tick (32 s: ahead, turning, sideways, stop)", |b| {
        use kokone_gait::steer::{Steer, SteerLimits, VelocityCommand};
        let commands = [
            VelocityCommand { t_s: 0.0, vx_m_s: 0.05, vy_m_s: 0.0, wz_rad_s: 0.0 },
            VelocityCommand { t_s: 10.0, vx_m_s: 0.0, vy_m_s: 0.0, wz_rad_s: 20f64.to_radians() },
            VelocityCommand { t_s: 20.0, vx_m_s: 0.0, vy_m_s: 0.02, wz_rad_s: 0.0 },
            VelocityCommand::stop(30.0),
        ];
        b.iter(|| {
            let mut steer = Steer::new(&robot, &ZmpWalkParams::steered(), &SteerLimits::default())
                .unwrap_or_else(|e| panic!("{e}"));
            let mut next = 0;
            let mut ticks = 0u32;
            while ticks < 1601 {
                while next < commands.len() && commands[next].t_s <= steer.time_s() + 1e-9 {
                    steer.command(&commands[next]);
                    next += 1;
                }
                black_box(steer.tick().unwrap_or_else(|e| panic!("{e}")));
                ticks += 1;
            }
            ticks
        })
    });
    group.finish();
}

criterion_group!(benches, zmp);
criterion_main!(benches);
