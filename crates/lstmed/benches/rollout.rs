//! Closed-loop rollout speed at the paper's sizes (N_E = N_D = 64, 30 s history, 5 s horizon,
//! 1 Hz): one 8-minute drive on one thread, and a batch of 100 drives through `rollout_many`
//! on the rayon pool (2 threads here; ×10 for the batch of 1 000). The model has
//! random weights: the work per step does not depend on them, and the drive lasts its full
//! 480 steps on a road longer than it can cover.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lstmed::internals::stream_rng;
use lstmed::params::{Architecture, Weights};
use lstmed::{Lstmed, LstmedConfigRaw, RolloutJob, SeedHistory, rollout, rollout_many};
use traces::learn::{MinMaxScaler, WindowSpec};
use traces::{Advisory, AdvisoryBasis, Route, RouteSpec, SignalSpec, ZoneSpec};

/// 30 km at 25 m/s with a light every 3 km.
fn route() -> Route {
    RouteSpec {
        name: "long".into(),
        length_m: 30_000.0,
        zones: vec![ZoneSpec {
            start_m: 0.0,
            end_m: 30_000.0,
            limit_mps: Some(25.0),
            limit_mph: None,
        }],
        stop_signs: vec![],
        signals: (1..10)
            .map(|i| SignalSpec {
                x_m: 3000.0 * f64::from(i),
                green_s: 30.0,
                yellow_s: 4.0,
                red_s: 26.0,
                cycle_s: None,
                offset_s: 7.0 * f64::from(i),
            })
            .collect(),
    }
    .check()
    .expect("bench route")
}

fn model() -> Lstmed {
    let cfg = LstmedConfigRaw::default().check().expect("default config");
    let weights = Weights::init(&Architecture::new(&cfg), &mut stream_rng(3, 0));
    let scaler = MinMaxScaler {
        min: vec![0.0, -3.0, 0.0, 0.0, 0.0, -10.0],
        max: vec![30.0, 3.0, 500.0, 30.0, 3.0, 10.0],
    };
    Lstmed::new(cfg, WindowSpec::default(), scaler, weights).expect("model")
}

fn bench(c: &mut Criterion) {
    let (model, route) = (model(), route());
    let advisories: Vec<Advisory> = (0..100)
        .map(|i| {
            let v = 12.0 + 0.1 * f64::from(i);
            Advisory::new(AdvisoryBasis::Position, vec![0.0, 30_000.0], vec![v, v])
                .expect("advisory")
        })
        .collect();
    c.bench_function("rollout/480s/one_thread", |b| {
        b.iter(|| {
            black_box(
                rollout(
                    &model,
                    &route,
                    &advisories[0],
                    SeedHistory::Standstill,
                    1.0,
                    480.0,
                )
                .expect("rollout"),
            )
        })
    });
    let jobs: Vec<RolloutJob<'_>> = advisories
        .iter()
        .map(|advisory| RolloutJob {
            advisory,
            seed: SeedHistory::Standstill,
        })
        .collect();
    let mut g = c.benchmark_group("rollout_many");
    g.sample_size(10);
    g.bench_function("100x480s/pool", |b| {
        b.iter(|| black_box(rollout_many(&model, &route, &jobs, 1.0, 480.0)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
