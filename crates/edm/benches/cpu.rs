//! The lockstep bench's workload (`benches/lockstep.rs`: one 10 Hz run of
//! `fixtures/route.toml`, populations of random genomes) timed in on-CPU time of the thread
//! (`/proc/thread-self/schedstat`, Linux) instead of wall time: on a machine shared with other
//! builds, time spent descheduled does not count, so two builds measured back to back compare
//! far more steadily than criterion's wall-clock figures. Prints genome-steps per CPU second;
//! `cargo bench -p edm --bench cpu` (an argument filters the lines by name, like `lockstep/40`;
//! `lockstep32/…` is the same evaluator with the laws in `f32`, `edm::Precision::F32`).

use std::hint::black_box;

use edm::EdmFit;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

mod common;
use common::{population, workload};

/// On-CPU time of this thread, s.
fn cpu_s() -> f64 {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").expect("Linux schedstat");
    let ns: f64 = text
        .split_whitespace()
        .next()
        .and_then(|f| f.parse().ok())
        .expect("on-CPU nanoseconds");
    ns * 1e-9
}

/// Runs `f` (one evaluation of `work` genome-steps) until `budget_s` of CPU time has passed;
/// returns genome-steps per CPU second, the best of three such rounds.
fn rate(work: u64, budget_s: f64, mut f: impl FnMut() -> f64) -> f64 {
    black_box(f());
    (0..3)
        .map(|_| {
            let start = cpu_s();
            let mut reps = 0u64;
            while cpu_s() - start < budget_s / 3.0 {
                black_box(f());
                reps += 1;
            }
            (reps * work) as f64 / (cpu_s() - start)
        })
        .fold(0.0, f64::max)
}

fn main() {
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let w = workload();
    let fit = EdmFit::new(&w.route, &w.advisory, &w.run, w.shown);
    let fit32 = fit.clone().with_precision(edm::Precision::F32);
    let steps = (w.run.len() - 1) as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for pop in [8usize, 16, 40, 64] {
        let params = population(&mut rng, pop, &w.shown);
        let work = pop as u64 * steps;
        let wanted = |name: &str| filter.as_deref().is_none_or(|f| name.contains(f));
        let name = format!("scalar/{pop}");
        if wanted(&name) {
            let r = rate(work, 2.0, || {
                params.iter().map(|p| fit.rmse(black_box(p))).sum()
            });
            println!("{name:14} {:7.2} M genome-steps per CPU s", r * 1e-6);
        }
        let name = format!("lockstep/{pop}");
        if wanted(&name) {
            let mut out = vec![0.0; pop];
            let r = rate(work, 2.0, || {
                fit.rmse_many(black_box(&params), &mut out);
                out.iter().sum()
            });
            println!("{name:14} {:7.2} M genome-steps per CPU s", r * 1e-6);
        }
        let name = format!("lockstep32/{pop}");
        if wanted(&name) {
            let mut out = vec![0.0; pop];
            let r = rate(work, 2.0, || {
                fit32.rmse_many(black_box(&params), &mut out);
                out.iter().sum()
            });
            println!("{name:14} {:7.2} M genome-steps per CPU s", r * 1e-6);
        }
    }
}
