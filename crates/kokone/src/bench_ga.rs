//! `kokone bench ga`: the thesis' GA experiment (Tables 4.4 and 4.5), reproduced.

use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};

use crate::args::{SolverArg, SolverArgs};
use kokone_ga::experiment::{self, Solve};
use kokone_ga::{GaOptions, NoObserver, RouletteWeight, positions};
use kokone_model::Robot;

/// Solves the 30 fixed positions × `--runs` runs, without and then with restarts, and prints the
/// thesis' table (per position: mean, best, worst, standard deviation of the final fitness), the
/// convergence rate, generations and wall time per solve, and the closed-form solver's time on
/// the same poses. Run `i` of position `p` uses seed `--seed + 1000·p + i`.
#[derive(Debug, Args)]
pub struct BenchGaArgs {
    /// Runs per position (thesis: 30).
    #[arg(long, default_value_t = 30)]
    runs: u32,
    /// The GA: `--seed` is the first seed (default 1), `--population`, `--max-generations`;
    /// restarts are the experiment's (none, then 5).
    #[command(flatten)]
    solver: SolverArgs,
    /// Roulette weight of a fitness (default: the GA's default).
    #[arg(long, value_enum)]
    roulette: Option<RouletteArg>,
    /// Only the table with restarts.
    #[arg(long)]
    only_restarts: bool,
    /// Instead of the thesis' 30 positions, N random reachable poses over the legs' whole
    /// workspace (FK of random in-range joints, drawn from --seed).
    #[arg(long, value_name = "N")]
    workspace: Option<usize>,
}

pub fn bench_ga(robot: &Robot, args: &BenchGaArgs) -> anyhow::Result<ExitCode> {
    if args.runs == 0 {
        anyhow::bail!("--runs must be at least 1");
    }
    if args.solver.solver == Some(SolverArg::Analytic) || args.solver.max_restarts.is_some() {
        anyhow::bail!("bench ga runs the GA, without and then with 5 restarts: drop --solver and --max-restarts");
    }
    let mut base = args.solver.ga_options(GaOptions::default());
    let positions = match args.workspace {
        Some(0) => anyhow::bail!("--workspace must be at least 1 pose"),
        Some(n) => positions::workspace(robot, n, base.seed),
        None => positions::thesis_experiment(robot),
    };
    if let Some(r) = args.roulette {
        base.roulette_weight = r.into();
    }
    base.validate()?;
    let variants: &[(&str, u32)] = if args.only_restarts {
        &[("with restarts (5)", 5)]
    } else {
        &[("without restarts", 0), ("with restarts (5)", 5)]
    };
    let total = positions.len() as u64 * u64::from(args.runs) * variants.len() as u64;
    let bar = crate::control::bar(total, "{bar:40} {pos}/{len} solves, {elapsed} (eta {eta})", args.solver.progress);
    let mut out = String::new();
    out += &format!(
        "GA experiment: {} {} × {} runs, population {}, roulette {:?}, p_c {}, p_m {}, target {}, {} generations max\n\n",
        positions.len(),
        if args.workspace.is_some() { "random workspace poses" } else { "positions" },
        args.runs,
        base.population_size,
        base.roulette_weight,
        base.crossover_probability,
        base.mutation_probability,
        base.target_fitness,
        base.max_generations
    );
    let mut all_walls = Vec::new();
    for &(title, restarts) in variants {
        let options = GaOptions { max_restarts: restarts, ..base };
        let mut per_position = Vec::new();
        for p in &positions {
            let leg = robot.leg(p.leg);
            let target = p.hip_from_foot();
            let mut solves = Vec::new();
            for run in 0..args.runs {
                let seed = base.seed + 1000 * u64::from(p.number) + u64::from(run);
                let start = Instant::now();
                let result = kokone_ga::solve(leg, &target, p.number, &GaOptions { seed, ..options }, &mut NoObserver)?;
                let wall = start.elapsed();
                solves.push(Solve {
                    fitness: result.fitness,
                    converged: result.converged,
                    generations: result.generations,
                    wall,
                });
                bar.inc(1);
            }
            per_position.push(solves);
        }
        out += &experiment::table(title, &per_position);
        all_walls.extend(per_position.iter().flatten().filter(|_| restarts > 0).map(|s| s.wall));
    }
    bar.finish_and_clear();
    // The closed-form solver on the same poses, for the ratio.
    let repeats = 2000;
    let mut cf = Vec::new();
    for p in &positions {
        let leg = robot.leg(p.leg);
        let target = p.hip_from_foot();
        let start = Instant::now();
        for _ in 0..repeats {
            std::hint::black_box(leg.ik_nearest(std::hint::black_box(&target), &leg.neutral()))?;
        }
        cf.push(start.elapsed() / repeats);
    }
    cf.sort();
    let cf_median = cf[cf.len() / 2];
    if !all_walls.is_empty() {
        all_walls.sort();
        let ga_median = all_walls[all_walls.len() / 2];
        out += &format!(
            "Closed-form IK on the same poses: median {:.3} µs per leg ({repeats} repeats each); GA with restarts, median {:.3} ms per leg: ratio GA / closed form = {:.0}×\n",
            cf_median.as_secs_f64() * 1e6,
            ga_median.as_secs_f64() * 1e3,
            ga_median.as_secs_f64() / cf_median.as_secs_f64()
        );
    }
    crate::io::print(&out)?;
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RouletteArg {
    /// Weight 1/fitness.
    Reciprocal,
    /// Weight 1/(1 + fitness).
    ReciprocalOnePlus,
}

impl From<RouletteArg> for RouletteWeight {
    fn from(r: RouletteArg) -> Self {
        match r {
            RouletteArg::Reciprocal => RouletteWeight::Reciprocal,
            RouletteArg::ReciprocalOnePlus => RouletteWeight::ReciprocalOnePlus,
        }
    }
}
