//! Fitness-based reinsertion.

use super::ranking::by_merit;
use super::Individual;

/// Fitness-based reinsertion: the Nsel offspring replace the Nsel worst parents (NaN worst), so
/// the best Nind - Nsel parents survive unchanged (elitism). Needs Nsel <= Nind.
pub(super) fn reinsert(population: &mut [Individual], offspring: Vec<Individual>) {
    debug_assert!(offspring.len() <= population.len());
    let mut worst_first: Vec<usize> = (0..population.len()).collect();
    worst_first.sort_by(|&a, &b| by_merit(population[a].objective, population[b].objective));
    for (slot, child) in worst_first.into_iter().zip(offspring) {
        population[slot] = child;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn individual(gene: f64, objective: f64) -> Individual {
        Individual {
            genes: vec![gene],
            objective,
        }
    }

    fn objectives(population: &[Individual]) -> Vec<f64> {
        population.iter().map(|i| i.objective).collect()
    }

    #[test]
    fn offspring_replace_the_worst_parents_and_the_elite_survives() {
        let mut population = vec![
            individual(0.0, 5.0),
            individual(1.0, 1.0),
            individual(2.0, f64::NAN),
            individual(3.0, 3.0),
            individual(4.0, 2.0),
        ];
        let offspring = vec![
            individual(10.0, 10.0),
            individual(11.0, 0.5),
            individual(12.0, 4.0),
        ];
        reinsert(&mut population, offspring);
        // Worst first: NaN (slot 2), 5 (slot 0), 3 (slot 3); the elite 1 and 2 stay in place.
        assert_eq!(objectives(&population), [0.5, 1.0, 10.0, 4.0, 2.0]);
        let genes: Vec<f64> = population.iter().map(|i| i.genes[0]).collect();
        assert_eq!(genes, [11.0, 1.0, 10.0, 12.0, 4.0]);
    }

    #[test]
    fn the_elite_survives_even_worse_offspring() {
        let mut population = vec![
            individual(0.0, 0.2),
            individual(1.0, 0.1),
            individual(2.0, 0.3),
        ];
        reinsert(
            &mut population,
            vec![individual(7.0, 9.0), individual(8.0, f64::NAN)],
        );
        assert_eq!(population[1], individual(1.0, 0.1));
        assert_eq!(population[0].genes, [8.0]);
        assert_eq!(population[2], individual(7.0, 9.0));
    }

    #[test]
    fn a_full_generation_gap_replaces_everyone() {
        let mut population = vec![individual(0.0, 0.2), individual(1.0, 0.1)];
        reinsert(
            &mut population,
            vec![individual(7.0, 0.7), individual(8.0, 0.8)],
        );
        assert_eq!(objectives(&population), [0.7, 0.8]);
    }
}
