//! The lockstep evaluator against the scalar engine: fit-cost evaluations of a population of
//! random genomes on one 10 Hz run of `fixtures/route.toml`, reported as genome-steps per
//! second (criterion "elements" = population × steps). `scalar` is one genome at a time with
//! the default law (`EdmFit::rmse`); `lockstep` is `EdmFit::rmse_many` over the population,
//! `lockstep32` the same with the laws in `f32` (`edm::Precision::F32`).
//! Single-threaded. Results in docs/calibrate.md.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use edm::EdmFit;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

mod common;
use common::{population, workload};

fn bench(c: &mut Criterion) {
    let w = workload();
    let fit = EdmFit::new(&w.route, &w.advisory, &w.run, w.shown);
    let fit32 = fit.clone().with_precision(edm::Precision::F32);
    let steps = (w.run.len() - 1) as u64;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut g = c.benchmark_group("fit_population");
    g.sample_size(10);
    for pop in [8usize, 16, 40, 64] {
        let params = population(&mut rng, pop, &w.shown);
        g.throughput(Throughput::Elements(pop as u64 * steps));
        g.bench_with_input(BenchmarkId::new("scalar", pop), &params, |b, ps| {
            b.iter(|| ps.iter().map(|p| fit.rmse(black_box(p))).sum::<f64>())
        });
        let mut out = vec![0.0; pop];
        g.bench_with_input(BenchmarkId::new("lockstep", pop), &params, |b, ps| {
            b.iter(|| {
                fit.rmse_many(black_box(ps), &mut out);
                out.iter().sum::<f64>()
            })
        });
        g.bench_with_input(BenchmarkId::new("lockstep32", pop), &params, |b, ps| {
            b.iter(|| {
                fit32.rmse_many(black_box(ps), &mut out);
                out.iter().sum::<f64>()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
