//! The statistics of a GA experiment (`kokone bench ga`): per position the final fitness'
//! mean, best, worst and standard deviation (the thesis' Tables 4.4 and 4.5), and over all
//! solves the convergence rate, generations and wall-time quantiles. The caller times the
//! solves; this only counts.

use std::time::Duration;

/// One timed solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solve {
    /// Its final fitness.
    pub fitness: f64,
    /// Whether it reached the target.
    pub converged: bool,
    /// Generations over all its runs.
    pub generations: u32,
    /// Whether the polish, not a generation, gave its joints.
    pub polished: bool,
    /// How long it took.
    pub wall: Duration,
}

/// The table of one variant: a row per position (up to 30; more are summed up only) and the
/// summary line, as Markdown.
pub fn table(title: &str, per_position: &[Vec<Solve>]) -> String {
    let mut s = format!("### GA {title}\n\n");
    // A row per position for the thesis' 30; a workspace of hundreds is summed up only.
    let rows = per_position.len() <= 30;
    if rows {
        s += "| position | mean | best | worst | std dev |\n|---:|---:|---:|---:|---:|\n";
    }
    let mut sums = [0.0; 4];
    for (i, solves) in per_position.iter().enumerate() {
        let f: Vec<f64> = solves.iter().map(|s| s.fitness).collect();
        let n = f.len() as f64;
        let mean = f.iter().sum::<f64>() / n;
        let best = f.iter().copied().fold(f64::INFINITY, f64::min);
        let worst = f.iter().copied().fold(0.0, f64::max);
        let sd = (f.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n).sqrt();
        for (acc, v) in sums.iter_mut().zip([mean, best, worst, sd]) {
            *acc += v;
        }
        if rows {
            s += &format!("| {} | {mean:.6} | {best:.6} | {worst:.6} | {sd:.6} |\n", i + 1);
        }
    }
    let m = per_position.len() as f64;
    let [mean, best, worst, sd] = sums.map(|x| x / m);
    let all: Vec<&Solve> = per_position.iter().flatten().collect();
    s += &if rows {
        format!("| **average** | {mean:.6} | {best:.6} | {worst:.6} | {sd:.6} |\n\n")
    } else {
        let f: Vec<f64> = all.iter().map(|s| s.fitness).collect();
        let worst = f.iter().copied().fold(0.0, f64::max);
        format!(
            "Final fitness over all solves: mean {:.6}, worst {worst:.6}.\n\n",
            f.iter().sum::<f64>() / f.len() as f64
        )
    };
    let converged = all.iter().filter(|s| s.converged).count();
    let polished = all.iter().filter(|s| s.converged && s.polished).count();
    let mut gens: Vec<u32> = all.iter().map(|s| s.generations).collect();
    gens.sort_unstable();
    let mut walls: Vec<Duration> = all.iter().map(|s| s.wall).collect();
    walls.sort();
    let q = |len: usize, p: f64| ((len as f64 - 1.0) * p).round() as usize;
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    s += &format!(
        "Converged (fitness ≤ target): {converged}/{} ({:.1}%; {polished} finished by the polish). Generations per solve: median {}, p90 {}, max {}. Wall time per solve: median {:.2} ms, p90 {:.2} ms, p99 {:.2} ms, max {:.2} ms.\n\n",
        all.len(),
        100.0 * converged as f64 / all.len() as f64,
        gens[q(gens.len(), 0.5)],
        gens[q(gens.len(), 0.9)],
        gens[gens.len() - 1],
        ms(walls[q(walls.len(), 0.5)]),
        ms(walls[q(walls.len(), 0.9)]),
        ms(walls[q(walls.len(), 0.99)]),
        ms(walls[walls.len() - 1]),
    );
    s
}
