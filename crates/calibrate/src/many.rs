//! Many independent problems at once: one rayon worker per thread taking the problems largest
//! first ([`Problem::work`]), per-problem seeds derived from one seed, progress funnelled to the
//! calling thread.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use rayon::prelude::*;

use crate::{
    CalibrateError, CmaesConfig, GaConfig, GenerationStats, ManyObserver, Observer, Problem,
    Solution, minimize, minimize_cmaes,
};

/// Which optimiser a batch runs: the GA (the paper's, the default everywhere) or CMA-ES.
#[derive(Debug, Clone, PartialEq)]
pub enum Optimizer {
    /// [`minimize`] with these settings.
    Ga(GaConfig),
    /// [`minimize_cmaes`] with these settings.
    Cmaes(CmaesConfig),
}

impl Optimizer {
    /// Minimises one problem with the chosen optimiser.
    ///
    /// # Errors
    /// As [`minimize`] and [`minimize_cmaes`].
    pub fn minimize<P: Problem + ?Sized>(
        &self,
        problem: &P,
        seed: u64,
        observer: &mut impl Observer,
    ) -> Result<Solution, CalibrateError> {
        match self {
            Self::Ga(c) => minimize(problem, c, seed, observer),
            Self::Cmaes(c) => minimize_cmaes(problem, c, seed, observer),
        }
    }
}

/// The seed problem `index` of [`minimize_many`] runs with, so that one problem of a batch can be
/// re-run alone: `minimize(&problems[i], config, derive_seed(seed, i), …)` gives the same
/// solution as element `i` of the batch.
///
/// A SplitMix64 step over `seed` and `index`: neighbouring indices get unrelated seeds.
pub fn derive_seed(seed: u64, index: usize) -> u64 {
    const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut z = seed ^ (index as u64).wrapping_add(1).wrapping_mul(GOLDEN);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

enum Message {
    Generation(usize, GenerationStats),
    Finished(usize, Result<Solution, CalibrateError>),
}

/// Minimises every problem independently, in parallel (rayon, in the pool of the calling
/// thread), problem `i` with seed [`derive_seed`]`(seed, i)`. Returns one result per problem,
/// in input order; the results do not depend on the number of threads. An invalid problem gives
/// its error without stopping the others.
///
/// `observer` is called from one thread only, a helper thread that forwards the workers'
/// progress as it arrives: [`ManyObserver::on_generation`] per generation and
/// [`ManyObserver::on_finish`] per problem. Hence `Send`, but not `Sync`.
pub fn minimize_many<P: Problem>(
    problems: &[P],
    config: &GaConfig,
    seed: u64,
    observer: &mut (impl ManyObserver + Send),
) -> Vec<Result<Solution, CalibrateError>> {
    minimize_many_with(problems, &Optimizer::Ga(config.clone()), seed, observer)
}

/// [`minimize_many`] with any [`Optimizer`]; the same seeds, order and observer calls.
pub fn minimize_many_with<P: Problem>(
    problems: &[P],
    optimizer: &Optimizer,
    seed: u64,
    observer: &mut (impl ManyObserver + Send),
) -> Vec<Result<Solution, CalibrateError>> {
    minimize_many_from(problems, optimizer, seed, 0, observer)
}

/// [`minimize_many_with`] for problems `first..` of a longer list, given in batches (a list
/// read as it goes): problem `i` here uses the seed `derive_seed(seed, first + i)`, so batches
/// together give what the whole list gives. The observer sees indices within the batch.
pub fn minimize_many_from<P: Problem>(
    problems: &[P],
    optimizer: &Optimizer,
    seed: u64,
    first: usize,
    observer: &mut (impl ManyObserver + Send),
) -> Vec<Result<Solution, CalibrateError>> {
    let (tx, rx) = mpsc::channel::<Message>();
    std::thread::scope(|scope| {
        // A dedicated thread drains the channel, so the workers can use every thread of the
        // caller's pool; `rx` ends when the last sender clone is dropped (all problems done).
        let forwarder = scope.spawn(move || {
            for m in rx {
                match m {
                    Message::Generation(i, s) => observer.on_generation(i, &s),
                    Message::Finished(i, r) => observer.on_finish(i, &r),
                }
            }
        });
        // Largest first, each worker taking the next problem as it gets free (the longest-
        // processing-time rule): a batch then ends with small problems, not with one large
        // straggler on one thread while the others idle. Results go back to input order.
        let mut order: Vec<usize> = (0..problems.len()).collect();
        order.sort_by(|&a, &b| {
            problems[b]
                .work()
                .total_cmp(&problems[a].work())
                .then(a.cmp(&b))
        });
        let next = AtomicUsize::new(0);
        let workers = rayon::current_num_threads().min(problems.len());
        let done: Vec<Vec<(usize, Result<Solution, CalibrateError>)>> = (0..workers)
            .into_par_iter()
            .map_with(tx, |tx, _| {
                let mut mine = Vec::new();
                loop {
                    let slot = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&i) = order.get(slot) else {
                        return mine;
                    };
                    // A send fails only once the receiver is gone, i.e. the observer panicked;
                    // that panic is propagated below, so dropping progress messages is harmless.
                    let mut forward = |s: &GenerationStats| {
                        let _ = tx.send(Message::Generation(i, *s));
                    };
                    let r = optimizer.minimize(
                        &problems[i],
                        derive_seed(seed, first + i),
                        &mut forward,
                    );
                    let _ = tx.send(Message::Finished(i, r.clone()));
                    mine.push((i, r));
                }
            })
            .collect();
        let mut results: Vec<Option<Result<Solution, CalibrateError>>> =
            (0..problems.len()).map(|_| None).collect();
        for (i, r) in done.into_iter().flatten() {
            results[i] = Some(r);
        }
        let results: Vec<_> = results
            .into_iter()
            .map(|r| r.expect("every problem is taken by one worker"))
            .collect();
        // Every sender is dropped by now, so the forwarder ends after the last message.
        if let Err(panic) = forwarder.join() {
            std::panic::resume_unwind(panic);
        }
        results
    })
}
