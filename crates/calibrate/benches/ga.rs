//! How the optimizer's time grows with population × generations on a cheap function (where
//! the GA's own work dominates), and what parallel evaluation buys on a costlier one.
//!
//! Run with `cargo bench -p calibrate --bench ga`. The EDM-specific benchmark lives with the
//! EDM fit.

use std::hint::black_box;
use std::time::Duration;

use calibrate::{FnProblem, GaConfig, GaConfigRaw, Silent, minimize, minimize_many};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// About 2 µs of arithmetic per call: a stand-in for a small simulation.
fn costly(x: &[f64]) -> f64 {
    let mut s = 0.0;
    for k in 0..400 {
        let t = k as f64 * 1e-3;
        s += x.iter().map(|v| (v - t).powi(2)).sum::<f64>().sqrt();
    }
    s
}

/// A fixed budget: no stall or target rule, so every run breeds all generations.
fn config(population: usize, generations: usize, parallel: bool) -> GaConfig {
    GaConfigRaw {
        population,
        generations,
        stall_generations: None,
        parallel,
        ..GaConfigRaw::default()
    }
    .check()
    .expect("valid benchmark config")
}

fn scaling(c: &mut Criterion) {
    let p = FnProblem::new(vec![(-5.0, 5.0); 6], sphere);
    let mut g = c.benchmark_group("ga/sphere6");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    for population in [16, 32, 64, 128] {
        for generations in [25, 50, 100] {
            let cfg = config(population, generations, false);
            // Elements = evaluation slots (generation 0 plus the bred non-elites).
            g.throughput(Throughput::Elements(
                (population + generations * (population - cfg.elitism())) as u64,
            ));
            g.bench_with_input(
                BenchmarkId::new(format!("pop{population}"), generations),
                &cfg,
                |b, cfg| b.iter(|| minimize(&p, cfg, black_box(1), &mut Silent)),
            );
        }
    }
    g.finish();
}

fn parallel(c: &mut Criterion) {
    let p = FnProblem::new(vec![(-5.0, 5.0); 6], costly);
    let mut g = c.benchmark_group("ga/costly6_pop64_gen20");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    for par in [false, true] {
        let cfg = config(64, 20, par);
        let name = if par { "parallel" } else { "sequential" };
        g.bench_function(name, |b| {
            b.iter(|| minimize(&p, &cfg, black_box(1), &mut Silent))
        });
    }
    // Eight problems at once: parallel across problems, sequential inside each.
    let problems: Vec<_> = (0..8)
        .map(|_| FnProblem::new(vec![(-5.0, 5.0); 6], costly))
        .collect();
    let cfg = config(64, 20, false);
    g.bench_function("many8", |b| {
        b.iter(|| minimize_many(&problems, &cfg, black_box(1), &mut Silent))
    });
    g.finish();
}

criterion_group!(benches, scaling, parallel);
criterion_main!(benches);
