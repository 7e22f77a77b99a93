//! Single-point crossover (recombination).

use rand::Rng;

use super::Offspring;

/// Single-point crossover at `cut` (1 <= cut <= L-1), in place: child 1 keeps genes 1..=cut of
/// parent 1 and takes genes cut+1..=L of parent 2, child 2 the reverse.
pub(super) fn single_point(first: &mut [f64], second: &mut [f64], cut: usize) {
    first[cut..].swap_with_slice(&mut second[cut..]);
}

/// Recombines consecutive pairs of the shuffled selection, each with probability Pc, by
/// [`single_point`] crossover with the cut point uniform in 1..=L-1.
///
/// An odd last individual is left alone, and with L = 1 nothing happens (and nothing is drawn).
/// A child keeps its cached objective unless the exchanged genes differed.
pub(super) fn recombine<R: Rng>(offspring: &mut [Offspring], probability: f64, rng: &mut R) {
    let genes = offspring.first().map_or(0, |child| child.genes.len());
    if genes < 2 {
        return;
    }
    for pair in offspring.chunks_exact_mut(2) {
        if let [first, second] = pair {
            if !rng.random_bool(probability) {
                continue;
            }
            let cut = rng.random_range(1..genes);
            let tails_differ = first.genes[cut..]
                .iter()
                .zip(&second.genes[cut..])
                .any(|(a, b)| a.to_bits() != b.to_bits());
            if tails_differ {
                single_point(&mut first.genes, &mut second.genes, cut);
                first.objective = None;
                second.objective = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn child(genes: &[f64], objective: f64) -> Offspring {
        Offspring {
            genes: genes.to_vec(),
            objective: Some(objective),
        }
    }

    #[test]
    fn single_point_exchanges_the_tails_after_the_cut() {
        let (mut a, mut b) = ([1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]);
        single_point(&mut a, &mut b, 1);
        assert_eq!((a, b), ([1.0, 6.0, 7.0, 8.0], [5.0, 2.0, 3.0, 4.0]));
        let (mut a, mut b) = ([1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]);
        single_point(&mut a, &mut b, 3);
        assert_eq!((a, b), ([1.0, 2.0, 3.0, 8.0], [5.0, 6.0, 7.0, 4.0]));
        // Two genes (Q, R): the only cut swaps R.
        let (mut q1r1, mut q2r2) = ([0.1, 0.2], [0.3, 0.4]);
        single_point(&mut q1r1, &mut q2r2, 1);
        assert_eq!((q1r1, q2r2), ([0.1, 0.4], [0.3, 0.2]));
    }

    #[test]
    fn certain_crossover_of_two_genes_swaps_r_in_every_pair_and_skips_an_odd_last() {
        let mut offspring = vec![
            child(&[0.1, 0.2], 1.0),
            child(&[0.3, 0.4], 2.0),
            child(&[0.5, 0.6], 3.0),
            child(&[0.7, 0.8], 4.0),
            child(&[0.9, 1.0], 5.0),
        ];
        recombine(&mut offspring, 1.0, &mut ChaCha8Rng::seed_from_u64(3));
        let genes: Vec<_> = offspring.iter().map(|c| c.genes.clone()).collect();
        assert_eq!(
            genes,
            [[0.1, 0.4], [0.3, 0.2], [0.5, 0.8], [0.7, 0.6], [0.9, 1.0]]
        );
        let cached: Vec<_> = offspring.iter().map(|c| c.objective).collect();
        assert_eq!(cached, [None, None, None, None, Some(5.0)]);
    }

    #[test]
    fn children_are_single_point_recombinations_of_their_parents() {
        let parents = [
            child(&[1.0, 2.0, 3.0, 4.0, 5.0], 1.0),
            child(&[6.0; 5], 2.0),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut cuts = [false; 5];
        for _ in 0..200 {
            let mut pair = parents.to_vec();
            recombine(&mut pair, 1.0, &mut rng);
            let cut = pair[0].genes.iter().position(|&g| g == 6.0);
            let cut = cut.expect("the second parent's tail was taken");
            cuts[cut] = true;
            assert_eq!(pair[0].genes[..cut], parents[0].genes[..cut]);
            assert_eq!(pair[1].genes[cut..], parents[0].genes[cut..]);
            assert!(pair[0].genes[cut..].iter().all(|&g| g == 6.0));
            assert!(pair[1].genes[..cut].iter().all(|&g| g == 6.0));
        }
        assert_eq!(cuts, [false, true, true, true, true], "cut points 1..=L-1");
    }

    #[test]
    fn no_crossover_single_gene_or_equal_tails_keep_the_cached_objectives() {
        let parents = vec![child(&[0.1, 0.2], 1.0), child(&[0.3, 0.4], 2.0)];
        let mut unchanged = parents.clone();
        recombine(&mut unchanged, 0.0, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(unchanged, parents);

        let single = vec![child(&[0.1], 1.0), child(&[0.3], 2.0)];
        let mut unchanged = single.clone();
        recombine(&mut unchanged, 1.0, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(unchanged, single);

        let equal_tails = vec![child(&[0.1, 0.2], 1.0), child(&[0.3, 0.2], 2.0)];
        let mut unchanged = equal_tails.clone();
        recombine(&mut unchanged, 1.0, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(unchanged, equal_tails);
    }
}
