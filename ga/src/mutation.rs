//! Breeder GA mutation.

use rand::Rng;

use super::Offspring;

/// Settings of Breeder GA mutation.
#[derive(Clone, Copy, Debug)]
pub(super) struct Bga {
    /// Mutation probability Pm of each gene.
    pub probability: f64,
    /// Absolute mutation range (the fraction of `upper - lower` already applied).
    pub range: f64,
    /// Lower search bound; mutated genes are clipped to it.
    pub lower: f64,
    /// Upper search bound; mutated genes are clipped to it.
    pub upper: f64,
    /// Precision k: the smallest step is `range * 2^-(k-1)`.
    pub precision: u32,
}

impl Bga {
    /// Breeder GA mutation of every gene with probability Pm: `x' = x + s * range * delta`, with
    /// the sign s = +1 or -1 with probability 1/2 and [`delta`], clipped to the bounds.
    ///
    /// Clears the child's cached objective when a gene changed.
    pub(super) fn mutate<R: Rng>(&self, child: &mut Offspring, rng: &mut R) {
        for gene in &mut child.genes {
            if !rng.random_bool(self.probability) {
                continue;
            }
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let step = sign * self.range * delta(self.precision, rng);
            let mutated = (*gene + step).clamp(self.lower, self.upper);
            if mutated.to_bits() != gene.to_bits() {
                *gene = mutated;
                child.objective = None;
            }
        }
    }
}

/// Breeder GA step `delta = sum_{i=0}^{k-1} alpha_i 2^-i`, alpha_i = 1 with probability 1/k,
/// else 0: delta is 0 or in [2^-(k-1), 2 - 2^-(k-1)], and small steps are the likely ones.
pub(super) fn delta<R: Rng>(precision: u32, rng: &mut R) -> f64 {
    let probability = 1.0 / f64::from(precision);
    let mut weight = 1.0;
    let mut sum = 0.0;
    for _ in 0..precision {
        if rng.random_bool(probability) {
            sum += weight;
        }
        weight *= 0.5;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    const K: u32 = 16;

    #[test]
    fn delta_is_a_multiple_of_the_smallest_step_within_its_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let smallest = 0.5_f64.powi(K as i32 - 1);
        let draws: Vec<f64> = (0..20_000).map(|_| delta(K, &mut rng)).collect();
        for &d in &draws {
            assert!(d == 0.0 || (smallest..=2.0 - smallest).contains(&d), "{d}");
            assert_eq!((d / smallest).fract(), 0.0, "{d}");
        }
        let share = |pred: fn(f64) -> bool| {
            draws.iter().filter(|&&d| pred(d)).count() as f64 / draws.len() as f64
        };
        // P(delta = 0) = (1 - 1/k)^k = 0.356; P(delta >= 1) = P(alpha_0 = 1) = 1/k.
        assert!((share(|d| d == 0.0) - 0.356).abs() < 0.02);
        assert!((share(|d| d >= 1.0) - 1.0 / 16.0).abs() < 0.01);
        assert!(share(|d| d > 0.0 && d < 0.125) > share(|d| d >= 0.125));
    }

    #[test]
    fn precision_one_always_steps_by_the_whole_range() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        assert!((0..100).all(|_| delta(1, &mut rng) == 1.0));
    }

    #[test]
    fn mutated_genes_move_by_the_range_and_are_clipped_to_the_bounds() {
        let bga = Bga {
            probability: 1.0,
            range: 0.25,
            lower: 0.0,
            upper: 1.0,
            precision: 1, // delta = 1: x' = x +- 0.25
        };
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut moves = Vec::new();
        for _ in 0..200 {
            let mut child = Offspring {
                genes: vec![0.5, 0.9, 0.1],
                objective: Some(1.0),
            };
            bga.mutate(&mut child, &mut rng);
            assert_eq!(child.objective, None);
            assert!([0.25, 0.75].contains(&child.genes[0]), "{:?}", child.genes);
            assert!([0.65, 1.0].contains(&child.genes[1]), "{:?}", child.genes);
            assert!([0.0, 0.35].contains(&child.genes[2]), "{:?}", child.genes);
            moves.push(child.genes);
        }
        assert!(moves.iter().any(|g| g[1] == 1.0) && moves.iter().any(|g| g[1] == 0.65));
    }

    #[test]
    fn mutation_stays_in_bounds_and_keeps_the_cache_when_nothing_changed() {
        let bga = Bga {
            probability: 1.0,
            range: 0.1 * (0.1 - 1e-4),
            lower: 1e-4,
            upper: 0.1,
            precision: K,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (mut kept, mut changed) = (0, 0);
        for _ in 0..2_000 {
            let genes = vec![1e-4, 0.05, 0.1];
            let mut child = Offspring {
                genes: genes.clone(),
                objective: Some(1.0),
            };
            bga.mutate(&mut child, &mut rng);
            assert!(child.genes.iter().all(|g| (1e-4..=0.1).contains(g)));
            for (new, old) in child.genes.iter().zip(&genes) {
                assert!((new - old).abs() <= bga.range * 2.0);
            }
            if child.genes == genes {
                assert_eq!(child.objective, Some(1.0));
                kept += 1;
            } else {
                assert_eq!(child.objective, None);
                changed += 1;
            }
        }
        assert!(kept > 0 && changed > 0);
    }

    #[test]
    fn zero_probability_never_mutates() {
        let bga = Bga {
            probability: 0.0,
            range: 1.0,
            lower: 0.0,
            upper: 1.0,
            precision: K,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut child = Offspring {
            genes: vec![0.5; 8],
            objective: Some(3.0),
        };
        bga.mutate(&mut child, &mut rng);
        assert_eq!(child.genes, [0.5; 8]);
        assert_eq!(child.objective, Some(3.0));
    }
}
