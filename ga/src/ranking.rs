//! Linear ranking fitness assignment.

use std::cmp::Ordering;

/// Orders objective values from worst to best for minimisation: a larger value is worse and NaN
/// is worst of all; equal values (and any two NaNs) compare equal.
pub(super) fn by_merit(a: f64, b: f64) -> Ordering {
    match (a.is_nan(), b.is_nan()) {
        (true, true) => Ordering::Equal,
        (true, false) => Ordering::Less,
        (false, true) => Ordering::Greater,
        (false, false) if a > b => Ordering::Less,
        (false, false) if a < b => Ordering::Greater,
        (false, false) => Ordering::Equal,
    }
}

/// Linear ranking: with the Nind individuals sorted from worst (Pos = 1) to best (Pos = Nind),
/// `Fitness(Pos) = 2 - SP + 2 (SP - 1) (Pos - 1) / (Nind - 1)`.
///
/// Equal objectives share the mean fitness of their positions and NaN ranks worst. Returns the
/// fitness of each individual in input order; needs at least two objectives and SP in [1, 2].
pub(super) fn linear_ranking(objectives: &[f64], selective_pressure: f64) -> Vec<f64> {
    let mut worst_first: Vec<usize> = (0..objectives.len()).collect();
    worst_first.sort_by(|&a, &b| by_merit(objectives[a], objectives[b]));
    let slope = 2.0 * (selective_pressure - 1.0) / (objectives.len() - 1) as f64;
    let mut fitness = vec![0.0; objectives.len()];
    let mut below = 0; // individuals ranked below the current group: Pos - 1 of its first
    for group in worst_first.chunk_by(|&a, &b| by_merit(objectives[a], objectives[b]).is_eq()) {
        let positions = below..below + group.len();
        let shared = positions
            .map(|pos| 2.0 - selective_pressure + slope * pos as f64)
            .sum::<f64>()
            / group.len() as f64;
        for &individual in group {
            fitness[individual] = shared;
        }
        below += group.len();
    }
    fitness
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merit_orders_nan_and_larger_values_first() {
        assert_eq!(by_merit(f64::NAN, 1e300), Ordering::Less);
        assert_eq!(by_merit(1e300, f64::NAN), Ordering::Greater);
        assert_eq!(by_merit(f64::NAN, f64::NAN), Ordering::Equal);
        assert_eq!(by_merit(2.0, 1.0), Ordering::Less);
        assert_eq!(by_merit(1.0, 2.0), Ordering::Greater);
        assert_eq!(by_merit(-0.0, 0.0), Ordering::Equal);
        assert_eq!(by_merit(f64::INFINITY, 1.0), Ordering::Less);
    }

    #[test]
    fn distinct_objectives_get_the_linear_fitness_of_their_position() {
        // SP = 2, Nind = 5: Fitness(Pos) = 2 (Pos - 1) / 4 = 0, 0.5, 1, 1.5, 2.
        let fitness = linear_ranking(&[0.3, 0.1, 0.5, 0.2, 0.4], 2.0);
        assert_eq!(fitness, [1.0, 2.0, 0.0, 1.5, 0.5]);
        // SP = 1.5: Fitness(Pos) = 0.5 + (Pos - 1) / 4 = 0.5, 0.75, 1, 1.25, 1.5.
        let fitness = linear_ranking(&[0.3, 0.1, 0.5, 0.2, 0.4], 1.5);
        assert_eq!(fitness, [1.0, 1.5, 0.5, 1.25, 0.75]);
    }

    #[test]
    fn ties_share_the_mean_fitness_and_nan_ranks_worst() {
        // Worst to best: NaN (Pos 1), 3, 3 (Pos 2, 3), 1 (Pos 4), 0.5 (Pos 5).
        let fitness = linear_ranking(&[3.0, f64::NAN, 1.0, 3.0, 0.5], 2.0);
        assert_eq!(fitness, [0.75, 0.0, 1.5, 0.75, 2.0]);
        // Two NaNs tie for Pos 1 and 2: (0 + 0.5) / 2.
        let fitness = linear_ranking(&[f64::NAN, 1.0, f64::NAN, 2.0, 0.0], 2.0);
        assert_eq!(fitness, [0.25, 1.5, 0.25, 1.0, 2.0]);
    }

    #[test]
    fn all_equal_objectives_or_no_pressure_give_unit_fitness() {
        assert_eq!(linear_ranking(&[4.0; 4], 2.0), [1.0; 4]);
        assert_eq!(linear_ranking(&[4.0, 1.0, 2.0], 1.0), [1.0; 3]);
    }

    #[test]
    fn fitness_sums_to_the_population_size() {
        let objectives = [0.7, 0.1, 0.1, f64::NAN, 9.0, 0.3, 0.3, 0.3];
        for sp in [1.0, 1.3, 1.7, 2.0] {
            let total: f64 = linear_ranking(&objectives, sp).iter().sum();
            assert!(
                (total - objectives.len() as f64).abs() < 1e-12,
                "SP {sp}: {total}"
            );
        }
    }
}
