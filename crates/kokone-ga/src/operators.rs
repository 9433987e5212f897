//! The GA's operators, each a small pure function with its own tests.

use rand::Rng;

use crate::{GENES, GaOptions, RouletteWeight};

/// Fills `cumulative` with the running sum of the roulette weights of `fitness`.
pub fn roulette_weights(fitness: &[f64], weight: RouletteWeight, cumulative: &mut [f64]) {
    let mut total = 0.0;
    for (c, &f) in cumulative.iter_mut().zip(fitness) {
        total += match weight {
            RouletteWeight::Reciprocal => 1.0 / f.max(1e-12),
            RouletteWeight::ReciprocalOnePlus => 1.0 / (1.0 + f),
        };
        *c = total;
    }
}

/// Spins the wheel: index `i` comes out with probability `w_i / Σw`.
pub fn roulette_pick<R: Rng + ?Sized>(cumulative: &[f64], rng: &mut R) -> usize {
    let total = cumulative[cumulative.len() - 1];
    let spin = rng.random::<f64>() * total;
    // First slot whose running sum exceeds the spin.
    cumulative.partition_point(|&c| c <= spin).min(cumulative.len() - 1)
}

/// Two-point crossover: swaps genes `[min(a,b), max(a,b))` between the two individuals.
pub fn crossover_two_point(first: &mut [f64; GENES], second: &mut [f64; GENES], cut_a: usize, cut_b: usize) {
    let (lo, hi) = if cut_a <= cut_b { (cut_a, cut_b) } else { (cut_b, cut_a) };
    first[lo..hi].swap_with_slice(&mut second[lo..hi]);
}

/// The thesis' adaptive σ: `sigma_far_rad` while the best fitness is ≥ `sigma_switch_fitness`,
/// else `best / sigma_divisor`.
pub fn mutation_sigma(best_fitness: f64, options: &GaOptions) -> f64 {
    if best_fitness >= options.sigma_switch_fitness {
        options.sigma_far_rad
    } else {
        best_fitness / options.sigma_divisor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn roulette_frequencies_follow_the_weights() {
        // Fitness 1, 2, 4, 0.5 → reciprocal weights 1, 0.5, 0.25, 2 (sum 3.75).
        let fitness = [1.0, 2.0, 4.0, 0.5];
        let mut cumulative = [0.0; 4];
        roulette_weights(&fitness, RouletteWeight::Reciprocal, &mut cumulative);
        assert_eq!(cumulative, [1.0, 1.5, 1.75, 3.75]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let draws = 400_000;
        let mut counts = [0usize; 4];
        for _ in 0..draws {
            counts[roulette_pick(&cumulative, &mut rng)] += 1;
        }
        for (i, w) in [1.0, 0.5, 0.25, 2.0].iter().enumerate() {
            let expected = w / 3.75;
            let got = counts[i] as f64 / draws as f64;
            // 5 standard deviations of a binomial proportion.
            let sd = (expected * (1.0 - expected) / draws as f64).sqrt();
            assert!((got - expected).abs() < 5.0 * sd, "slot {i}: {got} vs {expected}");
        }
    }

    #[test]
    fn one_plus_weights_are_one_over_one_plus_f() {
        let mut cumulative = [0.0; 2];
        roulette_weights(&[0.0, 1.0], RouletteWeight::ReciprocalOnePlus, &mut cumulative);
        assert_eq!(cumulative, [1.0, 1.5]);
    }

    #[test]
    fn a_zero_fitness_dominates_but_stays_finite() {
        let mut cumulative = [0.0; 3];
        roulette_weights(&[0.0, 1.0, 1.0], RouletteWeight::Reciprocal, &mut cumulative);
        assert!(cumulative.iter().all(|c| c.is_finite()));
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        assert!((0..1000).all(|_| roulette_pick(&cumulative, &mut rng) == 0));
    }

    #[test]
    fn crossover_swaps_exactly_between_the_points() {
        let a0 = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let b0 = [10.0, 11.0, 12.0, 13.0, 14.0, 15.0];
        for (cut_a, cut_b) in [(1, 4), (4, 1)] {
            let (mut a, mut b) = (a0, b0);
            crossover_two_point(&mut a, &mut b, cut_a, cut_b);
            assert_eq!(a, [0.0, 11.0, 12.0, 13.0, 4.0, 5.0]);
            assert_eq!(b, [10.0, 1.0, 2.0, 3.0, 14.0, 15.0]);
        }
        let (mut a, mut b) = (a0, b0);
        crossover_two_point(&mut a, &mut b, 3, 3);
        assert_eq!((a, b), (a0, b0), "equal points swap nothing");
        crossover_two_point(&mut a, &mut b, 0, 6);
        assert_eq!((a, b), (b0, a0), "0 and 6 swap everything");
    }

    #[test]
    fn sigma_schedule_is_the_thesis() {
        let o = GaOptions::faithful();
        assert_eq!(mutation_sigma(5.0, &o), 0.1);
        assert_eq!(mutation_sigma(1.0, &o), 0.1, "≥ 1.0 keeps σ = 0.1");
        assert!((mutation_sigma(0.9, &o) - 0.6).abs() < 1e-15, "below 1.0, σ = f / 1.5 (even above 0.1)");
        assert!((mutation_sigma(0.003, &o) - 0.002).abs() < 1e-15);
        // Kokone's default divides by 15 (BENCHMARKS.md): a joint step of f/15 rad moves the foot
        // about f cm at the leg's ~15 cm lever arm.
        assert!((mutation_sigma(0.3, &GaOptions::default()) - 0.02).abs() < 1e-15);
    }
}
