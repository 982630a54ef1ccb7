//! Speed of the shapes (batch 64, 30×6 inputs, 5×2 outputs, N_E = N_D = 64): one
//! training step (forward, backward through both custom ops, AdamW) on one thread, and
//! batch-1 inference through the candle graph and through the plain-Rust path. Labels match
//! `python/bench_torch.py`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lstmed::internals::{bench_step, stream_rng};
use lstmed::params::{Architecture, Weights};
use lstmed::{Lstmed, LstmedConfigRaw};
use rand::Rng;
use traces::learn::{MinMaxScaler, WindowSpec};

fn config(decoder_known: bool, threads: usize) -> lstmed::LstmedConfig {
    LstmedConfigRaw {
        decoder_known,
        threads,
        ..LstmedConfigRaw::default()
    }
    .check()
    .expect("default config is valid")
}

fn bench(c: &mut Criterion) {
    // One rayon thread, and it is this one: gemm's parallel sections then run inline (the
    // same effect as RAYON_NUM_THREADS=1). Fails harmlessly if the pool already exists.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .use_current_thread()
        .build_global();
    for known in [false, true] {
        let cfg = config(known, 1);
        let tag = if known { "known" } else { "plain" };
        for threads in [1, 2] {
            let mut step = bench_step(&config(known, threads), 7).expect("bench step");
            c.bench_function(
                &format!("train_step/b64_ne64_nd64/{tag}/threads{threads}"),
                |b| b.iter(|| black_box(step().expect("step"))),
            );
        }
        let arch = Architecture::new(&cfg);
        let weights = Weights::init(&arch, &mut stream_rng(3, 0));
        let scaler = MinMaxScaler {
            min: vec![0.0; 6],
            max: vec![1.0; 6],
        };
        let model =
            Lstmed::new(cfg.clone(), WindowSpec::default(), scaler, weights).expect("model");
        let mut rng = stream_rng(5, 1);
        let x: Vec<f32> = (0..30 * 6).map(|_| rng.random_range(0.0..1.0)).collect();
        let known_v: Vec<f32> = (0..5 * 2).map(|_| rng.random_range(0.0..1.0)).collect();
        c.bench_function(&format!("infer_b1/candle/{tag}"), |b| {
            b.iter(|| {
                black_box(
                    model
                        .predict_scaled_batch(&x, &known_v, 1)
                        .expect("predict"),
                )
            })
        });
        c.bench_function(&format!("infer_b1/plain/{tag}"), |b| {
            b.iter(|| black_box(model.predict_scaled(&x, &known_v).expect("predict")))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
