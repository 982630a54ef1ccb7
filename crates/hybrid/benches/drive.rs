//! Closed-loop drive speed of the hybrid at the paper's LSTM sizes (N_E = N_D = 64, 30 s
//! history, 5 s horizon, 1 Hz) on one thread: one 8-minute drive at the EDM's 0.1 s step,
//! beside the EDM alone and the LSTM's own rollout of the same length, measured in the same
//! session. The LSTM has random weights (the work per step does not depend on them) and the
//! road is longer than an 8-minute drive covers, so every drive lasts its full 480 s. The
//! trained-residual hybrid has a random 16-unit network (the work does not depend on the
//! weights either), alone and as a batch of 1,000 drives on every core, and so is the
//! LSTM-read hybrid (`hybrid::drive_many`).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use edm::SimOptions;
use lstmed::internals::stream_rng;
use lstmed::params::{Architecture, Weights};
use lstmed::{Lstmed, LstmedConfigRaw, SeedHistory, rollout};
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
    let advisory = Advisory::new(
        AdvisoryBasis::Position,
        vec![0.0, 30_000.0],
        vec![15.0, 15.0],
    )
    .expect("a");
    let params = edm::calibration("moderate").expect("named").params;
    let opts = SimOptions {
        max_duration_s: 480.0,
        ..SimOptions::default()
    };
    let cfg = hybrid::HybridConfigRaw::default().check().expect("cfg");
    let mut g = c.benchmark_group("drive_480s_one_thread");
    g.bench_function("hybrid", |b| {
        b.iter(|| {
            black_box(hybrid::drive(&model, &route, &advisory, &params, &opts, &cfg).expect("d"))
        })
    });
    g.bench_function("edm", |b| {
        b.iter(|| black_box(edm::simulate_run(&route, &advisory, &params, &opts).expect("e")))
    });
    g.bench_function("lstm_rollout", |b| {
        b.iter(|| {
            black_box(
                rollout(
                    &model,
                    &route,
                    &advisory,
                    SeedHistory::Standstill,
                    1.0,
                    480.0,
                )
                .expect("r"),
            )
        })
    });
    let net = hybrid::ResidualNet::random(16, 0.5, 0.3, 7);
    g.bench_function("hybrid_trained_residual", |b| {
        b.iter(|| {
            black_box(hybrid::drive_trained(&net, &route, &advisory, &params, &opts).expect("t"))
        })
    });
    g.finish();
    // 1,000 drives in one batched call (rayon's pool: every core), 100 advisories × 10
    // drivers.
    let advisories: Vec<Advisory> = (0..100)
        .map(|i| {
            let v = 10.0 + 0.1 * f64::from(i);
            Advisory::new(AdvisoryBasis::Position, vec![0.0, 30_000.0], vec![v, v]).expect("a")
        })
        .collect();
    let jobs: Vec<hybrid::DriveJob<'_>> = advisories
        .iter()
        .flat_map(|a| {
            (0..10).map(|d| {
                let mut raw = params.to_raw();
                raw.a += 0.05 * f64::from(d);
                hybrid::DriveJob {
                    advisory: a,
                    params: raw.check().expect("p"),
                    opts: opts.clone(),
                }
            })
        })
        .collect();
    let mut g = c.benchmark_group("drive_480s_batch");
    g.sample_size(10);
    g.bench_function("hybrid_trained_residual_1000", |b| {
        b.iter(|| black_box(hybrid::drive_trained_many(&net, &route, &jobs)))
    });
    g.bench_function("hybrid_1000", |b| {
        b.iter(|| black_box(hybrid::drive_many(&model, &route, &jobs, &cfg)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
