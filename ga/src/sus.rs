//! Stochastic universal sampling (selection).

/// Number of individuals selected per generation: `Nsel = max(floor(Nind * GGAP + 0.5), 2)`.
pub(super) fn selection_count(population: usize, generation_gap: f64) -> usize {
    ((population as f64 * generation_gap + 0.5).floor() as usize).max(2)
}

/// Stochastic universal sampling: `nsel` equally spaced pointers `C(Nind) / Nsel * (r + j)`,
/// j = 0..Nsel-1, from one uniform `r` in [0, 1); individual i is chosen once for every pointer in
/// [C(i-1), C(i)) of the cumulative fitness C.
///
/// Returns the chosen indices in ascending order (shuffle them before mating). The fitness must
/// be non-negative with a positive sum, as linear ranking gives.
pub(super) fn stochastic_universal_sampling(fitness: &[f64], nsel: usize, r: f64) -> Vec<usize> {
    let cumulative: Vec<f64> = fitness
        .iter()
        .scan(0.0, |sum, &f| {
            *sum += f;
            Some(*sum)
        })
        .collect();
    let total = cumulative.last().copied().unwrap_or(0.0);
    // Every pointer lies below C(Nind); this keeps rounding from handing the last pointer to a
    // trailing individual of zero fitness.
    let last_selectable = fitness.iter().rposition(|&f| f > 0.0).unwrap_or(0);
    let mut chosen = Vec::with_capacity(nsel);
    let mut i = 0;
    for j in 0..nsel {
        let pointer = total / nsel as f64 * (r + j as f64);
        while i < last_selectable && cumulative[i] <= pointer {
            i += 1;
        }
        chosen.push(i);
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_count_rounds_the_generation_gap_and_keeps_a_pair() {
        assert_eq!(selection_count(40, 0.9), 36);
        assert_eq!(selection_count(40, 1.0), 40);
        assert_eq!(selection_count(5, 0.5), 3); // floor(2.5 + 0.5)
        assert_eq!(selection_count(5, 0.45), 2); // floor(2.25 + 0.5)
        assert_eq!(selection_count(2, 0.1), 2);
    }

    #[test]
    fn pointers_select_the_individual_whose_interval_holds_them() {
        // C = 1, 3, 3, 6, 8; Nsel = 4 so the pointers are 2 (r + j).
        let fitness = [1.0, 2.0, 0.0, 3.0, 2.0];
        // r = 0.5: pointers 1, 3, 5, 7 -> [1, 3), [3, 6), [3, 6), [6, 8).
        assert_eq!(
            stochastic_universal_sampling(&fitness, 4, 0.5),
            [1, 3, 3, 4]
        );
        // r = 0: pointers 0, 2, 4, 6 -> [0, 1), [1, 3), [3, 6), [6, 8).
        assert_eq!(
            stochastic_universal_sampling(&fitness, 4, 0.0),
            [0, 1, 3, 4]
        );
        // r = 0.9: pointers 1.8, 3.8, 5.8, 7.8.
        assert_eq!(
            stochastic_universal_sampling(&fitness, 4, 0.9),
            [1, 3, 3, 4]
        );
    }

    #[test]
    fn zero_fitness_is_never_selected_even_by_the_last_pointer() {
        let fitness = [0.0, 1.0, 1.0, 0.0];
        let below_one = 1.0 - f64::EPSILON / 2.0;
        for r in [0.0, 0.25, 0.5, below_one] {
            for nsel in 1..=7 {
                let chosen = stochastic_universal_sampling(&fitness, nsel, r);
                assert_eq!(chosen.len(), nsel);
                assert!(chosen.iter().all(|&i| i == 1 || i == 2), "{chosen:?}");
            }
        }
    }

    #[test]
    fn each_individual_gets_the_floor_or_ceiling_of_its_expected_count() {
        let fitness = [0.0, 0.5, 1.0, 1.5, 2.0]; // linear ranking, SP = 2, Nind = 5
        let nsel = 4;
        for step in 0..64 {
            let r = f64::from(step) / 64.0;
            let chosen = stochastic_universal_sampling(&fitness, nsel, r);
            for (i, f) in fitness.iter().enumerate() {
                let expected = f * nsel as f64 / 5.0;
                let count = chosen.iter().filter(|&&c| c == i).count() as f64;
                assert!(
                    count >= expected.floor() && count <= expected.ceil(),
                    "r {r}, individual {i}: {count} vs {expected}"
                );
            }
        }
    }
}
