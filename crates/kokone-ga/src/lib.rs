//! The thesis' genetic algorithm for one leg's inverse kinematics (chapter 4.6.2, Algorithms 1–3),
//! faithful to the text, deterministic for a seed, and observable generation by generation.
//!
//! - One individual is the six joint angles of a leg, real-valued, bounded by the joint ranges.
//! - Fitness (minimised) is the thesis' `‖A_mc⁻¹·A_Pie − A_C(θ)‖`: the **Frobenius norm** of the
//!   4×4 difference between the wanted and the reached foot pose in the hip DH frame, with lengths
//!   in **centimetres**, so that the thesis' threshold 0.001 keeps its meaning.
//! - Roulette-wheel proportional selection (De Jong) on a weight made from the fitness
//!   ([`RouletteWeight`]; default `1/fitness`).
//! - Two-point crossover with `p_c = 0.7`: two cut points drawn in `0..=6`, the genes between
//!   them swapped.
//! - Gaussian mutation, `p_m = 0.3` per gene: the gene is redrawn around the best individual's
//!   gene, `σ = 0.1` while the best fitness is ≥ 1.0, else `σ = best / 1.5`; clamped to the range.
//! - Elitism: the best individual survives unchanged into the next generation.
//! - Stop when the best fitness ≤ 0.001 or after 8000 generations; restart up to 5 times.
//!
//! Every parameter is a field of [`GaOptions`]. The RNG is ChaCha8 seeded from
//! [`GaOptions::seed`]: the same seed gives the same generations, bit for bit. No clock is read.
//! A solve that does not converge is a result ([`GaResult::converged`] false), not an error.
//!
//! [`positions`] holds the experiment's poses (the thesis' 30, or random ones over the whole
//! workspace) and [`experiment`] its statistics.

use kokone_model::{Leg, LegJoints, Side, frames};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

pub mod experiment;
mod operators;
pub mod positions;

pub use operators::{crossover_two_point, mutation_sigma, roulette_pick, roulette_weights};

/// Number of genes: the leg's joints.
pub const GENES: usize = kokone_model::LEG_JOINTS;

/// How a minimised fitness becomes a roulette weight (larger = more likely to be picked).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RouletteWeight {
    /// `w = 1 / max(f, 1e-12)`: selection pressure grows as the population converges.
    Reciprocal,
    /// `w = 1 / (1 + f)`: nearly uniform once all fitnesses are ≪ 1.
    ReciprocalOnePlus,
}

/// Every parameter of the GA. `Default` is the thesis' values plus our population size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaOptions {
    /// Individuals per generation (the thesis gives none; see BENCHMARKS.md for the choice).
    pub population_size: usize,
    /// Probability that a selected pair is crossed (thesis: 0.7).
    pub crossover_probability: f64,
    /// Probability that a gene is mutated (thesis: 0.3).
    pub mutation_probability: f64,
    /// Mutation σ (radians) while the best fitness is ≥ `sigma_switch_fitness` (thesis: 0.1).
    pub sigma_far_rad: f64,
    /// Best fitness below which σ = best / `sigma_divisor` (thesis: 1.0).
    pub sigma_switch_fitness: f64,
    /// Divisor of the adaptive σ (thesis: 1.5).
    pub sigma_divisor: f64,
    /// Stop when the best fitness is ≤ this (thesis: 0.001).
    pub target_fitness: f64,
    /// Generations per run before giving up (thesis: 8000).
    pub max_generations: u32,
    /// Restarts after a run that did not converge (thesis: up to 5).
    pub max_restarts: u32,
    /// Roulette weight of a fitness.
    pub roulette_weight: RouletteWeight,
    /// RNG seed.
    pub seed: u64,
}

impl Default for GaOptions {
    fn default() -> Self {
        GaOptions {
            population_size: 20,
            crossover_probability: 0.7,
            mutation_probability: 0.3,
            sigma_far_rad: 0.1,
            sigma_switch_fitness: 1.0,
            sigma_divisor: 1.5,
            target_fitness: 0.001,
            max_generations: 8000,
            max_restarts: 5,
            roulette_weight: RouletteWeight::Reciprocal,
            seed: 0,
        }
    }
}

/// What the GA reports after every generation (the recorder's `/ik/ga/generation`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GenerationReport {
    /// The caller's label of the pose being solved.
    pub pose_index: u32,
    /// Which leg.
    pub leg: Side,
    /// 0 for the first run, then 1..=max_restarts.
    pub restart: u32,
    /// Generation within this run, from 0.
    pub generation: u32,
    /// Best fitness of the generation.
    pub best_fitness: f64,
    /// Mean fitness of the generation.
    pub mean_fitness: f64,
    /// The best individual's joints.
    pub best_joints_rad: LegJoints,
}

/// Receives every generation's report. The GA knows nothing of MCAP; the recorder subscribes.
pub trait Observer {
    /// Called once per generation, after the fitness evaluation.
    fn generation(&mut self, report: &GenerationReport);
}

impl<F: FnMut(&GenerationReport)> Observer for F {
    fn generation(&mut self, report: &GenerationReport) {
        self(report)
    }
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn generation(&mut self, _: &GenerationReport) {}
}

/// The outcome of a solve: the best individual found, converged or not.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaResult {
    /// Best joints found.
    pub joints_rad: LegJoints,
    /// Their fitness (Frobenius norm, centimetres).
    pub fitness: f64,
    /// Position error of the foot, metres.
    pub position_error_m: f64,
    /// Orientation error of the foot (rotation angle), radians.
    pub orientation_error_rad: f64,
    /// Generations evaluated over all runs.
    pub generations: u32,
    /// Restarts used (0 if the first run converged).
    pub restarts: u32,
    /// Whether the fitness reached the target.
    pub converged: bool,
    /// Fitness evaluations over all runs.
    pub evaluations: u64,
}

/// The largest population a solve accepts (a population of 100 000 legs takes about 10 MB of
/// buffers; anything larger is a typo, not a search).
pub const MAX_POPULATION: usize = 100_000;

/// Invalid options: the only error of the GA (not converging is a result).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GaError {
    /// An option is outside its meaningful range.
    #[error("GA option {option} = {} is invalid: {expected}", kokone_model::Num(*value))]
    InvalidOption {
        /// The field of [`GaOptions`].
        option: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
}

impl GaOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<(), GaError> {
        let check = |option, value: f64, ok: bool, expected| {
            if ok { Ok(()) } else { Err(GaError::InvalidOption { option, value, expected }) }
        };
        check(
            "population_size",
            self.population_size as f64,
            (2..=MAX_POPULATION).contains(&self.population_size),
            "between 2 and 100000",
        )?;
        let p = |v: f64| (0.0..=1.0).contains(&v);
        check("crossover_probability", self.crossover_probability, p(self.crossover_probability), "in [0, 1]")?;
        check("mutation_probability", self.mutation_probability, p(self.mutation_probability), "in [0, 1]")?;
        check("sigma_far_rad", self.sigma_far_rad, self.sigma_far_rad > 0.0, "positive")?;
        check("sigma_divisor", self.sigma_divisor, self.sigma_divisor > 0.0, "positive")?;
        check("target_fitness", self.target_fitness, self.target_fitness >= 0.0, "non-negative")?;
        check("max_generations", self.max_generations as f64, self.max_generations >= 1, "at least 1")?;
        Ok(())
    }
}

/// The thesis' fitness: `‖T_wanted − T(θ)‖_F` with translations in centimetres.
#[inline]
pub fn fitness(wanted_r: &Matrix3<f64>, wanted_p_cm: &Vector3<f64>, leg: &Leg, q: &LegJoints) -> f64 {
    let (r, p) = leg.foot_in_hip_dh(q);
    let dr = (wanted_r - r).norm_squared();
    let dp = (wanted_p_cm - p * 100.0).norm_squared();
    (dr + dp).sqrt()
}

/// Reusable buffers: a solve allocates once, never per generation or individual.
#[derive(Debug, Clone, Default)]
struct Buffers {
    population: Vec<LegJoints>,
    next: Vec<LegJoints>,
    fitness: Vec<f64>,
    cumulative: Vec<f64>,
}

/// Solves one leg for the foot pose `hip_from_foot` (body convention, as `Leg::hip_from_foot`).
///
/// `pose_index` only labels the reports. The observer sees every generation of every run.
pub fn solve(
    leg: &Leg,
    hip_from_foot: &Isometry3<f64>,
    pose_index: u32,
    options: &GaOptions,
    observer: &mut dyn Observer,
) -> Result<GaResult, GaError> {
    options.validate()?;
    let wanted = frames::body_pose_to_dh(hip_from_foot);
    let wanted_r: Matrix3<f64> = wanted.rotation.to_rotation_matrix().into_inner();
    let wanted_p_cm = wanted.translation.vector * 100.0;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options.population_size;
    let mut buffers = Buffers {
        population: vec![[0.0; GENES]; n],
        next: vec![[0.0; GENES]; n],
        fitness: vec![0.0; n],
        cumulative: vec![0.0; n],
    };
    let mut best_overall: Option<(f64, LegJoints)> = None;
    let mut generations = 0u32;
    let mut evaluations = 0u64;
    let mut restarts = 0u32;
    for restart in 0..=options.max_restarts {
        restarts = restart;
        let (fit, q, gens) =
            run_once(leg, &wanted_r, &wanted_p_cm, pose_index, restart, options, &mut rng, &mut buffers, observer);
        generations += gens;
        evaluations += u64::from(gens) * n as u64;
        if best_overall.is_none_or(|(f, _)| fit < f) {
            best_overall = Some((fit, q));
        }
        if fit <= options.target_fitness {
            break;
        }
    }
    let (fitness, joints_rad) = best_overall.unwrap_or_else(|| unreachable!("at least one run"));
    let (position_error_m, orientation_error_rad) = frames::pose_error(&leg.hip_from_foot(&joints_rad), hip_from_foot);
    Ok(GaResult {
        joints_rad,
        fitness,
        position_error_m,
        orientation_error_rad,
        generations,
        restarts,
        converged: fitness <= options.target_fitness,
        evaluations,
    })
}

/// One run of Algorithm 1. Returns the best fitness, its joints and the generations evaluated.
#[allow(clippy::too_many_arguments, reason = "private; the pieces of one solve")]
fn run_once(
    leg: &Leg,
    wanted_r: &Matrix3<f64>,
    wanted_p_cm: &Vector3<f64>,
    pose_index: u32,
    restart: u32,
    options: &GaOptions,
    rng: &mut ChaCha8Rng,
    b: &mut Buffers,
    observer: &mut dyn Observer,
) -> (f64, LegJoints, u32) {
    let n = options.population_size;
    // Initialise: uniform inside the joint ranges.
    for individual in b.population.iter_mut() {
        for (gene, joint) in individual.iter_mut().zip(&leg.joints) {
            *gene = rng.random_range(joint.min_rad..=joint.max_rad);
        }
    }
    let mut generation = 0u32;
    loop {
        // Fitness of every individual.
        let mut best_i = 0;
        let mut sum = 0.0;
        for (i, individual) in b.population.iter().enumerate() {
            let f = fitness(wanted_r, wanted_p_cm, leg, individual);
            b.fitness[i] = f;
            sum += f;
            if f < b.fitness[best_i] {
                best_i = i;
            }
        }
        let best_fitness = b.fitness[best_i];
        let best = b.population[best_i];
        observer.generation(&GenerationReport {
            pose_index,
            leg: leg.side,
            restart,
            generation,
            best_fitness,
            mean_fitness: sum / n as f64,
            best_joints_rad: best,
        });
        generation += 1;
        if best_fitness <= options.target_fitness || generation >= options.max_generations {
            return (best_fitness, best, generation);
        }
        // Selection: roulette wheel over the fitness weights.
        roulette_weights(&b.fitness, options.roulette_weight, &mut b.cumulative);
        for slot in b.next.iter_mut() {
            *slot = b.population[roulette_pick(&b.cumulative, rng)];
        }
        // Crossover: consecutive pairs, two cut points, with p_c.
        for pair in b.next.chunks_exact_mut(2) {
            if rng.random_bool(options.crossover_probability) {
                let (first, second) = pair.split_at_mut(1);
                let cut_a = rng.random_range(0..=GENES);
                let cut_b = rng.random_range(0..=GENES);
                crossover_two_point(&mut first[0], &mut second[0], cut_a, cut_b);
            }
        }
        // Mutation: Gaussian around the best individual, adaptive σ.
        let sigma = mutation_sigma(best_fitness, options);
        for individual in b.next.iter_mut() {
            for (g, joint) in leg.joints.iter().enumerate() {
                if rng.random_bool(options.mutation_probability) {
                    let z: f64 = rng.sample(StandardNormal);
                    individual[g] = (best[g] + sigma * z).clamp(joint.min_rad, joint.max_rad);
                }
            }
        }
        // Elitism: the best survives unchanged.
        b.next[0] = best;
        std::mem::swap(&mut b.population, &mut b.next);
    }
}
