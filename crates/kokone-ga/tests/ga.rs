//! The GA solver end to end: convergence, determinism, elitism, observer reports.

use kokone_ga::{GaOptions, GenerationReport, NoObserver, positions, solve};
use kokone_model::{Robot, Side};

fn example3_right() -> (Robot, nalgebra::Isometry3<f64>) {
    let robot = Robot::kokone();
    let q = [90.0f64, 90.0, 134.0, -64.0, 20.0, 0.0].map(f64::to_radians);
    let foot = robot.leg(Side::Right).hip_from_foot(&q);
    (robot, foot)
}

fn record(options: &GaOptions) -> Vec<GenerationReport> {
    let (robot, foot) = example3_right();
    let mut reports = Vec::new();
    solve(robot.leg(Side::Right), &foot, 3, options, &mut |r: &GenerationReport| reports.push(*r)).unwrap();
    reports
}

#[test]
fn converges_on_the_thesis_example() {
    let (robot, foot) = example3_right();
    let leg = robot.leg(Side::Right);
    let result = solve(leg, &foot, 0, &GaOptions { seed: 42, ..GaOptions::default() }, &mut NoObserver).unwrap();
    assert!(result.converged, "{result:?}");
    assert!(result.fitness <= 0.001);
    assert!(result.position_error_m < 1e-4, "fitness 0.001 cm-scale is well under 0.1 mm: {result:?}");
    assert!(leg.check_range(&result.joints_rad).is_ok());
}

#[test]
fn same_seed_same_generations_different_seed_different() {
    let a = record(&GaOptions { seed: 7, ..GaOptions::default() });
    let b = record(&GaOptions { seed: 7, ..GaOptions::default() });
    assert!(!a.is_empty());
    assert_eq!(a, b, "bit-identical per-generation sequence for one seed");
    let c = record(&GaOptions { seed: 8, ..GaOptions::default() });
    assert_ne!(a, c);
    assert_ne!(a[0].best_fitness, c[0].best_fitness, "different initial populations");
}

#[test]
fn elitism_never_loses_the_best_within_a_run() {
    let reports = record(&GaOptions { seed: 11, ..GaOptions::default() });
    for pair in reports.windows(2) {
        if pair[1].restart == pair[0].restart {
            assert!(pair[1].best_fitness <= pair[0].best_fitness, "{:?} -> {:?}", pair[0], pair[1]);
        }
    }
    let last = reports.last().unwrap();
    assert_eq!(last.pose_index, 3);
    assert_eq!(last.leg, Side::Right);
    assert!(reports.iter().all(|r| r.mean_fitness >= r.best_fitness));
}

#[test]
fn not_converging_is_a_result_with_restarts_and_the_best_found() {
    let (robot, foot) = example3_right();
    let options =
        GaOptions { seed: 1, max_generations: 5, max_restarts: 2, target_fitness: 0.0, ..GaOptions::default() };
    let mut reports = Vec::new();
    let result =
        solve(robot.leg(Side::Right), &foot, 0, &options, &mut |r: &GenerationReport| reports.push(*r)).unwrap();
    assert!(!result.converged);
    assert_eq!(result.restarts, 2);
    assert_eq!(result.generations, 15);
    assert_eq!(reports.len(), 15);
    assert_eq!(reports.iter().map(|r| r.restart).max(), Some(2));
    let best_reported = reports.iter().map(|r| r.best_fitness).fold(f64::INFINITY, f64::min);
    assert_eq!(result.fitness, best_reported, "the result is the best of all runs");
}

#[test]
fn invalid_options_are_an_error() {
    let (robot, foot) = example3_right();
    let options = GaOptions { population_size: 1, ..GaOptions::default() };
    let err = solve(robot.leg(Side::Right), &foot, 0, &options, &mut NoObserver).unwrap_err();
    assert!(err.to_string().contains("population_size"));
}

#[test]
fn the_experiment_positions_are_thirty_and_reachable() {
    let robot = Robot::kokone();
    let ps = positions::thesis_experiment(&robot);
    assert_eq!(ps.len(), 30);
    for p in &ps {
        robot.leg(p.leg).ik_all(&p.hip_from_foot()).unwrap_or_else(|e| panic!("position {}: {e}", p.number));
    }
}
