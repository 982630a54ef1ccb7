//! Writes a generated study's kept runs to a Parquet file, to compare the bytes of two builds:
//! `cargo run --release -p dataset --example write_study -- OUT.parquet SEED PARTICIPANTS`.

use dataset::study::{self, StudyConfigRaw};
use traces::RouteSpec;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = &args[1];
    let seed: u64 = args[2].parse().expect("seed");
    let participants: usize = args[3].parse().expect("participants");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/route.toml");
    let text = std::fs::read_to_string(path).expect("route file");
    let route = toml::from_str::<RouteSpec>(&text)
        .expect("route toml")
        .check()
        .expect("route");
    let advisories: Vec<_> = edm::calibrations()
        .iter()
        .map(|c| edm::advisory_for_route(&route, &c.params, 0.1).expect("advisory"))
        .collect();
    let config = StudyConfigRaw {
        participants,
        ..StudyConfigRaw::default()
    }
    .check()
    .expect("config");
    let s = study::generate(&route, &advisories, &config, seed).expect("study");
    dataset::write_runs(out, &s.runs).expect("write");
    println!("{out}: {} runs", s.runs.len());
}
