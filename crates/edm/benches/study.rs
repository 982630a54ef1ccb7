//! Whole-study calibration in miniature: `edm::calibrate_pairs` with the default GA budget
//! (`edm::default_ga` with `f32` lanes, the budget `cargo xtask calibrate` uses), and beside it
//! the reproduction's reference budget (`edm::reference_ga` with `f64` lanes) as the baseline
//! of the same run, on 4 runs of
//! `fixtures/route.toml`, each driven by a random driver (a seeded genome inside the gene
//! bounds, so no injected calibration fits it exactly) following the advisory of one of four
//! named calibrations, each fitted against its own advisory rebuilt over position, as the study
//! does. One thread, so the figure is per core; criterion "elements" are runs. The virtual
//! study's 71 runs are longer and noisier (human-like), so scale with care: see
//! docs/calibrate.md.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use edm::{
    EdmParams, Precision, SimOptions, advisory_for_route, advisory_from_run, calibrate_pairs,
    calibrate_pairs_from, calibration, default_ga, gene_bounds, reference_ga, simulate_run,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use traces::{AdvisoryBasis, Run};

mod common;
use common::route;

fn bench(c: &mut Criterion) {
    let route = route();
    let base = calibration("moderate").expect("known calibration").params;
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let runs: Vec<Run> = ["moderate", "brisk", "gentle", "moderate"]
        .iter()
        .map(|name| {
            let shown = calibration(name).expect("known calibration").params;
            let adv = advisory_for_route(&route, &shown, 0.1).expect("advisory");
            // Genes drawn from the middle half of each bound: plausible, never a named set.
            let genome: Vec<f64> = gene_bounds()
                .iter()
                .map(|&(lo, hi)| lo + (0.25 + 0.5 * rng.random::<f64>()) * (hi - lo))
                .collect();
            let driver = EdmParams::from_genome(&genome, &base).expect("inside the bounds");
            simulate_run(&route, &adv, &driver, &SimOptions::default()).expect("run")
        })
        .collect();
    let advisories: Vec<_> = runs
        .iter()
        .map(|r| advisory_from_run(r, AdvisoryBasis::Position).expect("advisory"))
        .collect();
    let pairs: Vec<_> = runs.iter().zip(&advisories).collect();
    let ga = default_ga().check().expect("valid GA");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let mut g = c.benchmark_group("calibrate_study");
    g.sample_size(10);
    g.throughput(Throughput::Elements(pairs.len() as u64));
    g.bench_function("4_runs_default_ga", |b| {
        b.iter(|| {
            pool.install(|| {
                calibrate_pairs(
                    &route,
                    black_box(&pairs),
                    &base,
                    &ga,
                    1,
                    &mut calibrate::Silent,
                )
            })
        })
    });
    let reference = calibrate::Optimizer::Ga(reference_ga().check().expect("valid GA"));
    g.bench_function("4_runs_reference_ga", |b| {
        b.iter(|| {
            pool.install(|| {
                calibrate_pairs_from(
                    &route,
                    black_box(&pairs),
                    &base,
                    &reference,
                    1,
                    0,
                    Precision::F64,
                    &mut calibrate::Silent,
                )
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
