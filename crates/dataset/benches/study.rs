//! Generation time of the default virtual study (36 participants × 2 runs at 10 Hz, outlier
//! screening included) and of its realism statistics. Target: well under 2 s.

use criterion::{Criterion, criterion_group, criterion_main};
use dataset::study::{self, StudyConfig};
use std::hint::black_box;
use traces::RouteSpec;

fn default_study(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).expect("fixture route");
    let spec: RouteSpec = toml::from_str(&text).expect("route TOML");
    let route = spec.check().expect("valid route");
    let advisories = study::reference_advisories(&route, 10).expect("advisories");
    let config = StudyConfig::default();
    let mut group = c.benchmark_group("study");
    group.sample_size(10);
    group.bench_function("generate_default", |b| {
        b.iter(|| study::generate(&route, black_box(&advisories), &config, black_box(7)))
    });
    let s = study::generate(&route, &advisories, &config, 7).expect("study");
    group.bench_function("realism_stats", |b| {
        b.iter(|| study::stats::realism(black_box(&s.runs)))
    });
    group.finish();
}

criterion_group!(benches, default_study);
criterion_main!(benches);
