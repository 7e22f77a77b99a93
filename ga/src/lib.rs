//! Real-coded genetic algorithm that tunes the Kalman filter's noise covariances offline.
//!
//! The method's GA (method paper, Section IV.B) with the operators named in the vocabulary of the
//! Sheffield GA Toolbox and of the Breeder GA (Muehlenbein and Schlierkamp-Voosen, 1993): linear
//! ranking, stochastic universal sampling, single-point crossover, Breeder GA mutation and
//! fitness-based reinsertion. [`GaOptions::default`] holds the method's settings (Section V.B).
//!
//! Every random draw comes from one `ChaCha8Rng` seeded with [`GaOptions::seed`], in serial code
//! and in a fixed order; only the objective evaluations run in parallel. A seed therefore gives
//! the same result, bit for bit, whatever the number of threads.

mod crossover;
mod mutation;
mod ranking;
mod reinsertion;
mod sus;

use std::cmp::Ordering;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use self::mutation::Bga;
use self::ranking::by_merit;

/// Settings of the real-coded GA; `Default` gives the method's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GaOptions {
    /// Number of individuals Nind (method: 40).
    pub population: usize,
    /// Maximum number of generations MaxGen (method: 20).
    pub generations: usize,
    /// Probability Pc that a selected pair recombines (method: 0.9).
    pub crossover_probability: f64,
    /// Probability Pm that a gene mutates (method: 0.01).
    pub mutation_probability: f64,
    /// Selective pressure SP of linear ranking, in [1, 2] (default 2).
    pub selective_pressure: f64,
    /// Generation gap GGAP in (0, 1]: the share of the population replaced each generation
    /// (default 0.9, the toolbox's simple GA).
    pub generation_gap: f64,
    /// Initial genes are uniform in this range (method: [1e-4, 0.1]); it also bounds the search,
    /// as a field descriptor does in the toolbox.
    pub initial_range: (f64, f64),
    /// Breeder GA mutation range as a fraction of `upper - lower` (original BGA: 0.1).
    pub mutation_range: f64,
    /// Breeder GA precision k (original BGA: 16).
    pub mutation_precision: u32,
    /// Stop early once `(worst - best) / |best|` of the population objectives is at most this;
    /// 0 disables the test.
    pub convergence_tolerance: f64,
    /// Seed of the random number generator.
    pub seed: u64,
}

impl Default for GaOptions {
    fn default() -> Self {
        Self {
            population: 40,
            generations: 20,
            crossover_probability: 0.9,
            mutation_probability: 0.01,
            selective_pressure: 2.0,
            generation_gap: 0.9,
            initial_range: (1e-4, 0.1),
            mutation_range: 0.1,
            mutation_precision: 16,
            convergence_tolerance: 1e-9,
            seed: 1,
        }
    }
}

impl GaOptions {
    /// Checks the settings; [`minimise`] does this before it starts.
    ///
    /// # Errors
    /// The [`GaError`] naming the first setting out of its range.
    pub fn validate(&self) -> Result<(), GaError> {
        let probability = |name, value: f64| {
            if (0.0..=1.0).contains(&value) {
                Ok(())
            } else {
                Err(GaError::Probability { name, value })
            }
        };
        if self.population < 2 {
            return Err(GaError::PopulationTooSmall(self.population));
        }
        probability("crossover", self.crossover_probability)?;
        probability("mutation", self.mutation_probability)?;
        if !(1.0..=2.0).contains(&self.selective_pressure) {
            return Err(GaError::SelectivePressure(self.selective_pressure));
        }
        if !(self.generation_gap > 0.0 && self.generation_gap <= 1.0) {
            return Err(GaError::GenerationGap(self.generation_gap));
        }
        let (lower, upper) = self.initial_range;
        if !(lower < upper && (upper - lower).is_finite()) {
            return Err(GaError::InitialRange(lower, upper));
        }
        if !(self.mutation_range > 0.0 && self.mutation_range.is_finite()) {
            return Err(GaError::MutationRange(self.mutation_range));
        }
        if self.mutation_precision == 0 {
            return Err(GaError::MutationPrecision);
        }
        if self.convergence_tolerance.is_nan() || self.convergence_tolerance < 0.0 {
            return Err(GaError::ConvergenceTolerance(self.convergence_tolerance));
        }
        Ok(())
    }
}

/// Why the GA cannot run with the given settings.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GaError {
    /// The population holds fewer than two individuals.
    #[error("GA population must hold at least 2 individuals, got {0}")]
    PopulationTooSmall(usize),
    /// The objective has no genes to optimise.
    #[error("GA needs at least one gene to optimise")]
    NoGenes,
    /// A probability lies outside [0, 1].
    #[error("GA {name} probability must lie in [0, 1], got {value}")]
    Probability {
        /// Which probability: `"crossover"` or `"mutation"`.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The selective pressure lies outside [1, 2].
    #[error("GA selective pressure must lie in [1, 2], got {0}")]
    SelectivePressure(f64),
    /// The generation gap lies outside (0, 1].
    #[error("GA generation gap must lie in (0, 1], got {0}")]
    GenerationGap(f64),
    /// The initial range (lower, upper) is not a finite interval with lower < upper.
    #[error("GA initial range must be finite with lower < upper, got [{0}, {1}]")]
    InitialRange(f64, f64),
    /// The mutation range is not a positive finite fraction.
    #[error("GA mutation range must be a positive finite fraction of the search range, got {0}")]
    MutationRange(f64),
    /// The mutation precision is 0.
    #[error("GA mutation precision must be at least 1")]
    MutationPrecision,
    /// The convergence tolerance is negative or NaN.
    #[error("GA convergence tolerance must be non-negative (0 disables it), got {0}")]
    ConvergenceTolerance(f64),
}

/// The population after one generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Generation {
    /// Generation number, from 1.
    pub index: usize,
    /// Best objective in the population (NaN only if every objective is NaN).
    pub best_objective: f64,
    /// Mean objective of the population (NaN if any objective is NaN).
    pub mean_objective: f64,
    /// Genes of the best individual.
    pub best_genes: Vec<f64>,
    /// Objective evaluations so far, including the initial population's.
    pub evaluations: usize,
}

/// Outcome of a GA run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaResult {
    /// Genes of the best individual found.
    pub best_genes: Vec<f64>,
    /// Objective of the best individual found.
    pub best_objective: f64,
    /// One entry per generation run.
    pub generations: Vec<Generation>,
    /// Objective evaluations made (unchanged individuals reuse their objective).
    pub evaluations: usize,
    /// Whether the final population met the convergence tolerance (the run then stopped before
    /// the generation limit unless the limit was reached at the same time).
    pub converged: bool,
}

/// An evaluated member of the population.
#[derive(Clone, Debug, PartialEq)]
struct Individual {
    genes: Vec<f64>,
    objective: f64,
}

/// A child on its way through crossover and mutation: `objective` holds its parent's objective
/// while the genes are still bit for bit the parent's, `None` once they changed.
#[derive(Clone, Debug, PartialEq)]
struct Offspring {
    genes: Vec<f64>,
    objective: Option<f64>,
}

impl From<&Individual> for Offspring {
    fn from(parent: &Individual) -> Self {
        Self {
            genes: parent.genes.clone(),
            objective: Some(parent.objective),
        }
    }
}

/// Minimise `objective` over `genes` real genes with the method's real-coded GA.
/// `on_generation` is called after every generation (for a progress bar).
///
/// Each generation ranks the population (linear ranking), selects Nsel individuals by stochastic
/// universal sampling, shuffles and recombines them pairwise (single-point crossover), mutates
/// them (Breeder GA mutation), evaluates the changed children in parallel and reinserts the
/// offspring in place of the worst parents. The run stops after [`GaOptions::generations`]
/// generations or once the population has converged. The objective must be deterministic: an
/// individual whose genes did not change keeps its objective without a new evaluation.
///
/// # Errors
/// [`GaError::NoGenes`] for `genes == 0`, or the error of [`GaOptions::validate`].
pub fn minimise<F, G>(
    genes: usize,
    objective: F,
    options: &GaOptions,
    on_generation: G,
) -> Result<GaResult, GaError>
where
    F: Fn(&[f64]) -> f64 + Sync,
    G: FnMut(&Generation),
{
    let one_by_one = |batch: &[&[f64]]| batch.iter().map(|genes| objective(genes)).collect();
    minimise_batched(genes, 1, one_by_one, options, on_generation)
}

/// [`minimise`] with an objective that evaluates up to `batch` chromosomes in one call and
/// returns their objectives in order (for an objective that runs several independent
/// computations in lock-step). The chromosomes to evaluate are cut into batches in population
/// order and the batches run in parallel. The objective must give each chromosome the value it
/// would give it alone, so the result depends neither on the batching nor on the threads.
///
/// # Errors
/// As [`minimise`].
///
/// # Panics
/// If the objective returns another number of values than it was given chromosomes.
pub fn minimise_batched<F, G>(
    genes: usize,
    batch: usize,
    objective: F,
    options: &GaOptions,
    mut on_generation: G,
) -> Result<GaResult, GaError>
where
    F: Fn(&[&[f64]]) -> Vec<f64> + Sync,
    G: FnMut(&Generation),
{
    let batch = batch.max(1);
    options.validate()?;
    if genes == 0 {
        return Err(GaError::NoGenes);
    }
    let (lower, upper) = options.initial_range;
    let bga = Bga {
        probability: options.mutation_probability,
        range: options.mutation_range * (upper - lower),
        lower,
        upper,
        precision: options.mutation_precision,
    };
    let selected = sus::selection_count(options.population, options.generation_gap);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);

    let initial: Vec<Offspring> = (0..options.population)
        .map(|_| Offspring {
            genes: (0..genes)
                .map(|_| (lower + (upper - lower) * rng.random::<f64>()).min(upper))
                .collect(),
            objective: None,
        })
        .collect();
    let mut evaluations = 0;
    let mut population = evaluate(initial, batch, &objective, &mut evaluations);
    let mut best = population[fittest(&population)].clone();
    let mut history = Vec::new();
    let mut converged = has_converged(&population, options.convergence_tolerance);

    while !converged && history.len() < options.generations {
        let objectives: Vec<f64> = population.iter().map(|i| i.objective).collect();
        let fitness = ranking::linear_ranking(&objectives, options.selective_pressure);
        let mut chosen = sus::stochastic_universal_sampling(&fitness, selected, rng.random());
        chosen.shuffle(&mut rng);
        let mut offspring: Vec<Offspring> = chosen
            .iter()
            .map(|&i| Offspring::from(&population[i]))
            .collect();
        crossover::recombine(&mut offspring, options.crossover_probability, &mut rng);
        for child in &mut offspring {
            bga.mutate(child, &mut rng);
        }
        let offspring = evaluate(offspring, batch, &objective, &mut evaluations);
        reinsertion::reinsert(&mut population, offspring);

        let leader = &population[fittest(&population)];
        if by_merit(leader.objective, best.objective) == Ordering::Greater {
            best = leader.clone();
        }
        let generation = Generation {
            index: history.len() + 1,
            best_objective: leader.objective,
            mean_objective: objectives_mean(&population),
            best_genes: leader.genes.clone(),
            evaluations,
        };
        on_generation(&generation);
        history.push(generation);
        converged = has_converged(&population, options.convergence_tolerance);
    }

    Ok(GaResult {
        best_genes: best.genes,
        best_objective: best.objective,
        generations: history,
        evaluations,
        converged,
    })
}

/// Evaluates, in parallel batches, the children without a cached objective and adds their
/// number to `evaluations`.
fn evaluate<F>(
    offspring: Vec<Offspring>,
    batch: usize,
    objective: &F,
    evaluations: &mut usize,
) -> Vec<Individual>
where
    F: Fn(&[&[f64]]) -> Vec<f64> + Sync,
{
    let pending: Vec<&[f64]> = offspring
        .iter()
        .filter(|c| c.objective.is_none())
        .map(|c| c.genes.as_slice())
        .collect();
    *evaluations += pending.len();
    let values: Vec<f64> = pending
        .par_chunks(batch)
        .flat_map_iter(|chunk| {
            let values = objective(chunk);
            assert_eq!(
                values.len(),
                chunk.len(),
                "the objective must return one value per chromosome"
            );
            values
        })
        .collect();
    let mut values = values.into_iter();
    offspring
        .into_iter()
        .map(|child| Individual {
            objective: child
                .objective
                .or_else(|| values.next())
                .expect("one value per pending child"),
            genes: child.genes,
        })
        .collect()
}

/// Index of the best individual (the first of equals); the population is never empty.
fn fittest(population: &[Individual]) -> usize {
    (1..population.len()).fold(0, |best, i| {
        match by_merit(population[i].objective, population[best].objective) {
            Ordering::Greater => i,
            _ => best,
        }
    })
}

fn objectives_mean(population: &[Individual]) -> f64 {
    population.iter().map(|i| i.objective).sum::<f64>() / population.len() as f64
}

/// Population convergence: `worst - best <= tolerance * |best|`, i.e. `(worst - best) / |best|`
/// at most the tolerance without dividing by a zero best; never with a NaN objective or a zero
/// tolerance.
fn has_converged(population: &[Individual], tolerance: f64) -> bool {
    if tolerance == 0.0 {
        return false;
    }
    let best = population[fittest(population)].objective;
    let worst = population
        .iter()
        .map(|i| i.objective)
        .fold(best, |worst, x| match by_merit(x, worst) {
            Ordering::Less => x,
            _ => worst,
        });
    worst - best <= tolerance * best.abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering as AtomicOrdering};

    /// Smooth test function with its minimum 0 at q = 1e-2, r = 10^-1.5 (inside the method's
    /// initial range).
    fn bowl(genes: &[f64]) -> f64 {
        (genes[0].log10() + 2.0).powi(2) + (genes[1].log10() + 1.5).powi(2)
    }

    fn run(options: &GaOptions) -> GaResult {
        minimise(2, bowl, options, |_| {}).expect("valid options")
    }

    fn in_pool<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("thread pool")
            .install(work)
    }

    /// Every number of a result as bits, so that comparisons are exact.
    fn fingerprint(result: &GaResult) -> Vec<u64> {
        let mut bits: Vec<u64> = result.best_genes.iter().map(|g| g.to_bits()).collect();
        bits.push(result.best_objective.to_bits());
        for g in &result.generations {
            bits.extend(g.best_genes.iter().map(|x| x.to_bits()));
            bits.extend([g.best_objective.to_bits(), g.mean_objective.to_bits()]);
            bits.extend([g.index as u64, g.evaluations as u64]);
        }
        bits.extend([result.evaluations as u64, u64::from(result.converged)]);
        bits
    }

    #[test]
    fn batched_objective_gives_the_same_run_whatever_the_batch_and_the_threads() {
        let options = GaOptions {
            seed: 11,
            ..GaOptions::default()
        };
        let reference = fingerprint(&run(&options));
        let by_batch = |batch: &[&[f64]]| batch.iter().map(|g| bowl(g)).collect();
        for (batch, threads) in [(1, 1), (3, 2), (16, 1), (16, 2), (100, 2)] {
            let result = in_pool(threads, || {
                minimise_batched(2, batch, by_batch, &options, |_| {}).unwrap()
            });
            assert_eq!(
                fingerprint(&result),
                reference,
                "batch {batch}, {threads} threads"
            );
        }
    }

    #[test]
    fn defaults_are_the_method_settings_and_round_trip_through_serde() {
        let options = GaOptions::default();
        assert_eq!(options.population, 40);
        assert_eq!(options.generations, 20);
        assert_eq!(options.crossover_probability, 0.9);
        assert_eq!(options.mutation_probability, 0.01);
        assert_eq!(options.initial_range, (1e-4, 0.1));
        assert_eq!(options.validate(), Ok(()));
        let json = serde_json::to_string(&options).expect("serialise");
        let back: GaOptions = serde_json::from_str(&json).expect("deserialise");
        assert_eq!(back, options);
        let partial: GaOptions = serde_json::from_str(r#"{"seed": 7}"#).expect("deserialise");
        assert_eq!(
            partial,
            GaOptions {
                seed: 7,
                ..GaOptions::default()
            }
        );
    }

    #[test]
    fn invalid_settings_are_rejected_with_a_clear_error() {
        let base = GaOptions::default();
        let cases = [
            (
                GaOptions {
                    population: 1,
                    ..base.clone()
                },
                GaError::PopulationTooSmall(1),
            ),
            (
                GaOptions {
                    crossover_probability: 1.5,
                    ..base.clone()
                },
                GaError::Probability {
                    name: "crossover",
                    value: 1.5,
                },
            ),
            (
                GaOptions {
                    mutation_probability: -0.1,
                    ..base.clone()
                },
                GaError::Probability {
                    name: "mutation",
                    value: -0.1,
                },
            ),
            (
                GaOptions {
                    selective_pressure: 2.5,
                    ..base.clone()
                },
                GaError::SelectivePressure(2.5),
            ),
            (
                GaOptions {
                    generation_gap: 0.0,
                    ..base.clone()
                },
                GaError::GenerationGap(0.0),
            ),
            (
                GaOptions {
                    initial_range: (0.1, 0.1),
                    ..base.clone()
                },
                GaError::InitialRange(0.1, 0.1),
            ),
            (
                GaOptions {
                    initial_range: (0.0, f64::INFINITY),
                    ..base.clone()
                },
                GaError::InitialRange(0.0, f64::INFINITY),
            ),
            (
                GaOptions {
                    mutation_range: 0.0,
                    ..base.clone()
                },
                GaError::MutationRange(0.0),
            ),
            (
                GaOptions {
                    mutation_precision: 0,
                    ..base.clone()
                },
                GaError::MutationPrecision,
            ),
            (
                GaOptions {
                    convergence_tolerance: -1.0,
                    ..base.clone()
                },
                GaError::ConvergenceTolerance(-1.0),
            ),
        ];
        for (options, expected) in cases {
            let error = minimise(2, bowl, &options, |_| {}).expect_err("invalid options");
            assert_eq!(error, expected);
            assert!(error.to_string().starts_with("GA "), "{error}");
        }
        let nan = GaOptions {
            generation_gap: f64::NAN,
            ..base.clone()
        };
        assert!(matches!(nan.validate(), Err(GaError::GenerationGap(g)) if g.is_nan()));
        assert_eq!(
            minimise(0, bowl, &base, |_| {}).expect_err("no genes"),
            GaError::NoGenes
        );
    }

    #[test]
    fn finds_the_minimum_of_a_smooth_two_gene_function() {
        // The method's Pm = 0.01 mostly recombines the initial genes: near, not at, the minimum.
        for seed in 1..=5 {
            let result = run(&GaOptions {
                seed,
                ..GaOptions::default()
            });
            assert!(result.best_objective < 0.1, "seed {seed}: {result:?}");
            assert_eq!(bowl(&result.best_genes), result.best_objective);
        }
        // The toolbox's Pm = 1/L lets Breeder GA mutation refine them.
        for seed in 1..=5 {
            let result = run(&GaOptions {
                seed,
                mutation_probability: 0.5,
                ..GaOptions::default()
            });
            assert!(result.best_objective < 1e-4, "seed {seed}: {result:?}");
            assert!((result.best_genes[0].log10() + 2.0).abs() < 0.01);
            assert!((result.best_genes[1].log10() + 1.5).abs() < 0.01);
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_result_for_any_thread_count() {
        let options = GaOptions {
            seed: 42,
            ..GaOptions::default()
        };
        let serial = in_pool(1, || run(&options));
        let parallel = in_pool(4, || run(&options));
        assert_eq!(fingerprint(&serial), fingerprint(&parallel));
        assert_eq!(fingerprint(&serial), fingerprint(&run(&options)));
        let other = run(&GaOptions {
            seed: 43,
            ..options
        });
        assert_ne!(fingerprint(&serial), fingerprint(&other));
    }

    #[test]
    fn the_best_objective_never_gets_worse() {
        let rastrigin = |genes: &[f64]| {
            genes
                .iter()
                .map(|g| {
                    let x = 100.0 * g - 3.0;
                    x * x - 10.0 * (2.0 * std::f64::consts::PI * x).cos() + 10.0
                })
                .sum::<f64>()
        };
        for seed in 1..=10 {
            let options = GaOptions {
                seed,
                convergence_tolerance: 0.0,
                ..GaOptions::default()
            };
            let mut reported = Vec::new();
            let result = minimise(4, rastrigin, &options, |g| reported.push(g.clone()))
                .expect("valid options");
            assert_eq!(reported, result.generations);
            assert_eq!(reported.len(), 20);
            for (i, pair) in reported.windows(2).enumerate() {
                assert_eq!(pair[0].index, i + 1);
                assert!(pair[1].best_objective <= pair[0].best_objective);
                assert!(pair[1].evaluations >= pair[0].evaluations);
            }
            let last = &reported[reported.len() - 1];
            assert_eq!(result.best_objective, last.best_objective);
            assert_eq!(result.best_genes, last.best_genes);
        }
    }

    #[test]
    fn evaluations_are_counted_honestly_and_unchanged_individuals_are_not_re_evaluated() {
        let calls = AtomicUsize::new(0);
        let out_of_bounds = AtomicBool::new(false);
        let options = GaOptions {
            convergence_tolerance: 0.0,
            ..GaOptions::default()
        };
        let result = minimise(
            2,
            |genes: &[f64]| {
                calls.fetch_add(1, AtomicOrdering::Relaxed);
                if genes.iter().any(|g| !(1e-4..=0.1).contains(g)) {
                    out_of_bounds.store(true, AtomicOrdering::Relaxed);
                }
                bowl(genes)
            },
            &options,
            |_| {},
        )
        .expect("valid options");
        assert_eq!(result.evaluations, calls.load(AtomicOrdering::Relaxed));
        assert!(!out_of_bounds.load(AtomicOrdering::Relaxed));
        // 40 initial evaluations, then at most Nsel = 36 a generation; cached ones are skipped.
        assert!(result.evaluations > 40 && result.evaluations < 40 + 20 * 36);
        assert_eq!(result.generations[19].evaluations, result.evaluations);
    }

    #[test]
    fn nan_objectives_rank_worst() {
        let result = minimise(
            2,
            |genes: &[f64]| {
                if genes[0] > 0.05 {
                    f64::NAN
                } else {
                    bowl(genes)
                }
            },
            &GaOptions {
                mutation_probability: 0.5,
                ..GaOptions::default()
            },
            |_| {},
        )
        .expect("valid options");
        assert!(result.best_objective < 1e-4, "{result:?}");
        assert!(result
            .generations
            .iter()
            .all(|g| !g.best_objective.is_nan()));
    }

    #[test]
    fn a_converged_population_stops_the_run_unless_the_test_is_disabled() {
        let calls = AtomicUsize::new(0);
        let flat = |_: &[f64]| {
            calls.fetch_add(1, AtomicOrdering::Relaxed);
            1.0
        };
        let mut reported = 0;
        let result =
            minimise(3, flat, &GaOptions::default(), |_| reported += 1).expect("valid options");
        assert!(result.converged);
        assert!(result.generations.is_empty());
        assert_eq!(reported, 0);
        assert_eq!(result.evaluations, 40);
        assert_eq!(calls.load(AtomicOrdering::Relaxed), 40);

        let options = GaOptions {
            convergence_tolerance: 0.0,
            ..GaOptions::default()
        };
        let result = minimise(3, flat, &options, |_| {}).expect("valid options");
        assert!(!result.converged);
        assert_eq!(result.generations.len(), 20);

        // A zero best objective converges when the whole population reaches it.
        let zero = minimise(1, |_| 0.0, &GaOptions::default(), |_| {}).expect("valid options");
        assert!(zero.converged && zero.generations.is_empty());
    }

    #[test]
    fn a_single_gene_is_searched_by_mutation_alone() {
        let options = GaOptions {
            mutation_probability: 0.5,
            ..GaOptions::default()
        };
        let result =
            minimise(1, |g: &[f64]| (g[0] - 0.05).abs(), &options, |_| {}).expect("valid options");
        assert!(result.best_objective < 1e-3, "{result:?}");
        assert!((1e-4..=0.1).contains(&result.best_genes[0]));
    }

    #[test]
    fn a_full_generation_gap_still_reports_the_best_individual_found() {
        let options = GaOptions {
            generation_gap: 1.0,
            convergence_tolerance: 0.0,
            ..GaOptions::default()
        };
        let result = run(&options);
        let best_seen = result
            .generations
            .iter()
            .map(|g| g.best_objective)
            .fold(f64::INFINITY, f64::min);
        assert!(result.best_objective <= best_seen);
        assert_eq!(bowl(&result.best_genes), result.best_objective);
    }
}
