//! Throughput of the closed-form road-load kernel (samples per second, one core) and, for
//! scale, FASTSim simulations of an 8-minute trace (feature `fastsim`).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use energy::RoadLoadModel;

/// A 10 Hz trace of `n` samples: stop-and-go between 0 and 20 m/s.
fn trace(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.1;
            10.0 * (1.0 - (t / 20.0).cos()) + 0.3 * (1.7 * t).sin().abs()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let model = RoadLoadModel::preset("2022-renault-zoe-ze50-r135").unwrap();
    let p = *model.params();
    let mut g = c.benchmark_group("road_load");
    for n in [600usize, 36_000] {
        let v = trace(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("store_energy_j/{n}"), |b| {
            b.iter(|| p.store_energy_j(0.1, std::hint::black_box(&v)))
        });
    }
    g.finish();
}

/// One FASTSim simulation of an 8-minute 10 Hz trace, for scale against the kernel above (and
/// to check that the build profile keeps FASTSim's run time: docs/build.md).
#[cfg(feature = "fastsim")]
fn bench_fastsim(c: &mut Criterion) {
    use energy::{EnergyModel, SpeedTrace, fastsim::FastSim};
    let v = trace(4800);
    let mut g = c.benchmark_group("fastsim");
    g.sample_size(10);
    for name in ["2012-ford-fusion", "2022-renault-zoe-ze50-r135"] {
        let model = FastSim::named(name).unwrap();
        g.bench_function(format!("trace_energy/{name}/4800"), |b| {
            b.iter(|| {
                let t = SpeedTrace::new(0.1, std::hint::black_box(&v)).unwrap();
                model.trace_energy(&t).unwrap()
            })
        });
    }
    g.finish();
}

#[cfg(not(feature = "fastsim"))]
fn bench_fastsim(_: &mut Criterion) {}

criterion_group!(benches, bench, bench_fastsim);
criterion_main!(benches);
