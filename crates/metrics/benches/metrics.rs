//! Benchmarks: distances and a histogram on study-sized samples (5 test runs × 8 min at 10 Hz
//! ≈ 24 000 values), and the rendering of the densest time-series figure.
//!
//! Run with `cargo bench -p metrics`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use metrics::figure::{RunSeries, run_figure};
use metrics::{FigureSize, Histogram, ks_statistic, wasserstein1};

/// `n` deterministic, irregular values around 10 (a speed-like sample).
fn sample(n: usize, phase: f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.1;
            10.0 + 5.0 * (0.013 * t + phase).sin() + (1.7 * t).sin()
        })
        .collect()
}

fn distances(c: &mut Criterion) {
    let a = sample(24_000, 0.0);
    let b = sample(20_000, 1.0);
    c.bench_function("wasserstein1 24k vs 20k", |bch| {
        bch.iter(|| wasserstein1(black_box(&a), black_box(&b)))
    });
    c.bench_function("ks_statistic 24k vs 20k", |bch| {
        bch.iter(|| ks_statistic(black_box(&a), black_box(&b)))
    });
    c.bench_function("histogram 24k, 40 bins", |bch| {
        bch.iter(|| Histogram::uniform(black_box(&a), 0.0, 20.0, 40))
    });
}

fn figures(c: &mut Criterion) {
    let t: Vec<f64> = (0..4800).map(|i| f64::from(i) * 0.1).collect();
    let v = sample(4800, 0.0);
    let v_ref: Vec<f64> = v.iter().map(|x| x.round()).collect();
    let err: Vec<f64> = v.iter().zip(&v_ref).map(|(a, b)| a - b).collect();
    let run = RunSeries {
        t_s: &t,
        v_mps: &v,
        v_ref_mps: &v_ref,
        err_mps: &err,
        v_limit_mps: None,
    };
    let mut g = c.benchmark_group("figures");
    g.sample_size(10);
    g.bench_function("run_figure 4800 samples, PNG + SVG", |bch| {
        bch.iter(|| run_figure("bench", black_box(&run), FigureSize::DEFAULT))
    });
    g.finish();
}

criterion_group!(benches, distances, figures);
criterion_main!(benches);
